//! `gdamp diagnose --force F.csv --accel A.csv` (or `--batch DIR`): the shaker
//! diagnosis's flags and driver. The algorithm is
//! [`gdamp::diagnose::shaker::diagnose_shaker`].

use clap::Args;
use gdamp::diagnose::shaker::each::EachOptions;
use gdamp::diagnose::shaker::{self, ShakerDiagnoseOptions, ShakerDiagnosis};
use std::path::{Path, PathBuf};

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
    /// Reference recordings (a folder laid out as --batch, or one holding
    /// force.csv and accel.csv): the empty enclosure, or with
    /// --empty-kind locked a locked granulate; no bead force is simulated for them.
    #[arg(long, value_name = "DIR")]
    pub empty: Option<PathBuf>,
    /// Diagnose each recording of --batch on its own instead of jointly,
    /// writing one row per recording to this CSV (columns
    /// `recording,status,cause,ambiguous_with,cause_params,...`).
    #[arg(long, value_name = "TABLE.csv", requires = "batch")]
    pub each: Option<PathBuf>,
    /// With --each: diagnose only share I of N (0-based) of the batch,
    /// writing TABLE.shard-I-of-N.csv and its manifest; `gdamp merge
    /// TABLE.csv` joins the shares into what one run writes.
    #[arg(long, value_name = "I/N", requires = "each")]
    pub shard: Option<gdamp::shard::Shard>,
    /// What the --empty recordings hold: `empty` (the empty enclosure) or
    /// `locked` (a locked granulate, Gamma < 1: the beads move with the
    /// enclosure as a rigid mass N m).
    #[arg(
        long,
        value_enum,
        value_name = "KIND",
        default_value = "empty",
        requires = "empty"
    )]
    pub empty_kind: EmptyKind,
    /// Drive harmonics compared: 1 is fitted, 2..N check the force's shape.
    #[arg(long, value_name = "N", default_value_t = 6)]
    pub harmonics: usize,
    /// BIC difference below which two explanations are reported as ambiguous.
    #[arg(long, value_name = "DBIC", default_value_t = 10.0)]
    pub ambiguity_bic: f64,
    /// Do not use the recordings' bead-free samples (between impacts) as an
    /// internal empty-enclosure reference. By default they are used where
    /// impacts occupy fewer than half the samples and the rest is white
    /// noise: they show the sensor chain (lag, high-pass, mass, gain, air)
    /// without the granular model, to the precision of the sensor noise.
    #[arg(long)]
    pub no_quiet_intervals: bool,
}

/// The `--empty-kind` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EmptyKind {
    /// The empty enclosure.
    Empty,
    /// A locked granulate (Gamma < 1).
    Locked,
}

impl ShakerArgs {
    /// Whether any shaker input was given.
    pub fn is_requested(&self) -> bool {
        self.force.is_some() || self.accel.is_some() || self.batch.is_some() || self.empty.is_some()
    }
}

/// Runs the shaker diagnosis.
pub fn run(args: &super::diagnose::Cmd) -> anyhow::Result<()> {
    let s = &args.shaker;
    if let (Some(table), Some(dir)) = (&s.each, &s.batch) {
        return run_each(args, dir, table);
    }
    let recordings = match (&s.force, &s.accel, &s.batch) {
        (Some(f), Some(a), None) => vec![shaker::read_pair(f, a)?],
        (None, None, Some(dir)) => shaker::read_batch(dir)?,
        (Some(_), None, _) => anyhow::bail!("--force needs --accel A.csv"),
        (None, Some(_), _) => anyhow::bail!("--accel needs --force F.csv"),
        (Some(_), Some(_), Some(_)) => {
            anyhow::bail!("give either --force/--accel or --batch, not both")
        }
        (None, None, None) => anyhow::bail!("give --force F.csv --accel A.csv or --batch DIR"),
    };
    let empty = match &s.empty {
        Some(dir) => Some(shaker::read_batch(dir)?),
        None => None,
    };
    let exp = args.exp.load(None)?;
    let opts = options(args);
    let d = shaker::diagnose_shaker(&recordings, empty.as_deref(), &exp, &opts)?;
    if let Some(dir) = &args.report {
        let path = shaker::write_report(&d, dir)?;
        eprintln!("report: {}", path.display());
    }
    if args.json {
        return super::print_json(&d);
    }
    print_summary(&d);
    Ok(())
}

/// `--batch DIR --each TABLE.csv [--shard I/N]`: one diagnosis per recording.
fn run_each(args: &super::diagnose::Cmd, dir: &Path, table: &Path) -> anyhow::Result<()> {
    let s = &args.shaker;
    let empty = match &s.empty {
        Some(d) => Some(shaker::read_batch(d)?),
        None => None,
    };
    let exp = args.exp.load(None)?;
    let opts = EachOptions {
        diagnose: options(args),
        shard: s.shard,
        progress: !args.json,
    };
    let report = shaker::each::diagnose_each(dir, empty.as_deref(), &exp, table, &opts)?;
    if args.json {
        super::print_json(&serde_json::json!({
            "table": report.table,
            "shard": report.shard.map(|s| s.to_string()),
            "recordings": report.rows.len(),
            "recordings_total": report.recordings_total,
            "failed": report.failed,
            "rows": report.rows,
        }))?;
    } else {
        for r in &report.rows {
            match (&r.cause, &r.error) {
                (Some(c), _) => println!("{}: {c}", r.recording),
                (None, Some(e)) => println!("{}: failed: {e}", r.recording),
                (None, None) => {}
            }
        }
        println!("table: {}", report.table.display());
    }
    if report.failed > 0 {
        return Err(crate::ExitStatus(
            1,
            format!(
                "{} of {} recordings failed (see {})",
                report.failed,
                report.rows.len(),
                report.table.display()
            ),
        )
        .into());
    }
    Ok(())
}

fn options(args: &super::diagnose::Cmd) -> ShakerDiagnoseOptions {
    ShakerDiagnoseOptions {
        ensemble: args.ensemble,
        seed: args.ensemble_seed(),
        harmonics: args.shaker.harmonics,
        ambiguity_delta_bic: args.shaker.ambiguity_bic,
        progress: !args.json,
        reference: match args.shaker.empty_kind {
            EmptyKind::Empty => shaker::Reference::Empty,
            EmptyKind::Locked => shaker::Reference::Locked,
        },
        quiet_intervals: !args.shaker.no_quiet_intervals,
        ..ShakerDiagnoseOptions::default()
    }
}

fn print_summary(d: &ShakerDiagnosis) {
    println!("cause: {}", d.cause);
    if !d.ambiguous_with.is_empty() {
        println!("  ambiguous with: {}", d.ambiguous_with.join(", "));
        if let Some(w) = &d.would_resolve {
            println!("  would resolve: {w}");
        }
    }
    println!(
        "baseline: chi2 {:.2} / {} data, p = {:.2e}, shape p = {:.2e}",
        d.baseline.chi2, d.baseline.n_data, d.baseline.p_value, d.baseline.shape_p_value
    );
    for c in &d.candidates {
        let params: Vec<String> = c
            .params
            .iter()
            .map(|(k, v)| format!("{k} = {v:.4e} +- {:.1e}", c.stderr[k]))
            .collect();
        println!(
            "  {:<24} {:<40} dBIC {:>9.2}  p {:.2e}  shape p {:.2e}",
            c.name,
            params.join(", "),
            c.delta_bic,
            c.p_value,
            c.shape_p_value
        );
    }
    for t in &d.tones {
        println!(
            "  tone in {} {}: {:.4} Hz, amplitude {:.4e}",
            t.recording, t.channel, t.freq_hz, t.amplitude
        );
    }
    println!(
        "held-out error: {:.4e} N -> {:.4e} N (x{:.2})",
        d.gain.heldout_error_before, d.gain.heldout_error_after, d.gain.ratio
    );
    for r in d.recordings.iter().filter(|r| !r.empty) {
        let truth = r
            .power_truth_w
            .map(|t| format!(", truth {t:.5} W"))
            .unwrap_or_default();
        println!(
            "  {}: power {:.5} W -> {:.5} W{truth}",
            r.name, r.power_uncorrected_w, r.power_corrected_w
        );
    }
}
