//! `unbolt relabel`: backward correction of `line` episodes into a pool — labels checked
//! against the simulator's truth of each frame and trace, idempotent and incremental.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::Path;

use unbolt_datasets::{ForceSample, SampleSet, VisionSample};
use unbolt_runtime::episode::read_episode;

use crate::common::{kill_when, ok, path, unbolt};
use crate::line::perception_models;

/// Runs `episodes` line episodes with a lenient sleeve (so that smoke-trained networks still
/// get heads captured, some through force) into `out`.
pub(crate) fn line_run(dir: &Path, out: &Path, seed: u64, episodes: usize) {
    let config = dir.join(format!("line-{seed}.toml"));
    std::fs::write(
        &config,
        "[cell]\ncapture_lateral_m = 0.006\ncapture_tilt_rad = 0.12\n",
    )
    .unwrap();
    ok(&unbolt(&[
        "run",
        "--scenario",
        "line",
        "--config",
        path(&config),
        "--models",
        path(perception_models()),
        "--episodes",
        &episodes.to_string(),
        "--seed",
        &seed.to_string(),
        "--out",
        path(out),
    ]));
}

fn relabel(logs: &Path, pool: &Path) -> String {
    ok(&unbolt(&[
        "relabel",
        "--logs",
        path(logs),
        "--pool",
        path(pool),
        "--confirmed-rate",
        "1",
    ]))
}

/// Every row of a pool by sample id: its labels as JSON (the images are checked by id).
pub(crate) fn rows(pool: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    if let Ok(set) = SampleSet::<VisionSample>::open(pool) {
        for s in set.iter() {
            out.insert(
                s.sample_id.clone(),
                format!("{:?}{:?}", s.labels, s.image.pixels.len()),
            );
        }
    }
    if let Ok(set) = SampleSet::<ForceSample>::open(pool) {
        for s in set.iter() {
            out.insert(s.sample_id.clone(), format!("{:?}{:?}", s.labels, s.wrench));
        }
    }
    out
}

#[test]
fn relabelled_labels_are_the_simulators_truth_and_relabelling_is_idempotent_and_incremental() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("runs/a"), dir.path().join("runs/b"));
    line_run(dir.path(), &a, 21, 5);
    line_run(dir.path(), &b, 22, 5);

    // A, then B, then both again: the second pass adds nothing.
    let pool = dir.path().join("pool");
    let first = relabel(&a, &pool);
    assert!(first.contains("5 logs: 5 relabelled"), "{first}");
    relabel(&b, &pool);
    let again = relabel(&dir.path().join("runs"), &pool);
    assert!(again.contains("10 logs: 0 relabelled"), "{again}");
    assert!(again.contains("10 already in the pool"), "{again}");
    let incremental = rows(&pool);
    assert!(!incremental.is_empty(), "no rows: {first}");

    // Both at once give the same rows.
    let together = dir.path().join("pool-together");
    relabel(&dir.path().join("runs"), &together);
    assert_eq!(rows(&together), incremental);
    unbolt_datasets::verify_dataset(&pool).unwrap();

    // Every vision row's verified components are the truth the simulator rendered the frame
    // from, and every force row's the misalignment it simulated the trace from.
    let vision = SampleSet::<VisionSample>::open(&pool).ok();
    let force = SampleSet::<ForceSample>::open(&pool).ok();
    let mut truths = BTreeMap::new();
    for run in [&a, &b] {
        for i in 0..5 {
            let log = run.join(format!("episode-{i:04}.mcap"));
            let sha = unbolt_store::sha256_hex(&std::fs::read(&log).unwrap());
            let record = read_episode(&log).unwrap();
            for t in record.topic("/sim/truth") {
                let kind = if t.data["of"] == "/camera/color" {
                    "vision"
                } else {
                    "force"
                };
                let id = format!(
                    "{kind}-relabel-{}-{:07}",
                    &sha[..16],
                    t.data["sequence"].as_u64().unwrap()
                );
                truths.insert(id, t.data.clone());
            }
        }
    }
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
    let mut checked = 0;
    for s in vision.iter().flat_map(|v| v.iter()) {
        let truth = &truths[&s.sample_id]["labels"]["pose"];
        let p = &s.labels.pose;
        for (ours, key) in [
            (p.x_m, "x_m"),
            (p.y_m, "y_m"),
            (p.z_m, "z_m"),
            (p.tilt_x_rad, "tilt_x_rad"),
            (p.tilt_y_rad, "tilt_y_rad"),
        ] {
            assert!(
                close(ours, truth[key].as_f64().unwrap()),
                "{}: {key} {ours} vs {}",
                s.sample_id,
                truth[key]
            );
        }
        assert_eq!(
            s.labels.aligned,
            truths[&s.sample_id]["labels"]["aligned"].as_bool().unwrap(),
            "{}",
            s.sample_id
        );
        checked += 1;
    }
    for s in force.iter().flat_map(|f| f.iter()) {
        let truth = &truths[&s.sample_id]["labels"]["misalignment"];
        let clipped = &truths[&s.sample_id];
        let m = &s.labels.misalignment;
        // A trace explored from an offset beyond its ±3 mm range was simulated at the edge;
        // the label is the true offset of the tool, which the clipped truth does not equal.
        if clipped.get("clipped") == Some(&serde_json::Value::Bool(true)) {
            continue;
        }
        assert!(
            close(m.dx_m, truth["dx_m"].as_f64().unwrap()),
            "{}",
            s.sample_id
        );
        assert!(close(m.tilt_y_rad, truth["tilt_y_rad"].as_f64().unwrap()));
        checked += 1;
    }
    assert!(checked > 0);
}

#[test]
fn a_corrupt_log_is_named_and_the_pool_is_left_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    line_run(dir.path(), &run, 31, 2);
    let pool = dir.path().join("pool");
    relabel(&run, &pool);
    let before: Vec<(String, Vec<u8>)> = ["manifest.json", "pool.json"]
        .iter()
        .filter(|n| pool.join(n).exists())
        .map(|n| (n.to_string(), std::fs::read(pool.join(n)).unwrap()))
        .collect();
    // A truncated copy of an episode.
    let log = std::fs::read(run.join("episode-0000.mcap")).unwrap();
    let bad = dir.path().join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("episode-0009.mcap"), &log[..log.len() / 2]).unwrap();
    let out = unbolt(&["relabel", "--logs", path(&bad), "--pool", path(&pool)]);
    assert!(!out.status.success());
    let err = crate::common::text(&out.stderr);
    assert!(err.contains("episode-0009.mcap"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for (name, bytes) in before {
        assert_eq!(
            std::fs::read(pool.join(&name)).unwrap(),
            bytes,
            "{name} changed"
        );
    }
}

#[test]
fn bench_relabel_reports_the_rows_relabel_writes_and_pairs_python_figures_on_the_same_files() {
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("runs/a");
    line_run(dir.path(), &logs, 41, 3);
    let reports = dir.path().join("reports");
    let work = dir.path().join("work");
    let bench = |python: Option<&Path>| {
        let mut args = vec![
            "bench",
            "relabel",
            "--logs",
            path(&logs),
            "--repeats",
            "2",
            "--confirmed-rate",
            "1",
            "--out",
            path(&reports),
            "--work",
            path(&work),
        ];
        if let Some(p) = python {
            args.extend(["--python", path(p)]);
        }
        unbolt(&args)
    };
    let printed = ok(&bench(None));
    assert!(printed.contains("relabel-throughput.json"), "{printed}");
    let read = || -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(reports.join("relabel-throughput.json")).unwrap())
            .unwrap()
    };
    let report = read();
    assert!(report["producer"]["version"].is_string(), "{report}");
    assert!(report["python"].is_null() && report["comparison"].is_null());
    let ours = &report["ours"];
    assert_eq!(ours["implementation"], "unbolt");
    assert!(ours["versions"]["profile"].is_string(), "{ours}");
    // Every log with its size on disk and hash.
    let mut on_disk = 0;
    let listed = ours["logs"].as_array().unwrap();
    assert_eq!(listed.len(), 3);
    for l in listed {
        let file = logs.join(l["path"].as_str().unwrap());
        let bytes = std::fs::read(&file).unwrap();
        assert_eq!(l["bytes"], bytes.len() as u64, "{l}");
        assert_eq!(l["sha256"], unbolt_store::sha256_hex(&bytes), "{l}");
        on_disk += bytes.len() as u64;
    }
    assert_eq!(ours["input_bytes"], on_disk);
    assert_eq!(ours["episodes"], 3);
    let samples = ours["samples_s"].as_array().unwrap();
    assert_eq!(samples.len(), 2);
    let median = ours["median_s"].as_f64().unwrap();
    let mb_per_s = ours["mb_per_s"].as_f64().unwrap();
    assert!((mb_per_s - on_disk as f64 / 1e6 / median).abs() < 1e-9 * mb_per_s.max(1.0));
    // No pool is left behind.
    assert_eq!(std::fs::read_dir(&work).unwrap().count(), 0);

    // The rows are those `unbolt relabel` writes into a pool of the same logs.
    let pool = dir.path().join("pool");
    let summary = dir.path().join("summary.json");
    ok(&unbolt(&[
        "relabel",
        "--logs",
        path(&logs),
        "--pool",
        path(&pool),
        "--confirmed-rate",
        "1",
        "--summary",
        path(&summary),
    ]));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
    let written = rows(&pool).len() as u64;
    assert!(written > 0, "no rows: {summary}");
    assert_eq!(ours["rows"], written);
    assert_eq!(ours["vision_rows"], summary["vision_rows"]);
    assert_eq!(ours["force_rows"], summary["force_rows"]);
    assert_eq!(ours["counts"], summary["rows"]);
    assert!((ours["rows_per_s"].as_f64().unwrap() - written as f64 / median).abs() < 1e-6);

    // Python's figures on the same files: the speed-up is its median over ours.
    let mut python = ours.clone();
    python["implementation"] = "python".into();
    python["median_s"] = (median * 3.0).into();
    python["counts"]["cross_modal"] = 10_000.into();
    let python_json = dir.path().join("python.json");
    std::fs::write(&python_json, serde_json::to_vec(&python).unwrap()).unwrap();
    ok(&bench(Some(&python_json)));
    let report = read();
    let c = &report["comparison"];
    let speedup = median * 3.0 / report["ours"]["median_s"].as_f64().unwrap();
    assert!(
        (c["speedup"].as_f64().unwrap() - speedup).abs() < 1e-9,
        "{c}"
    );
    assert_eq!(c["goal"], 5.0);
    assert_eq!(c["met"], speedup >= 5.0);
    assert_eq!(c["same_rows"], false);
    assert!(
        c["row_differences"][0]
            .as_str()
            .unwrap()
            .starts_with("cross_modal:"),
        "{c}"
    );
    assert_eq!(report["python"]["implementation"], "python");

    // Other files (one hash changed) are refused, naming the Python JSON.
    python["logs"][0]["sha256"] = "0".repeat(64).into();
    std::fs::write(&python_json, serde_json::to_vec(&python).unwrap()).unwrap();
    let out = bench(Some(&python_json));
    assert!(!out.status.success());
    let err = crate::common::text(&out.stderr);
    assert!(
        err.contains("python.json") && err.contains("other logs"),
        "{err}"
    );
}

#[test]
fn a_relabel_killed_at_any_point_is_completed_by_the_next_run() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("runs/a");
    line_run(dir.path(), &run, 41, 6);
    let whole = dir.path().join("pool-whole");
    relabel(&run, &whole);
    let want = rows(&whole);
    assert!(!want.is_empty());

    // Killed (SIGKILL) once each point is reached: the pool directory made, the provenance
    // file written (the dataset not yet committed), the manifest committed (`pool.json` maybe
    // not yet written). Each kill leaves a pool that opens, or no committed rows at all.
    let pool = dir.path().join("pool-killed");
    let provenance =
        |p: &Path| std::fs::read_dir(p.join("provenance")).is_ok_and(|mut d| d.next().is_some());
    type Reached<'a> = Box<dyn Fn() -> bool + 'a>;
    let points: [(&str, Reached<'_>); 3] = [
        ("pool created", Box::new(|| pool.exists())),
        ("provenance written", Box::new(|| provenance(&pool))),
        (
            "manifest committed",
            Box::new(|| pool.join("manifest.json").exists()),
        ),
    ];
    for (what, reached) in &points {
        let args = ["relabel", "--logs", path(&run), "--pool", path(&pool)];
        let finished = kill_when(
            &[&args[..], &["--confirmed-rate", "1"]].concat(),
            reached.as_ref(),
        );
        eprintln!(
            "killed at: {what}{}",
            if finished { " (had finished)" } else { "" }
        );
        if pool.join("manifest.json").exists() {
            unbolt_datasets::verify_dataset(&pool).unwrap();
        }
    }
    let out = relabel(&run, &pool);
    assert!(out.contains("6 logs:"), "{out}");
    assert_eq!(rows(&pool), want);
    unbolt_datasets::verify_dataset(&pool).unwrap();
    // And once more: nothing to add.
    let again = relabel(&run, &pool);
    assert!(again.contains("0 relabelled"), "{again}");
    assert_eq!(rows(&pool), want);
}
