//! `gdamp render SIMDIR --out FRAMES/`: camera frames of a simulation run.

use clap::Args;
use gdamp::render::frames::{render_run, FrameOptions, Polarity, RenderOptions};
use std::path::PathBuf;

/// Disc/background polarity on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum PolarityArg {
    /// Dark beads and walls on a light background.
    Dark,
    /// Light beads and walls on a dark background.
    Bright,
}

impl From<PolarityArg> for Polarity {
    fn from(p: PolarityArg) -> Self {
        match p {
            PolarityArg::Dark => Polarity::Dark,
            PolarityArg::Bright => Polarity::Bright,
        }
    }
}

#[derive(Debug, Args)]
pub struct Cmd {
    /// Simulation output folder (run.json, trajectory.csv, particles.csv).
    #[arg(value_name = "SIMDIR")]
    pub sim_dir: PathBuf,
    /// Output folder for frames, camera.toml, truth.csv and box_truth.csv.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Frame rate (frames per second); default: the experiment's camera.fps.
    #[arg(long, value_name = "HZ")]
    pub fps: Option<f64>,
    /// Image scale (metres per pixel); default: the experiment's camera.scale_m_per_px.
    #[arg(long, value_name = "M")]
    pub scale_m_per_px: Option<f64>,
    /// Exposure time; moving objects blur over it (s).
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    pub exposure_s: f64,
    /// Polarity of beads and walls against the background.
    #[arg(long, value_enum, default_value = "dark")]
    pub polarity: PolarityArg,
    /// Background grey level (8-bit scale).
    #[arg(long, value_name = "LEVEL", default_value_t = 200.0)]
    pub background: f64,
    /// Object-to-background contrast (8-bit grey levels).
    #[arg(long, value_name = "LEVELS", default_value_t = 140.0)]
    pub contrast: f64,
    /// Uneven illumination: relative brightness change from left to right edge.
    #[arg(
        long,
        value_name = "FRACTION",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    pub illumination: f64,
    /// Relative brightness loss in the corners (radial fall-off).
    #[arg(long, value_name = "FRACTION", default_value_t = 0.0)]
    pub vignetting: f64,
    /// Gaussian noise standard deviation (8-bit grey levels).
    #[arg(long, value_name = "LEVELS", default_value_t = 4.0)]
    pub noise_sigma: f64,
    /// Seed of the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Bits per pixel of the PNG frames (8 or 16).
    #[arg(long, default_value_t = 8, value_parser = parse_bits)]
    pub bits: u8,
    /// Thickness of the box walls as drawn (m).
    #[arg(long, value_name = "M", default_value_t = 0.005)]
    pub wall_m: f64,
    /// Depth cue: the farthest beads show this fraction less contrast than the nearest.
    #[arg(long, value_name = "FRACTION", default_value_t = 0.5)]
    pub depth_shading: f64,
    /// Render only the first S seconds of the run.
    #[arg(long, value_name = "S")]
    pub duration_s: Option<f64>,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

fn parse_bits(s: &str) -> Result<u8, String> {
    match s {
        "8" => Ok(8),
        "16" => Ok(16),
        _ => Err(format!("expected 8 or 16, got `{s}`")),
    }
}

pub fn run(a: Cmd) -> anyhow::Result<()> {
    let opts = RenderOptions {
        fps: a.fps,
        scale_m_per_px: a.scale_m_per_px,
        exposure_s: a.exposure_s,
        frame: FrameOptions {
            background: a.background,
            contrast: a.contrast,
            polarity: a.polarity.into(),
            illumination_gradient: a.illumination,
            vignetting: a.vignetting,
            noise_sigma: a.noise_sigma,
            seed: a.seed,
            bits: a.bits,
        },
        wall_m: a.wall_m,
        depth_shading: a.depth_shading,
        duration_s: a.duration_s,
        threads: a.threads,
        progress: !a.json,
        ..Default::default()
    };
    let s = render_run(&a.sim_dir, &a.out, &opts)?;
    if a.json {
        super::print_json(&s)?;
    } else {
        println!(
            "rendered {} frames of {}x{} px (bead radius {:.2} px, {} fps, {} m/px) into {}",
            s.frames,
            s.width_px,
            s.height_px,
            s.bead_radius_px,
            s.fps,
            s.scale_m_per_px,
            a.out.display()
        );
    }
    Ok(())
}
