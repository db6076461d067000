//! The nonlinear and anchor-driven spring (`spring.cubic_n_m3`,
//! `spring.anchor_amplitude_m`, `spring.anchor_freq_hz`) against slow fixed-step
//! references and analytic results: trajectories, the Duffing period shift,
//! conservation and balance laws, and collision times with a bead. Sizes are
//! the bannerman2011 preset's (k = 25.92 N/m, M = 0.434 kg, Delta0 = 0.1075 m).

use gdamp::config::{preset, Arrangement, Experiment};
use gdamp::sim::engine::{Engine, Params};
use gdamp::sim::motion::{BoxMotion, SpringExtras};
use gdamp::sim::{simulate, write_run, SimOptions, SimRun};
use std::f64::consts::{PI, TAU};
use std::process::Command;

const M: f64 = 0.434;
const DELTA0: f64 = 0.1075;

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

/// The box's acceleration, M x'' = -k s - k3 s^3 - c v + M g, s = x - U sin(w t).
#[derive(Clone, Copy)]
struct Spring {
    k: f64,
    k3: f64,
    c: f64,
    g: f64,
    u: f64,
    w: f64,
}

impl Spring {
    fn acc(&self, t: f64, x: f64, v: f64) -> f64 {
        let s = x - self.u * (self.w * t).sin();
        (-self.k * s - self.k3 * s * s * s - self.c * v) / M + self.g
    }

    /// One classical RK4 step of the box alone from (t, x, v).
    fn rk4(&self, t: f64, x: f64, v: f64, dt: f64) -> (f64, f64) {
        let (k1x, k1v) = (v, self.acc(t, x, v));
        let h = 0.5 * dt;
        let (k2x, k2v) = (v + h * k1v, self.acc(t + h, x + h * k1x, v + h * k1v));
        let (k3x, k3v) = (v + h * k2v, self.acc(t + h, x + h * k2x, v + h * k2v));
        let (k4x, k4v) = (v + dt * k3v, self.acc(t + dt, x + dt * k3x, v + dt * k3v));
        (
            x + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
        )
    }
}

/// Upward zero crossings of the box position, linearly interpolated.
fn up_crossings(r: &SimRun) -> Vec<f64> {
    r.trajectory
        .windows(2)
        .filter(|w| w[0].box_x_m < 0.0 && w[1].box_x_m >= 0.0)
        .map(|w| {
            let f = -w[0].box_x_m / (w[1].box_x_m - w[0].box_x_m);
            w[0].t_s + f * (w[1].t_s - w[0].t_s)
        })
        .collect()
}

/// The exact period of M x'' = -k x - k3 x^3 at amplitude A: with
/// x = A sin(theta), T = 4 \int_0^{pi/2} dtheta / sqrt((k + k3 A^2 (1 + sin^2 theta) / 2) / M),
/// a smooth integrand (Simpson's rule).
fn duffing_period(k: f64, k3: f64, a: f64) -> f64 {
    let f = |th: f64| 1.0 / ((k + 0.5 * k3 * a * a * (1.0 + th.sin().powi(2))) / M).sqrt();
    let n = 2000;
    let h = 0.5 * PI / n as f64;
    let mut sum = f(0.0) + f(0.5 * PI);
    for i in 1..n {
        sum += f(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    4.0 * sum * h / 3.0
}

/// Empty box with the cubic term: the event-driven run's positions against
/// RK4 at 1 us over 10 s, and its period against the exact one and the
/// Duffing formula dw/w = 3 k3 A^2 / (8 k), whose error is O(eps^2),
/// eps = k3 A^2 / k (the next term is -15/256 eps^2).
#[test]
fn empty_box_cubic_matches_reference_and_duffing_shift() {
    for k3 in [150.0, -150.0] {
        let mut e = bannerman();
        e.particles.n = 0;
        e.spring.cubic_n_m3 = k3;
        e.run.duration_s = 10.0;
        let r = run(&e);
        let k = e.spring_k_n_m();
        assert!((k - 25.92).abs() < 0.01);
        let spring = Spring {
            k,
            k3,
            c: 0.0,
            g: 0.0,
            u: 0.0,
            w: 0.0,
        };
        let (mut x, mut v) = (DELTA0, 0.0);
        let dt = 1e-6;
        let per_sample = 1000;
        let mut worst: f64 = 0.0;
        for (i, row) in r.trajectory.iter().enumerate() {
            if i > 0 {
                for j in 0..per_sample {
                    let t = ((i - 1) * per_sample + j) as f64 * dt;
                    (x, v) = spring.rk4(t, x, v, dt);
                }
            }
            worst = worst.max((row.box_x_m - x).abs());
        }
        assert!(r.trajectory.len() == 10_001);
        let ups = up_crossings(&r);
        assert!(ups.len() >= 10, "{} crossings", ups.len());
        let period = (ups[ups.len() - 1] - ups[0]) / (ups.len() - 1) as f64;
        let t_lin = TAU / (k / M).sqrt();
        let exact = duffing_period(k, k3, DELTA0);
        let eps = k3 * DELTA0 * DELTA0 / k;
        let shift = t_lin / period - 1.0;
        let formula = 3.0 * eps / 8.0;
        eprintln!(
            "k3 = {k3}: |x - x_rk4| <= {worst:.2e} m; period {period:.9} s (exact {exact:.9}, linear {t_lin:.6}); \
             dw/w = {shift:.6} vs 3 eps/8 = {formula:.6} (eps^2 = {:.2e})",
            eps * eps
        );
        assert!(worst < 1e-7, "k3 = {k3}: position error {worst:e} m");
        assert!(
            (period - exact).abs() < 1e-6 * exact,
            "k3 = {k3}: period {period} vs exact {exact}"
        );
        // First order right, and the residual is the second-order term.
        assert!(shift.abs() > 0.02 && shift.signum() == k3.signum());
        assert!(
            (shift - formula).abs() < 0.1 * eps * eps,
            "k3 = {k3}: shift {shift} vs Duffing {formula}"
        );
        // ... and the Lindstedt second-order term -15 eps^2 / 256 closes most of the rest.
        let second = formula - 15.0 * eps * eps / 256.0;
        assert!((shift - second).abs() < 0.5 * (shift - formula).abs());
    }
}

/// The balance every run must close: E(0) - E(t) = collision losses +
/// dashpot - anchor work, as a fraction of E(0), worst over the samples.
fn balance_error(r: &SimRun) -> f64 {
    let e0 = r.energy[0].total_j;
    r.energy
        .iter()
        .map(|row| {
            let lost =
                row.loss_pp_j + row.loss_end_walls_j + row.loss_side_walls_j + row.loss_dashpot_j
                    - row.work_anchor_j;
            ((e0 - row.total_j) - lost).abs() / e0
        })
        .fold(0.0, f64::max)
}

/// Box + bead momentum changes only by the spring, dashpot and gravity
/// impulse; error relative to the scale M_tot Delta0 w.
fn momentum_error(r: &SimRun, e: &Experiment) -> f64 {
    let p0 = r.momentum_x[0];
    let scale = e.total_mass_kg() * DELTA0 * TAU * 1.06;
    r.momentum_x
        .iter()
        .zip(&r.external_impulse_x)
        .map(|(p, j)| (p - p0 - j).abs() / scale)
        .fold(0.0, f64::max)
}

/// With beads and e = 1, energy including the quartic spring energy is
/// conserved (with an anchor: energy minus the anchor's work); momentum
/// balances; no overlap.
#[test]
fn elastic_beads_conserve_energy_with_cubic_spring() {
    for (k3, u, fa, c, g, initial) in [
        (150.0, 0.0, 0.0, 0.0, 0.0, Arrangement::Collected),
        (-150.0, 0.0, 0.0, 0.0, 0.0, Arrangement::Spread),
        (150.0, 0.0, 0.0, 0.03, 0.3, Arrangement::Collected),
        (-150.0, 0.002, 1.7, 0.0, 0.0, Arrangement::Collected),
    ] {
        let mut e = bannerman();
        e.spring.cubic_n_m3 = k3;
        e.spring.anchor_amplitude_m = u;
        e.spring.anchor_freq_hz = fa;
        e.spring.damping_n_s_m = c;
        e.gravity_m_s2 = [g, 0.0, 0.0];
        e.restitution.e_pp = 1.0;
        e.restitution.e_pw = 1.0;
        e.initial.arrangement = initial;
        e.run.duration_s = 10.0;
        let r = run(&e);
        let drift = balance_error(&r);
        let last = r.energy.last().unwrap();
        let dp = momentum_error(&r, &e);
        eprintln!(
            "k3 {k3} U {u} c {c} g {g}: energy drift {drift:.2e}, momentum {dp:.2e}, events {}, \
             quartic share of spring energy at t=0 {:.3}, anchor work {:.3e} J",
            r.summary.events,
            0.25 * k3 * DELTA0.powi(4) / r.energy[0].spring_j,
            last.work_anchor_j
        );
        assert!(
            drift < 1e-9,
            "k3 {k3} U {u}: relative energy drift {drift:e}"
        );
        assert!(dp < 1e-9, "k3 {k3} U {u}: relative momentum error {dp:e}");
        assert!(r.summary.events > 1000, "{} events", r.summary.events);
        assert!(
            r.summary.max_overlap_m < 1e-9,
            "{}",
            r.summary.max_overlap_m
        );
        // The quartic term is in the spring energy (not just k x^2 / 2).
        let k = e.spring_k_n_m();
        let want = 0.5 * k * DELTA0 * DELTA0 + 0.25 * k3 * DELTA0.powi(4);
        assert!((r.energy[0].spring_j - want).abs() < 1e-15);
        if u != 0.0 {
            assert!(last.work_anchor_j.abs() > 1e-4, "{}", last.work_anchor_j);
        }
    }
}

/// With e < 1 the energy balance closes (losses, dashpot, anchor work).
#[test]
fn inelastic_balance_closes_with_cubic_spring_and_anchor() {
    for (l, k3, u, fa, c) in [
        (0.04, 150.0, 0.0, 0.0, 0.0),
        (0.104, -150.0, 0.0, 0.0, 0.0),
        (0.065, 150.0, 0.0, 0.0, 0.02),
        (0.04, 0.0, 0.002, 1.0, 0.0),
        (0.104, -150.0, 0.002, 3.0, 0.02),
    ] {
        let mut e = bannerman();
        e.container.length_m = l;
        e.spring.cubic_n_m3 = k3;
        e.spring.anchor_amplitude_m = u;
        e.spring.anchor_freq_hz = fa;
        e.spring.damping_n_s_m = c;
        e.run.duration_s = 10.0;
        let r = run(&e);
        let bal = balance_error(&r);
        let dp = momentum_error(&r, &e);
        eprintln!(
            "L {l} k3 {k3} U {u} f_a {fa} c {c}: balance {bal:.2e}, momentum {dp:.2e}, E_end/E0 {:.3}",
            r.summary.energy_fraction_final
        );
        assert!(
            bal < 1e-9,
            "L {l} k3 {k3} U {u}: energy balance off by {bal:e} of E0"
        );
        assert!(dp < 1e-9, "L {l} k3 {k3} U {u}: momentum off by {dp:e}");
        assert!(r.summary.max_overlap_m < 1e-9);
        let last = r.energy.last().unwrap();
        assert!(last.loss_pp_j > 0.0 && last.loss_end_walls_j > 0.0);
        assert!(r.summary.energy_fraction_final < 0.9);
    }
}

/// Wall-collision times of one bead in the box (event-driven) and of a
/// fixed-step reference: RK4 at 1 us for the box, exact ballistics for the
/// bead, each contact cut into the step by bisection (as in tests/sim.rs).
fn reference_wall_times(
    sp: Spring,
    m: f64,
    e_pw: f64,
    h: f64,
    x_b0: f64,
    bead0: f64,
    t_end: f64,
) -> Vec<f64> {
    let gx = sp.g;
    let big_m = M;
    // State: box x, box v, bead x, bead u, at time t.
    let advance = |s: [f64; 4], t: f64, dt: f64| -> [f64; 4] {
        let (xb, vb) = sp.rk4(t, s[0], s[1], dt);
        [
            xb,
            vb,
            s[2] + s[3] * dt + 0.5 * gx * dt * dt,
            s[3] + gx * dt,
        ]
    };
    let gap = |s: &[f64; 4], sign: f64| sign * (s[2] - s[0]) - h;
    let dt = 1e-6;
    let mut st = [x_b0, 0.0, bead0, 0.0];
    let mut out = Vec::new();
    let mut i = 0u64;
    while (i as f64) * dt < t_end {
        let t = i as f64 * dt;
        let next = advance(st, t, dt);
        let hit = [1.0, -1.0]
            .into_iter()
            .find(|&sign| gap(&st, sign) < 0.0 && gap(&next, sign) >= 0.0);
        match hit {
            None => st = next,
            Some(sign) => {
                let (mut lo, mut hi) = (0.0, dt);
                for _ in 0..40 {
                    let mid = 0.5 * (lo + hi);
                    if gap(&advance(st, t, mid), sign) < 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let mut c = advance(st, t, hi);
                out.push(t + hi);
                let w = sign * (c[3] - c[1]);
                let mu = m * big_m / (m + big_m);
                let j = -sign * (1.0 + e_pw) * mu * w;
                c[3] += j / m;
                c[1] -= j / big_m;
                st = advance(c, t + hi, dt - hi);
            }
        }
        i += 1;
    }
    out
}

#[test]
fn single_bead_matches_fine_step_reference_with_cubic_and_anchor() {
    let (m, e_pw, l, d) = (0.00404, 0.76, 0.065, 0.01);
    let h = 0.5 * l - 0.5 * d;
    let k = 25.92;
    for (k3, u, fa, c, gx) in [
        (150.0, 0.0, 0.0, 0.05, 0.4),
        (-150.0, 0.0, 0.0, 0.0, 0.0),
        (0.0, 0.002, 1.3, 0.0, 0.0),
        (-150.0, 0.002, 2.9, 0.05, -0.3),
    ] {
        let bead0 = [DELTA0 - 0.01, 0.0, 0.0];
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
        let extras = SpringExtras {
            cubic_n_m3: k3,
            anchor_amplitude_m: u,
            anchor_freq_hz: fa,
        };
        let motion = BoxMotion::spring_with(M, k, c, gx, DELTA0, &extras);
        assert!(matches!(motion, BoxMotion::Numeric(_)));
        let mut eng = Engine::new(params, &[bead0], motion, 0, 1.0, 0.0);
        let t_end = 3.0;
        let mut times = Vec::new();
        let mut last = 0;
        while eng.step(t_end) {
            if eng.counts.end_wall > last {
                last = eng.counts.end_wall;
                times.push(eng.t_s);
            }
        }
        let sp = Spring {
            k,
            k3,
            c,
            g: gx,
            u,
            w: TAU * fa,
        };
        let ref_times = reference_wall_times(sp, m, e_pw, h, DELTA0, bead0[0], t_end);
        let n = times.len().min(ref_times.len()).min(30);
        assert!(
            n >= 10,
            "only {} / {} collisions",
            times.len(),
            ref_times.len()
        );
        let worst = (0..n)
            .map(|i| (times[i] - ref_times[i]).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "k3 {k3} U {u} f_a {fa}: {n} wall collisions, worst time difference {worst:.2e} s"
        );
        for i in 0..n {
            assert!(
                (times[i] - ref_times[i]).abs() < 1e-6,
                "k3 {k3} U {u}: collision {i}: event-driven {} vs reference {}",
                times[i],
                ref_times[i]
            );
        }
    }
}

/// An empty box at rest on a linear spring whose anchor moves: the forced
/// response against the analytic solution, near and at resonance, and the
/// energy balance with the anchor's work (with and without a dashpot).
#[test]
fn anchor_drives_empty_box_near_resonance() {
    let u = 0.002;
    for (fa, c) in [(1.1, 0.0), (1.23, 0.0), (1.23, 0.01)] {
        let mut e = bannerman();
        e.particles.n = 0;
        e.initial.amplitude_m = 0.0;
        e.spring.anchor_amplitude_m = u;
        e.spring.anchor_freq_hz = fa;
        e.spring.damping_n_s_m = c;
        e.run.duration_s = 10.0;
        let r = run(&e);
        let w0 = (e.spring_k_n_m() / M).sqrt();
        let w = TAU * fa;
        let peak = r
            .trajectory
            .iter()
            .map(|row| row.box_x_m.abs())
            .fold(0.0, f64::max);
        let bal = balance_error_abs(&r);
        if c == 0.0 {
            // x'' + w0^2 x = w0^2 U sin(w t), x(0) = x'(0) = 0.
            let exact = |t: f64| {
                if (w - w0).abs() < 1e-9 * w0 {
                    0.5 * u * ((w * t).sin() - w * t * (w * t).cos())
                } else {
                    u * w0 * w0 / (w0 * w0 - w * w) * ((w * t).sin() - w / w0 * (w0 * t).sin())
                }
            };
            // The preset's f0 = 1.23 Hz is exact resonance for fa = 1.23.
            let worst = r
                .trajectory
                .iter()
                .map(|row| (row.box_x_m - exact(row.t_s)).abs())
                .fold(0.0, f64::max);
            eprintln!(
                "anchor {fa} Hz: peak |x| {peak:.4} m ({:.1} U), |x - analytic| <= {worst:.2e} m, balance {bal:.2e} J",
                peak / u
            );
            assert!(
                worst < 1e-9,
                "f_a {fa}: {worst:e} m from the analytic response"
            );
        } else {
            eprintln!("anchor {fa} Hz, c {c}: peak |x| {peak:.4} m, balance {bal:.2e} J");
        }
        // The response far exceeds the anchor's own motion (the linear
        // gain is 5 at 1.1 Hz and grows as w t / 2 at resonance).
        let gain = if fa == 1.1 { 8.0 } else { 20.0 };
        assert!(peak > gain * u, "f_a {fa}: peak {peak}");
        let last = r.energy.last().unwrap();
        assert!(last.work_anchor_j > 1e-3, "{}", last.work_anchor_j);
        assert!(bal < 1e-9 * last.work_anchor_j, "balance off by {bal:e} J");
    }
}

/// As `balance_error`, in joules (E(0) is zero for a box released at rest at 0).
fn balance_error_abs(r: &SimRun) -> f64 {
    let e0 = r.energy[0].total_j;
    r.energy
        .iter()
        .map(|row| {
            let lost =
                row.loss_pp_j + row.loss_end_walls_j + row.loss_side_walls_j + row.loss_dashpot_j
                    - row.work_anchor_j;
            ((e0 - row.total_j) - lost).abs()
        })
        .fold(0.0, f64::max)
}

/// Zero extras select the closed form; files without the new keys parse;
/// bad values name their key.
#[test]
fn config_defaults_and_validation() {
    assert!(matches!(
        BoxMotion::spring_with(M, 25.92, 0.0, 0.0, DELTA0, &SpringExtras::default()),
        BoxMotion::Spring(_)
    ));
    let text: String = bannerman()
        .to_toml()
        .lines()
        .filter(|l| !l.starts_with("cubic_n_m3") && !l.starts_with("anchor_"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(!text.contains("cubic"));
    let e = Experiment::from_toml(&text).unwrap();
    assert_eq!(e.spring.cubic_n_m3, 0.0);
    assert_eq!(e.spring.anchor_amplitude_m, 0.0);
    assert_eq!(e.spring.anchor_freq_hz, 0.0);

    let bad = |f: &dyn Fn(&mut Experiment), needle: &str| {
        let mut e = bannerman();
        f(&mut e);
        let msg = e.validate().unwrap_err().to_string();
        assert!(msg.contains(needle), "{msg}");
    };
    // k + 3 k3 x^2 = 0 at 76 mm < Delta0.
    bad(&|e| e.spring.cubic_n_m3 = -1500.0, "spring.cubic_n_m3");
    bad(&|e| e.spring.cubic_n_m3 = f64::NAN, "spring.cubic_n_m3");
    bad(
        &|e| e.spring.anchor_amplitude_m = 0.002,
        "spring.anchor_freq_hz",
    );
    bad(&|e| e.spring.anchor_freq_hz = -1.0, "spring.anchor_freq_hz");
    bad(
        &|e| e.spring.anchor_amplitude_m = f64::INFINITY,
        "spring.anchor_amplitude_m",
    );
    let mut e = bannerman();
    e.spring.cubic_n_m3 = -150.0;
    e.spring.anchor_amplitude_m = 0.002;
    e.spring.anchor_freq_hz = 3.0;
    e.validate().unwrap();
}

/// A softening spring that passes the static check but is pumped past its
/// stable range by a resonant anchor: a clear error, not a hang or a panic.
#[test]
fn resonant_anchor_on_softening_spring_errors() {
    let mut e = bannerman();
    e.particles.n = 0;
    e.initial.amplitude_m = 0.0;
    e.spring.cubic_n_m3 = -1500.0;
    e.spring.anchor_amplitude_m = 0.01;
    e.spring.anchor_freq_hz = 1.2;
    e.run.duration_s = 20.0;
    e.validate().unwrap();
    let err = simulate(&e, &SimOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("spring.cubic_n_m3") && err.contains("k + 3 k3"),
        "{err}"
    );
}

fn gdamp(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gdamp"))
        .args(args)
        .output()
        .unwrap()
}

/// The flags reach the run; `energy.csv` gains `work_anchor_j` only with a
/// moving anchor; bad values exit 2 naming the key.
#[test]
fn cli_flags_and_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = gdamp(&[
        "simulate",
        "--preset",
        "bannerman2011",
        "--spring-cubic-n-m3",
        "-150",
        "--anchor-amplitude-m",
        "0.002",
        "--anchor-freq-hz",
        "1.5",
        "--duration-s",
        "1",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let head = std::fs::read_to_string(out.join("energy.csv")).unwrap();
    assert!(
        head.lines()
            .next()
            .unwrap()
            .ends_with(",loss_dashpot_j,work_anchor_j"),
        "{}",
        head.lines().next().unwrap()
    );
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    let spring = &info["experiment"]["spring"];
    assert_eq!(spring["cubic_n_m3"], -150.0);
    assert_eq!(spring["anchor_amplitude_m"], 0.002);
    assert_eq!(spring["anchor_freq_hz"], 1.5);

    // Without the anchor: the unchanged header.
    let mut e = bannerman();
    e.spring.cubic_n_m3 = 100.0;
    e.run.duration_s = 0.5;
    let r = simulate(&e, &SimOptions::default()).unwrap();
    let out2 = dir.path().join("cubic");
    write_run(&r, &e, &out2).unwrap();
    let head = std::fs::read_to_string(out2.join("energy.csv")).unwrap();
    assert!(head.lines().next().unwrap().ends_with(",loss_dashpot_j"));

    for (args, needle) in [
        (vec!["--spring-cubic-n-m3", "-1500"], "spring.cubic_n_m3"),
        (
            vec!["--anchor-amplitude-m", "0.002"],
            "spring.anchor_freq_hz",
        ),
        (vec!["--anchor-freq-hz", "-2"], "spring.anchor_freq_hz"),
    ] {
        let mut all = vec![
            "simulate",
            "--preset",
            "bannerman2011",
            "--duration-s",
            "0.1",
        ];
        all.extend(args);
        let o = gdamp(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(needle) && !err.contains("panicked"), "{err}");
    }
}
