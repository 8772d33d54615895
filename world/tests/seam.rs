//! The monitor's seam: the paper's monitoring examples, runtime errors, robots that drop out,
//! the runtime's own checks, live-pose separation, and the stepwise API itself.

use unbolt_world::{
    AssignedStep, Atom, Command, CommandOutcome, ContingencySpec, ContingencyWorld,
    CoordinationAction, Decision, Gate, Literal, Monitor, MonitorConfig, NoRuntimeChecks,
    Observation, PackSpec, Problem, RobotState, RuntimeCheck, RuntimeChecks, ScriptedSource,
    SearchConfig, SymbolicSearch, Task, World, WorldConfig, run,
};

fn world() -> World {
    World::disassembly().expect("test fixture")
}

fn lit(positive: bool, predicate: &str, args: &[&str]) -> Literal {
    Literal {
        positive,
        atom: Atom::new(predicate, args),
    }
}

fn pack(w: &World, spec: PackSpec) -> Problem {
    spec.generate(w.domain()).expect("test fixture")
}

fn one_screw(w: &World) -> Problem {
    pack(
        w,
        PackSpec {
            screws: 1,
            ..PackSpec::default()
        },
    )
}

fn clamp_failure() -> Vec<Literal> {
    vec![
        lit(false, "clamped", &["mau", "s1"]),
        lit(false, "target_aim", &["mau", "s1"]),
    ]
}

fn plans(decisions: &[Decision]) -> Vec<Vec<String>> {
    decisions
        .iter()
        .filter_map(|d| match d {
            Decision::Planned { plan, .. } => Some(plan.clone()),
            _ => None,
        })
        .collect()
}

fn dispatched(source: &ScriptedSource) -> Vec<String> {
    source
        .dispatched
        .iter()
        .map(|(s, r)| format!("{s}@{r}"))
        .collect()
}

#[test]
fn the_missed_insertion_example() {
    // Section 4.3: the plan {Move, Aim_V, Recognize, Insert, Disassemble}; Insert misses
    // (clamped observed false, the visual aim was wrong); pattern still holds, so the replan is
    // {Aim_F, Insert, Disassemble}.
    let w = world();
    let p = one_screw(&w);
    let mut proposer = SymbolicSearch::new(SearchConfig::astar());
    let mut checks = NoRuntimeChecks;
    let mut monitor =
        Monitor::new(&w, &p, MonitorConfig::default(), &mut proposer, &mut checks).unwrap();
    let mut source =
        ScriptedSource::new(p.init.clone()).deviate("(insert mau s1 v1)", 0, clamp_failure());
    let episode = run(&mut monitor, &mut source).unwrap();
    assert!(episode.success);
    assert_eq!(episode.replans, 1);
    let plans = plans(&episode.decisions);
    assert_eq!(
        plans[0],
        [
            "(move mau s1)",
            "(aim_v mau s1)",
            "(recognize mau s1)",
            "(insert mau s1 v1)",
            "(disassemble mau s1)"
        ]
    );
    assert_eq!(
        plans[1],
        [
            "(aim_f mau s1)",
            "(insert mau s1 v1)",
            "(disassemble mau s1)"
        ]
    );
    assert!(episode.decisions.iter().any(|d| matches!(
        d,
        Decision::NotDone { action, missing, .. }
            if action == "(insert mau s1 v1)" && missing == &["(clamped mau s1)"]
    )));
    assert!(episode.decisions.iter().any(|d| matches!(
        d,
        Decision::PreconditionsFailed { action, unmet, .. }
            if action == "(disassemble mau s1)" && unmet == &["(clamped mau s1)"]
    )));
    assert_eq!(source.dispatched.len(), 7);
    let ledger = monitor.ledger();
    // Done_k caught the missed insertion (enforced: nothing went ahead as if clamped), the
    // missing clamp blocked the disassembly, and the monitor replanned (rule 21).
    let c23 = ledger.counter(23).unwrap();
    assert_eq!((c23.checked, c23.enforced, c23.violated), (7, 1, 0));
    assert_eq!(ledger.counter(21).unwrap().compliant, 1);
    assert_eq!(ledger.counter(14).unwrap().compliant, 1);
}

#[test]
fn a_rust_found_by_recognize_goes_to_the_sau_with_its_pose() {
    let w = world();
    let p = one_screw(&w);
    let mut proposer = SymbolicSearch::new(SearchConfig::gbfs());
    let mut checks = NoRuntimeChecks;
    let mut monitor =
        Monitor::new(&w, &p, MonitorConfig::default(), &mut proposer, &mut checks).unwrap();
    let mut source = ScriptedSource::new(p.init.clone()).deviate(
        "(recognize mau s1)",
        0,
        vec![lit(true, "target_rust", &["s1"])],
    );
    let episode = run(&mut monitor, &mut source).unwrap();
    assert!(episode.success, "{:#?}", episode.decisions);
    assert_eq!(episode.replans, 1);
    assert_eq!(
        dispatched(&source),
        [
            "(move mau s1)@mau",
            "(aim_v mau s1)@mau",
            "(recognize mau s1)@mau",
            "(aim sau s1 mau)@sau",
            "(insert_cut sau s1)@sau",
            "(cut sau s1 mau v1)@sau",
            "(insert mau s1 v1)@mau",
            "(disassemble mau s1)@mau"
        ]
    );
    // Two boundaries, each with a pose hand-over and a retreat, run as steps.
    let kinds: Vec<&str> = source
        .coordinated
        .iter()
        .map(|(_, a)| match a {
            CoordinationAction::SharePose { .. } => "share",
            CoordinationAction::Retreat { .. } => "retreat",
        })
        .collect();
    assert_eq!(kinds, ["share", "retreat", "share", "retreat"]);
    let ledger = monitor.ledger();
    assert_eq!(ledger.counter(13).unwrap().compliant, 1);
    assert_eq!(
        ledger.counter(8).unwrap().enforced,
        1,
        "insert blocked by rust"
    );
    // The rusted screw's pose reached the SAU before each of its three primitives.
    assert!(ledger.counter(19).unwrap().compliant >= 3);
    assert_eq!(ledger.counter(19).unwrap().violated, 0);
}

#[test]
fn the_replan_cap_stops_an_episode() {
    let w = world();
    let p = one_screw(&w);
    let config = MonitorConfig {
        max_replans: 2,
        ..MonitorConfig::default()
    };
    let mut proposer = SymbolicSearch::new(SearchConfig::gbfs());
    let mut checks = NoRuntimeChecks;
    let mut monitor = Monitor::new(&w, &p, config, &mut proposer, &mut checks).unwrap();
    let mut source = ScriptedSource::new(p.init.clone());
    for n in 0..10 {
        source = source.deviate("(insert mau s1 v1)", n, clamp_failure());
    }
    let episode = run(&mut monitor, &mut source).unwrap();
    assert!(!episode.success);
    assert_eq!(episode.replans, 2);
    assert!(matches!(
        episode.decisions.last(),
        Some(Decision::GaveUp { reason }) if reason.contains("cap")
    ));
}

#[test]
fn a_runtime_error_is_a_failed_primitive_and_a_replan() {
    let w = world();
    let p = one_screw(&w);
    let mut proposer = SymbolicSearch::new(SearchConfig::gbfs());
    let mut checks = NoRuntimeChecks;
    let mut monitor =
        Monitor::new(&w, &p, MonitorConfig::default(), &mut proposer, &mut checks).unwrap();
    let mut source =
        ScriptedSource::new(p.init.clone()).fail("(insert mau s1 v1)", 0, "joint 3 overcurrent");
    let episode = run(&mut monitor, &mut source).unwrap();
    assert!(episode.success);
    assert_eq!((episode.failed_primitives, episode.replans), (1, 1));
    assert!(episode.decisions.iter().any(|d| matches!(
        d,
        Decision::PrimitiveFailed { error, .. } if error == "joint 3 overcurrent"
    )));
    // Nothing changed, so the replan simply tries the insertion again.
    assert_eq!(
        source
            .dispatched
            .iter()
            .filter(|(s, _)| s == "(insert mau s1 v1)")
            .count(),
        2
    );
}

fn robot(name: &str, at: [f64; 3], available: bool) -> RobotState {
    RobotState {
        robot: name.to_string(),
        ee_in_world: at,
        available,
        tool: None,
    }
}

#[test]
fn a_robot_that_drops_out_is_left_out_of_the_replan() {
    let w = world();
    let rusted = pack(
        &w,
        PackSpec {
            screws: 2,
            rusted: 1,
            seed: 4,
            ..PackSpec::default()
        },
    );
    let rusted_screw = rusted
        .init
        .iter()
        .find(|a| a.predicate == "target_rust")
        .map(|a| a.args[0].clone())
        .unwrap();
    let mut proposer = SymbolicSearch::new(SearchConfig::gbfs());
    let mut checks = NoRuntimeChecks;
    let mut monitor = Monitor::new(
        &w,
        &rusted,
        MonitorConfig::default(),
        &mut proposer,
        &mut checks,
    )
    .unwrap();
    // Both robots up, far apart; the SAU stops after the second primitive.
    let mau = robot("mau", [-1.0, 0.0, 0.9], true);
    let mut source = ScriptedSource::new(rusted.init.clone())
        .robot(0, mau.clone())
        .robot(0, robot("sau", [1.0, 0.0, 0.9], true))
        .robot(2, robot("sau", [1.0, 0.0, 0.9], false));
    let episode = run(&mut monitor, &mut source).unwrap();
    // The rusted screw needs the cutter: without the SAU no plan reaches the goal.
    assert!(!episode.success);
    assert!(episode.decisions.iter().any(|d| matches!(
        d,
        Decision::RobotAvailability { robot, available: false } if robot == "sau"
    )));
    assert!(
        !monitor
            .competencies()
            .robots
            .iter()
            .any(|r| r.robot == "sau")
    );
    assert!(source.dispatched.iter().all(|(_, r)| r == "mau"));
    assert!(matches!(
        episode.decisions.last(),
        Some(Decision::GaveUp { .. })
    ));
    // The plain screw is still removed by the MAU alone before the episode ends.
    let plain = ["s1", "s2"]
        .into_iter()
        .find(|s| *s != rusted_screw)
        .unwrap();
    assert!(
        episode
            .final_state
            .contains(&Atom::new("disassembled", &[plain]))
    );
}

/// The runtime's checks, scripted: the first insert's target is infeasible (rule 24), logs are
/// always kept (16), a fused pose exists before every insert (15).
#[derive(Default)]
struct ScriptedChecks {
    feasibility_asked: usize,
    refuse_first_insert: bool,
    refused: bool,
}

impl RuntimeChecks for ScriptedChecks {
    fn fine_pose(&mut self, step: &AssignedStep, _now: &Observation) -> Option<RuntimeCheck> {
        Some(RuntimeCheck {
            passed: true,
            detail: format!("fused pose of {}", step.step.args[1]),
        })
    }

    fn logs(&mut self, _step: &AssignedStep, _after: &Observation) -> Option<RuntimeCheck> {
        Some(RuntimeCheck {
            passed: true,
            detail: "vision and force logs agree".to_string(),
        })
    }

    fn target_feasible(&mut self, step: &AssignedStep, _now: &Observation) -> Option<RuntimeCheck> {
        self.feasibility_asked += 1;
        let refuse = self.refuse_first_insert && !self.refused && step.step.action == "insert";
        self.refused |= refuse;
        Some(RuntimeCheck {
            passed: !refuse,
            detail: if refuse {
                "no IK solution at the insertion pose".to_string()
            } else {
                "reachable".to_string()
            },
        })
    }
}

#[test]
fn the_runtime_checks_rules_15_16_24_through_the_seam() {
    let w = world();
    let p = one_screw(&w);
    let mut proposer = SymbolicSearch::new(SearchConfig::gbfs());
    let mut checks = ScriptedChecks {
        refuse_first_insert: true,
        ..ScriptedChecks::default()
    };
    let mut monitor =
        Monitor::new(&w, &p, MonitorConfig::default(), &mut proposer, &mut checks).unwrap();
    let mut source = ScriptedSource::new(p.init.clone());
    let episode = run(&mut monitor, &mut source).unwrap();
    assert!(episode.success);
    assert!(episode.decisions.iter().any(|d| matches!(
        d,
        Decision::Blocked { rule: 24, reason, .. } if reason.contains("IK")
    )));
    let ledger = monitor.ledger().clone();
    let r24 = ledger.counter(24).unwrap();
    assert_eq!((r24.enforced, r24.violated), (1, 0));
    assert_eq!(r24.checked, 6, "five primitives dispatched, one refused");
    assert_eq!(ledger.counter(16).unwrap().compliant, 5);
    assert_eq!(
        ledger.counter(15).unwrap().compliant,
        1,
        "the insert that ran"
    );
    drop(monitor);
    assert_eq!(checks.feasibility_asked, 6);
}

#[test]
fn without_runtime_checks_rules_15_16_24_are_not_counted() {
    let w = world();
    let p = one_screw(&w);
    let mut proposer = SymbolicSearch::new(SearchConfig::gbfs());
    let mut checks = NoRuntimeChecks;
    let mut monitor =
        Monitor::new(&w, &p, MonitorConfig::default(), &mut proposer, &mut checks).unwrap();
    let episode = run(&mut monitor, &mut ScriptedSource::new(p.init.clone())).unwrap();
    assert!(episode.success);
    let report = monitor.ledger().report();
    for rule in [15, 16, 24] {
        assert!(!report.checked_rules.contains(&rule));
    }
}

#[test]
fn the_stepwise_api_hands_out_one_command_per_observation() {
    let w = world();
    let p = one_screw(&w);
    let mut proposer = SymbolicSearch::new(SearchConfig::gbfs());
    let mut checks = NoRuntimeChecks;
    let mut monitor =
        Monitor::new(&w, &p, MonitorConfig::default(), &mut proposer, &mut checks).unwrap();
    let mut command = monitor.start(Observation::of(p.init.clone())).unwrap();
    let mut sent = Vec::new();
    while let Command::Primitive { step, expected } = &command {
        sent.push(step.step.to_string());
        // The runtime observes exactly what was expected.
        command = monitor
            .observe(Observation {
                facts: expected.clone(),
                ..Observation::default()
            })
            .unwrap();
    }
    assert_eq!(sent.len(), 5);
    assert!(matches!(command, Command::Finish { success: true, .. }));
    // Asking again after the end repeats the end.
    let again = monitor.observe(Observation::of(p.init.clone())).unwrap();
    assert!(matches!(again, Command::Finish { success: true, .. }));
    // A failed outcome on the first step of a fresh episode is a replan, not an abort.
    let mut proposer = SymbolicSearch::new(SearchConfig::gbfs());
    let mut checks = NoRuntimeChecks;
    let mut monitor =
        Monitor::new(&w, &p, MonitorConfig::default(), &mut proposer, &mut checks).unwrap();
    let first = monitor.start(Observation::of(p.init.clone())).unwrap();
    assert!(matches!(first, Command::Primitive { .. }));
    let next = monitor
        .observe(Observation {
            facts: p.init.clone(),
            outcome: CommandOutcome::Failed {
                error: "stopped".to_string(),
            },
            ..Observation::default()
        })
        .unwrap();
    assert!(matches!(&next, Command::Primitive { step, .. } if step.step.action == "move"));
    assert_eq!(monitor.episode().failed_primitives, 1);
}

#[test]
fn an_observation_naming_an_unknown_object_is_an_error() {
    let w = world();
    let p = one_screw(&w);
    let mut proposer = SymbolicSearch::new(SearchConfig::gbfs());
    let mut checks = NoRuntimeChecks;
    let mut monitor =
        Monitor::new(&w, &p, MonitorConfig::default(), &mut proposer, &mut checks).unwrap();
    let mut facts = p.init.clone();
    facts.insert(Atom::new("target_rust", &["s9"]));
    let err = monitor
        .start(Observation::of(facts))
        .unwrap_err()
        .to_string();
    assert!(err.contains("s9"), "{err}");
}

#[test]
fn state_of_refuses_atoms_grounding_pruned() {
    let w = world();
    let p = one_screw(&w);
    let task = Task::ground(w.domain(), &p).unwrap();
    assert!(task.state_of(&p.init).is_ok());
    // s1 is not rusted in the problem: no action adds rust, so grounding dropped the atom.
    let mut observed = p.init.clone();
    observed.insert(Atom::new("target_rust", &["s1"]));
    let err = task.state_of(&observed).unwrap_err().to_string();
    assert!(err.contains("(target_rust s1)"), "{err}");
    // A static fact that is gone (the SAU reported unavailable) is refused too.
    let mut observed = p.init.clone();
    observed.remove(&Atom::new("available", &["sau"]));
    assert!(task.state_of(&observed).is_err());
}

fn contingency_episode(
    w: &World,
    spec: &ContingencySpec,
    config: &WorldConfig,
    gate: Gate,
) -> (unbolt_world::Episode, unbolt_world::RuleLedger, usize) {
    let known = spec.known(w).expect("test fixture");
    let mut proposer = SymbolicSearch::new(SearchConfig::gbfs());
    let mut checks = NoRuntimeChecks;
    let monitor_config = MonitorConfig {
        gate,
        ..MonitorConfig::default()
    };
    let mut monitor =
        Monitor::new(w, &known, monitor_config, &mut proposer, &mut checks).expect("test fixture");
    let mut source = ContingencyWorld::new(w, spec, config).expect("test fixture");
    let episode = run(&mut monitor, &mut source).expect("test fixture");
    let injected = source.injected_failures + source.injected_errors;
    (episode, monitor.ledger().clone(), injected)
}

#[test]
fn revealed_troubles_are_handled_closed_loop_and_break_the_open_loop() {
    let w = world();
    let spec = ContingencySpec {
        pack: PackSpec {
            screws: 3,
            rusted: 1,
            obstacles: 1,
            mismatched: 1,
            sleeves: 2,
            seed: 5,
            ..PackSpec::default()
        },
        ..ContingencySpec::default()
    };
    // The planner knows none of it.
    let known = spec.known(&w).unwrap();
    assert!(!known.init.iter().any(|a| a.predicate == "target_rust"));
    assert_eq!(
        known
            .init
            .iter()
            .filter(|a| a.predicate == "target_clear")
            .count(),
        3
    );
    let quiet = WorldConfig {
        failure_rate: 0.0,
        error_rate: 0.0,
        ..WorldConfig::default()
    };
    let (closed, ledger, _) = contingency_episode(&w, &spec, &quiet, Gate::Enforce);
    assert!(closed.success, "{:#?}", closed.decisions);
    // Recognize reveals the rust and blocks the next primitive; the obstacle stops the look
    // itself (aim_v needs a clear target), which reveals it. Each is replanned (this pack's
    // mismatched head is the rusted one: the cut slots it for the mounted sleeve, so the
    // mismatch never shows).
    assert!(closed.decisions.iter().any(|d| matches!(
        d,
        Decision::PreconditionsFailed { unmet, .. }
            if unmet.iter().any(|u| u == "(not (target_rust s1))")
    )));
    assert!(
        closed.decisions.iter().any(|d| matches!(
            d,
            Decision::PrimitiveFailed { action, error, .. }
                if action.starts_with("(aim_v") && error.contains("(target_clear s2)")
        )),
        "{:#?}",
        closed.decisions
    );
    assert_eq!(closed.replans, 2);
    // The robots' live positions were checked at every observation and never came within δ;
    // the retreats before the SAU came in were checked too.
    let r18 = ledger.counter(18).unwrap();
    assert!(r18.checked > closed.dispatched as u64);
    assert_eq!(r18.violated, 0);
    let report = ledger.report();
    assert_eq!(report.violated, ledger.counter(22).unwrap().violated);

    let (open, open_ledger, _) = contingency_episode(&w, &spec, &quiet, Gate::Audit);
    assert!(!open.success);
    assert!(open_ledger.report().violated > 0);
    assert_eq!(open.replans, 0);
}

#[test]
fn the_scripted_world_replays_the_same_episode_for_the_same_seed() {
    let w = world();
    let spec = ContingencySpec::random(4, 3, 0.4);
    let noisy = WorldConfig {
        failure_rate: 0.2,
        error_rate: 0.1,
        seed: 9,
        ..WorldConfig::default()
    };
    let (a, la, ia) = contingency_episode(&w, &spec, &noisy, Gate::Enforce);
    let (b, lb, ib) = contingency_episode(&w, &spec, &noisy, Gate::Enforce);
    assert_eq!(a, b);
    assert_eq!(la, lb);
    assert_eq!(ia, ib);
    assert!(ia > 0, "the draws inject failures at these rates");
    let other = WorldConfig { seed: 10, ..noisy };
    let (c, _, _) = contingency_episode(&w, &spec, &other, Gate::Enforce);
    assert_ne!(a.decisions, c.decisions);
}

#[test]
fn a_head_the_sleeve_does_not_fit_is_revealed_by_the_insertion() {
    let w = world();
    let spec = ContingencySpec {
        pack: PackSpec {
            screws: 1,
            mismatched: 1,
            sleeves: 2,
            ..PackSpec::default()
        },
        ..ContingencySpec::default()
    };
    let quiet = WorldConfig {
        failure_rate: 0.0,
        error_rate: 0.0,
        ..WorldConfig::default()
    };
    let (episode, _, _) = contingency_episode(&w, &spec, &quiet, Gate::Enforce);
    assert!(episode.success, "{:#?}", episode.decisions);
    assert!(episode.decisions.iter().any(|d| matches!(
        d,
        Decision::NotDone { action, .. } if action == "(insert mau s1 v1)"
    )));
    let last_plan = plans(&episode.decisions).pop().unwrap();
    assert!(
        last_plan
            .iter()
            .any(|s| s.starts_with("(change mau s1 v1 v2)")),
        "{last_plan:?}"
    );
}
