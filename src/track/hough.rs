//! The fast gradient Hough transform for circles (PHYSICS.md section 4), with
//! sub-pixel refinement.
//!
//! # Method
//!
//! 1. **Gradient.** A 3x3 Sobel operator in integer arithmetic on the raw
//!    8- or 16-bit rows (8-bit: AVX2, 16 pixels at a time, where the CPU has
//!    it). Its output divided by 8 is the brightness gradient in grey levels
//!    per pixel.
//! 2. **Threshold.** Pixels whose gradient magnitude exceeds the threshold are
//!    edge pixels. By default the threshold is `threshold_sigmas` times the
//!    noise of one gradient component, estimated robustly (median absolute
//!    value of the horizontal gradient over a subsample of rows).
//! 3. **Vote.** The gradient is the rim's outward normal for a dark disc on a
//!    light background (the brightness rises going out), inward for a light
//!    disc. Each edge pixel steps `r` px along the normal towards the centre
//!    and votes in a flat accumulator of one cell per pixel, one accumulator
//!    per polarity. For a radius range it votes at every whole radius.
//! 4. **Peaks.** Cells whose 3x3 vote sum reaches `min_votes_fraction` of the
//!    circumference `2 pi r` are candidates; non-maximum suppression keeps the
//!    strongest within `min_distance_px`. Only the neighbourhoods of the cells
//!    that reached a ninth of that count while voting are visited (the voting
//!    lists them), not the whole map. The coarse centre is the vote-weighted
//!    mean of the accumulator around the peak.
//! 5. **Refine.** A Gauss-Newton fit, with Huber weights, of a disc image model
//!    `B_o + (L - B_o) * clamp((r - rho)/w + 1/2, 0, 1)` (rho: distance of the
//!    pixel centre from (cx, cy)) to the pixels of an annulus around the rim
//!    (gathered around the fit's start, the coarse circle or on a refit the
//!    first fit, rounded to a quarter pixel, and again if the fit moves off
//!    it).
//!    The disc level L, centre, radius and edge width w are shared; the
//!    background B_o = B + b_o is the disc's common one plus a deviation of
//!    each octant (45-degree sector), tied to 0 by a weak prior, so that a disc
//!    whose surroundings differ around its rim (a wall, other discs, uneven
//!    light) fits each part with its own background, and an octant where the
//!    surroundings match the disc (contrast of the wrong sign) leaves the fit.
//!    Pixels on or inside a neighbouring detection are masked, so touching and
//!    half-hidden discs keep the part of their rim that is theirs; a neighbour
//!    the disc clearly lies in front of (its rim shows inside the neighbour,
//!    the neighbour's does not show inside it) does not mask it. The ramp is
//!    the exact coverage of an axis-aligned straight edge when w = 1 px; w is
//!    fitted so that blurred edges fit too. Candidates whose fit fails are
//!    dropped: fewer than three octants whose own pixels show a contrast of
//!    the disc's sign 6 standard errors clear of the noise, drift by more than
//!    half a radius, a radius outside the range, or an edge as wide as half
//!    the radius (a diffuse glow, not a rim).
//!
//! Coordinates follow the crate's image convention: pixel (col c, row r) is
//! centred at (c, r), x right, y down.
//!
//! ```
//! use gdamp::render::frames::{render_frame, Disc, FrameOptions, Scene};
//! use gdamp::track::hough::{detect_circles, HoughOptions};
//! let scene = Scene { width: 80, height: 60, discs: vec![Disc::new(40.3, 29.8, 10.0)], outline: None };
//! let frame = render_frame(&scene, &FrameOptions::default(), 0).unwrap();
//! let found = detect_circles(&frame, &HoughOptions::fixed(10.0)).unwrap();
//! assert_eq!(found.len(), 1);
//! assert!((found[0].x_px - 40.3).abs() < 0.1 && (found[0].y_px - 29.8).abs() < 0.1);
//! ```

use crate::error::{Error, Result};
use crate::render::frames::{GrayFrame, Pixels, Polarity};

/// Options of [`detect_circles`]. Lengths in px, levels in grey levels of the
/// frame's own bit depth.
#[derive(Debug, Clone, PartialEq)]
pub struct HoughOptions {
    /// Smallest radius sought (px).
    pub radius_min_px: f64,
    /// Largest radius sought (px); equal to `radius_min_px` for a known radius.
    pub radius_max_px: f64,
    /// Disc polarity, or `None` to look for both.
    pub polarity: Option<Polarity>,
    /// Gradient magnitude threshold (grey levels per px); `None`: automatic.
    pub edge_threshold: Option<f64>,
    /// Automatic threshold: this many noise standard deviations of one
    /// gradient component.
    pub threshold_sigmas: f64,
    /// A peak needs this fraction of 2 pi r votes (0.3: about a third of a rim).
    pub min_votes_fraction: f64,
    /// Two centres closer than this are one disc (px); `None`: 0.75 r_min.
    pub min_distance_px: Option<f64>,
    /// Sub-pixel refinement (true) or the coarse accumulator centres (false).
    pub refine: bool,
}

impl HoughOptions {
    /// Options for discs of one known radius.
    pub fn fixed(radius_px: f64) -> Self {
        Self::range(radius_px, radius_px)
    }

    /// Options for discs with radii in `[min, max]` px.
    pub fn range(radius_min_px: f64, radius_max_px: f64) -> Self {
        HoughOptions {
            radius_min_px,
            radius_max_px,
            polarity: None,
            edge_threshold: None,
            threshold_sigmas: 3.0,
            min_votes_fraction: 0.3,
            min_distance_px: None,
            refine: true,
        }
    }

    /// Checks the options against a frame of `width` x `height` px.
    pub fn validate(&self, width: usize, height: usize) -> Result<()> {
        let (a, b) = (self.radius_min_px, self.radius_max_px);
        if !(a.is_finite() && b.is_finite()) || a < 1.5 || b < a {
            return Err(Error::param(
                "radius",
                format!("expected 1.5 <= min <= max px, got {a}:{b}"),
            ));
        }
        let largest = 0.5 * width.max(height) as f64;
        if a > largest {
            return Err(Error::param(
                "radius",
                format!(
                    "radius {a} px is larger than the {width}x{height} px frame can show (at most {largest} px)"
                ),
            ));
        }
        if !(self.min_votes_fraction > 0.0 && self.min_votes_fraction.is_finite()) {
            return Err(Error::param("min_votes_fraction", "expected > 0"));
        }
        if let Some(t) = self.edge_threshold {
            if !(t > 0.0 && t.is_finite()) {
                return Err(Error::param(
                    "edge_threshold",
                    "expected > 0 grey levels per px",
                ));
            }
        }
        if !self.threshold_sigmas.is_finite() || self.threshold_sigmas <= 0.0 {
            return Err(Error::param("threshold_sigmas", "expected > 0"));
        }
        Ok(())
    }
}

/// One circle found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Centre, column coordinate (px).
    pub x_px: f64,
    /// Centre, row coordinate (px).
    pub y_px: f64,
    /// Radius (px).
    pub r_px: f64,
    /// Votes at the peak divided by the circumference 2 pi r (about 1 to 2
    /// for a whole sharp rim, less for a partly hidden one).
    pub score: f64,
    /// Dark or light disc.
    pub polarity: Polarity,
}

/// A cheap hasher for the integer keys of the bucket grids (grid cells,
/// indices): a multiply-rotate mix. The maps are only looked up, never
/// iterated, so the hash has no effect on any result.
#[derive(Default, Clone, Copy)]
pub(crate) struct CellHasher(u64);

impl std::hash::Hasher for CellHasher {
    #[inline]
    fn finish(&self) -> u64 {
        self.0
    }
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    #[inline]
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    #[inline]
    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }
    #[inline]
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

/// A hash map keyed by grid cells or indices, with [`CellHasher`].
pub(crate) type CellMap<K, V> =
    std::collections::HashMap<K, V, std::hash::BuildHasherDefault<CellHasher>>;

/// An edge pixel: position and raw Sobel components (8x grey levels per px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Edge {
    pub x: u32,
    pub y: u32,
    pub gx: i32,
    pub gy: i32,
}

/// Sobel gradient and threshold of one frame: the edge pixels in raster order.
pub(crate) struct EdgeMap {
    pub edges: Vec<Edge>,
    /// Index in `edges` of the first edge of each row (len height + 1).
    pub row_start: Vec<usize>,
}

thread_local! {
    /// The edge list of the thread's last frame, whose memory the next frame
    /// reuses: a fresh list of some 10^5 edges costs page faults and copies
    /// as it grows (measured with the vote map's reuse in mind).
    static EDGE_POOL: std::cell::RefCell<Vec<Edge>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// An empty edge list with room for `cap` edges, from the thread's pool.
fn edge_buffer(cap: usize) -> Vec<Edge> {
    let mut v = EDGE_POOL.with(|p| p.take());
    v.clear();
    v.reserve(cap);
    v
}

impl Drop for EdgeMap {
    fn drop(&mut self) {
        let v = std::mem::take(&mut self.edges);
        // keep the larger of the two lists' memory
        EDGE_POOL.with(|p| {
            let mut p = p.borrow_mut();
            if v.capacity() > p.capacity() {
                *p = v;
            }
        });
    }
}

trait Level: Copy + Send + Sync {
    /// 8-bit levels: squared Sobel magnitudes fit in i32 (at most 2 x 1020^2).
    const NARROW: bool;
    fn i(self) -> i32;
}
impl Level for u8 {
    const NARROW: bool = true;
    #[inline(always)]
    fn i(self) -> i32 {
        self as i32
    }
}
impl Level for u16 {
    const NARROW: bool = false;
    #[inline(always)]
    fn i(self) -> i32 {
        self as i32
    }
}

/// Raw Sobel components for interior columns of one row into `gx`, `gy`
/// (index = column; columns 0 and w-1 are left 0).
#[inline]
fn sobel_row<T: Level>(up: &[T], mid: &[T], dn: &[T], gx: &mut [i32], gy: &mut [i32]) {
    let w = mid.len();
    if w < 3 {
        return;
    }
    let (gx, gy) = (&mut gx[1..w - 1], &mut gy[1..w - 1]);
    let n = w - 2;
    let (u0, u1, u2) = (&up[..n], &up[1..n + 1], &up[2..n + 2]);
    let (m0, m2) = (&mid[..n], &mid[2..n + 2]);
    let (d0, d1, d2) = (&dn[..n], &dn[1..n + 1], &dn[2..n + 2]);
    for k in 0..n {
        let x = (u2[k].i() + 2 * m2[k].i() + d2[k].i()) - (u0[k].i() + 2 * m0[k].i() + d0[k].i());
        let y = (d0[k].i() + 2 * d1[k].i() + d2[k].i()) - (u0[k].i() + 2 * u1[k].i() + u2[k].i());
        gx[k] = x;
        gy[k] = y;
    }
}

/// The value of rank `k` (0-based, k < len) of `v`: the smallest t with
/// more than k values <= t, found by bisection over 0..=`top` (every value
/// is <= top), each step a count of the values <= t in a loop that
/// vectorises (16-bit lanes). Faster than counting them in a table: the
/// table's scattered increments are one dependent load and store a value.
#[inline(always)]
pub(crate) fn rank_by_bisection<T: Copy + Into<u16>>(v: &[T], k: usize, top: u16) -> u16 {
    let (mut lo, mut hi) = (0u16, top);
    while lo < hi {
        let t = lo + (hi - lo) / 2;
        // in blocks whose counts fit the 16-bit lanes
        let le: usize = v
            .chunks(u16::MAX as usize)
            .map(|c| c.iter().fold(0u16, |a, &x| a + (x.into() <= t) as u16) as usize)
            .sum();
        if le > k {
            hi = t;
        } else {
            lo = t + 1;
        }
    }
    lo
}

/// Noise standard deviation of one raw Sobel component, from the median
/// absolute horizontal gradient over every 16th row (the value of rank n/2
/// of the n values, found by counting: they are small integers).
#[inline(always)]
fn sobel_noise<T: Level>(px: &[T], w: usize, h: usize) -> f64 {
    if w < 3 || h < 3 {
        return 0.0;
    }
    // |gx| <= 4 * max level; 8-bit levels' |gx| are kept, all rows', for a
    // bisection of their rank (see rank_by_bisection), in a buffer the
    // thread reuses (some 10^5 values: no allocation and page faults a frame)
    thread_local! {
        static ABS: std::cell::RefCell<Vec<u16>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    let mut vals: Vec<i32> = Vec::new();
    let mut abs16: Vec<u16> = if T::NARROW {
        let mut v = ABS.with(|b| b.take());
        v.clear();
        v.reserve((h - 2).div_ceil(16) * (w - 2));
        v
    } else {
        Vec::new()
    };
    let mut n = 0usize;
    let mut r = 1;
    while r + 1 < h {
        let (up, mid, dn) = (
            &px[(r - 1) * w..r * w],
            &px[r * w..(r + 1) * w],
            &px[(r + 1) * w..(r + 2) * w],
        );
        // the next sampled rows are read from memory while this one is
        // counted (a frame is often not in the cache)
        #[cfg(target_arch = "x86_64")]
        if r + 17 < h {
            let next = &px[(r + 15) * w..(r + 18) * w];
            for k in (0..next.len()).step_by(64 / std::mem::size_of::<T>()) {
                // SAFETY: a prefetch of an element of the frame (a hint only)
                unsafe {
                    use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
                    _mm_prefetch(next.as_ptr().add(k) as *const i8, _MM_HINT_T0)
                };
            }
        }
        if T::NARROW {
            // |gx| of the row in a loop that vectorises (inlined, so with
            // the caller's AVX2)
            let n = w - 2;
            let at = abs16.len();
            abs16.resize(at + n, 0);
            let (u0, u2) = (&up[..n], &up[2..n + 2]);
            let (m0, m2) = (&mid[..n], &mid[2..n + 2]);
            let (d0, d2) = (&dn[..n], &dn[2..n + 2]);
            for (k, o) in abs16[at..].iter_mut().enumerate() {
                let gx = (u2[k].i() + 2 * m2[k].i() + d2[k].i())
                    - (u0[k].i() + 2 * m0[k].i() + d0[k].i());
                *o = gx.unsigned_abs() as u16;
            }
        } else {
            for c in 1..w - 1 {
                let gx = (up[c + 1].i() + 2 * mid[c + 1].i() + dn[c + 1].i())
                    - (up[c - 1].i() + 2 * mid[c - 1].i() + dn[c - 1].i());
                vals.push(gx.abs());
            }
        }
        n += w - 2;
        r += 16;
    }
    if n == 0 {
        return 0.0;
    }
    if T::NARROW {
        let m = rank_by_bisection(&abs16, n / 2, 4 * 255);
        ABS.with(|b| b.replace(abs16));
        return m as f64 / 0.6745;
    }
    let hist: Vec<u32> = {
        let top = vals.iter().copied().max().unwrap_or(0) as usize;
        let mut hist = vec![0u32; top + 1];
        for &v in &vals {
            hist[v as usize] += 1;
        }
        hist
    };
    let mid = n / 2;
    let mut seen = 0usize;
    let mut m = hist.len().saturating_sub(1);
    for (v, &c) in hist.iter().enumerate() {
        seen += c as usize;
        if seen > mid {
            m = v;
            break;
        }
    }
    m as f64 / 0.6745
}

fn edge_map_typed<T: Level>(px: &[T], w: usize, h: usize, thr_raw: f64) -> EdgeMap {
    let thr2 = (thr_raw * thr_raw).min(i64::MAX as f64) as i64;
    let thr2_32 = thr2.min(i32::MAX as i64) as i32;
    let mut edges = edge_buffer(0);
    let mut row_start = vec![0usize; h + 1];
    let (mut gx, mut gy) = (vec![0i32; w], vec![0i32; w]);
    let mut hot = vec![false; w];
    for r in 0..h {
        row_start[r] = edges.len();
        if r == 0 || r + 1 >= h || w < 3 {
            continue;
        }
        sobel_row(
            &px[(r - 1) * w..r * w],
            &px[r * w..(r + 1) * w],
            &px[(r + 1) * w..(r + 2) * w],
            &mut gx,
            &mut gy,
        );
        // branch-free threshold over the row (vectorises), then a sparse scan
        if T::NARROW {
            for ((o, &x), &y) in hot.iter_mut().zip(&gx).zip(&gy) {
                *o = x * x + y * y > thr2_32;
            }
        } else {
            for ((o, &x), &y) in hot.iter_mut().zip(&gx).zip(&gy) {
                *o = (x as i64) * (x as i64) + (y as i64) * (y as i64) > thr2;
            }
        }
        for (c0, chunk) in hot.chunks(32).enumerate() {
            if !chunk.iter().any(|&b| b) {
                continue;
            }
            for (k, &b) in chunk.iter().enumerate() {
                let c = c0 * 32 + k;
                if b && c >= 1 && c + 1 < w {
                    edges.push(Edge {
                        x: c as u32,
                        y: r as u32,
                        gx: gx[c],
                        gy: gy[c],
                    });
                }
            }
        }
    }
    row_start[h] = edges.len();
    EdgeMap { edges, row_start }
}

/// The 8-bit edge map: the same Sobel components and threshold as
/// [`edge_map_typed`], in 16-bit lanes (|component| <= 4 * 255), with the
/// squared magnitude in 32 bits, so that twice as many pixels go in a vector.
#[inline(always)]
fn edge_map_u8_body(px: &[u8], w: usize, h: usize, thr_raw: f64) -> EdgeMap {
    let thr2 = (thr_raw * thr_raw).min(i32::MAX as f64) as i32;
    let mut edges = edge_buffer(w * h / 32);
    let mut row_start = vec![0usize; h + 1];
    let (mut gx, mut gy) = (vec![0i16; w], vec![0i16; w]);
    let mut hot = vec![0u8; w];
    for r in 0..h {
        row_start[r] = edges.len();
        if r == 0 || r + 1 >= h || w < 3 {
            continue;
        }
        let (up, mid, dn) = (
            &px[(r - 1) * w..r * w],
            &px[r * w..(r + 1) * w],
            &px[(r + 1) * w..(r + 2) * w],
        );
        let n = w - 2;
        let (u0, u1, u2) = (&up[..n], &up[1..n + 1], &up[2..n + 2]);
        let (m0, m2) = (&mid[..n], &mid[2..n + 2]);
        let (d0, d1, d2) = (&dn[..n], &dn[1..n + 1], &dn[2..n + 2]);
        let (gxs, gys, hs) = (&mut gx[1..n + 1], &mut gy[1..n + 1], &mut hot[1..n + 1]);
        for k in 0..n {
            let i = |v: u8| v as i16;
            let x = (i(u2[k]) + 2 * i(m2[k]) + i(d2[k])) - (i(u0[k]) + 2 * i(m0[k]) + i(d0[k]));
            let y = (i(d0[k]) + 2 * i(d1[k]) + i(d2[k])) - (i(u0[k]) + 2 * i(u1[k]) + i(u2[k]));
            gxs[k] = x;
            gys[k] = y;
            let m = (x as i32) * (x as i32) + (y as i32) * (y as i32);
            hs[k] = (m > thr2) as u8;
        }
        // the hot columns as bits, visited by their trailing zeros
        for (c0, chunk) in hot.chunks(64).enumerate() {
            let mut mask = chunk
                .iter()
                .enumerate()
                .fold(0u64, |m, (k, &b)| m | ((b as u64) << k));
            while mask != 0 {
                let c = c0 * 64 + mask.trailing_zeros() as usize;
                mask &= mask - 1;
                edges.push(Edge {
                    x: c as u32,
                    y: r as u32,
                    gx: gx[c] as i32,
                    gy: gy[c] as i32,
                });
            }
        }
    }
    row_start[h] = edges.len();
    EdgeMap { edges, row_start }
}

/// The 8-bit edge map with AVX2 intrinsics, 32 pixels at a time: the Sobel
/// components in 16-bit lanes, the squared magnitude of each pixel by one
/// multiply-add of its interleaved (gx, gy) pair, compared with the threshold
/// and packed to one mask bit per pixel. A row's components go to a row
/// buffer and its mask bits to a row bit set (stores without branches), then
/// the set bits are visited by their trailing zeros and written as edges.
/// The same integers as [`edge_map_typed`], so the same edges in the same order.
/// (Tried and slower: even and odd columns from one 32-byte load by a mask
/// and a shift instead of the zero-extending loads, 0.41 against 0.38 ms a
/// 1024 x 1024 frame; listing each mask word's bits 8 at a time without a
/// branch before writing the edges, 0.43 against 0.39 ms.)
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn edge_map_u8_avx2(px: &[u8], w: usize, h: usize, thr_raw: f64) -> EdgeMap {
    use std::arch::x86_64::*;
    let thr2 = (thr_raw * thr_raw).min(i32::MAX as f64) as i32;
    let mut edges = edge_buffer(w * h / 32);
    let mut row_start = vec![0usize; h + 1];
    if w < 3 || h < 3 {
        return EdgeMap { edges, row_start };
    }
    let tv = _mm256_set1_epi32(thr2);
    // interior columns, indexed k = column - 1; the buffers hold whole words
    let n = w - 2;
    let words = n.div_ceil(64);
    let mut gxr = vec![0i16; words * 64];
    let mut gyr = vec![0i16; words * 64];
    let mut bits = vec![0u64; words];
    for r in 1..h - 1 {
        row_start[r] = edges.len();
        let (up, mid, dn) = (
            &px[(r - 1) * w..r * w],
            &px[r * w..(r + 1) * w],
            &px[(r + 1) * w..(r + 2) * w],
        );
        // 16 columns from c: zero-extended to 16-bit lanes
        macro_rules! ld {
            ($row:expr, $c:expr) => {{
                let c: usize = $c;
                debug_assert!(c + 16 <= $row.len());
                // SAFETY: c + 16 <= row.len(), by the loop bound below
                unsafe {
                    _mm256_cvtepu8_epi16(_mm_loadu_si128($row.as_ptr().add(c) as *const __m128i))
                }
            }};
        }
        // (gx, gy, compare mask as 16-bit lanes) of columns c..c+16
        macro_rules! sobel16 {
            ($c:expr) => {{
                let c: usize = $c;
                let (u0, u1, u2) = (ld!(up, c - 1), ld!(up, c), ld!(up, c + 1));
                let (m0, m2) = (ld!(mid, c - 1), ld!(mid, c + 1));
                let (d0, d1, d2) = (ld!(dn, c - 1), ld!(dn, c), ld!(dn, c + 1));
                let right = _mm256_add_epi16(_mm256_add_epi16(u2, d2), _mm256_add_epi16(m2, m2));
                let left = _mm256_add_epi16(_mm256_add_epi16(u0, d0), _mm256_add_epi16(m0, m0));
                let gx = _mm256_sub_epi16(right, left);
                let down = _mm256_add_epi16(_mm256_add_epi16(d0, d2), _mm256_add_epi16(d1, d1));
                let upper = _mm256_add_epi16(_mm256_add_epi16(u0, u2), _mm256_add_epi16(u1, u1));
                let gy = _mm256_sub_epi16(down, upper);
                let lo = _mm256_unpacklo_epi16(gx, gy);
                let hi = _mm256_unpackhi_epi16(gx, gy);
                let clo = _mm256_cmpgt_epi32(_mm256_madd_epi16(lo, lo), tv);
                let chi = _mm256_cmpgt_epi32(_mm256_madd_epi16(hi, hi), tv);
                // unpack and pack both work within 128-bit halves: pixel order again
                (gx, gy, _mm256_packs_epi32(clo, chi))
            }};
        }
        // interior columns k+1..k+33 as 32 mask bits from bit k (k + 34 <= w:
        // the loads reach column k + 33), their components stored
        macro_rules! block32 {
            ($k:expr) => {{
                let k: usize = $k;
                let (gxa, gya, ma) = sobel16!(k + 1);
                let (gxb, gyb, mb) = sobel16!(k + 17);
                // SAFETY: k + 32 <= n <= the buffers' length
                unsafe {
                    let (x, y) = (gxr.as_mut_ptr().add(k), gyr.as_mut_ptr().add(k));
                    _mm256_storeu_si256(x as *mut __m256i, gxa);
                    _mm256_storeu_si256(x.add(16) as *mut __m256i, gxb);
                    _mm256_storeu_si256(y as *mut __m256i, gya);
                    _mm256_storeu_si256(y.add(16) as *mut __m256i, gyb);
                }
                // bytes [a0-7 b0-7 | a8-15 b8-15], reordered to a0-15 b0-15
                let m8 = _mm256_permute4x64_epi64(_mm256_packs_epi16(ma, mb), 0xD8);
                _mm256_movemask_epi8(m8) as u32
            }};
        }
        bits.iter_mut().for_each(|b| *b = 0);
        let mut k0 = 0usize;
        while k0 + 34 <= w {
            bits[k0 / 64] |= (block32!(k0) as u64) << (k0 % 64);
            k0 += 32;
        }
        if k0 < n && n >= 32 {
            // the last columns in a block that overlaps the one before (the
            // same components again), keeping the bits of the new columns
            let k = n - 32;
            let m = (block32!(k) as u64) >> (k0 - k) << (k0 - k);
            let (j, s) = (k / 64, k % 64);
            bits[j] |= m << s;
            if s > 32 {
                bits[j + 1] |= m >> (64 - s);
            }
            k0 = n;
        }
        // the last columns of a narrow frame one at a time
        for k in k0..n {
            let c = k + 1;
            let i = |v: u8| v as i32;
            let x = (i(up[c + 1]) + 2 * i(mid[c + 1]) + i(dn[c + 1]))
                - (i(up[c - 1]) + 2 * i(mid[c - 1]) + i(dn[c - 1]));
            let y = (i(dn[c - 1]) + 2 * i(dn[c]) + i(dn[c + 1]))
                - (i(up[c - 1]) + 2 * i(up[c]) + i(up[c + 1]));
            gxr[k] = x as i16;
            gyr[k] = y as i16;
            bits[k / 64] |= ((x * x + y * y > thr2) as u64) << (k % 64);
        }
        // the row's edges, at most n of them
        edges.reserve(n);
        let mut len = edges.len();
        let out = edges.as_mut_ptr();
        for (j, &word) in bits.iter().enumerate() {
            let mut m = word;
            while m != 0 {
                let k = j * 64 + m.trailing_zeros() as usize;
                m &= m - 1;
                // SAFETY: k < n (bits past n are 0) and at most n edges are
                // written past the reserved length
                unsafe {
                    out.add(len).write(Edge {
                        x: (k + 1) as u32,
                        y: r as u32,
                        gx: *gxr.get_unchecked(k) as i32,
                        gy: *gyr.get_unchecked(k) as i32,
                    });
                }
                len += 1;
            }
        }
        // SAFETY: the edges up to len are written
        unsafe { edges.set_len(len) };
    }
    row_start[h - 1] = edges.len();
    row_start[h] = edges.len();
    EdgeMap { edges, row_start }
}

/// Whether the CPU has AVX2 (the vectorised loops are compiled twice, with
/// and without it; both compute exactly the same values).
pub(crate) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

fn edge_map_u8(px: &[u8], w: usize, h: usize, thr_raw: f64) -> EdgeMap {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU has AVX2
        return unsafe { edge_map_u8_avx2(px, w, h, thr_raw) };
    }
    edge_map_u8_body(px, w, h, thr_raw)
}

/// [`sobel_noise`] of an 8-bit frame, compiled with AVX2 where the CPU has it
/// (the row's |gx| loop in 16 lanes; the same integers, so the same value).
fn sobel_noise_u8(px: &[u8], w: usize, h: usize) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2(px: &[u8], w: usize, h: usize) -> f64 {
            sobel_noise(px, w, h)
        }
        // SAFETY: the CPU has AVX2
        return unsafe { avx2(px, w, h) };
    }
    sobel_noise(px, w, h)
}

/// The edge threshold actually used, in raw Sobel units (8x grey levels per px).
fn raw_threshold(frame: &GrayFrame, opts: &HoughOptions) -> f64 {
    let (w, h) = (frame.width, frame.height);
    if let Some(t) = opts.edge_threshold {
        return 8.0 * t;
    }
    let sigma = match &frame.pixels {
        Pixels::U8(p) => sobel_noise_u8(p, w, h),
        Pixels::U16(p) => sobel_noise(p, w, h),
    };
    // Floor: 2 grey levels per px on the 8-bit scale, so a noiseless frame
    // does not turn quantisation steps into edges.
    let floor = 8.0 * 2.0 * frame.max_level() / 255.0;
    (opts.threshold_sigmas * sigma).max(floor)
}

pub(crate) fn edge_map(frame: &GrayFrame, thr_raw: f64) -> EdgeMap {
    let (w, h) = (frame.width, frame.height);
    match &frame.pixels {
        Pixels::U8(p) => edge_map_u8(p, w, h, thr_raw),
        Pixels::U16(p) => edge_map_typed(p, w, h, thr_raw),
    }
}

/// The radii voted at: every whole px from min to max (just `min` if fixed).
fn vote_radii(opts: &HoughOptions) -> Vec<f32> {
    let (a, b) = (opts.radius_min_px, opts.radius_max_px);
    if b - a < 1e-9 {
        return vec![a as f32];
    }
    let n = (b - a).ceil() as usize;
    (0..=n)
        .map(|k| (a + (b - a) * k as f64 / n as f64) as f32)
        .collect()
}

/// Accumulates the votes of `edges` for one polarity (sign -1: dark discs,
/// step against the gradient), and lists in `seeds` every cell whose count
/// reaches `cell_min` (each once: the count passes that value once).
#[allow(clippy::too_many_arguments)]
fn vote(
    edges: &[Edge],
    w: usize,
    h: usize,
    radii: &[f32],
    sign: f32,
    acc: &mut [u16],
    cell_min: u16,
    seeds: &mut Vec<u32>,
) {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // SAFETY: the CPU has AVX2
        return unsafe { vote_avx2(edges, w, h, radii, sign, acc, cell_min, seeds) };
    }
    vote_body(edges, w, h, radii, sign, acc, cell_min, seeds)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn vote_avx2(
    edges: &[Edge],
    w: usize,
    h: usize,
    radii: &[f32],
    sign: f32,
    acc: &mut [u16],
    cell_min: u16,
    seeds: &mut Vec<u32>,
) {
    vote_body(edges, w, h, radii, sign, acc, cell_min, seeds)
}

/// [`vote`], compiled with and without AVX2 (the same arithmetic).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn vote_body(
    edges: &[Edge],
    w: usize,
    h: usize,
    radii: &[f32],
    sign: f32,
    acc: &mut [u16],
    cell_min: u16,
    seeds: &mut Vec<u32>,
) {
    // a chunk of edges at a time: their unit normals and then, per radius,
    // their cells (loops without stores to the map, which vectorise), then
    // the counts. The same f32 arithmetic as one edge at a time, and the
    // counts and seeds do not depend on the order of the votes
    const CH: usize = 64;
    let (wf, hf) = (w as f32, h as f32);
    let (mut px, mut py) = ([0.0f32; CH], [0.0f32; CH]);
    let (mut nx, mut ny) = ([0.0f32; CH], [0.0f32; CH]);
    let mut cell = [0u32; CH];
    const OUT: u32 = u32::MAX;
    for chunk in edges.chunks(CH) {
        let n = chunk.len();
        for (k, e) in chunk.iter().enumerate() {
            let (gx, gy) = (e.gx as f32, e.gy as f32);
            let inv = 1.0 / (gx * gx + gy * gy).sqrt();
            nx[k] = sign * gx * inv;
            ny[k] = sign * gy * inv;
            // through i32 (columns and rows fit it): u32 -> f32 does not vectorise
            px[k] = e.x as i32 as f32;
            py[k] = e.y as i32 as f32;
        }
        for &r in radii {
            for k in 0..n {
                // floor(v) >= 0 iff v >= 0, floor(v) < w iff v < w (w whole), and
                // for v >= 0 truncation is floor: the cell of the reference's
                // floor() without a libm call
                let vx = px[k] + r * nx[k] + 0.5;
                let vy = py[k] + r * ny[k] + 0.5;
                let inside = vx >= 0.0 && vy >= 0.0 && vx < wf && vy < hf;
                // clamped into the frame (which changes only cells outside
                // it, dropped below) and so in i32 range
                let (cx, cy) = (vx.max(0.0).min(wf - 1.0), vy.max(0.0).min(hf - 1.0));
                // SAFETY: 0 <= cx < w and 0 <= cy < h, which fit i32 (w * h
                // fits u32, as the seeds' cell numbers assume)
                let (ix, iy) =
                    unsafe { (cx.to_int_unchecked::<i32>(), cy.to_int_unchecked::<i32>()) };
                let i = iy as u32 * w as u32 + ix as u32;
                cell[k] = if inside { i } else { OUT };
            }
            // (a branch-free push of the rare seeds measured no faster)
            for &i in &cell[..n] {
                if i != OUT {
                    let i = i as usize;
                    let v = acc[i].saturating_add(1);
                    acc[i] = v;
                    if v == cell_min {
                        seeds.push(i as u32);
                    }
                }
            }
        }
    }
}

/// A peak of the accumulator before refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Peak {
    pub x: f64,
    pub y: f64,
    pub votes: u32,
    pub polarity: Polarity,
}

fn sum3(acc: &[u16], w: usize, h: usize, c: usize, r: usize) -> u32 {
    let mut s = 0u32;
    for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
        for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
            s += acc[rr * w + cc] as u32;
        }
    }
    s
}

/// The smallest count a cell next to a candidate must hold: a cell whose
/// 3x3 sum reaches `min_votes` has a neighbour (or itself) holding at least
/// `ceil(min_votes / 9)` (nine cells of fewer sum to less).
fn seed_votes(min_votes: u32) -> u16 {
    min_votes.div_ceil(9).clamp(1, u16::MAX as u32) as u16
}

/// [`sum3`] with the interior cells' nine loads unrolled and unchecked.
#[inline(always)]
fn sum3_fast(acc: &[u16], w: usize, h: usize, c: usize, r: usize) -> u32 {
    if r >= 1 && r + 1 < h && c >= 1 && c + 1 < w {
        assert!(acc.len() >= w * h);
        let i = r * w + c;
        // SAFETY: the nine cells around an interior (c, r) lie in the w x h map
        unsafe {
            let a = |k: usize| *acc.get_unchecked(k) as u32;
            (a(i - w - 1) + a(i - w) + a(i - w + 1))
                + (a(i - 1) + a(i) + a(i + 1))
                + (a(i + w - 1) + a(i + w) + a(i + w + 1))
        }
    } else {
        sum3(acc, w, h, c, r)
    }
}

/// Candidates (cells whose 3x3 sum reaches `min_votes`), strongest first,
/// thinned by non-maximum suppression. `seeds` lists the cells holding at
/// least [`seed_votes`] (any order): only their neighbourhoods can hold a
/// candidate, so only they are visited (exact, and cheap because votes are
/// concentrated). The seeds are marked in a bit map of the frame; each row
/// next to a seed row takes the or of its and its two neighbours' words,
/// spread one column each way, as the set of its cells to sum (whole words
/// at a time: marking each seed's 3 x 3 cells, one read-modify-write of a
/// word per seed and row, often the same word, measured 0.46 ms against
/// 0.38 with 600 discs in 1024 x 1024, the same with 150), so
/// that each cell is summed once and the candidates come in raster order,
/// which a counting sort by sum keeps for ties.
#[allow(clippy::too_many_arguments)]
fn find_peaks_seeded(
    acc: &[u16],
    w: usize,
    h: usize,
    seeds: &[u32],
    min_votes: u32,
    min_dist: f64,
    polarity: Polarity,
) -> Vec<Peak> {
    // (sum, index), found in raster order
    let mut cands: Vec<(u32, usize)> = Vec::new();
    if w == 0 || h == 0 {
        return Vec::new();
    }
    // the seeds as bits of a frame-sized map (a thread's, all 0 between
    // calls), and which rows hold any (cell numbers fit u32, and a 32-bit
    // division is the faster)
    let wpr = w.div_ceil(64);
    thread_local! {
        static SEED_BITS: std::cell::RefCell<Vec<u64>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    let mut sb = SEED_BITS.with(|b| b.take());
    if sb.len() < h * wpr {
        sb.resize(h * wpr, 0);
    }
    let w32 = w as u32;
    let mut has = vec![false; h];
    for &i in seeds {
        let (r, c) = ((i / w32) as usize, (i % w32) as usize);
        sb[r * wpr + c / 64] |= 1 << (c % 64);
        has[r] = true;
    }
    // each row next to a seed row, once, in order: the columns within one
    // of a seed in it or the rows next to it (the seed rows' words or-ed,
    // then spread one column each way, across words too), visited by their
    // bits; `s` has a zero word at each end
    let mut s = vec![0u64; wpr + 2];
    // the last word's columns below w
    let last_mask = !0u64 >> ((64 - w % 64) % 64);
    let mut next_row = 0usize;
    for r in (0..h).filter(|&r| has[r]) {
        for rr in r.saturating_sub(1).max(next_row)..=(r + 1).min(h - 1) {
            let row = |q: usize| &sb[q * wpr..(q + 1) * wpr];
            s[1..=wpr].copy_from_slice(row(rr));
            if rr > 0 {
                s[1..=wpr]
                    .iter_mut()
                    .zip(row(rr - 1))
                    .for_each(|(a, b)| *a |= b);
            }
            if rr + 1 < h {
                s[1..=wpr]
                    .iter_mut()
                    .zip(row(rr + 1))
                    .for_each(|(a, b)| *a |= b);
            }
            for j in 0..wpr {
                let v = s[j + 1];
                let mut m = v | (v << 1) | (v >> 1) | (s[j] >> 63) | (s[j + 2] << 63);
                if j + 1 == wpr {
                    m &= last_mask;
                }
                // room for every cell of the word; each written, kept if
                // it reaches min_votes (no branch on the sum)
                cands.reserve(m.count_ones() as usize);
                let (out, mut len) = (cands.as_mut_ptr(), cands.len());
                while m != 0 {
                    let cc = j * 64 + m.trailing_zeros() as usize;
                    m &= m - 1;
                    let sum = sum3_fast(acc, w, h, cc, rr);
                    // SAFETY: at most count_ones(word) cells written past
                    // the length, which the reserve made room for
                    unsafe { out.add(len).write((sum, rr * w + cc)) };
                    len += (sum >= min_votes) as usize;
                }
                // SAFETY: the cells up to len are written
                unsafe { cands.set_len(len) };
            }
            next_row = rr + 1;
        }
    }
    for (r, _) in has.iter().enumerate().filter(|p| *p.1) {
        sb[r * wpr..(r + 1) * wpr].fill(0);
    }
    SEED_BITS.with(|b| b.replace(sb));
    // strongest first; ties by raster index so the order is deterministic
    // (and independent of the order of the seeds)
    debug_assert!(cands.windows(2).all(|p| p[0].1 < p[1].1));
    let top = cands.iter().map(|c| c.0).max().unwrap_or(min_votes);
    let span = (top - min_votes) as usize + 1;
    let cands = if span <= 4 * cands.len() + 4096 {
        // a counting sort by sum, strongest first, stable: raster order
        // within a sum, as found
        let mut at = vec![0usize; span + 1];
        for c in &cands {
            at[(top - c.0) as usize + 1] += 1;
        }
        for b in 0..span {
            at[b + 1] += at[b];
        }
        let mut sorted = vec![(0u32, 0usize); cands.len()];
        for &c in &cands {
            let b = (top - c.0) as usize;
            sorted[at[b]] = c;
            at[b] += 1;
        }
        sorted
    } else {
        cands.sort_unstable_by_key(|c| (u32::MAX - c.0, c.1));
        cands
    };
    nms(cands, w, min_dist, polarity)
}

/// [`nms_hashed`] with one bit per cell: each accepted peak marks every cell
/// closer than `min_dist` in a bit map of the frame (row spans, whole words
/// at a time), so that a candidate's test is one bit (no search of the
/// accepted peaks, whose varying count made the search's branches
/// unpredictable). Exactly the same test: the offsets between cells are whole
/// numbers, so `dx^2 + dy^2` in f64 is exact, and a cell is marked iff some
/// accepted peak passes the distance test of [`nms_hashed`]; the candidates
/// are taken in the same order, so the result is the same. (A negative
/// `min_dist`, which the options do not forbid, goes to [`nms_hashed`],
/// whose cells of at least 1 px then see less than the squared distance.)
fn nms(cands: Vec<(u32, usize)>, w: usize, min_dist: f64, polarity: Polarity) -> Vec<Peak> {
    if w == 0 || cands.is_empty() || min_dist < 0.0 {
        return nms_hashed(cands, w, min_dist, polarity);
    }
    let d2 = min_dist * min_dist;
    let rows = cands.iter().map(|c| c.1).max().unwrap_or(0) / w + 1;
    let near = |dx: usize, dy: usize| (dx as f64) * (dx as f64) + (dy as f64) * (dy as f64) < d2;
    // half[dy]: the largest |dx| of a marked cell dy rows from a peak (a row
    // is marked while its dx = 0 cell is; none when d2 <= 0 or NaN)
    let mut half: Vec<usize> = Vec::new();
    let mut m = ((d2.sqrt().ceil().max(0.0) as usize).saturating_add(1)).min(w - 1);
    let mut dy = 0;
    while dy < rows && near(0, dy) {
        while m > 0 && !near(m, dy) {
            m -= 1;
        }
        half.push(m);
        dy += 1;
    }
    // words per row, with a spare one at the end: a span's bits spill into
    // the next word without a test
    let wpr = w.div_ceil(64) + 1;
    thread_local! {
        /// The suppression bit map, all 0 between calls (each call clears
        /// the rows it marked), reused so that it is not allocated per frame.
        static MARKS: std::cell::RefCell<Vec<u64>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    let mut marks = MARKS.with(|b| b.take());
    if marks.len() < rows * wpr {
        marks.resize(rows * wpr, 0);
    }
    /// Sets the bits a..=b of a row.
    #[inline(always)]
    fn set_span(row: &mut [u64], a: usize, b: usize) {
        let (j, n) = (a / 64, b - a + 1);
        if n <= 64 {
            let m = ((1u128 << n) - 1) << (a % 64);
            row[j] |= m as u64;
            row[j + 1] |= (m >> 64) as u64;
        } else {
            for c in a..=b {
                row[c / 64] |= 1 << (c % 64);
            }
        }
    }
    let (mut r_lo, mut r_hi) = (rows, 0);
    let mut out: Vec<Peak> = Vec::new();
    for (s, i) in cands {
        let (x, y) = (i % w, i / w);
        if marks[y * wpr + x / 64] >> (x % 64) & 1 != 0 {
            continue;
        }
        for (dy, &m) in half.iter().enumerate() {
            let (a, b) = (x.saturating_sub(m), (x + m).min(w - 1));
            if dy <= y {
                let r = (y - dy) * wpr;
                set_span(&mut marks[r..r + wpr], a, b);
            }
            if dy > 0 && y + dy < rows {
                let r = (y + dy) * wpr;
                set_span(&mut marks[r..r + wpr], a, b);
            }
        }
        r_lo = r_lo.min(y.saturating_sub(half.len()));
        r_hi = r_hi.max((y + half.len()).min(rows));
        out.push(Peak {
            x: x as f64,
            y: y as f64,
            votes: s,
            polarity,
        });
    }
    if r_lo < r_hi {
        marks[r_lo * wpr..r_hi * wpr].fill(0);
    }
    debug_assert!(marks.iter().all(|&v| v == 0));
    MARKS.with(|b| b.replace(marks));
    out
}

/// Greedy non-maximum suppression of candidates sorted strongest first;
/// accepted peaks are bucketed in a grid of `min_dist` cells so each test
/// looks at the 3x3 buckets around it only.
fn nms_hashed(cands: Vec<(u32, usize)>, w: usize, min_dist: f64, polarity: Polarity) -> Vec<Peak> {
    let mut out: Vec<Peak> = Vec::new();
    let d2 = min_dist * min_dist;
    let cell = min_dist.max(1.0);
    let mut grid: CellMap<(i64, i64), Vec<usize>> = CellMap::default();
    for (s, i) in cands {
        let (x, y) = ((i % w) as f64, (i / w) as f64);
        // x, y >= 0: truncation is floor (and no library call)
        let (gx, gy) = ((x / cell) as i64, (y / cell) as i64);
        let mut free = true;
        'outer: for bx in gx - 1..=gx + 1 {
            for by in gy - 1..=gy + 1 {
                if let Some(list) = grid.get(&(bx, by)) {
                    if list
                        .iter()
                        .any(|&k| (out[k].x - x).powi(2) + (out[k].y - y).powi(2) < d2)
                    {
                        free = false;
                        break 'outer;
                    }
                }
            }
        }
        if free {
            grid.entry((gx, gy)).or_default().push(out.len());
            out.push(Peak {
                x,
                y,
                votes: s,
                polarity,
            });
        }
    }
    out
}

/// Vote-weighted mean position of the accumulator within `rad` px of a peak.
fn vote_centroid(acc: &[u16], w: usize, h: usize, p: &Peak, rad: f64) -> (f64, f64) {
    let (c, r) = (p.x as i64, p.y as i64);
    let k = rad.ceil() as i64;
    // The sums in integers while they stay below 2^53 (every count times a
    // coordinate, over the whole square): the floating sums below are then
    // exact integers too, the same numbers, so the same centre.
    let cells = ((2 * k + 1) as f64).powi(2);
    if cells * u16::MAX as f64 * w.max(h) as f64 <= 2f64.powi(52) {
        let (mut sx, mut sy, mut s) = (0u64, 0u64, 0u64);
        let r2 = rad * rad;
        for rr in (r - k).max(0)..=(r + k).min(h as i64 - 1) {
            let dy2 = (rr - r).pow(2);
            // the cells of the row within rad: |dx| up to the last that passes
            // the same test as the floating version (it only grows with |dx|)
            if dy2 as f64 > r2 {
                continue;
            }
            let mut dx = 0i64;
            while dx < k && ((dy2 + (dx + 1).pow(2)) as f64) <= r2 {
                dx += 1;
            }
            let (c0, c1) = (
                (c - dx).max(0) as usize,
                (c + dx).min(w as i64 - 1) as usize,
            );
            let row = &acc[rr as usize * w..rr as usize * w + w];
            let (mut rs, mut rx) = (0u64, 0u64);
            for (cc, &v) in row.iter().enumerate().take(c1 + 1).skip(c0) {
                rs += v as u64;
                rx += v as u64 * cc as u64;
            }
            sx += rx;
            sy += rs * rr as u64;
            s += rs;
        }
        return if s > 0 {
            (sx as f64 / s as f64, sy as f64 / s as f64)
        } else {
            (p.x, p.y)
        };
    }
    vote_centroid_float(acc, w, h, p, rad)
}

/// [`vote_centroid`] in floating sums, cell by cell (for sums too large for
/// the exact integer version, and as its reference).
fn vote_centroid_float(acc: &[u16], w: usize, h: usize, p: &Peak, rad: f64) -> (f64, f64) {
    let (c, r) = (p.x as i64, p.y as i64);
    let k = rad.ceil() as i64;
    let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
    for rr in (r - k).max(0)..=(r + k).min(h as i64 - 1) {
        for cc in (c - k).max(0)..=(c + k).min(w as i64 - 1) {
            let d2 = ((rr - r).pow(2) + (cc - c).pow(2)) as f64;
            if d2 <= rad * rad {
                let v = acc[rr as usize * w + cc as usize] as f64;
                sx += v * cc as f64;
                sy += v * rr as f64;
                s += v;
            }
        }
    }
    if s > 0.0 {
        (sx / s, sy / s)
    } else {
        (p.x, p.y)
    }
}

/// Radius estimate for a range search: the most common distance of the
/// radially pointing edge pixels from the centre, in 0.5 px bins.
fn radius_mode(em: &EdgeMap, cx: f64, cy: f64, sign: f64, opts: &HoughOptions, h: usize) -> f64 {
    let (a, b) = (opts.radius_min_px - 1.0, opts.radius_max_px + 1.0);
    let nb = ((b - a) / 0.5).ceil() as usize + 1;
    let mut hist = vec![0u32; nb];
    let r0 = (cy - b - 1.0).floor().max(0.0) as usize;
    let r1 = ((cy + b + 1.0).ceil() as usize).min(h.saturating_sub(1));
    for e in &em.edges[em.row_start[r0.min(h)]..em.row_start[(r1 + 1).min(h)]] {
        let (dx, dy) = (e.x as f64 - cx, e.y as f64 - cy);
        let d = (dx * dx + dy * dy).sqrt();
        if d < a || d > b || d == 0.0 {
            continue;
        }
        let g = ((e.gx as f64).powi(2) + (e.gy as f64).powi(2)).sqrt();
        // outward normal of a dark disc is +gradient
        let cos = -sign * (e.gx as f64 * dx + e.gy as f64 * dy) / (g * d);
        if cos > 0.9 {
            hist[((d - a) / 0.5) as usize] += 1;
        }
    }
    // smooth over 3 bins, take the maximum
    let mut best = (0u32, 0.5 * (opts.radius_min_px + opts.radius_max_px));
    for i in 0..nb {
        let s = hist[i]
            + if i > 0 { hist[i - 1] } else { 0 }
            + if i + 1 < nb { hist[i + 1] } else { 0 };
        if s > best.0 {
            best = (s, a + (i as f64 + 0.5) * 0.5);
        }
    }
    best.1.clamp(opts.radius_min_px, opts.radius_max_px)
}

/// Circles of the coarse stage: accumulator peaks with vote-centroid centres
/// and a first radius.
pub(crate) fn coarse_circles(
    frame: &GrayFrame,
    opts: &HoughOptions,
) -> Result<(Vec<Detection>, EdgeMap)> {
    coarse_circles_timed(frame, opts, &mut StageClock::off())
}

/// Time per stage of the detector (for [`detect_stage_times`]): the calling
/// thread's CPU time where the system gives it (Linux), which a loaded
/// machine inflates less than the wall clock, else wall-clock time. `off()`
/// reads no clock.
pub(crate) struct StageClock {
    last: Option<f64>,
    pub stages: Vec<(&'static str, f64)>,
}

/// Seconds of CPU time of the calling thread (Linux), else of wall clock
/// since the first call.
fn stage_now_s() -> f64 {
    #[cfg(target_os = "linux")]
    {
        #[repr(C)]
        struct Timespec {
            tv_sec: i64,
            tv_nsec: i64,
        }
        extern "C" {
            fn clock_gettime(clk: i32, ts: *mut Timespec) -> i32;
        }
        const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
        let mut ts = Timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes one timespec through a valid pointer
        if unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0 {
            return ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9;
        }
    }
    static START: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    START
        .get_or_init(std::time::Instant::now)
        .elapsed()
        .as_secs_f64()
}

impl StageClock {
    pub(crate) fn off() -> Self {
        StageClock {
            last: None,
            stages: Vec::new(),
        }
    }
    fn on() -> Self {
        StageClock {
            last: Some(stage_now_s()),
            stages: Vec::new(),
        }
    }
    /// Charges the time since the last mark to `stage`.
    #[inline]
    pub(crate) fn mark(&mut self, stage: &'static str) {
        if let Some(t) = self.last {
            let now = stage_now_s();
            match self.stages.iter_mut().find(|s| s.0 == stage) {
                Some(s) => s.1 += now - t,
                None => self.stages.push((stage, now - t)),
            }
            self.last = Some(now);
        }
    }
}

/// The stages of one [`detect_circles`] call and the seconds each took (the
/// thread's CPU time on Linux, else wall clock; in the order first reached),
/// for the speed benchmarks.
pub fn detect_stage_times(
    frame: &GrayFrame,
    opts: &HoughOptions,
) -> Result<Vec<(&'static str, f64)>> {
    let mut clock = StageClock::on();
    let (coarse, _em) = coarse_circles_timed(frame, opts, &mut clock)?;
    if opts.refine {
        let found = super::refine::refine_all_timed(frame, &coarse, opts, &mut clock);
        let _ = dedup(
            found,
            opts.min_distance_px.unwrap_or(0.75 * opts.radius_min_px),
        );
        clock.mark("dedup");
    }
    Ok(clock.stages)
}

fn coarse_circles_timed(
    frame: &GrayFrame,
    opts: &HoughOptions,
    clock: &mut StageClock,
) -> Result<(Vec<Detection>, EdgeMap)> {
    let (w, h) = (frame.width, frame.height);
    opts.validate(w, h)?;
    let thr = raw_threshold(frame, opts);
    clock.mark("noise threshold");
    let em = edge_map(frame, thr);
    clock.mark("gradient+edges");
    let radii = vote_radii(opts);
    let polarities: &[Polarity] = match opts.polarity {
        Some(Polarity::Dark) => &[Polarity::Dark],
        Some(Polarity::Bright) => &[Polarity::Bright],
        None => &[Polarity::Dark, Polarity::Bright],
    };
    let rmin = opts.radius_min_px;
    let min_votes = (opts.min_votes_fraction * 2.0 * std::f64::consts::PI * rmin)
        .ceil()
        .max(3.0) as u32;
    let min_dist = opts.min_distance_px.unwrap_or(0.75 * rmin);
    let cell_min = seed_votes(min_votes);
    let mut seeds: Vec<u32> = Vec::new();
    let mut out = Vec::new();
    // the vote map is reused across the frames a thread measures
    // (allocating it afresh costs page faults). Clearing it whole measured
    // as fast as resetting only the cells voted in (that leaves the lines
    // the next frame votes in out of the cache, and the vote slower), and
    // faster than clearing it a few rows ahead of the votes as they go
    // (0.27 ms clear and vote against 0.23, 150 discs) or at the end of the
    // coarse stage while it is in the cache (the next frame's vote, after
    // the refinement, then 0.24 ms against 0.19)
    thread_local! {
        static MAPS: std::cell::RefCell<Vec<u16>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    let mut acc = MAPS.with(|m| m.take());
    acc.clear();
    acc.resize(w * h, 0);
    clock.mark("clear maps");
    for (k, &pol) in polarities.iter().enumerate() {
        if k > 0 {
            acc.iter_mut().for_each(|v| *v = 0);
            clock.mark("clear maps");
        }
        let sign = if pol == Polarity::Dark { -1.0 } else { 1.0 };
        seeds.clear();
        vote(
            &em.edges, w, h, &radii, sign, &mut acc, cell_min, &mut seeds,
        );
        clock.mark("vote");
        let peaks = find_peaks_seeded(&acc, w, h, &seeds, min_votes, min_dist, pol);
        clock.mark("peaks");
        for p in peaks {
            let (cx, cy) = vote_centroid(&acc, w, h, &p, (0.35 * rmin).max(2.0));
            let r = if radii.len() == 1 {
                rmin
            } else {
                radius_mode(&em, cx, cy, sign as f64, opts, h)
            };
            out.push(Detection {
                x_px: cx,
                y_px: cy,
                r_px: r,
                score: p.votes as f64 / (2.0 * std::f64::consts::PI * r),
                polarity: pol,
            });
        }
    }
    clock.mark("centroid+radius");
    MAPS.with(|m| m.replace(acc));
    if polarities.len() == 2 {
        out = drop_opposite_overlaps(out);
    }
    Ok((out, em))
}

/// A light and a dark disc cannot overlap in the image: where peaks of the
/// two polarities overlap, the weaker is a ghost (e.g. the light gap between
/// packed dark beads) and is dropped.
fn drop_opposite_overlaps(mut v: Vec<Detection>) -> Vec<Detection> {
    v.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.y_px.total_cmp(&b.y_px))
            .then(a.x_px.total_cmp(&b.x_px))
    });
    // kept ones bucketed in cells as wide as the largest clash distance
    let rmax = v.iter().map(|d| d.r_px).fold(0.0f64, f64::max);
    let cell = (2.0 * rmax - 2.0).max(1.0);
    let key = |d: &Detection| {
        (
            (d.x_px / cell).floor() as i64,
            (d.y_px / cell).floor() as i64,
        )
    };
    let mut grid: CellMap<(i64, i64), Vec<usize>> = CellMap::default();
    let mut out: Vec<Detection> = Vec::with_capacity(v.len());
    for d in v {
        let (kx, ky) = key(&d);
        let mut clash = false;
        'cells: for bx in kx - 1..=kx + 1 {
            for by in ky - 1..=ky + 1 {
                if let Some(l) = grid.get(&(bx, by)) {
                    if l.iter().any(|&k| {
                        let o = &out[k];
                        o.polarity != d.polarity
                            && dist2(o, &d) < (o.r_px + d.r_px - 2.0).max(0.0).powi(2)
                    }) {
                        clash = true;
                        break 'cells;
                    }
                }
            }
        }
        if !clash {
            grid.entry((kx, ky)).or_default().push(out.len());
            out.push(d);
        }
    }
    out
}

/// Finds circles in a frame. See the module docs for the method.
pub fn detect_circles(frame: &GrayFrame, opts: &HoughOptions) -> Result<Vec<Detection>> {
    detect_with(frame, opts, super::refine::refine_all)
}

/// The slow twin of [`detect_circles`]: the same coarse stage, then the
/// straightforward reference refinement that the fast one reproduces to
/// 1e-4 px. For tests and for the benchmark's before/after figures.
pub fn detect_circles_reference(frame: &GrayFrame, opts: &HoughOptions) -> Result<Vec<Detection>> {
    detect_with(frame, opts, refine_all_reference)
}

type RefineFn = fn(&GrayFrame, &[Detection], &HoughOptions) -> Vec<Detection>;

fn detect_with(frame: &GrayFrame, opts: &HoughOptions, refine: RefineFn) -> Result<Vec<Detection>> {
    let (coarse, _em) = coarse_circles(frame, opts)?;
    let found = if opts.refine {
        refine(frame, &coarse, opts)
    } else {
        coarse
    };
    // Two peaks can refine onto one disc (a radius range votes rings around
    // each centre; a ghost can show in the other polarity's map): keep the
    // stronger of any two closer than the suppression distance.
    let mut found = dedup(
        found,
        opts.min_distance_px.unwrap_or(0.75 * opts.radius_min_px),
    );
    if opts.polarity.is_none() {
        // refined circles of opposite polarity may not overlap either
        found = drop_opposite_overlaps(found);
        found.sort_by(|a, b| a.y_px.total_cmp(&b.y_px).then(a.x_px.total_cmp(&b.x_px)));
    }
    Ok(found)
}

/// Indices of the detections [`dedup`] keeps, strongest first: greedy, each
/// kept if no stronger kept one lies closer than `min_dist`. Kept ones are
/// bucketed in a grid of `min_dist` cells, so each test looks at 3x3 buckets.
pub(crate) fn dedup_indices(v: &[Detection], min_dist: f64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&a, &b| {
        v[b].score
            .total_cmp(&v[a].score)
            .then(v[a].y_px.total_cmp(&v[b].y_px))
            .then(v[a].x_px.total_cmp(&v[b].x_px))
    });
    if min_dist.is_nan() || min_dist <= 0.0 {
        return order;
    }
    let cell = min_dist;
    let key = |d: &Detection| {
        (
            (d.x_px / cell).floor() as i64,
            (d.y_px / cell).floor() as i64,
        )
    };
    let mut grid: CellMap<(i64, i64), Vec<usize>> = CellMap::default();
    let mut out: Vec<usize> = Vec::new();
    for i in order {
        let (kx, ky) = key(&v[i]);
        let mut free = true;
        'cells: for bx in kx - 1..=kx + 1 {
            for by in ky - 1..=ky + 1 {
                if let Some(l) = grid.get(&(bx, by)) {
                    if l.iter().any(|&k| dist2(&v[k], &v[i]) < min_dist * min_dist) {
                        free = false;
                        break 'cells;
                    }
                }
            }
        }
        if free {
            grid.entry((kx, ky)).or_default().push(i);
            out.push(i);
        }
    }
    out
}

/// The strongest of any detections closer than `min_dist`, sorted by (y, x).
fn dedup(v: Vec<Detection>, min_dist: f64) -> Vec<Detection> {
    let mut out: Vec<Detection> = dedup_indices(&v, min_dist)
        .into_iter()
        .map(|i| v[i])
        .collect();
    out.sort_by(|a, b| a.y_px.total_cmp(&b.y_px).then(a.x_px.total_cmp(&b.x_px)));
    out
}

/// The slow, obviously right refinement (f64, one pixel at a time) that
/// [`super::refine::refine_all`] must reproduce: the tests require the same
/// discs at centres and radii within 1e-4 px.
///
/// Refines every coarse circle in two passes. Pass 1: each candidate is
/// fitted with all other candidates masking their pixels; if that fails, it
/// is refitted with only the *stronger* candidates (more votes) masking, so
/// that many weak spurious peaks (texture, ghosts) cannot blot out a real
/// disc. Candidates whose fit fails are dropped, duplicates merged. Pass 2:
/// each survivor is refitted from its pass-1 result with all other survivors
/// masking, so touching discs do not pull each other, unless its masks are
/// those of pass 1, barely moved ([`masks_settled`]).
pub(crate) fn refine_all_reference(
    frame: &GrayFrame,
    coarse: &[Detection],
    opts: &HoughOptions,
) -> Vec<Detection> {
    let near = |a: &Detection, b: &Detection| dist2(a, b) < (a.r_px + b.r_px + 6.0).powi(2);
    let stronger = |a: &Detection, b: &Detection, i: usize, j: usize| {
        a.score > b.score || (a.score == b.score && j < i)
    };
    let masks = |idx: &[usize]| -> Vec<(f64, f64, f64)> {
        idx.iter()
            .map(|&j| (coarse[j].x_px, coarse[j].y_px, coarse[j].r_px))
            .collect()
    };
    // (fit, the candidates that masked it, in increasing order, levels,
    // candidate)
    let mut pass1 = Vec::with_capacity(coarse.len());
    for (i, d) in coarse.iter().enumerate() {
        let all: Vec<usize> = (0..coarse.len())
            .filter(|&j| j != i && near(&coarse[j], d) && !in_front(frame, d, &coarse[j]))
            .collect();
        let fit = refine_disc_reference(frame, d, &masks(&all), opts, None)
            .map(|f| (f, all.clone()))
            .or_else(|| {
                let strong: Vec<usize> = all
                    .iter()
                    .copied()
                    .filter(|&j| stronger(&coarse[j], d, i, j))
                    .collect();
                (strong.len() < all.len())
                    .then(|| refine_disc_reference(frame, d, &masks(&strong), opts, None))
                    .flatten()
                    .map(|f| (f, strong))
            });
        if let Some(((f, levels), used)) = fit {
            pass1.push((f, used, levels, i));
        }
    }
    // dedup keeps the stronger of close pairs
    let dets: Vec<Detection> = pass1.iter().map(|p| p.0).collect();
    let kept = dedup_indices(
        &dets,
        opts.min_distance_px.unwrap_or(0.75 * opts.radius_min_px),
    );
    let pass1: Vec<(Detection, Vec<usize>, FitLevels, usize)> =
        kept.into_iter().map(|i| pass1[i].clone()).collect();
    let mut out = Vec::with_capacity(pass1.len());
    let mut now = Vec::new();
    for (i, (d, used, levels, _)) in pass1.iter().enumerate() {
        let idx: Vec<usize> = (0..pass1.len())
            .filter(|&j| j != i && near(&pass1[j].0, d) && !in_front(frame, d, &pass1[j].0))
            .collect();
        now.clear();
        now.extend(idx.iter().map(|&j| (pass1[j].3, pass1[j].0)));
        if masks_settled(used, &mut now, coarse) {
            // masked as in pass 1, by discs that have barely moved: a
            // refit would repeat it
            out.push(*d);
            continue;
        }
        let neigh: Vec<(f64, f64, f64)> = idx
            .iter()
            .map(|&j| (pass1[j].0.x_px, pass1[j].0.y_px, pass1[j].0.r_px))
            .collect();
        // a refit (from the pass-1 fit's levels) that fails keeps the
        // pass-1 result
        out.push(refine_disc_reference(frame, d, &neigh, opts, Some(levels)).map_or(*d, |f| f.0));
    }
    out
}

/// A mask whose disc has moved by less than this (centre distance plus
/// radius change, px) from pass 1 to pass 2 counts as the same. Skipping
/// those refits left the centre RMS of clean, blurred and hard (touching)
/// frames the same to 0.0001 px and pile recall the same (0.9021), and cut
/// pass 2 of packed frames (600 discs per MPx) from 5.5 to 1.8 ms.
pub(crate) const MASK_SETTLED_PX: f64 = 0.1;

/// Whether pass 2's masks of a disc are those it was fitted with in pass 1:
/// `used` lists the candidates (indices into `coarse`, increasing) that
/// masked it then, `now` its pass-2 neighbours as (candidate, refined
/// disc) (reordered here); the same candidates, each moved by less than
/// [`MASK_SETTLED_PX`].
pub(crate) fn masks_settled(
    used: &[usize],
    now: &mut [(usize, Detection)],
    coarse: &[Detection],
) -> bool {
    if used.len() != now.len() {
        return false;
    }
    now.sort_unstable_by_key(|p| p.0);
    used.iter().zip(now.iter()).all(|(&u, &(c, ref d))| {
        let o = &coarse[u];
        u == c && dist2(o, d).sqrt() + (o.r_px - d.r_px).abs() < MASK_SETTLED_PX
    })
}

/// Unmasked pixels (x, y, level) with `lo <= rho <= hi` from (cx, cy).
pub(crate) fn gather_reference(
    frame: &GrayFrame,
    cx: f64,
    cy: f64,
    lo: f64,
    hi: f64,
    neigh: &[(f64, f64, f64)],
    out: &mut Vec<(f64, f64, f64)>,
) {
    out.clear();
    let (w, h) = (frame.width as i64, frame.height as i64);
    let k = hi.ceil() as i64 + 1;
    let (c0, r0) = (cx.round() as i64, cy.round() as i64);
    let (lo2, hi2) = (lo.max(0.0).powi(2), hi * hi);
    for rr in (r0 - k).max(0)..=(r0 + k).min(h - 1) {
        let dy = rr as f64 - cy;
        for cc in (c0 - k).max(0)..=(c0 + k).min(w - 1) {
            let dx = cc as f64 - cx;
            let d2 = dx * dx + dy * dy;
            if d2 >= lo2 && d2 <= hi2 && !masked(cc as f64, rr as f64, neigh) {
                out.push((cc as f64, rr as f64, frame.get(cc as usize, rr as usize)));
            }
        }
    }
}

/// The value of rank `k` (0-based) among `keys`, the bit patterns of
/// non-negative f32 values (ordered as the values are), interpolated in a
/// histogram: a count over buckets of 1/64 of an octave's lower end (the
/// exponent and 6 mantissa bits) finds the bucket that holds rank `k`, and
/// the value is placed in it as if its keys were spread evenly (the i-th of
/// c at (i + 1/2)/c of its width). So it is within 1.6 % of the exact value,
/// and moves continuously with the data. A rank in the first or last bucket
/// (values below 1/8 (1 + 1/64) or from 8128 up, the ends of the window
/// where |residuals| in grey levels lie) is selected exactly instead.
///
/// The Huber scale of the disc fit is 1.4826 times this at k = n/2, the
/// same estimator in the reference (f64 residuals, rounded to f32 for the
/// count) and in the fast fit. `keys` may be reordered; a rank beyond them
/// gives NaN.
pub(crate) fn rank_value(keys: &mut [u32], k: usize) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        // the bucket numbers' loop vectorises with AVX2's unsigned min and
        // max (the same integers either way)
        #[target_feature(enable = "avx2")]
        unsafe fn avx2(keys: &mut [u32], k: usize) -> f64 {
            rank_value_body(keys, k)
        }
        // SAFETY: the CPU has AVX2
        return unsafe { avx2(keys, k) };
    }
    rank_value_body(keys, k)
}

/// [`rank_value`], compiled with and without AVX2.
#[inline(always)]
fn rank_value_body(keys: &mut [u32], k: usize) -> f64 {
    if k >= keys.len() {
        return f64::NAN;
    }
    const SHIFT: u32 = 17;
    const NB: usize = 1024;
    const BASE: u32 = 0x3e00_0000 >> SHIFT; // 0.125f32
    if keys.len() > u16::MAX as usize {
        // beyond the counts' range (a disc of thousands of px)
        return f32::from_bits(*keys.select_nth_unstable(k).1) as f64;
    }
    let mut hist = [0u16; NB];
    // bucket numbers a chunk at a time (a loop that vectorises), then counted
    let mut idx = [0u16; 256];
    for chunk in keys.chunks(256) {
        for (o, &v) in idx.iter_mut().zip(chunk) {
            *o = ((v >> SHIFT).max(BASE) - BASE).min(NB as u32 - 1) as u16;
        }
        for &b in &idx[..chunk.len()] {
            hist[b as usize % NB] += 1;
        }
    }
    // whole blocks of 16 buckets skipped by their sums, then bucket by bucket
    let (mut below, mut bucket) = (0usize, NB - 1);
    let mut start = 0;
    for block in hist.chunks_exact(16) {
        let s: usize = block.iter().map(|&c| c as usize).sum();
        if below + s > k {
            break;
        }
        below += s;
        start += 16;
    }
    for (b, &c) in hist.iter().enumerate().skip(start) {
        if below + c as usize > k {
            bucket = b;
            break;
        }
        below += c as usize;
    }
    if bucket == 0 || bucket == NB - 1 {
        return f32::from_bits(*keys.select_nth_unstable(k).1) as f64;
    }
    let lo = f32::from_bits((bucket as u32 + BASE) << SHIFT) as f64;
    let hi = f32::from_bits((bucket as u32 + 1 + BASE) << SHIFT) as f64;
    let c = hist[bucket] as f64;
    lo + (hi - lo) * ((k - below) as f64 + 0.5) / c
}

pub(crate) fn median_of(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let m = v.len() / 2;
    v.select_nth_unstable_by(m, |a, b| a.total_cmp(b));
    Some(v[m])
}

/// The edge width and levels a disc fit ended with: the second pass refits
/// a disc (with its neighbours' refined masks) starting from them, so that
/// it starts converged and mostly stops after two iterations.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FitLevels {
    /// Edge width (px).
    pub wr: f64,
    /// Disc level L, common background B and the octants' deviations b_o.
    pub level: f64,
    pub bg: f64,
    pub dev: [f64; OCTANTS],
}

/// Sectors of the disc model: the background is fitted in each eighth of the
/// circle around the gathering point, as the disc's common background plus
/// the octant's own deviation.
pub(crate) const OCTANTS: usize = 8;

/// Step of the grid that the point a disc fit's pixels are first gathered
/// around is rounded to (its centre and radius, px). The fit itself starts
/// from the unrounded values; the rounding (at most 0.125 px, against the
/// coarse stage's 0.2-0.4 px error) makes the first annulus one of 16
/// shapes per radius step, so that the fast path takes its pixels' offsets,
/// octants and order from a cache instead of finding and sorting them.
pub(crate) const GATHER_STEP_PX: f64 = 0.25;

/// The gathering point of a fit that starts at (cx, cy) with radius r:
/// each rounded to [`GATHER_STEP_PX`] (the radius to at least one step; a
/// NaN stays NaN).
pub(crate) fn gathering_point(cx: f64, cy: f64, r: f64) -> (f64, f64, f64) {
    let q = |v: f64| (v / GATHER_STEP_PX).round() * GATHER_STEP_PX;
    let qr = q(r);
    (
        q(cx),
        q(cy),
        if qr < GATHER_STEP_PX {
            GATHER_STEP_PX
        } else {
            qr
        },
    )
}

/// Octants an accepted disc must stand out in: three eighths of its rim
/// (a bead half hidden by others, or against a wall of its own shade over part
/// of its rim, keeps about half).
pub(crate) const MIN_OCTANTS: usize = 3;

/// Pixels an octant needs in its outer ring to start from its own background.
pub(crate) const MIN_SIDE_PX: f64 = 3.0;

/// Weight of the prior that ties an octant's background to the disc's
/// common one, in pixels: an octant with many pixels outside the rim fits
/// its own background, one whose outside is hidden (by neighbours' masks)
/// keeps close to the common background.
pub(crate) const OCTANT_PRIOR_PX: f64 = 2.0;

/// Iterations of the disc fit at which the Huber scale (the robust residual
/// sigma) is estimated anew; later ones keep the last. The first estimate
/// is of the starting model, off by the coarse stage's error. Two would do
/// on separate discs (clean, blur and hard frames fit the same to 0.0001
/// px), but in a pile, where the first steps are larger, the third estimate
/// still matters: with two, recall fell from 0.9010 to 0.8989.
pub(crate) const SCALE_ITERS: usize = 3;

/// The disc fit stops (from its second iteration on) once a step of the
/// centre and radius is below this (px), or the next one is predicted to be
/// below [`STOP_NEXT_PX`]. It converges linearly, each step about a tenth
/// of the one before (clean frames, medians: 0.047, 0.0061, 0.00075 px), so
/// what is left after the last step is about 0.1 of it.
pub(crate) const STOP_STEP_PX: f64 = 2e-3;

/// The fit also stops once the next step, predicted from the ratio of the
/// last two (linear convergence: next = step^2 / previous), is below this
/// (px): on clean frames that saves the third iteration (0.0061 px, then a
/// predicted 0.0008) at no cost (centre RMS 0.0082 px either way); with
/// 8 px blur the centre RMS went from 0.0274 to 0.0281 px (the Huber scale
/// of the third iteration is not applied), hard frames unchanged, pile
/// recall 0.9010 -> 0.9018; the refinement's instructions -6.5 %.
pub(crate) const STOP_NEXT_PX: f64 = 1e-3;

/// The prediction assumes each step at least this fraction of the one
/// before (the ratio measured on clean frames is about 0.12), so that one
/// large first step (far from the answer, or cut to a quarter radius)
/// cannot make the second look nearly converged.
pub(crate) const MIN_STEP_RATIO: f64 = 0.1;

/// Whether the disc fit has converged after iteration `iter`, whose step
/// was `step` and the one before `prev` (px; infinite before the first).
pub(crate) fn converged(iter: usize, step: f64, prev: f64) -> bool {
    iter >= 1 && (step < STOP_STEP_PX || step * (step / prev).max(MIN_STEP_RATIO) < STOP_NEXT_PX)
}

/// Standard errors an octant's contrast must exceed to count as standing
/// out from the noise.
pub(crate) const MIN_CONTRAST_SE: f64 = 6.0;

/// An octant's weighted sums over its band pixels in the last iteration:
/// of wt e^2 (`n_in`, pixels inside the rim) and wt (1 - e)^2 (`n_out`,
/// outside), and of wt e r and wt (1 - e) r (their residuals).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct OctantSums {
    pub n_in: f64,
    pub n_out: f64,
    pub res_in: f64,
    pub res_out: f64,
}

impl OctantSums {
    /// Whether the contrast the octant's own pixels show stands out from the
    /// residual noise `scale`: the model's contrast `c` (of the disc's sign
    /// `sign`) plus the difference of the octant's weighted mean residuals
    /// inside and outside the rim, by [`MIN_CONTRAST_SE`] standard errors of
    /// the difference of the mean levels inside and outside. The disc level
    /// is common to all octants, so an octant whose inside is not the disc's
    /// (a circle through a disc and the background beside it) has the
    /// model's contrast but not the pixels'.
    fn stands_out(&self, c: f64, sign: f64, scale: f64) -> bool {
        if self.n_in <= 0.0 || self.n_out <= 0.0 {
            return false;
        }
        let seen = c + sign * (self.res_in / self.n_in - self.res_out / self.n_out);
        let se = scale * (1.0 / self.n_in + 1.0 / self.n_out).sqrt();
        seen >= MIN_CONTRAST_SE * se
    }
}

/// The end of a fit of the coarse circle `d` (the reference's and the fast
/// one): the fitted disc and its levels, if it is a disc. A disc must stand
/// out from the residual noise of its own fit (a ghost in an empty gap fits
/// with zero contrast) over enough of its rim: at least [`MIN_OCTANTS`]
/// active octants stand out ([`OctantSums::stands_out`]; each octant's model
/// contrast L - B - b_o has the disc's sign `sign`). And the centre (cx, cy)
/// moved by at most half a radius, the radius `r` lies in the range (1 px
/// of slack), and the edge width `wr` has not grown to its bound, half the
/// radius (a diffuse glow, a halo or shading, not a rim).
#[allow(clippy::too_many_arguments)]
pub(crate) fn accept_fit(
    d: &Detection,
    opts: &HoughOptions,
    (cx, cy, r, wr): (f64, f64, f64, f64),
    scale: f64,
    sign: f64,
    (level, bg, dev): (f64, f64, [f64; OCTANTS]),
    active: &[bool; OCTANTS],
    sums: &[OctantSums; OCTANTS],
) -> Option<(Detection, FitLevels)> {
    let strong = (0..OCTANTS)
        .filter(|&o| active[o] && sums[o].stands_out((level - bg - dev[o]) * sign, sign, scale))
        .count();
    let moved = ((cx - d.x_px).powi(2) + (cy - d.y_px).powi(2)).sqrt();
    let in_range = r >= opts.radius_min_px - 1.0 && r <= opts.radius_max_px + 1.0;
    let diffuse = wr >= 0.999 * (0.5 * r).max(0.3);
    if strong < MIN_OCTANTS || moved > 0.5 * d.r_px || !in_range || diffuse {
        return None;
    }
    let det = Detection {
        x_px: cx,
        y_px: cy,
        r_px: r,
        score: d.score,
        polarity: d.polarity,
    };
    Some((det, FitLevels { wr, level, bg, dev }))
}

/// The octant of the offset (dx, dy): 45-degree sectors told apart by the
/// signs of dx and dy and by which is larger in size, so without
/// trigonometry and exactly the same wherever it is computed.
#[inline(always)]
pub(crate) fn octant(dx: f64, dy: f64) -> usize {
    4 * (dy < 0.0) as usize + 2 * (dx < 0.0) as usize + (dy.abs() > dx.abs()) as usize
}

/// The starting levels of the disc model from the pixels of `px` (gathered
/// around `(cx, cy)`, octants `oct`): the medians of the outer ring
/// `r + 1.5 ..= r + 3` (background B) and of the inner ring
/// `r - 3 ..= r - 1.5` (disc level L), and each octant's outer-ring median
/// less B (0 for an octant with fewer than [`MIN_SIDE_PX`] pixels there).
/// `None` if a ring is empty. (Levels and backgrounds enter the model
/// linearly, so they only start the fit. With an inner ring r - 4.5 ..=
/// r - 1.5, nearly twice the pixels, the centre RMS was the same in clean and hard
/// frames (0.0082, 0.0552 px), 0.0281 instead of 0.0282 px with 8 px blur,
/// and pile recall 0.9018 instead of 0.9021.)
pub(crate) fn start_levels_reference(
    px: &[(f64, f64, f64)],
    oct: &[usize],
    cx: f64,
    cy: f64,
    r: f64,
) -> Option<(f64, f64, [f64; OCTANTS])> {
    let mut outer: [Vec<f64>; OCTANTS] = Default::default();
    let (mut all_out, mut all_in) = (Vec::new(), Vec::new());
    let (o_lo, o_hi) = ((r + 1.5).powi(2), (r + 3.0).powi(2));
    let (i_lo, i_hi) = ((r - 3.0).max(0.0).powi(2), (r - 1.5).max(0.0).powi(2));
    for (&(x, y, v), &o) in px.iter().zip(oct) {
        let d2 = (x - cx).powi(2) + (y - cy).powi(2);
        if d2 >= o_lo && d2 <= o_hi {
            outer[o].push(v);
            all_out.push(v);
        }
        if d2 >= i_lo && d2 <= i_hi {
            all_in.push(v);
        }
    }
    let bg = median_of(&mut all_out)?;
    let level = median_of(&mut all_in)?;
    let mut dev = [0.0; OCTANTS];
    for (d, v) in dev.iter_mut().zip(outer.iter_mut()) {
        if v.len() as f64 >= MIN_SIDE_PX {
            *d = median_of(v)? - bg;
        }
    }
    Some((bg, level, dev))
}

/// Gauss-Newton fit of the disc model around one coarse circle: centre,
/// radius, edge width and disc level L shared, and a background of its own
/// in each octant, B + b_o (`B + b_o + (L - B - b_o) * e(rho)`), so that a
/// disc whose surroundings differ around its rim (a wall, other discs,
/// uneven light) fits each part with its own background. A prior of
/// [`OCTANT_PRIOR_PX`] pixels ties each b_o to 0. An octant takes part while
/// its contrast L - B - b_o has the disc's sign.
///
/// The normal equations are those of all 6 + 8 parameters, solved directly
/// (the fast path eliminates the octants' deviations first).
fn refine_disc_reference(
    frame: &GrayFrame,
    d: &Detection,
    neigh: &[(f64, f64, f64)],
    opts: &HoughOptions,
    warm: Option<&FitLevels>,
) -> Option<(Detection, FitLevels)> {
    const NP: usize = 6 + OCTANTS;
    let (mut cx, mut cy, mut r) = (d.x_px, d.y_px, d.r_px);
    let sign = if d.polarity == Polarity::Dark {
        -1.0
    } else {
        1.0
    };
    let mut px: Vec<(f64, f64, f64)> = Vec::new();
    let mut oct: Vec<usize> = Vec::new();
    let mut wr = 1.0f64;
    let mut scale = f64::INFINITY;
    // the pixels are gathered once around the start (rounded, the gathering
    // point), wide enough for the band, and again only if the centre wanders
    // off. A band that widens
    // with a blurred edge is not regathered: it stays cut at the gathered
    // annulus, which fits 8 px motion blur better (centre RMS 0.018 against
    // 0.020 px with the whole band, 1200 discs)
    let margin = 2.0;
    let gather_band = |r: f64, wr: f64| (r - 1.5 - wr - margin, r + 1.5 + wr + margin);
    let (gx, gy, gr) = gathering_point(cx, cy, r);
    let mut gathered_at = (gx, gy, gr);
    let regather = |px: &mut Vec<(f64, f64, f64)>, oct: &mut Vec<usize>, cx, cy, r, wr| {
        let (lo, hi) = gather_band(r, wr);
        gather_reference(frame, cx, cy, lo, hi, neigh, px);
        oct.clear();
        oct.extend(px.iter().map(|p| octant(p.0 - cx, p.1 - cy)));
    };
    // the first gathering is that of an edge width of 1 px, also on a refit,
    // around the gathering point
    regather(&mut px, &mut oct, gx, gy, gr, wr);
    // initial levels: medians outside and inside the rim, or those a refit
    // starts from
    let (mut bg, mut level, mut dev) = match warm {
        Some(w) => {
            wr = w.wr;
            (w.bg, w.level, w.dev)
        }
        None => start_levels_reference(&px, &oct, gx, gy, gr)?,
    };
    if (level - bg) * sign <= 0.0 {
        return None;
    }
    let contrast = |level: f64, bg: f64, dev: f64| (level - bg - dev) * sign;
    let mut active = [false; OCTANTS];
    for o in 0..OCTANTS {
        active[o] = contrast(level, bg, dev[o]) > 0.0;
    }
    if active.iter().filter(|&&a| a).count() < MIN_OCTANTS {
        return None;
    }
    let mut res: Vec<f64> = Vec::with_capacity(px.len());
    let mut rows: Vec<(usize, [f64; 7])> = Vec::with_capacity(px.len());
    // the octants' weighted pixel counts inside and outside the rim, of the
    // last iteration
    let mut sums = [OctantSums::default(); OCTANTS];
    // the last step of the centre
    let mut last = (0.0f64, 0.0f64);
    let mut last_step = f64::INFINITY;
    for iter in 0..15 {
        let band = 1.5 + wr;
        let (g0, g1, g2) = gathered_at;
        if ((cx - g0).powi(2) + (cy - g1).powi(2)).sqrt() + (r - g2).abs() > margin - 0.25 {
            regather(&mut px, &mut oct, cx, cy, r, wr);
            gathered_at = (cx, cy, r);
        }
        res.clear();
        rows.clear();
        for (&(x, y, v), &o) in px.iter().zip(&oct) {
            let (dx, dy) = (x - cx, y - cy);
            let rho = (dx * dx + dy * dy).sqrt();
            if !active[o] || (rho - r).abs() > band || rho < 1e-9 {
                continue;
            }
            let u = (r - rho) / wr;
            let (e, de) = if u <= -0.5 {
                (0.0, 0.0)
            } else if u >= 0.5 {
                (1.0, 0.0)
            } else {
                (u + 0.5, 1.0)
            };
            let amp = level - bg - dev[o];
            res.push(v - (bg + dev[o] + amp * e));
            let g = amp * de / wr;
            // (cx, cy, r, w, L, B, b_o)
            let row = [g * dx / rho, g * dy / rho, g, -g * u, e, 1.0 - e, 1.0 - e];
            rows.push((o, row));
        }
        if rows.len() < 12 {
            return None;
        }
        // Huber weights; the scale (robust residual sigma) is settled after
        // the first iterations
        if iter < SCALE_ITERS {
            let mut keys: Vec<u32> = res.iter().map(|v| (v.abs() as f32).to_bits()).collect();
            let k = keys.len() / 2;
            scale = (1.4826 * rank_value(&mut keys, k)).max(1e-6 * frame.max_level());
        }
        let kh = 2.0 * scale;
        let mut jtj = nalgebra::DMatrix::<f64>::zeros(NP, NP);
        let mut jtr = nalgebra::DVector::<f64>::zeros(NP);
        sums = [OctantSums::default(); OCTANTS];
        for (&(o, j), &rv) in rows.iter().zip(&res) {
            let wt = if rv.abs() <= kh { 1.0 } else { kh / rv.abs() };
            let so = &mut sums[o];
            so.n_in += wt * j[4] * j[4];
            so.n_out += wt * j[5] * j[5];
            so.res_in += wt * j[4] * rv;
            so.res_out += wt * j[5] * rv;
            let idx = [0, 1, 2, 3, 4, 5, 6 + o];
            for a in 0..7 {
                jtr[idx[a]] += wt * j[a] * rv;
                for b in 0..7 {
                    jtj[(idx[a], idx[b])] += wt * j[a] * j[b];
                }
            }
        }
        for o in 0..OCTANTS {
            let k = 6 + o;
            if active[o] {
                // the prior: OCTANT_PRIOR_PX b_o^2 added to the sum of squares
                jtj[(k, k)] += OCTANT_PRIOR_PX;
                jtr[k] -= OCTANT_PRIOR_PX * dev[o];
            } else {
                jtj.row_mut(k).fill(0.0);
                jtj.column_mut(k).fill(0.0);
                jtj[(k, k)] = 1.0;
                jtr[k] = 0.0;
            }
        }
        for a in 0..NP {
            jtj[(a, a)] *= 1.0 + 1e-6;
            jtj[(a, a)] += 1e-12;
        }
        let delta = jtj.cholesky()?.solve(&jtr);
        if delta.iter().any(|v| !v.is_finite()) {
            return None;
        }
        // limit the step so one iteration cannot jump off the disc
        let step = (delta[0] * delta[0] + delta[1] * delta[1])
            .sqrt()
            .max(delta[2].abs());
        let lim = 0.25 * r.max(4.0);
        // and halve a step that turns the centre back: the piecewise-linear
        // ramp can make the iteration hop between two points
        let back = iter >= 2 && delta[0] * last.0 + delta[1] * last.1 < 0.0;
        let f = if step > lim { lim / step } else { 1.0 } * if back { 0.5 } else { 1.0 };
        last = (f * delta[0], f * delta[1]);
        let prev_step = std::mem::replace(&mut last_step, step);
        cx += f * delta[0];
        cy += f * delta[1];
        r += f * delta[2];
        wr = (wr + f * delta[3]).clamp(0.3, (0.5 * r).max(0.3));
        level += f * delta[4];
        bg += f * delta[5];
        for o in 0..OCTANTS {
            if active[o] {
                dev[o] += f * delta[6 + o];
                // an edge of the other sign is not this disc's rim
                active[o] = contrast(level, bg, dev[o]) > 0.0;
            }
        }
        if active.iter().filter(|&&a| a).count() < MIN_OCTANTS {
            return None;
        }
        if !(cx.is_finite() && cy.is_finite() && r > 0.5) {
            return None;
        }
        if converged(iter, step, prev_step) {
            break;
        }
    }
    accept_fit(
        d,
        opts,
        (cx, cy, r, wr),
        scale,
        sign,
        (level, bg, dev),
        &active,
        &sums,
    )
}

/// The frame's level at the pixel nearest (x, y), or `None` outside the frame.
#[inline]
fn nearest(frame: &GrayFrame, x: f64, y: f64) -> Option<f64> {
    let (c, r) = (x + 0.5, y + 0.5);
    // truncation is the floor for the non-negative values let through
    (c >= 0.0 && r >= 0.0 && c < frame.width as f64 && r < frame.height as f64)
        .then(|| frame.get(c as usize, r as usize))
}

/// How clearly the rim of `a` shows where it runs inside the disc of `b`:
/// the median, over points 1 px apart on that arc (those at least 2 px inside
/// `b`), of the level difference across the rim (the pixels nearest 1.5 px
/// inside and 1.5 px outside), in absolute value. `None` if fewer than 5
/// points.
fn rim_inside(frame: &GrayFrame, a: &Detection, b: &Detection) -> Option<f64> {
    let (dx, dy) = (b.x_px - a.x_px, b.y_px - a.y_px);
    let d = dx.hypot(dy);
    let big_r = b.r_px - 2.0;
    if big_r <= 0.0 || d <= 1e-9 || a.r_px <= 0.0 {
        return None;
    }
    // the rim point at angle t from the direction to b is within big_r of
    // b's centre where cos t >= (d^2 + r_a^2 - big_r^2) / (2 d r_a)
    let cos_min = (d * d + a.r_px * a.r_px - big_r * big_r) / (2.0 * d * a.r_px);
    if cos_min >= 1.0 {
        return None;
    }
    let half = cos_min.max(-1.0).acos();
    let step = 1.0 / a.r_px;
    let n = (half / step) as i64;
    if 2 * n + 1 < 5 {
        return None;
    }
    // the arc's points from angle -n step to n step, by rotation
    let (s0, c0) = (-(n as f64) * step).sin_cos();
    let (mut ux, mut uy) = ((dx * c0 - dy * s0) / d, (dx * s0 + dy * c0) / d);
    let (ss, cs) = step.sin_cos();
    let mut diffs = Vec::with_capacity(2 * n as usize + 1);
    for _ in -n..=n {
        let at = |e: f64| {
            nearest(
                frame,
                a.x_px + (a.r_px + e) * ux,
                a.y_px + (a.r_px + e) * uy,
            )
        };
        if let (Some(i), Some(o)) = (at(-1.5), at(1.5)) {
            diffs.push((i - o).abs());
        }
        (ux, uy) = (ux * cs - uy * ss, ux * ss + uy * cs);
    }
    if diffs.len() < 5 {
        return None;
    }
    median_of(&mut diffs)
}

/// Whether disc `a` is clearly in front of the overlapping disc `b`: where
/// one disc hides part of another, the boundary between them is the front
/// disc's rim, so the rim of `a` shows inside `b` and that of `b` does not
/// show inside `a`. Clearly: the level step across the rim of `a` is at
/// least 3 times that across the rim of `b` (which, hidden, is noise). Discs
/// of one shade show neither and are not ordered.
pub(crate) fn in_front(frame: &GrayFrame, a: &Detection, b: &Detection) -> bool {
    if dist2(a, b) >= (a.r_px + b.r_px).powi(2) {
        return false;
    }
    match (rim_inside(frame, a, b), rim_inside(frame, b, a)) {
        (Some(ca), Some(cb)) => ca > 3.0 * cb,
        _ => false,
    }
}

/// [`in_front`] for pairs of one list of detections, each pair computed
/// once (the two passes of the fast refinement ask for every pair twice).
#[derive(Default)]
pub(crate) struct FrontCache {
    seen: CellMap<(u32, u32), (bool, bool)>,
}

impl FrontCache {
    /// Whether `v[i]` is clearly in front of `v[j]`.
    pub(crate) fn in_front(
        &mut self,
        frame: &GrayFrame,
        v: &[Detection],
        i: usize,
        j: usize,
    ) -> bool {
        let (a, b) = (i.min(j), i.max(j));
        let (ab, ba) = *self
            .seen
            .entry((a as u32, b as u32))
            .or_insert_with(|| (in_front(frame, &v[a], &v[b]), in_front(frame, &v[b], &v[a])));
        if i == a {
            ab
        } else {
            ba
        }
    }
}

/// Squared distance between two detections' centres (px^2).
#[inline]
pub(crate) fn dist2(a: &Detection, b: &Detection) -> f64 {
    (a.x_px - b.x_px).powi(2) + (a.y_px - b.y_px).powi(2)
}

#[inline]
fn masked(x: f64, y: f64, neigh: &[(f64, f64, f64)]) -> bool {
    neigh
        .iter()
        .any(|&(nx, ny, nr)| (x - nx).powi(2) + (y - ny).powi(2) < (nr + 1.0).powi(2))
}

/// An accumulator peak for tests: (x_px, y_px, 3x3 votes).
pub type PeakVotes = (f64, f64, u32);

/// The slow, obviously right twin of the coarse stage: a floating-point Sobel
/// at every pixel through [`GrayFrame::get`], votes into a floating map, 3x3
/// sums at every cell, brute-force suppression. Returns the peaks (no
/// refinement) and the vote map, for comparison with the fast path.
pub fn reference_accumulator(
    frame: &GrayFrame,
    opts: &HoughOptions,
    polarity: Polarity,
) -> Result<(Vec<PeakVotes>, Vec<u32>)> {
    let (w, h) = (frame.width, frame.height);
    opts.validate(w, h)?;
    let thr = raw_threshold(frame, opts);
    let radii = vote_radii(opts);
    let sign = if polarity == Polarity::Dark {
        -1.0f32
    } else {
        1.0
    };
    let mut acc = vec![0u32; w * h];
    for r in 1..h.saturating_sub(1) {
        for c in 1..w.saturating_sub(1) {
            let p =
                |dc: i64, dr: i64| frame.get((c as i64 + dc) as usize, (r as i64 + dr) as usize);
            let gx = p(1, -1) + 2.0 * p(1, 0) + p(1, 1) - p(-1, -1) - 2.0 * p(-1, 0) - p(-1, 1);
            let gy = p(-1, 1) + 2.0 * p(0, 1) + p(1, 1) - p(-1, -1) - 2.0 * p(0, -1) - p(1, -1);
            if gx * gx + gy * gy <= (thr * thr).floor() {
                continue;
            }
            // the same f32 arithmetic as the fast path, so that votes land in the same cells
            let (gxf, gyf) = (gx as f32, gy as f32);
            let inv = 1.0 / (gxf * gxf + gyf * gyf).sqrt();
            for &rad in &radii {
                let vx = c as f32 + rad * sign * gxf * inv;
                let vy = r as f32 + rad * sign * gyf * inv;
                let (ix, iy) = ((vx + 0.5).floor(), (vy + 0.5).floor());
                if ix >= 0.0 && iy >= 0.0 && (ix as usize) < w && (iy as usize) < h {
                    acc[iy as usize * w + ix as usize] += 1;
                }
            }
        }
    }
    let min_votes = (opts.min_votes_fraction * 2.0 * std::f64::consts::PI * opts.radius_min_px)
        .ceil()
        .max(3.0) as u32;
    let mut cands = Vec::new();
    for r in 0..h {
        for c in 0..w {
            let mut s = 0;
            for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
                for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
                    s += acc[rr * w + cc];
                }
            }
            if s >= min_votes {
                cands.push((s, r * w + c));
            }
        }
    }
    cands.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    let md = opts.min_distance_px.unwrap_or(0.75 * opts.radius_min_px);
    let peaks = nms_hashed(cands, w, md, polarity)
        .into_iter()
        .map(|p| (p.x, p.y, p.votes))
        .collect();
    Ok((peaks, acc))
}

/// The fast path's vote map for one polarity (for tests against
/// [`reference_accumulator`]).
pub fn fast_accumulator(
    frame: &GrayFrame,
    opts: &HoughOptions,
    polarity: Polarity,
) -> Result<(Vec<PeakVotes>, Vec<u16>)> {
    let (w, h) = (frame.width, frame.height);
    opts.validate(w, h)?;
    let em = edge_map(frame, raw_threshold(frame, opts));
    let mut acc = vec![0u16; w * h];
    let sign = if polarity == Polarity::Dark {
        -1.0
    } else {
        1.0
    };
    let min_votes = (opts.min_votes_fraction * 2.0 * std::f64::consts::PI * opts.radius_min_px)
        .ceil()
        .max(3.0) as u32;
    let mut seeds = Vec::new();
    let radii = vote_radii(opts);
    vote(
        &em.edges,
        w,
        h,
        &radii,
        sign,
        &mut acc,
        seed_votes(min_votes),
        &mut seeds,
    );
    let md = opts.min_distance_px.unwrap_or(0.75 * opts.radius_min_px);
    let peaks = find_peaks_seeded(&acc, w, h, &seeds, min_votes, md, polarity)
        .into_iter()
        .map(|p| (p.x, p.y, p.votes))
        .collect();
    Ok((peaks, acc))
}

#[cfg(test)]
mod rank_tests {
    use super::{masks_settled, rank_value, Detection, MASK_SETTLED_PX};
    use crate::render::frames::Polarity;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Pass-2 masks count as pass 1's only for the same candidates, each
    /// moved (centre plus radius) by less than MASK_SETTLED_PX.
    #[test]
    fn masks_settle_only_when_the_same_and_barely_moved() {
        let disc = |x: f64, y: f64, r: f64| Detection {
            x_px: x,
            y_px: y,
            r_px: r,
            score: 1.0,
            polarity: Polarity::Dark,
        };
        let coarse = [
            disc(10.0, 10.0, 5.0),
            disc(20.0, 10.0, 5.0),
            disc(15.0, 18.0, 5.0),
        ];
        let shifted = |k: usize, dx: f64, dr: f64| {
            let c = coarse[k];
            (k, disc(c.x_px + dx, c.y_px, c.r_px + dr))
        };
        let t = MASK_SETTLED_PX;
        assert!(masks_settled(&[], &mut [], &coarse));
        // the same two, listed in another order, moved a little
        let mut now = [shifted(2, 0.4 * t, 0.0), shifted(1, 0.3 * t, 0.3 * t)];
        assert!(masks_settled(&[1, 2], &mut now, &coarse));
        // one moved too far, by its centre or by its radius
        let mut now = [shifted(1, 0.0, 0.0), shifted(2, 1.01 * t, 0.0)];
        assert!(!masks_settled(&[1, 2], &mut now, &coarse));
        let mut now = [shifted(1, 0.6 * t, 0.5 * t), shifted(2, 0.0, 0.0)];
        assert!(!masks_settled(&[1, 2], &mut now, &coarse));
        // another candidate, one more, one fewer
        assert!(!masks_settled(&[1], &mut [shifted(0, 0.0, 0.0)], &coarse));
        let mut now = [shifted(1, 0.0, 0.0), shifted(2, 0.0, 0.0)];
        assert!(!masks_settled(&[1], &mut now, &coarse));
        assert!(!masks_settled(
            &[1, 2],
            &mut [shifted(1, 0.0, 0.0)],
            &coarse
        ));
        assert!(!masks_settled(&[], &mut [shifted(1, 0.0, 0.0)], &coarse));
    }

    /// The interpolated rank value lies in the exact value's bucket (within
    /// 1/64 of it), and equals it at the window's ends, on random,
    /// tied, clustered, tiny, huge and infinite values.
    #[test]
    fn rank_value_is_within_the_exact_values_bucket() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let width = 1.0 / 64.0;
        for n in [1usize, 2, 7, 100, 1000, 5000] {
            for kind in 0..5 {
                let vals: Vec<f32> = (0..n)
                    .map(|_| match kind {
                        0 => rng.random_range(0.0..300.0f32),
                        1 => rng.random_range(0..4) as f32 * 0.5,
                        2 => 10f32.powf(rng.random_range(-6.0..6.0f32)),
                        3 => rng.random_range(0.0..0.1f32),
                        _ => {
                            if rng.random_bool(0.3) {
                                f32::INFINITY
                            } else {
                                1.0 + rng.random_range(0.0..1e-3f32)
                            }
                        }
                    })
                    .collect();
                let mut sorted: Vec<u32> = vals.iter().map(|v| v.to_bits()).collect();
                sorted.sort_unstable();
                for k in [0, n / 3, n / 2, n - 1] {
                    let mut keys: Vec<u32> = vals.iter().map(|v| v.to_bits()).collect();
                    let got = rank_value(&mut keys, k);
                    let exact = f32::from_bits(sorted[k]) as f64;
                    // the first bucket ends at 1/8 (1 + 1/64), the last
                    // starts at 2^12 (1 + 63/64)
                    if !(0.125 * (1.0 + width)..8128.0).contains(&exact) {
                        assert_eq!(got, exact, "n {n} kind {kind} k {k}");
                    } else {
                        assert!(
                            (got / exact - 1.0).abs() <= width,
                            "n {n} kind {kind} k {k}: {got} vs {exact}"
                        );
                    }
                }
            }
        }
    }

    /// Inside a bucket the value moves evenly with the rank: ranks 0..c-1
    /// of c equal keys give c evenly spaced values.
    #[test]
    fn rank_value_spreads_a_buckets_keys_evenly() {
        let keys0: Vec<u32> = vec![3.0f32.to_bits(); 10];
        let v: Vec<f64> = (0..10).map(|k| rank_value(&mut keys0.clone(), k)).collect();
        for w in v.windows(3) {
            assert!(((w[2] - w[1]) - (w[1] - w[0])).abs() < 1e-12, "{v:?}");
            assert!(w[1] > w[0]);
        }
        assert!(
            v.iter().all(|&x| (x / 3.0 - 1.0).abs() < 1.0 / 64.0),
            "{v:?}"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The 8-bit edge map (16-bit lanes, AVX2 where present, bit-mask scan)
    /// gives exactly the edges of the generic 32-bit path, on frame widths
    /// that are and are not multiples of the vector and mask widths.
    #[test]
    fn eight_bit_edge_map_equals_generic() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for (w, h) in [
            (3usize, 3usize),
            (5, 4),
            (64, 9),
            (65, 7),
            (130, 33),
            (257, 20),
            // the AVX2 path's 32-column blocks: exact, one short, an
            // overlapping last block at each bit offset of its word
            (33, 5),
            (34, 5),
            (35, 4),
            (40, 4),
            (66, 4),
            (97, 4),
            (130, 4),
            (1024, 3),
        ] {
            let px: Vec<u8> = (0..w * h).map(|_| rng.random_range(0..=255u8)).collect();
            for thr in [0.0, 40.0, 300.0, 1500.0] {
                let a = edge_map_u8(&px, w, h, thr);
                let b = edge_map_u8_body(&px, w, h, thr);
                let c = edge_map_typed(&px, w, h, thr);
                assert_eq!(a.edges, c.edges, "{w}x{h} thr {thr}");
                assert_eq!(b.edges, c.edges, "{w}x{h} thr {thr}");
                assert_eq!(a.row_start, c.row_start, "{w}x{h} thr {thr}");
                assert!(thr > 100.0 || w < 5 || !c.edges.is_empty());
            }
        }
    }

    /// The noise estimate (AVX2 build, interleaved counting tables) is the
    /// median |gx| over every 16th row found by sorting, divided by 0.6745.
    #[test]
    fn noise_estimate_equals_sorted_median() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
        for (w, h) in [(3usize, 3usize), (5, 20), (64, 40), (131, 70), (300, 33)] {
            for spread in [0u8, 3, 40, 255] {
                let px: Vec<u8> = (0..w * h)
                    .map(|_| 100u8.saturating_add(rng.random_range(0..=spread)))
                    .collect();
                let mut vals = Vec::new();
                let mut r = 1;
                while r + 1 < h {
                    for c in 1..w - 1 {
                        let p = |cc: usize, rr: usize| px[rr * w + cc] as i32;
                        let gx = (p(c + 1, r - 1) + 2 * p(c + 1, r) + p(c + 1, r + 1))
                            - (p(c - 1, r - 1) + 2 * p(c - 1, r) + p(c - 1, r + 1));
                        vals.push(gx.abs());
                    }
                    r += 16;
                }
                vals.sort_unstable();
                let want = vals[vals.len() / 2] as f64 / 0.6745;
                assert_eq!(sobel_noise_u8(&px, w, h), want, "{w}x{h} spread {spread}");
                assert_eq!(sobel_noise(&px, w, h), want);
            }
        }
    }

    /// The bisection's rank value is the sorted values' element of that
    /// rank, for every rank of small lists and some of one longer than a
    /// 16-bit count block, with ties, all equal and the extremes.
    #[test]
    fn rank_by_bisection_equals_sorted() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(19);
        for (n, top) in [
            (1usize, 1020u16),
            (2, 1020),
            (7, 3),
            (50, 1020),
            (70_000, 1020),
            (70_000, 0),
        ] {
            let v: Vec<u16> = (0..n).map(|_| rng.random_range(0..=top)).collect();
            let mut s = v.clone();
            s.sort_unstable();
            let ks: Vec<usize> = if n <= 50 {
                (0..n).collect()
            } else {
                vec![0, 1, n / 2, n / 2 + 1, n - 2, n - 1]
            };
            for k in ks {
                assert_eq!(rank_by_bisection(&v, k, 1020), s[k], "n {n} k {k}");
            }
        }
    }

    /// The vote centroid in integer sums equals the floating one bit for
    /// bit, at the borders too and with radii that are and are not whole.
    #[test]
    fn integer_centroid_equals_float() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
        let (w, h) = (120usize, 90usize);
        for trial in 0..200 {
            let top = [3u16, 300, u16::MAX][trial % 3];
            let acc: Vec<u16> = (0..w * h).map(|_| rng.random_range(0..=top)).collect();
            let p = Peak {
                x: rng.random_range(0..w) as f64,
                y: rng.random_range(0..h) as f64,
                votes: 0,
                polarity: Polarity::Dark,
            };
            let rad = [2.0, 5.25, 7.0, 10.5, 0.35 * 17.0][trial % 5];
            let a = vote_centroid(&acc, w, h, &p, rad);
            let b = vote_centroid_float(&acc, w, h, &p, rad);
            assert_eq!(
                (a.0.to_bits(), a.1.to_bits()),
                (b.0.to_bits(), b.1.to_bits())
            );
        }
        // no votes: the peak itself
        let acc = vec![0u16; w * h];
        let p = Peak {
            x: 3.0,
            y: 4.0,
            votes: 0,
            polarity: Polarity::Dark,
        };
        assert_eq!(vote_centroid(&acc, w, h, &p, 4.0), (3.0, 4.0));
    }

    /// Every cell's 3x3 sum, the candidates reaching `min_votes`, strongest
    /// first, then the same suppression: the obviously right peaks.
    fn brute_force_peaks(acc: &[u16], w: usize, h: usize, min_votes: u32, md: f64) -> Vec<Peak> {
        let mut cands = Vec::new();
        for r in 0..h {
            for c in 0..w {
                let s = sum3(acc, w, h, c, r);
                if s >= min_votes {
                    cands.push((s, r * w + c));
                }
            }
        }
        cands.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
        nms_hashed(cands, w, md, Polarity::Dark)
    }

    /// The bit-map suppression keeps exactly the peaks of the grid-hashed
    /// one, for suppression distances small and large, whole and not, zero,
    /// negative (its square counts), infinite and NaN, on candidates that
    /// crowd together, spread out and touch the frame's edges, with ties.
    #[test]
    fn marked_nms_equals_hashed() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        for (w, h) in [
            (1usize, 1usize),
            (1, 40),
            (40, 1),
            (63, 5),
            (64, 64),
            (65, 70),
            (300, 200),
        ] {
            for trial in 0..12 {
                let n = rng.random_range(0..400);
                let cluster = trial % 3 == 0;
                let (cx, cy) = (rng.random_range(0..w), rng.random_range(0..h));
                let mut cands: Vec<(u32, usize)> = (0..n)
                    .map(|_| {
                        let (x, y) = if cluster {
                            (
                                (cx + rng.random_range(0..9)).saturating_sub(4).min(w - 1),
                                (cy + rng.random_range(0..9)).saturating_sub(4).min(h - 1),
                            )
                        } else {
                            (rng.random_range(0..w), rng.random_range(0..h))
                        };
                        (rng.random_range(3..40u32), y * w + x)
                    })
                    .collect();
                cands.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
                cands.dedup_by_key(|c| c.1);
                for md in [
                    0.0,
                    -3.0,
                    0.5,
                    1.0,
                    1.5,
                    2.0,
                    4.0,
                    7.3,
                    11.25,
                    64.0,
                    1e9,
                    f64::INFINITY,
                    f64::NAN,
                ] {
                    let fast = nms(cands.clone(), w, md, Polarity::Bright);
                    let slow = nms_hashed(cands.clone(), w, md, Polarity::Bright);
                    assert_eq!(fast, slow, "{w}x{h} trial {trial} md {md}");
                }
            }
        }
    }

    /// The seeded peak finder (seeds sorted into rows, a bit set of columns
    /// per row) finds exactly the peaks of a 3x3 sum at every cell, on random
    /// maps with clustered votes, in any order of the seeds, at the borders
    /// too.
    #[test]
    fn seeded_peaks_equal_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for (w, h) in [
            (1usize, 1usize),
            (3, 2),
            (64, 64),
            (65, 40),
            (130, 70),
            (200, 129),
        ] {
            for trial in 0..6 {
                let mut acc = vec![0u16; w * h];
                // clusters of votes (some on the border), and scattered ones
                for _ in 0..rng.random_range(0..12) {
                    let (cx, cy) = (rng.random_range(0..w), rng.random_range(0..h));
                    for _ in 0..rng.random_range(5..200) {
                        let x = (cx + rng.random_range(0..5)).saturating_sub(2).min(w - 1);
                        let y = (cy + rng.random_range(0..5)).saturating_sub(2).min(h - 1);
                        acc[y * w + x] += 1;
                    }
                }
                for _ in 0..w * h / 4 {
                    acc[rng.random_range(0..w * h)] += 1;
                }
                if trial % 2 == 1 {
                    // sums too far apart for the counting sort: the fallback
                    acc[rng.random_range(0..w * h)] = 60000;
                }
                let min_votes = [3u32, 10, 29, 60][trial % 4];
                let md = [1.0, 4.0, 11.25][trial % 3];
                let cell_min = seed_votes(min_votes);
                let mut seeds: Vec<u32> = (0..w * h)
                    .filter(|&i| acc[i] >= cell_min)
                    .map(|i| i as u32)
                    .collect();
                // any order
                for k in (1..seeds.len()).rev() {
                    seeds.swap(k, rng.random_range(0..=k));
                }
                let fast = find_peaks_seeded(&acc, w, h, &seeds, min_votes, md, Polarity::Dark);
                let slow = brute_force_peaks(&acc, w, h, min_votes, md);
                assert_eq!(fast, slow, "{w}x{h} trial {trial}");
            }
        }
    }
}
