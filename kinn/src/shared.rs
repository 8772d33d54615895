//! The paper's KINN formulation (section 4.2.2, eq. 16–18): **one** encoder network for both
//! robots. Its input is the target pose `x_d = [p_d, φ_d]` (position and roll–pitch–yaw, in
//! the world) and the control-side flag (0 = SAU, 1 = MAU); its output is `[q1..q6]` for flag 0
//! and `[q1..q6, x_c, y_c, ψ_c]` for flag 1 (eq. 16), decoded by forward kinematics (eq. 17) and
//! trained on the pose error alone (eq. 18).
//!
//! The headline KINN of this crate ([`train`](crate::train)) departs from that formulation
//! where it measured better: one network per robot, targets in the equivariant frame (the
//! SAU), the wrist centre appended to the inputs, the continuous 6D orientation instead of RPY,
//! the norm form of the loss instead of its squares, and keep-out hinges for the MAU's base.
//! This module trains the formulation as the paper states it, so that the Fig. 8 benchmark can
//! report both.
//!
//! One [`Mlp`] is trained whose outputs are the MAU head's (the SAU head's columns are a prefix
//! of the MAU's: the six arm angles come first in both). Each step draws half the batch from
//! the SAU's target pool and half from the MAU's, takes one forward pass over both halves, scores
//! the SAU half with the SAU's objective on the first columns and the MAU half with the MAU's
//! objective on all of them, and takes one Adam step on the mean of the two losses. The input
//! normalisation is fitted on the features of both robots' targets together (so the flag has a
//! real offset and scale). The trained network is exported as two ordinary [`KinnModel`]s: the
//! SAU's is the same network with the output rows past the SAU head dropped and its encoder's
//! flag 0, the MAU's the whole network with flag 1; the solve pipeline, the validation and the
//! benchmark use them as they use any other model.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};
use rand::SeedableRng;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use unbolt_cards::kinn::{
    Encoder, FrameKind, Head, MlpSpec, Normalisation, OrientationInput, Outcome, Scenario,
};
use unbolt_kinematics::Pose;
use unbolt_store::{RunDir, RunState, seed};

use crate::accuracy::Accuracy;
use crate::config::{KinnConfig, LossKind};
use crate::error::{Error, Result};
use crate::inference::KinnModel;
use crate::objective::Objective;
use crate::targets::Target;
use crate::training::{
    Data, EpochRecord, Start, TrainObserver, TrainSummary, Trained, encoder_for, head_for,
    inference_model, last_row_value, mlp_spec, model_checkpoint, start_or_resume, write_epoch,
};

/// Seed streams of the shared network (under the mix of both configs' seeds); each robot's
/// targets come from its own config's seed, drawn as its own run draws them.
mod stream {
    pub const INIT: u64 = 4;
    pub const EPOCH: u64 = 1 << 20;
}

const METRICS_HEADER: &str = "epoch,step,lr,loss,sau_loss,mau_loss,sau_success_coarse,\
sau_success_fine,sau_pos_p50_mm,mau_success_coarse,mau_success_fine,mau_pos_p50_mm,train_wall_s";

/// Names the pair of configs in errors (they reach [`train_shared`] already parsed).
const PAIR: &str = "<shared KINN: the SAU and MAU configs>";

/// A scenario config turned to the paper's formulation: RPY orientation input, world frame,
/// no wrist-centre feature, eq. 18's squared loss and no keep-out term (eq. 18 has none; for
/// the MAU this lets the pose error alone place the base, as the paper's WBC does, and the
/// verification then reports where the base ends up in the pack), and no joint confined to a
/// range (the paper's head has no branch prior). Everything else — targets, network, schedule —
/// is left as the config says.
pub fn paper_formulation(cfg: &KinnConfig) -> KinnConfig {
    let mut c = cfg.clone();
    c.model.orientation = OrientationInput::Rpy;
    c.model.frame = FrameKind::World;
    c.model.wrist_centre = false;
    c.loss.kind = LossKind::Squared;
    c.loss.keep_out_weight = 0.0;
    c.model.angle_ranges.clear();
    c
}

/// Figures of a finished shared run (written to its `summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SharedSummary {
    /// Epochs trained.
    pub epochs: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// SAU targets per step (flag 0).
    pub sau_batch: usize,
    /// MAU targets per step (flag 1).
    pub mau_batch: usize,
    /// Trainable parameters of the shared network.
    pub parameters: usize,
    /// Wall time spent training, every invocation together (target sampling and the
    /// per-epoch validation included), seconds.
    pub train_wall_s: f64,
    /// Mean loss of the last epoch (the mean of the two robots' losses).
    pub final_loss: f64,
    /// Mean SAU loss of the last epoch.
    pub sau_final_loss: f64,
    /// Mean MAU loss of the last epoch.
    pub mau_final_loss: f64,
    /// Raw accuracy of the SAU model on the SAU's held-out targets after the last epoch.
    pub sau: Accuracy,
    /// Raw accuracy of the MAU model on the MAU's held-out targets after the last epoch.
    pub mau: Accuracy,
    /// Epochs that were already done when the training invocation started (0 unless resumed).
    pub resumed_from_epoch: usize,
}

/// A finished shared run: the one network, and the two ordinary models exported from it.
#[derive(Debug, Clone)]
pub struct SharedTrained {
    /// The SAU's model (flag 0; the network's first SAU-head columns), with its weights, its
    /// encoder and its figures. The summary's `parameters`, `steps` and `train_wall_s` are the
    /// shared run's; its `final_loss` the SAU half's.
    pub sau: Trained,
    /// The MAU's model (flag 1; the whole network), likewise.
    pub mau: Trained,
    /// The shared network's weights in burn's layout, per layer (MAU head width).
    pub weights: Vec<(Vec<f32>, Vec<f32>)>,
    /// The input normalisation both encoders carry (fitted on both robots' targets).
    pub normalisation: Normalisation,
    /// The run's figures.
    pub summary: SharedSummary,
    /// The run directory.
    pub run_dir: PathBuf,
    /// Whether the run had already finished (nothing was trained by this call).
    pub reused: bool,
}

/// The resolved pair of configs, the run directory's config text.
#[derive(Serialize)]
struct SharedRunConfig<'a> {
    sau: &'a KinnConfig,
    mau: &'a KinnConfig,
}

/// Trains the paper's single KINN for both robots (see the module documentation) on `device`
/// (autodiff is enabled here), in the run directory `<run_root>/shared-<orientation>-<tag>`
/// keyed by both resolved configs and the running code: a finished run is reused as it is, an
/// interrupted one resumes from its last complete epoch (model and optimizer checkpoints and a
/// metrics row per epoch, as [`train`](crate::train) writes them).
///
/// `sau` must be an `sau-wbc` config and `mau` an `mau-wbc` one (usually both passed through
/// [`paper_formulation`]); they must agree on what one network needs — `model.hidden`,
/// `model.activation`, `model.orientation`, `model.angle_head`, `model.wrist_centre`,
/// `model.frame` (world: the MAU's equivariant frame has inputs the SAU's does not), `loss.kind`
/// and the schedule (`train.epochs`, `train.steps_per_epoch`, `train.batch`, `train.lr`,
/// `train.lr_final`, `train.warmup_steps`) — else `Error::InvalidValue` names the key. Each
/// robot keeps its own targets, pool, validation set and the rest of its loss settings
/// (`keep_out_weight` included: the paper's formulation has it at 0). The network's initial
/// weights and its batches are drawn from `seed::mix64(sau.seed, mau.seed)`.
///
/// The observer sees every step and, after every epoch, a record whose `validation` is the
/// accuracy over both robots' held-out targets together; a `Break` stops the run there with
/// `Error::Interrupted` (call again to resume).
pub fn train_shared(
    sau: &KinnConfig,
    mau: &KinnConfig,
    run_root: &Path,
    device: &Device,
    observer: &mut dyn TrainObserver,
) -> Result<SharedTrained> {
    let invocation_start = Instant::now();
    let (sau_head, mau_head) = (head_for(sau), head_for(mau));
    check_pair(sau, mau, &sau_head, &mau_head)?;
    let spec = mlp_spec(mau, &mau_head);
    let sau_spec = MlpSpec {
        outputs: sau_head.outputs,
        ..spec.clone()
    };

    let text = toml::to_string(&SharedRunConfig { sau, mau }).map_err(|e| Error::Config {
        path: PathBuf::from(PAIR),
        reason: e.to_string(),
    })?;
    let dir = run_root.join(format!(
        "shared-{}-{}",
        sau.model.orientation.name(),
        RunDir::tag(&text)
    ));
    let (run, state) = RunDir::open(&dir, &text)?;

    let mut fit = Data::normalisation_rows(sau)?;
    fit.extend(Data::normalisation_rows(mau)?);
    let normalisation = Normalisation::fit(&fit);
    let sau_encoder = encoder_for(sau, Some(normalisation.clone()));
    let mau_encoder = encoder_for(mau, Some(normalisation.clone()));
    let export = Export {
        sau,
        mau,
        spec: &spec,
        sau_spec: &sau_spec,
        sau_head: &sau_head,
        mau_head: &mau_head,
        sau_encoder: &sau_encoder,
        mau_encoder: &mau_encoder,
        device,
    };

    if state == RunState::Finished {
        let t = &sau.train;
        let path = model_checkpoint(&run, t.epochs - 1);
        let bytes = std::fs::read(&path).map_err(Error::io(&path))?;
        let weights = unbolt_cards::kinn::weights_from_safetensors(&bytes, &spec, &path)?;
        let summary: SharedSummary =
            serde_json::from_value(run.summary()?).map_err(|e| Error::Model {
                path: dir.join("summary.json"),
                reason: format!("not the summary of a shared run: {e}"),
            })?;
        let (sau_trained, mau_trained) = export.trained(&weights, &summary)?;
        return Ok(SharedTrained {
            sau: sau_trained,
            mau: mau_trained,
            weights,
            normalisation,
            summary,
            run_dir: dir,
            reused: true,
        });
    }

    let sau_objective = Objective::new(sau, sau_head.clone());
    let mau_objective = Objective::new(mau, mau_head.clone());
    let train_device = device.clone().autodiff();
    let shared_seed = seed::mix64(sau.seed, mau.seed);
    let t = &sau.train;

    let Start {
        mut mlp,
        mut optim,
        epoch: start_epoch,
        mut rows,
        wall_s: wall_before,
    } = start_or_resume(
        &run,
        &spec,
        seed::stream(shared_seed, stream::INIT),
        &train_device,
    )?;

    let sau_data = Data::with_encoder(sau, sau_encoder.clone())?;
    let mau_data = Data::with_encoder(mau, mau_encoder.clone())?;
    let (sau_robot, mau_robot) = (sau.robot(), mau.robot());
    let n_in = spec.inputs;
    let sau_batch = t.batch / 2;
    let mau_batch = t.batch - sau_batch;
    let total = t.total_steps();
    let mut last: Option<(EpochRecord, f64, f64, Accuracy, Accuracy)> = None;
    let mut wall_offset = wall_before;
    let mut epoch_start = invocation_start;
    for epoch in start_epoch..t.epochs {
        let mut rng =
            StdRng::seed_from_u64(seed::stream(shared_seed, stream::EPOCH + epoch as u64));
        let (mut loss_sum, mut sau_sum, mut mau_sum) = (0.0, 0.0, 0.0);
        let mut lr = t.lr;
        for s in 0..t.steps_per_epoch {
            let step = epoch * t.steps_per_epoch + s;
            lr = t.lr_at(step);
            let a = sau_data.batch(
                sau,
                &sau_robot,
                &mut rng,
                step,
                sau_batch,
                n_in,
                &train_device,
            )?;
            let b = mau_data.batch(
                mau,
                &mau_robot,
                &mut rng,
                step,
                mau_batch,
                n_in,
                &train_device,
            )?;
            let raw = mlp.forward(Tensor::cat(vec![a.inputs.clone(), b.inputs.clone()], 0));
            let raw_sau = raw
                .clone()
                .narrow(0, 0, sau_batch)
                .narrow(1, 0, sau_head.outputs);
            let raw_mau = raw.narrow(0, sau_batch, mau_batch);
            let sau_loss = sau_objective.loss(&raw_sau, &a).total;
            let mau_loss = mau_objective.loss(&raw_mau, &b).total;
            let loss = (sau_loss.clone() + mau_loss.clone()).div_scalar(2.0);
            let value = f64::from(loss.clone().into_scalar::<f32>());
            if !value.is_finite() {
                return Err(Error::Diverged { step, loss: value });
            }
            loss_sum += value;
            sau_sum += f64::from(sau_loss.into_scalar::<f32>());
            mau_sum += f64::from(mau_loss.into_scalar::<f32>());
            let grads = GradientsParams::from_grads(loss.backward(), &mlp);
            mlp = optim.step(lr, mlp, grads);
            observer.step(step + 1, total);
        }
        let weights = mlp.weights()?;
        let (sau_model, mau_model) = export.models(&weights)?;
        let sau_outcomes = outcomes(&sau_model, &sau_data.validation)?;
        let mau_outcomes = outcomes(&mau_model, &mau_data.validation)?;
        let (sau_acc, mau_acc) = (Accuracy::of(&sau_outcomes), Accuracy::of(&mau_outcomes));
        let both: Vec<Outcome> = sau_outcomes.into_iter().chain(mau_outcomes).collect();
        let now = Instant::now();
        let train_wall_s = wall_offset + (now - epoch_start).as_secs_f64();
        wall_offset = train_wall_s;
        epoch_start = now;
        let steps = t.steps_per_epoch as f64;
        let record = EpochRecord {
            epoch,
            step: (epoch + 1) * t.steps_per_epoch,
            lr,
            loss: loss_sum / steps,
            validation: Accuracy::of(&both),
            train_wall_s,
        };
        let (sau_mean, mau_mean) = (sau_sum / steps, mau_sum / steps);
        let optim_bytes = optim.into_bytes().map_err(|e| Error::Burn {
            context: "saving the optimizer state".into(),
            reason: format!("{e:?}"),
        })?;
        rows.push(csv_row(&record, sau_mean, mau_mean, &sau_acc, &mau_acc));
        write_epoch(
            &run,
            epoch,
            &optim_bytes,
            METRICS_HEADER,
            &rows,
            &spec,
            &weights,
        )?;
        tracing::info!(
            "shared KINN epoch {}/{}: loss {:.3e} (SAU {:.3e}, MAU {:.3e}), validation at 5 mm/2° \
             SAU {:.2} %, MAU {:.2} %",
            epoch + 1,
            t.epochs,
            record.loss,
            sau_mean,
            mau_mean,
            sau_acc.success_coarse * 100.0,
            mau_acc.success_coarse * 100.0
        );
        let stop = observer.epoch(&record);
        last = Some((record, sau_mean, mau_mean, sau_acc, mau_acc));
        if stop.is_break() && epoch + 1 < t.epochs {
            return Err(Error::Interrupted {
                run_dir: dir,
                epochs_done: epoch + 1,
            });
        }
    }

    let weights = mlp.weights()?;
    let (final_loss, sau_final_loss, mau_final_loss, sau_acc, mau_acc, train_wall_s) = match last {
        Some((r, s, m, sa, ma)) => (r.loss, s, m, sa, ma, r.train_wall_s),
        // Killed after the last checkpoint, before the summary: the last row's losses.
        None => {
            let value = |column: usize| {
                last_row_value(&rows, column).ok_or_else(|| Error::Model {
                    path: dir.join("metrics.csv"),
                    reason: format!("the last epoch's row has no number in column {column}"),
                })
            };
            let (sau_model, mau_model) = export.models(&weights)?;
            (
                value(3)?,
                value(4)?,
                value(5)?,
                Accuracy::of(&outcomes(&sau_model, &sau_data.validation)?),
                Accuracy::of(&outcomes(&mau_model, &mau_data.validation)?),
                wall_before,
            )
        }
    };
    let summary = SharedSummary {
        epochs: t.epochs,
        steps: total,
        sau_batch,
        mau_batch,
        parameters: spec.parameter_count(),
        train_wall_s,
        final_loss,
        sau_final_loss,
        mau_final_loss,
        sau: sau_acc,
        mau: mau_acc,
        resumed_from_epoch: start_epoch,
    };
    run.finish(&serde_json::to_value(&summary).map_err(|e| Error::Model {
        path: dir.join("summary.json"),
        reason: e.to_string(),
    })?)?;
    let (sau_trained, mau_trained) = export.trained(&weights, &summary)?;
    Ok(SharedTrained {
        sau: sau_trained,
        mau: mau_trained,
        weights,
        normalisation,
        summary,
        run_dir: dir,
        reused: false,
    })
}

/// Refuses a pair of configs that one network cannot serve, naming the first key that differs.
fn check_pair(sau: &KinnConfig, mau: &KinnConfig, sau_head: &Head, mau_head: &Head) -> Result<()> {
    let path = Path::new(PAIR);
    let invalid = |key: &str, found: String, expected: &str| Error::InvalidValue {
        path: path.to_path_buf(),
        key: key.to_string(),
        found,
        expected: expected.to_string(),
    };
    for (cfg, scenario, side) in [
        (sau, Scenario::SauWbc, "SAU"),
        (mau, Scenario::MauWbc, "MAU"),
    ] {
        if cfg.scenario != scenario {
            return Err(invalid(
                "scenario",
                format!("{side} config {}", cfg.scenario.name()),
                &format!(
                    "{}: eq. 16's network serves the two whole-body scenarios",
                    scenario.name()
                ),
            ));
        }
        cfg.validate(path)?;
        if cfg.model.frame != FrameKind::World {
            return Err(invalid(
                "model.frame",
                format!("{side} config {}", cfg.model.frame.name()),
                "world: the paper's network sees targets in the world (the equivariant MAU frame \
                 has inputs the SAU's has not)",
            ));
        }
    }
    let same = |key: &str, a: String, b: String| {
        if a == b {
            Ok(())
        } else {
            Err(invalid(
                key,
                format!("SAU {a}, MAU {b}"),
                "the same value in both configs: one network serves both robots",
            ))
        }
    };
    let (m, n) = (&sau.model, &mau.model);
    same(
        "model.hidden",
        format!("{:?}", m.hidden),
        format!("{:?}", n.hidden),
    )?;
    same(
        "model.activation",
        format!("{:?}", m.activation),
        format!("{:?}", n.activation),
    )?;
    same(
        "model.orientation",
        m.orientation.name().into(),
        n.orientation.name().into(),
    )?;
    same(
        "model.angle_head",
        format!("{:?}", m.angle_head),
        format!("{:?}", n.angle_head),
    )?;
    same(
        "model.wrist_centre",
        m.wrist_centre.to_string(),
        n.wrist_centre.to_string(),
    )?;
    same(
        "loss.kind",
        format!("{:?}", sau.loss.kind),
        format!("{:?}", mau.loss.kind),
    )?;
    let (s, u) = (&sau.train, &mau.train);
    for (key, a, b) in [
        ("train.epochs", s.epochs, u.epochs),
        (
            "train.steps_per_epoch",
            s.steps_per_epoch,
            u.steps_per_epoch,
        ),
        ("train.batch", s.batch, u.batch),
        ("train.warmup_steps", s.warmup_steps, u.warmup_steps),
    ] {
        same(key, a.to_string(), b.to_string())?;
    }
    same("train.lr", s.lr.to_string(), u.lr.to_string())?;
    same(
        "train.lr_final",
        s.lr_final.to_string(),
        u.lr_final.to_string(),
    )?;
    if s.batch < 2 {
        return Err(invalid(
            "train.batch",
            s.batch.to_string(),
            "at least 2: half of every batch is the SAU's, half the MAU's",
        ));
    }
    // Both encoders must be the same network input but for the flag, and the SAU head the
    // first columns of the MAU head.
    let (we, wm) = (encoder_for(sau, None), encoder_for(mau, None));
    if we.feature_names() != wm.feature_names() {
        return Err(invalid(
            "model",
            format!(
                "SAU inputs {:?}, MAU inputs {:?}",
                we.feature_names(),
                wm.feature_names()
            ),
            "the same input features for both robots",
        ));
    }
    let prefix = sau_head.entries.len() <= mau_head.entries.len()
        && sau_head
            .entries
            .iter()
            .zip(&mau_head.entries)
            .all(|(a, b)| a.kind == b.kind && a.columns == b.columns)
        && sau_head.outputs <= mau_head.outputs;
    if !prefix {
        return Err(invalid(
            "model.angle_head",
            format!("SAU head {:?}", sau_head.entries),
            "an SAU head whose columns are the first columns of the MAU head",
        ));
    }
    Ok(())
}

/// What the export of the shared network needs.
struct Export<'a> {
    sau: &'a KinnConfig,
    mau: &'a KinnConfig,
    spec: &'a MlpSpec,
    sau_spec: &'a MlpSpec,
    sau_head: &'a Head,
    mau_head: &'a Head,
    sau_encoder: &'a Encoder,
    mau_encoder: &'a Encoder,
    device: &'a Device,
}

impl Export<'_> {
    /// The SAU's and the MAU's models of the shared weights.
    fn models(&self, weights: &[(Vec<f32>, Vec<f32>)]) -> Result<(KinnModel, KinnModel)> {
        let sau_weights = leading_outputs(weights, self.sau_spec.outputs);
        Ok((
            inference_model(
                self.sau,
                self.sau_spec,
                self.sau_head,
                self.sau_encoder,
                &sau_weights,
                self.device,
            )?,
            inference_model(
                self.mau,
                self.spec,
                self.mau_head,
                self.mau_encoder,
                weights,
                self.device,
            )?,
        ))
    }

    /// Both models as ordinary finished runs.
    fn trained(
        &self,
        weights: &[(Vec<f32>, Vec<f32>)],
        summary: &SharedSummary,
    ) -> Result<(Trained, Trained)> {
        let (sau_model, mau_model) = self.models(weights)?;
        let one = |cfg: &KinnConfig, loss: f64, validation: &Accuracy| TrainSummary {
            scenario: cfg.scenario.name().to_string(),
            epochs: summary.epochs,
            steps: summary.steps,
            parameters: summary.parameters,
            train_wall_s: summary.train_wall_s,
            final_loss: loss,
            validation: validation.clone(),
            resumed_from_epoch: summary.resumed_from_epoch,
        };
        Ok((
            Trained {
                model: sau_model,
                weights: leading_outputs(weights, self.sau_spec.outputs),
                summary: one(self.sau, summary.sau_final_loss, &summary.sau),
                encoder: self.sau_encoder.clone(),
            },
            Trained {
                model: mau_model,
                weights: weights.to_vec(),
                summary: one(self.mau, summary.mau_final_loss, &summary.mau),
                encoder: self.mau_encoder.clone(),
            },
        ))
    }
}

/// The weights with the last layer cut to its first `outputs` outputs (burn's layout: the
/// weight is `[fan_in × fan_out]` row-major, so each row keeps its first `outputs` values).
fn leading_outputs(weights: &[(Vec<f32>, Vec<f32>)], outputs: usize) -> Vec<(Vec<f32>, Vec<f32>)> {
    let mut out = weights.to_vec();
    if let Some((w, b)) = out.last_mut() {
        let fan_out = b.len();
        if fan_out > 0 {
            *w = w
                .chunks(fan_out)
                .flat_map(|row| row[..outputs].iter().copied())
                .collect();
        }
        b.truncate(outputs);
    }
    out
}

/// The raw network's judged answers on targets (no refinement).
fn outcomes(model: &KinnModel, targets: &[Target]) -> Result<Vec<Outcome>> {
    let poses: Vec<Pose> = targets.iter().map(|t| t.pose).collect();
    Ok(model
        .solve(&poses, None)?
        .into_iter()
        .map(|s| s.outcome)
        .collect())
}

fn csv_row(
    r: &EpochRecord,
    sau_loss: f64,
    mau_loss: f64,
    sau: &Accuracy,
    mau: &Accuracy,
) -> String {
    let mm = |v: Option<f64>| v.map_or("inf".to_string(), |x| format!("{:.6}", x * 1e3));
    // The losses in full (shortest round-trip digits): a run resumed after its last epoch
    // reports them from this row.
    format!(
        "{},{},{:.3e},{:e},{:e},{:e},{:.6},{:.6},{},{:.6},{:.6},{},{:.3}",
        r.epoch,
        r.step,
        r.lr,
        r.loss,
        sau_loss,
        mau_loss,
        sau.success_coarse,
        sau.success_fine,
        mm(sau.position_p50_m),
        mau.success_coarse,
        mau.success_fine,
        mm(mau.position_p50_m),
        r.train_wall_s
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::training::Quiet;
    use unbolt_cards::kinn::weights_from_safetensors;
    use unbolt_kinematics::rpy_from_rotation;

    const SAU: &str = r#"
scenario = "sau-wbc"
seed = 1
[targets]
kind = "pack"
pack_center_m = [0.75, 0.0]
pack_size_m = [0.6, 0.8]
target_min_m = [0.45, -0.40, 0.30]
target_max_m = [1.05, 0.40, 0.70]
tool_cone_deg = 30.0
[model]
hidden = [32, 32]
activation = "relu"
[train]
epochs = 2
steps_per_epoch = 60
batch = 128
lr = 3e-3
lr_final = 1e-4
warmup_steps = 10
pool = 1024
validation = 128
normalisation_fit = 512
"#;

    const MAU: &str = r#"
scenario = "mau-wbc"
seed = 2
[targets]
kind = "pack"
pack_center_m = [0.0, 0.0]
pack_size_m = [1.2, 0.8]
target_min_m = [-0.55, -0.35, 0.30]
target_max_m = [0.55, 0.35, 0.70]
tool_cone_deg = 30.0
floor_x_m = [-2.5, 2.5]
floor_y_m = [-2.5, 2.5]
pack_clearance_m = 0.10
target_clearance_m = 0.30
witness_distance_m = [0.5, 1.6]
witness_tries = 64
[model]
hidden = [32, 32]
activation = "relu"
[train]
epochs = 2
steps_per_epoch = 60
batch = 128
lr = 3e-3
lr_final = 1e-4
warmup_steps = 10
pool = 1024
validation = 128
normalisation_fit = 512
"#;

    /// Stops the run after its first epoch.
    struct StopAfterFirst;
    impl TrainObserver for StopAfterFirst {
        fn epoch(&mut self, _: &EpochRecord) -> std::ops::ControlFlow<()> {
            std::ops::ControlFlow::Break(())
        }
    }

    fn pair() -> (KinnConfig, KinnConfig) {
        let parse = |text: &str| {
            paper_formulation(&KinnConfig::from_toml(text, Path::new("inline.toml")).unwrap())
        };
        (parse(SAU), parse(MAU))
    }

    /// The network by hand: normalised `[x, y, z, roll, pitch, yaw, flag]`, then
    /// `y = x·W + b` per layer (burn's `[fan_in × fan_out]` layout), ReLU between layers.
    fn forward_by_hand(
        weights: &[(Vec<f32>, Vec<f32>)],
        normalisation: &Normalisation,
        pose: &Pose,
        flag: f64,
    ) -> Vec<f64> {
        let t = pose.translation.vector;
        let mut x = vec![t.x, t.y, t.z];
        x.extend(rpy_from_rotation(&pose.rotation));
        x.push(flag);
        for ((v, o), s) in x
            .iter_mut()
            .zip(&normalisation.offset)
            .zip(&normalisation.scale)
        {
            *v = (*v - o) / s;
        }
        for (i, (w, b)) in weights.iter().enumerate() {
            let fan_out = b.len();
            let mut y: Vec<f64> = b.iter().map(|&v| f64::from(v)).collect();
            for (r, xr) in x.iter().enumerate() {
                for (c, yc) in y.iter_mut().enumerate() {
                    *yc += xr * f64::from(w[r * fan_out + c]);
                }
            }
            if i + 1 < weights.len() {
                y.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            x = y;
        }
        x
    }

    fn mean_position_error(model: &KinnModel, targets: &[Target]) -> f64 {
        let o = outcomes(model, targets).unwrap();
        o.iter().map(|o| o.position_err_m).sum::<f64>() / o.len() as f64
    }

    #[test]
    fn one_network_answers_for_both_robots_and_learns() {
        let tmp = tempfile::tempdir().unwrap();
        let device = Device::flex();
        let (sau, mau) = pair();
        let trained = train_shared(&sau, &mau, tmp.path(), &device, &mut Quiet).unwrap();
        assert!(!trained.reused);
        assert_eq!(trained.summary.steps, 120);
        assert_eq!(
            (trained.summary.sau_batch, trained.summary.mau_batch),
            (64, 64)
        );
        assert_eq!(trained.sau.model.spec().outputs, 12);
        assert_eq!(trained.mau.model.spec().outputs, 16);
        assert_eq!(trained.sau.encoder.flag, 0.0);
        assert_eq!(trained.mau.encoder.flag, 1.0);
        // One normalisation for both, fitted on both robots' targets: the flag (the last
        // feature) is about half 0s and half 1s there, so its offset is near 0.5.
        let n = &trained.normalisation;
        assert_eq!(&trained.sau.encoder.normalisation, n);
        assert_eq!(&trained.mau.encoder.normalisation, n);
        assert!((n.offset[6] - 0.5).abs() < 0.01 && (n.scale[6] - 0.5).abs() < 0.01);

        // Both exports are the shared network: its weights as saved in the last checkpoint,
        // run by hand at flag 0 (first 12 outputs) and flag 1 (all 16).
        let path = trained
            .run_dir
            .join("checkpoints")
            .join("epoch-0001.model.safetensors");
        let bytes = std::fs::read(&path).unwrap();
        let weights = weights_from_safetensors(&bytes, trained.mau.model.spec(), &path).unwrap();
        assert_eq!(weights, trained.weights);
        for (model, flag, width) in [(&trained.sau.model, 0.0, 12), (&trained.mau.model, 1.0, 16)] {
            let targets = crate::targets::sample_targets(
                model.robot(),
                if flag == 0.0 {
                    &sau.targets
                } else {
                    &mau.targets
                },
                8,
                99,
            )
            .unwrap();
            let poses: Vec<Pose> = targets.iter().map(|t| t.pose).collect();
            let (raw, _) = model.raw_outputs(&poses).unwrap();
            for (k, pose) in poses.iter().enumerate() {
                let full = forward_by_hand(&weights, n, pose, flag);
                for c in 0..width {
                    let got = f64::from(raw[k * width + c]);
                    assert!(
                        (got - full[c]).abs() < 1e-4 * (1.0 + full[c].abs()),
                        "flag {flag}, target {k}, output {c}: model {got}, shared network {}",
                        full[c]
                    );
                }
            }
        }

        // Training learns: the mean raw position error of both robots falls well below that of
        // a run stopped after one step (about the network's initial answer).
        let (mut sau1, mut mau1) = (sau.clone(), mau.clone());
        for c in [&mut sau1, &mut mau1] {
            c.train.epochs = 1;
            c.train.steps_per_epoch = 1;
        }
        let untrained = train_shared(&sau1, &mau1, tmp.path(), &device, &mut Quiet).unwrap();
        assert!(
            trained.summary.final_loss < 0.5 * untrained.summary.final_loss,
            "loss {} -> {}",
            untrained.summary.final_loss,
            trained.summary.final_loss
        );
        for (cfg, before, after) in [
            (&sau, &untrained.sau.model, &trained.sau.model),
            (&mau, &untrained.mau.model, &trained.mau.model),
        ] {
            let targets =
                crate::targets::sample_targets(&cfg.robot(), &cfg.targets, 128, 7).unwrap();
            let (b, a) = (
                mean_position_error(before, &targets),
                mean_position_error(after, &targets),
            );
            assert!(
                a < 0.7 * b,
                "{}: mean position error {b} m -> {a} m",
                cfg.scenario
            );
        }

        // A finished run is reused as it is.
        let again = train_shared(&sau, &mau, tmp.path(), &device, &mut Quiet).unwrap();
        assert!(again.reused);
        assert_eq!(again.weights, trained.weights);
        assert_eq!(again.summary, trained.summary);

        // Stopped after its first epoch and started again, a run ends where the uninterrupted
        // one did.
        let root = tmp.path().join("interrupted");
        let err = train_shared(&sau, &mau, &root, &device, &mut StopAfterFirst).unwrap_err();
        assert!(
            matches!(err, Error::Interrupted { epochs_done: 1, .. }),
            "{err}"
        );
        let resumed = train_shared(&sau, &mau, &root, &device, &mut Quiet).unwrap();
        assert_eq!(resumed.summary.resumed_from_epoch, 1);
        assert_eq!(resumed.weights, trained.weights);
        assert_eq!(resumed.summary.final_loss, trained.summary.final_loss);
    }

    #[test]
    fn configs_one_network_cannot_serve_are_refused_by_key() {
        let tmp = tempfile::tempdir().unwrap();
        let device = Device::flex();
        let (sau, mau) = pair();
        let refused = |sau: &KinnConfig, mau: &KinnConfig| {
            train_shared(sau, mau, tmp.path(), &device, &mut Quiet)
                .unwrap_err()
                .to_string()
        };
        let mut m = mau.clone();
        m.model.hidden = vec![32, 32, 32];
        let msg = refused(&sau, &m);
        assert!(
            msg.contains("model.hidden") && msg.contains("[32, 32, 32]"),
            "{msg}"
        );
        let mut m = mau.clone();
        m.train.epochs = 3;
        assert!(refused(&sau, &m).contains("train.epochs"));
        let mut m = mau.clone();
        m.model.orientation = OrientationInput::SixD;
        assert!(refused(&sau, &m).contains("model.orientation"));
        let (mut s, mut m) = (sau.clone(), mau.clone());
        s.model.frame = FrameKind::Equivariant;
        m.model.frame = FrameKind::Equivariant;
        assert!(refused(&s, &m).contains("model.frame"));
        // The robots swapped.
        assert!(refused(&mau, &sau).contains("scenario"));
        // Nothing was started for any of them.
        assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
    }
}
