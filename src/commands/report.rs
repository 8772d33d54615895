//! `unbolt report`: the index of every paper artefact, built from the JSON reports that the
//! `eval` and `bench` commands wrote.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use unbolt_eval::{Artefact, ReportOptions, build_index, write_index};

/// Arguments of `unbolt report`.
///
/// Reads fig8.json and fig8-*.json (`unbolt bench kinn`), planning.json (`unbolt eval
/// planning`; astar_compare.json from world/scripts/astar_compare.py when present),
/// table3.json (`unbolt eval continual`), deployment.json (`unbolt eval deployment`), c4.json
/// (`unbolt eval fusion`), c5.json and c6.json (`unbolt eval predicates`), ik_compare.json
/// (`cargo bench -p unbolt-kinematics --bench ik_compare`) and demo.json (`unbolt demo`);
/// writes index.md, index.json and plots/*.png. Recomputes nothing: a missing input is
/// listed with the command that writes it. Inputs written by different code versions (their
/// `producer` stamps differ, or one has none) are refused unless --allow-mixed. The same
/// inputs give byte-identical output.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Directory of the index and its plots.
    #[arg(long, default_value = "reports")]
    out: PathBuf,
    /// Directory of the input reports (default: the --out directory).
    #[arg(long)]
    from: Option<PathBuf>,
    /// Only these sections, comma-separated: fig8, table2, table3, deploy, appb, c4, c5, c6,
    /// ik, demo.
    #[arg(long, value_delimiter = ',')]
    only: Vec<Artefact>,
    /// Accept inputs from different or unknown code versions; the index lists each input's
    /// version.
    #[arg(long)]
    allow_mixed: bool,
}

/// `unbolt report`.
pub fn run(args: &ReportArgs) -> Result<ExitCode> {
    let from = args.from.as_ref().unwrap_or(&args.out);
    let opts = ReportOptions {
        only: args.only.clone(),
        allow_mixed: args.allow_mixed,
    };
    let index = build_index(from, &opts)
        .with_context(|| format!("building the report from {}", from.display()))?;
    for line in &index.summary {
        println!("{line}");
    }
    let written = write_index(&args.out, &index)?;
    for path in &written {
        println!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}
