//! `gdamp demo [--out DIR] [--effect NAME] [--seed N]`: the whole pipeline
//! on data gdamp makes itself, with the truth beside each measured figure.

use anyhow::Context;
use clap::Args;
use gdamp::demo::{run_demo, DemoOptions};
use gdamp::diagnose::catalogue::{Effect, CATALOGUE};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct Cmd {
    /// Output folder: sim/, frames/, track/, diagnose/, scan/, the plots and report.md.
    #[arg(long, value_name = "DIR", default_value = "out/demo")]
    pub out: PathBuf,
    /// The effect to plant (a diagnose catalogue name); default: one picked at random with --seed.
    #[arg(long, value_name = "NAME", value_parser = parse_effect)]
    pub effect: Option<Effect>,
    /// Seed of the effect's pick, its size and the bead arrangement.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object with every stage's measured and true figures.
    #[arg(long)]
    pub json: bool,
}

fn parse_effect(s: &str) -> Result<Effect, String> {
    Effect::from_name(s).ok_or_else(|| {
        let names: Vec<&str> = CATALOGUE.iter().map(|e| e.name()).collect();
        format!("unknown effect `{s}`: expected one of {}", names.join(", "))
    })
}

pub fn run(a: Cmd) -> anyhow::Result<()> {
    let opts = DemoOptions {
        out_dir: a.out.clone(),
        effect: a.effect,
        seed: a.seed,
        progress: !a.json,
        echo: !a.json,
        ..Default::default()
    };
    let r = run_demo(&opts).with_context(|| format!("demo into {}", a.out.display()))?;
    if a.json {
        return super::print_json(&r);
    }
    println!("done in {:.1} s; report: {}", r.wall_s, r.report.display());
    Ok(())
}
