//! The paper's reference numbers, in one table. Every report that puts the paper's figure
//! beside ours takes it from here, by key; where the paper's text is ambiguous about what a
//! number measures, the entry quotes its wording.

/// One number the paper reports.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PaperNumber {
    /// Stable key (`fig8.kinn.9dof-wbc.success`).
    pub key: &'static str,
    /// Where in the paper (`Fig. 8, §5.2`).
    pub source: &'static str,
    /// The value, in `unit`.
    pub value: f64,
    /// `%`, `points` (percentage points), `ms`, `mm`, `deg`, `replans/task`, `tasks`, `rules`.
    pub unit: &'static str,
    /// The paper's own words where the number's scope is not a table cell, verbatim.
    pub wording: Option<&'static str>,
    /// What the wording leaves open (our note, not the paper's words).
    pub note: Option<&'static str>,
}

const fn n(key: &'static str, source: &'static str, value: f64, unit: &'static str) -> PaperNumber {
    PaperNumber {
        key,
        source,
        value,
        unit,
        wording: None,
        note: None,
    }
}

const fn q(
    key: &'static str,
    source: &'static str,
    value: f64,
    unit: &'static str,
    wording: &'static str,
) -> PaperNumber {
    PaperNumber {
        key,
        source,
        value,
        unit,
        wording: Some(wording),
        note: None,
    }
}

/// A quoted number whose wording leaves its scope open; `note` says what is open.
const fn qn(
    key: &'static str,
    source: &'static str,
    value: f64,
    unit: &'static str,
    wording: &'static str,
    note: &'static str,
) -> PaperNumber {
    PaperNumber {
        key,
        source,
        value,
        unit,
        wording: Some(wording),
        note: Some(note),
    }
}

/// Every reference number, grouped by artefact.
pub const PAPER: &[PaperNumber] = &[
    // === Fig. 8 and §5.2: motion planning ===
    q(
        "fig8.kinn.9dof-wbc.success",
        "§5.2, Fig. 8",
        98.36,
        "%",
        "the proposed method attains accuracies of 98.36% and 99.45% in the 9DoF-WBC and \
         6DoF-WBC settings, respectively",
    ),
    q(
        "fig8.kinn.6dof-wbc.success",
        "§5.2, Fig. 8",
        99.45,
        "%",
        "the proposed method attains accuracies of 98.36% and 99.45% in the 9DoF-WBC and \
         6DoF-WBC settings, respectively",
    ),
    qn(
        "fig8.kinn.inference",
        "§5.2, Fig. 8",
        184.76,
        "ms",
        "while also exhibiting the fastest inference time of 184.76 ms",
        "no scenario named",
    ),
    qn(
        "fig8.rs.success",
        "§5.2, Fig. 8",
        4.84,
        "%",
        "Due to its purely random nature, the RS method achieves a maximum accuracy of only \
         4.84%",
        "a maximum over the three scenarios; which one is not said",
    ),
    qn(
        "fig8.rs+jacobian.success",
        "§5.2, Fig. 8",
        36.61,
        "%",
        "Incorporating Jacobian iteration improves the accuracy to 36.61%",
        "no scenario named",
    ),
    qn(
        "fig8.rs+jacobian.time",
        "§5.2, Fig. 8",
        6726.17,
        "ms",
        "Incorporating Jacobian iteration improves the accuracy to 36.61%, with an average \
         computation time of 6726.17 ms",
        "no scenario named",
    ),
    qn(
        "fig8.ann.success",
        "§5.2, Fig. 8",
        60.49,
        "%",
        "ANN learns kinematic mappings from data, and DDPG leverages deep reinforcement \
         learning to approximate deterministic policies by maximizing cumulative rewards, \
         achieving accuracies of 60.49% and 90.47%, respectively",
        "no scenario named",
    ),
    qn(
        "fig8.ddpg.success",
        "§5.2, Fig. 8",
        90.47,
        "%",
        "ANN learns kinematic mappings from data, and DDPG leverages deep reinforcement \
         learning to approximate deterministic policies by maximizing cumulative rewards, \
         achieving accuracies of 60.49% and 90.47%, respectively",
        "no scenario named",
    ),
    // === Table 2: task planning (GPT-4 agents) ===
    n("table2.single.none", "Table 2", 30.1, "%"),
    n("table2.single.scene", "Table 2", 37.2, "%"),
    n("table2.single.character", "Table 2", 22.1, "%"),
    n("table2.single.prior_example", "Table 2", 58.5, "%"),
    n("table2.single.character+scene", "Table 2", 24.2, "%"),
    n(
        "table2.single.prior_example+character",
        "Table 2",
        53.9,
        "%",
    ),
    n("table2.multi.heuristic_search", "Table 2", 68.4, "%"),
    n("table2.multi.symbol_checker", "Table 2", 99.6, "%"),
    n("table2.multi.task_assignment", "Table 2", 53.6, "%"),
    n("table2.multi.all_agents", "Table 2", 100.0, "%"),
    // === Table 3: continual learning ===
    n("table3.iter0.tasks", "Table 3", 131.0, "tasks"),
    n("table3.iter0.success", "Table 3", 81.68, "%"),
    n("table3.iter0.replans", "Table 3", 3.389, "replans/task"),
    n("table3.iter1.tasks", "Table 3", 162.0, "tasks"),
    n("table3.iter1.success", "Table 3", 89.51, "%"),
    n("table3.iter1.replans", "Table 3", 2.648, "replans/task"),
    n("table3.iter2.tasks", "Table 3", 62.0, "tasks"),
    n("table3.iter2.success", "Table 3", 100.0, "%"),
    n("table3.iter2.replans", "Table 3", 1.984, "replans/task"),
    n("table3.iter3.tasks", "Table 3", 39.0, "tasks"),
    n("table3.iter3.success", "Table 3", 100.0, "%"),
    n("table3.iter3.replans", "Table 3", 1.128, "replans/task"),
    // === Table C.4: perception modalities at iteration 0 ===
    n("c4.vision", "Table C.4", 72.39, "%"),
    n("c4.force", "Table C.4", 70.51, "%"),
    n("c4.fused", "Table C.4", 81.68, "%"),
    qn(
        "c4.fused_over_vision",
        "Appendix C.1",
        9.29,
        "points",
        "vision-force fusion improves the initial task success rate by +9.29% compared to \
         vision-only perception and +11.17% compared to force-only perception",
        "the difference of Table C.4's fused and vision-only success rates",
    ),
    qn(
        "c4.fused_over_force",
        "Appendix C.1",
        11.17,
        "points",
        "vision-force fusion improves the initial task success rate by +9.29% compared to \
         vision-only perception and +11.17% compared to force-only perception",
        "the difference of Table C.4's fused and force-only success rates",
    ),
    // === Table C.5: vision pose error under incremental training ===
    n("c5.1000.pos_rmse", "Table C.5", 8.78, "mm"),
    n("c5.1000.pos_mae", "Table C.5", 7.34, "mm"),
    n("c5.1000.ori_rmse", "Table C.5", 5.39, "deg"),
    n("c5.1000.ori_mae", "Table C.5", 2.52, "deg"),
    n("c5.2000.pos_rmse", "Table C.5", 3.81, "mm"),
    n("c5.2000.pos_mae", "Table C.5", 3.19, "mm"),
    n("c5.2000.ori_rmse", "Table C.5", 3.60, "deg"),
    n("c5.2000.ori_mae", "Table C.5", 2.14, "deg"),
    n("c5.3000.pos_rmse", "Table C.5", 2.53, "mm"),
    n("c5.3000.pos_mae", "Table C.5", 2.10, "mm"),
    n("c5.3000.ori_rmse", "Table C.5", 2.68, "deg"),
    n("c5.3000.ori_mae", "Table C.5", 1.68, "deg"),
    n("c5.4000.pos_rmse", "Table C.5", 1.71, "mm"),
    n("c5.4000.pos_mae", "Table C.5", 1.43, "mm"),
    n("c5.4000.ori_rmse", "Table C.5", 2.12, "deg"),
    n("c5.4000.ori_mae", "Table C.5", 1.30, "deg"),
    n("c5.5000.pos_rmse", "Table C.5", 1.19, "mm"),
    n("c5.5000.pos_mae", "Table C.5", 0.99, "mm"),
    n("c5.5000.ori_rmse", "Table C.5", 1.13, "deg"),
    n("c5.5000.ori_mae", "Table C.5", 0.87, "deg"),
    // === Table C.6: force pose error under incremental training ===
    n("c6.880.pos_rmse", "Table C.6", 0.785, "mm"),
    n("c6.880.ori_rmse", "Table C.6", 0.323, "deg"),
    q(
        "c6.1760.pos_rmse",
        "Table C.6",
        0.595,
        "mm",
        "printed as 2760 samples, between 880 and 2640; the sizes are multiples of 880, so \
         read as 1760",
    ),
    q(
        "c6.1760.ori_rmse",
        "Table C.6",
        0.287,
        "deg",
        "printed as 2760 samples, between 880 and 2640; the sizes are multiples of 880, so \
         read as 1760",
    ),
    n("c6.2640.pos_rmse", "Table C.6", 0.481, "mm"),
    n("c6.2640.ori_rmse", "Table C.6", 0.276, "deg"),
    n("c6.3520.pos_rmse", "Table C.6", 0.442, "mm"),
    n("c6.3520.ori_rmse", "Table C.6", 0.271, "deg"),
    n("c6.4400.pos_rmse", "Table C.6", 0.433, "mm"),
    n("c6.4400.ori_rmse", "Table C.6", 0.268, "deg"),
    // === §5.4: deployment ===
    n("deploy.single_robot", "§5.4", 98.75, "%"),
    n("deploy.multi_robot", "§5.4", 98.5, "%"),
    // === Appendix B: rules ===
    n("appb.rcr", "Appendix B.1", 100.0, "%"),
    q(
        "appb.rules_covered",
        "Appendix B.1",
        24.0,
        "rules",
        "all 24 rule types were verified in runtime execution without bypass",
    ),
    q(
        "appb.rrcr",
        "Appendix B.2",
        100.0,
        "%",
        "all 24 rule types were verified in runtime execution without bypass, yielding \
         near-perfect compliance",
    ),
];

/// The reference number with `key`, if the paper reports one.
pub fn paper(key: &str) -> Option<&'static PaperNumber> {
    PAPER.iter().find(|p| p.key == key)
}

/// The value with `key` (`None` where the paper gives no number).
pub fn paper_value(key: &str) -> Option<f64> {
    paper(key).map(|p| p.value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_unique_and_units_known() {
        let mut keys: Vec<&str> = PAPER.iter().map(|p| p.key).collect();
        keys.sort_unstable();
        let before = keys.len();
        keys.dedup();
        assert_eq!(before, keys.len(), "a key appears twice");
        for p in PAPER {
            assert!(
                [
                    "%",
                    "points",
                    "ms",
                    "mm",
                    "deg",
                    "replans/task",
                    "tasks",
                    "rules"
                ]
                .contains(&p.unit),
                "{}: unit {}",
                p.key,
                p.unit
            );
            assert!(p.value.is_finite() && p.value >= 0.0);
        }
        // Spot checks against the paper's text.
        assert_eq!(paper_value("fig8.kinn.9dof-wbc.success"), Some(98.36));
        assert_eq!(paper_value("c5.5000.pos_rmse"), Some(1.19));
        assert_eq!(paper_value("table3.iter3.replans"), Some(1.128));
        assert_eq!(paper_value("fig8.kinn.9dof-dc.success"), None);
        // The fusion margins are the differences of Table C.4's rows.
        for (margin, alone) in [
            ("c4.fused_over_vision", "c4.vision"),
            ("c4.fused_over_force", "c4.force"),
        ] {
            let difference = paper_value("c4.fused").unwrap() - paper_value(alone).unwrap();
            assert!(
                (paper_value(margin).unwrap() - difference).abs() < 1e-9,
                "{margin}"
            );
        }
    }
}
