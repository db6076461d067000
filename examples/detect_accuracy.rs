//! Accuracy of `detect_circles` per frame class of issue 4 (the classes of
//! `benches/track.rs`, more frames than the tests): recall, precision,
//! centre and radius RMS error after Hungarian matching within half a radius.
//!
//! cargo run --release --example detect_accuracy -- [FRAMES_PER_CLASS] [digest]
//!
//! `digest` also prints, per class, a hash (FNV-1a) of every detection's
//! x, y, r bits: two builds that print the same digests detect bit for bit
//! the same circles (a check for refactors that must not change results).

use gdamp::render::frames::{random_discs, render_frame, FrameOptions, GrayFrame, Scene};
use gdamp::track::hough::{detect_circles, HoughOptions};
use gdamp::track::score::{score_circles, Circle, Score};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_scene(rng: &mut ChaCha8Rng, w: usize, r: f64, n: usize, gap: f64) -> Scene {
    Scene {
        width: w,
        height: w,
        discs: random_discs(rng, w, w, r, n, gap),
        outline: None,
    }
}

fn main() -> anyhow::Result<()> {
    let n: u64 = std::env::args().nth(1).map_or(Ok(30), |s| s.parse())?;
    let digest = std::env::args().nth(2).is_some_and(|s| s == "digest");
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let fo = FrameOptions {
        noise_sigma: 4.0,
        ..Default::default()
    };
    let hard = FrameOptions {
        background: 120.0,
        contrast: 37.0,
        noise_sigma: 6.0,
        ..Default::default()
    };
    type Make<'a> = Box<dyn Fn(&mut ChaCha8Rng) -> Scene + 'a>;
    let classes: Vec<(&str, Make, &FrameOptions, HoughOptions)> = vec![
        (
            "clean r=15 contrast 140 noise 4",
            Box::new(|rng| random_scene(rng, 512, 15.0, 80, 0.0)),
            &fo,
            HoughOptions::fixed(15.0),
        ),
        (
            "8 px motion blur",
            Box::new(|rng| {
                let mut s = random_scene(rng, 512, 15.0, 60, 9.0);
                for d in &mut s.discs {
                    let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                    d.blur_dx_px = 8.0 * a.cos();
                    d.blur_dy_px = 8.0 * a.sin();
                }
                s
            }),
            &fo,
            HoughOptions::fixed(15.0),
        ),
        (
            "hard r=8 contrast 37 noise 6 touching",
            Box::new(|rng| random_scene(rng, 512, 8.0, 2000, 0.0)),
            &hard,
            HoughOptions::fixed(8.0),
        ),
    ];
    for (name, make, fo, ho) in &classes {
        let mut s = Score::default();
        let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
        for k in 0..n {
            let sc = make(&mut rng);
            let f: GrayFrame = render_frame(&sc, fo, k)?;
            let dets = detect_circles(&f, ho)?;
            for d in &dets {
                for v in [d.x_px, d.y_px, d.r_px] {
                    for b in v.to_bits().to_le_bytes() {
                        hash = (hash ^ b as u64).wrapping_mul(0x0100_0000_01b3);
                    }
                }
            }
            let found: Vec<Circle> = dets.iter().map(Circle::from).collect();
            let truth: Vec<Circle> = sc.discs.iter().map(Circle::from).collect();
            s.add(&score_circles(&found, &truth, 0.5));
        }
        println!(
            "{name}: recall {:.4} precision {:.4} centre RMS {:.4} px radius RMS {:.4} px ({} true)",
            s.recall(),
            s.precision(),
            s.centre_rms_px(),
            s.radius_rms_px(),
            s.n_true
        );
        if digest {
            println!("  digest {hash:016x}");
        }
    }
    Ok(())
}
