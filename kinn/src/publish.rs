//! Train one KINN config and publish the model: the run directory (resumed when interrupted,
//! reused when finished by the same code), then `models/kinn-<scenario>/<version>/`.

use std::path::{Path, PathBuf};

use burn::tensor::Device;
use serde::{Deserialize, Serialize};
use unbolt_cards::kinn::weights_to_safetensors;
use unbolt_store::{ModelStore, RunDir, RunState};

use crate::config::KinnConfig;
use crate::error::{Error, Result};
use crate::export::model_card;
use crate::training::{TrainObserver, TrainOutcome, TrainSummary, train};

/// What [`train_and_publish`] produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Published {
    /// The training summary.
    pub summary: TrainSummary,
    /// The published model version's directory.
    pub model_dir: PathBuf,
    /// Its version (`v3`).
    pub model_version: String,
    /// Whether the run had already finished and nothing was trained.
    #[serde(skip)]
    pub reused: bool,
}

/// Trains `cfg` in `run_dir` and publishes the model into `store`. An interrupted run
/// resumes; a finished run (of the same config and code) is not trained again and its
/// published model is returned. Training stopped by the observer is an error naming the run.
pub fn train_and_publish(
    cfg: &KinnConfig,
    run_dir: &Path,
    store: &ModelStore,
    device: &Device,
    observer: &mut dyn TrainObserver,
) -> Result<Published> {
    let text = cfg.to_toml()?;
    let (run, state) = RunDir::open(run_dir, &text)?;
    if state == RunState::Finished {
        let summary_path = run_dir.join("summary.json");
        let mut published: Published =
            serde_json::from_value(run.summary()?).map_err(|e| Error::Model {
                path: summary_path,
                reason: format!("not a published KINN run: {e}"),
            })?;
        published.reused = true;
        tracing::info!(
            "{} already finished (model {}); start a new run directory to train again",
            run_dir.display(),
            published.model_dir.display()
        );
        return Ok(published);
    }
    if state == RunState::Resumable {
        tracing::info!("resuming {}", run_dir.display());
    }
    let trained = match train(&run, cfg, device, observer)? {
        TrainOutcome::Finished(t) => t,
        TrainOutcome::Interrupted { epochs_done } => {
            return Err(Error::Interrupted {
                run_dir: run_dir.to_path_buf(),
                epochs_done,
            });
        }
    };
    // The run: its config, the code and its directory (another directory trains and
    // publishes anew, as the message for a finished run says).
    let run_tag = RunDir::tag(&format!("{text}\n{}", run_dir.display()));
    let metrics = serde_json::json!({
        "validation": trained.summary.validation,
        "train_wall_s": trained.summary.train_wall_s,
        "steps": trained.summary.steps,
        "final_loss": trained.summary.final_loss,
        "validation_targets": cfg.train.validation,
        "run_dir": run_dir.display().to_string(),
        "run_tag": run_tag,
    });
    let card = model_card(cfg, &trained, metrics)?;
    // A run killed after publishing, before its summary, finds its model by the tag rather
    // than publishing it again as the next version.
    let (model_dir, model_version) = match published_by(store, &card.header.family, &run_tag)? {
        Some(found) => found,
        None => {
            let weights = weights_to_safetensors(trained.model.spec(), &trained.weights, None)?;
            let (dir, card) = card.publish(store, &weights)?;
            (dir, card.header.version)
        }
    };
    let published = Published {
        summary: trained.summary.clone(),
        model_dir,
        model_version,
        reused: false,
    };
    run.finish(&serde_json::to_value(&published).map_err(|e| Error::Model {
        path: run_dir.to_path_buf(),
        reason: e.to_string(),
    })?)?;
    Ok(published)
}

/// The version of `family` a run with `tag` already published (its card's `metrics.run_tag`),
/// newest first.
fn published_by(store: &ModelStore, family: &str, tag: &str) -> Result<Option<(PathBuf, String)>> {
    for version in store.versions(family)?.iter().rev() {
        let dir = store.version_dir(family, version);
        // A card that does not read is not this run's: its own publication wrote a whole one.
        let Ok(header) = unbolt_cards::read_header(&dir) else {
            continue;
        };
        if header.metrics["run_tag"] == tag {
            tracing::info!(model = %dir.display(), "this run already published it");
            return Ok(Some((dir, version.clone())));
        }
    }
    Ok(None)
}
