//! The experiment flags every experiment-taking command shares.

use clap::Args;
use gdamp::config::{self, Arrangement, Experiment, Overrides};
use std::path::PathBuf;

/// `--config FILE` or `--preset NAME`, then per-parameter overrides.
#[derive(Debug, Clone, Args)]
pub struct ExperimentArgs {
    /// Experiment file (TOML); see `gdamp preset show bannerman2011` for the format.
    #[arg(
        long,
        value_name = "FILE",
        conflicts_with = "preset",
        help_heading = "Experiment"
    )]
    pub config: Option<PathBuf>,
    /// Built-in preset: bannerman2011 (free decay, seed 000), sack2013 (shaker, seed 004) or
    /// sack2013-vertical (the same shaker on the ground, gravity along the drive axis).
    #[arg(long, value_name = "NAME", help_heading = "Experiment")]
    pub preset: Option<String>,
    /// Inner box length along x, between the end walls (m).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "M",
        help_heading = "Experiment overrides"
    )]
    pub box_length_m: Option<f64>,
    /// Inner box width along y (m).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "M",
        help_heading = "Experiment overrides"
    )]
    pub box_width_m: Option<f64>,
    /// Inner box height along z (m).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "M",
        help_heading = "Experiment overrides"
    )]
    pub box_height_m: Option<f64>,
    /// Box mass (kg).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "KG",
        help_heading = "Experiment overrides"
    )]
    pub box_mass_kg: Option<f64>,
    /// Number of beads.
    #[arg(long, value_name = "N", help_heading = "Experiment overrides")]
    pub n_particles: Option<usize>,
    /// Bead diameter (m).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "M",
        help_heading = "Experiment overrides"
    )]
    pub particle_diameter_m: Option<f64>,
    /// Mass of one bead (kg).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "KG",
        help_heading = "Experiment overrides"
    )]
    pub particle_mass_kg: Option<f64>,
    /// Unloaded spring frequency sqrt(k/M)/2pi (Hz).
    #[arg(
        long,
        value_name = "HZ",
        conflicts_with = "spring_k_n_m",
        help_heading = "Experiment overrides"
    )]
    pub unloaded_hz: Option<f64>,
    /// Spring constant (N/m).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "N_PER_M",
        help_heading = "Experiment overrides"
    )]
    pub spring_k_n_m: Option<f64>,
    /// Linear dashpot on the box, F = -c v (N s/m).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "N_S_PER_M",
        help_heading = "Experiment overrides"
    )]
    pub spring_damping_n_s_m: Option<f64>,
    /// Cubic spring term k3 in F = -k s - k3 s^3, s = x - u (N/m^3); positive hardens, negative softens.
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "N_PER_M3",
        help_heading = "Experiment overrides"
    )]
    pub spring_cubic_n_m3: Option<f64>,
    /// Amplitude U of a sinusoidal motion of the spring's anchor, u = U sin(2 pi f_a t) (m).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "M",
        help_heading = "Experiment overrides"
    )]
    pub anchor_amplitude_m: Option<f64>,
    /// Frequency f_a of the spring anchor's motion (Hz).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "HZ",
        help_heading = "Experiment overrides"
    )]
    pub anchor_freq_hz: Option<f64>,
    /// Bead-bead coefficient of restitution.
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "E",
        help_heading = "Experiment overrides"
    )]
    pub e_pp: Option<f64>,
    /// Bead-wall coefficient of restitution.
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "E",
        help_heading = "Experiment overrides"
    )]
    pub e_pw: Option<f64>,
    /// Collisions slower than this (normal speed) are elastic: the inelastic-collapse remedy (m/s).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "M_PER_S",
        help_heading = "Experiment overrides"
    )]
    pub elastic_below_m_s: Option<f64>,
    /// Velocity-dependent restitution: e_pp and e_pw hold at this impact speed, e(w) = 1 - (1 - e)(w/v_ref)^(1/5) (m/s).
    #[arg(long, value_name = "M_PER_S", help_heading = "Experiment overrides")]
    pub viscoelastic_v_ref_m_s: Option<f64>,
    /// Tangential restitution beta in [-1, 1]: -1 smooth (default), +1 perfectly rough (rough spheres with rotation).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "BETA",
        help_heading = "Experiment overrides"
    )]
    pub tangential_restitution: Option<f64>,
    /// Release amplitude Delta0 (free decay), or drive amplitude X (shaker) (m).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "M",
        help_heading = "Experiment overrides"
    )]
    pub amplitude_m: Option<f64>,
    /// Gravity vector, m/s^2, as X,Y,Z (x along the box axis).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true, help_heading = "Experiment overrides")]
    pub gravity_m_s2: Option<[f64; 3]>,
    /// Viscous force c v on a driven enclosure (air drag), added to the measured force (N s/m).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "N_S_PER_M",
        help_heading = "Experiment overrides"
    )]
    pub air_damping_n_s_m: Option<f64>,
    /// Calibration gain of the force transducer: it reads GAIN times the true force (1: calibrated).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "GAIN",
        help_heading = "Experiment overrides"
    )]
    pub force_gain: Option<f64>,
    /// Drive frequency of a driven experiment (Hz).
    #[arg(long, value_name = "HZ", help_heading = "Shaker")]
    pub drive_hz: Option<f64>,
    /// Enclosure mass of a driven experiment (kg): adds M_enc a to the force.
    #[arg(long, value_name = "KG", help_heading = "Shaker")]
    pub enclosure_mass_kg: Option<f64>,
    /// Force transducer noise, standard deviation (N).
    #[arg(long, value_name = "N", help_heading = "Shaker sensors")]
    pub force_noise_n: Option<f64>,
    /// Accelerometer noise, standard deviation (m/s^2).
    #[arg(long, value_name = "M_PER_S2", help_heading = "Shaker sensors")]
    pub accel_noise_m_s2: Option<f64>,
    /// ADC resolution of both channels (bits); full scales from the experiment file.
    #[arg(long, value_name = "BITS", help_heading = "Shaker sensors")]
    pub adc_bits: Option<u32>,
    /// Delay of the accelerometer channel behind the force channel (s).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "S",
        help_heading = "Shaker sensors"
    )]
    pub accel_lag_s: Option<f64>,
    /// First-order high-pass of the accelerometer (IEPE coupling), cut-off (Hz).
    #[arg(long, value_name = "HZ", help_heading = "Shaker sensors")]
    pub accel_highpass_hz: Option<f64>,
    /// A stray tone on the force channel (the cooling fan): FREQ_HZ,AMPLITUDE_N.
    #[arg(long, value_name = "HZ,N", value_parser = parse_vec2, help_heading = "Shaker sensors")]
    pub force_tone: Option<[f64; 2]>,
    /// Simulated time (s).
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "S",
        help_heading = "Experiment overrides"
    )]
    pub duration_s: Option<f64>,
    /// Random seed of the initial bead arrangement.
    #[arg(long, value_name = "N", help_heading = "Experiment overrides")]
    pub seed: Option<u64>,
    /// Initial arrangement of the beads.
    #[arg(long, value_enum, help_heading = "Experiment overrides")]
    pub initial: Option<Arrangement>,
    /// CSV of initial bead centres relative to the box centre (x_m,y_m,z_m).
    #[arg(long, value_name = "FILE", help_heading = "Experiment overrides")]
    pub initial_positions: Option<PathBuf>,
}

fn parse_vec2(s: &str) -> Result<[f64; 2], String> {
    super::parse_numbers(s, ',', "two numbers FREQ_HZ,AMPLITUDE_N")
}

fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    super::parse_numbers(s, ',', "three numbers X,Y,Z")
}

impl ExperimentArgs {
    /// True when neither `--config` nor `--preset` was given.
    #[allow(dead_code)]
    pub fn is_empty(&self) -> bool {
        self.config.is_none() && self.preset.is_none()
    }

    /// The overrides as the library's type.
    pub fn overrides(&self) -> Overrides {
        Overrides {
            box_length_m: self.box_length_m,
            box_width_m: self.box_width_m,
            box_height_m: self.box_height_m,
            box_mass_kg: self.box_mass_kg,
            n_particles: self.n_particles,
            particle_diameter_m: self.particle_diameter_m,
            particle_mass_kg: self.particle_mass_kg,
            unloaded_hz: self.unloaded_hz,
            spring_k_n_m: self.spring_k_n_m,
            spring_damping_n_s_m: self.spring_damping_n_s_m,
            spring_cubic_n_m3: self.spring_cubic_n_m3,
            anchor_amplitude_m: self.anchor_amplitude_m,
            anchor_freq_hz: self.anchor_freq_hz,
            e_pp: self.e_pp,
            e_pw: self.e_pw,
            elastic_below_m_s: self.elastic_below_m_s,
            viscoelastic_v_ref_m_s: self.viscoelastic_v_ref_m_s,
            tangential_restitution: self.tangential_restitution,
            amplitude_m: self.amplitude_m,
            gravity_m_s2: self.gravity_m_s2,
            duration_s: self.duration_s,
            seed: self.seed,
            initial: self.initial,
            positions_csv: self.initial_positions.clone(),
            air_damping_n_s_m: self.air_damping_n_s_m,
            force_gain: self.force_gain,
            drive_hz: self.drive_hz,
            enclosure_mass_kg: self.enclosure_mass_kg,
            force_noise_n: self.force_noise_n,
            accel_noise_m_s2: self.accel_noise_m_s2,
            adc_bits: self.adc_bits,
            accel_lag_s: self.accel_lag_s,
            accel_highpass_hz: self.accel_highpass_hz,
            force_tone: self.force_tone,
            ..Default::default()
        }
    }

    /// Loads the file or preset (`default_preset` when neither is given),
    /// applies the overrides and validates.
    pub fn load(&self, default_preset: Option<&str>) -> gdamp::Result<Experiment> {
        let mut exp = match (&self.config, &self.preset, default_preset) {
            (Some(path), _, _) => Experiment::from_file(path)?,
            (None, Some(name), _) => config::preset(name)?,
            (None, None, Some(name)) => config::preset(name)?,
            (None, None, None) => {
                return Err(gdamp::Error::param(
                    "config",
                    "no experiment given: pass --config FILE or --preset NAME",
                ))
            }
        };
        let o = self.overrides();
        if exp.drive.is_none() && o.has_drive_only() {
            return Err(gdamp::Error::param(
                "drive",
                "--drive-hz, --enclosure-mass-kg and --air-damping-n-s-m need a driven experiment (a [drive] section), e.g. --preset sack2013",
            ));
        }
        exp.apply(&o);
        exp.validate()?;
        Ok(exp)
    }
}
