//! Table 3 in simulation: iterations of (episodes on the line → relabel → retrain → gate),
//! each row's task success and replans beside the paper's.

use serde::Serialize;

use crate::fusion::wilson_95;
use crate::paper::paper_value;

/// One iteration: the episodes run with the models current at its start, and what the gate
/// then did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContinualRow {
    /// The iteration (0 = the models as first trained).
    pub iteration: usize,
    /// Tasks (episodes) run.
    pub tasks: usize,
    /// Of those, tasks whose goal was observed.
    pub successes: usize,
    /// Mean replans per task.
    pub mean_replans: f64,
    /// The vision and force versions that ran the tasks.
    pub models: String,
    /// Pool rows added by relabelling this iteration's logs (vision, force).
    pub relabelled: (u64, u64),
    /// What the gate decided for each retrained network (`vision promoted v3`, …).
    pub gate: Vec<String>,
    /// The held-out line errors the gate measured after this iteration's retraining.
    pub held_out: Vec<HeldOutErrors>,
}

/// One network's held-out line errors before and after an incremental training (C.5/C.6 as
/// the paper measured them: on line data, after each training on the growing pool).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HeldOutErrors {
    /// `vision` or `force`.
    pub network: String,
    /// Pool training rows it was retrained on.
    pub pool_rows: u64,
    /// The version that ran the iteration, and its position / orientation RMSE (mm, °).
    pub current: (String, f64, f64),
    /// The candidate, and its errors.
    pub candidate: (String, f64, f64),
    /// Whether the candidate was promoted.
    pub promoted: bool,
}

impl ContinualRow {
    /// Success rate, percent.
    pub fn success_pct(&self) -> f64 {
        100.0 * self.successes as f64 / self.tasks.max(1) as f64
    }
}

/// The report's Markdown; `how` says how the rows were measured.
pub fn continual_markdown(rows: &[ContinualRow], how: &str) -> String {
    let mut md = String::from("# Table 3 in simulation: continual learning\n\n");
    md.push_str(how.trim());
    md.push_str(
        "\n\n| iteration | paper tasks | paper success | paper replans/task | tasks | success | \
         95 % CI | replans/task | models | rows relabelled (vision, force) | gate |\n\
         |---:|---:|---:|---:|---:|---:|---|---:|---|---|---|\n",
    );
    for r in rows {
        let p = |what: &str, digits: usize| {
            paper_value(&format!("table3.iter{}.{what}", r.iteration))
                .map_or("—".to_string(), |v| format!("{v:.digits$}"))
        };
        let (lo, hi) = wilson_95(r.successes, r.tasks);
        md.push_str(&format!(
            "| {} | {} | {} % | {} | {} | {:.2} % ({}/{}) | {lo:.1}–{hi:.1} % | {:.3} | {} | {}, {} | {} |\n",
            r.iteration,
            p("tasks", 0),
            p("success", 2),
            p("replans", 3),
            r.tasks,
            r.success_pct(),
            r.successes,
            r.tasks,
            r.mean_replans,
            r.models,
            r.relabelled.0,
            r.relabelled.1,
            if r.gate.is_empty() {
                "—".to_string()
            } else {
                r.gate.join("; ")
            },
        ));
    }
    let held: Vec<(usize, &HeldOutErrors)> = rows
        .iter()
        .flat_map(|r| r.held_out.iter().map(move |h| (r.iteration, h)))
        .collect();
    if !held.is_empty() {
        md.push_str(
            "\nHeld-out line error after each incremental training (the gate's measurement; \
             C.5/C.6 as the paper measured them, on line data):\n\n\
             | after iteration | network | pool rows | current | pos RMSE (mm) | ori RMSE (°) | \
             candidate | pos RMSE (mm) | ori RMSE (°) | promoted |\n\
             |---:|---|---:|---|---:|---:|---|---:|---:|---|\n",
        );
        for (k, h) in held {
            md.push_str(&format!(
                "| {k} | {} | {} | {} | {:.3} | {:.3} | {} | {:.3} | {:.3} | {} |\n",
                h.network,
                h.pool_rows,
                h.current.0,
                h.current.1,
                h.current.2,
                h.candidate.0,
                h.candidate.1,
                h.candidate.2,
                if h.promoted { "yes" } else { "no" },
            ));
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_iteration_sits_beside_the_papers_row() {
        let rows = [ContinualRow {
            iteration: 0,
            tasks: 20,
            successes: 15,
            mean_replans: 2.5,
            models: "vision v1, force v1".into(),
            relabelled: (12, 4),
            gate: vec!["vision promoted v2".into()],
            held_out: vec![HeldOutErrors {
                network: "vision".into(),
                pool_rows: 12,
                current: ("v1".into(), 5.0, 3.0),
                candidate: ("v2".into(), 4.5, 2.9),
                promoted: true,
            }],
        }];
        let md = continual_markdown(&rows, "How.");
        assert!(
            md.contains("| 0 | 131 | 81.68 % | 3.389 | 20 | 75.00 % (15/20) |"),
            "{md}"
        );
        assert!(md.contains("vision promoted v2"), "{md}");
        assert!(
            md.contains("| 0 | vision | 12 | v1 | 5.000 | 3.000 | v2 | 4.500 | 2.900 | yes |"),
            "{md}"
        );
    }
}
