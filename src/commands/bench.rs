//! `unbolt bench <what>`: benchmarks that write JSON + Markdown reports.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use unbolt_kinn::{Device, Fig8Config, run_fig8};
use unbolt_relabel::{RelabelConfig, measure_throughput};

use crate::progress::{BenchBars, bar};

/// Benchmarks that `unbolt bench` can run.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// The paper's Fig. 8: KINN and the RS, RS + Jacobian, ANN and DDPG baselines on the three
    /// control scenarios; writes reports/fig8.{md,json}.
    Kinn(BenchKinnArgs),
    /// Training and inference throughput of every network with the shipped full configs: the
    /// training step through burn, inference through candle as the runtime runs it, at each
    /// thread count in its own process; beside PyTorch's figures when `--pytorch` names the
    /// JSON that bench/pytorch/bench.py wrote. Writes reports/throughput.{md,json}.
    Train(BenchTrainArgs),
    /// Relabelling throughput: the whole read-decode-write of `unbolt relabel` over --logs into
    /// a fresh pool, repeated; MB/s of MCAP input and rows/s, beside the Python pipeline's
    /// figures on the same files when `--python` names the JSON that bench/relabel/relabel.py
    /// wrote. Writes reports/relabel-throughput.{md,json}.
    Relabel(BenchRelabelArgs),
    /// Runtime throughput: whole 24-screw two-robot episodes (rendering, inference, planning,
    /// checks, MCAP logging) timed, and the MCAP writer's MB/s over their logs; against the
    /// goals of ≤ 10 s per episode and ≥ 100 MB/s. Writes reports/runtime.{md,json}.
    Runtime(BenchRuntimeArgs),
}

/// Runs one benchmark.
pub fn run(cmd: &BenchCommand) -> Result<ExitCode> {
    match cmd {
        BenchCommand::Kinn(args) => bench_kinn(args),
        BenchCommand::Train(args) => bench_train(args),
        BenchCommand::Relabel(args) => bench_relabel(args),
        BenchCommand::Runtime(args) => bench_runtime(args),
    }
}

/// Arguments of `unbolt bench runtime`.
#[derive(Debug, Args)]
pub struct BenchRuntimeArgs {
    #[command(flatten)]
    cell: crate::commands::run::CellModels,
    /// Episodes timed (seeds 0..N of --seed's stream).
    #[arg(long, default_value_t = 5)]
    episodes: usize,
    /// Screws per pack.
    #[arg(long, default_value_t = 24)]
    screws: usize,
    /// Seed of the packs.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Readings: `networks`, `constant` (the baseline) or `paper-precision` (the ablation).
    #[arg(long, default_value = "networks")]
    readings: String,
    /// Passes writing every log again.
    #[arg(long, default_value_t = 5)]
    write_repeats: usize,
    /// Scratch directory for the episodes (default: a temporary one, removed afterwards).
    #[arg(long)]
    work: Option<PathBuf>,
    /// Directory of runtime.md / runtime.json.
    #[arg(long, default_value = "reports")]
    out: PathBuf,
}

/// `unbolt bench runtime`.
fn bench_runtime(args: &BenchRuntimeArgs) -> Result<ExitCode> {
    use unbolt_runtime::episode::{
        EpisodeMessages, Family, Readings, encode_episode, read_episode,
    };
    let readings: Readings = args
        .readings
        .parse()
        .map_err(|e| anyhow::anyhow!("--readings: {e}"))?;
    anyhow::ensure!(args.episodes >= 1, "--episodes: at least 1");
    anyhow::ensure!(args.write_repeats >= 1, "--write-repeats: at least 1");
    let scratch = match &args.work {
        Some(dir) => dir.clone(),
        None => std::env::temp_dir().join(format!("unbolt-bench-runtime-{}", std::process::id())),
    };
    // Every episode is run, never reused from an earlier run.
    let _ = std::fs::remove_dir_all(&scratch);
    let mut settings = Family::Rusted.settings(&args.cell.line_run(args.episodes, args.seed));
    settings.screws = (args.screws, args.screws);
    settings.monitor.max_replans = unbolt_runtime::episode::REPLANS_PER_SCREW * args.screws;
    settings.cell.readings = readings;
    let episodes_dir = scratch.join("episodes");
    let summary = crate::commands::run::run_line_with_bar(&settings, &episodes_dir, "episodes")?;
    // Each log read back into the messages as the runtime held them when it wrote them
    // (typed where the channel has a type), outside the timing.
    let records = summary
        .episodes
        .iter()
        .map(|e| {
            let path = episodes_dir.join(&e.log);
            EpisodeMessages::of_record(&read_episode(&path)?, &path)
        })
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let rewrite_dir = scratch.join("rewrite");
    std::fs::create_dir_all(&rewrite_dir)
        .with_context(|| format!("creating {}", rewrite_dir.display()))?;
    let mut encode_s = Vec::with_capacity(args.write_repeats);
    let mut write_s = Vec::with_capacity(args.write_repeats);
    let mut log_bytes = 0;
    for _ in 0..args.write_repeats {
        // Encoding alone (in memory), then the same with the durable write of each file
        // (temporary file, fsync, rename, directory fsync).
        let start = std::time::Instant::now();
        for (i, r) in records.iter().enumerate() {
            encode_episode(r, &rewrite_dir.join(format!("{i}.mcap")))?;
        }
        encode_s.push(start.elapsed().as_secs_f64());
        let start = std::time::Instant::now();
        log_bytes = 0;
        for (i, r) in records.iter().enumerate() {
            let path = rewrite_dir.join(format!("{i}.mcap"));
            let bytes = encode_episode(r, &path)?;
            unbolt_store::write_atomic(&path, &bytes)?;
            log_bytes += bytes.len() as u64;
        }
        write_s.push(start.elapsed().as_secs_f64());
    }
    if args.work.is_none() {
        let _ = std::fs::remove_dir_all(&scratch);
    }
    let e = &summary.episodes;
    let perception: Vec<_> = e.iter().filter_map(|e| e.perception).collect();
    let bench = unbolt_eval::RuntimeBench {
        command: invocation(),
        profile: build_profile().to_string(),
        cpu: cpu_model(),
        screws: args.screws,
        readings: readings.name().to_string(),
        episode_s: e.iter().map(|e| e.wall_s).collect(),
        primitives: e.iter().map(|e| e.primitives).collect(),
        frames: perception.iter().map(|c| c.frames).sum(),
        explorations: perception.iter().map(|c| c.explorations).sum(),
        configurations: e.iter().filter_map(|e| e.reach).map(|c| c.executed).sum(),
        success: e.iter().map(|e| e.success).collect(),
        log_bytes,
        messages: records.iter().map(|r| r.messages.len() as u64).sum(),
        typed_messages: records.iter().map(|r| r.typed() as u64).sum(),
        zstd_level: unbolt_runtime::episode::ZSTD_LEVEL,
        chunk_bytes: unbolt_runtime::episode::CHUNK_BYTES,
        encode_s,
        write_s,
    };
    let md = unbolt_eval::runtime_bench_markdown(&bench);
    let mut json = serde_json::to_value(&bench)?;
    json["median_episode_s"] = serde_json::json!(bench.median_episode_s());
    json["mcap_mb_per_s"] = serde_json::json!(bench.mcap_mb_s());
    json["mcap_durable_mb_per_s"] = serde_json::json!(bench.durable_mb_s());
    json["goals"] = serde_json::json!({
        "episode_s": unbolt_eval::EPISODE_GOAL_S,
        "mcap_mb_per_s": unbolt_eval::MCAP_GOAL_MB_S,
    });
    json["settings"] = summary.settings.clone();
    let (md_path, _) = unbolt_eval::write_report(&args.out, "runtime", &md, json)?;
    println!("{md}");
    println!("wrote {}", md_path.display());
    Ok(ExitCode::SUCCESS)
}

/// Arguments of `unbolt bench kinn`.
#[derive(Debug, Args)]
pub struct BenchKinnArgs {
    /// Benchmark config (experiments/kinn/fig8[.smoke].toml).
    #[arg(long)]
    config: PathBuf,
    /// Directory of fig8.md / fig8.json.
    #[arg(long, default_value = "reports")]
    out: PathBuf,
    /// Report name (fig8 → reports/fig8.{md,json}).
    #[arg(long, default_value = "fig8")]
    name: String,
}

/// `unbolt bench kinn`.
fn bench_kinn(args: &BenchKinnArgs) -> Result<ExitCode> {
    let cfg = Fig8Config::from_file(&args.config)?;
    let dir = args.config.parent().unwrap_or(Path::new("."));
    let observer = BenchBars::default();
    let report = run_fig8(&cfg, dir, &Device::flex(), &observer)?;
    let md = unbolt_eval::fig8_markdown(&report, &args.config);
    let json = serde_json::to_value(&report)?;
    let (md_path, json_path) = unbolt_eval::write_report(&args.out, &args.name, &md, json)?;
    println!("{}\n{}", md_path.display(), json_path.display());
    Ok(ExitCode::SUCCESS)
}

/// Arguments of `unbolt bench train`.
#[derive(Debug, Args)]
pub struct BenchTrainArgs {
    /// Networks to measure, comma-separated: kinn-sau, kinn-mau, vision, force.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "kinn-sau,kinn-mau,vision,force"
    )]
    networks: Vec<String>,
    /// Thread counts, comma-separated; each is measured in its own process.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Untimed calls before the timed ones.
    #[arg(long, default_value_t = 10)]
    warmup: usize,
    /// Timed training steps (and the extra steps of the longer training run).
    #[arg(long, default_value_t = 50)]
    repeats: usize,
    /// Timed batch-1 inference calls (a tenth as many at batch 1024, after at most 3 warm-up
    /// calls).
    #[arg(long, default_value_t = 500)]
    forward_repeats: usize,
    /// The directory holding the experiment configs (kinn/sau-wbc.toml, kinn/mau-wbc.toml,
    /// predicates/vision.toml, predicates/force.toml).
    #[arg(long, default_value = "experiments")]
    experiments: PathBuf,
    /// PyTorch's figures for the same operations (bench/pytorch/results.json).
    #[arg(long)]
    pytorch: Option<PathBuf>,
    /// Directory of the report.
    #[arg(long, default_value = "reports")]
    out: PathBuf,
    /// Report name (throughput → reports/throughput.{md,json}).
    #[arg(long, default_value = "throughput")]
    name: String,
    /// Scratch directory for the generated data, runs and exported models (default: a new
    /// directory under the system's temporary directory, removed afterwards).
    #[arg(long)]
    work: Option<PathBuf>,
    /// Measure in this process with this many threads and print the rows as JSON (what each
    /// child process runs).
    #[arg(long, hide = true)]
    worker: Option<usize>,
}

/// `unbolt bench train`.
fn bench_train(args: &BenchTrainArgs) -> Result<ExitCode> {
    let scratch = args.work.is_none();
    let work = args.work.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("unbolt-throughput-{}", std::process::id()))
    });
    let plan = crate::throughput::Plan {
        networks: args.networks.clone(),
        experiments: args.experiments.clone(),
        warmup: args.warmup,
        repeats: args.repeats,
        forward_repeats: args.forward_repeats,
        work,
    };
    if let Some(threads) = args.worker {
        let rows = crate::throughput::measure(&plan, threads)?;
        println!("{}", serde_json::to_string(&rows)?);
        return Ok(ExitCode::SUCCESS);
    }
    // Read the comparison first: a bad file fails before minutes of measuring.
    let pytorch = args
        .pytorch
        .as_deref()
        .map(unbolt_eval::PytorchRun::read)
        .transpose()?;
    let measured = crate::throughput::measure_all(&plan, &args.threads);
    if scratch {
        let _ = std::fs::remove_dir_all(&plan.work);
    }
    let command = invocation();
    let report = unbolt_eval::ThroughputReport::new(command, measured?, pytorch);
    let md = unbolt_eval::throughput_markdown(&report);
    let json = serde_json::to_value(&report)?;
    let (md_path, json_path) = unbolt_eval::write_report(&args.out, &args.name, &md, json)?;
    println!("{}\n{}", md_path.display(), json_path.display());
    Ok(ExitCode::SUCCESS)
}

/// Arguments of `unbolt bench relabel`.
#[derive(Debug, Args)]
pub struct BenchRelabelArgs {
    /// An episode log, or a directory searched for .mcap files (subdirectories too).
    #[arg(long)]
    logs: PathBuf,
    /// The Python pipeline's figures on the same logs (the JSON bench/relabel/relabel.py
    /// wrote); refused when it measured other files.
    #[arg(long)]
    python: Option<PathBuf>,
    /// Timed relabels, each into a fresh pool; the report gives their median and each.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Share of `confirmed` frames kept, in [0, 1] (the Python run must use the same).
    #[arg(long, default_value_t = RelabelConfig::default().confirmed_rate)]
    confirmed_rate: f64,
    /// Directory of the report.
    #[arg(long, default_value = "reports")]
    out: PathBuf,
    /// Report name (relabel-throughput → reports/relabel-throughput.{md,json}).
    #[arg(long, default_value = "relabel-throughput")]
    name: String,
    /// Scratch directory for the pools (default: a new directory under the system's temporary
    /// directory); each pool is removed after its repeat.
    #[arg(long)]
    work: Option<PathBuf>,
}

/// `unbolt bench relabel`.
fn bench_relabel(args: &BenchRelabelArgs) -> Result<ExitCode> {
    // Read the comparison first: a bad file fails before anything is measured.
    let python = args
        .python
        .as_deref()
        .map(unbolt_eval::RelabelRun::read)
        .transpose()?;
    let config = RelabelConfig {
        confirmed_rate: args.confirmed_rate,
        ..RelabelConfig::default()
    };
    let scratch = match &args.work {
        Some(dir) => dir.clone(),
        None => std::env::temp_dir().join(format!("unbolt-bench-relabel-{}", std::process::id())),
    };
    let progress = bar(args.repeats as u64, "repeats");
    let measured = measure_throughput(&args.logs, &scratch, &config, args.repeats, &mut |d, _| {
        progress.set_position(d as u64)
    });
    progress.finish_and_clear();
    if args.work.is_none() {
        let _ = std::fs::remove_dir_all(&scratch);
    }
    let t =
        measured.with_context(|| format!("measuring relabelling of {}", args.logs.display()))?;
    let median_s = unbolt_store::quantile(&t.samples_s, 0.5);
    let s = &t.summary;
    let rows = (s.vision_rows + s.force_rows) as u64;
    let producer = unbolt_store::Producer::current();
    let ours = unbolt_eval::RelabelRun {
        implementation: "unbolt".into(),
        versions: [
            ("unbolt".to_string(), producer.version.clone()),
            ("profile".to_string(), build_profile().to_string()),
        ]
        .into(),
        commit: producer.commit.clone(),
        cpu: cpu_model(),
        command: invocation(),
        confirmed_rate: config.confirmed_rate,
        logs: t
            .logs
            .iter()
            .map(|l| unbolt_eval::RelabelLog {
                path: l.path.clone(),
                bytes: l.bytes,
                sha256: l.sha256.clone(),
            })
            .collect(),
        input_bytes: t.input_bytes,
        episodes: s.relabelled,
        rows,
        vision_rows: s.vision_rows as u64,
        force_rows: s.force_rows as u64,
        counts: s.rows.clone(),
        median_s,
        mb_per_s: t.input_bytes as f64 / 1e6 / median_s,
        rows_per_s: rows as f64 / median_s,
        samples_s: t.samples_s,
    };
    let python = match (python, args.python.as_deref()) {
        (Some(run), Some(path)) => Some((run, path)),
        _ => None,
    };
    let report = unbolt_eval::RelabelThroughputReport::new(ours, python)?;
    let md = unbolt_eval::relabel_throughput_markdown(&report);
    let json = serde_json::to_value(&report)?;
    let (md_path, json_path) = unbolt_eval::write_report(&args.out, &args.name, &md, json)?;
    let o = &report.ours;
    println!(
        "unbolt ({} build): {} logs, {:.2} MB, {} rows; median {:.3} s of {} repeats: {:.2} MB/s, \
         {:.1} rows/s",
        build_profile(),
        o.logs.len(),
        o.input_bytes as f64 / 1e6,
        o.rows,
        o.median_s,
        o.samples_s.len(),
        o.mb_per_s,
        o.rows_per_s
    );
    if let (Some(p), Some(c)) = (&report.python, &report.comparison) {
        println!(
            "python: median {:.3} s: {:.2} MB/s, {:.1} rows/s; speed-up {:.2}x (goal {:.0}x: {})",
            p.median_s,
            p.mb_per_s,
            p.rows_per_s,
            c.speedup,
            c.goal,
            if c.met { "met" } else { "not met" }
        );
        if !c.same_rows {
            eprintln!(
                "warning: the row counts differ (ours vs python): {}",
                c.row_differences.join("; ")
            );
        }
    }
    println!("{}\n{}", md_path.display(), json_path.display());
    Ok(ExitCode::SUCCESS)
}

/// The profile this binary was built with: `debug` (our crates unoptimised, dependencies
/// optimised) or `release`.
fn build_profile() -> &'static str {
    if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    }
}

/// The CPU's model name from /proc/cpuinfo, as the Python script records it.
fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

/// The command line as a report records it: `unbolt` and the arguments, whatever path the
/// binary was started from (a report must not name a directory of the machine it ran on).
fn invocation() -> String {
    std::iter::once("unbolt".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ")
}
