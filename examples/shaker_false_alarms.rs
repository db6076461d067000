//! How often the shaker diagnosis raises a false alarm on clean simulated
//! records (sack2013, 1 kg enclosure, 12 periods, the test suite's set-up),
//! and how far out of the catalogue a Coulomb guide friction lands.
//!
//! `cargo run --release --example shaker_false_alarms -- [N_CLEAN] [ENSEMBLE]`
//! (defaults 10 and 8, the test suite's ensemble).
use gdamp::config::{preset, Experiment};
use gdamp::diagnose::shaker::{diagnose_shaker, Recording, ShakerDiagnoseOptions};

fn declared() -> Experiment {
    let mut e = preset("sack2013").unwrap();
    let d = e.drive.as_mut().unwrap();
    d.enclosure_mass_kg = 1.0;
    d.transient_s = 1.0;
    e.run.duration_s = 4.0;
    e.sensors.force.noise_std = 0.02;
    e.sensors.accel.noise_std = 0.02;
    e
}

fn record(e: &Experiment, seed: u64) -> Recording {
    Recording::simulate(e, seed, &format!("seed{seed}")).unwrap()
}

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    let e = declared();
    let members: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(8);
    let opts = ShakerDiagnoseOptions {
        ensemble: members,
        ..Default::default()
    };
    let mut alarms = 0;
    for seed in 0..n {
        let d = diagnose_shaker(&[record(&e, 500 + seed)], None, &e, &opts).unwrap();
        let min_p = d.baseline.p_value.min(d.baseline.shape_p_value);
        println!(
            "clean seed {}: cause {} (baseline p {:.2e}, shape p {:.2e})",
            500 + seed,
            d.cause,
            d.baseline.p_value,
            d.baseline.shape_p_value
        );
        let _ = min_p;
        if d.cause != "none" {
            alarms += 1;
        }
    }
    println!("false alarms: {alarms} of {n}");
    for (seed, fc) in [(78u64, 0.5), (601, 0.5), (602, 0.3)] {
        let mut r = record(&e, seed);
        let d = e.drive.as_ref().unwrap();
        let w = 2.0 * std::f64::consts::PI * d.freq_hz;
        let (t0, dt) = (r.force.t0_s, r.force.dt_s);
        for (i, f) in r.force.values.iter_mut().enumerate() {
            let v = d.amplitude_m * w * (w * (t0 + i as f64 * dt)).cos();
            *f += fc * v.signum();
        }
        let diag = diagnose_shaker(&[r], None, &e, &opts).unwrap();
        let best = diag
            .candidates
            .iter()
            .map(|c| c.p_value.min(c.shape_p_value))
            .fold(0.0, f64::max);
        println!(
            "coulomb {fc} N seed {seed}: cause {} (best candidate min(p, shape p) {best:.2e})",
            diag.cause
        );
        for c in &diag.candidates {
            println!(
                "   {} p {:.2e} shape {:.2e} at_bound {}",
                c.name, c.p_value, c.shape_p_value, c.at_bound
            );
        }
    }
}
