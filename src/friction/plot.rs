//! The figure of `gdamp fit-friction --plot`: data, fitted models and turning
//! points above, the best model's residual below.

use super::models::eval_decay;
use super::FrictionFit;
use crate::error::Result;
use crate::plot::{de, padded_range, palette, DrawResult, Figure};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

struct FitFigure<'a> {
    t: &'a [f64],
    x: &'a [f64],
    fit: &'a FrictionFit,
}

/// At most `max` evenly spaced indices.
fn thin(n: usize, max: usize) -> impl Iterator<Item = usize> {
    let step = n.div_ceil(max).max(1);
    (0..n).step_by(step)
}

impl Figure for FitFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let (top, bottom) = root.split_vertically((root.dim_in_pixel().1 as f64 * 0.64) as u32);
        let n = self.t.len();
        let idx: Vec<usize> = thin(n, 4000).collect();
        let xr = padded_range(self.t.iter().copied());
        let scale = 1e3; // plot in mm
        let yr = padded_range(self.x.iter().map(|v| v * scale));
        let mut chart = ChartBuilder::on(&top)
            .caption(
                format!(
                    "free decay: mu M_tot = {:.4} N (n = {}), best model {}",
                    self.fit.mu_m_tot_n, self.fit.peak_index, self.fit.best_model
                ),
                ("sans-serif", 20),
            )
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(70)
            .build_cartesian_2d(xr.clone(), yr)
            .map_err(de)?;
        chart
            .configure_mesh()
            .y_desc("x (mm)")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(de)?;
        let grey = RGBColor(150, 150, 150);
        chart
            .draw_series(LineSeries::new(
                idx.iter().map(|&i| (self.t[i], self.x[i] * scale)),
                grey.stroke_width(3),
            ))
            .map_err(de)?
            .label("data")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(3))
            });
        let mut model_x = vec![0.0; n];
        for (j, m) in self.fit.models.iter().enumerate() {
            eval_decay(&m.decay, self.t, &mut model_x);
            let c = palette(j);
            let w = if m.name == self.fit.best_model { 2 } else { 1 };
            chart
                .draw_series(LineSeries::new(
                    idx.iter().map(|&i| (self.t[i], model_x[i] * scale)),
                    c.stroke_width(w),
                ))
                .map_err(de)?
                .label(format!("{} (rms {:.2e} m)", m.name, m.rms_m))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
        }
        let tp = RGBColor(0, 0, 0);
        chart
            .draw_series(
                self.fit
                    .turning_points
                    .iter()
                    .map(|p| Circle::new((p.t_s, p.x_m * scale), 4, tp.stroke_width(2))),
            )
            .map_err(de)?
            .label("turning points")
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, tp.stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(de)?;

        // Residual of the best model.
        let best = self.fit.best();
        eval_decay(&best.decay, self.t, &mut model_x);
        let res: Vec<f64> = self
            .x
            .iter()
            .zip(&model_x)
            .map(|(a, b)| (a - b) * scale)
            .collect();
        let rr = padded_range(res.iter().copied());
        let mut chart = ChartBuilder::on(&bottom)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(xr, rr.clone())
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(format!("residual {} (mm)", best.name))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(de)?;
        chart
            .draw_series(LineSeries::new(
                idx.iter().map(|&i| (self.t[i], res[i])),
                palette(0).stroke_width(1),
            ))
            .map_err(de)?;
        let v = self.fit.valid_until_s;
        chart
            .draw_series(LineSeries::new(
                vec![(v, rr.start), (v, rr.end)],
                RED.stroke_width(2),
            ))
            .map_err(de)?
            .label("valid until")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(de)?;
        Ok(())
    }
}

/// Draws the fit of the record (`t_s`, `x_m`) into `path` (.png or .svg).
pub fn plot_fit(path: impl AsRef<Path>, t_s: &[f64], x_m: &[f64], fit: &FrictionFit) -> Result<()> {
    crate::plot::save(
        path,
        1100,
        800,
        &FitFigure {
            t: t_s,
            x: x_m,
            fit,
        },
    )
}
