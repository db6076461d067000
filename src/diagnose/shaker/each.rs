//! Diagnosing each recording of a batch on its own, one table row per
//! recording (`gdamp diagnose --batch DIR --each TABLE.csv [--shard I/N]`).
//!
//! [`diagnose_shaker`] over a batch fits the effects
//! jointly: one answer for all recordings, which is what separates look-alike
//! causes across drives. A lab with thousands of recordings from different
//! sessions wants the other question answered, recording by recording: which
//! ones carry a sensor or a physics problem. [`diagnose_each`] runs the
//! diagnosis on every recording alone (with the same `--empty` references
//! and the same ensemble seeds), so each row depends on its recording and
//! the settings only. That makes the work splittable: with a
//! [`Shard`] a run diagnoses only its share and writes
//! `TABLE.shard-I-of-N.csv` with a manifest, and `gdamp merge TABLE.csv`
//! joins the shares into the file one unsharded run writes, byte for byte.
//!
//! A recording that cannot be read or diagnosed gets a row with `status`
//! `failed` and the reason in `error`; the others go on.

use super::{batch_dirs, diagnose_shaker, read_recording_dir, Recording, ShakerDiagnoseOptions};
use crate::config::Experiment;
use crate::error::Result;
use crate::shard::{Shard, Split};
use std::path::{Path, PathBuf};

/// The header of the per-recording table.
///
/// `cause_params` and `cause_stderr` hold the named cause's fitted sizes as
/// `key=value` pairs joined by `;` (keys carry units); `ambiguous_with` joins
/// names by `;`. Held-out errors are RMS force errors in N.
pub const EACH_HEADER: &str = "recording,status,cause,ambiguous_with,cause_params,cause_stderr,baseline_chi2,baseline_p_value,heldout_error_before_n,heldout_error_after_n,drive_hz,amplitude_m,gamma,power_uncorrected_w,power_corrected_w,power_truth_w,error";

/// Options of [`diagnose_each`].
#[derive(Debug, Clone, Default)]
pub struct EachOptions {
    /// The diagnosis of each recording (its `progress` is ignored).
    pub diagnose: ShakerDiagnoseOptions,
    /// Diagnose only this share of the batch.
    pub shard: Option<Shard>,
    /// Progress bar over recordings on stderr.
    pub progress: bool,
}

/// One recording's outcome.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EachRow {
    /// The recording's folder name.
    pub recording: String,
    /// The named cause (`none`, `unexplained`, a catalogue name); `None` when
    /// the recording failed.
    pub cause: Option<String>,
    /// Why it failed.
    pub error: Option<String>,
}

/// What [`diagnose_each`] did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EachReport {
    /// This run's rows, in the batch's sorted order.
    pub rows: Vec<EachRow>,
    /// Rows whose recording failed.
    pub failed: usize,
    /// The table written (the shard's table when sharded).
    pub table: PathBuf,
    /// The share diagnosed, when sharded.
    pub shard: Option<Shard>,
    /// Recordings in the whole batch (all shards).
    pub recordings_total: usize,
}

/// Diagnoses every recording under `dir` on its own (or this shard's share)
/// against experiment `exp`, with the reference recordings `empty` added to
/// each, and writes the table to `table` (see [`EACH_HEADER`]).
///
/// Errors only when `dir` cannot be listed or the table cannot be written;
/// a recording that fails is a row.
pub fn diagnose_each(
    dir: &Path,
    empty: Option<&[Recording]>,
    exp: &Experiment,
    table: &Path,
    opts: &EachOptions,
) -> Result<EachReport> {
    let subdirs = batch_dirs(dir)?;
    // The table's folder first, so a bad path fails before the work.
    if let Some(parent) = table.parent().filter(|p| !p.as_os_str().is_empty()) {
        crate::io::create_dir(parent)?;
    }
    let names: Vec<String> = subdirs
        .iter()
        .map(|p| {
            p.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        })
        .collect();
    let mut diag = opts.diagnose.clone();
    diag.progress = false;
    let empty_names: Vec<&str> = empty
        .unwrap_or(&[])
        .iter()
        .map(|r| r.name.as_str())
        .collect();
    let settings = format!("{diag:?}\n{empty_names:?}\n{}", exp.to_toml());
    let split = Split::new(opts.shard, "diagnose --batch --each", names, &settings);
    let mine = split.select(&subdirs);
    let bar = if opts.progress {
        crate::progress::bar(mine.len() as u64, "recordings")
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut text = String::from(EACH_HEADER);
    text.push('\n');
    let mut rows = Vec::with_capacity(mine.len());
    for sub in mine {
        let (row, line) = diagnose_one(sub, empty, exp, &diag);
        text.push_str(&line);
        rows.push(row);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let written = split.write_table(table, &text)?;
    let failed = rows.iter().filter(|r| r.error.is_some()).count();
    Ok(EachReport {
        rows,
        failed,
        table: written,
        shard: opts.shard,
        recordings_total: subdirs.len(),
    })
}

/// Diagnoses one recording folder: its row and its CSV line.
fn diagnose_one(
    sub: &Path,
    empty: Option<&[Recording]>,
    exp: &Experiment,
    opts: &ShakerDiagnoseOptions,
) -> (EachRow, String) {
    let name = sub
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let result = read_recording_dir(sub)
        .and_then(|rec| diagnose_shaker(std::slice::from_ref(&rec), empty, exp, opts));
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    let num = |v: f64| format!("{v}");
    let opt = |v: Option<f64>| v.map(num).unwrap_or_default();
    let (row, fields) = match result {
        Ok(d) => {
            let cause = d.candidates.iter().find(|c| c.name == d.cause);
            let pairs = |m: Option<&std::collections::BTreeMap<String, f64>>| {
                m.map(|m| {
                    m.iter()
                        .map(|(k, v)| format!("{k}={v}"))
                        .collect::<Vec<_>>()
                        .join(";")
                })
                .unwrap_or_default()
            };
            let rec = d.recordings.iter().find(|r| !r.empty);
            let fields = vec![
                name.clone(),
                "ok".into(),
                d.cause.clone(),
                d.ambiguous_with.join(";"),
                pairs(cause.map(|c| &c.params)),
                pairs(cause.map(|c| &c.stderr)),
                num(d.baseline.chi2),
                num(d.baseline.p_value),
                num(d.gain.heldout_error_before),
                num(d.gain.heldout_error_after),
                opt(rec.map(|r| r.drive_hz)),
                opt(rec.map(|r| r.amplitude_m)),
                opt(rec.map(|r| r.gamma)),
                opt(rec.map(|r| r.power_uncorrected_w)),
                opt(rec.map(|r| r.power_corrected_w)),
                opt(rec.and_then(|r| r.power_truth_w)),
                String::new(),
            ];
            let row = EachRow {
                recording: name.clone(),
                cause: Some(d.cause),
                error: None,
            };
            (row, fields)
        }
        Err(e) => {
            let msg = e.to_string();
            let mut fields = vec![name.clone(), "failed".into()];
            fields.extend(std::iter::repeat_n(String::new(), 14));
            fields.push(msg.clone());
            let row = EachRow {
                recording: name.clone(),
                cause: None,
                error: Some(msg),
            };
            (row, fields)
        }
    };
    // Writing to a Vec cannot fail; a failure here would be a bug, so keep
    // the row readable rather than panic.
    let _ = w.write_record(&fields);
    let line = w
        .into_inner()
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .unwrap_or_default();
    (row, line)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_has_one_name_per_field() {
        let n = EACH_HEADER.split(',').count();
        assert_eq!(n, 17);
        let mut names: Vec<&str> = EACH_HEADER.split(',').collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), n, "duplicate column name");
    }

    #[test]
    fn failed_rows_have_every_field() {
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("r00");
        std::fs::create_dir(&sub).unwrap();
        let exp = crate::config::preset("sack2013").unwrap();
        let (row, line) = diagnose_one(&sub, None, &exp, &ShakerDiagnoseOptions::default());
        assert!(row.error.as_deref().unwrap().contains("force.csv"));
        let mut r = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(line.as_bytes());
        let rec = r.records().next().unwrap().unwrap();
        assert_eq!(rec.len(), 17);
        assert_eq!(&rec[1], "failed");
    }
}
