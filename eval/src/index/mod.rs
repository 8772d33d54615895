//! The report of every paper artefact, built from the JSON the evaluation and benchmark
//! commands wrote: `index.md` + `index.json` with one section per artefact and the plots as
//! PNG under `plots/`. Nothing is recomputed; a missing input is named with the command that
//! writes it; inputs from different code versions are refused unless allowed.

mod episodes;
mod fig8;
mod inputs;
mod other;
mod planning;
mod sweeps;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};
use unbolt_store::write_atomic;

pub use inputs::Artefact;
use inputs::{Input, same_code, sources};

use crate::error::{Error, Result};
use crate::paper::PaperNumber;
use crate::plot::{Chart, render_png};

/// What to put in the report.
#[derive(Debug, Clone, Default)]
pub struct ReportOptions {
    /// Only these artefacts (all when empty).
    pub only: Vec<Artefact>,
    /// Accept inputs written by different code versions (each input's version is listed).
    pub allow_mixed: bool,
}

/// The report, ready to write: Markdown, JSON and the plots' PNG bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Index {
    /// `index.md`.
    pub markdown: String,
    /// `index.json` (before the producer stamp).
    pub json: Value,
    /// `(plots/<name>.png, bytes)`, in the order the Markdown shows them.
    pub plots: Vec<(String, Vec<u8>)>,
    /// Inputs read, missing, and the versions they came from, one line each (for printing).
    pub summary: Vec<String>,
}

/// One paper figure beside ours.
#[derive(Debug, Clone, serde::Serialize)]
pub(crate) struct Comparison {
    /// What is compared, in words.
    pub what: String,
    /// The paper's number, from [`crate::PAPER`].
    pub paper: &'static PaperNumber,
    /// Ours in the paper's unit, where we have a counterpart.
    pub ours: Option<f64>,
}

/// A plot of a section: file name under `plots/`, caption, chart.
#[derive(Debug, Clone)]
pub(crate) struct Plot {
    pub file: String,
    pub caption: String,
    pub chart: Chart,
}

/// How an input was measured, for the section's provenance table.
#[derive(Debug, Clone, serde::Serialize)]
pub(crate) struct Provenance {
    pub config: String,
    pub seed: String,
    pub wall_s: Option<f64>,
}

/// What a section renderer returns.
#[derive(Debug, Clone, Default)]
pub(crate) struct Rendered {
    pub body: String,
    pub comparisons: Vec<Comparison>,
    pub plots: Vec<Plot>,
    /// One per input, in input order.
    pub provenance: Vec<Provenance>,
}

/// Builds the report from the JSON in `dir`.
pub fn build_index(dir: &Path, opts: &ReportOptions) -> Result<Index> {
    let chosen: Vec<Artefact> = Artefact::ALL
        .into_iter()
        .filter(|a| opts.only.is_empty() || opts.only.contains(a))
        .collect();
    // Read every input first, so that a version mismatch is found before anything is drawn.
    let mut per_artefact: Vec<(Artefact, Vec<Input>, Vec<inputs::Source>)> = Vec::new();
    for &a in &chosen {
        let (mut found, mut missing) = (Vec::new(), Vec::new());
        for s in sources(a, dir) {
            match Input::read(dir, &s)? {
                Some(input) => found.push(input),
                None => missing.push(s),
            }
        }
        per_artefact.push((a, found, missing));
    }
    let fast_downward = if chosen.contains(&Artefact::Table2) {
        Input::read(dir, &inputs::fast_downward_source())?
    } else {
        None
    };
    let mut read: Vec<&Input> = per_artefact.iter().flat_map(|(_, f, _)| f).collect();
    read.extend(fast_downward.as_ref());
    read.sort_by(|a, b| a.file.cmp(&b.file));
    read.dedup_by(|a, b| a.file == b.file);
    // One version: every input stamped with a commit, all stamps naming the same code.
    let unknown = read
        .iter()
        .any(|i| i.producer.as_ref().is_none_or(|p| p.commit.is_none()));
    let differ = read
        .windows(2)
        .any(|w| !same_code(w[0].producer.as_ref(), w[1].producer.as_ref()));
    let mixed = unknown || differ;
    if mixed && !opts.allow_mixed {
        return Err(Error::MixedVersions {
            inputs: read.iter().map(|i| (i.path.clone(), i.version())).collect(),
        });
    }

    let mut md = String::from(
        "# unbolt: the paper's artefacts beside ours\n\n\
         Built by `unbolt report` from the JSON reports in this directory; it recomputes \
         nothing. Each section puts the paper's numbers (from the one reference table in \
         `eval/src/paper.rs`) beside ours, says how ours were measured, and which code, config, \
         seed and wall time produced them. The full report of each command is linked from its \
         section.\n\n## Inputs\n\n| file | artefact | code that wrote it | produced by |\n|---|---|---|---|\n",
    );
    let mut summary = Vec::new();
    let mut inputs_json = Vec::new();
    for (a, found, missing) in &per_artefact {
        for i in found {
            let _ = writeln!(
                md,
                "| `{}` | {} | {} | `{}` |",
                i.file,
                a.name(),
                i.version(),
                i.command
            );
            summary.push(format!("read {} ({})", i.path.display(), i.version()));
            inputs_json.push(
                json!({"file": i.file, "artefact": a.name(), "status": "read",
                "producer": i.producer, "version": i.version(), "command": i.command}),
            );
        }
        for s in missing {
            let _ = writeln!(
                md,
                "| `{}` | {} | missing | `{}` |",
                s.file,
                a.name(),
                s.command
            );
            summary.push(format!(
                "missing {} (run `{}`)",
                dir.join(&s.file).display(),
                s.command
            ));
            inputs_json.push(
                json!({"file": s.file, "artefact": a.name(), "status": "missing",
                "command": s.command}),
            );
        }
    }
    if let Some(i) = &fast_downward {
        let _ = writeln!(
            md,
            "| `{}` | table2 | {} | `{}` |",
            i.file,
            i.version(),
            i.command
        );
        summary.push(format!("read {} ({})", i.path.display(), i.version()));
        inputs_json.push(
            json!({"file": i.file, "artefact": "table2", "status": "read",
            "producer": i.producer, "version": i.version(), "command": i.command}),
        );
    }
    if mixed {
        md.push_str(
            "\n**Mixed versions:** these inputs were not all written by one code version (or \
             carry no producer stamp); `--allow-mixed` accepted them, so compare across \
             sections with care.\n",
        );
    } else if let Some(first) = read.first() {
        let _ = writeln!(md, "\nEvery input was written by {}.", first.version());
    }

    md.push_str("\n## Contents\n\n");
    for a in &chosen {
        let _ = writeln!(md, "- [{}](#{})", a.title(), anchor(a.title()));
    }
    let mut plots = Vec::new();
    let mut sections_json = Vec::new();
    for (a, found, missing) in &per_artefact {
        let _ = write!(md, "\n## {}\n\n", a.title());
        let (status, rendered) = if found.is_empty() {
            for s in missing {
                let _ = writeln!(
                    md,
                    "No data: `{}` is missing; `{}` writes it.",
                    s.file, s.command
                );
            }
            ("missing input", Rendered::default())
        } else {
            let r = render(*a, found, fast_downward.as_ref())?;
            md.push_str(&r.body);
            md.push_str(&comparison_table(&r.comparisons));
            md.push_str(&provenance_table(found, &r.provenance));
            for p in &r.plots {
                let _ = write!(
                    md,
                    "\n![{}](plots/{})\n\n*{}*\n",
                    p.caption, p.file, p.caption
                );
                let png = render_png(&p.chart).map_err(|source| Error::Png {
                    plot: p.file.clone(),
                    source,
                })?;
                plots.push((format!("plots/{}", p.file), png));
            }
            ("rendered", r)
        };
        sections_json.push(json!({
            "artefact": a.name(), "title": a.title(), "status": status,
            "inputs": found.iter().map(|i| &i.file).collect::<Vec<_>>(),
            "comparisons": rendered.comparisons, "provenance": rendered.provenance,
            "plots": rendered.plots.iter().map(|p| format!("plots/{}", p.file)).collect::<Vec<_>>(),
        }));
    }
    let json = json!({"report": "index", "mixed_versions": mixed, "inputs": inputs_json,
        "sections": sections_json});
    Ok(Index {
        markdown: md,
        json,
        plots,
        summary,
    })
}

fn render(a: Artefact, found: &[Input], fast_downward: Option<&Input>) -> Result<Rendered> {
    match a {
        Artefact::Fig8 => fig8::render(found),
        Artefact::Table2 => planning::table2(&found[0], fast_downward),
        Artefact::AppB => planning::appendix_b(&found[0]),
        Artefact::C5 | Artefact::C6 => sweeps::render(&found[0]),
        Artefact::Ik => other::ik(&found[0]),
        Artefact::Demo => other::demo(&found[0]),
        Artefact::Table3 => episodes::table3(&found[0]),
        Artefact::Deploy => episodes::deployment(&found[0]),
        Artefact::C4 => episodes::c4(&found[0]),
    }
}

/// Writes `index.md`, `index.json` (stamped with the producer) and the plots under `out`;
/// returns every path written.
pub fn write_index(out: &Path, index: &Index) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    for (name, png) in &index.plots {
        let path = out.join(name);
        write_atomic(&path, png)?;
        written.push(path);
    }
    let (md, json) = crate::write_report(out, "index", &index.markdown, index.json.clone())?;
    written.extend([md, json]);
    Ok(written)
}

/// The anchor GitHub gives a heading: lower case, spaces to dashes, other punctuation dropped.
fn anchor(title: &str) -> String {
    title
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c.to_ascii_lowercase()),
            _ => None,
        })
        .collect()
}

/// The paper's numbers beside ours, with the paper's wording where it has one.
fn comparison_table(rows: &[Comparison]) -> String {
    if rows.is_empty() {
        return String::new();
    }
    let mut md = String::from(
        "\n**The paper beside ours**\n\n| figure | paper | ours | where in the paper | the paper's wording |\n\
         |---|---:|---:|---|---|\n",
    );
    for c in rows {
        let p = c.paper;
        // Counts (rules, tasks) as counts, replans with the paper's three decimals, other
        // measures with two.
        let digits = match p.unit {
            "rules" | "tasks" => 0,
            "replans/task" => 3,
            _ => 2,
        };
        let ours = c
            .ours
            .map_or("—".to_string(), |v| format!("{v:.digits$} {}", p.unit));
        let _ = writeln!(
            md,
            "| {} | {} {} | {} | {} | {} |",
            c.what,
            p.value,
            p.unit,
            ours,
            p.source,
            p.wording.map_or(String::new(), |w| match p.note {
                Some(note) => format!("\"{w}\" ({note})"),
                None => format!("\"{w}\""),
            })
        );
    }
    md
}

/// Per input: the command, config, seed, code version and wall time.
fn provenance_table(found: &[Input], prov: &[Provenance]) -> String {
    let mut md = String::from(
        "\n**How ours were produced**\n\n| input | command | config | seed | code | wall time |\n\
         |---|---|---|---|---|---|\n",
    );
    for (i, p) in found.iter().zip(prov) {
        let md_name = i.file.trim_end_matches(".json");
        let _ = writeln!(
            md,
            "| [`{}`]({md_name}.md) | `{}` | {} | {} | {} | {} |",
            i.file,
            i.command,
            p.config,
            p.seed,
            i.version(),
            p.wall_s
                .map_or("not recorded".to_string(), |s| format!("{s:.0} s"))
        );
    }
    md
}

#[cfg(test)]
mod tests;
