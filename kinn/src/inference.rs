//! Batched inference with a trained network, optional Levenberg–Marquardt refinement, and the
//! kinematics crate's verification of every answer.

use std::path::Path;

use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;
use unbolt_kinematics::{DlsOptions, Pose, Robot, Tolerance};

use crate::error::{Error, Result};
use crate::eval::{Outcome, evaluate_dc_base, evaluate_wbc, search_dc_base};
use crate::export::{ModelCard, WEIGHTS_FILE, read_card, weights_from_safetensors};
use crate::features::{Encoder, Head, HeadKind};
use crate::frame::{FrameShift, TargetFrame};
use crate::model::{Mlp, MlpSpec, read_f32};
use crate::scene::{PackScene, Scenario};

/// Largest batch sent through the network at once.
pub const INFER_BATCH: usize = 1024;

/// A trained encoder with everything needed to turn poses into configurations.
#[derive(Debug, Clone)]
pub struct KinnModel {
    scenario: Scenario,
    robot: Robot,
    scene: Option<PackScene>,
    spec: MlpSpec,
    encoder: Encoder,
    head: Head,
    mlp: Mlp,
    device: Device,
}

impl KinnModel {
    /// Assembles a model from its parts (the network must live on `device`, without autodiff).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        scenario: Scenario,
        robot: Robot,
        scene: Option<PackScene>,
        spec: MlpSpec,
        encoder: Encoder,
        head: Head,
        mlp: Mlp,
        device: Device,
    ) -> Self {
        Self {
            scenario,
            robot,
            scene,
            spec,
            encoder,
            head,
            mlp,
            device,
        }
    }

    /// Loads `model.safetensors` + `card.json` from a model directory.
    pub fn load(dir: &Path, device: &Device) -> Result<(Self, ModelCard)> {
        let card = read_card(dir)?;
        let path = dir.join(WEIGHTS_FILE);
        let bytes = std::fs::read(&path).map_err(Error::io(&path))?;
        let found = unbolt_datasets::sha256_hex(&bytes);
        if found != card.weights_sha256 {
            return Err(Error::Model {
                path,
                reason: format!(
                    "SHA-256 {found} differs from the card's {}: the weights were changed or \
                     truncated",
                    card.weights_sha256
                ),
            });
        }
        let spec = card.architecture.spec.clone();
        let weights = weights_from_safetensors(&bytes, &spec, &path)?;
        let mlp = Mlp::from_weights(&spec, &weights, 0, device)?;
        let robot = card.training.robot();
        let encoder = Encoder {
            orientation: card.input.orientation,
            flag: card.input.flag,
            frame: TargetFrame::new(card.input.frame, &robot),
            wrist_centre: card.input.wrist_centre,
            normalisation: card.input.normalisation.clone(),
        };
        if encoder.width() != spec.inputs
            || encoder.normalisation.offset.len() != spec.inputs
            || encoder.normalisation.scale.len() != spec.inputs
        {
            return Err(Error::Model {
                path: dir.join(crate::export::CARD_FILE),
                reason: format!(
                    "the input section describes {} features ({} normalised), the network takes {}",
                    encoder.width(),
                    encoder.normalisation.offset.len(),
                    spec.inputs
                ),
            });
        }
        check_head(&card.output.head, &spec, &robot, card.scenario).map_err(|reason| {
            Error::Model {
                path: dir.join(crate::export::CARD_FILE),
                reason,
            }
        })?;
        let model = Self {
            scenario: card.scenario,
            robot,
            scene: card.scene.clone(),
            spec,
            encoder,
            head: card.output.head.clone(),
            mlp,
            device: device.clone(),
        };
        Ok((model, card))
    }

    /// The scenario.
    pub fn scenario(&self) -> Scenario {
        self.scenario
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The pack scene (MAU).
    pub fn scene(&self) -> Option<&PackScene> {
        self.scene.as_ref()
    }

    /// The head.
    pub fn head(&self) -> &Head {
        &self.head
    }

    /// The network's layer sizes.
    pub fn spec(&self) -> &MlpSpec {
        &self.spec
    }

    /// The network.
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }

    /// The input encoding.
    pub fn encoder(&self) -> &Encoder {
        &self.encoder
    }

    /// Normalised input rows (flattened) of poses, and each pose's frame shift.
    pub fn inputs(&self, poses: &[Pose]) -> (Vec<f32>, Vec<FrameShift>) {
        let mut out = Vec::with_capacity(poses.len() * self.spec.inputs);
        let shifts = poses
            .iter()
            .map(|pose| self.encoder.encode_into(pose, &mut out).1)
            .collect();
        (out, shifts)
    }

    /// Raw network outputs for poses (row-major `[n, outputs]`) and the frame shifts, in
    /// batches of [`INFER_BATCH`].
    pub fn raw_outputs(&self, poses: &[Pose]) -> Result<(Vec<f32>, Vec<FrameShift>)> {
        let mut out = Vec::with_capacity(poses.len() * self.spec.outputs);
        let mut all_shifts = Vec::with_capacity(poses.len());
        for chunk in poses.chunks(INFER_BATCH) {
            let (inputs, shifts) = self.inputs(chunk);
            let x = Tensor::<2>::from_data(
                TensorData::new(inputs, [chunk.len(), self.spec.inputs]),
                &self.device,
            );
            out.extend(read_f32(self.mlp.forward(x), "network output")?);
            all_shifts.extend(shifts);
        }
        Ok((out, all_shifts))
    }

    /// The network's answer for each pose, in the world: a full configuration (WBC) or the
    /// base pose `[x_c, y_c, ψ_c]` (DC).
    pub fn predict(&self, poses: &[Pose]) -> Result<Vec<Vec<f64>>> {
        let (raw, shifts) = self.raw_outputs(poses)?;
        Ok(raw
            .chunks_exact(self.spec.outputs)
            .zip(&shifts)
            .map(|(r, shift)| self.encoder.answer(&self.head, r, shift))
            .collect())
    }

    /// Solves each pose: the network's answer, refined by at most `refine` LM steps where
    /// given (WBC), or completed by the closed-form arm IK from the predicted base (DC); then
    /// verified. Runs the refinement in parallel.
    pub fn solve(&self, poses: &[Pose], refine: Option<&DlsOptions>) -> Result<Vec<Solution>> {
        let predictions = self.predict(poses)?;
        Ok(predictions
            .into_par_iter()
            .zip(poses.par_iter())
            .map(|(prediction, target)| self.finish(prediction, target, refine))
            .collect())
    }

    /// Refines (WBC) or completes (DC) one prediction and verifies it.
    pub fn finish(
        &self,
        prediction: Vec<f64>,
        target: &Pose,
        refine: Option<&DlsOptions>,
    ) -> Solution {
        match self.scenario {
            Scenario::MauDc => {
                let base = [prediction[0], prediction[1], prediction[2]];
                let mut outcome = evaluate_dc_base(&self.robot, self.scene.as_ref(), target, base);
                if refine.is_some()
                    && !outcome.success(Tolerance::EXACT)
                    && let Some(found) =
                        search_dc_base(&self.robot, self.scene.as_ref(), target, base)
                {
                    outcome = found;
                }
                Solution {
                    network: prediction,
                    outcome,
                }
            }
            _ => {
                let mut config = prediction.clone();
                if let Some(options) = refine {
                    self.robot.refine(&mut config, target, options);
                }
                let outcome = evaluate_wbc(&self.robot, self.scene.as_ref(), &config, target);
                Solution {
                    network: prediction,
                    outcome: Outcome { config, ..outcome },
                }
            }
        }
    }
}

/// Checks a card's output head against the network and the robot, so that decoding can never
/// read past the network's outputs.
fn check_head(
    head: &Head,
    spec: &MlpSpec,
    robot: &Robot,
    scenario: Scenario,
) -> std::result::Result<(), String> {
    if head.outputs != spec.outputs {
        return Err(format!(
            "the output head reads {} outputs, the network has {}",
            head.outputs, spec.outputs
        ));
    }
    let expected = match scenario {
        Scenario::MauDc => 3,
        _ => robot.dof(),
    };
    if head.entries.len() != expected {
        return Err(format!(
            "the output head has {} entries, the {scenario} scenario needs {expected}",
            head.entries.len()
        ));
    }
    for e in &head.entries {
        let needed = match e.kind {
            HeadKind::SinCos => 2,
            HeadKind::ScaledTanh { .. } | HeadKind::Linear { .. } => 1,
        };
        if e.columns.len() != needed || e.columns.iter().any(|&c| c >= spec.outputs) {
            return Err(format!(
                "head entry {} reads columns {:?}: needs {needed} below {}",
                e.name, e.columns, spec.outputs
            ));
        }
    }
    Ok(())
}

/// The answer for one pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The head's reading of the network (configuration, or base pose for DC).
    pub network: Vec<f64>,
    /// The final configuration and its verification.
    pub outcome: Outcome,
}

/// LM refinement settings for `steps` iterations at most, stopping below `tolerance`.
pub fn refine_options(steps: usize, tolerance: Tolerance) -> DlsOptions {
    DlsOptions {
        tolerance,
        max_iterations: steps,
        restarts: 0,
        ..DlsOptions::default()
    }
}
