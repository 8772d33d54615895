//! Crash tests: a job killed (SIGKILL) at seeded random times and started again with the same
//! command finishes with the bytes an uninterrupted run writes — every dataset file, manifest,
//! model, card and run file — with no temporary or partial file left and no row twice or
//! missing. Each kill point is drawn from a seeded sequence: a fraction of the bytes the
//! uninterrupted run wrote, reached by the restarted job, and a few milliseconds more.
//!
//! Both runs work in the same directory (the uninterrupted run's is moved aside before the
//! other starts), so that paths recorded in files, and the run tags hashed from them, agree.
//! Left out of the comparison: [`TIMING_KEYS`] in JSON files and CSV headers (times, and what
//! a resumed run records about itself), and burn's checkpoints (`*.bpk`: burn records carry
//! parameter ids drawn per process and the optimizer state in hash-map order, so their bytes
//! differ between two uninterrupted runs; the weights they lead to are compared).

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::common::{ok, path, unbolt};

/// JSON keys and CSV columns that hold a time measured by the run, or how it was resumed.
pub const TIMING_KEYS: [&str; 7] = [
    "time",
    "train_wall_s",
    "wall_s",
    "seconds",
    "samples_per_second",
    "resumed_from_epoch",
    "created_utc",
];

/// A seeded sequence (an LCG, Knuth's MMIX constants).
pub struct Seeded(u64);

impl Seeded {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next value in `0..n`.
    pub fn below(&mut self, n: u64) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 33) % n.max(1)
    }
}

/// Runs `unbolt args` to the end (it must succeed); returns how long it took.
pub fn timed(args: &[String]) -> Duration {
    let start = Instant::now();
    ok(&unbolt(&strs(args)));
    start.elapsed()
}

/// Bytes of the files under `root` (the lock files aside), temporary ones included.
pub fn bytes_under(root: &Path) -> u64 {
    fn walk(dir: &Path) -> u64 {
        let Ok(entries) = fs::read_dir(dir) else {
            return 0;
        };
        entries
            .flatten()
            .map(|e| match e.metadata() {
                Ok(m) if m.is_dir() => walk(&e.path()),
                Ok(m) if !e.file_name().to_string_lossy().ends_with(".lock") => m.len(),
                _ => 0,
            })
            .sum()
    }
    walk(root)
}

/// Starts `unbolt args`, waits until `reached()` holds (or it exits by itself), `extra` more,
/// and kills it (SIGKILL); returns whether it had already finished.
pub fn kill_when_then(args: &[String], reached: &dyn Fn() -> bool, extra: Duration) -> bool {
    let mut child = Command::new(env!("CARGO_BIN_EXE_unbolt"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start unbolt");
    while !reached() {
        if child.try_wait().expect("poll unbolt").is_some() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(extra);
    let finished = child.try_wait().expect("poll unbolt").is_some();
    let _ = child.kill();
    child.wait().expect("wait for unbolt");
    finished
}

/// Kills a job `kills` times at seeded points, one after the other (each restart resumes what
/// the last left). A point is a seeded fraction of the bytes the uninterrupted job wrote under
/// `root` (from `start_bytes` to `final_bytes`, temporary files counted: a kill can land in
/// the middle of a write) plus a seeded 0–30 ms; the fractions are drawn, then sorted, so the
/// points spread over the whole job. `args()` gives each restart's command; `check` runs after
/// each kill. Returns the points as `fraction+ms` (`(done)` where the run had finished first).
pub fn kill_at_seeded_points(
    args: &dyn Fn() -> Vec<String>,
    root: &Path,
    (start_bytes, final_bytes): (u64, u64),
    kills: usize,
    seed: u64,
    check: &dyn Fn(),
) -> Vec<String> {
    let mut rng = Seeded::new(seed);
    let mut fractions: Vec<u64> = (0..kills).map(|_| rng.below(1000)).collect();
    fractions.sort_unstable();
    let mut points = Vec::new();
    for permille in fractions {
        let extra_ms = rng.below(31);
        let at = start_bytes + (final_bytes.saturating_sub(start_bytes)) * permille / 1000;
        let finished = kill_when_then(
            &args(),
            &|| bytes_under(root) >= at,
            Duration::from_millis(extra_ms),
        );
        check();
        points.push(format!(
            "{:.3}+{extra_ms}ms{}",
            permille as f64 / 1000.0,
            if finished { " (done)" } else { "" }
        ));
    }
    points
}

pub fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

/// Every file under `root` by its path relative to it, with its bytes.
pub fn tree(root: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        let Ok(entries) = fs::read_dir(dir) else {
            return;
        };
        for e in entries {
            let p = e.expect("a directory entry").path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p.strip_prefix(root).expect("under the root");
                out.insert(
                    rel.to_string_lossy().into_owned(),
                    fs::read(&p).expect("a file reads"),
                );
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(root, root, &mut out);
    out
}

/// `line` with the number of every duration in prose (`in 0.3 s`) replaced by `…`.
fn without_durations(line: &str) -> String {
    let words: Vec<&str> = line.split(' ').collect();
    (0..words.len())
        .map(|i| {
            let duration = i > 0
                && words[i - 1] == "in"
                && words[i].parse::<f64>().is_ok()
                && words.get(i + 1).is_some_and(|u| u.starts_with('s'));
            if duration { "…" } else { words[i] }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// A file's content for comparison: JSON (and JSON lines) without the `timing` keys (at any
/// depth), CSV without those columns, Markdown without its tables' columns headed `… ms` or
/// `wall time` and without the durations in its prose (`in 0.3 s`), other files as they are.
pub fn comparable(name: &str, bytes: &[u8], timing: &[&str]) -> Vec<u8> {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return bytes.to_vec();
    };
    fn strip(v: &mut serde_json::Value, timing: &[&str]) {
        match v {
            serde_json::Value::Object(map) => {
                map.retain(|k, _| !timing.contains(&k.as_str()));
                map.values_mut().for_each(|v| strip(v, timing));
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(|v| strip(v, timing)),
            _ => {}
        }
    }
    let json = |line: &str| -> String {
        match serde_json::from_str::<serde_json::Value>(line) {
            Ok(mut v) => {
                strip(&mut v, timing);
                v.to_string()
            }
            Err(_) => line.to_string(),
        }
    };
    // Keeps the cells of `row` (split on `sep`) whose column `keep` allows.
    let cells = |row: &str, sep: char, keep: &[bool]| -> String {
        row.split(sep)
            .enumerate()
            .filter(|(i, _)| keep.get(*i).copied().unwrap_or(true))
            .map(|(_, c)| c)
            .collect::<Vec<_>>()
            .join(&sep.to_string())
    };
    let out = if name.ends_with(".json") {
        json(text)
    } else if name.ends_with(".jsonl") {
        text.lines().map(json).collect::<Vec<_>>().join("\n")
    } else if name.ends_with(".csv") {
        let mut lines = text.lines();
        let header = lines.next().unwrap_or("");
        let keep: Vec<bool> = header.split(',').map(|h| !timing.contains(&h)).collect();
        std::iter::once(cells(header, ',', &keep))
            .chain(lines.map(|l| cells(l, ',', &keep)))
            .collect::<Vec<_>>()
            .join("\n")
    } else if name.ends_with(".md") {
        // A table's header row sets which columns are times (`median ms`, `wall time`).
        let mut keep: Vec<bool> = Vec::new();
        let mut in_table = false;
        text.lines()
            .map(|l| {
                if !l.starts_with('|') {
                    in_table = false;
                    return without_durations(l);
                }
                if !in_table {
                    in_table = true;
                    keep = l
                        .split('|')
                        .map(|h| !(h.trim().ends_with(" ms") || h.trim() == "wall time"))
                        .collect();
                }
                cells(l, '|', &keep)
            })
            .collect::<Vec<_>>()
            .join("\n")
    } else {
        return bytes.to_vec();
    };
    out.into_bytes()
}

/// Whether a file is compared by name only (see the module comment).
fn name_only(name: &str) -> bool {
    name.ends_with(".lock") || name.ends_with(".bpk")
}

/// Asserts that the files under `a` and `b` are the same files with the same content (timings
/// and burn checkpoints aside, see the module comment) and that no temporary file is left;
/// returns how many files were compared by content.
pub fn assert_same_tree(a: &Path, b: &Path, what: &str) -> usize {
    assert_same_tree_but(a, b, what, &[])
}

/// [`assert_same_tree`], with the files named in `apart` (relative paths) compared by name only:
/// the caller checks them its own way.
pub fn assert_same_tree_but(a: &Path, b: &Path, what: &str, apart: &[&str]) -> usize {
    let (ta, tb) = (tree(a), tree(b));
    let names = |t: &BTreeMap<String, Vec<u8>>| -> Vec<String> {
        t.keys()
            .filter(|k| !k.ends_with(".lock"))
            .cloned()
            .collect()
    };
    let (na, nb) = (names(&ta), names(&tb));
    let only = |x: &[String], y: &[String]| -> Vec<String> {
        x.iter().filter(|n| !y.contains(n)).cloned().collect()
    };
    assert!(
        na == nb,
        "{what}: files only in the uninterrupted run {:?}, only in the other {:?}",
        only(&na, &nb),
        only(&nb, &na)
    );
    let compared: Vec<&String> = ta
        .keys()
        .filter(|k| !name_only(k) && !apart.contains(&k.as_str()))
        .collect();
    let differing: Vec<&&String> = compared
        .iter()
        .filter(|k| comparable(k, &ta[**k], &TIMING_KEYS) != comparable(k, &tb[**k], &TIMING_KEYS))
        .collect();
    assert!(differing.is_empty(), "{what}: {differing:?} differ");
    let temporary = |k: &String| {
        let name = Path::new(k)
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        name.ends_with(".tmp") || name.ends_with(".staging")
    };
    assert!(
        !tb.keys().any(temporary),
        "{what}: a temporary file is left: {:?}",
        tb.keys().collect::<Vec<_>>()
    );
    compared.len()
}

/// Runs `args(root)` to the end in `root`, moves what it wrote to `aside`, and returns how long
/// it took; the interrupted runs then work in `root` again.
pub fn whole_run_aside(root: &Path, aside: &Path, args: &dyn Fn(&Path) -> Vec<String>) -> Duration {
    let took = timed(&args(root));
    fs::rename(root, aside).unwrap();
    took
}

/// A tiny KINN config (four short epochs, each checkpointed) derived from the smoke config.
pub fn kinn_config(dir: &Path) -> PathBuf {
    let smoke = fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/kinn/sau-wbc.smoke.toml"
    ))
    .unwrap();
    let mut text = smoke;
    for (from, to) in [
        ("epochs = 2", "epochs = 4"),
        ("steps_per_epoch = 40", "steps_per_epoch = 10"),
        ("batch = 256", "batch = 64"),
        ("validation = 512", "validation = 64"),
        ("normalisation_fit = 2048", "normalisation_fit = 256"),
        ("pool = 4096", "pool = 512"),
    ] {
        assert!(text.contains(from), "{from}");
        text = text.replace(from, to);
    }
    let file = dir.join("kinn.toml");
    fs::write(&file, text).unwrap();
    file
}

#[test]
fn train_kinn_killed_at_seeded_points_exports_what_an_uninterrupted_run_does() {
    let tmp = tempfile::tempdir().unwrap();
    let args = |root: &Path| -> Vec<String> {
        fs::create_dir_all(root).unwrap();
        let cfg = kinn_config(root);
        [
            "train",
            "kinn",
            "--config",
            path(&cfg),
            "--run-dir",
            path(&root.join("run")),
            "--models",
            path(&root.join("models")),
        ]
        .map(String::from)
        .to_vec()
    };
    let (killed, whole) = (tmp.path().join("job"), tmp.path().join("whole"));
    let took = whole_run_aside(&killed, &whole, &args);
    let bytes = (0, bytes_under(&whole));
    let points = kill_at_seeded_points(&|| args(&killed), &killed, bytes, 5, 0x6b1, &|| {});
    eprintln!("train kinn ({took:?} uninterrupted) killed at {points:?}");
    timed(&args(&killed));
    assert_same_tree(
        &whole,
        &killed,
        &format!("train kinn, killed at {points:?}"),
    );
}

const VISION: &str = r#"
name = "v"
[data]
dataset = "@/lab-vision"
[data.generate]
distribution = "lab"
kinds = "vision"
samples = 48
seed = 1
image_px = 32
rows_per_file = 8
[model]
width = 0.35
hidden = 16
[train]
epochs = 3
batch_size = 16
[export]
models = "@/models"
"#;

#[test]
fn train_vision_killed_at_seeded_points_exports_what_an_uninterrupted_run_does() {
    let tmp = tempfile::tempdir().unwrap();
    let args = |root: &Path| -> Vec<String> {
        fs::create_dir_all(root).unwrap();
        let cfg = root.join("vision.toml");
        fs::write(&cfg, VISION.replace('@', path(root))).unwrap();
        [
            "train",
            "vision",
            "--config",
            path(&cfg),
            "--run-dir",
            path(&root.join("run")),
        ]
        .map(String::from)
        .to_vec()
    };
    let (killed, whole) = (tmp.path().join("job"), tmp.path().join("whole"));
    let took = whole_run_aside(&killed, &whole, &args);
    let data = killed.join("lab-vision");
    let bytes = (0, bytes_under(&whole));
    let points = kill_at_seeded_points(&|| args(&killed), &killed, bytes, 5, 0x7151, &|| {
        // Killed or not, the dataset on disk is valid (or not started).
        if unbolt_datasets::Manifest::exists(&data) {
            unbolt_datasets::verify_dataset(&data).unwrap();
        }
    });
    eprintln!("train vision ({took:?} uninterrupted) killed at {points:?}");
    timed(&args(&killed));
    assert_same_tree(
        &whole,
        &killed,
        &format!("train vision, killed at {points:?}"),
    );
}

#[test]
fn relabel_killed_at_seeded_points_writes_what_an_uninterrupted_run_writes() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("runs/a");
    crate::relabel::line_run(tmp.path(), &logs, 43, 6);
    let args = |root: &Path| -> Vec<String> {
        [
            "relabel",
            "--logs",
            path(&logs),
            "--pool",
            path(&root.join("pool")),
            "--confirmed-rate",
            "1",
        ]
        .map(String::from)
        .to_vec()
    };
    let (killed, whole) = (tmp.path().join("job"), tmp.path().join("whole"));
    let took = whole_run_aside(&killed, &whole, &args);
    let pool = killed.join("pool");
    let bytes = (0, bytes_under(&whole));
    let points = kill_at_seeded_points(&|| args(&killed), &killed, bytes, 6, 0x4e1, &|| {
        if pool.join("manifest.json").exists() {
            unbolt_datasets::verify_dataset(&pool).unwrap();
        }
    });
    eprintln!("relabel ({took:?} uninterrupted) killed at {points:?}");
    timed(&args(&killed));
    let what = format!("relabel, killed at {points:?}");
    assert_same_tree_but(&whole, &killed, &what, &["pool/pool.json"]);
    // `pool.json`: every episode it lists is listed as the uninterrupted run lists it; one it
    // lacks (a kill between the manifest commit and `pool.json`, see
    // `relabel_killed_before_pool_json_lists_what_an_uninterrupted_run_lists`) is consumed
    // through a committed file's `source_runs`, so it is never relabelled twice.
    let episodes = |root: &Path| -> serde_json::Map<String, serde_json::Value> {
        let text = fs::read_to_string(root.join("pool/pool.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        v["episodes"].as_object().unwrap().clone()
    };
    let (want, got) = (episodes(&whole), episodes(&killed));
    let manifest = unbolt_datasets::verify_dataset(&pool).unwrap();
    let committed: Vec<&String> = manifest.files.iter().flat_map(|f| &f.source_runs).collect();
    for (sha, entry) in &want {
        match got.get(sha) {
            Some(e) => assert_eq!(e, entry, "{what}: pool.json entry {sha}"),
            None => assert!(
                committed.iter().any(|r| r.contains(sha.as_str())),
                "{what}: episode {sha} neither in pool.json nor in a committed file"
            ),
        }
    }
    assert!(got.keys().all(|k| want.contains_key(k)), "{what}");
    // And no row twice: every sample id once.
    let manifest = unbolt_datasets::verify_dataset(&pool).unwrap();
    let rows: u64 = manifest.files.iter().map(|f| f.rows).sum();
    let ids = crate::relabel::rows(&pool);
    assert_eq!(ids.len() as u64, rows, "a row is in the pool twice");
}

#[test]
fn gen_append_killed_at_seeded_points_and_completed_writes_what_an_uninterrupted_append_writes() {
    let tmp = tempfile::tempdir().unwrap();
    let gen_args = |dir: &Path, samples: u64, append: bool| -> Vec<String> {
        let mut a: Vec<String> = [
            "gen",
            "--distribution",
            "line",
            "--kind",
            "force",
            "--samples",
            &samples.to_string(),
            "--seed",
            "9",
            "--force-steps",
            "60",
            "--rows-per-file",
            "2",
            "--out",
            path(dir),
        ]
        .map(String::from)
        .to_vec();
        if append {
            a.push("--append".into());
        }
        a
    };
    let (killed, whole) = (tmp.path().join("job/d"), tmp.path().join("whole/d"));
    let (base, extra) = (8, 16);
    timed(&gen_args(&killed, base, false));
    let took = timed(&gen_args(&killed, extra, true));
    fs::create_dir_all(whole.parent().unwrap()).unwrap();
    fs::rename(&killed, &whole).unwrap();
    timed(&gen_args(&killed, base, false));
    // Each kill interrupts an append of the samples still missing; what it committed stays.
    let rows = |dir: &Path| -> u64 {
        unbolt_datasets::verify_dataset(dir)
            .unwrap()
            .files
            .iter()
            .map(|f| f.rows)
            .sum()
    };
    let bytes = (bytes_under(&killed), bytes_under(&whole));
    let points = kill_at_seeded_points(
        &|| gen_args(&killed, base + extra - rows(&killed), true),
        &killed,
        bytes,
        6,
        0xa99,
        // A killed append commits whole files only: a multiple of the rows per file.
        &|| assert_eq!(rows(&killed) % 2, 0),
    );
    let missing = base + extra - rows(&killed);
    if missing > 0 {
        timed(&gen_args(&killed, missing, true));
    }
    eprintln!("gen --append ({took:?} uninterrupted) killed at {points:?}");
    let compared = assert_same_tree(
        &whole,
        &killed,
        &format!("gen --append, killed at {points:?}"),
    );
    assert_eq!(
        compared,
        (base + extra) as usize / 2 + 1,
        "files and the manifest"
    );
    // Generator indices 0..24 once each.
    let force = unbolt_datasets::ForceDataset::open(&killed).unwrap();
    let indices: Vec<u64> = force
        .iter()
        .map(|s| s.generated.as_ref().unwrap().index)
        .collect();
    assert_eq!(indices, (0..base + extra).collect::<Vec<_>>());
}

/// Found by the kill points above, open: a relabel killed after its manifest commit and before
/// it wrote `pool.json` is completed by the next run (its rows are there once, its episodes
/// count as consumed through the committed files' `source_runs`), but the `pool.json` that run
/// writes does not list those episodes (nor their rows per rule), so it differs from the
/// uninterrupted run's. Ignored until `relabel/` rebuilds the lost entries.
#[test]
fn relabel_killed_before_pool_json_lists_what_an_uninterrupted_run_lists() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("runs/a");
    crate::relabel::line_run(tmp.path(), &logs, 43, 6);
    let (job, whole) = (tmp.path().join("job"), tmp.path().join("whole"));
    let args: Vec<String> = [
        "relabel",
        "--logs",
        path(&logs),
        "--pool",
        path(&job.join("pool")),
        "--confirmed-rate",
        "1",
    ]
    .map(String::from)
    .to_vec();
    timed(&args);
    copy_tree(&job, &whole);
    // What a kill between the manifest commit and `pool.json` leaves after a first relabel.
    fs::remove_file(job.join("pool/pool.json")).unwrap();
    timed(&args);
    assert_same_tree(&whole, &job, "relabel killed before pool.json");
}

/// Copies the tree under `from` to `to`.
fn copy_tree(from: &Path, to: &Path) {
    for (name, bytes) in tree(from) {
        let target = to.join(name);
        fs::create_dir_all(target.parent().unwrap()).unwrap();
        fs::write(target, bytes).unwrap();
    }
}

/// Found by the kill points above: a KINN run killed between its last epoch's model
/// checkpoint and that epoch's metrics row resumed after the checkpoint, never wrote the row,
/// and published the epoch before's loss in the card. The row now comes first, and a
/// checkpoint without its row (as that order left it) is trained again.
#[test]
fn train_kinn_killed_between_checkpoint_and_metrics_resumes_to_what_an_uninterrupted_run_does() {
    let tmp = tempfile::tempdir().unwrap();
    let (job, whole) = (tmp.path().join("job"), tmp.path().join("whole"));
    let args = kinn_job(&job);
    timed(&args);
    copy_tree(&job, &whole);
    // What a kill between the last checkpoint and its metrics row left.
    fs::remove_file(job.join("run/summary.json")).unwrap();
    fs::remove_dir_all(job.join("models")).unwrap();
    let metrics = job.join("run/metrics.csv");
    let text = fs::read_to_string(&metrics).unwrap();
    let kept: Vec<&str> = text.lines().collect();
    fs::write(&metrics, format!("{}\n", kept[..kept.len() - 1].join("\n"))).unwrap();
    timed(&args);
    assert_same_tree(
        &whole,
        &job,
        "train kinn killed before its last metrics row",
    );
}

/// Found by the kill points above: a KINN run killed after publishing its model, before
/// writing its summary, published it again as `v2` when restarted. It now finds its model by
/// its run tag.
#[test]
fn train_kinn_killed_after_publishing_does_not_publish_again() {
    let tmp = tempfile::tempdir().unwrap();
    let (job, whole) = (tmp.path().join("job"), tmp.path().join("whole"));
    let args = kinn_job(&job);
    timed(&args);
    copy_tree(&job, &whole);
    // What a kill between the publication and the run's summary leaves.
    fs::remove_file(job.join("run/summary.json")).unwrap();
    timed(&args);
    assert_same_tree(&whole, &job, "train kinn killed after publishing");
}

/// `train kinn` of the tiny config in `job`, its run and models there.
fn kinn_job(job: &Path) -> Vec<String> {
    fs::create_dir_all(job).unwrap();
    let cfg = kinn_config(job);
    [
        "train",
        "kinn",
        "--config",
        path(&cfg),
        "--run-dir",
        path(&job.join("run")),
        "--models",
        path(&job.join("models")),
    ]
    .map(String::from)
    .to_vec()
}

/// Found by the kill points above: a KINN run killed after its last checkpoint, before it
/// published, resumed with nothing left to train and reported its final loss as NaN, written
/// as `null`: the card differed from the uninterrupted run's and the finished run's summary
/// no longer read back ("invalid type: null, expected f64").
#[test]
fn train_kinn_resumed_after_its_last_epoch_publishes_what_an_uninterrupted_run_does() {
    let tmp = tempfile::tempdir().unwrap();
    let (job, whole) = (tmp.path().join("job"), tmp.path().join("whole"));
    let args = kinn_job(&job);
    timed(&args);
    copy_tree(&job, &whole);
    // What a kill between the last checkpoint and the publication leaves.
    fs::remove_file(job.join("run/summary.json")).unwrap();
    fs::remove_dir_all(job.join("models")).unwrap();
    timed(&args);
    assert_same_tree(&whole, &job, "train kinn resumed after its last epoch");
    // The finished run reads back: the same command answers with the published model.
    let again = ok(&unbolt(&strs(&args)));
    assert!(again.contains("kinn-sau-wbc/v1"), "{again}");
}
