//! The force fundamental over a recording's bead-free samples: a model-free
//! look at the sensor chain from the recording itself.
//!
//! Between impacts the beads exert no force on the enclosure, so there the
//! force channel reads only `g [(M + dM) a + c v]` plus noise, exactly what
//! an empty-enclosure recording would read at the same drive. Collisions are
//! short: in the simulator's sack2013 records (40 kHz) 87 % of the samples
//! carry no bead force on the horizontal preset and 78 % on the vertical
//! one. Those samples give an internal empty reference whose precision is
//! set by the sensor noise alone, not by how well the granular model
//! predicts this recording's bead force.
//!
//! # Method
//!
//! Over a span of whole periods the force is fitted as
//! `x(t) = 2 Re[F e^{j w t}] + d` (t from the span's start, the convention of
//! [`super::harmonics::ChannelCoeffs`]) by iteratively reweighted least
//! squares with Tukey's biweight (c = 4.685 robust sigmas, the sigma from the
//! median absolute residual), which ignores the impacts as long as they
//! occupy fewer than half of the samples. The quiet samples are then those
//! within 3.5 sigma of the fit and farther than [`GUARD_S`] from any sample
//! outside it, and F is their ordinary least-squares estimate, with its
//! noise E|dF|^2 from their residual variance.
//!
//! The fit is refused (`None`) when fewer than [`MIN_QUIET_FRACTION`] of the
//! samples are quiet, when the quiet samples do not cover the drive's phase
//! well enough to separate the cosine from the sine, or when their residual
//! is not white: its sigma more than [`MAX_NOISE_RATIO`] times the one the
//! differences of neighbouring samples give (a smooth bead load, such as a
//! bed resting on the floor, that the cut cannot tell from noise), or when its
//! variance differs between eighths of the cycle by more than
//! [`MAX_PHASE_VARIANCE_RATIO`] (impacts on more than half of the samples in
//! part of the cycle, which the robust fit could not separate).

use super::harmonics::Span;
use nalgebra::{Matrix3, Vector3};
use rustfft::num_complex::Complex64 as C;
use std::f64::consts::PI;

/// Least share of a span's samples that must be quiet.
pub const MIN_QUIET_FRACTION: f64 = 0.3;

/// Samples this close to an impact are not quiet either (s): impacts come in
/// clusters (a bed's collision sequence, a transducer's ringing) whose small
/// members hide under the cut. On the vertical preset's lag test the fitted
/// lag moved from -3.5 to -0.8 standard errors off the planted one with a
/// guard of 0.1 ms and stayed there with 0.2 to 1 ms.
pub const GUARD_S: f64 = 2e-4;

/// Least relative noise of the quiet coefficient: no sensor chain is
/// calibrated or modelled better than 10 ppm, so a noise-free record must
/// not be held to rounding error.
pub const REL_FLOOR: f64 = 1e-5;

/// Largest ratio of the quiet residual's sigma to the sigma its sample
/// differences give (1 for white noise).
pub const MAX_NOISE_RATIO: f64 = 1.5;

/// Largest ratio between the quiet residual's variances in eighths of the
/// drive cycle (1 for noise that does not depend on the phase).
pub const MAX_PHASE_VARIANCE_RATIO: f64 = 3.0;

/// The force fundamental over the quiet samples of one span.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuietFit {
    /// Two-sided coefficient at the drive frequency, N.
    pub f: C,
    /// Its noise E|dF|^2, N^2 (at least ([`REL_FLOOR`] |F|)^2).
    pub noise_f: f64,
    /// Share of the span's samples that were quiet.
    pub fraction: f64,
    /// Robust residual sigma of the quiet samples, N.
    pub sigma_n: f64,
}

/// Solves the 3x3 normal equations of the basis (cos, sin, 1) weighted by `w`;
/// returns the coefficients and the inverse matrix.
fn solve(x: &[f64], basis: &[[f64; 3]], w: &[f64]) -> Option<([f64; 3], Matrix3<f64>)> {
    let mut a = Matrix3::<f64>::zeros();
    let mut b = Vector3::<f64>::zeros();
    for ((xi, bi), &wi) in x.iter().zip(basis).zip(w) {
        if wi != 0.0 {
            let v = Vector3::from(*bi);
            b += v * (wi * xi);
            a += v * v.transpose() * wi;
        }
    }
    let inv = a.try_inverse()?;
    let p = inv * b;
    Some(([p[0], p[1], p[2]], inv))
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let m = v.len() / 2;
    v.select_nth_unstable_by(m, |a, b| a.total_cmp(b));
    v[m]
}

/// The force fundamental over the bead-free samples of `span` (see the
/// module docs), or `None` when too few samples are quiet.
pub fn quiet_fundamental(x: &[f64], dt_s: f64, drive_hz: f64, span: Span) -> Option<QuietFit> {
    let t_w = span.periods as f64 / drive_hz;
    let n = ((t_w / dt_s).ceil() as usize).min(x.len().saturating_sub(span.start));
    if n < 64 {
        return None;
    }
    let xs = &x[span.start..span.start + n];
    let w0 = 2.0 * PI * drive_hz;
    let basis: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let ph = w0 * i as f64 * dt_s;
            [ph.cos(), ph.sin(), 1.0]
        })
        .collect();
    let resid = |p: &[f64; 3]| -> Vec<f64> {
        xs.iter()
            .zip(&basis)
            .map(|(xi, b)| xi - p[0] * b[0] - p[1] * b[1] - p[2] * b[2])
            .collect()
    };
    // Start from the median-centred L2 fit, then biweight iterations.
    let mut w = vec![1.0; n];
    let (mut p, _) = solve(xs, &basis, &w)?;
    let mut sigma = f64::INFINITY;
    for _ in 0..30 {
        let r = resid(&p);
        let s = 1.4826 * median(r.iter().map(|v| v.abs()).collect());
        if !(s.is_finite() && s > 0.0) {
            // exact zeros everywhere off the impacts (noise-free records)
            sigma = s.max(1e-12);
            break;
        }
        let c = 4.685 * s;
        for (wi, ri) in w.iter_mut().zip(&r) {
            let u = ri / c;
            *wi = if u.abs() < 1.0 {
                (1.0 - u * u).powi(2)
            } else {
                0.0
            };
        }
        let (q, _) = solve(xs, &basis, &w)?;
        let step = (q[0] - p[0]).hypot(q[1] - p[1]);
        p = q;
        let settled = (s - sigma).abs() <= 1e-3 * s && step <= 1e-6 * p[0].hypot(p[1]).max(s);
        sigma = s;
        if settled {
            break;
        }
    }
    // The quiet samples and their ordinary least squares.
    let r = resid(&p);
    let cut = 3.5 * sigma;
    let guard = (GUARD_S / dt_s).ceil() as usize;
    let hitm: Vec<bool> = r.iter().map(|v| v.abs() > cut).collect();
    let mut q = vec![1.0; n];
    for (i, &h) in hitm.iter().enumerate() {
        if h {
            q[i.saturating_sub(guard)..=(i + guard).min(n - 1)].fill(0.0);
        }
    }
    let n_q: f64 = q.iter().sum();
    let fraction = n_q / n as f64;
    if fraction < MIN_QUIET_FRACTION {
        return None;
    }
    let (p, inv) = solve(xs, &basis, &q)?;
    // Phase coverage: the cos/sin block of the normal matrix must be close
    // to the n_q/2 identity of a uniform coverage (variance inflation <= 4).
    let infl = (inv[(0, 0)] + inv[(1, 1)]) * n_q / 4.0;
    if !infl.is_finite() || infl > 4.0 {
        return None;
    }
    let r = resid(&p);
    let ss: f64 = r.iter().zip(&q).map(|(v, qi)| qi * v * v).sum();
    let var = ss / (n_q - 3.0).max(1.0);
    // White sensor noise: the scatter of neighbouring quiet samples' differences
    // tells the same sigma. A smooth load the beads keep up over a long part
    // of the cycle (a bed resting on the floor) is not noise, but would pass
    // the cut: its residual is far larger than its differences.
    let d: Vec<f64> = (1..n)
        .filter(|&i| q[i] > 0.0 && q[i - 1] > 0.0)
        .map(|i| (r[i] - r[i - 1]).abs())
        .collect();
    let sigma_diff = 1.4826 * median(d) / std::f64::consts::SQRT_2;
    if var.sqrt().is_nan() || var.sqrt() > MAX_NOISE_RATIO * sigma_diff.max(1e-12) {
        return None;
    }
    // Sensor noise does not care about the drive's phase; impacts crowded
    // into part of the cycle that the cut could not remove make the scatter
    // differ from one eighth of the cycle to the next.
    let mut bins = [(0.0f64, 0.0f64); 8];
    for (i, (v, qi)) in r.iter().zip(&q).enumerate() {
        if *qi > 0.0 {
            let ph = (drive_hz * i as f64 * dt_s).fract();
            let b = ((ph * 8.0) as usize).min(7);
            bins[b].0 += v * v;
            bins[b].1 += 1.0;
        }
    }
    let vars: Vec<f64> = bins
        .iter()
        .filter(|b| b.1 >= 16.0)
        .map(|b| b.0 / b.1)
        .collect();
    let (lo, hi) = vars
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
    if vars.len() < 6 || hi.is_nan() || hi > MAX_PHASE_VARIANCE_RATIO * lo.max(1e-300) {
        return None;
    }
    // x = 2 Re[F e^{jwt}] = 2 F_re cos - 2 F_im sin: F = (p0 - j p1) / 2.
    let f = C::new(0.5 * p[0], -0.5 * p[1]);
    let noise_f = (0.25 * var * (inv[(0, 0)] + inv[(1, 1)])).max((REL_FLOOR * f.norm()).powi(2));
    Some(QuietFit {
        f,
        noise_f,
        fraction,
        sigma_n: var.sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diagnose::shaker::harmonics::tapered_coeffs;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// A sinusoid with noise and bursts of one-sided impacts of random size
    /// (10 samples each) on about a quarter of the samples: the quiet share
    /// is what is left outside the bursts and their guards, and the fit
    /// recovers the sinusoid's
    /// coefficient (the tapered coefficient of the impact-free signal, the
    /// slow obvious reference) within its stated noise; the plain
    /// coefficient of the whole record is far off.
    #[test]
    fn quiet_fit_ignores_impacts() {
        let (hz, dt) = (7.0, 1.0 / 8000.0);
        let span = Span {
            start: 0,
            periods: 20,
        };
        let n = (20.0 / hz / dt) as usize + 8;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.02).unwrap();
        let clean: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 * dt;
                3.0 * (2.0 * PI * hz * t + 0.7).cos() + 0.1
            })
            .collect();
        let noisy: Vec<f64> = clean.iter().map(|c| c + noise.sample(&mut rng)).collect();
        let mut burst = vec![false; n];
        let mut i = 0;
        while i < n {
            if rng.random_bool(0.03) {
                burst[i..(i + 10).min(n)].iter_mut().for_each(|b| *b = true);
                i += 10;
            } else {
                i += 1;
            }
        }
        let hit: Vec<f64> = noisy
            .iter()
            .zip(&burst)
            .map(|(v, &b)| {
                if b {
                    v + rng.random_range(0.5..20.0)
                } else {
                    *v
                }
            })
            .collect();
        let g = (GUARD_S / dt).ceil() as usize;
        let free = (0..n)
            .filter(|&i| {
                !burst[i.saturating_sub(g)..=(i + g).min(n - 1)]
                    .iter()
                    .any(|&b| b)
            })
            .count() as f64
            / (20.0 / hz / dt).ceil();
        let truth = tapered_coeffs(&clean, dt, hz, span, &[hz])[0];
        let q = quiet_fundamental(&hit, dt, hz, span).unwrap();
        let err = (q.f - truth).norm();
        assert!(free > 0.5 && free < 0.8, "{free}");
        assert!((q.fraction - free).abs() < 0.01, "{q:?} vs {free}");
        assert!(
            err < 4.0 * q.noise_f.sqrt(),
            "{err} vs {}",
            q.noise_f.sqrt()
        );
        assert!((q.sigma_n - 0.02).abs() < 0.002, "{q:?}");
        let plain = tapered_coeffs(&hit, dt, hz, span, &[hz])[0];
        assert!((plain - truth).norm() > 100.0 * err);
    }

    /// A smooth bead load that never lets go (half-wave rectified at the
    /// drive, as a bed resting on the floor would press) or impacts on
    /// most samples: no quiet fit.
    #[test]
    fn busy_records_are_refused() {
        let (hz, dt) = (7.0, 1.0 / 8000.0);
        let span = Span {
            start: 0,
            periods: 10,
        };
        let n = (10.0 / hz / dt) as usize + 8;
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let noise = Normal::new(0.0, 0.02).unwrap();
        let drive = |i: usize| (2.0 * PI * hz * i as f64 * dt).cos();
        let resting: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 * dt;
                drive(i) + (2.0 * PI * hz * t + 1.0).sin().max(0.0) + noise.sample(&mut rng)
            })
            .collect();
        assert_eq!(quiet_fundamental(&resting, dt, hz, span), None);
        // impacts on 90 % of the samples in the first 60 % of every cycle
        let busy: Vec<f64> = (0..n)
            .map(|i| {
                let ph = (hz * i as f64 * dt).fract();
                let hit = if ph < 0.6 && rng.random_bool(0.9) {
                    rng.random_range(0.5..20.0)
                } else {
                    0.0
                };
                drive(i) + hit + noise.sample(&mut rng)
            })
            .collect();
        assert_eq!(quiet_fundamental(&busy, dt, hz, span), None);
    }
}
