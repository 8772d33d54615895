//! `unbolt bench train`: every thread count measured in its own process, every operation of
//! the comparison present, PyTorch's figures paired with ours as ratios, bad input
//! refused before anything is measured.

use crate::common::{ok, path, text, unbolt};

#[test]
fn bench_train_measures_each_thread_count_and_pairs_pytorch_figures() {
    let tmp = tempfile::tempdir().unwrap();
    let pytorch = tmp.path().join("pytorch.json");
    let pt_row = |op: &str, batch: usize, threads: usize, ms: f64| {
        serde_json::json!({"network": "force", "op": op, "batch": batch, "threads": threads,
            "median_ms": ms, "p10_ms": ms, "p90_ms": ms, "repeats": 5, "params": 1})
    };
    let pt = serde_json::json!({
        "framework": "pytorch", "torch": "2.x", "python": "3.11", "cpu": "test", "command": "test",
        "results": [pt_row("train_step", 64, 1, 10.0), pt_row("train_step", 64, 2, 8.0),
                    pt_row("forward", 1, 1, 0.5), pt_row("forward", 1024, 2, 20.0)]
    });
    std::fs::write(&pytorch, serde_json::to_vec(&pt).unwrap()).unwrap();
    let out_dir = tmp.path().join("reports");
    let work = tmp.path().join("work");
    let printed = ok(&unbolt(&[
        "bench",
        "train",
        "--networks",
        "force",
        "--threads",
        "1,2",
        "--warmup",
        "1",
        "--repeats",
        "2",
        "--forward-repeats",
        "3",
        "--pytorch",
        path(&pytorch),
        "--out",
        path(&out_dir),
        "--work",
        path(&work),
    ]));
    assert!(printed.contains("throughput.md"), "{printed}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("throughput.json")).unwrap()).unwrap();
    // The report names the command, not the path of the binary that ran it.
    let command = report["command"].as_str().unwrap();
    assert!(command.starts_with("unbolt bench train "), "{command}");
    let rows = report["ours"].as_array().unwrap();
    for threads in [1, 2] {
        for (op, batch) in [
            ("train_step", 64),
            ("assemble", 64),
            ("train_loop", 64),
            ("forward", 1),
            ("forward", 1024),
        ] {
            let found: Vec<_> = rows
                .iter()
                .filter(|r| r["op"] == op && r["batch"] == batch && r["threads"] == threads)
                .collect();
            assert_eq!(
                found.len(),
                1,
                "{op} batch {batch} on {threads} thread(s): {rows:?}"
            );
            let r = found[0];
            assert!(r["median_ms"].as_f64().unwrap() > 0.0, "{r}");
            // The shipped force config's network, whatever the row.
            assert_eq!(r["params"], rows[0]["params"]);
        }
    }
    assert!(rows[0]["params"].as_u64().unwrap() > 1000);
    // Four PyTorch rows pair with four of ours; the 2-thread loop with the 1-thread step.
    let comparisons = report["comparisons"].as_array().unwrap();
    assert_eq!(comparisons.len(), 5, "{comparisons:?}");
    for c in comparisons {
        let speedup = c["pytorch_ms"].as_f64().unwrap() / c["ours_ms"].as_f64().unwrap();
        assert!(
            (c["speedup"].as_f64().unwrap() - speedup).abs() < 1e-9,
            "{c}"
        );
        assert_eq!(c["met"], speedup >= c["goal"].as_f64().unwrap());
    }
    assert!(report["producer"].is_object(), "{report}");
    let md = std::fs::read_to_string(out_dir.join("throughput.md")).unwrap();
    assert!(
        md.contains("Beside PyTorch") && md.contains("goals met"),
        "{md}"
    );
}

#[test]
fn bench_train_refuses_bad_input_before_measuring() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("results.json");
    std::fs::write(&bad, b"{\"framework\": \"pytorch\", \"results\": [").unwrap();
    let out = unbolt(&[
        "bench",
        "train",
        "--networks",
        "force",
        "--pytorch",
        path(&bad),
        "--out",
        path(tmp.path()),
    ]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(err.contains("results.json"), "{err}");
    assert!(!tmp.path().join("throughput.json").exists());
    let out = unbolt(&[
        "bench",
        "train",
        "--networks",
        "forse",
        "--out",
        path(tmp.path()),
    ]);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("unknown network `forse`"),
        "{}",
        text(&out.stderr)
    );
}
