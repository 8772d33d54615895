//! Resource faults: a disk that fills up while `gen`, `relabel` and a model's publication
//! write, and a model store made read-only. Each gives a non-zero exit with one error line
//! naming the file and the cause, no panic, and leaves what was there before valid: the
//! dataset or pool verifies with every row it had, the published model reads back with its
//! weights' hash, `current` is unchanged and no new version is visible.
//!
//! The full disk is a small tmpfs mounted for the test; where `mount` is refused (no
//! privilege) the full-disk tests say so and check nothing. Read-only is that tmpfs remounted
//! read-only (root ignores permission bits), or, where mounting is refused, the store's write
//! bits removed.

#![allow(clippy::unwrap_used)]

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::common::{ok, path, text, unbolt};
use crate::crash::tree;

/// A tmpfs mounted at a directory for the life of the value.
struct SmallDisk {
    dir: PathBuf,
}

impl SmallDisk {
    /// Mounts a tmpfs of `size` (`"2m"`) at `dir`; `None`, with the reason printed, where
    /// mounting is not allowed here.
    fn mount(dir: &Path, size: &str) -> Option<SmallDisk> {
        fs::create_dir_all(dir).unwrap();
        let out = Command::new("mount")
            .args([
                "-t",
                "tmpfs",
                "-o",
                &format!("size={size}"),
                "tmpfs",
                path(dir),
            ])
            .output();
        match out {
            Ok(o) if o.status.success() => Some(SmallDisk {
                dir: dir.to_path_buf(),
            }),
            Ok(o) => {
                eprintln!(
                    "skipped: cannot mount a tmpfs for the full disk: {}",
                    text(&o.stderr).trim()
                );
                None
            }
            Err(e) => {
                eprintln!("skipped: no `mount` command: {e}");
                None
            }
        }
    }

    /// Fills the disk up to `free` bytes short of full, with a file that stays.
    fn fill_leaving(&self, free: u64) {
        let filler = self.dir.join("filler");
        let mut f = fs::File::create(&filler).unwrap();
        let chunk = vec![0u8; 64 * 1024];
        let mut written = 0u64;
        loop {
            match f.write(&chunk) {
                Ok(0) => break,
                Ok(n) => written += n as u64,
                Err(_) => break,
            }
        }
        drop(f);
        // tmpfs counts whole pages: give back `free` rounded up to one.
        let keep = written.saturating_sub(free.div_ceil(4096) * 4096);
        fs::OpenOptions::new()
            .write(true)
            .open(&filler)
            .unwrap()
            .set_len(keep)
            .unwrap();
    }

    /// Makes the disk read-only (a remount: root ignores permission bits).
    fn read_only(&self) {
        let out = Command::new("mount")
            .args(["-o", "remount,ro", path(&self.dir)])
            .output()
            .unwrap();
        assert!(out.status.success(), "remount: {}", text(&out.stderr));
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount")
            .args(["-l", path(&self.dir)])
            .output();
    }
}

/// Asserts that `out` failed with one error line (no panic) containing every one of `needles`;
/// returns the line.
fn refused_with(out: &Output, needles: &[&str]) -> String {
    let err = text(&out.stderr);
    assert!(!out.status.success(), "it succeeded: {err}");
    assert!(!err.contains("panicked"), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    for n in needles {
        assert!(lines[0].contains(n), "{n:?} not in: {err}");
    }
    lines[0].to_string()
}

/// The rows of every file of the dataset in `dir`, verified against its manifest.
fn verified_rows(dir: &Path) -> u64 {
    unbolt_datasets::verify_dataset(dir)
        .unwrap()
        .files
        .iter()
        .map(|f| f.rows)
        .sum()
}

fn gen_args(out: &Path, samples: u64, append: bool) -> Vec<String> {
    let mut a: Vec<String> = [
        "gen",
        "--distribution",
        "lab",
        "--kind",
        "vision",
        "--samples",
        &samples.to_string(),
        "--image-px",
        "32",
        "--rows-per-file",
        "4",
        "--seed",
        "3",
        "--out",
        path(out),
    ]
    .map(String::from)
    .to_vec();
    if append {
        a.push("--append".into());
    }
    a
}

fn run(args: &[String]) -> Output {
    unbolt(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

#[test]
fn gen_on_a_full_disk_is_refused_clearly_and_the_dataset_stays_valid() {
    let tmp = tempfile::tempdir().unwrap();
    let Some(disk) = SmallDisk::mount(&tmp.path().join("disk"), "4m") else {
        return;
    };
    let data = disk.dir.join("lab");
    ok(&run(&gen_args(&data, 8, false)));
    let before = tree(&data);
    // Room for about one more file of four 32 px images (with depth), not for forty.
    let file = before
        .iter()
        .find(|(k, _)| k.ends_with(".parquet"))
        .map(|(_, v)| v.len() as u64)
        .unwrap();
    disk.fill_leaving(file * 3 / 2);
    let out = run(&gen_args(&data, 40, true));
    let line = refused_with(&out, &["lab", "No space left on device"]);
    eprintln!("gen, full disk: {line}");
    // Every file committed before the disk filled is there and whole; nothing else is.
    let rows = verified_rows(&data);
    assert!(
        (8..48).contains(&rows) && rows.is_multiple_of(4),
        "{rows} rows"
    );
    let after = tree(&data);
    for (name, bytes) in &before {
        if name != "manifest.json" && !name.ends_with(".lock") {
            assert_eq!(after.get(name), Some(bytes), "{name} changed");
        }
    }
    assert!(after.keys().all(|k| !k.ends_with(".tmp")), "{after:?}");
}

#[test]
fn relabel_on_a_full_disk_is_refused_clearly_and_the_pool_keeps_its_rows() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("runs/a"), tmp.path().join("runs/b"));
    crate::relabel::line_run(tmp.path(), &a, 21, 5);
    crate::relabel::line_run(tmp.path(), &b, 22, 5);
    let Some(disk) = SmallDisk::mount(&tmp.path().join("disk"), "8m") else {
        return;
    };
    let pool = disk.dir.join("pool");
    let relabel = |logs: &Path, pool: &Path| {
        unbolt(&[
            "relabel",
            "--logs",
            path(logs),
            "--pool",
            path(pool),
            "--confirmed-rate",
            "1",
        ])
    };
    ok(&relabel(&a, &pool));
    let rows = crate::relabel::rows(&pool);
    assert!(!rows.is_empty());
    // The second run's logs add rows (to a pool on an ordinary disk).
    let elsewhere = tmp.path().join("pool-b");
    ok(&relabel(&b, &elsewhere));
    assert!(!crate::relabel::rows(&elsewhere).is_empty());
    disk.fill_leaving(2048);
    let line = refused_with(&relabel(&b, &pool), &["pool", "No space left on device"]);
    eprintln!("relabel, full disk: {line}");
    verified_rows(&pool);
    assert_eq!(crate::relabel::rows(&pool), rows, "the pool's rows changed");
}

fn kinn_args(root: &Path, models: &Path, run: &str) -> Vec<String> {
    let cfg = root.join("kinn.toml");
    if !cfg.exists() {
        let smoke = fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/experiments/kinn/sau-wbc.smoke.toml"
        ))
        .unwrap();
        let tiny = smoke
            .replace("epochs = 2", "epochs = 1")
            .replace("steps_per_epoch = 40", "steps_per_epoch = 5")
            .replace("batch = 256", "batch = 32")
            .replace("validation = 512", "validation = 32")
            .replace("normalisation_fit = 2048", "normalisation_fit = 128")
            .replace("pool = 4096", "pool = 256");
        fs::write(&cfg, tiny).unwrap();
    }
    [
        "train",
        "kinn",
        "--config",
        path(&cfg),
        "--run-dir",
        path(&root.join(run)),
        "--models",
        path(models),
    ]
    .map(String::from)
    .to_vec()
}

/// The published model of `models` reads back with its weights' hash, and is `current`.
fn assert_model_intact(models: &Path, before: &std::collections::BTreeMap<String, Vec<u8>>) {
    let store = unbolt_store::ModelStore::new(models);
    assert_eq!(store.versions("kinn-sau-wbc").unwrap(), ["v1"]);
    let dir = models.join("kinn-sau-wbc/v1");
    let card = unbolt_cards::Card::<unbolt_cards::kinn::KinnCard>::read(&dir).unwrap();
    let weights = fs::read(dir.join("model.safetensors")).unwrap();
    assert_eq!(
        card.header.weights_sha256,
        unbolt_store::sha256_hex(&weights)
    );
    let after = tree(models);
    for (name, bytes) in before {
        if !name.ends_with(".lock") {
            assert_eq!(after.get(name), Some(bytes), "{name} changed");
        }
    }
}

#[test]
fn publishing_a_model_on_a_full_disk_is_refused_clearly_and_the_store_stays_valid() {
    let tmp = tempfile::tempdir().unwrap();
    let Some(disk) = SmallDisk::mount(&tmp.path().join("disk"), "2m") else {
        return;
    };
    let models = disk.dir.join("models");
    ok(&run(&kinn_args(tmp.path(), &models, "run-1")));
    let before = tree(&models);
    disk.fill_leaving(4096);
    let line = refused_with(
        &run(&kinn_args(tmp.path(), &models, "run-2")),
        &["models", "No space left on device"],
    );
    eprintln!("train kinn, full disk: {line}");
    assert_model_intact(&models, &before);
}

#[test]
fn publishing_into_a_read_only_model_store_is_refused_clearly() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    let disk = SmallDisk::mount(&tmp.path().join("disk"), "2m");
    let models = tmp.path().join("disk/models");
    ok(&run(&kinn_args(tmp.path(), &models, "run-1")));
    let before = tree(&models);
    let chmod = |mode: u32| {
        for dir in [
            models.join("kinn-sau-wbc/v1"),
            models.join("kinn-sau-wbc"),
            models.clone(),
        ] {
            fs::set_permissions(&dir, fs::Permissions::from_mode(mode)).unwrap();
        }
    };
    match &disk {
        Some(disk) => disk.read_only(),
        None => {
            chmod(0o555);
            if fs::write(models.join("probe"), b"").is_ok() {
                chmod(0o755);
                eprintln!("skipped: permission bits are ignored here and mounting is refused");
                return;
            }
        }
    }
    let out = run(&kinn_args(tmp.path(), &models, "run-2"));
    let cause = if disk.is_some() {
        "Read-only file system"
    } else {
        "Permission denied"
    };
    let line = refused_with(&out, &["models", cause]);
    eprintln!("train kinn, read-only store: {line}");
    assert_model_intact(&models, &before);
    if disk.is_none() {
        chmod(0o755);
    }
}
