//! Standard Denavit–Hartenberg serial chains of revolute joints.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::pose::Pose;

/// Closed interval of admissible joint values (radians, or metres for the MAU base).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimits {
    /// Lower bound.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
}

impl JointLimits {
    /// Limits `[min, max]`.
    pub const fn new(min: f64, max: f64) -> Self {
        Self { min, max }
    }

    /// Symmetric limits `[-half_range, half_range]`.
    pub const fn symmetric(half_range: f64) -> Self {
        Self::new(-half_range, half_range)
    }

    /// Whether `value` lies in the interval.
    pub fn contains(&self, value: f64) -> bool {
        value >= self.min && value <= self.max
    }

    /// `value` clamped into the interval.
    pub fn clamp(&self, value: f64) -> f64 {
        value.clamp(self.min, self.max)
    }
}

/// One revolute joint with its standard DH link parameters.
///
/// The link transform is `A(θ) = Rz(θ + theta_offset) · Tz(d) · Tx(a) · Rx(alpha)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhJoint {
    /// Offset along the previous z axis, metres.
    pub d: f64,
    /// Length along the new x axis, metres.
    pub a: f64,
    /// Twist about the new x axis, radians.
    pub alpha: f64,
    /// Constant added to the joint value, radians.
    pub theta_offset: f64,
    /// Limits on the joint value (before the offset is added).
    pub limits: JointLimits,
}

impl DhJoint {
    /// `previous_from_this` for joint value `theta`.
    pub fn transform(&self, theta: f64) -> Pose {
        Frame::dh(
            theta + self.theta_offset,
            self.d,
            self.a,
            self.alpha.sin_cos(),
        )
        .to_pose()
    }
}

/// A rigid transform as rotation matrix + translation: cheaper to compose than quaternions,
/// which is what FK and the closed-form IK do most.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Frame {
    pub(crate) r: Matrix3<f64>,
    pub(crate) p: Vector3<f64>,
}

impl Frame {
    pub(crate) fn identity() -> Self {
        Self {
            r: Matrix3::identity(),
            p: Vector3::zeros(),
        }
    }

    /// Rz(θ)·Tz(d)·Tx(a)·Rx(α), with (sin α, cos α) precomputed.
    #[inline]
    pub(crate) fn dh(theta: f64, d: f64, a: f64, (sa, ca): (f64, f64)) -> Self {
        let (st, ct) = theta.sin_cos();
        Self {
            r: Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca),
            p: Vector3::new(a * ct, a * st, d),
        }
    }

    /// Tx(x)·Ty(y)·Rz(yaw): a pose on the floor plane.
    #[inline]
    pub(crate) fn planar(x: f64, y: f64, yaw: f64) -> Self {
        let (s, c) = yaw.sin_cos();
        Self {
            r: Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
            p: Vector3::new(x, y, 0.0),
        }
    }

    pub(crate) fn from_pose(pose: &Pose) -> Self {
        Self {
            r: *pose.rotation.to_rotation_matrix().matrix(),
            p: pose.translation.vector,
        }
    }

    pub(crate) fn to_pose(self) -> Pose {
        let rotation =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.r));
        Isometry3::from_parts(Translation3::from(self.p), rotation)
    }

    #[inline]
    pub(crate) fn then(&self, next: &Frame) -> Frame {
        Frame {
            r: self.r * next.r,
            p: self.r * next.p + self.p,
        }
    }

    #[inline]
    pub(crate) fn inverse(&self) -> Frame {
        let rt = self.r.transpose();
        Frame {
            r: rt,
            p: -(rt * self.p),
        }
    }
}

/// A serial chain of revolute DH joints, base frame to flange.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "Vec<DhJoint>", into = "Vec<DhJoint>")]
pub struct DhChain {
    joints: Vec<DhJoint>,
    /// (sin α, cos α) per joint, cached because every FK needs them.
    alpha_sin_cos: Vec<(f64, f64)>,
}

impl From<Vec<DhJoint>> for DhChain {
    fn from(joints: Vec<DhJoint>) -> Self {
        Self::new(joints)
    }
}

impl From<DhChain> for Vec<DhJoint> {
    fn from(chain: DhChain) -> Self {
        chain.joints
    }
}

impl DhChain {
    /// Chain from its joints, base to flange.
    pub fn new(joints: Vec<DhJoint>) -> Self {
        let alpha_sin_cos = joints.iter().map(|j| j.alpha.sin_cos()).collect();
        Self {
            joints,
            alpha_sin_cos,
        }
    }

    /// The joints, base to flange.
    pub fn joints(&self) -> &[DhJoint] {
        &self.joints
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    #[inline]
    pub(crate) fn link(&self, i: usize, theta: f64) -> Frame {
        let j = &self.joints[i];
        Frame::dh(theta + j.theta_offset, j.d, j.a, self.alpha_sin_cos[i])
    }

    #[inline]
    pub(crate) fn fk_frame(&self, q: &[f64]) -> Frame {
        let mut base_from_link = Frame::identity();
        for (i, &theta) in q.iter().enumerate().take(self.joints.len()) {
            base_from_link = base_from_link.then(&self.link(i, theta));
        }
        base_from_link
    }

    /// `base_from_flange` for joint values `q` (one per joint; extra values are ignored).
    pub fn fk(&self, q: &[f64]) -> Pose {
        self.fk_frame(q).to_pose()
    }

    /// `base_from_link_i` for i = 0 (the base itself) … n (the flange): n + 1 frames.
    pub fn link_frames(&self, q: &[f64]) -> Vec<Pose> {
        let mut frames = Vec::with_capacity(self.joints.len() + 1);
        let mut base_from_link = Frame::identity();
        frames.push(base_from_link.to_pose());
        for (i, &theta) in q.iter().enumerate().take(self.joints.len()) {
            base_from_link = base_from_link.then(&self.link(i, theta));
            frames.push(base_from_link.to_pose());
        }
        frames
    }
}
