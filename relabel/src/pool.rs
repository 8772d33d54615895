//! The data pool: relabelled rows in the dataset format, their provenance, and which episodes
//! were consumed.
//!
//! ```text
//! pool/
//!   manifest.json, vision-NNNN.parquet, force-NNNN.parquet   the dataset (trainable as is)
//!   provenance/provenance-RRRR.parquet                       one row per sample, joined by
//!                                                            sample_id; RRRR = the manifest
//!                                                            revision that committed them
//!   pool.json                                                the episodes consumed
//! ```
//!
//! One relabel commits its rows with one manifest revision (the dataset's own atomic commit);
//! the provenance file is written before it, `pool.json` after it. An episode is consumed when
//! `pool.json` lists it or a committed dataset file names it in its `source_runs` (its SHA-256;
//! a relabel killed between the commit and `pool.json` has the entry made again by the next),
//! so a relabel killed at any point leaves a valid pool and the rerun adds exactly the rows
//! still missing: an orphaned provenance file is rewritten under the same revision, and an
//! episode without rows whose entry in `pool.json` was lost is read again, adding nothing.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use arrow::array::{ArrayRef, RecordBatch, StringArray, UInt32Array, UInt64Array};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};
use unbolt_datasets::{DatasetWriter, ForceSample, Manifest, VisionSample};
use unbolt_runtime::episode::read_episode;
use unbolt_store::{Producer, sha256_hex, write_atomic};

use crate::error::{Error, Result};
use crate::extract::{Extracted, Provenance, RelabelConfig, Row, extract};

/// Name of the pool's own record.
pub const POOL_FILE: &str = "pool.json";
/// Format tag of `pool.json`.
pub const POOL_FORMAT: &str = "unbolt-pool";
/// Rows per dataset file.
const ROWS_PER_FILE: usize = 512;

/// One consumed episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConsumedEpisode {
    /// The log's SHA-256.
    pub sha256: String,
    /// Its run directory's name and file name when it was consumed.
    pub run: String,
    /// Its file name.
    pub file: String,
    /// Rows it gave, per rule.
    pub rows: BTreeMap<String, u64>,
}

/// `pool.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoolRecord {
    /// Always [`POOL_FORMAT`].
    pub format: String,
    /// The code that last wrote it.
    pub producer: Producer,
    /// The dataset manifest revision it was written after.
    pub revision: u64,
    /// Every consumed episode, by SHA-256.
    pub episodes: BTreeMap<String, ConsumedEpisode>,
}

/// What one relabel did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RelabelSummary {
    /// The pool.
    pub pool: PathBuf,
    /// `dir` (the Parquet-directory pool) or `delta` (the Delta table).
    pub pool_kind: String,
    /// Log files found.
    pub logs: usize,
    /// Of those, episodes relabelled now.
    pub relabelled: usize,
    /// Of those, episodes the pool had already consumed (or duplicates of another log).
    pub already_consumed: usize,
    /// Bytes of the logs relabelled now (Delta pool: with those whose episodes another writer
    /// committed first).
    pub input_bytes: u64,
    /// Rows added, per rule (and the unlabelled and skipped counts).
    pub rows: BTreeMap<String, u64>,
    /// Vision rows added.
    pub vision_rows: usize,
    /// Force rows added.
    pub force_rows: usize,
    /// The manifest revision (directory pool) or table version (Delta pool) that committed
    /// them (`None` when nothing was added).
    pub revision: Option<u64>,
    /// Delta pool: commits lost to another writer and retried.
    pub commit_conflicts: usize,
    /// Wall time, seconds.
    pub wall_s: f64,
    /// The code that did it.
    pub producer: Producer,
}

fn pool_error(path: &Path, reason: impl Into<String>) -> Error {
    Error::Pool {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

impl PoolRecord {
    /// Reads `pool.json` of `pool`; an empty record when there is none.
    pub fn read(pool: &Path) -> Result<Self> {
        let path = pool.join(POOL_FILE);
        if !path.exists() {
            return Ok(Self {
                format: POOL_FORMAT.to_string(),
                producer: Producer::current(),
                revision: 0,
                episodes: BTreeMap::new(),
            });
        }
        let text = std::fs::read_to_string(&path).map_err(|e| pool_error(&path, e.to_string()))?;
        let record: Self = serde_json::from_str(&text)
            .map_err(|e| pool_error(&path, format!("not a pool record: {e}")))?;
        if record.format != POOL_FORMAT {
            return Err(pool_error(
                &path,
                format!("format `{}`, expected `{POOL_FORMAT}`", record.format),
            ));
        }
        Ok(record)
    }
}

/// The `.mcap` files of `logs` (a file, or a directory and its subdirectories), sorted.
pub fn log_files(logs: &Path) -> Result<Vec<PathBuf>> {
    if logs.is_file() {
        return Ok(vec![logs.to_path_buf()]);
    }
    let mut out = Vec::new();
    let mut dirs = vec![logs.to_path_buf()];
    while let Some(dir) = dirs.pop() {
        let entries = std::fs::read_dir(&dir).map_err(|e| Error::Log {
            path: dir.clone(),
            reason: e.to_string(),
        })?;
        for entry in entries {
            let path = entry
                .map_err(|e| Error::Log {
                    path: dir.clone(),
                    reason: e.to_string(),
                })?
                .path();
            if path.is_dir() {
                dirs.push(path);
            } else if path.extension().is_some_and(|e| e == "mcap") {
                out.push(path);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Relabels every log under `logs` into `pool`, calling `progress(done, total)` after each
/// log; episodes the pool already consumed add nothing.
pub fn relabel(
    logs: &Path,
    pool: &Path,
    config: &RelabelConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RelabelSummary> {
    config.validate()?;
    let started = Instant::now();
    let files = log_files(logs)?;
    std::fs::create_dir_all(pool).map_err(|e| pool_error(pool, e.to_string()))?;
    // The dataset's lock is held from here to the commit: two relabels of one pool take turns.
    let mut writer = DatasetWriter::open_or_create(pool)?;
    let mut record = PoolRecord::read(pool)?;
    let mut consumed: BTreeSet<String> = record.episodes.keys().cloned().collect();
    let committed: BTreeSet<String> = writer
        .manifest()
        .files
        .iter()
        .flat_map(|f| f.source_runs.iter().cloned())
        .collect();
    consumed.extend(committed.iter().cloned());
    let mut summary = RelabelSummary::new(pool, files.len(), "dir");
    let mut vision: Vec<(VisionSample, String)> = Vec::new();
    let mut force: Vec<(ForceSample, String)> = Vec::new();
    let mut provenance: Vec<Provenance> = Vec::new();
    let mut new_episodes = Vec::new();
    let mut restored = false;
    each_new_episode(
        &files,
        &mut consumed,
        config,
        &mut summary,
        progress,
        &mut |path, sha| {
            if committed.contains(sha) && !record.episodes.contains_key(sha) {
                // Its rows were committed by a relabel killed before it wrote `pool.json`:
                // the entry is made again from the same extraction (the rows are not).
                let extracted = extract(path, sha, &read_episode(path)?, config)?;
                record
                    .episodes
                    .insert(sha.to_string(), consumed_entry(path, sha, extracted.counts));
                restored = true;
            }
            Ok(())
        },
        &mut |path, sha, extracted| {
            for row in extracted.rows {
                provenance.push(row.provenance().clone());
                match row {
                    Row::Vision(s, _) => vision.push((*s, sha.to_string())),
                    Row::Force(s, _) => force.push((*s, sha.to_string())),
                }
            }
            new_episodes.push(consumed_entry(path, sha, extracted.counts));
        },
    )?;
    summary.vision_rows = vision.len();
    summary.force_rows = force.len();
    if !provenance.is_empty() {
        write_chunks(&mut writer, &vision)?;
        write_chunks(&mut writer, &force)?;
        let revision = writer.manifest().revision + 1;
        let dir = pool.join("provenance");
        std::fs::create_dir_all(&dir).map_err(|e| pool_error(&dir, e.to_string()))?;
        let path = dir.join(format!("provenance-{revision:04}.parquet"));
        write_atomic(&path, &provenance_parquet(&path, &provenance)?)?;
        writer.commit()?;
        summary.revision = Some(writer.manifest().revision);
    }
    if !new_episodes.is_empty() || restored {
        for e in new_episodes {
            record.episodes.insert(e.sha256.clone(), e);
        }
        record.producer = Producer::current();
        record.revision = writer.manifest().revision;
        let path = pool.join(POOL_FILE);
        let json =
            serde_json::to_vec_pretty(&record).map_err(|e| pool_error(&path, e.to_string()))?;
        write_atomic(&path, &json)?;
    }
    drop(writer);
    summary.wall_s = started.elapsed().as_secs_f64();
    Ok(summary)
}

/// `pool.json`'s entry of the episode logged at `path`.
pub(crate) fn consumed_entry(
    path: &Path,
    sha: &str,
    rows: BTreeMap<String, u64>,
) -> ConsumedEpisode {
    let name = |p: Option<&std::ffi::OsStr>| {
        p.map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    ConsumedEpisode {
        sha256: sha.to_string(),
        run: name(path.parent().and_then(|d| d.file_name())),
        file: name(path.file_name()),
        rows,
    }
}

impl RelabelSummary {
    /// An empty summary of a relabel of `logs` log files into `pool`.
    pub(crate) fn new(pool: &Path, logs: usize, pool_kind: &'static str) -> Self {
        Self {
            pool: pool.to_path_buf(),
            pool_kind: pool_kind.to_string(),
            logs,
            relabelled: 0,
            already_consumed: 0,
            input_bytes: 0,
            rows: BTreeMap::new(),
            vision_rows: 0,
            force_rows: 0,
            revision: None,
            commit_conflicts: 0,
            wall_s: 0.0,
            producer: Producer::current(),
        }
    }
}

/// Reads each log of `files` and counts it in `summary`: one whose SHA-256 is already in
/// `consumed` goes to `seen(path, sha)`; any other is added to `consumed`, relabelled and
/// handed to `each(path, sha, rows)`.
pub(crate) fn each_new_episode(
    files: &[PathBuf],
    consumed: &mut BTreeSet<String>,
    config: &RelabelConfig,
    summary: &mut RelabelSummary,
    progress: &mut dyn FnMut(usize, usize),
    seen: &mut dyn FnMut(&Path, &str) -> Result<()>,
    each: &mut dyn FnMut(&Path, &str, Extracted),
) -> Result<()> {
    for (i, path) in files.iter().enumerate() {
        let bytes = std::fs::read(path).map_err(|e| Error::Log {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let sha = sha256_hex(&bytes);
        if !consumed.insert(sha.clone()) {
            seen(path, &sha)?;
            summary.already_consumed += 1;
            progress(i + 1, files.len());
            continue;
        }
        let episode = read_episode(path)?;
        let extracted = extract(path, &sha, &episode, config)?;
        summary.relabelled += 1;
        summary.input_bytes += bytes.len() as u64;
        for (rule, n) in &extracted.counts {
            *summary.rows.entry(rule.clone()).or_insert(0) += n;
        }
        each(path, &sha, extracted);
        progress(i + 1, files.len());
    }
    Ok(())
}

/// Writes rows as dataset files of at most [`ROWS_PER_FILE`], each naming the episodes its
/// rows came from.
fn write_chunks<S: unbolt_datasets::DatasetSample + Clone>(
    writer: &mut DatasetWriter,
    rows: &[(S, String)],
) -> Result<()> {
    for chunk in rows.chunks(ROWS_PER_FILE) {
        let samples: Vec<S> = chunk.iter().map(|(s, _)| s.clone()).collect();
        let runs: BTreeSet<String> = chunk.iter().map(|(_, sha)| sha.clone()).collect();
        let runs: Vec<String> = runs.into_iter().collect();
        writer.write_file(&samples, "relabel", &runs, None)?;
    }
    Ok(())
}

/// The provenance rows as a zstd-compressed Parquet file.
fn provenance_parquet(path: &Path, rows: &[Provenance]) -> Result<Vec<u8>> {
    let text = |f: &dyn Fn(&Provenance) -> String| -> ArrayRef {
        Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let schema = Arc::new(Schema::new(vec![
        Field::new("sample_id", DataType::Utf8, false),
        Field::new("kind", DataType::Utf8, false),
        Field::new("rule", DataType::Utf8, false),
        Field::new("run", DataType::Utf8, false),
        Field::new("episode_file", DataType::Utf8, false),
        Field::new("episode_sha256", DataType::Utf8, false),
        Field::new("sequence", DataType::UInt32, false),
        Field::new("log_time_ns", DataType::UInt64, false),
        Field::new("model_family", DataType::Utf8, false),
        Field::new("model_version", DataType::Utf8, false),
        Field::new("model_sha256", DataType::Utf8, false),
        Field::new("original", DataType::Utf8, false),
        Field::new("verified", DataType::Utf8, false),
    ]));
    let columns: Vec<ArrayRef> = vec![
        text(&|p| p.sample_id.clone()),
        text(&|p| p.kind.to_string()),
        text(&|p| p.rule.to_string()),
        text(&|p| p.run.clone()),
        text(&|p| p.episode_file.clone()),
        text(&|p| p.episode_sha256.clone()),
        Arc::new(UInt32Array::from(
            rows.iter().map(|p| p.sequence).collect::<Vec<_>>(),
        )),
        Arc::new(UInt64Array::from(
            rows.iter().map(|p| p.log_time_ns).collect::<Vec<_>>(),
        )),
        text(&|p| p.model_family.clone()),
        text(&|p| p.model_version.clone()),
        text(&|p| p.model_sha256.clone()),
        text(&|p| p.original.clone()),
        text(&|p| p.verified.to_string()),
    ];
    let pq = |e: parquet::errors::ParquetError| pool_error(path, e.to_string());
    let batch = RecordBatch::try_new(schema.clone(), columns)
        .map_err(|e| pool_error(path, e.to_string()))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(3).map_err(pq)?))
        .set_created_by(format!("unbolt-relabel {}", env!("CARGO_PKG_VERSION")))
        .build();
    let mut bytes = Vec::new();
    let mut w = ArrowWriter::try_new(&mut bytes, schema, Some(props)).map_err(pq)?;
    w.write(&batch).map_err(pq)?;
    w.close().map_err(pq)?;
    Ok(bytes)
}

/// The pool's dataset manifest, if it has one.
pub fn pool_manifest(pool: &Path) -> Result<Option<Manifest>> {
    if Manifest::exists(pool) {
        Ok(Some(Manifest::read(pool)?))
    } else {
        Ok(None)
    }
}
