//! Stray tones: coherent lines that are not drive harmonics and that the
//! simulated bead force does not have either (the cooling fan, mains pick-up).
//!
//! A bin of the Hann periodogram of the whole record is a line when it is a
//! local maximum at least [`super::ShakerDiagnoseOptions::tone_threshold`]
//! times the local median of the spectrum (50 by default: Gaussian noise
//! exceeds its median by that factor with probability 2^-50), it lies more
//! than 4 bins from every drive harmonic, and the ensemble's mean bead-force
//! periodogram there is below 10 % of it. The frequency is refined to the
//! maximum of the sin^4-tapered periodogram; the amplitude is the tapered
//! coefficient there, its noise from the bins 3..6 record-bins away or, if
//! larger, the ensemble's mean bead force at the line's frequency.

use super::harmonics::{tapered_coeffs, Span};
use rustfft::num_complex::Complex64 as C;
use std::f64::consts::PI;

/// A line found in one channel.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Tone {
    /// `force` or `accel`.
    pub channel: String,
    /// The recording.
    pub recording: String,
    /// Frequency, Hz.
    pub freq_hz: f64,
    /// Standard error of the frequency (the noise measured through the
    /// derivative's taper beside the line: [`freq_stderr_hz`]), Hz.
    pub freq_stderr_hz: f64,
    /// Amplitude (one-sided), channel units.
    pub amplitude: f64,
    /// Standard error of the amplitude (the noise beside the line, or the
    /// simulated bead force at it if larger), channel units.
    pub amplitude_stderr: f64,
    /// Peak over the local median of the periodogram.
    pub peak_over_floor: f64,
}

/// Standard error of the frequency of a tone of amplitude `amp` at `f` in
/// `x`, as the maximum of the sin^4-tapered periodogram finds it.
///
/// At the peak, Re(S0* S1) = 0 with S0 = sum w x e^{-j w t} and S1 = sum w
/// (t - T/2) x e^{-j w t}; to first order the frequency error is
/// dw = Re(e^{-j phi} N1) / ((amp / 2) W2), N1 the noise's S1 and W2 =
/// sum w (t - T/2)^2. So var(f) = E|N1|^2 / 2 / ((amp / 2) W2 2 pi)^2, and
/// E|N1|^2 is measured at 3..6 record bins either side through the same
/// t-weighted taper (the mean over those more than 1.5 bins from a drive
/// harmonic, whose line would dominate them): this counts the noise's
/// colour and the leakage of nearby lines and of the bead force's
/// broadband part into the derivative, which a white-noise Cramer-Rao
/// bound (sqrt(24) sigma / (2 pi A T sqrt(N)), too small on granular
/// records by up to ~5) does not.
pub fn freq_stderr_hz(x: &[f64], dt_s: f64, f: f64, amp: f64, drive_hz: f64) -> f64 {
    let n = x.len();
    if n < 16 {
        return f64::NAN;
    }
    let t_w = n as f64 * dt_s;
    let rec_hz = 1.0 / t_w;
    let mut freqs = Vec::new();
    let off_harmonic = |nu: f64| {
        let k = (nu / drive_hz).round();
        k < 1.0 || (nu - k * drive_hz).abs() > 1.5 * rec_hz
    };
    for j in 3..=6 {
        for nu in [f + j as f64 * rec_hz, f - j as f64 * rec_hz] {
            if off_harmonic(nu) {
                freqs.push(nu);
            }
        }
    }
    if freqs.is_empty() {
        freqs.push(f + 4.5 * rec_hz);
    }
    let w: Vec<f64> = (0..n)
        .map(|i| {
            let s = (PI * i as f64 / n as f64).sin();
            let s2 = s * s;
            s2 * s2
        })
        .collect();
    let mid = 0.5 * t_w;
    let w2: f64 = w
        .iter()
        .enumerate()
        .map(|(i, wi)| wi * (i as f64 * dt_s - mid).powi(2))
        .sum();
    let m: Vec<f64> = freqs
        .iter()
        .map(|&nu| {
            let step = -2.0 * PI * nu * dt_s;
            let mut acc = C::new(0.0, 0.0);
            for (i, (&xi, &wi)) in x.iter().zip(&w).enumerate() {
                let ph = step * i as f64;
                acc += C::new(ph.cos(), ph.sin()) * (xi * wi * (i as f64 * dt_s - mid));
            }
            acc.norm_sqr()
        })
        .collect();
    let e_n1 = m.iter().sum::<f64>() / m.len() as f64;
    (0.5 * e_n1).sqrt() / (0.5 * amp.max(1e-300) * w2 * 2.0 * PI)
}

/// |FFT(hann x)|^2 over bins 0..=n/2.
pub fn periodogram(x: &[f64]) -> Vec<f64> {
    let n = x.len();
    if n < 4 {
        return Vec::new();
    }
    let mut z: Vec<C> = x
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let w = 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos();
            C::new(v * w, 0.0)
        })
        .collect();
    let mut planner = rustfft::FftPlanner::<f64>::new();
    planner.plan_fft_forward(n).process(&mut z);
    z[..=n / 2].iter().map(|c| c.norm_sqr()).collect()
}

/// Finds the stray tones of one channel `x` (sampled every `dt_s`) of a
/// record driven at `drive_hz`; `model` is the ensemble's mean periodogram
/// of the same length (or empty).
pub fn find_tones(
    x: &[f64],
    dt_s: f64,
    drive_hz: f64,
    model: &[f64],
    threshold: f64,
    channel: &str,
    recording: &str,
) -> Vec<Tone> {
    let n = x.len();
    let p = periodogram(x);
    if p.len() < 16 {
        return Vec::new();
    }
    let bin_hz = 1.0 / (n as f64 * dt_s);
    let near_harmonic = |i: usize| {
        let f = i as f64 * bin_hz;
        let k = (f / drive_hz).round();
        (k >= 1.0 && (f - k * drive_hz).abs() <= 4.0 * bin_hz) || i <= 4
    };
    // Local floor: median over blocks of 256 bins, harmonics left out.
    const BLOCK: usize = 256;
    let nb = p.len().div_ceil(BLOCK);
    let block_floor: Vec<f64> = (0..nb)
        .map(|b| {
            let lo = (b * BLOCK).saturating_sub(BLOCK / 2);
            let hi = ((b + 1) * BLOCK + BLOCK / 2).min(p.len());
            let mut v: Vec<f64> = (lo..hi)
                .filter(|&i| !near_harmonic(i))
                .map(|i| p[i])
                .collect();
            super::harmonics::median(&mut v)
        })
        .collect();
    let mut tones = Vec::new();
    for i in 5..p.len() - 1 {
        if near_harmonic(i) || p[i] < p[i - 1] || p[i] < p[i + 1] {
            continue;
        }
        let floor = block_floor[i / BLOCK].max(f64::MIN_POSITIVE);
        if p[i] < threshold * floor {
            continue;
        }
        if !model.is_empty() {
            let m = (i.saturating_sub(2)..=(i + 2).min(model.len() - 1))
                .map(|j| model[j])
                .fold(0.0, f64::max);
            if m > 0.1 * p[i] {
                continue;
            }
        }
        // A stronger neighbour within 4 bins owns this peak.
        let lo = i.saturating_sub(4);
        let hi = (i + 4).min(p.len() - 1);
        if (lo..=hi).any(|j| j != i && p[j] > p[i]) {
            continue;
        }
        let f0 = i as f64 * bin_hz;
        let f = crate::power::spectrum::refine_peak(x, n, dt_s, f0);
        let f = if (f - f0).abs() <= bin_hz { f } else { f0 };
        // The whole record as one "period" of a fictitious drive.
        let span = Span {
            start: 0,
            periods: 1,
        };
        let rec_hz = 1.0 / (n as f64 * dt_s);
        let mut freqs = vec![f];
        for j in 3..=6 {
            freqs.push(f + j as f64 * rec_hz);
            freqs.push(f - j as f64 * rec_hz);
        }
        let c = tapered_coeffs(x, dt_s, rec_hz, span, &freqs);
        let amp = 2.0 * c[0].norm();
        let mut nv: Vec<f64> = c[1..].iter().map(|z| z.norm_sqr()).collect();
        let var_beside = super::harmonics::median(&mut nv) / std::f64::consts::LN_2;
        // The beads' own force at the line's frequency, as the ensemble's
        // mean periodogram has it there: E|c|^2 = P sum w^2 / (sum h^2
        // (sum w)^2) = (35/128) / (3/8)^3 P / n^2 for the sin^4 taper w and
        // the Hann h (a line gives 4 P / n^2, less). It can exceed the
        // median beside the line: a bouncing bed under gravity has lumps
        // of bead force between the drive harmonics (a weak period
        // doubling at odd multiples of half the drive, sack2013-vertical),
        // which the bins 3..6 away miss.
        let j = ((f / bin_hz).round() as usize).min(model.len().saturating_sub(1));
        let var_model = model
            .get(j)
            .map(|&m| 35.0 / 128.0 / (0.375f64).powi(3) * m / (n as f64).powi(2))
            .unwrap_or(0.0);
        let var = var_beside.max(var_model);
        tones.push(Tone {
            channel: channel.to_string(),
            recording: recording.to_string(),
            freq_hz: f,
            freq_stderr_hz: freq_stderr_hz(x, dt_s, f, amp, drive_hz),
            amplitude: amp,
            amplitude_stderr: (2.0 * var).sqrt(),
            peak_over_floor: p[i] / floor,
        });
    }
    tones
}
