//! KINN training: targets by FK of in-limit configurations, the encoder through the
//! differentiable decoder, Adam with warm-up and cosine decay, one checkpoint and one metrics row
//! per epoch, resumable, deterministic in the seed.

use std::ops::ControlFlow;
use std::time::Instant;

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Bytes, Device, Tensor, TensorData};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use unbolt_kinematics::Pose;
use unbolt_kinematics::Robot;
use unbolt_store::{RunDir, StepTimes, time_steps, write_atomic};

use crate::accuracy::Accuracy;
use crate::config::KinnConfig;
use crate::decoder::FrameBatch;
use crate::error::{Error, Result};
use crate::inference::KinnModel;
use crate::model::Mlp;
use crate::objective::{BatchTensors, Objective};
use crate::targets::{Target, sample_targets};
use unbolt_cards::kinn::MlpSpec;
use unbolt_cards::kinn::{Encoder, Head, Normalisation};
use unbolt_cards::kinn::{FrameKind, TargetFrame};
use unbolt_cards::kinn::{weights_from_safetensors, weights_to_safetensors};
use unbolt_store::seed;

/// Seed streams of a training run (each random choice draws from its own).
mod stream {
    pub const NORMALISATION: u64 = 1;
    pub const VALIDATION: u64 = 2;
    pub const POOL: u64 = 3;
    pub const INIT: u64 = 4;
    pub const EPOCH: u64 = 1 << 20;
    pub const FRESH: u64 = 1 << 40;
}

const METRICS_HEADER: &str = "epoch,step,lr,loss,val_success_coarse,val_success_fine,\
val_success_exact,val_pos_p50_mm,val_pos_p99_mm,val_ori_p50_deg,val_ori_p99_deg,train_wall_s";
const MODEL_EXT: &str = "model.safetensors";
const OPTIM_EXT: &str = "optim.bpk";

/// What one epoch produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 0-based epoch.
    pub epoch: usize,
    /// Global steps done.
    pub step: usize,
    /// Learning rate of the epoch's last step.
    pub lr: f64,
    /// Mean training loss over the epoch.
    pub loss: f64,
    /// Raw network accuracy on the held-out targets.
    pub validation: Accuracy,
    /// Training wall time so far (every invocation of the run), seconds.
    pub train_wall_s: f64,
}

impl EpochRecord {
    fn csv_row(&self) -> String {
        let mm = |v: Option<f64>| v.map_or("inf".to_string(), |x| format!("{:.6}", x * 1e3));
        let deg =
            |v: Option<f64>| v.map_or("inf".to_string(), |x| format!("{:.6}", x.to_degrees()));
        let v = &self.validation;
        format!(
            // The loss in full (shortest round-trip digits): a run resumed after its last
            // epoch reports it from this row, as the uninterrupted run reports it.
            "{},{},{:.3e},{:e},{:.6},{:.6},{:.6},{},{},{},{},{:.3}",
            self.epoch,
            self.step,
            self.lr,
            self.loss,
            v.success_coarse,
            v.success_fine,
            v.success_exact,
            mm(v.position_p50_m),
            mm(v.position_p99_m),
            deg(v.orientation_p50_rad),
            deg(v.orientation_p99_rad),
            self.train_wall_s
        )
    }
}

/// Receives training progress.
pub trait TrainObserver {
    /// After every optimiser step (global step, total steps).
    fn step(&mut self, _step: usize, _total: usize) {}
    /// After every epoch; `Break` stops the run there (it stays resumable).
    fn epoch(&mut self, _record: &EpochRecord) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// An observer that ignores everything.
pub struct Quiet;
impl TrainObserver for Quiet {}

/// A finished training run.
#[derive(Debug, Clone)]
pub struct Trained {
    /// The trained model, ready for inference.
    pub model: KinnModel,
    /// Its weights in burn's layout, per layer.
    pub weights: Vec<(Vec<f32>, Vec<f32>)>,
    /// The run's figures.
    pub summary: TrainSummary,
    /// The input encoding it was trained with (normalisation included).
    pub encoder: Encoder,
}

/// Figures of a finished run (written to `summary.json` and the model card).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainSummary {
    /// Scenario name.
    pub scenario: String,
    /// Epochs trained.
    pub epochs: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// Trainable parameters.
    pub parameters: usize,
    /// Wall time spent training, every invocation together (target sampling included), seconds.
    pub train_wall_s: f64,
    /// Mean loss of the last epoch.
    pub final_loss: f64,
    /// Raw accuracy on the held-out targets after the last epoch.
    pub validation: Accuracy,
    /// Epochs that were already done when this invocation started (0 unless resumed).
    pub resumed_from_epoch: usize,
}

/// How a call to [`train`] ended.
#[derive(Debug, Clone)]
pub enum TrainOutcome {
    /// Every epoch is done.
    Finished(Box<Trained>),
    /// The observer stopped the run after `epochs_done` epochs; call [`train`] again to resume.
    Interrupted {
        /// Epochs completed so far.
        epochs_done: usize,
    },
}

/// The data side of a run: normalisation, validation targets, the target pool.
pub(crate) struct Data {
    pub(crate) encoder: Encoder,
    pub(crate) validation: Vec<Target>,
    pool: Option<Rows>,
}

/// Pre-computed network inputs and target frames of a set of targets.
struct Rows {
    inputs: Vec<f32>,
    frames: Vec<f32>,
    len: usize,
}

/// Floats per target row: the target in the network's frame (three rotation columns and the
/// origin), its world floor position, and the planar shift `[x, y, cos h, sin h]`.
const FRAME_ROW: usize = 12 + 2 + 4;

impl Rows {
    fn new(poses: &[Pose], encoder: &Encoder) -> Self {
        let mut inputs = Vec::with_capacity(poses.len() * encoder.width());
        let mut frames = Vec::with_capacity(poses.len() * FRAME_ROW);
        for pose in poses {
            let (shifted, shift) = encoder.encode_into(pose, &mut inputs);
            frames.extend(frame_row(&shifted));
            let t = pose.translation.vector;
            frames.extend([t.x as f32, t.y as f32]);
            frames.extend(TargetFrame::planar_row(&shift));
        }
        Self {
            inputs,
            frames,
            len: poses.len(),
        }
    }

    fn gather(&self, indices: &[usize], n_in: usize) -> (Vec<f32>, Vec<f32>) {
        let mut inputs = Vec::with_capacity(indices.len() * n_in);
        let mut frames = Vec::with_capacity(indices.len() * FRAME_ROW);
        for &i in indices {
            inputs.extend_from_slice(&self.inputs[i * n_in..(i + 1) * n_in]);
            frames.extend_from_slice(&self.frames[i * FRAME_ROW..(i + 1) * FRAME_ROW]);
        }
        (inputs, frames)
    }
}

/// `[x | y | z | p]` of a pose's rotation columns and origin.
fn frame_row(pose: &Pose) -> [f32; 12] {
    let m = pose.rotation.to_rotation_matrix();
    let m = m.matrix();
    let t = pose.translation.vector;
    let mut out = [0.0f32; 12];
    for c in 0..3 {
        for r in 0..3 {
            out[3 * c + r] = m[(r, c)] as f32;
        }
    }
    out[9..].copy_from_slice(&[t.x as f32, t.y as f32, t.z as f32]);
    out
}

fn batch_tensors(inputs: Vec<f32>, frames: Vec<f32>, n_in: usize, device: &Device) -> BatchTensors {
    let n = frames.len() / FRAME_ROW;
    let f = Tensor::<2>::from_data(TensorData::new(frames, [n, FRAME_ROW]), device);
    let target = FrameBatch {
        x: f.clone().narrow(1, 0, 3),
        y: f.clone().narrow(1, 3, 3),
        z: f.clone().narrow(1, 6, 3),
        p: f.clone().narrow(1, 9, 3),
    };
    BatchTensors {
        inputs: Tensor::from_data(TensorData::new(inputs, [n, n_in]), device),
        target_xy: f.clone().narrow(1, 12, 2),
        planar: f.narrow(1, 14, 4),
        target,
    }
}

impl Data {
    /// Training batch `step` of `size` targets: drawn with replacement from the pool, or fresh
    /// targets when the run has no pool.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn batch(
        &self,
        cfg: &KinnConfig,
        robot: &Robot,
        rng: &mut StdRng,
        step: usize,
        size: usize,
        n_in: usize,
        device: &Device,
    ) -> Result<BatchTensors> {
        let (inputs, frames) = match &self.pool {
            Some(pool) => {
                let idx: Vec<usize> = (0..size).map(|_| rng.random_range(0..pool.len)).collect();
                pool.gather(&idx, n_in)
            }
            None => {
                let targets = sample_targets(
                    robot,
                    &cfg.targets,
                    size,
                    seed::stream(cfg.seed, stream::FRESH + step as u64),
                )?;
                let poses: Vec<Pose> = targets.iter().map(|t| t.pose).collect();
                let r = Rows::new(&poses, &self.encoder);
                (r.inputs, r.frames)
            }
        };
        Ok(batch_tensors(inputs, frames, n_in, device))
    }

    fn new(cfg: &KinnConfig) -> Result<Self> {
        let normalisation = Normalisation::fit(&Self::normalisation_rows(cfg)?);
        Self::with_encoder(cfg, encoder_for(cfg, Some(normalisation)))
    }

    /// Raw (unnormalised) features of the targets the input normalisation is fitted on.
    pub(crate) fn normalisation_rows(cfg: &KinnConfig) -> Result<Vec<Vec<f64>>> {
        let fit = sample_targets(
            &cfg.robot(),
            &cfg.targets,
            cfg.train.normalisation_fit,
            seed::stream(cfg.seed, stream::NORMALISATION),
        )?;
        let identity = encoder_for(cfg, None);
        Ok(fit
            .iter()
            .map(|target| identity.encode_raw(&target.pose).raw)
            .collect())
    }

    /// The validation targets and the pool of `cfg`, encoded with `encoder` (its
    /// normalisation fitted elsewhere).
    pub(crate) fn with_encoder(cfg: &KinnConfig, encoder: Encoder) -> Result<Self> {
        let robot = cfg.robot();
        let t = &cfg.train;
        let validation = sample_targets(
            &robot,
            &cfg.targets,
            t.validation,
            seed::stream(cfg.seed, stream::VALIDATION),
        )?;
        let pool = if t.pool > 0 {
            let targets = sample_targets(
                &robot,
                &cfg.targets,
                t.pool,
                seed::stream(cfg.seed, stream::POOL),
            )?;
            let poses: Vec<Pose> = targets.iter().map(|t| t.pose).collect();
            Some(Rows::new(&poses, &encoder))
        } else {
            None
        };
        Ok(Self {
            encoder,
            validation,
            pool,
        })
    }
}

/// The encoder of a config, with a fitted normalisation or the identity.
pub fn encoder_for(cfg: &KinnConfig, normalisation: Option<Normalisation>) -> Encoder {
    let robot = cfg.robot();
    let mut encoder = Encoder {
        orientation: cfg.model.orientation,
        flag: cfg.scenario.flag(),
        frame: TargetFrame::new(cfg.model.frame, &robot),
        wrist_centre: cfg.model.wrist_centre,
        normalisation: Normalisation {
            offset: Vec::new(),
            scale: Vec::new(),
        },
    };
    encoder.normalisation = normalisation.unwrap_or_else(|| {
        let n = encoder.width();
        Normalisation {
            offset: vec![0.0; n],
            scale: vec![1.0; n],
        }
    });
    encoder
}

/// The network's layer sizes for a config.
pub fn mlp_spec(cfg: &KinnConfig, head: &Head) -> MlpSpec {
    MlpSpec {
        inputs: encoder_for(cfg, None).width(),
        hidden: cfg.model.hidden.clone(),
        outputs: head.outputs,
        activation: cfg.model.activation,
    }
}

/// The head for a config.
pub fn head_for(cfg: &KinnConfig) -> Head {
    let robot = cfg.robot();
    let relative = (cfg.model.frame == FrameKind::Equivariant && robot.base().is_some())
        .then_some(cfg.model.relative_base_m);
    let ranges: Vec<(String, [f64; 2])> = cfg
        .model
        .angle_ranges
        .iter()
        .map(|(name, range)| (name.clone(), *range))
        .collect();
    Head::for_scenario_ranged(
        cfg.scenario,
        &robot,
        cfg.model.angle_head,
        relative,
        &ranges,
    )
}

/// Trains (or resumes) the run in `run` for `cfg` on `device` (autodiff is enabled here).
pub fn train(
    run: &RunDir,
    cfg: &KinnConfig,
    device: &Device,
    observer: &mut dyn TrainObserver,
) -> Result<TrainOutcome> {
    let invocation_start = Instant::now();
    let head = head_for(cfg);
    let spec = mlp_spec(cfg, &head);
    let objective = Objective::new(cfg, head.clone());
    let train_device = device.clone().autodiff();
    let t = &cfg.train;

    let Start {
        mut mlp,
        mut optim,
        epoch: start_epoch,
        mut rows,
        wall_s: wall_before,
    } = start_or_resume(
        run,
        &spec,
        seed::stream(cfg.seed, stream::INIT),
        &train_device,
    )?;

    let data = Data::new(cfg)?;
    let robot = cfg.robot();
    let n_in = spec.inputs;
    let total = t.total_steps();
    let mut last: Option<EpochRecord> = None;
    let mut wall_offset = wall_before;
    let mut epoch_start = invocation_start;
    for epoch in start_epoch..t.epochs {
        let mut rng = StdRng::seed_from_u64(seed::stream(cfg.seed, stream::EPOCH + epoch as u64));
        let mut loss_sum = 0.0;
        let mut lr = t.lr;
        for s in 0..t.steps_per_epoch {
            let step = epoch * t.steps_per_epoch + s;
            lr = t.lr_at(step);
            let batch = data.batch(cfg, &robot, &mut rng, step, t.batch, n_in, &train_device)?;
            let raw = mlp.forward(batch.inputs.clone());
            let loss = objective.loss(&raw, &batch).total;
            let value = f64::from(loss.clone().into_scalar::<f32>());
            if !value.is_finite() {
                return Err(Error::Diverged { step, loss: value });
            }
            loss_sum += value;
            let grads = GradientsParams::from_grads(loss.backward(), &mlp);
            mlp = optim.step(lr, mlp, grads);
            observer.step(step + 1, total);
        }
        let weights = mlp.weights()?;
        let model = inference_model(cfg, &spec, &head, &data.encoder, &weights, device)?;
        let validation = validate(&model, &data.validation)?;
        let now = Instant::now();
        let train_wall_s = wall_offset + (now - epoch_start).as_secs_f64();
        wall_offset = train_wall_s;
        epoch_start = now;
        let record = EpochRecord {
            epoch,
            step: (epoch + 1) * t.steps_per_epoch,
            lr,
            loss: loss_sum / t.steps_per_epoch as f64,
            validation,
            train_wall_s,
        };
        let optim_bytes = optim.into_bytes().map_err(|e| Error::Burn {
            context: "saving the optimizer state".into(),
            reason: format!("{e:?}"),
        })?;
        rows.push(record.csv_row());
        write_epoch(
            run,
            epoch,
            &optim_bytes,
            METRICS_HEADER,
            &rows,
            &spec,
            &weights,
        )?;
        tracing::info!(
            "{} epoch {}/{}: loss {:.3e}, validation {:.2} % at 5 mm/2°, {:.2} % at 1 mm/0.1°",
            cfg.scenario,
            epoch + 1,
            t.epochs,
            record.loss,
            record.validation.success_coarse * 100.0,
            record.validation.success_fine * 100.0
        );
        let stop = observer.epoch(&record);
        last = Some(record);
        if stop.is_break() && epoch + 1 < t.epochs {
            return Ok(TrainOutcome::Interrupted {
                epochs_done: epoch + 1,
            });
        }
    }

    // Resumed after the last epoch (or nothing to do): rebuild from the final checkpoint.
    let weights = mlp.weights()?;
    let model = inference_model(cfg, &spec, &head, &data.encoder, &weights, device)?;
    let (final_loss, validation, train_wall_s) = match last {
        Some(r) => (r.loss, r.validation, r.train_wall_s),
        // Killed after the last checkpoint, before publishing: the last row's loss (a NaN
        // here was written as `null` and the finished run no longer read back).
        None => {
            let loss = last_row_value(&rows, 3).ok_or_else(|| Error::Model {
                path: run.path().join("metrics.csv"),
                reason: "the last epoch's row has no loss to resume from".into(),
            })?;
            (loss, validate(&model, &data.validation)?, wall_before)
        }
    };
    let summary = TrainSummary {
        scenario: cfg.scenario.name().to_string(),
        epochs: t.epochs,
        steps: total,
        parameters: spec.parameter_count(),
        train_wall_s,
        final_loss,
        validation,
        resumed_from_epoch: start_epoch,
    };
    Ok(TrainOutcome::Finished(Box::new(Trained {
        model,
        weights,
        summary,
        encoder: data.encoder,
    })))
}

/// Where an interrupted run goes on from: its last complete epoch.
pub(crate) struct Resume {
    /// The last complete epoch (0-based).
    pub(crate) epoch: usize,
    /// The network's weights after it.
    pub(crate) weights: Vec<(Vec<f32>, Vec<f32>)>,
    /// The optimizer state after it (burn's bytes) and where they were read from.
    pub(crate) optim: Vec<u8>,
    pub(crate) optim_path: std::path::PathBuf,
    /// The metrics rows up to and including it.
    pub(crate) rows: Vec<String>,
    /// Training wall time up to it (the rows' last column), seconds.
    pub(crate) wall_s: f64,
}

/// Where a training run starts: its network, optimiser, first epoch to train, metrics rows and
/// wall time so far.
pub(crate) struct Start {
    pub mlp: Mlp,
    pub optim: ModuleOptimizer,
    pub epoch: usize,
    pub rows: Vec<String>,
    pub wall_s: f64,
}

/// Restores a run of a network of `spec` after its last complete epoch ([`resume_point`]), or
/// starts it fresh: weights from `init_seed`, a new Adam. `device` has autodiff.
pub(crate) fn start_or_resume(
    run: &RunDir,
    spec: &MlpSpec,
    init_seed: u64,
    device: &Device,
) -> Result<Start> {
    Ok(match resume_point(run, spec)? {
        Some(r) => {
            let optim = AdamConfig::new()
                .init()
                .from_bytes(Bytes::from_bytes_vec(r.optim))
                .map_err(|e| Error::Model {
                    path: r.optim_path.clone(),
                    reason: format!("optimizer state: {e:?}"),
                })?;
            tracing::info!("resuming {} after epoch {}", run.path().display(), r.epoch);
            Start {
                mlp: Mlp::from_weights(spec, &r.weights, 0, device)?,
                optim,
                epoch: r.epoch + 1,
                rows: r.rows,
                wall_s: r.wall_s,
            }
        }
        None => Start {
            mlp: Mlp::init(spec, init_seed, 0, device),
            optim: AdamConfig::new().init(),
            epoch: 0,
            rows: Vec::new(),
            wall_s: 0.0,
        },
    })
}

/// The last complete epoch of `run` (a network of `spec`), if any. An epoch is complete once
/// its metrics row and its model checkpoint are both written: a checkpoint without its row
/// (left by code that wrote the row last) is redone.
fn resume_point(run: &RunDir, spec: &MlpSpec) -> Result<Option<Resume>> {
    let mut rows = run.metrics_rows()?;
    let Some((epoch, model_path)) = run
        .latest_checkpoint(MODEL_EXT)?
        .and_then(|(epoch, _)| epoch.min(rows.len().checked_sub(1)?).into())
        .map(|epoch| (epoch, run.checkpoint_path(epoch, MODEL_EXT)))
        .filter(|(_, path)| path.exists())
    else {
        return Ok(None);
    };
    let bytes = std::fs::read(&model_path).map_err(Error::io(&model_path))?;
    let weights = weights_from_safetensors(&bytes, spec, &model_path)?;
    let optim_path = run.checkpoint_path(epoch, OPTIM_EXT);
    let optim = std::fs::read(&optim_path).map_err(Error::io(&optim_path))?;
    rows.truncate(epoch + 1);
    let wall_s = rows
        .last()
        .and_then(|r| r.rsplit(',').next())
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(0.0);
    Ok(Some(Resume {
        epoch,
        weights,
        optim,
        optim_path,
        rows,
        wall_s,
    }))
}

/// Column `column` of the last metrics row, as a number.
pub(crate) fn last_row_value(rows: &[String], column: usize) -> Option<f64> {
    rows.last()
        .and_then(|r| r.split(',').nth(column))
        .and_then(|v| v.parse::<f64>().ok())
}

/// Writes what marks `epoch` of `run` complete: the optimizer state and the metrics rows
/// first, the model checkpoint last. (Written after it, the row was lost to a kill between
/// the two: the resumed run went on from the checkpoint and never wrote that epoch's row.)
#[allow(clippy::too_many_arguments)]
pub(crate) fn write_epoch(
    run: &RunDir,
    epoch: usize,
    optim: &[u8],
    header: &str,
    rows: &[String],
    spec: &MlpSpec,
    weights: &[(Vec<f32>, Vec<f32>)],
) -> Result<()> {
    write_atomic(&run.checkpoint_path(epoch, OPTIM_EXT), optim)?;
    run.write_metrics(header, rows)?;
    write_atomic(
        &run.checkpoint_path(epoch, MODEL_EXT),
        &weights_to_safetensors(spec, weights, None)?,
    )?;
    Ok(())
}

/// Path of the model checkpoint of `epoch` in `run`.
pub(crate) fn model_checkpoint(run: &RunDir, epoch: usize) -> std::path::PathBuf {
    run.checkpoint_path(epoch, MODEL_EXT)
}

/// Times the training step of `cfg` on `device` (autodiff is enabled here), as [`train`] runs
/// it: `warmup` untimed steps, then `repeats` timed ones, each assembling its own batch (timed
/// apart) and taking one Adam step on it at the configured peak learning rate. Builds the
/// run's data as [`train`] does, so a smaller `train.pool` keeps the set-up short without
/// changing the step.
pub fn time_training_steps(
    cfg: &KinnConfig,
    device: &Device,
    warmup: usize,
    repeats: usize,
) -> Result<StepTimes> {
    let head = head_for(cfg);
    let spec = mlp_spec(cfg, &head);
    let objective = Objective::new(cfg, head);
    let train_device = device.clone().autodiff();
    let data = Data::new(cfg)?;
    let robot = cfg.robot();
    let n_in = spec.inputs;
    let size = cfg.train.batch;
    let rng = StdRng::seed_from_u64(seed::stream(cfg.seed, stream::EPOCH));
    let (assemble_s, (mut rng, _)) = time_steps(warmup, repeats, (rng, 0), |(mut rng, step)| {
        data.batch(cfg, &robot, &mut rng, step, size, n_in, &train_device)?;
        Ok::<_, Error>((rng, step + 1))
    })?;
    let batch = data.batch(cfg, &robot, &mut rng, 0, size, n_in, &train_device)?;
    let mlp = Mlp::init(
        &spec,
        seed::stream(cfg.seed, stream::INIT),
        0,
        &train_device,
    );
    let mut optim = AdamConfig::new().init();
    let (step_s, _) = time_steps(warmup, repeats, (mlp, 0), |(mlp, step)| {
        let raw = mlp.forward(batch.inputs.clone());
        let loss = objective.loss(&raw, &batch).total;
        let value = f64::from(loss.clone().into_scalar::<f32>());
        if !value.is_finite() {
            return Err(Error::Diverged { step, loss: value });
        }
        let grads = GradientsParams::from_grads(loss.backward(), &mlp);
        Ok((optim.step(cfg.train.lr, mlp, grads), step + 1))
    })?;
    Ok(StepTimes {
        parameters: spec.parameter_count(),
        batch: cfg.train.batch,
        train_samples: data.pool.as_ref().map_or(0, |p| p.len),
        assemble_s,
        step_s,
    })
}

/// A [`KinnModel`] on `device` (no autodiff) from weights.
pub(crate) fn inference_model(
    cfg: &KinnConfig,
    spec: &MlpSpec,
    head: &Head,
    encoder: &Encoder,
    weights: &[(Vec<f32>, Vec<f32>)],
    device: &Device,
) -> Result<KinnModel> {
    let mlp = Mlp::from_weights(spec, weights, 0, device)?;
    Ok(KinnModel::new(
        cfg.scenario,
        cfg.robot(),
        cfg.scene().cloned(),
        cfg.work_cell(),
        spec.clone(),
        encoder.clone(),
        head.clone(),
        mlp,
        device.clone(),
    ))
}

/// Raw accuracy of a model on targets.
pub fn validate(model: &KinnModel, targets: &[Target]) -> Result<Accuracy> {
    let poses: Vec<Pose> = targets.iter().map(|t| t.pose).collect();
    let solutions = model.solve(&poses, None)?;
    let outcomes: Vec<_> = solutions.into_iter().map(|s| s.outcome).collect();
    Ok(Accuracy::of(&outcomes))
}

/// The targets a run of `cfg` trains on, at most `max` of them, in the order it first meets
/// them: the pool (its first `max` targets) where the config has one, else the freshly drawn
/// batches step by step, from the same seed streams [`train`] draws them from. Each carries
/// the witness configuration it was generated from.
pub fn training_targets(cfg: &KinnConfig, max: usize) -> Result<Vec<Target>> {
    let robot = cfg.robot();
    let t = &cfg.train;
    if t.pool > 0 {
        // Sampling is chunked by seed stream, so a shorter draw is a prefix of the pool.
        return sample_targets(
            &robot,
            &cfg.targets,
            t.pool.min(max),
            seed::stream(cfg.seed, stream::POOL),
        );
    }
    let mut out = Vec::with_capacity(max.min(t.total_steps() * t.batch));
    for step in 0..t.total_steps() {
        if out.len() >= max {
            break;
        }
        let batch = sample_targets(
            &robot,
            &cfg.targets,
            t.batch,
            seed::stream(cfg.seed, stream::FRESH + step as u64),
        )?;
        let room = max - out.len();
        out.extend(batch.into_iter().take(room));
    }
    Ok(out)
}
