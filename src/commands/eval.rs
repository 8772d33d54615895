//! `unbolt eval <report>`: evaluation reports that reproduce the paper's tables.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use unbolt_eval::Latency;
use unbolt_predicates::{
    Device, ExperimentConfig, SweepConfig, SweepResult, SweepTable, TrainOptions, Vision, load,
    run_sweep,
};
use unbolt_sim::Simulator;
use unbolt_world::{PlanningEvalConfig, Progress, World, WorldConfig, evaluate_planning};

use crate::progress::SweepBar;

/// Reports that `unbolt eval` can produce.
#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Planning (Table 2 analogue): validity before/after the checker loop per proposer, plan
    /// length against the optimum, execution of contingency packs through the monitor,
    /// planning time per pack size, the dead-end census; reports/planning.{md,json}.
    Planning(EvalPlanningArgs),
    /// Neural predicates (Tables C.5 and C.6): pose error against training-set size for the
    /// vision and force networks, per-predicate precision/recall on lab and line;
    /// reports/c5.{md,json} and reports/c6.{md,json}.
    Predicates(EvalPredicatesArgs),
    /// Fusion (Table C.4): the `line` scenario three times on the same seeds, with vision
    /// only, force only and both fused moving the tool before an insertion; task success at
    /// iteration 0 beside the paper's; reports/c4.{md,json}.
    Fusion(EvalFusionArgs),
    /// Continual learning (Table 3): iterations of the nightly job on the line (episodes with
    /// the current models → relabel → retrain → gate), each iteration's task success and
    /// replans beside the paper's; reports/table3.{md,json}.
    Continual(EvalContinualArgs),
    /// Deployment (§5.4): the five task families (`unbolt run --scenario large-scale` …
    /// `rusted`) with the disturbances on, with the networks' readings and with the
    /// paper-precision ablation; single- and multi-robot success beside the paper's 98.75 % and
    /// 98.5 %, and the configurations executed unverified (goal 0); reports/deployment.{md,json}.
    Deployment(EvalDeploymentArgs),
}

/// Runs one report.
pub fn run(cmd: &EvalCommand) -> Result<ExitCode> {
    match cmd {
        EvalCommand::Planning(args) => eval_planning(args),
        EvalCommand::Predicates(args) => eval_predicates(args),
        EvalCommand::Fusion(args) => eval_fusion(args),
        EvalCommand::Continual(args) => eval_continual(args),
        EvalCommand::Deployment(args) => eval_deployment(args),
    }
}

/// Arguments of `unbolt eval planning`.
#[derive(Debug, Args)]
pub struct EvalPlanningArgs {
    /// Random static packs for the validity and optimality part.
    #[arg(long, default_value_t = 200)]
    problems: usize,
    /// Largest static pack (packs are 1..=this screws).
    #[arg(long, default_value_t = 10)]
    max_screws: usize,
    /// Packs whose rust, obstacles and mismatched heads are revealed during execution.
    #[arg(long, default_value_t = 100)]
    contingency_problems: usize,
    /// Largest contingency pack.
    #[arg(long, default_value_t = 6)]
    contingency_max_screws: usize,
    /// Probability that the scripted world makes a primitive miss one of its effects.
    #[arg(long, default_value_t = 0.05)]
    failure_rate: f64,
    /// Probability that the scripted world's runtime reports an error instead.
    #[arg(long, default_value_t = 0.02)]
    error_rate: f64,
    /// Largest pack of the timing sweep (1..=this screws).
    #[arg(long, default_value_t = 48)]
    sweep_screws: usize,
    /// Problems per pack size in the timing sweep.
    #[arg(long, default_value_t = 3)]
    sweep_seeds: u64,
    /// Per-screw probability of each property (rusted, obstacle, mismatched head, familiar).
    #[arg(long, default_value_t = 0.25)]
    rate: f64,
    /// Checker-loop rounds per proposer (and per replan).
    #[arg(long, default_value_t = 5)]
    rounds: usize,
    /// Wall-time limit of one A* run, milliseconds (the optimum is unknown where it hits).
    #[arg(long, default_value_t = 10_000)]
    astar_time_limit_ms: u64,
    /// Skip the dead-end census.
    #[arg(long)]
    no_census: bool,
    /// Seed of the problem sequence and of the scripted world.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Directory for planning.md / planning.json.
    #[arg(long, default_value = "reports")]
    out: PathBuf,
}

impl EvalPlanningArgs {
    fn config(&self) -> PlanningEvalConfig {
        PlanningEvalConfig {
            problems: self.problems,
            max_screws: self.max_screws,
            contingency_problems: self.contingency_problems,
            contingency_max_screws: self.contingency_max_screws,
            sweep_screws: self.sweep_screws,
            sweep_seeds: self.sweep_seeds,
            rate: self.rate,
            rounds: self.rounds,
            astar_time_limit_ms: self.astar_time_limit_ms,
            world: WorldConfig {
                failure_rate: self.failure_rate,
                error_rate: self.error_rate,
                seed: self.seed,
                ..WorldConfig::default()
            },
            census: !self.no_census,
            seed: self.seed,
            ..PlanningEvalConfig::default()
        }
    }
}

/// `unbolt eval planning`: the Table 2 analogue of `unbolt_world::evaluate_planning`, written
/// as Markdown and JSON.
fn eval_planning(args: &EvalPlanningArgs) -> Result<ExitCode> {
    let world = World::disassembly()?;
    let mut bar: Option<(&'static str, indicatif::ProgressBar)> = None;
    let report = evaluate_planning(&world, &args.config(), &mut |p: Progress| {
        if bar.as_ref().is_none_or(|(stage, _)| *stage != p.stage) {
            if let Some((_, old)) = bar.take() {
                old.finish_and_clear();
            }
            bar = Some((p.stage, crate::progress::bar(p.total as u64, p.stage)));
        }
        if let Some((_, b)) = &bar {
            b.set_position(p.done as u64);
        }
    })?;
    if let Some((_, b)) = bar {
        b.finish_and_clear();
    }
    let json = serde_json::to_value(&report)?;
    let md = unbolt_eval::planning_markdown(&report);
    let (md_path, json_path) = unbolt_eval::write_report(&args.out, "planning", &md, json)?;
    println!("{}\n{}", md_path.display(), json_path.display());
    Ok(ExitCode::SUCCESS)
}

/// Arguments of `unbolt eval predicates`.
#[derive(Debug, Args)]
pub struct EvalPredicatesArgs {
    /// Sweep configs (each names its table, c5 or c6); default experiments/predicates/c5.toml
    /// and c6.toml, or their .smoke variants with --smoke.
    #[arg(long)]
    config: Vec<PathBuf>,
    /// Use the smoke-sized default configs.
    #[arg(long)]
    smoke: bool,
    /// Directory for c5.{md,json} and c6.{md,json} (c5.smoke.* and c6.smoke.* for smoke
    /// configs).
    #[arg(long, default_value = "reports")]
    out: PathBuf,
}

/// `unbolt eval predicates`: the sweeps run side by side (one core each), then the reports.
fn eval_predicates(args: &EvalPredicatesArgs) -> Result<ExitCode> {
    let configs: Vec<PathBuf> = if args.config.is_empty() {
        let suffix = if args.smoke { ".smoke" } else { "" };
        ["c5", "c6"]
            .iter()
            .map(|t| PathBuf::from(format!("experiments/predicates/{t}{suffix}.toml")))
            .collect()
    } else {
        args.config.clone()
    };
    let sweeps: Vec<(PathBuf, SweepConfig)> = configs
        .iter()
        .map(|p| Ok((p.clone(), SweepConfig::load(p)?)))
        .collect::<Result<_>>()?;
    let bar = SweepBar(crate::progress::bar(
        sweeps.iter().map(|(_, c)| c.sizes.len() as u64).sum(),
        "sweep points",
    ));
    let options = TrainOptions {
        observer: &bar,
        generator: Some(&Simulator),
        stop_after_epochs: None,
    };
    let results: Vec<Result<SweepResult>> = std::thread::scope(|scope| {
        let handles: Vec<_> = sweeps
            .iter()
            .map(|(path, cfg)| {
                let options = &options;
                scope.spawn(move || {
                    run_sweep(cfg, &Device::flex(), options)
                        .with_context(|| format!("sweep {}", path.display()))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a sweep panicked")))
            })
            .collect()
    });
    bar.0.finish_and_clear();
    for ((path, _), result) in sweeps.iter().zip(results) {
        let result = result?;
        let latency = match result.table {
            SweepTable::C5 => Some(vision_latency(&result)?),
            SweepTable::C6 => None,
        };
        let (md, json) = unbolt_eval::sweep_markdown(&result, path, latency);
        // Smoke configs (`*.smoke.toml`) write `c5.smoke.md`, never over the full report.
        let smoke = path
            .file_stem()
            .is_some_and(|stem| stem.to_string_lossy().ends_with(".smoke"));
        let table = result.table.name();
        let name = if smoke {
            format!("{table}.smoke")
        } else {
            table.to_string()
        };
        let (md_path, json_path) = unbolt_eval::write_report(&args.out, &name, &md, json)?;
        println!("{}\n{}", md_path.display(), json_path.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// Single-image inference time of the sweep's final vision model on this core.
fn vision_latency(result: &SweepResult) -> Result<Latency> {
    let last = result.points.last().context("sweep without points")?;
    let (_, predictor) = load::<Vision>(&last.model_dir, &Device::flex())?;
    let images = 100;
    let mut times = Vec::with_capacity(images);
    let px = predictor.norm.image_px * predictor.norm.image_px;
    for i in 0..images + 10 {
        let pixels: Vec<u8> = (0..px * 3)
            .map(|k| ((k * 31 + i * 7) % 251) as u8)
            .collect();
        // An RGB-D network is timed on a depth image too (0.07–0.11 m in 0.1 mm units).
        let depth: Option<Vec<u16>> = predictor
            .norm
            .depth
            .map(|_| (0..px).map(|k| (700 + (k * 13 + i) % 400) as u16).collect());
        let t = Instant::now();
        let _ = predictor.predict_rgbd(&pixels, depth.as_deref())?;
        if i >= 10 {
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    times.sort_by(f64::total_cmp);
    Ok(Latency {
        median_ms: times[images / 2],
        p90_ms: times[images * 9 / 10],
        images,
    })
}

/// Arguments of `unbolt eval fusion`.
#[derive(Debug, Args)]
pub struct EvalFusionArgs {
    /// Model store with the current `vision` and `force` models.
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// The perception models in --models.
    #[command(flatten)]
    perception: crate::commands::run::PerceptionModels,
    /// Episodes per row (single-screw packs, the §5.3 protocol).
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Seed of every pack, scene and trace (the same for the three rows).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Scene distribution: `line` (the paper's iteration 0 on the line) or `lab`.
    #[arg(long, default_value = "line")]
    distribution: String,
    /// Where the episodes of each row are logged (`<work>/<mode>/`).
    #[arg(long, default_value = "runs/fusion")]
    work: PathBuf,
    /// Directory for c4.md / c4.json.
    #[arg(long, default_value = "reports")]
    out: PathBuf,
}

/// `unbolt eval fusion`.
fn eval_fusion(args: &EvalFusionArgs) -> Result<ExitCode> {
    use unbolt_runtime::episode::{Fusion, LineRun};
    let distribution: unbolt_datasets::Distribution = args
        .distribution
        .parse()
        .map_err(|e| anyhow::anyhow!("--distribution: {e}"))?;
    let mut rows = Vec::new();
    let mut runs = Vec::new();
    for (mode, fusion) in [
        ("vision", Fusion::Vision),
        ("force", Fusion::Force),
        ("fused", Fusion::Fused),
    ] {
        let mut settings = LineRun {
            episodes: args.episodes,
            seed: args.seed,
            models: args.models.clone(),
            ..LineRun::default()
        };
        args.perception.apply(&mut settings);
        settings.cell.fusion = fusion;
        settings.cell.distribution = distribution;
        let out = args.work.join(mode);
        let summary = crate::commands::run::run_line_with_bar(&settings, &out, mode)?;
        let counts: Vec<_> = summary
            .episodes
            .iter()
            .filter_map(|e| e.perception)
            .collect();
        rows.push(unbolt_eval::FusionRow {
            mode: mode.to_string(),
            episodes: summary.episodes.len(),
            successes: summary.episodes.iter().filter(|e| e.success).count(),
            mean_replans: summary.mean_replans,
            insertions: counts.iter().map(|c| c.insertions).sum(),
            missed_insertions: counts.iter().map(|c| c.missed_insertions).sum(),
        });
        runs.push(serde_json::json!({
            "mode": mode,
            "run": out.display().to_string(),
            "settings": summary.settings,
        }));
    }
    let models = runs
        .first()
        .map(|r| r["settings"]["models"].clone())
        .unwrap_or_default();
    let how = format!(
        "Measured by `unbolt eval fusion --models {}{} --episodes {} --seed {} --distribution {}`: \
         {} single-screw episodes per row in the perceiving cell (`unbolt run --scenario line`), \
         the same packs, scenes and traces in each row; `{}` scenes; the vision model {} and the \
         force model {} (family/version, weights SHA-256 in the JSON). A head is captured when \
         the sleeve's offset is within 1.5 mm and 2°; a missed insertion is replanned (at most \
         10 replans). Vision only: force exploration is off. Force only: the frames are read but \
         do not move the tool. The paper measured real tasks on the line; these are simulated.",
        args.models.display(),
        args.perception.flags(),
        args.episodes,
        args.seed,
        args.distribution,
        args.episodes,
        args.distribution,
        models["vision"]["version"].as_str().unwrap_or("?"),
        models["force"]["version"].as_str().unwrap_or("?"),
    );
    let md = unbolt_eval::fusion_markdown(&rows, &how);
    let json = serde_json::json!({"rows": rows, "runs": runs, "how": how});
    let (md_path, _) = unbolt_eval::write_report(&args.out, "c4", &md, json)?;
    println!("{md}");
    println!("wrote {}", md_path.display());
    Ok(ExitCode::SUCCESS)
}

/// Arguments of `unbolt eval deployment`.
#[derive(Debug, Args)]
pub struct EvalDeploymentArgs {
    #[command(flatten)]
    cell: crate::commands::run::CellModels,
    /// Episodes per family and readings.
    #[arg(long, default_value_t = 20)]
    episodes: usize,
    /// Seed of every pack, scene, trace and disturbance (the same for every row of a family).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Readings, comma-separated: `networks`, `constant` (the trivial baseline: every pose
    /// reading zero), `paper-precision` (the ablation); `all` for the three.
    #[arg(long, default_value = "all")]
    readings: String,
    /// Only these families (comma-separated; default all five).
    #[arg(long)]
    families: Option<String>,
    /// Where each row's episodes are logged (`<work>/<readings>/<family>/`).
    #[arg(long, default_value = "runs/deployment")]
    work: PathBuf,
    /// Directory for deployment.md / deployment.json.
    #[arg(long, default_value = "reports")]
    out: PathBuf,
}

/// `unbolt eval deployment`.
fn eval_deployment(args: &EvalDeploymentArgs) -> Result<ExitCode> {
    use unbolt_runtime::episode::{Family, Readings};
    let readings: Vec<Readings> = match args.readings.as_str() {
        "all" => Readings::ALL.to_vec(),
        list => list
            .split(',')
            .map(|r| {
                r.trim()
                    .parse()
                    .map_err(|e| anyhow::anyhow!("--readings: {e}"))
            })
            .collect::<Result<_>>()?,
    };
    let families: Vec<Family> = match &args.families {
        None => Family::ALL.to_vec(),
        Some(list) => list
            .split(',')
            .map(|f| {
                f.trim()
                    .parse::<Family>()
                    .map_err(|e| anyhow::anyhow!("--families: {e}"))
            })
            .collect::<Result<_>>()?,
    };
    let mut rows = Vec::new();
    let mut runs = Vec::new();
    let base = args.cell.line_run(args.episodes, args.seed);
    for kind in &readings {
        let name = kind.name();
        for family in &families {
            let mut settings = family.settings(&base);
            settings.cell.readings = *kind;
            let out = args.work.join(name).join(family.name());
            let summary = crate::commands::run::run_line_with_bar(
                &settings,
                &out,
                &format!("{family} ({name})"),
            )?;
            let e = &summary.episodes;
            let perception: Vec<_> = e.iter().filter_map(|e| e.perception).collect();
            let reach: Vec<_> = e.iter().filter_map(|e| e.reach).collect();
            let d = |c: &unbolt_runtime::episode::DisturbanceCounts| {
                c.illumination + c.reflection + c.obstacle + c.slip + c.dropout
            };
            rows.push(unbolt_eval::DeploymentRow {
                family: family.name().to_string(),
                multi_robot: family.multi_robot(),
                readings: name.to_string(),
                episodes: e.len(),
                successes: e.iter().filter(|e| e.success).count(),
                screws: e.iter().map(|e| e.screws).sum(),
                mean_replans: summary.mean_replans,
                mean_primitives: summary.mean_primitives,
                insertions: perception.iter().map(|c| c.insertions).sum(),
                missed_insertions: perception.iter().map(|c| c.missed_insertions).sum(),
                executed: reach.iter().map(|c| c.executed).sum(),
                executed_unverified: reach.iter().map(|c| c.executed_unverified).sum(),
                refused: reach.iter().map(|c| c.refused).sum(),
                retreat_points_refused: reach.iter().map(|c| c.retreat_points_refused).sum(),
                disturbances: perception.iter().map(|c| d(&c.disturbed)).sum(),
                rrcr: summary.rrcr,
                wall_s: summary.wall_s,
            });
            println!(
                "{family} ({name}): {:.1} % of {} episodes",
                summary.success_pct,
                e.len()
            );
            runs.push(serde_json::json!({
                "family": family.name(),
                "readings": name,
                "describe": family.describe(),
                "run": out.display().to_string(),
                "settings": summary.settings,
            }));
        }
    }
    let models = runs
        .first()
        .map(|r| r["settings"]["models"].clone())
        .unwrap_or_default();
    let families_text: Vec<String> = families
        .iter()
        .map(|f| format!("**{}**: {}", f.name(), f.describe()))
        .collect();
    let how = format!(
        "Measured by `unbolt eval deployment {} --episodes {} --seed {}`: {} \
         episodes per family and readings in the perceiving cell on `line` scenes (`unbolt run \
         --scenario <family>`), the same packs, scenes and disturbances in every readings' row; \
         the vision model {} and the force model {}; the SAU solved by {} and the MAU by {} \
         (every configuration verified before it is sent). Disturbances on at {} per event \
         (illumination and reflections per frame, an obstacle per engagement, a slip per \
         insertion, a dropout per aim). A head is captured when the sleeve's offset is within \
         1.5 mm and 2°; an episode may replan {} times per screw of its family's largest pack. \
         `constant` is the trivial baseline beside the networks: every pose reading is zero \
         (the tool stays where the coarse pose left it, the head always found). \
         `paper_precision` is an ablation, not the system: the pose readings are the \
         simulator's truth plus noise at the precision the paper reports for its networks \
         (Tables C.5 and C.6), so its rows show what the world model, the checks and the \
         recovery do when perception is as precise as the paper's. The paper measured real \
         packs on the line; these are simulated.\n\nFamilies: {}.",
        args.cell.flags(),
        args.episodes,
        args.seed,
        args.episodes,
        models["vision"]["version"].as_str().unwrap_or("?"),
        models["force"]["version"].as_str().unwrap_or("?"),
        args.cell
            .sau_kinn
            .as_deref()
            .unwrap_or("the exact closed-form solver"),
        args.cell
            .mau_kinn
            .as_deref()
            .unwrap_or("the exact solver (base search beside the pack)"),
        unbolt_runtime::episode::DEPLOYMENT_DISTURBANCE_RATE,
        unbolt_runtime::episode::REPLANS_PER_SCREW,
        families_text.join("; "),
    );
    let md = unbolt_eval::deployment_markdown(&rows, &how);
    let json = serde_json::json!({"rows": rows, "runs": runs, "how": how});
    let (md_path, _) = unbolt_eval::write_report(&args.out, "deployment", &md, json)?;
    println!("{md}");
    println!("wrote {}", md_path.display());
    Ok(ExitCode::SUCCESS)
}

/// Arguments of `unbolt eval continual`.
///
/// Iteration k is night `iter-k` of the nightly job of --config (`unbolt nightly`): its
/// episodes run with the models current at its start (the row), then its logs are relabelled
/// and each network whose pool grew is retrained and gated, so that iteration k + 1 runs with
/// what the gate promoted. The last iteration is not retrained. Interrupted, it resumes: each
/// night skips its finished steps.
#[derive(Debug, Args)]
pub struct EvalContinualArgs {
    /// The nightly config (experiments/continual[.smoke].toml); its model store is retrained.
    #[arg(long)]
    config: PathBuf,
    /// Iterations (the paper's Table 3 has 4: 0–3).
    #[arg(long, default_value_t = 4)]
    iterations: usize,
    /// Copy the vision and force families from this store into the config's store first,
    /// where it has none (the starting models; this store is left as it is).
    #[arg(long)]
    start_from: Option<PathBuf>,
    /// Directory for table3.md / table3.json.
    #[arg(long, default_value = "reports")]
    out: PathBuf,
}

/// `unbolt eval continual`.
fn eval_continual(args: &EvalContinualArgs) -> Result<ExitCode> {
    use crate::nightly::{NightlyConfig, run_night_steps, seed_store};
    let (cfg, retrain) = NightlyConfig::load(&args.config)?;
    if let Some(from) = &args.start_from {
        let families = [
            cfg.episodes.vision_family.as_str(),
            cfg.episodes.force_family.as_str(),
        ];
        seed_store(from, &cfg.models, &families)?;
    }
    let mut rows = Vec::new();
    let mut nights = Vec::new();
    for k in 0..args.iterations {
        let night = format!("iter-{k}");
        let s = run_night_steps(&cfg, &retrain, &night, k + 1 < args.iterations)?;
        if let Some((step, reason)) = &s.failed {
            anyhow::bail!(
                "iteration {k} ({}): step `{step}` failed: {reason}",
                s.dir.display()
            );
        }
        let e = &s.steps["episodes"];
        let count = |v: &serde_json::Value| v.as_u64().unwrap_or(0);
        let version = |m: &str| {
            let model = &e["models"][m];
            format!(
                "{} {}",
                model["family"].as_str().unwrap_or(m),
                model["version"].as_str().unwrap_or("?")
            )
        };
        let gate = ["vision", "force"]
            .iter()
            .filter_map(|n| s.steps.get(&format!("retrain-{n}")))
            .map(|r| match &r["decision"] {
                serde_json::Value::Null => format!(
                    "{}: {}",
                    r["network"].as_str().unwrap_or("?"),
                    r["reason"].as_str().unwrap_or("not retrained")
                ),
                d => format!(
                    "{} {} {}",
                    d["family"].as_str().unwrap_or("?"),
                    d["candidate"].as_str().unwrap_or("?"),
                    if d["promoted"] == true {
                        "promoted"
                    } else {
                        "rejected"
                    }
                ),
            })
            .collect();
        rows.push(unbolt_eval::ContinualRow {
            iteration: k,
            tasks: count(&e["episodes"]) as usize,
            successes: count(&e["successes"]) as usize,
            mean_replans: e["mean_replans"].as_f64().unwrap_or(f64::NAN),
            models: format!("{}, {}", version("vision"), version("force")),
            relabelled: (
                count(&s.steps["relabel"]["vision_rows"]),
                count(&s.steps["relabel"]["force_rows"]),
            ),
            gate,
            held_out: ["vision", "force"]
                .iter()
                .filter_map(|n| s.steps.get(&format!("retrain-{n}")).map(|r| (n, r)))
                .filter(|(_, r)| r["decision"].is_object())
                .map(|(n, r)| {
                    let d = &r["decision"];
                    let errors = |who: &str, metrics: &str| {
                        (
                            d[who].as_str().unwrap_or("?").to_string(),
                            d[metrics]["position_rmse_mm"].as_f64().unwrap_or(f64::NAN),
                            d[metrics]["orientation_rmse_deg"]
                                .as_f64()
                                .unwrap_or(f64::NAN),
                        )
                    };
                    unbolt_eval::HeldOutErrors {
                        network: n.to_string(),
                        pool_rows: count(&r["pool_train_rows"]),
                        current: errors("current", "current_metrics"),
                        candidate: errors("candidate", "candidate_metrics"),
                        promoted: d["promoted"] == true,
                    }
                })
                .collect(),
        });
        nights.push(serde_json::to_value(&s)?);
    }
    let how = format!(
        "Measured by `unbolt eval continual --config {} --iterations {}`: iteration k is night \
         `iter-k` of the nightly job (`unbolt nightly`) in `{}`: {} single-screw episodes in the \
         perceiving cell (`unbolt run --scenario line`, `{}` scenes, a new seed per night) with \
         the models current at its start, then backward-correction relabelling into `{}`, \
         retraining of each network whose pool grew (replaying its original data) and the \
         promotion gate on a held-out line set. A task succeeds when its goal is observed; a \
         missed insertion is replanned (at most {} replans). The paper counted real tasks on the \
         line; these are simulated, and the task count is fixed per iteration.",
        args.config.display(),
        args.iterations,
        cfg.runs.display(),
        cfg.episodes.episodes,
        cfg.episodes.cell.distribution,
        cfg.pool.path.display(),
        cfg.episodes.monitor.max_replans,
    );
    let md = unbolt_eval::continual_markdown(&rows, &how);
    let json = serde_json::json!({"rows": rows, "nights": nights, "how": how});
    let (md_path, _) = unbolt_eval::write_report(&args.out, "table3", &md, json)?;
    println!("{md}");
    println!("wrote {}", md_path.display());
    Ok(ExitCode::SUCCESS)
}
