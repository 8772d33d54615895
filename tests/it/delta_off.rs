//! A build without the `delta` feature: every way of naming a Delta pool is refused before any
//! work starts, with the command that builds the binary with it.

use crate::common::{path, text, unbolt};

const NOT_BUILT: &str = "built without the `delta` feature";

#[test]
fn relabel_into_a_delta_pool_names_the_feature_and_the_build_command() {
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("logs");
    std::fs::create_dir_all(&logs).unwrap();
    let table = dir.path().join("table");
    let out = unbolt(&[
        "relabel",
        "--logs",
        path(&logs),
        "--pool",
        path(&table),
        "--pool-kind",
        "delta",
    ]);
    let err = text(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains(NOT_BUILT), "{err}");
    assert!(err.contains(unbolt_lake::BUILD_WITH_DELTA), "{err}");
    assert!(err.contains(path(&table)), "{err}");
    assert!(
        !table.exists(),
        "a refused relabel created {}",
        table.display()
    );

    // The directory pool of the same build still works.
    let pool = dir.path().join("pool");
    let out = unbolt(&["relabel", "--logs", path(&logs), "--pool", path(&pool)]);
    assert!(out.status.success(), "{}", text(&out.stderr));
}

#[test]
fn a_nightly_config_with_a_delta_pool_is_a_bad_config_naming_the_build_command() {
    let dir = tempfile::tempdir().unwrap();
    let runs = dir.path().join("runs");
    let config = dir.path().join("nightly.toml");
    std::fs::write(
        &config,
        format!(
            "runs = \"{}\"\nmodels = \"{}\"\n[pool]\nkind = \"delta\"\npath = \"{}\"\n",
            runs.display(),
            dir.path().join("models").display(),
            dir.path().join("table").display(),
        ),
    )
    .unwrap();
    let out = unbolt(&["nightly", "--config", path(&config), "--night", "n1"]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("nightly.toml") && err.contains("[pool]"),
        "{err}"
    );
    assert!(err.contains(NOT_BUILT), "{err}");
    assert!(err.contains(unbolt_lake::BUILD_WITH_DELTA), "{err}");
    assert!(
        !runs.exists(),
        "a refused night started in {}",
        runs.display()
    );
}
