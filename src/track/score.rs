//! Scoring detections against ground truth: a minimum-cost one-to-one
//! matching (the Hungarian algorithm) of found circles to true circles,
//! accepting pairs closer than a gate (half a radius in the scoring).
//!
//! Reported: recall = matched / true, precision = matched / found, the RMS of
//! the centre error sqrt(mean(dx^2 + dy^2)) and of the radius error over the
//! matched pairs, all in px.

/// Minimum-cost assignment of rows to columns of a `n x m` cost matrix
/// (row-major). Returns for each row the column it gets, or `None` when
/// there are more rows than columns and the row is left over.
///
/// O(n^2 m) shortest augmenting paths with potentials (Kuhn-Munkres).
pub fn hungarian(cost: &[f64], n: usize, m: usize) -> Vec<Option<usize>> {
    if n == 0 || m == 0 {
        return vec![None; n];
    }
    if n > m {
        // transpose so that rows <= columns
        let t: Vec<f64> = (0..m * n).map(|k| cost[(k % n) * m + k / n]).collect();
        let cols = hungarian(&t, m, n);
        let mut out = vec![None; n];
        for (j, c) in cols.iter().enumerate() {
            if let Some(i) = c {
                out[*i] = Some(j);
            }
        }
        return out;
    }
    let inf = f64::INFINITY;
    let (mut u, mut v) = (vec![0.0; n + 1], vec![0.0; m + 1]);
    let mut p = vec![0usize; m + 1]; // p[j]: row (1-based) matched to column j
    let mut way = vec![0usize; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![inf; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = inf;
            let mut j1 = 0;
            for j in 1..=m {
                if !used[j] {
                    let cur = cost[(i0 - 1) * m + (j - 1)] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![None; n];
    for j in 1..=m {
        if p[j] != 0 {
            out[p[j] - 1] = Some(j - 1);
        }
    }
    out
}

/// A circle for scoring: centre and radius (px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre column coordinate (px).
    pub x_px: f64,
    /// Centre row coordinate (px).
    pub y_px: f64,
    /// Radius (px).
    pub r_px: f64,
}

impl From<&crate::track::Detection> for Circle {
    fn from(d: &crate::track::Detection) -> Self {
        Circle {
            x_px: d.x_px,
            y_px: d.y_px,
            r_px: d.r_px,
        }
    }
}

impl From<&crate::render::frames::Disc> for Circle {
    fn from(d: &crate::render::frames::Disc) -> Self {
        Circle {
            x_px: d.x_px,
            y_px: d.y_px,
            r_px: d.r_px,
        }
    }
}

/// Matching counts and errors, summed over frames with [`Score::add`].
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Score {
    /// True circles.
    pub n_true: usize,
    /// Found circles.
    pub n_found: usize,
    /// Matched pairs.
    pub n_matched: usize,
    /// Sum of squared centre errors (px^2).
    pub sum_d2: f64,
    /// Sum of squared radius errors (px^2).
    pub sum_dr2: f64,
}

impl Score {
    /// Matched / true (1 when there is nothing to find).
    pub fn recall(&self) -> f64 {
        if self.n_true == 0 {
            1.0
        } else {
            self.n_matched as f64 / self.n_true as f64
        }
    }
    /// Matched / found (1 when nothing was found).
    pub fn precision(&self) -> f64 {
        if self.n_found == 0 {
            1.0
        } else {
            self.n_matched as f64 / self.n_found as f64
        }
    }
    /// RMS centre error of the matched pairs (px).
    pub fn centre_rms_px(&self) -> f64 {
        (self.sum_d2 / self.n_matched.max(1) as f64).sqrt()
    }
    /// RMS radius error of the matched pairs (px).
    pub fn radius_rms_px(&self) -> f64 {
        (self.sum_dr2 / self.n_matched.max(1) as f64).sqrt()
    }
    /// Adds another frame's score.
    pub fn add(&mut self, o: &Score) {
        self.n_true += o.n_true;
        self.n_found += o.n_found;
        self.n_matched += o.n_matched;
        self.sum_d2 += o.sum_d2;
        self.sum_dr2 += o.sum_dr2;
    }
}

/// The pairs of a one-to-one matching of `found` to `truth` (Hungarian, on
/// squared centre distance) whose distance is below `gate_fraction` times
/// the true radius: (index in `truth`, index in `found`, squared distance),
/// in the order of `truth`.
pub fn match_circles(
    found: &[Circle],
    truth: &[Circle],
    gate_fraction: f64,
) -> Vec<(usize, usize, f64)> {
    let (n, m) = (truth.len(), found.len());
    let big = 1e12;
    let mut cost = vec![big; n * m];
    for (i, t) in truth.iter().enumerate() {
        for (j, f) in found.iter().enumerate() {
            let d2 = (t.x_px - f.x_px).powi(2) + (t.y_px - f.y_px).powi(2);
            if d2 < (gate_fraction * t.r_px).powi(2) {
                cost[i * m + j] = d2;
            }
        }
    }
    hungarian(&cost, n, m)
        .into_iter()
        .enumerate()
        .filter_map(|(i, a)| a.map(|j| (i, j, cost[i * m + j])))
        .filter(|p| p.2 < big)
        .collect()
}

/// Scores `found` against `truth` by [`match_circles`] (a pair counts when
/// its distance is below `gate_fraction` times the true radius: 0.5 in the
/// issue).
pub fn score_circles(found: &[Circle], truth: &[Circle], gate_fraction: f64) -> Score {
    let mut s = Score {
        n_true: truth.len(),
        n_found: found.len(),
        ..Default::default()
    };
    for (i, j, d2) in match_circles(found, truth, gate_fraction) {
        s.n_matched += 1;
        s.sum_d2 += d2;
        s.sum_dr2 += (truth[i].r_px - found[j].r_px).powi(2);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Brute force over all permutations: the obviously right twin.
    fn brute(cost: &[f64], n: usize, m: usize) -> f64 {
        fn rec(cost: &[f64], n: usize, m: usize, i: usize, used: &mut Vec<bool>) -> f64 {
            if i == n {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for j in 0..m {
                if !used[j] {
                    used[j] = true;
                    best = best.min(cost[i * m + j] + rec(cost, n, m, i + 1, used));
                    used[j] = false;
                }
            }
            best
        }
        rec(cost, n, m, 0, &mut vec![false; m])
    }

    #[test]
    fn hungarian_matches_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200 {
            let n = rng.random_range(1..6);
            let m = rng.random_range(n..7);
            let cost: Vec<f64> = (0..n * m).map(|_| rng.random_range(0.0..10.0)).collect();
            let a = hungarian(&cost, n, m);
            let total: f64 = a
                .iter()
                .enumerate()
                .map(|(i, j)| cost[i * m + j.unwrap()])
                .sum();
            assert!((total - brute(&cost, n, m)).abs() < 1e-9);
            let mut cols: Vec<usize> = a.iter().map(|j| j.unwrap()).collect();
            cols.sort();
            cols.dedup();
            assert_eq!(cols.len(), n);
        }
        // more rows than columns
        let cost = [1.0, 5.0, 0.5, 9.0, 7.0, 0.1];
        let a = hungarian(&cost, 3, 2);
        assert_eq!(a.iter().filter(|x| x.is_some()).count(), 2);
        assert_eq!(a[1], Some(0));
        assert_eq!(a[2], Some(1));
    }

    #[test]
    fn score_counts_and_gates() {
        let t = [
            Circle {
                x_px: 0.0,
                y_px: 0.0,
                r_px: 10.0,
            },
            Circle {
                x_px: 30.0,
                y_px: 0.0,
                r_px: 10.0,
            },
        ];
        let f = [
            Circle {
                x_px: 0.3,
                y_px: 0.4,
                r_px: 10.2,
            },
            Circle {
                x_px: 36.0,
                y_px: 0.0,
                r_px: 10.0,
            },
        ];
        let s = score_circles(&f, &t, 0.5);
        assert_eq!(s.n_matched, 1);
        assert!((s.centre_rms_px() - 0.5).abs() < 1e-12);
        assert!((s.radius_rms_px() - 0.2).abs() < 1e-9);
        assert_eq!(s.recall(), 0.5);
        assert_eq!(s.precision(), 0.5);
    }
}
