//! Runs the circle detector on one image and prints what it finds.
//!
//! cargo run --release --example detect_circles -- IMAGE A:B [dark|bright|both] [OVERLAY.png]
//!
//! For the real photograph of issue 4: `scripts/fetch_real_image.sh` then
//! `cargo run --release --example detect_circles -- target/real_images/coins.png 15:40 bright`.

use gdamp::render::frames::Polarity;
use gdamp::track::frames_io::read_frame;
use gdamp::track::{detect_circles, write_overlay, HoughOptions};
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: detect_circles IMAGE A:B [dark|bright|both] [OVERLAY.png]";
    let path = PathBuf::from(args.first().ok_or_else(|| anyhow::anyhow!(usage))?);
    let range = args.get(1).ok_or_else(|| anyhow::anyhow!(usage))?;
    let (a, b) = range
        .split_once(':')
        .ok_or_else(|| anyhow::anyhow!("radius range must be A:B px"))?;
    let mut opts = HoughOptions::range(a.parse()?, b.parse()?);
    opts.polarity = match args.get(2).map(String::as_str) {
        Some("dark") => Some(Polarity::Dark),
        Some("bright") => Some(Polarity::Bright),
        _ => None,
    };
    let frame = read_frame(&path)?;
    let t = std::time::Instant::now();
    let found = detect_circles(&frame, &opts)?;
    let dt = t.elapsed().as_secs_f64();
    println!(
        "{}: {}x{} px, {} circles in {:.2} ms",
        path.display(),
        frame.width,
        frame.height,
        found.len(),
        dt * 1e3
    );
    println!("x_px,y_px,r_px,score,polarity");
    for d in &found {
        println!(
            "{:.2},{:.2},{:.2},{:.3},{:?}",
            d.x_px, d.y_px, d.r_px, d.score, d.polarity
        );
    }
    if let Some(o) = args.get(3) {
        write_overlay(std::path::Path::new(o), &frame, &found, None)?;
        println!("overlay written to {o}");
    }
    Ok(())
}
