//! A study killed with SIGKILL at any moment and rerun loses no finished row and
//! duplicates none; the result is byte-identical (wall-time column aside) to an
//! uninterrupted run, whatever `--jobs`; shards merge to the same runs.

mod support;

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};
use support::{qipp_command, runs_without_wall_time as runs};

const SMALL: &[&str] = &[
    "study",
    "--experiment",
    "budget-type",
    "--datasets",
    "synthetic-A",
    "--quantiles",
    "quartiles",
    "--seeds",
    "2",
    "--queries",
    "8",
    "--no-figures",
];

fn study(out: &Path, extra: &[&str]) -> std::process::Child {
    qipp_command()
        .args(SMALL)
        .args(["--out", out.to_str().unwrap()])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start qipp study")
}

fn journal_rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("journal.csv"))
        .map(|t| {
            t.lines()
                .filter(|l| l.ends_with(|c: char| c.is_ascii_digit()))
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn sigkill_and_resume_loses_and_duplicates_nothing() {
    let reference = tempfile::tempdir().unwrap();
    assert!(study(reference.path(), &["--jobs", "1"])
        .wait()
        .unwrap()
        .success());
    let expected = runs(reference.path());
    assert!(expected.len() > 8, "{expected:?}");

    // Kill at several moments: before any mission ends, mid-way, late.
    let killed = tempfile::tempdir().unwrap();
    let mut kills = 0;
    for delay_ms in [30u64, 400, 900, 1500, 2500] {
        let mut child = study(killed.path(), &["--jobs", "2"]);
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(delay_ms) {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap(); // SIGKILL on Unix
            kills += 1;
        }
        child.wait().unwrap();
        let rows = journal_rows(killed.path());
        let text = std::fs::read_to_string(killed.path().join("journal.csv")).unwrap_or_default();
        let mut keys: Vec<&str> = text
            .lines()
            .filter_map(|l| l.rsplitn(4, ',').nth(3))
            .collect();
        let before = keys.len();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), before, "a mission was journaled twice");
        assert!(rows <= expected.len());
    }
    assert!(
        kills >= 1,
        "the study finished before any kill: make it longer"
    );
    assert!(study(killed.path(), &["--jobs", "2"])
        .wait()
        .unwrap()
        .success());
    assert_eq!(
        runs(killed.path()),
        expected,
        "resumed runs differ from an uninterrupted run"
    );

    // Shards, merged, give the same rows.
    let (s1, s2, merged) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    assert!(study(s1.path(), &["--shard", "1/2"])
        .wait()
        .unwrap()
        .success());
    assert!(study(s2.path(), &["--shard", "2/2"])
        .wait()
        .unwrap()
        .success());
    let status = qipp_command()
        .args([
            "merge",
            "--no-figures",
            "--out",
            merged.path().to_str().unwrap(),
        ])
        .args([s1.path(), s2.path()])
        .status()
        .unwrap();
    assert!(status.success());
    assert_eq!(runs(merged.path()), expected, "merged shards differ");
    assert!(merged.path().join("stats.csv").exists());
}
