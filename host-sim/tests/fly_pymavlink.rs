//! `qipp fly` against a real MAVLink implementation: the pymavlink vehicle
//! `tests/mavlink_vehicle.py` (PX4-style, offboard) on loopback UDP. A flown mission
//! equals `qipp run` bit for bit, alone and as a lockstep team of three; a lost
//! heartbeat holds and resumes; garbage bytes are ignored and counted.
//!
//! Needs a Python with pymavlink, named by `QIPP_PYMAVLINK_PYTHON` (`.ci/run` makes one:
//! `python3 -m venv /tmp/mavenv && /tmp/mavenv/bin/pip install pymavlink`); without it
//! each test skips in one line. Set but unusable, the tests fail.

#[path = "support/flying.rs"]
mod flying;
mod support;

use flying::{
    assert_same_drone, assert_same_mission, mission, qipp_run, read_json, spawn_fly, BUDGET,
};
use serde_json::Value;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The Python with pymavlink, or `None` (and the one-line skip) when none is named.
fn python(test: &str) -> Option<PathBuf> {
    let Some(p) = std::env::var_os("QIPP_PYMAVLINK_PYTHON") else {
        eprintln!("{test}: skipped: QIPP_PYMAVLINK_PYTHON is not set (a Python with pymavlink)");
        return None;
    };
    let ok = Command::new(&p)
        .args(["-c", "import pymavlink.mavutil"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "QIPP_PYMAVLINK_PYTHON={}: cannot import pymavlink",
        Path::new(&p).display()
    );
    Some(PathBuf::from(p))
}

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Starts the pymavlink vehicle for a companion on `port`, with extra arguments.
fn vehicle(py: &Path, port: u16, extra: &[&str]) -> Child {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mavlink_vehicle.py");
    Command::new(py)
        .arg(script)
        .args(["--companion", &format!("127.0.0.1:{port}")])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the pymavlink vehicle")
}

/// Stops the vehicle; the lines it printed.
fn stop(mut v: Child) -> Vec<String> {
    let _ = v.kill();
    let o = v.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("Traceback"), "the vehicle failed: {err}");
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(str::to_string)
        .collect()
}

/// Flies drone 0 alone against the pymavlink vehicle: exit code, stderr, RUN.json, the
/// vehicle's lines.
fn fly_alone(py: &Path, dir: &Path, extra: &[&str]) -> (i32, String, Value, Vec<String>) {
    let m = mission(dir, 0, 1, &[], false, &[]);
    let port = free_port();
    let v = vehicle(py, port, extra);
    let out = dir.join("fly.json");
    let o = spawn_fly(&m, port, &out).wait_with_output().unwrap();
    let lines = stop(v);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    (o.status.code().unwrap_or(-1), err, read_json(&out), lines)
}

#[test]
fn against_pymavlink_a_flown_mission_equals_qipp_run() {
    let Some(py) = python("against_pymavlink_a_flown_mission_equals_qipp_run") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let (code, err, fly, lines) = fly_alone(&py, dir.path(), &[]);
    assert_eq!(code, 0, "{err}");
    assert_same_mission(&fly, &run);
    let targets = lines.iter().filter(|l| l.starts_with("target ")).count();
    assert_eq!(targets, BUDGET as usize + 1, "{lines:?}");
    assert!(
        lines.iter().any(|l| l == "companion_heartbeat 18"),
        "no MAV_TYPE_ONBOARD_CONTROLLER heartbeat: {lines:?}"
    );
}

#[test]
fn against_pymavlink_a_lockstep_team_of_three_equals_qipp_run_full() {
    let Some(py) = python("against_pymavlink_a_lockstep_team_of_three_equals_qipp_run_full") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 3);
    let radio: Vec<u16> = (0..3).map(|_| free_port()).collect();
    let mut flights = vec![];
    for k in 0..3 {
        let m = mission(dir.path(), k, 3, &radio, true, &[]);
        let port = free_port();
        let v = vehicle(&py, port, &[]);
        let out = dir.path().join(format!("fly-{k}.json"));
        flights.push((spawn_fly(&m, port, &out), v, out));
    }
    for (k, (child, v, out)) in flights.into_iter().enumerate() {
        let o = child.wait_with_output().unwrap();
        stop(v);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "drone {k}: {err}");
        let fly = read_json(&out);
        assert_same_drone(&fly, &run, k);
        assert_eq!(
            fly["estimated_values"], run["estimated_values"],
            "drone {k}"
        );
        // Two teammates, an image after each of their BUDGET moves.
        assert_eq!(fly["frames_delivered"], 2 * BUDGET as u64, "drone {k}");
    }
}

#[test]
fn against_pymavlink_a_lost_heartbeat_holds_and_resumes() {
    let Some(py) = python("against_pymavlink_a_lost_heartbeat_holds_and_resumes") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let (code, err, fly, _) = fly_alone(&py, dir.path(), &["--silent", "2:2.0"]);
    assert_eq!(code, 0, "{err}");
    let holds = fly["flight"]["holds"].as_array().unwrap();
    assert_eq!(holds.len(), 1, "{holds:?}");
    assert_eq!(holds[0]["cause"], "link_lost");
    assert!(holds[0]["to_s"].is_number());
    assert_same_drone(&fly, &run, 0);
}

#[test]
fn against_pymavlink_garbage_bytes_are_ignored_and_counted() {
    let Some(py) = python("against_pymavlink_garbage_bytes_are_ignored_and_counted") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let (code, err, fly, lines) = fly_alone(&py, dir.path(), &["--garbage", "3:40"]);
    assert_eq!(code, 0, "{err}");
    assert_same_drone(&fly, &run, 0);
    let sent: u64 = lines.iter().filter(|l| l.starts_with("garbage ")).count() as u64 * 40;
    let counted = fly["flight"]["mavlink"]["garbage_bytes"].as_u64().unwrap();
    assert!(counted > 0 && counted <= sent, "{counted} of {sent}");
    assert_eq!(counted % 40, 0);
}
