//! The eye-in-hand camera: intrinsics, the parameters of a scene, the ray-cast renderer, and
//! the sampling of scenes from the `lab` and `line` distributions.

mod depth;
mod geometry;
mod heads;
mod intrinsics;
mod obstacles;
mod params;
mod render;
mod sample;
mod sensor;
mod shading;

pub use intrinsics::{CameraIntrinsics, D405_CROP_PX_1280, D405_FOCAL_PX_1280};
pub use params::{
    AIM_DISTANCE_M, AIM_LATERAL_M, AIM_TILT_RAD, CoverEdge, CoverParams, DepthParams, EnvPatch,
    Finish, Light, Obstacle, RustParams, SLEEVE_WALL_M, SensorParams, Sticker, VisionParams,
};
pub use sample::{
    generate_vision, generate_vision_spec, generate_vision_with, render_vision,
    sample_vision_params,
};
