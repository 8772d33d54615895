//! The `line` scenario: packs run by the perceiving cell ([`PerceivedCell`]) with the current
//! vision and force models of a model store — the §5.3 single-screw protocol by default (one
//! screw per pack, no hidden troubles), every frame, trace and reading logged.

use std::path::{Path, PathBuf};
use std::rc::Rc;

use serde::{Deserialize, Serialize};
use serde_json::json;
use unbolt_store::ModelStore;
use unbolt_world::{ContingencySpec, ContingencyWorld, MonitorConfig, World, WorldConfig};

use super::cell::{CellConfig, PerceivedCell};
use super::families::{Family, pack_spec};
use super::reach::{Reach, ReachConfig};
use super::run::Durations;
use super::runner::{
    EpisodeOutcome, EpisodeSlot, MonitorSpec, RunSummary, check_proposer, episode_screws,
    episode_seed, json_text, log_episode, metadata, run_episodes, validate_packs,
};
use crate::KinnNet;
use crate::error::{Error, Result};
use crate::perception::{ModelRef, Perception};

/// Settings of a run of the `line` scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LineRun {
    /// Episodes.
    pub episodes: usize,
    /// Seed of every pack, scene, trace and draw.
    pub seed: u64,
    /// Screws per pack: episode i has `min + i mod (max − min + 1)`.
    pub screws: (usize, usize),
    /// Probability of each hidden trouble (rust, obstacle, mismatched head, familiar scene)
    /// per screw.
    pub rate: f64,
    /// Each hidden trouble's own probability per screw (instead of `rate`).
    pub troubles: Option<Troubles>,
    /// Robots out of service for the whole episode (a single-robot task: `["sau"]`).
    pub unavailable: Vec<String>,
    /// The §5.4 task family these settings are (set by the family's preset; names the run).
    pub family: Option<Family>,
    /// The proposer: `gbfs`, `astar`, `greedy` or `examples`.
    pub proposer: String,
    /// The model store holding the vision and force models.
    pub models: PathBuf,
    /// The vision model: a family (its current version runs) or `family/version`.
    pub vision_family: String,
    /// The force model: a family (its current version runs) or `family/version`.
    pub force_family: String,
    /// The perceiving cell.
    pub cell: CellConfig,
    /// Its kinematic side: the KINN families (none: the exact solver), tolerances, the
    /// standoff and the MAU's park pose.
    pub reach: ReachConfig,
    /// The scripted world's own failure and error rates (the physics adds the missed
    /// insertions; its seed is derived per episode).
    pub world: WorldConfig,
    /// The monitor's settings.
    pub monitor: MonitorConfig,
    /// Simulated duration of each command.
    pub durations: Durations,
}

impl Default for LineRun {
    fn default() -> Self {
        Self {
            episodes: 20,
            seed: 0,
            screws: (1, 1),
            rate: 0.0,
            troubles: None,
            unavailable: Vec::new(),
            family: None,
            proposer: "gbfs".to_string(),
            models: PathBuf::from("models"),
            vision_family: "vision".to_string(),
            force_family: "force".to_string(),
            cell: CellConfig::default(),
            reach: ReachConfig::default(),
            world: WorldConfig {
                failure_rate: 0.0,
                error_rate: 0.0,
                ..WorldConfig::default()
            },
            monitor: MonitorConfig {
                max_replans: 10,
                ..MonitorConfig::default()
            },
            durations: Durations::default(),
        }
    }
}

impl LineRun {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        validate_packs(self.episodes, self.screws, self.rate)?;
        if let Some(t) = &self.troubles {
            t.validate()?;
        }
        for robot in &self.unavailable {
            if ![unbolt_world::MAU, unbolt_world::SAU].contains(&robot.as_str()) {
                return Err(Error::InvalidSetting {
                    key: "unavailable".to_string(),
                    reason: format!("`{robot}` is not a robot of the cell (mau, sau)"),
                });
            }
        }
        self.cell.validate()?;
        self.reach.validate()?;
        self.world.validate()?;
        self.durations.validate()?;
        Ok(())
    }

    /// Episode `i`'s seed (also its world's and its cell's).
    pub fn episode_seed(&self, i: usize) -> u64 {
        episode_seed(self.seed, i)
    }

    /// Episode `i`'s screw count.
    pub fn episode_screws(&self, i: usize) -> usize {
        episode_screws(self.screws, i)
    }

    /// The directory of a model in the store: `family` names its current version,
    /// `family/version` that version (which must exist).
    fn model_dir(&self, name: &str) -> Result<PathBuf> {
        let store = ModelStore::new(&self.models);
        if let Some((family, version)) = name.split_once('/') {
            let versions = store.versions(family)?;
            if !versions.iter().any(|v| v == version) {
                return Err(Error::InvalidSetting {
                    key: "models".to_string(),
                    reason: format!(
                        "{} has no model `{name}` (versions of `{family}`: {})",
                        self.models.display(),
                        if versions.is_empty() {
                            "none".to_string()
                        } else {
                            versions.join(", ")
                        }
                    ),
                });
            }
            return Ok(store.version_dir(family, version));
        }
        let version = store.current(name)?.ok_or_else(|| Error::InvalidSetting {
            key: "models".to_string(),
            reason: format!(
                "{} has no current version of `{name}` (train and publish one first, e.g. \
                 `unbolt train {name}`)",
                self.models.display()
            ),
        })?;
        Ok(store.version_dir(name, &version))
    }

    /// Loads the vision and force models the settings name.
    pub fn perception(&self) -> Result<Perception> {
        Perception::load(
            &self.model_dir(&self.vision_family)?,
            &self.model_dir(&self.force_family)?,
        )
    }

    /// Loads the KINN models the settings name (SAU, MAU).
    pub fn kinn(&self) -> Result<Kinn> {
        let load = |name: &Option<String>| -> Result<Option<Rc<KinnNet>>> {
            name.as_ref()
                .map(|name| Ok(Rc::new(KinnNet::load(&self.model_dir(name)?)?)))
                .transpose()
        };
        Ok(Kinn {
            sau: load(&self.reach.sau_kinn)?,
            mau: load(&self.reach.mau_kinn)?,
        })
    }
}

/// Each hidden trouble's probability per screw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Troubles {
    /// Rusted or worn past unscrewing (cut by the SAU first).
    pub rusted: f64,
    /// Behind an obstacle (clean_obs first).
    pub obstacles: f64,
    /// A head the mounted sleeve does not fit (a sleeve change).
    pub mismatched: f64,
    /// In a familiar scene (quick disassembly).
    pub familiar: f64,
    /// Sleeve types in the rack, drawn uniformly in this range per pack.
    pub sleeves: (usize, usize),
}

impl Default for Troubles {
    fn default() -> Self {
        Self {
            rusted: 0.0,
            obstacles: 0.0,
            mismatched: 0.0,
            familiar: 0.0,
            sleeves: (2, 4),
        }
    }
}

impl Troubles {
    /// Checks the probabilities and the sleeve range.
    pub fn validate(&self) -> Result<()> {
        for (key, p) in [
            ("troubles.rusted", self.rusted),
            ("troubles.obstacles", self.obstacles),
            ("troubles.mismatched", self.mismatched),
            ("troubles.familiar", self.familiar),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(Error::InvalidSetting {
                    key: key.to_string(),
                    reason: format!("{p} is not a probability in [0, 1]"),
                });
            }
        }
        let (lo, hi) = self.sleeves;
        if !(1 <= lo && lo <= hi) {
            return Err(Error::InvalidSetting {
                key: "troubles.sleeves".to_string(),
                reason: format!("({lo}, {hi}) is not a range 1 <= min <= max"),
            });
        }
        Ok(())
    }
}

/// The KINN models of a run (none: the exact solver for that robot).
pub struct Kinn {
    /// The SAU's.
    pub sau: Option<Rc<KinnNet>>,
    /// The MAU's.
    pub mau: Option<Rc<KinnNet>>,
}

impl Kinn {
    /// The models' references (family, version, weights' SHA-256), `null` for none.
    pub fn models(&self) -> serde_json::Value {
        let of = |n: &Option<Rc<KinnNet>>| {
            n.as_ref().map(|n| {
                let h = &n.card().header;
                ModelRef {
                    family: h.family.clone(),
                    version: h.version.clone(),
                    weights_sha256: h.weights_sha256.clone(),
                }
            })
        };
        json!({"sau": of(&self.sau), "mau": of(&self.mau)})
    }
}

/// Runs the scenario into `out` (`episode-NNNN.mcap`, `episode-NNNN.json`, `summary.json`),
/// calling `progress(done, total)` after each episode. The settings recorded (and hashed for
/// reuse by a rerun) include the models' versions and weight hashes: new models run every
/// episode again.
pub fn run_line(
    settings: &LineRun,
    out: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RunSummary> {
    settings.validate()?;
    let world = World::disassembly()?;
    check_proposer(&world, &settings.proposer)?;
    let perception = settings.perception()?;
    let kinn = settings.kinn()?;
    let models = json!({
        "vision": perception.vision_model(),
        "force": perception.force_model(),
        "kinn": kinn.models(),
    });
    let recorded = json!({"settings": settings, "models": models});
    run_episodes(
        settings.family.map_or("line", Family::name),
        recorded,
        settings.episodes,
        out,
        progress,
        &mut |slot| run_episode(&world, settings, &perception, &kinn, &models, slot),
    )
}

fn run_episode(
    world: &World,
    settings: &LineRun,
    perception: &Perception,
    kinn: &Kinn,
    models: &serde_json::Value,
    slot: &EpisodeSlot<'_>,
) -> Result<EpisodeOutcome> {
    let i = slot.index;
    let seed = settings.episode_seed(i);
    let screws = settings.episode_screws(i);
    let spec = match &settings.troubles {
        Some(t) => ContingencySpec {
            pack: pack_spec(screws, seed, t),
            ..ContingencySpec::default()
        },
        None => ContingencySpec::random(screws, seed, settings.rate),
    };
    let world_config = WorldConfig {
        seed,
        ..settings.world.clone()
    };
    let mut known = spec.known(world)?;
    let mut inner = ContingencyWorld::new(world, &spec, &world_config)?;
    let available = &world.bindings().predicates.available;
    for robot in &settings.unavailable {
        let atom = unbolt_world::Atom::new(available, &[robot]);
        known.init.remove(&atom);
        inner.set_fact(atom, false);
    }
    let names: Vec<String> = inner.screws_in_world().keys().cloned().collect();
    let reach = Reach::new(
        &settings.reach,
        kinn.sau.clone(),
        kinn.mau.clone(),
        &names,
        seed,
    )?;
    let mut cell = PerceivedCell::new(inner, world, perception, reach, &settings.cell, seed)?;
    let mut checks = cell.checks();
    let metadata = metadata(
        slot.producer,
        [
            (
                "scenario",
                settings.family.map_or("line", Family::name).to_string(),
            ),
            ("episode", i.to_string()),
            ("seed", seed.to_string()),
            ("pack", json_text(&spec)),
            ("world", json_text(&world_config)),
            ("cell", json_text(&settings.cell)),
            ("reach", json_text(&settings.reach)),
            ("monitor", json_text(&settings.monitor)),
            ("proposer", settings.proposer.clone()),
            ("models", json_text(models)),
            ("depth_unit_m", unbolt_datasets::DEPTH_UNIT_M.to_string()),
        ],
    );
    let monitor = MonitorSpec {
        world,
        known: &known,
        monitor: &settings.monitor,
        proposer: &settings.proposer,
        durations: &settings.durations,
    };
    let mut outcome = log_episode(
        &monitor,
        &mut cell,
        &mut checks,
        slot,
        seed,
        screws,
        metadata,
    )?;
    outcome.perception = Some(cell.counts());
    outcome.reach = Some(cell.reach_counts());
    Ok(outcome)
}
