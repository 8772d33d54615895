//! The KINN card body.

use serde::{Deserialize, Serialize};
use unbolt_kinematics::{RobotDescription, WorkCell};

use crate::card::{CardBody, ModelKind};
use crate::kinn::features::{Head, Normalisation, OrientationInput};
use crate::kinn::frame::FrameKind;
use crate::kinn::network::MlpSpec;
use crate::kinn::scene::{PackScene, Scenario};

/// The network architecture as the card states it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArchitectureCard {
    /// Always `"mlp"`.
    pub kind: String,
    /// Layer sizes and nonlinearity.
    #[serde(flatten)]
    pub spec: MlpSpec,
    /// How a layer computes, and where the weights are.
    pub layers: String,
    /// Trainable parameters.
    pub parameters: usize,
}

/// How poses become network inputs, as the card states it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputCard {
    /// Orientation representation.
    pub orientation: OrientationInput,
    /// The frame targets are shifted into before encoding.
    pub frame: FrameKind,
    /// Whether the shifted target's wrist centre is appended to the features.
    pub wrist_centre: bool,
    /// Names of the raw features in order.
    pub features: Vec<String>,
    /// The flag value of eq. 16 this network was trained with.
    pub flag: f64,
    /// `input = (raw − offset) / scale`.
    pub normalisation: Normalisation,
    /// The definitions in words.
    pub definition: String,
}

/// How raw outputs become a configuration, as the card states it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputCard {
    /// Head entries (configuration entry, kind, columns).
    #[serde(flatten)]
    pub head: Head,
    /// What the entries are: a full configuration (WBC) or the base pose (DC).
    pub produces: String,
    /// The definitions in words.
    pub definition: String,
}

/// The KINN card body: the scenario, the network, how poses become its inputs and its
/// outputs a configuration, the robot it was trained for, the scene it works in and the work
/// cell every answer is verified against.
///
/// Cards written before the work cell was part of the card have no `work_cell`: they still
/// parse, and [`crate::kinn::KinnSolver::from_card`] refuses them (no default is assumed: the
/// pack's height and the distances the model was judged with are not recorded in them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KinnCard {
    /// Scenario.
    pub scenario: Scenario,
    /// The paper's label for it.
    pub paper_label: String,
    /// The network.
    pub architecture: ArchitectureCard,
    /// Its inputs.
    pub input: InputCard,
    /// Its outputs.
    pub output: OutputCard,
    /// The robot: DH table, limits, mount, tool, base.
    pub robot: RobotDescription,
    /// The pack scene, including the keep-out clearances.
    pub scene: Option<PackScene>,
    /// The work cell (floor, pack box, safety distance, the MAU's clearances) a runtime
    /// verifies every answer against with `unbolt_kinematics::verify`; `None` only in cards
    /// written before it was recorded, which are refused when loaded.
    #[serde(default)]
    pub work_cell: Option<WorkCell>,
}

impl CardBody for KinnCard {
    const KIND: ModelKind = ModelKind::Kinn;
}

/// How the inputs are made, in words (the card's `input.definition`).
pub fn input_definition() -> String {
    "Raw features, in order: tool position x, y, z (m) of the target in the network's frame; \
     its orientation as `orientation` says: rpy = roll, pitch, yaw with \
     R = Rz(yaw)·Ry(pitch)·Rx(roll), pitch in [-pi/2, pi/2]; 6d = the first two columns of R \
     (r00, r10, r20, r01, r11, r21); quat = unit quaternion x, y, z, w with w >= 0; then the \
     robot flag of eq. 16; then any extra features `frame` adds; then, with `wrist_centre`, \
     the world coordinates of the wrist centre p_f - d6·z_f of the shifted target. Network input = (raw - \
     offset) / scale per feature. Frames: world = the target world_from_tool as given. \
     equivariant with a fixed robot = the target turned about the arm base's z axis by -phi: \
     target' = M·Rz(-phi)·M^-1·target with M = robot.world_from_arm_base, phi = atan2(w_y, w_x) \
     of the wrist centre w = M^-1·(p_f - d6·z_f), p_f and z_f the origin and z axis of \
     target·flange_from_tool^-1, d6 the last DH d; the network's q1 entry is q1 - phi. \
     equivariant with the mobile base = the target moved by -(x, y) and turned by -h about \
     the world z axis, h = atan2 of the world (x, y) of the tool's x axis; extra features \
     target_x, target_y, cos h, sin h; the network's base entries (x', y', psi') are relative: \
     x_c = x + cos h·x' - sin h·y', y_c = y + sin h·x' + cos h·y', psi_c = psi' + h."
        .to_string()
}

/// How outputs become a configuration, in words (the card's `output.definition`).
pub fn output_definition() -> String {
    "Each head entry reads its columns of the raw output: sin_cos (a, b) -> atan2(b, a) in \
     (-pi, pi]; scaled_tanh u -> min + (max - min)·(tanh(u) + 1)/2; linear u -> scale·u. \
     Entries are in configuration order; the equivariant frame's answer is then taken back to \
     the world as input.definition says."
        .to_string()
}
