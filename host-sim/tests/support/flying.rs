//! What the `qipp fly` tests share: the mission file they fly, `qipp run` with the same
//! settings, starting `qipp fly`, and the comparison of a flown drone with the run's.

// Each test file compiles this module on its own and uses only part of it.
#![allow(dead_code)]

use super::support::{qipp, qipp_command};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The settings every test flies (small, so a mission takes about a second).
pub const BUDGET: u16 = 8;
pub const QUERIES: u32 = 30;
pub const SEED: u64 = 3;

/// Writes drone `drone`'s mission file in `dir`: a team of `robots` (radio on the given
/// ports when more than one), test timings with `timing`'s `(field, value)` overrides.
pub fn mission(
    dir: &Path,
    drone: usize,
    robots: usize,
    radio: &[u16],
    lockstep: bool,
    timing: &[(&str, &str)],
) -> PathBuf {
    // Renamed into place: a teammate's flight may be reading it already.
    let tmp = dir.join(format!("team.key.{drone}"));
    std::fs::write(&tmp, "5a".repeat(32)).unwrap();
    std::fs::rename(&tmp, dir.join("team.key")).unwrap();
    let radio_section = if robots > 1 {
        let to: Vec<String> = radio
            .iter()
            .enumerate()
            .filter(|&(k, _)| k != drone)
            .map(|(_, p)| format!("\"127.0.0.1:{p}\""))
            .collect();
        format!(
            "[radio]\nbind = \"127.0.0.1:{}\"\nsend_to = [{}]\n",
            radio[drone],
            to.join(", ")
        )
    } else {
        String::new()
    };
    let mut times = [
        ("tolerance_m", "0.5"),
        ("cell_timeout_s", "5.0"),
        ("camera_timeout_s", "2.0"),
        ("hold_after_s", "1.0"),
        ("give_up_after_s", "4.0"),
        ("ready_timeout_s", "20.0"),
        ("team_timeout_s", "20.0"),
    ];
    for &(k, v) in timing {
        if let Some(t) = times.iter_mut().find(|t| t.0 == k) {
            t.1 = v;
        }
    }
    let timing: String = times.iter().map(|(k, v)| format!("{k} = {v}\n")).collect();
    let text = format!(
        "drone = {drone}\n\
         [team]\nrobots = {robots}\nbudget = {BUDGET}\ncomm = \"full\"\nseed = {SEED}\n\
         key_file = \"team.key\"\nlockstep = {lockstep}\n\
         [planner]\nqueries = {QUERIES}\n\
         [camera]\nkind = \"simulated\"\ndataset = \"synthetic-A\"\n\
         {radio_section}\
         [timing]\n{timing}\
         [mavlink]\nsetpoint_hz = 50.0\n"
    );
    let path = dir.join(format!("mission-{drone}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// `qipp run` with the same settings: its RUN.json.
pub fn qipp_run(dir: &Path, robots: usize) -> Value {
    let out = dir.join(format!("run-{robots}.json"));
    let (code, _, err) = qipp(&[
        "run",
        "--dataset",
        "synthetic-A",
        "--robots",
        &robots.to_string(),
        "--comm",
        "full",
        "--budget",
        &BUDGET.to_string(),
        "--queries",
        &QUERIES.to_string(),
        "--seed",
        &SEED.to_string(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    read_json(&out)
}

pub fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// Starts `qipp fly` for a mission file against the companion port `port`.
pub fn spawn_fly(mission: &Path, port: u16, out: &Path) -> std::process::Child {
    qipp_command()
        .args([
            "fly",
            "--mavlink",
            &format!("udpin:127.0.0.1:{port}"),
            "--mission",
            mission.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start qipp fly")
}

/// The fields a flown drone must share with `qipp run`'s drone `k`.
pub fn assert_same_drone(fly: &Value, run: &Value, k: usize) {
    let (f, r) = (&fly["robots"][0], &run["robots"][k]);
    assert_eq!(f["id"], r["id"]);
    assert_eq!(f["path"], r["path"], "path of drone {k}");
    assert_eq!(
        f["own_estimate"], r["own_estimate"],
        "own estimate of drone {k}"
    );
}

/// A one-drone flight is `qipp run`'s one-drone mission: the drone, and the mission's
/// true values, estimate, RMSE and counts.
pub fn assert_same_mission(fly: &Value, run: &Value) {
    assert_same_drone(fly, run, 0);
    for key in [
        "true_values",
        "estimated_values",
        "rmse",
        "measurements",
        "images",
    ] {
        assert_eq!(fly[key], run[key], "{key}");
    }
}
