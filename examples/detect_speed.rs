//! Detection speed on 1024 x 1024 frames in memory (decoding excluded), the
//! frames of `benches/track.rs` (150 or 600 dark discs of radius 15 px,
//! contrast 140, noise sigma 4): medians over repetitions, one thread, then
//! all threads (rayon) over a batch of frames.
//!
//! cargo run --release --example detect_speed -- [N_DISCS] [REPS] [coarse|full|reference] [nobatch] [write=DIR]
//!
//! `coarse`: the Hough stage only (no refinement); `reference`: the slow
//! reference refinement; `full` (default): `detect_circles`. `nobatch`
//! skips the all-threads batch (for profiling the one-thread runs).
//! `write=DIR` also writes the 8 frames as `DIR/00000K.png` with their discs
//! in `DIR/truth.csv` (`frame,x_px,y_px,r_px`), for timing other detectors
//! (OpenCV: `scripts/opencv_compare.py DIR`) on exactly these frames.
//!
//! One-thread figures are given twice: from wall-clock time and from the
//! thread's CPU time (Linux `clock_gettime(CLOCK_THREAD_CPUTIME_ID)`), which a
//! loaded machine inflates less (the wall clock also counts the time the
//! thread waits for a core).

use gdamp::render::frames::{random_discs, render_frame, FrameOptions, GrayFrame, Polarity, Scene};
use gdamp::track::frames_io::write_png;
use gdamp::track::hough::{detect_circles, detect_circles_reference, HoughOptions};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::time::Instant;

fn random_scene(rng: &mut ChaCha8Rng, w: usize, r: f64, n: usize, gap: f64) -> Scene {
    Scene {
        width: w,
        height: w,
        discs: random_discs(rng, w, w, r, n, gap),
        outline: None,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// CPU time of the calling thread (s): `clock_gettime(CLOCK_THREAD_CPUTIME_ID)`
/// on Linux (exact, unlike the tick-updated `/proc` counters), else `None`.
fn thread_cpu_s() -> Option<f64> {
    #[cfg(target_os = "linux")]
    {
        #[repr(C)]
        struct Timespec {
            tv_sec: i64,
            tv_nsec: i64,
        }
        extern "C" {
            fn clock_gettime(clk: i32, ts: *mut Timespec) -> i32;
        }
        const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
        let mut ts = Timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes one timespec through a valid pointer
        let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        (rc == 0).then_some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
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
    let scenes: Vec<Scene> = (0..8)
        .map(|_| random_scene(&mut rng, 1024, 15.0, n_discs, 1.0))
        .collect();
    let frames: Vec<GrayFrame> = scenes
        .iter()
        .zip(0u64..)
        .map(|(s, k)| render_frame(s, &fo, k))
        .collect::<Result<_, _>>()?;
    if let Some(dir) = args.iter().find_map(|a| a.strip_prefix("write=")) {
        let dir = std::path::Path::new(dir);
        std::fs::create_dir_all(dir)?;
        let mut truth = String::from("frame,x_px,y_px,r_px\n");
        for (k, (s, f)) in scenes.iter().zip(&frames).enumerate() {
            write_png(&dir.join(format!("{k:06}.png")), f)?;
            for d in &s.discs {
                truth += &format!("{k},{},{},{}\n", d.x_px, d.y_px, d.r_px);
            }
        }
        std::fs::write(dir.join("truth.csv"), truth)?;
        println!(
            "wrote {} frames and truth.csv to {}",
            frames.len(),
            dir.display()
        );
    }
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
    let (mut times, mut cpu) = (Vec::new(), Vec::new());
    detect(&frames[0])?; // warm up
    for k in 0..reps {
        let f = &frames[k % frames.len()];
        let c0 = thread_cpu_s();
        let t = Instant::now();
        found = detect(f)?.len();
        times.push(t.elapsed().as_secs_f64());
        if let (Some(a), Some(b)) = (c0, thread_cpu_s()) {
            cpu.push(b - a);
        }
    }
    let t1 = median(times);
    let c1 = if cpu.is_empty() {
        f64::NAN
    } else {
        median(cpu)
    };
    println!(
        "{mode}, {n_discs} discs: one thread {:.2} ms/frame = {:.1} MPx/s wall, {:.2} ms = {:.1} MPx/s CPU time (medians of {reps}; {found} found in the last)",
        t1 * 1e3,
        mpx / t1,
        c1 * 1e3,
        mpx / c1
    );
    // BEGIN stages (cut by scripts/detect_speed_compare.sh for older trees)
    if mode != "reference" {
        // where the time goes: median ms per stage (CPU time on Linux)
        let mut per: Vec<(&str, Vec<f64>)> = Vec::new();
        for k in 0..reps {
            let f = &frames[k % frames.len()];
            for (name, dt) in gdamp::track::hough::detect_stage_times(f, &opts)? {
                match per.iter_mut().find(|p| p.0 == name) {
                    Some(p) => p.1.push(dt),
                    None => per.push((name, vec![dt])),
                }
            }
        }
        let line: Vec<String> = per
            .into_iter()
            .map(|(name, v)| format!("{name} {:.3}", median(v) * 1e3))
            .collect();
        println!("  stages (CPU ms, medians): {}", line.join(", "));
    }
    // END stages
    if args.iter().skip(3).any(|s| s == "nobatch") {
        return Ok(());
    }
    let batch: Vec<&GrayFrame> = (0..4).flat_map(|_| frames.iter()).collect();
    let mut tb = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        batch.par_iter().try_for_each(|f| detect(f).map(|_| ()))?;
        tb.push(t.elapsed().as_secs_f64());
    }
    let tn = median(tb) / batch.len() as f64;
    println!(
        "  {} threads over {} frames: {:.1} MPx/s wall (x{:.2} vs one thread's wall)",
        rayon::current_num_threads(),
        batch.len(),
        mpx / tn,
        t1 / tn
    );
    Ok(())
}
