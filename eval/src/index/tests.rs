//! The index built from the small fixture reports in `eval/tests/fixtures/report/`.

use std::path::{Path, PathBuf};

use super::*;
use crate::paper::{PAPER, paper_value};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/report")
}

/// A scratch copy of the fixtures, to break one of them.
fn scratch() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for entry in std::fs::read_dir(fixtures()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            std::fs::copy(&path, dir.path().join(path.file_name().unwrap())).unwrap();
        }
    }
    dir
}

fn edit(dir: &Path, file: &str, f: impl FnOnce(&mut Value)) {
    let path = dir.join(file);
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
}

fn all() -> Index {
    build_index(&fixtures(), &ReportOptions::default()).unwrap()
}

#[test]
fn every_section_and_plot_is_present() {
    let index = all();
    let md = &index.markdown;
    for a in Artefact::ALL {
        assert!(
            md.contains(&format!("\n## {}\n", a.title())),
            "no section {a:?}"
        );
        assert!(
            md.contains(&format!("(#{})", anchor(a.title()))),
            "no contents line {a:?}"
        );
    }
    assert!(!md.contains("No data"), "{md}");
    let names: Vec<&str> = index.plots.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "plots/fig8-success-sau-wbc.png",
            "plots/fig8-success-mau-wbc.png",
            "plots/fig8-latency.png",
            "plots/planning-time.png",
            "plots/planning-fast-downward.png",
            "plots/table3-success.png",
            "plots/table3-replans.png",
            "plots/deployment-success.png",
            "plots/c4-success.png",
            "plots/c5-pos-rmse.png",
            "plots/c5-ori-rmse.png",
            "plots/c6-pos-rmse.png",
            "plots/c6-ori-rmse.png",
        ]
    );
    for (name, png) in &index.plots {
        assert!(md.contains(&format!("]({name})")), "{name} not embedded");
        assert_eq!(&png[1..4], b"PNG", "{name}");
    }
    assert!(md.contains("no episode timeline plot"));
    // Provenance of every input: command, seed, code, wall time.
    assert!(md.contains(
        "| [`fig8.json`](fig8.md) | `unbolt bench kinn --config experiments/kinn/fig8.toml` |"
    ));
    assert!(
        md.contains("| 8 | unbolt 0.1.0 (0123456789ab) | 42 s |"),
        "{md}"
    );
    assert!(md.contains("| `experiments/predicates/c5.toml` | 7 (training) |"));
    assert!(md.contains("Every input was written by unbolt 0.1.0 (0123456789ab)."));
    let sections = index.json["sections"].as_array().unwrap();
    assert_eq!(sections.len(), Artefact::ALL.len());
    for section in sections {
        assert_eq!(section["status"], "rendered", "{}", section["artefact"]);
    }
}

#[test]
fn paper_numbers_come_from_the_reference_table() {
    let index = all();
    let comparisons: Vec<&Value> = index.json["sections"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|s| s["comparisons"].as_array().unwrap())
        .collect();
    assert!(comparisons.len() > 20);
    for c in &comparisons {
        let key = c["paper"]["key"].as_str().unwrap();
        assert_eq!(c["paper"]["value"].as_f64(), paper_value(key), "{key}");
    }
    let md = &index.markdown;
    // The KINN cell of 9DoF-WBC holds the paper's figure; ours is the fixture's 0.9.
    let kinn = paper_value("fig8.kinn.9dof-wbc.success").unwrap();
    assert!(md.contains(&format!("| KINN | 90.00 | {kinn} |")), "{md}");
    let c5 = paper_value("c5.5000.pos_rmse").unwrap();
    assert!(md.contains(&format!(
        "| position RMSE at 5000 training samples | {c5} mm | 1.50 mm |"
    )));
    // Sizes the sweep did not run face nothing of ours.
    let c5_2000 = paper_value("c5.2000.pos_rmse").unwrap();
    assert!(md.contains(&format!(
        "| position RMSE at 2000 training samples | {c5_2000} mm | — |"
    )));
    assert!(md.contains(&format!(
        "| RRCR, closed loop | {} % | 99.00 % |",
        paper_value("appb.rrcr").unwrap()
    )));
    // Quoted wording where the paper's number is ambiguous.
    let rs = crate::paper("fig8.rs.success").unwrap();
    assert!(md.contains(&format!("\"{}\"", rs.wording.unwrap())));
}

/// No renderer spells a paper number itself: every one it prints comes from [`PAPER`].
#[test]
fn no_paper_number_is_written_into_the_renderers() {
    let sources = [
        include_str!("mod.rs"),
        include_str!("fig8.rs"),
        include_str!("sweeps.rs"),
        include_str!("planning.rs"),
        include_str!("other.rs"),
        include_str!("episodes.rs"),
        include_str!("inputs.rs"),
    ];
    for p in PAPER {
        let text = p.value.to_string();
        if !text.contains('.') {
            continue;
        }
        for src in sources {
            for (at, _) in src.match_indices(&text) {
                let before = src[..at].chars().next_back();
                let after = src[at + text.len()..].chars().next();
                let digit = |c: Option<char>| c.is_some_and(|c| c.is_ascii_digit() || c == '.');
                assert!(
                    digit(before) || digit(after),
                    "{} ({text}) is written into a renderer",
                    p.key
                );
            }
        }
    }
}

#[test]
fn the_same_inputs_give_the_same_bytes() {
    let (a, b) = (all(), all());
    assert_eq!(a, b);
    let (out1, out2) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let files1 = write_index(out1.path(), &a).unwrap();
    write_index(out2.path(), &b).unwrap();
    assert_eq!(files1.len(), a.plots.len() + 2);
    for path in &files1 {
        let rel = path.strip_prefix(out1.path()).unwrap();
        let (x, y) = (
            std::fs::read(path).unwrap(),
            std::fs::read(out2.path().join(rel)).unwrap(),
        );
        assert!(x == y, "{} differs", rel.display());
    }
    let md = std::fs::read_to_string(out1.path().join("index.md")).unwrap();
    assert!(md.starts_with("# unbolt: the paper's artefacts beside ours"));
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out1.path().join("index.json")).unwrap())
            .unwrap();
    assert!(json["producer"].is_object());
}

#[test]
fn mixed_versions_are_refused_unless_allowed() {
    let dir = scratch();
    edit(dir.path(), "c5.json", |v| {
        v["producer"]["commit"] = "fedcba9876543210fedcba9876543210fedcba98".into();
    });
    edit(dir.path(), "demo.json", |v| {
        v.as_object_mut().unwrap().remove("producer");
    });
    let err = build_index(dir.path(), &ReportOptions::default()).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(err, Error::MixedVersions { ref inputs } if inputs.len() == 10),
        "{msg}"
    );
    assert!(
        msg.contains("c5.json: unbolt 0.1.0 (fedcba987654)"),
        "{msg}"
    );
    assert!(
        msg.contains("demo.json: unknown (no producer stamp)"),
        "{msg}"
    );
    assert!(
        msg.contains("fig8.json: unbolt 0.1.0 (0123456789ab)"),
        "{msg}"
    );
    assert!(msg.contains("--allow-mixed"));

    let opts = ReportOptions {
        allow_mixed: true,
        ..ReportOptions::default()
    };
    let index = build_index(dir.path(), &opts).unwrap();
    assert!(index.markdown.contains("**Mixed versions:**"));
    assert!(
        index
            .markdown
            .contains("| `c5.json` | c5 | unbolt 0.1.0 (fedcba987654) |")
    );
    assert!(
        index
            .markdown
            .contains("| `demo.json` | demo | unknown (no producer stamp) |")
    );
    assert_eq!(index.json["mixed_versions"], true);

    // Leaving the odd inputs out leaves one version.
    let only = ReportOptions {
        only: vec![Artefact::Fig8, Artefact::C6],
        allow_mixed: false,
    };
    let index = build_index(dir.path(), &only).unwrap();
    assert!(!index.markdown.contains("## Table C.5"));
    assert!(index.markdown.contains("## Table C.6"));
}

#[test]
fn a_broken_input_is_named_with_its_position() {
    let dir = scratch();
    let path = dir.path().join("planning.json");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, &text[..text.len() / 2]).unwrap();
    let err = build_index(dir.path(), &ReportOptions::default()).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(err, Error::Parse { ref path, line, .. } if path.ends_with("planning.json") && line > 1),
        "{msg}"
    );
    assert!(msg.starts_with(&format!("{}:", path.display())), "{msg}");

    // Valid JSON of the wrong shape is refused when its section reads it.
    std::fs::write(&path, &text).unwrap();
    edit(dir.path(), "c6.json", |v| {
        v["result"].as_object_mut().unwrap().remove("points");
    });
    let msg = build_index(dir.path(), &ReportOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("c6.json") && msg.contains("missing field `points`"),
        "{msg}"
    );
}

#[test]
fn a_missing_input_is_listed_with_its_command() {
    let dir = scratch();
    std::fs::remove_file(dir.path().join("c6.json")).unwrap();
    std::fs::remove_file(dir.path().join("astar_compare.json")).unwrap();
    let index = build_index(dir.path(), &ReportOptions::default()).unwrap();
    let cmd = "unbolt eval predicates --config experiments/predicates/c6.toml";
    assert!(index.markdown.contains(&format!(
        "No data: `c6.json` is missing; `{cmd}` writes it."
    )));
    assert!(
        index
            .summary
            .iter()
            .any(|l| l.contains("c6.json") && l.contains(cmd))
    );
    assert!(index.markdown.contains("No `astar_compare.json` here"));
    assert!(
        !index
            .plots
            .iter()
            .any(|(n, _)| n.contains("c6") || n.contains("fast-downward"))
    );
}

/// The comparisons of one section in `index.json`.
fn comparisons(index: &Index, artefact: &str) -> Vec<(String, f64, Option<f64>)> {
    let sections = index.json["sections"].as_array().unwrap();
    let section = sections.iter().find(|s| s["artefact"] == artefact).unwrap();
    section["comparisons"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["paper"]["key"].as_str().unwrap().to_string(),
                c["paper"]["value"].as_f64().unwrap(),
                c["ours"].as_f64(),
            )
        })
        .collect()
}

/// `lo–hi` of the Wilson interval, as the sections print it.
fn wilson(k: usize, n: usize) -> String {
    let (lo, hi) = crate::fusion::wilson_95(k, n);
    format!("{lo:.1}–{hi:.1}")
}

#[test]
fn table3_puts_each_iteration_beside_the_papers_row() {
    let index = all();
    let md = &index.markdown;
    let p = |key: &str| paper_value(key).unwrap();
    // The fixture's iteration 0: 15 of 20 tasks, 2.5 replans per task, both networks gated.
    let row = format!(
        "| 0 | 20 | 75.00 (15/20) | {} | 2.500 | {:.0} | {:.2} | {:.3} | vision v1, force v1 | \
         vision v2 promoted; force v2 rejected |",
        wilson(15, 20),
        p("table3.iter0.tasks"),
        p("table3.iter0.success"),
        p("table3.iter0.replans"),
    );
    assert!(md.contains(&row), "{row}\n{md}");
    // Iteration 1 recorded no replans (`null`) and was not retrained.
    assert!(
        md.contains(&format!(
            "| 1 | 20 | 90.00 (18/20) | {} | — | {:.0} |",
            wilson(18, 20),
            p("table3.iter1.tasks")
        )),
        "{md}"
    );
    assert!(md.contains("| — (not retrained) |"), "{md}");
    assert!(
        md.contains("The gate promoted 1 of the 2 candidates"),
        "{md}"
    );
    assert!(md.contains(&format!(
        "| iteration 0, task success | {} % | 75.00 % |",
        p("table3.iter0.success")
    )));
    assert!(
        md.contains(&format!(
            "| iteration 0, replans per task | {} replans/task | 2.500 replans/task |",
            p("table3.iter0.replans")
        )),
        "{md}"
    );
    let c = comparisons(&index, "table3");
    assert!(c.contains(&(
        "table3.iter0.replans".into(),
        p("table3.iter0.replans"),
        Some(2.5)
    )));
    assert!(c.contains(&(
        "table3.iter1.replans".into(),
        p("table3.iter1.replans"),
        None
    )));
    assert!(md.contains(
        "| [`table3.json`](table3.md) | `unbolt eval continual --config experiments/continual.toml` \
         | `--config experiments/continual.smoke.toml --iterations 2` | 11, 12 (one per night, \
         from the config's seed and the night's name) | unbolt 0.1.0 (0123456789ab) | 42 s |"
    ), "{md}");
}

#[test]
fn deployment_puts_each_group_and_readings_beside_the_papers_figure() {
    let index = all();
    let md = &index.markdown;
    let single = paper_value("deploy.single_robot").unwrap();
    let multi = paper_value("deploy.multi_robot").unwrap();
    // Single-robot: the fixture's large-scale family alone; multi-robot: rusted.
    let system = "the system: the trained networks' readings";
    let ablation =
        "ablation, not the system: the truth plus noise at the paper's C.5/C.6 precision";
    for (group, kind, role, k, paper) in [
        ("single-robot", "networks", system, 3, single),
        ("multi-robot", "networks", system, 2, multi),
        ("single-robot", "paper_precision", ablation, 10, single),
        ("multi-robot", "paper_precision", ablation, 9, multi),
    ] {
        let line = format!(
            "| {group} | {kind} | {role} | {:.2} ({k}/10) | {} | {paper:.2} |",
            10.0 * k as f64,
            wilson(k, 10)
        );
        assert!(md.contains(&line), "{line}\n{md}");
    }
    assert!(md.contains("**networks** is the system as built"), "{md}");
    assert!(md.contains("**paper_precision** is an ablation, not the system"));
    assert!(
        md.contains("| rusted | multi | 20.00 (2/10) | 90.00 (9/10) |"),
        "{md}"
    );
    // One configuration of 270 was sent unverified, in the fixture's rusted networks row.
    assert!(
        md.contains("without passing the verification: **1** of 270 sent (goal: 0); 8 targets"),
        "{md}"
    );
    let c = comparisons(&index, "deploy");
    assert!(
        c.contains(&("deploy.multi_robot".into(), multi, Some(90.0))),
        "{c:?}"
    );
    assert!(
        c.contains(&("deploy.single_robot".into(), single, Some(30.0))),
        "{c:?}"
    );
    assert!(
        md.contains(
            "| `unbolt eval deployment` | `--models models/cell --episodes 10 --seed 5` | 5 | \
         unbolt 0.1.0 (0123456789ab) | 16 s |"
        ),
        "{md}"
    );
}

#[test]
fn c4_puts_each_readings_and_the_fusion_margins_beside_the_papers() {
    let index = all();
    let md = &index.markdown;
    let p = |key: &str| paper_value(key).unwrap();
    for (mode, k, missed) in [("vision", 10, 30), ("force", 14, 25), ("fused", 22, 18)] {
        let line = format!(
            "| {mode} | {:.2} ({k}/40) | {} | 3.25 | {missed}/60 | {:.2} |",
            2.5 * k as f64,
            wilson(k, 40),
            p(&format!("c4.{mode}"))
        );
        assert!(md.contains(&line), "{line}\n{md}");
    }
    // Fused 55 %, vision 25 %, force 35 %.
    assert!(
        md.contains(&format!(
            "against vision alone +30.00 points (paper {:+.2}); against force alone +20.00 points \
         (paper {:+.2})",
            p("c4.fused_over_vision"),
            p("c4.fused_over_force")
        )),
        "{md}"
    );
    assert!(
        md.contains(&format!(
            "| fusion's margin over vision alone | {} points | 30.00 points |",
            p("c4.fused_over_vision")
        )),
        "{md}"
    );
    let c = comparisons(&index, "c4");
    assert!(
        c.contains(&("c4.fused".into(), p("c4.fused"), Some(55.0))),
        "{c:?}"
    );
    assert!(
        c.contains(&(
            "c4.fused_over_force".into(),
            p("c4.fused_over_force"),
            Some(20.0)
        )),
        "{c:?}"
    );
    // `eval fusion` records no wall time.
    assert!(
        md.contains(
            "| `--models models/cell --episodes 40 --seed 3 --distribution line` | 3 | \
         unbolt 0.1.0 (0123456789ab) | not recorded |"
        ),
        "{md}"
    );
}

#[test]
fn missing_episode_reports_name_the_eval_command_that_writes_them() {
    let dir = scratch();
    for file in ["table3.json", "deployment.json", "c4.json"] {
        std::fs::remove_file(dir.path().join(file)).unwrap();
    }
    let index = build_index(dir.path(), &ReportOptions::default()).unwrap();
    for (file, cmd) in [
        (
            "table3.json",
            "unbolt eval continual --config experiments/continual.toml",
        ),
        ("deployment.json", "unbolt eval deployment"),
        ("c4.json", "unbolt eval fusion"),
    ] {
        assert!(
            index
                .markdown
                .contains(&format!("No data: `{file}` is missing; `{cmd}` writes it.")),
            "{file}\n{}",
            index.markdown
        );
        assert!(
            index
                .summary
                .iter()
                .any(|l| l.contains(file) && l.ends_with(&format!("(run `{cmd}`)"))),
            "{file}"
        );
    }
    assert!(!index.markdown.contains("unbolt run"));
    assert!(
        !index
            .plots
            .iter()
            .any(|(n, _)| n.contains("table3") || n.contains("deployment") || n.contains("c4"))
    );
    let sections = index.json["sections"].as_array().unwrap();
    for artefact in ["table3", "deploy", "c4"] {
        let s = sections.iter().find(|s| s["artefact"] == artefact).unwrap();
        assert_eq!(s["status"], "missing input", "{artefact}");
    }

    // A report of the wrong shape is refused, naming the file and the field.
    std::fs::write(dir.path().join("c4.json"), r#"{"runs": [], "how": ""}"#).unwrap();
    let mixed = ReportOptions {
        allow_mixed: true,
        ..ReportOptions::default()
    };
    let msg = build_index(dir.path(), &mixed).unwrap_err().to_string();
    assert!(
        msg.contains("c4.json") && msg.contains("missing field `rows`"),
        "{msg}"
    );
}

#[test]
fn artefact_names_parse() {
    assert_eq!("c5".parse::<Artefact>().unwrap(), Artefact::C5);
    let err = "fig9".parse::<Artefact>().unwrap_err().to_string();
    assert!(
        err.contains("fig9") && err.contains("fig8, table2"),
        "{err}"
    );
}
