//! Turning points (extrema) of an oscillation record, with sub-sample time and amplitude.
//!
//! Three steps:
//!
//! 1. **Scale.** The noise of x is estimated from the fourth differences of
//!    the samples (median absolute value, so signal curvature and outliers do
//!    not inflate it); the period from the highest peak of the spectrum of
//!    the record resampled on a uniform grid.
//! 2. **Detection.** The velocity is the slope of a local straight-line fit
//!    over +-1/10 period. An extremum is declared only between a stretch where
//!    this velocity exceeds +threshold and one where it is below -threshold
//!    (hysteresis), the threshold being `hysteresis_sigma` standard deviations
//!    of the fitted slope's noise. Noise near a turning point therefore makes
//!    no spurious extremum. The release (a rest, then motion) and the stop
//!    (motion, then a rest that lasts at least a window) are found the same way.
//! 3. **Refinement.** Around each extremum the record is fitted by least
//!    squares with a *piecewise cosine*, x = x_n + a_- (cos w(t - t_n) - 1)
//!    before t_n and x_n + a_+ (cos w(t - t_n) - 1) after, the velocity being
//!    zero at t_n on both sides. The curvature may differ on the two sides, as
//!    it does at a Coulomb turning point where the friction force reverses;
//!    the form is exact for the Coulomb and the undamped oscillator, and
//!    reduces to a flat side at a release or a stop. x_n, a_- and a_+ enter
//!    linearly; t_n is found by a scan plus golden-section search; w comes
//!    from the spacing of the neighbouring turning points (two passes).

use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};
use std::f64::consts::PI;

/// Options of [`find_turning_points`].
#[derive(Debug, Clone)]
pub struct TurningOptions {
    /// Half-width of the refinement window around each turning point, in periods.
    pub window_periods: f64,
    /// Hysteresis of the detector, in standard deviations of the velocity noise.
    pub hysteresis_sigma: f64,
    /// Noise (standard deviation) of x in m; estimated from the data when `None`.
    pub noise_m: Option<f64>,
}

impl Default for TurningOptions {
    fn default() -> Self {
        TurningOptions {
            window_periods: 0.125,
            hysteresis_sigma: 5.0,
            noise_m: None,
        }
    }
}

/// One extremum of x(t).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TurningPoint {
    /// Time of zero velocity (s).
    pub t_s: f64,
    /// Displacement there (m), in the frame of the data.
    pub x_m: f64,
    /// True for a maximum.
    pub is_max: bool,
}

/// The turning points of a record with the scales used to find them.
#[derive(Debug, Clone)]
pub struct TurningPoints {
    /// In time order; the first is the release when the record holds it.
    pub points: Vec<TurningPoint>,
    /// Period of the highest spectral peak (s).
    pub period_s: f64,
    /// Noise of x (m): given, or estimated from fourth differences.
    pub noise_m: f64,
}

/// Noise standard deviation of a smooth signal sampled densely: from the
/// median of |fourth differences| (Gaussian: sd = median / 0.6745 / sqrt(70)).
pub fn estimate_noise_m(x_m: &[f64]) -> f64 {
    if x_m.len() < 8 {
        return 0.0;
    }
    let mut d4: Vec<f64> = x_m
        .windows(5)
        .map(|w| (w[0] - 4.0 * w[1] + 6.0 * w[2] - 4.0 * w[3] + w[4]).abs())
        .collect();
    let mid = d4.len() / 2;
    let (_, med, _) = d4.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    *med / 0.6745 / 70f64.sqrt()
}

/// Period (s) of the highest peak of the spectrum of x, and that peak's power
/// over the median power (a prominence; white noise gives about 10-20).
pub fn dominant_period_s(t_s: &[f64], x_m: &[f64]) -> Option<(f64, f64)> {
    let n = t_s.len();
    if n < 8 {
        return None;
    }
    let dt = median_step(t_s);
    let span = t_s[n - 1] - t_s[0];
    let m = ((span / dt).round() as usize + 1).max(8);
    // Linear resampling on a uniform grid.
    let mut grid = Vec::with_capacity(m);
    let mut j = 0;
    for i in 0..m {
        let t = t_s[0] + i as f64 * dt;
        while j + 2 < n && t_s[j + 1] < t {
            j += 1;
        }
        let f = ((t - t_s[j]) / (t_s[j + 1] - t_s[j])).clamp(0.0, 1.0);
        grid.push(x_m[j] + f * (x_m[j + 1] - x_m[j]));
    }
    let mean = grid.iter().sum::<f64>() / m as f64;
    let nfft = (4 * m).next_power_of_two();
    let mut buf: Vec<rustfft::num_complex::Complex<f64>> = (0..nfft)
        .map(|i| rustfft::num_complex::Complex::new(if i < m { grid[i] - mean } else { 0.0 }, 0.0))
        .collect();
    rustfft::FftPlanner::new()
        .plan_fft_forward(nfft)
        .process(&mut buf);
    let power: Vec<f64> = buf[..nfft / 2].iter().map(|c| c.norm_sqr()).collect();
    // Skip the lowest bins: periods longer than the record are not oscillations.
    let k_min = (2 * nfft / m).max(2);
    if k_min + 2 >= power.len() {
        return None;
    }
    let (k, &pk) = power
        .iter()
        .enumerate()
        .skip(k_min)
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    if pk <= 0.0 || k + 1 >= power.len() {
        return None;
    }
    let (a, b, c) = (
        power[k - 1].max(1e-300).ln(),
        pk.ln(),
        power[k + 1].max(1e-300).ln(),
    );
    let denom = a - 2.0 * b + c;
    let shift = if denom < 0.0 {
        0.5 * (a - c) / denom
    } else {
        0.0
    };
    let f_hz = (k as f64 + shift.clamp(-0.5, 0.5)) / (nfft as f64 * dt);
    let mut sorted: Vec<f64> = power[k_min..].to_vec();
    let mid = sorted.len() / 2;
    let (_, med, _) = sorted.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    let prominence = if *med > 0.0 { pk / *med } else { f64::INFINITY };
    Some((1.0 / f_hz, prominence))
}

/// Median of the sampling steps (s).
pub fn median_step(t_s: &[f64]) -> f64 {
    let mut d: Vec<f64> = t_s.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return f64::NAN;
    }
    let mid = d.len() / 2;
    let (_, med, _) = d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    *med
}

/// Finds the turning points of x(t). `t_s` must be strictly increasing.
///
/// Errors when the record is too short, constant, or holds no oscillation
/// that stands out of the noise.
pub fn find_turning_points(
    t_s: &[f64],
    x_m: &[f64],
    opts: &TurningOptions,
) -> Result<TurningPoints> {
    let n = t_s.len();
    if n != x_m.len() {
        return Err(Error::invalid(
            "time and displacement columns differ in length",
        ));
    }
    if n < 16 {
        return Err(Error::invalid(format!(
            "record too short: {n} samples, expected at least 16"
        )));
    }
    let (lo, hi) = x_m
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    let scale = lo.abs().max(hi.abs()).max(1e-300);
    if hi - lo <= 1e-12 * scale {
        return Err(Error::invalid(format!(
            "constant signal: the displacement stays at {lo} m; expected an oscillation"
        )));
    }
    let noise_m = opts.noise_m.unwrap_or_else(|| estimate_noise_m(x_m));
    let (period_s, prominence) = dominant_period_s(t_s, x_m)
        .ok_or_else(|| Error::invalid("no oscillation found: the spectrum has no peak"))?;
    let dt = median_step(t_s);
    if period_s < 8.0 * dt || prominence < 30.0 {
        return Err(Error::invalid(format!(
            "no oscillation found: the strongest spectral line (period {period_s:.4} s) is \
             {prominence:.1} times the median power, expected a line well above the noise \
             resolved by at least 8 samples per period"
        )));
    }

    // Local straight-line slope over +-m samples, clipped at the ends.
    let m = ((period_s / (10.0 * dt)).round() as usize).max(2);
    let t0 = t_s[0];
    let mut ps = vec![[0.0f64; 5]; n + 1];
    for i in 0..n {
        let tt = t_s[i] - t0;
        let x = x_m[i];
        let p = ps[i];
        ps[i + 1] = [
            p[0] + 1.0,
            p[1] + tt,
            p[2] + x,
            p[3] + tt * tt,
            p[4] + tt * x,
        ];
    }
    let mut v = vec![0.0; n];
    let mut thr = vec![0.0; n];
    for i in 0..n {
        let a = i.saturating_sub(m);
        let b = (i + m + 1).min(n);
        let s: Vec<f64> = (0..5).map(|k| ps[b][k] - ps[a][k]).collect();
        let stt = s[3] - s[1] * s[1] / s[0];
        let stx = s[4] - s[1] * s[2] / s[0];
        v[i] = if stt > 0.0 { stx / stt } else { 0.0 };
        thr[i] = opts.hysteresis_sigma * noise_m / stt.max(1e-300).sqrt();
    }
    // Tiny floor so that exact (noise-free) flat stretches do not count as motion.
    let v_peak = v.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    let floor = 1e-9 * v_peak;

    // Hysteresis detector: candidates are (guess index, is_max).
    let mut cands: Vec<(usize, bool)> = Vec::new();
    let mut state = 0i8;
    let mut last_strong = 0usize;
    for i in 0..n {
        let th = thr[i].max(floor);
        let dir = if v[i] > th {
            1
        } else if v[i] < -th {
            -1
        } else {
            0
        };
        if dir == 0 {
            continue;
        }
        if state == 0 {
            // First motion: the release is where the velocity last was ~0 before it.
            let mut g = i;
            while g > 0 && v[g].abs() > thr[g].max(floor) / opts.hysteresis_sigma {
                g -= 1;
            }
            cands.push((g, dir < 0));
        } else if dir != state {
            let range = last_strong..=i;
            let g = if state > 0 {
                range.max_by(|&a, &b| x_m[a].total_cmp(&x_m[b]))
            } else {
                range.min_by(|&a, &b| x_m[a].total_cmp(&x_m[b]))
            }
            .unwrap_or(i);
            cands.push((g, state > 0));
        }
        state = dir;
        last_strong = i;
    }
    // A stop: the motion ends at rest and stays so for at least a window.
    let h = opts.window_periods * period_s;
    if state != 0 {
        let mut g = last_strong;
        while g + 1 < n
            && v[g].abs() > thr[g].max(floor) / opts.hysteresis_sigma
            && v[g] * state as f64 > 0.0
        {
            g += 1;
        }
        if t_s[n - 1] - t_s[g] >= h {
            cands.push((g, state > 0));
        }
    }

    // Refinement: a wide first pass, then passes with w from the neighbours.
    let w0 = 2.0 * PI / period_s;
    let mut pts: Vec<TurningPoint> = Vec::with_capacity(cands.len());
    for &(g, is_max) in &cands {
        if let Some((t, x)) = refine(t_s, x_m, t_s[g], w0, 2.0 * h, 1.5 * h) {
            pts.push(TurningPoint {
                t_s: t,
                x_m: x,
                is_max,
            });
        }
    }
    for _pass in 0..3 {
        let omegas = local_omegas(&pts, w0);
        let mut next = Vec::with_capacity(pts.len());
        for (p, &w) in pts.iter().zip(&omegas) {
            match refine(t_s, x_m, p.t_s, w, h, 0.25 * h) {
                Some((t, x)) => next.push(TurningPoint {
                    t_s: t,
                    x_m: x,
                    is_max: p.is_max,
                }),
                None => next.push(*p),
            }
        }
        pts = next;
    }
    // Two refinements that met on one extremum: keep the first.
    pts.dedup_by(|b, a| b.t_s - a.t_s < 0.25 * h);
    Ok(TurningPoints {
        points: pts,
        period_s,
        noise_m,
    })
}

/// w at each turning point from the spacing of its neighbours (half a period
/// apart); the spectral value where the spacing is implausible.
fn local_omegas(pts: &[TurningPoint], w0: f64) -> Vec<f64> {
    let half0 = PI / w0;
    let ok = |dt: f64| dt > 0.5 * half0 && dt < 2.0 * half0;
    (0..pts.len())
        .map(|i| {
            let before = (i > 0)
                .then(|| pts[i].t_s - pts[i - 1].t_s)
                .filter(|&d| ok(d));
            let after = (i + 1 < pts.len())
                .then(|| pts[i + 1].t_s - pts[i].t_s)
                .filter(|&d| ok(d));
            match (before, after) {
                (Some(a), Some(b)) => 2.0 * PI / (a + b),
                (Some(a), None) | (None, Some(a)) => PI / a,
                (None, None) => w0,
            }
        })
        .collect()
}

/// Least-squares piecewise-cosine fit at a fixed t_n: (rss, x_n).
///
/// At the edge of the record (a release at the first sample, or a record that
/// ends at a turning point) only one side has data; its curvature then has
/// nothing to be checked against, so that side also gets a (cos - 1)^2 term
/// (~ t^4), which keeps x_n unbiased when the local frequency differs from w.
fn piecewise_fit(t: &[f64], x: &[f64], tn: f64, w: f64) -> Option<(f64, f64)> {
    let n_before = t.iter().filter(|&&ti| ti < tn).count();
    let n_after = t.len() - n_before;
    let use_b = n_before >= 3;
    let use_a = n_after >= 3;
    let one_sided = use_b != use_a;
    let ncol = 1 + use_b as usize + use_a as usize + one_sided as usize;
    if t.len() < ncol + 2 {
        return None;
    }
    let basis = |ti: f64, row: &mut [f64; 4]| {
        let c = (w * (ti - tn)).cos() - 1.0;
        row[0] = 1.0;
        let mut k = 1;
        if use_b {
            row[k] = if ti < tn { c } else { 0.0 };
            k += 1;
        }
        if use_a {
            row[k] = if ti >= tn { c } else { 0.0 };
            k += 1;
        }
        if one_sided {
            row[k] = c * c;
        }
    };
    let mut ata = DMatrix::<f64>::zeros(ncol, ncol);
    let mut atb = DVector::<f64>::zeros(ncol);
    let mut row = [0.0f64; 4];
    let xm = x.iter().sum::<f64>() / x.len() as f64;
    for (&ti, &xi) in t.iter().zip(x) {
        basis(ti, &mut row);
        let y = xi - xm;
        for a in 0..ncol {
            atb[a] += row[a] * y;
            for b in 0..ncol {
                ata[(a, b)] += row[a] * row[b];
            }
        }
    }
    let sol = ata.cholesky()?.solve(&atb);
    // The RSS directly from the residuals, for accuracy near exact fits.
    let mut rss = 0.0;
    for (&ti, &xi) in t.iter().zip(x) {
        basis(ti, &mut row);
        let f: f64 = (0..ncol).map(|a| row[a] * sol[a]).sum();
        rss += (xi - xm - f).powi(2);
    }
    Some((rss, xm + sol[0]))
}

/// Refines one turning point: window |t - centre| <= half_window, t_n searched
/// within centre +- search.
fn refine(
    t_s: &[f64],
    x_m: &[f64],
    centre: f64,
    w: f64,
    half_window: f64,
    search: f64,
) -> Option<(f64, f64)> {
    let a = t_s.partition_point(|&t| t < centre - half_window);
    let b = t_s.partition_point(|&t| t <= centre + half_window);
    if b < a + 6 {
        return None;
    }
    let (t, x) = (&t_s[a..b], &x_m[a..b]);
    let cost = |tn: f64| {
        piecewise_fit(t, x, tn, w)
            .map(|r| r.0)
            .unwrap_or(f64::INFINITY)
    };
    // Keep t_n inside the data so both sides keep a few samples.
    let lo = (centre - search).max(t[0]);
    let hi = (centre + search).min(t[t.len() - 1]);
    if hi <= lo {
        return None;
    }
    let k = 40;
    let step = (hi - lo) / k as f64;
    let (mut best, mut best_c) = (lo, f64::INFINITY);
    for i in 0..=k {
        let tn = lo + step * i as f64;
        let c = cost(tn);
        if c < best_c {
            best = tn;
            best_c = c;
        }
    }
    // Golden-section search in the bracket around the best grid point.
    let (mut l, mut r) = ((best - step).max(lo), (best + step).min(hi));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut c1 = r - g * (r - l);
    let mut c2 = l + g * (r - l);
    let (mut f1, mut f2) = (cost(c1), cost(c2));
    let tol = 1e-12 * (t[t.len() - 1] - t[0]).max(1e-300) + 1e-15 * centre.abs();
    while r - l > tol {
        if f1 <= f2 {
            r = c2;
            c2 = c1;
            f2 = f1;
            c1 = r - g * (r - l);
            f1 = cost(c1);
        } else {
            l = c1;
            c1 = c2;
            f1 = f2;
            c2 = l + g * (r - l);
            f2 = cost(c2);
        }
    }
    let tn = 0.5 * (l + r);
    let (_, xn) = piecewise_fit(t, x, tn, w)?;
    Some((tn, xn))
}
