//! KINN: kinematics-informed neural networks for the paper's Reactive System (section 4.2).
//! An MLP encoder maps a target pose (and the robot flag of eq. 16) to a configuration and is
//! trained without labels through differentiable decoders: batched forward kinematics for
//! whole-body control, and an IK-solvability plus keep-out decoder for decoupled control. The
//! crate also owns the baselines of Fig. 8 (random sampling, random sampling with Jacobian
//! iteration, a supervised ANN, DDPG), the Fig. 8 benchmark and the export of trained models as
//! `model.safetensors` + `card.json`.

mod bench;
mod config;
mod ddpg;
mod decoder;
mod error;
mod eval;
mod export;
mod features;
mod frame;
mod inference;
mod model;
mod objective;
mod scene;
mod search;
mod supervised;
mod training;

pub use bench::{BenchObserver, Fig8Config, Fig8Report, MethodRow, TrainingRow, Variant, run_fig8};
/// The device type the API takes (burn's; the binary picks `Device::flex()`, the CPU).
pub use burn::tensor::Device;
pub use config::{KinnConfig, LossConfig, LossKind, ModelConfig, TrainConfig};
pub use ddpg::{DdpgConfig, DdpgSummary, train_ddpg};
pub use decoder::{
    BaseBatch, Clearance, FkDecoder, FrameBatch, KeepOutDecoder, Solvability, SolvabilityDecoder,
};
pub use error::{Error, Result};
pub use eval::{Accuracy, Outcome, evaluate_dc_base, evaluate_wbc, percentile};
pub use export::{
    ArchitectureCard, CARD_FILE, CARD_FORMAT, InputCard, ModelCard, OutputCard, WEIGHTS_FILE,
    model_card, publish, read_card, weights_from_safetensors, weights_to_safetensors,
};
pub use features::{
    AngleHead, Encoded, Encoder, Head, HeadEntry, HeadKind, Normalisation, OrientationInput,
    feature_names, raw_features,
};
pub use frame::{FrameKind, FrameShift, TargetFrame};
pub use inference::{INFER_BATCH, KinnModel, Solution, refine_options};
pub use model::{Activation, Mlp, MlpSpec};
pub use objective::{BatchTensors, HeadTensors, LossTerms, Objective};
pub use scene::{
    BaseCheck, PackScene, Scenario, Target, TargetSpec, footprint_corners, mix_seed,
    point_polygon_distance, polygon_distance, sample_targets,
};
pub use search::{SearchConfig, SearchResult, query_seed, random_jacobian_search, random_search};
pub use supervised::{
    AnnConfig, AnnSummary, action_row, action_tensor, action_width, canonical_branch, label,
    rule_base, train_ann,
};
pub use training::{
    EpochRecord, Quiet, TrainObserver, TrainOutcome, TrainSummary, Trained, encoder_for, head_for,
    mlp_spec, train, validate,
};
