//! Errors of the Delta pool.

/// Everything that can go wrong reading or writing the pool's Delta table.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The location is neither a local path nor a URL the object store understands.
    #[error("{location}: {reason}")]
    Location {
        /// The location as given.
        location: String,
        /// What was wrong.
        reason: String,
    },
    /// The location names a Delta table, but this build has no Delta support.
    #[error(
        "{location}: a Delta Lake pool, but this unbolt was built without the `delta` feature; \
         build it with `{build}`",
        build = crate::BUILD_WITH_DELTA
    )]
    NotBuilt {
        /// The location as given.
        location: String,
    },
    /// The Delta protocol implementation refused an operation.
    #[cfg(feature = "delta")]
    #[error("{location}: {action}: {source}")]
    Delta {
        /// The table.
        location: String,
        /// What was being done.
        action: String,
        /// The kernel's error.
        #[source]
        source: Box<delta_kernel::KernelError>,
    },
    /// The table's contents are not what the pool writes.
    #[error("{location}: {reason}")]
    Table {
        /// The table.
        location: String,
        /// What was wrong.
        reason: String,
    },
    /// Converting rows to or from the table's columns failed.
    #[error("{location}: {reason}")]
    Arrow {
        /// The table.
        location: String,
        /// What was wrong.
        reason: String,
    },
    /// The dataset layer refused to encode or decode a sample.
    #[error(transparent)]
    Dataset(#[from] unbolt_datasets::Error),
}

/// Result with the Delta pool's error.
pub type Result<T, E = Error> = std::result::Result<T, E>;
