//! A stray tone on simulated sack2013 shaker records (the test suite's
//! set-up, the tone drawn as in its tone test) over 16 seeds: the error of
//! the fitted frequency in units of its reported stderr, also after the
//! coherent drive harmonics near it are subtracted (they are not the cause).
//!
//! `cargo run --release --example shaker_tone_probe`
use gdamp::config::preset;
use gdamp::diagnose::shaker::harmonics::{tapered_coeffs, Span};
use gdamp::diagnose::shaker::tones::find_tones;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

fn main() {
    let mut e = preset("sack2013").unwrap();
    {
        let d = e.drive.as_mut().unwrap();
        d.enclosure_mass_kg = 1.0;
        d.transient_s = 1.0;
    }
    e.run.duration_s = 4.0;
    e.sensors.force.noise_std = 0.02;
    e.sensors.accel.noise_std = 0.02;
    for seed in 0..16u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
        let f = 4.0 * rng.random_range(15..80) as f64 + rng.random_range(1.5..2.5);
        let a = rng.random_range(0.3..1.0);
        let mut t = e.clone();
        t.sensors.force.tone_hz = Some(f);
        t.sensors.force.tone_amplitude = a;
        t.run.seed = 200 + seed;
        let run = gdamp::sim::simulate(&t, &Default::default()).unwrap();
        let s = run.shaker.unwrap();
        let dt = 1.0 / t.run.sample_hz;
        let x = s.force_n.clone();
        let tones = find_tones(&x, dt, 4.0, &[], 50.0, "force", "r");
        let Some(tone) = tones.iter().find(|q| (q.freq_hz - f).abs() < 0.5) else {
            println!("seed {seed}: not found");
            continue;
        };
        let z = (tone.freq_hz - f) / tone.freq_stderr_hz;
        // Coherent drive harmonics removed (exact coefficients over whole periods).
        let n = x.len();
        let periods = ((n as f64 * dt) * 4.0 + 1e-6).floor() as usize;
        let span = Span { start: 0, periods };
        let k0 = (f / 4.0).round() as i64;
        let ks: Vec<f64> = (k0 - 6..=k0 + 6)
            .filter(|&k| k > 0)
            .map(|k| k as f64 * 4.0)
            .collect();
        let c = tapered_coeffs(&x, dt, 4.0, span, &ks);
        let mut y = x.clone();
        for (i, v) in y.iter_mut().enumerate() {
            let tt = i as f64 * dt;
            for (fk, ck) in ks.iter().zip(&c) {
                *v -= 2.0 * (ck * gdamp_cis(2.0 * PI * fk * tt)).re;
            }
        }
        let t2 = find_tones(&y, dt, 4.0, &[], 50.0, "force", "r");
        let z2 = t2
            .iter()
            .find(|q| (q.freq_hz - f).abs() < 0.5)
            .map(|q| (q.freq_hz - f) / q.freq_stderr_hz);
        println!("seed {seed}: f {f:.3} a {a:.3}: err {:.3e} Hz stderr {:.3e} z {z:.2}  | harmonics removed: z {:?}  amp err {:.4}", tone.freq_hz - f, tone.freq_stderr_hz, z2, tone.amplitude - a);
    }
}

fn gdamp_cis(ph: f64) -> rustfft::num_complex::Complex64 {
    rustfft::num_complex::Complex64::new(ph.cos(), ph.sin())
}
