//! Round trip render -> detect on frames whose truth is known, scored by
//! Hungarian matching within half a radius (issue 4's frame classes).

use gdamp::render::frames::{
    random_discs, render_frame, visible_fractions, Disc, FrameOptions, Polarity, Scene,
};
use gdamp::track::hough::{detect_circles, fast_accumulator, reference_accumulator, HoughOptions};
use gdamp::track::score::{score_circles, Circle, Score};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Discs on a jittered hexagonal lattice with rim gaps in [0, gap_max] px:
/// most of them touch or nearly touch their neighbours.
fn packed_discs(rng: &mut ChaCha8Rng, w: usize, h: usize, r: f64, gap_max: f64) -> Vec<Disc> {
    let mut v: Vec<Disc> = Vec::new();
    let pitch = 2.0 * r + 0.5 * gap_max;
    let mut row = 0;
    let mut y = r + 3.0;
    while y < h as f64 - r - 3.0 {
        let mut x = r + 3.0 + if row % 2 == 1 { 0.5 * pitch } else { 0.0 };
        while x < w as f64 - r - 3.0 {
            let (jx, jy) = (
                rng.random_range(-0.5..0.5) * 0.5 * gap_max,
                rng.random_range(-0.5..0.5) * 0.5 * gap_max,
            );
            let (cx, cy) = (x + jx, y + jy);
            if v.iter()
                .all(|d| (d.x_px - cx).hypot(d.y_px - cy) >= 2.0 * r)
            {
                v.push(Disc::new(cx, cy, r));
            }
            x += pitch;
        }
        y += pitch * 0.866;
        row += 1;
    }
    v
}

fn run_class(scenes: &[Scene], fo: &FrameOptions, ho: &HoughOptions) -> Score {
    let mut total = Score::default();
    for (k, s) in scenes.iter().enumerate() {
        let f = render_frame(s, fo, k as u64).unwrap();
        let found: Vec<Circle> = detect_circles(&f, ho)
            .unwrap()
            .iter()
            .map(Circle::from)
            .collect();
        let truth: Vec<Circle> = s.discs.iter().map(Circle::from).collect();
        total.add(&score_circles(&found, &truth, 0.5));
    }
    eprintln!(
        "recall {:.4} precision {:.4} centre_rms {:.4} px radius_rms {:.4} px (true {}, found {})",
        total.recall(),
        total.precision(),
        total.centre_rms_px(),
        total.radius_rms_px(),
        total.n_true,
        total.n_found
    );
    total
}

#[test]
fn clean_frames_meet_targets() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let scenes: Vec<Scene> = (0..6)
        .map(|_| Scene {
            width: 400,
            height: 300,
            discs: random_discs(&mut rng, 400, 300, 15.0, 40, 0.0),
            outline: None,
        })
        .collect();
    let fo = FrameOptions {
        background: 200.0,
        contrast: 140.0,
        noise_sigma: 4.0,
        seed: 5,
        ..Default::default()
    };
    let s = run_class(&scenes, &fo, &HoughOptions::fixed(15.0));
    assert!(s.n_true > 150);
    assert!(s.recall() >= 0.995 && s.precision() >= 0.995, "{s:?}");
    assert!(
        s.centre_rms_px() <= 0.05,
        "centre RMS {}",
        s.centre_rms_px()
    );
    assert!(s.radius_rms_px() <= 0.1, "radius RMS {}", s.radius_rms_px());
}

#[test]
fn clean_frames_radius_range_estimates_radius() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let scenes: Vec<Scene> = (0..3)
        .map(|_| {
            let mut d = random_discs(&mut rng, 400, 300, 16.0, 30, 1.0);
            for x in &mut d {
                x.r_px = rng.random_range(12.0..16.0);
            }
            Scene {
                width: 400,
                height: 300,
                discs: d,
                outline: None,
            }
        })
        .collect();
    let fo = FrameOptions {
        noise_sigma: 4.0,
        ..Default::default()
    };
    let s = run_class(&scenes, &fo, &HoughOptions::range(11.0, 17.0));
    assert!(s.recall() >= 0.98 && s.precision() >= 0.98, "{s:?}");
    assert!(s.centre_rms_px() <= 0.1, "centre RMS {}", s.centre_rms_px());
    assert!(
        s.radius_rms_px() <= 0.15,
        "radius RMS {}",
        s.radius_rms_px()
    );
}

#[test]
fn motion_blur_8px() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let scenes: Vec<Scene> = (0..5)
        .map(|_| {
            let mut d = random_discs(&mut rng, 400, 300, 15.0, 30, 9.0);
            for x in &mut d {
                let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                x.blur_dx_px = 8.0 * a.cos();
                x.blur_dy_px = 8.0 * a.sin();
            }
            Scene {
                width: 400,
                height: 300,
                discs: d,
                outline: None,
            }
        })
        .collect();
    let fo = FrameOptions {
        noise_sigma: 4.0,
        ..Default::default()
    };
    let s = run_class(&scenes, &fo, &HoughOptions::fixed(15.0));
    assert!(s.recall() >= 0.99, "{s:?}");
    assert!(s.centre_rms_px() <= 0.2, "centre RMS {}", s.centre_rms_px());
}

#[test]
fn hard_frames_touching_low_contrast() {
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let scenes: Vec<Scene> = (0..4)
        .map(|_| Scene {
            width: 320,
            height: 240,
            discs: packed_discs(&mut rng, 320, 240, 8.0, 1.0),
            outline: None,
        })
        .collect();
    let touching: usize = scenes
        .iter()
        .map(|s| {
            s.discs
                .iter()
                .filter(|d| {
                    s.discs.iter().any(|o| {
                        o != *d && (o.x_px - d.x_px).hypot(o.y_px - d.y_px) < 2.0 * 8.0 + 0.6
                    })
                })
                .count()
        })
        .sum();
    let n: usize = scenes.iter().map(|s| s.discs.len()).sum();
    assert!(touching * 2 > n, "most discs touch: {touching} of {n}");
    let fo = FrameOptions {
        background: 120.0,
        contrast: 37.0,
        noise_sigma: 6.0,
        ..Default::default()
    };
    let s = run_class(&scenes, &fo, &HoughOptions::fixed(8.0));
    assert!(s.recall() >= 0.98 && s.precision() >= 0.98, "{s:?}");
    assert!(s.centre_rms_px() <= 0.2, "centre RMS {}", s.centre_rms_px());
}

#[test]
fn fast_accumulator_equals_brute_force_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for (bits, radius) in [
        (8u8, HoughOptions::fixed(9.0)),
        (16, HoughOptions::range(7.0, 11.0)),
    ] {
        let s = Scene {
            width: 160,
            height: 120,
            discs: random_discs(&mut rng, 160, 120, 9.0, 12, 0.0),
            outline: None,
        };
        let fo = FrameOptions {
            bits,
            noise_sigma: 5.0,
            ..Default::default()
        };
        let f = render_frame(&s, &fo, 1).unwrap();
        for pol in [Polarity::Dark, Polarity::Bright] {
            let (pf, af) = fast_accumulator(&f, &radius, pol).unwrap();
            let (pr, ar) = reference_accumulator(&f, &radius, pol).unwrap();
            assert_eq!(af.len(), ar.len());
            assert!(
                af.iter().zip(&ar).all(|(&a, &b)| a as u32 == b),
                "vote maps differ"
            );
            assert_eq!(pf, pr, "peaks differ");
            if pol == Polarity::Dark {
                assert!(pf.len() >= 12);
            }
        }
    }
}

#[test]
fn half_hidden_and_bright_discs() {
    // pairs of overlapping discs at different depths: the farther shows about half its rim
    let mut discs = Vec::new();
    for k in 0..6 {
        let x = 40.0 + 60.0 * k as f64 + 0.37 * k as f64;
        let mut near = Disc::new(x, 50.3, 12.0);
        near.z = 1.0;
        let far = Disc::new(x + 14.0, 50.3 + 0.21 * k as f64, 12.0);
        discs.push(near);
        discs.push(far);
    }
    let s = Scene {
        width: 420,
        height: 100,
        discs,
        outline: None,
    };
    let vis = visible_fractions(&s);
    assert!(vis.iter().any(|&v| v < 0.7 && v > 0.4));
    for pol in [Polarity::Dark, Polarity::Bright] {
        let fo = FrameOptions {
            polarity: pol,
            background: if pol == Polarity::Dark { 200.0 } else { 40.0 },
            ..Default::default()
        };
        let f = render_frame(&s, &fo, 0).unwrap();
        let found = detect_circles(&f, &HoughOptions::fixed(12.0)).unwrap();
        assert!(found.iter().all(|d| d.polarity == pol));
        let fc: Vec<Circle> = found.iter().map(Circle::from).collect();
        let truth: Vec<Circle> = s.discs.iter().map(Circle::from).collect();
        let sc = score_circles(&fc, &truth, 0.5);
        eprintln!(
            "half hidden {pol:?}: recall {} precision {} rms {}",
            sc.recall(),
            sc.precision(),
            sc.centre_rms_px()
        );
        assert_eq!(sc.recall(), 1.0, "{sc:?}");
        assert_eq!(sc.precision(), 1.0, "{sc:?}");
        assert!(sc.centre_rms_px() < 0.2, "{sc:?}");
    }
}
