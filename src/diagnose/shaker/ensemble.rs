//! The model's prediction: an ensemble of simulations of the declared
//! experiment driven at a recording's measured frequency and amplitude, with
//! a clean sensor chain and no enclosure mass, so that the recorded force is
//! the beads' force alone.

use super::harmonics::{channel_coeffs, Span};
use super::stats::Cov2;
use crate::config::{Experiment, SensorsConfig};
use crate::error::{Error, Result};
use rayon::prelude::*;
use rustfft::num_complex::Complex64 as C;

/// The drive and record shape an ensemble must reproduce.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveKey {
    /// Drive frequency, Hz.
    pub drive_hz: f64,
    /// Displacement amplitude, m.
    pub amplitude_m: f64,
    /// Samples of the record.
    pub samples: usize,
    /// Sample interval, s.
    pub dt_s: f64,
    /// Spans analysed (same as the measured record's).
    pub spans: Vec<Span>,
}

impl DriveKey {
    /// Whether `other` can share this key's ensemble (relative 1e-4 on the
    /// drive, same record shape).
    pub fn matches(&self, other: &DriveKey) -> bool {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-4 * a.abs().max(b.abs());
        close(self.drive_hz, other.drive_hz)
            && close(self.amplitude_m, other.amplitude_m)
            && self.samples == other.samples
            && close(self.dt_s, other.dt_s)
            && self.spans == other.spans
    }
}

/// Ensemble statistics of the bead force at each harmonic over one span.
#[derive(Debug, Clone)]
pub struct SpanStats {
    /// Mean of b_k conj(u)^k, N.
    pub mean: Vec<C>,
    /// Covariance of its (re, im) over the members, N^2.
    pub cov: Vec<Cov2>,
    /// Mean noise-bin variance of the members' bead force near each harmonic, N^2.
    pub noise: Vec<f64>,
}

/// What an ensemble gives.
#[derive(Debug, Clone)]
pub struct Ensemble {
    /// Members simulated.
    pub members: usize,
    /// Per span of the key.
    pub spans: Vec<SpanStats>,
    /// Collision-loss power of each member over its recorded whole periods, W.
    pub member_power_w: Vec<f64>,
    /// Mean Hann periodogram of the members' bead force (bins of the record).
    pub periodogram: Vec<f64>,
}

/// One member's coefficients: per span, the normalised bead-force coefficients.
struct Member {
    norm: Vec<Vec<C>>,
    noise: Vec<Vec<f64>>,
    power_w: f64,
    periodogram: Vec<f64>,
}

/// Simulates every key's ensemble (`members` runs each, seeds `seed`,
/// `seed + 1`, ...), in parallel over all runs.
pub fn simulate_ensembles(
    exp: &Experiment,
    keys: &[DriveKey],
    members: usize,
    seed: u64,
    k_max: usize,
    progress: bool,
) -> Result<Vec<Ensemble>> {
    let jobs: Vec<(usize, usize)> = (0..keys.len())
        .flat_map(|g| (0..members).map(move |m| (g, m)))
        .collect();
    let bar = if progress {
        crate::progress::bar(jobs.len() as u64, "simulating ensemble")
    } else {
        indicatif::ProgressBar::hidden()
    };
    let out: Vec<Result<Member>> = jobs
        .par_iter()
        .map(|&(g, m)| {
            let r = simulate_member(exp, &keys[g], seed.wrapping_add(m as u64), k_max);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let mut members_by_key: Vec<Vec<Member>> = (0..keys.len()).map(|_| Vec::new()).collect();
    for ((g, _), r) in jobs.iter().zip(out) {
        members_by_key[*g].push(r?);
    }
    Ok(members_by_key
        .into_iter()
        .zip(keys)
        .map(|(ms, key)| summarise(&ms, key, k_max))
        .collect())
}

fn simulate_member(exp: &Experiment, key: &DriveKey, seed: u64, k_max: usize) -> Result<Member> {
    let mut e = exp.clone();
    let d = e
        .drive
        .as_mut()
        .ok_or_else(|| Error::param("drive", "the experiment has no [drive] section"))?;
    d.freq_hz = key.drive_hz;
    d.amplitude_m = key.amplitude_m;
    d.enclosure_mass_kg = 0.0;
    d.air_damping_n_s_m = 0.0;
    let period = 1.0 / key.drive_hz;
    let t_start = (d.transient_s / period - 1e-9).ceil() * period;
    e.sensors = SensorsConfig::default();
    e.run.sample_hz = 1.0 / key.dt_s;
    e.run.duration_s = t_start + (key.samples as f64 - 0.5) * key.dt_s;
    e.run.seed = seed;
    let run = crate::sim::simulate(&e, &crate::sim::SimOptions::default())?;
    let rec = run
        .shaker
        .ok_or_else(|| Error::invalid("the simulator returned no shaker record"))?;
    let power_w = rec.truth.as_ref().map(|t| t.power_w).unwrap_or(f64::NAN);
    let mut norm = Vec::new();
    let mut noise = Vec::new();
    for &span in &key.spans {
        let b = channel_coeffs(&rec.force_n, key.dt_s, key.drive_hz, span, k_max);
        let a = channel_coeffs(&rec.accel_m_s2, key.dt_s, key.drive_hz, span, 1);
        let u = a.at[0] / a.at[0].norm();
        norm.push(
            b.at.iter()
                .enumerate()
                .map(|(i, &c)| c * u.conj().powu(i as u32 + 1))
                .collect(),
        );
        noise.push(b.noise_var);
    }
    Ok(Member {
        norm,
        noise,
        power_w,
        periodogram: super::tones::periodogram(&rec.force_n),
    })
}

fn summarise(ms: &[Member], key: &DriveKey, k_max: usize) -> Ensemble {
    let n = ms.len() as f64;
    let spans = (0..key.spans.len())
        .map(|s| {
            let mut mean = Vec::with_capacity(k_max);
            let mut cov = Vec::with_capacity(k_max);
            let mut noise = Vec::with_capacity(k_max);
            for k in 0..k_max {
                let pts: Vec<(f64, f64)> = ms
                    .iter()
                    .map(|m| (m.norm[s][k].re, m.norm[s][k].im))
                    .collect();
                let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
                let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
                mean.push(C::new(mx, my));
                cov.push(Cov2::sample(&pts));
                noise.push(ms.iter().map(|m| m.noise[s][k]).sum::<f64>() / n);
            }
            SpanStats { mean, cov, noise }
        })
        .collect();
    let len = ms.first().map(|m| m.periodogram.len()).unwrap_or(0);
    let periodogram = (0..len)
        .map(|i| ms.iter().map(|m| m.periodogram[i]).sum::<f64>() / n)
        .collect();
    Ensemble {
        members: ms.len(),
        spans,
        member_power_w: ms.iter().map(|m| m.power_w).collect(),
        periodogram,
    }
}
