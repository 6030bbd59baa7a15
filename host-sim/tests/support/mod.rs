//! What the host-sim integration tests share: the `qipp` binary, the fixtures and the
//! committed reference vectors, and a study's runs without their wall-time column.

// Each test file compiles this module on its own and uses only part of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// The `qipp` binary of this build, to be given its arguments.
pub fn qipp_command() -> Command {
    Command::new(env!("CARGO_BIN_EXE_qipp"))
}

/// Runs `qipp ARGS`: exit code, stdout and stderr.
pub fn qipp(args: &[&str]) -> (i32, String, String) {
    let out = qipp_command().args(args).output().expect("run qipp");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `host-sim/tests/fixtures/NAME`.
pub fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// The repository's `tests/vectors/NAME` (JSON), written by the script `make`.
pub fn vectors(name: &str, make: &str) -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/vectors")
        .join(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (run {make})", path.display()));
    serde_json::from_str(&text).expect("valid JSON")
}

/// The lines of `DIR/runs.csv` without the wall-time column (`plan_ms_median`): what a
/// study must reproduce bit for bit.
pub fn runs_without_wall_time(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("runs.csv")).expect("runs.csv");
    let wall = text
        .lines()
        .next()
        .and_then(|h| h.split(',').position(|c| c == "plan_ms_median"));
    text.lines()
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| Some(*i) != wall)
                .map(|(_, f)| f)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}
