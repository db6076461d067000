//! `gdamp merge`: joins the tables of `--shard I/N` runs into the table one
//! unsharded run would have written (see `gdamp::shard`).

use clap::Args;
use gdamp::shard::{merge_shards, MergeOptions};
use std::path::PathBuf;

/// Join shard tables (NAME.shard-I-of-N.csv) into NAME.csv, after checking them.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  gdamp merge results/map.csv                     # every results/map.shard-*-of-*.csv\n  gdamp merge results/scan.shard-*-of-8.csv --out scan.csv"
)]
pub struct Cmd {
    /// Shard tables (NAME.shard-I-of-N.csv), their manifests (.json), or the
    /// unsharded table name NAME.csv, which stands for every shard beside it.
    #[arg(value_name = "TABLE", required = true)]
    pub inputs: Vec<PathBuf>,
    /// Merged table (default: NAME.csv beside the first shard).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Cmd) -> anyhow::Result<()> {
    let report = merge_shards(&args.inputs, &MergeOptions { out: args.out })?;
    if args.json {
        super::print_json(&report)?;
    } else {
        println!(
            "merged {} shards of `{}` ({} items, {} rows) into {}",
            report.shards,
            report.command,
            report.items,
            report.rows,
            report.out.display()
        );
    }
    Ok(())
}
