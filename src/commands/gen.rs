//! `unbolt gen`: generate a synthetic camera and/or force dataset under `data/<name>/`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use unbolt_datasets::{
    DEFAULT_FORCE_STEPS, DEFAULT_IMAGE_PX, DEFAULT_ROWS_PER_FILE, Distribution, GenKinds, GenSpec,
    Manifest, SampleKind, SplitFractions,
};
use unbolt_sim::{append_generated, write_dataset};

/// Scene distribution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DistributionArg {
    /// The lab: one ring light beside the camera, few disturbances.
    Lab,
    /// The production line: wide lighting changes, reflections, rust, clutter, more noise.
    Line,
}

/// Which sensors to generate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum KindArg {
    /// Camera images.
    Vision,
    /// Force/torque exploration traces.
    Force,
    /// Both, `--samples` of each.
    Both,
}

/// Arguments of `unbolt gen`.
#[derive(Debug, Args)]
pub struct GenArgs {
    /// Scene distribution.
    #[arg(long, value_enum)]
    distribution: DistributionArg,
    /// Number of samples of each kind.
    #[arg(long)]
    samples: u64,
    /// Dataset directory, e.g. data/lab.
    #[arg(long)]
    out: PathBuf,
    /// Which sensors to generate.
    #[arg(long, value_enum, default_value = "both")]
    kind: KindArg,
    /// Generator seed: the same seed gives byte-identical files.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Split fractions, e.g. train=0.8,val=0.1,test=0.1 (a split left out gets 0).
    #[arg(long, default_value = "train=0.8,val=0.1,test=0.1")]
    split: SplitFractions,
    /// Image side in pixels (96 or 128 are the usual choices).
    #[arg(long, default_value_t = DEFAULT_IMAGE_PX)]
    image_px: u32,
    /// Steps per force trace (100 Hz).
    #[arg(long, default_value_t = DEFAULT_FORCE_STEPS)]
    force_steps: usize,
    /// Rows per Parquet file.
    #[arg(long, default_value_t = DEFAULT_ROWS_PER_FILE)]
    rows_per_file: usize,
    /// Leave out the depth image (RGB-only vision samples, smaller files).
    #[arg(long)]
    no_depth: bool,
    /// Add the samples to an existing dataset instead of creating a new one (continues the
    /// generator indices of this distribution and seed). Without it, a run that was
    /// interrupted is completed by running the same command again.
    #[arg(long)]
    append: bool,
}

/// `unbolt gen`: writes the dataset and prints a JSON summary.
pub fn run(args: &GenArgs) -> Result<ExitCode> {
    let spec = GenSpec {
        distribution: match args.distribution {
            DistributionArg::Lab => Distribution::Lab,
            DistributionArg::Line => Distribution::Line,
        },
        kinds: match args.kind {
            KindArg::Vision => GenKinds::Vision,
            KindArg::Force => GenKinds::Force,
            KindArg::Both => GenKinds::Both,
        },
        samples: args.samples,
        seed: args.seed,
        splits: args.split,
        image_px: args.image_px,
        force_steps: args.force_steps,
        rows_per_file: args.rows_per_file,
        depth: !args.no_depth,
    };
    spec.validate()?;
    let total = spec.samples * spec.kinds.kinds().len() as u64;
    let bar = crate::progress::bar(total, "gen");
    let tick = |n: u64| bar.inc(n);
    let start = Instant::now();
    let manifest = if args.append {
        append_generated(&args.out, &spec, &tick)
    } else {
        write_dataset(&args.out, &spec, &tick)
    }
    .with_context(|| format!("generating {}", args.out.display()))?;
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    print_summary(&args.out, &manifest, total, seconds)?;
    Ok(ExitCode::SUCCESS)
}

fn print_summary(dir: &std::path::Path, m: &Manifest, generated: u64, seconds: f64) -> Result<()> {
    let bytes: u64 = m.files.iter().map(|f| f.bytes).sum();
    let splits = |k| {
        let c = m.split_counts(k);
        serde_json::json!({ "train": c.train, "val": c.val, "test": c.test })
    };
    let summary = serde_json::json!({
        "dataset": dir.display().to_string(),
        "manifest_sha256": m.sha256(),
        "revision": m.revision,
        "files": m.files.len(),
        "bytes": bytes,
        "vision_rows": m.rows(SampleKind::Vision),
        "force_rows": m.rows(SampleKind::Force),
        "vision_splits": splits(SampleKind::Vision),
        "force_splits": splits(SampleKind::Force),
        "generated": generated,
        "seconds": seconds,
        "samples_per_second": generated as f64 / seconds.max(1e-9),
    });
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}
