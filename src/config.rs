//! Experiment files: one TOML file describes a set-up (box, spring or drive,
//! beads, restitution, gravity, initial state, camera, sensors).
//!
//! Built-in presets are named after their papers:
//!
//! * `bannerman2011`: seed 000 (Bannerman et al., PRE 84, 011301, 2011), the
//!   microgravity free-decay damper: 37 beads of 10 mm and 4.04 g in a 434 g
//!   box on a spring of unloaded frequency 1.23 Hz, released from 107.5 mm,
//!   e_pp = 0.75, e_pw = 0.76, 52 mm x 52 mm cross-section, 40 mm long.
//!   The box-to-beads mass ratio is the seed table's 434 / (37 x 4.04) = 2.90,
//!   not DynamO's default of 2.93; we follow the table.
//!
//! Units are SI and in every key's name. Command-line flags override the file
//! through [`Overrides`]. [`Experiment::validate`] names the key at fault.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A complete experiment description.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Short name (the preset's name, or the user's).
    #[serde(default)]
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The container.
    #[serde(rename = "box")]
    pub container: BoxConfig,
    /// The spring the box hangs on (free-decay experiments).
    #[serde(default)]
    pub spring: SpringConfig,
    /// A prescribed enclosure motion x = X sin(w t) (shaker experiments).
    /// When present, the spring is ignored and the walls have infinite mass.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drive: Option<DriveConfig>,
    /// The granulate.
    pub particles: ParticleConfig,
    /// Coefficients of restitution.
    pub restitution: RestitutionConfig,
    /// A constant gravity vector, m/s^2 (x along the box axis).
    #[serde(default)]
    pub gravity_m_s2: [f64; 3],
    /// Initial state.
    pub initial: InitialConfig,
    /// Run length, sampling and seed.
    #[serde(default)]
    pub run: RunConfig,
    /// How a camera films the run (used by `render`).
    #[serde(default)]
    pub camera: CameraConfig,
    /// The force and acceleration sensors of a driven run.
    #[serde(default)]
    pub sensors: SensorsConfig,
}

/// One sensor channel's imperfections (see `render::sensors`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChannelConfig {
    /// Standard deviation of white Gaussian noise, in the channel's unit.
    pub noise_std: f64,
    /// ADC resolution in bits (none: no quantisation).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quantisation_bits: Option<u32>,
    /// ADC full scale, channel units: codes span -full_scale..+full_scale.
    pub full_scale: f64,
    /// Delay of this channel (s); positive: late.
    pub lag_s: f64,
    /// First-order high-pass cut-off (IEPE coupling), Hz.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub highpass_hz: Option<f64>,
    /// An additive tone (e.g. the shaker's cooling fan): frequency (Hz).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tone_hz: Option<f64>,
    /// The tone's amplitude, channel units.
    pub tone_amplitude: f64,
    /// Calibration gain: the channel reads `gain` times the true value
    /// (1: calibrated; the `force-gain` effect of `diagnose`).
    #[serde(skip_serializing_if = "is_one")]
    pub gain: f64,
}

fn is_one(x: &f64) -> bool {
    *x == 1.0
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Default for ChannelConfig {
    fn default() -> Self {
        ChannelConfig {
            noise_std: 0.0,
            quantisation_bits: None,
            full_scale: 100.0,
            lag_s: 0.0,
            highpass_hz: None,
            tone_hz: None,
            tone_amplitude: 0.0,
            gain: 1.0,
        }
    }
}

/// The force transducer (N) and the accelerometer (m/s^2).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsConfig {
    /// The force transducer's chain (N).
    pub force: ChannelConfig,
    /// The accelerometer's chain (m/s^2).
    pub accel: ChannelConfig,
}

/// The box (container). Lengths are inner dimensions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxConfig {
    /// Inner length along x, between the end walls (m).
    pub length_m: f64,
    /// Inner width along y (m).
    pub width_m: f64,
    /// Inner height along z (m).
    pub height_m: f64,
    /// Mass of the box (m).
    pub mass_kg: f64,
}

/// The linear spring. Give `unloaded_hz` or `k_n_m`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpringConfig {
    /// Frequency of the empty box on the spring, f0 = sqrt(k/M) / 2 pi (Hz).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unloaded_hz: Option<f64>,
    /// Spring constant (N/m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_n_m: Option<f64>,
    /// Linear dashpot on the box, c in F = -c v (N s/m): air drag, spring
    /// losses (the `viscous-damping` extension). 0 by default.
    #[serde(default)]
    pub damping_n_s_m: f64,
    /// Cubic stiffness k3 (N/m^3): the spring force is -k s - k3 s^3 with
    /// s = x - u the spring's extension (the `spring-nonlinearity`
    /// extension); positive hardens, negative softens (then k + 3 k3 s^2
    /// must stay positive over the reachable amplitude). 0 by default.
    #[serde(default)]
    pub cubic_n_m3: f64,
    /// Amplitude U of a sinusoidal motion of the spring's anchor,
    /// u(t) = U sin(2 pi f_a t) (m); 0 (fixed anchor) by default. A
    /// disturbance for testing, outside the `diagnose` catalogue.
    #[serde(default)]
    pub anchor_amplitude_m: f64,
    /// Frequency f_a of the anchor's motion (Hz); 0 by default.
    #[serde(default)]
    pub anchor_freq_hz: f64,
}

/// Prescribed sinusoidal motion of the enclosure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveConfig {
    /// Drive frequency (Hz).
    pub freq_hz: f64,
    /// Displacement amplitude X of x = X sin(w t) (m).
    pub amplitude_m: f64,
    /// Mass of the enclosure, which adds M_enc a to the measured force (kg).
    #[serde(default)]
    pub enclosure_mass_kg: f64,
    /// Time before the sensors start recording (s); the recording starts at
    /// the first whole drive period after it, so the transient is left out.
    #[serde(default = "default_transient")]
    pub transient_s: f64,
    /// A viscous force c v on the moving enclosure (air drag), N s/m: the
    /// shaker supplies it, so it adds c v to the measured force (the
    /// `air-damping` effect of `diagnose`). 0 by default.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub air_damping_n_s_m: f64,
}

fn default_transient() -> f64 {
    2.0
}

/// The beads: all alike.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleConfig {
    /// Number of beads.
    pub n: usize,
    /// Diameter sigma (m).
    pub diameter_m: f64,
    /// Mass of one bead (kg).
    pub mass_kg: f64,
}

/// Constant coefficients of restitution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestitutionConfig {
    /// Bead-bead normal restitution.
    pub e_pp: f64,
    /// Bead-wall normal restitution (end walls and side walls).
    pub e_pw: f64,
    /// Inelastic-collapse remedy: collisions whose normal approach speed is
    /// below this are elastic (m/s). See `sim` for why the result does not
    /// depend on it.
    #[serde(default = "default_collapse_speed")]
    pub elastic_below_m_s: f64,
    /// Velocity-dependent restitution (viscoelastic spheres, leading order
    /// in the impact speed w): when set, e_pp and e_pw are the values at
    /// this impact speed, and e(w) = 1 - (1 - e) (w / v_ref)^(1/5) (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viscoelastic_v_ref_m_s: Option<f64>,
    /// Tangential restitution beta in [-1, 1] (rough spheres with rotation,
    /// the event-driven way of adding friction; the `particle-friction`
    /// extension): the contact points' tangential relative velocity becomes
    /// -beta times itself in bead-bead and bead-end-wall collisions.
    /// -1 (default): smooth, frictionless; +1: perfectly rough. Side walls stay smooth.
    #[serde(default = "default_beta")]
    pub tangential: f64,
}

fn default_beta() -> f64 {
    -1.0
}

fn default_collapse_speed() -> f64 {
    0.01
}

/// How the beads start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Arrangement {
    /// A random loose packing at rest against the +x end wall (seed 000's
    /// "collected" start, which Eq. 17 assumes).
    #[default]
    Collected,
    /// At random across the whole box, at rest.
    Spread,
}

/// Initial state of the box and beads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    /// Release displacement Delta0 of the box from the spring's rest position (m).
    pub amplitude_m: f64,
    /// Initial arrangement of the beads.
    #[serde(default)]
    pub arrangement: Arrangement,
    /// Optional CSV of bead centres relative to the box centre
    /// (`x_m,y_m,z_m`, one row per bead), used instead of `arrangement`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub positions_csv: Option<std::path::PathBuf>,
}

/// Run length, output sampling and random seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Simulated time (s).
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    /// Output sample rate (Hz).
    #[serde(default = "default_sample_hz")]
    pub sample_hz: f64,
    /// Seed of the initial arrangement.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

fn default_duration() -> f64 {
    10.0
}
fn default_sample_hz() -> f64 {
    1000.0
}
fn default_seed() -> u64 {
    1
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            duration_s: default_duration(),
            sample_hz: default_sample_hz(),
            seed: default_seed(),
        }
    }
}

/// The camera that films the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Frame rate (frames per second).
    #[serde(default = "default_fps")]
    pub fps: f64,
    /// Image scale (metres per pixel).
    #[serde(default = "default_scale")]
    pub scale_m_per_px: f64,
}

fn default_fps() -> f64 {
    500.0
}
fn default_scale() -> f64 {
    1.0 / 3000.0
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            fps: default_fps(),
            scale_m_per_px: default_scale(),
        }
    }
}

/// Names of the built-in presets.
pub const PRESETS: &[&str] = &["bannerman2011", "sack2013", "sack2013-vertical"];

/// The built-in preset `name`.
pub fn preset(name: &str) -> Result<Experiment> {
    match name {
        "bannerman2011" => Ok(bannerman2011()),
        "sack2013" => Ok(sack2013()),
        "sack2013-vertical" => Ok(sack2013_vertical()),
        _ => Err(Error::param(
            "preset",
            format!(
                "unknown preset `{name}`: expected one of {}",
                PRESETS.join(", ")
            ),
        )),
    }
}

fn bannerman2011() -> Experiment {
    Experiment {
        name: "bannerman2011".into(),
        description:
            "Seed 000: Bannerman et al., PRE 84, 011301 (2011), microgravity free-decay damper"
                .into(),
        container: BoxConfig {
            length_m: 0.040,
            width_m: 0.052,
            height_m: 0.052,
            mass_kg: 0.434,
        },
        spring: SpringConfig {
            unloaded_hz: Some(1.23),
            k_n_m: None,
            damping_n_s_m: 0.0,
            cubic_n_m3: 0.0,
            anchor_amplitude_m: 0.0,
            anchor_freq_hz: 0.0,
        },
        drive: None,
        particles: ParticleConfig {
            n: 37,
            diameter_m: 0.010,
            mass_kg: 0.00404,
        },
        restitution: RestitutionConfig {
            e_pp: 0.75,
            e_pw: 0.76,
            elastic_below_m_s: default_collapse_speed(),
            viscoelastic_v_ref_m_s: None,
            tangential: default_beta(),
        },
        gravity_m_s2: [0.0; 3],
        initial: InitialConfig {
            amplitude_m: 0.1075,
            arrangement: Arrangement::Collected,
            positions_csv: None,
        },
        run: RunConfig::default(),
        camera: CameraConfig::default(),
        sensors: SensorsConfig::default(),
    }
}

/// Seed 004 (after Sack et al. 2013): the microgravity shaker damper, a
/// 100 x 50 x 50 mm box driven along its length at 4 Hz, 473 steel beads of
/// 4 mm (7800 kg/m^3), no gravity. The beads start collected on one end wall.
fn sack2013() -> Experiment {
    let d = 0.004;
    let m = 7800.0 * std::f64::consts::PI / 6.0 * d * d * d;
    Experiment {
        name: "sack2013".into(),
        description:
            "Seed 004: Sack et al. microgravity shaker damper, 473 steel beads of 4 mm, 4 Hz".into(),
        container: BoxConfig {
            length_m: 0.100,
            width_m: 0.050,
            height_m: 0.050,
            mass_kg: 0.5,
        },
        spring: SpringConfig::default(),
        drive: Some(DriveConfig {
            freq_hz: 4.0,
            amplitude_m: 0.03,
            enclosure_mass_kg: 0.0,
            transient_s: default_transient(),
            air_damping_n_s_m: 0.0,
        }),
        particles: ParticleConfig {
            n: 473,
            diameter_m: d,
            mass_kg: m,
        },
        restitution: RestitutionConfig {
            e_pp: 0.75,
            e_pw: 0.76,
            elastic_below_m_s: default_collapse_speed(),
            viscoelastic_v_ref_m_s: None,
            tangential: default_beta(),
        },
        gravity_m_s2: [0.0; 3],
        initial: InitialConfig {
            amplitude_m: 0.0,
            arrangement: Arrangement::Collected,
            positions_csv: None,
        },
        run: RunConfig {
            duration_s: 7.0,
            sample_hz: 40_000.0,
            seed: 1,
        },
        camera: CameraConfig::default(),
        sensors: SensorsConfig::default(),
    }
}

/// sack2013's damper on the ground, driven vertically: the same box, beads
/// and drive (4 Hz, 30 mm, so Gamma = X w^2 / g = 1.93, near the
/// bouncing-bed optimum w^2 h / (g pi) = 1.84 of its 90 mm clearance),
/// with gravity along the drive axis. Gravity points to +x, the end wall
/// the collected start lies on, so the beads start at rest on the floor.
fn sack2013_vertical() -> Experiment {
    let mut e = sack2013();
    e.name = "sack2013-vertical".into();
    e.description =
        "sack2013's damper driven vertically on the ground (gravity 9.81 m/s^2 along the drive axis, towards +x)"
            .into();
    e.gravity_m_s2 = [9.81, 0.0, 0.0];
    e
}

/// Values given on the command line; each `Some` replaces the file's value.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// `container.length_m` (m).
    pub box_length_m: Option<f64>,
    /// `container.width_m` (m).
    pub box_width_m: Option<f64>,
    /// `container.height_m` (m).
    pub box_height_m: Option<f64>,
    /// `container.mass_kg` (kg).
    pub box_mass_kg: Option<f64>,
    /// `particles.n`.
    pub n_particles: Option<usize>,
    /// `particles.diameter_m` (m).
    pub particle_diameter_m: Option<f64>,
    /// `particles.mass_kg`, one bead (kg).
    pub particle_mass_kg: Option<f64>,
    /// `spring.unloaded_hz` (Hz); replaces a stated `k_n_m`.
    pub unloaded_hz: Option<f64>,
    /// `spring.k_n_m` (N/m); replaces a stated `unloaded_hz`.
    pub spring_k_n_m: Option<f64>,
    /// `spring.damping_n_s_m` (N s/m).
    pub spring_damping_n_s_m: Option<f64>,
    /// `spring.cubic_n_m3` (N/m^3).
    pub spring_cubic_n_m3: Option<f64>,
    /// `spring.anchor_amplitude_m` (m).
    pub anchor_amplitude_m: Option<f64>,
    /// `spring.anchor_freq_hz` (Hz).
    pub anchor_freq_hz: Option<f64>,
    /// `restitution.e_pp`.
    pub e_pp: Option<f64>,
    /// `restitution.e_pw`.
    pub e_pw: Option<f64>,
    /// `restitution.elastic_below_m_s` (m/s).
    pub elastic_below_m_s: Option<f64>,
    /// `restitution.viscoelastic_v_ref_m_s` (m/s).
    pub viscoelastic_v_ref_m_s: Option<f64>,
    /// `restitution.tangential` (beta, -1 to 1).
    pub tangential_restitution: Option<f64>,
    /// `initial.amplitude_m` (free decay) or `drive.amplitude_m` (shaker) (m).
    pub amplitude_m: Option<f64>,
    /// `gravity_m_s2` (m/s^2).
    pub gravity_m_s2: Option<[f64; 3]>,
    /// `run.duration_s` (s).
    pub duration_s: Option<f64>,
    /// `run.sample_hz` (Hz).
    pub sample_hz: Option<f64>,
    /// `run.seed`.
    pub seed: Option<u64>,
    /// `initial.arrangement`.
    pub initial: Option<Arrangement>,
    /// `initial.positions_csv`.
    pub positions_csv: Option<std::path::PathBuf>,
    /// `drive.freq_hz` (Hz).
    pub drive_hz: Option<f64>,
    /// `drive.enclosure_mass_kg` (kg).
    pub enclosure_mass_kg: Option<f64>,
    /// `drive.air_damping_n_s_m` (N s/m).
    pub air_damping_n_s_m: Option<f64>,
    /// `sensors.force.gain`.
    pub force_gain: Option<f64>,
    /// `sensors.force.noise_std` (N).
    pub force_noise_n: Option<f64>,
    /// `sensors.accel.noise_std` (m/s^2).
    pub accel_noise_m_s2: Option<f64>,
    /// `sensors.*.quantisation_bits` of both channels.
    pub adc_bits: Option<u32>,
    /// `sensors.accel.lag_s` (s).
    pub accel_lag_s: Option<f64>,
    /// `sensors.accel.highpass_hz` (Hz).
    pub accel_highpass_hz: Option<f64>,
    /// `sensors.force.tone_hz` and `tone_amplitude`: (Hz, N).
    pub force_tone: Option<[f64; 2]>,
}

impl Overrides {
    /// Whether a flag that only a driven experiment (`[drive]`) has is set.
    pub fn has_drive_only(&self) -> bool {
        self.drive_hz.is_some()
            || self.enclosure_mass_kg.is_some()
            || self.air_damping_n_s_m.is_some()
    }
}

impl Experiment {
    /// Reads an experiment file. Unknown keys and bad values are errors that
    /// name the file, the line and the key.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml(&text).map_err(|e| match e {
            Error::Parse { line, msg, .. } => Error::parse(path, line, msg),
            Error::Invalid(msg) => Error::file(path, msg),
            other => other,
        })
    }

    /// Parses an experiment from TOML text.
    pub fn from_toml(text: &str) -> Result<Self> {
        toml::from_str::<Experiment>(text).map_err(|e| {
            let msg = e.message().to_string();
            match e.span() {
                Some(span) => {
                    let line = text[..span.start.min(text.len())].matches('\n').count() as u64 + 1;
                    let shown = text.lines().nth(line as usize - 1).unwrap_or("").trim();
                    Error::Parse {
                        path: "<experiment>".into(),
                        line,
                        msg: format!("{msg} in `{shown}`"),
                    }
                }
                None => Error::invalid(msg),
            }
        })
    }

    /// The experiment as TOML text, ready to copy and edit.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("experiment serialises")
    }

    /// Applies command-line overrides.
    pub fn apply(&mut self, o: &Overrides) {
        macro_rules! set {
            ($field:expr, $v:expr) => {
                if let Some(v) = $v {
                    $field = v;
                }
            };
        }
        set!(self.container.length_m, o.box_length_m);
        set!(self.container.width_m, o.box_width_m);
        set!(self.container.height_m, o.box_height_m);
        set!(self.container.mass_kg, o.box_mass_kg);
        set!(self.particles.n, o.n_particles);
        set!(self.particles.diameter_m, o.particle_diameter_m);
        set!(self.particles.mass_kg, o.particle_mass_kg);
        if let Some(f) = o.unloaded_hz {
            self.spring.unloaded_hz = Some(f);
            self.spring.k_n_m = None;
        }
        if let Some(k) = o.spring_k_n_m {
            self.spring.k_n_m = Some(k);
            self.spring.unloaded_hz = None;
        }
        set!(self.spring.damping_n_s_m, o.spring_damping_n_s_m);
        set!(self.spring.cubic_n_m3, o.spring_cubic_n_m3);
        set!(self.spring.anchor_amplitude_m, o.anchor_amplitude_m);
        set!(self.spring.anchor_freq_hz, o.anchor_freq_hz);
        set!(self.restitution.e_pp, o.e_pp);
        set!(self.restitution.e_pw, o.e_pw);
        set!(self.restitution.elastic_below_m_s, o.elastic_below_m_s);
        set!(self.restitution.tangential, o.tangential_restitution);
        if o.viscoelastic_v_ref_m_s.is_some() {
            self.restitution.viscoelastic_v_ref_m_s = o.viscoelastic_v_ref_m_s;
        }
        set!(self.gravity_m_s2, o.gravity_m_s2);
        set!(self.run.duration_s, o.duration_s);
        set!(self.run.sample_hz, o.sample_hz);
        set!(self.run.seed, o.seed);
        set!(self.initial.arrangement, o.initial);
        set!(self.sensors.force.gain, o.force_gain);
        set!(self.sensors.force.noise_std, o.force_noise_n);
        set!(self.sensors.accel.noise_std, o.accel_noise_m_s2);
        set!(self.sensors.accel.lag_s, o.accel_lag_s);
        if let Some(b) = o.adc_bits {
            self.sensors.force.quantisation_bits = Some(b);
            self.sensors.accel.quantisation_bits = Some(b);
        }
        if o.accel_highpass_hz.is_some() {
            self.sensors.accel.highpass_hz = o.accel_highpass_hz;
        }
        if let Some([f, a]) = o.force_tone {
            self.sensors.force.tone_hz = Some(f);
            self.sensors.force.tone_amplitude = a;
        }
        if let Some(p) = &o.positions_csv {
            self.initial.positions_csv = Some(p.clone());
        }
        match &mut self.drive {
            Some(d) => {
                set!(d.amplitude_m, o.amplitude_m);
                set!(d.freq_hz, o.drive_hz);
                set!(d.enclosure_mass_kg, o.enclosure_mass_kg);
                set!(d.air_damping_n_s_m, o.air_damping_n_s_m);
            }
            None => set!(self.initial.amplitude_m, o.amplitude_m),
        }
    }

    /// Spring constant k (N/m), from `k_n_m` or from `unloaded_hz` and the box mass.
    pub fn spring_k_n_m(&self) -> f64 {
        match (self.spring.k_n_m, self.spring.unloaded_hz) {
            (Some(k), _) => k,
            (None, Some(f)) => self.container.mass_kg * (2.0 * std::f64::consts::PI * f).powi(2),
            (None, None) => f64::NAN,
        }
    }

    /// Total oscillating mass M + N m (kg).
    pub fn total_mass_kg(&self) -> f64 {
        self.container.mass_kg + self.particles.n as f64 * self.particles.mass_kg
    }

    /// Frequency if the granulate moved with the box, f0 sqrt(M / (M + N m)) (Hz).
    pub fn loaded_hz(&self) -> f64 {
        (self.spring_k_n_m() / self.total_mass_kg()).sqrt() / (2.0 * std::f64::consts::PI)
    }

    /// The cubic term and the anchor motion: finite values, a frequency for
    /// a moving anchor, and a softening spring that stays stiff
    /// (k + 3 k3 s^2 > 0) over the amplitude reachable from the release.
    fn validate_spring_extras(&self) -> Result<()> {
        let sp = &self.spring;
        for (key, v) in [
            ("spring.cubic_n_m3", sp.cubic_n_m3),
            ("spring.anchor_amplitude_m", sp.anchor_amplitude_m),
        ] {
            if !v.is_finite() {
                return Err(Error::param(
                    key,
                    format!("must be a finite number, got {v}"),
                ));
            }
        }
        let f_a = sp.anchor_freq_hz;
        if !(f_a.is_finite() && f_a >= 0.0) {
            return Err(Error::param(
                "spring.anchor_freq_hz",
                format!("must be a non-negative number, got {f_a}"),
            ));
        }
        if sp.anchor_amplitude_m != 0.0 && f_a == 0.0 {
            return Err(Error::param(
                "spring.anchor_freq_hz",
                format!(
                    "must be positive when spring.anchor_amplitude_m is set ({} m)",
                    sp.anchor_amplitude_m
                ),
            ));
        }
        let k3 = sp.cubic_n_m3;
        if k3 < 0.0 {
            // The well W(s) = k s^2/2 + k3 s^4/4 - M g s is convex for
            // |s| < s_lim; the box released at rest (widened by the anchor's
            // amplitude) stays inside if W at both ends of that range is
            // above its release energy.
            let k = self.spring_k_n_m();
            let f_g = self.container.mass_kg * self.gravity_m_s2[0];
            let w = |s: f64| s * s * (0.5 * k + 0.25 * k3 * s * s) - f_g * s;
            let s_lim = (k / (-3.0 * k3)).sqrt();
            let reach = self.initial.amplitude_m.abs() + sp.anchor_amplitude_m.abs();
            let level = w(reach).max(w(-reach)) + (f_g * sp.anchor_amplitude_m).abs();
            if reach >= s_lim || w(s_lim) <= level || w(-s_lim) <= level {
                return Err(Error::param(
                    "spring.cubic_n_m3",
                    format!(
                        "the softening spring (k3 = {k3} N/m^3, k = {k:.4} N/m) loses its stiffness at \
                         |x - u| = {s_lim:.4} m, where k + 3 k3 (x - u)^2 = 0, and the box released from \
                         {} m (anchor amplitude {} m) reaches that far; k + 3 k3 (x - u)^2 > 0 must hold \
                         over the reachable amplitude: reduce |k3| or the amplitude",
                        self.initial.amplitude_m, sp.anchor_amplitude_m
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Checks every value; the error names the key (as in the TOML file) and
    /// the range expected.
    pub fn validate(&self) -> Result<()> {
        fn positive(key: &str, v: f64) -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::param(
                    key,
                    format!("must be a positive number, got {v}"),
                ))
            }
        }
        fn unit(key: &str, v: f64) -> Result<()> {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(Error::param(key, format!("must lie in [0, 1], got {v}")))
            }
        }
        let b = &self.container;
        positive("box.length_m", b.length_m)?;
        positive("box.width_m", b.width_m)?;
        positive("box.height_m", b.height_m)?;
        positive("box.mass_kg", b.mass_kg)?;
        let p = &self.particles;
        positive("particles.diameter_m", p.diameter_m)?;
        positive("particles.mass_kg", p.mass_kg)?;
        for (key, side) in [
            ("box.length_m", b.length_m),
            ("box.width_m", b.width_m),
            ("box.height_m", b.height_m),
        ] {
            if p.n > 0 && side < p.diameter_m {
                return Err(Error::param(
                    key,
                    format!(
                        "box too small for its beads: {side} m is less than the bead diameter {} m",
                        p.diameter_m
                    ),
                ));
            }
        }
        // Random loose packing cannot exceed ~0.55 in a bounded box; refuse
        // fills the packer could never place.
        let v_box = b.length_m * b.width_m * b.height_m;
        let v_beads = p.n as f64 * std::f64::consts::PI / 6.0 * p.diameter_m.powi(3);
        if v_beads > 0.5 * v_box {
            return Err(Error::param(
                "particles.n",
                format!(
                    "box too small for its beads: {} beads fill {:.0} % of the box volume; at most 50 % can be placed",
                    p.n,
                    100.0 * v_beads / v_box
                ),
            ));
        }
        let r = &self.restitution;
        unit("restitution.e_pp", r.e_pp)?;
        unit("restitution.e_pw", r.e_pw)?;
        if !(r.elastic_below_m_s.is_finite() && r.elastic_below_m_s >= 0.0) {
            return Err(Error::param(
                "restitution.elastic_below_m_s",
                format!("must be a non-negative number, got {}", r.elastic_below_m_s),
            ));
        }
        if !(-1.0..=1.0).contains(&r.tangential) {
            return Err(Error::param(
                "restitution.tangential",
                format!("must lie in [-1, 1], got {}", r.tangential),
            ));
        }
        if let Some(v) = r.viscoelastic_v_ref_m_s {
            positive("restitution.viscoelastic_v_ref_m_s", v)?;
        }
        if self.gravity_m_s2.iter().any(|g| !g.is_finite()) {
            return Err(Error::param("gravity_m_s2", "must be three finite numbers"));
        }
        match &self.drive {
            Some(d) => {
                positive("drive.freq_hz", d.freq_hz)?;
                if !(d.amplitude_m.is_finite() && d.amplitude_m >= 0.0) {
                    return Err(Error::param(
                        "drive.amplitude_m",
                        format!("must be >= 0, got {}", d.amplitude_m),
                    ));
                }
                if !(d.transient_s.is_finite() && d.transient_s >= 0.0) {
                    return Err(Error::param(
                        "drive.transient_s",
                        format!("must be >= 0, got {}", d.transient_s),
                    ));
                }
                let period = 1.0 / d.freq_hz;
                let start = (d.transient_s / period).ceil() * period;
                if self.run.duration_s < start + 2.0 * period {
                    return Err(Error::param(
                        "run.duration_s",
                        format!(
                            "a driven run needs at least two drive periods after the transient: {} s < {} s",
                            self.run.duration_s,
                            start + 2.0 * period
                        ),
                    ));
                }
                if !(d.enclosure_mass_kg.is_finite() && d.enclosure_mass_kg >= 0.0) {
                    return Err(Error::param(
                        "drive.enclosure_mass_kg",
                        format!("must be >= 0, got {}", d.enclosure_mass_kg),
                    ));
                }
                if !(d.air_damping_n_s_m.is_finite() && d.air_damping_n_s_m >= 0.0) {
                    return Err(Error::param(
                        "drive.air_damping_n_s_m",
                        format!("must be >= 0, got {}", d.air_damping_n_s_m),
                    ));
                }
                for (key, c) in [
                    ("sensors.force.gain", &self.sensors.force),
                    ("sensors.accel.gain", &self.sensors.accel),
                ] {
                    if !(c.gain.is_finite() && c.gain > 0.0) {
                        return Err(Error::param(key, format!("must be > 0, got {}", c.gain)));
                    }
                }
            }
            None => {
                match (self.spring.k_n_m, self.spring.unloaded_hz) {
                    (Some(_), Some(_)) => {
                        return Err(Error::param(
                            "spring",
                            "give either k_n_m or unloaded_hz, not both",
                        ))
                    }
                    (None, None) => {
                        return Err(Error::param("spring", "give k_n_m or unloaded_hz"))
                    }
                    (Some(k), None) => positive("spring.k_n_m", k)?,
                    (None, Some(f)) => positive("spring.unloaded_hz", f)?,
                }
                let c = self.spring.damping_n_s_m;
                let critical = 2.0 * (self.spring_k_n_m() * self.container.mass_kg).sqrt();
                if !(c.is_finite() && c >= 0.0 && c < critical) {
                    return Err(Error::param(
                        "spring.damping_n_s_m",
                        format!("must lie in [0, {critical:.4}) (below critical damping), got {c}"),
                    ));
                }
                if !self.initial.amplitude_m.is_finite() {
                    return Err(Error::param(
                        "initial.amplitude_m",
                        "must be a finite number",
                    ));
                }
                self.validate_spring_extras()?;
            }
        }
        positive("run.duration_s", self.run.duration_s)?;
        positive("run.sample_hz", self.run.sample_hz)?;
        positive("camera.fps", self.camera.fps)?;
        positive("camera.scale_m_per_px", self.camera.scale_m_per_px)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_and_drive_overrides_reach_the_experiment() {
        let mut e = preset("sack2013").unwrap();
        e.apply(&Overrides {
            drive_hz: Some(6.0),
            enclosure_mass_kg: Some(0.7),
            force_noise_n: Some(0.03),
            accel_noise_m_s2: Some(0.2),
            adc_bits: Some(14),
            accel_lag_s: Some(-2e-4),
            accel_highpass_hz: Some(0.5),
            force_tone: Some([120.0, 0.05]),
            force_gain: Some(1.02),
            ..Default::default()
        });
        let d = e.drive.as_ref().unwrap();
        assert_eq!((d.freq_hz, d.enclosure_mass_kg), (6.0, 0.7));
        let (f, a) = (&e.sensors.force, &e.sensors.accel);
        assert_eq!((f.noise_std, a.noise_std), (0.03, 0.2));
        assert_eq!(
            (f.quantisation_bits, a.quantisation_bits),
            (Some(14), Some(14))
        );
        assert_eq!((a.lag_s, a.highpass_hz), (-2e-4, Some(0.5)));
        assert_eq!(
            (f.tone_hz, f.tone_amplitude, f.gain),
            (Some(120.0), 0.05, 1.02)
        );
        e.validate().unwrap();
        assert!(!Overrides::default().has_drive_only());
    }

    #[test]
    fn preset_round_trips_through_toml() {
        let e = preset("bannerman2011").unwrap();
        let back = Experiment::from_toml(&e.to_toml()).unwrap();
        assert_eq!(e, back);
        e.validate().unwrap();
        assert!(
            (e.spring_k_n_m() - 25.92).abs() < 0.01,
            "{}",
            e.spring_k_n_m()
        );
        assert!((e.loaded_hz() - 1.061).abs() < 1e-3, "{}", e.loaded_hz());
    }

    #[test]
    fn unknown_key_names_line_and_key() {
        let mut text = preset("bannerman2011").unwrap().to_toml();
        text.push_str("\n[extra]\nfoo = 1\n");
        let err = Experiment::from_toml(&text).unwrap_err().to_string();
        assert!(err.contains("extra"), "{err}");
        let line = text.lines().position(|l| l.starts_with("[extra]")).unwrap() + 1;
        assert!(err.contains(&format!(":{line}:")), "{err} vs line {line}");
    }

    #[test]
    fn validation_names_the_key() {
        let mut e = preset("bannerman2011").unwrap();
        e.container.mass_kg = -1.0;
        assert!(e
            .validate()
            .unwrap_err()
            .to_string()
            .contains("box.mass_kg"));
        let mut e = preset("bannerman2011").unwrap();
        e.restitution.e_pp = 1.2;
        assert!(e.validate().unwrap_err().to_string().contains("e_pp"));
        let mut e = preset("bannerman2011").unwrap();
        e.container.width_m = 0.005;
        assert!(e.validate().unwrap_err().to_string().contains("too small"));
        assert!(preset("nope").is_err());
    }

    #[test]
    fn vertical_preset_has_gravity_along_the_drive() {
        let e = preset("sack2013-vertical").unwrap();
        e.validate().unwrap();
        assert_eq!(e.gravity_m_s2, [9.81, 0.0, 0.0]);
        let mut flat = preset("sack2013").unwrap();
        flat.gravity_m_s2 = e.gravity_m_s2;
        assert_eq!(flat.drive, e.drive);
        assert_eq!(flat.particles, e.particles);
        assert_eq!(Experiment::from_toml(&e.to_toml()).unwrap(), e);
    }

    #[test]
    fn overrides_replace_values() {
        let mut e = preset("bannerman2011").unwrap();
        e.apply(&Overrides {
            box_length_m: Some(0.065),
            spring_k_n_m: Some(30.0),
            ..Default::default()
        });
        assert_eq!(e.container.length_m, 0.065);
        assert_eq!(e.spring.k_n_m, Some(30.0));
        assert_eq!(e.spring.unloaded_hz, None);
        e.validate().unwrap();
    }
}
