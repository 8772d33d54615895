//! The sections built from episodes in the perceiving cell: Table 3 (`eval continual`), §5.4
//! (`eval deployment`) and Table C.4 (`eval fusion`), each row with its Wilson 95 % interval
//! beside the paper's figure.

use std::fmt::Write as _;

use serde::Deserialize;

use super::inputs::Input;
use super::{Comparison, Plot, Provenance, Rendered};
use crate::error::Result;
use crate::fusion::wilson_95;
use crate::paper::paper;
use crate::plot::{Axis, Chart, Scale, Series};

/// Success percent of `k` of `n`, with the count.
fn success(k: usize, n: usize) -> String {
    format!("{:.2} ({k}/{n})", 100.0 * k as f64 / n.max(1) as f64)
}

fn ci(k: usize, n: usize) -> String {
    let (lo, hi) = wilson_95(k, n);
    format!("{lo:.1}–{hi:.1}")
}

fn num(v: Option<f64>, digits: usize) -> String {
    v.filter(|x| x.is_finite())
        .map_or("—".into(), |x| format!("{x:.digits$}"))
}

/// The flags of the `unbolt eval <verb>` command that the report's `how` line quotes as the
/// one that measured it, in backticks; `the defaults` when it had none.
fn measured_flags(how: &str, verb: &str) -> String {
    let command = format!("unbolt eval {verb}");
    let Some(rest) = how
        .find(&format!("`{command}"))
        .map(|at| &how[at + 1 + command.len()..])
    else {
        return "not recorded".into();
    };
    match rest.split('`').next().map(str::trim) {
        Some("") | None => "the defaults".into(),
        Some(flags) => format!("`{flags}`"),
    }
}

/// The seeds of the runs, once each, in their order.
fn seeds(all: impl Iterator<Item = Option<u64>>) -> String {
    let mut seen: Vec<String> = Vec::new();
    for s in all {
        let s = s.map_or("not recorded".to_string(), |s| s.to_string());
        if !seen.contains(&s) {
            seen.push(s);
        }
    }
    if seen.is_empty() {
        "not recorded".into()
    } else {
        seen.join(", ")
    }
}

fn percent_axis(label: &str) -> Axis {
    Axis {
        label: label.into(),
        scale: Scale::Linear {
            range: Some((0.0, 100.0)),
        },
    }
}

// === Table 3 ===

/// The part of `eval continual`'s JSON this section reads.
#[derive(Debug, Deserialize)]
struct Continual {
    rows: Vec<IterationRow>,
    nights: Vec<Night>,
    how: String,
}

#[derive(Debug, Deserialize)]
struct IterationRow {
    iteration: usize,
    tasks: usize,
    successes: usize,
    /// `null` in the JSON where no task ran.
    mean_replans: Option<f64>,
    models: String,
    gate: Vec<String>,
}

#[derive(Debug, Deserialize)]
struct Night {
    wall_s: f64,
    steps: NightSteps,
}

#[derive(Debug, Deserialize)]
struct NightSteps {
    episodes: NightEpisodes,
}

#[derive(Debug, Deserialize)]
struct NightEpisodes {
    seed: Option<u64>,
}

pub(super) fn table3(input: &Input) -> Result<Rendered> {
    let r: Continual = input.view()?;
    let mut out = Rendered::default();
    out.body.push_str(
        "Iteration k is one night of the nightly job: single-screw tasks in the perceiving \
         cell with the models current at its start, then backward-correction relabelling of \
         their logs, retraining of each network whose pool grew, and the promotion gate on a \
         held-out line set, so iteration k + 1 runs with what the gate promoted. A task \
         succeeds when its goal is observed; success with its Wilson 95 % interval. The paper \
         counted real tasks on the line, a different number each iteration; ours are \
         simulated, with a fixed count.\n\n\
         | iteration | tasks | success (%) | 95 % CI (%) | replans/task | paper tasks | \
         paper success (%) | paper replans/task | models | gate |\n\
         |---:|---:|---:|---|---:|---:|---:|---:|---|---|\n",
    );
    let key = |k: usize, what: &str| paper(&format!("table3.iter{k}.{what}"));
    for row in &r.rows {
        let k = row.iteration;
        let _ = writeln!(
            out.body,
            "| {k} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            row.tasks,
            success(row.successes, row.tasks),
            ci(row.successes, row.tasks),
            num(row.mean_replans, 3),
            num(key(k, "tasks").map(|p| p.value), 0),
            num(key(k, "success").map(|p| p.value), 2),
            num(key(k, "replans").map(|p| p.value), 3),
            row.models,
            if row.gate.is_empty() {
                "— (not retrained)".to_string()
            } else {
                row.gate.join("; ")
            },
        );
        let pct = 100.0 * row.successes as f64 / row.tasks.max(1) as f64;
        for (what, name, ours) in [
            ("tasks", "tasks", Some(row.tasks as f64)),
            ("success", "task success", Some(pct)),
            ("replans", "replans per task", row.mean_replans),
        ] {
            if let Some(p) = key(k, what) {
                out.comparisons.push(Comparison {
                    what: format!("iteration {k}, {name}"),
                    paper: p,
                    ours: ours.filter(|x| x.is_finite()),
                });
            }
        }
    }
    let decisions: Vec<&String> = r.rows.iter().flat_map(|row| &row.gate).collect();
    let promoted = decisions
        .iter()
        .filter(|d| d.ends_with(" promoted"))
        .count();
    let _ = writeln!(
        out.body,
        "\nThe gate promoted {promoted} of the {} candidates it judged (each network's decision \
         per iteration is in the gate column; the held-out errors behind them are in \
         `table3.md`).",
        decisions.len()
    );
    // One slot per iteration, in the rows' order.
    let series = |pick: fn(&IterationRow) -> Option<f64>| -> Vec<(f64, f64)> {
        r.rows
            .iter()
            .enumerate()
            .filter_map(|(slot, row)| Some((slot as f64, pick(row).filter(|x| x.is_finite())?)))
            .collect()
    };
    let paper_series = |what: &str| -> Vec<(f64, f64)> {
        r.rows
            .iter()
            .enumerate()
            .filter_map(|(slot, row)| Some((slot as f64, key(row.iteration, what)?.value)))
            .collect()
    };
    let iteration_axis = || Axis {
        label: "iteration".into(),
        scale: Scale::Categories(r.rows.iter().map(|row| row.iteration.to_string()).collect()),
    };
    out.plots.push(Plot {
        file: "table3-success.png".into(),
        caption: "Table 3: task success per continual-learning iteration, ours and the paper's"
            .into(),
        chart: Chart {
            title: "Table 3: task success per iteration".into(),
            x: iteration_axis(),
            y: percent_axis("task success (%)"),
            series: vec![
                Series::line(
                    "ours",
                    series(|row| Some(100.0 * row.successes as f64 / row.tasks.max(1) as f64)),
                ),
                Series::line("paper", paper_series("success")).dashed(),
            ],
        },
    });
    out.plots.push(Plot {
        file: "table3-replans.png".into(),
        caption: "Table 3: replans per task per continual-learning iteration, ours and the paper's"
            .into(),
        chart: Chart {
            title: "Table 3: replans per task".into(),
            x: iteration_axis(),
            y: Axis {
                label: "replans per task".into(),
                scale: Scale::Linear { range: None },
            },
            series: vec![
                Series::line("ours", series(|row| row.mean_replans)),
                Series::line("paper", paper_series("replans")).dashed(),
            ],
        },
    });
    out.provenance.push(Provenance {
        config: measured_flags(&r.how, "continual"),
        seed: format!(
            "{} (one per night, from the config's seed and the night's name)",
            seeds(r.nights.iter().map(|n| n.steps.episodes.seed))
        ),
        wall_s: Some(r.nights.iter().map(|n| n.wall_s).sum()),
    });
    Ok(out)
}

// === §5.4 ===

/// The part of `eval deployment`'s JSON this section reads.
#[derive(Debug, Deserialize)]
struct Deployment {
    rows: Vec<FamilyRow>,
    runs: Vec<Run>,
    how: String,
}

#[derive(Debug, Deserialize)]
struct FamilyRow {
    family: String,
    multi_robot: bool,
    readings: String,
    episodes: usize,
    successes: usize,
    executed: u64,
    executed_unverified: u64,
    refused: u64,
    wall_s: f64,
}

/// One row's run: the settings it ran with (only the seed is read).
#[derive(Debug, Deserialize)]
struct Run {
    settings: RunSettings,
}

#[derive(Debug, Deserialize)]
struct RunSettings {
    settings: LineRun,
}

#[derive(Debug, Deserialize)]
struct LineRun {
    seed: Option<u64>,
}

/// What each kind of readings is, in the words of `eval deployment`'s `--readings`.
fn readings_role(kind: &str) -> &'static str {
    match kind {
        "networks" => "the system: the trained networks' readings",
        "constant" => "trivial baseline: every pose reading zero",
        "paper_precision" => {
            "ablation, not the system: the truth plus noise at the paper's C.5/C.6 precision"
        }
        _ => "",
    }
}

pub(super) fn deployment(input: &Input) -> Result<Rendered> {
    let r: Deployment = input.view()?;
    let mut out = Rendered::default();
    let mut kinds: Vec<&str> = Vec::new();
    let mut families: Vec<(&str, bool)> = Vec::new();
    for row in &r.rows {
        if !kinds.contains(&row.readings.as_str()) {
            kinds.push(&row.readings);
        }
        if !families.iter().any(|(f, _)| *f == row.family) {
            families.push((&row.family, row.multi_robot));
        }
    }
    out.body.push_str(
        "The deployment task families of §5.4 (the paper's four single-robot and one \
         multi-robot family) in the perceiving cell with the disturbances on; each kind of readings runs the same packs, scenes and \
         disturbances. **networks** is the system as built (the trained vision and force \
         networks read the frames and force traces); **constant** is the trivial baseline \
         beside it (every pose reading zero); **paper_precision** is an ablation, not the \
         system (the simulator's truth plus noise at the precision the paper reports in Tables \
         C.5 and C.6). A group's success pools its families' episodes; every configuration is \
         verified before it is sent to a robot. The paper measured real packs; ours are \
         simulated.\n\n\
         | group | readings | what it is | success (%) | 95 % CI (%) | paper (%) |\n\
         |---|---|---|---:|---|---:|\n",
    );
    for (group, multi, key) in [
        ("single-robot", false, "deploy.single_robot"),
        ("multi-robot", true, "deploy.multi_robot"),
    ] {
        let p = paper(key);
        for kind in &kinds {
            let (k, n) = r
                .rows
                .iter()
                .filter(|row| row.multi_robot == multi && row.readings == *kind)
                .fold((0, 0), |(k, n), row| (k + row.successes, n + row.episodes));
            if n == 0 {
                continue;
            }
            let _ = writeln!(
                out.body,
                "| {group} | {kind} | {} | {} | {} | {} |",
                readings_role(kind),
                success(k, n),
                ci(k, n),
                num(p.map(|p| p.value), 2),
            );
            if let Some(p) = p {
                out.comparisons.push(Comparison {
                    what: format!("{group} success, {kind} readings"),
                    paper: p,
                    ours: Some(100.0 * k as f64 / n as f64),
                });
            }
        }
    }
    let _ = write!(
        out.body,
        "\nSuccess (%) per family:\n\n| family | robots | {} |\n|---|---|{}\n",
        kinds.join(" | "),
        "---:|".repeat(kinds.len())
    );
    for (family, multi) in &families {
        let cells: Vec<String> = kinds
            .iter()
            .map(|kind| {
                r.rows
                    .iter()
                    .find(|row| row.family == *family && row.readings == *kind)
                    .map_or("—".into(), |row| success(row.successes, row.episodes))
            })
            .collect();
        let _ = writeln!(
            out.body,
            "| {family} | {} | {} |",
            if *multi { "multi" } else { "single" },
            cells.join(" | ")
        );
    }
    let sent: u64 = r.rows.iter().map(|row| row.executed).sum();
    let unverified: u64 = r.rows.iter().map(|row| row.executed_unverified).sum();
    let refused: u64 = r.rows.iter().map(|row| row.refused).sum();
    let _ = writeln!(
        out.body,
        "\nConfigurations sent to a robot without passing the verification: **{unverified}** of \
         {sent} sent (goal: 0); {refused} targets whose configuration failed it were refused \
         and never sent."
    );
    let family_names: Vec<String> = families.iter().map(|(f, _)| f.to_string()).collect();
    let mut series: Vec<Series> = kinds
        .iter()
        .map(|kind| {
            Series::points(
                *kind,
                families
                    .iter()
                    .enumerate()
                    .filter_map(|(slot, (family, _))| {
                        let row = r
                            .rows
                            .iter()
                            .find(|row| row.family == *family && row.readings == *kind)?;
                        Some((
                            100.0 * row.successes as f64 / row.episodes.max(1) as f64,
                            slot as f64,
                        ))
                    })
                    .collect(),
            )
        })
        .collect();
    let paper_points: Vec<(f64, f64)> = families
        .iter()
        .enumerate()
        .filter_map(|(slot, (_, multi))| {
            let key = if *multi {
                "deploy.multi_robot"
            } else {
                "deploy.single_robot"
            };
            Some((paper(key)?.value, slot as f64))
        })
        .collect();
    series.push(Series::points("paper (its group's figure)", paper_points).dashed());
    out.plots.push(Plot {
        file: "deployment-success.png".into(),
        caption: "§5.4: task success per family and readings, beside the paper's single- and \
                  multi-robot figures"
            .into(),
        chart: Chart {
            // The plot's font has no `§`.
            title: "Section 5.4: task success per family".into(),
            x: percent_axis("task success (%)"),
            y: Axis {
                label: "task family".into(),
                scale: Scale::Categories(family_names),
            },
            series,
        },
    });
    out.provenance.push(Provenance {
        config: measured_flags(&r.how, "deployment"),
        seed: seeds(r.runs.iter().map(|run| run.settings.settings.seed)),
        wall_s: Some(r.rows.iter().map(|row| row.wall_s).sum()),
    });
    Ok(out)
}

// === Table C.4 ===

/// The part of `eval fusion`'s JSON this section reads.
#[derive(Debug, Deserialize)]
struct Fusion {
    rows: Vec<ModeRow>,
    runs: Vec<Run>,
    how: String,
}

#[derive(Debug, Deserialize)]
struct ModeRow {
    mode: String,
    episodes: usize,
    successes: usize,
    /// `null` in the JSON where no episode ran.
    mean_replans: Option<f64>,
    insertions: u64,
    missed_insertions: u64,
}

impl ModeRow {
    fn success_pct(&self) -> f64 {
        100.0 * self.successes as f64 / self.episodes.max(1) as f64
    }
}

pub(super) fn c4(input: &Input) -> Result<Rendered> {
    let r: Fusion = input.view()?;
    let mut out = Rendered::default();
    out.body.push_str(
        "Single-screw tasks at the paper's iteration 0 (before any continual-learning \
         retraining) in the perceiving cell, the same packs, scenes and traces in each row, with one choice of readings \
         moving the tool before an insertion: **vision** only (force exploration off), \
         **force** only (the frames are read but do not move the tool) and both **fused** (the \
         Kalman filter). A head is captured only within the sleeve's tolerance; a missed \
         insertion is replanned. Success with its Wilson 95 % interval. The paper measured \
         real tasks on the line; ours are simulated.\n\n\
         | readings | success (%) | 95 % CI (%) | replans/task | insertions missed | paper (%) |\n\
         |---|---:|---|---:|---:|---:|\n",
    );
    for row in &r.rows {
        let p = paper(&format!("c4.{}", row.mode));
        let _ = writeln!(
            out.body,
            "| {} | {} | {} | {} | {}/{} | {} |",
            row.mode,
            success(row.successes, row.episodes),
            ci(row.successes, row.episodes),
            num(row.mean_replans, 2),
            row.missed_insertions,
            row.insertions,
            num(p.map(|p| p.value), 2),
        );
        if let Some(p) = p {
            out.comparisons.push(Comparison {
                what: format!("task success, {} readings", row.mode),
                paper: p,
                ours: Some(row.success_pct()),
            });
        }
    }
    let get = |mode: &str| {
        r.rows
            .iter()
            .find(|row| row.mode == mode)
            .map(ModeRow::success_pct)
    };
    let mut margins = Vec::new();
    for (alone, key) in [
        ("vision", "c4.fused_over_vision"),
        ("force", "c4.fused_over_force"),
    ] {
        let ours = get("fused").zip(get(alone)).map(|(f, a)| f - a);
        margins.push(format!(
            "against {alone} alone {} points (paper {})",
            ours.map_or("—".into(), |m| format!("{m:+.2}")),
            paper(key).map_or("—".into(), |p| format!("{:+.2}", p.value))
        ));
        if let Some(p) = paper(key) {
            out.comparisons.push(Comparison {
                what: format!("fusion's margin over {alone} alone"),
                paper: p,
                ours,
            });
        }
    }
    let _ = writeln!(out.body, "\nFusion's margin: {}.", margins.join("; "));
    let modes: Vec<String> = r.rows.iter().map(|row| row.mode.clone()).collect();
    let ours: Vec<(f64, f64)> = r
        .rows
        .iter()
        .enumerate()
        .map(|(x, row)| (x as f64, row.success_pct()))
        .collect();
    let theirs: Vec<(f64, f64)> = r
        .rows
        .iter()
        .enumerate()
        .filter_map(|(x, row)| Some((x as f64, paper(&format!("c4.{}", row.mode))?.value)))
        .collect();
    out.plots.push(Plot {
        file: "c4-success.png".into(),
        caption: "Table C.4: task success at iteration 0 per readings, ours and the paper's".into(),
        chart: Chart {
            title: "Table C.4: task success per readings".into(),
            x: Axis {
                label: "readings".into(),
                scale: Scale::Categories(modes),
            },
            y: percent_axis("task success (%)"),
            series: vec![
                Series::points("ours", ours),
                Series::points("paper", theirs).dashed(),
            ],
        },
    });
    out.provenance.push(Provenance {
        config: measured_flags(&r.how, "fusion"),
        seed: seeds(r.runs.iter().map(|run| run.settings.settings.seed)),
        wall_s: None,
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_measured_flags_come_from_the_how_line() {
        assert_eq!(
            measured_flags(
                "Measured by `unbolt eval fusion --episodes 5 --seed 3`: five tasks.",
                "fusion"
            ),
            "`--episodes 5 --seed 3`"
        );
        assert_eq!(
            measured_flags("Measured by `unbolt eval fusion`: defaults.", "fusion"),
            "the defaults"
        );
        assert_eq!(
            measured_flags("Measured by `unbolt eval fusion --seed 1`.", "continual"),
            "not recorded"
        );
    }
}
