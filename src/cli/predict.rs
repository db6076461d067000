//! `gdamp predict`: the seeds' closed-form design formulas.

use anyhow::bail;
use clap::{Args, Subcommand};
use gdamp::predict;

/// Closed-form design predictions of the seeds.
#[derive(Debug, Args)]
pub struct Cmd {
    #[command(subcommand)]
    pub what: What,
}

/// Which prediction.
#[derive(Debug, Subcommand)]
pub enum What {
    /// Optimal box length, seed 000 Eq. 17: pi Delta0 sqrt(M/(M+Nm)) + sigma_layer.
    LOpt(LOpt),
    /// Optimal bouncing-bed acceleration, seed 001 Eqs. 9-11: w^2 L (1 - nu/nu_max) / (g pi).
    GammaOpt(GammaOpt),
    /// Critical amplitude, seed 004 Eq. 13: L_g / pi.
    ACrit(ACrit),
    /// Largest energy dissipated per cycle, 4 m_p X^2 w^2.
    EMax(EMax),
    /// Loaded frequency f0 sqrt(M/(M+Nm)).
    SystemHz(SystemHz),
}

/// Flags of `predict l-opt`.
#[derive(Debug, Args)]
pub struct LOpt {
    /// Release amplitude Delta0 (m).
    #[arg(long, value_name = "M")]
    pub amplitude_m: f64,
    /// Box mass M (kg).
    #[arg(long, value_name = "KG")]
    pub box_mass_kg: f64,
    /// Mass of one bead m (kg).
    #[arg(long, value_name = "KG")]
    pub particle_mass_kg: f64,
    /// Number of beads N.
    #[arg(long, value_name = "N")]
    pub n_particles: usize,
    /// Thickness of the collected layer sigma_layer (m); else estimated from the beads' volume.
    #[arg(long, value_name = "M")]
    pub layer_m: Option<f64>,
    /// Bead diameter (m), for the layer estimate.
    #[arg(long, value_name = "M")]
    pub particle_diameter_m: Option<f64>,
    /// Box width (m), for the layer estimate.
    #[arg(long, value_name = "M")]
    pub box_width_m: Option<f64>,
    /// Box height (m), for the layer estimate.
    #[arg(long, value_name = "M")]
    pub box_height_m: Option<f64>,
    /// Volume fraction of the collected layer, for the layer estimate.
    #[arg(long, value_name = "PHI", default_value_t = predict::NU_MAX_CP)]
    pub packing_fraction: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Flags of `predict gamma-opt`.
#[derive(Debug, Args)]
pub struct GammaOpt {
    /// Drive frequency (Hz).
    #[arg(long, value_name = "HZ")]
    pub freq_hz: f64,
    /// Enclosure length along the drive L (m).
    #[arg(long, value_name = "M")]
    pub length_m: f64,
    /// Maximum fill ratio: `cp` (0.64), `lp` (0.55) or a number.
    #[arg(long, value_name = "cp|lp|VALUE", default_value = "cp")]
    pub packing: String,
    /// Volume fill ratio nu; else from the bead count, diameter and enclosure volume.
    #[arg(long, value_name = "NU")]
    pub fill_ratio: Option<f64>,
    /// Number of beads (with --particle-diameter-m and --enclosure-volume-m3).
    #[arg(long, value_name = "N")]
    pub n_particles: Option<usize>,
    /// Bead diameter (m).
    #[arg(long, value_name = "M")]
    pub particle_diameter_m: Option<f64>,
    /// Enclosure volume (m^3).
    #[arg(long, value_name = "M3")]
    pub enclosure_volume_m3: Option<f64>,
    /// Gravity (m/s^2).
    #[arg(long, value_name = "M_PER_S2", default_value_t = predict::G_M_S2)]
    pub gravity_m_s2: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Flags of `predict a-crit`.
#[derive(Debug, Args)]
pub struct ACrit {
    /// Clearance of the granulate L_g (m).
    #[arg(long, value_name = "M")]
    pub clearance_m: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Flags of `predict e-max`.
#[derive(Debug, Args)]
pub struct EMax {
    /// Mass of one bead (kg); m_p = N m.
    #[arg(long, value_name = "KG")]
    pub particle_mass_kg: f64,
    /// Number of beads N.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub n_particles: usize,
    /// Drive frequency (Hz).
    #[arg(long, value_name = "HZ")]
    pub freq_hz: f64,
    /// Drive amplitude X (m).
    #[arg(
        long,
        value_name = "M",
        conflicts_with = "gamma",
        required_unless_present = "gamma"
    )]
    pub amplitude_m: Option<f64>,
    /// Dimensionless acceleration Gamma = X w^2 / g, instead of X.
    #[arg(long, value_name = "GAMMA")]
    pub gamma: Option<f64>,
    /// Gravity (m/s^2), with --gamma.
    #[arg(long, value_name = "M_PER_S2", default_value_t = predict::G_M_S2)]
    pub gravity_m_s2: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Flags of `predict system-hz`.
#[derive(Debug, Args)]
pub struct SystemHz {
    /// Unloaded frequency f0 = sqrt(k/M)/2pi (Hz).
    #[arg(
        long,
        value_name = "HZ",
        conflicts_with = "spring_k_n_m",
        required_unless_present = "spring_k_n_m"
    )]
    pub unloaded_hz: Option<f64>,
    /// Spring constant (N/m), instead of --unloaded-hz.
    #[arg(long, value_name = "N_PER_M")]
    pub spring_k_n_m: Option<f64>,
    /// Box mass M (kg).
    #[arg(long, value_name = "KG")]
    pub box_mass_kg: f64,
    /// Mass of one bead m (kg).
    #[arg(long, value_name = "KG")]
    pub particle_mass_kg: f64,
    /// Number of beads N.
    #[arg(long, value_name = "N")]
    pub n_particles: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn emit(json: bool, key: &str, value: f64, human: String) -> anyhow::Result<()> {
    if json {
        let mut m = serde_json::Map::new();
        m.insert(key.to_string(), serde_json::json!(value));
        super::print_json(&serde_json::Value::Object(m))
    } else {
        println!("{human}");
        Ok(())
    }
}

pub fn run(args: Cmd) -> anyhow::Result<()> {
    match args.what {
        What::LOpt(a) => {
            let layer = match (a.layer_m, a.particle_diameter_m, a.box_width_m, a.box_height_m) {
                (Some(l), _, _, _) => l,
                (None, Some(d), Some(w), Some(h)) => predict::layer_m(a.n_particles, d, w, h, a.packing_fraction)?,
                _ => bail!(
                    "no layer thickness: pass --layer-m, or --particle-diameter-m, --box-width-m and \
                     --box-height-m to estimate it"
                ),
            };
            let l = predict::l_opt_m(&predict::LOptInput {
                amplitude_m: a.amplitude_m,
                box_mass_kg: a.box_mass_kg,
                particle_mass_kg: a.particle_mass_kg,
                n_particles: a.n_particles,
                layer_m: layer,
            })?;
            emit(
                a.json,
                "l_opt_m",
                l,
                format!(
                    "L_opt = {l:.6} m ({:.1} mm; sigma_layer = {:.2} mm)",
                    l * 1e3,
                    layer * 1e3
                ),
            )
        }
        What::GammaOpt(a) => {
            let nu_max = match a.packing.to_ascii_lowercase().as_str() {
                "cp" => predict::NU_MAX_CP,
                "lp" => predict::NU_MAX_LP,
                other => match other.parse::<f64>() {
                    Ok(v) => v,
                    Err(_) => bail!(
                        "--packing: expected cp, lp or a number, got `{}`",
                        a.packing
                    ),
                },
            };
            let nu = match (a.fill_ratio, a.n_particles, a.particle_diameter_m, a.enclosure_volume_m3) {
                (Some(nu), _, _, _) => nu,
                (None, Some(n), Some(d), Some(v)) => predict::fill_ratio(n, d, v)?,
                _ => bail!(
                    "no fill ratio: pass --fill-ratio, or --n-particles, --particle-diameter-m and --enclosure-volume-m3"
                ),
            };
            let g = predict::gamma_opt(&predict::GammaOptInput {
                freq_hz: a.freq_hz,
                length_m: a.length_m,
                fill_ratio: nu,
                nu_max,
                gravity_m_s2: a.gravity_m_s2,
            })?;
            emit(
                a.json,
                "gamma_opt",
                g,
                format!("Gamma_opt = {g:.4} (nu = {nu:.4}, nu_max = {nu_max})"),
            )
        }
        What::ACrit(a) => {
            let v = predict::a_crit_m(a.clearance_m)?;
            emit(
                a.json,
                "a_crit_m",
                v,
                format!("A_crit = {v:.6} m ({:.1} mm)", v * 1e3),
            )
        }
        What::EMax(a) => {
            let x = match (a.amplitude_m, a.gamma) {
                (Some(x), _) => x,
                (None, Some(g)) => predict::amplitude_from_gamma_m(g, a.freq_hz, a.gravity_m_s2)?,
                (None, None) => bail!("pass --amplitude-m or --gamma"),
            };
            let m = a.particle_mass_kg * a.n_particles as f64;
            let e = predict::e_max_j(m, x, a.freq_hz)?;
            emit(
                a.json,
                "e_max_j",
                e,
                format!("E_max = {e:.6e} J per cycle (m_p = {m:.4e} kg, X = {x:.4e} m)"),
            )
        }
        What::SystemHz(a) => {
            let f0 = match (a.unloaded_hz, a.spring_k_n_m) {
                (Some(f), _) => f,
                (None, Some(k)) => {
                    if !(k.is_finite() && k > 0.0) {
                        bail!("--spring-k-n-m must be positive, got {k}");
                    }
                    (k / a.box_mass_kg).sqrt() / (2.0 * std::f64::consts::PI)
                }
                (None, None) => bail!("pass --unloaded-hz or --spring-k-n-m"),
            };
            let f = predict::system_hz(f0, a.box_mass_kg, a.particle_mass_kg, a.n_particles)?;
            emit(
                a.json,
                "system_hz",
                f,
                format!("f = {f:.6} Hz (unloaded {f0:.6} Hz)"),
            )
        }
    }
}
