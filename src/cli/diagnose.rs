//! `gdamp diagnose`: what the simulation gets wrong.
//!
//! Free decay: `gdamp diagnose MEASURED.csv --preset bannerman2011`.
//! Shaker: `gdamp diagnose --force F.csv --accel A.csv --preset sack2013`
//! (or `--batch DIR`), handled by [`super::diagnose_shaker`].

use super::diagnose_shaker::ShakerArgs;
use super::experiment::ExperimentArgs;
use anyhow::Context;
use clap::Args;
use gdamp::diagnose::catalogue::{Effect, CATALOGUE};
use gdamp::diagnose::{diagnose, DiagnoseOptions, Diagnosis};
use std::path::PathBuf;

/// Compare a measurement with an ensemble of simulations of the experiment,
/// name the physical cause of the difference, extend the model with it and
/// measure how much better it predicts.
#[derive(Debug, Args)]
#[command(mut_arg("seed", |a| a.help(
    "Seed of the ensemble's first member: member i has bead arrangement SEED + i [default: 1000]"
)))]
pub struct Cmd {
    /// Measured free-decay trajectory: CSV with `t_s` and `box_x_m`.
    #[arg(value_name = "MEASURED.csv")]
    pub measured: Option<PathBuf>,
    #[command(flatten)]
    pub shaker: ShakerArgs,
    /// Simulations per ensemble (bead arrangements or noise seeds).
    #[arg(long, value_name = "N", default_value_t = 12)]
    pub ensemble: usize,
    /// Fit these baseline parameters first, as the paper did (e_pp, e_pw).
    #[arg(long, value_name = "e_pp,e_pw", value_delimiter = ',')]
    pub fit: Vec<String>,
    /// Try only these catalogue entries (comma-separated; default all).
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    pub candidates: Vec<String>,
    /// Displacement column of MEASURED.csv (default `box_x_m`).
    #[arg(long, value_name = "NAME")]
    pub column: Option<String>,
    /// Print one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Write a Markdown report with plots into DIR.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    #[command(flatten)]
    pub exp: ExperimentArgs,
}

impl Cmd {
    /// The ensemble's first seed: the experiment flags' `--seed`, which here
    /// means the first member's arrangement (the measurement's is unknown).
    pub fn ensemble_seed(&self) -> u64 {
        self.exp.seed.unwrap_or(1000)
    }
}

/// Dispatches to the shaker diagnosis when force or acceleration records are given.
pub fn run(args: Cmd) -> anyhow::Result<()> {
    if args.shaker.is_requested() {
        return super::diagnose_shaker::run(&args);
    }
    let Some(path) = &args.measured else {
        anyhow::bail!(
            "no measurement given: pass MEASURED.csv (a free decay) or --force/--accel/--batch (a shaker test)"
        );
    };
    if args.exp.is_empty() {
        anyhow::bail!(
            "no experiment given: pass --config FILE or --preset NAME describing the measured damper"
        );
    }
    let exp = args.exp.load(None).context("reading the experiment")?;
    let record = gdamp::friction::read_decay(path, args.column.as_deref())?;
    let candidates = if args.candidates.is_empty() {
        CATALOGUE.to_vec()
    } else {
        args.candidates
            .iter()
            .map(|n| {
                Effect::from_name(n).ok_or_else(|| {
                    let names: Vec<&str> = CATALOGUE.iter().map(|e| e.name()).collect();
                    anyhow::anyhow!(
                        "--candidates: unknown `{n}`; expected one of {}",
                        names.join(", ")
                    )
                })
            })
            .collect::<anyhow::Result<Vec<_>>>()?
    };
    let opts = DiagnoseOptions {
        ensemble: args.ensemble,
        seed: args.ensemble_seed(),
        fit_baseline: args.fit.clone(),
        candidates,
        progress: !args.json,
        ..DiagnoseOptions::default()
    };
    let d =
        diagnose(&record, &exp, &opts).with_context(|| format!("diagnosing {}", path.display()))?;
    if let Some(dir) = &args.report {
        gdamp::diagnose::report::write_report(&d, dir, path)?;
    }
    if args.json {
        return super::print_json(&d);
    }
    print_summary(&d);
    if let Some(dir) = &args.report {
        println!("report: {}", dir.join("report.md").display());
    }
    Ok(())
}

fn print_summary(d: &Diagnosis) {
    let b = &d.baseline;
    println!(
        "baseline: feature error {:.2} (threshold {:.2}, {} members, noise {:.2e} m): {}",
        b.feature_error,
        b.threshold,
        b.ensemble,
        b.noise_m,
        if b.significant {
            "the measurement differs significantly"
        } else {
            "within the ensemble's spread"
        }
    );
    for (k, v) in &b.fitted {
        println!(
            "  fitted {k} = {v:.4} +- {:.4}",
            b.fitted_stderr.get(k).unwrap_or(&f64::NAN)
        );
    }
    println!("discrepancies (RMS z per feature group):");
    for x in &d.discrepancies {
        println!(
            "  {:<20} {:6.2} {}  {}",
            x.feature,
            x.rms_z,
            if x.significant { "*" } else { " " },
            x.description
        );
    }
    if !d.candidates.is_empty() {
        println!(
            "candidates (held-out RMS z; baseline {:.2}):",
            b.heldout_error
        );
        for c in &d.candidates {
            let params: Vec<String> = c
                .params
                .iter()
                .map(|(k, v)| format!("{k} = {v:.5} +- {:.5}", c.stderr[k]))
                .collect();
            println!(
                "  {:<32} {:7.2}  dBIC {:9.1}  {}{}",
                c.name,
                c.heldout_error,
                c.delta_bic,
                params.join(", "),
                if c.explains {
                    ""
                } else {
                    "  (does not explain)"
                }
            );
        }
    }
    println!("cause: {}", d.cause);
    if !d.ambiguous_with.is_empty() {
        println!(
            "  almost as good: {}; to tell them apart: {}",
            d.ambiguous_with.join(", "),
            d.would_resolve.as_deref().unwrap_or("")
        );
    }
    if let (Some(m), Some(g)) = (&d.extended_model, &d.gain) {
        println!(
            "extended model: {} ({}); flags: {}",
            m.name, m.description, m.flags
        );
        println!(
            "gain: held-out error {:.2} -> {:.2} (ratio {:.3})",
            g.heldout_error_before, g.heldout_error_after, g.ratio
        );
    }
    println!("{} simulations in {:.1} s", d.simulations, d.elapsed_s);
}
