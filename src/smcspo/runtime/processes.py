"""``smcspo teleop``: the master station, the slave station and a simulated device for
each, every one in a process of its own, linked by signed UDP packets on loopback.

The console (the ``teleop`` process) makes a key file (mode 0600) in the output
folder, starts the four processes (``python -m smcspo.runtime.processes ROLE CONFIG``),
waits until each has loaded its kernels and bound its socket, gives them a common start
time on CLOCK_MONOTONIC, asks the stations to align and to engage once aligned, injects
the ``kill-*`` faults (SIGKILL of that process) at their times, asks everything to shut
down at the end, and merges what the processes wrote:

- ``log.parquet``, ``summary.json``, ``scenario.json``: the columns of ``smcspo
  simulate``, each signal from the process that has it (angles and true torques from
  the devices, estimates and commands from the stations), interpolated onto the
  periods' grid;
- ``timing.json``: per process, the period's and the work's p50, p99, p99.9 and max,
  overruns, the transport latency of the packets it accepted (p50, p99, max), the
  packets refused by reason, and what the OS allowed (SCHED_FIFO, affinity);
- ``events.jsonl``: every process appends its events (one ``write`` a line, flushed and
  fsynced).

Processes that are still running when the console ends are terminated, then killed.
The other faults (link cut, loss, delay, replay, forgery, clock steps) are injected in
simulated time (:mod:`smcspo.runtime.system`); the wire needs no process to be tested.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from smcspo.paper import N_JOINTS

ROLES = ("master", "slave", "device-master", "device-slave")
LOOPBACK = "127.0.0.1"
#: Console requests are sent from this fake role's port.
CONSOLE = "console"


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind((LOOPBACK, 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


# ------------------------------------------------------------------ one process

class _Part:
    """What every role's process shares: its socket, receiver, sender, clock, log."""

    def __init__(self, cfg: dict):
        from smcspo.config import load_scenario
        from smcspo.runtime.safety import EventLog, SafetyLimits
        from smcspo.runtime.wire import SOURCES, Receiver, Sender, load_key

        self.cfg = cfg
        self.role = cfg["role"]
        self.sc = load_scenario(cfg["scenario"], overrides={"duration_s": cfg["duration_s"]})
        self.dt = self.sc.dt_s
        self.limits = SafetyLimits.for_scenario(self.sc, watchdog_s=cfg["watchdog_s"])
        key = load_key(cfg["key_file"])
        self.events = EventLog(Path(cfg["out"]) / "events.jsonl", keep=False, source=self.role)
        self.rx = Receiver(key, self.limits.watchdog_s, on_reject=self._rejected)
        self.tx = Sender(key, source=SOURCES[self.role])
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((cfg["bind"], cfg["ports"][self.role]))
        self.sock.setblocking(False)
        self.addr = {r: (LOOPBACK if cfg["bind"] == LOOPBACK else cfg["hosts"].get(r, LOOPBACK),
                         p) for r, p in cfg["ports"].items()}
        self.n = int(round((cfg["duration_s"] + 5.0) / self.dt))
        self.latency = np.zeros(self.n * 4)
        self.n_latency = 0
        self.shutdown = False
        self.t0 = 0.0

    def _rejected(self, reason, count, now):
        self.events.write(now, "rejected", reason=reason, count=count)

    def now(self) -> float:
        return time.monotonic() - self.t0

    def drain(self, now: float):
        """Accept what arrived; yields the kinds accepted. Each packet is judged at the
        clock's time when it is taken (not the period's start, which a preempted
        process would leave behind)."""
        sock, rx = self.sock, self.rx
        clock = self.now
        while True:
            try:
                n = sock.recv_into(rx.buffer)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable of a peer that died
                continue
            t = clock()
            kind = rx.check(n, t)
            if kind:
                if self.n_latency < self.latency.size:
                    self.latency[self.n_latency] = t - rx.header_time[kind]
                    self.n_latency += 1
                yield kind

    def send(self, role: str, kind: int, record, now: float) -> None:
        try:
            self.sock.sendto(self.tx.seal(kind, record, now), self.addr[role])
        except OSError:  # nobody listening (a peer was killed): the watchdogs act
            pass

    def run(self) -> None:
        from smcspo.runtime.loop import MonotonicClock, realtime_setup, run_loop

        rt = realtime_setup() if self.cfg.get("realtime") else {
            "sched_fifo": False, "affinity": sorted(os.sched_getaffinity(0)),
            "notes": ["SCHED_FIFO not asked for (smcspo teleop --realtime)"]}
        print("ready", flush=True)
        line = sys.stdin.readline().split()  # "start T0"
        self.t0 = float(line[1])
        clock = MonotonicClock()
        clock.sleep_until(self.t0)
        t0 = self.t0

        class _Clock:
            def now(self_inner):
                return time.monotonic() - t0

            def sleep_until(self_inner, d):
                clock.sleep_until(d + t0)

        stats = run_loop(self.step, self.dt, _Clock(), self.n)
        self.finish(stats, rt)

    def finish(self, stats, rt) -> None:
        out = Path(self.cfg["out"])
        lat = self.latency[:self.n_latency]
        timing = {"role": self.role, "pid": os.getpid(), **stats.summary(self.dt),
                  "os": rt, "packets": self.rx.counts()}
        if lat.size:
            q = np.percentile(lat, [50, 99]) * 1e6
            timing["latency_us"] = {"p50": float(q[0]), "p99": float(q[1]),
                                    "max": float(lat.max() * 1e6), "n": int(lat.size)}
        (out / f"timing-{self.role}.json").write_text(json.dumps(timing, indent=1))
        np.save(out / f"log-{self.role}.npy", self.log[:self.k])
        self.events.close()


class _Station(_Part):
    def __init__(self, cfg):
        from smcspo.control import MasterStation, SlaveStation
        from smcspo.runtime.records import CONTROL_REQUEST, DEVICE_COMMAND
        from smcspo.runtime.safety import MasterGuard, SlaveGuard

        super().__init__(cfg)
        self.master_side = self.role == "master"
        self.station = (MasterStation if self.master_side else SlaveStation)(self.sc)
        self.guard = (MasterGuard if self.master_side else SlaveGuard)(
            self.station, self.limits, self.events)
        self.command = np.zeros(1, DEVICE_COMMAND)
        self.control = np.zeros(1, CONTROL_REQUEST)
        self.armed = False
        # t, then master: tau_h_hat, tau_e_hat reflected, perturbation_m, u_m;
        # slave: perturbation_s, u_s
        self.log = np.full((self.n, 1 + (4 if self.master_side else 2) * N_JOINTS), np.nan)
        self.k = 0

    def step(self, now: float):
        from smcspo.runtime.records import REQ_ENGAGE, REQ_SHUTDOWN, REQ_STOP
        from smcspo.runtime.safety import ALIGNING, ENGAGED, STOPPED
        from smcspo.runtime.wire import (
            KIND_COMMAND, KIND_CONTROL, KIND_MASTER, KIND_READING, KIND_SLAVE,
        )

        g, rx = self.guard, self.rx
        for kind in self.drain(now):
            if kind == KIND_CONTROL:
                req = int(rx.records[KIND_CONTROL][0]["request"])
                if req == REQ_SHUTDOWN:
                    self.shutdown = True
                elif req == REQ_ENGAGE and not self.master_side:
                    self.armed = True
                else:
                    y = rx.records[KIND_READING][0]["angles"]
                    if self.master_side:
                        g.request(req, now, y, rx.received_at[KIND_SLAVE])
                    else:
                        g.request(req, now, y, rx.records[KIND_MASTER],
                                  rx.received_at[KIND_MASTER])
        reading = rx.records[KIND_READING][0]
        y = reading["angles"]
        if g.state in (ALIGNING, ENGAGED) and not (
                0.0 <= now - rx.received_at[KIND_READING] <= self.limits.watchdog_s):
            g.stop(now, "device silent")
        cmd = self.command[0]
        if self.master_side:
            u = g.period(now, y, rx.records[KIND_SLAVE], rx.header_seq[KIND_SLAVE],
                         rx.received_at[KIND_SLAVE])
            cmd["u"] = u
            cmd["enable"] = int(g.state in (ALIGNING, ENGAGED) or (g.state == STOPPED and g.gain > 0))
            cmd["brake"] = 0
            self.send("device-master", KIND_COMMAND, self.command, now)
            if g.state == STOPPED:
                self.control[0]["request"] = REQ_STOP
                self.send("slave", KIND_CONTROL, self.control, now)
            else:
                self.send("slave", KIND_MASTER, self.station.message, now)
            tel = self.station.telemetry[0]
            row = (now, *tel["tau_h_hat"], *g._fb[0]["tau_e_hat"], *tel["perturbation"], *u)
        else:
            if self.armed and g.state == ALIGNING and g.aligned:
                g.request(REQ_ENGAGE, now, y, rx.records[KIND_MASTER])
                self.armed = False
            out, brake = g.period(now, y, rx.records[KIND_MASTER], rx.header_seq[KIND_MASTER],
                                  rx.received_at[KIND_MASTER])
            cmd["u"] = out
            cmd["enable"] = int(g.state in (ALIGNING, ENGAGED))
            cmd["brake"] = int(brake)
            self.send("device-slave", KIND_COMMAND, self.command, now)
            g.status(self.station.message)
            self.send("master", KIND_SLAVE, self.station.message, now)
            row = (now, *self.station.telemetry[0]["perturbation"],
                   *self.station.commands[0]["u_s"])
        if self.k < self.n:
            self.log[self.k] = row
            self.k += 1
        return self.shutdown


class _DeviceProcess(_Part):
    def __init__(self, cfg):
        from smcspo.runtime.devices import MASTER, SLAVE, SimulatedDevice
        from smcspo.runtime.records import DEVICE_READING

        super().__init__(cfg)
        self.side = MASTER if self.role == "device-master" else SLAVE
        self.device = SimulatedDevice(self.side, self.sc, clock=self.now,
                                      watchdog_s=self.limits.watchdog_s)
        self.device.open()
        self.reading = np.zeros(1, DEVICE_READING)
        self.enabled_flag = 0
        self.station = "master" if self.side == MASTER else "slave"
        # t, then master: theta_m, tau_h; slave: theta_s, tau_e, tau_contact, tau_dist
        self.log = np.full((self.n, 1 + (2 if self.side == MASTER else 4) * N_JOINTS), np.nan)
        self.k = 0

    def step(self, now: float):
        from smcspo.runtime.records import REQ_SHUTDOWN
        from smcspo.runtime.simworld import T_TAU_CONTACT, T_TAU_DIST, T_TAU_E, T_TAU_H
        from smcspo.runtime.wire import KIND_COMMAND, KIND_CONTROL, KIND_READING

        d, rx = self.device, self.rx
        for kind in self.drain(now):
            if kind == KIND_COMMAND:
                c = rx.records[KIND_COMMAND][0]
                if c["enable"] and not self.enabled_flag:
                    d.enable()
                elif not c["enable"] and self.enabled_flag:
                    d.disable()
                self.enabled_flag = int(c["enable"])
                d.write(c["u"], bool(c["brake"]))
            elif kind == KIND_CONTROL and rx.records[KIND_CONTROL][0]["request"] == REQ_SHUTDOWN:
                self.shutdown = True
        t_before = d.world.t
        y, _, status = d.read()
        r = self.reading[0]
        r["t"], r["status"], r["angles"] = now, status, y
        r["seq"] += 1
        self.send(self.station, KIND_READING, self.reading, now)
        if d.world.t > t_before and self.k < self.n:
            # the angles at the world's time, the true torques at the last period's start
            w = d.world
            x, tr = w.x, w.truth
            if self.side == "master":
                row = (w.t, *x[0:3], *tr[T_TAU_H])
            else:
                row = (w.t, *x[6:9], *tr[T_TAU_E], *tr[T_TAU_CONTACT], *tr[T_TAU_DIST])
            self.log[self.k] = row
            self.k += 1
        return self.shutdown


def part_main(argv=None) -> int:
    """``python -m smcspo.runtime.processes CONFIG.json ROLE``: one part."""
    argv = sys.argv[1:] if argv is None else argv
    cfg = json.loads(Path(argv[0]).read_text())
    cfg["role"] = argv[1]
    part = (_DeviceProcess if cfg["role"].startswith("device") else _Station)(cfg)
    part.run()
    return 0


# ------------------------------------------------------------------ the console

def teleop(scenario: str, *, duration_s: float, out: Path, injections=(),
           watchdog_s: float = 0.02, realtime: bool = False,
           startup_timeout_s: float = 600.0, progress=None) -> dict:
    """Run the four processes (module docstring) and write ``out``; returns the
    merged timing."""
    from smcspo.config import load_scenario
    from smcspo.runtime.records import CONTROL_REQUEST, REQ_ALIGN, REQ_ENGAGE, REQ_SHUTDOWN
    from smcspo.runtime.wire import KIND_CONTROL, SOURCES, Sender, write_key

    sc = load_scenario(scenario, overrides={"duration_s": duration_s})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for f in out.glob("*"):
        if f.name in ("key", "events.jsonl", "config.json") or f.name.startswith(("timing-", "log-")):
            f.unlink()
    key = write_key(out / "key")
    ports = dict(zip((*ROLES, CONSOLE), _free_ports(len(ROLES) + 1)))
    cfg = {"scenario": scenario, "duration_s": duration_s, "watchdog_s": watchdog_s,
           "key_file": str(out / "key"), "out": str(out), "ports": ports, "bind": LOOPBACK,
           "hosts": {}, "realtime": realtime}
    (out / "config.json").write_text(json.dumps(cfg, indent=1))
    env = dict(os.environ)
    procs: dict[str, subprocess.Popen] = {}
    say = progress or (lambda s: None)
    try:
        for role in ROLES:
            procs[role] = subprocess.Popen(
                [sys.executable, "-m", "smcspo.runtime.processes", str(out / "config.json"), role],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
        say("started the processes; waiting until each has loaded its kernels")
        deadline = time.monotonic() + startup_timeout_s
        for role, p in procs.items():
            line = ""
            while time.monotonic() < deadline and "ready" not in line:
                line = p.stdout.readline()
                if not line and p.poll() is not None:
                    raise RuntimeError(f"{role} exited with {p.returncode} before it was ready")
        t0 = time.monotonic() + 0.5
        for p in procs.values():
            p.stdin.write(f"start {t0!r}\n")
            p.stdin.flush()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((LOOPBACK, ports[CONSOLE]))
        tx = Sender(key, source=SOURCES[CONSOLE])
        req = np.zeros(1, CONTROL_REQUEST)

        def tell(roles, r):
            req[0]["request"] = r
            for role in roles:
                if procs[role].poll() is None:
                    pkt = tx.seal(KIND_CONTROL, req, time.monotonic() - t0)
                    sock.sendto(pkt, (LOOPBACK, ports[role]))

        # align once both stations hear each other (a refusal is logged and retried)
        plan = sorted([(0.3, "align"), (0.4, "align"), (0.5, "align"), (0.6, "engage"),
                       *[(i.t, i) for i in injections]], key=lambda x: x[0])
        say(f"running {duration_s:g} s")
        for t, what in plan:
            _sleep_to(t0 + t)
            if what == "align":
                tell(("master", "slave"), REQ_ALIGN)
            elif what == "engage":
                tell(("slave",), REQ_ENGAGE)
            else:
                role = {"kill-master": "master", "kill-slave": "slave",
                        "kill-device-slave": "device-slave"}[what.kind]
                procs[role].send_signal(signal.SIGKILL)
                _event(out, time.monotonic() - t0, "inject", kind=what.kind)
        _sleep_to(t0 + duration_s)
        tell(ROLES, REQ_SHUTDOWN)
        for p in procs.values():
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pass
        sock.close()
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.terminate()
        for p in procs.values():
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    return merge(out, sc)


def _sleep_to(t: float) -> None:
    left = t - time.monotonic()
    if left > 0:
        time.sleep(left)


def _event(out: Path, t: float, event: str, **fields) -> None:
    from smcspo.runtime.safety import EventLog

    log = EventLog(out / "events.jsonl", keep=False, source=CONSOLE)
    log.write(t, event, **fields)
    log.close()


def merge(out: Path, sc) -> dict:
    """Put the processes' logs onto the periods' grid and write the run's files."""
    from smcspo.io import write_json, write_run
    from smcspo.sim.params import LOG_SIGNALS, N_LOG
    from smcspo.sim.result import Result

    from smcspo.control.compile import start_angles

    start = start_angles(sc)
    dt = sc.dt_s
    n = int(round(sc.duration_s / dt))
    grid = np.arange(n) * dt
    log = np.full((n, N_LOG, N_JOINTS), np.nan)
    layout = {"master": ("tau_h_hat", "tau_e_hat", "perturbation_m", "u_m"),
              "slave": ("perturbation_s", "u_s"),
              "device-master": ("theta_m", "tau_h"),
              "device-slave": ("theta_s", "tau_e", "tau_contact", "tau_dist")}
    for role, names in layout.items():
        f = out / f"log-{role}.npy"
        if not f.exists():
            continue
        a = np.load(f)
        a = a[np.isfinite(a[:, 0])]
        if len(a) < 2:
            continue
        t = a[:, 0]
        device = role.startswith("device")
        for i, name in enumerate(names):
            for j in range(N_JOINTS):
                col = a[:, 1 + i * N_JOINTS + j]
                tt = t
                if device and name.startswith("theta"):  # at rest on the start angles at 0
                    tt = np.concatenate([[0.0], t])
                    col = np.concatenate([[start[j]], col])
                elif device:
                    tt = t - dt
                inside = (grid >= tt[0]) & (grid <= tt[-1])
                log[inside, LOG_SIGNALS.index(name), j] = np.interp(grid[inside], tt, col)
    res = Result(scenario=sc, time=grid, log=log, wall_time_s=float(sc.duration_s))
    write_run(res, out, figures=False)
    timing = {}
    for role in ROLES:
        f = out / f"timing-{role}.json"
        timing[role] = json.loads(f.read_text()) if f.exists() else {"missing": True}
    write_json(out / "timing.json", timing)
    return timing


def add_cli(sub) -> None:
    from smcspo.cli import examples

    p = sub.add_parser(
        "teleop", help="run master, slave and their simulated devices as processes",
        description="Start the master station, the slave station and a simulated device "
                    "for each, every one in its own process, linked by signed UDP packets "
                    "on loopback; align, engage, run for --duration seconds, stop them and "
                    "write DIR: log.parquet (the columns of 'smcspo simulate'), "
                    "summary.json, timing.json, events.jsonl.",
        **examples("smcspo teleop examples/free-motion --duration 5 --out runs/teleop",
                   "smcspo teleop examples/free-motion --duration 3 --inject kill-slave@1.5"))
    p.add_argument("scenario")
    p.add_argument("--duration", type=float, default=5.0, help="seconds to run [s]")
    p.add_argument("--out", type=Path, default=Path("teleop-out"), metavar="DIR")
    p.add_argument("--inject", action="append", default=[], metavar="FAULT@T",
                   help="kill-master, kill-slave or kill-device-slave at T seconds "
                        "(the other faults run in simulated time: python -m "
                        "smcspo.runtime.faults)")
    p.add_argument("--watchdog", type=float, default=0.02, help="watchdog time [s]")
    p.add_argument("--realtime", action="store_true",
                   help="ask for SCHED_FIFO (the loops spin before each deadline: on a "
                        "shared machine this takes the CPUs from everything else)")
    p.set_defaults(handler=_main)


def _main(a) -> int:
    from smcspo.errors import RuntimeSetupError
    from smcspo.runtime.system import Injection

    inj = [Injection.parse(s) for s in a.inject]
    for i in inj:
        if not i.kind.startswith("kill-"):
            raise RuntimeSetupError(f"--inject {i.kind}: smcspo teleop injects the kill-* "
                                    "faults; the others run in simulated time "
                                    "(python -m smcspo.runtime.faults)")
    if not a.duration > 0:
        raise RuntimeSetupError("--duration: must be > 0 s")
    timing = teleop(a.scenario, duration_s=a.duration, out=a.out, injections=inj,
                    watchdog_s=a.watchdog, realtime=a.realtime, progress=lambda s: print(s, file=sys.stderr))
    for role, t in timing.items():
        if t.get("missing"):
            print(f"{role:14s} no timing (killed?)")
            continue
        p, lat = t.get("period_us", {}), t.get("latency_us", {})
        print(f"{role:14s} period p50 {p.get('p50', float('nan')):7.1f} us  p99 "
              f"{p.get('p99', float('nan')):8.1f} us  max {p.get('max', float('nan')):8.1f} us  "
              f"overruns {t['overruns']:5d}/{t['periods']}  latency p50 "
              f"{lat.get('p50', float('nan')):6.1f} us p99 {lat.get('p99', float('nan')):8.1f} us")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(part_main())
