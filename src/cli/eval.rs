//! `unbolt eval <report>`: evaluation reports that reproduce the paper's tables.

use clap::Subcommand;

/// Reports that `unbolt eval` can produce.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {}
