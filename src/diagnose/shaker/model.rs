//! The forward model of the measured force harmonics under a set of
//! [`Effects`], the whitened residuals against the ensemble's prediction,
//! and a small Gauss-Newton fit of any subset of the effects' parameters.
//!
//! The bead force is the declared ensemble's mean unless
//! [`Effects::tangential_restitution`] is set: then it is interpolated in
//! beta between ensembles simulated at a few tangential restitutions
//! ([`HarmObs::b_grid`]; quadratic through the three nearest, linear with
//! two), with the covariance of the nearest of them.

use super::stats::{t2_sf, Cov2};
use rustfft::num_complex::Complex64 as C;
use std::f64::consts::PI;

/// The sizes of the catalogue's linear effects (the neutral set is all zero
/// and a unit gain). Conventions follow `power` and `render::sensors`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Effects {
    /// Delay of the accelerometer channel behind the force channel, s.
    pub lag_s: f64,
    /// Cut-off of a first-order high-pass on the accelerometer, Hz (0: none).
    pub highpass_hz: f64,
    /// Enclosure mass missing from the experiment file, kg.
    pub mass_kg: f64,
    /// Viscous force c v on the enclosure, N s/m.
    pub air_damping_n_s_m: f64,
    /// Force reading per true force (1: calibrated).
    pub gain: f64,
    /// Tangential restitution beta of the beads (`particle-friction`);
    /// `None`: the declared experiment's.
    pub tangential_restitution: Option<f64>,
}

impl Default for Effects {
    fn default() -> Self {
        Effects {
            lag_s: 0.0,
            highpass_hz: 0.0,
            mass_kg: 0.0,
            air_damping_n_s_m: 0.0,
            gain: 1.0,
            tangential_restitution: None,
        }
    }
}

/// The ensemble's bead force at one harmonic for one tangential restitution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridPoint {
    /// Tangential restitution beta simulated.
    pub beta: f64,
    /// Mean of b_k conj(u)^k, N.
    pub mean: C,
    /// Covariance of its (re, im) over the members, N^2.
    pub cov: Cov2,
}

/// The bead force (mean, covariance) at `beta` from `grid` (sorted by beta).
pub fn interpolate(grid: &[GridPoint], beta: f64) -> (C, Cov2) {
    let n = grid.len();
    let nearest = (0..n)
        .min_by(|&i, &j| {
            (grid[i].beta - beta)
                .abs()
                .total_cmp(&(grid[j].beta - beta).abs())
        })
        .unwrap_or(0);
    let cov = grid[nearest].cov;
    if n == 1 {
        return (grid[0].mean, cov);
    }
    // The nearest min(n, 3) points, consecutive in beta.
    let m = n.min(3);
    let lo = nearest.saturating_sub(m / 2).min(n - m);
    let pts = &grid[lo..lo + m];
    let mut mean = C::new(0.0, 0.0);
    for (i, p) in pts.iter().enumerate() {
        let mut l = 1.0;
        for (j, q) in pts.iter().enumerate() {
            if i != j {
                l *= (beta - q.beta) / (p.beta - q.beta);
            }
        }
        mean += p.mean * l;
    }
    (mean, cov)
}

/// One harmonic of one recording over one span, as the fit sees it.
#[derive(Debug, Clone)]
pub struct HarmObs {
    /// Harmonic number.
    pub k: usize,
    /// Measured force coefficient (declared corrections applied), N.
    pub f: C,
    /// Measured acceleration coefficient (declared corrections applied), m/s^2.
    pub a: C,
    /// Ensemble mean of the bead force, in the frame of the drive's phase
    /// (multiplied by conj(u)^k, u the unit phasor of the fundamental), N.
    pub b_mean: C,
    /// Ensemble covariance of (re, im) of the bead force (per member), N^2.
    pub b_cov: Cov2,
    /// The bead force at other tangential restitutions (the declared one
    /// included), sorted by beta; empty when only the declared was simulated.
    pub b_grid: Vec<GridPoint>,
    /// Sensor noise E|c|^2 of the force coefficient, N^2.
    pub noise_f: f64,
    /// Noise E|c|^2 of the acceleration coefficient, (m/s^2)^2.
    pub noise_a: f64,
}

/// One recording over one span.
#[derive(Debug, Clone)]
pub struct Obs {
    /// Index of the recording in the diagnosis's list (empty ones after the full).
    pub rec: usize,
    /// Fundamental, rad/s.
    pub w: f64,
    /// Declared enclosure mass, kg.
    pub m_decl: f64,
    /// Mass moving rigidly with the enclosure besides it: the beads of a
    /// locked-granulate reference (0 otherwise), kg.
    pub m_rigid: f64,
    /// Ensemble members (0 for an empty enclosure: no bead force).
    pub n_ens: usize,
    /// Harmonics 1..=K.
    pub h: Vec<HarmObs>,
}

impl Obs {
    /// Degrees of freedom of the covariance estimate of a term.
    pub fn nu(&self) -> f64 {
        if self.n_ens == 0 {
            20.0
        } else {
            (self.n_ens as f64 - 2.0).max(1.0)
        }
    }
}

/// The true acceleration coefficient at harmonic `k` from the measured one.
pub fn true_accel(a: C, k: usize, w1: f64, e: &Effects) -> C {
    let w = k as f64 * w1;
    let mut t = a * C::from_polar(1.0, w * e.lag_s);
    if e.highpass_hz > 0.0 {
        // 1 / H(jw) = 1 + 1 / (j w tau) = 1 - j w_c / w.
        t *= C::new(1.0, -2.0 * PI * e.highpass_hz / w);
    }
    t
}

/// Predicted measured force coefficient and its covariance at harmonic index `i`.
pub fn predict(o: &Obs, i: usize, e: &Effects) -> (C, Cov2) {
    let h = &o.h[i];
    let a1 = true_accel(o.h[0].a, 1, o.w, e);
    let u = if a1.norm() > 0.0 {
        a1 / a1.norm()
    } else {
        C::new(1.0, 0.0)
    };
    let uk = u.powu(h.k as u32);
    let ak = true_accel(h.a, h.k, o.w, e);
    let wk = h.k as f64 * o.w;
    let (b_mean, b_cov) = match e.tangential_restitution {
        Some(beta) if !h.b_grid.is_empty() => interpolate(&h.b_grid, beta),
        _ => (h.b_mean, h.b_cov),
    };
    let m = o.m_decl + o.m_rigid + e.mass_kg;
    let f_true = ak * m + ak * e.air_damping_n_s_m / C::new(0.0, wk) + b_mean * uk;
    let infl = if o.n_ens > 0 {
        1.0 + 1.0 / o.n_ens as f64
    } else {
        0.0
    };
    let noise = 0.5 * (h.noise_f + m * m * h.noise_a);
    let cov = b_cov
        .rotated(uk.arg())
        .combine(e.gain * e.gain * infl, &Cov2::iso(noise), 1.0);
    (f_true * e.gain, cov)
}

/// Whitened residual (2 reals) of harmonic index `i`.
pub fn whitened(o: &Obs, i: usize, e: &Effects) -> [f64; 2] {
    let (p, cov) = predict(o, i, e);
    let d = o.h[i].f - p;
    let w = cov.whitener();
    [w[0][0] * d.re, w[1][0] * d.re + w[1][1] * d.im]
}

/// Which parameter of [`Effects`] a fit varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    /// `sensor-lag`: the accelerometer's delay (s).
    Lag,
    /// `accelerometer-highpass`: its corner frequency (Hz).
    Highpass,
    /// `enclosure-mass`: the undeclared mass (kg).
    Mass,
    /// `air-damping`: the viscous coefficient (N s/m).
    Air,
    /// `force-gain`: the force transducer's gain.
    Gain,
    /// The beads' tangential restitution (interpolated between ensembles).
    Beta,
}

impl Param {
    /// Key in the JSON `params` object.
    pub fn key(self) -> &'static str {
        match self {
            Param::Lag => "lag_s",
            Param::Highpass => "highpass_hz",
            Param::Mass => "mass_kg",
            Param::Air => "air_damping_n_s_m",
            Param::Gain => "gain",
            Param::Beta => "tangential_restitution",
        }
    }
    fn get(self, e: &Effects) -> f64 {
        match self {
            Param::Lag => e.lag_s,
            Param::Highpass => e.highpass_hz,
            Param::Mass => e.mass_kg,
            Param::Air => e.air_damping_n_s_m,
            Param::Gain => e.gain,
            Param::Beta => e.tangential_restitution.unwrap_or(f64::NAN),
        }
    }
    fn set(self, e: &mut Effects, v: f64) {
        match self {
            Param::Lag => e.lag_s = v,
            Param::Highpass => e.highpass_hz = v,
            Param::Mass => e.mass_kg = v,
            Param::Air => e.air_damping_n_s_m = v,
            Param::Gain => e.gain = v,
            Param::Beta => e.tangential_restitution = Some(v),
        }
    }
    /// Step of the numerical derivative.
    fn step(self) -> f64 {
        match self {
            Param::Lag => 1e-6,
            Param::Highpass => 1e-3,
            Param::Mass => 1e-4,
            Param::Air => 1e-3,
            Param::Gain => 1e-5,
            Param::Beta => 1e-3,
        }
    }
    /// Lower bound of the physical range.
    fn lower(self) -> Option<f64> {
        match self {
            Param::Highpass | Param::Air => Some(0.0),
            Param::Gain => Some(1e-6),
            Param::Beta => Some(-1.0),
            _ => None,
        }
    }
    /// Upper bound of the fitted range (beta: the frictional branch up to
    /// sticking, where the loss of tangential energy, 1 - beta^2, peaks).
    fn upper(self) -> Option<f64> {
        match self {
            Param::Beta => Some(0.0),
            _ => None,
        }
    }
}

/// The result of a fit.
#[derive(Debug, Clone)]
pub struct FitResult {
    /// The fitted effects.
    pub effects: Effects,
    /// Standard error of each fitted parameter (same order as asked).
    pub stderr: Vec<f64>,
    /// Sum of squared whitened residuals.
    pub chi2: f64,
    /// Number of real data (2 per term).
    pub n_data: usize,
    /// Combined consistency p-value of the terms (Fisher's method over
    /// each term's F(2, nu) tail).
    pub p_value: f64,
    /// Whether a parameter ended on its physical bound.
    pub at_bound: bool,
}

/// The terms (observation, harmonic index) a statistic runs over.
pub type Terms<'a> = Vec<(&'a Obs, usize)>;

/// chi^2, data count and Fisher p-value of `terms` under `e`.
pub fn score(terms: &Terms, e: &Effects) -> (f64, usize, f64) {
    let mut chi2 = 0.0;
    let mut fisher = 0.0;
    for &(o, i) in terms {
        let r = whitened(o, i, e);
        let t = r[0] * r[0] + r[1] * r[1];
        chi2 += t;
        fisher += -2.0 * t2_sf(t, o.nu()).max(1e-300).ln();
    }
    let n = 2 * terms.len();
    (chi2, n, super::stats::chi2_sf(fisher, n))
}

/// Gauss-Newton fit of `params` (starting from `start`) over `terms`.
pub fn fit(terms: &Terms, params: &[Param], start: &Effects) -> FitResult {
    let resid =
        |e: &Effects| -> Vec<f64> { terms.iter().flat_map(|&(o, i)| whitened(o, i, e)).collect() };
    let np = params.len();
    let mut e = *start;
    let mut jtj_inv = nalgebra::DMatrix::<f64>::zeros(np, np);
    for _ in 0..30 {
        let r0 = resid(&e);
        let mut jac = nalgebra::DMatrix::<f64>::zeros(r0.len(), np);
        for (j, &p) in params.iter().enumerate() {
            let h = p.step();
            let (mut ep, mut em) = (e, e);
            p.set(&mut ep, p.get(&e) + h);
            p.set(&mut em, p.get(&e) - h);
            let (rp, rm) = (resid(&ep), resid(&em));
            for i in 0..r0.len() {
                jac[(i, j)] = (rp[i] - rm[i]) / (2.0 * h);
            }
        }
        let jtj = jac.transpose() * &jac;
        let jtr = jac.transpose() * nalgebra::DVector::from_vec(r0.clone());
        let Some(inv) = jtj.clone().try_inverse() else {
            break;
        };
        let delta = &inv * jtr;
        jtj_inv = inv;
        let mut small = true;
        for (j, &p) in params.iter().enumerate() {
            let mut v = p.get(&e) - delta[j];
            // Beta is kept in its range while iterating: the interpolant is
            // not the model outside the simulated grid.
            if p == Param::Beta {
                v = v.clamp(-1.0, 0.0);
            }
            p.set(&mut e, v);
            if delta[j].abs() > 1e-6 * p.step() {
                small = false;
            }
        }
        if small {
            break;
        }
    }
    let mut at_bound = false;
    for &p in params {
        if let Some(lo) = p.lower() {
            // Beta is clamped while iterating, so its bound is reached exactly.
            if p.get(&e) < lo || (p == Param::Beta && p.get(&e) <= lo) {
                p.set(&mut e, lo);
                at_bound = true;
            }
        }
        if let Some(hi) = p.upper() {
            if p.get(&e) >= hi {
                p.set(&mut e, hi);
                at_bound = true;
            }
        }
    }
    let stderr = (0..np).map(|j| jtj_inv[(j, j)].max(0.0).sqrt()).collect();
    let (chi2, n_data, p_value) = score(terms, &e);
    FitResult {
        effects: e,
        stderr,
        chi2,
        n_data,
        p_value,
        at_bound,
    }
}

/// RMS of |measured - predicted| over `terms`, N (one-sided amplitudes: 2|d|).
pub fn rms_error_n(terms: &Terms, e: &Effects) -> f64 {
    if terms.is_empty() {
        return 0.0;
    }
    let s: f64 = terms
        .iter()
        .map(|&(o, i)| (2.0 * (o.h[i].f - predict(o, i, e).0).norm()).powi(2))
        .sum();
    (s / terms.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An observation generated by the forward model itself under `truth`
    /// (measured A from a true A through the lag and high-pass of
    /// `render::sensors`' conventions).
    fn synthetic(truth: &Effects, w: f64) -> Obs {
        let a_true = C::from_polar(9.5, 0.3);
        let f = w / (2.0 * PI);
        let mut a = a_true * C::from_polar(1.0, -w * truth.lag_s);
        if truth.highpass_hz > 0.0 {
            let (re, im) = crate::render::sensors::highpass_response(f, truth.highpass_hz);
            a *= C::new(re, im);
        }
        let b = C::new(0.3, -1.4);
        let u = a_true / a_true.norm();
        let f_true = a_true * (1.0 + truth.mass_kg)
            + a_true * truth.air_damping_n_s_m / C::new(0.0, w)
            + b * u;
        Obs {
            rec: 0,
            w,
            m_decl: 1.0,
            m_rigid: 0.0,
            n_ens: 12,
            h: vec![HarmObs {
                k: 1,
                f: f_true * truth.gain,
                a,
                b_mean: b,
                b_cov: Cov2::iso(1e-4),
                b_grid: Vec::new(),
                noise_f: 0.0,
                noise_a: 0.0,
            }],
        }
    }

    #[test]
    fn quadratic_bead_force_is_interpolated_exactly_and_beta_recovered() {
        // b(beta) quadratic in beta: three grid points give it exactly.
        let b = |beta: f64| C::new(0.3 - 0.1 * beta * beta, -1.4 + 0.2 * (beta + 1.0));
        let grid: Vec<GridPoint> = [-1.0, -0.5, 0.0]
            .iter()
            .map(|&beta| GridPoint {
                beta,
                mean: b(beta),
                cov: Cov2::iso(1e-4),
            })
            .collect();
        for beta in [-0.9, -0.62, -0.1] {
            let (m, _) = interpolate(&grid, beta);
            assert!((m - b(beta)).norm() < 1e-12, "{beta}: {m} vs {}", b(beta));
        }
        let truth = Effects::default();
        let mut o = synthetic(&truth, 2.0 * PI * 4.0);
        let beta = -0.62;
        let shift = (b(beta) - o.h[0].b_mean) * (o.h[0].a / o.h[0].a.norm());
        o.h[0].f += shift;
        o.h[0].b_grid = grid;
        let terms: Terms = vec![(&o, 0)];
        let start = Effects {
            tangential_restitution: Some(-0.5),
            ..Effects::default()
        };
        let r = fit(&terms, &[Param::Beta], &start);
        let got = r.effects.tangential_restitution.unwrap();
        assert!((got - beta).abs() < 1e-6, "{got} vs {beta}");
        assert!(!r.at_bound);
    }

    #[test]
    fn each_effect_is_recovered_from_its_own_forward_model() {
        let w = 2.0 * PI * 4.0;
        let cases = [
            (Param::Lag, 4e-4),
            (Param::Highpass, 0.3),
            (Param::Mass, 0.04),
            (Param::Air, 0.7),
            (Param::Gain, 1.03),
        ];
        for (p, v) in cases {
            let mut truth = Effects::default();
            p.set(&mut truth, v);
            let o = synthetic(&truth, w);
            let terms: Terms = vec![(&o, 0)];
            let r = fit(&terms, &[p], &Effects::default());
            let got = p.get(&r.effects);
            assert!((got - v).abs() < 1e-6 * v.abs(), "{p:?}: {got} vs {v}");
            assert!(r.chi2 < 1e-6, "{p:?}: chi2 {}", r.chi2);
            // And the baseline does not fit.
            assert!(score(&terms, &Effects::default()).0 > 25.0);
        }
    }
}
