//! Resumable training run directories.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::atomic::{remove_temporaries, write_atomic};
use crate::error::{Error, Result};
use crate::lock::FileLock;
use crate::position::printable;
use crate::producer::Producer;

/// A training run directory: the resolved config and the producer (written before the first
/// step), a metrics CSV rewritten once per epoch, checkpoints, and `summary.json` once
/// finished. Opened again with the same config by the same code it resumes; another config or
/// another producer is refused; a finished run is never modified. While open, the run holds an
/// advisory lock, so two processes cannot train the same run at once.
#[derive(Debug, Clone)]
pub struct RunDir {
    path: PathBuf,
    _lock: Arc<FileLock>,
}

/// What [`RunDir::open`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunState {
    /// A new run.
    Fresh,
    /// An interrupted run of the same config and code.
    Resumable,
    /// A run of the same config and code that already finished.
    Finished,
}

const CONFIG_FILE: &str = "config.toml";
const PRODUCER_FILE: &str = "producer.json";
const METRICS_FILE: &str = "metrics.csv";
const SUMMARY_FILE: &str = "summary.json";
const LOCK_FILE: &str = ".lock";

impl RunDir {
    /// Opens (creating if needed) the run directory for `resolved_config` (its TOML text),
    /// made by [`Producer::current`].
    pub fn open(path: impl Into<PathBuf>, resolved_config: &str) -> Result<(RunDir, RunState)> {
        let path = path.into();
        fs::create_dir_all(&path).map_err(Error::io(&path))?;
        let lock = FileLock::try_acquire(path.join(LOCK_FILE), "training run")?;
        // Temporaries of a killed run (a checkpoint half-written); the lock says it is dead.
        remove_temporaries(&path)?;
        let run = RunDir {
            path,
            _lock: Arc::new(lock),
        };
        let config_path = run.path.join(CONFIG_FILE);
        let producer = Producer::current();
        match fs::read_to_string(&config_path) {
            Ok(existing) if existing == resolved_config => {
                let recorded = run.producer()?;
                if recorded.as_ref() != Some(&producer) {
                    return Err(Error::ProducerMismatch {
                        path: run.path.clone(),
                        recorded: recorded.map_or_else(
                            || "code that recorded no producer".to_string(),
                            |p| p.id(),
                        ),
                        current: producer.id(),
                    });
                }
                let state = if run.path.join(SUMMARY_FILE).exists() {
                    RunState::Finished
                } else {
                    RunState::Resumable
                };
                Ok((run, state))
            }
            Ok(_) => Err(Error::ConfigMismatch { path: run.path }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                let checkpoints = run.path.join("checkpoints");
                fs::create_dir_all(&checkpoints).map_err(Error::io(&checkpoints))?;
                let producer_json =
                    serde_json::to_string_pretty(&producer).map_err(|e| Error::Corrupt {
                        path: run.path.join(PRODUCER_FILE),
                        reason: e.to_string(),
                    })?;
                write_atomic(&run.path.join(PRODUCER_FILE), producer_json.as_bytes())?;
                // The config last: its presence marks the run as started.
                write_atomic(&config_path, resolved_config.as_bytes())?;
                Ok((run, RunState::Fresh))
            }
            Err(e) => Err(Error::Io {
                path: config_path,
                source: e,
            }),
        }
    }

    /// A short tag naming the run of `resolved_config` by the running code: 10 hex digits of
    /// SHA-256 over the config text and [`Producer::current`]'s identity, so that default run
    /// directories (`runs/<name>-<tag>`) of other code never collide with this code's.
    pub fn tag(resolved_config: &str) -> String {
        let text = format!("{resolved_config}\n{}", Producer::current().id());
        crate::atomic::sha256_hex(text.as_bytes())[..10].to_string()
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The producer recorded when the run started (`None` for runs that recorded none).
    pub fn producer(&self) -> Result<Option<Producer>> {
        let path = self.path.join(PRODUCER_FILE);
        match fs::read_to_string(&path) {
            Ok(text) => serde_json::from_str(&text)
                .map(Some)
                .map_err(|e| Error::Corrupt {
                    path,
                    reason: printable(&e.to_string()),
                }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(Error::Io { path, source: e }),
        }
    }

    /// Path of the checkpoint for `epoch` (`checkpoints/epoch-0007.<ext>`).
    pub fn checkpoint_path(&self, epoch: usize, ext: &str) -> PathBuf {
        self.path
            .join("checkpoints")
            .join(format!("epoch-{epoch:04}.{ext}"))
    }

    /// The newest checkpoint with extension `ext` and its epoch, if any.
    pub fn latest_checkpoint(&self, ext: &str) -> Result<Option<(usize, PathBuf)>> {
        let dir = self.path.join("checkpoints");
        if !dir.exists() {
            return Ok(None);
        }
        let suffix = format!(".{ext}");
        let mut best: Option<(usize, PathBuf)> = None;
        for entry in fs::read_dir(&dir).map_err(Error::io(&dir))?.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(epoch) = name
                .strip_prefix("epoch-")
                .and_then(|s| s.strip_suffix(suffix.as_str()))
                .and_then(|s| s.parse::<usize>().ok())
            else {
                continue;
            };
            if best.as_ref().is_none_or(|(e, _)| epoch > *e) {
                best = Some((epoch, entry.path()));
            }
        }
        Ok(best)
    }

    /// Metrics rows already written (header excluded), to resume after the last one.
    pub fn metrics_rows(&self) -> Result<Vec<String>> {
        let path = self.path.join(METRICS_FILE);
        match fs::read_to_string(&path) {
            Ok(s) => Ok(s.lines().skip(1).map(str::to_string).collect()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
            Err(e) => Err(Error::Io { path, source: e }),
        }
    }

    /// Rewrites the metrics CSV with `header` and `rows` (atomically; call once per epoch
    /// with every row so far, so an interrupted run keeps only whole epochs).
    pub fn write_metrics(&self, header: &str, rows: &[String]) -> Result<()> {
        self.ensure_open()?;
        let mut text = String::with_capacity(header.len() + rows.len() * 64);
        text.push_str(header);
        text.push('\n');
        for row in rows {
            text.push_str(row);
            text.push('\n');
        }
        write_atomic(&self.path.join(METRICS_FILE), text.as_bytes())
    }

    /// Writes `summary.json`; the run is finished from then on.
    pub fn finish(&self, summary: &serde_json::Value) -> Result<()> {
        self.ensure_open()?;
        let text = serde_json::to_string_pretty(summary).map_err(|e| Error::Corrupt {
            path: self.path.join(SUMMARY_FILE),
            reason: e.to_string(),
        })?;
        write_atomic(&self.path.join(SUMMARY_FILE), text.as_bytes())
    }

    /// Reads `summary.json` of a finished run.
    pub fn summary(&self) -> Result<serde_json::Value> {
        let path = self.path.join(SUMMARY_FILE);
        let text = fs::read_to_string(&path).map_err(Error::io(&path))?;
        serde_json::from_str(&text).map_err(|e| Error::Corrupt {
            path,
            reason: printable(&e.to_string()),
        })
    }

    fn ensure_open(&self) -> Result<()> {
        if self.path.join(SUMMARY_FILE).exists() {
            Err(Error::Finished {
                path: self.path.clone(),
            })
        } else {
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_dirs_resume_refuse_other_configs_and_freeze_when_finished() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("run");
        let (run, state) = RunDir::open(&path, "seed = 1\n").unwrap();
        assert_eq!(state, RunState::Fresh);
        assert_eq!(run.producer().unwrap(), Some(Producer::current()));
        run.write_metrics("epoch,loss", &["0,1.5".to_string()])
            .unwrap();
        write_atomic(&run.checkpoint_path(0, "bin"), b"x").unwrap();
        write_atomic(&run.checkpoint_path(3, "bin"), b"y").unwrap();
        // Held open: a second opener is refused.
        assert!(matches!(
            RunDir::open(&path, "seed = 1\n"),
            Err(Error::Locked { .. })
        ));
        drop(run);

        let (run, state) = RunDir::open(&path, "seed = 1\n").unwrap();
        assert_eq!(state, RunState::Resumable);
        assert_eq!(run.latest_checkpoint("bin").unwrap().unwrap().0, 3);
        assert_eq!(run.metrics_rows().unwrap(), ["0,1.5"]);
        run.finish(&serde_json::json!({"loss": 0.1})).unwrap();
        drop(run);
        assert!(matches!(
            RunDir::open(&path, "seed = 2\n"),
            Err(Error::ConfigMismatch { .. })
        ));
        let (run, state) = RunDir::open(&path, "seed = 1\n").unwrap();
        assert_eq!(state, RunState::Finished);
        assert!(matches!(
            run.write_metrics("epoch,loss", &[]),
            Err(Error::Finished { .. })
        ));
    }

    /// Found by the crash tests: a run killed while writing a checkpoint left its temporary
    /// file, and the finished run kept it.
    #[test]
    fn temporaries_of_a_killed_run_are_removed_when_it_is_opened_again() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("run");
        let (run, _) = RunDir::open(&path, "seed = 1\n").unwrap();
        let half = path.join("checkpoints/.epoch-0000.optim.bpk.999999.3.tmp");
        fs::write(&half, b"half").unwrap();
        fs::write(path.join("checkpoints/epoch-0000.model.bpk"), b"whole").unwrap();
        drop(run);
        let (_run, state) = RunDir::open(&path, "seed = 1\n").unwrap();
        assert_eq!(state, RunState::Resumable);
        assert!(!half.exists());
        assert!(path.join("checkpoints/epoch-0000.model.bpk").exists());
    }

    #[test]
    fn runs_of_other_code_are_neither_resumed_nor_reused() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("run");
        let (run, _) = RunDir::open(&path, "seed = 1\n").unwrap();
        drop(run);
        let other = Producer {
            commit: Some("0123456789ab".into()),
            ..Producer::current()
        };
        fs::write(
            path.join(PRODUCER_FILE),
            serde_json::to_string(&other).unwrap(),
        )
        .unwrap();
        match RunDir::open(&path, "seed = 1\n") {
            Err(Error::ProducerMismatch { recorded, .. }) => {
                assert!(recorded.contains("0123456789ab"), "{recorded}")
            }
            other => panic!("expected ProducerMismatch, got {other:?}"),
        }
        // A damaged key (an escaped line break) is quoted by serde on one line.
        let text =
            serde_json::to_string(&other)
                .unwrap()
                .replacen("\"commit\"", "\"com\\nmit\"", 1);
        fs::write(path.join(PRODUCER_FILE), text).unwrap();
        let err = RunDir::open(&path, "seed = 1\n").unwrap_err().to_string();
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.contains("producer.json") && err.contains("com\\nmit"),
            "{err}"
        );
    }
}
