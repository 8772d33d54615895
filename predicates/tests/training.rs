//! Public-API tests of training at smoke size: export, seeding, resumption, incremental
//! training and the finished-run rule.

use std::path::Path;

use unbolt_datasets::{Distribution, GenKinds, GenSpec, write_dataset};
use unbolt_predicates::{
    Architecture, DataConfig, ExperimentConfig, ForceBatcher, ForceConfig, LoopOptions, ModelCard,
    VisionConfig, WEIGHTS_FILE, train_force, train_vision,
};

fn dataset(dir: &Path, kinds: GenKinds, samples: u64) {
    let spec = GenSpec {
        distribution: Distribution::Lab,
        kinds,
        samples,
        seed: 3,
        image_px: 32,
        force_steps: 60,
        ..GenSpec::default()
    };
    write_dataset(dir, &spec, &|_| {}).expect("the smoke dataset is written");
}

fn vision_config(data: &Path, models: &Path) -> VisionConfig {
    let mut c = VisionConfig::parse(
        "[model]\nwidth = 0.25\nhidden = 16\n[train]\nepochs = 3\nbatch_size = 8\nseed = 11\n",
        Path::new("test.toml"),
    )
    .expect("the test config parses");
    c.data = DataConfig {
        dataset: data.to_path_buf(),
        ..DataConfig::default()
    };
    c.export.models = models.to_path_buf();
    c
}

fn force_config(data: &Path, models: &Path) -> ForceConfig {
    let mut c = ForceConfig::parse(
        "[model]\npool = 4\nlstm_hidden = 8\nhidden = 8\n[train]\nepochs = 3\nbatch_size = 8\n",
        Path::new("test.toml"),
    )
    .expect("the test config parses");
    c.data = DataConfig {
        dataset: data.to_path_buf(),
        ..DataConfig::default()
    };
    c.export.models = models.to_path_buf();
    c
}

/// SHA-256 of the exported weights (compared instead of the bytes, to keep failures short).
fn weights(model_dir: &Path) -> String {
    unbolt_datasets::sha256_file(&model_dir.join(WEIGHTS_FILE)).expect("the weights exist")
}

#[test]
fn vision_training_is_seeded_resumable_and_exports_a_card() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data, GenKinds::Vision, 48);
    let cfg = vision_config(&data, &tmp.path().join("models-a"));

    let a = train_vision(&cfg, &tmp.path().join("run-a"), &LoopOptions::default()).unwrap();
    assert!(a.complete);
    let dir_a = a.model_dir.clone().unwrap();
    let card = ModelCard::read(&dir_a.join("card.json")).unwrap();
    assert_eq!(card.family, "vision");
    assert_eq!(card.version, "v1");
    assert!(matches!(card.architecture, Architecture::Vision(_)));
    for p in [
        "pattern",
        "target_aim",
        "target_rust",
        "target_clear",
        "complete_recognize",
    ] {
        assert!(card.thresholds.contains_key(p), "{p}");
        let tau = card.thresholds[p];
        assert!((0.0..=1.0).contains(&tau), "{p}: {tau}");
    }
    assert_eq!(card.residual_covariance.matrix.len(), 6);
    let csv = std::fs::read_to_string(tmp.path().join("run-a/metrics.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 3,
        "header + one row per epoch:\n{csv}"
    );

    // Same config and seed, another run directory: identical weights.
    let mut cfg_b = cfg.clone();
    cfg_b.export.models = tmp.path().join("models-b");
    let b = train_vision(&cfg_b, &tmp.path().join("run-b"), &LoopOptions::default()).unwrap();
    assert_eq!(weights(&dir_a), weights(b.model_dir.as_ref().unwrap()));

    // Interrupted after one epoch, then resumed: the same weights as without interruption.
    let mut cfg_c = cfg.clone();
    cfg_c.export.models = tmp.path().join("models-c");
    let stop = LoopOptions {
        stop_after_epochs: Some(1),
        ..LoopOptions::default()
    };
    let c1 = train_vision(&cfg_c, &tmp.path().join("run-c"), &stop).unwrap();
    assert!(!c1.complete);
    assert_eq!(c1.epochs, 1);
    let c2 = train_vision(&cfg_c, &tmp.path().join("run-c"), &LoopOptions::default()).unwrap();
    assert!(c2.complete);
    assert_eq!(weights(&dir_a), weights(c2.model_dir.as_ref().unwrap()));

    // A finished run is not trained again (nor modified): same summary back.
    let again = train_vision(&cfg_c, &tmp.path().join("run-c"), &LoopOptions::default()).unwrap();
    assert_eq!(again.model_dir, c2.model_dir);

    // Another seed gives other weights.
    let mut cfg_d = cfg.clone();
    cfg_d.train.seed = 12;
    cfg_d.export.models = tmp.path().join("models-d");
    let d = train_vision(&cfg_d, &tmp.path().join("run-d"), &LoopOptions::default()).unwrap();
    assert_ne!(weights(&dir_a), weights(d.model_dir.as_ref().unwrap()));

    // Incremental training from the first model: a new version that names its parent.
    let mut cfg_e = cfg.clone();
    cfg_e.init_from = Some(dir_a.clone());
    cfg_e.train.epochs = 1;
    let e = train_vision(&cfg_e, &tmp.path().join("run-e"), &LoopOptions::default()).unwrap();
    let e_dir = e.model_dir.unwrap();
    assert!(e_dir.ends_with("models-a/vision/v2"), "{}", e_dir.display());
    let card_e = ModelCard::read(&e_dir.join("card.json")).unwrap();
    assert_eq!(card_e.init_from.as_deref(), Some(dir_a.to_str().unwrap()));
    assert_eq!(card_e.normalisation, card.normalisation);
}

#[test]
fn a_run_directory_refuses_another_config() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data, GenKinds::Force, 40);
    let cfg = force_config(&data, &tmp.path().join("models"));
    let stop = LoopOptions {
        stop_after_epochs: Some(1),
        ..LoopOptions::default()
    };
    train_force(&cfg, &tmp.path().join("run"), &stop).unwrap();
    let mut other = cfg.clone();
    other.train.lr *= 2.0;
    let err = train_force(&other, &tmp.path().join("run"), &LoopOptions::default()).unwrap_err();
    assert!(err.to_string().contains("different configuration"), "{err}");
}

#[test]
fn force_training_is_seeded_and_resumable() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data, GenKinds::Force, 48);
    let cfg = force_config(&data, &tmp.path().join("models-a"));
    let a = train_force(&cfg, &tmp.path().join("run-a"), &LoopOptions::default()).unwrap();
    let dir_a = a.model_dir.unwrap();
    let card = ModelCard::read(&dir_a.join("card.json")).unwrap();
    assert!(matches!(card.architecture, Architecture::Force(_)));
    assert!(card.thresholds.contains_key("clamped"));
    assert!(card.thresholds.contains_key("disassembled"));

    let mut cfg_b = cfg.clone();
    cfg_b.export.models = tmp.path().join("models-b");
    let stop = LoopOptions {
        stop_after_epochs: Some(2),
        ..LoopOptions::default()
    };
    assert!(
        !train_force(&cfg_b, &tmp.path().join("run-b"), &stop)
            .unwrap()
            .complete
    );
    let b = train_force(&cfg_b, &tmp.path().join("run-b"), &LoopOptions::default()).unwrap();
    let csv =
        |run: &str| std::fs::read_to_string(tmp.path().join(run).join("metrics.csv")).unwrap();
    let strip = |t: String| {
        t.lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(csv("run-a")), strip(csv("run-b")));
    assert_eq!(weights(&dir_a), weights(b.model_dir.as_ref().unwrap()));

    let mut cfg_c = cfg.clone();
    cfg_c.init_from = Some(dir_a.clone());
    cfg_c.train.epochs = 1;
    let c = train_force(&cfg_c, &tmp.path().join("run-c"), &LoopOptions::default()).unwrap();
    assert!(c.model_dir.unwrap().ends_with("force/v2"));
}

#[test]
fn burn_data_loaders_read_the_dataset_files() {
    use burn::data::dataloader::DataLoaderBuilder;
    use burn::tensor::Device;
    use unbolt_datasets::{ForceSample, SampleSet};
    use unbolt_predicates::{BurnDataset, ForceNormalisation};

    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data, GenKinds::Force, 20);
    let set = SampleSet::<ForceSample>::open(&data).unwrap();
    let refs: Vec<&ForceSample> = set.iter().collect();
    let norm = ForceNormalisation::measure(&refs, 3, 5).unwrap();
    let steps = norm.steps();
    let loader = DataLoaderBuilder::new(ForceBatcher { norm })
        .batch_size(8)
        .set_device(Device::flex())
        .build(BurnDataset(set.clone()));
    let mut seen = 0;
    for batch in loader.iter() {
        // The loader's own error (a dataset row it could not read), then the batcher's.
        let batch = batch.unwrap().unwrap();
        let [b, t, c] = batch.wrench.dims();
        assert_eq!((t, c), (steps, 6));
        seen += b;
    }
    // Every row of the Parquet files, once.
    assert_eq!(seen, set.len());
}
