//! The model store: `<root>/<family>/<version>/{model.safetensors, card.json, …}`, the
//! `current` alias naming the promoted version, and the promotion log.

use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::atomic::{is_temporary, sync_dir, write_atomic};
use crate::error::{Error, Result};
use crate::lock::FileLock;
use crate::position::printable;
use crate::producer::Producer;
use crate::time::utc_timestamp;

/// The promotion log of a family, one JSON record per line, oldest first.
pub const PROMOTION_LOG: &str = "promotions.jsonl";
const CURRENT_FILE: &str = "current";
const LOCK_FILE: &str = ".lock";

/// Versioned model directories. Versions are `v1`, `v2`, … and are never rewritten; a new
/// version is staged under a hidden name and appears under its own name only when complete.
/// `<family>/current` names the promoted version; every change of it (and every candidate the
/// gate turned down) is a line of `<family>/promotions.jsonl`.
#[derive(Debug, Clone)]
pub struct ModelStore {
    root: PathBuf,
}

/// One line of the promotion log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PromotionRecord {
    /// When (UTC, RFC 3339).
    pub time: String,
    /// `promoted`, `rejected` or `rollback`.
    pub decision: String,
    /// The version the record is about: the new current one (promoted, rollback) or the
    /// candidate that was turned down (rejected).
    pub version: String,
    /// The current version before the record (`None` when there was none).
    pub previous: Option<String>,
    /// Why.
    pub reason: String,
    /// What the decision rested on (the gate's metrics of candidate and current), as given.
    pub metrics: serde_json::Value,
    /// The code that took the decision.
    pub producer: Producer,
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

    fn family_dir(&self, family: &str) -> PathBuf {
        self.root.join(family)
    }

    fn lock(&self, family: &str, purpose: &str) -> Result<FileLock> {
        FileLock::acquire(self.family_dir(family).join(LOCK_FILE), purpose)
    }

    /// Existing versions of a family, oldest first.
    pub fn versions(&self, family: &str) -> Result<Vec<String>> {
        let dir = self.family_dir(family);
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
    /// visible under the version's name until [`NewModelVersion::commit`]. The family stays
    /// locked until then, so concurrent publishers get distinct versions; staging directories
    /// and temporary files left by killed publishers are removed.
    pub fn begin(&self, family: &str) -> Result<NewModelVersion> {
        let lock = self.lock(family, "publishing a model version")?;
        let family_dir = self.family_dir(family);
        for entry in fs::read_dir(&family_dir)
            .map_err(Error::io(&family_dir))?
            .flatten()
        {
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') && name.ends_with(".staging") {
                let stale = entry.path();
                fs::remove_dir_all(&stale).map_err(Error::io(&stale))?;
            } else if is_temporary(&name) {
                // `current` or the promotion log half-written by a killed publisher.
                let stale = entry.path();
                fs::remove_file(&stale).map_err(Error::io(&stale))?;
            }
        }
        let next = self
            .versions(family)?
            .last()
            .and_then(|v| v.strip_prefix('v')?.parse::<u64>().ok())
            .map_or(1, |n| n + 1);
        let version = format!("v{next}");
        let staging = family_dir.join(format!(".{version}.{}.staging", std::process::id()));
        fs::create_dir_all(&staging).map_err(Error::io(&staging))?;
        Ok(NewModelVersion {
            final_dir: family_dir.join(&version),
            family_dir,
            staging,
            version,
            _lock: lock,
        })
    }

    /// Directory of a version (which may not exist).
    pub fn version_dir(&self, family: &str, version: &str) -> PathBuf {
        self.family_dir(family).join(version)
    }

    fn existing_version_dir(&self, family: &str, version: &str) -> Result<PathBuf> {
        let dir = self.version_dir(family, version);
        if dir.is_dir() {
            Ok(dir)
        } else {
            Err(Error::NoSuchVersion {
                family: family.to_string(),
                version: version.to_string(),
                path: dir,
            })
        }
    }

    /// The promoted version of a family, if any.
    pub fn current(&self, family: &str) -> Result<Option<String>> {
        let path = self.family_dir(family).join(CURRENT_FILE);
        match fs::read_to_string(&path) {
            Ok(s) => Ok(Some(s.trim().to_string())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(Error::Io { path, source: e }),
        }
    }

    /// Makes `version` the current one (the alias moves atomically) and logs why.
    pub fn promote(
        &self,
        family: &str,
        version: &str,
        reason: &str,
        metrics: serde_json::Value,
    ) -> Result<()> {
        self.existing_version_dir(family, version)?;
        let _lock = self.lock(family, "promoting a model version")?;
        let previous = self.current(family)?;
        self.set_current(family, version)?;
        self.append(family, "promoted", version, previous, reason, metrics)
    }

    /// Logs a candidate the gate turned down; the current version stays.
    pub fn reject(
        &self,
        family: &str,
        candidate: &str,
        reason: &str,
        metrics: serde_json::Value,
    ) -> Result<()> {
        self.existing_version_dir(family, candidate)?;
        let _lock = self.lock(family, "logging a rejected candidate")?;
        let previous = self.current(family)?;
        self.append(family, "rejected", candidate, previous, reason, metrics)
    }

    /// Undoes the latest promotion that is not undone yet: the current alias goes back to the
    /// version that was current before it. Returns the version now current.
    pub fn rollback(&self, family: &str) -> Result<String> {
        let _lock = self.lock(family, "rolling back a model family")?;
        let log = self.promotion_log(family)?;
        let mut undo: Vec<Option<String>> = Vec::new();
        for record in &log {
            match record.decision.as_str() {
                "promoted" => undo.push(record.previous.clone()),
                "rollback" => {
                    undo.pop();
                }
                _ => {}
            }
        }
        let Some(Some(target)) = undo.pop() else {
            return Err(Error::NothingToRollBack {
                family: family.to_string(),
                path: self.family_dir(family).join(PROMOTION_LOG),
            });
        };
        self.existing_version_dir(family, &target)?;
        let previous = self.current(family)?;
        self.set_current(family, &target)?;
        self.append(
            family,
            "rollback",
            &target,
            previous,
            "rolled back on request",
            serde_json::Value::Null,
        )?;
        Ok(target)
    }

    /// The promotion log of a family, oldest first (empty when there is none).
    pub fn promotion_log(&self, family: &str) -> Result<Vec<PromotionRecord>> {
        let path = self.family_dir(family).join(PROMOTION_LOG);
        let text = match fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(Error::Io { path, source: e }),
        };
        text.lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, line)| {
                serde_json::from_str(line).map_err(|e| Error::Corrupt {
                    path: path.clone(),
                    reason: format!("line {}: {}", i + 1, printable(&e.to_string())),
                })
            })
            .collect()
    }

    fn set_current(&self, family: &str, version: &str) -> Result<()> {
        write_atomic(
            &self.family_dir(family).join(CURRENT_FILE),
            format!("{version}\n").as_bytes(),
        )
    }

    fn append(
        &self,
        family: &str,
        decision: &str,
        version: &str,
        previous: Option<String>,
        reason: &str,
        metrics: serde_json::Value,
    ) -> Result<()> {
        let path = self.family_dir(family).join(PROMOTION_LOG);
        let record = PromotionRecord {
            time: utc_timestamp(std::time::SystemTime::now()),
            decision: decision.to_string(),
            version: version.to_string(),
            previous,
            reason: reason.to_string(),
            metrics,
            producer: Producer::current(),
        };
        let line = serde_json::to_string(&record).map_err(|e| Error::Corrupt {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let mut text = match fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(Error::Io { path, source: e }),
        };
        if !text.is_empty() && !text.ends_with('\n') {
            text.push('\n');
        }
        text.push_str(&line);
        text.push('\n');
        write_atomic(&path, text.as_bytes())
    }
}

/// A model version being written; the family stays locked until it is committed or dropped.
#[derive(Debug)]
pub struct NewModelVersion {
    staging: PathBuf,
    final_dir: PathBuf,
    family_dir: PathBuf,
    version: String,
    _lock: FileLock,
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

    /// The directory it will have once committed.
    pub fn final_dir(&self) -> &Path {
        &self.final_dir
    }

    /// Publishes the version under its name and returns its directory.
    pub fn commit(self) -> Result<PathBuf> {
        if self.final_dir.exists() {
            return Err(Error::Finished {
                path: self.final_dir.clone(),
            });
        }
        sync_dir(&self.staging)?;
        fs::rename(&self.staging, &self.final_dir).map_err(Error::io(&self.final_dir))?;
        sync_dir(&self.family_dir)?;
        Ok(self.final_dir.clone())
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
    }

    #[test]
    fn staging_left_by_a_killed_publisher_is_cleared() {
        let tmp = tempfile::tempdir().unwrap();
        let store = ModelStore::new(tmp.path());
        let stale = tmp.path().join("vision/.v1.999999.staging");
        fs::create_dir_all(&stale).unwrap();
        fs::write(stale.join("model.safetensors"), b"half").unwrap();
        let half_current = tmp.path().join("vision/.current.999999.0.tmp");
        fs::write(&half_current, b"v").unwrap();
        let v = store.begin("vision").unwrap();
        assert_eq!(v.version(), "v1");
        assert!(!stale.exists());
        assert!(!half_current.exists());
        v.commit().unwrap();
        assert_eq!(store.versions("vision").unwrap(), ["v1"]);
    }

    #[test]
    fn promotions_are_logged_and_roll_back_in_order() {
        let tmp = tempfile::tempdir().unwrap();
        let store = ModelStore::new(tmp.path());
        for _ in 0..3 {
            store.begin("force").unwrap().commit().unwrap();
        }
        assert!(
            store
                .promote("force", "v9", "x", serde_json::Value::Null)
                .is_err()
        );
        store
            .promote("force", "v1", "first model", serde_json::Value::Null)
            .unwrap();
        store
            .promote("force", "v2", "better", serde_json::json!({"rmse": 1.0}))
            .unwrap();
        store
            .reject("force", "v3", "worse on line", serde_json::Value::Null)
            .unwrap();
        assert_eq!(store.current("force").unwrap().as_deref(), Some("v2"));
        let log = store.promotion_log("force").unwrap();
        let decisions: Vec<_> = log.iter().map(|r| r.decision.as_str()).collect();
        assert_eq!(decisions, ["promoted", "promoted", "rejected"]);
        assert_eq!(log[1].previous.as_deref(), Some("v1"));

        assert_eq!(store.rollback("force").unwrap(), "v1");
        assert_eq!(store.current("force").unwrap().as_deref(), Some("v1"));
        // The first promotion had nothing before it.
        assert!(matches!(
            store.rollback("force"),
            Err(Error::NothingToRollBack { .. })
        ));
    }

    #[test]
    fn a_corrupt_log_line_is_named() {
        let tmp = tempfile::tempdir().unwrap();
        let store = ModelStore::new(tmp.path());
        store.begin("kinn").unwrap().commit().unwrap();
        store
            .promote("kinn", "v1", "first", serde_json::Value::Null)
            .unwrap();
        let path = tmp.path().join("kinn").join(PROMOTION_LOG);
        let mut text = fs::read_to_string(&path).unwrap();
        text.push_str("{not json\n");
        fs::write(&path, text).unwrap();
        let err = store.promotion_log("kinn").unwrap_err().to_string();
        assert!(
            err.contains("promotions.jsonl") && err.contains("line 2"),
            "{err}"
        );
        // The first line with a key damaged into an escaped line break and a bell: serde
        // quotes the key, and the error still takes one line.
        let first = fs::read_to_string(&path)
            .unwrap()
            .lines()
            .next()
            .unwrap()
            .to_string();
        let damaged = first.replacen("\"decision\"", "\"deci\\nsion\\u0007\"", 1);
        assert_ne!(damaged, first);
        fs::write(&path, format!("{damaged}\n")).unwrap();
        let err = store.promotion_log("kinn").unwrap_err().to_string();
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.contains("line 1") && err.contains("unknown field `deci\\nsion\\u{7}`"),
            "{err}"
        );
    }
}
