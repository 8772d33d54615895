//! The nightly job: episodes on the line with the current models → backward-correction
//! relabelling into the pool → retraining of each network whose pool grew past its threshold →
//! the promotion gate. One resumable directory per night:
//!
//! ```text
//! <runs>/
//!   .lock                      held while a night runs: two jobs never overlap
//!   marks.json                 pool rows of each network at its last retrain
//!   <night>/
//!     config.toml              the resolved config (a rerun with another is refused)
//!     producer.json            the build that started it (another build is refused)
//!     episodes/                the night's MCAP logs (`unbolt run --scenario line`)
//!     retrain-<network>/       the retraining run (`unbolt retrain`)
//!     steps/<step>.json        written when a step finished: a rerun skips it
//!     summary.json             the night's summary
//! ```
//!
//! Killed at any point and started again, a night skips its finished steps, the episode runner
//! completes its episodes, the relabeller adds only the rows still missing, a retraining run
//! resumes from its last checkpoint (a finished one is not trained again) and the gate does not
//! decide a candidate twice; a model version is published by one rename, never partly.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use unbolt_datasets::SampleKind;
use unbolt_predicates::{Force, RetrainConfig, RetrainRequest, Vision};
use unbolt_relabel::{RelabelConfig, pool_manifest, relabel, relabel_to_table};
use unbolt_runtime::episode::{LineRun, run_line};
use unbolt_store::{FileLock, Producer, seed, write_atomic};

use crate::commands::retrain::{load_config, retrain_with_bar};

/// When one network is retrained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RetrainStep {
    /// Its retraining config (`experiments/retrain/<network>.toml`).
    pub config: PathBuf,
    /// Retrain only when the pool holds at least this many more training rows of the
    /// network's kind than at its last retrain.
    pub min_new_rows: u64,
    /// The original dataset replayed beside the pool (default: the retraining config's).
    pub replay: Option<PathBuf>,
}

impl Default for RetrainStep {
    fn default() -> Self {
        Self {
            config: PathBuf::new(),
            min_new_rows: 50,
            replay: None,
        }
    }
}

/// What kind of pool the relabelled rows go into.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum PoolKind {
    /// A Parquet-directory pool (manifest, provenance Parquet, `pool.json`): one machine.
    #[default]
    Dir,
    /// A Delta Lake table (Parquet data files + `_delta_log`) that many lines append to at
    /// once; `path` may be a local path, a `file://` or an `s3://` URL.
    Delta,
}

/// The pool: `pool = "data/pool"` (a directory pool, as before) or a table
/// `[pool] kind = "delta", path = "..."`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoolConfig {
    /// Its kind.
    pub kind: PoolKind,
    /// Its directory, or the Delta table's location.
    pub path: PathBuf,
}

impl PoolConfig {
    /// Whether the pool is a Delta table.
    pub fn is_delta(&self) -> bool {
        self.kind == PoolKind::Delta
    }

    /// The location as text (object-store URLs are kept as given).
    pub fn location(&self) -> Result<&str> {
        self.path
            .to_str()
            .with_context(|| format!("{}: the pool location is not UTF-8", self.path.display()))
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PoolTable {
    #[serde(default)]
    kind: PoolKind,
    path: PathBuf,
}

impl Serialize for PoolConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self.kind {
            // The form every config had before the Delta pool: resolved configs stay equal.
            PoolKind::Dir => self.path.serialize(s),
            kind => PoolTable {
                kind,
                path: self.path.clone(),
            }
            .serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for PoolConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = PoolConfig;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(
                    "a pool directory, or a table with `kind` (\"dir\" or \"delta\") and `path`",
                )
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> std::result::Result<PoolConfig, E> {
                Ok(PoolConfig {
                    kind: PoolKind::Dir,
                    path: PathBuf::from(v),
                })
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> std::result::Result<PoolConfig, A::Error> {
                let t = PoolTable::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                Ok(PoolConfig {
                    kind: t.kind,
                    path: t.path,
                })
            }
        }
        d.deserialize_any(Visitor)
    }
}

/// `experiments/nightly.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NightlyConfig {
    /// Directory of the nights (`<runs>/<night>`).
    pub runs: PathBuf,
    /// The model store: the `vision` and `force` families whose current versions drive the
    /// cell and are retrained.
    pub models: PathBuf,
    /// The pool the episodes are relabelled into: a directory (`pool = "data/pool"`) or
    /// `[pool] kind = "delta"`, `path = ...` for the Delta table many lines share.
    pub pool: PoolConfig,
    /// The night's episodes (the `line` scenario's settings; `models` is ignored: the store
    /// above is used). The seed is mixed with the night's name, so each night sees new packs.
    pub episodes: LineRun,
    /// The relabelling rules.
    pub relabel: RelabelConfig,
    /// Retraining of the vision network (absent: never retrained).
    pub vision: Option<RetrainStep>,
    /// Retraining of the force network (absent: never retrained).
    pub force: Option<RetrainStep>,
}

impl Default for NightlyConfig {
    fn default() -> Self {
        Self {
            runs: PathBuf::from("runs/nightly"),
            models: PathBuf::from("models"),
            pool: PoolConfig {
                kind: PoolKind::Dir,
                path: PathBuf::from("data/pool"),
            },
            episodes: LineRun::default(),
            relabel: RelabelConfig::default(),
            vision: None,
            force: None,
        }
    }
}

/// A config that cannot be used: the job exits with status 2.
#[derive(Debug)]
pub struct BadConfig(pub String);

impl std::fmt::Display for BadConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BadConfig {}

impl NightlyConfig {
    /// Reads and checks a config; every problem is a [`BadConfig`] naming the file.
    pub fn load(path: &Path) -> Result<(Self, BTreeMap<&'static str, RetrainConfig>)> {
        let bad =
            |reason: String| anyhow::Error::new(BadConfig(format!("{}: {reason}", path.display())));
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let cfg: Self = toml::from_str(&text)
            .map_err(|e| bad(unbolt_store::describe_at(&text, e.span(), e.message())))?;
        cfg.relabel.validate().map_err(|e| bad(e.to_string()))?;
        if cfg.pool.is_delta() {
            unbolt_lake::ensure_built(&cfg.pool.path.to_string_lossy())
                .map_err(|e| bad(format!("[pool] {e}")))?;
        }
        let mut episodes = cfg.episodes.clone();
        episodes.models = cfg.models.clone();
        episodes.validate().map_err(|e| bad(e.to_string()))?;
        for (key, name) in [
            ("episodes.vision_family", &episodes.vision_family),
            ("episodes.force_family", &episodes.force_family),
        ] {
            if name.contains('/') {
                return Err(bad(format!(
                    "{key} = `{name}`: the nightly job runs and retrains a family's current \
                     version; name the family alone"
                )));
            }
        }
        // A retraining config is named relative to the working directory, like every path.
        let mut retrain = BTreeMap::new();
        for (name, step) in cfg.steps() {
            let loaded = load_config(&step.config, step.replay.as_ref())
                .map_err(|e| bad(format!("[{name}] config: {e:#}")))?;
            let checked = match name {
                "vision" => loaded.check_metrics::<Vision>(),
                _ => loaded.check_metrics::<Force>(),
            };
            checked.map_err(|e| bad(format!("[{name}] {}: {e}", step.config.display())))?;
            retrain.insert(name, loaded);
        }
        Ok((cfg, retrain))
    }

    fn steps(&self) -> Vec<(&'static str, &RetrainStep)> {
        [("vision", &self.vision), ("force", &self.force)]
            .into_iter()
            .filter_map(|(n, s)| s.as_ref().map(|s| (n, s)))
            .collect()
    }
}

/// How a night ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NightSummary {
    /// The night.
    pub night: String,
    /// Its directory.
    pub dir: PathBuf,
    /// `ok` or `failed`.
    pub status: String,
    /// The step that failed, and why.
    pub failed: Option<(String, String)>,
    /// What each step did (its record in `steps/`), in order.
    pub steps: BTreeMap<String, Value>,
    /// Steps skipped because an earlier run of this night finished them.
    pub resumed: Vec<String>,
    /// Networks promoted this night.
    pub promoted: Vec<String>,
    /// Wall time of this invocation, seconds.
    pub wall_s: f64,
    /// The code that ran it.
    pub producer: Producer,
}

/// One step of a night: what it does, returning its record.
type Step<'a> = Box<dyn Fn() -> Result<Value> + 'a>;

/// Runs (or completes) one night. A failing step ends the night with `status = "failed"`
/// naming it; the summary is written either way.
pub fn run_night(
    cfg: &NightlyConfig,
    retrain: &BTreeMap<&'static str, RetrainConfig>,
    night: &str,
) -> Result<NightSummary> {
    run_night_steps(cfg, retrain, night, true)
}

/// [`run_night`], with the retraining steps left out when `retrain` is false (the last
/// iteration of `unbolt eval continual`, whose models nothing runs after).
pub fn run_night_steps(
    cfg: &NightlyConfig,
    retrain: &BTreeMap<&'static str, RetrainConfig>,
    night: &str,
    with_retrain: bool,
) -> Result<NightSummary> {
    let started = Instant::now();
    std::fs::create_dir_all(&cfg.runs)
        .with_context(|| format!("creating {}", cfg.runs.display()))?;
    let _lock = FileLock::try_acquire(cfg.runs.join(".lock"), "nightly job")?;
    let dir = cfg.runs.join(night);
    let steps_dir = dir.join("steps");
    std::fs::create_dir_all(&steps_dir)
        .with_context(|| format!("creating {}", steps_dir.display()))?;
    let resolved = toml::to_string(cfg).context("serialising the resolved config")?;
    let config_path = dir.join("config.toml");
    match std::fs::read_to_string(&config_path) {
        Ok(existing) if existing != resolved => bail!(BadConfig(format!(
            "{}: night `{night}` was started with another config (its config.toml differs); \
             name another night or restore that config",
            dir.display()
        ))),
        Ok(_) => {}
        Err(_) => {
            // The producer first: the config's presence marks the night as started.
            let producer = serde_json::to_string_pretty(&Producer::current())?;
            write_atomic(&dir.join("producer.json"), producer.as_bytes())?;
            write_atomic(&config_path, resolved.as_bytes())?;
        }
    }
    // Finished steps are reused only by the code that finished them.
    let producer_path = dir.join("producer.json");
    let recorded: Option<Producer> = std::fs::read_to_string(&producer_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    if recorded.as_ref() != Some(&Producer::current()) {
        bail!(
            "{}: night `{night}` was started by {}, not by this build ({}); name another night",
            dir.display(),
            recorded.map_or_else(|| "code that recorded no producer".to_string(), |p| p.id()),
            Producer::current().id()
        );
    }
    let mut summary = NightSummary {
        night: night.to_string(),
        dir: dir.clone(),
        status: "ok".into(),
        failed: None,
        steps: BTreeMap::new(),
        resumed: Vec::new(),
        promoted: Vec::new(),
        wall_s: 0.0,
        producer: Producer::current(),
    };
    let night_dir = dir.as_path();
    let mut plan: Vec<(String, Step<'_>)> = vec![
        (
            "episodes".into(),
            Box::new(move || episodes_step(cfg, night, night_dir)),
        ),
        (
            "relabel".into(),
            Box::new(move || relabel_step(cfg, night_dir)),
        ),
    ];
    for (name, step) in cfg.steps().into_iter().filter(|_| with_retrain) {
        let rc = &retrain[name];
        plan.push((
            format!("retrain-{name}"),
            Box::new(move || retrain_step(cfg, name, step, rc, night_dir)),
        ));
    }
    for (name, step) in plan {
        let marker = steps_dir.join(format!("{name}.json"));
        if let Ok(text) = std::fs::read_to_string(&marker)
            && let Ok(record) = serde_json::from_str::<Value>(&text)
        {
            summary.resumed.push(name.clone());
            summary.steps.insert(name, record);
            continue;
        }
        tracing::info!(night, step = name, "running");
        match step() {
            Ok(record) => {
                write_atomic(&marker, serde_json::to_string_pretty(&record)?.as_bytes())?;
                summary.steps.insert(name, record);
            }
            Err(e) => {
                summary.status = "failed".into();
                summary.failed = Some((name, format!("{e:#}")));
                break;
            }
        }
    }
    summary.promoted = summary
        .steps
        .iter()
        .filter(|(_, r)| r["decision"]["promoted"] == true)
        .map(|(n, _)| n.trim_start_matches("retrain-").to_string())
        .collect();
    summary.wall_s = started.elapsed().as_secs_f64();
    write_atomic(
        &dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    Ok(summary)
}

/// The night's episodes with the models current now.
fn episodes_step(cfg: &NightlyConfig, night: &str, dir: &Path) -> Result<Value> {
    let settings = LineRun {
        models: cfg.models.clone(),
        seed: seed::of_text(cfg.episodes.seed, night),
        ..cfg.episodes.clone()
    };
    let out = dir.join("episodes");
    let bar = crate::progress::bar(settings.episodes as u64, "episodes");
    let s = run_line(&settings, &out, &mut |done, _| {
        bar.set_position(done as u64)
    })
    .with_context(|| format!("running episodes into {}", out.display()))?;
    bar.finish_and_clear();
    Ok(json!({
        "episodes": s.episodes.len(),
        "successes": s.episodes.iter().filter(|e| e.success).count(),
        "success_pct": s.success_pct,
        "mean_replans": s.mean_replans,
        "log_bytes": s.log_bytes,
        "seed": settings.seed,
        "models": s.settings["models"],
    }))
}

/// Copies each family of `from` that `to` lacks (its versions, `current` and promotion log)
/// into `to`, through a temporary directory renamed into place: the starting models of a
/// store that retraining will change, leaving `from` as it is.
pub fn seed_store(from: &Path, to: &Path, families: &[&str]) -> Result<()> {
    fn copy_tree(from: &Path, to: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(to)?;
        for entry in std::fs::read_dir(from)? {
            let entry = entry?;
            let target = to.join(entry.file_name());
            if entry.file_type()?.is_dir() {
                copy_tree(&entry.path(), &target)?;
            } else if entry.file_name() != ".lock" {
                std::fs::copy(entry.path(), target)?;
            }
        }
        Ok(())
    }
    for family in families {
        let (source, target) = (from.join(family), to.join(family));
        if target.exists() {
            continue;
        }
        if !source.is_dir() {
            bail!(
                "{}: no model family `{family}` to start from",
                from.display()
            );
        }
        let staging = to.join(format!(".{family}.copying"));
        let _ = std::fs::remove_dir_all(&staging);
        copy_tree(&source, &staging)
            .and_then(|()| std::fs::rename(&staging, &target))
            .with_context(|| format!("copying {} to {}", source.display(), target.display()))?;
    }
    Ok(())
}

/// The night's logs into the pool.
fn relabel_step(cfg: &NightlyConfig, dir: &Path) -> Result<Value> {
    let logs = dir.join("episodes");
    let pool = &cfg.pool.path;
    let s = if cfg.pool.is_delta() {
        relabel_to_table(&logs, cfg.pool.location()?, &cfg.relabel, &mut |_, _| {})
    } else {
        relabel(&logs, pool, &cfg.relabel, &mut |_, _| {})
    }
    .with_context(|| format!("relabelling {} into {}", logs.display(), pool.display()))?;
    Ok(serde_json::to_value(&s)?)
}

/// Training rows of `kind` in the pool (the Delta table's latest version).
fn pool_train_rows(pool: &PoolConfig, kind: SampleKind) -> Result<u64> {
    if pool.is_delta() {
        let location = pool.location()?;
        if !unbolt_lake::is_table(location) {
            return Ok(0);
        }
        let table = unbolt_lake::PoolTable::open(location)?;
        return Ok(table.train_rows(kind)?);
    }
    let Some(manifest) = pool_manifest(&pool.path)? else {
        return Ok(0);
    };
    Ok(manifest.files_of(kind).map(|f| f.splits.train).sum())
}

/// `marks.json`: the pool's training rows of each network at its last retrain.
fn read_marks(runs: &Path) -> Result<BTreeMap<String, u64>> {
    let path = runs.join("marks.json");
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            serde_json::from_str(&text).with_context(|| format!("reading {}", path.display()))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(BTreeMap::new()),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// Retrains and gates one network when its pool grew enough.
fn retrain_step(
    cfg: &NightlyConfig,
    name: &str,
    step: &RetrainStep,
    rc: &RetrainConfig,
    dir: &Path,
) -> Result<Value> {
    let kind = if name == "vision" {
        SampleKind::Vision
    } else {
        SampleKind::Force
    };
    let rows = pool_train_rows(&cfg.pool, kind)?;
    let mut marks = read_marks(&cfg.runs)?;
    let last = marks.get(name).copied().unwrap_or(0);
    if rows < last + step.min_new_rows {
        return Ok(json!({
            "network": name,
            "retrained": false,
            "reason": format!(
                "the pool holds {rows} {name} training rows, {} new since the last retrain; \
                 {} needed",
                rows.saturating_sub(last),
                step.min_new_rows
            ),
        }));
    }
    let family = match name {
        "vision" => &cfg.episodes.vision_family,
        _ => &cfg.episodes.force_family,
    };
    let from = cfg.models.join(family);
    let run_dir = dir.join(format!("retrain-{name}"));
    let request = RetrainRequest {
        from: &from,
        pool: &cfg.pool.path,
        config: rc,
        run_dir: Some(&run_dir),
    };
    let outcome = match name {
        "vision" => retrain_with_bar::<Vision>(&request)?,
        _ => retrain_with_bar::<Force>(&request)?,
    };
    marks.insert(name.to_string(), rows);
    write_atomic(
        &cfg.runs.join("marks.json"),
        serde_json::to_string_pretty(&marks)?.as_bytes(),
    )?;
    let mut record = serde_json::to_value(&outcome)?;
    record["retrained"] = json!(true);
    record["pool_train_rows"] = json!(rows);
    record["network"] = json!(name);
    Ok(record)
}
