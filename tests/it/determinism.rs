//! Determinism: the same configs and seeds, run twice in two directories, give byte-identical
//! datasets (generated, trained on, relabelled), model weights and cards, MCAP episode logs,
//! episode outcomes, run files and reports — every file, timings aside.
//!
//! Every command runs inside its directory with relative paths, so that what the files record
//! of their paths agrees. Left out of the comparison, and why:
//! - [`TIMINGS`]: JSON keys and CSV columns that hold a measured time (at any depth), and
//!   Markdown table columns headed `… ms` or `wall time`, and durations in Markdown prose
//!   (`in 0.3 s`);
//! - `plots/planning-time.png`, a plot of measured planning times;
//! - burn's checkpoints (`*.bpk`): burn records carry parameter ids drawn per process and the
//!   optimizer state in hash-map order; the weights they lead to are compared;
//! - the lock files (they name the process that held them).

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

use crate::common::text;
use crate::crash::{comparable, kinn_config, tree};

/// JSON keys and CSV columns that hold a measured time.
const TIMINGS: [&str; 10] = [
    "time",
    "wall_s",
    "train_wall_s",
    "total_wall_s",
    "median_ms",
    "astar_median_ms",
    "gbfs_median_ms",
    "gbfs_max_ms",
    "seconds",
    "samples_per_second",
];

/// Files compared by name only (see the module comment).
fn name_only(name: &str) -> bool {
    name.ends_with(".bpk") || name.ends_with(".lock") || name.ends_with("planning-time.png")
}

const VISION: &str = r#"
name = "v"
[data]
dataset = "data/lab-vision"
[data.generate]
distribution = "lab"
kinds = "vision"
samples = 64
seed = 1
image_px = 32
[model]
width = 0.35
hidden = 16
[train]
epochs = 2
batch_size = 16
[export]
models = "models"
"#;

const FORCE: &str = r#"
name = "f"
[data]
dataset = "data/lab-force"
[data.generate]
distribution = "lab"
kinds = "force"
samples = 64
seed = 2
force_steps = 60
[model]
pool = 3
lstm_hidden = 16
hidden = 16
[train]
epochs = 2
batch_size = 16
[export]
models = "models"
"#;

/// Generation, the three trainings, scripted and perceiving episodes, relabelling, the
/// planning report and the report index, in `root`.
fn pipeline(root: &Path) {
    std::fs::create_dir_all(root).unwrap();
    std::fs::write(root.join("vision.toml"), VISION).unwrap();
    std::fs::write(root.join("force.toml"), FORCE).unwrap();
    std::fs::write(
        root.join("cell.toml"),
        "[cell]\ncapture_lateral_m = 0.006\ncapture_tilt_rad = 0.12\n",
    )
    .unwrap();
    kinn_config(root);
    let steps: [&[&str]; 9] = [
        &[
            "gen",
            "--distribution",
            "line",
            "--samples",
            "8",
            "--image-px",
            "32",
            "--force-steps",
            "60",
            "--rows-per-file",
            "4",
            "--seed",
            "4",
            "--out",
            "data/line",
        ],
        &[
            "train",
            "vision",
            "--config",
            "vision.toml",
            "--run-dir",
            "runs/vision",
        ],
        &[
            "train",
            "force",
            "--config",
            "force.toml",
            "--run-dir",
            "runs/force",
        ],
        &[
            "train",
            "kinn",
            "--config",
            "kinn.toml",
            "--run-dir",
            "runs/kinn",
            "--models",
            "models",
        ],
        &[
            "run",
            "--episodes",
            "3",
            "--seed",
            "2",
            "--out",
            "runs/contingency",
        ],
        &[
            "run",
            "--scenario",
            "line",
            "--config",
            "cell.toml",
            "--models",
            "models",
            "--episodes",
            "3",
            "--seed",
            "5",
            "--out",
            "runs/line",
        ],
        &[
            "relabel",
            "--logs",
            "runs/line",
            "--pool",
            "data/pool",
            "--confirmed-rate",
            "1",
        ],
        &[
            "eval",
            "planning",
            "--problems",
            "4",
            "--max-screws",
            "3",
            "--sweep-screws",
            "2",
            "--sweep-seeds",
            "1",
            "--contingency-problems",
            "2",
            "--contingency-max-screws",
            "2",
            "--no-census",
            "--out",
            "reports",
        ],
        &["report", "--out", "reports"],
    ];
    for args in steps {
        let out = Command::new(env!("CARGO_BIN_EXE_unbolt"))
            .args(args)
            .current_dir(root)
            .output()
            .expect("run unbolt");
        assert!(
            out.status.success(),
            "{args:?} in {}: {}",
            root.display(),
            text(&out.stderr)
        );
    }
}

#[test]
fn the_same_configs_and_seeds_give_the_same_bytes_in_two_directories() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    pipeline(&a);
    pipeline(&b);
    let (ta, tb) = (tree(&a), tree(&b));
    let names = |t: &std::collections::BTreeMap<String, Vec<u8>>| -> Vec<String> {
        t.keys()
            .filter(|k| !k.ends_with(".lock"))
            .cloned()
            .collect()
    };
    assert_eq!(names(&ta), names(&tb));
    let compared: Vec<&String> = ta.keys().filter(|k| !name_only(k)).collect();
    let differing: Vec<&&String> = compared
        .iter()
        .filter(|k| comparable(k, &ta[**k], &TIMINGS) != comparable(k, &tb[**k], &TIMINGS))
        .collect();
    for k in &differing {
        let (ca, cb) = (
            text(&comparable(k, &ta[**k], &TIMINGS)),
            text(&comparable(k, &tb[**k], &TIMINGS)),
        );
        for (la, lb) in ca.lines().zip(cb.lines()).filter(|(x, y)| x != y).take(3) {
            eprintln!("{k}:\n  {la}\n  {lb}");
        }
    }
    assert!(differing.is_empty(), "{differing:?} differ");
    // What was compared covers every kind of artefact (the pool: relabelled rows).
    let count = |suffix: &str| compared.iter().filter(|k| k.ends_with(suffix)).count();
    for (suffix, at_least) in [
        (".parquet", 5),
        ("manifest.json", 4),
        ("model.safetensors", 3),
        ("card.json", 3),
        (".mcap", 6),
        ("planning.json", 1),
        ("planning.md", 1),
        ("index.md", 1),
        ("metrics.csv", 3),
    ] {
        assert!(count(suffix) >= at_least, "{suffix}: {}", count(suffix));
    }
    eprintln!(
        "{} files compared byte for byte (timings aside), {} by name only",
        compared.len(),
        ta.len() - compared.len()
    );
}
