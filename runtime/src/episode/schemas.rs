//! The channels of an episode log and their JSON schemas.
//!
//! Frame transforms use Foxglove's published `foxglove.FrameTransforms` message (JSON
//! encoding), so Foxglove's 3D panel shows the robots' tool frames without configuration; the
//! world model's records (symbols, plans, commands, monitor decisions, rule checks, outcome)
//! use schemas of our own, `unbolt.*`, declared here and checked against every message by
//! `runtime/scripts/check_mcap.py`.

/// A channel: topic, schema name and JSON schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    /// Topic name.
    pub name: &'static str,
    /// Schema name.
    pub schema_name: &'static str,
    /// The JSON schema (draft 2020-12).
    pub schema: &'static str,
}

/// `foxglove.FrameTransforms`: every robot's tool centre point in the world frame.
pub const TF: Topic = Topic {
    name: "/tf",
    schema_name: "foxglove.FrameTransforms",
    schema: r#"{
  "title": "foxglove.FrameTransforms",
  "description": "An array of FrameTransform messages",
  "type": "object",
  "properties": {
    "transforms": {
      "type": "array",
      "items": {
        "title": "foxglove.FrameTransform",
        "type": "object",
        "properties": {
          "timestamp": {
            "type": "object",
            "properties": {
              "sec": {"type": "integer", "minimum": 0},
              "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}
            },
            "required": ["sec", "nsec"]
          },
          "parent_frame_id": {"type": "string"},
          "child_frame_id": {"type": "string"},
          "translation": {
            "type": "object",
            "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}},
            "required": ["x", "y", "z"]
          },
          "rotation": {
            "type": "object",
            "properties": {
              "x": {"type": "number"}, "y": {"type": "number"},
              "z": {"type": "number"}, "w": {"type": "number"}
            },
            "required": ["x", "y", "z", "w"]
          }
        },
        "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
      }
    }
  },
  "required": ["transforms"]
}"#,
};

/// `unbolt.Symbols`: the symbolic state σ_t the runtime observed, and how the last command
/// ended.
pub const SYMBOLS: Topic = Topic {
    name: "/world/symbols",
    schema_name: "unbolt.Symbols",
    schema: r#"{
  "title": "unbolt.Symbols",
  "type": "object",
  "properties": {
    "facts": {"type": "array", "items": {"type": "string"}},
    "robots": {
      "type": "array",
      "items": {
        "type": "object",
        "properties": {
          "robot": {"type": "string"},
          "ee_in_world": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
          "available": {"type": "boolean"},
          "tool": {"type": ["string", "null"]}
        },
        "required": ["robot", "ee_in_world", "available"]
      }
    },
    "outcome": {"type": "object", "properties": {"outcome": {"enum": ["completed", "failed"]}}, "required": ["outcome"]}
  },
  "required": ["facts", "robots", "outcome"]
}"#,
};

/// `unbolt.Command`: what the monitor sent (a primitive with its robot and expected state, a
/// coordination step, or the end).
pub const COMMANDS: Topic = Topic {
    name: "/world/commands",
    schema_name: "unbolt.Command",
    schema: r#"{
  "title": "unbolt.Command",
  "type": "object",
  "properties": {
    "command": {"enum": ["coordinate", "primitive", "finish"]}
  },
  "required": ["command"]
}"#,
};

/// `unbolt.Decision`: one decision of the execution monitor (planned, assigned, dispatched,
/// done, not done, blocked, replan, goal reached, …).
pub const DECISIONS: Topic = Topic {
    name: "/world/decisions",
    schema_name: "unbolt.Decision",
    schema: r#"{
  "title": "unbolt.Decision",
  "type": "object",
  "properties": {
    "decision": {"type": "string"}
  },
  "required": ["decision"]
}"#,
};

/// `unbolt.RuleChecks`: the checks of the 24 rules that ran since the last message, per rule.
pub const RULE_CHECKS: Topic = Topic {
    name: "/world/rule_checks",
    schema_name: "unbolt.RuleChecks",
    schema: r#"{
  "title": "unbolt.RuleChecks",
  "type": "object",
  "properties": {
    "rules": {
      "type": "array",
      "items": {
        "type": "object",
        "properties": {
          "rule": {"type": "integer", "minimum": 1, "maximum": 24},
          "checked": {"type": "integer", "minimum": 0},
          "compliant": {"type": "integer", "minimum": 0},
          "enforced": {"type": "integer", "minimum": 0},
          "violated": {"type": "integer", "minimum": 0}
        },
        "required": ["rule", "checked", "compliant", "enforced", "violated"]
      }
    }
  },
  "required": ["rules"]
}"#,
};

/// `unbolt.EpisodeOutcome`: the episode's end.
pub const OUTCOME: Topic = Topic {
    name: "/episode/outcome",
    schema_name: "unbolt.EpisodeOutcome",
    schema: r#"{
  "title": "unbolt.EpisodeOutcome",
  "type": "object",
  "properties": {
    "success": {"type": "boolean"},
    "reason": {"type": "string"},
    "replans": {"type": "integer", "minimum": 0},
    "dispatched": {"type": "integer", "minimum": 0},
    "failed_primitives": {"type": "integer", "minimum": 0},
    "coordinated": {"type": "integer", "minimum": 0},
    "sim_time_s": {"type": "number", "minimum": 0}
  },
  "required": ["success", "reason", "replans", "dispatched", "failed_primitives", "coordinated", "sim_time_s"]
}"#,
};

/// `foxglove.CompressedImage`: the eye-in-hand camera's colour frame (PNG).
pub const CAMERA_COLOR: Topic = Topic {
    name: "/camera/color",
    schema_name: "foxglove.CompressedImage",
    schema: COMPRESSED_IMAGE,
};

/// `foxglove.CompressedImage`: the registered depth frame (16-bit PNG, the unit in
/// `/camera/calibration`'s frame and the episode metadata: 0.1 mm, 0 = no depth).
pub const CAMERA_DEPTH: Topic = Topic {
    name: "/camera/depth",
    schema_name: "foxglove.CompressedImage",
    schema: COMPRESSED_IMAGE,
};

const COMPRESSED_IMAGE: &str = r#"{
  "title": "foxglove.CompressedImage",
  "description": "A compressed image",
  "type": "object",
  "properties": {
    "timestamp": {
      "type": "object",
      "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}
      },
      "required": ["sec", "nsec"]
    },
    "frame_id": {"type": "string"},
    "data": {"type": "string", "contentEncoding": "base64"},
    "format": {"type": "string"}
  },
  "required": ["timestamp", "frame_id", "data", "format"]
}"#;

/// `foxglove.CameraCalibration`: the pinhole model of the frames (no distortion).
pub const CAMERA_CALIBRATION: Topic = Topic {
    name: "/camera/calibration",
    schema_name: "foxglove.CameraCalibration",
    schema: r#"{
  "title": "foxglove.CameraCalibration",
  "description": "Camera calibration parameters",
  "type": "object",
  "properties": {
    "timestamp": {
      "type": "object",
      "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}
      },
      "required": ["sec", "nsec"]
    },
    "frame_id": {"type": "string"},
    "width": {"type": "integer", "minimum": 0},
    "height": {"type": "integer", "minimum": 0},
    "distortion_model": {"type": "string"},
    "D": {"type": "array", "items": {"type": "number"}},
    "K": {"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9},
    "R": {"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9},
    "P": {"type": "array", "items": {"type": "number"}, "minItems": 12, "maxItems": 12}
  },
  "required": ["timestamp", "frame_id", "width", "height", "distortion_model", "D", "K", "R", "P"]
}"#,
};

/// `unbolt.WrenchStamped`: one sample of the 6-axis sensor, the fields of ROS 2
/// `geometry_msgs/msg/WrenchStamped` in JSON (N, N·m, sensor frame).
pub const WRENCH: Topic = Topic {
    name: "/force/wrench",
    schema_name: "unbolt.WrenchStamped",
    schema: r##"{
  "title": "unbolt.WrenchStamped",
  "type": "object",
  "properties": {
    "header": {
      "type": "object",
      "properties": {
        "stamp": {
          "type": "object",
          "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nanosec": {"type": "integer", "minimum": 0, "maximum": 999999999}
          },
          "required": ["sec", "nanosec"]
        },
        "frame_id": {"type": "string"}
      },
      "required": ["stamp", "frame_id"]
    },
    "wrench": {
      "type": "object",
      "properties": {
        "force": {"$ref": "#/$defs/vector3"},
        "torque": {"$ref": "#/$defs/vector3"}
      },
      "required": ["force", "torque"]
    }
  },
  "required": ["header", "wrench"],
  "$defs": {
    "vector3": {
      "type": "object",
      "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}},
      "required": ["x", "y", "z"]
    }
  }
}"##,
};

/// `unbolt.VisionEstimate`: the vision network's reading of one frame, the frame named by
/// its sequence numbers on `/camera/color` and `/camera/depth`, and the model that read it.
pub const VISION: Topic = Topic {
    name: "/perception/vision",
    schema_name: "unbolt.VisionEstimate",
    schema: r#"{
  "title": "unbolt.VisionEstimate",
  "type": "object",
  "properties": {
    "robot": {"type": "string"},
    "screw": {"type": "string"},
    "engagement": {"type": "integer", "minimum": 1},
    "tool_offset": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4},
    "color_sequence": {"type": "integer", "minimum": 1},
    "depth_sequence": {"type": ["integer", "null"], "minimum": 1},
    "pose": {"type": "object"},
    "class_probs": {"type": "array", "items": {"type": "number"}},
    "rust_probs": {"type": "array", "items": {"type": "number"}},
    "phi": {"type": "object", "additionalProperties": {"type": "number"}},
    "symbols": {"type": "array", "items": {"type": "string"}},
    "used": {"type": "boolean"},
    "model": {"type": "object", "required": ["family", "version", "weights_sha256"]}
  },
  "required": ["robot", "screw", "engagement", "tool_offset", "color_sequence", "pose", "phi", "symbols", "used", "model"]
}"#,
};

/// `unbolt.ForceEstimate`: the force network's reading of one exploration, the trace named
/// by its first sequence number on `/force/wrench` and its length.
pub const FORCE: Topic = Topic {
    name: "/perception/force",
    schema_name: "unbolt.ForceEstimate",
    schema: r#"{
  "title": "unbolt.ForceEstimate",
  "type": "object",
  "properties": {
    "robot": {"type": "string"},
    "screw": {"type": "string"},
    "engagement": {"type": "integer", "minimum": 1},
    "tool_offset": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4},
    "first_wrench_sequence": {"type": "integer", "minimum": 1},
    "samples": {"type": "integer", "minimum": 1},
    "dt_s": {"type": "number", "exclusiveMinimum": 0},
    "misalignment": {"type": "object"},
    "phi": {"type": "object", "additionalProperties": {"type": "number"}},
    "symbols": {"type": "array", "items": {"type": "string"}},
    "model": {"type": "object", "required": ["family", "version", "weights_sha256"]}
  },
  "required": ["robot", "screw", "engagement", "tool_offset", "first_wrench_sequence", "samples", "dt_s", "misalignment", "phi", "symbols", "model"]
}"#,
};

/// `unbolt.Fusion`: one Kalman update of a screw's pose (rule 15) and the tool correction
/// it led to, tool frame (x, y in m; tilt_x, tilt_y in rad).
pub const FUSION: Topic = Topic {
    name: "/perception/fusion",
    schema_name: "unbolt.Fusion",
    schema: r#"{
  "title": "unbolt.Fusion",
  "type": "object",
  "properties": {
    "robot": {"type": "string"},
    "screw": {"type": "string"},
    "sensor": {"enum": ["vision", "force"]},
    "components": {"type": "array", "items": {"type": "string"}},
    "measured": {"type": "array", "items": {"type": "number"}},
    "nis": {"type": ["number", "null"]},
    "accepted": {"type": "boolean"},
    "disagreement": {"type": "boolean"},
    "correction": {"type": "array", "items": {"type": "number"}},
    "sigma": {"type": "array", "items": {"type": "number", "minimum": 0}}
  },
  "required": ["robot", "screw", "sensor", "components", "measured", "accepted", "disagreement", "correction", "sigma"]
}"#,
};

/// `unbolt.Insertion`: what an insertion physically did: the sleeve's offset from the head
/// when it went down (the simulator's truth), whether the head was captured, and for a
/// captured head the verified pose the seated sleeve measures (its compliance deflection
/// `[x, y, tilt_x, tilt_y]` and the head's distance from the camera).
pub const INSERTION: Topic = Topic {
    name: "/cell/insertion",
    schema_name: "unbolt.Insertion",
    schema: r#"{
  "title": "unbolt.Insertion",
  "type": "object",
  "properties": {
    "robot": {"type": "string"},
    "screw": {"type": "string"},
    "engagement": {"type": "integer", "minimum": 1},
    "tool_offset": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4},
    "lateral_m": {"type": "number", "minimum": 0},
    "tilt_rad": {"type": "number", "minimum": 0},
    "captured": {"type": "boolean"},
    "seated": {
      "type": ["object", "null"],
      "properties": {
        "offset": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4},
        "z_m": {"type": "number"}
      }
    }
  },
  "required": ["robot", "screw", "engagement", "tool_offset", "lateral_m", "tilt_rad", "captured"]
}"#,
};

/// `unbolt.Motion`: a configuration the cell solved for a tool target, the verification it
/// passed or failed, and whether it was sent (only verified ones are): the robot's joint
/// positions (`[q1..q6]`, the MAU's `[q1..q6, x_c, y_c, psi_c]`) and the MAU's base path.
pub const MOTION: Topic = Topic {
    name: "/cell/motion",
    schema_name: "unbolt.Motion",
    schema: r#"{
  "title": "unbolt.Motion",
  "type": "object",
  "properties": {
    "robot": {"type": "string"},
    "screw": {"type": "string"},
    "stage": {"enum": ["aim", "contact"]},
    "target": {"type": "array", "items": {"type": "number"}, "minItems": 6, "maxItems": 6},
    "config": {"type": "array", "items": {"type": "number"}},
    "solver": {"enum": ["kinn", "kinn+fallback", "kinn+exact", "closed_form"]},
    "verified": {"type": "boolean"},
    "failed": {"type": "array", "items": {"type": "string"}},
    "position_error_m": {"type": ["number", "null"]},
    "orientation_error_rad": {"type": ["number", "null"]},
    "base_path": {
      "type": "array",
      "items": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
    },
    "executed": {"type": "boolean"}
  },
  "required": ["robot", "screw", "stage", "target", "config", "solver", "verified", "failed",
               "base_path", "executed"]
}"#,
};

/// `unbolt.Disturbance`: a disturbance the simulated cell applied (illumination, reflection,
/// an obstacle that appeared, a slip of the sleeve, a sensor dropout), where and how much.
pub const DISTURBANCE: Topic = Topic {
    name: "/sim/disturbance",
    schema_name: "unbolt.Disturbance",
    schema: r#"{
  "title": "unbolt.Disturbance",
  "type": "object",
  "properties": {
    "robot": {"type": "string"},
    "screw": {"type": "string"},
    "engagement": {"type": ["integer", "null"], "minimum": 1},
    "kind": {"enum": ["illumination", "reflection", "obstacle", "slip", "dropout"]},
    "detail": {"type": "object"}
  },
  "required": ["robot", "screw", "engagement", "kind", "detail"]
}"#,
};

/// `unbolt.SimTruth`: the simulator's ground truth behind a frame or a trace — for
/// evaluating the perception and the relabelling, never read by either.
pub const TRUTH: Topic = Topic {
    name: "/sim/truth",
    schema_name: "unbolt.SimTruth",
    schema: r#"{
  "title": "unbolt.SimTruth",
  "type": "object",
  "properties": {
    "robot": {"type": "string"},
    "screw": {"type": "string"},
    "of": {"enum": ["/camera/color", "/force/wrench"]},
    "sequence": {"type": "integer", "minimum": 1},
    "labels": {"type": "object"}
  },
  "required": ["robot", "screw", "of", "sequence", "labels"]
}"#,
};

/// The world model's channels, in every episode log of every scenario.
pub const WORLD: [Topic; 6] = [TF, SYMBOLS, COMMANDS, DECISIONS, RULE_CHECKS, OUTCOME];

/// Every channel an episode log may hold (the perceiving cell adds its sensors and readings).
pub const ALL: [Topic; 17] = [
    TF,
    SYMBOLS,
    COMMANDS,
    DECISIONS,
    RULE_CHECKS,
    OUTCOME,
    CAMERA_COLOR,
    CAMERA_DEPTH,
    CAMERA_CALIBRATION,
    WRENCH,
    VISION,
    FORCE,
    FUSION,
    INSERTION,
    MOTION,
    DISTURBANCE,
    TRUTH,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_is_json_with_its_own_title() {
        for t in ALL {
            let v: serde_json::Value = serde_json::from_str(t.schema).expect(t.name);
            assert_eq!(v["title"], t.schema_name, "{}", t.name);
        }
    }
}
