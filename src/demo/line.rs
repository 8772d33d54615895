//! The line stage: the perceiving cell driven by the perception stage's models (vision frames
//! rendered and read, force explorations simulated and read, Kalman fusion, insertions that
//! capture a head only within the sleeve's tolerance), each episode logged to MCAP, then the
//! logs relabelled by backward correction into a pool.

use anyhow::{Context, Result};
use serde_json::json;
use unbolt_relabel::{RelabelConfig, relabel};
use unbolt_runtime::episode::{LineRun, PerceptionCounts, run_line};

use crate::demo::{DemoArgs, StageReport};

/// Eight single-screw episodes on line scenes, logged to `work/line/`, relabelled into
/// `work/pool/`.
pub fn stage(args: &DemoArgs) -> Result<StageReport> {
    let settings = LineRun {
        episodes: 8,
        seed: args.seed,
        models: args.work.join("perception").join("models"),
        ..LineRun::default()
    };
    let out = args.work.join("line");
    let summary = run_line(&settings, &out, &mut |_, _| {})
        .with_context(|| format!("running line episodes into {}", out.display()))?;
    let mut c = PerceptionCounts::default();
    for e in summary.episodes.iter().filter_map(|e| e.perception) {
        c.frames += e.frames;
        c.explorations += e.explorations;
        c.disagreements += e.disagreements;
        c.insertions += e.insertions;
        c.missed_insertions += e.missed_insertions;
    }
    let pool = args.work.join("pool");
    let relabel_cfg = RelabelConfig {
        confirmed_rate: 1.0,
        ..RelabelConfig::default()
    };
    let relabelled = relabel(&out, &pool, &relabel_cfg, &mut |_, _| {})
        .with_context(|| format!("relabelling {} into {}", out.display(), pool.display()))?;
    let rules: Vec<String> = relabelled
        .rows
        .iter()
        .map(|(rule, n)| format!("{rule} {n}"))
        .collect();
    let markdown = format!(
        "{} single-screw episodes on `line` scenes in the perceiving cell, driven by the \
         perception stage's smoke-trained models: goal reached in {:.1} %, {:.2} replans per \
         episode; {} frames and {} force explorations read, {} of {} insertions missed the \
         head (1.5 mm / 2° capture), {} force readings disagreed with vision. Logs in `{}` \
         ({:.1} MB). Relabelled by backward correction into `{}`: {} vision and {} force rows \
         ({}). Smoke-size models: the figures show the loop works, not what it can reach.\n",
        summary.episodes.len(),
        summary.success_pct,
        summary.mean_replans,
        c.frames,
        c.explorations,
        c.missed_insertions,
        c.insertions,
        c.disagreements,
        out.display(),
        summary.log_bytes as f64 / 1e6,
        pool.display(),
        relabelled.vision_rows,
        relabelled.force_rows,
        if rules.is_empty() {
            "no rule fired".to_string()
        } else {
            rules.join(", ")
        },
    );
    let json = json!({
        "episodes": summary.episodes.len(),
        "success_pct": summary.success_pct,
        "mean_replans": summary.mean_replans,
        "perception": c,
        "log_bytes": summary.log_bytes,
        "relabel": {
            "vision_rows": relabelled.vision_rows,
            "force_rows": relabelled.force_rows,
            "rows": relabelled.rows,
            "already_consumed": relabelled.already_consumed,
        },
    });
    Ok(StageReport { markdown, json })
}
