//! The robots of the paper: bare UR10e, SAU (UR10e on a pedestal with the cutting tool) and MAU
//! (MiR100 planar base + UR10e with the screw-sleeve end-effector).

use std::f64::consts::{PI, TAU};

use nalgebra::{DMatrix, Isometry3, SMatrix, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::analytic::{self, IkSolutions, UrGeometry};
use crate::chain::{DhChain, DhJoint, Frame, JointLimits};
use crate::collision::{CollisionModel, LinkCapsule, Mount, ToolShape, UR10E_CAPSULES};
use crate::error::{Error, Result};
use crate::geometry::UprightBox;
use crate::pose::Pose;

/// Largest number of degrees of freedom of any robot here (the MAU).
pub const MAX_DOF: usize = 9;

/// Geometric Jacobian in a fixed buffer; columns past `dof` are zero.
pub(crate) type JacobianBuf = SMatrix<f64, 6, MAX_DOF>;

/// Which of the paper's robots a [`Robot`] models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RobotKind {
    /// The bare UR10e arm, base frame to flange.
    Ur10e,
    /// Stationary Autonomous Unit: UR10e on a pedestal, cutting tool (6 DoF).
    Sau,
    /// Mobile Autonomous Unit: MiR100 base + UR10e, screw-sleeve tool (9 DoF).
    Mau,
}

impl RobotKind {
    /// Every kind, in a stable order.
    pub const ALL: [RobotKind; 3] = [RobotKind::Ur10e, RobotKind::Sau, RobotKind::Mau];

    /// Lower-case name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            RobotKind::Ur10e => "ur10e",
            RobotKind::Sau => "sau",
            RobotKind::Mau => "mau",
        }
    }

    /// The robot model of this kind with default mounts and tool.
    pub fn robot(self) -> Robot {
        match self {
            RobotKind::Ur10e => Robot::ur10e(),
            RobotKind::Sau => Robot::sau(),
            RobotKind::Mau => Robot::mau(),
        }
    }
}

impl std::str::FromStr for RobotKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "ur10e" => Ok(RobotKind::Ur10e),
            "sau" => Ok(RobotKind::Sau),
            "mau" => Ok(RobotKind::Mau),
            _ => Err(Error::UnknownName {
                what: "robot",
                found: s.to_string(),
                expected: "ur10e, sau, mau",
            }),
        }
    }
}

impl std::fmt::Display for RobotKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Universal Robots' published standard DH parameters of the UR10e (metres, radians).
pub mod ur10e_dh {
    use std::f64::consts::FRAC_PI_2;
    /// Link offsets d1..d6.
    pub const D: [f64; 6] = [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655];
    /// Link lengths a1..a6.
    pub const A: [f64; 6] = [0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0];
    /// Link twists α1..α6.
    pub const ALPHA: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];
}

/// Height of the MiR100 top plate above the floor, metres.
pub const MIR100_TOP_PLATE_M: f64 = 0.352;
/// MiR100 footprint, length × width, metres.
pub const MIR100_FOOTPRINT_M: [f64; 2] = [0.89, 0.58];
/// Where the UR10e base sits on the MiR100 plate, forward of the footprint centre, metres.
pub const MAU_ARM_FORWARD_M: f64 = 0.20;
/// TCP of the MAU's screw-sleeve end-effector along the flange z axis, metres.
pub const MAU_SLEEVE_TCP_M: f64 = 0.200;
/// TCP of the SAU's cutting tool along the flange z axis, metres.
pub const SAU_CUTTER_TCP_M: f64 = 0.160;
/// Height of the SAU's pedestal (world floor to UR10e base), metres.
pub const SAU_PEDESTAL_M: f64 = 0.75;
/// Floor rectangle of the SAU's pedestal, centred under the arm base, metres (assumed: wider
/// than the UR10e's Ø190 mm base; the paper gives no size).
pub const SAU_PEDESTAL_SIZE_M: [f64; 2] = [0.30, 0.30];

/// The MAU's planar base: chassis pose (x, y, ψ) on the floor plus the arm mount.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarBase {
    /// Chassis footprint, length (chassis x) × width (chassis y), metres.
    pub footprint_m: [f64; 2],
    /// `chassis_from_arm_base`: where the arm's base frame sits on the chassis.
    pub chassis_from_arm_base: Pose,
    /// Floor region the chassis origin must stay in, x (metres).
    pub x_limits: JointLimits,
    /// Floor region the chassis origin must stay in, y (metres).
    pub y_limits: JointLimits,
    /// Chassis heading limits (radians).
    pub yaw_limits: JointLimits,
}

impl PlanarBase {
    /// `world_from_chassis` for a base pose (x, y, ψ).
    pub fn world_from_chassis(x: f64, y: f64, yaw: f64) -> Pose {
        Isometry3::from_parts(
            Translation3::new(x, y, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }
}

/// A robot: a UR-type DH arm, its mount in the world, its tool, and for the MAU a planar base.
///
/// Configurations are `[q1..q6]`, or `[q1..q6, x_c, y_c, ψ_c]` for the MAU (paper eq. 16).
/// Poses returned are `world_from_tool`.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    kind: RobotKind,
    arm: DhChain,
    /// `world_from_arm_base` for fixed robots; for the MAU the arm base is carried by the
    /// chassis and this is the identity.
    world_from_arm_base: Pose,
    flange_from_tool: Pose,
    base: Option<PlanarBase>,
    /// The arm's closed-form IK geometry, when the arm is UR-shaped.
    ur: Option<UrGeometry>,
    /// `world_from_arm_base` and `flange_from_tool` as matrices, cached for FK.
    mount_frame: Frame,
    tool_frame: Frame,
    chassis_mount_frame: Frame,
    /// The tool's shape along flange → TCP.
    tool_shape: ToolShape,
    /// What the arm stands on, as a collision body.
    mount_body: Option<Mount>,
    /// Capsules, mount and self-collision pairs, rebuilt with the cached frames.
    collision: CollisionModel,
}

impl Robot {
    /// The bare UR10e: base frame to flange, joint limits ±2π, elbow ±π.
    pub fn ur10e() -> Self {
        let joints = (0..6)
            .map(|i| DhJoint {
                d: ur10e_dh::D[i],
                a: ur10e_dh::A[i],
                alpha: ur10e_dh::ALPHA[i],
                theta_offset: 0.0,
                limits: if i == 2 {
                    JointLimits::symmetric(PI)
                } else {
                    JointLimits::symmetric(TAU)
                },
            })
            .collect();
        let arm = DhChain::new(joints);
        let collision = CollisionModel::new(UR10E_CAPSULES.to_vec(), None, &arm);
        Self {
            kind: RobotKind::Ur10e,
            ur: UrGeometry::of(&arm),
            arm,
            world_from_arm_base: Pose::identity(),
            flange_from_tool: Pose::identity(),
            base: None,
            mount_frame: Frame::identity(),
            tool_frame: Frame::identity(),
            chassis_mount_frame: Frame::identity(),
            tool_shape: ToolShape::SLEEVE,
            mount_body: None,
            collision,
        }
    }

    /// Recomputes the cached frames after the mount or tool changed.
    fn with_cached_frames(mut self) -> Self {
        self.mount_frame = Frame::from_pose(&self.world_from_arm_base);
        self.tool_frame = Frame::from_pose(&self.flange_from_tool);
        if let Some(base) = &self.base {
            self.chassis_mount_frame = Frame::from_pose(&base.chassis_from_arm_base);
        }
        let mut capsules = UR10E_CAPSULES.to_vec();
        capsules.extend(
            self.tool_shape
                .capsules(&self.flange_from_tool.translation.vector),
        );
        self.collision = CollisionModel::new(capsules, self.mount_body, &self.arm);
        self
    }

    /// SAU: UR10e on a [`SAU_PEDESTAL_M`] pedestal at the world origin, cutting tool TCP
    /// [`SAU_CUTTER_TCP_M`] along the flange z axis.
    /// The pedestal is a [`SAU_PEDESTAL_SIZE_M`] box from the floor to the arm base.
    pub fn sau() -> Self {
        let [length, width] = SAU_PEDESTAL_SIZE_M;
        Self {
            kind: RobotKind::Sau,
            world_from_arm_base: Isometry3::translation(0.0, 0.0, SAU_PEDESTAL_M),
            flange_from_tool: Isometry3::translation(0.0, 0.0, SAU_CUTTER_TCP_M),
            tool_shape: ToolShape::CUTTER,
            mount_body: Some(Mount::Fixed(UprightBox::new(
                [0.0, 0.0, SAU_PEDESTAL_M / 2.0],
                [length, width, SAU_PEDESTAL_M],
                0.0,
            ))),
            ..Self::ur10e()
        }
        .with_cached_frames()
    }

    /// MAU: MiR100 chassis (x, y, ψ) on the floor, UR10e base [`MAU_ARM_FORWARD_M`] forward of
    /// the footprint centre on the top plate ([`MIR100_TOP_PLATE_M`]), screw-sleeve TCP
    /// [`MAU_SLEEVE_TCP_M`] along the flange z axis. Floor region ±3 m by default. The chassis
    /// is a box of the footprint, from the floor to the top plate.
    pub fn mau() -> Self {
        Self {
            kind: RobotKind::Mau,
            world_from_arm_base: Pose::identity(),
            flange_from_tool: Isometry3::translation(0.0, 0.0, MAU_SLEEVE_TCP_M),
            tool_shape: ToolShape::SLEEVE,
            mount_body: Some(Mount::Chassis {
                size_m: [
                    MIR100_FOOTPRINT_M[0],
                    MIR100_FOOTPRINT_M[1],
                    MIR100_TOP_PLATE_M,
                ],
            }),
            base: Some(PlanarBase {
                footprint_m: MIR100_FOOTPRINT_M,
                chassis_from_arm_base: Isometry3::translation(
                    MAU_ARM_FORWARD_M,
                    0.0,
                    MIR100_TOP_PLATE_M,
                ),
                x_limits: JointLimits::symmetric(3.0),
                y_limits: JointLimits::symmetric(3.0),
                yaw_limits: JointLimits::symmetric(PI),
            }),
            ..Self::ur10e()
        }
        .with_cached_frames()
    }

    /// The same robot with the MAU base confined to a floor region (x and y limits, metres).
    pub fn with_floor_region(mut self, x: JointLimits, y: JointLimits) -> Self {
        if let Some(base) = self.base.as_mut() {
            base.x_limits = x;
            base.y_limits = y;
        }
        self
    }

    /// The same robot with another tool (`flange_from_tool`); the tool's capsules follow the
    /// flange → TCP axis.
    pub fn with_tool(mut self, flange_from_tool: Pose) -> Self {
        self.flange_from_tool = flange_from_tool;
        self.with_cached_frames()
    }

    /// The same robot with another tool shape (radii, contact length).
    pub fn with_tool_shape(mut self, shape: ToolShape) -> Self {
        self.tool_shape = shape;
        self.with_cached_frames()
    }

    /// The tool's shape.
    pub fn tool_shape(&self) -> &ToolShape {
        &self.tool_shape
    }

    /// Every capsule of the collision model (arm links and tool), in its DH frame, ordered by
    /// body.
    pub fn capsules(&self) -> &[LinkCapsule] {
        &self.collision.capsules
    }

    pub(crate) fn collision(&self) -> &CollisionModel {
        &self.collision
    }

    /// Which robot this is.
    pub fn kind(&self) -> RobotKind {
        self.kind
    }

    /// Lower-case robot name.
    pub fn name(&self) -> &'static str {
        self.kind.name()
    }

    /// The arm's DH chain.
    pub fn arm(&self) -> &DhChain {
        &self.arm
    }

    /// The planar base, for the MAU.
    pub fn base(&self) -> Option<&PlanarBase> {
        self.base.as_ref()
    }

    /// `world_from_arm_base` of a fixed robot (identity for the MAU, whose arm base moves).
    pub fn mount(&self) -> &Pose {
        &self.world_from_arm_base
    }

    /// `flange_from_tool`.
    pub fn tool(&self) -> &Pose {
        &self.flange_from_tool
    }

    /// Degrees of freedom: 6, or 9 for the MAU.
    pub fn dof(&self) -> usize {
        self.arm.dof() + if self.base.is_some() { 3 } else { 0 }
    }

    /// Limits of every configuration entry, in configuration order.
    pub fn limits(&self) -> Vec<JointLimits> {
        let mut limits: Vec<JointLimits> = self.arm.joints().iter().map(|j| j.limits).collect();
        if let Some(base) = &self.base {
            limits.extend([base.x_limits, base.y_limits, base.yaw_limits]);
        }
        limits
    }

    /// Names of the configuration entries: `q1`…`q6`, then `x_c`, `y_c`, `psi_c` for the MAU.
    pub fn joint_names(&self) -> Vec<String> {
        let mut names: Vec<String> = (1..=self.arm.dof()).map(|i| format!("q{i}")).collect();
        if self.base.is_some() {
            names.extend(["x_c", "y_c", "psi_c"].map(String::from));
        }
        names
    }

    /// Checks length and finiteness of a configuration.
    pub fn check_config(&self, config: &[f64]) -> Result<()> {
        if config.len() != self.dof() {
            return Err(Error::WrongDof {
                robot: self.name().to_string(),
                expected: self.dof(),
                found: config.len(),
            });
        }
        check_finite("configuration", config)
    }

    /// Checks a configuration and that every entry is within its limits.
    pub fn check_limits(&self, config: &[f64]) -> Result<()> {
        self.check_config(config)?;
        for (joint, (&value, lim)) in config.iter().zip(self.limits()).enumerate() {
            if !lim.contains(value) {
                return Err(Error::JointOutOfLimit {
                    joint,
                    value,
                    min: lim.min,
                    max: lim.max,
                });
            }
        }
        Ok(())
    }

    /// `world_from_arm_base` for a configuration (depends on the base pose for the MAU).
    pub fn world_from_arm_base(&self, config: &[f64]) -> Pose {
        Frame::to_pose(self.world_from_arm_base_frame(config))
    }

    #[inline]
    fn world_from_arm_base_frame(&self, config: &[f64]) -> Frame {
        match &self.base {
            None => self.mount_frame,
            Some(_) => {
                let n = self.arm.dof();
                Frame::planar(config[n], config[n + 1], config[n + 2])
                    .then(&self.chassis_mount_frame)
            }
        }
    }

    /// `world_from_link_k` for k = 0 (the arm base) … 6 (the flange), without checks.
    pub(crate) fn arm_frames(&self, config: &[f64]) -> [Frame; 7] {
        let mut frames = [self.world_from_arm_base_frame(config); 7];
        for i in 0..self.arm.dof().min(6) {
            frames[i + 1] = frames[i].then(&self.arm.link(i, config[i]));
        }
        frames
    }

    #[inline]
    pub(crate) fn fk_frame(&self, config: &[f64]) -> Frame {
        self.world_from_arm_base_frame(config)
            .then(&self.arm.fk_frame(&config[..self.arm.dof()]))
            .then(&self.tool_frame)
    }

    /// `world_from_tool` for a configuration.
    pub fn fk(&self, config: &[f64]) -> Result<Pose> {
        self.check_config(config)?;
        Ok(self.fk_unchecked(config))
    }

    /// `world_from_tool` without checking the configuration's length (panics if too short) or
    /// finiteness; for hot loops over configurations already checked.
    pub fn fk_unchecked(&self, config: &[f64]) -> Pose {
        self.fk_frame(config).to_pose()
    }

    /// Every frame along the robot in the world: for the MAU the chassis first, then the arm
    /// base, each link up to the flange, and the tool last.
    pub fn link_frames(&self, config: &[f64]) -> Result<Vec<Pose>> {
        self.check_config(config)?;
        let mut frames = Vec::with_capacity(self.arm.dof() + 3);
        if self.base.is_some() {
            let n = self.arm.dof();
            frames.push(PlanarBase::world_from_chassis(
                config[n],
                config[n + 1],
                config[n + 2],
            ));
        }
        let world_from_base = self.world_from_arm_base(config);
        let arm_frames = self.arm.link_frames(&config[..self.arm.dof()]);
        frames.extend(arm_frames.iter().map(|f| world_from_base * f));
        let flange = *frames.last().unwrap_or(&world_from_base);
        frames.push(flange * self.flange_from_tool);
        Ok(frames)
    }

    /// Geometric Jacobian (6 × dof) of the tool point in the world frame: rows
    /// `[v_x, v_y, v_z, ω_x, ω_y, ω_z]`, columns in configuration order.
    pub fn jacobian(&self, config: &[f64]) -> Result<DMatrix<f64>> {
        self.check_config(config)?;
        let (j, _) = self.jacobian_buf(config);
        Ok(DMatrix::from_fn(6, self.dof(), |r, c| j[(r, c)]))
    }

    /// Jacobian into a fixed buffer, and the tool frame it was computed at.
    pub(crate) fn jacobian_buf(&self, config: &[f64]) -> (JacobianBuf, Frame) {
        let n = self.arm.dof();
        let world_from_base = self.world_from_arm_base_frame(config);
        // Joint i turns about the z axis of link frame i (the frame before its own transform).
        let mut axes = [(Vector3::zeros(), Vector3::zeros()); 6];
        let mut frame = world_from_base;
        for (i, &theta) in config.iter().enumerate().take(n) {
            axes[i] = (frame.r.column(2).into_owned(), frame.p);
            frame = frame.then(&self.arm.link(i, theta));
        }
        let tool = frame.then(&self.tool_frame);
        let mut j = JacobianBuf::zeros();
        for (i, (z, p)) in axes.iter().enumerate().take(n) {
            let v = z.cross(&(tool.p - p));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(z);
        }
        if self.base.is_some() {
            // x_c, y_c translate the whole robot; ψ_c turns it about the world z axis through
            // the chassis origin.
            j[(0, n)] = 1.0;
            j[(1, n + 1)] = 1.0;
            j[(0, n + 2)] = -(tool.p.y - config[n + 1]);
            j[(1, n + 2)] = tool.p.x - config[n];
            j[(5, n + 2)] = 1.0;
        }
        (j, tool)
    }

    /// A uniformly random configuration within the limits (base within its floor region).
    pub fn random_config<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        self.limits()
            .iter()
            .map(|l| rng.random_range(l.min..=l.max))
            .collect()
    }

    /// Projects a configuration into the limits, in place.
    pub fn clamp_to_limits(&self, config: &mut [f64]) {
        for (v, l) in config.iter_mut().zip(self.limits()) {
            *v = l.clamp(*v);
        }
    }
}

/// Closed-form inverse kinematics.
impl Robot {
    /// Every distinct closed-form branch (up to 8) reaching `world_from_tool = target`, within
    /// the joint limits. For the UR10e and the SAU; the MAU needs a base pose, see
    /// [`Robot::ik_analytic_from_base`].
    pub fn ik_analytic(&self, target: &Pose) -> Result<IkSolutions> {
        if self.base.is_some() {
            return Err(Error::Unsupported(format!(
                "closed-form IK of the {} solves the arm from a given base pose (x_c, y_c, psi_c); \
                 give one, or use the DLS solver for whole-body IK",
                self.name()
            )));
        }
        self.ik_arm(&self.mount_frame, target, 0.0)
    }

    /// Closed-form branches of the MAU's arm, `[q1..q6]`, with the chassis at
    /// `base_pose = [x_c, y_c, ψ_c]`. Append `base_pose` to get a full configuration.
    pub fn ik_analytic_from_base(&self, target: &Pose, base_pose: [f64; 3]) -> Result<IkSolutions> {
        let Some(base) = &self.base else {
            return Err(Error::Unsupported(format!(
                "{} has no mobile base; use ik_analytic",
                self.name()
            )));
        };
        check_finite("base pose", &base_pose)?;
        let world_from_base =
            PlanarBase::world_from_chassis(base_pose[0], base_pose[1], base_pose[2])
                * base.chassis_from_arm_base;
        self.ik_arm(&Frame::from_pose(&world_from_base), target, 0.0)
    }

    /// Closed-form arm IK with the arm base at `world_from_arm_base`.
    pub(crate) fn ik_arm(
        &self,
        world_from_arm_base: &Frame,
        target: &Pose,
        q6_hint: f64,
    ) -> Result<IkSolutions> {
        let Some(ur) = &self.ur else {
            return Err(Error::Unsupported(format!(
                "the arm of {} is not UR-shaped; closed-form IK does not apply",
                self.name()
            )));
        };
        let t = target.translation.vector;
        check_finite("target pose", &[t.x, t.y, t.z])?;
        let c = target.rotation.coords;
        check_finite("target orientation", &[c.x, c.y, c.z, c.w])?;
        let base_from_flange = world_from_arm_base
            .inverse()
            .then(&Frame::from_pose(target))
            .then(&self.tool_frame.inverse());
        analytic::solve(ur, &self.arm, &base_from_flange, q6_hint).map_err(|why| {
            Error::Unreachable {
                target: Box::new(*target),
                reason: why.describe().to_string(),
            }
        })
    }

    /// Everything needed to rebuild this robot's kinematics elsewhere: DH table, limits, mount,
    /// tool and base, in plain numbers.
    pub fn description(&self) -> RobotDescription {
        let transform = |p: &Pose| TransformDescription {
            translation_m: p.translation.vector.into(),
            quat_xyzw: crate::pose::quat_xyzw(&p.rotation),
        };
        RobotDescription {
            robot: self.kind,
            convention: "standard DH: A_i = Rz(q_i + theta_offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i); \
                         world_from_tool = world_from_arm_base * A_1 ... A_6 * flange_from_tool"
                .to_string(),
            joints: self.arm.joints().to_vec(),
            world_from_arm_base: transform(&self.world_from_arm_base),
            flange_from_tool: transform(&self.flange_from_tool),
            base: self.base.as_ref().map(|b| BaseDescription {
                footprint_m: b.footprint_m,
                chassis_from_arm_base: transform(&b.chassis_from_arm_base),
                x_limits: b.x_limits,
                y_limits: b.y_limits,
                yaw_limits: b.yaw_limits,
                convention:
                    "world_from_arm_base = Tx(x_c) Ty(y_c) Rz(psi_c) * chassis_from_arm_base"
                        .to_string(),
            }),
            config_order: self.joint_names(),
        }
    }
}

/// A rigid transform in plain numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransformDescription {
    /// Translation, metres.
    pub translation_m: [f64; 3],
    /// Rotation as a unit quaternion `[x, y, z, w]`.
    pub quat_xyzw: [f64; 4],
}

/// The MAU base in plain numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseDescription {
    /// Footprint length × width, metres.
    pub footprint_m: [f64; 2],
    /// Arm mount on the chassis.
    pub chassis_from_arm_base: TransformDescription,
    /// Floor region, x.
    pub x_limits: JointLimits,
    /// Floor region, y.
    pub y_limits: JointLimits,
    /// Heading limits.
    pub yaw_limits: JointLimits,
    /// How the base pose composes with the mount.
    pub convention: String,
}

/// A robot's kinematics in plain numbers, as stored in model cards.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotDescription {
    /// Which robot.
    pub robot: RobotKind,
    /// How the numbers compose.
    pub convention: String,
    /// DH joints, base to flange.
    pub joints: Vec<DhJoint>,
    /// Arm mount (identity for the MAU, whose base carries the arm).
    pub world_from_arm_base: TransformDescription,
    /// Tool frame.
    pub flange_from_tool: TransformDescription,
    /// The MAU's planar base.
    pub base: Option<BaseDescription>,
    /// Names of the configuration entries in order.
    pub config_order: Vec<String>,
}

/// Errors with the index of the first NaN or infinity.
pub(crate) fn check_finite(what: &'static str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite {
            what,
            index,
            value: values[index],
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ur10e_home_pose_matches_dh_by_hand() {
        // q = 0: the arm stretches along −x (a2 + a3 < 0); the wrist offsets d4 and d6 point
        // along −y (α1 = α4 = π/2, α5 = −π/2), d1 − d5 along z.
        // Expected from the DH table: x = a2 + a3, y = −(d4 + d6), z = d1 − d5.
        let r = Robot::ur10e();
        let p = r
            .fk(&[0.0; 6])
            .expect("six finite joints")
            .translation
            .vector;
        let x = -0.6127 - 0.57155;
        let y = -(0.17415 + 0.11655);
        let z = 0.1807 - 0.11985;
        assert!((p - Vector3::new(x, y, z)).norm() < 1e-12, "{p:?}");
    }

    #[test]
    fn sau_and_mau_add_mount_and_tool() {
        let q = [0.3, -1.2, 1.1, -0.5, 1.4, 0.2];
        let arm = Robot::ur10e().fk(&q).expect("valid");
        let sau = Robot::sau().fk(&q).expect("valid");
        let expected = Isometry3::translation(0.0, 0.0, SAU_PEDESTAL_M)
            * arm
            * Isometry3::translation(0.0, 0.0, SAU_CUTTER_TCP_M);
        assert!((sau.to_homogeneous() - expected.to_homogeneous()).norm() < 1e-12);

        let mut qm = q.to_vec();
        qm.extend([1.0, -0.5, 0.7]);
        let mau = Robot::mau().fk(&qm).expect("valid");
        let expected = PlanarBase::world_from_chassis(1.0, -0.5, 0.7)
            * Isometry3::translation(MAU_ARM_FORWARD_M, 0.0, MIR100_TOP_PLATE_M)
            * arm
            * Isometry3::translation(0.0, 0.0, MAU_SLEEVE_TCP_M);
        assert!((mau.to_homogeneous() - expected.to_homogeneous()).norm() < 1e-12);
    }

    #[test]
    fn bad_configurations_are_rejected() {
        let r = Robot::mau();
        assert!(matches!(
            r.fk(&[0.0; 6]),
            Err(Error::WrongDof {
                expected: 9,
                found: 6,
                ..
            })
        ));
        let mut q = vec![0.0; 9];
        q[4] = f64::NAN;
        assert!(matches!(r.fk(&q), Err(Error::NonFinite { index: 4, .. })));
        q[4] = 0.0;
        q[2] = 3.5; // elbow limit ±π
        assert!(matches!(
            r.check_limits(&q),
            Err(Error::JointOutOfLimit { joint: 2, .. })
        ));
        assert!("ur5".parse::<RobotKind>().is_err());
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        // Central differences of FK: linear rows from positions, angular rows from the
        // rotation vector of R(q+h)·R(q−h)ᵀ / 2h.
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        for robot in RobotKind::ALL.map(RobotKind::robot) {
            for _ in 0..50 {
                let q = robot.random_config(&mut rng);
                let j = robot.jacobian(&q).expect("valid");
                let h = 1e-6;
                for c in 0..robot.dof() {
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    qp[c] += h;
                    qm[c] -= h;
                    let (tp, tm) = (robot.fk_unchecked(&qp), robot.fk_unchecked(&qm));
                    let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
                    let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
                    for r in 0..3 {
                        assert!(
                            (j[(r, c)] - v[r]).abs() < 1e-7,
                            "{} v col {c}",
                            robot.name()
                        );
                        assert!(
                            (j[(r + 3, c)] - w[r]).abs() < 1e-7,
                            "{} w col {c}",
                            robot.name()
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn link_frames_end_at_the_tool() {
        let robot = Robot::mau();
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let q = robot.random_config(&mut rng);
        let frames = robot.link_frames(&q).expect("valid");
        // chassis, arm base, 6 links, tool
        assert_eq!(frames.len(), 1 + 1 + 6 + 1);
        let tool = robot.fk(&q).expect("valid");
        let last = frames.last().expect("non-empty");
        assert!((last.to_homogeneous() - tool.to_homogeneous()).norm() < 1e-12);
    }
}
