//! Batch work split over many machines: `--shard I/N` and `gdamp merge`.
//!
//! A batch command (`power --batch`, `track` over several folders, the
//! simulator's scans, `diagnose --batch`) works through an ordered list of
//! items: recordings, frame folders, box lengths, amplitudes. With
//! `--shard I/N` it processes only share `I` of `N`, so a cluster scheduler
//! (a Slurm job array) can run the shares side by side; `gdamp merge` then
//! joins the shares' tables into the file one unsharded run would have
//! written, byte for byte.
//!
//! # Conventions
//!
//! * **`I` is 0-based**: `0 <= I < N`. A Slurm array `--array=0-(N-1)` passes
//!   `$SLURM_ARRAY_TASK_ID` straight through (`--shard "$SLURM_ARRAY_TASK_ID/$N"`).
//! * **The split is contiguous**: the command lists its items in its own
//!   deterministic order (folders sorted by name, scan values in range
//!   order), and shard `I` of `N` takes items `floor(I n / N) ..
//!   floor((I + 1) n / N)` of the `n` items. Shares differ in size by at most
//!   one item; a shard may be empty when `N > n` (it still writes its table,
//!   with the header only, so that merge sees every shard).
//! * **Names**: a sharded run writes the table it would have written,
//!   `DIR/map.csv`, as `DIR/map.shard-I-of-N.csv`, beside a manifest
//!   `DIR/map.shard-I-of-N.json` ([`ShardManifest`]). All shards may share
//!   one output folder (on a cluster's shared file system).
//! * **Merge** ([`merge_shards`]) reads the manifests and checks that the
//!   shards come from one run (same command, same settings, same item list,
//!   recorded as hashes), that every shard `0..N` is there exactly once, that
//!   the headers agree, and that no table was changed after its shard wrote
//!   it (row count and content hash). It then writes the header once and the
//!   shards' rows in shard order, which is the unsharded row order because
//!   the split is contiguous and each command writes rows in item order.
//!
//! None of the batch commands writes a JSON summary file, only tables; the
//! `--json` object a shard prints on stdout describes that shard alone, and
//! merge prints its own ([`MergeReport`]).
//!
//! ```
//! use gdamp::shard::Shard;
//! let s: Shard = "1/3".parse().unwrap();
//! assert_eq!(s.range(10), 3..6);
//! let items = ["a", "b", "c", "d", "e", "f", "g", "h", "i", "j"];
//! assert_eq!(s.select(&items), &["d", "e", "f"]);
//! ```

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// The manifest format written by this version.
pub const MANIFEST_FORMAT: &str = "gdamp-shard-1";

/// Share `index` (0-based) of `count` shares of a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Shard {
    /// Which share, `0 <= index < count`.
    pub index: usize,
    /// How many shares the batch is split into, at least 1.
    pub count: usize,
}

impl Shard {
    /// A shard, checking `index < count` and `count >= 1`.
    pub fn new(index: usize, count: usize) -> Result<Shard> {
        if count == 0 {
            return Err(Error::param(
                "shard",
                "N must be at least 1 in I/N (got N = 0)",
            ));
        }
        if index >= count {
            let hint = if index == count {
                format!(
                    "; shards are numbered from 0 (a Slurm array for {count} shards is --array=0-{})",
                    count - 1
                )
            } else {
                String::new()
            };
            return Err(Error::param(
                "shard",
                format!("expected 0 <= I < N in I/N, got {index}/{count}{hint}"),
            ));
        }
        Ok(Shard { index, count })
    }

    /// The indices of this shard's items among `n` items (contiguous block).
    pub fn range(&self, n: usize) -> Range<usize> {
        let at = |i: usize| ((i as u128 * n as u128) / self.count as u128) as usize;
        at(self.index)..at(self.index + 1)
    }

    /// This shard's items of the ordered list `items`.
    pub fn select<'a, T>(&self, items: &'a [T]) -> &'a [T] {
        &items[self.range(items.len())]
    }

    /// The file a sharded run writes instead of `path`:
    /// `DIR/map.csv` -> `DIR/map.shard-I-of-N.csv`.
    pub fn table_path(&self, path: &Path) -> PathBuf {
        let (stem, ext) = stem_ext(path);
        let suffix = ext.map(|e| format!(".{e}")).unwrap_or_default();
        path.with_file_name(format!(
            "{stem}.shard-{}-of-{}{suffix}",
            self.index, self.count
        ))
    }

    /// The manifest beside [`Shard::table_path`]: `DIR/map.shard-I-of-N.json`.
    pub fn manifest_path(&self, path: &Path) -> PathBuf {
        let (stem, _) = stem_ext(path);
        path.with_file_name(format!(
            "{stem}.shard-{}-of-{}.json",
            self.index, self.count
        ))
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = Error;

    /// Parses `I/N` (0-based `I`), e.g. `0/4` ... `3/4`.
    fn from_str(s: &str) -> Result<Shard> {
        let bad = || {
            Error::param(
                "shard",
                format!(
                    "expected I/N with whole numbers 0 <= I < N (e.g. 0/4 for the first of 4 shards), got `{s}`"
                ),
            )
        };
        let (i, n) = s.trim().split_once('/').ok_or_else(bad)?;
        let i: usize = i.trim().parse().map_err(|_| bad())?;
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        Shard::new(i, n)
    }
}

/// `DIR/map.csv` -> ("map", Some("csv")).
fn stem_ext(path: &Path) -> (String, Option<String>) {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = path.extension().map(|e| e.to_string_lossy().into_owned());
    (stem, ext)
}

/// 64-bit FNV-1a, as 16 hex digits: a fingerprint to tell runs and file
/// contents apart (not a cryptographic hash).
pub fn fingerprint(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// The fingerprint of an item list (names joined by newlines).
fn items_fingerprint(items: &[String]) -> String {
    let mut text = String::new();
    for it in items {
        text.push_str(it);
        text.push('\n');
    }
    fingerprint(text.as_bytes())
}

/// One batch run's split: which items it owns and how it writes its tables.
///
/// Without a shard it owns every item and [`Split::write_table`] writes the
/// table at its usual path, exactly as an unsharded command always did.
#[derive(Debug, Clone)]
pub struct Split {
    /// The share, or `None` for the whole batch.
    pub shard: Option<Shard>,
    /// The command, e.g. `power --batch` (recorded in manifests).
    pub command: String,
    /// Every item of the batch, in the command's deterministic order.
    pub items: Vec<String>,
    /// Fingerprint of the settings that shape the output (see [`Split::new`]).
    pub settings_hash: String,
}

impl Split {
    /// The split of `items` (all of them, in the command's deterministic
    /// order) for `shard`. `settings` is any text that changes when an option
    /// that shapes the output changes (e.g. the options struct's `Debug`
    /// form): merge refuses shards whose settings differ.
    pub fn new(
        shard: Option<Shard>,
        command: impl Into<String>,
        items: Vec<String>,
        settings: &str,
    ) -> Split {
        Split {
            shard,
            command: command.into(),
            items,
            settings_hash: fingerprint(settings.as_bytes()),
        }
    }

    /// The indices of this run's items in [`Split::items`].
    pub fn range(&self) -> Range<usize> {
        match self.shard {
            Some(s) => s.range(self.items.len()),
            None => 0..self.items.len(),
        }
    }

    /// This run's share of `v`, a list parallel to [`Split::items`].
    pub fn select<'a, T>(&self, v: &'a [T]) -> &'a [T] {
        match self.shard {
            Some(s) => s.select(v),
            None => v,
        }
    }

    /// Where the table that an unsharded run writes at `path` goes.
    pub fn table_path(&self, path: &Path) -> PathBuf {
        match self.shard {
            Some(s) => s.table_path(path),
            None => path.to_path_buf(),
        }
    }

    /// Writes a table (`text`: a header line, then one record per line).
    ///
    /// Unsharded: `text` goes to `path`. Sharded: it goes to
    /// [`Shard::table_path`], and the manifest to [`Shard::manifest_path`].
    /// Both atomically. Returns the table's path.
    pub fn write_table(&self, path: &Path, text: &str) -> Result<PathBuf> {
        let Some(shard) = self.shard else {
            crate::io::write_atomic(path, text.as_bytes())?;
            return Ok(path.to_path_buf());
        };
        let (header, rows) = split_records(text.as_bytes());
        let range = self.range();
        let output = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let manifest = ShardManifest {
            format: MANIFEST_FORMAT.into(),
            gdamp_version: crate::VERSION.into(),
            command: self.command.clone(),
            output,
            shard_index: shard.index,
            shard_count: shard.count,
            run_id: self.run_id(),
            settings_hash: self.settings_hash.clone(),
            items_total: self.items.len(),
            items_hash: items_fingerprint(&self.items),
            first_item: range.start,
            items: self.items[range].to_vec(),
            header: String::from_utf8_lossy(trim_eol(header)).into_owned(),
            rows: rows.len(),
            content_hash: fingerprint(text.as_bytes()),
        };
        let table = shard.table_path(path);
        crate::io::write_atomic(&table, text.as_bytes())?;
        crate::io::write_json(shard.manifest_path(path), &manifest)?;
        Ok(table)
    }

    /// One fingerprint of command, settings and item list: shards of one
    /// run share it.
    pub fn run_id(&self) -> String {
        let text = format!(
            "{}\n{}\n{}\n{}",
            self.command,
            self.settings_hash,
            self.items.len(),
            items_fingerprint(&self.items)
        );
        fingerprint(text.as_bytes())
    }
}

/// What a sharded run records beside each table (`NAME.shard-I-of-N.json`),
/// for [`merge_shards`] to check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardManifest {
    /// [`MANIFEST_FORMAT`].
    pub format: String,
    /// The gdamp version that wrote the shard.
    pub gdamp_version: String,
    /// The command, e.g. `power --batch`.
    pub command: String,
    /// File name of the table an unsharded run writes, e.g. `map.csv`.
    pub output: String,
    /// The shard's index (0-based).
    pub shard_index: usize,
    /// The number of shards.
    pub shard_count: usize,
    /// Fingerprint of command, settings and the whole item list.
    pub run_id: String,
    /// Fingerprint of the settings alone.
    pub settings_hash: String,
    /// Number of items in the whole batch.
    pub items_total: usize,
    /// Fingerprint of the whole item list.
    pub items_hash: String,
    /// Position of this shard's first item in the whole list.
    pub first_item: usize,
    /// This shard's items, in order.
    pub items: Vec<String>,
    /// The table's header line.
    pub header: String,
    /// Data records in the table.
    pub rows: usize,
    /// Fingerprint of the whole table file.
    pub content_hash: String,
}

/// Options of [`merge_shards`].
#[derive(Debug, Clone, Default)]
pub struct MergeOptions {
    /// Where to write the merged table (default: the unsharded name beside
    /// the first shard, e.g. `DIR/map.csv`).
    pub out: Option<PathBuf>,
}

/// What [`merge_shards`] did.
#[derive(Debug, Clone, Serialize)]
pub struct MergeReport {
    /// The merged table written.
    pub out: PathBuf,
    /// The command whose shards were merged.
    pub command: String,
    /// Number of shards merged.
    pub shards: usize,
    /// Items of the whole batch.
    pub items: usize,
    /// Data records in the merged table.
    pub rows: usize,
    /// The shard tables read, in shard order.
    pub inputs: Vec<PathBuf>,
}

/// Splits CSV text into the header record and the data records, each slice
/// keeping its line end; a newline inside double quotes does not end a record.
fn split_records(text: &[u8]) -> (&[u8], Vec<&[u8]>) {
    let mut records = Vec::new();
    let mut start = 0;
    let mut quoted = false;
    for (i, &b) in text.iter().enumerate() {
        match b {
            b'"' => quoted = !quoted,
            b'\n' if !quoted => {
                records.push(&text[start..=i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    if start < text.len() {
        records.push(&text[start..]);
    }
    if records.is_empty() {
        return (&text[..0], records);
    }
    let header = records.remove(0);
    (header, records)
}

fn trim_eol(line: &[u8]) -> &[u8] {
    let line = line.strip_suffix(b"\n").unwrap_or(line);
    line.strip_suffix(b"\r").unwrap_or(line)
}

/// `map.shard-2-of-8` -> ("map", 2, 8).
fn parse_shard_stem(stem: &str) -> Option<(&str, usize, usize)> {
    let (base, tail) = stem.rsplit_once(".shard-")?;
    let (i, n) = tail.split_once("-of-")?;
    Some((base, i.parse().ok()?, n.parse().ok()?))
}

/// The shard tables named by `inputs`: each input is a shard table
/// (`map.shard-0-of-3.csv`), its manifest (`.json`) or any other file of the
/// shard (`.png`), or the unsharded name
/// (`map.csv`), which stands for every `map.shard-*-of-*.csv` beside it.
fn shard_tables(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in inputs {
        let (stem, ext) = stem_ext(p);
        if parse_shard_stem(&stem).is_some() {
            // any file of a shard (table, manifest, plot) stands for its table;
            // a table without a manifest is reported when read
            let manifest = p.with_file_name(format!("{stem}.json"));
            let table = if ext.as_deref() == Some("json") || manifest.exists() {
                find_table_beside(&manifest, &stem)?
            } else {
                p.clone()
            };
            out.push(table);
            continue;
        }
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let ext = ext.unwrap_or_default();
        let mut found: Vec<PathBuf> = std::fs::read_dir(&dir)
            .map_err(|e| Error::io(&dir, e))?
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|q| {
                let (s, e) = stem_ext(q);
                e.unwrap_or_default() == ext
                    && parse_shard_stem(&s).is_some_and(|(base, _, _)| base == stem)
            })
            .collect();
        if found.is_empty() {
            return Err(Error::file(
                p,
                format!(
                    "no shards found: expected files {stem}.shard-I-of-N.{ext} in {}",
                    dir.display()
                ),
            ));
        }
        found.sort();
        out.extend(found);
    }
    Ok(out)
}

/// The table a manifest `map.shard-0-of-3.json` belongs to: the shard name
/// of the table it records (`output`, e.g. `map.csv`).
fn find_table_beside(manifest: &Path, stem: &str) -> Result<PathBuf> {
    let m = read_manifest(manifest)?;
    let (_, ext) = stem_ext(Path::new(&m.output));
    let ext = ext.map(|e| format!(".{e}")).unwrap_or_default();
    Ok(manifest.with_file_name(format!("{stem}{ext}")))
}

fn read_manifest(path: &Path) -> Result<ShardManifest> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| {
        Error::parse(
            path,
            e.line() as u64,
            format!("not a gdamp shard manifest: {e}"),
        )
    })
}

/// One shard as read by merge.
struct ShardRead {
    table: PathBuf,
    manifest_path: PathBuf,
    manifest: ShardManifest,
    bytes: Vec<u8>,
}

fn read_shard(table: &Path) -> Result<ShardRead> {
    let (stem, _) = stem_ext(table);
    let (_, i, n) = parse_shard_stem(&stem)
        .ok_or_else(|| Error::file(table, "not a shard table: expected NAME.shard-I-of-N.EXT"))?;
    let manifest_path = table.with_file_name(format!("{stem}.json"));
    let manifest = match read_manifest(&manifest_path) {
        Err(Error::Io { source, .. }) => {
            return Err(Error::file(
                &manifest_path,
                format!(
                    "cannot read the manifest of shard {i}/{n} ({source}); was {} written by a `--shard` run?",
                    table.display()
                ),
            ))
        }
        other => other?,
    };
    if manifest.format != MANIFEST_FORMAT {
        return Err(Error::file(
            &manifest_path,
            format!(
                "manifest format `{}`, expected `{MANIFEST_FORMAT}`",
                manifest.format
            ),
        ));
    }
    if (manifest.shard_index, manifest.shard_count) != (i, n) {
        return Err(Error::file(
            &manifest_path,
            format!(
                "says shard {}/{} but its name says {i}/{n}",
                manifest.shard_index, manifest.shard_count
            ),
        ));
    }
    let bytes = std::fs::read(table).map_err(|e| Error::io(table, e))?;
    Ok(ShardRead {
        table: table.to_path_buf(),
        manifest_path,
        manifest,
        bytes,
    })
}

/// Joins the shard tables named by `inputs` into the table one unsharded run
/// would have written, after checking them (see the [module docs](self)).
///
/// `inputs` may name shard tables, their manifests (or any file of a shard:
/// `DIR/map.shard-*` is fine), or the unsharded table
/// name (`DIR/map.csv`: every `DIR/map.shard-*-of-*.csv`). Errors name the
/// file and say what is wrong: a missing or duplicate shard, a differing
/// header, shards of different runs, a table changed since it was written.
pub fn merge_shards(inputs: &[PathBuf], opts: &MergeOptions) -> Result<MergeReport> {
    if inputs.is_empty() {
        return Err(Error::invalid(
            "merge: no inputs; name the shard tables (DIR/map.shard-*-of-*.csv) or the table (DIR/map.csv)",
        ));
    }
    let tables = shard_tables(inputs)?;
    let mut shards: Vec<ShardRead> = Vec::with_capacity(tables.len());
    for t in &tables {
        // the same file named twice (a glob and its manifest) is read once
        if shards.iter().any(|s| same_file(&s.table, t)) {
            continue;
        }
        shards.push(read_shard(t)?);
    }
    let first = &shards[0];
    let (head0, _) = split_records(&first.bytes);
    for s in &shards[1..] {
        let (head, _) = split_records(&s.bytes);
        if head != head0 {
            return Err(Error::file(
                &s.table,
                format!(
                    "header differs from {}'s:\n  {}\n  {}",
                    first.table.display(),
                    String::from_utf8_lossy(trim_eol(head)),
                    String::from_utf8_lossy(trim_eol(head0))
                ),
            ));
        }
    }
    let m0 = &first.manifest;
    for s in &shards[1..] {
        let m = &s.manifest;
        let what = if m.command != m0.command || m.output != m0.output {
            Some(format!(
                "`{}` writing {} vs `{}` writing {}",
                m.command, m.output, m0.command, m0.output
            ))
        } else if m.shard_count != m0.shard_count {
            Some(format!(
                "split into {} shards vs {}",
                m.shard_count, m0.shard_count
            ))
        } else if m.items_total != m0.items_total || m.items_hash != m0.items_hash {
            Some(format!(
                "different item lists ({} items, hash {} vs {} items, hash {})",
                m.items_total, m.items_hash, m0.items_total, m0.items_hash
            ))
        } else if m.settings_hash != m0.settings_hash {
            Some(format!(
                "different settings (hash {} vs {})",
                m.settings_hash, m0.settings_hash
            ))
        } else if m.run_id != m0.run_id || m.gdamp_version != m0.gdamp_version {
            Some(format!(
                "run {} (gdamp {}) vs run {} (gdamp {})",
                m.run_id, m.gdamp_version, m0.run_id, m0.gdamp_version
            ))
        } else {
            None
        };
        if let Some(what) = what {
            return Err(Error::file(
                &s.manifest_path,
                format!(
                    "shards from different runs: this shard and {} differ: {what}",
                    first.manifest_path.display()
                ),
            ));
        }
    }
    let n = m0.shard_count;
    let mut by_index: Vec<Option<usize>> = vec![None; n];
    for (k, s) in shards.iter().enumerate() {
        let i = s.manifest.shard_index;
        if let Some(j) = by_index[i] {
            return Err(Error::file(
                &s.table,
                format!(
                    "duplicate shard {i}/{n}: also given as {}",
                    shards[j].table.display()
                ),
            ));
        }
        by_index[i] = Some(k);
    }
    let missing: Vec<usize> = (0..n).filter(|&i| by_index[i].is_none()).collect();
    if !missing.is_empty() {
        let names: Vec<String> = missing
            .iter()
            .take(5)
            .map(|&i| {
                Shard { index: i, count: n }
                    .table_path(&first.table.with_file_name(&m0.output))
                    .display()
                    .to_string()
            })
            .collect();
        let list: Vec<String> = missing.iter().map(|i| i.to_string()).collect();
        return Err(Error::invalid(format!(
            "missing {} of {n} shards: {} (expected {}{})",
            missing.len(),
            list.join(", "),
            names.join(", "),
            if missing.len() > 5 { ", ..." } else { "" }
        )));
    }
    let mut out_bytes: Vec<u8> = head0.to_vec();
    let mut rows = 0;
    let mut next_item = 0;
    let mut inputs_used = Vec::with_capacity(n);
    for k in by_index.into_iter().flatten() {
        let s = &shards[k];
        let m = &s.manifest;
        let (_, recs) = split_records(&s.bytes);
        if fingerprint(&s.bytes) != m.content_hash || recs.len() != m.rows {
            return Err(Error::file(
                &s.table,
                format!(
                    "changed since shard {}/{n} wrote it: {} data rows (manifest: {}), content hash {} (manifest: {})",
                    m.shard_index,
                    recs.len(),
                    m.rows,
                    fingerprint(&s.bytes),
                    m.content_hash
                ),
            ));
        }
        let expected = Shard {
            index: m.shard_index,
            count: n,
        }
        .range(m.items_total);
        if m.first_item != next_item
            || m.first_item != expected.start
            || m.items.len() != expected.len()
        {
            return Err(Error::file(
                &s.manifest_path,
                format!(
                    "holds items {}..{} but shard {}/{n} of {} items is {}..{}",
                    m.first_item,
                    m.first_item + m.items.len(),
                    m.shard_index,
                    m.items_total,
                    expected.start,
                    expected.end
                ),
            ));
        }
        next_item = expected.end;
        // a table whose last line lacks its newline would glue two records
        if let Some(last) = out_bytes.last() {
            if *last != b'\n' && !recs.is_empty() {
                out_bytes.push(b'\n');
            }
        }
        for r in recs {
            out_bytes.extend_from_slice(r);
        }
        rows += m.rows;
        inputs_used.push(s.table.clone());
    }
    let out = opts
        .out
        .clone()
        .unwrap_or_else(|| first.table.with_file_name(&m0.output));
    if shards.iter().any(|s| same_file(&s.table, &out)) {
        return Err(Error::file(&out, "merge would overwrite one of its inputs"));
    }
    if let Some(dir) = out.parent() {
        if !dir.as_os_str().is_empty() {
            crate::io::create_dir(dir)?;
        }
    }
    crate::io::write_atomic(&out, &out_bytes)?;
    Ok(MergeReport {
        out,
        command: m0.command.clone(),
        shards: n,
        items: m0.items_total,
        rows,
        inputs: inputs_used,
    })
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contiguous_split_covers_every_item_once_in_order() {
        for n in 0..40 {
            for count in 1..12 {
                let mut seen = Vec::new();
                for index in 0..count {
                    let r = Shard { index, count }.range(n);
                    assert!(r.len() <= n / count + 1 && r.len() >= n / count);
                    seen.extend(r);
                }
                assert_eq!(seen, (0..n).collect::<Vec<_>>(), "n {n} count {count}");
            }
        }
    }

    #[test]
    fn parses_and_rejects_specs() {
        assert_eq!(
            "0/1".parse::<Shard>().unwrap(),
            Shard { index: 0, count: 1 }
        );
        assert_eq!(
            " 3 / 4 ".parse::<Shard>().unwrap(),
            Shard { index: 3, count: 4 }
        );
        for bad in ["", "1", "a/b", "1/", "/3", "-1/3", "1/3/4", "1.0/3", "1,3"] {
            let e = bad.parse::<Shard>().unwrap_err().to_string();
            assert!(e.contains("expected I/N"), "{bad}: {e}");
        }
        let e = "4/4".parse::<Shard>().unwrap_err().to_string();
        assert!(e.contains("0 <= I < N") && e.contains("--array=0-3"), "{e}");
        let e = "0/0".parse::<Shard>().unwrap_err().to_string();
        assert!(e.contains("at least 1"), "{e}");
    }

    #[test]
    fn records_split_at_unquoted_newlines_only() {
        let text = b"a,b\n1,\"x\ny\"\n2,z";
        let (h, r) = split_records(text);
        assert_eq!(h, b"a,b\n");
        assert_eq!(r, vec![&b"1,\"x\ny\"\n"[..], &b"2,z"[..]]);
        let mut joined = h.to_vec();
        r.iter().for_each(|x| joined.extend_from_slice(x));
        assert_eq!(joined, text);
    }

    #[test]
    fn shard_names() {
        let s = Shard { index: 2, count: 8 };
        let p = Path::new("out/map.csv");
        assert_eq!(s.table_path(p), Path::new("out/map.shard-2-of-8.csv"));
        assert_eq!(s.manifest_path(p), Path::new("out/map.shard-2-of-8.json"));
        assert_eq!(parse_shard_stem("map.shard-2-of-8"), Some(("map", 2, 8)));
        assert_eq!(parse_shard_stem("map"), None);
    }
}
