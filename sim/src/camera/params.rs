//! What a camera scene is made of: every generator parameter of a vision sample (camera,
//! screw pose, head, cover, rust, obstacle, lights, sensor), their validation, and the frame
//! the scene is built in. Regenerating from a parameter set gives the identical image.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use unbolt_datasets::{Distribution, ObstacleKind, RustLevel, ScrewClass, ScrewPose, VisionSample};

use crate::camera::intrinsics::CameraIntrinsics;
use crate::error::{Error, Result};

/// Lateral range of the screw relative to the camera axis (m, ± on x and y): the Aim_V range.
pub const AIM_LATERAL_M: f64 = 0.015;
/// Tilt range of the screw axis relative to the optical axis (rad, ± about x and y): ±10°.
pub const AIM_TILT_RAD: f64 = 10.0 * PI / 180.0;
/// Working-distance band along the optical axis (m): 70–110 mm (the D405's near range).
pub const AIM_DISTANCE_M: [f64; 2] = [0.070, 0.110];

/// A surface's reflectance: diffuse albedo plus a Blinn–Phong specular lobe.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Finish {
    /// Diffuse albedo (linear RGB).
    pub albedo: [f64; 3],
    /// Specular reflectance at normal incidence (linear RGB; coloured for metals).
    pub specular: [f64; 3],
    /// Blinn–Phong exponent (higher is glossier).
    pub shininess: f64,
}

/// Where the battery cover ends (beyond it: the darker module underneath).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoverEdge {
    /// Direction of the edge's outward normal in the cover plane, cover frame (rad).
    pub angle_rad: f64,
    /// Distance of the edge from the screw axis (m).
    pub distance_m: f64,
}

/// The battery cover around the screw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoverParams {
    /// Surface finish.
    pub finish: Finish,
    /// Amplitude of the surface's brushed or powder texture (0–1).
    pub texture: f64,
    /// Dirt and grease (0 clean – 1 filthy).
    pub grime: f64,
    /// An edge of the cover inside the view, if any.
    pub edge: Option<CoverEdge>,
}

/// A label stuck on the cover (clutter).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sticker {
    /// Centre in the cover plane, cover frame (m).
    pub center_m: [f64; 2],
    /// Rotation in the cover plane (rad).
    pub angle_rad: f64,
    /// Length and width (m).
    pub size_m: [f64; 2],
    /// Background colour (linear RGB).
    pub color: [f64; 3],
}

/// Corrosion of the head and the cover around it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RustParams {
    /// The level (the label).
    pub level: RustLevel,
    /// Noise threshold: rust where the noise field exceeds it (lower is more rust).
    pub threshold: f64,
    /// Feature size of the rust patches (m).
    pub scale_m: f64,
    /// How far rust stains the cover beyond the head (m).
    pub stain_m: f64,
    /// Seed of the noise field.
    pub noise_seed: u64,
}

/// An obstacle near the screw, in the cover frame (the screw frame at zero yaw with z pointing
/// *out of* the cover).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Obstacle {
    /// Nothing.
    None,
    /// A straight cable (or corrugated loom) parallel to the cover.
    Cable {
        /// The point of the cable's axis nearest the screw axis, in the cover plane (m).
        center_m: [f64; 2],
        /// Direction of the cable in the cover plane (rad).
        angle_rad: f64,
        /// Cable radius (m).
        radius_m: f64,
        /// Height of the cable axis above the cover (m).
        height_m: f64,
        /// Colour (linear RGB).
        color: [f64; 3],
        /// Corrugated loom (ribbed) rather than a smooth jacket.
        corrugated: bool,
    },
    /// A rectangular foam pad.
    Foam {
        /// Centre of the pad's footprint (m).
        center_m: [f64; 2],
        /// Rotation in the cover plane (rad).
        angle_rad: f64,
        /// Length, width, thickness (m).
        size_m: [f64; 3],
        /// Height of the pad's underside above the cover (m).
        base_m: f64,
        /// Colour (linear RGB).
        color: [f64; 3],
    },
}

impl Obstacle {
    /// The kind, without geometry.
    pub fn kind(&self) -> ObstacleKind {
        match self {
            Obstacle::None => ObstacleKind::None,
            Obstacle::Cable { .. } => ObstacleKind::Cable,
            Obstacle::Foam { .. } => ObstacleKind::Foam,
        }
    }

    /// Whether the obstacle intrudes into the cylinder the sleeve (radius `sleeve_radius_m`)
    /// sweeps on its way down the screw axis: the negation of `target_clear`.
    pub fn blocks_sleeve(&self, sleeve_radius_m: f64) -> bool {
        match *self {
            Obstacle::None => false,
            Obstacle::Cable {
                center_m, radius_m, ..
            } => center_m[0].hypot(center_m[1]) < sleeve_radius_m + radius_m,
            Obstacle::Foam {
                center_m,
                angle_rad,
                size_m,
                ..
            } => {
                // Distance from the screw axis to the pad's rectangle in the cover plane.
                let (s, c) = angle_rad.sin_cos();
                let local = [
                    c * -center_m[0] + s * -center_m[1],
                    -s * -center_m[0] + c * -center_m[1],
                ];
                let dx = (local[0].abs() - size_m[0] / 2.0).max(0.0);
                let dy = (local[1].abs() - size_m[1] / 2.0).max(0.0);
                dx.hypot(dy) < sleeve_radius_m
            }
        }
    }
}

/// A point light.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Light {
    /// Position in the cover frame (the screw frame at zero yaw, z out of the cover) (m).
    pub position_m: [f64; 3],
    /// Colour (linear RGB, about 1).
    pub color: [f64; 3],
    /// Irradiance it would give at 0.1 m, facing it.
    pub power: f64,
}

/// A bright patch of the environment (lamp, window) seen in reflections.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvPatch {
    /// Unit direction towards it, cover frame.
    pub direction: [f64; 3],
    /// Angular radius (rad).
    pub radius_rad: f64,
    /// Radiance.
    pub intensity: f64,
}

/// The camera sensor and optics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    /// Exposure (gain times time), relative to a well-exposed lab image.
    pub exposure: f64,
    /// White-balance gains per channel.
    pub white_balance: [f64; 3],
    /// Full-well capacity (electrons at saturation): lower is noisier shot noise.
    pub full_well_e: f64,
    /// Read noise (electrons, standard deviation).
    pub read_noise_e: f64,
    /// Gaussian blur of the optics (defocus), standard deviation (px).
    pub blur_px: f64,
    /// Motion blur length (px).
    pub motion_px: f64,
    /// Motion blur direction (rad, image plane).
    pub motion_angle_rad: f64,
    /// Corner darkening (0 none – 1 black corners).
    pub vignetting: f64,
    /// Fraction of over-saturated light that blooms into neighbouring pixels.
    pub bloom: f64,
    /// Seed of the per-pixel noise.
    pub noise_seed: u64,
}

/// The depth stream of the RGB-D camera: active stereo like the RealSense D405, registered to
/// the colour image. Depth is the camera z of the centre ray's hit, with disparity noise (so
/// the error grows with z²), a per-frame offset, no depth at grazing incidence, on glare
/// (saturated colour pixels), out of range and at random dropouts, quantised to `unit_m`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthParams {
    /// Depth unit (m); the D405's default is 0.1 mm.
    pub unit_m: f64,
    /// Stereo baseline (m): 18 mm on the D405.
    pub baseline_m: f64,
    /// Focal length of the stereo pair at its matching resolution (px).
    pub focal_px: f64,
    /// Standard deviation of the disparity (px): σ_z = z²·σ_d / (f·B).
    pub subpixel_px: f64,
    /// Offset of the whole frame (calibration error, m).
    pub offset_m: f64,
    /// Beyond this angle between the ray and the surface normal stereo finds no match (rad).
    pub max_incidence_rad: f64,
    /// Nearest and farthest depth the sensor reports (m).
    pub range_m: [f64; 2],
    /// Fraction of pixels without depth at random (weak texture, speckle).
    pub dropout: f64,
    /// Seed of the per-pixel noise.
    pub noise_seed: u64,
}

/// Everything a vision sample is rendered from: regenerating from these gives the identical
/// image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionParams {
    /// The distribution it was drawn from.
    pub distribution: Distribution,
    /// The generator seed.
    pub seed: u64,
    /// The sample's index under that seed.
    pub index: u64,
    /// Camera intrinsics.
    pub camera: CameraIntrinsics,
    /// True pose of the screw in the camera frame (yaw not reduced).
    pub screw: ScrewPose,
    /// Head type.
    pub class: ScrewClass,
    /// Scale of the head relative to its nominal size (manufacturing and wear).
    pub head_scale: f64,
    /// Finish of the head (zinc, black oxide, stainless, yellow zinc).
    pub head_finish: Finish,
    /// The cover around it.
    pub cover: CoverParams,
    /// A sticker on the cover.
    pub sticker: Option<Sticker>,
    /// Corrosion.
    pub rust: RustParams,
    /// An obstacle.
    pub obstacle: Obstacle,
    /// Point lights.
    pub lights: Vec<Light>,
    /// Ambient light (linear RGB).
    pub ambient: [f64; 3],
    /// Background level of the environment seen in reflections.
    pub env_level: f64,
    /// Bright patches of the environment.
    pub env_patches: Vec<EnvPatch>,
    /// Sensor and optics.
    pub sensor: SensorParams,
    /// The depth stream; `None` for an RGB-only camera (and for parameters stored before depth
    /// existed).
    #[serde(default)]
    pub depth: Option<DepthParams>,
}

/// Radial clearance of the sleeve around the head (m): the wall that must pass an obstacle.
pub const SLEEVE_WALL_M: f64 = 0.0025;

impl VisionParams {
    /// The parameters a stored sample was generated from.
    pub fn of_sample(sample: &VisionSample) -> Result<Option<Self>> {
        crate::stored_params(&sample.sample_id, "vision", sample.generated.as_ref())
    }

    /// Whether the scene's obstacle blocks the sleeve on its way down to the head (the
    /// `obstructed` label; the negation of `target_clear`).
    pub fn obstructed(&self) -> bool {
        let head_radius_m = self.class.head_radius_m() * self.head_scale;
        self.obstacle.blocks_sleeve(head_radius_m + SLEEVE_WALL_M)
    }
}

pub(crate) fn validate_params(p: &VisionParams) -> Result<()> {
    let bad = |field: &str, reason: String| {
        Err(Error::InvalidParams {
            what: "vision",
            field: field.to_string(),
            reason,
        })
    };
    let cam = &p.camera;
    if !(8..=1024).contains(&cam.width) || !(8..=1024).contains(&cam.height) {
        return bad(
            "camera",
            format!(
                "image size must be 8..=1024 px, found {}×{}",
                cam.width, cam.height
            ),
        );
    }
    let finite = [
        cam.fx,
        cam.fy,
        cam.cx,
        cam.cy,
        p.screw.x_m,
        p.screw.y_m,
        p.screw.z_m,
        p.screw.tilt_x_rad,
        p.screw.tilt_y_rad,
        p.screw.yaw_rad,
        p.head_scale,
        p.sensor.exposure,
        p.sensor.full_well_e,
        p.sensor.read_noise_e,
        p.sensor.blur_px,
        p.sensor.motion_px,
    ];
    if finite.iter().any(|v| !v.is_finite()) {
        return bad("", "a number is NaN or infinite".to_string());
    }
    if p.screw.z_m <= 0.01 {
        return bad(
            "screw.z_m",
            format!(
                "the screw must be in front of the camera, found {}",
                p.screw.z_m
            ),
        );
    }
    if !(0.5..=2.0).contains(&p.head_scale) {
        return bad(
            "head_scale",
            format!("expected 0.5–2, found {}", p.head_scale),
        );
    }
    if p.sensor.full_well_e < 1.0 || p.sensor.blur_px > 10.0 || p.sensor.motion_px > 20.0 {
        return bad(
            "sensor",
            "full well ≥ 1 e-, blur ≤ 10 px, motion ≤ 20 px".to_string(),
        );
    }
    if p.lights.len() > 8 || p.env_patches.len() > 16 {
        return bad("lights", "at most 8 lights and 16 patches".to_string());
    }
    if let Some(d) = &p.depth {
        let ok = (1e-6..=1e-2).contains(&d.unit_m)
            && d.baseline_m > 0.0
            && d.focal_px > 0.0
            && (0.0..=5.0).contains(&d.subpixel_px)
            && d.offset_m.abs() <= 0.01
            && (0.0..=FRAC_PI_2).contains(&d.max_incidence_rad)
            && 0.0 <= d.range_m[0]
            && d.range_m[0] < d.range_m[1]
            && (0.0..=1.0).contains(&d.dropout);
        if !ok {
            return bad(
                "depth",
                format!(
                    "expected unit 1 µm–10 mm, baseline and focal > 0, disparity noise 0–5 px, \
                     |offset| ≤ 10 mm, incidence 0–90°, 0 ≤ near < far, dropout 0–1; found {d:?}"
                ),
            );
        }
    }
    Ok(())
}

/// `cover_from_camera`: the frame the scene is built in, the screw frame at zero yaw turned
/// over (z out of the cover). The yaw is the head's turn in this frame (`Head::new`), so the
/// rendered head turns by its label once, and the cover, its texture, lights and obstacles do
/// not turn with the head.
pub(crate) fn cover_from_camera(screw: &ScrewPose) -> Isometry3<f64> {
    let screw_from_cover = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    );
    let unturned = ScrewPose {
        yaw_rad: 0.0,
        ..*screw
    };
    (unturned.camera_from_screw() * screw_from_cover).inverse()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn foam_far_away_does_not_block() {
        let foam = Obstacle::Foam {
            center_m: [0.03, 0.0],
            angle_rad: 0.0,
            size_m: [0.02, 0.01, 0.005],
            base_m: 0.0,
            color: [0.5; 3],
        };
        // Nearest edge at 0.03 − 0.01 = 0.02 m from the axis.
        assert!(!foam.blocks_sleeve(0.019));
        assert!(foam.blocks_sleeve(0.021));
    }
}
