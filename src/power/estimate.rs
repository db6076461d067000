//! The estimator proper: drive frequency, harmonic coefficients, corrections,
//! power and its uncertainty. See the module docs of [`crate::power`].

use super::spectrum::{averaged_spectrum, packed_sums, refine_peak, weight_sum, Weights};
use super::{Harmonic, PowerOptions, PowerReport, Signal, Window};
use crate::error::{Error, Result};
use rustfft::num_complex::Complex64 as C;
use std::f64::consts::PI;

/// Largest segment of the coarse drive search, samples.
const COARSE_SEG: usize = 1 << 20;
/// Noise bins used on each side of a harmonic: whole-period offsets 3..=6.
const NOISE_OFFSETS: std::ops::RangeInclusive<usize> = 3..=6;

/// Estimates the dissipated power from a force and an acceleration record
/// sampled on the same time base.
///
/// Errors ([`Error::File`] naming the file): different time bases, a silent
/// accelerometer or one without a clear drive tone, a record shorter than two
/// drive periods; [`Error::Param`] for bad options.
pub fn estimate_power(force: &Signal, accel: &Signal, opts: &PowerOptions) -> Result<PowerReport> {
    check_options(opts)?;
    let accel_name = accel.name("acceleration");
    check_time_bases(force, accel)?;
    let n = accel.values.len();
    let dt = accel.dt_s;
    if n < 8 {
        return Err(Error::file(&accel_name, format!("only {n} samples: expected at least 8")));
    }
    let fs = 1.0 / dt;
    let a = &accel.values;
    let f = &force.values;

    let (lo, hi) = a.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
    if hi - lo <= 1e-12 * hi.abs().max(lo.abs()) || hi == lo {
        return Err(Error::file(
            &accel_name,
            format!("silent accelerometer: every sample is {lo} m/s^2, expected a driven signal"),
        ));
    }

    let (drive_hz, drive_source) = match opts.drive_hz {
        Some(fd) => (fd, "given"),
        None => (detect_drive(a, dt, opts.drive_hint_hz, &accel_name)?, "detected"),
    };
    if drive_hz >= 0.5 * fs {
        return Err(Error::param(
            "drive-hz",
            format!("drive frequency {drive_hz} Hz is not below Nyquist ({} Hz)", 0.5 * fs),
        ));
    }
    // n samples cover n dt: the taper is zero at the window's end, so a
    // window of exactly n dt needs no sample at its end point.
    // (Uniform weights need the sample at the window's end: span (n - 1) dt.)
    let span_s = match opts.window {
        Window::Taper => n as f64 * dt,
        Window::Periods => (n - 1) as f64 * dt,
    };
    // Slack of 1e-6 periods so that a record of exactly M periods counts as M
    // even when the detected frequency is a hair low (the taper is ~0 there).
    let cycles = span_s * drive_hz + 1e-6;
    if cycles < 2.0 {
        return Err(Error::file(
            &accel_name,
            format!(
                "record too short: {span_s:.6} s is {cycles:.3} periods of the {drive_hz:.6} Hz drive, expected at least 2"
            ),
        ));
    }
    let m = cycles.floor() as usize;
    let t_w = m as f64 / drive_hz;
    let weights = match opts.window {
        Window::Taper => Weights::taper(dt, t_w, if m >= 3 { 2 } else { 1 }),
        Window::Periods => Weights::uniform(dt, t_w),
    };
    let n_used = weights.len().min(n);
    let bin_hz = 1.0 / t_w;
    let mut k_max = ((0.5 * fs - 7.0 * bin_hz) / drive_hz).floor().max(1.0) as usize;
    if let Some(h) = opts.max_harmonics {
        k_max = k_max.min(h.max(1));
    }
    // Whole-period bins where the window's spectrum is zero: beyond 2 bins of
    // a harmonic for the taper, any nonzero offset for uniform weights.
    let noise_js: Vec<usize> = match opts.window {
        Window::Taper if m >= 6 => NOISE_OFFSETS.filter(|&j| j + 3 <= m).collect(),
        Window::Periods if m >= 2 => (1..=4).filter(|&j| j < m).collect(),
        _ => Vec::new(),
    };
    let mut offsets = vec![0.0];
    for &j in &noise_js {
        offsets.push(j as f64 * bin_hz);
        offsets.push(-(j as f64) * bin_hz);
    }
    let sums = packed_sums(f, a, n_used, dt, &weights, drive_hz, k_max, &offsets);
    let norm = weight_sum(n_used, &weights);
    // Two-sided coefficients of force and acceleration at i f_d + off, from the
    // packed sums at +nu and -nu (the grid of the opposite offset).
    let coeffs = |o_pos: usize, o_neg: usize, k: usize| -> (C, C) {
        let zp = sums[o_pos][k_max + k];
        let zn = sums[o_neg][k_max - k].conj();
        ((zp + zn) / (2.0 * norm), (zp - zn) / (C::new(0.0, 2.0) * norm))
    };
    let correct = |fk: C, ak: C, nu: f64| -> (C, C) {
        let mut ak = ak;
        if opts.lag_s != 0.0 {
            let ph = 2.0 * PI * nu * opts.lag_s;
            ak *= C::new(ph.cos(), ph.sin());
        }
        if let Some(fc) = opts.accel_highpass_hz {
            let (re, im) = crate::render::sensors::highpass_response(nu.abs(), fc);
            ak /= C::new(re, im);
        }
        (fk - ak * opts.enclosure_mass_kg, ak)
    };

    let mut fa = Vec::with_capacity(k_max);
    for k in 1..=k_max {
        let nu = k as f64 * drive_hz;
        let (fk, ak) = coeffs(0, 0, k);
        fa.push(correct(fk, ak, nu));
    }
    // Noise variance of the coefficients near each harmonic (None without noise bins).
    let noise: Vec<Option<(f64, f64)>> = if noise_js.is_empty() {
        vec![None; k_max]
    } else {
        let per_k: Vec<(Vec<f64>, Vec<f64>)> = (1..=k_max)
            .map(|k| {
                let mut nf = Vec::new();
                let mut na = Vec::new();
                for (ji, &j) in noise_js.iter().enumerate() {
                    let (op, on) = (1 + 2 * ji, 2 + 2 * ji);
                    for (o_pos, o_neg, sign) in [(op, on, 1.0), (on, op, -1.0)] {
                        let nu = k as f64 * drive_hz + sign * j as f64 * bin_hz;
                        let (fk, ak) = coeffs(o_pos, o_neg, k);
                        let (fk, ak) = correct(fk, ak, nu);
                        nf.push(fk.norm_sqr());
                        na.push(ak.norm_sqr());
                    }
                }
                (nf, na)
            })
            .collect();
        (0..k_max)
            .map(|i| {
                let lo = i.saturating_sub(2);
                let hi = (i + 2).min(k_max - 1);
                let mut nf: Vec<f64> = per_k[lo..=hi].iter().flat_map(|x| x.0.iter().copied()).collect();
                let mut na: Vec<f64> = per_k[lo..=hi].iter().flat_map(|x| x.1.iter().copied()).collect();
                Some((median(&mut nf) / std::f64::consts::LN_2, median(&mut na) / std::f64::consts::LN_2))
            })
            .collect()
    };

    let mut harmonics = Vec::with_capacity(k_max);
    let mut p_sum = 0.0;
    let mut var_sum = 0.0;
    for (i, &(fk, ak)) in fa.iter().enumerate() {
        let k = i + 1;
        let w = 2.0 * PI * k as f64 * drive_hz;
        let vk = ak / C::new(0.0, w);
        let pk = 2.0 * (fk * vk.conj()).re;
        p_sum += pk;
        let std_k = noise[i].map(|(sf2, sa2)| {
            let sv2 = sa2 / (w * w);
            let var = 2.0 * (vk.norm_sqr() * sf2 + fk.norm_sqr() * sv2 + sf2 * sv2);
            var_sum += var;
            var.sqrt()
        });
        let mut phase = (fk.arg() - vk.arg()).to_degrees();
        if phase <= -180.0 {
            phase += 360.0;
        } else if phase > 180.0 {
            phase -= 360.0;
        }
        harmonics.push(Harmonic {
            k,
            freq_hz: k as f64 * drive_hz,
            force_amplitude_n: 2.0 * fk.norm(),
            accel_amplitude_m_s2: 2.0 * ak.norm(),
            velocity_amplitude_m_s: 2.0 * vk.norm(),
            phase_deg: phase,
            force_phase_deg: fk.arg().to_degrees(),
            accel_phase_deg: ak.arg().to_degrees(),
            power_w: pk,
            power_std_w: std_k,
        });
    }
    let power_std_w = if noise_js.is_empty() { None } else { Some(var_sum.sqrt()) };

    let all_bins_samples = opts.all_bins.then(|| all_bins_length(m, drive_hz, dt, n));
    let power_w = match all_bins_samples {
        Some(n_b) => all_bins_power(f, a, n_b, dt, opts),
        None => p_sum,
    };
    let w = 2.0 * PI * drive_hz;
    let a1 = harmonics[0].accel_amplitude_m_s2;
    let x = a1 / (w * w);
    let energy = power_w / drive_hz;
    let e_max = opts.particle_mass_kg.map(|mp| 4.0 * mp * x * x * w * w);
    Ok(PowerReport {
        drive_hz,
        drive_source: drive_source.to_string(),
        cycles_used: m,
        samples_used: n_used,
        sample_hz: fs,
        method: if opts.all_bins { "all_bins" } else { "harmonics" }.to_string(),
        window: opts.window,
        power_w,
        energy_per_cycle_j: energy,
        displacement_amplitude_m: x,
        velocity_amplitude_m_s: x * w,
        gamma: a1 / opts.gravity_m_s2,
        power_std_w,
        all_bins_samples,
        power_harmonics_w: p_sum,
        e_max_j: e_max,
        efficiency: e_max.map(|e| energy / e),
        harmonics,
    })
}

fn check_options(o: &PowerOptions) -> Result<()> {
    let pos = |key: &str, v: Option<f64>| -> Result<()> {
        match v {
            Some(x) if !(x > 0.0 && x.is_finite()) => {
                Err(Error::param(key, format!("expected a positive finite value, got {x}")))
            }
            _ => Ok(()),
        }
    };
    pos("drive-hz", o.drive_hz)?;
    pos("drive_hint_hz", o.drive_hint_hz)?;
    pos("particle-mass-kg", o.particle_mass_kg)?;
    pos("accel-highpass-hz", o.accel_highpass_hz)?;
    pos("gravity-m-s2", Some(o.gravity_m_s2))?;
    if !(o.enclosure_mass_kg >= 0.0 && o.enclosure_mass_kg.is_finite()) {
        return Err(Error::param("enclosure-mass-kg", format!("expected a finite mass >= 0, got {}", o.enclosure_mass_kg)));
    }
    if !o.lag_s.is_finite() {
        return Err(Error::param("lag-s", format!("expected a finite delay, got {}", o.lag_s)));
    }
    if o.max_harmonics == Some(0) {
        return Err(Error::param("harmonics", "expected at least 1 harmonic"));
    }
    Ok(())
}

/// Same sample count, interval and start (to 1 % of a sample over the record).
fn check_time_bases(force: &Signal, accel: &Signal) -> Result<()> {
    let (fname, aname) = (force.name("force"), accel.name("acceleration"));
    for (s, name) in [(force, &fname), (accel, &aname)] {
        if !(s.dt_s > 0.0 && s.dt_s.is_finite()) {
            return Err(Error::file(name, format!("sample interval {} s: expected a positive value", s.dt_s)));
        }
    }
    let (nf, na) = (force.values.len(), accel.values.len());
    let dt = accel.dt_s;
    let tol = 0.01 * dt;
    if (force.dt_s - accel.dt_s).abs() * (na.max(2) - 1) as f64 > tol {
        return Err(Error::file(
            &aname,
            format!(
                "sample interval {} s ({:.6} Hz) differs from {}'s {} s ({:.6} Hz): expected the same time base",
                accel.dt_s,
                1.0 / accel.dt_s,
                fname.display(),
                force.dt_s,
                1.0 / force.dt_s
            ),
        ));
    }
    if (force.t0_s - accel.t0_s).abs() > tol {
        return Err(Error::file(
            &aname,
            format!("starts at t = {} s but {} at {} s: expected the same time base", accel.t0_s, fname.display(), force.t0_s),
        ));
    }
    if nf != na {
        return Err(Error::file(
            &aname,
            format!("has {na} samples but {} has {nf}: expected the same time base", fname.display()),
        ));
    }
    Ok(())
}

/// The drive: the strongest peak of the averaged spectrum (within +-25 % of a
/// hint), interpolated, then refined over ever longer spans of the record.
fn detect_drive(a: &[f64], dt: f64, hint: Option<f64>, name: &std::path::Path) -> Result<f64> {
    let n = a.len();
    let seg = n.min(COARSE_SEG);
    let spec = averaged_spectrum(a, seg);
    let bin = 1.0 / (seg as f64 * dt);
    let last = spec.len() - 2;
    let (k_lo, k_hi) = match hint {
        Some(h) => (((0.75 * h / bin).floor() as usize).max(1), ((1.25 * h / bin).ceil() as usize).min(last)),
        None => (1, last),
    };
    if k_lo > k_hi {
        return Err(Error::file(name, format!("no spectrum bins near the nominal drive of {} Hz", hint.unwrap_or(0.0))));
    }
    let k = (k_lo..=k_hi)
        .max_by(|&i, &j| spec[i].total_cmp(&spec[j]))
        .unwrap_or(k_lo);
    let mut floor: Vec<f64> = spec[1..=last].to_vec();
    let floor = median(&mut floor).max(f64::MIN_POSITIVE);
    if spec[k] < 100.0 * floor {
        return Err(Error::file(
            name,
            format!(
                "no clear drive tone in the accelerometer: the strongest peak ({:.4} Hz) is only {:.1} times the median spectrum; give --drive-hz",
                k as f64 * bin,
                spec[k] / floor
            ),
        ));
    }
    let (l, c, r) = (spec[k - 1].max(1e-300).ln(), spec[k].ln(), spec[k + 1].max(1e-300).ln());
    let den = 2.0 * c - l - r;
    let delta = if den > 0.0 { (0.5 * (r - l) / den).clamp(-0.5, 0.5) } else { 0.0 };
    let mut f = (k as f64 + delta) * bin;
    let mut len = seg;
    loop {
        f = refine_peak(a, len, dt, f);
        if len == n {
            break;
        }
        len = (len * 16).min(n);
    }
    if !(f > 0.0 && f.is_finite()) {
        return Err(Error::file(name, "could not locate the drive frequency; give --drive-hz"));
    }
    Ok(f)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    let m = *m;
    if v.len() % 2 == 0 {
        let lo = v[..mid].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lo + m)
    } else {
        m
    }
}

/// Samples for the all-bins formula: round(M' T_d / dt) for the largest
/// M' <= M (at most 5 % fewer periods) that makes the length 7-smooth, so the
/// FFT needs no Bluestein buffers (on a 24M-sample record those are 1 GB).
pub(crate) fn all_bins_length(m: usize, drive_hz: f64, dt: f64, n: usize) -> usize {
    let len = |mm: usize| (((mm as f64 / drive_hz) / dt).round() as usize).clamp(2, n);
    let smooth = |mut x: usize| {
        for p in [2, 3, 5, 7] {
            while x % p == 0 {
                x /= p;
            }
        }
        x == 1
    };
    let lowest = m - m / 20;
    (lowest.max(1)..=m).rev().map(len).find(|&l| smooth(l)).unwrap_or_else(|| len(m))
}

/// Seed 001 Eq. 8 over every bin of the DFT of the first `n_b` samples:
/// P = (1/N^2) sum_{k=1}^{N-1} Re(F_k conj V_k), V_k = A_k / (j w_k), with
/// both channels packed into one complex FFT.
fn all_bins_power(f: &[f64], a: &[f64], n_b: usize, dt: f64, opts: &PowerOptions) -> f64 {
    let mut planner = rustfft::FftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(n_b);
    let mut z: Vec<C> = f[..n_b].iter().zip(&a[..n_b]).map(|(&x, &y)| C::new(x, y)).collect();
    fft.process(&mut z);
    let mut sum = 0.0;
    for k in 1..n_b.div_ceil(2) {
        let zp = z[k];
        let zn = z[n_b - k].conj();
        let mut fk = (zp + zn) * 0.5;
        let mut ak = (zp - zn) / C::new(0.0, 2.0);
        let nu = k as f64 / (n_b as f64 * dt);
        if opts.lag_s != 0.0 {
            let ph = 2.0 * PI * nu * opts.lag_s;
            ak *= C::new(ph.cos(), ph.sin());
        }
        if let Some(fc) = opts.accel_highpass_hz {
            let (re, im) = crate::render::sensors::highpass_response(nu, fc);
            ak /= C::new(re, im);
        }
        fk -= ak * opts.enclosure_mass_kg;
        let vk = ak / C::new(0.0, 2.0 * PI * nu);
        // Bins k and N - k contribute equally.
        sum += 2.0 * (fk * vk.conj()).re;
    }
    sum / (n_b as f64 * n_b as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_bins_equals_time_mean_of_f_v_for_a_trigonometric_record() {
        // f and v exact trigonometric polynomials on an integer number of periods:
        // the all-bins formula equals the time-domain mean of f v.
        let n = 1000;
        let dt = 1e-3;
        let fd = 5.0; // 5 whole periods in 1 s
        let w = 2.0 * PI * fd;
        let v = |t: f64| 0.3 * (w * t).cos() + 0.1 * (3.0 * w * t + 0.4).sin();
        let a = |t: f64| -0.3 * w * (w * t).sin() + 0.3 * w * (3.0 * w * t + 0.4).cos();
        let f = |t: f64| 2.0 * v(t) + 0.5 * (2.0 * w * t).sin() + 1.0;
        let ts: Vec<f64> = (0..n).map(|i| i as f64 * dt).collect();
        let fv: Vec<f64> = ts.iter().map(|&t| f(t)).collect();
        let av: Vec<f64> = ts.iter().map(|&t| a(t)).collect();
        let want = ts.iter().map(|&t| f(t) * v(t)).sum::<f64>() / n as f64;
        let got = all_bins_power(&fv, &av, n, dt, &PowerOptions::default());
        assert!((got - want).abs() < 1e-12 * want.abs(), "{got} vs {want}");
    }
}
