//! Training configs (`experiments/kinn/<scenario>.toml`): parsed into our own structs with
//! defaults and unknown-key errors, validated, and written back resolved into run directories.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use unbolt_kinematics::{Robot, WorkCell};

use crate::error::{Error, Result};
use unbolt_cards::kinn::Activation;
use unbolt_cards::kinn::FrameKind;
use unbolt_cards::kinn::{AngleHead, OrientationInput};
use unbolt_cards::kinn::{PackScene, Scenario, TargetSpec};

/// A KINN training run: scenario, targets, network, loss and optimisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KinnConfig {
    /// Which Fig. 8 scenario.
    pub scenario: Scenario,
    /// Seed of every random choice (initial weights, targets, batches).
    pub seed: u64,
    /// Where the targets come from.
    pub targets: TargetSpec,
    /// The encoder network.
    pub model: ModelConfig,
    /// The loss.
    pub loss: LossConfig,
    /// Optimisation.
    pub train: TrainConfig,
}

impl Default for KinnConfig {
    fn default() -> Self {
        Self {
            scenario: Scenario::SauWbc,
            seed: 1,
            targets: TargetSpec::Workspace,
            model: ModelConfig::default(),
            loss: LossConfig::default(),
            train: TrainConfig::default(),
        }
    }
}

/// The encoder network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Hidden nonlinearity.
    pub activation: Activation,
    /// How the target orientation enters the network.
    pub orientation: OrientationInput,
    /// How joint angles leave it.
    pub angle_head: AngleHead,
    /// Which frame targets are shown in (`world`, or `equivariant`: the robot's symmetry
    /// factored out, see the frame module).
    pub frame: FrameKind,
    /// Equivariant MAU frame: the base offset from the target is bounded by ± this, metres.
    pub relative_base_m: f64,
    /// Append the target's wrist centre (in the network's frame) to the inputs.
    pub wrist_centre: bool,
    /// Arm joints confined to a range, radians (`q2 = [-3.14159, 0.0]`): each leaves the network
    /// through a bounded head inside it instead of the angle head (a branch prior; WBC only).
    pub angle_ranges: BTreeMap<String, [f64; 2]>,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256, 256],
            activation: Activation::Silu,
            orientation: OrientationInput::SixD,
            angle_head: AngleHead::Sincos,
            frame: FrameKind::World,
            relative_base_m: 1.6,
            wrist_centre: false,
            angle_ranges: BTreeMap::new(),
        }
    }
}

/// How per-sample errors are turned into the loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LossKind {
    /// Eq. 18 as written: mean of the squared (normalised) errors.
    Squared,
    /// Mean of √(squared error + δ²): the same minimiser per sample, but a sample's pull does
    /// not grow with its error, so the rare hard targets do not dominate the easy majority.
    Norm,
}

/// The loss (eq. 18 and, for DC, the solvability and keep-out hinges).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossConfig {
    /// Squared or norm form.
    pub kind: LossKind,
    /// Position errors are divided by this before squaring, metres.
    pub position_scale_m: f64,
    /// λ of eq. 18: weight of the orientation term ‖R̂ − R‖²_F (≈ 2θ² for a small angle θ).
    pub orientation_weight: f64,
    /// δ of the norm form (in normalised error units).
    pub norm_delta: f64,
    /// Weight of the joint-limit penalty Σ relu(|q − mid| − half)² (linear angle heads; the
    /// bounded heads stay inside the limits by construction).
    pub limit_weight: f64,
    /// DC: elbow-reach margin the base should leave, metres.
    pub reach_margin_m: f64,
    /// DC: margin outside the shoulder-offset cylinder, metres.
    pub cylinder_margin_m: f64,
    /// Weight of the keep-out hinges of the MAU base (footprint from the pack and from the
    /// target): DC always (it must be positive), MAU WBC when positive (the default, 1: the
    /// paper's WBC loss alone drives the chassis into the pack); unused for the SAU.
    pub keep_out_weight: f64,
    /// Extra clearance the keep-out hinges ask for beyond the scene's, metres.
    pub keep_out_margin_m: f64,
    /// Extra points sampled along each footprint edge by the keep-out term.
    pub keep_out_edge_points: usize,
}

impl Default for LossConfig {
    fn default() -> Self {
        Self {
            kind: LossKind::Squared,
            position_scale_m: 0.1,
            orientation_weight: 1.0,
            norm_delta: 1e-3,
            limit_weight: 10.0,
            reach_margin_m: 0.08,
            cylinder_margin_m: 0.08,
            keep_out_weight: 1.0,
            keep_out_margin_m: 0.03,
            keep_out_edge_points: 3,
        }
    }
}

/// Optimisation: Adam with linear warm-up and cosine decay from `lr` to `lr_final`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Epochs; a checkpoint and a metrics row are written after each.
    pub epochs: usize,
    /// Optimiser steps per epoch.
    pub steps_per_epoch: usize,
    /// Targets per step.
    pub batch: usize,
    /// Peak learning rate.
    pub lr: f64,
    /// Learning rate at the last step.
    pub lr_final: f64,
    /// Steps of linear warm-up from 0 to `lr`.
    pub warmup_steps: usize,
    /// Training targets sampled once up front and drawn from with replacement; 0 samples fresh
    /// targets for every step (cheap for the SAU, slow for the pack scene).
    pub pool: usize,
    /// Held-out targets evaluated after every epoch.
    pub validation: usize,
    /// Targets the input normalisation is fitted on.
    pub normalisation_fit: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: 20,
            steps_per_epoch: 500,
            batch: 1024,
            lr: 1e-3,
            lr_final: 1e-5,
            warmup_steps: 200,
            pool: 0,
            validation: 2048,
            normalisation_fit: 16384,
        }
    }
}

impl TrainConfig {
    /// Total optimiser steps.
    pub fn total_steps(&self) -> usize {
        self.epochs * self.steps_per_epoch
    }

    /// Learning rate at a (0-based) global step.
    pub fn lr_at(&self, step: usize) -> f64 {
        if step < self.warmup_steps {
            return self.lr * (step + 1) as f64 / self.warmup_steps as f64;
        }
        // The last step lands exactly on `lr_final`.
        let span = (self.total_steps().saturating_sub(self.warmup_steps))
            .saturating_sub(1)
            .max(1) as f64;
        let t = ((step - self.warmup_steps) as f64 / span).min(1.0);
        self.lr_final + 0.5 * (self.lr - self.lr_final) * (1.0 + (std::f64::consts::PI * t).cos())
    }
}

impl KinnConfig {
    /// Reads and validates a config file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(Error::io(path))?;
        Self::from_toml(&text, path)
    }

    /// Parses and validates TOML text; `path` names it in errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self> {
        let cfg: KinnConfig = toml::from_str(text).map_err(|e| Error::Config {
            path: path.to_path_buf(),
            reason: unbolt_store::describe_at(text, e.span(), e.message()),
        })?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// The resolved config as TOML (every default written out), for run directories and cards.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::Config {
            path: PathBuf::from("<resolved config>"),
            reason: e.to_string(),
        })
    }

    /// The scenario's robot (the MAU confined to the scene's floor region).
    pub fn robot(&self) -> Robot {
        self.targets.robot(self.scenario)
    }

    /// Checks `model.angle_ranges`: arm joints of the scenario's robot, each range finite,
    /// non-empty and inside the joint's limits; none for DC (its network has no arm head).
    fn validate_angle_ranges(&self, path: &Path) -> Result<()> {
        let robot = self.robot();
        let names = robot.joint_names();
        let limits = robot.limits();
        let arm = robot.arm().dof();
        for (name, &[min, max]) in &self.model.angle_ranges {
            let key = format!("model.angle_ranges.{name}");
            let invalid = |expected: String| Error::InvalidValue {
                path: path.to_path_buf(),
                key: key.clone(),
                found: format!("[{min}, {max}]"),
                expected,
            };
            if self.scenario == Scenario::MauDc {
                return Err(invalid(
                    "nothing: the DC network answers the base only, it has no arm head".into(),
                ));
            }
            let Some(i) = names[..arm].iter().position(|n| n == name) else {
                return Err(invalid(format!(
                    "an arm joint of the robot ({})",
                    names[..arm].join(", ")
                )));
            };
            let l = &limits[i];
            if !(min.is_finite() && max.is_finite() && min < max && l.min <= min && max <= l.max) {
                return Err(invalid(format!(
                    "min < max inside the joint's limits [{}, {}]",
                    l.min, l.max
                )));
            }
        }
        Ok(())
    }

    /// Checks every value against its admissible range.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let invalid = |key: &str, found: String, expected: &str| Error::InvalidValue {
            path: path.to_path_buf(),
            key: key.to_string(),
            found,
            expected: expected.to_string(),
        };
        match (&self.targets, self.scenario) {
            (TargetSpec::Workspace, Scenario::MauWbc | Scenario::MauDc) => {
                return Err(invalid(
                    "targets.kind",
                    "workspace".into(),
                    "the MAU scenarios need kind = \"pack\" (a floor region and a pack to keep out of)",
                ));
            }
            (TargetSpec::Pack(scene), _) => {
                scene.validate().map_err(|(key, found, expected)| {
                    invalid(&format!("targets.{key}"), found, &expected)
                })?;
            }
            (TargetSpec::Workspace, Scenario::SauWbc) => {}
        }
        if self.model.hidden.is_empty() || self.model.hidden.contains(&0) {
            return Err(invalid(
                "model.hidden",
                format!("{:?}", self.model.hidden),
                "at least one hidden layer, every width positive",
            ));
        }
        self.validate_angle_ranges(path)?;
        let t = &self.train;
        for (key, v) in [
            ("train.epochs", t.epochs),
            ("train.steps_per_epoch", t.steps_per_epoch),
            ("train.batch", t.batch),
            ("train.validation", t.validation),
            ("train.normalisation_fit", t.normalisation_fit),
        ] {
            if v == 0 {
                return Err(invalid(key, "0".into(), "at least 1"));
            }
        }
        if !(t.lr > 0.0 && t.lr.is_finite() && t.lr_final >= 0.0 && t.lr_final <= t.lr) {
            return Err(invalid(
                "train.lr",
                format!("lr {} lr_final {}", t.lr, t.lr_final),
                "0 <= lr_final <= lr, lr > 0",
            ));
        }
        let l = &self.loss;
        for (key, v) in [
            ("loss.position_scale_m", l.position_scale_m),
            ("loss.norm_delta", l.norm_delta),
            ("loss.reach_margin_m", l.reach_margin_m),
            ("loss.cylinder_margin_m", l.cylinder_margin_m),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(invalid(key, v.to_string(), "positive and finite"));
            }
        }
        for (key, v) in [
            ("loss.orientation_weight", l.orientation_weight),
            ("loss.limit_weight", l.limit_weight),
            ("loss.keep_out_weight", l.keep_out_weight),
            ("loss.keep_out_margin_m", l.keep_out_margin_m),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(invalid(key, v.to_string(), "non-negative and finite"));
            }
        }
        if self.scenario == Scenario::MauDc && l.keep_out_weight <= 0.0 {
            return Err(invalid(
                "loss.keep_out_weight",
                l.keep_out_weight.to_string(),
                "positive: decoupled control is trained to keep the base out of the pack",
            ));
        }
        Ok(())
    }

    /// The pack scene of the config, if its targets come from one.
    pub fn scene(&self) -> Option<&PackScene> {
        self.targets.scene()
    }

    /// The work cell every answer is verified against (the scene's, or the default cell for
    /// the whole workspace).
    pub fn work_cell(&self) -> WorkCell {
        self.targets.work_cell()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn typos_and_bad_values_name_the_key() {
        let path = Path::new("experiments/kinn/x.toml");
        let err = KinnConfig::from_toml("[train]\nepochz = 3\n", path).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("x.toml") && msg.contains("epochz"), "{msg}");
        let err = KinnConfig::from_toml("[train]\nlr = -1.0\n", path).unwrap_err();
        assert!(err.to_string().contains("train.lr"), "{err}");
        let err = KinnConfig::from_toml("scenario = \"mau-wbc\"\n", path).unwrap_err();
        assert!(err.to_string().contains("targets.kind"), "{err}");
        let ok = KinnConfig::from_toml(
            "scenario = \"mau-dc\"\n[targets]\nkind = \"pack\"\n[loss]\nkeep_out_weight = 1.0\n",
            path,
        )
        .unwrap();
        // A resolved config reads back to itself.
        let back = KinnConfig::from_toml(&ok.to_toml().unwrap(), path).unwrap();
        assert_eq!(ok, back);
    }

    #[test]
    fn angle_ranges_name_the_joint_and_what_is_wrong() {
        let path = Path::new("experiments/kinn/x.toml");
        let ok = KinnConfig::from_toml("[model]\nangle_ranges = { q2 = [-3.0, 0.0] }\n", path);
        assert!(ok.is_ok(), "{ok:?}");
        for (text, wanted) in [
            (
                "[model]\nangle_ranges = { q9 = [-1.0, 0.0] }\n",
                "an arm joint",
            ),
            (
                "[model]\nangle_ranges = { q2 = [0.0, -1.0] }\n",
                "min < max",
            ),
            (
                "[model]\nangle_ranges = { q2 = [-9.0, 0.0] }\n",
                "inside the joint's limits",
            ),
            (
                "scenario = \"mau-dc\"\n[targets]\nkind = \"pack\"\n[model]\n\
                 angle_ranges = { q2 = [-3.0, 0.0] }\n",
                "no arm head",
            ),
        ] {
            let err = KinnConfig::from_toml(text, path).unwrap_err().to_string();
            assert!(
                err.contains("x.toml")
                    && err.contains("model.angle_ranges.")
                    && err.contains(wanted),
                "{err}"
            );
        }
    }

    #[test]
    fn schedule_warms_up_then_decays_to_the_final_rate() {
        let t = TrainConfig {
            epochs: 2,
            steps_per_epoch: 50,
            warmup_steps: 10,
            lr: 1e-3,
            lr_final: 1e-5,
            ..TrainConfig::default()
        };
        assert!((t.lr_at(0) - 1e-4).abs() < 1e-12);
        assert!((t.lr_at(9) - 1e-3).abs() < 1e-12);
        assert!((t.lr_at(10) - 1e-3).abs() < 1e-12);
        assert!((t.lr_at(99) - 1e-5).abs() < 1e-12);
        assert!(t.lr_at(50) < t.lr_at(20));
    }
}
