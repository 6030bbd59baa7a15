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

/// Writes a little-endian float64 `.npy` of `rows x cols` (C order) at `path`.
pub fn write_f8_npy(path: &Path, rows: usize, cols: usize, values: &[f64]) {
    assert_eq!(values.len(), rows * cols);
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    let mut h = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    b.extend((h.len() as u16).to_le_bytes());
    b.extend(h.as_bytes());
    for v in values {
        b.extend(v.to_le_bytes());
    }
    std::fs::write(path, b).unwrap();
}

/// A 60 x 80 field of values near the largest float64 (`1e308`, every third `-1e308`):
/// any squared difference of two of them overflows.
pub fn write_overflowing_npy(path: &Path) {
    let v: Vec<f64> = (0..60 * 80)
        .map(|i| if i % 3 == 0 { -1e308 } else { 1e308 })
        .collect();
    write_f8_npy(path, 60, 80, &v);
}
