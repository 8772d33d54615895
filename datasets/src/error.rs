use std::path::PathBuf;

/// Errors of the datasets crate; every variant names the file involved.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file's content is not what its format says.
    #[error("{}: {reason}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// The artefact store failed (a lock held by another writer, an atomic write).
    #[error(transparent)]
    Store(#[from] unbolt_store::Error),
    /// A Parquet file could not be read or written.
    #[error("{}: parquet: {source}", path.display())]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: parquet::errors::ParquetError,
    },
    /// Arrow data could not be built or read.
    #[error("{}: arrow: {source}", path.display())]
    Arrow {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: arrow::error::ArrowError,
    },
    /// A JSON file (manifest, generator parameters) could not be parsed or written.
    #[error("{}: json: {}", path.display(), unbolt_store::printable(&source.to_string()))]
    Json {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: serde_json::Error,
    },
    /// A file's columns are not the ones its kind of dataset has.
    #[error("{}: wrong schema: {reason}", path.display())]
    Schema {
        /// The file.
        path: PathBuf,
        /// What was expected and what was found.
        reason: String,
    },
    /// A file's content hash is not the one the manifest records.
    #[error(
        "{}: content hash mismatch: the manifest records sha256 {expected}, the file has {found}",
        path.display()
    )]
    HashMismatch {
        /// The file.
        path: PathBuf,
        /// Hash recorded in the manifest.
        expected: String,
        /// Hash of the file on disk.
        found: String,
    },
    /// A file holds a different number of rows than the manifest records.
    #[error("{}: the manifest records {expected} rows, the file has {found}", path.display())]
    RowCount {
        /// The file.
        path: PathBuf,
        /// Rows recorded in the manifest.
        expected: u64,
        /// Rows in the file.
        found: u64,
    },
    /// One row of a file is malformed (bad PNG, NaN label, unknown class, bad parameters).
    #[error("{}: row {row} ({sample_id}): {reason}", path.display())]
    BadRow {
        /// The file.
        path: PathBuf,
        /// Row number within the file, from 0.
        row: usize,
        /// The row's sample id (empty when unreadable).
        sample_id: String,
        /// What was wrong.
        reason: String,
    },
    /// A dataset directory already exists where a new one was asked for.
    #[error("{}: a dataset already exists here; choose another directory or append to it", path.display())]
    Exists {
        /// The directory.
        path: PathBuf,
    },
    /// A dataset holds no files of the requested kind.
    #[error("{}: the manifest lists no {kind} files", path.display())]
    NoSuchKind {
        /// The dataset directory.
        path: PathBuf,
        /// The kind asked for (`vision` or `force`).
        kind: String,
    },
    /// Appending generated samples with settings other than the dataset's.
    #[error(
        "{}: the dataset was generated with {field} = {recorded}, this request has {requested}; \
         repeat the recorded setting or generate into a new directory",
        path.display()
    )]
    SettingsMismatch {
        /// The manifest.
        path: PathBuf,
        /// The setting.
        field: String,
        /// Its value in the manifest.
        recorded: String,
        /// Its value in the request.
        requested: String,
    },
    /// Appending generated samples to a dataset whose manifest does not say how its generated
    /// files were made.
    #[error(
        "{}: the manifest records no generator settings (it predates manifest format version \
         2), so samples appended now could differ from its own in image size, depth, trace \
         length or splits; generate a new dataset",
        path.display()
    )]
    NoSettings {
        /// The manifest.
        path: PathBuf,
    },
    /// A generation request or a generator parameter is out of range.
    #[error("invalid {field}: {reason}")]
    InvalidSpec {
        /// The field.
        field: String,
        /// What was expected and what was found.
        reason: String,
    },
}

impl Error {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Error {
        let path = path.into();
        move |source| Error::Io { path, source }
    }
}

/// Result with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
