//! Model directories: `model.safetensors` (PyTorch/candle layout) and `card.json`, which
//! carries everything needed to use the network without this code.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use unbolt_datasets::{ModelStore, sha256_hex, write_atomic};
use unbolt_kinematics::RobotDescription;

use crate::config::KinnConfig;
use crate::error::{Error, Result};
use crate::features::{Head, Normalisation, OrientationInput};
use crate::frame::FrameKind;
use crate::model::MlpSpec;
use crate::scene::{PackScene, Scenario};
use crate::training::Trained;

/// Name of the weights file in a model directory.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// Name of the card in a model directory.
pub const CARD_FILE: &str = "card.json";
/// Format tag of KINN cards.
pub const CARD_FORMAT: &str = "unbolt-kinn-card/1";

/// Safetensors bytes of MLP weights given in burn's layout (`[fan_in × fan_out]`), stored as
/// `layers.{i}.weight` `[fan_out, fan_in]` and `layers.{i}.bias` `[fan_out]`, f32 little-endian.
pub fn weights_to_safetensors(
    spec: &MlpSpec,
    weights: &[(Vec<f32>, Vec<f32>)],
    metadata: Option<HashMap<String, String>>,
) -> Result<Vec<u8>> {
    let sizes = spec.layer_sizes();
    let mut buffers: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for (i, ((w, b), &(fan_in, fan_out))) in weights.iter().zip(&sizes).enumerate() {
        let mut transposed = Vec::with_capacity(w.len() * 4);
        for o in 0..fan_out {
            for k in 0..fan_in {
                transposed.extend(w[k * fan_out + o].to_le_bytes());
            }
        }
        buffers.push((
            format!("layers.{i}.weight"),
            vec![fan_out, fan_in],
            transposed,
        ));
        let bias: Vec<u8> = b.iter().flat_map(|v| v.to_le_bytes()).collect();
        buffers.push((format!("layers.{i}.bias"), vec![fan_out], bias));
    }
    let views: Vec<(String, TensorView<'_>)> = buffers
        .iter()
        .map(|(name, shape, data)| {
            TensorView::new(Dtype::F32, shape.clone(), data)
                .map(|v| (name.clone(), v))
                .map_err(|e| Error::Model {
                    path: WEIGHTS_FILE.into(),
                    reason: format!("{name}: {e}"),
                })
        })
        .collect::<Result<_>>()?;
    safetensors::serialize(views, metadata).map_err(|e| Error::Model {
        path: WEIGHTS_FILE.into(),
        reason: e.to_string(),
    })
}

/// Reads MLP weights written by [`weights_to_safetensors`] back into burn's layout, checking
/// every name, dtype and shape against `spec`.
pub fn weights_from_safetensors(
    bytes: &[u8],
    spec: &MlpSpec,
    path: &Path,
) -> Result<Vec<(Vec<f32>, Vec<f32>)>> {
    let corrupt = |reason: String| Error::Model {
        path: path.to_path_buf(),
        reason,
    };
    let st = SafeTensors::deserialize(bytes).map_err(|e| corrupt(e.to_string()))?;
    let read = |name: &str, shape: &[usize]| -> Result<Vec<f32>> {
        let view = st
            .tensor(name)
            .map_err(|e| corrupt(format!("tensor {name}: {e}")))?;
        if view.dtype() != Dtype::F32 {
            return Err(corrupt(format!(
                "tensor {name}: dtype {:?}, expected F32",
                view.dtype()
            )));
        }
        if view.shape() != shape {
            return Err(corrupt(format!(
                "tensor {name}: shape {:?}, expected {shape:?}",
                view.shape()
            )));
        }
        Ok(view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    };
    let mut layers = Vec::new();
    for (i, (fan_in, fan_out)) in spec.layer_sizes().into_iter().enumerate() {
        let w = read(&format!("layers.{i}.weight"), &[fan_out, fan_in])?;
        let mut burn_layout = vec![0.0f32; w.len()];
        for o in 0..fan_out {
            for k in 0..fan_in {
                burn_layout[k * fan_out + o] = w[o * fan_in + k];
            }
        }
        let b = read(&format!("layers.{i}.bias"), &[fan_out])?;
        if let Some(v) = burn_layout.iter().chain(&b).find(|v| !v.is_finite()) {
            return Err(corrupt(format!(
                "layer {i} holds a non-finite weight ({v})"
            )));
        }
        layers.push((burn_layout, b));
    }
    Ok(layers)
}

/// The network architecture as the card states it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArchitectureCard {
    /// Always `"mlp"`.
    pub kind: String,
    /// Layer sizes and nonlinearity.
    #[serde(flatten)]
    pub spec: MlpSpec,
    /// How a layer computes, and where the weights are.
    pub layers: String,
    /// Trainable parameters.
    pub parameters: usize,
}

/// How poses become network inputs, as the card states it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputCard {
    /// Orientation representation.
    pub orientation: OrientationInput,
    /// The frame targets are shifted into before encoding.
    pub frame: FrameKind,
    /// Whether the shifted target's wrist centre is appended to the features.
    pub wrist_centre: bool,
    /// Names of the raw features in order.
    pub features: Vec<String>,
    /// The flag value of eq. 16 this network was trained with.
    pub flag: f64,
    /// `input = (raw − offset) / scale`.
    pub normalisation: Normalisation,
    /// The definitions in words.
    pub definition: String,
}

/// How raw outputs become a configuration, as the card states it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputCard {
    /// Head entries (configuration entry, kind, columns).
    #[serde(flatten)]
    pub head: Head,
    /// What the entries are: a full configuration (WBC) or the base pose (DC).
    pub produces: String,
    /// The definitions in words.
    pub definition: String,
}

/// `card.json` of a KINN model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelCard {
    /// [`CARD_FORMAT`].
    pub format: String,
    /// Model family (`kinn-<scenario>`).
    pub family: String,
    /// Version in the store (`v3`).
    pub version: String,
    /// Scenario.
    pub scenario: Scenario,
    /// The paper's label for it.
    pub paper_label: String,
    /// The network.
    pub architecture: ArchitectureCard,
    /// Its inputs.
    pub input: InputCard,
    /// Its outputs.
    pub output: OutputCard,
    /// The robot: DH table, limits, mount, tool, base.
    pub robot: RobotDescription,
    /// The pack scene (MAU), including the keep-out clearances.
    pub scene: Option<PackScene>,
    /// The resolved training config.
    pub training: KinnConfig,
    /// Training and validation figures.
    pub metrics: serde_json::Value,
    /// SHA-256 of `model.safetensors`.
    pub weights_sha256: String,
}

/// How the inputs are made, in words (the card's `input.definition`).
pub(crate) fn input_definition() -> String {
    "Raw features, in order: tool position x, y, z (m) of the target in the network's frame; \
     its orientation as `orientation` says: rpy = roll, pitch, yaw with \
     R = Rz(yaw)·Ry(pitch)·Rx(roll), pitch in [-pi/2, pi/2]; 6d = the first two columns of R \
     (r00, r10, r20, r01, r11, r21); quat = unit quaternion x, y, z, w with w >= 0; then the \
     robot flag of eq. 16; then any extra features `frame` adds; then, with `wrist_centre`, \
     the world coordinates of the wrist centre p_f - d6·z_f of the shifted target. Network input = (raw - \
     offset) / scale per feature. Frames: world = the target world_from_tool as given. \
     equivariant with a fixed robot = the target turned about the arm base's z axis by -phi: \
     target' = M·Rz(-phi)·M^-1·target with M = robot.world_from_arm_base, phi = atan2(w_y, w_x) \
     of the wrist centre w = M^-1·(p_f - d6·z_f), p_f and z_f the origin and z axis of \
     target·flange_from_tool^-1, d6 the last DH d; the network's q1 entry is q1 - phi. \
     equivariant with the mobile base = the target moved by -(x, y) and turned by -h about \
     the world z axis, h = atan2 of the world (x, y) of the tool's x axis; extra features \
     target_x, target_y, cos h, sin h; the network's base entries (x', y', psi') are relative: \
     x_c = x + cos h·x' - sin h·y', y_c = y + sin h·x' + cos h·y', psi_c = psi' + h."
        .to_string()
}

/// How outputs become a configuration, in words (the card's `output.definition`).
pub(crate) fn output_definition() -> String {
    "Each head entry reads its columns of the raw output: sin_cos (a, b) -> atan2(b, a) in \
     (-pi, pi]; scaled_tanh u -> min + (max - min)·(tanh(u) + 1)/2; linear u -> scale·u. \
     Entries are in configuration order; the equivariant frame's answer is then taken back to \
     the world as input.definition says."
        .to_string()
}

/// The card of a trained model (version and weights hash are filled in by [`publish`]).
pub fn model_card(cfg: &KinnConfig, trained: &Trained, metrics: serde_json::Value) -> ModelCard {
    let model = &trained.model;
    let spec = model.spec().clone();
    let encoder = model.encoder();
    let produces = if cfg.scenario == Scenario::MauDc {
        "base pose [x_c, y_c, psi_c] of the MAU; the arm is then solved in closed form from there"
    } else {
        "the full configuration in the robot's configuration order"
    };
    ModelCard {
        format: CARD_FORMAT.to_string(),
        family: cfg.scenario.family(),
        version: String::new(),
        scenario: cfg.scenario,
        paper_label: cfg.scenario.paper_label().to_string(),
        architecture: ArchitectureCard {
            kind: "mlp".to_string(),
            parameters: spec.parameter_count(),
            layers: "layers.{i}: y = x·Wᵀ + b with W = `layers.{i}.weight` [out, in] and b = \
                     `layers.{i}.bias` [out], f32; `activation` after every layer but the last"
                .to_string(),
            spec,
        },
        input: InputCard {
            orientation: encoder.orientation,
            frame: encoder.frame.kind(),
            wrist_centre: encoder.wrist_centre,
            features: encoder.feature_names(),
            flag: encoder.flag,
            normalisation: encoder.normalisation.clone(),
            definition: input_definition(),
        },
        output: OutputCard {
            head: model.head().clone(),
            produces: produces.to_string(),
            definition: output_definition(),
        },
        robot: model.robot().description(),
        scene: cfg.scene().cloned(),
        training: cfg.clone(),
        metrics,
        weights_sha256: String::new(),
    }
}

/// Writes a new version of a model family: weights, then the card, committed together.
pub fn publish(
    store: &ModelStore,
    weights: &[u8],
    card: &mut ModelCard,
) -> Result<std::path::PathBuf> {
    let staging = store.begin(&card.family)?;
    card.version = staging.version().to_string();
    card.weights_sha256 = sha256_hex(weights);
    write_atomic(&staging.dir().join(WEIGHTS_FILE), weights)?;
    let text = serde_json::to_string_pretty(card).map_err(|e| Error::Model {
        path: staging.dir().join(CARD_FILE),
        reason: e.to_string(),
    })?;
    write_atomic(&staging.dir().join(CARD_FILE), text.as_bytes())?;
    Ok(staging.commit()?)
}

/// Reads a card, checking its format.
pub fn read_card(dir: &Path) -> Result<ModelCard> {
    let path = dir.join(CARD_FILE);
    let text = std::fs::read_to_string(&path).map_err(Error::io(&path))?;
    let card: ModelCard = serde_json::from_str(&text).map_err(|e| Error::Model {
        path: path.clone(),
        reason: format!("not a KINN card: {e}"),
    })?;
    if card.format != CARD_FORMAT {
        return Err(Error::Model {
            path,
            reason: format!("card format {:?}, expected {CARD_FORMAT:?}", card.format),
        });
    }
    Ok(card)
}
