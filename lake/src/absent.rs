//! The pool table in a build without the `delta` feature: opening one fails with
//! [`Error::NotBuilt`], which says how to build with it. The type has no values, so its other
//! methods are never reached; the relabeller, the trainers and the binary call the same API in
//! both builds.

use std::collections::BTreeSet;
use std::convert::Infallible;

use unbolt_datasets::{DatasetSample, SampleKind};

use crate::error::{Error, Result};
use crate::rows::{AppendOutcome, EpisodeRows, PinnedRead};

/// The pool's Delta table: never opened in this build.
#[derive(Debug)]
pub struct PoolTable {
    none: Infallible,
}

impl PoolTable {
    /// Fails: this build has no Delta support.
    pub fn open(location: &str) -> Result<Self> {
        Err(Error::NotBuilt {
            location: location.to_string(),
        })
    }

    /// Fails: this build has no Delta support.
    pub fn open_or_create(location: &str) -> Result<Self> {
        Self::open(location)
    }

    /// The SHA-256 of every episode consumed by `version` (never reached).
    pub fn episodes(&self, _version: Option<u64>) -> Result<BTreeSet<String>> {
        match self.none {}
    }

    /// Training rows of `kind` at the latest version (never reached).
    pub fn train_rows(&self, _kind: SampleKind) -> Result<u64> {
        match self.none {}
    }

    /// The samples of `S`'s kind at `version` (never reached).
    pub fn read<S: DatasetSample>(&self, _version: Option<u64>) -> Result<PinnedRead<S>> {
        match self.none {}
    }

    /// Appends `episodes` in one commit (never reached).
    pub fn append(&self, _episodes: Vec<EpisodeRows>) -> Result<AppendOutcome> {
        match self.none {}
    }
}
