//! `unbolt`: train, evaluate and run the learned parts of a neuro-symbolic battery-disassembly
//! system. Every subcommand is a thin layer over the library crates.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;
mod demo;
mod report;

/// Learning and data pipeline for neuro-symbolic EV battery-pack disassembly robots (MAU: MiR100 +
/// UR10e, 9 DoF; SAU: UR10e, 6 DoF).
///
/// Conventions everywhere: metres and radians, poses as x,y,z,roll,pitch,yaw with
/// R = Rz(yaw)·Ry(pitch)·Rx(roll) (ROS/URDF).
#[derive(Debug, Parser)]
#[command(name = "unbolt", version, propagate_version = true)]
struct Cli {
    /// Log filter (tracing syntax, e.g. `info`, `unbolt_kinn=debug`); RUST_LOG overrides it.
    #[arg(long, global = true, default_value = "info")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Forward kinematics: tool pose of a configuration, as JSON.
    Fk(cli::kinematics::FkArgs),
    /// Inverse kinematics of one pose (JSON) or a CSV of poses (CSV, in parallel).
    Ik(cli::kinematics::IkArgs),
    /// Run every stage of the loop on small defaults and write reports/demo.{md,json}.
    Demo(demo::DemoArgs),
    /// Train a network from an experiment config.
    #[command(subcommand)]
    Train(cli::train::TrainCommand),
    /// Produce an evaluation report (the paper's tables, ours beside them).
    #[command(subcommand)]
    Eval(cli::eval::EvalCommand),
    /// Run a benchmark and write its JSON + Markdown report.
    #[command(subcommand)]
    Bench(cli::bench::BenchCommand),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&cli.log));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
    let result = match cli.command {
        Command::Fk(args) => cli::kinematics::fk(&args),
        Command::Ik(args) => cli::kinematics::ik(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Train(cmd) => match cmd {},
        Command::Eval(cmd) => match cmd {},
        Command::Bench(cmd) => match cmd {},
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
