//! Friction analysis on synthetic decays whose truth is known.
//!
//! The exact Coulomb decay comes from the closed form in
//! `gdamp::friction::models` (itself checked against a fine-step RK4
//! integration in its unit tests), sampled at camera rates and given
//! Gaussian noise in units of Delta0.

use gdamp::friction::models::{eval_decay, DecayParams};
use gdamp::friction::{analyse_peaks, fit_friction, FrictionOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const K: f64 = 25.92; // N/m, seed 000
const DELTA0: f64 = 0.1075; // m

fn record(
    p: &DecayParams,
    fps: f64,
    duration_s: f64,
    noise_m: f64,
    rng: &mut ChaCha8Rng,
) -> (Vec<f64>, Vec<f64>) {
    let t: Vec<f64> = (0..(duration_s * fps) as usize)
        .map(|i| i as f64 / fps)
        .collect();
    let mut x = vec![0.0; t.len()];
    assert!(eval_decay(p, &t, &mut x));
    if noise_m > 0.0 {
        let nd = Normal::new(0.0, noise_m).unwrap();
        x.iter_mut().for_each(|v| *v += nd.sample(rng));
    }
    (t, x)
}

/// A Coulomb decay like seed 000's: d = F/k between 1 % and 4 % of Delta0,
/// omega near 2 pi 1.06 Hz, release between 0.1 and 0.4 s after the record starts,
/// an equilibrium offset of up to +-5 mm.
fn random_coulomb(rng: &mut ChaCha8Rng) -> DecayParams {
    DecayParams {
        friction_m: DELTA0 * rng.random_range(0.01..0.04),
        damping_ratio: 0.0,
        omega_rad_s: 2.0 * std::f64::consts::PI * rng.random_range(0.9..1.3),
        t_release_s: rng.random_range(0.1..0.4),
        offset_m: rng.random_range(-0.005..0.005),
        delta0_m: DELTA0 * if rng.random_bool(0.5) { 1.0 } else { -1.0 },
    }
}

#[test]
fn eq19_recovers_coulomb_friction_across_frame_rates_and_noise() {
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let fps_list = [250.0, 500.0, 1000.0, 2000.0, 5000.0];
    let noise_list = [0.0, 0.001, 0.002, 0.003];
    println!("worst |rel. error| of Eq. 19 at n = 3 over 6 cases");
    print!("{:>8}", "fps");
    for nz in noise_list {
        print!(" {:>12}", format!("noise {:.1}%", nz * 100.0));
    }
    println!();
    for fps in fps_list {
        print!("{fps:>8}");
        for nz in noise_list {
            let mut worst: f64 = 0.0;
            for _ in 0..6 {
                let truth = random_coulomb(&mut rng);
                let (t, x) = record(&truth, fps, 4.0, nz * DELTA0, &mut rng);
                let pk = analyse_peaks(&t, &x, &FrictionOptions::new(K)).unwrap();
                // No spurious or missing extremum up to n = 3, and the release found.
                let true_tp = truth.turning_points(4.0);
                for (n, (tp, tt)) in pk.turning_points.iter().zip(&true_tp).take(4).enumerate() {
                    assert!(
                        (tp.t_s - tt.0).abs() < 0.02,
                        "n={n}: t {} vs {}",
                        tp.t_s,
                        tt.0
                    );
                }
                // Every extremum found, none spurious, over the whole record.
                let h = 0.125 * 2.0 * std::f64::consts::PI / truth.omega_rad_s;
                let inside = true_tp.iter().filter(|p| p.0 < 4.0 - h).count();
                let found = pk.turning_points.len();
                assert!(
                    found == inside || found == inside + 1,
                    "fps {fps} noise {nz}: {found} turning points, {inside} true"
                );
                let at3 = pk.per_peak.iter().find(|p| p.n == 3).unwrap();
                let err = at3.mu_m_tot_n / (K * truth.friction_m) - 1.0;
                worst = worst.max(err.abs());
            }
            print!(" {worst:>12.2e}");
            assert!(worst < 0.02, "fps {fps} noise {nz}: {worst}");
            if fps >= 1000.0 && nz <= 0.001 {
                assert!(worst < 0.005, "fps {fps} noise {nz}: {worst}");
            }
            if nz == 0.0 {
                assert!(worst < 1e-6, "fps {fps} noise-free: {worst}");
            }
        }
        println!();
    }
}

#[test]
fn eq19_holds_at_every_peak_of_an_exact_decay() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let truth = random_coulomb(&mut rng);
    let (t, x) = record(&truth, 1000.0, 8.0, 0.0, &mut rng);
    let pk = analyse_peaks(&t, &x, &FrictionOptions::new(K)).unwrap();
    // Turning points inside the record, with an eighth of a period of data after them.
    let h = 0.125 * 2.0 * std::f64::consts::PI / truth.omega_rad_s;
    let true_tp: Vec<(f64, f64)> = truth
        .turning_points(8.0)
        .into_iter()
        .filter(|p| p.0 < 8.0 - h)
        .collect();
    assert_eq!(
        pk.turning_points.len(),
        true_tp.len(),
        "{:?}",
        pk.turning_points
    );
    assert!((pk.delta0_m - DELTA0).abs() < 1e-9);
    assert!((pk.offset_m - truth.offset_m).abs() < 1e-9);
    assert!((pk.t_release_s - truth.t_release_s).abs() < 1e-6);
    // Every turning point lies on the linear decay (8 s is before the stop).
    assert!(truth.turning_points(100.0).len() > true_tp.len() + 1);
    for p in &pk.per_peak {
        assert!(
            (p.mu_m_tot_n / (K * truth.friction_m) - 1.0).abs() < 1e-6,
            "n = {}: {}",
            p.n,
            p.mu_m_tot_n
        );
    }
}

#[test]
fn full_fit_recovers_friction_and_frequency() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut worst_f: f64 = 0.0;
    let mut worst_w: f64 = 0.0;
    for fps in [250.0, 1000.0, 5000.0] {
        for nz in [0.0, 0.001, 0.003] {
            let truth = random_coulomb(&mut rng);
            let (t, x) = record(&truth, fps, 6.0, nz * DELTA0, &mut rng);
            let fit = fit_friction(&t, &x, &FrictionOptions::new(K)).unwrap();
            let m = fit.models.iter().find(|m| m.name == "coulomb").unwrap();
            let ef = m.params["friction_n"] / (K * truth.friction_m) - 1.0;
            let ew = m.params["omega_rad_s"] / truth.omega_rad_s - 1.0;
            println!(
                "fps {fps} noise {nz}: F err {ef:+.2e} ({:.1} sd), omega err {ew:+.2e}, stop {}",
                ef * K * truth.friction_m / m.stderr["friction_n"],
                m.stop_reason
            );
            worst_f = worst_f.max(ef.abs());
            worst_w = worst_w.max(ew.abs());
            assert!((m.params["t_release_s"] - truth.t_release_s).abs() < 2e-3);
            assert!((m.params["offset_m"] - truth.offset_m).abs() < 1e-4);
            assert!(fit.valid_until_s > 5.0, "valid until {}", fit.valid_until_s);
        }
    }
    println!("worst F error {worst_f:.2e}, worst omega error {worst_w:.2e}");
    assert!(worst_f < 0.005);
    assert!(worst_w < 0.0005);
}

#[test]
fn standard_errors_cover_the_truth() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let trials = 60;
    let (mut in_f, mut in_w) = (0, 0);
    for _ in 0..trials {
        let truth = random_coulomb(&mut rng);
        let nz = rng.random_range(0.001..0.003) * DELTA0;
        let (t, x) = record(&truth, 300.0, 5.0, nz, &mut rng);
        let fit = fit_friction(&t, &x, &FrictionOptions::new(K)).unwrap();
        let m = fit.models.iter().find(|m| m.name == "coulomb").unwrap();
        if (m.params["friction_n"] - K * truth.friction_m).abs() < 2.0 * m.stderr["friction_n"] {
            in_f += 1;
        }
        if (m.params["omega_rad_s"] - truth.omega_rad_s).abs() < 2.0 * m.stderr["omega_rad_s"] {
            in_w += 1;
        }
    }
    let (cf, cw) = (in_f as f64 / trials as f64, in_w as f64 / trials as f64);
    println!("2-sigma coverage over {trials} cases: friction_n {cf:.3}, omega_rad_s {cw:.3}");
    // Binomial(60, 0.954): 0.87..1.0 holds with > 99 % probability.
    assert!(cf >= 0.87, "friction coverage {cf}");
    assert!(cw >= 0.87, "omega coverage {cw}");
}

#[test]
fn the_right_model_wins() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let per_kind = 20;
    let mut report = Vec::new();
    for kind in ["coulomb", "viscous", "coulomb+viscous"] {
        let mut right = 0;
        for _ in 0..per_kind {
            let mut p = random_coulomb(&mut rng);
            // Similar total decay over the record for every kind.
            match kind {
                "coulomb" => {}
                "viscous" => {
                    p.friction_m = 0.0;
                    p.damping_ratio = rng.random_range(0.01..0.04);
                }
                _ => {
                    p.friction_m *= 0.5;
                    p.damping_ratio = rng.random_range(0.005..0.02);
                }
            }
            let fps = rng.random_range(250.0..1000.0);
            let (t, x) = record(&p, fps, 6.0, 0.001 * DELTA0, &mut rng);
            let fit = fit_friction(&t, &x, &FrictionOptions::new(K)).unwrap();
            if fit.best_model == kind {
                right += 1;
            } else {
                println!("{kind} case {p:?} chose {}", fit.best_model);
            }
        }
        report.push(format!("{kind}: {right}/{per_kind}"));
        assert!(
            right as f64 >= 0.95 * per_kind as f64,
            "{kind}: right {right} of {per_kind}"
        );
    }
    println!("model choice: {}", report.join(", "));
}

#[test]
fn pure_noise_is_refused() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let nd = Normal::new(0.0, 1e-3).unwrap();
    for _ in 0..5 {
        let t: Vec<f64> = (0..5000).map(|i| i as f64 / 500.0).collect();
        let x: Vec<f64> = t.iter().map(|_| nd.sample(&mut rng)).collect();
        let err = fit_friction(&t, &x, &FrictionOptions::new(K))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("no oscillation found") || err.contains("fewer than 3 turning points"),
            "{err}"
        );
    }
}

#[test]
fn a_signal_that_never_decays_is_refused() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for nz in [0.0, 0.001] {
        let p = DecayParams {
            friction_m: 0.0,
            damping_ratio: 0.0,
            omega_rad_s: 6.67,
            t_release_s: 0.2,
            offset_m: 0.001,
            delta0_m: DELTA0,
        };
        let (t, x) = record(&p, 500.0, 8.0, nz * DELTA0, &mut rng);
        let err = fit_friction(&t, &x, &FrictionOptions::new(K))
            .unwrap_err()
            .to_string();
        assert!(err.contains("no friction detected"), "{err}");
    }
}

#[test]
fn mass_gives_the_deceleration() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let truth = random_coulomb(&mut rng);
    let (t, x) = record(&truth, 500.0, 5.0, 0.0, &mut rng);
    let mut opts = FrictionOptions::new(K);
    let fit = fit_friction(&t, &x, &opts).unwrap();
    assert!(fit.mu_m_s2.is_none());
    opts.total_mass_kg = Some(0.5835);
    let fit = fit_friction(&t, &x, &opts).unwrap();
    let mu = fit.mu_m_s2.unwrap();
    assert!((mu - K * truth.friction_m / 0.5835).abs() < 1e-6 * mu);
}

#[test]
fn release_at_the_first_sample_and_a_long_rest_before_it() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for t_release in [0.0, 1.7] {
        let mut truth = random_coulomb(&mut rng);
        truth.t_release_s = t_release;
        let (t, x) = record(&truth, 500.0, 6.0, 0.001 * DELTA0, &mut rng);
        let pk = analyse_peaks(&t, &x, &FrictionOptions::new(K)).unwrap();
        assert!(
            (pk.t_release_s - t_release).abs() < 0.01,
            "release {} vs {t_release}",
            pk.t_release_s
        );
        assert!(
            (pk.delta0_m - DELTA0).abs() < 5e-4,
            "Delta0 {}",
            pk.delta0_m
        );
        let at3 = pk.per_peak.iter().find(|p| p.n == 3).unwrap();
        assert!((at3.mu_m_tot_n / (K * truth.friction_m) - 1.0).abs() < 0.02);
    }
}
