//! End-to-end test of `unbolt report` on the small fixture reports of the eval crate: the
//! index and its plots are written, twice the same, and mixed versions are refused.

use std::path::Path;

use crate::common::{ok, path, text, unbolt};

fn copy_fixtures(to: &Path) {
    let from = Path::new(env!("CARGO_MANIFEST_DIR")).join("eval/tests/fixtures/report");
    for entry in std::fs::read_dir(from).expect("fixtures") {
        let p = entry.expect("entry").path();
        if p.extension().is_some_and(|e| e == "json") {
            std::fs::copy(&p, to.join(p.file_name().expect("name"))).expect("copy");
        }
    }
}

fn outputs(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files = vec![
        (
            "index.md".to_string(),
            std::fs::read(dir.join("index.md")).expect("index.md"),
        ),
        (
            "index.json".to_string(),
            std::fs::read(dir.join("index.json")).expect("index.json"),
        ),
    ];
    let mut plots: Vec<_> = std::fs::read_dir(dir.join("plots"))
        .expect("plots/")
        .map(|e| e.expect("entry").path())
        .collect();
    plots.sort();
    for p in plots {
        let name = p.file_name().expect("name").to_string_lossy().into_owned();
        files.push((name, std::fs::read(&p).expect("plot")));
    }
    files
}

#[test]
fn report_writes_the_index_and_plots_and_refuses_mixed_versions() {
    let dir = tempfile::tempdir().expect("tempdir");
    copy_fixtures(dir.path());
    let stdout = ok(&unbolt(&["report", "--out", path(dir.path())]));
    assert!(stdout.contains("index.md"), "{stdout}");
    assert!(
        stdout.contains("read ") && stdout.contains("fig8.json"),
        "{stdout}"
    );
    let first = outputs(dir.path());
    let md = String::from_utf8_lossy(&first[0].1).into_owned();
    for heading in [
        "## Fig. 8",
        "## Table 2",
        "## Table 3",
        "## §5.4",
        "## Appendix B",
        "## Table C.4",
        "## Table C.5",
        "## Table C.6",
    ] {
        assert!(md.contains(heading), "{heading} missing:\n{md}");
    }
    assert_eq!(
        first.len(),
        2 + 13,
        "index.md, index.json and thirteen plots"
    );
    assert!(!md.contains("No data"), "{md}");
    for (name, _) in &first[2..] {
        assert!(
            md.contains(&format!("](plots/{name})")),
            "{name} not embedded"
        );
    }

    ok(&unbolt(&["report", "--out", path(dir.path())]));
    assert!(
        outputs(dir.path()) == first,
        "a second run wrote other bytes"
    );

    // One input from another commit: refused, listing every input's version.
    let c5 = dir.path().join("c5.json");
    let edited = std::fs::read_to_string(&c5).expect("c5.json").replace(
        "0123456789abcdef0123456789abcdef01234567",
        "fedcba9876543210fedcba9876543210fedcba98",
    );
    std::fs::write(&c5, edited).expect("write c5.json");
    let out = unbolt(&["report", "--out", path(dir.path())]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(
        err.contains("c5.json: unbolt 0.1.0 (fedcba987654)") && err.contains("--allow-mixed"),
        "{err}"
    );
    let stdout = ok(&unbolt(&[
        "report",
        "--out",
        path(dir.path()),
        "--allow-mixed",
        "--only",
        "c5,fig8",
    ]));
    assert!(stdout.contains("c5.json"), "{stdout}");
    let md = std::fs::read_to_string(dir.path().join("index.md")).expect("index.md");
    assert!(
        md.contains("**Mixed versions:**") && !md.contains("## Table C.6"),
        "{md}"
    );

    let out = unbolt(&["report", "--out", path(dir.path()), "--only", "fig9"]);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("unknown artefact `fig9`"),
        "{}",
        text(&out.stderr)
    );
}
