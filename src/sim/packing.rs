//! Initial bead arrangements.
//!
//! * `collected`: ballistic deposition onto the +x end wall. Each bead gets a
//!   random (y, z) and slides along +x until it meets the wall or a bead
//!   already placed: a random loose packing, as after a "collect" phase.
//! * `spread`: random sequential addition anywhere in the box.
//!
//! Contacts are given a clearance of [`CLEARANCE`] times the bead diameter:
//! exactly touching beads at rest against a wall that accelerates into them
//! would chatter at zero speed, which no event-driven scheme can resolve.

use crate::config::Arrangement;
use crate::error::{Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Gap between neighbouring beads, and between beads and walls, at the start,
/// as a fraction of the bead diameter (10 micrometres for 10 mm beads).
pub const CLEARANCE: f64 = 1e-3;

/// Bead centres relative to the box centre, for an inner box of `size_m`.
pub fn arrange(
    arrangement: Arrangement,
    n: usize,
    diameter_m: f64,
    size_m: [f64; 3],
    seed: u64,
) -> Result<Vec<[f64; 3]>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let r = 0.5 * diameter_m;
    let gap = CLEARANCE * diameter_m;
    let half = [
        0.5 * size_m[0] - r - gap,
        0.5 * size_m[1] - r - gap,
        0.5 * size_m[2] - r - gap,
    ];
    if half.iter().any(|&h| h < 0.0) {
        return Err(Error::param("box", "box too small for a single bead"));
    }
    let sigma = diameter_m + gap;
    let mut placed: Vec<[f64; 3]> = Vec::with_capacity(n);
    let max_tries = 2000;
    for i in 0..n {
        let mut ok = false;
        for _ in 0..max_tries {
            let y = rng.random_range(-half[1]..=half[1]);
            let z = rng.random_range(-half[2]..=half[2]);
            let candidate = match arrangement {
                Arrangement::Collected => {
                    let mut x = half[0];
                    for p in &placed {
                        let d2 = (p[1] - y).powi(2) + (p[2] - z).powi(2);
                        if d2 < sigma * sigma {
                            x = x.min(p[0] - (sigma * sigma - d2).sqrt());
                        }
                    }
                    [x, y, z]
                }
                Arrangement::Spread => [rng.random_range(-half[0]..=half[0]), y, z],
            };
            if candidate[0] < -half[0] {
                continue;
            }
            let free = placed.iter().all(|p| {
                let d2 = (p[0] - candidate[0]).powi(2)
                    + (p[1] - candidate[1]).powi(2)
                    + (p[2] - candidate[2]).powi(2);
                d2 >= sigma * sigma * (1.0 - 1e-12)
            });
            if free {
                placed.push(candidate);
                ok = true;
                break;
            }
        }
        if !ok {
            return Err(Error::param(
                "particles.n",
                format!(
                    "box too small for its beads: placed {i} of {n} beads of {diameter_m} m in a {} x {} x {} m box",
                    size_m[0], size_m[1], size_m[2]
                ),
            ));
        }
    }
    Ok(placed)
}

/// Reads bead centres (relative to the box centre) from a CSV with columns
/// `x_m,y_m,z_m`, and checks them: the count, overlaps and walls. Errors
/// name the file and the line of the offending bead.
pub fn read_positions(
    path: &std::path::Path,
    n: usize,
    diameter_m: f64,
    size_m: [f64; 3],
) -> Result<Vec<[f64; 3]>> {
    use crate::io::{read_table, ColumnSpec};
    let t = read_table(
        path,
        &[
            ColumnSpec::required(&["x_m"]),
            ColumnSpec::required(&["y_m"]),
            ColumnSpec::required(&["z_m"]),
        ],
    )?;
    if t.len() != n {
        return Err(Error::file(
            path,
            format!("expected {n} beads (particles.n), found {} rows", t.len()),
        ));
    }
    let pos: Vec<[f64; 3]> = (0..n)
        .map(|i| [t.column(0)[i], t.column(1)[i], t.column(2)[i]])
        .collect();
    let r = 0.5 * diameter_m;
    for (i, p) in pos.iter().enumerate() {
        for a in 0..3 {
            if p[a].abs() > 0.5 * size_m[a] - r + 1e-12 {
                return Err(Error::parse(
                    path,
                    t.line_of(i),
                    format!(
                        "bead pierces a wall: |{}| > {} m along axis {a}",
                        p[a],
                        0.5 * size_m[a] - r
                    ),
                ));
            }
        }
        for (j, q) in pos.iter().enumerate().take(i) {
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            if d < diameter_m - 1e-12 {
                return Err(Error::parse(
                    path,
                    t.line_of(i),
                    format!(
                        "overlapping initial beads: this bead overlaps the one on line {} by {:.3e} m",
                        t.line_of(j),
                        diameter_m - d
                    ),
                ));
            }
        }
    }
    Ok(pos)
}

/// Checks that no two beads overlap and none pierces a wall; names the first
/// offending bead. Used for user-given positions and in tests.
pub fn check_no_overlap(
    pos: &[[f64; 3]],
    diameter_m: f64,
    size_m: [f64; 3],
    tol_m: f64,
) -> Result<()> {
    let r = 0.5 * diameter_m;
    for (i, p) in pos.iter().enumerate() {
        for a in 0..3 {
            if p[a].abs() > 0.5 * size_m[a] - r + tol_m {
                return Err(Error::invalid(format!(
                    "bead {i} pierces a wall along axis {a}: centre at {} m, limit {} m",
                    p[a],
                    0.5 * size_m[a] - r
                )));
            }
        }
        for (j, q) in pos.iter().enumerate().skip(i + 1) {
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            if d < diameter_m - tol_m {
                return Err(Error::invalid(format!(
                    "beads {i} and {j} overlap by {} m",
                    diameter_m - d
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collected_packing_is_valid_and_against_the_wall() {
        let size = [0.04, 0.052, 0.052];
        let p = arrange(Arrangement::Collected, 37, 0.01, size, 3).unwrap();
        check_no_overlap(&p, 0.01, size, 0.0).unwrap();
        // The first layer touches the +x wall (within the clearance).
        let max_x = p.iter().map(|q| q[0]).fold(f64::MIN, f64::max);
        assert!((max_x - (0.02 - 0.005 - 1e-5)).abs() < 1e-12);
        // Deterministic.
        assert_eq!(
            p,
            arrange(Arrangement::Collected, 37, 0.01, size, 3).unwrap()
        );
        assert_ne!(
            p,
            arrange(Arrangement::Collected, 37, 0.01, size, 4).unwrap()
        );
    }

    #[test]
    fn too_many_beads_is_an_error() {
        let err = arrange(Arrangement::Spread, 500, 0.01, [0.04, 0.052, 0.052], 1).unwrap_err();
        assert!(err.to_string().contains("too small"));
    }
}
