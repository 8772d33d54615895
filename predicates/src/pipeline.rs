//! The one trainer of both networks: train a [`Modality`] under a run directory, calibrate its
//! predicates on the validation split, publish it into the model store with its card; load a
//! published model back; evaluate a model on samples.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::json;
use unbolt_cards::{
    Card, DatasetRef, PoseMeasurement, PredicateHeads, ResidualCovariance, WEIGHTS_FILE,
};
use unbolt_datasets::SampleSet;
use unbolt_store::{ModelStore, RunDir, RunState};

use crate::config::{ExperimentConfig, NetworkConfig};
use crate::data::{Splits, open_dataset, splits};
use crate::error::{Error, Result};
use crate::export::{load_safetensors, safetensors_bytes, tensor_layout};
use crate::metrics::{PredicateScores, calibrate};
use crate::modality::{
    ArchInit, Figures, Modality, Predictor, constant_predictor, observable_labels,
};
use crate::observer::TrainOptions;
use crate::train_loop::{self, Devices, Task, seeded_init};

/// What a finished (or interrupted) training run reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// The run directory.
    pub run_dir: PathBuf,
    /// The exported model directory (absent if the run was interrupted).
    pub model_dir: Option<PathBuf>,
    /// Epochs completed.
    pub epochs: usize,
    /// Whether every configured epoch ran.
    pub complete: bool,
    /// Wall time of this invocation (s).
    pub wall_s: f64,
    /// Final metrics (validation and test), as in the card.
    pub metrics: serde_json::Value,
}

impl RunSummary {
    /// The exported model directory, or an error naming the run that exported none.
    pub fn model(&self) -> Result<&Path> {
        self.model_dir.as_deref().ok_or_else(|| Error::NoModel {
            run_dir: self.run_dir.clone(),
        })
    }
}

/// Predictions of a model on some samples and its accuracy on them.
#[derive(Debug, Clone)]
pub struct Evaluation<M: Modality> {
    /// One prediction per sample, in order.
    pub predictions: Vec<M::Prediction>,
    /// The figures against the samples' labels.
    pub eval: M::Eval,
}

/// Runs `predictor` on `samples` and compares the predictions with their labels.
pub fn evaluate<M: Modality>(
    predictor: &Predictor<M>,
    samples: &[&M::Sample],
) -> Result<Evaluation<M>> {
    let predictions = predictor.predict(samples)?;
    let eval = M::eval(samples, &predictions);
    Ok(Evaluation { predictions, eval })
}

/// Loads a published model (`models/<family>/<version>`) for inference on `device`: the card,
/// checked against its format and kind, and the weights, checked against the card's SHA-256.
pub fn load<M: Modality>(dir: &Path, device: &Device) -> Result<(Card<M::Body>, Predictor<M>)> {
    let (card, weights) = Card::<M::Body>::read_with_weights(dir)?;
    let (arch, norm, _) = M::parts_of(&card.body);
    let device = device.clone().without_autodiff();
    let net = seeded_init(&device, 0, || arch.init(&device));
    let net = load_safetensors(net, weights, &dir.join(WEIGHTS_FILE))?;
    let predictor = Predictor {
        net,
        arch: arch.clone(),
        norm: norm.clone(),
        device,
    };
    Ok((card, predictor))
}

/// Provenance of the first sample of a training split: the scenes its network knows.
pub(crate) fn training_provenance<M: Modality>(train: &SampleSet<M::Sample>) -> Option<String> {
    train.sample(0).and_then(M::provenance).map(str::to_string)
}

/// Trains the network of `cfg` under the run directory `run_dir` on `device` (the caller's
/// choice; training runs on its autodiff view), resuming an interrupted run, then calibrates
/// the thresholds on the validation split, measures the test split, and publishes the model
/// into `cfg.export.models` (promoted to `current` if `export.promote`). A finished run is
/// not trained again: its summary comes back.
pub fn train_and_publish<M: Modality>(
    cfg: &M::Config,
    run_dir: &Path,
    device: &Device,
    options: &TrainOptions<'_>,
) -> Result<RunSummary> {
    let started = Instant::now();
    let (run, state) = RunDir::open(run_dir, &cfg.to_toml()?)?;
    if state == RunState::Finished {
        tracing::info!(run = %run_dir.display(), "already finished; not modified");
        return serde_json::from_value(run.summary()?).map_err(|source| Error::Summary {
            path: run_dir.join("summary.json"),
            source,
        });
    }
    // The model to start from is checked before any data is opened or generated.
    let previous = read_init::<M>(cfg)?;
    let set = open_dataset::<M::Sample>(cfg.data(), options.generator)?;
    let parts = splits(&set, cfg.data());
    let dataset = dataset_ref(&set, &parts);
    train_prepared::<M>(
        cfg, previous, &run, parts, dataset, device, options, started,
    )
}

/// The model a config starts from: its weights' path, its card and the weights.
pub(crate) type InitModel<M> = (PathBuf, Card<<M as Modality>::Body>, Vec<u8>);

/// Reads the model `cfg.init_from()` names, if any; an error names it.
pub(crate) fn read_init<M: Modality>(cfg: &M::Config) -> Result<Option<InitModel<M>>> {
    cfg.init_from()
        .map(|dir| {
            let (card, weights) =
                Card::<M::Body>::read_with_weights(dir).map_err(|e| Error::InitFrom {
                    path: dir.to_path_buf(),
                    source: Box::new(e.into()),
                })?;
            Ok((dir.join(WEIGHTS_FILE), card, weights))
        })
        .transpose()
}

/// What a model is trained, calibrated and measured on: the splits and the record of where
/// they came from.
pub(crate) struct Prepared<S> {
    /// Train, validation and test samples.
    pub splits: Splits<S>,
    /// The card's record of the data.
    pub dataset: DatasetRef,
}

/// The card's record of a dataset cut into `parts`.
pub(crate) fn dataset_ref<S>(set: &SampleSet<S>, parts: &Splits<S>) -> DatasetRef
where
    S: unbolt_datasets::DatasetSample,
{
    DatasetRef {
        dir: set
            .dir()
            .map(|d| d.display().to_string())
            .unwrap_or_default(),
        manifest_sha256: set.manifest_sha256().to_string(),
        train: parts.train.len(),
        val: parts.val.len(),
        test: parts.test.len(),
    }
}

/// Trains the network of `cfg` on prepared splits under an opened, unfinished run (from
/// `previous`, the model `cfg.init_from()` names, when set), then calibrates and publishes it: the part of
/// [`train_and_publish`] that does not care where the samples came from.
#[allow(clippy::too_many_arguments)]
pub(crate) fn train_prepared<M: Modality>(
    cfg: &M::Config,
    previous: Option<InitModel<M>>,
    run: &RunDir,
    parts: Splits<M::Sample>,
    dataset: DatasetRef,
    device: &Device,
    options: &TrainOptions<'_>,
    started: Instant,
) -> Result<RunSummary> {
    let run_dir = run.path();
    let devices = Devices::of(device);
    let (arch, norm) = match &previous {
        Some((_, card, _)) => {
            let (arch, norm, _) = M::parts_of(&card.body);
            (arch.clone(), norm.clone())
        }
        None => M::design(cfg, &parts.train.iter().collect::<Vec<_>>())?,
    };
    let mut net = seeded_init(&devices.train, cfg.optim().seed, || {
        arch.init(&devices.train)
    });
    if let Some((path, _, weights)) = previous {
        net = load_safetensors(net, weights, &path)?;
    }
    let task = ModalityTask::<M> {
        cfg,
        train: &parts.train,
        val: &parts.val,
        arch: &arch,
        norm: &norm,
    };
    let outcome = train_loop::run(&task, net, cfg.optim(), run, &devices, options)?;
    let mut summary = RunSummary {
        run_dir: run_dir.to_path_buf(),
        model_dir: None,
        epochs: outcome.epochs_done,
        complete: false,
        wall_s: 0.0,
        metrics: json!({}),
    };
    if outcome.complete {
        let predictor = Predictor::<M> {
            net: outcome.net.valid(),
            arch,
            norm,
            device: devices.eval.clone(),
        };
        let prepared = Prepared {
            splits: parts,
            dataset,
        };
        let run_tag = run_tag(run, &prepared.dataset.manifest_sha256)?;
        let store = ModelStore::new(&cfg.export().models);
        let family = cfg.export().family_or(M::NAME).to_string();
        // A run killed after it published but before it finished finds its model in the store
        // and does not publish a second one.
        let (model_dir, metrics) = match published_by(&store, &family, &run_tag)? {
            Some(found) => found,
            None => calibrate_and_publish(cfg, &prepared, &predictor, &run_tag)?,
        };
        summary.model_dir = Some(model_dir);
        summary.complete = true;
        summary.metrics = metrics;
    }
    summary.wall_s = started.elapsed().as_secs_f64();
    if summary.complete {
        run.finish(&serde_json::to_value(&summary).map_err(Error::serialise("the run summary"))?)?;
    }
    Ok(summary)
}

/// Calibrates the trained network's thresholds on the validation split, measures the
/// validation and test splits, and publishes it with its card. Returns the model directory
/// and the metrics.
fn calibrate_and_publish<M: Modality>(
    cfg: &M::Config,
    prepared: &Prepared<M::Sample>,
    predictor: &Predictor<M>,
    run_tag: &str,
) -> Result<(PathBuf, serde_json::Value)> {
    let parts = &prepared.splits;
    let train: Vec<&M::Sample> = parts.train.iter().collect();
    let val: Vec<&M::Sample> = parts.val.iter().collect();
    let test: Vec<&M::Sample> = parts.test.iter().collect();
    let context = M::context(predictor, &train)?;
    let familiar = training_provenance::<M>(&parts.train);
    let val_eval = evaluate(predictor, &val)?;
    let test_eval = evaluate(predictor, &test)?;
    let scores = |samples: &[&M::Sample], e: &Evaluation<M>| -> PredicateScores {
        M::scores(&context, samples, &e.predictions, familiar.as_deref())
    };
    let (thresholds, calibration) = calibrate(&scores(&val, &val_eval), cfg.thresholds())?;
    let baseline = constant_predictor::<M>(&train);
    let metrics = json!({
        "val": val_eval.eval,
        "test": test_eval.eval,
        "test_predicates": scores(&test, &test_eval).report(&thresholds)?,
        "test_constant_baseline": baseline.errors(&observable_labels::<M>(&test)),
        "run_tag": run_tag,
    });
    let (residual_covariance, pose_measurement) = pose_noise::<M>(&val, &val_eval.predictions)?;
    let heads = PredicateHeads {
        thresholds,
        calibration,
        residual_covariance,
        pose_measurement: Some(pose_measurement),
    };
    let body = M::body(predictor, tensor_layout(M::TENSOR_NOTES), heads, context);
    let config = serde_json::to_value(cfg).map_err(Error::serialise("the config"))?;
    let export = cfg.export();
    let mut card = Card::new(
        export.family_or(M::NAME),
        body,
        config,
        metrics.clone(),
        Some(prepared.dataset.clone()),
    );
    card.header.init_from = cfg.init_from().map(|p| p.display().to_string());
    let store = ModelStore::new(&export.models);
    let (model_dir, card) = card.publish(&store, &safetensors_bytes(&predictor.net)?)?;
    if export.promote {
        let header = &card.header;
        store.promote(
            &header.family,
            &header.version,
            "export.promote: promoted when published",
            metrics["test"].clone(),
        )?;
    }
    Ok((model_dir, metrics))
}

/// The identity of a run's config, code and data, as its published model records it
/// (`metrics.run_tag`).
fn run_tag(run: &RunDir, manifest_sha256: &str) -> Result<String> {
    let path = run.path().join("config.toml");
    let text = std::fs::read_to_string(&path).map_err(Error::io(&path))?;
    Ok(RunDir::tag(&format!("{text}\n{manifest_sha256}")))
}

/// The model a run with `tag` already published into `family`, with its metrics.
fn published_by(
    store: &ModelStore,
    family: &str,
    tag: &str,
) -> Result<Option<(PathBuf, serde_json::Value)>> {
    for version in store.versions(family)?.iter().rev() {
        let dir = store.version_dir(family, version);
        let path = dir.join(unbolt_cards::CARD_FILE);
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        let Ok(card) = serde_json::from_str::<serde_json::Value>(&text) else {
            continue;
        };
        let metrics = &card["header"]["metrics"];
        if metrics["run_tag"] == tag {
            tracing::info!(model = %dir.display(), "this run already published it");
            return Ok(Some((dir, metrics.clone())));
        }
    }
    Ok(None)
}

/// The noise of a network's pose estimate over some samples, as its Kalman sensor uses it:
/// the residual covariance, and the estimate as a linear measurement of the truth.
fn pose_noise<M: Modality>(
    samples: &[&M::Sample],
    predictions: &[M::Prediction],
) -> Result<(ResidualCovariance, PoseMeasurement)> {
    const COMPONENTS: [&str; 6] = ["x", "y", "z", "tilt_x", "tilt_y", "yaw"];
    let (estimates, truths): (Vec<Vec<f64>>, Vec<Vec<f64>>) = samples
        .iter()
        .zip(predictions)
        .filter_map(|(s, p)| M::residual(s, p))
        .map(|(estimate, truth)| (estimate.to_vec(), truth.to_vec()))
        .unzip();
    let covariance = ResidualCovariance {
        components: COMPONENTS.map(String::from).to_vec(),
        matrix: unbolt_cards::residual_covariance(&estimates, &truths)?,
        samples: estimates.len(),
    };
    let measurement = PoseMeasurement::fit(&COMPONENTS, &estimates, &truths)?;
    Ok((covariance, measurement))
}

/// What the training loop needs of a modality.
struct ModalityTask<'a, M: Modality> {
    cfg: &'a M::Config,
    train: &'a SampleSet<M::Sample>,
    val: &'a SampleSet<M::Sample>,
    arch: &'a M::Arch,
    norm: &'a M::Norm,
}

impl<M: Modality> Task for ModalityTask<'_, M> {
    type Net = M::Net;

    fn train_len(&self) -> usize {
        self.train.len()
    }

    type Batch = M::Batch;

    fn batch(&self, indices: &[usize], epoch_seed: u64, device: &Device) -> Result<M::Batch> {
        let batch = indices
            .iter()
            .map(|&i| {
                self.train
                    .sample(i)
                    .map(|s| (i, s))
                    .ok_or_else(|| Error::NotEnoughData {
                        what: "training sample index".into(),
                        needed: i + 1,
                        found: self.train.len(),
                    })
            })
            .collect::<Result<Vec<_>>>()?;
        M::batch(self.norm, self.cfg, &batch, epoch_seed, device)
    }

    fn loss(&self, net: &M::Net, batch: &M::Batch) -> Result<Tensor<1>> {
        M::batch_loss(net, self.arch, self.cfg, batch)
    }

    fn metric_names(&self) -> Vec<String> {
        let mut names = ["val_pos_rmse_mm", "val_ori_rmse_deg", "val_yaw_rmse_deg"]
            .map(String::from)
            .to_vec();
        names.extend(M::ACCURACIES.map(|a| format!("val_{a}_acc")));
        names
    }

    fn validate(&self, net: &M::Net, device: &Device) -> Result<Vec<f64>> {
        let predictor = Predictor::<M> {
            net: net.clone(),
            arch: self.arch.clone(),
            norm: self.norm.clone(),
            device: device.clone(),
        };
        let samples: Vec<&M::Sample> = self.val.iter().collect();
        let e = evaluate(&predictor, &samples)?.eval;
        let pose = e.pose();
        let mut row = vec![
            pose.position_rmse_mm,
            pose.orientation_rmse_deg,
            pose.yaw_rmse_deg,
        ];
        row.extend(e.accuracies());
        Ok(row)
    }
}
