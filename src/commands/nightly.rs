//! `unbolt nightly`: the gated continual-learning job.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;

use crate::nightly::{BadConfig, NightlyConfig, run_night};

/// Arguments of `unbolt nightly`.
///
/// One night: line episodes with the current vision and force models of [models] (logged to
/// MCAP) → backward-correction relabelling into [pool] → for each network whose pool grew by
/// at least its min_new_rows training rows since its last retrain, `unbolt retrain` (replay,
/// warm-up restart) → the promotion gate on the held-out line set. Each night has its own
/// directory <runs>/<night>; killed at any point and started again, it skips finished steps and
/// completes the others. A lock on <runs> stops two jobs overlapping. Writes
/// <runs>/<night>/summary.json. Exit status: 0 when every step finished (promoted or nothing to
/// do), 1 when a step failed (named on stderr and in the summary), 2 for a bad config.
#[derive(Debug, Args)]
pub struct NightlyArgs {
    /// The job's config (experiments/nightly[.smoke].toml).
    #[arg(long)]
    config: PathBuf,
    /// The night's name (default: today's UTC date, YYYY-MM-DD); its episodes' seed is mixed
    /// with it, and rerunning a night completes it.
    #[arg(long)]
    night: Option<String>,
}

/// `unbolt nightly`.
pub fn run(args: &NightlyArgs) -> Result<ExitCode> {
    let (cfg, retrain) = match NightlyConfig::load(&args.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {}", crate::one_line(&e));
            return Ok(ExitCode::from(2));
        }
    };
    let night = args.night.clone().unwrap_or_else(|| {
        unbolt_store::utc_timestamp(std::time::SystemTime::now())[..10].to_string()
    });
    let summary = match run_night(&cfg, &retrain, &night) {
        Ok(s) => s,
        Err(e) if e.downcast_ref::<BadConfig>().is_some() => {
            eprintln!("error: {}", crate::one_line(&e));
            return Ok(ExitCode::from(2));
        }
        Err(e) => return Err(e),
    };
    println!("{}", serde_json::to_string_pretty(&summary)?);
    if let Some((step, reason)) = &summary.failed {
        eprintln!("error: nightly {night}: step `{step}` failed: {reason}");
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}
