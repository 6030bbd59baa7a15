//! The MAVLink link to the autopilot: a thin adapter between the bytes of a
//! [`Transport`] (UDP, TCP, serial) and the [`Pilot`](super::pilot::Pilot)'s inputs,
//! with the `mavlink` crate's `common` dialect for the messages. It reads HEARTBEAT
//! (arming and mode) and LOCAL_POSITION_NED from the autopilot and sends its own
//! HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER) and SET_POSITION_TARGET_LOCAL_NED (position
//! only, MAV_FRAME_LOCAL_NED); for a workspace placed by latitude and longitude it asks
//! for and reads GPS_GLOBAL_ORIGIN.
//!
//! **MAVLink 1 and 2.** Both framings are read. Before it hears the autopilot it speaks
//! MAVLink 2 (a PX4 link with `MAV_PROTO_VER = 0` speaks 1 until it hears 2). An
//! autopilot heard in MAVLink 1 is answered in MAVLink 1 and asked for its
//! PROTOCOL_VERSION (MAV_CMD_REQUEST_MESSAGE 300, the version handshake); as soon as
//! it sends anything in MAVLink 2 (that answer, or its own switch) the link speaks 2.
//! Which framing was used is in RUN.json (`flight.mavlink.speaks`).
//!
//! **Behind a router.** Only the autopilot of this companion's own system id
//! (`[mavlink] system_id`, usually 1) is heard and obeyed: HEARTBEATs of GCSs (and
//! anything else that says MAV_AUTOPILOT_INVALID), other systems' heartbeats and
//! positions, and other components of the same system are ignored.
//!
//! Bytes are split into packets here (not by the crate's reader, which skips bad bytes
//! silently) so that bytes that are not part of a packet with a good checksum are
//! counted: [`LinkCounters::garbage_bytes`]. On a stream a packet may arrive in pieces;
//! its head waits for the rest.

use super::pilot::{Ned, VehicleMode};
use super::transport::{Endpoint, Transport};
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavState, MavType,
    PositionTargetTypemask, COMMAND_LONG_DATA, HEARTBEAT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};

use mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message};
use std::net::SocketAddr;

/// MAVLink 2's start byte.
const STX_V2: u8 = 0xFD;
/// MAVLink 1's start byte.
const STX_V1: u8 = 0xFE;
/// Bytes of a MAVLink 2 packet besides its payload: start, 9 header, 2 checksum.
const V2_OVERHEAD: usize = 12;
/// Bytes of a MAVLink 1 packet besides its payload: start, 5 header, 2 checksum.
const V1_OVERHEAD: usize = 8;
/// Signature bytes after a signed packet.
const V2_SIGNATURE: usize = 13;
/// Bytes a stream may hold waiting for the rest of a packet (two largest packets).
const STREAM_BUFFER: usize = 2 * mavlink::consts::MAX_FRAME_SIZE;
/// PX4's custom main mode OFFBOARD (`px4_custom_mode.h`), in bits 16..24 of custom_mode.
const PX4_MAIN_MODE_OFFBOARD: u32 = 6;
/// ArduCopter's GUIDED mode number.
const COPTER_GUIDED: u32 = 4;
/// ArduPlane's, ArduRover's (and so boats') GUIDED mode number.
const PLANE_ROVER_GUIDED: u32 = 15;
/// GPS_GLOBAL_ORIGIN's message id.
const GPS_GLOBAL_ORIGIN_ID: u32 = 49;
/// PROTOCOL_VERSION's message id (asked for with MAV_CMD_REQUEST_MESSAGE, the
/// handshake's request since MAV_CMD_REQUEST_PROTOCOL_VERSION was deprecated).
pub const PROTOCOL_VERSION_ID: u32 = 300;
/// How many times an autopilot heard in MAVLink 1 is asked for its PROTOCOL_VERSION
/// (once a companion heartbeat) before the link settles on MAVLink 1.
pub const VERSION_REQUESTS: u32 = 5;
/// MAV_COMP_ID_ONBOARD_COMPUTER.
pub const COMP_ID_ONBOARD_COMPUTER: u8 = 191;

/// A MAVLink framing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub enum Framing {
    /// MAVLink 1 (start byte 0xFE, 8-bit message ids).
    #[serde(rename = "mavlink1")]
    V1,
    /// MAVLink 2 (start byte 0xFD).
    #[default]
    #[serde(rename = "mavlink2")]
    V2,
}

/// What came over the link and what was refused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct LinkCounters {
    /// Datagrams (UDP) or reads (a stream) received.
    pub datagrams: u64,
    /// Packets with a good checksum, either framing.
    pub packets: u64,
    /// Of them, MAVLink 1.
    pub v1_packets: u64,
    /// Bytes outside any such packet (line noise, truncated or corrupted packets):
    /// ignored.
    pub garbage_bytes: u64,
    /// Datagrams or reads that held any garbage.
    pub garbage_datagrams: u64,
    /// Good packets of messages this dialect does not know (skipped).
    pub unknown_messages: u64,
    /// Autopilot HEARTBEATs taken.
    pub heartbeats: u64,
    /// Packets of other systems or components ignored (a router's other traffic).
    pub others_ignored: u64,
    /// LOCAL_POSITION_NED taken.
    pub positions: u64,
    /// Packets sent.
    pub sent: u64,
    /// Sends that failed (counted; the flight goes on).
    pub send_errors: u64,
    /// PROTOCOL_VERSION requests sent (the version handshake).
    pub version_requests: u64,
    /// Times the stream (TCP, serial) dropped.
    pub drops: u64,
    /// Times it was reopened.
    pub reopens: u64,
    /// The framing the companion spoke last.
    pub speaks: Framing,
    /// The framing of the autopilot's last HEARTBEAT (`None`: never heard).
    pub autopilot_speaks: Option<Framing>,
    /// The link moved from MAVLink 1 to 2 during the flight (the handshake).
    pub switched_to_v2: bool,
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

/// One packet: its framing and message, or the id of a message this dialect does not
/// know.
pub type Packet = Result<(Framing, MavHeader, MavMessage), u32>;

/// The packets in some bytes.
#[derive(Debug)]
pub struct Split {
    /// The packets, in order.
    pub packets: Vec<Packet>,
    /// Bytes that were not part of a good packet.
    pub garbage: usize,
    /// Bytes used up (all of them, but for a stream the head of a packet whose rest has
    /// not arrived).
    pub consumed: usize,
}

/// The MAVLink 1 and 2 packets in `bytes` and the garbage around them. `stream`: the
/// bytes are a stream's, and a packet cut off at the end waits for its rest (it is
/// not consumed); else (a datagram) it is garbage.
pub fn split_packets(bytes: &[u8], stream: bool) -> Split {
    let mut out = Split {
        packets: Vec::new(),
        garbage: 0,
        consumed: bytes.len(),
    };
    let mut at = 0;
    while at < bytes.len() {
        let (stx, need) = (bytes[at], if bytes[at] == STX_V2 { 3 } else { 2 });
        if stx != STX_V2 && stx != STX_V1 {
            out.garbage += 1;
            at += 1;
            continue;
        }
        if at + need > bytes.len() {
            if stream {
                out.consumed = at;
                return out;
            }
            out.garbage += bytes.len() - at;
            break;
        }
        let len = bytes[at + 1] as usize;
        let total = if stx == STX_V2 {
            let flags = bytes[at + 2];
            if flags & !mavlink::consts::v2::IFLAG_SIGNED != 0 {
                out.garbage += 1;
                at += 1;
                continue;
            }
            let signed = flags & mavlink::consts::v2::IFLAG_SIGNED != 0;
            V2_OVERHEAD + len + if signed { V2_SIGNATURE } else { 0 }
        } else {
            V1_OVERHEAD + len
        };
        let Some(packet) = bytes.get(at..at + total) else {
            if stream {
                out.consumed = at;
                return out;
            }
            out.garbage += 1;
            at += 1;
            continue;
        };
        match parse_packet(stx, packet) {
            Some(p) => {
                out.packets.push(p);
                at += total;
            }
            None => {
                out.garbage += 1;
                at += 1;
            }
        }
    }
    out
}

/// One whole packet of framing `stx`; `None` when its checksum (or payload) is bad.
fn parse_packet(stx: u8, packet: &[u8]) -> Option<Packet> {
    let (framing, header, msg) = if stx == STX_V2 {
        let mut raw = [0u8; mavlink::consts::MAX_FRAME_SIZE];
        raw[..packet.len()].copy_from_slice(packet);
        let raw = MAVLinkV2MessageRaw::from_bytes_unparsed(raw);
        let id = raw.message_id();
        if MavMessage::default_message_from_id(id).is_none() {
            // Its checksum cannot be checked without the dialect: skipped as a whole,
            // counted as unknown, not garbage.
            return Some(Err(id));
        }
        if !raw.has_valid_crc::<MavMessage>() {
            return None;
        }
        let header = MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        let msg = MavMessage::parse(MavlinkVersion::V2, id, raw.payload());
        (Framing::V2, header, msg)
    } else {
        let mut raw = [0u8; mavlink::consts::v1::FRAME_SIZE];
        raw[..packet.len()].copy_from_slice(packet);
        let raw = MAVLinkV1MessageRaw::from_bytes_unparsed(raw);
        let id = u32::from(raw.message_id());
        if MavMessage::default_message_from_id(id).is_none() {
            return Some(Err(id));
        }
        if !raw.has_valid_crc::<MavMessage>() {
            return None;
        }
        let header = MavHeader {
            system_id: u32::from(raw.system_id()),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        let msg = MavMessage::parse(MavlinkVersion::V1, id, raw.payload());
        (Framing::V1, header, msg)
    };
    msg.ok().map(|m| Ok((framing, header, m)))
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
    transport: Transport,
    stream: bool,
    /// A stream's bytes not yet split (the head of a packet).
    pending: Vec<u8>,
    /// The transport's epoch `pending` belongs to.
    epoch: u64,
    own: (u8, u8),
    sequence: u8,
    /// The autopilot's (system, component), from its first HEARTBEAT.
    vehicle: Option<(u8, u8)>,
    /// The autopilot has sent something in MAVLink 2.
    autopilot_v2: bool,
    counters: LinkCounters,
}

impl MavLink {
    /// Opens the link as system `system_id` (the autopilot's: only it is obeyed),
    /// component `component_id`.
    pub fn open(endpoint: &Endpoint, system_id: u8, component_id: u8) -> std::io::Result<Self> {
        Ok(Self {
            transport: Transport::open(endpoint)?,
            stream: endpoint.is_stream(),
            pending: Vec::new(),
            epoch: 0,
            own: (system_id, component_id),
            sequence: 0,
            vehicle: None,
            autopilot_v2: false,
            counters: LinkCounters::default(),
        })
    }

    /// The local address (UDP, TCP).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.transport.local_addr()
    }

    /// Its counters.
    pub fn counters(&self) -> LinkCounters {
        let mut c = self.counters;
        c.drops = self.transport.drops;
        c.reopens = self.transport.reopens;
        c.speaks = self.framing();
        c
    }

    /// The autopilot's (system, component), once it has sent a HEARTBEAT.
    pub fn vehicle(&self) -> Option<(u8, u8)> {
        self.vehicle
    }

    /// The framing the companion speaks now: MAVLink 2 before the autopilot is heard and
    /// once it has spoken 2; else that of its heartbeats.
    pub fn framing(&self) -> Framing {
        if self.autopilot_v2 {
            Framing::V2
        } else {
            self.counters.autopilot_speaks.unwrap_or(Framing::V2)
        }
    }

    /// Reads everything waiting; returns what the pilot needs.
    pub fn poll(&mut self) -> Vec<LinkEvent> {
        let mut events = Vec::new();
        for chunk in self.transport.poll() {
            self.counters.datagrams += 1;
            if self.transport.epoch != self.epoch {
                // A new stream: the old one's cut-off packet head is not part of it.
                self.epoch = self.transport.epoch;
                self.pending.clear();
            }
            let split = if self.stream {
                self.pending.extend_from_slice(&chunk.bytes);
                let s = split_packets(&self.pending, true);
                self.pending.drain(..s.consumed);
                if self.pending.len() > STREAM_BUFFER {
                    // Cannot happen with a correct splitter (a packet is shorter).
                    self.counters.garbage_bytes += self.pending.len() as u64;
                    self.pending.clear();
                }
                s
            } else {
                split_packets(&chunk.bytes, false)
            };
            if split.garbage > 0 {
                self.counters.garbage_bytes += split.garbage as u64;
                self.counters.garbage_datagrams += 1;
            }
            for p in split.packets {
                let Ok((framing, header, msg)) = p else {
                    self.counters.unknown_messages += 1;
                    continue;
                };
                self.counters.packets += 1;
                if framing == Framing::V1 {
                    self.counters.v1_packets += 1;
                }
                if let Some(e) = self.take(framing, header, &msg) {
                    // udpin: reply to where the vehicle's heartbeats come from.
                    if let (LinkEvent::Heartbeat(_), Some(from)) = (e, chunk.from) {
                        self.transport.reply_to(from);
                    }
                    events.push(e);
                }
            }
        }
        events
    }

    fn take(&mut self, framing: Framing, header: MavHeader, msg: &MavMessage) -> Option<LinkEvent> {
        let from = (header.system_id as u8, header.component_id);
        if header.system_id != u32::from(self.own.0) {
            self.counters.others_ignored += 1;
            return None;
        }
        let is_vehicle = self.vehicle == Some(from);
        if let MavMessage::HEARTBEAT(hb) = msg {
            // GCSs, companions and other non-autopilots say MAV_AUTOPILOT_INVALID.
            if hb.autopilot == MavAutopilot::MAV_AUTOPILOT_INVALID
                || (self.vehicle.is_some() && !is_vehicle)
            {
                self.counters.others_ignored += 1;
                return None;
            }
            self.vehicle = Some(from);
            self.counters.heartbeats += 1;
            self.counters.autopilot_speaks = Some(framing);
        } else if !is_vehicle {
            self.counters.others_ignored += 1;
            return None;
        }
        if framing == Framing::V2 && !self.autopilot_v2 {
            self.counters.switched_to_v2 = self.counters.autopilot_speaks == Some(Framing::V1)
                || self.counters.version_requests > 0;
            self.autopilot_v2 = true;
        }
        match msg {
            MavMessage::HEARTBEAT(hb) => Some(LinkEvent::Heartbeat(vehicle_mode(hb))),
            MavMessage::LOCAL_POSITION_NED(p) => {
                self.counters.positions += 1;
                Some(LinkEvent::Position(Ned {
                    n: f64::from(p.x),
                    e: f64::from(p.y),
                    d: f64::from(p.z),
                }))
            }
            MavMessage::GPS_GLOBAL_ORIGIN(o) => Some(LinkEvent::GlobalOrigin(
                f64::from(o.latitude) * 1e-7,
                f64::from(o.longitude) * 1e-7,
            )),
            _ => None,
        }
    }

    /// Asks the autopilot for its GPS_GLOBAL_ORIGIN (MAV_CMD_REQUEST_MESSAGE); false
    /// before its first HEARTBEAT.
    pub fn request_global_origin(&mut self) -> bool {
        self.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, GPS_GLOBAL_ORIGIN_ID as f32)
    }

    /// A COMMAND_LONG to the autopilot; false before its first HEARTBEAT.
    fn command(&mut self, command: MavCmd, param1: f32) -> bool {
        let Some((system, component)) = self.vehicle else {
            return false;
        };
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1,
            command,
            target_system: system,
            target_component: component,
            ..Default::default()
        }))
    }

    /// Sends `msg` in the framing spoken now; false when it could not be sent (no peer
    /// yet, the stream down, an error).
    fn send(&mut self, msg: &MavMessage) -> bool {
        if !self.transport.can_send() {
            return false;
        }
        let header = MavHeader {
            system_id: u32::from(self.own.0),
            component_id: self.own.1,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut bytes = Vec::with_capacity(64);
        let written = match self.framing() {
            Framing::V2 => mavlink::write_v2_msg(&mut bytes, header, msg).is_ok(),
            Framing::V1 => mavlink::write_v1_msg(&mut bytes, header, msg).is_ok(),
        };
        let ok = written && self.transport.send(&bytes);
        if ok {
            self.counters.sent += 1;
        } else {
            self.counters.send_errors += 1;
        }
        ok
    }

    /// Sends the companion's HEARTBEAT (and, to an autopilot heard only in MAVLink 1,
    /// the version handshake's request); false when it could not (no peer yet).
    pub fn send_heartbeat(&mut self) -> bool {
        let sent = self.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }));
        if sent
            && self.framing() == Framing::V1
            && self.counters.version_requests < u64::from(VERSION_REQUESTS)
            && self.command(MavCmd::MAV_CMD_REQUEST_MESSAGE, PROTOCOL_VERSION_ID as f32)
        {
            self.counters.version_requests += 1;
        }
        sent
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
    use mavlink::dialects::common::LOCAL_POSITION_NED_DATA;
    use std::net::UdpSocket;

    fn split(bytes: &[u8]) -> (Vec<Packet>, usize) {
        let s = split_packets(bytes, false);
        assert_eq!(s.consumed, bytes.len());
        (s.packets, s.garbage)
    }

    fn framed(framing: Framing, sys: u32, msg: &MavMessage) -> Vec<u8> {
        let mut v = Vec::new();
        let h = MavHeader {
            system_id: sys,
            component_id: 1,
            sequence: 7,
        };
        match framing {
            Framing::V1 => mavlink::write_v1_msg(&mut v, h, msg).unwrap(),
            Framing::V2 => mavlink::write_v2_msg(&mut v, h, msg).unwrap(),
        };
        v
    }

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
        let (packets, garbage) = split(&bytes);
        assert_eq!(packets.len(), 2);
        assert_eq!(garbage, 6);
        // A corrupted packet is garbage, every byte of it.
        let mut bad = p.clone();
        let last = bad.len() - 1;
        bad[last] ^= 0xFF;
        let (packets, garbage) = split(&bad);
        assert!(packets.is_empty());
        assert_eq!(garbage, bad.len());
        // Truncated too.
        let (packets, garbage) = split(&p[..p.len() - 1]);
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
            &Endpoint::UdpIn("127.0.0.1:0".parse().unwrap()),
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
        let (packets, garbage) = split(&buf[..n]);
        assert_eq!(garbage, 0);
        match &packets[..] {
            [Ok((Framing::V2, h, MavMessage::HEARTBEAT(hb)))] => {
                assert_eq!(hb.mavtype, MavType::MAV_TYPE_ONBOARD_CONTROLLER);
                assert_eq!(h.component_id, COMP_ID_ONBOARD_COMPUTER);
            }
            other => panic!("{other:?}"),
        }
    }

    fn px4_heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(heartbeat(
            MavAutopilot::MAV_AUTOPILOT_PX4,
            MavType::MAV_TYPE_QUADROTOR,
            true,
            6 << 16,
        ))
    }

    #[test]
    fn mavlink_1_packets_are_read_and_a_stream_waits_for_the_rest_of_a_packet() {
        let hb = px4_heartbeat();
        let pos = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            x: 1.5,
            ..Default::default()
        });
        let mut bytes = framed(Framing::V1, 1, &hb);
        bytes.extend([0x00, 0x11]);
        bytes.extend(framed(Framing::V2, 1, &pos));
        bytes.extend(framed(Framing::V1, 1, &pos));
        let (packets, garbage) = split(&bytes);
        assert_eq!(garbage, 2);
        let kinds: Vec<(Framing, u32)> = packets
            .iter()
            .map(|p| {
                let (f, _, m) = p.as_ref().unwrap();
                (*f, m.message_id())
            })
            .collect();
        assert_eq!(
            kinds,
            vec![(Framing::V1, 0), (Framing::V2, 32), (Framing::V1, 32)]
        );
        // A corrupted MAVLink 1 packet is garbage.
        let mut bad = framed(Framing::V1, 1, &hb);
        bad[7] ^= 0x40;
        let (packets, garbage) = split(&bad);
        assert!(packets.is_empty());
        assert_eq!(garbage, bad.len());
        // Byte by byte as a stream: the same packets, nothing lost or counted twice.
        let (mut pending, mut got, mut junk) = (Vec::new(), Vec::new(), 0);
        for b in &bytes {
            pending.push(*b);
            let s = split_packets(&pending, true);
            pending.drain(..s.consumed);
            got.extend(s.packets);
            junk += s.garbage;
        }
        assert!(pending.is_empty());
        assert_eq!((got.len(), junk), (3, 2));
    }

    /// A link on loopback UDP and the "autopilot" socket that talks to it.
    fn udp_pair() -> (MavLink, UdpSocket, SocketAddr) {
        let link = MavLink::open(
            &Endpoint::UdpIn("127.0.0.1:0".parse().unwrap()),
            1,
            COMP_ID_ONBOARD_COMPUTER,
        )
        .unwrap();
        let to = link.local_addr().unwrap();
        let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
        peer.set_read_timeout(Some(std::time::Duration::from_secs(1)))
            .unwrap();
        (link, peer, to)
    }

    fn received(peer: &UdpSocket) -> Vec<(Framing, MavMessage)> {
        let mut buf = [0u8; 300];
        let mut out = vec![];
        peer.set_nonblocking(true).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        while let Ok(n) = peer.recv(&mut buf) {
            let (packets, garbage) = split(&buf[..n]);
            assert_eq!(garbage, 0);
            out.extend(packets.into_iter().map(|p| {
                let (f, _, m) = p.unwrap();
                (f, m)
            }));
        }
        out
    }

    #[test]
    // PROTOCOL_VERSION is marked deprecated in the common dialect, but PX4 and
    // ArduPilot still answer the request with it (the answer the handshake reads).
    #[allow(deprecated)]
    fn a_mavlink_1_autopilot_is_answered_in_1_and_moved_to_2_by_the_handshake() {
        use mavlink::dialects::common::PROTOCOL_VERSION_DATA;
        let (mut link, peer, to) = udp_pair();
        assert_eq!(link.framing(), Framing::V2);
        peer.send_to(&framed(Framing::V1, 1, &px4_heartbeat()), to)
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert_eq!(link.poll().len(), 1);
        assert_eq!(link.framing(), Framing::V1);
        assert!(link.send_heartbeat());
        let got = received(&peer);
        assert_eq!(got.len(), 2, "{got:?}");
        assert!(matches!(got[0], (Framing::V1, MavMessage::HEARTBEAT(_))));
        match &got[1] {
            (Framing::V1, MavMessage::COMMAND_LONG(c)) => {
                assert_eq!(c.command, MavCmd::MAV_CMD_REQUEST_MESSAGE);
                assert_eq!(c.param1, 300.0);
            }
            other => panic!("{other:?}"),
        }
        // An autopilot that never answers is asked VERSION_REQUESTS times only.
        for _ in 0..2 * VERSION_REQUESTS {
            link.send_heartbeat();
        }
        assert_eq!(
            link.counters().version_requests,
            u64::from(VERSION_REQUESTS)
        );
        // Its answer, in MAVLink 2: the link speaks 2 from now on.
        let answer = MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
            version: 200,
            min_version: 100,
            max_version: 200,
            ..Default::default()
        });
        received(&peer);
        peer.send_to(&framed(Framing::V2, 1, &answer), to).unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        link.poll();
        peer.send_to(&framed(Framing::V1, 1, &px4_heartbeat()), to)
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        link.poll();
        assert_eq!(link.framing(), Framing::V2);
        let c = link.counters();
        assert!(c.switched_to_v2);
        assert_eq!(
            (c.speaks, c.autopilot_speaks),
            (Framing::V2, Some(Framing::V1))
        );
        assert!(link.send_heartbeat());
        assert!(matches!(
            received(&peer)[..],
            [(Framing::V2, MavMessage::HEARTBEAT(_))]
        ));
    }

    #[test]
    fn behind_a_router_only_the_own_systems_autopilot_is_obeyed() {
        let (mut link, peer, to) = udp_pair();
        let send = |sys: u32, comp: u8, msg: &MavMessage| {
            let mut v = Vec::new();
            let h = MavHeader {
                system_id: sys,
                component_id: comp,
                sequence: 0,
            };
            mavlink::write_v2_msg(&mut v, h, msg).unwrap();
            peer.send_to(&v, to).unwrap();
        };
        let at = |x: f32| {
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                x,
                ..Default::default()
            })
        };
        // Two other vehicles heard first, their positions, and a GCS.
        send(2, 1, &px4_heartbeat());
        send(3, 1, &px4_heartbeat());
        send(2, 1, &at(200.0));
        send(3, 1, &at(300.0));
        let gcs = heartbeat(
            MavAutopilot::MAV_AUTOPILOT_INVALID,
            MavType::MAV_TYPE_GCS,
            false,
            0,
        );
        send(255, 190, &MavMessage::HEARTBEAT(gcs));
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert_eq!(link.poll(), vec![]);
        assert_eq!(link.vehicle(), None);
        send(1, 1, &px4_heartbeat());
        send(2, 1, &at(200.0));
        send(1, 1, &at(1.0));
        // Another component of the own system that says it is an autopilot.
        send(1, 2, &px4_heartbeat());
        send(1, 2, &at(9.0));
        send(3, 1, &at(300.0));
        std::thread::sleep(std::time::Duration::from_millis(20));
        let events = link.poll();
        assert_eq!(events.len(), 2, "{events:?}");
        assert!(matches!(events[1], LinkEvent::Position(Ned { n, .. }) if n == 1.0));
        assert_eq!(link.vehicle(), Some((1, 1)));
        assert_eq!(link.counters().others_ignored, 9);
    }

    #[test]
    fn random_bytes_never_panic_and_are_all_accounted_for() {
        use rand_core::{RngCore, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(27);
        let good = framed(Framing::V1, 1, &px4_heartbeat());
        for k in 0..2000 {
            let mut bytes = vec![0u8; (rng.next_u32() % 600) as usize];
            rng.fill_bytes(&mut bytes);
            // Plenty of start bytes and lengths, and sometimes a good packet inside.
            for b in bytes.iter_mut().step_by(7) {
                *b = if k % 2 == 0 { STX_V2 } else { STX_V1 };
            }
            if k % 3 == 0 {
                let at = bytes.len() / 2;
                bytes.splice(at..at, good.iter().copied());
            }
            let d = split_packets(&bytes, false);
            assert_eq!(d.consumed, bytes.len());
            assert!(d.garbage <= bytes.len());
            let s = split_packets(&bytes, true);
            assert!(s.consumed <= bytes.len());
            if k % 3 == 0 {
                assert!(!d.packets.is_empty(), "the good packet was lost");
            }
        }
    }
}
