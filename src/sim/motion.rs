//! The box's motion between events.
//!
//! * On a spring: M x'' = -k x + M g_x, so between bead collisions the box
//!   moves harmonically about x_eq = M g_x / k with omega = sqrt(k / M).
//!   A bead collision changes the box's velocity; [`BoxMotion::kick`] restarts
//!   the closed form from the new state.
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

/// How the box moves.
#[derive(Debug, Clone)]
pub enum BoxMotion {
    /// Harmonic on a spring; state referenced at `t0_s`.
    Spring {
        mass_kg: f64,
        k_n_m: f64,
        omega_rad_s: f64,
        x_eq_m: f64,
        t0_s: f64,
        x0_m: f64,
        v0_m_s: f64,
        /// Cumulative spring impulse -k \int x dt up to `t0_s` (N s).
        impulse_n_s: f64,
    },
    /// Prescribed x = X sin(w t).
    Driven { amplitude_m: f64, omega_rad_s: f64 },
}

impl BoxMotion {
    /// A box of `mass_kg` on a spring `k_n_m`, released at rest from `x0_m`.
    pub fn spring(mass_kg: f64, k_n_m: f64, g_x_m_s2: f64, x0_m: f64) -> Self {
        BoxMotion::Spring {
            mass_kg,
            k_n_m,
            omega_rad_s: (k_n_m / mass_kg).sqrt(),
            x_eq_m: mass_kg * g_x_m_s2 / k_n_m,
            t0_s: 0.0,
            x0_m,
            v0_m_s: 0.0,
            impulse_n_s: 0.0,
        }
    }

    /// The state at absolute time `t_s`.
    #[inline]
    pub fn at(&self, t_s: f64) -> BoxState {
        match *self {
            BoxMotion::Spring {
                omega_rad_s: w,
                x_eq_m,
                t0_s,
                x0_m,
                v0_m_s,
                ..
            } => {
                let (s, c) = (w * (t_s - t0_s)).sin_cos();
                let a0 = x0_m - x_eq_m;
                let b0 = v0_m_s / w;
                let dx = a0 * c + b0 * s;
                BoxState {
                    x_m: x_eq_m + dx,
                    v_m_s: w * (b0 * c - a0 * s),
                    a_m_s2: -w * w * dx,
                }
            }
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
        match *self {
            BoxMotion::Spring {
                omega_rad_s: w,
                x_eq_m,
                x0_m,
                v0_m_s,
                ..
            } => {
                let a0 = x0_m - x_eq_m;
                let b0 = v0_m_s / w;
                // 1 + 1e-12 covers the rounding of the closed form.
                w * w * (a0 * a0 + b0 * b0).sqrt() * (1.0 + 1e-12)
            }
            BoxMotion::Driven {
                amplitude_m,
                omega_rad_s: w,
            } => amplitude_m * w * w * (1.0 + 1e-12),
        }
    }

    /// Mass of the box, or `None` for a prescribed (infinitely heavy) motion.
    pub fn mass_kg(&self) -> Option<f64> {
        match *self {
            BoxMotion::Spring { mass_kg, .. } => Some(mass_kg),
            BoxMotion::Driven { .. } => None,
        }
    }

    /// Period of the box's free (or driven) motion (s).
    pub fn period_s(&self) -> f64 {
        let w = match *self {
            BoxMotion::Spring { omega_rad_s, .. } | BoxMotion::Driven { omega_rad_s, .. } => {
                omega_rad_s
            }
        };
        2.0 * std::f64::consts::PI / w
    }

    /// Changes the box velocity by `dv_m_s` at time `t_s` (a bead collision).
    pub fn kick(&mut self, t_s: f64, dv_m_s: f64) {
        let impulse = self.spring_impulse(t_s);
        let st = self.at(t_s);
        if let BoxMotion::Spring {
            t0_s,
            x0_m,
            v0_m_s,
            impulse_n_s,
            ..
        } = self
        {
            *t0_s = t_s;
            *x0_m = st.x_m;
            *v0_m_s = st.v_m_s + dv_m_s;
            *impulse_n_s = impulse;
        }
    }

    /// Cumulative spring impulse -k \int_0^t x dt (N s); zero when driven.
    pub fn spring_impulse(&self, t_s: f64) -> f64 {
        match *self {
            BoxMotion::Spring {
                k_n_m,
                omega_rad_s: w,
                x_eq_m,
                t0_s,
                x0_m,
                v0_m_s,
                impulse_n_s,
                ..
            } => {
                let tau = t_s - t0_s;
                let (s, c) = (w * tau).sin_cos();
                let a0 = x0_m - x_eq_m;
                let b0 = v0_m_s / w;
                let integral = x_eq_m * tau + (a0 * s + b0 * (1.0 - c)) / w;
                impulse_n_s - k_n_m * integral
            }
            BoxMotion::Driven { .. } => 0.0,
        }
    }
}
