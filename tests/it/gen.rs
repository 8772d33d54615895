//! End-to-end tests of `unbolt gen`: the files it writes, the manifest, reading the samples
//! back, appending, and the errors for damaged files and bad arguments.

use std::fs;

use unbolt_datasets::{
    Distribution, ForceDataset, Manifest, SampleKind, SplitFractions, VisionDataset,
};
use unbolt_sim::{generate_force_with, generate_vision_with};

use crate::common::{json, path, unbolt};

#[test]
fn gen_writes_a_dataset_that_reads_back_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("lab");
    let summary = json(&unbolt(&[
        "gen",
        "--distribution",
        "lab",
        "--samples",
        "9",
        "--out",
        path(&dir),
        "--seed",
        "3",
        "--image-px",
        "48",
        "--force-steps",
        "80",
        "--rows-per-file",
        "4",
        "--split",
        "train=0.6,val=0.2,test=0.2",
    ]));
    assert_eq!(summary["vision_rows"], 9);
    assert_eq!(summary["force_rows"], 9);
    // 9 rows at 4 per file: 3 files of each kind.
    assert_eq!(summary["files"], 6);

    let manifest = Manifest::read(&dir).unwrap();
    assert_eq!(summary["manifest_sha256"], manifest.sha256());
    let mut on_disk: Vec<String> = fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".parquet"))
        .collect();
    on_disk.sort();
    let mut listed: Vec<String> = manifest.files.iter().map(|f| f.path.clone()).collect();
    listed.sort();
    assert_eq!(on_disk, listed);
    for f in &manifest.files {
        assert_eq!(
            unbolt_store::sha256_file(&dir.join(&f.path)).unwrap(),
            f.sha256
        );
        assert_eq!(f.source, "synthetic:lab");
        assert!(f.source_runs.is_empty());
    }

    let splits: SplitFractions = "train=0.6,val=0.2,test=0.2".parse().unwrap();
    let vision = VisionDataset::open(&dir).unwrap();
    assert_eq!(vision.len(), 9);
    for (i, s) in vision.iter().enumerate() {
        assert_eq!(
            *s,
            generate_vision_with(Distribution::Lab, 3, i as u64, 48, &splits)
        );
        assert_eq!(s.image.width, 48);
    }
    let force = ForceDataset::open(&dir).unwrap();
    for (i, s) in force.iter().enumerate() {
        assert_eq!(
            *s,
            generate_force_with(Distribution::Lab, 3, i as u64, 80, &splits)
        );
    }

    // Appending adds files and continues the indices; the first files are untouched.
    let first_hashes: Vec<String> = manifest.files.iter().map(|f| f.sha256.clone()).collect();
    let summary = json(&unbolt(&[
        "gen",
        "--distribution",
        "lab",
        "--samples",
        "2",
        "--out",
        path(&dir),
        "--seed",
        "3",
        "--image-px",
        "48",
        "--force-steps",
        "80",
        "--kind",
        "vision",
        "--append",
        "--split",
        "train=0.6,val=0.2,test=0.2",
    ]));
    assert_eq!(summary["vision_rows"], 11);
    assert_eq!(summary["force_rows"], 9);
    let appended = Manifest::read(&dir).unwrap();
    let hashes: Vec<String> = appended.files.iter().map(|f| f.sha256.clone()).collect();
    assert_eq!(&hashes[..first_hashes.len()], &first_hashes[..]);
    let last = appended.files_of(SampleKind::Vision).last().unwrap();
    assert_eq!(last.generator.unwrap().first_index, 9);
}

#[test]
fn a_damaged_file_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("line");
    json(&unbolt(&[
        "gen",
        "--distribution",
        "line",
        "--samples",
        "3",
        "--out",
        path(&dir),
        "--kind",
        "force",
        "--force-steps",
        "80",
    ]));
    let manifest = Manifest::read(&dir).unwrap();
    let name = &manifest.files[0].path;
    let file = dir.join(name);
    let bytes = fs::read(&file).unwrap();
    fs::write(&file, &bytes[..bytes.len() - 10]).unwrap();
    let err = ForceDataset::open(&dir).unwrap_err().to_string();
    assert!(
        err.contains(name.as_str()) && err.contains("truncated"),
        "{err}"
    );
    // Appending to a damaged dataset still works (old files are not rewritten), but gen refuses
    // to create a second dataset in the same place.
    let out = unbolt(&[
        "gen",
        "--distribution",
        "line",
        "--samples",
        "1",
        "--out",
        path(&dir),
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("already exists"), "{stderr}");
}

#[test]
fn bad_arguments_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("x");
    for (flag, value, expect) in [
        ("--split", "train=0.8,val=0.3", "sum to 1"),
        ("--distribution", "moon", "invalid value"),
        ("--image-px", "4", "image_px"),
    ] {
        let mut args = vec![
            "gen",
            "--distribution",
            "lab",
            "--samples",
            "1",
            "--out",
            path(&dir),
        ];
        if flag == "--distribution" {
            args[2] = value;
        } else {
            args.extend([flag, value]);
        }
        let out = unbolt(&args);
        assert!(!out.status.success(), "{flag} {value} accepted");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(expect), "{flag} {value}: {stderr}");
    }
    assert!(!dir.join("manifest.json").exists());
}

/// Every file of a directory but the lock, with its bytes.
fn dataset_files(dir: &std::path::Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    fs::read_dir(dir)
        .expect("the dataset directory lists")
        .map(|e| e.expect("a directory entry reads"))
        .filter(|e| e.file_name() != ".lock")
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                fs::read(e.path()).expect("a dataset file reads"),
            )
        })
        .collect()
}

/// The manifest's revision, 0 while there is none (or it cannot be read yet).
fn revision(dir: &std::path::Path) -> u64 {
    Manifest::read(dir).map_or(0, |m| m.revision)
}

/// Starts `unbolt` with `args` and kills it (SIGKILL) once the dataset in `dir` has reached
/// manifest revision `at_revision`, `extra_ms` later (or when it exits by itself).
fn kill_at(args: &[String], dir: &std::path::Path, at_revision: u64, extra_ms: u64) {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_unbolt"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start unbolt gen");
    while revision(dir) < at_revision {
        if child.try_wait().expect("poll unbolt gen").is_some() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    std::thread::sleep(std::time::Duration::from_millis(extra_ms));
    let _ = child.kill();
    child.wait().expect("wait");
}

/// A seeded sequence (an LCG) of kill points.
fn next(state: &mut u64) -> u64 {
    *state = state
        .wrapping_mul(6_364_136_223_846_793_005)
        .wrapping_add(1_442_695_040_888_963_407);
    *state >> 33
}

#[test]
fn gen_killed_at_seeded_points_and_run_again_writes_what_an_uninterrupted_run_writes() {
    let tmp = tempfile::tempdir().unwrap();
    // The same directory name: the manifest records it.
    let (whole, killed) = (tmp.path().join("whole/lab"), tmp.path().join("killed/lab"));
    let args = |out: &std::path::Path, extra: &[&str]| -> Vec<String> {
        let samples = if extra.is_empty() { "24" } else { "6" };
        let mut a: Vec<String> = [
            "gen",
            "--distribution",
            "line",
            "--samples",
            samples,
            "--seed",
            "8",
            "--image-px",
            "32",
            "--force-steps",
            "60",
            "--rows-per-file",
            "2",
            "--out",
            path(out),
        ]
        .map(String::from)
        .to_vec();
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    fn strs(a: &[String]) -> Vec<&str> {
        a.iter().map(String::as_str).collect()
    }
    json(&unbolt(&strs(&args(&whole, &[]))));
    // 24 samples of each kind at 2 per file: 24 files, 24 manifest revisions. Kills: one
    // before the first manifest, then at seeded revisions (each run resumes the last).
    let files = Manifest::read(&whole).unwrap().files.len() as u64;
    assert_eq!(files, 24);
    let mut state = 0x6e9;
    let mut points = vec![(0, next(&mut state) % 40)];
    let mut at = 0;
    for _ in 0..4 {
        at += 1 + next(&mut state) % (files / 5);
        points.push((at, next(&mut state) % 15));
    }
    for &(at_revision, extra_ms) in &points {
        kill_at(&args(&killed, &[]), &killed, at_revision, extra_ms);
        // Killed or not, what is on disk is a valid dataset (or none yet).
        if Manifest::exists(&killed) {
            unbolt_datasets::verify_dataset(&killed).unwrap();
        }
    }
    let resumed = json(&unbolt(&strs(&args(&killed, &[]))));
    let (a, b) = (dataset_files(&killed), dataset_files(&whole));
    let differing: Vec<&String> = a
        .keys()
        .chain(b.keys())
        .filter(|k| a.get(*k) != b.get(*k))
        .collect();
    assert!(
        differing.is_empty(),
        "kill points (revision, ms) {points:?}: {differing:?} differ"
    );
    assert_eq!(
        resumed["manifest_sha256"],
        Manifest::read(&whole).unwrap().sha256()
    );

    // `--append` after a kill: the killed append leaves a valid dataset, and appending again
    // continues its indices (no sample twice, none skipped).
    let extra = ["--append", "--kind", "force"];
    kill_at(&args(&killed, &extra), &killed, files + 1, 5);
    unbolt_datasets::verify_dataset(&killed).unwrap();
    json(&unbolt(&strs(&args(&killed, &extra))));
    let m = unbolt_datasets::verify_dataset(&killed).unwrap();
    let force = ForceDataset::open(&killed).unwrap();
    let indices: Vec<u64> = force
        .iter()
        .map(|s| s.generated.as_ref().unwrap().index)
        .collect();
    assert_eq!(indices, (0..indices.len() as u64).collect::<Vec<_>>());
    assert!(
        (24 + 6..=24 + 12).contains(&indices.len()),
        "{}",
        indices.len()
    );
    assert_eq!(m.rows(SampleKind::Vision), 24);
    let names: Vec<String> = dataset_files(&killed).into_keys().collect();
    assert!(
        names.iter().all(|n| !n.starts_with('.') || n == ".lock"),
        "{names:?}"
    );
    let listed: Vec<&str> = m.files.iter().map(|f| f.path.as_str()).collect();
    assert_eq!(names.len(), listed.len() + 1, "{names:?}");
}
