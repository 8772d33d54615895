//! The Fig. 8 section: success at each tolerance and time per query of every method, per
//! scenario, from each `fig8*.json`; the paper's figures where it places them.

use std::fmt::Write as _;

use serde::Deserialize;
use unbolt_cards::kinn::Scenario;

use super::inputs::Input;
use super::{Comparison, Plot, Provenance, Rendered};
use crate::error::Result;
use crate::fig8::{UNSCOPED, paper_cell};
use crate::format::{opt, pct};
use crate::paper::paper;
use crate::plot::{Axis, Chart, Scale, Series};

/// The part of `bench kinn`'s JSON this section reads.
#[derive(Debug, Deserialize)]
struct Fig8 {
    config: Config,
    rows: Vec<Row>,
    total_wall_s: f64,
    threads: usize,
}

#[derive(Debug, Deserialize)]
struct Config {
    seed: u64,
    queries: usize,
    single_queries: usize,
    refine_steps: usize,
}

#[derive(Debug, Deserialize)]
struct Row {
    method: String,
    scenario: Scenario,
    accuracy: Accuracy,
    time_single_us: Option<f64>,
    time_batched_us: Option<f64>,
}

#[derive(Debug, Deserialize)]
struct Accuracy {
    queries: usize,
    success_coarse: f64,
    success_fine: f64,
    success_exact: f64,
}

/// Position tolerances of the three success columns, millimetres (orientation 2°, 0.1°,
/// 1e-5 rad with them).
const TOLERANCES_MM: [f64; 3] = [5.0, 1.0, 0.01];

pub(super) fn render(found: &[Input]) -> Result<Rendered> {
    let mut out = Rendered::default();
    out.body.push_str(
        "Every method's configuration goes through `verify` in the scenario's work cell on \
         targets none of them trained on: the tool pose (f64 forward kinematics), joint limits \
         and the MAU floor region, the MAU footprint against the pack and the target's \
         clearance, the UR10e's link capsules and the tool against the pack and the floor, and \
         self-collision (for DC the closed-form arm from the predicted base). Reports measured \
         before that judgement (their producer predates it) counted answers that only met the \
         pose and the limits. Success at 5 mm/2° (the paper's \
         criterion), 1 mm/0.1° and 1e-5 m/1e-5 rad; time per query one at a time (*single*) and \
         in batches of 1024 (*batched*).\n",
    );
    for input in found {
        let r: Fig8 = input.view()?;
        let stem = input.file.trim_end_matches(".json");
        let _ = write!(out.body, "\n### `{}`\n\n", input.file);
        for scenario in Scenario::ALL {
            let rows: Vec<&Row> = r
                .rows
                .iter()
                .filter(|row| row.scenario == scenario)
                .collect();
            if rows.is_empty() {
                continue;
            }
            let _ = write!(
                out.body,
                "**{} ({})**\n\n| method | 5 mm/2° (%) | paper (%) | 1 mm/0.1° (%) | 1e-5 (%) | \
                 single (µs) | batched (µs) | queries |\n|---|---:|---:|---:|---:|---:|---:|---:|\n",
                scenario.paper_label(),
                scenario.name()
            );
            for row in &rows {
                let a = &row.accuracy;
                let cell = paper_cell(&row.method, scenario);
                let _ = writeln!(
                    out.body,
                    "| {} | {} | {} | {} | {} | {} | {} | {} |",
                    row.method,
                    pct(a.success_coarse),
                    cell.map_or("—".to_string(), |p| p.value.to_string()),
                    pct(a.success_fine),
                    pct(a.success_exact),
                    opt(row.time_single_us, 1.0, 2),
                    opt(row.time_batched_us, 1.0, 2),
                    a.queries
                );
                if let Some(p) = cell {
                    out.comparisons.push(Comparison {
                        what: format!(
                            "{} success at 5 mm/2°, {} (`{}`)",
                            row.method,
                            scenario.paper_label(),
                            input.file
                        ),
                        paper: p,
                        ours: Some(100.0 * a.success_coarse),
                    });
                }
            }
            out.body.push('\n');
            out.plots.push(success_plot(stem, scenario, &rows));
        }
        out.plots.push(latency_plot(stem, &r.rows));
        out.provenance.push(Provenance {
            config: format!(
                "{} targets per scenario, {} timed one at a time, {} refinement steps, {} threads",
                r.config.queries, r.config.single_queries, r.config.refine_steps, r.threads
            ),
            seed: r.config.seed.to_string(),
            wall_s: Some(r.total_wall_s),
        });
    }
    // The figures the paper gives without a scenario: quoted, compared with nothing.
    let mut seen = Vec::new();
    for (key, method) in UNSCOPED {
        if let Some(p) = paper(key).filter(|p| !seen.contains(&p.key)) {
            seen.push(p.key);
            out.comparisons.push(Comparison {
                what: format!("{method} (the paper names no scenario, so no cell of ours)"),
                paper: p,
                ours: None,
            });
        }
    }
    Ok(out)
}

fn success_plot(stem: &str, scenario: Scenario, rows: &[&Row]) -> Plot {
    let mut series: Vec<Series> = rows
        .iter()
        .map(|row| {
            let a = &row.accuracy;
            let rates = [a.success_coarse, a.success_fine, a.success_exact];
            Series::line(
                row.method.clone(),
                TOLERANCES_MM
                    .iter()
                    .zip(rates)
                    .map(|(t, s)| (*t, 100.0 * s))
                    .collect(),
            )
        })
        .collect();
    let paper_points: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|row| paper_cell(&row.method, scenario))
        .map(|p| (TOLERANCES_MM[0], p.value))
        .collect();
    if !paper_points.is_empty() {
        series.push(Series::points("paper (Fig. 8)", paper_points).dashed());
    }
    Plot {
        file: format!("{stem}-success-{}.png", scenario.name()),
        caption: format!(
            "{}: success against tolerance, every method of `{stem}.json` (hollow: the paper)",
            scenario.paper_label()
        ),
        chart: Chart {
            title: format!("Fig. 8, {}: success vs tolerance", scenario.paper_label()),
            x: Axis {
                label: "position tolerance (mm; with 2°, 0.1°, 1e-5 rad)".into(),
                scale: Scale::Log,
            },
            y: Axis {
                label: "success (%)".into(),
                scale: Scale::Linear {
                    range: Some((0.0, 100.0)),
                },
            },
            series,
        },
    }
}

fn latency_plot(stem: &str, rows: &[Row]) -> Plot {
    let mut methods: Vec<String> = Vec::new();
    for row in rows {
        if !methods.contains(&row.method) {
            methods.push(row.method.clone());
        }
    }
    let slot = |m: &str| methods.iter().position(|x| x == m).unwrap_or(0) as f64;
    let mut series: Vec<Series> = Scenario::ALL
        .into_iter()
        .filter(|s| rows.iter().any(|r| r.scenario == *s))
        .map(|s| {
            let points = rows
                .iter()
                .filter(|r| r.scenario == s)
                .filter_map(|r| r.time_single_us.map(|t| (t, slot(&r.method))))
                .collect();
            Series::points(s.paper_label(), points)
        })
        .collect();
    // The paper's times (milliseconds, no scenario named), for the methods we also run.
    let paper_points: Vec<(f64, f64)> = UNSCOPED
        .iter()
        .filter_map(|(key, method)| Some((paper(key)?, *method)))
        .filter(|(p, method)| p.unit == "ms" && methods.iter().any(|m| m == method))
        .map(|(p, method)| (p.value * 1e3, slot(method)))
        .collect();
    if !paper_points.is_empty() {
        series.push(Series::points("paper (no scenario named)", paper_points).dashed());
    }
    Plot {
        file: format!("{stem}-latency.png"),
        caption: format!(
            "Time per query, one query at a time, every method of `{stem}.json` (log scale; \
             hollow: the paper's times)"
        ),
        chart: Chart {
            title: "Fig. 8: time per query (batch 1)".into(),
            x: Axis {
                label: "time per query (µs, log)".into(),
                scale: Scale::Log,
            },
            y: Axis {
                label: "method".into(),
                scale: Scale::Categories(methods),
            },
            series,
        },
    }
}
