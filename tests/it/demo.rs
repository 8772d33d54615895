//! End-to-end test of `unbolt demo`, the README's main command: every stage runs, the report is
//! written in both forms, and the figures that do not depend on the clock repeat with the seed.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn demo(out: &Path, work: &Path, seed: u64) -> Value {
    let status = Command::new(env!("CARGO_BIN_EXE_unbolt"))
        .args(["demo", "--seed", &seed.to_string()])
        .arg("--out")
        .arg(out)
        .arg("--work")
        .arg(work)
        .output()
        .expect("run unbolt demo");
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let md = std::fs::read_to_string(out.join("demo.md")).expect("demo.md");
    for stage in [
        "kinematics",
        "planning",
        "perception",
        "kinn",
        "episodes",
        "line",
        "retrain",
    ] {
        assert!(md.contains(&format!("## {stage} (")), "{md}");
    }
    serde_json::from_str(&std::fs::read_to_string(out.join("demo.json")).expect("demo.json"))
        .expect("demo.json is JSON")
}

fn stage<'a>(report: &'a Value, name: &str) -> &'a Value {
    report["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .find(|s| s["stage"] == name)
        .map(|s| &s["results"])
        .unwrap_or_else(|| panic!("no stage {name}"))
}

#[test]
fn demo_runs_every_stage_and_repeats_with_its_seed() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let first = demo(&tmp.path().join("a"), &tmp.path().join("work-a"), 3);

    // Closed-form IK solves every reachable pose it is given.
    for row in stage(&first, "kinematics")["ik_round_trips"]
        .as_array()
        .expect("rows")
    {
        if row["method"] == "analytic" {
            assert_eq!(row["solved"], row["poses"], "{row}");
        }
    }
    // Both searches return a plan the checker accepts; both monitored episodes recover.
    let planning = stage(&first, "planning");
    for search in ["astar", "gbfs"] {
        assert_eq!(planning["searches"][search]["valid"], true, "{planning}");
    }
    for episode in planning["episodes"].as_array().expect("episodes") {
        assert_eq!(episode["success"], true, "{episode}");
    }
    // Refinement never makes the smoke KINN worse, and no row of `kinn solve` is lost.
    let solve = stage(&first, "kinn")["solve"]
        .as_array()
        .expect("solve rows");
    let ok = |i: usize| solve[i]["ok_at_1mm_0.1deg"].as_u64().expect("ok count");
    assert!(ok(1) >= ok(0) && ok(1) > 0, "{solve:?}");
    for row in solve {
        let counted = row["ok_at_1mm_0.1deg"].as_u64().unwrap_or(0)
            + row["failed"].as_u64().unwrap_or(0)
            + row["malformed"].as_u64().unwrap_or(0);
        assert_eq!(Some(counted), row["queries"].as_u64(), "{row}");
    }

    // Same seed in a fresh work directory: the same plans and the same solve counts.
    let second = demo(&tmp.path().join("b"), &tmp.path().join("work-b"), 3);
    assert_eq!(
        stage(&first, "planning")["searches"]["gbfs"]["length"],
        stage(&second, "planning")["searches"]["gbfs"]["length"]
    );
    let counts = |r: &Value| {
        stage(r, "kinn")["solve"]
            .as_array()
            .expect("solve rows")
            .iter()
            .map(|row| row["ok_at_1mm_0.1deg"].clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(counts(&first), counts(&second));
    let rmse = |r: &Value| {
        stage(r, "perception")["vision"]["metrics"]["val"]["pose"]["position_rmse_mm"].clone()
    };
    assert_eq!(rmse(&first), rmse(&second));
    // Every episode log was read back; the same seed runs the same episodes.
    let episodes = |r: &Value| stage(r, "episodes").clone();
    assert!(episodes(&first)["messages_read_back"].as_u64().unwrap_or(0) > 0);
    for key in ["success_pct", "mean_primitives", "log_bytes"] {
        assert_eq!(episodes(&first)[key], episodes(&second)[key], "{key}");
    }
    // The perceiving cell read frames with the perception stage's models, and the same seed
    // and models give the same episodes and the same relabelled rows.
    let line = |r: &Value| stage(r, "line").clone();
    assert!(line(&first)["perception"]["frames"].as_u64().unwrap_or(0) > 0);
    for key in ["success_pct", "log_bytes", "relabel"] {
        assert_eq!(line(&first)[key], line(&second)[key], "{key}");
    }
    // The retrain stage's gate decided on the same figures both times.
    for network in ["vision", "force"] {
        let decision = |r: &Value| stage(r, "retrain")[network]["decision"].clone();
        for key in ["promoted", "candidate_metrics", "current_metrics", "reason"] {
            assert_eq!(
                decision(&first)[key],
                decision(&second)[key],
                "{network} {key}"
            );
        }
        if stage(&first, "retrain")[network]["retrained"] == true {
            assert!(decision(&first)["current_metrics"]["position_rmse_mm"].is_number());
        }
    }
}
