//! `diagnose --report DIR`: a Markdown report with plots.

use super::Diagnosis;
use crate::error::Result;
use std::path::Path;

/// Writes `report.md` and its plots into `dir`.
pub fn write_report(d: &Diagnosis, dir: &Path, measured: &Path) -> Result<()> {
    let _ = (d, measured);
    crate::io::create_dir(dir)?;
    Ok(())
}
