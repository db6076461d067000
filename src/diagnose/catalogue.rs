//! The catalogue of candidate causes: physical extensions of the simulator,
//! each a real option of `gdamp simulate` with one or two parameters.

use crate::config::Experiment;
use serde::Serialize;

/// One fitted parameter of a candidate.
#[derive(Debug, Clone, Serialize)]
pub struct ParamSpec {
    /// Name with unit, as reported (`damping_n_s_m`).
    pub name: &'static str,
    /// Value where the fit starts (usually "no effect").
    pub start: f64,
    /// Finite-difference step of the fit, about the smallest size that shows.
    pub step: f64,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// Fitted in log10 (a scale parameter).
    pub log: bool,
}

/// A candidate cause (or the baseline restitution fit of `--fit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Effect {
    /// A linear dashpot on the spring: `spring.damping_n_s_m`.
    ViscousDamping,
    /// A constant acceleration in the x-y plane: `gravity_m_s2[0..2]`.
    ResidualGravity,
    /// A cubic spring force -k3 x^3: `spring.cubic_n_m3`.
    SpringNonlinearity,
    /// e falls with impact speed: `restitution.viscoelastic_v_ref_m_s`.
    VelocityDependentRestitution,
    /// Rough spheres: `restitution.tangential`.
    ParticleFriction,
    /// Box and bead masses differ from the stated ones (the spring is kept).
    MassError,
    /// The camera's true frame rate differs from the nominal one.
    TimingError,
    /// The restitution coefficients (`--fit e_pp,e_pw`), not a cause.
    Restitution,
}

/// The catalogue, in report order.
pub const CATALOGUE: &[Effect] = &[
    Effect::ViscousDamping,
    Effect::ResidualGravity,
    Effect::SpringNonlinearity,
    Effect::VelocityDependentRestitution,
    Effect::ParticleFriction,
    Effect::MassError,
    Effect::TimingError,
];

impl Effect {
    /// The catalogue name (`viscous-damping`).
    pub fn name(self) -> &'static str {
        match self {
            Effect::ViscousDamping => "viscous-damping",
            Effect::ResidualGravity => "residual-gravity",
            Effect::SpringNonlinearity => "spring-nonlinearity",
            Effect::VelocityDependentRestitution => "velocity-dependent-restitution",
            Effect::ParticleFriction => "particle-friction",
            Effect::MassError => "mass-error",
            Effect::TimingError => "timing-error",
            Effect::Restitution => "restitution",
        }
    }

    /// Looks a catalogue entry up by name.
    pub fn from_name(name: &str) -> Option<Effect> {
        CATALOGUE.iter().copied().find(|e| e.name() == name)
    }

    /// What the extension is, in one line.
    pub fn describe(self) -> &'static str {
        match self {
            Effect::ViscousDamping => "a linear dashpot on the spring (air, spring losses)",
            Effect::ResidualGravity => "a constant acceleration in the x-y plane",
            Effect::SpringNonlinearity => "a cubic spring force, F = -k x - k3 x^3",
            Effect::VelocityDependentRestitution => {
                "restitution falling with impact speed, e(w) = 1 - (1 - e)(w / v_ref)^(1/5)"
            }
            Effect::ParticleFriction => "rough spheres with rotation (tangential restitution)",
            Effect::MassError => "box and bead masses differ from the stated values",
            Effect::TimingError => "the camera's true frame rate differs from the nominal one",
            Effect::Restitution => "the restitution coefficients e_pp and e_pw",
        }
    }

    /// The one measurement that isolates this effect from the others.
    pub fn isolating_measurement(self) -> &'static str {
        match self {
            Effect::ViscousDamping => {
                "a free decay of the empty box (no beads): only a dashpot damps it"
            }
            Effect::ResidualGravity => {
                "the flight's accelerometer record, or the rest position with the beads removed"
            }
            Effect::SpringNonlinearity => {
                "a static force-displacement calibration of the spring, or the empty box's period at two amplitudes"
            }
            Effect::VelocityDependentRestitution => {
                "single-bead drop tests at several impact speeds (e against speed)"
            }
            Effect::ParticleFriction => {
                "filming the beads' rotation, or bead-on-bead oblique impacts"
            }
            Effect::MassError => "weighing the box and the beads",
            Effect::TimingError => {
                "filming a reference clock or strobe to calibrate the frame rate"
            }
            Effect::Restitution => "single-bead drop tests",
        }
    }

    /// The fitted parameters, for experiment `exp` (whose stated values set
    /// the starts of the mass and restitution fits).
    pub fn params(self, exp: &Experiment) -> Vec<ParamSpec> {
        let p = |name, start, step, lo, hi| ParamSpec {
            name,
            start,
            step,
            lo,
            hi,
            log: false,
        };
        match self {
            Effect::ViscousDamping => {
                // Step: a damping ratio of about 0.2 %.
                let c = 0.004 * (exp.spring_k_n_m() * exp.total_mass_kg()).sqrt();
                vec![p("damping_n_s_m", 0.0, c, 0.0, 1e3 * c)]
            }
            Effect::ResidualGravity => vec![
                p("g_x_m_s2", 0.0, 0.03, -2.0, 2.0),
                p("g_y_m_s2", 0.0, 0.1, -2.0, 2.0),
            ],
            Effect::SpringNonlinearity => {
                // Step: a 0.5 % stiffening at the release amplitude.
                let d = exp.initial.amplitude_m.abs().max(1e-6);
                let s = 0.005 * exp.spring_k_n_m() / (d * d);
                vec![p("cubic_n_m3", 0.0, s, -60.0 * s, 60.0 * s)]
            }
            Effect::VelocityDependentRestitution => {
                // Start at the box's peak speed, the typical impact speed.
                let v = exp.initial.amplitude_m.abs()
                    * (exp.spring_k_n_m() / exp.total_mass_kg()).sqrt();
                vec![ParamSpec {
                    name: "v_ref_m_s",
                    start: v.max(1e-3).log10(),
                    step: 0.15,
                    lo: -3.0,
                    hi: 2.0,
                    log: true,
                }]
            }
            Effect::ParticleFriction => vec![p("tangential_restitution", -1.0, 0.15, -1.0, 1.0)],
            Effect::MassError => {
                let (m, mp) = (exp.container.mass_kg, exp.particles.mass_kg);
                vec![
                    p("box_mass_kg", m, 0.02 * m, 0.2 * m, 5.0 * m),
                    p("particle_mass_kg", mp, 0.04 * mp, 0.2 * mp, 5.0 * mp),
                ]
            }
            Effect::TimingError => vec![p("frame_rate_ratio", 1.0, 0.003, 0.5, 2.0)],
            Effect::Restitution => vec![
                p("e_pp", exp.restitution.e_pp, 0.03, 0.05, 1.0),
                p("e_pw", exp.restitution.e_pw, 0.03, 0.05, 1.0),
            ],
        }
    }

    /// Whether the effect needs new simulations (timing rescales the baseline's).
    pub fn needs_simulation(self) -> bool {
        !matches!(self, Effect::TimingError)
    }

    /// The experiment with the effect switched on at parameters `p` (in
    /// natural units, not log). The spring constant is kept as stated.
    pub fn apply(self, exp: &Experiment, p: &[f64]) -> Experiment {
        let mut e = exp.clone();
        match self {
            Effect::ViscousDamping => e.spring.damping_n_s_m = exp.spring.damping_n_s_m + p[0],
            Effect::ResidualGravity => {
                e.gravity_m_s2[0] = exp.gravity_m_s2[0] + p[0];
                e.gravity_m_s2[1] = exp.gravity_m_s2[1] + p[1];
            }
            Effect::SpringNonlinearity => e.spring.cubic_n_m3 = exp.spring.cubic_n_m3 + p[0],
            Effect::VelocityDependentRestitution => {
                e.restitution.viscoelastic_v_ref_m_s = Some(p[0])
            }
            Effect::ParticleFriction => e.restitution.tangential = p[0],
            Effect::MassError => {
                let k = exp.spring_k_n_m();
                e.spring.k_n_m = Some(k);
                e.spring.unloaded_hz = None;
                e.container.mass_kg = p[0];
                e.particles.mass_kg = p[1];
            }
            Effect::TimingError => {}
            Effect::Restitution => {
                e.restitution.e_pp = p[0];
                e.restitution.e_pw = p[1];
            }
        }
        e
    }

    /// Factor from true time to the record's time stamps (timing error only).
    pub fn time_scale(self, p: &[f64]) -> f64 {
        match self {
            Effect::TimingError => p[0],
            _ => 1.0,
        }
    }

    /// `gdamp simulate` flags that switch the effect on at `p` (natural units).
    pub fn flags(self, exp: &Experiment, p: &[f64]) -> String {
        match self {
            Effect::ViscousDamping => format!(
                "--spring-damping-n-s-m {:.6}",
                exp.spring.damping_n_s_m + p[0]
            ),
            Effect::ResidualGravity => format!(
                "--gravity-m-s2 {:.6},{:.6},{:.6}",
                exp.gravity_m_s2[0] + p[0],
                exp.gravity_m_s2[1] + p[1],
                exp.gravity_m_s2[2]
            ),
            Effect::SpringNonlinearity => {
                format!("--spring-cubic-n-m3 {:.6}", exp.spring.cubic_n_m3 + p[0])
            }
            Effect::VelocityDependentRestitution => {
                format!("--viscoelastic-v-ref-m-s {:.6}", p[0])
            }
            Effect::ParticleFriction => format!("--tangential-restitution {:.6}", p[0]),
            Effect::MassError => format!(
                "--spring-k-n-m {:.6} --box-mass-kg {:.6} --particle-mass-kg {:.8}",
                exp.spring_k_n_m(),
                p[0],
                p[1]
            ),
            Effect::TimingError => format!(
                "(not a simulator option: multiply the record's t_s by {:.6}, or set the camera's \
                 fps to {:.6} times the nominal)",
                1.0 / p[0],
                p[0]
            ),
            Effect::Restitution => format!("--e-pp {:.6} --e-pw {:.6}", p[0], p[1]),
        }
    }
}
