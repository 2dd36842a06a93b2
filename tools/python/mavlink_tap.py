#!/usr/bin/env python3
"""A MAVLink tap between netinspect's vehicle bridge and a vehicle (the
ArduSub-like simulator in the tests), decoding every frame both ways with
pymavlink: an independent codec checks the bridge's ids, CRCs and rates.

The bridge sends to --listen (udpin); the tap forwards to the vehicle at
--vehicle (udpout) and back. Simulated time is read from the vehicle's
SYSTEM_TIME / ATTITUDE time_boot_ms, so rates are per simulated second
(lockstep) or per wall second (realtime: the same clock).

Injections, each once, when the vehicle's time reaches them:
  --garbage-at-s T  random bytes, a HEARTBEAT with a wrong CRC, an
                    ATTITUDE with NaN angles (from the vehicle's id) and a
                    second autopilot's heartbeat (system 2, disarmed) to the
                    bridge: it must drop and count them, never fail or yield;
  --pilot-at-s T    a MANUAL_CONTROL from the pilot's GCS (system 255,
                    component 190, QGroundControl's) to both sides: the
                    bridge must yield within one control period.

On SIGTERM (or after --idle-s without traffic) it writes --report (JSON).
"""

import argparse
import json
import os
import random
import select
import signal
import socket
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402


class Side:
    """The frames of one direction, decoded with pymavlink."""

    def __init__(self):
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self.counts = {}
        self.sources = set()
        self.bad = 0
        self.v1 = 0
        self.frames = 0
        self.named = set()
        self.texts = []

    def take(self, data):
        if data[:1] == b"\xfe":
            self.v1 += 1
        try:
            msgs = self.parser.parse_buffer(data) or []
        except mav.MAVError:
            self.bad += 1
            return []
        out = []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.bad += 1
                continue
            self.frames += 1
            name = m.get_type()
            self.counts[name] = self.counts.get(name, 0) + 1
            self.sources.add((m.get_srcSystem(), m.get_srcComponent()))
            if name == "NAMED_VALUE_FLOAT":
                self.named.add(m.name)
            elif name == "STATUSTEXT" and len(self.texts) < 50:
                self.texts.append(m.text)
            out.append(m)
        return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--listen", type=int, required=True)
    ap.add_argument("--vehicle", type=int, required=True)
    ap.add_argument("--report", required=True)
    ap.add_argument("--garbage-at-s", type=float)
    ap.add_argument("--pilot-at-s", type=float)
    ap.add_argument("--idle-s", type=float, default=60.0)
    a = ap.parse_args()

    to_bridge = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to_bridge.bind(("127.0.0.1", a.listen))
    to_vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to_vehicle.bind(("127.0.0.1", 0))
    vehicle = ("127.0.0.1", a.vehicle)
    bridge_addr = None
    from_bridge, from_vehicle = Side(), Side()
    sim_ms = 0
    manual_times_ms = []
    heartbeat_times_ms = []
    injected = {}
    rng = random.Random(7)
    # Frames the tap makes itself: as the vehicle (1, 1) and as the pilot.
    as_vehicle = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    as_pilot = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("now", True))
    print("ready", flush=True)
    last = time.monotonic()

    def inject():
        if bridge_addr is None:
            return
        if a.garbage_at_s is not None and "garbage" not in injected and sim_ms >= a.garbage_at_s * 1e3:
            junk = bytes(rng.randrange(256) for _ in range(200))
            to_bridge.sendto(junk, bridge_addr)
            hb = bytearray(
                as_vehicle.heartbeat_encode(12, 3, 0x51 | 0x80, 19, 4).pack(as_vehicle)
            )
            hb[-1] ^= 0xFF
            to_bridge.sendto(bytes(hb), bridge_addr)
            nan = float("nan")
            att = as_vehicle.attitude_encode(sim_ms, nan, nan, nan, 0.0, 0.0, 0.0).pack(as_vehicle)
            to_bridge.sendto(att, bridge_addr)
            # A second autopilot on the link (system 2), disarmed in
            # STABILIZE: not the vehicle the bridge flies.
            other = mav.MAVLink(None, srcSystem=2, srcComponent=1)
            to_bridge.sendto(other.heartbeat_encode(12, 3, 0x51, 0, 3).pack(other), bridge_addr)
            injected["garbage"] = sim_ms
        if a.pilot_at_s is not None and "pilot" not in injected and sim_ms >= a.pilot_at_s * 1e3:
            mc = as_pilot.manual_control_encode(1, 0, 0, 500, 0, 0).pack(as_pilot)
            to_bridge.sendto(mc, bridge_addr)
            to_vehicle.sendto(mc, vehicle)
            injected["pilot"] = sim_ms

    while not stop["now"] and time.monotonic() - last < a.idle_s:
        try:
            ready, _, _ = select.select([to_bridge, to_vehicle], [], [], 0.2)
        except InterruptedError:
            continue
        for s in ready:
            data, addr = s.recvfrom(65536)
            last = time.monotonic()
            if s is to_bridge:
                bridge_addr = addr
                for m in from_bridge.take(data):
                    if m.get_type() == "MANUAL_CONTROL":
                        manual_times_ms.append(sim_ms)
                    elif m.get_type() == "HEARTBEAT":
                        heartbeat_times_ms.append(sim_ms)
                to_vehicle.sendto(data, vehicle)
            else:
                for m in from_vehicle.take(data):
                    t = getattr(m, "time_boot_ms", None)
                    if t is not None and m.get_type() in ("SYSTEM_TIME", "ATTITUDE"):
                        sim_ms = max(sim_ms, t)
                # Injections go before the frame that reached their time.
                inject()
                if bridge_addr is not None:
                    to_bridge.sendto(data, bridge_addr)

    def per_s(times, t0, t1):
        n = [t for t in times if t0 <= t < t1]
        return len(n) / max((t1 - t0) / 1e3, 1e-9)

    end_ms = injected.get("pilot", sim_ms)
    report = {
        "sim_s": sim_ms / 1e3,
        "injected_ms": injected,
        "from_bridge": {
            "frames": from_bridge.frames,
            "bad": from_bridge.bad,
            "v1": from_bridge.v1,
            "counts": from_bridge.counts,
            "sources": sorted(from_bridge.sources),
            "named_values": sorted(from_bridge.named),
            "statustexts": from_bridge.texts,
        },
        "from_vehicle": {
            "frames": from_vehicle.frames,
            "bad": from_vehicle.bad,
            "counts": from_vehicle.counts,
        },
        # Rates between 5 s and the pilot's takeover (or the end).
        "manual_control_hz": per_s(manual_times_ms, 5000, end_ms),
        "heartbeat_hz": per_s(heartbeat_times_ms, 5000, end_ms),
        "manual_control_after_pilot_ms": [t for t in manual_times_ms if "pilot" in injected and t > injected["pilot"]],
    }
    with open(a.report, "w") as f:
        json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
