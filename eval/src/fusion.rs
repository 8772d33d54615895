//! Table C.4 in simulation: task success at iteration 0 with vision only, force only, and
//! vision + force fused, each row beside the paper's.

use serde::Serialize;

use crate::paper::paper_value;

/// One row: the episodes run with one choice of readings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FusionRow {
    /// `vision`, `force` or `fused`.
    pub mode: String,
    /// Episodes run.
    pub episodes: usize,
    /// Of those, episodes whose goal was observed.
    pub successes: usize,
    /// Mean replans per episode.
    pub mean_replans: f64,
    /// Insertions that went down, and those that missed the head.
    pub insertions: u64,
    /// Of those, missed.
    pub missed_insertions: u64,
}

impl FusionRow {
    /// Success rate, percent.
    pub fn success_pct(&self) -> f64 {
        100.0 * self.successes as f64 / self.episodes.max(1) as f64
    }
}

/// Wilson score interval (95 %) of `k` successes in `n` trials, percent.
pub fn wilson_95(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 100.0);
    }
    let (k, n, z) = (k as f64, n as f64, 1.959_963_985);
    let p = k / n;
    let d = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / d;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / d;
    (
        100.0 * (centre - half).max(0.0),
        100.0 * (centre + half).min(1.0),
    )
}

/// The report's Markdown; `how` says how the rows were measured (models, scenes, seeds).
pub fn fusion_markdown(rows: &[FusionRow], how: &str) -> String {
    let mut md = String::from("# Table C.4 in simulation: vision, force and their fusion\n\n");
    md.push_str(how.trim());
    md.push_str(
        "\n\n| readings | paper success | ours | 95 % CI | replans / episode | insertions \
         missed |\n|---|---:|---:|---|---:|---:|\n",
    );
    for r in rows {
        let key = format!("c4.{}", r.mode);
        let theirs = paper_value(&key).map_or("—".to_string(), |v| format!("{v:.2} %"));
        let (lo, hi) = wilson_95(r.successes, r.episodes);
        md.push_str(&format!(
            "| {} | {theirs} | {:.2} % ({}/{}) | {lo:.1}–{hi:.1} % | {:.2} | {}/{} |\n",
            r.mode,
            r.success_pct(),
            r.successes,
            r.episodes,
            r.mean_replans,
            r.missed_insertions,
            r.insertions,
        ));
    }
    let get = |m: &str| {
        rows.iter()
            .find(|r| r.mode == m)
            .map(FusionRow::success_pct)
    };
    let margin = |key: &str| paper_value(key).map_or("—".to_string(), |v| format!("{v:+.2}"));
    if let (Some(v), Some(f), Some(b)) = (get("vision"), get("force"), get("fused")) {
        md.push_str(&format!(
            "\nFusion against vision alone: {:+.2} points (paper {}); against force alone: \
             {:+.2} points (paper {}).\n",
            b - v,
            margin("c4.fused_over_vision"),
            b - f,
            margin("c4.fused_over_force"),
        ));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_a_table_value() {
        // 8 of 10: Wilson 95 % interval 49.0 %–94.3 % (standard tables).
        let (lo, hi) = wilson_95(8, 10);
        assert!(
            (lo - 49.0).abs() < 0.1 && (hi - 94.3).abs() < 0.1,
            "{lo} {hi}"
        );
        assert_eq!(wilson_95(0, 0), (0.0, 100.0));
    }

    #[test]
    fn the_table_puts_the_paper_beside_each_row() {
        let row = |mode: &str, successes| FusionRow {
            mode: mode.into(),
            episodes: 10,
            successes,
            mean_replans: 1.0,
            insertions: 12,
            missed_insertions: 2,
        };
        let md = fusion_markdown(
            &[row("vision", 5), row("force", 4), row("fused", 7)],
            "Measured somehow.",
        );
        assert!(md.contains("| vision | 72.39 % | 50.00 % (5/10)"), "{md}");
        assert!(md.contains("| fused | 81.68 % | 70.00 % (7/10)"), "{md}");
        assert!(md.contains("+20.00 points (paper +9.29)"), "{md}");
    }
}
