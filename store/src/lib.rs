//! Artefact storage that every other crate writes through: files that are never seen
//! half-written ([`write_atomic`], directory fsync after every committing rename), advisory
//! locks that die with their process ([`FileLock`]), resumable training run directories
//! ([`RunDir`]), the model store with its `current` alias, promotion log and rollback
//! ([`ModelStore`]), the seed streams every random choice derives from ([`seed`]), the
//! [`Producer`] stamp (crate version + git commit) that every artefact records, and the
//! benchmarks' step timing ([`time_steps`]), and the one-line position of a parser's error
//! in a text file ([`describe_at`]) with what it quotes kept on that line ([`printable`]).
//!
//! Nothing here is heavy: serde, sha2 and the standard library.

mod atomic;
mod error;
mod lock;
mod models;
mod position;
mod producer;
mod run;
pub mod seed;
mod stopwatch;
mod time;

pub use atomic::{sha256_file, sha256_hex, sync_dir, write_atomic};
pub use error::{Error, Result};
pub use lock::FileLock;
pub use models::{ModelStore, NewModelVersion, PROMOTION_LOG, PromotionRecord};
pub use position::{describe_at, line_column, printable};
pub use producer::Producer;
pub use run::{RunDir, RunState};
pub use stopwatch::{StepTimes, quantile, time_steps};
pub use time::utc_timestamp;
