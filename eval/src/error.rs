use std::path::PathBuf;

/// Errors of the report builders.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    // === Writing ===
    /// Writing a report failed.
    #[error(transparent)]
    Store(#[from] unbolt_store::Error),
    /// A report could not be serialised.
    #[error("{}: {source}", path.display())]
    Json {
        /// The report file.
        path: PathBuf,
        /// The JSON error.
        source: serde_json::Error,
    },
    /// A plot could not be encoded as PNG.
    #[error("plot {plot}: {source}")]
    Png {
        /// The plot's file name.
        plot: String,
        /// The encoder's error.
        source: png::EncodingError,
    },

    // === Reading the inputs of `unbolt report` ===
    /// An input report could not be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The input file.
        path: PathBuf,
        /// The IO error.
        source: std::io::Error,
    },
    /// An input report is not JSON of the shape its command writes (truncated, corrupt, or
    /// from an incompatible version).
    #[error("{}:{line}:{column}: not a report this version can read: {source}", path.display())]
    Parse {
        /// The input file.
        path: PathBuf,
        /// Line of the error (1-based; 0 when unknown).
        line: usize,
        /// Column of the error (1-based; 0 when unknown).
        column: usize,
        /// The JSON error.
        source: serde_json::Error,
    },
    /// The inputs were written by different code versions (or carry no producer stamp).
    #[error(
        "the inputs come from different or unknown code versions (regenerate them with one \
         build, or pass --allow-mixed to list each input's version in the report):{}",
        inputs.iter().map(|(p, v)| format!("\n  {}: {v}", p.display())).collect::<String>()
    )]
    MixedVersions {
        /// Each input and the version that wrote it.
        inputs: Vec<(PathBuf, String)>,
    },
    /// Two measurements that a report compares were not taken on the same inputs.
    #[error("{}: {reason}", path.display())]
    Mismatch {
        /// The file of the other measurement.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
    /// An artefact name that the report does not know.
    #[error("unknown artefact `{found}`: expected one of {expected}")]
    UnknownArtefact {
        /// What was given.
        found: String,
        /// The names the report knows.
        expected: String,
    },
}

/// Result with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
