//! The relabelling throughput report (`unbolt bench relabel` →
//! reports/relabel-throughput.{md,json}): MB/s of MCAP input and rows/s of the whole
//! read-decode-write, ours beside the Python pipeline (bench/relabel/relabel.py: `mcap`,
//! `pyarrow`, Pillow) on the same files when its JSON is given, with the ratio against the
//! goal.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The speed-up over the Python pipeline the issue asks for.
pub const RELABEL_GOAL: f64 = 5.0;

/// One input log: where it was under the logs directory, its size and hash.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelabelLog {
    /// Path under the logs directory, `/`-separated.
    pub path: String,
    /// Size.
    pub bytes: u64,
    /// SHA-256.
    pub sha256: String,
}

/// One implementation's measurement; the Python script writes the same fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelabelRun {
    /// `unbolt` or `python`.
    pub implementation: String,
    /// Versions of what ran: the build profile for ours; Python's and each package's for the
    /// script.
    pub versions: BTreeMap<String, String>,
    /// The repository commit it ran from (absent when unknown).
    #[serde(default)]
    pub commit: Option<String>,
    /// The CPU it ran on.
    pub cpu: String,
    /// The command that measured it.
    pub command: String,
    /// Share of `confirmed` frames kept.
    pub confirmed_rate: f64,
    /// The logs, in the order they were relabelled.
    pub logs: Vec<RelabelLog>,
    /// Their total size.
    pub input_bytes: u64,
    /// Episodes relabelled.
    pub episodes: usize,
    /// Rows written (vision + force).
    pub rows: u64,
    /// Vision rows.
    pub vision_rows: u64,
    /// Force rows.
    pub force_rows: u64,
    /// Rows per rule, and the `backtracking_unverified` / `confirmed_skipped` counts.
    pub counts: BTreeMap<String, u64>,
    /// Wall time of each repeat, seconds.
    pub samples_s: Vec<f64>,
    /// Their median.
    pub median_s: f64,
    /// Input megabytes (10⁶ bytes) per second at the median.
    pub mb_per_s: f64,
    /// Rows per second at the median.
    pub rows_per_s: f64,
}

impl RelabelRun {
    /// Reads the Python script's JSON.
    pub fn read(path: &Path) -> Result<Self> {
        crate::report::read_json(path)
    }
}

/// Ours against the Python pipeline on the same files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelabelComparison {
    /// Python's median wall time over ours (= our MB/s over Python's): above 1, ours is faster.
    pub speedup: f64,
    /// Our rows/s over Python's.
    pub rows_per_s_ratio: f64,
    /// [`RELABEL_GOAL`].
    pub goal: f64,
    /// Whether the speed-up reaches the goal.
    pub met: bool,
    /// Whether both wrote the same number of rows under every rule.
    pub same_rows: bool,
    /// Each count that differs: `rule: ours vs python`.
    pub row_differences: Vec<String>,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelabelThroughputReport {
    /// Ours.
    pub ours: RelabelRun,
    /// The Python pipeline's, when given.
    pub python: Option<RelabelRun>,
    /// The comparison, when the Python figures were given.
    pub comparison: Option<RelabelComparison>,
}

impl RelabelThroughputReport {
    /// Pairs our run with Python's; `python_path` names its file in the error when the two
    /// did not measure the same logs (by SHA-256 and size) or the same confirmed rate.
    pub fn new(ours: RelabelRun, python: Option<(RelabelRun, &Path)>) -> Result<Self> {
        let comparison = match &python {
            None => None,
            Some((theirs, path)) => Some(compare(&ours, theirs, path)?),
        };
        Ok(Self {
            ours,
            python: python.map(|(p, _)| p),
            comparison,
        })
    }
}

fn compare(ours: &RelabelRun, theirs: &RelabelRun, path: &Path) -> Result<RelabelComparison> {
    let files = |r: &RelabelRun| {
        let mut v: Vec<(String, u64)> =
            r.logs.iter().map(|l| (l.sha256.clone(), l.bytes)).collect();
        v.sort();
        v
    };
    let (a, b) = (files(ours), files(theirs));
    if a != b {
        let only =
            |x: &[(String, u64)], y: &[(String, u64)]| x.iter().filter(|f| !y.contains(*f)).count();
        return Err(Error::Mismatch {
            path: path.to_path_buf(),
            reason: format!(
                "measured other logs: {} files, {} bytes there, {} files, {} bytes here; {} of \
                 ours are not among its files (by SHA-256), {} of its are not among ours",
                b.len(),
                theirs.input_bytes,
                a.len(),
                ours.input_bytes,
                only(&a, &b),
                only(&b, &a)
            ),
        });
    }
    if (ours.confirmed_rate - theirs.confirmed_rate).abs() > 1e-12 {
        return Err(Error::Mismatch {
            path: path.to_path_buf(),
            reason: format!(
                "confirmed rate {} there, {} here",
                theirs.confirmed_rate, ours.confirmed_rate
            ),
        });
    }
    let mut differences = Vec::new();
    let mut keys: Vec<&String> = ours.counts.keys().chain(theirs.counts.keys()).collect();
    keys.sort();
    keys.dedup();
    for key in keys {
        let (o, t) = (
            ours.counts.get(key).copied().unwrap_or(0),
            theirs.counts.get(key).copied().unwrap_or(0),
        );
        if o != t {
            differences.push(format!("{key}: {o} vs {t}"));
        }
    }
    for (what, o, t) in [
        ("vision rows", ours.vision_rows, theirs.vision_rows),
        ("force rows", ours.force_rows, theirs.force_rows),
    ] {
        if o != t {
            differences.push(format!("{what}: {o} vs {t}"));
        }
    }
    let speedup = theirs.median_s / ours.median_s;
    Ok(RelabelComparison {
        speedup,
        rows_per_s_ratio: ours.rows_per_s / theirs.rows_per_s,
        goal: RELABEL_GOAL,
        met: speedup >= RELABEL_GOAL,
        same_rows: differences.is_empty(),
        row_differences: differences,
    })
}

fn seconds(samples: &[f64]) -> String {
    samples
        .iter()
        .map(|s| format!("{s:.3}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn versions(run: &RelabelRun) -> String {
    run.versions
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The report as Markdown.
pub fn relabel_throughput_markdown(report: &RelabelThroughputReport) -> String {
    let o = &report.ours;
    let mut md = String::from("# Relabelling throughput\n\n");
    let _ = writeln!(
        md,
        "The whole read-decode-write of `unbolt relabel` into a fresh pool: {} episode logs, \
         {:.2} MB of MCAP ({} bytes), confirmed rate {}. Each repeat lists and reads the logs, \
         checks them (summary, chunk CRCs, schemas, sequence numbers), decodes every message's \
         JSON, applies the correction rules, decodes the frames (base64, PNG) and writes the \
         rows (PNG, Parquet), their provenance, the manifest and `pool.json`. The logs are \
         read and hashed once before the first repeat (so every repeat reads them from the \
         page cache).\n",
        o.logs.len(),
        o.input_bytes as f64 / 1e6,
        o.input_bytes,
        o.confirmed_rate
    );
    let _ = writeln!(
        md,
        "Ours: `{}` ({}) on {}.\n",
        o.command,
        versions(o),
        o.cpu
    );
    md.push_str(
        "| pipeline | episodes | rows (vision + force) | median s | repeats (s) | MB/s | rows/s |\n\
         |---|---:|---:|---:|---|---:|---:|\n",
    );
    let mut row = |name: &str, r: &RelabelRun| {
        let _ = writeln!(
            md,
            "| {name} | {} | {} ({} + {}) | {:.3} | {} | {:.2} | {:.1} |",
            r.episodes,
            r.rows,
            r.vision_rows,
            r.force_rows,
            r.median_s,
            seconds(&r.samples_s),
            r.mb_per_s,
            r.rows_per_s
        );
    };
    row("unbolt", o);
    if let Some(p) = &report.python {
        row("Python (mcap, pyarrow, Pillow)", p);
    }
    let counts: Vec<String> = o.counts.iter().map(|(k, v)| format!("{k} {v}")).collect();
    let _ = writeln!(md, "\nCounts per rule (ours): {}.", counts.join(", "));
    match (&report.python, &report.comparison) {
        (Some(p), Some(c)) => {
            let _ = writeln!(
                md,
                "\n## Beside Python\n\nPython: `{}` ({}) on {}, script at commit {}. Speed-up = \
                 Python's median wall time over ours on the same files (by SHA-256).\n",
                p.command,
                versions(p),
                p.cpu,
                p.commit.as_deref().unwrap_or("not recorded")
            );
            let _ = writeln!(
                md,
                "| speed-up | rows/s ratio | goal | met |\n|---:|---:|---:|---|\n| {:.2}× | {:.2}× \
                 | ≥ {:.0}× | {} |",
                c.speedup,
                c.rows_per_s_ratio,
                c.goal,
                if c.met { "yes" } else { "**no**" }
            );
            if c.same_rows {
                md.push_str("\nBoth wrote the same number of rows under every rule.\n");
            } else {
                let _ = writeln!(
                    md,
                    "\n**The row counts differ** (ours vs Python's): {}.",
                    c.row_differences.join("; ")
                );
            }
        }
        _ => md.push_str(
            "\nNo Python figures were given (`--python results.json`, written by \
             bench/relabel/relabel.py): no ratio.\n",
        ),
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(implementation: &str, median_s: f64, vision_rows: u64) -> RelabelRun {
        RelabelRun {
            implementation: implementation.into(),
            versions: BTreeMap::new(),
            commit: None,
            cpu: "test".into(),
            command: "test".into(),
            confirmed_rate: 0.25,
            logs: vec![RelabelLog {
                path: "a/episode-0000.mcap".into(),
                bytes: 2_000_000,
                sha256: "ab".into(),
            }],
            input_bytes: 2_000_000,
            episodes: 1,
            rows: vision_rows + 2,
            vision_rows,
            force_rows: 2,
            counts: [("cross_modal".to_string(), vision_rows)].into(),
            samples_s: vec![median_s],
            median_s,
            mb_per_s: 2.0 / median_s,
            rows_per_s: (vision_rows + 2) as f64 / median_s,
        }
    }

    #[test]
    fn the_speedup_is_pythons_time_over_ours_and_differences_are_listed() {
        let path = Path::new("python.json");
        let r = RelabelThroughputReport::new(
            run("unbolt", 0.5, 4),
            Some((run("python", 2.0, 4), path)),
        )
        .unwrap();
        let c = r.comparison.as_ref().unwrap();
        // 2.0 s / 0.5 s.
        assert!((c.speedup - 4.0).abs() < 1e-12);
        assert!(!c.met);
        assert!(c.same_rows);
        let md = relabel_throughput_markdown(&r);
        assert!(md.contains("4.00×") && md.contains("**no**"), "{md}");

        let r = RelabelThroughputReport::new(
            run("unbolt", 0.25, 4),
            Some((run("python", 2.0, 3), path)),
        )
        .unwrap();
        let c = r.comparison.unwrap();
        assert!(c.met);
        assert_eq!(
            c.row_differences,
            ["cross_modal: 4 vs 3", "vision rows: 4 vs 3"]
        );
    }

    #[test]
    fn other_files_are_refused_naming_the_python_json() {
        let mut theirs = run("python", 1.0, 4);
        theirs.logs[0].sha256 = "cd".into();
        let err = RelabelThroughputReport::new(
            run("unbolt", 1.0, 4),
            Some((theirs, Path::new("py.json"))),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("py.json") && err.contains("other logs"),
            "{err}"
        );
    }
}
