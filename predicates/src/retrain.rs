//! Incremental retraining of a published network on a relabelled pool, and the promotion gate
//! that decides whether the candidate replaces the current model.
//!
//! A retrain starts from a published model (its architecture, normalisation and weights), trains
//! on the pool's rows mixed with a replay share of the data the model was first trained on (to
//! limit forgetting), calibrates the thresholds again, and publishes a candidate version that is
//! *not* current. The gate then scores the candidate and the current model — re-scored every
//! time, never read from an earlier record — on one versioned held-out set of line data that no
//! training run saw, and promotes the candidate only when the configured rule holds: no gated
//! metric worse than the current model's (within `tolerance`), the primary one better by at least
//! `min_improvement`. Every decision is a line of the family's promotion log.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};
use unbolt_cards::Card;
use unbolt_datasets::{DatasetSample, GenSpec, SampleSet};
use unbolt_store::{ModelStore, RunDir, RunState, write_atomic};

use crate::config::{DataConfig, ExperimentConfig, NetworkConfig, OptimConfig, Optimiser};
use crate::data::{Splits, open_dataset};
use crate::error::{Error, Result};
use crate::modality::{Figures, Modality};
use crate::observer::TrainOptions;
use crate::pipeline::{RunSummary, dataset_ref, evaluate, load, train_prepared};

/// Where the replayed original data comes from and how much of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayConfig {
    /// The original dataset (`None`: the dataset the model's card names, when it still
    /// exists; no replay otherwise).
    pub dataset: Option<PathBuf>,
    /// Replayed training rows per pool training row (0 disables replay; the replay dataset's
    /// training split caps it). Its whole validation split joins the pool's for calibration.
    pub share: f64,
    /// Seed of which original rows are replayed.
    pub seed: u64,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self {
            dataset: None,
            share: 1.0,
            seed: 0,
        }
    }
}

/// The promotion rule and the data it is measured on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GateConfig {
    /// The held-out line dataset (all of its rows are scored; never trained on).
    pub held_out: PathBuf,
    /// If set and the held-out dataset does not exist yet, generate it with this spec first
    /// (its manifest's SHA-256 versions it from then on).
    pub generate: Option<GenSpec>,
    /// The metric that must improve (see [`gate_metric_names`]).
    pub primary: String,
    /// Relative improvement of the primary metric required: the candidate's value must be at
    /// most `(1 − min_improvement)` × the current model's.
    pub min_improvement: f64,
    /// Metrics that must not get worse (empty: every metric).
    pub gated: Vec<String>,
    /// Relative slack of "no worse": a gated metric may reach `(1 + tolerance)` × the current
    /// model's value.
    pub tolerance: f64,
}

impl Default for GateConfig {
    fn default() -> Self {
        Self {
            held_out: PathBuf::from("data/line-held-out"),
            generate: None,
            primary: "position_rmse_mm".into(),
            min_improvement: 0.01,
            gated: Vec::new(),
            tolerance: 0.0,
        }
    }
}

/// `experiments/retrain/<network>.toml`: how a network is retrained and gated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RetrainConfig {
    /// Name of the retraining runs (run directories are `runs/retrain/<name>-<tag>`).
    pub name: String,
    /// Optimiser and schedule of the restart (a warm-up from `lr_min`, then cosine decay).
    pub train: OptimConfig,
    /// The replayed original data.
    pub replay: ReplayConfig,
    /// The promotion gate.
    pub gate: GateConfig,
}

impl Default for RetrainConfig {
    fn default() -> Self {
        Self {
            name: "retrain".into(),
            train: OptimConfig {
                optimiser: Optimiser::Adamw,
                epochs: 5,
                lr: 5e-4,
                lr_min: 1e-5,
                warmup_epochs: 1,
                weight_decay: 1e-4,
                ..OptimConfig::default()
            },
            replay: ReplayConfig::default(),
            gate: GateConfig::default(),
        }
    }
}

impl ExperimentConfig for RetrainConfig {
    fn validate(&self) -> Result<()> {
        self.train.validate()?;
        let r = &self.replay;
        if !(r.share.is_finite() && r.share >= 0.0) {
            return Err(Error::invalid(
                "replay.share",
                r.share,
                "replayed rows per pool row, ≥ 0",
            ));
        }
        let g = &self.gate;
        if !(0.0..1.0).contains(&g.min_improvement) {
            return Err(Error::invalid(
                "gate.min_improvement",
                g.min_improvement,
                "a relative improvement in [0, 1)",
            ));
        }
        if !(g.tolerance.is_finite() && g.tolerance >= 0.0) {
            return Err(Error::invalid(
                "gate.tolerance",
                g.tolerance,
                "a relative slack ≥ 0",
            ));
        }
        Ok(())
    }
}

impl RetrainConfig {
    /// Checks that every metric the gate names exists for the network `M`.
    pub fn check_metrics<M: Modality>(&self) -> Result<()> {
        let known = gate_metric_names::<M>();
        let names = std::iter::once(("gate.primary", &self.gate.primary))
            .chain(self.gate.gated.iter().map(|m| ("gate.gated", m)));
        for (key, name) in names {
            if !known.contains(name) {
                return Err(Error::invalid(
                    key,
                    format!("`{name}`"),
                    format!("one of the {} metrics: {}", M::NAME, known.join(", ")),
                ));
            }
        }
        Ok(())
    }
}

/// The metrics the gate compares for network `M`, every one lower-is-better: the pose errors and
/// the error rate (1 − accuracy) of each classification head.
pub fn gate_metric_names<M: Modality>() -> Vec<String> {
    let mut names = ["position_rmse_mm", "orientation_rmse_deg", "yaw_rmse_deg"]
        .map(String::from)
        .to_vec();
    names.extend(M::ACCURACIES.map(|a| format!("{a}_error")));
    names
}

fn gate_metrics<M: Modality>(eval: &M::Eval) -> BTreeMap<String, f64> {
    let pose = eval.pose();
    let mut values = vec![
        pose.position_rmse_mm,
        pose.orientation_rmse_deg,
        pose.yaw_rmse_deg,
    ];
    values.extend(eval.accuracies().map(|a| 1.0 - a));
    gate_metric_names::<M>().into_iter().zip(values).collect()
}

/// The held-out set a decision was measured on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldOut {
    /// Its directory.
    pub dir: String,
    /// SHA-256 of its manifest: its version.
    pub manifest_sha256: String,
    /// Rows scored.
    pub samples: usize,
}

/// One metric's comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GateCheck {
    /// The metric.
    pub metric: String,
    /// `primary` (must improve) or `gated` (must not get worse).
    pub role: String,
    /// The candidate's value.
    pub candidate: f64,
    /// The current model's value.
    pub current: f64,
    /// The largest value the candidate may have.
    pub limit: f64,
    /// Whether the candidate's value is within the limit.
    pub ok: bool,
}

/// What the gate decided, as the promotion log records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GateDecision {
    /// The family.
    pub family: String,
    /// The candidate version.
    pub candidate: String,
    /// The version that was current when the gate ran.
    pub current: String,
    /// Whether the candidate was promoted.
    pub promoted: bool,
    /// Why, in one line.
    pub reason: String,
    /// The data both were scored on.
    pub held_out: HeldOut,
    /// The candidate's metrics on it.
    pub candidate_metrics: BTreeMap<String, f64>,
    /// The current model's metrics on it, measured now.
    pub current_metrics: BTreeMap<String, f64>,
    /// Each metric's comparison.
    pub checks: Vec<GateCheck>,
    /// The rule applied.
    pub rule: GateConfig,
}

/// Applies the rule of `cfg` to the metrics of a candidate and of the current model.
pub fn decide(
    cfg: &GateConfig,
    candidate: &BTreeMap<String, f64>,
    current: &BTreeMap<String, f64>,
) -> (bool, String, Vec<GateCheck>) {
    let gated: Vec<&String> = if cfg.gated.is_empty() {
        current.keys().collect()
    } else {
        cfg.gated.iter().collect()
    };
    let value = |m: &BTreeMap<String, f64>, k: &str| m.get(k).copied().unwrap_or(f64::NAN);
    let mut checks = Vec::new();
    let mut check = |metric: &str, role: &str, limit_factor: f64| {
        let (c, r) = (value(candidate, metric), value(current, metric));
        let limit = r * limit_factor;
        // NaN fails every comparison: a metric that cannot be measured never passes.
        let ok = c <= limit + 1e-12 * limit.abs().max(1.0) && c.is_finite();
        checks.push(GateCheck {
            metric: metric.to_string(),
            role: role.to_string(),
            candidate: c,
            current: r,
            limit,
            ok,
        });
    };
    check(&cfg.primary, "primary", 1.0 - cfg.min_improvement);
    for metric in gated {
        check(metric, "gated", 1.0 + cfg.tolerance);
    }
    let primary = &checks[0];
    let worse: Vec<String> = checks[1..]
        .iter()
        .filter(|c| !c.ok)
        .map(|c| format!("{} {:.4} > {:.4}", c.metric, c.candidate, c.limit))
        .collect();
    let change = (primary.candidate / primary.current - 1.0) * 100.0;
    let promoted = primary.ok && worse.is_empty();
    let reason = if promoted {
        format!(
            "{} {:.4} → {:.4} ({change:+.2} %, at most {:+.2} % required); no gated metric worse",
            primary.metric,
            primary.current,
            primary.candidate,
            -cfg.min_improvement * 100.0,
        )
    } else if !primary.ok {
        format!(
            "{} {:.4} → {:.4} ({change:+.2} %): not the required {:.2} % improvement{}",
            primary.metric,
            primary.current,
            primary.candidate,
            cfg.min_improvement * 100.0,
            if worse.is_empty() {
                String::new()
            } else {
                format!("; worse: {}", worse.join(", "))
            }
        )
    } else {
        format!("worse than the current model: {}", worse.join(", "))
    };
    (promoted, reason, checks)
}

/// Opens (generating it first if configured and missing) the held-out set of `cfg`.
pub fn open_held_out<S: DatasetSample>(
    cfg: &GateConfig,
    options: &TrainOptions<'_>,
) -> Result<SampleSet<S>> {
    let data = DataConfig {
        dataset: cfg.held_out.clone(),
        generate: cfg.generate.clone(),
        ..DataConfig::default()
    };
    open_dataset::<S>(&data, options.generator)
}

/// Scores `candidate` and the family's current model on `held_out` and promotes the candidate
/// (the `current` alias moves atomically) or logs its rejection. A candidate the promotion log
/// already decided on, on the same held-out version, is not decided again: that decision comes
/// back (a rerun after an interruption repeats nothing).
pub fn gate<M: Modality>(
    store: &ModelStore,
    family: &str,
    candidate: &str,
    cfg: &GateConfig,
    held_out: &SampleSet<M::Sample>,
    device: &burn::tensor::Device,
) -> Result<GateDecision> {
    let held = HeldOut {
        dir: held_out
            .dir()
            .map(|d| d.display().to_string())
            .unwrap_or_default(),
        manifest_sha256: held_out.manifest_sha256().to_string(),
        samples: held_out.len(),
    };
    for record in store.promotion_log(family)? {
        if record.version != candidate
            || !matches!(record.decision.as_str(), "promoted" | "rejected")
        {
            continue;
        }
        if let Ok(decision) = serde_json::from_value::<GateDecision>(record.metrics.clone())
            && decision.held_out.manifest_sha256 == held.manifest_sha256
        {
            tracing::info!(family, candidate, "already decided: {}", record.decision);
            return Ok(decision);
        }
    }
    if held_out.is_empty() {
        return Err(Error::NotEnoughData {
            what: format!("held-out samples in {}", held.dir),
            needed: 1,
            found: 0,
        });
    }
    let current = store.current(family)?.ok_or_else(|| Error::BadModelDir {
        path: store.root().join(family),
        reason: "the family has no current version to compare the candidate with".into(),
    })?;
    let samples: Vec<&M::Sample> = held_out.iter().collect();
    let score = |version: &str| -> Result<BTreeMap<String, f64>> {
        let (_, predictor) = load::<M>(&store.version_dir(family, version), device)?;
        Ok(gate_metrics::<M>(&evaluate(&predictor, &samples)?.eval))
    };
    let candidate_metrics = score(candidate)?;
    let current_metrics = score(&current)?;
    let (promoted, reason, checks) = decide(cfg, &candidate_metrics, &current_metrics);
    let decision = GateDecision {
        family: family.to_string(),
        candidate: candidate.to_string(),
        current,
        promoted,
        reason,
        held_out: held,
        candidate_metrics,
        current_metrics,
        checks,
        rule: cfg.clone(),
    };
    let record = serde_json::to_value(&decision).map_err(Error::serialise("the gate decision"))?;
    if promoted {
        store.promote(family, candidate, &decision.reason, record)?;
    } else {
        store.reject(family, candidate, &decision.reason, record)?;
    }
    Ok(decision)
}

/// One retraining request.
#[derive(Debug, Clone)]
pub struct RetrainRequest<'a> {
    /// The model to start from: a version directory (`models/vision/v3`) or a family
    /// directory (`models/vision`: its current version).
    pub from: &'a Path,
    /// The relabelled pool: a dataset directory, or the pool's Delta table (a directory with a
    /// `_delta_log`, or an object-store URL), read at its latest version or at the version a
    /// `@v<version>` suffix pins (the form a model card's dataset reference records).
    pub pool: &'a Path,
    /// The retraining config.
    pub config: &'a RetrainConfig,
    /// The run directory (`None`: `runs/retrain/<family>-<tag>`).
    pub run_dir: Option<&'a Path>,
}

/// What a retrain did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RetrainOutcome {
    /// The training run.
    pub summary: RunSummary,
    /// The candidate version published (absent if the run was interrupted).
    pub candidate: Option<String>,
    /// The gate's decision on it.
    pub decision: Option<GateDecision>,
}

/// Everything a retraining run depends on: its run directory holds it as `config.toml`, so a
/// rerun with other data or another starting model is refused instead of mixed in.
#[derive(Serialize)]
struct RunIdentity<'a, C> {
    from: String,
    from_weights_sha256: &'a str,
    pool_manifest_sha256: &'a str,
    replay_manifest_sha256: String,
    held_out_manifest_sha256: &'a str,
    retrain: &'a RetrainConfig,
    network: &'a C,
}

/// Resolves `from` into the store root, the family and the version.
fn resolve_from(from: &Path) -> Result<(ModelStore, String, String)> {
    let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    let missing = || Error::BadModelDir {
        path: from.to_path_buf(),
        reason: "is neither a model version directory (with card.json) nor a model family \
                 directory (with a current version)"
            .into(),
    };
    if from.join(unbolt_cards::CARD_FILE).is_file() {
        let family_dir = from.parent().ok_or_else(missing)?;
        let root = family_dir.parent().ok_or_else(missing)?;
        let family = name(family_dir).ok_or_else(missing)?;
        let version = name(from).ok_or_else(missing)?;
        return Ok((ModelStore::new(root), family, version));
    }
    let root = from.parent().ok_or_else(missing)?;
    let family = name(from).ok_or_else(missing)?;
    let store = ModelStore::new(root);
    let version = store.current(&family)?.ok_or_else(missing)?;
    Ok((store, family, version))
}

/// The pool's samples of `S`'s kind, the reference a card records for them and the SHA-256
/// identifying their content: a dataset directory (its path, its manifest's SHA-256) or the
/// pool's Delta table at its latest or pinned version (`<table URL>@v<version>`, the SHA-256 of
/// that version's data files).
fn open_pool<S: DatasetSample>(pool: &Path) -> Result<(SampleSet<S>, String, String)> {
    let location = pool.to_string_lossy();
    if !unbolt_lake::is_table(&location) {
        let set = SampleSet::<S>::open(pool)?;
        let sha = set.manifest_sha256().to_string();
        return Ok((set, pool.display().to_string(), sha));
    }
    let (_, version) = unbolt_lake::pinned_version(&location)?;
    let read = unbolt_lake::PoolTable::open(&location)?.read::<S>(version)?;
    if read.samples.is_empty() {
        return Err(unbolt_lake::Error::Table {
            location: read.reference,
            reason: format!("holds no {} rows", S::KIND.name()),
        }
        .into());
    }
    Ok((
        SampleSet::from_samples(read.samples),
        read.reference,
        read.content_sha256,
    ))
}

/// `rows` of `set`'s `split` at `share` replayed rows per row of the pool's, chosen by `seed`.
fn replayed<S: DatasetSample>(
    set: &SampleSet<S>,
    pool_rows: usize,
    share: f64,
    seed: u64,
) -> Vec<S> {
    let want = ((pool_rows as f64) * share).round() as usize;
    let mut order: Vec<usize> = (0..set.len()).collect();
    order.shuffle(&mut StdRng::seed_from_u64(seed));
    order.truncate(want.min(set.len()));
    order.sort_unstable();
    order.iter().filter_map(|&i| set.get(i)).collect()
}

/// Retrains the network of `request.from` on its pool (and the replayed data), publishes the
/// candidate and runs the gate. A finished run is not trained again; an interrupted one
/// resumes; a decided candidate is not decided again.
pub fn retrain<M: Modality>(
    request: &RetrainRequest<'_>,
    device: &burn::tensor::Device,
    options: &TrainOptions<'_>,
) -> Result<RetrainOutcome> {
    let started = Instant::now();
    let cfg = request.config;
    cfg.check_metrics::<M>()?;
    let (store, family, version) = resolve_from(request.from)?;
    let from_dir = store.version_dir(&family, &version);
    let (card, weights) =
        Card::<M::Body>::read_with_weights(&from_dir).map_err(|e| Error::InitFrom {
            path: from_dir.clone(),
            source: Box::new(e.into()),
        })?;
    let mut network: M::Config =
        serde_json::from_value(card.header.config.clone()).map_err(|e| Error::BadModelDir {
            path: from_dir.clone(),
            reason: format!("its card's training config does not read back: {e}"),
        })?;
    network.set_init_from(Some(from_dir.clone()));
    *network.optim_mut() = cfg.train.clone();
    let replay_dir = cfg.replay.dataset.clone().or_else(|| {
        let named = PathBuf::from(&network.data().dataset);
        (cfg.replay.share > 0.0 && unbolt_datasets::Manifest::exists(&named)).then_some(named)
    });
    *network.data_mut() = DataConfig {
        dataset: request.pool.to_path_buf(),
        ..DataConfig::default()
    };
    let export = network.export_mut();
    export.models = store.root().to_path_buf();
    export.family = family.clone();
    export.promote = false;
    network.set_name(format!("{}-{}", cfg.name, family));

    let (pool, pool_reference, pool_sha256) = open_pool::<M::Sample>(request.pool)?;
    let held_out = open_held_out::<M::Sample>(&cfg.gate, options)?;
    let replay = match (&replay_dir, cfg.replay.share > 0.0) {
        (Some(dir), true) => Some(SampleSet::<M::Sample>::open(dir)?),
        _ => None,
    };
    for (name, set) in [
        ("the pool", Some(&pool)),
        ("the replay dataset", replay.as_ref()),
    ] {
        let Some(set) = set else { continue };
        let sha = if name == "the pool" {
            pool_sha256.as_str()
        } else {
            set.manifest_sha256()
        };
        if sha == held_out.manifest_sha256() {
            return Err(Error::HeldOutTrainedOn {
                held_out: cfg.gate.held_out.clone(),
                reason: format!("it is {name}"),
            });
        }
    }
    let split = |s: &SampleSet<M::Sample>, which| s.split(which);
    let pool_train = split(&pool, unbolt_datasets::Split::Train);
    let pool_val = split(&pool, unbolt_datasets::Split::Val);
    // Training: the pool's rows and `share` replayed rows per pool row. Validation (threshold
    // calibration, residual covariances; never trained on): the pool's validation rows and the
    // replay dataset's whole validation split, so that a young pool still calibrates.
    let mut train: Vec<M::Sample> = pool_train.iter().cloned().collect();
    let mut val: Vec<M::Sample> = pool_val.iter().cloned().collect();
    if let Some(r) = &replay {
        train.extend(replayed(
            &split(r, unbolt_datasets::Split::Train),
            pool_train.len(),
            cfg.replay.share,
            cfg.replay.seed,
        ));
        val.extend(split(r, unbolt_datasets::Split::Val).iter().cloned());
    }
    if val.len() < 2 {
        return Err(Error::NotEnoughData {
            what: format!(
                "validation rows to calibrate the thresholds on (the pool {} has {}; name a \
                 replay dataset)",
                request.pool.display(),
                pool_val.len()
            ),
            needed: 2,
            found: val.len(),
        });
    }
    let parts = Splits {
        train: SampleSet::from_samples(train),
        val: SampleSet::from_samples(val),
        test: held_out.clone(),
    };
    let held_ids: HashSet<&str> = held_out.iter().map(|s| s.sample_id()).collect();
    if let Some(s) = parts
        .train
        .iter()
        .chain(parts.val.iter())
        .find(|s| held_ids.contains(s.sample_id()))
    {
        return Err(Error::HeldOutTrainedOn {
            held_out: cfg.gate.held_out.clone(),
            reason: format!("its sample `{}` is also a training sample", s.sample_id()),
        });
    }
    let mut dataset = dataset_ref(&pool, &parts);
    dataset.dir = pool_reference;
    dataset.manifest_sha256 = pool_sha256.clone();

    let identity = RunIdentity {
        from: format!("{family}/{version}"),
        from_weights_sha256: &card.header.weights_sha256,
        pool_manifest_sha256: &pool_sha256,
        replay_manifest_sha256: replay
            .as_ref()
            .map(|r| r.manifest_sha256().to_string())
            .unwrap_or_default(),
        held_out_manifest_sha256: held_out.manifest_sha256(),
        retrain: cfg,
        network: &network,
    };
    let text = toml::to_string(&identity).map_err(Error::serialise("the retraining run"))?;
    let run_dir = match request.run_dir {
        Some(d) => d.to_path_buf(),
        None => PathBuf::from("runs/retrain").join(format!("{family}-{}", RunDir::tag(&text))),
    };
    let (run, state) = RunDir::open(&run_dir, &text)?;
    let summary = if state == RunState::Finished {
        tracing::info!(run = %run_dir.display(), "already trained; not modified");
        serde_json::from_value(run.summary()?).map_err(|source| Error::Summary {
            path: run_dir.join("summary.json"),
            source,
        })?
    } else {
        tracing::info!(
            family,
            from = version,
            pool_train = pool_train.len(),
            replay_train = parts.train.len() - pool_train.len(),
            "retraining"
        );
        let previous = (
            from_dir.join(unbolt_cards::WEIGHTS_FILE),
            card.clone(),
            weights,
        );
        train_prepared::<M>(
            &network,
            Some(previous),
            &run,
            parts,
            dataset,
            device,
            options,
            started,
        )?
    };
    let candidate = summary
        .model_dir
        .as_deref()
        .and_then(|d| d.file_name())
        .map(|n| n.to_string_lossy().into_owned());
    let decision = match &candidate {
        Some(c) => Some(gate::<M>(&store, &family, c, &cfg.gate, &held_out, device)?),
        None => None,
    };
    let outcome = RetrainOutcome {
        summary,
        candidate,
        decision,
    };
    let json = serde_json::to_vec_pretty(&outcome).map_err(Error::serialise("the outcome"))?;
    write_atomic(&run_dir.join("retrain.json"), &json)?;
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(pairs: &[(&str, f64)]) -> BTreeMap<String, f64> {
        pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect()
    }

    #[test]
    fn the_rule_needs_the_primary_better_and_nothing_worse() {
        let cfg = GateConfig {
            min_improvement: 0.05,
            ..GateConfig::default()
        };
        let current = metrics(&[("position_rmse_mm", 4.0), ("class_error", 0.10)]);
        let better = metrics(&[("position_rmse_mm", 3.7), ("class_error", 0.10)]);
        let (ok, reason, checks) = decide(&cfg, &better, &current);
        assert!(ok, "{reason}");
        assert_eq!(checks.len(), 3);
        // 3.9 is better but by 2.5 %, less than the 5 % required.
        let slightly = metrics(&[("position_rmse_mm", 3.9), ("class_error", 0.10)]);
        let (ok, reason, _) = decide(&cfg, &slightly, &current);
        assert!(!ok && reason.contains("not the required"), "{reason}");
        // Better on the primary, worse on a gated metric.
        let worse = metrics(&[("position_rmse_mm", 3.0), ("class_error", 0.11)]);
        let (ok, reason, _) = decide(&cfg, &worse, &current);
        assert!(!ok && reason.contains("class_error"), "{reason}");
        // Within the tolerance it passes.
        let tolerant = GateConfig {
            tolerance: 0.2,
            ..cfg.clone()
        };
        assert!(decide(&tolerant, &worse, &current).0);
        // A metric that could not be measured never passes.
        let nan = metrics(&[("position_rmse_mm", f64::NAN), ("class_error", 0.0)]);
        assert!(!decide(&cfg, &nan, &current).0);
    }

    #[test]
    fn a_gate_naming_an_unknown_metric_is_an_error() {
        let mut cfg = RetrainConfig::default();
        cfg.gate.primary = "position_rmse".into();
        let err = cfg
            .check_metrics::<crate::Vision>()
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("gate.primary") && err.contains("position_rmse_mm"),
            "{err}"
        );
        cfg.gate.primary = "position_rmse_mm".into();
        cfg.gate.gated = vec!["clamped_error".into()];
        assert!(cfg.check_metrics::<crate::Vision>().is_err());
        assert!(cfg.check_metrics::<crate::Force>().is_ok());
    }
}
