//! The pool as a Delta Lake table: concurrent `unbolt relabel --pool-kind delta` processes and
//! a replay leave exactly the union of their episodes; a retrain pinned to an older table
//! version reproduces that version's dataset reference; `unbolt nightly` with
//! `[pool] kind = "delta"`.

#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde_json::Value;
use unbolt_datasets::{ForceSample, VisionSample};
use unbolt_lake::PoolTable;

use crate::common::{ok, path, text, unbolt};
use crate::nightly::{copy_tree, retrain_config};
use crate::relabel::{line_run, rows};

/// Starts `unbolt relabel` of `logs` into the Delta table `table`, its summary to `summary`.
fn spawn_relabel(logs: &Path, table: &Path, summary: &Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_unbolt"))
        .args([
            "relabel",
            "--logs",
            path(logs),
            "--pool",
            path(table),
            "--pool-kind",
            "delta",
            "--confirmed-rate",
            "1",
            "--summary",
            path(summary),
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn summary(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// The SHA-256 of every log under `dir`.
fn log_shas(dir: &Path) -> BTreeSet<String> {
    unbolt_relabel::log_files(dir)
        .unwrap()
        .iter()
        .map(|p| unbolt_store::sha256_hex(&std::fs::read(p).unwrap()))
        .collect()
}

/// Every row of the table at `version` by sample id, in the form of [`rows`].
fn table_rows(table: &PoolTable, version: Option<u64>) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for s in table.read::<VisionSample>(version).unwrap().samples {
        out.insert(
            s.sample_id.clone(),
            format!("{:?}{:?}", s.labels, s.image.pixels.len()),
        );
    }
    for s in table.read::<ForceSample>(version).unwrap().samples {
        out.insert(s.sample_id.clone(), format!("{:?}{:?}", s.labels, s.wrench));
    }
    out
}

/// Every sample of a generated dataset, its vision and force samples dealt into `episodes`
/// episodes.
fn generated_episodes(dir: &Path, episodes: usize) -> Vec<unbolt_lake::EpisodeRows> {
    let spec = unbolt_datasets::GenSpec {
        distribution: unbolt_datasets::Distribution::Line,
        kinds: unbolt_datasets::GenKinds::Both,
        samples: 12,
        seed: 5,
        image_px: 32,
        force_steps: 60,
        ..unbolt_datasets::GenSpec::default()
    };
    unbolt_sim::write_dataset(dir, &spec, &|_| {}).unwrap();
    let vision = unbolt_datasets::SampleSet::<VisionSample>::open(dir).unwrap();
    let force = unbolt_datasets::SampleSet::<ForceSample>::open(dir).unwrap();
    let provenance = |i: usize| unbolt_lake::SampleProvenance {
        rule: "confirmed".into(),
        sequence: i as u32,
        log_time_ns: 1_000 * i as u64,
        model_family: "vision".into(),
        model_version: "v1".into(),
        model_sha256: "ab".repeat(32),
        original: "{}".into(),
        verified: "pose".into(),
    };
    (0..episodes)
        .map(|e| unbolt_lake::EpisodeRows {
            sha256: format!("{e:064x}"),
            run: "line-1".into(),
            file: format!("episode-{e:04}.mcap"),
            rows: BTreeMap::from([("confirmed".to_string(), 1)]),
            vision: vision
                .iter()
                .enumerate()
                .filter(|(i, _)| i % episodes == e)
                .map(|(i, s)| (s.clone(), provenance(i)))
                .collect(),
            force: force
                .iter()
                .enumerate()
                .filter(|(i, _)| i % episodes == e)
                .map(|(i, s)| (s.clone(), provenance(i)))
                .collect(),
        })
        .collect()
}

#[test]
fn samples_round_trip_through_the_table_and_writers_racing_on_it_add_each_episode_once() {
    let dir = tempfile::tempdir().unwrap();
    let episodes = generated_episodes(&dir.path().join("data"), 4);
    let location = dir.path().join("table");
    let location = path(&location);
    // Four writers at once: two with episodes 0-2, two with 1-3.
    let outcomes: Vec<unbolt_lake::AppendOutcome> = std::thread::scope(|scope| {
        let handles: Vec<_> = [0..3, 1..4, 0..3, 1..4]
            .into_iter()
            .map(|range| {
                let mine = episodes[range].to_vec();
                scope.spawn(move || {
                    PoolTable::open_or_create(location)
                        .unwrap()
                        .append(mine)
                        .unwrap()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let committed: Vec<&String> = outcomes.iter().flat_map(|o| &o.committed).collect();
    assert_eq!(committed.len(), 4, "{outcomes:?}");
    let table = PoolTable::open(location).unwrap();
    let mut vision: Vec<VisionSample> = episodes
        .iter()
        .flat_map(|e| e.vision.iter().map(|(s, _)| s.clone()))
        .collect();
    let mut force: Vec<ForceSample> = episodes
        .iter()
        .flat_map(|e| e.force.iter().map(|(s, _)| s.clone()))
        .collect();
    vision.sort_by(|a, b| a.sample_id.cmp(&b.sample_id));
    force.sort_by(|a, b| a.sample_id.cmp(&b.sample_id));
    assert!(!vision.is_empty() && !force.is_empty());
    // Every sample reads back equal (images, depth, wrench traces, labels).
    let latest = table.read::<VisionSample>(None).unwrap();
    assert_eq!(latest.samples, vision);
    assert_eq!(table.read::<ForceSample>(None).unwrap().samples, force);
    // A replay adds nothing and leaves the content as it was.
    let replay = table.append(episodes.clone()).unwrap();
    assert_eq!(replay.version, None);
    assert_eq!(replay.already_present.len(), 4);
    let again = table.read::<VisionSample>(None).unwrap();
    assert_eq!(again.content_sha256, latest.content_sha256);
    // Each earlier version holds what its commit made it: pinned reads see only that.
    for v in 1..latest.version {
        let at = table.read::<VisionSample>(Some(v)).unwrap();
        assert!(at.samples.len() < vision.len());
        assert_ne!(at.content_sha256, latest.content_sha256);
        assert_eq!(at.reference, format!("{}@v{v}", table.url()));
    }
}

#[test]
fn concurrent_relabels_and_a_replay_leave_exactly_the_union_of_their_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("runs/a"), dir.path().join("runs/b"));
    line_run(dir.path(), &a, 41, 4);
    line_run(dir.path(), &b, 42, 4);
    // The reference: both runs relabelled into a directory pool.
    let reference = dir.path().join("reference");
    ok(&unbolt(&[
        "relabel",
        "--logs",
        path(&dir.path().join("runs")),
        "--pool",
        path(&reference),
        "--confirmed-rate",
        "1",
    ]));
    let expected = rows(&reference);
    assert!(!expected.is_empty());

    // Two lines relabel into one table at once, and a replay of the first line races them.
    let table_dir = dir.path().join("table");
    let jobs = [("a", &a), ("b", &b), ("a-replay", &a)];
    let children: Vec<_> = jobs
        .iter()
        .map(|(name, logs)| {
            let s = dir.path().join(format!("summary-{name}.json"));
            (spawn_relabel(logs, &table_dir, &s), s)
        })
        .collect();
    let mut summaries = Vec::new();
    for (child, s) in children {
        let out = child.wait_with_output().unwrap();
        ok(&out);
        summaries.push(summary(&s));
    }
    // A replay after them adds nothing.
    let s = dir.path().join("summary-replay.json");
    ok(&spawn_relabel(&a, &table_dir, &s)
        .wait_with_output()
        .unwrap());
    let replay = summary(&s);
    assert_eq!(replay["relabelled"], 0, "{replay}");
    assert_eq!(replay["already_consumed"], 4, "{replay}");
    assert_eq!(replay["revision"], Value::Null, "{replay}");

    let table = PoolTable::open(path(&table_dir)).unwrap();
    // Exactly the union, each row once, equal to the directory pool's rows.
    assert_eq!(table_rows(&table, None), expected);
    let mut all = log_shas(&a);
    all.extend(log_shas(&b));
    assert_eq!(table.episodes(None).unwrap(), all);
    // Each episode was relabelled by exactly one job; the rows their summaries report are the
    // table's rows.
    let relabelled: u64 = summaries
        .iter()
        .map(|s| s["relabelled"].as_u64().unwrap())
        .sum();
    assert_eq!(relabelled, 8, "{summaries:?}");
    let counts = table.row_counts(None).unwrap();
    let of_kind = |kind: &str| -> u64 {
        counts
            .iter()
            .filter(|((k, _), _)| k == kind)
            .map(|(_, n)| n)
            .sum()
    };
    for kind in ["vision", "force"] {
        let reported: u64 = summaries
            .iter()
            .map(|s| s[format!("{kind}_rows")].as_u64().unwrap())
            .sum();
        assert_eq!(of_kind(kind), reported, "{kind}: {summaries:?}");
    }
    assert_eq!(of_kind("episode"), 8);
    // Version 0 created the table; each job that committed added one version.
    let committing = summaries
        .iter()
        .filter(|s| !s["revision"].is_null())
        .count() as u64;
    assert_eq!(table.latest_version().unwrap(), committing);
    assert!(committing >= 2, "{summaries:?}");
    // The table is a Delta table: a `_delta_log` of JSON commits beside Parquet data files.
    assert!(
        table_dir
            .join("_delta_log/00000000000000000000.json")
            .is_file()
    );
    assert!(std::fs::read_dir(&table_dir).unwrap().any(|e| {
        e.unwrap()
            .path()
            .extension()
            .is_some_and(|x| x == "parquet")
    }));
}

/// `unbolt retrain <network>` from `models` on `pool`, its card's dataset reference.
fn retrain_reference(
    network: &str,
    models: &Path,
    pool: &str,
    config: &Path,
    run_dir: &Path,
) -> Value {
    let out = unbolt(&[
        "retrain",
        network,
        "--from",
        path(&models.join(network)),
        "--pool",
        pool,
        "--config",
        path(config),
        "--run-dir",
        path(run_dir),
    ]);
    let outcome: Value = serde_json::from_str(&ok(&out)).unwrap();
    let model_dir = PathBuf::from(outcome["summary"]["model_dir"].as_str().unwrap());
    let card: Value =
        serde_json::from_slice(&std::fs::read(model_dir.join("card.json")).unwrap()).unwrap();
    card["header"]["dataset"].clone()
}

#[test]
fn a_retrain_pinned_to_an_older_table_version_reproduces_its_dataset_reference() {
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    copy_tree(crate::line::perception_models(), &models);
    let (a, b) = (dir.path().join("runs/a"), dir.path().join("runs/b"));
    line_run(dir.path(), &a, 43, 3);
    line_run(dir.path(), &b, 44, 3);
    let table_dir = dir.path().join("table");
    let s = dir.path().join("summary-a.json");
    ok(&spawn_relabel(&a, &table_dir, &s)
        .wait_with_output()
        .unwrap());
    let first = summary(&s);
    let first_version = first["revision"].as_u64().unwrap();
    // The network the first line gave rows for.
    let network = if first["force_rows"].as_u64().unwrap() > 0 {
        "force"
    } else {
        "vision"
    };
    assert!(
        first[format!("{network}_rows")].as_u64().unwrap() > 0,
        "{first}"
    );
    let config = retrain_config(dir.path(), network);
    let retrain = |pool: &str, run: &str| {
        retrain_reference(network, &models, pool, &config, &dir.path().join(run))
    };

    let at_first = retrain(path(&table_dir), "r1");
    let url = unbolt_lake::parse_location(path(&table_dir)).unwrap().0;
    assert_eq!(at_first["dir"], format!("{url}@v{first_version}"));

    // The table grows; the latest version is another dataset.
    let s = dir.path().join("summary-b.json");
    ok(&spawn_relabel(&b, &table_dir, &s)
        .wait_with_output()
        .unwrap());
    let latest = retrain(path(&table_dir), "r2");
    assert_ne!(latest["dir"], at_first["dir"]);
    assert_ne!(latest["manifest_sha256"], at_first["manifest_sha256"]);

    // Pinned to the reference the first card recorded: the same dataset again.
    let pinned = retrain(at_first["dir"].as_str().unwrap(), "r3");
    assert_eq!(pinned, at_first);
}

#[test]
fn a_night_relabels_into_a_delta_pool_and_its_config_keys_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let models = dir.path().join("models");
    copy_tree(crate::line::perception_models(), &models);
    let table_dir = dir.path().join("table");
    let config = dir.path().join("nightly.toml");
    let write = |pool: &str| {
        std::fs::write(
            &config,
            format!(
                "runs = \"{}\"\nmodels = \"{}\"\n[pool]\n{pool}\n\
                 [episodes]\nepisodes = 2\nseed = 5\n\
                 [episodes.cell]\ncapture_lateral_m = 0.012\ncapture_tilt_rad = 0.2\n\
                 [relabel]\nconfirmed_rate = 1.0\n",
                dir.path().join("runs").display(),
                models.display(),
            ),
        )
        .unwrap();
    };
    // An unknown key of the pool table: exit 2, naming the file and the key.
    write(&format!(
        "kind = \"delta\"\npth = \"{}\"",
        table_dir.display()
    ));
    let out = unbolt(&["nightly", "--config", path(&config), "--night", "n1"]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(err.contains("nightly.toml") && err.contains("pth"), "{err}");

    write(&format!(
        "kind = \"delta\"\npath = \"{}\"",
        table_dir.display()
    ));
    ok(&unbolt(&[
        "nightly",
        "--config",
        path(&config),
        "--night",
        "n1",
    ]));
    let record: Value = serde_json::from_slice(
        &std::fs::read(dir.path().join("runs/n1/steps/relabel.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(record["pool_kind"], "delta", "{record}");
    let table = PoolTable::open(path(&table_dir)).unwrap();
    assert_eq!(
        table.episodes(None).unwrap(),
        log_shas(&dir.path().join("runs/n1/episodes"))
    );
}
