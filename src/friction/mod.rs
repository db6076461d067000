//! Effective friction from the free decay of a damper: seed 000 Eqs. 18-19.
//!
//! # Physics
//!
//! The damped oscillator of seed 000 is modelled as a mass M_tot = M + N m on a
//! spring k with a constant friction force F = mu M_tot against the velocity
//! (their Eq. 18). Each half period then removes 2 F / k from the amplitude,
//! so the n-th turning point (n counted in half periods from the release,
//! n = 0 at the release) is |x_n| = Delta0 - 2 n F / k, and (their Eq. 19)
//!
//! ```text
//! mu M_tot = k (Delta0 - |x_n|) / (2 n)          mu = (mu M_tot) / M_tot  (m/s^2)
//! ```
//!
//! evaluated at `peak_index` (default n = 3: odd n samples the collection
//! phase) and for every n.
//!
//! # Conventions
//!
//! * x is measured from the equilibrium (the spring's rest position). The
//!   equilibrium is estimated from the turning points as the median of
//!   (x_{n-1} + 2 x_n + x_{n+1}) / 4, which is exact for a linear decay of the
//!   amplitude and off by (1 - r)^2 / 4 of the amplitude for a geometric one;
//!   [`FrictionOptions::offset_m`] gives it instead.
//! * The release is the first turning point (rest, then motion), found in the
//!   data rather than assumed at t = 0; Delta0 = |x_0 - offset|.
//! * Turning points: see [`turning`] (sub-sample, robust to noise).
//!
//! # Model fits
//!
//! Three models are fitted to the whole record by Levenberg-Marquardt
//! ([`fit`]), each the exact piecewise solution of
//! M_tot x'' = -k x - c x' - F sgn(x') ([`models`]):
//!
//! | name | parameters |
//! |---|---|
//! | `coulomb` | `friction_n`, `omega_rad_s`, `t_release_s`, `offset_m` (c = 0) |
//! | `viscous` | `damping_ratio`, `omega_rad_s`, `t_release_s`, `offset_m` (F = 0) |
//! | `coulomb+viscous` | `friction_n`, `damping_ratio`, `omega_rad_s`, `t_release_s`, `offset_m` |
//!
//! Every model also fits the release amplitude `delta0_m` (signed, from the
//! equilibrium), reported with the others. `omega_rad_s` is the undamped
//! sqrt(k / M_tot), fitted freely; `friction_n` = k d where d (m) is the
//! fitted friction displacement, so it is F in the units of the k given.
//! Before `t_release_s` the model rests at offset + delta0.
//!
//! With n samples, p fitted parameters and RSS the residual sum of squares,
//! for Gaussian residuals (up to a constant common to all models)
//!
//! ```text
//! AIC = n ln(RSS / n) + 2 p        BIC = n ln(RSS / n) + p ln n
//! ```
//!
//! (with n the effective sample size, see below).
//!
//! `best_model` is the one with the lowest BIC (the stricter penalty: the
//! extra parameter of `coulomb+viscous` must pay for itself). RSS is floored
//! at n (1e-9 Delta0)^2, rounding level, so that noise-free data do not pick
//! a model by rounding error.
//!
//! `valid_until_s`: the residual of the best model, RMS over a sliding window
//! of one period (steps of a quarter period from the release), is compared
//! with the larger of 3 noise sd (noise from fourth differences) and 30 % of
//! the RMS displacement from the equilibrium in the same window. The start of
//! the first window above it is `valid_until_s`; the end of the record when
//! none is. Beyond the noise floor the test is relative because a simulated
//! or filmed record has no white noise to compare with: the model stops
//! describing the data when its error is a sizeable part of the motion, as
//! when the Coulomb model has stopped and small oscillations persist.
//!
//! **Fit range.** The models are fitted from the start of the record to one
//! period after the end of the decay phase: the last turning point before the
//! first half period whose amplitude loss falls below 10 % of the median loss
//! of the first three (the whole record when there is none, as for any
//! exponential or Coulomb decay that stops). Seed 000's model describes the
//! collect-and-collide decay, not the small oscillations that persist after
//! it; fitting those would let the tail choose the model. `fit_until_s`
//! reports the range, and `valid_until_s` and the plot's residual cover the
//! whole record.
//!
//! **Correlated residuals.** AIC and BIC assume independent residuals; a
//! misfit (not noise) is smooth and correlated. n in the formulas' first
//! term and in ln n is therefore the effective number n_eff = n / tau, with
//! tau = 1 + 2 sum rho_k the integrated autocorrelation time of the residual
//! of `coulomb+viscous` (summed while rho_k > 0.05). For white noise tau = 1
//! and the formulas are the textbook ones. `n_effective` reports it.
//!
//! A record whose amplitude does not decay beyond the noise (or by less than
//! 0.1 % of Delta0), or whose best model's damping is not significant
//! (below 3 standard errors), is refused with "no friction detected".
//!
//! # Example
//!
//! ```
//! use gdamp::friction::{fit_friction, FrictionOptions, models::{eval_decay, DecayParams}};
//! let truth = DecayParams { friction_m: 0.005, damping_ratio: 0.0, omega_rad_s: 6.67,
//!     t_release_s: 0.2, offset_m: 0.0, delta0_m: 0.1075 };
//! let t: Vec<f64> = (0..4000).map(|i| i as f64 / 500.0).collect();
//! let mut x = vec![0.0; t.len()];
//! eval_decay(&truth, &t, &mut x);
//! let fit = fit_friction(&t, &x, &FrictionOptions::new(25.92)).unwrap();
//! assert!((fit.mu_m_tot_n - 25.92 * 0.005).abs() < 1e-6);
//! assert_eq!(fit.best_model, "coulomb");
//! ```

pub mod fit;
pub mod models;
pub mod plot;
pub mod turning;

use crate::error::{Error, Result};
use crate::io::{read_table, ColumnSpec};
use fit::{levenberg_marquardt, LmOptions, StopReason};
use models::{eval_decay, DecayParams};
use serde::Serialize;
use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::path::Path;
use turning::{find_turning_points, TurningOptions, TurningPoint};

/// Options of [`fit_friction`].
#[derive(Debug, Clone)]
pub struct FrictionOptions {
    /// Spring constant k (N/m).
    pub k_n_m: f64,
    /// Total oscillating mass M + N m (kg); without it mu (m/s^2) is not given.
    pub total_mass_kg: Option<f64>,
    /// The n of Eq. 19 reported as `mu_m_tot_n` (half periods after release).
    pub peak_index: usize,
    /// Equilibrium position in the data's frame (m); estimated when `None`.
    pub offset_m: Option<f64>,
    /// Turning-point detection.
    pub turning: TurningOptions,
    /// The least-squares fits.
    pub lm: LmOptions,
}

impl FrictionOptions {
    /// Defaults for a spring constant `k_n_m` (N/m): n = 3, offset estimated.
    pub fn new(k_n_m: f64) -> Self {
        FrictionOptions {
            k_n_m,
            total_mass_kg: None,
            peak_index: 3,
            offset_m: None,
            turning: TurningOptions::default(),
            lm: LmOptions::default(),
        }
    }
}

/// Eq. 19 at one turning point.
#[derive(Debug, Clone, Serialize)]
pub struct PeakFriction {
    /// Half periods since the release.
    pub n: usize,
    /// Time of the turning point (s).
    pub t_s: f64,
    /// Displacement at the turning point, in the data's frame (m).
    pub x_m: f64,
    /// k (Delta0 - |x_n - offset|) / (2 n) (N). At a Coulomb stop reached
    /// from an amplitude below 2 F / k the mass ends on the same side, and
    /// this is smaller than F: Eq. 19 assumes |x_n| = Delta0 - 2 n F / k.
    pub mu_m_tot_n: f64,
}

/// One fitted model.
#[derive(Debug, Clone, Serialize)]
pub struct ModelFit {
    /// `coulomb`, `viscous` or `coulomb+viscous`.
    pub name: String,
    /// Fitted values by parameter name (SI units in the names).
    pub params: BTreeMap<String, f64>,
    /// Standard errors, same keys.
    pub stderr: BTreeMap<String, f64>,
    /// RMS residual (m).
    pub rms_m: f64,
    /// Akaike information criterion n ln(RSS/n) + 2p.
    pub aic: f64,
    /// Bayesian information criterion n ln(RSS/n) + p ln n.
    pub bic: f64,
    /// Why the least-squares iteration stopped.
    pub stop_reason: StopReason,
    /// Accepted iterations.
    pub iterations: usize,
    /// The fitted motion, for evaluation and plots.
    #[serde(skip)]
    pub decay: DecayParams,
}

/// The result of [`fit_friction`]; serialises to the `--json` object.
#[derive(Debug, Clone, Serialize)]
pub struct FrictionFit {
    /// Release amplitude |x_0 - offset| (m).
    pub delta0_m: f64,
    /// The n at which `mu_m_tot_n` is evaluated.
    pub peak_index: usize,
    /// Eq. 19 at `peak_index` (N).
    pub mu_m_tot_n: f64,
    /// mu = mu_m_tot_n / M_tot (m/s^2); `None` without the mass.
    pub mu_m_s2: Option<f64>,
    /// Eq. 19 at every turning point after the release.
    pub per_peak: Vec<PeakFriction>,
    /// The model fits.
    pub models: Vec<ModelFit>,
    /// Name of the model with the lowest BIC.
    pub best_model: String,
    /// Time after which the best model's residual exceeds the noise (s).
    pub valid_until_s: f64,
    /// Release time: the first turning point (s).
    pub t_release_s: f64,
    /// Equilibrium used (m).
    pub offset_m: f64,
    /// Noise of x estimated from fourth differences (m).
    pub noise_m: f64,
    /// Period of the highest spectral peak (s).
    pub period_s: f64,
    /// Spring constant used (N/m).
    pub k_n_m: f64,
    /// The models are fitted to the samples up to this time (s): the end of
    /// the decay phase plus a period, or the end of the record.
    pub fit_until_s: f64,
    /// Effective number of independent residuals used in AIC and BIC.
    pub n_effective: f64,
    /// All turning points, the release first.
    pub turning_points: Vec<TurningPoint>,
}

impl FrictionFit {
    /// The best model's fit.
    pub fn best(&self) -> &ModelFit {
        self.models
            .iter()
            .find(|m| m.name == self.best_model)
            .unwrap_or(&self.models[0])
    }
}

/// A decay record: time and displacement.
#[derive(Debug, Clone)]
pub struct DecayRecord {
    /// Strictly increasing times (s).
    pub t_s: Vec<f64>,
    /// Displacements (m).
    pub x_m: Vec<f64>,
}

/// Reads `t_s` (or `t`) and the displacement column (`column`, else `box_x_m`
/// or `x`) of a CSV file; time must increase strictly (the error names the line).
pub fn read_decay(path: impl AsRef<Path>, column: Option<&str>) -> Result<DecayRecord> {
    let path = path.as_ref();
    let xspec = match column {
        Some(c) => ColumnSpec::required(&[c]),
        None => ColumnSpec::required(&["box_x_m", "x"]),
    };
    let mut table = read_table(path, &[ColumnSpec::required(&["t_s", "t"]), xspec])?;
    let t_s = table.take(0).unwrap_or_default();
    let x_m = table.take(1).unwrap_or_default();
    for i in 1..t_s.len() {
        if t_s[i] <= t_s[i - 1] {
            return Err(Error::parse(
                path,
                table.line_of(i),
                format!(
                    "time {} s is not after the previous row's {} s: expected strictly increasing time",
                    t_s[i],
                    t_s[i - 1]
                ),
            ));
        }
    }
    Ok(DecayRecord { t_s, x_m })
}

/// Turning points and Eq. 19 of a record: the model-free part of [`fit_friction`].
#[derive(Debug, Clone, Serialize)]
pub struct PeakAnalysis {
    /// Release amplitude |x_0 - offset| (m).
    pub delta0_m: f64,
    /// Release time: the first turning point (s).
    pub t_release_s: f64,
    /// Equilibrium used (m).
    pub offset_m: f64,
    /// Eq. 19 at every turning point after the release.
    pub per_peak: Vec<PeakFriction>,
    /// All turning points, the release first.
    pub turning_points: Vec<TurningPoint>,
    /// Noise of x (m).
    pub noise_m: f64,
    /// Period of the highest spectral peak (s).
    pub period_s: f64,
}

fn check_inputs(t_s: &[f64], x_m: &[f64], opts: &FrictionOptions) -> Result<()> {
    if !(opts.k_n_m.is_finite() && opts.k_n_m > 0.0) {
        return Err(Error::param(
            "k_n_m",
            format!(
                "must be a positive spring constant (N/m), got {}",
                opts.k_n_m
            ),
        ));
    }
    if let Some(m) = opts.total_mass_kg {
        if !(m.is_finite() && m > 0.0) {
            return Err(Error::param(
                "total_mass_kg",
                format!("must be a positive mass (kg), got {m}"),
            ));
        }
    }
    if opts.peak_index == 0 {
        return Err(Error::param(
            "peak",
            "must be at least 1 (n = 0 is the release)",
        ));
    }
    if t_s.len() != x_m.len() {
        return Err(Error::invalid("time and displacement differ in length"));
    }
    if let Some(i) = (1..t_s.len()).find(|&i| t_s[i] <= t_s[i - 1] || t_s[i].is_nan()) {
        return Err(Error::invalid(format!(
            "time is not strictly increasing at sample {i} ({} s after {} s)",
            t_s[i],
            t_s[i - 1]
        )));
    }
    if let Some(i) = x_m.iter().chain(t_s).position(|v| !v.is_finite()) {
        return Err(Error::invalid(format!(
            "non-finite value at sample {}",
            i % t_s.len().max(1)
        )));
    }
    Ok(())
}

/// Turning points, equilibrium, Delta0 and Eq. 19 at every n (no model fit).
pub fn analyse_peaks(t_s: &[f64], x_m: &[f64], opts: &FrictionOptions) -> Result<PeakAnalysis> {
    check_inputs(t_s, x_m, opts)?;
    let tp = find_turning_points(t_s, x_m, &opts.turning)?;
    let pts = tp.points;
    if pts.len() < 3 {
        return Err(Error::invalid(format!(
            "fewer than 3 turning points: found {} (the release counts as one); expected a \
             decaying oscillation of at least one period standing out of the noise ({:.3e} m)",
            pts.len(),
            tp.noise_m
        )));
    }
    let offset = match opts.offset_m {
        Some(o) => o,
        None => {
            let mut est: Vec<f64> = (1..pts.len() - 1)
                .take(8)
                .map(|n| 0.25 * (pts[n - 1].x_m + 2.0 * pts[n].x_m + pts[n + 1].x_m))
                .collect();
            median(&mut est)
        }
    };
    let k = opts.k_n_m;
    let delta0 = (pts[0].x_m - offset).abs();
    let per_peak: Vec<PeakFriction> = pts
        .iter()
        .enumerate()
        .skip(1)
        .map(|(n, p)| PeakFriction {
            n,
            t_s: p.t_s,
            x_m: p.x_m,
            mu_m_tot_n: k * (delta0 - (p.x_m - offset).abs()) / (2.0 * n as f64),
        })
        .collect();
    Ok(PeakAnalysis {
        delta0_m: delta0,
        t_release_s: pts[0].t_s,
        offset_m: offset,
        per_peak,
        turning_points: pts,
        noise_m: tp.noise_m,
        period_s: tp.period_s,
    })
}

/// Eq. 19 and the three model fits for one decay record.
pub fn fit_friction(t_s: &[f64], x_m: &[f64], opts: &FrictionOptions) -> Result<FrictionFit> {
    let pk = analyse_peaks(t_s, x_m, opts)?;
    let Some(at) = pk.per_peak.iter().find(|p| p.n == opts.peak_index) else {
        return Err(Error::param(
            "peak",
            format!(
                "n = {} but the record has only {} turning points after the release",
                opts.peak_index,
                pk.per_peak.len()
            ),
        ));
    };
    let mu_m_tot_n = at.mu_m_tot_n;
    let (offset, delta0, pts) = (pk.offset_m, pk.delta0_m, &pk.turning_points);

    // No decay, no friction: the amplitude lost over the record must stand out.
    let amps: Vec<f64> = pts.iter().map(|p| (p.x_m - offset).abs()).collect();
    let loss = amps[0] - amps.iter().skip(1).fold(f64::INFINITY, |a, &b| a.min(b));
    let loss_floor = (5.0 * pk.noise_m).max(1e-3 * delta0);
    if loss < loss_floor {
        return Err(Error::invalid(format!(
            "no friction detected: the amplitude drops by only {loss:.3e} m ({:.3} % of Delta0 = {delta0:.4e} m) \
             over the record, less than {loss_floor:.3e} m (5 noise sd or 0.1 % of Delta0)",
            100.0 * loss / delta0
        )));
    }

    let k = opts.k_n_m;
    let fit_until_s = decay_end_s(&amps, pts, pk.period_s, t_s[t_s.len() - 1]);
    let n_fit = t_s.partition_point(|&t| t <= fit_until_s);
    let (models, n_eff) = fit_models(
        &t_s[..n_fit],
        &x_m[..n_fit],
        pts,
        offset,
        delta0,
        k,
        &opts.lm,
    )?;
    let best = models
        .iter()
        .min_by(|a, b| a.bic.total_cmp(&b.bic))
        .ok_or_else(|| Error::invalid("no model could be fitted"))?;
    if !damping_significant(best) {
        return Err(Error::invalid(format!(
            "no friction detected: the best model ({}) has no damping above 3 standard errors",
            best.name
        )));
    }
    let valid_until_s = valid_until(t_s, x_m, &best.decay, pk.noise_m);
    Ok(FrictionFit {
        delta0_m: delta0,
        peak_index: opts.peak_index,
        mu_m_tot_n,
        mu_m_s2: opts.total_mass_kg.map(|m| mu_m_tot_n / m),
        best_model: best.name.clone(),
        valid_until_s,
        models,
        t_release_s: pk.t_release_s,
        offset_m: offset,
        noise_m: pk.noise_m,
        period_s: pk.period_s,
        k_n_m: k,
        fit_until_s: t_s[n_fit - 1],
        n_effective: n_eff,
        turning_points: pk.turning_points.clone(),
        per_peak: pk.per_peak,
    })
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn damping_significant(m: &ModelFit) -> bool {
    let sig = |key: &str| match (m.params.get(key), m.stderr.get(key)) {
        (Some(&v), Some(&s)) => v > 3.0 * s || (s.is_nan() && v > 0.0),
        _ => false,
    };
    sig("friction_n") || sig("damping_ratio")
}

/// Least-squares slope and intercept of y against x.
fn line_fit(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (slope, my - slope * mx)
}

#[derive(Clone, Copy)]
enum Kind {
    Coulomb,
    Viscous,
    Both,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Coulomb => "coulomb",
            Kind::Viscous => "viscous",
            Kind::Both => "coulomb+viscous",
        }
    }
    /// Parameter vector layout: (has friction, has damping).
    fn layout(self) -> (bool, bool) {
        match self {
            Kind::Coulomb => (true, false),
            Kind::Viscous => (false, true),
            Kind::Both => (true, true),
        }
    }
    fn unpack(self, p: &[f64]) -> DecayParams {
        let (f, z) = self.layout();
        let mut i = 0;
        let mut take = |on: bool| {
            if on {
                i += 1;
                p[i - 1]
            } else {
                0.0
            }
        };
        let friction_m = take(f);
        let damping_ratio = take(z);
        DecayParams {
            friction_m,
            damping_ratio,
            omega_rad_s: p[i],
            t_release_s: p[i + 1],
            offset_m: p[i + 2],
            delta0_m: p[i + 3],
        }
    }
    fn pack(self, d: &DecayParams) -> Vec<f64> {
        let (f, z) = self.layout();
        let mut v = Vec::new();
        if f {
            v.push(d.friction_m);
        }
        if z {
            v.push(d.damping_ratio);
        }
        v.extend([d.omega_rad_s, d.t_release_s, d.offset_m, d.delta0_m]);
        v
    }
    fn scales(self, delta0: f64, period: f64, omega: f64) -> Vec<f64> {
        let (f, z) = self.layout();
        let mut v = Vec::new();
        if f {
            v.push(0.01 * delta0);
        }
        if z {
            v.push(0.01);
        }
        v.extend([omega, period, delta0, delta0]);
        v
    }
}

fn fit_models(
    t_s: &[f64],
    x_m: &[f64],
    pts: &[TurningPoint],
    offset: f64,
    delta0: f64,
    k: f64,
    lm: &LmOptions,
) -> Result<(Vec<ModelFit>, f64)> {
    // Starting values from the turning points.
    let ns: Vec<f64> = (0..pts.len()).map(|n| n as f64).collect();
    let ts: Vec<f64> = pts.iter().map(|p| p.t_s).collect();
    let (half, _) = line_fit(&ns, &ts);
    let omega0 = PI / half;
    let amps: Vec<f64> = pts.iter().map(|p| (p.x_m - offset).abs()).collect();
    let (slope, _) = line_fit(&ns, &amps);
    let d0 = (-0.5 * slope).max(1e-4 * delta0);
    let keep: Vec<usize> = (0..amps.len())
        .filter(|&i| amps[i] > 0.1 * amps[0])
        .collect();
    let zeta0 = if keep.len() >= 2 {
        let xs: Vec<f64> = keep.iter().map(|&i| i as f64).collect();
        let ys: Vec<f64> = keep.iter().map(|&i| amps[i].ln()).collect();
        let (l, _) = line_fit(&xs, &ys);
        (-l / (PI * PI + l * l).sqrt()).clamp(1e-4, 0.5)
    } else {
        1e-3
    };
    let base = DecayParams {
        friction_m: 0.0,
        damping_ratio: 0.0,
        omega_rad_s: omega0,
        t_release_s: pts[0].t_s,
        offset_m: offset,
        delta0_m: pts[0].x_m - offset,
    };
    let period = 2.0 * PI / omega0;
    let run = |kind: Kind, start: DecayParams| -> Option<(Kind, fit::LmResult)> {
        let model = |p: &[f64], out: &mut [f64]| eval_decay(&kind.unpack(p), t_s, out);
        let mut s = start;
        // The undamped omega from the damped start.
        s.omega_rad_s = omega0 / (1.0 - s.damping_ratio * s.damping_ratio).sqrt();
        levenberg_marquardt(
            model,
            x_m,
            &kind.pack(&s),
            &kind.scales(delta0, period, omega0),
            lm,
        )
        .map(|r| (kind, r))
    };
    let coulomb = run(
        Kind::Coulomb,
        DecayParams {
            friction_m: d0,
            ..base
        },
    );
    let viscous = run(
        Kind::Viscous,
        DecayParams {
            damping_ratio: zeta0,
            ..base
        },
    );
    let mut both_starts = vec![DecayParams {
        friction_m: 0.5 * d0,
        damping_ratio: 0.5 * zeta0,
        ..base
    }];
    if let Some((_, r)) = &coulomb {
        both_starts.push(DecayParams {
            damping_ratio: 1e-4,
            ..Kind::Coulomb.unpack(&r.params)
        });
    }
    if let Some((_, r)) = &viscous {
        both_starts.push(DecayParams {
            friction_m: 1e-4 * delta0,
            ..Kind::Viscous.unpack(&r.params)
        });
    }
    let both = both_starts
        .into_iter()
        .filter_map(|s| {
            let model = |p: &[f64], out: &mut [f64]| eval_decay(&Kind::Both.unpack(p), t_s, out);
            levenberg_marquardt(
                model,
                x_m,
                &Kind::Both.pack(&s),
                &Kind::Both.scales(delta0, period, omega0),
                lm,
            )
            .map(|r| (Kind::Both, r))
        })
        .min_by(|a, b| a.1.rss.total_cmp(&b.1.rss));
    let n = x_m.len() as f64;
    // Effective sample size from the residual of the richest model that converged.
    let n_eff = match both.as_ref().or(coulomb.as_ref()).or(viscous.as_ref()) {
        Some((kind, r)) => {
            let mut f = vec![0.0; x_m.len()];
            eval_decay(&kind.unpack(&r.params), t_s, &mut f);
            let res: Vec<f64> = x_m.iter().zip(&f).map(|(a, b)| a - b).collect();
            n / integrated_autocorrelation(&res)
        }
        None => n,
    };
    let mut out = Vec::new();
    for (kind, r) in [coulomb, viscous, both].into_iter().flatten() {
        let d = kind.unpack(&r.params);
        let e = kind.unpack(&r.stderr);
        let mut params = BTreeMap::new();
        let mut stderr = BTreeMap::new();
        let (f, z) = kind.layout();
        if f {
            params.insert("friction_n".to_string(), k * d.friction_m);
            stderr.insert("friction_n".to_string(), k * e.friction_m);
        }
        if z {
            params.insert("damping_ratio".to_string(), d.damping_ratio);
            stderr.insert("damping_ratio".to_string(), e.damping_ratio);
        }
        for (key, v, s) in [
            ("omega_rad_s", d.omega_rad_s, e.omega_rad_s),
            ("t_release_s", d.t_release_s, e.t_release_s),
            ("offset_m", d.offset_m, e.offset_m),
            ("delta0_m", d.delta0_m, e.delta0_m),
        ] {
            params.insert(key.to_string(), v);
            stderr.insert(key.to_string(), s);
        }
        let p = r.params.len() as f64;
        // Residuals below 1e-9 Delta0 RMS are rounding: floor them so that exact
        // synthetic data compare models by their parameter counts alone.
        let rss = r.rss.max(n * (1e-9 * delta0).powi(2)).max(1e-300);
        let ll = n_eff * (rss / n).ln();
        out.push(ModelFit {
            name: kind.name().to_string(),
            params,
            stderr,
            rms_m: (r.rss / n).sqrt(),
            aic: ll + 2.0 * p,
            bic: ll + p * n_eff.ln(),
            stop_reason: r.reason,
            iterations: r.iterations,
            decay: d,
        });
    }
    if out.is_empty() {
        return Err(Error::invalid(
            "no model could be fitted: the starting values are invalid",
        ));
    }
    Ok((out, n_eff))
}

/// Integrated autocorrelation time tau = 1 + 2 sum_k rho_k of a residual,
/// summed while rho_k > 0.05 (initial positive sequence): 1 for white noise,
/// about the correlation length in samples for a smooth misfit.
fn integrated_autocorrelation(r: &[f64]) -> f64 {
    let n = r.len();
    let mean = r.iter().sum::<f64>() / n as f64;
    let c0: f64 = r.iter().map(|v| (v - mean).powi(2)).sum();
    if c0 <= 0.0 {
        return 1.0;
    }
    let mut tau = 1.0;
    for k in 1..n / 4 {
        let ck: f64 = (0..n - k).map(|i| (r[i] - mean) * (r[i + k] - mean)).sum();
        let rho = ck / c0;
        if rho < 0.05 {
            break;
        }
        tau += 2.0 * rho;
    }
    tau.max(1.0)
}

/// End of the decay phase (s): one period after the last turning point
/// before the first half period whose amplitude loss is below 10 % of the
/// median loss of the first three; the end of the record when there is none.
fn decay_end_s(amps: &[f64], pts: &[TurningPoint], period_s: f64, t_end_s: f64) -> f64 {
    let drops: Vec<f64> = amps.windows(2).map(|w| w[0] - w[1]).collect();
    if drops.len() < 4 {
        return t_end_s;
    }
    let mut first: Vec<f64> = drops[..3].to_vec();
    let reference = median(&mut first);
    match (1..drops.len()).find(|&i| drops[i] < 0.1 * reference) {
        // drops[i] is the loss from turning point i to i + 1.
        Some(i) => (pts[i].t_s + period_s).min(t_end_s),
        None => t_end_s,
    }
}

/// Start of the first one-period window whose residual RMS exceeds the larger
/// of 3 noise sd and 30 % of the RMS displacement there (see module docs).
fn valid_until(t_s: &[f64], x_m: &[f64], model: &DecayParams, noise_m: f64) -> f64 {
    let mut f = vec![0.0; t_s.len()];
    eval_decay(model, t_s, &mut f);
    let mut cum_r = vec![0.0; t_s.len() + 1];
    let mut cum_x = vec![0.0; t_s.len() + 1];
    for i in 0..t_s.len() {
        cum_r[i + 1] = cum_r[i] + (x_m[i] - f[i]).powi(2);
        cum_x[i + 1] = cum_x[i] + (x_m[i] - model.offset_m).powi(2);
    }
    let rms = |cum: &[f64], a: f64, b: f64| {
        let i = t_s.partition_point(|&t| t < a);
        let j = t_s.partition_point(|&t| t < b);
        (j > i).then(|| ((cum[j] - cum[i]) / (j - i) as f64).sqrt())
    };
    let period = 2.0 * PI / model.omega_rad_s;
    let t0 = model.t_release_s.max(t_s[0]);
    let t_end = t_s[t_s.len() - 1];
    let floor = (3.0 * noise_m).max(1e-9 * model.delta0_m.abs());
    let mut a = t0;
    while a + period <= t_end {
        if let (Some(r), Some(x)) = (rms(&cum_r, a, a + period), rms(&cum_x, a, a + period)) {
            if r > floor.max(0.3 * x) {
                return a;
            }
        }
        a += 0.25 * period;
    }
    t_end
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn autocorrelation_time_is_one_for_white_noise_and_long_for_a_smooth_misfit() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let nd = Normal::new(0.0, 1.0).unwrap();
        let white: Vec<f64> = (0..5000).map(|_| nd.sample(&mut rng)).collect();
        let tau = integrated_autocorrelation(&white);
        assert!((1.0..1.2).contains(&tau), "white noise tau {tau}");
        // A sine of period 200 samples: correlated over ~a quarter period.
        let smooth: Vec<f64> = (0..5000)
            .map(|i| (i as f64 * 2.0 * PI / 200.0).sin())
            .collect();
        let tau = integrated_autocorrelation(&smooth);
        assert!(tau > 30.0, "smooth tau {tau}");
    }

    #[test]
    fn decay_phase_ends_where_the_losses_stop() {
        let pts: Vec<TurningPoint> = (0..10)
            .map(|n| TurningPoint {
                t_s: 0.5 * n as f64,
                x_m: 0.0,
                is_max: n % 2 == 0,
            })
            .collect();
        // Linear losses of 10 mm, then a persistent 5 mm oscillation from n = 6.
        let amps = [
            0.1, 0.09, 0.08, 0.07, 0.06, 0.05, 0.005, 0.005, 0.0049, 0.0049,
        ];
        let end = decay_end_s(&amps, &pts, 1.0, 100.0);
        // The loss 0.05 -> 0.005 is still large; 0.005 -> 0.005 is not: last decaying point n = 6.
        assert!((end - (pts[6].t_s + 1.0)).abs() < 1e-12, "{end}");
        // A steady linear decay never ends early.
        let lin: Vec<f64> = (0..10).map(|n| 0.1 - 0.009 * n as f64).collect();
        assert_eq!(decay_end_s(&lin, &pts, 1.0, 100.0), 100.0);
    }

    #[test]
    fn noise_estimate_from_fourth_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10);
        let nd = Normal::new(0.0, 1e-4).unwrap();
        let x: Vec<f64> = (0..20000)
            .map(|i| 0.1 * (i as f64 * 2.0 * PI / 900.0).cos() + nd.sample(&mut rng))
            .collect();
        let s = turning::estimate_noise_m(&x);
        assert!((s / 1e-4 - 1.0).abs() < 0.05, "{s}");
    }
}
