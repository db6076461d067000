//! The box finder on rendered frames whose wall positions are known.

use gdamp::render::frames::{render_frame, BoxOutline, Disc, FrameOptions, Polarity, Scene};
use gdamp::track::walls::{find_box, BoxOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A box of 120 x 156 px inner size (bannerman2011 at 3000 px/m) with beads
/// of radius 15 px, some resting on the walls.
fn scene(rng: &mut ChaCha8Rng, blur_px: f64) -> (Scene, BoxOutline) {
    let left = rng.random_range(60.0..400.0);
    let top = rng.random_range(20.0..30.0);
    let ob = BoxOutline {
        left_px: left,
        right_px: left + 120.0 + rng.random_range(-0.5..0.5),
        top_px: top,
        bottom_px: top + 156.0,
        end_wall_px: 15.0,
        side_wall_px: 15.0,
        blur_dx_px: blur_px,
    };
    let r = 15.0;
    let mut discs: Vec<Disc> = Vec::new();
    // a column of beads against the left wall, then random ones
    for k in 0..5 {
        discs.push(Disc::new(
            ob.left_px + r + 0.02,
            ob.top_px + r + 0.1 + 2.0 * r * k as f64 + 0.5 * k as f64,
            r,
        ));
    }
    let mut tries = 0;
    while discs.len() < 14 && tries < 10_000 {
        tries += 1;
        let x = rng.random_range(ob.left_px + r..ob.right_px - r);
        let y = rng.random_range(ob.top_px + r..ob.bottom_px - r);
        if discs
            .iter()
            .all(|d| (d.x_px - x).hypot(d.y_px - y) >= 2.0 * r)
        {
            let mut d = Disc::new(x, y, r);
            d.blur_dx_px = blur_px;
            discs.push(d);
        }
    }
    (
        Scene {
            width: 640,
            height: 210,
            discs,
            outline: Some(ob),
        },
        ob,
    )
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn box_position_rms_on_clean_frames() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let fo = FrameOptions {
        noise_sigma: 4.0,
        illumination_gradient: 0.1,
        vignetting: 0.05,
        ..Default::default()
    };
    let (mut ex, mut ey, mut el, mut er) = (vec![], vec![], vec![], vec![]);
    for k in 0..20 {
        let (s, ob) = scene(&mut rng, 0.0);
        let f = render_frame(&s, &fo, k).unwrap();
        let b = find_box(&f, &BoxOptions::default())
            .unwrap()
            .expect("box found");
        let (cx, cy) = ob.centre();
        ex.push(b.x_px - cx);
        ey.push(b.y_px - cy);
        el.push(b.left_px - ob.left_px);
        er.push(b.right_px - ob.right_px);
    }
    eprintln!(
        "box RMS x {:.4} y {:.4} left {:.4} right {:.4} px",
        rms(&ex),
        rms(&ey),
        rms(&el),
        rms(&er)
    );
    assert!(
        rms(&ex) <= 0.05 && rms(&ey) <= 0.05,
        "x {} y {}",
        rms(&ex),
        rms(&ey)
    );
    assert!(rms(&el) <= 0.05 && rms(&er) <= 0.05);
}

#[test]
fn box_with_motion_blur_and_bright_polarity() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut ex = vec![];
    for k in 0..6 {
        let (s, ob) = scene(&mut rng, 4.0);
        let fo = FrameOptions {
            polarity: Polarity::Bright,
            background: 30.0,
            noise_sigma: 4.0,
            ..Default::default()
        };
        let f = render_frame(&s, &fo, k).unwrap();
        let opts = BoxOptions {
            polarity: Polarity::Bright,
            edge_window_px: 5,
        };
        let b = find_box(&f, &opts).unwrap().expect("box found");
        ex.push(b.x_px - ob.centre().0);
    }
    eprintln!("blurred box RMS x {:.4}", rms(&ex));
    assert!(rms(&ex) <= 0.1, "{}", rms(&ex));
}

#[test]
fn no_box_in_a_frame_of_beads_only() {
    let s = Scene {
        width: 200,
        height: 100,
        discs: vec![Disc::new(50.0, 50.0, 10.0)],
        outline: None,
    };
    let f = render_frame(&s, &FrameOptions::default(), 0).unwrap();
    let b = find_box(&f, &BoxOptions::default()).unwrap();
    // a single bead may pair its own rims, but then its "box" is bead-sized, not a box
    if let Some(b) = b {
        assert!(b.right_px - b.left_px < 25.0);
    }
}
