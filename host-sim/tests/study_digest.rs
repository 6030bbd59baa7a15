//! A regression guard for refactors, not a numerical check: two small studies at the
//! paper's planner settings (the communication experiment on `synthetic-A`, extrema;
//! the budget-type experiment on `st-clair`, both quantile sets; one seed) must give the
//! committed `runs.csv` rows bit for bit (`tests/fixtures/study-digest/`, the wall-time
//! column `plan_ms_median` left out). They exercise the team loop with real signed frames in every
//! communication mode, Lloyd starts, shared budgets and both quantile sets.
//!
//! A change that is meant to move numbers regenerates the fixtures (the command is in the
//! failure message) and says in its commit what moved and why. The checks of the
//! numbers themselves are elsewhere: scipy, scikit-learn and numpy vectors, the exact
//! reference.

mod support;

use std::path::Path;
use support::{fixture, qipp_command, runs_without_wall_time};

/// `runs.csv` of `qipp study ARGS` in `dir`, without the last (wall-time) column.
fn runs(dir: &Path, args: &[&str]) -> String {
    let ok = qipp_command()
        .args(["study", "--seeds", "1", "--no-figures", "--jobs", "2"])
        .args(args)
        .args(["--out", dir.to_str().unwrap()])
        .output()
        .expect("run qipp study");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    runs_without_wall_time(dir)
        .iter()
        .map(|l| format!("{l}\n"))
        .collect()
}

fn check(name: &str, args: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let got = runs(dir.path(), args);
    let path = fixture("study-digest").join(format!("{name}.csv"));
    let want = std::fs::read_to_string(&path).expect("fixture");
    if got != want {
        let diff: Vec<String> = got
            .lines()
            .zip(want.lines())
            .filter(|(g, w)| g != w)
            .map(|(g, w)| format!("  got  {g}\n  want {w}"))
            .collect();
        panic!(
            "{name}: runs differ from {} ({} rows vs {}):\n{}\nregenerate: qipp study {} --seeds 1 \
             --no-figures --out DIR, then DIR/runs.csv without its plan_ms_median column into {}",
            path.display(),
            got.lines().count(),
            want.lines().count(),
            diff.join("\n"),
            args.join(" "),
            path.display()
        );
    }
}

#[test]
fn communication_study_is_unchanged() {
    check(
        "comm-synthetic-A-extrema",
        &[
            "--experiment",
            "comm",
            "--datasets",
            "synthetic-A",
            "--quantiles",
            "extrema",
        ],
    );
}

#[test]
fn budget_type_study_is_unchanged() {
    check(
        "budget-type-st-clair",
        &[
            "--experiment",
            "budget-type",
            "--datasets",
            "st-clair",
            "--quantiles",
            "quartiles,extrema",
        ],
    );
}
