//! A fake autopilot in Rust (the `mavlink` crate over loopback UDP) for `qipp fly`'s
//! tests: ArduCopter-style HEARTBEATs (armed, GUIDED), LOCAL_POSITION_NED moving toward
//! the last SET_POSITION_TARGET_LOCAL_NED at a set speed, and scripted faults.

use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavState, MavType, GPS_GLOBAL_ORIGIN_DATA,
    HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
};
use mavlink::MavHeader;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the fake vehicle does.
#[derive(Debug, Clone)]
pub struct Script {
    /// Speed toward the setpoint, m/s.
    pub speed: f64,
    /// No HEARTBEAT and no position for `s` seconds from the `k`-th distinct setpoint
    /// on (0 = the start): `(k, s)`; `s = INFINITY`: the link never comes back.
    pub silent: Option<(usize, f64)>,
    /// The vehicle does not move toward its `k`-th distinct setpoint (0 = the start).
    pub refuse_target: Option<usize>,
    /// The EKF origin (latitude, longitude, degrees) it answers a request for
    /// GPS_GLOBAL_ORIGIN with; `None`: it does not answer.
    pub global_origin: Option<(f64, f64)>,
    /// A datagram of `n` garbage bytes (no MAVLink start byte) after every `k`-th
    /// position report: `(k, n)`.
    pub garbage: Option<(usize, usize)>,
}

impl Default for Script {
    fn default() -> Self {
        Self {
            speed: 200.0,
            silent: None,
            refuse_target: None,
            global_origin: None,
            garbage: None,
        }
    }
}

/// What the fake vehicle saw.
#[derive(Debug, Clone, Default)]
pub struct Seen {
    /// Distinct setpoints, in order: `(north, east, down)`.
    pub targets: Vec<(f32, f32, f32)>,
    /// Setpoint messages received.
    pub setpoints: usize,
    /// Companion heartbeats (MAV_TYPE_ONBOARD_CONTROLLER) received.
    pub companion_heartbeats: usize,
    /// Other messages received.
    pub other: usize,
    /// Garbage bytes sent.
    pub garbage_sent: usize,
    /// Requests for GPS_GLOBAL_ORIGIN received.
    pub origin_requests: usize,
}

/// A running fake vehicle; [`Vehicle::stop`] ends it and returns what it saw.
pub struct Vehicle {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<Seen>,
}

fn send(sock: &UdpSocket, to: SocketAddr, seq: &mut u8, msg: &MavMessage) {
    let mut v = Vec::new();
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: *seq,
    };
    *seq = seq.wrapping_add(1);
    mavlink::write_v2_msg(&mut v, h, msg).unwrap();
    let _ = sock.send_to(&v, to);
}

impl Vehicle {
    /// Starts a vehicle that talks to the companion at `companion` (its udpin address).
    pub fn start(companion: SocketAddr, script: Script) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
            sock.set_read_timeout(Some(Duration::from_millis(2)))
                .unwrap();
            let mut seen = Seen::default();
            let (mut pos, mut target) = ([0.0f64, 0.0, 0.0], None::<[f64; 3]>);
            let mut seq = 0u8;
            let t0 = Instant::now();
            let mut silent_from: Option<Instant> = None;
            let (mut last, mut next_hb, mut next_pos, mut reports) =
                (Instant::now(), 0.0, 0.0, 0usize);
            let mut buf = [0u8; 2048];
            while !flag.load(Ordering::Relaxed) {
                if let Ok((n, _)) = sock.recv_from(&mut buf) {
                    let mut r = mavlink::MavlinkReader::new(&buf[..n]);
                    while let Ok((_, msg)) =
                        r.read_message::<MavMessage>(mavlink::MavlinkVersion::V2)
                    {
                        match msg {
                            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                                seen.setpoints += 1;
                                let t = (sp.x, sp.y, sp.z);
                                if seen.targets.last() != Some(&t) {
                                    seen.targets.push(t);
                                    if script
                                        .silent
                                        .is_some_and(|(k, _)| k + 1 == seen.targets.len())
                                    {
                                        silent_from = Some(Instant::now());
                                    }
                                }
                                let refused = script.refuse_target == Some(seen.targets.len() - 1);
                                if !refused {
                                    target = Some([sp.x as f64, sp.y as f64, sp.z as f64]);
                                }
                            }
                            MavMessage::COMMAND_LONG(c)
                                if c.command == MavCmd::MAV_CMD_REQUEST_MESSAGE
                                    && c.param1 == 49.0 =>
                            {
                                seen.origin_requests += 1;
                                if let Some((lat, lon)) = script.global_origin {
                                    let o = GPS_GLOBAL_ORIGIN_DATA {
                                        latitude: (lat * 1e7).round() as i32,
                                        longitude: (lon * 1e7).round() as i32,
                                        altitude: 0,
                                    };
                                    let msg = MavMessage::GPS_GLOBAL_ORIGIN(o);
                                    send(&sock, companion, &mut seq, &msg);
                                }
                            }
                            MavMessage::HEARTBEAT(hb)
                                if hb.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER =>
                            {
                                seen.companion_heartbeats += 1
                            }
                            _ => seen.other += 1,
                        }
                    }
                }
                let dt = last.elapsed().as_secs_f64();
                last = Instant::now();
                if let Some(t) = target {
                    let d: Vec<f64> = (0..3).map(|k| t[k] - pos[k]).collect();
                    let dist = d.iter().map(|x| x * x).sum::<f64>().sqrt();
                    let step = script.speed * dt;
                    for k in 0..3 {
                        pos[k] = if dist <= step {
                            t[k]
                        } else {
                            pos[k] + d[k] / dist * step
                        };
                    }
                }
                let quiet = silent_from.is_some_and(|t| {
                    script
                        .silent
                        .is_some_and(|(_, s)| t.elapsed().as_secs_f64() < s)
                });
                if quiet {
                    continue;
                }
                let now = t0.elapsed().as_secs_f64();
                if now >= next_hb {
                    next_hb = now + 0.1;
                    let hb = HEARTBEAT_DATA {
                        custom_mode: 4, // ArduCopter GUIDED
                        mavtype: MavType::MAV_TYPE_QUADROTOR,
                        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                        base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                            | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        system_status: MavState::MAV_STATE_ACTIVE,
                        mavlink_version: 3,
                    };
                    send(&sock, companion, &mut seq, &MavMessage::HEARTBEAT(hb));
                }
                if now < next_pos {
                    continue;
                }
                next_pos = now + 0.01;
                let p = LOCAL_POSITION_NED_DATA {
                    time_boot_ms: (now * 1e3) as u32,
                    x: pos[0] as f32,
                    y: pos[1] as f32,
                    z: pos[2] as f32,
                    ..Default::default()
                };
                send(
                    &sock,
                    companion,
                    &mut seq,
                    &MavMessage::LOCAL_POSITION_NED(p),
                );
                reports += 1;
                if let Some((k, n)) = script.garbage {
                    if reports % k == 0 {
                        let junk: Vec<u8> = (0..n).map(|i| (i % 200) as u8 + 1).collect();
                        let _ = sock.send_to(&junk, companion);
                        seen.garbage_sent += n;
                    }
                }
            }
            seen
        });
        Self { stop, handle }
    }

    /// Stops it; what it saw.
    pub fn stop(self) -> Seen {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap()
    }
}

/// A free loopback UDP port (bound and released: good enough on a test machine).
pub fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}
