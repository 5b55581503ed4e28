"""The runtime's parts as processes: ``smcspo master``, ``smcspo slave``, ``smcspo
device {master|slave}``, each alone (for separate machines), and ``smcspo teleop``, the
four of them started on this machine and linked by signed UDP packets on loopback.

Each part reads the scenario and its ``[runtime]`` section
(:mod:`smcspo.config.runtime`: hosts, ports, clock, watchdog, key file), binds its UDP
port (loopback unless ``--bind ADDR`` is given, which needs a key file), loads its
kernels, prints ``ready`` and starts at a common time zero on the runtime's clock:
``--start-at T``, or the ``start T`` line it then reads on its standard input. It runs
at the scenario's control rate until told to shut down (or ``runtime.end_wait_s``
past the duration) and writes, in its output folder, ``timing-ROLE.json``,
``log-ROLE.npy`` and its lines of ``events.jsonl``.

The master part also runs the session, as the operator's station: it asks both
stations to align ``runtime.startup_s`` after the start (again 0.1 and 0.2 s later: a
refusal is logged and retried), the slave to engage once aligned, and every part to
shut down at the end of the duration; it then waits (at most ``runtime.end_wait_s``)
for the other parts' files and merges the run (:func:`merge`) into its output folder:

- ``log.parquet``, ``summary.json``, ``scenario.json``: the columns of ``smcspo
  simulate``, each signal from the process that has it (angles and true torques from
  the devices, estimates and commands from the stations), interpolated onto the
  periods' grid;
- ``timing.json``: per process, the period's and the work's p50, p99, p99.9 and max,
  overruns, the transport latency of the packets it accepted (p50, p99, max), the
  packets refused by reason, and what the OS allowed (SCHED_FIFO, affinity);
- ``events.jsonl``: every process appends its events (one ``write`` a line, flushed and
  fsynced).

On separate machines, copy the other parts' ``timing-*.json`` and ``log-*.npy`` into
the master's folder and run ``smcspo master SCENARIO --out DIR --merge-only``.

``smcspo teleop`` (the console) is the composition of the four: it writes a key file
(mode 0600) in the output folder, starts ``smcspo master``, ``slave``, ``device
master``, ``device slave`` as processes on free loopback ports, waits until each is
ready, gives them a common start time on CLOCK_MONOTONIC, injects the ``kill-*``
faults (SIGKILL of that process) at their times, asks everything to shut down at the
end, and merges. Processes still running when the console ends are terminated, then
killed. With a fault of the link (link cut, loss, delay, replay, forgery, garbling)
the stations' packets to each other pass through the console (:mod:`.relay`), which
injects it; a NaN measurement or a clock step the slave station injects into itself,
told by :data:`INJECT_ENV`. With ``--console`` it also starts the live operator console
(:mod:`smcspo.view.live`, a process apart from the parts; docs/console.md): the parts
get ``--tap PORT`` and send it every :data:`TAP_EVERY`-th log row, and the page's
engage, stop and reset come back to ``teleop``, which sends them as its own requests.
"""

from __future__ import annotations

import ipaddress
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from smcspo.errors import RuntimeSetupError
from smcspo.paper import N_JOINTS

ROLES = ("master", "slave", "device-master", "device-slave")
LOOPBACK = "127.0.0.1"
#: Console requests are sent from this fake role's port.
CONSOLE = "console"
#: The environment variable by which ``teleop`` hands a station the faults it injects
#: into itself: ``KIND[:ARG]@T`` separated by commas (nan-measurement, clock-step).
INJECT_ENV = "SMCSPO_INJECT"
#: The faults a station injects into itself (the slave, in ``teleop``).
IN_STATION = ("nan-measurement", "clock-step")
#: The session's requests of the master part, seconds after ``runtime.startup_s``.
ALIGN_AT = (0.0, 0.1, 0.2)
ENGAGE_AT = 0.3
#: Periods the master part repeats its shutdown request for (a datagram may be lost, or
#: refused as stale by a part that lags); a part not told ends by itself
#: ``runtime.end_wait_s`` after the duration.
SHUTDOWN_PERIODS = 50
#: Every how many periods a part sends its log row to the live console's tap (``--tap``).
TAP_EVERY = 20
#: Values after the row in a tap datagram: the part's periods done, its overruns, and
#: the longest of its last TAP_EVERY periods [s] (the live console's loop timing).
TAP_TIMING = 3


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind((LOOPBACK, 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def is_loopback(host: str) -> bool:
    """Whether ``host`` is ``localhost`` or an IPv4 loopback address (127.0.0.0/8)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback and ipaddress.ip_address(host).version == 4
    except ValueError:
        return False


def part_cpu(role: str) -> int:
    """The CPU a part asks to run on with ``runtime.realtime`` (SCHED_FIFO): the parts
    spread over the CPUs this process may use, each station beside its own device on
    two (master, slave, device-master, device-slave in turn)."""
    cpus = sorted(os.sched_getaffinity(0))
    return cpus[ROLES.index(role) % len(cpus)]


def part_config(sc, role: str, *, out, bind: str | None = None, key_file=None,
                start_at: float | None = None, merge: bool = True) -> dict:
    """What one part needs to run, from the scenario ``sc`` (its ``[runtime]`` section,
    or the defaults) and the command line's options; refuses (``RuntimeSetupError``) a
    bind beyond loopback or a host elsewhere without a key file, naming the option.

    Without a key file, on loopback, the parts share ``out/key``: the first to start
    writes it (mode 0600), the others read it (:func:`smcspo.runtime.wire.shared_key`)."""
    from smcspo.config.runtime import PARTS, RuntimeConfig
    from smcspo.runtime.wire import load_key, shared_key

    rt = sc.runtime or RuntimeConfig()
    out = Path(out)
    bind = bind or LOOPBACK
    key = key_file or rt.key_file
    remote = [k for k in rt.remote_hosts() if not is_loopback(getattr(rt.hosts, k.split(".")[-1]))]
    if remote and is_loopback(bind):
        k = remote[0]
        raise RuntimeSetupError(f"{k} = {getattr(rt.hosts, k.split('.')[-1])!r} is not on "
                                "loopback, but this part listens on loopback only: give "
                                "--bind ADDR (this machine's address on that network) and "
                                "a key file")
    if remote and key is None:
        raise RuntimeSetupError(f"{remote[0]}: talking to another host needs a key file "
                                "(--key FILE or runtime.key_file, mode 0600)")
    if not is_loopback(bind) and key is None:
        raise RuntimeSetupError(f"--bind {bind}: listening beyond loopback needs a key file "
                                "(--key FILE or runtime.key_file, mode 0600)")
    out.mkdir(parents=True, exist_ok=True)
    for old in (f"timing-{role}.json", f"log-{role}.npy"):  # a merge must not see them
        (out / old).unlink(missing_ok=True)
    if key is None:
        key = out / "key"
        shared_key(key)
    else:
        load_key(key)  # refused now, with its reason, rather than in the loop
    names = {p: p.replace("_", "-") for p in PARTS}
    return {"role": role, "duration_s": float(sc.duration_s), "watchdog_s": rt.watchdog_s,
            "key_file": str(key), "out": str(out), "bind": bind, "clock": rt.clock,
            "ports": {names[p]: getattr(rt.ports, p) for p in PARTS},
            "hosts": {names[p]: getattr(rt.hosts, p) for p in PARTS},
            "realtime": rt.realtime, "start_at": start_at, "merge": merge,
            "startup_s": rt.startup_s, "end_wait_s": rt.end_wait_s}


def _clock_source(name: str):
    return time.monotonic if name == "monotonic" else time.time


# ------------------------------------------------------------------ one process

class _Part:
    """What every role's process shares: its socket, receiver, sender, clock, log."""

    def __init__(self, cfg: dict, sc):
        from smcspo.runtime.safety import EventLog, SafetyLimits
        from smcspo.runtime.wire import SOURCES, Receiver, Sender, load_key

        self.cfg = cfg
        self.role = cfg["role"]
        self.sc = sc
        self.dt = self.sc.dt_s
        self.limits = SafetyLimits.for_scenario(self.sc, watchdog_s=cfg["watchdog_s"])
        key = load_key(cfg["key_file"])
        self.events = EventLog(Path(cfg["out"]) / "events.jsonl", keep=False, source=self.role)
        self.rx = Receiver(key, self.limits.watchdog_s, on_reject=self._rejected)
        self.tx = Sender(key, source=SOURCES[self.role])
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((cfg["bind"], cfg["ports"][self.role]))
        except OSError as e:
            raise RuntimeSetupError(f"{self.role}: cannot listen on {cfg['bind']} port "
                                    f"{cfg['ports'][self.role]} ({e.strerror}); see "
                                    f"runtime.ports.{self.role.replace('-', '_')}") from None
        self.sock.setblocking(False)
        try:  # resolved once: no name look-up in the loop
            self.addr = {r: (socket.gethostbyname(cfg["hosts"][r]), port)
                         for r, port in cfg["ports"].items()}
        except OSError as e:
            raise RuntimeSetupError(f"runtime.hosts: cannot resolve a host ({e})") from None
        self.n = int(round((cfg["duration_s"] + cfg["end_wait_s"]) / self.dt))
        self.latency = np.zeros(self.n * 4)
        self.n_latency = 0
        self.shutdown = False
        self.t0 = 0.0
        self._source = _clock_source(cfg["clock"])
        # the live console's read-only tap (smcspo teleop --console; smcspo.view.live)
        tap = cfg.get("tap")
        self.tap_addr = (LOOPBACK, int(tap)) if tap else None
        self.tap_head = np.array([ROLES.index(self.role)], np.float64).tobytes()

        # the faults teleop injects into a station itself (nan-measurement, clock-step),
        # from its environment (INJECT_ENV): a test hook, empty in a part run alone
        from smcspo.runtime.system import Injection

        self.faults = sorted((Injection.parse(x) for x in
                              os.environ.get(INJECT_ENV, "").split(",") if x),
                             key=lambda f: f.t)
        self.nan_measurement = False
        self._nan = np.full(N_JOINTS, np.nan)

    def _inject_due(self) -> None:
        """Put in force the faults of :attr:`faults` that are due on this part's clock:
        ``nan-measurement`` (the device's angles read as NaN from now on),
        ``clock-step:S`` (this part's clock jumps by S)."""
        now = self.now()
        while self.faults and self.faults[0].t <= now:
            f = self.faults.pop(0)
            self.events.write(now, "inject", kind=f.kind, arg=f.arg)
            if f.kind == "nan-measurement":
                self.nan_measurement = True
            elif f.kind == "clock-step":
                self.t0 -= f.arg

    def _tap(self, row) -> None:
        """Send ``row`` (this period's log row) to the console's tap every
        :data:`TAP_EVERY`-th period: one datagram on loopback from the non-blocking
        socket, unsigned (it only reports; nothing reads it back into a loop), and
        nothing waits for it (a console that is not there costs an ICMP error)."""
        if self.tap_addr is not None and self.k % TAP_EVERY == 0:
            # the loop's timing rides along: periods done, overruns, the longest of the
            # last TAP_EVERY periods [s] (TAP_TIMING values after the row)
            st = getattr(self, "stats", None)
            timing = ((st.n, st.overruns, float(st.period_s[max(1, st.n - TAP_EVERY):
                                                            max(1, st.n)].max(initial=0.0)))
                      if st is not None else (0.0, 0.0, float("nan")))
            try:
                self.sock.sendto(self.tap_head + np.asarray(row, np.float64).tobytes()
                                 + np.asarray(timing, np.float64).tobytes(), self.tap_addr)
            except OSError:
                pass

    def _rejected(self, reason, count, now):
        self.events.write(now, "rejected", reason=reason, count=count)

    def now(self) -> float:
        return self._source() - self.t0

    def over(self, now: float) -> bool:
        """Whether the part should end: told to shut down, or ``end_wait_s`` past the
        duration (on the clock: overruns skip periods, so counting them would not do)."""
        return self.shutdown or now >= self.cfg["duration_s"] + self.cfg["end_wait_s"]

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

        rt = realtime_setup(cpu=part_cpu(self.role)) if self.cfg.get("realtime") else {
            "sched_fifo": False, "affinity": sorted(os.sched_getaffinity(0)),
            "notes": ["SCHED_FIFO not asked for (runtime.realtime = true)"]}
        print("ready", flush=True)
        if self.cfg.get("start_at") is None:
            line = sys.stdin.readline().split()  # "start T0"
            if len(line) != 2 or line[0] != "start":
                raise RuntimeSetupError(f"{self.role}: expected 'start T0' on standard input "
                                        f"(or --start-at T0), got {' '.join(line)!r}")
            self.t0 = float(line[1])
        else:
            self.t0 = float(self.cfg["start_at"])
        clock = MonotonicClock(source=self._source)
        clock.sleep_until(self.t0)
        t0, source = self.t0, self._source

        class _Clock:
            def now(self_inner):
                return source() - t0

            def sleep_until(self_inner, d):
                clock.sleep_until(d + t0)

        from smcspo.runtime.loop import LoopStats

        self.stats = LoopStats(self.n)  # made before the loop; the tap reports from it
        stats = run_loop(self.step, self.dt, _Clock(), self.n, self.stats)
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
        np.save(out / f"log-{self.role}.npy", self.log[:self.k])
        # the timing file last: a merge that sees it finds the log complete
        tmp = out / f".timing-{self.role}.json"
        tmp.write_text(json.dumps(timing, indent=1))
        os.replace(tmp, out / f"timing-{self.role}.json")
        self.events.close()


class _Station(_Part):
    def __init__(self, cfg, sc):
        from smcspo.control import MasterStation, SlaveStation
        from smcspo.runtime.records import (
            CONTROL_REQUEST, DEVICE_COMMAND, REQ_ALIGN, REQ_ENGAGE, REQ_SHUTDOWN,
        )
        from smcspo.runtime.safety import MasterGuard, SlaveGuard

        super().__init__(cfg, sc)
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
        # the master part runs the session (module docstring): (time, request) pairs
        t1, end = cfg["startup_s"], cfg["duration_s"]
        self.plan = ([(t1 + a, REQ_ALIGN) for a in ALIGN_AT] + [(t1 + ENGAGE_AT, REQ_ENGAGE)]
                     + [(end + i * self.dt, REQ_SHUTDOWN) for i in range(SHUTDOWN_PERIODS)]
                     if self.master_side else [])
        self.next_plan = 0
        self.late = None
        self.session = np.zeros(1, CONTROL_REQUEST)

    def _session(self, now: float) -> None:
        """The master part's requests that are due (module docstring)."""
        from smcspo.runtime.records import REQ_ALIGN, REQ_ENGAGE, REQ_SHUTDOWN
        from smcspo.runtime.wire import KIND_CONTROL, KIND_READING, KIND_SLAVE

        rx = self.rx
        if self.late is None:  # a master that starts late keeps the requests' spacing
            self.late = max(0.0, now - self.plan[0][0])
        t, req = self.plan[self.next_plan]
        if t + (self.late if req != REQ_SHUTDOWN else 0.0) <= now:
            self.next_plan += 1
            self.session[0]["request"] = req
            if req == REQ_ALIGN:
                self.guard.request(req, now, rx.records[KIND_READING][0]["angles"],
                                   rx.received_at[KIND_SLAVE])
                self.send("slave", KIND_CONTROL, self.session, now)
            elif req == REQ_ENGAGE:
                self.send("slave", KIND_CONTROL, self.session, now)
            else:
                for role in ("slave", "device-master", "device-slave"):
                    self.send(role, KIND_CONTROL, self.session, now)
                if self.next_plan == len(self.plan):
                    self.shutdown = True

    def step(self, now: float):
        from smcspo.runtime.records import REQ_ENGAGE, REQ_SHUTDOWN, REQ_STOP
        from smcspo.runtime.safety import ALIGNING, ENGAGED, STOPPED
        from smcspo.runtime.wire import (
            KIND_COMMAND, KIND_CONTROL, KIND_MASTER, KIND_READING, KIND_SLAVE,
        )

        g, rx = self.guard, self.rx
        if self.faults:
            self._inject_due()
        if self.next_plan < len(self.plan):
            self._session(now)
        for kind in self.drain(now):
            if kind == KIND_CONTROL:
                req = int(rx.records[KIND_CONTROL][0]["request"])
                if req == REQ_SHUTDOWN:
                    self.shutdown = True
                elif req == REQ_ENGAGE and not self.master_side:
                    self.armed = True
                else:
                    y, t = rx.records[KIND_READING][0]["angles"], self.now()
                    if self.master_side:
                        g.request(req, t, y, rx.received_at[KIND_SLAVE])
                    else:
                        g.request(req, t, y, rx.records[KIND_MASTER],
                                  rx.received_at[KIND_MASTER])
        # the packets were stamped with the clock's time as they were taken (drain), after
        # the period's start: the period goes on from the time after them, or the ages
        # of those just received would be negative ("received in the future": a stop)
        now = self.now()
        reading = rx.records[KIND_READING][0]
        y = reading["angles"] if not self.nan_measurement else self._nan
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
            self._tap(row)
        return self.over(now)


class _DeviceProcess(_Part):
    def __init__(self, cfg, sc):
        from smcspo.runtime.devices import MASTER, SLAVE, SimulatedDevice
        from smcspo.runtime.records import DEVICE_READING

        super().__init__(cfg, sc)
        self.side = MASTER if self.role == "device-master" else SLAVE
        if cfg.get("virtual"):
            from smcspo.runtime.virtual_master import VirtualMasterDevice

            jog = cfg.get("jog")  # the live console's jog commands instead of SDL
            self.device = VirtualMasterDevice(self.sc, clock=self.now,
                                              watchdog_s=self.limits.watchdog_s,
                                              input="sdl" if jog is None else "console",
                                              jog_port=jog)
        else:
            self.device = SimulatedDevice(self.side, self.sc, clock=self.now,
                                          watchdog_s=self.limits.watchdog_s)
        self.device.open()
        self.reading = np.zeros(1, DEVICE_READING)
        self.enabled_flag = 0
        self.station = "master" if self.side == MASTER else "slave"
        self.in_safe_state = False
        # t, then master: theta_m, tau_h; slave: theta_s, tau_e, tau_contact, tau_dist
        self.log = np.full((self.n, 1 + (2 if self.side == MASTER else 4) * N_JOINTS), np.nan)
        self.k = 0

    def step(self, now: float):
        from smcspo.runtime.records import DEV_FAULT, REQ_SHUTDOWN
        from smcspo.runtime.simworld import T_TAU_CONTACT, T_TAU_DIST, T_TAU_E, T_TAU_H
        from smcspo.runtime.wire import KIND_COMMAND, KIND_CONTROL, KIND_READING

        d, rx = self.device, self.rx
        for kind in self.drain(now):
            if kind == KIND_COMMAND:
                c = rx.records[KIND_COMMAND][0]
                if c["enable"] and not self.enabled_flag:
                    d.enable()
                    self.in_safe_state = False
                    self.events.write(now, "device", side=self.station, state="enabled")
                elif not c["enable"] and self.enabled_flag:
                    d.disable()
                    self.events.write(now, "device", side=self.station, state="disabled")
                self.enabled_flag = int(c["enable"])
                d.write(c["u"], bool(c["brake"]))
            elif kind == KIND_CONTROL and rx.records[KIND_CONTROL][0]["request"] == REQ_SHUTDOWN:
                self.shutdown = True
        t_before = d.world.t
        y, _, status = d.read()
        if status & DEV_FAULT and not self.in_safe_state:  # the device's own safe state
            self.in_safe_state = True
            self.events.write(now, "device", side=self.station, state="safe",
                              reason=getattr(d, "fault_reason", ""))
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
            self._tap(row)
        return self.over(now)


def run_part(cfg: dict, sc) -> None:
    """Run one part (:func:`part_config`) to its end; the master part then merges the
    run unless ``cfg["merge"]`` is false (module docstring)."""
    part = (_DeviceProcess if cfg["role"].startswith("device") else _Station)(cfg, sc)
    part.run()
    if cfg["role"] == "master" and cfg["merge"]:
        out = Path(cfg["out"])
        deadline = time.monotonic() + cfg["end_wait_s"] + 1.0
        others = [out / f"timing-{r}.json" for r in ROLES if r != "master"]
        while time.monotonic() < deadline and not all(f.exists() for f in others):
            time.sleep(0.05)
        merge(out, sc)


# ------------------------------------------------------------------ the console

#: The command of each role (``smcspo ...``).
PART_COMMANDS = {"master": ("master",), "slave": ("slave",),
                 "device-master": ("device", "master"), "device-slave": ("device", "slave")}


def part_command(role: str, scenario: str, out, *args: str) -> list[str]:
    """The command line that runs ``role`` alone (``python -m smcspo master ...``)."""
    return [sys.executable, "-m", "smcspo", *PART_COMMANDS[role], str(scenario),
            "--out", str(out), *args]


def teleop(scenario: str, *, duration_s: float, out: Path, injections=(),
           watchdog_s: float = 0.02, realtime: bool = False,
           startup_timeout_s: float = 600.0, progress=None,
           console_port: int | None = None, console_host: str = LOOPBACK,
           virtual: bool = False) -> dict:
    """Run the four parts as processes on loopback (module docstring) and write
    ``out``; returns the merged timing. ``console_port``: also serve the live operator
    console there (:mod:`smcspo.view.live`, a process apart from the parts, which send
    it every :data:`TAP_EVERY`-th log row; the requests of its buttons come back here,
    on its standard output, and go out as this console's requests). ``virtual`` (with
    ``console_port`` only): the master device is the virtual master, driven by the
    console page's jog controls over loopback UDP
    (:class:`smcspo.runtime.virtual_master.VirtualMasterDevice`, ``input="console"``)."""
    from smcspo.config import load_scenario
    from smcspo.config.runtime import PARTS
    from smcspo.runtime.records import CONTROL_REQUEST, REQ_SHUTDOWN
    from smcspo.runtime.relay import RELAYED, Relay
    from smcspo.runtime.wire import KIND_CONTROL, SOURCES, Sender, write_key

    sc = load_scenario(scenario, overrides={"duration_s": duration_s})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for f in out.glob("*"):
        if f.name in ("key", "events.jsonl", "config.json") or f.name.startswith(("timing-", "log-")):
            f.unlink()
    key = write_key(out / "key")
    if virtual and console_port is None:
        raise RuntimeSetupError("--virtual: the virtual master of teleop takes its input "
                                "from the live console: give --console too")
    ports = dict(zip((*ROLES, CONSOLE, "tap", "jog"), _free_ports(len(ROLES) + 3)))
    tap = ["--tap", str(ports.pop("tap"))] if console_port is not None else []
    jog = ["--jog", str(ports.pop("jog"))] if virtual else []
    sets = [f"duration_s={duration_s!r}", f"runtime.watchdog_s={watchdog_s!r}",
            f"runtime.realtime={'true' if realtime else 'false'}", 'runtime.clock="monotonic"',
            *(f"runtime.ports.{p}={ports[p.replace('_', '-')]}" for p in PARTS),
            *(f'runtime.hosts.{p}="{LOOPBACK}"' for p in PARTS)]
    args = ["--key", str(out / "key"), *(x for s in sets for x in ("--set", s)), *tap]
    procs: dict[str, subprocess.Popen] = {}
    say = progress or (lambda s: None)
    viewer = None
    relay = None
    if any(i.kind in RELAYED for i in injections):  # the link's faults: through the console
        relay = Relay((LOOPBACK, ports["master"]), (LOOPBACK, ports["slave"]), injections)
    through = {"master": ["--set", f"runtime.ports.slave={relay.slave_port}"],
               "slave": ["--set", f"runtime.ports.master={relay.master_port}"]} if relay else {}
    t0 = None
    try:
        if console_port is not None:
            viewer = subprocess.Popen(
                [sys.executable, "-m", "smcspo.view.live", str(scenario), "--out", str(out),
                 "--duration", repr(duration_s), *tap, *jog, "--port", str(console_port),
                 "--host", console_host], stdout=subprocess.PIPE, text=True)
        for role in ROLES:
            extra = ["--no-merge"] if role == "master" else []
            extra += through.get(role, [])
            extra += ["--virtual", *jog] if role == "device-master" and virtual else []
            own = ",".join(f"{i.kind}:{i.arg!r}@{i.t!r}" for i in injections
                           if i.kind in IN_STATION) if role == "slave" else ""
            procs[role] = subprocess.Popen(part_command(role, scenario, out, *args, *extra),
                                           env={**os.environ, INJECT_ENV: own},
                                           stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                           text=True)
        say("started the processes; waiting until each has loaded its kernels")
        deadline = time.monotonic() + startup_timeout_s
        for role, p in procs.items():
            line = ""
            while time.monotonic() < deadline and "ready" not in line:
                line = p.stdout.readline()
                if not line and p.poll() is not None:
                    raise RuntimeSetupError(f"{role} exited with {p.returncode} before it "
                                            "was ready")
        t0 = time.monotonic() + 0.5
        if relay is not None:
            relay.start(t0)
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

        def wait_to(t):  # relaying the live console's requests meanwhile
            _sleep_to(t) if viewer is None else _relay_to(t, viewer, tell, say)

        # the master part aligns and engages (run_part); the console injects the kills
        say(f"running {duration_s:g} s")
        for i in sorted(injections, key=lambda i: i.t):
            wait_to(t0 + i.t)
            if i.kind in RELAYED:  # the relay injects it at its time
                _event(out, time.monotonic() - t0, "inject", kind=i.kind, arg=i.arg)
                continue
            if i.kind in IN_STATION:  # the slave injects it into itself, and logs it
                continue
            role = {"kill-master": "master", "kill-slave": "slave",
                    "kill-device-slave": "device-slave"}[i.kind]
            procs[role].send_signal(signal.SIGKILL)
            _event(out, time.monotonic() - t0, "inject", kind=i.kind)
        wait_to(t0 + duration_s + 0.05)
        # the master part asked already, unless it was killed; a part that lags refuses
        # a request as stale, so ask again until all have ended (they end by themselves
        # runtime.end_wait_s after the duration)
        limit = time.monotonic() + 30.0
        while time.monotonic() < limit and any(p.poll() is None for p in procs.values()):
            tell(ROLES, REQ_SHUTDOWN)
            time.sleep(0.05)
        sock.close()
    finally:
        if relay is not None:
            _event(out, time.monotonic() - t0 if t0 is not None else 0.0, "relay",
                   **relay.stop())
        everyone = [*procs.values(), *([viewer] if viewer else [])]
        for p in everyone:
            if p.poll() is None:
                p.terminate()
        for p in everyone:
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


#: What the live console's buttons ask (a line ``request NAME`` on its standard
#: output), as this console's requests: (pause before [s], roles, request name) in
#: order. Engage is the session's: align both stations, then the slave engages once
#: aligned. Reset: the master first, since a stopped master keeps telling the slave to
#: stop (it would stop a slave reset before it).
CONSOLE_REQUESTS = {"engage": ((0.0, ("master", "slave"), "align"), (0.0, ("slave",), "engage")),
                    "stop": ((0.0, ("master", "slave"), "stop"),),
                    "reset": ((0.0, ("master",), "reset"), (0.1, ("slave",), "reset"))}


def _relay_to(t: float, viewer: subprocess.Popen, tell, say) -> None:
    """Until ``t`` (CLOCK_MONOTONIC), pass the live console's lines on: ``request NAME``
    to the stations (:data:`CONSOLE_REQUESTS`, through ``tell``), anything else to
    ``say``. Nothing here is in a part's loop."""
    import select

    from smcspo.runtime.records import REQUESTS

    if viewer.poll() is not None:  # ended (and said so)
        _sleep_to(t)
        return
    while (left := t - time.monotonic()) > 0:
        ready, _, _ = select.select([viewer.stdout], [], [], left)
        if not ready:
            continue
        line = viewer.stdout.readline()
        if not line:  # the console ended: the run goes on without it
            say(f"console: ended (exit code {viewer.wait()}); the run goes on without it")
            _sleep_to(t)
            return
        words = line.split()
        if len(words) == 2 and words[0] == "request" and words[1] in CONSOLE_REQUESTS:
            for pause, roles, name in CONSOLE_REQUESTS[words[1]]:
                time.sleep(pause)
                tell(roles, REQUESTS[name])
        else:
            say(line.rstrip())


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
    _write_mcap(out)
    return timing


def _write_mcap(out: Path) -> None:
    """``log.mcap`` beside ``log.parquet`` (:func:`smcspo.logs.export.export`: the log's
    channels, the scenario and summary as metadata, ``events.jsonl`` on ``/safety``),
    where the ``mcap`` extra is installed; without it the run says so and goes on."""
    import importlib.util

    if importlib.util.find_spec("mcap") is None:
        print("smcspo: log.mcap not written (pip install 'smcspo[mcap]')", file=sys.stderr)
        return
    from smcspo.logs.export import export

    export(out, "mcap")


def _add_part_options(p, *, merge: bool = False) -> None:
    from smcspo.config.cli import add_overrides_option, add_set_option

    p.add_argument("scenario")
    p.add_argument("--duration", type=float, default=None,
                   help="seconds to run [s] (default: the scenario's duration_s)")
    p.add_argument("--out", type=Path, default=Path("teleop-out"), metavar="DIR",
                   help="where the part writes its files (the parts of one machine share it)")
    p.add_argument("--bind", metavar="ADDR", default=None,
                   help=f"listen on ADDR instead of {LOOPBACK} (needs a key file: --key or "
                        "runtime.key_file, mode 0600)")
    p.add_argument("--key", metavar="FILE", default=None,
                   help="the pre-shared key file, mode 0600 (default: runtime.key_file; on "
                        "loopback without one, DIR/key, written by the first part)")
    p.add_argument("--start-at", type=float, default=None, metavar="T0",
                   help="the run's time zero on the runtime's clock [s] (runtime.clock; "
                        "default: read 'start T0' on standard input once ready)")
    p.add_argument("--tap", type=int, default=None, metavar="PORT",
                   help=f"send every {TAP_EVERY}th log row to {LOOPBACK}:PORT, the live "
                        "console's tap (smcspo teleop --console sets it)")
    if merge:
        p.add_argument("--no-merge", action="store_true",
                       help="do not wait for the other parts' files and merge the run")
        p.add_argument("--merge-only", action="store_true",
                       help="only merge the parts' files already in DIR into the run")
    add_set_option(p)
    add_overrides_option(p)


def add_cli(sub) -> None:
    from smcspo.cli import examples

    p = sub.add_parser(
        "teleop", help="run master, slave and their simulated devices as processes",
        description="Start the master station, the slave station and a simulated device "
                    "for each, every one in its own process ('smcspo master', 'slave', "
                    "'device master', 'device slave'), linked by signed UDP packets "
                    "on loopback; align, engage, run for --duration seconds, stop them and "
                    "write DIR: log.parquet (the columns of 'smcspo simulate'), "
                    "summary.json, timing.json, events.jsonl.",
        **examples("smcspo teleop examples/free-motion --duration 5 --out runs/teleop",
                   "smcspo teleop examples/free-motion --duration 3 --inject kill-slave@1.5",
                   "smcspo teleop examples/free-motion --duration 60 --console --port 8080",
                   "smcspo teleop examples/free-motion --duration 60 --console --virtual"))
    p.add_argument("scenario")
    p.add_argument("--duration", type=float, default=5.0, help="seconds to run [s]")
    p.add_argument("--out", type=Path, default=Path("teleop-out"), metavar="DIR")
    p.add_argument("--inject", action="append", default=[], metavar="FAULT@T",
                   help="at T seconds: kill-master, kill-slave or kill-device-slave "
                        "(SIGKILL of that process); a fault of the link between the "
                        "stations, which then passes through the console: link-cut, "
                        "loss-burst:S, delay-step:S, replay, forged, malformed; or one "
                        "the slave station injects into itself: nan-measurement (its "
                        "device's angles read NaN), clock-step:S (its clock jumps by S)")
    p.add_argument("--watchdog", type=float, default=0.02, help="watchdog time [s]")
    p.add_argument("--console", action="store_true",
                   help="serve the live operator console on 127.0.0.1:--port while it runs "
                        "(smcspo view's page; a process apart from the parts; "
                        "docs/console.md)")
    p.add_argument("--port", type=int, default=8080, help="the console's port (default 8080)")
    p.add_argument("--virtual", action="store_true",
                   help="with --console: the master device is the virtual master, driven "
                        "by the page's jog sliders (the mouse; docs/console.md)")
    p.add_argument("--realtime", action="store_true",
                   help="ask for SCHED_FIFO (the loops spin before each deadline: on a "
                        "shared machine this takes the CPUs from everything else)")
    p.set_defaults(handler=_main)

    about = ("Configured by the scenario and its [runtime] section (hosts, ports, clock, "
             "watchdog_s, key_file); binds loopback unless --bind is given. Prints "
             "'ready' once its kernels are loaded, then starts at --start-at T0 or at the "
             "'start T0' line read on standard input; writes timing-ROLE.json, "
             "log-ROLE.npy and its events.jsonl lines in DIR.")
    p = sub.add_parser(
        "master", help="run the master station alone (the session's console too)",
        description="Run the master station at the control rate against the master "
                    "device, over signed UDP packets to the slave station. It runs the "
                    "session: asks both stations to align and the slave to engage, "
                    "tells every part to shut down at the end, then waits for the other "
                    "parts' files in DIR and merges the run (log.parquet, summary.json, "
                    "timing.json) as 'smcspo teleop' does. " + about,
        **examples("smcspo master examples/free-motion --duration 10 --out runs/rt",
                   "smcspo master site.toml --bind 10.0.0.1 --key /etc/smcspo/key "
                   "--start-at 1767000000",
                   "smcspo master site.toml --out runs/rt --merge-only"))
    _add_part_options(p, merge=True)
    p.set_defaults(handler=_part_main, role="master")
    p = sub.add_parser(
        "slave", help="run the slave station alone",
        description="Run the slave station at the control rate against the slave device, "
                    "over signed UDP packets to the master station. " + about,
        **examples("smcspo slave examples/free-motion --duration 10 --out runs/rt",
                   "smcspo slave site.toml --bind 10.0.0.2 --key /etc/smcspo/key "
                   "--start-at 1767000000"))
    _add_part_options(p)
    p.set_defaults(handler=_part_main, role="slave")
    p = sub.add_parser(
        "device", help="run a simulated device (master or slave) alone",
        description="Run the simulated master or slave device (the world's kernels paced "
                    "by the clock) for its station. " + about,
        **examples("smcspo device slave examples/free-motion --duration 10 --out runs/rt",
                   "smcspo device master site.toml --start-at 1767000000",
                   "smcspo device master examples/free-motion --virtual --duration 60"))
    p.add_argument("side", choices=("master", "slave"))
    _add_part_options(p)
    p.add_argument("--virtual", action="store_true",
                   help="master only: the virtual master, whose hand follows keyboard "
                        "(arrows, S/W), mouse drags or a gamepad instead of the "
                        "scenario's moves (pygame-ce: pip install 'smcspo[virtual-master]')")
    p.add_argument("--jog", type=int, default=None, metavar="PORT",
                   help=f"with --virtual: take the velocity commands from the live console's "
                        f"page, sent to {LOOPBACK}:PORT, instead of SDL (smcspo teleop "
                        "--console --virtual sets it)")
    p.set_defaults(handler=_part_main, role=None)


def _part_main(a) -> int:
    from smcspo.config.cli import load_with_overrides

    role = a.role or f"device-{a.side}"
    if a.duration is not None:
        if not a.duration > 0:
            raise RuntimeSetupError("--duration: must be > 0 s")
        a.set = [f"duration_s={a.duration!r}", *(a.set or [])]
    sc = load_with_overrides(a.scenario, a)
    if getattr(a, "merge_only", False):
        _print_timing(merge(a.out, sc))
        print(f"wrote {a.out}")
        return 0
    if getattr(a, "virtual", False) and role != "device-master":
        raise RuntimeSetupError("--virtual: only the master device can be virtual "
                                "(smcspo device master --virtual)")
    cfg = part_config(sc, role, out=a.out, bind=a.bind, key_file=a.key,
                      start_at=a.start_at, merge=not getattr(a, "no_merge", True))
    cfg["virtual"] = bool(getattr(a, "virtual", False))
    jog = getattr(a, "jog", None)
    if jog is not None and not (cfg["virtual"] and 1024 <= jog <= 65535):
        raise RuntimeSetupError(f"--jog {jog}: needs --virtual, and a port in 1024..65535")
    cfg["jog"] = jog
    cfg["tap"] = a.tap
    run_part(cfg, sc)
    if role == "master" and cfg["merge"]:
        _print_timing(json.loads((Path(a.out) / "timing.json").read_text()))
        print(f"wrote {a.out}")
    return 0


def _main(a) -> int:
    from smcspo.runtime.system import Injection

    inj = [Injection.parse(s) for s in a.inject]
    for i in inj:
        if i.kind in ("loss-burst", "delay-step") and not i.arg > 0:
            raise RuntimeSetupError(f"--inject {i.kind}: give its duration, "
                                    f"{i.kind}:SECONDS@TIME, SECONDS > 0")
        if i.kind == "clock-step" and not (i.arg != 0 and np.isfinite(i.arg)):
            raise RuntimeSetupError("--inject clock-step: give the step, "
                                    "clock-step:SECONDS@TIME, SECONDS not 0 (either sign)")
        if not i.t >= 0:
            raise RuntimeSetupError(f"--inject {i.kind}: the time must be >= 0 s")
    if not a.duration > 0:
        raise RuntimeSetupError("--duration: must be > 0 s")
    if a.virtual and not a.console:
        raise RuntimeSetupError("--virtual: the virtual master of teleop takes its input "
                                "from the live console: give --console too")
    if a.console and not 1024 <= a.port <= 65535:
        raise RuntimeSetupError(f"--port {a.port}: the console's port must be in 1024..65535")
    timing = teleop(a.scenario, duration_s=a.duration, out=a.out, injections=inj,
                    watchdog_s=a.watchdog, realtime=a.realtime, progress=lambda s: print(s, file=sys.stderr),
                    console_port=a.port if a.console else None, virtual=a.virtual)
    _print_timing(timing)
    print(f"wrote {a.out}")
    return 0


def _print_timing(timing: dict) -> None:
    for role, t in timing.items():
        if t.get("missing"):
            print(f"{role:14s} no timing (killed?)")
            continue
        p, lat = t.get("period_us", {}), t.get("latency_us", {})
        print(f"{role:14s} period p50 {p.get('p50', float('nan')):7.1f} us  p99 "
              f"{p.get('p99', float('nan')):8.1f} us  max {p.get('max', float('nan')):8.1f} us  "
              f"overruns {t['overruns']:5d}/{t['periods']}  latency p50 "
              f"{lat.get('p50', float('nan')):6.1f} us p99 {lat.get('p99', float('nan')):8.1f} us")


