//! Speed of the shaker diagnosis: a batch of 20 recordings of 1 s at 40 kHz
//! (sack2013, 4 Hz, 5 drive amplitudes x 4 repeats, a 2 % force gain planted),
//! diagnosed with the default ensemble of 12 per distinct drive. Prints the
//! wall time of each repetition and the median.
//!
//! `cargo run --release --example diagnose_shaker_speed [REPETITIONS] [DISTINCT_DRIVES]`

use gdamp::config::preset;
use gdamp::diagnose::shaker::{diagnose_shaker, Recording, ShakerDiagnoseOptions};
use rayon::prelude::*;

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let drives: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let mut decl = preset("sack2013").unwrap();
    decl.run.duration_s = 3.0; // 2 s transient + 1 s recorded
    decl.drive.as_mut().unwrap().enclosure_mass_kg = 1.0;
    decl.sensors.force.noise_std = 0.02;
    let recs: Vec<Recording> = (0..20)
        .into_par_iter()
        .map(|i| {
            let mut t = decl.clone();
            t.drive.as_mut().unwrap().amplitude_m = 0.026 + 0.002 * (i % drives) as f64;
            t.sensors.force.gain = 1.02;
            let mut r = Recording::simulate(&t, 500 + i as u64, &format!("r{i:02}")).unwrap();
            r.amplitude_hint_m = Some(t.drive.as_ref().unwrap().amplitude_m);
            r
        })
        .collect();
    println!(
        "20 recordings x {} samples ({} distinct drives), {} threads",
        recs[0].force.values.len(),
        drives,
        rayon::current_num_threads()
    );
    let mut times = Vec::new();
    for rep in 0..reps {
        let t0 = std::time::Instant::now();
        let d = diagnose_shaker(&recs, None, &decl, &ShakerDiagnoseOptions::default()).unwrap();
        let s = t0.elapsed().as_secs_f64();
        let c = d
            .candidates
            .iter()
            .find(|c| c.name == "force-gain")
            .unwrap();
        println!(
            "rep {rep}: {s:.2} s; cause {} (ambiguous with {:?}), gain {:.4} +- {:.4}",
            d.cause, d.ambiguous_with, c.params["gain"], c.stderr["gain"]
        );
        times.push(s);
    }
    times.sort_by(|a, b| a.total_cmp(b));
    println!(
        "median {:.2} s over {reps} repetitions",
        times[times.len() / 2]
    );
}
