//! The pool table: open or create it, append episodes under optimistic concurrency, read a
//! pinned version.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, AsArray, Int64Array, RecordBatch, StringArray, new_null_array,
};
use arrow::compute::{concat, filter_record_batch};
use arrow::datatypes::DataType;
use delta_kernel::committer::FileSystemCommitter;
use delta_kernel::engine::arrow_data::ArrowEngineData;
use delta_kernel::object_store::{DynObjectStore, ObjectStoreExt as _};
use delta_kernel::scan::state::ScanFile;
use delta_kernel::schema::SchemaRef as KernelSchemaRef;
use delta_kernel::transaction::create_table::create_table;
use delta_kernel::transaction::{CommitResult, UpdateTableOperation};
use delta_kernel::{Engine, EngineData, Snapshot, SnapshotRef};
use delta_kernel_default_engine::executor::tokio::TokioBackgroundExecutor;
use delta_kernel_default_engine::{DefaultEngine, DefaultEngineBuilder};
use sha2::{Digest, Sha256};
use unbolt_datasets::{DatasetSample, ForceSample, SampleKind, Split, VisionSample};
use unbolt_store::Producer;
use url::Url;

use crate::columns::{EPISODE_KIND, arrow_schema, from_struct, kernel_schema, to_struct};
use crate::error::{Error, Result};
use crate::location::parse_location;
use crate::rows::{AppendOutcome, EpisodeRows, PinnedRead, SampleProvenance};

/// How many times an append re-reads the table after another writer committed first.
const MAX_COMMIT_ATTEMPTS: usize = 64;

/// The object store of `url`: `file://` is the local file system; `s3://` is configured from
/// the standard `AWS_*` environment variables (`AWS_REGION`, `AWS_ACCESS_KEY_ID`,
/// `AWS_SECRET_ACCESS_KEY`, `AWS_ENDPOINT_URL`, `AWS_ALLOW_HTTP`, ...); other schemes go to
/// the object store's own URL parser.
fn store_for(url: &Url) -> Result<Arc<DynObjectStore>> {
    let bad = |reason: String| Error::Location {
        location: url.to_string(),
        reason,
    };
    match url.scheme() {
        "file" => Ok(Arc::new(
            delta_kernel::object_store::local::LocalFileSystem::new(),
        )),
        "s3" | "s3a" => {
            let store = delta_kernel::object_store::aws::AmazonS3Builder::from_env()
                .with_url(url.as_str())
                .build()
                .map_err(|e| bad(e.to_string()))?;
            Ok(Arc::new(store))
        }
        _ => {
            let (store, _) =
                delta_kernel::object_store::parse_url(url).map_err(|e| bad(e.to_string()))?;
            Ok(Arc::from(store))
        }
    }
}

/// The pool's Delta table.
pub struct PoolTable {
    url: Url,
    store: Arc<DynObjectStore>,
    engine: Arc<DefaultEngine<TokioBackgroundExecutor>>,
}

impl std::fmt::Debug for PoolTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoolTable").field("url", &self.url).finish()
    }
}

impl PoolTable {
    fn connect(url: Url) -> Result<Self> {
        let store = store_for(&url)?;
        let executor = Arc::new(TokioBackgroundExecutor::new());
        let engine = DefaultEngineBuilder::new(store.clone())
            .with_task_executor(executor)
            .build();
        Ok(Self {
            url,
            store,
            engine: Arc::new(engine),
        })
    }

    /// Opens an existing table (a pinned `@v<version>` suffix is ignored here).
    pub fn open(location: &str) -> Result<Self> {
        let (url, _) = parse_location(location)?;
        let table = Self::connect(url)?;
        table.snapshot(None)?;
        Ok(table)
    }

    /// Opens the table, creating it when there is none. Two writers creating it at once both
    /// end up with the one that committed version 0.
    pub fn open_or_create(location: &str) -> Result<Self> {
        let (url, _) = parse_location(location)?;
        let table = Self::connect(url)?;
        // A local directory without a log has no table: not asked (the kernel logs the miss
        // as an error).
        let absent = table.url.scheme() == "file"
            && table
                .url
                .to_file_path()
                .is_ok_and(|p| !p.join("_delta_log").is_dir());
        if !absent && table.snapshot(None).is_ok() {
            table.check_schema()?;
            return Ok(table);
        }
        if table.url.scheme() == "file"
            && let Ok(dir) = table.url.to_file_path()
        {
            std::fs::create_dir_all(&dir).map_err(|e| Error::Location {
                location: table.url.to_string(),
                reason: e.to_string(),
            })?;
        }
        let schema: KernelSchemaRef = Arc::new(kernel_schema().map_err(|reason| Error::Table {
            location: table.url.to_string(),
            reason,
        })?);
        let created = create_table(table.url.as_str(), schema, engine_info(), false)
            .build(table.engine.as_ref(), Box::new(FileSystemCommitter::new()))
            .and_then(|txn| txn.commit(table.engine.as_ref()));
        // Lost to another writer creating it at once, or failed: either way it must open now
        // (the snapshot's error says why not).
        if !matches!(created, Ok(CommitResult::Committed(_))) {
            tracing::debug!(table = %table.url, "the table was not created by this writer");
        }
        table.snapshot(None)?;
        table.check_schema()?;
        Ok(table)
    }

    /// The table's URL.
    pub fn url(&self) -> &Url {
        &self.url
    }

    fn kernel_err(&self, action: &str) -> impl FnOnce(delta_kernel::KernelError) -> Error + '_ {
        let action = action.to_string();
        move |source| Error::Delta {
            location: self.url.to_string(),
            action,
            source: Box::new(source),
        }
    }

    fn table_err(&self, reason: impl Into<String>) -> Error {
        Error::Table {
            location: self.url.to_string(),
            reason: reason.into(),
        }
    }

    fn snapshot(&self, version: Option<u64>) -> Result<SnapshotRef> {
        let mut builder = Snapshot::builder_for(self.url.as_str());
        if let Some(v) = version {
            builder = builder.at_version(v);
        }
        builder
            .build(self.engine.as_ref())
            .map_err(self.kernel_err(&match version {
                Some(v) => format!("reading version {v}"),
                None => "reading the latest version".to_string(),
            }))
    }

    fn check_schema(&self) -> Result<()> {
        let expected = kernel_schema().map_err(|r| self.table_err(r))?;
        let found = self.snapshot(None)?.schema();
        if found.as_ref() != &expected {
            return Err(
                self.table_err("is a Delta table, but not one the pool wrote (its schema differs)")
            );
        }
        Ok(())
    }

    /// The latest version.
    pub fn latest_version(&self) -> Result<u64> {
        Ok(self.snapshot(None)?.version())
    }

    /// The batches of `columns` at `snapshot`.
    fn scan(&self, snapshot: &SnapshotRef, columns: &[&str]) -> Result<Vec<RecordBatch>> {
        let schema = snapshot
            .schema()
            .project(columns)
            .map_err(self.kernel_err("projecting the scan"))?;
        let scan = snapshot
            .clone()
            .scan_builder()
            .with_schema(schema)
            .build()
            .map_err(self.kernel_err("planning the scan"))?;
        let engine: Arc<dyn Engine> = self.engine.clone();
        let mut out = Vec::new();
        for data in scan.execute(engine).map_err(self.kernel_err("scanning"))? {
            let data = data.map_err(self.kernel_err("reading a data file"))?;
            let arrow = ArrowEngineData::try_from_engine_data(data)
                .map_err(self.kernel_err("reading a data file"))?;
            out.push(RecordBatch::from(*arrow));
        }
        Ok(out)
    }

    fn string_column<'b>(&self, batch: &'b RecordBatch, name: &str) -> Result<&'b StringArray> {
        batch
            .column_by_name(name)
            .and_then(|c| c.as_string_opt::<i32>())
            .ok_or_else(|| self.table_err(format!("column `{name}` is missing or not text")))
    }

    fn rows_of_kind(&self, batch: &RecordBatch, kind: &str) -> Result<RecordBatch> {
        let kinds = self.string_column(batch, "kind")?;
        let mask: arrow::array::BooleanArray =
            kinds.iter().map(|k| Some(k == Some(kind))).collect();
        filter_record_batch(batch, &mask).map_err(|e| self.table_err(e.to_string()))
    }

    fn episodes_at(&self, snapshot: &SnapshotRef) -> Result<BTreeSet<String>> {
        let mut out = BTreeSet::new();
        for batch in self.scan(snapshot, &["kind", "episode_sha256"])? {
            let rows = self.rows_of_kind(&batch, EPISODE_KIND)?;
            out.extend(
                self.string_column(&rows, "episode_sha256")?
                    .iter()
                    .flatten()
                    .map(str::to_string),
            );
        }
        Ok(out)
    }

    /// The SHA-256 of every episode consumed by `version` (default: the latest).
    pub fn episodes(&self, version: Option<u64>) -> Result<BTreeSet<String>> {
        self.episodes_at(&self.snapshot(version)?)
    }

    /// Rows per (kind, split) at `version` (default: the latest); `episode` rows under split
    /// `-`.
    pub fn row_counts(&self, version: Option<u64>) -> Result<BTreeMap<(String, String), u64>> {
        let snapshot = self.snapshot(version)?;
        let mut out = BTreeMap::new();
        for batch in self.scan(&snapshot, &["kind", "split"])? {
            let kinds = self.string_column(&batch, "kind")?;
            let splits = self.string_column(&batch, "split")?;
            for (k, s) in kinds.iter().zip(splits.iter()) {
                let key = (
                    k.unwrap_or_default().to_string(),
                    s.unwrap_or("-").to_string(),
                );
                *out.entry(key).or_insert(0) += 1;
            }
        }
        Ok(out)
    }

    /// Training rows of `kind` at the latest version.
    pub fn train_rows(&self, kind: SampleKind) -> Result<u64> {
        let counts = self.row_counts(None)?;
        Ok(counts
            .get(&(kind.name().to_string(), Split::Train.name().to_string()))
            .copied()
            .unwrap_or(0))
    }

    /// SHA-256 of the data files of `snapshot`.
    fn content_sha256(&self, snapshot: &SnapshotRef) -> Result<String> {
        fn collect(files: &mut Vec<(String, i64)>, file: ScanFile) {
            files.push((file.path, file.size));
        }
        let scan = snapshot
            .clone()
            .scan_builder()
            .build()
            .map_err(self.kernel_err("planning the scan"))?;
        let mut files = Vec::new();
        for meta in scan
            .scan_metadata(self.engine.as_ref())
            .map_err(self.kernel_err("listing the data files"))?
        {
            let meta = meta.map_err(self.kernel_err("listing the data files"))?;
            files = meta
                .visit_scan_files(files, collect)
                .map_err(self.kernel_err("listing the data files"))?;
        }
        files.sort();
        let mut hash = Sha256::new();
        for (path, size) in files {
            hash.update(format!("{path}\t{size}\n").as_bytes());
        }
        Ok(hash.finalize().iter().map(|b| format!("{b:02x}")).collect())
    }

    /// The samples of `S`'s kind at `version` (default: the latest), by sample id.
    pub fn read<S: DatasetSample>(&self, version: Option<u64>) -> Result<PinnedRead<S>> {
        let snapshot = self.snapshot(version)?;
        let kind = S::KIND.name();
        let mut samples = Vec::new();
        let location = std::path::PathBuf::from(self.url.as_str());
        for batch in self.scan(&snapshot, &["kind", kind])? {
            let rows = self.rows_of_kind(&batch, kind)?;
            if rows.num_rows() == 0 {
                continue;
            }
            let column = rows
                .column_by_name(kind)
                .and_then(|c| c.as_struct_opt())
                .ok_or_else(|| self.table_err(format!("column `{kind}` is not a struct")))?;
            let batch = from_struct(column, S::KIND).map_err(|r| self.table_err(r))?;
            samples.extend(S::from_batch(&location, &batch, 0)?);
        }
        samples.sort_by(|a, b| a.sample_id().cmp(b.sample_id()));
        if let Some(w) = samples
            .windows(2)
            .find(|w| w[0].sample_id() == w[1].sample_id())
        {
            return Err(self.table_err(format!(
                "sample `{}` is in the table twice",
                w[0].sample_id()
            )));
        }
        let version = snapshot.version();
        Ok(PinnedRead {
            samples,
            version,
            reference: format!("{}@v{version}", self.url),
            content_sha256: self.content_sha256(&snapshot)?,
        })
    }

    /// One episode's rows as a record batch in the table's Arrow schema.
    fn episode_batch(&self, episode: &EpisodeRows) -> Result<RecordBatch> {
        let schema = arrow_schema().map_err(|r| self.table_err(r))?;
        let (nv, nf) = (episode.vision.len(), episode.force.len());
        let n = nv + nf + 1;
        let provenance: Vec<Option<&SampleProvenance>> = episode
            .vision
            .iter()
            .map(|(_, p)| Some(p))
            .chain(episode.force.iter().map(|(_, p)| Some(p)))
            .chain([None])
            .collect();
        let ids: Vec<Option<String>> = episode
            .vision
            .iter()
            .map(|(s, _)| Some(s.sample_id.clone()))
            .chain(episode.force.iter().map(|(s, _)| Some(s.sample_id.clone())))
            .chain([None])
            .collect();
        let splits: Vec<Option<&str>> = episode
            .vision
            .iter()
            .map(|(s, _)| Some(s.split.name()))
            .chain(episode.force.iter().map(|(s, _)| Some(s.split.name())))
            .chain([None])
            .collect();
        let text = |f: &dyn Fn(&SampleProvenance) -> String| -> ArrayRef {
            Arc::new(StringArray::from(
                provenance.iter().map(|p| p.map(f)).collect::<Vec<_>>(),
            ))
        };
        let repeat = |v: &str| -> ArrayRef { Arc::new(StringArray::from(vec![v; n])) };
        let kinds: Vec<&str> = std::iter::repeat_n("vision", nv)
            .chain(std::iter::repeat_n("force", nf))
            .chain([EPISODE_KIND])
            .collect();
        let rows_json = serde_json::to_string(&episode.rows)
            .map_err(|e| self.table_err(format!("episode rows: {e}")))?;
        let mut rows_col: Vec<Option<String>> = vec![None; n - 1];
        rows_col.push(Some(rows_json));
        let sample_column = |kind: SampleKind, before: usize, batch: Option<RecordBatch>| {
            let field = schema
                .field_with_name(kind.name())
                .map_err(|e| self.table_err(e.to_string()))?;
            let target: &DataType = field.data_type();
            let Some(batch) = batch else {
                return Ok::<ArrayRef, Error>(new_null_array(target, n));
            };
            let values = to_struct(&batch, target).map_err(|r| self.table_err(r))?;
            let after = n - before - values.len();
            let parts: Vec<ArrayRef> = vec![
                new_null_array(target, before),
                values,
                new_null_array(target, after),
            ];
            let refs: Vec<&dyn Array> = parts.iter().map(|a| a.as_ref()).collect();
            concat(&refs).map_err(|e| self.table_err(e.to_string()))
        };
        let path = std::path::Path::new(&episode.file);
        let vision: Vec<VisionSample> = episode.vision.iter().map(|(s, _)| s.clone()).collect();
        let force: Vec<ForceSample> = episode.force.iter().map(|(s, _)| s.clone()).collect();
        let vision_batch = (nv > 0)
            .then(|| VisionSample::to_batch(path, &vision))
            .transpose()?;
        let force_batch = (nf > 0)
            .then(|| ForceSample::to_batch(path, &force))
            .transpose()?;
        let columns: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from(kinds)),
            repeat(&episode.sha256),
            repeat(&episode.run),
            repeat(&episode.file),
            Arc::new(StringArray::from(ids)),
            Arc::new(StringArray::from(splits)),
            text(&|p| p.rule.clone()),
            Arc::new(Int64Array::from(
                provenance
                    .iter()
                    .map(|p| p.map(|p| i64::from(p.sequence)))
                    .collect::<Vec<_>>(),
            )),
            Arc::new(Int64Array::from(
                provenance
                    .iter()
                    .map(|p| p.map(|p| p.log_time_ns as i64))
                    .collect::<Vec<_>>(),
            )),
            text(&|p| p.model_family.clone()),
            text(&|p| p.model_version.clone()),
            text(&|p| p.model_sha256.clone()),
            text(&|p| p.original.clone()),
            text(&|p| p.verified.clone()),
            Arc::new(StringArray::from(rows_col)),
            sample_column(SampleKind::Vision, 0, vision_batch)?,
            sample_column(SampleKind::Force, nv, force_batch)?,
        ];
        RecordBatch::try_new(schema, columns).map_err(|e| self.table_err(e.to_string()))
    }

    /// Appends `episodes`, one data file each, in one commit. Episodes the table already holds
    /// (committed by an earlier run or, meanwhile, by another writer) add nothing: when another
    /// writer commits first, the table is read again, the episodes it committed are dropped (and
    /// their staged files deleted) and the rest committed at the next version.
    pub fn append(&self, episodes: Vec<EpisodeRows>) -> Result<AppendOutcome> {
        let mut outcome = AppendOutcome {
            version: None,
            committed: Vec::new(),
            already_present: Vec::new(),
            conflicts: 0,
        };
        let mut seen = BTreeSet::new();
        let mut pending: Vec<EpisodeRows> = Vec::new();
        for e in episodes {
            if seen.insert(e.sha256.clone()) {
                pending.push(e);
            } else {
                outcome.already_present.push(e.sha256);
            }
        }
        // Staged data files: episode SHA-256 → its add action.
        let mut staged: BTreeMap<String, RecordBatch> = BTreeMap::new();
        for _ in 0..MAX_COMMIT_ATTEMPTS {
            let snapshot = self.snapshot(None)?;
            let present = self.episodes_at(&snapshot)?;
            let (gone, rest): (Vec<_>, Vec<_>) = pending
                .into_iter()
                .partition(|e| present.contains(&e.sha256));
            for e in gone {
                if let Some(add) = staged.remove(&e.sha256) {
                    self.delete_staged(&add);
                }
                outcome.already_present.push(e.sha256);
            }
            pending = rest;
            if pending.is_empty() {
                return Ok(outcome);
            }
            let mut txn = snapshot
                .clone()
                .update_table(UpdateTableOperation::Write, engine_info(), true)
                .build(self.engine.as_ref(), Box::new(FileSystemCommitter::new()))
                .map_err(self.kernel_err("starting a commit"))?;
            let mut rows = 0usize;
            for e in &pending {
                rows += e.vision.len() + e.force.len() + 1;
                if !staged.contains_key(&e.sha256) {
                    let batch = self.episode_batch(e)?;
                    let context = txn
                        .write_state()
                        .and_then(|s| s.write_context_builder().build())
                        .map_err(self.kernel_err("preparing a data file"))?;
                    let add = {
                        let _guard = self.engine.enter();
                        futures::executor::block_on(
                            self.engine
                                .write_parquet(&ArrowEngineData::new(batch), &context),
                        )
                    }
                    .map_err(self.kernel_err(&format!("writing episode {}", e.sha256)))?;
                    let add = ArrowEngineData::try_from_engine_data(add)
                        .map_err(self.kernel_err("reading back an add action"))?;
                    staged.insert(e.sha256.clone(), RecordBatch::from(*add));
                }
                let add = staged[&e.sha256].clone();
                txn.add_files(Box::new(ArrowEngineData::new(add)) as Box<dyn EngineData>);
            }
            let txn = txn.with_operation_metrics([
                ("numFiles", Some(pending.len().to_string())),
                ("numOutputRows", Some(rows.to_string())),
            ]);
            match txn
                .commit(self.engine.as_ref())
                .map_err(self.kernel_err("committing"))?
            {
                CommitResult::Committed(c) => {
                    outcome.version = Some(c.commit_version());
                    outcome
                        .committed
                        .extend(pending.iter().map(|e| e.sha256.clone()));
                    return Ok(outcome);
                }
                CommitResult::Conflicted(c) => {
                    tracing::debug!(
                        table = %self.url,
                        version = c.conflict_version(),
                        "another writer committed first; reading the table again"
                    );
                    outcome.conflicts += 1;
                }
                CommitResult::Retryable(_) => outcome.conflicts += 1,
            }
        }
        Err(self.table_err(format!(
            "gave up committing after {MAX_COMMIT_ATTEMPTS} attempts: other writers kept \
             committing first"
        )))
    }

    /// Deletes a staged data file that another writer's commit made redundant (best effort:
    /// an unreferenced file is not part of the table, and `VACUUM` would remove it).
    fn delete_staged(&self, add: &RecordBatch) {
        let Some(paths) = add
            .column_by_name("path")
            .and_then(|c| c.as_string_opt::<i32>())
        else {
            return;
        };
        for path in paths.iter().flatten() {
            let Ok(url) = self.url.join(path) else {
                continue;
            };
            let Ok(location) = delta_kernel::object_store::path::Path::from_url_path(url.path())
            else {
                continue;
            };
            let _guard = self.engine.enter();
            if let Err(e) = futures::executor::block_on(self.store.delete(&location)) {
                tracing::warn!(file = %url, error = %e, "could not delete a redundant data file");
            }
        }
    }
}

/// `engineInfo` of every commit: the producer.
fn engine_info() -> String {
    format!("unbolt {}", Producer::current().id())
}
