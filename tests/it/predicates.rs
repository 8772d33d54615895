//! End-to-end tests of `unbolt train vision|force`, `unbolt predict vision|force` and `unbolt
//! eval predicates` at smoke size: the files they write, resumption of a run directory,
//! incremental training from an exported model, the prediction tables, the C.5/C.6 reports,
//! and the errors for bad configs.

use std::fs;
use std::path::{Path, PathBuf};

use unbolt_cards::{Card, ForceCard, VisionCard};
use unbolt_datasets::{Column, PredictionTable, SampleSet, VisionSample};
use unbolt_predicates::{Device, Vision, load};

use crate::common::{ok, path as s, unbolt};

/// A config file in `dir` whose data and models live under `dir`.
fn write_config(dir: &Path, name: &str, body: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    let text = body.replace("@", s(dir));
    fs::write(&path, text).expect("the config is written");
    path
}

const VISION: &str = r#"
name = "v"
[data]
dataset = "@/lab-vision"
[data.generate]
distribution = "lab"
kinds = "vision"
samples = 80
seed = 1
image_px = 64
[model]
width = 0.35
hidden = 32
[train]
epochs = 2
batch_size = 16
[export]
models = "@/models"
"#;

const FORCE: &str = r#"
name = "f"
[data]
dataset = "@/lab-force"
[data.generate]
distribution = "lab"
kinds = "force"
samples = 80
seed = 2
force_steps = 90
[model]
pool = 3
lstm_hidden = 16
hidden = 16
[train]
epochs = 3
batch_size = 16
[export]
models = "@/models"
"#;

#[test]
fn train_exports_models_resumes_and_continues_incrementally() {
    let tmp = tempfile::tempdir().unwrap();
    let vision = write_config(tmp.path(), "vision.toml", VISION);
    let run = tmp.path().join("runs/v");
    let out = ok(&unbolt(&[
        "train",
        "vision",
        "--config",
        s(&vision),
        "--run-dir",
        s(&run),
    ]));
    let summary: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(summary["complete"], true);
    let v1 = tmp.path().join("models/vision/v1");
    assert!(v1.join("model.safetensors").is_file());
    let card = Card::<VisionCard>::read(&v1).unwrap();
    let dataset = card.header.dataset.as_ref().unwrap();
    assert_eq!(dataset.train + dataset.val + dataset.test, 80);
    assert_eq!(
        fs::read_to_string(tmp.path().join("models/vision/current"))
            .unwrap()
            .trim(),
        "v1"
    );
    // metrics.csv: a header and one row per epoch.
    let csv = fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3);
    assert!(csv.starts_with("epoch,lr,train_loss,val_pos_rmse_mm"));

    // The same run again: finished, not retrained, no new version.
    ok(&unbolt(&[
        "train",
        "vision",
        "--config",
        s(&vision),
        "--run-dir",
        s(&run),
    ]));
    assert!(!tmp.path().join("models/vision/v2").exists());

    // Incremental training from v1 into a new run: v2, which names v1.
    let run2 = tmp.path().join("runs/v-inc");
    ok(&unbolt(&[
        "train",
        "vision",
        "--config",
        s(&vision),
        "--init-from",
        s(&v1),
        "--run-dir",
        s(&run2),
    ]));
    let card2 = Card::<VisionCard>::read(&tmp.path().join("models/vision/v2")).unwrap();
    assert_eq!(card2.header.init_from.as_deref(), Some(s(&v1)));

    let force = write_config(tmp.path(), "force.toml", FORCE);
    ok(&unbolt(&[
        "train",
        "force",
        "--config",
        s(&force),
        "--run-dir",
        s(&tmp.path().join("runs/f")),
    ]));
    let fcard = Card::<ForceCard>::read(&tmp.path().join("models/force/v1")).unwrap();
    assert!(fcard.body.predicates.thresholds.contains_key("clamped"));
    // A vision model cannot seed a force network.
    let out = unbolt(&[
        "train",
        "force",
        "--config",
        s(&force),
        "--init-from",
        s(&v1),
        "--run-dir",
        s(&tmp.path().join("runs/f2")),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("init_from") && err.contains("a vision model, expected a force model"),
        "{err}"
    );
}

#[test]
fn a_typo_in_a_config_names_the_file_and_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = write_config(tmp.path(), "bad.toml", "[train]\nepoks = 3\n");
    let out = unbolt(&["train", "vision", "--config", s(&bad)]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("epoks"), "{err}");
}

const C5: &str = r#"
table = "c5"
sizes = [40, 60]
incremental = true
incremental_epochs = 1
work = "@/eval"
[lab]
dataset = "@/lab-vision"
[lab.generate]
distribution = "lab"
kinds = "vision"
samples = 90
seed = 1
image_px = 64
[line]
dataset = "@/line-vision"
[line.generate]
distribution = "line"
kinds = "vision"
samples = 20
seed = 9
image_px = 64
[vision.model]
width = 0.35
hidden = 32
[vision.train]
epochs = 1
batch_size = 16
"#;

const C6: &str = r#"
table = "c6"
sizes = [30, 60]
incremental = false
threads = 2
work = "@/eval"
[lab]
dataset = "@/lab-force"
[lab.generate]
distribution = "lab"
kinds = "force"
samples = 90
seed = 2
force_steps = 90
[line]
dataset = "@/line-force"
[line.generate]
distribution = "line"
kinds = "force"
samples = 20
seed = 9
force_steps = 90
[force.model]
pool = 3
lstm_hidden = 16
hidden = 16
[force.train]
epochs = 2
batch_size = 16
"#;

#[test]
fn eval_predicates_writes_both_tables_beside_the_paper() {
    let tmp = tempfile::tempdir().unwrap();
    let c5 = write_config(tmp.path(), "c5.toml", C5);
    let c6 = write_config(tmp.path(), "c6.toml", C6);
    let reports = tmp.path().join("reports");
    ok(&unbolt(&[
        "eval",
        "predicates",
        "--config",
        s(&c5),
        "--config",
        s(&c6),
        "--out",
        s(&reports),
    ]));
    let md5 = fs::read_to_string(reports.join("c5.md")).unwrap();
    // The paper's first and last rows of Table C.5 are beside ours.
    assert!(md5.contains("8.78") && md5.contains("1.19"), "{md5}");
    assert!(md5.contains("| 40 |") && md5.contains("| 60 |"), "{md5}");
    assert!(md5.contains("target_aim") && md5.contains("familiar_scenes"));
    let j5: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(reports.join("c5.json")).unwrap()).unwrap();
    let points = j5["result"]["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    for p in points {
        let rmse = p["lab"]["position_rmse_mm"].as_f64().unwrap();
        assert!(rmse.is_finite() && rmse > 0.0);
        assert!(p["line"]["position_rmse_mm"].as_f64().unwrap().is_finite());
    }
    assert!(j5["inference_latency"]["median_ms"].as_f64().unwrap() > 0.0);
    let md6 = fs::read_to_string(reports.join("c6.md")).unwrap();
    assert!(md6.contains("0.785") && md6.contains("0.433"), "{md6}");
    assert!(md6.contains("clamped") && md6.contains("disassembled"));
    let j6: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(reports.join("c6.json")).unwrap()).unwrap();
    assert_eq!(j6["result"]["points"].as_array().unwrap().len(), 2);
}

#[test]
fn predict_writes_one_row_per_sample_with_every_quantity_and_score() {
    let tmp = tempfile::tempdir().unwrap();
    let vision = write_config(tmp.path(), "vision.toml", VISION);
    ok(&unbolt(&[
        "train",
        "vision",
        "--config",
        s(&vision),
        "--run-dir",
        s(&tmp.path().join("runs/v")),
    ]));
    let model = tmp.path().join("models/vision/v1");
    let data = tmp.path().join("lab-vision");
    let parquet = tmp.path().join("out/vision.parquet");
    ok(&unbolt(&[
        "predict",
        "vision",
        "--model",
        s(&model),
        "--data",
        s(&data),
        "--output",
        s(&parquet),
    ]));
    let table = PredictionTable::read_parquet(&parquet).unwrap();
    assert_eq!(table.rows(), 80, "one row per sample");
    let names: Vec<&str> = table.names().collect();
    for column in [
        "sample_id",
        "split",
        "x_m",
        "z_m",
        "yaw_rad",
        "class",
        "p_class_hex",
        "p_rust_severe",
        "p_aligned",
        "phi_target_aim",
        "holds_target_aim",
        "phi_familiar_scenes",
        "phi_target_match",
    ] {
        assert!(names.contains(&column), "{column} missing from {names:?}");
    }
    // The rows are the library's predictions of the same samples, in the dataset's order.
    let set = SampleSet::<VisionSample>::open(&data).unwrap();
    let samples: Vec<&VisionSample> = set.iter().collect();
    let (_, predictor) = load::<Vision>(&model, &Device::flex()).unwrap();
    let expected = predictor.predict(&samples[..3]).unwrap();
    let (Some(Column::Text(ids)), Some(Column::Float(z)), Some(Column::Float(aim))) = (
        table.column("sample_id"),
        table.column("z_m"),
        table.column("phi_target_aim"),
    ) else {
        panic!("column types: {names:?}");
    };
    for i in 0..3 {
        assert_eq!(ids[i], samples[i].sample_id);
        assert!(
            (z[i] - expected[i].pose.z_m).abs() < 1e-6,
            "{} vs {}",
            z[i],
            expected[i].pose.z_m
        );
        assert!((aim[i] - expected[i].p_aligned).abs() < 1e-6);
    }

    // The force network, as CSV: a header and one line per trace.
    let force = write_config(tmp.path(), "force.toml", FORCE);
    ok(&unbolt(&[
        "train",
        "force",
        "--config",
        s(&force),
        "--run-dir",
        s(&tmp.path().join("runs/f")),
    ]));
    let csv_path = tmp.path().join("force.csv");
    ok(&unbolt(&[
        "predict",
        "force",
        "--model",
        s(&tmp.path().join("models/force/v1")),
        "--data",
        s(&tmp.path().join("lab-force")),
        "--output",
        s(&csv_path),
    ]));
    let mut reader = csv::Reader::from_path(&csv_path).unwrap();
    let header: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
    for column in [
        "sample_id",
        "dx_m",
        "yaw_rad",
        "p_clamped",
        "phi_clamped",
        "holds_disassembled",
    ] {
        assert!(
            header.iter().any(|h| h == column),
            "{column} missing from {header:?}"
        );
    }
    let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 80);
    let p = header.iter().position(|h| h == "phi_clamped").unwrap();
    for r in &rows {
        let v: f64 = r[p].parse().unwrap();
        assert!((0.0..=1.0).contains(&v), "{v}");
    }

    // A file of another kind is refused before anything runs, naming it.
    let out = unbolt(&[
        "predict",
        "force",
        "--model",
        s(&tmp.path().join("models/force/v1")),
        "--data",
        s(&tmp.path().join("lab-force")),
        "--output",
        s(&tmp.path().join("force.json")),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("force.json") && err.contains(".csv or .parquet"),
        "{err}"
    );
}

/// Lines of a file, 0 while it does not exist.
fn lines_of(file: &Path) -> usize {
    fs::read_to_string(file).map_or(0, |t| t.lines().count())
}

/// Starts `unbolt` with `args` and kills it (SIGKILL) once `reached()` holds, `extra_ms`
/// later (or when it exits by itself).
fn kill_when(args: &[&str], reached: impl Fn() -> bool, extra_ms: u64) {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_unbolt"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start unbolt train");
    while !reached() {
        if child.try_wait().expect("poll unbolt train").is_some() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    std::thread::sleep(std::time::Duration::from_millis(extra_ms));
    let _ = child.kill();
    child.wait().expect("wait");
}

#[test]
fn train_force_killed_at_seeded_points_and_run_again_exports_what_an_uninterrupted_run_does() {
    let tmp = tempfile::tempdir().unwrap();
    // Generation in files of 8 (six commits) inside the run, then four epochs.
    let config = FORCE
        .replace("seed = 2\n", "seed = 2\nrows_per_file = 8\n")
        .replace("epochs = 3", "epochs = 4");
    let train = |dir: &Path| -> (PathBuf, Vec<String>) {
        fs::create_dir_all(dir).unwrap();
        let cfg = write_config(dir, "force.toml", &config);
        let run = dir.join("run");
        (
            run.clone(),
            ["train", "force", "--config", s(&cfg), "--run-dir", s(&run)]
                .map(String::from)
                .to_vec(),
        )
    };
    let (whole, killed) = (tmp.path().join("whole"), tmp.path().join("killed"));
    let (whole_run, whole_args) = train(&whole);
    ok(&unbolt(
        &whole_args.iter().map(String::as_str).collect::<Vec<_>>(),
    ));
    let (killed_run, killed_args) = train(&killed);
    let args: Vec<&str> = killed_args.iter().map(String::as_str).collect();
    let manifest = killed.join("lab-force/manifest.json");
    let metrics = killed_run.join("metrics.csv");
    // Kill points: during the dataset's generation (after its second file), then after the
    // first and the third epoch's metrics row, each a seeded few milliseconds later.
    let mut state: u64 = 0x7a1;
    let mut extra = || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 33) % 20
    };
    let revision = |m: &Path| {
        fs::read(m)
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|v| v["revision"].as_u64())
            .unwrap_or(0)
    };
    kill_when(&args, || revision(&manifest) >= 2, extra());
    kill_when(&args, || lines_of(&metrics) >= 2, extra());
    kill_when(&args, || lines_of(&metrics) >= 4, extra());
    ok(&unbolt(&args));
    let weights = |dir: &Path| fs::read(dir.join("models/force/v1/model.safetensors")).unwrap();
    assert!(weights(&whole) == weights(&killed), "the weights differ");
    assert!(!killed.join("models/force/v2").exists());
    // The metrics rows without their last column (wall time).
    let rows = |run: &Path| -> Vec<String> {
        fs::read_to_string(run.join("metrics.csv"))
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect()
    };
    assert_eq!(rows(&whole_run), rows(&killed_run));
    let data = |dir: &Path| {
        unbolt_datasets::Manifest::read(&dir.join("lab-force"))
            .unwrap()
            .sha256()
    };
    assert_eq!(data(&whole), data(&killed));
}
