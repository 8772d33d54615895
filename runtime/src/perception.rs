//! The two perception networks at run time: a model directory each, their outputs decoded by
//! the card into a pose estimate and the φ of every predicate they produce, and the symbols
//! φᵢ ≥ τᵢ (eq. 2) of the card's thresholds.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;
use unbolt_cards::{CardHeader, HeadLayout, symbolic_state};

use crate::error::{Error, Result};
use crate::{ForceNet, VisionNet};

/// Which model produced a reading: family, version and the SHA-256 of its weights.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ModelRef {
    /// The family in the model store.
    pub family: String,
    /// Its version.
    pub version: String,
    /// SHA-256 of `model.safetensors`.
    pub weights_sha256: String,
}

impl ModelRef {
    fn of(header: &CardHeader) -> Self {
        Self {
            family: header.family.clone(),
            version: header.version.clone(),
            weights_sha256: header.weights_sha256.clone(),
        }
    }
}

/// The screw pose a network estimated: camera (tool) frame, metres and radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseEstimate {
    /// Lateral x (m).
    pub x: f64,
    /// Lateral y (m).
    pub y: f64,
    /// Along the optical axis (m); for the force network the axial offset.
    pub z: f64,
    /// Tilt about x (rad).
    pub tilt_x: f64,
    /// Tilt about y (rad).
    pub tilt_y: f64,
    /// Yaw about the screw axis (rad), modulo the head's symmetry.
    pub yaw: f64,
}

/// What the vision network says about one RGB-D frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VisionReading {
    /// The screw pose in the camera frame.
    pub pose: PoseEstimate,
    /// Softmax over the card's classes.
    pub class_probs: Vec<f64>,
    /// Softmax over rust levels (none, surface, severe).
    pub rust_probs: Vec<f64>,
    /// φ of each vision predicate this reading decides (`pattern`, `target_aim`,
    /// `target_clear`, `target_rust`, `complete_recognize`, `familiar_scenes`).
    pub phi: BTreeMap<String, f64>,
    /// The predicates that hold, φ ≥ τ.
    pub symbols: Vec<String>,
}

/// What the force network says about one exploration trace.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ForceReading {
    /// The misalignment of the sleeve on the head it estimated.
    pub misalignment: PoseEstimate,
    /// φ of `clamped` and of the screw coming out (`disassembled`).
    pub phi: BTreeMap<String, f64>,
    /// The predicates that hold, φ ≥ τ.
    pub symbols: Vec<String>,
}

/// The vision and force networks of a cell, each from its model directory.
pub struct Perception {
    /// The vision network.
    pub vision: VisionNet,
    /// The force network.
    pub force: ForceNet,
    /// Where each came from.
    pub dirs: (PathBuf, PathBuf),
}

fn sigmoid(v: f32) -> f64 {
    1.0 / (1.0 + (-f64::from(v)).exp())
}

fn softmax(v: &[f32]) -> Vec<f64> {
    let max = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let e: Vec<f64> = v.iter().map(|x| f64::from(x - max).exp()).collect();
    let sum: f64 = e.iter().sum();
    e.iter().map(|x| x / sum).collect()
}

fn head<'r>(dir: &Path, heads: &[HeadLayout], row: &'r [f32], name: &str) -> Result<&'r [f32]> {
    heads
        .iter()
        .find(|h| h.name == name)
        .and_then(|h| row.get(h.start..h.start + h.len))
        .filter(|s| !s.is_empty())
        .ok_or_else(|| Error::Model {
            path: dir.to_path_buf(),
            reason: format!("the output layer has no head `{name}` of the expected width"),
        })
}

impl Perception {
    /// Loads both networks (each checked against its card's weights hash).
    pub fn load(vision_dir: &Path, force_dir: &Path) -> Result<Self> {
        Ok(Self {
            vision: VisionNet::load(vision_dir)?,
            force: ForceNet::load(force_dir)?,
            dirs: (vision_dir.to_path_buf(), force_dir.to_path_buf()),
        })
    }

    /// The vision model's identity.
    pub fn vision_model(&self) -> ModelRef {
        ModelRef::of(&self.vision.card().header)
    }

    /// The force model's identity.
    pub fn force_model(&self) -> ModelRef {
        ModelRef::of(&self.force.card().header)
    }

    /// Reads one frame: `image_px² × 3` RGB bytes and, for an RGB-D network, the depth units.
    pub fn see(&self, rgb: &[u8], depth: Option<&[u16]>) -> Result<VisionReading> {
        let dir = &self.dirs.0;
        let input = self.vision.encode(rgb, depth)?;
        let (row, features) = self.vision.forward(&input, 1)?;
        let body = &self.vision.card().body;
        let heads = &body.architecture.heads;
        let norm = &body.normalisation;
        let pos = head(dir, heads, &row, "position")?;
        let ori = head(dir, heads, &row, "orientation")?;
        let class_probs = softmax(head(dir, heads, &row, "class")?);
        let rust_probs = softmax(head(dir, heads, &row, "rust")?);
        if pos.len() < 3 || ori.len() < 4 {
            return Err(Error::Model {
                path: dir.to_path_buf(),
                reason: "the position head needs 3 outputs and the orientation head 4".into(),
            });
        }
        let best = (0..class_probs.len())
            .max_by(|&a, &b| class_probs[a].total_cmp(&class_probs[b]))
            .unwrap_or(0);
        // The yaw is learned as (cos, sin) of order × yaw; the order is the head's symmetry.
        let order = body
            .classes
            .get(best)
            .map_or(1.0, |c| std::f64::consts::TAU / c.yaw_period_rad);
        let position: [f64; 3] = std::array::from_fn(|i| {
            f64::from(pos[i]) * norm.position_std_m[i] + norm.position_mean_m[i]
        });
        let pose = PoseEstimate {
            x: position[0],
            y: position[1],
            z: position[2],
            tilt_x: f64::from(ori[0]) * norm.tilt_std_rad,
            tilt_y: f64::from(ori[1]) * norm.tilt_std_rad,
            yaw: f64::from(ori[3]).atan2(f64::from(ori[2])) / order,
        };
        let severe = rust_probs.last().copied().unwrap_or(0.0);
        let phi = BTreeMap::from([
            (
                "pattern".to_string(),
                sigmoid(head(dir, heads, &row, "pattern")?[0]),
            ),
            (
                "target_aim".to_string(),
                sigmoid(head(dir, heads, &row, "aligned")?[0]),
            ),
            (
                "target_clear".to_string(),
                1.0 - sigmoid(head(dir, heads, &row, "obstacle")?[0]),
            ),
            ("target_rust".to_string(), severe),
            ("complete_recognize".to_string(), class_probs[best]),
            (
                "familiar_scenes".to_string(),
                body.familiarity.familiarity(&features),
            ),
        ]);
        let symbols = symbolic_state(&phi, &body.predicates.thresholds);
        Ok(VisionReading {
            pose,
            class_probs,
            rust_probs,
            phi,
            symbols,
        })
    }

    /// Reads one exploration trace (`raw_steps` wrench samples of the card).
    pub fn feel(&self, wrench: &[[f32; 6]]) -> Result<ForceReading> {
        let dir = &self.dirs.1;
        let body = &self.force.card().body;
        let norm = &body.normalisation;
        if wrench.len() < norm.raw_steps {
            return Err(Error::Model {
                path: dir.to_path_buf(),
                reason: format!(
                    "the network reads {} wrench samples, the trace has {}",
                    norm.raw_steps,
                    wrench.len()
                ),
            });
        }
        let input = norm.normalise(&wrench[..norm.raw_steps]);
        let row = self.force.forward(&input, 1)?;
        let heads = &body.architecture.heads;
        let m = norm.decode_pose(head(dir, heads, &row, "pose")?);
        let phi = BTreeMap::from([
            (
                "clamped".to_string(),
                sigmoid(head(dir, heads, &row, "clamped")?[0]),
            ),
            (
                "disassembled".to_string(),
                sigmoid(head(dir, heads, &row, "screw_out")?[0]),
            ),
        ]);
        let symbols = symbolic_state(&phi, &body.predicates.thresholds);
        Ok(ForceReading {
            misalignment: PoseEstimate {
                x: m[0],
                y: m[1],
                z: m[2],
                tilt_x: m[3],
                tilt_y: m[4],
                yaw: m[5],
            },
            phi,
            symbols,
        })
    }
}
