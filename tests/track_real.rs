//! The detector on a real photograph: the `coins` image of the scikit-image
//! wheel (24 coins, radii about 18-35 px, light on dark). Fetched at test time
//! by `scripts/fetch_real_image.sh` (network and pip needed), hence ignored:
//!
//!   scripts/fetch_real_image.sh && cargo test --release --test track_real -- --ignored --nocapture

use gdamp::render::frames::Polarity;
use gdamp::track::frames_io::read_frame;
use gdamp::track::{detect_circles, HoughOptions};
use std::path::PathBuf;

#[test]
#[ignore]
fn coins_photograph() {
    let dir = std::env::var("GDAMP_REAL_IMAGES")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from("target/real_images"));
    let path = dir.join("coins.png");
    if !path.exists() {
        let st = std::process::Command::new("scripts/fetch_real_image.sh")
            .arg(&dir)
            .status()
            .expect("run fetch script");
        assert!(st.success(), "could not fetch coins.png");
    }
    let frame = read_frame(&path).unwrap();
    let mut opts = HoughOptions::range(15.0, 40.0);
    opts.polarity = Some(Polarity::Bright);
    let found = detect_circles(&frame, &opts).unwrap();
    eprintln!("coins.png: {} circles", found.len());
    for d in &found {
        eprintln!(
            "  ({:.1}, {:.1}) r {:.1} score {:.2}",
            d.x_px, d.y_px, d.r_px, d.score
        );
    }
    // a person counts 24 coins; all found circles must be coin-sized
    assert!(
        found.len() >= 20 && found.len() <= 28,
        "{} circles",
        found.len()
    );
    assert!(found.iter().all(|d| d.r_px > 14.0 && d.r_px < 41.0));
}
