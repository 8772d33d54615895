//! Training, calibrating and exporting the force network, and decoding its outputs.

use std::time::Instant;

use burn::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::json;
use unbolt_datasets::{
    ForceDataset, ForceSample, Misalignment, ModelStore, RunDir, RunState, ScrewClass, ScrewPose,
};

use crate::card::{
    Architecture, CARD_FORMAT, CARD_VERSION, DatasetRef, ModelCard, Normalisation,
    ResidualCovariance,
};
use crate::config::{ExperimentConfig, ForceConfig, ForceLossConfig};
use crate::data::{open_dataset, splits};
use crate::error::{Error, Result};
use crate::export::{load_safetensors, model_files, publish, safetensors_bytes, tensor_layout};
use crate::force::data::{FORCE_POSE_NAMES, ForceBatch, ForceBatcher, ForceNormalisation};
use crate::force::model::{ForceArch, ForceNet};
use crate::fusion::residual_covariance;
use crate::metrics::{PredicateScores, calibrate};
use crate::train_loop::{self, Devices, LoopOptions, Task, seeded_init};
use crate::vision::{
    PoseError, PoseErrorSummary, TrainSummary, bce_with_logits, pose_error, sigmoid, to_vec,
};

/// Raw steps at the start of a trace used as its sensor-bias baseline.
pub const FORCE_BASELINE_STEPS: usize = 5;

/// What the force network says about one trace.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ForcePrediction {
    /// Estimated misalignment at the start of the exploration.
    pub misalignment: Misalignment,
    /// Probability that the sleeve seated (`clamped`).
    pub p_clamped: f64,
    /// Probability that the screw is coming out (`disassembled`).
    pub p_screw_out: f64,
}

/// A misalignment in the screw-pose convention (the same `T · Ry · Rx · Rz`).
pub fn misalignment_pose(m: &Misalignment) -> ScrewPose {
    ScrewPose {
        x_m: m.dx_m,
        y_m: m.dy_m,
        z_m: m.dz_m,
        tilt_x_rad: m.tilt_x_rad,
        tilt_y_rad: m.tilt_y_rad,
        yaw_rad: m.yaw_rad,
    }
}

/// Error of an estimated misalignment against the label (yaw modulo the hexagon's 60°).
pub fn misalignment_error(estimate: &Misalignment, truth: &Misalignment) -> PoseError {
    pose_error(
        &misalignment_pose(estimate),
        &misalignment_pose(truth),
        ScrewClass::Hex,
    )
}

/// Runs a trained force network on traces, in batches.
#[derive(Debug)]
pub struct ForcePredictor {
    /// The network (inference mode).
    pub net: ForceNet,
    /// Its architecture.
    pub arch: ForceArch,
    /// Its normalisation.
    pub norm: ForceNormalisation,
    /// The device it runs on.
    pub device: Device,
}

impl ForcePredictor {
    /// Predicts every sample, `batch` at a time.
    pub fn predict(&self, samples: &[&ForceSample], batch: usize) -> Result<Vec<ForcePrediction>> {
        let mut out = Vec::with_capacity(samples.len());
        let steps = self.norm.steps();
        for chunk in samples.chunks(batch.max(1)) {
            let mut x = Vec::with_capacity(chunk.len() * steps * 6);
            for s in chunk {
                x.extend(self.norm.series(s)?);
            }
            let x =
                Tensor::<3>::from_data(TensorData::new(x, [chunk.len(), steps, 6]), &self.device);
            out.extend(self.predict_tensor(x)?);
        }
        Ok(out)
    }

    /// The raw output layer `[batch, outputs]` (row-major) on `batch` normalised series given
    /// flat (`batch × steps × 6`).
    pub fn forward_raw(&self, series: Vec<f32>, batch: usize) -> Result<Vec<f32>> {
        let steps = self.norm.steps();
        to_vec(self.net.forward(Tensor::<3>::from_data(
            TensorData::new(series, [batch, steps, 6]),
            &self.device,
        )))
    }

    /// Predicts normalised series `[batch, steps, 6]`.
    pub fn predict_tensor(&self, wrench: Tensor<3>) -> Result<Vec<ForcePrediction>> {
        let out = self.net.forward(wrench);
        let [b, width] = out.dims();
        let v = to_vec(out)?;
        let pose = self.arch.head("pose").map_or(0, |h| h.start);
        let clamped = self.arch.head("clamped").map_or(0, |h| h.start);
        let screw_out = self.arch.head("screw_out").map_or(0, |h| h.start);
        Ok((0..b)
            .map(|i| {
                let row = &v[i * width..(i + 1) * width];
                ForcePrediction {
                    misalignment: self.norm.decode(&row[pose..]),
                    p_clamped: sigmoid(row[clamped]),
                    p_screw_out: sigmoid(row[screw_out]),
                }
            })
            .collect())
    }
}

/// The force loss of a batch: MSE on the encoded pose, binary cross-entropy on the flags.
///
/// # Shapes
/// - `out`: `[batch, arch.outputs()]`; the batch's tensors as in [`ForceBatch`].
/// - returns `[1]`.
pub fn force_loss(
    out: Tensor<2>,
    batch: &ForceBatch,
    arch: &ForceArch,
    w: &ForceLossConfig,
) -> Result<Tensor<1>> {
    let head = |name: &str| -> Result<Tensor<2>> {
        let h = arch.head(name).ok_or_else(|| Error::InvalidConfig {
            key: "model".into(),
            reason: format!("the architecture has no `{name}` head"),
        })?;
        Ok(out.clone().narrow(1, h.start, h.len))
    };
    let pose = (head("pose")? - batch.pose.clone()).square().mean();
    let flags = bce_with_logits(
        Tensor::cat(vec![head("clamped")?, head("screw_out")?], 1),
        batch.flags.clone(),
    );
    Ok(pose.mul_scalar(w.pose) + flags.mul_scalar(w.flags))
}

/// Accuracy figures of force predictions against labels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ForceEval {
    /// Misalignment errors.
    pub pose: PoseErrorSummary,
    /// Accuracy of `clamped` at 0.5.
    pub clamped_accuracy: f64,
    /// Accuracy of `screw_out` at 0.5.
    pub screw_out_accuracy: f64,
}

impl ForceEval {
    /// Compares predictions with the samples' labels.
    pub fn of(samples: &[&ForceSample], preds: &[ForcePrediction]) -> Self {
        let errors: Vec<PoseError> = samples
            .iter()
            .zip(preds)
            .map(|(s, p)| misalignment_error(&p.misalignment, &s.labels.misalignment))
            .collect();
        let n = samples.len().max(1) as f64;
        let acc = |f: &dyn Fn(&ForceSample, &ForcePrediction) -> bool| {
            samples.iter().zip(preds).filter(|(s, p)| f(s, p)).count() as f64 / n
        };
        Self {
            pose: PoseErrorSummary::of(&errors),
            clamped_accuracy: acc(&|s, p| (p.p_clamped >= 0.5) == s.labels.seated),
            screw_out_accuracy: acc(&|s, p| (p.p_screw_out >= 0.5) == s.labels.screw_out),
        }
    }
}

/// φ and labels of the force-side predicates.
pub fn force_predicate_scores(
    samples: &[&ForceSample],
    preds: &[ForcePrediction],
) -> PredicateScores {
    let mut scores = PredicateScores::default();
    for (s, p) in samples.iter().zip(preds) {
        scores.push("clamped", p.p_clamped, s.labels.seated);
        scores.push("disassembled", p.p_screw_out, s.labels.screw_out);
    }
    scores
}

/// Residual covariance of the force misalignment (x, y, z, tilt_x, tilt_y, yaw).
pub fn force_residual_covariance(
    samples: &[&ForceSample],
    preds: &[ForcePrediction],
) -> Result<ResidualCovariance> {
    let mut est = Vec::new();
    let mut truth = Vec::new();
    for (s, p) in samples.iter().zip(preds) {
        let t = s.labels.misalignment;
        let e = misalignment_error(&p.misalignment, &t);
        truth.push(vec![
            t.dx_m,
            t.dy_m,
            t.dz_m,
            t.tilt_x_rad,
            t.tilt_y_rad,
            t.yaw_rad,
        ]);
        est.push(vec![
            p.misalignment.dx_m,
            p.misalignment.dy_m,
            p.misalignment.dz_m,
            p.misalignment.tilt_x_rad,
            p.misalignment.tilt_y_rad,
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

struct ForceTask<'a> {
    train: &'a ForceDataset,
    val: &'a ForceDataset,
    batcher: ForceBatcher,
    arch: ForceArch,
    weights: ForceLossConfig,
}

impl Task for ForceTask<'_> {
    type Net = ForceNet;

    fn train_len(&self) -> usize {
        self.train.len()
    }

    fn loss(
        &self,
        net: &ForceNet,
        indices: &[usize],
        _epoch_seed: u64,
        device: &Device,
    ) -> Result<Tensor<1>> {
        let items: Vec<&ForceSample> = indices
            .iter()
            .map(|&i| {
                self.train.sample(i).ok_or_else(|| Error::NotEnoughData {
                    what: "training sample index".into(),
                    needed: i + 1,
                    found: self.train.len(),
                })
            })
            .collect::<Result<_>>()?;
        let batch = self.batcher.try_batch(&items, device)?;
        let out = net.forward(batch.wrench.clone());
        force_loss(out, &batch, &self.arch, &self.weights)
    }

    fn metric_names(&self) -> Vec<String> {
        [
            "val_pos_rmse_mm",
            "val_ori_rmse_deg",
            "val_yaw_rmse_deg",
            "val_clamped_acc",
            "val_screw_out_acc",
        ]
        .map(String::from)
        .to_vec()
    }

    fn validate(&self, net: &ForceNet, device: &Device) -> Result<Vec<f64>> {
        let predictor = ForcePredictor {
            net: net.clone(),
            arch: self.arch.clone(),
            norm: self.batcher.norm.clone(),
            device: device.clone(),
        };
        let samples: Vec<&ForceSample> = self.val.iter().collect();
        let preds = predictor.predict(&samples, 128)?;
        let e = ForceEval::of(&samples, &preds);
        Ok(vec![
            e.pose.position_rmse_mm,
            e.pose.orientation_rmse_deg,
            e.pose.yaw_rmse_deg,
            e.clamped_accuracy,
            e.screw_out_accuracy,
        ])
    }
}

/// Trains the force network as `cfg` says, under `run_dir`, then calibrates and exports it.
pub fn train_force(
    cfg: &ForceConfig,
    run_dir: &std::path::Path,
    options: &LoopOptions,
) -> Result<TrainSummary> {
    let started = Instant::now();
    let resolved = cfg.to_toml()?;
    let (run, state) = RunDir::open(run_dir, &resolved)?;
    if state == RunState::Finished {
        tracing::info!(run = %run_dir.display(), "already finished; not modified");
        return serde_json::from_value(run.summary()?)
            .map_err(|e| Error::model(run_dir.join("summary.json"), e));
    }
    let set = open_dataset::<ForceSample>(&cfg.data)?;
    let parts = splits(&set, &cfg.data);
    let devices = Devices::flex();
    let previous = cfg
        .init_from
        .as_ref()
        .map(|dir| model_files(dir))
        .transpose()?;
    let (arch, norm) = match &previous {
        Some((card, _)) => match (&card.architecture, &card.normalisation) {
            (Architecture::Force(a), Normalisation::Force(n)) => (a.clone(), n.clone()),
            _ => {
                return Err(Error::model(
                    cfg.init_from.clone().unwrap_or_default(),
                    "init_from names a model that is not a force network",
                ));
            }
        },
        None => {
            let train_s: Vec<&ForceSample> = parts.train.iter().collect();
            let norm = ForceNormalisation::measure(&train_s, cfg.model.pool, FORCE_BASELINE_STEPS)?;
            let arch = ForceArch::new(
                norm.steps(),
                cfg.model.pool,
                cfg.model.lstm_hidden,
                cfg.model.hidden,
                FORCE_POSE_NAMES.map(String::from).to_vec(),
            )?;
            (arch, norm)
        }
    };
    let mut net = seeded_init(&devices.train, cfg.train.seed, || arch.init(&devices.train));
    if let Some((_, weights)) = &previous {
        net = load_safetensors(net, weights)?;
    }
    let task = ForceTask {
        train: &parts.train,
        val: &parts.val,
        batcher: ForceBatcher { norm: norm.clone() },
        arch: arch.clone(),
        weights: cfg.loss.clone(),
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
    let predictor = ForcePredictor {
        net: outcome.net.valid(),
        arch: arch.clone(),
        norm: norm.clone(),
        device: devices.eval.clone(),
    };
    let val_s: Vec<&ForceSample> = parts.val.iter().collect();
    let test_s: Vec<&ForceSample> = parts.test.iter().collect();
    let val_p = predictor.predict(&val_s, 128)?;
    let test_p = predictor.predict(&test_s, 128)?;
    let (thresholds, calibration) = calibrate(&force_predicate_scores(&val_s, &val_p))?;
    let metrics = json!({
        "val": ForceEval::of(&val_s, &val_p),
        "test": ForceEval::of(&test_s, &test_p),
        "test_predicates": force_predicate_scores(&test_s, &test_p).report(&thresholds)?,
    });
    let card = ModelCard {
        format: CARD_FORMAT.into(),
        card_version: CARD_VERSION,
        family: cfg.export.family_or("force").to_string(),
        version: String::new(),
        producer: format!("unbolt-predicates {}", env!("CARGO_PKG_VERSION")),
        architecture: Architecture::Force(arch),
        normalisation: Normalisation::Force(norm),
        tensors: tensor_layout(vec![
            "lstm: burn keeps one Linear pair per gate, lstm.{input,forget,cell,output}_gate.\
             {input,hidden}_transform.{weight,bias} ([hidden, in] / [hidden, hidden] after the \
             PyTorch transpose, both with bias); i = σ(·), f = σ(·), g = tanh(·) (cell gate), \
             o = σ(·); c' = f·c + i·g, h' = o·tanh(c'); PyTorch's weight_ih_l0 is the row \
             concatenation in the order input, forget, cell, output, and bias_ih_l0 + \
             bias_hh_l0 the sum of the gate biases"
                .into(),
            "the network reads the last hidden state after the whole (pooled) series; \
             initial state zero"
                .into(),
            "the input is the trace minus the mean of its first baseline_steps samples, \
             averaged over pool samples per step, then standardised per channel"
                .into(),
        ]),
        thresholds,
        calibration,
        residual_covariance: force_residual_covariance(&val_s, &val_p)?,
        familiarity: None,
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
    let model_dir = publish(
        &ModelStore::new(&cfg.export.models),
        card,
        &weights,
        cfg.export.promote,
    )?;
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
