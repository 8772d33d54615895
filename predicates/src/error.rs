use std::path::PathBuf;

/// Errors of the predicates crate; each names the file, key or record it concerns.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An error from the on-disk formats (datasets, model store, run directories).
    #[error(transparent)]
    Datasets(#[from] unbolt_datasets::Error),
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A configuration file does not parse or names an unknown key.
    #[error("{}: {reason}", path.display())]
    Config {
        /// The configuration file.
        path: PathBuf,
        /// What the parser said (it names the key and line).
        reason: String,
    },
    /// A configuration value is out of its allowed range.
    #[error("config key `{key}`: {reason}")]
    InvalidConfig {
        /// The offending key.
        key: String,
        /// What was expected and what was found.
        reason: String,
    },
    /// A model file, card or checkpoint is missing, corrupt or of another architecture.
    #[error("{}: {reason}", path.display())]
    Model {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// A sample does not have the shape or values the network expects.
    #[error("sample {sample}: {reason}")]
    BadSample {
        /// Which sample (id or index).
        sample: String,
        /// What was expected and what was found.
        reason: String,
    },
    /// Training produced a non-finite loss.
    #[error("epoch {epoch}, batch {batch}: loss is {loss} (diverged); lower the learning rate")]
    Diverged {
        /// The epoch.
        epoch: usize,
        /// The batch within the epoch.
        batch: usize,
        /// The loss value.
        loss: f64,
    },
    /// There is not enough data for what was asked.
    #[error("{what}: need at least {needed}, found {found}")]
    NotEnoughData {
        /// What was being counted.
        what: String,
        /// How many are needed.
        needed: usize,
        /// How many there are.
        found: usize,
    },
}

impl Error {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Error {
        let path = path.into();
        move |source| Error::Io { path, source }
    }

    /// A model-file error for `path`.
    pub fn model(path: impl Into<PathBuf>, reason: impl std::fmt::Display) -> Error {
        Error::Model {
            path: path.into(),
            reason: reason.to_string(),
        }
    }
}

/// Result with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
