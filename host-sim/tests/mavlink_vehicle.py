#!/usr/bin/env python3
"""A simulated autopilot for `qipp fly`'s tests, written on pymavlink (MAVLink 2, common).

It plays the flight controller a companion talks to: HEARTBEATs as a PX4 (offboard) or
ArduCopter (GUIDED) vehicle, armed; it takes SET_POSITION_TARGET_LOCAL_NED and moves
toward the last one at a set speed; it reports LOCAL_POSITION_NED at 100 Hz. Over UDP on
localhost it sends to the companion's udpin port and reads its replies.

Faults, for the tests: --silent K:S stops heartbeats and positions for S seconds from the
K-th distinct setpoint on (0 = the start); --garbage K:N sends a datagram of N bytes
that are no MAVLink after every K-th position report.

Each distinct setpoint is printed as `target N E D`, each companion heartbeat as
`companion_heartbeat TYPE`, garbage as `garbage N`, so the test reads what it saw. It runs
until killed, or --duration seconds.

Usage: mavlink_vehicle.py --companion 127.0.0.1:14540 [--autopilot px4|ardupilot]
       [--speed 200] [--silent K:S] [--garbage K:N] [--duration 60]
"""

import argparse
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "common")
from pymavlink import mavutil  # noqa: E402

PX4_OFFBOARD = 6 << 16  # custom_mode: main mode OFFBOARD in bits 16..24
COPTER_GUIDED = 4


def pair(text, kind):
    a, b = text.split(":")
    return int(a), kind(b)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--companion", required=True, help="the companion's HOST:PORT (qipp fly's udpin)")
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    p.add_argument("--speed", type=float, default=200.0, help="m/s toward the setpoint")
    p.add_argument("--silent", type=lambda s: pair(s, float), help="K:S")
    p.add_argument("--garbage", type=lambda s: pair(s, int), help="K:N")
    p.add_argument("--duration", type=float, default=120.0)
    a = p.parse_args()

    m = mavutil.mavlink_connection("udpout:" + a.companion, source_system=1, source_component=1)
    mav = mavutil.mavlink
    if a.autopilot == "px4":
        autopilot, custom = mav.MAV_AUTOPILOT_PX4, PX4_OFFBOARD
    else:
        autopilot, custom = mav.MAV_AUTOPILOT_ARDUPILOTMEGA, COPTER_GUIDED
    base = mav.MAV_MODE_FLAG_SAFETY_ARMED | mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED

    pos, target, targets = [0.0, 0.0, 0.0], None, []
    t0 = last = time.monotonic()
    next_hb = next_pos = 0.0
    silent_from, reports = None, 0
    while time.monotonic() - t0 < a.duration:
        while True:
            msg = m.recv_match(blocking=False)
            if msg is None:
                break
            kind = msg.get_type()
            if kind == "SET_POSITION_TARGET_LOCAL_NED":
                t = (msg.x, msg.y, msg.z)
                if not targets or targets[-1] != t:
                    targets.append(t)
                    print("target %r %r %r" % t, flush=True)
                    if a.silent and a.silent[0] + 1 == len(targets):
                        silent_from = time.monotonic()
                target = list(t)
            elif kind == "HEARTBEAT" and msg.type == mav.MAV_TYPE_ONBOARD_CONTROLLER:
                print("companion_heartbeat %d" % msg.type, flush=True)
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
            m.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, autopilot, base, custom, mav.MAV_STATE_ACTIVE)
        if t >= next_pos:
            next_pos = t + 0.01
            m.mav.local_position_ned_send(int(t * 1e3), pos[0], pos[1], pos[2], 0.0, 0.0, 0.0)
            reports += 1
            if a.garbage and reports % a.garbage[0] == 0:
                m.write(bytes((i % 200) + 1 for i in range(a.garbage[1])))
                print("garbage %d" % a.garbage[1], flush=True)
        time.sleep(0.002)
    return 0


if __name__ == "__main__":
    sys.exit(main())
