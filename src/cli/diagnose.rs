//! `gdamp diagnose`: what the simulation gets wrong.
//!
//! Free decay: `gdamp diagnose MEASURED.csv --preset bannerman2011`.
//! Shaker: `gdamp diagnose --force F.csv --accel A.csv --preset sack2013`
//! (or `--batch DIR`), handled by [`super::diagnose_shaker`].

use super::diagnose_shaker::ShakerArgs;
use super::experiment::ExperimentArgs;
use clap::Args;
use std::path::PathBuf;

/// Compare a measurement with an ensemble of simulations of the experiment,
/// name the physical cause of the difference, extend the model with it and
/// measure how much better it predicts.
#[derive(Debug, Args)]
pub struct Cmd {
    /// Measured free-decay trajectory: CSV with `t_s` and `box_x_m`.
    #[arg(value_name = "MEASURED.csv")]
    pub measured: Option<PathBuf>,
    #[command(flatten)]
    pub shaker: ShakerArgs,
    /// Simulations per ensemble (bead arrangements or noise seeds).
    #[arg(long, value_name = "N", default_value_t = 12)]
    pub ensemble: usize,
    /// Seed of the ensemble's first member.
    #[arg(long, value_name = "SEED", default_value_t = 1000)]
    pub seed: u64,
    /// Print one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Write a Markdown report with plots into DIR.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    #[command(flatten)]
    pub exp: ExperimentArgs,
}

/// Dispatches to the shaker diagnosis when force or acceleration records are given.
pub fn run(args: Cmd) -> anyhow::Result<()> {
    if args.shaker.is_requested() {
        return super::diagnose_shaker::run(&args);
    }
    anyhow::bail!("free-decay diagnosis is being built")
}
