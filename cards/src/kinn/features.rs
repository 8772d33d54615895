//! What goes into the encoder (a pose as position + an orientation representation + the robot
//! flag, normalised) and how its raw outputs become a configuration (bounded heads). Both are
//! written into the model card, so that the network can be used without this code.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};
use unbolt_kinematics::{Pose, Robot, quat_xyzw, rpy_from_rotation};

use crate::kinn::frame::{FrameShift, TargetFrame};
use crate::kinn::scene::Scenario;

/// How the target orientation enters the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OrientationInput {
    /// Roll, pitch, yaw (the paper's x_d): discontinuous at ±π.
    Rpy,
    /// The first two columns of the rotation matrix (Zhou et al.'s continuous 6D form).
    #[serde(rename = "6d")]
    SixD,
    /// Unit quaternion `[x, y, z, w]` with w ≥ 0 (continuous except where w = 0).
    Quat,
}

impl OrientationInput {
    /// Number of values.
    pub fn len(self) -> usize {
        match self {
            OrientationInput::Rpy => 3,
            OrientationInput::SixD => 6,
            OrientationInput::Quat => 4,
        }
    }

    /// Always false: every representation has values.
    pub fn is_empty(self) -> bool {
        false
    }

    /// Name in configs and cards.
    pub fn name(self) -> &'static str {
        match self {
            OrientationInput::Rpy => "rpy",
            OrientationInput::SixD => "6d",
            OrientationInput::Quat => "quat",
        }
    }

    /// Names of the values, as written into the card.
    pub fn value_names(self) -> Vec<&'static str> {
        match self {
            OrientationInput::Rpy => vec!["roll", "pitch", "yaw"],
            OrientationInput::SixD => vec!["r00", "r10", "r20", "r01", "r11", "r21"],
            OrientationInput::Quat => vec!["qx", "qy", "qz", "qw"],
        }
    }
}

/// Raw (unnormalised) input features of a pose: `[x, y, z, orientation…, flag]`.
pub fn raw_features(pose: &Pose, orientation: OrientationInput, flag: f64, out: &mut Vec<f64>) {
    let t = pose.translation.vector;
    out.extend([t.x, t.y, t.z]);
    match orientation {
        OrientationInput::Rpy => out.extend(rpy_from_rotation(&pose.rotation)),
        OrientationInput::SixD => {
            let m = pose.rotation.to_rotation_matrix();
            let m = m.matrix();
            out.extend([
                m[(0, 0)],
                m[(1, 0)],
                m[(2, 0)],
                m[(0, 1)],
                m[(1, 1)],
                m[(2, 1)],
            ]);
        }
        OrientationInput::Quat => out.extend(quat_xyzw(&pose.rotation)),
    }
    out.push(flag);
}

/// Names of the raw features in order.
pub fn feature_names(orientation: OrientationInput) -> Vec<String> {
    let mut names: Vec<String> = ["x", "y", "z"].map(String::from).to_vec();
    names.extend(orientation.value_names().into_iter().map(String::from));
    names.push("flag".into());
    names
}

/// Per-feature affine normalisation `(raw − offset) / scale`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalisation {
    /// Subtracted first.
    pub offset: Vec<f64>,
    /// Divided by next.
    pub scale: Vec<f64>,
}

impl Normalisation {
    /// Mean and standard deviation of each feature over `rows` (a scale of 1 where a feature
    /// is constant, such as the flag).
    pub fn fit(rows: &[Vec<f64>]) -> Self {
        let n = rows.first().map_or(0, Vec::len);
        let count = rows.len().max(1) as f64;
        let mut mean = vec![0.0; n];
        for r in rows {
            for (m, v) in mean.iter_mut().zip(r) {
                *m += v / count;
            }
        }
        let mut var = vec![0.0; n];
        for r in rows {
            for ((s, v), m) in var.iter_mut().zip(r).zip(&mean) {
                *s += (v - m) * (v - m) / count;
            }
        }
        let scale = var
            .iter()
            .map(|v| if v.sqrt() > 1e-9 { v.sqrt() } else { 1.0 })
            .collect();
        let offset = mean
            .iter()
            .zip(&var)
            .map(|(m, v)| if v.sqrt() > 1e-9 { *m } else { 0.0 })
            .collect();
        Self { offset, scale }
    }

    /// Normalises one row in place.
    pub fn apply(&self, row: &mut [f64]) {
        for ((v, o), s) in row.iter_mut().zip(&self.offset).zip(&self.scale) {
            *v = (*v - o) / s;
        }
    }
}

/// Turns target poses into network inputs, and network outputs back into world answers.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoder {
    /// Orientation representation.
    pub orientation: OrientationInput,
    /// The eq. 16 flag.
    pub flag: f64,
    /// The frame targets are shifted into.
    pub frame: TargetFrame,
    /// Append the shifted target's wrist centre (world coordinates) to the features.
    pub wrist_centre: bool,
    /// Normalisation of the raw features.
    pub normalisation: Normalisation,
}

/// One target, encoded.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoded {
    /// Raw (unnormalised) features.
    pub raw: Vec<f64>,
    /// The target in the network's frame.
    pub pose: Pose,
    /// The shift that took it there.
    pub shift: FrameShift,
}

impl Encoder {
    /// Raw features of a target (before normalisation).
    pub fn encode_raw(&self, pose: &Pose) -> Encoded {
        let (shifted, shift) = self.frame.to_network(pose);
        let mut raw = Vec::with_capacity(16);
        raw_features(&shifted, self.orientation, self.flag, &mut raw);
        TargetFrame::shift_features(&shift, &mut raw);
        if self.wrist_centre {
            let w = self.frame.wrist_centre(&shifted);
            raw.extend([w.x, w.y, w.z]);
        }
        Encoded {
            raw,
            pose: shifted,
            shift,
        }
    }

    /// Normalised features of a target, appended to `out` as f32; returns the target in the
    /// network's frame and the shift.
    pub fn encode_into(&self, pose: &Pose, out: &mut Vec<f32>) -> (Pose, FrameShift) {
        let Encoded {
            mut raw,
            pose,
            shift,
        } = self.encode_raw(pose);
        self.normalisation.apply(&mut raw);
        out.extend(raw.iter().map(|&v| v as f32));
        (pose, shift)
    }

    /// Names of the raw features.
    pub fn feature_names(&self) -> Vec<String> {
        let mut names = feature_names(self.orientation);
        names.extend(self.frame.extra_features().into_iter().map(String::from));
        if self.wrist_centre {
            names.extend(["wrist_x", "wrist_y", "wrist_z"].map(String::from));
        }
        names
    }

    /// Width of the inputs.
    pub fn width(&self) -> usize {
        self.feature_names().len()
    }

    /// The world answer of one row of raw outputs.
    pub fn answer(&self, head: &Head, raw: &[f32], shift: &FrameShift) -> Vec<f64> {
        let mut values = head.decode(raw);
        TargetFrame::to_world(shift, &mut values, head.base_index());
        values
    }
}

/// How one configuration entry is read from the raw network outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum HeadKind {
    /// Two outputs (a, b): the angle is atan2(b, a), in (−π, π]; cos and sin are (a, b) / |(a, b)|.
    SinCos,
    /// One output u: value = min + (max − min)·(tanh(u) + 1)/2, inside [min, max].
    ScaledTanh {
        /// Lower limit.
        min: f64,
        /// Upper limit.
        max: f64,
    },
    /// One output u: angle = scale·u, unbounded (limits enforced by the loss's penalty).
    Linear {
        /// Radians per unit output.
        scale: f64,
    },
}

/// One configuration entry of the output head.
///
/// Read through a map so that a key neither the entry nor its kind has is refused by name
/// (serde's `deny_unknown_fields` does not see through the flattened kind).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "serde_json::Map<String, serde_json::Value>")]
pub struct HeadEntry {
    /// Configuration entry (`q1`, `x_c`, …).
    pub name: String,
    /// How it is read.
    #[serde(flatten)]
    pub kind: HeadKind,
    /// Output columns it reads.
    pub columns: Vec<usize>,
    /// Joint limits of the entry (what the penalty of a linear head enforces).
    pub limits: [f64; 2],
}

impl TryFrom<serde_json::Map<String, serde_json::Value>> for HeadEntry {
    type Error = serde_json::Error;

    fn try_from(
        mut entry: serde_json::Map<String, serde_json::Value>,
    ) -> Result<Self, serde_json::Error> {
        /// The keys of the entry itself; the rest belong to its kind.
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Fields {
            name: String,
            columns: Vec<usize>,
            limits: [f64; 2],
        }
        let own: serde_json::Map<String, serde_json::Value> = ["name", "columns", "limits"]
            .into_iter()
            .filter_map(|key| entry.remove(key).map(|v| (key.to_string(), v)))
            .collect();
        let fields: Fields = serde_json::from_value(serde_json::Value::Object(own))?;
        let kind: HeadKind = serde_json::from_value(serde_json::Value::Object(entry.clone()))?;
        // An internally tagged unit variant (`sin_cos`) ignores extra keys: any key its
        // written form lacks is unknown.
        let written = serde_json::to_value(&kind)?;
        if let Some(key) = entry.keys().find(|k| written.get(k.as_str()).is_none()) {
            return Err(serde::de::Error::custom(format!(
                "unknown field `{}` in output head entry `{}`",
                key.escape_debug(),
                fields.name.escape_debug()
            )));
        }
        Ok(HeadEntry {
            name: fields.name,
            kind,
            columns: fields.columns,
            limits: fields.limits,
        })
    }
}

/// How the arm's joint angles are produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleHead {
    /// (cos, sin) pairs, read with atan2: continuous across ±π, always within ±π.
    Sincos,
    /// One value per angle scaled by π, with a joint-limit penalty in the loss.
    Linear,
}

/// The output head: how raw outputs map to the scenario's configuration entries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Head {
    /// Entries in configuration order.
    pub entries: Vec<HeadEntry>,
    /// Number of raw outputs.
    pub outputs: usize,
}

impl Head {
    /// The head of a scenario: arm angles per `angle_head` (WBC), base x, y as scaled tanh over
    /// the floor region — or over ±`relative_base_m` when the base is answered relative to the
    /// target (equivariant frame) — and ψ as (cos, sin) (MAU).
    pub fn for_scenario(
        scenario: Scenario,
        robot: &Robot,
        angle_head: AngleHead,
        relative_base_m: Option<f64>,
    ) -> Self {
        Self::for_scenario_ranged(scenario, robot, angle_head, relative_base_m, &[])
    }

    /// [`Head::for_scenario`] with some arm joints confined to a range: each named joint
    /// leaves through a [`HeadKind::ScaledTanh`] inside its `[min, max]` instead of the angle
    /// head, so the network can only answer inside it (a branch prior: the SAU's shoulder lift
    /// kept to the half where the upper arm cannot reach into its pedestal).
    pub fn for_scenario_ranged(
        scenario: Scenario,
        robot: &Robot,
        angle_head: AngleHead,
        relative_base_m: Option<f64>,
        ranges: &[(String, [f64; 2])],
    ) -> Self {
        let names = robot.joint_names();
        let limits = robot.limits();
        let mut entries = Vec::new();
        let mut col = 0;
        let mut push = |entries: &mut Vec<HeadEntry>, i: usize, kind: HeadKind| {
            let width = if matches!(kind, HeadKind::SinCos) {
                2
            } else {
                1
            };
            entries.push(HeadEntry {
                name: names[i].clone(),
                kind,
                columns: (col..col + width).collect(),
                limits: [limits[i].min, limits[i].max],
            });
            col += width;
        };
        let arm = robot.arm().dof();
        if scenario != Scenario::MauDc {
            for (i, joint) in names.iter().enumerate().take(arm) {
                let range = ranges.iter().find(|(name, _)| name == joint);
                let kind = match (range, angle_head) {
                    (Some((_, [min, max])), _) => HeadKind::ScaledTanh {
                        min: *min,
                        max: *max,
                    },
                    (None, AngleHead::Sincos) => HeadKind::SinCos,
                    (None, AngleHead::Linear) => HeadKind::Linear { scale: PI },
                };
                push(&mut entries, i, kind);
            }
        }
        if robot.base().is_some() {
            for i in [arm, arm + 1] {
                let (min, max) = match relative_base_m {
                    Some(r) => (-r, r),
                    None => (limits[i].min, limits[i].max),
                };
                let kind = HeadKind::ScaledTanh { min, max };
                push(&mut entries, i, kind);
            }
            push(&mut entries, arm + 2, HeadKind::SinCos);
        }
        Self {
            entries,
            outputs: col,
        }
    }

    /// Index of the `x_c` entry (the base pose starts there), if any.
    pub fn base_index(&self) -> Option<usize> {
        self.entries.iter().position(|e| e.name == "x_c")
    }

    /// Decodes one row of raw outputs into configuration entries (in head order).
    pub fn decode(&self, raw: &[f32]) -> Vec<f64> {
        self.entries
            .iter()
            .map(|e| match e.kind {
                HeadKind::SinCos => {
                    let a = f64::from(raw[e.columns[0]]);
                    let b = f64::from(raw[e.columns[1]]);
                    b.atan2(a)
                }
                HeadKind::ScaledTanh { min, max } => {
                    let u = f64::from(raw[e.columns[0]]);
                    min + (max - min) * (u.tanh() + 1.0) / 2.0
                }
                HeadKind::Linear { scale } => scale * f64::from(raw[e.columns[0]]),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use unbolt_kinematics::pose_from_xyz_rpy;

    #[test]
    fn features_follow_their_definitions() {
        let pose = pose_from_xyz_rpy([0.1, -0.2, 0.3, 0.4, -0.5, 0.6]);
        let mut f = Vec::new();
        raw_features(&pose, OrientationInput::Rpy, 1.0, &mut f);
        // RPY round trip of the defining values (pitch inside ±π/2).
        let expected = [0.1, -0.2, 0.3, 0.4, -0.5, 0.6, 1.0];
        assert!(f.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-12));
        f.clear();
        raw_features(&pose, OrientationInput::SixD, 0.0, &mut f);
        let m = pose.rotation.to_rotation_matrix();
        assert!((f[3] - m[(0, 0)]).abs() < 1e-15 && (f[7] - m[(1, 1)]).abs() < 1e-15);
        assert_eq!(f.len(), 3 + 6 + 1);
        assert_eq!(feature_names(OrientationInput::Quat).len(), 3 + 4 + 1);
    }

    #[test]
    fn heads_stay_in_limits() {
        let robot = Robot::mau();
        let head = Head::for_scenario(Scenario::MauWbc, &robot, AngleHead::Sincos, None);
        assert_eq!(head.outputs, 6 * 2 + 2 + 2);
        let raw: Vec<f32> = (0..head.outputs)
            .map(|i| (i as f32 * 0.7).sin() * 40.0)
            .collect();
        let config = head.decode(&raw);
        robot.check_limits(&config).unwrap();
        let dc = Head::for_scenario(Scenario::MauDc, &robot, AngleHead::Sincos, None);
        assert_eq!(dc.outputs, 4);
        assert_eq!(dc.entries[0].name, "x_c");
        let norm = Normalisation::fit(&[vec![1.0, 5.0], vec![3.0, 5.0]]);
        // Mean 2, std 1 for the first; the constant second keeps offset 0, scale 1.
        assert_eq!(norm.offset, [2.0, 0.0]);
        assert_eq!(norm.scale, [1.0, 1.0]);
    }
}
