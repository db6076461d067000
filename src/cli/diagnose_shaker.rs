//! `gdamp diagnose --force F.csv --accel A.csv` (or `--batch DIR`): the shaker
//! diagnosis's flags and driver. Placeholder, being built.

use clap::Args;
use std::path::PathBuf;

/// Flags of the shaker diagnosis.
#[derive(Debug, Clone, Args)]
#[command(next_help_heading = "Shaker diagnosis")]
pub struct ShakerArgs {
    /// Measured force record (CSV `t_s,force_n`).
    #[arg(long, value_name = "F.csv")]
    pub force: Option<PathBuf>,
    /// Measured acceleration record (CSV `t_s,accel_m_s2`).
    #[arg(long, value_name = "A.csv")]
    pub accel: Option<PathBuf>,
    /// A folder of recordings, as `power --batch` reads it.
    #[arg(long, value_name = "DIR")]
    pub batch: Option<PathBuf>,
    /// A recording of the empty enclosure or a locked granulate.
    #[arg(long, value_name = "DIR")]
    pub empty: Option<PathBuf>,
}

impl ShakerArgs {
    /// Whether any shaker input was given.
    pub fn is_requested(&self) -> bool {
        self.force.is_some() || self.accel.is_some() || self.batch.is_some() || self.empty.is_some()
    }
}

/// Runs the shaker diagnosis.
pub fn run(_args: &super::diagnose::Cmd) -> anyhow::Result<()> {
    anyhow::bail!("shaker diagnosis is being built")
}
