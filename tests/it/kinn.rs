//! End-to-end tests of `unbolt train kinn`, `unbolt kinn solve` and `unbolt bench kinn` at
//! smoke size.
// The helpers outside `#[test]` functions read what the binary wrote: a panic is the failure.
#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

use crate::common::{ok, path, text, unbolt};

/// A pose CSV (`x,y,z,roll,pitch,yaw`) of poses.
fn pose_csv(poses: &[unbolt_kinematics::Pose]) -> String {
    let mut csv = String::from("x,y,z,roll,pitch,yaw\n");
    for pose in poses {
        let v = unbolt_kinematics::xyz_rpy(pose);
        csv.push_str(&format!(
            "{},{},{},{},{},{}\n",
            v[0], v[1], v[2], v[3], v[4], v[5]
        ));
    }
    csv
}

/// The rows of an output CSV, each as column name → value.
fn read_rows(path: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let mut reader = csv::Reader::from_path(path).expect("the output CSV opens");
    let header: Vec<String> = reader
        .headers()
        .expect("the output CSV has a header")
        .iter()
        .map(String::from)
        .collect();
    reader
        .records()
        .map(|r| {
            let r = r.expect("a CSV row reads");
            header
                .iter()
                .cloned()
                .zip(r.iter().map(String::from))
                .collect()
        })
        .collect()
}

#[test]
fn train_then_solve_with_and_without_refinement() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let models = tmp.path().join("models");
    let args = [
        "train",
        "kinn",
        "--config",
        "experiments/kinn/sau-wbc.smoke.toml",
        "--run-dir",
        path(&run),
        "--models",
        path(&models),
    ];
    let dir = ok(&unbolt(&args)).trim().to_string();
    let dir = Path::new(&dir);
    assert!(dir.join("model.safetensors").exists() && dir.join("card.json").exists());
    assert!(run.join("summary.json").exists() && run.join("metrics.csv").exists());
    // A finished run is not trained again: same model, no new version.
    let again = ok(&unbolt(&args));
    assert_eq!(again.trim(), dir.to_str().unwrap());
    assert_eq!(
        unbolt_store::ModelStore::new(&models)
            .versions("kinn-sau-wbc")
            .unwrap()
            .len(),
        1
    );

    // Targets the run never saw (the config's own sampler, another seed: each is reachable by
    // a configuration that passes the whole verification), plus a malformed row and a
    // non-finite one.
    let cfg = unbolt_kinn::KinnConfig::from_file(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/kinn/sau-wbc.smoke.toml"
    )))
    .unwrap();
    let targets = unbolt_kinn::sample_targets(&cfg.robot(), &cfg.targets, 3, 0x7E57).unwrap();
    let poses: Vec<_> = targets.iter().map(|t| t.pose).collect();
    let mut csv = pose_csv(&poses);
    csv.push_str("0.1,0.2,abc,0,0,0\n");
    csv.push_str("0.1,0.2,0.3,NaN,0,0\n");
    let input = tmp.path().join("poses.csv");
    std::fs::write(&input, csv).unwrap();
    for refine in ["0", "20"] {
        let output = tmp.path().join(format!("out{refine}.csv"));
        let out = unbolt(&[
            "kinn",
            "solve",
            "--model",
            path(&models.join("kinn-sau-wbc")),
            "--input",
            path(&input),
            "--output",
            path(&output),
            "--refine",
            refine,
            "--tol-mm",
            "1",
            "--tol-deg",
            "0.1",
        ]);
        let rows = read_rows(&output);
        let ok_rows = rows.iter().filter(|r| r["status"] == "ok").count();
        // Exit 0 when a row is ok, 2 when none is (as `unbolt ik`).
        assert_eq!(
            out.status.code(),
            Some(if ok_rows > 0 { 0 } else { 2 }),
            "{}",
            text(&out.stderr)
        );
        // Every input row comes back, in order, the bad ones marked, never dropped.
        assert_eq!(rows.len(), 5);
        assert_eq!(rows[3]["status"], "malformed");
        assert!(rows[3]["detail"].contains("column z"));
        assert_eq!(rows[4]["status"], "malformed");
        for row in &rows[..3] {
            let e: f64 = row["position_err_m"].parse().unwrap();
            assert!(e.is_finite());
            // A row that is not ok names its failing checks.
            assert_eq!(
                row["status"] == "ok",
                row["failed_checks"].is_empty(),
                "{row:?}"
            );
            if refine == "20" {
                // Twenty LM steps from the network's answer reach these targets.
                assert_eq!(row["status"], "ok", "{row:?}");
                assert!(e < 1e-3);
            }
        }
    }

    // A pose 3 m above the floor is out of reach: its row fails on the position, and with no
    // row ok the exit status is 2.
    let far = tmp.path().join("far.csv");
    std::fs::write(&far, "x,y,z,roll,pitch,yaw\n0.5,0,3,3.14159,0,0\n").unwrap();
    let out = unbolt(&[
        "kinn",
        "solve",
        "--model",
        path(&models.join("kinn-sau-wbc")),
        "--input",
        path(&far),
        "--output",
        path(&tmp.path().join("far-out.csv")),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("no row passed verification"));
    let rows = read_rows(&tmp.path().join("far-out.csv"));
    assert_eq!(rows[0]["status"], "failed_verification");
    assert!(
        rows[0]["failed_checks"].contains("position"),
        "{:?}",
        rows[0]
    );

    // A card whose head reads past the network's outputs is refused, naming the card.
    let card_path = dir.join("card.json");
    let mut card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&card_path).unwrap()).unwrap();
    card["body"]["output"]["entries"][0]["columns"] = serde_json::json!([0, 999]);
    std::fs::write(&card_path, serde_json::to_string(&card).unwrap()).unwrap();
    let out = unbolt(&[
        "kinn",
        "solve",
        "--model",
        path(dir),
        "--input",
        path(&input),
        "--output",
        path(&tmp.path().join("refused.csv")),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("card.json") && err.contains("columns"),
        "{err}"
    );
    assert!(!tmp.path().join("refused.csv").exists());
}

#[test]
fn every_ok_row_of_a_mau_model_passes_the_kinematics_verification() {
    let tmp = tempfile::tempdir().unwrap();
    let models = tmp.path().join("models");
    let dir = ok(&unbolt(&[
        "train",
        "kinn",
        "--config",
        "experiments/kinn/mau-wbc.smoke.toml",
        "--run-dir",
        path(&tmp.path().join("run")),
        "--models",
        path(&models),
    ]))
    .trim()
    .to_string();
    // The card carries the work cell; the check below uses only it and the kinematics crate.
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(Path::new(&dir).join("card.json")).unwrap())
            .unwrap();
    let cell: unbolt_kinematics::WorkCell =
        serde_json::from_value(card["body"]["work_cell"].clone()).unwrap();
    let scene: unbolt_cards::kinn::PackScene =
        serde_json::from_value(card["body"]["scene"].clone()).unwrap();
    let robot = scene.robot();
    assert!(cell.obstacle("pack").is_some() && cell.base_clearance_m > 0.0);

    let cfg = unbolt_kinn::KinnConfig::from_file(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/kinn/mau-wbc.smoke.toml"
    )))
    .unwrap();
    let targets = unbolt_kinn::sample_targets(&cfg.robot(), &cfg.targets, 200, 0x3A0).unwrap();
    let poses: Vec<_> = targets.iter().map(|t| t.pose).collect();
    let input = tmp.path().join("poses.csv");
    std::fs::write(&input, pose_csv(&poses)).unwrap();
    let names = robot.joint_names();
    for refine in ["0", "10"] {
        let output = tmp.path().join(format!("out{refine}.csv"));
        let out = unbolt(&[
            "kinn",
            "solve",
            "--model",
            path(Path::new(&dir)),
            "--input",
            path(&input),
            "--output",
            path(&output),
            "--refine",
            refine,
        ]);
        let rows = read_rows(&output);
        assert_eq!(rows.len(), poses.len());
        let mut ok_rows = 0;
        for (row, target) in rows.iter().zip(&poses) {
            if row["status"] != "ok" {
                assert!(!row["failed_checks"].is_empty(), "{row:?}");
                continue;
            }
            ok_rows += 1;
            let q: Vec<f64> = names.iter().map(|n| row[n].parse().unwrap()).collect();
            let v = unbolt_kinematics::verify(
                &robot,
                &q,
                target,
                &unbolt_kinematics::VerifyOptions::new(
                    unbolt_kinematics::Tolerance::COARSE,
                    cell.clone(),
                ),
            );
            assert!(v.passed(), "row {row:?}: {}", v.summary());
            assert!(!v.violations.iter().any(|x| x.check() == "footprint"));
        }
        assert_eq!(out.status.code(), Some(if ok_rows > 0 { 0 } else { 2 }));
        if refine == "10" {
            // The base fallback gives nearly every target a verified answer.
            assert!(ok_rows >= 190, "{ok_rows} of 200 ok");
        }
    }
}

#[test]
fn bad_config_names_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("bad.toml");
    std::fs::write(&cfg, "scenario = \"sau-wbc\"\n[train]\nepoch = 3\n").unwrap();
    let out = unbolt(&[
        "train",
        "kinn",
        "--config",
        path(&cfg),
        "--run-dir",
        path(&tmp.path().join("r")),
        "--models",
        path(&tmp.path().join("m")),
    ]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("epoch"), "{err}");
}

#[test]
fn fig8_smoke_writes_both_reports() {
    // The smoke configs copied into a temporary directory, which is also the working
    // directory, so that the run directories land there.
    let tmp = tempfile::tempdir().unwrap();
    let exp = tmp.path().join("exp");
    std::fs::create_dir_all(&exp).unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/kinn");
    for entry in std::fs::read_dir(&src).unwrap() {
        let p = entry.unwrap().path();
        if p.to_string_lossy().ends_with(".smoke.toml") {
            std::fs::copy(&p, exp.join(p.file_name().unwrap())).unwrap();
        }
    }
    let out = Command::new(env!("CARGO_BIN_EXE_unbolt"))
        .args([
            "bench",
            "kinn",
            "--config",
            "exp/fig8.smoke.toml",
            "--out",
            "reports",
        ])
        .current_dir(tmp.path())
        .output()
        .expect("run unbolt");
    ok(&out);
    let reports = tmp.path().join("reports");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(reports.join("fig8.json")).unwrap()).unwrap();
    let rows = json["rows"].as_array().unwrap();
    for scenario in ["sau-wbc", "mau-wbc", "mau-dc"] {
        for method in ["KINN", "RS", "RS + Jacobian", "ANN", "DDPG"]
            .into_iter()
            .chain((scenario != "mau-dc").then_some("KINN (paper formulation)"))
        {
            assert!(
                rows.iter()
                    .any(|r| r["scenario"] == scenario && r["method"] == method),
                "missing {method} on {scenario}"
            );
        }
    }
    check_seeded_rows(&json);
    // Each learned baseline was searched over the whole grid on every scenario, and the row's
    // model is the winner trained at the scenario's KINN budget.
    let tuning = json["tuning"].as_array().unwrap();
    let grid = json["config"]["tuning"]["learning_rates"]
        .as_array()
        .unwrap()
        .len()
        * json["config"]["tuning"]["batches"]
            .as_array()
            .unwrap()
            .len();
    for scenario in ["sau-wbc", "mau-wbc", "mau-dc"] {
        for method in ["ANN", "DDPG"] {
            let t = tuning
                .iter()
                .find(|t| t["scenario"] == scenario && t["method"] == method)
                .unwrap_or_else(|| panic!("no {method} search on {scenario}"));
            let trials = t["trials"].as_array().unwrap();
            assert_eq!(trials.len(), grid, "{t}");
            let pick = &trials[t["pick"].as_u64().unwrap() as usize];
            let best = |x: &serde_json::Value| x["validation"]["success_coarse"].as_f64();
            assert!(
                trials.iter().all(|x| best(x) <= best(pick)),
                "the pick is not the best trial: {t}"
            );
            assert!(t["updates"].as_u64().unwrap() > 0, "{t}");
        }
    }
    let md = std::fs::read_to_string(reports.join("fig8.md")).unwrap();
    assert!(md.contains("ANN search") && md.contains("DDPG search") && md.contains("95 % CI"));
    check_paper_cells(&md);
    // The report says plainly, from the measured rows, whether the network is faster.
    assert!(md.contains("## Is the network worth it?"), "{md}");
    let faster_somewhere = json["speed"].as_array().unwrap().iter().any(|c| {
        c["against"] == "constant" && c["kinn_faster_single"] == serde_json::Value::Bool(true)
    });
    let statement = if faster_somewhere {
        "**KINN + K LM is faster per query (batch 1) than a constant seed + LM at equal success on"
    } else {
        "**KINN + K LM is not faster per query than a constant seed + LM at equal success on any"
    };
    assert!(md.contains(statement), "{md}");
    // What the timing counts is said.
    assert!(md.contains("the nearest-neighbour lookup") && md.contains("warm-up"));
}

/// The rows that isolate the network: every start × K on the WBC scenarios (one row per start
/// on DC) with their fields, each measured by the same pipeline as KINN's own rows.
fn check_seeded_rows(json: &serde_json::Value) {
    let seeded = json["seeded"].as_array().unwrap();
    let repeats = json["config"]["timing"]["repeats"].as_u64().unwrap();
    let single = json["config"]["single_queries"].as_u64().unwrap();
    let find = |scenario: &str, seed: &str, k: Option<u64>| {
        seeded
            .iter()
            .find(|r| r["scenario"] == scenario && r["seed"] == seed && r["lm_steps"].as_u64() == k)
            .unwrap_or_else(|| panic!("no {seed} row with K = {k:?} on {scenario}"))
    };
    for scenario in ["sau-wbc", "mau-wbc", "mau-dc"] {
        let ks: Vec<Option<u64>> = if scenario == "mau-dc" {
            vec![None]
        } else {
            vec![Some(0), Some(1), Some(3), Some(10)]
        };
        for seed in ["constant", "nearest", "kinn"] {
            for &k in &ks {
                let r = find(scenario, seed, k);
                for key in ["success_coarse", "success_fine", "success_exact"] {
                    let v = r["accuracy"][key].as_f64().unwrap();
                    assert!((0.0..=1.0).contains(&v), "{key} {v}: {r}");
                }
                let t = &r["timing"];
                assert_eq!(
                    t["single"]["samples"].as_u64(),
                    Some(single * repeats),
                    "{r}"
                );
                assert_eq!(t["batched"]["samples"].as_u64(), Some(repeats), "{r}");
                for which in ["single", "batched"] {
                    let l = &t[which];
                    let [lo, p25, med, p75, hi] =
                        ["min_us", "p25_us", "median_us", "p75_us", "max_us"]
                            .map(|key| l[key].as_f64().unwrap());
                    assert!(
                        0.0 < lo && lo <= p25 && p25 <= med && med <= p75 && p75 <= hi,
                        "{l}"
                    );
                }
                // LM iterations are counted and never exceed the budget; without the fallback
                // no row reports fallback answers.
                let iterations = r["mean_lm_iterations"].as_f64().unwrap();
                let budget = k.unwrap_or(0) as f64;
                assert!(
                    (0.0..=budget).contains(&iterations),
                    "{iterations} > {budget}: {r}"
                );
                assert_eq!(r["fallback_answers"].as_u64(), Some(0), "{r}");
                let policy = r["fallback_policy"].as_str().unwrap();
                assert!(policy.contains("no fallback for any seeded row"), "{r}");
            }
        }
        // A fixed start is never within 1e-6 of a target: each of its queries takes at least
        // one LM step.
        if scenario != "mau-dc" {
            let c = find(scenario, "constant", Some(1));
            assert_eq!(c["mean_lm_iterations"].as_f64(), Some(1.0), "{c}");
        }
        // "KINN + 0 LM" is the raw KINN row run again through the seeded pipeline: the same
        // answers, so the same accuracy.
        let raw = json["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["scenario"] == scenario && r["method"] == "KINN")
            .unwrap();
        assert_eq!(
            find(scenario, "kinn", ks[0])["accuracy"],
            raw["accuracy"],
            "{scenario}"
        );
        // One comparison per start and tolerance.
        for against in ["constant", "nearest"] {
            let n = json["speed"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|c| c["scenario"] == scenario && c["against"] == against)
                .count();
            assert_eq!(n, 3, "{scenario} against {against}");
        }
    }
    // Even a smoke-trained network lands nearer the SAU's targets than the best fixed start:
    // raw position error, no LM step.
    let p50 = |seed| {
        find("sau-wbc", seed, Some(0))["accuracy"]["position_p50_m"]
            .as_f64()
            .unwrap()
    };
    assert!(
        p50("kinn") < p50("constant"),
        "KINN {} m vs constant {} m",
        p50("kinn"),
        p50("constant")
    );
}

/// The paper's Fig. 8 figures sit only in the cells the paper names (KINN on 9DoF-WBC and
/// 6DoF-WBC); every other row's paper column is "—", and the unscoped figures are quoted with
/// the paper's words.
fn check_paper_cells(md: &str) {
    let mut scenario = "";
    let mut placed = Vec::new();
    let mut in_main_table = false;
    let mut paper_col = 0;
    for line in md.lines() {
        if let Some(heading) = line.strip_prefix("## ") {
            scenario = heading;
        }
        if line.starts_with("| method |") {
            in_main_table = true;
            paper_col = line
                .split('|')
                .map(str::trim)
                .position(|c| c == "paper (%)")
                .expect("a paper column");
            continue;
        }
        if !line.starts_with('|') {
            in_main_table = false;
        }
        if !in_main_table || line.starts_with("|---") {
            continue;
        }
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        match cells[paper_col].parse::<f64>() {
            Ok(v) => placed.push((scenario.to_string(), cells[1].to_string(), v)),
            Err(_) => assert_eq!(cells[paper_col], "—", "{line}"),
        }
    }
    let kinn_9 = unbolt_eval::paper_value("fig8.kinn.9dof-wbc.success").unwrap();
    let kinn_6 = unbolt_eval::paper_value("fig8.kinn.6dof-wbc.success").unwrap();
    assert_eq!(
        placed,
        vec![
            ("6DoF-WBC (sau-wbc)".to_string(), "KINN".to_string(), kinn_6),
            ("9DoF-WBC (mau-wbc)".to_string(), "KINN".to_string(), kinn_9),
        ]
    );
    for key in ["fig8.rs.success", "fig8.ann.success", "fig8.ddpg.success"] {
        let p = unbolt_eval::paper(key).unwrap();
        assert!(md.contains(&format!("\"{}\"", p.wording.unwrap())), "{key}");
    }
}
