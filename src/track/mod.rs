//! Tracking beads and box in camera frames. The modules follow the pipeline:
//!
//! * [`frames_io`]: frame folders (PNG, TIFF, BMP, JPEG; sorted by the numbers
//!   in their names) and `camera.toml`;
//! * [`hough`]: the fast gradient Hough circle detector with sub-pixel
//!   refinement ([`hough::detect_circles`]);
//! * [`walls`]: the box finder ([`walls::find_box`]);
//! * [`link`]: frame-to-frame linking into tracks ([`link::Linker`]);
//! * [`score`]: scoring detections against ground truth (Hungarian matching).
//!
//! [`track_frames`] runs the whole pipeline over a folder, streaming: frames
//! are decoded and measured in parallel (rayon) a chunk at a time, then linked
//! and written in frame order, so memory stays bounded and the results do not
//! depend on the number of threads.
//!
//! Image convention throughout: pixel (col c, row r) is centred at (c, r) px,
//! x to the right, y down. Frames are numbered 0, 1, ... in sorted order and
//! frame k is at `t_s = k / fps`. Lab positions are
//! `x_m = (x_px - origin_x_px) * scale_m_per_px`.

pub mod frames_io;
pub mod hough;
pub mod link;
mod refine;
pub mod score;
pub mod walls;

pub use hough::{detect_circles, Detection, HoughOptions};

use crate::error::{Error, Result};
use crate::render::frames::{GrayFrame, Polarity};
use image::ImageEncoder;
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;
use walls::{BoxFound, BoxOptions};

/// Options of [`track_frames`].
#[derive(Debug, Clone)]
pub struct TrackOptions {
    /// The circle detector's options.
    pub hough: HoughOptions,
    /// The box finder's options; `None` to skip the box.
    pub box_finder: Option<BoxOptions>,
    /// The linker's options.
    pub link: link::LinkOptions,
    /// Frame rate (frames per second).
    pub fps: f64,
    /// Image scale (metres per pixel).
    pub scale_m_per_px: f64,
    /// Image position of the lab origin (px).
    pub origin_px: (f64, f64),
    /// Folder for frames with the detections drawn on them.
    pub overlay_dir: Option<PathBuf>,
    /// Worker threads (0: all cores).
    pub threads: usize,
    /// Frames decoded and measured per parallel batch (bounds memory).
    pub chunk_frames: usize,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

/// What a [`track_frames`] run did, and where the time went. The stage times
/// `decode_s`, `detect_s` (circles and box) are summed over frames, i.e. thread
/// time; `link_s` and `write_s` are wall time of the sequential stage plus the
/// overlay encoding.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct TrackSummary {
    /// Frame files found.
    pub frames: usize,
    /// Frames that could not be read or did not match the first frame's size.
    pub frames_failed: usize,
    /// Circles detected, all frames (those inside the box where it was found).
    pub detections: usize,
    /// Circles dropped because their centres lay outside the box's interior
    /// (on or beyond its walls), all frames.
    pub detections_outside_box: usize,
    /// Tracks started.
    pub tracks: usize,
    /// Frames in which the box was found.
    pub frames_with_box: usize,
    /// Decoding time (s, summed over frames).
    pub decode_s: f64,
    /// Detection time: circles and box (s, summed over frames).
    pub detect_s: f64,
    /// Linking time (s).
    pub link_s: f64,
    /// Writing time: CSV files and overlays (s).
    pub write_s: f64,
    /// Megapixels detected per second of detection time (per thread).
    pub detect_mpx_per_s: f64,
    /// Wall-clock time of the whole run (s).
    pub wall_s: f64,
    /// One line per failed frame: file name and reason.
    pub failures: Vec<String>,
}

struct FrameResult {
    size: (usize, usize),
    dets: Vec<Detection>,
    found_box: Option<BoxFound>,
    /// Circles dropped as outside the box.
    outside: usize,
    decode_s: f64,
    detect_s: f64,
    overlay_s: f64,
}

fn csv_writer(dir: &Path, name: &str, header: &str) -> Result<crate::io::AtomicFile> {
    let mut f = crate::io::AtomicFile::create(dir.join(name))?;
    writeln!(f, "{header}").map_err(|e| Error::io(dir.join(name), e))?;
    Ok(f)
}

/// Measures one decoded frame: circles, then box (needs no circles). Where
/// the box is found, the circles whose centres lie outside its interior are
/// dropped ([`inside_box`]); returns how many.
pub fn measure_frame(
    frame: &GrayFrame,
    opts: &TrackOptions,
) -> Result<(Vec<Detection>, Option<BoxFound>, usize)> {
    let dets = detect_circles(frame, &opts.hough)?;
    let found_box = match &opts.box_finder {
        Some(b) => walls::find_box(frame, b)?,
        None => None,
    };
    let n = dets.len();
    let dets = match &found_box {
        Some(b) => dets.into_iter().filter(|d| inside_box(d, b)).collect(),
        None => dets,
    };
    let outside = n - dets.len();
    Ok((dets, found_box, outside))
}

/// Whether a circle can be a bead in the box: its centre at least half its
/// radius inside the walls' inner faces. (A bead touching a wall has its
/// centre a whole radius inside; half of it is left for the errors of the
/// faces and of the radius. A dark corner of the walls themselves can look
/// like a disc over a few octants of its rim: that circle's centre lies on
/// the walls.)
pub fn inside_box(d: &Detection, b: &BoxFound) -> bool {
    let m = 0.5 * d.r_px;
    d.x_px >= b.left_px + m
        && d.x_px <= b.right_px - m
        && d.y_px >= b.top_px + m
        && d.y_px <= b.bottom_px - m
}

fn process_one(path: &Path, index: usize, opts: &TrackOptions) -> Result<FrameResult> {
    let t0 = Instant::now();
    let frame = frames_io::read_frame(path)?;
    let t1 = Instant::now();
    // a bad parameter stays a parameter error (fatal for the run); anything
    // else is this frame's problem
    let (dets, found_box, outside) = measure_frame(&frame, opts).map_err(|e| match e {
        Error::Param { .. } => e,
        other => Error::file(path, other.to_string()),
    })?;
    let t2 = Instant::now();
    if let Some(dir) = &opts.overlay_dir {
        let name = format!("{index:06}.png");
        write_overlay(&dir.join(name), &frame, &dets, found_box.as_ref())?;
    }
    let t3 = Instant::now();
    Ok(FrameResult {
        size: (frame.width, frame.height),
        dets,
        found_box,
        outside,
        decode_s: (t1 - t0).as_secs_f64(),
        detect_s: (t2 - t1).as_secs_f64(),
        overlay_s: (t3 - t2).as_secs_f64(),
    })
}

/// Tracks beads and box through the frames of `dir` and writes
/// `detections.csv`, `tracks.csv`, `box.csv` and `trajectory.csv` to `out`.
///
/// A frame that cannot be decoded, or whose size differs from the first good
/// frame's, is skipped and listed in [`TrackSummary::failures`]; a folder with
/// no frames, or options that no frame can satisfy (a radius larger than the
/// frame), is an error.
pub fn track_frames(dir: &Path, out: &Path, opts: &TrackOptions) -> Result<TrackSummary> {
    let start = Instant::now();
    let files = frames_io::list_frames(dir)?;
    if !(opts.fps.is_finite() && opts.fps > 0.0) {
        return Err(Error::param(
            "fps",
            format!("expected > 0 frames per second, got {}", opts.fps),
        ));
    }
    if !(opts.scale_m_per_px.is_finite() && opts.scale_m_per_px > 0.0) {
        return Err(Error::param(
            "scale-m-per-px",
            format!("expected > 0, got {}", opts.scale_m_per_px),
        ));
    }
    crate::io::create_dir(out)?;
    if let Some(d) = &opts.overlay_dir {
        crate::io::create_dir(d)?;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads)
        .build()
        .map_err(|e| Error::invalid(format!("cannot start worker threads: {e}")))?;
    let mut det_csv = csv_writer(out, "detections.csv", "frame,x_px,y_px,r_px,score")?;
    let mut trk_csv = csv_writer(out, "tracks.csv", "frame,track_id,x_px,y_px,r_px")?;
    let mut box_csv = csv_writer(out, "box.csv", "frame,x_px,y_px,left_px,right_px")?;
    let mut traj_csv = csv_writer(out, "trajectory.csv", "t_s,box_x_m,granulate_x_m,n_beads")?;
    let bar = if opts.progress {
        indicatif::ProgressBar::new(files.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "track {bar:40} {pos}/{len} frames {per_sec} eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut linker = link::Linker::new(opts.link.clone());
    let mut sum = TrackSummary {
        frames: files.len(),
        ..Default::default()
    };
    let mut size: Option<(usize, usize)> = None;
    let mut pixels = 0.0f64;
    let chunk = opts.chunk_frames.max(1);
    let ox = opts.origin_px.0;
    let s = opts.scale_m_per_px;
    let werr = |name: &str, e: std::io::Error| Error::io(out.join(name), e);
    for (c, paths) in files.chunks(chunk).enumerate() {
        let results: Vec<Result<FrameResult>> = pool.install(|| {
            paths
                .par_iter()
                .enumerate()
                .map(|(k, p)| process_one(p, c * chunk + k, opts))
                .collect()
        });
        for (k, res) in results.into_iter().enumerate() {
            let frame = c * chunk + k;
            let name = paths[k]
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let r = match res {
                Ok(r) => r,
                Err(e) => {
                    // an option the frames cannot meet is the user's error, not the frame's
                    if let Error::Param { key, msg } = e {
                        return Err(Error::param(key, format!("{msg} (frame {name})")));
                    }
                    sum.frames_failed += 1;
                    sum.failures.push(format!("{name}: {e}"));
                    bar.inc(1);
                    continue;
                }
            };
            match size {
                None => size = Some(r.size),
                Some(sz) if sz != r.size => {
                    sum.frames_failed += 1;
                    sum.failures.push(format!(
                        "{name}: frame is {}x{} px, expected {}x{} px like the first frame",
                        r.size.0, r.size.1, sz.0, sz.1
                    ));
                    bar.inc(1);
                    continue;
                }
                _ => {}
            }
            pixels += (r.size.0 * r.size.1) as f64;
            sum.decode_s += r.decode_s;
            sum.detect_s += r.detect_s;
            sum.write_s += r.overlay_s;
            let t0 = Instant::now();
            let pts = linker.push(frame, &r.dets);
            let t1 = Instant::now();
            sum.link_s += (t1 - t0).as_secs_f64();
            sum.detections += r.dets.len();
            sum.detections_outside_box += r.outside;
            for d in &r.dets {
                writeln!(
                    det_csv,
                    "{frame},{},{},{},{}",
                    d.x_px, d.y_px, d.r_px, d.score
                )
                .map_err(|e| werr("detections.csv", e))?;
            }
            for p in &pts {
                writeln!(
                    trk_csv,
                    "{frame},{},{},{},{}",
                    p.track_id, p.x_px, p.y_px, p.r_px
                )
                .map_err(|e| werr("tracks.csv", e))?;
            }
            if let Some(b) = &r.found_box {
                sum.frames_with_box += 1;
                writeln!(
                    box_csv,
                    "{frame},{},{},{},{}",
                    b.x_px, b.y_px, b.left_px, b.right_px
                )
                .map_err(|e| werr("box.csv", e))?;
                let inside: Vec<&Detection> = r
                    .dets
                    .iter()
                    .filter(|d| d.x_px > b.left_px && d.x_px < b.right_px)
                    .collect();
                if !inside.is_empty() {
                    let gx = inside.iter().map(|d| d.x_px).sum::<f64>() / inside.len() as f64;
                    writeln!(
                        traj_csv,
                        "{},{},{},{}",
                        frame as f64 / opts.fps,
                        (b.x_px - ox) * s,
                        (gx - ox) * s,
                        inside.len()
                    )
                    .map_err(|e| werr("trajectory.csv", e))?;
                }
            }
            sum.write_s += t1.elapsed().as_secs_f64();
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    if sum.frames_failed == sum.frames {
        return Err(Error::file(
            dir,
            format!(
                "none of the {} frames could be read; first failure: {}",
                sum.frames,
                sum.failures.first().cloned().unwrap_or_default()
            ),
        ));
    }
    let t0 = Instant::now();
    det_csv.commit()?;
    trk_csv.commit()?;
    box_csv.commit()?;
    traj_csv.commit()?;
    sum.write_s += t0.elapsed().as_secs_f64();
    sum.tracks = linker.tracks_started();
    sum.detect_mpx_per_s = if sum.detect_s > 0.0 {
        pixels / 1e6 / sum.detect_s
    } else {
        0.0
    };
    sum.wall_s = start.elapsed().as_secs_f64();
    Ok(sum)
}

/// Draws the detections (red circles, centre cross) and the box faces
/// (green lines) on a colour copy of `frame` and writes it as PNG.
pub fn write_overlay(
    path: &Path,
    frame: &GrayFrame,
    dets: &[Detection],
    found: Option<&BoxFound>,
) -> Result<()> {
    let (w, h) = (frame.width, frame.height);
    let scale = 255.0 / frame.max_level();
    let mut rgb = vec![0u8; w * h * 3];
    for r in 0..h {
        for c in 0..w {
            let v = (frame.get(c, r) * scale).round().clamp(0.0, 255.0) as u8;
            rgb[(r * w + c) * 3..(r * w + c) * 3 + 3].copy_from_slice(&[v, v, v]);
        }
    }
    let mut put = |x: f64, y: f64, col: [u8; 3]| {
        let (c, r) = (x.round(), y.round());
        if c >= 0.0 && r >= 0.0 && (c as usize) < w && (r as usize) < h {
            let i = (r as usize * w + c as usize) * 3;
            rgb[i..i + 3].copy_from_slice(&col);
        }
    };
    for d in dets {
        let col = if d.polarity == Polarity::Dark {
            [255, 40, 40]
        } else {
            [40, 120, 255]
        };
        let n = (2.0 * std::f64::consts::PI * d.r_px * 1.5).ceil().max(8.0) as usize;
        for k in 0..n {
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            put(d.x_px + d.r_px * a.cos(), d.y_px + d.r_px * a.sin(), col);
        }
        for k in -2..=2 {
            put(d.x_px + k as f64, d.y_px, col);
            put(d.x_px, d.y_px + k as f64, col);
        }
    }
    if let Some(b) = found {
        let g = [40, 220, 40];
        for y in 0..h {
            put(b.left_px, y as f64, g);
            put(b.right_px, y as f64, g);
        }
        for x in 0..w {
            put(x as f64, b.top_px, g);
            put(x as f64, b.bottom_px, g);
        }
    }
    let mut buf = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut buf,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(&rgb, w as u32, h as u32, image::ExtendedColorType::Rgb8)
    .map_err(|e| Error::file(path, format!("cannot encode overlay: {e}")))?;
    crate::io::write_atomic(path, &buf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::frames::Polarity;

    /// A bead touching a wall is inside; a circle centred on a wall, or
    /// beyond it, is not; half a radius is left for the errors.
    #[test]
    fn inside_box_keeps_beads_and_drops_circles_on_the_walls() {
        let b = BoxFound {
            x_px: 100.0,
            y_px: 60.0,
            left_px: 50.0,
            right_px: 150.0,
            top_px: 30.0,
            bottom_px: 90.0,
        };
        let d = |x: f64, y: f64| Detection {
            x_px: x,
            y_px: y,
            r_px: 10.0,
            score: 1.0,
            polarity: Polarity::Dark,
        };
        // touching the left wall, the top, the bottom right corner; in the middle
        for (x, y) in [(60.0, 60.0), (100.0, 40.0), (140.0, 80.0), (100.0, 60.0)] {
            assert!(inside_box(&d(x, y), &b), "({x}, {y})");
        }
        // half a radius into a face is still inside (errors of faces and radius)
        assert!(inside_box(&d(55.0, 60.0), &b));
        assert!(inside_box(&d(100.0, 85.0), &b));
        // on a wall's corner, on a wall, beyond one
        for (x, y) in [
            (49.0, 29.0),
            (54.9, 60.0),
            (100.0, 85.1),
            (160.0, 60.0),
            (100.0, 20.0),
        ] {
            assert!(!inside_box(&d(x, y), &b), "({x}, {y})");
        }
    }
}
