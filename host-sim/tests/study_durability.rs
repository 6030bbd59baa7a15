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

/// `qipp ARGS` to completion: exit code and stderr.
fn run_qipp(args: &[&str]) -> (i32, String) {
    let o = qipp_command().args(args).output().expect("run qipp");
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The small study with `seeds` seeds.
fn with_seeds(seeds: &str) -> Vec<&str> {
    let mut args: Vec<&str> = SMALL.to_vec();
    let at = args.iter().position(|a| *a == "--seeds").expect("--seeds") + 1;
    args[at] = seeds;
    args
}

/// The small study into `out` (with `extra`), to completion: exit code and stderr.
fn small_study(out: &Path, extra: &[&str]) -> (i32, String) {
    small_study_seeds(out, "2", extra)
}

/// [`small_study`] with `seeds` seeds.
fn small_study_seeds(out: &Path, seeds: &str, extra: &[&str]) -> (i32, String) {
    let mut args = with_seeds(seeds);
    args.extend(["--jobs", "1", "--out", out.to_str().unwrap()]);
    args.extend(extra);
    run_qipp(&args)
}

/// One byte that is not UTF-8 (a power cut inside a multi-byte character), a torn line
/// in the middle and a torn tail lose those lines only: they are set aside in
/// journal.bad and said, their missions run again, runs.csv is the uninterrupted one.
#[test]
fn bad_bytes_in_the_journal_lose_only_their_lines() {
    let reference = tempfile::tempdir().unwrap();
    assert_eq!(small_study(reference.path(), &[]).0, 0);
    let expected = runs(reference.path());

    let dir = tempfile::tempdir().unwrap();
    assert_eq!(small_study(dir.path(), &[]).0, 0);
    let journal = dir.path().join("journal.csv");
    let text = std::fs::read(&journal).unwrap();
    let lines: Vec<&[u8]> = text
        .split(|&b| b == b'\n')
        .filter(|l| !l.is_empty())
        .collect();
    let mut bytes = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        if i == 3 {
            // Line 4 cut inside a two-byte character, then the next row.
            bytes.extend_from_slice(&l[..20]);
            bytes.push(0xC3);
        } else {
            bytes.extend_from_slice(l);
        }
        bytes.push(b'\n');
    }
    bytes.extend_from_slice(b"\xff\n");
    bytes.extend_from_slice(&lines[0][..30]);
    std::fs::write(&journal, &bytes).unwrap();

    // Killed before runs.csv was written: the unreadable line's mission runs again.
    std::fs::remove_file(dir.path().join("runs.csv")).unwrap();
    let (code, err) = small_study(dir.path(), &[]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("3 lines not readable (line 4, 17, 18) set aside in")
            && err.contains("journal.bad")
            && err.contains("15 already done, 1 to run"),
        "{err}"
    );
    assert_eq!(runs(dir.path()), expected);
    let bad = std::fs::read(dir.path().join("journal.bad")).unwrap();
    assert_eq!(
        bad.split(|&b| b == b'\n').filter(|l| !l.is_empty()).count(),
        3
    );
    assert_eq!(journal_rows(dir.path()), 16);

    // The next rerun finds the journal whole.
    let (code, err) = small_study(dir.path(), &[]);
    assert!(
        code == 0 && err.contains("16 already done, 0 to run"),
        "{err}"
    );
    assert!(!err.contains("not readable"), "{err}");
}

/// A journal lost whole (every line unreadable) is rebuilt from runs.csv: nothing runs
/// again and runs.csv keeps its rows; a runs.csv with more rows than the study would
/// write is never written over.
#[test]
fn runs_csv_is_never_written_over_with_fewer_rows() {
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(small_study(dir.path(), &[]).0, 0);
    let expected = runs(dir.path());
    std::fs::write(dir.path().join("journal.csv"), b"\xff\xfe\n").unwrap();
    let (code, err) = small_study(dir.path(), &[]);
    assert!(
        code == 0
            && err.contains("16 finished missions taken back from runs.csv")
            && err.contains("16 already done, 0 to run"),
        "{err}"
    );
    assert_eq!(runs(dir.path()), expected);
    assert_eq!(journal_rows(dir.path()), 16);

    // A row no mission of this study writes (seed 7): runs.csv is kept as it is.
    let path = dir.path().join("runs.csv");
    let mut text = std::fs::read_to_string(&path).unwrap();
    let row = text.lines().nth(1).unwrap().replacen(",0,", ",7,", 1);
    text.push_str(&row);
    text.push('\n');
    std::fs::write(&path, &text).unwrap();
    let (code, err) = small_study(dir.path(), &[]);
    assert!(
        code == 1 && err.contains("holds 17 rows, this run has only 16: kept as it is"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
}

/// Two writers on one folder: the second `study` (same flags or not) and a `merge`
/// into it are refused naming the first's pid; a killed holder blocks nothing.
/// A folder with rows but no study.json is not resumed under another study.json.
#[test]
fn one_writer_per_folder() {
    let dir = tempfile::tempdir().unwrap();
    let mut first = qipp_command()
        .args(with_seeds("6"))
        .args(["--jobs", "1", "--out"])
        .arg(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = first.id();
    let lock = dir.path().join("study.lock");
    let t0 = Instant::now();
    while std::fs::read_to_string(&lock).unwrap_or_default().trim() != pid.to_string() {
        assert!(t0.elapsed() < Duration::from_secs(20), "no lock taken");
        std::thread::sleep(Duration::from_millis(5));
    }
    let held = format!("in use by qipp pid {pid}");
    let (code, err) = small_study_seeds(dir.path(), "6", &[]);
    assert!(code == 1 && err.contains(&held), "{err}");
    let (code, err) = small_study_seeds(dir.path(), "6", &["--lengthscale", "30"]);
    assert!(code == 1 && err.contains(&held), "{err}");
    let other = tempfile::tempdir().unwrap();
    assert_eq!(small_study_seeds(other.path(), "1", &[]).0, 0);
    let out = dir.path().to_str().unwrap();
    let (code, err) = run_qipp(&["merge", "--no-figures", "--partial", "--out", out, out]);
    assert!(code == 1 && err.contains(&held), "{err}");
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first study ended too soon"
    );
    first.kill().unwrap();
    first.wait().unwrap();
    let (code, err) = small_study_seeds(dir.path(), "6", &[]);
    assert_eq!(code, 0, "{err}");

    std::fs::remove_file(dir.path().join("study.json")).unwrap();
    let (code, err) = small_study_seeds(dir.path(), "6", &["--lengthscale", "30"]);
    assert!(
        code == 1 && err.contains("finished rows but no study.json"),
        "{err}"
    );
}

/// A merge refuses a missing shard, an unfinished one and a shard given twice, naming
/// them, and writes nothing; `--partial` merges what there is and says what is
/// missing; a merge never writes over another study's folder or a shard's.
#[test]
fn merges_that_cannot_lie() {
    let tmp = tempfile::tempdir().unwrap();
    let reference = tmp.path().join("whole");
    assert_eq!(small_study(&reference, &[]).0, 0);
    let shard = |i: usize| tmp.path().join(format!("s{i}"));
    for i in 1..=4 {
        let s = format!("{i}/4");
        assert_eq!(small_study(&shard(i), &["--shard", &s]).0, 0);
    }
    let manifest = std::fs::read_to_string(shard(2).join("study.json")).unwrap();
    assert!(manifest.contains(r#""shard":"2/4""#), "{manifest}");
    let dir = |i: usize| shard(i).to_str().unwrap().to_string();
    let out = tmp.path().join("merged");
    let o = out.to_str().unwrap();
    let merge = |extra: &[&str], dirs: &[usize]| {
        let mut args = vec!["merge", "--out", o];
        args.extend(extra);
        let ds: Vec<String> = dirs.iter().map(|&i| dir(i)).collect();
        args.extend(ds.iter().map(String::as_str));
        run_qipp(&args)
    };
    let (code, err) = merge(&["--no-figures"], &[2, 3, 4]);
    assert!(
        code == 1
            && err.contains("4 of 16 missions missing: shard 1/4 not given (4 missions)")
            && err.contains("--partial"),
        "{err}"
    );
    assert!(!out.exists(), "a refused merge wrote its folder");

    let (code, err) = merge(&["--no-figures"], &[1, 2, 3, 3]);
    assert!(code == 1 && err.contains("shard 3/4 given twice"), "{err}");

    // Shard 3 unfinished: two of its missions lost.
    let j = shard(3).join("journal.csv");
    let full = std::fs::read_to_string(&j).unwrap();
    let kept: String = full.lines().skip(2).map(|l| format!("{l}\n")).collect();
    std::fs::write(&j, kept).unwrap();
    let (code, err) = merge(&["--no-figures"], &[1, 2, 3, 4]);
    assert!(
        code == 1 && err.contains(&format!("shard 3/4 ({}) is unfinished, 2 missing", dir(3))),
        "{err}"
    );
    assert!(!out.exists());

    let (code, err) = merge(&["--partial"], &[1, 2, 3, 4]);
    assert!(
        code == 0 && err.contains("partial: 2 of 16 missions missing"),
        "{err}"
    );
    let missing = std::fs::read_to_string(out.join("missing.csv")).unwrap();
    assert_eq!(missing.lines().count(), 1 + 2, "{missing}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.starts_with("> **Partial merge: 2 of 16 missions missing"),
        "{report}"
    );
    assert_eq!(runs(&out).len(), 1 + 14);

    // Shard 3 finished by rerunning its command: the merge is whole and equals the
    // unsharded study; missing.csv is gone.
    assert_eq!(small_study(&shard(3), &["--shard", "3/4"]).0, 0);
    let (code, err) = merge(&["--no-figures"], &[1, 2, 3, 4]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(runs(&out), runs(&reference));
    assert!(!out.join("missing.csv").exists());

    // Another study's folder, and a shard's, are not merged into.
    let other = tmp.path().join("other");
    assert_eq!(small_study(&other, &["--lengthscale", "30"]).0, 0);
    let before = std::fs::read(other.join("runs.csv")).unwrap();
    let ds = [dir(1), dir(2), dir(3), dir(4)];
    let mut args = vec!["merge", "--no-figures", "--out", other.to_str().unwrap()];
    args.extend(ds.iter().map(String::as_str));
    let (code, err) = run_qipp(&args);
    assert!(
        code == 1 && err.contains("another study (settings differs)"),
        "{err}"
    );
    assert_eq!(std::fs::read(other.join("runs.csv")).unwrap(), before);
    args[3] = ds[0].as_str();
    let (code, err) = run_qipp(&args);
    assert!(
        code == 1 && err.contains("holds shard 1/4 of this study, this run is the whole study"),
        "{err}"
    );
    // Nor is a shard resumed as another shard.
    let (code, err) = small_study(&shard(1), &["--shard", "2/4"]);
    assert!(
        code == 1 && err.contains("holds shard 1/4 of this study, this run is shard 2/4"),
        "{err}"
    );
}

/// The findings report of a study without some of the paper's experiments marks their
/// findings "not run", not "no" with NaN statistics.
#[test]
fn findings_of_experiments_not_run_say_so() {
    let dir = tempfile::tempdir().unwrap();
    let args: Vec<&str> = SMALL
        .iter()
        .copied()
        .filter(|a| *a != "--no-figures")
        .collect();
    let o = qipp_command()
        .args(args)
        .args(["--jobs", "2", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    for (n, e) in [(1, "spread"), (2, "spread"), (3, "budget"), (5, "comm")] {
        let row = format!(
            "| {n} | (experiment {e}) | no rows of experiment {e} in this study | not run |"
        );
        assert!(report.contains(&row), "{report}");
    }
    let four = report.lines().find(|l| l.starts_with("| 4 |")).unwrap();
    assert!(!four.contains("not run") && !four.contains("NaN"), "{four}");
}
