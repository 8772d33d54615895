//! KINN: kinematics-informed neural networks for the paper's Reactive System (section 4.2).
//! An MLP encoder maps a target pose (and the robot flag of eq. 16) to a configuration and is
//! trained without labels through differentiable decoders: batched forward kinematics for
//! whole-body control, and an IK-solvability plus keep-out decoder for decoupled control. The
//! crate also owns the baselines of Fig. 8 (random sampling, random sampling with Jacobian
//! iteration, a supervised ANN, DDPG), the Fig. 8 benchmark and the export of trained models as
//! `model.safetensors` + `card.json`. Beside the per-robot networks, `train_shared` trains the
//! paper's own formulation: one network for both robots, told apart by the flag. The
//! burn-free half — card, encoding, head, solve pipeline — lives in `unbolt_cards::kinn`.

mod accuracy;
mod bench;
mod config;
mod ddpg;
mod decoder;
mod error;
mod export;
mod inference;
mod model;
mod objective;
mod publish;
mod search;
mod seeded;
mod shared;
mod supervised;
mod targets;
mod timing;
mod training;
mod tuning;

pub use accuracy::{Accuracy, percentile};
pub use bench::{
    BenchObserver, Fig8Config, Fig8Report, MethodRow, PaperFormulation, Pick, ScenarioSeeds,
    SeededConfig, SeededRow, SpeedComparison, TrainingRow, TuningRow, Variant, run_fig8,
};
/// The device type the API takes (burn's; the binary picks `Device::flex()`, the CPU).
pub use burn::tensor::Device;
pub use config::{KinnConfig, LossConfig, LossKind, ModelConfig, TrainConfig};
pub use ddpg::{DdpgConfig, DdpgSummary, train_ddpg};
pub use decoder::{
    BaseBatch, Clearance, FkDecoder, FrameBatch, KeepOutDecoder, Solvability, SolvabilityDecoder,
};
pub use error::{Error, Result};
pub use export::model_card;
pub use inference::KinnModel;
pub use model::Mlp;
pub use objective::{BatchTensors, HeadTensors, LossTerms, Objective};
pub use publish::{Published, train_and_publish};
pub use search::{SearchConfig, SearchResult, query_seed, random_jacobian_search, random_search};
pub use seeded::{ConstantSeed, SeedKind};
pub use shared::{SharedSummary, SharedTrained, paper_formulation, train_shared};
pub use supervised::{
    AnnConfig, AnnData, AnnSummary, action_row, action_tensor, action_width, ann_data,
    canonical_branch, fit_ann, label, rule_base, train_ann,
};
pub use targets::{Target, sample_targets};
pub use timing::{Latency, Timing, TimingConfig};
pub use training::{
    EpochRecord, Quiet, TrainObserver, TrainOutcome, TrainSummary, Trained, encoder_for, head_for,
    mlp_spec, time_training_steps, train, training_targets, validate,
};
pub use tuning::{Trial, Tuned, TuningConfig, best_trial, tune};
