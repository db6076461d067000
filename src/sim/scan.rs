//! Scans over box length (seed 000 Fig. 8): the time to dissipate 95 % of
//! the initial energy against L, each length averaged over an ensemble of
//! initial arrangements, run in parallel with rayon.
//!
//! Each point of a scan is independent of the others (an ensemble member's
//! seed depends on its member number only), so a scan can be split with
//! `--shard I/N` ([`crate::shard`]): scan the shard's block of the values
//! and write the table with [`write_scan_split`] or
//! [`write_amplitude_scan_split`]; `gdamp merge` joins the shards.

use super::{simulate, SimOptions};
use crate::config::Experiment;
use crate::error::{Error, Result};
use crate::shard::Split;
use rayon::prelude::*;
use serde::Serialize;
use std::path::Path;

/// How to run a scan.
#[derive(Debug, Clone)]
pub struct ScanOptions {
    /// Runs per point (seeds seed, seed+1, ...).
    pub ensemble: usize,
    /// Progress bar on stderr.
    pub progress: bool,
}

/// One box length of a scan.
#[derive(Debug, Clone, Serialize)]
pub struct ScanPoint {
    /// Box length L of this point (m).
    pub box_length_m: f64,
    /// Mean over the ensemble members that reached 95 % (s).
    pub t_loss_95_s: Option<f64>,
    /// Standard deviation over members (s).
    pub t_loss_95_std_s: Option<f64>,
    /// Members that reached 95 % within the run's duration.
    pub reached: usize,
    /// Members run.
    pub members: usize,
    /// Mean over the members that reached 90 % (s).
    pub t_loss_90_s: Option<f64>,
    /// Collisions over all members.
    pub events: u64,
}

/// The whole scan.
#[derive(Debug, Clone, Serialize)]
pub struct ScanResult {
    /// One point per box length, in scan order.
    pub points: Vec<ScanPoint>,
    /// Length with the shortest mean 95 % time (m).
    pub best_box_length_m: Option<f64>,
    /// Simulated time per run (s).
    pub duration_s: f64,
    /// Seed 000 Eq. 17, L_opt = pi Delta0 sqrt(M / (M + N m)) + sigma_layer,
    /// with sigma_layer taken as two bead diameters (seed 000's 19.7 mm for
    /// 10 mm beads); `None` for a driven experiment.
    pub l_opt_eq17_m: Option<f64>,
}

/// Parses `FROM:TO:STEP` into the values FROM, FROM+STEP, ... <= TO.
pub fn parse_range(spec: &str) -> Result<Vec<f64>> {
    let parts: Vec<&str> = spec.split(':').collect();
    let bad = || {
        Error::param(
            "scan",
            format!("expected FROM:TO:STEP with numbers, got `{spec}`"),
        )
    };
    if parts.len() != 3 {
        return Err(bad());
    }
    let v: Vec<f64> = parts
        .iter()
        .map(|p| p.trim().parse::<f64>().map_err(|_| bad()))
        .collect::<Result<_>>()?;
    let (from, to, step) = (v[0], v[1], v[2]);
    if !(step > 0.0 && to >= from && from.is_finite() && to.is_finite()) {
        return Err(Error::param(
            "scan",
            format!("need STEP > 0 and TO >= FROM, got `{spec}`"),
        ));
    }
    let n = ((to - from) / step + 1e-9).floor() as usize + 1;
    if n > 10_000 {
        return Err(Error::param("scan", format!("{n} points is too many")));
    }
    Ok((0..n).map(|i| from + i as f64 * step).collect())
}

/// Runs the scan. Results do not depend on the number of threads: each run
/// is seeded by its own index.
pub fn scan_box_length(
    exp: &Experiment,
    lengths_m: &[f64],
    opts: &ScanOptions,
) -> Result<ScanResult> {
    let members = opts.ensemble.max(1);
    let jobs: Vec<(usize, usize)> = (0..lengths_m.len())
        .flat_map(|i| (0..members).map(move |k| (i, k)))
        .collect();
    let bar = opts
        .progress
        .then(|| crate::progress::bar(jobs.len() as u64, "scan"));
    // (length index, t95, t90, events) of each run.
    type Run = (usize, Option<f64>, Option<f64>, u64);
    let runs: Vec<Result<Run>> = jobs
        .par_iter()
        .map(|&(i, k)| {
            let mut e = exp.clone();
            e.container.length_m = lengths_m[i];
            e.run.seed = exp.run.seed.wrapping_add(k as u64);
            let r = simulate(&e, &SimOptions::default())?;
            if let Some(b) = &bar {
                b.inc(1);
            }
            Ok((
                i,
                r.summary.t_loss_95_s,
                r.summary.t_loss_90_s,
                r.summary.events,
            ))
        })
        .collect();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let mut points: Vec<ScanPoint> = lengths_m
        .iter()
        .map(|&l| ScanPoint {
            box_length_m: l,
            t_loss_95_s: None,
            t_loss_95_std_s: None,
            reached: 0,
            members,
            t_loss_90_s: None,
            events: 0,
        })
        .collect();
    let mut t95: Vec<Vec<f64>> = vec![Vec::new(); lengths_m.len()];
    let mut t90: Vec<Vec<f64>> = vec![Vec::new(); lengths_m.len()];
    for r in runs {
        let (i, a, b, ev) = r?;
        if let Some(a) = a {
            t95[i].push(a);
        }
        if let Some(b) = b {
            t90[i].push(b);
        }
        points[i].events += ev;
    }
    for (i, p) in points.iter_mut().enumerate() {
        p.reached = t95[i].len();
        if p.reached == members {
            let (m, s) = mean_std(&t95[i]);
            p.t_loss_95_s = Some(m);
            p.t_loss_95_std_s = Some(s);
        }
        if t90[i].len() == members {
            p.t_loss_90_s = Some(mean_std(&t90[i]).0);
        }
    }
    let best = points
        .iter()
        .filter_map(|p| p.t_loss_95_s.map(|t| (p.box_length_m, t)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(l, _)| l);
    let l_opt = exp.drive.is_none().then(|| {
        std::f64::consts::PI
            * exp.initial.amplitude_m
            * (exp.container.mass_kg / exp.total_mass_kg()).sqrt()
            + 2.0 * exp.particles.diameter_m
    });
    Ok(ScanResult {
        points,
        best_box_length_m: best,
        duration_s: exp.run.duration_s,
        l_opt_eq17_m: l_opt,
    })
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

impl ScanResult {
    /// A plain-text table.
    pub fn table(&self) -> String {
        let mut s = String::from("box_length_m  t_loss_95_s  std_s   reached\n");
        for p in &self.points {
            let t = p
                .t_loss_95_s
                .map(|t| format!("{t:>10.3}"))
                .unwrap_or_else(|| "         -".into());
            let sd = p
                .t_loss_95_std_s
                .map(|t| format!("{t:>7.3}"))
                .unwrap_or_else(|| "      -".into());
            s.push_str(&format!(
                "{:>12.4}  {t}  {sd}   {}/{}\n",
                p.box_length_m, p.reached, p.members
            ));
        }
        if let Some(b) = self.best_box_length_m {
            s.push_str(&format!("fastest dissipation at L = {b:.4} m\n"));
        }
        s
    }
}

/// The rows of numbers under `header` as CSV text, formatted as
/// [`super::output::write_csv`] writes them.
fn csv_text<const N: usize>(header: &str, rows: impl Iterator<Item = [f64; N]>) -> String {
    use std::fmt::Write as _;
    let mut text = format!("{header}\n");
    for row in rows {
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                text.push(',');
            }
            let _ = write!(text, "{v}");
        }
        text.push('\n');
    }
    text
}

/// Writes `scan.csv` and `scan.png` into `dir`.
pub fn write_scan(result: &ScanResult, dir: &Path) -> Result<()> {
    let items = result
        .points
        .iter()
        .map(|p| p.box_length_m.to_string())
        .collect();
    write_scan_split(result, dir, &Split::new(None, "", items, ""))
}

/// Writes `scan.csv` and `scan.png` into `dir`, or their shard's versions
/// (`scan.shard-I-of-N.csv` with its manifest) when `split` is sharded.
pub fn write_scan_split(result: &ScanResult, dir: &Path, split: &Split) -> Result<()> {
    crate::io::create_dir(dir)?;
    let rows = result.points.iter().map(|p| {
        [
            p.box_length_m,
            p.t_loss_95_s.unwrap_or(f64::NAN),
            p.t_loss_95_std_s.unwrap_or(f64::NAN),
            p.reached as f64,
            p.members as f64,
        ]
    });
    split.write_table(
        &dir.join("scan.csv"),
        &csv_text(
            "box_length_m,t_loss_95_s,t_loss_95_std_s,reached,members",
            rows,
        ),
    )?;
    let pts: Vec<(f64, f64)> = result
        .points
        .iter()
        .filter_map(|p| p.t_loss_95_s.map(|t| (p.box_length_m * 1000.0, t)))
        .collect();
    let mut series = vec![("ensemble mean".into(), 0, pts.clone())];
    if let Some(l) = result.l_opt_eq17_m {
        let (lo, hi) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
            (a.0.min(p.1), a.1.max(p.1))
        });
        if lo.is_finite() {
            series.push((
                format!(
                    "Eq. 17 L_opt = {:.0} mm (sigma_layer = 2 diameters)",
                    l * 1e3
                ),
                1,
                vec![(l * 1e3, lo), (l * 1e3, hi)],
            ));
        }
    }
    let chart = crate::plot::LineChart {
        title: "Time to dissipate 95 % of the energy".into(),
        x_label: "box length L (mm)".into(),
        y_label: "t95 (s)".into(),
        series,
        markers: true,
    };
    crate::plot::save(split.table_path(&dir.join("scan.png")), 800, 500, &chart)
}

/// One amplitude of a shaker scan.
#[derive(Debug, Clone, Serialize)]
pub struct AmplitudePoint {
    /// Drive displacement amplitude X (m).
    pub amplitude_m: f64,
    /// Gamma = X w^2 / g.
    pub gamma: f64,
    /// Efficiency from the collision losses (the truth).
    pub efficiency_truth: f64,
    /// Efficiency from the force and acceleration records, by the estimator
    /// passed to [`scan_amplitude`].
    pub efficiency_measured: Option<f64>,
    /// Collision-loss power, the truth (W).
    pub power_truth_w: f64,
    /// Power from the force and acceleration records (W).
    pub power_measured_w: Option<f64>,
    /// Collisions in the run.
    pub events: u64,
}

/// A shaker amplitude scan (seed 004 Fig. 2).
#[derive(Debug, Clone, Serialize)]
pub struct AmplitudeScan {
    /// One point per amplitude, in scan order.
    pub points: Vec<AmplitudePoint>,
    /// Amplitude of the highest truth efficiency (m).
    pub peak_amplitude_m: Option<f64>,
}

/// What a power estimator reports for one simulated recording:
/// (power in W, efficiency).
pub type Measured = (f64, Option<f64>);

/// Runs a driven experiment at each amplitude (in parallel), and measures
/// each recording with `measure` (e.g. `gdamp::power`'s estimator).
pub fn scan_amplitude(
    exp: &Experiment,
    amplitudes_m: &[f64],
    progress: bool,
    measure: &(dyn Fn(&super::ShakerRecord) -> Result<Measured> + Sync),
) -> Result<AmplitudeScan> {
    if exp.drive.is_none() {
        return Err(Error::param("drive", "an amplitude scan needs a driven experiment (a [drive] section), e.g. --preset sack2013"));
    }
    let bar = progress.then(|| crate::progress::bar(amplitudes_m.len() as u64, "scan"));
    let points: Vec<Result<AmplitudePoint>> = amplitudes_m
        .par_iter()
        .map(|&a| {
            let mut e = exp.clone();
            if let Some(d) = e.drive.as_mut() {
                d.amplitude_m = a;
            }
            let r = simulate(&e, &SimOptions::default())?;
            let rec = r
                .shaker
                .as_ref()
                .ok_or_else(|| Error::invalid("driven run without records"))?;
            let truth = rec
                .truth
                .clone()
                .ok_or_else(|| Error::invalid("driven run without truth"))?;
            let (p, eff) = measure(rec)?;
            if let Some(b) = &bar {
                b.inc(1);
            }
            Ok(AmplitudePoint {
                amplitude_m: a,
                gamma: truth.gamma,
                efficiency_truth: truth.efficiency,
                efficiency_measured: eff,
                power_truth_w: truth.power_w,
                power_measured_w: Some(p),
                events: r.summary.events,
            })
        })
        .collect();
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let points = points.into_iter().collect::<Result<Vec<_>>>()?;
    let peak = points
        .iter()
        .max_by(|a, b| a.efficiency_truth.total_cmp(&b.efficiency_truth))
        .map(|p| p.amplitude_m);
    Ok(AmplitudeScan {
        points,
        peak_amplitude_m: peak,
    })
}

impl AmplitudeScan {
    /// A plain-text table.
    pub fn table(&self) -> String {
        let mut s = String::from(
            "amplitude_m   gamma   eff_truth  eff_measured  power_truth_w  power_measured_w\n",
        );
        for p in &self.points {
            s.push_str(&format!(
                "{:>11.4} {:>7.3} {:>11.4} {:>13} {:>14.5} {:>17}\n",
                p.amplitude_m,
                p.gamma,
                p.efficiency_truth,
                p.efficiency_measured
                    .map(|e| format!("{e:.4}"))
                    .unwrap_or_else(|| "-".into()),
                p.power_truth_w,
                p.power_measured_w
                    .map(|e| format!("{e:.5}"))
                    .unwrap_or_else(|| "-".into()),
            ));
        }
        if let Some(a) = self.peak_amplitude_m {
            s.push_str(&format!("efficiency peaks at A = {a:.4} m\n"));
        }
        s
    }
}

/// Writes `amplitude_scan.csv` and `amplitude_scan.png` into `dir`.
pub fn write_amplitude_scan(scan: &AmplitudeScan, dir: &Path) -> Result<()> {
    let items = scan
        .points
        .iter()
        .map(|p| p.amplitude_m.to_string())
        .collect();
    write_amplitude_scan_split(scan, dir, &Split::new(None, "", items, ""))
}

/// Writes `amplitude_scan.csv` and `.png` into `dir`, or their shard's
/// versions (`amplitude_scan.shard-I-of-N.csv` with its manifest).
pub fn write_amplitude_scan_split(scan: &AmplitudeScan, dir: &Path, split: &Split) -> Result<()> {
    crate::io::create_dir(dir)?;
    let text = csv_text(
        "amplitude_m,gamma,efficiency_truth,efficiency_measured,power_truth_w,power_measured_w",
        scan.points.iter().map(|p| {
            [
                p.amplitude_m,
                p.gamma,
                p.efficiency_truth,
                p.efficiency_measured.unwrap_or(f64::NAN),
                p.power_truth_w,
                p.power_measured_w.unwrap_or(f64::NAN),
            ]
        }),
    );
    split.write_table(&dir.join("amplitude_scan.csv"), &text)?;
    let truth: Vec<(f64, f64)> = scan
        .points
        .iter()
        .map(|p| (p.amplitude_m * 1e3, p.efficiency_truth))
        .collect();
    let measured: Vec<(f64, f64)> = scan
        .points
        .iter()
        .filter_map(|p| p.efficiency_measured.map(|e| (p.amplitude_m * 1e3, e)))
        .collect();
    let chart = crate::plot::LineChart {
        title: "Damping efficiency against drive amplitude".into(),
        x_label: "amplitude A (mm)".into(),
        y_label: "efficiency E / E_max".into(),
        series: vec![
            ("from collision losses (truth)".into(), 0, truth),
            (
                "from force and acceleration (gdamp power)".into(),
                1,
                measured,
            ),
        ],
        markers: true,
    };
    crate::plot::save(
        split.table_path(&dir.join("amplitude_scan.png")),
        800,
        500,
        &chart,
    )
}
