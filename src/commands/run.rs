//! `unbolt run`: disassembly episodes in a simulated cell, each logged to MCAP.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use unbolt_runtime::episode::{ContingencyRun, run_contingency};

use crate::progress::bar;

/// The scenarios `unbolt run` knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Scenario {
    /// Random packs with rust, obstacles and mismatched heads hidden from the planner and
    /// revealed during execution, seeded primitive failures and runtime errors, two robots;
    /// the world model's scripted world supplies the predicates.
    Contingency,
}

/// Arguments of `unbolt run`.
///
/// Writes, in --out, one MCAP file per episode (episode-NNNN.mcap: frame transforms as
/// foxglove.FrameTransforms, the observed symbols, the monitor's commands and decisions, the
/// rule checks and the outcome, in simulated time), its outcome as episode-NNNN.json, and
/// summary.json. The same settings and seed give the same messages.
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
    /// Output directory.
    #[arg(long, default_value = "runs/contingency")]
    out: PathBuf,
}

/// `unbolt run`.
pub fn run(args: &RunArgs) -> Result<ExitCode> {
    let Scenario::Contingency = args.scenario;
    let mut settings = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            toml::from_str::<ContingencyRun>(&text).map_err(|e| {
                anyhow::anyhow!(
                    "{}: not valid run settings: {}",
                    path.display(),
                    unbolt_store::describe_at(&text, e.span(), e.message())
                )
            })?
        }
        None => ContingencyRun::default(),
    };
    if let Some(n) = args.episodes {
        settings.episodes = n;
    }
    if let Some(s) = args.seed {
        settings.seed = s;
    }
    if let Some(p) = &args.proposer {
        settings.proposer = p.clone();
    }
    let progress = bar(settings.episodes as u64, "episodes");
    let summary = run_contingency(&settings, &args.out, &mut |done, _| {
        progress.set_position(done as u64)
    })
    .with_context(|| format!("running episodes into {}", args.out.display()))?;
    progress.finish_and_clear();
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
        args.out.display(),
        summary.wall_s
    );
    Ok(ExitCode::SUCCESS)
}
