//! Episodes: the world model's monitor driving a simulated cell, every observation, command,
//! decision, rule check, camera frame, wrench sample and network reading logged to one MCAP
//! file per episode.

mod cell;
mod checks;
mod contingency;
mod families;
mod line;
mod log;
mod messages;
mod reach;
mod run;
mod runner;
mod schemas;

pub use cell::{
    CellConfig, CellMessage, DisturbanceCounts, Disturbances, Fusion, PerceivedCell,
    PerceptionCounts, Readings,
};
pub use checks::CellChecks;
pub use contingency::{ContingencyRun, run_contingency};
pub use families::{DEPLOYMENT_DISTURBANCE_RATE, Family, REPLANS_PER_SCREW};
pub use line::{Kinn, LineRun, Troubles, run_line};
pub use log::{
    CHUNK_BYTES, EpisodeLog, EpisodeMessages, EpisodeRecord, LoggedMessage, METADATA_NAME,
    SIM_EPOCH_NS, Written, ZSTD_LEVEL, encode_episode, read_episode,
};
pub use messages::{
    FrameTransform, FrameTransforms, Header, Message, Motion, Quaternion, RosTime, RuleCheck,
    RuleChecks, Symbols, Timestamp, Vector3, Wrench, WrenchStamped,
};
pub use reach::{Planned, Reach, ReachConfig, ReachCounts, Stage, sau_default_scene};
pub use run::{CellSource, Durations, LoggedEpisode, run_logged};
pub use runner::{EpisodeOutcome, RunSummary};
pub use schemas::{ALL as TOPICS, Topic, WORLD as WORLD_TOPICS};
