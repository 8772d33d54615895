//! One monitored episode, logged: the world model's stepwise monitor drives a state source
//! (the simulated cell), and every observation, command, monitor decision and rule check goes
//! to the episode's MCAP log at the simulated time it happened.
//!
//! Simulated time advances by each command's duration from [`Durations`]: nominal durations
//! per primitive, the same for every episode, until the simulated cell times its own motions.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::json;
use unbolt_world::{
    Command, CommandOutcome, Episode, Monitor, Observation, RULE_COUNT, RuleCounter, StateSource,
};

use super::cell::{CellMessage, PerceivedCell};
use super::log::{EpisodeLog, SIM_EPOCH_NS};
use super::messages::{
    FrameTransform, FrameTransforms, Quaternion, RuleCheck, RuleChecks, Symbols, Timestamp, Vector3,
};
use super::schemas::{COMMANDS, DECISIONS, OUTCOME, RULE_CHECKS, SYMBOLS, TF};
use crate::error::{Error, Result};

/// Most commands one episode may send (a guard against a source that never finishes).
const MAX_COMMANDS: usize = 100_000;

/// Simulated duration of each command, seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Durations {
    /// Per primitive (PDDL action name).
    pub primitive_s: BTreeMap<String, f64>,
    /// A primitive not in the table.
    pub other_primitive_s: f64,
    /// A coordination step (pose sharing, retreat).
    pub coordination_s: f64,
}

impl Default for Durations {
    fn default() -> Self {
        let primitive_s = [
            ("move", 8.0),
            ("retreat", 3.0),
            ("aim_v", 2.0),
            ("aim_f", 6.0),
            ("recognize", 1.0),
            ("insert", 3.0),
            ("quick_dis", 4.0),
            ("disassemble", 6.0),
            ("clean_obs", 8.0),
            ("change", 10.0),
            ("aim", 2.0),
            ("insert_cut", 4.0),
            ("cut", 12.0),
        ]
        .into_iter()
        .map(|(a, s)| (a.to_string(), s))
        .collect();
        Self {
            primitive_s,
            other_primitive_s: 5.0,
            coordination_s: 2.0,
        }
    }
}

impl Durations {
    /// Checks that every duration is finite and not negative.
    pub fn validate(&self) -> Result<()> {
        let all = self
            .primitive_s
            .iter()
            .map(|(k, v)| (k.as_str(), *v))
            .chain([
                ("other_primitive_s", self.other_primitive_s),
                ("coordination_s", self.coordination_s),
            ]);
        for (name, s) in all {
            if !(s.is_finite() && s >= 0.0) {
                return Err(Error::InvalidSetting {
                    key: format!("durations.{name}"),
                    reason: format!("{s} is not a duration in seconds"),
                });
            }
        }
        Ok(())
    }

    fn of(&self, command: &Command) -> f64 {
        match command {
            Command::Primitive { step, .. } => self
                .primitive_s
                .get(&step.step.action)
                .copied()
                .unwrap_or(self.other_primitive_s),
            Command::Coordinate { .. } => self.coordination_s,
            Command::Finish { .. } => 0.0,
        }
    }
}

/// A finished episode and its simulated length.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoggedEpisode {
    /// The monitor's record.
    pub episode: Episode,
    /// Why it ended.
    pub reason: String,
    /// Simulated time from the first observation to the end, seconds.
    pub sim_time_s: f64,
}

/// What has been logged so far, to log only what is new.
struct Logger<'l> {
    log: &'l mut EpisodeLog,
    decisions: usize,
    rules: [RuleCounter; RULE_COUNT],
}

impl Logger<'_> {
    fn observation(&mut self, now_ns: u64, o: &Observation) -> Result<()> {
        let symbols = Symbols {
            facts: o.facts.iter().map(ToString::to_string).collect(),
            robots: o.robots.clone(),
            outcome: o.outcome.clone(),
        };
        self.write(SYMBOLS, now_ns, &symbols)?;
        if !o.robots.is_empty() {
            let timestamp = Timestamp::of_nanos(SIM_EPOCH_NS + now_ns);
            let transforms = o
                .robots
                .iter()
                .map(|r| FrameTransform {
                    timestamp,
                    parent_frame_id: "world".to_string(),
                    child_frame_id: format!("{}_tcp", r.robot),
                    translation: Vector3 {
                        x: r.ee_in_world[0],
                        y: r.ee_in_world[1],
                        z: r.ee_in_world[2],
                    },
                    rotation: Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    },
                })
                .collect();
            self.write(TF, now_ns, &FrameTransforms { transforms })?;
        }
        Ok(())
    }

    fn monitor(&mut self, now_ns: u64, monitor: &Monitor<'_>) -> Result<()> {
        let episode = monitor.episode();
        for d in &episode.decisions[self.decisions..] {
            self.write(DECISIONS, now_ns, d)?;
        }
        self.decisions = episode.decisions.len();
        let mut changed = Vec::new();
        for (i, before) in self.rules.iter_mut().enumerate() {
            let rule = i as u8 + 1;
            let now = monitor.ledger().counter(rule)?;
            if now.checked != before.checked {
                changed.push(RuleCheck {
                    rule,
                    checked: now.checked - before.checked,
                    compliant: now.compliant - before.compliant,
                    enforced: now.enforced - before.enforced,
                    violated: now.violated - before.violated,
                });
                *before = now;
            }
        }
        if !changed.is_empty() {
            self.write(RULE_CHECKS, now_ns, &RuleChecks { rules: changed })?;
        }
        Ok(())
    }

    fn write<T: Serialize + ?Sized>(
        &mut self,
        topic: super::Topic,
        now_ns: u64,
        message: &T,
    ) -> Result<()> {
        self.log.write(topic, now_ns, message)
    }
}

/// A state source that also emits messages of its own while it runs a command (camera frames,
/// wrench samples, network readings), logged at the command's start plus their offset.
pub trait CellSource: StateSource {
    /// The messages emitted since the last call.
    fn take_messages(&mut self) -> Vec<CellMessage> {
        Vec::new()
    }
}

impl CellSource for unbolt_world::ContingencyWorld {}

impl CellSource for PerceivedCell<'_> {
    fn take_messages(&mut self) -> Vec<CellMessage> {
        PerceivedCell::take_messages(self)
    }
}

fn source_error(e: Box<dyn std::error::Error + Send + Sync>) -> Error {
    Error::World(unbolt_world::Error::Source { source: e })
}

/// Drives `monitor` over `source` until the episode ends, logging everything to `log`.
pub fn run_logged(
    monitor: &mut Monitor<'_>,
    source: &mut dyn CellSource,
    durations: &Durations,
    log: &mut EpisodeLog,
) -> Result<LoggedEpisode> {
    durations.validate()?;
    let mut logger = Logger {
        log,
        decisions: 0,
        rules: [RuleCounter::default(); RULE_COUNT],
    };
    let mut now_ns: u64 = 0;
    let first = source.observe().map_err(source_error)?;
    logger.observation(now_ns, &first)?;
    let mut command = monitor.start(first)?;
    logger.monitor(now_ns, monitor)?;
    for _ in 0..MAX_COMMANDS {
        logger.write(COMMANDS, now_ns, &command)?;
        if let Command::Finish { reason, .. } = &command {
            return finish(logger, monitor, reason.clone(), now_ns);
        }
        let started_ns = now_ns;
        now_ns += (durations.of(&command) * 1e9).round() as u64;
        let executed = source.execute(&command);
        let mut last_ns = now_ns;
        for m in source.take_messages() {
            let at = started_ns + m.offset_ns;
            last_ns = last_ns.max(at);
            logger.log.write_message(m.topic, at, &m.data)?;
        }
        // A command lasts at least as long as what it recorded (a force exploration's trace).
        now_ns = last_ns;
        let observation = match executed {
            Ok(o) => o,
            Err(e) => {
                let mut o = source.observe().map_err(source_error)?;
                o.outcome = CommandOutcome::Failed {
                    error: e.to_string(),
                };
                o
            }
        };
        logger.observation(now_ns, &observation)?;
        command = monitor.observe(observation)?;
        logger.monitor(now_ns, monitor)?;
    }
    let reason = format!("more than {MAX_COMMANDS} commands");
    let end = monitor.finish(false, reason.clone());
    logger.write(COMMANDS, now_ns, &end)?;
    logger.monitor(now_ns, monitor)?;
    finish(logger, monitor, reason, now_ns)
}

fn finish(
    mut logger: Logger<'_>,
    monitor: &Monitor<'_>,
    reason: String,
    now_ns: u64,
) -> Result<LoggedEpisode> {
    let episode = monitor.episode();
    let sim_time_s = now_ns as f64 / 1e9;
    logger.write(
        OUTCOME,
        now_ns,
        &json!({
            "success": episode.success,
            "reason": reason,
            "replans": episode.replans,
            "dispatched": episode.dispatched,
            "failed_primitives": episode.failed_primitives,
            "coordinated": episode.coordinated,
            "sim_time_s": sim_time_s,
        }),
    )?;
    Ok(LoggedEpisode {
        episode,
        reason,
        sim_time_s,
    })
}
