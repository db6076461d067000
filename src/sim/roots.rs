//! Event-time predictions.
//!
//! * Bead-bead: |dr + dv t| = sigma, a quadratic (gravity cancels in the
//!   relative motion), solved in the cancellation-free form.
//! * Bead-side wall: a quadratic in t for a fixed wall under gravity.
//! * Bead-end wall: the wall moves harmonically, so the contact time is the
//!   root of a transcendental equation f(t) = 0. We find the *earliest* root
//!   by conservative advancement: with f'' <= C for all t (C from the bounds
//!   on gravity and the box acceleration), f(a + s) <= f(a) + f'(a) s + C s^2/2,
//!   so f < 0 up to the first root of that parabola, and stepping there never
//!   jumps over a root. Near a root the steps converge quadratically.

/// Earliest t >= 0 at which beads with relative position `dr` and relative
/// velocity `dv` touch at distance `sigma`, while approaching.
#[inline]
pub fn pair_time(dr: [f64; 3], dv: [f64; 3], sigma: f64) -> Option<f64> {
    let b = dr[0] * dv[0] + dr[1] * dv[1] + dr[2] * dv[2];
    if b >= 0.0 {
        return None;
    }
    let a = dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2];
    let c = dr[0] * dr[0] + dr[1] * dr[1] + dr[2] * dr[2] - sigma * sigma;
    if c <= 0.0 {
        // Touching (or overlapping by rounding) and approaching: now.
        return Some(0.0);
    }
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    Some(c / (-b + disc.sqrt()))
}

/// Earliest t >= 0 at which h(t) = c + v t + g t^2 / 2 reaches 0 while
/// rising (h' > 0), where c <= 0 is the gap (negative inside).
#[inline]
pub fn rising_root(c: f64, v: f64, g: f64) -> Option<f64> {
    if c >= 0.0 && v > 0.0 {
        return Some(0.0);
    }
    if g == 0.0 {
        return if v > 0.0 {
            Some((-c / v).max(0.0))
        } else {
            None
        };
    }
    let disc = v * v - 2.0 * g * c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    // The rising root is (-v + s) / g; pick the form without cancellation.
    let t = if v >= 0.0 {
        let den = v + s;
        if den > 0.0 {
            -2.0 * c / den
        } else {
            return None;
        }
    } else if g > 0.0 {
        (s - v) / g
    } else {
        return None;
    };
    (t >= 0.0).then_some(t)
}

/// Result of an end-wall search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WallHit {
    /// Contact at this time.
    At(f64),
    /// No contact before this time; search again from there.
    NotBefore(f64),
}

/// Gap below which a wall approach counts as contact (m). Far below the
/// 1e-9 m overlap budget, far above the rounding of positions of order 0.1 m.
pub const CONTACT_TOL_M: f64 = 1e-12;

/// One step of conservative advancement from (f, f') where f'' <= `c`
/// (c >= 0): 0 when the contact is now (f within [`CONTACT_TOL_M`] of 0 and
/// rising); otherwise a step that cannot pass a root. For f < 0 that is the
/// first root of f + f' s + c s^2 / 2. At the wall by rounding but not
/// approaching, f' stays <= 0 for at least -f'/c; `min_step` keeps such a
/// search from stalling.
#[inline(always)]
pub fn conservative_step(f: f64, df: f64, c: f64, min_step: f64) -> f64 {
    if f >= -CONTACT_TOL_M {
        if df > 0.0 {
            return 0.0;
        }
        let away = if c > 0.0 { -df / c } else { f64::INFINITY };
        away.max(min_step)
    } else if c > 0.0 {
        let s = (df * df - 2.0 * c * f).sqrt();
        if df > 0.0 {
            -2.0 * f / (df + s)
        } else {
            (s - df) / c
        }
    } else if df > 0.0 {
        -f / df
    } else {
        f64::INFINITY
    }
}

/// Earliest time in [t0, t_max] at which f reaches 0 while rising, where
/// `eval(t)` returns (f, f') and f'' <= `c_bound` everywhere. At most
/// `max_steps` steps; if none lands, returns the time reached (a lower bound).
#[inline]
pub fn earliest_wall_root<F: Fn(f64) -> (f64, f64)>(
    eval: F,
    t0: f64,
    t_max: f64,
    c_bound: f64,
    max_steps: usize,
) -> WallHit {
    let first = eval(t0);
    earliest_wall_root_from(eval, first, t0, t_max, c_bound, max_steps)
}

/// As [`earliest_wall_root`], with (f, f') at `t0` already known.
#[inline]
pub fn earliest_wall_root_from<F: Fn(f64) -> (f64, f64)>(
    eval: F,
    at_t0: (f64, f64),
    t0: f64,
    t_max: f64,
    c_bound: f64,
    max_steps: usize,
) -> WallHit {
    let c = c_bound.max(0.0);
    let mut t = t0;
    for step in 0..max_steps {
        let (f, df) = if step == 0 { at_t0 } else { eval(t) };
        let s = conservative_step(f, df, c, 1e-12 * (1.0 + t.abs()));
        if s == 0.0 {
            return WallHit::At(t);
        }
        t += s;
        if t >= t_max {
            return WallHit::NotBefore(t_max);
        }
    }
    WallHit::NotBefore(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_time_head_on() {
        // Two beads 1 m apart (centres), sigma 0.1, closing at 2 m/s.
        let t = pair_time([1.0, 0.0, 0.0], [-2.0, 0.0, 0.0], 0.1).unwrap();
        assert!((t - 0.45).abs() < 1e-15);
        assert!(pair_time([1.0, 0.0, 0.0], [2.0, 0.0, 0.0], 0.1).is_none());
        assert!(pair_time([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 0.1).is_none());
    }

    #[test]
    fn rising_root_cases() {
        assert_eq!(rising_root(-1.0, 1.0, 0.0), Some(1.0));
        assert_eq!(rising_root(-1.0, -1.0, 0.0), None);
        // Thrown away from the wall, pulled back: c=0, v=-1, g=2 -> t=1.
        assert!((rising_root(0.0, -1.0, 2.0).unwrap() - 1.0).abs() < 1e-15);
        // Pulled away and never reaching.
        assert_eq!(rising_root(-1.0, 1.0, -1.0), None);
        // c=-1, v=0, g=2 -> t=1.
        assert!((rising_root(-1.0, 0.0, 2.0).unwrap() - 1.0).abs() < 1e-15);
    }

    /// Conservative advancement against a brute-force scan: a bead at rest
    /// and a wall moving as 0.1 cos(t) approaching from the gap.
    #[test]
    fn wall_root_matches_fine_scan() {
        for &(gap, w) in &[(0.05, 1.0), (0.19, 1.0), (0.001, 7.0), (0.15, 3.0)] {
            // f(t) = -gap + 0.1 (1 - cos(w t)) reaches 0 when cos = 1 - gap/0.1.
            let f = |t: f64| (-gap + 0.1 * (1.0 - (w * t).cos()), 0.1 * w * (w * t).sin());
            let hit = earliest_wall_root(f, 0.0, 100.0, 0.1 * w * w, 200);
            let exact = ((1.0 - gap / 0.1f64).acos()) / w;
            match hit {
                WallHit::At(t) => assert!((t - exact).abs() < 1e-9, "{t} vs {exact}"),
                other => panic!("{other:?}"),
            }
            // Brute-force: first sample with f >= 0.
            let dt = 1e-6;
            let mut t = 0.0;
            while f(t).0 < 0.0 {
                t += dt;
            }
            assert!((t - exact).abs() <= dt);
        }
        // A gap larger than the wall's swing is never reached.
        let f = |t: f64| (-0.25 + 0.1 * (1.0 - t.cos()), 0.1 * t.sin());
        assert_eq!(
            earliest_wall_root(f, 0.0, 50.0, 0.1, 10_000),
            WallHit::NotBefore(50.0)
        );
    }
}
