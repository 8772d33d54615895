//! The `contingency` scenario: random packs whose rust, obstacles and mismatched heads are
//! hidden from the planner and revealed while the episode runs, each primitive failing or
//! erroring by a seeded draw, two robots whose tool positions follow their work — the world
//! model's seeded scripted world ([`ContingencyWorld`]) behind the monitor, every episode
//! logged to MCAP.
//!
//! The predicates here are the scripted world's, not the networks': this scenario exercises
//! the monitor, the assignment, the rule checks and the logs end to end, and is the baseline
//! the network-driven scenarios are compared with.

use std::path::Path;

use serde::{Deserialize, Serialize};
use unbolt_world::{
    ContingencySpec, ContingencyWorld, MonitorConfig, NoRuntimeChecks, World, WorldConfig,
};

use super::run::Durations;
use super::runner::{
    EpisodeOutcome, EpisodeSlot, MonitorSpec, RunSummary, check_proposer, episode_screws,
    episode_seed, json_text, log_episode, metadata, run_episodes, validate_packs,
};
use crate::error::{Error, Result};

/// Settings of a run of the `contingency` scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContingencyRun {
    /// Episodes.
    pub episodes: usize,
    /// Seed of every pack and every draw of the world.
    pub seed: u64,
    /// Screws per pack: episode i has `min + i mod (max − min + 1)`.
    pub screws: (usize, usize),
    /// Probability of each trouble (rust, obstacle, mismatched head, familiar scene) per screw.
    pub rate: f64,
    /// The proposer: `gbfs`, `astar`, `greedy` or `examples`.
    pub proposer: String,
    /// The scripted world's failure and error rates (its seed is derived per episode).
    pub world: WorldConfig,
    /// The monitor's settings.
    pub monitor: MonitorConfig,
    /// Simulated duration of each command.
    pub durations: Durations,
}

impl Default for ContingencyRun {
    fn default() -> Self {
        Self {
            episodes: 10,
            seed: 0,
            screws: (1, 6),
            rate: 0.25,
            proposer: "gbfs".to_string(),
            world: WorldConfig::default(),
            monitor: MonitorConfig {
                max_replans: 20,
                ..MonitorConfig::default()
            },
            durations: Durations::default(),
        }
    }
}

impl ContingencyRun {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        validate_packs(self.episodes, self.screws, self.rate)?;
        self.world.validate()?;
        self.durations.validate()?;
        Ok(())
    }

    /// Episode `i`'s seed (also its world's).
    pub fn episode_seed(&self, i: usize) -> u64 {
        episode_seed(self.seed, i)
    }

    /// Episode `i`'s screw count.
    pub fn episode_screws(&self, i: usize) -> usize {
        episode_screws(self.screws, i)
    }
}

/// Runs the scenario into `out` (`episode-NNNN.mcap`, `episode-NNNN.json`, `summary.json`),
/// calling `progress(done, total)` after each episode; a killed run is completed by running
/// it again (see [`run_episodes`](super::runner)).
pub fn run_contingency(
    settings: &ContingencyRun,
    out: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RunSummary> {
    settings.validate()?;
    let world = World::disassembly()?;
    check_proposer(&world, &settings.proposer)?;
    run_episodes(
        "contingency",
        serde_json::to_value(settings).map_err(|e| Error::InvalidSetting {
            key: "settings".into(),
            reason: e.to_string(),
        })?,
        settings.episodes,
        out,
        progress,
        &mut |slot| run_episode(&world, settings, slot),
    )
}

fn run_episode(
    world: &World,
    settings: &ContingencyRun,
    slot: &EpisodeSlot<'_>,
) -> Result<EpisodeOutcome> {
    let i = slot.index;
    let seed = settings.episode_seed(i);
    let screws = settings.episode_screws(i);
    let spec = ContingencySpec::random(screws, seed, settings.rate);
    let world_config = WorldConfig {
        seed,
        ..settings.world.clone()
    };
    let known = spec.known(world)?;
    let mut source = ContingencyWorld::new(world, &spec, &world_config)?;
    let metadata = metadata(
        slot.producer,
        [
            ("scenario", "contingency".to_string()),
            ("episode", i.to_string()),
            ("seed", seed.to_string()),
            ("pack", json_text(&spec)),
            ("world", json_text(&world_config)),
            ("monitor", json_text(&settings.monitor)),
            ("proposer", settings.proposer.clone()),
            (
                "models",
                "none: the scripted world's predicates".to_string(),
            ),
        ],
    );
    let monitor = MonitorSpec {
        world,
        known: &known,
        monitor: &settings.monitor,
        proposer: &settings.proposer,
        durations: &settings.durations,
    };
    log_episode(
        &monitor,
        &mut source,
        &mut NoRuntimeChecks,
        slot,
        seed,
        screws,
        metadata,
    )
}
