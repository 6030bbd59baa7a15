//! `qipp fly` end to end against a fake autopilot written with the `mavlink` crate
//! (`support/vehicle.rs`) on loopback UDP: a flown mission equals `qipp run` bit for bit
//! (alone, and a lockstep team of three), and each fault behaves as documented. The
//! same against pymavlink: `fly_pymavlink.rs`.

#[path = "support/flying.rs"]
mod flying;
mod support;
#[path = "support/vehicle.rs"]
mod vehicle;

use flying::{
    assert_same_drone, assert_same_mission, mission, qipp_run, read_json, spawn_fly, BUDGET, SEED,
};
use serde_json::Value;
use std::path::{Path, PathBuf};
use support::qipp;
use vehicle::{free_port, Script, Vehicle};

/// Flies one drone against a fake vehicle running `script`: exit code, stderr, RUN.json,
/// what the vehicle saw.
fn fly_one(
    dir: &Path,
    script: Script,
    timing: &[(&str, &str)],
) -> (i32, String, Value, vehicle::Seen) {
    let m = mission(dir, 0, 1, &[], false, timing);
    let port = free_port();
    let v = Vehicle::start(format!("127.0.0.1:{port}").parse().unwrap(), script);
    let out = dir.join("fly.json");
    let child = spawn_fly(&m, port, &out);
    let o = child.wait_with_output().unwrap();
    let seen = v.stop();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    (o.status.code().unwrap_or(-1), err, read_json(&out), seen)
}

#[test]
fn a_flown_mission_equals_qipp_run_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let (code, err, fly, seen) = fly_one(dir.path(), Script::default(), &[]);
    assert_eq!(code, 0, "{err}");
    assert_same_mission(&fly, &run);
    assert_eq!(fly["flight"]["outcome"]["outcome"], "done");
    assert_eq!(fly["flight"]["skipped"], serde_json::json!([]));
    // One setpoint per cell flown to (start included), each a cell centre at 10 m.
    assert_eq!(
        seen.targets.len(),
        BUDGET as usize + 1,
        "{:?}",
        seen.targets
    );
    for (k, t) in seen.targets.iter().enumerate() {
        let cell = &run["robots"][0]["path"][k];
        let (col, row) = (cell[0].as_f64().unwrap(), cell[1].as_f64().unwrap());
        // Heading 90: x east, y north; cells 3.2 m x 2.4 m.
        assert!(
            (t.1 as f64 - (col + 0.5) * 3.2).abs() < 1e-4,
            "{t:?} {cell}"
        );
        assert!(
            (t.0 as f64 - (row + 0.5) * 2.4).abs() < 1e-4,
            "{t:?} {cell}"
        );
        assert_eq!(t.2, -10.0);
    }
    assert!(seen.companion_heartbeats >= 1, "{seen:?}");
    assert!(err.contains("every step flown"), "{err}");
}

/// Flies a team of three `qipp fly`s against three fake vehicles, drone 2 started
/// `late_ms` after the others; their RUN.json, each checked to have ended well.
fn fly_team(dir: &Path, lockstep: bool, late_ms: u64) -> Vec<Value> {
    let radio: Vec<u16> = (0..3).map(|_| free_port()).collect();
    let mut flights = vec![];
    for k in 0..3 {
        if k == 2 {
            std::thread::sleep(std::time::Duration::from_millis(late_ms));
        }
        let m = mission(dir, k, 3, &radio, lockstep, &[]);
        let port = free_port();
        let v = Vehicle::start(
            format!("127.0.0.1:{port}").parse().unwrap(),
            Script::default(),
        );
        let out = dir.join(format!("fly-{k}.json"));
        flights.push((spawn_fly(&m, port, &out), v, out));
    }
    let mut runs = vec![];
    for (k, (child, v, out)) in flights.into_iter().enumerate() {
        let o = child.wait_with_output().unwrap();
        v.stop();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "drone {k}: {err}");
        runs.push(read_json(&out));
    }
    runs
}

#[test]
fn a_team_of_three_exchanges_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let flights = fly_team(dir.path(), false, 0);
    for (k, fly) in flights.iter().enumerate() {
        // Two teammates, an image after each of their BUDGET moves.
        assert_eq!(fly["frames_delivered"], 2 * BUDGET as u64, "drone {k}");
        assert_eq!(fly["flight"]["team_wait_timed_out"], false, "drone {k}");
        // Each holds the same frames: the same pooled estimate.
        assert_eq!(fly["estimated_values"], flights[0]["estimated_values"]);
        assert_eq!(fly["measurements"], flights[0]["measurements"]);
    }
}

#[test]
fn a_team_of_three_in_lockstep_equals_qipp_run_full_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 3);
    // Drone 2 starts late: its teammates' first frames find no listener and reach it
    // only because waiting drones send their frames again.
    let flights = fly_team(dir.path(), true, 1500);
    for (k, fly) in flights.iter().enumerate() {
        assert_same_drone(fly, &run, k);
        // Every drone holds every frame: the pooled estimate is the team's.
        assert_eq!(
            fly["estimated_values"], run["estimated_values"],
            "drone {k}"
        );
        assert_eq!(fly["measurements"], run["measurements"], "drone {k}");
        // Two teammates, an image after each of their BUDGET moves.
        assert_eq!(fly["frames_delivered"], 2 * BUDGET as u64, "drone {k}");
        assert_eq!(fly["flight"]["lockstep_timeouts"], serde_json::json!([]));
        if k < 2 {
            assert!(
                fly["flight"]["frames_resent"].as_u64().unwrap() > 0,
                "drone {k}"
            );
        }
        assert_eq!(fly["flight"]["rx"]["accepted"], 2 * BUDGET as u64);
    }
}

#[test]
fn a_lost_heartbeat_holds_keeps_the_belief_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let script = Script {
        silent: Some((2, 2.0)),
        ..Script::default()
    };
    let (code, err, fly, _) = fly_one(dir.path(), script, &[]);
    assert_eq!(code, 0, "{err}");
    let holds = fly["flight"]["holds"].as_array().unwrap();
    assert_eq!(holds.len(), 1, "{holds:?}");
    assert_eq!(holds[0]["cause"], "link_lost");
    assert!(holds[0]["to_s"].is_number(), "resumed: {holds:?}");
    assert!(
        err.contains("holding position") && err.contains("resuming"),
        "{err}"
    );
    // Said once in the hold, not once a loop.
    assert_eq!(
        err.matches("waiting for the autopilot's HEARTBEAT (none for over")
            .count(),
        1,
        "{err}"
    );
    // The belief was kept: the same mission as without the fault.
    assert_same_drone(&fly, &run, 0);
    assert_eq!(fly["estimated_values"], run["estimated_values"]);
}

#[test]
fn a_heartbeat_lost_for_good_gives_up_and_keeps_what_was_measured() {
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let script = Script {
        silent: Some((3, f64::INFINITY)),
        ..Script::default()
    };
    let (code, err, fly, _) = fly_one(dir.path(), script, &[]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("gave up: no HEARTBEAT from the autopilot"),
        "{err}"
    );
    let flight = &fly["flight"];
    assert_eq!(flight["outcome"]["outcome"], "gave_up");
    assert!(
        flight["outcome"]["reason"]["link_lost"]["silent_s"]
            .as_f64()
            .unwrap()
            > 4.0
    );
    // What was measured is all there: images so far, their pixels, the path's prefix.
    // Silent from the setpoint of the third step on: two steps imaged (no start image).
    assert_eq!(fly["images"], 2);
    assert_eq!(fly["flight"]["own_measurements"], fly["measurements"]);
    assert!(fly["measurements"].as_u64().unwrap() > 0);
    let path = fly["robots"][0]["path"].as_array().unwrap();
    let run_path = run["robots"][0]["path"].as_array().unwrap();
    assert_eq!(path.len(), 4);
    assert_eq!(path[..], run_path[..4]);
    // The same values as the run's first two images.
    let pixels = fly["measurements"].as_u64().unwrap();
    assert!(pixels > 0 && pixels <= 50, "{pixels}");
}

#[test]
fn a_setpoint_not_reached_in_time_is_skipped_and_costs_its_step() {
    let dir = tempfile::tempdir().unwrap();
    let script = Script {
        refuse_target: Some(3),
        ..Script::default()
    };
    let (code, err, fly, _) = fly_one(dir.path(), script, &[("cell_timeout_s", "1.0")]);
    assert_eq!(code, 0, "{err}");
    let skipped = fly["flight"]["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{skipped:?}");
    assert_eq!(skipped[0]["step"], 3);
    let reason = &skipped[0]["reason"]["not_reached"];
    assert!(reason["miss_m"].as_f64().unwrap() > 0.5, "{reason}");
    // The budget is honest: every step spent (the path is full length), one image short.
    assert_eq!(
        fly["robots"][0]["path"].as_array().unwrap().len(),
        BUDGET as usize + 1
    );
    assert_eq!(fly["images"], BUDGET as u64 - 1);
    assert_eq!(skipped[0]["cell"], fly["robots"][0]["path"][3]);
    assert!(err.contains("cell skipped"), "{err}");
}

#[test]
fn garbage_on_the_mavlink_port_is_ignored_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let script = Script {
        garbage: Some((3, 40)),
        ..Script::default()
    };
    let (code, err, fly, seen) = fly_one(dir.path(), script, &[]);
    assert_eq!(code, 0, "{err}");
    assert_same_drone(&fly, &run, 0);
    let link = &fly["flight"]["mavlink"];
    let garbage = link["garbage_bytes"].as_u64().unwrap();
    // Every garbage byte that arrived before the flight ended is counted, and only those.
    assert!(
        garbage > 0 && garbage <= seen.garbage_sent as u64,
        "{garbage} {seen:?}"
    );
    assert_eq!(garbage % 40, 0, "{garbage}");
    assert_eq!(link["garbage_datagrams"].as_u64().unwrap() * 40, garbage);
}

#[test]
fn fly_refuses_bad_input_in_one_line_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let m = mission(dir.path(), 0, 1, &[], false, &[]);
    let bad = |args: &[&str], want: &str| {
        let (code, _, err) = qipp(args);
        assert_ne!(code, 0, "{args:?}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(want), "{err} / {want}");
    };
    let ms = m.to_str().unwrap();
    bad(
        &["fly", "--mavlink", "tcp:1.2.3.4:5", "--mission", ms],
        "tcpout:HOST:PORT",
    );
    bad(
        &[
            "fly",
            "--mavlink",
            "serial:/dev/ttyAMA0:12345",
            "--mission",
            ms,
        ],
        "12345 baud is not a standard rate",
    );
    bad(
        &[
            "fly",
            "--mavlink",
            "serial:/nonexistent/tty:57600",
            "--mission",
            ms,
        ],
        "/nonexistent/tty",
    );
    bad(
        &["fly", "--mission", "/nonexistent/m.toml"],
        "/nonexistent/m.toml",
    );
    let text = std::fs::read_to_string(&m)
        .unwrap()
        .replace("queries = 30", "queries = 0");
    std::fs::write(&m, text).unwrap();
    bad(&["fly", "--mission", ms], "--queries");
}

/// Plays the external camera process: answers each `trigger-K.txt` in `dir` with
/// `image-K.txt` holding what the simulated camera measures there (so the mission is
/// `qipp run`'s), except image `bad`, written as garbage. Stops when `stop` is set.
fn camera_process(
    dir: PathBuf,
    bad: Option<u32>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<()> {
    use qipp_core::geometry::{Cell, Workspace};
    std::thread::spawn(move || {
        let field = qipp_sim::dataset::load("synthetic-A", &Default::default(), 125, 125).unwrap();
        let ws = Workspace::paper();
        let mut k = 0u32;
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            let trigger = dir.join(format!("trigger-{k:05}.txt"));
            let Ok(line) = std::fs::read_to_string(&trigger) else {
                std::thread::sleep(std::time::Duration::from_millis(2));
                continue;
            };
            let f: Vec<u64> = line
                .split_whitespace()
                .take(4)
                .map(|w| w.parse().unwrap())
                .collect();
            let (drone, step, cell) = (f[0] as u8, f[1] as u16, Cell::new(f[2] as u8, f[3] as u8));
            let text = if bad == Some(k) {
                "0.5 0.5 half 0.5\n".to_string()
            } else {
                let px =
                    qipp_sim::mission::camera_image(&field, &ws, cell, 0.05, SEED, drone, step);
                px.iter().map(|v| format!("{v}\n")).collect()
            };
            let tmp = dir.join(format!(".image-{k:05}.tmp"));
            std::fs::write(&tmp, text).unwrap();
            std::fs::rename(&tmp, dir.join(format!("image-{k:05}.txt"))).unwrap();
            k += 1;
        }
    })
}

/// Flies drone 0 with the file camera, the camera process making image `bad` bad.
fn fly_with_files(dir: &Path, bad: Option<u32>) -> (i32, String, Value) {
    let m = mission(dir, 0, 1, &[], false, &[]);
    let text = std::fs::read_to_string(&m).unwrap().replace(
        "kind = \"simulated\"\ndataset = \"synthetic-A\"",
        "kind = \"files\"\ndir = \"cam\"\nmask_dataset = \"synthetic-A\"",
    );
    std::fs::write(&m, text).unwrap();
    let cam = dir.join("cam");
    std::fs::create_dir(&cam).unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let camera = camera_process(cam, bad, stop.clone());
    let port = free_port();
    let v = Vehicle::start(
        format!("127.0.0.1:{port}").parse().unwrap(),
        Script::default(),
    );
    let out = dir.join("fly.json");
    let o = spawn_fly(&m, port, &out).wait_with_output().unwrap();
    v.stop();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    camera.join().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    (o.status.code().unwrap_or(-1), err, read_json(&out))
}

#[test]
fn the_file_camera_flies_qipp_runs_mission() {
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let (code, err, fly) = fly_with_files(dir.path(), None);
    assert_eq!(code, 0, "{err}");
    assert_same_drone(&fly, &run, 0);
    for key in ["true_values", "estimated_values", "measurements", "images"] {
        assert_eq!(fly[key], run[key], "{key}");
    }
}

#[test]
fn a_bad_camera_file_is_named_its_cell_skipped_and_nothing_else_lost() {
    let dir = tempfile::tempdir().unwrap();
    let (code, err, fly) = fly_with_files(dir.path(), Some(2));
    assert_eq!(code, 0, "{err}");
    let skipped = fly["flight"]["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{skipped:?}");
    let why = skipped[0]["reason"]["camera"].as_str().unwrap();
    assert!(
        why.contains("image-00002.txt: line 1: 'half' is not a number"),
        "{why}"
    );
    assert!(err.contains("image-00002.txt"), "{err}");
    // The third trigger (index 2) is step 3's: no start image.
    assert_eq!(skipped[0]["step"], 3);
    // Every other image is in: all steps but one.
    assert_eq!(fly["images"], BUDGET as u64 - 1);
    assert_eq!(
        fly["robots"][0]["path"].as_array().unwrap().len(),
        BUDGET as usize + 1
    );
}

#[test]
fn a_flight_killed_midway_keeps_every_image_in_its_journal() {
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    // Silent for good from the third step's setpoint, and no give-up for a minute: the
    // flight holds until it is killed.
    let m = mission(dir.path(), 0, 1, &[], false, &[("give_up_after_s", "60.0")]);
    let port = free_port();
    let script = Script {
        silent: Some((3, f64::INFINITY)),
        ..Script::default()
    };
    let v = Vehicle::start(format!("127.0.0.1:{port}").parse().unwrap(), script);
    let out = dir.path().join("fly.json");
    let mut child = spawn_fly(&m, port, &out);
    let journal = dir.path().join("fly.json.frames");
    let t0 = std::time::Instant::now();
    let own = || {
        qipp_sim::fly::journal::read(&journal)
            .map(|j| j.len())
            .unwrap_or(0)
    };
    while own() < 2 && t0.elapsed().as_secs() < 30 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(200));
    child.kill().unwrap(); // SIGKILL: no RUN.json
    child.wait().unwrap();
    v.stop();
    assert!(!out.exists());
    let frames = qipp_sim::fly::journal::read(&journal).unwrap();
    // Steps 1 and 2 imaged (no start image), then silence.
    assert_eq!(frames.len(), 2, "{frames:?}");
    for (k, (whose, bytes)) in frames.iter().enumerate() {
        assert_eq!(*whose, qipp_sim::fly::journal::Whose::Own);
        let f = qipp_core::wire::ObservationFrame::decode(bytes).unwrap();
        assert_eq!(f.step as usize, k + 1);
        let cell = &run["robots"][0]["path"][k + 1];
        assert_eq!(
            [f.cell.col as u64, f.cell.row as u64],
            [cell[0].as_u64().unwrap(), cell[1].as_u64().unwrap()]
        );
    }
}

#[test]
fn a_workspace_placed_by_latitude_and_longitude_flies_from_the_ekf_origin() {
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let m = mission(dir.path(), 0, 1, &[], false, &[]);
    // The corner 0.0001 deg north and 0.0002 deg east of the vehicle's EKF origin.
    let (lat0, lon0) = (47.3977419, 8.5455938);
    let text = std::fs::read_to_string(&m).unwrap().replace(
        "[camera]",
        &format!(
            "[workspace]\norigin_latlon = [{}, {}]\n[camera]",
            lat0 + 0.0001,
            lon0 + 0.0002
        ),
    );
    std::fs::write(&m, text).unwrap();
    let port = free_port();
    let script = Script {
        global_origin: Some((lat0, lon0)),
        ..Script::default()
    };
    let v = Vehicle::start(format!("127.0.0.1:{port}").parse().unwrap(), script);
    let out = dir.path().join("fly.json");
    let o = spawn_fly(&m, port, &out).wait_with_output().unwrap();
    let seen = v.stop();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(seen.origin_requests >= 1);
    let fly = read_json(&out);
    assert_same_drone(&fly, &run, 0);
    // The origin as sent (1e-7 degrees): the corner lies 11.13 m north, 15.09 m east.
    let m_per_deg = qipp_sim::fly::placement::M_PER_DEG;
    let lat_sent = (lat0 * 1e7).round() * 1e-7;
    let lon_sent = (lon0 * 1e7).round() * 1e-7;
    let n0 = (lat0 + 0.0001 - lat_sent) * m_per_deg;
    let e0 = (lon0 + 0.0002 - lon_sent) * m_per_deg * lat_sent.to_radians().cos();
    let placed = &fly["settings"]["placement"];
    assert!(
        (placed["origin_n"].as_f64().unwrap() - n0).abs() < 1e-6,
        "{placed}"
    );
    assert!(
        (placed["origin_e"].as_f64().unwrap() - e0).abs() < 1e-6,
        "{placed}"
    );
    for (k, t) in seen.targets.iter().enumerate() {
        let cell = &run["robots"][0]["path"][k];
        let (col, row) = (cell[0].as_f64().unwrap(), cell[1].as_f64().unwrap());
        assert!(
            (t.1 as f64 - e0 - (col + 0.5) * 3.2).abs() < 1e-4,
            "{t:?} {cell}"
        );
        assert!(
            (t.0 as f64 - n0 - (row + 0.5) * 2.4).abs() < 1e-4,
            "{t:?} {cell}"
        );
    }
}

#[test]
fn no_ekf_origin_gives_up_saying_so() {
    let dir = tempfile::tempdir().unwrap();
    let m = mission(dir.path(), 0, 1, &[], false, &[("ready_timeout_s", "1.0")]);
    let text = std::fs::read_to_string(&m).unwrap().replace(
        "[camera]",
        "[workspace]\norigin_latlon = [47.0, 8.0]\n[camera]",
    );
    std::fs::write(&m, text).unwrap();
    let port = free_port();
    let v = Vehicle::start(
        format!("127.0.0.1:{port}").parse().unwrap(),
        Script::default(),
    );
    let out = dir.path().join("fly.json");
    let o = spawn_fly(&m, port, &out).wait_with_output().unwrap();
    v.stop();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("GPS_GLOBAL_ORIGIN"), "{err}");
    let fly = read_json(&out);
    assert_eq!(fly["flight"]["outcome"]["outcome"], "gave_up");
    assert_eq!(fly["images"], 0);
}

/// `qipp fly` of `mission` against the udpin port `port`, which the test holds bound:
/// a flight that got as far as opening its link would fail to bind it.
fn fly_holding_the_port(mission: &Path, out: &Path, extra: &[&str]) -> (i32, String, String) {
    let held = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = held.local_addr().unwrap().port();
    let o = support::qipp_command()
        .args(["fly", "--mavlink", &format!("udpin:127.0.0.1:{port}")])
        .args(["--mission", mission.to_str().unwrap()])
        .args(["--out", out.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn settings_only_the_drone_checks_are_refused_before_a_socket_or_the_journal_is_touched() {
    let dir = tempfile::tempdir().unwrap();
    let m = mission(dir.path(), 0, 1, &[], false, &[]);
    let text = std::fs::read_to_string(&m).unwrap();
    let out = dir.path().join("fly.json");
    let journal = dir.path().join("fly.json.frames");
    // A crashed flight's journal: it must survive every refusal.
    std::fs::write(&journal, "own 0102\n").unwrap();
    for (field, bad, want) in [
        (
            "[planner]\n",
            "[planner]\nlengthscale = 0.0001\n",
            "planner.lengthscale is too short",
        ),
        (
            "[planner]\n",
            "[planner]\nstride = 100000\n",
            "planner.stride",
        ),
        (
            "[camera]\n",
            "[workspace]\nwidth_m = 1e30\n[camera]\n",
            "workspace is too large",
        ),
        (
            "key_file = \"team.key\"",
            "key_file = \"/dev/zero\"",
            "larger than 4096 bytes",
        ),
    ] {
        std::fs::write(&m, text.replacen(field, bad, 1)).unwrap();
        let t0 = std::time::Instant::now();
        let (code, _, err) = fly_holding_the_port(&m, &out, &[]);
        assert_ne!(code, 0, "{bad}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{bad}: {err}");
        assert!(err.contains(want), "{bad}: {err}");
        assert!(
            !err.contains("cannot open"),
            "{bad}: it opened the link: {err}"
        );
        assert!(t0.elapsed().as_secs() < 10, "{bad}");
        assert_eq!(std::fs::read_to_string(&journal).unwrap(), "own 0102\n");
        assert!(!dir.path().join("fly.json.frames.1").exists());
    }
}

#[test]
fn check_says_what_the_flight_would_do_and_opens_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let m = mission(dir.path(), 0, 1, &[], false, &[]);
    let out = dir.path().join("fly.json");
    let journal = dir.path().join("fly.json.frames");
    std::fs::write(&journal, "own 0102\n").unwrap();
    let (code, said, err) = fly_holding_the_port(&m, &out, &["--check"]);
    assert_eq!(code, 0, "{err}");
    for want in [
        "the mission is good",
        "udpin:127.0.0.1:",
        "start cell",
        "budget 8 steps",
        "simulated: images of synthetic-A",
        "team.key",
        "kept as",
        "fly.json.frames.1",
    ] {
        assert!(said.contains(want), "no '{want}' in:\n{said}");
    }
    assert_eq!(std::fs::read_to_string(&journal).unwrap(), "own 0102\n");
    assert!(!out.exists() && !dir.path().join("fly.json.frames.1").exists());
    // A bad camera source is found by the check too.
    let text = std::fs::read_to_string(&m)
        .unwrap()
        .replace("dataset = \"synthetic-A\"", "dataset = \"no-such-lake\"");
    std::fs::write(&m, text).unwrap();
    let (code, _, err) = fly_holding_the_port(&m, &out, &["--check"]);
    assert_ne!(code, 0);
    assert!(err.contains("no-such-lake"), "{err}");
}

#[test]
fn a_killed_flight_restarted_with_the_same_out_keeps_its_journal() {
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let m = mission(dir.path(), 0, 1, &[], false, &[]);
    let out = dir.path().join("fly.json");
    let journal = dir.path().join("fly.json.frames");
    let crashed = "own 0a0b\nteam 0c\n";
    std::fs::write(&journal, crashed).unwrap();
    let port = free_port();
    let v = Vehicle::start(
        format!("127.0.0.1:{port}").parse().unwrap(),
        Script::default(),
    );
    let o = spawn_fly(&m, port, &out).wait_with_output().unwrap();
    v.stop();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains("kept as") && err.contains("fly.json.frames.1"),
        "{err}"
    );
    let kept = dir.path().join("fly.json.frames.1");
    assert_eq!(std::fs::read_to_string(&kept).unwrap(), crashed);
    // The new flight's journal holds its own BUDGET images.
    assert_eq!(
        qipp_sim::fly::journal::read(&journal).unwrap().len(),
        BUDGET as usize
    );
    assert_same_mission(&read_json(&out), &run);
}
