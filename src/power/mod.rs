//! Dissipated power from a force and an acceleration record (PHYSICS.md
//! section 2; seed 001 Eq. 8, seed 002 Eqs. 18-20).
//!
//! # Physics
//!
//! The enclosure is shaken at the drive frequency f_d. In steady state the mean
//! power the shaker delivers, P = `<f v>`, is what the damper dissipates. With
//! F_k and V_k the complex one-sided amplitudes of force and velocity at the
//! k-th drive harmonic (V_k = A_k / (j w_k), no time integration),
//!
//! ```text
//! P = sum_k |F_k| |V_k| cos(phi_F_k - phi_V_k) / 2,      E = P / f_d,
//! Gamma = X w^2 / g,   E_max = 4 m_p X^2 w^2,   eps = E / E_max,
//! ```
//!
//! with X = |A_1| / w^2 the displacement amplitude of the fundamental.
//!
//! # Method ([`estimate_power`])
//!
//! 1. The drive frequency comes from the accelerometer: the peak of an
//!    averaged Hann spectrum, interpolated on log magnitudes, then refined by
//!    Newton steps to the maximum of the sin^4-tapered periodogram of the
//!    whole record (the least-squares frequency of a tone), successively over
//!    longer spans. `drive_hz` overrides it.
//! 2. The analysis window spans exactly M = floor(cycles) drive periods, in
//!    general a non-integer number of samples. The taper sin^4(pi t / T_w)
//!    over it (sin^2 when M = 2) has a spectrum that vanishes at every whole
//!    period offset beyond 2 bins, so the Fourier coefficients of a periodic
//!    signal come out exactly, whatever the fractional sample, while DC, drift
//!    and stray tones leak only through side lobes falling as 1/m^5. The
//!    coefficients are evaluated exactly at k f_d (not at FFT bin centres) by
//!    a chirp-z transform, for every harmonic below Nyquist.
//!    With `window: Periods` the weights are uniform instead (trapezoid rule
//!    with a fractional last interval): every period counts alike, as in a
//!    simulator's truth window, at the price of drift and stray-tone leakage.
//!    For a fluctuating (granular) record the taper gives a sin^4-weighted
//!    mean of the power over the record; the simulator round trip shows the
//!    difference (tests/power_sim.rs).
//! 3. Corrections act per harmonic: the accelerometer's delay (`lag_s`) as a
//!    phase e^{j w lag}, its first-order high-pass by dividing by
//!    H(jw) = jw tau / (1 + jw tau), and the enclosure's inertia by
//!    F_k -= M_enc A_k.
//! 4. `all_bins` gives instead the papers' plain formula: the DFT of
//!    round(M T_d / dt) samples, summed over every bin.
//!
//! # Uncertainty (`power_std_w`)
//!
//! The same tapered estimator, evaluated at 3..6 whole-period bins to either
//! side of each harmonic, sees none of the periodic signal (the taper's
//! spectrum is zero there) but all of the noise; the median of |c|^2 / ln 2
//! over those bins, pooled over the 5 nearest harmonics, estimates the noise
//! variance sigma^2 of a coefficient. With two-sided coefficients F, V and
//! P_k = 2 Re(F conj V), to first order plus the product term,
//! Var P_k = 2 (|V|^2 sigma_F^2 + |F|^2 sigma_V^2 + sigma_F^2 sigma_V^2),
//! sigma_V = sigma_A / w_k, summed over harmonics (independent when M >= 5).
//! It needs M >= 6 (there are no noise bins otherwise) and assumes noise
//! uncorrelated between the channels; the tests check it against a seeded
//! ensemble.
//!
//! # Example
//!
//! ```
//! use gdamp::power::{estimate_power, PowerOptions, Signal};
//! let (dt, f, c) = (1e-4, 20.0, 3.0);
//! let w = 2.0 * std::f64::consts::PI * f;
//! let v = |t: f64| 0.01 * (w * t).cos(); // velocity, m/s
//! let force = Signal::new(0.0, dt, (0..12345).map(|n| c * v(n as f64 * dt)).collect());
//! let accel = Signal::new(0.0, dt, (0..12345).map(|n| -0.01 * w * (w * n as f64 * dt).sin()).collect());
//! let r = estimate_power(&force, &accel, &PowerOptions::default()).unwrap();
//! assert!((r.power_w - c * 0.01f64.powi(2) / 2.0).abs() < 1e-9);
//! ```

mod batch;
mod estimate;
mod input;
mod plot;
mod shaker;
pub mod spectrum;

pub use batch::{analyse_batch, BatchOptions, BatchReport, BatchRow};
pub use estimate::estimate_power;
pub use input::{read_recording, Columns};

pub use plot::plot_power;
pub use shaker::measure_shaker_record;

use std::path::PathBuf;

/// Standard gravity, m/s^2, the default for Gamma = X w^2 / g.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

/// A uniformly sampled channel: value n was taken at t0_s + n dt_s.
#[derive(Debug, Clone)]
pub struct Signal {
    /// Time of the first sample, s.
    pub t0_s: f64,
    /// Sample interval, s.
    pub dt_s: f64,
    /// The samples, in the channel's unit (N or m/s^2).
    pub values: Vec<f64>,
    /// The file the channel came from, for error messages.
    pub source: Option<PathBuf>,
}

impl Signal {
    /// A signal not tied to a file.
    pub fn new(t0_s: f64, dt_s: f64, values: Vec<f64>) -> Self {
        Signal {
            t0_s,
            dt_s,
            values,
            source: None,
        }
    }

    /// The name used in messages: the file, or `what`.
    pub(crate) fn name(&self, what: &str) -> PathBuf {
        self.source.clone().unwrap_or_else(|| PathBuf::from(what))
    }
}

/// How the analysis window weights the M whole drive periods it spans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Window {
    /// sin^4(pi t / T_w): exact for periodic signals, rejects drift (leak
    /// ~1/m^5) and stray tones; for fluctuating signals a weighted mean with
    /// about 1.9 times the variance of a uniform one.
    #[default]
    Taper,
    /// Every period weighted alike (trapezoid rule, fractional end): the
    /// plain time mean of f v over whole periods, exact for periodic signals
    /// and DC, but drift leaks as ~0.3 drift/M and stray tones as sinc side lobes.
    Periods,
}

/// Options of [`estimate_power`]. Every field has a neutral default.
#[derive(Debug, Clone, PartialEq)]
pub struct PowerOptions {
    /// Drive frequency, Hz; `None` to find it from the accelerometer.
    pub drive_hz: Option<f64>,
    /// A nominal drive frequency, Hz: the search looks within +-25 % of it.
    pub drive_hint_hz: Option<f64>,
    /// Use the papers' plain all-bins formula for `power_w`.
    pub all_bins: bool,
    /// Weighting of the periods in the harmonic estimate.
    pub window: Window,
    /// Use at most this many harmonics (default: all below Nyquist).
    pub max_harmonics: Option<usize>,
    /// Mass of the particles, kg, for the efficiency.
    pub particle_mass_kg: Option<f64>,
    /// Mass between force transducer and accelerometer to subtract (M_enc a), kg.
    pub enclosure_mass_kg: f64,
    /// Delay of the accelerometer channel behind the force channel, s.
    pub lag_s: f64,
    /// Cut-off of the accelerometer's first-order high-pass to undo, Hz.
    pub accel_highpass_hz: Option<f64>,
    /// Gravity for Gamma, m/s^2.
    pub gravity_m_s2: f64,
}

impl Default for PowerOptions {
    fn default() -> Self {
        PowerOptions {
            drive_hz: None,
            drive_hint_hz: None,
            all_bins: false,
            window: Window::Taper,
            max_harmonics: None,
            particle_mass_kg: None,
            enclosure_mass_kg: 0.0,
            lag_s: 0.0,
            accel_highpass_hz: None,
            gravity_m_s2: STANDARD_GRAVITY_M_S2,
        }
    }
}

/// One drive harmonic of the breakdown (amplitudes one-sided, after corrections).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Harmonic {
    /// Harmonic number (1 = the drive).
    pub k: usize,
    /// k f_d, Hz.
    pub freq_hz: f64,
    /// |F_k|, N.
    pub force_amplitude_n: f64,
    /// |A_k|, m/s^2.
    pub accel_amplitude_m_s2: f64,
    /// |V_k| = |A_k| / w_k, m/s.
    pub velocity_amplitude_m_s: f64,
    /// phi_F - phi_V, degrees in (-180, 180].
    pub phase_deg: f64,
    /// Phase of the force, cosine reference at the window's start, degrees.
    pub force_phase_deg: f64,
    /// Phase of the acceleration, cosine reference at the window's start, degrees.
    pub accel_phase_deg: f64,
    /// |F_k| |V_k| cos(phi_F - phi_V) / 2, W.
    pub power_w: f64,
    /// Standard deviation of `power_w` from the noise, W (null without noise bins).
    pub power_std_w: Option<f64>,
}

/// What [`estimate_power`] found.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PowerReport {
    /// Drive frequency, Hz.
    pub drive_hz: f64,
    /// `"detected"` or `"given"`.
    pub drive_source: String,
    /// Whole drive periods analysed.
    pub cycles_used: usize,
    /// Samples inside the analysis window.
    pub samples_used: usize,
    /// Sample rate, Hz.
    pub sample_hz: f64,
    /// `"harmonics"` or `"all_bins"`: how `power_w` was summed.
    pub method: String,
    /// The window of the harmonic estimate.
    pub window: Window,
    /// Mean dissipated power, W.
    pub power_w: f64,
    /// Energy dissipated per drive cycle, J.
    pub energy_per_cycle_j: f64,
    /// Displacement amplitude X of the fundamental, m.
    pub displacement_amplitude_m: f64,
    /// Velocity amplitude X w of the fundamental, m/s.
    pub velocity_amplitude_m_s: f64,
    /// Gamma = X w^2 / g.
    pub gamma: f64,
    /// Standard deviation of the harmonic-sum power from the noise, W.
    pub power_std_w: Option<f64>,
    /// Samples the all-bins formula used (a whole number of periods, at most
    /// 5 % fewer than `cycles_used`, chosen for a 7-smooth FFT length).
    pub all_bins_samples: Option<usize>,
    /// The harmonic-sum power, W (equal to `power_w` unless `method` is all_bins).
    pub power_harmonics_w: f64,
    /// E_max = 4 m_p X^2 w^2, J (with a particle mass).
    pub e_max_j: Option<f64>,
    /// eps = E / E_max (with a particle mass).
    pub efficiency: Option<f64>,
    /// Per-harmonic breakdown.
    pub harmonics: Vec<Harmonic>,
}
