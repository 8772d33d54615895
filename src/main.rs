//! `unbolt`: train, evaluate and run the learned parts of a neuro-symbolic battery-disassembly
//! system. Every subcommand is a thin layer over the library crates.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod commands;
mod demo;
mod nightly;
mod progress;
mod throughput;

/// Learning and data pipeline for neuro-symbolic EV battery-pack disassembly robots (MAU: MiR100 +
/// UR10e, 9 DoF; SAU: UR10e, 6 DoF).
///
/// Conventions everywhere: metres and radians, poses as x,y,z,roll,pitch,yaw with
/// R = Rz(yaw)·Ry(pitch)·Rx(roll) (ROS/URDF).
#[derive(Debug, Parser)]
#[command(name = "unbolt", version, propagate_version = true)]
struct Cli {
    /// Log filter (tracing syntax, e.g. `info`, `unbolt_kinn=debug`); RUST_LOG overrides it.
    /// The Delta kernel logs every snapshot and scan at `info`: it is kept to warnings.
    #[arg(
        long,
        global = true,
        default_value = "info,delta_kernel=warn,delta_kernel_default_engine=warn"
    )]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Forward kinematics: tool pose of a configuration, as JSON.
    Fk(commands::fk::FkArgs),
    /// Inverse kinematics of one pose (JSON) or a CSV of poses (CSV, in parallel).
    Ik(commands::ik::IkArgs),
    /// Run every stage of the loop on small defaults and write reports/demo.{md,json}.
    Demo(demo::DemoArgs),
    /// Generate a synthetic camera and/or force dataset (Parquet + manifest) under data/<name>.
    Gen(commands::r#gen::GenArgs),
    /// Plan: generate a pack problem (--pack ... --write-problem), or plan a problem and print
    /// the plan in IPC format (statistics as JSON on stderr or in --stats).
    Plan(commands::plan::PlanArgs),
    /// Check a plan against a domain and problem: exit 0 when valid, 1 with the reasons, 2 when
    /// a file cannot be read or parsed.
    Check(commands::check::CheckArgs),
    /// Train a network from an experiment config.
    #[command(subcommand)]
    Train(commands::train::TrainCommand),
    /// Produce an evaluation report (the paper's tables, ours beside them).
    #[command(subcommand)]
    Eval(commands::eval::EvalCommand),
    /// Run a benchmark and write its JSON + Markdown report.
    #[command(subcommand)]
    Bench(commands::bench::BenchCommand),
    /// Run a published vision or force model over a dataset: one row per sample (CSV or
    /// Parquet) with every predicted quantity and every predicate's φ.
    #[command(subcommand)]
    Predict(commands::predict::PredictCommand),
    /// Use a trained KINN model (pose → configuration).
    #[command(subcommand)]
    Kinn(commands::kinn::KinnCommand),
    /// Build reports/index.{md,json} and reports/plots/*.png: every paper artefact with data,
    /// the paper's numbers beside ours, from the JSON the eval and bench commands wrote.
    Report(commands::report::ReportArgs),
    /// Run disassembly episodes in a simulated cell through the world model's monitor, each
    /// logged to MCAP (readable by Foxglove and the `mcap` packages).
    Run(commands::run::RunArgs),
    /// Relabel logged episodes by backward correction into a training pool (Parquet in the
    /// dataset format, with per-row provenance); episodes already in the pool add nothing.
    Relabel(commands::relabel::RelabelArgs),
    /// Retrain a vision or force model on a relabelled pool (with a replay share of its
    /// original data) and promote the candidate only if it beats the current model on a
    /// held-out line set.
    #[command(subcommand)]
    Retrain(commands::retrain::RetrainCommand),
    /// The model store: list a family's versions, show its promotion log, roll back.
    #[command(subcommand)]
    Models(commands::models::ModelsCommand),
    /// The gated continual-learning job: line episodes with the current models → relabel →
    /// retrain each network whose pool grew → promotion gate; one resumable directory per
    /// night. Exit 0 done, 1 a step failed, 2 a bad config.
    Nightly(commands::nightly::NightlyArgs),
}

/// The code this binary was built from, for every artefact it writes.
fn producer() -> unbolt_store::Producer {
    let commit = env!("UNBOLT_GIT_COMMIT");
    unbolt_store::Producer {
        package: env!("CARGO_PKG_NAME").to_string(),
        version: env!("CARGO_PKG_VERSION").to_string(),
        commit: (!commit.is_empty()).then(|| commit.to_string()),
        dirty: env!("UNBOLT_GIT_DIRTY") == "true",
    }
}

/// Pins `RAYON_NUM_THREADS` (when unset) to the thread count candle picks, so that candle
/// does not re-read `/proc` on every CPU matrix product (`unbolt_runtime::inference_threads`);
/// rayon's pool and candle's kernels then share that count.
#[allow(unsafe_code)]
fn pin_inference_threads() {
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        let threads = unbolt_runtime::inference_threads();
        // SAFETY: the first thing main does, before any other thread exists, so nothing reads
        // the environment concurrently.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", threads.to_string()) };
    }
}

fn main() -> ExitCode {
    pin_inference_threads();
    unbolt_store::Producer::register(producer());
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&cli.log));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
    let result = match cli.command {
        Command::Fk(args) => commands::fk::run(&args),
        Command::Ik(args) => commands::ik::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Plan(args) => commands::plan::run(&args),
        Command::Check(args) => commands::check::run(&args),
        Command::Gen(args) => commands::r#gen::run(&args),
        Command::Train(cmd) => commands::train::run(&cmd),
        Command::Eval(cmd) => commands::eval::run(&cmd),
        Command::Bench(cmd) => commands::bench::run(&cmd),
        Command::Predict(cmd) => commands::predict::run(&cmd),
        Command::Kinn(cmd) => commands::kinn::run(&cmd),
        Command::Report(args) => commands::report::run(&args),
        Command::Run(args) => commands::run::run(&args),
        Command::Relabel(args) => commands::relabel::run(&args),
        Command::Retrain(cmd) => commands::retrain::run(&cmd),
        Command::Models(cmd) => commands::models::run(&cmd),
        Command::Nightly(args) => commands::nightly::run(&args),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {}", one_line(&err));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes on one line, `outer: inner: …`, each cause once: a library error
/// that already quotes its source (`{path}: {source}`) is not followed by that source again,
/// and line breaks inside a message become `; `.
pub(crate) fn one_line(err: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    use super::one_line;

    #[derive(Debug, thiserror::Error)]
    #[error("data/x.json: {source}")]
    struct Quoting {
        source: std::io::Error,
    }

    #[test]
    fn each_cause_is_printed_once_on_one_line() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let err = anyhow::Error::new(Quoting { source: io }).context("predicting force");
        assert_eq!(
            one_line(&err),
            "predicting force: data/x.json: no such file"
        );
        let err = anyhow::anyhow!("first line\n  second line\n").context("loading");
        assert_eq!(one_line(&err), "loading: first line; second line");
    }
}
