//! `qipp fly` against a real MAVLink implementation: the pymavlink vehicle
//! `tests/mavlink_vehicle.py` (PX4-style, offboard) over loopback UDP, loopback TCP and
//! a pty pair (`socat`), in MAVLink 1, 2 and PX4's switch from 1 to 2. A flown mission
//! equals `qipp run` bit for bit, alone and as a lockstep team of three; a lost
//! heartbeat holds and resumes, and so does a TCP reset or a serial link whose pty pair
//! goes away and comes back; garbage bytes are ignored and counted; other systems on
//! the link (as behind a router) are ignored.
//!
//! Needs a Python with pymavlink, named by `QIPP_PYMAVLINK_PYTHON` (`.ci/run` makes one:
//! `python3 -m venv /tmp/mavenv && /tmp/mavenv/bin/pip install pymavlink`); without it
//! each test skips in one line. Set but unusable, the tests fail. The serial tests also
//! need `socat` (skipped in one line without it, unless `QIPP_REQUIRE_LINKS` is set, as
//! `.ci/run` does).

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
    eprintln!(
        "UDP MAVLink 2: flown in {:.2} s",
        fly["flight"]["duration_s"].as_f64().unwrap()
    );
    assert!(
        lines.iter().any(|l| l == "companion_heartbeat 18 2"),
        "no MAV_TYPE_ONBOARD_CONTROLLER heartbeat in MAVLink 2: {lines:?}"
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

/// The links a flight is tested over: the vehicle's side and `qipp fly`'s.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Via {
    /// qipp udpin, the vehicle sends to it.
    Udp,
    /// The vehicle is the TCP server (ArduPilot SITL's 5760), qipp tcpout.
    TcpOut,
    /// qipp listens (tcpin), the vehicle connects.
    TcpIn,
    /// A pty pair made by socat, qipp on one end at 921600 baud.
    Serial,
}

/// `socat pty,raw,echo=0,link=DIR/autopilot pty,raw,echo=0,link=DIR/companion`, once
/// both ends exist.
fn pty_pair(dir: &Path) -> Child {
    let end = |n: &str| format!("pty,raw,echo=0,link={}", dir.join(n).display());
    let child = Command::new("socat")
        .args([end("autopilot"), end("companion")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start socat");
    let t0 = std::time::Instant::now();
    while !(dir.join("autopilot").exists() && dir.join("companion").exists()) {
        assert!(t0.elapsed().as_secs() < 10, "socat made no pty pair");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    child
}

/// Whether `socat` is here; `None` (and the one-line skip) when it is not and
/// `QIPP_REQUIRE_LINKS` is not set.
fn socat(test: &str) -> Option<()> {
    let here = Command::new("socat")
        .arg("-V")
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !here {
        assert!(
            std::env::var_os("QIPP_REQUIRE_LINKS").is_none(),
            "QIPP_REQUIRE_LINKS is set but socat is not installed"
        );
        eprintln!("{test}: skipped: socat is not installed (apt-get install socat)");
        return None;
    }
    Some(())
}

/// A running flight over `via`: `qipp fly`, the vehicle (its lines arrive on a
/// channel as it prints them), socat for a serial link.
struct Flight {
    fly: Child,
    vehicle: Child,
    lines: std::sync::mpsc::Receiver<String>,
    socat: Option<Child>,
    out: PathBuf,
}

fn start_flight(
    py: &Path,
    dir: &Path,
    via: Via,
    extra: &[&str],
    qipp_bin: Option<&Path>,
) -> Flight {
    let m = mission(dir, 0, 1, &[], false, &[]);
    let port = free_port();
    let (ours, theirs, socat) = match via {
        Via::Udp => (
            format!("udpin:127.0.0.1:{port}"),
            format!("udpout:127.0.0.1:{port}"),
            None,
        ),
        Via::TcpOut => (
            format!("tcpout:127.0.0.1:{port}"),
            format!("tcpin:127.0.0.1:{port}"),
            None,
        ),
        Via::TcpIn => (
            format!("tcpin:127.0.0.1:{port}"),
            format!("tcpout:127.0.0.1:{port}"),
            None,
        ),
        Via::Serial => (
            format!("serial:{}:921600", dir.join("companion").display()),
            format!("serial:{}", dir.join("autopilot").display()),
            Some(pty_pair(dir)),
        ),
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mavlink_vehicle.py");
    let mut vehicle = Command::new(py)
        .arg(script)
        .args(["--link", &theirs])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the pymavlink vehicle");
    let stdout = vehicle.stdout.take().unwrap();
    let (tx, lines) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for l in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            if tx.send(l).is_err() {
                break;
            }
        }
    });
    let out = dir.join("fly.json");
    let mut cmd = match qipp_bin {
        Some(b) => qemu_command(b),
        None => support::qipp_command(),
    };
    let fly = cmd
        .args(["fly", "--mavlink", &ours, "--mission", m.to_str().unwrap()])
        .args(["--out", out.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start qipp fly");
    Flight {
        fly,
        vehicle,
        lines,
        socat,
        out,
    }
}

/// Waits for the flight; exit code, stderr, RUN.json, the vehicle's lines.
fn finish(f: Flight) -> (i32, String, Value, Vec<String>) {
    let o = f.fly.wait_with_output().unwrap();
    let mut v = f.vehicle;
    let _ = v.kill();
    let vo = v.wait_with_output().unwrap();
    let verr = String::from_utf8_lossy(&vo.stderr);
    assert!(!verr.contains("Traceback"), "the vehicle failed: {verr}");
    if let Some(mut s) = f.socat {
        let _ = s.kill();
        let _ = s.wait();
    }
    let lines: Vec<String> = f.lines.try_iter().collect();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    let json = if f.out.exists() {
        read_json(&f.out)
    } else {
        Value::Null
    };
    (o.status.code().unwrap_or(-1), err, json, lines)
}

/// The framing words RUN.json uses.
fn words(framing: &str) -> &'static str {
    if framing == "1" {
        "mavlink1"
    } else {
        "mavlink2"
    }
}

/// Flies the test mission over `via` in `framing` (1, 2 or auto) and checks it is
/// `qipp run`'s, spoken in the right framing.
fn flies_as_qipp_run(test: &str, via: Via, framing: &str) {
    let Some(py) = python(test) else {
        return;
    };
    if via == Via::Serial && socat(test).is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let f = start_flight(&py, dir.path(), via, &["--framing", framing], None);
    let (code, err, fly, lines) = finish(f);
    assert_eq!(code, 0, "{err}");
    assert_same_mission(&fly, &run);
    let link = &fly["flight"]["mavlink"];
    assert_eq!(link["speaks"], words(framing), "{link}");
    assert_eq!(link["autopilot_speaks"], words(framing), "{link}");
    assert_eq!(link["garbage_bytes"], 0, "{link}");
    let v1 = link["v1_packets"].as_u64().unwrap();
    match framing {
        "1" => assert_eq!(v1, link["packets"].as_u64().unwrap(), "{link}"),
        "2" => assert_eq!(v1, 0, "{link}"),
        // PX4's MAV_PROTO_VER = 0: MAVLink 1 until it hears 2.
        _ => assert!(lines.iter().any(|l| l == "switched 2"), "{lines:?}"),
    }
    // Every setpoint understood: a MAVLink 1 vehicle takes none in MAVLink 2.
    let targets = lines.iter().filter(|l| l.starts_with("target ")).count();
    assert_eq!(targets, BUDGET as usize + 1, "{lines:?}");
    eprintln!(
        "{test}: {via:?} MAVLink {framing}: flown in {:.2} s",
        fly["flight"]["duration_s"].as_f64().unwrap()
    );
}

#[test]
fn over_udp_in_mavlink_1_a_flown_mission_equals_qipp_run() {
    flies_as_qipp_run(
        "over_udp_in_mavlink_1_a_flown_mission_equals_qipp_run",
        Via::Udp,
        "1",
    );
}

#[test]
fn over_udp_a_px4_switching_from_1_to_2_flies_qipp_runs_mission_in_2() {
    let test = "over_udp_a_px4_switching_from_1_to_2_flies_qipp_runs_mission_in_2";
    flies_as_qipp_run(test, Via::Udp, "auto");
}

#[test]
fn over_tcp_in_mavlink_2_and_1_a_flown_mission_equals_qipp_run() {
    let test = "over_tcp_in_mavlink_2_and_1_a_flown_mission_equals_qipp_run";
    flies_as_qipp_run(test, Via::TcpOut, "2");
    flies_as_qipp_run(test, Via::TcpOut, "1");
}

#[test]
fn over_tcp_listening_and_switching_from_1_to_2_a_flown_mission_equals_qipp_run() {
    let test = "over_tcp_listening_and_switching_from_1_to_2_a_flown_mission_equals_qipp_run";
    flies_as_qipp_run(test, Via::TcpIn, "auto");
}

#[test]
fn over_a_serial_pty_in_mavlink_2_1_and_the_switch_a_flown_mission_equals_qipp_run() {
    let test = "over_a_serial_pty_in_mavlink_2_1_and_the_switch_a_flown_mission_equals_qipp_run";
    for framing in ["2", "1", "auto"] {
        flies_as_qipp_run(test, Via::Serial, framing);
    }
}

/// A flight whose link drops once: held, reopened, resumed, `qipp run`'s drone.
fn check_dropped_and_resumed(fly: &Value, run: &Value, err: &str) {
    assert_same_drone(fly, run, 0);
    let holds = fly["flight"]["holds"].as_array().unwrap();
    assert_eq!(holds.len(), 1, "{holds:?} {err}");
    assert_eq!(holds[0]["cause"], "link_lost");
    assert!(holds[0]["to_s"].is_number());
    let link = &fly["flight"]["mavlink"];
    assert!(link["drops"].as_u64().unwrap() >= 1, "{link}");
    assert!(link["reopens"].as_u64().unwrap() >= 1, "{link}");
    eprintln!(
        "dropped and reopened ({} drops): flown in {:.2} s, held {:.2} s",
        link["drops"],
        fly["flight"]["duration_s"].as_f64().unwrap(),
        holds[0]["to_s"].as_f64().unwrap() - holds[0]["from_s"].as_f64().unwrap()
    );
}

#[test]
fn a_tcp_reset_is_reopened_and_the_mission_goes_on() {
    let Some(py) = python("a_tcp_reset_is_reopened_and_the_mission_goes_on") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let f = start_flight(&py, dir.path(), Via::TcpOut, &["--drop", "3:2.0"], None);
    let (code, err, fly, lines) = finish(f);
    assert_eq!(code, 0, "{err}");
    assert!(lines.iter().any(|l| l == "dropped"), "{lines:?}");
    check_dropped_and_resumed(&fly, &run, &err);
}

#[test]
fn a_serial_link_unplugged_and_plugged_back_is_reopened_and_the_mission_goes_on() {
    let test = "a_serial_link_unplugged_and_plugged_back_is_reopened_and_the_mission_goes_on";
    let Some(py) = python(test) else {
        return;
    };
    if socat(test).is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let mut f = start_flight(&py, dir.path(), Via::Serial, &[], None);
    // At the third setpoint the pty pair goes (both ends read end-of-file, as a USB
    // adapter pulled out), and comes back 2 s later under the same names.
    let mut targets = 0;
    while targets < 3 {
        let l = f
            .lines
            .recv_timeout(std::time::Duration::from_secs(30))
            .expect("the vehicle's third setpoint");
        targets += usize::from(l.starts_with("target "));
    }
    let mut s = f.socat.take().unwrap();
    s.kill().unwrap();
    s.wait().unwrap();
    std::thread::sleep(std::time::Duration::from_secs(2));
    f.socat = Some(pty_pair(dir.path()));
    let (code, err, fly, _) = finish(f);
    assert_eq!(code, 0, "{err}");
    check_dropped_and_resumed(&fly, &run, &err);
}

#[test]
fn behind_a_router_other_systems_heartbeats_and_positions_are_ignored() {
    let test = "behind_a_router_other_systems_heartbeats_and_positions_are_ignored";
    let Some(py) = python(test) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    let f = start_flight(&py, dir.path(), Via::Udp, &["--others"], None);
    let (code, err, fly, _) = finish(f);
    assert_eq!(code, 0, "{err}");
    assert_same_mission(&fly, &run);
    let link = &fly["flight"]["mavlink"];
    assert!(link["others_ignored"].as_u64().unwrap() > 10, "{link}");
}

/// `qemu-aarch64-static BIN`, Debian's aarch64 libraries as its root for the loader.
fn qemu_command(bin: &Path) -> Command {
    let mut c = Command::new("qemu-aarch64-static");
    c.args(["-L", "/usr/aarch64-linux-gnu"]).arg(bin);
    c
}

/// The aarch64 `qipp` (`cargo build --release -p qipp-sim --bin qipp --target
/// aarch64-unknown-linux-gnu`) and qemu to run it, or `None` and the one-line skip;
/// with `QIPP_REQUIRE_AARCH64` set (as `.ci/run` does after building it) both must be
/// there.
fn aarch64_qipp(test: &str) -> Option<PathBuf> {
    let bin = std::env::var_os("QIPP_AARCH64_BIN").map_or_else(
        || {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../target/aarch64-unknown-linux-gnu/release/qipp")
        },
        PathBuf::from,
    );
    let qemu = Command::new("qemu-aarch64-static")
        .arg("--version")
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    let required = std::env::var_os("QIPP_REQUIRE_AARCH64").is_some();
    if !(bin.is_file() && qemu) {
        assert!(
            !required,
            "QIPP_REQUIRE_AARCH64 is set but {} or qemu-aarch64-static is missing",
            bin.display()
        );
        eprintln!(
            "{test}: skipped: no aarch64 qipp at {} or no qemu-aarch64-static",
            bin.display()
        );
        return None;
    }
    Some(bin)
}

/// RUN.json without its wall times (`plan_ms`).
fn without_wall_times(mut v: Value) -> Value {
    for r in v["robots"].as_array_mut().unwrap() {
        r.as_object_mut().unwrap().remove("plan_ms");
    }
    v
}

#[test]
fn the_aarch64_build_runs_bit_for_bit_as_x86_64_and_flies_the_pymavlink_vehicle() {
    let test = "the_aarch64_build_runs_bit_for_bit_as_x86_64_and_flies_the_pymavlink_vehicle";
    let Some(bin) = aarch64_qipp(test) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = qipp_run(dir.path(), 1);
    // qipp run with the same flags (a team of 4, the paper's planner, fewer queries).
    let args = |out: &Path| -> Vec<String> {
        [
            "run",
            "--dataset",
            "st-clair",
            "--robots",
            "4",
            "--comm",
            "stochastic",
            "--budget",
            "6",
            "--queries",
            "40",
            "--seed",
            "5",
            "--out",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([out.display().to_string()])
        .collect()
    };
    let (x86, arm) = (dir.path().join("x86.json"), dir.path().join("arm.json"));
    let o = support::qipp_command().args(args(&x86)).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = qemu_command(&bin).args(args(&arm)).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        without_wall_times(read_json(&arm)),
        without_wall_times(read_json(&x86))
    );
    let Some(py) = python(test) else {
        return;
    };
    let mut f = start_flight(&py, dir.path(), Via::Udp, &[], Some(&bin));
    // Its peak resident memory, read while it flies (qemu's own included).
    let pid = f.fly.id();
    let mut peak_kb = 0u64;
    while f.fly.try_wait().unwrap().is_none() {
        if let Ok(s) = std::fs::read_to_string(format!("/proc/{pid}/status")) {
            if let Some(kb) = s
                .lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            {
                peak_kb = peak_kb.max(kb);
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let (code, err, fly, _) = finish(f);
    assert_eq!(code, 0, "{err}");
    assert_same_mission(&fly, &run);
    eprintln!(
        "{test}: aarch64 under qemu-user flown in {:.2} s, peak RSS {peak_kb} kB (qemu's included), binary {} bytes",
        fly["flight"]["duration_s"].as_f64().unwrap(),
        std::fs::metadata(&bin).unwrap().len()
    );
}
