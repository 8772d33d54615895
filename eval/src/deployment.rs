//! §5.4 in simulation: task success of the five deployment families (four single-robot, one
//! multi-robot) with the disturbances on, each beside the paper's figure, for the networks as
//! built and for the paper-precision readings ablation; and the count of configurations
//! executed without passing the verification (the goal: 0).

use serde::Serialize;

use crate::fusion::wilson_95;
use crate::paper::paper_value;

/// One family run with one kind of readings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeploymentRow {
    /// The family (`large-scale`, …, `rusted`).
    pub family: String,
    /// Whether it is a multi-robot family.
    pub multi_robot: bool,
    /// `networks` or `paper_precision`.
    pub readings: String,
    /// Episodes run.
    pub episodes: usize,
    /// Of those, episodes whose goal was observed.
    pub successes: usize,
    /// Screws over all packs.
    pub screws: usize,
    /// Mean replans per episode.
    pub mean_replans: f64,
    /// Mean primitives per episode.
    pub mean_primitives: f64,
    /// Insertions that went down.
    pub insertions: u64,
    /// Of those, insertions that missed the head.
    pub missed_insertions: u64,
    /// Configurations sent to a robot.
    pub executed: u64,
    /// Of those, configurations that did not pass the verification when sent (goal: 0).
    pub executed_unverified: u64,
    /// Targets whose configuration failed the verification (never sent).
    pub refused: u64,
    /// Points a retreat tried that the verification turned down (never sent).
    pub retreat_points_refused: u64,
    /// Disturbances met (illumination, reflection, obstacle, slip, dropout).
    pub disturbances: u64,
    /// RRCR over the family's checks.
    pub rrcr: Option<f64>,
    /// Wall time of the family's episodes, seconds.
    pub wall_s: f64,
}

impl DeploymentRow {
    /// Success rate, percent.
    pub fn success_pct(&self) -> f64 {
        100.0 * self.successes as f64 / self.episodes.max(1) as f64
    }
}

/// Pools the rows of one group (single- or multi-robot) of one readings kind.
fn pooled<'a>(rows: impl Iterator<Item = &'a DeploymentRow>) -> (usize, usize) {
    rows.fold((0, 0), |(k, n), r| (k + r.successes, n + r.episodes))
}

/// The report's Markdown; `how` says how the rows were measured.
pub fn deployment_markdown(rows: &[DeploymentRow], how: &str) -> String {
    let mut md = String::from("# §5.4 in simulation: the deployment task families\n\n");
    md.push_str(how.trim());
    md.push_str("\n\n## Success by group\n\n| group | readings | paper | ours | 95 % CI |\n");
    md.push_str("|---|---|---:|---:|---|\n");
    let mut kinds: Vec<&str> = Vec::new();
    for r in rows {
        if !kinds.contains(&r.readings.as_str()) {
            kinds.push(&r.readings);
        }
    }
    for (group, multi, key) in [
        ("single-robot", false, "deploy.single_robot"),
        ("multi-robot", true, "deploy.multi_robot"),
    ] {
        for kind in &kinds {
            let (k, n) = pooled(
                rows.iter()
                    .filter(|r| r.multi_robot == multi && r.readings == *kind),
            );
            if n == 0 {
                continue;
            }
            let theirs = paper_value(key).map_or("—".to_string(), |v| format!("{v:.2} %"));
            let (lo, hi) = wilson_95(k, n);
            md.push_str(&format!(
                "| {group} | {kind} | {theirs} | {:.2} % ({k}/{n}) | {lo:.1}–{hi:.1} % |\n",
                100.0 * k as f64 / n as f64
            ));
        }
    }
    md.push_str(
        "\n## Families\n\n| family | readings | success | replans / ep. | primitives / ep. | \
         insertions missed | configurations sent | sent unverified | targets refused | \
         retreat points refused | disturbances | RRCR | wall |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        md.push_str(&format!(
            "| {} | {} | {:.1} % ({}/{}) | {:.2} | {:.1} | {}/{} | {} | {} | {} | {} | {} | {} | {:.0} s |\n",
            r.family,
            r.readings,
            r.success_pct(),
            r.successes,
            r.episodes,
            r.mean_replans,
            r.mean_primitives,
            r.missed_insertions,
            r.insertions,
            r.executed,
            r.executed_unverified,
            r.refused,
            r.retreat_points_refused,
            r.disturbances,
            r.rrcr.map_or("—".to_string(), |v| format!("{:.1} %", 100.0 * v)),
            r.wall_s,
        ));
    }
    let unverified: u64 = rows.iter().map(|r| r.executed_unverified).sum();
    let sent: u64 = rows.iter().map(|r| r.executed).sum();
    md.push_str(&format!(
        "\nConfigurations executed without passing the verification: {unverified} of {sent} \
         sent (goal: 0).\n"
    ));
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(family: &str, multi: bool, readings: &str, successes: usize) -> DeploymentRow {
        DeploymentRow {
            family: family.into(),
            multi_robot: multi,
            readings: readings.into(),
            episodes: 10,
            successes,
            screws: 40,
            mean_replans: 1.5,
            mean_primitives: 30.0,
            insertions: 50,
            missed_insertions: 5,
            executed: 300,
            executed_unverified: 0,
            refused: 2,
            retreat_points_refused: 1,
            disturbances: 12,
            rrcr: Some(0.99),
            wall_s: 12.0,
        }
    }

    #[test]
    fn groups_pool_their_families_beside_the_papers_figures() {
        let rows = [
            row("large-scale", false, "networks", 2),
            row("obstacles", false, "networks", 4),
            row("rusted", true, "networks", 1),
            row("large-scale", false, "paper_precision", 10),
            row("rusted", true, "paper_precision", 9),
        ];
        let md = deployment_markdown(&rows, "Measured somehow.");
        assert!(
            md.contains("| single-robot | networks | 98.75 % | 30.00 % (6/20)"),
            "{md}"
        );
        assert!(
            md.contains("| multi-robot | paper_precision | 98.50 % | 90.00 % (9/10)"),
            "{md}"
        );
        assert!(md.contains("0 of 1500 sent (goal: 0)"), "{md}");
    }
}
