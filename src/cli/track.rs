//! `gdamp track FRAMES/ --out DIR`: beads and box in every frame, linked.

use super::render::PolarityArg;
use anyhow::Context;
use clap::Args;
use gdamp::render::frames::Polarity;
use gdamp::track::frames_io::Camera;
use gdamp::track::link::LinkOptions;
use gdamp::track::walls::BoxOptions;
use gdamp::track::{track_frames, HoughOptions, TrackOptions};
use std::path::PathBuf;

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
    /// Folder of frames (PNG, TIFF, BMP, JPEG), sorted by the numbers in their names.
    #[arg(value_name = "FRAMES")]
    pub frames: PathBuf,
    /// Output folder for detections.csv, tracks.csv, box.csv, trajectory.csv.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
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
    /// Do not look for the box.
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

pub fn run(a: Cmd) -> anyhow::Result<()> {
    let cam_path = a.frames.join("camera.toml");
    let cam = if cam_path.exists() {
        Some(Camera::read(&cam_path)?)
    } else {
        None
    };
    let need = |flag: &str| {
        anyhow::anyhow!(
            "{flag} is needed: {} has no camera.toml",
            a.frames.display()
        )
    };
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
        overlay_dir: a.overlay.clone(),
        threads: a.threads,
        chunk_frames: 64,
        progress: !a.json,
    };
    let s = track_frames(&a.frames, &a.out, &opts)
        .with_context(|| format!("tracking {}", a.frames.display()))?;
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
