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
//! and [`parse_location`] reads back.

mod columns;
mod error;
mod table;

pub use columns::EPISODE_KIND;
pub use error::{Error, Result};
pub use table::{
    AppendOutcome, EpisodeRows, PinnedRead, PoolTable, SampleProvenance, is_table, parse_location,
};
