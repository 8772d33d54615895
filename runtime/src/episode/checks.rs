//! The runtime's own rule checks for the perceiving cell (the world model's
//! [`RuntimeChecks`] seam): rule 15 (a fused fine pose before every insertion of a detachable
//! screw), rule 16 (every reading's sensor data logged beside it, and a disagreement between
//! vision and force resolved by the cross-validation path) and rule 24 (the primitive's
//! target solved and verified before it is dispatched).
//!
//! The checks and the cell share one [`Shared`]: the cell publishes what its perception knows
//! and what the last primitive logged; the checks plan the targets the cell then executes, so
//! the configuration that passed the check is the one sent.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;

use unbolt_world::{AssignedStep, Observation, RuntimeCheck, RuntimeChecks, World};

use super::reach::{Planned, Reach, Stage};
use crate::error::Result;

/// A robot engaged on a screw.
pub(crate) type Key = (String, String);

/// What the checks know of one engagement.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct View {
    /// How far the tool has moved since it arrived (tool frame, `[x, y, tilt_x, tilt_y]`).
    pub applied: [f64; 4],
    /// Readings the filter accepted since the tool arrived.
    pub accepted: u32,
    /// Whether the filter's estimate is finite.
    pub finite: bool,
}

/// What one primitive logged (rule 16).
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Audit {
    /// Readings it produced.
    pub readings: u32,
    /// What a reading refers to that was not logged (`vision 3: /camera/color 7`).
    pub missing: Vec<String>,
    /// Force readings that disagreed with vision and were not followed by the
    /// cross-validation path.
    pub unresolved: u32,
}

/// State shared by the cell and its checks.
pub(crate) struct Shared {
    pub reach: Reach,
    pub views: BTreeMap<Key, View>,
    /// The configuration rule 24 verified for the primitive about to run.
    pub planned: Option<(Key, Stage, Planned)>,
    /// What the last primitive logged.
    pub audit: Option<Audit>,
}

impl Shared {
    pub fn new(reach: Reach) -> Rc<RefCell<Self>> {
        Rc::new(RefCell::new(Self {
            reach,
            views: BTreeMap::new(),
            planned: None,
            audit: None,
        }))
    }

    /// The target of `key`'s tool at `stage`, solved and verified; `None` when the robot is
    /// not one the cell moves or the screw is unknown.
    pub fn plan(&mut self, key: &Key, stage: Stage) -> Result<Option<Planned>> {
        let applied = self.views.get(key).map_or([0.0; 4], |v| v.applied);
        match self.reach.target(&key.0, &key.1, applied, stage) {
            Some(target) => Ok(Some(self.reach.plan(&key.0, &target)?)),
            None => Ok(None),
        }
    }
}

/// Which stage of a tool target an action moves to, if it moves the tool to a screw.
pub(crate) fn stage_of(world: &World, action: &str) -> Option<Stage> {
    let a = &world.bindings().actions;
    if [&a.approach, &a.aim_shared, &a.aim_vision, &a.aim_force]
        .iter()
        .any(|x| *x == action)
    {
        Some(Stage::Aim)
    } else if [&a.insert, &a.feed_cutter, &a.cut]
        .iter()
        .any(|x| *x == action)
    {
        Some(Stage::Contact)
    } else {
        None
    }
}

/// The key of a step acting on a screw.
pub(crate) fn key_of(world: &World, step: &AssignedStep) -> Option<Key> {
    let screw = world.screw_of(&step.step)?;
    Some((step.robot.clone(), screw.to_string()))
}

/// The perceiving cell's checks (see the module's documentation).
pub struct CellChecks {
    pub(crate) shared: Rc<RefCell<Shared>>,
    pub(crate) world: World,
}

impl RuntimeChecks for CellChecks {
    fn fine_pose(&mut self, step: &AssignedStep, _now: &Observation) -> Option<RuntimeCheck> {
        let key = key_of(&self.world, step)?;
        let shared = self.shared.borrow();
        let view = shared.views.get(&key).copied().unwrap_or_default();
        let passed = view.accepted > 0 && view.finite;
        Some(RuntimeCheck {
            passed,
            detail: if passed {
                format!(
                    "{} on {}: fused pose from {} accepted reading(s)",
                    key.0, key.1, view.accepted
                )
            } else {
                format!(
                    "{} on {}: no fused fine pose (accepted readings {}, finite {})",
                    key.0, key.1, view.accepted, view.finite
                )
            },
        })
    }

    fn logs(&mut self, _step: &AssignedStep, _after: &Observation) -> Option<RuntimeCheck> {
        let audit = self.shared.borrow_mut().audit.take()?;
        if audit.readings == 0 {
            return None;
        }
        let passed = audit.missing.is_empty() && audit.unresolved == 0;
        Some(RuntimeCheck {
            passed,
            detail: if passed {
                format!(
                    "{} reading(s), each with its sensor data logged; disagreements resolved",
                    audit.readings
                )
            } else {
                format!(
                    "{} reading(s): missing {:?}, {} unresolved disagreement(s)",
                    audit.readings, audit.missing, audit.unresolved
                )
            },
        })
    }

    fn target_feasible(&mut self, step: &AssignedStep, _now: &Observation) -> Option<RuntimeCheck> {
        let stage = stage_of(&self.world, &step.step.action)?;
        let key = key_of(&self.world, step)?;
        let mut shared = self.shared.borrow_mut();
        if !shared.reach.moves(&key.0) {
            return None;
        }
        let check = match shared.plan(&key, stage) {
            Ok(Some(planned)) => {
                let check = RuntimeCheck {
                    passed: planned.verified,
                    detail: planned.detail(),
                };
                shared.planned = Some((key, stage, planned));
                check
            }
            Ok(None) => return None,
            Err(e) => RuntimeCheck {
                passed: false,
                detail: format!("{} on {}: {e}", key.0, key.1),
            },
        };
        Some(check)
    }
}
