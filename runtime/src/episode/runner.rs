//! What every scenario shares: running its episodes into a directory (one MCAP log and one
//! outcome file per episode, a summary), reusing the episodes a killed run finished, and
//! logging one monitored episode.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use unbolt_store::{Producer, sha256_hex, write_atomic};
use unbolt_world::{Monitor, MonitorConfig, Problem, RuntimeChecks, World, proposer_by_name};

use super::cell::PerceptionCounts;
use super::log::EpisodeLog;
use super::reach::ReachCounts;
use super::run::{CellSource, Durations, run_logged};
use crate::error::{Error, Result};

/// One episode's outcome, as written beside its log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeOutcome {
    /// Index in the run.
    pub episode: usize,
    /// Its seed.
    pub seed: u64,
    /// Screws on the pack.
    pub screws: usize,
    /// The goal was observed.
    pub success: bool,
    /// Why it ended.
    pub reason: String,
    /// Replans.
    pub replans: usize,
    /// Primitives dispatched.
    pub primitives: usize,
    /// Primitives that failed.
    pub failed_primitives: usize,
    /// Coordination steps.
    pub coordinated: usize,
    /// Rule checks that ran, that blocked a step, that found a breach.
    pub rule_checks: u64,
    /// Of those, enforcements.
    pub rule_enforced: u64,
    /// Of those, violations.
    pub rule_violated: u64,
    /// Simulated time, seconds.
    pub sim_time_s: f64,
    /// Wall time of planning, simulating and logging, seconds.
    pub wall_s: f64,
    /// The log file (name within the run directory).
    pub log: String,
    /// Its size.
    pub log_bytes: u64,
    /// Its SHA-256.
    pub log_sha256: String,
    /// Messages in it.
    pub messages: u64,
    /// What the cell's perception did (scenarios with networks only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub perception: Option<PerceptionCounts>,
    /// What the cell's kinematic side did: targets verified and refused, configurations
    /// executed and (must be 0) executed without passing verification.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reach: Option<ReachCounts>,
    /// The code that ran it (`Producer::id`).
    pub producer: String,
    /// SHA-256 of the run's settings as JSON: an episode is reused by a rerun only when this
    /// and the producer match and its log is intact.
    pub settings_sha256: String,
}

/// A run's summary (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    /// The scenario.
    pub scenario: String,
    /// The settings.
    pub settings: serde_json::Value,
    /// The code that ran it.
    pub producer: Producer,
    /// Episodes whose goal was observed, percent.
    pub success_pct: f64,
    /// Mean replans per episode.
    pub mean_replans: f64,
    /// Mean primitives per episode.
    pub mean_primitives: f64,
    /// RRCR over every check of the run ((compliant + enforced) / checks).
    pub rrcr: Option<f64>,
    /// Total log bytes.
    pub log_bytes: u64,
    /// Wall time of the run, seconds.
    pub wall_s: f64,
    /// Every episode.
    pub episodes: Vec<EpisodeOutcome>,
}

/// Where one episode is run and what identifies its run.
pub(crate) struct EpisodeSlot<'a> {
    /// Index in the run.
    pub index: usize,
    /// The run directory.
    pub out: &'a Path,
    /// The code running it.
    pub producer: &'a Producer,
    /// SHA-256 of the run's settings.
    pub settings_sha256: &'a str,
}

impl EpisodeSlot<'_> {
    /// The episode's file stem (`episode-0007`).
    pub fn name(&self) -> String {
        format!("episode-{:04}", self.index)
    }
}

/// Runs `episodes` episodes of a scenario into `out` (`episode-NNNN.mcap`,
/// `episode-NNNN.json`, `summary.json`), calling `progress(done, total)` after each.
///
/// A run that was killed is completed by running it again: an episode whose outcome file
/// exists, was written by the same code for the same settings and whose log still has the
/// recorded SHA-256 is kept as it is; every other episode is run (again) by `run_one`, and
/// temporary files a killed write left behind are removed.
pub(crate) fn run_episodes(
    scenario: &str,
    settings: serde_json::Value,
    episodes: usize,
    out: &Path,
    progress: &mut dyn FnMut(usize, usize),
    run_one: &mut dyn FnMut(&EpisodeSlot<'_>) -> Result<EpisodeOutcome>,
) -> Result<RunSummary> {
    std::fs::create_dir_all(out).map_err(|e| Error::Log {
        path: out.to_path_buf(),
        reason: e.to_string(),
    })?;
    remove_stale_temporaries(out)?;
    let producer = Producer::current();
    let settings_sha256 = sha256_hex(json_text(&settings).as_bytes());
    let started = Instant::now();
    let mut done = Vec::with_capacity(episodes);
    for index in 0..episodes {
        let episode = match finished_episode(out, index, &producer.id(), &settings_sha256) {
            Some(finished) => finished,
            None => {
                let slot = EpisodeSlot {
                    index,
                    out,
                    producer: &producer,
                    settings_sha256: &settings_sha256,
                };
                let outcome = run_one(&slot)?;
                let path = out.join(format!("{}.json", slot.name()));
                let json = serde_json::to_vec_pretty(&outcome).map_err(|e| Error::Log {
                    path: path.clone(),
                    reason: e.to_string(),
                })?;
                write_atomic(&path, &json)?;
                outcome
            }
        };
        done.push(episode);
        progress(index + 1, episodes);
    }
    let n = done.len() as f64;
    let checks: u64 = done.iter().map(|e| e.rule_checks).sum();
    let violated: u64 = done.iter().map(|e| e.rule_violated).sum();
    let summary = RunSummary {
        scenario: scenario.to_string(),
        settings,
        producer,
        success_pct: 100.0 * done.iter().filter(|e| e.success).count() as f64 / n,
        mean_replans: done.iter().map(|e| e.replans as f64).sum::<f64>() / n,
        mean_primitives: done.iter().map(|e| e.primitives as f64).sum::<f64>() / n,
        rrcr: (checks > 0).then(|| (checks - violated) as f64 / checks as f64),
        log_bytes: done.iter().map(|e| e.log_bytes).sum(),
        wall_s: started.elapsed().as_secs_f64(),
        episodes: done,
    };
    let path = out.join("summary.json");
    let json = serde_json::to_vec_pretty(&summary).map_err(|e| Error::Log {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    write_atomic(&path, &json)?;
    Ok(summary)
}

/// Checks what every scenario's settings share: at least one episode, a screw range of at
/// least one screw, a trouble rate that is a probability.
pub(crate) fn validate_packs(episodes: usize, screws: (usize, usize), rate: f64) -> Result<()> {
    let invalid = |key: &str, reason: String| Error::InvalidSetting {
        key: key.to_string(),
        reason,
    };
    if episodes == 0 {
        return Err(invalid("episodes", "at least one episode".to_string()));
    }
    let (lo, hi) = screws;
    if lo == 0 || hi < lo {
        return Err(invalid(
            "screws",
            format!("({lo}, {hi}) is not a range of at least one screw"),
        ));
    }
    if !(0.0..=1.0).contains(&rate) {
        return Err(invalid("rate", format!("{rate} is not a probability")));
    }
    Ok(())
}

/// Episode `i`'s seed under a run's `seed`.
pub(crate) fn episode_seed(seed: u64, i: usize) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(i as u64)
}

/// Episode `i`'s screw count: `min + i mod (max − min + 1)`.
pub(crate) fn episode_screws((lo, hi): (usize, usize), i: usize) -> usize {
    lo + i % (hi - lo + 1)
}

/// Checks that `proposer` names a proposer of `world`.
pub(crate) fn check_proposer(world: &World, proposer: &str) -> Result<()> {
    if proposer_by_name(world, proposer).is_none() {
        return Err(Error::InvalidSetting {
            key: "proposer".to_string(),
            reason: format!("unknown proposer `{proposer}` (gbfs, astar, greedy, examples)"),
        });
    }
    Ok(())
}

/// What the monitor of one episode is built from.
pub(crate) struct MonitorSpec<'a> {
    /// The world model.
    pub world: &'a World,
    /// The problem as the planner knows it.
    pub known: &'a Problem,
    /// The monitor's settings.
    pub monitor: &'a MonitorConfig,
    /// The proposer's name (checked).
    pub proposer: &'a str,
    /// Simulated duration of each command.
    pub durations: &'a Durations,
}

/// Runs one monitored episode over `source` into the slot's log (with `metadata`), and
/// returns its outcome (without perception counts, which the caller adds).
pub(crate) fn log_episode(
    spec: &MonitorSpec<'_>,
    source: &mut dyn CellSource,
    checks: &mut dyn RuntimeChecks,
    slot: &EpisodeSlot<'_>,
    seed: u64,
    screws: usize,
    metadata: BTreeMap<String, String>,
) -> Result<EpisodeOutcome> {
    let started = Instant::now();
    let mut proposer =
        proposer_by_name(spec.world, spec.proposer).ok_or_else(|| Error::InvalidSetting {
            key: "proposer".to_string(),
            reason: format!("unknown proposer `{}`", spec.proposer),
        })?;
    let mut monitor = Monitor::new(
        spec.world,
        spec.known,
        spec.monitor.clone(),
        proposer.as_mut(),
        checks,
    )?;
    let name = slot.name();
    let mut log = EpisodeLog::create(&slot.out.join(format!("{name}.mcap")), metadata)?;
    let logged = run_logged(&mut monitor, source, spec.durations, &mut log)?;
    let written = log.finish()?;
    let report = monitor.ledger().report();
    Ok(EpisodeOutcome {
        episode: slot.index,
        seed,
        screws,
        success: logged.episode.success,
        reason: logged.reason,
        replans: logged.episode.replans,
        primitives: logged.episode.dispatched,
        failed_primitives: logged.episode.failed_primitives,
        coordinated: logged.episode.coordinated,
        rule_checks: report.checked,
        rule_enforced: report.enforced,
        rule_violated: report.violated,
        sim_time_s: logged.sim_time_s,
        wall_s: started.elapsed().as_secs_f64(),
        log: format!("{name}.mcap"),
        log_bytes: written.bytes,
        log_sha256: written.sha256,
        messages: written.messages,
        perception: None,
        reach: None,
        producer: slot.producer.id(),
        settings_sha256: slot.settings_sha256.to_string(),
    })
}

/// The metadata every episode log carries, plus the scenario's own entries.
pub(crate) fn metadata(
    producer: &Producer,
    entries: impl IntoIterator<Item = (&'static str, String)>,
) -> BTreeMap<String, String> {
    let mut m: BTreeMap<String, String> = entries
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    m.insert("producer".to_string(), producer.id());
    m.insert(
        "commit".to_string(),
        producer.commit.clone().unwrap_or_default(),
    );
    m.insert("version".to_string(), producer.version.clone());
    m
}

/// Episode `i` as a previous run of the same code and settings left it, when its outcome and
/// its intact log are both there.
fn finished_episode(
    out: &Path,
    i: usize,
    producer: &str,
    settings_sha256: &str,
) -> Option<EpisodeOutcome> {
    let text = std::fs::read_to_string(out.join(format!("episode-{i:04}.json"))).ok()?;
    let done: EpisodeOutcome = serde_json::from_str(&text).ok()?;
    let log = std::fs::read(out.join(&done.log)).ok()?;
    (done.episode == i
        && done.producer == producer
        && done.settings_sha256 == settings_sha256
        && sha256_hex(&log) == done.log_sha256)
        .then_some(done)
}

/// Removes the temporary files (`.name.pid.n.tmp`) that a killed atomic write leaves.
fn remove_stale_temporaries(out: &Path) -> Result<()> {
    let io = |e: std::io::Error| Error::Log {
        path: out.to_path_buf(),
        reason: e.to_string(),
    };
    for entry in std::fs::read_dir(out).map_err(io)? {
        let path = entry.map_err(io)?.path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        if let Some(name) = name
            && name.starts_with(".episode-")
            && name.ends_with(".tmp")
        {
            std::fs::remove_file(&path).map_err(io)?;
        }
    }
    Ok(())
}

/// JSON text of a settings value, for the log's metadata record.
pub(crate) fn json_text<T: Serialize>(value: &T) -> String {
    // Settings are plain data (numbers, strings, maps with string keys): serialising them
    // cannot fail.
    serde_json::to_string(value).unwrap_or_default()
}
