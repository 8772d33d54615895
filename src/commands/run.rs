//! `unbolt run`: disassembly episodes in a simulated cell, each logged to MCAP.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use unbolt_runtime::episode::{
    ContingencyRun, Family, LineRun, RunSummary, run_contingency, run_line,
};

use crate::progress::bar;

/// The scenarios `unbolt run` knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Scenario {
    /// Random packs with rust, obstacles and mismatched heads hidden from the planner and
    /// revealed during execution, seeded primitive failures and runtime errors, two robots;
    /// the world model's scripted world supplies the predicates.
    Contingency,
    /// The perceiving cell: the current vision and force models of --models read rendered
    /// RGB-D frames and simulated force explorations, a Kalman filter fuses them, the tool
    /// follows the estimate and an insertion captures the head only within the sleeve's
    /// tolerance (the §5.3 single-screw protocol by default, line-distribution scenes).
    Line,
    /// §5.4, single robot: large-scale autonomous disassembly (12–24 screws per pack, no hidden
    /// troubles; the MAU alone), in the perceiving cell with the disturbances on.
    LargeScale,
    /// §5.4, single robot: scheduling constraints (6–12 screws, a quarter in familiar scenes,
    /// the world's effect failures and controller errors on).
    Scheduling,
    /// §5.4, single robot: obstacle interference (6–12 screws, 30 % behind a hidden obstacle).
    Obstacles,
    /// §5.4, single robot: several screw types needing sleeve changes (6–12 screws, 40 % with
    /// a head the mounted sleeve does not fit).
    MixedScrews,
    /// §5.4, multi-robot: rusted or worn screws (4–8 screws, 40 % rusted: the SAU cuts, the
    /// MAU removes).
    Rusted,
}

impl Scenario {
    fn family(self) -> Option<Family> {
        match self {
            Scenario::Contingency | Scenario::Line => None,
            Scenario::LargeScale => Some(Family::LargeScale),
            Scenario::Scheduling => Some(Family::Scheduling),
            Scenario::Obstacles => Some(Family::Obstacles),
            Scenario::MixedScrews => Some(Family::MixedScrews),
            Scenario::Rusted => Some(Family::Rusted),
        }
    }
}

/// Arguments of `unbolt run`.
///
/// Writes, in --out, one MCAP file per episode (episode-NNNN.mcap: frame transforms as
/// foxglove.FrameTransforms, the observed symbols, the monitor's commands and decisions, the
/// rule checks and the outcome, in simulated time; for `line` also the camera frames as
/// foxglove.CompressedImage with foxglove.CameraCalibration, the wrench samples, every network
/// reading, fusion step and insertion, and the simulator's truth on /sim/truth), its outcome
/// as episode-NNNN.json, and summary.json. The same settings, models and seed give the same
/// messages; a killed run is completed by running it again.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The scenario.
    #[arg(long, value_enum, default_value = "contingency")]
    scenario: Scenario,
    /// Settings as TOML (the fields of the scenario's settings; unknown keys are refused);
    /// for a §5.4 family, the keys it sets override the family's preset. --episodes, --seed,
    /// --proposer and --models override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Episodes to run.
    #[arg(long)]
    episodes: Option<usize>,
    /// Seed of every pack and every draw.
    #[arg(long)]
    seed: Option<u64>,
    /// Proposer: gbfs, astar, greedy or examples.
    #[arg(long)]
    proposer: Option<String>,
    /// Model store with the vision and force families (`line` and the §5.4 families; default
    /// `models`).
    #[arg(long)]
    models: Option<PathBuf>,
    /// Output directory (default runs/<scenario>).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// The models a perceiving cell runs (the deployment report's and the runtime benchmark's).
#[derive(Debug, Args)]
pub struct CellModels {
    /// Model store with the current `vision` and `force` models (and the KINN models named by
    /// --sau-kinn / --mau-kinn).
    #[arg(long, default_value = "models")]
    pub models: PathBuf,
    /// The SAU's KINN model in --models (`family` or `family/version`); default: the exact
    /// solver.
    #[arg(long)]
    pub sau_kinn: Option<String>,
    /// The MAU's KINN model (`kinn-mau-dc` or `kinn-mau-wbc`, or `family/version`); default:
    /// the exact solver.
    #[arg(long)]
    pub mau_kinn: Option<String>,
    /// The perception models in --models.
    #[command(flatten)]
    pub perception: PerceptionModels,
}

/// The vision and force models a perceiving cell reads with, in its model store.
#[derive(Debug, Args)]
pub struct PerceptionModels {
    /// The vision model in --models: a family (its current version) or `family/version`.
    #[arg(long, default_value = "vision")]
    pub vision: String,
    /// The force model in --models: a family (its current version) or `family/version`.
    #[arg(long, default_value = "force")]
    pub force: String,
}

impl PerceptionModels {
    /// Names them in `settings`.
    pub fn apply(&self, settings: &mut LineRun) {
        settings.vision_family = self.vision.clone();
        settings.force_family = self.force.clone();
    }

    /// ` --vision V --force F` for those that are not their family's current version (empty
    /// when both are).
    pub fn flags(&self) -> String {
        let mut f = String::new();
        for (flag, v, family) in [
            ("--vision", &self.vision, "vision"),
            ("--force", &self.force, "force"),
        ] {
            if v != family {
                f.push_str(&format!(" {flag} {v}"));
            }
        }
        f
    }
}

impl CellModels {
    /// `line` settings with these models, `episodes` episodes and `seed`.
    pub fn line_run(&self, episodes: usize, seed: u64) -> LineRun {
        let mut s = LineRun {
            episodes,
            seed,
            models: self.models.clone(),
            ..LineRun::default()
        };
        self.perception.apply(&mut s);
        s.reach.sau_kinn = self.sau_kinn.clone();
        s.reach.mau_kinn = self.mau_kinn.clone();
        s
    }

    /// The flags that name them, as a command line shows them.
    pub fn flags(&self) -> String {
        let mut f = format!("--models {}", self.models.display());
        for (flag, v) in [
            ("--sau-kinn", &self.sau_kinn),
            ("--mau-kinn", &self.mau_kinn),
        ] {
            if let Some(v) = v {
                f.push_str(&format!(" {flag} {v}"));
            }
        }
        f.push_str(&self.perception.flags());
        f
    }
}

/// Runs `settings` into `out` behind a progress bar labelled `label`.
pub fn run_line_with_bar(settings: &LineRun, out: &Path, label: &str) -> Result<RunSummary> {
    let progress = bar(settings.episodes as u64, label);
    let summary = run_line(settings, out, &mut |done, _| {
        progress.set_position(done as u64)
    })
    .with_context(|| format!("running {label} episodes into {}", out.display()))?;
    progress.finish_and_clear();
    Ok(summary)
}

/// Reads a scenario's settings file, refusing unknown keys.
fn settings<T: serde::de::DeserializeOwned + Default>(config: Option<&PathBuf>) -> Result<T> {
    match config {
        Some(path) => Ok(parse::<T>(path)?.1),
        None => Ok(T::default()),
    }
}

/// The file's text and its settings (every key it leaves out at its default).
fn parse<T: serde::de::DeserializeOwned>(path: &PathBuf) -> Result<(String, T)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let value = toml::from_str::<T>(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}: not valid run settings: {}",
            path.display(),
            unbolt_store::describe_at(&text, e.span(), e.message())
        )
    })?;
    Ok((text, value))
}

/// `base` with the keys of the settings file laid over it (the file is checked on its own
/// first, so that a typo or a wrong type is named with its line).
fn layered<T>(base: T, config: Option<&PathBuf>) -> Result<T>
where
    T: serde::Serialize + serde::de::DeserializeOwned,
{
    let Some(path) = config else {
        return Ok(base);
    };
    let (text, _checked) = parse::<T>(path)?;
    let over: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: not a TOML table", path.display()))?;
    let mut merged = toml::Table::try_from(&base).context("the preset as TOML")?;
    merge(&mut merged, over);
    merged
        .try_into()
        .map_err(|e| anyhow::anyhow!("{}: not valid run settings: {e}", path.display()))
}

/// Lays `over` onto `base`, table by table.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (key, value) in over {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// `unbolt run`.
pub fn run(args: &RunArgs) -> Result<ExitCode> {
    let name = match (args.scenario, args.scenario.family()) {
        (_, Some(family)) => family.name(),
        (Scenario::Contingency, None) => "contingency",
        _ => "line",
    };
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(name));
    let summary = match args.scenario {
        Scenario::Contingency => {
            let mut s: ContingencyRun = settings(args.config.as_ref())?;
            if let Some(n) = args.episodes {
                s.episodes = n;
            }
            if let Some(seed) = args.seed {
                s.seed = seed;
            }
            if let Some(p) = &args.proposer {
                s.proposer = p.clone();
            }
            let progress = bar(s.episodes as u64, "episodes");
            let summary =
                run_contingency(&s, &out, &mut |done, _| progress.set_position(done as u64));
            progress.finish_and_clear();
            summary.with_context(|| format!("running episodes into {}", out.display()))?
        }
        scenario => {
            let mut s: LineRun = match scenario.family() {
                Some(family) => {
                    layered(family.settings(&LineRun::default()), args.config.as_ref())?
                }
                None => settings(args.config.as_ref())?,
            };
            if let Some(n) = args.episodes {
                s.episodes = n;
            }
            if let Some(seed) = args.seed {
                s.seed = seed;
            }
            if let Some(p) = &args.proposer {
                s.proposer = p.clone();
            }
            if let Some(m) = &args.models {
                s.models = m.clone();
            }
            run_line_with_bar(&s, &out, "episodes")?
        }
    };
    print_summary(&summary, &out);
    Ok(ExitCode::SUCCESS)
}

fn print_summary(summary: &RunSummary, out: &std::path::Path) {
    println!(
        "{} episodes: goal reached in {:.1} %, {:.2} replans and {:.1} primitives per episode, \
         RRCR {}, {:.1} MB of logs in {}, {:.1} s",
        summary.episodes.len(),
        summary.success_pct,
        summary.mean_replans,
        summary.mean_primitives,
        summary
            .rrcr
            .map_or("—".to_string(), |r| format!("{:.1} %", r * 100.0)),
        summary.log_bytes as f64 / 1e6,
        out.display(),
        summary.wall_s
    );
    let counts: Vec<_> = summary
        .episodes
        .iter()
        .filter_map(|e| e.perception)
        .collect();
    if !counts.is_empty() {
        let sum = |f: fn(&unbolt_runtime::episode::PerceptionCounts) -> u64| -> u64 {
            counts.iter().map(f).sum()
        };
        println!(
            "perception: {} frames ({} without the head found), {} force explorations ({} \
             disagreeing with vision), {} insertions of which {} missed",
            sum(|c| c.frames),
            sum(|c| c.pattern_missed),
            sum(|c| c.explorations),
            sum(|c| c.disagreements),
            sum(|c| c.insertions),
            sum(|c| c.missed_insertions),
        );
        let d = |f: fn(&unbolt_runtime::episode::DisturbanceCounts) -> u64| -> u64 {
            counts.iter().map(|c| f(&c.disturbed)).sum()
        };
        let total = d(|c| c.illumination)
            + d(|c| c.reflection)
            + d(|c| c.obstacle)
            + d(|c| c.slip)
            + d(|c| c.dropout);
        if total > 0 {
            println!(
                "disturbances: {} illumination changes, {} reflections, {} obstacles appeared, \
                 {} slips, {} sensor dropouts",
                d(|c| c.illumination),
                d(|c| c.reflection),
                d(|c| c.obstacle),
                d(|c| c.slip),
                d(|c| c.dropout),
            );
        }
    }
    let reach: Vec<_> = summary.episodes.iter().filter_map(|e| e.reach).collect();
    if !reach.is_empty() {
        let sum = |f: fn(&unbolt_runtime::episode::ReachCounts) -> u64| -> u64 {
            reach.iter().map(f).sum()
        };
        println!(
            "kinematics: {} configurations sent, {} executed unverified (must be 0); {} targets \
             verified, {} refused ({} retreat points turned down besides); KINN answered {} ({} \
             repaired by the card's fallback, {} handed to the exact solver); {} base paths \
             around the pack",
            sum(|c| c.executed),
            sum(|c| c.executed_unverified),
            sum(|c| c.verified),
            sum(|c| c.refused),
            sum(|c| c.retreat_points_refused),
            sum(|c| c.kinn_answers),
            sum(|c| c.kinn_repaired),
            sum(|c| c.kinn_failed),
            sum(|c| c.detours),
        );
    }
}
