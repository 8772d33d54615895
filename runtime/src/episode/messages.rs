//! Typed messages of the busiest channels (`/force/wrench`, `/tf`, `/cell/motion`,
//! `/world/symbols`, `/world/rule_checks`), serialized by serde straight to JSON bytes rather
//! than through a `serde_json::Value` tree. Field for field, in the same order, they are the
//! JSON objects [`super::schemas`] describes, so a reader sees the same bytes and values as
//! when these messages were built with `json!`; every other channel is still built as a
//! [`Value`].
//!
//! Floats are `f64` throughout: a wrench sample computed in `f32` is widened first, as
//! `json!` widened it, so that its decimal form (and the value a reader parses) is unchanged.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use unbolt_world::{CommandOutcome, RobotState};

use super::reach::Stage;
use super::schemas::{MOTION, RULE_CHECKS, SYMBOLS, TF, Topic, WRENCH};

/// `foxglove.Time`-style stamp of the frame transforms: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timestamp {
    /// Whole seconds since the Unix epoch.
    pub sec: u64,
    /// Nanoseconds within the second.
    pub nsec: u64,
}

impl Timestamp {
    /// The stamp of `t_ns` nanoseconds since the Unix epoch.
    pub fn of_nanos(t_ns: u64) -> Self {
        Self {
            sec: t_ns / 1_000_000_000,
            nsec: t_ns % 1_000_000_000,
        }
    }
}

/// ROS 2 `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RosTime {
    /// Whole seconds since the Unix epoch.
    pub sec: u64,
    /// Nanoseconds within the second.
    pub nanosec: u64,
}

impl RosTime {
    /// The stamp of `t_ns` nanoseconds since the Unix epoch.
    pub fn of_nanos(t_ns: u64) -> Self {
        Self {
            sec: t_ns / 1_000_000_000,
            nanosec: t_ns % 1_000_000_000,
        }
    }
}

/// A 3-vector (`geometry_msgs/msg/Vector3`, `foxglove.Vector3`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl Vector3 {
    /// Appends `{"x":…,"y":…,"z":…}` as `serde_json` writes it.
    fn write_json(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        out.extend_from_slice(br#"{"x":"#);
        serde_json::to_writer(&mut *out, &self.x)?;
        out.extend_from_slice(br#","y":"#);
        serde_json::to_writer(&mut *out, &self.y)?;
        out.extend_from_slice(br#","z":"#);
        serde_json::to_writer(&mut *out, &self.z)?;
        out.push(b'}');
        Ok(())
    }
}

/// A unit quaternion (`foxglove.Quaternion`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// When the sample was taken.
    pub stamp: RosTime,
    /// The sensor's frame.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Wrench`: force (N) and torque (N·m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wrench {
    /// Force, N.
    pub force: Vector3,
    /// Torque, N·m.
    pub torque: Vector3,
}

/// `/force/wrench`: one force-torque sample (`geometry_msgs/msg/WrenchStamped`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrenchStamped {
    /// Stamp and sensor frame.
    pub header: Header,
    /// The sample.
    pub wrench: Wrench,
}

impl WrenchStamped {
    /// Appends the message's JSON to `out`: the bytes `serde_json` writes for it (the same
    /// keys in the same order, every number and string formatted by `serde_json` itself),
    /// without serde's per-field dispatch and key escaping, which cost more than the numbers
    /// on the log's most frequent message.
    pub fn write_json(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        let Self { header, wrench } = self;
        out.extend_from_slice(br#"{"header":{"stamp":{"sec":"#);
        serde_json::to_writer(&mut *out, &header.stamp.sec)?;
        out.extend_from_slice(br#","nanosec":"#);
        serde_json::to_writer(&mut *out, &header.stamp.nanosec)?;
        out.extend_from_slice(br#"},"frame_id":"#);
        serde_json::to_writer(&mut *out, &header.frame_id)?;
        out.extend_from_slice(br#"},"wrench":{"force":"#);
        wrench.force.write_json(out)?;
        out.extend_from_slice(br#","torque":"#);
        wrench.torque.write_json(out)?;
        out.extend_from_slice(b"}}");
        Ok(())
    }

    /// A sample `[fx, fy, fz, tx, ty, tz]` taken at `t_ns` (since the Unix epoch) in `frame_id`.
    pub fn new(t_ns: u64, frame_id: &str, w: &[f32; 6]) -> Self {
        let v = |i: usize| f64::from(w[i]);
        Self {
            header: Header {
                stamp: RosTime::of_nanos(t_ns),
                frame_id: frame_id.to_string(),
            },
            wrench: Wrench {
                force: Vector3 {
                    x: v(0),
                    y: v(1),
                    z: v(2),
                },
                torque: Vector3 {
                    x: v(3),
                    y: v(4),
                    z: v(5),
                },
            },
        }
    }
}

/// `foxglove.FrameTransform`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameTransform {
    /// When it held.
    pub timestamp: Timestamp,
    /// The parent frame.
    pub parent_frame_id: String,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's origin in the parent frame, m.
    pub translation: Vector3,
    /// The child's orientation in the parent frame.
    pub rotation: Quaternion,
}

/// `/tf`: `foxglove.FrameTransforms`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameTransforms {
    /// The transforms.
    pub transforms: Vec<FrameTransform>,
}

/// `/cell/motion`: a configuration solved for a target, verified (or refused) and sent (or
/// not).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motion {
    /// The robot.
    pub robot: String,
    /// The screw.
    pub screw: String,
    /// What the configuration is for.
    pub stage: Stage,
    /// The target pose: x, y, z (m), roll, pitch, yaw (rad).
    pub target: [f64; 6],
    /// The configuration (empty when the solver produced none).
    pub config: Vec<f64>,
    /// Which solver produced it.
    pub solver: String,
    /// Whether it passed the whole verification.
    pub verified: bool,
    /// The failed checks, named.
    pub failed: Vec<String>,
    /// Position error against the target, m (null when not finite).
    pub position_error_m: Option<f64>,
    /// Orientation error against the target, rad (null when not finite).
    pub orientation_error_rad: Option<f64>,
    /// The MAU's base path.
    pub base_path: Vec<[f64; 3]>,
    /// Whether the configuration was sent.
    pub executed: bool,
}

/// `/world/symbols`: the symbolic state observed and how the last command ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Symbols {
    /// The atoms that hold, written as PDDL.
    pub facts: Vec<String>,
    /// Every robot's live state.
    pub robots: Vec<RobotState>,
    /// How the last command ended.
    pub outcome: CommandOutcome,
}

/// One rule's checks since the last `/world/rule_checks` message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuleCheck {
    /// The rule (1–24).
    pub rule: u8,
    /// Checks.
    pub checked: u64,
    /// Of those, compliant.
    pub compliant: u64,
    /// Enforced.
    pub enforced: u64,
    /// Violated.
    pub violated: u64,
}

/// `/world/rule_checks`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuleChecks {
    /// The rules checked since the last message.
    pub rules: Vec<RuleCheck>,
}

/// A message for the log: one of the typed messages, or any other channel's JSON value.
/// Serializes as the message itself (no tag).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Message {
    /// `/force/wrench`.
    Wrench(WrenchStamped),
    /// `/tf`.
    Transforms(FrameTransforms),
    /// `/cell/motion`.
    Motion(Motion),
    /// `/world/symbols`.
    Symbols(Symbols),
    /// `/world/rule_checks`.
    RuleChecks(RuleChecks),
    /// Any other channel.
    Json(Value),
}

impl From<Value> for Message {
    fn from(value: Value) -> Self {
        Self::Json(value)
    }
}

impl From<WrenchStamped> for Message {
    fn from(message: WrenchStamped) -> Self {
        Self::Wrench(message)
    }
}

impl From<Motion> for Message {
    fn from(message: Motion) -> Self {
        Self::Motion(message)
    }
}

impl Message {
    /// `value`, read from a log on `topic`, as the runtime holds it before writing: the typed
    /// message of a typed channel when the value decodes into it and serializes back to the
    /// same JSON (so re-encoding it changes no byte), else the value itself.
    pub fn of_logged(topic: &Topic, value: Value) -> Self {
        fn typed<T>(value: &Value, wrap: fn(T) -> Message) -> Option<Message>
        where
            T: serde::de::DeserializeOwned + Serialize,
        {
            let message = T::deserialize(value).ok()?;
            let same = serde_json::to_vec(&message).ok()? == serde_json::to_vec(value).ok()?;
            same.then(|| wrap(message))
        }
        let message = match topic.name {
            n if n == WRENCH.name => typed(&value, Message::Wrench),
            n if n == TF.name => typed(&value, Message::Transforms),
            n if n == MOTION.name => typed(&value, Message::Motion),
            n if n == SYMBOLS.name => typed(&value, Message::Symbols),
            n if n == RULE_CHECKS.name => typed(&value, Message::RuleChecks),
            _ => None,
        };
        message.unwrap_or(Message::Json(value))
    }

    /// Appends the message's JSON to `out` (the bytes `serde_json::to_writer` writes for it).
    pub fn write_json(&self, out: &mut Vec<u8>) -> serde_json::Result<()> {
        match self {
            Message::Wrench(m) => m.write_json(out),
            other => serde_json::to_writer(out, other),
        }
    }

    /// Whether it is one of the typed messages.
    pub fn is_typed(&self) -> bool {
        !matches!(self, Message::Json(_))
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    /// The JSON the runtime wrote for these channels before they were typed (the `json!`
    /// literals of the cell and the logger), to compare byte for byte.
    fn wrench_as_json(t: u64, frame: &str, w: &[f32; 6]) -> Value {
        json!({
            "header": {"stamp": {"sec": t / 1_000_000_000, "nanosec": t % 1_000_000_000},
                       "frame_id": frame},
            "wrench": {"force": {"x": w[0], "y": w[1], "z": w[2]},
                       "torque": {"x": w[3], "y": w[4], "z": w[5]}},
        })
    }

    #[test]
    fn a_typed_wrench_writes_the_bytes_json_wrote() {
        // f32 samples of every magnitude, signed zeros and the non-finite ones (null).
        let samples: [[f32; 6]; 4] = [
            [
                0.465_655_4,
                -0.279_922_2,
                -0.118_983_5,
                -0.002_386_3,
                0.009_603_8,
                0.040_341_5,
            ],
            [0.0, -0.0, 1e-38, -3.4e38, 123_456.79, 1.0 / 3.0],
            [
                f32::NAN,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::MIN_POSITIVE,
                7.0,
                -7.5,
            ],
            [f32::EPSILON, 0.1, 0.2, 0.3, 1e-7, 16_777_217.0],
        ];
        for (k, w) in samples.iter().enumerate() {
            let t = super::super::SIM_EPOCH_NS + k as u64 * 10_000_001;
            let message = WrenchStamped::new(t, "mau_ft_sensor", w);
            let typed = serde_json::to_vec(&message).unwrap();
            let value = serde_json::to_vec(&wrench_as_json(t, "mau_ft_sensor", w)).unwrap();
            assert_eq!(
                String::from_utf8(typed.clone()).unwrap(),
                String::from_utf8(value).unwrap()
            );
            let mut own = Vec::new();
            Message::Wrench(message).write_json(&mut own).unwrap();
            assert_eq!(own, typed);
        }
    }

    #[test]
    fn the_wrench_writer_matches_serde_on_random_bit_patterns() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut own = Vec::new();
        for _ in 0..20_000 {
            let w: [f32; 6] = std::array::from_fn(|_| f32::from_bits(rng.random()));
            let t: u64 = rng.random();
            let frame = if rng.random_bool(0.5) {
                "mau_ft_sensor"
            } else {
                "a \"quoted\"\n"
            };
            let message = WrenchStamped::new(t, frame, &w);
            own.clear();
            message.write_json(&mut own).unwrap();
            assert_eq!(own, serde_json::to_vec(&message).unwrap(), "{message:?}");
        }
    }

    #[test]
    fn typed_channels_decode_and_others_stay_json() {
        let t = super::super::SIM_EPOCH_NS + 5;
        let wrench = wrench_as_json(t, "sau_ft_sensor", &[1.5, -2.25, 0.1, 0.0, 3.0, -4.0]);
        let m = Message::of_logged(&WRENCH, wrench.clone());
        assert!(matches!(m, Message::Wrench(_)), "{m:?}");
        assert_eq!(serde_json::to_value(&m).unwrap(), wrench);
        // A field the type does not have keeps the value as it is.
        let mut extra = wrench.clone();
        extra["extra"] = json!(1);
        assert_eq!(
            Message::of_logged(&WRENCH, extra.clone()),
            Message::Json(extra)
        );
        // So does a number the type would write differently (a null float, an integer).
        let mut odd = wrench;
        odd["wrench"]["force"]["x"] = json!(2);
        assert_eq!(Message::of_logged(&WRENCH, odd.clone()), Message::Json(odd));
        let rules = json!({"rules": [{"rule": 17, "checked": 3, "compliant": 3, "enforced": 0,
                                      "violated": 0}]});
        assert!(Message::of_logged(&RULE_CHECKS, rules).is_typed());
        let other = json!({"decision": "planned"});
        assert!(!Message::of_logged(&super::super::schemas::DECISIONS, other).is_typed());
    }

    #[test]
    fn symbols_motion_and_transforms_write_what_json_wrote() {
        let robots = vec![RobotState {
            robot: "mau".into(),
            ee_in_world: [-1.2, 0.0, 0.9],
            available: true,
            tool: None,
        }];
        let outcome = CommandOutcome::Failed {
            error: "refused \"x\"".into(),
        };
        let facts = vec!["(available mau)".to_string(), "(fits v1 s1)".to_string()];
        let typed = Symbols {
            facts: facts.clone(),
            robots: robots.clone(),
            outcome: outcome.clone(),
        };
        let value = json!({"facts": facts, "robots": robots,
                           "outcome": {"outcome": "failed", "error": "refused \"x\""}});
        assert_eq!(
            serde_json::to_string(&typed).unwrap(),
            serde_json::to_string(&value).unwrap()
        );
        let motion = Motion {
            robot: "mau".into(),
            screw: "s1".into(),
            stage: Stage::Aim,
            target: [-0.25, -0.3, 0.36, std::f64::consts::PI, 1.2e-32, 1.35],
            config: vec![-1.57, f64::NAN, 0.5],
            solver: "kinn+fallback".into(),
            verified: false,
            failed: vec!["position".into()],
            position_error_m: Some(0.001),
            orientation_error_rad: None,
            base_path: vec![[0.0, 1.0, 2.0]],
            executed: false,
        };
        let value = json!({
            "robot": "mau", "screw": "s1", "stage": "aim", "target": motion.target,
            "config": [-1.57, null, 0.5], "solver": "kinn+fallback", "verified": false,
            "failed": ["position"], "position_error_m": 0.001, "orientation_error_rad": null,
            "base_path": [[0.0, 1.0, 2.0]], "executed": false,
        });
        assert_eq!(
            serde_json::to_string(&motion).unwrap(),
            serde_json::to_string(&value).unwrap()
        );
        let tf = FrameTransforms {
            transforms: vec![FrameTransform {
                timestamp: Timestamp::of_nanos(1_767_225_600_000_000_123),
                parent_frame_id: "world".into(),
                child_frame_id: "mau_tcp".into(),
                translation: Vector3 {
                    x: -1.2,
                    y: 0.0,
                    z: 0.9,
                },
                rotation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            }],
        };
        let value = json!({"transforms": [{
            "timestamp": {"sec": 1_767_225_600u64, "nsec": 123},
            "parent_frame_id": "world", "child_frame_id": "mau_tcp",
            "translation": {"x": -1.2, "y": 0.0, "z": 0.9},
            "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
        }]});
        assert_eq!(
            serde_json::to_string(&tf).unwrap(),
            serde_json::to_string(&value).unwrap()
        );
    }
}
