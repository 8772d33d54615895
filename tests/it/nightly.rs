//! `unbolt nightly`, `unbolt retrain` and `unbolt models`: the gated continual-learning loop on
//! smoke-sized models — each step recorded, a rerun that repeats nothing, a gate whose log
//! explains every decision, a kill at any point completed by the next run, rollback, the lock,
//! and exit status 2 for a bad config.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;
use unbolt_store::{FileLock, ModelStore};

use crate::common::{kill_when, ok, path, text, unbolt};
use crate::line::perception_models;

/// A copy of a directory tree (the shared smoke model store is never modified).
pub(crate) fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// A retraining config: one epoch, a small held-out line set generated into `dir`.
pub(crate) fn retrain_config(dir: &Path, network: &str) -> PathBuf {
    let gated = if network == "vision" {
        "\"position_rmse_mm\", \"orientation_rmse_deg\""
    } else {
        "\"position_rmse_mm\", \"orientation_rmse_deg\", \"clamped_error\""
    };
    let config = dir.join(format!("retrain-{network}.toml"));
    let held_out = dir.join(format!("held-out-{network}"));
    std::fs::write(
        &config,
        format!(
            "name = \"retrain-{network}-test\"\n\
             [train]\noptimiser = \"adamw\"\nepochs = 1\nbatch_size = 8\nlr = 0.0005\n\
             lr_min = 0.00001\nwarmup_epochs = 1\n\
             [replay]\nshare = 1.0\n\
             [gate]\nheld_out = \"{}\"\nprimary = \"position_rmse_mm\"\nmin_improvement = 0.0\n\
             gated = [{gated}]\ntolerance = 0.0\n\
             [gate.generate]\ndistribution = \"line\"\nkinds = \"{network}\"\nsamples = 24\n\
             seed = 77\nimage_px = 64\nforce_steps = 90\n",
            held_out.display()
        ),
    )
    .unwrap();
    config
}

/// A nightly config over a copy of the smoke models, in `dir`.
fn setup(dir: &Path) -> PathBuf {
    copy_tree(perception_models(), &dir.join("models"));
    let (vision, force) = (retrain_config(dir, "vision"), retrain_config(dir, "force"));
    let config = dir.join("nightly.toml");
    std::fs::write(
        &config,
        format!(
            "runs = \"{}\"\nmodels = \"{}\"\npool = \"{}\"\n\
             [episodes]\nepisodes = 6\nseed = 5\n\
             [episodes.cell]\ncapture_lateral_m = 0.012\ncapture_tilt_rad = 0.2\n\
             [relabel]\nconfirmed_rate = 1.0\n\
             [vision]\nconfig = \"{}\"\nmin_new_rows = 1\n\
             [force]\nconfig = \"{}\"\nmin_new_rows = 1\n",
            dir.join("runs").display(),
            dir.join("models").display(),
            dir.join("pool").display(),
            vision.display(),
            force.display()
        ),
    )
    .unwrap();
    config
}

fn nightly(config: &Path, night: &str) -> std::process::Output {
    unbolt(&["nightly", "--config", path(config), "--night", night])
}

/// Every version directory of the store's families holds a whole model.
fn assert_whole_versions(models: &Path) {
    let store = ModelStore::new(models);
    for family in ["vision", "force"] {
        for v in store.versions(family).unwrap() {
            let dir = store.version_dir(family, &v);
            assert!(
                dir.join("card.json").is_file() && dir.join("model.safetensors").is_file(),
                "{} is not a whole model version",
                dir.display()
            );
        }
    }
}

/// The gate's records: every decision follows from its checks, and a promotion never made a
/// gated metric worse than the model it replaced.
fn check_log(models: &Path, family: &str) -> Vec<Value> {
    let store = ModelStore::new(models);
    let log = store.promotion_log(family).unwrap();
    let decisions: Vec<Value> = log
        .iter()
        // The gate's decisions (a model promoted when first published has no checks).
        .filter(|r| r.decision == "promoted" || r.decision == "rejected")
        .filter(|r| r.metrics.get("checks").is_some())
        .map(|r| {
            let m = &r.metrics;
            let all_ok = m["checks"]
                .as_array()
                .unwrap()
                .iter()
                .all(|c| c["ok"] == true);
            assert_eq!(r.decision == "promoted", all_ok, "{family}: {m}");
            assert_eq!(m["candidate"], Value::from(r.version.clone()));
            for c in m["checks"].as_array().unwrap() {
                let (cand, cur) = (c["candidate"].as_f64(), c["current"].as_f64());
                if r.decision == "promoted" && c["role"] == "gated" {
                    assert!(cand.unwrap() <= cur.unwrap() + 1e-9, "{family}: {c}");
                }
            }
            m.clone()
        })
        .collect();
    decisions
}

#[test]
fn a_night_relabels_retrains_and_gates_and_a_rerun_repeats_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let config = setup(tmp.path());
    let models = tmp.path().join("models");
    let store = ModelStore::new(&models);
    let before: Vec<_> = ["vision", "force"]
        .map(|f| store.current(f).unwrap().unwrap())
        .to_vec();

    let summary: Value = serde_json::from_str(&ok(&nightly(&config, "n1"))).unwrap();
    assert_eq!(summary["status"], "ok", "{summary}");
    let steps = &summary["steps"];
    assert_eq!(steps["episodes"]["episodes"], 6, "{summary}");
    let relabelled = steps["relabel"]["vision_rows"].as_u64().unwrap()
        + steps["relabel"]["force_rows"].as_u64().unwrap();
    assert!(relabelled > 0, "no rows relabelled: {summary}");
    let night = tmp.path().join("runs/n1");
    for step in ["episodes", "relabel", "retrain-vision", "retrain-force"] {
        assert!(night.join(format!("steps/{step}.json")).is_file(), "{step}");
    }
    assert!(night.join("summary.json").is_file());

    // Each network that was retrained got exactly one decision, consistent with its checks.
    for (i, family) in ["vision", "force"].iter().enumerate() {
        let record = &steps[format!("retrain-{family}")];
        let decisions = check_log(&models, family);
        if record["retrained"] == true {
            assert_eq!(decisions.len(), 1, "{family}: {decisions:?}");
            let d = &record["decision"];
            assert_eq!(d["current"], Value::from(before[i].clone()));
            let now = store.current(family).unwrap().unwrap();
            if d["promoted"] == true {
                assert_eq!(Value::from(now), d["candidate"]);
            } else {
                assert_eq!(now, before[i]);
            }
        } else {
            assert!(decisions.is_empty());
        }
    }
    let versions: Vec<_> = ["vision", "force"]
        .map(|f| store.versions(f).unwrap())
        .to_vec();
    assert_whole_versions(&models);

    // The same night again: every step is skipped; no version, no decision added.
    let again: Value = serde_json::from_str(&ok(&nightly(&config, "n1"))).unwrap();
    assert_eq!(again["resumed"].as_array().unwrap().len(), 4, "{again}");
    assert_eq!(again["steps"], summary["steps"]);
    for (i, family) in ["vision", "force"].iter().enumerate() {
        assert_eq!(store.versions(family).unwrap(), versions[i]);
        assert!(check_log(&models, family).len() <= 1);
    }

    // A night started by another build is not completed by this one.
    let producer_path = night.join("producer.json");
    let producer = std::fs::read_to_string(&producer_path).unwrap();
    let mut other: Value = serde_json::from_str(&producer).unwrap();
    other["commit"] = Value::from("0000000000000000000000000000000000000000");
    std::fs::write(&producer_path, other.to_string()).unwrap();
    let out = nightly(&config, "n1");
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("not by this build"),
        "{}",
        text(&out.stderr)
    );
    std::fs::write(&producer_path, producer).unwrap();

    // `unbolt models`: the log is JSON lines; a rollback undoes the latest promotion.
    let log = ok(&unbolt(&[
        "models",
        "log",
        "vision",
        "--models",
        path(&models),
    ]));
    assert_eq!(
        log.lines().count(),
        store.promotion_log("vision").unwrap().len()
    );
    let promoted = summary["promoted"].as_array().unwrap();
    if let Some(family) = promoted.first().and_then(Value::as_str) {
        let i = usize::from(family == "force");
        let out = ok(&unbolt(&[
            "models",
            "rollback",
            family,
            "--models",
            path(&models),
        ]));
        assert!(out.contains(&before[i]), "{out}");
        assert_eq!(store.current(family).unwrap().unwrap(), before[i]);
    }
    let out = unbolt(&[
        "models",
        "rollback",
        "vision",
        "--models",
        path(&tmp.path().join("none")),
    ]);
    assert!(!out.status.success());
}

#[test]
fn a_night_killed_at_any_point_is_completed_by_the_next_run() {
    let tmp = tempfile::tempdir().unwrap();
    let config = setup(tmp.path());
    let models = tmp.path().join("models");
    let night = tmp.path().join("runs/k");
    // Killed (SIGKILL) once each point is reached: an episode log written, the episodes step
    // finished (relabelling under way), the vision retraining started, its candidate published
    // (the gate maybe not yet run). Each point is waited for afresh after the previous kill.
    type Reached<'a> = Box<dyn Fn() -> bool + 'a>;
    let points: [(&str, Reached<'_>); 4] = [
        (
            "an episode logged",
            Box::new(|| {
                std::fs::read_dir(night.join("episodes")).is_ok_and(|d| {
                    d.flatten()
                        .any(|e| e.path().extension().is_some_and(|x| x == "mcap"))
                })
            }),
        ),
        (
            "episodes finished",
            Box::new(|| night.join("steps/episodes.json").exists()),
        ),
        (
            "retraining started",
            Box::new(|| night.join("retrain-vision/config.toml").exists()),
        ),
        (
            "candidate published",
            Box::new(|| models.join("vision/v2").exists()),
        ),
    ];
    for (what, reached) in &points {
        let args = ["nightly", "--config", path(&config), "--night", "k"];
        let finished = kill_when(&args, reached.as_ref());
        eprintln!(
            "killed at: {what}{}",
            if finished { " (had finished)" } else { "" }
        );
        assert_whole_versions(&models);
    }
    let summary: Value = serde_json::from_str(&ok(&nightly(&config, "k"))).unwrap();
    assert_eq!(summary["status"], "ok", "{summary}");
    for family in ["vision", "force"] {
        // At most one candidate decided per network, however often the night was killed.
        assert!(check_log(&models, family).len() <= 1, "{family}");
        let retrained = summary["steps"][format!("retrain-{family}")]["retrained"] == true;
        let candidates = ModelStore::new(&models).versions(family).unwrap().len();
        assert!(
            candidates <= 1 + usize::from(retrained),
            "{family}: {candidates}"
        );
    }
    assert_whole_versions(&models);

    // The same night uninterrupted, in a fresh copy, ends the same.
    let fresh = tempfile::tempdir().unwrap();
    let whole: Value = serde_json::from_str(&ok(&nightly(&setup(fresh.path()), "k"))).unwrap();
    let (a, b) = (&summary["steps"], &whole["steps"]);
    assert_eq!(a["episodes"], b["episodes"]);
    assert_eq!(a["relabel"]["rows"], b["relabel"]["rows"]);
    for step in ["retrain-vision", "retrain-force"] {
        for key in [
            "promoted",
            "candidate_metrics",
            "current_metrics",
            "candidate",
        ] {
            assert_eq!(
                a[step]["decision"][key], b[step]["decision"][key],
                "{step} {key}"
            );
        }
    }
}

#[test]
fn bad_configs_exit_2_a_held_lock_and_a_failing_step_exit_1() {
    let tmp = tempfile::tempdir().unwrap();
    let config = setup(tmp.path());

    // A typo: exit 2, naming the file and the key.
    let typo = tmp.path().join("typo.toml");
    std::fs::write(
        &typo,
        std::fs::read_to_string(&config)
            .unwrap()
            .replace("min_new_rows = 1", "min_new_row = 1"),
    )
    .unwrap();
    let out = nightly(&typo, "t");
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(
        err.contains("typo.toml") && err.contains("min_new_row"),
        "{err}"
    );
    // A pinned version: the night runs and retrains a family's current one, so exit 2.
    let pinned = tmp.path().join("pinned.toml");
    std::fs::write(
        &pinned,
        std::fs::read_to_string(&config).unwrap().replace(
            "episodes = 6\n",
            "episodes = 6\nvision_family = \"vision/v1\"\n",
        ),
    )
    .unwrap();
    let out = nightly(&pinned, "t");
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(
        err.contains("pinned.toml") && err.contains("vision/v1"),
        "{err}"
    );
    // A retraining config naming a metric the network does not have: exit 2.
    let retrain = tmp.path().join("retrain-vision.toml");
    let original = std::fs::read_to_string(&retrain).unwrap();
    std::fs::write(
        &retrain,
        original.replace("orientation_rmse_deg", "clamped_error"),
    )
    .unwrap();
    let out = nightly(&config, "t");
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("clamped_error"));
    std::fs::write(&retrain, original).unwrap();

    // Another job holds the lock: exit 1, nothing run.
    std::fs::create_dir_all(tmp.path().join("runs")).unwrap();
    let lock = FileLock::try_acquire(tmp.path().join("runs/.lock"), "test").unwrap();
    let out = nightly(&config, "t");
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("lock"), "{}", text(&out.stderr));
    assert!(!tmp.path().join("runs/t").exists());
    drop(lock);

    // No force model in the store: the episodes step fails, named, exit 1.
    std::fs::remove_dir_all(tmp.path().join("models/force")).unwrap();
    let out = nightly(&config, "t");
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("`episodes` failed"),
        "{}",
        text(&out.stderr)
    );
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("runs/t/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["failed"][0], "episodes");
}

#[test]
fn retrain_refuses_a_held_out_set_it_trains_on() {
    let tmp = tempfile::tempdir().unwrap();
    copy_tree(perception_models(), &tmp.path().join("models"));
    let config = retrain_config(tmp.path(), "force");
    // The pool is the held-out set itself.
    let held_out = tmp.path().join("held-out-force");
    let spec = unbolt_datasets::GenSpec {
        distribution: unbolt_datasets::Distribution::Line,
        kinds: unbolt_datasets::GenKinds::Force,
        samples: 24,
        seed: 77,
        force_steps: 90,
        ..unbolt_datasets::GenSpec::default()
    };
    unbolt_sim::write_dataset(&held_out, &spec, &|_| {}).unwrap();
    let out = unbolt(&[
        "retrain",
        "force",
        "--from",
        path(&tmp.path().join("models/force")),
        "--pool",
        path(&held_out),
        "--config",
        path(&config),
    ]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(
        err.contains("held-out") && err.contains("trained on"),
        "{err}"
    );
    // A model directory that is none.
    let out = unbolt(&[
        "retrain",
        "force",
        "--from",
        path(tmp.path()),
        "--pool",
        path(&held_out),
        "--config",
        path(&config),
    ]);
    assert!(
        text(&out.stderr).contains("neither a model version"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn the_shipped_smoke_configs_run_a_night_and_two_continual_iterations() {
    // The shipped configs, copied into a working directory of their own (their relative paths
    // resolve there).
    let tmp = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for file in [
        "experiments/predicates/vision.smoke.toml",
        "experiments/predicates/force.smoke.toml",
        "experiments/retrain/vision.smoke.toml",
        "experiments/retrain/force.smoke.toml",
        "experiments/nightly.smoke.toml",
        "experiments/continual.smoke.toml",
    ] {
        let to = tmp.path().join(file);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(root.join(file), to).unwrap();
    }
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_unbolt"))
            .args(args)
            .current_dir(tmp.path())
            .output()
            .unwrap();
        ok(&out)
    };
    run(&[
        "train",
        "vision",
        "--config",
        "experiments/predicates/vision.smoke.toml",
    ]);
    run(&[
        "train",
        "force",
        "--config",
        "experiments/predicates/force.smoke.toml",
    ]);
    let summary: Value = serde_json::from_str(&run(&[
        "nightly",
        "--config",
        "experiments/nightly.smoke.toml",
        "--night",
        "smoke",
    ]))
    .unwrap();
    assert_eq!(summary["status"], "ok", "{summary}");
    assert_eq!(summary["steps"]["episodes"]["episodes"], 6);

    let store = ModelStore::new(tmp.path().join("target/smoke/predicates/models"));
    let start = store.versions("vision").unwrap();
    run(&[
        "eval",
        "continual",
        "--config",
        "experiments/continual.smoke.toml",
        "--iterations",
        "2",
        "--start-from",
        "target/smoke/predicates/models",
        "--out",
        "reports",
    ]);
    let json: Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("reports/table3.json")).unwrap(),
    )
    .unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row["iteration"], k);
        assert_eq!(row["tasks"], 6);
    }
    // The last iteration is not retrained; the starting store was copied, not changed.
    assert!(
        !tmp.path()
            .join("target/smoke/continual/iter-1/steps/retrain-vision.json")
            .exists()
    );
    let md = std::fs::read_to_string(tmp.path().join("reports/table3.md")).unwrap();
    assert!(md.contains("| 0 | 131 | 81.68 % | 3.389 | 6 |"), "{md}");
    assert_eq!(store.versions("vision").unwrap(), start);
}

#[test]
fn every_shipped_retraining_config_loads_and_gates_on_metrics_its_network_has() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/retrain");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let file = entry.unwrap().path();
        let name = file.file_name().unwrap().to_string_lossy().into_owned();
        let cfg =
            <unbolt_predicates::RetrainConfig as unbolt_predicates::ExperimentConfig>::load(&file)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
        let checked = if name.starts_with("vision") {
            cfg.check_metrics::<unbolt_predicates::Vision>()
        } else {
            assert!(
                name.starts_with("force"),
                "{name}: neither vision nor force"
            );
            cfg.check_metrics::<unbolt_predicates::Force>()
        };
        checked.unwrap_or_else(|e| panic!("{name}: {e}"));
        seen += 1;
    }
    assert!(seen >= 6, "{seen} configs in {}", dir.display());
}
