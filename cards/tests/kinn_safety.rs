//! The KINN solve pipeline marks an answer a success only when the kinematics crate's whole
//! verification passes in the card's work cell, and a card is refused when its robot is not
//! this code's or it carries no work cell.
// Helpers outside #[test] functions unwrap too: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;

use common::card;
use unbolt_cards::Error;
use unbolt_cards::kinn::{
    KinnCard, KinnSolver, PACK_OBSTACLE, PackScene, Scenario, evaluate_dc_base, evaluate_wbc,
    footprint_corners, polygon_distance, refine_options, search_dc_base,
};
use unbolt_kinematics::{
    MIR100_FOOTPRINT_M, Robot, Tolerance, VerifyOptions, Violation, base_clearance, verify,
};

/// An arm pose that reaches over the chassis's front and down (wrist pointing at the floor).
const REACH_DOWN: [f64; 6] = [0.0, -1.2, 1.6, -1.97, -std::f64::consts::FRAC_PI_2, 0.0];

/// The MAU in the default pack scene and a configuration with its base at `base`.
fn mau_config(base: [f64; 3]) -> (PackScene, Robot, Vec<f64>) {
    let scene = PackScene::default();
    let robot = scene.robot();
    let mut q = REACH_DOWN.to_vec();
    q.extend(base);
    (scene, robot, q)
}

#[test]
fn a_base_overlapping_the_pack_is_never_a_success() {
    // Base at the pack's centre: the footprint lies inside the pack's rectangle. The target
    // is the configuration's own FK, so the pose is exact and only the footprint can fail.
    let (scene, robot, q) = mau_config([0.0, 0.0, 0.3]);
    let cell = scene.work_cell();
    let target = robot.fk(&q).unwrap();
    let o = evaluate_wbc(&robot, &cell, &q, &target);
    assert!(o.position_err_m < 1e-9 && o.orientation_err_rad < 1e-9);
    assert!(!o.success(Tolerance::COARSE), "{o:?}");
    assert!(!o.base_clear() && !o.clear());
    assert!(o.failed_checks(Tolerance::COARSE).contains(&"footprint"));
    assert!(o.violations.iter().any(|v| matches!(
        v,
        Violation::Footprint { obstacle, .. } if obstacle == PACK_OBSTACLE
    )));
    // Decoupled control from the same base: every branch fails too.
    let dc = evaluate_dc_base(&robot, &cell, &target, [q[6], q[7], q[8]]);
    assert!(!dc.success(Tolerance::COARSE));
    // Whatever a search returns from there passes the kinematics crate's verification.
    if let Some(found) = search_dc_base(&robot, &cell, &target, [q[6], q[7], q[8]]) {
        let v = verify(
            &robot,
            &found.config,
            &target,
            &VerifyOptions::new(Tolerance::EXACT, cell.clone()),
        );
        assert!(v.passed(), "{}", v.summary());
    }
}

#[test]
fn success_agrees_with_the_kinematics_verification() {
    // The same arm from bases around the pack: some clear, some not, some with the arm over
    // the pack. `success` must equal `verify(..).passed()` at every tolerance.
    let scene = PackScene::default();
    let robot = scene.robot();
    let cell = scene.work_cell();
    let mut agreed = [0usize; 2];
    // A screw on the pack, the tool straight down; the arm solved in closed form from bases on
    // rings around it (some in the pack, some clear).
    let target =
        unbolt_kinematics::pose_from_xyz_rpy([0.3, 0.1, 0.35, std::f64::consts::PI, 0.0, 0.0]);
    for k in 0..48 {
        let angle = std::f64::consts::TAU * k as f64 / 16.0;
        let r = [0.6, 0.9, 1.2][k % 3];
        let base = [
            0.3 + r * angle.cos(),
            0.1 + r * angle.sin(),
            unbolt_kinematics::normalize_angle(angle + std::f64::consts::PI),
        ];
        let Ok(branches) = robot.ik_analytic_from_base(&target, base) else {
            continue;
        };
        for arm in branches.as_slice() {
            let mut q = arm.to_vec();
            q.extend(base);
            // 3 mm off in z: passes 5 mm, fails 1 mm.
            let off = nalgebra::Isometry3::translation(0.0, 0.0, 0.003) * target;
            let o = evaluate_wbc(&robot, &cell, &q, &off);
            for tol in [Tolerance::COARSE, Tolerance::FINE] {
                let v = verify(&robot, &q, &off, &VerifyOptions::new(tol, cell.clone()));
                assert_eq!(o.success(tol), v.passed(), "{}", v.summary());
                assert_eq!(o.verification(tol).violations, v.violations);
            }
            assert!(!o.success(Tolerance::FINE));
            agreed[usize::from(o.success(Tolerance::COARSE))] += 1;
        }
    }
    // Both verdicts occur, so the comparison above tested something.
    assert!(agreed[0] > 0 && agreed[1] > 0, "{agreed:?}");
}

#[test]
fn the_work_cell_footprint_check_matches_the_floor_geometry() {
    // The 3-D chassis box (footprint × top plate, 0.352 m) against the 0.3 m pack box is the
    // 2-D distance of their floor rectangles, since their heights overlap.
    let scene = PackScene::default();
    let robot = scene.robot();
    let cell = scene.work_cell();
    let target = robot.fk(&mau_config([1.5, 0.0, 0.0]).2).unwrap();
    for k in 0..40 {
        let base = [
            -1.6 + 0.08 * k as f64,
            0.9 - 0.045 * k as f64,
            0.37 * k as f64,
        ];
        let exact = polygon_distance(
            &footprint_corners(base, MIR100_FOOTPRINT_M),
            &scene.pack_corners(),
        );
        let c = base_clearance(&robot, base, &target, &cell).unwrap();
        assert!(
            (c.obstacle_m - exact).abs() < 1e-9,
            "{base:?}: {c:?} vs {exact}"
        );
    }
    // A pack taller than the lowest target is refused.
    let bad = PackScene {
        pack_height_m: 0.5,
        ..PackScene::default()
    };
    let (key, _, _) = bad.validate().unwrap_err();
    assert_eq!(key, "pack_height_m");
}

#[test]
fn refinement_repairs_a_whole_body_answer_in_the_pack_with_a_verified_base() {
    let (scene, robot, q) = mau_config([0.0, 0.0, 0.3]);
    let solver = solver(Scenario::MauWbc, &scene, &robot);
    let target = robot.fk(&q).unwrap();
    let raw = solver.finish(q.clone(), &target, None);
    assert!(!raw.outcome.success(Tolerance::COARSE) && !raw.repaired);
    let refined = solver.finish(q, &target, Some(&refine_options(10, Tolerance::EXACT)));
    assert!(refined.repaired && refined.outcome.success(Tolerance::FINE));
    let v = verify(
        &robot,
        &refined.outcome.config,
        &target,
        &VerifyOptions::new(Tolerance::FINE, scene.work_cell()),
    );
    assert!(v.passed(), "{}", v.summary());
}

/// A solver for `scenario` in `scene` (the network is never run here).
fn solver(scenario: Scenario, scene: &PackScene, robot: &Robot) -> KinnSolver {
    let card = card(scenario, scene, robot);
    KinnSolver::from_card(&card, Path::new("card.json")).unwrap()
}

#[test]
fn cards_of_another_robot_or_without_a_work_cell_are_refused() {
    let scene = PackScene::default();
    let robot = scene.robot();
    let good = card(Scenario::MauWbc, &scene, &robot);
    let path = Path::new("models/kinn-mau-wbc/v1/card.json");
    assert!(KinnSolver::from_card(&good, path).is_ok());
    assert_eq!(
        KinnSolver::from_card(&good, path).unwrap().work_cell(),
        &scene.work_cell()
    );

    // Another forearm length (a3): refused, naming the entry.
    let mut robot_json = serde_json::to_value(&good.robot).unwrap();
    robot_json["joints"][2]["a"] = serde_json::json!(-0.5);
    let other = KinnCard {
        robot: serde_json::from_value(robot_json).unwrap(),
        ..good.clone()
    };
    let err = KinnSolver::from_card(&other, path).unwrap_err();
    assert!(matches!(err, Error::RobotMismatch { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("card.json") && msg.contains("joints[2].a"),
        "{msg}"
    );

    // A card written before the work cell was recorded: parses, then is refused.
    let mut json = serde_json::to_value(&good).unwrap();
    json.as_object_mut().unwrap().remove("work_cell");
    let old: KinnCard = serde_json::from_value(json).unwrap();
    assert_eq!(old.work_cell, None);
    let msg = KinnSolver::from_card(&old, path).unwrap_err().to_string();
    assert!(
        msg.contains("card.json") && msg.contains("work_cell"),
        "{msg}"
    );

    // A normalisation shorter than the inputs names both of its lengths.
    let mut short = good.clone();
    short.input.normalisation.scale.pop();
    let msg = KinnSolver::from_card(&short, path).unwrap_err().to_string();
    let width = good.architecture.spec.inputs;
    assert!(
        msg.contains(&format!("{width} offsets, {} scales", width - 1)),
        "{msg}"
    );

    // A work cell with a bad number is refused with its key.
    let mut bad = good.clone();
    if let Some(cell) = &mut bad.work_cell {
        cell.safety_distance_m = -1.0;
    }
    let msg = KinnSolver::from_card(&bad, path).unwrap_err().to_string();
    assert!(msg.contains("safety_distance_m"), "{msg}");

    // The SAU's card: the same checks apply (its robot is the fixed SAU).
    let sau = Robot::sau();
    let sau_card = card(Scenario::SauWbc, &scene, &sau);
    let s = KinnSolver::from_card(&sau_card, path).unwrap();
    let q = [0.2, -1.3, 1.4, -1.6, -std::f64::consts::FRAC_PI_2, 0.0];
    let target = sau.fk(&q).unwrap();
    let o = s.finish(q.to_vec(), &target, None).outcome;
    let v = verify(
        &sau,
        &q,
        &target,
        &VerifyOptions::new(Tolerance::COARSE, scene.work_cell()),
    );
    assert_eq!(o.success(Tolerance::COARSE), v.passed());
}

#[test]
fn a_self_colliding_sau_answer_is_refused_and_refinement_replaces_it_with_a_verified_branch() {
    // An exact answer (the target is its own FK) with the upper arm folded into the pedestal.
    let scene = PackScene {
        pack_center_m: [0.75, 0.0],
        pack_size_m: [0.6, 0.8],
        target_min_m: [0.45, -0.4, 0.3],
        target_max_m: [1.05, 0.4, 0.7],
        ..PackScene::default()
    };
    let robot = Robot::sau();
    let solver = solver(Scenario::SauWbc, &scene, &robot);
    let q = vec![0.331, 2.011, 1.608, 1.439, -1.971, -1.431];
    let target = robot.fk(&q).unwrap();
    let raw = solver.finish(q.clone(), &target, None);
    assert!(raw.outcome.position_err_m < 1e-9);
    assert!(!raw.outcome.success(Tolerance::COARSE));
    assert_eq!(
        raw.outcome.failed_checks(Tolerance::COARSE),
        vec!["self_collision"]
    );
    let refined = solver.finish(q, &target, Some(&refine_options(20, Tolerance::EXACT)));
    assert!(refined.repaired, "{:?}", refined.outcome);
    let v = verify(
        &robot,
        &refined.outcome.config,
        &target,
        &VerifyOptions::new(Tolerance::EXACT, scene.work_cell()),
    );
    assert!(v.passed(), "{}", v.summary());
    assert!(refined.outcome.success(Tolerance::EXACT));
}
