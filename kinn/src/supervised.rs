//! The supervised ANN baseline: the same encoder and head as KINN, trained on closed-form IK
//! solutions with a consistent branch choice (and, for the MAU, a deterministic base rule).

use std::time::Instant;

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unbolt_kinematics::{PlanarBase, Pose, Robot, verify_base};

use crate::config::{KinnConfig, TrainConfig};
use crate::error::{Error, Result};
use crate::inference::KinnModel;
use crate::model::Mlp;
use crate::objective::HeadTensors;
use crate::targets::sample_targets;
use crate::training::{encoder_for, head_for, mlp_spec};
use unbolt_cards::kinn::TargetFrame;
use unbolt_cards::kinn::{Head, HeadEntry, HeadKind};
use unbolt_cards::kinn::{Outcome, PackScene, Scenario};
use unbolt_store::seed;

/// Settings of the ANN baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnnConfig {
    /// Labelled targets (the paper: 50 000).
    pub samples: usize,
    /// Optimisation (epochs × steps_per_epoch steps; `pool` and `validation` are unused).
    pub train: TrainConfig,
}

impl Default for AnnConfig {
    fn default() -> Self {
        Self {
            samples: 50_000,
            train: TrainConfig::default(),
        }
    }
}

/// What the ANN baseline's training produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnnSummary {
    /// Labelled samples kept (targets whose canonical label exists).
    pub samples: usize,
    /// Targets drawn to get them.
    pub drawn: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// Training wall time including labelling, seconds.
    pub train_wall_s: f64,
    /// Mean loss of the last 100 steps.
    pub final_loss: f64,
}

/// The branch the labels use, chosen consistently: the branch of the UR home pose
/// [0, −π/2, π/2, −π/2, −π/2, 0] — shoulder cos(q1 − φ) ≥ 0 (φ the wrist centre's azimuth in
/// the arm base frame), elbow sin q3 ≥ 0, wrist sin q5 ≤ 0 — when it exists, else the first
/// existing one in a fixed order of signatures (wrist flipped first, then elbow, then shoulder);
/// only branches `accept` takes count (the labels use the verified ones).
/// `base` is the MAU's base pose.
pub fn canonical_branch(
    robot: &Robot,
    base: Option<[f64; 3]>,
    target: &Pose,
    accept: &dyn Fn(&[f64; 6]) -> bool,
) -> Option<[f64; 6]> {
    let (branches, world_from_arm_base) = match (robot.base(), base) {
        (Some(planar), Some(b)) => (
            robot.ik_analytic_from_base(target, b).ok()?,
            PlanarBase::world_from_chassis(b[0], b[1], b[2]) * planar.chassis_from_arm_base,
        ),
        (None, _) => (robot.ik_analytic(target).ok()?, *robot.mount()),
        (Some(_), None) => return None,
    };
    let d6 = robot.arm().joints()[5].d;
    let flange = target * robot.tool().inverse();
    let wrist = flange.translation.vector - d6 * (flange.rotation * Vector3::z());
    let local = world_from_arm_base.inverse_transform_point(&wrist.into());
    let phi = local.y.atan2(local.x);
    let signature = |q: &[f64; 6]| {
        (
            (q[0] - phi).cos() >= 0.0,
            q[2].sin() >= 0.0,
            q[4].sin() <= 0.0,
        )
    };
    let order = [
        (true, true, true),
        (true, true, false),
        (true, false, true),
        (true, false, false),
        (false, true, true),
        (false, true, false),
        (false, false, true),
        (false, false, false),
    ];
    order.iter().find_map(|wanted| {
        branches
            .as_slice()
            .iter()
            .find(|q| signature(q) == *wanted && accept(q))
            .copied()
    })
}

/// The deterministic base of the MAU labels: facing the target from outside the pack, on the
/// ray from the pack centre through the target (in pack-normalised coordinates), the front of
/// the footprint `pack_clearance_m + 0.1 m` beyond the pack's edge.
pub fn rule_base(scene: &PackScene, target: &Pose) -> [f64; 3] {
    let t = target.translation.vector;
    let [cx, cy] = scene.pack_center_m;
    let [hx, hy] = [scene.pack_size_m[0] / 2.0, scene.pack_size_m[1] / 2.0];
    let (dx, dy) = ((t.x - cx) / hx, (t.y - cy) / hy);
    let n = dx.hypot(dy);
    let (ux, uy) = if n < 1e-9 {
        (0.0, 1.0)
    } else {
        (dx / n, dy / n)
    };
    // Distance from the target to the pack's boundary along u.
    let exit = |offset: f64, half: f64, u: f64| {
        if u.abs() < 1e-12 {
            f64::INFINITY
        } else {
            ((half - offset * u.signum()) / u.abs()).max(0.0)
        }
    };
    let s = exit(t.x - cx, hx, ux).min(exit(t.y - cy, hy, uy));
    let half_length = unbolt_kinematics::MIR100_FOOTPRINT_M[0] / 2.0;
    let distance = s + scene.pack_clearance_m + 0.1 + half_length;
    [t.x + ux * distance, t.y + uy * distance, (-uy).atan2(-ux)]
}

/// The label of a target: the canonical SAU branch; for MAU WBC the rule base plus the
/// canonical arm branch from it; for DC the rule base. `accept` judges a whole WBC
/// configuration (the ANN takes those that pass the work cell's verification and fit the head). `None` when the label does not exist
/// (unreachable from the rule base, or it breaks the keep-out).
pub fn label(
    scenario: Scenario,
    robot: &Robot,
    scene: Option<&PackScene>,
    target: &Pose,
    accept: &dyn Fn(&[f64]) -> bool,
) -> Option<Vec<f64>> {
    match scenario {
        Scenario::SauWbc => {
            canonical_branch(robot, None, target, &|q| accept(q)).map(|q| q.to_vec())
        }
        Scenario::MauWbc | Scenario::MauDc => {
            let scene = scene?;
            let base = rule_base(scene, target);
            if !verify_base(robot, base, target, &scene.work_cell()).is_empty() {
                return None;
            }
            let arm = canonical_branch(robot, Some(base), target, &|q| {
                let mut c = q.to_vec();
                c.extend(base);
                scenario == Scenario::MauDc || accept(&c)
            })?;
            Some(if scenario == Scenario::MauDc {
                base.to_vec()
            } else {
                let mut c = arm.to_vec();
                c.extend(base);
                c
            })
        }
    }
}

/// The action representation of head entries' values: (cos, sin) per angle, bounded values
/// scaled to [−1, 1]. What the ANN regresses and the DDPG critic reads.
pub fn action_row(head: &Head, values: &[f64]) -> Vec<f32> {
    let mut out = Vec::with_capacity(head.outputs + 2);
    for (entry, &v) in head.entries.iter().zip(values) {
        match entry.kind {
            HeadKind::ScaledTanh { min, max } if is_base_position(entry) => {
                out.push(((v - (min + max) / 2.0) / ((max - min) / 2.0)) as f32);
            }
            _ => out.extend([v.cos() as f32, v.sin() as f32]),
        }
    }
    out
}

/// Width of [`action_row`].
pub fn action_width(head: &Head) -> usize {
    head.entries
        .iter()
        .map(|e| if is_base_position(e) { 1 } else { 2 })
        .sum()
}

/// Whether every arm joint of a configuration (in head order) lies inside its bounded head's
/// range (the base's entries are bounded in the network's frame, not checked here).
fn in_head_ranges(head: &Head, config: &[f64]) -> bool {
    head.entries.iter().zip(config).all(|(e, &v)| match e.kind {
        HeadKind::ScaledTanh { min, max } if !matches!(e.name.as_str(), "x_c" | "y_c") => {
            (min..=max).contains(&v)
        }
        _ => true,
    })
}

/// The base's x_c or y_c: the only entries the action keeps as a scaled value (angles, arm
/// joints confined to a range among them, are (cos, sin)).
fn is_base_position(entry: &HeadEntry) -> bool {
    matches!(entry.kind, HeadKind::ScaledTanh { .. })
        && matches!(entry.name.as_str(), "x_c" | "y_c")
}

/// The same representation of the network's outputs, differentiable (`[batch, width]`).
pub fn action_tensor(head: &Head, out: &HeadTensors) -> Tensor<2> {
    let mut cols = Vec::new();
    let mut arm = 0;
    for entry in &head.entries {
        match (entry.name.as_str(), &entry.kind, &out.base) {
            ("x_c", HeadKind::ScaledTanh { min, max }, Some(b)) => {
                cols.push(
                    b.x.clone()
                        .sub_scalar((min + max) / 2.0)
                        .div_scalar((max - min) / 2.0),
                );
            }
            ("y_c", HeadKind::ScaledTanh { min, max }, Some(b)) => {
                cols.push(
                    b.y.clone()
                        .sub_scalar((min + max) / 2.0)
                        .div_scalar((max - min) / 2.0),
                );
            }
            ("psi_c", _, Some(b)) => {
                cols.push(b.cos_yaw.clone());
                cols.push(b.sin_yaw.clone());
            }
            _ => {
                cols.push(out.cos[arm].clone());
                cols.push(out.sin[arm].clone());
                arm += 1;
            }
        }
    }
    Tensor::cat(cols, 1)
}

/// The ANN baseline's labelled targets: drawn by the scenario's sampler until `samples`
/// canonical closed-form labels exist (labels can be missing near the boundary).
#[derive(Debug, Clone)]
pub struct AnnData {
    /// (target, label) pairs.
    pub samples: Vec<(Pose, Vec<f64>)>,
    /// Targets drawn to get them.
    pub drawn: usize,
    /// Wall time of the drawing and labelling, seconds.
    pub label_wall_s: f64,
}

/// Draws and labels the ANN baseline's training set (once per scenario: every trial of the
/// hyper-parameter search trains on the same labels).
pub fn ann_data(cfg: &KinnConfig, ann: &AnnConfig, seed: u64) -> Result<AnnData> {
    let started = Instant::now();
    let robot = cfg.robot();
    let scene = cfg.scene();
    let cell = cfg.work_cell();
    let head = head_for(cfg);
    let mut samples: Vec<(Pose, Vec<f64>)> = Vec::with_capacity(ann.samples);
    let mut drawn = 0usize;
    let mut round = 0u64;
    while samples.len() < ann.samples {
        let want = (ann.samples - samples.len()) * 11 / 10 + 64;
        let targets = sample_targets(
            &robot,
            &cfg.targets,
            want,
            seed::stream(seed, 0xA_0000 + round),
        )?;
        drawn += targets.len();
        let labelled: Vec<(Pose, Vec<f64>)> = targets
            .par_iter()
            .filter_map(|t| {
                let accept = |q: &[f64]| {
                    in_head_ranges(&head, q)
                        && Outcome::judge(&robot, &cell, q, &t.pose)
                            .violations
                            .is_empty()
                };
                label(cfg.scenario, &robot, scene, &t.pose, &accept).map(|l| (t.pose, l))
            })
            .collect();
        if labelled.is_empty() {
            return Err(Error::Sampling {
                accepted: 0,
                tried: drawn,
                hint: "no target has a canonical closed-form label".into(),
            });
        }
        samples.extend(labelled);
        samples.truncate(ann.samples);
        round += 1;
    }
    Ok(AnnData {
        samples,
        drawn,
        label_wall_s: started.elapsed().as_secs_f64(),
    })
}

/// Trains the ANN baseline for a KINN config's scenario, targets, network and head.
pub fn train_ann(
    cfg: &KinnConfig,
    ann: &AnnConfig,
    seed: u64,
    device: &Device,
    on_step: &mut dyn FnMut(usize, usize),
) -> Result<(KinnModel, AnnSummary)> {
    let data = ann_data(cfg, ann, seed)?;
    fit_ann(cfg, &data, &ann.train, seed, device, on_step)
}

/// Fits the ANN baseline to labelled targets with the optimisation `t` (its `pool` and
/// `validation` are unused). The summary's wall time includes the labelling.
pub fn fit_ann(
    cfg: &KinnConfig,
    data: &AnnData,
    t: &TrainConfig,
    seed: u64,
    device: &Device,
    on_step: &mut dyn FnMut(usize, usize),
) -> Result<(KinnModel, AnnSummary)> {
    let started = Instant::now();
    let robot = cfg.robot();
    let scene = cfg.scene();
    let head = head_for(cfg);
    let spec = mlp_spec(cfg, &head);
    let samples = &data.samples;
    let identity = encoder_for(cfg, None);
    let fit: Vec<Vec<f64>> = samples
        .iter()
        .map(|(pose, _)| identity.encode_raw(pose).raw)
        .collect();
    let encoder = encoder_for(cfg, Some(unbolt_cards::kinn::Normalisation::fit(&fit)));
    let n_in = spec.inputs;
    let width = action_width(&head);
    let mut inputs = Vec::with_capacity(samples.len() * n_in);
    let mut labels = Vec::with_capacity(samples.len() * width);
    for (pose, label) in samples {
        let (_, shift) = encoder.encode_into(pose, &mut inputs);
        let mut values = label.clone();
        TargetFrame::to_network_values(&shift, &mut values, head.base_index());
        labels.extend(action_row(&head, &values));
    }

    let ad = device.clone().autodiff();
    let mut mlp = Mlp::init(&spec, seed::stream(seed, 0xA_1000), 0, &ad);
    let mut optim = AdamConfig::new().init();
    let total = t.total_steps();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed::stream(seed, 0xA_2000));
    let mut recent = Vec::new();
    for step in 0..total {
        let idx: Vec<usize> = (0..t.batch)
            .map(|_| rng.random_range(0..samples.len()))
            .collect();
        let mut x = Vec::with_capacity(t.batch * n_in);
        let mut y = Vec::with_capacity(t.batch * width);
        for &i in &idx {
            x.extend_from_slice(&inputs[i * n_in..(i + 1) * n_in]);
            y.extend_from_slice(&labels[i * width..(i + 1) * width]);
        }
        let x = Tensor::<2>::from_data(TensorData::new(x, [t.batch, n_in]), &ad);
        let y = Tensor::<2>::from_data(TensorData::new(y, [t.batch, width]), &ad);
        let raw = mlp.forward(x);
        let pred = action_tensor(&head, &HeadTensors::decode(&head, &raw));
        let loss = (pred - y).square().sum_dim(1).mean();
        let value = f64::from(loss.clone().into_scalar::<f32>());
        if !value.is_finite() {
            return Err(Error::Diverged { step, loss: value });
        }
        recent.push(value);
        if recent.len() > 100 {
            recent.remove(0);
        }
        let grads = GradientsParams::from_grads(loss.backward(), &mlp);
        mlp = optim.step(t.lr_at(step), mlp, grads);
        on_step(step + 1, total);
    }
    let weights = mlp.weights()?;
    let model = KinnModel::new(
        cfg.scenario,
        robot,
        scene.cloned(),
        cfg.work_cell(),
        spec.clone(),
        encoder,
        head,
        Mlp::from_weights(&spec, &weights, 0, device)?,
        device.clone(),
    );
    let summary = AnnSummary {
        samples: samples.len(),
        drawn: data.drawn,
        steps: total,
        train_wall_s: data.label_wall_s + started.elapsed().as_secs_f64(),
        final_loss: recent.iter().sum::<f64>() / recent.len().max(1) as f64,
    };
    Ok((model, summary))
}

#[cfg(test)]
mod tests {
    use super::*;
    use unbolt_cards::kinn::TargetSpec;

    #[test]
    fn labels_reach_their_targets_with_one_branch() {
        let robot = Robot::sau();
        let targets = sample_targets(&robot, &TargetSpec::Workspace, 200, 1).unwrap();
        let mut kept = 0;
        for t in &targets {
            if let Some(q) = label(Scenario::SauWbc, &robot, None, &t.pose, &|_| true) {
                kept += 1;
                let (p, r) = unbolt_kinematics::pose_error(&robot.fk_unchecked(&q), &t.pose);
                assert!(p < 1e-9 && r < 1e-9);
            }
        }
        // Every target is the FK of a configuration, so some branch always exists.
        assert_eq!(kept, 200);
        let scene = PackScene::default();
        let mau = scene.robot();
        let targets = sample_targets(&mau, &TargetSpec::Pack(scene.clone()), 200, 2).unwrap();
        let mut kept = 0;
        for t in &targets {
            if let Some(q) = label(Scenario::MauWbc, &mau, Some(&scene), &t.pose, &|_| true) {
                kept += 1;
                let (p, r) = unbolt_kinematics::pose_error(&mau.fk_unchecked(&q), &t.pose);
                assert!(p < 1e-9 && r < 1e-9);
            }
        }
        assert!(kept > 100, "{kept}");
    }
}
