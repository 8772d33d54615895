//! Rule 24 in the perceiving cell: every configuration the cell sends to a robot is solved
//! and passes the whole verification first.
//!
//! The screws sit on the top of one battery pack, at pack coordinates shared by both robots'
//! scenes (the SAU's pack scene in its own base frame, the MAU's in the floor frame; each the
//! scene of the robot's KINN card when the run names one, else the shipped default). A tool
//! target is the screw's nominal pose (tool axis straight down, the screw's yaw) moved by the
//! tool's offset so far and lifted by the standoff while aiming. It is solved by the robot's
//! KINN model when the run names one (the card's pipeline: the network, ≤ `refine_steps`
//! Levenberg–Marquardt steps for whole-body control or the closed-form arm from the predicted
//! base for decoupled control, the verified fallback), else by the exact solver (every
//! closed-form branch; for the MAU from a base beside the pack, searched on rings around it).
//! Whatever solved it, the configuration is then verified on its own against the target
//! (`unbolt_kinematics::verify` at the commanded tolerance: joint limits, pose, the floor, the
//! pack, self-collision and for the MAU its footprint and the target's clearance), and the
//! MAU's base travels there only along a path whose every sample keeps the chassis clear of
//! the pack: straight when it can, else around the pack through waypoints on a ring.
//!
//! A target that fails is never sent: the check before dispatch blocks the primitive (the
//! monitor replans), and a correction during an aim that fails leaves the tool where it was.
//! What was executed is re-verified when it is executed, and counted.

use std::rc::Rc;

use serde::{Deserialize, Serialize};
use unbolt_cards::kinn::{PackScene, evaluate_closed_form, refine_options, search_dc_base};
use unbolt_kinematics::{
    Pose, Robot, SAU_PEDESTAL_M, SAU_PEDESTAL_SIZE_M, Tolerance, VerifyOptions, WorkCell,
    base_clearance, pose_from_xyz_rpy, verify, xyz_rpy,
};
use unbolt_store::seed::{of_text, stream, unit_f64};

use super::messages::Motion;
use crate::KinnNet;
use crate::error::{Error, Result};

/// Settings of the cell's kinematic side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReachConfig {
    /// The SAU's KINN model in the run's model store, `family` (its current version) or
    /// `family/version` (a `sau-wbc` model, e.g. `kinn-sau-wbc/v1`); none: the exact
    /// closed-form solver.
    pub sau_kinn: Option<String>,
    /// The MAU's KINN model (`mau-dc` or `mau-wbc`), named the same way; none: the exact
    /// solver.
    pub mau_kinn: Option<String>,
    /// Levenberg–Marquardt steps after a whole-body network's answer.
    pub refine_steps: usize,
    /// Largest position error (m) of a configuration against its target.
    pub position_tolerance_m: f64,
    /// Largest orientation error (rad) against its target.
    pub orientation_tolerance_rad: f64,
    /// Height of the tool above the head while aiming, metres.
    pub standoff_m: f64,
    /// Spacing of the samples along a base path, metres.
    pub path_step_m: f64,
    /// The MAU's base where an episode starts, `[x, y, ψ]` (floor frame).
    pub mau_park: [f64; 3],
}

impl Default for ReachConfig {
    fn default() -> Self {
        Self {
            sau_kinn: None,
            mau_kinn: None,
            refine_steps: 10,
            position_tolerance_m: 1e-4,
            orientation_tolerance_rad: 1e-3,
            standoff_m: 0.05,
            path_step_m: 0.05,
            mau_park: [-1.8, 0.0, 0.0],
        }
    }
}

impl ReachConfig {
    /// Checks the numbers.
    pub fn validate(&self) -> Result<()> {
        for (key, v) in [
            ("reach.position_tolerance_m", self.position_tolerance_m),
            (
                "reach.orientation_tolerance_rad",
                self.orientation_tolerance_rad,
            ),
            ("reach.path_step_m", self.path_step_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(setting(key, format!("{v} is not a positive number")));
            }
        }
        if !(self.standoff_m.is_finite() && self.standoff_m >= 0.0) {
            return Err(setting(
                "reach.standoff_m",
                format!("{} is not a distance >= 0", self.standoff_m),
            ));
        }
        if self.mau_park.iter().any(|v| !v.is_finite()) {
            return Err(setting(
                "reach.mau_park",
                format!("{:?} is not finite", self.mau_park),
            ));
        }
        Ok(())
    }

    fn tolerance(&self) -> Tolerance {
        Tolerance {
            position_m: self.position_tolerance_m,
            orientation_rad: self.orientation_tolerance_rad,
        }
    }
}

fn setting(key: &str, reason: String) -> Error {
    Error::InvalidSetting {
        key: key.to_string(),
        reason,
    }
}

/// The SAU's pack scene when no KINN card gives one: the pack of `experiments/kinn/sau-wbc.toml`
/// (0.6 × 0.8 m, centred 0.75 m in front of the pedestal).
pub fn sau_default_scene() -> PackScene {
    PackScene {
        pack_center_m: [0.75, 0.0],
        pack_size_m: [0.6, 0.8],
        target_min_m: [0.45, -0.40, 0.30],
        target_max_m: [1.05, 0.40, 0.70],
        ..PackScene::default()
    }
}

/// Name of the SAU's pedestal among the MAU's obstacles.
pub const SAU_PEDESTAL_OBSTACLE: &str = "sau_pedestal";

/// Height of a screw head above the pack's top, metres.
const HEAD_HEIGHT_M: f64 = 0.01;
/// Margin between the screws and the edge of the part of the pack both robots reach, metres.
const LAYOUT_MARGIN_M: f64 = 0.05;

/// What a configuration is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Over the head, aiming (the standoff above the estimate).
    Aim,
    /// On the head (an insertion, a cut).
    Contact,
}

/// A solved and verified (or refused) target.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    /// The robot.
    pub robot: String,
    /// The target pose (the robot's scene frame).
    pub target: Pose,
    /// The configuration, when the solver produced one.
    pub config: Vec<f64>,
    /// Which solver produced it (`kinn`, `kinn+fallback`, `kinn+exact`, `closed_form`).
    pub solver: &'static str,
    /// Whether it passed the whole verification (and for the MAU, the base path).
    pub verified: bool,
    /// The failed checks, named (`position`, `footprint`, `collision`, `base_path`, …).
    pub failed: Vec<String>,
    /// Position and orientation error against the target.
    pub errors: (f64, f64),
    /// The MAU's base path, waypoints from where it stands to where it goes.
    pub base_path: Vec<[f64; 3]>,
}

impl Planned {
    /// One line for a rule check.
    pub fn detail(&self) -> String {
        let [x, y, z, ..] = xyz_rpy(&self.target);
        if self.verified {
            format!(
                "{} target ({x:.3}, {y:.3}, {z:.3}) m solved by {}, verified ({:.2e} m, \
                 {:.2e} rad)",
                self.robot, self.solver, self.errors.0, self.errors.1
            )
        } else {
            format!(
                "{} target ({x:.3}, {y:.3}, {z:.3}) m solved by {}: fails {}",
                self.robot,
                self.solver,
                self.failed.join(", ")
            )
        }
    }

    /// The `/cell/motion` message of this configuration.
    pub fn message(&self, screw: &str, stage: Stage, executed: bool) -> Motion {
        let finite = |v: f64| v.is_finite().then_some(v);
        Motion {
            robot: self.robot.clone(),
            screw: screw.to_string(),
            stage,
            target: xyz_rpy(&self.target),
            config: self.config.clone(),
            solver: self.solver.to_string(),
            verified: self.verified,
            failed: self.failed.clone(),
            position_error_m: finite(self.errors.0),
            orientation_error_rad: finite(self.errors.1),
            base_path: self.base_path.clone(),
            executed,
        }
    }
}

/// What the kinematic side did in one episode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ReachCounts {
    /// Targets solved and verified.
    pub verified: u64,
    /// Targets refused (their configuration failed a check; never sent).
    pub refused: u64,
    /// Points a retreat tried and the verification turned down before one passed (or before
    /// it gave up); not targets of the task, so not in `refused`.
    #[serde(default)]
    pub retreat_points_refused: u64,
    /// Configurations executed.
    pub executed: u64,
    /// Of those, configurations that failed the verification when executed (must be 0).
    pub executed_unverified: u64,
    /// Answers of a KINN network (before any fallback).
    pub kinn_answers: u64,
    /// Of those, answers the card's verified fallback (base search, closed form) replaced.
    pub kinn_repaired: u64,
    /// Of those, answers for which neither the network nor the card's fallback passed, so
    /// that the exact solver was asked.
    pub kinn_failed: u64,
    /// MAU base paths that went around the pack.
    pub detours: u64,
}

/// One robot: its kinematics, its scene, its solver and where its base stands.
struct Arm {
    name: String,
    robot: Robot,
    scene: PackScene,
    cell: WorkCell,
    kinn: Option<Rc<KinnNet>>,
    /// The MAU's base now (`None` for the SAU).
    base: Option<[f64; 3]>,
    /// Where the tool is (the arm's world frame): the FK of the last configuration executed,
    /// or, before any, over the base at [`HOME_TOOL_HEIGHT_M`].
    tool: [f64; 3],
}

impl Arm {
    /// A point of the arm's world frame in the pack frame: x, y from the pack's centre, z from
    /// its top (the frame both robots' scenes share).
    fn world_to_pack(&self, p: [f64; 3]) -> [f64; 3] {
        let [cx, cy] = self.scene.pack_center_m;
        [p[0] - cx, p[1] - cy, p[2] - self.scene.pack_height_m]
    }

    /// A point of the pack frame in the arm's world frame.
    fn pack_to_world(&self, p: [f64; 3]) -> [f64; 3] {
        let [cx, cy] = self.scene.pack_center_m;
        [p[0] + cx, p[1] + cy, p[2] + self.scene.pack_height_m]
    }
}

/// Height above the floor at which a robot that has not moved yet holds its tool, folded
/// over its base (m).
pub const HOME_TOOL_HEIGHT_M: f64 = 1.0;

/// Heights over the screw a retreating tool tries, lowest first (m); the last is the
/// clearance itself, straight over the screw.
const RETREAT_LIFTS_M: [f64; 3] = [0.10, 0.20, 0.30];

/// The cell's kinematic side: the screws' nominal poses and both robots' solvers.
pub struct Reach {
    config: ReachConfig,
    arms: Vec<Arm>,
    /// Per screw: pack coordinates of the head (x, y from the pack centre) and its yaw.
    screws: Vec<(String, [f64; 3])>,
    counts: ReachCounts,
}

impl Reach {
    /// The cell's kinematics for screws `screws` (laid out on a grid over the part of the pack
    /// both robots reach, yaws drawn from `seed`), with the KINN models `sau` and `mau` (their
    /// scenes used) or the exact solvers.
    pub fn new(
        config: &ReachConfig,
        sau: Option<Rc<KinnNet>>,
        mau: Option<Rc<KinnNet>>,
        screws: &[String],
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        let scene_of = |net: &Option<Rc<KinnNet>>, default: PackScene, key: &str| match net {
            None => Ok(default),
            Some(n) => n.solver().scene().cloned().ok_or_else(|| {
                setting(
                    key,
                    "the KINN model was trained on the whole workspace, not on a pack \
                         scene: the cell needs the pack it was trained around"
                        .to_string(),
                )
            }),
        };
        let sau_scene = scene_of(&sau, sau_default_scene(), "reach.sau_kinn")?;
        let mau_scene = scene_of(&mau, PackScene::default(), "reach.mau_kinn")?;
        let robot_of = |net: &Option<Rc<KinnNet>>, default: Robot| {
            net.as_ref().map_or(default, |n| n.solver().robot().clone())
        };
        // The SAU's pedestal stands in the MAU's work cell: at the SAU's world origin, which
        // is the pack frame's −(SAU pack centre), so in the MAU's world frame at its pack
        // centre minus the SAU's. Its chassis, arm and tool keep their clearances from it.
        let mut mau_cell = mau_scene.work_cell();
        let pedestal = [
            mau_scene.pack_center_m[0] - sau_scene.pack_center_m[0],
            mau_scene.pack_center_m[1] - sau_scene.pack_center_m[1],
        ];
        mau_cell
            .obstacles
            .push(unbolt_kinematics::Obstacle::upright_box(
                SAU_PEDESTAL_OBSTACLE,
                [pedestal[0], pedestal[1], SAU_PEDESTAL_M / 2.0],
                [
                    SAU_PEDESTAL_SIZE_M[0],
                    SAU_PEDESTAL_SIZE_M[1],
                    SAU_PEDESTAL_M,
                ],
                0.0,
            ));
        let park = config.mau_park;
        let arms = vec![
            Arm {
                name: unbolt_world::SAU.to_string(),
                robot: robot_of(&sau, Robot::sau()),
                cell: sau_scene.work_cell(),
                scene: sau_scene,
                kinn: sau,
                base: None,
                tool: [0.0, 0.0, HOME_TOOL_HEIGHT_M],
            },
            Arm {
                name: unbolt_world::MAU.to_string(),
                robot: robot_of(&mau, mau_scene.robot()),
                cell: mau_cell,
                scene: mau_scene,
                kinn: mau,
                base: Some(park),
                tool: [park[0], park[1], HOME_TOOL_HEIGHT_M],
            },
        ];
        let layout = layout(&arms, screws.len())?;
        let yaw_seed = of_text(seed, "reach.yaw");
        let screws = screws
            .iter()
            .zip(layout)
            .enumerate()
            .map(|(i, (name, [x, y]))| {
                let yaw = (unit_f64(stream(yaw_seed, i as u64)) - 0.5) * std::f64::consts::PI;
                (name.clone(), [x, y, yaw])
            })
            .collect();
        Ok(Self {
            config: config.clone(),
            arms,
            screws,
            counts: ReachCounts::default(),
        })
    }

    /// What it did so far.
    pub fn counts(&self) -> ReachCounts {
        self.counts
    }

    /// Whether `robot` is one this cell moves.
    pub fn moves(&self, robot: &str) -> bool {
        self.arms.iter().any(|a| a.name == robot)
    }

    /// The target of `robot`'s tool at `screw`, moved by the tool offset `[x, y, tilt_x,
    /// tilt_y]` (tool frame), at `stage`.
    pub fn target(&self, robot: &str, screw: &str, offset: [f64; 4], stage: Stage) -> Option<Pose> {
        let arm = self.arms.iter().find(|a| a.name == robot)?;
        let &(_, [px, py, yaw]) = self.screws.iter().find(|(n, _)| n == screw)?;
        let [cx, cy] = arm.scene.pack_center_m;
        let z = arm.scene.pack_height_m + HEAD_HEIGHT_M;
        // Tool axis (z) straight down, turned by the screw's yaw; the offset in the tool frame
        // (its z points down, so lifting is negative z).
        let nominal = pose_from_xyz_rpy([cx + px, cy + py, z, std::f64::consts::PI, 0.0, yaw]);
        let lift = match stage {
            Stage::Aim => self.config.standoff_m,
            Stage::Contact => 0.0,
        };
        Some(nominal * pose_from_xyz_rpy([offset[0], offset[1], -lift, offset[2], offset[3], 0.0]))
    }

    /// Solves and verifies `robot`'s configuration for `target` (nothing is sent), counted as
    /// a verified or a refused target.
    pub fn plan(&mut self, robot: &str, target: &Pose) -> Result<Planned> {
        let planned = self.solve_and_verify(robot, target)?;
        if planned.verified {
            self.counts.verified += 1;
        } else {
            self.counts.refused += 1;
        }
        Ok(planned)
    }

    /// [`Reach::plan`] without counting the target.
    fn solve_and_verify(&mut self, robot: &str, target: &Pose) -> Result<Planned> {
        let tolerance = self.config.tolerance();
        let refine = refine_options(self.config.refine_steps, Tolerance::EXACT);
        let step = self.config.path_step_m;
        let arm =
            self.arms.iter().find(|a| a.name == robot).ok_or_else(|| {
                setting("robot", format!("`{robot}` is not a robot of this cell"))
            })?;
        let exact = |arm: &Arm| -> Vec<f64> {
            let outcome = match arm.base {
                None => evaluate_closed_form(&arm.robot, &arm.cell, target, None),
                Some(_) => {
                    // Beside the pack's nearest side first; a side another obstacle blocks
                    // (the SAU's pedestal) gives way to the next.
                    let seeds = beside_pack(&arm.scene, target);
                    seeds
                        .iter()
                        .find_map(|&seed| search_dc_base(&arm.robot, &arm.cell, target, seed))
                        .unwrap_or_else(|| {
                            evaluate_closed_form(&arm.robot, &arm.cell, target, Some(seeds[0]))
                        })
                }
            };
            outcome.config
        };
        // The one verification, whatever produced the configuration.
        let check = |config: &[f64]| {
            verify(
                &arm.robot,
                config,
                target,
                &VerifyOptions::new(tolerance, arm.cell.clone()),
            )
        };
        let (config, solver, v) = match &arm.kinn {
            Some(net) => {
                let solution = net
                    .solve(std::slice::from_ref(target), Some(&refine))?
                    .pop()
                    .ok_or_else(|| setting("reach", "the KINN model gave no answer".into()))?;
                self.counts.kinn_answers += 1;
                let config = solution.outcome.config;
                let v = check(&config);
                if v.passed() {
                    if solution.repaired {
                        self.counts.kinn_repaired += 1;
                    }
                    let solver = if solution.repaired {
                        "kinn+fallback"
                    } else {
                        "kinn"
                    };
                    (config, solver, v)
                } else {
                    // Neither the network nor its card's fallback found a configuration that
                    // passes: the exact solver is asked before the target is refused.
                    self.counts.kinn_failed += 1;
                    let config = exact(arm);
                    let v = check(&config);
                    (config, "kinn+exact", v)
                }
            }
            None => {
                let config = exact(arm);
                let v = check(&config);
                (config, "closed_form", v)
            }
        };
        let mut failed: Vec<String> = Vec::new();
        if config.is_empty() {
            failed.push("no_solution".to_string());
        }
        for violation in &v.violations {
            let name = violation.check().to_string();
            if !failed.contains(&name) {
                failed.push(name);
            }
        }
        let mut base_path = Vec::new();
        if let (Some(from), true) = (arm.base, failed.is_empty()) {
            let to = [config[6], config[7], config[8]];
            match base_route(arm, from, to, step) {
                Some((path, detour)) => {
                    base_path = path;
                    if detour {
                        self.counts.detours += 1;
                    }
                }
                None => failed.push("base_path".to_string()),
            }
        }
        let verified = failed.is_empty();
        Ok(Planned {
            robot: robot.to_string(),
            target: *target,
            config,
            solver,
            verified,
            failed,
            errors: (v.position_err_m, v.orientation_err_rad),
            base_path,
        })
    }

    /// Sends a planned configuration to its robot: re-verified now (counted when it fails,
    /// which the planning makes impossible), and refused unless it was verified.
    pub fn execute(&mut self, planned: &Planned) -> Result<()> {
        if !planned.verified {
            return Err(setting(
                "reach",
                format!("refusing an unverified configuration: {}", planned.detail()),
            ));
        }
        let tolerance = self.config.tolerance();
        let arm = self
            .arms
            .iter_mut()
            .find(|a| a.name == planned.robot)
            .ok_or_else(|| setting("robot", format!("`{}` is not a robot", planned.robot)))?;
        let v = verify(
            &arm.robot,
            &planned.config,
            &planned.target,
            &VerifyOptions::new(tolerance, arm.cell.clone()),
        );
        self.counts.executed += 1;
        if !v.passed() {
            self.counts.executed_unverified += 1;
        }
        if arm.base.is_some() {
            arm.base = Some([planned.config[6], planned.config[7], planned.config[8]]);
        }
        let t = arm.robot.fk_unchecked(&planned.config).translation.vector;
        arm.tool = [t.x, t.y, t.z];
        Ok(())
    }

    /// Where `robot`'s tool is, in the pack frame (x, y from the pack's centre, z from its
    /// top): the frame in which the two robots' positions are compared (eq. 14).
    pub fn tool_in_pack(&self, robot: &str) -> Option<[f64; 3]> {
        let arm = self.arms.iter().find(|a| a.name == robot)?;
        Some(arm.world_to_pack(arm.tool))
    }

    /// Where `screw`'s head is, in the pack frame.
    pub fn screw_in_pack(&self, screw: &str) -> Option<[f64; 3]> {
        let &(_, [x, y, _]) = self.screws.iter().find(|(n, _)| n == screw)?;
        Some([x, y, HEAD_HEIGHT_M])
    }

    /// Moves `robot`'s tool at least `clearance_m` from `away_from` (pack frame) when it is
    /// nearer: to a point that far from it — toward the robot's base, then to either side,
    /// then beyond it, lifted by each of [`RETREAT_LIFTS_M`] in turn, and at last straight
    /// over it — that is as far from every other robot's tool, tool down; the first that is
    /// solved and verified like any target is sent. `None` when the tool is far enough
    /// already; when no point passes, the last plan is returned unsent (and none when no
    /// point keeps clear of the other robots).
    pub fn retreat(
        &mut self,
        robot: &str,
        away_from: [f64; 3],
        clearance_m: f64,
    ) -> Result<Option<Planned>> {
        let arm =
            self.arms.iter().find(|a| a.name == robot).ok_or_else(|| {
                setting("robot", format!("`{robot}` is not a robot of this cell"))
            })?;
        let now = arm.world_to_pack(arm.tool);
        let distance = |a: [f64; 3], b: [f64; 3]| {
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        };
        if distance(now, away_from) >= clearance_m {
            return Ok(None);
        }
        let home = arm.world_to_pack(match arm.base {
            Some([x, y, _]) => [x, y, 0.0],
            None => [0.0, 0.0, 0.0],
        });
        let (dx, dy) = (home[0] - away_from[0], home[1] - away_from[1]);
        let d = dx.hypot(dy).max(1e-9);
        let (ux, uy) = (dx / d, dy / d);
        // A millimetre beyond the clearance, so that the solver's tolerance cannot leave the
        // tool short of it.
        let reach = clearance_m + 1e-3;
        // The other robots' tools: the point must keep as clear of them (eq. 14).
        let others: Vec<[f64; 3]> = self
            .arms
            .iter()
            .filter(|a| a.name != robot)
            .map(|a| a.world_to_pack(a.tool))
            .collect();
        // Toward the robot's base first, then to either side, then beyond the screw.
        let directions = [(ux, uy), (-uy, ux), (uy, -ux), (-ux, -uy)];
        let points: Vec<[f64; 3]> = directions
            .iter()
            .flat_map(|&(ex, ey)| {
                RETREAT_LIFTS_M.iter().map(move |&lift| {
                    let h = (reach * reach - lift * lift).max(0.0).sqrt();
                    [
                        away_from[0] + ex * h,
                        away_from[1] + ey * h,
                        away_from[2] + lift,
                    ]
                })
            })
            .chain(std::iter::once([
                away_from[0],
                away_from[1],
                away_from[2] + reach,
            ]))
            .filter(|p| others.iter().all(|o| distance(*p, *o) >= reach))
            .map(|p| arm.pack_to_world(p))
            .collect();
        let mut last = None;
        for p in points {
            let target = pose_from_xyz_rpy([p[0], p[1], p[2], std::f64::consts::PI, 0.0, 0.0]);
            let planned = self.solve_and_verify(robot, &target)?;
            if planned.verified {
                self.counts.verified += 1;
                self.execute(&planned)?;
                return Ok(Some(planned));
            }
            self.counts.retreat_points_refused += 1;
            last = Some(planned);
        }
        Ok(last)
    }
}

/// Pack coordinates of `n` screws: a grid over the part of the pack top both robots' target
/// boxes cover, `LAYOUT_MARGIN_M` inside its edge.
fn layout(arms: &[Arm], n: usize) -> Result<Vec<[f64; 2]>> {
    let mut lo = [f64::NEG_INFINITY; 2];
    let mut hi = [f64::INFINITY; 2];
    for arm in arms {
        let s = &arm.scene;
        for k in 0..2 {
            let half = s.pack_size_m[k] / 2.0;
            let min = (s.target_min_m[k] - s.pack_center_m[k]).max(-half);
            let max = (s.target_max_m[k] - s.pack_center_m[k]).min(half);
            lo[k] = lo[k].max(min + LAYOUT_MARGIN_M);
            hi[k] = hi[k].min(max - LAYOUT_MARGIN_M);
        }
    }
    if !(lo[0] < hi[0] && lo[1] < hi[1]) {
        return Err(setting(
            "reach",
            "the two robots' pack scenes share no part of the pack top to place screws on"
                .to_string(),
        ));
    }
    let columns = (n as f64).sqrt().ceil().max(1.0) as usize;
    let rows = n.div_ceil(columns).max(1);
    let at = |k: usize, i: usize, count: usize| {
        if count == 1 {
            (lo[k] + hi[k]) / 2.0
        } else {
            lo[k] + (hi[k] - lo[k]) * i as f64 / (count - 1) as f64
        }
    };
    Ok((0..n)
        .map(|i| [at(0, i % columns, columns), at(1, i / columns, rows)])
        .collect())
}

/// Bases for the exact solver to search from, one beside each pack edge (facing it, a
/// chassis length away), the edge nearest the target first.
fn beside_pack(scene: &PackScene, target: &Pose) -> [[f64; 3]; 4] {
    let t = target.translation.vector;
    let [cx, cy] = scene.pack_center_m;
    let [hx, hy] = [scene.pack_size_m[0] / 2.0, scene.pack_size_m[1] / 2.0];
    let (dx, dy) = (t.x - cx, t.y - cy);
    let away = scene.pack_clearance_m + 0.75;
    let x_side = |s: f64| {
        [
            cx + s * (hx + away),
            t.y,
            if s > 0.0 { std::f64::consts::PI } else { 0.0 },
        ]
    };
    let y_side = |s: f64| [t.x, cy + s * (hy + away), -s * std::f64::consts::FRAC_PI_2];
    let (sx, sy) = (
        if dx < 0.0 { -1.0 } else { 1.0 },
        if dy < 0.0 { -1.0 } else { 1.0 },
    );
    // Nearest side (relative to the pack's half-sizes) first, its opposite last.
    if dx.abs() / hx >= dy.abs() / hy {
        [x_side(sx), y_side(sy), y_side(-sy), x_side(-sx)]
    } else {
        [y_side(sy), x_side(sx), x_side(-sx), y_side(-sy)]
    }
}

/// Heading step of the samples of a turn, radians.
const TURN_STEP_RAD: f64 = 0.05;

/// Whether the chassis at every sample of the segment `a → b` (heading interpolated) keeps
/// its clearance from the pack and stays in the floor region.
fn segment_clear(arm: &Arm, a: [f64; 3], b: [f64; 3], step: f64) -> bool {
    let Some(planar) = arm.robot.base() else {
        return true;
    };
    let length = (b[0] - a[0]).hypot(b[1] - a[1]);
    let dpsi = unbolt_kinematics::normalize_angle(b[2] - a[2]);
    let samples = (length / step)
        .max(dpsi.abs() / TURN_STEP_RAD)
        .ceil()
        .max(1.0) as usize;
    let probe = Pose::identity();
    (0..=samples).all(|k| {
        let s = k as f64 / samples as f64;
        let p = [
            a[0] + s * (b[0] - a[0]),
            a[1] + s * (b[1] - a[1]),
            a[2] + s * dpsi,
        ];
        let inside = planar.x_limits.contains(p[0]) && planar.y_limits.contains(p[1]);
        let clear = base_clearance(&arm.robot, p, &probe, &arm.cell)
            .is_none_or(|c| c.obstacle_m >= arm.cell.base_clearance_m);
        inside && clear
    })
}

/// One leg `a → b` whose every sample keeps clear: turning while driving, or turning first
/// (where there is room) and then driving, or driving and then turning; the poses it passes.
fn leg(arm: &Arm, a: [f64; 3], b: [f64; 3], step: f64) -> Option<Vec<[f64; 3]>> {
    [
        vec![a, b],
        vec![a, [a[0], a[1], b[2]], b],
        vec![a, [b[0], b[1], a[2]], b],
    ]
    .into_iter()
    .find(|poses| {
        poses
            .windows(2)
            .all(|w| segment_clear(arm, w[0], w[1], step))
    })
}

/// The base's path from `from` to `to`: one clear leg when there is one, else onto a ring of
/// waypoints around the pack, along it either way and off it (the shortest clear route);
/// `None` when none is clear.
fn base_route(arm: &Arm, from: [f64; 3], to: [f64; 3], step: f64) -> Option<(Vec<[f64; 3]>, bool)> {
    if let Some(direct) = leg(arm, from, to, step) {
        return Some((direct, false));
    }
    let s = &arm.scene;
    let [cx, cy] = s.pack_center_m;
    let footprint = arm.robot.base()?.footprint_m;
    // The ring clears every obstacle of the cell (the pack, the SAU's pedestal): its radius
    // is the farthest obstacle's reach from the pack centre plus the chassis' clearance and
    // half-diagonal.
    let reach = arm
        .cell
        .obstacles
        .iter()
        .map(|o| match o.shape {
            unbolt_kinematics::Shape::Box {
                center_m, size_m, ..
            } => (center_m[0] - cx).hypot(center_m[1] - cy) + size_m[0].hypot(size_m[1]) / 2.0,
            unbolt_kinematics::Shape::Sphere { center_m, radius_m } => {
                (center_m[0] - cx).hypot(center_m[1] - cy) + radius_m
            }
        })
        .fold(s.pack_size_m[0].hypot(s.pack_size_m[1]) / 2.0, f64::max);
    let radius = reach + s.pack_clearance_m + footprint[0].hypot(footprint[1]) / 2.0 + 0.05;
    const RING: usize = 12;
    let ring: Vec<[f64; 3]> = (0..RING)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / RING as f64;
            // Tangent heading: the chassis drives around the pack.
            let heading = unbolt_kinematics::normalize_angle(a + std::f64::consts::FRAC_PI_2);
            [cx + radius * a.cos(), cy + radius * a.sin(), heading]
        })
        .collect();
    let length = |path: &[[f64; 3]]| -> f64 {
        path.windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum()
    };
    // Legs onto the ring, along it (between neighbours) and off it, each checked once.
    let onto: Vec<Option<Vec<[f64; 3]>>> = ring.iter().map(|w| leg(arm, from, *w, step)).collect();
    let off: Vec<Option<Vec<[f64; 3]>>> = ring.iter().map(|w| leg(arm, *w, to, step)).collect();
    let forward: Vec<Option<Vec<[f64; 3]>>> = (0..RING)
        .map(|k| leg(arm, ring[k], ring[(k + 1) % RING], step))
        .collect();
    let backward: Vec<Option<Vec<[f64; 3]>>> = (0..RING)
        .map(|k| leg(arm, ring[(k + 1) % RING], ring[k], step))
        .collect();
    let mut best: Option<Vec<[f64; 3]>> = None;
    for (i, first) in onto.iter().enumerate() {
        let Some(first) = first else { continue };
        for (j, last) in off.iter().enumerate() {
            let Some(last) = last else { continue };
            // Around the ring from i to j, each way.
            for way in [1usize, RING - 1] {
                let mut path = first.clone();
                let mut k = i;
                let mut ok = true;
                while k != j {
                    let next = (k + way) % RING;
                    let along = if way == 1 {
                        &forward[k]
                    } else {
                        &backward[next]
                    };
                    match along {
                        Some(poses) => path.extend(poses.iter().skip(1)),
                        None => {
                            ok = false;
                            break;
                        }
                    }
                    k = next;
                }
                path.extend(last.iter().skip(1));
                if ok && best.as_ref().is_none_or(|b| length(&path) < length(b)) {
                    best = Some(path);
                }
            }
        }
    }
    best.map(|path| (path, true))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: usize) -> Vec<String> {
        (1..=n).map(|i| format!("s{i}")).collect()
    }

    #[test]
    fn every_screw_of_a_24_screw_pack_is_reached_by_both_robots_and_verified() {
        let mut reach = Reach::new(&ReachConfig::default(), None, None, &names(24), 7).unwrap();
        for robot in [unbolt_world::SAU, unbolt_world::MAU] {
            for i in 1..=24 {
                let screw = format!("s{i}");
                for stage in [Stage::Aim, Stage::Contact] {
                    let target = reach.target(robot, &screw, [0.0; 4], stage).unwrap();
                    let planned = reach.plan(robot, &target).unwrap();
                    assert!(planned.verified, "{}", planned.detail());
                    // The configuration's own FK is the target.
                    let arm = reach.arms.iter().find(|a| a.name == robot).unwrap();
                    let reached = arm.robot.fk(&planned.config).unwrap();
                    let (dp, _) = unbolt_kinematics::pose_error(&reached, &target);
                    assert!(dp < 1e-4, "{robot} {screw}: {dp}");
                    reach.execute(&planned).unwrap();
                }
            }
        }
        assert_eq!(reach.counts().executed_unverified, 0);
        assert_eq!(reach.counts().refused, 0);
    }

    #[test]
    fn a_target_inside_the_pack_is_refused_and_cannot_be_executed() {
        let mut reach = Reach::new(&ReachConfig::default(), None, None, &names(1), 0).unwrap();
        for robot in [unbolt_world::SAU, unbolt_world::MAU] {
            // 15 cm into the pack.
            let target = reach
                .target(robot, "s1", [0.0, 0.0, 0.0, 0.0], Stage::Contact)
                .unwrap()
                * pose_from_xyz_rpy([0.0, 0.0, 0.15, 0.0, 0.0, 0.0]);
            let planned = reach.plan(robot, &target).unwrap();
            assert!(!planned.verified, "{}", planned.detail());
            assert!(
                planned.failed.iter().any(|f| f == "collision"),
                "{:?}",
                planned.failed
            );
            assert!(reach.execute(&planned).is_err());
        }
        assert_eq!(reach.counts().executed, 0);
    }

    #[test]
    fn the_mau_drives_around_the_pack_when_the_straight_path_crosses_it() {
        let mut reach = Reach::new(&ReachConfig::default(), None, None, &names(1), 0).unwrap();
        let arm = reach
            .arms
            .iter()
            .find(|a| a.name == unbolt_world::MAU)
            .unwrap();
        // From the far side of the pack (x = -1.8) to the near side (x = +1.8).
        let from = [-1.8, 0.0, 0.0];
        let to = [1.8, 0.0, std::f64::consts::PI];
        assert!(!segment_clear(arm, from, to, 0.05));
        let (path, detour) = base_route(arm, from, to, 0.05).expect("a detour");
        assert!(detour);
        assert!(path.len() >= 3, "{path:?}");
        for w in path.windows(2) {
            assert!(segment_clear(arm, w[0], w[1], 0.05), "{w:?}");
        }
        // And a target on the pack's far side is planned with a base path that keeps clear.
        reach.arms[1].base = Some(to);
        let target = reach
            .target(unbolt_world::MAU, "s1", [0.0; 4], Stage::Aim)
            .unwrap();
        let planned = reach.plan(unbolt_world::MAU, &target).unwrap();
        assert!(planned.verified, "{}", planned.detail());
        assert_eq!(planned.base_path.first(), Some(&to));
    }

    #[test]
    fn the_same_seed_lays_out_the_same_screws() {
        let a = Reach::new(&ReachConfig::default(), None, None, &names(5), 3).unwrap();
        let b = Reach::new(&ReachConfig::default(), None, None, &names(5), 3).unwrap();
        let c = Reach::new(&ReachConfig::default(), None, None, &names(5), 4).unwrap();
        assert_eq!(a.screws, b.screws);
        assert_ne!(a.screws, c.screws);
    }

    #[test]
    fn the_sau_pedestal_is_an_obstacle_of_the_mau() {
        let mut reach = Reach::new(&ReachConfig::default(), None, None, &names(24), 7).unwrap();
        let mau = reach
            .arms
            .iter()
            .find(|a| a.name == unbolt_world::MAU)
            .unwrap();
        let pedestal = mau
            .cell
            .obstacles
            .iter()
            .find(|o| o.name == SAU_PEDESTAL_OBSTACLE)
            .expect("the pedestal among the MAU's obstacles");
        // In the pack frame the pedestal stands where the SAU's base is.
        let unbolt_kinematics::Shape::Box { center_m, .. } = pedestal.shape else {
            panic!("a box");
        };
        let sau_base = reach.tool_in_pack(unbolt_world::SAU).unwrap();
        let at = mau.world_to_pack(center_m);
        assert!((at[0] - sau_base[0]).abs() < 1e-9 && (at[1] - sau_base[1]).abs() < 1e-9);
        // Every screw is still reached, and no MAU base path comes within the chassis'
        // clearance of the pedestal.
        let alone = WorkCell {
            obstacles: vec![pedestal.clone()],
            ..mau.cell.clone()
        };
        for i in 1..=24 {
            let target = reach
                .target(
                    unbolt_world::MAU,
                    &format!("s{i}"),
                    [0.0; 4],
                    Stage::Contact,
                )
                .unwrap();
            let planned = reach.plan(unbolt_world::MAU, &target).unwrap();
            assert!(planned.verified, "{}", planned.detail());
            let mau = reach
                .arms
                .iter()
                .find(|a| a.name == unbolt_world::MAU)
                .unwrap();
            for &b in &planned.base_path {
                let c = base_clearance(&mau.robot, b, &target, &alone).unwrap();
                assert!(
                    c.obstacle_m >= alone.base_clearance_m,
                    "{b:?}: {}",
                    c.obstacle_m
                );
            }
            reach.execute(&planned).unwrap();
        }
        // A chassis parked on the pedestal is refused.
        let target = reach
            .target(unbolt_world::MAU, "s1", [0.0; 4], Stage::Aim)
            .unwrap();
        let mut planned = reach.plan(unbolt_world::MAU, &target).unwrap();
        let mau = reach
            .arms
            .iter()
            .find(|a| a.name == unbolt_world::MAU)
            .unwrap();
        planned.config[6] = center_m[0];
        planned.config[7] = center_m[1];
        let v = verify(
            &mau.robot,
            &planned.config,
            &target,
            &VerifyOptions::new(Tolerance::EXACT, alone.clone()),
        );
        assert!(!v.passed());
    }

    #[test]
    fn a_retreat_moves_the_tool_clear_of_the_screw_and_is_verified() {
        let mut reach = Reach::new(&ReachConfig::default(), None, None, &names(6), 1).unwrap();
        for robot in [unbolt_world::SAU, unbolt_world::MAU] {
            for i in 1..=6 {
                let screw = format!("s{i}");
                let target = reach
                    .target(robot, &screw, [0.0; 4], Stage::Contact)
                    .unwrap();
                let planned = reach.plan(robot, &target).unwrap();
                reach.execute(&planned).unwrap();
                let at = reach.screw_in_pack(&screw).unwrap();
                let near = reach.tool_in_pack(robot).unwrap();
                let d = |p: [f64; 3]| {
                    ((p[0] - at[0]).powi(2) + (p[1] - at[1]).powi(2) + (p[2] - at[2]).powi(2))
                        .sqrt()
                };
                // The tool is on the head (its TCP a head height over the pack's top).
                assert!(d(near) < 1e-3, "{robot} {screw}: {near:?} vs {at:?}");
                let executed = reach.counts().executed;
                let retreat = reach.retreat(robot, at, 0.40).unwrap().expect("a retreat");
                assert!(retreat.verified, "{robot} {screw}: {}", retreat.detail());
                assert_eq!(reach.counts().executed, executed + 1);
                let away = reach.tool_in_pack(robot).unwrap();
                assert!(d(away) >= 0.40, "{robot} {screw}: {}", d(away));
                // Far enough already: nothing moves.
                assert!(reach.retreat(robot, at, 0.40).unwrap().is_none());
            }
        }
        assert_eq!(reach.counts().executed_unverified, 0);
    }
}
