//! Writing a run to its output folder.

use super::SimRun;
use crate::config::Experiment;
use crate::error::{Error, Result};
use crate::io::{create_dir, write_json, AtomicFile};
use serde::Serialize;
use std::io::Write;
use std::path::Path;

#[derive(Serialize)]
struct RunInfo<'a> {
    gdamp_version: &'a str,
    seed: u64,
    events: u64,
    experiment: &'a Experiment,
    summary: &'a super::Summary,
    spring_k_n_m: f64,
    total_mass_kg: f64,
}

/// Writes `trajectory.csv`, `energy.csv`, `particles.csv` (if recorded),
/// `force.csv` and `accel.csv` (driven runs) and `run.json` into `dir`.
pub fn write_run(run: &SimRun, exp: &Experiment, dir: &Path) -> Result<()> {
    create_dir(dir)?;
    write_csv(
        &dir.join("trajectory.csv"),
        "t_s,box_x_m,box_v_m_s,granulate_x_m,granulate_v_m_s",
        run.trajectory.iter().map(|r| {
            [
                r.t_s,
                r.box_x_m,
                r.box_v_m_s,
                r.granulate_x_m,
                r.granulate_v_m_s,
            ]
        }),
    )?;
    let header = "t_s,box_j,spring_j,granulate_j,total_j,loss_pp_j,loss_end_walls_j,loss_side_walls_j,loss_dashpot_j";
    let row = |r: &super::EnergyRow| {
        [
            r.t_s,
            r.box_j,
            r.spring_j,
            r.granulate_j,
            r.total_j,
            r.loss_pp_j,
            r.loss_end_walls_j,
            r.loss_side_walls_j,
            r.loss_dashpot_j,
        ]
    };
    // The anchor's work is a column only when the anchor moves.
    let anchored =
        exp.drive.is_none() && super::motion::SpringExtras::from_config(&exp.spring).anchored();
    if anchored {
        write_csv(
            &dir.join("energy.csv"),
            &format!("{header},work_anchor_j"),
            run.energy.iter().map(|r| {
                let mut v = [0.0; 10];
                v[..9].copy_from_slice(&row(r));
                v[9] = r.work_anchor_j;
                v
            }),
        )?;
    } else {
        write_csv(&dir.join("energy.csv"), header, run.energy.iter().map(row))?;
    }
    if !run.particles.is_empty() {
        let path = dir.join("particles.csv");
        let mut f = AtomicFile::create(&path)?;
        let err = |e| Error::io(&path, e);
        writeln!(f, "t_s,id,x_m,y_m,z_m").map_err(err)?;
        for p in &run.particles {
            writeln!(f, "{},{},{},{},{}", p.t_s, p.id, p.x_m, p.y_m, p.z_m).map_err(err)?;
        }
        f.commit()?;
    }
    if let Some(s) = &run.shaker {
        write_csv(
            &dir.join("force.csv"),
            "t_s,force_n",
            s.t_s.iter().zip(&s.force_n).map(|(&t, &f)| [t, f]),
        )?;
        write_csv(
            &dir.join("accel.csv"),
            "t_s,accel_m_s2",
            s.t_s.iter().zip(&s.accel_m_s2).map(|(&t, &a)| [t, a]),
        )?;
        if let Some(truth) = &s.truth {
            write_json(dir.join("truth.json"), truth)?;
        }
    }
    write_json(
        dir.join("run.json"),
        &RunInfo {
            gdamp_version: crate::VERSION,
            seed: exp.run.seed,
            events: run.summary.events,
            experiment: exp,
            summary: &run.summary,
            spring_k_n_m: exp.spring_k_n_m(),
            total_mass_kg: exp.total_mass_kg(),
        },
    )
}

/// Writes rows of numbers under `header`, atomically.
pub fn write_csv<const N: usize>(
    path: &Path,
    header: &str,
    rows: impl Iterator<Item = [f64; N]>,
) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    let err = |e| Error::io(path, e);
    writeln!(f, "{header}").map_err(err)?;
    let mut line = String::with_capacity(128);
    for row in rows {
        line.clear();
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                line.push(',');
            }
            use std::fmt::Write as _;
            let _ = write!(line, "{v}");
        }
        line.push('\n');
        f.write_all(line.as_bytes()).map_err(err)?;
    }
    f.commit()
}
