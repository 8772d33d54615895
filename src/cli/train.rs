//! `unbolt train <family>`: one subcommand per trainable network family.

use std::process::ExitCode;

use clap::Subcommand;

/// Networks that `unbolt train` can train.
#[derive(Debug, Subcommand)]
pub enum TrainCommand {
    /// The MobileNetV3-style vision network (experiments/predicates/vision*.toml); exports
    /// models/vision/<version>.
    Vision(crate::cli::predicates::TrainArgs),
    /// The LSTM force network (experiments/predicates/force*.toml); exports
    /// models/force/<version>.
    Force(crate::cli::predicates::TrainArgs),
    /// KINN: pose → configuration through the differentiable kinematics decoder
    /// (experiments/kinn/<scenario>.toml); exports models/kinn-<scenario>/<version>.
    Kinn(crate::cli::kinn::TrainKinnArgs),
}

/// Trains one network.
pub fn run(cmd: &TrainCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        TrainCommand::Vision(args) => crate::cli::predicates::train_vision_cmd(args),
        TrainCommand::Force(args) => crate::cli::predicates::train_force_cmd(args),
        TrainCommand::Kinn(args) => crate::cli::kinn::train_cmd(args),
    }
}
