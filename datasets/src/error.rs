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
    /// A run directory belongs to a different configuration.
    #[error(
        "{}: holds a run of a different configuration; choose a new run directory or delete it",
        path.display()
    )]
    ConfigMismatch {
        /// The run directory.
        path: PathBuf,
    },
    /// Refusing to modify something that is written once.
    #[error("{}: already finished and never rewritten", path.display())]
    Finished {
        /// The directory.
        path: PathBuf,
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
