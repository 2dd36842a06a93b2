#!/usr/bin/env python3
"""An external sonar producer: publishes `SonarFrame`s into a running
netinspect stack through iceoryx2 shared memory, from Python.

It is what a driver for a real sonar looks like from outside the project:
it uses only the `iceoryx2` package from PyPI (`pip install iceoryx2==0.10.*`)
and the ctypes mirror of the ABI in `netinspect_abi.py`. Start the stack with
`netinspect mission <scenario> --sonar external --run NAME`, then

    python3 tools/python/sonar_producer.py --run NAME --mcap runs/X/recording.mcap
    python3 tools/python/sonar_producer.py --run NAME --png-dir frames/ --realtime

Frame sources:
  --mcap FILE     the frames of a netinspect recording (rendered by the
                  project's simulator), in their original order; their stamps
                  are mapped onto this run's clock (first frame -> first ping
                  instant after the producer joined).
  --png-dir DIR   8-bit grey PNG files in name order, polar: rows = range bins
                  (row 0 nearest), columns = beams from port to starboard;
                  geometry from --fov-deg / --range-max-m (needs Pillow).

Clock:
  lockstep (default): the producer joins the stack's lockstep barrier as a
    participant (process id `sonar`): it announces itself with READY acks, and
    at every tick it publishes the frame due at that instant *before* it
    acknowledges the tick, so the run stays deterministic from the moment it
    joined. On exit it tells plant it left, so the stack goes on (and holds).
  --realtime: a frame every --period-s on CLOCK_MONOTONIC, stamped with it.

Exit status: 0 when every frame was published (or the stack ended first),
1 with a message naming the problem otherwise.
"""
import argparse
import base64
import ctypes as C
import json
import os
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import netinspect_abi as abi  # noqa: E402

IOX_ROOT = "/dev/shm/ni/"
TICK_ACK_READY = 2**64 - 1
TICK_FLAG_STOP = 1
TICK_FLAG_REALTIME = 2  # the stack runs on CLOCK_MONOTONIC (shared_types tick_flags)
EVENT_PARTICIPANT_LEFT = 7


class ProducerError(Exception):
    """A problem that ends the producer with a message."""


def iox():
    try:
        import iceoryx2
    except ImportError as e:  # pragma: no cover - depends on the machine
        raise ProducerError("the `iceoryx2` package is missing: pip install 'iceoryx2==0.10.*'") from e
    return iceoryx2


# --- frame sources --------------------------------------------------------


def frames_from_mcap(path):
    """Yields (stamp_ns, meta dict, bytes) for every frame of a recording."""
    try:
        from mcap.reader import make_reader
    except ImportError as e:
        raise ProducerError("reading a recording needs the `mcap` package: pip install mcap") from e
    metas = {}
    images = {}
    try:
        f = open(path, "rb")
    except OSError as e:
        raise ProducerError(f"cannot open recording {path}: {e}") from e
    with f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(topics=["/sonar/frame_meta", "/sonar/frame"]):
            obj = json.loads(message.data)
            if channel.topic == "/sonar/frame_meta":
                metas[obj["header"]["seq"], obj["header"]["stamp_ns"]] = obj
            else:
                ts = obj["timestamp"]
                images.setdefault(ts["sec"] * 1_000_000_000 + ts["nsec"], []).append(obj)
    out = []
    for (seq, stamp), meta in sorted(metas.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        cands = images.get(stamp, [])
        if not cands:
            raise ProducerError(f"{path}: frame seq {seq} at {stamp} ns has metadata but no image")
        img = cands.pop(0)
        data = base64.b64decode(img["data"])
        if img["width"] != meta["n_beams"] or img["height"] != meta["n_bins"]:
            raise ProducerError(f"{path}: frame seq {seq}: image {img['width']}x{img['height']} "
                                f"!= beams x bins {meta['n_beams']}x{meta['n_bins']}")
        out.append((stamp, meta, data))
    if not out:
        raise ProducerError(f"{path}: no sonar frames (topics /sonar/frame_meta + /sonar/frame)")
    return out


def frames_from_png(folder, fov_deg, range_max_m):
    try:
        from PIL import Image
    except ImportError as e:
        raise ProducerError("--png-dir needs Pillow: pip install pillow") from e
    files = sorted(Path(folder).glob("*.png"))
    if not files:
        raise ProducerError(f"no *.png files in {folder}")
    out = []
    for i, p in enumerate(files):
        img = Image.open(p).convert("L")
        w, h = img.size
        if w > abi.MAX_BEAMS or h > abi.MAX_BINS:
            raise ProducerError(f"{p}: {w}x{h} exceeds {abi.MAX_BEAMS} beams x {abi.MAX_BINS} bins")
        half = fov_deg / 2.0
        step = fov_deg / max(w - 1, 1)
        import math
        meta = {"producer": "python-png", "n_beams": w, "n_bins": h, "range_start_m": 0.0,
                "range_step_m": range_max_m / h, "sound_speed_mps": 1500.0, "frequency_hz": 0.0,
                "vertical_fov_rad": 0.0, "pose_ned": [0.0] * 6, "pose_valid": False,
                "beam_azimuth_rad": [math.radians(-half + b * step) for b in range(w)]}
        out.append((i, meta, img.tobytes()))
    return out


def fill_frame(frame, meta, data):
    """Writes one frame in place into a loaned shared-memory SonarFrame."""
    C.memset(C.addressof(frame), 0, C.sizeof(abi.SonarFrame) - abi.FRAME_DATA_LEN)
    name = meta.get("producer", "python").encode()[:32]
    C.memmove(C.addressof(frame.producer), name, len(name))
    frame.n_beams = meta["n_beams"]
    frame.n_bins = meta["n_bins"]
    frame.range_start_m = meta["range_start_m"]
    frame.range_step_m = meta["range_step_m"]
    frame.sound_speed_mps = meta["sound_speed_mps"]
    frame.frequency_hz = meta["frequency_hz"]
    frame.vertical_fov_rad = meta["vertical_fov_rad"]
    for i, v in enumerate(meta["pose_ned"]):
        frame.pose_ned[i] = v
    frame.pose_valid = 1 if meta["pose_valid"] else 0
    az = meta["beam_azimuth_rad"]
    frame.beam_azimuth_rad[: len(az)] = az
    n = meta["n_beams"] * meta["n_bins"]
    if len(data) != n:
        raise ProducerError(f"frame has {len(data)} intensity bytes, expected beams x bins = {n}")
    C.memmove(C.addressof(frame.data), data, n)
    # Bytes past n_beams*n_bins are not meaningful; zero them so that a frame
    # never carries stale shared memory.
    C.memset(C.addressof(frame.data) + n, 0, abi.FRAME_DATA_LEN - n)


# --- iceoryx2 ports ---------------------------------------------------------


class Stack:
    """The run's services, opened as the Rust processes open them."""

    def __init__(self, run, process_id):
        iox2 = iox()
        self.iox2 = iox2
        self.run = run
        self.process_id = process_id
        self.seq = {}
        cfg = iox2.config.default()
        g = cfg.global_cfg
        g.prefix = iox2.FileName.new(f"ni_{run}_")
        g.root_path = iox2.Path.new(IOX_ROOT)
        self.node = (iox2.NodeBuilder.new()
                     .name(iox2.NodeName.new("sonar-python"))
                     .config(cfg)
                     .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                     .create(iox2.ServiceType.Ipc))

    def _name(self, topic):
        return self.iox2.ServiceName.new(f"netinspect/{self.run}/{topic}")

    def _event(self, topic):
        name = self.iox2.ServiceName.new(f"netinspect/{self.run}/{topic}.event")
        return self.node.service_builder(name).event().open()

    def _pubsub(self, topic, t):
        try:
            return self.node.service_builder(self._name(topic)).publish_subscribe(t).open()
        except Exception as e:  # iceoryx2 raises its own exception types
            raise ProducerError(f"cannot open service netinspect/{self.run}/{topic} ({t.__name__}): {e}; "
                                f"is a stack running with --run {self.run}?") from e

    def publisher(self, topic, t):
        svc = self._pubsub(topic, t)
        pub = svc.publisher_builder().max_loaned_samples(1).create()
        notifier = self._event(topic).notifier_builder().create()
        return pub, notifier

    def subscriber(self, topic, t):
        sub = self._pubsub(topic, t).subscriber_builder().create()
        listener = self._event(topic).listener_builder().create()
        return sub, listener

    def stamp(self, header, topic, stamp_ns, publish_ns):
        s = self.seq.get(topic, 0)
        self.seq[topic] = s + 1
        header.seq = s
        header.stamp_ns = stamp_ns
        header.publish_ns = publish_ns
        header.sent_mono_ns = time.monotonic_ns()
        header.source = self.process_id
        header.pid = os.getpid()

    def send_copy(self, port, topic, msg, stamp_ns):
        pub, notifier = port
        self.stamp(msg.header, topic, stamp_ns, stamp_ns)
        sample = pub.loan_uninit()
        sample = sample.write_payload(msg)
        sample.send()
        notifier.notify()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", required=True, help="run name of the stack (netinspect mission --run NAME)")
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--mcap", help="recording.mcap whose frames to publish")
    src.add_argument("--png-dir", help="folder of polar 8-bit PNG frames")
    ap.add_argument("--fov-deg", type=float, default=130.0, help="PNG frames: horizontal field of view")
    ap.add_argument("--range-max-m", type=float, default=20.0, help="PNG frames: maximum range")
    ap.add_argument("--period-s", type=float, default=0.8, help="ping period (config time.sonar_period_s)")
    ap.add_argument("--realtime", action="store_true", help="wall-clock pacing instead of the lockstep barrier")
    ap.add_argument("--max-frames", type=int, default=0, help="stop after this many frames (0: all)")
    ap.add_argument("--wait-s", type=float, default=30.0, help="how long to wait for the stack's services")
    args = ap.parse_args(argv)
    if not (args.period_s > 0):
        raise ProducerError(f"--period-s must be > 0, got {args.period_s}")

    frames = frames_from_mcap(args.mcap) if args.mcap else frames_from_png(args.png_dir, args.fov_deg,
                                                                         args.range_max_m)
    if args.max_frames > 0:
        frames = frames[: args.max_frames]
    stop = {"now": False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))

    # The stack may still be starting: retry opening its services.
    deadline = time.monotonic() + args.wait_s
    while True:
        try:
            stack = Stack(args.run, abi.PROCESS_IDS["sonar"])
            frame_pub = stack.publisher("sonar/frame", abi.SonarFrame)
            events = stack.publisher("monitor/events", abi.MissionEvent)
            ticks = acks = None
            if not args.realtime:
                ticks = stack.subscriber("clock/tick", abi.Tick)
                acks = stack.publisher("clock/ack", abi.TickAck)
            break
        except ProducerError:
            if time.monotonic() > deadline or stop["now"]:
                raise
            time.sleep(0.2)

    period_ns = round(args.period_s * 1e9)
    published = 0
    first_orig = frames[0][0]
    offset = None

    def publish(now_ns):
        nonlocal published, offset
        orig, meta, data = frames[published]
        if offset is None:
            offset = now_ns - first_orig
        stamp = orig + offset if args.mcap else now_ns
        pub, notifier = frame_pub
        sample = pub.loan_uninit()
        frame = sample.payload().contents
        fill_frame(frame, meta, data)
        stack.stamp(frame.header, "sonar/frame", stamp, now_ns)
        sample.assume_init().send()
        notifier.notify()
        published += 1

    def left(now_ns):
        ev = abi.MissionEvent()
        ev.code = EVENT_PARTICIPANT_LEFT
        ev.process = abi.PROCESS_IDS["sonar"]
        text = b"external sonar producer left"
        C.memmove(C.addressof(ev.text), text, len(text))
        stack.send_copy(events, "monitor/events", ev, now_ns)

    if args.realtime:
        t0 = time.monotonic_ns()
        nxt = t0
        while published < len(frames) and not stop["now"]:
            now = time.monotonic_ns()
            if now < nxt:
                time.sleep(min((nxt - now) * 1e-9, 0.1))
                continue
            publish(nxt)
            nxt += period_ns
        print(json.dumps({"published": published, "mode": "realtime"}))
        return 0

    # Lockstep participant: READY until the first tick, then answer every tick.
    tick_sub, tick_listener = ticks
    ready = abi.TickAck()
    ready.tick_seq = TICK_ACK_READY
    ready.process = abi.PROCESS_IDS["sonar"]
    last_ready = 0.0
    started = False
    last_now = 0
    ended_by_stack = False
    last_tick_wall = time.monotonic()
    while not stop["now"]:
        if not started and time.monotonic() - last_ready > 0.1:
            stack.send_copy(acks, "clock/ack", ready, 0)
            last_ready = time.monotonic()
        sample = tick_sub.receive()
        if sample is None:
            if started and time.monotonic() - last_tick_wall > args.wait_s:
                raise ProducerError(f"no tick from the stack for {args.wait_s:.0f} s")
            tick_listener.timed_wait(stack.iox2.Duration.from_millis(20))
            continue
        tick = abi.Tick.from_buffer_copy(sample.payload().contents)
        sample.delete()
        started = True
        last_tick_wall = time.monotonic()
        last_now = tick.sim_time_ns
        if tick.flags & TICK_FLAG_STOP:
            ended_by_stack = True
        elif published < len(frames) and tick.sim_time_ns % period_ns == 0:
            publish(tick.sim_time_ns)
        ack = abi.TickAck()
        ack.tick_seq = tick.tick_seq
        ack.process = abi.PROCESS_IDS["sonar"]
        stack.send_copy(acks, "clock/ack", ack, tick.sim_time_ns)
        if ended_by_stack or published >= len(frames):
            break
    if not ended_by_stack:
        left(last_now)
    print(json.dumps({"published": published, "frames": len(frames), "mode": "lockstep",
                      "ended_by_stack": ended_by_stack, "time_offset_ns": offset}))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except ProducerError as e:
        print(f"sonar_producer: {e}", file=sys.stderr)
        sys.exit(1)
