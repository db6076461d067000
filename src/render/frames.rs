//! Camera frames: what a high-speed camera looking along z sees of the box and
//! its beads.
//!
//! # Conventions
//!
//! * Pixel (column c, row r) has its centre at (x, y) = (c, r) px; x to the
//!   right, y down. A pixel covers the unit square `[c-0.5, c+0.5] x [r-0.5, r+0.5]`.
//! * The camera looks along -z onto the x-y plane: **larger z is nearer the
//!   camera**, so a bead of larger z hides the parts of farther beads behind it.
//! * Lab to image: `x_px = origin_x_px + x_m / scale_m_per_px`,
//!   `y_px = origin_y_px + y_m / scale_m_per_px` (no flip of y).
//!
//! # Image model
//!
//! Every object (bead disc, box wall) has the same grey level. For each pixel
//! the covered fraction `alpha` of its area is computed *exactly* (analytic area
//! of a disc cut by a square, [`disc_pixel_coverage`]; walls are rectangles).
//! The coverages of all objects are summed and clamped to 1, which is exact
//! for objects that do not overlap (touching beads, a bead on a wall) and for
//! pixels wholly inside an overlap. Motion blur averages the coverage over
//! sub-positions spread evenly along each object's displacement during the
//! exposure. The grey level is then
//!
//! `I = illum(x, y) * (background + s * contrast * alpha) + noise`,
//!
//! with `s = -1` for dark objects on a light background ([`Polarity::Dark`])
//! and `s = +1` for light objects ([`Polarity::Bright`]). `illum` is a smooth
//! uneven illumination (a linear ramp across the frame and a radial fall-off)
//! and `noise` is Gaussian with seeded randomness: frame `k` uses its own
//! ChaCha8 stream, so frames can be rendered in any order or in parallel and
//! come out identical. Levels are given on the 8-bit scale (0-255) and are
//! multiplied by 257 for 16-bit frames.
//!
//! ```
//! use gdamp::render::frames::{render_frame, Disc, FrameOptions, Scene};
//! let scene = Scene { width: 64, height: 48, discs: vec![Disc::new(30.3, 20.6, 8.0)], outline: None };
//! let frame = render_frame(&scene, &FrameOptions::default(), 0).unwrap();
//! assert_eq!((frame.width, frame.height), (64, 48));
//! ```

use crate::error::{Error, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// A greyscale frame, 8 or 16 bit, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayFrame {
    /// Number of columns (px).
    pub width: usize,
    /// Number of rows (px).
    pub height: usize,
    /// The pixels, row after row.
    pub pixels: Pixels,
}

/// Pixel storage of a [`GrayFrame`].
#[derive(Debug, Clone, PartialEq)]
pub enum Pixels {
    /// 8-bit grey levels.
    U8(Vec<u8>),
    /// 16-bit grey levels.
    U16(Vec<u16>),
}

impl GrayFrame {
    /// The grey level of pixel (column `c`, row `r`) as a float.
    pub fn get(&self, c: usize, r: usize) -> f64 {
        let i = r * self.width + c;
        match &self.pixels {
            Pixels::U8(p) => p[i] as f64,
            Pixels::U16(p) => p[i] as f64,
        }
    }

    /// The largest grey level the storage can hold (255 or 65535).
    pub fn max_level(&self) -> f64 {
        match &self.pixels {
            Pixels::U8(_) => 255.0,
            Pixels::U16(_) => 65535.0,
        }
    }

    /// Bits per pixel (8 or 16).
    pub fn bits(&self) -> u8 {
        match &self.pixels {
            Pixels::U8(_) => 8,
            Pixels::U16(_) => 16,
        }
    }

    /// Builds a frame from grey levels (clamped and rounded to the storage).
    pub fn from_f64(width: usize, height: usize, levels: &[f64], bits: u8) -> Result<Self> {
        if levels.len() != width * height {
            return Err(Error::invalid(format!(
                "frame of {width}x{height} px needs {} levels, got {}",
                width * height,
                levels.len()
            )));
        }
        let pixels = match bits {
            8 => Pixels::U8(
                levels
                    .iter()
                    .map(|&v| v.round().clamp(0.0, 255.0) as u8)
                    .collect(),
            ),
            16 => Pixels::U16(
                levels
                    .iter()
                    .map(|&v| v.round().clamp(0.0, 65535.0) as u16)
                    .collect(),
            ),
            _ => {
                return Err(Error::param(
                    "bits",
                    format!("expected 8 or 16, got {bits}"),
                ))
            }
        };
        Ok(GrayFrame {
            width,
            height,
            pixels,
        })
    }
}

/// One bead as the camera sees it: a disc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    /// Centre at mid-exposure, column coordinate (px).
    pub x_px: f64,
    /// Centre at mid-exposure, row coordinate (px).
    pub y_px: f64,
    /// Radius (px).
    pub r_px: f64,
    /// Depth: larger is nearer the camera (any unit; only the order matters).
    pub z: f64,
    /// Displacement during the exposure along x (px); 0 for a sharp image.
    pub blur_dx_px: f64,
    /// Displacement during the exposure along y (px).
    pub blur_dy_px: f64,
    /// Fraction of the full contrast this disc shows (1: as dark, or light,
    /// as the walls; less for a farther bead under depth shading).
    pub shade: f64,
}

impl Disc {
    /// A sharp disc at depth 0.
    pub fn new(x_px: f64, y_px: f64, r_px: f64) -> Self {
        Disc {
            x_px,
            y_px,
            r_px,
            z: 0.0,
            blur_dx_px: 0.0,
            blur_dy_px: 0.0,
            shade: 1.0,
        }
    }
}

/// The box seen from the camera: two end walls (vertical bars) and two side
/// walls (horizontal bars) around the inner rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxOutline {
    /// Inner face of the left end wall (px).
    pub left_px: f64,
    /// Inner face of the right end wall (px).
    pub right_px: f64,
    /// Inner face of the top side wall (px, smaller y).
    pub top_px: f64,
    /// Inner face of the bottom side wall (px).
    pub bottom_px: f64,
    /// Thickness of each end wall (px).
    pub end_wall_px: f64,
    /// Thickness of each side wall (px).
    pub side_wall_px: f64,
    /// Displacement of the whole box during the exposure along x (px).
    pub blur_dx_px: f64,
}

impl BoxOutline {
    /// The inner centre (x_px, y_px).
    pub fn centre(&self) -> (f64, f64) {
        (
            0.5 * (self.left_px + self.right_px),
            0.5 * (self.top_px + self.bottom_px),
        )
    }

    /// The four wall rectangles `[x0, x1, y0, y1]`, shifted by `dx` px.
    fn rects(&self, dx: f64) -> [[f64; 4]; 4] {
        let (l, r, t, b) = (
            self.left_px + dx,
            self.right_px + dx,
            self.top_px,
            self.bottom_px,
        );
        let (e, s) = (self.end_wall_px, self.side_wall_px);
        [
            [l - e, l, t - s, b + s],
            [r, r + e, t - s, b + s],
            [l, r, t - s, t],
            [l, r, b, b + s],
        ]
    }
}

/// Everything in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Frame width (px).
    pub width: usize,
    /// Frame height (px).
    pub height: usize,
    /// The beads, in any order (depth decides who hides whom).
    pub discs: Vec<Disc>,
    /// The box, if drawn.
    pub outline: Option<BoxOutline>,
}

/// Dark objects on a light background, or the reverse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    /// Objects darker than the background (back-lit beads).
    #[default]
    Dark,
    /// Objects lighter than the background.
    Bright,
}

/// How frames look: levels, illumination, noise, bit depth.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameOptions {
    /// Background grey level on the 8-bit scale.
    pub background: f64,
    /// Difference between object and background levels (8-bit scale, > 0).
    pub contrast: f64,
    /// Dark or light objects.
    pub polarity: Polarity,
    /// Relative brightness change from the left to the right edge (0 = even).
    pub illumination_gradient: f64,
    /// Relative brightness loss at the frame corners (radial, quadratic).
    pub vignetting: f64,
    /// Standard deviation of the Gaussian noise (8-bit grey levels).
    pub noise_sigma: f64,
    /// Seed of the noise; frame k uses a stream derived from (seed, k).
    pub seed: u64,
    /// 8 or 16 bits per pixel.
    pub bits: u8,
}

impl Default for FrameOptions {
    fn default() -> Self {
        FrameOptions {
            background: 200.0,
            contrast: 140.0,
            polarity: Polarity::Dark,
            illumination_gradient: 0.0,
            vignetting: 0.0,
            noise_sigma: 4.0,
            seed: 1,
            bits: 8,
        }
    }
}

impl FrameOptions {
    fn validate(&self) -> Result<()> {
        let finite = [
            ("background", self.background),
            ("contrast", self.contrast),
            ("illumination_gradient", self.illumination_gradient),
            ("vignetting", self.vignetting),
            ("noise_sigma", self.noise_sigma),
        ];
        for (k, v) in finite {
            if !v.is_finite() {
                return Err(Error::param(
                    k,
                    format!("expected a finite number, got {v}"),
                ));
            }
        }
        if self.contrast <= 0.0 {
            return Err(Error::param("contrast", "expected > 0 grey levels"));
        }
        if self.noise_sigma < 0.0 {
            return Err(Error::param("noise_sigma", "expected >= 0"));
        }
        if self.bits != 8 && self.bits != 16 {
            return Err(Error::param(
                "bits",
                format!("expected 8 or 16, got {}", self.bits),
            ));
        }
        Ok(())
    }
}

/// S(x) = integral of sqrt(r^2 - t^2) dt from 0 to x, for |x| <= r.
#[inline]
fn half_chord_integral(x: f64, r: f64) -> f64 {
    let x = x.clamp(-r, r);
    0.5 * (x * (r * r - x * x).max(0.0).sqrt() + r * r * (x / r).clamp(-1.0, 1.0).asin())
}

/// Area of the disc of radius r at the origin with x <= a and y <= b.
fn disc_corner_area(a: f64, b: f64, r: f64) -> f64 {
    if a <= -r || b <= -r {
        return 0.0;
    }
    let a = a.min(r);
    let s = |x: f64| half_chord_integral(x, r);
    // integral of the full chord 2 sqrt(r^2-x^2) over [lo, hi]
    let full = |lo: f64, hi: f64| if hi > lo { 2.0 * (s(hi) - s(lo)) } else { 0.0 };
    // integral of b + sqrt(r^2-x^2) over [lo, hi]
    let part = |lo: f64, hi: f64| {
        if hi > lo {
            b * (hi - lo) + s(hi) - s(lo)
        } else {
            0.0
        }
    };
    if b >= r {
        return full(-r, a);
    }
    let w = (r * r - b * b).sqrt();
    if b >= 0.0 {
        full(-r, a.min(-w)) + part(-w, a.min(w)) + full(w, a)
    } else {
        part(-w, a.min(w))
    }
}

/// Exact fraction of pixel (column c, row r) covered by the disc centred at
/// (cx, cy) px with radius `r_px`.
pub fn disc_pixel_coverage(c: f64, r: f64, cx: f64, cy: f64, r_px: f64) -> f64 {
    let (x0, x1) = (c - 0.5 - cx, c + 0.5 - cx);
    let (y0, y1) = (r - 0.5 - cy, r + 0.5 - cy);
    let a = disc_corner_area(x1, y1, r_px)
        - disc_corner_area(x0, y1, r_px)
        - disc_corner_area(x1, y0, r_px)
        + disc_corner_area(x0, y0, r_px);
    a.clamp(0.0, 1.0)
}

/// Adds the coverage of a sharp disc to `alpha` (weighted by `w`).
fn add_disc(alpha: &mut [f64], width: usize, height: usize, cx: f64, cy: f64, rad: f64, w: f64) {
    if rad <= 0.0 {
        return;
    }
    let c0 = ((cx - rad - 1.0).floor().max(0.0)) as usize;
    let r0 = ((cy - rad - 1.0).floor().max(0.0)) as usize;
    let c1 = ((cx + rad + 1.0).ceil()).min(width as f64 - 1.0);
    let r1 = ((cy + rad + 1.0).ceil()).min(height as f64 - 1.0);
    if c1 < 0.0 || r1 < 0.0 {
        return;
    }
    let (c1, r1) = (c1 as usize, r1 as usize);
    let inner = (rad - std::f64::consts::FRAC_1_SQRT_2).max(0.0);
    let outer = rad + std::f64::consts::FRAC_1_SQRT_2;
    for row in r0..=r1 {
        let dy = row as f64 - cy;
        for col in c0..=c1 {
            let dx = col as f64 - cx;
            let d = (dx * dx + dy * dy).sqrt();
            let cov = if d <= inner {
                1.0
            } else if d >= outer {
                0.0
            } else {
                disc_pixel_coverage(col as f64, row as f64, cx, cy, rad)
            };
            alpha[row * width + col] += w * cov;
        }
    }
}

/// Adds the coverage of the rectangle `[x0,x1] x [y0,y1]` (px) to `alpha`.
fn add_rect(alpha: &mut [f64], width: usize, height: usize, rect: [f64; 4], w: f64) {
    let [x0, x1, y0, y1] = rect;
    if x1 <= x0 || y1 <= y0 {
        return;
    }
    let overlap = |lo: f64, hi: f64, p: f64| ((p + 0.5).min(hi) - (p - 0.5).max(lo)).max(0.0);
    let c0 = (x0 - 0.5).floor().max(0.0) as usize;
    let r0 = (y0 - 0.5).floor().max(0.0) as usize;
    let c1 = (x1 + 0.5).ceil().min(width as f64 - 1.0);
    let r1 = (y1 + 0.5).ceil().min(height as f64 - 1.0);
    if c1 < 0.0 || r1 < 0.0 {
        return;
    }
    for row in r0..=r1 as usize {
        let oy = overlap(y0, y1, row as f64);
        if oy == 0.0 {
            continue;
        }
        for col in c0..=c1 as usize {
            alpha[row * width + col] += w * oy * overlap(x0, x1, col as f64);
        }
    }
}

/// Number of sub-positions used to blur a displacement of `len` px.
fn blur_steps(len: f64) -> usize {
    ((len * 4.0).ceil() as usize).max(1)
}

/// Object coverage alpha in [0, 1] of every pixel (row-major), before levels
/// and noise, weighted by each disc's [`Disc::shade`].
///
/// When all discs have the same shade, coverages are summed and clamped
/// (exact for objects that do not overlap). Otherwise the discs are
/// composited far to near ("over": `m = m (1 - a) + shade a`), so a nearer
/// disc covers a farther one with its own level.
pub fn coverage_map(scene: &Scene) -> Vec<f64> {
    let (w, h) = (scene.width, scene.height);
    let mut alpha = vec![0.0; w * h];
    if let Some(ob) = &scene.outline {
        let n = blur_steps(ob.blur_dx_px.abs());
        for k in 0..n {
            let f = if n == 1 {
                0.0
            } else {
                (k as f64 + 0.5) / n as f64 - 0.5
            };
            for rect in ob.rects(f * ob.blur_dx_px) {
                add_rect(&mut alpha, w, h, rect, 1.0 / n as f64);
            }
        }
    }
    let uniform = scene.discs.windows(2).all(|p| p[0].shade == p[1].shade);
    let draw = |buf: &mut Vec<f64>, d: &Disc| {
        let n = blur_steps(d.blur_dx_px.hypot(d.blur_dy_px));
        for k in 0..n {
            let f = if n == 1 {
                0.0
            } else {
                (k as f64 + 0.5) / n as f64 - 0.5
            };
            add_disc(
                buf,
                w,
                h,
                d.x_px + f * d.blur_dx_px,
                d.y_px + f * d.blur_dy_px,
                d.r_px,
                1.0 / n as f64,
            );
        }
    };
    if uniform {
        let shade = scene.discs.first().map_or(1.0, |d| d.shade);
        let mut discs = vec![0.0; w * h];
        for d in &scene.discs {
            draw(&mut discs, d);
        }
        for (a, b) in alpha.iter_mut().zip(&discs) {
            *a = a.min(1.0) + shade * b.min(1.0);
        }
    } else {
        let mut order: Vec<usize> = (0..scene.discs.len()).collect();
        order.sort_by(|&i, &j| {
            scene.discs[i]
                .z
                .total_cmp(&scene.discs[j].z)
                .then(i.cmp(&j))
        });
        let mut scratch = vec![0.0; w * h];
        for i in order {
            let d = &scene.discs[i];
            draw(&mut scratch, d);
            let reach = d.r_px + 0.5 * d.blur_dx_px.hypot(d.blur_dy_px) + 2.0;
            let c0 = (d.x_px - reach).floor().max(0.0) as usize;
            let r0 = (d.y_px - reach).floor().max(0.0) as usize;
            let c1 = ((d.x_px + reach).ceil().max(0.0) as usize).min(w.saturating_sub(1));
            let r1 = ((d.y_px + reach).ceil().max(0.0) as usize).min(h.saturating_sub(1));
            for row in r0..=r1 {
                for col in c0..=c1 {
                    let k = row * w + col;
                    let a = scratch[k].min(1.0);
                    alpha[k] = alpha[k] * (1.0 - a) + d.shade * a;
                    scratch[k] = 0.0;
                }
            }
        }
    }
    for a in &mut alpha {
        *a = a.clamp(0.0, 1.0);
    }
    alpha
}

/// Renders one frame of `scene`. `frame_index` selects the noise stream.
pub fn render_frame(scene: &Scene, opts: &FrameOptions, frame_index: u64) -> Result<GrayFrame> {
    opts.validate()?;
    if scene.width == 0 || scene.height == 0 {
        return Err(Error::param("frame size", "expected at least 1x1 px"));
    }
    let alpha = coverage_map(scene);
    let (w, h) = (scene.width, scene.height);
    let sign = match opts.polarity {
        Polarity::Dark => -1.0,
        Polarity::Bright => 1.0,
    };
    let unit = if opts.bits == 16 { 257.0 } else { 1.0 };
    let mut rng = ChaCha8Rng::seed_from_u64(
        opts.seed
            ^ frame_index
                .wrapping_add(1)
                .wrapping_mul(0x9E37_79B9_7F4A_7C15),
    );
    let noise = Normal::new(0.0, opts.noise_sigma.max(0.0))
        .map_err(|e| Error::param("noise_sigma", e.to_string()))?;
    let (xc, yc) = (0.5 * (w as f64 - 1.0), 0.5 * (h as f64 - 1.0));
    let rr = (xc * xc + yc * yc).max(1.0);
    let mut levels = Vec::with_capacity(w * h);
    for row in 0..h {
        for col in 0..w {
            let (dx, dy) = (col as f64 - xc, row as f64 - yc);
            let illum = 1.0 + opts.illumination_gradient * dx / (w as f64).max(1.0)
                - opts.vignetting * (dx * dx + dy * dy) / rr;
            let a = alpha[row * w + col];
            let mut v = illum * (opts.background + sign * opts.contrast * a);
            if opts.noise_sigma > 0.0 {
                v += noise.sample(&mut rng);
            }
            levels.push(v * unit);
        }
    }
    GrayFrame::from_f64(w, h, &levels, opts.bits)
}

/// Up to `n` discs of radius `r_px` placed at random in a `width x height`
/// frame by random sequential addition: each new centre is drawn uniformly,
/// at least 2 px from the border, and kept if its rim is at least `gap_px`
/// from every disc already placed. Stops after 200,000 draws, so a frame too
/// full for `n` discs gets fewer. For detector tests and benchmarks.
pub fn random_discs<R: rand::Rng>(
    rng: &mut R,
    width: usize,
    height: usize,
    r_px: f64,
    n: usize,
    gap_px: f64,
) -> Vec<Disc> {
    let mut v: Vec<Disc> = Vec::new();
    let mut tries = 0;
    while v.len() < n && tries < 200_000 {
        tries += 1;
        let x = rng.random_range(r_px + 2.0..width as f64 - r_px - 3.0);
        let y = rng.random_range(r_px + 2.0..height as f64 - r_px - 3.0);
        if v.iter()
            .all(|d| (d.x_px - x).hypot(d.y_px - y) >= 2.0 * r_px + gap_px)
        {
            v.push(Disc::new(x, y, r_px));
        }
    }
    v
}

/// Fraction of each disc's area (at mid-exposure) that the camera sees: not
/// hidden by nearer discs and inside the frame. Sampled on a 0.1 px grid.
pub fn visible_fractions(scene: &Scene) -> Vec<f64> {
    let step = 0.1;
    scene
        .discs
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let front: Vec<&Disc> = scene
                .discs
                .iter()
                .enumerate()
                .filter(|&(j, o)| {
                    j != i
                        && (o.z > d.z || (o.z == d.z && j > i))
                        && (o.x_px - d.x_px).hypot(o.y_px - d.y_px) < o.r_px + d.r_px
                })
                .map(|(_, o)| o)
                .collect();
            let n = (d.r_px / step).ceil() as i64;
            let (mut total, mut seen) = (0usize, 0usize);
            for iy in -n..=n {
                let y = d.y_px + (iy as f64 + 0.5) * step;
                for ix in -n..=n {
                    let x = d.x_px + (ix as f64 + 0.5) * step;
                    if (x - d.x_px).powi(2) + (y - d.y_px).powi(2) > d.r_px * d.r_px {
                        continue;
                    }
                    total += 1;
                    let inside = x >= -0.5
                        && y >= -0.5
                        && x <= scene.width as f64 - 0.5
                        && y <= scene.height as f64 - 0.5;
                    if inside
                        && !front
                            .iter()
                            .any(|o| (x - o.x_px).powi(2) + (y - o.y_px).powi(2) < o.r_px * o.r_px)
                    {
                        seen += 1;
                    }
                }
            }
            if total == 0 {
                0.0
            } else {
                seen as f64 / total as f64
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Supersampled coverage: the slow, obviously right twin.
    fn coverage_supersampled(c: f64, r: f64, cx: f64, cy: f64, rad: f64, n: usize) -> f64 {
        let mut k = 0;
        for i in 0..n {
            for j in 0..n {
                let x = c - 0.5 + (i as f64 + 0.5) / n as f64;
                let y = r - 0.5 + (j as f64 + 0.5) / n as f64;
                if (x - cx).powi(2) + (y - cy).powi(2) <= rad * rad {
                    k += 1;
                }
            }
        }
        k as f64 / (n * n) as f64
    }

    #[test]
    fn analytic_coverage_matches_supersampling() {
        let (cx, cy, rad) = (10.37, 9.81, 4.3);
        for row in 4..16 {
            for col in 4..17 {
                let a = disc_pixel_coverage(col as f64, row as f64, cx, cy, rad);
                let b = coverage_supersampled(col as f64, row as f64, cx, cy, rad, 400);
                assert!((a - b).abs() < 3e-3, "pixel ({col},{row}): {a} vs {b}");
            }
        }
        // a disc smaller than a pixel
        let a = disc_pixel_coverage(0.0, 0.0, 0.1, -0.2, 0.3);
        assert!((a - std::f64::consts::PI * 0.09).abs() < 1e-12);
    }

    #[test]
    fn coverage_sums_to_disc_area_and_centroid_is_centre() {
        let scene = Scene {
            width: 40,
            height: 40,
            discs: vec![Disc::new(19.23, 20.71, 7.7)],
            outline: None,
        };
        let alpha = coverage_map(&scene);
        let total: f64 = alpha.iter().sum();
        let area = std::f64::consts::PI * 7.7 * 7.7;
        assert!((total - area).abs() < 1e-9, "{total} vs {area}");
        let mx: f64 = alpha
            .iter()
            .enumerate()
            .map(|(i, a)| a * (i % 40) as f64)
            .sum::<f64>()
            / total;
        let my: f64 = alpha
            .iter()
            .enumerate()
            .map(|(i, a)| a * (i / 40) as f64)
            .sum::<f64>()
            / total;
        // pixel-centre sampling of the coverage moves the centroid by < 1e-3 px
        assert!(
            (mx - 19.23).abs() < 2e-3 && (my - 20.71).abs() < 2e-3,
            "{mx} {my}"
        );
    }

    #[test]
    fn nearer_disc_hides_farther() {
        let mut a = Disc::new(20.0, 20.0, 6.0);
        let mut b = Disc::new(26.0, 20.0, 6.0);
        a.z = 1.0; // a nearer
        b.z = 0.0;
        let scene = Scene {
            width: 50,
            height: 40,
            discs: vec![a, b],
            outline: None,
        };
        let v = visible_fractions(&scene);
        assert!((v[0] - 1.0).abs() < 1e-9);
        // lens overlap of two r=6 discs at distance 6
        let lens = 2.0 * 36.0 * (0.5f64).acos() - 3.0 * (144.0f64 - 36.0).sqrt();
        let expect = 1.0 - lens / (std::f64::consts::PI * 36.0);
        assert!((v[1] - expect).abs() < 0.01, "{} vs {expect}", v[1]);
        let alpha = coverage_map(&scene);
        assert!(alpha.iter().all(|&x| (0.0..=1.0).contains(&x)));
    }

    #[test]
    fn box_outline_area_and_polarity_and_bits() {
        let ob = BoxOutline {
            left_px: 10.3,
            right_px: 40.6,
            top_px: 8.2,
            bottom_px: 30.9,
            end_wall_px: 3.0,
            side_wall_px: 2.0,
            blur_dx_px: 0.0,
        };
        let scene = Scene {
            width: 60,
            height: 45,
            discs: vec![],
            outline: Some(ob),
        };
        let total: f64 = coverage_map(&scene).iter().sum();
        let expect = 2.0 * 3.0 * (22.7 + 4.0) + 2.0 * 2.0 * 30.3;
        assert!((total - expect).abs() < 1e-9, "{total} vs {expect}");
        let opts = FrameOptions {
            noise_sigma: 0.0,
            polarity: Polarity::Bright,
            background: 50.0,
            contrast: 100.0,
            bits: 16,
            ..Default::default()
        };
        let f = render_frame(&scene, &opts, 0).unwrap();
        assert_eq!(f.bits(), 16);
        assert_eq!(f.get(0, 0), 50.0 * 257.0);
        assert_eq!(f.get(8, 20), 150.0 * 257.0);
    }

    #[test]
    fn nearer_shaded_disc_covers_farther_with_its_own_level() {
        let mut near = Disc::new(20.0, 20.0, 6.0);
        near.z = 1.0;
        near.shade = 1.0;
        let mut far = Disc::new(26.0, 20.0, 6.0);
        far.shade = 0.5;
        let scene = Scene {
            width: 50,
            height: 40,
            discs: vec![far, near],
            outline: None,
        };
        let m = coverage_map(&scene);
        assert!((m[20 * 50 + 24] - 1.0).abs() < 1e-12); // inside both: the near level
        assert!((m[20 * 50 + 30] - 0.5).abs() < 1e-12); // far disc alone
        assert_eq!(m[0], 0.0);
    }

    #[test]
    fn noise_is_seeded_per_frame() {
        let scene = Scene {
            width: 16,
            height: 16,
            discs: vec![],
            outline: None,
        };
        let o = FrameOptions::default();
        assert_eq!(
            render_frame(&scene, &o, 3).unwrap(),
            render_frame(&scene, &o, 3).unwrap()
        );
        assert_ne!(
            render_frame(&scene, &o, 3).unwrap(),
            render_frame(&scene, &o, 4).unwrap()
        );
    }
}

/// Options of [`render_run`]. `None` fields take the experiment's camera.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Frame rate (frames per second); `None`: the experiment's camera.fps.
    pub fps: Option<f64>,
    /// Image scale (m per px); `None`: the experiment's camera.scale_m_per_px.
    pub scale_m_per_px: Option<f64>,
    /// Exposure time (s): objects blur over their motion during it (0: sharp).
    pub exposure_s: f64,
    /// Levels, illumination, noise, seed and bit depth.
    pub frame: FrameOptions,
    /// Thickness of the box walls as drawn (m).
    pub wall_m: f64,
    /// Free border around the box's travel (px).
    pub margin_px: f64,
    /// Depth cue: the farthest beads (z = -height/2) show this fraction less
    /// contrast than the nearest (z = +height/2), so that a nearer bead's rim
    /// stays visible where it hides a farther one (0: all alike).
    pub depth_shading: f64,
    /// Render at most this many seconds of the run (`None`: all of it).
    pub duration_s: Option<f64>,
    /// Worker threads (0: all cores).
    pub threads: usize,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            fps: None,
            scale_m_per_px: None,
            exposure_s: 0.0,
            frame: FrameOptions::default(),
            wall_m: 0.005,
            margin_px: 12.0,
            depth_shading: 0.5,
            duration_s: None,
            threads: 0,
            progress: false,
        }
    }
}

/// What [`render_run`] wrote.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RenderSummary {
    /// Frames written.
    pub frames: usize,
    /// Frame width (px).
    pub width_px: usize,
    /// Frame height (px).
    pub height_px: usize,
    /// Bead radius (px).
    pub bead_radius_px: f64,
    /// Frame rate used (frames per second).
    pub fps: f64,
    /// Scale used (m per px).
    pub scale_m_per_px: f64,
}

/// Positions of every bead at one sample time (index = bead id).
struct Sample {
    t_s: f64,
    xyz: Vec<[f64; 3]>,
}

fn read_particles(path: &std::path::Path) -> Result<Vec<Sample>> {
    use crate::io::{read_table, ColumnSpec};
    if !path.exists() {
        return Err(Error::file(
            path,
            "missing: run `gdamp simulate` with --particles to record bead positions",
        ));
    }
    let t = read_table(
        path,
        &[
            ColumnSpec::required(&["t_s"]),
            ColumnSpec::required(&["id"]),
            ColumnSpec::required(&["x_m"]),
            ColumnSpec::required(&["y_m"]),
            ColumnSpec::required(&["z_m"]),
        ],
    )?;
    let (ts, ids, xs, ys, zs) = (
        t.column(0),
        t.column(1),
        t.column(2),
        t.column(3),
        t.column(4),
    );
    let mut out: Vec<Sample> = Vec::new();
    for i in 0..t.len() {
        if ids[i] < 0.0 || ids[i].fract() != 0.0 || ids[i] > 1e7 {
            return Err(Error::parse(
                path,
                t.line_of(i),
                format!("id must be a whole number >= 0, got {}", ids[i]),
            ));
        }
        let id = ids[i] as usize;
        if out.last().is_none_or(|s| s.t_s != ts[i]) {
            if let Some(s) = out.last() {
                if ts[i] < s.t_s {
                    return Err(Error::parse(
                        path,
                        t.line_of(i),
                        format!("time {} s goes backwards (previous {} s)", ts[i], s.t_s),
                    ));
                }
            }
            out.push(Sample {
                t_s: ts[i],
                xyz: Vec::new(),
            });
        }
        let s = out.last_mut().expect("pushed");
        if s.xyz.len() <= id {
            s.xyz.resize(id + 1, [f64::NAN; 3]);
        }
        s.xyz[id] = [xs[i], ys[i], zs[i]];
    }
    if out.is_empty() {
        return Err(Error::file(path, "no bead positions"));
    }
    Ok(out)
}

/// Linear interpolation in a sorted time series; clamps at the ends.
fn interp(ts: &[f64], t: f64) -> (usize, f64) {
    if t <= ts[0] {
        return (0, 0.0);
    }
    let n = ts.len();
    if t >= ts[n - 1] {
        return (n - 1, 0.0);
    }
    let k = ts.partition_point(|&x| x <= t) - 1;
    let f = (t - ts[k]) / (ts[k + 1] - ts[k]);
    (k, f)
}

/// Renders the camera's view of the simulation run in `sim_dir`
/// (`run.json`, `trajectory.csv`, `particles.csv`) into `out_dir`:
/// `000000.png ...`, `camera.toml`, `truth.csv`
/// (`frame,id,x_px,y_px,r_px,visible_fraction`) and `box_truth.csv`
/// (`frame,x_px,y_px,left_px,right_px`). Frame k shows time k / fps; its
/// exposure is centred on that time and the truth is the position then.
pub fn render_run(
    sim_dir: &std::path::Path,
    out_dir: &std::path::Path,
    opts: &RenderOptions,
) -> Result<RenderSummary> {
    use crate::io::{read_table, ColumnSpec};
    use rayon::prelude::*;
    use std::io::Write;
    opts.frame.validate()?;
    let run_path = sim_dir.join("run.json");
    let text = std::fs::read_to_string(&run_path).map_err(|e| Error::io(&run_path, e))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::file(&run_path, format!("not JSON: {e}")))?;
    let exp: crate::config::Experiment = serde_json::from_value(
        v.get("experiment")
            .cloned()
            .ok_or_else(|| Error::file(&run_path, "no `experiment` object"))?,
    )
    .map_err(|e| Error::file(&run_path, format!("bad `experiment`: {e}")))?;
    let fps = opts.fps.unwrap_or(exp.camera.fps);
    let scale = opts.scale_m_per_px.unwrap_or(exp.camera.scale_m_per_px);
    if !(fps.is_finite() && fps > 0.0) {
        return Err(Error::param("fps", format!("expected > 0, got {fps}")));
    }
    if !(scale.is_finite() && scale > 0.0) {
        return Err(Error::param(
            "scale-m-per-px",
            format!("expected > 0, got {scale}"),
        ));
    }
    if !(opts.exposure_s >= 0.0 && opts.exposure_s.is_finite()) {
        return Err(Error::param("exposure-s", "expected >= 0 s"));
    }
    let traj_path = sim_dir.join("trajectory.csv");
    let traj = read_table(
        &traj_path,
        &[
            ColumnSpec::required(&["t_s"]),
            ColumnSpec::required(&["box_x_m"]),
        ],
    )?;
    let (tt, bx) = (traj.column(0).to_vec(), traj.column(1).to_vec());
    for i in 1..tt.len() {
        if tt[i] <= tt[i - 1] {
            return Err(Error::parse(
                &traj_path,
                traj.line_of(i),
                "t_s must increase",
            ));
        }
    }
    let parts = read_particles(&sim_dir.join("particles.csv"))?;
    let pt: Vec<f64> = parts.iter().map(|s| s.t_s).collect();
    let n_beads = parts.iter().map(|s| s.xyz.len()).max().unwrap_or(0);

    let l = exp.container.length_m;
    let wid = exp.container.width_m;
    let hgt = exp.container.height_m.max(1e-9);
    let wall = opts.wall_m;
    let radius_px = 0.5 * exp.particles.diameter_m / scale;
    let xmin = bx.iter().cloned().fold(f64::INFINITY, f64::min) - 0.5 * l - wall;
    let xmax = bx.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + 0.5 * l + wall;
    let width = ((xmax - xmin) / scale + 2.0 * opts.margin_px).ceil() as usize;
    let height = ((wid + 2.0 * wall) / scale + 2.0 * opts.margin_px).ceil() as usize;
    if width * height > 200_000_000 {
        return Err(Error::param(
            "scale-m-per-px",
            format!("frames of {width}x{height} px are too large"),
        ));
    }
    let ox = opts.margin_px - xmin / scale;
    let oy = 0.5 * (height as f64 - 1.0);
    let t_end = opts
        .duration_s
        .map_or(tt[tt.len() - 1], |d| d.min(tt[tt.len() - 1]));
    let n_frames = (t_end * fps + 1e-9).floor() as usize + 1;

    let box_at = |t: f64| -> f64 {
        let (k, f) = interp(&tt, t);
        if f == 0.0 {
            bx[k]
        } else {
            bx[k] + f * (bx[k + 1] - bx[k])
        }
    };
    let beads_at = |t: f64| -> Vec<[f64; 3]> {
        let (k, f) = interp(&pt, t);
        let a = &parts[k].xyz;
        let b = &parts[(k + 1).min(parts.len() - 1)].xyz;
        (0..n_beads)
            .map(|i| {
                let pa = a.get(i).copied().unwrap_or([f64::NAN; 3]);
                let pb = b.get(i).copied().unwrap_or(pa);
                [0, 1, 2].map(|j| pa[j] + f * (pb[j] - pa[j]))
            })
            .collect()
    };
    let scene_at = |k: usize| -> Scene {
        let t = k as f64 / fps;
        let (t0, t1) = (t - 0.5 * opts.exposure_s, t + 0.5 * opts.exposure_s);
        let (b, b0, b1) = (box_at(t), box_at(t0), box_at(t1));
        let (p, p0, p1) = (beads_at(t), beads_at(t0), beads_at(t1));
        let discs = (0..n_beads)
            .filter(|&i| p[i][0].is_finite())
            .map(|i| Disc {
                x_px: ox + p[i][0] / scale,
                y_px: oy + p[i][1] / scale,
                r_px: radius_px,
                z: p[i][2],
                blur_dx_px: (p1[i][0] - p0[i][0]) / scale,
                blur_dy_px: (p1[i][1] - p0[i][1]) / scale,
                // nearest face of the box (z = +H/2) full contrast, farthest 1 - depth_shading
                shade: 1.0 - opts.depth_shading * ((0.5 * hgt - p[i][2]) / hgt).clamp(0.0, 1.0),
            })
            .collect();
        Scene {
            width,
            height,
            discs,
            outline: Some(BoxOutline {
                left_px: ox + (b - 0.5 * l) / scale,
                right_px: ox + (b + 0.5 * l) / scale,
                top_px: oy - 0.5 * wid / scale,
                bottom_px: oy + 0.5 * wid / scale,
                end_wall_px: wall / scale,
                side_wall_px: wall / scale,
                blur_dx_px: (b1 - b0) / scale,
            }),
        }
    };

    crate::io::create_dir(out_dir)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads)
        .build()
        .map_err(|e| Error::invalid(format!("cannot start worker threads: {e}")))?;
    let mut truth = crate::io::AtomicFile::create(out_dir.join("truth.csv"))?;
    let mut box_truth = crate::io::AtomicFile::create(out_dir.join("box_truth.csv"))?;
    let werr = |n: &str, e: std::io::Error| Error::io(out_dir.join(n), e);
    writeln!(truth, "frame,id,x_px,y_px,r_px,visible_fraction")
        .map_err(|e| werr("truth.csv", e))?;
    writeln!(box_truth, "frame,x_px,y_px,left_px,right_px")
        .map_err(|e| werr("box_truth.csv", e))?;
    let bar = if opts.progress {
        indicatif::ProgressBar::new(n_frames as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let chunk = 64;
    for c0 in (0..n_frames).step_by(chunk) {
        let ks: Vec<usize> = (c0..(c0 + chunk).min(n_frames)).collect();
        let rows: Vec<Result<(Scene, Vec<f64>)>> = pool.install(|| {
            ks.par_iter()
                .map(|&k| {
                    let scene = scene_at(k);
                    let frame = render_frame(&scene, &opts.frame, k as u64)?;
                    crate::track::frames_io::write_png(
                        &out_dir.join(format!("{k:06}.png")),
                        &frame,
                    )?;
                    let vis = visible_fractions(&scene);
                    Ok((scene, vis))
                })
                .collect()
        });
        for (k, r) in ks.iter().zip(rows) {
            let (scene, vis) = r?;
            let ids: Vec<usize> = (0..n_beads)
                .filter(|&i| beads_at(*k as f64 / fps)[i][0].is_finite())
                .collect();
            for ((d, v), id) in scene.discs.iter().zip(&vis).zip(ids) {
                writeln!(truth, "{k},{id},{},{},{},{}", d.x_px, d.y_px, d.r_px, v)
                    .map_err(|e| werr("truth.csv", e))?;
            }
            if let Some(ob) = &scene.outline {
                let (cx, cy) = ob.centre();
                writeln!(box_truth, "{k},{cx},{cy},{},{}", ob.left_px, ob.right_px)
                    .map_err(|e| werr("box_truth.csv", e))?;
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    truth.commit()?;
    box_truth.commit()?;
    crate::track::frames_io::Camera {
        fps,
        scale_m_per_px: scale,
        origin_x_px: ox,
        origin_y_px: oy,
        polarity: opts.frame.polarity,
        bead_radius_px: radius_px,
        width_px: Some(width),
        height_px: Some(height),
        bits: Some(opts.frame.bits),
        exposure_s: Some(opts.exposure_s),
    }
    .write(&out_dir.join("camera.toml"))?;
    Ok(RenderSummary {
        frames: n_frames,
        width_px: width,
        height_px: height,
        bead_radius_px: radius_px,
        fps,
        scale_m_per_px: scale,
    })
}
