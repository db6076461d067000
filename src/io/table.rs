//! Numeric CSV tables with named columns.

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

/// Which column to take: the first header among `names` that the file has.
#[derive(Debug, Clone)]
pub struct ColumnSpec {
    /// Accepted header names, in order of preference (e.g. `["t_s", "t"]`).
    pub names: Vec<String>,
    /// Whether a file without any of the names is an error.
    pub required: bool,
}

impl ColumnSpec {
    /// A required column with the given aliases.
    pub fn required(names: &[&str]) -> Self {
        ColumnSpec {
            names: names.iter().map(|s| s.to_string()).collect(),
            required: true,
        }
    }
    /// An optional column with the given aliases.
    pub fn optional(names: &[&str]) -> Self {
        ColumnSpec {
            names: names.iter().map(|s| s.to_string()).collect(),
            required: false,
        }
    }
}

/// Columns read from a CSV file, in the order they were asked for.
#[derive(Debug, Clone)]
pub struct Table {
    /// The file the table came from.
    pub path: PathBuf,
    /// One entry per [`ColumnSpec`]: `None` where an optional column was absent.
    pub columns: Vec<Option<Vec<f64>>>,
    /// The header each column was found under.
    pub headers: Vec<Option<String>>,
    /// Line number (1-based) of the first data row.
    first_line: u64,
    /// Rows after which the file skipped lines (comments): (row index, its line).
    jumps: Vec<(usize, u64)>,
    n_rows: usize,
}

impl Table {
    /// Number of data rows.
    pub fn len(&self) -> usize {
        self.n_rows
    }

    /// True when the file had a header but no data rows.
    pub fn is_empty(&self) -> bool {
        self.n_rows == 0
    }

    /// The 1-based line in the file of data row `row`.
    pub fn line_of(&self, row: usize) -> u64 {
        let idx = self.jumps.partition_point(|&(r, _)| r <= row);
        if idx == 0 {
            self.first_line + row as u64
        } else {
            let (r, line) = self.jumps[idx - 1];
            line + (row - r) as u64
        }
    }

    /// Column `i`, which must be required (or present).
    pub fn column(&self, i: usize) -> &[f64] {
        self.columns[i].as_deref().unwrap_or(&[])
    }

    /// Takes ownership of column `i`.
    pub fn take(&mut self, i: usize) -> Option<Vec<f64>> {
        self.columns[i].take()
    }
}

/// Reads the columns named by `specs` from the CSV file at `path`.
///
/// The first line that does not start with `#` is the header; `#` lines
/// may only come before it. Every selected cell must parse as a finite number; the error names
/// the file, the line and the column otherwise.
pub fn read_table(path: impl AsRef<Path>, specs: &[ColumnSpec]) -> Result<Table> {
    let path = path.as_ref();
    use std::io::BufRead;
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut reader = std::io::BufReader::with_capacity(1 << 20, file);
    // Comment lines (`#`) are allowed before the header only.
    let mut skipped = 0u64;
    let mut skipped_bytes = 0u64;
    loop {
        let buf = reader.fill_buf().map_err(|e| Error::io(path, e))?;
        if buf.first() != Some(&b'#') {
            break;
        }
        let mut line = Vec::new();
        reader
            .read_until(b'\n', &mut line)
            .map_err(|e| Error::io(path, e))?;
        skipped += 1;
        skipped_bytes += line.len() as u64;
    }
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .flexible(false)
        .buffer_capacity(1 << 20)
        .from_reader(reader);
    let header = rdr
        .byte_headers()
        .map_err(|e| csv_error(path, skipped, e))?
        .clone();
    if header.is_empty() {
        return Err(Error::file(path, "empty file: expected a CSV header line"));
    }
    let names: Vec<String> = header
        .iter()
        .map(|h| String::from_utf8_lossy(h).trim().to_string())
        .collect();
    let mut index = Vec::with_capacity(specs.len());
    let mut headers = Vec::with_capacity(specs.len());
    for spec in specs {
        let found = spec
            .names
            .iter()
            .find_map(|want| names.iter().position(|n| n == want).map(|i| (i, want)));
        match found {
            Some((i, want)) => {
                index.push(Some(i));
                headers.push(Some(want.clone()));
            }
            None if spec.required => {
                return Err(Error::file(
                    path,
                    format!(
                        "missing column: expected a header named {} (found: {})",
                        spec.names
                            .iter()
                            .map(|n| format!("`{n}`"))
                            .collect::<Vec<_>>()
                            .join(" or "),
                        names.join(",")
                    ),
                ))
            }
            None => {
                index.push(None);
                headers.push(None);
            }
        }
    }
    let mut columns: Vec<Option<Vec<f64>>> = index.iter().map(|i| i.map(|_| Vec::new())).collect();
    let mut record = csv::ByteRecord::new();
    let mut first_line = 0u64;
    let mut jumps = Vec::new();
    let mut n_rows = 0usize;
    let mut expected_line = 0u64;
    // A record's own position points before any blank lines that precede
    // it; the reader's position after it points past its line end. So the
    // record's line is the latter minus one, except for a last line with no
    // line end.
    let file_len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let ends_with_newline = last_byte(path)? == Some(b'\n');
    loop {
        match rdr.read_byte_record(&mut record) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(csv_error(path, skipped, e)),
        }
        let after = rdr.position();
        let at_unterminated_end = skipped_bytes + after.byte() >= file_len && !ends_with_newline;
        let line = skipped + after.line() - if at_unterminated_end { 0 } else { 1 };
        if n_rows == 0 {
            first_line = line;
        } else if line != expected_line {
            jumps.push((n_rows, line));
        }
        expected_line = line + 1;
        for (k, col) in index.iter().enumerate() {
            let Some(ci) = *col else { continue };
            let cell = record.get(ci).unwrap_or(b"");
            let value = parse_f64(cell).ok_or_else(|| {
                Error::parse(
                    path,
                    line,
                    format!(
                        "column `{}`: expected a number, found `{}`",
                        names[ci],
                        String::from_utf8_lossy(cell)
                    ),
                )
            })?;
            if !value.is_finite() {
                return Err(Error::parse(
                    path,
                    line,
                    format!(
                        "column `{}`: expected a finite number, found `{}`",
                        names[ci],
                        String::from_utf8_lossy(cell)
                    ),
                ));
            }
            columns[k].as_mut().expect("selected").push(value);
        }
        n_rows += 1;
    }
    Ok(Table {
        path: path.to_path_buf(),
        columns,
        headers,
        first_line,
        jumps,
        n_rows,
    })
}

/// The file's last byte, if any.
fn last_byte(path: &Path) -> Result<Option<u8>> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    if f.seek(SeekFrom::End(-1)).is_err() {
        return Ok(None);
    }
    let mut b = [0u8; 1];
    f.read_exact(&mut b).map_err(|e| Error::io(path, e))?;
    Ok(Some(b[0]))
}

fn parse_f64(cell: &[u8]) -> Option<f64> {
    std::str::from_utf8(cell).ok()?.trim().parse::<f64>().ok()
}

fn csv_error(path: &Path, skipped: u64, e: csv::Error) -> Error {
    let line = e.position().map(|p| skipped + p.line());
    let msg = match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => {
            format!("expected {expected_len} fields, found {len}")
        }
        csv::ErrorKind::Io(err) => return Error::file(path, err.to_string()),
        _ => e.to_string(),
    };
    match line {
        Some(l) => Error::parse(path, l, msg),
        None => Error::file(path, msg),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn write(text: &str) -> tempfile::NamedTempFile {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(text.as_bytes()).unwrap();
        f
    }

    #[test]
    fn reads_aliases_and_reports_lines() {
        let f = write("# made by hand\n# two lines\nt,x\n0,1\n\n1,2\n2,3");
        let t = read_table(
            f.path(),
            &[
                ColumnSpec::required(&["t_s", "t"]),
                ColumnSpec::required(&["box_x_m", "x"]),
            ],
        )
        .unwrap();
        assert_eq!(t.column(0), &[0.0, 1.0, 2.0]);
        assert_eq!(t.column(1), &[1.0, 2.0, 3.0]);
        assert_eq!(t.line_of(0), 4);
        assert_eq!(t.line_of(1), 6);
        assert_eq!(t.line_of(2), 7);
    }

    #[test]
    fn text_in_number_names_line_and_column() {
        let f = write("t_s,force_n\n0,1\n1,abc\n");
        let err = read_table(
            f.path(),
            &[
                ColumnSpec::required(&["t_s"]),
                ColumnSpec::required(&["force_n"]),
            ],
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains(":3:"), "{err}");
        assert!(err.contains("force_n") && err.contains("abc"), "{err}");
    }

    #[test]
    fn missing_column_and_nan_and_empty() {
        let f = write("t_s,y\n0,1\n");
        let err = read_table(f.path(), &[ColumnSpec::required(&["force_n", "force"])]).unwrap_err();
        assert!(err.to_string().contains("missing column"), "{err}");
        let f = write("t_s\nNaN\n");
        let err = read_table(f.path(), &[ColumnSpec::required(&["t_s"])]).unwrap_err();
        assert!(err.to_string().contains("finite"), "{err}");
        let f = write("");
        let err = read_table(f.path(), &[ColumnSpec::required(&["t_s"])]).unwrap_err();
        assert!(err.to_string().contains("empty"), "{err}");
    }
}
