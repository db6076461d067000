//! Speed of the numerical box motion (cubic spring, moving anchor) against
//! the linear closed form, in the same process: 10 s of the bannerman2011
//! damper (37 beads, 40 mm box), median wall time over repeated runs and
//! several seeds (wall and CPU time), and the ratio to the linear case.
//!
//! `cargo run --release --example nonlinear_speed [reps]`

use gdamp::config::{preset, Experiment};
use gdamp::sim::{simulate, SimOptions};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(5);
    let base = preset("bannerman2011").unwrap();
    let with = |f: &dyn Fn(&mut Experiment)| {
        let mut e = base.clone();
        f(&mut e);
        e
    };
    let cases: Vec<(&str, Experiment)> = vec![
        ("linear (closed form)", base.clone()),
        (
            "cubic k3 = +150 N/m^3",
            with(&|e| e.spring.cubic_n_m3 = 150.0),
        ),
        (
            "cubic k3 = -150 N/m^3",
            with(&|e| e.spring.cubic_n_m3 = -150.0),
        ),
        (
            "anchor U = 2 mm, 1 Hz",
            with(&|e| {
                e.spring.anchor_amplitude_m = 0.002;
                e.spring.anchor_freq_hz = 1.0;
            }),
        ),
        (
            "cubic +150 and anchor 2 mm, 3 Hz",
            with(&|e| {
                e.spring.cubic_n_m3 = 150.0;
                e.spring.anchor_amplitude_m = 0.002;
                e.spring.anchor_freq_hz = 3.0;
            }),
        ),
        (
            "cubic +150, dashpot 0.02, gravity",
            with(&|e| {
                e.spring.cubic_n_m3 = 150.0;
                e.spring.damping_n_s_m = 0.02;
                e.gravity_m_s2 = [0.3, 0.0, 0.0];
            }),
        ),
    ];
    // Round-robin over the cases so that a busy machine slows all alike;
    // CPU time of this thread (Linux schedstat, ns) besides wall time.
    let n = cases.len();
    let mut walls = vec![Vec::new(); n];
    let mut cpus = vec![Vec::new(); n];
    let mut counts = vec![(0u64, 0u64); n];
    for rep in 0..reps {
        for (c, (_, exp)) in cases.iter().enumerate() {
            for seed in 1..=4 {
                let mut e = exp.clone();
                e.run.seed = seed;
                let (t, cpu) = (Instant::now(), cpu_ns());
                let r = simulate(&e, &SimOptions::default()).unwrap();
                walls[c].push(t.elapsed().as_secs_f64() * 1e3);
                if let (Some(a), Some(b)) = (cpu, cpu_ns()) {
                    cpus[c].push((b - a) as f64 * 1e-6);
                }
                if rep == 0 {
                    counts[c].0 += r.summary.events;
                    counts[c].1 += r.summary.rechecks;
                }
            }
        }
    }
    println!(
        "{:<36} {:>9} {:>9} {:>10} {:>10} {:>7} {:>7}",
        "case (10 s, 37 beads, L = 40 mm)",
        "events",
        "rechecks",
        "wall ms",
        "cpu ms",
        "wall x",
        "cpu x"
    );
    let (w0, c0) = (median(walls[0].clone()), median(cpus[0].clone()));
    for (c, (name, _)) in cases.iter().enumerate() {
        let (w, cpu) = (median(walls[c].clone()), median(cpus[c].clone()));
        println!(
            "{:<36} {:>9} {:>9} {:>10.2} {:>10.2} {:>6.2}x {:>6.2}x",
            name,
            counts[c].0 / 4,
            counts[c].1 / 4,
            w,
            cpu,
            w / w0,
            cpu / c0
        );
    }
    println!("medians over {reps} repetitions x 4 seeds; ratios against the linear case");
}

/// CPU time this thread has run (ns), from /proc/thread-self/schedstat.
fn cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}
