//! What the simulation gets wrong: compare a measurement with an ensemble of
//! simulations, fit a catalogue of physical extensions, name the cause.
//!
//! * free decay (this module): a trajectory (`t_s`, `box_x_m`) against the
//!   simulator's ensemble over bead arrangements, [`diagnose`];
//! * [`shaker`]: force and acceleration records of a shaker test.
//!
//! # Method
//!
//! 1. **Baseline.** The experiment is simulated K times, each with its own
//!    bead arrangement, sampled like the measurement and with its noise
//!    (estimated from the record's fourth differences) added. Every record,
//!    measured or simulated, is reduced to the chaos-robust features of
//!    [`features`]; the ensemble gives each feature a mean and a spread.
//! 2. **Discrepancy.** z = (measured - mean) / (spread sqrt(1 + 1/K)) per
//!    feature. The *feature error* of a set of features is the mean z^2 within
//!    each group of [`features::Group`], averaged over the groups; a record
//!    of the simulated physics scores about 1. What counts as significant is
//!    calibrated on the ensemble itself: each member is scored against the
//!    others (leave one out), a scaled chi-square is fitted to those scores
//!    by their mean and variance, and its 99.5 % point is the threshold.
//! 3. **Candidates.** Each catalogue entry ([`catalogue::Effect`]) is fitted
//!    by Levenberg-Marquardt on the ensemble mean (common random numbers:
//!    the same K arrangements at every parameter value), on half of the
//!    features: every other turning point, crossing and energy window. The
//!    other half is held out; the candidate's *held-out error* is the square
//!    root of its feature error there. Parameter uncertainties come from the
//!    ensemble's own scatter: each member, taken as a pseudo-measurement,
//!    moves the linearised fit by some amount; the spread of those moves
//!    (times sqrt(1 + 1/K)) is the standard error. BIC = chi^2 + p ln n
//!    over all features, against the baseline's chi^2.
//! 4. **Verdict.** `none` when the baseline's feature error is below the
//!    threshold. Otherwise the candidate with the lowest held-out error is
//!    the cause if its held-out feature error falls below the held-out
//!    threshold (the extended model predicts like the physics that made the
//!    data); else `unexplained`. Among candidates that fit as well as a
//!    typical member (held-out error below the same distribution's 90 %
//!    point), the one with the fewest parameters wins (Occam: a
//!    two-parameter candidate always fits a little better), then the lowest
//!    held-out error; if none is typical, the lowest held-out error among
//!    those that explain. Candidates that
//!    also explain the data within 20 % of the cause's held-out error (or of
//!    1, the ensemble's own level) are reported as ambiguous with it, with
//!    the measurement that would separate them. The extended model is then
//!    rerun with K fresh arrangements, and the gain is the held-out error
//!    before and after.

pub mod catalogue;
pub mod ensemble;
pub mod features;
pub mod report;
pub mod shaker;

use crate::config::Experiment;
use crate::error::{Error, Result};
use crate::friction::turning::{
    estimate_noise_m, find_turning_points, median_step, TurningOptions,
};
use crate::friction::DecayRecord;
use catalogue::{Effect, ParamSpec, CATALOGUE};
use ensemble::{member_features, simulate_members, Member, Sampling, Stats, Z_MISSING};
use features::{FeatureDef, Group, Layout};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;
use std::collections::BTreeMap;

/// Options of [`diagnose`].
#[derive(Debug, Clone)]
pub struct DiagnoseOptions {
    /// Ensemble size K (bead arrangements per evaluation).
    pub ensemble: usize,
    /// Seed of the first member; members use `seed, seed + 1, ...`.
    pub seed: u64,
    /// Baseline parameters to fit before the diagnosis (`e_pp`, `e_pw`).
    pub fit_baseline: Vec<String>,
    /// Candidates to try (the whole catalogue by default).
    pub candidates: Vec<Effect>,
    /// Levenberg-Marquardt iterations per candidate.
    pub max_iterations: usize,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

impl Default for DiagnoseOptions {
    fn default() -> Self {
        DiagnoseOptions {
            ensemble: 12,
            seed: 1000,
            fit_baseline: Vec::new(),
            candidates: CATALOGUE.to_vec(),
            max_iterations: 4,
            progress: false,
        }
    }
}

/// How far the baseline is from the measurement.
#[derive(Debug, Clone, Serialize)]
pub struct Baseline {
    /// Feature error over all features (mean z^2 per group, averaged).
    pub feature_error: f64,
    /// RMS z over the held-out half.
    pub heldout_error: f64,
    /// Feature error above which a record differs significantly from the ensemble.
    pub threshold: f64,
    /// Whether the measurement differs significantly.
    pub significant: bool,
    /// RMS z per feature group.
    pub groups: BTreeMap<String, f64>,
    /// Ensemble size.
    pub ensemble: usize,
    /// Baseline parameters fitted with `--fit` (natural units).
    pub fitted: BTreeMap<String, f64>,
    /// Their standard errors.
    pub fitted_stderr: BTreeMap<String, f64>,
    /// Position noise of the measurement (m), added to every member.
    pub noise_m: f64,
}

/// One group's difference between measurement and ensemble.
#[derive(Debug, Clone, Serialize)]
pub struct Discrepancy {
    /// Feature group (`turning_amplitudes`, ...).
    pub feature: String,
    /// Whether it exceeds the ensemble's own scatter (99.5 % level).
    pub significant: bool,
    /// RMS z over the group.
    pub rms_z: f64,
    /// Largest |z| and where.
    pub max_z: f64,
    /// Time of the largest |z| in the measurement (s from the release).
    pub at_t_s: f64,
    /// Mean of measured minus ensemble mean over the group, in `unit`.
    pub mean_difference: f64,
    /// Unit of `mean_difference`.
    pub unit: String,
    /// In words.
    pub description: String,
}

/// One fitted candidate.
#[derive(Debug, Clone, Serialize)]
pub struct Candidate {
    /// Catalogue name.
    pub name: String,
    /// Fitted parameters (natural units, named with their unit).
    pub params: BTreeMap<String, f64>,
    /// Their standard errors.
    pub stderr: BTreeMap<String, f64>,
    /// RMS z on the held-out half at the fitted parameters.
    pub heldout_error: f64,
    /// BIC of the candidate minus the baseline's (negative is better).
    pub delta_bic: f64,
    /// Feature error over all features.
    pub feature_error: f64,
    /// Whether the extended model predicts the held-out half within the ensemble's scatter.
    pub explains: bool,
    /// Whether it does so as well as a typical ensemble member (the 90 % point).
    pub typical: bool,
    /// Fit iterations and simulations run.
    pub iterations: usize,
    /// `gdamp simulate` flags that switch the effect on.
    pub flags: String,
    #[serde(skip)]
    effect: Option<Effect>,
    #[serde(skip)]
    natural: Vec<f64>,
}

/// The extended model.
#[derive(Debug, Clone, Serialize)]
pub struct ExtendedModel {
    /// Catalogue name of the cause.
    pub name: String,
    /// What it is.
    pub description: String,
    /// Fitted parameters and their standard errors.
    pub params: BTreeMap<String, f64>,
    /// Standard errors.
    pub stderr: BTreeMap<String, f64>,
    /// `gdamp simulate` flags that reproduce it.
    pub flags: String,
}

/// Held-out feature error before and after extending the model.
#[derive(Debug, Clone, Serialize)]
pub struct Gain {
    /// Baseline's RMS z on the held-out half.
    pub heldout_error_before: f64,
    /// Extended model's, rerun with fresh bead arrangements.
    pub heldout_error_after: f64,
    /// after / before.
    pub ratio: f64,
}

/// Plot data of a diagnosis (not serialised).
#[derive(Debug, Clone, Default)]
pub struct PlotData {
    /// Feature definitions.
    pub defs: Vec<FeatureDef>,
    /// Measured features.
    pub measured: Vec<Option<f64>>,
    /// Baseline ensemble.
    pub baseline: Option<Stats>,
    /// Extended model's fresh ensemble.
    pub extended: Option<Stats>,
    /// The measured record from the release (s, m).
    pub record: (Vec<f64>, Vec<f64>),
    /// One baseline member and one extended member, for the time-series plot.
    pub example_baseline: Option<(Vec<f64>, Vec<f64>)>,
    /// One extended-model member.
    pub example_extended: Option<(Vec<f64>, Vec<f64>)>,
}

/// The result of [`diagnose`].
#[derive(Debug, Clone, Serialize)]
pub struct Diagnosis {
    /// Baseline feature errors.
    pub baseline: Baseline,
    /// Per feature group.
    pub discrepancies: Vec<Discrepancy>,
    /// Every fitted candidate, best held-out error first (empty when `cause` is `none`).
    pub candidates: Vec<Candidate>,
    /// A catalogue name, `none` or `unexplained`.
    pub cause: String,
    /// Candidates that explain the data almost as well as the cause.
    pub ambiguous_with: Vec<String>,
    /// The measurement that would tell the cause from those.
    pub would_resolve: Option<String>,
    /// The extended model (the cause, or the best candidate when `unexplained`).
    pub extended_model: Option<ExtendedModel>,
    /// Before and after the extension.
    pub gain: Option<Gain>,
    /// Features used.
    pub layout: Layout,
    /// Release time found in the record (s, in its own time).
    pub t_release_s: f64,
    /// Simulations run.
    pub simulations: usize,
    /// Wall time (s).
    pub elapsed_s: f64,
    /// Plot data.
    #[serde(skip)]
    pub plot: PlotData,
}

/// The 99.5 % point of the distribution of a clean record's feature error,
/// from the ensemble's leave-one-out scores `v` over `groups` feature groups.
/// A feature error is a mean of squared z over correlated features, so it is
/// modelled as a scaled chi-square, a chi2_nu / nu, with a the scores' mean.
/// nu comes from their variance (nu = 2 mean^2 / var) but is at most
/// `groups - 1`: the features within a group move together (a realisation
/// that decays slowly has all its turning points high), and the amplitude
/// and energy groups move together too, so a group is about one degree of
/// freedom. Twelve leave-one-out scores see too little of the tail to set
/// nu alone: on 40 clean records (`examples/diagnose_calibration`) the
/// fitted nu alone gave 3 false alarms, this bound 1. The quantile is Wilson
/// and Hilferty's cube-root approximation; never below the largest score.
fn threshold(v: &[f64], groups: usize) -> f64 {
    quantile(v, groups, 2.5758)
}

/// The point of the same scaled chi-square at the normal quantile `z`.
fn quantile(v: &[f64], groups: usize, z: f64) -> f64 {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0).max(1.0);
    let nu = (2.0 * mean * mean / var.max(1e-300)).clamp(1.0, (groups.max(2) - 1) as f64);
    let c = 2.0 / (9.0 * nu);
    let q = (1.0 - c + z * c.sqrt()).powi(3);
    let max = v.iter().cloned().fold(0.0, f64::max);
    if z > 2.0 {
        (mean * q).max(max)
    } else {
        mean * q
    }
}

/// Everything fixed once per diagnosis.
struct Context<'a> {
    defs: Vec<FeatureDef>,
    layout: Layout,
    sampling: Sampling,
    floor: Vec<f64>,
    measured: Vec<Option<f64>>,
    fit_set: Vec<bool>,
    held_set: Vec<bool>,
    all_set: Vec<bool>,
    /// Weight of each feature in the fit so that the sum of squares is the feature error.
    weight: Vec<f64>,
    noise_m: f64,
    bar: Option<&'a indicatif::ProgressBar>,
    sims: std::sync::atomic::AtomicUsize,
}

impl Context<'_> {
    fn features_of(&self, members: &[Member], time_scale: f64) -> Stats {
        let f = member_features(members, time_scale, &self.layout, self.noise_m);
        Stats::new(f, &self.floor)
    }

    fn simulate(&self, exp: &Experiment, seeds: &[u64]) -> Result<Vec<Member>> {
        let s = Sampling {
            seeds: seeds.to_vec(),
            ..self.sampling.clone()
        };
        let m = simulate_members(exp, &s)?;
        self.sims
            .fetch_add(seeds.len(), std::sync::atomic::Ordering::Relaxed);
        if let Some(b) = self.bar {
            b.inc(seeds.len() as u64);
        }
        Ok(m)
    }

    /// Fit residuals of the measurement: sqrt(weight) z on the fit half,
    /// with the baseline's spread; [`Z_MISSING`] where the ensemble lacks a feature.
    fn residuals(&self, st: &Stats, spread: &[f64]) -> DVector<f64> {
        self.weighted_z(st, spread, |j| self.measured[j], Z_MISSING)
    }

    /// The same for member `i` of `st` taken as the measurement (0 where
    /// either lacks the feature).
    fn member_residuals(&self, st: &Stats, i: usize, spread: &[f64]) -> DVector<f64> {
        self.weighted_z(st, spread, |j| st.members[i][j], 0.0)
    }

    fn weighted_z(
        &self,
        st: &Stats,
        spread: &[f64],
        value: impl Fn(usize) -> Option<f64>,
        missing: f64,
    ) -> DVector<f64> {
        let f = (1.0 + 1.0 / st.k().max(1) as f64).sqrt();
        let r: Vec<f64> = (0..self.defs.len())
            .filter(|&j| self.fit_set[j] && self.measured[j].is_some())
            .map(|j| {
                let w = self.weight[j].sqrt();
                match (value(j), st.mean[j]) {
                    (Some(m), Some(mu)) => w * (m - mu) / (spread[j] * f),
                    _ => w * missing,
                }
            })
            .collect();
        DVector::from_vec(r)
    }
}

fn to_natural(spec: &[ParamSpec], u: &[f64]) -> Vec<f64> {
    spec.iter()
        .zip(u)
        .map(|(s, &u)| if s.log { 10f64.powf(u) } else { u })
        .collect()
}

struct FitOutcome {
    u: Vec<f64>,
    stderr_u: Vec<f64>,
    stats: Stats,
    iterations: usize,
}

/// Levenberg-Marquardt of one effect's parameters on the ensemble mean.
fn fit_effect(
    ctx: &Context,
    base: &Experiment,
    effect: Effect,
    base_members: &[Member],
    spread: &[f64],
    seeds: &[u64],
    max_iterations: usize,
) -> Result<FitOutcome> {
    let spec = effect.params(base);
    let p = spec.len();
    let eval = |u: &[f64]| -> Result<Stats> {
        let nat = to_natural(&spec, u);
        let scale = effect.time_scale(&nat);
        if effect.needs_simulation() {
            let exp = effect.apply(base, &nat);
            let t = std::time::Instant::now();
            let members = ctx.simulate(&exp, seeds)?;
            if std::env::var_os("GDAMP_DEBUG").is_some() {
                eprintln!(
                    "{} {:?}: {:.2} s",
                    effect.name(),
                    nat,
                    t.elapsed().as_secs_f64()
                );
            }
            Ok(ctx.features_of(&members, scale))
        } else {
            Ok(ctx.features_of(base_members, scale))
        }
    };
    let clamp = |u: &mut [f64]| {
        for (u, s) in u.iter_mut().zip(&spec) {
            *u = u.clamp(s.lo, s.hi);
        }
    };
    let mut u: Vec<f64> = spec.iter().map(|s| s.start).collect();
    let mut st = eval(&u)?;
    let mut r = ctx.residuals(&st, spread);
    let mut cost = r.norm_squared();
    let mut lambda = 1e-2;
    let mut jac = DMatrix::<f64>::zeros(r.len(), p);
    let mut iterations = 0;
    for _ in 0..max_iterations {
        iterations += 1;
        // Forward differences, stepping inwards at a bound.
        for (c, s) in spec.iter().enumerate() {
            let mut up = u.clone();
            let h = if u[c] + s.step <= s.hi {
                s.step
            } else {
                -s.step
            };
            up[c] += h;
            let rp = ctx.residuals(&eval(&up)?, spread);
            jac.set_column(c, &((rp - &r) / h));
        }
        let jtj = jac.transpose() * &jac;
        let jtr = jac.transpose() * &r;
        let mut accepted = false;
        let mut step_small = false;
        for _ in 0..3 {
            let mut a = jtj.clone();
            let dmax = (0..p).map(|i| jtj[(i, i)]).fold(0.0, f64::max).max(1e-300);
            for i in 0..p {
                a[(i, i)] += lambda * jtj[(i, i)].max(1e-9 * dmax) + 1e-12 * dmax;
            }
            let Some(delta) = a.lu().solve(&(-&jtr)) else {
                break;
            };
            // A trust region: a parameter the features hardly see must not
            // jump across its range on a noisy Jacobian.
            let mut un: Vec<f64> = u
                .iter()
                .zip(delta.iter())
                .zip(&spec)
                .map(|((u, d), s)| u + d.clamp(-8.0 * s.step, 8.0 * s.step))
                .collect();
            clamp(&mut un);
            step_small = un
                .iter()
                .zip(&u)
                .zip(&spec)
                .all(|((a, b), s)| (a - b).abs() < 0.05 * s.step);
            if step_small {
                break;
            }
            let stn = eval(&un)?;
            let rn = ctx.residuals(&stn, spread);
            let cn = rn.norm_squared();
            if cn < cost {
                let rel = (cost - cn) / cost.max(1e-300);
                u = un;
                st = stn;
                r = rn;
                cost = cn;
                lambda = (lambda / 3.0).max(1e-6);
                accepted = true;
                step_small = rel < 1e-3;
                break;
            }
            lambda *= 4.0;
        }
        if !accepted || step_small {
            break;
        }
    }
    // Standard errors from the members' scatter through the linearised fit.
    let jtj = jac.transpose() * &jac;
    let mut stderr_u = vec![f64::NAN; p];
    if let Some(inv) = jtj.clone().try_inverse() {
        let g = &inv * jac.transpose();
        let k = st.k();
        let mut cov = DMatrix::<f64>::zeros(p, p);
        for i in 0..k {
            let d = g.clone() * ctx.member_residuals(&st, i, spread);
            cov += &d * d.transpose();
        }
        let kf = k as f64;
        let c = (1.0 + 1.0 / kf) * (kf / (kf - 1.0)).powi(2) / (kf - 1.0);
        for (i, s) in stderr_u.iter_mut().enumerate() {
            *s = (c * cov[(i, i)]).sqrt();
        }
    }
    Ok(FitOutcome {
        u,
        stderr_u,
        stats: st,
        iterations,
    })
}

fn natural_with_stderr(spec: &[ParamSpec], u: &[f64], su: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let nat = to_natural(spec, u);
    let se = spec
        .iter()
        .zip(&nat)
        .zip(su)
        .map(|((s, v), e)| {
            if s.log {
                std::f64::consts::LN_10 * v * e
            } else {
                *e
            }
        })
        .collect();
    (nat, se)
}

/// The measured record from its release, with the scales read off it.
struct Prepared {
    t_s: Vec<f64>,
    x_m: Vec<f64>,
    t_release_s: f64,
    noise_m: f64,
    half_period_s: f64,
    /// Turning points from the release.
    tps: Vec<(f64, f64)>,
}

fn prepare(rec: &DecayRecord, exp: &Experiment) -> Result<Prepared> {
    if rec.t_s.len() < 16 {
        return Err(Error::invalid(format!(
            "the record has {} samples; a diagnosis needs a free decay with at least 4 turning points",
            rec.t_s.len()
        )));
    }
    let noise_m = estimate_noise_m(&rec.x_m);
    let tp = find_turning_points(
        &rec.t_s,
        &rec.x_m,
        &TurningOptions {
            noise_m: Some(noise_m.max(1e-12)),
            ..TurningOptions::default()
        },
    )?;
    if tp.points.len() < 5 {
        return Err(Error::invalid(format!(
            "the record has {} turning points after the release; a diagnosis needs at least 4 \
             (a longer record, or an oscillation that stands out of the noise of {:.2e} m)",
            tp.points.len().saturating_sub(1),
            noise_m
        )));
    }
    let t0 = tp.points[0].t_s;
    let tps: Vec<(f64, f64)> = tp.points.iter().map(|p| (p.t_s - t0, p.x_m)).collect();
    let mut halves: Vec<f64> = tps.windows(2).take(6).map(|w| w[1].0 - w[0].0).collect();
    halves.sort_by(f64::total_cmp);
    let half = halves[halves.len() / 2];
    // The experiment must describe this record: its half period lies
    // between the box's alone and the box's with all beads riding along.
    let k = exp.spring_k_n_m();
    let t_box = std::f64::consts::PI * (exp.container.mass_kg / k).sqrt();
    let t_all = std::f64::consts::PI * (exp.total_mass_kg() / k).sqrt();
    if !(half > 0.7 * t_box && half < 1.4 * t_all) {
        return Err(Error::invalid(format!(
            "the record's half period is {half:.4} s, but the experiment's spring and masses give \
             {t_box:.4} s (box alone) to {t_all:.4} s (beads riding along): the config does not \
             match the data (wrong spring, masses or time unit?)"
        )));
    }
    let delta0 = tps[0].1.abs();
    let want = exp.initial.amplitude_m.abs();
    if (delta0 - want).abs() > 0.25 * want.max(1e-12) {
        return Err(Error::invalid(format!(
            "the record is released from {delta0:.5} m, but the experiment's initial.amplitude_m \
             is {want:.5} m: the config does not match the data (set --amplitude-m {delta0:.5}?)"
        )));
    }
    let start = rec.t_s.partition_point(|&t| t < t0);
    let t_s: Vec<f64> = rec.t_s[start..].iter().map(|t| t - t0).collect();
    let x_m = rec.x_m[start..].to_vec();
    Ok(Prepared {
        t_s,
        x_m,
        t_release_s: t0,
        noise_m,
        half_period_s: half,
        tps,
    })
}

/// Turning points of a record with amplitude `|x_n - x_{n-1}| / 2 >= min_m`, counted from the first.
fn strong_turning_points(tps: &[(f64, f64)], min_m: f64) -> usize {
    tps.windows(2)
        .take_while(|w| 0.5 * (w[1].1 - w[0].1).abs() >= min_m)
        .count()
}

/// Diagnoses a measured free-decay record against the experiment `exp`.
pub fn diagnose(rec: &DecayRecord, exp: &Experiment, opts: &DiagnoseOptions) -> Result<Diagnosis> {
    let started = std::time::Instant::now();
    exp.validate()?;
    if exp.drive.is_some() {
        return Err(Error::invalid(
            "the experiment is a shaker test (it has a [drive] section): a free-decay diagnosis \
             needs a box on a spring; use `diagnose --force F.csv --accel A.csv` for shaker data",
        ));
    }
    if opts.ensemble < 4 {
        return Err(Error::param("ensemble", "must be at least 4"));
    }
    let prep = prepare(rec, exp)?;
    let k = exp.spring_k_n_m();
    let delta0 = prep.tps[0].1.abs();
    let duration = *prep.t_s.last().unwrap_or(&0.0);
    let sample_hz = 1.0 / median_step(&prep.t_s);
    let min_amp = (10.0 * prep.noise_m).max(0.02 * delta0);
    let seeds: Vec<u64> = (0..opts.ensemble as u64).map(|i| opts.seed + i).collect();
    let fresh: Vec<u64> = (0..opts.ensemble as u64)
        .map(|i| opts.seed + 1_000_003 + i)
        .collect();
    let n_stages = 2 + opts.candidates.len() as u64;
    let bar = opts
        .progress
        .then(|| crate::progress::bar(opts.ensemble as u64 * (n_stages * 8), "simulations"));

    let mut ctx = Context {
        defs: Vec::new(),
        layout: Layout {
            n_turning: 0,
            window_s: 2.0 * prep.half_period_s,
            n_windows: ((duration / (2.0 * prep.half_period_s)).floor() as usize).max(1),
            duration_s: duration,
            k_n_m: k,
        },
        sampling: Sampling {
            seeds: seeds.clone(),
            duration_s: duration,
            sample_hz,
            noise_m: prep.noise_m,
        },
        floor: Vec::new(),
        measured: Vec::new(),
        fit_set: Vec::new(),
        held_set: Vec::new(),
        all_set: Vec::new(),
        weight: Vec::new(),
        noise_m: prep.noise_m,
        bar: bar.as_ref(),
        sims: Default::default(),
    };

    // Baseline (with --fit: the restitution fit first, on a provisional layout).
    let mut base = exp.clone();
    let mut members = ctx.simulate(&base, &seeds)?;
    let n_meas = strong_turning_points(&prep.tps, min_amp).min(80);
    let set_layout = |ctx: &mut Context, members: &[Member]| {
        let mut counts: Vec<usize> = members
            .iter()
            .map(|m| {
                features::turning_points(&m.t_s, &m.x_m, prep.noise_m)
                    .map(|(_, t)| strong_turning_points(&t, min_amp))
                    .unwrap_or(0)
            })
            .collect();
        counts.sort_unstable();
        let n_ens = counts[counts.len() / 4];
        ctx.layout.n_turning = n_meas.min(n_ens.max(4));
        ctx.defs = ctx.layout.defs(prep.half_period_s);
        let e0 = 0.5 * k * delta0 * delta0;
        let omega = std::f64::consts::PI / prep.half_period_s;
        let pos = prep.noise_m.max(1e-5 * delta0);
        ctx.floor = ctx
            .defs
            .iter()
            .map(|d| match d.group {
                Group::TurningAmplitudes | Group::Asymmetry | Group::RestOffset => pos,
                Group::ZeroCrossings => pos / (omega * delta0),
                Group::EnergyEnvelope => 1e-6 * e0 + 0.1 * k * prep.noise_m * prep.noise_m,
            })
            .collect();
        let tps_rel = &prep.tps;
        ctx.measured = features::extract(&prep.t_s, &prep.x_m, tps_rel, &ctx.layout);
        // Alternate features of each group between the fit and held-out halves.
        let mut count: BTreeMap<Group, usize> = BTreeMap::new();
        ctx.fit_set = ctx
            .defs
            .iter()
            .map(|d| {
                let c = count.entry(d.group).or_insert(0);
                *c += 1;
                *c % 2 == 1
            })
            .collect();
        ctx.held_set = ctx.fit_set.iter().map(|f| !f).collect();
        ctx.all_set = vec![true; ctx.defs.len()];
        let mut per_group: BTreeMap<Group, usize> = BTreeMap::new();
        for (d, (&f, m)) in ctx.defs.iter().zip(ctx.fit_set.iter().zip(&ctx.measured)) {
            if f && m.is_some() {
                *per_group.entry(d.group).or_insert(0) += 1;
            }
        }
        let ng = per_group.len().max(1) as f64;
        ctx.weight = ctx
            .defs
            .iter()
            .map(|d| 1.0 / (ng * *per_group.get(&d.group).unwrap_or(&1) as f64))
            .collect();
    };
    set_layout(&mut ctx, &members);
    let mut fitted = BTreeMap::new();
    let mut fitted_stderr = BTreeMap::new();
    if !opts.fit_baseline.is_empty() {
        for name in &opts.fit_baseline {
            if name != "e_pp" && name != "e_pw" {
                return Err(Error::param(
                    "fit",
                    format!("`{name}` cannot be fitted; expected e_pp and/or e_pw"),
                ));
            }
        }
        let st0 = ctx.features_of(&members, 1.0);
        let out = fit_effect(
            &ctx,
            &base,
            Effect::Restitution,
            &members,
            &st0.sd,
            &seeds,
            opts.max_iterations,
        )?;
        let spec = Effect::Restitution.params(&base);
        let (mut nat, se) = natural_with_stderr(&spec, &out.u, &out.stderr_u);
        // Keep the parameters not asked for at their stated values.
        for (i, s) in spec.iter().enumerate() {
            if opts.fit_baseline.iter().any(|n| n == s.name) {
                fitted.insert(s.name.to_string(), nat[i]);
                fitted_stderr.insert(s.name.to_string(), se[i]);
            } else {
                nat[i] = s.start;
            }
        }
        base = Effect::Restitution.apply(&base, &nat);
        members = ctx.simulate(&base, &seeds)?;
        set_layout(&mut ctx, &members);
    }
    let base_stats = ctx.features_of(&members, 1.0);
    let spread = base_stats.sd.clone();
    let z0 = base_stats.z(&ctx.measured);
    let score_all = ensemble::score(&z0, &ctx.defs, &ctx.all_set);
    let score_held = ensemble::score(&z0, &ctx.defs, &ctx.held_set);
    let n_groups = |set: &[bool]| {
        let mut g: Vec<Group> = ctx
            .defs
            .iter()
            .zip(set)
            .filter(|(_, &s)| s)
            .map(|(d, _)| d.group)
            .collect();
        g.dedup();
        g.len()
    };
    let tau_all = threshold(
        &base_stats.leave_one_out(&ctx.defs, &ctx.all_set),
        n_groups(&ctx.all_set),
    );
    let loo_held = base_stats.leave_one_out(&ctx.defs, &ctx.held_set);
    let tau_held = threshold(&loo_held, n_groups(&ctx.held_set));
    // The 90 % point: a candidate below it fits as a typical member would.
    let typical_held = quantile(&loo_held, n_groups(&ctx.held_set), 1.2816);
    let significant = score_all > tau_all;
    let chi2 = |z: &[Option<f64>]| z.iter().flatten().map(|z| z * z).sum::<f64>();
    let n_feat = z0.iter().flatten().count().max(1) as f64;
    let chi2_base = chi2(&z0);

    let discrepancies = discrepancies(&ctx, &base_stats, &z0);
    let mut groups = BTreeMap::new();
    for g in Group::ALL {
        let only: Vec<bool> = ctx.defs.iter().map(|d| d.group == g).collect();
        groups.insert(
            g.name().to_string(),
            ensemble::score(&z0, &ctx.defs, &only).sqrt(),
        );
    }

    let mut candidates = Vec::new();
    if significant {
        for &effect in &opts.candidates {
            let out = fit_effect(
                &ctx,
                &base,
                effect,
                &members,
                &spread,
                &seeds,
                opts.max_iterations,
            )?;
            let spec = effect.params(&base);
            let (nat, se) = natural_with_stderr(&spec, &out.u, &out.stderr_u);
            let z = out.stats.z(&ctx.measured);
            let held = ensemble::score(&z, &ctx.defs, &ctx.held_set);
            let all = ensemble::score(&z, &ctx.defs, &ctx.all_set);
            candidates.push(Candidate {
                name: effect.name().to_string(),
                params: spec
                    .iter()
                    .map(|s| s.name.to_string())
                    .zip(nat.iter().copied())
                    .collect(),
                stderr: spec
                    .iter()
                    .map(|s| s.name.to_string())
                    .zip(se.iter().copied())
                    .collect(),
                heldout_error: held.sqrt(),
                delta_bic: chi2(&z) + spec.len() as f64 * n_feat.ln() - chi2_base,
                feature_error: all,
                explains: held <= tau_held,
                typical: held <= typical_held,
                iterations: out.iterations,
                flags: effect.flags(&base, &nat),
                effect: Some(effect),
                natural: nat,
            });
        }
        // Occam: among the candidates that fit as a typical member would,
        // the one with the fewest parameters (then the lowest held-out
        // error): a candidate with more parameters can always fit a little
        // better. Then the others that explain, by held-out error.
        candidates.sort_by(|a, b| {
            b.typical
                .cmp(&a.typical)
                .then(b.explains.cmp(&a.explains))
                .then(if a.typical && b.typical {
                    a.params.len().cmp(&b.params.len())
                } else {
                    std::cmp::Ordering::Equal
                })
                .then(a.heldout_error.total_cmp(&b.heldout_error))
        });
    }

    let mut plot = PlotData {
        defs: ctx.defs.clone(),
        measured: ctx.measured.clone(),
        baseline: Some(base_stats.clone()),
        extended: None,
        record: (prep.t_s.clone(), prep.x_m.clone()),
        example_baseline: members.first().map(|m| (m.t_s.clone(), m.x_m.clone())),
        example_extended: None,
    };
    let (cause, ambiguous_with, would_resolve, extended_model, gain) = if !significant {
        ("none".to_string(), Vec::new(), None, None, None)
    } else if let Some(best) = candidates.first() {
        let effect = best.effect.expect("fitted candidates carry their effect");
        let cause = if best.explains {
            best.name.clone()
        } else {
            "unexplained".to_string()
        };
        let ambiguous: Vec<String> = candidates[1..]
            .iter()
            .filter(|c| {
                best.explains && c.explains && c.heldout_error <= 1.2 * best.heldout_error.max(1.0)
            })
            .map(|c| c.name.clone())
            .collect();
        let would_resolve = (!ambiguous.is_empty()).then(|| {
            let mut s = format!("{} ({})", effect.isolating_measurement(), best.name);
            for c in &candidates[1..] {
                if ambiguous.contains(&c.name) {
                    if let Some(e) = c.effect {
                        s.push_str(&format!("; {} ({})", e.isolating_measurement(), c.name));
                    }
                }
            }
            s
        });
        // Rerun the extended model with fresh arrangements.
        let ext = effect.apply(&base, &best.natural);
        let scale = effect.time_scale(&best.natural);
        let fresh_members = if effect.needs_simulation() {
            ctx.simulate(&ext, &fresh)?
        } else {
            ctx.simulate(&base, &fresh)?
        };
        let fresh_stats = ctx.features_of(&fresh_members, scale);
        let after = ensemble::score(&fresh_stats.z(&ctx.measured), &ctx.defs, &ctx.held_set).sqrt();
        let before = score_held.sqrt();
        plot.example_extended = fresh_members
            .first()
            .map(|m| (m.t_s.iter().map(|t| t * scale).collect(), m.x_m.clone()));
        plot.extended = Some(fresh_stats);
        (
            cause,
            ambiguous,
            would_resolve,
            Some(ExtendedModel {
                name: best.name.clone(),
                description: effect.describe().to_string(),
                params: best.params.clone(),
                stderr: best.stderr.clone(),
                flags: best.flags.clone(),
            }),
            Some(Gain {
                heldout_error_before: before,
                heldout_error_after: after,
                ratio: after / before.max(1e-300),
            }),
        )
    } else {
        ("unexplained".to_string(), Vec::new(), None, None, None)
    };
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    Ok(Diagnosis {
        baseline: Baseline {
            feature_error: score_all,
            heldout_error: score_held.sqrt(),
            threshold: tau_all,
            significant,
            groups,
            ensemble: opts.ensemble,
            fitted,
            fitted_stderr,
            noise_m: prep.noise_m,
        },
        discrepancies,
        candidates,
        cause,
        ambiguous_with,
        would_resolve,
        extended_model,
        gain,
        layout: ctx.layout.clone(),
        t_release_s: prep.t_release_s,
        simulations: ctx.sims.load(std::sync::atomic::Ordering::Relaxed),
        elapsed_s: started.elapsed().as_secs_f64(),
        plot,
    })
}

/// The per-group discrepancy table.
fn discrepancies(ctx: &Context, st: &Stats, z: &[Option<f64>]) -> Vec<Discrepancy> {
    let mut out = Vec::new();
    for g in Group::ALL {
        let only: Vec<bool> = ctx.defs.iter().map(|d| d.group == g).collect();
        let idx: Vec<usize> = (0..ctx.defs.len())
            .filter(|&j| only[j] && z[j].is_some())
            .collect();
        if idx.is_empty() {
            continue;
        }
        let s = ensemble::score(z, &ctx.defs, &only);
        let tau = threshold(&st.leave_one_out(&ctx.defs, &only), 2);
        let jmax = *idx
            .iter()
            .max_by(|&&a, &&b| z[a].unwrap().abs().total_cmp(&z[b].unwrap().abs()))
            .expect("non-empty");
        let diffs: Vec<f64> = idx
            .iter()
            .filter_map(|&j| Some(ctx.measured[j]? - st.mean[j]?))
            .collect();
        // For signed alternating features, compare magnitudes.
        let mag_diffs: Vec<f64> = idx
            .iter()
            .filter_map(|&j| Some(ctx.measured[j]?.abs() - st.mean[j]?.abs()))
            .collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let at_t = ctx.defs[jmax].t_s;
        let zmax = z[jmax].unwrap();
        let (diff, description) = match g {
            Group::TurningAmplitudes => {
                let d = mean(&mag_diffs);
                (
                    d,
                    format!(
                        "the turning points are on average {:.3} mm {} than the ensemble's \
                         (the decay is {}); largest at n = {} ({:+.1} spreads)",
                        d.abs() * 1e3,
                        if d < 0.0 { "smaller" } else { "larger" },
                        if d < 0.0 { "faster" } else { "slower" },
                        ctx.defs[jmax].index,
                        zmax
                    ),
                )
            }
            Group::ZeroCrossings => {
                let d = mean(&diffs);
                let last = idx
                    .iter()
                    .rev()
                    .find_map(|&j| Some((ctx.measured[j]?, st.mean[j]?, ctx.defs[j].index)));
                let freq = last
                    .map(|(m, e, n)| {
                        let _ = n;
                        (e / m - 1.0) * 100.0
                    })
                    .unwrap_or(0.0);
                (
                    d,
                    format!(
                        "the crossings come on average {:.2} ms {}: the mean frequency is {:+.2} % \
                         off; largest at crossing {} ({:+.1} spreads)",
                        d.abs() * 1e3,
                        if d < 0.0 { "early" } else { "late" },
                        freq,
                        ctx.defs[jmax].index,
                        zmax
                    ),
                )
            }
            Group::Asymmetry => {
                let d = mean(&diffs);
                (
                    d,
                    format!(
                        "the oscillation's midline is {:+.3} mm from the ensemble's on average; \
                         largest at n = {} ({:+.1} spreads)",
                        d * 1e3,
                        ctx.defs[jmax].index,
                        zmax
                    ),
                )
            }
            Group::EnergyEnvelope => {
                let ratios: Vec<f64> = idx
                    .iter()
                    .filter_map(|&j| Some(ctx.measured[j]? / st.mean[j]?.max(1e-300)))
                    .collect();
                let tail = ratios.len() * 3 / 4;
                let late = mean(&ratios[tail..]);
                (
                    mean(&diffs),
                    format!(
                        "the energy is {:.2} times the ensemble's over the last quarter (the tail); \
                         largest difference at t = {:.2} s ({:+.1} spreads)",
                        late, at_t, zmax
                    ),
                )
            }
            Group::RestOffset => {
                let d = mean(&diffs);
                (
                    d,
                    format!(
                        "the rest position is {:+.3} mm from the ensemble's ({:+.1} spreads)",
                        d * 1e3,
                        zmax
                    ),
                )
            }
        };
        out.push(Discrepancy {
            feature: g.name().to_string(),
            significant: s > tau,
            rms_z: s.sqrt(),
            max_z: zmax,
            at_t_s: at_t,
            mean_difference: diff,
            unit: g.unit().to_string(),
            description,
        });
    }
    out
}
