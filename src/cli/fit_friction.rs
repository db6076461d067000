//! `gdamp fit-friction TRAJECTORY.csv`: effective friction from a free decay.

use super::experiment::ExperimentArgs;
use anyhow::{bail, Context};
use clap::Args;
use gdamp::friction::{self, FrictionOptions};
use std::path::PathBuf;

/// Effective friction (seed 000 Eq. 19) and Coulomb / viscous model fits of a
/// free-decay record.
///
/// The spring comes from `--k-n-m` (or `--spring-k-n-m`), or from
/// `--unloaded-hz` with `--box-mass-kg`, or from `--config`/`--preset` (whose
/// values the flags override). The mass M + N m, needed only for mu in m/s^2,
/// comes from `--box-mass-kg --particle-mass-kg --n-particles` or the experiment.
#[derive(Debug, Args)]
pub struct Cmd {
    /// CSV with a time column (`t_s` or `t`) and a displacement column.
    #[arg(value_name = "TRAJECTORY.csv")]
    pub input: PathBuf,
    /// Displacement column (default `box_x_m`, else `x`).
    #[arg(long, value_name = "NAME")]
    pub column: Option<String>,
    /// Spring constant k (N/m); the same as `--spring-k-n-m`.
    #[arg(long, value_name = "N_PER_M")]
    pub k_n_m: Option<f64>,
    /// Half periods after the release at which Eq. 19 is reported.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub peak: usize,
    /// Equilibrium position of the data (m); estimated from the turning points by default.
    #[arg(long, value_name = "M", allow_hyphen_values = true)]
    pub offset_m: Option<f64>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Draw data, models, turning points and residual (.png or .svg).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub exp: ExperimentArgs,
}

/// Spring constant and (optional) total mass from the flags.
fn physical(args: &Cmd) -> anyhow::Result<(f64, Option<f64>)> {
    let e = &args.exp;
    let k_flag = match (args.k_n_m, e.spring_k_n_m) {
        (Some(a), Some(b)) if (a - b).abs() > 1e-9 * a.abs().max(b.abs()) => {
            bail!("contradictory spring options: --k-n-m {a} but --spring-k-n-m {b}; give one")
        }
        (Some(a), _) | (None, Some(a)) => Some(a),
        (None, None) => None,
    };
    if let (Some(k), Some(f)) = (k_flag, e.unloaded_hz) {
        bail!(
            "contradictory spring options: --k-n-m {k} and --unloaded-hz {f} both set the spring; give one"
        );
    }
    if let Some(k) = k_flag {
        if !(k.is_finite() && k > 0.0) {
            bail!("--k-n-m must be a positive spring constant (N/m), got {k}");
        }
    }
    if !e.is_empty() {
        let mut e2 = e.clone();
        if k_flag.is_some() {
            e2.spring_k_n_m = k_flag;
        }
        let exp = e2.load(None).context("reading the experiment")?;
        return Ok((exp.spring_k_n_m(), Some(exp.total_mass_kg())));
    }
    // Masses from flags alone: all three together (or no beads at all).
    let m_tot = match (e.box_mass_kg, e.particle_mass_kg, e.n_particles) {
        (None, None, None) => None,
        (Some(m), Some(mp), Some(n)) => Some(m + n as f64 * mp),
        (Some(m), None, Some(0)) => Some(m),
        (m, mp, n) => {
            let have = [
                m.map(|_| "--box-mass-kg"),
                mp.map(|_| "--particle-mass-kg"),
                n.map(|_| "--n-particles"),
            ];
            let have: Vec<&str> = have.into_iter().flatten().collect();
            bail!(
                "incomplete mass options: got {}, expected --box-mass-kg, --particle-mass-kg and \
                 --n-particles together (or --config/--preset)",
                have.join(" and ")
            )
        }
    };
    if let Some(m) = m_tot {
        if !(m.is_finite() && m > 0.0) {
            bail!("the total mass from --box-mass-kg, --particle-mass-kg, --n-particles must be positive, got {m} kg");
        }
    }
    let k = match (k_flag, e.unloaded_hz, e.box_mass_kg) {
        (Some(k), _, _) => k,
        (None, Some(f), Some(m)) => m * (2.0 * std::f64::consts::PI * f).powi(2),
        (None, Some(_), None) => bail!("--unloaded-hz needs --box-mass-kg to give the spring constant"),
        (None, None, _) => bail!(
            "no spring constant: pass --k-n-m, or --unloaded-hz with --box-mass-kg, or --config FILE / --preset NAME"
        ),
    };
    Ok((k, m_tot))
}

pub fn run(args: Cmd) -> anyhow::Result<()> {
    let (k, m_tot) = physical(&args)?;
    let rec = friction::read_decay(&args.input, args.column.as_deref())?;
    let mut opts = FrictionOptions::new(k);
    opts.total_mass_kg = m_tot;
    opts.peak_index = args.peak;
    opts.offset_m = args.offset_m;
    let fit = friction::fit_friction(&rec.t_s, &rec.x_m, &opts)
        .with_context(|| format!("{}", args.input.display()))?;
    if let Some(path) = &args.plot {
        friction::plot::plot_fit(path, &rec.t_s, &rec.x_m, &fit)?;
    }
    if args.json {
        return super::print_json(&fit);
    }
    println!("{}: k = {k:.6} N/m, release at t = {:.6} s, Delta0 = {:.6e} m, offset {:.3e} m, noise {:.2e} m",
        args.input.display(), fit.t_release_s, fit.delta0_m, fit.offset_m, fit.noise_m);
    match fit.mu_m_s2 {
        Some(mu) => println!(
            "Eq. 19 at n = {}: mu M_tot = {:.6} N, mu = {:.6} m/s^2",
            fit.peak_index, fit.mu_m_tot_n, mu
        ),
        None => println!(
            "Eq. 19 at n = {}: mu M_tot = {:.6} N (no mass given: mu in m/s^2 not reported)",
            fit.peak_index, fit.mu_m_tot_n
        ),
    }
    println!();
    println!(
        "{:>4} {:>12} {:>14} {:>14}",
        "n", "t_s", "x_m", "mu_m_tot_n"
    );
    for p in &fit.per_peak {
        println!(
            "{:>4} {:>12.6} {:>14.6e} {:>14.6}",
            p.n, p.t_s, p.x_m, p.mu_m_tot_n
        );
    }
    println!();
    println!(
        "{:<16} {:>12} {:>14} {:>14}  {:<20} parameters (+- stderr)",
        "model", "rms_m", "aic", "bic", "stop"
    );
    for m in &fit.models {
        let params: Vec<String> = m
            .params
            .iter()
            .map(|(k, v)| {
                format!(
                    "{k} = {v:.6e} +- {:.1e}",
                    m.stderr.get(k).copied().unwrap_or(f64::NAN)
                )
            })
            .collect();
        println!(
            "{:<16} {:>12.4e} {:>14.1} {:>14.1}  {:<20} {}",
            m.name,
            m.rms_m,
            m.aic,
            m.bic,
            m.stop_reason.to_string(),
            params.join(", ")
        );
    }
    println!();
    println!(
        "best model (lowest BIC): {}; it describes the data until t = {:.3} s",
        fit.best_model, fit.valid_until_s
    );
    Ok(())
}
