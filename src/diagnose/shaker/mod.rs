//! Shaker-test diagnosis (issue 7): what the simulated shaker gets wrong in a
//! set of force and acceleration records, and which sensor or physics effect
//! is to blame. Entry point: [`diagnose_shaker`].
//!
//! # Method
//!
//! 1. Every recording is analysed as `power` does (drive from the
//!    accelerometer, sin^4 taper over M whole periods). Its complex force and
//!    acceleration coefficients F_k, A_k at the drive harmonics are taken
//!    over three spans: the whole window, its first and its second half
//!    (the last two for the held-out error). Corrections the experiment file
//!    declares (`drive.enclosure_mass_kg`, `drive.air_damping_n_s_m`,
//!    `sensors.*.lag_s`, `highpass_hz`, `gain`) are applied first.
//! 2. The declared experiment is simulated as an ensemble (seeds
//!    `seed..seed+N`) at each recording's measured drive frequency and
//!    amplitude, clean sensors, no enclosure mass: the bead force alone.
//!    Its coefficients are expressed in the frame of the drive's phase
//!    (b_k conj(u)^k, u the unit phasor of the fundamental of a), giving a
//!    mean and a 2x2 covariance per harmonic. Recordings with the same drive
//!    share one ensemble. `--empty` recordings have no bead force: the
//!    empty enclosure ([`Reference::Empty`]) or a locked granulate
//!    ([`Reference::Locked`], Gamma < 1), whose beads N m move with the
//!    enclosure as a rigid mass (M_decl + N m in the model below).
//! 3. The model of a measured fundamental under the catalogue's effects:
//!
//!    ```text
//!    A_true = A e^{j w lag} (1 - j f_c / f)             (sensor-lag, accelerometer-highpass)
//!    F      = g [ (M_decl + dM) A_true + c A_true / (j w) + B u ]
//!                                                    (force-gain, enclosure-mass, air-damping)
//!    ```
//!
//!    With Z = F / V (V = A / (j w)) and Z_true ~ j w M: a lag gives
//!    Re Z = -w^2 M lag (negative damping growing with w^2), the high-pass
//!    +M w_c (constant damping), air +c, a mass j w dM, a gain (g - 1) Z.
//!    Each effect is fitted alone (Gauss-Newton on the residuals whitened by
//!    the ensemble covariance plus the sensor noise) to the fundamentals of
//!    all recordings jointly; BIC = chi^2 + p ln n ranks them against the
//!    baseline (no effect).
//!    Unless `quiet_intervals` is off, every full recording also gives an
//!    internal empty reference: its force fundamental over the bead-free
//!    samples between impacts ([`quiet`]), which read `g [(M_decl + dM)
//!    A_true + c V]` exactly as an empty-enclosure recording would, with the
//!    precision of the sensor noise. It pins the sensor chain without the
//!    granular model, so a lag, a high-pass or air damping is sized to the
//!    noise, not to how well the ensemble predicts this recording's bead
//!    dissipation (sack2013-vertical, planted lag 4.704e-4 s: 5.56e-4 +-
//!    5.0e-5 and corrected power +3.8 % without it, 4.7000e-4 +- 4.3e-7 and
//!    +0.8 % with it), and it separates the look-alike pairs (mass/gain,
//!    air/high-pass) as an `--empty` recording does. Where impacts fill more
//!    than half the samples, or the rest is not white noise, there is none
//!    (the notes say which).
//! 4. Harmonics 2..K are not used to fit: they depend on the granular model
//!    (restitution, friction) that is itself under test. They check the
//!    shape: after the chosen effect (a gain scales them, a lag or a
//!    high-pass rotates them), they must agree with the ensemble.
//!
//! # Decision (`cause`)
//!
//! Each term's statistic t = d' C^-1 d has the tail of 2 F(2, nu) (nu = N - 2
//! for an ensemble of N, 20 for noise-bin variances); Fisher's method
//! combines the terms into one p-value. `none`: the baseline is consistent
//! (p >= `p_threshold`) in fundamentals and shape and no effect lowers the
//! BIC by `ambiguity_delta_bic`; stray tones, if any, then give
//! `stray-tones`. Otherwise the effect of lowest BIC among those consistent
//! in fundamentals and shape is the cause; every other consistent effect
//! within `ambiguity_delta_bic` of it is listed in `ambiguous_with`, with the
//! recording that would separate them in `would_resolve`. No consistent
//! effect: `unexplained`.
//!
//! # Corrected power
//!
//! `power` with the declared and the fitted corrections (lag, high-pass and
//! mass as its options; the force divided by the gain), less the air's share
//! c |V_1|^2 / 2, which is real dissipation but not the damper's.
//!
//! # `particle-friction`
//!
//! Friction is a property of the granular model, not of the sensors: the
//! bead force b_k itself changes. Rough spheres (the simulator's tangential
//! restitution beta, -1 smooth) lose tangential energy in proportion to
//! 1 - beta^2, which a frictionless model cannot match at any e_pp (on
//! sack2013 with a 1 kg enclosure, e_pp = 0.5, 0.75, 0.95 give a collision
//! loss of 0.85, 1.05, 0.955 W; beta = -0.5 gives 1.12 W, and harmonic 3
//! grows by ~60 %). beta is fitted on [-1, 0] (beyond sticking the loss
//! falls again and beta is not identifiable): ensembles at a probe midway
//! between the declared beta and 0, then at each new estimate (at most two
//! more), with the bead force interpolated in beta between them
//! ([`model::interpolate`]). The sensors are unaffected, so the corrected
//! power is the measured one; the extended model's prediction is the
//! ensembles' collision loss at the fitted beta
//! (`extended_model_power_w`). By default ([`FrictionFit::Auto`]) it is
//! fitted only when no other effect explains the data, since its ensembles
//! cost two to three times the baseline's.

pub mod each;
mod ensemble;
pub mod harmonics;
mod input;
pub mod model;
pub mod quiet;
mod report;
pub mod stats;
pub mod tones;

pub use input::{batch_dirs, read_batch, read_pair, read_recording_dir};
pub use model::Effects;
pub use report::write_report;
pub use tones::Tone;

use crate::config::Experiment;
use crate::error::{Error, Result};
use crate::power::{estimate_power, PowerOptions, Signal};
use ensemble::{simulate_ensembles, DriveKey, Ensemble};
use harmonics::{channel_coeffs, Span};
use model::{fit, rms_error_n, score, HarmObs, Obs, Param, Terms};
use rustfft::num_complex::Complex64 as C;
use stats::Cov2;
use std::collections::BTreeMap;
use std::f64::consts::PI;

/// The catalogue, in the order candidates are reported.
pub const CATALOGUE: &[&str] = &[
    "sensor-lag",
    "accelerometer-highpass",
    "enclosure-mass",
    "air-damping",
    "stray-tones",
    "force-gain",
    "particle-friction",
];

/// The fitted candidates and the parameter each varies.
const FITTED: &[(&str, Param)] = &[
    ("sensor-lag", Param::Lag),
    ("accelerometer-highpass", Param::Highpass),
    ("enclosure-mass", Param::Mass),
    ("air-damping", Param::Air),
    ("force-gain", Param::Gain),
];

/// Upper end of the fitted tangential restitution (sticking; beyond it the
/// tangential loss 1 - beta^2 falls again and beta is not identifiable).
const FRICTION_BETA_MAX: f64 = 0.0;

/// What the `--empty` reference recordings hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Reference {
    /// The empty enclosure: no bead force.
    #[default]
    Empty,
    /// A locked granulate (Gamma < 1): the beads move with the enclosure
    /// as a rigid mass N m.
    Locked,
}

/// When `particle-friction` is fitted (each fit simulates two or three
/// more ensembles at other tangential restitutions).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrictionFit {
    /// Only when no other catalogue effect explains the data (the result
    /// would otherwise be `unexplained`).
    #[default]
    Auto,
    /// Always, alongside the other effects.
    Always,
    /// Never.
    Never,
}

/// One shaker recording.
#[derive(Debug, Clone)]
pub struct Recording {
    /// A name for messages and the report (the batch subfolder).
    pub name: String,
    /// Force channel, N.
    pub force: Signal,
    /// Acceleration channel, m/s^2.
    pub accel: Signal,
    /// Nominal drive frequency (meta.toml `freq_hz`), Hz.
    pub drive_hint_hz: Option<f64>,
    /// Nominal amplitude (meta.toml `amplitude_m`), m.
    pub amplitude_hint_m: Option<f64>,
    /// Collision-loss power, when known (simulated records), W.
    pub truth_power_w: Option<f64>,
}

impl Recording {
    /// The force and acceleration records of a simulation of the driven
    /// experiment `exp` with bead-arrangement seed `seed`, with their
    /// collision-loss truth: the simulated measurement the diagnosis is
    /// tested on. Errors: an experiment without a `[drive]`, and whatever
    /// the simulator rejects.
    pub fn simulate(exp: &Experiment, seed: u64, name: &str) -> Result<Recording> {
        let mut e = exp.clone();
        e.run.seed = seed;
        let run = crate::sim::simulate(&e, &Default::default())?;
        let s = run.shaker.ok_or_else(|| {
            Error::param(
                "drive",
                format!(
                    "experiment `{}` has no [drive] section: no shaker records",
                    e.name
                ),
            )
        })?;
        let dt = 1.0 / e.run.sample_hz;
        let t0 = s.t_s.first().copied().unwrap_or(0.0);
        Ok(Recording {
            name: name.into(),
            force: Signal::new(t0, dt, s.force_n),
            accel: Signal::new(t0, dt, s.accel_m_s2),
            drive_hint_hz: None,
            amplitude_hint_m: None,
            truth_power_w: s.truth.map(|t| t.power_w),
        })
    }
}

/// Options of [`diagnose_shaker`].
#[derive(Debug, Clone)]
pub struct ShakerDiagnoseOptions {
    /// Simulations per distinct drive (at least 4).
    pub ensemble: usize,
    /// Seed of the ensemble's first member.
    pub seed: u64,
    /// Harmonics compared (1 is fitted, 2..=harmonics check the shape).
    pub harmonics: usize,
    /// BIC difference below which two explanations count as ambiguous, and
    /// the improvement over the baseline an effect needs to be named.
    pub ambiguity_delta_bic: f64,
    /// p-value below which data are inconsistent with a model.
    pub p_threshold: f64,
    /// Periodogram peak over its local median that makes a stray tone.
    pub tone_threshold: f64,
    /// Progress bar on stderr.
    pub progress: bool,
    /// What the `empty` reference recordings are.
    pub reference: Reference,
    /// When to fit `particle-friction`.
    pub friction: FrictionFit,
    /// Use each full recording's bead-free samples as an internal empty
    /// reference ([`quiet`]): the sensor chain seen without the granular
    /// model, to the precision of the sensor noise.
    pub quiet_intervals: bool,
}

impl Default for ShakerDiagnoseOptions {
    fn default() -> Self {
        ShakerDiagnoseOptions {
            ensemble: 12,
            seed: 1000,
            harmonics: 6,
            ambiguity_delta_bic: 10.0,
            p_threshold: 1e-3,
            tone_threshold: 50.0,
            progress: false,
            reference: Reference::Empty,
            friction: FrictionFit::Auto,
            quiet_intervals: true,
        }
    }
}

/// The baseline model (the declared experiment, no effect) against the data.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Baseline {
    /// chi^2 of the fundamentals.
    pub chi2: f64,
    /// Real data in it (2 per recording).
    pub n_data: usize,
    /// Consistency p-value of the fundamentals.
    pub p_value: f64,
    /// Consistency p-value of harmonics 2..K.
    pub shape_p_value: f64,
    /// RMS error of the predicted force fundamental on the held-out halves, N.
    pub heldout_error: f64,
}

/// One harmonic of one recording: measured against simulated.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Discrepancy {
    /// The recording's name.
    pub recording: String,
    /// Harmonic number (1: the drive frequency).
    pub k: usize,
    /// Its frequency, k times the measured drive frequency (Hz).
    pub freq_hz: f64,
    /// |F_k| measured (declared corrections applied), one-sided, N.
    pub measured_amplitude_n: f64,
    /// |F_k| the baseline predicts, N.
    pub simulated_amplitude_n: f64,
    /// Phase of the measured force relative to the drive's acceleration, degrees.
    pub measured_phase_deg: f64,
    /// Phase of the predicted force, degrees.
    pub simulated_phase_deg: f64,
    /// Whitened residual size sqrt(d' C^-1 d) (about 1.4 for pure noise).
    pub z: f64,
}

/// One fitted explanation.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Candidate {
    /// Catalogue name.
    pub name: String,
    /// Fitted sizes (keys carry units).
    pub params: BTreeMap<String, f64>,
    /// Their standard errors.
    pub stderr: BTreeMap<String, f64>,
    /// RMS error of the force fundamental on the held-out halves after a fit
    /// on the first halves, N.
    pub heldout_error: f64,
    /// BIC minus the baseline's (negative: better).
    pub delta_bic: f64,
    /// chi^2 of the fundamentals.
    pub chi2: f64,
    /// Consistency p-value of the fundamentals.
    pub p_value: f64,
    /// Consistency p-value of harmonics 2..K after the effect.
    pub shape_p_value: f64,
    /// The fit ended on the physical bound (no improvement possible).
    pub at_bound: bool,
}

/// Held-out error before and after the cause's correction.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Gain {
    /// The baseline's held-out RMS error of the force fundamental (N).
    pub heldout_error_before: f64,
    /// The extended model's (N).
    pub heldout_error_after: f64,
    /// before / after.
    pub ratio: f64,
}

/// The model extended with the cause.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ExtendedModel {
    /// The effect added (a catalogue name or `none`).
    pub cause: String,
    /// All effect sizes of the extended model.
    pub effects: Effects,
    /// chi^2 of the fundamentals under the extended model.
    pub chi2: f64,
    /// Its consistency p-value.
    pub p_value: f64,
    /// Consistency p-value of harmonics 2..K under the extended model.
    pub shape_p_value: f64,
}

/// One recording's numbers.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RecordingResult {
    /// The recording's name (its folder, or folder/file stem).
    pub name: String,
    /// An `--empty` reference recording (empty enclosure or locked granulate).
    pub empty: bool,
    /// Drive frequency measured from the accelerometer (Hz).
    pub drive_hz: f64,
    /// Drive displacement amplitude X from the accelerometer (m).
    pub amplitude_m: f64,
    /// Gamma = X w^2 / g.
    pub gamma: f64,
    /// Whole drive periods analysed.
    pub cycles_used: usize,
    /// `power` with the declared corrections only, W.
    pub power_uncorrected_w: f64,
    /// With the cause's correction too, W.
    pub power_corrected_w: f64,
    /// Noise standard deviation of the estimate, W.
    pub power_std_w: Option<f64>,
    /// Collision-loss truth when known, W.
    pub power_truth_w: Option<f64>,
    /// The ensemble's mean collision-loss power (the model's prediction), W.
    pub model_power_w: Option<f64>,
    /// Its spread over the members, W.
    pub model_power_std_w: Option<f64>,
    /// The extended model's prediction (the cause's fitted tangential
    /// restitution for `particle-friction`, else the same as the model's), W.
    pub extended_model_power_w: Option<f64>,
}

/// What [`diagnose_shaker`] found.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ShakerDiagnosis {
    /// How well the stated model fits, before any effect.
    pub baseline: Baseline,
    /// Measured against simulated force, per recording and harmonic.
    pub discrepancies: Vec<Discrepancy>,
    /// Every catalogue entry fitted.
    pub candidates: Vec<Candidate>,
    /// A catalogue name, `none` or `unexplained`.
    pub cause: String,
    /// Other catalogue entries that explain the data as well.
    pub ambiguous_with: Vec<String>,
    /// The recording that would tell them apart.
    pub would_resolve: Option<String>,
    /// The model with the cause added.
    pub extended_model: ExtendedModel,
    /// Held-out error before and after.
    pub gain: Gain,
    /// Stray tones found (not drive harmonics).
    pub tones: Vec<Tone>,
    /// Per recording: drive, power before and after the correction, truth.
    pub recordings: Vec<RecordingResult>,
    /// Simulations per drive.
    pub ensemble: usize,
    /// Catalogue entries not tested, and other caveats.
    pub notes: Vec<String>,
}

/// A recording after the harmonic analysis.
#[derive(Clone)]
struct Prepared {
    name: String,
    empty: bool,
    /// The bead-free samples of a full recording (an internal empty
    /// reference: fundamental only; `empty` is set too).
    quiet: bool,
    drive_hz: f64,
    amplitude_m: f64,
    gamma: f64,
    cycles: usize,
    dt_s: f64,
    samples: usize,
    spans: Vec<Span>,
    /// Per span: force and accel coefficients (declared corrections applied).
    f: Vec<harmonics::ChannelCoeffs>,
    a: Vec<harmonics::ChannelCoeffs>,
    base_opts: PowerOptions,
    uncorrected: crate::power::PowerReport,
    truth: Option<f64>,
    force_gain_decl: f64,
    accel_gain_decl: f64,
    air_decl: f64,
}

/// Diagnoses shaker recordings of experiment `exp` (which must have a
/// `[drive]`); `empty` are reference recordings of the empty enclosure.
///
/// Errors: no recordings, an experiment without a drive, a recording whose
/// drive differs from the experiment's (or meta.toml's) by more than 10 %
/// in frequency or 25 % in amplitude ([`Error::File`] naming the force file),
/// and everything [`estimate_power`] rejects.
pub fn diagnose_shaker(
    recordings: &[Recording],
    empty: Option<&[Recording]>,
    exp: &Experiment,
    opts: &ShakerDiagnoseOptions,
) -> Result<ShakerDiagnosis> {
    if recordings.is_empty() {
        return Err(Error::invalid("no recordings to diagnose"));
    }
    if opts.ensemble < 4 {
        return Err(Error::param(
            "ensemble",
            format!("expected at least 4 simulations, got {}", opts.ensemble),
        ));
    }
    if opts.harmonics < 1 {
        return Err(Error::param("harmonics", "expected at least 1"));
    }
    exp.validate()?;
    let drive = exp.drive.as_ref().ok_or_else(|| {
        Error::param(
            "drive",
            format!(
                "experiment `{}` has no [drive] section: the shaker diagnosis needs a driven experiment",
                exp.name
            ),
        )
    })?;
    let k_max = opts.harmonics;
    let mut prepared = Vec::new();
    for r in recordings {
        prepared.push(prepare(r, false, false, exp, k_max)?);
    }
    for r in empty.unwrap_or(&[]) {
        prepared.push(prepare(
            r,
            true,
            opts.reference == Reference::Locked,
            exp,
            k_max,
        )?);
    }
    let _ = drive;
    // Internal empty references from the full recordings' quiet samples,
    // after every real recording (the per-recording outputs skip them).
    let mut quiet_notes = Vec::new();
    if opts.quiet_intervals {
        let quiet: Vec<(String, Option<(Prepared, f64)>)> = prepared
            .iter()
            .zip(recordings)
            .map(|(p, r)| (p.name.clone(), quiet_prepared(p, r)))
            .collect();
        for (name, q) in quiet {
            match q {
                Some((q, frac)) => {
                    quiet_notes.push(format!(
                        "{name}: {:.0} % of the samples are bead-free and serve as an internal empty reference",
                        100.0 * frac
                    ));
                    prepared.push(q);
                }
                None => quiet_notes.push(format!(
                    "{name}: too few bead-free samples (or their residual is not white noise) for an internal empty reference"
                )),
            }
        }
    }

    // Ensembles, one per distinct drive of the full recordings.
    let mut keys: Vec<DriveKey> = Vec::new();
    let mut key_of: Vec<Option<usize>> = Vec::new();
    for p in &prepared {
        if p.empty {
            key_of.push(None);
            continue;
        }
        let key = DriveKey {
            drive_hz: p.drive_hz,
            amplitude_m: p.amplitude_m,
            samples: p.samples,
            dt_s: p.dt_s,
            spans: p.spans.clone(),
        };
        match keys.iter().position(|k| k.matches(&key)) {
            Some(i) => key_of.push(Some(i)),
            None => {
                keys.push(key);
                key_of.push(Some(keys.len() - 1));
            }
        }
    }
    let ens = simulate_ensembles(exp, &keys, opts.ensemble, opts.seed, k_max, opts.progress)?;
    let beta0 = exp.restitution.tangential;
    let mut grid: Vec<(f64, Vec<Ensemble>)> = vec![(beta0, ens)];

    let m_decl = exp
        .drive
        .as_ref()
        .map(|d| d.enclosure_mass_kg)
        .unwrap_or(0.0);
    // A locked granulate moves with the enclosure as a rigid mass.
    let m_rigid = match opts.reference {
        Reference::Empty => 0.0,
        Reference::Locked => exp.particles.mass_kg * exp.particles.n as f64,
    };
    let setup = ObsSetup {
        prepared: &prepared,
        key_of: &key_of,
        k_max,
        m_decl,
        m_rigid,
    };
    let neutral = Effects::default();
    let (baseline, mut candidates, mut fits, ln_n, chi2_0) = {
        let obs = build_obs(&setup, &grid);
        let ts = TermSets::new(&obs);
        let (chi2_0, n_data, p0) = score(&ts.whole, &neutral);
        let ln_n = (n_data as f64).ln();
        let baseline = Baseline {
            chi2: chi2_0,
            n_data,
            p_value: p0,
            shape_p_value: ts.shape_p(&neutral),
            heldout_error: rms_error_n(&ts.test, &neutral),
        };
        let mut candidates = Vec::new();
        let mut fits = Vec::new();
        for &(name, param) in FITTED {
            let (c, r) = candidate(name, param, &neutral, &ts, chi2_0, ln_n);
            candidates.push(c);
            fits.push(r);
        }
        (baseline, candidates, fits, ln_n, chi2_0)
    };

    // Stray tones.
    let mut tones = Vec::new();
    for (i, r) in recordings.iter().chain(empty.unwrap_or(&[])).enumerate() {
        let p = &prepared[i];
        let model: &[f64] = key_of[i]
            .map(|g| grid[0].1[g].periodogram.as_slice())
            .unwrap_or(&[]);
        tones.extend(tones::find_tones(
            &r.force.values,
            p.dt_s,
            p.drive_hz,
            model,
            opts.tone_threshold,
            "force",
            &p.name,
        ));
        tones.extend(tones::find_tones(
            &r.accel.values,
            p.dt_s,
            p.drive_hz,
            &[],
            opts.tone_threshold,
            "accel",
            &p.name,
        ));
    }

    // Decision among the linear effects.
    let thr = opts.p_threshold;
    let ok = |c: &Candidate| c.p_value >= thr && c.shape_p_value >= thr && !c.at_bound;
    let baseline_ok = baseline.p_value >= thr && baseline.shape_p_value >= thr;
    let decide = |candidates: &[Candidate]| {
        let best = candidates
            .iter()
            .enumerate()
            .filter(|(_, c)| ok(c))
            .min_by(|a, b| a.1.delta_bic.total_cmp(&b.1.delta_bic))
            .map(|(i, _)| i);
        let improves = best
            .map(|i| candidates[i].delta_bic <= -opts.ambiguity_delta_bic)
            .unwrap_or(false);
        if baseline_ok && !improves {
            Decision::None
        } else if let Some(b) = best {
            Decision::Named(b)
        } else {
            Decision::Unexplained
        }
    };
    let have_full = prepared.iter().any(|p| !p.empty);
    let want_friction = have_full
        && beta0 < FRICTION_BETA_MAX - 0.05
        && match opts.friction {
            FrictionFit::Always => true,
            FrictionFit::Never => false,
            FrictionFit::Auto => decide(&candidates) == Decision::Unexplained,
        };
    if want_friction {
        let (c, r) = fit_friction(exp, &keys, &setup, &mut grid, opts, chi2_0, ln_n)?;
        candidates.push(c);
        fits.push(r);
    }
    let obs = build_obs(&setup, &grid);
    let ts = TermSets::new(&obs);
    let mut ambiguous_with = Vec::new();
    let (cause, effects) = match decide(&candidates) {
        Decision::None => {
            let c = if tones.is_empty() {
                "none"
            } else {
                "stray-tones"
            };
            (c.to_string(), neutral)
        }
        Decision::Named(b) => {
            for (i, c) in candidates.iter().enumerate() {
                if i != b
                    && ok(c)
                    && c.delta_bic - candidates[b].delta_bic < opts.ambiguity_delta_bic
                {
                    ambiguous_with.push(c.name.clone());
                }
            }
            (candidates[b].name.clone(), fits[b].effects)
        }
        Decision::Unexplained => ("unexplained".to_string(), neutral),
    };
    let would_resolve = resolve_hint(
        &cause,
        &ambiguous_with,
        empty.is_some_and(|e| !e.is_empty()),
    );
    let held_after = match candidates.iter().position(|c| c.name == cause) {
        Some(i) => candidates[i].heldout_error,
        None => baseline.heldout_error,
    };
    let (chi2_x, _, p_x) = score(&ts.whole, &effects);
    let extended_model = ExtendedModel {
        cause: cause.clone(),
        effects,
        chi2: chi2_x,
        p_value: p_x,
        shape_p_value: ts.shape_p(&effects),
    };
    let gain = Gain {
        heldout_error_before: baseline.heldout_error,
        heldout_error_after: held_after,
        ratio: baseline.heldout_error / held_after.max(1e-300),
    };

    // Discrepancies (baseline) per recording and harmonic.
    let mut discrepancies = Vec::new();
    for o in &obs[0] {
        let p = &prepared[o.rec];
        let u = o.h[0].a / o.h[0].a.norm();
        for (i, h) in o.h.iter().enumerate() {
            let (pred, _) = model::predict(o, i, &neutral);
            let r = model::whitened(o, i, &neutral);
            let rel = |c: C| (c * u.conj().powu(h.k as u32)).arg().to_degrees();
            discrepancies.push(Discrepancy {
                recording: p.name.clone(),
                k: h.k,
                freq_hz: h.k as f64 * p.drive_hz,
                measured_amplitude_n: 2.0 * h.f.norm(),
                simulated_amplitude_n: 2.0 * pred.norm(),
                measured_phase_deg: rel(h.f),
                simulated_phase_deg: rel(pred),
                z: (r[0] * r[0] + r[1] * r[1]).sqrt(),
            });
        }
    }

    // Powers.
    let mut recs = Vec::new();
    for (i, (p, r)) in prepared
        .iter()
        .zip(recordings.iter().chain(empty.unwrap_or(&[])))
        .enumerate()
    {
        let corrected = corrected_power(p, r, &effects)?;
        let stats = |e: &Ensemble| {
            let v = &e.member_power_w;
            let n = v.len() as f64;
            let m = v.iter().sum::<f64>() / n;
            let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            (m, s)
        };
        let (model_power_w, model_power_std_w) = match key_of[i] {
            Some(g) => {
                let (m, s) = stats(&grid[0].1[g]);
                (Some(m), Some(s))
            }
            None => (None, None),
        };
        // The extended model's prediction: the bead model changes only with
        // a fitted tangential restitution (interpolated like the force).
        let extended_model_power_w = match (key_of[i], effects.tangential_restitution) {
            (Some(g), Some(beta)) => {
                let mut pts: Vec<model::GridPoint> = grid
                    .iter()
                    .map(|(b, en)| model::GridPoint {
                        beta: *b,
                        mean: C::new(stats(&en[g]).0, 0.0),
                        cov: Cov2::default(),
                    })
                    .collect();
                pts.sort_by(|a, b| a.beta.total_cmp(&b.beta));
                Some(model::interpolate(&pts, beta).0.re)
            }
            _ => model_power_w,
        };
        recs.push(RecordingResult {
            name: p.name.clone(),
            empty: p.empty,
            drive_hz: p.drive_hz,
            amplitude_m: p.amplitude_m,
            gamma: p.gamma,
            cycles_used: p.cycles,
            power_uncorrected_w: p.uncorrected.power_w,
            power_corrected_w: corrected,
            power_std_w: p.uncorrected.power_std_w,
            power_truth_w: p.truth,
            model_power_w,
            model_power_std_w,
            extended_model_power_w,
        });
    }
    let mut notes = vec![
        match (want_friction, opts.friction) {
            (true, _) => format!(
                "particle-friction: tangential restitution fitted on ensembles at beta = {:?}",
                grid.iter().map(|g| g.0).collect::<Vec<_>>()
            ),
            (false, FrictionFit::Never) => "particle-friction was not fitted (FrictionFit::Never)".to_string(),
            (false, _) if beta0 >= FRICTION_BETA_MAX - 0.05 => format!(
                "particle-friction is not fitted: the declared tangential restitution {beta0} leaves no frictional range below {FRICTION_BETA_MAX}"
            ),
            (false, _) => "particle-friction was not fitted: another effect (or none) explains the data, and its ensembles cost as much as the baseline's".to_string(),
        },
        format!(
            "harmonic 1 is fitted; harmonics 2..={k_max} only check the shape (they depend on the granular model)"
        ),
    ];
    notes.extend(quiet_notes);
    Ok(ShakerDiagnosis {
        baseline,
        discrepancies,
        candidates,
        cause,
        ambiguous_with,
        would_resolve,
        extended_model,
        gain,
        tones,
        recordings: recs,
        ensemble: opts.ensemble,
        notes,
    })
}

/// What the observations are built from besides the ensembles.
struct ObsSetup<'a> {
    prepared: &'a [Prepared],
    key_of: &'a [Option<usize>],
    k_max: usize,
    m_decl: f64,
    m_rigid: f64,
}

/// The observations per span (whole, first half, second half); `grid[0]` is
/// the declared model, further entries other tangential restitutions.
fn build_obs(setup: &ObsSetup, grid: &[(f64, Vec<Ensemble>)]) -> Vec<Vec<Obs>> {
    let mut order: Vec<usize> = (0..grid.len()).collect();
    order.sort_by(|&a, &b| grid[a].0.total_cmp(&grid[b].0));
    (0..3)
        .map(|s| {
            setup
                .prepared
                .iter()
                .enumerate()
                .filter(|(_, p)| s < p.spans.len())
                .map(|(i, p)| {
                    let g = setup.key_of[i];
                    let n_ens = g.map(|g| grid[0].1[g].members).unwrap_or(0);
                    Obs {
                        rec: i,
                        w: 2.0 * PI * p.drive_hz,
                        m_decl: setup.m_decl,
                        m_rigid: if p.empty && !p.quiet {
                            setup.m_rigid
                        } else {
                            0.0
                        },
                        n_ens,
                        h: (0..setup.k_max.min(p.f[s].at.len()))
                            .map(|k| {
                                let (b_mean, b_cov, b_noise) = match g {
                                    Some(g) => {
                                        let st = &grid[0].1[g].spans[s];
                                        (st.mean[k], st.cov[k], st.noise[k])
                                    }
                                    None => (C::new(0.0, 0.0), Cov2::default(), 0.0),
                                };
                                let b_grid = match g {
                                    Some(g) if grid.len() > 1 => order
                                        .iter()
                                        .map(|&j| {
                                            let st = &grid[j].1[g].spans[s];
                                            model::GridPoint {
                                                beta: grid[j].0,
                                                mean: st.mean[k],
                                                cov: st.cov[k],
                                            }
                                        })
                                        .collect(),
                                    _ => Vec::new(),
                                };
                                HarmObs {
                                    k: k + 1,
                                    f: p.f[s].at[k],
                                    a: p.a[s].at[k],
                                    b_mean,
                                    b_cov,
                                    b_grid,
                                    // The beads' own fluctuation is in both
                                    // noise estimates: keep the sensor's.
                                    noise_f: (p.f[s].noise_var[k] - b_noise).max(0.0),
                                    noise_a: p.a[s].noise_var[k],
                                }
                            })
                            .collect(),
                    }
                })
                .collect()
        })
        .collect()
}

/// The term sets the statistics run over.
struct TermSets<'a> {
    /// Fundamentals over the whole windows.
    whole: Terms<'a>,
    /// Fundamentals over the first halves (fit) and second halves (held out).
    train: Terms<'a>,
    test: Terms<'a>,
    /// Harmonics 2..K over the whole windows.
    shape: Terms<'a>,
}

impl<'a> TermSets<'a> {
    fn new(obs: &'a [Vec<Obs>]) -> Self {
        let fund = |s: usize| -> Terms<'a> { obs[s].iter().map(|o| (o, 0)).collect() };
        let shape: Terms = obs[0]
            .iter()
            .flat_map(|o| (1..o.h.len()).map(move |i| (o, i)))
            .collect();
        let have_halves = !obs[1].is_empty() && obs[1].len() == obs[0].len();
        let (train, test) = if have_halves {
            (fund(1), fund(2))
        } else {
            (fund(0), fund(0))
        };
        TermSets {
            whole: fund(0),
            train,
            test,
            shape,
        }
    }

    fn shape_p(&self, e: &Effects) -> f64 {
        if self.shape.is_empty() {
            1.0
        } else {
            score(&self.shape, e).2
        }
    }
}

/// The outcome among the fitted candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Decision {
    None,
    Named(usize),
    Unexplained,
}

/// Fits one parameter from `start` and scores it as a candidate.
fn candidate(
    name: &str,
    param: Param,
    start: &Effects,
    ts: &TermSets,
    chi2_0: f64,
    ln_n: f64,
) -> (Candidate, model::FitResult) {
    let r = fit(&ts.whole, &[param], start);
    let held = fit(&ts.train, &[param], start);
    let key = param.key().to_string();
    let value = match param {
        Param::Lag => r.effects.lag_s,
        Param::Highpass => r.effects.highpass_hz,
        Param::Mass => r.effects.mass_kg,
        Param::Air => r.effects.air_damping_n_s_m,
        Param::Gain => r.effects.gain,
        Param::Beta => r.effects.tangential_restitution.unwrap_or(f64::NAN),
    };
    let c = Candidate {
        name: name.to_string(),
        params: BTreeMap::from([(key.clone(), value)]),
        stderr: BTreeMap::from([(key, r.stderr[0])]),
        heldout_error: rms_error_n(&ts.test, &held.effects),
        delta_bic: r.chi2 + ln_n - chi2_0,
        chi2: r.chi2,
        p_value: r.p_value,
        shape_p_value: ts.shape_p(&r.effects),
        at_bound: r.at_bound,
    };
    (c, r)
}

/// `particle-friction`: the beads' tangential restitution beta, fitted to
/// the fundamentals on ensembles simulated at a few betas. A probe midway
/// between the declared beta and sticking (beta = 0) gives a first estimate;
/// an ensemble at each new estimate refines it (at most two), so that the
/// final value lies near a simulated beta and the interpolant's error is
/// small against the fit's standard error.
fn fit_friction(
    exp: &Experiment,
    keys: &[DriveKey],
    setup: &ObsSetup,
    grid: &mut Vec<(f64, Vec<Ensemble>)>,
    opts: &ShakerDiagnoseOptions,
    chi2_0: f64,
    ln_n: f64,
) -> Result<(Candidate, model::FitResult)> {
    let beta0 = grid[0].0;
    let simulate_at = |beta: f64| -> Result<Vec<Ensemble>> {
        let mut e = exp.clone();
        e.restitution.tangential = beta;
        simulate_ensembles(
            &e,
            keys,
            opts.ensemble,
            opts.seed,
            opts.harmonics,
            opts.progress,
        )
    };
    let probe = 0.5 * (beta0 + FRICTION_BETA_MAX);
    grid.push((probe, simulate_at(probe)?));
    let mut start = probe;
    for _ in 0..2 {
        let obs = build_obs(setup, grid);
        let ts = TermSets::new(&obs);
        start = global_start(&ts, grid, start);
        let s = Effects {
            tangential_restitution: Some(start),
            ..Effects::default()
        };
        let r = fit(&ts.whole, &[Param::Beta], &s);
        let beta = r.effects.tangential_restitution.unwrap_or(start);
        let nearest = grid
            .iter()
            .map(|g| (g.0 - beta).abs())
            .fold(f64::INFINITY, f64::min);
        // Hopeless (friction cannot explain the data) or close enough.
        if r.p_value < 1e-12 || nearest <= r.stderr[0].max(0.05) {
            break;
        }
        let at = (100.0 * beta).round() / 100.0;
        grid.push((at, simulate_at(at)?));
        start = beta;
    }
    let obs = build_obs(setup, grid);
    let ts = TermSets::new(&obs);
    let s = Effects {
        tangential_restitution: Some(global_start(&ts, grid, start)),
        ..Effects::default()
    };
    Ok(candidate(
        "particle-friction",
        Param::Beta,
        &s,
        &ts,
        chi2_0,
        ln_n,
    ))
}

/// The start of the beta fit: the lowest chi^2 of the fundamentals on a
/// 0.01 scan of the simulated range (and `last`, the previous estimate).
/// The bead force need not be monotonic in beta (sack2013-vertical, 200
/// beads: the in-phase part of b_1 has a minimum near beta = -0.6), so a
/// Gauss-Newton fit from the last estimate can stay in a local minimum of
/// the interpolant beside the grid point it was refined at, with the
/// global one elsewhere in the simulated range.
fn global_start(ts: &TermSets, grid: &[(f64, Vec<Ensemble>)], last: f64) -> f64 {
    let lo = grid.iter().map(|g| g.0).fold(f64::INFINITY, f64::min);
    let hi = grid.iter().map(|g| g.0).fold(f64::NEG_INFINITY, f64::max);
    let chi2 = |beta: f64| {
        let e = Effects {
            tangential_restitution: Some(beta),
            ..Effects::default()
        };
        score(&ts.whole, &e).0
    };
    let steps = ((hi - lo) / 0.01).ceil().max(1.0) as usize;
    (0..=steps)
        .map(|i| lo + (hi - lo) * i as f64 / steps as f64)
        .chain(std::iter::once(last))
        .map(|b| (b, chi2(b)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(b, _)| b)
        .unwrap_or(last)
}

/// Which extra recording separates the ambiguous explanations.
fn resolve_hint(cause: &str, others: &[String], have_empty: bool) -> Option<String> {
    if others.is_empty() {
        return None;
    }
    let mut set: Vec<&str> = others.iter().map(String::as_str).collect();
    set.push(cause);
    let has = |n: &str| set.contains(&n);
    let mut hints = Vec::new();
    if !have_empty && has("enclosure-mass") && has("force-gain") {
        hints.push(
            "a recording of the empty enclosure at the same drive (--empty DIR): a mass adds the same M a with and without beads, a gain scales the whole force",
        );
    }
    if has("air-damping") && has("accelerometer-highpass") {
        hints.push(
            "a reference with another mass between the sensors (--empty DIR: the empty enclosure, or with --empty-kind locked a locked granulate at Gamma < 1, whose whole bead mass N m moves with the enclosure): air damping stays c, a high-pass's M w_c changes with M; it separates them only where the difference in mass is a sizeable part of M",
        );
    }
    if has("sensor-lag") && set.len() > 1 {
        hints.push(
            "a recording at another drive frequency (--batch DIR): a lag's apparent damping grows as w^2, a high-pass's and air's do not",
        );
    }
    if hints.is_empty() {
        hints.push("recordings at other drive frequencies and amplitudes (--batch DIR)");
    }
    Some(hints.join("; "))
}

fn prepare(
    r: &Recording,
    empty: bool,
    locked: bool,
    exp: &Experiment,
    k_max: usize,
) -> Result<Prepared> {
    let d = exp
        .drive
        .as_ref()
        .ok_or_else(|| Error::param("drive", "the experiment has no [drive] section"))?;
    let fname = r.force.name("force");
    let hint = r.drive_hint_hz.unwrap_or(d.freq_hz);
    let s = &exp.sensors;
    let base_opts = PowerOptions {
        // The search is free unless meta.toml names the drive, so that a
        // recording of another experiment is caught below with a clear message.
        drive_hint_hz: r.drive_hint_hz,
        particle_mass_kg: (!empty || locked)
            .then_some(exp.particles.mass_kg * exp.particles.n as f64),
        enclosure_mass_kg: d.enclosure_mass_kg,
        lag_s: s.accel.lag_s - s.force.lag_s,
        accel_highpass_hz: s.accel.highpass_hz,
        // Every period weighted alike: the mean over the same whole periods
        // a collision-loss truth or an energy balance uses (the taper's
        // weighted mean differs from it by ~1 % on a dozen granular periods).
        window: crate::power::Window::Periods,
        ..PowerOptions::default()
    };
    let force_gain_decl = s.force.gain;
    let accel_gain_decl = s.accel.gain;
    let air_decl = d.air_damping_n_s_m;
    let scaled = |sig: &Signal, g: f64| {
        let mut c = sig.clone();
        if g != 1.0 {
            c.values.iter_mut().for_each(|v| *v /= g);
        }
        c
    };
    let (fs, as_) = (
        scaled(&r.force, force_gain_decl),
        scaled(&r.accel, accel_gain_decl),
    );
    let mut uncorrected = estimate_power(&fs, &as_, &base_opts)?;
    uncorrected.power_w -= air_decl * uncorrected.velocity_amplitude_m_s.powi(2) / 2.0;
    let drive_hz = uncorrected.drive_hz;
    if (drive_hz - hint).abs() > 0.1 * hint {
        return Err(Error::file(
            &fname,
            format!(
                "the drive is at {drive_hz:.4} Hz but the experiment (or meta.toml) says {hint} Hz: expected the experiment file of this recording"
            ),
        ));
    }
    let dt = r.accel.dt_s;
    let n = r.accel.values.len();
    let m = uncorrected.cycles_used;
    let mut spans = vec![Span {
        start: 0,
        periods: m,
    }];
    if m >= 4 {
        let h = m / 2;
        spans.push(Span {
            start: 0,
            periods: h,
        });
        spans.push(Span {
            start: ((h as f64 / drive_hz) / dt).round() as usize,
            periods: h,
        });
    }
    let w = 2.0 * PI * drive_hz;
    let declared = Effects {
        lag_s: base_opts.lag_s,
        highpass_hz: base_opts.accel_highpass_hz.unwrap_or(0.0),
        ..Effects::default()
    };
    let mut fc = Vec::new();
    let mut ac = Vec::new();
    for &span in &spans {
        let mut f = channel_coeffs(&fs.values, dt, drive_hz, span, k_max);
        let mut a = channel_coeffs(&as_.values, dt, drive_hz, span, k_max);
        for k in 0..k_max {
            a.at[k] = model::true_accel(a.at[k], k + 1, w, &declared);
            if air_decl != 0.0 {
                f.at[k] -= a.at[k] * air_decl / C::new(0.0, (k + 1) as f64 * w);
            }
        }
        fc.push(f);
        ac.push(a);
    }
    let amplitude_m = 2.0 * ac[0].at[0].norm() / (w * w);
    if let Some(x) = r.amplitude_hint_m.or(Some(d.amplitude_m)) {
        if (amplitude_m - x).abs() > 0.25 * x {
            return Err(Error::file(
                &fname,
                format!(
                    "the drive amplitude is {:.4} mm but the experiment (or meta.toml) says {:.4} mm: expected the experiment file of this recording",
                    1e3 * amplitude_m,
                    1e3 * x
                ),
            ));
        }
    }
    Ok(Prepared {
        name: r.name.clone(),
        empty,
        quiet: false,
        drive_hz,
        amplitude_m,
        gamma: amplitude_m * w * w / exp_gravity(exp),
        cycles: m,
        dt_s: dt,
        samples: n,
        spans,
        f: fc,
        a: ac,
        base_opts,
        uncorrected,
        truth: r.truth_power_w,
        force_gain_decl,
        accel_gain_decl,
        air_decl,
    })
}

/// The internal empty reference of a full recording: its force fundamental
/// over the bead-free samples of every span ([`quiet::quiet_fundamental`]),
/// with the declared corrections the full recording has; `None` when a span
/// has too few quiet samples. Also the quiet share of the whole window.
fn quiet_prepared(p: &Prepared, r: &Recording) -> Option<(Prepared, f64)> {
    if p.empty {
        return None;
    }
    let fs: Vec<f64> = r
        .force
        .values
        .iter()
        .map(|v| v / p.force_gain_decl)
        .collect();
    let w = 2.0 * PI * p.drive_hz;
    let mut f = Vec::with_capacity(p.spans.len());
    let mut a = Vec::with_capacity(p.spans.len());
    let mut frac = 0.0;
    for (s, &span) in p.spans.iter().enumerate() {
        let q = quiet::quiet_fundamental(&fs, p.dt_s, p.drive_hz, span)?;
        if s == 0 {
            frac = q.fraction;
        }
        let a1 = p.a[s].at[0];
        let mut f1 = q.f;
        if p.air_decl != 0.0 {
            f1 -= a1 * p.air_decl / C::new(0.0, w);
        }
        f.push(harmonics::ChannelCoeffs {
            at: vec![f1],
            noise_var: vec![q.noise_f],
        });
        a.push(harmonics::ChannelCoeffs {
            at: vec![a1],
            noise_var: vec![p.a[s].noise_var[0]],
        });
    }
    let mut q = p.clone();
    q.name = format!("{} (bead-free samples)", p.name);
    q.empty = true;
    q.quiet = true;
    q.f = f;
    q.a = a;
    Some((q, frac))
}

fn exp_gravity(exp: &Experiment) -> f64 {
    let g = exp.gravity_m_s2;
    let n = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    if n > 0.0 {
        n
    } else {
        crate::power::STANDARD_GRAVITY_M_S2
    }
}

/// `power` with the declared and fitted corrections, less the air's share.
fn corrected_power(p: &Prepared, r: &Recording, e: &Effects) -> Result<f64> {
    let mut o = p.base_opts.clone();
    o.enclosure_mass_kg = (o.enclosure_mass_kg + e.mass_kg).max(0.0);
    o.lag_s += e.lag_s;
    if e.highpass_hz > 0.0 {
        o.accel_highpass_hz = Some(o.accel_highpass_hz.unwrap_or(0.0) + e.highpass_hz);
    }
    let mut f = r.force.clone();
    let g = p.force_gain_decl * e.gain;
    f.values.iter_mut().for_each(|v| *v /= g);
    let mut a = r.accel.clone();
    if p.accel_gain_decl != 1.0 {
        a.values.iter_mut().for_each(|v| *v /= p.accel_gain_decl);
    }
    let rep = estimate_power(&f, &a, &o)?;
    let c = p.air_decl + e.air_damping_n_s_m;
    Ok(rep.power_w - c * rep.velocity_amplitude_m_s.powi(2) / 2.0)
}
