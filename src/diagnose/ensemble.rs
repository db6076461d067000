//! Ensembles of simulated records and the statistics the diagnosis compares.

use super::features::{extract, turning_points, FeatureDef, Group, Layout};
use crate::config::Experiment;
use crate::error::Result;
use crate::sim::{simulate, SimOptions};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

/// z assigned to a feature the ensemble does not have but the measurement
/// does (the simulated motion stopped before that turning point).
pub const Z_MISSING: f64 = 10.0;

/// One simulated record: times (s, from the release) and box positions (m)
/// with the measurement's noise added.
#[derive(Debug, Clone)]
pub struct Member {
    /// Times (s).
    pub t_s: Vec<f64>,
    /// Box displacement with noise (m).
    pub x_m: Vec<f64>,
}

/// How members are simulated: the seeds and the measurement's sampling.
#[derive(Debug, Clone)]
pub struct Sampling {
    /// Bead-arrangement seeds, one per member.
    pub seeds: Vec<u64>,
    /// Record length after the release (s).
    pub duration_s: f64,
    /// Sample rate of the measurement (Hz).
    pub sample_hz: f64,
    /// Position noise added to each member (m), as the measurement has.
    pub noise_m: f64,
}

/// Simulates every member of the ensemble for `exp` (rayon over members;
/// each member is seeded, so the result does not depend on the threads).
pub fn simulate_members(exp: &Experiment, s: &Sampling) -> Result<Vec<Member>> {
    s.seeds
        .par_iter()
        .map(|&seed| {
            let mut e = exp.clone();
            e.run.seed = seed;
            e.run.duration_s = s.duration_s + 2.0 / s.sample_hz;
            e.run.sample_hz = s.sample_hz;
            let run = simulate(&e, &SimOptions::default())?;
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x006e_6f69_7365_u64);
            let normal = Normal::new(0.0, s.noise_m.max(0.0)).expect("finite noise");
            let t_s = run.trajectory.iter().map(|r| r.t_s).collect();
            let x_m = run
                .trajectory
                .iter()
                .map(|r| r.box_x_m + normal.sample(&mut rng))
                .collect();
            Ok(Member { t_s, x_m })
        })
        .collect()
}

/// Feature vectors of members, their time stamps multiplied by `time_scale`.
pub fn member_features(
    members: &[Member],
    time_scale: f64,
    layout: &Layout,
    noise_m: f64,
) -> Vec<Vec<Option<f64>>> {
    members
        .par_iter()
        .map(|m| {
            let t: Vec<f64> = m.t_s.iter().map(|t| t * time_scale).collect();
            match turning_points(&t, &m.x_m, noise_m) {
                Some((t0, tps)) => {
                    // Measure from the release, as the measurement is.
                    let t: Vec<f64> = t.iter().map(|t| t - t0).collect();
                    extract(&t, &m.x_m, &tps, layout)
                }
                None => vec![None; layout.len()],
            }
        })
        .collect()
}

/// Mean and spread of each feature over the members that have it.
#[derive(Debug, Clone)]
pub struct Stats {
    /// Mean, where at least half the members have the feature.
    pub mean: Vec<Option<f64>>,
    /// Sample standard deviation, floored (see [`Stats::new`]).
    pub sd: Vec<f64>,
    /// The members' feature vectors.
    pub members: Vec<Vec<Option<f64>>>,
    /// The floor of the spread.
    pub floor: Vec<f64>,
}

impl Stats {
    /// Statistics of `members`; `floor[j]` bounds the spread from below (a
    /// feature that is nearly deterministic still has a measurement error).
    pub fn new(members: Vec<Vec<Option<f64>>>, floor: &[f64]) -> Stats {
        let nf = floor.len();
        let k = members.len();
        let mut mean = vec![None; nf];
        let mut sd = floor.to_vec();
        for j in 0..nf {
            let v: Vec<f64> = members.iter().filter_map(|m| m[j]).collect();
            if v.len() * 2 < k.max(1) || v.is_empty() {
                continue;
            }
            let mu = v.iter().sum::<f64>() / v.len() as f64;
            mean[j] = Some(mu);
            if v.len() >= 2 {
                let var = v.iter().map(|x| (x - mu) * (x - mu)).sum::<f64>() / (v.len() - 1) as f64;
                sd[j] = (var + floor[j] * floor[j]).sqrt();
            }
        }
        Stats {
            mean,
            sd,
            members,
            floor: floor.to_vec(),
        }
    }

    /// Number of members.
    pub fn k(&self) -> usize {
        self.members.len()
    }

    /// z of a feature vector against the ensemble, as a prediction for one
    /// new record: (m - mean) / (sd sqrt(1 + 1/K)). `None` where the record
    /// lacks the feature; [`Z_MISSING`] where only the ensemble lacks it.
    pub fn z(&self, m: &[Option<f64>]) -> Vec<Option<f64>> {
        let f = (1.0 + 1.0 / self.k().max(1) as f64).sqrt();
        m.iter()
            .zip(&self.mean)
            .zip(&self.sd)
            .map(|((m, mu), sd)| match (m, mu) {
                (Some(m), Some(mu)) => Some((m - mu) / (sd * f)),
                (Some(_), None) => Some(Z_MISSING),
                (None, _) => None,
            })
            .collect()
    }

    /// The score of every member against the others (leave one out): the
    /// distribution a record of the same physics would show.
    pub fn leave_one_out(&self, defs: &[FeatureDef], subset: &[bool]) -> Vec<f64> {
        (0..self.k())
            .map(|i| {
                let others: Vec<Vec<Option<f64>>> = self
                    .members
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, m)| m.clone())
                    .collect();
                let st = Stats::new(others, &self.floor);
                score(&st.z(&self.members[i]), defs, subset)
            })
            .collect()
    }
}

/// The feature error of a z vector over `subset`: the mean of z^2 within
/// each group, averaged over the groups present, so that no group counts
/// more for having more features. About 1 for a record like the ensemble's.
pub fn score(z: &[Option<f64>], defs: &[FeatureDef], subset: &[bool]) -> f64 {
    let mut total = 0.0;
    let mut groups = 0;
    for g in Group::ALL {
        let (mut s, mut n) = (0.0, 0usize);
        for ((z, d), &use_it) in z.iter().zip(defs).zip(subset) {
            if d.group == g && use_it {
                if let Some(z) = z {
                    s += z * z;
                    n += 1;
                }
            }
        }
        if n > 0 {
            total += s / n as f64;
            groups += 1;
        }
    }
    if groups == 0 {
        0.0
    } else {
        total / groups as f64
    }
}
