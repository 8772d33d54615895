//! The rows the pool's table holds, as the relabeller hands them over and a read returns them:
//! plain data, the same with or without the `delta` feature.

use std::collections::BTreeMap;

use unbolt_datasets::{ForceSample, VisionSample};

/// Where a row came from (the directory pool's provenance columns, less the sample id and the
/// episode, which the row has anyway).
#[derive(Debug, Clone, PartialEq)]
pub struct SampleProvenance {
    /// The correction rule.
    pub rule: String,
    /// Sequence number of the message the row came from.
    pub sequence: u32,
    /// Simulated time of that message since the episode began, nanoseconds.
    pub log_time_ns: u64,
    /// The model whose reading was corrected.
    pub model_family: String,
    /// Its version.
    pub model_version: String,
    /// Its weights' SHA-256.
    pub model_sha256: String,
    /// The original decision, as JSON.
    pub original: String,
    /// Label components taken from the verified pose.
    pub verified: String,
}

/// One consumed episode and the rows it gave: committed together or not at all.
#[derive(Debug, Clone)]
pub struct EpisodeRows {
    /// The log's SHA-256: the episode's identity (a replayed log adds nothing).
    pub sha256: String,
    /// The run: the name of the directory the log was in.
    pub run: String,
    /// The log's file name.
    pub file: String,
    /// Rows it gave, per rule.
    pub rows: BTreeMap<String, u64>,
    /// Its camera frames.
    pub vision: Vec<(VisionSample, SampleProvenance)>,
    /// Its force explorations.
    pub force: Vec<(ForceSample, SampleProvenance)>,
}

/// What one append committed.
#[derive(Debug, Clone, PartialEq)]
pub struct AppendOutcome {
    /// The table version that committed the rows (`None`: every episode was already there).
    pub version: Option<u64>,
    /// Episodes committed now.
    pub committed: Vec<String>,
    /// Episodes another writer (or an earlier run) had committed first: nothing added.
    pub already_present: Vec<String>,
    /// Commits lost to another writer and retried.
    pub conflicts: usize,
}

/// Samples of one kind as the table held them at one version.
#[derive(Debug, Clone)]
pub struct PinnedRead<S> {
    /// The samples, by sample id.
    pub samples: Vec<S>,
    /// The version read.
    pub version: u64,
    /// `<table URL>@v<version>`: what a model card records and `open_pinned` reads again.
    pub reference: String,
    /// SHA-256 of the version's data files (paths and sizes, sorted): equal for two reads of
    /// the same version, different once a file was added.
    pub content_sha256: String,
}
