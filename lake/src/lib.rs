//! The relabelled pool as a Delta Lake table, for a fleet of lines sharing one pool.
//!
//! Parquet data files plus the `_delta_log` transaction log, written and read through
//! `delta_kernel` (the Delta protocol's Rust kernel, on the workspace's arrow) and its default
//! engine (`object_store`: local paths, `file://` and `s3://` URLs). One row per relabelled
//! sample with its provenance and the sample in the dataset format's columns, plus one row per
//! consumed episode (the columns are listed in `columns.rs`).
//!
//! [`PoolTable::append`] commits a batch of episodes under optimistic concurrency: many
//! relabel jobs may append at once; a commit that loses the race reads the table again, drops
//! the episodes (by SHA-256) another writer committed meanwhile and retries, so no row is lost
//! or duplicated and a replayed episode adds nothing. [`PoolTable::read`] reads a pinned version
//! (time travel) and names it as `<table URL>@v<version>`, the reference a model card records
//! and [`pinned_version`] reads back.
//!
//! The Delta stack (delta_kernel, object_store, tokio, and arrow's JSON and IPC features, which
//! rebuild everything on arrow) is behind the `delta` feature, off by default. Without it the
//! crate keeps its types and location parsing, and [`PoolTable::open`] fails with
//! [`Error::NotBuilt`], which names the build command: callers need no `cfg` of their own.

#[cfg(not(feature = "delta"))]
mod absent;
#[cfg(feature = "delta")]
mod columns;
mod error;
mod location;
mod rows;
#[cfg(feature = "delta")]
mod table;

#[cfg(not(feature = "delta"))]
pub use absent::PoolTable;
#[cfg(feature = "delta")]
pub use columns::EPISODE_KIND;
pub use error::{Error, Result};
#[cfg(feature = "delta")]
pub use location::parse_location;
pub use location::{ensure_built, is_table, pinned_version};
pub use rows::{AppendOutcome, EpisodeRows, PinnedRead, SampleProvenance};
#[cfg(feature = "delta")]
pub use table::PoolTable;

/// The command that builds the `unbolt` binary with the Delta pool.
pub const BUILD_WITH_DELTA: &str = "cargo build --release --features delta";
