//! The throughput report (`unbolt bench train` → reports/throughput.{md,json}): our training
//! steps (burn) and inference (candle, as the runtime runs it) per network and thread count,
//! beside the same steps in PyTorch on the same machine when its JSON is given, as ratios
//! against the goals.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::Result;

/// One measured operation: a network, what was timed, the batch and the threads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThroughputRow {
    /// `kinn-sau`, `kinn-mau`, `vision` or `force`.
    pub network: String,
    /// `train_step` (forward, loss, backward and optimiser update on an assembled batch),
    /// `assemble` (building one training batch), `train_loop` (wall time between steps of
    /// the real training function) or `forward` (inference).
    pub op: String,
    /// Samples per call.
    pub batch: usize,
    /// Threads the framework was allowed.
    pub threads: usize,
    /// Median milliseconds per call.
    pub median_ms: f64,
    /// 10th percentile.
    pub p10_ms: f64,
    /// 90th percentile.
    pub p90_ms: f64,
    /// Timed calls after warm-up.
    pub repeats: usize,
    /// Parameters of the network (ours: as burn counts them, BatchNorm running statistics
    /// included; PyTorch's: trainable ones).
    pub params: usize,
}

/// A PyTorch run of the same operations (bench/pytorch/bench.py).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PytorchRun {
    /// Always `pytorch`.
    pub framework: String,
    /// The repository commit the script ran from (absent in files that predate it).
    #[serde(default)]
    pub commit: Option<String>,
    /// torch's version.
    pub torch: String,
    /// Python's version.
    pub python: String,
    /// The CPU it ran on.
    pub cpu: String,
    /// The command that wrote it.
    pub command: String,
    /// Its measurements.
    pub results: Vec<ThroughputRow>,
}

impl PytorchRun {
    /// Reads a PyTorch result file.
    pub fn read(path: &Path) -> Result<Self> {
        crate::report::read_json(path)
    }
}

/// One goal of the comparison, checked on one pair of measurements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The network.
    pub network: String,
    /// What is compared, in words.
    pub what: String,
    /// Our median milliseconds per call.
    pub ours_ms: f64,
    /// PyTorch's median milliseconds per call.
    pub pytorch_ms: f64,
    /// PyTorch's time over ours: above 1 means ours is faster.
    pub speedup: f64,
    /// The speed-up the goal asks for.
    pub goal: f64,
    /// Whether the goal is met.
    pub met: bool,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThroughputReport {
    /// How our figures were produced.
    pub command: String,
    /// Our measurements.
    pub ours: Vec<ThroughputRow>,
    /// PyTorch's, when given.
    pub pytorch: Option<PytorchRun>,
    /// The goals, each on the pair it names.
    pub comparisons: Vec<Comparison>,
}

impl ThroughputReport {
    /// The report of our rows, compared with PyTorch's where both measured the same thing.
    pub fn new(command: String, ours: Vec<ThroughputRow>, pytorch: Option<PytorchRun>) -> Self {
        let comparisons = pytorch
            .as_ref()
            .map(|p| compare(&ours, &p.results))
            .unwrap_or_default();
        Self {
            command,
            ours,
            pytorch,
            comparisons,
        }
    }
}

fn find<'a>(
    rows: &'a [ThroughputRow],
    network: &str,
    op: &str,
    batch: usize,
    threads: usize,
) -> Option<&'a ThroughputRow> {
    rows.iter()
        .find(|r| r.network == network && r.op == op && r.batch == batch && r.threads == threads)
}

/// The goals: every training step at or below PyTorch's with the same threads; the
/// training command on all threads at least 1.5× PyTorch's one-thread step rate; batch-1
/// inference at least 2× faster; batch-1024 inference per query at or below PyTorch's.
fn compare(ours: &[ThroughputRow], theirs: &[ThroughputRow]) -> Vec<Comparison> {
    let mut out = Vec::new();
    let mut push = |network: &str, what: String, o: &ThroughputRow, t: &ThroughputRow, goal| {
        let speedup = t.median_ms / o.median_ms;
        out.push(Comparison {
            network: network.to_string(),
            what,
            ours_ms: o.median_ms,
            pytorch_ms: t.median_ms,
            speedup,
            goal,
            met: speedup >= goal,
        });
    };
    let max_threads = ours.iter().map(|r| r.threads).max().unwrap_or(1);
    for o in ours {
        let n = &o.network;
        match o.op.as_str() {
            "train_step" => {
                if let Some(t) = find(theirs, n, "train_step", o.batch, o.threads) {
                    let what = format!("train step, batch {}, {} thread(s)", o.batch, o.threads);
                    push(n, what, o, t, 1.0);
                }
            }
            "train_loop" if o.threads == max_threads => {
                if let Some(t) = find(theirs, n, "train_step", o.batch, 1) {
                    let what = format!(
                        "training command on {} threads vs PyTorch's 1-thread step, batch {}",
                        o.threads, o.batch
                    );
                    push(n, what, o, t, 1.5);
                }
            }
            "forward" => {
                if let Some(t) = find(theirs, n, "forward", o.batch, o.threads) {
                    let goal = if o.batch == 1 { 2.0 } else { 1.0 };
                    let what = format!("inference, batch {}, {} thread(s)", o.batch, o.threads);
                    push(n, what, o, t, goal);
                }
            }
            _ => {}
        }
    }
    out
}

fn ms(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.4}")
    }
}

/// The report as Markdown.
pub fn throughput_markdown(report: &ThroughputReport) -> String {
    let mut md = String::from("# Training and inference throughput\n\n");
    let _ = writeln!(
        md,
        "Ours: `{}` — burn (flex backend) for the training steps, candle as the runtime runs \
         it for inference; each thread count in its own process (`RAYON_NUM_THREADS`). Median \
         and 10th–90th percentile of the timed calls after warm-up, milliseconds per call.\n",
        report.command
    );
    md.push_str(
        "| network | op | batch | threads | median ms | p10–p90 ms | repeats | parameters |\n\
         |---|---|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in &report.ours {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {}–{} | {} | {} |",
            r.network,
            r.op,
            r.batch,
            r.threads,
            ms(r.median_ms),
            ms(r.p10_ms),
            ms(r.p90_ms),
            r.repeats,
            r.params
        );
    }
    md.push_str(
        "\n`train_step`: forward, loss, backward and Adam update on an assembled batch. \
         `assemble`: building one training batch (sampling or gathering targets, augmentation, \
         tensor creation). `train_loop`: wall time between consecutive steps of the training function \
         itself (batch assembly, step and progress reporting; intervals holding an epoch's \
         validation and checkpoint left out).\n",
    );
    match &report.pytorch {
        None => md.push_str(
            "\nNo PyTorch figures were given (`--pytorch bench/pytorch/results.json`, written \
             by bench/pytorch/bench.py): no ratios.\n",
        ),
        Some(p) => {
            let _ = writeln!(
                md,
                "\n## Beside PyTorch\n\nPyTorch {} (Python {}) on {}: `{}` (script at commit {}). \
                 Speed-up = PyTorch's median over ours (above 1: ours is faster).\n",
                p.torch,
                p.python,
                p.cpu,
                p.command,
                p.commit.as_deref().unwrap_or("not recorded")
            );
            md.push_str(
                "| network | comparison | ours ms | PyTorch ms | speed-up | goal | met |\n\
                 |---|---|---:|---:|---:|---:|---|\n",
            );
            for c in &report.comparisons {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {:.2}× | ≥ {:.1}× | {} |",
                    c.network,
                    c.what,
                    ms(c.ours_ms),
                    ms(c.pytorch_ms),
                    c.speedup,
                    c.goal,
                    if c.met { "yes" } else { "**no**" }
                );
            }
            let met = report.comparisons.iter().filter(|c| c.met).count();
            let _ = writeln!(md, "\n{met} of {} goals met.", report.comparisons.len());
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(network: &str, op: &str, batch: usize, threads: usize, median_ms: f64) -> ThroughputRow {
        ThroughputRow {
            network: network.into(),
            op: op.into(),
            batch,
            threads,
            median_ms,
            p10_ms: median_ms,
            p90_ms: median_ms,
            repeats: 10,
            params: 100,
        }
    }

    #[test]
    fn goals_pair_the_same_operation_and_the_loop_with_one_thread_pytorch() {
        let ours = vec![
            row("kinn-sau", "train_step", 512, 1, 8.0),
            row("kinn-sau", "train_step", 512, 2, 5.0),
            row("kinn-sau", "train_loop", 512, 2, 5.0),
            row("kinn-sau", "forward", 1, 1, 0.02),
            row("kinn-sau", "forward", 1024, 1, 1.0),
            row("kinn-sau", "assemble", 512, 1, 0.1),
        ];
        let theirs = vec![
            row("kinn-sau", "train_step", 512, 1, 7.8),
            row("kinn-sau", "train_step", 512, 2, 6.0),
            row("kinn-sau", "forward", 1, 1, 0.042),
            row("kinn-sau", "forward", 1024, 1, 1.5),
        ];
        let c = compare(&ours, &theirs);
        assert_eq!(c.len(), 5);
        // 7.8 / 8.0 < 1: a train step slower than PyTorch's misses its goal.
        assert!(!c[0].met);
        assert!((c[0].speedup - 7.8 / 8.0).abs() < 1e-12);
        assert!(c[1].met);
        // The loop on 2 threads against PyTorch's 1-thread step: 7.8 / 5 = 1.56 ≥ 1.5.
        assert!(c[2].met && c[2].what.contains("1-thread"));
        // Batch 1 needs 2×: 0.042 / 0.02 = 2.1.
        assert!(c[3].met && c[3].goal == 2.0);
        assert!(c[4].met && c[4].goal == 1.0);
        let md = throughput_markdown(&ThroughputReport::new("x".into(), ours, None));
        assert!(md.contains("no ratios"));
    }
}
