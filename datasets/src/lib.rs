//! The on-disk formats of unbolt, and the synthetic sensors that fill them: atomic writes,
//! versioned model directories (`models/<family>/<version>/`), resumable training run
//! directories, Parquet datasets with manifests (`data/<dataset>/`), and the seeded generators
//! of eye-in-hand camera images of screw heads and of force/torque exploration traces, each in
//! two distributions (`lab` and `line`). See `API.md` for the schemas.

mod artifacts;
mod camera;
mod contact;
mod dataset;
mod distribution;
mod error;
mod force;
mod manifest;
mod noise;
mod render;
mod rgb;
mod table;
mod vision;

pub use artifacts::{
    ModelStore, NewModelVersion, RunDir, RunState, sha256_file, sha256_hex, write_atomic,
};
pub use camera::{CameraIntrinsics, D405_CROP_PX_1280, D405_FOCAL_PX_1280};
pub use dataset::{
    DEFAULT_ROWS_PER_FILE, DatasetSample, ForceDataset, GenKinds, GenSpec, SampleSet,
    VisionDataset, append_generated, append_samples, verify_dataset, write_dataset,
};
pub use distribution::{Distribution, SampleKind, Split, SplitFractions, sample_id};
pub use error::{Error, Result};
pub use force::{
    ContactParams, DEFAULT_FORCE_STEPS, FORCE_AXIAL_M, FORCE_DT_S, FORCE_LATERAL_M, FORCE_TILT_RAD,
    ForceLabels, ForceOutcome, ForceParams, ForceSample, HexHead, Misalignment, ScrewParams,
    WRENCH_CHANNELS, WrenchNoise, generate_force, generate_force_with, sample_force_params,
    simulate_force,
};
pub use manifest::{
    GeneratorBlock, MANIFEST_FILE, MANIFEST_FORMAT, MANIFEST_VERSION, Manifest, ManifestFile,
    SplitCounts,
};
pub use rgb::RgbImage;
pub use table::{force_schema, vision_schema};
pub use vision::{
    AIM_DISTANCE_M, AIM_LATERAL_M, AIM_TILT_RAD, ALIGNED_LATERAL_M, ALIGNED_TILT_RAD, CoverEdge,
    CoverParams, DEFAULT_IMAGE_PX, EnvPatch, Finish, Light, Obstacle, ObstacleKind, RustLevel,
    RustParams, ScrewClass, ScrewPose, SensorParams, Sleeve, Sticker, VisionLabels, VisionParams,
    VisionSample, alignment_quality, generate_vision, generate_vision_with, is_aligned,
    render_vision, sample_vision_params,
};
