//! Synthetic force/torque exploration traces: what a trace is simulated from (its generator
//! parameters), how the two distributions draw them, and the labels it carries.

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::distribution::{Distribution, SampleKind, Split, SplitFractions, sample_id};
use crate::error::{Error, Result};
use crate::noise::mix64;

/// Steps of a generated trace unless asked otherwise.
pub const DEFAULT_FORCE_STEPS: usize = 150;
/// Sampling period of the traces (s): 100 Hz.
pub const FORCE_DT_S: f64 = 0.01;
/// Channels per step: Fx, Fy, Fz (N), Tx, Ty, Tz (N·m), in the sensor frame.
pub const WRENCH_CHANNELS: usize = 6;
/// Lateral misalignment range (m, ± on x and y): 3 mm.
pub const FORCE_LATERAL_M: f64 = 0.003;
/// Axial misalignment range (m, ±).
pub const FORCE_AXIAL_M: f64 = 0.0015;
/// Tilt misalignment range (rad, ± about x and y): 3°.
pub const FORCE_TILT_RAD: f64 = 3.0 * PI / 180.0;

/// Pose of the screw head relative to where the robot believes it is, in the sleeve frame
/// (z along the sleeve axis towards the screw, x and y across it, origin at the believed
/// centre of the head's top face). The convention is that of [`crate::ScrewPose`]:
/// `sleeve_from_screw = T(dx, dy, dz) · Ry(tilt_y) · Rx(tilt_x) · Rz(yaw)`, screw z into the
/// cover. `yaw` is the head's rotation relative to the sleeve's hexagon, in [−30°, 30°).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Misalignment {
    /// Lateral offset x (m).
    pub dx_m: f64,
    /// Lateral offset y (m).
    pub dy_m: f64,
    /// Axial offset (m): positive when the head is further away than believed.
    pub dz_m: f64,
    /// Tilt of the screw axis about the sleeve x axis (rad).
    pub tilt_x_rad: f64,
    /// Tilt of the screw axis about the sleeve y axis (rad).
    pub tilt_y_rad: f64,
    /// Rotation of the head about its axis relative to the sleeve (rad).
    pub yaw_rad: f64,
}

impl Misalignment {
    /// Lateral error (m).
    pub fn lateral_m(&self) -> f64 {
        self.dx_m.hypot(self.dy_m)
    }

    /// Angle between the screw axis and the sleeve axis (rad).
    pub fn tilt_rad(&self) -> f64 {
        (self.tilt_x_rad.cos() * self.tilt_y_rad.cos())
            .clamp(-1.0, 1.0)
            .acos()
    }
}

/// How the trace ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForceOutcome {
    /// The sleeve never slid over the head.
    NotSeated,
    /// The sleeve seated (clamped) and the screw held under the test torque.
    Seated,
    /// The sleeve seated and the screw broke loose and started coming out.
    ScrewOut,
}

impl ForceOutcome {
    /// Every outcome, in index order.
    pub const ALL: [ForceOutcome; 3] = [
        ForceOutcome::NotSeated,
        ForceOutcome::Seated,
        ForceOutcome::ScrewOut,
    ];

    /// Snake-case name stored in files.
    pub fn name(self) -> &'static str {
        match self {
            ForceOutcome::NotSeated => "not_seated",
            ForceOutcome::Seated => "seated",
            ForceOutcome::ScrewOut => "screw_out",
        }
    }
}

impl fmt::Display for ForceOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ForceOutcome {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|o| o.name() == s)
            .ok_or_else(|| Error::InvalidSpec {
                field: "outcome".to_string(),
                reason: format!("unknown outcome `{s}`"),
            })
    }
}

/// The hexagon head the sleeve explores (the classes a socket sleeve drives).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HexHead {
    /// Across flats (m).
    pub across_flats_m: f64,
    /// Head height (m).
    pub height_m: f64,
    /// Clearance between the sleeve's hexagon and the head, across flats (m).
    pub clearance_m: f64,
    /// Width of the sleeve mouth's 45° chamfer (m).
    pub mouth_chamfer_m: f64,
}

/// The compliant contact: stiffnesses of the contact and of the tool's passive compliance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactParams {
    /// Contact (penalty) stiffness (N/m).
    pub contact_stiffness_n_per_m: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Lateral stiffness of the passive compliance (N/m).
    pub lateral_stiffness_n_per_m: f64,
    /// Axial stiffness of the telescopic spring (N/m).
    pub axial_stiffness_n_per_m: f64,
    /// Torsional stiffness of the drive about the sleeve axis (N·m/rad).
    pub torsional_stiffness_nm_per_rad: f64,
    /// Distance from the sensor origin to the sleeve mouth along the axis (m).
    pub lever_m: f64,
}

/// What the screw does once the sleeve has seated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScrewParams {
    /// The screw is loose enough to break away under the test torque.
    pub loose: bool,
    /// Breakaway torque (N·m).
    pub breakaway_nm: f64,
    /// Running torque once moving (N·m).
    pub running_nm: f64,
    /// Thread pitch (m per revolution).
    pub pitch_m: f64,
    /// Torque the controller ramps to while testing the clamp (N·m).
    pub test_torque_nm: f64,
}

/// Sensor imperfections.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrenchNoise {
    /// White noise standard deviation of the forces (N).
    pub force_sigma_n: f64,
    /// White noise standard deviation of the torques (N·m).
    pub torque_sigma_nm: f64,
    /// Constant bias per channel left after taring (N, N·m).
    pub bias: [f64; 6],
    /// Linear drift per channel (per second).
    pub drift_per_s: [f64; 6],
    /// Random-walk standard deviation per step, relative to the white noise.
    pub random_walk: f64,
    /// Amplitude of machine vibration on the forces (N).
    pub vibration_n: f64,
    /// Vibration frequency (Hz).
    pub vibration_hz: f64,
    /// Seed of the noise.
    pub noise_seed: u64,
}

/// Everything a force trace is simulated from: simulating these again gives the identical
/// trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceParams {
    /// The distribution it was drawn from.
    pub distribution: Distribution,
    /// The generator seed.
    pub seed: u64,
    /// The sample's index under that seed.
    pub index: u64,
    /// Number of steps.
    pub steps: usize,
    /// Sampling period (s).
    pub dt_s: f64,
    /// The head and sleeve geometry.
    pub head: HexHead,
    /// The true misalignment (the regression target).
    pub misalignment: Misalignment,
    /// Contact and compliance.
    pub contact: ContactParams,
    /// The screw's behaviour once clamped.
    pub screw: ScrewParams,
    /// Sensor imperfections.
    pub noise: WrenchNoise,
}

/// Labels of a force trace.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceLabels {
    /// The misalignment at the start of the exploration.
    pub misalignment: Misalignment,
    /// How it ended.
    pub outcome: ForceOutcome,
    /// The sleeve seated on the head (`clamped`).
    pub seated: bool,
    /// The screw started coming out (`disassembled` once it is out).
    pub screw_out: bool,
    /// Step at which the sleeve seated, if it did.
    pub seated_step: Option<usize>,
}

/// One force sample: the wrench trace, its labels and the parameters it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceSample {
    /// Unique id (`force-lab-s7-0000042` for generated samples).
    pub sample_id: String,
    /// Where it came from (`synthetic:lab`, or a run for relabelled samples).
    pub source: String,
    /// Its split.
    pub split: Split,
    /// `steps × 6` wrench in the sensor frame: Fx, Fy, Fz (N), Tx, Ty, Tz (N·m).
    pub wrench: Vec<[f32; 6]>,
    /// Labels.
    pub labels: ForceLabels,
    /// Generator parameters (`None` for samples that did not come from the generator).
    pub params: Option<ForceParams>,
}

impl ForceSample {
    /// The wrench flattened row-major (`steps × 6`), the layout a batch tensor takes.
    pub fn wrench_flat(&self) -> Vec<f32> {
        self.wrench.iter().flatten().copied().collect()
    }
}

/// Generates force sample `index` of `seed` with the default length and split fractions.
pub fn generate_force(distribution: Distribution, seed: u64, index: u64) -> ForceSample {
    generate_force_with(
        distribution,
        seed,
        index,
        DEFAULT_FORCE_STEPS,
        &SplitFractions::default(),
    )
}

/// Generates force sample `index` of `seed` with `steps` steps.
pub fn generate_force_with(
    distribution: Distribution,
    seed: u64,
    index: u64,
    steps: usize,
    splits: &SplitFractions,
) -> ForceSample {
    let params = sample_force_params(distribution, seed, index, steps);
    let (wrench, labels) = crate::contact::simulate(&params);
    ForceSample {
        sample_id: sample_id(SampleKind::Force, distribution, seed, index),
        source: distribution.source(),
        split: Split::assign(seed, index, splits),
        wrench,
        labels,
        params: Some(params),
    }
}

/// Simulates the trace and labels of a parameter set (after checking it is simulable).
pub fn simulate_force(params: &ForceParams) -> Result<(Vec<[f32; 6]>, ForceLabels)> {
    let bad = |reason: String| {
        Err(Error::InvalidSpec {
            field: "force params".to_string(),
            reason,
        })
    };
    if !(crate::contact::MIN_STEPS..=10_000).contains(&params.steps) {
        return bad(format!(
            "steps must be {}..=10000, found {}",
            crate::contact::MIN_STEPS,
            params.steps
        ));
    }
    let m = &params.misalignment;
    let c = &params.contact;
    let numbers = [
        params.dt_s,
        m.dx_m,
        m.dy_m,
        m.dz_m,
        m.tilt_x_rad,
        m.tilt_y_rad,
        m.yaw_rad,
        c.contact_stiffness_n_per_m,
        c.lateral_stiffness_n_per_m,
        c.axial_stiffness_n_per_m,
        c.torsional_stiffness_nm_per_rad,
        params.head.across_flats_m,
    ];
    if numbers.iter().any(|v| !v.is_finite()) {
        return bad("a number is NaN or infinite".to_string());
    }
    if params.dt_s <= 0.0
        || c.contact_stiffness_n_per_m <= 0.0
        || c.lateral_stiffness_n_per_m <= 0.0
        || c.axial_stiffness_n_per_m <= 0.0
        || c.torsional_stiffness_nm_per_rad <= 0.0
        || params.head.across_flats_m <= 0.0
    {
        return bad("period, stiffnesses and head size must be positive".to_string());
    }
    Ok(crate::contact::simulate(params))
}

/// Draws the generator parameters of force sample `index` of `seed` from a distribution.
pub fn sample_force_params(
    distribution: Distribution,
    seed: u64,
    index: u64,
    steps: usize,
) -> ForceParams {
    let stream = mix64(0x0066_6f72_6365, distribution as u64);
    let mut rng = StdRng::seed_from_u64(mix64(mix64(seed, stream), index));
    let lab = distribution == Distribution::Lab;
    let deg = PI / 180.0;
    // M8 (13 mm) and M6 flange (10 mm) hexagon heads, the two socket sleeves.
    let (across_flats_m, height_m) = if rng.random::<f64>() < 0.5 {
        (0.013, 0.0053)
    } else {
        (0.010, 0.0060)
    };
    let head = HexHead {
        across_flats_m: across_flats_m * (1.0 + rng.random_range(-0.01..0.01)),
        height_m,
        clearance_m: rng.random_range(0.00015..0.0003),
        mouth_chamfer_m: rng.random_range(0.0007..0.0009),
    };
    // A third of the traces start close (≤ 1 mm, ≤ 1.5°), where the sleeve usually seats.
    let close = rng.random::<f64>() < 0.35;
    let lateral = if close { 0.001 } else { FORCE_LATERAL_M };
    let tilt = if close { 1.5 * deg } else { FORCE_TILT_RAD };
    let misalignment = Misalignment {
        dx_m: rng.random_range(-lateral..lateral),
        dy_m: rng.random_range(-lateral..lateral),
        dz_m: rng.random_range(-FORCE_AXIAL_M..FORCE_AXIAL_M),
        tilt_x_rad: rng.random_range(-tilt..tilt),
        tilt_y_rad: rng.random_range(-tilt..tilt),
        yaw_rad: rng.random_range(-PI / 6.0..PI / 6.0),
    };
    let spread = if lab { 0.25 } else { 0.5 };
    let vary = |rng: &mut StdRng, v: f64| v * (1.0 + rng.random_range(-spread..spread));
    let contact = ContactParams {
        contact_stiffness_n_per_m: vary(&mut rng, 60_000.0),
        friction: rng.random_range(0.1..if lab { 0.25 } else { 0.4 }),
        lateral_stiffness_n_per_m: vary(&mut rng, 5_000.0),
        axial_stiffness_n_per_m: vary(&mut rng, 4_000.0),
        torsional_stiffness_nm_per_rad: vary(&mut rng, 60.0),
        lever_m: rng.random_range(0.11..0.13),
    };
    let loose = rng.random::<f64>() < 0.5;
    let breakaway_nm = rng.random_range(1.0..3.0);
    let screw = ScrewParams {
        loose,
        breakaway_nm,
        running_nm: rng.random_range(0.15..0.5),
        pitch_m: if across_flats_m > 0.012 {
            0.00125
        } else {
            0.001
        },
        test_torque_nm: if loose {
            breakaway_nm * rng.random_range(1.2..1.6)
        } else {
            breakaway_nm * rng.random_range(0.5..0.9)
        },
    };
    let (f_sigma, t_sigma, bias_f, drift_f, vib) = if lab {
        (
            rng.random_range(0.04..0.08),
            rng.random_range(0.002..0.004),
            0.2,
            0.05,
            0.0,
        )
    } else {
        (
            rng.random_range(0.08..0.25),
            rng.random_range(0.004..0.012),
            0.8,
            0.3,
            rng.random_range(0.0..0.4),
        )
    };
    let mut bias = [0.0; 6];
    let mut drift_per_s = [0.0; 6];
    for c in 0..6 {
        let scale = if c < 3 { 1.0 } else { 0.05 };
        bias[c] = rng.random_range(-bias_f..bias_f) * scale;
        drift_per_s[c] = rng.random_range(-drift_f..drift_f) * scale;
    }
    let noise = WrenchNoise {
        force_sigma_n: f_sigma,
        torque_sigma_nm: t_sigma,
        bias,
        drift_per_s,
        random_walk: if lab { 0.05 } else { 0.15 },
        vibration_n: vib,
        vibration_hz: rng.random_range(8.0..30.0),
        noise_seed: rng.random(),
    };
    ForceParams {
        distribution,
        seed,
        index,
        steps,
        dt_s: FORCE_DT_S,
        head,
        misalignment,
        contact,
        screw,
        noise,
    }
}
