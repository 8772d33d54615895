//! The model contract of unbolt, free of any training framework: what a model directory
//! (`models/<family>/<version>/{model.safetensors, card.json}`) holds and how to use it.
//! One [`Card`] header for every family ([`CardHeader`]: format, family, version, producer,
//! weights SHA-256, dataset, config, metrics) with a body per family — [`kinn::KinnCard`],
//! [`VisionCard`], [`ForceCard`] — and the code both sides of a model need: the KINN input
//! encoding, output head and solve pipeline ([`kinn`]), the vision and force input encoders
//! and architectures, the predicate table with thresholds τ turning confidences φ into
//! symbols ([`PREDICATES`]), and the vision–force Kalman fusion ([`PoseKalman`]).
//!
//! The training crates (burn) write cards through this crate; the runtime (candle) reads them
//! through it.

mod card;
mod error;
mod force;
mod fusion;
pub mod kinn;
mod perception;
mod predicates;
mod vision;

pub use card::{
    CARD_FILE, CARD_FORMAT, CARD_VERSION, Card, CardBody, CardHeader, DatasetRef, ModelKind,
    WEIGHTS_FILE, read_header,
};
pub use error::{Error, Result};
pub use force::{FORCE_POSE_NAMES, FORCE_YAW_ORDER, ForceArch, ForceNormalisation};
pub use fusion::{Innovation, PoseKalman, PoseSensor, residual_covariance};
pub use perception::{
    Familiarity, ForceCard, PoseMeasurement, PredicateCalibration, PredicateHeads,
    ResidualCovariance, TensorLayout, VisionCard,
};
pub use predicates::{
    COARSE_POSE_M, NEAR_SCREW_M, PREDICATES, PositionEstimate, PredicateSource, PredicateSpec,
    TAU_NEVER, ThresholdRule, above_screw, erf, exist_sleeve, have_coarse_pose, near_screw,
    normal_cdf, predicate, symbolic_state, target_match,
};
pub use vision::{
    BlockSpec, ClassSpec, DepthNormalisation, HeadLayout, MOBILENET_V3_SMALL, ResolvedBlock,
    VisionArch, VisionNormalisation, make_divisible,
};
