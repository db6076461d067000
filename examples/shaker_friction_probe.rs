//! The bead force's fundamental and harmonics 2-3 (in the drive's frame,
//! two-sided coefficients, N) and the collision-loss power on sack2013 with
//! a 1 kg enclosure, over the tangential restitution beta and e_pp, 4 seeds
//! each: the numbers behind `diagnose::shaker`'s particle-friction docs.
//!
//! `cargo run --release --example shaker_friction_probe [-- vertical] [locked] [short]`
//! (`vertical`: gravity along the drive; `locked`: 7.8 mm drive, Gamma =
//! 0.5, printing b_1 / (N m A); `short`: beta -1 and -0.5 only).
use gdamp::config::preset;
use gdamp::diagnose::shaker::harmonics::{channel_coeffs, Span};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let vertical = args.iter().any(|a| a == "vertical");
    let mut e = preset("sack2013").unwrap();
    {
        let d = e.drive.as_mut().unwrap();
        d.enclosure_mass_kg = 1.0;
        d.transient_s = 1.0;
    }
    e.run.duration_s = 4.0;
    if vertical {
        e.gravity_m_s2 = [9.81, 0.0, 0.0];
    }
    if args.iter().any(|a| a == "locked") {
        e.drive.as_mut().unwrap().amplitude_m = 0.0078;
        e.drive.as_mut().unwrap().enclosure_mass_kg = 0.0;
    }
    let nm = e.particles.n as f64 * e.particles.mass_kg;
    println!("N m = {nm}");
    let cases: Vec<(f64, f64)> = if args.iter().any(|a| a == "short") {
        vec![(-1.0, 0.75), (-0.5, 0.75)]
    } else {
        vec![
            (-1.0, 0.75),
            (-0.5, 0.75),
            (0.0, 0.75),
            (0.5, 0.75),
            (-1.0, 0.5),
            (-1.0, 0.95),
        ]
    };
    for (beta, epp) in cases {
        let mut sums = vec![];
        for seed in 0..4u64 {
            let mut x = e.clone();
            x.restitution.tangential = beta;
            x.restitution.e_pp = epp;
            x.run.seed = 100 + seed;
            let t0 = Instant::now();
            let run = gdamp::sim::simulate(&x, &Default::default()).unwrap();
            let el = t0.elapsed().as_secs_f64();
            let s = run.shaker.unwrap();
            let dt = 1.0 / x.run.sample_hz;
            let span = Span {
                start: 0,
                periods: 12,
            };
            let b = channel_coeffs(&s.force_n, dt, 4.0, span, 4);
            let a = channel_coeffs(&s.accel_m_s2, dt, 4.0, span, 1);
            let u = a.at[0] / a.at[0].norm();
            let bn: Vec<_> = (0..4)
                .map(|k| b.at[k] * u.conj().powu(k as u32 + 1))
                .collect();
            // remove enclosure mass: 1 kg * a
            let b1 = bn[0] - a.at[0] * u.conj() * 1.0;
            let b1 = if args.iter().any(|a| a == "locked") {
                println!("  b1/(N m A) = {}", bn[0] / (a.at[0] * u.conj() * nm));
                b1
            } else {
                b1
            };
            sums.push((b1, bn[1], bn[2], s.truth.unwrap().power_w, el));
        }
        for s in &sums {
            println!("beta {beta:5.2} e_pp {epp:.2}: b1 {:8.4} {:8.4}  b2 {:7.4} {:7.4} b3 {:7.4} {:7.4} P {:.5} W  ({:.1} s)", s.0.re, s.0.im, s.1.re, s.1.im, s.2.re, s.2.im, s.3, s.4);
        }
    }
}
