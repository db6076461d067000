//! How often a clean record (no planted effect) is called significant: the
//! false-alarm rate of `gdamp diagnose`'s baseline test, with the feature
//! error per group, for N clean records sampled at RATE Hz (default 20 at
//! 500 Hz, noise 33 um = 0.1 px at 0.33 mm/px).
//! `cargo run --release --example diagnose_calibration [N] [RATE_HZ]`.

use gdamp::config::preset;
use gdamp::diagnose::{diagnose, DiagnoseOptions};
use gdamp::friction::DecayRecord;
use gdamp::sim::{simulate, SimOptions};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let rate_hz: f64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(500.0);
    let exp = preset("bannerman2011").unwrap();
    let opts = DiagnoseOptions {
        candidates: Vec::new(),
        ..DiagnoseOptions::default()
    };
    let mut alarms = 0;
    for seed in 0..n {
        let mut e = exp.clone();
        e.run.seed = 9000 + seed;
        e.run.sample_hz = rate_hz;
        let run = simulate(&e, &SimOptions::default()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 3.3e-5).unwrap();
        let rec = DecayRecord {
            t_s: run.trajectory.iter().map(|r| r.t_s).collect(),
            x_m: run
                .trajectory
                .iter()
                .map(|r| r.box_x_m + noise.sample(&mut rng))
                .collect(),
        };
        let d = diagnose(&rec, &exp, &opts).unwrap();
        alarms += d.baseline.significant as usize;
        let groups: Vec<String> = d
            .baseline
            .groups
            .iter()
            .map(|(k, v)| format!("{k} {v:.2}"))
            .collect();
        println!(
            "seed {seed:3}: feature error {:6.2} threshold {:5.2} {}  [{}]",
            d.baseline.feature_error,
            d.baseline.threshold,
            if d.baseline.significant {
                "ALARM"
            } else {
                "     "
            },
            groups.join(", ")
        );
    }
    println!("false alarms: {alarms} of {n} at {rate_hz} Hz");
}
