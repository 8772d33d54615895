//! Backward correction (§4.3): logged episodes become corrected training data.
//!
//! [`extract`] reads one MCAP episode log (through the runtime's checked reader: summary,
//! chunk CRCs, schemas, sequence numbers) and applies the correction rules documented there;
//! [`relabel`] runs it over a directory of logs into a data pool — the rows in the dataset
//! format (`unbolt train` reads a pool as it reads a generated dataset), one provenance row per
//! sample (run, episode file and SHA-256, message sequence number, log time, rule, the model
//! whose decision was corrected), and the record of consumed episodes that makes relabelling
//! idempotent and incremental. [`measure_throughput`] times the whole read-decode-write for
//! `unbolt bench relabel`. [`relabel_to_table`] writes the same rows into the pool's Delta
//! table (`unbolt-lake`) instead, where many relabels may append at once.

mod bench;
mod error;
mod extract;
mod pool;
mod table;

pub use bench::{BenchLog, Throughput, measure_throughput};
pub use error::{Error, Result};
pub use extract::{Extracted, Provenance, RelabelConfig, Row, draw_key, extract};
pub use pool::{
    ConsumedEpisode, POOL_FILE, POOL_FORMAT, PoolRecord, RelabelSummary, log_files, pool_manifest,
    relabel,
};
pub use table::relabel_to_table;
