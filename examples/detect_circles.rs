//! Runs the circle detector on one image and prints what it finds.
//!
//! cargo run --release --example detect_circles -- IMAGE A:B [dark|bright|both] [OVERLAY.png]
//!
//! Without arguments it renders a synthetic frame of known discs (noise, blur
//! and all, as `gdamp render` draws them), detects them and prints each found
//! centre beside the truth.
//!
//! For the real photograph of issue 4: `scripts/fetch_real_image.sh` then
//! `cargo run --release --example detect_circles -- target/real_images/coins.png 15:40 bright`.

use gdamp::render::frames::Polarity;
use gdamp::track::frames_io::read_frame;
use gdamp::track::{detect_circles, write_overlay, HoughOptions};
use std::path::PathBuf;

/// Renders three dark discs at known sub-pixel positions and detects them.
fn synthetic() -> anyhow::Result<()> {
    use gdamp::render::frames::{render_frame, Disc, FrameOptions, Scene};
    let truth = [
        (60.3, 50.7, 14.0),
        (140.0, 80.25, 16.0),
        (220.6, 45.4, 15.0),
    ];
    let scene = Scene {
        width: 280,
        height: 130,
        discs: truth.iter().map(|&(x, y, r)| Disc::new(x, y, r)).collect(),
        outline: None,
    };
    let frame = render_frame(&scene, &FrameOptions::default(), 0)?;
    let found = detect_circles(&frame, &HoughOptions::range(12.0, 18.0))?;
    println!(
        "synthetic 280x130 px frame, {} discs: {} found",
        truth.len(),
        found.len()
    );
    println!("true x_px,y_px,r_px -> found x_px,y_px,r_px (error px)");
    for &(x, y, r) in &truth {
        let near = found.iter().min_by(|a, b| {
            let d = |c: &&gdamp::track::Detection| (c.x_px - x).hypot(c.y_px - y);
            d(a).total_cmp(&d(b))
        });
        match near {
            Some(d) => println!(
                "{x:.2},{y:.2},{r:.2} -> {:.2},{:.2},{:.2} ({:.3})",
                d.x_px,
                d.y_px,
                d.r_px,
                (d.x_px - x).hypot(d.y_px - y)
            ),
            None => println!("{x:.2},{y:.2},{r:.2} -> not found"),
        }
    }
    println!("run on your own image: detect_circles IMAGE A:B [dark|bright|both] [OVERLAY.png]");
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.is_empty() {
        return synthetic();
    }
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
