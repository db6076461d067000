//! Closed-form free decays of a mass on a spring with Coulomb and viscous damping.
//!
//! The equation of motion is
//!
//! ```text
//! M_tot x'' = -k (x - x_eq) - c x' - F sgn(x')
//! ```
//!
//! written with omega = sqrt(k / M_tot) (the undamped angular frequency),
//! zeta = c / (2 M_tot omega) (the damping ratio) and d = F / k (the friction
//! expressed as a displacement, m). Between two turning points the velocity
//! keeps its sign s, so the friction is a constant force and the motion is a
//! damped oscillation about the shifted equilibrium x_eq - s d. Each half
//! cycle therefore has an exact solution; it lasts pi / omega_d with
//! omega_d = omega sqrt(1 - zeta^2), and maps the turning point u_k = x_k - x_eq
//! to u_{k+1} = -s d - (u_k + s d) exp(-zeta omega pi / omega_d). The motion
//! stops for good at the first turning point with |u_k| <= d (static friction
//! equal to the kinetic one). Before the release time the mass rests at
//! x_eq + delta0.
//!
//! zeta = 0 is the pure Coulomb model (seed 000 Eq. 18), d = 0 the viscous one.

/// Parameters of the piecewise-exact decay (all SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecayParams {
    /// Friction force over spring constant, d = F / k (m). Negative values are
    /// allowed (a driven, growing motion) so that fits are unconstrained.
    pub friction_m: f64,
    /// Viscous damping ratio zeta (dimensionless), |zeta| < 0.95.
    pub damping_ratio: f64,
    /// Undamped angular frequency sqrt(k / M_tot) (rad/s).
    pub omega_rad_s: f64,
    /// Time of the release from rest (s).
    pub t_release_s: f64,
    /// Equilibrium position x_eq in the data's frame (m).
    pub offset_m: f64,
    /// Signed release displacement from the equilibrium (m).
    pub delta0_m: f64,
}

impl DecayParams {
    /// True when the parameters describe a well-defined under-damped motion.
    pub fn is_valid(&self) -> bool {
        self.friction_m.is_finite()
            && self.damping_ratio.is_finite()
            && self.damping_ratio.abs() < 0.95
            && self.omega_rad_s.is_finite()
            && self.omega_rad_s > 0.0
            && self.t_release_s.is_finite()
            && self.offset_m.is_finite()
            && self.delta0_m.is_finite()
    }

    /// The turning points (time, x) from the release up to `t_end_s`, the
    /// release included; the last one is the stop when the motion stops.
    pub fn turning_points(&self, t_end_s: f64) -> Vec<(f64, f64)> {
        let mut out = vec![(self.t_release_s, self.offset_m + self.delta0_m)];
        let mut walker = HalfCycles::new(self);
        while let Some(hc) = walker.next_half() {
            if hc.t0 > t_end_s {
                break;
            }
            out.push((hc.t0 + walker.half_s, self.offset_m + hc.u_end));
            if hc.t0 + walker.half_s > t_end_s {
                break;
            }
        }
        out
    }
}

/// One half cycle: starts at rest at `t0` with displacement `u0` from the equilibrium.
struct HalfCycle {
    t0: f64,
    /// Centre of the oscillation in this half cycle, relative to x_eq.
    centre: f64,
    /// Initial displacement from the centre.
    y0: f64,
    /// Displacement from x_eq at the end of the half cycle.
    u_end: f64,
}

struct HalfCycles {
    d: f64,
    r: f64,
    half_s: f64,
    t: f64,
    u: f64,
    stopped: bool,
    /// Guard against records with a huge number of half cycles.
    count: usize,
}

impl HalfCycles {
    fn new(p: &DecayParams) -> Self {
        let wd = p.omega_rad_s * (1.0 - p.damping_ratio * p.damping_ratio).sqrt();
        let half_s = std::f64::consts::PI / wd;
        HalfCycles {
            d: p.friction_m,
            r: (-p.damping_ratio * p.omega_rad_s * half_s).exp(),
            half_s,
            t: p.t_release_s,
            u: p.delta0_m,
            stopped: false,
            count: 0,
        }
    }

    /// The next half cycle, or `None` once the motion has stopped.
    fn next_half(&mut self) -> Option<HalfCycle> {
        if self.stopped || self.count > 10_000_000 {
            return None;
        }
        if self.u.abs() <= self.d || self.u == 0.0 {
            self.stopped = true;
            return None;
        }
        // Velocity sign in this half cycle: towards the equilibrium.
        let s = -self.u.signum();
        let centre = -s * self.d;
        let y0 = self.u - centre;
        let u_end = centre - y0 * self.r;
        let hc = HalfCycle {
            t0: self.t,
            centre,
            y0,
            u_end,
        };
        self.t += self.half_s;
        self.u = u_end;
        self.count += 1;
        Some(hc)
    }
}

/// Evaluates the decay at the (ascending) times `t_s` into `out`.
///
/// Returns `false` (and fills `out` with NaN) when `p` is not valid.
pub fn eval_decay(p: &DecayParams, t_s: &[f64], out: &mut [f64]) -> bool {
    debug_assert_eq!(t_s.len(), out.len());
    if !p.is_valid() {
        out.iter_mut().for_each(|v| *v = f64::NAN);
        return false;
    }
    let zeta = p.damping_ratio;
    let w = p.omega_rad_s;
    let wd = w * (1.0 - zeta * zeta).sqrt();
    let zw = zeta * w;
    let ratio = zw / wd;
    let mut walker = HalfCycles::new(p);
    let rest = p.offset_m + p.delta0_m;
    let mut i = 0;
    while i < t_s.len() && t_s[i] < p.t_release_s {
        out[i] = rest;
        i += 1;
    }
    let mut u_rest = p.delta0_m;
    while i < t_s.len() {
        let Some(hc) = walker.next_half() else { break };
        let t_end = hc.t0 + walker.half_s;
        while i < t_s.len() && t_s[i] < t_end {
            let tau = t_s[i] - hc.t0;
            let (s, c) = (wd * tau).sin_cos();
            let env = if zeta == 0.0 { 1.0 } else { (-zw * tau).exp() };
            out[i] = p.offset_m + hc.centre + hc.y0 * env * (c + ratio * s);
            i += 1;
        }
        u_rest = hc.u_end;
    }
    // Stopped (or the walker gave up): at rest at the last turning point.
    while i < t_s.len() {
        out[i] = p.offset_m + u_rest;
        i += 1;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fine-step RK4 integration of the equation of motion: the slow reference.
    fn integrate(p: &DecayParams, t_end: f64, dt: f64) -> Vec<(f64, f64)> {
        let w2 = p.omega_rad_s * p.omega_rad_s;
        let c = 2.0 * p.damping_ratio * p.omega_rad_s;
        let (mut x, mut v) = (p.delta0_m, 0.0f64);
        let mut t = 0.0;
        let mut out = vec![(t, x)];
        // Coulomb with a stick phase: while v keeps its sign the force is constant.
        let mut s = -x.signum();
        while t < t_end {
            let acc = |x: f64, _v: f64| -w2 * x - c * _v - w2 * p.friction_m * s;
            let (k1x, k1v) = (v, acc(x, v));
            let (k2x, k2v) = (
                v + 0.5 * dt * k1v,
                acc(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v),
            );
            let (k3x, k3v) = (
                v + 0.5 * dt * k2v,
                acc(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v),
            );
            let (k4x, k4v) = (v + dt * k3v, acc(x + dt * k3x, v + dt * k3v));
            let nx = x + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
            let nv = v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            if nv * s < 0.0 || nv == 0.0 {
                // Turning point inside the step: restart from rest there (linear interpolation).
                let frac = v / (v - nv);
                x += frac * (nx - x);
                v = 0.0;
                t += frac * dt;
                if x.abs() <= p.friction_m {
                    out.push((t, x));
                    out.push((t_end + 1.0, x));
                    return out;
                }
                s = -x.signum();
                out.push((t, x));
                continue;
            }
            x = nx;
            v = nv;
            t += dt;
            out.push((t, x));
        }
        out
    }

    fn interp(ref_pts: &[(f64, f64)], t: f64) -> f64 {
        let j = ref_pts
            .partition_point(|p| p.0 <= t)
            .clamp(1, ref_pts.len() - 1);
        let (a, b) = (ref_pts[j - 1], ref_pts[j]);
        a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0)
    }

    #[test]
    fn matches_fine_step_integration() {
        for (d, zeta) in [(0.004, 0.0), (0.0, 0.03), (0.002, 0.015)] {
            let p = DecayParams {
                friction_m: d,
                damping_ratio: zeta,
                omega_rad_s: 6.67,
                t_release_s: 0.0,
                offset_m: 0.0,
                delta0_m: 0.1,
            };
            let reference = integrate(&p, 10.0, 2e-5);
            let t: Vec<f64> = (0..2000).map(|i| i as f64 * 0.005).collect();
            let mut x = vec![0.0; t.len()];
            assert!(eval_decay(&p, &t, &mut x));
            let worst = t
                .iter()
                .zip(&x)
                .map(|(&t, &x)| (x - interp(&reference, t)).abs())
                .fold(0.0, f64::max);
            assert!(worst < 2e-6, "d={d} zeta={zeta}: worst |dx| = {worst} m");
        }
    }

    #[test]
    fn coulomb_turning_points_decay_linearly_and_stop() {
        let p = DecayParams {
            friction_m: 0.005,
            damping_ratio: 0.0,
            omega_rad_s: 2.0 * std::f64::consts::PI,
            t_release_s: 0.3,
            offset_m: 0.01,
            delta0_m: 0.1075,
        };
        let tp = p.turning_points(100.0);
        // 0.1075 -> 0.0975 -> ... each half period removes 2 d = 0.01 until |u| <= d.
        for (n, &(t, x)) in tp.iter().enumerate() {
            // |x_n| = |Delta0 - 2 n d|: the last step may end on the same side.
            let a = (0.1075 - 0.01 * n as f64).abs();
            assert!(((x - 0.01).abs() - a).abs() < 1e-12, "n={n}: x={x}");
            assert!((t - 0.3 - 0.5 * n as f64).abs() < 1e-12);
        }
        // 0.0075 > d still moves, to 0.0025 <= d: the stop, at n = 11.
        assert_eq!(tp.len(), 12, "{tp:?}");
        let mut x = [0.0];
        eval_decay(&p, &[50.0], &mut x);
        assert!((x[0] - tp.last().unwrap().1).abs() < 1e-12);
    }
}
