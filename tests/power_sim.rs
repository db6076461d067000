//! Round trip through the simulator's shaker mode: the power estimated from
//! the simulated force and acceleration against the collision-loss truth.

use gdamp::config::preset;
use gdamp::power::{estimate_power, PowerOptions, Signal, Window};
use gdamp::sim::{simulate, SimOptions};

#[test]
fn sack2013_power_matches_collision_loss_truth() {
    let mut e = preset("sack2013").unwrap();
    e.run.duration_s = 6.0;
    e.run.sample_hz = 10_000.0;
    let run = simulate(&e, &SimOptions::default()).unwrap();
    let rec = run.shaker.as_ref().expect("driven run");
    let truth = rec.truth.as_ref().expect("truth");
    let dt = 1.0 / e.run.sample_hz;
    let f = Signal::new(rec.t_s[0], dt, rec.force_n.clone());
    let a = Signal::new(rec.t_s[0], dt, rec.accel_m_s2.clone());
    let mass = e.particles.mass_kg * e.particles.n as f64;
    let base = PowerOptions { particle_mass_kg: Some(mass), ..Default::default() };
    let taper = estimate_power(&f, &a, &base).unwrap();
    let uniform = estimate_power(&f, &a, &PowerOptions { window: Window::Periods, ..base.clone() }).unwrap();
    let rel = |p: f64| (p - truth.power_w) / truth.power_w;
    println!(
        "truth {:.6} W (input {:.6}), {} periods; taper {:.6} ({:+.2e}, std {:.1e}), periods {:.6} ({:+.2e})",
        truth.power_w,
        truth.input_power_w,
        truth.periods,
        taper.power_w,
        rel(taper.power_w),
        taper.power_std_w.unwrap_or(f64::NAN) / truth.power_w,
        uniform.power_w,
        rel(uniform.power_w)
    );
    assert_eq!(uniform.cycles_used, truth.periods);
    assert!((taper.drive_hz - truth.drive_hz).abs() < 1e-4 * truth.drive_hz);
    // The uniform window averages the same periods as the truth.
    assert!(rel(uniform.power_w).abs() < 0.01, "uniform {}", rel(uniform.power_w));
    assert!(((uniform.power_w - truth.input_power_w) / truth.input_power_w).abs() < 1e-3);
    // The sin^4 taper weights the middle periods more: agreement within 1 %
    // and within 2 of its own standard deviations.
    assert!(rel(taper.power_w).abs() < 0.01, "taper {}", rel(taper.power_w));
    assert!((taper.power_w - truth.power_w).abs() < 2.0 * taper.power_std_w.unwrap());
    assert!((uniform.efficiency.unwrap() - truth.efficiency).abs() < 0.01 * truth.efficiency);
    assert!((uniform.gamma - truth.gamma).abs() < 2e-3 * truth.gamma);
}
