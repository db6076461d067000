//! Features of a free-decay record that are robust to the granulate's chaos.
//!
//! One realisation of a granular damper is chaotic: two runs that differ only
//! in the beads' starting arrangement part ways within a few collisions. What
//! two runs share is the *shape* of the decay, so the diagnosis compares
//! these numbers, computed the same way on the measurement and on every
//! simulated ensemble member:
//!
//! * **turning amplitudes**: x_n at the n-th turning point after the release
//!   (signed, in the data's frame), n = 1..N;
//! * **zero crossings**: the time at which x crosses the midline
//!   (x_{n-1} + x_n) / 2 between turning points n-1 and n; their spacing is
//!   the instantaneous half period;
//! * **asymmetry**: the local midline (x_{n-1} + 2 x_n + x_{n+1}) / 4, zero
//!   for a symmetric decay about the rest position (a linear decay cancels);
//! * **energy envelope**: k var(x) over consecutive windows of one period,
//!   the oscillation's energy, through the low-amplitude tail to the record's end;
//! * **rest offset**: the mean of x over the last quarter of the record,
//!   over whole periods while it still oscillates.
//!
//! Times are measured from the release (the first turning point). The number
//! of turning points used, the window length and the record length form a
//! [`Layout`], fixed once per diagnosis so every record gives the same vector.

use crate::friction::turning::{find_turning_points, TurningOptions};
use serde::Serialize;

/// The kind of a feature; each kind is one line of the discrepancy table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Group {
    /// x_n at the turning points (m).
    TurningAmplitudes,
    /// Midline crossing times (s).
    ZeroCrossings,
    /// Local midline of three turning points (m).
    Asymmetry,
    /// k var(x) per period-long window (J).
    EnergyEnvelope,
    /// Mean x over the last quarter of the record (m).
    RestOffset,
}

impl Group {
    /// All groups, in report order.
    pub const ALL: [Group; 5] = [
        Group::TurningAmplitudes,
        Group::ZeroCrossings,
        Group::Asymmetry,
        Group::EnergyEnvelope,
        Group::RestOffset,
    ];

    /// The name used in JSON and reports.
    pub fn name(self) -> &'static str {
        match self {
            Group::TurningAmplitudes => "turning_amplitudes",
            Group::ZeroCrossings => "zero_crossings",
            Group::Asymmetry => "asymmetry",
            Group::EnergyEnvelope => "energy_envelope",
            Group::RestOffset => "rest_offset",
        }
    }

    /// Unit of the group's values.
    pub fn unit(self) -> &'static str {
        match self {
            Group::ZeroCrossings => "s",
            Group::EnergyEnvelope => "J",
            _ => "m",
        }
    }
}

/// Which features a record yields: fixed once per diagnosis.
#[derive(Debug, Clone, Serialize)]
pub struct Layout {
    /// Turning points used after the release.
    pub n_turning: usize,
    /// Energy window length (s), about one period.
    pub window_s: f64,
    /// Number of energy windows.
    pub n_windows: usize,
    /// Record length after the release (s).
    pub duration_s: f64,
    /// Spring constant for the energy (N/m).
    pub k_n_m: f64,
}

/// One entry of a feature vector.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FeatureDef {
    /// Its kind.
    pub group: Group,
    /// Turning-point index, crossing index or window index.
    pub index: usize,
    /// The time the feature refers to in a typical record (s), for plots.
    pub t_s: f64,
}

impl Layout {
    /// The feature definitions in vector order.
    pub fn defs(&self, typical_half_period_s: f64) -> Vec<FeatureDef> {
        let h = typical_half_period_s;
        let mut d = Vec::new();
        for n in 1..=self.n_turning {
            d.push(FeatureDef {
                group: Group::TurningAmplitudes,
                index: n,
                t_s: n as f64 * h,
            });
        }
        for n in 1..=self.n_turning {
            d.push(FeatureDef {
                group: Group::ZeroCrossings,
                index: n,
                t_s: (n as f64 - 0.5) * h,
            });
        }
        for n in 1..self.n_turning {
            d.push(FeatureDef {
                group: Group::Asymmetry,
                index: n,
                t_s: n as f64 * h,
            });
        }
        for j in 0..self.n_windows {
            d.push(FeatureDef {
                group: Group::EnergyEnvelope,
                index: j,
                t_s: (j as f64 + 0.5) * self.window_s,
            });
        }
        d.push(FeatureDef {
            group: Group::RestOffset,
            index: 0,
            t_s: 0.875 * self.duration_s,
        });
        d
    }

    /// Length of the feature vector.
    pub fn len(&self) -> usize {
        3 * self.n_turning - self.n_turning.min(1) + self.n_windows + 1
    }

    /// Whether the layout holds no feature (never: the rest offset is always there).
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// Turning points of a record measured from its release: the release time
/// in the record's clock, and (t_s, x_m) pairs from the release, which is
/// first at t = 0. `None` when the record has no oscillation.
pub fn turning_points(t_s: &[f64], x_m: &[f64], noise_m: f64) -> Option<(f64, Vec<(f64, f64)>)> {
    let opts = TurningOptions {
        noise_m: Some(noise_m.max(1e-12)),
        ..TurningOptions::default()
    };
    let tp = find_turning_points(t_s, x_m, &opts).ok()?;
    let t0 = tp.points.first()?.t_s;
    Some((t0, tp.points.iter().map(|p| (p.t_s - t0, p.x_m)).collect()))
}

/// The feature vector of a record whose release is at t = 0 (see [`turning_points`]);
/// `None` marks a feature the record does not have (e.g. a turning point after the motion stopped).
pub fn extract(t_s: &[f64], x_m: &[f64], tps: &[(f64, f64)], layout: &Layout) -> Vec<Option<f64>> {
    let mut out = Vec::with_capacity(layout.len());
    let nt = layout.n_turning;
    for n in 1..=nt {
        out.push(tps.get(n).map(|p| p.1));
    }
    for n in 1..=nt {
        out.push(match (tps.get(n - 1), tps.get(n)) {
            (Some(a), Some(b)) => crossing_time(t_s, x_m, *a, *b),
            _ => None,
        });
    }
    for n in 1..nt {
        out.push(match (tps.get(n - 1), tps.get(n), tps.get(n + 1)) {
            (Some(a), Some(b), Some(c)) => Some(0.25 * (a.1 + 2.0 * b.1 + c.1)),
            _ => None,
        });
    }
    // Energy per window, samples at t >= 0 only.
    let start = t_s.partition_point(|&t| t < 0.0);
    let mut j0 = start;
    for j in 0..layout.n_windows {
        let end_t = (j + 1) as f64 * layout.window_s;
        let j1 = j0 + t_s[j0..].partition_point(|&t| t < end_t);
        out.push(if j1 - j0 >= 4 {
            let w = &x_m[j0..j1];
            let mean = w.iter().sum::<f64>() / w.len() as f64;
            let var = w.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / w.len() as f64;
            Some(layout.k_n_m * var)
        } else {
            None
        });
        j0 = j1;
    }
    out.push(rest_offset(t_s, x_m, tps, 0.75 * layout.duration_s));
    out
}

/// Mean of x from `from_s` to the end, over whole periods where the record
/// still oscillates: between the first turning point after `from_s` and the
/// last one of the same kind (a partial period would bias the mean by up to
/// the amplitude). A plain mean where fewer than three turning points remain.
fn rest_offset(t_s: &[f64], x_m: &[f64], tps: &[(f64, f64)], from_s: f64) -> Option<f64> {
    let late: Vec<f64> = tps.iter().map(|p| p.0).filter(|&t| t >= from_s).collect();
    let (a, b) = if late.len() >= 3 {
        let last = if (late.len() - 1).is_multiple_of(2) {
            late.len() - 1
        } else {
            late.len() - 2
        };
        (late[0], late[last])
    } else {
        (from_s, f64::INFINITY)
    };
    let i0 = t_s.partition_point(|&t| t < a);
    let i1 = t_s.partition_point(|&t| t <= b);
    let w = &x_m[i0..i1];
    (w.len() >= 4).then(|| w.iter().sum::<f64>() / w.len() as f64)
}

/// Time at which x crosses the midline of two turning points, by linear
/// interpolation between the samples that straddle it.
fn crossing_time(t_s: &[f64], x_m: &[f64], a: (f64, f64), b: (f64, f64)) -> Option<f64> {
    let mid = 0.5 * (a.1 + b.1);
    let rising = b.1 > a.1;
    let i0 = t_s.partition_point(|&t| t < a.0);
    let i1 = t_s.partition_point(|&t| t <= b.0).min(t_s.len());
    // The last crossing before b (noise can cross several times; the median
    // of the first and last crossing is robust).
    let mut first = None;
    let mut last = None;
    for i in i0.max(1)..i1 {
        let (x0, x1) = (x_m[i - 1] - mid, x_m[i] - mid);
        let crosses = if rising {
            x0 < 0.0 && x1 >= 0.0
        } else {
            x0 > 0.0 && x1 <= 0.0
        };
        if crosses {
            let f = x0 / (x0 - x1);
            let t = t_s[i - 1] + f * (t_s[i] - t_s[i - 1]);
            first.get_or_insert(t);
            last = Some(t);
        }
    }
    Some(0.5 * (first? + last?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_of_a_cosine_is_at_the_quarter_period() {
        let w = 2.0 * std::f64::consts::PI;
        let t: Vec<f64> = (0..2000).map(|i| i as f64 * 1e-3).collect();
        let x: Vec<f64> = t.iter().map(|&t| 0.1 * (w * t).cos() + 0.01).collect();
        let tc = crossing_time(&t, &x, (0.0, 0.11), (0.5, -0.09)).unwrap();
        assert!((tc - 0.25).abs() < 1e-6, "{tc}");
    }

    #[test]
    fn features_of_a_linear_decay() {
        // Coulomb decay: x_n = (-1)^n (D - 2 n d), half period 0.5 s.
        let (d0, d) = (0.1, 0.004);
        let w = 2.0 * std::f64::consts::PI;
        let t: Vec<f64> = (0..6000).map(|i| i as f64 * 1e-3).collect();
        let x: Vec<f64> = t
            .iter()
            .map(|&t| {
                let n = (t / 0.5).floor();
                let s = if (n as i64) % 2 == 0 { 1.0 } else { -1.0 };
                // Within half period n the motion is about +-d.
                s * d + (d0 - (2.0 * n + 1.0) * d) * (w * t).cos()
            })
            .collect();
        let (t0, tps) = turning_points(&t, &x, 1e-6).unwrap();
        assert!(t0.abs() < 1e-3, "release at {t0}");
        let layout = Layout {
            n_turning: 8,
            window_s: 1.0,
            n_windows: 6,
            duration_s: 6.0,
            k_n_m: 10.0,
        };
        let f = extract(&t, &x, &tps, &layout);
        assert_eq!(f.len(), layout.len());
        assert_eq!(layout.defs(0.5).len(), layout.len());
        for n in 1..=8 {
            let want = if n % 2 == 0 { 1.0 } else { -1.0 } * (d0 - 2.0 * n as f64 * d);
            let got = f[n - 1].unwrap();
            assert!((got - want).abs() < 2e-5, "x_{n} = {got}, want {want}");
            let tc = f[8 + n - 1].unwrap();
            assert!(
                (tc - (n as f64 - 0.5) * 0.5).abs() < 2e-3,
                "crossing {n} at {tc}"
            );
        }
        // A symmetric linear decay about 0 has zero local midline.
        for n in 1..8 {
            assert!(f[16 + n - 1].unwrap().abs() < 2e-5);
        }
    }
}
