//! `unbolt run`: disassembly episodes in a simulated cell, each logged to MCAP.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use unbolt_runtime::episode::{ContingencyRun, LineRun, RunSummary, run_contingency, run_line};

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
    /// --episodes, --seed and --proposer override it.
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
    /// Model store with the vision and force families (`line`; default `models`).
    #[arg(long)]
    models: Option<PathBuf>,
    /// Output directory (default runs/<scenario>).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Reads a scenario's settings file, refusing unknown keys.
fn settings<T: serde::de::DeserializeOwned + Default>(config: Option<&PathBuf>) -> Result<T> {
    match config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            toml::from_str::<T>(&text).map_err(|e| {
                anyhow::anyhow!(
                    "{}: not valid run settings: {}",
                    path.display(),
                    unbolt_store::describe_at(&text, e.span(), e.message())
                )
            })
        }
        None => Ok(T::default()),
    }
}

/// `unbolt run`.
pub fn run(args: &RunArgs) -> Result<ExitCode> {
    let name = match args.scenario {
        Scenario::Contingency => "contingency",
        Scenario::Line => "line",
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
            summary
        }
        Scenario::Line => {
            let mut s: LineRun = settings(args.config.as_ref())?;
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
            let progress = bar(s.episodes as u64, "episodes");
            let summary = run_line(&s, &out, &mut |done, _| progress.set_position(done as u64));
            progress.finish_and_clear();
            summary
        }
    }
    .with_context(|| format!("running episodes into {}", out.display()))?;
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
    }
}
