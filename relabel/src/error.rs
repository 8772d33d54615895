//! Errors of the relabeller.

use std::path::PathBuf;

/// Everything that can go wrong relabelling logs into a pool.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An episode log could not be read, or a message in it is not what its schema says.
    #[error("{}: {reason}", path.display())]
    Log {
        /// The log file.
        path: PathBuf,
        /// What was wrong (the channel and sequence number of a bad message).
        reason: String,
    },
    /// The pool's own files are damaged or from another format.
    #[error("{}: {reason}", path.display())]
    Pool {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// A setting out of range.
    #[error("{key}: {reason}")]
    InvalidSetting {
        /// The setting.
        key: String,
        /// Why it is refused.
        reason: String,
    },
    /// Reading a log failed in the runtime's reader.
    #[error(transparent)]
    Runtime(#[from] unbolt_runtime::Error),
    /// The dataset layer refused a write or a read.
    #[error(transparent)]
    Dataset(#[from] unbolt_datasets::Error),
    /// Writing a file failed.
    #[error(transparent)]
    Store(#[from] unbolt_store::Error),
}

/// Result with the relabeller's error.
pub type Result<T> = std::result::Result<T, Error>;
