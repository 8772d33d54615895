//! The vision network and everything around it.

mod data;
mod inference;
mod model;
mod training;

pub use data::{
    Flip, VISION_FLAGS, VisionBatch, VisionBatcher, VisionNormalisation, symmetry_order,
};
pub use inference::{
    PoseError, PoseErrorSummary, VisionPrediction, VisionPredictor, argmax, decode_vision,
    pose_error, sigmoid, softmax, to_vec,
};
pub use model::{
    Act, BlockSpec, ConvBnAct, HeadLayout, InvertedResidual, MOBILENET_V3_SMALL, ResolvedBlock,
    SqueezeExcite, VisionArch, VisionNet, VisionOutputs, coord, make_divisible,
    with_coord_channels,
};
pub use training::{
    TrainSummary, VisionEval, bce_with_logits, simulated_inventory, train_vision, vision_loss,
    vision_predicate_scores, vision_residual_covariance,
};
