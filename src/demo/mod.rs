//! `unbolt demo`: every stage of the loop on small defaults, one report. Each stage is a module
//! of its own; stages use the commands' helpers, never the other way round.

mod episodes;
mod kinematics;
mod kinn;
mod line;
mod perception;
mod planning;
mod retrain;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use serde_json::json;

/// Arguments of `unbolt demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Directory for demo.md / demo.json.
    #[arg(long, default_value = "reports")]
    pub out: PathBuf,
    /// Scratch directory for the data, models and runs the demo creates.
    #[arg(long, default_value = "target/demo")]
    pub work: PathBuf,
    /// Seed of every random choice in the demo.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
}

/// What one stage reports.
pub struct StageReport {
    /// Markdown section body.
    pub markdown: String,
    /// Machine-readable figures.
    pub json: serde_json::Value,
}

/// A stage: its name and the function that runs it.
type Stage = (&'static str, fn(&DemoArgs) -> Result<StageReport>);

/// The stages in the order the loop runs them.
const STAGES: &[Stage] = &[
    ("kinematics", kinematics::stage),
    ("planning", planning::stage),
    ("perception", perception::stage),
    ("kinn", kinn::stage),
    ("episodes", episodes::stage),
    ("line", line::stage),
    ("retrain", retrain::stage),
];

/// `unbolt demo`.
pub fn run(args: &DemoArgs) -> Result<ExitCode> {
    let started = Instant::now();
    let mut md = String::from("# unbolt demo\n\n");
    md.push_str(&format!(
        "Every stage of the loop on smoke-sized defaults, seed {}. Produced by \
         `cargo run --release -- demo`.\n\n",
        args.seed
    ));
    let mut stages = Vec::new();
    for (name, stage) in STAGES {
        tracing::info!("demo stage: {name}");
        let t = Instant::now();
        let report = stage(args).map_err(|e| e.context(format!("demo stage {name}")))?;
        let wall_s = t.elapsed().as_secs_f64();
        md.push_str(&format!(
            "## {name} ({wall_s:.1} s)\n\n{}\n",
            report.markdown
        ));
        stages.push(json!({"stage": name, "wall_s": wall_s, "results": report.json}));
    }
    let total_s = started.elapsed().as_secs_f64();
    md.push_str(&format!("Total: {total_s:.1} s.\n"));
    let json = json!({"seed": args.seed, "total_wall_s": total_s, "stages": stages});
    let (md_path, json_path) = unbolt_eval::write_report(&args.out, "demo", &md, json)?;
    println!("{}\n{}", md_path.display(), json_path.display());
    Ok(ExitCode::SUCCESS)
}
