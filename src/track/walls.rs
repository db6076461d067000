//! The box finder: the inner faces of the two end walls (vertical) and the two
//! side walls (horizontal) of the box outline, to sub-pixel precision.
//!
//! # Method
//!
//! 1. **Rough.** The column sums of the frame step by about (wall height x
//!    contrast) at an end wall's faces. No bead can touch the *outer* faces,
//!    so they are the strongest steps: for dark walls a fall (light to dark
//!    going right) followed by a rise. The inner faces are the first rise
//!    after the outer fall and the last fall before the outer rise. The side
//!    walls are found the same way in the row sums of the columns between the
//!    end walls.
//! 2. **Sub-pixel.** Along each row (column, for side walls) a window of
//!    `2 h + 1` px straddles the face. With the wall level `O` and the
//!    background level `G` measured just outside the window on that row, the
//!    background fraction `f = (I - O)/(G - O)` of each window pixel sums to
//!    the length of the window that is background, which places the face
//!    exactly for any monotone edge profile (sharp, anti-aliased or blurred)
//!    that fits in the window. Rows where a bead lies within a few px of the
//!    face (the background beside the window is darker than usual) are
//!    skipped; the face is the mean over the remaining rows after a 0.5 px
//!    trim around their median.
//!
//! 3. **Centre.** The centre is the mean of the two *outer* faces, which no
//!    bead can hide (the walls are taken to be of equal thickness); an inner
//!    face hidden along its whole length by beads is placed from its outer
//!    face and the other wall's thickness.
//!
//! Positions follow the crate's pixel convention (pixel (c, r) centred at
//! (c, r)).

use crate::error::{Error, Result};
use crate::render::frames::{GrayFrame, Polarity};

/// Options of [`find_box`].
#[derive(Debug, Clone, PartialEq)]
pub struct BoxOptions {
    /// Polarity of the walls (dark walls on a light background, or reverse).
    pub polarity: Polarity,
    /// Half-width h of the sub-pixel window (px); must cover the edge's blur.
    pub edge_window_px: usize,
}

impl Default for BoxOptions {
    fn default() -> Self {
        BoxOptions {
            polarity: Polarity::Dark,
            edge_window_px: 3,
        }
    }
}

/// The inner faces of the box walls found in one frame (px).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BoxFound {
    /// Centre column coordinate, (left + right) / 2.
    pub x_px: f64,
    /// Centre row coordinate, (top + bottom) / 2.
    pub y_px: f64,
    /// Inner face of the left end wall.
    pub left_px: f64,
    /// Inner face of the right end wall.
    pub right_px: f64,
    /// Inner face of the top side wall.
    pub top_px: f64,
    /// Inner face of the bottom side wall.
    pub bottom_px: f64,
}

/// The inner faces of a pair of walls in `sums` (column or row sums of
/// "background-ness"). In the difference `d[i] = sums[i + k] - sums[i - k]`
/// (k: half the baseline, so a blurred step counts in full) the outer faces
/// are the strongest fall followed by the strongest rise, and no bead can
/// touch them; the inner faces are the first rise after the outer fall and
/// the last fall before the outer rise. `None` if there is no such pattern.
fn inner_faces(sums: &[f64], k: usize) -> Option<(usize, usize, usize, usize)> {
    let n = sums.len();
    let k = k.max(1);
    if n < 2 * k + 6 {
        return None;
    }
    let d: Vec<f64> = (0..n)
        .map(|i| {
            if i < k || i + k >= n {
                0.0
            } else {
                sums[i + k] - sums[i - k]
            }
        })
        .collect();
    let peak = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if peak <= 0.0 {
        return None;
    }
    let ext = |i: usize, sign: f64, frac: f64| -> bool {
        let v = sign * d[i];
        v >= frac * peak && v >= sign * d[i - 1] && v > sign * d[i + 1]
    };
    let rises: Vec<usize> = (1..n - 1).filter(|&i| ext(i, 1.0, 0.15)).collect();
    let falls: Vec<usize> = (1..n - 1).filter(|&i| ext(i, -1.0, 0.15)).collect();
    // inner faces between f and g: the first rise after f, then the last fall before g
    let inner = |f: usize, g: usize| -> Option<(usize, usize)> {
        let a = rises.iter().copied().find(|&i| i > f + 2 && i < g)?;
        let b = falls
            .iter()
            .copied()
            .rev()
            .find(|&i| i < g.saturating_sub(2) && i > a + 4)?;
        Some((a, b))
    };
    let mut best: Option<(f64, usize, usize)> = None;
    for &f in falls.iter().filter(|&&i| -d[i] >= 0.5 * peak) {
        for &g in rises.iter().filter(|&&i| d[i] >= 0.5 * peak) {
            if g > f + 8 && inner(f, g).is_some() {
                let s = d[g] - d[f];
                if best.is_none_or(|(bs, _, _)| s > bs) {
                    best = Some((s, f, g));
                }
            }
        }
    }
    let (_, f, g) = best?;
    let (a, b) = inner(f, g)?;
    (b > a + 4).then_some((f, a, b, g))
}

/// Sub-pixel face along lines. `get(line, i)` reads pixel i of a line; the
/// face lies near index `at`; `object_before` says the wall is at smaller i.
fn refine_face(
    lines: std::ops::Range<usize>,
    len: usize,
    at: usize,
    h: usize,
    object_before: bool,
    get: impl Fn(usize, usize) -> f64,
) -> Option<f64> {
    if at < h + 4 || at + h + 4 >= len {
        return None;
    }
    let mut rows: Vec<(f64, f64)> = Vec::new(); // (estimate, contrast beside window)
    let mut contrast: Vec<f64> = Vec::new();
    for l in lines {
        let before = (1..=3).map(|k| get(l, at - h - k)).sum::<f64>() / 3.0;
        let after = (1..=3).map(|k| get(l, at + h + k)).sum::<f64>() / 3.0;
        let (obj, bg) = if object_before {
            (before, after)
        } else {
            (after, before)
        };
        if (bg - obj).abs() < 1e-9 {
            continue;
        }
        let sum_f: f64 = (at - h..=at + h)
            .map(|i| (get(l, i) - obj) / (bg - obj))
            .sum();
        let e = if object_before {
            (at + h) as f64 + 0.5 - sum_f
        } else {
            (at - h) as f64 - 0.5 + sum_f
        };
        rows.push((e, bg - obj));
        contrast.push(bg - obj);
    }
    if rows.len() < 3 {
        return None;
    }
    let median = |v: &mut Vec<f64>| -> f64 {
        let m = v.len() / 2;
        v.select_nth_unstable_by(m, |a, b| a.total_cmp(b));
        v[m]
    };
    // The background level is the one most unlike the wall: beads beside the
    // window only ever pull the level towards the wall's. Take the 90th
    // percentile of the wall-to-background contrast as the clean reference.
    let mut mags: Vec<f64> = contrast.iter().map(|c| c.abs()).collect();
    mags.sort_by(|a, b| a.total_cmp(b));
    let c_ref = mags[(mags.len() * 9 / 10).min(mags.len() - 1)];
    let clean: Vec<f64> = rows
        .iter()
        .filter(|r| (r.1.abs() - c_ref).abs() < 0.1 * c_ref)
        .map(|r| r.0)
        .collect();
    if clean.len() < 3 {
        return None;
    }
    let mut tmp = clean.clone();
    let med = median(&mut tmp);
    let kept: Vec<f64> = clean
        .into_iter()
        .filter(|e| (e - med).abs() <= 0.5)
        .collect();
    Some(kept.iter().sum::<f64>() / kept.len() as f64)
}

/// Finds the box in a frame; `Ok(None)` if no box outline is visible.
pub fn find_box(frame: &GrayFrame, opts: &BoxOptions) -> Result<Option<BoxFound>> {
    let (w, h) = (frame.width, frame.height);
    if w < 16 || h < 16 {
        return Err(Error::invalid(format!(
            "frame of {w}x{h} px is too small to hold a box"
        )));
    }
    // work with "background-ness": larger where there is no object
    let s = if opts.polarity == Polarity::Dark {
        1.0
    } else {
        -1.0
    };
    let px = |c: usize, r: usize| s * frame.get(c, r);
    let col_sums: Vec<f64> = (0..w).map(|c| (0..h).map(|r| px(c, r)).sum()).collect();
    let Some((fl, a, b, gr)) = inner_faces(&col_sums, opts.edge_window_px) else {
        return Ok(None);
    };
    let (c0, c1) = (a + 2, b.saturating_sub(2));
    if c1 <= c0 {
        return Ok(None);
    }
    let row_sums: Vec<f64> = (0..h).map(|r| (c0..=c1).map(|c| px(c, r)).sum()).collect();
    let Some((ft, t, bt, gb)) = inner_faces(&row_sums, opts.edge_window_px) else {
        return Ok(None);
    };
    let hw = opts.edge_window_px;
    let g = |c: usize, r: usize| frame.get(c, r);
    let rows = (t + hw + 2).min(h)..bt.saturating_sub(hw + 1).max(t + hw + 2).min(h);
    let cols = (a + hw + 2).min(w)..b.saturating_sub(hw + 1).max(a + hw + 2).min(w);
    let left = refine_face(rows.clone(), w, a, hw, true, |r, c| g(c, r));
    let right = refine_face(rows.clone(), w, b, hw, false, |r, c| g(c, r));
    let top = refine_face(cols.clone(), h, t, hw, true, g);
    let bottom = refine_face(cols.clone(), h, bt, hw, false, g);
    // outer faces: no bead can reach them
    let outer_l = refine_face(rows.clone(), w, fl, hw, false, |r, c| g(c, r));
    let outer_r = refine_face(rows, w, gr, hw, true, |r, c| g(c, r));
    let outer_t = refine_face(cols.clone(), h, ft, hw, false, g);
    let outer_b = refine_face(cols, h, gb, hw, true, g);
    let pair = |inner: (Option<f64>, Option<f64>),
                outer: (Option<f64>, Option<f64>)|
     -> Option<(f64, f64, f64)> {
        // centre from the outer faces (walls of equal thickness), faces from
        // the inner ones; a face hidden by beads is the outer face moved by
        // the other wall's thickness
        let (ol, or) = outer;
        let (il, ir) = inner;
        let centre = match (ol, or, il, ir) {
            (Some(a), Some(b), _, _) => 0.5 * (a + b),
            (_, _, Some(a), Some(b)) => 0.5 * (a + b),
            _ => return None,
        };
        let (l, r) = match (il, ir, ol, or) {
            (Some(l), Some(r), _, _) => (l, r),
            (Some(l), None, Some(a), Some(b)) => (l, b - (l - a)),
            (None, Some(r), Some(a), Some(b)) => (a + (b - r), r),
            _ => return None,
        };
        Some((centre, l, r))
    };
    let xs = pair((left, right), (outer_l, outer_r));
    let ys = pair((top, bottom), (outer_t, outer_b));
    match (xs, ys) {
        (Some((x, l, r)), Some((y, tp, bm))) => Ok(Some(BoxFound {
            x_px: x,
            y_px: y,
            left_px: l,
            right_px: r,
            top_px: tp,
            bottom_px: bm,
        })),
        _ => Ok(None),
    }
}
