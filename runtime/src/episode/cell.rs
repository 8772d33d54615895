//! The perceiving cell: the scripted world's symbolic truth (rust, obstacles and heads revealed
//! as they are met) with the screw's pose made physical and perceived by the exported
//! networks.
//!
//! A `move` (or the SAU's `aim`) leaves the tool at a coarse pose: the true screw pose in the
//! tool's camera frame is drawn from the scene distribution (the lateral offset up to 15 mm,
//! tilts up to 10°). `aim_v` renders the eye-in-hand RGB-D frame at the tool's current pose and
//! the vision network reads it; `aim_f` simulates the force exploration from the tool's
//! current offset and the force network reads the trace. Each reading updates a Kalman filter
//! of the screw pose (x, y, tilt_x, tilt_y): a reading is first inverted through its card's
//! measurement model (reading = gain ∘ truth + offset + noise, fitted on the validation split:
//! a network that reads a component weakly shrinks it towards zero, and counts as the weak
//! measurement it is), a χ² gate checks the innovation (a force reading that disagrees with
//! vision re-initialises the filter from force, §4.3's cross-validation), and the tool moves
//! to the filter's mean. `insert` captures the head only when the remaining offset is within
//! the sleeve's capture (1.5 mm lateral, 2° tilt by default); a missed insertion is observed
//! as `clamped` and `target_aim` false, grows the filter's covariance by the capture's size
//! (the belief it followed was wrong), and the monitor replans (aim_f, insert; aim_v again
//! when force exploration is off).
//! Every frame, trace, reading, fusion step and insertion is logged; the simulator's truth
//! behind each frame and trace goes to `/sim/truth`, for evaluation only.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;

use base64::Engine as _;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use unbolt_cards::{PoseKalman, PoseMeasurement, PoseSensor, PredicateHeads};
use unbolt_datasets::{ALIGNED_LATERAL_M, ALIGNED_TILT_RAD, Distribution};
use unbolt_sim::{
    AIM_LATERAL_M, AIM_TILT_RAD, FORCE_LATERAL_M, FORCE_TILT_RAD, VisionParams, render_vision,
    sample_force_params, sample_vision_params, simulate_force,
};
use unbolt_store::seed::{of_text, stream, unit_f64};
use unbolt_world::{Atom, Command, ContingencyWorld, Observation, StateSource, Step, World};

use super::checks::{Audit, CellChecks, Key, Shared, View, key_of, stage_of};
use super::log::SIM_EPOCH_NS;
use super::messages::{Message, WrenchStamped};
use super::reach::{Reach, ReachCounts, Stage};
use super::schemas::{
    CAMERA_CALIBRATION, CAMERA_COLOR, CAMERA_DEPTH, DISTURBANCE, FORCE, FUSION, INSERTION, MOTION,
    TRUTH, Topic, VISION, WRENCH,
};
use crate::error::{Error, Result};
use crate::perception::{Perception, VisionReading};

/// The pose components the filter tracks, tool (camera) frame.
const FUSED: [&str; 4] = ["x", "y", "tilt_x", "tilt_y"];

/// Which readings move the tool before an insertion (Table C.4's three rows).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fusion {
    /// Vision only: `aim_f` is not available.
    Vision,
    /// Force only: frames are read and logged but do not move the tool.
    Force,
    /// Both, fused by the Kalman filter.
    #[default]
    Fused,
}

/// What the cell's readings are.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Readings {
    /// The networks' estimates (the system as built).
    #[default]
    Networks,
    /// An ablation: the simulator's true offset plus Gaussian noise at the precision the paper
    /// reports for its networks (Table C.5 at 5 000 images: 1.19 mm / 1.13° RMSE for vision;
    /// Table C.6: 0.433 mm / 0.268° for force; spread evenly over the components), with
    /// matching filter covariances, and the head always found. The networks still read every
    /// frame and trace (logged as usual); only the pose they give is replaced.
    PaperPrecision,
    /// The trivial baseline beside the networks: every pose reading is the constant zero
    /// offset (the mean of the training labels, which are centred), the head always found, the
    /// networks' covariances in the filter — what the cell does without perception.
    Constant,
}

impl Readings {
    /// Every kind, in the reports' order.
    pub const ALL: [Readings; 3] = [
        Readings::Networks,
        Readings::Constant,
        Readings::PaperPrecision,
    ];

    /// Its name in settings and reports.
    pub fn name(self) -> &'static str {
        match self {
            Readings::Networks => "networks",
            Readings::PaperPrecision => "paper_precision",
            Readings::Constant => "constant",
        }
    }
}

impl std::str::FromStr for Readings {
    type Err = Error;
    /// A name (`paper-precision` is also accepted for `paper_precision`).
    fn from_str(s: &str) -> Result<Self> {
        Readings::ALL
            .into_iter()
            .find(|r| r.name() == s.replace('-', "_"))
            .ok_or_else(|| Error::InvalidSetting {
                key: "readings".to_string(),
                reason: format!(
                    "`{s}` is not one of {}",
                    Readings::ALL.map(Readings::name).join(", ")
                ),
            })
    }
}

/// √3: the vision RMSE is over x, y and z.
const SQRT_3: f64 = 1.732_050_807_568_877_2;
/// Per-component σ of the paper-precision readings, (lateral m, tilt rad): each RMSE spread
/// evenly over its components.
const PAPER_VISION_SIGMA: (f64, f64) = (
    1.19e-3 / SQRT_3,
    1.13 * DEG_TO_RAD * std::f64::consts::FRAC_1_SQRT_2,
);
const PAPER_FORCE_SIGMA: (f64, f64) = (
    0.433e-3 * std::f64::consts::FRAC_1_SQRT_2,
    0.268 * DEG_TO_RAD * std::f64::consts::FRAC_1_SQRT_2,
);
const DEG_TO_RAD: f64 = std::f64::consts::PI / 180.0;

/// Settings of the perceiving cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CellConfig {
    /// The scene distribution frames and traces are drawn from.
    pub distribution: Distribution,
    /// Which readings move the tool.
    pub fusion: Fusion,
    /// Largest lateral offset (m) at which the sleeve captures the head.
    pub capture_lateral_m: f64,
    /// Largest tilt (rad) at which it does.
    pub capture_tilt_rad: f64,
    /// χ² gate on a reading's normalised innovation (4 components; 13.28 is the 99 % point):
    /// a force reading beyond it disagrees with the estimate so far.
    pub gate_chi2: f64,
    /// Disturbances of the cell (all off by default).
    pub disturbances: Disturbances,
    /// The networks' readings, the constant baseline, or the paper-precision ablation.
    pub readings: Readings,
}

/// Disturbances of the perceiving cell, each drawn from the episode's seed on its own stream
/// (turning one on or changing its rate leaves the others' draws where they were), each
/// logged on `/sim/disturbance` where it happens.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Disturbances {
    /// Probability per frame of an illumination change: every light and the ambient scaled by
    /// a factor drawn uniformly in `illumination_range`.
    pub illumination: f64,
    /// The range of that factor.
    pub illumination_range: [f64; 2],
    /// Probability per frame of a reflection: a bright patch of the environment near the
    /// mirror direction of the camera, seen as glare on the head.
    pub reflection: f64,
    /// Probability per engagement that an obstacle appears after the tool arrived: a cable
    /// across the head, rendered in every frame of the engagement until `clean_obs` removes
    /// it; when the frame shows it blocking the sleeve, the screw is not clear any more (the
    /// insertion runs into it and reveals it).
    pub obstacle: f64,
    /// Probability per insertion of a slip: the sleeve goes down off the tool's pose by a
    /// lateral distance drawn uniformly up to `slip_m`, in a direction drawn uniformly.
    pub slip: f64,
    /// The largest slip, metres.
    pub slip_m: f64,
    /// Probability per aim of a sensor dropout: the frame or the trace is lost, the aim's
    /// effects are not observed, and the monitor replans it.
    pub dropout: f64,
}

impl Default for Disturbances {
    fn default() -> Self {
        Self {
            illumination: 0.0,
            illumination_range: [0.35, 2.0],
            reflection: 0.0,
            obstacle: 0.0,
            slip: 0.0,
            slip_m: 0.004,
            dropout: 0.0,
        }
    }
}

impl Disturbances {
    /// Every disturbance at one rate (the §5.4 deployment runs).
    pub fn all(rate: f64) -> Self {
        Self {
            illumination: rate,
            reflection: rate,
            obstacle: rate,
            slip: rate,
            dropout: rate,
            ..Self::default()
        }
    }

    /// Checks the rates and ranges.
    pub fn validate(&self) -> Result<()> {
        for (key, p) in [
            ("cell.disturbances.illumination", self.illumination),
            ("cell.disturbances.reflection", self.reflection),
            ("cell.disturbances.obstacle", self.obstacle),
            ("cell.disturbances.slip", self.slip),
            ("cell.disturbances.dropout", self.dropout),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(Error::InvalidSetting {
                    key: key.to_string(),
                    reason: format!("{p} is not a probability in [0, 1]"),
                });
            }
        }
        let [lo, hi] = self.illumination_range;
        if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo <= hi) {
            return Err(Error::InvalidSetting {
                key: "cell.disturbances.illumination_range".to_string(),
                reason: format!("[{lo}, {hi}] is not a range 0 < min <= max"),
            });
        }
        if !(self.slip_m.is_finite() && self.slip_m >= 0.0) {
            return Err(Error::InvalidSetting {
                key: "cell.disturbances.slip_m".to_string(),
                reason: format!("{} is not a distance >= 0", self.slip_m),
            });
        }
        Ok(())
    }
}

/// How many of each disturbance an episode met.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DisturbanceCounts {
    /// Frames under changed illumination.
    pub illumination: u64,
    /// Frames with a reflection.
    pub reflection: u64,
    /// Obstacles that appeared.
    pub obstacle: u64,
    /// Insertions that slipped.
    pub slip: u64,
    /// Frames or traces lost.
    pub dropout: u64,
}

impl Default for CellConfig {
    fn default() -> Self {
        Self {
            distribution: Distribution::Line,
            fusion: Fusion::Fused,
            capture_lateral_m: ALIGNED_LATERAL_M,
            capture_tilt_rad: ALIGNED_TILT_RAD,
            gate_chi2: 13.28,
            disturbances: Disturbances::default(),
            readings: Readings::Networks,
        }
    }
}

impl CellConfig {
    /// Checks the tolerances and the gate.
    pub fn validate(&self) -> Result<()> {
        for (key, v) in [
            ("cell.capture_lateral_m", self.capture_lateral_m),
            ("cell.capture_tilt_rad", self.capture_tilt_rad),
            ("cell.gate_chi2", self.gate_chi2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::InvalidSetting {
                    key: key.to_string(),
                    reason: format!("{v} is not a positive number"),
                });
            }
        }
        self.disturbances.validate()
    }
}

/// What the cell's perception did in one episode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PerceptionCounts {
    /// Frames the vision network read.
    pub frames: u64,
    /// Of those, frames whose head pattern it did not find (`pattern` below τ).
    pub pattern_missed: u64,
    /// Force explorations the force network read.
    pub explorations: u64,
    /// Force readings that disagreed with the estimate so far (gate exceeded).
    pub disagreements: u64,
    /// Insertions that went down.
    pub insertions: u64,
    /// Of those, insertions that missed the head.
    pub missed_insertions: u64,
    /// Arrivals whose scene's own obstacle blocked the sleeve (an obstacle of the world until
    /// clean_obs).
    #[serde(default)]
    pub scene_obstructed: u64,
    /// The disturbances met.
    #[serde(default)]
    pub disturbed: DisturbanceCounts,
}

/// A message the cell emitted while running a command, `offset_ns` after the command began.
#[derive(Debug, Clone, PartialEq)]
pub struct CellMessage {
    /// Its channel.
    pub topic: Topic,
    /// Time since the command began.
    pub offset_ns: u64,
    /// The message.
    pub data: Message,
}

/// The tool's offset from where it arrived, `[x, y, tilt_x, tilt_y]` (m, rad): logged with
/// every reading as `tool_offset`, so a relabeller can express a pose verified later in the
/// frame of an earlier reading.
///
/// A robot engaged on a screw: the scene it sees, the true pose of the screw relative to the
/// tool when it arrived, what the tool has moved since, and the filter.
struct Engagement {
    scene: VisionParams,
    /// True (x, y, tilt_x, tilt_y) of the screw in the tool frame at arrival.
    arrival: [f64; 4],
    /// How far the tool has moved since, in the same components.
    applied: [f64; 4],
    filter: PoseKalman,
    /// Readings the filter accepted since arrival.
    accepted: u32,
    /// An obstacle that appeared after arrival (until it is cleaned away).
    obstacle: Option<unbolt_sim::Obstacle>,
    /// Frames of this engagement in which the network did not find the head: each next frame
    /// is taken at the next exposure of [`EXPOSURE_BRACKET`].
    looks_missed: usize,
    /// Its number within the episode (from 1), logged with every reading.
    number: u64,
}

/// Exposure factors a camera tries in turn after a frame in which the head was not found (a
/// black-oxide head on a dark cover under dim light, a bright head in glare): the frame after
/// the k-th miss is taken at `EXPOSURE_BRACKET[(k − 1) mod 4]` times the scene's exposure.
pub const EXPOSURE_BRACKET: [f64; 4] = [2.5, 0.4, 6.0, 0.16];

impl Engagement {
    /// The true offset of the screw from the tool now.
    fn offset(&self) -> [f64; 4] {
        std::array::from_fn(|i| self.arrival[i] - self.applied[i])
    }
}

/// The perceiving cell (a [`StateSource`] for the monitor).
pub struct PerceivedCell<'p> {
    inner: ContingencyWorld,
    world: World,
    perception: &'p Perception,
    config: CellConfig,
    seed: u64,
    draws: u64,
    arrivals: u64,
    engaged: BTreeMap<Key, Engagement>,
    /// The kinematics and what the runtime's checks read.
    shared: Rc<RefCell<Shared>>,
    vision_sensor: PoseSensor,
    force_sensor: PoseSensor,
    /// How each network's reading becomes a measurement (identity for the ablations' unbiased
    /// readings and for cards without a fitted measurement model).
    vision_reader: Reader,
    force_reader: Reader,
    /// Messages per channel written so far (the cell is the only writer of its channels, so
    /// these are the log's sequence numbers).
    sequences: BTreeMap<&'static str, u32>,
    pending: Vec<CellMessage>,
    counts: PerceptionCounts,
    /// Draws made on each disturbance's stream.
    disturbance_draws: BTreeMap<&'static str, u64>,
}

/// One Kalman update, as logged on `/perception/fusion`.
struct FusionStep<'i> {
    sensor: &'static str,
    measured: [f64; 4],
    innovation: &'i unbolt_cards::Innovation,
    disagreement: bool,
    correction: [f64; 4],
}

/// How a network's reading of the filtered components becomes a measurement of them: through
/// the card's measurement model restricted to them, or taken as it is.
#[derive(Debug, Clone, PartialEq)]
struct Reader(Option<PoseMeasurement>);

impl Reader {
    /// Readings taken as unbiased measurements.
    const IDENTITY: Self = Self(None);

    fn measure(&self, reading: [f64; 4]) -> [f64; 4] {
        match &self.0 {
            Some(m) => {
                let z = m.invert(&reading);
                std::array::from_fn(|i| z[i])
            }
            None => reading,
        }
    }
}

/// The sensor of a card's pose noise restricted to the filtered components, and how its
/// readings are measured: through the card's fitted measurement model when it has one (the
/// inverted model's noise is then the sensor's), else as unbiased readings with the residual
/// covariance.
fn sensor(name: &str, heads: &PredicateHeads) -> Result<(PoseSensor, Reader)> {
    match &heads.pose_measurement {
        Some(m) => {
            let m =
                m.check()
                    .and_then(|()| m.restrict(&FUSED))
                    .map_err(|e| Error::InvalidSetting {
                        key: format!("{name} card pose measurement"),
                        reason: e.to_string(),
                    })?;
            let noise = m.inverted_noise();
            Ok((PoseSensor::new(name, &FUSED, noise)?, Reader(Some(m))))
        }
        None => {
            let covariance = &heads.residual_covariance;
            let idx = FUSED
                .iter()
                .map(|c| {
                    covariance
                        .components
                        .iter()
                        .position(|x| x == c)
                        .ok_or_else(|| Error::InvalidSetting {
                            key: format!("{name} card residual covariance"),
                            reason: format!("has no component `{c}`"),
                        })
                })
                .collect::<Result<Vec<_>>>()?;
            let matrix = idx
                .iter()
                .map(|&i| idx.iter().map(|&j| covariance.matrix[i][j]).collect())
                .collect();
            Ok((PoseSensor::new(name, &FUSED, matrix)?, Reader::IDENTITY))
        }
    }
}

/// A frame as PNG bytes (encoding an in-memory image fails only on a size overflow).
fn png<E: std::fmt::Display>(encoded: std::result::Result<Vec<u8>, E>) -> Result<Vec<u8>> {
    encoded.map_err(|e| Error::InvalidSetting {
        key: "camera".into(),
        reason: format!("PNG encoding failed: {e}"),
    })
}

fn stamp(t_ns: u64) -> Value {
    json!({"sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000})
}

impl<'p> PerceivedCell<'p> {
    /// The cell over a scripted world, perceiving with `perception` and moving its robots
    /// through `reach`; `seed` drives every scene and trace it draws.
    pub fn new(
        inner: ContingencyWorld,
        world: &World,
        perception: &'p Perception,
        reach: Reach,
        config: &CellConfig,
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        let diagonal = |name: &str, (lateral, tilt): (f64, f64)| {
            let v = [lateral, lateral, tilt, tilt];
            let matrix = (0..4)
                .map(|i| {
                    (0..4)
                        .map(|j| if i == j { v[i] * v[i] } else { 0.0 })
                        .collect()
                })
                .collect();
            PoseSensor::new(name, &FUSED, matrix)
        };
        let ((vision_sensor, vision_reader), (force_sensor, force_reader)) = match config.readings {
            Readings::Networks | Readings::Constant => (
                sensor("vision", &perception.vision.card().body.predicates)?,
                sensor("force", &perception.force.card().body.predicates)?,
            ),
            // Truth plus Gaussian noise: unbiased readings.
            Readings::PaperPrecision => (
                (diagonal("vision", PAPER_VISION_SIGMA)?, Reader::IDENTITY),
                (diagonal("force", PAPER_FORCE_SIGMA)?, Reader::IDENTITY),
            ),
        };
        Ok(Self {
            inner,
            world: world.clone(),
            perception,
            config: config.clone(),
            seed,
            draws: 0,
            arrivals: 0,
            engaged: BTreeMap::new(),
            shared: Shared::new(reach),
            vision_sensor,
            force_sensor,
            vision_reader,
            force_reader,
            sequences: BTreeMap::new(),
            pending: Vec::new(),
            counts: PerceptionCounts::default(),
            disturbance_draws: BTreeMap::new(),
        })
    }

    /// What the perception did so far.
    pub fn counts(&self) -> PerceptionCounts {
        self.counts
    }

    /// What the kinematic side did so far.
    pub fn reach_counts(&self) -> ReachCounts {
        self.shared.borrow().reach.counts()
    }

    /// The runtime's checks of rules 15, 16 and 24 over this cell, for the monitor.
    pub fn checks(&self) -> CellChecks {
        CellChecks {
            shared: Rc::clone(&self.shared),
            world: self.world.clone(),
        }
    }

    /// Publishes what the checks know of `key`'s engagement (nothing when it ended).
    fn publish(&mut self, key: &Key) {
        let view = self.engaged.get(key).map(|e| View {
            applied: e.applied,
            accepted: e.accepted,
            finite: e.filter.mean().iter().all(|v| v.is_finite()),
        });
        let mut shared = self.shared.borrow_mut();
        match view {
            Some(v) => shared.views.insert(key.clone(), v),
            None => shared.views.remove(key),
        };
    }

    /// The messages emitted since the last call.
    pub fn take_messages(&mut self) -> Vec<CellMessage> {
        std::mem::take(&mut self.pending)
    }

    fn emit(&mut self, topic: Topic, offset_ns: u64, data: impl Into<Message>) -> u32 {
        let seq = self.sequences.entry(topic.name).or_insert(0);
        *seq += 1;
        self.pending.push(CellMessage {
            topic,
            offset_ns,
            data: data.into(),
        });
        *seq
    }

    /// The filter's process noise: one step per missed insertion, of the capture's size.
    fn miss_sigmas(&self) -> [f64; 4] {
        let (lateral, tilt) = (self.config.capture_lateral_m, self.config.capture_tilt_rad);
        [lateral, lateral, tilt, tilt]
    }

    fn draw(&mut self) -> u64 {
        self.draws += 1;
        self.draws
    }

    /// Whether disturbance `kind` (at probability `p`) happens now, on its own stream; when
    /// it does, two more uniform numbers for its magnitude.
    fn disturbed(&mut self, kind: &'static str, p: f64) -> Option<[f64; 2]> {
        if p <= 0.0 {
            return None;
        }
        let n = self.disturbance_draws.entry(kind).or_insert(0);
        *n += 1;
        let base = of_text(self.seed, &format!("disturbance.{kind}"));
        let u = |k: u64| unit_f64(stream(base, 3 * *n + k));
        (u(0) < p).then(|| [u(1), u(2)])
    }

    /// For the paper-precision ablation: `truth` with Gaussian noise of σ (lateral, tilt) per
    /// component, on its own stream.
    fn paper_reading(
        &mut self,
        sensor: &'static str,
        truth: [f64; 4],
        sigma: (f64, f64),
    ) -> [f64; 4] {
        let n = self.disturbance_draws.entry(sensor).or_insert(0);
        *n += 1;
        let base = of_text(self.seed, &format!("paper_precision.{sensor}"));
        let k = *n;
        std::array::from_fn(|i| {
            let u1 = unit_f64(stream(base, 8 * k + 2 * i as u64)).max(f64::MIN_POSITIVE);
            let u2 = unit_f64(stream(base, 8 * k + 2 * i as u64 + 1));
            let g = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            truth[i] + g * if i < 2 { sigma.0 } else { sigma.1 }
        })
    }

    /// Logs a disturbance on `/sim/disturbance`.
    fn log_disturbance(&mut self, key: &Key, kind: &str, t: u64, detail: Value) {
        let engagement = self.engaged.get(key).map(|e| e.number);
        self.emit(
            DISTURBANCE,
            t,
            json!({"robot": key.0, "screw": key.1, "engagement": engagement, "kind": kind,
                   "detail": detail}),
        );
    }

    fn atom(&self, predicate: &str, args: &[&str]) -> Atom {
        Atom::new(predicate, args)
    }

    /// The tool arrived at a screw: a fresh coarse pose from the scene distribution.
    fn arrive(&mut self, robot: &str, screw: &str) -> Result<()> {
        let image_px = self.perception.vision.card().body.normalisation.image_px as u32;
        let index = self.draw();
        let mut scene = sample_vision_params(self.config.distribution, self.seed, index, image_px);
        if self
            .perception
            .vision
            .card()
            .body
            .normalisation
            .depth
            .is_none()
        {
            scene.depth = None;
        }
        let s = &scene.screw;
        let arrival = [s.x_m, s.y_m, s.tilt_x_rad, s.tilt_y_rad];
        // The prior: the coarse pose's spread (uniform over ± the ranges).
        let lateral = AIM_LATERAL_M / 3f64.sqrt();
        let tilt = AIM_TILT_RAD / 3f64.sqrt();
        let filter = PoseKalman::new(
            &FUSED,
            &[0.0; 4],
            &[lateral, lateral, tilt, tilt],
            &self.miss_sigmas(),
        )?
        .with_gate(self.config.gate_chi2);
        self.arrivals += 1;
        self.engaged.insert(
            (robot.to_string(), screw.to_string()),
            Engagement {
                scene,
                arrival,
                applied: [0.0; 4],
                filter,
                accepted: 0,
                obstacle: None,
                looks_missed: 0,
                number: self.arrivals,
            },
        );
        let key = (robot.to_string(), screw.to_string());
        let p = self.world.bindings().predicates.clone();
        if self.engaged[&key].scene.obstructed() {
            // The scene's own clutter (a cable or a foam pad of the line) over the head blocks
            // the sleeve as an obstacle of the world does, until clean_obs takes it away.
            self.counts.scene_obstructed += 1;
            self.inner.set_fact(self.atom(&p.clear, &[screw]), false);
        }
        let rate = self.config.disturbances.obstacle;
        if let Some([u, v]) = self.disturbed("obstacle", rate) {
            // A cable across the head, over it: it blocks the sleeve.
            let cable = unbolt_sim::Obstacle::Cable {
                center_m: [
                    0.004 * u * (std::f64::consts::TAU * v).cos(),
                    0.004 * u * (std::f64::consts::TAU * v).sin(),
                ],
                angle_rad: std::f64::consts::TAU * v + std::f64::consts::FRAC_PI_2,
                radius_m: 0.004,
                height_m: 0.016,
                color: [0.85, 0.30, 0.04],
                corrugated: true,
            };
            self.counts.disturbed.obstacle += 1;
            if let Some(e) = self.engaged.get_mut(&key) {
                e.obstacle = Some(cable);
            }
            self.inner.set_fact(self.atom(&p.clear, &[screw]), false);
            self.log_disturbance(&key, "obstacle", 0, json!({"obstacle": cable}));
        }
        self.publish(&key);
        Ok(())
    }

    /// Moves the tool to the filter's mean when that target is solved and verified (rule 24;
    /// a refused correction leaves the tool where it is); returns the correction made.
    fn follow(&mut self, key: &Key, t: u64) -> Result<[f64; 4]> {
        let engagement = self.engaged.get(key).expect("following an engagement");
        let mean = engagement.filter.mean();
        let target: [f64; 4] = std::array::from_fn(|i| mean[i]);
        let applied = engagement.applied;
        let planned = {
            let mut shared = self.shared.borrow_mut();
            let pose = shared.reach.target(&key.0, &key.1, target, Stage::Aim);
            match pose {
                Some(pose) => {
                    let planned = shared.reach.plan(&key.0, &pose)?;
                    if planned.verified {
                        shared.reach.execute(&planned)?;
                    }
                    Some(planned)
                }
                None => None,
            }
        };
        let moved = planned.as_ref().is_none_or(|p| p.verified);
        if let Some(p) = &planned {
            self.emit(MOTION, t, p.message(&key.1, Stage::Aim, p.verified));
        }
        if !moved {
            return Ok([0.0; 4]);
        }
        let engagement = self.engaged.get_mut(key).expect("following an engagement");
        engagement.applied = target;
        self.publish(key);
        Ok(std::array::from_fn(|i| target[i] - applied[i]))
    }

    /// Sends the configuration of a primitive that moves the tool: the one rule 24's check
    /// verified before dispatch when there is one, else planned now; refused unless verified.
    fn move_for(&mut self, step: &unbolt_world::AssignedStep) -> std::result::Result<(), String> {
        let (Some(stage), Some(key)) = (
            stage_of(&self.world, &step.step.action),
            key_of(&self.world, step),
        ) else {
            return Ok(());
        };
        let planned = {
            let mut shared = self.shared.borrow_mut();
            if !shared.reach.moves(&key.0) {
                return Ok(());
            }
            let checked = match shared.planned.take() {
                Some((k, s, p)) if k == key && s == stage => Some(p),
                _ => None,
            };
            let planned = match checked {
                Some(p) => Some(p),
                None => shared.plan(&key, stage).map_err(|e| e.to_string())?,
            };
            if let Some(p) = &planned
                && p.verified
            {
                shared.reach.execute(p).map_err(|e| e.to_string())?;
            }
            planned
        };
        let Some(planned) = planned else {
            return Ok(());
        };
        self.emit(MOTION, 0, planned.message(&key.1, stage, planned.verified));
        if planned.verified {
            Ok(())
        } else {
            Err(format!(
                "{}: not sent, its configuration fails verification: {}",
                step.step,
                planned.detail()
            ))
        }
    }

    fn fusion_message(
        robot: &str,
        screw: &str,
        step: &FusionStep<'_>,
        filter: &PoseKalman,
    ) -> Value {
        let sigma: Vec<f64> = FUSED
            .iter()
            .map(|c| filter.sigma(c).unwrap_or(0.0))
            .collect();
        json!({
            "robot": robot,
            "screw": screw,
            "sensor": step.sensor,
            "components": FUSED,
            "measured": step.measured,
            "nis": step.innovation.nis,
            "accepted": step.innovation.accepted,
            "disagreement": step.disagreement,
            "correction": step.correction,
            "sigma": sigma,
        })
    }

    /// `aim_v`: renders the frame at the tool's pose and reads it.
    fn aim_vision(&mut self, robot: &str, screw: &str) -> Result<()> {
        let key = (robot.to_string(), screw.to_string());
        if !self.engaged.contains_key(&key) {
            self.arrive(robot, screw)?;
        }
        let p = self.world.bindings().predicates.clone();
        let disturbances = self.config.disturbances.clone();
        if self.disturbed("dropout", disturbances.dropout).is_some() {
            // No frame: aim_v's effects are not observed.
            self.counts.disturbed.dropout += 1;
            self.log_disturbance(&key, "dropout", 0, json!({"sensor": CAMERA_COLOR.name}));
            self.inner
                .set_fact(self.atom(&p.pattern, &[robot, screw]), false);
            self.inner
                .set_fact(self.atom(&p.aim, &[robot, screw]), false);
            return Ok(());
        }
        let engagement = self.engaged.get(&key).expect("engaged above");
        let offset = engagement.offset();
        let (number, tool) = (engagement.number, engagement.applied);
        let mut scene = engagement.scene.clone();
        if let Some(o) = engagement.obstacle {
            scene.obstacle = o;
        }
        if engagement.looks_missed > 0 {
            scene.sensor.exposure *=
                EXPOSURE_BRACKET[(engagement.looks_missed - 1) % EXPOSURE_BRACKET.len()];
        }
        scene.screw.x_m = offset[0];
        scene.screw.y_m = offset[1];
        scene.screw.tilt_x_rad = offset[2];
        scene.screw.tilt_y_rad = offset[3];
        if let Some([u, _]) = self.disturbed("illumination", disturbances.illumination) {
            let [lo, hi] = disturbances.illumination_range;
            let factor = lo + u * (hi - lo);
            for light in &mut scene.lights {
                light.power *= factor;
            }
            for a in &mut scene.ambient {
                *a *= factor;
            }
            self.counts.disturbed.illumination += 1;
            self.log_disturbance(&key, "illumination", 0, json!({"factor": factor}));
        }
        if let Some([u, v]) = self.disturbed("reflection", disturbances.reflection) {
            // A bright patch within 15° of the camera's mirror direction.
            let (elevation, azimuth) = (
                std::f64::consts::FRAC_PI_2 - 0.26 * u,
                std::f64::consts::TAU * v,
            );
            let patch = unbolt_sim::EnvPatch {
                direction: [
                    elevation.cos() * azimuth.cos(),
                    elevation.cos() * azimuth.sin(),
                    elevation.sin(),
                ],
                radius_rad: 0.2,
                intensity: 8.0,
            };
            scene.env_patches.push(patch);
            self.counts.disturbed.reflection += 1;
            self.log_disturbance(&key, "reflection", 0, json!({"patch": patch}));
        }
        let (rgb, depth, labels) = render_vision(&scene)?;
        let mut reading = self
            .perception
            .see(&rgb.pixels, depth.as_ref().map(|d| d.pixels.as_slice()))?;
        let replaced = match self.config.readings {
            Readings::Networks => None,
            Readings::PaperPrecision => {
                Some(self.paper_reading("vision", offset, PAPER_VISION_SIGMA))
            }
            Readings::Constant => Some([0.0; 4]),
        };
        if let Some([x, y, tx, ty]) = replaced {
            (reading.pose.x, reading.pose.y) = (x, y);
            (reading.pose.tilt_x, reading.pose.tilt_y) = (tx, ty);
            if !reading.symbols.iter().any(|s| s == "pattern") {
                reading.symbols.push("pattern".to_string());
            }
        }
        self.counts.frames += 1;
        let t = 0;
        let frame = format!("{robot}_camera");
        let b64 = base64::engine::general_purpose::STANDARD;
        let color = b64.encode(png(rgb.to_png())?);
        let c = scene.camera;
        self.emit(
            CAMERA_CALIBRATION,
            t,
            json!({
                "timestamp": stamp(SIM_EPOCH_NS), "frame_id": frame,
                "width": c.width, "height": c.height, "distortion_model": "plumb_bob",
                "D": [0.0, 0.0, 0.0, 0.0, 0.0],
                "K": [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
                "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                "P": [c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            }),
        );
        let color_sequence = self.emit(
            CAMERA_COLOR,
            t,
            json!({"timestamp": stamp(SIM_EPOCH_NS), "frame_id": frame, "data": color,
                   "format": "png"}),
        );
        let depth_sequence = match &depth {
            Some(d) => {
                let data = b64.encode(png(d.to_png())?);
                Some(self.emit(
                    CAMERA_DEPTH,
                    t,
                    json!({"timestamp": stamp(SIM_EPOCH_NS), "frame_id": frame,
                           "data": data, "format": "png"}),
                ))
            }
            None => None,
        };
        self.emit(
            TRUTH,
            t,
            json!({"robot": robot, "screw": screw, "of": CAMERA_COLOR.name,
                   "sequence": color_sequence, "labels": labels}),
        );
        let found = reading.symbols.iter().any(|s| s == "pattern");
        let used = found && self.config.fusion != Fusion::Force;
        self.emit(
            VISION,
            t,
            json!({
                "robot": robot, "screw": screw, "engagement": number, "tool_offset": tool,
                "color_sequence": color_sequence, "depth_sequence": depth_sequence,
                "pose": reading.pose, "class_probs": reading.class_probs,
                "rust_probs": reading.rust_probs, "phi": reading.phi,
                "symbols": reading.symbols, "used": used,
                "model": self.perception.vision_model(),
            }),
        );
        let wants_depth = self
            .perception
            .vision
            .card()
            .body
            .normalisation
            .depth
            .is_some();
        self.shared.borrow_mut().audit = Some(Audit {
            readings: 1,
            missing: if wants_depth && depth_sequence.is_none() {
                vec![format!("vision {number}: {}", CAMERA_DEPTH.name)]
            } else {
                Vec::new()
            },
            unresolved: 0,
        });
        let p = self.world.bindings().predicates.clone();
        if !found {
            // No head in view: aim_v's effects are not observed, and the next frame brackets
            // the exposure.
            self.counts.pattern_missed += 1;
            if let Some(e) = self.engaged.get_mut(&key) {
                e.looks_missed += 1;
            }
            self.inner
                .set_fact(self.atom(&p.pattern, &[robot, screw]), false);
            self.inner
                .set_fact(self.atom(&p.aim, &[robot, screw]), false);
            return Ok(());
        }
        if used {
            self.fuse_vision(&key, &reading, t)?;
        }
        if self.engaged[&key].accepted == 0 {
            // No fine pose of this screw is known (the reading was not used, or the filter's
            // gate refused it): target_aim is not observed (rule 15 would refuse the
            // insertion). With force available the head's pattern stands and force explores
            // from here; without it, the camera looks again.
            self.inner
                .set_fact(self.atom(&p.aim, &[robot, screw]), false);
            if self.config.fusion == Fusion::Vision {
                self.inner
                    .set_fact(self.atom(&p.pattern, &[robot, screw]), false);
            } else {
                self.inner
                    .set_fact(self.atom(&p.above, &[robot, screw]), false);
            }
        }
        Ok(())
    }

    /// Fuses a vision reading into `key`'s filter and follows the estimate.
    fn fuse_vision(&mut self, key: &Key, reading: &VisionReading, t: u64) -> Result<()> {
        let (robot, screw) = (key.0.as_str(), key.1.as_str());
        let e = &reading.pose;
        let z = self.vision_reader.measure([e.x, e.y, e.tilt_x, e.tilt_y]);
        let engagement = self.engaged.get_mut(key).expect("engaged above");
        // The frame shows the offset from the tool now: a measurement of the arrival pose
        // once the tool's own motion is added back.
        let measured: [f64; 4] = std::array::from_fn(|i| z[i] + engagement.applied[i]);
        let innovation = engagement.filter.update(&self.vision_sensor, &measured)?;
        if innovation.accepted {
            engagement.accepted += 1;
        }
        let correction = self.follow(key, t)?;
        let step = FusionStep {
            sensor: "vision",
            measured,
            innovation: &innovation,
            disagreement: false,
            correction,
        };
        let message = Self::fusion_message(robot, screw, &step, &self.engaged[key].filter);
        self.emit(FUSION, t, message);
        Ok(())
    }

    /// `aim_f`: the force exploration from the tool's current offset, read by the network.
    fn aim_force(&mut self, robot: &str, screw: &str) -> Result<()> {
        let key = (robot.to_string(), screw.to_string());
        if !self.engaged.contains_key(&key) {
            self.arrive(robot, screw)?;
        }
        let rate = self.config.disturbances.dropout;
        if self.disturbed("dropout", rate).is_some() {
            // No trace: aim_f's effects are not observed (the state before it is).
            self.counts.disturbed.dropout += 1;
            self.log_disturbance(&key, "dropout", 0, json!({"sensor": WRENCH.name}));
            let p = self.world.bindings().predicates.clone();
            self.inner
                .set_fact(self.atom(&p.pattern, &[robot, screw]), true);
            self.inner
                .set_fact(self.atom(&p.above, &[robot, screw]), false);
            self.inner
                .set_fact(self.atom(&p.aim, &[robot, screw]), false);
            return Ok(());
        }
        let steps = self.perception.force.card().body.normalisation.raw_steps;
        let index = self.draw();
        let mut params = sample_force_params(self.config.distribution, self.seed, index, steps);
        let offset = self.engaged[&key].offset();
        let (number, tool) = (self.engaged[&key].number, self.engaged[&key].applied);
        // The exploration covers ±3 mm and ±3°: an offset beyond that is explored at its edge.
        let clip = |v: f64, r: f64| v.clamp(-r, r);
        params.misalignment.dx_m = clip(offset[0], FORCE_LATERAL_M);
        params.misalignment.dy_m = clip(offset[1], FORCE_LATERAL_M);
        params.misalignment.tilt_x_rad = clip(offset[2], FORCE_TILT_RAD);
        params.misalignment.tilt_y_rad = clip(offset[3], FORCE_TILT_RAD);
        let (wrench, labels) = simulate_force(&params)?;
        let mut reading = self.perception.feel(&wrench)?;
        let m = &params.misalignment;
        let truth = [m.dx_m, m.dy_m, m.tilt_x_rad, m.tilt_y_rad];
        let replaced = match self.config.readings {
            Readings::Networks => None,
            Readings::PaperPrecision => Some(self.paper_reading("force", truth, PAPER_FORCE_SIGMA)),
            Readings::Constant => Some([0.0; 4]),
        };
        if let Some([x, y, tx, ty]) = replaced {
            let r = &mut reading.misalignment;
            (r.x, r.y, r.tilt_x, r.tilt_y) = (x, y, tx, ty);
        }
        self.counts.explorations += 1;
        let frame = format!("{robot}_ft_sensor");
        let dt_ns = (params.dt_s * 1e9).round() as u64;
        let mut first = 0;
        for (k, w) in wrench.iter().enumerate() {
            let at = k as u64 * dt_ns;
            let t = SIM_EPOCH_NS + at;
            let seq = self.emit(WRENCH, at, WrenchStamped::new(t, &frame, w));
            if k == 0 {
                first = seq;
            }
        }
        let end = wrench.len() as u64 * dt_ns;
        self.emit(
            TRUTH,
            end,
            json!({"robot": robot, "screw": screw, "of": WRENCH.name, "sequence": first,
                   "labels": labels,
                   "clipped": params.misalignment.dx_m != offset[0]
                       || params.misalignment.dy_m != offset[1]
                       || params.misalignment.tilt_x_rad != offset[2]
                       || params.misalignment.tilt_y_rad != offset[3]}),
        );
        self.emit(
            FORCE,
            end,
            json!({
                "robot": robot, "screw": screw, "engagement": number, "tool_offset": tool,
                "first_wrench_sequence": first,
                "samples": wrench.len(), "dt_s": params.dt_s,
                "misalignment": reading.misalignment, "phi": reading.phi,
                "symbols": reading.symbols, "model": self.perception.force_model(),
            }),
        );
        let m = &reading.misalignment;
        let z = self.force_reader.measure([m.x, m.y, m.tilt_x, m.tilt_y]);
        let engagement = self.engaged.get_mut(&key).expect("engaged above");
        let measured: [f64; 4] = std::array::from_fn(|i| z[i] + engagement.applied[i]);
        let miss = self.miss_sigmas();
        let engagement = self.engaged.get_mut(&key).expect("engaged above");
        let innovation = engagement.filter.update(&self.force_sensor, &measured)?;
        let disagreement = !innovation.accepted;
        // A force reading is kept either way: fused, or the estimate restarted from it.
        engagement.accepted += 1;
        if disagreement {
            // Vision and force disagree: the contact is the direct measurement, so the
            // estimate restarts from the force reading alone.
            self.counts.disagreements += 1;
            let sigmas: Vec<f64> = (0..4)
                .map(|i| {
                    self.force_sensor
                        .covariance_matrix()
                        .map(|m| m[(i, i)].max(0.0).sqrt())
                        .unwrap_or(0.0)
                })
                .collect();
            engagement.filter = PoseKalman::new(&FUSED, &measured, &sigmas, &miss)?
                .with_gate(self.config.gate_chi2);
        }
        let correction = self.follow(&key, end)?;
        let step = FusionStep {
            sensor: "force",
            measured,
            innovation: &innovation,
            disagreement,
            correction,
        };
        let message = Self::fusion_message(robot, screw, &step, &self.engaged[&key].filter);
        self.emit(FUSION, end, message);
        self.shared.borrow_mut().audit = Some(Audit {
            readings: 1,
            missing: if first == 0 || wrench.is_empty() {
                vec![format!("force {number}: {}", WRENCH.name)]
            } else {
                Vec::new()
            },
            unresolved: 0,
        });
        Ok(())
    }

    /// After the scripted `insert`: keeps its `clamped` only when the sleeve captured the head.
    fn insertion(&mut self, robot: &str, screw: &str) -> Result<()> {
        let key = (robot.to_string(), screw.to_string());
        if !self.engaged.contains_key(&key) {
            self.arrive(robot, screw)?;
        }
        let p = self.world.bindings().predicates.clone();
        let clamped = self.atom(&p.clamped, &[robot, screw]);
        if !self.inner.truth().contains(&clamped) {
            // The scripted world refused it (a head the sleeve does not fit, rust).
            return Ok(());
        }
        let mut o = self.engaged[&key].offset();
        let (number, tool) = (self.engaged[&key].number, self.engaged[&key].applied);
        let slip = self.config.disturbances.slip;
        if let Some([u, v]) = self.disturbed("slip", slip) {
            let distance = u * self.config.disturbances.slip_m;
            let angle = std::f64::consts::TAU * v;
            o[0] += distance * angle.cos();
            o[1] += distance * angle.sin();
            self.counts.disturbed.slip += 1;
            self.log_disturbance(
                &key,
                "slip",
                0,
                json!({"distance_m": distance, "direction_rad": angle}),
            );
        }
        let seated_z = self.engaged[&key].scene.screw.z_m;
        let lateral = o[0].hypot(o[1]);
        let tilt = o[2].hypot(o[3]);
        let captured =
            lateral <= self.config.capture_lateral_m && tilt <= self.config.capture_tilt_rad;
        self.counts.insertions += 1;
        self.emit(
            INSERTION,
            0,
            json!({"robot": robot, "screw": screw, "engagement": number, "tool_offset": tool,
                   "lateral_m": lateral, "tilt_rad": tilt, "captured": captured,
                   // A seated sleeve has centred itself on the head: its compliance deflection
                   // and the height at which it stopped are the verified screw pose.
                   "seated": captured.then(|| json!({"offset": o, "z_m": seated_z}))}),
        );
        if !captured {
            self.counts.missed_insertions += 1;
            // The belief the tool followed was off by more than the capture: its covariance
            // grows by the capture's tolerance (the filter's process step), so the readings
            // that follow move the tool again instead of being outweighed by it.
            if let Some(e) = self.engaged.get_mut(&key) {
                e.filter.predict();
            }
            self.inner.set_fact(clamped, false);
            self.inner
                .set_fact(self.atom(&p.aim, &[robot, screw]), false);
            if self.config.fusion == Fusion::Vision {
                // Without force exploration the camera must look again: the head's pattern
                // is not observed either, so the replan is aim_v rather than an aim_f this
                // cell cannot run.
                self.inner
                    .set_fact(self.atom(&p.pattern, &[robot, screw]), false);
            }
        }
        Ok(())
    }

    fn primitive(&mut self, step: &Step) -> Result<()> {
        let a = self.world.bindings().actions.clone();
        let (Some(robot), Some(screw)) = (self.world.robot_of(step), self.world.screw_of(step))
        else {
            return Ok(());
        };
        let (robot, screw) = (robot.to_string(), screw.to_string());
        if step.action == a.approach || step.action == a.aim_shared {
            self.arrive(&robot, &screw)
        } else if step.action == a.aim_vision {
            self.aim_vision(&robot, &screw)
        } else if step.action == a.aim_force {
            self.aim_force(&robot, &screw)
        } else if step.action == a.insert {
            self.insertion(&robot, &screw)
        } else {
            if step.action == a.clean
                && let Some(e) = self.engaged.get_mut(&(robot.clone(), screw.clone()))
            {
                e.obstacle = None;
                e.scene.obstacle = unbolt_sim::Obstacle::None;
            }
            if step.action == a.retreat {
                let key = (robot, screw);
                self.engaged.remove(&key);
                self.publish(&key);
            }
            Ok(())
        }
    }
}

fn boxed(e: Error) -> Box<dyn std::error::Error + Send + Sync> {
    Box::new(e)
}

impl PerceivedCell<'_> {
    /// The scripted world's observation with the robots' positions made live: each tool
    /// where its last executed configuration put it and each screw where the cell laid it
    /// out, both in the pack frame the robots share, so that the monitor's eq. 14 checks
    /// (rule 18) measure the configurations that were sent.
    fn live(&self, mut observation: Observation) -> Observation {
        let shared = self.shared.borrow();
        for robot in &mut observation.robots {
            if let Some(p) = shared.reach.tool_in_pack(&robot.robot) {
                robot.ee_in_world = p;
            }
        }
        for (screw, at) in &mut observation.targets {
            if let Some(p) = shared.reach.screw_in_pack(screw) {
                *at = p;
            }
        }
        observation
    }

    /// A coordination segment's retreat, executed: the robot's tool is moved clear of the
    /// screw the next robot works on (solved and verified like every target, logged on
    /// `/cell/motion`); the scripted world has moved it aside symbolically already.
    fn retreat(&mut self, robot: &str, away_from: &str, clearance_m: f64) -> Result<()> {
        let planned = {
            let mut shared = self.shared.borrow_mut();
            match shared.reach.screw_in_pack(away_from) {
                Some(at) if shared.reach.moves(robot) => {
                    shared.reach.retreat(robot, at, clearance_m)?
                }
                _ => None,
            }
        };
        if let Some(p) = planned {
            self.emit(MOTION, 0, p.message(away_from, Stage::Aim, p.verified));
        }
        Ok(())
    }
}

impl StateSource for PerceivedCell<'_> {
    fn observe(
        &mut self,
    ) -> std::result::Result<Observation, Box<dyn std::error::Error + Send + Sync>> {
        let observation = self.inner.observe()?;
        Ok(self.live(observation))
    }

    fn execute(
        &mut self,
        command: &Command,
    ) -> std::result::Result<Observation, Box<dyn std::error::Error + Send + Sync>> {
        if let Command::Primitive { step, .. } = command {
            let a = &self.world.bindings().actions;
            if step.step.action == a.aim_force && self.config.fusion == Fusion::Vision {
                return Err(
                    format!("{}: force exploration is off (vision-only cell)", step.step).into(),
                );
            }
        }
        // Nothing unverified reaches a robot (rule 24): a primitive that moves the tool is
        // refused before the world sees it unless its configuration passed the verification.
        if let Command::Primitive { step, .. } = command {
            self.move_for(step)?;
        }
        // The scripted world decides what the symbolic preconditions allow; the physics
        // then corrects what the primitive really did.
        if let Err(refused) = self.inner.execute(command) {
            // A look the world refuses (an obstacle over the head it did not know of) still
            // took its frame: the camera saw what stopped it.
            if let Command::Primitive { step, .. } = command
                && step.step.action == self.world.bindings().actions.aim_vision
                && let Some(screw) = step.step.args.get(1)
            {
                let clear = self.atom(&self.world.bindings().predicates.clear, &[screw]);
                if !self.inner.holds(&clear) {
                    self.primitive(&step.step).map_err(boxed)?;
                }
            }
            return Err(refused);
        }
        match command {
            Command::Primitive { step, .. } => self.primitive(&step.step).map_err(boxed)?,
            Command::Coordinate {
                action:
                    unbolt_world::CoordinationAction::Retreat {
                        robot,
                        away_from: Some(screw),
                        clearance_m,
                    },
                ..
            } => self.retreat(robot, screw, *clearance_m).map_err(boxed)?,
            _ => {}
        }
        let observation = self.inner.observe()?;
        Ok(self.live(observation))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use unbolt_cards::ResidualCovariance;

    fn heads(measurement: Option<PoseMeasurement>) -> PredicateHeads {
        let components: Vec<String> = ["x", "y", "z", "tilt_x", "tilt_y", "yaw"]
            .map(String::from)
            .to_vec();
        let identity = |s: f64| -> Vec<Vec<f64>> {
            (0..6)
                .map(|i| (0..6).map(|j| if i == j { s } else { 0.0 }).collect())
                .collect()
        };
        PredicateHeads {
            thresholds: BTreeMap::new(),
            calibration: BTreeMap::new(),
            residual_covariance: ResidualCovariance {
                components: components.clone(),
                matrix: identity(1e-6),
                samples: 10,
            },
            pose_measurement: measurement.map(|mut m| {
                m.components = components;
                m.noise = identity(1e-6);
                m
            }),
        }
    }

    fn measurement(gain: Vec<f64>) -> PoseMeasurement {
        PoseMeasurement {
            components: Vec::new(),
            offset: vec![0.0; gain.len()],
            gain,
            noise: Vec::new(),
            samples: 10,
        }
    }

    #[test]
    fn a_card_measurement_model_is_inverted_and_a_damaged_one_refused() {
        let (_, identity) = sensor("force", &heads(None)).unwrap();
        assert_eq!(identity, Reader::IDENTITY);
        let (s, reader) = sensor(
            "force",
            &heads(Some(measurement(vec![1.0, 1.0, 1.0, 0.5, 0.5, 1.0]))),
        )
        .unwrap();
        // A tilt read at gain 0.5 counts twice, with four times the noise.
        assert_eq!(reader.measure([0.0, 0.0, 0.01, 0.0])[2], 0.02);
        assert!((s.covariance[2][2] - 4e-6).abs() < 1e-12);
        let err = sensor("force", &heads(Some(measurement(vec![1.0; 3])))).unwrap_err();
        assert!(
            err.to_string().contains("force card pose measurement"),
            "{err}"
        );
    }
}
