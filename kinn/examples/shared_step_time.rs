//! Times the training step of the paper's single network for both robots (`train_shared`) at
//! the sizes of `experiments/kinn/sau-wbc.toml` (the MAU config given the SAU's network and
//! schedule), beside one network for the SAU alone at the same batch, and prints the time of
//! one full-budget run that follows. Smaller pools and validation sets keep the set-up short;
//! the step (gather from the pool, forward, both losses, backward, Adam) is as in a full run.
//!
//! `cargo run --release --example shared_step_time -- [steps]` (default 300)

use std::path::Path;
use std::time::Instant;

use unbolt_kinn::{
    Device, KinnConfig, TrainObserver, paper_formulation, time_training_steps, train_shared,
};

/// Records when every step ended.
struct Stamps(Vec<Instant>);
impl TrainObserver for Stamps {
    fn step(&mut self, _step: usize, _total: usize) {
        self.0.push(Instant::now());
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: usize = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 300,
    };
    let experiments = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/kinn");
    let sau = paper_formulation(&KinnConfig::from_file(&experiments.join("sau-wbc.toml"))?);
    let mut mau = paper_formulation(&KinnConfig::from_file(&experiments.join("mau-wbc.toml"))?);
    let full_steps = sau.train.total_steps();
    mau.model.hidden = sau.model.hidden.clone();
    mau.train = sau.train.clone();
    let (mut sau_t, mut mau_t) = (sau.clone(), mau.clone());
    for c in [&mut sau_t, &mut mau_t] {
        c.train.epochs = 1;
        c.train.steps_per_epoch = steps;
        c.train.pool = 20_000;
        c.train.validation = 256;
    }
    let device = Device::flex();
    let tmp = std::env::temp_dir().join(format!("shared-step-time-{}", std::process::id()));
    let mut stamps = Stamps(Vec::with_capacity(steps));
    let trained = train_shared(&sau_t, &mau_t, &tmp, &device, &mut stamps)?;
    std::fs::remove_dir_all(&tmp)?;
    // The first 20 steps warm up; the rest are the steady state.
    let dt: Vec<f64> = stamps
        .0
        .windows(2)
        .skip(20)
        .map(|w| (w[1] - w[0]).as_secs_f64())
        .collect();
    let mean = dt.iter().sum::<f64>() / dt.len() as f64;
    println!(
        "shared network {:?} ({} parameters), batch {} ({} SAU + {} MAU): {} timed steps, \
         median {:.2} ms, mean {:.2} ms per step",
        sau.model.hidden,
        trained.summary.parameters,
        sau.train.batch,
        trained.summary.sau_batch,
        trained.summary.mau_batch,
        dt.len(),
        median(dt.clone()) * 1e3,
        mean * 1e3
    );
    println!(
        "full budget ({} epochs x {} steps = {full_steps} steps): {:.1} min of steps at the mean \
         (target sampling and per-epoch validation not included)",
        sau.train.epochs,
        sau.train.steps_per_epoch,
        mean * full_steps as f64 / 60.0
    );
    let single = time_training_steps(&sau_t, &device, 20, steps.saturating_sub(20).max(1))?;
    let single_mean = single.step_s.iter().sum::<f64>() / single.step_s.len() as f64;
    let assemble = single.assemble_s.iter().sum::<f64>() / single.assemble_s.len() as f64;
    println!(
        "one network for the SAU alone ({} parameters), batch {}: median {:.2} ms, mean {:.2} ms \
         per step (+ {:.3} ms assembling its batch)",
        single.parameters,
        single.batch,
        median(single.step_s.clone()) * 1e3,
        single_mean * 1e3,
        assemble * 1e3
    );
    Ok(())
}
