//! The MAVLink 2 link to the autopilot: a thin adapter between UDP datagrams and the
//! [`Pilot`](super::pilot::Pilot)'s inputs, with the `mavlink` crate's `common` dialect
//! for the messages. It reads HEARTBEAT (arming and mode) and LOCAL_POSITION_NED from
//! the autopilot and sends its own HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER) and
//! SET_POSITION_TARGET_LOCAL_NED (position only, MAV_FRAME_LOCAL_NED); for a workspace
//! placed by latitude and longitude it asks for and reads GPS_GLOBAL_ORIGIN.
//!
//! Each datagram is split into MAVLink 2 packets here (not by the crate's reader, which
//! skips bad bytes silently) so that bytes that are not part of a packet with a good
//! checksum are counted: [`LinkCounters::garbage_bytes`]. MAVLink 1 packets count as
//! garbage too (PX4 and ArduPilot speak 2 on a companion link).
//!
//! Addresses, as the `mavlink` crate and MAVSDK spell them: `udpin:HOST:PORT` listens
//! (the autopilot sends to it, PX4 SITL's default `udpin:0.0.0.0:14540`) and replies to
//! whoever last sent; `udpout:HOST:PORT` sends to that address from an ephemeral port.

use super::pilot::{Ned, VehicleMode};
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavState, MavType,
    PositionTargetTypemask, COMMAND_LONG_DATA, HEARTBEAT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message};
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};

/// MAVLink 2's start byte.
const STX_V2: u8 = 0xFD;
/// Bytes of a MAVLink 2 packet besides its payload: start, 9 header, 2 checksum.
const V2_OVERHEAD: usize = 12;
/// Signature bytes after a signed packet.
const V2_SIGNATURE: usize = 13;
/// PX4's custom main mode OFFBOARD (`px4_custom_mode.h`), in bits 16..24 of custom_mode.
const PX4_MAIN_MODE_OFFBOARD: u32 = 6;
/// ArduCopter's GUIDED mode number.
const COPTER_GUIDED: u32 = 4;
/// ArduPlane's, ArduRover's (and so boats') GUIDED mode number.
const PLANE_ROVER_GUIDED: u32 = 15;
/// GPS_GLOBAL_ORIGIN's message id.
const GPS_GLOBAL_ORIGIN_ID: u32 = 49;
/// MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMP_ID_ONBOARD_COMPUTER: u8 = 191;

/// Where the link is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    /// Listen here; reply to the last sender.
    UdpIn(SocketAddr),
    /// Send there.
    UdpOut(SocketAddr),
}

impl std::str::FromStr for Endpoint {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let resolve = |a: &str| {
            a.to_socket_addrs()
                .ok()
                .and_then(|mut it| it.next())
                .ok_or_else(|| format!("'{a}' is not HOST:PORT"))
        };
        if let Some(a) = s.strip_prefix("udpin:") {
            Ok(Endpoint::UdpIn(resolve(a)?))
        } else if let Some(a) = s.strip_prefix("udpout:") {
            Ok(Endpoint::UdpOut(resolve(a)?))
        } else {
            Err(format!(
                "'{s}': want udpin:HOST:PORT or udpout:HOST:PORT (e.g. udpin:0.0.0.0:14540)"
            ))
        }
    }
}

/// What came over the link and what was refused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct LinkCounters {
    /// Datagrams received.
    pub datagrams: u64,
    /// MAVLink 2 packets with a good checksum.
    pub packets: u64,
    /// Bytes outside any such packet (line noise, MAVLink 1, truncated or corrupted
    /// packets): ignored.
    pub garbage_bytes: u64,
    /// Datagrams that held any garbage.
    pub garbage_datagrams: u64,
    /// Good packets of messages this dialect does not know (skipped).
    pub unknown_messages: u64,
    /// Autopilot HEARTBEATs taken.
    pub heartbeats: u64,
    /// LOCAL_POSITION_NED taken.
    pub positions: u64,
    /// Packets sent.
    pub sent: u64,
    /// Sends that failed (counted; the flight goes on).
    pub send_errors: u64,
}

/// What the link tells the pilot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LinkEvent {
    /// The autopilot's HEARTBEAT.
    Heartbeat(VehicleMode),
    /// Its LOCAL_POSITION_NED.
    Position(Ned),
    /// Its EKF origin (GPS_GLOBAL_ORIGIN): latitude, longitude in degrees.
    GlobalOrigin(f64, f64),
}

/// One packet of a datagram: the message, or the id of a message this dialect does not
/// know.
pub type Packet = Result<(MavHeader, MavMessage), u32>;

/// The MAVLink packets in one datagram and the number of garbage bytes around them.
pub fn split_datagram(bytes: &[u8]) -> (Vec<Packet>, usize) {
    let mut out = Vec::new();
    let mut garbage = 0;
    let mut at = 0;
    while at < bytes.len() {
        if bytes[at] != STX_V2 || at + 3 > bytes.len() {
            garbage += 1;
            at += 1;
            continue;
        }
        let len = bytes[at + 1] as usize;
        let signed = bytes[at + 2] & mavlink::consts::v2::IFLAG_SIGNED != 0;
        let unknown_flags = bytes[at + 2] & !mavlink::consts::v2::IFLAG_SIGNED != 0;
        let total = V2_OVERHEAD + len + if signed { V2_SIGNATURE } else { 0 };
        let Some(packet) = bytes.get(at..at + total).filter(|_| !unknown_flags) else {
            garbage += 1;
            at += 1;
            continue;
        };
        let mut raw = [0u8; mavlink::consts::MAX_FRAME_SIZE];
        raw[..total].copy_from_slice(packet);
        let raw = MAVLinkV2MessageRaw::from_bytes_unparsed(raw);
        let id = raw.message_id();
        if MavMessage::default_message_from_id(id).is_none() {
            // Its checksum cannot be checked without the dialect: skip it as a whole
            // only if it looks like one, i.e. count it as unknown, not garbage.
            out.push(Err(id));
            at += total;
            continue;
        }
        if !raw.has_valid_crc::<MavMessage>() {
            garbage += 1;
            at += 1;
            continue;
        }
        let header = MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        match MavMessage::parse(MavlinkVersion::V2, id, raw.payload()) {
            Ok(msg) => out.push(Ok((header, msg))),
            Err(_) => garbage += total,
        }
        at += total;
    }
    (out, garbage)
}

/// Whether a HEARTBEAT says the vehicle follows a companion's setpoints: PX4's
/// OFFBOARD main mode, ArduPilot's GUIDED (4 on copters, 15 on planes, rovers and
/// boats), else the generic MAV_MODE_FLAG_GUIDED_ENABLED.
pub fn vehicle_mode(hb: &HEARTBEAT_DATA) -> VehicleMode {
    let armed = hb
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
    let custom = hb
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED);
    let guided = match hb.autopilot {
        MavAutopilot::MAV_AUTOPILOT_PX4 => {
            custom && (hb.custom_mode >> 16) & 0xFF == PX4_MAIN_MODE_OFFBOARD
        }
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => {
            let guided_mode = match hb.mavtype {
                MavType::MAV_TYPE_FIXED_WING
                | MavType::MAV_TYPE_GROUND_ROVER
                | MavType::MAV_TYPE_SURFACE_BOAT => PLANE_ROVER_GUIDED,
                _ => COPTER_GUIDED,
            };
            custom && hb.custom_mode == guided_mode
        }
        _ => hb
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED),
    };
    VehicleMode { armed, guided }
}

/// The link.
pub struct MavLink {
    socket: UdpSocket,
    /// `udpin`: the peer is learnt from the vehicle's heartbeats.
    listening: bool,
    peer: Option<SocketAddr>,
    own: (u8, u8),
    sequence: u8,
    /// The autopilot's (system, component), from its first HEARTBEAT.
    vehicle: Option<(u8, u8)>,
    counters: LinkCounters,
}

impl MavLink {
    /// Opens the link as system `system_id`, component `component_id`.
    pub fn open(endpoint: Endpoint, system_id: u8, component_id: u8) -> std::io::Result<Self> {
        let (socket, peer) = match endpoint {
            Endpoint::UdpIn(a) => (UdpSocket::bind(a)?, None),
            Endpoint::UdpOut(a) => {
                let any: SocketAddr = if a.is_ipv4() {
                    "0.0.0.0:0".parse().map_err(std::io::Error::other)?
                } else {
                    "[::]:0".parse().map_err(std::io::Error::other)?
                };
                (UdpSocket::bind(any)?, Some(a))
            }
        };
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            listening: peer.is_none(),
            peer,
            own: (system_id, component_id),
            sequence: 0,
            vehicle: None,
            counters: LinkCounters::default(),
        })
    }

    /// The local address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Its counters.
    pub fn counters(&self) -> LinkCounters {
        self.counters
    }

    /// The autopilot's (system, component), once it has sent a HEARTBEAT.
    pub fn vehicle(&self) -> Option<(u8, u8)> {
        self.vehicle
    }

    /// Reads every waiting datagram; returns what the pilot needs.
    pub fn poll(&mut self) -> Vec<LinkEvent> {
        let mut events = Vec::new();
        let mut buf = [0u8; 65_536];
        while let Ok((n, from)) = self.socket.recv_from(&mut buf) {
            self.counters.datagrams += 1;
            let (packets, garbage) = split_datagram(&buf[..n]);
            if garbage > 0 {
                self.counters.garbage_bytes += garbage as u64;
                self.counters.garbage_datagrams += 1;
            }
            for p in packets {
                let Ok((header, msg)) = p else {
                    self.counters.unknown_messages += 1;
                    continue;
                };
                self.counters.packets += 1;
                if let Some(e) = self.take(header, &msg) {
                    // udpin: reply to where the vehicle's heartbeats come from.
                    if self.listening && matches!(e, LinkEvent::Heartbeat(_)) {
                        self.peer = Some(from);
                    }
                    events.push(e);
                }
            }
        }
        events
    }

    fn take(&mut self, header: MavHeader, msg: &MavMessage) -> Option<LinkEvent> {
        let from = (header.system_id as u8, header.component_id);
        match msg {
            MavMessage::HEARTBEAT(hb) => {
                // GCSs, companions and other non-autopilots say MAV_AUTOPILOT_INVALID.
                if hb.autopilot == MavAutopilot::MAV_AUTOPILOT_INVALID {
                    return None;
                }
                if self.vehicle.is_some_and(|v| v != from) {
                    return None;
                }
                self.vehicle = Some(from);
                self.counters.heartbeats += 1;
                Some(LinkEvent::Heartbeat(vehicle_mode(hb)))
            }
            MavMessage::LOCAL_POSITION_NED(p) if self.vehicle.is_some_and(|v| v.0 == from.0) => {
                self.counters.positions += 1;
                Some(LinkEvent::Position(Ned {
                    n: f64::from(p.x),
                    e: f64::from(p.y),
                    d: f64::from(p.z),
                }))
            }
            MavMessage::GPS_GLOBAL_ORIGIN(o) if self.vehicle.is_some_and(|v| v.0 == from.0) => {
                Some(LinkEvent::GlobalOrigin(
                    f64::from(o.latitude) * 1e-7,
                    f64::from(o.longitude) * 1e-7,
                ))
            }
            _ => None,
        }
    }

    /// Asks the autopilot for its GPS_GLOBAL_ORIGIN (MAV_CMD_REQUEST_MESSAGE); false
    /// before its first HEARTBEAT.
    pub fn request_global_origin(&mut self) -> bool {
        let Some((system, component)) = self.vehicle else {
            return false;
        };
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: GPS_GLOBAL_ORIGIN_ID as f32,
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            target_system: system,
            target_component: component,
            ..Default::default()
        }))
    }

    /// Sends `msg`; false when there is no peer yet or the send failed.
    fn send(&mut self, msg: &MavMessage) -> bool {
        let Some(peer) = self.peer else {
            return false;
        };
        let header = MavHeader {
            system_id: u32::from(self.own.0),
            component_id: self.own.1,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut bytes = Vec::with_capacity(64);
        let ok = mavlink::write_v2_msg(&mut bytes, header, msg).is_ok()
            && self.socket.send_to(&bytes, peer).is_ok();
        if ok {
            self.counters.sent += 1;
        } else {
            self.counters.send_errors += 1;
        }
        ok
    }

    /// Sends the companion's HEARTBEAT; false when it could not (no peer yet).
    pub fn send_heartbeat(&mut self) -> bool {
        self.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }))
    }

    /// Sends a position setpoint (no velocity, acceleration or yaw) to the autopilot;
    /// nothing before its first HEARTBEAT names it.
    pub fn send_setpoint(&mut self, p: Ned, time_boot_ms: u32) {
        let Some((system, component)) = self.vehicle else {
            return;
        };
        let ignore = PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE;
        let _ = self.send(&MavMessage::SET_POSITION_TARGET_LOCAL_NED(
            SET_POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms,
                x: p.n as f32,
                y: p.e as f32,
                z: p.d as f32,
                type_mask: ignore,
                target_system: system,
                target_component: component,
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                ..Default::default()
            },
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packet(msg: &MavMessage) -> Vec<u8> {
        let mut v = Vec::new();
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        mavlink::write_v2_msg(&mut v, header, msg).unwrap();
        v
    }

    fn heartbeat(
        autopilot: MavAutopilot,
        mavtype: MavType,
        armed: bool,
        custom: u32,
    ) -> HEARTBEAT_DATA {
        let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        HEARTBEAT_DATA {
            custom_mode: custom,
            mavtype,
            autopilot,
            base_mode: base,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }
    }

    #[test]
    fn garbage_around_packets_is_counted_and_packets_survive() {
        let hb = MavMessage::HEARTBEAT(heartbeat(
            MavAutopilot::MAV_AUTOPILOT_PX4,
            MavType::MAV_TYPE_QUADROTOR,
            true,
            6 << 16,
        ));
        let p = packet(&hb);
        let mut bytes = vec![1, 2, 3, 0xFD];
        bytes.extend(&p);
        bytes.extend([9, 9]);
        bytes.extend(&p);
        let (packets, garbage) = split_datagram(&bytes);
        assert_eq!(packets.len(), 2);
        assert_eq!(garbage, 6);
        // A corrupted packet is garbage, every byte of it.
        let mut bad = p.clone();
        let last = bad.len() - 1;
        bad[last] ^= 0xFF;
        let (packets, garbage) = split_datagram(&bad);
        assert!(packets.is_empty());
        assert_eq!(garbage, bad.len());
        // Truncated too.
        let (packets, garbage) = split_datagram(&p[..p.len() - 1]);
        assert!(packets.is_empty());
        assert_eq!(garbage, p.len() - 1);
    }

    #[test]
    fn modes_of_px4_and_ardupilot() {
        let px4 = |armed, main: u32| {
            vehicle_mode(&heartbeat(
                MavAutopilot::MAV_AUTOPILOT_PX4,
                MavType::MAV_TYPE_QUADROTOR,
                armed,
                main << 16,
            ))
        };
        assert_eq!(
            px4(true, 6),
            VehicleMode {
                armed: true,
                guided: true
            }
        );
        assert_eq!(
            px4(false, 6),
            VehicleMode {
                armed: false,
                guided: true
            }
        );
        assert_eq!(
            px4(true, 4),
            VehicleMode {
                armed: true,
                guided: false
            }
        );
        let apm = |t, custom| {
            vehicle_mode(&heartbeat(
                MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                t,
                true,
                custom,
            ))
            .guided
        };
        assert!(apm(MavType::MAV_TYPE_QUADROTOR, 4));
        assert!(!apm(MavType::MAV_TYPE_QUADROTOR, 15));
        assert!(apm(MavType::MAV_TYPE_SURFACE_BOAT, 15));
        assert!(!apm(MavType::MAV_TYPE_SURFACE_BOAT, 4));
    }

    #[test]
    fn only_the_autopilot_is_heard_and_answered() {
        let mut link = MavLink::open(
            Endpoint::UdpIn("127.0.0.1:0".parse().unwrap()),
            1,
            COMP_ID_ONBOARD_COMPUTER,
        )
        .unwrap();
        let to = link.local_addr().unwrap();
        let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
        let send = |sys: u32, msg: &MavMessage| {
            let mut v = Vec::new();
            let h = MavHeader {
                system_id: sys,
                component_id: 1,
                sequence: 0,
            };
            mavlink::write_v2_msg(&mut v, h, msg).unwrap();
            peer.send_to(&v, to).unwrap();
        };
        let poll = |link: &mut MavLink| {
            std::thread::sleep(std::time::Duration::from_millis(20));
            link.poll()
        };
        let position = MavMessage::LOCAL_POSITION_NED(Default::default());
        // Nothing to answer yet; a GCS's heartbeat and a position before any autopilot
        // are not the vehicle's.
        assert!(!link.send_heartbeat());
        let gcs = heartbeat(
            MavAutopilot::MAV_AUTOPILOT_INVALID,
            MavType::MAV_TYPE_GCS,
            false,
            0,
        );
        send(255, &MavMessage::HEARTBEAT(gcs));
        send(1, &position);
        assert_eq!(poll(&mut link), vec![]);
        let ap = heartbeat(
            MavAutopilot::MAV_AUTOPILOT_PX4,
            MavType::MAV_TYPE_QUADROTOR,
            true,
            6 << 16,
        );
        send(1, &MavMessage::HEARTBEAT(ap.clone()));
        send(1, &position);
        // Another system's heartbeat and position are ignored.
        send(2, &MavMessage::HEARTBEAT(ap));
        send(2, &position);
        let events = poll(&mut link);
        assert_eq!(events.len(), 2, "{events:?}");
        assert!(matches!(
            events[0],
            LinkEvent::Heartbeat(VehicleMode {
                armed: true,
                guided: true
            })
        ));
        assert!(matches!(events[1], LinkEvent::Position(_)));
        assert_eq!(link.vehicle(), Some((1, 1)));
        // Now it answers, to where the autopilot spoke from.
        assert!(link.send_heartbeat());
        let mut buf = [0u8; 300];
        peer.set_read_timeout(Some(std::time::Duration::from_secs(1)))
            .unwrap();
        let n = peer.recv(&mut buf).unwrap();
        let (packets, garbage) = split_datagram(&buf[..n]);
        assert_eq!(garbage, 0);
        match &packets[..] {
            [Ok((h, MavMessage::HEARTBEAT(hb)))] => {
                assert_eq!(hb.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
                assert_eq!(h.component_id, COMP_ID_ONBOARD_COMPUTER);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn endpoints_parse_and_refuse_with_an_example() {
        assert_eq!(
            "udpin:0.0.0.0:14540".parse::<Endpoint>(),
            Ok(Endpoint::UdpIn("0.0.0.0:14540".parse().unwrap()))
        );
        assert!(matches!(
            "udpout:127.0.0.1:14550".parse::<Endpoint>(),
            Ok(Endpoint::UdpOut(_))
        ));
        assert!("tcp:1.2.3.4:5"
            .parse::<Endpoint>()
            .unwrap_err()
            .contains("udpin:"));
        assert!("udpin:nowhere"
            .parse::<Endpoint>()
            .unwrap_err()
            .contains("HOST:PORT"));
    }
}
