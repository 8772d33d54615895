//! Public-API tests of the dataset files: write, read back, regenerate, append, and refuse
//! damaged files with an error naming them.

use std::fs;
use std::path::Path;

use unbolt_datasets::{
    Distribution, Error, ForceDataset, GenKinds, GenSpec, Manifest, SampleKind, Split,
    SplitFractions, VisionDataset, append_samples, verify_dataset,
};
use unbolt_sim::{
    ForceParams, VisionParams, append_generated, generate_force_with, generate_vision_with,
    render_vision, simulate_force, write_dataset,
};
use unbolt_store::sha256_hex;

fn spec(samples: u64) -> GenSpec {
    GenSpec {
        distribution: Distribution::Line,
        kinds: GenKinds::Both,
        samples,
        seed: 11,
        image_px: 48,
        force_steps: 80,
        rows_per_file: 5,
        ..GenSpec::default()
    }
}

fn write(dir: &Path, samples: u64) -> Manifest {
    write_dataset(dir, &spec(samples), &|_| {}).expect("dataset written")
}

#[test]
fn written_dataset_reads_back_as_the_generated_samples() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    let manifest = write(&dir, 12);
    // 12 rows at 5 per file: 3 files of each kind.
    assert_eq!(manifest.files.len(), 6);
    assert_eq!(manifest.rows(SampleKind::Vision), 12);
    assert_eq!(manifest.rows(SampleKind::Force), 12);
    for f in &manifest.files {
        let bytes = fs::read(dir.join(&f.path)).unwrap();
        assert_eq!(bytes.len() as u64, f.bytes);
        assert_eq!(sha256_hex(&bytes), f.sha256);
    }
    assert_eq!(Manifest::read(&dir).unwrap(), manifest);

    let vision = VisionDataset::open(&dir).unwrap();
    assert_eq!(vision.len(), 12);
    assert_eq!(vision.manifest_sha256(), manifest.sha256());
    let s = &spec(12);
    for (i, got) in vision.iter().enumerate() {
        let want = generate_vision_with(s.distribution, s.seed, i as u64, s.image_px, &s.splits);
        assert_eq!(*got, want, "vision sample {i}");
    }
    let force = ForceDataset::open(&dir).unwrap();
    for (i, got) in force.iter().enumerate() {
        let want = generate_force_with(s.distribution, s.seed, i as u64, s.force_steps, &s.splits);
        assert_eq!(*got, want, "force sample {i}");
    }
    let counts = manifest.split_counts(SampleKind::Vision);
    assert_eq!(vision.split(Split::Train).len() as u64, counts.train);
    assert_eq!(vision.split(Split::Val).len() as u64, counts.val);
    assert!(
        vision
            .split(Split::Train)
            .iter()
            .all(|v| v.split == Split::Train)
    );
    assert_eq!(vision.take(4).len(), 4);
    assert_eq!(
        vision.subset(&[3, 1, 99]).get(0).unwrap().sample_id,
        vision.get(3).unwrap().sample_id
    );
    verify_dataset(&dir).unwrap();
}

#[test]
fn stored_parameters_regenerate_identical_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    write(&dir, 6);
    for sample in VisionDataset::open(&dir).unwrap().iter() {
        let params = VisionParams::of_sample(sample).unwrap().unwrap();
        let (image, depth, labels) = render_vision(&params).unwrap();
        assert_eq!(image.to_png().unwrap(), sample.image.to_png().unwrap());
        assert!(depth.is_some());
        assert_eq!(depth, sample.depth);
        assert_eq!(labels, sample.labels);
    }
    for sample in ForceDataset::open(&dir).unwrap().iter() {
        let params = ForceParams::of_sample(sample).unwrap().unwrap();
        let (wrench, labels) = simulate_force(&params).unwrap();
        assert_eq!(wrench, sample.wrench);
        assert_eq!(labels, sample.labels);
    }
    // The same specification written again gives byte-identical files.
    let again = tmp.path().join("again");
    let a = Manifest::read(&dir).unwrap();
    let b = write(&again, 6);
    let hashes = |m: &Manifest| m.files.iter().map(|f| f.sha256.clone()).collect::<Vec<_>>();
    assert_eq!(hashes(&a), hashes(&b));
}

#[test]
fn append_continues_indices_and_keeps_splits() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    write(&dir, 7);
    let before = VisionDataset::open(&dir).unwrap();
    let m = append_generated(&dir, &spec(4), &|_| {}).unwrap();
    assert_eq!(m.rows(SampleKind::Vision), 11);
    assert!(m.revision > Manifest::new("x").revision);
    let after = VisionDataset::open(&dir).unwrap();
    assert_eq!(after.len(), 11);
    // Old samples are untouched and keep their split; the new ones continue the indices.
    for (a, b) in before.iter().zip(after.iter()) {
        assert_eq!(a, b);
    }
    let last = after.get(10).unwrap();
    assert_eq!(last.generated.as_ref().unwrap().index, 10);
    // A second dataset in the same directory is refused.
    assert!(matches!(
        write_dataset(&dir, &spec(1), &|_| {}),
        Err(Error::Exists { .. })
    ));
    // Samples from elsewhere (relabelled) go in as their own files.
    let mut relabelled: Vec<_> = after.iter().take(2).cloned().collect();
    for (k, s) in relabelled.iter_mut().enumerate() {
        s.sample_id = format!("relabel-{k}");
        s.source = "relabel".to_string();
        s.labels.aligned = !s.labels.aligned;
        s.generated = None;
    }
    let m = append_samples(&dir, &relabelled, "relabel", &["run-7".to_string()], 100).unwrap();
    let last_file = m.files.last().unwrap();
    assert_eq!(last_file.source_runs, vec!["run-7".to_string()]);
    assert!(last_file.generator.is_none());
    let all = VisionDataset::open(&dir).unwrap();
    assert_eq!(all.len(), 13);
    assert_eq!(all.get(12).unwrap().generated, None);
}

fn first_file(dir: &Path, kind: SampleKind) -> std::path::PathBuf {
    let m = Manifest::read(dir).expect("manifest");
    dir.join(&m.files_of(kind).next().expect("a file of the kind").path)
}

#[test]
fn damaged_files_are_errors_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    write(&dir, 5);
    let file = first_file(&dir, SampleKind::Vision);
    let name = file.file_name().unwrap().to_string_lossy().into_owned();
    let original = fs::read(&file).unwrap();

    // One flipped byte: hash mismatch.
    let mut flipped = original.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x40;
    fs::write(&file, &flipped).unwrap();
    let err = VisionDataset::open(&dir).unwrap_err();
    assert!(matches!(err, Error::HashMismatch { .. }), "{err}");
    assert!(err.to_string().contains(&name), "{err}");
    assert!(verify_dataset(&dir).is_err());

    // Truncated.
    fs::write(&file, &original[..original.len() / 3]).unwrap();
    let err = VisionDataset::open(&dir).unwrap_err();
    assert!(
        err.to_string().contains(&name) && err.to_string().contains("truncated"),
        "{err}"
    );

    // A force file where a vision file belongs (hash updated so only the schema is wrong).
    let force_bytes = fs::read(first_file(&dir, SampleKind::Force)).unwrap();
    fs::write(&file, &force_bytes).unwrap();
    let mut m = Manifest::read(&dir).unwrap();
    let entry = m.files.iter_mut().find(|f| f.path == name).unwrap();
    entry.bytes = force_bytes.len() as u64;
    entry.sha256 = sha256_hex(&force_bytes);
    m.write(&dir).unwrap();
    let err = VisionDataset::open(&dir).unwrap_err();
    assert!(matches!(err, Error::Schema { .. }), "{err}");
    assert!(err.to_string().contains(&name), "{err}");

    // Not Parquet at all.
    let junk = b"definitely not parquet".to_vec();
    fs::write(&file, &junk).unwrap();
    let entry = m.files.iter_mut().find(|f| f.path == name).unwrap();
    entry.bytes = junk.len() as u64;
    entry.sha256 = sha256_hex(&junk);
    m.write(&dir).unwrap();
    let err = VisionDataset::open(&dir).unwrap_err();
    assert!(matches!(err, Error::Parquet { .. }), "{err}");
    assert!(err.to_string().contains(&name), "{err}");

    // A missing file.
    fs::remove_file(&file).unwrap();
    let err = VisionDataset::open(&dir).unwrap_err();
    assert!(err.to_string().contains(&name), "{err}");

    // A broken manifest.
    fs::write(Manifest::path(&dir), b"{ \"format\": ").unwrap();
    let err = VisionDataset::open(&dir).unwrap_err();
    assert!(err.to_string().contains("manifest.json"), "{err}");
}

#[test]
fn writers_refuse_non_finite_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("set");
    let mut s = generate_force_with(Distribution::Lab, 1, 0, 80, &SplitFractions::default());
    s.labels.misalignment.dx_m = f64::NAN;
    let err = append_samples(&dir, &[s.clone()], "test", &[], 10).unwrap_err();
    assert!(err.to_string().contains(&s.sample_id), "{err}");
    assert!(!Manifest::exists(&dir));
    s.labels.misalignment.dx_m = 0.0;
    append_samples(&dir, &[s], "test", &[], 10).unwrap();
    assert!(matches!(
        VisionDataset::open(&dir),
        Err(Error::NoSuchKind { .. })
    ));
}

/// Every file of a dataset directory but its lock (which records its holder), with its bytes.
fn files(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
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

#[test]
fn an_interrupted_generation_run_again_writes_what_an_uninterrupted_one_writes() {
    let tmp = tempfile::tempdir().unwrap();
    let (whole, cut) = (tmp.path().join("whole"), tmp.path().join("cut"));
    let full = write(&whole, 12);
    write(&cut, 12);
    // What a kill after the third file's rename, before its manifest, leaves: the manifest of
    // two files, the third file under its final name and a temporary file of the next write.
    let mut two = full.clone();
    two.files.truncate(2);
    two.revision = 2;
    two.write(&cut).unwrap();
    fs::write(cut.join(".vision-00003.parquet.999.0.tmp"), b"half a file").unwrap();
    let resumed = write(&cut, 12);
    assert_eq!(resumed, full);
    assert_eq!(files(&cut), files(&whole));
    // Run again when finished: nothing changes.
    let again = write(&cut, 12);
    assert_eq!(again, full);
    assert_eq!(files(&cut), files(&whole));
    // Another request over it is refused, and leaves it as it was.
    for other in [
        spec(13),
        GenSpec {
            seed: 12,
            ..spec(12)
        },
        GenSpec {
            rows_per_file: 4,
            ..spec(12)
        },
        GenSpec {
            kinds: GenKinds::Force,
            ..spec(12)
        },
        GenSpec {
            image_px: 32,
            ..spec(12)
        },
    ] {
        assert!(
            matches!(
                write_dataset(&cut, &other, &|_| {}),
                Err(Error::Exists { .. })
            ),
            "{other:?}"
        );
        assert_eq!(files(&cut), files(&whole));
    }
}
