//! The one check every configuration passes before it goes to a robot (the paper's rule 24):
//! forward kinematics against the target, joint limits, reachability, safety distance.

use serde::{Deserialize, Serialize};

use crate::pose::{Pose, pose_error};
use crate::robot::Robot;

/// Position and orientation tolerance of a pose match.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tolerance {
    /// Largest position error, metres.
    pub position_m: f64,
    /// Largest geodesic orientation error, radians.
    pub orientation_rad: f64,
}

impl Tolerance {
    /// 5 mm / 2°: the paper's Fig. 8 success criterion.
    pub const COARSE: Tolerance = Tolerance {
        position_m: 5e-3,
        orientation_rad: 2.0 * std::f64::consts::PI / 180.0,
    };
    /// 1 mm / 0.1°: what sleeve insertion needs.
    pub const FINE: Tolerance = Tolerance {
        position_m: 1e-3,
        orientation_rad: 0.1 * std::f64::consts::PI / 180.0,
    };
    /// 1e-5 m / 1e-5 rad: numerical exactness.
    pub const EXACT: Tolerance = Tolerance {
        position_m: 1e-5,
        orientation_rad: 1e-5,
    };
}

/// A point the robot must keep away from (another robot's end-effector, the battery pack's
/// reference point), with the required clearance δ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KeepOut {
    /// Centre in the world frame, metres.
    pub center_m: [f64; 3],
    /// Required distance from every frame origin of the robot, metres.
    pub clearance_m: f64,
}

/// What a configuration is checked against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VerifyOptions {
    /// Pose tolerance.
    pub tolerance: Tolerance,
    /// Keep-out points checked against every link frame origin and the tool.
    pub keep_out: Vec<KeepOut>,
}

impl VerifyOptions {
    /// Only a pose tolerance, no keep-out points.
    pub fn tolerance(tolerance: Tolerance) -> Self {
        Self {
            tolerance,
            keep_out: Vec::new(),
        }
    }
}

/// One reason a configuration must not be sent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Violation {
    /// The configuration has the wrong length.
    WrongDof {
        /// Degrees of freedom of the robot.
        expected: usize,
        /// Values given.
        found: usize,
    },
    /// NaN or infinity.
    NonFinite {
        /// Configuration index.
        joint: usize,
    },
    /// A joint (or the MAU base) outside its limits.
    JointLimit {
        /// Configuration entry name (`q3`, `x_c`, …).
        joint: String,
        /// Value.
        value: f64,
        /// Lower limit.
        min: f64,
        /// Upper limit.
        max: f64,
    },
    /// The tool is too far from the target position.
    Position {
        /// Error, metres.
        error_m: f64,
        /// Tolerance, metres.
        tolerance_m: f64,
    },
    /// The tool orientation is too far from the target's.
    Orientation {
        /// Geodesic error, radians.
        error_rad: f64,
        /// Tolerance, radians.
        tolerance_rad: f64,
    },
    /// A frame of the robot is closer to a keep-out point than its clearance.
    SafetyDistance {
        /// Index into the robot's [`Robot::link_frames`].
        frame: usize,
        /// Index into [`VerifyOptions::keep_out`].
        keep_out: usize,
        /// Distance found, metres.
        distance_m: f64,
        /// Clearance required, metres.
        clearance_m: f64,
    },
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Violation::WrongDof { expected, found } => {
                write!(f, "expected {expected} joint values, found {found}")
            }
            Violation::NonFinite { joint } => write!(f, "joint {joint} is not finite"),
            Violation::JointLimit {
                joint,
                value,
                min,
                max,
            } => write!(f, "{joint} = {value:.6} outside [{min:.6}, {max:.6}]"),
            Violation::Position {
                error_m,
                tolerance_m,
            } => write!(
                f,
                "position error {:.4} mm > {:.4} mm",
                error_m * 1e3,
                tolerance_m * 1e3
            ),
            Violation::Orientation {
                error_rad,
                tolerance_rad,
            } => write!(
                f,
                "orientation error {:.5} deg > {:.5} deg",
                error_rad.to_degrees(),
                tolerance_rad.to_degrees()
            ),
            Violation::SafetyDistance {
                frame,
                keep_out,
                distance_m,
                clearance_m,
            } => write!(
                f,
                "frame {frame} is {:.1} mm from keep-out point {keep_out} (needs {:.1} mm)",
                distance_m * 1e3,
                clearance_m * 1e3
            ),
        }
    }
}

/// The verdict on one configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    /// Distance from the tool to the target position, metres (NaN if FK was impossible).
    pub position_err_m: f64,
    /// Geodesic angle between tool and target orientation, radians (NaN if FK was impossible).
    pub orientation_err_rad: f64,
    /// Every reason not to send the configuration; empty when it may be sent.
    pub violations: Vec<Violation>,
}

impl Verification {
    /// Whether the configuration may be sent: it reaches the target within tolerance, within
    /// limits, clear of every keep-out point.
    pub fn passed(&self) -> bool {
        self.violations.is_empty()
    }

    /// Whether the tool pose matches the target within tolerance (limits aside).
    pub fn within_tolerance(&self) -> bool {
        !self.violations.iter().any(|v| {
            matches!(
                v,
                Violation::Position { .. }
                    | Violation::Orientation { .. }
                    | Violation::WrongDof { .. }
                    | Violation::NonFinite { .. }
            )
        })
    }

    /// Whether every joint lies within its limits.
    pub fn within_limits(&self) -> bool {
        !self
            .violations
            .iter()
            .any(|v| matches!(v, Violation::JointLimit { .. }))
    }

    /// The violations as one line, for logs and errors.
    pub fn summary(&self) -> String {
        if self.passed() {
            return "passed".to_string();
        }
        self.violations
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join("; ")
    }
}

/// Verifies `config` against `target` (rule 24). Never fails: a malformed configuration is a
/// violation, reported like any other.
pub fn verify(
    robot: &Robot,
    config: &[f64],
    target: &Pose,
    options: &VerifyOptions,
) -> Verification {
    let mut violations = Vec::new();
    if config.len() != robot.dof() {
        violations.push(Violation::WrongDof {
            expected: robot.dof(),
            found: config.len(),
        });
    }
    violations.extend(
        config
            .iter()
            .enumerate()
            .filter(|(_, v)| !v.is_finite())
            .map(|(joint, _)| Violation::NonFinite { joint }),
    );
    if !violations.is_empty() {
        return Verification {
            position_err_m: f64::NAN,
            orientation_err_rad: f64::NAN,
            violations,
        };
    }
    for ((value, limits), name) in config.iter().zip(robot.limits()).zip(robot.joint_names()) {
        if !limits.contains(*value) {
            violations.push(Violation::JointLimit {
                joint: name,
                value: *value,
                min: limits.min,
                max: limits.max,
            });
        }
    }
    let reached = robot.fk_unchecked(config);
    let (position_err_m, orientation_err_rad) = pose_error(&reached, target);
    let tol = options.tolerance;
    // A NaN error (a NaN target) fails too.
    if position_err_m.is_nan() || position_err_m > tol.position_m {
        violations.push(Violation::Position {
            error_m: position_err_m,
            tolerance_m: tol.position_m,
        });
    }
    if orientation_err_rad.is_nan() || orientation_err_rad > tol.orientation_rad {
        violations.push(Violation::Orientation {
            error_rad: orientation_err_rad,
            tolerance_rad: tol.orientation_rad,
        });
    }
    if !options.keep_out.is_empty() {
        let frames = robot.link_frames(config).unwrap_or_default();
        for (k, zone) in options.keep_out.iter().enumerate() {
            let center = nalgebra::Vector3::from(zone.center_m);
            for (frame, pose) in frames.iter().enumerate() {
                let distance_m = (pose.translation.vector - center).norm();
                if distance_m < zone.clearance_m {
                    violations.push(Violation::SafetyDistance {
                        frame,
                        keep_out: k,
                        distance_m,
                        clearance_m: zone.clearance_m,
                    });
                }
            }
        }
    }
    Verification {
        position_err_m,
        orientation_err_rad,
        violations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verification_reports_each_problem() {
        let robot = Robot::sau();
        let q = [0.4, -1.0, 1.2, -0.3, 1.0, 0.5];
        let target = robot.fk(&q).expect("valid");
        let opts = VerifyOptions::tolerance(Tolerance::EXACT);
        assert!(verify(&robot, &q, &target, &opts).passed());

        // 2 mm off in x: position violation only.
        let off = nalgebra::Isometry3::translation(0.002, 0.0, 0.0) * target;
        let v = verify(&robot, &q, &off, &opts);
        assert!(!v.passed() && v.within_limits() && !v.within_tolerance());
        assert!((v.position_err_m - 0.002).abs() < 1e-12);
        assert!(v.within_tolerance() || matches!(v.violations[0], Violation::Position { .. }));

        let mut bad = q;
        bad[2] = 3.3; // elbow ±π
        let v = verify(
            &robot,
            &bad,
            &target,
            &VerifyOptions::tolerance(Tolerance::COARSE),
        );
        assert!(
            v.violations
                .iter()
                .any(|x| matches!(x, Violation::JointLimit { joint, .. } if joint == "q3"))
        );

        let v = verify(&robot, &[0.0; 5], &target, &opts);
        assert!(matches!(
            v.violations[0],
            Violation::WrongDof {
                expected: 6,
                found: 5
            }
        ));
        let mut nan = q;
        nan[1] = f64::NAN;
        assert!(matches!(
            verify(&robot, &nan, &target, &opts).violations[0],
            Violation::NonFinite { joint: 1 }
        ));

        // A keep-out point at the tool itself.
        let t = target.translation.vector;
        let opts = VerifyOptions {
            tolerance: Tolerance::EXACT,
            keep_out: vec![KeepOut {
                center_m: [t.x, t.y, t.z],
                clearance_m: 0.05,
            }],
        };
        let v = verify(&robot, &q, &target, &opts);
        assert!(
            v.violations
                .iter()
                .any(|x| matches!(x, Violation::SafetyDistance { .. }))
        );
    }
}
