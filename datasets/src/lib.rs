//! The on-disk formats of unbolt, and the synthetic sensors that fill them: atomic writes,
//! versioned model directories (`models/<family>/<version>/`), resumable training run
//! directories, Parquet datasets with manifests.

mod artifacts;
mod error;

pub use artifacts::{
    ModelStore, NewModelVersion, RunDir, RunState, sha256_file, sha256_hex, write_atomic,
};
pub use error::{Error, Result};
