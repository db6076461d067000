//! Spectral building blocks of the estimator: the taper, the tapered DTFT at
//! arbitrary equally spaced frequencies (a segmented chirp-z transform), the
//! coarse averaged spectrum used to find the drive, and the Newton refinement
//! of the drive frequency.
//!
//! Normalisation: [`packed_sums`] returns raw sums Z(nu) = sum_n w_n z_n
//! e^{-j 2 pi nu n dt} (n counted from the first sample); dividing by
//! sum_n w_n gives the two-sided Fourier coefficient of a periodic signal.

use rayon::prelude::*;
use rustfft::num_complex::Complex64 as C;
use rustfft::FftPlanner;
use std::f64::consts::PI;

/// The taper sin^(2p)(pi u) on u in [0, 1].
///
/// Its spectrum over a window of M whole drive periods vanishes at every
/// whole-period offset of more than p bins, so for M > p the drive harmonics
/// (M bins apart) stay exactly orthogonal while DC, drift and stray tones leak
/// with side lobes falling as 1/m^(2p+1).
#[inline]
pub fn taper(u: f64, p: u32) -> f64 {
    let s = (PI * u).sin();
    let s2 = s * s;
    match p {
        1 => s2,
        _ => s2 * s2,
    }
}

/// exp(-j 2 pi cycles), with the whole cycles removed first for precision.
#[inline]
fn cis_neg(cycles: f64) -> C {
    let c = cycles - cycles.round();
    let (s, co) = (2.0 * PI * c).sin_cos();
    C::new(co, -s)
}

/// The weights of the analysis window over [0, t_w] (t_w = M drive periods).
///
/// Both shapes keep the harmonics of a periodic signal exactly orthogonal: the
/// T-periodic sum of the weights is constant.
#[derive(Debug, Clone, Copy)]
pub struct Weights {
    dt_s: f64,
    t_w_s: f64,
    /// `Some(p)`: the taper sin^(2p)(pi t / t_w); `None`: uniform (trapezoid rule
    /// with a fractional last interval).
    taper_p: Option<u32>,
    n_last: usize,
    theta: f64,
}

impl Weights {
    /// The sin^(2p) taper.
    pub fn taper(dt_s: f64, t_w_s: f64, p: u32) -> Self {
        Weights { dt_s, t_w_s, taper_p: Some(p), n_last: 0, theta: 0.0 }
    }

    /// Uniform weights: the trapezoid rule on [0, t_w], the last partial
    /// interval by linear interpolation (t_w = (n_last + theta) dt).
    pub fn uniform(dt_s: f64, t_w_s: f64) -> Self {
        let x = t_w_s / dt_s;
        let n_last = (x + 1e-9).floor() as usize;
        let theta = (x - n_last as f64).max(0.0);
        Weights { dt_s, t_w_s, taper_p: None, n_last, theta }
    }

    /// Number of samples with a nonzero weight.
    pub fn len(&self) -> usize {
        match self.taper_p {
            Some(_) => (self.t_w_s / self.dt_s + 1e-9).floor() as usize + 1,
            None if self.theta > 0.0 => self.n_last + 2,
            None => self.n_last + 1,
        }
    }

    /// Always false: a window holds at least one sample.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Weight of sample n.
    #[inline]
    pub fn at(&self, n: usize) -> f64 {
        match self.taper_p {
            Some(p) => taper(n as f64 * self.dt_s / self.t_w_s, p),
            None => {
                let th = self.theta;
                if n == 0 {
                    0.5
                } else if n < self.n_last {
                    1.0
                } else if n == self.n_last {
                    0.5 + th - 0.5 * th * th
                } else if n == self.n_last + 1 {
                    0.5 * th * th
                } else {
                    0.0
                }
            }
        }
    }
}

/// Weighted sums of the packed signal z_n = w_n (x_n + j y_n), n < n_used,
/// at the frequencies i step_hz + offset for i = -k_max..=k_max and each
/// offset in `offsets_hz`.
///
/// Result: one vector of 2 k_max + 1 sums per offset, index i + k_max.
/// Cost O(n log L) per offset through a chirp-z transform over segments of
/// a fixed length L, in a fixed number of groups summed in order (so the
/// result does not depend on the number of threads).
#[allow(clippy::too_many_arguments)]
pub fn packed_sums(
    x: &[f64],
    y: &[f64],
    n_used: usize,
    dt_s: f64,
    weights: &Weights,
    step_hz: f64,
    k_max: usize,
    offsets_hz: &[f64],
) -> Vec<Vec<C>> {
    let m_out = 2 * k_max + 1;
    let mut l = (4 * m_out).next_power_of_two().max(1 << 14);
    if n_used + m_out - 1 < l {
        l = (n_used + m_out - 1).next_power_of_two();
    }
    let s_len = l - m_out + 1;
    let mut planner = FftPlanner::<f64>::new();
    let fwd = planner.plan_fft_forward(l);
    let inv = planner.plan_fft_inverse(l);
    // Per-offset chirps: pre-multiplier, filter spectrum, post-multiplier.
    struct Chirp {
        nu0: f64,
        pre: Vec<C>,
        vfft: Vec<C>,
        post: Vec<C>,
    }
    let sd = step_hz * dt_s;
    let chirps: Vec<Chirp> = offsets_hz
        .iter()
        .map(|&off| {
            let nu0 = -(k_max as f64) * step_hz + off;
            let pre: Vec<C> = (0..s_len)
                .map(|m| {
                    let m = m as f64;
                    cis_neg(dt_s * nu0 * m + 0.5 * sd * m * m)
                })
                .collect();
            let mut v = vec![C::new(0.0, 0.0); l];
            for d in 0..m_out {
                let d2 = (d as f64) * (d as f64);
                v[d] = cis_neg(-0.5 * sd * d2);
            }
            for d in 1..s_len {
                let d2 = (d as f64) * (d as f64);
                v[l - d] = cis_neg(-0.5 * sd * d2);
            }
            fwd.process(&mut v);
            let scale = 1.0 / l as f64;
            for c in v.iter_mut() {
                *c *= scale;
            }
            let post: Vec<C> = (0..m_out)
                .map(|i| {
                    let i = i as f64;
                    cis_neg(0.5 * sd * i * i)
                })
                .collect();
            Chirp { nu0, pre, vfft: v, post }
        })
        .collect();
    let n_seg = n_used.div_ceil(s_len);
    let n_groups = n_seg.clamp(1, 16);
    let per_group = n_seg.div_ceil(n_groups);
    let partials: Vec<Vec<Vec<C>>> = (0..n_groups)
        .into_par_iter()
        .map(|g| {
            let mut acc = vec![vec![C::new(0.0, 0.0); m_out]; chirps.len()];
            let mut z = vec![C::new(0.0, 0.0); s_len];
            let mut buf = vec![C::new(0.0, 0.0); l];
            let mut scratch = vec![C::new(0.0, 0.0); fwd.get_inplace_scratch_len().max(inv.get_inplace_scratch_len())];
            for seg in g * per_group..((g + 1) * per_group).min(n_seg) {
                let n0 = seg * s_len;
                let n1 = (n0 + s_len).min(n_used);
                for (m, zm) in z.iter_mut().enumerate() {
                    let n = n0 + m;
                    *zm = if n < n1 {
                        let w = weights.at(n);
                        C::new(w * x[n], w * y[n])
                    } else {
                        C::new(0.0, 0.0)
                    };
                }
                for (ch, out) in chirps.iter().zip(acc.iter_mut()) {
                    for (b, (zm, pm)) in buf.iter_mut().zip(z.iter().zip(&ch.pre)) {
                        *b = zm * pm;
                    }
                    for b in buf[s_len..].iter_mut() {
                        *b = C::new(0.0, 0.0);
                    }
                    fwd.process_with_scratch(&mut buf, &mut scratch);
                    for (b, v) in buf.iter_mut().zip(&ch.vfft) {
                        *b *= v;
                    }
                    inv.process_with_scratch(&mut buf, &mut scratch);
                    // Segment start phase exp(-j 2 pi nu_i n0 dt), nu_i = nu0 + i step.
                    let c0 = dt_s * n0 as f64;
                    let rot = cis_neg(step_hz * c0);
                    let mut ph = C::new(1.0, 0.0);
                    for (i, o) in out.iter_mut().enumerate() {
                        if i % 64 == 0 {
                            ph = cis_neg((ch.nu0 + i as f64 * step_hz) * c0);
                        }
                        *o += ph * ch.post[i] * buf[i];
                        ph *= rot;
                    }
                }
            }
            acc
        })
        .collect();
    let mut total = vec![vec![C::new(0.0, 0.0); m_out]; chirps.len()];
    for part in partials {
        for (t, p) in total.iter_mut().zip(part) {
            for (a, b) in t.iter_mut().zip(p) {
                *a += b;
            }
        }
    }
    total
}

/// Sum of the weights over n < n_used.
pub fn weight_sum(n_used: usize, weights: &Weights) -> f64 {
    (0..n_used).map(|n| weights.at(n)).sum()
}

/// Tapered sums S0, S1, S2 = sum_n n^q w_n y_n e^{-j 2 pi f n dt} (q = 0, 1, 2)
/// over the first `len` samples, with w the sin^4 taper over those samples.
fn moment_sums(y: &[f64], len: usize, dt_s: f64, freq_hz: f64) -> [C; 3] {
    let span = (len - 1) as f64;
    let mut s = [C::new(0.0, 0.0); 3];
    const BLOCK: usize = 512;
    let rot = cis_neg(freq_hz * dt_s);
    let wrot = cis_neg(-0.5 / span); // exp(+j pi / span)
    let mut n0 = 0;
    while n0 < len {
        let n1 = (n0 + BLOCK).min(len);
        let mut ph = cis_neg(freq_hz * dt_s * n0 as f64);
        let mut wp = cis_neg(-0.5 * n0 as f64 / span);
        let mut b = [C::new(0.0, 0.0); 3];
        for (k, &v) in y[n0..n1].iter().enumerate() {
            let sw = wp.im;
            let w = sw * sw * sw * sw;
            let t = ph * (w * v);
            let nk = k as f64;
            b[0] += t;
            b[1] += t * nk;
            b[2] += t * (nk * nk);
            ph *= rot;
            wp *= wrot;
        }
        // Shift the local moments (about n0) to global ones.
        let a = n0 as f64;
        s[0] += b[0];
        s[1] += b[1] + b[0] * a;
        s[2] += b[2] + b[1] * (2.0 * a) + b[0] * (a * a);
        n0 = n1;
    }
    s
}

/// Refines `freq_hz` to the maximum of the sin^4-tapered periodogram of `y`
/// over the first `len` samples, by safeguarded Newton steps.
pub fn refine_peak(y: &[f64], len: usize, dt_s: f64, freq_hz: f64) -> f64 {
    let bin = 1.0 / (len as f64 * dt_s);
    let mut f = freq_hz;
    for _ in 0..40 {
        let [s0, s1, s2] = moment_sums(y, len, dt_s, f);
        let k = 2.0 * PI * dt_s;
        let d1 = C::new(0.0, -k) * s1;
        let d2 = s2 * (-k * k);
        let g1 = 2.0 * (s0.conj() * d1).re;
        let g2 = 2.0 * (d1.norm_sqr() + (s0.conj() * d2).re);
        let step = if g2 < 0.0 {
            (-g1 / g2).clamp(-0.5 * bin, 0.5 * bin)
        } else {
            0.25 * bin * g1.signum()
        };
        f += step;
        if step.abs() < 1e-9 * bin {
            break;
        }
    }
    f
}

/// Averaged Hann-windowed power spectrum of `y` (each segment detrended) over
/// segments of `seg` samples: bins 0..=seg/2, bin width 1 / (seg dt).
pub fn averaged_spectrum(y: &[f64], seg: usize) -> Vec<f64> {
    let mut planner = FftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(seg);
    let mut acc = vec![0.0; seg / 2 + 1];
    let mut buf = vec![C::new(0.0, 0.0); seg];
    let n_seg = (y.len() / seg).max(1);
    for s in 0..n_seg {
        let part = &y[s * seg..(s * seg + seg).min(y.len())];
        let (a, b) = linear_fit(part);
        let span = (seg - 1).max(1) as f64;
        for (n, c) in buf.iter_mut().enumerate() {
            *c = match part.get(n) {
                Some(&v) => {
                    let w = taper(n as f64 / span, 1);
                    C::new(w * (v - a - b * n as f64), 0.0)
                }
                None => C::new(0.0, 0.0),
            };
        }
        fft.process(&mut buf);
        for (k, a) in acc.iter_mut().enumerate() {
            *a += buf[k].norm_sqr();
        }
    }
    acc
}

/// Least-squares line a + b n through the samples.
pub fn linear_fit(y: &[f64]) -> (f64, f64) {
    let n = y.len() as f64;
    if y.len() < 2 {
        return (y.first().copied().unwrap_or(0.0), 0.0);
    }
    let mean_n = (n - 1.0) / 2.0;
    let mean_y = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, &v) in y.iter().enumerate() {
        let dx = i as f64 - mean_n;
        sxy += dx * (v - mean_y);
        sxx += dx * dx;
    }
    let b = sxy / sxx;
    (mean_y - b * mean_n, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The oracle: a direct sum at each frequency.
    fn direct(x: &[f64], y: &[f64], n_used: usize, dt: f64, t_w: f64, p: u32, nu: f64) -> C {
        let mut s = C::new(0.0, 0.0);
        for n in 0..n_used {
            let w = taper(n as f64 * dt / t_w, p);
            let ph = -2.0 * PI * nu * n as f64 * dt;
            s += C::new(w * x[n], w * y[n]) * C::new(ph.cos(), ph.sin());
        }
        s
    }

    #[test]
    fn chirp_z_matches_direct_sums_on_seeded_noise() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for &(n, k_max) in &[(700usize, 5usize), (20011, 40), (3, 1)] {
            let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let y: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let dt = 1.3e-4;
            let t_w = (n as f64 - 1.5) * dt;
            let step = 7.77;
            let offs = [0.0, 3.0 / t_w, -4.0 / t_w];
            let got = packed_sums(&x, &y, n, dt, &Weights::taper(dt, t_w, 2), step, k_max, &offs);
            for (o, off) in offs.iter().enumerate() {
                for i in 0..2 * k_max + 1 {
                    let nu = (i as f64 - k_max as f64) * step + off;
                    let want = direct(&x, &y, n, dt, t_w, 2, nu);
                    let err = (got[o][i] - want).norm();
                    assert!(err < 1e-9 * (n as f64).sqrt(), "n={n} i={i}: {} vs {want}", got[o][i]);
                }
            }
        }
    }

    #[test]
    fn refine_peak_finds_a_tone_to_a_tiny_fraction_of_a_bin() {
        let dt = 1e-3;
        let f = 12.3456789;
        let y: Vec<f64> = (0..5000).map(|n| 3.0 + (2.0 * PI * f * n as f64 * dt + 0.3).sin()).collect();
        let got = refine_peak(&y, y.len(), dt, 12.3);
        assert!((got - f).abs() < 1e-7, "{got}");
    }
}
