//! The training-size sweeps of Tables C.5 (vision, 1000…5000 samples) and C.6 (force,
//! 880…4400 samples): train at each size — incrementally from the previous size's model, as
//! the paper's continual learning does, or from scratch — and measure the pose errors on the
//! held-out lab test split and on the `line` distribution, plus every predicate's precision
//! and recall at the largest size.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};
use unbolt_datasets::{ForceSample, GenSpec, SampleSet, VisionSample, sha256_hex};

use crate::card::ModelCard;
use crate::config::{DataConfig, ExperimentConfig, ForceConfig, VisionConfig};
use crate::data::{open_dataset, splits};
use crate::error::{Error, Result};
use crate::export::{load_safetensors, model_files};
use crate::force::{ForceEval, ForcePredictor, force_predicate_scores};
use crate::metrics::PredicateReport;
use crate::train_loop::{Devices, LoopOptions};
use crate::vision::{
    PoseErrorSummary, TrainSummary, VisionEval, VisionPredictor, vision_predicate_scores,
};
use crate::{Architecture, Normalisation, train_force, train_vision};

/// Which table a sweep reproduces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SweepTable {
    /// Table C.5, the vision network.
    C5,
    /// Table C.6, the force network.
    C6,
}

/// A dataset the sweep reads (and generates first if missing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DatasetSource {
    /// Dataset directory.
    pub dataset: PathBuf,
    /// Spec to generate it with if it does not exist.
    pub generate: Option<GenSpec>,
}

impl Default for DatasetSource {
    fn default() -> Self {
        Self {
            dataset: PathBuf::from("data/predicates-lab"),
            generate: None,
        }
    }
}

/// A sweep config (`experiments/predicates/c5.toml`, `c6.toml` and their smoke variants).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepConfig {
    /// Which table.
    pub table: SweepTable,
    /// Training distribution (`lab`): its train split is cut to each size, its val split
    /// calibrates, its test split measures.
    pub lab: DatasetSource,
    /// Shifted distribution (`line`): every sample is a test sample (none is trained on).
    pub line: Option<DatasetSource>,
    /// Training-set sizes, ascending.
    pub sizes: Vec<usize>,
    /// Train each size from the previous size's model (the paper's incremental training)
    /// rather than from scratch.
    pub incremental: bool,
    /// Epochs of every size after the first in incremental mode (the first uses the
    /// network config's `train.epochs`).
    pub incremental_epochs: usize,
    /// Sizes trained at once in scratch mode (one core each).
    pub threads: usize,
    /// Run directories and model stores of the sweep.
    pub work: PathBuf,
    /// Vision network config (C.5); its `data` and `export` are set by the sweep.
    pub vision: VisionConfig,
    /// Force network config (C.6); its `data` and `export` are set by the sweep.
    pub force: ForceConfig,
}

impl Default for SweepConfig {
    fn default() -> Self {
        Self {
            table: SweepTable::C5,
            lab: DatasetSource::default(),
            line: None,
            sizes: vec![1000, 2000, 3000, 4000, 5000],
            incremental: true,
            incremental_epochs: 10,
            threads: 2,
            work: PathBuf::from("target/eval/predicates"),
            vision: VisionConfig::default(),
            force: ForceConfig::default(),
        }
    }
}

impl ExperimentConfig for SweepConfig {
    fn validate(&self) -> Result<()> {
        if self.sizes.is_empty()
            || self.sizes.windows(2).any(|w| w[0] >= w[1])
            || self.sizes[0] == 0
        {
            return Err(Error::InvalidConfig {
                key: "sizes".into(),
                reason: format!("expected ascending positive sizes, found {:?}", self.sizes),
            });
        }
        if self.threads == 0 || self.incremental_epochs == 0 {
            return Err(Error::InvalidConfig {
                key: "threads".into(),
                reason: "threads and incremental_epochs must be ≥ 1".into(),
            });
        }
        self.vision.validate()?;
        self.force.validate()
    }
}

/// Pose errors of one sweep point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// The configured training-set size.
    pub size: usize,
    /// Training samples used (fewer than `size` if the split holds fewer).
    pub train_samples: usize,
    /// Epochs trained at this point.
    pub epochs: usize,
    /// Training wall time (s).
    pub train_wall_s: f64,
    /// Lab test split.
    pub lab: PoseErrorSummary,
    /// The line distribution (absent without one).
    pub line: Option<PoseErrorSummary>,
    /// Other accuracies on the lab test split (class, rust, flags).
    pub lab_extra: BTreeMap<String, f64>,
    /// The exported model.
    pub model_dir: PathBuf,
}

/// Result of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepResult {
    /// Which table.
    pub table: SweepTable,
    /// The points, in size order.
    pub points: Vec<SweepPoint>,
    /// Precision/recall of each predicate at the largest size on the lab test split.
    pub predicates_lab: BTreeMap<String, PredicateReport>,
    /// The same on the line distribution.
    pub predicates_line: BTreeMap<String, PredicateReport>,
    /// Thresholds of the final model.
    pub thresholds: BTreeMap<String, f64>,
    /// Manifest hash of the lab dataset.
    pub lab_manifest_sha256: String,
    /// Manifest hash of the line dataset.
    pub line_manifest_sha256: Option<String>,
    /// Samples in the lab test split.
    pub lab_test_samples: usize,
    /// Of which pattern visible (the pose errors are over these).
    pub lab_test_visible: usize,
    /// Samples of the line distribution scored.
    pub line_samples: usize,
    /// Wall time of the whole sweep, data generation included (s).
    pub wall_s: f64,
    /// Wall time spent generating and loading data (s).
    pub data_wall_s: f64,
    /// The config it ran.
    pub config: SweepConfig,
}

fn data_config(src: &DatasetSource, train_samples: usize) -> DataConfig {
    DataConfig {
        dataset: src.dataset.clone(),
        generate: src.generate.clone(),
        train_samples,
        ..DataConfig::default()
    }
}

fn open_line<S: unbolt_datasets::DatasetSample>(cfg: &SweepConfig) -> Result<Option<SampleSet<S>>> {
    cfg.line
        .as_ref()
        .map(|src| open_dataset::<S>(&data_config(src, 0)))
        .transpose()
}

/// Runs a sweep. `progress` is called with (finished points, total points).
pub fn run_sweep(
    cfg: &SweepConfig,
    options: &LoopOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<SweepResult> {
    let started = Instant::now();
    let sizes = cfg.sizes.clone();
    let base = cfg.work.join(match cfg.table {
        SweepTable::C5 => "c5",
        SweepTable::C6 => "c6",
    });
    // Each point's run directory and model store are named by its size and by a hash of its
    // resolved config (the previous point's model included), so a changed config trains
    // afresh instead of being refused by the old run directory, and an unchanged one resumes.
    let point_dirs = |n: usize, resolved: &str| {
        let tag = format!("n{n}-{}", &sha256_hex(resolved.as_bytes())[..10]);
        (
            base.join(format!("run-{tag}")),
            base.join("models").join(tag),
        )
    };
    let train_point = |i: usize, init_from: Option<PathBuf>| -> Result<TrainSummary> {
        let n = sizes[i];
        let epochs_override = (cfg.incremental && i > 0).then_some(cfg.incremental_epochs);
        let point_options = LoopOptions {
            progress: indicatif::ProgressBar::hidden(),
            stop_after_epochs: options.stop_after_epochs,
        };
        let summary = match cfg.table {
            SweepTable::C5 => {
                let mut c = cfg.vision.clone();
                c.name = format!("c5-n{n}");
                c.data = data_config(&cfg.lab, n);
                c.export.promote = true;
                c.init_from = init_from;
                if let Some(e) = epochs_override {
                    c.train.epochs = e;
                    c.train.warmup_epochs = 0;
                }
                let (run_dir, models) = point_dirs(n, &c.to_toml()?);
                c.export.models = models;
                train_vision(&c, &run_dir, &point_options)?
            }
            SweepTable::C6 => {
                let mut c = cfg.force.clone();
                c.name = format!("c6-n{n}");
                c.data = data_config(&cfg.lab, n);
                c.export.promote = true;
                c.init_from = init_from;
                if let Some(e) = epochs_override {
                    c.train.epochs = e;
                    c.train.warmup_epochs = 0;
                }
                let (run_dir, models) = point_dirs(n, &c.to_toml()?);
                c.export.models = models;
                train_force(&c, &run_dir, &point_options)?
            }
        };
        progress(i + 1, sizes.len());
        Ok(summary)
    };

    // Open (and generate) the data once up front so that the points share it.
    let data_started = Instant::now();
    let (lab_sha, line_sha) = match cfg.table {
        SweepTable::C5 => (
            open_dataset::<VisionSample>(&data_config(&cfg.lab, 0))?
                .manifest_sha256()
                .to_string(),
            open_line::<VisionSample>(cfg)?.map(|s| s.manifest_sha256().to_string()),
        ),
        SweepTable::C6 => (
            open_dataset::<ForceSample>(&data_config(&cfg.lab, 0))?
                .manifest_sha256()
                .to_string(),
            open_line::<ForceSample>(cfg)?.map(|s| s.manifest_sha256().to_string()),
        ),
    };
    let data_wall_s = data_started.elapsed().as_secs_f64();

    let mut summaries: Vec<Option<TrainSummary>> = vec![None; sizes.len()];
    if cfg.incremental {
        let mut previous: Option<PathBuf> = None;
        for (i, slot) in summaries.iter_mut().enumerate() {
            let s = train_point(i, previous.clone())?;
            previous = s.model_dir.clone();
            *slot = Some(s);
        }
    } else {
        let next = std::sync::atomic::AtomicUsize::new(0);
        let results: Vec<Vec<(usize, Result<TrainSummary>)>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..cfg.threads.min(sizes.len()))
                .map(|_| {
                    scope.spawn(|| {
                        let mut done = Vec::new();
                        loop {
                            // Largest sizes first, so the long ones do not end up last.
                            let k = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                            if k >= sizes.len() {
                                break done;
                            }
                            let i = sizes.len() - 1 - k;
                            done.push((i, train_point(i, None)));
                        }
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_default())
                .collect()
        });
        for (i, r) in results.into_iter().flatten() {
            summaries[i] = Some(r?);
        }
    }
    let summaries: Vec<TrainSummary> = summaries.into_iter().flatten().collect();
    if summaries.len() != sizes.len() || summaries.iter().any(|s| !s.complete) {
        return Err(Error::NotEnoughData {
            what: "completed sweep points (interrupted?)".into(),
            needed: sizes.len(),
            found: summaries.iter().filter(|s| s.complete).count(),
        });
    }
    let result = match cfg.table {
        SweepTable::C5 => evaluate_vision(cfg, &summaries)?,
        SweepTable::C6 => evaluate_force(cfg, &summaries)?,
    };
    Ok(SweepResult {
        lab_manifest_sha256: lab_sha,
        line_manifest_sha256: line_sha,
        wall_s: started.elapsed().as_secs_f64(),
        data_wall_s,
        config: cfg.clone(),
        ..result
    })
}

fn model_dir(s: &TrainSummary) -> Result<&Path> {
    s.model_dir
        .as_deref()
        .ok_or_else(|| Error::model(&s.run_dir, "the run exported no model"))
}

/// Loads an exported vision model for inference.
pub fn load_vision(dir: &Path, devices: &Devices) -> Result<(ModelCard, VisionPredictor)> {
    let (card, weights) = model_files(dir)?;
    let (Architecture::Vision(arch), Normalisation::Vision(norm)) =
        (&card.architecture, &card.normalisation)
    else {
        return Err(Error::model(dir, "not a vision model"));
    };
    let net = load_safetensors(arch.init(&devices.eval), &weights)?;
    let predictor = VisionPredictor {
        net,
        arch: arch.clone(),
        norm: norm.clone(),
        device: devices.eval.clone(),
    };
    Ok((card, predictor))
}

/// Loads an exported force model for inference.
pub fn load_force(dir: &Path, devices: &Devices) -> Result<(ModelCard, ForcePredictor)> {
    let (card, weights) = model_files(dir)?;
    let (Architecture::Force(arch), Normalisation::Force(norm)) =
        (&card.architecture, &card.normalisation)
    else {
        return Err(Error::model(dir, "not a force model"));
    };
    let net = load_safetensors(arch.init(&devices.eval), &weights)?;
    let predictor = ForcePredictor {
        net,
        arch: arch.clone(),
        norm: norm.clone(),
        device: devices.eval.clone(),
    };
    Ok((card, predictor))
}

fn evaluate_vision(cfg: &SweepConfig, summaries: &[TrainSummary]) -> Result<SweepResult> {
    let devices = Devices::flex();
    let lab = open_dataset::<VisionSample>(&data_config(&cfg.lab, 0))?;
    let lab_test_set = splits(&lab, &DataConfig::default()).test;
    let lab_test: Vec<&VisionSample> = lab_test_set.iter().collect();
    let line = open_line::<VisionSample>(cfg)?;
    let line_all: Vec<&VisionSample> = line
        .as_ref()
        .map(|l| l.iter().collect())
        .unwrap_or_default();
    let mut points = Vec::new();
    let mut last = None;
    for s in summaries {
        let dir = model_dir(s)?;
        let (card, predictor) = load_vision(dir, &devices)?;
        let lab_p = predictor.predict(&lab_test, 64)?;
        let line_p = predictor.predict(&line_all, 64)?;
        let lab_eval = VisionEval::of(&lab_test, &lab_p);
        let line_eval = (!line_all.is_empty()).then(|| VisionEval::of(&line_all, &line_p).pose);
        points.push(SweepPoint {
            size: cfg
                .sizes
                .get(points.len())
                .copied()
                .unwrap_or(card.dataset.train),
            train_samples: card.dataset.train,
            epochs: s.epochs,
            train_wall_s: s.wall_s,
            lab: lab_eval.pose,
            line: line_eval,
            lab_extra: [
                ("class_accuracy".to_string(), lab_eval.class_accuracy),
                ("rust_accuracy".to_string(), lab_eval.rust_accuracy),
                (
                    "all_samples_position_rmse_mm".to_string(),
                    lab_eval.pose_all.position_rmse_mm,
                ),
            ]
            .into(),
            model_dir: dir.to_path_buf(),
        });
        last = Some((card, lab_p, line_p));
    }
    let (card, lab_p, line_p) = last.ok_or_else(|| Error::NotEnoughData {
        what: "sweep points".into(),
        needed: 1,
        found: 0,
    })?;
    let familiarity = card.familiarity.clone().ok_or_else(|| {
        Error::model(
            &points[points.len() - 1].model_dir,
            "card has no familiarity statistics",
        )
    })?;
    let lab_dist = |s: &VisionSample| s.source == "synthetic:lab";
    let predicates_lab = vision_predicate_scores(&lab_test, &lab_p, &familiarity, lab_dist)
        .report(&card.thresholds)?;
    let predicates_line = if line_all.is_empty() {
        BTreeMap::new()
    } else {
        vision_predicate_scores(&line_all, &line_p, &familiarity, lab_dist)
            .report(&card.thresholds)?
    };
    Ok(SweepResult {
        table: SweepTable::C5,
        points,
        predicates_lab,
        predicates_line,
        thresholds: card.thresholds,
        lab_manifest_sha256: String::new(),
        line_manifest_sha256: None,
        lab_test_samples: lab_test.len(),
        lab_test_visible: lab_test.iter().filter(|s| s.labels.pattern_visible).count(),
        line_samples: line_all.len(),
        wall_s: 0.0,
        data_wall_s: 0.0,
        config: cfg.clone(),
    })
}

fn evaluate_force(cfg: &SweepConfig, summaries: &[TrainSummary]) -> Result<SweepResult> {
    let devices = Devices::flex();
    let lab = open_dataset::<ForceSample>(&data_config(&cfg.lab, 0))?;
    let lab_test_set = splits(&lab, &DataConfig::default()).test;
    let lab_test: Vec<&ForceSample> = lab_test_set.iter().collect();
    let line = open_line::<ForceSample>(cfg)?;
    let line_all: Vec<&ForceSample> = line
        .as_ref()
        .map(|l| l.iter().collect())
        .unwrap_or_default();
    let mut points = Vec::new();
    let mut last = None;
    for s in summaries {
        let dir = model_dir(s)?;
        let (card, predictor) = load_force(dir, &devices)?;
        let lab_p = predictor.predict(&lab_test, 128)?;
        let line_p = predictor.predict(&line_all, 128)?;
        let lab_eval = ForceEval::of(&lab_test, &lab_p);
        let line_eval = (!line_all.is_empty()).then(|| ForceEval::of(&line_all, &line_p).pose);
        points.push(SweepPoint {
            size: cfg
                .sizes
                .get(points.len())
                .copied()
                .unwrap_or(card.dataset.train),
            train_samples: card.dataset.train,
            epochs: s.epochs,
            train_wall_s: s.wall_s,
            lab: lab_eval.pose,
            line: line_eval,
            lab_extra: [
                ("clamped_accuracy".to_string(), lab_eval.clamped_accuracy),
                (
                    "screw_out_accuracy".to_string(),
                    lab_eval.screw_out_accuracy,
                ),
            ]
            .into(),
            model_dir: dir.to_path_buf(),
        });
        last = Some((card, lab_p, line_p));
    }
    let (card, lab_p, line_p) = last.ok_or_else(|| Error::NotEnoughData {
        what: "sweep points".into(),
        needed: 1,
        found: 0,
    })?;
    let predicates_lab = force_predicate_scores(&lab_test, &lab_p).report(&card.thresholds)?;
    let predicates_line = if line_all.is_empty() {
        BTreeMap::new()
    } else {
        force_predicate_scores(&line_all, &line_p).report(&card.thresholds)?
    };
    Ok(SweepResult {
        table: SweepTable::C6,
        points,
        predicates_lab,
        predicates_line,
        thresholds: card.thresholds,
        lab_manifest_sha256: String::new(),
        line_manifest_sha256: None,
        lab_test_samples: lab_test.len(),
        lab_test_visible: lab_test.len(),
        line_samples: line_all.len(),
        wall_s: 0.0,
        data_wall_s: 0.0,
        config: cfg.clone(),
    })
}

/// One row of the paper's Table C.5 or C.6 (MAE columns absent in C.6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PaperRow {
    /// Training samples.
    pub samples: usize,
    /// Position RMSE (mm).
    pub position_rmse_mm: f64,
    /// Position MAE (mm).
    pub position_mae_mm: Option<f64>,
    /// Orientation RMSE (deg).
    pub orientation_rmse_deg: f64,
    /// Orientation MAE (deg).
    pub orientation_mae_deg: Option<f64>,
}

const fn row(samples: usize, pr: f64, pm: Option<f64>, or: f64, om: Option<f64>) -> PaperRow {
    PaperRow {
        samples,
        position_rmse_mm: pr,
        position_mae_mm: pm,
        orientation_rmse_deg: or,
        orientation_mae_deg: om,
    }
}

/// The paper's Table C.5: vision pose error under incremental training.
pub const PAPER_C5: [PaperRow; 5] = [
    row(1000, 8.78, Some(7.34), 5.39, Some(2.52)),
    row(2000, 3.81, Some(3.19), 3.60, Some(2.14)),
    row(3000, 2.53, Some(2.10), 2.68, Some(1.68)),
    row(4000, 1.71, Some(1.43), 2.12, Some(1.30)),
    row(5000, 1.19, Some(0.99), 1.13, Some(0.87)),
];

/// The paper's Table C.6: force pose error under incremental training. The paper prints the
/// second size as 2760, between 880 and 2640; the sizes are multiples of 880, so it is read
/// as 1760.
pub const PAPER_C6: [PaperRow; 5] = [
    row(880, 0.785, None, 0.323, None),
    row(1760, 0.595, None, 0.287, None),
    row(2640, 0.481, None, 0.276, None),
    row(3520, 0.442, None, 0.271, None),
    row(4400, 0.433, None, 0.268, None),
];
