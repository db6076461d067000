//! The friction fit on the simulator's seed-000 runs (preset bannerman2011).
//!
//! Seed 000 reports that the non-optimal boxes (40, 65, 104 mm; optimum
//! 311 mm) decay like a friction-damped oscillator, and compares dampers by
//! mu M_tot. Here: 10 s runs, fitted through the library.

use gdamp::config::preset;
use gdamp::friction::{fit_friction, FrictionFit, FrictionOptions};
use gdamp::sim::{simulate, SimOptions};

fn run(l_m: f64) -> (FrictionFit, f64) {
    let mut exp = preset("bannerman2011").unwrap();
    exp.container.length_m = l_m;
    exp.run.duration_s = 10.0;
    let run = simulate(&exp, &SimOptions::default()).unwrap();
    let t: Vec<f64> = run.trajectory.iter().map(|r| r.t_s).collect();
    let x: Vec<f64> = run.trajectory.iter().map(|r| r.box_x_m).collect();
    let mut opts = FrictionOptions::new(exp.spring_k_n_m());
    opts.total_mass_kg = Some(exp.total_mass_kg());
    let fit = fit_friction(&t, &x, &opts).unwrap();
    // Damping measure independent of the fit: energy lost by t = 4 s.
    let e0 = run.energy[0].total_j;
    let e4 = run.energy.iter().find(|e| e.t_s >= 4.0).unwrap().total_j;
    (fit, 1.0 - e4 / e0)
}

fn bic(fit: &FrictionFit, name: &str) -> f64 {
    fit.models.iter().find(|m| m.name == name).unwrap().bic
}

#[test]
fn bannerman_boxes_decay_like_friction_and_mu_follows_the_damping() {
    let mut results = Vec::new();
    for l in [0.040, 0.065, 0.104] {
        let (fit, lost) = run(l);
        println!(
            "L = {:.0} mm: mu M_tot = {:.4} N, mu = {:.4} m/s^2, energy lost by 4 s {:.3}, best {}, BIC coulomb {:.1} viscous {:.1} both {:.1}, valid until {:.2} s, fitted to {:.2} s",
            l * 1e3,
            fit.mu_m_tot_n,
            fit.mu_m_s2.unwrap(),
            lost,
            fit.best_model,
            bic(&fit, "coulomb"),
            bic(&fit, "viscous"),
            bic(&fit, "coulomb+viscous"),
            fit.valid_until_s,
            fit.fit_until_s
        );
        // Friction-like, not viscous: Coulomb beats the exponential decay for the
        // 40 and 65 mm boxes. Not asserted at 104 mm: there the simulated losses
        // per half period shrink from 17 to 8 mm within 4 s, and (as measured)
        // viscous and coulomb+viscous fit better than coulomb.
        if l < 0.1 {
            assert!(bic(&fit, "coulomb") < bic(&fit, "viscous"), "L = {l}");
        }
        // Eq. 19 (n = 3) and the Coulomb fit (whole decay) agree on the friction within
        // 15 % where the decay is friction-like: the first half periods lose a little
        // more than the later ones (measured: 8 % at 40 mm, 2.5 % at 65 mm; 19 % at 104 mm).
        let fc = fit
            .models
            .iter()
            .find(|m| m.name == "coulomb")
            .unwrap()
            .params["friction_n"];
        println!("  coulomb fit friction_n {fc:.4} N");
        assert!(
            l > 0.1 || (fc / fit.mu_m_tot_n - 1.0).abs() < 0.15,
            "L = {l}: fit {fc} vs Eq. 19 {}",
            fit.mu_m_tot_n
        );
        results.push((fit, lost));
    }
    // The 40 mm box, the most linear decay, picks the Coulomb model outright.
    assert_eq!(results[0].0.best_model, "coulomb");
    // mu M_tot is ordered as the damping (energy lost) is.
    for w in results.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        assert_eq!(
            a.1 < b.1,
            a.0.mu_m_tot_n < b.0.mu_m_tot_n,
            "damping {} {} vs mu {} {}",
            a.1,
            b.1,
            a.0.mu_m_tot_n,
            b.0.mu_m_tot_n
        );
    }
}
