"""``python -m benchmarks.transport [--seconds S] [--size B] [--gaps N] [--gap S]
[--transports udp,zmq,zenoh] [--realtime] [--out FILE]``: the one-way latency of the runtime's
messages on loopback, by transport, to choose the runtime's by measurement.

One process publishes a message of ``--size`` bytes (160 by default: the runtime's
packets are 109 to 190 bytes) every 1 ms for ``--seconds`` (60 by default), paced on
absolute deadlines as the runtime's loop is (:class:`smcspo.runtime.loop.MonotonicClock`);
another process receives them. Each message carries its send time on CLOCK_MONOTONIC,
which both processes share, so the receiver measures the one-way latency directly.
After the steady stream, ``--gaps`` times: nothing is sent for ``--gap`` seconds, then
one message (the first after an idle gap: where a transport's lazily kept connection
or a sleeping receiver costs the most).

Transports, each as the runtime would use it:

- ``udp``: the runtime's own: a datagram socket on 127.0.0.1, non-blocking send
  (a full socket buffer drops), the receiver blocking in ``recv_into``;
- ``zmq``: ZeroMQ (pyzmq) PUSH -> PULL over tcp://127.0.0.1, ``NOBLOCK`` sends with a
  high-water mark of 1 000 messages (a full queue drops: the runtime never waits);
- ``zenoh``: Eclipse Zenoh in peer mode over tcp/127.0.0.1, no scouting, the
  publisher ``express`` (no batching), ``REAL_TIME`` priority, ``DROP`` on congestion;
  the subscriber's callback runs on Zenoh's thread.

Prints one row per transport: messages sent and received, latency p50, p99, p99.9 and
max [us] of the steady stream, and the worst first message after a gap [us]; writes
them as JSON to ``--out``. A transport whose package is missing (the ``transport``
extra) is skipped, saying so. With ``--realtime`` both processes ask for SCHED_FIFO,
the receiver pinned to CPU 0 and the sender to the last CPU
(:func:`smcspo.runtime.loop.realtime_setup`, as ``teleop --realtime`` does for its
parts; Zenoh's threads, made after it, inherit the policy); each row says what the OS
allowed. tests/test_runtime_transport.py runs a bounded form.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import socket
import struct
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from smcspo.runtime.loop import MonotonicClock, realtime_setup  # noqa: E402

TRANSPORTS = ("udp", "zmq", "zenoh")
#: A message: send time [s], sequence number, what it is; then zero padding.
STAMP = struct.Struct("<dqq")
STEADY, AFTER_GAP, WARMUP, STOP = 0, 1, 2, 3
PERIOD_S = 1e-3
#: Messages sent before the measured stream (connections set up, caches warm).
WARMUP_MESSAGES = 200
KEY_EXPR = "smcspo/bench/transport"
MODULES = {"zmq": "zmq", "zenoh": "zenoh", "udp": "socket"}


def available(name: str) -> bool:
    try:
        __import__(MODULES[name])
        return True
    except ImportError:
        return False


# ------------------------------------------------------------------ the receiver

def _receive(name: str, port: int, n_max: int, conn, realtime: bool = False) -> None:
    """The receiving process: latencies of the steady and the after-gap messages,
    sent back through ``conn`` when the STOP message arrives (or 10 s after the last);
    with ``realtime``, on SCHED_FIFO pinned to CPU 0 (what the OS allowed goes back too)."""
    rt = realtime_setup(cpu=0) if realtime else None
    steady = np.zeros(n_max)
    gaps = np.zeros(n_max)
    counts = [0, 0]
    done = []
    now = time.monotonic

    def on_message(data) -> None:
        t = now()
        t_sent, _, what = STAMP.unpack_from(data, 0)
        if what == STEADY and counts[0] < n_max:
            steady[counts[0]] = t - t_sent
            counts[0] += 1
        elif what == AFTER_GAP and counts[1] < n_max:
            gaps[counts[1]] = t - t_sent
            counts[1] += 1
        elif what == STOP:
            done.append(True)

    if name == "udp":
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        s.bind(("127.0.0.1", port))
        s.settimeout(10.0)
        buf = bytearray(2048)
        conn.send("ready")
        while not done:
            try:
                n = s.recv_into(buf)
            except socket.timeout:
                break
            on_message(memoryview(buf)[:n])
        s.close()
    elif name == "zmq":
        import zmq

        ctx = zmq.Context()
        s = ctx.socket(zmq.PULL)
        s.setsockopt(zmq.RCVHWM, 1000)
        s.bind(f"tcp://127.0.0.1:{port}")
        s.setsockopt(zmq.RCVTIMEO, 10000)
        conn.send("ready")
        while not done:
            try:
                on_message(s.recv(copy=True))
            except zmq.Again:
                break
        s.close(0)
        ctx.term()
    else:
        import threading

        import zenoh

        conf = _zenoh_config(listen=port)
        session = zenoh.open(conf)
        ended = threading.Event()

        def callback(sample):
            on_message(sample.payload.to_bytes())
            if done:
                ended.set()

        sub = session.declare_subscriber(KEY_EXPR, callback)
        conn.send("ready")
        ended.wait(timeout=10.0 + n_max * PERIOD_S * 2)
        sub.undeclare()
        session.close()
    conn.send({"steady": steady[:counts[0]], "gaps": gaps[:counts[1]], "realtime": rt})


def _zenoh_config(*, listen: int | None = None, connect: int | None = None):
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    if listen is not None:
        conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{listen}"]))
    if connect is not None:
        conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{connect}"]))
    return conf


# ------------------------------------------------------------------ the sender

class _Sender:
    def __init__(self, name: str, port: int):
        self.name = name
        self.dropped = 0
        if name == "udp":
            self.s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.s.setblocking(False)
            self.addr = ("127.0.0.1", port)
        elif name == "zmq":
            import zmq

            self.zmq = zmq
            self.ctx = zmq.Context()
            self.s = self.ctx.socket(zmq.PUSH)
            self.s.setsockopt(zmq.SNDHWM, 1000)
            self.s.setsockopt(zmq.LINGER, 0)
            self.s.connect(f"tcp://127.0.0.1:{port}")
        else:
            import zenoh

            self.session = zenoh.open(_zenoh_config(connect=port))
            self.pub = self.session.declare_publisher(
                KEY_EXPR, congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.REAL_TIME, express=True)

    def send(self, data) -> None:
        if self.name == "udp":
            try:
                self.s.sendto(data, self.addr)
            except (BlockingIOError, OSError):
                self.dropped += 1
        elif self.name == "zmq":
            try:
                self.s.send(data, self.zmq.NOBLOCK, copy=True)
            except self.zmq.Again:
                self.dropped += 1
        else:
            self.pub.put(bytes(data))

    def close(self) -> None:
        if self.name == "udp":
            self.s.close()
        elif self.name == "zmq":
            self.s.close(0)
            self.ctx.term()
        else:
            self.pub.undeclare()
            self.session.close()


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def measure(name: str, *, seconds: float, size: int = 160, gaps: int = 5,
            gap_s: float = 1.0, realtime: bool = False) -> dict:
    """One transport's run (module docstring): counts and latency quantiles [us]."""
    n = int(round(seconds / PERIOD_S))
    port = _free_port()
    ctx = mp.get_context("spawn")
    here, there = ctx.Pipe()
    rx = ctx.Process(target=_receive, args=(name, port, n + gaps, there, realtime),
                     daemon=True)
    rx.start()
    policy = os.sched_getscheduler(0), os.sched_getparam(0), os.sched_getaffinity(0)
    tx_rt = realtime_setup(cpu=(os.cpu_count() or 1) - 1) if realtime else None
    try:
        if not here.poll(120.0):
            raise RuntimeError(f"{name}: the receiver did not start")
        here.recv()
        tx = _Sender(name, port)
        buf = bytearray(size)
        clock = MonotonicClock()
        time.sleep(0.5)  # connections of zmq and zenoh set up
        deadline = clock.now()
        for i in range(WARMUP_MESSAGES + n):
            clock.sleep_until(deadline)
            STAMP.pack_into(buf, 0, clock.now(), i, WARMUP if i < WARMUP_MESSAGES else STEADY)
            tx.send(buf)
            deadline += PERIOD_S
        for g in range(gaps):
            time.sleep(gap_s)
            STAMP.pack_into(buf, 0, clock.now(), n + g, AFTER_GAP)
            tx.send(buf)
        time.sleep(0.2)
        for _ in range(3):
            STAMP.pack_into(buf, 0, clock.now(), -1, STOP)
            tx.send(buf)
            time.sleep(0.05)
        if not here.poll(30.0):
            raise RuntimeError(f"{name}: the receiver sent no results")
        res = here.recv()
        tx.close()
    finally:
        if realtime:  # this process goes back to the policy it had
            os.sched_setscheduler(0, policy[0], policy[1])
            os.sched_setaffinity(0, policy[2])
        rx.join(timeout=10)
        if rx.is_alive():
            rx.kill()
    lat, after = res["steady"] * 1e6, res["gaps"] * 1e6
    out = {"transport": name, "sent": n, "received": int(lat.size), "dropped_at_send": tx.dropped,
           "size_bytes": size, "gaps_sent": gaps, "gaps_received": int(after.size),
           "gap_s": gap_s}
    if realtime:
        out["realtime"] = {"receiver": res["realtime"], "sender": tx_rt}
    if lat.size:
        q = np.percentile(lat, [50, 99, 99.9])
        out.update({"p50_us": float(q[0]), "p99_us": float(q[1]), "p99.9_us": float(q[2]),
                    "max_us": float(lat.max())})
    if after.size:
        out["after_gap_max_us"] = float(after.max())
        out["after_gap_us"] = [float(x) for x in after]
    return out


def format_rows(rows: list[dict]) -> str:
    head = (f"{'transport':10s} {'sent':>7s} {'recv':>7s} {'p50 us':>8s} {'p99 us':>8s} "
            f"{'p99.9 us':>9s} {'max us':>9s} {'after gap us':>13s}")
    lines = [head]
    for r in rows:
        lines.append(f"{r['transport']:10s} {r['sent']:7d} {r['received']:7d} "
                     f"{r.get('p50_us', float('nan')):8.1f} {r.get('p99_us', float('nan')):8.1f} "
                     f"{r.get('p99.9_us', float('nan')):9.1f} {r.get('max_us', float('nan')):9.1f} "
                     f"{r.get('after_gap_max_us', float('nan')):13.1f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.transport",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="steady stream [s]")
    ap.add_argument("--size", type=int, default=160, help="message size [bytes]")
    ap.add_argument("--gaps", type=int, default=5, help="idle gaps after the stream")
    ap.add_argument("--gap", type=float, default=1.0, help="idle gap [s]")
    ap.add_argument("--transports", default=",".join(TRANSPORTS))
    ap.add_argument("--realtime", action="store_true",
                    help="both processes on SCHED_FIFO, each pinned to a CPU (where allowed)")
    ap.add_argument("--out", type=Path, default=None, help="write the rows as JSON")
    a = ap.parse_args(argv)
    if a.size < STAMP.size:
        ap.error(f"--size: at least {STAMP.size} bytes")
    rows = []
    load = os.getloadavg()
    for name in a.transports.split(","):
        if name not in TRANSPORTS:
            ap.error(f"--transports: {name!r} is not one of {', '.join(TRANSPORTS)}")
        if not available(name):
            print(f"{name}: skipped (pip install 'smcspo[transport]')", file=sys.stderr)
            continue
        print(f"{name}: {a.seconds:g} s at 1 kHz ...", file=sys.stderr)
        rows.append(measure(name, seconds=a.seconds, size=a.size, gaps=a.gaps, gap_s=a.gap,
                            realtime=a.realtime))
        if a.realtime:
            rt = rows[-1]["realtime"]
            print(f"  SCHED_FIFO: receiver {(rt['receiver'] or {}).get('sched_fifo')}, "
                  f"sender {(rt['sender'] or {}).get('sched_fifo')}", file=sys.stderr)
    print(f"load average before: {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} on "
          f"{os.cpu_count()} CPUs; after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(format_rows(rows))
    if a.out:
        a.out.write_text(json.dumps({"load_before": load, "load_after": os.getloadavg(),
                                     "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
