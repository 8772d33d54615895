//! The Checkable Prior Rule Set (CPRS, the paper's Appendix A, Fig. A.11): 24 task-critical
//! rules, what verifies each, where it is checked, and runtime counters. RCR = verifiable /
//! critical counts the rules whose check is actually wired to code; RRCR = passed / checked.

use serde::Serialize;

use crate::error::{Error, Result};

/// Number of rules in the CPRS.
pub const RULE_COUNT: usize = 24;

/// Where a rule is checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "crate", content = "site", rename_all = "snake_case")]
pub enum Hook {
    /// Checked inside this crate, at the named site.
    World(&'static str),
    /// Checked by another crate, which calls [`RuleLedger::record`] and declares the hook with
    /// [`RuleLedger::wire`]; the string says where the check belongs.
    External(&'static str),
}

/// One rule of the CPRS.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Rule {
    /// Number in Fig. A.11 (1-based).
    pub id: u8,
    /// The rule, as in Fig. A.11.
    pub description: &'static str,
    /// What verifies it, as in Fig. A.11.
    pub verified_by: &'static str,
    /// Where the check runs.
    pub hook: Hook,
}

const fn world(
    id: u8,
    description: &'static str,
    verified_by: &'static str,
    site: &'static str,
) -> Rule {
    Rule {
        id,
        description,
        verified_by,
        hook: Hook::World(site),
    }
}

/// The 24 rules of Fig. A.11 with their hooks.
pub const CPRS: [Rule; RULE_COUNT] = [
    world(
        1,
        "The coarse pose of the target must be known before task initiation.",
        "neural predicate have_coarse_pose",
        "monitor: precondition of move",
    ),
    world(
        2,
        "Coarse motion must be executed in local coordinate frame (eye-in-hand).",
        "neural predicate near_screw",
        "monitor: preconditions of aim_v, aim_f",
    ),
    world(
        3,
        "Target detection must follow coarse positioning.",
        "neural predicate above_screw",
        "monitor: preconditions of recognize, insert, clean_obs, insert_cut",
    ),
    world(
        4,
        "Fine positioning should prioritize vision.",
        "neural predicate pattern",
        "monitor: precondition (not (pattern)) of aim_v",
    ),
    world(
        5,
        "Force-based exploration should be triggered if vision fails.",
        "neural predicate pattern",
        "monitor: precondition (pattern) of aim_f",
    ),
    world(
        6,
        "Precise pose must be known before disassembly attribute judgment.",
        "neural predicate target_aim",
        "monitor: preconditions of recognize, insert, insert_cut, aim",
    ),
    world(
        7,
        "Disassembly object attributes must be recognized (detachable/non-detachable).",
        "neural predicate complete_recognize",
        "monitor: preconditions of insert, change, insert_cut",
    ),
    world(
        8,
        "Rusted or mechanically damaged bolts are categorized as non-detachable.",
        "neural predicate target_rust",
        "monitor: rust preconditions of insert, change, disassemble, quick_dis, insert_cut, cut",
    ),
    world(
        9,
        "For detachable connections, sleeve must match screw type.",
        "neural predicate target_match",
        "monitor: (mounted ?v) (fits ?v ?s) preconditions of insert",
    ),
    world(
        10,
        "If sleeve mismatches, replanning with replacement is required.",
        "neural predicate exist_sleeve",
        "monitor: sleeve preconditions of change",
    ),
    world(
        11,
        "Similar familiar scenes allow quick disassembly logic.",
        "neural predicate familiar_scenes",
        "monitor: familiar_scenes preconditions of quick_dis, disassemble",
    ),
    world(
        12,
        "Before insertion, obstacle clearance must be verified.",
        "neural predicate target_clear",
        "monitor: target_clear preconditions of recognize, clean_obs",
    ),
    world(
        13,
        "After cutting, detachability must be re-evaluated.",
        "neural predicate target_rust",
        "monitor: Done_k of cut (target_rust observed false)",
    ),
    world(
        14,
        "Post-disassembly state must update to disassembled==true.",
        "neural predicate disassembled",
        "monitor: Done_k of disassemble, quick_dis",
    ),
    Rule {
        id: 15,
        description: "Fine pose estimation must precede insertion in detachable connections.",
        verified_by: "multimodal fusion + Kalman filter",
        hook: Hook::External("unbolt-predicates: vision-force Kalman fusion before insert"),
    },
    Rule {
        id: 16,
        description: "Vision-force logs must be preserved and cross-validated.",
        verified_by: "multimodal cross-validation",
        hook: Hook::External("runtime episode log + unbolt-predicates cross-validation"),
    },
    world(
        17,
        "Task assignment must consider robot-specific capabilities.",
        "Task Assignment Agent",
        "assign: every step goes to a robot whose library holds it",
    ),
    world(
        18,
        "Multi-robot coordination and collision avoidance must be considered",
        "Task Assignment Agent",
        "assign: one coordination segment per boundary; safety distance checks (eq. 14)",
    ),
    world(
        19,
        "non-detachable connections require pose sharing among robots.",
        "Task Assignment Agent",
        "assign: segments handing over a rusted screw share its pose",
    ),
    world(
        20,
        "LLM outputs must be constrained by symbolic verification.",
        "Symbol Check Agent",
        "agent: every proposal passes the checker",
    ),
    world(
        21,
        "Action sequence must adapt based on neural predicate states (heuristic search).",
        "Heuristic Search Agent",
        "monitor: replanning from the observed state when preconditions fail",
    ),
    world(
        22,
        "Planning must reference prior successful experience.",
        "Heuristic Search Agent",
        "agent: example proposer draws each screw's steps from the experience library",
    ),
    world(
        23,
        "Post-action state must match expected symbolic effects.",
        "real-time status checking",
        "monitor: Done_k = Eff(α_k) ⊆ σ_t after each primitive (eq. 12)",
    ),
    Rule {
        id: 24,
        description: "For execution robots, the target point should satisfy physical principles such as kinematic reachability, solvable inverse kinematics, and collision-free conditions.",
        verified_by: "KINNs",
        hook: Hook::External("unbolt-kinematics verify() on every configuration sent to a robot"),
    },
];

/// The rule checked by a precondition literal of an action in the monitor, by predicate.
pub(crate) fn precondition_rule(action: &str, predicate: &str, positive: bool) -> Option<u8> {
    Some(match (predicate, action) {
        ("have_coarse_pose", _) => 1,
        ("near_screw", "aim_v" | "aim_f") => 2,
        ("above_screw", _) => 3,
        ("pattern", "aim_v") if !positive => 4,
        ("pattern", "aim_f") if positive => 5,
        ("target_aim", _) => 6,
        ("complete_recognize", _) => 7,
        ("target_rust", _) => 8,
        ("mounted" | "fits", "insert") => 9,
        ("mounted" | "fits", "change") => 10,
        ("familiar_scenes", _) => 11,
        ("target_clear", _) => 12,
        _ => return None,
    })
}

/// Counters of one rule.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RuleCounter {
    /// Checks run.
    pub checked: u64,
    /// Checks whose condition held.
    pub passed: u64,
    /// Checks whose condition failed (the step was blocked, not executed).
    pub failed: u64,
}

/// Runtime counters of every rule, and which external hooks are wired.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RuleLedger {
    counters: [RuleCounter; RULE_COUNT],
    external_sites: [Option<String>; RULE_COUNT],
}

impl Default for RuleLedger {
    fn default() -> Self {
        Self::new()
    }
}

/// A rule's entry in a report.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RuleEntry {
    /// The rule.
    #[serde(flatten)]
    pub rule: Rule,
    /// Whether a check is wired to code (counts toward RCR).
    pub wired: bool,
    /// For an external hook: the site that declared it.
    pub wired_at: Option<String>,
    /// Counters.
    #[serde(flatten)]
    pub counter: RuleCounter,
}

/// RCR, RRCR and every rule's counters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RuleReport {
    /// N_critical: rules in the CPRS.
    pub critical: usize,
    /// N_verifiable: rules whose check is wired to code.
    pub verifiable: usize,
    /// RCR = verifiable / critical.
    pub rcr: f64,
    /// Rules checked at least once.
    pub exercised: usize,
    /// Total checks.
    pub checked: u64,
    /// Checks that passed.
    pub passed: u64,
    /// RRCR = passed / checked (`None` before any check).
    pub rrcr: Option<f64>,
    /// Per rule.
    pub rules: Vec<RuleEntry>,
}

fn index(rule: u8) -> Result<usize> {
    let i = usize::from(rule);
    if (1..=RULE_COUNT).contains(&i) {
        Ok(i - 1)
    } else {
        Err(Error::Invalid {
            what: "rule",
            found: rule.to_string(),
            reason: format!("the CPRS numbers its rules 1..={RULE_COUNT}"),
        })
    }
}

impl RuleLedger {
    /// Empty counters; the rules checked in this crate are wired, external ones are not yet.
    pub fn new() -> Self {
        Self {
            counters: [RuleCounter::default(); RULE_COUNT],
            external_sites: Default::default(),
        }
    }

    /// Declares that `site` (in another crate) checks `rule` and records it here.
    pub fn wire(&mut self, rule: u8, site: &str) -> Result<()> {
        let i = index(rule)?;
        self.external_sites[i] = Some(site.to_string());
        Ok(())
    }

    /// Records one check of `rule`.
    pub fn record(&mut self, rule: u8, passed: bool) -> Result<()> {
        let i = index(rule)?;
        self.record_index(i, passed);
        Ok(())
    }

    /// Records a check of a rule known to be in range (the crate's own hooks).
    pub(crate) fn hit(&mut self, rule: u8, passed: bool) {
        let i = usize::from(rule).saturating_sub(1).min(RULE_COUNT - 1);
        self.record_index(i, passed);
    }

    fn record_index(&mut self, i: usize, passed: bool) {
        let c = &mut self.counters[i];
        c.checked += 1;
        if passed {
            c.passed += 1;
        } else {
            c.failed += 1;
        }
    }

    /// The counters of `rule`.
    pub fn counter(&self, rule: u8) -> Result<RuleCounter> {
        Ok(self.counters[index(rule)?])
    }

    /// Adds another ledger's counters and wiring.
    pub fn merge(&mut self, other: &RuleLedger) {
        for i in 0..RULE_COUNT {
            let (a, b) = (&mut self.counters[i], other.counters[i]);
            a.checked += b.checked;
            a.passed += b.passed;
            a.failed += b.failed;
            if self.external_sites[i].is_none() {
                self.external_sites[i].clone_from(&other.external_sites[i]);
            }
        }
    }

    /// RCR, RRCR and the per-rule table.
    pub fn report(&self) -> RuleReport {
        let rules: Vec<RuleEntry> = CPRS
            .iter()
            .enumerate()
            .map(|(i, rule)| {
                let wired = matches!(rule.hook, Hook::World(_)) || self.external_sites[i].is_some();
                RuleEntry {
                    rule: *rule,
                    wired,
                    wired_at: self.external_sites[i].clone(),
                    counter: self.counters[i],
                }
            })
            .collect();
        let verifiable = rules.iter().filter(|r| r.wired).count();
        let checked: u64 = self.counters.iter().map(|c| c.checked).sum();
        let passed: u64 = self.counters.iter().map(|c| c.passed).sum();
        RuleReport {
            critical: RULE_COUNT,
            verifiable,
            rcr: verifiable as f64 / RULE_COUNT as f64,
            exercised: self.counters.iter().filter(|c| c.checked > 0).count(),
            checked,
            passed,
            rrcr: (checked > 0).then(|| passed as f64 / checked as f64),
            rules,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rcr_counts_wired_hooks() {
        let mut ledger = RuleLedger::new();
        // Rules 15, 16 and 24 are checked outside this crate.
        assert_eq!(ledger.report().verifiable, 21);
        ledger.wire(24, "unbolt-kinematics verify").unwrap();
        let report = ledger.report();
        assert_eq!(report.verifiable, 22);
        assert!((report.rcr - 22.0 / 24.0).abs() < 1e-12);
        assert_eq!(report.rrcr, None);
        ledger.record(24, true).unwrap();
        ledger.record(24, false).unwrap();
        ledger.record(1, true).unwrap();
        let report = ledger.report();
        assert_eq!((report.checked, report.passed, report.exercised), (3, 2, 2));
        assert!((report.rrcr.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        assert!(ledger.record(25, true).is_err());
        assert!(ledger.record(0, true).is_err());
    }

    #[test]
    fn ids_are_in_order() {
        for (i, r) in CPRS.iter().enumerate() {
            assert_eq!(usize::from(r.id), i + 1);
        }
    }
}
