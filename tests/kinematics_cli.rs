//! End-to-end tests of `unbolt fk` and `unbolt ik`.

use std::process::Command;

fn unbolt(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_unbolt"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

#[test]
fn fk_prints_position_rpy_and_quaternion() {
    // UR10e at q = 0, by hand from the DH table: x = a2 + a3, y = −(d4 + d6), z = d1 − d5,
    // orientation Rx(π/2).
    let v = json(&unbolt(&["fk", "--robot", "ur10e", "--q", "0,0,0,0,0,0"]));
    let p: Vec<f64> = serde_json::from_value(v["position_m"].clone()).unwrap();
    let expected = [-1.18425, -0.2907, 0.06085];
    for (a, b) in p.iter().zip(expected) {
        assert!((a - b).abs() < 1e-12, "{p:?}");
    }
    let rpy: Vec<f64> = serde_json::from_value(v["rpy_rad"].clone()).unwrap();
    assert!((rpy[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && rpy[1].abs() < 1e-12);
    let q: Vec<f64> = serde_json::from_value(v["quat_xyzw"].clone()).unwrap();
    assert!((q[0] - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
}

#[test]
fn ik_round_trips_through_fk_for_every_robot() {
    let cases = [
        ("ur10e", "0.3,-1.1,1.3,-0.4,1.2,0.5", vec![]),
        ("sau", "-0.7,-1.6,1.9,-1.9,-1.5,0.2", vec![]),
        (
            "mau",
            "0.2,-1.3,1.6,-1.8,-1.6,0.1,0.5,-0.3,0.4",
            vec!["--method", "dls"],
        ),
        (
            "mau",
            "0.2,-1.3,1.6,-1.8,-1.6,0.1,0.5,-0.3,0.4",
            vec!["--method", "analytic", "--base", "0.5,-0.3,0.4"],
        ),
    ];
    for (robot, q, extra) in cases {
        let fk = json(&unbolt(&["fk", "--robot", robot, "--q", q]));
        let mut pose: Vec<f64> = serde_json::from_value(fk["position_m"].clone()).unwrap();
        pose.extend(serde_json::from_value::<Vec<f64>>(fk["rpy_rad"].clone()).unwrap());
        let pose = pose
            .iter()
            .map(|v| format!("{v:.17}"))
            .collect::<Vec<_>>()
            .join(",");
        let mut args = vec!["ik", "--robot", robot, "--pose", &pose];
        args.extend(extra.iter().copied());
        let ik = json(&unbolt(&args));
        let solutions = ik["solutions"].as_array().unwrap();
        assert!(!solutions.is_empty(), "{robot}: no solution");
        for s in solutions {
            assert_eq!(s["passed"], true, "{robot}: {s}");
            assert!(s["position_err_m"].as_f64().unwrap() < 1e-9);
        }
    }
}

#[test]
fn bad_arguments_name_the_problem() {
    let cases: [(&[&str], &str); 5] = [
        (
            &["fk", "--robot", "mau", "--q", "0,0,0"],
            "9 degrees of freedom, got 3",
        ),
        (&["fk", "--robot", "ur5", "--q", "0"], "unknown robot"),
        (
            &["ik", "--robot", "sau", "--pose", "nan,0,1,0,0,0"],
            "not finite",
        ),
        (
            &["ik", "--robot", "sau", "--pose", "4,0,1,0,0,0"],
            "unreachable",
        ),
        (
            &[
                "ik",
                "--robot",
                "mau",
                "--pose",
                "1,0,1,0,0,0",
                "--method",
                "analytic",
            ],
            "--base",
        ),
    ];
    for (args, needle) in cases {
        let out = unbolt(args);
        assert!(!out.status.success(), "{args:?} succeeded");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
}

#[test]
fn ik_batch_reports_every_row_and_names_malformed_lines() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("poses.csv");
    let output = dir.path().join("solutions.csv");
    // Row 2 is reachable (FK of a configuration), row 3 is 4 m away.
    let fk = json(&unbolt(&[
        "fk",
        "--robot",
        "sau",
        "--q",
        "0.4,-1.2,1.1,-1.5,-1.4,0.3",
    ]));
    let p: Vec<f64> = serde_json::from_value(fk["position_m"].clone()).unwrap();
    let r: Vec<f64> = serde_json::from_value(fk["rpy_rad"].clone()).unwrap();
    let text = format!(
        "x,y,z,roll,pitch,yaw\n{},{},{},{},{},{}\n4,0,1,0,0,0\n",
        p[0], p[1], p[2], r[0], r[1], r[2]
    );
    std::fs::write(&input, text).unwrap();
    let args = [
        "ik",
        "--robot",
        "sau",
        "--input",
        input.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
    ];
    let out = unbolt(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut reader = csv::Reader::from_path(&output).unwrap();
    let header = reader.headers().unwrap().clone();
    let status = header.iter().position(|h| h == "status").unwrap();
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 2);
    assert_eq!(&rows[0][status], "ok");
    assert_eq!(&rows[1][status], "unreachable");
    assert_eq!(&rows[1][0], "3", "line number of the unreachable pose");

    // A malformed row is an error naming file and line; the previous output is untouched.
    let before = std::fs::read(&output).unwrap();
    std::fs::write(
        &input,
        "x,y,z,roll,pitch,yaw\n0.5,0,1,0,0,0\n0.5,zero,1,0,0,0\n",
    )
    .unwrap();
    let out = unbolt(&args);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("poses.csv:3") && stderr.contains("column y"),
        "{stderr}"
    );
    assert_eq!(std::fs::read(&output).unwrap(), before);

    std::fs::write(&input, "x,y,z,roll,pitch\n0.5,0,1,0,0\n").unwrap();
    let stderr = String::from_utf8_lossy(&unbolt(&args).stderr).into_owned();
    assert!(stderr.contains("lacks column \"yaw\""), "{stderr}");
}
