//! A network's weights as the `model.safetensors` of its model directory, and back.
//!
//! The file uses PyTorch's layout, which candle reads as is: burn's `[in, out]` Linear weights
//! are transposed to `[out, in]` and BatchNorm's `gamma`/`beta` are renamed `weight`/`bias`
//! (burn-store's `BurnToPyTorchAdapter`). BatchNorm is not folded into the convolutions: its
//! running statistics are exported, so the file is also a complete checkpoint to continue
//! training from.

use std::path::Path;

use burn::prelude::*;
use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot, PyTorchToBurnAdapter, SafetensorsStore};
use burn::tensor::DType;
use unbolt_cards::{TensorLayout, WEIGHTS_FILE};

use crate::error::{Error, Result};

/// The tensor layout every exported network uses, with `notes` specific to it.
pub(crate) fn tensor_layout(notes: &[&str]) -> TensorLayout {
    TensorLayout {
        convention: "pytorch: Linear weight [out, in]; Conv2d weight [out, in / groups, kh, kw]; \
                     names are the burn module paths"
            .into(),
        batch_norm: "not folded: weight, bias, running_mean, running_var per BatchNorm; \
                     y = (x − running_mean) / √(running_var + eps) · weight + bias"
            .into(),
        notes: notes.iter().map(|n| n.to_string()).collect(),
        dtype: "f32".into(),
    }
}

/// The weights of `net` as safetensors bytes in PyTorch layout. The bytes are a function of
/// the weights alone (tensors in name order, fixed metadata), so equal weights hash equal.
pub(crate) fn safetensors_bytes<M: Module>(net: &M) -> Result<Vec<u8>> {
    fn bad<E: std::error::Error + Send + Sync + 'static>(tensor: &str) -> impl FnOnce(E) -> Error {
        let tensor = tensor.to_string();
        move |source| Error::ExportWeights {
            tensor,
            source: Box::new(source),
        }
    }
    let mut tensors: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for t in net.collect(None, Some(Box::new(BurnToPyTorchAdapter)), true) {
        if t.dtype != DType::F32 {
            return Err(Error::WeightsDtype {
                tensor: t.name.clone(),
                dtype: format!("{:?}", t.dtype),
            });
        }
        let bytes = t.to_bytes().map_err(bad(&t.name))?;
        tensors.push((t.name.clone(), t.shape.to_vec(), bytes.to_vec()));
    }
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    let views = tensors
        .iter()
        .map(|(name, shape, bytes)| {
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), bytes)
                .map(|v| (name.as_str(), v))
                .map_err(bad(name))
        })
        .collect::<Result<Vec<_>>>()?;
    let metadata = std::collections::HashMap::from([("format".to_string(), "pt".to_string())]);
    safetensors::serialize(views, Some(metadata)).map_err(bad(WEIGHTS_FILE))
}

/// Loads PyTorch-layout weights (the bytes of `path`) into `net`, whose architecture must
/// match: every tensor of the network must be in the file, with its shape.
pub(crate) fn load_safetensors<M: Module>(mut net: M, bytes: Vec<u8>, path: &Path) -> Result<M> {
    // burn's own checks would fail with a debug dump (and a hint about its API): take its
    // structured result instead and say in words which tensors are missing or misshapen.
    let mut store = SafetensorsStore::from_bytes(Some(bytes))
        .with_from_adapter(PyTorchToBurnAdapter)
        .skip_enum_variants(true)
        .validate(false)
        .allow_partial(true);
    let result = net
        .load_from(&mut store)
        .map_err(|source| Error::LoadWeights {
            path: path.to_path_buf(),
            source,
        })?;
    if !result.missing.is_empty() || !result.errors.is_empty() {
        return Err(Error::WeightsMismatch {
            path: path.to_path_buf(),
            reason: mismatch_reason(&result),
        });
    }
    Ok(net)
}

/// The missing tensors and the tensors that do not fit, in one line.
fn mismatch_reason(result: &burn::store::ApplyResult) -> String {
    let mut parts = Vec::new();
    if !result.missing.is_empty() {
        let names: Vec<String> = result
            .missing
            .iter()
            .map(|(name, _)| format!("`{name}`"))
            .collect();
        parts.push(format!("no tensor {}", names.join(", ")));
    }
    for e in &result.errors {
        parts.push(match e {
            burn::store::ApplyError::ShapeMismatch {
                path,
                expected,
                found,
            } => format!(
                "tensor `{path}` has shape {:?}, the network expects {:?} (linear weights as \
                 [in, out])",
                found.as_slice(),
                expected.as_slice()
            ),
            other => other.to_string(),
        });
    }
    parts.join("; ")
}
