//! Speed of the numerical box motion (cubic spring, moving anchor) against
//! the linear closed form, in the same process: 10 s of the bannerman2011
//! damper (37 beads, 40 mm box), median wall time over repeated runs and
//! several seeds, and the ratio to the linear case.
//!
//! `cargo run --release --example nonlinear_speed [reps]`

use gdamp::config::{preset, Experiment};
use gdamp::sim::{simulate, SimOptions};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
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
    println!(
        "{:<36} {:>9} {:>9} {:>11} {:>8}",
        "case (10 s, 37 beads, L = 40 mm)", "events", "rechecks", "median ms", "ratio"
    );
    let mut t_lin = f64::NAN;
    for (name, exp) in cases {
        let mut walls = Vec::new();
        let (mut events, mut rechecks) = (0, 0);
        for rep in 0..reps {
            for seed in 1..=4 {
                let mut e = exp.clone();
                e.run.seed = seed;
                let t = Instant::now();
                let r = simulate(&e, &SimOptions::default()).unwrap();
                walls.push(t.elapsed().as_secs_f64() * 1e3);
                if rep == 0 {
                    events += r.summary.events;
                    rechecks += r.summary.rechecks;
                }
            }
        }
        let m = median(walls);
        if t_lin.is_nan() {
            t_lin = m;
        }
        println!(
            "{:<36} {:>9} {:>9} {:>11.2} {:>7.2}x",
            name,
            events / 4,
            rechecks / 4,
            m,
            m / t_lin
        );
    }
}
