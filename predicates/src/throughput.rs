//! The training step of a network timed as the trainer runs it, for `unbolt bench train`: the
//! same data, design, seeded initialisation, batch assembly, loss and Adam step as
//! [`train_and_publish`](crate::train_and_publish), one batch at a time.

use burn::optim::GradientsParams;
use burn::prelude::*;
use unbolt_store::{StepTimes, time_steps};

use crate::config::NetworkConfig;
use crate::data::{open_dataset, splits};
use crate::error::{Error, Result};
use crate::modality::{ArchInit, Modality};
use crate::observer::TrainOptions;
use crate::train_loop::{Devices, optimiser, seeded_init};

/// Times `warmup` untimed and then `repeats` timed training steps of `cfg`'s network on
/// `device` (autodiff is enabled here): the assembly of one batch of the configured size from
/// the training split (augmentation included) and, apart, one Adam step on an assembled batch
/// at the configured peak learning rate. The dataset is opened (or generated) as the trainer
/// does.
pub fn time_training_steps<M: Modality>(
    cfg: &M::Config,
    device: &Device,
    options: &TrainOptions<'_>,
    warmup: usize,
    repeats: usize,
) -> Result<StepTimes> {
    let set = open_dataset::<M::Sample>(cfg.data(), options.generator)?;
    let parts = splits(&set, cfg.data());
    let train: Vec<&M::Sample> = parts.train.iter().collect();
    let optim_cfg = cfg.optim();
    let size = optim_cfg.batch_size;
    if train.len() < size {
        return Err(Error::NotEnoughData {
            what: format!("training samples for one batch of {}", M::NAME),
            needed: size,
            found: train.len(),
        });
    }
    let devices = Devices::of(device);
    let (arch, norm) = M::design(cfg, &train)?;
    let items: Vec<(usize, &M::Sample)> = train.iter().copied().take(size).enumerate().collect();
    let (assemble_s, _) = time_steps(warmup, repeats, 0u64, |epoch_seed| {
        M::batch(&norm, cfg, &items, epoch_seed, &devices.train)?;
        Ok::<_, Error>(epoch_seed + 1)
    })?;
    let batch = M::batch(&norm, cfg, &items, optim_cfg.seed, &devices.train)?;
    let net = seeded_init(&devices.train, optim_cfg.seed, || arch.init(&devices.train));
    let parameters = net.num_params();
    let mut optim = optimiser(optim_cfg);
    let (step_s, _) = time_steps(warmup, repeats, net, |net| {
        let loss = M::batch_loss(&net, &arch, cfg, &batch)?;
        let value: f64 = loss.clone().into_scalar::<f32>().into();
        if !value.is_finite() {
            return Err(Error::Diverged {
                epoch: 0,
                batch: 0,
                loss: value,
            });
        }
        let grads = GradientsParams::from_grads(loss.backward(), &net);
        Ok(optim.step(optim_cfg.lr, net, grads))
    })?;
    Ok(StepTimes {
        parameters,
        batch: size,
        train_samples: train.len(),
        assemble_s,
        step_s,
    })
}
