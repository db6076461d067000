//! `gdamp track FRAMES/ --out DIR`: beads and box in every frame, linked.
//!
//! Several folders (`gdamp track A/ B/ C/ --out DIR`) are tracked one after
//! the other, sorted by folder name, each into `DIR/<folder name>/`, with one
//! row per folder in `DIR/folders.csv`; `--shard I/N` tracks only share I of
//! N of them (and writes `DIR/folders.shard-I-of-N.csv`; `gdamp merge
//! DIR/folders.csv` joins the shares). One folder without `--shard` writes
//! straight into DIR, as it always did.

use super::render::PolarityArg;
use anyhow::Context;
use clap::Args;
use gdamp::render::frames::Polarity;
use gdamp::track::frames_io::Camera;
use gdamp::track::link::LinkOptions;
use gdamp::track::walls::BoxOptions;
use gdamp::track::{track_frames, HoughOptions, TrackOptions};
use std::path::{Path, PathBuf};

/// Which disc polarities to look for.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum PolarityChoice {
    /// Dark discs on a light background.
    Dark,
    /// Light discs on a dark background.
    Bright,
    /// Both.
    Both,
}

#[derive(Debug, Args)]
pub struct Cmd {
    /// Folder of frames (PNG, TIFF, BMP, JPEG), sorted by the numbers in their names;
    /// several folders are each tracked into DIR/<folder name>/.
    #[arg(value_name = "FRAMES", required = true, num_args = 1..)]
    pub frames: Vec<PathBuf>,
    /// Output folder for detections.csv, tracks.csv, box.csv, trajectory.csv.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Track only share I of N (0-based) of the FRAMES folders sorted by name, each into
    /// DIR/<folder name>/, listed in DIR/folders.shard-I-of-N.csv; `gdamp merge` joins the lists.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<gdamp::shard::Shard>,
    /// Frame rate (frames per second); default: FRAMES/camera.toml.
    #[arg(long, value_name = "HZ")]
    pub fps: Option<f64>,
    /// Image scale (metres per pixel); default: FRAMES/camera.toml.
    #[arg(long, value_name = "M")]
    pub scale_m_per_px: Option<f64>,
    /// Bead radius (px); default: FRAMES/camera.toml.
    #[arg(long, value_name = "R", conflicts_with = "radius_range_px")]
    pub radius_px: Option<f64>,
    /// Range of bead radii A:B (px); each disc's radius is estimated.
    #[arg(long, value_name = "A:B", value_parser = parse_range)]
    pub radius_range_px: Option<(f64, f64)>,
    /// Image position X,Y of the lab origin (px); default: camera.toml, else 0,0.
    #[arg(long, value_name = "X,Y", value_parser = parse_pair, allow_hyphen_values = true)]
    pub origin_px: Option<(f64, f64)>,
    /// Disc polarity; default: camera.toml, else both.
    #[arg(long, value_enum)]
    pub polarity: Option<PolarityChoice>,
    /// Gradient magnitude threshold (grey levels per px); default: automatic from the noise.
    #[arg(long, value_name = "LEVELS_PER_PX")]
    pub edge_threshold: Option<f64>,
    /// A circle needs this fraction of its circumference in votes.
    #[arg(long, value_name = "FRACTION", default_value_t = 0.3)]
    pub min_votes: f64,
    /// Largest move of a bead between frames (px); default: the bead radius.
    #[arg(long, value_name = "PX")]
    pub max_step_px: Option<f64>,
    /// Frames a bead may go missing before its track ends.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub max_gap_frames: usize,
    /// Do not look for the box. (Where the box is found, circles whose centres
    /// lie outside its interior, on or beyond the walls, are dropped and
    /// counted as `detections_outside_box` in the --json summary.)
    #[arg(long)]
    pub no_box: bool,
    /// Polarity of the box walls; default: that of the beads (dark if both).
    #[arg(long, value_enum)]
    pub box_polarity: Option<PolarityArg>,
    /// Write frames with the detections drawn on them into this folder.
    #[arg(long, value_name = "DIR")]
    pub overlay: Option<PathBuf>,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let [a, b] = super::parse_numbers(s, ':', "A:B in px")?;
    if !(a > 0.0 && b >= a) {
        return Err(format!("expected 0 < A <= B, got {a}:{b}"));
    }
    Ok((a, b))
}

fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let [a, b] = super::parse_numbers(s, ',', "X,Y in px")?;
    Ok((a, b))
}

/// The options for tracking `frames` (its camera.toml fills in unset flags),
/// and the radius range looked for (px).
fn options_for(
    a: &Cmd,
    frames: &Path,
    overlay: Option<PathBuf>,
) -> anyhow::Result<(TrackOptions, (f64, f64))> {
    let cam_path = frames.join("camera.toml");
    let cam = if cam_path.exists() {
        Some(Camera::read(&cam_path)?)
    } else {
        None
    };
    let need =
        |flag: &str| anyhow::anyhow!("{flag} is needed: {} has no camera.toml", frames.display());
    let fps = a
        .fps
        .or(cam.as_ref().map(|c| c.fps))
        .ok_or_else(|| need("--fps"))?;
    let scale = a
        .scale_m_per_px
        .or(cam.as_ref().map(|c| c.scale_m_per_px))
        .ok_or_else(|| need("--scale-m-per-px"))?;
    let (rmin, rmax) = match (a.radius_px, a.radius_range_px) {
        (Some(r), _) => (r, r),
        (None, Some(rr)) => rr,
        (None, None) => {
            let r = cam
                .as_ref()
                .map(|c| c.bead_radius_px)
                .ok_or_else(|| need("--radius-px R or --radius-range-px A:B"))?;
            (r, r)
        }
    };
    let polarity = match a.polarity {
        Some(PolarityChoice::Dark) => Some(Polarity::Dark),
        Some(PolarityChoice::Bright) => Some(Polarity::Bright),
        Some(PolarityChoice::Both) => None,
        None => cam.as_ref().map(|c| c.polarity),
    };
    let origin = a
        .origin_px
        .or(cam.as_ref().map(|c| (c.origin_x_px, c.origin_y_px)))
        .unwrap_or((0.0, 0.0));
    let mut hough = HoughOptions::range(rmin, rmax);
    hough.polarity = polarity;
    hough.edge_threshold = a.edge_threshold;
    hough.min_votes_fraction = a.min_votes;
    let box_polarity = a
        .box_polarity
        .map(Polarity::from)
        .or(polarity)
        .unwrap_or(Polarity::Dark);
    let opts = TrackOptions {
        hough,
        box_finder: (!a.no_box).then_some(BoxOptions {
            polarity: box_polarity,
            ..Default::default()
        }),
        link: LinkOptions {
            max_step_px: a.max_step_px.unwrap_or(rmax),
            max_gap_frames: a.max_gap_frames,
        },
        fps,
        scale_m_per_px: scale,
        origin_px: origin,
        overlay_dir: overlay,
        threads: a.threads,
        chunk_frames: 64,
        progress: !a.json,
    };
    Ok((opts, (rmin, rmax)))
}

pub fn run(a: Cmd) -> anyhow::Result<()> {
    if a.frames.len() > 1 || a.shard.is_some() {
        return run_folders(a);
    }
    let frames = &a.frames[0];
    let (opts, (rmin, rmax)) = options_for(&a, frames, a.overlay.clone())?;
    let s = track_frames(frames, &a.out, &opts)
        .with_context(|| format!("tracking {}", frames.display()))?;
    for f in &s.failures {
        eprintln!("gdamp: warning: skipped frame {f}");
    }
    if s.detections == 0 {
        eprintln!(
            "gdamp: warning: no circles found in {} frames (radius {rmin}:{rmax} px)",
            s.frames - s.frames_failed
        );
    }
    if a.json {
        super::print_json(&serde_json::json!({
            "frames": s.frames,
            "frames_failed": s.frames_failed,
            "detections": s.detections,
            "detections_outside_box": s.detections_outside_box,
            "tracks": s.tracks,
            "frames_with_box": s.frames_with_box,
            "decode_s": s.decode_s,
            "detect_s": s.detect_s,
            "link_s": s.link_s,
            "write_s": s.write_s,
            "detect_mpx_per_s": s.detect_mpx_per_s,
            "wall_s": s.wall_s,
            "failures": s.failures,
        }))?;
    } else {
        println!(
            "{} frames ({} failed): {} detections, {} tracks, box in {} frames; detection {:.0} MPx/s per thread; written to {}",
            s.frames,
            s.frames_failed,
            s.detections,
            s.tracks,
            s.frames_with_box,
            s.detect_mpx_per_s,
            a.out.display()
        );
    }
    if s.frames_failed > 0 {
        return Err(crate::ExitStatus(
            1,
            format!(
                "{} of {} frames could not be read",
                s.frames_failed, s.frames
            ),
        )
        .into());
    }
    Ok(())
}

/// The header of `folders.csv`, one row per folder of a multi-folder run.
const FOLDERS_HEADER: &str =
    "folder,frames,frames_failed,detections,tracks,frames_with_box,status,error";

/// `gdamp track A/ B/ ... --out DIR [--shard I/N]`: each folder into DIR/<name>/.
fn run_folders(a: Cmd) -> anyhow::Result<()> {
    let name_of = |p: &Path| {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| anyhow::anyhow!("{}: not a folder name", p.display()))
    };
    let mut folders: Vec<(String, PathBuf)> = a
        .frames
        .iter()
        .map(|p| Ok((name_of(p)?, p.clone())))
        .collect::<anyhow::Result<_>>()?;
    folders.sort();
    for w in folders.windows(2) {
        if w[0].0 == w[1].0 {
            anyhow::bail!(
                "{} and {} would both be tracked into {}: folder names must differ",
                w[0].1.display(),
                w[1].1.display(),
                a.out.join(&w[0].0).display()
            );
        }
    }
    let names: Vec<String> = folders.iter().map(|f| f.0.clone()).collect();
    // every flag but --shard, --json and --threads shapes the outputs
    let settings = format!(
        "{:?} {:?} {:?} {:?} {:?} {:?} {} {:?} {} {} {:?} {:?}",
        a.fps,
        a.scale_m_per_px,
        a.radius_px,
        a.radius_range_px,
        a.origin_px,
        a.polarity,
        a.edge_threshold.map_or("auto".into(), |t| t.to_string()),
        a.max_step_px,
        a.min_votes,
        a.max_gap_frames,
        (a.no_box, a.box_polarity),
        a.overlay
    );
    let split = gdamp::shard::Split::new(a.shard, "track", names, &settings);
    let mine = split.select(&folders);
    let mut rows = Vec::with_capacity(mine.len());
    let mut failed = 0;
    let mut frames_failed = 0;
    let mut csv = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    for (name, dir) in mine {
        let out = a.out.join(name);
        let overlay = a.overlay.as_ref().map(|o| o.join(name));
        let result = options_for(&a, dir, overlay).and_then(|(opts, _)| {
            track_frames(dir, &out, &opts).with_context(|| format!("tracking {}", dir.display()))
        });
        let record: Vec<String> = match &result {
            Ok(s) => {
                for f in &s.failures {
                    eprintln!("gdamp: warning: {name}: skipped frame {f}");
                }
                frames_failed += s.frames_failed;
                vec![
                    name.clone(),
                    s.frames.to_string(),
                    s.frames_failed.to_string(),
                    s.detections.to_string(),
                    s.tracks.to_string(),
                    s.frames_with_box.to_string(),
                    "ok".into(),
                    String::new(),
                ]
            }
            Err(e) => {
                failed += 1;
                let msg = format!("{e:#}");
                eprintln!("gdamp: {name}: failed: {msg}");
                let mut v = vec![name.clone()];
                v.extend(std::iter::repeat_n(String::new(), 5));
                v.extend(["failed".into(), msg]);
                v
            }
        };
        csv.write_record(&record)?;
        rows.push(match result {
            Ok(s) => serde_json::json!({
                "folder": name, "status": "ok", "out": out,
                "frames": s.frames, "frames_failed": s.frames_failed,
                "detections": s.detections, "tracks": s.tracks,
                "detections_outside_box": s.detections_outside_box,
                "frames_with_box": s.frames_with_box, "wall_s": s.wall_s,
            }),
            Err(e) => serde_json::json!({
                "folder": name, "status": "failed", "error": format!("{e:#}"),
            }),
        });
    }
    let mut text = format!("{FOLDERS_HEADER}\n");
    text.push_str(&String::from_utf8_lossy(&csv.into_inner()?));
    gdamp::io::create_dir(&a.out)?;
    let table = split.write_table(&a.out.join("folders.csv"), &text)?;
    if a.json {
        super::print_json(&serde_json::json!({
            "folders": mine.len(),
            "folders_total": folders.len(),
            "shard": a.shard.map(|s| s.to_string()),
            "failed": failed,
            "frames_failed": frames_failed,
            "folders_csv": table,
            "rows": rows,
        }))?;
    } else {
        println!(
            "{} folders{} ({} failed); wrote {}",
            mine.len(),
            a.shard
                .map(|s| format!(" of {} (shard {s})", folders.len()))
                .unwrap_or_default(),
            failed,
            table.display()
        );
    }
    if failed > 0 || frames_failed > 0 {
        return Err(crate::ExitStatus(
            1,
            format!(
                "{failed} of {} folders failed, {frames_failed} frames could not be read",
                mine.len()
            ),
        )
        .into());
    }
    Ok(())
}
