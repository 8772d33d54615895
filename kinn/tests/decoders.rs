//! The burn decoders against the f64 kinematics: gradients by finite differences, the
//! solvability decoder against the closed-form IK, the keep-out cover against exact geometry.
// Helpers outside #[test] functions unwrap too: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use burn::tensor::{Device, Tensor, TensorData};
use rand::{RngExt, SeedableRng};
use unbolt_cards::kinn::{
    AngleHead, Head, PackScene, Scenario, TargetSpec, footprint_corners, point_polygon_distance,
    polygon_distance,
};
use unbolt_kinematics::{Pose, Robot, RobotKind};
use unbolt_kinn::{
    BaseBatch, FkDecoder, FrameBatch, HeadTensors, KeepOutDecoder, SolvabilityDecoder,
    sample_targets,
};

fn values(t: Tensor<2>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

/// Σ |p̂ − p|² + Σ_cols |col̂ − col|² of one configuration, in f64 with the kinematics crate.
fn pose_loss(robot: &Robot, q: &[f64], target: &Pose) -> f64 {
    let reached = robot.fk_unchecked(q);
    let (a, b) = (
        reached.rotation.to_rotation_matrix(),
        target.rotation.to_rotation_matrix(),
    );
    (reached.translation.vector - target.translation.vector).norm_squared()
        + (a.matrix() - b.matrix()).norm_squared()
}

#[test]
fn fk_gradients_match_finite_differences() {
    // Expected: central differences (h = 1e-6) of the same loss computed in f64 by the
    // kinematics crate. The burn side runs in f32, hence the 1e-3 relative tolerance.
    let device = Device::flex().autodiff();
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    for kind in RobotKind::ALL {
        let robot = kind.robot();
        let fk = FkDecoder::new(&robot);
        let n = 16;
        let configs: Vec<Vec<f64>> = (0..n).map(|_| robot.random_config(&mut rng)).collect();
        let targets: Vec<Pose> = (0..n)
            .map(|_| robot.fk_unchecked(&robot.random_config(&mut rng)))
            .collect();
        let flat: Vec<f32> = configs.iter().flatten().map(|&v| v as f32).collect();
        let q =
            Tensor::<2>::from_data(TensorData::new(flat, [n, robot.dof()]), &device).require_grad();
        let out = fk.forward_config(q.clone());
        let t = FrameBatch::from_poses(&targets, &device);
        let loss = ((out.p - t.p).square()
            + (out.x - t.x).square()
            + (out.y - t.y).square()
            + (out.z - t.z).square())
        .sum();
        let grads = loss.backward();
        let g = q
            .grad(&grads)
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (i, (c, target)) in configs.iter().zip(&targets).enumerate() {
            let c32: Vec<f64> = c.iter().map(|&v| f64::from(v as f32)).collect();
            for j in 0..robot.dof() {
                let h = 1e-6;
                let (mut plus, mut minus) = (c32.clone(), c32.clone());
                plus[j] += h;
                minus[j] -= h;
                let fd = (pose_loss(&robot, &plus, target) - pose_loss(&robot, &minus, target))
                    / (2.0 * h);
                let got = f64::from(g[i * robot.dof() + j]);
                assert!(
                    (got - fd).abs() <= 1e-3 * fd.abs().max(1.0),
                    "{kind} sample {i} joint {j}: autodiff {got}, finite differences {fd}"
                );
            }
        }
    }
}

fn base_batch(bases: &[[f64; 3]], device: &Device) -> BaseBatch {
    let col = |f: &dyn Fn(&[f64; 3]) -> f64| {
        let v: Vec<f32> = bases.iter().map(|b| f(b) as f32).collect();
        Tensor::<2>::from_data(TensorData::new(v, [bases.len(), 1]), device)
    };
    BaseBatch {
        x: col(&|b| b[0]),
        y: col(&|b| b[1]),
        cos_yaw: col(&|b| b[2].cos()),
        sin_yaw: col(&|b| b[2].sin()),
    }
}

#[test]
fn solvability_margins_agree_with_the_closed_form_ik() {
    // Expected: Robot::ik_analytic_from_base succeeds exactly where both margins are
    // positive; a 2 mm band around zero is left out for f32 rounding.
    let device = Device::flex();
    let scene = PackScene::default();
    let robot = scene.robot();
    let decoder = SolvabilityDecoder::new(&robot);
    let targets = sample_targets(&robot, &TargetSpec::Pack(scene.clone()), 2000, 11).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(12);
    let bases: Vec<[f64; 3]> = targets
        .iter()
        .map(|t| {
            let p = t.pose.translation.vector;
            let r = rng.random_range(0.0..1.8);
            let a = rng.random_range(-3.1..3.1);
            [
                p.x + r * f64::cos(a),
                p.y + r * f64::sin(a),
                rng.random_range(-3.1..3.1),
            ]
        })
        .collect();
    let poses: Vec<Pose> = targets.iter().map(|t| t.pose).collect();
    let s = decoder.forward(
        &FrameBatch::from_poses(&poses, &device),
        &base_batch(&bases, &device),
    );
    let reach = values(s.reach_margin);
    let cyl = values(s.cylinder_margin);
    let (mut solvable, mut unsolvable, mut checked) = (0, 0, 0);
    for i in 0..poses.len() {
        let margin = f64::from(reach[i].min(cyl[i]));
        if margin.abs() < 2e-3 {
            continue;
        }
        checked += 1;
        let ok = robot.ik_analytic_from_base(&poses[i], bases[i]).is_ok();
        assert_eq!(
            ok,
            margin > 0.0,
            "sample {i}: margin {margin}, closed form {ok}"
        );
        if ok {
            solvable += 1;
        } else {
            unsolvable += 1;
        }
    }
    // Both outcomes occur, so the agreement says something.
    assert!(
        solvable > 200 && unsolvable > 200,
        "{solvable} / {unsolvable} of {checked}"
    );
}

#[test]
fn solvability_gradients_match_finite_differences() {
    // Expected: central differences of the decoder itself in f32 (h = 1e-2 m or rad, where
    // the margins are smooth), to 2 % relative.
    let device = Device::flex().autodiff();
    let scene = PackScene::default();
    let robot = scene.robot();
    let decoder = SolvabilityDecoder::new(&robot);
    let targets = sample_targets(&robot, &TargetSpec::Pack(scene), 64, 5).unwrap();
    let poses: Vec<Pose> = targets.iter().map(|t| t.pose).collect();
    let bases: Vec<[f64; 3]> = targets
        .iter()
        .map(|t| [t.witness[6], t.witness[7], t.witness[8]])
        .collect();
    let frames = FrameBatch::from_poses(&poses, &device);
    let eval = |bases: &[[f64; 3]], grad: bool| {
        let n = bases.len();
        let flat: Vec<f32> = bases.iter().flatten().map(|&v| v as f32).collect();
        let b = Tensor::<2>::from_data(TensorData::new(flat, [n, 3]), &device);
        let b = if grad { b.require_grad() } else { b };
        let batch = BaseBatch {
            x: b.clone().narrow(1, 0, 1),
            y: b.clone().narrow(1, 1, 1),
            cos_yaw: b.clone().narrow(1, 2, 1).cos(),
            sin_yaw: b.clone().narrow(1, 2, 1).sin(),
        };
        let s = decoder.forward(&frames, &batch);
        (b, s.reach_margin + s.cylinder_margin)
    };
    let (b, total) = eval(&bases, true);
    let grads = total.clone().sum().backward();
    let g = b
        .grad(&grads)
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let base_values = values(total.without_autodiff());
    let mut compared = 0;
    for j in 0..3 {
        let h = 1e-2;
        let shift = |d: f64| -> Vec<[f64; 3]> {
            bases
                .iter()
                .map(|b| {
                    let mut b = *b;
                    b[j] += d;
                    b
                })
                .collect()
        };
        let plus = values(eval(&shift(h), false).1.without_autodiff());
        let minus = values(eval(&shift(-h), false).1.without_autodiff());
        for i in 0..bases.len() {
            let fd = (f64::from(plus[i]) - f64::from(minus[i])) / (2.0 * h);
            // Skip samples where a max/min switches branch inside ±h (a kink, not an error):
            // there the one-sided slopes disagree.
            let left = (f64::from(base_values[i]) - f64::from(minus[i])) / h;
            let right = (f64::from(plus[i]) - f64::from(base_values[i])) / h;
            if (left - right).abs() > 0.05 * fd.abs().max(0.1) {
                continue;
            }
            compared += 1;
            let got = f64::from(g[i * 3 + j]);
            assert!(
                (got - fd).abs() <= 0.02 * fd.abs().max(0.1),
                "sample {i} coordinate {j}: autodiff {got}, finite differences {fd}"
            );
        }
    }
    assert!(compared > 100, "only {compared} smooth samples compared");
}

#[test]
fn keep_out_distances_are_exact_when_apart_and_negative_when_overlapping() {
    // Expected: scene::polygon_distance of the exact rectangles (f64), and the exact
    // point-to-rectangle distance for the target.
    let device = Device::flex();
    let scene = PackScene::default();
    let decoder = KeepOutDecoder::new(&scene, 3);
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let bases: Vec<[f64; 3]> = (0..4000)
        .map(|_| {
            [
                rng.random_range(-1.6..1.6),
                rng.random_range(-1.4..1.4),
                rng.random_range(-3.1..3.1),
            ]
        })
        .collect();
    let targets: Vec<[f64; 2]> = (0..bases.len())
        .map(|_| [rng.random_range(-0.6..0.6), rng.random_range(-0.4..0.4)])
        .collect();
    let flat: Vec<f32> = targets.iter().flatten().map(|&v| v as f32).collect();
    let xy = Tensor::<2>::from_data(TensorData::new(flat, [bases.len(), 2]), &device);
    let c = decoder.forward(&base_batch(&bases, &device), &xy);
    let (pack, target) = (values(c.pack_m), values(c.target_m));
    let footprint = unbolt_kinematics::MIR100_FOOTPRINT_M;
    let (mut apart, mut overlapping) = (0, 0);
    for (i, b) in bases.iter().enumerate() {
        let corners = footprint_corners(*b, footprint);
        let exact = polygon_distance(&corners, &scene.pack_corners());
        let got = f64::from(pack[i]);
        if exact > 0.0 {
            apart += 1;
            assert!(
                (got - exact).abs() < 1e-4,
                "base {b:?}: decoder {got}, exact {exact}"
            );
        } else {
            overlapping += 1;
            assert!(
                got <= 1e-4,
                "base {b:?} overlaps the pack but the decoder says {got}"
            );
        }
        let exact_t = point_polygon_distance(targets[i], &corners);
        let got_t = f64::from(target[i]);
        if exact_t > 0.0 {
            assert!(
                (got_t - exact_t).abs() < 1e-4,
                "target {i}: {got_t} vs {exact_t}"
            );
        } else {
            assert!(got_t <= 1e-4);
        }
    }
    assert!(
        apart > 500 && overlapping > 500,
        "{apart} apart, {overlapping} overlapping"
    );
}

#[test]
fn a_joint_confined_to_a_range_decodes_inside_it_and_as_the_card_reads_it() {
    let robot = Robot::sau();
    let (lo, hi) = (-std::f64::consts::PI, 0.0);
    let ranges = vec![("q2".to_string(), [lo, hi])];
    let head =
        Head::for_scenario_ranged(Scenario::SauWbc, &robot, AngleHead::Sincos, None, &ranges);
    // q2 takes one column instead of a (cos, sin) pair.
    assert_eq!(head.outputs, 11);
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let n = 64;
    let raw: Vec<f32> = (0..n * head.outputs)
        .map(|_| rng.random_range(-6.0f32..6.0))
        .collect();
    let device = Device::flex();
    let tensors = HeadTensors::decode(
        &head,
        &Tensor::<2>::from_data(TensorData::new(raw.clone(), [n, head.outputs]), &device),
    );
    let cos: Vec<Vec<f32>> = tensors.cos.into_iter().map(values).collect();
    let sin: Vec<Vec<f32>> = tensors.sin.into_iter().map(values).collect();
    assert_eq!(cos.len(), 6);
    for (row, r) in raw.chunks_exact(head.outputs).enumerate() {
        let q = head.decode(r);
        assert!(
            (lo..=hi).contains(&q[1]),
            "q2 = {} outside [{lo}, {hi}]",
            q[1]
        );
        for j in 0..6 {
            assert!(
                (f64::from(cos[j][row]) - q[j].cos()).abs() < 1e-5,
                "joint {j}"
            );
            assert!(
                (f64::from(sin[j][row]) - q[j].sin()).abs() < 1e-5,
                "joint {j}"
            );
        }
    }
}
