//! `gdamp preset`: list and show the built-in experiments.

use clap::{Args, Subcommand};

#[derive(Debug, Args)]
pub struct PresetArgs {
    #[command(subcommand)]
    pub cmd: PresetCmd,
}

#[derive(Debug, Subcommand)]
pub enum PresetCmd {
    /// List the built-in presets.
    List,
    /// Print a preset as TOML, to copy and edit into your own experiment file.
    Show {
        /// Preset name.
        name: String,
    },
}

pub fn run(args: PresetArgs) -> anyhow::Result<()> {
    match args.cmd {
        PresetCmd::List => {
            for name in gdamp::config::PRESETS {
                let e = gdamp::config::preset(name)?;
                println!("{name}\t{}", e.description);
            }
        }
        PresetCmd::Show { name } => {
            let e = gdamp::config::preset(&name)?;
            print!("{}", e.to_toml());
        }
    }
    Ok(())
}
