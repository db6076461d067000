//! The power estimator on analytic signals whose truth is computed exactly
//! (not from the samples), against slow references, and with the sensor
//! models of `render::sensors` undone by the corrections.

use gdamp::power::spectrum::taper;
use gdamp::power::{estimate_power, PowerOptions, PowerReport, Signal};
use gdamp::render::sensors;
use rustfft::num_complex::Complex64 as C;
use std::f64::consts::PI;

/// Samples `g` at t = n dt for n < n_samples.
fn sample(n_samples: usize, dt: f64, g: impl Fn(f64) -> f64) -> Signal {
    Signal::new(0.0, dt, (0..n_samples).map(|n| g(n as f64 * dt)).collect())
}

fn run(f: &Signal, a: &Signal, opts: &PowerOptions) -> PowerReport {
    estimate_power(f, a, opts).expect("estimate")
}

fn rel(got: f64, want: f64) -> f64 {
    (got - want).abs() / want.abs()
}

/// A drive record: x = X sin(w t + phi), so v = X w cos(..), a = -X w^2 sin(..).
struct Drive {
    fd: f64,
    x: f64,
    phi: f64,
}

impl Drive {
    fn w(&self) -> f64 {
        2.0 * PI * self.fd
    }
    fn v(&self, t: f64) -> f64 {
        self.x * self.w() * (self.w() * t + self.phi).cos()
    }
    fn a(&self, t: f64) -> f64 {
        -self.x * self.w().powi(2) * (self.w() * t + self.phi).sin()
    }
    fn xpos(&self, t: f64) -> f64 {
        self.x * (self.w() * t + self.phi).sin()
    }
}

/// DC offset plus a drift of 2 % of `amplitude` over the record.
fn offset_and_drift(amplitude: f64, duration: f64) -> impl Fn(f64) -> f64 {
    move |t| 0.05 * amplitude + 0.02 * amplitude * t / duration
}

#[test]
fn viscous_damper_with_offset_and_drift_non_integer_periods() {
    // fs / fd = 210.97... samples per period, 29.25 periods.
    let (fs, n) = (5000.0, 6173);
    let dt = 1.0 / fs;
    let dur = n as f64 * dt;
    let d = Drive { fd: 23.7, x: 2e-3, phi: 0.4 };
    let (c, m_inert, k_spring) = (12.5, 0.3, 4.0e3);
    let fa = 0.3 * d.w().powi(2) * d.x * 0.5;
    let aa = d.x * d.w().powi(2);
    let fdrift = offset_and_drift(fa, dur);
    let adrift = offset_and_drift(aa, dur);
    let force = sample(n, dt, |t| c * d.v(t) + m_inert * d.a(t) + k_spring * d.xpos(t) + fdrift(t));
    let accel = sample(n, dt, |t| d.a(t) + adrift(t));
    let truth = c * (d.x * d.w()).powi(2) / 2.0;
    let r = run(&force, &accel, &PowerOptions::default());
    let e = rel(r.power_w, truth);
    println!("viscous: rel error {e:.3e}, drive error {:.3e} Hz", r.drive_hz - d.fd);
    assert!(e <= 1e-5, "viscous rel error {e}");
    assert_eq!(r.cycles_used, 29);
    assert!((r.drive_hz - d.fd).abs() < 1e-6 * d.fd);
    assert!(rel(r.displacement_amplitude_m, d.x) < 1e-6);
    assert!(rel(r.energy_per_cycle_j, truth / d.fd) <= 1e-5);
    assert!(rel(r.gamma, aa / gdamp::power::STANDARD_GRAVITY_M_S2) < 1e-6);
}

#[test]
fn coulomb_element_with_offset_and_drift() {
    // f = F sign(v): P = F <|v|> = F 2 X w / pi, i.e. F * 4X per cycle.
    let (fs, n) = (40000.0, 50001);
    let dt = 1.0 / fs;
    let dur = n as f64 * dt;
    let d = Drive { fd: 17.3, x: 3e-3, phi: 1.1 };
    let ff = 2.5;
    let fdrift = offset_and_drift(ff, dur);
    let adrift = offset_and_drift(d.x * d.w().powi(2), dur);
    let force = sample(n, dt, |t| ff * d.v(t).signum() + fdrift(t));
    let accel = sample(n, dt, |t| d.a(t) + adrift(t));
    let truth = ff * 4.0 * d.x * d.fd;
    let r = run(&force, &accel, &PowerOptions::default());
    let e = rel(r.power_w, truth);
    println!("coulomb: rel error {e:.3e}");
    assert!(e <= 1e-5, "coulomb rel error {e}");
}

/// Two-sided Fourier coefficient at k f_d of a train of half-sine pulses
/// F0 sin(pi (t - ti) / tau) on [ti, ti + tau], one per period T.
fn pulse_coefficient(f0: f64, tau: f64, ti: f64, fd: f64, k: usize) -> C {
    let a = PI / tau;
    let b = 2.0 * PI * fd * k as f64;
    let e = |x: f64| C::new(x.cos(), -x.sin());
    e(b * ti) * (C::new(1.0, 0.0) + e(b * tau)) * (a / (a * a - b * b)) * (f0 * fd)
}

#[test]
fn impact_force_rich_in_harmonics_with_harmonic_velocity() {
    let (fs, n) = (40000.0, 61237);
    let dt = 1.0 / fs;
    let dur = n as f64 * dt;
    let fd = 31.7;
    let period = 1.0 / fd;
    let (f0, tau, ti) = (40.0, 0.08 * period, 0.23 * period);
    let w = 2.0 * PI * fd;
    // Acceleration with the drive and two harmonics: complex amplitudes Ahat_k.
    let ahat = [C::new(0.0, -30.0), C::new(2.0, 1.0), C::new(-0.7, 0.4)];
    let accel_fn = |t: f64| -> f64 {
        ahat.iter()
            .enumerate()
            .map(|(i, a)| (a * C::new(0.0, (i + 1) as f64 * w * t).exp()).re)
            .sum()
    };
    let force_fn = |t: f64| -> f64 {
        let s = t.rem_euclid(period) - ti;
        if (0.0..tau).contains(&s) {
            f0 * (PI * s / tau).sin()
        } else {
            0.0
        }
    };
    let fdrift = offset_and_drift(f0, dur);
    let adrift = offset_and_drift(30.0, dur);
    let force = sample(n, dt, |t| force_fn(t) + fdrift(t));
    let accel = sample(n, dt, |t| accel_fn(t) + adrift(t));
    // Truth: P = sum_k 2 Re(F_k conj V_k), V_k = Ahat_k / (2 j k w).
    let truth: f64 = (1..=3)
        .map(|k| {
            let fk = pulse_coefficient(f0, tau, ti, fd, k);
            let vk = ahat[k - 1] / C::new(0.0, 2.0 * k as f64 * w);
            2.0 * (fk * vk.conj()).re
        })
        .sum();
    let r = run(&force, &accel, &PowerOptions::default());
    let e = rel(r.power_w, truth);
    println!("impact: P = {:.6e} truth {truth:.6e}, rel error {e:.3e}", r.power_w);
    assert!(e <= 1e-5, "impact rel error {e}");
    // The per-harmonic force amplitudes match the analytic pulse spectrum.
    for h in &r.harmonics[..10] {
        let want = 2.0 * pulse_coefficient(f0, tau, ti, fd, h.k).norm();
        assert!((h.force_amplitude_n - want).abs() < 1e-5 * f0, "k={}: {} vs {want}", h.k, h.force_amplitude_n);
    }
}

#[test]
fn noise_ensemble_spread_matches_predicted_power_std() {
    let (fs, n) = (4000.0, 8123);
    let dt = 1.0 / fs;
    let d = Drive { fd: 27.1, x: 1e-3, phi: 0.0 };
    let c = 20.0;
    let clean_f: Vec<f64> = (0..n).map(|i| c * d.v(i as f64 * dt)).collect();
    let clean_a: Vec<f64> = (0..n).map(|i| d.a(i as f64 * dt)).collect();
    let (sf, sa) = (0.05 * c * d.x * d.w(), 0.05 * d.x * d.w().powi(2));
    let mut powers = Vec::new();
    let mut stds = Vec::new();
    for seed in 0..60u64 {
        let mut f = clean_f.clone();
        let mut a = clean_a.clone();
        sensors::add_noise(&mut f, sf, 1000 + seed).unwrap();
        sensors::add_noise(&mut a, sa, 5000 + seed).unwrap();
        let opts = PowerOptions { drive_hz: Some(d.fd), ..Default::default() };
        let r = run(&Signal::new(0.0, dt, f), &Signal::new(0.0, dt, a), &opts);
        powers.push(r.power_w);
        stds.push(r.power_std_w.expect("noise bins"));
    }
    let mean = powers.iter().sum::<f64>() / powers.len() as f64;
    let spread = (powers.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / (powers.len() - 1) as f64).sqrt();
    let predicted = stds.iter().sum::<f64>() / stds.len() as f64;
    let ratio = spread / predicted;
    let truth = c * (d.x * d.w()).powi(2) / 2.0;
    println!("noise: spread {spread:.4e} predicted {predicted:.4e} ratio {ratio:.3}; mean bias {:.2e} of truth", (mean - truth) / truth);
    assert!((0.7..=1.3).contains(&ratio), "spread/predicted = {ratio}");
    assert!((mean - truth).abs() < 4.0 * spread / (powers.len() as f64).sqrt() + 1e-9 * truth);
}

#[test]
fn drive_detection_survives_noise_and_agrees_with_given_frequency() {
    let (fs, n) = (4000.0, 8123);
    let dt = 1.0 / fs;
    let d = Drive { fd: 27.1, x: 1e-3, phi: 0.2 };
    let mut a: Vec<f64> = (0..n).map(|i| d.a(i as f64 * dt)).collect();
    sensors::add_noise(&mut a, 0.2 * d.x * d.w().powi(2), 3).unwrap();
    let f: Vec<f64> = (0..n).map(|i| 5.0 * d.v(i as f64 * dt)).collect();
    let r = run(&Signal::new(0.0, dt, f), &Signal::new(0.0, dt, a), &PowerOptions::default());
    // Cramer-Rao for a tone at this SNR is ~1e-4 bins; allow 1e-2 bins.
    let bin = fs / n as f64;
    assert!((r.drive_hz - d.fd).abs() < 1e-2 * bin, "{} vs {}", r.drive_hz, d.fd);
}

/// Direct O(N^2) DFT of Eq. 8: (1/N^2) sum_{k=1}^{N-1} Re(F_k conj V_k).
fn direct_all_bins(f: &[f64], a: &[f64], dt: f64) -> f64 {
    let n = f.len();
    let mut p = 0.0;
    for k in 1..n {
        let (mut fk, mut ak) = (C::new(0.0, 0.0), C::new(0.0, 0.0));
        for i in 0..n {
            let e = C::new(0.0, -2.0 * PI * (k * i) as f64 / n as f64).exp();
            fk += e * f[i];
            ak += e * a[i];
        }
        let kk = if k <= n / 2 { k as f64 } else { k as f64 - n as f64 };
        if 2 * k == n {
            continue; // Nyquist: a real bin, no power
        }
        let vk = ak / C::new(0.0, 2.0 * PI * kk / (n as f64 * dt));
        p += (fk * vk.conj()).re;
    }
    p / (n * n) as f64
}

/// Direct sum of the tapered harmonic estimator.
fn direct_harmonics(f: &[f64], a: &[f64], dt: f64, fd: f64, m: usize, k_max: usize) -> f64 {
    let t_w = m as f64 / fd;
    let n_used = ((t_w / dt + 1e-9).floor() as usize + 1).min(f.len());
    let wsum: f64 = (0..n_used).map(|i| taper(i as f64 * dt / t_w, 2)).sum();
    let mut p = 0.0;
    for k in 1..=k_max {
        let (mut fk, mut ak) = (C::new(0.0, 0.0), C::new(0.0, 0.0));
        for i in 0..n_used {
            let w = taper(i as f64 * dt / t_w, 2);
            let e = C::new(0.0, -2.0 * PI * k as f64 * fd * i as f64 * dt).exp() * (w / wsum);
            fk += e * f[i];
            ak += e * a[i];
        }
        let vk = ak / C::new(0.0, 2.0 * PI * k as f64 * fd);
        p += 2.0 * (fk * vk.conj()).re;
    }
    p
}

#[test]
fn agrees_with_direct_dft_references_on_small_records() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    for &(n, fd) in &[(257usize, 61.3), (300, 47.0)] {
        let dt = 1e-3;
        let f: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a: Vec<f64> = (0..n)
            .map(|i| (2.0 * PI * fd * i as f64 * dt).sin() * 10.0 + rng.random_range(-1.0..1.0))
            .collect();
        let fs = Signal::new(0.0, dt, f.clone());
        let asg = Signal::new(0.0, dt, a.clone());
        let opts = PowerOptions { drive_hz: Some(fd), ..Default::default() };
        let r = run(&fs, &asg, &opts);
        let want = direct_harmonics(&f, &a, dt, fd, r.cycles_used, r.harmonics.len());
        assert!((r.power_w - want).abs() < 1e-9 * want.abs().max(1e-3), "harmonics {} vs {want}", r.power_w);
        let opts = PowerOptions { drive_hz: Some(fd), all_bins: true, ..Default::default() };
        let r = run(&fs, &asg, &opts);
        let nb = r.all_bins_samples.expect("all-bins length");
        assert!(nb as f64 * dt * fd > 0.95 * r.cycles_used as f64 - 1.0);
        let want = direct_all_bins(&f[..nb], &a[..nb], dt);
        assert!((r.power_w - want).abs() < 1e-9 * want.abs().max(1e-3), "all bins {} vs {want}", r.power_w);
    }
}

#[test]
fn agrees_with_time_mean_of_f_v_on_exactly_periodic_records() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    // 80 samples per period, 25 periods, band-limited force and velocity.
    let (spp, m) = (80usize, 25usize);
    let fd = 12.5;
    let dt = 1.0 / (fd * spp as f64);
    let n = spp * m;
    let w = 2.0 * PI * fd;
    let fc: Vec<C> = (1..=20).map(|_| C::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))).collect();
    let vc: Vec<C> = (1..=5).map(|k| C::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) / k as f64).collect();
    let val = |cs: &[C], t: f64| -> f64 { cs.iter().enumerate().map(|(i, c)| (c * C::new(0.0, (i + 1) as f64 * w * t).exp()).re).sum() };
    let dval = |cs: &[C], t: f64| -> f64 {
        cs.iter()
            .enumerate()
            .map(|(i, c)| (c * C::new(0.0, (i + 1) as f64 * w) * C::new(0.0, (i + 1) as f64 * w * t).exp()).re)
            .sum()
    };
    let mut vc_big = vc.clone();
    vc_big[0] += C::new(1.0, 0.0); // a clear drive tone
    let ts: Vec<f64> = (0..n + 1).map(|i| i as f64 * dt).collect();
    let f: Vec<f64> = ts.iter().map(|&t| 3.0 + val(&fc, t)).collect();
    let a: Vec<f64> = ts.iter().map(|&t| dval(&vc_big, t)).collect();
    let mean_fv = ts[..n].iter().map(|&t| (3.0 + val(&fc, t)) * val(&vc_big, t)).sum::<f64>() / n as f64;
    let (fsig, asig) = (Signal::new(0.0, dt, f), Signal::new(0.0, dt, a));
    let r = run(&fsig, &asig, &PowerOptions { drive_hz: Some(fd), ..Default::default() });
    assert_eq!(r.cycles_used, m);
    assert!((r.power_w - mean_fv).abs() < 1e-10 * mean_fv.abs(), "{} vs {mean_fv}", r.power_w);
    // With the detected drive (biased by ~1e-9 by the harmonics' side lobes).
    let r = run(&fsig, &asig, &PowerOptions::default());
    assert_eq!(r.cycles_used, m);
    assert!((r.drive_hz - fd).abs() < 1e-7 * fd, "{}", r.drive_hz);
    assert!((r.power_w - mean_fv).abs() < 1e-6 * mean_fv.abs(), "{} vs {mean_fv}", r.power_w);
}

/// A viscous damper record with a pre-roll of `pre_s` seconds for filters.
fn viscous_record(fs: f64, n: usize, d: &Drive, c: f64, pre: usize) -> (Vec<f64>, Vec<f64>, f64) {
    let dt = 1.0 / fs;
    let f: Vec<f64> = (0..n + pre).map(|i| c * d.v((i as f64 - pre as f64) * dt)).collect();
    let a: Vec<f64> = (0..n + pre).map(|i| d.a((i as f64 - pre as f64) * dt)).collect();
    (f, a, c * (d.x * d.w()).powi(2) / 2.0)
}

#[test]
fn lag_correction_inverts_the_sensor_delay() {
    let fs = 10000.0;
    let dt = 1.0 / fs;
    let d = Drive { fd: 37.3, x: 1e-3, phi: 0.3 };
    let (f, mut a, truth) = viscous_record(fs, 20011, &d, 8.0, 0);
    let lag = 2.7e-4; // 2.7 samples
    sensors::delay(&mut a, dt, lag).unwrap();
    // Skip the held samples at the start.
    let (f, a) = (f[10..].to_vec(), a[10..].to_vec());
    let fs_ = Signal::new(0.0, dt, f);
    let as_ = Signal::new(0.0, dt, a);
    let raw = run(&fs_, &as_, &PowerOptions::default());
    let fixed = run(&fs_, &as_, &PowerOptions { lag_s: lag, ..Default::default() });
    let (e_raw, e_fix) = (rel(raw.power_w, truth), rel(fixed.power_w, truth));
    println!("lag: uncorrected {e_raw:.3e}, corrected {e_fix:.3e}");
    assert!(e_raw > 1e-3, "the delay should matter: {e_raw}");
    assert!(e_fix < 2e-5, "corrected lag error {e_fix}");
}

#[test]
fn highpass_correction_inverts_the_iepe_model() {
    let fs = 10000.0;
    let dt = 1.0 / fs;
    let d = Drive { fd: 23.7, x: 1e-3, phi: 0.0 };
    let pre = 10000; // 1 s of pre-roll: the start-up transient decays by e^-12.6
    let (f, mut a, truth) = viscous_record(fs, 20011, &d, 8.0, pre);
    let fc = 2.0;
    sensors::highpass_first_order(&mut a, dt, fc).unwrap();
    let fs_ = Signal::new(0.0, dt, f[pre..].to_vec());
    let as_ = Signal::new(0.0, dt, a[pre..].to_vec());
    let raw = run(&fs_, &as_, &PowerOptions::default());
    let fixed = run(&fs_, &as_, &PowerOptions { accel_highpass_hz: Some(fc), ..Default::default() });
    let (e_raw, e_fix) = (rel(raw.power_w, truth), rel(fixed.power_w, truth));
    println!("highpass: uncorrected {e_raw:.3e}, corrected {e_fix:.3e}");
    assert!(e_raw > 1e-3, "the high-pass should matter: {e_raw}");
    assert!(e_fix < 1e-5, "corrected high-pass error {e_fix}");
    assert!(rel(fixed.displacement_amplitude_m, d.x) < 1e-5);
}

#[test]
fn enclosure_mass_correction_recovers_the_damper_force() {
    let fs = 10000.0;
    let dt = 1.0 / fs;
    let d = Drive { fd: 23.7, x: 1e-3, phi: 0.0 };
    let (c, m_enc) = (8.0, 0.75);
    let n = 20011;
    let f: Vec<f64> = (0..n).map(|i| c * d.v(i as f64 * dt) + m_enc * d.a(i as f64 * dt)).collect();
    let a: Vec<f64> = (0..n).map(|i| d.a(i as f64 * dt)).collect();
    let r = run(
        &Signal::new(0.0, dt, f),
        &Signal::new(0.0, dt, a),
        &PowerOptions { enclosure_mass_kg: m_enc, ..Default::default() },
    );
    let want = c * d.x * d.w();
    assert!(rel(r.harmonics[0].force_amplitude_n, want) < 1e-6, "{} vs {want}", r.harmonics[0].force_amplitude_n);
    assert!(r.harmonics[0].phase_deg.abs() < 1e-4, "{}", r.harmonics[0].phase_deg);
    assert!(rel(r.power_w, c * (d.x * d.w()).powi(2) / 2.0) < 1e-6);
}

#[test]
fn stray_tone_and_quantisation_stay_out_of_the_harmonic_sum() {
    let fs = 10000.0;
    let dt = 1.0 / fs;
    let d = Drive { fd: 23.7, x: 1e-3, phi: 0.0 };
    let (mut f, mut a, truth) = viscous_record(fs, 20011, &d, 8.0, 0);
    // The same fan tone on both channels, between harmonics 52 and 53.
    let tone = sensors::StrayTone { freq_hz: 1250.0, amplitude: 2.0, phase_rad: 0.0 };
    sensors::add_tone(&mut f, dt, &tone);
    sensors::add_tone(&mut a, dt, &sensors::StrayTone { amplitude: 20.0, phase_rad: 1.0, ..tone });
    let fs_ = Signal::new(0.0, dt, f.clone());
    let as_ = Signal::new(0.0, dt, a.clone());
    let r = run(&fs_, &as_, &PowerOptions::default());
    let e = rel(r.power_w, truth);
    let all = run(&fs_, &as_, &PowerOptions { all_bins: true, ..Default::default() });
    let e_all = rel(all.power_w, truth);
    println!("stray tone: harmonics {e:.3e}, all bins {e_all:.3e}");
    assert!(e < 1e-5, "tone leaks into harmonics: {e}");
    assert!(e_all > 1e-3, "all bins should see the tone: {e_all}");
    // 16-bit quantisation: the error stays within a few predicted std.
    let opts = sensors::SensorOptions { quantisation_bits: Some(16), full_scale: 2.0 * a.iter().fold(0.0f64, |m, v| m.max(v.abs())), ..Default::default() };
    sensors::apply_sensor(&mut a, dt, &opts, 1).unwrap();
    let optf = sensors::SensorOptions { quantisation_bits: Some(16), full_scale: 2.0 * f.iter().fold(0.0f64, |m, v| m.max(v.abs())), ..Default::default() };
    sensors::apply_sensor(&mut f, dt, &optf, 2).unwrap();
    let r = run(&Signal::new(0.0, dt, f), &Signal::new(0.0, dt, a), &PowerOptions::default());
    let std = r.power_std_w.unwrap();
    assert!((r.power_w - truth).abs() < 5.0 * std + 1e-9 * truth, "{} vs {truth} +- {std}", r.power_w);
}

#[test]
fn efficiency_follows_e_over_e_max() {
    let fs = 5000.0;
    let dt = 1.0 / fs;
    let d = Drive { fd: 20.0, x: 2e-3, phi: 0.0 };
    let (f, a, truth) = viscous_record(fs, 12345, &d, 3.0, 0);
    let mp = 0.05;
    let r = run(
        &Signal::new(0.0, dt, f),
        &Signal::new(0.0, dt, a),
        &PowerOptions { particle_mass_kg: Some(mp), ..Default::default() },
    );
    let e_max = 4.0 * mp * d.x.powi(2) * d.w().powi(2);
    let eps = truth / d.fd / e_max;
    assert!(rel(r.efficiency.unwrap(), eps) < 1e-6, "{:?} vs {eps}", r.efficiency);
    assert!(rel(r.e_max_j.unwrap(), e_max) < 1e-6);
}

#[test]
fn two_period_record_is_accepted_and_shorter_is_rejected() {
    let fs = 2000.0;
    let dt = 1.0 / fs;
    let d = Drive { fd: 10.0, x: 1e-3, phi: 0.0 };
    let (f, a, truth) = viscous_record(fs, 430, &d, 3.0, 0); // 2.145 periods
    let opts = PowerOptions { drive_hz: Some(d.fd), ..Default::default() };
    let r = run(&Signal::new(0.0, dt, f.clone()), &Signal::new(0.0, dt, a.clone()), &opts);
    assert_eq!(r.cycles_used, 2);
    assert!(rel(r.power_w, truth) < 1e-6, "{} vs {truth}", r.power_w);
    let err = estimate_power(&Signal::new(0.0, dt, f[..390].to_vec()), &Signal::new(0.0, dt, a[..390].to_vec()), &opts)
        .unwrap_err()
        .to_string();
    assert!(err.contains("too short"), "{err}");
}

#[test]
fn uniform_period_window_is_exact_on_periodic_records_with_offset() {
    use gdamp::power::Window;
    let (fs, n) = (5000.0, 6173);
    let dt = 1.0 / fs;
    let d = Drive { fd: 23.7, x: 2e-3, phi: 0.4 };
    let c = 12.5;
    let force = sample(n, dt, |t| c * d.v(t) + 0.3 * d.a(t) + 0.7);
    let accel = sample(n, dt, |t| d.a(t) + 0.4);
    let truth = c * (d.x * d.w()).powi(2) / 2.0;
    let opts = PowerOptions { window: Window::Periods, drive_hz: Some(d.fd), ..Default::default() };
    let r = run(&force, &accel, &opts);
    let e = rel(r.power_w, truth);
    println!("uniform window: rel error {e:.3e}");
    assert!(e <= 1e-5, "uniform-window rel error {e}");
    assert_eq!(r.cycles_used, 29);
}
