//! `unbolt train <family>`: one subcommand per trainable network family.

use clap::Subcommand;

/// Networks that `unbolt train` can train.
#[derive(Debug, Subcommand)]
pub enum TrainCommand {}
