//! Contingency problems: packs whose rust, obstacles and sleeve mismatches are not in the
//! planner's `:init` but revealed during execution, and the seeded scripted world that replays
//! them through the monitor's seam.
//!
//! The planner starts from what is known before anything runs: no screw rusted, every screw
//! clear, every head fitting the mounted sleeve (the optimistic closed-world reading of Fig. 4).
//! The world holds the truth and reveals it the way the paper's neural predicates would: rust
//! when the screw is recognised, an obstacle when the tool aims at the screw, a head that the
//! mounted sleeve does not fit when the insertion fails on it. On top, each primitive may fail
//! (one of its effects does not happen) or end in a runtime error, and a robot may drop out,
//! each by a seeded draw, so the same seed replays the same episode.

use std::collections::BTreeMap;

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::assign::{CoordinationAction, distance};
use crate::bindings::Knowledge;
use crate::checker::instantiate;
use crate::error::{Error, Result, inline};
use crate::generator::PackSpec;
use crate::model::World;
use crate::monitor::{Command, CommandOutcome, Observation, RobotState, StateSource};
use crate::pddl::{Atom, Facts, Problem};

/// A pack with its troubles hidden from the planner.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContingencySpec {
    /// The true pack.
    pub pack: PackSpec,
    /// Rust is revealed by recognize instead of being known.
    pub hide_rust: bool,
    /// Obstacles are revealed by aiming instead of being known.
    pub hide_obstacles: bool,
    /// Heads the mounted sleeve does not fit are revealed by a failed insertion.
    pub hide_mismatches: bool,
}

impl Default for ContingencySpec {
    fn default() -> Self {
        Self {
            pack: PackSpec::default(),
            hide_rust: true,
            hide_obstacles: true,
            hide_mismatches: true,
        }
    }
}

impl ContingencySpec {
    /// A random pack ([`PackSpec::random`]) with every trouble hidden.
    pub fn random(screws: usize, seed: u64, rate: f64) -> Self {
        Self {
            pack: PackSpec::random(screws, seed, rate),
            ..Self::default()
        }
    }

    /// The true problem (everything known): what a planner with hindsight would solve.
    pub fn truth(&self, world: &World) -> Result<Problem> {
        self.pack.generate(world.domain())
    }

    /// The planner's problem: the truth with the hidden troubles taken out of `:init`.
    pub fn known(&self, world: &World) -> Result<Problem> {
        let truth = self.truth(world)?;
        let p = &world.bindings().predicates;
        let mut init = truth.init.clone();
        let mounted = world.mounted_sleeve(&truth.init);
        for screw in screws(world, &truth) {
            if self.hide_rust {
                init.remove(&Atom::new(&p.rust, &[&screw]));
            }
            if self.hide_obstacles {
                init.insert(Atom::new(&p.clear, &[&screw]));
            }
            if self.hide_mismatches
                && let Some(v) = &mounted
            {
                init.retain(|a| !(a.predicate == p.fits && a.args.get(1) == Some(&screw)));
                init.insert(Atom::new(&p.fits, &[v, &screw]));
            }
        }
        Ok(truth.with_init(init))
    }
}

fn screws(world: &World, problem: &Problem) -> Vec<String> {
    let domain = world.domain();
    match domain.type_id(&world.bindings().types.screw) {
        Some(t) => problem
            .objects_of(domain, t)
            .into_iter()
            .map(str::to_string)
            .collect(),
        None => Vec::new(),
    }
}

/// Settings of the scripted world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldConfig {
    /// Probability that a primitive misses one of its effects (drawn per primitive).
    pub failure_rate: f64,
    /// Probability that the runtime reports an error instead of running a primitive.
    pub error_rate: f64,
    /// Probability that recognize identifies a head the mounted sleeve does not fit (else the
    /// failed insertion reveals it).
    pub head_recognition_rate: f64,
    /// A robot that becomes unavailable after this many primitives.
    pub outage: Option<(String, usize)>,
    /// Distance between neighbouring screws on the pack, metres.
    pub screw_spacing_m: f64,
    /// Seed of every draw.
    pub seed: u64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            failure_rate: 0.05,
            error_rate: 0.02,
            head_recognition_rate: 0.5,
            outage: None,
            screw_spacing_m: 0.12,
            seed: 0,
        }
    }
}

impl WorldConfig {
    /// Checks the probabilities and the spacing.
    pub fn validate(&self) -> Result<()> {
        for (key, v) in [
            ("failure_rate", self.failure_rate),
            ("error_rate", self.error_rate),
            ("head_recognition_rate", self.head_recognition_rate),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::InvalidValue {
                    path: inline(),
                    key: format!("world.{key}"),
                    found: v.to_string(),
                    expected: "a probability in [0, 1]".to_string(),
                });
            }
        }
        if !(self.screw_spacing_m.is_finite() && self.screw_spacing_m > 0.0) {
            return Err(Error::InvalidValue {
                path: inline(),
                key: "world.screw_spacing_m".to_string(),
                found: self.screw_spacing_m.to_string(),
                expected: "a positive distance in metres".to_string(),
            });
        }
        Ok(())
    }
}

/// Which hidden atoms of a screw the world has revealed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Revealed {
    rust: bool,
    obstacle: bool,
    head: bool,
}

/// The seeded scripted world: the true state of a [`ContingencySpec`], revealed to the monitor
/// as the primitives run, with robots whose end-effector positions follow their work.
pub struct ContingencyWorld {
    world: World,
    spec: ContingencySpec,
    config: WorldConfig,
    truth_problem: Problem,
    truth: Facts,
    believed: Facts,
    revealed: BTreeMap<String, Revealed>,
    screw_in_world: BTreeMap<String, [f64; 3]>,
    home_in_world: BTreeMap<String, [f64; 3]>,
    /// Robots moved aside by a coordination retreat, until their next primitive.
    aside: BTreeMap<String, [f64; 3]>,
    rng: StdRng,
    dispatched: usize,
    /// Primitives whose effects the world made fail, and runtime errors it raised.
    pub injected_failures: usize,
    /// Runtime errors raised.
    pub injected_errors: usize,
}

impl ContingencyWorld {
    /// The world of `spec`, with its seeded draws.
    pub fn new(world: &World, spec: &ContingencySpec, config: &WorldConfig) -> Result<Self> {
        config.validate()?;
        let truth_problem = spec.truth(world)?;
        let believed = spec.known(world)?.init;
        let domain = world.domain();
        let mut screw_in_world = BTreeMap::new();
        for (i, screw) in screws(world, &truth_problem).into_iter().enumerate() {
            // Two rows on the top of the pack, 0.5 m above the floor.
            let (row, col) = (i % 2, i / 2);
            screw_in_world.insert(
                screw,
                [
                    col as f64 * config.screw_spacing_m,
                    row as f64 * config.screw_spacing_m,
                    0.5,
                ],
            );
        }
        let mut home_in_world = BTreeMap::new();
        if let Some(robot_type) = domain.type_id(&world.bindings().types.robot) {
            for (i, robot) in truth_problem
                .objects_of(domain, robot_type)
                .iter()
                .enumerate()
            {
                // Robots wait on opposite sides of the pack, 1.2 m out.
                let side = if i % 2 == 0 { -1.2 } else { 1.2 };
                home_in_world.insert(robot.to_string(), [side, 0.0, 0.9 + 0.1 * (i / 2) as f64]);
            }
        }
        Ok(Self {
            world: world.clone(),
            spec: spec.clone(),
            config: config.clone(),
            truth: truth_problem.init.clone(),
            truth_problem,
            believed,
            revealed: BTreeMap::new(),
            screw_in_world,
            home_in_world,
            aside: BTreeMap::new(),
            rng: StdRng::seed_from_u64(config.seed ^ 0x5eed_c0de_0bad_f00d),
            dispatched: 0,
            injected_failures: 0,
            injected_errors: 0,
        })
    }

    /// The true state now.
    pub fn truth(&self) -> &Facts {
        &self.truth
    }

    /// Positions of the screws, world frame, metres.
    pub fn screws_in_world(&self) -> &BTreeMap<String, [f64; 3]> {
        &self.screw_in_world
    }

    /// Whether `atom` holds in the true state (not what the planner perceives).
    pub fn holds(&self, atom: &Atom) -> bool {
        self.truth.contains(atom)
    }

    /// Makes an atom of the true state hold or not. A runtime that simulates what a primitive
    /// physically did (an insertion that missed the head, a head the camera did not find)
    /// corrects the scripted effects with it; the next observation shows the change.
    pub fn set_fact(&mut self, atom: Atom, holds: bool) {
        if holds {
            self.truth.insert(atom);
        } else {
            self.truth.remove(&atom);
        }
    }

    /// What the neural predicates report now: the truth, except hidden atoms of screws not yet
    /// revealed, which read as the planner believed them.
    fn perceived(&self) -> Facts {
        let p = &self.world.bindings().predicates;
        let mut out = Facts::new();
        let hidden = |atom: &Atom| -> bool {
            let Some(screw) = atom.args.last() else {
                return false;
            };
            let r = self.revealed.get(screw).copied().unwrap_or_default();
            (atom.predicate == p.rust && self.spec.hide_rust && !r.rust)
                || (atom.predicate == p.clear && self.spec.hide_obstacles && !r.obstacle)
                || (atom.predicate == p.fits && self.spec.hide_mismatches && !r.head)
        };
        for atom in &self.truth {
            if !hidden(atom) {
                out.insert(atom.clone());
            }
        }
        for atom in &self.believed {
            if hidden(atom) {
                out.insert(atom.clone());
            }
        }
        out
    }

    fn robot_states(&self) -> Vec<RobotState> {
        let p = &self.world.bindings().predicates;
        self.home_in_world
            .iter()
            .map(|(robot, home)| {
                let engaged = self
                    .truth
                    .iter()
                    .find(|a| a.predicate == p.engaged && a.args.first() == Some(robot))
                    .and_then(|a| a.args.get(1))
                    .and_then(|s| self.screw_in_world.get(s));
                let ee = self.aside.get(robot).or(engaged).copied().unwrap_or(*home);
                let available = self.truth.contains(&Atom::new(&p.available, &[robot]));
                let tool = self
                    .truth
                    .iter()
                    .find(|a| a.predicate == p.mounted && a.args.first() == Some(robot))
                    .and_then(|a| a.args.get(1).cloned());
                RobotState {
                    robot: robot.clone(),
                    ee_in_world: ee,
                    available,
                    tool,
                }
            })
            .collect()
    }

    fn observation(&self, outcome: CommandOutcome) -> Observation {
        Observation {
            facts: self.perceived(),
            robots: self.robot_states(),
            targets: self.screw_in_world.clone().into_iter().collect(),
            outcome,
        }
    }

    fn reveal(&mut self, action: &str, screw: &str) {
        let a = &self.world.bindings().actions;
        let recognized_head =
            *action == a.recognize && self.rng.random::<f64>() < self.config.head_recognition_rate;
        let r = self.revealed.entry(screw.to_string()).or_default();
        if *action == a.recognize {
            r.rust = true;
            r.head |= recognized_head;
        }
        if *action == a.aim_vision || *action == a.aim_force || *action == a.aim_shared {
            r.obstacle = true;
        }
        if *action == a.insert {
            r.head = true;
        }
    }

    fn run_primitive(
        &mut self,
        step: &crate::plan::Step,
    ) -> std::result::Result<(), Box<dyn std::error::Error + Send + Sync>> {
        self.dispatched += 1;
        let domain = self.world.domain().clone();
        let b = self.world.bindings().clone();
        if let Some(robot) = self.world.robot_of(step) {
            self.aside.remove(robot);
        }
        if self.rng.random::<f64>() < self.config.error_rate {
            self.injected_errors += 1;
            return Err(format!("controller error during {step}").into());
        }
        let ground = instantiate(&domain, &self.truth_problem, step, 0, None)
            .map_err(|reason| reason.to_string())?;
        if let Some(screw) = self.world.screw_of(step) {
            let screw = screw.to_string();
            self.reveal(&step.action, &screw);
            let unmet = ground.unmet(&self.truth);
            if !unmet.is_empty() {
                // The failure shows its cause: a hidden rust, obstacle or head it ran into is
                // observed from now on.
                let p = &b.predicates;
                for lit in &unmet {
                    if let Some(s) = lit.atom.args.last() {
                        let r = self.revealed.entry(s.clone()).or_default();
                        r.rust |= lit.atom.predicate == p.rust;
                        r.obstacle |= lit.atom.predicate == p.clear;
                        r.head |= lit.atom.predicate == p.fits;
                    }
                }
                if step.action == b.actions.insert {
                    // The sleeve went down on a head it does not fit (or a rusted one): the tool
                    // is at contact height, nothing is clamped.
                    if let Some(robot) = self.world.robot_of(step) {
                        self.truth
                            .remove(&Atom::new(&b.predicates.above, &[robot, &screw]));
                    }
                    return Ok(());
                }
                let unmet: Vec<String> = unmet.iter().map(ToString::to_string).collect();
                return Err(format!("{step} cannot run: {}", unmet.join(", ")).into());
            }
        }
        let mut next = ground.apply(&self.truth);
        if self.rng.random::<f64>() < self.config.failure_rate {
            let perceived: Vec<(Atom, bool)> = ground
                .add
                .iter()
                .map(|a| (a.clone(), true))
                .chain(ground.del.iter().map(|a| (a.clone(), false)))
                .filter(|(a, _)| b.knowledge(&a.predicate) == Knowledge::Perceived)
                .filter(|(a, _)| self.truth.contains(a) != next.contains(a))
                .collect();
            if !perceived.is_empty() {
                let (atom, added) = &perceived[self.rng.random_range(0..perceived.len())];
                if *added {
                    next.remove(atom);
                } else {
                    next.insert(atom.clone());
                }
                self.injected_failures += 1;
            }
        }
        self.truth = next;
        if let Some((robot, after)) = &self.config.outage
            && self.dispatched >= *after
        {
            self.truth
                .remove(&Atom::new(&b.predicates.available, &[robot]));
        }
        Ok(())
    }
}

impl StateSource for ContingencyWorld {
    fn observe(
        &mut self,
    ) -> std::result::Result<Observation, Box<dyn std::error::Error + Send + Sync>> {
        Ok(self.observation(CommandOutcome::Completed))
    }

    fn execute(
        &mut self,
        command: &Command,
    ) -> std::result::Result<Observation, Box<dyn std::error::Error + Send + Sync>> {
        match command {
            Command::Coordinate { action, .. } => {
                if let CoordinationAction::Retreat {
                    robot,
                    away_from,
                    clearance_m,
                } = action
                {
                    let states = self.robot_states();
                    let from = states
                        .iter()
                        .find(|r| r.robot == *robot)
                        .map(|r| r.ee_in_world);
                    let p = &self.world.bindings().predicates;
                    let engaged = self
                        .truth
                        .iter()
                        .find(|a| a.predicate == p.engaged && a.args.first() == Some(robot))
                        .and_then(|a| a.args.get(1).cloned());
                    let target = away_from
                        .clone()
                        .or(engaged)
                        .and_then(|s| self.screw_in_world.get(&s))
                        .copied();
                    // The robot backs off from the screw toward its home side, so two robots
                    // that leave one screw end up on opposite sides of it; one already far
                    // enough stays where it is.
                    let home = self.home_in_world.get(robot).copied();
                    if let (Some(from), Some(target), Some(home)) = (from, target, home) {
                        let aside = if distance(&from, &target) >= *clearance_m {
                            from
                        } else {
                            let d = distance(&home, &target).max(1e-9);
                            std::array::from_fn(|i| {
                                target[i] + (home[i] - target[i]) / d * clearance_m
                            })
                        };
                        self.aside.insert(robot.clone(), aside);
                    }
                }
            }
            Command::Primitive { step, .. } => {
                self.run_primitive(&step.step)?;
            }
            Command::Finish { .. } => {}
        }
        Ok(self.observation(CommandOutcome::Completed))
    }
}
