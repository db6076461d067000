//! The fast sub-pixel refinement of [`super::hough::detect_circles`].
//!
//! It computes exactly what the slow reference
//! ([`super::hough::refine_all_reference`]) computes, bit for bit: the same
//! pixels in the same order, the same sums in the same order, the same
//! Gauss-Newton steps. It is faster because it
//!
//! * finds each candidate's neighbours in a grid of buckets instead of
//!   scanning every other candidate (O(n) instead of O(n^2) per frame);
//! * gathers an annulus row by row over the columns the annulus can reach,
//!   instead of testing every pixel of its bounding square, and tests the mask
//!   only against the neighbours that reach the square;
//! * skips the square root of pixels that are clearly outside the fitted band;
//! * adds only the non-zero Jacobian terms of the pixels on the flat parts of
//!   the model (about four in five of the band), whose Jacobian row is
//!   `[0, 0, 0, 1, e, 0]` with e = 0 or 1: skipped terms are exact zeros, so
//!   the sums are unchanged;
//! * reuses its buffers across discs instead of allocating per disc.

use super::hough::CellMap;
use super::hough::{dist2, median_of, solve6, Detection, HoughOptions};
use crate::render::frames::{GrayFrame, Pixels, Polarity};

/// Buffers reused across the discs of one frame.
#[derive(Default)]
struct Scratch {
    px: Vec<(f64, f64, f64)>,
    vals: Vec<f64>,
    res: Vec<f64>,
    /// Jacobian rows of the band pixels (only used where the residuals must
    /// be known before the weights).
    rows: Vec<[f64; 6]>,
    /// Kind of each row: 0 flat at e = 0, 1 flat at e = 1, 2 on the ramp.
    kind: Vec<u8>,
    keys: Vec<u64>,
    neigh: Vec<(f64, f64, f64)>,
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
    let near = |a: &Detection, b: &Detection| dist2(a, b) < (a.r_px + b.r_px + 6.0).powi(2);
    let stronger = |a: &Detection, b: &Detection, i: usize, j: usize| {
        a.score > b.score || (a.score == b.score && j < i)
    };
    let mut sc = Scratch::default();
    let mut cand: Vec<usize> = Vec::new();
    let grid = NearGrid::new(coarse);
    let mut pass1 = Vec::with_capacity(coarse.len());
    let mut all: Vec<(f64, f64, f64)> = Vec::new();
    let mut strong: Vec<(f64, f64, f64)> = Vec::new();
    for (i, d) in coarse.iter().enumerate() {
        grid.around(d, &mut cand);
        all.clear();
        strong.clear();
        for &j in &cand {
            let o = &coarse[j];
            if j != i && near(o, d) {
                all.push((o.x_px, o.y_px, o.r_px));
                if stronger(o, d, i, j) {
                    strong.push((o.x_px, o.y_px, o.r_px));
                }
            }
        }
        let alone = all.is_empty();
        let fit = refine_disc(frame, d, &all, opts, &mut sc).or_else(|| {
            (strong.len() < all.len())
                .then(|| refine_disc(frame, d, &strong, opts, &mut sc))
                .flatten()
        });
        if let Some(f) = fit {
            pass1.push((f, alone));
        }
    }
    let dets: Vec<Detection> = pass1.iter().map(|p| p.0).collect();
    let kept = super::hough::dedup_indices(
        &dets,
        opts.min_distance_px.unwrap_or(0.75 * opts.radius_min_px),
    );
    let pass1: Vec<(Detection, bool)> = kept.into_iter().map(|i| pass1[i]).collect();
    let p1: Vec<Detection> = pass1.iter().map(|p| p.0).collect();
    let grid = NearGrid::new(&p1);
    let mut out = Vec::with_capacity(pass1.len());
    let mut neigh: Vec<(f64, f64, f64)> = Vec::new();
    for (i, (d, alone)) in pass1.iter().enumerate() {
        grid.around(d, &mut cand);
        neigh.clear();
        for &j in &cand {
            let o = &p1[j];
            if j != i && near(o, d) {
                neigh.push((o.x_px, o.y_px, o.r_px));
            }
        }
        if *alone && neigh.is_empty() {
            out.push(*d);
            continue;
        }
        out.push(refine_disc(frame, d, &neigh, opts, &mut sc).unwrap_or(*d));
    }
    out
}

/// The reference's median of the levels of `px` (the value of rank len/2),
/// by counting for 8-bit levels.
fn level_median(px: &[(f64, f64, f64)], vals: &mut Vec<f64>, eight: bool) -> Option<f64> {
    if px.is_empty() {
        return None;
    }
    if eight {
        let mut hist = [0u32; 256];
        for p in px {
            hist[p.2 as usize & 255] += 1;
        }
        let mid = px.len() / 2;
        let mut seen = 0usize;
        for (v, &c) in hist.iter().enumerate() {
            seen += c as usize;
            if seen > mid {
                return Some(v as f64);
            }
        }
        None
    } else {
        vals.clear();
        vals.extend(px.iter().map(|p| p.2));
        median_of(vals)
    }
}

#[inline]
fn masked(x: f64, y: f64, neigh: &[(f64, f64, f64)]) -> bool {
    neigh
        .iter()
        .any(|&(nx, ny, nr)| (x - nx).powi(2) + (y - ny).powi(2) < (nr + 1.0).powi(2))
}

/// The reference's `gather`: unmasked pixels (x, y, level) with
/// `lo <= rho <= hi` from (cx, cy), in raster order. `neigh` is filtered
/// into `sc_neigh` to those whose mask reaches the search square.
#[allow(clippy::too_many_arguments)]
fn gather(
    frame: &GrayFrame,
    cx: f64,
    cy: f64,
    lo: f64,
    hi: f64,
    neigh: &[(f64, f64, f64)],
    sc_neigh: &mut Vec<(f64, f64, f64)>,
    out: &mut Vec<(f64, f64, f64)>,
) {
    match &frame.pixels {
        Pixels::U8(p) => gather_typed(p, frame, cx, cy, lo, hi, neigh, sc_neigh, out),
        Pixels::U16(p) => gather_typed(p, frame, cx, cy, lo, hi, neigh, sc_neigh, out),
    }
}

#[allow(clippy::too_many_arguments)]
#[inline]
fn gather_typed<T: Copy + Into<f64>>(
    pix: &[T],
    frame: &GrayFrame,
    cx: f64,
    cy: f64,
    lo: f64,
    hi: f64,
    neigh: &[(f64, f64, f64)],
    sc_neigh: &mut Vec<(f64, f64, f64)>,
    out: &mut Vec<(f64, f64, f64)>,
) {
    out.clear();
    let (w, h) = (frame.width as i64, frame.height as i64);
    let k = hi.ceil() as i64 + 1;
    let (c0, r0) = (cx.round() as i64, cy.round() as i64);
    let (lo2, hi2) = (lo.max(0.0).powi(2), hi * hi);
    // neighbours whose mask disc reaches the search square
    sc_neigh.clear();
    let (bx0, bx1) = ((c0 - k) as f64, (c0 + k) as f64);
    let (by0, by1) = ((r0 - k) as f64, (r0 + k) as f64);
    for &(nx, ny, nr) in neigh {
        let qx = nx.clamp(bx0, bx1);
        let qy = ny.clamp(by0, by1);
        let reach = nr + 2.0;
        if (qx - nx).powi(2) + (qy - ny).powi(2) <= reach * reach {
            sc_neigh.push((nx, ny, nr));
        }
    }
    let neigh = &sc_neigh[..];
    let (cmin, cmax) = ((c0 - k).max(0), (c0 + k).min(w - 1));
    for rr in (r0 - k).max(0)..=(r0 + k).min(h - 1) {
        let dy = rr as f64 - cy;
        let dy2 = dy * dy;
        if dy2 > hi2 * (1.0 + 1e-12) + 1e-12 {
            continue;
        }
        // columns that can satisfy d2 <= hi2 (one px of slack each side)
        let s = (hi2 - dy2).max(0.0).sqrt();
        let a = ((cx - s).floor() as i64 - 1).max(cmin);
        let b = ((cx + s).ceil() as i64 + 1).min(cmax);
        // columns surely inside the hole d2 < lo2 (one px of slack each side)
        let (ha, hb) = if lo2 > dy2 {
            let t = (lo2 - dy2).sqrt();
            ((cx - t).ceil() as i64 + 1, (cx + t).floor() as i64 - 1)
        } else {
            (1, 0)
        };
        let row = &pix[rr as usize * w as usize..(rr as usize + 1) * w as usize];
        let mut cc = a;
        while cc <= b {
            if cc >= ha && cc <= hb {
                cc = hb + 1;
                continue;
            }
            let dx = cc as f64 - cx;
            let d2 = dx * dx + dy * dy;
            if d2 >= lo2 && d2 <= hi2 && !masked(cc as f64, rr as f64, neigh) {
                out.push((cc as f64, rr as f64, row[cc as usize].into()));
            }
            cc += 1;
        }
    }
}

/// The reference's `refine_disc`, step for step.
fn refine_disc(
    frame: &GrayFrame,
    d: &Detection,
    neigh: &[(f64, f64, f64)],
    opts: &HoughOptions,
    sc: &mut Scratch,
) -> Option<Detection> {
    let Scratch {
        px,
        vals,
        res,
        rows,
        kind,
        keys,
        neigh: scn,
    } = sc;
    let (mut cx, mut cy, mut r) = (d.x_px, d.y_px, d.r_px);
    let sign = if d.polarity == Polarity::Dark {
        -1.0
    } else {
        1.0
    };
    let eight = matches!(frame.pixels, Pixels::U8(_));
    gather(frame, cx, cy, r + 1.5, r + 3.0, neigh, scn, px);
    let mut bg = level_median(px, vals, eight)?;
    gather(frame, cx, cy, 0.0, (r - 1.5).max(0.8), neigh, scn, px);
    let inner = level_median(px, vals, eight)?;
    let mut amp = inner - bg;
    if amp * sign <= 0.0 {
        return None;
    }
    let mut wr = 1.0f64;
    let mut scale = f64::INFINITY;
    let margin = 2.0;
    let mut gathered_at = (cx, cy, r);
    let gather_band = |r: f64, wr: f64| (r - 1.5 - wr - margin, r + 1.5 + wr + margin);
    let (lo, hi) = gather_band(r, wr);
    gather(frame, cx, cy, lo, hi, neigh, scn, px);
    for iter in 0..15 {
        let band = 1.5 + wr;
        let (g0, g1, g2) = gathered_at;
        if ((cx - g0).powi(2) + (cy - g1).powi(2)).sqrt() + (r - g2).abs() > margin - 0.25 {
            let (lo, hi) = gather_band(r, wr);
            gather(frame, cx, cy, lo, hi, neigh, scn, px);
            gathered_at = (cx, cy, r);
        }
        // squared-distance bounds outside which a pixel is surely out of the
        // band (the exact test decides the rest)
        let (blo, bhi) = (r - band, r + band);
        let skip_lo = if blo > 0.0 {
            blo * blo * (1.0 - 1e-9)
        } else {
            -1.0
        };
        let skip_hi = bhi * bhi * (1.0 + 1e-9);
        let mut jtj = [[0.0f64; 6]; 6];
        let mut jtr = [0.0f64; 6];
        let mut count = 0usize;
        let need_scale = iter < 3;
        if need_scale {
            res.clear();
            rows.clear();
            kind.clear();
        }
        let kh_fused = 2.0 * scale;
        for &(x, y, v) in px.iter() {
            let (dx, dy) = (x - cx, y - cy);
            let d2 = dx * dx + dy * dy;
            if d2 < skip_lo || d2 > skip_hi {
                continue;
            }
            let rho = d2.sqrt();
            if (rho - r).abs() > band || rho < 1e-9 {
                continue;
            }
            count += 1;
            let u = (r - rho) / wr;
            // the reference's e: 0 for u <= -1/2, 1 for u >= 1/2, u + 1/2 between
            let e = (u + 0.5).clamp(0.0, 1.0);
            let ramp = u > -0.5 && u < 0.5;
            let rv = v - (bg + amp * e);
            if need_scale {
                let (row, k) = if ramp {
                    let g = amp / wr;
                    ([g * dx / rho, g * dy / rho, g, 1.0, e, -amp * u / wr], 2u8)
                } else {
                    ([0.0; 6], (e == 1.0) as u8)
                };
                res.push(rv);
                rows.push(row);
                kind.push(k);
            } else if ramp {
                let g = amp / wr;
                let row = [g * dx / rho, g * dy / rho, g, 1.0, e, -amp * u / wr];
                accumulate(&mut jtj, &mut jtr, 2, &row, rv, kh_fused);
            } else {
                flat(&mut jtj, &mut jtr, e, rv, kh_fused);
            }
        }
        if count < 12 {
            return None;
        }
        if need_scale {
            // median of |res| on the bit patterns: for non-negative floats
            // their order is the numeric (total_cmp) order, and integer
            // comparisons are cheaper
            keys.clear();
            keys.extend(res.iter().map(|v| v.abs().to_bits()));
            if keys.is_empty() {
                return None;
            }
            let mid = keys.len() / 2;
            let m = f64::from_bits(*keys.select_nth_unstable(mid).1);
            scale = (1.4826 * m).max(1e-6 * frame.max_level());
            let kh = 2.0 * scale;
            for ((row, &rv), &k) in rows.iter().zip(res.iter()).zip(kind.iter()) {
                accumulate(&mut jtj, &mut jtr, k, row, rv, kh);
            }
        }
        #[allow(clippy::needless_range_loop)] // mirror the upper triangle
        for a in 0..6 {
            for b in 0..a {
                jtj[a][b] = jtj[b][a];
            }
            jtj[a][a] *= 1.0 + 1e-6;
            jtj[a][a] += 1e-12;
        }
        let delta = solve6(jtj, jtr)?;
        let step = (delta[0] * delta[0] + delta[1] * delta[1])
            .sqrt()
            .max(delta[2].abs());
        let lim = 0.25 * r.max(4.0);
        let f = if step > lim { lim / step } else { 1.0 };
        cx += f * delta[0];
        cy += f * delta[1];
        r += f * delta[2];
        bg += f * delta[3];
        amp += f * delta[4];
        wr = (wr + f * delta[5]).clamp(0.3, (0.5 * r).max(0.3));
        if !(cx.is_finite() && cy.is_finite() && r > 0.5) {
            return None;
        }
        if step < 1e-3 && iter >= 2 {
            break;
        }
    }
    let moved = ((cx - d.x_px).powi(2) + (cy - d.y_px).powi(2)).sqrt();
    let in_range = r >= opts.radius_min_px - 1.0 && r <= opts.radius_max_px + 1.0;
    if amp * sign < 3.0 * scale || moved > 0.5 * d.r_px || !in_range {
        return None;
    }
    Some(Detection {
        x_px: cx,
        y_px: cy,
        r_px: r,
        score: d.score,
        polarity: d.polarity,
    })
}

/// Adds one pixel's Huber-weighted terms to the normal equations. Flat pixels
/// (kind 0: row `[0,0,0,1,0,0]`, kind 1: `[0,0,0,1,1,0]`) add only their
/// non-zero terms, which are the very values the full product gives.
#[inline(always)]
fn accumulate(jtj: &mut [[f64; 6]; 6], jtr: &mut [f64; 6], k: u8, j: &[f64; 6], rv: f64, kh: f64) {
    let wt = if rv.abs() <= kh { 1.0 } else { kh / rv.abs() };
    match k {
        0 | 1 => flat(jtj, jtr, k as f64, rv, kh),
        _ => {
            for a in 0..6 {
                let wa = wt * j[a];
                jtr[a] += wa * rv;
                for b in a..6 {
                    jtj[a][b] += wa * j[b];
                }
            }
        }
    }
}

/// The terms of a flat pixel (row `[0, 0, 0, 1, e, 0]`, e = 0 or 1) without
/// a branch on e: where e = 0 the added terms are zeros, as in the full
/// product.
#[inline(always)]
fn flat(jtj: &mut [[f64; 6]; 6], jtr: &mut [f64; 6], e: f64, rv: f64, kh: f64) {
    let wt = if rv.abs() <= kh { 1.0 } else { kh / rv.abs() };
    let wrv = wt * rv;
    let we = wt * e;
    jtr[3] += wrv;
    jtr[4] += wrv * e;
    jtj[3][3] += wt;
    jtj[3][4] += we;
    jtj[4][4] += we;
}

#[cfg(test)]
mod tests {
    use super::super::hough::{coarse_circles, refine_all_reference};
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

    /// The fast refinement gives the reference's detections bit for bit, on
    /// clean, blurred, touching low-contrast, 16-bit and radius-range frames.
    #[test]
    fn fast_refinement_equals_reference_exactly() {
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
            assert_eq!(fast, slow, "case {k}");
            checked += fast.len();
        }
        assert!(checked > 150, "{checked}");
    }
}
