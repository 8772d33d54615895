//! The force network and everything around it.

mod data;
mod model;
mod training;

pub use data::{FORCE_POSE_NAMES, FORCE_YAW_ORDER, ForceBatch, ForceBatcher, ForceNormalisation};
pub use model::{ForceArch, ForceNet};
pub use training::{
    FORCE_BASELINE_STEPS, ForceEval, ForcePrediction, ForcePredictor, force_loss,
    force_predicate_scores, force_residual_covariance, misalignment_error, misalignment_pose,
    train_force,
};
