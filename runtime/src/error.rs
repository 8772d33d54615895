//! Errors of the runtime networks.

use std::path::PathBuf;

/// Everything that can go wrong building or running a network from a model directory.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The card could not be read or does not describe this network.
    #[error(transparent)]
    Card(#[from] unbolt_cards::Error),
    /// A model whose card lacks what the runtime needs (a head, an input size).
    #[error("{}: {reason}", path.display())]
    Model {
        /// The model directory.
        path: PathBuf,
        /// What is missing.
        reason: String,
    },
    /// The simulated cell could not render or simulate a scene.
    #[error(transparent)]
    Sim(#[from] unbolt_sim::Error),
    /// The weights do not fit the card's architecture (a tensor missing or of another shape).
    #[error("{path}: the weights do not fit the card: {source}")]
    Weights {
        /// The model directory.
        path: PathBuf,
        /// What candle found.
        #[source]
        source: candle_core::Error,
    },
    /// A tensor named by the layout is absent from `model.safetensors`.
    #[error("{path}: model.safetensors has no tensor `{name}`")]
    MissingTensor {
        /// The model directory.
        path: PathBuf,
        /// The tensor's name.
        name: String,
    },
    /// An input of the wrong size.
    #[error("input of {found} values, the network takes {expected} per sample × {batch}")]
    InputSize {
        /// Values given.
        found: usize,
        /// Values per sample.
        expected: usize,
        /// Samples in the batch.
        batch: usize,
    },
    /// An episode log could not be written or read back (the reason names the record).
    #[error("{}: {reason}", path.display())]
    Log {
        /// The log file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// A setting out of range.
    #[error("{key}: {reason}")]
    InvalidSetting {
        /// The setting.
        key: String,
        /// Why it is refused.
        reason: String,
    },
    /// Writing a file failed.
    #[error(transparent)]
    Store(#[from] unbolt_store::Error),
    /// The world model refused the episode (a malformed problem, an invalid configuration).
    #[error(transparent)]
    World(#[from] unbolt_world::Error),
    /// Inference failed inside candle.
    #[error("inference: {0}")]
    Inference(#[from] candle_core::Error),
}

/// Result with the runtime's error.
pub type Result<T> = std::result::Result<T, Error>;
