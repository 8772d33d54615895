//! Files that must never be seen half-written: atomic writes, versioned model directories and
//! resumable training run directories.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::error::{Error, Result};

/// Writes `bytes` to `path` atomically: a temporary file in the same directory, flushed to disk,
/// then renamed over the target. Readers see the old content or the new, never a mix.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    fs::create_dir_all(dir).map_err(Error::io(dir))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "file".to_string());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(Error::io(path))
}

/// Hex SHA-256 of some bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Hex SHA-256 of a file's content.
pub fn sha256_file(path: &Path) -> Result<String> {
    let bytes = fs::read(path).map_err(Error::io(path))?;
    Ok(sha256_hex(&bytes))
}

/// The model store: `<root>/<family>/<version>/{model.safetensors, card.json, …}` plus
/// `<root>/<family>/current` naming the promoted version. Versions are `v1`, `v2`, … and are
/// never rewritten.
#[derive(Debug, Clone)]
pub struct ModelStore {
    root: PathBuf,
}

impl ModelStore {
    /// A store rooted at `root` (usually `models/`).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The store's root directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Existing versions of a family, oldest first.
    pub fn versions(&self, family: &str) -> Result<Vec<String>> {
        let dir = self.root.join(family);
        if !dir.exists() {
            return Ok(Vec::new());
        }
        let mut numbered: Vec<(u64, String)> = fs::read_dir(&dir)
            .map_err(Error::io(&dir))?
            .filter_map(|e| e.ok())
            .filter(|e| e.path().is_dir())
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                let n = name.strip_prefix('v')?.parse::<u64>().ok()?;
                Some((n, name))
            })
            .collect();
        numbered.sort();
        Ok(numbered.into_iter().map(|(_, name)| name).collect())
    }

    /// Starts a new version of `family`. Files go into [`NewModelVersion::dir`]; nothing is
    /// visible under the version's name until [`NewModelVersion::commit`].
    pub fn begin(&self, family: &str) -> Result<NewModelVersion> {
        let next = self
            .versions(family)?
            .last()
            .and_then(|v| v.strip_prefix('v')?.parse::<u64>().ok())
            .map_or(1, |n| n + 1);
        let version = format!("v{next}");
        let family_dir = self.root.join(family);
        let staging = family_dir.join(format!(".{version}.{}.staging", std::process::id()));
        if staging.exists() {
            fs::remove_dir_all(&staging).map_err(Error::io(&staging))?;
        }
        fs::create_dir_all(&staging).map_err(Error::io(&staging))?;
        Ok(NewModelVersion {
            final_dir: family_dir.join(&version),
            staging,
            version,
        })
    }

    /// Directory of an existing version.
    pub fn version_dir(&self, family: &str, version: &str) -> PathBuf {
        self.root.join(family).join(version)
    }

    /// Marks `version` as the promoted one (atomically rewrites `<family>/current`).
    pub fn promote(&self, family: &str, version: &str) -> Result<()> {
        let dir = self.version_dir(family, version);
        if !dir.is_dir() {
            return Err(Error::Corrupt {
                path: dir,
                reason: "no such model version".to_string(),
            });
        }
        write_atomic(
            &self.root.join(family).join("current"),
            format!("{version}\n").as_bytes(),
        )
    }

    /// The promoted version of a family, if any.
    pub fn current(&self, family: &str) -> Result<Option<String>> {
        let path = self.root.join(family).join("current");
        match fs::read_to_string(&path) {
            Ok(s) => Ok(Some(s.trim().to_string())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(Error::Io { path, source: e }),
        }
    }
}

/// A model version being written.
#[derive(Debug)]
pub struct NewModelVersion {
    staging: PathBuf,
    final_dir: PathBuf,
    version: String,
}

impl NewModelVersion {
    /// Where to write the version's files.
    pub fn dir(&self) -> &Path {
        &self.staging
    }

    /// The version name it will get (`v3`).
    pub fn version(&self) -> &str {
        &self.version
    }

    /// Publishes the version under its name and returns its directory.
    pub fn commit(self) -> Result<PathBuf> {
        if self.final_dir.exists() {
            return Err(Error::Finished {
                path: self.final_dir,
            });
        }
        fs::rename(&self.staging, &self.final_dir).map_err(Error::io(&self.final_dir))?;
        Ok(self.final_dir)
    }
}

/// A training run directory: the resolved config (written before the first step), a metrics
/// CSV appended once per epoch, checkpoints, and `summary.json` once finished. A run started
/// again with the same config resumes; with another config it is refused; a finished run is
/// never modified.
#[derive(Debug, Clone)]
pub struct RunDir {
    path: PathBuf,
}

/// What [`RunDir::open`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunState {
    /// A new run.
    Fresh,
    /// An interrupted run of the same config.
    Resumable,
    /// A run that already finished.
    Finished,
}

const CONFIG_FILE: &str = "config.toml";
const METRICS_FILE: &str = "metrics.csv";
const SUMMARY_FILE: &str = "summary.json";

impl RunDir {
    /// Opens (creating if needed) the run directory for `resolved_config` (its TOML text).
    pub fn open(path: impl Into<PathBuf>, resolved_config: &str) -> Result<(RunDir, RunState)> {
        let path = path.into();
        let config_path = path.join(CONFIG_FILE);
        let run = RunDir { path };
        match fs::read_to_string(&config_path) {
            Ok(existing) if existing == resolved_config => {
                let state = if run.path.join(SUMMARY_FILE).exists() {
                    RunState::Finished
                } else {
                    RunState::Resumable
                };
                Ok((run, state))
            }
            Ok(_) => Err(Error::ConfigMismatch { path: run.path }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                fs::create_dir_all(run.path.join("checkpoints")).map_err(Error::io(&run.path))?;
                write_atomic(&config_path, resolved_config.as_bytes())?;
                Ok((run, RunState::Fresh))
            }
            Err(e) => Err(Error::Io {
                path: config_path,
                source: e,
            }),
        }
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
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
            reason: e.to_string(),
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
    fn model_versions_count_up_and_stay_hidden_until_committed() {
        let tmp = tempfile::tempdir().unwrap();
        let store = ModelStore::new(tmp.path());
        let v1 = store.begin("kinn-sau").unwrap();
        write_atomic(&v1.dir().join("card.json"), b"{}").unwrap();
        assert!(store.versions("kinn-sau").unwrap().is_empty());
        let dir = v1.commit().unwrap();
        assert!(dir.join("card.json").exists());
        let v2 = store.begin("kinn-sau").unwrap();
        assert_eq!(v2.version(), "v2");
        v2.commit().unwrap();
        assert_eq!(store.versions("kinn-sau").unwrap(), ["v1", "v2"]);
        store.promote("kinn-sau", "v1").unwrap();
        assert_eq!(store.current("kinn-sau").unwrap().as_deref(), Some("v1"));
        assert!(store.promote("kinn-sau", "v9").is_err());
    }

    #[test]
    fn run_dirs_resume_refuse_other_configs_and_freeze_when_finished() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("run");
        let (run, state) = RunDir::open(&path, "seed = 1\n").unwrap();
        assert_eq!(state, RunState::Fresh);
        run.write_metrics("epoch,loss", &["0,1.5".to_string()])
            .unwrap();
        write_atomic(&run.checkpoint_path(0, "bin"), b"x").unwrap();
        write_atomic(&run.checkpoint_path(3, "bin"), b"y").unwrap();

        let (run, state) = RunDir::open(&path, "seed = 1\n").unwrap();
        assert_eq!(state, RunState::Resumable);
        assert_eq!(run.latest_checkpoint("bin").unwrap().unwrap().0, 3);
        assert_eq!(run.metrics_rows().unwrap(), ["0,1.5"]);
        assert!(matches!(
            RunDir::open(&path, "seed = 2\n"),
            Err(Error::ConfigMismatch { .. })
        ));
        run.finish(&serde_json::json!({"loss": 0.1})).unwrap();
        let (run, state) = RunDir::open(&path, "seed = 1\n").unwrap();
        assert_eq!(state, RunState::Finished);
        assert!(matches!(
            run.write_metrics("epoch,loss", &[]),
            Err(Error::Finished { .. })
        ));
    }

    #[test]
    fn atomic_write_replaces_whole_files() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("a/b.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        let leftovers = fs::read_dir(p.parent().unwrap()).unwrap().count();
        assert_eq!(leftovers, 1);
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
