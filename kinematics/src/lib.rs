//! Exact f64 kinematics of the paper's two robots: the SAU (a UR10e on a pedestal, 6 DoF) and
//! the MAU (a MiR100 planar base carrying a UR10e, 9 DoF, configuration `[q1..q6, x_c, y_c,
//! ψ_c]`). Standard-DH chains with joint limits, forward kinematics of the tool and every link,
//! the geometric Jacobian, closed-form UR inverse kinematics (every branch), damped-least-squares
//! IK, and [`verify`] — the check every configuration passes before it is sent to a robot.
//!
//! Conventions: metres and radians; poses are `target_from_source` isometries; RPY is the
//! ROS/URDF convention R = Rz(yaw)·Ry(pitch)·Rx(roll).

mod analytic;
mod chain;
mod dls;
mod error;
mod pose;
mod robot;
mod verify;

pub use analytic::IkSolutions;
pub use chain::{DhChain, DhJoint, JointLimits};
pub use dls::{DlsOptions, DlsSolution};
pub use error::{Error, Result};
pub use pose::{
    Pose, PoseJson, describe as describe_pose, error_twist, geodesic_angle, normalize_angle,
    pose_error, pose_from_xyz_rpy, quat_xyzw, rotation_from_rpy, rpy_from_matrix,
    rpy_from_rotation, xyz_rpy,
};
pub use robot::{
    BaseDescription, MAU_ARM_FORWARD_M, MAU_SLEEVE_TCP_M, MAX_DOF, MIR100_FOOTPRINT_M,
    MIR100_TOP_PLATE_M, PlanarBase, Robot, RobotDescription, RobotKind, SAU_CUTTER_TCP_M,
    SAU_PEDESTAL_M, TransformDescription, ur10e_dh,
};
pub use verify::{KeepOut, Tolerance, Verification, VerifyOptions, Violation, verify};
