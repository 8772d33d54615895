//! The training objective: raw network outputs → head → decoder → loss (eq. 18 for WBC; the
//! solvability and keep-out hinges for DC).

use burn::tensor::Tensor;

use crate::config::{KinnConfig, LossConfig, LossKind};
use crate::decoder::{BaseBatch, FkDecoder, FrameBatch, KeepOutDecoder, SolvabilityDecoder};
use unbolt_cards::kinn::FrameKind;
use unbolt_cards::kinn::{Head, HeadKind};
use unbolt_cards::kinn::{PackScene, Scenario};

/// What the head makes of raw outputs, as tensors (`[batch, 1]` each).
#[derive(Debug, Clone)]
pub struct HeadTensors {
    /// cos q_i of the arm joints (WBC).
    pub cos: Vec<Tensor<2>>,
    /// sin q_i of the arm joints (WBC).
    pub sin: Vec<Tensor<2>>,
    /// The base pose (MAU).
    pub base: Option<BaseBatch>,
    /// Σ of the squared joint-limit excess of linear heads, if any.
    pub limit_excess: Option<Tensor<2>>,
}

/// Keeps the (cos, sin) normalisation differentiable at the origin.
const PAIR_EPS: f64 = 1e-12;

impl HeadTensors {
    /// Reads raw outputs `[batch, head.outputs]` through the head.
    pub fn decode(head: &Head, raw: &Tensor<2>) -> Self {
        let mut cos = Vec::new();
        let mut sin = Vec::new();
        let mut base_x = None;
        let mut base_y = None;
        let mut base_yaw = None;
        let mut limit_excess: Option<Tensor<2>> = None;
        for entry in &head.entries {
            let col = |k: usize| raw.clone().narrow(1, entry.columns[k], 1);
            let is_base = matches!(entry.name.as_str(), "x_c" | "y_c" | "psi_c");
            match entry.kind {
                HeadKind::SinCos => {
                    let (a, b) = (col(0), col(1));
                    let norm = (a.clone().square() + b.clone().square())
                        .add_scalar(PAIR_EPS)
                        .sqrt();
                    let (c, s) = (a / norm.clone(), b / norm);
                    if is_base {
                        base_yaw = Some((c, s));
                    } else {
                        cos.push(c);
                        sin.push(s);
                    }
                }
                HeadKind::ScaledTanh { min, max } => {
                    let v = col(0)
                        .tanh()
                        .add_scalar(1.0)
                        .mul_scalar((max - min) / 2.0)
                        .add_scalar(min);
                    match entry.name.as_str() {
                        "x_c" => base_x = Some(v),
                        "y_c" => base_y = Some(v),
                        // An arm joint confined to a range.
                        _ => {
                            cos.push(v.clone().cos());
                            sin.push(v.sin());
                        }
                    }
                }
                HeadKind::Linear { scale } => {
                    let angle = col(0).mul_scalar(scale);
                    let [lo, hi] = entry.limits;
                    let excess = angle
                        .clone()
                        .sub_scalar((lo + hi) / 2.0)
                        .abs()
                        .sub_scalar((hi - lo) / 2.0)
                        .clamp_min(0.0)
                        .square();
                    limit_excess = Some(match limit_excess {
                        Some(e) => e + excess,
                        None => excess,
                    });
                    cos.push(angle.clone().cos());
                    sin.push(angle.sin());
                }
            }
        }
        let base = match (base_x, base_y, base_yaw) {
            (Some(x), Some(y), Some((cos_yaw, sin_yaw))) => Some(BaseBatch {
                x,
                y,
                cos_yaw,
                sin_yaw,
            }),
            _ => None,
        };
        Self {
            cos,
            sin,
            base,
            limit_excess,
        }
    }
}

/// One training batch as tensors.
#[derive(Debug, Clone)]
pub struct BatchTensors {
    /// Normalised features, `[batch, inputs]`.
    pub inputs: Tensor<2>,
    /// Targets in the network's frame (constants).
    pub target: FrameBatch,
    /// Target floor positions in the world, `[batch, 2]`.
    pub target_xy: Tensor<2>,
    /// Planar shift of each target `[x, y, cos h, sin h]`, `[batch, 4]` (identity rows when
    /// the frame is not planar).
    pub planar: Tensor<2>,
}

impl BaseBatch {
    /// A base pose answered relative to shifted targets, back in the world.
    pub fn to_world(&self, planar: &Tensor<2>) -> BaseBatch {
        let col = |k: usize| planar.clone().narrow(1, k, 1);
        let (tx, ty, ch, sh) = (col(0), col(1), col(2), col(3));
        BaseBatch {
            x: tx + ch.clone() * self.x.clone() - sh.clone() * self.y.clone(),
            y: ty + sh.clone() * self.x.clone() + ch.clone() * self.y.clone(),
            cos_yaw: ch.clone() * self.cos_yaw.clone() - sh.clone() * self.sin_yaw.clone(),
            sin_yaw: sh * self.cos_yaw.clone() + ch * self.sin_yaw.clone(),
        }
    }
}

/// The scenario's loss.
#[derive(Debug, Clone)]
pub struct Objective {
    scenario: Scenario,
    head: Head,
    fk: FkDecoder,
    solvability: Option<SolvabilityDecoder>,
    keep_out: Option<(KeepOutDecoder, PackScene)>,
    loss: LossConfig,
    /// Whether the base is answered relative to the (shifted) target.
    relative_base: bool,
}

/// A loss and its parts, each averaged over the batch (`[1]`).
#[derive(Debug, Clone)]
pub struct LossTerms {
    /// What is minimised.
    pub total: Tensor<1>,
}

impl Objective {
    /// The objective of a config.
    pub fn new(cfg: &KinnConfig, head: Head) -> Self {
        let robot = cfg.robot();
        let keep_out = cfg
            .scene()
            .filter(|_| cfg.loss.keep_out_weight > 0.0 && robot.base().is_some())
            .map(|scene| {
                (
                    KeepOutDecoder::new(scene, cfg.loss.keep_out_edge_points),
                    scene.clone(),
                )
            });
        Self {
            scenario: cfg.scenario,
            head,
            fk: FkDecoder::new(&robot),
            solvability: (cfg.scenario == Scenario::MauDc).then(|| SolvabilityDecoder::new(&robot)),
            keep_out,
            loss: cfg.loss.clone(),
            relative_base: cfg.model.frame == FrameKind::Equivariant && robot.base().is_some(),
        }
    }

    /// The head the objective reads raw outputs with.
    pub fn head(&self) -> &Head {
        &self.head
    }

    /// Loss of raw outputs `[batch, outputs]` on a batch.
    pub fn loss(&self, raw: &Tensor<2>, batch: &BatchTensors) -> LossTerms {
        let out = HeadTensors::decode(&self.head, raw);
        let l = &self.loss;
        let mut per_sample = match (self.scenario, &self.solvability, &out.base) {
            (Scenario::MauDc, Some(solv), Some(base)) => {
                let s = solv.forward(&batch.target, base);
                let reach = s
                    .reach_margin
                    .neg()
                    .add_scalar(l.reach_margin_m)
                    .clamp_min(0.0)
                    .div_scalar(l.reach_margin_m)
                    .square();
                let cylinder = s
                    .cylinder_margin
                    .neg()
                    .add_scalar(l.cylinder_margin_m)
                    .clamp_min(0.0)
                    .div_scalar(l.cylinder_margin_m)
                    .square();
                reach + cylinder
            }
            _ => {
                let pose = self.fk.forward(&out.cos, &out.sin, out.base.as_ref());
                let t = &batch.target;
                let position = (pose.p - t.p.clone())
                    .square()
                    .sum_dim(1)
                    .div_scalar(l.position_scale_m * l.position_scale_m);
                let rotation = (pose.x - t.x.clone()).square().sum_dim(1)
                    + (pose.y - t.y.clone()).square().sum_dim(1)
                    + (pose.z - t.z.clone()).square().sum_dim(1);
                position + rotation.mul_scalar(l.orientation_weight)
            }
        };
        if let (Some((decoder, scene)), Some(base)) = (&self.keep_out, &out.base) {
            let world = if self.relative_base {
                base.to_world(&batch.planar)
            } else {
                base.clone()
            };
            let c = decoder.forward(&world, &batch.target_xy);
            let hinge = |distance: Tensor<2>, required: f64| {
                let scale = required.max(0.05);
                distance
                    .neg()
                    .add_scalar(required)
                    .clamp_min(0.0)
                    .div_scalar(scale)
                    .square()
            };
            let keep = hinge(c.pack_m, scene.pack_clearance_m + l.keep_out_margin_m)
                + hinge(c.target_m, scene.target_clearance_m + l.keep_out_margin_m);
            per_sample = per_sample + keep.mul_scalar(l.keep_out_weight);
        }
        if let Some(excess) = out.limit_excess {
            per_sample = per_sample + excess.mul_scalar(l.limit_weight);
        }
        let total = match l.kind {
            LossKind::Squared => per_sample.mean(),
            LossKind::Norm => per_sample
                .add_scalar(l.norm_delta * l.norm_delta)
                .sqrt()
                .sub_scalar(l.norm_delta)
                .mean(),
        };
        LossTerms { total }
    }
}
