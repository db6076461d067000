//! Speed and accuracy report of the tracker (printed figures, medians).
//!
//! `cargo bench --bench track` prints:
//! * detection speed on 1024 x 1024 frames in memory (decoding excluded), in
//!   megapixels per second, one thread and all threads, with the split
//!   between the coarse Hough stage and the sub-pixel refinement;
//! * end to end from PNG files through `track_frames`, with where the time goes;
//! * recall, precision and RMS errors per frame class of issue 4.
//!
//! Set `GDAMP_BENCH_QUICK=1` for fewer repetitions.

use gdamp::render::frames::{random_discs, render_frame, FrameOptions, GrayFrame, Scene};
use gdamp::track::hough::{detect_circles, detect_circles_reference, Detection, HoughOptions};
use gdamp::track::link::{link_tracks, link_tracks_dense, LinkOptions};
use gdamp::track::score::{score_circles, Circle, Score};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::time::Instant;

fn random_scene(rng: &mut ChaCha8Rng, w: usize, h: usize, r: f64, n: usize, gap: f64) -> Scene {
    Scene {
        width: w,
        height: h,
        discs: random_discs(rng, w, h, r, n, gap),
        outline: None,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn time_median(reps: usize, mut f: impl FnMut()) -> f64 {
    f(); // warm up
    median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn score_frames(frames: &[(GrayFrame, Scene)], ho: &HoughOptions) -> Score {
    let mut s = Score::default();
    for (f, sc) in frames {
        let found: Vec<Circle> = detect_circles(f, ho)
            .unwrap()
            .iter()
            .map(Circle::from)
            .collect();
        let truth: Vec<Circle> = sc.discs.iter().map(Circle::from).collect();
        s.add(&score_circles(&found, &truth, 0.5));
    }
    s
}

fn main() {
    let quick = std::env::var("GDAMP_BENCH_QUICK").is_ok();
    let reps = if quick { 5 } else { 15 };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let fo = FrameOptions {
        noise_sigma: 4.0,
        ..Default::default()
    };
    let n_frames = if quick { 8 } else { 24 };
    println!("threads available: {}", rayon::current_num_threads());
    for (label, n_discs) in [("150 discs r=15", 150usize), ("600 discs r=15", 600)] {
        let frames: Vec<GrayFrame> = (0..n_frames)
            .map(|k| {
                render_frame(
                    &random_scene(&mut rng, 1024, 1024, 15.0, n_discs, 1.0),
                    &fo,
                    k as u64,
                )
                .unwrap()
            })
            .collect();
        let mpx = 1024.0 * 1024.0 / 1e6;
        let full = HoughOptions {
            polarity: Some(gdamp::render::frames::Polarity::Dark),
            ..HoughOptions::fixed(15.0)
        };
        let coarse = HoughOptions {
            refine: false,
            ..full.clone()
        };
        let both = HoughOptions::fixed(15.0);
        let t_full = time_median(reps, || {
            detect_circles(&frames[0], &full).unwrap();
        });
        let t_ref = time_median(reps, || {
            detect_circles_reference(&frames[0], &full).unwrap();
        });
        let t_coarse = time_median(reps, || {
            detect_circles(&frames[0], &coarse).unwrap();
        });
        let t_both = time_median(reps, || {
            detect_circles(&frames[0], &both).unwrap();
        });
        println!("1024x1024, {label}, one thread, in memory (median of {reps}):");
        println!(
            "  detect (dark polarity, refined): {:8.2} ms  {:7.1} MPx/s",
            t_full * 1e3,
            mpx / t_full
        );
        println!(
            "    coarse Hough only:             {:8.2} ms  {:7.1} MPx/s",
            t_coarse * 1e3,
            mpx / t_coarse
        );
        println!(
            "    refinement share:              {:8.2} ms",
            (t_full - t_coarse) * 1e3
        );
        println!(
            "  reference refinement (before):   {:8.2} ms  {:7.1} MPx/s  (refinement {:.2} ms; fast is x{:.2} overall)",
            t_ref * 1e3,
            mpx / t_ref,
            (t_ref - t_coarse) * 1e3,
            t_ref / t_full
        );
        println!(
            "  detect (both polarities):        {:8.2} ms  {:7.1} MPx/s",
            t_both * 1e3,
            mpx / t_both
        );
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let t1 = time_median(3, || {
            one.install(|| {
                frames.par_iter().for_each(|f| {
                    detect_circles(f, &full).unwrap();
                })
            })
        });
        let tn = time_median(3, || {
            frames.par_iter().for_each(|f| {
                detect_circles(f, &full).unwrap();
            })
        });
        println!(
            "  {n_frames} frames, 1 thread:  {:7.1} MPx/s;  all threads: {:7.1} MPx/s  (x{:.2})",
            n_frames as f64 * mpx / t1,
            n_frames as f64 * mpx / tn,
            t1 / tn
        );
    }

    // linking: synthetic detections of beads on noisy straight paths
    for n_beads in [150usize, 600] {
        let mut pos: Vec<(f64, f64, f64, f64)> = (0..n_beads)
            .map(|_| {
                (
                    rng.random_range(0.0..1024.0),
                    rng.random_range(0.0..1024.0),
                    rng.random_range(-4.0..4.0),
                    rng.random_range(-4.0..4.0),
                )
            })
            .collect();
        let n_link = 50;
        let frames: Vec<Vec<Detection>> = (0..n_link)
            .map(|_| {
                pos.iter_mut()
                    .filter_map(|p| {
                        p.0 += p.2 + rng.random_range(-0.3..0.3);
                        p.1 += p.3 + rng.random_range(-0.3..0.3);
                        (rng.random_range(0.0..1.0) > 0.05).then_some(Detection {
                            x_px: p.0,
                            y_px: p.1,
                            r_px: 15.0,
                            score: 1.0,
                            polarity: gdamp::render::frames::Polarity::Dark,
                        })
                    })
                    .collect()
            })
            .collect();
        let lo = LinkOptions::default();
        let ts = time_median(reps, || {
            link_tracks(&frames, &lo);
        });
        let td = time_median(3, || {
            link_tracks_dense(&frames, &lo);
        });
        assert_eq!(link_tracks(&frames, &lo), link_tracks_dense(&frames, &lo));
        println!(
            "linking {n_beads} beads: sparse {:.3} ms/frame, dense Hungarian (before) {:.3} ms/frame (x{:.1}); same tracks",
            ts * 1e3 / n_link as f64,
            td * 1e3 / n_link as f64,
            td / ts
        );
    }

    // end to end from PNG through the pipeline
    let dir = tempfile::tempdir().unwrap();
    let fdir = dir.path().join("frames");
    std::fs::create_dir(&fdir).unwrap();
    for k in 0..n_frames {
        let f = render_frame(
            &random_scene(&mut rng, 1024, 1024, 15.0, 150, 1.0),
            &fo,
            k as u64,
        )
        .unwrap();
        gdamp::track::frames_io::write_png(&fdir.join(format!("{k:06}.png")), &f).unwrap();
    }
    for threads in [1usize, 0] {
        let opts = gdamp::track::TrackOptions {
            hough: HoughOptions {
                polarity: Some(gdamp::render::frames::Polarity::Dark),
                ..HoughOptions::fixed(15.0)
            },
            box_finder: None,
            link: Default::default(),
            fps: 500.0,
            scale_m_per_px: 1e-4,
            origin_px: (0.0, 0.0),
            overlay_dir: None,
            threads,
            chunk_frames: 64,
            progress: false,
        };
        let t = Instant::now();
        let s = gdamp::track::track_frames(&fdir, &dir.path().join("out"), &opts).unwrap();
        let wall = t.elapsed().as_secs_f64();
        println!(
            "end to end from PNG, {} thread(s): {} frames in {:.3} s = {:.1} MPx/s wall; decode {:.3} s, detect {:.3} s, link {:.4} s, write {:.4} s (thread-summed)",
            if threads == 0 { rayon::current_num_threads() } else { 1 },
            s.frames, wall, s.frames as f64 * 1.048576 / wall, s.decode_s, s.detect_s, s.link_s, s.write_s
        );
    }

    // accuracy per frame class (same classes as tests/track_detect.rs, more frames)
    type Class<'a> = (&'a str, Vec<(GrayFrame, Scene)>, HoughOptions);
    let classes: Vec<Class> = vec![
        (
            "clean r=15 contrast 140 noise 4",
            (0..10)
                .map(|k| {
                    let s = random_scene(&mut rng, 512, 512, 15.0, 80, 0.0);
                    (render_frame(&s, &fo, k).unwrap(), s)
                })
                .collect(),
            HoughOptions::fixed(15.0),
        ),
        (
            "8 px motion blur",
            (0..10)
                .map(|k| {
                    let mut s = random_scene(&mut rng, 512, 512, 15.0, 60, 9.0);
                    for d in &mut s.discs {
                        let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                        d.blur_dx_px = 8.0 * a.cos();
                        d.blur_dy_px = 8.0 * a.sin();
                    }
                    (render_frame(&s, &fo, k).unwrap(), s)
                })
                .collect(),
            HoughOptions::fixed(15.0),
        ),
        (
            "hard r=8 contrast 37 noise 6 touching",
            (0..10)
                .map(|k| {
                    let s = random_scene(&mut rng, 512, 512, 8.0, 2000, 0.0);
                    let f = FrameOptions {
                        background: 120.0,
                        contrast: 37.0,
                        noise_sigma: 6.0,
                        ..Default::default()
                    };
                    (render_frame(&s, &f, k).unwrap(), s)
                })
                .collect(),
            HoughOptions::fixed(8.0),
        ),
    ];
    for (name, frames, ho) in &classes {
        let s = score_frames(frames, ho);
        println!("{name}: recall {:.4} precision {:.4} centre RMS {:.4} px radius RMS {:.4} px ({} true)", s.recall(), s.precision(), s.centre_rms_px(), s.radius_rms_px(), s.n_true);
    }
}
