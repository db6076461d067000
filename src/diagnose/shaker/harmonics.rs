//! Complex Fourier coefficients of a record at chosen frequencies, with the
//! sin^4 taper over whole drive periods that `power` uses, and their noise
//! variance from the whole-period bins 3..6 either side of each harmonic
//! (where the taper's spectrum is zero, so the periodic signal is absent).

use rustfft::num_complex::Complex64 as C;
use std::f64::consts::PI;

/// Whole-period offsets of the noise bins on each side of a harmonic.
pub const NOISE_OFFSETS: [usize; 4] = [3, 4, 5, 6];

/// A span of a record: `periods` whole drive periods starting at sample `start`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    /// First sample.
    pub start: usize,
    /// Whole drive periods covered.
    pub periods: usize,
}

/// Coefficients of one channel over one span.
#[derive(Debug, Clone)]
pub struct ChannelCoeffs {
    /// Two-sided coefficient at k f_d for k = 1..=K (index k - 1): a tone
    /// a cos(w t + phi) gives a/2 e^{j phi}, time measured from the span's start.
    pub at: Vec<C>,
    /// E|c|^2 of the noise near each harmonic (0 when the span is too short
    /// for noise bins).
    pub noise_var: Vec<f64>,
}

/// The tapered coefficient sum_n w_n x_n e^{-j 2 pi nu t_n} / sum_n w_n over
/// `span` for each frequency in `freqs` (the slow, obvious reference: one
/// pass per frequency with an exactly resynchronised phasor).
pub fn tapered_coeffs(x: &[f64], dt_s: f64, drive_hz: f64, span: Span, freqs: &[f64]) -> Vec<C> {
    let t_w = span.periods as f64 / drive_hz;
    let n = ((t_w / dt_s).ceil() as usize).min(x.len().saturating_sub(span.start));
    let w: Vec<f64> = (0..n)
        .map(|i| {
            let s = (PI * i as f64 * dt_s / t_w).sin();
            let s2 = s * s;
            s2 * s2
        })
        .collect();
    let norm: f64 = w.iter().sum();
    let xs = &x[span.start..span.start + n];
    freqs
        .iter()
        .map(|&nu| {
            let step = -2.0 * PI * nu * dt_s;
            let rot = C::new(step.cos(), step.sin());
            let mut acc = C::new(0.0, 0.0);
            let mut z = C::new(1.0, 0.0);
            for (i, (&xi, &wi)) in xs.iter().zip(&w).enumerate() {
                if i % 1024 == 0 {
                    let ph = step * i as f64;
                    z = C::new(ph.cos(), ph.sin());
                }
                acc += z * (xi * wi);
                z *= rot;
            }
            acc / norm
        })
        .collect()
}

/// Coefficients of `x` at the first `k_max` drive harmonics over `span`,
/// with the noise variance near each (the median of |c|^2 over the noise
/// bins of harmonics k-1..k+1, divided by ln 2: the mean of an exponential).
pub fn channel_coeffs(
    x: &[f64],
    dt_s: f64,
    drive_hz: f64,
    span: Span,
    k_max: usize,
) -> ChannelCoeffs {
    let bin = drive_hz / span.periods as f64;
    let offsets: Vec<usize> = if span.periods >= 9 {
        NOISE_OFFSETS.to_vec()
    } else {
        Vec::new()
    };
    let mut freqs = Vec::with_capacity(k_max * (1 + 2 * offsets.len()));
    for k in 1..=k_max {
        let f0 = k as f64 * drive_hz;
        freqs.push(f0);
        for &j in &offsets {
            freqs.push(f0 + j as f64 * bin);
            freqs.push(f0 - j as f64 * bin);
        }
    }
    let all = tapered_coeffs(x, dt_s, drive_hz, span, &freqs);
    let per = 1 + 2 * offsets.len();
    let at: Vec<C> = (0..k_max).map(|i| all[i * per]).collect();
    let noise_var = if offsets.is_empty() {
        vec![0.0; k_max]
    } else {
        (0..k_max)
            .map(|i| {
                let lo = i.saturating_sub(1);
                let hi = (i + 1).min(k_max - 1);
                let mut v: Vec<f64> = (lo..=hi)
                    .flat_map(|h| all[h * per + 1..(h + 1) * per].iter().map(|c| c.norm_sqr()))
                    .collect();
                median(&mut v) / std::f64::consts::LN_2
            })
            .collect()
    };
    ChannelCoeffs { at, noise_var }
}

/// Median (NaN-free input).
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficients_of_a_trigonometric_polynomial_are_exact() {
        // Non-integer samples per period: the taper still gives the exact
        // coefficients of each harmonic, and noise bins see nothing.
        let (dt, fd) = (1.0 / 997.0, 7.3);
        let x: Vec<f64> = (0..5000)
            .map(|n| {
                let t = n as f64 * dt;
                0.3 + 2.0 * (2.0 * PI * fd * t + 0.4).cos()
                    + 0.5 * (2.0 * PI * 3.0 * fd * t - 1.1).cos()
            })
            .collect();
        let span = Span {
            start: 0,
            periods: 30,
        };
        let c = channel_coeffs(&x, dt, fd, span, 4);
        let want = [
            C::from_polar(1.0, 0.4),
            C::new(0.0, 0.0),
            C::from_polar(0.25, -1.1),
            C::new(0.0, 0.0),
        ];
        for (got, want) in c.at.iter().zip(want) {
            assert!((got - want).norm() < 1e-4, "{got} vs {want}");
        }
        assert!(c.noise_var.iter().all(|&v| v < 1e-8), "{:?}", c.noise_var);
    }
}
