//! Dataset generation for `unbolt gen`: samples drawn and rendered in parallel, written through
//! [`DatasetWriter`] one file at a time, the manifest rewritten after every file so an
//! interrupted run leaves a valid, smaller dataset that the same request run again completes
//! ([`write_dataset`]).

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;
use unbolt_datasets::{
    DatasetWriter, Error, ForceSample, GenSpec, Generator, GeneratorBlock, Manifest, Result,
    SampleKind, VisionSample,
};

use crate::camera::generate_vision_spec;
use crate::force::generate_force_with;

/// The simulator as a dataset [`Generator`].
#[derive(Debug, Clone, Copy, Default)]
pub struct Simulator;

impl Generator for Simulator {
    fn generate(
        &self,
        dir: &Path,
        spec: &GenSpec,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Manifest> {
        write_dataset(dir, spec, progress)
    }
}

/// Generates a new dataset in `dir`. `progress` is called with the number of samples
/// finished since its last call.
///
/// A dataset already in `dir` is refused ([`unbolt_datasets::Error::Exists`]) unless it is
/// what an interrupted run of the same request left: the first files this request writes,
/// made with its settings. Then the run resumes after them, and ends with the files and
/// manifest an uninterrupted run writes; a finished dataset comes back unchanged.
pub fn write_dataset(
    dir: &Path,
    spec: &GenSpec,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Manifest> {
    spec.validate()?;
    let mut writer = DatasetWriter::open_or_create(dir)?;
    let plan = plan(spec);
    let done = committed_prefix(writer.manifest(), spec, &plan).ok_or_else(|| Error::Exists {
        path: dir.to_path_buf(),
    })?;
    if done > 0 {
        tracing::info!(
            dataset = %dir.display(),
            files = done,
            of = plan.len(),
            "resuming an interrupted generation"
        );
    }
    generate_blocks(&mut writer, spec, &plan[done..], progress)?;
    Ok(writer.finish())
}

/// The files a request writes into a new dataset, in order: its kinds one after the other,
/// each cut into blocks of `rows_per_file` generator indices from 0.
fn plan(spec: &GenSpec) -> Vec<(SampleKind, GeneratorBlock)> {
    let mut blocks = Vec::new();
    for &kind in spec.kinds.kinds() {
        let mut start = 0;
        while start < spec.samples {
            let count = (spec.samples - start).min(spec.rows_per_file as u64);
            blocks.push((
                kind,
                GeneratorBlock {
                    distribution: spec.distribution,
                    seed: spec.seed,
                    first_index: start,
                    count,
                },
            ));
            start += count;
        }
    }
    blocks
}

/// How many blocks of `plan` the manifest already holds, when its files are exactly the first
/// blocks of the plan (names, kinds, blocks, source) made with the request's settings; `None`
/// when it holds anything else (another request's dataset).
fn committed_prefix(
    manifest: &Manifest,
    spec: &GenSpec,
    plan: &[(SampleKind, GeneratorBlock)],
) -> Option<usize> {
    if manifest.files.is_empty() {
        return Some(0);
    }
    if manifest.generator_settings.as_ref() != Some(&spec.settings(SIMULATOR_REVISION))
        || manifest.files.len() > plan.len()
    {
        return None;
    }
    let source = spec.distribution.source();
    let mut number = std::collections::HashMap::new();
    for (file, (kind, block)) in manifest.files.iter().zip(plan) {
        let n = number.entry(*kind).or_insert(0u64);
        *n += 1;
        let name = format!("{}-{:05}.parquet", kind.name(), n);
        if file.kind != *kind
            || file.generator.as_ref() != Some(block)
            || file.path != name
            || file.source != source
            || !file.source_runs.is_empty()
        {
            return None;
        }
    }
    Some(manifest.files.len())
}

/// Appends `spec.samples` newly generated samples of each kind to an existing dataset,
/// continuing the generator indices of `spec.distribution` and `spec.seed` where the dataset
/// left off.
pub fn append_generated(
    dir: &Path,
    spec: &GenSpec,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Manifest> {
    spec.validate()?;
    let mut writer = DatasetWriter::append(dir)?;
    generate_into(&mut writer, spec, progress)?;
    Ok(writer.finish())
}

/// The simulator's name and revision, recorded in every manifest it writes: bumped whenever
/// what it renders or simulates for the same parameters changes, so that `--append` does not
/// mix samples of two revisions. Revision 2: the head turns by its yaw once, RGB-D, the seated
/// phase in the contact model, a fixed lever arm per sleeve.
pub const SIMULATOR_REVISION: &str = "unbolt-sim/2";

/// Appends `spec.samples` of each kind after the indices the dataset already used.
fn generate_into(
    writer: &mut DatasetWriter,
    spec: &GenSpec,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<()> {
    let mut blocks = Vec::new();
    for &kind in spec.kinds.kinds() {
        let first = writer
            .manifest()
            .next_index(kind, spec.distribution, spec.seed);
        let end = first.saturating_add(spec.samples);
        let mut start = first;
        while start < end {
            let count = (end - start).min(spec.rows_per_file as u64);
            blocks.push((
                kind,
                GeneratorBlock {
                    distribution: spec.distribution,
                    seed: spec.seed,
                    first_index: start,
                    count,
                },
            ));
            start += count;
        }
    }
    generate_blocks(writer, spec, &blocks, progress)
}

/// Generates and commits `blocks`, one file and one manifest revision each.
fn generate_blocks(
    writer: &mut DatasetWriter,
    spec: &GenSpec,
    blocks: &[(SampleKind, GeneratorBlock)],
    progress: &(dyn Fn(u64) + Sync),
) -> Result<()> {
    writer.use_settings(spec.settings(SIMULATOR_REVISION))?;
    let source = spec.distribution.source();
    for &(kind, block) in blocks {
        let (start, count) = (block.first_index, block.count);
        let done = AtomicU64::new(0);
        let tick = || {
            // Report in small batches so a progress bar does not become the bottleneck.
            if done.fetch_add(1, Ordering::Relaxed) % 16 == 15 {
                progress(16);
            }
        };
        match kind {
            SampleKind::Vision => {
                let samples: Vec<VisionSample> = (start..start + count)
                    .into_par_iter()
                    .map(|i| {
                        let s = generate_vision_spec(spec, i);
                        tick();
                        s
                    })
                    .collect();
                writer.write_file(&samples, &source, &[], Some(block))?;
            }
            SampleKind::Force => {
                let samples: Vec<ForceSample> = (start..start + count)
                    .into_par_iter()
                    .map(|i| {
                        let s = generate_force_with(
                            spec.distribution,
                            spec.seed,
                            i,
                            spec.force_steps,
                            &spec.splits,
                        );
                        tick();
                        s
                    })
                    .collect();
                writer.write_file(&samples, &source, &[], Some(block))?;
            }
        }
        progress(done.load(Ordering::Relaxed) % 16);
        writer.commit()?;
    }
    tracing::info!(
        dataset = %writer.dir().display(),
        vision = writer.manifest().rows(SampleKind::Vision),
        force = writer.manifest().rows(SampleKind::Force),
        "dataset written"
    );
    Ok(())
}
