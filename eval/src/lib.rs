//! Reports that put the paper's numbers beside ours: the paper's reference numbers in one
//! table ([`PAPER`]), report writing (Markdown + JSON, stamped with the producer), shared
//! formatting, and the report builders of the paper's artefacts (Fig. 8, Tables C.5 and C.6,
//! the planning analogue of Table 2, the throughput beside PyTorch, the relabelling throughput
//! beside Python; each evaluation adds its own), and the index of all of them that
//! `unbolt report` writes ([`build_index`], [`write_index`]) with its PNG plots.

mod continual;
mod deployment;
mod error;
mod fig8;
mod format;
mod fusion;
mod index;
mod paper;
mod perception;
mod planning;
mod plot;
mod relabel_bench;
mod report;
mod runtime_bench;
mod throughput;

pub use continual::{ContinualRow, HeldOutErrors, continual_markdown};
pub use deployment::{DeploymentRow, deployment_markdown};
pub use error::{Error, Result};
pub use fig8::fig8_markdown;
pub use format::{DEG, opt, pct};
pub use fusion::{FusionRow, fusion_markdown, wilson_95};
pub use index::{Artefact, Index, ReportOptions, build_index, write_index};
pub use paper::{PAPER, PaperNumber, paper, paper_value};
pub use perception::{Latency, sweep_markdown};
pub use planning::{planning_markdown, rules_sentence};
pub use relabel_bench::{
    RELABEL_GOAL, RelabelComparison, RelabelLog, RelabelRun, RelabelThroughputReport,
    relabel_throughput_markdown,
};
pub use report::write_report;
pub use runtime_bench::{EPISODE_GOAL_S, MCAP_GOAL_MB_S, RuntimeBench, runtime_bench_markdown};
pub use throughput::{
    Comparison, PytorchRun, ThroughputReport, ThroughputRow, throughput_markdown,
};
