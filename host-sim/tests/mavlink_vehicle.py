#!/usr/bin/env python3
"""A simulated autopilot for `qipp fly`'s tests, written on pymavlink (common dialect).

It plays the flight controller a companion talks to: HEARTBEATs as a PX4 (offboard) or
ArduCopter (GUIDED) vehicle, armed; it takes SET_POSITION_TARGET_LOCAL_NED and moves
toward the last one at a set speed; it reports LOCAL_POSITION_NED at 100 Hz.

Links (--link): udpout:HOST:PORT (sends to the companion's udpin port and reads its
replies; --companion HOST:PORT says the same), tcpin:HOST:PORT (a TCP server the
companion connects to, as ArduPilot SITL's port 5760), tcpout:HOST:PORT (connects to
the companion's tcpin), serial:PATH (a serial port or pty, raw).

Framing (--framing): 2 speaks MAVLink 2; 1 speaks only MAVLink 1 (old firmware, a
telemetry radio: MAVLink 2 bytes are noise to it); auto is PX4 with MAV_PROTO_VER = 0:
MAVLink 1 until it hears MAVLink 2, and it answers a request for PROTOCOL_VERSION
(MAV_CMD_REQUEST_MESSAGE 300) in MAVLink 2 (a COMMAND_ACK: pymavlink's dialects no
longer carry PROTOCOL_VERSION).

Faults, for the tests: --silent K:S stops heartbeats and positions for S seconds from the
K-th distinct setpoint on (0 = the start); --garbage K:N sends N bytes that are no
MAVLink after every K-th position report; --drop K:S drops the link at the K-th distinct
setpoint (TCP: a reset and no listener) for S seconds, then listens again (a serial
link drops when its pty pair goes: the test stops and restarts socat); --others puts two other vehicles (systems 2 and 3: heartbeats, far-away
positions) and a GCS (system 255) on the same link, as a router would.

Each distinct setpoint is printed as `target N E D`, each companion heartbeat as
`companion_heartbeat TYPE FRAMING`, garbage as `garbage N`, the switch to MAVLink 2 as
`switched 2`, a drop as `dropped` and the link back as `reopened`, so the test reads
what it saw. It runs until killed, or --duration seconds.

Usage: mavlink_vehicle.py (--companion HOST:PORT | --link LINK) [--framing 2|1|auto]
       [--autopilot px4|ardupilot] [--speed 200] [--silent K:S] [--garbage K:N]
       [--drop K:S] [--others] [--duration 120]
"""

import argparse
import errno
import math
import os
import socket
import struct
import sys
import termios
import time
import tty

from pymavlink.dialects.v10 import common as mav1  # noqa: E402
from pymavlink.dialects.v20 import common as mav2  # noqa: E402

PX4_OFFBOARD = 6 << 16  # custom_mode: main mode OFFBOARD in bits 16..24
COPTER_GUIDED = 4
PROTOCOL_VERSION_ID = 300


def pair(text, kind):
    a, b = text.split(":")
    return int(a), kind(b)


def host_port(text):
    host, port = text.rsplit(":", 1)
    return host, int(port)


class Link:
    """Bytes to and from the companion over one transport, reopened after a drop."""

    def __init__(self, spec):
        self.kind, self.where = spec.split(":", 1)
        self.sock = self.conn = self.fd = None
        self.peer = None
        self.open()

    def open(self):
        if self.kind == "udpout":
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.setblocking(False)
            self.peer = host_port(self.where)
        elif self.kind == "tcpin":
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind(host_port(self.where))
            self.sock.listen(1)
            self.sock.setblocking(False)
        elif self.kind == "tcpout":
            self.conn = None
        elif self.kind == "serial":
            self.fd = None
        else:
            raise SystemExit("unknown link " + self.kind)

    def up(self):
        """Accepts or connects or opens when needed; whether bytes can flow."""
        if self.kind == "udpout":
            return True
        if self.kind == "tcpin" and self.conn is None and self.sock is not None:
            try:
                self.conn, _ = self.sock.accept()
                self.conn.setblocking(False)
            except BlockingIOError:
                pass
        elif self.kind == "tcpout" and self.conn is None:
            try:
                c = socket.create_connection(host_port(self.where), timeout=0.2)
                c.setblocking(False)
                self.conn = c
            except OSError:
                pass
        elif self.kind == "serial" and self.fd is None:
            try:
                fd = os.open(self.where, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
                tty.setraw(fd, termios.TCSANOW)
                self.fd = fd
            except OSError:
                pass
        return self.conn is not None or self.fd is not None

    def read(self):
        if not self.up():
            return b""
        try:
            if self.kind == "udpout":
                data, _ = self.sock.recvfrom(65536)
                return data
            if self.fd is not None:
                data = os.read(self.fd, 4096)  # b"": the pty's other end is gone
            else:
                data = self.conn.recv(4096)
            if not data:
                self.lost()
            return data
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                return b""
            self.lost()
            return b""

    def write(self, data):
        if not self.up():
            return
        try:
            if self.kind == "udpout":
                self.sock.sendto(data, self.peer)
            elif self.fd is not None:
                os.write(self.fd, data)
            else:
                self.conn.sendall(data)
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self.lost()

    def lost(self):
        if self.conn is not None:
            self.conn.close()
            self.conn = None
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def drop(self):
        """Unplugs: a TCP reset and no listener (or the serial port closed)."""
        if self.conn is not None:
            self.conn.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        self.lost()
        if self.kind == "tcpin" and self.sock is not None:
            self.sock.close()
            self.sock = None

    def reopen(self):
        if self.kind == "tcpin":
            self.open()


class Out:
    """The file-like object pymavlink's encoders write to."""

    def __init__(self, link):
        self.link = link

    def write(self, data):
        self.link.write(bytes(data))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--companion", help="the companion's HOST:PORT (qipp fly's udpin)")
    p.add_argument("--link", help="udpout:HOST:PORT | tcpin:HOST:PORT | tcpout:HOST:PORT | serial:PATH")
    p.add_argument("--framing", choices=["1", "2", "auto"], default="2")
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    p.add_argument("--speed", type=float, default=200.0, help="m/s toward the setpoint")
    p.add_argument("--silent", type=lambda s: pair(s, float), help="K:S")
    p.add_argument("--garbage", type=lambda s: pair(s, int), help="K:N")
    p.add_argument("--drop", type=lambda s: pair(s, float), help="K:S")
    p.add_argument("--others", action="store_true")
    p.add_argument("--duration", type=float, default=120.0)
    a = p.parse_args()
    spec = a.link or ("udpout:" + a.companion)

    link = Link(spec)
    out = Out(link)
    module = mav1 if a.framing == "1" else mav2
    mav = module.MAVLink(out, srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    others = [module.MAVLink(out, srcSystem=s, srcComponent=1) for s in (2, 3, 255)]
    speaks2 = a.framing == "2"

    def send(m, msg):
        if module is mav2:
            m.send(msg, force_mavlink1=not speaks2)
        else:
            m.send(msg)

    if a.autopilot == "px4":
        autopilot, custom = module.MAV_AUTOPILOT_PX4, PX4_OFFBOARD
    else:
        autopilot, custom = module.MAV_AUTOPILOT_ARDUPILOTMEGA, COPTER_GUIDED
    base = module.MAV_MODE_FLAG_SAFETY_ARMED | module.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

    pos, target, targets = [0.0, 0.0, 0.0], None, []
    t0 = last = time.monotonic()
    next_hb = next_pos = 0.0
    silent_from, dropped_at, reports = None, None, 0
    while time.monotonic() - t0 < a.duration:
        now = time.monotonic()
        if dropped_at is not None:
            if now - dropped_at < a.drop[1]:
                time.sleep(0.002)
                continue
            dropped_at = None
            link.reopen()
            print("reopened", flush=True)
        data = link.read()
        while data:
            msgs = mav.parse_buffer(data) or []
            for msg in msgs:
                kind = msg.get_type()
                if kind == "BAD_DATA":
                    continue
                v2 = msg.get_msgbuf()[0] == 0xFD
                if v2 and a.framing == "1":
                    continue  # MAVLink 2 is noise to a MAVLink 1 autopilot
                if v2 and not speaks2 and a.framing == "auto":
                    speaks2 = True
                    print("switched 2", flush=True)
                if kind == "SET_POSITION_TARGET_LOCAL_NED":
                    if msg.target_system != 1:
                        continue
                    t = (msg.x, msg.y, msg.z)
                    if not targets or targets[-1] != t:
                        targets.append(t)
                        print("target %r %r %r" % t, flush=True)
                        if a.silent and a.silent[0] + 1 == len(targets):
                            silent_from = time.monotonic()
                        if a.drop and a.drop[0] + 1 == len(targets):
                            dropped_at = time.monotonic()
                    target = list(t)
                elif kind == "HEARTBEAT" and msg.type == module.MAV_TYPE_ONBOARD_CONTROLLER:
                    print("companion_heartbeat %d %d" % (msg.type, 2 if v2 else 1), flush=True)
                elif (kind == "COMMAND_LONG" and msg.command == module.MAV_CMD_REQUEST_MESSAGE
                      and int(msg.param1) == PROTOCOL_VERSION_ID and a.framing == "auto"):
                    # pymavlink's dialects no longer carry PROTOCOL_VERSION: the request
                    # is acknowledged in MAVLink 2, which is what the handshake reads.
                    ack = mav2.MAVLink_command_ack_message(msg.command, mav2.MAV_RESULT_ACCEPTED)
                    mav.send(ack, force_mavlink1=False)
            if dropped_at is not None:
                link.drop()
                print("dropped", flush=True)
                break
            data = link.read()
        if dropped_at is not None:
            continue
        now = time.monotonic()
        dt, last = now - last, now
        if target is not None:
            d = [target[k] - pos[k] for k in range(3)]
            dist = math.sqrt(sum(x * x for x in d))
            step = a.speed * dt
            pos = list(target) if dist <= step else [pos[k] + d[k] / dist * step for k in range(3)]
        if silent_from is not None and now - silent_from < a.silent[1]:
            time.sleep(0.002)
            continue
        t = now - t0
        if t >= next_hb:
            next_hb = t + 0.1
            send(mav, module.MAVLink_heartbeat_message(
                module.MAV_TYPE_QUADROTOR, autopilot, base, custom, module.MAV_STATE_ACTIVE, 3))
            if a.others:
                for m in others[:2]:
                    send(m, module.MAVLink_heartbeat_message(
                        module.MAV_TYPE_QUADROTOR, autopilot, base, custom, module.MAV_STATE_ACTIVE, 3))
                send(others[2], module.MAVLink_heartbeat_message(
                    module.MAV_TYPE_GCS, module.MAV_AUTOPILOT_INVALID, 0, 0, module.MAV_STATE_ACTIVE, 3))
        if t >= next_pos:
            next_pos = t + 0.01
            ms = int(t * 1e3)
            send(mav, module.MAVLink_local_position_ned_message(ms, pos[0], pos[1], pos[2], 0.0, 0.0, 0.0))
            if a.others and reports % 10 == 0:
                for k, m in enumerate(others[:2]):
                    far = 500.0 * (k + 1)
                    send(m, module.MAVLink_local_position_ned_message(ms, far, far, -10.0, 0.0, 0.0, 0.0))
            reports += 1
            if a.garbage and reports % a.garbage[0] == 0:
                link.write(bytes((i % 200) + 1 for i in range(a.garbage[1])))
                print("garbage %d" % a.garbage[1], flush=True)
        time.sleep(0.002)
    return 0


if __name__ == "__main__":
    sys.exit(main())
