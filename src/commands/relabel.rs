//! `unbolt relabel`: backward correction of logged episodes into a training pool.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use unbolt_relabel::{RelabelConfig, log_files, relabel, relabel_to_table};

use crate::nightly::PoolKind;

use crate::progress::bar;

/// Arguments of `unbolt relabel`.
///
/// Reads every .mcap episode log under --logs (checked: summary, CRCs, schemas, sequence
/// numbers) and applies the backward-correction rules: frames whose `target_aim` let a missed
/// insertion happen (`backtracking`), frames of screws completed through force
/// (`cross_modal`), confirmed frames of screws vision got right (`confirmed`, at
/// --confirmed-rate), and force explorations of captured screws (`verified_pose`), each
/// labelled with the pose the seated sleeve verified. Writes the rows into --pool in the
/// dataset format (train on it like any dataset), their provenance to
/// <pool>/provenance/*.parquet and the consumed episodes to <pool>/pool.json. Relabelling the
/// same logs again adds nothing; a killed relabel leaves the pool valid and the rerun
/// completes it.
///
/// With --pool-kind delta, --pool is a Delta Lake table (a path, a file:// or an s3:// URL;
/// created if missing) that any number of relabels may append to at once: each commits its
/// episodes as one table version, and an episode already in the table (by its log's SHA-256)
/// adds nothing.
#[derive(Debug, Args)]
pub struct RelabelArgs {
    /// An episode log, or a directory searched for .mcap files (subdirectories too).
    #[arg(long)]
    logs: PathBuf,
    /// The pool directory, or with --pool-kind delta the table's path or URL (created if
    /// missing).
    #[arg(long)]
    pool: PathBuf,
    /// `dir`: a Parquet-directory pool; `delta`: a Delta Lake table (a binary built with
    /// `--features delta`).
    #[arg(long, value_enum, default_value_t = PoolKind::Dir)]
    pool_kind: PoolKind,
    /// Share of `confirmed` frames kept, in [0, 1].
    #[arg(long, default_value_t = RelabelConfig::default().confirmed_rate)]
    confirmed_rate: f64,
    /// Also write the summary as JSON to this file.
    #[arg(long)]
    summary: Option<PathBuf>,
}

/// `unbolt relabel`.
pub fn run(args: &RelabelArgs) -> Result<ExitCode> {
    let config = RelabelConfig {
        confirmed_rate: args.confirmed_rate,
        ..RelabelConfig::default()
    };
    if args.pool_kind == PoolKind::Delta {
        unbolt_lake::ensure_built(&args.pool.to_string_lossy())?;
    }
    let total = log_files(&args.logs)
        .with_context(|| format!("listing {}", args.logs.display()))?
        .len();
    let progress = bar(total as u64, "episodes");
    let mut on_progress = |done: usize, _: usize| progress.set_position(done as u64);
    let summary = match args.pool_kind {
        PoolKind::Dir => relabel(&args.logs, &args.pool, &config, &mut on_progress),
        PoolKind::Delta => {
            let location = args.pool.to_str().with_context(|| {
                format!("{}: the pool location is not UTF-8", args.pool.display())
            })?;
            relabel_to_table(&args.logs, location, &config, &mut on_progress)
        }
    }
    .with_context(|| {
        format!(
            "relabelling {} into {}",
            args.logs.display(),
            args.pool.display()
        )
    })?;
    progress.finish_and_clear();
    let rules: Vec<String> = summary
        .rows
        .iter()
        .map(|(rule, n)| format!("{rule} {n}"))
        .collect();
    println!(
        "{} logs: {} relabelled ({:.1} MB), {} already in the pool; {} vision and {} force rows \
         added to {}{}; {} in {:.2} s",
        summary.logs,
        summary.relabelled,
        summary.input_bytes as f64 / 1e6,
        summary.already_consumed,
        summary.vision_rows,
        summary.force_rows,
        summary.pool.display(),
        summary
            .revision
            .map_or(String::new(), |r| match args.pool_kind {
                PoolKind::Dir => format!(" (revision {r})"),
                PoolKind::Delta => format!(" (table version {r})"),
            }),
        if rules.is_empty() {
            "no rule fired".to_string()
        } else {
            rules.join(", ")
        },
        summary.wall_s
    );
    if let Some(path) = &args.summary {
        let json = serde_json::to_vec_pretty(&summary)?;
        unbolt_store::write_atomic(path, &json)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
