//! `qipp study --spec`: the paper's Table I as a spec gives what the hard-coded
//! enumeration gave; any spec resumes, shards, merges and stays deterministic; a spec
//! setting means what the `qipp run` flag means; a bad spec is one line naming file,
//! line and key, and runs nothing; the README's settings table is the generated one.

mod support;

use std::path::{Path, PathBuf};
use support::{fixture, qipp, qipp_command, runs_without_wall_time};

/// A small study of the issue's shape on a built-in field (24 missions of 4 steps).
const SMALL_SPEC: &str = r#"name = "c-sweep"
seeds = 2
datasets = ["synthetic-A"]
quantiles = ["quartiles", "extrema"]
[fixed]
budget = 4
queries = 4
comm = "stochastic"
[axes]
robots = [1, 2]
variance-weight = [0.001, 0.01, 0.1]
[[compare]]
axis = "variance_weight"
pairs = [[0.01, 0.001], [0.01, 0.1]]
by = ["robots"]
"#;

fn write_spec(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `qipp study ARGS --out OUT`, asserting success.
fn study(out: &Path, args: &[&str]) {
    let o = qipp_command()
        .arg("study")
        .args(args)
        .args(["--out", out.to_str().unwrap()])
        .output()
        .expect("run qipp study");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `qipp merge FLAGS --out MERGED SHARDS` succeeds with the runs and stats of `whole`.
fn merge_gives_the_whole(merged: &Path, shards: &[&Path], flags: &[&str], whole: &Path) {
    let o = qipp_command()
        .arg("merge")
        .args(flags)
        .arg("--out")
        .arg(merged)
        .args(shards)
        .output()
        .expect("run qipp merge");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        runs_without_wall_time(merged),
        runs_without_wall_time(whole)
    );
    assert_eq!(
        text(&merged.join("stats.csv")),
        text(&whole.join("stats.csv"))
    );
}

fn text(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The paper's spec, built in or read from studies/, gives the rows and statistics that
/// the hard-coded Table I enumeration gave (fixtures written by the binary before
/// specs: `qipp study --datasets synthetic-A --quantiles extrema --seeds 1 --queries 4`,
/// and with `--experiment budget-type`).
#[test]
fn paper_spec_gives_the_hard_coded_study_bit_for_bit() {
    let want_runs = text(&fixture("paper-spec/runs.csv"));
    let want_stats = text(&fixture("paper-spec/stats.csv"));
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../studies/paper-table-1.toml");
    let small = [
        "--datasets",
        "synthetic-A",
        "--quantiles",
        "extrema",
        "--seeds",
        "1",
        "--queries",
        "4",
        "--no-figures",
        "--jobs",
        "2",
    ];
    for spec in [None, Some(file.to_str().unwrap())] {
        let dir = tempfile::tempdir().unwrap();
        let mut args: Vec<&str> = small.to_vec();
        if let Some(f) = spec {
            args.extend(["--spec", f]);
        }
        study(dir.path(), &args);
        let runs: String = runs_without_wall_time(dir.path())
            .iter()
            .map(|l| format!("{l}\n"))
            .collect();
        assert_eq!(runs, want_runs, "runs.csv, spec {spec:?}");
        assert_eq!(
            text(&dir.path().join("stats.csv")),
            want_stats,
            "stats.csv, spec {spec:?}"
        );
    }
    // One experiment: stats.csv still lists every comparison (the others with no pairs).
    let dir = tempfile::tempdir().unwrap();
    let mut args = small.to_vec();
    args.extend(["--experiment", "budget-type"]);
    study(dir.path(), &args);
    assert_eq!(
        text(&dir.path().join("stats.csv")),
        text(&fixture("paper-spec/stats-budget-type.csv"))
    );
}

/// Rows are the same whatever the thread count, and after a study is cut short (the
/// journal cut mid-line, as a kill leaves it) a rerun finishes it to the same rows.
#[test]
fn a_spec_study_is_deterministic_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(tmp.path(), "c.toml", SMALL_SPEC);
    let spec = spec.to_str().unwrap();
    let one = tmp.path().join("one");
    let two = tmp.path().join("two");
    study(&one, &["--spec", spec, "--jobs", "1", "--no-figures"]);
    study(&two, &["--spec", spec, "--jobs", "2"]);
    let want = runs_without_wall_time(&one);
    assert_eq!(
        want.len(),
        25,
        "header + 2 seeds x 2 sets x 2 teams x 3 weights"
    );
    assert_eq!(runs_without_wall_time(&two), want);
    assert!(two.join("report.md").exists() && two.join("figures/c-sweep-by-robots.svg").exists());
    let report = text(&two.join("report.md"));
    assert!(report.contains("| pooled | 0.01 | 0.001 |"), "{report}");

    // Keep 10 finished missions and a torn eleventh, as a study killed before it wrote
    // runs.csv leaves them, then rerun.
    let journal = text(&one.join("journal.csv"));
    let lines: Vec<&str> = journal.lines().collect();
    let mut cut: String = lines[..10].iter().map(|l| format!("{l}\n")).collect();
    cut.push_str(&lines[10][..lines[10].len() / 2]);
    std::fs::write(one.join("journal.csv"), cut).unwrap();
    std::fs::remove_file(one.join("runs.csv")).unwrap();
    let o = qipp_command()
        .args([
            "study",
            "--spec",
            spec,
            "--jobs",
            "2",
            "--no-figures",
            "--out",
        ])
        .arg(&one)
        .output()
        .unwrap();
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("10 already done, 14 to run") && err.contains("1 line not readable (line 11)"),
        "{err}"
    );
    assert_eq!(runs_without_wall_time(&one), want);
}

/// Shards of a spec merge to the whole study; shards of two specs are refused.
#[test]
fn shards_of_a_spec_merge_and_another_spec_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(tmp.path(), "c.toml", SMALL_SPEC);
    let spec = spec.to_str().unwrap();
    let whole = tmp.path().join("whole");
    study(&whole, &["--spec", spec, "--no-figures"]);
    let (s1, s2) = (tmp.path().join("s1"), tmp.path().join("s2"));
    study(&s1, &["--spec", spec, "--shard", "1/2", "--no-figures"]);
    study(&s2, &["--spec", spec, "--shard", "2/2", "--no-figures"]);
    let merged = tmp.path().join("merged");
    merge_gives_the_whole(&merged, &[&s1, &s2], &[], &whole);
    assert!(merged.join("report.md").exists());

    let other = write_spec(
        tmp.path(),
        "d.toml",
        &SMALL_SPEC.replace("seeds = 2", "seeds = 3"),
    );
    let s3 = tmp.path().join("s3");
    study(
        &s3,
        &[
            "--spec",
            other.to_str().unwrap(),
            "--shard",
            "2/2",
            "--no-figures",
        ],
    );
    let out = tmp.path().join("refused");
    let (code, _, err) = qipp(&[
        "merge",
        "--out",
        out.to_str().unwrap(),
        s1.to_str().unwrap(),
        s3.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(
        err.contains("a shard of another study than") && err.contains("(seeds differs"),
        "{err}"
    );
    assert!(!out.exists());
}

/// A folder of a study is not resumed with other planner flags or another spec: its
/// files stay as they were.
#[test]
fn a_resume_with_other_settings_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(tmp.path(), "c.toml", SMALL_SPEC);
    let spec = spec.to_str().unwrap();
    let out = tmp.path().join("out");
    study(&out, &["--spec", spec, "--no-figures", "--seeds", "1"]);
    let before = text(&out.join("runs.csv"));
    for extra in [
        vec!["--spec", spec, "--seeds", "1", "--depth", "3"],
        vec!["--spec", spec, "--seeds", "2"],
        vec!["--seeds", "1"],
    ] {
        let mut args = vec!["study", "--no-figures", "--out", out.to_str().unwrap()];
        args.extend(extra.iter().copied());
        let (code, _, err) = qipp(&args);
        assert_eq!(code, 1, "{extra:?}");
        assert!(err.contains("another study"), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
    }
    assert_eq!(text(&out.join("runs.csv")), before);
}

/// A setting in a spec flies the mission the `qipp run` flag flies, bit for bit.
#[test]
fn a_spec_setting_means_what_the_run_flag_means() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(tmp.path(), "c.toml", SMALL_SPEC);
    let out = tmp.path().join("out");
    study(&out, &["--spec", spec.to_str().unwrap(), "--no-figures"]);
    let row = runs_without_wall_time(&out)
        .into_iter()
        .find(|l| l.starts_with("c-sweep,synthetic-A,extrema,2,4,stochastic,4,0.1,1,"))
        .expect("the row");
    let rmse: f64 = row.split(',').nth(9).unwrap().parse().unwrap();
    let (code, stdout, err) = qipp(&[
        "run",
        "--dataset",
        "synthetic-A",
        "--quantiles",
        "extrema",
        "--robots",
        "2",
        "--budget",
        "4",
        "--queries",
        "4",
        "--variance-weight",
        "0.1",
        "--seed",
        "1",
    ]);
    assert_eq!(code, 0, "{err}");
    let run: f64 = stdout
        .trim()
        .strip_prefix("rmse,")
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(run.to_bits(), rmse.to_bits(), "{run} vs {rmse}");
}

/// Each bad spec: exit 1, one line `FILE:LINE: KEY: problem`, nothing run, an existing
/// output folder untouched.
#[test]
fn bad_specs_name_file_line_and_key_and_run_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("keep.txt"), "mine").unwrap();
    let cases: [(&str, &str, &str, &str); 10] = [
        (
            "unknown key",
            "seeds = 2",
            "seeds = 2\ncolour = \"red\"",
            ":3: colour: unknown key",
        ),
        (
            "unknown setting",
            "budget = 4",
            "budgett = 4",
            ":6: fixed.budgett: unknown setting",
        ),
        (
            "study-level setting",
            "budget = 4",
            "seed = 4",
            ":6: fixed.seed: not a setting a spec can name",
        ),
        (
            "wrong type",
            "budget = 4",
            "budget = \"four\"",
            ":6: fixed.budget: invalid value 'four' for '--budget",
        ),
        (
            "an array for a value",
            "budget = 4",
            "budget = [4]",
            ":6: fixed.budget: want a string, number or boolean",
        ),
        (
            "out of range",
            "robots = [1, 2]",
            "robots = [1, 20]",
            ":10: axes.robots: --robots 20: must be 1 to",
        ),
        (
            "out of range, on the first value of a later axis",
            "variance-weight = [0.001,",
            "variance-weight = [-1, 0.001,",
            ":11: axes.variance_weight: --variance-weight -1 must be finite and >= 0",
        ),
        (
            "axis with no values",
            "robots = [1, 2]",
            "robots = []",
            ":10: axes.robots: an axis with no values",
        ),
        (
            "compared value not on its axis",
            "[0.01, 0.1]]",
            "[0.01, 0.5]]",
            ":14: compare.pairs: 0.5 is not on axis variance_weight",
        ),
        (
            "dataset that does not load",
            "[\"synthetic-A\"]",
            "[\"synthetic-A\",\n  \"no-such-lake.tif\"]",
            ":4: datasets: no-such-lake.tif: cannot read",
        ),
    ];
    for (what, from, to, want) in cases {
        assert!(SMALL_SPEC.contains(from), "{what}");
        let spec = write_spec(tmp.path(), "bad.toml", &SMALL_SPEC.replacen(from, to, 1));
        let (code, _, err) = qipp(&[
            "study",
            "--spec",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 1, "{what}: {err}");
        assert_eq!(err.lines().count(), 1, "{what}: {err}");
        assert!(err.contains(&format!("bad.toml{want}")), "{what}: {err}");
        let entries: Vec<_> = std::fs::read_dir(&out).unwrap().collect();
        assert_eq!(entries.len(), 1, "{what}: the output folder was touched");
    }
    let err = study_error(tmp.path(), &SMALL_SPEC.replace("budget = 4", "budget = 0"));
    assert!(
        err.contains("bad.toml:6: fixed.budget: --budget 0"),
        "{err}"
    );
}

/// The README's table of settings is `qipp study --list-settings`, which reads
/// `qipp run`'s own flags.
#[test]
fn readme_settings_table_is_the_generated_one() {
    let (code, table, err) = qipp(&["study", "--list-settings"]);
    assert_eq!(code, 0, "{err}");
    let (_, help, _) = qipp(&["run", "--help"]);
    for line in table.lines().skip(2).take_while(|l| l.starts_with('|')) {
        let flag = line.split('`').nth(3).unwrap();
        assert!(help.contains(flag), "{flag} not in qipp run --help");
    }
    let readme = text(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md"));
    let begin = "<!-- settings: qipp study --list-settings -->\n";
    let end = "<!-- end of settings -->";
    let start = readme.find(begin).expect("README marker") + begin.len();
    let stop = start + readme[start..].find(end).expect("README end marker");
    assert_eq!(
        readme[start..stop],
        table,
        "README's settings table is stale: paste `qipp study --list-settings` between its markers"
    );
}

/// Several experiments make one study: runs.csv has every setting any of them names,
/// each gets its report section; an error inside one names it.
#[test]
fn several_experiments_make_one_study() {
    let multi = r#"name = "multi"
seeds = 2
datasets = ["synthetic-B"]
[fixed]
budget = 3
queries = 4

[[experiment]]
name = "depth-sweep"
axes = { depth = [2, 3] }

[[experiment]]
name = "planners"
fixed = { robots = 2 }
axes = { planner = ["pomcpow", "random", "lawnmower"] }
[[experiment.compare]]
axis = "planner"
pairs = [["random", "pomcpow"], ["lawnmower", "pomcpow"]]
"#;
    let tmp = tempfile::tempdir().unwrap();
    let spec = write_spec(tmp.path(), "multi.toml", multi);
    let out = tmp.path().join("out");
    study(&out, &["--spec", spec.to_str().unwrap()]);
    let runs = runs_without_wall_time(&out);
    assert_eq!(
        runs[0],
        "experiment,dataset,quantiles,robots,budget,planner,queries,depth,seed,rmse,measurements,gp_rmse,\
         rmse_pooled,rmse_declustered,rmse_posterior,oracle_rmse,cover_pooled,cover_declustered,\
         cover_posterior,width_pooled,width_declustered,width_posterior,cover_t_pooled,cover_t_declustered"
    );
    assert_eq!(runs.len(), 1 + 4 + 6);
    assert!(runs[1].starts_with("depth-sweep,synthetic-B,quartiles,1,3,pomcpow,4,2,0,"));
    let stats = text(&out.join("stats.csv"));
    assert_eq!(stats.lines().count(), 3, "{stats}");
    assert!(stats
        .lines()
        .nth(1)
        .unwrap()
        .starts_with("planners,random,pomcpow,"));
    let report = text(&out.join("report.md"));
    assert!(
        report.contains("## planners: planner")
            && report.contains("## Experiment depth-sweep (no comparisons)")
    );
    assert!(
        out.join("figures/depth-sweep-depth.svg").exists()
            && out.join("figures/planners-all.svg").exists()
    );

    let bad = write_spec(
        tmp.path(),
        "bad.toml",
        &multi.replace("pairs = [[\"random\"", "pairs = [[\"randomm\""),
    );
    let (code, _, err) = qipp(&[
        "study",
        "--spec",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(
        err.contains("bad.toml:18: experiment[2].compare.pairs: randomm is not on axis planner"),
        "{err}"
    );
}

/// `cells = true` tests each pair in every dataset x quantile-set cell too, pooled over
/// the `by` axis and per value of it: stats.csv gets dataset and quantiles columns, each
/// cell's test uses that cell's runs only (the pair count says so), and the report has
/// the per-cell table. `cells` takes a boolean.
#[test]
fn a_comparison_per_cell() {
    let spec = r#"name = "cells"
seeds = 3
datasets = ["synthetic-B", "st-clair"]
quantiles = ["quartiles", "extrema"]
[fixed]
budget = 3
queries = 4
[axes]
robots = [1, 2]
planner = ["pomcpow", "greedy", "lawnmower"]
[[compare]]
axis = "planner"
pairs = [["lawnmower", "pomcpow"], ["lawnmower", "greedy"]]
by = ["robots"]
cells = true
"#;
    let tmp = tempfile::tempdir().unwrap();
    let path = write_spec(tmp.path(), "cells.toml", spec);
    let out = tmp.path().join("out");
    study(&out, &["--spec", path.to_str().unwrap()]);
    let stats = text(&out.join("stats.csv"));
    let lines: Vec<&str> = stats.lines().collect();
    assert!(lines[0].starts_with("experiment,robots,dataset,quantiles,a,b,n,"));
    // (pooled + 4 cells) x (pooled + 2 team sizes) x 2 pairs.
    assert_eq!(lines.len(), 1 + 5 * 3 * 2, "{stats}");
    let pairs_of = |prefix: &str| -> Vec<usize> {
        lines
            .iter()
            .filter(|l| l.starts_with(prefix))
            .map(|l| l.split(',').nth(10).unwrap().parse().unwrap())
            .collect()
    };
    // 2 datasets x 2 sets x 2 sizes x 3 seeds pooled; one cell: 2 sizes x 3 seeds;
    // one cell and size: 3 seeds.
    assert_eq!(pairs_of("cells,all,all,all,lawnmower,pomcpow,"), [24]);
    assert_eq!(
        pairs_of("cells,all,st-clair,extrema,lawnmower,pomcpow,"),
        [6]
    );
    assert_eq!(
        pairs_of("cells,2,synthetic-B,quartiles,lawnmower,greedy,"),
        [3]
    );
    let report = text(&out.join("report.md"));
    assert!(
        report.contains("### cells: per dataset and quantile set"),
        "{report}"
    );
    assert!(report.contains("| st-clair | extrema | robots = 1 | lawnmower | greedy | 3 |"));

    let err = study_error(tmp.path(), &spec.replace("cells = true", "cells = 1"));
    assert!(
        err.contains("bad.toml:15: compare.cells: want true or false"),
        "{err}"
    );
}

/// `qipp study` on `text` (written as `bad.toml`) into a fresh folder: it must fail
/// with exit 1 and make no folder; returns its stderr.
fn study_error(dir: &Path, text: &str) -> String {
    let spec = write_spec(dir, "bad.toml", text);
    let fresh = dir.join("fresh-for-a-bad-spec");
    let (code, _, err) = qipp(&[
        "study",
        "--spec",
        spec.to_str().unwrap(),
        "--out",
        fresh.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(!fresh.exists(), "an output folder was made for a bad spec");
    err
}

/// Folders of a qipp before specs (study.json listing only Table I's experiments,
/// datasets, quantile sets and seeds) were made with a start image at every start cell:
/// their rows are not this qipp's, so they do not resume, nor merge with this qipp's
/// shards, and the error says why.
#[test]
fn folders_of_a_qipp_before_specs_resume_and_merge() {
    let small = [
        "--experiment",
        "budget-type",
        "--datasets",
        "synthetic-A",
        "--quantiles",
        "quartiles",
        "--seeds",
        "1",
        "--queries",
        "4",
        "--no-figures",
    ];
    let old_manifest = r#"{"datasets":["synthetic-A"],"experiments":["budget-type"],"quantiles":["quartiles"],"seeds":1}"#;
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    study(&whole, &small);
    std::fs::write(whole.join("study.json"), old_manifest).unwrap();
    let o = qipp_command()
        .arg("study")
        .args(small)
        .arg("--out")
        .arg(&whole)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(1)
            && err.contains("another study (start_image (a folder of a qipp before specs imaged the start cells) differs)"),
        "{err}"
    );

    let mut shards = Vec::new();
    for i in 1..=2 {
        let dir = tmp.path().join(format!("s{i}"));
        let shard = format!("{i}/2");
        let mut args = small.to_vec();
        args.extend(["--shard", &shard]);
        study(&dir, &args);
        shards.push(dir);
    }
    std::fs::write(shards[0].join("study.json"), old_manifest).unwrap();
    let merged = tmp.path().join("merged");
    let (code, _, err) = qipp(&[
        "merge",
        "--out",
        merged.to_str().unwrap(),
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
    ]);
    assert!(
        code == 1
            && err.contains("shards of an older qipp (no spec in study.json) and of this one"),
        "{err}"
    );
}

/// Work too large to build is refused before anything is built, naming the product:
/// a spec of 10^12 seeds, `--seeds 100000000` over Table I, an axis of 300,000 values
/// (its duplicate check is linear); a spec read from an endless device is refused at
/// its size limit.
#[test]
fn huge_studies_are_refused_before_anything_is_built() {
    let tmp = tempfile::tempdir().unwrap();
    let err = study_error(
        tmp.path(),
        &SMALL_SPEC.replace("seeds = 2", "seeds = 1000000000000"),
    );
    assert!(
        err.contains("bad.toml:1: seeds: 12000000000000 rows (1 datasets x 2 quantile sets x 1000000000000 seeds x the settings of c-sweep (2 x 3 settings)), more than a study may have (250000)"),
        "{err}"
    );
    let fresh = tmp.path().join("fresh");
    let (code, _, err) = qipp(&[
        "study",
        "--seeds",
        "100000000",
        "--out",
        fresh.to_str().unwrap(),
    ]);
    assert!(
        code == 1
            && err.contains("(built in) with --seeds/--datasets/--quantiles: 36000000000 rows (3 datasets x 2 quantile sets x 100000000 seeds"),
        "{err}"
    );
    assert!(!fresh.exists());
    let values: Vec<String> = (0..300_000)
        .map(|i| format!("{}", 1.0 + i as f64))
        .collect();
    let wide = SMALL_SPEC.replace(
        "variance-weight = [0.001, 0.01, 0.1]",
        &format!("lengthscale = [{}]", values.join(", ")),
    );
    let wide = wide.replace("axis = \"variance_weight\"", "axis = \"lengthscale\"");
    let wide = wide.replace("[[0.01, 0.001], [0.01, 0.1]]", "[[1, 2]]");
    let err = study_error(tmp.path(), &wide);
    assert!(
        err.contains("2400000 rows") && err.contains("(2 x 300000 settings)"),
        "{err}"
    );
    if Path::new("/dev/zero").exists() {
        let (code, _, err) = qipp(&[
            "study",
            "--spec",
            "/dev/zero",
            "--out",
            fresh.to_str().unwrap(),
        ]);
        assert!(
            code == 1
                && err.contains("/dev/zero: larger than a study spec can be (16 MiB at most)"),
            "{err}"
        );
    }
}

/// A fixed setting that needs another (`reboot = "1@2"` needs `robots = 2`) is checked
/// with the other fixed settings: a valid spec runs; without the team it is refused at
/// the reboot's line.
#[test]
fn fixed_settings_are_checked_together() {
    let spec = r#"name = "reboots"
seeds = 1
datasets = ["synthetic-A"]
[fixed]
robots = 2
reboot = "1@2"
budget = 3
queries = 4
[axes]
comm = ["none", "full"]
"#;
    let tmp = tempfile::tempdir().unwrap();
    let path = write_spec(tmp.path(), "rb.toml", spec);
    study(
        &tmp.path().join("out"),
        &["--spec", path.to_str().unwrap(), "--no-figures"],
    );
    assert_eq!(runs_without_wall_time(&tmp.path().join("out")).len(), 3);
    let err = study_error(tmp.path(), &spec.replace("robots = 2", "robots = 1"));
    assert!(
        err.contains("bad.toml:6: fixed.reboot: --reboot 1@2: drone 1 is not in a team of 1"),
        "{err}"
    );
}

/// A study on values near 1e308 with `--normalise none`: the first mission's RMSE would
/// be inf; the study stops with the cause, never an `inf` row in runs.csv.
#[test]
fn an_overflowing_score_stops_the_study_naming_the_cause() {
    let tmp = tempfile::tempdir().unwrap();
    let npy = tmp.path().join("huge.npy");
    support::write_overflowing_npy(&npy);
    let spec = format!(
        "name = \"huge\"\nseeds = 1\ndatasets = [{:?}]\n[fixed]\nbudget = 2\nqueries = 4\n[axes]\nrobots = [1]\n",
        npy.to_str().unwrap()
    );
    let path = write_spec(tmp.path(), "huge.toml", &spec);
    let out = tmp.path().join("out");
    let (code, _, err) = qipp(&[
        "study",
        "--spec",
        path.to_str().unwrap(),
        "--normalise",
        "none",
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("the RMSE overflows") && err.contains("values overflow"),
        "{err}"
    );
    let runs = std::fs::read_to_string(out.join("runs.csv")).unwrap_or_default();
    assert!(!runs.contains("inf") && !runs.contains("NaN"), "{runs}");
}

/// A spec is checked whole before its first mission: a combination of axes that cannot
/// fly (the exact model on a lake past its window) and a lengthscale its features cannot
/// represent are refused naming the combination or the line; a name that cannot name a
/// file is refused at its line; duplicates are found by value, not spelling.
#[test]
fn specs_are_checked_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let head = "name = \"whole\"\nseeds = 1\ndatasets = [\"synthetic-A\"]\n[fixed]\nbudget = 2\nqueries = 4\n[axes]\n";
    let long = "a".repeat(5000);
    let cases = [
        (
            format!(
                "{head}workspace = [\"80x60\", \"160x120\"]\nmodel = [\"sparse\", \"exact\"]\n"
            ),
            "bad.toml:1: experiment whole: --model exact: the dense reference flies lakes up to \
             the planning window (80 m x 60 m); this one is 160 m x 120 m (with budget = 2, \
             queries = 4, workspace = 160x120, model = exact)"
                .to_string(),
        ),
        (
            format!("{head}lengthscale = [12, 0.5]\n"),
            "bad.toml:8: axes.lengthscale: --lengthscale 0.5: the lengthscale is shorter than \
             the inducing features' spacing"
                .to_string(),
        ),
        (
            head.replace("\"whole\"", &format!("\"{long}\"")) + "robots = [1]\n",
            format!(
                "bad.toml:1: name: \"{}...\" (5000 characters) cannot name a file",
                &long[..40]
            ),
        ),
        (
            head.replace("\"whole\"", "\"runs/one\"") + "robots = [1]\n",
            "bad.toml:1: name: \"runs/one\" (8 characters) cannot name a file".to_string(),
        ),
        (
            format!("{head}robots = [1, \"01\"]\n"),
            "bad.toml:8: axes.robots: value 01 twice (the same as 1)".to_string(),
        ),
        (
            format!("{head}workspace = [\"80x60\", \"80.0x60.0\"]\n"),
            "bad.toml:8: axes.workspace: value 80.0x60.0 twice (the same as 80x60)".to_string(),
        ),
    ];
    for (text, want) in cases {
        let err = study_error(tmp.path(), &text);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(&want), "{err}\nwant: {want}");
    }
}
