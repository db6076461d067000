//! Detection speed on 1024 x 1024 frames in memory (decoding excluded), the
//! frames of `benches/track.rs` (150 or 600 dark discs of radius 15 px,
//! contrast 140, noise sigma 4): medians over repetitions, one thread, then
//! all threads (rayon) over a batch of frames.
//!
//! cargo run --release --example detect_speed -- [N_DISCS] [REPS] [coarse|full|reference]
//!
//! `coarse`: the Hough stage only (no refinement); `reference`: the slow
//! reference refinement; `full` (default): `detect_circles`.

use gdamp::render::frames::{render_frame, Disc, FrameOptions, GrayFrame, Polarity, Scene};
use gdamp::track::hough::{detect_circles, detect_circles_reference, HoughOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::time::Instant;

fn random_scene(rng: &mut ChaCha8Rng, w: usize, r: f64, n: usize, gap: f64) -> Scene {
    let mut v: Vec<Disc> = Vec::new();
    let mut tries = 0;
    while v.len() < n && tries < 200_000 {
        tries += 1;
        let x = rng.random_range(r + 2.0..w as f64 - r - 3.0);
        let y = rng.random_range(r + 2.0..w as f64 - r - 3.0);
        if v.iter()
            .all(|d| (d.x_px - x).hypot(d.y_px - y) >= 2.0 * r + gap)
        {
            v.push(Disc::new(x, y, r));
        }
    }
    Scene {
        width: w,
        height: w,
        discs: v,
        outline: None,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n_discs: usize = args.first().map_or(Ok(150), |s| s.parse())?;
    let reps: usize = args.get(1).map_or(Ok(21), |s| s.parse())?;
    let mode = args.get(2).map_or("full", |s| s.as_str()).to_string();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let fo = FrameOptions {
        noise_sigma: 4.0,
        ..Default::default()
    };
    let frames: Vec<GrayFrame> = (0..8)
        .map(|k| render_frame(&random_scene(&mut rng, 1024, 15.0, n_discs, 1.0), &fo, k))
        .collect::<Result<_, _>>()?;
    let opts = HoughOptions {
        polarity: Some(Polarity::Dark),
        refine: mode != "coarse",
        ..HoughOptions::fixed(15.0)
    };
    let detect = |f: &GrayFrame| {
        if mode == "reference" {
            detect_circles_reference(f, &opts)
        } else {
            detect_circles(f, &opts)
        }
    };
    let mpx = 1024.0 * 1024.0 / 1e6;
    let mut found = 0;
    let mut times = Vec::new();
    for k in 0..reps {
        let f = &frames[k % frames.len()];
        let t = Instant::now();
        found = detect(f)?.len();
        times.push(t.elapsed().as_secs_f64());
    }
    let t1 = median(times);
    println!(
        "{mode}, {n_discs} discs: one thread {:.2} ms/frame = {:.1} MPx/s (median of {reps}; {found} found in the last)",
        t1 * 1e3,
        mpx / t1
    );
    let batch: Vec<&GrayFrame> = (0..4).flat_map(|_| frames.iter()).collect();
    let mut tb = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        batch.par_iter().try_for_each(|f| detect(f).map(|_| ()))?;
        tb.push(t.elapsed().as_secs_f64());
    }
    let tn = median(tb) / batch.len() as f64;
    println!(
        "  {} threads over {} frames: {:.1} MPx/s (x{:.2} vs one thread)",
        rayon::current_num_threads(),
        batch.len(),
        mpx / tn,
        t1 / tn
    );
    Ok(())
}
