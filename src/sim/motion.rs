//! The box's motion between events.
//!
//! * On a spring, with an optional linear dashpot c (air, spring losses):
//!   M x'' = -k x - c x' + M g_x. Between bead collisions the box moves as a
//!   damped oscillator about x_eq = M g_x / k:
//!   x - x_eq = e^(-gamma t) (A cos(w_d t) + B sin(w_d t)), gamma = c / 2M,
//!   w_d = sqrt(k/M - gamma^2). A bead collision changes the box's velocity;
//!   [`BoxMotion::kick`] restarts the closed form from the new state.
//! * Driven (shaker): x = X sin(w t), prescribed, walls of infinite mass.
//!
//! Both give the state at any time in closed form, and a bound on the box's
//! acceleration over all future times, which the end-wall root finder needs.

/// Position, velocity and acceleration of the box at one time.
#[derive(Debug, Clone, Copy)]
pub struct BoxState {
    pub x_m: f64,
    pub v_m_s: f64,
    pub a_m_s2: f64,
}

/// A box on a spring: constants and the state at the last kick.
#[derive(Debug, Clone)]
pub struct SpringBox {
    pub mass_kg: f64,
    pub k_n_m: f64,
    /// Dashpot coefficient c (N s/m).
    pub damping_n_s_m: f64,
    pub g_x_m_s2: f64,
    omega0: f64,
    gamma: f64,
    omega_d: f64,
    x_eq_m: f64,
    t0_s: f64,
    x0_m: f64,
    v0_m_s: f64,
    /// Spring and dashpot impulse up to `t0_s` (N s).
    impulse_n_s: f64,
    /// Energy taken by the dashpot up to `t0_s` (J).
    dashpot_j: f64,
}

/// How the box moves.
#[derive(Debug, Clone)]
pub enum BoxMotion {
    /// On a spring (and dashpot).
    Spring(SpringBox),
    /// Prescribed x = X sin(w t).
    Driven { amplitude_m: f64, omega_rad_s: f64 },
}

impl SpringBox {
    /// (A, B) of the closed form from the reference state.
    #[inline]
    fn coeffs(&self) -> (f64, f64) {
        let a = self.x0_m - self.x_eq_m;
        (a, (self.v0_m_s + self.gamma * a) / self.omega_d)
    }

    #[inline]
    fn at(&self, t_s: f64) -> BoxState {
        let tau = t_s - self.t0_s;
        let (a, b) = self.coeffs();
        let (s, c) = (self.omega_d * tau).sin_cos();
        let decay = if self.gamma == 0.0 {
            1.0
        } else {
            (-self.gamma * tau).exp()
        };
        let dx = decay * (a * c + b * s);
        let v = decay
            * ((self.omega_d * b - self.gamma * a) * c - (self.omega_d * a + self.gamma * b) * s);
        BoxState {
            x_m: self.x_eq_m + dx,
            v_m_s: v,
            a_m_s2: -self.omega0 * self.omega0 * dx - 2.0 * self.gamma * v,
        }
    }

    /// Mechanical energy of the box: kinetic + spring - gravity work.
    #[inline]
    fn mech_j(&self, st: &BoxState) -> f64 {
        0.5 * self.mass_kg * st.v_m_s * st.v_m_s + 0.5 * self.k_n_m * st.x_m * st.x_m
            - self.mass_kg * self.g_x_m_s2 * st.x_m
    }
}

impl BoxMotion {
    /// A box of `mass_kg` on a spring `k_n_m` with dashpot `damping_n_s_m`,
    /// released at rest from `x0_m`.
    pub fn spring(mass_kg: f64, k_n_m: f64, damping_n_s_m: f64, g_x_m_s2: f64, x0_m: f64) -> Self {
        let omega0 = (k_n_m / mass_kg).sqrt();
        let gamma = damping_n_s_m / (2.0 * mass_kg);
        BoxMotion::Spring(SpringBox {
            mass_kg,
            k_n_m,
            damping_n_s_m,
            g_x_m_s2,
            omega0,
            gamma,
            omega_d: (omega0 * omega0 - gamma * gamma).max(0.0).sqrt(),
            x_eq_m: mass_kg * g_x_m_s2 / k_n_m,
            t0_s: 0.0,
            x0_m,
            v0_m_s: 0.0,
            impulse_n_s: 0.0,
            dashpot_j: 0.0,
        })
    }

    /// The state at absolute time `t_s`.
    #[inline]
    pub fn at(&self, t_s: f64) -> BoxState {
        match self {
            BoxMotion::Spring(s) => s.at(t_s),
            BoxMotion::Driven {
                amplitude_m,
                omega_rad_s: w,
            } => {
                let (s, c) = (w * t_s).sin_cos();
                BoxState {
                    x_m: amplitude_m * s,
                    v_m_s: amplitude_m * w * c,
                    a_m_s2: -amplitude_m * w * w * s,
                }
            }
        }
    }

    /// The largest |acceleration| the box can have from now until the next kick.
    #[inline]
    pub fn accel_bound(&self) -> f64 {
        match self {
            BoxMotion::Spring(s) => {
                let (a, b) = s.coeffs();
                // |x - x_eq| <= R and |v| <= w0 R for all later times.
                let r = (a * a + b * b).sqrt();
                (s.omega0 * s.omega0 + 2.0 * s.gamma * s.omega0) * r * (1.0 + 1e-12)
            }
            BoxMotion::Driven {
                amplitude_m,
                omega_rad_s: w,
            } => amplitude_m * w * w * (1.0 + 1e-12),
        }
    }

    /// Mass of the box, or `None` for a prescribed (infinitely heavy) motion.
    pub fn mass_kg(&self) -> Option<f64> {
        match self {
            BoxMotion::Spring(s) => Some(s.mass_kg),
            BoxMotion::Driven { .. } => None,
        }
    }

    /// Period of the box's free (or driven) motion (s).
    pub fn period_s(&self) -> f64 {
        let w = match self {
            BoxMotion::Spring(s) => s.omega0,
            BoxMotion::Driven { omega_rad_s, .. } => *omega_rad_s,
        };
        2.0 * std::f64::consts::PI / w
    }

    /// Changes the box velocity by `dv_m_s` at time `t_s` (a bead collision).
    pub fn kick(&mut self, t_s: f64, dv_m_s: f64) {
        let impulse = self.external_impulse(t_s);
        let dashpot = self.dashpot_loss(t_s);
        if let BoxMotion::Spring(s) = self {
            let st = s.at(t_s);
            s.t0_s = t_s;
            s.x0_m = st.x_m;
            s.v0_m_s = st.v_m_s + dv_m_s;
            s.impulse_n_s = impulse;
            s.dashpot_j = dashpot;
        }
    }

    /// Cumulative impulse of the spring and dashpot on the box,
    /// -\int_0^t (k x + c x') dt (N s); zero when driven.
    pub fn external_impulse(&self, t_s: f64) -> f64 {
        match self {
            BoxMotion::Spring(s) => {
                let tau = t_s - s.t0_s;
                let (a, b) = s.coeffs();
                let (g, wd) = (s.gamma, s.omega_d);
                let (sn, cs) = (wd * tau).sin_cos();
                let decay = (-g * tau).exp();
                // \int_0^tau e^{-g u} cos(wd u) du and ... sin(wd u) du.
                let den = g * g + wd * wd;
                let ic = (g - decay * (g * cs - wd * sn)) / den;
                let is = (wd - decay * (g * sn + wd * cs)) / den;
                let integral_x = s.x_eq_m * tau + a * ic + b * is;
                let dx = s.at(t_s).x_m - s.x0_m;
                s.impulse_n_s - s.k_n_m * integral_x - s.damping_n_s_m * dx
            }
            BoxMotion::Driven { .. } => 0.0,
        }
    }

    /// Energy taken by the dashpot from 0 to `t_s` (J): the box's loss of
    /// mechanical energy between kicks, summed.
    pub fn dashpot_loss(&self, t_s: f64) -> f64 {
        match self {
            BoxMotion::Spring(s) if s.damping_n_s_m > 0.0 => {
                let start = BoxState {
                    x_m: s.x0_m,
                    v_m_s: s.v0_m_s,
                    a_m_s2: 0.0,
                };
                s.dashpot_j + s.mech_j(&start) - s.mech_j(&s.at(t_s))
            }
            _ => 0.0,
        }
    }
}
