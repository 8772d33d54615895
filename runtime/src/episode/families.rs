//! The §5.4 deployment task families, as packs and disturbances of the perceiving cell.
//!
//! The paper deployed four single-robot task families (large-scale autonomous disassembly,
//! disassembly under scheduling constraints, with obstacle interference, with several screw
//! types needing sleeve changes) and one multi-robot family (rusted or worn screws, cut by the
//! SAU before the MAU removes them), on real packs with rust, worn heads, reflections, changing
//! light, obstacles and occasional execution deviations. Each family here is a pack
//! distribution (screw count, per-screw probabilities of the hidden troubles) and the cell's
//! disturbances on top of the line scenes; the same perceiving cell, world model, checks and
//! logs run every family. How each family is read is stated in [`Family::describe`].

use serde::{Deserialize, Serialize};
use unbolt_world::PackSpec;

use super::cell::Disturbances;
use super::line::{LineRun, Troubles};
use crate::error::{Error, Result};

/// One §5.4 task family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Family {
    /// Large-scale autonomous disassembly: many screws, no hidden troubles.
    LargeScale,
    /// Disassembly under scheduling constraints.
    Scheduling,
    /// Disassembly with obstacle interference.
    Obstacles,
    /// Several screw types, needing sleeve changes.
    MixedScrews,
    /// Multi-robot removal of rusted or worn screws.
    Rusted,
}

/// Rate of each disturbance per event in every family (illumination and reflections per
/// frame, an obstacle per engagement, a slip per insertion, a dropout per aim).
pub const DEPLOYMENT_DISTURBANCE_RATE: f64 = 0.05;

impl Family {
    /// Every family, single-robot ones first.
    pub const ALL: [Family; 5] = [
        Family::LargeScale,
        Family::Scheduling,
        Family::Obstacles,
        Family::MixedScrews,
        Family::Rusted,
    ];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Family::LargeScale => "large-scale",
            Family::Scheduling => "scheduling",
            Family::Obstacles => "obstacles",
            Family::MixedScrews => "mixed-screws",
            Family::Rusted => "rusted",
        }
    }

    /// Whether the family needs both robots (the paper's multi-robot tasks).
    pub fn multi_robot(self) -> bool {
        self == Family::Rusted
    }

    /// How the family is simulated.
    pub fn describe(self) -> &'static str {
        match self {
            Family::LargeScale => {
                "12-24 screws per pack, no hidden troubles: the MAU removes every screw"
            }
            Family::Scheduling => {
                "6-12 screws, a quarter of them in familiar scenes (quick disassembly may be \
                 scheduled instead of the full sequence), and the world's own effect failures \
                 (5 % of primitives) and controller errors (2 %) on: the remaining sequence is \
                 re-planned and re-scheduled after every primitive that did not do what it \
                 should"
            }
            Family::Obstacles => {
                "6-12 screws, 30 % behind a hidden obstacle (revealed by the insertion that \
                 runs into it, cleared by clean_obs) besides the obstacles that appear"
            }
            Family::MixedScrews => {
                "6-12 screws, 40 % with a head the mounted sleeve does not fit (revealed by \
                 recognition or by a failed insertion), 3-4 sleeves in the rack"
            }
            Family::Rusted => {
                "4-8 screws, 40 % rusted or worn past unscrewing (hidden until recognised): \
                 the SAU aims on the shared pose and cuts a slot, then the MAU removes it"
            }
        }
    }

    /// The family's settings over `base` (its model store, seed, episodes, KINN models,
    /// proposer and monitor are kept; packs, troubles, disturbances and world rates are the
    /// family's).
    pub fn settings(self, base: &LineRun) -> LineRun {
        let mut s = base.clone();
        s.family = Some(self);
        s.cell.disturbances = Disturbances::all(DEPLOYMENT_DISTURBANCE_RATE);
        // A single-robot task has the MAU alone: the SAU is out of service throughout.
        s.unavailable = if self.multi_robot() {
            Vec::new()
        } else {
            vec![unbolt_world::SAU.to_string()]
        };
        let none = Troubles::default();
        match self {
            Family::LargeScale => {
                s.screws = (12, 24);
                s.troubles = Some(none);
            }
            Family::Scheduling => {
                s.screws = (6, 12);
                s.troubles = Some(Troubles {
                    familiar: 0.25,
                    ..none
                });
                s.world.failure_rate = 0.05;
                s.world.error_rate = 0.02;
            }
            Family::Obstacles => {
                s.screws = (6, 12);
                s.troubles = Some(Troubles {
                    obstacles: 0.3,
                    ..none
                });
            }
            Family::MixedScrews => {
                s.screws = (6, 12);
                s.troubles = Some(Troubles {
                    mismatched: 0.4,
                    sleeves: (3, 4),
                    ..none
                });
            }
            Family::Rusted => {
                s.screws = (4, 8);
                s.troubles = Some(Troubles {
                    rusted: 0.4,
                    ..none
                });
            }
        }
        // The replan cap of a single-screw episode (§5.3) for every screw of the largest pack.
        s.monitor.max_replans = REPLANS_PER_SCREW * s.screws.1;
        s
    }
}

/// Replans a family's episode may make per screw of its largest pack (the §5.3 protocol caps a
/// single-screw episode at 10; a pack of n screws gets n times a smaller share, so that an
/// episode still ends when it keeps failing).
pub const REPLANS_PER_SCREW: usize = 4;

impl std::fmt::Display for Family {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Family {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Family::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| Error::InvalidSetting {
                key: "family".to_string(),
                reason: format!(
                    "unknown task family `{s}` (known: {})",
                    Family::ALL.map(Family::name).join(", ")
                ),
            })
    }
}

/// A pack of `screws` screws with each hidden trouble drawn per screw at its probability.
pub(crate) fn pack_spec(screws: usize, seed: u64, t: &Troubles) -> PackSpec {
    use unbolt_store::seed::{of_text, stream, unit_f64};
    let count = |name: &str, p: f64| {
        let base = of_text(seed, name);
        (0..screws)
            .filter(|&i| unit_f64(stream(base, i as u64)) < p)
            .count()
    };
    let (lo, hi) = t.sleeves;
    let span = (hi - lo + 1) as u64;
    let sleeves = lo + (stream(of_text(seed, "pack.sleeves"), 0) % span.max(1)) as usize;
    PackSpec {
        screws,
        rusted: count("pack.rusted", t.rusted),
        obstacles: count("pack.obstacles", t.obstacles),
        sleeves,
        mismatched: count("pack.mismatched", t.mismatched),
        familiar: count("pack.familiar", t.familiar),
        unlocated: 0,
        seed,
    }
}
