//! Writing a trained network into the model store (`models/<family>/<version>/{model.safetensors,
//! card.json}`) and reading one back, for incremental training and evaluation.
//!
//! The safetensors file uses PyTorch's layout, which candle reads as is: burn's `[in, out]`
//! Linear weights are transposed to `[out, in]` and BatchNorm's `gamma`/`beta` are renamed
//! `weight`/`bias` (burn-store's `BurnToPyTorchAdapter`). BatchNorm is not folded into the
//! convolutions: its running statistics are exported, so the file is also a complete
//! checkpoint to continue training from.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::{BurnToPyTorchAdapter, ModuleSnapshot, PyTorchToBurnAdapter, SafetensorsStore};
use burn::tensor::DType;
use unbolt_datasets::{ModelStore, write_atomic};

use crate::card::{ModelCard, TensorLayout};
use crate::error::{Error, Result};

/// File name of the weights.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// File name of the card.
pub const CARD_FILE: &str = "card.json";

/// The tensor layout every exported network uses, with `notes` specific to it.
pub fn tensor_layout(notes: Vec<String>) -> TensorLayout {
    TensorLayout {
        convention: "pytorch: Linear weight [out, in]; Conv2d weight [out, in / groups, kh, kw]; \
                     names are the burn module paths"
            .into(),
        batch_norm: "not folded: weight, bias, running_mean, running_var per BatchNorm; \
                     y = (x − running_mean) / √(running_var + eps) · weight + bias"
            .into(),
        notes,
        dtype: "f32".into(),
    }
}

/// The weights of `net` as safetensors bytes in PyTorch layout. The bytes are a function of
/// the weights alone (tensors in name order, fixed metadata), so equal weights hash equal.
pub fn safetensors_bytes<M: Module>(net: &M) -> Result<Vec<u8>> {
    let bad = |e: String| Error::model(WEIGHTS_FILE, format!("exporting: {e}"));
    let mut tensors: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for t in net.collect(None, Some(Box::new(BurnToPyTorchAdapter)), true) {
        if t.dtype != DType::F32 {
            return Err(bad(format!(
                "tensor {} is {:?}, expected f32",
                t.name, t.dtype
            )));
        }
        let bytes = t.to_bytes().map_err(|e| bad(format!("{}: {e}", t.name)))?;
        tensors.push((t.name.clone(), t.shape.to_vec(), bytes.to_vec()));
    }
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    let views = tensors
        .iter()
        .map(|(name, shape, bytes)| {
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), bytes)
                .map(|v| (name.as_str(), v))
                .map_err(|e| bad(format!("{name}: {e}")))
        })
        .collect::<Result<Vec<_>>>()?;
    let metadata = std::collections::HashMap::from([("format".to_string(), "pt".to_string())]);
    safetensors::serialize(views, Some(metadata)).map_err(|e| bad(e.to_string()))
}

/// Loads PyTorch-layout weights from `path` into `net` (whose architecture must match: every
/// tensor of the network must be in the file, with its shape).
pub fn load_safetensors<M: Module>(mut net: M, path: &Path) -> Result<M> {
    let mut store = SafetensorsStore::from_file(path)
        .with_from_adapter(PyTorchToBurnAdapter)
        .skip_enum_variants(true);
    let result = net
        .load_from(&mut store)
        .map_err(|e| Error::model(path, format!("loading weights: {e}")))?;
    if !result.missing.is_empty() || !result.errors.is_empty() {
        return Err(Error::model(
            path,
            format!(
                "weights do not fit the architecture: missing {:?}, errors {:?}",
                result.missing.iter().map(|(n, _)| n).collect::<Vec<_>>(),
                result.errors
            ),
        ));
    }
    Ok(net)
}

/// A model directory's card and weight paths, checked to exist.
pub fn model_files(dir: &Path) -> Result<(ModelCard, PathBuf)> {
    let card = ModelCard::read(&dir.join(CARD_FILE))?;
    let weights = dir.join(WEIGHTS_FILE);
    if !weights.is_file() {
        return Err(Error::model(&weights, "missing"));
    }
    Ok((card, weights))
}

/// Writes a new version of `card.family` into `store`: weights and card into a staging
/// directory, then published under the next version name (filled into the card). Returns the
/// version directory.
pub fn publish(
    store: &ModelStore,
    mut card: ModelCard,
    weights: &[u8],
    promote: bool,
) -> Result<PathBuf> {
    let staging = store.begin(&card.family)?;
    card.version = staging.version().to_string();
    write_atomic(&staging.dir().join(WEIGHTS_FILE), weights)?;
    write_atomic(&staging.dir().join(CARD_FILE), card.to_json()?.as_bytes())?;
    let dir = staging.commit()?;
    if promote {
        store.promote(&card.family, &card.version)?;
    }
    tracing::info!(model = %dir.display(), "exported");
    Ok(dir)
}
