//! `diagnose --report DIR`: a Markdown report with plots.
//!
//! * `baseline.png`: the measurement against the baseline ensemble's band
//!   (mean +- 2 spreads) for the turning amplitudes, the zero-crossing times
//!   (as the difference from the ensemble mean) and the energy envelope;
//! * `extended.png`: the same against the extended model (rerun with fresh
//!   bead arrangements);
//! * `candidates.png`: the candidates' held-out errors side by side.

use super::ensemble::Stats;
use super::features::{FeatureDef, Group};
use super::Diagnosis;
use crate::error::Result;
use crate::plot::{de, padded_range, palette, save, DrawResult, Figure};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

struct BandFigure<'a> {
    title: String,
    defs: &'a [FeatureDef],
    measured: &'a [Option<f64>],
    stats: &'a Stats,
}

/// (t, measured, mean, sd) of one group's features.
fn rows(
    defs: &[FeatureDef],
    m: &[Option<f64>],
    st: &Stats,
    g: Group,
) -> Vec<(f64, Option<f64>, f64, f64)> {
    defs.iter()
        .enumerate()
        .filter(|(_, d)| d.group == g)
        .filter_map(|(j, d)| Some((d.t_s, m[j], st.mean[j]?, st.sd[j])))
        .collect()
}

impl Figure for BandFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let root = root.titled(&self.title, ("sans-serif", 22)).map_err(de)?;
        let panels = root.split_evenly((3, 1));
        let band = palette(0).mix(0.25);
        // 1. Turning amplitudes |x_n| (mm).
        let tp = rows(
            self.defs,
            self.measured,
            self.stats,
            Group::TurningAmplitudes,
        );
        let ys = tp
            .iter()
            .flat_map(|r| [r.2.abs() + 2.0 * r.3, (r.2.abs() - 2.0 * r.3).max(0.0)])
            .chain(tp.iter().filter_map(|r| r.1.map(f64::abs)))
            .map(|v| v * 1e3);
        let mut c = ChartBuilder::on(&panels[0])
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(padded_range(tp.iter().map(|r| r.0)), padded_range(ys))
            .map_err(de)?;
        c.configure_mesh()
            .x_desc("t (s)")
            .y_desc("|x_n| (mm)")
            .draw()
            .map_err(de)?;
        c.draw_series(tp.windows(2).map(|w| {
            let (a, b) = (&w[0], &w[1]);
            Polygon::new(
                vec![
                    (a.0, (a.2.abs() + 2.0 * a.3) * 1e3),
                    (b.0, (b.2.abs() + 2.0 * b.3) * 1e3),
                    (b.0, (b.2.abs() - 2.0 * b.3) * 1e3),
                    (a.0, (a.2.abs() - 2.0 * a.3) * 1e3),
                ],
                band.filled(),
            )
        }))
        .map_err(de)?
        .label("ensemble mean +- 2 spreads")
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], band.filled()));
        c.draw_series(LineSeries::new(
            tp.iter().map(|r| (r.0, r.2.abs() * 1e3)),
            palette(0),
        ))
        .map_err(de)?;
        c.draw_series(
            tp.iter()
                .filter_map(|r| Some(Circle::new((r.0, r.1?.abs() * 1e3), 3, palette(1).filled()))),
        )
        .map_err(de)?
        .label("measured")
        .legend(|(x, y)| Circle::new((x + 8, y), 3, palette(1).filled()));
        c.configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .draw()
            .map_err(de)?;

        // 2. Zero crossings: measured - mean (ms) in the band +- 2 sd.
        let zc = rows(self.defs, self.measured, self.stats, Group::ZeroCrossings);
        let ys = zc
            .iter()
            .flat_map(|r| [2.0 * r.3, -2.0 * r.3])
            .chain(zc.iter().filter_map(|r| Some(r.1? - r.2)))
            .map(|v| v * 1e3);
        let mut c = ChartBuilder::on(&panels[1])
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(padded_range(zc.iter().map(|r| r.0)), padded_range(ys))
            .map_err(de)?;
        c.configure_mesh()
            .x_desc("t (s)")
            .y_desc("crossing - mean (ms)")
            .draw()
            .map_err(de)?;
        c.draw_series(zc.windows(2).map(|w| {
            let (a, b) = (&w[0], &w[1]);
            Polygon::new(
                vec![
                    (a.0, 2e3 * a.3),
                    (b.0, 2e3 * b.3),
                    (b.0, -2e3 * b.3),
                    (a.0, -2e3 * a.3),
                ],
                band.filled(),
            )
        }))
        .map_err(de)?;
        c.draw_series(zc.iter().filter_map(|r| {
            Some(Circle::new(
                (r.0, (r.1? - r.2) * 1e3),
                3,
                palette(1).filled(),
            ))
        }))
        .map_err(de)?;

        // 3. Energy envelope (log10 J).
        let en = rows(self.defs, self.measured, self.stats, Group::EnergyEnvelope);
        let lg = |v: f64| v.max(1e-12).log10();
        let ys = en
            .iter()
            .flat_map(|r| [lg(r.2 + 2.0 * r.3), lg((r.2 - 2.0 * r.3).max(r.2 * 0.05))])
            .chain(en.iter().filter_map(|r| r.1.map(lg)));
        let mut c = ChartBuilder::on(&panels[2])
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(padded_range(en.iter().map(|r| r.0)), padded_range(ys))
            .map_err(de)?;
        c.configure_mesh()
            .x_desc("t (s)")
            .y_desc("log10 energy (J)")
            .draw()
            .map_err(de)?;
        c.draw_series(en.windows(2).map(|w| {
            let (a, b) = (&w[0], &w[1]);
            Polygon::new(
                vec![
                    (a.0, lg(a.2 + 2.0 * a.3)),
                    (b.0, lg(b.2 + 2.0 * b.3)),
                    (b.0, lg((b.2 - 2.0 * b.3).max(b.2 * 0.05))),
                    (a.0, lg((a.2 - 2.0 * a.3).max(a.2 * 0.05))),
                ],
                band.filled(),
            )
        }))
        .map_err(de)?;
        c.draw_series(LineSeries::new(
            en.iter().map(|r| (r.0, lg(r.2))),
            palette(0),
        ))
        .map_err(de)?;
        c.draw_series(
            en.iter()
                .filter_map(|r| Some(Circle::new((r.0, lg(r.1?)), 3, palette(1).filled()))),
        )
        .map_err(de)?;
        Ok(())
    }
}

struct ScoreFigure<'a> {
    d: &'a Diagnosis,
}

impl Figure for ScoreFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let d = self.d;
        let n = d.candidates.len();
        let top = d
            .candidates
            .iter()
            .map(|c| c.heldout_error)
            .chain([d.baseline.heldout_error, 1.0])
            .fold(0.0, f64::max)
            * 1.15;
        let mut c = ChartBuilder::on(root)
            .caption(
                format!("held-out error per candidate (cause: {})", d.cause),
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(230)
            .build_cartesian_2d(0.0..top.max(1e-9), (0..n.max(1)).into_segmented())
            .map_err(de)?;
        let names: Vec<String> = d.candidates.iter().map(|c| c.name.clone()).collect();
        c.configure_mesh()
            .x_desc("RMS z on the held-out features (ensemble spreads)")
            .y_label_formatter(&|v| match v {
                SegmentValue::CenterOf(i) => names.get(*i).cloned().unwrap_or_default(),
                _ => String::new(),
            })
            .disable_y_mesh()
            .draw()
            .map_err(de)?;
        c.draw_series(d.candidates.iter().enumerate().map(|(i, cand)| {
            let colour = if cand.name == d.cause {
                palette(2)
            } else if cand.explains {
                palette(4)
            } else {
                palette(6)
            };
            Rectangle::new(
                [
                    (0.0, SegmentValue::Exact(i)),
                    (cand.heldout_error, SegmentValue::Exact(i + 1)),
                ],
                colour.filled(),
            )
        }))
        .map_err(de)?;
        let b = d.baseline.heldout_error;
        c.draw_series(std::iter::once(PathElement::new(
            vec![
                (b, SegmentValue::Exact(0)),
                (b, SegmentValue::Exact(n.max(1))),
            ],
            palette(1).stroke_width(2),
        )))
        .map_err(de)?
        .label(format!("baseline {b:.2}"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], palette(1).stroke_width(2)));
        c.configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .draw()
            .map_err(de)?;
        Ok(())
    }
}

/// Writes `report.md` and its plots into `dir`.
pub fn write_report(d: &Diagnosis, dir: &Path, measured: &Path) -> Result<()> {
    crate::io::create_dir(dir)?;
    let p = &d.plot;
    let mut md = String::new();
    let _ = writeln!(md, "# Diagnosis of `{}`\n", measured.display());
    let _ = writeln!(md, "**Cause: `{}`**", d.cause);
    if let (Some(m), Some(g)) = (&d.extended_model, &d.gain) {
        let params: Vec<String> = m
            .params
            .iter()
            .map(|(k, v)| format!("{k} = {v:.6} +- {:.6}", m.stderr[k]))
            .collect();
        let _ = writeln!(
            md,
            "\n{} model: {} ({}).\n\nFitted: {}.\n\nTo simulate it: `gdamp simulate {}`\n\n\
             Held-out feature error (RMS z, in ensemble spreads): {:.2} before, {:.2} after \
             (ratio {:.3}).",
            if d.cause == "unexplained" {
                "Best partial"
            } else {
                "Extended"
            },
            m.name,
            m.description,
            params.join(", "),
            m.flags,
            g.heldout_error_before,
            g.heldout_error_after,
            g.ratio
        );
    }
    if !d.ambiguous_with.is_empty() {
        let _ = writeln!(
            md,
            "\nAlmost as good: {}. To tell them apart: {}.",
            d.ambiguous_with.join(", "),
            d.would_resolve.as_deref().unwrap_or("")
        );
    }
    let b = &d.baseline;
    let _ = writeln!(
        md,
        "\n## Baseline\n\n{} simulations of the stated experiment, each with its own bead \
         arrangement and the measurement's noise ({:.2e} m). Feature error {:.2} against a \
         threshold of {:.2} (the 99.5 % point of the ensemble's own leave-one-out scores): {}.\n",
        b.ensemble,
        b.noise_m,
        b.feature_error,
        b.threshold,
        if b.significant {
            "**significant**"
        } else {
            "within the spread"
        }
    );
    for (k, v) in &b.fitted {
        let _ = writeln!(
            md,
            "- fitted first: {k} = {v:.4} +- {:.4}",
            b.fitted_stderr[k]
        );
    }
    let _ = writeln!(
        md,
        "| feature | RMS z | significant | what differs |\n|---|---|---|---|"
    );
    for x in &d.discrepancies {
        let _ = writeln!(
            md,
            "| {} | {:.2} | {} | {} |",
            x.feature,
            x.rms_z,
            if x.significant { "yes" } else { "no" },
            x.description
        );
    }
    let _ = writeln!(md, "\n![baseline](baseline.png)\n");
    if let Some(st) = &p.baseline {
        save(
            dir.join("baseline.png"),
            1000,
            900,
            &BandFigure {
                title: "measurement (dots) against the baseline ensemble".into(),
                defs: &p.defs,
                measured: &p.measured,
                stats: st,
            },
        )?;
    }
    if !d.candidates.is_empty() {
        let _ = writeln!(
            md,
            "## Candidates\n\nEach fitted on every other turning point, crossing and energy window; \
             scored on the rest.\n\n| candidate | held-out error | delta BIC | explains | parameters |\n|---|---|---|---|---|"
        );
        for c in &d.candidates {
            let params: Vec<String> = c
                .params
                .iter()
                .map(|(k, v)| format!("{k} = {v:.5} +- {:.5}", c.stderr[k]))
                .collect();
            let _ = writeln!(
                md,
                "| {} | {:.2} | {:.1} | {} | {} |",
                c.name,
                c.heldout_error,
                c.delta_bic,
                if c.explains { "yes" } else { "no" },
                params.join(", ")
            );
        }
        let _ = writeln!(md, "\n![candidates](candidates.png)\n");
        save(
            dir.join("candidates.png"),
            900,
            120 + 50 * d.candidates.len() as u32,
            &ScoreFigure { d },
        )?;
    }
    if let (Some(st), Some(m)) = (&p.extended, &d.extended_model) {
        let _ = writeln!(md, "## Extended model\n\n![extended](extended.png)\n");
        save(
            dir.join("extended.png"),
            1000,
            900,
            &BandFigure {
                title: format!(
                    "measurement against the extended model ({}), fresh arrangements",
                    m.name
                ),
                defs: &p.defs,
                measured: &p.measured,
                stats: st,
            },
        )?;
    }
    let _ = writeln!(
        md,
        "{} simulations, {:.1} s. Features: {} turning points, {} energy windows of {:.3} s.",
        d.simulations, d.elapsed_s, d.layout.n_turning, d.layout.n_windows, d.layout.window_s
    );
    crate::io::write_atomic(dir.join("report.md"), md.as_bytes())
}
