//! `gdamp simulate`: run the event-driven simulator.

use super::experiment::ExperimentArgs;
use anyhow::Context;
use clap::Args;
use gdamp::sim::{self, SimOptions};
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  gdamp simulate --preset bannerman2011 --out run40\n  gdamp simulate --preset bannerman2011 --box-length-m 0.065 --particles --out run65\n  gdamp simulate --preset bannerman2011 --scan-box-length-m 0.04:0.40:0.01 --out scan"
)]
pub struct Cmd {
    #[command(flatten)]
    pub exp: ExperimentArgs,
    /// Output folder (trajectory.csv, energy.csv, run.json, ...).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Also write every bead's position at every sample (particles.csv).
    #[arg(long)]
    pub particles: bool,
    /// Output sample rate (Hz); default 1000, or the file's run.sample_hz.
    #[arg(long, value_name = "HZ")]
    pub sample_hz: Option<f64>,
    /// Scan box lengths FROM:TO:STEP (m) in parallel; writes scan.csv and scan.png.
    #[arg(long, value_name = "FROM:TO:STEP")]
    pub scan_box_length_m: Option<String>,
    /// Scan drive amplitudes FROM:TO:STEP (m) of a driven experiment in parallel: efficiency from the
    /// collision losses and from `gdamp power` on the simulated records; writes amplitude_scan.csv and .png.
    #[arg(long, value_name = "FROM:TO:STEP")]
    pub scan_amplitude_m: Option<String>,
    /// With a scan: run only share I of N (0-based) of the scan's values, writing
    /// scan.shard-I-of-N.csv (or amplitude_scan.shard-I-of-N.csv); `gdamp merge` joins the shares.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<gdamp::shard::Shard>,
    /// Runs per box length in a scan (different seeds), averaged.
    #[arg(long, value_name = "N", default_value_t = 4)]
    pub ensemble: usize,
    /// Draw the run (displacements and energies) into FILE.png or FILE.svg.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Measure the largest bead overlap at every sample (slower; reported as max_overlap_m).
    #[arg(long)]
    pub check_overlap: bool,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Cmd) -> anyhow::Result<()> {
    let mut exp = args.exp.load(Some("bannerman2011"))?;
    if let Some(fs) = args.sample_hz {
        exp.run.sample_hz = fs;
    }
    if exp.drive.is_none() && args.scan_amplitude_m.is_some() {
        anyhow::bail!("--scan-amplitude-m needs a driven experiment (a [drive] section), e.g. --preset sack2013");
    }
    exp.validate()?;
    if args.shard.is_some() && args.scan_amplitude_m.is_none() && args.scan_box_length_m.is_none() {
        anyhow::bail!("--shard splits a scan: give --scan-box-length-m or --scan-amplitude-m");
    }
    // the scan's values, their names in shard manifests, and what else shapes the table
    let split = |command: &str, values: &[f64], settings: String| {
        let items = values.iter().map(|v| v.to_string()).collect();
        gdamp::shard::Split::new(args.shard, command, items, &settings)
    };
    if let Some(spec) = &args.scan_amplitude_m {
        let amps = sim::scan::parse_range(spec).context("--scan-amplitude-m")?;
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("amplitude_scan"));
        let measure = |rec: &sim::ShakerRecord| -> gdamp::Result<sim::scan::Measured> {
            let r = gdamp::power::measure_shaker_record(rec, &exp)?;
            Ok((r.power_w, r.efficiency))
        };
        let split = split("simulate --scan-amplitude-m", &amps, format!("{exp:?}"));
        let scan = sim::scan::scan_amplitude(&exp, split.select(&amps), true, &measure)?;
        sim::scan::write_amplitude_scan_split(&scan, &out, &split)?;
        if args.json {
            super::print_json(&scan)?;
        } else {
            print!("{}", scan.table());
            println!("wrote {}", out.display());
        }
        return Ok(());
    }
    if let Some(spec) = &args.scan_box_length_m {
        let lengths = sim::scan::parse_range(spec).context("--scan-box-length-m")?;
        let out = args.out.clone().unwrap_or_else(|| PathBuf::from("scan"));
        let split = split(
            "simulate --scan-box-length-m",
            &lengths,
            format!("{exp:?} ensemble {}", args.ensemble),
        );
        let result = sim::scan::scan_box_length(
            &exp,
            split.select(&lengths),
            &sim::scan::ScanOptions {
                ensemble: args.ensemble,
                progress: true,
            },
        )?;
        sim::scan::write_scan_split(&result, &out, &split)?;
        if args.json {
            super::print_json(&result)?;
        } else {
            println!("{}", result.table());
            println!("wrote {}", out.display());
        }
        return Ok(());
    }
    let run = sim::simulate(
        &exp,
        &SimOptions {
            record_particles: args.particles,
            progress: true,
            check_overlap: args.check_overlap,
        },
    )?;
    if let Some(out) = &args.out {
        sim::write_run(&run, &exp, out)?;
    }
    if let Some(path) = &args.plot {
        let title = format!(
            "{}: L = {} mm, N = {}",
            exp.name,
            exp.container.length_m * 1e3,
            exp.particles.n
        );
        gdamp::plot::save(
            path,
            1000,
            800,
            &gdamp::plot::sim::RunFigure { run: &run, title },
        )?;
    }
    let s = &run.summary;
    if args.json {
        super::print_json(s)?;
    } else {
        let opt = |v: Option<f64>| {
            v.map(|t| format!("{t:.3} s"))
                .unwrap_or_else(|| "not reached".into())
        };
        println!(
            "experiment          {} (L = {} m, N = {})",
            exp.name, exp.container.length_m, exp.particles.n
        );
        println!(
            "events              {} ({:.2e} per second, {:.3} s wall)",
            s.events, s.events_per_s, s.wall_s
        );
        println!(
            "energy left         {:.4} of the initial",
            s.energy_fraction_final
        );
        println!("time to lose 50 %   {}", opt(s.t_loss_50_s));
        println!("time to lose 90 %   {}", opt(s.t_loss_90_s));
        println!("time to lose 95 %   {}", opt(s.t_loss_95_s));
        if args.check_overlap {
            println!("largest overlap     {:.2e} m", s.max_overlap_m);
        }
        if let Some(out) = &args.out {
            println!("wrote               {}", out.display());
        }
    }
    Ok(())
}
