//! The fast sub-pixel refinement of [`super::hough::detect_circles`].
//!
//! It fits the same disc model, to the same pixels, with the same two-pass
//! masking scheme and the same Gauss-Newton steps with Huber weights as the
//! slow reference ([`super::hough::refine_all_reference`]), but
//!
//! * in single precision, over pixels stored as structure-of-arrays
//!   (offsets from the point they were gathered around, so the f32 offsets
//!   stay small and exact to about 1e-6 px), eight pixels at a time with
//!   lane-wise accumulators that the compiler vectorises (AVX2 where the CPU
//!   has it, chosen at run time; the arithmetic and its order are the same
//!   either way, so the results are too);
//! * with every pixel's terms computed branch-free (flat and ramp pixels
//!   alike, out-of-band pixels get weight 0);
//! * gathering each row's span of the annulus at once (its ends found
//!   exactly), testing the masks only on rows they reach (on a refit; the
//!   first annulus is gathered without masks, then the masked pixels
//!   dropped), and only the levels for the medians that start a fit;
//! * ordering the gathered pixels by their distance from the rim they were
//!   gathered around, so that each iteration visits only the prefix that
//!   can lie in the current band (the band plus how far centre and radius
//!   have moved since): the pixels skipped would get weight 0;
//! * taking the first annulus's offsets and order from a per-thread cache
//!   of its shapes ([`Scratch::gather_shaped`]), so that only its levels
//!   are read;
//! * finding each candidate's neighbours in a grid of buckets instead of
//!   scanning every other candidate, and reusing buffers across discs.
//!
//! The f32 sums differ from the reference's f64 ones in the last digits, so
//! the result is not bit-identical: the tests require it to agree with the
//! reference to 1e-4 px (measured: about 1e-6 px; the fit's own noise is
//! about 0.008 px on clean frames).

use super::hough::CellMap;
use super::hough::{
    accept_fit, converged, dist2, gathering_point, has_avx2, masks_settled, median_of, octant,
    rank_by_bisection, rank_value, Detection, FitLevels, FrontCache, HoughOptions, OctantSums,
    StageClock, GATHER_STEP_PX, MIN_OCTANTS, MIN_SIDE_PX, OCTANTS, OCTANT_PRIOR_PX, SCALE_ITERS,
};
use crate::render::frames::{GrayFrame, Pixels, Polarity};

/// Pixels per lane group of the vectorised loops.
const LANES: usize = 8;
/// Offset of the padding pixels: far outside any band, so their weight is 0.
const FAR: f32 = 1.0e4;

/// Buffers reused across the discs of one frame. The gathered pixels are
/// stored as offsets (x - x0, y - y0) from the point (x0, y0) they were
/// gathered around, levels and octants (see [`octant`]); once sorted, each
/// octant's pixels are one segment padded to a multiple of [`LANES`] (and
/// `oct`, not reordered, is stale: each sort must follow a gathering).
#[derive(Default)]
struct Scratch {
    xs: Vec<f32>,
    ys: Vec<f32>,
    vs: Vec<f32>,
    oct: Vec<u8>,
    keys: Vec<u32>,
    /// The distances from the centre and the residuals of the pixels that
    /// the last residual pass visited (at their places in `xs`).
    rho: Vec<f32>,
    rv: Vec<f32>,
    /// The levels of each octant's outer ring, and of the whole outer and
    /// inner rings (for the starting levels).
    ring_out: [Vec<f64>; OCTANTS],
    /// The same for 8-bit levels: each octant's outer ring, one after
    /// another, and the whole inner ring.
    oct_u8: Vec<u8>,
    in_u8: Vec<u8>,
    /// The ring of each pixel of one octant's span (of the starting levels).
    ring: Vec<u8>,
    all_out: Vec<f64>,
    all_in: Vec<f64>,
    /// The neighbours whose masks reach the gathered square.
    neigh: Vec<(f64, f64, f64)>,
    /// Octant-and-ring sort: each pixel's bucket and its slot in the sorted
    /// order, the start of each octant's segment, the end of each ring bin in
    /// the sorted order, and the sort's second buffers.
    bins: Vec<u8>,
    dest: Vec<u32>,
    seg: [usize; OCTANTS],
    ring_end: [[usize; RING_BINS]; OCTANTS],
    tx: Vec<f32>,
    ty: Vec<f32>,
    tv: Vec<f32>,
    /// Whether the levels are those of an 8-bit frame (integers 0..=255):
    /// the starting levels' medians are then found bit by bit ([`rank_u8_padded`]).
    u8_levels: bool,
    /// The column intervals the neighbours' masks cover on the current row
    /// (of [`gather`]).
    row_masks: Vec<(i64, i64)>,
    /// The first annuli's shapes (of [`Scratch::gather_shaped`]), and which
    /// gathered pixels no mask covers.
    shapes: ShapeCache,
    keep: Vec<u8>,
}

/// The radius up to which first annuli are taken from [`ShapeCache`] (px;
/// a bound on its keys and on a shape's size, about 7 px^2 r bytes).
const SHAPE_MAX_R_PX: f64 = 100.0;

/// Half-width of a disc fit's first annulus (px): the band 1.5 + w for an
/// edge width w of 1 px, plus the margin of 2 px.
const FIRST_HALF_PX: f64 = 1.5 + 1.0 + 2.0;

/// Radius steps of the shapes' keys: 0..=SHAPE_MAX_R_PX in steps of
/// [`GATHER_STEP_PX`], each with 16 sub-pixel parts.
const SHAPE_KEYS: usize = (SHAPE_MAX_R_PX / GATHER_STEP_PX) as usize * 16 + 16;

/// Gathered pixels the shapes of one [`ShapeCache`] may hold in all (about
/// 12 bytes each, so 1.5 MB a thread; a shape of radius 15 px has about
/// 850), before it is emptied and filled anew.
const SHAPE_CACHE_PX: usize = 1 << 17;

/// One first annulus (the pixels of `gather` around a gathering point, for
/// an edge width of 1 px, then sorted by `sort_by_ring`), without masks:
/// the pixels' offsets from the gathering point, in sorted order and padded
/// as the sort pads (`FAR`), each one's index offset in the frame from the
/// pixel (floor(gx), floor(gy)), and the sort's segments and bin ends. The
/// same for every gathering point with the same sub-pixel part and radius
/// (see [`gathering_point`]) whose square the frame does not clip.
struct Shape {
    xs: Vec<f32>,
    ys: Vec<f32>,
    at: Vec<i32>,
    /// The least and the greatest of `at`.
    span: (i32, i32),
    seg: [usize; OCTANTS],
    ring_end: [[usize; RING_BINS]; OCTANTS],
}

/// The shapes found so far, by sub-pixel part and radius of the gathering
/// point, for frames of one width (the index offsets depend on it). Kept
/// per thread across calls ([`SHAPES`]): a video's discs take a few dozen
/// (16 per radius step). A shape is found only for a key asked for before
/// (`seen`), so that keys asked for once (a wide radius range in one
/// photograph) cost a lookup, not a shape each. Empty by default (no room
/// until a frame needs it, see [`ShapeCache::new`]).
#[derive(Default)]
struct ShapeCache {
    width: usize,
    /// By key (radius step, then the x and y sub-pixel steps).
    map: Vec<Option<Box<Shape>>>,
    seen: Vec<bool>,
    px: usize,
}

impl ShapeCache {
    /// An empty cache with room for every key, for frames of this width.
    fn new(width: usize) -> Self {
        ShapeCache {
            width,
            map: std::iter::repeat_with(|| None).take(SHAPE_KEYS).collect(),
            seen: vec![false; SHAPE_KEYS],
            px: 0,
        }
    }
}

thread_local! {
    /// This thread's [`ShapeCache`], lent to each [`refine_all_timed`].
    static SHAPES: std::cell::RefCell<ShapeCache> = std::cell::RefCell::default();
}

impl Shape {
    /// The shape of the gathering point (k + fx, k + fy, gr) (fx and fy
    /// quarter pixels in [0, 1), gr on their grid), by [`gather`] and
    /// [`Scratch::sort_by_ring`] themselves, in a blank frame just holding
    /// the annulus's square: each pixel's column and row are its exact
    /// offsets plus the gathering point.
    fn find(fx: f64, fy: f64, gr: f64, width: usize) -> Shape {
        debug_assert!((0.0..1.0).contains(&fx) && (0.0..1.0).contains(&fy));
        debug_assert_eq!(gathering_point(fx, fy, gr), (fx, fy, gr));
        let k = (gr + FIRST_HALF_PX).ceil() as usize + 1;
        let side = 2 * k + 3;
        let blank = GrayFrame {
            width: side,
            height: side,
            pixels: Pixels::U8(vec![0; side * side]),
        };
        let c = (k + 1) as f64;
        let mut sc = Scratch::default();
        let (lo, hi) = (gr - FIRST_HALF_PX, gr + FIRST_HALF_PX);
        gather(&blank, c + fx, c + fy, lo, hi, &[], &mut sc);
        sc.sort_by_ring(gr);
        // (x + fx and y + fy are exact integers: the column and row less
        // the integer part of the gathering point)
        let at: Vec<i32> = sc
            .xs
            .iter()
            .zip(&sc.ys)
            .map(|(&x, &y)| {
                if x == FAR {
                    0
                } else {
                    let (col, row) = ((x as f64 + fx) as i32, (y as f64 + fy) as i32);
                    row * width as i32 + col
                }
            })
            .collect();
        let span = at
            .iter()
            .fold((0, 0), |(lo, hi), &a| (a.min(lo), a.max(hi)));
        Shape {
            xs: sc.xs,
            ys: sc.ys,
            at,
            span,
            seg: sc.seg,
            ring_end: sc.ring_end,
        }
    }
}

impl Scratch {
    /// The first annulus around the gathering point (gx, gy, gr) (see
    /// [`gathering_point`]; half-width [`FIRST_HALF_PX`]) as [`gather`]
    /// without masks and [`Self::sort_by_ring`] with `gr` give it: bit for
    /// bit the same, its offsets and order taken from [`ShapeCache`] and
    /// only its levels read (the masks are the caller's, by
    /// [`Self::drop_masked`], for either path). Returns false,
    /// having done nothing, where the frame clips the annulus's square, the
    /// radius exceeds [`SHAPE_MAX_R_PX`], or the shape has not been asked
    /// for before. (Inlined into [`refine_disc`], so compiled with AVX2
    /// where the CPU has it.)
    #[inline(always)]
    fn gather_shaped(&mut self, frame: &GrayFrame, (gx, gy, gr): (f64, f64, f64)) -> bool {
        if !(gr > 0.0 && gr <= SHAPE_MAX_R_PX) {
            return false;
        }
        // the square gather scans (c0 is floor(gx) or one more), within the
        // frame: tested in f64, before any conversion (NaN fails)
        let k = (gr + FIRST_HALF_PX).ceil() + 1.0;
        let (fx0, fy0) = (gx.floor(), gy.floor());
        let (w, h) = (frame.width as f64, frame.height as f64);
        if !(fx0 >= k && fy0 >= k && fx0 + 1.0 + k < w && fy0 + 1.0 + k < h) {
            return false;
        }
        // (exact: within the frame)
        let (x0, y0) = (fx0 as usize, fy0 as usize);
        let step = |v: f64| (v / GATHER_STEP_PX) as usize;
        let (fx, fy) = (gx - fx0, gy - fy0);
        let key = step(gr) * 16 + step(fx) * 4 + step(fy);
        let cache = &mut self.shapes;
        if cache.width != frame.width || cache.map.is_empty() {
            *cache = ShapeCache::new(frame.width);
        }
        if cache.map[key].is_none() {
            if !cache.seen[key] {
                // the first time: gathered as usual
                cache.seen[key] = true;
                return false;
            }
            let s = Shape::find(fx, fy, gr, frame.width);
            if cache.px + s.xs.len() > SHAPE_CACHE_PX {
                *cache = ShapeCache::new(frame.width);
            }
            cache.px += s.xs.len();
            cache.map[key] = Some(Box::new(s));
        }
        let Some(s) = &cache.map[key] else {
            unreachable!("a shape was just found")
        };
        let base = y0 * frame.width + x0;
        // every pixel read within the frame's storage (the square is within
        // the frame, so this holds unless the storage is short)
        let len = match &frame.pixels {
            Pixels::U8(p) => p.len(),
            Pixels::U16(p) => p.len(),
        };
        let (lo, hi) = (
            base.checked_add_signed(s.span.0 as isize),
            base.checked_add_signed(s.span.1 as isize),
        );
        if !(lo.is_some() && hi.is_some_and(|i| i < len)) {
            return false;
        }
        let base = base as isize;
        let n = s.xs.len();
        self.xs.clear();
        self.xs.extend_from_slice(&s.xs);
        self.ys.clear();
        self.ys.extend_from_slice(&s.ys);
        self.vs.resize(n, 0.0);
        // SAFETY: base + a is within base + span, so within the frame's
        // storage (above)
        unsafe {
            match &frame.pixels {
                Pixels::U8(p) => read_levels(p, base, &s.at, &mut self.vs),
                Pixels::U16(p) => read_levels(p, base, &s.at, &mut self.vs),
            }
        }
        self.seg = s.seg;
        self.ring_end = s.ring_end;
        // the padding's levels are 0, as the sort's
        for o in 0..OCTANTS {
            let end = self.seg.get(o + 1).copied().unwrap_or(n);
            self.vs[self.ring_end[o][RING_BINS - 1]..end].fill(0.0);
        }
        // a sort must follow a gathering (this one is sorted)
        self.oct.clear();
        true
    }

    /// Removes the sorted pixels that a neighbour's mask covers
    /// (`masked`'s test on their frame coordinates, the gathering point
    /// plus their offsets, exact), keeping the others' order, and pads each
    /// octant's segment anew. The pixels lie within `outer` of the
    /// gathering point: a neighbour whose mask cannot reach that disc is not
    /// tested (one with a NaN is, and masks nothing, as in the reference).
    #[inline(always)]
    fn drop_masked(&mut self, gx: f64, gy: f64, outer: f64, neigh: &[(f64, f64, f64)]) {
        let n = self.xs.len();
        self.keep.clear();
        self.keep.resize(n, 1);
        for &(nx, ny, nr) in neigh {
            let t = (nr + 1.0).powi(2);
            // (a margin of 1 px for rounding)
            if (nx - gx).powi(2) + (ny - gy).powi(2) > (outer + (nr + 1.0).abs() + 1.0).powi(2) {
                continue;
            }
            for ((k, &x), &y) in self.keep.iter_mut().zip(&self.xs).zip(&self.ys) {
                let (c, rr) = (x as f64 + gx, y as f64 + gy);
                // kept unless masked (`masked`: d2 < t), so NaN keeps it
                let masked = (c - nx).powi(2) + (rr - ny).powi(2) < t;
                *k &= (!masked) as u8;
            }
        }
        if self.keep.iter().all(|&k| k == 1) {
            // none masked
            return;
        }
        let (xs, ys, vs, keep) = (&mut self.xs, &mut self.ys, &mut self.vs, &self.keep);
        let mut to = 0usize;
        for o in 0..OCTANTS {
            let mut j = self.seg[o];
            self.seg[o] = to;
            let end = self.ring_end[o][RING_BINS - 1];
            if keep[j..end].iter().all(|&k| k == 1) {
                // an octant the masks miss moves whole
                xs.copy_within(j..end, to);
                ys.copy_within(j..end, to);
                vs.copy_within(j..end, to);
                for e in self.ring_end[o].iter_mut() {
                    *e = *e - j + to;
                }
                to += end - j;
            } else {
                for b in 0..RING_BINS {
                    let end = self.ring_end[o][b];
                    debug_assert!(end <= n);
                    // branch-free: each pixel is written, and kept if
                    // unmasked (to <= j: the moves go forward)
                    while j < end {
                        // SAFETY: to <= j < end <= n, the length of xs, ys,
                        // vs and keep
                        unsafe {
                            *xs.get_unchecked_mut(to) = *xs.get_unchecked(j);
                            *ys.get_unchecked_mut(to) = *ys.get_unchecked(j);
                            *vs.get_unchecked_mut(to) = *vs.get_unchecked(j);
                            to += *keep.get_unchecked(j) as usize;
                        }
                        j += 1;
                    }
                    self.ring_end[o][b] = to;
                }
            }
            let padded = to.div_ceil(LANES) * LANES;
            xs[to..padded].fill(FAR);
            ys[to..padded].fill(FAR);
            vs[to..padded].fill(0.0);
            to = padded;
        }
        xs.truncate(to);
        ys.truncate(to);
        vs.truncate(to);
    }
}

/// Width of the ring-distance bins of [`Scratch::sort_by_ring`] (px).
const RING_BIN_PX: f64 = 0.25;
/// Ring-distance bins: the last one holds everything farther.
const RING_BINS: usize = 32;

impl Scratch {
    /// Orders the gathered pixels by octant, then by their distance
    /// t = |rho - r| from the circle of radius `r` around the gathering
    /// point, in bins of [`RING_BIN_PX`] (a stable counting sort), and pads
    /// each octant's segment to a multiple of [`LANES`] with pixels of weight
    /// 0. Compiled with AVX2 where the CPU has it (the same arithmetic).
    fn sort_by_ring(&mut self, r: f64) {
        #[cfg(target_arch = "x86_64")]
        if has_avx2() {
            #[target_feature(enable = "avx2")]
            unsafe fn avx2(sc: &mut Scratch, r: f64) {
                sc.sort_by_ring_body(r)
            }
            // SAFETY: the CPU has AVX2
            return unsafe { avx2(self, r) };
        }
        self.sort_by_ring_body(r)
    }

    /// [`Self::sort_by_ring`], compiled with and without AVX2.
    #[inline(always)]
    fn sort_by_ring_body(&mut self, r: f64) {
        let n = self.xs.len();
        debug_assert_eq!(self.oct.len(), n, "a sort must follow a gathering");
        // f32 bins (a branch-free loop that vectorises); their rounding, about
        // 1e-6 px, is covered by the allowance of the prefix bound
        let (rf, inv_bin) = (r as f32, (1.0 / RING_BIN_PX) as f32);
        let top = (RING_BINS - 1) as f32;
        // (a plain loop over slices, which is inlined here and so compiled
        // with AVX2; an iterator's `extend` was not)
        self.bins.resize(n, 0);
        let (xs, ys, oct) = (&self.xs[..n], &self.ys[..n], &self.oct[..n]);
        for (((q, &x), &y), &o) in self.bins.iter_mut().zip(xs).zip(ys).zip(oct) {
            let t = ((x * x + y * y).sqrt() - rf).abs();
            // t * inv_bin is finite and >= 0 (offsets are finite), and at
            // most `top` after min: the truncation the `as` cast would do,
            // without its saturation checks (which do not vectorise); a NaN
            // (impossible) is mapped to bin 0 by max
            let b = (t * inv_bin).max(0.0).min(top);
            // SAFETY: 0 <= b <= 31, representable as i32
            let b = (unsafe { b.to_int_unchecked::<i32>() }) as u8;
            *q = (o << 5) | b;
        }
        // two interleaved counts, so that a run of equal buckets does not
        // make each count wait for the one before
        let mut count = [[0u32; OCTANTS * RING_BINS]; 2];
        let mut pairs = self.bins.chunks_exact(2);
        for p in &mut pairs {
            count[0][p[0] as usize] += 1;
            count[1][p[1] as usize] += 1;
        }
        for &b in pairs.remainder() {
            count[0][b as usize] += 1;
        }
        // bucket starts (per interleave), each octant's segment padded
        let mut start = [[0u32; OCTANTS * RING_BINS]; 2];
        let mut acc = 0;
        for o in 0..OCTANTS {
            self.seg[o] = acc;
            for b in 0..RING_BINS {
                let q = o * RING_BINS + b;
                for (st, c) in start.iter_mut().zip(&count) {
                    st[q] = acc as u32;
                    acc += c[q] as usize;
                }
                self.ring_end[o][b] = acc;
            }
            acc = acc.div_ceil(LANES) * LANES;
        }
        let total = acc;
        // every slot but the padding is written below: set only the padding
        // (stale values elsewhere are overwritten)
        self.tx.resize(total, FAR);
        self.ty.resize(total, FAR);
        self.tv.resize(total, 0.0);
        for o in 0..OCTANTS {
            let end = if o + 1 < OCTANTS {
                self.seg[o + 1]
            } else {
                total
            };
            let pad = self.ring_end[o][RING_BINS - 1]..end;
            self.tx[pad.clone()].fill(FAR);
            self.ty[pad.clone()].fill(FAR);
            self.tv[pad].fill(0.0);
        }
        let (xs, ys, vs) = (&self.xs[..n], &self.ys[..n], &self.vs[..n]);
        let (tx, ty, tv) = (
            &mut self.tx[..total],
            &mut self.ty[..total],
            &mut self.tv[..total],
        );
        // pixel k goes to the next slot of its bucket in interleave k % 2:
        // first every pixel's slot, then the moves (in one loop, each load
        // of a pixel could wait on the stores to slots not yet known)
        self.dest.resize(n, 0);
        let dest = &mut self.dest[..n];
        let mut slot = |k: usize, half: usize| {
            // SAFETY: k < n (the length of bins and dest)
            unsafe {
                let s = start
                    .get_unchecked_mut(half)
                    .get_unchecked_mut(*self.bins.get_unchecked(k) as usize);
                *dest.get_unchecked_mut(k) = *s;
                *s += 1;
            }
        };
        for k in (0..n & !1).step_by(2) {
            slot(k, 0);
            slot(k + 1, 1);
        }
        if n % 2 == 1 {
            slot(n - 1, 0);
        }
        for (k, &j) in dest.iter().enumerate() {
            let j = j as usize;
            // SAFETY: k < n, and the slot j < total: the counting sort's
            // starts plus counts end within the padded total
            debug_assert!(j < total);
            unsafe {
                *tx.get_unchecked_mut(j) = *xs.get_unchecked(k);
                *ty.get_unchecked_mut(j) = *ys.get_unchecked(k);
                *tv.get_unchecked_mut(j) = *vs.get_unchecked(k);
            }
        }
        std::mem::swap(&mut self.xs, &mut self.tx);
        std::mem::swap(&mut self.ys, &mut self.ty);
        std::mem::swap(&mut self.vs, &mut self.tv);
    }

    /// Length, rounded up to whole lane groups, of the sorted prefix of
    /// octant `o`'s segment that holds every pixel with ring distance at
    /// most `reach` px.
    fn prefix_within(&self, o: usize, reach: f64) -> usize {
        let b = ((reach / RING_BIN_PX) as usize).min(RING_BINS - 1);
        (self.ring_end[o][b] - self.seg[o]).div_ceil(LANES) * LANES
    }

    /// The starting levels (B, L, b_o), from the pixels just gathered
    /// around the gathering point (of radius `r`) and sorted by
    /// [`Self::sort_by_ring`] with the same `r`: the reference's `start_levels_reference` in `hough.rs`. Only
    /// the ring-distance bins that can hold ring pixels are visited (those of
    /// 1.25 <= t < 3.25 px, a margin of a bin around the rings covering the
    /// bins' f32 rounding; down to t = r - 0.25 for r < 1.5, whose inner
    /// ring is the centre), each pixel tested as the reference does (on its
    /// f32 offsets).
    #[inline(always)]
    fn start_levels(&mut self, r: f64) -> Option<(f64, f64, [f64; OCTANTS])> {
        let (o_lo, o_hi) = ((r + 1.5).powi(2), (r + 3.0).powi(2));
        let (i_lo, i_hi) = ((r - 3.0).max(0.0).powi(2), (r - 1.5).max(0.0).powi(2));
        // the bins of t in [1.25, 3.25): the rings are 1.5 <= t <= 3 outside
        // and inside
        let b_lo = ((r - 0.25).clamp(0.0, 1.25) / RING_BIN_PX) as usize;
        let b_hi = (3.25 / RING_BIN_PX) as usize;
        let span = |o: usize| {
            let from = if b_lo == 0 {
                self.seg[o]
            } else {
                self.ring_end[o][b_lo - 1]
            };
            from..self.ring_end[o][b_hi - 1]
        };
        // each pixel's ring: 1 outer, 2 inner, 0 neither (the rings are disjoint)
        let class = |x: f32, y: f32| {
            let (x, y) = (x as f64, y as f64);
            let d2 = x * x + y * y;
            // branch-free (& rather than &&)
            ((d2 >= o_lo) & (d2 <= o_hi)) as u8 | ((((d2 >= i_lo) & (d2 <= i_hi)) as u8) << 1)
        };
        if self.u8_levels {
            // 8-bit levels: each octant's outer-ring levels, one octant after
            // another, and the inner ring's, compacted without branches (every
            // visited pixel is written at the end of both lists, which only a
            // pixel of that ring extends); the medians (the level of rank
            // n/2, as median_of takes it) then by bits, from the top
            let total: usize = (0..OCTANTS).map(|o| span(o).len()).sum();
            // (and 32 more, that the ranks may read whole blocks)
            self.oct_u8.resize((total + 32).max(self.oct_u8.len()), 0);
            self.in_u8.resize((total + 32).max(self.in_u8.len()), 0);
            let fast = has_avx2_popcnt();
            let (mut n_out, mut n_in) = (0usize, 0usize);
            // each octant's outer-ring median, where it has enough pixels
            let mut side = [None; OCTANTS];
            for (o, side) in side.iter_mut().enumerate() {
                let s = span(o);
                let n = s.len();
                // the rings, then the lists (two loops: the first vectorises)
                self.ring.resize(n, 0);
                let (xs, ys, vs) = (&self.xs[s.clone()], &self.ys[s.clone()], &self.vs[s]);
                for ((c, &x), &y) in self.ring.iter_mut().zip(xs).zip(ys) {
                    *c = class(x, y);
                }
                let from = n_out;
                (n_out, n_in) = compact_rings(
                    &self.ring,
                    vs,
                    (&mut self.oct_u8, n_out),
                    (&mut self.in_u8, n_in),
                    fast,
                );
                let len = n_out - from;
                if len as f64 >= MIN_SIDE_PX {
                    *side = Some(rank_u8_padded(&self.oct_u8[from..], len, len / 2, fast) as f64);
                }
            }
            if n_out == 0 || n_in == 0 {
                return None;
            }
            let bg = rank_u8_padded(&self.oct_u8, n_out, n_out / 2, fast) as f64;
            let level = rank_u8_padded(&self.in_u8, n_in, n_in / 2, fast) as f64;
            return Some((bg, level, side.map(|v| v.map_or(0.0, |v| v - bg))));
        }
        for v in self.ring_out.iter_mut() {
            v.clear();
        }
        self.all_out.clear();
        self.all_in.clear();
        for o in 0..OCTANTS {
            for k in span(o) {
                let c = class(self.xs[k], self.ys[k]);
                let v = self.vs[k] as f64;
                if c == 1 {
                    self.ring_out[o].push(v);
                    self.all_out.push(v);
                } else if c == 2 {
                    self.all_in.push(v);
                }
            }
        }
        let (bg, level) = (median_of(&mut self.all_out)?, median_of(&mut self.all_in)?);
        let mut dev = [0.0; OCTANTS];
        for (d, v) in dev.iter_mut().zip(self.ring_out.iter_mut()) {
            if v.len() as f64 >= MIN_SIDE_PX {
                *d = median_of(v)? - bg;
            }
        }
        Some((bg, level, dev))
    }
}

/// The level of rank `k` (0-based, ascending; `k < n`) among the first `n`
/// 8-bit levels of `buf`, as sorting them and taking the k-th gives: found
/// bit by bit from the top, each bit by counting the levels that share the
/// bits found so far and have this one clear, 32 levels at a time with AVX2
/// compare masks (the last block's bits past `n` cleared). `buf` reaches at
/// least to the end of the last block.
///
/// # Safety
/// The CPU has AVX2 and POPCNT.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
unsafe fn rank_u8_avx2(buf: &[u8], n: usize, k: usize) -> u8 {
    use std::arch::x86_64::*;
    let blocks = n.div_ceil(32);
    assert!(k < n && buf.len() >= blocks * 32);
    let last = if n.is_multiple_of(32) {
        u32::MAX
    } else {
        (1u32 << (n % 32)) - 1
    };
    let load = |j: usize| {
        // SAFETY: 32 * j + 32 <= blocks * 32 <= buf.len()
        unsafe { _mm256_loadu_si256(buf.as_ptr().add(32 * j) as *const __m256i) }
    };
    let mut k = k as u32;
    let mut val = 0u8;
    for b in (0..8).rev() {
        let m = _mm256_set1_epi8((0xFFu8 << b) as i8);
        let t = _mm256_set1_epi8(val as i8);
        let hits =
            |x: __m256i| _mm256_movemask_epi8(_mm256_cmpeq_epi8(_mm256_and_si256(x, m), t)) as u32;
        let mut c = 0u32;
        for j in 0..blocks - 1 {
            c += hits(load(j)).count_ones();
        }
        c += (hits(load(blocks - 1)) & last).count_ones();
        let up = (k >= c) as u32;
        k -= c * up;
        val |= (up as u8) << b;
    }
    val
}

/// Appends the levels of the ring-1 pixels (`ring[j] == 1`) of `vs` (8-bit
/// levels) to `out` from `out.1` and those of the ring-2 pixels to `inn`
/// from `inn.1`, in order; returns both lists' new lengths. Each list has
/// room for all of `vs` and 32 more.
#[inline(always)]
fn compact_rings(
    ring: &[u8],
    vs: &[f32],
    out: (&mut [u8], usize),
    inn: (&mut [u8], usize),
    fast: bool,
) -> (usize, usize) {
    let ((out, mut n_out), (inn, mut n_in)) = (out, inn);
    let n = ring.len().min(vs.len());
    assert!(out.len() >= n_out + n + 32 && inn.len() >= n_in + n + 32);
    let mut j = 0;
    #[cfg(target_arch = "x86_64")]
    if fast {
        // SAFETY: fast only where the CPU has AVX2 and POPCNT; the lists'
        // room is checked above
        unsafe { compact8_avx2(ring, vs, (out, &mut n_out), (inn, &mut n_in), &mut j) };
    }
    let _ = fast;
    for (&c, &vf) in ring[j..n].iter().zip(&vs[j..n]) {
        // SAFETY: vf is an 8-bit level, an integer in 0..=255, so
        // representable as i32 (a plain truncating conversion)
        let b = (unsafe { vf.to_int_unchecked::<i32>() } & 255) as u8;
        // each is written at the list's end, which only a pixel of that
        // ring extends (no branch)
        out[n_out] = b;
        n_out += (c == 1) as usize;
        inn[n_in] = b;
        n_in += (c == 2) as usize;
    }
    (n_out, n_in)
}

/// For each set of 8 bits, the positions of its set bits in order (then
/// zeros): the shuffle that packs the bytes they mark to the front.
const COMPRESS8: [[u8; 8]; 256] = {
    let mut t = [[0u8; 8]; 256];
    let mut m = 0;
    while m < 256 {
        let (mut b, mut k) = (0, 0);
        while b < 8 {
            if m & (1 << b) != 0 {
                t[m][k] = b as u8;
                k += 1;
            }
            b += 1;
        }
        m += 1;
    }
    t
};

/// [`compact_rings`]'s whole groups of 8 pixels from `*j` on: their levels
/// packed to bytes, each ring's by a shuffle of [`COMPRESS8`], stored 8
/// bytes at a time at the list's end (of which the ring's count is kept).
///
/// # Safety
/// The CPU has AVX2 and POPCNT; the lists have room for 8 bytes past
/// their ends at each group (their length checked by the caller).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
unsafe fn compact8_avx2(
    ring: &[u8],
    vs: &[f32],
    out: (&mut [u8], &mut usize),
    inn: (&mut [u8], &mut usize),
    j: &mut usize,
) {
    use std::arch::x86_64::*;
    let n = ring.len().min(vs.len());
    let ((out, n_out), (inn, n_in)) = (out, inn);
    let (one, two) = (_mm_set1_epi8(1), _mm_set1_epi8(2));
    while *j + 8 <= n {
        // SAFETY: *j + 8 <= n: 8 bytes of ring and 8 f32 of vs; the stores
        // reach 8 bytes past each list's end, within its room
        unsafe {
            let v = _mm256_cvttps_epi32(_mm256_loadu_ps(vs.as_ptr().add(*j)));
            let w = _mm_packus_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v));
            let b = _mm_packus_epi16(w, w);
            let c = _mm_loadl_epi64(ring.as_ptr().add(*j) as *const __m128i);
            let mo = (_mm_movemask_epi8(_mm_cmpeq_epi8(c, one)) & 0xFF) as usize;
            let mi = (_mm_movemask_epi8(_mm_cmpeq_epi8(c, two)) & 0xFF) as usize;
            let so = _mm_loadl_epi64(COMPRESS8[mo].as_ptr() as *const __m128i);
            let si = _mm_loadl_epi64(COMPRESS8[mi].as_ptr() as *const __m128i);
            debug_assert!(*n_out + 8 <= out.len() && *n_in + 8 <= inn.len());
            _mm_storel_epi64(
                out.as_mut_ptr().add(*n_out) as *mut __m128i,
                _mm_shuffle_epi8(b, so),
            );
            _mm_storel_epi64(
                inn.as_mut_ptr().add(*n_in) as *mut __m128i,
                _mm_shuffle_epi8(b, si),
            );
            *n_out += (mo as u32).count_ones() as usize;
            *n_in += (mi as u32).count_ones() as usize;
        }
        *j += 8;
    }
}

/// Whether [`rank_u8_avx2`] can run here.
fn has_avx2_popcnt() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        has_avx2() && std::arch::is_x86_feature_detected!("popcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The level of rank `k` among the first `n` 8-bit levels of `buf`, which
/// holds at least 31 more (their values do not matter): [`rank_u8_avx2`]
/// where `fast`, else [`rank_by_bisection`].
#[inline(always)]
fn rank_u8_padded(buf: &[u8], n: usize, k: usize, fast: bool) -> u8 {
    #[cfg(target_arch = "x86_64")]
    if fast {
        // SAFETY: fast only where the CPU has AVX2 and POPCNT; the
        // function checks the length it reads
        return unsafe { rank_u8_avx2(buf, n, k) };
    }
    let _ = fast;
    rank_by_bisection(&buf[..n], k, u8::MAX as u16) as u8
}

/// Candidates near each other (the reference's `near`), found through a grid
/// of buckets at least as wide as the largest possible `near` distance.
struct NearGrid {
    cell: f64,
    map: CellMap<(i64, i64), Vec<usize>>,
}

impl NearGrid {
    fn new(v: &[Detection]) -> Self {
        let rmax = v.iter().map(|d| d.r_px).fold(0.0f64, f64::max);
        let cell = (2.0 * rmax + 6.0).max(1.0) * (1.0 + 1e-9) + 1e-9;
        let mut map: CellMap<(i64, i64), Vec<usize>> = CellMap::default();
        for (i, d) in v.iter().enumerate() {
            map.entry(Self::key(cell, d)).or_default().push(i);
        }
        NearGrid { cell, map }
    }

    fn key(cell: f64, d: &Detection) -> (i64, i64) {
        (
            (d.x_px / cell).floor() as i64,
            (d.y_px / cell).floor() as i64,
        )
    }

    /// Indices (ascending) of the candidates in the 3x3 buckets around `d`.
    fn around(&self, d: &Detection, out: &mut Vec<usize>) {
        out.clear();
        let (kx, ky) = Self::key(self.cell, d);
        for bx in kx - 1..=kx + 1 {
            for by in ky - 1..=ky + 1 {
                if let Some(l) = self.map.get(&(bx, by)) {
                    out.extend_from_slice(l);
                }
            }
        }
        out.sort_unstable();
    }
}

/// See [`super::hough::refine_all_reference`] for the method; this computes
/// the same result.
pub(crate) fn refine_all(
    frame: &GrayFrame,
    coarse: &[Detection],
    opts: &HoughOptions,
) -> Vec<Detection> {
    refine_all_timed(frame, coarse, opts, &mut StageClock::off())
}

/// [`refine_all`], charging its two passes to `clock`.
pub(crate) fn refine_all_timed(
    frame: &GrayFrame,
    coarse: &[Detection],
    opts: &HoughOptions,
    clock: &mut StageClock,
) -> Vec<Detection> {
    let near = |a: &Detection, b: &Detection| dist2(a, b) < (a.r_px + b.r_px + 6.0).powi(2);
    let stronger = |a: &Detection, b: &Detection, i: usize, j: usize| {
        a.score > b.score || (a.score == b.score && j < i)
    };
    let mut sc = Scratch {
        shapes: SHAPES.take(),
        ..Default::default()
    };
    let mut cand: Vec<usize> = Vec::new();
    let (mut front1, mut front2) = (FrontCache::default(), FrontCache::default());
    let grid = NearGrid::new(coarse);
    let mut pass1 = Vec::with_capacity(coarse.len());
    let mut all: Vec<(f64, f64, f64)> = Vec::new();
    let mut strong: Vec<(f64, f64, f64)> = Vec::new();
    let (mut all_idx, mut strong_idx) = (Vec::new(), Vec::new());
    // the candidates that masked each pass-1 fit (increasing), its
    // `used[at..at + n]`
    let mut used: Vec<usize> = Vec::new();
    for (i, d) in coarse.iter().enumerate() {
        // the next disc's pixels on their way into the cache while this one
        // is fitted
        if let Some(next) = coarse.get(i + 1) {
            prefetch_square(frame, next, FIRST_HALF_PX);
        }
        grid.around(d, &mut cand);
        all.clear();
        strong.clear();
        all_idx.clear();
        strong_idx.clear();
        // (cand is in increasing order)
        for &j in &cand {
            let o = &coarse[j];
            if j != i && near(o, d) && !front1.in_front(frame, coarse, i, j) {
                all.push((o.x_px, o.y_px, o.r_px));
                all_idx.push(j);
                if stronger(o, d, i, j) {
                    strong.push((o.x_px, o.y_px, o.r_px));
                    strong_idx.push(j);
                }
            }
        }
        let fit = refine_disc(frame, d, &all, opts, &mut sc, None)
            .map(|f| (f, &all_idx))
            .or_else(|| {
                (strong.len() < all.len())
                    .then(|| refine_disc(frame, d, &strong, opts, &mut sc, None))
                    .flatten()
                    .map(|f| (f, &strong_idx))
            });
        if let Some(((f, levels), masks)) = fit {
            pass1.push((f, (used.len(), masks.len()), levels, i));
            used.extend_from_slice(masks);
        }
    }
    clock.mark("refine pass 1");
    let dets: Vec<Detection> = pass1.iter().map(|p| p.0).collect();
    let kept = super::hough::dedup_indices(
        &dets,
        opts.min_distance_px.unwrap_or(0.75 * opts.radius_min_px),
    );
    let pass1: Vec<_> = kept.into_iter().map(|i| pass1[i]).collect();
    let p1: Vec<Detection> = pass1.iter().map(|p| p.0).collect();
    let grid = NearGrid::new(&p1);
    let mut out = Vec::with_capacity(pass1.len());
    let mut neigh: Vec<(f64, f64, f64)> = Vec::new();
    let mut now = Vec::new();
    for (i, &(d, (at, n), levels, _)) in pass1.iter().enumerate() {
        grid.around(&d, &mut cand);
        neigh.clear();
        now.clear();
        for &j in &cand {
            let o = &p1[j];
            if j != i && near(o, &d) && !front2.in_front(frame, &p1, i, j) {
                neigh.push((o.x_px, o.y_px, o.r_px));
                now.push((pass1[j].3, *o));
            }
        }
        if masks_settled(&used[at..at + n], &mut now, coarse) {
            out.push(d);
            continue;
        }
        out.push(refine_disc(frame, &d, &neigh, opts, &mut sc, Some(&levels)).map_or(d, |f| f.0));
    }
    clock.mark("refine pass 2");
    SHAPES.set(std::mem::take(&mut sc.shapes));
    out
}

/// Asks the CPU to bring the rows of the square that the first annulus of
/// `d` (its radius -+ `half`) spans into its cache, a hint only (no effect
/// on any result).
fn prefetch_square(frame: &GrayFrame, d: &Detection, half: f64) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let k = d.r_px + half + 1.0;
        if !(d.x_px.is_finite() && d.y_px.is_finite() && k.is_finite()) {
            return;
        }
        let (w, h) = (frame.width as f64, frame.height as f64);
        if w < 1.0 || h < 1.0 {
            return;
        }
        let clip = |v: f64, n: f64| v.clamp(0.0, n - 1.0) as usize;
        let (c0, c1) = (clip(d.x_px - k, w), clip(d.x_px + k, w));
        let (r0, r1) = (clip(d.y_px - k, h), clip(d.y_px + k, h));
        let (bytes, ptr) = match &frame.pixels {
            Pixels::U8(p) => (1, p.as_ptr()),
            Pixels::U16(p) => (2, p.as_ptr().cast::<u8>()),
        };
        for row in r0..=r1 {
            let (a, b) = (
                (row * frame.width + c0) * bytes,
                (row * frame.width + c1) * bytes,
            );
            // each 64-byte line of the row's span
            for at in (a & !63..=b).step_by(64) {
                // SAFETY: a prefetch is a hint, it reads nothing; the address
                // is within the frame's pixels (row and columns clipped)
                unsafe { _mm_prefetch::<_MM_HINT_T0>(ptr.wrapping_add(at).cast::<i8>()) };
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (frame, d, half);
}

/// The first column `>= lo` of an interval of columns (the `c` with
/// `test(c)`, bounded, holding `inner`), searched from the guess `g`: the
/// interval's first column, or `lo` if that is smaller. A good guess costs
/// two tests (one where the answer is `lo`).
#[inline(always)]
fn first_in(g: i64, inner: i64, lo: i64, test: impl Fn(i64) -> bool) -> i64 {
    if inner <= lo {
        return lo;
    }
    let mut g = g.clamp(lo, inner);
    if test(g) {
        while g > lo && test(g - 1) {
            g -= 1;
        }
    } else {
        // stops at `inner` at the latest
        g += 1;
        while !test(g) {
            g += 1;
        }
    }
    g
}

/// The last column `<= hi` of an interval of columns (the `c` with
/// `test(c)`, bounded, holding `inner`), searched from the guess `g`: the
/// interval's last column, or `hi` if that is larger (see [`first_in`]).
#[inline(always)]
fn last_in(g: i64, inner: i64, hi: i64, test: impl Fn(i64) -> bool) -> i64 {
    if inner >= hi {
        return hi;
    }
    let mut g = g.clamp(inner, hi);
    if test(g) {
        while g < hi && test(g + 1) {
            g += 1;
        }
    } else {
        g -= 1;
        while !test(g) {
            g -= 1;
        }
    }
    g
}

/// The columns c of row `y` within `[c_lo, c_hi]` that the mask of the
/// neighbour `(nx, ny, nr)` covers, `(c - nx)^2 + (y - ny)^2 < (nr + 1)^2`
/// (the reference's test, the very same floating-point expression, so the
/// decision is bit for bit the same): an interval, as the test is monotone in
/// |c - nx|, found exactly from square-root first guesses ([`first_in`],
/// [`last_in`]); `None` if the mask misses the row's columns `[c_lo, c_hi]`.
#[inline(always)]
fn mask_span(y: f64, (nx, ny, nr): (f64, f64, f64), c_lo: i64, c_hi: i64) -> Option<(i64, i64)> {
    let ey = (y - ny).powi(2);
    let t = (nr + 1.0).powi(2);
    let inside = |c: i64| (c as f64 - nx).powi(2) + ey < t;
    // a non-empty interval holds the integer nearest nx, one of these three
    // (a truncating cast is cheaper than `round`, a library call here)
    let n0 = nx as i64;
    let cm = if inside(n0) {
        n0
    } else if inside(n0 - 1) {
        n0 - 1
    } else if inside(n0 + 1) {
        n0 + 1
    } else {
        return None;
    };
    let s = (t - ey).max(0.0).sqrt();
    let a = first_in((nx - s) as i64 + 1, cm, c_lo, inside);
    let b = last_in((nx + s) as i64, cm, c_hi, inside);
    (a <= b).then_some((a, b))
}

/// The octants along one row of the gathered square: the octant of
/// `(c - cx, dy)` ([`octant`]) is `base + 2 (c < z) + (p <= c <= q)` for the
/// columns c of `[a, b]`, with `base` from the sign of dy, `z` the first
/// column with `c - cx >= 0` and `[p, q]` the columns of `[a, b]` with
/// `|dy| > |c - cx|` (empty: `p > q`), all found with `octant`'s own
/// floating-point comparisons, and clipped to `[c_lo - 1, c_hi + 1]`.
#[derive(Clone, Copy)]
struct RowOctants {
    base: u8,
    z: i32,
    p: i32,
    q: i32,
}

impl RowOctants {
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn new(
        cx: f64,
        c0: i64,
        z: i64,
        dy: f64,
        a: i64,
        b: i64,
        c_lo: i64,
        c_hi: i64,
        guess: impl Fn(f64) -> i64,
    ) -> Self {
        // `octant`: 4 (dy < 0) + 2 (dx < 0) + (|dy| > |dx|)
        let ady = dy.abs();
        let steep = |c: i64| ady > (c as f64 - cx).abs();
        // the steep columns are an interval around c0 (the integer nearest
        // cx, where |c - cx| is smallest), its ends near cx -+ |dy|
        let (p, q) = if steep(c0) {
            (
                first_in(guess(cx - ady) + 1, c0, a, steep),
                last_in(guess(cx + ady), c0, b, steep),
            )
        } else {
            (b + 1, b)
        };
        let clip = |c: i64| c.clamp(c_lo - 1, c_hi + 1) as i32;
        RowOctants {
            base: 4 * (dy < 0.0) as u8,
            z: clip(z),
            p: clip(p),
            q: clip(q),
        }
    }

    /// The octant of column `c` (in `[a, b]`), as [`put_run`] computes it.
    #[inline(always)]
    fn at(self, c: i32) -> u8 {
        let left = ((c - self.z) >> 31) & 2;
        let steep = 1 + (((c - self.p) | (self.q - c)) >> 31);
        (self.base as i32 + left + steep) as u8
    }
}

/// The spare room of the gathered vectors (reserved beforehand), filled run
/// by run ([`put_run`]): `n` slots so far.
struct Room<'a> {
    xs: &'a mut [std::mem::MaybeUninit<f32>],
    ys: &'a mut [std::mem::MaybeUninit<f32>],
    vs: &'a mut [std::mem::MaybeUninit<f32>],
    oct: &'a mut [std::mem::MaybeUninit<u8>],
    n: usize,
}

/// Appends the pixels of columns `s0..=s1` (`s0 <= s1`, none masked) of the
/// row `dy` whose column `s0` is `pix[i0]` to the gathered ones: x offsets
/// from `cx`, as the reference's rows with neighbours have them,
/// `(c - cx) as f32` (`exact_x`), or, as its rows without,
/// `(s0 - cx) as f32 + k` (k = c - s0, in f32). Written in whole groups of
/// [`LANES`] (loops without remainders, which vectorise), up to
/// `LANES - 1` slots past the run's end: the room must hold that many
/// beyond all the pixels gathered.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn put_run<T: Copy + Into<f32>>(
    pix: &[T],
    i0: usize,
    s0: i64,
    s1: i64,
    cx: f64,
    dy: f64,
    exact_x: bool,
    o: RowOctants,
    room: &mut Room,
) {
    debug_assert!((s0..=s1).all(|c| o.at(c as i32) as usize == octant(c as f64 - cx, dy)));
    let n = (s1 - s0 + 1) as usize;
    let m = n.div_ceil(LANES) * LANES;
    let slots = room.n..room.n + m;
    let d = &mut room.xs[slots.clone()];
    if exact_x {
        // s0 + k is exact in f64, so this is (c as f64 - cx) as f32
        let sf = s0 as f64;
        for (j, ch) in d.chunks_exact_mut(LANES).enumerate() {
            let cf = sf + (j * LANES) as f64;
            for (l, x) in ch.iter_mut().enumerate() {
                x.write(((cf + l as f64) - cx) as f32);
            }
        }
    } else {
        // k as f32 is exact (k < 2^24), so is the sum of its parts
        let x0 = (s0 as f64 - cx) as f32;
        for (j, ch) in d.chunks_exact_mut(LANES).enumerate() {
            let kf = (j * LANES) as f32;
            for (l, x) in ch.iter_mut().enumerate() {
                x.write(x0 + (kf + l as f32));
            }
        }
    }
    let yf = std::mem::MaybeUninit::new(dy as f32);
    for ch in room.ys[slots.clone()].chunks_exact_mut(LANES) {
        ch.fill(yf);
    }
    let d = &mut room.vs[slots.clone()];
    if let Some(src) = pix.get(i0..i0 + m) {
        // the levels past the run (of the next columns or rows) are spare;
        // one flat loop (the vectoriser's remainder is never run, m being a
        // multiple of its step)
        for (v, &p) in d.iter_mut().zip(src) {
            v.write(p.into());
        }
    } else {
        // the frame's last pixels
        for (v, &p) in d.iter_mut().zip(&pix[i0..i0 + n]) {
            v.write(p.into());
        }
    }
    // the octants (RowOctants::at), by columns in 32-bit lanes (two 128-bit
    // registers to a group)
    let d = &mut room.oct[slots];
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{
            __m128i, _mm_add_epi32, _mm_and_si128, _mm_andnot_si128, _mm_cmpgt_epi32,
            _mm_cmplt_epi32, _mm_or_si128, _mm_packs_epi32, _mm_packus_epi16, _mm_set1_epi32,
            _mm_setr_epi32, _mm_storel_epi64,
        };
        // SAFETY: SSE2 is part of x86_64, and the 8 bytes stored each time
        // are those of the group `ch`
        unsafe {
            let (lo4, hi4) = (_mm_setr_epi32(0, 1, 2, 3), _mm_setr_epi32(4, 5, 6, 7));
            let (vz, vp, vq) = (
                _mm_set1_epi32(o.z),
                _mm_set1_epi32(o.p),
                _mm_set1_epi32(o.q),
            );
            let (one, two) = (_mm_set1_epi32(1), _mm_set1_epi32(2));
            let base = _mm_set1_epi32(o.base as i32);
            for (j, ch) in d.chunks_exact_mut(LANES).enumerate() {
                let c = _mm_set1_epi32(s0 as i32 + (j * LANES) as i32);
                let (k0, k1) = (_mm_add_epi32(c, lo4), _mm_add_epi32(c, hi4));
                let l0 = _mm_and_si128(_mm_cmplt_epi32(k0, vz), two);
                let l1 = _mm_and_si128(_mm_cmplt_epi32(k1, vz), two);
                let f0 = _mm_or_si128(_mm_cmplt_epi32(k0, vp), _mm_cmpgt_epi32(k0, vq));
                let f1 = _mm_or_si128(_mm_cmplt_epi32(k1, vp), _mm_cmpgt_epi32(k1, vq));
                let v0 = _mm_add_epi32(_mm_add_epi32(base, l0), _mm_andnot_si128(f0, one));
                let v1 = _mm_add_epi32(_mm_add_epi32(base, l1), _mm_andnot_si128(f1, one));
                let v = _mm_packs_epi32(v0, v1);
                _mm_storel_epi64(ch.as_mut_ptr().cast::<__m128i>(), _mm_packus_epi16(v, v));
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    for (v, c) in d.iter_mut().zip(s0 as i32..) {
        v.write(o.at(c));
    }
    room.n += n;
}

/// The levels of the pixels at index offsets `at` from `base` into `vs`.
///
/// # Safety
/// Every `base + a` must be an index of `pix`.
#[inline(always)]
unsafe fn read_levels<T: Copy + Into<f32>>(pix: &[T], base: isize, at: &[i32], vs: &mut [f32]) {
    for (v, &a) in vs.iter_mut().zip(at) {
        debug_assert!(((base + a as isize) as usize) < pix.len());
        // SAFETY: the caller's
        *v = unsafe { *pix.get_unchecked((base + a as isize) as usize) }.into();
    }
}

/// The reference's `gather`: unmasked pixels with `lo <= rho <= hi` from
/// (cx, cy), in raster order, into `sc.xs`, `sc.ys` (offsets from (cx, cy)),
/// `sc.vs` (levels) and `sc.oct` (octants of the offsets), unpadded.
fn gather(
    frame: &GrayFrame,
    cx: f64,
    cy: f64,
    lo: f64,
    hi: f64,
    neigh: &[(f64, f64, f64)],
    sc: &mut Scratch,
) {
    // compiled with AVX2 where the CPU has it (the same arithmetic)
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        #[target_feature(enable = "avx2")]
        #[allow(clippy::too_many_arguments)]
        unsafe fn avx2(
            frame: &GrayFrame,
            cx: f64,
            cy: f64,
            lo: f64,
            hi: f64,
            neigh: &[(f64, f64, f64)],
            sc: &mut Scratch,
        ) {
            gather_body(frame, cx, cy, lo, hi, neigh, sc)
        }
        // SAFETY: the CPU has AVX2
        return unsafe { avx2(frame, cx, cy, lo, hi, neigh, sc) };
    }
    gather_body(frame, cx, cy, lo, hi, neigh, sc)
}

/// [`gather`], compiled with and without AVX2: [`gather_typed`] for the
/// frame's pixel type.
#[inline(always)]
fn gather_body(
    frame: &GrayFrame,
    cx: f64,
    cy: f64,
    lo: f64,
    hi: f64,
    neigh: &[(f64, f64, f64)],
    sc: &mut Scratch,
) {
    match &frame.pixels {
        Pixels::U8(p) => gather_typed(p, frame, cx, cy, lo, hi, neigh, sc),
        Pixels::U16(p) => gather_typed(p, frame, cx, cy, lo, hi, neigh, sc),
    }
}

/// [`gather`] for one pixel type. Each row's pixels are the columns of at
/// most two spans (the annulus), less the intervals its neighbours' masks
/// cover there ([`mask_span`]); the remaining runs are copied whole, their
/// octants from the row's boundaries ([`RowOctants`]). Every end and
/// boundary is found exactly, with the reference's own comparisons, from a
/// square-root first guess that is nearly always right (two tests an end).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn gather_typed<T: Copy + Into<f32>>(
    pix: &[T],
    frame: &GrayFrame,
    cx: f64,
    cy: f64,
    lo: f64,
    hi: f64,
    neigh: &[(f64, f64, f64)],
    sc: &mut Scratch,
) {
    sc.xs.clear();
    sc.ys.clear();
    sc.vs.clear();
    sc.oct.clear();
    // beyond these the square misses any frame (or the reference would test
    // 2^80 pixels); NaN gathers nothing, as in the reference. Within them the
    // first guesses below are in range for an unchecked conversion
    const BIG: f64 = (1u64 << 40) as f64;
    if !(cx.abs() < BIG && cy.abs() < BIG && hi.abs() < BIG && !lo.is_nan()) {
        return;
    }
    // a first guess: x rounded toward zero (x in range, see above)
    // SAFETY: |x| < 2^42, so x is finite and x as i64 is exact
    let guess = |x: f64| unsafe { x.to_int_unchecked::<i64>() };
    let (w, h) = (frame.width as i64, frame.height as i64);
    let k = hi.ceil() as i64 + 1;
    let (c0, r0) = (cx.round() as i64, cy.round() as i64);
    let (lo2, hi2) = (lo.max(0.0).powi(2), hi * hi);
    // neighbours whose mask disc reaches the search square
    sc.neigh.clear();
    let (bx0, bx1) = ((c0 - k) as f64, (c0 + k) as f64);
    let (by0, by1) = ((r0 - k) as f64, (r0 + k) as f64);
    for &(nx, ny, nr) in neigh {
        let qx = nx.clamp(bx0, bx1);
        let qy = ny.clamp(by0, by1);
        // (the mask's radius is |nr + 1|, as in the reference's test)
        let reach = (nr + 1.0).abs() + 1.0;
        if (qx - nx).powi(2) + (qy - ny).powi(2) <= reach * reach {
            sc.neigh.push((nx, ny, nr));
        }
    }
    let (cmin, cmax) = ((c0 - k).max(0), (c0 + k).min(w - 1));
    let (rmin, rmax) = ((r0 - k).max(0), (r0 + k).min(h - 1));
    // room for every pixel of the square, and for put_run's groups
    let room = ((cmax - cmin + 1).max(0) * (rmax - rmin + 1).max(0)) as usize + LANES;
    sc.xs.reserve(room);
    sc.ys.reserve(room);
    sc.vs.reserve(room);
    sc.oct.reserve(room);
    // the first column with c - cx >= 0 (octant's dx < 0 test): c0 or c0 + 1
    let z = c0 + (c0 as f64 - cx < 0.0) as i64;
    let Scratch {
        xs,
        ys,
        vs,
        oct,
        neigh,
        row_masks,
        ..
    } = sc;
    let mut room = Room {
        xs: xs.spare_capacity_mut(),
        ys: ys.spare_capacity_mut(),
        vs: vs.spare_capacity_mut(),
        oct: oct.spare_capacity_mut(),
        n: 0,
    };
    // the integer column nearest cx has the smallest d2 of each row
    let cm = c0;
    for rr in rmin..=rmax {
        let dy = rr as f64 - cy;
        // the reference's test, d2 = dx^2 + dy^2 with lo2 <= d2 <= hi2, is
        // monotone in |dx|: the row's pixels are the columns of [a, b] less
        // the hole [ha, hb] (of the columns with d2 < lo2)
        let d2 = |c: i64| {
            let dx = c as f64 - cx;
            dx * dx + dy * dy
        };
        let dm = d2(cm);
        if dm > hi2 {
            continue;
        }
        // first guesses: the first column past cx - s, the last up to cx + s
        // (rounding toward zero is floor for the positive columns)
        let s = (hi2 - dy * dy).max(0.0).sqrt();
        let inside = |c: i64| d2(c) <= hi2;
        let a = first_in(guess(cx - s) + 1, cm, cmin, inside);
        let b = last_in(guess(cx + s), cm, cmax, inside);
        if a > b {
            continue;
        }
        // the hole within [a, b]: an interval around cm, or empty
        let (ha, hb) = if dm < lo2 {
            let t = (lo2 - dy * dy).max(0.0).sqrt();
            let hole = |c: i64| d2(c) < lo2;
            (
                first_in(guess(cx - t) + 1, cm, a, hole),
                last_in(guess(cx + t), cm, b, hole),
            )
        } else {
            (1, 0)
        };
        let spans = if ha <= hb {
            [(a, ha - 1), (hb + 1, b)]
        } else {
            [(a, b), (1, 0)]
        };
        let o = RowOctants::new(cx, c0, z, dy, a, b, cmin, cmax, guess);
        let i0 = rr as usize * w as usize;
        // the masks' column intervals on this row, if any neighbour reaches it
        let y = rr as f64;
        let mut near = false;
        if !neigh.is_empty() {
            row_masks.clear();
            for &n in neigh.iter() {
                if (y - n.1).abs() < (n.2 + 1.0).abs() {
                    near = true;
                    row_masks.extend(mask_span(y, n, a, b));
                }
            }
        }
        if !near {
            for (s0, s1) in spans {
                if s0 <= s1 {
                    let i = i0 + s0 as usize;
                    put_run(pix, i, s0, s1, cx, dy, false, o, &mut room);
                }
            }
            continue;
        }
        // by their first column
        row_masks.sort_unstable();
        for (s0, s1) in spans {
            if s0 > s1 {
                continue;
            }
            // the span less the masks: the runs between them
            let mut c = s0;
            for &(ma, mb) in row_masks.iter() {
                if ma > s1 {
                    break;
                }
                if mb < c {
                    continue;
                }
                if ma > c {
                    let i = i0 + c as usize;
                    put_run(pix, i, c, ma - 1, cx, dy, true, o, &mut room);
                }
                c = mb + 1;
            }
            if c <= s1 {
                put_run(pix, i0 + c as usize, c, s1, cx, dy, true, o, &mut room);
            }
        }
    }
    let n = room.n;
    // SAFETY: put_run wrote the first n slots of each vector's spare room
    unsafe {
        xs.set_len(n);
        ys.set_len(n);
        vs.set_len(n);
        oct.set_len(n);
    }
}

/// The current disc model, in the frame of the gathered offsets.
#[derive(Debug, Clone, Copy)]
struct Model {
    /// Centre minus the gathering point (px).
    ox: f32,
    oy: f32,
    r: f32,
    /// Half-width of the fitted band around the rim (px).
    band: f32,
    inv_wr: f32,
    bg: f32,
    amp: f32,
}

/// One pixel's terms: (in band 0/1, e, ramp 0/1, residual, unit normal x,
/// unit normal y, u). Branch-free so that eight pixels go in one vector.
#[cfg(test)]
fn pixel(m: &Model, x: f32, y: f32, v: f32) -> (f32, f32, f32, f32, f32, f32, f32) {
    let (inb, e, ramp, rv, nx, ny, u, _) = pixel_at::<false>(m, x, y, v, 0.0, 0.0);
    (inb, e, ramp, rv, nx, ny, u)
}

/// [`pixel`]'s terms and the distance rho from the centre; with `STORED`,
/// from the distance `rho_s` and residual `rv_s` that [`residuals_body`]
/// found for this model (the same values, not computed again).
#[inline(always)]
fn pixel_at<const STORED: bool>(
    m: &Model,
    x: f32,
    y: f32,
    v: f32,
    rho_s: f32,
    rv_s: f32,
) -> (f32, f32, f32, f32, f32, f32, f32, f32) {
    let dx = x - m.ox;
    let dy = y - m.oy;
    let rho = if STORED {
        rho_s
    } else {
        (dx * dx + dy * dy).sqrt()
    };
    let inb = ((rho - m.r).abs() <= m.band && rho > 1e-6) as u32 as f32;
    let u = (m.r - rho) * m.inv_wr;
    // the reference's e: 0 for u <= -1/2, 1 for u >= 1/2, u + 1/2 between
    let e = (u + 0.5).clamp(0.0, 1.0);
    let ramp = (u > -0.5 && u < 0.5) as u32 as f32;
    let rv = if STORED { rv_s } else { v - (m.bg + m.amp * e) };
    let inv_rho = 1.0 / rho.max(1e-6);
    (inb, e, ramp, rv, dx * inv_rho, dy * inv_rho, u, rho)
}

/// The pixels a pass of the fit reads: offsets, levels, and (for the
/// normal equations after [`residuals_body`]) the distances and residuals it
/// found.
#[derive(Clone, Copy)]
struct Px<'a> {
    xs: &'a [f32],
    ys: &'a [f32],
    vs: &'a [f32],
    rho: &'a [f32],
    rv: &'a [f32],
}

/// |residual| bit patterns of the band pixels into `keys` (+inf for the
/// others, which sort last); returns the number of band pixels.
#[inline(always)]
fn residuals_body(
    xs: &[f32],
    ys: &[f32],
    vs: &[f32],
    m: &Model,
    keys: &mut [u32],
    rho_out: &mut [f32],
    rv_out: &mut [f32],
) -> usize {
    let mut cnt = [0.0f32; LANES];
    for (((((x, y), v), k), ro), rvo) in xs
        .chunks_exact(LANES)
        .zip(ys.chunks_exact(LANES))
        .zip(vs.chunks_exact(LANES))
        .zip(keys.chunks_exact_mut(LANES))
        .zip(rho_out.chunks_exact_mut(LANES))
        .zip(rv_out.chunks_exact_mut(LANES))
    {
        for l in 0..LANES {
            let (inb, _, _, rv, _, _, _, rho) = pixel_at::<false>(m, x[l], y[l], v[l], 0.0, 0.0);
            k[l] = if inb > 0.0 {
                rv.abs().to_bits()
            } else {
                f32::INFINITY.to_bits()
            };
            ro[l] = rho;
            rvo[l] = rv;
            // exact: counts stay far below 2^24
            cnt[l] += inb;
        }
    }
    cnt.iter().sum::<f32>() as usize
}

/// Normal equations of the Huber-weighted Gauss-Newton step over a ramp
/// prefix, per lane, as the few sums they are made of ([`assemble`] forms
/// the entries). Jacobian row of a pixel: `[g nx, g ny, g, 1, e, -g u]`
/// with g = amp / w on the ramp and 0 on the flat parts; on the ramp
/// e = u + 1/2, so every entry of a ramp pixel is a multiple of one of the
/// products of `[nx, ny, 1, u]` with each other and with the residual. So
/// the sums are, with the ramp pixels' Huber weights wr: wr times nx^2,
/// nx ny, nx, nx u, ny^2, ny, ny u, 1, u, u^2 (0..10), wr rv times nx, ny,
/// 1, u (10..14); with the weights wf of the prefix's flat pixels: wf, wf e,
/// wf rv, wf e rv (14..18, as in [`flat_body`]); and the band pixel count
/// (18), padded with 5 zero accumulators to whole groups of 8. (19 sums
/// instead of the 28 entries: fewer products, and accumulators that nearly
/// fit the registers.)
#[inline(always)]
fn normal_body<const STORED: bool>(p: Px, m: &Model, kh: f32) -> [[f32; LANES]; 24] {
    let mut acc = [[0.0f32; LANES]; 24];
    for ((((x, y), v), ro), rs) in
        p.xs.chunks_exact(LANES)
            .zip(p.ys.chunks_exact(LANES))
            .zip(p.vs.chunks_exact(LANES))
            .zip(p.rho.chunks_exact(LANES))
            .zip(p.rv.chunks_exact(LANES))
    {
        for l in 0..LANES {
            let (inb, e, ramp, rv, nx, ny, u, _) =
                pixel_at::<STORED>(m, x[l], y[l], v[l], ro[l], rs[l]);
            // Huber weight: 1 within kh, kh/|r| beyond (kh/0 = inf -> 1)
            let wt = (kh / rv.abs()).min(1.0) * inb;
            let wr = wt * ramp;
            let wf = wt - wr;
            let (a, b, c) = (wr * nx, wr * ny, wr * u);
            acc[0][l] += a * nx;
            acc[1][l] += a * ny;
            acc[2][l] += a;
            acc[3][l] += a * u;
            acc[4][l] += b * ny;
            acc[5][l] += b;
            acc[6][l] += b * u;
            acc[7][l] += wr;
            acc[8][l] += c;
            acc[9][l] += c * u;
            let wrv = wr * rv;
            acc[10][l] += wrv * nx;
            acc[11][l] += wrv * ny;
            acc[12][l] += wrv;
            acc[13][l] += wrv * u;
            for (k, t) in flat_terms(wf, e, rv, inb).into_iter().enumerate() {
                acc[14 + k][l] += t;
            }
        }
    }
    acc
}

/// [`normal_body`] for pixels off the ramp (flat or out of band), whose
/// Jacobian row is `[0, 0, 0, 1, e, 0]` with e = 0 or 1: only the entries
/// (3,3), (3,4), (4,4) of J^T W J, entries 3 and 4 of J^T W r and the band
/// count are not 0. Returns, per lane, the sums of wt, wt e (= wt e^2),
/// wt rv, wt e rv and the band count (padded with 3 zero accumulators).
#[inline(always)]
fn flat_body<const STORED: bool>(p: Px, m: &Model, kh: f32) -> [[f32; LANES]; 8] {
    let mut acc = [[0.0f32; LANES]; 8];
    for ((((x, y), v), ro), rs) in
        p.xs.chunks_exact(LANES)
            .zip(p.ys.chunks_exact(LANES))
            .zip(p.vs.chunks_exact(LANES))
            .zip(p.rho.chunks_exact(LANES))
            .zip(p.rv.chunks_exact(LANES))
    {
        for l in 0..LANES {
            let (inb, e, _, rv, _, _, _, _) = pixel_at::<STORED>(m, x[l], y[l], v[l], ro[l], rs[l]);
            let wt = (kh / rv.abs()).min(1.0) * inb;
            for (k, t) in flat_terms(wt, e, rv, inb).into_iter().enumerate() {
                acc[k][l] += t;
            }
        }
    }
    acc
}

/// A flat pixel's terms of the normal equations, for its Huber weight `w`,
/// level fraction `e` (0 or 1), residual `rv` and band flag `inb`: w, w e,
/// w rv, w e rv and `inb` (the sums of [`flat_body`], and those of the flat
/// pixels of a ramp prefix in [`normal_body`]).
#[inline(always)]
fn flat_terms(w: f32, e: f32, rv: f32, inb: f32) -> [f32; 5] {
    let we = w * e;
    [w, we, w * rv, we * rv, inb]
}

/// Each accumulator's sum over its lanes, pairwise:
/// ((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7)), the order of
/// [`lane_sums_avx2`], so that both give the same bits.
#[inline(always)]
fn lane_sums<const N: usize>(acc: &[[f32; LANES]; N]) -> [f32; N] {
    acc.map(|a| ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7])))
}

/// [`lane_sums`] with AVX2 horizontal adds, eight accumulators at a time
/// (`N` a multiple of 8).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn lane_sums_avx2<const N: usize>(acc: &[[f32; LANES]; N]) -> [f32; N] {
    use std::arch::x86_64::{
        _mm256_add_ps, _mm256_hadd_ps, _mm256_loadu_ps, _mm256_permute2f128_ps, _mm256_storeu_ps,
    };
    const { assert!(N.is_multiple_of(8)) };
    let mut out = [0.0f32; N];
    for (g, o) in acc.chunks_exact(8).zip(out.chunks_exact_mut(8)) {
        // SAFETY: each row is 8 contiguous f32, and o holds 8 f32
        unsafe {
            let v: [_; 8] = std::array::from_fn(|k| _mm256_loadu_ps(g[k].as_ptr()));
            // per 128-bit half: (a0 + a1, a2 + a3, b0 + b1, b2 + b3)
            let h01 = _mm256_hadd_ps(v[0], v[1]);
            let h23 = _mm256_hadd_ps(v[2], v[3]);
            let h45 = _mm256_hadd_ps(v[4], v[5]);
            let h67 = _mm256_hadd_ps(v[6], v[7]);
            // rows 0-3 (and 4-7): (l0 + l1) + (l2 + l3) in the low half,
            // (l4 + l5) + (l6 + l7) in the high half
            let q0 = _mm256_hadd_ps(h01, h23);
            let q1 = _mm256_hadd_ps(h45, h67);
            let lo = _mm256_permute2f128_ps::<0x20>(q0, q1);
            let hi = _mm256_permute2f128_ps::<0x31>(q0, q1);
            _mm256_storeu_ps(o.as_mut_ptr(), _mm256_add_ps(lo, hi));
        }
    }
    out
}

/// The 28 sums of the normal equations (the 21 upper entries of J^T W J
/// row by row, in the parameters (cx, cy, r, B, A, w), then J^T W r, then
/// the band pixel count) from the lane sums of a ramp prefix (`s`, of
/// [`normal_body`]) and of the flat pixels after it (`f`, of
/// [`flat_body`]), for the ramp's slope `ga` = amp / w.
#[inline(always)]
fn assemble(s: &[f32; 24], f: &[f32; 8], ga: f32) -> [f64; 28] {
    let s: [f64; 24] = s.map(f64::from);
    let f: [f64; 8] = f.map(f64::from);
    let (g, g2) = (ga as f64, ga as f64 * ga as f64);
    let (nxx, nxy, nx, nxu, nyy, ny, nyu, one, u, uu) =
        (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9]);
    let (rnx, rny, r1, ru) = (s[10], s[11], s[12], s[13]);
    // flat pixels of the prefix and after it: e is 0 or 1, so e^2 = e
    let (f1, fe, frv, ferv) = (s[14] + f[0], s[15] + f[1], s[16] + f[2], s[17] + f[3]);
    // ramp sums of e times nx, ny, 1, u (e = u + 1/2)
    let (enx, eny, e1, eu) = (nxu + 0.5 * nx, nyu + 0.5 * ny, u + 0.5 * one, uu + 0.5 * u);
    [
        g2 * nxx,
        g2 * nxy,
        g2 * nx,
        g * nx,
        g * enx,
        -g2 * nxu,
        g2 * nyy,
        g2 * ny,
        g * ny,
        g * eny,
        -g2 * nyu,
        g2 * one,
        g * one,
        g * e1,
        -g2 * u,
        one + f1,
        e1 + fe,
        -g * u,
        eu + 0.5 * e1 + fe,
        -g * eu,
        g2 * uu,
        g * rnx,
        g * rny,
        g * r1,
        r1 + frv,
        ru + 0.5 * r1 + ferv,
        -g * ru,
        s[18] + f[4],
    ]
}

/// One octant's part of a pass of the fit: the octant, its first pixel,
/// the lengths of its ramp prefix and of all its pixels (multiples of
/// [`LANES`]; the ramp prefix holds every ramp pixel), and its model.
#[derive(Debug, Clone, Copy)]
struct Job {
    o: usize,
    at: usize,
    n_ramp: usize,
    n: usize,
    m: Model,
}

/// [`residuals_body`] over each job's pixels, their keys at the start of
/// `sc.keys` (one job's after another; the jobs' total length of them),
/// their distances and residuals kept (at the pixels' places) for the
/// normal equations; returns the number of band pixels and of keys.
fn residual_pass(sc: &mut Scratch, jobs: &[Job], avx2: bool) -> (usize, usize) {
    let total = jobs.iter().map(|j| j.n).sum();
    // (only grown: every key of the pass is written)
    if sc.keys.len() < total {
        sc.keys.resize(total, 0);
    }
    let len = sc.xs.len();
    sc.rho.resize(len, 0.0);
    sc.rv.resize(len, 0.0);
    // (each job's pixels in a function of its own: its loop vectorises
    // where the slices are the function's arguments)
    let (mut k0, mut count) = (0, 0);
    for j in jobs {
        let r = j.at..j.at + j.n;
        let (xs, ys, vs) = (&sc.xs[r.clone()], &sc.ys[r.clone()], &sc.vs[r.clone()]);
        let keys = &mut sc.keys[k0..k0 + j.n];
        k0 += j.n;
        let (rho, rv) = (&mut sc.rho[r.clone()], &mut sc.rv[r]);
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: the CPU has AVX2 (checked by the caller via has_avx2)
            count += unsafe { residuals_avx2(xs, ys, vs, &j.m, keys, rho, rv) };
            continue;
        }
        let _ = avx2;
        count += residuals_body(xs, ys, vs, &j.m, keys, rho, rv);
    }
    (count, total)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn residuals_avx2(
    xs: &[f32],
    ys: &[f32],
    vs: &[f32],
    m: &Model,
    keys: &mut [u32],
    rho_out: &mut [f32],
    rv_out: &mut [f32],
) -> usize {
    residuals_body(xs, ys, vs, m, keys, rho_out, rv_out)
}

/// The normal equations of each job's pixels, into `sums[job.o]`:
/// [`normal_body`] over its ramp prefix, [`flat_body`] over the rest. With
/// `stored`, from the distances and residuals that [`residual_pass`] just
/// found for the same jobs (the same sums, with less work).
fn normal_pass(
    sc: &Scratch,
    jobs: &[Job],
    kh: f32,
    avx2: bool,
    stored: bool,
    sums: &mut [[f64; 28]; OCTANTS],
) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        #[target_feature(enable = "avx2")]
        unsafe fn with_avx2<const STORED: bool>(
            sc: &Scratch,
            jobs: &[Job],
            kh: f32,
            sums: &mut [[f64; 28]; OCTANTS],
        ) {
            normal_pass_body::<STORED>(sc, jobs, kh, sums, |s, f, ga| {
                // SAFETY: this function runs only where the CPU has AVX2
                unsafe { assemble(&lane_sums_avx2(s), &lane_sums_avx2(f), ga) }
            })
        }
        // SAFETY: the CPU has AVX2 (checked by the caller via has_avx2)
        unsafe {
            if stored {
                with_avx2::<true>(sc, jobs, kh, sums)
            } else {
                with_avx2::<false>(sc, jobs, kh, sums)
            }
        }
        return;
    }
    let _ = avx2;
    let plain = |s: &[[f32; LANES]; 24], f: &[[f32; LANES]; 8], ga: f32| {
        assemble(&lane_sums(s), &lane_sums(f), ga)
    };
    if stored {
        normal_pass_body::<true>(sc, jobs, kh, sums, plain)
    } else {
        normal_pass_body::<false>(sc, jobs, kh, sums, plain)
    }
}

/// [`normal_pass`]'s loop, its lane sums taken by `sum` (from the ramp's
/// accumulators and the flat part's).
#[inline(always)]
fn normal_pass_body<const STORED: bool>(
    sc: &Scratch,
    jobs: &[Job],
    kh: f32,
    sums: &mut [[f64; 28]; OCTANTS],
    sum: impl Fn(&[[f32; LANES]; 24], &[[f32; LANES]; 8], f32) -> [f64; 28],
) {
    for j in jobs {
        let (ramp, flat) = job_pixels::<STORED>(sc, j);
        let s = normal_body::<STORED>(ramp, &j.m, kh);
        let f = flat_body::<STORED>(flat, &j.m, kh);
        sums[j.o] = sum(&s, &f, j.m.amp * j.m.inv_wr);
    }
}

/// A job's ramp prefix and the rest of its pixels (without `STORED`, the
/// distances and residuals are not read: the offsets stand in for them).
#[inline(always)]
fn job_pixels<'a, const STORED: bool>(sc: &'a Scratch, j: &Job) -> (Px<'a>, Px<'a>) {
    let n_ramp = j.n_ramp.min(j.n);
    let r = j.at..j.at + j.n;
    let (xs, ys, vs) = (&sc.xs[r.clone()], &sc.ys[r.clone()], &sc.vs[r.clone()]);
    let (rho, rv) = if STORED {
        (&sc.rho[r.clone()], &sc.rv[r])
    } else {
        (xs, xs)
    };
    let split = |v: &'a [f32]| v.split_at(n_ramp);
    let ((x0, x1), (y0, y1), (v0, v1)) = (split(xs), split(ys), split(vs));
    let ((p0, p1), (q0, q1)) = (split(rho), split(rv));
    (
        Px {
            xs: x0,
            ys: y0,
            vs: v0,
            rho: p0,
            rv: q0,
        },
        Px {
            xs: x1,
            ys: y1,
            vs: v1,
            rho: p1,
            rv: q1,
        },
    )
}

/// Index in the 28-entry layout of [`normal_body`] of the (a, b) entry of
/// J^T W J, a <= b (parameters cx, cy, r, B, A, w).
const fn upper(a: usize, b: usize) -> usize {
    // rows 0..a hold 6, 5, ... entries
    a * 6 - a * (a.saturating_sub(1)) / 2 + (b - a)
}

/// One octant's normal equations in the parameters of the octant model
/// (cx, cy, r, w, L, B, b_o), from those in (cx, cy, r, B', A, w) of
/// [`normal_body`], where B' = B + b_o and A = L - B - b_o: the new Jacobian
/// columns are the old ones for cx, cy, r, w, the A column for L, and the B'
/// column less the A column for both B and b_o. Returns (J^T W J, J^T W r).
fn octant_system(s: &[f64; 28]) -> ([[f64; 7]; 7], [f64; 7]) {
    let mut n = [[0.0f64; 6]; 6];
    for a in 0..6 {
        for b in a..6 {
            n[a][b] = s[upper(a, b)];
            n[b][a] = n[a][b];
        }
    }
    // new parameter k as old index (cx, cy, r, w, L); B and b_o are both the
    // B' column less the A column
    const OLD: [usize; 5] = [0, 1, 2, 5, 4];
    let mut out = [[0.0f64; 7]; 7];
    let mut rhs = [0.0f64; 7];
    for (a, &i) in OLD.iter().enumerate() {
        for (b, &j) in OLD.iter().enumerate() {
            out[a][b] = n[i][j];
        }
        let q = n[i][3] - n[i][4];
        out[a][5] = q;
        out[a][6] = q;
        out[5][a] = q;
        out[6][a] = q;
        rhs[a] = s[21 + i];
    }
    let qq = n[3][3] - 2.0 * n[3][4] + n[4][4];
    for row in &mut out[5..7] {
        row[5] = qq;
        row[6] = qq;
    }
    rhs[5] = s[24] - s[25];
    rhs[6] = rhs[5];
    (out, rhs)
}

/// The reference's `refine_disc`, in single precision (see the module docs):
/// the octants' normal equations summed per octant, and their backgrounds
/// eliminated (a Schur complement) before the shared parameters are solved.
/// Compiled with AVX2 where the CPU has it (for the loops the compiler
/// vectorises; no fused multiply-adds, so the same arithmetic either way).
fn refine_disc(
    frame: &GrayFrame,
    d: &Detection,
    neigh: &[(f64, f64, f64)],
    opts: &HoughOptions,
    sc: &mut Scratch,
    warm: Option<&FitLevels>,
) -> Option<(Detection, FitLevels)> {
    #[cfg(target_arch = "x86_64")]
    if has_avx2() {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2(
            frame: &GrayFrame,
            d: &Detection,
            neigh: &[(f64, f64, f64)],
            opts: &HoughOptions,
            sc: &mut Scratch,
            warm: Option<&FitLevels>,
        ) -> Option<(Detection, FitLevels)> {
            refine_disc_body(frame, d, neigh, opts, sc, warm)
        }
        // SAFETY: the CPU has AVX2
        return unsafe { avx2(frame, d, neigh, opts, sc, warm) };
    }
    refine_disc_body(frame, d, neigh, opts, sc, warm)
}

/// [`refine_disc`], compiled with and without AVX2.
#[inline(always)]
fn refine_disc_body(
    frame: &GrayFrame,
    d: &Detection,
    neigh: &[(f64, f64, f64)],
    opts: &HoughOptions,
    sc: &mut Scratch,
    warm: Option<&FitLevels>,
) -> Option<(Detection, FitLevels)> {
    let avx2 = has_avx2();
    let (mut cx, mut cy, mut r) = (d.x_px, d.y_px, d.r_px);
    let sign = if d.polarity == Polarity::Dark {
        -1.0
    } else {
        1.0
    };
    let mut wr = 1.0f64;
    let mut scale = f64::INFINITY;
    sc.u8_levels = matches!(frame.pixels, Pixels::U8(_));
    // the reference's gathering: the band with this margin, again once the
    // centre and radius have moved by more than the margin less a quarter
    // pixel (a band widened by a blurred edge stays cut at the annulus)
    let margin = 2.0;
    let half = 1.5 + wr + margin;
    debug_assert_eq!(half, FIRST_HALF_PX);
    // the first one around the gathering point (the start, rounded): its
    // shape from the cache where the frame does not clip it, else gathered
    // and sorted without masks, then the masked pixels dropped, as from a
    // shape (the same pixels in the same order either way, so the result
    // does not depend on what the cache holds)
    let (gx, gy, gr) = gathering_point(cx, cy, r);
    if !sc.gather_shaped(frame, (gx, gy, gr)) {
        gather(frame, gx, gy, gr - half, gr + half, &[], sc);
        sc.sort_by_ring(gr);
    }
    if !neigh.is_empty() {
        sc.drop_masked(gx, gy, gr + half, neigh);
    }
    // initial levels: medians outside and inside the rim, or those a refit
    // starts from (the first gathering is that of an edge width of 1 px
    // either way)
    let (mut bg, mut level, mut dev) = match warm {
        Some(w) => {
            wr = w.wr;
            (w.bg, w.level, w.dev)
        }
        None => sc.start_levels(gr)?,
    };
    let mut at = (gx, gy, gr);
    if (level - bg) * sign <= 0.0 {
        return None;
    }
    let contrast = |level: f64, bg: f64, dev: f64| (level - bg - dev) * sign;
    let mut active = [false; OCTANTS];
    for o in 0..OCTANTS {
        active[o] = contrast(level, bg, dev[o]) > 0.0;
    }
    let n_active = |a: &[bool; OCTANTS]| a.iter().filter(|&&v| v).count();
    if n_active(&active) < MIN_OCTANTS {
        return None;
    }
    // the octants' weighted pixel counts and residuals inside and outside
    // the rim, of the last iteration
    let mut osums = [OctantSums::default(); OCTANTS];
    // the last step of the centre
    let mut last = (0.0f64, 0.0f64);
    let mut last_step = f64::INFINITY;
    for iter in 0..15 {
        let band = 1.5 + wr;
        let (g0, g1, g2) = at;
        if ((cx - g0).powi(2) + (cy - g1).powi(2)).sqrt() + (r - g2).abs() > margin - 0.25 {
            gather(
                frame,
                cx,
                cy,
                r - band - margin,
                r + band + margin,
                neigh,
                sc,
            );
            sc.sort_by_ring(r);
            at = (cx, cy, r);
        }
        let (g0, g1, g2) = at;
        // a pixel at ring distance t = |rho - r| from the gathered circle is
        // at least t - |centre shift| - |radius change| from the current one:
        // the pixels (sorted by t) beyond band + shift + change carry weight
        // 0 and are skipped (a small allowance covers f32 rounding)
        let moved = ((cx - g0).powi(2) + (cy - g1).powi(2)).sqrt() + (r - g2).abs() + 0.01;
        let model = |o: usize| Model {
            ox: (cx - g0) as f32,
            oy: (cy - g1) as f32,
            r: r as f32,
            band: band as f32,
            inv_wr: (1.0 / wr) as f32,
            bg: (bg + dev[o]) as f32,
            amp: (level - bg - dev[o]) as f32,
        };
        // the active octants' pixels: those within band + moved, and the
        // prefix that holds every ramp pixel (|rho - r| < w/2) likewise
        let mut jobs = [Job {
            o: 0,
            at: 0,
            n_ramp: 0,
            n: 0,
            m: model(0),
        }; OCTANTS];
        let mut n_jobs = 0;
        for o in (0..OCTANTS).filter(|&o| active[o]) {
            jobs[n_jobs] = Job {
                o,
                at: sc.seg[o],
                n_ramp: sc.prefix_within(o, 0.5 * wr + moved),
                n: sc.prefix_within(o, band + moved),
                m: model(o),
            };
            n_jobs += 1;
        }
        if iter < SCALE_ITERS {
            // Huber scale (robust residual sigma), settled after the first
            // iterations: the value of rank count/2 of |residual|
            let (count, total) = residual_pass(sc, &jobs[..n_jobs], avx2);
            if count < 12 {
                return None;
            }
            let med = rank_value(&mut sc.keys[..total], count / 2);
            scale = (1.4826 * med).max(1e-6 * frame.max_level());
        }
        let kh = (2.0 * scale) as f32;
        let mut sums = [[0.0f64; 28]; OCTANTS];
        // (the residual pass of this iteration, if any, found the distances
        // and residuals of the same pixels and model)
        let stored = iter < SCALE_ITERS;
        normal_pass(sc, &jobs[..n_jobs], kh, avx2, stored, &mut sums);
        let count: f64 = jobs[..n_jobs].iter().map(|j| sums[j.o][27]).sum();
        if count < 12.0 {
            return None;
        }
        // the shared block (cx, cy, r, w, L, B) and each octant's b_o
        let mut a6 = [[0.0f64; 6]; 6];
        let mut b6 = [0.0f64; 6];
        let mut loc: [Option<([f64; 6], f64, f64)>; OCTANTS] = [None; OCTANTS];
        osums = [OctantSums::default(); OCTANTS];
        for o in (0..OCTANTS).filter(|&o| active[o]) {
            let (n, rhs) = octant_system(&sums[o]);
            osums[o] = OctantSums {
                n_in: n[4][4],
                n_out: n[5][5],
                res_in: rhs[4],
                res_out: rhs[5],
            };
            for a in 0..6 {
                b6[a] += rhs[a];
                for b in 0..6 {
                    a6[a][b] += n[a][b];
                }
            }
            // the prior OCTANT_PRIOR_PX b_o^2
            let dd = (n[6][6] + OCTANT_PRIOR_PX) * (1.0 + 1e-6) + 1e-12;
            let c = [n[0][6], n[1][6], n[2][6], n[3][6], n[4][6], n[5][6]];
            loc[o] = Some((c, dd, rhs[6] - OCTANT_PRIOR_PX * dev[o]));
        }
        for (a, row) in a6.iter_mut().enumerate() {
            row[a] *= 1.0 + 1e-6;
            row[a] += 1e-12;
        }
        // eliminate the deviations: S = A - sum c c^T / d, b - sum c rhs / d
        // (the upper triangle, then mirrored)
        for (c, dd, rb) in loc.iter().flatten() {
            let cd = c.map(|v| v / dd);
            for a in 0..6 {
                b6[a] -= cd[a] * rb;
                for b in a..6 {
                    a6[a][b] -= cd[a] * c[b];
                }
            }
        }
        #[allow(clippy::needless_range_loop)] // the lower triangle
        for a in 1..6 {
            for b in 0..a {
                a6[a][b] = a6[b][a];
            }
        }
        let ds = nalgebra::Matrix6::from_fn(|i, j| a6[i][j])
            .cholesky()?
            .solve(&nalgebra::Vector6::from_column_slice(&b6));
        if ds.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let mut ddev = [0.0f64; OCTANTS];
        for (o, l) in loc.iter().enumerate() {
            if let Some((c, dd, rb)) = l {
                let cd: f64 = (0..6).map(|a| c[a] * ds[a]).sum();
                ddev[o] = (rb - cd) / dd;
            }
        }
        // limit the step so one iteration cannot jump off the disc
        let step = (ds[0] * ds[0] + ds[1] * ds[1]).sqrt().max(ds[2].abs());
        let lim = 0.25 * r.max(4.0);
        // and halve a step that turns the centre back (the reference's)
        let back = iter >= 2 && ds[0] * last.0 + ds[1] * last.1 < 0.0;
        let f = if step > lim { lim / step } else { 1.0 } * if back { 0.5 } else { 1.0 };
        last = (f * ds[0], f * ds[1]);
        let prev_step = std::mem::replace(&mut last_step, step);
        cx += f * ds[0];
        cy += f * ds[1];
        r += f * ds[2];
        wr = (wr + f * ds[3]).clamp(0.3, (0.5 * r).max(0.3));
        level += f * ds[4];
        bg += f * ds[5];
        for o in 0..OCTANTS {
            if active[o] {
                dev[o] += f * ddev[o];
                // an edge of the other sign is not this disc's rim
                active[o] = contrast(level, bg, dev[o]) > 0.0;
            }
        }
        if n_active(&active) < MIN_OCTANTS {
            return None;
        }
        if !(cx.is_finite() && cy.is_finite() && r > 0.5) {
            return None;
        }
        if converged(iter, step, prev_step) {
            break;
        }
    }
    // (the reference's test)
    accept_fit(
        d,
        opts,
        (cx, cy, r, wr),
        scale,
        sign,
        (level, bg, dev),
        &active,
        &osums,
    )
}

#[cfg(test)]
mod tests {
    use super::super::hough::{
        coarse_circles, gather_reference, refine_all_reference, start_levels_reference,
    };
    use super::*;
    use crate::render::frames::{render_frame, Disc, FrameOptions, Scene};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn scene(rng: &mut ChaCha8Rng, w: usize, r: f64, n: usize, gap: f64, blur: f64) -> Scene {
        let mut v: Vec<Disc> = Vec::new();
        let mut tries = 0;
        while v.len() < n && tries < 20_000 {
            tries += 1;
            let x = rng.random_range(r + 2.0..w as f64 - r - 3.0);
            let y = rng.random_range(r + 2.0..w as f64 - r - 3.0);
            if v.iter()
                .all(|d| (d.x_px - x).hypot(d.y_px - y) >= 2.0 * r + gap)
            {
                let mut d = Disc::new(x, y, r);
                let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                d.blur_dx_px = blur * a.cos();
                d.blur_dy_px = blur * a.sin();
                v.push(d);
            }
        }
        Scene {
            width: w,
            height: w,
            discs: v,
            outline: None,
        }
    }

    /// The gathered pixels (each row's ends found from square-root guesses,
    /// then the mask tested) are exactly the reference's, which tests every
    /// pixel, and so are their octants and the octants' starting levels, for
    /// random centres, annuli and neighbours (the frame's edges included).
    #[test]
    fn gather_equals_reference() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let s = scene(&mut rng, 96, 10.0, 3, 0.0, 0.0);
        let fo = FrameOptions {
            noise_sigma: 4.0,
            ..Default::default()
        };
        let f = render_frame(&s, &fo, 1).unwrap();
        let mut sc = Scratch::default();
        let mut refp = Vec::new();
        let mut masked_rows = 0;
        for _ in 0..400 {
            let (cx, cy) = (rng.random_range(0.0..96.0), rng.random_range(0.0..96.0));
            let lo = if rng.random_bool(0.3) {
                0.0
            } else {
                rng.random_range(0.0..14.0)
            };
            let hi = lo + rng.random_range(0.5..9.0);
            let neigh: Vec<(f64, f64, f64)> = (0..rng.random_range(0..4))
                .map(|_| {
                    (
                        cx + rng.random_range(-25.0..25.0),
                        cy + rng.random_range(-25.0..25.0),
                        rng.random_range(2.0..15.0),
                    )
                })
                .collect();
            gather(&f, cx, cy, lo, hi, &neigh, &mut sc);
            gather_reference(&f, cx, cy, lo, hi, &neigh, &mut refp);
            assert_eq!(sc.xs.len(), refp.len(), "({cx}, {cy}) {lo}..{hi} {neigh:?}");
            for (k, p) in refp.iter().enumerate() {
                assert!((sc.xs[k] as f64 + cx - p.0).abs() < 1e-4, "{k}");
                assert!((sc.ys[k] as f64 + cy - p.1).abs() < 1e-4, "{k}");
                assert_eq!(sc.vs[k] as f64, p.2, "{k}");
            }
            let oct: Vec<usize> = refp.iter().map(|p| octant(p.0 - cx, p.1 - cy)).collect();
            for (k, &o) in oct.iter().enumerate() {
                assert_eq!(sc.oct[k] as usize, o, "{k}");
            }
            let r = rng.random_range(3.0..12.0);
            sc.sort_by_ring(r);
            assert_eq!(
                sc.start_levels(r),
                start_levels_reference(&refp, &oct, cx, cy, r)
            );
            masked_rows += (!neigh.is_empty() && !refp.is_empty()) as usize;
        }
        assert!(masked_rows > 100, "{masked_rows}");
    }

    /// A coordinate for the gather tests: often a whole or half pixel (ties:
    /// pixels exactly on a ring, on a mask's edge, on an octant boundary),
    /// else random.
    fn coord(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
        let x = rng.random_range(lo..hi);
        match rng.random_range(0..4) {
            0 => x.round(),
            1 => (2.0 * x).round() / 2.0,
            _ => x,
        }
    }

    /// Column-interval masks and run-wise octants give exactly the
    /// reference's pixels (same set, raster order, levels, octants; offsets
    /// to f32 rounding), for 8- and 16-bit frames of random levels, random
    /// centres (whole, half or fractional, in and partly out of the frame),
    /// annuli with and without a hole, and 0 to 6 neighbours at all
    /// distances, often with whole-pixel centres and radii so that mask
    /// edges, ring edges and octant boundaries fall exactly on pixels.
    #[test]
    fn gather_equals_reference_with_ties_and_masks() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (w, h) = (83, 61);
        let mut sc = Scratch::default();
        let mut refp = Vec::new();
        let mut open = Vec::new();
        // cases where the masks removed pixels; pixels on a mask's edge, at
        // dx = 0, at |dx| = |dy|; cases with a hole
        let (mut masked_cases, mut edge_ties, mut dx0, mut diag, mut holes) = (0, 0, 0, 0, 0);
        // pixels on rows a mask reaches
        let mut exact_rows = 0;
        for bits in [8u8, 16] {
            let top = if bits == 8 { 255.0 } else { 65535.0 };
            let levels: Vec<f64> = (0..w * h).map(|_| rng.random_range(0.0..top)).collect();
            let f = GrayFrame::from_f64(w, h, &levels, bits).unwrap();
            for _ in 0..6000 {
                let cx = coord(&mut rng, -6.0, w as f64 + 6.0);
                // the same fraction as cx: |dx| = |dy| on pixels
                let cy = if rng.random_bool(0.2) {
                    cx - cx.floor() + rng.random_range(-6..h as i64 + 6) as f64
                } else {
                    coord(&mut rng, -6.0, h as f64 + 6.0)
                };
                let lo = if rng.random_bool(0.3) {
                    0.0
                } else {
                    coord(&mut rng, 0.0, 16.0)
                };
                let hi = lo + coord(&mut rng, 0.5, 12.0);
                let neigh: Vec<(f64, f64, f64)> = (0..rng.random_range(0..=6))
                    .map(|_| {
                        let nr = coord(&mut rng, 1.0, 15.0);
                        let d = rng.random_range(0.0..hi + nr + 3.0);
                        let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                        let (nx, ny) = (cx + d * a.cos(), cy + d * a.sin());
                        if rng.random_bool(0.5) {
                            (nx.round(), ny.round(), nr.round())
                        } else {
                            (nx, ny, nr)
                        }
                    })
                    .collect();
                gather(&f, cx, cy, lo, hi, &neigh, &mut sc);
                gather_reference(&f, cx, cy, lo, hi, &neigh, &mut refp);
                let case = format!("{bits} bits ({cx}, {cy}) {lo}..{hi} {neigh:?}");
                assert_eq!(sc.xs.len(), refp.len(), "{case}");
                assert_eq!(sc.ys.len(), refp.len(), "{case}");
                assert_eq!(sc.vs.len(), refp.len(), "{case}");
                assert_eq!(sc.oct.len(), refp.len(), "{case}");
                // the first column of the current run of pixels
                let mut s0 = f64::NAN;
                for (k, p) in refp.iter().enumerate() {
                    let (dx, dy) = (p.0 - cx, p.1 - cy);
                    assert!((sc.xs[k] as f64 - dx).abs() < 1e-4, "{case}: {k}");
                    // and bit for bit: (c - cx) as f32 on the rows that a
                    // mask of the neighbours kept reaches, else, run by run,
                    // (s0 - cx) as f32 + (c - s0)
                    if k == 0 || refp[k - 1].1 != p.1 || refp[k - 1].0 != p.0 - 1.0 {
                        s0 = p.0;
                    }
                    let near = sc.neigh.iter().any(|n| (p.1 - n.1).abs() < n.2 + 1.0);
                    let x = if near {
                        dx as f32
                    } else {
                        (s0 - cx) as f32 + (p.0 - s0) as f32
                    };
                    assert_eq!(sc.xs[k].to_bits(), x.to_bits(), "{case}: {k}");
                    exact_rows += near as usize;
                    assert_eq!(sc.ys[k], dy as f32, "{case}: {k}");
                    assert_eq!(sc.vs[k] as f64, p.2, "{case}: {k}");
                    assert_eq!(sc.oct[k] as usize, octant(dx, dy), "{case}: {k}");
                    dx0 += (dx == 0.0) as usize;
                    diag += (dx.abs() == dy.abs()) as usize;
                }
                gather_reference(&f, cx, cy, lo, hi, &[], &mut open);
                masked_cases += (open.len() > refp.len()) as usize;
                holes += (lo > 0.0 && !refp.is_empty()) as usize;
                // unmasked pixels exactly on a mask's edge
                edge_ties += open
                    .iter()
                    .filter(|p| {
                        neigh.iter().any(|&(nx, ny, nr)| {
                            (p.0 - nx).powi(2) + (p.1 - ny).powi(2) == (nr + 1.0).powi(2)
                        })
                    })
                    .count();
                let r = rng.random_range(3.0..12.0);
                let oct: Vec<usize> = refp.iter().map(|p| octant(p.0 - cx, p.1 - cy)).collect();
                sc.sort_by_ring(r);
                assert_eq!(
                    sc.start_levels(r),
                    start_levels_reference(&refp, &oct, cx, cy, r),
                    "{case}"
                );
            }
        }
        assert!(masked_cases > 3000, "{masked_cases}");
        assert!(holes > 3000, "{holes}");
        assert!(edge_ties > 1000, "{edge_ties}");
        assert!(dx0 > 1000, "{dx0}");
        assert!(diag > 1000, "{diag}");
        assert!(exact_rows > 100_000, "{exact_rows}");
    }

    /// The level of rank k of 8-bit levels (by bisection, and bit by bit
    /// with AVX2, from a buffer padded with random levels) is that of
    /// sorting, for every
    /// rank of random lists of 8-bit levels (empty to 600 long, with few
    /// distinct levels and with all of them).
    #[test]
    fn rank_u8_equals_sorting() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let mut checked = 0;
        for case in 0..400 {
            let n = rng.random_range(0..600usize);
            let (lo, hi) = match case % 4 {
                0 => (0u8, 3u8),
                1 => (250, 255),
                2 => (100, 101),
                _ => (0, 255),
            };
            let v: Vec<u8> = (0..n).map(|_| rng.random_range(lo..=hi)).collect();
            let mut sorted = v.clone();
            sorted.sort_unstable();
            let mut padded = v.clone();
            padded.extend((0..32).map(|_| rng.random::<u8>()));
            for (k, &want) in sorted.iter().enumerate() {
                for fast in [false, has_avx2_popcnt()] {
                    assert_eq!(rank_u8_padded(&padded, n, k, fast), want, "{case} {k}");
                }
                checked += 1;
            }
        }
        assert!(checked > 50_000, "{checked}");
    }

    /// The rings' levels compacted with and without AVX2 are those a plain
    /// filter keeps, in order, appended after what the lists held.
    #[test]
    fn compact_rings_equals_filter() {
        let mut rng = ChaCha8Rng::seed_from_u64(15);
        for case in 0..500 {
            let n = rng.random_range(0..100usize);
            let ring: Vec<u8> = (0..n).map(|_| rng.random_range(0..3u8)).collect();
            let vs: Vec<f32> = (0..n).map(|_| rng.random_range(0..256) as f32).collect();
            let (a0, b0) = (rng.random_range(0..20usize), rng.random_range(0..20usize));
            let want = |c: u8| -> Vec<u8> {
                ring.iter()
                    .zip(&vs)
                    .filter(|p| *p.0 == c)
                    .map(|p| *p.1 as u8)
                    .collect()
            };
            for fast in [false, has_avx2_popcnt()] {
                let (mut out, mut inn) = (vec![7u8; a0 + n + 32], vec![9u8; b0 + n + 32]);
                let (na, nb) = compact_rings(&ring, &vs, (&mut out, a0), (&mut inn, b0), fast);
                assert_eq!(&out[a0..na], &want(1)[..], "case {case}, fast {fast}");
                assert_eq!(&inn[b0..nb], &want(2)[..], "case {case}, fast {fast}");
                assert!(out[..a0].iter().all(|&v| v == 7) && inn[..b0].iter().all(|&v| v == 9));
            }
        }
    }

    /// The starting levels of 8-bit frames, by bits, equal those by
    /// selection and the reference's, on random annuli of integer levels
    /// (few, many and tied).
    #[test]
    fn start_levels_of_8_bit_levels_equal_selection() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for case in 0..300 {
            let n = rng.random_range(0..1500usize);
            let top = if case % 3 == 0 { 4 } else { 256 };
            let mut sc = Scratch::default();
            let (mut refp, mut oct) = (Vec::new(), Vec::new());
            for _ in 0..n {
                let (x, y) = (
                    rng.random_range(-20.0..20.0f32),
                    rng.random_range(-20.0..20.0f32),
                );
                sc.xs.push(x);
                sc.ys.push(y);
                sc.vs.push(rng.random_range(0..top) as f32);
                sc.oct.push(octant(x as f64, y as f64) as u8);
                refp.push((x as f64, y as f64, *sc.vs.last().unwrap() as f64));
                oct.push(octant(x as f64, y as f64));
            }
            // (down to radii whose inner ring is the centre alone)
            let r = if case % 4 == 0 {
                rng.random_range(0.3..3.0)
            } else {
                rng.random_range(3.0..15.0)
            };
            sc.sort_by_ring(r);
            sc.u8_levels = false;
            let slow = sc.start_levels(r);
            assert_eq!(slow, start_levels_reference(&refp, &oct, 0.0, 0.0, r));
            sc.u8_levels = true;
            assert_eq!(sc.start_levels(r), slow, "case {case}, n {n}, r {r}");
        }
    }

    /// The normal equations of one octant's pixels: the same bits with and
    /// without AVX2, computed afresh or from a residual pass's distances and
    /// residuals, and the sums of the per-pixel terms computed one by one in
    /// f64.
    #[test]
    fn normal_equations_equal_plain_sums() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for case in 0..200 {
            let m = Model {
                ox: rng.random_range(-1.0..1.0),
                oy: rng.random_range(-1.0..1.0),
                r: 15.0,
                band: 3.0,
                inv_wr: rng.random_range(0.5..2.0),
                bg: 200.0,
                amp: -140.0,
            };
            let kh = rng.random_range(2.0..20.0f32);
            // random pixels, those on the ramp first (the order normal()
            // needs), each part padded to whole lane groups
            let mut px: Vec<(bool, f32, f32, f32)> = (0..rng.random_range(1..300))
                .map(|_| {
                    let (a, t) = (
                        rng.random_range(0.0..6.3f32),
                        rng.random_range(8.0..22.0f32),
                    );
                    let (x, y) = (t * a.cos(), t * a.sin());
                    let on_ramp = pixel(&m, x, y, 0.0).2 > 0.0;
                    (!on_ramp, x, y, rng.random_range(0.0..255.0f32))
                })
                .collect();
            px.sort_by_key(|p| p.0);
            let n_on = px.iter().filter(|p| !p.0).count();
            let mut sc = Scratch::default();
            let pad = |sc: &mut Scratch| {
                while !sc.xs.len().is_multiple_of(LANES) {
                    sc.xs.push(FAR);
                    sc.ys.push(FAR);
                    sc.vs.push(0.0);
                }
            };
            for (k, p) in px.iter().enumerate() {
                if k == n_on {
                    pad(&mut sc);
                }
                sc.xs.push(p.1);
                sc.ys.push(p.2);
                sc.vs.push(p.3);
            }
            pad(&mut sc);
            let n_ramp = n_on.div_ceil(LANES) * LANES;
            let n = sc.xs.len();
            let job = [Job {
                o: 3,
                at: 0,
                n_ramp,
                n,
                m,
            }];
            let normal = |sc: &Scratch, avx2: bool, stored: bool| {
                let mut sums = [[f64::NAN; 28]; OCTANTS];
                normal_pass(sc, &job, kh, avx2, stored, &mut sums);
                sums[3]
            };
            let scalar = normal(&sc, false, false);
            // and from the distances and residuals of a residual pass
            residual_pass(&mut sc, &job, false);
            let stored = normal(&sc, false, true);
            assert_eq!(
                stored.map(f64::to_bits),
                scalar.map(f64::to_bits),
                "case {case}"
            );
            if has_avx2() {
                for st in [false, true] {
                    sc.rho.fill(f32::NAN);
                    residual_pass(&mut sc, &job, true);
                    let fast = normal(&sc, true, st);
                    assert_eq!(
                        fast.map(f64::to_bits),
                        scalar.map(f64::to_bits),
                        "case {case}"
                    );
                }
            }
            let mut plain = [0.0f64; 28];
            for k in 0..n {
                let (inb, e, ramp, rv, nx, ny, u) = pixel(&m, sc.xs[k], sc.ys[k], sc.vs[k]);
                let (inb, e, ramp, rv) = (inb as f64, e as f64, ramp as f64, rv as f64);
                let wt = ((kh as f64) / rv.abs()).min(1.0) * inb;
                let g = (m.amp * m.inv_wr) as f64 * ramp;
                let j = [g * nx as f64, g * ny as f64, g, 1.0, e, -g * u as f64];
                let mut q = 0;
                for a in 0..6 {
                    for b in a..6 {
                        plain[q] += wt * j[a] * j[b];
                        q += 1;
                    }
                }
                for a in 0..6 {
                    plain[21 + a] += wt * j[a] * rv;
                }
                plain[27] += inb;
            }
            for (k, (a, b)) in scalar.iter().zip(&plain).enumerate() {
                let tol = 1e-4 * (1.0 + b.abs()) + 1e-3;
                assert!((a - b).abs() <= tol, "case {case}, entry {k}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn fast_refinement_matches_reference() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut checked = 0;
        let cases: Vec<(Scene, FrameOptions, HoughOptions)> = vec![
            (
                scene(&mut rng, 256, 15.0, 30, 0.0, 0.0),
                FrameOptions {
                    noise_sigma: 4.0,
                    ..Default::default()
                },
                HoughOptions::fixed(15.0),
            ),
            (
                scene(&mut rng, 256, 15.0, 20, 9.0, 8.0),
                FrameOptions {
                    noise_sigma: 4.0,
                    ..Default::default()
                },
                HoughOptions::fixed(15.0),
            ),
            (
                scene(&mut rng, 200, 8.0, 400, 0.0, 0.0),
                FrameOptions {
                    background: 120.0,
                    contrast: 37.0,
                    noise_sigma: 6.0,
                    ..Default::default()
                },
                HoughOptions::fixed(8.0),
            ),
            (
                scene(&mut rng, 256, 12.0, 30, 0.5, 0.0),
                FrameOptions {
                    noise_sigma: 4.0,
                    bits: 16,
                    ..Default::default()
                },
                HoughOptions::range(10.0, 14.0),
            ),
        ];
        for (k, (s, fo, ho)) in cases.iter().enumerate() {
            let f = render_frame(s, fo, k as u64).unwrap();
            let (coarse, _) = coarse_circles(&f, ho).unwrap();
            assert!(coarse.len() >= s.discs.len() / 2, "case {k}");
            let fast = refine_all(&f, &coarse, ho);
            let slow = refine_all_reference(&f, &coarse, ho);
            assert_eq!(fast.len(), slow.len(), "case {k}");
            let mut worst = (0.0f64, 0.0f64);
            let mut apart = 0;
            for d in &slow {
                let n = fast
                    .iter()
                    .min_by(|a, b| dist2(a, d).total_cmp(&dist2(b, d)))
                    .unwrap();
                let (dc, dr) = (dist2(n, d).sqrt(), (n.r_px - d.r_px).abs());
                apart += (dc >= 1e-4 || dr >= 1e-4) as usize;
                worst.0 = worst.0.max(dc);
                worst.1 = worst.1.max(dr);
            }
            eprintln!(
                "case {k}: {} discs, {apart} apart by 1e-4 px or more, worst centre {:.2e} px, radius {:.2e} px",
                slow.len(),
                worst.0,
                worst.1
            );
            // the f32 sums differ from the f64 ones in the last digits, which
            // can tip a decision at a threshold (an octant's contrast sign, a
            // neighbour's order in depth, a last step or a predicted next one
            // just at the stopping size, a neighbour's move just at the
            // settled size of pass 2) one way or the other: at most 1 % of the
            // discs (one in a case of fewer than 100), moved by less than
            // 0.02 px
            assert!(
                apart <= (slow.len() / 100).max(1),
                "case {k}: {apart} apart"
            );
            assert!(worst.0 < 0.02 && worst.1 < 0.02, "case {k}: {worst:?}");
            checked += fast.len();
        }
        assert!(checked > 150, "{checked}");
    }

    /// The first annulus from a cached shape is exactly what gathering it
    /// without masks, sorting it and dropping the masked pixels give
    /// (offsets, levels, order, segments and bin ends; so a fit does not
    /// depend on what the cache holds), and each bin holds the pixels that
    /// gathering with the masks gives (in another order: the sort's two
    /// interleaves). With and without masks, on 8- and 16-bit frames, for
    /// gathering points of every sub-pixel part, radii from the smallest
    /// step up, and one cache reused across calls and widths. Near the
    /// frame's edges the shape is not used.
    #[test]
    fn shaped_gathering_equals_gather_and_sort() {
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let mut sc = Scratch::default();
        let mut plain = Scratch::default();
        let half = FIRST_HALF_PX;
        let (mut shaped, mut masked, mut clipped) = (0, 0, 0);
        // (the last frame: radii up to the largest shaped, 100 px)
        for (bits, w, h, top_r, cases) in [
            (8u8, 97, 71, 24.0, 1500),
            (16, 97, 71, 24.0, 1500),
            (8, 120, 90, 24.0, 1500),
            (8, 230, 230, 101.0, 60),
        ] {
            let top = if bits == 8 { 255.0 } else { 65535.0 };
            let levels: Vec<f64> = (0..w * h).map(|_| rng.random_range(0.0..top)).collect();
            let f = GrayFrame::from_f64(w, h, &levels, bits).unwrap();
            for _ in 0..cases {
                let (gx, gy, gr) = gathering_point(
                    rng.random_range(-3.0..w as f64 + 3.0),
                    rng.random_range(-3.0..h as f64 + 3.0),
                    rng.random_range(0.0..top_r),
                );
                // neighbours reaching the annulus or not, and a few invalid
                // ones (NaN, a negative radius), tested as the reference does
                let neigh: Vec<(f64, f64, f64)> = (0..rng.random_range(0..=4))
                    .map(|_| {
                        let nr = match rng.random_range(0..40) {
                            0 => f64::NAN,
                            1 => -rng.random_range(0.0..6.0),
                            _ => coord(&mut rng, 1.0, 15.0),
                        };
                        let d = rng.random_range(0.0..gr + half + nr.abs().min(15.0) + 3.0);
                        let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                        (gx + d * a.cos(), gy + d * a.sin(), nr)
                    })
                    .collect();
                let case = format!("{bits} bits ({gx}, {gy}, {gr}) {neigh:?}");
                // (a key's first request gathers as usual: asked twice)
                let at = (gx, gy, gr);
                if !(sc.gather_shaped(&f, at) || sc.gather_shaped(&f, at)) {
                    clipped += 1;
                    let k = (gr + half).ceil() + 1.0;
                    assert!(
                        gx - k < 1.0
                            || gy - k < 1.0
                            || gx + k > w as f64 - 2.0
                            || gy + k > h as f64 - 2.0,
                        "{case}: not shaped"
                    );
                    continue;
                }
                shaped += 1;
                // (the masks dropped as refine_disc drops them)
                if !neigh.is_empty() {
                    sc.drop_masked(gx, gy, gr + half, &neigh);
                }
                gather(&f, gx, gy, gr - half, gr + half, &neigh, &mut plain);
                let unmasked = plain.xs.len();
                plain.sort_by_ring(gr);
                if !neigh.is_empty() {
                    let mut all = Scratch::default();
                    gather(&f, gx, gy, gr - half, gr + half, &[], &mut all);
                    masked += (all.xs.len() > unmasked) as usize;
                }
                assert_eq!(sc.seg, plain.seg, "{case}");
                assert_eq!(sc.ring_end, plain.ring_end, "{case}");
                assert_eq!(sc.xs.len(), plain.xs.len(), "{case}");
                // each bin's pixels (padding included), in order where no
                // mask removed any: with masks the sort's two interleaves
                // take them in another order
                let bits = |s: &Scratch, k: usize| {
                    (s.xs[k].to_bits(), s.ys[k].to_bits(), s.vs[k].to_bits())
                };
                let mut from = 0;
                for (o, ends) in plain.ring_end.iter().enumerate() {
                    let next = plain.seg.get(o + 1).copied().unwrap_or(plain.xs.len());
                    for &end in ends.iter().chain([&next]) {
                        let mut a: Vec<_> = (from..end).map(|k| bits(&sc, k)).collect();
                        let mut b: Vec<_> = (from..end).map(|k| bits(&plain, k)).collect();
                        if !neigh.is_empty() {
                            a.sort_unstable();
                            b.sort_unstable();
                        }
                        assert_eq!(a, b, "{case}: {o} {from}..{end}");
                        from = end;
                    }
                }
                // and bit for bit what refine_disc does without a shape:
                // gather and sort without masks, then drop the masked pixels
                let mut first = Scratch::default();
                gather(&f, gx, gy, gr - half, gr + half, &[], &mut first);
                first.sort_by_ring(gr);
                if !neigh.is_empty() {
                    first.drop_masked(gx, gy, gr + half, &neigh);
                }
                assert_eq!((first.seg, first.ring_end), (sc.seg, sc.ring_end), "{case}");
                let all = |s: &Scratch| -> Vec<_> { (0..s.xs.len()).map(|k| bits(s, k)).collect() };
                assert_eq!(all(&first), all(&sc), "{case}");
            }
        }
        assert!(
            shaped > 1000 && masked > 500 && clipped > 500,
            "{shaped} {masked} {clipped}"
        );
        // a shape is found only for a key asked for before
        let f = GrayFrame::from_f64(64, 64, &[9.0; 64 * 64], 8).unwrap();
        let mut sc = Scratch::default();
        assert!(!sc.gather_shaped(&f, (32.25, 31.5, 10.0)));
        assert!(sc.gather_shaped(&f, (32.25, 31.5, 10.0)));
        assert!(sc.gather_shaped(&f, (30.25, 33.5, 10.0)));
        assert!(!sc.gather_shaped(&f, (30.25, 33.5, 10.25)));
        // and none for points the frame does not hold (huge, NaN, infinite:
        // the key of (x, 2^63) is that of (32.25, 31)), nor radii beyond
        // the largest shaped, however often asked for
        sc.gather_shaped(&f, (32.25, 31.0, 10.0));
        assert!(sc.gather_shaped(&f, (32.25, 31.0, 10.0)));
        for at in [
            (32.25, 2f64.powi(63), 10.0),
            (-(2f64.powi(63)), 31.0, 10.0),
            (f64::NAN, 31.0, 10.0),
            (32.25, f64::INFINITY, 10.0),
            (32.25, 31.0, f64::NAN),
            (32.25, 31.0, 100.25),
        ] {
            for _ in 0..3 {
                assert!(!sc.gather_shaped(&f, at), "{at:?}");
            }
        }
        // a frame whose storage is shorter than its size says reads nothing
        let short = GrayFrame {
            width: 64,
            height: 64,
            pixels: Pixels::U8(vec![9; 64 * 40]),
        };
        for _ in 0..3 {
            assert!(!sc.gather_shaped(&short, (32.25, 50.5, 10.0)));
        }
    }

    /// A fit does not depend on what this thread's shape cache holds: an
    /// empty cache (every shape asked for the first time, so gathered as
    /// usual), a filling one and a full one give the same bits, on touching
    /// discs (masks) of 8- and 16-bit frames.
    #[test]
    fn refinement_does_not_depend_on_the_shape_cache() {
        let mut rng = ChaCha8Rng::seed_from_u64(29);
        let mut shaped = 0;
        for (bits, r, gap) in [(8u8, 12.0, 0.0), (16, 9.0, 1.0)] {
            let s = scene(&mut rng, 220, r, 120, gap, 0.0);
            let fo = FrameOptions {
                noise_sigma: 4.0,
                bits,
                ..Default::default()
            };
            let f = render_frame(&s, &fo, 3).unwrap();
            let ho = HoughOptions {
                polarity: Some(Polarity::Dark),
                ..HoughOptions::fixed(r)
            };
            let (coarse, _) = coarse_circles(&f, &ho).unwrap();
            SHAPES.take();
            let runs: Vec<Vec<(u64, u64, u64)>> = (0..3)
                .map(|_| {
                    refine_all(&f, &coarse, &ho)
                        .iter()
                        .map(|d| (d.x_px.to_bits(), d.y_px.to_bits(), d.r_px.to_bits()))
                        .collect()
                })
                .collect();
            shaped += SHAPES.with_borrow(|c| c.map.iter().flatten().count());
            assert!(runs[0].len() > 30, "{}", runs[0].len());
            assert_eq!(runs[0], runs[1], "{bits} bits");
            assert_eq!(runs[0], runs[2], "{bits} bits");
        }
        assert!(shaped > 20, "{shaped}");
    }
}
