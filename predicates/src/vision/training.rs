//! Training, calibrating and exporting the vision network.

use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::*;
use burn::tensor::activation::{log_sigmoid, log_softmax};
use serde_json::json;
use unbolt_datasets::{
    ModelStore, RunDir, RunState, RustLevel, ScrewClass, VisionDataset, VisionSample,
};

use crate::card::{
    Architecture, CARD_FORMAT, CARD_VERSION, DatasetRef, Familiarity, ModelCard, Normalisation,
    ResidualCovariance,
};
use crate::config::{ExperimentConfig, VisionConfig, VisionLossConfig};
use crate::data::{hash64, open_dataset, splits};
use crate::error::{Error, Result};
use crate::export::{load_safetensors, model_files, publish, safetensors_bytes, tensor_layout};
use crate::fusion::residual_covariance;
use crate::metrics::{PredicateScores, calibrate};
use crate::table::{exist_sleeve, target_match};
use crate::train_loop::{self, Devices, LoopOptions, Task, seeded_init};
use crate::vision::data::{Flip, VisionBatch, VisionBatcher, VisionNormalisation};
use crate::vision::inference::{
    PoseErrorSummary, VisionPrediction, VisionPredictor, argmax, pose_error,
};
use crate::vision::model::{VisionArch, VisionNet};

/// What a finished (or interrupted) training run reports.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainSummary {
    /// The run directory.
    pub run_dir: PathBuf,
    /// The exported model directory (absent if the run was interrupted).
    pub model_dir: Option<PathBuf>,
    /// Epochs completed.
    pub epochs: usize,
    /// Whether every configured epoch ran.
    pub complete: bool,
    /// Wall time of this invocation (s).
    pub wall_s: f64,
    /// Final metrics (validation and test), as in the card.
    pub metrics: serde_json::Value,
}

/// The vision loss of a batch: weighted MSE on the normalised pose (masked where the pose is
/// not observable), cross-entropy on class and rust, binary cross-entropy on the flags.
///
/// # Shapes
/// - `heads`: `[batch, arch.outputs()]`; the batch's tensors as in [`VisionBatch`].
/// - returns `[1]`.
pub fn vision_loss(
    heads: Tensor<2>,
    batch: &VisionBatch,
    arch: &VisionArch,
    w: &VisionLossConfig,
) -> Result<Tensor<1>> {
    let head = |name: &str| -> Result<Tensor<2>> {
        let h = arch.head(name).ok_or_else(|| Error::InvalidConfig {
            key: "model".into(),
            reason: format!("the architecture has no `{name}` head"),
        })?;
        Ok(heads.clone().narrow(1, h.start, h.len))
    };
    let mask = batch.pose_mask.clone();
    let observed = mask.clone().sum().add_scalar(1e-6);
    let masked_mse = |pred: Tensor<2>, target: Tensor<2>| {
        let cols = target.dims()[1] as f64;
        ((pred - target).square() * mask.clone())
            .sum()
            .div(observed.clone().mul_scalar(cols))
    };
    let ce = |logits: Tensor<2>, onehot: Tensor<2>| {
        (log_softmax(logits, 1) * onehot).sum_dim(1).mean().neg()
    };
    let position = masked_mse(head("position")?, batch.position.clone());
    let orientation = masked_mse(head("orientation")?, batch.orientation.clone());
    let class = ce(head("class")?, batch.class.clone());
    let rust = ce(head("rust")?, batch.rust.clone());
    let flag_logits = Tensor::cat(
        vec![head("obstacle")?, head("aligned")?, head("pattern")?],
        1,
    );
    let flags = bce_with_logits(flag_logits, batch.flags.clone());
    Ok(position.mul_scalar(w.position)
        + orientation.mul_scalar(w.orientation)
        + class.mul_scalar(w.class)
        + rust.mul_scalar(w.rust)
        + flags.mul_scalar(w.flags))
}

/// Mean binary cross-entropy of logits against 0/1 targets, −[y log σ(x) + (1 − y) log σ(−x)].
///
/// # Shapes
/// - `logits`, `targets`: `[batch, n]` → `[1]`.
pub fn bce_with_logits(logits: Tensor<2>, targets: Tensor<2>) -> Tensor<1> {
    let pos = log_sigmoid(logits.clone()) * targets.clone();
    let neg = log_sigmoid(logits.neg()) * targets.neg().add_scalar(1.0);
    (pos + neg).mean().neg()
}

struct VisionTask<'a> {
    train: &'a VisionDataset,
    val: &'a VisionDataset,
    batcher: VisionBatcher,
    arch: VisionArch,
    weights: VisionLossConfig,
    flips: bool,
}

impl Task for VisionTask<'_> {
    type Net = VisionNet;

    fn train_len(&self) -> usize {
        self.train.len()
    }

    fn loss(
        &self,
        net: &VisionNet,
        indices: &[usize],
        epoch_seed: u64,
        device: &Device,
    ) -> Result<Tensor<1>> {
        let items = pick(self.train, indices)?;
        let flips: Vec<Flip> = if self.flips {
            indices
                .iter()
                .map(|&i| Flip::from_bits(hash64(epoch_seed, &i.to_string())))
                .collect()
        } else {
            vec![Flip::NONE; indices.len()]
        };
        let batch = self.batcher.try_batch_flipped(&items, &flips, device)?;
        let out = net.forward(batch.images.clone());
        vision_loss(out.heads, &batch, &self.arch, &self.weights)
    }

    fn metric_names(&self) -> Vec<String> {
        [
            "val_pos_rmse_mm",
            "val_ori_rmse_deg",
            "val_yaw_rmse_deg",
            "val_class_acc",
            "val_rust_acc",
        ]
        .map(String::from)
        .to_vec()
    }

    fn validate(&self, net: &VisionNet, device: &Device) -> Result<Vec<f64>> {
        let predictor = VisionPredictor {
            net: net.clone(),
            arch: self.arch.clone(),
            norm: self.batcher.norm.clone(),
            device: device.clone(),
        };
        let samples: Vec<&VisionSample> = self.val.iter().collect();
        let preds = predictor.predict(&samples, 64)?;
        let e = VisionEval::of(&samples, &preds);
        Ok(vec![
            e.pose.position_rmse_mm,
            e.pose.orientation_rmse_deg,
            e.pose.yaw_rmse_deg,
            e.class_accuracy,
            e.rust_accuracy,
        ])
    }
}

fn pick<'a>(set: &'a VisionDataset, indices: &[usize]) -> Result<Vec<&'a VisionSample>> {
    indices
        .iter()
        .map(|&i| {
            set.sample(i).ok_or_else(|| Error::NotEnoughData {
                what: "training sample index".into(),
                needed: i + 1,
                found: set.len(),
            })
        })
        .collect()
}

/// Accuracy figures of vision predictions against labels.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VisionEval {
    /// Pose errors over the samples whose pattern is visible.
    pub pose: PoseErrorSummary,
    /// Pose errors over every sample.
    pub pose_all: PoseErrorSummary,
    /// Screw-class accuracy.
    pub class_accuracy: f64,
    /// Rust-level accuracy.
    pub rust_accuracy: f64,
}

impl VisionEval {
    /// Compares predictions with the samples' labels.
    pub fn of(samples: &[&VisionSample], preds: &[VisionPrediction]) -> Self {
        let mut visible = Vec::new();
        let mut all = Vec::new();
        let mut class_ok = 0usize;
        let mut rust_ok = 0usize;
        for (s, p) in samples.iter().zip(preds) {
            let e = pose_error(&p.pose, &s.labels.pose, s.labels.class);
            all.push(e);
            if s.labels.pattern_visible {
                visible.push(e);
            }
            class_ok += usize::from(argmax(&p.class_probs) == s.labels.class.index());
            rust_ok += usize::from(argmax(&p.rust_probs) == s.labels.rust.index());
        }
        let n = samples.len().max(1) as f64;
        Self {
            pose: PoseErrorSummary::of(&visible),
            pose_all: PoseErrorSummary::of(&all),
            class_accuracy: class_ok as f64 / n,
            rust_accuracy: rust_ok as f64 / n,
        }
    }
}

/// Seed of the simulated sleeve inventories that score `target_match` and `exist_sleeve`.
const INVENTORY_SEED: u64 = 0x736c_6565_7665;

/// The mounted sleeve and the magazine of sleeves for a sample, drawn from its id: a third of
/// the time the mounted sleeve is the right one, the magazine holds three of the six sleeves.
pub fn simulated_inventory(sample_id: &str) -> (usize, Vec<usize>) {
    let h = hash64(INVENTORY_SEED, sample_id);
    let mounted = (h % 6) as usize;
    let mut magazine: Vec<usize> = (0..6).collect();
    let mut state = h >> 8;
    for i in (1..6).rev() {
        let j = (state % (i as u64 + 1)) as usize;
        magazine.swap(i, j);
        state /= i as u64 + 1;
    }
    magazine.truncate(3);
    (mounted, magazine)
}

/// φ and labels of every vision-side predicate over some samples.
pub fn vision_predicate_scores(
    samples: &[&VisionSample],
    preds: &[VisionPrediction],
    familiarity: &Familiarity,
    familiar_label: impl Fn(&VisionSample) -> bool,
) -> PredicateScores {
    let sleeves: Vec<usize> = ScrewClass::ALL
        .iter()
        .map(|c| {
            ScrewClass::ALL
                .iter()
                .position(|d| d.sleeve() == c.sleeve())
                .unwrap_or(0)
        })
        .collect();
    let mut scores = PredicateScores::default();
    for (s, p) in samples.iter().zip(preds) {
        let l = &s.labels;
        let (mounted, magazine) = simulated_inventory(&s.sample_id);
        let truth_sleeve = sleeves[l.class.index()];
        let best = argmax(&p.class_probs);
        scores.push("pattern", p.p_pattern, l.pattern_visible);
        scores.push("target_aim", p.p_aligned, l.aligned);
        scores.push(
            "complete_recognize",
            p.class_probs[best],
            best == l.class.index(),
        );
        scores.push(
            "target_rust",
            p.rust_probs[RustLevel::Severe.index()],
            l.rust == RustLevel::Severe,
        );
        scores.push("target_clear", 1.0 - p.p_obstacle, !l.obstructed);
        scores.push(
            "target_match",
            target_match(&p.class_probs, &sleeves, &mounted),
            truth_sleeve == mounted,
        );
        scores.push(
            "exist_sleeve",
            exist_sleeve(&p.class_probs, &sleeves, &magazine),
            magazine.contains(&truth_sleeve),
        );
        scores.push(
            "familiar_scenes",
            familiarity.familiarity(&p.features),
            familiar_label(s),
        );
    }
    scores
}

/// Residual covariance of the vision pose (x, y, z, tilt_x, tilt_y, yaw) on some samples.
pub fn vision_residual_covariance(
    samples: &[&VisionSample],
    preds: &[VisionPrediction],
) -> Result<ResidualCovariance> {
    let mut est = Vec::new();
    let mut truth = Vec::new();
    for (s, p) in samples.iter().zip(preds) {
        if !s.labels.pattern_visible {
            continue;
        }
        let e = pose_error(&p.pose, &s.labels.pose, s.labels.class);
        let t = s.labels.pose;
        truth.push(vec![
            t.x_m,
            t.y_m,
            t.z_m,
            t.tilt_x_rad,
            t.tilt_y_rad,
            t.yaw_rad,
        ]);
        est.push(vec![
            t.x_m + e.position_m[0],
            t.y_m + e.position_m[1],
            t.z_m + e.position_m[2],
            p.pose.tilt_x_rad,
            p.pose.tilt_y_rad,
            t.yaw_rad + e.yaw_rad,
        ]);
    }
    Ok(ResidualCovariance {
        components: ["x", "y", "z", "tilt_x", "tilt_y", "yaw"]
            .map(String::from)
            .to_vec(),
        matrix: residual_covariance(&est, &truth)?,
        samples: est.len(),
    })
}

/// Trains the vision network as `cfg` says, under the run directory `run_dir`, then
/// calibrates the thresholds on the validation split and exports the model.
pub fn train_vision(
    cfg: &VisionConfig,
    run_dir: &std::path::Path,
    options: &LoopOptions,
) -> Result<TrainSummary> {
    let started = Instant::now();
    let resolved = cfg.to_toml()?;
    let (run, state) = RunDir::open(run_dir, &resolved)?;
    if state == RunState::Finished {
        tracing::info!(run = %run_dir.display(), "already finished; not modified");
        let summary = run.summary()?;
        return serde_json::from_value(summary)
            .map_err(|e| Error::model(run_dir.join("summary.json"), e));
    }
    let set = open_dataset::<VisionSample>(&cfg.data)?;
    let parts = splits(&set, &cfg.data);
    let devices = Devices::flex();

    let previous = cfg
        .init_from
        .as_ref()
        .map(|dir| model_files(dir))
        .transpose()?;
    let (arch, norm) = match &previous {
        Some((card, _)) => match (&card.architecture, &card.normalisation) {
            (Architecture::Vision(a), Normalisation::Vision(n)) => (a.clone(), n.clone()),
            _ => {
                return Err(Error::model(
                    cfg.init_from.clone().unwrap_or_default(),
                    "init_from names a model that is not a vision network",
                ));
            }
        },
        None => {
            let train_s: Vec<&VisionSample> = parts.train.iter().collect();
            let norm = VisionNormalisation::measure(&train_s, cfg.model.input_size)?;
            let arch = VisionArch::new(
                norm.input_size,
                cfg.model.width,
                &cfg.model.blocks,
                cfg.model.hidden,
                ScrewClass::COUNT,
                cfg.model.coord_channels,
            )?;
            (arch, norm)
        }
    };
    let mut net = seeded_init(&devices.train, cfg.train.seed, || arch.init(&devices.train));
    if let Some((_, weights)) = &previous {
        net = load_safetensors(net, weights)?;
    }
    let task = VisionTask {
        train: &parts.train,
        val: &parts.val,
        batcher: VisionBatcher { norm: norm.clone() },
        arch: arch.clone(),
        weights: cfg.loss.clone(),
        flips: cfg.augment.flips,
    };
    let outcome = train_loop::run(&task, net, &cfg.train, &run, &devices, options)?;
    if !outcome.complete {
        return Ok(TrainSummary {
            run_dir: run_dir.to_path_buf(),
            model_dir: None,
            epochs: outcome.epochs_done,
            complete: false,
            wall_s: started.elapsed().as_secs_f64(),
            metrics: json!({}),
        });
    }

    let net = outcome.net.valid();
    let predictor = VisionPredictor {
        net,
        arch: arch.clone(),
        norm: norm.clone(),
        device: devices.eval.clone(),
    };
    let train_s: Vec<&VisionSample> = parts.train.iter().collect();
    let val_s: Vec<&VisionSample> = parts.val.iter().collect();
    let test_s: Vec<&VisionSample> = parts.test.iter().collect();
    let train_p = predictor.predict(&train_s, 64)?;
    let val_p = predictor.predict(&val_s, 64)?;
    let test_p = predictor.predict(&test_s, 64)?;
    let familiarity = Familiarity::measure(
        &train_p
            .iter()
            .map(|p| p.features.clone())
            .collect::<Vec<_>>(),
    )?;
    let train_distribution = train_s
        .first()
        .and_then(|s| s.params.as_ref())
        .map(|p| p.distribution);
    let familiar =
        |s: &VisionSample| s.params.as_ref().map(|p| p.distribution) == train_distribution;
    let val_scores = vision_predicate_scores(&val_s, &val_p, &familiarity, familiar);
    let (thresholds, calibration) = calibrate(&val_scores)?;
    let test_scores = vision_predicate_scores(&test_s, &test_p, &familiarity, familiar);
    let val_eval = VisionEval::of(&val_s, &val_p);
    let test_eval = VisionEval::of(&test_s, &test_p);
    let metrics = json!({
        "val": val_eval,
        "test": test_eval,
        "test_predicates": test_scores.report(&thresholds)?,
    });
    let card = ModelCard {
        format: CARD_FORMAT.into(),
        card_version: CARD_VERSION,
        family: cfg.export.family_or("vision").to_string(),
        version: String::new(),
        producer: format!("unbolt-predicates {}", env!("CARGO_PKG_VERSION")),
        architecture: Architecture::Vision(arch),
        normalisation: Normalisation::Vision(norm),
        tensors: tensor_layout(vec![
            "the input is the normalised RGB image; with coord_channels the network appends \
             x and y pixel-centre coordinates in [-1, 1] as channels 3 and 4 before the stem"
                .into(),
            "head.weight rows follow architecture.heads; position and tilt outputs are \
             normalised (see normalisation), yaw = atan2(sin, cos) / n with n = 2π / the \
             predicted class's yaw period"
                .into(),
        ]),
        thresholds,
        calibration,
        residual_covariance: vision_residual_covariance(&val_s, &val_p)?,
        familiarity: Some(familiarity),
        dataset: DatasetRef {
            dir: set
                .dir()
                .map(|d| d.display().to_string())
                .unwrap_or_default(),
            manifest_sha256: set.manifest_sha256().to_string(),
            train: parts.train.len(),
            val: parts.val.len(),
            test: parts.test.len(),
        },
        metrics: metrics.clone(),
        config: serde_json::to_value(cfg).map_err(|e| Error::InvalidConfig {
            key: "<config>".into(),
            reason: e.to_string(),
        })?,
        init_from: cfg.init_from.as_ref().map(|p| p.display().to_string()),
    };
    let weights = safetensors_bytes(&predictor.net)?;
    let store = ModelStore::new(&cfg.export.models);
    let model_dir = publish(&store, card, &weights, cfg.export.promote)?;
    let summary = TrainSummary {
        run_dir: run_dir.to_path_buf(),
        model_dir: Some(model_dir),
        epochs: outcome.epochs_done,
        complete: true,
        wall_s: started.elapsed().as_secs_f64(),
        metrics,
    };
    run.finish(
        &serde_json::to_value(&summary).map_err(|e| Error::InvalidConfig {
            key: "summary".into(),
            reason: e.to_string(),
        })?,
    )?;
    Ok(summary)
}
