//! Reading recordings: one force/acceleration pair, or a batch folder laid
//! out as `power --batch` reads it (one subfolder per recording with
//! `force.csv`, `accel.csv`, an optional `meta.toml` and, for simulated
//! records, the simulator's `truth.json`).

use super::Recording;
use crate::error::{Error, Result};
use crate::power::read_recording;
use std::path::{Path, PathBuf};

/// The optional `meta.toml` of a recording (the keys `power --batch` reads).
#[derive(Debug, Clone, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Meta {
    particle_mass_kg: Option<f64>,
    freq_hz: Option<f64>,
    amplitude_m: Option<f64>,
}

#[derive(serde::Deserialize)]
struct Truth {
    power_w: f64,
}

/// Reads one recording from a force and an acceleration file; a
/// `truth.json` (from `gdamp simulate`) next to the force file gives the
/// collision-loss truth, a `meta.toml` there the nominal drive.
pub fn read_pair(force: &Path, accel: &Path) -> Result<Recording> {
    let dir = force.parent().map(Path::to_path_buf).unwrap_or_default();
    let name = force
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match dir.file_name() {
        Some(d) => format!("{}/{name}", d.to_string_lossy()),
        None => name,
    };
    load(name, force, accel, &dir)
}

/// Reads one recording folder of a batch (`force.csv`, `accel.csv`, optional
/// `meta.toml` and `truth.json`), named after the folder.
pub fn read_recording_dir(sub: &Path) -> Result<Recording> {
    let name = sub
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    load(name, &sub.join("force.csv"), &sub.join("accel.csv"), sub)
}

fn load(name: String, force: &Path, accel: &Path, dir: &Path) -> Result<Recording> {
    for p in [force, accel] {
        if !p.is_file() {
            return Err(Error::file(p, "no such file: expected a CSV record"));
        }
    }
    let (f, a) = read_recording(force, Some(accel), None)?;
    let meta_path = dir.join("meta.toml");
    let meta: Meta = if meta_path.is_file() {
        let text = std::fs::read_to_string(&meta_path).map_err(|e| Error::io(&meta_path, e))?;
        toml::from_str(&text)
            .map_err(|e| Error::file(&meta_path, e.to_string().trim().to_string()))?
    } else {
        Meta::default()
    };
    let _ = meta.particle_mass_kg;
    let truth_path = dir.join("truth.json");
    let truth_power_w = if truth_path.is_file() {
        let text = std::fs::read_to_string(&truth_path).map_err(|e| Error::io(&truth_path, e))?;
        let t: Truth = serde_json::from_str(&text).map_err(|e| {
            Error::file(
                &truth_path,
                format!("expected the simulator's truth.json: {e}"),
            )
        })?;
        Some(t.power_w)
    } else {
        None
    };
    Ok(Recording {
        name,
        force: f,
        accel: a,
        drive_hint_hz: meta.freq_hz,
        amplitude_hint_m: meta.amplitude_m,
        truth_power_w,
    })
}

/// Reads every subfolder of `dir` (sorted by name) as a recording.
pub fn read_batch(dir: &Path) -> Result<Vec<Recording>> {
    batch_dirs(dir)?
        .iter()
        .map(|sub| read_recording_dir(sub))
        .collect()
}

/// The recording folders of a batch: the subfolders of `dir`, sorted by
/// name, or `dir` itself when it holds `force.csv`.
pub fn batch_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut subdirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    subdirs.sort();
    // A folder holding force.csv itself is one recording.
    if subdirs.is_empty() && dir.join("force.csv").is_file() {
        subdirs.push(dir.to_path_buf());
    }
    if subdirs.is_empty() {
        return Err(Error::file(
            dir,
            "no recordings: expected subfolders holding force.csv and accel.csv",
        ));
    }
    Ok(subdirs)
}
