//! Datasets on disk: `data/<dataset>/{manifest.json, vision-00001.parquet, force-00001.parquet,
//! …}`. Writers add each file atomically and then a new manifest; readers check every file's
//! size, hash, schema and rows against the manifest before handing out a sample.

use std::collections::HashSet;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::RecordBatch;
use rayon::prelude::*;
use unbolt_store::{FileLock, sha256_file, sha256_hex, write_atomic};

use crate::depth::DEPTH_UNIT_M;
use crate::distribution::{Distribution, SampleKind, Split, SplitFractions};
use crate::error::{Error, Result};
use crate::labels::{DEFAULT_FORCE_STEPS, DEFAULT_IMAGE_PX, ForceSample, VisionSample};
use crate::manifest::{GeneratorBlock, GeneratorSettings, Manifest, ManifestFile, SplitCounts};
use crate::table;

/// Rows per Parquet file unless asked otherwise.
pub const DEFAULT_ROWS_PER_FILE: usize = 2000;

/// Which kinds of samples to generate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GenKinds {
    /// Camera images only.
    Vision,
    /// Force traces only.
    Force,
    /// Both, `samples` of each.
    Both,
}

impl GenKinds {
    /// The sample kinds this selects, in a stable order.
    pub fn kinds(self) -> &'static [SampleKind] {
        match self {
            GenKinds::Vision => &[SampleKind::Vision],
            GenKinds::Force => &[SampleKind::Force],
            GenKinds::Both => &[SampleKind::Vision, SampleKind::Force],
        }
    }
}

/// Shortest force trace a dataset holds: the exploration needs this many steps to seat.
pub const MIN_FORCE_STEPS: usize = 60;

/// What to generate: the request a generator (the simulator) fills a dataset from.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GenSpec {
    /// The distribution.
    pub distribution: Distribution,
    /// Vision, force or both.
    pub kinds: GenKinds,
    /// Samples of each kind.
    pub samples: u64,
    /// Generator seed.
    pub seed: u64,
    /// Split fractions.
    pub splits: SplitFractions,
    /// Image side (px).
    pub image_px: u32,
    /// Whether the camera records a depth image beside the colour image (RGB-D).
    pub depth: bool,
    /// Steps per force trace.
    pub force_steps: usize,
    /// Rows per Parquet file.
    pub rows_per_file: usize,
}

impl Default for GenSpec {
    fn default() -> Self {
        Self {
            distribution: Distribution::Lab,
            kinds: GenKinds::Both,
            samples: 1000,
            seed: 0,
            splits: SplitFractions::default(),
            image_px: DEFAULT_IMAGE_PX,
            depth: true,
            force_steps: DEFAULT_FORCE_STEPS,
            rows_per_file: DEFAULT_ROWS_PER_FILE,
        }
    }
}

impl GenSpec {
    /// The settings of this request that shape a sample, for `simulator` (its name and
    /// revision).
    pub fn settings(&self, simulator: &str) -> GeneratorSettings {
        GeneratorSettings {
            simulator: simulator.to_string(),
            image_px: self.image_px,
            depth: self.depth,
            depth_unit_m: self.depth.then_some(DEPTH_UNIT_M),
            force_steps: self.force_steps,
            splits: self.splits,
        }
    }

    /// Checks the request.
    pub fn validate(&self) -> Result<()> {
        self.splits.validate()?;
        let bad = |field: &str, reason: String| {
            Err(Error::InvalidSpec {
                field: field.to_string(),
                reason,
            })
        };
        if self.samples == 0 {
            return bad("samples", "must be at least 1".to_string());
        }
        if !(16..=512).contains(&self.image_px) {
            return bad(
                "image_px",
                format!("must be 16..=512, found {}", self.image_px),
            );
        }
        if !(MIN_FORCE_STEPS..=10_000).contains(&self.force_steps) {
            return bad(
                "force_steps",
                format!(
                    "must be {}..=10000, found {}",
                    MIN_FORCE_STEPS, self.force_steps
                ),
            );
        }
        if !(1..=100_000).contains(&self.rows_per_file) {
            return bad(
                "rows_per_file",
                format!("must be 1..=100000, found {}", self.rows_per_file),
            );
        }
        Ok(())
    }
}

/// A sample type stored in a dataset (vision or force).
pub trait DatasetSample: Clone + Send + Sync + 'static {
    /// The kind of files it lives in.
    const KIND: SampleKind;
    /// Its unique id.
    fn sample_id(&self) -> &str;
    /// Its split.
    fn split(&self) -> Split;
    /// Encodes samples as a record batch (`path` names the file in errors).
    fn to_batch(path: &Path, samples: &[Self]) -> Result<arrow::array::RecordBatch>;
    /// Decodes the rows of a batch; `row0` is its first row in the file.
    fn from_batch(path: &Path, batch: &arrow::array::RecordBatch, row0: usize)
    -> Result<Vec<Self>>;
    /// Checks that the sample can be stored (finite labels and data); the reason if not.
    fn check(&self) -> std::result::Result<(), String>;
}

fn check_finite(
    values: impl IntoIterator<Item = (&'static str, f64)>,
) -> std::result::Result<(), String> {
    for (name, v) in values {
        if !v.is_finite() {
            return Err(format!("`{name}` is {v}"));
        }
    }
    Ok(())
}

impl DatasetSample for VisionSample {
    const KIND: SampleKind = SampleKind::Vision;

    fn sample_id(&self) -> &str {
        &self.sample_id
    }

    fn split(&self) -> Split {
        self.split
    }

    fn to_batch(path: &Path, samples: &[Self]) -> Result<arrow::array::RecordBatch> {
        table::vision_batch(path, samples)
    }

    fn from_batch(
        path: &Path,
        batch: &arrow::array::RecordBatch,
        row0: usize,
    ) -> Result<Vec<Self>> {
        table::vision_rows(path, batch, row0)
    }

    fn check(&self) -> std::result::Result<(), String> {
        let p = &self.labels.pose;
        check_finite([
            ("screw_x_m", p.x_m),
            ("screw_y_m", p.y_m),
            ("screw_z_m", p.z_m),
            ("screw_tilt_x_rad", p.tilt_x_rad),
            ("screw_tilt_y_rad", p.tilt_y_rad),
            ("screw_yaw_rad", p.yaw_rad),
        ])?;
        let l = &self.labels;
        for (name, v) in [
            ("rust_coverage", l.rust_coverage),
            ("obstacle_coverage", l.obstacle_coverage),
            ("alignment_quality", l.alignment_quality),
            ("head_in_frame", l.head_in_frame),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("`{name}` is {v}, expected a fraction in [0, 1]"));
            }
        }
        let expected = self.image.width as usize * self.image.height as usize * 3;
        if self.image.pixels.len() != expected || self.image.width == 0 {
            return Err(format!(
                "image is {}×{} with {} bytes",
                self.image.width,
                self.image.height,
                self.image.pixels.len()
            ));
        }
        if let Some(d) = &self.depth {
            if (d.width, d.height) != (self.image.width, self.image.height)
                || d.pixels.len() != d.width as usize * d.height as usize
            {
                return Err(format!(
                    "depth image is {}×{} with {} values, the image {}×{}",
                    d.width,
                    d.height,
                    d.pixels.len(),
                    self.image.width,
                    self.image.height
                ));
            }
            if !(d.unit_m.is_finite() && d.unit_m > 0.0) {
                return Err(format!("depth unit is {} m", d.unit_m));
            }
        }
        Ok(())
    }
}

impl DatasetSample for ForceSample {
    const KIND: SampleKind = SampleKind::Force;

    fn sample_id(&self) -> &str {
        &self.sample_id
    }

    fn split(&self) -> Split {
        self.split
    }

    fn to_batch(path: &Path, samples: &[Self]) -> Result<arrow::array::RecordBatch> {
        table::force_batch(path, samples)
    }

    fn from_batch(
        path: &Path,
        batch: &arrow::array::RecordBatch,
        row0: usize,
    ) -> Result<Vec<Self>> {
        table::force_rows(path, batch, row0)
    }

    fn check(&self) -> std::result::Result<(), String> {
        let m = &self.labels.misalignment;
        check_finite([
            ("dx_m", m.dx_m),
            ("dy_m", m.dy_m),
            ("dz_m", m.dz_m),
            ("tilt_x_rad", m.tilt_x_rad),
            ("tilt_y_rad", m.tilt_y_rad),
            ("yaw_rad", m.yaw_rad),
        ])?;
        if self.wrench.is_empty() {
            return Err("the wrench trace is empty".to_string());
        }
        if let Some(k) = self.wrench.iter().flatten().position(|v| !v.is_finite()) {
            return Err(format!(
                "wrench step {} channel {} is not finite",
                k / 6,
                k % 6
            ));
        }
        Ok(())
    }
}

fn dataset_name(dir: &Path) -> String {
    dir.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "dataset".to_string())
}

/// The next unused file number of a kind, looking at the manifest and at stray files (left by
/// an interrupted writer) alike.
fn next_file_number(dir: &Path, manifest: &Manifest, kind: SampleKind) -> Result<u64> {
    let prefix = format!("{}-", kind.name());
    let number = |name: &str| -> Option<u64> {
        name.strip_prefix(&prefix)?
            .strip_suffix(".parquet")?
            .parse()
            .ok()
    };
    let mut max = manifest
        .files_of(kind)
        .filter_map(|f| number(&f.path))
        .max()
        .unwrap_or(0);
    for entry in fs::read_dir(dir).map_err(Error::io(dir))? {
        let entry = entry.map_err(Error::io(dir))?;
        if let Some(n) = number(&entry.file_name().to_string_lossy()) {
            max = max.max(n);
        }
    }
    Ok(max + 1)
}

fn split_counts<S: DatasetSample>(samples: &[S]) -> SplitCounts {
    let mut c = SplitCounts::default();
    for s in samples {
        match s.split() {
            Split::Train => c.train += 1,
            Split::Val => c.val += 1,
            Split::Test => c.test += 1,
        }
    }
    c
}

/// Writes one file of samples and returns its manifest entry (the manifest is not touched).
fn write_file<S: DatasetSample>(
    dir: &Path,
    number: u64,
    samples: &[S],
    source: &str,
    source_runs: &[String],
    generator: Option<GeneratorBlock>,
) -> Result<ManifestFile> {
    let name = format!("{}-{number:05}.parquet", S::KIND.name());
    let path = dir.join(&name);
    for (row, s) in samples.iter().enumerate() {
        s.check().map_err(|reason| Error::BadRow {
            path: path.clone(),
            row,
            sample_id: s.sample_id().to_string(),
            reason,
        })?;
    }
    let batch = S::to_batch(&path, samples)?;
    let bytes = table::parquet_bytes(&path, S::KIND, &batch)?;
    write_atomic(&path, &bytes)?;
    tracing::debug!(file = %path.display(), rows = samples.len(), bytes = bytes.len(), "wrote");
    Ok(ManifestFile {
        path: name,
        kind: S::KIND,
        rows: samples.len() as u64,
        bytes: bytes.len() as u64,
        sha256: sha256_hex(&bytes),
        source: source.to_string(),
        source_runs: source_runs.to_vec(),
        splits: split_counts(samples),
        generator,
    })
}

/// Removes what an interrupted writer left in `dir` (the caller holds the dataset's lock, so
/// no writer is alive): temporary files of atomic writes (`.<name>.<pid>.<n>.tmp`) and data
/// files written but never committed to the manifest. Readers never see either, and a
/// writer that resumes then writes the file names an uninterrupted one would.
fn remove_leftovers(dir: &Path, manifest: &Manifest) -> Result<()> {
    let listed: HashSet<&str> = manifest.files.iter().map(|f| f.path.as_str()).collect();
    let is_data_file = |name: &str| {
        [SampleKind::Vision, SampleKind::Force].iter().any(|k| {
            name.strip_prefix(k.name())
                .and_then(|rest| rest.strip_prefix('-'))
                .and_then(|rest| rest.strip_suffix(".parquet"))
                .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
        })
    };
    for entry in fs::read_dir(dir).map_err(Error::io(dir))? {
        let entry = entry.map_err(Error::io(dir))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if entry.file_type().is_ok_and(|t| t.is_dir()) {
            remove_temporaries(&entry.path())?;
            continue;
        }
        if is_temporary(&name) || (is_data_file(&name) && !listed.contains(name.as_str())) {
            let path = entry.path();
            fs::remove_file(&path).map_err(Error::io(&path))?;
            tracing::info!(file = %path.display(), "removed what an interrupted writer left");
        }
    }
    Ok(())
}

/// A temporary file of `write_atomic`.
fn is_temporary(name: &str) -> bool {
    name.starts_with('.') && name.ends_with(".tmp")
}

/// Removes the temporary files a killed writer left in `dir` (a subdirectory of the dataset
/// that writers fill under the dataset's lock, such as a pool's `provenance/`), recursively.
/// (Found by the relabel crash test: a provenance file's temporary outlived the rerun.)
fn remove_temporaries(dir: &Path) -> Result<()> {
    for entry in fs::read_dir(dir).map_err(Error::io(dir))? {
        let entry = entry.map_err(Error::io(dir))?;
        let path = entry.path();
        if entry.file_type().is_ok_and(|t| t.is_dir()) {
            remove_temporaries(&path)?;
        } else if is_temporary(&entry.file_name().to_string_lossy()) {
            fs::remove_file(&path).map_err(Error::io(&path))?;
            tracing::info!(file = %path.display(), "removed what an interrupted writer left");
        }
    }
    Ok(())
}

/// Fills a dataset directory from a generation request: implemented by the simulator, so
/// that crates reading datasets need not depend on it.
pub trait Generator: Sync {
    /// Generates a new dataset in `dir` (which must not hold one yet); `progress` is called
    /// with the number of samples finished since its last call.
    fn generate(
        &self,
        dir: &Path,
        spec: &GenSpec,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<Manifest>;
}

/// Adds files to a dataset while holding its lock (`<dir>/.lock`, an OS advisory lock that a
/// killed writer releases): each file is written atomically, and [`DatasetWriter::commit`]
/// writes the manifest that makes them part of the dataset. An interrupted writer leaves the
/// last committed manifest, a valid dataset.
#[derive(Debug)]
pub struct DatasetWriter {
    dir: PathBuf,
    manifest: Manifest,
    _lock: FileLock,
}

impl DatasetWriter {
    /// Starts a new dataset in `dir`, which must not hold one yet.
    pub fn create(dir: &Path) -> Result<Self> {
        let writer = Self::lock(dir)?;
        if Manifest::exists(dir) {
            return Err(Error::Exists {
                path: dir.to_path_buf(),
            });
        }
        writer.with_manifest(Manifest::new(dataset_name(dir)))
    }

    /// Opens the dataset in `dir` to add files to it.
    pub fn append(dir: &Path) -> Result<Self> {
        let writer = Self::lock(dir)?;
        let manifest = Manifest::read(dir)?;
        writer.with_manifest(manifest)
    }

    /// Opens the dataset in `dir`, or starts one if there is none.
    pub fn open_or_create(dir: &Path) -> Result<Self> {
        let writer = Self::lock(dir)?;
        let manifest = if Manifest::exists(dir) {
            Manifest::read(dir)?
        } else {
            Manifest::new(dataset_name(dir))
        };
        writer.with_manifest(manifest)
    }

    fn lock(dir: &Path) -> Result<Self> {
        fs::create_dir_all(dir).map_err(Error::io(dir))?;
        let lock = FileLock::try_acquire(dir.join(".lock"), "writing this dataset")?;
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest: Manifest::new(String::new()),
            _lock: lock,
        })
    }

    fn with_manifest(mut self, manifest: Manifest) -> Result<Self> {
        remove_leftovers(&self.dir, &manifest)?;
        self.manifest = manifest;
        Ok(self)
    }

    /// The dataset directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The manifest as it will be committed.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Records the settings generated files are about to be written with: a dataset that has
    /// settings must have these ([`Error::SettingsMismatch`] names the first that differs), one
    /// with generated files but no settings (a manifest from before format version 2) is
    /// refused ([`Error::NoSettings`]).
    pub fn use_settings(&mut self, settings: GeneratorSettings) -> Result<()> {
        let path = Manifest::path(&self.dir);
        match &self.manifest.generator_settings {
            Some(recorded) => {
                if let Some((field, recorded, requested)) = recorded.first_difference(&settings) {
                    return Err(Error::SettingsMismatch {
                        path,
                        field: field.to_string(),
                        recorded,
                        requested,
                    });
                }
            }
            None if self.manifest.files.iter().any(|f| f.generator.is_some()) => {
                return Err(Error::NoSettings { path });
            }
            None => self.manifest.generator_settings = Some(settings),
        }
        Ok(())
    }

    /// Writes `samples` as the next file of their kind (not yet in the manifest).
    pub fn write_file<S: DatasetSample>(
        &mut self,
        samples: &[S],
        source: &str,
        source_runs: &[String],
        generator: Option<GeneratorBlock>,
    ) -> Result<()> {
        let number = next_file_number(&self.dir, &self.manifest, S::KIND)?;
        let entry = write_file(&self.dir, number, samples, source, source_runs, generator)?;
        self.manifest.files.push(entry);
        Ok(())
    }

    /// Writes the manifest with every file written so far, as a new revision.
    pub fn commit(&mut self) -> Result<()> {
        self.manifest.revision += 1;
        self.manifest.write(&self.dir)
    }

    /// The committed manifest.
    pub fn finish(self) -> Manifest {
        self.manifest
    }
}

/// Appends samples that did not come from the generator (relabelled samples, recorded runs)
/// as new files plus a new manifest; creates the dataset if `dir` holds none.
pub fn append_samples<S: DatasetSample>(
    dir: &Path,
    samples: &[S],
    source: &str,
    source_runs: &[String],
    rows_per_file: usize,
) -> Result<Manifest> {
    if samples.is_empty() {
        return Err(Error::InvalidSpec {
            field: "samples".to_string(),
            reason: "nothing to append".to_string(),
        });
    }
    let mut writer = DatasetWriter::open_or_create(dir)?;
    for chunk in samples.chunks(rows_per_file.max(1)) {
        writer.write_file(chunk, source, source_runs, None)?;
    }
    writer.commit()?;
    Ok(writer.finish())
}

/// Checks one file against its manifest entry: size (a truncated file), then content hash.
fn verify_file(dir: &Path, entry: &ManifestFile) -> Result<PathBuf> {
    let path = dir.join(&entry.path);
    let len = fs::metadata(&path).map_err(Error::io(&path))?.len();
    if len != entry.bytes {
        return Err(Error::Corrupt {
            path,
            reason: format!(
                "{} bytes on disk, the manifest records {}{}",
                len,
                entry.bytes,
                if len < entry.bytes {
                    " (truncated)"
                } else {
                    ""
                }
            ),
        });
    }
    let found = sha256_file(&path)?;
    if found != entry.sha256 {
        return Err(Error::HashMismatch {
            path,
            expected: entry.sha256.clone(),
            found,
        });
    }
    Ok(path)
}

/// Checks every file of a dataset (size, hash, kind, schema, row count) without decoding the
/// samples; returns the manifest.
pub fn verify_dataset(dir: &Path) -> Result<Manifest> {
    let manifest = Manifest::read(dir)?;
    manifest.files.par_iter().try_for_each(|entry| {
        let path = verify_file(dir, entry)?;
        let batches = table::read_batches(&path, entry.kind)?;
        let rows: u64 = batches.iter().map(|b| b.num_rows() as u64).sum();
        if rows != entry.rows {
            return Err(Error::RowCount {
                path,
                expected: entry.rows,
                found: rows,
            });
        }
        Ok(())
    })?;
    Ok(manifest)
}

fn load_file<S: DatasetSample>(dir: &Path, entry: &ManifestFile) -> Result<Vec<S>> {
    let path = verify_file(dir, entry)?;
    let batches = table::read_batches(&path, S::KIND)?;
    // Sized by what the file holds, not by the manifest's claim (a damaged manifest's row
    // count would be an allocation failure before the row-count check could name the file).
    let mut samples = Vec::with_capacity(batches.iter().map(RecordBatch::num_rows).sum());
    for batch in &batches {
        let row0 = samples.len();
        samples.extend(S::from_batch(&path, batch, row0)?);
    }
    if samples.len() as u64 != entry.rows {
        return Err(Error::RowCount {
            path,
            expected: entry.rows,
            found: samples.len() as u64,
        });
    }
    let counts = split_counts(&samples);
    if counts != entry.splits {
        return Err(Error::Corrupt {
            path,
            reason: format!(
                "split counts {counts:?} differ from the manifest's {:?}",
                entry.splits
            ),
        });
    }
    Ok(samples)
}

struct Loaded<S> {
    dir: Option<PathBuf>,
    manifest: Manifest,
    manifest_sha256: String,
    samples: Vec<S>,
}

/// The samples of one kind of a dataset, fully checked and decoded in memory, or a view of
/// some of them (a split, a filter, the first n). Views share the samples; cloning is cheap.
pub struct SampleSet<S> {
    data: Arc<Loaded<S>>,
    view: Arc<[usize]>,
}

impl<S> Clone for SampleSet<S> {
    fn clone(&self) -> Self {
        Self {
            data: Arc::clone(&self.data),
            view: Arc::clone(&self.view),
        }
    }
}

impl<S> std::fmt::Debug for SampleSet<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SampleSet")
            .field("dir", &self.data.dir)
            .field("len", &self.view.len())
            .field("manifest_sha256", &self.data.manifest_sha256)
            .finish()
    }
}

/// The vision samples of a dataset.
pub type VisionDataset = SampleSet<VisionSample>;
/// The force samples of a dataset.
pub type ForceDataset = SampleSet<ForceSample>;

impl<S: DatasetSample> SampleSet<S> {
    /// Opens the samples of this kind in `dir`: every file is checked against the manifest
    /// (size, SHA-256, kind, schema, rows, splits) and every row is decoded and validated; the
    /// first problem is an error naming the file (and row).
    pub fn open(dir: &Path) -> Result<Self> {
        let manifest = Manifest::read(dir)?;
        let entries: Vec<&ManifestFile> = manifest.files_of(S::KIND).collect();
        if entries.is_empty() {
            return Err(Error::NoSuchKind {
                path: dir.to_path_buf(),
                kind: S::KIND.name().to_string(),
            });
        }
        let parts: Vec<Vec<S>> = entries
            .par_iter()
            .map(|e| load_file::<S>(dir, e))
            .collect::<Result<_>>()?;
        let samples: Vec<S> = parts.into_iter().flatten().collect();
        let mut ids = HashSet::with_capacity(samples.len());
        for s in &samples {
            if !ids.insert(s.sample_id()) {
                return Err(Error::Corrupt {
                    path: Manifest::path(dir),
                    reason: format!("sample id `{}` appears twice", s.sample_id()),
                });
            }
        }
        tracing::debug!(dataset = %dir.display(), kind = %S::KIND, rows = samples.len(), "opened");
        let manifest_sha256 = manifest.sha256();
        Ok(Self::from_loaded(Loaded {
            dir: Some(dir.to_path_buf()),
            manifest,
            manifest_sha256,
            samples,
        }))
    }

    /// A set over samples held in memory (no files; the manifest is empty).
    pub fn from_samples(samples: Vec<S>) -> Self {
        let manifest = Manifest::new("in-memory");
        let manifest_sha256 = manifest.sha256();
        Self::from_loaded(Loaded {
            dir: None,
            manifest,
            manifest_sha256,
            samples,
        })
    }

    fn from_loaded(data: Loaded<S>) -> Self {
        let view: Arc<[usize]> = (0..data.samples.len()).collect();
        Self {
            data: Arc::new(data),
            view,
        }
    }

    fn with_view(&self, view: Vec<usize>) -> Self {
        Self {
            data: Arc::clone(&self.data),
            view: view.into(),
        }
    }

    /// Number of samples in this view.
    pub fn len(&self) -> usize {
        self.view.len()
    }

    /// Whether the view is empty.
    pub fn is_empty(&self) -> bool {
        self.view.is_empty()
    }

    /// Sample `i` of the view, borrowed.
    pub fn sample(&self, i: usize) -> Option<&S> {
        self.view.get(i).map(|&k| &self.data.samples[k])
    }

    /// Sample `i` of the view, cloned (the shape a burn `Dataset::get` returns).
    pub fn get(&self, i: usize) -> Option<S> {
        self.sample(i).cloned()
    }

    /// The samples of the view, in order.
    pub fn iter(&self) -> impl Iterator<Item = &S> + '_ {
        self.view.iter().map(|&k| &self.data.samples[k])
    }

    /// The samples of one split.
    pub fn split(&self, split: Split) -> Self {
        self.filter(|s| s.split() == split)
    }

    /// The samples for which `keep` is true.
    pub fn filter(&self, keep: impl Fn(&S) -> bool) -> Self {
        let view = self
            .view
            .iter()
            .copied()
            .filter(|&k| keep(&self.data.samples[k]))
            .collect();
        self.with_view(view)
    }

    /// The first `n` samples of the view (all if fewer): training-set sizes of a sweep.
    pub fn take(&self, n: usize) -> Self {
        self.with_view(self.view.iter().copied().take(n).collect())
    }

    /// The samples at `indices` of the view (indices past the end are skipped).
    pub fn subset(&self, indices: &[usize]) -> Self {
        self.with_view(
            indices
                .iter()
                .filter_map(|&i| self.view.get(i).copied())
                .collect(),
        )
    }

    /// The manifest the samples were read with.
    pub fn manifest(&self) -> &Manifest {
        &self.data.manifest
    }

    /// SHA-256 of the manifest: what a model card records as its training data.
    pub fn manifest_sha256(&self) -> &str {
        &self.data.manifest_sha256
    }

    /// The dataset directory (`None` for in-memory sets).
    pub fn dir(&self) -> Option<&Path> {
        self.data.dir.as_deref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_writer_removes_what_an_interrupted_writer_left() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let mut m = Manifest::new("set");
        m.files.push(ManifestFile {
            path: "force-00001.parquet".to_string(),
            kind: SampleKind::Force,
            rows: 0,
            bytes: 4,
            sha256: "0".repeat(64),
            source: "relabel".to_string(),
            source_runs: vec![],
            splits: SplitCounts::default(),
            generator: None,
        });
        m.write(dir).unwrap();
        for name in [
            "force-00001.parquet",
            "force-00002.parquet",
            "vision-00007.parquet",
            ".force-00003.parquet.41.0.tmp",
            ".manifest.json.41.1.tmp",
            "notes.txt",
            "force-final.parquet",
        ] {
            fs::write(dir.join(name), b"data").unwrap();
        }
        // A subdirectory filled under the dataset's lock (a pool's provenance): its
        // temporaries go, its files stay.
        fs::create_dir_all(dir.join("provenance")).unwrap();
        fs::write(dir.join("provenance/provenance-0001.parquet"), b"p").unwrap();
        fs::write(
            dir.join("provenance/.provenance-0002.parquet.41.2.tmp"),
            b"p",
        )
        .unwrap();
        let writer = DatasetWriter::open_or_create(dir).unwrap();
        let provenance: Vec<String> = fs::read_dir(dir.join("provenance"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(provenance, ["provenance-0001.parquet"]);
        let mut left: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                ".lock",
                "force-00001.parquet",
                "force-final.parquet",
                "manifest.json",
                "notes.txt",
                "provenance"
            ]
        );
        assert_eq!(
            next_file_number(dir, writer.manifest(), SampleKind::Force).unwrap(),
            2
        );
    }
}
