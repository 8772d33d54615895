//! The KINN encoder's contract: layer sizes and nonlinearity, and the safetensors layout of
//! its weights (`layers.{i}.weight` `[out, in]`, `layers.{i}.bias` `[out]`, f32), which burn
//! writes and candle reads.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

use crate::card::WEIGHTS_FILE;
use crate::error::{Error, Result};

/// Hidden-layer nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// max(0, x).
    Relu,
    /// x·σ(x).
    #[default]
    Silu,
    /// Gaussian error linear unit (erf form).
    Gelu,
    /// tanh(x).
    Tanh,
}

impl Activation {
    /// Name in configs and cards.
    pub fn name(self) -> &'static str {
        match self {
            Activation::Relu => "relu",
            Activation::Silu => "silu",
            Activation::Gelu => "gelu",
            Activation::Tanh => "tanh",
        }
    }
}

/// Layer sizes and nonlinearity of the encoder MLP.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpSpec {
    /// Input width.
    pub inputs: usize,
    /// Hidden widths, input side first.
    pub hidden: Vec<usize>,
    /// Output width.
    pub outputs: usize,
    /// Nonlinearity after every hidden layer (none after the last).
    pub activation: Activation,
}

impl MlpSpec {
    /// (fan-in, fan-out) of every linear layer.
    pub fn layer_sizes(&self) -> Vec<(usize, usize)> {
        let mut widths = vec![self.inputs];
        widths.extend(&self.hidden);
        widths.push(self.outputs);
        widths.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// Number of trainable parameters.
    pub fn parameter_count(&self) -> usize {
        self.layer_sizes().iter().map(|(i, o)| i * o + o).sum()
    }
}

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
                .map_err(|e| Error::Weights {
                    path: WEIGHTS_FILE.into(),
                    reason: format!("{name}: {e}"),
                })
        })
        .collect::<Result<_>>()?;
    safetensors::serialize(views, metadata).map_err(|e| Error::Weights {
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
    let corrupt = |reason: String| Error::Weights {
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
