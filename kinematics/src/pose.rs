//! Poses: position + orientation, RPY (ROS/URDF: R = Rz(yaw)·Ry(pitch)·Rx(roll)) and quaternions.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A rigid transform `target_from_source`, metres and radians.
pub type Pose = Isometry3<f64>;

/// Below this |cos(pitch)| the RPY decomposition treats the rotation as gimbal-locked.
const GIMBAL_EPS: f64 = 1e-12;

/// Rotation from roll, pitch, yaw (radians): R = Rz(yaw)·Ry(pitch)·Rx(roll).
pub fn rotation_from_rpy(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    let (sr, cr) = (roll * 0.5).sin_cos();
    let (sp, cp) = (pitch * 0.5).sin_cos();
    let (sy, cy) = (yaw * 0.5).sin_cos();
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ))
}

/// Roll, pitch, yaw (radians) of a rotation matrix, R = Rz(yaw)·Ry(pitch)·Rx(roll).
///
/// pitch ∈ [−π/2, π/2], roll and yaw ∈ (−π, π]. Near gimbal lock (pitch → ±π/2) roll and yaw
/// are individually ill-conditioned; yaw is taken first and roll and pitch are then read from
/// Rz(−yaw)·R, whose entries stay well-conditioned, so `rotation_from_rpy(rpy_from_matrix(R))`
/// reproduces R to rounding everywhere. At exact lock yaw is 0 (the tf2 convention).
pub fn rpy_from_matrix(m: &Matrix3<f64>) -> [f64; 3] {
    let cos_pitch = m[(0, 0)].hypot(m[(1, 0)]);
    let yaw = if cos_pitch > GIMBAL_EPS {
        m[(1, 0)].atan2(m[(0, 0)])
    } else {
        0.0
    };
    let (sy, cy) = yaw.sin_cos();
    // Rows of Rz(−yaw)·R = Ry(pitch)·Rx(roll) = [[cp, sp·sr, sp·cr], [0, cr, −sr], [−sp, cp·sr, cp·cr]].
    let m00 = cy * m[(0, 0)] + sy * m[(1, 0)];
    let m11 = -sy * m[(0, 1)] + cy * m[(1, 1)];
    let m12 = -sy * m[(0, 2)] + cy * m[(1, 2)];
    let pitch = (-m[(2, 0)]).atan2(m00);
    let roll = (-m12).atan2(m11);
    [normalize_angle(roll), pitch, normalize_angle(yaw)]
}

/// Roll, pitch, yaw of a unit quaternion; see [`rpy_from_matrix`].
pub fn rpy_from_rotation(q: &UnitQuaternion<f64>) -> [f64; 3] {
    rpy_from_matrix(q.to_rotation_matrix().matrix())
}

/// Pose from `[x, y, z, roll, pitch, yaw]` (metres, radians).
pub fn pose_from_xyz_rpy(v: [f64; 6]) -> Pose {
    Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        rotation_from_rpy(v[3], v[4], v[5]),
    )
}

/// `[x, y, z, roll, pitch, yaw]` of a pose (metres, radians).
pub fn xyz_rpy(pose: &Pose) -> [f64; 6] {
    let t = pose.translation.vector;
    let [r, p, y] = rpy_from_rotation(&pose.rotation);
    [t.x, t.y, t.z, r, p, y]
}

/// Quaternion `[x, y, z, w]` with w ≥ 0.
pub fn quat_xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let c = q.coords;
    let s = if c.w < 0.0 { -1.0 } else { 1.0 };
    [s * c.x, s * c.y, s * c.z, s * c.w]
}

/// Position error (m) and geodesic orientation error (rad, in [0, π]) between two poses.
pub fn pose_error(a: &Pose, b: &Pose) -> (f64, f64) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    (dp, geodesic_angle(&a.rotation, &b.rotation))
}

/// Geodesic distance on SO(3): the angle of the rotation that takes `a` to `b`.
pub fn geodesic_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    // 2·atan2(|v|, |w|) is accurate near 0 and π, unlike 2·acos(|w|).
    let d = a.inverse() * b;
    2.0 * d.coords.xyz().norm().atan2(d.coords.w.abs())
}

/// Error twist `[Δp; Δθ]` (world frame) that takes `current` towards `target`; Δθ is the
/// rotation vector of `R_target·R_currentᵀ`.
pub fn error_twist(current: &Pose, target: &Pose) -> [f64; 6] {
    let dp: Vector3<f64> = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    [dp.x, dp.y, dp.z, dr.x, dr.y, dr.z]
}

/// Wrap an angle into (−π, π].
pub fn normalize_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut w = a.rem_euclid(TAU);
    if w > PI {
        w -= TAU;
    }
    w
}

/// A pose as `[x, y, z] m, [r, p, y] rad` for messages.
pub fn describe(pose: &Pose) -> String {
    let v = xyz_rpy(pose);
    format!(
        "[{:.4}, {:.4}, {:.4}] m, rpy [{:.4}, {:.4}, {:.4}] rad",
        v[0], v[1], v[2], v[3], v[4], v[5]
    )
}

/// A pose in the JSON shape the CLI and reports use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseJson {
    /// Position, metres.
    pub position_m: [f64; 3],
    /// Roll, pitch, yaw, radians (R = Rz·Ry·Rx).
    pub rpy_rad: [f64; 3],
    /// Unit quaternion `[x, y, z, w]`, w ≥ 0.
    pub quat_xyzw: [f64; 4],
}

impl From<&Pose> for PoseJson {
    fn from(p: &Pose) -> Self {
        let v = xyz_rpy(p);
        Self {
            position_m: [v[0], v[1], v[2]],
            rpy_rad: [v[3], v[4], v[5]],
            quat_xyzw: quat_xyzw(&p.rotation),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn rz(a: f64) -> Matrix3<f64> {
        *Rotation3::from_axis_angle(&Vector3::z_axis(), a).matrix()
    }
    fn ry(a: f64) -> Matrix3<f64> {
        *Rotation3::from_axis_angle(&Vector3::y_axis(), a).matrix()
    }
    fn rx(a: f64) -> Matrix3<f64> {
        *Rotation3::from_axis_angle(&Vector3::x_axis(), a).matrix()
    }

    #[test]
    fn rpy_matches_rz_ry_rx_product() {
        // Expected value: the definition R = Rz(yaw)·Ry(pitch)·Rx(roll), multiplied out.
        for &(r, p, y) in &[(0.3, -0.4, 1.2), (-2.9, 1.1, -0.2), (1.0, 0.0, 3.0)] {
            let expected = rz(y) * ry(p) * rx(r);
            let got = rotation_from_rpy(r, p, y).to_rotation_matrix();
            assert!((got.matrix() - expected).norm() < 1e-14);
            let back = rpy_from_matrix(&expected);
            assert!((back[0] - r).abs() < 1e-12 && (back[1] - p).abs() < 1e-12);
            assert!((back[2] - y).abs() < 1e-12);
        }
    }

    #[test]
    fn rpy_round_trip_at_and_near_gimbal_lock() {
        for &pitch in &[
            FRAC_PI_2,
            -FRAC_PI_2,
            FRAC_PI_2 - 1e-9,
            -FRAC_PI_2 + 1e-7,
            FRAC_PI_2 - 1e-4,
        ] {
            for &(roll, yaw) in &[(0.7, -1.3), (-2.0, 2.5), (0.0, 0.0), (PI, -PI)] {
                let m = rz(yaw) * ry(pitch) * rx(roll);
                let rpy = rpy_from_matrix(&m);
                assert!(rpy.iter().all(|v| v.is_finite()));
                let back = rz(rpy[2]) * ry(rpy[1]) * rx(rpy[0]);
                // At exact lock the decomposition is not unique; the rotation must be, to rounding.
                assert!(
                    (back - m).norm() < 1e-14,
                    "pitch {pitch} roll {roll} yaw {yaw}"
                );
            }
        }
    }

    #[test]
    fn quaternion_and_geodesic() {
        let a = rotation_from_rpy(0.1, 0.2, 0.3);
        let b = a * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.25);
        assert!((geodesic_angle(&a, &b) - 0.25).abs() < 1e-14);
        let q = quat_xyzw(&a);
        assert!(q[3] >= 0.0 && (q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-14);
        // Near π the atan2 form stays accurate.
        let c = a * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), PI - 1e-9);
        assert!((geodesic_angle(&a, &c) - (PI - 1e-9)).abs() < 1e-12);
    }

    #[test]
    fn normalize_is_half_open() {
        assert_eq!(normalize_angle(PI), PI);
        assert!((normalize_angle(-PI) - PI).abs() < 1e-15);
        assert!((normalize_angle(3.0 * PI + 0.5) - (-PI + 0.5)).abs() < 1e-12);
    }
}
