//! `diagnose` finds an effect hidden in a simulated record: each catalogue
//! entry planted at a random realistic size (fixed seed), with a bead
//! arrangement outside the ensemble's and tracking-like noise on the
//! positions, must be named, its size recovered within its uncertainty, and
//! the held-out error must fall by at least half.

use gdamp::config::{preset, Experiment};
use gdamp::diagnose::{diagnose, DiagnoseOptions, Diagnosis};
use gdamp::friction::DecayRecord;
use gdamp::sim::{simulate, SimOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Tracking noise: 0.1 px at the preset's 0.33 mm per pixel.
const NOISE_M: f64 = 3.3e-5;
/// Camera rate of the "measurement" (Hz).
const FPS: f64 = 500.0;

fn base() -> Experiment {
    preset("bannerman2011").unwrap()
}

/// A "measured" record: `exp` simulated with arrangement `seed`, sampled at
/// the camera rate, time stamps multiplied by `time_scale`, noise added.
fn measured(exp: &Experiment, seed: u64, time_scale: f64) -> DecayRecord {
    let mut e = exp.clone();
    e.run.seed = seed;
    e.run.sample_hz = FPS;
    let run = simulate(&e, &SimOptions::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 17);
    let n = Normal::new(0.0, NOISE_M).unwrap();
    DecayRecord {
        t_s: run.trajectory.iter().map(|r| r.t_s * time_scale).collect(),
        x_m: run
            .trajectory
            .iter()
            .map(|r| r.box_x_m + n.sample(&mut rng))
            .collect(),
    }
}

fn run(rec: &DecayRecord, exp: &Experiment) -> Diagnosis {
    diagnose(rec, exp, &DiagnoseOptions::default()).unwrap()
}

/// Checks the verdict, the parameter (within 2 standard errors: a 95 %
/// interval, for one fixed seed per effect) and the gain.
fn check(d: &Diagnosis, cause: &str, truth: &[(&str, f64)]) {
    let summary: Vec<String> = d
        .candidates
        .iter()
        .map(|c| {
            format!(
                "{} {:.2} {:?} {:?}",
                c.name, c.heldout_error, c.params, c.stderr
            )
        })
        .collect();
    eprintln!(
        "planted {cause} {truth:?}; named {} (ambiguous with {:?}); candidates:\n  {}",
        d.cause,
        d.ambiguous_with,
        summary.join("\n  ")
    );
    assert_eq!(d.cause, cause, "{summary:#?}");
    let m = d.extended_model.as_ref().unwrap();
    for (name, want) in truth {
        let got = m.params[*name];
        let se = m.stderr[*name];
        eprintln!(
            "{name}: fitted {got:.6} +- {se:.6}, truth {want:.6}, ({:.2} se)",
            (got - want) / se
        );
        assert!(
            (got - want).abs() <= 2.0 * se,
            "{name}: fitted {got} +- {se}, truth {want}"
        );
    }
    let g = d.gain.as_ref().unwrap();
    eprintln!(
        "gain {:.2} -> {:.2} (ratio {:.3})",
        g.heldout_error_before, g.heldout_error_after, g.ratio
    );
    assert!(g.ratio <= 0.5, "held-out error {g:?}");
}

#[test]
fn finds_viscous_damping() {
    let mut rng = ChaCha8Rng::seed_from_u64(61);
    let c = rng.random_range(0.01..0.05);
    let mut e = base();
    e.spring.damping_n_s_m = c;
    let d = run(&measured(&e, 5001, 1.0), &base());
    check(&d, "viscous-damping", &[("damping_n_s_m", c)]);
}

#[test]
fn finds_residual_gravity() {
    let mut rng = ChaCha8Rng::seed_from_u64(62);
    let g = rng.random_range(0.05..0.3);
    let angle: f64 = rng.random_range(-0.8..0.8);
    let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let mut e = base();
    e.gravity_m_s2 = [sign * g * angle.cos(), g * angle.sin(), 0.0];
    let d = run(&measured(&e, 5002, 1.0), &base());
    check(
        &d,
        "residual-gravity",
        &[
            ("g_x_m_s2", e.gravity_m_s2[0]),
            ("g_y_m_s2", e.gravity_m_s2[1]),
        ],
    );
}

#[test]
fn finds_spring_nonlinearity() {
    let mut rng = ChaCha8Rng::seed_from_u64(67);
    let s = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let k3 = s * rng.random_range(50.0..150.0);
    let mut e = base();
    e.spring.cubic_n_m3 = k3;
    let d = run(&measured(&e, 5007, 1.0), &base());
    check(&d, "spring-nonlinearity", &[("cubic_n_m3", k3)]);
}

/// An effect outside the catalogue (the spring's anchor shaking at 0.4 Hz)
/// is `unexplained`, not given a wrong name.
#[test]
fn anchor_disturbance_is_unexplained() {
    let mut e = base();
    e.spring.anchor_amplitude_m = 0.002;
    e.spring.anchor_freq_hz = 0.4;
    let d = run(&measured(&e, 5008, 1.0), &base());
    eprintln!(
        "anchor: cause {} baseline {:.2}",
        d.cause, d.baseline.feature_error
    );
    for c in &d.candidates {
        eprintln!(
            "  {} held-out {:.2} explains {}",
            c.name, c.heldout_error, c.explains
        );
    }
    assert_eq!(d.cause, "unexplained");
}

#[test]
fn finds_velocity_dependent_restitution() {
    let mut rng = ChaCha8Rng::seed_from_u64(63);
    let v_ref = 10f64.powf(rng.random_range(-1.7..-0.7));
    let mut e = base();
    e.restitution.viscoelastic_v_ref_m_s = Some(v_ref);
    let d = run(&measured(&e, 5003, 1.0), &base());
    check(
        &d,
        "velocity-dependent-restitution",
        &[("v_ref_m_s", v_ref)],
    );
}

#[test]
fn finds_particle_friction() {
    let mut rng = ChaCha8Rng::seed_from_u64(64);
    let beta = rng.random_range(-0.5..0.5);
    let mut e = base();
    e.restitution.tangential = beta;
    let d = run(&measured(&e, 5004, 1.0), &base());
    check(&d, "particle-friction", &[("tangential_restitution", beta)]);
}

#[test]
fn finds_mass_error() {
    let mut rng = ChaCha8Rng::seed_from_u64(65);
    let pick = |rng: &mut ChaCha8Rng| {
        let s = if rng.random::<bool>() { 1.0 } else { -1.0 };
        1.0 + s * rng.random_range(0.05..0.12)
    };
    let (fm, fp) = (pick(&mut rng), pick(&mut rng));
    let stated = base();
    let mut e = stated.clone();
    e.spring.k_n_m = Some(stated.spring_k_n_m());
    e.spring.unloaded_hz = None;
    e.container.mass_kg *= fm;
    e.particles.mass_kg *= fp;
    let d = run(&measured(&e, 5005, 1.0), &stated);
    check(
        &d,
        "mass-error",
        &[
            ("box_mass_kg", e.container.mass_kg),
            ("particle_mass_kg", e.particles.mass_kg),
        ],
    );
}

#[test]
fn finds_timing_error() {
    let mut rng = ChaCha8Rng::seed_from_u64(66);
    let s = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let ratio = 1.0 + s * rng.random_range(0.01..0.03);
    let d = run(&measured(&base(), 5006, ratio), &base());
    check(&d, "timing-error", &[("frame_rate_ratio", ratio)]);
}

/// A clean record is `none` at least 19 times in 20 seeds.
#[test]
fn clean_records_give_none() {
    let mut named = Vec::new();
    for seed in 0..20u64 {
        let d = run(&measured(&base(), 7000 + seed, 1.0), &base());
        eprintln!(
            "seed {seed}: feature error {:.2} (threshold {:.2}) -> {}",
            d.baseline.feature_error, d.baseline.threshold, d.cause
        );
        if d.cause != "none" {
            named.push((seed, d.cause));
        }
    }
    assert!(named.len() <= 1, "clean records named a cause: {named:?}");
}
