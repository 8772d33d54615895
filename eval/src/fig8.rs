//! The Fig. 8 report: KINN and its baselines per control scenario, the paper's figures where
//! the paper places them.

use std::path::Path;

use unbolt_cards::kinn::Scenario;
use unbolt_kinn::{Fig8Report, Latency, SeedKind, SpeedComparison};

use crate::format::{DEG, opt, pct};
use crate::fusion::wilson_95;
use crate::paper::{PaperNumber, paper};

/// The paper's success figure for a method on a scenario, where the paper names the method
/// *and* the scenario (only KINN in the two WBC scenarios).
pub(crate) fn paper_cell(method: &str, scenario: Scenario) -> Option<&'static PaperNumber> {
    match (method, scenario) {
        ("KINN", Scenario::MauWbc) => paper("fig8.kinn.9dof-wbc.success"),
        ("KINN", Scenario::SauWbc) => paper("fig8.kinn.6dof-wbc.success"),
        _ => None,
    }
}

/// The paper's figures that name a method but no scenario, with our method of that name:
/// printed as a footnote, not in a cell.
pub(crate) const UNSCOPED: [(&str, &str); 6] = [
    ("fig8.rs.success", "RS"),
    ("fig8.rs+jacobian.success", "RS + Jacobian"),
    ("fig8.rs+jacobian.time", "RS + Jacobian"),
    ("fig8.ann.success", "ANN"),
    ("fig8.ddpg.success", "DDPG"),
    ("fig8.kinn.inference", "KINN"),
];

/// The Markdown of a Fig. 8 report produced from `config`.
pub fn fig8_markdown(report: &Fig8Report, config: &Path) -> String {
    let c = &report.config;
    let mut md = format!(
        "# Fig. 8: KINN and the baselines\n\n\
         Produced by `unbolt bench kinn --config {}` in {:.0} s on {} threads. Every method is \
         judged the same way: the configuration it returns goes through the kinematics crate's \
         `verify` in the scenario's work cell, and a success passes all of it: the tool pose \
         within tolerance (f64 forward kinematics), joint limits and the MAU floor region, the \
         MAU footprint against the pack and the target's clearance, the UR10e's link capsules \
         and the tool against the pack box and the floor, and self-collision (for DC the \
         closed-form arm from the predicted base, every branch verified). Network methods and \
         the closed form run on {} evaluation targets per scenario drawn by the scenario's own \
         target sampler with the benchmark's seed, so they never saw them in training. \
         Success is given at 5 mm/2° (the paper's criterion), 1 mm/0.1° and 1e-5 m/1e-5 rad.\n\n\
         Times come from one harness for every row but RS and RS + Jacobian: {} warm-up \
         queries and one untimed batched pass, then {} timed passes; *single* is the median \
         per-query latency of {} queries solved one at a time (batch 1; the spread in brackets \
         is the 25th–75th percentile over every query and pass), *batched* the median over the \
         passes of the wall time of all {} targets solved at once divided by their number \
         (network forward passes in batches of 1024, everything after them on every core; \
         spread: fastest–slowest pass). Each row's timed work is all it does per query: \
         encoding the pose, the network's forward pass and decoding (network rows), the \
         nearest-neighbour lookup (nearest-target rows), the Levenberg–Marquardt refinement or \
         the closed-form arm, the verified fallback where the row has one, and the verification \
         in the work cell. RS and RS + Jacobian run each query to its stop or its time limit \
         once: their times are the mean per query. The paper column holds a figure only where \
         the paper names both the method and the scenario; its other figures are quoted below \
         the tables.\n\n",
        config.display(),
        report.total_wall_s,
        report.threads,
        c.queries,
        c.timing.warmup,
        c.timing.repeats,
        c.single_queries,
        c.queries,
    );
    for scenario in Scenario::ALL {
        let rows: Vec<_> = report
            .rows
            .iter()
            .filter(|r| r.scenario == scenario)
            .collect();
        if rows.is_empty() {
            continue;
        }
        md.push_str(&format!(
            "## {} ({})\n\n| method | success 5 mm/2° (%) | 95 % CI (%) | paper (%) | 1 mm/0.1° (%) | \
             1e-5 (%) | pos p50 / p99 (mm) | ori p50 / p99 (°) | base clear (%) | single (µs) | \
             batched (µs) | train (s) |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            scenario.paper_label(),
            scenario.name()
        ));
        for r in &rows {
            let a = &r.accuracy;
            md.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} / {} | {} / {} | {} | {} | {} | {} |\n",
                r.method,
                pct(a.success_coarse),
                ci95(a.success_coarse, a.queries),
                paper_cell(&r.method, r.scenario)
                    .map_or("—".into(), |p| format!("{:.2}", p.value)),
                pct(a.success_fine),
                pct(a.success_exact),
                opt(a.position_p50_m, 1e3, 3),
                opt(a.position_p99_m, 1e3, 3),
                opt(a.orientation_p50_rad, DEG, 3),
                opt(a.orientation_p99_rad, DEG, 3),
                if scenario == Scenario::SauWbc {
                    "—".to_string()
                } else {
                    pct(a.base_clear)
                },
                r.timing.as_ref().map_or_else(
                    || opt(r.time_single_us, 1.0, 2),
                    |t| spread(&t.single, Spread::Quartiles)
                ),
                r.timing.as_ref().map_or_else(
                    || opt(r.time_batched_us, 1.0, 2),
                    |t| spread(&t.batched, Spread::Range)
                ),
                opt(r.train_s, 1.0, 1),
            ));
        }
        md.push_str("\nHow each row was measured:\n\n");
        for r in &rows {
            md.push_str(&format!(
                "- {}: {}; {} queries.\n",
                r.method, r.note, r.accuracy.queries
            ));
        }
        md.push('\n');
        md.push_str(&tuning_section(report, scenario));
        md.push_str(&seeded_section(report, scenario));
    }
    md.push_str(&verdict_section(report));
    md.push_str("## The paper's other Fig. 8 figures\n\nThe paper (§5.2) gives these without naming the scenario, so no cell above holds them:\n\n");
    for (key, _) in UNSCOPED {
        if let Some(p) = paper(key) {
            md.push_str(&format!(
                "- {} {} ({}): \"{}\"{}\n",
                p.value,
                p.unit,
                p.source,
                p.wording.unwrap_or_default(),
                p.note.map_or(String::new(), |n| format!(" ({n})"))
            ));
        }
    }
    md.push_str(&format!(
        "\n## Training\n\nKINN training phase: {:.1} s wall ({}).\n\n\
         | scenario | run | input | steps | parameters | train wall (s) | run dir |\n\
         |---|---|---|---|---|---|---|\n",
        report.kinn_training_wall_s,
        if c.parallel_training {
            "scenarios trained in parallel threads"
        } else {
            "scenarios trained one after another"
        }
    ));
    for t in &report.training {
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.1}{} | `{}` |\n",
            t.scenario,
            t.label,
            t.orientation.name(),
            t.steps,
            t.parameters,
            t.train_wall_s,
            if t.reused {
                " (reused finished run)"
            } else {
                ""
            },
            t.run_dir.display()
        ));
    }
    md
}

/// The Wilson 95 % interval of a success rate over `n` queries, `lo–hi` in percent.
fn ci95(rate: f64, n: usize) -> String {
    let (lo, hi) = wilson_95((rate * n as f64).round() as usize, n);
    format!("{lo:.2}–{hi:.2}")
}

/// The learned baselines' searches on one scenario: validation success of every trial, the
/// winner marked.
fn tuning_section(report: &Fig8Report, scenario: Scenario) -> String {
    let mut md = String::new();
    for row in report.tuning.iter().filter(|t| t.scenario == scenario) {
        let t = &row.search;
        let mut batches: Vec<usize> = t.trials.iter().map(|x| x.batch).collect();
        batches.sort_unstable();
        batches.dedup();
        let mut lrs: Vec<f64> = t.trials.iter().map(|x| x.lr).collect();
        lrs.dedup();
        md.push_str(&format!(
            "### {}: {} search\n\nValidation success at 5 mm/2° (%) after {} updates per trial \
             (* the winner, trained again at {} updates; — diverged); {:.0} s of trials{}.\n\n\
             | learning rate |{}\n|---|{}\n",
            scenario.paper_label(),
            row.method,
            t.trials.first().map_or(0, |x| x.updates),
            t.updates,
            t.search_wall_s,
            if t.reused {
                ", reused from a finished search"
            } else {
                ""
            },
            batches
                .iter()
                .map(|b| format!(" batch {b} |"))
                .collect::<String>(),
            "---|".repeat(batches.len()),
        ));
        for lr in lrs {
            md.push_str(&format!("| {lr:e} |"));
            for &b in &batches {
                let cell = t
                    .trials
                    .iter()
                    .enumerate()
                    .find(|(_, x)| x.lr == lr && x.batch == b)
                    .map_or(" |".to_string(), |(i, x)| {
                        let v = x
                            .validation
                            .as_ref()
                            .map_or("—".into(), |a| pct(a.success_coarse));
                        format!(" {v}{} |", if i == t.pick { " *" } else { "" })
                    });
                md.push_str(&cell);
            }
            md.push('\n');
        }
        md.push('\n');
    }
    md
}

/// Which spread a latency cell shows beside its median.
#[derive(Clone, Copy)]
enum Spread {
    /// 25th–75th percentile.
    Quartiles,
    /// Fastest–slowest sample.
    Range,
}

/// `median [lo–hi]` in microseconds.
fn spread(l: &Latency, which: Spread) -> String {
    let (lo, hi) = match which {
        Spread::Quartiles => (l.p25_us, l.p75_us),
        Spread::Range => (l.min_us, l.max_us),
    };
    format!("{:.2} [{lo:.2}–{hi:.2}]", l.median_us)
}

/// The rows that isolate the network on one scenario, with how their starts were made.
fn seeded_section(report: &Fig8Report, scenario: Scenario) -> String {
    let rows: Vec<_> = report
        .seeded
        .iter()
        .filter(|r| r.scenario == scenario)
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let mut md = format!(
        "### {}: what the network adds\n\nEvery start goes through the same pipeline and the \
         same verification as KINN's answers: a constant seed, the nearest training target's \
         solution, or the network's answer, then {}. Single: median [25th–75th percentile] per \
         query; batched: median [fastest–slowest pass]. Fallback: {}.\n\n\
         | start + refinement | mean LM iterations | 5 mm/2° (%) | 1 mm/0.1° (%) | 1e-5 (%) | \
         pos p50 / p99 (mm) | base clear (%) | single (µs) | batched (µs) | fallback answers |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
        scenario.paper_label(),
        if scenario == Scenario::MauDc {
            "the closed-form arm from the base, every branch verified (DC has no LM step)"
        } else {
            "at most K Levenberg–Marquardt steps, each clamped to the limits, stopping inside \
             1e-6 m / 1e-6 rad (K = 0: the start judged as it is, not even clamped)"
        },
        rows[0].fallback_policy
    );
    for r in &rows {
        let a = &r.accuracy;
        md.push_str(&format!(
            "| {} | {:.2} | {} | {} | {} | {} / {} | {} | {} | {} | {} |\n",
            r.method,
            r.mean_lm_iterations,
            pct(a.success_coarse),
            pct(a.success_fine),
            pct(a.success_exact),
            opt(a.position_p50_m, 1e3, 3),
            opt(a.position_p99_m, 1e3, 3),
            if scenario == Scenario::SauWbc {
                "—".to_string()
            } else {
                pct(a.base_clear)
            },
            spread(&r.timing.single, Spread::Quartiles),
            spread(&r.timing.batched, Spread::Range),
            r.fallback_answers
        ));
    }
    md.push_str("\nStarts:\n\n");
    for kind in SeedKind::ALL {
        if let Some(r) = rows.iter().find(|r| r.seed == kind) {
            md.push_str(&format!("- {}: {}.\n", kind.label(scenario), r.note));
        }
    }
    if let Some(s) = report.seeds.iter().find(|s| s.scenario == scenario) {
        let start: Vec<String> = s.constant.start.iter().map(|v| format!("{v:.4}")).collect();
        md.push_str(&format!(
            "- the constant start: [{}]; {} training targets with a verified solution ({} left \
             out).\n",
            start.join(", "),
            s.training_targets,
            s.rejected_training_targets
        ));
    }
    md.push('\n');
    md
}

/// One comparison as a sentence.
fn comparison_sentence(c: &SpeedComparison) -> String {
    let other = c.against.label(c.scenario);
    let word = |f: Option<bool>| {
        if f == Some(true) {
            "faster"
        } else {
            "not faster"
        }
    };
    match (&c.success, &c.kinn, &c.other) {
        (Some(level), Some(k), Some(o)) => format!(
            "at {} ({} % success or more, the highest both reach) KINN's cheapest row is \
             \"{}\" ({:.2} µs single, {:.2} µs batched, {:.2} LM iterations) and {other}'s \
             \"{}\" ({:.2} µs single, {:.2} µs batched, {:.2} LM iterations): KINN is {} one \
             query at a time and {} in batches",
            c.tolerance,
            pct(*level),
            k.method,
            k.single_median_us,
            k.batched_median_us,
            k.mean_lm_iterations,
            o.method,
            o.single_median_us,
            o.batched_median_us,
            o.mean_lm_iterations,
            word(c.kinn_faster_single),
            word(c.kinn_faster_batched),
        ),
        _ => format!(
            "at {} KINN or the {other} reaches no success with any K: no comparison",
            c.tolerance
        ),
    }
}

/// Where KINN + K LM is faster per query than a constant seed + LM at equal success, from the
/// measured rows.
fn verdict_section(report: &Fig8Report) -> String {
    if report.speed.is_empty() {
        return String::new();
    }
    let mut md = String::from(
        "## Is the network worth it?\n\nFor each scenario and tolerance: the highest success \
         that both KINN and the other start reach with some K of the seeded rows, and each \
         one's cheapest row (lowest median single-query latency) at that success or more. \
         \"Faster\" compares the medians of the same harness.\n\n",
    );
    let faster: Vec<String> = Scenario::ALL
        .into_iter()
        .filter_map(|s| {
            let tolerances: Vec<&str> = report
                .speed
                .iter()
                .filter(|c| {
                    c.scenario == s
                        && c.against == SeedKind::Constant
                        && c.kinn_faster_single == Some(true)
                })
                .map(|c| c.tolerance.as_str())
                .collect();
            (!tolerances.is_empty())
                .then(|| format!("{} (at {})", s.paper_label(), tolerances.join(", ")))
        })
        .collect();
    md.push_str(&if faster.is_empty() {
        "**KINN + K LM is not faster per query than a constant seed + LM at equal success on \
         any scenario measured here.**\n\n"
            .to_string()
    } else {
        format!(
            "**KINN + K LM is faster per query (batch 1) than a constant seed + LM at equal \
             success on {}; at every other scenario and tolerance measured here it is not.**\n\n",
            faster.join("; ")
        )
    });
    for scenario in Scenario::ALL {
        let here: Vec<_> = report
            .speed
            .iter()
            .filter(|c| c.scenario == scenario)
            .collect();
        if here.is_empty() {
            continue;
        }
        md.push_str(&format!("{}:\n\n", scenario.paper_label()));
        for c in here {
            md.push_str(&format!(
                "- against the {}: {}.\n",
                c.against.label(scenario),
                comparison_sentence(c)
            ));
        }
        md.push('\n');
    }
    md
}
