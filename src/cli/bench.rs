//! `unbolt bench <what>`: benchmarks that write JSON + Markdown reports.

use clap::Subcommand;

/// Benchmarks that `unbolt bench` can run.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {}
