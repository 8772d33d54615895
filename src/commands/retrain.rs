//! `unbolt retrain <network>`: incremental retraining on a relabelled pool, behind the
//! promotion gate.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use unbolt_predicates::{
    ExperimentConfig, Force, Modality, RetrainConfig, RetrainOutcome, RetrainRequest, TrainOptions,
    Vision,
};
use unbolt_sim::Simulator;

use crate::progress::SweepBar;

/// Networks that `unbolt retrain` can retrain.
#[derive(Debug, Subcommand)]
pub enum RetrainCommand {
    /// The vision network, on the pool's camera frames (experiments/retrain/vision*.toml).
    Vision(RetrainArgs),
    /// The force network, on the pool's force explorations (experiments/retrain/force*.toml).
    Force(RetrainArgs),
}

/// Arguments of `unbolt retrain vision|force`.
///
/// Starts from the model --from (its architecture, normalisation and weights), trains on the
/// pool's training rows mixed with a replay share of the model's original training data
/// ([replay] share rows per pool row) with a warm-up restart, calibrates the thresholds on the
/// pool's (and the replayed) validation rows, and publishes a candidate version that is not
/// current. The gate then scores the candidate and the current model, re-scored now, on the
/// held-out line dataset of [gate] and promotes the candidate only when no gated metric is worse
/// (within [gate] tolerance) and the primary one is better by [gate] min_improvement; either
/// way the decision is appended to models/<family>/promotions.jsonl. Exit status 0 whether
/// promoted or not (the JSON says which), 1 when a step fails.
#[derive(Debug, Args)]
pub struct RetrainArgs {
    /// The model to start from: models/<family> (its current version) or
    /// models/<family>/<version>. The candidate is published into the same family.
    #[arg(long)]
    from: PathBuf,
    /// The relabelled pool (`unbolt relabel --pool`): a pool directory, or the pool's Delta
    /// table (a path or a file:// / s3:// URL) read at its latest version, or at version N
    /// with an `@vN` suffix (the dataset reference a model card records).
    #[arg(long)]
    pool: PathBuf,
    /// The original dataset replayed beside the pool (default: [replay] dataset, else the
    /// dataset the model's card names).
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Retraining config (experiments/retrain/<network>[.smoke].toml).
    #[arg(long)]
    config: PathBuf,
    /// Run directory (default runs/retrain/<family>-<tag of everything it depends on>); rerun,
    /// an interrupted retrain resumes and a finished one is not trained again.
    #[arg(long)]
    run_dir: Option<PathBuf>,
}

/// Retrains one network.
pub fn run(cmd: &RetrainCommand) -> Result<ExitCode> {
    let outcome = match cmd {
        RetrainCommand::Vision(args) => retrain::<Vision>(args)?,
        RetrainCommand::Force(args) => retrain::<Force>(args)?,
    };
    println!("{}", serde_json::to_string_pretty(&outcome)?);
    Ok(ExitCode::SUCCESS)
}

/// Loads a retraining config and replaces its replay dataset by `replay` when given.
pub(crate) fn load_config(
    path: &std::path::Path,
    replay: Option<&PathBuf>,
) -> Result<RetrainConfig> {
    let mut cfg = RetrainConfig::load(path)?;
    if let Some(r) = replay {
        cfg.replay.dataset = Some(r.clone());
    }
    Ok(cfg)
}

/// Retrains and gates network `M` with a progress bar; logs the gate's decision.
pub(crate) fn retrain_with_bar<M: Modality>(
    request: &RetrainRequest<'_>,
) -> Result<RetrainOutcome> {
    let bar = SweepBar(crate::progress::bar(0, M::NAME));
    let options = TrainOptions {
        observer: &bar,
        generator: Some(&Simulator),
        stop_after_epochs: None,
    };
    let outcome =
        unbolt_predicates::retrain::<M>(request, &unbolt_predicates::Device::flex(), &options)
            .with_context(|| {
                format!(
                    "retraining {} from {} on {}",
                    M::NAME,
                    request.from.display(),
                    request.pool.display()
                )
            })?;
    bar.0.finish_and_clear();
    if let Some(d) = &outcome.decision {
        tracing::info!(
            "{} {}: {} ({})",
            d.family,
            d.candidate,
            if d.promoted { "promoted" } else { "rejected" },
            d.reason
        );
    }
    Ok(outcome)
}

fn retrain<M: Modality>(args: &RetrainArgs) -> Result<RetrainOutcome> {
    let cfg = load_config(&args.config, args.replay.as_ref())?;
    retrain_with_bar::<M>(&RetrainRequest {
        from: &args.from,
        pool: &args.pool,
        config: &cfg,
        run_dir: args.run_dir.as_deref(),
    })
}
