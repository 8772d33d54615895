//! Helpers every end-to-end test shares: running the binary and reading what it printed.

use std::path::Path;
use std::process::{Command, Output};

/// Runs `unbolt` with `args` from the workspace root (relative config paths resolve there).
pub fn unbolt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_unbolt"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run unbolt")
}

/// Bytes the binary printed, as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A temporary path as an argument.
pub fn path(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

/// stdout of a run that must have succeeded (else the test fails showing both streams).
pub fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        text(&out.stdout),
        text(&out.stderr)
    );
    text(&out.stdout)
}

/// stdout of a run that must have succeeded, parsed as JSON.
pub fn json(out: &Output) -> serde_json::Value {
    serde_json::from_str(&ok(out)).expect("stdout is JSON")
}

/// Starts `unbolt` with `args` from the workspace root, waits until `reached()` (or until it
/// exits on its own) and kills it (SIGKILL). Returns whether it had already finished.
pub fn kill_when(args: &[&str], reached: &dyn Fn() -> bool) -> bool {
    let mut child = Command::new(env!("CARGO_BIN_EXE_unbolt"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start unbolt");
    while !reached() && child.try_wait().expect("poll unbolt").is_none() {
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let finished = child.try_wait().expect("poll unbolt").is_some();
    let _ = child.kill();
    let _ = child.wait();
    finished
}
