//! `gdamp fit_friction` (under construction).

use clap::Args;

#[derive(Debug, Args)]
pub struct Cmd {}

pub fn run(_args: Cmd) -> anyhow::Result<()> {
    anyhow::bail!("not built yet")
}
