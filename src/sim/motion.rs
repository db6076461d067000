//! The box's motion between events.
//!
//! * On a linear spring, with an optional linear dashpot c (air, spring
//!   losses): M x'' = -k x - c x' + M g_x. Between bead collisions the box
//!   moves as a damped oscillator about x_eq = M g_x / k:
//!   x - x_eq = e^(-gamma t) (A cos(w_d t) + B sin(w_d t)), gamma = c / 2M,
//!   w_d = sqrt(k/M - gamma^2). A bead collision changes the box's velocity;
//!   [`BoxMotion::kick`] restarts the closed form from the new state.
//! * On a nonlinear or disturbed spring ([`SpringExtras`]): a cubic term k3
//!   and an anchor moving as u(t) = U sin(2 pi f_a t),
//!   M x'' = -k s - k3 s^3 - c x' + M g_x with s = x - u(t). No closed form:
//!   [`NumericBox`] integrates it with a Taylor-series method of degree
//!   [`TAYLOR_ORDER`] (the coefficients follow from the ODE by recurrence;
//!   the step is set so the last terms are below 1e-16 of the motion's
//!   size), which also gives dense output: between nodes the state is the
//!   polynomial itself, so x, v and a are mutually consistent. Steps are
//!   taken lazily as later times are asked for and restarted at each kick.
//! * Driven (shaker): x = X sin(w t), prescribed, walls of infinite mass.
//!
//! Each gives a bound on |box acceleration| over a time span before the next
//! kick ([`BoxMotion::accel_bound_over`]), which the end-wall root finder needs
//! to never miss a contact. For the numerical motion it comes from energy:
//! with the well W(s) = k s^2/2 + k3 s^4/4 - M g_x s and
//! E = M v^2/2 + W(s) - M g_x u, the dashpot only lowers E and the anchor
//! injects at most |V'(s)| |U| w_a per unit time (V' = k s + k3 s^3), so over
//! a span H, E <= E* for any E* with E(t0) + H |U| w_a max|V'| (E*) <= E*
//! (found by iteration). Then s stays in the sublevel interval {W <= E* +
//! M |g_x U|}, where |W'| is largest at the ends (W is convex while
//! k + 3 k3 s^2 > 0), and |a| <= (max |W'| + c v_max) / M. Without an anchor
//! E never rises and the bound holds until the next kick.
//!
//! Energies: `spring_energy_j` is V(s) = k s^2/2 + k3 s^4/4;
//! `dashpot_loss` integrates c v^2 and `anchor_work` the power -V'(s) u'
//! that the moving anchor puts into box and spring, so that
//! E(0) - E(t) = losses + dashpot - anchor work.

use crate::config::SpringConfig;
use std::cell::{Cell, RefCell};

/// Position, velocity and acceleration of the box at one time.
#[derive(Debug, Clone, Copy)]
pub struct BoxState {
    /// Position (m).
    pub x_m: f64,
    /// Velocity (m/s).
    pub v_m_s: f64,
    /// Acceleration (m/s^2).
    pub a_m_s2: f64,
}

/// A box on a spring: constants and the state at the last kick.
#[derive(Debug, Clone)]
pub struct SpringBox {
    /// Box mass M (kg).
    pub mass_kg: f64,
    /// Spring stiffness k (N/m).
    pub k_n_m: f64,
    /// Dashpot coefficient c (N s/m).
    pub damping_n_s_m: f64,
    /// Gravity along x (m/s^2).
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
    /// On a linear spring (and dashpot), in closed form.
    Spring(SpringBox),
    /// On a cubic or anchor-driven spring, integrated numerically.
    Numeric(NumericBox),
    /// Prescribed x = X sin(w t).
    Driven {
        /// Displacement amplitude X (m).
        amplitude_m: f64,
        /// Angular frequency w (rad/s).
        omega_rad_s: f64,
    },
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

    /// As [`BoxMotion::spring`], with the cubic term and anchor motion of
    /// `extras`: the closed form when they are off ([`SpringExtras::is_linear`]),
    /// else the numerical motion.
    pub fn spring_with(
        mass_kg: f64,
        k_n_m: f64,
        damping_n_s_m: f64,
        g_x_m_s2: f64,
        x0_m: f64,
        extras: &SpringExtras,
    ) -> Self {
        if extras.is_linear() {
            Self::spring(mass_kg, k_n_m, damping_n_s_m, g_x_m_s2, x0_m)
        } else {
            BoxMotion::Numeric(NumericBox::new(
                mass_kg,
                k_n_m,
                damping_n_s_m,
                g_x_m_s2,
                x0_m,
                extras,
            ))
        }
    }

    /// The state at absolute time `t_s`.
    #[inline]
    pub fn at(&self, t_s: f64) -> BoxState {
        match self {
            BoxMotion::Spring(s) => s.at(t_s),
            BoxMotion::Numeric(n) => n.at(t_s),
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

    /// The largest |acceleration| the box can have at any time in
    /// [`t_from_s`, `t_to_s`], provided no kick comes before `t_to_s`; the
    /// span starts at or after the last kick. The closed forms give one
    /// bound until the next kick, whatever the span.
    #[inline]
    pub fn accel_bound_over(&self, t_from_s: f64, t_to_s: f64) -> f64 {
        match self {
            BoxMotion::Spring(s) => {
                let (a, b) = s.coeffs();
                // |x - x_eq| <= R and |v| <= w0 R for all later times.
                let r = (a * a + b * b).sqrt();
                (s.omega0 * s.omega0 + 2.0 * s.gamma * s.omega0) * r * (1.0 + 1e-12)
            }
            BoxMotion::Numeric(n) => n.accel_bound_over(t_from_s, t_to_s),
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
            BoxMotion::Numeric(n) => Some(n.mass_kg),
            BoxMotion::Driven { .. } => None,
        }
    }

    /// Period of the box's free (or driven) motion (s); for the nonlinear
    /// spring, that of its linear part.
    pub fn period_s(&self) -> f64 {
        let w = match self {
            BoxMotion::Spring(s) => s.omega0,
            BoxMotion::Numeric(n) => n.omega0,
            BoxMotion::Driven { omega_rad_s, .. } => *omega_rad_s,
        };
        2.0 * std::f64::consts::PI / w
    }

    /// Changes the box velocity by `dv_m_s` at time `t_s` (a bead collision).
    pub fn kick(&mut self, t_s: f64, dv_m_s: f64) {
        if let BoxMotion::Numeric(n) = self {
            n.kick(t_s, dv_m_s);
            return;
        }
        let impulse = self.external_impulse(t_s);
        let dashpot = self.dashpot_loss(t_s);
        match self {
            BoxMotion::Spring(s) => {
                let st = s.at(t_s);
                s.t0_s = t_s;
                s.x0_m = st.x_m;
                s.v0_m_s = st.v_m_s + dv_m_s;
                s.impulse_n_s = impulse;
                s.dashpot_j = dashpot;
            }
            BoxMotion::Numeric(_) | BoxMotion::Driven { .. } => {}
        }
    }

    /// Cumulative impulse of the spring and dashpot on the box,
    /// -\int_0^t (k x + c x') dt (N s), with the cubic term and the anchor
    /// when present; zero when driven.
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
            BoxMotion::Numeric(n) => n.integrals(t_s)[IMPULSE],
            BoxMotion::Driven { .. } => 0.0,
        }
    }

    /// Energy taken by the dashpot from 0 to `t_s` (J): for the closed form,
    /// the box's loss of mechanical energy between kicks, summed; for the
    /// numerical motion, the integral of c v^2.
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
            BoxMotion::Numeric(n) => n.integrals(t_s)[DASHPOT],
            _ => 0.0,
        }
    }

    /// Work done by the moving anchor on box and spring from 0 to `t_s` (J),
    /// \int -V'(x - u) u' dt; zero without an anchor.
    pub fn anchor_work(&self, t_s: f64) -> f64 {
        match self {
            BoxMotion::Numeric(n) => n.integrals(t_s)[ANCHOR],
            _ => 0.0,
        }
    }

    /// Energy stored in the spring when the box is at `x_m` at time `t_s`
    /// (J): k x^2 / 2, or V(x - u) = k s^2/2 + k3 s^4/4 on the nonlinear or
    /// anchored spring; zero when driven.
    #[inline]
    pub fn spring_energy_j(&self, t_s: f64, x_m: f64) -> f64 {
        match self {
            BoxMotion::Spring(s) => 0.5 * s.k_n_m * x_m * x_m,
            BoxMotion::Numeric(n) => n.spring_energy_j(t_s, x_m),
            BoxMotion::Driven { .. } => 0.0,
        }
    }

    /// When the numerical motion left the region where the softening spring
    /// stays stiff (k + 3 k3 s^2 > 0), the time it did (s) and why; the run
    /// is then meaningless and the caller reports an error.
    pub fn lost_stability(&self) -> Option<(f64, String)> {
        match self {
            BoxMotion::Numeric(n) => n.escaped_at_s.get().map(|t| {
                (
                    t,
                    format!(
                        "the softening spring (k3 = {} N/m^3) lost its stiffness at t = {t:.4} s: the box could reach \
                         |x - u| = {:.4} m, where k + 3 k3 (x - u)^2 = 0; reduce |spring.cubic_n_m3|, the amplitude \
                         or the anchor drive",
                        n.cubic_n_m3, n.well.s_limit
                    ),
                )
            }),
            _ => None,
        }
    }
}

/// The spring's physics beyond the linear closed form; all zero by default.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SpringExtras {
    /// Cubic stiffness k3 in F = -k s - k3 s^3, s = x - u (N/m^3);
    /// positive: hardening.
    pub cubic_n_m3: f64,
    /// Amplitude U of the anchor's motion u(t) = U sin(2 pi f_a t) (m).
    pub anchor_amplitude_m: f64,
    /// Frequency f_a of the anchor's motion (Hz).
    pub anchor_freq_hz: f64,
}

impl SpringExtras {
    /// The extras of an experiment's spring.
    pub fn from_config(s: &SpringConfig) -> Self {
        SpringExtras {
            cubic_n_m3: s.cubic_n_m3,
            anchor_amplitude_m: s.anchor_amplitude_m,
            anchor_freq_hz: s.anchor_freq_hz,
        }
    }

    /// True when the anchor moves (U and f_a both non-zero).
    pub fn anchored(&self) -> bool {
        self.anchor_amplitude_m != 0.0 && self.anchor_freq_hz != 0.0
    }

    /// True when the spring is the plain linear one (closed form).
    pub fn is_linear(&self) -> bool {
        self.cubic_n_m3 == 0.0 && !self.anchored()
    }
}

/// Degree of the Taylor polynomials of [`NumericBox`].
pub const TAYLOR_ORDER: usize = 16;
const N: usize = TAYLOR_ORDER;
const _: () = assert!(
    N.is_multiple_of(2) && N >= 6,
    "Segment::eval needs an even order"
);
/// 1 / n for the recurrences.
const INV: [f64; N + 3] = {
    let mut a = [0.0; N + 3];
    let mut i = 1;
    while i < N + 3 {
        a[i] = 1.0 / i as f64;
        i += 1;
    }
    a
};
/// A Taylor step's last terms stay below this fraction of the motion's size.
const TAYLOR_TOL: f64 = 1e-16;
/// Relative margin on the numerical motion's acceleration bound: covers the
/// Taylor truncation and rounding (both ~1e-15 relative).
const BOUND_MARGIN: f64 = 1e-9;
/// Indices of the integrated quantities of a segment.
const IMPULSE: usize = 0;
const DASHPOT: usize = 1;
const ANCHOR: usize = 2;

/// The spring's potential well in s = x - u, with the box's weight:
/// W(s) = k s^2/2 + k3 s^4/4 - f_g s, f_g = M g_x.
#[derive(Debug, Clone, Copy)]
struct Well {
    k: f64,
    k3: f64,
    f_g: f64,
    /// |s| where k + 3 k3 s^2 = 0 (infinite when k3 >= 0).
    s_limit: f64,
    s_min: f64,
    /// A lower bound on W.
    w_min: f64,
}

impl Well {
    fn new(k: f64, k3: f64, f_g: f64) -> Self {
        let s_limit = if k3 < 0.0 {
            (k / (-3.0 * k3)).sqrt()
        } else {
            f64::INFINITY
        };
        let mut w = Well {
            k,
            k3,
            f_g,
            s_limit,
            s_min: 0.0,
            w_min: 0.0,
        };
        if f_g != 0.0 {
            // Newton on W' = 0 (W' increases on the stable region).
            let mut s = f_g / k;
            for _ in 0..100 {
                let step = w.dw(s) / w.ddw(s);
                if !step.is_finite() || s.abs() >= s_limit {
                    break;
                }
                s -= step;
                if step.abs() <= 1e-16 * s.abs() {
                    break;
                }
            }
            w.s_min = s;
            let w0 = w.w(s);
            w.w_min = w0 - 1e-14 * w0.abs();
        }
        w
    }

    #[inline]
    fn w(&self, s: f64) -> f64 {
        s * s * (0.5 * self.k + 0.25 * self.k3 * s * s) - self.f_g * s
    }

    #[inline]
    fn dw(&self, s: f64) -> f64 {
        s * (self.k + self.k3 * s * s) - self.f_g
    }

    #[inline]
    fn ddw(&self, s: f64) -> f64 {
        self.k + 3.0 * self.k3 * s * s
    }

    /// The edge of {W <= level} on side `dir` (+1 or -1) of the minimum, a
    /// little outside the exact one; `None` if the set reaches the end of
    /// the stable region.
    fn edge(&self, level: f64, dir: f64) -> Option<f64> {
        if level <= self.w_min {
            return Some(self.s_min);
        }
        let lim = self.s_limit * (1.0 - 1e-9);
        let mut d = (2.0 * (level - self.w_min) / self.k).sqrt();
        let mut s = self.s_min + dir * d;
        let mut tries = 0;
        while self.w(s) < level {
            if s.abs() >= lim || tries > 80 {
                return None;
            }
            d *= 2.0;
            s = self.s_min + dir * d;
            if s.abs() > lim {
                s = dir * lim;
            }
            tries += 1;
        }
        // W is convex here: Newton from outside stays outside.
        let mut best = s;
        for _ in 0..60 {
            let f = self.w(s) - level;
            if f < 0.0 {
                break;
            }
            best = s;
            let step = f / self.dw(s);
            if step.is_nan() || step.abs() <= 1e-15 * (s.abs() + 1e-12) {
                break;
            }
            s -= step;
        }
        Some(best + dir * 1e-12 * (best.abs() + 1e-9))
    }

    /// The largest |W'| over {W <= level}: at one of its ends.
    fn max_force(&self, level: f64) -> Option<f64> {
        let hi = self.edge(level, 1.0)?;
        let lo = self.edge(level, -1.0)?;
        Some(self.dw(hi).abs().max(self.dw(lo).abs()))
    }
}

/// One Taylor step: on [t_s, t_end_s] the box is at x(t_s + tau) =
/// sum x[n] tau^n, and the integrals are sum ints[i][n] tau^n.
#[derive(Debug, Clone)]
struct Segment {
    t_s: f64,
    t_end_s: f64,
    x: [f64; N + 1],
    /// Coefficients of x' and x'' (zero-padded).
    dx: [f64; N + 1],
    ddx: [f64; N + 1],
    /// Impulse (only its value at t_s is used, see `integrals_in`), dashpot
    /// loss and anchor work; [i][0] is the value at t_s.
    ints: [[f64; N + 1]; 3],
}

impl Segment {
    /// x, x' and x'' at `tau` after the segment's start: Horner's rule on
    /// the even and odd coefficients separately (in tau^2), which halves
    /// the chain of dependent operations.
    #[inline]
    fn eval(&self, tau: f64) -> BoxState {
        let t2 = tau * tau;
        // N is even: x has N/2 + 1 even and N/2 odd coefficients.
        let (mut xe, mut xo) = (self.x[N], self.x[N - 1]);
        let (mut ve, mut vo) = (self.dx[N], self.dx[N - 1]);
        let (mut ae, mut ao) = (self.ddx[N], self.ddx[N - 1]);
        let mut n = N - 2;
        loop {
            xe = xe * t2 + self.x[n];
            xo = xo * t2 + self.x[n - 1];
            ve = ve * t2 + self.dx[n];
            vo = vo * t2 + self.dx[n - 1];
            ae = ae * t2 + self.ddx[n];
            ao = ao * t2 + self.ddx[n - 1];
            if n == 2 {
                break;
            }
            n -= 2;
        }
        BoxState {
            x_m: (xe * t2 + self.x[0]) + tau * xo,
            v_m_s: (ve * t2 + self.dx[0]) + tau * vo,
            a_m_s2: (ae * t2 + self.ddx[0]) + tau * ao,
        }
    }

    #[inline]
    fn integral(&self, i: usize, tau: f64) -> f64 {
        let c = &self.ints[i];
        let mut y = c[N];
        for n in (0..N).rev() {
            y = y * tau + c[n];
        }
        y
    }
}

/// A box on a cubic and/or anchor-driven spring, integrated by a Taylor
/// series method between kicks (see the module docs).
#[derive(Debug, Clone)]
pub struct NumericBox {
    /// Box mass M (kg).
    pub mass_kg: f64,
    /// Spring stiffness k (N/m).
    pub k_n_m: f64,
    /// Cubic stiffness k3 (N/m^3).
    pub cubic_n_m3: f64,
    /// Dashpot coefficient c (N s/m).
    pub damping_n_s_m: f64,
    /// Gravity along x (m/s^2).
    pub g_x_m_s2: f64,
    /// Anchor amplitude U (m).
    pub anchor_amplitude_m: f64,
    /// Anchor angular frequency w_a (rad/s).
    pub anchor_omega_rad_s: f64,
    omega0: f64,
    well: Well,
    /// Longest Taylor step (s).
    h_max_s: f64,
    /// The state just after the last kick.
    t0_s: f64,
    x0_m: f64,
    v0_m_s: f64,
    /// Taylor steps since the last kick, extended on demand.
    segs: RefCell<Vec<Segment>>,
    /// The segment used last.
    cursor: Cell<usize>,
    /// (from, to, bound): a cached acceleration bound and its span.
    bound: Cell<(f64, f64, f64)>,
    escaped_at_s: Cell<Option<f64>>,
}

impl NumericBox {
    /// A box released at rest from `x0_m` at t = 0.
    pub fn new(
        mass_kg: f64,
        k_n_m: f64,
        damping_n_s_m: f64,
        g_x_m_s2: f64,
        x0_m: f64,
        extras: &SpringExtras,
    ) -> Self {
        let omega0 = (k_n_m / mass_kg).sqrt();
        let (u, w) = if extras.anchored() {
            (
                extras.anchor_amplitude_m,
                2.0 * std::f64::consts::PI * extras.anchor_freq_hz,
            )
        } else {
            (0.0, 0.0)
        };
        let mut b = NumericBox {
            mass_kg,
            k_n_m,
            cubic_n_m3: extras.cubic_n_m3,
            damping_n_s_m,
            g_x_m_s2,
            anchor_amplitude_m: u,
            anchor_omega_rad_s: w,
            omega0,
            well: Well::new(k_n_m, extras.cubic_n_m3, mass_kg * g_x_m_s2),
            h_max_s: 0.25 * std::f64::consts::TAU / omega0.max(w),
            t0_s: 0.0,
            x0_m,
            v0_m_s: 0.0,
            segs: RefCell::new(Vec::with_capacity(8)),
            cursor: Cell::new(0),
            bound: Cell::new((f64::NAN, f64::NAN, f64::NAN)),
            escaped_at_s: Cell::new(None),
        };
        b.restart(0.0, x0_m, 0.0, [0.0; 3]);
        b
    }

    fn anchored(&self) -> bool {
        self.anchor_amplitude_m != 0.0
    }

    /// The anchor's position u(t) (m).
    #[inline]
    fn anchor_at(&self, t_s: f64) -> f64 {
        if self.anchored() {
            self.anchor_amplitude_m * (self.anchor_omega_rad_s * t_s).sin()
        } else {
            0.0
        }
    }

    fn spring_energy_j(&self, t_s: f64, x_m: f64) -> f64 {
        let s = x_m - self.anchor_at(t_s);
        s * s * (0.5 * self.k_n_m + 0.25 * self.cubic_n_m3 * s * s)
    }

    /// Mechanical energy E = M v^2/2 + V(s) - M g x (J).
    fn energy_j(&self, t_s: f64, st: &BoxState) -> f64 {
        0.5 * self.mass_kg * st.v_m_s * st.v_m_s + self.spring_energy_j(t_s, st.x_m)
            - self.mass_kg * self.g_x_m_s2 * st.x_m
    }

    /// Starts a new chain of Taylor steps from (x, v) at `t_s`.
    fn restart(&mut self, t_s: f64, x_m: f64, v_m_s: f64, base: [f64; 3]) {
        self.t0_s = t_s;
        self.x0_m = x_m;
        self.v0_m_s = v_m_s;
        let seg = self.expand(t_s, x_m, v_m_s, base);
        let segs = self.segs.get_mut();
        segs.clear();
        segs.push(seg);
        self.cursor.set(0);
        self.bound.set((f64::NAN, f64::NAN, f64::NAN));
    }

    fn kick(&mut self, t_s: f64, dv_m_s: f64) {
        let st = self.at(t_s);
        let base = self.integrals(t_s);
        self.restart(t_s, st.x_m, st.v_m_s + dv_m_s, base);
    }

    /// The Taylor step from (x, v) at `t_s`: the coefficients of x from the
    /// ODE by recurrence (Cauchy products for s^3), those of the integrals
    /// by integrating the products term by term.
    fn expand(&self, t_s: f64, x_m: f64, v_m_s: f64, base: [f64; 3]) -> Segment {
        let (m, k, k3, c, g) = (
            self.mass_kg,
            self.k_n_m,
            self.cubic_n_m3,
            self.damping_n_s_m,
            self.g_x_m_s2,
        );
        let mut seg = Segment {
            t_s,
            t_end_s: f64::INFINITY,
            x: [0.0; N + 1],
            dx: [0.0; N + 1],
            ddx: [0.0; N + 1],
            ints: [[0.0; N + 1]; 3],
        };
        for (i, b) in base.iter().enumerate() {
            seg.ints[i][0] = *b;
        }
        if self.escaped_at_s.get().is_some() {
            // Frozen after losing stability; the caller reports the error.
            seg.x[0] = x_m;
            return seg;
        }
        let x = &mut seg.x;
        x[0] = x_m;
        x[1] = v_m_s;
        // Anchor series: u(t_s + tau) = sum u[n] tau^n.
        let mut u = [0.0; N + 2];
        let anchored = self.anchored();
        if anchored {
            let w = self.anchor_omega_rad_s;
            let (sp, cp) = (w * t_s).sin_cos();
            let mut p = self.anchor_amplitude_m;
            for (n, un) in u.iter_mut().enumerate() {
                *un = p * [sp, cp, -sp, -cp][n % 4];
                p *= w * INV[n + 1];
            }
        }
        let inv_m = 1.0 / m;
        let mut s = [0.0; N + 1];
        let mut s2 = [0.0; N + 1];
        // V'(s) and the spring + dashpot force, as series.
        let mut dv = [0.0; N + 1];
        for n in 0..=N - 2 {
            s[n] = x[n] - u[n];
            let mut vp = k * s[n];
            if k3 != 0.0 {
                let mut q = 0.0;
                for j in 0..n.div_ceil(2) {
                    q += s[j] * s[n - j];
                }
                q *= 2.0;
                if n % 2 == 0 {
                    q += s[n / 2] * s[n / 2];
                }
                s2[n] = q;
                let mut r = 0.0;
                for j in 0..=n {
                    r += s2[j] * s[n - j];
                }
                vp += k3 * r;
            }
            dv[n] = vp;
            let force = -vp - c * (n + 1) as f64 * x[n + 1];
            let acc = force * inv_m + if n == 0 { g } else { 0.0 };
            x[n + 2] = acc * INV[n + 1] * INV[n + 2];
        }
        if c > 0.0 {
            let mut v = [0.0; N];
            for n in 0..N {
                v[n] = (n + 1) as f64 * x[n + 1];
            }
            for n in 0..N {
                let mut q = 0.0;
                for j in 0..=n {
                    q += v[j] * v[n - j];
                }
                seg.ints[DASHPOT][n + 1] = c * q * INV[n + 1];
            }
        }
        if anchored {
            for n in 0..=N - 2 {
                let mut p = 0.0;
                for j in 0..=n {
                    p += dv[j] * (n - j + 1) as f64 * u[n - j + 1];
                }
                seg.ints[ANCHOR][n + 1] = -p * INV[n + 1];
            }
        }
        for n in 0..N {
            seg.dx[n] = (n + 1) as f64 * x[n + 1];
        }
        for n in 0..N - 1 {
            seg.ddx[n] = ((n + 1) * (n + 2)) as f64 * x[n + 2];
        }
        // Step: the last two terms below TAYLOR_TOL of the motion's size.
        let size = x_m.abs()
            + v_m_s.abs() / self.omega0
            + (m * g / k).abs()
            + self.anchor_amplitude_m.abs()
            + 1e-9;
        let tol = TAYLOR_TOL * size;
        let mut h = self.h_max_s;
        for n in [N - 1, N] {
            let a = x[n].abs();
            if a > 0.0 {
                h = h.min(0.9 * (tol / a).powf(1.0 / n as f64));
            }
        }
        seg.t_end_s = t_s + h;
        seg
    }

    /// The Taylor step after `seg`.
    fn next_segment(&self, seg: &Segment) -> Segment {
        let h = seg.t_end_s - seg.t_s;
        let st = seg.eval(h);
        let base = self.integrals_in(seg, h);
        let s = st.x_m - self.anchor_at(seg.t_end_s);
        if self.escaped_at_s.get().is_none()
            && (s.abs() >= self.well.s_limit || !st.x_m.is_finite() || h.is_nan() || h <= 0.0)
        {
            self.escaped_at_s.set(Some(seg.t_end_s));
        }
        self.expand(seg.t_end_s, st.x_m, st.v_m_s, base)
    }

    /// Runs `f` on the segment that holds `t_s`, extending the chain if needed.
    #[inline]
    fn with_segment<R>(&self, t_s: f64, f: impl FnOnce(&Segment) -> R) -> R {
        let mut segs = self.segs.borrow_mut();
        let mut i = self.cursor.get().min(segs.len() - 1);
        while i > 0 && t_s < segs[i].t_s {
            i -= 1;
        }
        // A non-finite time would never be reached: use the last segment.
        if t_s.is_finite() {
            while t_s > segs[i].t_end_s {
                if i + 1 == segs.len() {
                    let next = self.next_segment(&segs[i]);
                    segs.push(next);
                }
                i += 1;
            }
        }
        self.cursor.set(i);
        f(&segs[i])
    }

    #[inline]
    fn at(&self, t_s: f64) -> BoxState {
        self.with_segment(t_s, |seg| seg.eval(t_s - seg.t_s))
    }

    /// Impulse, dashpot loss and anchor work from 0 to `t_s`.
    fn integrals(&self, t_s: f64) -> [f64; 3] {
        self.with_segment(t_s, |seg| self.integrals_in(seg, t_s - seg.t_s))
    }

    /// The integrals at `tau` into `seg`. The spring and dashpot impulse is
    /// M (v - v_start) - M g_x tau: the Taylor series satisfies the ODE term
    /// by term, so this is its integrated force exactly.
    fn integrals_in(&self, seg: &Segment, tau: f64) -> [f64; 3] {
        let v = seg.eval(tau).v_m_s;
        let b = |i: usize| seg.ints[i][0];
        [
            b(IMPULSE) + self.mass_kg * ((v - seg.x[1]) - self.g_x_m_s2 * tau),
            if self.damping_n_s_m > 0.0 {
                seg.integral(DASHPOT, tau)
            } else {
                b(DASHPOT)
            },
            if self.anchored() {
                seg.integral(ANCHOR, tau)
            } else {
                b(ANCHOR)
            },
        ]
    }

    fn accel_bound_over(&self, t_from_s: f64, t_to_s: f64) -> f64 {
        let (a, b, bound) = self.bound.get();
        if t_from_s >= a && t_to_s <= b {
            return bound;
        }
        let (from, to) = if self.anchored() {
            // Twice the span asked for, so the next few requests reuse it.
            (t_from_s, t_from_s + 2.0 * (t_to_s - t_from_s).max(0.0))
        } else {
            (self.t0_s, f64::INFINITY)
        };
        let st = self.at(from);
        let e0 = self.energy_j(from, &st);
        let bound = match self.bound_from_energy(e0, to - from) {
            Some(a) => a,
            None => {
                if self.escaped_at_s.get().is_none() {
                    self.escaped_at_s.set(Some(from));
                }
                // Meaningless but finite: the run stops with an error.
                let s = self.well.s_limit;
                (self.k_n_m * s + self.cubic_n_m3.abs() * s * s * s) / self.mass_kg * 10.0
            }
        };
        self.bound.set((from, to, bound));
        bound
    }

    /// The acceleration bound over a span `span_s` that starts with energy
    /// `e0` (see the module docs); `None` if the box may leave the stable
    /// region of a softening spring.
    fn bound_from_energy(&self, e0: f64, span_s: f64) -> Option<f64> {
        let m = self.mass_kg;
        let w = &self.well;
        let f_g = w.f_g.abs();
        let mgu = f_g * self.anchor_amplitude_m.abs();
        let uw = self.anchor_amplitude_m.abs() * self.anchor_omega_rad_s;
        let e_max = if self.anchored() && span_s > 0.0 {
            // Power the anchor can put in while E <= e: |U| w_a max|V'|.
            let power = |e: f64| -> Option<f64> { Some(uw * (w.max_force(e + mgu)? + f_g)) };
            let e1 = e0 + span_s * power(e0)?;
            let mut cand = e0 + 1.5 * (e1 - e0) + 1e-12 * e0.abs();
            let mut ok = false;
            for _ in 0..40 {
                if e0 + span_s * power(cand)? <= cand {
                    ok = true;
                    break;
                }
                cand = e0 + 2.0 * (cand - e0);
            }
            if !ok {
                return None;
            }
            cand
        } else {
            e0
        };
        let f_max = w.max_force(e_max + mgu)?;
        let v_max = (2.0 * (e_max - w.w_min + mgu).max(0.0) / m).sqrt();
        let a = (f_max + self.damping_n_s_m * v_max) / m;
        Some(a * (1.0 + BOUND_MARGIN) + 1e-12)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    const M: f64 = 0.434;
    const K: f64 = 25.92;

    /// The Taylor motion with no cubic term and a fixed anchor against the
    /// closed form, through random kicks, with dashpot and gravity.
    #[test]
    fn taylor_motion_matches_closed_form_when_linear() {
        let (c, g) = (0.03, 0.4);
        let mut exact = BoxMotion::spring(M, K, c, g, 0.1075);
        let mut taylor = BoxMotion::Numeric(NumericBox::new(
            M,
            K,
            c,
            g,
            0.1075,
            &SpringExtras::default(),
        ));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut t = 0.0;
        let (mut worst_x, mut worst_v, mut worst_j, mut worst_d) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for _ in 0..300 {
            let dt = if rng.random_bool(0.5) {
                rng.random_range(0.0..1e-3)
            } else {
                rng.random_range(0.0..0.3)
            };
            for q in 1..=8 {
                let tq = t + dt * q as f64 / 8.0;
                let (a, b) = (exact.at(tq), taylor.at(tq));
                worst_x = worst_x.max((a.x_m - b.x_m).abs());
                worst_v = worst_v.max((a.v_m_s - b.v_m_s).abs());
                worst_j =
                    worst_j.max((exact.external_impulse(tq) - taylor.external_impulse(tq)).abs());
                worst_d = worst_d.max((exact.dashpot_loss(tq) - taylor.dashpot_loss(tq)).abs());
            }
            t += dt;
            let dv = rng.random_range(-0.02..0.02);
            exact.kick(t, dv);
            taylor.kick(t, dv);
        }
        eprintln!("linear Taylor vs closed form: x {worst_x:e} m, v {worst_v:e} m/s, J {worst_j:e} N s, dashpot {worst_d:e} J");
        assert!(t > 20.0, "{t}");
        assert!(worst_x < 1e-12, "position {worst_x:e} m");
        assert!(worst_v < 1e-11, "velocity {worst_v:e} m/s");
        assert!(worst_j < 1e-12, "impulse {worst_j:e} N s");
        assert!(worst_d < 1e-12, "dashpot {worst_d:e} J");
    }

    /// |a| stays below `accel_bound_over` on a fine scan of every span the
    /// engine could ask for, for hardening and softening springs, with and
    /// without anchor, dashpot and gravity; without an anchor and with
    /// neither dashpot nor gravity the bound is reached at the turning points.
    #[test]
    fn accel_bound_holds_and_is_tight() {
        let period = std::f64::consts::TAU / (K / M).sqrt();
        let horizon = period / 8.0;
        let cases = [
            (150.0, 0.0, 0.0, 0.0, 0.0),
            (-150.0, 0.0, 0.0, 0.0, 0.0),
            (150.0, 0.002, 1.2, 0.02, 0.5),
            (-150.0, 0.002, 3.0, 0.0, -0.5),
            (0.0, 0.002, 0.3, 0.0, 0.0),
            (-150.0, 0.002, 1.23, 0.03, 0.0),
        ];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for (case, &(k3, u, fa, c, g)) in cases.iter().enumerate() {
            let extras = SpringExtras {
                cubic_n_m3: k3,
                anchor_amplitude_m: u,
                anchor_freq_hz: fa,
            };
            let mut m = BoxMotion::Numeric(NumericBox::new(M, K, c, g, 0.1075, &extras));
            let mut t = 0.0;
            let mut worst_ratio: f64 = 0.0;
            for _ in 0..40 {
                // Spans from the kick and from later times, as rechecks ask.
                for _ in 0..4 {
                    let from = t + rng.random_range(0.0..2.0 * period);
                    let to = from + horizon;
                    let bound = m.accel_bound_over(from, to);
                    for q in 0..=400 {
                        let tq = from + (to - from) * q as f64 / 400.0;
                        let a = m.at(tq).a_m_s2.abs();
                        assert!(
                            a <= bound,
                            "case {case}: |a| = {a} > bound {bound} at t = {tq}"
                        );
                        worst_ratio = worst_ratio.max(a / bound);
                    }
                }
                t += rng.random_range(0.0..0.5);
                m.kick(t, rng.random_range(-0.05..0.05));
            }
            assert!(m.lost_stability().is_none(), "case {case}");
            eprintln!("case {case}: largest |a| / bound {worst_ratio:.6}");
            if u == 0.0 && c == 0.0 && g == 0.0 {
                assert!(
                    worst_ratio > 0.999,
                    "case {case}: bound loose: {worst_ratio}"
                );
            } else {
                assert!(worst_ratio > 0.8, "case {case}: bound loose: {worst_ratio}");
            }
        }
    }

    /// The Taylor steps' acceleration is the ODE's right-hand side at the
    /// interpolated state (the dense output is the solution, not a fit).
    #[test]
    fn dense_output_satisfies_the_ode() {
        let (k3, u, fa, c, g) = (-150.0, 0.002, 2.0, 0.02, 0.3);
        let extras = SpringExtras {
            cubic_n_m3: k3,
            anchor_amplitude_m: u,
            anchor_freq_hz: fa,
        };
        let m = BoxMotion::Numeric(NumericBox::new(M, K, c, g, 0.1, &extras));
        let w = std::f64::consts::TAU * fa;
        let mut worst: f64 = 0.0;
        for q in 0..20_000 {
            let t = q as f64 * 5e-4;
            let st = m.at(t);
            let s = st.x_m - u * (w * t).sin();
            let rhs = (-K * s - k3 * s * s * s - c * st.v_m_s) / M + g;
            worst = worst.max((st.a_m_s2 - rhs).abs());
        }
        eprintln!("ODE residual {worst:e} m/s^2");
        assert!(worst < 1e-11, "ODE residual {worst:e} m/s^2");
    }

    /// A softening spring driven beyond its stable range reports it.
    #[test]
    fn lost_stability_is_reported() {
        let extras = SpringExtras {
            cubic_n_m3: -1500.0,
            ..Default::default()
        };
        // s_limit = sqrt(25.92 / 4500) = 76 mm < 107.5 mm.
        let m = BoxMotion::Numeric(NumericBox::new(M, K, 0.0, 0.0, 0.1075, &extras));
        let _ = m.accel_bound_over(0.0, 0.1);
        let _ = m.at(1.0);
        let (_, msg) = m.lost_stability().expect("instability reported");
        assert!(msg.contains("k + 3 k3"), "{msg}");
    }
}
