//! The retrain stage: both networks retrained on the line stage's pool (replaying the
//! perception stage's lab data) in a copy of the perception stage's model store, and each
//! candidate put through the promotion gate on a small held-out line set.

use anyhow::{Context, Result};
use serde_json::json;
use unbolt_datasets::{Distribution, GenKinds, GenSpec, SampleKind};
use unbolt_predicates::{
    Device, Force, GateConfig, Modality, OptimConfig, Optimiser, RetrainConfig, RetrainOutcome,
    RetrainRequest, TrainOptions, Vision, retrain,
};
use unbolt_sim::Simulator;

use crate::demo::{DemoArgs, StageReport};
use crate::nightly::seed_store;

/// Runs the stage. The store is copied afresh each time, so that a rerun decides the same.
pub fn stage(args: &DemoArgs) -> Result<StageReport> {
    let work = args.work.join("retrain");
    match std::fs::remove_dir_all(&work) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("clearing {}", work.display())),
    }
    let models = work.join("models");
    seed_store(
        &args.work.join("perception").join("models"),
        &models,
        &["vision", "force"],
    )?;
    let pool = args.work.join("pool");
    let manifest = unbolt_relabel::pool_manifest(&pool)?;
    let train_rows = |kind: SampleKind| -> u64 {
        manifest
            .as_ref()
            .map_or(0, |m| m.files_of(kind).map(|f| f.splits.train).sum::<u64>())
    };
    let mut markdown = String::from(
        "Each network retrained for 2 epochs (AdamW, warm-up restart) on the line stage's pool \
         with as many replayed lab rows as pool rows, in a copy of the perception stage's \
         store; the candidate and the current model scored on 48 held-out line samples; \
         promoted only if its position RMSE is lower and its orientation RMSE no higher.\n\n\
         | network | pool training rows | candidate | current pos RMSE (mm) | candidate pos \
         RMSE (mm) | decision |\n|---|---:|---|---:|---:|---|\n",
    );
    let mut results = serde_json::Map::new();
    for (network, kind) in [("vision", SampleKind::Vision), ("force", SampleKind::Force)] {
        let rows = train_rows(kind);
        if rows == 0 {
            markdown.push_str(&format!(
                "| {network} | 0 | — | — | — | not retrained: no training rows in the pool |\n"
            ));
            results.insert(
                network.into(),
                json!({"pool_train_rows": 0, "retrained": false}),
            );
            continue;
        }
        let cfg = config(args, network);
        let request = RetrainRequest {
            from: &models.join(network),
            pool: &pool,
            config: &cfg,
            run_dir: Some(&work.join("runs").join(network)),
        };
        let outcome = if network == "vision" {
            run::<Vision>(&request)?
        } else {
            run::<Force>(&request)?
        };
        let d = outcome.decision.as_ref();
        let metric = |m: Option<&std::collections::BTreeMap<String, f64>>| {
            m.and_then(|m| m.get("position_rmse_mm"))
                .map_or("—".to_string(), |v| format!("{v:.2}"))
        };
        markdown.push_str(&format!(
            "| {network} | {rows} | {} | {} | {} | {} |\n",
            outcome.candidate.as_deref().unwrap_or("—"),
            metric(d.map(|d| &d.current_metrics)),
            metric(d.map(|d| &d.candidate_metrics)),
            d.map_or("—".to_string(), |d| format!(
                "{}: {}",
                if d.promoted { "promoted" } else { "rejected" },
                d.reason
            )),
        ));
        let mut value = serde_json::to_value(&outcome)?;
        value["pool_train_rows"] = json!(rows);
        value["retrained"] = json!(true);
        results.insert(network.into(), value);
    }
    markdown.push_str(
        "\nSmoke size: the decisions show the gate works, not what retraining can reach (see \
         `unbolt eval continual`).\n",
    );
    Ok(StageReport {
        markdown,
        json: serde_json::Value::Object(results),
    })
}

fn run<M: Modality>(request: &RetrainRequest<'_>) -> Result<RetrainOutcome> {
    let options = TrainOptions {
        generator: Some(&Simulator),
        ..TrainOptions::default()
    };
    retrain::<M>(request, &Device::flex(), &options)
        .with_context(|| format!("retraining {}", M::NAME))
}

/// The demo's retraining config of `network`.
fn config(args: &DemoArgs, network: &str) -> RetrainConfig {
    let kinds = if network == "vision" {
        GenKinds::Vision
    } else {
        GenKinds::Force
    };
    RetrainConfig {
        name: "demo-retrain".into(),
        train: OptimConfig {
            optimiser: Optimiser::Adamw,
            seed: args.seed,
            epochs: 2,
            batch_size: 16,
            lr: 5e-4,
            lr_min: 1e-5,
            warmup_epochs: 1,
            weight_decay: 1e-4,
            grad_clip: 0.0,
        },
        gate: GateConfig {
            held_out: args
                .work
                .join(format!("held-out-{network}-seed-{}", args.seed)),
            generate: Some(GenSpec {
                distribution: Distribution::Line,
                kinds,
                samples: 48,
                seed: args.seed + 1000,
                image_px: 64,
                force_steps: 150,
                ..GenSpec::default()
            }),
            primary: "position_rmse_mm".into(),
            min_improvement: 0.0,
            gated: vec!["position_rmse_mm".into(), "orientation_rmse_deg".into()],
            tolerance: 0.0,
        },
        ..RetrainConfig::default()
    }
}
