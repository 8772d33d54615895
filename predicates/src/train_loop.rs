//! The training loop both networks share: seeded initialisation, a seeded batch order per
//! epoch, Adam with warm-up and cosine decay, a metrics row per epoch, a checkpoint (model and
//! optimiser state) per epoch, and resumption from the newest checkpoint.
//!
//! Resuming gives the same weights as an uninterrupted run: the batch order of epoch e is a
//! function of (seed, e) alone, and the checkpoint holds the optimiser's moments.

use std::sync::Mutex;
use std::time::Instant;

use burn::grad_clipping::GradientClippingConfig;
use burn::optim::{
    AdamConfig, AdamWConfig, GradientsParams, ModuleOptimizer, decay::WeightDecayConfig,
};
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use rand::seq::SliceRandom;
use rand::{SeedableRng, rngs::StdRng};
use unbolt_store::{RunDir, write_atomic};

use crate::config::{OptimConfig, Optimiser};
use crate::error::{Error, Result};
use crate::observer::TrainOptions;

/// burn's flex backend keeps one process-wide random generator: initialisations that must be
/// reproducible take this lock around `seed` + `init`.
static INIT_LOCK: Mutex<()> = Mutex::new(());

/// Builds a module with `init` while the device's generator is seeded by `seed`, holding the
/// process-wide lock. burn initialises parameters lazily, on first use: every parameter is
/// touched here, in module order, so that the draws happen under the lock. Networks whose
/// weights are loaded next are built this way too, so that their (overwritten) draws never
/// fall inside another thread's seeded initialisation.
pub(crate) fn seeded_init<M: Module>(device: &Device, seed: u64, init: impl FnOnce() -> M) -> M {
    let _guard = INIT_LOCK
        .lock()
        .unwrap_or_else(|poison| poison.into_inner());
    device.seed(seed);
    let module = init();
    module.visit(&mut Materialise);
    module
}

/// Visits every float parameter, which initialises a lazy one.
struct Materialise;

impl burn::module::ModuleVisitor for Materialise {
    fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
        let _ = param.val();
    }
}

/// What a network task provides to the loop.
pub(crate) trait Task: Sync {
    /// The network.
    type Net: Module + Clone + Send;

    /// Number of training samples.
    fn train_len(&self) -> usize;

    /// An assembled training batch.
    type Batch: Send;

    /// The batch of the training samples at `indices`. `epoch_seed` is a function of the
    /// run's seed and the epoch, for seeded per-sample augmentation.
    fn batch(&self, indices: &[usize], epoch_seed: u64, device: &Device) -> Result<Self::Batch>;

    /// Loss of an assembled batch (a scalar, differentiable).
    fn loss(&self, net: &Self::Net, batch: &Self::Batch) -> Result<Tensor<1>>;

    /// Names of the validation metrics, in column order.
    fn metric_names(&self) -> Vec<String>;

    /// Validation metrics of an inference-mode network (`net.valid()`), in `metric_names`
    /// order.
    fn validate(&self, net: &Self::Net, device: &Device) -> Result<Vec<f64>>;
}

/// What the loop returns.
pub(crate) struct LoopOutcome<N> {
    /// The network after the last epoch run.
    pub net: N,
    /// Epochs completed in total.
    pub epochs_done: usize,
    /// Whether every configured epoch ran.
    pub complete: bool,
}

const MODEL_EXT: &str = "model.bpk";
const OPTIM_EXT: &str = "optim.bpk";

/// The optimiser `cfg` names, with its decay and gradient clipping.
pub(crate) fn optimiser(cfg: &OptimConfig) -> ModuleOptimizer {
    let clip = (cfg.grad_clip > 0.0).then_some(GradientClippingConfig::Norm(cfg.grad_clip as f32));
    match cfg.optimiser {
        Optimiser::Adam => {
            let mut adam = AdamConfig::new().with_grad_clipping(clip);
            if cfg.weight_decay > 0.0 {
                adam =
                    adam.with_weight_decay(Some(WeightDecayConfig::new(cfg.weight_decay as f32)));
            }
            adam.init()
        }
        Optimiser::Adamw => AdamWConfig::new()
            .with_weight_decay(cfg.weight_decay as f32)
            .with_grad_clipping(clip)
            .init(),
    }
}

fn checkpoint_err(path: &std::path::Path) -> impl FnOnce(burn::store::RecordError) -> Error {
    let path = path.to_path_buf();
    move |source| Error::Checkpoint { path, source }
}

/// The autodiff device a network trains on and the plain one it is validated on.
#[derive(Debug, Clone)]
pub(crate) struct Devices {
    /// With autodiff.
    pub train: Device,
    /// Without.
    pub eval: Device,
}

impl Devices {
    /// Both views of the caller's device.
    pub fn of(device: &Device) -> Self {
        Self {
            train: device.clone().autodiff(),
            eval: device.clone().without_autodiff(),
        }
    }
}

/// Trains `net` (freshly initialised or loaded by the caller) under `run`, resuming from the
/// run's newest checkpoint if it has one.
pub(crate) fn run<T: Task>(
    task: &T,
    mut net: T::Net,
    cfg: &OptimConfig,
    run: &RunDir,
    devices: &Devices,
    options: &TrainOptions<'_>,
) -> Result<LoopOutcome<T::Net>> {
    let device = &devices.train;
    let n = task.train_len();
    if n == 0 {
        return Err(Error::NotEnoughData {
            what: "training samples".into(),
            needed: 1,
            found: 0,
        });
    }
    let mut optim = optimiser(cfg);
    let mut header = vec!["epoch".to_string(), "lr".into(), "train_loss".into()];
    header.extend(task.metric_names());
    header.push("wall_s".into());

    let mut start_epoch = 0;
    let mut rows: Vec<Vec<f64>> = Vec::new();
    if let Some((epoch, model_path)) = run.latest_checkpoint(MODEL_EXT)? {
        let optim_path = run.checkpoint_path(epoch, OPTIM_EXT);
        let model_bytes = std::fs::read(&model_path).map_err(Error::io(&model_path))?;
        let optim_bytes = std::fs::read(&optim_path).map_err(Error::io(&optim_path))?;
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(model_bytes))
            .map_err(checkpoint_err(&model_path))?;
        net = net
            .try_load_record(record)
            .map_err(checkpoint_err(&model_path))?;
        optim = optim
            .from_bytes(Bytes::from_bytes_vec(optim_bytes))
            .map_err(checkpoint_err(&optim_path))?;
        start_epoch = epoch + 1;
        for (i, line) in run.metrics_rows()?.iter().take(start_epoch).enumerate() {
            let row: std::result::Result<Vec<f64>, _> =
                line.split(',').map(str::parse::<f64>).collect();
            rows.push(row.map_err(|source| Error::MetricsRow {
                path: run.path().join("metrics.csv"),
                row: i + 1,
                source,
            })?);
        }
        tracing::info!(epoch = start_epoch, run = %run.path().display(), "resuming");
    }

    let batches = n.div_ceil(cfg.batch_size);
    let last_epoch = options
        .stop_after_epochs
        .map_or(cfg.epochs, |s| s.min(cfg.epochs));
    options.observer.training_planned(
        (cfg.epochs * batches) as u64,
        (start_epoch * batches) as u64,
    );
    let started = Instant::now();
    let header = header.join(",");
    // Epoch e's validation runs on another thread while epoch e + 1 trains; its metrics row
    // and its checkpoint (the weights and optimiser state at the end of epoch e, serialised
    // then) are written together once it is done, so a checkpoint on disk always has its row
    // and a resumed run is the same as an uninterrupted one.
    net = std::thread::scope(|scope| -> Result<T::Net> {
        let mut net = net;
        let mut pending: Option<PendingEpoch<'_>> = None;
        for epoch in start_epoch..last_epoch {
            let epoch_seed = cfg.seed ^ 0x9e37_79b9_7f4a_7c15u64.wrapping_mul(epoch as u64 + 1);
            let mut order: Vec<usize> = (0..n).collect();
            order.shuffle(&mut StdRng::seed_from_u64(epoch_seed));
            let (epoch_net, loss_sum, lr) = run_epoch(
                task, net, &mut optim, cfg, &order, epoch, epoch_seed, device, options,
            )?;
            net = epoch_net;
            // `valid` folds the last BatchNorm running-statistics update into the shared
            // state; the checkpoint is taken after it, as a resumed run will see it.
            let valid = net.valid();
            let (model, optim_state) = checkpoint_bytes(run, epoch, &net, &optim)?;
            let eval = &devices.eval;
            let validation = scope.spawn(move || task.validate(&valid, eval));
            if let Some(done) = pending.take() {
                done.finish(task, run, &header, &mut rows, started, options)?;
            }
            pending = Some(PendingEpoch {
                epoch,
                lr,
                train_loss: loss_sum / n as f64,
                model,
                optim_state,
                validation,
            });
        }
        if let Some(done) = pending.take() {
            done.finish(task, run, &header, &mut rows, started, options)?;
        }
        Ok(net)
    })?;
    let epochs_done = last_epoch.max(start_epoch);
    Ok(LoopOutcome {
        net,
        epochs_done,
        complete: epochs_done >= cfg.epochs,
    })
}

/// One epoch of optimiser steps over the batches of `order`. The next batch is assembled on a
/// second thread while the current one trains (assembly — augmentation, tensor creation — is
/// off the critical path); each batch is a function of its indices and `epoch_seed` alone, so
/// the result is the same as assembling them in turn. Returns the network, the summed loss
/// (weighted by batch size) and the last learning rate.
#[allow(clippy::too_many_arguments)]
fn run_epoch<T: Task>(
    task: &T,
    mut net: T::Net,
    optim: &mut ModuleOptimizer,
    cfg: &OptimConfig,
    order: &[usize],
    epoch: usize,
    epoch_seed: u64,
    device: &Device,
    options: &TrainOptions<'_>,
) -> Result<(T::Net, f64, f64)> {
    let batches = order.len().div_ceil(cfg.batch_size);
    std::thread::scope(|scope| {
        // One batch ahead: enough to hide assembly behind a step, little memory.
        let (tx, rx) = std::sync::mpsc::sync_channel::<Result<(usize, T::Batch)>>(1);
        scope.spawn(move || {
            for chunk in order.chunks(cfg.batch_size) {
                let batch = task
                    .batch(chunk, epoch_seed, device)
                    .map(|b| (chunk.len(), b));
                // The receiver is gone when the epoch stopped early (an error).
                if tx.send(batch).is_err() {
                    break;
                }
            }
        });
        let mut loss_sum = 0.0;
        let mut lr = cfg.lr;
        for (b, batch) in rx.iter().enumerate() {
            let (len, batch) = batch?;
            lr = cfg.lr_at(epoch as f64 + b as f64 / batches as f64);
            let loss = task.loss(&net, &batch)?;
            let value: f64 = loss.clone().into_scalar::<f32>().into();
            if !value.is_finite() {
                return Err(Error::Diverged {
                    epoch,
                    batch: b,
                    loss: value,
                });
            }
            loss_sum += value * len as f64;
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optim.step(lr, net, grads);
            options.observer.step_done();
        }
        Ok((net, loss_sum, lr))
    })
}

/// The checkpoint of `epoch` as bytes: (model, optimiser state).
fn checkpoint_bytes<N: Module + Clone>(
    run: &RunDir,
    epoch: usize,
    net: &N,
    optim: &ModuleOptimizer,
) -> Result<(Vec<u8>, Vec<u8>)> {
    let model_path = run.checkpoint_path(epoch, MODEL_EXT);
    let optim_path = run.checkpoint_path(epoch, OPTIM_EXT);
    let model = net
        .clone()
        .into_record()
        .into_bytes()
        .map_err(checkpoint_err(&model_path))?;
    let opt = optim.into_bytes().map_err(checkpoint_err(&optim_path))?;
    Ok((model.to_vec(), opt.to_vec()))
}

/// A trained epoch whose validation is still running.
struct PendingEpoch<'scope> {
    epoch: usize,
    lr: f64,
    train_loss: f64,
    model: Vec<u8>,
    optim_state: Vec<u8>,
    validation: std::thread::ScopedJoinHandle<'scope, Result<Vec<f64>>>,
}

impl PendingEpoch<'_> {
    /// Waits for the validation, then writes the epoch's metrics row and its checkpoint (the
    /// optimiser state before the model: a model file is what marks the checkpoint as
    /// present).
    fn finish<T: Task>(
        self,
        task: &T,
        run: &RunDir,
        header: &str,
        rows: &mut Vec<Vec<f64>>,
        started: Instant,
        options: &TrainOptions<'_>,
    ) -> Result<()> {
        let epoch = self.epoch;
        let metrics = self
            .validation
            .join()
            .map_err(|_| Error::ValidationPanicked { epoch })??;
        let mut row = vec![epoch as f64, self.lr, self.train_loss];
        row.extend(&metrics);
        row.push(started.elapsed().as_secs_f64());
        let named: Vec<(String, f64)> = task.metric_names().into_iter().zip(metrics).collect();
        tracing::info!(
            epoch,
            train_loss = row[2],
            "{}",
            named
                .iter()
                .map(|(k, v)| format!("{k}={v:.4}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
        options.observer.epoch_done(epoch, &named);
        rows.push(row);
        let text_rows: Vec<String> = rows
            .iter()
            .map(|r| {
                r.iter()
                    .map(|v| format!("{v}"))
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect();
        // The row first: a row without its checkpoint is dropped and redone on resume, a
        // checkpoint without its row would leave a gap in metrics.csv.
        run.write_metrics(header, &text_rows)?;
        write_atomic(&run.checkpoint_path(epoch, OPTIM_EXT), &self.optim_state)?;
        write_atomic(&run.checkpoint_path(epoch, MODEL_EXT), &self.model)?;
        // Keep the newest two checkpoints: one to resume from, one in case it is torn.
        if epoch >= 2 {
            for ext in [MODEL_EXT, OPTIM_EXT] {
                let _ = std::fs::remove_file(run.checkpoint_path(epoch - 2, ext));
            }
        }
        Ok(())
    }
}
