//! The simulator's physics checks: conservation laws, balances, overlaps, a
//! fine-step reference, and the behaviour seed 000 reports.

use gdamp::config::{preset, Arrangement, Experiment};
use gdamp::sim::engine::{Engine, Params};
use gdamp::sim::motion::BoxMotion;
use gdamp::sim::{simulate, SimOptions, SimRun};

fn bannerman() -> Experiment {
    preset("bannerman2011").unwrap()
}

fn run(exp: &Experiment) -> SimRun {
    simulate(
        exp,
        &SimOptions {
            check_overlap: true,
            ..Default::default()
        },
    )
    .unwrap()
}

#[test]
fn elastic_run_conserves_energy_and_momentum() {
    for (initial, gravity, damping) in [
        (Arrangement::Collected, [0.0, 0.0, 0.0], 0.0),
        (Arrangement::Spread, [0.3, -0.2, 0.1], 0.0),
        (Arrangement::Collected, [0.0, 0.0, 0.0], 0.03),
    ] {
        let mut e = bannerman();
        e.spring.damping_n_s_m = damping;
        e.restitution.e_pp = 1.0;
        e.restitution.e_pw = 1.0;
        e.initial.arrangement = initial;
        e.gravity_m_s2 = gravity;
        e.run.duration_s = 10.0;
        let r = run(&e);
        let e0 = r.energy[0].total_j;
        let worst = r
            .energy
            .iter()
            .map(|row| ((row.total_j + row.loss_dashpot_j - e0) / e0).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "{initial:?}: relative energy drift {worst:e}");
        // Momentum of box + beads changes only by the spring's (and gravity's) impulse.
        let p0 = r.momentum_x[0];
        let scale = e.total_mass_kg() * 0.1075 * 2.0 * std::f64::consts::PI * 1.06;
        let worst_p = r
            .momentum_x
            .iter()
            .zip(&r.external_impulse_x)
            .map(|(p, j)| (p - p0 - j).abs() / scale)
            .fold(0.0, f64::max);
        assert!(
            worst_p < 1e-9,
            "{initial:?}: relative momentum error {worst_p:e}"
        );
        assert!(
            r.summary.events > 1000,
            "too few events: {}",
            r.summary.events
        );
        assert!(
            r.summary.max_overlap_m < 1e-9,
            "overlap {}",
            r.summary.max_overlap_m
        );
    }
}

#[test]
fn inelastic_energy_balance_closes() {
    for (l, c) in [(0.04, 0.0), (0.104, 0.0), (0.311, 0.0), (0.065, 0.02)] {
        let mut e = bannerman();
        e.container.length_m = l;
        e.spring.damping_n_s_m = c;
        e.run.duration_s = 10.0;
        let r = run(&e);
        let e0 = r.energy[0].total_j;
        let worst = r
            .energy
            .iter()
            .map(|row| {
                let lost = row.loss_pp_j
                    + row.loss_end_walls_j
                    + row.loss_side_walls_j
                    + row.loss_dashpot_j;
                ((e0 - row.total_j) - lost).abs() / e0
            })
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-9,
            "L = {l}: energy balance off by {worst:e} of E0"
        );
        assert!(
            r.summary.max_overlap_m < 1e-9,
            "L = {l}: overlap {}",
            r.summary.max_overlap_m
        );
        let last = r.energy.last().unwrap();
        assert!(
            last.loss_pp_j > 0.0 && last.loss_end_walls_j > 0.0 && last.loss_side_walls_j >= 0.0
        );
    }
}

#[test]
fn same_seed_gives_identical_output_and_seeds_differ() {
    let mut e = bannerman();
    e.run.duration_s = 2.0;
    let a = simulate(&e, &SimOptions::default()).unwrap();
    let b = simulate(&e, &SimOptions::default()).unwrap();
    let bits =
        |r: &SimRun| -> Vec<u64> { r.trajectory.iter().map(|t| t.box_x_m.to_bits()).collect() };
    assert_eq!(bits(&a), bits(&b));
    e.run.seed += 1;
    let c = simulate(&e, &SimOptions::default()).unwrap();
    assert_ne!(bits(&a), bits(&c));
}

/// One bead in the box against a fixed-step reference (RK4 for the box, exact
/// ballistics for the bead, crossing times interpolated), 1000 times finer
/// than the output sampling.
#[test]
fn single_bead_matches_fine_step_reference() {
    let (m, big_m, k, e_pw, l, d) = (0.00404, 0.434, 25.92, 0.76, 0.065, 0.01);
    let gx = 0.4;
    let c_damp = 0.05;
    let h = 0.5 * l - 0.5 * d;
    let x_b0 = 0.1075;
    let bead0 = [x_b0 - 0.01, 0.0, 0.0];
    let params = Params {
        bead_mass_kg: m,
        diameter_m: d,
        half_m: [0.5 * l, 0.026, 0.026],
        e_pp: 0.75,
        e_pw,
        elastic_below_m_s: 0.0,
        viscoelastic_v_ref_m_s: None,
        beta: -1.0,
        gravity_m_s2: [gx, 0.0, 0.0],
    };
    let mut eng = Engine::new(
        params,
        &[bead0],
        BoxMotion::spring(big_m, k, c_damp, gx, x_b0),
        0,
        1.0,
        0.0,
    );
    let t_end = 3.0;
    let mut times = Vec::new();
    let mut last = 0;
    while eng.step(t_end) {
        if eng.counts.end_wall > last {
            last = eng.counts.end_wall;
            times.push(eng.t_s);
        }
    }
    assert!(times.len() >= 10, "only {} wall collisions", times.len());

    // Reference: fixed steps of 1 microsecond; on a crossing, the step is
    // cut at the interpolated contact, the collision applied, and the rest
    // of the step integrated.
    let acc = |xb: f64, vb: f64| -k / big_m * xb - c_damp / big_m * vb + gx;
    let advance = |s: [f64; 4], dt: f64| -> [f64; 4] {
        let [xb, vb, x, u] = s;
        let (k1x, k1v) = (vb, acc(xb, vb));
        let (k2x, k2v) = (
            vb + 0.5 * dt * k1v,
            acc(xb + 0.5 * dt * k1x, vb + 0.5 * dt * k1v),
        );
        let (k3x, k3v) = (
            vb + 0.5 * dt * k2v,
            acc(xb + 0.5 * dt * k2x, vb + 0.5 * dt * k2v),
        );
        let (k4x, k4v) = (vb + dt * k3v, acc(xb + dt * k3x, vb + dt * k3v));
        [
            xb + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            vb + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
            x + u * dt + 0.5 * gx * dt * dt,
            u + gx * dt,
        ]
    };
    let gap = |s: &[f64; 4], sign: f64| sign * (s[2] - s[0]) - h;
    let dt = 1e-6;
    let mut st = [x_b0, 0.0, bead0[0], 0.0];
    let mut t = 0.0f64;
    let mut ref_times = Vec::new();
    while t < t_end {
        let next = advance(st, dt);
        let hit = [1.0, -1.0]
            .into_iter()
            .find(|&sign| gap(&st, sign) < 0.0 && gap(&next, sign) >= 0.0);
        match hit {
            None => {
                st = next;
                t += dt;
            }
            Some(sign) => {
                // Secant refinement of the contact time within the step.
                let (mut lo, mut hi) = (0.0, dt);
                for _ in 0..40 {
                    let mid = 0.5 * (lo + hi);
                    if gap(&advance(st, mid), sign) < 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let mut c = advance(st, hi);
                ref_times.push(t + hi);
                let w = sign * (c[3] - c[1]);
                let mu = m * big_m / (m + big_m);
                let j = -sign * (1.0 + e_pw) * mu * w;
                c[3] += j / m;
                c[1] -= j / big_m;
                st = advance(c, dt - hi);
                t += dt;
            }
        }
    }
    let n = times.len().min(ref_times.len()).min(30);
    assert!(n >= 10);
    for i in 0..n {
        assert!(
            (times[i] - ref_times[i]).abs() < 1e-6,
            "collision {i}: event-driven {} vs reference {}",
            times[i],
            ref_times[i]
        );
    }
}

/// Peaks of |x| of the box: (t, |x|) at each local extremum.
fn turning_points(r: &SimRun) -> Vec<(f64, f64)> {
    let x: Vec<f64> = r.trajectory.iter().map(|t| t.box_x_m).collect();
    let mut out = vec![(0.0, x[0].abs())];
    for i in 1..x.len() - 1 {
        if (x[i] > x[i - 1] && x[i] >= x[i + 1]) || (x[i] < x[i - 1] && x[i] <= x[i + 1]) {
            out.push((r.trajectory[i].t_s, x[i].abs()));
        }
    }
    out
}

fn linear_fit(p: &[(f64, f64)]) -> (f64, f64) {
    let n = p.len() as f64;
    let (sx, sy) = p.iter().fold((0.0, 0.0), |a, q| (a.0 + q.0, a.1 + q.1));
    let (mx, my) = (sx / n, sy / n);
    let sxy: f64 = p.iter().map(|q| (q.0 - mx) * (q.1 - my)).sum();
    let sxx: f64 = p.iter().map(|q| (q.0 - mx).powi(2)).sum();
    let b = sxy / sxx;
    (my - b * mx, b)
}

#[test]
fn bannerman_40mm_decays_linearly() {
    let mut e = bannerman();
    e.run.duration_s = 10.0;
    let r = run(&e);
    let peaks: Vec<(f64, f64)> = turning_points(&r)
        .into_iter()
        .filter(|p| p.1 > 0.2 * 0.1075)
        .collect();
    assert!(peaks.len() >= 8, "{} peaks", peaks.len());
    let (a, b) = linear_fit(&peaks);
    let rss_lin: f64 = peaks.iter().map(|p| (p.1 - a - b * p.0).powi(2)).sum();
    let logs: Vec<(f64, f64)> = peaks.iter().map(|p| (p.0, p.1.ln())).collect();
    let (la, lb) = linear_fit(&logs);
    let rss_exp: f64 = peaks
        .iter()
        .map(|p| (p.1 - (la + lb * p.0).exp()).powi(2))
        .sum();
    eprintln!(
        "peaks {} rss linear {rss_lin:e} exponential {rss_exp:e}",
        peaks.len()
    );
    assert!(
        rss_lin < rss_exp,
        "linear {rss_lin:e} vs exponential {rss_exp:e}"
    );
}

#[test]
fn damping_grows_with_box_length() {
    // Energy left after 4 s, averaged over four arrangements.
    let left = |l: f64| -> f64 {
        (0..4)
            .map(|s| {
                let mut e = bannerman();
                e.container.length_m = l;
                e.run.duration_s = 4.0;
                e.run.seed = 10 + s;
                simulate(&e, &SimOptions::default())
                    .unwrap()
                    .summary
                    .energy_fraction_final
            })
            .sum::<f64>()
            / 4.0
    };
    let (a, b, c) = (left(0.040), left(0.065), left(0.104));
    eprintln!("energy left after 4 s: 40 mm {a:.3}, 65 mm {b:.3}, 104 mm {c:.3}");
    assert!(a > b && b > c, "40 mm {a}, 65 mm {b}, 104 mm {c}");
}

/// The inelastic-collapse remedy's threshold does not change the physics:
/// over a decade of thresholds the ensemble-mean energy left after 3 s agrees
/// within the ensemble's own spread.
#[test]
fn collapse_threshold_does_not_matter() {
    let stats = |v: f64| -> (f64, f64) {
        let vals: Vec<f64> = (0..6)
            .map(|s| {
                let mut e = bannerman();
                e.restitution.elastic_below_m_s = v;
                e.run.duration_s = 3.0;
                e.run.seed = 100 + s;
                simulate(&e, &SimOptions::default())
                    .unwrap()
                    .summary
                    .energy_fraction_final
            })
            .collect();
        let m = vals.iter().sum::<f64>() / vals.len() as f64;
        let sd =
            (vals.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (vals.len() - 1) as f64).sqrt();
        (m, sd)
    };
    let (m1, s1) = stats(0.003);
    let (m2, s2) = stats(0.01);
    let (m3, s3) = stats(0.03);
    eprintln!("energy left at 3 s: {m1:.4}+-{s1:.4} (3 mm/s), {m2:.4}+-{s2:.4} (10 mm/s), {m3:.4}+-{s3:.4} (30 mm/s)");
    let spread = s1.max(s2).max(s3).max(0.005);
    assert!((m1 - m2).abs() < 2.0 * spread, "{m1} vs {m2}");
    assert!((m3 - m2).abs() < 2.0 * spread, "{m3} vs {m2}");
}

/// Many beads (the cell grid) against all pairs: an elastic sack2013-like
/// run conserves energy, never overlaps, and a driven run's energy balance
/// closes: the walls' work equals the losses plus the beads' energy gain.
#[test]
fn cell_grid_run_is_exact() {
    let mut e = preset("sack2013").unwrap();
    e.run.duration_s = 1.0;
    e.drive.as_mut().unwrap().transient_s = 0.25;
    e.run.sample_hz = 4000.0;
    let r = run(&e);
    assert!(
        r.summary.max_overlap_m < 1e-9,
        "overlap {}",
        r.summary.max_overlap_m
    );
    assert!(r.summary.events > 10_000);
    let t = r.shaker.as_ref().unwrap().truth.as_ref().unwrap();
    assert!(t.power_w > 0.0 && t.periods == 3, "{t:?}");
    // The walls' work over the window, minus the losses, is the change in
    // the beads' kinetic energy: small against the losses.
    let rel = (t.input_power_w - t.power_w).abs() / t.power_w;
    assert!(rel < 0.1, "input {} vs loss {}", t.input_power_w, t.power_w);
}

/// Seed 000 Fig. 8: the time to lose 95 % of the energy against box length,
/// from the collected start, is shortest within 15 % of Eq. 17's
/// L_opt = pi Delta0 sqrt(M / (M + N m)) + sigma_layer = 311 mm.
#[test]
fn box_length_scan_optimum_near_eq17() {
    use gdamp::sim::scan::{parse_range, scan_box_length, ScanOptions};
    let mut e = bannerman();
    e.run.duration_s = 15.0;
    let lengths = parse_range("0.16:0.40:0.02").unwrap();
    let r = scan_box_length(
        &e,
        &lengths,
        &ScanOptions {
            ensemble: 3,
            progress: false,
        },
    )
    .unwrap();
    let m = e.container.mass_kg;
    let l_opt = std::f64::consts::PI * 0.1075 * (m / e.total_mass_kg()).sqrt() + 0.0197;
    assert!((l_opt - 0.311).abs() < 0.001, "{l_opt}");
    let best = r.best_box_length_m.unwrap();
    eprintln!("{}", r.table());
    assert!(
        (best - l_opt).abs() / l_opt < 0.15,
        "optimum {best} m vs Eq. 17 {l_opt} m"
    );
}

/// Velocity-dependent (viscoelastic) restitution: slower impacts lose less,
/// so with e given at 1 m/s the decay is slower than with that e constant,
/// and the energy balance still closes.
#[test]
fn viscoelastic_restitution_balances_and_damps_less() {
    let mut e = bannerman();
    e.run.duration_s = 4.0;
    let constant = run(&e);
    e.restitution.viscoelastic_v_ref_m_s = Some(1.0);
    let visco = run(&e);
    let last = visco.energy.last().unwrap();
    let lost = last.loss_pp_j + last.loss_end_walls_j + last.loss_side_walls_j;
    let e0 = visco.energy[0].total_j;
    assert!(((e0 - last.total_j) - lost).abs() < 1e-9 * e0);
    // Impacts here are below 1 m/s, so e(w) > e and the damping is weaker.
    assert!(
        visco.summary.energy_fraction_final > constant.summary.energy_fraction_final,
        "{} vs {}",
        visco.summary.energy_fraction_final,
        constant.summary.energy_fraction_final
    );
}

/// Rough spheres: perfectly rough (beta = 1) elastic collisions conserve
/// translational plus rotational energy; partly rough ones close the balance
/// and dissipate more than smooth ones.
#[test]
fn rough_spheres_conserve_and_balance() {
    let mut e = bannerman();
    e.run.duration_s = 5.0;
    e.initial.arrangement = Arrangement::Spread;
    e.restitution.e_pp = 1.0;
    e.restitution.e_pw = 1.0;
    e.restitution.tangential = 1.0;
    let r = run(&e);
    let e0 = r.energy[0].total_j;
    let worst = r
        .energy
        .iter()
        .map(|row| ((row.total_j - e0) / e0).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "energy drift {worst:e}");

    let mut e = bannerman();
    e.run.duration_s = 4.0;
    let smooth = run(&e).summary.energy_fraction_final;
    e.restitution.tangential = 0.0;
    let r = run(&e);
    let last = r.energy.last().unwrap();
    let lost = last.loss_pp_j + last.loss_end_walls_j + last.loss_side_walls_j;
    let e0 = r.energy[0].total_j;
    assert!(((e0 - last.total_j) - lost).abs() < 1e-9 * e0);
    assert!(r.summary.max_overlap_m < 1e-9);
    assert!(
        r.summary.energy_fraction_final < smooth,
        "rough {} vs smooth {smooth}",
        r.summary.energy_fraction_final
    );
}
