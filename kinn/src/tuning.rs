//! The hyper-parameter search of the learned baselines, as the paper runs it (§5.2: "all
//! learning-based methods were optimized … over five learning rates and four batch sizes"):
//! every (learning rate, batch) pair trains on a short budget, the pair with the highest success
//! on held-out validation targets (never the evaluation targets) wins, and the winner trains
//! again at the scenario's KINN update budget. A search is a run directory: each finished trial
//! is written as it ends, so a killed search resumes after its last trial, and a finished one
//! (same config, same code) is reused with its model.

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::tensor::Device;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use unbolt_cards::kinn::{Normalisation, weights_from_safetensors, weights_to_safetensors};
use unbolt_store::{RunDir, RunState, write_atomic};

use crate::accuracy::Accuracy;
use crate::config::KinnConfig;
use crate::error::{Error, Result};
use crate::inference::KinnModel;
use crate::model::Mlp;
use crate::training::{encoder_for, head_for, mlp_spec};

/// The search grid and budgets (`[tuning]` of the benchmark config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuningConfig {
    /// Learning rates tried (the paper: five). DDPG: the actor's; its critic's keeps the
    /// configured critic/actor ratio.
    pub learning_rates: Vec<f64>,
    /// Mini-batch sizes tried (the paper: four).
    pub batches: Vec<usize>,
    /// Optimiser updates of each trial.
    pub trial_updates: usize,
    /// Held-out targets each trial is judged on (drawn apart from the evaluation targets).
    pub validation_targets: usize,
    /// Train the winner for as many updates as the scenario's KINN run (`true`), or for the
    /// baseline's own configured budget.
    pub equal_budget: bool,
}

impl Default for TuningConfig {
    fn default() -> Self {
        Self {
            learning_rates: vec![1e-4, 3e-4, 1e-3, 3e-3, 1e-2],
            batches: vec![128, 256, 512, 1024],
            trial_updates: 1000,
            validation_targets: 2048,
            equal_budget: true,
        }
    }
}

impl TuningConfig {
    /// Every (learning rate, batch) pair, learning rate major.
    pub fn grid(&self) -> Vec<(f64, usize)> {
        self.learning_rates
            .iter()
            .flat_map(|&lr| self.batches.iter().map(move |&b| (lr, b)))
            .collect()
    }

    /// Checks the grid: at least one positive, finite learning rate and batch, updates and
    /// validation targets.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let invalid = |key: &str, found: String, expected: &str| Error::InvalidValue {
            path: path.to_path_buf(),
            key: format!("tuning.{key}"),
            found,
            expected: expected.into(),
        };
        if self.learning_rates.is_empty()
            || self
                .learning_rates
                .iter()
                .any(|lr| !lr.is_finite() || *lr <= 0.0)
        {
            return Err(invalid(
                "learning_rates",
                format!("{:?}", self.learning_rates),
                "at least one finite learning rate above 0",
            ));
        }
        if self.batches.is_empty() || self.batches.contains(&0) {
            return Err(invalid(
                "batches",
                format!("{:?}", self.batches),
                "at least one batch size above 0",
            ));
        }
        for (key, value) in [
            ("trial_updates", self.trial_updates),
            ("validation_targets", self.validation_targets),
        ] {
            if value == 0 {
                return Err(invalid(key, "0".into(), "at least 1"));
            }
        }
        Ok(())
    }
}

/// One trial of the search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// Learning rate.
    pub lr: f64,
    /// Mini-batch size.
    pub batch: usize,
    /// Optimiser updates.
    pub updates: usize,
    /// Validation accuracy (`None` when the trial diverged).
    pub validation: Option<Accuracy>,
    /// The step at which the loss stopped being finite.
    pub diverged_at: Option<usize>,
    /// Training wall time, seconds.
    pub train_wall_s: f64,
}

impl Trial {
    /// Ranking key: validation success at 5 mm/2°, then the lower median position error.
    fn better_than(&self, other: &Trial) -> bool {
        let key = |t: &Trial| {
            t.validation.as_ref().map_or((-1.0, f64::INFINITY), |a| {
                (a.success_coarse, a.position_p50_m.unwrap_or(f64::INFINITY))
            })
        };
        let (a, b) = (key(self), key(other));
        a.0 > b.0 || (a.0 == b.0 && a.1 < b.1)
    }
}

/// The index of the best trial (the first of equals).
pub fn best_trial(trials: &[Trial]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, t) in trials.iter().enumerate() {
        if best.is_none_or(|b| t.better_than(&trials[b])) {
            best = Some(i);
        }
    }
    best
}

/// What a search found: its trials, the winner and where it ran.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Search {
    /// Every trial, in grid order (learning rate major).
    pub trials: Vec<Trial>,
    /// The winning trial.
    pub pick: usize,
    /// Updates of the winner's final training.
    pub updates: usize,
    /// Wall time of the trials, seconds.
    pub search_wall_s: f64,
    /// Reused from a finished run of the same config and code.
    pub reused: bool,
    /// The search's run directory.
    pub run_dir: PathBuf,
}

/// What a search produced.
#[derive(Debug, Clone)]
pub struct Tuned<S> {
    /// The winner trained at the full budget.
    pub model: KinnModel,
    /// Its training summary.
    pub summary: S,
    /// The trials and the winner.
    pub search: Search,
}

/// What the search writes when it finishes.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Finished<S> {
    pick: usize,
    updates: usize,
    search_wall_s: f64,
    summary: S,
}

const TRIALS_FILE: &str = "trials.json";
const MODEL_FILE: &str = "model.safetensors";
const NORMALISATION_FILE: &str = "normalisation.json";

/// A failed trial's divergence step, or the error that is not a divergence.
fn divergence(e: Error) -> Result<usize> {
    match e {
        Error::Diverged { step, .. } => Ok(step),
        other => Err(other),
    }
}

/// Searches the grid for one baseline on one scenario, resuming or reusing the run in
/// `run_dir` (keyed by `resolved`: the text of everything the search depends on).
/// `fit(lr, batch, updates, on_update)` trains one model; `judge` scores a model on the
/// validation targets; `progress` hears each trial as it starts.
#[allow(clippy::too_many_arguments)]
pub fn tune<S: Serialize + DeserializeOwned>(
    kcfg: &KinnConfig,
    tuning: &TuningConfig,
    full_updates: usize,
    run_dir: &Path,
    resolved: &str,
    device: &Device,
    fit: &mut dyn FnMut(f64, usize, usize) -> Result<(KinnModel, S)>,
    judge: &dyn Fn(&KinnModel) -> Result<Accuracy>,
    progress: &dyn Fn(usize, usize, f64, usize),
) -> Result<Tuned<S>> {
    let (run, state) = RunDir::open(run_dir, resolved)?;
    if state == RunState::Finished {
        let finished: Finished<S> = read_json(&run.path().join("summary.json"))?;
        return Ok(Tuned {
            model: load_model(kcfg, run.path(), device)?,
            summary: finished.summary,
            search: Search {
                trials: read_json(&run.path().join(TRIALS_FILE))?,
                pick: finished.pick,
                updates: finished.updates,
                search_wall_s: finished.search_wall_s,
                reused: true,
                run_dir: run_dir.to_path_buf(),
            },
        });
    }
    let trials_path = run.path().join(TRIALS_FILE);
    let mut trials: Vec<Trial> = if trials_path.exists() {
        read_json(&trials_path)?
    } else {
        Vec::new()
    };
    let grid = tuning.grid();
    if trials.len() > grid.len() || trials.iter().zip(&grid).any(|(t, g)| (t.lr, t.batch) != *g) {
        return Err(Error::Model {
            path: trials_path,
            reason: "the recorded trials do not follow this config's grid".into(),
        });
    }
    let search_started = Instant::now();
    let wall_before: f64 = trials.iter().map(|t| t.train_wall_s).sum();
    for (i, &(lr, batch)) in grid.iter().enumerate().skip(trials.len()) {
        progress(i + 1, grid.len(), lr, batch);
        let started = Instant::now();
        let (validation, diverged_at) = match fit(lr, batch, tuning.trial_updates) {
            Ok((model, _)) => (Some(judge(&model)?), None),
            Err(e) => (None, Some(divergence(e)?)),
        };
        trials.push(Trial {
            lr,
            batch,
            updates: tuning.trial_updates,
            validation,
            diverged_at,
            train_wall_s: started.elapsed().as_secs_f64(),
        });
        write_json(&trials_path, &trials)?;
    }
    let search_wall_s = wall_before + search_started.elapsed().as_secs_f64();
    let pick = best_trial(&trials).ok_or_else(|| Error::Model {
        path: trials_path.clone(),
        reason: "the search has no trial".into(),
    })?;
    if trials[pick].validation.is_none() {
        return Err(Error::Model {
            path: trials_path,
            reason: "every trial of the search diverged".into(),
        });
    }
    let (lr, batch) = (trials[pick].lr, trials[pick].batch);
    progress(0, grid.len(), lr, batch);
    let (model, summary) = fit(lr, batch, full_updates)?;
    save_model(&model, run.path())?;
    let finished = Finished {
        pick,
        updates: full_updates,
        search_wall_s,
        summary,
    };
    let value = serde_json::to_value(&finished).map_err(|e| Error::Model {
        path: run.path().join("summary.json"),
        reason: e.to_string(),
    })?;
    run.finish(&value)?;
    Ok(Tuned {
        model,
        summary: finished.summary,
        search: Search {
            trials,
            pick,
            updates: full_updates,
            search_wall_s,
            reused: false,
            run_dir: run_dir.to_path_buf(),
        },
    })
}

fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(Error::io(path))?;
    serde_json::from_str(&text).map_err(|e| Error::Model {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Error::Model {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(write_atomic(path, text.as_bytes())?)
}

/// Writes a baseline's weights and input normalisation (the rest follows from its KINN
/// config).
fn save_model(model: &KinnModel, dir: &Path) -> Result<()> {
    let weights = model.mlp().weights()?;
    write_atomic(
        &dir.join(MODEL_FILE),
        &weights_to_safetensors(model.spec(), &weights, None)?,
    )?;
    write_json(
        &dir.join(NORMALISATION_FILE),
        &model.encoder().normalisation,
    )
}

/// Rebuilds a baseline written by [`save_model`] for `kcfg`'s scenario.
fn load_model(kcfg: &KinnConfig, dir: &Path, device: &Device) -> Result<KinnModel> {
    let head = head_for(kcfg);
    let spec = mlp_spec(kcfg, &head);
    let path = dir.join(MODEL_FILE);
    let bytes = std::fs::read(&path).map_err(Error::io(&path))?;
    let weights = weights_from_safetensors(&bytes, &spec, &path)?;
    let normalisation: Normalisation = read_json(&dir.join(NORMALISATION_FILE))?;
    let encoder = encoder_for(kcfg, Some(normalisation));
    Ok(KinnModel::new(
        kcfg.scenario,
        kcfg.robot(),
        kcfg.scene().cloned(),
        kcfg.work_cell(),
        spec.clone(),
        encoder,
        head,
        Mlp::from_weights(&spec, &weights, 0, device)?,
        device.clone(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(lr: f64, success: Option<f64>, p50: f64) -> Trial {
        Trial {
            lr,
            batch: 256,
            updates: 10,
            validation: success.map(|s| Accuracy {
                queries: 100,
                success_coarse: s,
                success_fine: 0.0,
                success_exact: 0.0,
                position_p50_m: Some(p50),
                position_p99_m: None,
                orientation_p50_rad: None,
                orientation_p99_rad: None,
                within_limits: 1.0,
                clear: 1.0,
                base_clear: 1.0,
            }),
            diverged_at: success.is_none().then_some(3),
            train_wall_s: 0.0,
        }
    }

    #[test]
    fn the_pick_is_the_highest_validation_success_then_the_lower_error() {
        let trials = vec![
            trial(1e-4, Some(0.2), 0.010),
            trial(1e-3, None, 0.0),
            trial(3e-3, Some(0.5), 0.008),
            trial(1e-2, Some(0.5), 0.004),
            trial(3e-2, Some(0.4), 0.001),
        ];
        assert_eq!(best_trial(&trials), Some(3));
        assert_eq!(best_trial(&trials[..2]), Some(0));
        assert_eq!(best_trial(&[trial(1e-3, None, 0.0)]), Some(0));
        assert_eq!(best_trial(&[]), None);
    }

    #[test]
    fn the_grid_is_five_by_four_and_bad_grids_are_named() {
        let t = TuningConfig::default();
        assert_eq!(t.grid().len(), 20);
        assert_eq!(t.grid()[1], (1e-4, 256));
        let bad = TuningConfig {
            learning_rates: vec![1e-3, f64::NAN],
            ..TuningConfig::default()
        };
        let e = bad
            .validate(Path::new("fig8.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("fig8.toml") && e.contains("tuning.learning_rates"),
            "{e}"
        );
        let bad = TuningConfig {
            batches: vec![0],
            ..TuningConfig::default()
        };
        let e = bad
            .validate(Path::new("fig8.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("tuning.batches"), "{e}");
    }
}
