//! Writes a long run of synthetic camera frames for the tracker's memory and
//! speed checks: `N` PNG frames of `W x H` px (default 1000 x 1000) showing
//! 120 dark beads of radius 15 px that drift and bounce inside the frame,
//! with Gaussian noise, plus the `camera.toml` that `gdamp track` reads.
//!
//! cargo run --release --example synth_frames -- DIR N [W H]
//!
//! Used by `scripts/track_memory.sh` (peak RSS of `gdamp track` against the
//! number of frames).

use gdamp::render::frames::{render_frame, Disc, FrameOptions, Polarity, Scene};
use gdamp::track::frames_io::{write_png, Camera};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: synth_frames DIR N [W H]";
    let dir = PathBuf::from(args.first().ok_or_else(|| anyhow::anyhow!(usage))?);
    let n: usize = args.get(1).ok_or_else(|| anyhow::anyhow!(usage))?.parse()?;
    let w: usize = args.get(2).map_or(Ok(1000), |s| s.parse())?;
    let h: usize = args.get(3).map_or(Ok(1000), |s| s.parse())?;
    let r = 15.0;
    std::fs::create_dir_all(&dir)?;
    // beads on a coarse grid (never overlapping), each on its own small
    // Lissajous orbit around its grid point
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let pitch = 3.0 * r + 10.0;
    let mut beads = Vec::new();
    let mut y = pitch / 2.0;
    while y + pitch / 2.0 <= h as f64 && beads.len() < 120 {
        let mut x = pitch / 2.0;
        while x + pitch / 2.0 <= w as f64 && beads.len() < 120 {
            let fx: f64 = rng.random_range(0.005..0.03);
            let fy: f64 = rng.random_range(0.005..0.03);
            let ph: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            beads.push((x, y, fx, fy, ph));
            x += pitch;
        }
        y += pitch;
    }
    let amp = 0.5 * (pitch - 2.0 * r) - 1.0;
    let fo = FrameOptions {
        noise_sigma: 4.0,
        ..Default::default()
    };
    (0..n)
        .into_par_iter()
        .try_for_each(|k| -> anyhow::Result<()> {
            let t = k as f64;
            let discs = beads
                .iter()
                .map(|&(x, y, fx, fy, ph)| {
                    let a = std::f64::consts::TAU;
                    Disc::new(
                        x + amp * (a * fx * t + ph).sin(),
                        y + amp * (a * fy * t).cos(),
                        r,
                    )
                })
                .collect();
            let scene = Scene {
                width: w,
                height: h,
                discs,
                outline: None,
            };
            let f = render_frame(&scene, &fo, k as u64)?;
            write_png(&dir.join(format!("{k:06}.png")), &f)?;
            Ok(())
        })?;
    Camera {
        fps: 1000.0,
        scale_m_per_px: 1e-4,
        origin_x_px: 0.0,
        origin_y_px: 0.0,
        polarity: Polarity::Dark,
        bead_radius_px: r,
        width_px: Some(w),
        height_px: Some(h),
        bits: Some(8),
        exposure_s: None,
    }
    .write(&dir.join("camera.toml"))?;
    println!(
        "{n} frames of {w}x{h} px, {} beads, in {}",
        beads.len(),
        dir.display()
    );
    Ok(())
}
