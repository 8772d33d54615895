//! The solve pipeline every path that turns a pose into a KINN configuration runs: the
//! network's answer (through a `forward` function, burn's or candle's), LM refinement (WBC) or
//! the closed-form arm from the predicted base (DC), a verified fallback where that fails
//! (with refinement: the base search for DC and MAU WBC, the nearest verified closed-form
//! branch for the SAU), and the judgement by the kinematics crate's one
//! verification ([`unbolt_kinematics::verify`]: pose, limits, footprint and target clearance,
//! link capsules against the pack and the floor, self-collision) in the card's work cell —
//! never the network's own f32 decoder. An answer is a success only when all of it holds.

use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use unbolt_kinematics::{
    DlsOptions, IkMethod, Pose, Robot, RobotKind, SolveOptions, Tolerance, Verification,
    VerifyOptions, Violation, WorkCell, solve_verified, verify, verify_base,
};

use crate::error::{Error, Result};
use crate::kinn::card::KinnCard;
use crate::kinn::features::{Encoder, Head, HeadKind};
use crate::kinn::frame::{FrameShift, TargetFrame};
use crate::kinn::network::MlpSpec;
use crate::kinn::scene::{PackScene, Scenario};

/// One answer, judged by the whole verification.
///
/// The pose errors are kept as numbers and every other verdict (limits, footprint, target
/// clearance, collisions, floor, self-collision) as the violations `verify` reported, so that
/// [`Outcome::success`] and [`Outcome::verification`] answer for any pose tolerance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The configuration (empty when the method produced none).
    pub config: Vec<f64>,
    /// Tool position error, metres (∞ when there is no configuration).
    pub position_err_m: f64,
    /// Geodesic tool orientation error, radians (∞ when there is no configuration).
    pub orientation_err_rad: f64,
    /// Every failing check but the pose tolerance. Without a configuration (decoupled
    /// control, no arm branch from the base) the base's own violations ([`verify_base`]).
    pub violations: Vec<Violation>,
}

/// A pose tolerance that every finite error meets: the verification's other checks alone.
const ANY_POSE: Tolerance = Tolerance {
    position_m: f64::INFINITY,
    orientation_rad: f64::INFINITY,
};

impl Outcome {
    /// No configuration at all; `violations` are what is known against it (the base's).
    pub fn none(violations: Vec<Violation>) -> Self {
        Self {
            config: Vec::new(),
            position_err_m: f64::INFINITY,
            orientation_err_rad: f64::INFINITY,
            violations,
        }
    }

    /// Verifies `config` against `target` in `cell` (every check; the pose tolerance is
    /// applied later by [`Outcome::success`]).
    pub fn judge(robot: &Robot, cell: &WorkCell, config: &[f64], target: &Pose) -> Self {
        let v = verify(
            robot,
            config,
            target,
            &VerifyOptions::new(ANY_POSE, cell.clone()),
        );
        let finite = v.position_err_m.is_finite() && v.orientation_err_rad.is_finite();
        Self {
            config: config.to_vec(),
            position_err_m: if finite {
                v.position_err_m
            } else {
                f64::INFINITY
            },
            orientation_err_rad: if finite {
                v.orientation_err_rad
            } else {
                f64::INFINITY
            },
            violations: v.violations,
        }
    }

    /// Success at a tolerance: a configuration that passes the whole verification with pose
    /// errors within `tol`.
    pub fn success(&self, tol: Tolerance) -> bool {
        !self.config.is_empty()
            && self.violations.is_empty()
            && self.position_err_m <= tol.position_m
            && self.orientation_err_rad <= tol.orientation_rad
    }

    /// Every entry within its limits (the MAU base within the floor region).
    pub fn within_limits(&self) -> bool {
        !self.config.is_empty()
            && !self.violations.iter().any(|v| {
                matches!(
                    v,
                    Violation::JointLimit { .. }
                        | Violation::NonFinite { .. }
                        | Violation::WrongDof { .. }
                )
            })
    }

    /// Every collision check holds (footprint, target clearance, obstacles, floor, self).
    pub fn clear(&self) -> bool {
        !self.config.is_empty() && !self.violations.iter().any(Violation::is_collision)
    }

    /// The MAU base keeps its clearances (footprint from the pack, from the target); always
    /// true for the SAU.
    pub fn base_clear(&self) -> bool {
        !self.violations.iter().any(|v| {
            matches!(
                v,
                Violation::Footprint { .. } | Violation::TargetClearance { .. }
            )
        })
    }

    /// The full verdict at a pose tolerance: what `verify` with `tol` reports, in its order
    /// (limits, pose, collisions).
    pub fn verification(&self, tol: Tolerance) -> Verification {
        let limits = self
            .violations
            .iter()
            .take_while(|v| {
                matches!(
                    v,
                    Violation::JointLimit { .. }
                        | Violation::NonFinite { .. }
                        | Violation::WrongDof { .. }
                )
            })
            .count();
        let mut violations = self.violations[..limits].to_vec();
        if self.position_err_m.is_nan() || self.position_err_m > tol.position_m {
            violations.push(Violation::Position {
                error_m: self.position_err_m,
                tolerance_m: tol.position_m,
            });
        }
        if self.orientation_err_rad.is_nan() || self.orientation_err_rad > tol.orientation_rad {
            violations.push(Violation::Orientation {
                error_rad: self.orientation_err_rad,
                tolerance_rad: tol.orientation_rad,
            });
        }
        violations.extend(self.violations[limits..].iter().cloned());
        Verification {
            position_err_m: self.position_err_m,
            orientation_err_rad: self.orientation_err_rad,
            violations,
        }
    }

    /// Names of the failing checks at `tol` (`position`, `footprint`, `collision`, …), each
    /// once, in the order found.
    pub fn failed_checks(&self, tol: Tolerance) -> Vec<&'static str> {
        let mut names: Vec<&'static str> = Vec::new();
        for v in &self.verification(tol).violations {
            if !names.contains(&v.check()) {
                names.push(v.check());
            }
        }
        names
    }
}

/// Judges a whole-body configuration with the whole verification in `cell`.
pub fn evaluate_wbc(robot: &Robot, cell: &WorkCell, config: &[f64], target: &Pose) -> Outcome {
    Outcome::judge(robot, cell, config, target)
}

/// Rings of the verified base search around a DC prediction: radii (metres), directions per
/// ring, heading offsets (radians). At most 6 × 8 × 3 = 144 bases per query.
const BASE_SEARCH_RADII_M: [f64; 6] = [0.05, 0.10, 0.15, 0.20, 0.30, 0.40];
const BASE_SEARCH_DIRECTIONS: usize = 8;
const BASE_SEARCH_HEADINGS_RAD: [f64; 3] = [0.0, 0.25, -0.25];

/// The verified base search around a base that fails (DC's counterpart of LM refinement, and
/// MAU WBC's fallback): bases on rings around it, nearest ring first; each that keeps the
/// base checks ([`verify_base`]) gets every closed-form arm branch verified; the first base
/// with a branch that passes the whole verification is the answer, `None` if none does.
pub fn search_dc_base(
    robot: &Robot,
    cell: &WorkCell,
    target: &Pose,
    base: [f64; 3],
) -> Option<Outcome> {
    for radius in BASE_SEARCH_RADII_M {
        for k in 0..BASE_SEARCH_DIRECTIONS {
            let angle = std::f64::consts::TAU * k as f64 / BASE_SEARCH_DIRECTIONS as f64;
            for dpsi in BASE_SEARCH_HEADINGS_RAD {
                let candidate = [
                    base[0] + radius * angle.cos(),
                    base[1] + radius * angle.sin(),
                    base[2] + dpsi,
                ];
                if !verify_base(robot, candidate, target, cell).is_empty() {
                    continue;
                }
                let o = evaluate_dc_base(robot, cell, target, candidate);
                if o.success(Tolerance::EXACT) {
                    return Some(o);
                }
            }
        }
    }
    None
}

/// Judges a DC base pose: the closed-form arm IK from it, every branch verified in `cell`
/// ([`evaluate_closed_form`]).
pub fn evaluate_dc_base(robot: &Robot, cell: &WorkCell, target: &Pose, base: [f64; 3]) -> Outcome {
    evaluate_closed_form(robot, cell, target, Some(base))
}

/// The closed-form IK (every branch; for the MAU the arm from `base`), each branch verified in
/// `cell`: the first branch that passes, else the branch with the fewest failing checks.
/// Without a branch: no configuration, with the base's own violations (MAU).
pub fn evaluate_closed_form(
    robot: &Robot,
    cell: &WorkCell,
    target: &Pose,
    base: Option<[f64; 3]>,
) -> Outcome {
    let unreachable = || {
        Outcome::none(
            base.map(|b| verify_base(robot, b, target, cell))
                .unwrap_or_default(),
        )
    };
    let branches = match base {
        Some(b) => robot.ik_analytic_from_base(target, b),
        None => robot.ik_analytic(target),
    };
    let Ok(branches) = branches else {
        return unreachable();
    };
    let mut best: Option<Outcome> = None;
    for arm in branches.as_slice() {
        let mut config = arm.to_vec();
        config.extend(base.iter().flatten());
        let o = Outcome::judge(robot, cell, &config, target);
        if o.success(Tolerance::EXACT) {
            return o;
        }
        if best
            .as_ref()
            .is_none_or(|b| o.violations.len() < b.violations.len())
        {
            best = Some(o);
        }
    }
    best.unwrap_or_else(unreachable)
}

/// Whole-body control's fallback when the refined answer fails the verification. The SAU: the
/// closed-form branch nearest the answer among those that pass. The MAU: the closed-form arm
/// from the answer's own base, then the verified base search around it, then DLS from the
/// answer with chassis poses on rings around the target. Every step goes through the kinematics
/// crate's IK strategy or the verified base search; `None` when nothing passes.
fn wbc_fallback(robot: &Robot, cell: &WorkCell, target: &Pose, config: &[f64]) -> Option<Outcome> {
    let mut reference = config.to_vec();
    robot.clamp_to_limits(&mut reference);
    let n = robot.arm().dof();
    let method = if let Some(base) = config.get(n..n + 3) {
        let base = [base[0], base[1], base[2]];
        let here = evaluate_dc_base(robot, cell, target, base);
        if here.success(Tolerance::EXACT) {
            return Some(here);
        }
        if let Some(found) = search_dc_base(robot, cell, target, base) {
            return Some(found);
        }
        IkMethod::Dls
    } else {
        IkMethod::Analytic
    };
    let options = SolveOptions {
        method: Some(method),
        reference: Some(reference),
        verify: VerifyOptions::new(Tolerance::EXACT, cell.clone()),
        dls: DlsOptions {
            tolerance: Tolerance::EXACT,
            restarts: 0,
            ..DlsOptions::default()
        },
        extra_starts: 0,
        base_search: true,
        ..SolveOptions::default()
    };
    let solved = solve_verified(robot, target, &options).ok()?;
    let best = solved.best()?;
    Some(Outcome::judge(robot, cell, &best.config, target))
}

/// Largest batch sent through a network at once.
pub const INFER_BATCH: usize = 1024;

/// Everything of a KINN model but the network: how poses become its inputs and how its
/// outputs become configurations that are refined (WBC) or completed (DC) and then judged.
/// A network (burn's in training, candle's in the runtime) plugs in as a `forward` function.
#[derive(Debug, Clone)]
pub struct KinnSolver {
    scenario: Scenario,
    robot: Robot,
    scene: Option<PackScene>,
    cell: WorkCell,
    spec: MlpSpec,
    encoder: Encoder,
    head: Head,
}

impl KinnSolver {
    /// Assembles a solver from its parts; `cell` is what every answer is verified against.
    pub fn new(
        scenario: Scenario,
        robot: Robot,
        scene: Option<PackScene>,
        cell: WorkCell,
        spec: MlpSpec,
        encoder: Encoder,
        head: Head,
    ) -> Self {
        Self {
            scenario,
            robot,
            scene,
            cell,
            spec,
            encoder,
            head,
        }
    }

    /// The solver a card describes (`path` names the card in errors). The robot is this
    /// code's model of the scenario's robot in the card's scene, and must be the robot the
    /// card was trained for ([`Error::RobotMismatch`] otherwise); the card must carry a valid
    /// work cell (cards written before it was recorded are refused); the input and output
    /// sections must fit the network.
    pub fn from_card(card: &KinnCard, path: &Path) -> Result<Self> {
        let robot = match (&card.scene, card.scenario.robot_kind()) {
            (Some(scene), RobotKind::Mau) => scene.robot(),
            (_, kind) => kind.robot(),
        };
        if let Some(difference) = first_difference(
            &serde_json::to_value(robot.description()).unwrap_or_default(),
            &serde_json::to_value(&card.robot).unwrap_or_default(),
            "robot",
        ) {
            return Err(Error::RobotMismatch {
                path: path.to_path_buf(),
                robot: robot.name().to_string(),
                difference,
            });
        }
        let Some(cell) = card.work_cell.clone() else {
            return Err(Error::Card {
                path: path.to_path_buf(),
                reason: "no `work_cell`: the card predates verified KINN answers and does not \
                         say what its answers must be checked against; retrain the model"
                    .to_string(),
            });
        };
        cell.validate(path).map_err(|e| Error::Card {
            path: path.to_path_buf(),
            reason: format!("work_cell: {e}"),
        })?;
        let spec = card.architecture.spec.clone();
        let encoder = Encoder {
            orientation: card.input.orientation,
            flag: card.input.flag,
            frame: TargetFrame::new(card.input.frame, &robot),
            wrist_centre: card.input.wrist_centre,
            normalisation: card.input.normalisation.clone(),
        };
        if encoder.width() != spec.inputs
            || encoder.normalisation.offset.len() != spec.inputs
            || encoder.normalisation.scale.len() != spec.inputs
        {
            return Err(Error::Card {
                path: path.to_path_buf(),
                reason: format!(
                    "the input section describes {} features (normalisation: {} offsets, {} \
                     scales), the network takes {}",
                    encoder.width(),
                    encoder.normalisation.offset.len(),
                    encoder.normalisation.scale.len(),
                    spec.inputs
                ),
            });
        }
        check_head(&card.output.head, &spec, &robot, card.scenario).map_err(|reason| {
            Error::Card {
                path: path.to_path_buf(),
                reason,
            }
        })?;
        Ok(Self::new(
            card.scenario,
            robot,
            card.scene.clone(),
            cell,
            spec,
            encoder,
            card.output.head.clone(),
        ))
    }

    /// The scenario.
    pub fn scenario(&self) -> Scenario {
        self.scenario
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The pack scene.
    pub fn scene(&self) -> Option<&PackScene> {
        self.scene.as_ref()
    }

    /// The work cell every answer is verified against.
    pub fn work_cell(&self) -> &WorkCell {
        &self.cell
    }

    /// The network's layer sizes.
    pub fn spec(&self) -> &MlpSpec {
        &self.spec
    }

    /// The input encoding.
    pub fn encoder(&self) -> &Encoder {
        &self.encoder
    }

    /// The output head.
    pub fn head(&self) -> &Head {
        &self.head
    }

    /// Normalised input rows (flattened `[n, inputs]`) of poses, and each pose's frame shift.
    pub fn inputs(&self, poses: &[Pose]) -> (Vec<f32>, Vec<FrameShift>) {
        let mut out = Vec::with_capacity(poses.len() * self.spec.inputs);
        let shifts = poses
            .iter()
            .map(|pose| self.encoder.encode_into(pose, &mut out).1)
            .collect();
        (out, shifts)
    }

    /// The network's answers in the world, from its raw outputs (`[n, outputs]` row-major):
    /// full configurations (WBC) or base poses `[x_c, y_c, ψ_c]` (DC).
    pub fn answers(&self, raw: &[f32], shifts: &[FrameShift]) -> Vec<Vec<f64>> {
        raw.chunks_exact(self.spec.outputs)
            .zip(shifts)
            .map(|(r, shift)| self.encoder.answer(&self.head, r, shift))
            .collect()
    }

    /// The network's answers for poses, running `forward` (inputs `[batch, inputs]` row-major,
    /// the batch size → outputs `[batch, outputs]`) in batches of [`INFER_BATCH`].
    pub fn predict<E>(
        &self,
        poses: &[Pose],
        forward: impl Fn(Vec<f32>, usize) -> std::result::Result<Vec<f32>, E>,
    ) -> std::result::Result<Vec<Vec<f64>>, E> {
        let mut answers = Vec::with_capacity(poses.len());
        for chunk in poses.chunks(INFER_BATCH) {
            let (inputs, shifts) = self.inputs(chunk);
            let raw = forward(inputs, chunk.len())?;
            answers.extend(self.answers(&raw, &shifts));
        }
        Ok(answers)
    }

    /// Refines (WBC, at most `refine` LM steps where given) or completes (DC, by the
    /// closed-form arm IK from the predicted base) one prediction, and verifies it. With
    /// `refine`, an answer that still fails the verification is repaired where possible: DC
    /// by the verified base search ([`search_dc_base`]); MAU WBC by the closed-form arm from
    /// the answer's base, the same base search, then the kinematics crate's IK strategy
    /// ([`solve_verified`]); SAU WBC by the verified closed-form branch nearest the answer.
    /// [`Solution::repaired`] says when that happened.
    pub fn finish(
        &self,
        prediction: Vec<f64>,
        target: &Pose,
        refine: Option<&DlsOptions>,
    ) -> Solution {
        self.finish_with(prediction, target, refine, refine.is_some())
    }

    /// [`KinnSolver::finish`] for any start, the network's or another's (a constant seed, a
    /// neighbour's solution), with the verified fallback applied when `fallback` is set and
    /// never otherwise, whatever `refine` is: WBC refines `start` by at most `refine` LM
    /// steps where given (none: judged as it is, not even clamped to the limits); DC completes
    /// the base `start` by the closed-form arm (`refine` is not used). The answer is judged in
    /// the work cell; [`Solution::lm_iterations`] counts the LM steps taken (the fallback's
    /// own are not counted).
    pub fn finish_with(
        &self,
        start: Vec<f64>,
        target: &Pose,
        refine: Option<&DlsOptions>,
        fallback: bool,
    ) -> Solution {
        let cell = &self.cell;
        let mut repaired = false;
        let mut lm_iterations = 0;
        let outcome = match self.scenario {
            Scenario::MauDc => {
                let base = [start[0], start[1], start[2]];
                let mut outcome = evaluate_dc_base(&self.robot, cell, target, base);
                if fallback
                    && !outcome.success(Tolerance::EXACT)
                    && let Some(found) = search_dc_base(&self.robot, cell, target, base)
                {
                    outcome = found;
                    repaired = true;
                }
                outcome
            }
            Scenario::SauWbc | Scenario::MauWbc => {
                let mut config = start.clone();
                if let Some(options) = refine {
                    lm_iterations = self.robot.refine_counted(&mut config, target, options).2;
                }
                let mut outcome = evaluate_wbc(&self.robot, cell, &config, target);
                if fallback
                    && !outcome.success(Tolerance::EXACT)
                    && let Some(found) = wbc_fallback(&self.robot, cell, target, &config)
                {
                    outcome = found;
                    repaired = true;
                }
                outcome
            }
        };
        Solution {
            network: start,
            outcome,
            repaired,
            lm_iterations,
        }
    }

    /// Solves each pose: the network's answer (through `forward`, as [`KinnSolver::predict`]),
    /// refined or completed and judged, the refinement in parallel.
    pub fn solve<E>(
        &self,
        poses: &[Pose],
        forward: impl Fn(Vec<f32>, usize) -> std::result::Result<Vec<f32>, E>,
        refine: Option<&DlsOptions>,
    ) -> std::result::Result<Vec<Solution>, E> {
        let predictions = self.predict(poses, forward)?;
        Ok(predictions
            .into_par_iter()
            .zip(poses.par_iter())
            .map(|(prediction, target)| self.finish(prediction, target, refine))
            .collect())
    }
}

/// The first place two JSON values differ (`robot.arm.joints[2].d: 0.0 vs 0.1`), if any.
fn first_difference(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Option<String> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, v) in x {
                let here = format!("{at}.{k}");
                match y.get(k) {
                    Some(w) => {
                        if let Some(d) = first_difference(v, w, &here) {
                            return Some(d);
                        }
                    }
                    None => return Some(format!("{here} missing from the card")),
                }
            }
            y.keys()
                .find(|k| !x.contains_key(*k))
                .map(|k| format!("{at}.{k} unknown to this code"))
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (v, w))| first_difference(v, w, &format!("{at}[{i}]"))),
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (
                x.as_f64().unwrap_or(f64::NAN),
                y.as_f64().unwrap_or(f64::NAN),
            );
            // Numbers survive the JSON round trip exactly; anything else is another robot.
            (x != y).then(|| format!("{at}: this code {x}, the card {y}"))
        }
        _ => (a != b).then(|| format!("{at}: this code {a}, the card {b}")),
    }
}

/// Checks a card's output head against the network and the robot, so that decoding can never
/// read past the network's outputs.
fn check_head(
    head: &Head,
    spec: &MlpSpec,
    robot: &Robot,
    scenario: Scenario,
) -> std::result::Result<(), String> {
    if head.outputs != spec.outputs {
        return Err(format!(
            "the output head reads {} outputs, the network has {}",
            head.outputs, spec.outputs
        ));
    }
    let expected = match scenario {
        Scenario::MauDc => 3,
        _ => robot.dof(),
    };
    if head.entries.len() != expected {
        return Err(format!(
            "the output head has {} entries, the {scenario} scenario needs {expected}",
            head.entries.len()
        ));
    }
    for e in &head.entries {
        let needed = match e.kind {
            HeadKind::SinCos => 2,
            HeadKind::ScaledTanh { .. } | HeadKind::Linear { .. } => 1,
        };
        if e.columns.len() != needed || e.columns.iter().any(|&c| c >= spec.outputs) {
            return Err(format!(
                "head entry {} reads columns {:?}: needs {needed} below {}",
                e.name, e.columns, spec.outputs
            ));
        }
    }
    Ok(())
}

/// The answer for one pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The head's reading of the network (configuration, or base pose for DC).
    pub network: Vec<f64>,
    /// The final configuration and its verification.
    pub outcome: Outcome,
    /// Whether the verified fallback (base search, closed form) replaced the network's
    /// (refined) answer.
    pub repaired: bool,
    /// Levenberg–Marquardt iterations the refinement used (0 without refinement; the
    /// fallback's are not counted).
    pub lm_iterations: usize,
}

/// LM refinement settings for `steps` iterations at most, stopping below `tolerance`.
pub fn refine_options(steps: usize, tolerance: Tolerance) -> DlsOptions {
    DlsOptions {
        tolerance,
        max_iterations: steps,
        restarts: 0,
        ..DlsOptions::default()
    }
}
