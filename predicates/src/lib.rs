//! Neural predicates φᵢ(o; θᵢ) ∈ [0, 1] and their thresholds τᵢ (paper eq. 1–2), trained with
//! burn: the MobileNetV3-style vision network ([`Vision`]) and the LSTM force network
//! ([`Force`]), both [`Modality`]s of one trainer — [`train_and_publish`] (seeded, resumable,
//! thresholds calibrated on the validation split, published with its card), [`load`],
//! [`evaluate`] — and the training-size sweeps of Tables C.5 and C.6 ([`run_sweep`]). The
//! caller picks the device and hears of progress through an [`Observer`]:
//!
//! ```ignore
//! let summary = train_and_publish::<Vision>(&cfg, run_dir, &Device::flex(), &TrainOptions::default())?;
//! ```
//!
//! The model contract (cards, architectures, the predicate table, the Kalman fusion) lives in
//! `unbolt-cards`; the samples in `unbolt-datasets`.

mod calibration;
mod config;
mod data;
mod error;
mod export;
mod force;
mod heads;
mod metrics;
mod modality;
mod observer;
mod pipeline;
mod pose;
mod predict;
mod retrain;
mod sweep;
mod throughput;
mod train_loop;
mod vision;

/// The device type the API takes (burn's; the binary picks `Device::flex()`, the CPU).
pub use burn::tensor::Device;
pub use calibration::{
    CalibrationReport, Confusion, PrecisionBound, ReliabilityBin, calibration, choose_threshold,
    clopper_pearson_lower,
};
pub use config::{
    DataConfig, ExperimentConfig, ExportConfig, ForceConfig, ForceLossConfig, ForceModelConfig,
    NetworkConfig, OptimConfig, Optimiser, VisionAugmentConfig, VisionConfig, VisionInput,
    VisionLossConfig, VisionModelConfig,
};
pub use data::BurnDataset;
pub use error::{Error, Result};
pub use force::{
    FORCE_BASELINE_STEPS, Force, ForceBatch, ForceBatcher, ForceEval, ForceNet,
    ForceNormalisationExt, ForcePrediction, misalignment_error,
};
pub use metrics::{PredicateReport, PredicateScores, calibrate};
pub use modality::{ArchInit, Figures, Modality, Predictor};
pub use observer::{Observer, Silent, TrainOptions};
pub use pipeline::{Evaluation, RunSummary, evaluate, load, train_and_publish};
pub use pose::{ConstantPose, PoseError, PoseErrorSummary, not_better_than, pose_error};
pub use predict::predict_dataset;
pub use retrain::{
    GateCheck, GateConfig, GateDecision, HeldOut, ReplayConfig, RetrainConfig, RetrainOutcome,
    RetrainRequest, decide, gate, gate_metric_names, open_held_out, retrain,
};
pub use sweep::{DatasetSource, SweepConfig, SweepPoint, SweepResult, SweepTable, run_sweep};
pub use throughput::time_training_steps;
pub use vision::{
    Flip, Photometric, Vision, VisionBatch, VisionBatcher, VisionEval, VisionNet,
    VisionNormalisationExt, VisionOutputs, VisionPrediction,
};
