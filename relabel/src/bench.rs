//! The relabeller's throughput: the whole read-decode-write of a set of logs into a fresh
//! pool, timed end to end and repeated.
//!
//! Before the clock runs every log is read once and hashed (its SHA-256 names it in the
//! report, so a comparison can check that it ran on the same files); that read also puts the
//! files in the page cache, so every repeat reads them from memory. Each repeat is one
//! [`relabel`] call into a pool directory that does not exist yet — listing the logs, reading
//! and checking each (summary, chunk CRCs, schemas, sequence numbers, JSON of every message),
//! the rules, the base64 and PNG decoding of the frames, the PNG encoding and Parquet writing
//! of the rows, the provenance, the manifest and `pool.json`, every file written atomically —
//! and the pool is removed after it, outside the clock.

use std::path::{Path, PathBuf};
use std::time::Instant;

use unbolt_store::sha256_hex;

use crate::error::{Error, Result};
use crate::extract::RelabelConfig;
use crate::pool::{RelabelSummary, log_files, relabel};

/// One input log of a throughput run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BenchLog {
    /// Its path under the logs directory, `/`-separated (the file name when one file was given).
    pub path: String,
    /// Its size.
    pub bytes: u64,
    /// Its SHA-256.
    pub sha256: String,
}

/// What [`measure_throughput`] measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Throughput {
    /// The logs, in the order they were relabelled.
    pub logs: Vec<BenchLog>,
    /// Their total size.
    pub input_bytes: u64,
    /// What the first repeat did (every repeat added the same rows).
    pub summary: RelabelSummary,
    /// Wall time of each repeat, seconds.
    pub samples_s: Vec<f64>,
}

/// Relabels `logs` into a fresh pool under `scratch` (created if missing) `repeats` times,
/// timing each; `progress(done, repeats)` is called after each.
pub fn measure_throughput(
    logs: &Path,
    scratch: &Path,
    config: &RelabelConfig,
    repeats: usize,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Throughput> {
    if repeats == 0 {
        return Err(Error::InvalidSetting {
            key: "repeats".into(),
            reason: "at least one repeat is needed".into(),
        });
    }
    config.validate()?;
    let files = log_files(logs)?;
    if files.is_empty() {
        return Err(Error::Log {
            path: logs.to_path_buf(),
            reason: "no .mcap episode logs found".into(),
        });
    }
    let mut listed = Vec::with_capacity(files.len());
    for path in &files {
        let bytes = std::fs::read(path).map_err(|e| Error::Log {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        listed.push(BenchLog {
            path: relative(logs, path),
            bytes: bytes.len() as u64,
            sha256: sha256_hex(&bytes),
        });
    }
    std::fs::create_dir_all(scratch).map_err(|e| Error::Pool {
        path: scratch.to_path_buf(),
        reason: e.to_string(),
    })?;
    let mut first: Option<RelabelSummary> = None;
    let mut samples_s = Vec::with_capacity(repeats);
    for k in 0..repeats {
        let pool = fresh_pool(scratch, k)?;
        let started = Instant::now();
        let summary = relabel(logs, &pool, config, &mut |_, _| {})?;
        samples_s.push(started.elapsed().as_secs_f64());
        let _ = std::fs::remove_dir_all(&pool);
        match &first {
            None => first = Some(summary),
            Some(f) if f.rows != summary.rows || f.relabelled != summary.relabelled => {
                return Err(Error::Pool {
                    path: pool,
                    reason: format!(
                        "repeat {} relabelled {} episodes into rows {:?}, the first {} into {:?}: \
                         the logs changed while they were measured",
                        k + 1,
                        summary.relabelled,
                        summary.rows,
                        f.relabelled,
                        f.rows
                    ),
                });
            }
            Some(_) => {}
        }
        progress(k + 1, repeats);
    }
    let summary = first.ok_or_else(|| Error::InvalidSetting {
        key: "repeats".into(),
        reason: "no repeat ran".into(),
    })?;
    Ok(Throughput {
        input_bytes: listed.iter().map(|l| l.bytes).sum(),
        logs: listed,
        summary,
        samples_s,
    })
}

/// A pool directory under `scratch` that does not exist yet.
fn fresh_pool(scratch: &Path, repeat: usize) -> Result<PathBuf> {
    let pool = scratch.join(format!("pool-{repeat}"));
    if pool.exists() {
        std::fs::remove_dir_all(&pool).map_err(|e| Error::Pool {
            path: pool.clone(),
            reason: format!("removing what an earlier run left: {e}"),
        })?;
    }
    Ok(pool)
}

fn relative(root: &Path, path: &Path) -> String {
    let rel = path
        .strip_prefix(root)
        .ok()
        .filter(|r| !r.as_os_str().is_empty())
        .unwrap_or_else(|| Path::new(path.file_name().unwrap_or(path.as_os_str())));
    rel.components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_paths_are_relative_to_the_logs_directory() {
        let root = Path::new("/runs");
        assert_eq!(
            relative(root, Path::new("/runs/a/episode-0000.mcap")),
            "a/episode-0000.mcap"
        );
        // One file given as --logs: its name.
        let file = Path::new("/runs/a/episode-0000.mcap");
        assert_eq!(relative(file, file), "episode-0000.mcap");
    }

    #[test]
    fn no_repeats_and_no_logs_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = RelabelConfig::default();
        let err = measure_throughput(dir.path(), dir.path(), &cfg, 0, &mut |_, _| {});
        assert!(matches!(err, Err(Error::InvalidSetting { .. })), "{err:?}");
        let err = measure_throughput(dir.path(), &dir.path().join("s"), &cfg, 1, &mut |_, _| {});
        assert!(
            matches!(&err, Err(Error::Log { reason, .. }) if reason.contains("no .mcap")),
            "{err:?}"
        );
    }
}
