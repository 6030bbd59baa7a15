//! The `qipp` binary end to end: each command on good input, and every bad input of the
//! README's table gets a non-zero exit and one line that names the problem, never a
//! panic, and no half-written output.

mod support;

use std::path::Path;
use support::{fixture, qipp};

/// Runs a bad command: non-zero exit, exactly one line on stderr containing `needle`.
fn rejects(args: &[&str], needle: &str) {
    let (code, _, err) = qipp(args);
    assert_ne!(code, 0, "{args:?} succeeded");
    assert!(
        !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
        "{args:?} panicked: {err}"
    );
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "{args:?}: not one line: {err}"
    );
    assert!(
        err.contains(needle),
        "{args:?}: '{err}' does not mention '{needle}'"
    );
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

#[test]
fn quantiles_command_matches_numpy_and_scipy() {
    let dir = tempfile::tempdir().unwrap();
    // numpy.quantile([1, 2, 3, 4, 10], [0.25, 0.5, 0.75]) = 2, 3, 4;
    // scipy.stats.mstats.mjci(..., [0.5]) = 0.8723..., by the committed vector script.
    let f = write(dir.path(), "v.txt", "1\n2\nnan\n3\n4\n10\n");
    let (code, out, err) = qipp(&["quantiles", "--values", &f, "--q", "0.25,0.5,0.75"]);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], "q,value,se");
    let vals: Vec<f64> = lines[1..]
        .iter()
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(vals, vec![2.0, 3.0, 4.0]);
}

#[test]
fn map_command_writes_one_row_per_pixel() {
    let dir = tempfile::tempdir().unwrap();
    let obs = write(
        dir.path(),
        "obs.csv",
        "x,y,value\n40,30,0.8\n41,30,0.7\n10,10,nan\n",
    );
    for model in ["sparse", "exact"] {
        let out = dir.path().join(format!("map-{model}.csv"));
        let (code, _, err) = qipp(&[
            "map",
            "--obs",
            &obs,
            "--raster",
            "20x15",
            "--model",
            model,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        let text = std::fs::read_to_string(&out).unwrap();
        let rows: Vec<&str> = text.lines().collect();
        assert_eq!(rows[0], "x,y,mean,variance");
        assert_eq!(rows.len(), 1 + 20 * 15);
        // Pixel (0, 0) centred at (2, 2) m; far from the data: prior mean 0, variance ~1.
        let first: Vec<f64> = rows[1].split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(&first[..2], &[2.0, 2.0]);
        assert!(first[3] > 0.9);
    }
}

/// A workspace larger than the sparse GP's window (the 400 x 300 m) is mapped
/// window by window: one row per pixel of the default raster (the paper's pixel), the
/// data's neighbourhood known, the far corner the prior; a window too large for the
/// features is refused, naming it.
#[test]
fn map_covers_a_lake_larger_than_the_window() {
    let dir = tempfile::tempdir().unwrap();
    let mut text = String::from("x,y,value\n");
    for k in 0..120 {
        let x = 5.0 + 3.2 * f64::from(k);
        text.push_str(&format!("{x},150,0.8\n{x},150.5,0.8\n"));
    }
    let obs = write(dir.path(), "obs.csv", &text);
    let out = dir.path().join("map.csv");
    let map = |extra: &[&str]| {
        let mut args = vec!["map", "--obs", &obs, "--workspace", "400x300"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        qipp(&args)
    };
    let (code, _, err) = map(&[]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 625 * 625);
    let at = |x: f64, y: f64| {
        rows.iter()
            .min_by(|a, b| {
                let d = |r: &Vec<f64>| (r[0] - x).powi(2) + (r[1] - y).powi(2);
                d(a).total_cmp(&d(b))
            })
            .unwrap()
            .clone()
    };
    for x in [20.0, 150.0, 330.0] {
        let r = at(x, 150.2);
        assert!(
            (r[2] - 0.8).abs() < 0.05 && r[3] < 0.01,
            "at ({x}, 150): {r:?}"
        );
    }
    let far = at(395.0, 5.0);
    assert!(far[2].abs() < 1e-6 && far[3] > 0.99, "far corner {far:?}");
    let (code, _, err) = map(&["--window=-10x-10"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("--window -10x-10"), "{err}");
    let (code, _, err) = map(&["--window", "200x150"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("--window 200x150") && err.contains("the lengthscale is shorter"),
        "{err}"
    );
}

/// `qipp bench --belief` times the windowed belief of any lake, the planning-step bench
/// a drone flying it; a lake past the core's refuses, naming the flag.
#[test]
fn bench_times_the_belief_of_a_larger_lake() {
    let (code, out, err) = qipp(&[
        "bench",
        "--belief",
        "--workspace",
        "320x240",
        "--images",
        "60",
        "--reps",
        "2",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("window move") && out.contains("Paper"),
        "{out}"
    );
    // The planning step on a 640 m x 480 m lake: the drone in its window.
    let (code, out, err) = qipp(&[
        "bench",
        "--workspace",
        "640x480",
        "--steps",
        "2",
        "--seeds",
        "1",
        "--images",
        "30",
        "--queries",
        "10",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("planning step (Drone::plan), 2 steps"),
        "{out}"
    );
    // Past the lake the core holds (255 cells of 3.2 m), the flag is named.
    let (code, _, err) = qipp(&["bench", "--workspace", "1000x480"]);
    assert_ne!(code, 0);
    assert!(err.contains("--workspace") && err.contains("255"), "{err}");
    let (code, _, err) = qipp(&["bench", "--belief", "--workspace", "640by480"]);
    assert_ne!(code, 0);
    assert!(err.contains("--workspace '640by480'"), "{err}");
}

/// `qipp run --workspace 640x480`: a lake 64 times the paper's (200 x 200 cells, 1000 x
/// 1000 pixels) flown in planning windows, by every planner and a team; the run records
/// the lake; bad lake flags are refused naming the flag.
#[test]
fn run_flies_a_lake_sixty_four_times_the_paper() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.json");
    for (planner, robots) in [("pomcpow", "2"), ("random", "1"), ("lawnmower", "1")] {
        let (code, stdout, err) = qipp(&[
            "run",
            "--workspace",
            "640x480",
            "--robots",
            robots,
            "--comm",
            "full",
            "--budget",
            "12",
            "--queries",
            "10",
            "--planner",
            planner,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{planner}: {err}");
        assert!(stdout.starts_with("rmse,"));
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        let s = &v["settings"];
        assert_eq!(s["grid"], serde_json::json!([200, 200]));
        assert_eq!(s["raster"], serde_json::json!([1000, 1000]));
        assert_eq!(s["windowed"], true);
        for r in v["robots"].as_array().unwrap() {
            let path = r["path"].as_array().unwrap();
            assert_eq!(path.len(), 13, "{planner}: start + 12 steps");
            assert!(path.iter().all(|c| c[0].as_u64().unwrap() < 200));
        }
        // Spread over the lake, the starts lie far past the paper's 25 x 25 cells.
        let start = &v["robots"][0]["path"][0];
        assert!(start[0].as_u64().unwrap() > 25 || start[1].as_u64().unwrap() > 25);
        assert!(v["measurements"].as_u64().unwrap() > 0);
    }
    for (args, want) in [
        (vec!["--workspace", "1000x480"], "--grid 313x200"),
        (
            vec!["--workspace", "640x480", "--raster", "999x1000"],
            "--raster 999x1000",
        ),
        (
            vec!["--workspace", "640x480", "--grid", "0x4"],
            "--grid 0x4",
        ),
        (
            vec!["--workspace", "640x480", "--window", "30x30"],
            "--window 30x30",
        ),
        (
            vec!["--workspace", "640x480", "--model", "exact"],
            "--model exact",
        ),
        (
            vec!["--workspace", "640x480", "--objective", "measured"],
            "--objective measured",
        ),
    ] {
        let mut argv = vec!["run", "--budget", "2"];
        argv.extend(args);
        let (code, _, err) = qipp(&argv);
        assert_ne!(code, 0, "{argv:?}");
        assert!(err.contains(want), "{argv:?}: {err}");
    }
}

/// A study whose axis is the lake: each dataset loaded once on each lake's raster, the
/// larger lake flown in windows; the same runs.csv with one worker or two.
#[test]
fn a_study_flies_lakes_of_two_sizes_the_same_with_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("lakes.toml");
    std::fs::write(
        &spec,
        "name = \"lakes\"\nseeds = 2\ndatasets = [\"st-clair\"]\n[fixed]\nbudget = 6\n\
         queries = 8\nrobots = 2\n[axes]\nworkspace = [\"80x60\", \"320x240\"]\n\
         planner = [\"pomcpow\", \"random\"]\n[[compare]]\naxis = \"planner\"\n\
         pairs = [[\"random\", \"pomcpow\"]]\nby = [\"workspace\"]\n",
    )
    .unwrap();
    let mut csv = vec![];
    for jobs in ["1", "2"] {
        let out = dir.path().join(format!("out-{jobs}"));
        let (code, _, err) = qipp(&[
            "study",
            "--spec",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            jobs,
            "--no-figures",
        ]);
        assert_eq!(code, 0, "{err}");
        // Everything but the plan times (`plan_ms_median`), bit for bit.
        csv.push(support::runs_without_wall_time(&out).join("\n"));
    }
    assert_eq!(csv[0], csv[1]);
    assert_eq!(
        csv[0].lines().filter(|l| l.contains(",320x240,")).count(),
        4
    );
    assert_eq!(csv[0].lines().filter(|l| l.contains(",80x60,")).count(), 4);
}

/// `qipp compare-reference --workspace`: on a lake larger than the window that one
/// workspace holds, the bounded core flies windows and the exact reference the whole
/// lake; a lake past a workspace is refused, naming the flags.
#[test]
fn compare_reference_flies_a_lake_past_the_window() {
    let (code, out, err) = qipp(&[
        "compare-reference",
        "--workspace",
        "160x120",
        "--grid",
        "25x25",
        "--lengthscale",
        "24",
        "--seeds",
        "1",
        "--budget",
        "3",
        "--queries",
        "10",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("median RMSE bounded"), "{out}");
    let (code, _, err) = qipp(&["compare-reference", "--workspace", "640x480"]);
    assert_ne!(code, 0);
    assert!(
        err.contains("--workspace 640x480") && err.contains("--grid"),
        "{err}"
    );
}

/// `qipp scale`: the scale table's rows, the same with one worker or two; bad lists are
/// refused naming the flag.
#[test]
fn scale_writes_its_table_the_same_with_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let mut tables = vec![];
    for jobs in ["1", "2"] {
        let json = dir.path().join(format!("scale-{jobs}.json"));
        let (code, out, err) = qipp(&[
            "scale",
            "--workspaces",
            "80x60,160x120",
            "--robots",
            "1,2",
            "--seeds",
            "2",
            "--datasets",
            "st-clair",
            "--queries",
            "8",
            "--jobs",
            jobs,
            "--json",
            json.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(out.contains("| 160 x 120 | 50 x 50 | 2 | 60 |"), "{out}");
        let mut rows: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(rows.as_array().unwrap().len(), 4);
        // Plan times differ from run to run; nothing else may.
        for r in rows.as_array_mut().unwrap() {
            r["plan_ms"] = serde_json::Value::Null;
        }
        assert!(rows[0]["gp_error"].is_array() && rows[1]["gp_error"].is_null());
        tables.push(rows);
    }
    assert_eq!(tables[0], tables[1]);
    for (flag, bad) in [("--robots", "0"), ("--workspaces", "80by60")] {
        let (code, _, err) = qipp(&["scale", flag, bad]);
        assert_ne!(code, 0);
        assert!(err.contains(flag), "{err}");
    }
}

#[test]
fn run_writes_the_documented_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.json");
    for planner in ["pomcpow", "random", "lawnmower", "greedy"] {
        let (code, stdout, err) = qipp(&[
            "run",
            "--budget",
            "4",
            "--queries",
            "20",
            "--planner",
            planner,
            "--seed",
            "3",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(stdout.starts_with("rmse,"));
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        for k in [
            "settings",
            "true_values",
            "estimated_values",
            "rmse",
            "measurements",
            "robots",
        ] {
            assert!(v.get(k).is_some(), "{planner}: no {k}");
        }
        let path = v["robots"][0]["path"].as_array().unwrap();
        assert_eq!(path.len(), 5, "{planner}: start + 4 steps");
        assert_eq!(v["robots"][0]["plan_ms"].as_array().unwrap().len(), 4);
        let m = v["measurements"].as_u64().unwrap();
        assert!(
            m > 0 && m <= 4 * 25,
            "{planner}: {m} measurements from 4 images (one after each move)"
        );
        // The second estimate: the drone's GP-mean quantiles, scored against the truth
        // as the RMSE over them (recomputed here from RUN.json's own numbers).
        let truth: Vec<f64> = serde_json::from_value(v["true_values"].clone()).unwrap();
        let own: Vec<f64> = serde_json::from_value(v["robots"][0]["own_estimate"].clone()).unwrap();
        let want = (truth
            .iter()
            .zip(&own)
            .map(|(t, o)| (t - o).powi(2))
            .sum::<f64>()
            / truth.len() as f64)
            .sqrt();
        let got = v["gp_rmse"].as_f64().unwrap();
        assert!(
            (got - want).abs() <= 1e-15,
            "{planner}: gp_rmse {got} vs {want}"
        );
        assert_eq!(v["own_rmse"][0].as_f64(), Some(got));
    }
}

#[test]
fn bad_input_is_one_line_and_never_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let obs_bad = write(d, "bad.csv", "x,y,value\n1,2,3\n4,five,6\n");
    let short_key = write(d, "short.key", "abcd\n");
    let obs_header = write(d, "hdr.csv", "a,b,c\n1,2,3\n");
    let obs_outside = write(d, "out.csv", "x,y,value\n100,2,3\n");
    let empty = write(d, "empty.txt", "");
    let nans = write(d, "nans.txt", "nan\nnan\n");
    let words = write(d, "words.txt", "1\nzwei\n");
    let corrupt_npy = write(d, "corrupt.npy", "\u{93}NUMPY garbage");
    let land = {
        // A 2 x 2 float64 .npy of NaNs: an all-no-data raster.
        let p = d.join("land.npy");
        support::write_f8_npy(&p, 2, 2, &[f64::NAN; 4]);
        p.to_string_lossy().into_owned()
    };
    // An IFD whose sizes overflow inside the tiff crate (found by mutating a fixture).
    let overflow_tif = fixture("overflow-ifd.tif");
    let overflow_tif = overflow_tif.to_str().unwrap();
    let unwritable = "/nonexistent-dir/out.json";
    let out = d.join("m.csv");
    let out = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["run", "--robots", "0"], "--robots 0"),
        (
            vec!["run", "--dataset", overflow_tif, "--band", "1"],
            "overflow-ifd.tif: TIFF",
        ),
        (vec!["run", "--robots", "99"], "--robots 99"),
        (vec!["run", "--budget", "0"], "--budget 0"),
        (vec!["run", "--spread", "1.5"], "--spread 1.5"),
        (vec!["run", "--quantiles", "0,0.5"], "outside (0, 1)"),
        (vec!["run", "--quantiles", "0.5,1.2"], "outside (0, 1)"),
        (vec!["run", "--dataset", "no-such-lake"], "no-such-lake"),
        (
            vec!["run", "--dataset", "/missing/file.npy"],
            "/missing/file.npy",
        ),
        (vec!["run", "--dataset", &corrupt_npy], "corrupt.npy"),
        (vec!["run", "--dataset", &land], "land.npy"),
        (vec!["run", "--dataset", &land, "--band", "2"], "band"),
        (vec!["run", "--comm", "telepathy"], "telepathy"),
        (vec!["run", "--dropout", "9@2"], "--dropout 9@2"),
        (vec!["run", "--reboot", "9@2"], "--reboot 9@2"),
        (vec!["run", "--reboot", "1-2"], "--reboot '1-2'"),
        (
            vec![
                "run", "--robots", "2", "--reboot", "1@2", "--model", "exact",
            ],
            "--reboot needs --model sparse",
        ),
        (vec!["run", "--blackout", "5-2"], "--blackout"),
        (vec!["run", "--depth", "99"], "--depth"),
        (vec!["run", "--queries", "0"], "--queries"),
        (vec!["run", "--normalise", "sqrt"], "sqrt"),
        (vec!["run", "--out", unwritable], "nonexistent-dir"),
        (vec!["run", "--no-such-flag"], "--no-such-flag"),
        (
            vec!["key-page", "--key-file", &short_key, "--out", out],
            "short.key: want the 32-byte mission key as 64 hex digits",
        ),
        (
            vec!["key-page", "--out", out],
            "give --key-file FILE or --random",
        ),
        (vec!["map", "--obs", &obs_bad, "--out", out], "bad.csv:3"),
        (vec!["map", "--obs", &obs_header, "--out", out], "hdr.csv:1"),
        (
            vec!["map", "--obs", &obs_outside, "--out", out],
            "out.csv:2",
        ),
        (
            vec!["map", "--obs", &obs_bad, "--raster", "0x5", "--out", out],
            "--raster",
        ),
        (
            vec![
                "map",
                "--obs",
                &obs_bad,
                "--workspace",
                "80by60",
                "--out",
                out,
            ],
            "--workspace",
        ),
        (
            vec!["map", "--obs", "/missing.csv", "--out", out],
            "/missing.csv",
        ),
        (vec!["quantiles", "--values", &empty], "empty"),
        (vec!["quantiles", "--values", &nans], "nan"),
        (
            vec!["quantiles", "--values", &words, "--q", "0.5"],
            "words.txt:2",
        ),
        (vec!["quantiles", "--values", &words, "--q", "1.5"], "1.5"),
        (vec!["study", "--seeds", "0"], "--seeds 0"),
        (vec!["study", "--experiment", "weather"], "weather"),
        (vec!["study", "--shard", "3/2"], "--shard"),
        (vec!["study", "--jobs", "0"], "--jobs 0"),
        (vec!["study", "--datasets", "no-such-lake"], "no-such-lake"),
        (
            vec!["study", "--out", "/proc/qipp-study"],
            "/proc/qipp-study",
        ),
        (
            vec!["merge", "--out", out, "/nonexistent-shard"],
            "nonexistent-shard",
        ),
    ];
    for (args, needle) in &cases {
        rejects(args, needle);
    }
    assert!(!Path::new(out).exists(), "a failed map left an output file");
}

/// `--profile paper` flies the firmware's drone (f32 hot loops: the host profile's mission
/// to rounding and Monte Carlo noise, itself bit for bit), and settings it cannot hold are refused in one line
/// naming the capacity.
#[test]
fn paper_profile_flies_and_refuses_what_does_not_fit() {
    let dir = tempfile::tempdir().unwrap();
    let run = |profile: &str| -> serde_json::Value {
        let out = dir.path().join(format!("{profile}.json"));
        let (code, _, err) = qipp(&[
            "run",
            "--dataset",
            "st-clair",
            "--robots",
            "3",
            "--budget",
            "4",
            "--seed",
            "2",
            "--profile",
            profile,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        serde_json::from_slice(&std::fs::read(out).unwrap()).unwrap()
    };
    let (host, paper) = (run("host"), run("paper"));
    assert_eq!(paper["settings"]["profile"], "paper");
    // The paper profile computes in f32 (and draws its imagined images in f32): the
    // same budget and images, not necessarily the same path, so not the same count of
    // measured (non-land) pixels (core/README.md).
    assert_eq!(host["images"], paper["images"], "images");
    let est = |v: &serde_json::Value| v["estimated_values"].as_array().unwrap().len();
    assert_eq!(est(&host), est(&paper));
    let rmse = paper["rmse"].as_f64().unwrap();
    assert!(rmse.is_finite() && rmse >= 0.0, "rmse {rmse}");
    // The same profile twice: bit for bit.
    let again = run("paper");
    for key in ["estimated_values", "rmse"] {
        assert_eq!(again[key], paper[key], "{key}");
    }
    let paths = |v: &serde_json::Value| -> Vec<serde_json::Value> {
        let robots = v["robots"].as_array().unwrap();
        robots.iter().map(|r| r["path"].clone()).collect()
    };
    assert_eq!(paths(&again), paths(&paper));
    rejects(
        &["run", "--profile", "paper", "--queries", "101"],
        "ACTION_NODES",
    );
    rejects(&["run", "--profile", "paper", "--depth", "5"], "DEPTH");
    rejects(
        &[
            "run",
            "--profile",
            "paper",
            "--quantiles",
            "0.1,0.25,0.5,0.75",
        ],
        "QUANTILES",
    );
}

/// `qipp run` of two drones on st-clair for `budget` steps with `seed` and `flags`,
/// its RUN.json (written to `dir/name.json`).
fn two_drone_run(
    dir: &Path,
    name: &str,
    budget: &str,
    seed: &str,
    flags: &[&str],
) -> serde_json::Value {
    let out = dir.join(format!("{name}.json"));
    let mut args = vec![
        "run",
        "--dataset",
        "st-clair",
        "--robots",
        "2",
        "--budget",
        budget,
        "--seed",
        seed,
    ];
    args.extend_from_slice(flags);
    args.extend(["--out", out.to_str().unwrap()]);
    let (code, _, err) = qipp(&args);
    assert_eq!(code, 0, "{err}");
    serde_json::from_slice(&std::fs::read(out).unwrap()).unwrap()
}

/// `--eager-rewards` (POMCPOW.jl's order) is recorded in RUN.json and flies the same
/// mission shape as the default deferred rewards, each bit for bit the same twice.
#[test]
fn eager_rewards_flag_is_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let run = |eager: bool| {
        let flags: &[&str] = if eager { &["--eager-rewards"] } else { &[] };
        two_drone_run(dir.path(), &format!("{eager}"), "5", "4", flags)
    };
    let (deferred, eager) = (run(false), run(true));
    assert_eq!(deferred["settings"]["eager_rewards"], false);
    assert_eq!(eager["settings"]["eager_rewards"], true);
    // Two drones, 5 steps, an image after each move; the paths (and so the land their
    // images see) may differ.
    assert_eq!(deferred["images"], 10);
    assert_eq!(eager["images"], 10);
    assert_eq!(deferred["settings"]["start_image"], false);
    for (v, again) in [(&deferred, run(false)), (&eager, run(true))] {
        assert_eq!(v["rmse"], again["rmse"]);
    }
}

/// `--objective measured` flies, is recorded in RUN.json, is deterministic, and is
/// refused (one line) where it has no meaning: the exact reference.
#[test]
fn objective_form_is_a_flag_recorded_and_refused_on_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let run = |objective: &str| {
        two_drone_run(dir.path(), objective, "4", "2", &["--objective", objective])
    };
    let (paper, measured) = (run("paper"), run("measured"));
    assert_eq!(paper["settings"]["objective"], "paper");
    assert_eq!(measured["settings"]["objective"], "measured");
    // Flown, not ignored: another mission.
    assert_ne!(paper["rmse"], measured["rmse"]);
    assert_eq!(measured["images"], 8);
    assert!(measured["gp_rmse"].as_f64().unwrap().is_finite());
    assert_eq!(measured["rmse"], run("measured")["rmse"]);
    rejects(
        &["run", "--objective", "measured", "--model", "exact"],
        "--objective measured runs on the sparse model only",
    );
    rejects(&["run", "--objective", "gp"], "--objective");
    rejects(&["run", "--k-observation", "0"], "KObservation");
}

/// Files that never end (`/dev/zero`) are read no further than their limit and refused
/// in one line naming the file and the limit (the datasets' 1 GiB limit holds for a
/// device too: `read_capped`'s unit test reads `/dev/zero` through the same path).
#[test]
fn endless_files_are_refused_at_their_limit() {
    if !Path::new("/dev/zero").exists() {
        eprintln!("no /dev/zero: skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x");
    let out = out.to_str().unwrap();
    rejects(
        &["key-page", "--key-file", "/dev/zero", "--out", out],
        "/dev/zero: larger than a key file can be (4 KiB at most)",
    );
    rejects(
        &["quantiles", "--values", "/dev/zero"],
        "/dev/zero: larger than a values file can be (64 MiB at most)",
    );
    rejects(
        &["map", "--obs", "/dev/zero", "--out", out],
        "/dev/zero: larger than an observations file can be (64 MiB at most)",
    );
    rejects(
        &["study", "--spec", "/dev/zero", "--out", out],
        "/dev/zero: larger than a study spec can be (16 MiB at most)",
    );
    assert!(!Path::new(out).exists());
}

/// A closed stdout (`qipp datasets | (exec 0<&-; true)`) ends the command quietly:
/// exit 0, nothing on stderr, and `run` still writes its RUN.json.
#[test]
fn a_closed_stdout_ends_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let run_json = dir.path().join("RUN.json");
    let run_json = run_json.to_str().unwrap();
    for args in [
        vec!["datasets"],
        vec!["study", "--list-settings"],
        vec!["--help"],
        vec!["run", "--budget", "2", "--queries", "4", "--out", run_json],
    ] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let o = support::qipp_command()
            .args(&args)
            .stdout(writer)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            o.status.success() && err.is_empty(),
            "{args:?}: {:?} {err}",
            o.status
        );
    }
    assert!(Path::new(run_json).exists());
}

/// A mission that measures nothing (`--grid 1x1`: no cell to fly to) is an error, not
/// `rmse,NaN` with exit 0.
#[test]
fn a_mission_that_measures_nothing_is_an_error() {
    rejects(
        &["run", "--grid", "1x1"],
        "the mission measured no pixel (grid 1x1, camera 5x5 px): its RMSE is not defined",
    );
}

/// `--estimator posterior` reports the team's posterior estimate: RUN.json's
/// `estimates.posterior` has finite values inside their intervals, and the top-level
/// `rmse` is its RMSE; the default mission records the same posterior, bit for bit, and
/// keeps the pooled estimate on top.
#[test]
fn run_reports_the_posterior_estimate() {
    let dir = tempfile::tempdir().unwrap();
    let run = |estimator: &str| {
        let out = dir.path().join(format!("{estimator}.json"));
        let (code, _, err) = qipp(&[
            "run",
            "--robots",
            "2",
            "--seed",
            "3",
            "--estimator",
            estimator,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        let text = std::fs::read_to_string(&out).unwrap();
        serde_json::from_str::<serde_json::Value>(&text).unwrap()
    };
    let post = run("posterior");
    let p = &post["estimates"]["posterior"];
    let list = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap_or_else(|| panic!("not a list: {v}"))
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let (values, lower, upper) = (list(&p["values"]), list(&p["lower"]), list(&p["upper"]));
    assert_eq!(values.len(), 3, "{p}");
    for ((v, l), u) in values.iter().zip(&lower).zip(&upper) {
        assert!(v.is_finite() && l.is_finite() && u.is_finite(), "{p}");
        assert!(l <= v && v <= u, "{l} <= {v} <= {u}");
    }
    assert!(lower.iter().zip(&upper).any(|(l, u)| l < u), "{p}");
    let rmse = p["rmse"].as_f64().unwrap();
    assert!(rmse.is_finite());
    assert_eq!(post["rmse"].as_f64().unwrap(), rmse);
    assert_eq!(list(&post["estimated_values"]), values);
    let pooled = run("pooled");
    assert_eq!(&pooled["estimates"]["posterior"], p);
    assert_eq!(
        pooled["rmse"].as_f64(),
        pooled["estimates"]["pooled"]["rmse"].as_f64()
    );
    assert_ne!(pooled["rmse"].as_f64(), Some(rmse));
}

/// The core's errors reach a user as words naming the flag or key, never as the core's
/// type names; `--reboot` and `--dropout` take the comma list a spec writes.
#[test]
fn core_errors_are_words_naming_the_setting() {
    let fast = ["run", "--budget", "2", "--queries", "4"];
    let with = |extra: &[&'static str]| -> Vec<&'static str> {
        fast.iter().chain(extra).copied().collect()
    };
    rejects(
        &with(&["--lengthscale", "0.5"]),
        "the lengthscale is shorter than the inducing features' spacing",
    );
    rejects(
        &with(&["--reboot", "0@999999"]),
        "--reboot '0@999999': the drone must be 0 to 15 and the round 0 to 65535",
    );
    rejects(
        &with(&["--dropout", "1@"]),
        "--dropout '1@': want DRONE@ROUND",
    );
    for flag in ["--reboot", "--dropout"] {
        let (code, out, err) = support::qipp(&with(&["--robots", "2", flag, "0@1,1@2"]));
        assert_eq!(code, 0, "{flag}: {err}");
        assert!(out.starts_with("rmse,"), "{flag}: {out}");
    }
    let (_, _, err) = support::qipp(&with(&["--lengthscale", "0.5"]));
    assert!(
        !err.contains("Gp(") && !err.contains("SpacingTooCoarse"),
        "{err}"
    );

    let dir = tempfile::tempdir().unwrap();
    let cam = "[camera]\nkind = \"simulated\"\ndataset = \"synthetic-A\"\n";
    for (body, want) in [
        (
            "[workspace]\ncamera = [0, 0]\n",
            "workspace.camera = [0, 0]: the camera must have 1 to 8 pixels a side",
        ),
        (
            "[workspace]\ngrid = [0, 25]\n",
            "workspace.grid = [0, 25]: the grid must have 1 to 64 cells a side",
        ),
        ("[team]\nrobots = 0\n", "team.robots = 0: must be 1 to 16"),
    ] {
        let m = write(dir.path(), "m.toml", &format!("drone = 0\n{body}{cam}"));
        let out = dir.path().join("RUN.json");
        rejects(
            &[
                "fly",
                "--mavlink",
                "udpin:127.0.0.1:0",
                "--mission",
                &m,
                "--out",
                out.to_str().unwrap(),
            ],
            want,
        );
    }
}

/// `--normalise none` on values near 1e308: the RMSE would overflow to inf; it is an
/// error naming the cause, never `rmse,inf`.
#[test]
fn an_overflowing_score_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let npy = dir.path().join("huge.npy");
    support::write_overflowing_npy(&npy);
    rejects(
        &[
            "run",
            "--dataset",
            npy.to_str().unwrap(),
            "--normalise",
            "none",
            "--budget",
            "2",
            "--queries",
            "4",
        ],
        "the RMSE overflows: the field's quantiles reach 1e308, too large to square (values overflow)",
    );
}
