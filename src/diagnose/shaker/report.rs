//! `--report DIR`: a short Markdown summary of a shaker diagnosis with two
//! plots (force harmonics measured against simulated; power per recording
//! before and after the correction, and the truth where known).

use super::ShakerDiagnosis;
use crate::error::Result;
use crate::plot::LineChart;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// Writes `report.md`, `harmonics.png` and `power.png` into `dir`; returns
/// the Markdown file's path.
pub fn write_report(d: &ShakerDiagnosis, dir: &Path) -> Result<PathBuf> {
    crate::io::create_dir(dir)?;
    let mut series = Vec::new();
    let names: Vec<&str> = {
        let mut v: Vec<&str> = d
            .discrepancies
            .iter()
            .map(|x| x.recording.as_str())
            .collect();
        v.dedup();
        v
    };
    for (i, name) in names.iter().enumerate().take(4) {
        let pts = |sim: bool| -> Vec<(f64, f64)> {
            d.discrepancies
                .iter()
                .filter(|x| x.recording == *name)
                .map(|x| {
                    let a = if sim {
                        x.simulated_amplitude_n
                    } else {
                        x.measured_amplitude_n
                    };
                    (x.freq_hz, a.max(1e-12).log10())
                })
                .collect()
        };
        series.push((format!("{name} measured"), 2 * i, pts(false)));
        series.push((format!("{name} simulated"), 2 * i + 1, pts(true)));
    }
    crate::plot::save(
        dir.join("harmonics.png"),
        900,
        600,
        &LineChart {
            title: "force harmonics: measured vs baseline model".into(),
            x_label: "frequency (Hz)".into(),
            y_label: "log10 |F_k| (N)".into(),
            series,
            markers: true,
        },
    )?;
    let idx = |f: &dyn Fn(&super::RecordingResult) -> Option<f64>| -> Vec<(f64, f64)> {
        d.recordings
            .iter()
            .enumerate()
            .filter(|(_, r)| !r.empty)
            .filter_map(|(i, r)| f(r).map(|v| (i as f64, v)))
            .collect()
    };
    let mut ps = vec![
        (
            "uncorrected".to_string(),
            0,
            idx(&|r| Some(r.power_uncorrected_w)),
        ),
        (
            "corrected".to_string(),
            1,
            idx(&|r| Some(r.power_corrected_w)),
        ),
        ("model (ensemble)".to_string(), 3, idx(&|r| r.model_power_w)),
    ];
    let truth = idx(&|r| r.power_truth_w);
    if !truth.is_empty() {
        ps.push(("truth".to_string(), 2, truth));
    }
    crate::plot::save(
        dir.join("power.png"),
        900,
        600,
        &LineChart {
            title: "dissipated power per recording".into(),
            x_label: "recording".into(),
            y_label: "power (W)".into(),
            series: ps,
            markers: true,
        },
    )?;

    let mut md = String::new();
    let _ = writeln!(md, "# Shaker diagnosis\n");
    let _ = writeln!(md, "**Cause: `{}`**", d.cause);
    if !d.ambiguous_with.is_empty() {
        let _ = writeln!(
            md,
            "\nAmbiguous with: {}. Would resolve: {}.",
            d.ambiguous_with.join(", "),
            d.would_resolve.as_deref().unwrap_or("-")
        );
    }
    let _ = writeln!(
        md,
        "\nBaseline: chi2 {:.2} over {} data (p = {:.3e}), harmonic shape p = {:.3e}; ensemble of {} simulations per drive.\n",
        d.baseline.chi2, d.baseline.n_data, d.baseline.p_value, d.baseline.shape_p_value, d.ensemble
    );
    let _ = writeln!(
        md,
        "| candidate | params | stderr | delta BIC | p | shape p | held-out error (N) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for c in &d.candidates {
        let fmt = |m: &std::collections::BTreeMap<String, f64>| {
            m.iter()
                .map(|(k, v)| format!("{k} = {v:.4e}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.2} | {:.2e} | {:.2e} | {:.4e} |",
            c.name,
            fmt(&c.params),
            fmt(&c.stderr),
            c.delta_bic,
            c.p_value,
            c.shape_p_value,
            c.heldout_error
        );
    }
    let _ = writeln!(
        md,
        "\nHeld-out error of the force fundamental: {:.4e} N before, {:.4e} N after (ratio {:.2}).\n",
        d.gain.heldout_error_before, d.gain.heldout_error_after, d.gain.ratio
    );
    if !d.tones.is_empty() {
        let _ = writeln!(
            md,
            "| tone: recording | channel | freq (Hz) | amplitude |\n|---|---|---|---|"
        );
        for t in &d.tones {
            let _ = writeln!(
                md,
                "| {} | {} | {:.4} +- {:.1e} | {:.4e} +- {:.1e} |",
                t.recording,
                t.channel,
                t.freq_hz,
                t.freq_stderr_hz,
                t.amplitude,
                t.amplitude_stderr
            );
        }
        md.push('\n');
    }
    let _ = writeln!(
        md,
        "| recording | drive (Hz) | Gamma | power before (W) | after (W) | truth (W) | model (W) | extended model (W) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.5}")).unwrap_or_else(|| "-".into());
    for r in d.recordings.iter().filter(|r| !r.empty) {
        let _ = writeln!(
            md,
            "| {} | {:.4} | {:.3} | {:.5} | {:.5} | {} | {} | {} |",
            r.name,
            r.drive_hz,
            r.gamma,
            r.power_uncorrected_w,
            r.power_corrected_w,
            opt(r.power_truth_w),
            opt(r.model_power_w),
            opt(r.extended_model_power_w)
        );
    }
    let _ = writeln!(md, "\n![harmonics](harmonics.png)\n\n![power](power.png)");
    for n in &d.notes {
        let _ = writeln!(md, "\nNote: {n}");
    }
    let path = dir.join("report.md");
    crate::io::write_atomic(&path, md.as_bytes())?;
    Ok(path)
}
