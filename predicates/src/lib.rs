//! Neural predicates φᵢ(o; θᵢ) ∈ [0, 1] and their thresholds τᵢ (paper eq. 1–2): the
//! MobileNetV3-style vision network and the LSTM force network, the predicate table that says
//! where each predicate comes from, threshold calibration on a validation split, vision–force
//! Kalman fusion of pose estimates, and training, export and incremental training of both
//! networks.

mod calibration;
mod card;
mod config;
mod data;
mod error;
mod export;
mod force;
mod fusion;
mod metrics;
mod sweep;
mod table;
mod train_loop;
mod vision;

pub use calibration::{
    CalibrationReport, Confusion, ReliabilityBin, ThresholdRule, calibration, choose_threshold,
};
pub use card::{
    Architecture, CARD_FORMAT, CARD_VERSION, DatasetRef, Familiarity, ModelCard, Normalisation,
    PredicateCalibration, ResidualCovariance, TensorLayout,
};
pub use config::{
    DataConfig, ExperimentConfig, ExportConfig, ForceConfig, ForceLossConfig, ForceModelConfig,
    OptimConfig, VisionAugmentConfig, VisionConfig, VisionLossConfig, VisionModelConfig,
};
pub use data::{BurnDataset, Splits, hash64, open_dataset, splits};
pub use error::{Error, Result};
pub use export::{
    CARD_FILE, WEIGHTS_FILE, load_safetensors, model_files, publish, safetensors_bytes,
    tensor_layout,
};
pub use force::{
    FORCE_BASELINE_STEPS, FORCE_POSE_NAMES, FORCE_YAW_ORDER, ForceArch, ForceBatch, ForceBatcher,
    ForceEval, ForceNet, ForceNormalisation, ForcePrediction, ForcePredictor, force_loss,
    force_predicate_scores, force_residual_covariance, misalignment_error, misalignment_pose,
    train_force,
};
pub use fusion::{Innovation, PoseKalman, PoseSensor, residual_covariance};
pub use metrics::{PredicateReport, PredicateScores, calibrate};
pub use sweep::{
    DatasetSource, PAPER_C5, PAPER_C6, PaperRow, SweepConfig, SweepPoint, SweepResult, SweepTable,
    load_force, load_vision, run_sweep,
};
pub use table::{
    COARSE_POSE_M, NEAR_SCREW_M, PREDICATES, PositionEstimate, PredicateSource, PredicateSpec,
    above_screw, erf, exist_sleeve, have_coarse_pose, near_screw, normal_cdf, predicate,
    symbolic_state, target_match,
};
pub use train_loop::{Devices, LoopOptions, seeded_init};
pub use vision::{
    Act, BlockSpec, ConvBnAct, Flip, HeadLayout, InvertedResidual, MOBILENET_V3_SMALL, PoseError,
    PoseErrorSummary, ResolvedBlock, SqueezeExcite, VISION_FLAGS, VisionArch, VisionBatch,
    VisionBatcher, VisionNet, VisionNormalisation, VisionOutputs, VisionPrediction,
    VisionPredictor, argmax, coord, decode_vision, make_divisible, pose_error, sigmoid, softmax,
    symmetry_order, to_vec, with_coord_channels,
};
pub use vision::{
    TrainSummary, VisionEval, bce_with_logits, simulated_inventory, train_vision, vision_loss,
    vision_predicate_scores, vision_residual_covariance,
};
