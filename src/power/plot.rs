//! The `--plot` figure: force and velocity amplitude spectra (log scale) with
//! the harmonics used marked, and one drive period of force against
//! displacement rebuilt from those harmonics (the hysteresis loop, whose
//! enclosed area is the energy per cycle).

use super::spectrum::{linear_fit, taper};
use super::{PowerOptions, PowerReport, Signal};
use crate::error::Result;
use crate::plot::{de, palette, padded_range, DrawResult, Figure};
use plotters::coord::Shift;
use plotters::prelude::*;
use rustfft::num_complex::Complex64 as C;
use std::f64::consts::PI;
use std::path::Path;

/// Harmonics drawn in the spectra and used for the loop.
const PLOT_HARMONICS: usize = 25;

/// Draws the figure of `report` for these records into `path` (.png or .svg);
/// the force spectrum is that of f - M_enc a when `opts` has an enclosure mass.
pub fn plot_power(path: &Path, force: &Signal, accel: &Signal, report: &PowerReport, opts: &PowerOptions) -> Result<()> {
    let dt = accel.dt_s;
    let seg = accel.values.len().min(1 << 16);
    let f_amp = if opts.enclosure_mass_kg != 0.0 {
        let m = opts.enclosure_mass_kg;
        let corrected: Vec<f64> = force.values.iter().zip(&accel.values).map(|(f, a)| f - m * a).collect();
        amplitude_spectrum(&corrected, seg)
    } else {
        amplitude_spectrum(&force.values, seg)
    };
    let a_amp = amplitude_spectrum(&accel.values, seg);
    let bin = 1.0 / (seg as f64 * dt);
    let k_show = report.harmonics.len().min(PLOT_HARMONICS);
    let f_top = ((k_show as f64 + 0.5) * report.drive_hz).min(0.5 / dt);
    let mut force_line = Vec::new();
    let mut vel_line = Vec::new();
    for k in 1..f_amp.len() {
        let fr = k as f64 * bin;
        if fr > f_top {
            break;
        }
        force_line.push((fr, f_amp[k].max(1e-300)));
        vel_line.push((fr, (a_amp[k] / (2.0 * PI * fr)).max(1e-300)));
    }
    let hs = &report.harmonics[..k_show];
    let force_marks: Vec<(f64, f64)> = hs.iter().map(|h| (h.freq_hz, h.force_amplitude_n)).collect();
    let vel_marks: Vec<(f64, f64)> = hs.iter().map(|h| (h.freq_hz, h.velocity_amplitude_m_s)).collect();
    // One period of the loop from the harmonics (x_k = -a_k / w_k^2).
    let w = 2.0 * PI * report.drive_hz;
    let loop_pts: Vec<(f64, f64)> = (0..=400)
        .map(|i| {
            let ph = 2.0 * PI * i as f64 / 400.0;
            let (mut fx, mut xx) = (0.0, 0.0);
            for h in hs {
                let k = h.k as f64;
                fx += h.force_amplitude_n * (k * ph + h.force_phase_deg.to_radians()).cos();
                xx -= h.accel_amplitude_m_s2 / (k * w).powi(2) * (k * ph + h.accel_phase_deg.to_radians()).cos();
            }
            (xx * 1e3, fx)
        })
        .collect();
    let fig = PowerFigure {
        force_line,
        vel_line,
        force_marks,
        vel_marks,
        loop_pts,
        title: format!(
            "P = {:.4e} W, E = {:.4e} J per cycle, f_d = {:.4} Hz, {} cycles",
            report.power_w, report.energy_per_cycle_j, report.drive_hz, report.cycles_used
        ),
    };
    crate::plot::save(path, 1200, 800, &fig)
}

/// One-sided amplitude spectrum (Hann, averaged over segments), channel units.
fn amplitude_spectrum(y: &[f64], seg: usize) -> Vec<f64> {
    let mut planner = rustfft::FftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(seg);
    let n_seg = (y.len() / seg).max(1);
    let span = (seg - 1).max(1) as f64;
    let wsum: f64 = (0..seg).map(|n| taper(n as f64 / span, 1)).sum();
    let mut acc = vec![0.0; seg / 2 + 1];
    let mut buf = vec![C::new(0.0, 0.0); seg];
    for s in 0..n_seg {
        let part = &y[s * seg..(s * seg + seg).min(y.len())];
        let (a, b) = linear_fit(part);
        for (n, c) in buf.iter_mut().enumerate() {
            *c = part
                .get(n)
                .map(|&v| C::new(taper(n as f64 / span, 1) * (v - a - b * n as f64), 0.0))
                .unwrap_or_default();
        }
        fft.process(&mut buf);
        for (k, a) in acc.iter_mut().enumerate() {
            *a += buf[k].norm_sqr();
        }
    }
    acc.iter().map(|p| 2.0 * (p / n_seg as f64).sqrt() / wsum).collect()
}

struct PowerFigure {
    force_line: Vec<(f64, f64)>,
    vel_line: Vec<(f64, f64)>,
    force_marks: Vec<(f64, f64)>,
    vel_marks: Vec<(f64, f64)>,
    loop_pts: Vec<(f64, f64)>,
    title: String,
}

fn log_range(a: &[(f64, f64)], b: &[(f64, f64)]) -> std::ops::Range<f64> {
    let hi = a.iter().chain(b).map(|p| p.1).fold(f64::MIN_POSITIVE, f64::max);
    let lo = a.iter().chain(b).map(|p| p.1).filter(|v| *v > 0.0).fold(hi, f64::min);
    (lo.max(hi * 1e-9) * 0.5)..(hi * 2.0)
}

fn spectrum_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    y_label: &str,
    line: &[(f64, f64)],
    marks: &[(f64, f64)],
    colour: usize,
) -> DrawResult {
    let xr = 0.0..line.last().map(|p| p.0).unwrap_or(1.0);
    let yr = log_range(line, marks);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(xr, yr.log_scale())
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc("frequency (Hz)")
        .y_desc(y_label)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(de)?;
    let c = palette(colour);
    chart
        .draw_series(LineSeries::new(line.iter().copied(), c.stroke_width(1)))
        .map_err(de)?
        .label("spectrum (Hann)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    let m = palette(1);
    chart
        .draw_series(marks.iter().map(|&p| Circle::new(p, 4, m.stroke_width(2))))
        .map_err(de)?
        .label("drive harmonics used")
        .legend(move |(x, y)| Circle::new((x + 10, y), 4, m.stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(de)?;
    Ok(())
}

impl Figure for PowerFigure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let root = root.titled(&self.title, ("sans-serif", 20)).map_err(de)?;
        let (left, right) = root.split_horizontally(700);
        let (top, bottom) = left.split_vertically(380);
        spectrum_panel(&top, "force spectrum", "amplitude (N)", &self.force_line, &self.force_marks, 0)?;
        spectrum_panel(&bottom, "velocity spectrum (A / w)", "amplitude (m/s)", &self.vel_line, &self.vel_marks, 2)?;
        let xr = padded_range(self.loop_pts.iter().map(|p| p.0));
        let yr = padded_range(self.loop_pts.iter().map(|p| p.1));
        let mut chart = ChartBuilder::on(&right)
            .caption("one drive period (area = energy per cycle)", ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(xr, yr)
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("displacement (mm)")
            .y_desc("force (N)")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(de)?;
        chart
            .draw_series(LineSeries::new(self.loop_pts.iter().copied(), palette(0).stroke_width(2)))
            .map_err(de)?;
        Ok(())
    }
}
