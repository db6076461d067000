//! Simulates the seed-000 damper (preset bannerman2011) at the box lengths
//! of the paper and fits the effective friction of each decay.
//!
//! ```text
//! cargo run --profile test --example simulate_and_fit [-- SECONDS [PLOT_DIR]]
//! ```
//!
//! Prints, per box length, Eq. 19's mu M_tot at n = 3, each model's RMS and
//! BIC, the chosen model and where it stops describing the data; with a
//! PLOT_DIR also writes `fit_<L>mm.png` there.

use gdamp::config::preset;
use gdamp::friction::{fit_friction, plot::plot_fit, FrictionOptions};
use gdamp::sim::{simulate, SimOptions};

fn main() -> gdamp::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let duration: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let plot_dir = args.get(2);
    for l_m in [0.040, 0.065, 0.104] {
        let l_mm = (l_m * 1e3f64).round();
        let mut exp = preset("bannerman2011")?;
        exp.container.length_m = l_m;
        exp.run.duration_s = duration;
        let started = std::time::Instant::now();
        let run = simulate(&exp, &SimOptions::default())?;
        let sim_s = started.elapsed().as_secs_f64();
        let t: Vec<f64> = run.trajectory.iter().map(|r| r.t_s).collect();
        let x: Vec<f64> = run.trajectory.iter().map(|r| r.box_x_m).collect();
        let mut opts = FrictionOptions::new(exp.spring_k_n_m());
        opts.total_mass_kg = Some(exp.total_mass_kg());
        let started = std::time::Instant::now();
        let fit = fit_friction(&t, &x, &opts)?;
        println!(
            "L = {l_mm} mm (sim {sim_s:.1} s, fit {:.2} s): mu M_tot = {:.5} N, mu = {:.4} m/s^2, best {}, valid until {:.2} s, {} turning points",
            started.elapsed().as_secs_f64(),
            fit.mu_m_tot_n,
            fit.mu_m_s2.unwrap_or(f64::NAN),
            fit.best_model,
            fit.valid_until_s,
            fit.turning_points.len()
        );
        let per: Vec<String> = fit
            .per_peak
            .iter()
            .take(8)
            .map(|p| format!("{:.4}", p.mu_m_tot_n))
            .collect();
        println!("  Eq. 19 at n = 1..8: {}", per.join(" "));
        for m in &fit.models {
            println!(
                "  {:<16} rms {:.3e} m  bic {:>12.1}  friction_n {:>9.5}  damping_ratio {:>8.5}  ({})",
                m.name,
                m.rms_m,
                m.bic,
                m.params.get("friction_n").copied().unwrap_or(0.0),
                m.params.get("damping_ratio").copied().unwrap_or(0.0),
                m.stop_reason
            );
        }
        if let Some(dir) = plot_dir {
            plot_fit(format!("{dir}/fit_{l_mm}mm.png"), &t, &x, &fit)?;
        }
    }
    Ok(())
}
