//! Reading force and acceleration records, with the checks the estimator
//! relies on: increasing, uniformly sampled time, and one time base for both
//! channels. Errors name the file and the first offending line.

use super::Signal;
use crate::error::{Error, Result};
use crate::io::{read_table, ColumnSpec, Table};
use std::path::Path;

/// Largest step deviation from the mean sample interval accepted, relative.
pub const UNIFORM_TOLERANCE: f64 = 0.01;

/// Column names for a single file holding time, force and acceleration
/// (`--columns t,force,accel`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Columns {
    /// Header of the time column, s.
    pub time: String,
    /// Header of the force column, N.
    pub force: String,
    /// Header of the acceleration column, m/s^2.
    pub accel: String,
}

impl std::str::FromStr for Columns {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        match parts.as_slice() {
            [t, f, a] if !t.is_empty() && !f.is_empty() && !a.is_empty() => Ok(Columns {
                time: t.to_string(),
                force: f.to_string(),
                accel: a.to_string(),
            }),
            _ => Err(format!("expected three column names TIME,FORCE,ACCEL, got `{s}`")),
        }
    }
}

/// The time base of a channel and where its rows are in the file.
struct Base {
    t0: f64,
    dt: f64,
    n: usize,
    table: Table,
}

/// Reads a force record and an acceleration record.
///
/// With `columns`, `force_path` is one file holding all three columns and
/// `accel_path` is ignored. Otherwise the force file has `t_s,force_n` (or
/// `t,force`) and the acceleration file `t_s,accel_m_s2` (or `t,accel`).
pub fn read_recording(force_path: &Path, accel_path: Option<&Path>, columns: Option<&Columns>) -> Result<(Signal, Signal)> {
    if let Some(c) = columns {
        let mut table = read_table(
            force_path,
            &[
                ColumnSpec::required(&[&c.time]),
                ColumnSpec::required(&[&c.force]),
                ColumnSpec::required(&[&c.accel]),
            ],
        )?;
        let t = table.take(0).unwrap_or_default();
        let f = table.take(1).unwrap_or_default();
        let a = table.take(2).unwrap_or_default();
        let base = time_base(force_path, &t, table)?;
        drop(t);
        let mk = |v| Signal {
            t0_s: base.t0,
            dt_s: base.dt,
            values: v,
            source: Some(force_path.to_path_buf()),
        };
        return Ok((mk(f), mk(a)));
    }
    let accel_path = accel_path.ok_or_else(|| Error::invalid("expected an acceleration file (or --columns)"))?;
    let (force, fb) = read_channel(force_path, &["force_n", "force"])?;
    let (accel, ab) = read_channel(accel_path, &["accel_m_s2", "accel"])?;
    check_same_base(force_path, &fb, accel_path, &ab)?;
    Ok((force, accel))
}

fn read_channel(path: &Path, value_names: &[&str]) -> Result<(Signal, Base)> {
    let mut table = read_table(path, &[ColumnSpec::required(&["t_s", "t"]), ColumnSpec::required(value_names)])?;
    let t = table.take(0).unwrap_or_default();
    let v = table.take(1).unwrap_or_default();
    let base = time_base(path, &t, table)?;
    Ok((
        Signal {
            t0_s: base.t0,
            dt_s: base.dt,
            values: v,
            source: Some(path.to_path_buf()),
        },
        base,
    ))
}

/// Checks that `t` increases in uniform steps.
fn time_base(path: &Path, t: &[f64], table: Table) -> Result<Base> {
    let n = t.len();
    if n == 0 {
        return Err(Error::file(path, "empty record: the file has a header but no data rows"));
    }
    if n < 2 {
        return Err(Error::parse(path, table.line_of(0), "only one data row: expected a sampled record"));
    }
    for i in 1..n {
        if t[i] <= t[i - 1] {
            return Err(Error::parse(
                path,
                table.line_of(i),
                format!("time does not increase: t = {} s after t = {} s (expected increasing time)", t[i], t[i - 1]),
            ));
        }
    }
    let dt = (t[n - 1] - t[0]) / (n - 1) as f64;
    let mut worst = 0.0f64;
    for i in 1..n {
        let dev = ((t[i] - t[i - 1]) - dt).abs() / dt;
        if dev > UNIFORM_TOLERANCE {
            return Err(Error::parse(
                path,
                table.line_of(i),
                format!(
                    "non-uniform sampling: step {:.6e} s differs from the mean step {:.6e} s by {:.2} % (tolerance {} %)",
                    t[i] - t[i - 1],
                    dt,
                    100.0 * dev,
                    100.0 * UNIFORM_TOLERANCE
                ),
            ));
        }
        worst = worst.max(dev);
    }
    let _ = worst;
    Ok(Base { t0: t[0], dt, n, table })
}

fn check_same_base(fpath: &Path, f: &Base, apath: &Path, a: &Base) -> Result<()> {
    let tol = 0.01 * f.dt;
    let n = f.n.min(a.n);
    let off = |i: usize| (a.t0 + i as f64 * a.dt) - (f.t0 + i as f64 * f.dt);
    if off(0).abs() > tol || off(n - 1).abs() > tol {
        // First row where the two time bases part by more than 1 % of a sample.
        let i = (0..n).find(|&i| off(i).abs() > tol).unwrap_or(n - 1);
        return Err(Error::parse(
            apath,
            a.table.line_of(i),
            format!(
                "time base differs from {}: t = {} s here vs {} s there (sample rates {:.6} Hz vs {:.6} Hz); expected the same time base",
                fpath.display(),
                a.t0 + i as f64 * a.dt,
                f.t0 + i as f64 * f.dt,
                1.0 / a.dt,
                1.0 / f.dt
            ),
        ));
    }
    if f.n != a.n {
        let (longer, base) = if a.n > f.n { (apath, a) } else { (fpath, f) };
        return Err(Error::parse(
            longer,
            base.table.line_of(n),
            format!(
                "has {} samples but {} has {}: expected records of the same length",
                base.n,
                (if a.n > f.n { fpath } else { apath }).display(),
                n
            ),
        ));
    }
    Ok(())
}
