//! Efficiency maps: `gdamp power --batch DIR`.
//!
//! Each subfolder of DIR (in sorted name order) is one recording with
//! `force.csv`, `accel.csv` and an optional `meta.toml`:
//!
//! ```toml
//! particle_mass_kg = 0.0123   # total mass of the particles, for the efficiency
//! freq_hz = 40.0              # nominal drive: the search looks within +-25 %
//! amplitude_m = 0.002         # nominal amplitude, copied to map.csv
//! ```
//!
//! Recordings are analysed in parallel (rayon); the rows come out in folder
//! order whatever the thread count. A recording that fails is reported with
//! its reason and the batch goes on. Outputs (`map.csv`, `map.png`) are
//! written atomically.
//!
//! With [`BatchOptions::shard`] set to share `I/N`, only that contiguous block
//! of the sorted subfolders is analysed, and the table and plot are written as
//! `map.shard-I-of-N.csv` (with its manifest) and `map.shard-I-of-N.png`;
//! [`crate::shard::merge_shards`] joins the tables into `map.csv`.

use super::{estimate_power, read_recording, PowerOptions, PowerReport};
use crate::error::{Error, Result};
use crate::io::fmt_f64;
use crate::plot::{de, DrawResult, Figure};
use plotters::coord::Shift;
use plotters::prelude::*;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Options of [`analyse_batch`].
#[derive(Debug, Clone, Default)]
pub struct BatchOptions {
    /// Options for every recording (a meta.toml's values take precedence).
    pub power: PowerOptions,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Folder for map.csv and map.png (default: the batch folder).
    pub out_dir: Option<PathBuf>,
    /// Analyse only this share of the sorted subfolders (see [`crate::shard`]).
    pub shard: Option<crate::shard::Shard>,
}

/// The optional `meta.toml` of a recording.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    /// Particle mass, kg.
    pub particle_mass_kg: Option<f64>,
    /// Nominal drive frequency, Hz.
    pub freq_hz: Option<f64>,
    /// Nominal drive amplitude, m.
    pub amplitude_m: Option<f64>,
}

/// One recording of the batch.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BatchRow {
    /// Subfolder name.
    pub recording: String,
    /// Its meta.toml (defaults when absent or unreadable).
    pub meta: Meta,
    /// The analysis, when it succeeded.
    pub report: Option<PowerReport>,
    /// Why it failed.
    pub error: Option<String>,
}

/// What [`analyse_batch`] did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BatchReport {
    /// One row per subfolder, in sorted order.
    pub rows: Vec<BatchRow>,
    /// Number of recordings that failed.
    pub failed: usize,
    /// The map written.
    pub map_csv: PathBuf,
    /// The plot written.
    pub map_plot: PathBuf,
    /// The share analysed, when sharded.
    pub shard: Option<crate::shard::Shard>,
    /// Recordings in the whole batch (all shards).
    pub recordings_total: usize,
}

/// The header of map.csv.
pub const MAP_HEADER: &str = "drive_hz,gamma,power_w,energy_per_cycle_j,efficiency,power_std_w,displacement_amplitude_m,velocity_amplitude_m_s,cycles_used,particle_mass_kg,nominal_freq_hz,nominal_amplitude_m,recording,status,error";

/// Analyses every recording under `dir` (or its share, with
/// [`BatchOptions::shard`]) and writes map.csv and map.png.
///
/// Errors only when `dir` cannot be listed or the outputs cannot be written;
/// failures of single recordings are in the rows.
pub fn analyse_batch(dir: &Path, opts: &BatchOptions) -> Result<BatchReport> {
    let mut subdirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    subdirs.sort();
    if subdirs.is_empty() {
        return Err(Error::file(
            dir,
            "no recordings: expected subfolders holding force.csv and accel.csv",
        ));
    }
    let names: Vec<String> = subdirs.iter().map(|p| recording_name(p)).collect();
    let split = crate::shard::Split::new(
        opts.shard,
        "power --batch",
        names,
        &format!("{:?}", opts.power),
    );
    let mine = split.select(&subdirs);
    let bar = if opts.progress {
        let b = indicatif::ProgressBar::new(mine.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} recordings {elapsed_precise}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let rows: Vec<BatchRow> = mine
        .par_iter()
        .map(|sub| {
            let row = analyse_one(sub, &opts.power);
            bar.inc(1);
            row
        })
        .collect();
    bar.finish_and_clear();
    let out = opts.out_dir.clone().unwrap_or_else(|| dir.to_path_buf());
    crate::io::create_dir(&out)?;
    let map_csv = split.write_table(&out.join("map.csv"), &map_text(&rows))?;
    let map_plot = split.table_path(&out.join("map.png"));
    crate::plot::save(&map_plot, 900, 700, &MapFigure { rows: &rows })?;
    let failed = rows.iter().filter(|r| r.error.is_some()).count();
    Ok(BatchReport {
        rows,
        failed,
        map_csv,
        map_plot,
        shard: opts.shard,
        recordings_total: subdirs.len(),
    })
}

fn recording_name(sub: &Path) -> String {
    sub.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn analyse_one(sub: &Path, base: &PowerOptions) -> BatchRow {
    let recording = recording_name(sub);
    let mut meta = Meta::default();
    let result = (|| -> Result<PowerReport> {
        let meta_path = sub.join("meta.toml");
        if meta_path.exists() {
            let text = std::fs::read_to_string(&meta_path).map_err(|e| Error::io(&meta_path, e))?;
            meta = toml::from_str(&text)
                .map_err(|e| Error::file(&meta_path, e.to_string().trim().to_string()))?;
        }
        let mut opts = base.clone();
        if meta.particle_mass_kg.is_some() {
            opts.particle_mass_kg = meta.particle_mass_kg;
        }
        if meta.freq_hz.is_some() {
            opts.drive_hint_hz = meta.freq_hz;
        }
        let (f, a) = read_recording(&sub.join("force.csv"), Some(&sub.join("accel.csv")), None)?;
        estimate_power(&f, &a, &opts)
    })();
    match result {
        Ok(r) => BatchRow {
            recording,
            meta,
            report: Some(r),
            error: None,
        },
        Err(e) => BatchRow {
            recording,
            meta,
            report: None,
            error: Some(e.to_string()),
        },
    }
}

fn map_text(rows: &[BatchRow]) -> String {
    let opt = |v: Option<f64>| v.map(fmt_f64).unwrap_or_default();
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    let mut out = String::from(MAP_HEADER);
    out.push('\n');
    for r in rows {
        let m = &r.meta;
        let fields: Vec<String> = match &r.report {
            Some(p) => vec![
                fmt_f64(p.drive_hz),
                fmt_f64(p.gamma),
                fmt_f64(p.power_w),
                fmt_f64(p.energy_per_cycle_j),
                opt(p.efficiency),
                opt(p.power_std_w),
                fmt_f64(p.displacement_amplitude_m),
                fmt_f64(p.velocity_amplitude_m_s),
                p.cycles_used.to_string(),
                opt(m.particle_mass_kg),
                opt(m.freq_hz),
                opt(m.amplitude_m),
                r.recording.clone(),
                "ok".into(),
                String::new(),
            ],
            None => {
                let mut v = vec![String::new(); 9];
                v.extend([
                    opt(m.particle_mass_kg),
                    opt(m.freq_hz),
                    opt(m.amplitude_m),
                    r.recording.clone(),
                    "failed".into(),
                    r.error.clone().unwrap_or_default(),
                ]);
                v
            }
        };
        // The csv writer quotes names and messages that hold commas or quotes.
        let _ = w.write_record(&fields);
    }
    let body = w.into_inner().unwrap_or_default();
    out.push_str(&String::from_utf8_lossy(&body));
    out
}

/// Efficiency over drive frequency and Gamma: a scatter coloured by efficiency.
struct MapFigure<'a> {
    rows: &'a [BatchRow],
}

/// A perceptually ordered colour for t in [0, 1] (dark blue to yellow).
fn colour_map(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = t.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    let u = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * u).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

impl Figure for MapFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult {
        let pts: Vec<(f64, f64, Option<f64>)> = self
            .rows
            .iter()
            .filter_map(|r| r.report.as_ref())
            .map(|p| (p.drive_hz, p.gamma, p.efficiency))
            .collect();
        let (main, bar) = root.split_horizontally(760);
        let xr = crate::plot::padded_range(pts.iter().map(|p| p.0));
        let yr = crate::plot::padded_range(pts.iter().map(|p| p.1));
        let e_max = pts
            .iter()
            .filter_map(|p| p.2)
            .fold(0.0f64, f64::max)
            .max(1e-12);
        let mut chart = ChartBuilder::on(&main)
            .caption(
                "damping efficiency over drive frequency and Gamma",
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(xr, yr)
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("drive frequency (Hz)")
            .y_desc("Gamma = X w^2 / g")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(de)?;
        chart
            .draw_series(pts.iter().map(|&(x, y, e)| {
                let c = match e {
                    Some(e) => colour_map(e / e_max).filled(),
                    None => RGBColor(150, 150, 150).filled(),
                };
                Circle::new((x, y), 7, c)
            }))
            .map_err(de)?;
        // Colour bar.
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(50)
            .margin_bottom(52)
            .margin_right(35)
            .margin_left(10)
            .y_label_area_size(55)
            .caption("efficiency", ("sans-serif", 14))
            .build_cartesian_2d(0.0..1.0, 0.0..e_max)
            .map_err(de)?;
        cb.configure_mesh()
            .y_label_formatter(&|v| format!("{v:.2}"))
            .disable_x_axis()
            .disable_x_mesh()
            .disable_y_mesh()
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(de)?;
        cb.draw_series((0..100).map(|i| {
            let (a, b) = (i as f64 / 100.0, (i + 1) as f64 / 100.0);
            Rectangle::new([(0.0, a * e_max), (1.0, b * e_max)], colour_map(a).filled())
        }))
        .map_err(de)?;
        Ok(())
    }
}
