//! Simulator speed: events per second and wall time for 10 s of the
//! bannerman2011 damper with 40 mm and 311 mm boxes, and 7 s of the sack2013
//! shaker (473 beads, cell grid). Prints medians over repeated runs, and the
//! ratio to DynamO's published figure (about 57,000 events/s; 0.5 s for 10 s
//! of the 40 mm box). Run with `cargo bench --bench sim`.

use gdamp::config::preset;
use gdamp::sim::{simulate, SimOptions};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    // `cargo bench` passes --bench; a filter argument is ignored.
    let cases: Vec<(&str, gdamp::config::Experiment, usize)> = vec![
        (
            "bannerman2011 L=40 mm, 10 s",
            {
                let mut e = preset("bannerman2011").unwrap();
                e.container.length_m = 0.040;
                e
            },
            9,
        ),
        (
            "bannerman2011 L=311 mm, 10 s",
            {
                let mut e = preset("bannerman2011").unwrap();
                e.container.length_m = 0.311;
                e
            },
            9,
        ),
        (
            "sack2013 A=30 mm, 7 s, 473 beads",
            preset("sack2013").unwrap(),
            3,
        ),
    ];
    println!(
        "{:<36} {:>10} {:>12} {:>14} {:>12}",
        "case", "events", "wall (ms)", "events/s", "vs DynamO"
    );
    for (name, exp, reps) in cases {
        let mut walls = Vec::new();
        let mut events = 0;
        for _ in 0..reps {
            let t = Instant::now();
            let r = simulate(&exp, &SimOptions::default()).unwrap();
            walls.push(t.elapsed().as_secs_f64());
            events = r.summary.events;
        }
        let wall = median(walls);
        let rate = events as f64 / wall;
        println!(
            "{:<36} {:>10} {:>12.1} {:>14.3e} {:>11.1}x",
            name,
            events,
            wall * 1e3,
            rate,
            rate / 57_000.0
        );
    }
}
