//! Frame folders: listing, decoding and encoding frames, and `camera.toml`.
//!
//! * [`list_frames`]: the PNG, TIFF, BMP and JPEG files of a folder, sorted by
//!   the numbers in their names (`frame2.png` before `frame10.png`).
//! * [`read_frame`]: one file as an 8- or 16-bit greyscale [`GrayFrame`]
//!   (colour images are converted to luma).
//! * [`write_png`]: a frame as a PNG (fast compression), written atomically.
//! * [`Camera`]: the `camera.toml` that `gdamp render` writes beside its
//!   frames, so that `gdamp track` needs no flags.

use crate::error::{Error, Result};
use crate::render::frames::{GrayFrame, Pixels, Polarity};
use image::{DynamicImage, ImageEncoder};
use std::path::{Path, PathBuf};

/// File extensions read as frames (lower case).
pub const FRAME_EXTENSIONS: &[&str] = &["png", "tif", "tiff", "bmp", "jpg", "jpeg"];

/// Sort key: the digit groups of a file name as numbers, then the name.
fn numeric_key(name: &str) -> (Vec<u128>, String) {
    let mut nums = Vec::new();
    let mut cur: Option<u128> = None;
    for ch in name.chars() {
        if let Some(d) = ch.to_digit(10) {
            cur = Some(
                cur.unwrap_or(0)
                    .saturating_mul(10)
                    .saturating_add(d as u128),
            );
        } else if let Some(n) = cur.take() {
            nums.push(n);
        }
    }
    if let Some(n) = cur {
        nums.push(n);
    }
    (nums, name.to_string())
}

/// The frame files of `dir`, sorted by the numbers in their names.
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files: Vec<(Vec<u128>, String, PathBuf)> = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let path = entry.path();
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        if !FRAME_EXTENSIONS.contains(&ext.as_str()) || !path.is_file() {
            continue;
        }
        let name = entry.file_name().to_string_lossy().into_owned();
        let (nums, name) = numeric_key(&name);
        files.push((nums, name, path));
    }
    if files.is_empty() {
        return Err(Error::file(
            dir,
            "no frames in this folder: expected image files ending in .png, .tif, .tiff, .bmp, .jpg or .jpeg",
        ));
    }
    files.sort();
    Ok(files.into_iter().map(|f| f.2).collect())
}

/// Decodes one frame file to greyscale (8-bit stays 8-bit, 16-bit stays 16-bit).
pub fn read_frame(path: &Path) -> Result<GrayFrame> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let img = image::ImageReader::new(std::io::Cursor::new(&bytes))
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?
        .decode()
        .map_err(|e| Error::file(path, format!("cannot decode image: {e}")))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let pixels = match img {
        DynamicImage::ImageLuma8(b) => Pixels::U8(b.into_raw()),
        DynamicImage::ImageLuma16(b) => Pixels::U16(b.into_raw()),
        other => {
            if other.color().bytes_per_pixel() / other.color().channel_count() >= 2 {
                Pixels::U16(other.to_luma16().into_raw())
            } else {
                Pixels::U8(other.to_luma8().into_raw())
            }
        }
    };
    Ok(GrayFrame {
        width: w,
        height: h,
        pixels,
    })
}

/// Encodes a frame as PNG bytes (8 or 16 bit greyscale, fast compression).
pub fn encode_png(frame: &GrayFrame) -> Result<Vec<u8>> {
    let mut buf = Vec::new();
    let enc = image::codecs::png::PngEncoder::new_with_quality(
        &mut buf,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    );
    let (w, h) = (frame.width as u32, frame.height as u32);
    let res = match &frame.pixels {
        Pixels::U8(p) => enc.write_image(p, w, h, image::ExtendedColorType::L8),
        Pixels::U16(p) => {
            // PNG stores 16-bit samples big-endian; the encoder takes native-endian bytes
            let bytes: Vec<u8> = p.iter().flat_map(|v| v.to_ne_bytes()).collect();
            enc.write_image(&bytes, w, h, image::ExtendedColorType::L16)
        }
    };
    res.map_err(|e| Error::invalid(format!("cannot encode PNG: {e}")))?;
    Ok(buf)
}

/// Writes a frame as a PNG file, atomically.
pub fn write_png(path: &Path, frame: &GrayFrame) -> Result<()> {
    let bytes = encode_png(frame).map_err(|e| Error::file(path, e.to_string()))?;
    crate::io::write_atomic(path, &bytes)
}

/// What `camera.toml` records about the camera that made a folder of frames.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Frame rate (frames per second).
    pub fps: f64,
    /// Image scale (metres per pixel).
    pub scale_m_per_px: f64,
    /// Column coordinate of the lab origin x = 0 (the spring's rest position) (px).
    pub origin_x_px: f64,
    /// Row coordinate of the lab origin y = 0 (px).
    pub origin_y_px: f64,
    /// Dark beads on a light background, or the reverse.
    pub polarity: Polarity,
    /// Bead radius (px).
    pub bead_radius_px: f64,
    /// Frame width (px).
    #[serde(default)]
    pub width_px: Option<usize>,
    /// Frame height (px).
    #[serde(default)]
    pub height_px: Option<usize>,
    /// Bits per pixel of the frames.
    #[serde(default)]
    pub bits: Option<u8>,
    /// Exposure time (s).
    #[serde(default)]
    pub exposure_s: Option<f64>,
}

impl Camera {
    /// Reads `camera.toml`.
    pub fn read(path: &Path) -> Result<Camera> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let cam: Camera = toml::from_str(&text).map_err(|e| Error::file(path, e.to_string()))?;
        for (k, v) in [
            ("fps", cam.fps),
            ("scale_m_per_px", cam.scale_m_per_px),
            ("bead_radius_px", cam.bead_radius_px),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::file(
                    path,
                    format!("`{k}` must be a positive number, got {v}"),
                ));
            }
        }
        Ok(cam)
    }

    /// Writes `camera.toml`, atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        let text = toml::to_string_pretty(self).map_err(|e| Error::file(path, e.to_string()))?;
        crate::io::write_atomic(path, text.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numeric_sort_and_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let f8 = GrayFrame::from_f64(
            5,
            3,
            &[
                0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0,
                130.0, 255.0,
            ],
            8,
        )
        .unwrap();
        let f16 = GrayFrame::from_f64(
            5,
            3,
            &(0..15).map(|k| (k * 4000) as f64).collect::<Vec<_>>(),
            16,
        )
        .unwrap();
        for name in ["img10.png", "img2.png", "img1.tiff"] {
            write_png(&dir.path().join(name), &f8).unwrap();
        }
        write_png(&dir.path().join("x16.png"), &f16).unwrap();
        std::fs::write(dir.path().join("notes.txt"), "x").unwrap();
        let list = list_frames(dir.path()).unwrap();
        let names: Vec<String> = list
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["img1.tiff", "img2.png", "img10.png", "x16.png"]);
        assert_eq!(read_frame(&dir.path().join("img2.png")).unwrap(), f8);
        assert_eq!(read_frame(&dir.path().join("x16.png")).unwrap(), f16);
        // a TIFF written by the image crate decodes too
        let img = image::GrayImage::from_raw(
            5,
            3,
            match &f8.pixels {
                Pixels::U8(p) => p.clone(),
                _ => unreachable!(),
            },
        )
        .unwrap();
        img.save(dir.path().join("real.tif")).unwrap();
        assert_eq!(read_frame(&dir.path().join("real.tif")).unwrap(), f8);
    }
}
