//! `gdamp power`: dissipated power from force and acceleration records, or an
//! efficiency map over a folder of recordings (`--batch`).

use clap::Args;
use gdamp::power::{self, BatchOptions, Columns, PowerOptions, PowerReport};
use std::path::PathBuf;

/// Dissipated power from a force and an acceleration record (FFT, drive harmonics).
#[derive(Debug, Args)]
pub struct Cmd {
    /// Force record (t_s,force_n or t,force), or the one file with --columns.
    #[arg(required_unless_present = "batch")]
    pub force: Option<PathBuf>,
    /// Acceleration record (t_s,accel_m_s2 or t,accel).
    #[arg(required_unless_present_any = ["batch", "columns"])]
    pub accel: Option<PathBuf>,
    /// One file holding all three columns: TIME,FORCE,ACCEL header names.
    #[arg(long, value_name = "T,FORCE,ACCEL")]
    pub columns: Option<Columns>,
    /// Drive frequency in Hz (default: found from the accelerometer).
    #[arg(long)]
    pub drive_hz: Option<f64>,
    /// Sum every DFT bin (the papers' plain formula) instead of the drive harmonics.
    #[arg(long)]
    pub all_bins: bool,
    /// Weighting of the periods: taper (sin^4, rejects drift and stray tones) or periods (uniform).
    #[arg(long, value_enum, default_value_t = power::Window::Taper)]
    pub window: power::Window,
    /// Use at most this many drive harmonics (default: all below Nyquist).
    #[arg(long, value_name = "N")]
    pub harmonics: Option<usize>,
    /// Particle mass in kg: reports the efficiency E / (4 m_p X^2 w^2).
    #[arg(long)]
    pub particle_mass_kg: Option<f64>,
    /// Mass between force transducer and accelerometer, kg: subtracts M a.
    #[arg(long, default_value_t = 0.0)]
    pub enclosure_mass_kg: f64,
    /// Delay of the accelerometer channel behind the force channel, s.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub lag_s: f64,
    /// Undo a first-order high-pass of the accelerometer with this cut-off, Hz.
    #[arg(long)]
    pub accel_highpass_hz: Option<f64>,
    /// Gravity for Gamma = X w^2 / g, m/s^2.
    #[arg(long, default_value_t = power::STANDARD_GRAVITY_M_S2)]
    pub gravity_m_s2: f64,
    /// Draw spectra and the hysteresis loop into FILE.png or FILE.svg.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Analyse every subfolder of DIR (force.csv, accel.csv, meta.toml); writes map.csv and map.png.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["force", "accel", "columns", "plot"])]
    pub batch: Option<PathBuf>,
    /// Where --batch writes map.csv and map.png (default: DIR).
    #[arg(long, value_name = "DIR", requires = "batch")]
    pub out: Option<PathBuf>,
    /// With --batch: analyse only share I of N (0-based) of the sorted recordings, writing
    /// map.shard-I-of-N.csv; `gdamp merge OUT/map.csv` joins the shares.
    #[arg(long, value_name = "I/N", requires = "batch")]
    pub shard: Option<gdamp::shard::Shard>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Cmd) -> anyhow::Result<()> {
    let opts = PowerOptions {
        drive_hz: args.drive_hz,
        drive_hint_hz: None,
        all_bins: args.all_bins,
        window: args.window,
        max_harmonics: args.harmonics,
        particle_mass_kg: args.particle_mass_kg,
        enclosure_mass_kg: args.enclosure_mass_kg,
        lag_s: args.lag_s,
        accel_highpass_hz: args.accel_highpass_hz,
        gravity_m_s2: args.gravity_m_s2,
    };
    if let Some(dir) = &args.batch {
        let report = power::analyse_batch(
            dir,
            &BatchOptions {
                power: opts,
                progress: true,
                out_dir: args.out.clone(),
                shard: args.shard,
            },
        )?;
        for r in &report.rows {
            if let Some(e) = &r.error {
                eprintln!("gdamp: {}: failed: {e}", r.recording);
            }
        }
        if args.json {
            let rows: Vec<serde_json::Value> = report
                .rows
                .iter()
                .map(|r| {
                    serde_json::json!({
                        "recording": r.recording,
                        "status": if r.error.is_some() { "failed" } else { "ok" },
                        "error": r.error,
                        "drive_hz": r.report.as_ref().map(|p| p.drive_hz),
                        "gamma": r.report.as_ref().map(|p| p.gamma),
                        "power_w": r.report.as_ref().map(|p| p.power_w),
                        "energy_per_cycle_j": r.report.as_ref().map(|p| p.energy_per_cycle_j),
                        "efficiency": r.report.as_ref().and_then(|p| p.efficiency),
                        "power_std_w": r.report.as_ref().and_then(|p| p.power_std_w),
                    })
                })
                .collect();
            super::print_json(&serde_json::json!({
                "recordings": report.rows.len(),
                "failed": report.failed,
                "shard": report.shard.map(|s| s.to_string()),
                "recordings_total": report.recordings_total,
                "map_csv": report.map_csv,
                "map_plot": report.map_plot,
                "rows": rows,
            }))?;
        } else {
            println!(
                "{} recordings, {} failed; wrote {} and {}",
                report.rows.len(),
                report.failed,
                report.map_csv.display(),
                report.map_plot.display()
            );
        }
        if report.failed > 0 {
            return Err(crate::ExitStatus(
                1,
                format!(
                    "{} of {} recordings failed",
                    report.failed,
                    report.rows.len()
                ),
            )
            .into());
        }
        return Ok(());
    }
    let force_path = args
        .force
        .as_deref()
        .ok_or_else(|| anyhow::anyhow!("expected FORCE.csv"))?;
    let (force, accel) =
        power::read_recording(force_path, args.accel.as_deref(), args.columns.as_ref())?;
    let report = power::estimate_power(&force, &accel, &opts)?;
    if let Some(plot) = &args.plot {
        power::plot_power(plot, &force, &accel, &report, &opts)?;
    }
    if args.json {
        super::print_json(&report)?;
    } else {
        print_table(&report);
    }
    Ok(())
}

fn print_table(r: &PowerReport) {
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.6e}")).unwrap_or_else(|| "-".into());
    println!(
        "drive_hz                  {:.9} ({})",
        r.drive_hz, r.drive_source
    );
    println!(
        "cycles_used               {} ({} samples at {} Hz)",
        r.cycles_used, r.samples_used, r.sample_hz
    );
    println!("power_w                   {:.6e} ({})", r.power_w, r.method);
    println!("power_std_w               {}", opt(r.power_std_w));
    println!("energy_per_cycle_j        {:.6e}", r.energy_per_cycle_j);
    println!(
        "displacement_amplitude_m  {:.6e}",
        r.displacement_amplitude_m
    );
    println!("velocity_amplitude_m_s    {:.6e}", r.velocity_amplitude_m_s);
    println!("gamma                     {:.6}", r.gamma);
    println!(
        "efficiency                {}",
        r.efficiency
            .map(|e| format!("{e:.6}"))
            .unwrap_or_else(|| "-".into())
    );
    println!();
    println!(
        "   k     freq_hz   force_amp_n  velocity_amp_m_s  phase_deg       power_w   power_std_w"
    );
    let total = r
        .harmonics
        .iter()
        .map(|h| h.power_w.abs())
        .sum::<f64>()
        .max(f64::MIN_POSITIVE);
    let mut shown = 0;
    for h in &r.harmonics {
        if h.k <= 5 || h.power_w.abs() > 0.01 * total {
            println!(
                "{:4} {:11.4} {:13.6e} {:17.6e} {:10.3} {:13.6e} {:>13}",
                h.k,
                h.freq_hz,
                h.force_amplitude_n,
                h.velocity_amplitude_m_s,
                h.phase_deg,
                h.power_w,
                opt(h.power_std_w)
            );
            shown += 1;
        }
    }
    if shown < r.harmonics.len() {
        println!(
            "({} more harmonics below 1 % of the power; --json lists all)",
            r.harmonics.len() - shown
        );
    }
}
