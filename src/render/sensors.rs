//! What a force transducer and an accelerometer make of a clean signal.
//!
//! The forward sensor models the shaker experiments suffer from (seed 001,
//! PHYSICS.md section 2): white noise, quantisation by an ADC of a given number
//! of bits, a delay of one channel against the other (loose threads, separate
//! conditioning), the first-order high-pass of an IEPE accelerometer's AC
//! coupling, and a stray tone such as the shaker's cooling fan.
//!
//! `gdamp power` undoes the lag (`--lag-s`) and the high-pass
//! (`--accel-highpass-hz`) per drive harmonic; the tests check that these
//! corrections invert the models here. All functions work in place on samples
//! taken every `dt_s` seconds starting at t = 0.
//!
//! Conventions:
//! * the high-pass is H(jw) = jw tau / (1 + jw tau) with tau = 1 / (2 pi f_c),
//!   discretised exactly for an input that is linear between samples, started
//!   from rest (the first output equals the first input);
//! * a delay of `lag_s` > 0 makes the output at t equal the input at t - lag_s
//!   (band-limited interpolation; before the first sample the first value is held).
//!
//! ```
//! use gdamp::render::sensors::{apply_sensor, SensorOptions};
//! let dt = 1e-4;
//! let mut a: Vec<f64> = (0..1000).map(|n| (2.0 * std::f64::consts::PI * 20.0 * n as f64 * dt).sin()).collect();
//! let opts = SensorOptions { noise_std: 1e-3, quantisation_bits: Some(16), full_scale: 2.0, ..Default::default() };
//! apply_sensor(&mut a, dt, &opts, 7).unwrap();
//! ```

use crate::error::{Error, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;

/// A sinusoidal tone added to a channel (e.g. the shaker's cooling fan).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StrayTone {
    /// Frequency of the tone, Hz.
    pub freq_hz: f64,
    /// Amplitude, in the channel's unit (N or m/s^2).
    pub amplitude: f64,
    /// Phase at t = 0, radians.
    pub phase_rad: f64,
}

/// The imperfections of one sensor channel, applied in this order: high-pass,
/// delay, stray tone, noise, quantisation (the order a real chain has them:
/// the sensor's coupling, the cable and conditioning, pick-up, amplifier noise,
/// the ADC).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SensorOptions {
    /// Standard deviation of white Gaussian noise, channel units (0: none).
    pub noise_std: f64,
    /// ADC resolution in bits; `None` for no quantisation.
    pub quantisation_bits: Option<u32>,
    /// Full-scale range of the ADC, channel units: codes span -full_scale..+full_scale.
    pub full_scale: f64,
    /// Delay of this channel, s (positive: the channel is late).
    pub lag_s: f64,
    /// Cut-off of a first-order high-pass (IEPE coupling), Hz; `None` for DC coupling.
    pub highpass_hz: Option<f64>,
    /// An additive tone.
    pub stray_tone: Option<StrayTone>,
}

impl Default for SensorOptions {
    fn default() -> Self {
        SensorOptions {
            noise_std: 0.0,
            quantisation_bits: None,
            full_scale: 1.0,
            lag_s: 0.0,
            highpass_hz: None,
            stray_tone: None,
        }
    }
}

/// Applies the whole sensor chain of `opts` to `values` (sampled every `dt_s`),
/// with noise drawn from a ChaCha8 generator seeded with `seed`.
pub fn apply_sensor(values: &mut [f64], dt_s: f64, opts: &SensorOptions, seed: u64) -> Result<()> {
    if !(dt_s > 0.0 && dt_s.is_finite()) {
        return Err(Error::param("dt_s", format!("expected a positive sample interval, got {dt_s}")));
    }
    if let Some(fc) = opts.highpass_hz {
        highpass_first_order(values, dt_s, fc)?;
    }
    if opts.lag_s != 0.0 {
        delay(values, dt_s, opts.lag_s)?;
    }
    if let Some(tone) = opts.stray_tone {
        add_tone(values, dt_s, &tone);
    }
    if opts.noise_std > 0.0 {
        add_noise(values, opts.noise_std, seed)?;
    }
    if let Some(bits) = opts.quantisation_bits {
        quantise(values, bits, opts.full_scale)?;
    }
    Ok(())
}

/// Adds white Gaussian noise of standard deviation `std` (seeded, deterministic).
pub fn add_noise(values: &mut [f64], std: f64, seed: u64) -> Result<()> {
    let normal = Normal::new(0.0, std)
        .map_err(|e| Error::param("noise_std", format!("expected a finite value >= 0: {e}")))?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for v in values.iter_mut() {
        *v += normal.sample(&mut rng);
    }
    Ok(())
}

/// Rounds every value to the nearest code of a `bits`-bit ADC spanning
/// -`full_scale`..+`full_scale` (step 2 full_scale / 2^bits), clipping outside.
pub fn quantise(values: &mut [f64], bits: u32, full_scale: f64) -> Result<()> {
    if !(1..=52).contains(&bits) {
        return Err(Error::param("quantisation_bits", format!("expected 1..=52 bits, got {bits}")));
    }
    if !(full_scale > 0.0 && full_scale.is_finite()) {
        return Err(Error::param("full_scale", format!("expected a positive range, got {full_scale}")));
    }
    let step = 2.0 * full_scale / (1u64 << bits) as f64;
    let (lo, hi) = (-full_scale, full_scale - step);
    for v in values.iter_mut() {
        *v = ((*v / step).round() * step).clamp(lo, hi);
    }
    Ok(())
}

/// Adds `tone` to samples taken at t = n dt_s.
pub fn add_tone(values: &mut [f64], dt_s: f64, tone: &StrayTone) {
    let w = 2.0 * PI * tone.freq_hz;
    for (n, v) in values.iter_mut().enumerate() {
        *v += tone.amplitude * (w * n as f64 * dt_s + tone.phase_rad).sin();
    }
}

/// The complex response H(jw) = jw tau / (1 + jw tau) of a first-order
/// high-pass with cut-off `cutoff_hz`, at frequency `freq_hz`, as (re, im).
pub fn highpass_response(freq_hz: f64, cutoff_hz: f64) -> (f64, f64) {
    let x = freq_hz / cutoff_hz; // w tau
    let d = 1.0 + x * x;
    (x * x / d, x / d)
}

/// First-order high-pass with cut-off `cutoff_hz`, in place.
///
/// Exact for an input that is linear between samples: the low-pass state z
/// (tau z' + z = x) is advanced in closed form and the output is x - z. The
/// filter starts from rest, so its start-up transient decays with tau.
pub fn highpass_first_order(values: &mut [f64], dt_s: f64, cutoff_hz: f64) -> Result<()> {
    if !(cutoff_hz > 0.0 && cutoff_hz.is_finite()) {
        return Err(Error::param("highpass_hz", format!("expected a positive cut-off, got {cutoff_hz}")));
    }
    let Some(&first) = values.first() else { return Ok(()) };
    let tau = 1.0 / (2.0 * PI * cutoff_hz);
    let alpha = (-dt_s / tau).exp();
    let mut z = 0.0;
    let mut x_prev = first;
    values[0] = first; // z = 0 at rest
    for v in values.iter_mut().skip(1) {
        let x = *v;
        let r = (x - x_prev) / dt_s;
        z = x - tau * r + (z - x_prev + tau * r) * alpha;
        *v = x - z;
        x_prev = x;
    }
    Ok(())
}

/// Half-width (in samples) of the windowed-sinc interpolator used by [`delay`].
const SINC_HALF: i64 = 32;

/// Delays the channel by `lag_s` (output at t = input at t - lag_s), in place.
///
/// Whole samples shift exactly; the fractional part uses a Blackman-windowed
/// sinc of 64 taps, accurate to about 1e-5 for content below a quarter of the
/// sample rate. Values before the first sample are held at the first value,
/// after the last at the last.
pub fn delay(values: &mut [f64], dt_s: f64, lag_s: f64) -> Result<()> {
    if !lag_s.is_finite() {
        return Err(Error::param("lag_s", format!("expected a finite delay, got {lag_s}")));
    }
    let n = values.len() as i64;
    if n == 0 || lag_s == 0.0 {
        return Ok(());
    }
    let shift = lag_s / dt_s;
    let whole = shift.floor();
    let frac = shift - whole; // in [0, 1)
    let whole = whole as i64;
    let src = values.to_vec();
    let at = |i: i64| src[i.clamp(0, n - 1) as usize];
    // y[i] = x(j - frac) with j = i - whole: sample j - m lies (m - frac) from the target.
    let kernel: Vec<(i64, f64)> = (-SINC_HALF + 1..=SINC_HALF)
        .map(|m| {
            let x = m as f64 - frac; // sample j - m sits at distance (m - frac) from j - frac
            let s = if x.abs() < 1e-15 { 1.0 } else { (PI * x).sin() / (PI * x) };
            let u = (x + SINC_HALF as f64) / (2.0 * SINC_HALF as f64); // 0..1 across the window
            let w = 0.42 - 0.5 * (2.0 * PI * u).cos() + 0.08 * (4.0 * PI * u).cos();
            (m, s * w)
        })
        .collect();
    let norm: f64 = kernel.iter().map(|k| k.1).sum();
    for (i, v) in values.iter_mut().enumerate() {
        let j = i as i64 - whole;
        if frac == 0.0 {
            *v = at(j);
            continue;
        }
        let mut acc = 0.0;
        for &(m, h) in &kernel {
            acc += at(j - m) * h;
        }
        *v = acc / norm;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantise_rounds_to_codes_and_clips() {
        let mut v = vec![0.0, 0.26, -0.26, 5.0, -5.0];
        quantise(&mut v, 3, 1.0).unwrap(); // step 0.25
        assert_eq!(v, vec![0.0, 0.25, -0.25, 0.75, -1.0]);
        assert!(quantise(&mut v, 0, 1.0).is_err());
    }

    #[test]
    fn delay_of_a_sine_matches_analytic_shift() {
        let dt = 1e-3;
        let f = 13.0;
        let lag = 2.37e-3;
        let mut v: Vec<f64> = (0..2000).map(|n| (2.0 * PI * f * n as f64 * dt).sin()).collect();
        delay(&mut v, dt, lag).unwrap();
        for n in 100..1900 {
            let want = (2.0 * PI * f * (n as f64 * dt - lag)).sin();
            assert!((v[n] - want).abs() < 1e-5, "n={n}: {} vs {want}", v[n]);
        }
    }

    #[test]
    fn highpass_matches_steady_state_response() {
        let dt = 1e-4;
        let (f, fc) = (20.0, 3.0);
        let mut v: Vec<f64> = (0..40000).map(|n| (2.0 * PI * f * n as f64 * dt).cos()).collect();
        highpass_first_order(&mut v, dt, fc).unwrap();
        let (re, im) = highpass_response(f, fc);
        let (g, ph) = ((re * re + im * im).sqrt(), im.atan2(re));
        for n in 30000..40000 {
            let want = g * (2.0 * PI * f * n as f64 * dt + ph).cos();
            assert!((v[n] - want).abs() < 3e-6, "n={n}: {} vs {want}", v[n]);
        }
    }

    #[test]
    fn noise_is_seeded() {
        let mut a = vec![0.0; 100];
        let mut b = vec![0.0; 100];
        add_noise(&mut a, 1.0, 3).unwrap();
        add_noise(&mut b, 1.0, 3).unwrap();
        assert_eq!(a, b);
        let var = a.iter().map(|x| x * x).sum::<f64>() / 100.0;
        assert!(var > 0.5 && var < 1.6, "{var}");
    }
}
