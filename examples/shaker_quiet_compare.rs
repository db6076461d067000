//! One planted effect diagnosed with and without the bead-free samples'
//! internal empty reference (`ShakerDiagnoseOptions::quiet_intervals`), on
//! sack2013 with a 1 kg enclosure (the test suite's set-up, ensemble 8).
//!
//! `cargo run --release --example shaker_quiet_compare -- [h|v] [clean|lag|mass|gain|hp|air]`
//! (h: horizontal sack2013, v: sack2013-vertical's gravity).
use gdamp::config::{preset, Experiment};
use gdamp::diagnose::shaker::{diagnose_shaker, Recording, ShakerDiagnoseOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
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
fn record(e: &Experiment, seed: u64, name: &str) -> Recording {
    Recording::simulate(e, seed, name).unwrap()
}
fn main() {
    let vertical = std::env::args().nth(1).is_none_or(|s| s == "v");
    let what = std::env::args().nth(2).unwrap_or("lag".into());
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut e = declared();
    if vertical {
        e.gravity_m_s2 = preset("sack2013-vertical").unwrap().gravity_m_s2;
    }
    let mut t = e.clone();
    let seed;
    match what.as_str() {
        "lag" => {
            let lag = rng.random_range(2e-4..1e-3);
            t.sensors.accel.lag_s = lag;
            seed = 88;
            println!("planted lag {lag:.4e}");
        }
        "clean" => {
            seed = 87;
        }
        "mass" => {
            t.drive.as_mut().unwrap().enclosure_mass_kg += 0.04;
            seed = 90;
        }
        "gain" => {
            t.sensors.force.gain = 1.04;
            seed = 89;
        }
        "hp" => {
            t.sensors.accel.highpass_hz = Some(0.3);
            seed = 91;
        }
        "air" => {
            t.drive.as_mut().unwrap().air_damping_n_s_m = 0.3;
            seed = 92;
        }
        other => panic!("unknown effect {other}: expected clean, lag, mass, gain, hp or air"),
    }
    let r = record(&t, seed, &what);
    for q in [false, true] {
        let o = ShakerDiagnoseOptions {
            ensemble: 8,
            quiet_intervals: q,
            ..Default::default()
        };
        let d = diagnose_shaker(std::slice::from_ref(&r), None, &e, &o).unwrap();
        println!(
            "quiet {q}: cause {} ambiguous {:?}; baseline p {:.2e} shape {:.2e}",
            d.cause, d.ambiguous_with, d.baseline.p_value, d.baseline.shape_p_value
        );
        for c in &d.candidates {
            println!(
                "  {} {:?} +- {:?} dBIC {:.1} p {:.2e} shape {:.2e}",
                c.name, c.params, c.stderr, c.delta_bic, c.p_value, c.shape_p_value
            );
        }
        for rr in &d.recordings {
            let tr = rr.power_truth_w.unwrap();
            println!(
                "  {} P {:.5} -> {:.5} truth {:.5} ({:+.2} %)",
                rr.name,
                rr.power_uncorrected_w,
                rr.power_corrected_w,
                tr,
                100.0 * (rr.power_corrected_w / tr - 1.0)
            );
        }
        println!("  notes {:?}", d.notes.last());
    }
}
