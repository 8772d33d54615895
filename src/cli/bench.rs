//! `unbolt bench <what>`: benchmarks that write JSON + Markdown reports.

use std::process::ExitCode;

use clap::Subcommand;

/// Benchmarks that `unbolt bench` can run.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// The paper's Fig. 8: KINN and the RS, RS + Jacobian, ANN and DDPG baselines on the three
    /// control scenarios; writes reports/fig8.{md,json}.
    Kinn(crate::cli::kinn::BenchKinnArgs),
}

/// Runs one benchmark.
pub fn run(cmd: &BenchCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        BenchCommand::Kinn(args) => crate::cli::kinn::bench_cmd(args),
    }
}
