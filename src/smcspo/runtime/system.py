"""The whole teleoperation system in one process on a simulated clock: master device,
master station, the link both ways, slave station, slave device, each behind what the
real runtime puts around it (signed packets, the safety layer, the devices' own
watchdogs), and faults injected at given times.

One period at ``t = k dt``, in the order of the paper's Fig. 5::

    master device  read y_m                        (the world's sensors)
    master         packets from the slave -> Receiver -> MasterGuard -> u_m
                   -> master device; its message sealed -> link to the slave
    slave device   read y_s
    slave          packets from the master -> Receiver -> SlaveGuard -> commands
                   -> slave device; its message sealed -> link to the master
    world          both devices apply what they were written (or their safe state)
                   over the period

With no delay, the slave follows the master's message of the same period and the
master reflects the slave's of the last, as :func:`smcspo.simulate` does; the world is
the same kernels (:mod:`.simworld`), so an engaged run without faults follows the
offline simulation (tests/test_runtime_system.py measures how closely).

Faults (:data:`FAULTS`), from their time on: ``link-cut`` (both directions drop
everything), ``loss-burst:D`` (for ``D`` seconds), ``delay-step:S`` (both directions
``S`` seconds later), ``nan-measurement`` (the slave device reads NaN), ``replay``,
``forged``, ``malformed`` (every packet to the slave replaced by a replay of an older
one, one signed with another key that would move the slave elsewhere, or a cut or
garbled one), ``clock-step:S`` (the slave's clock jumps by ``S``), ``kill-master``,
``kill-slave``, ``kill-device-slave`` (that part stops running, as by ``kill -9``).
"""

from __future__ import annotations

import copy
from collections import deque
from dataclasses import dataclass

import numpy as np

from smcspo.control import MasterStation, SlaveStation
from smcspo.control.compile import as_scenario
from smcspo.paper import N_JOINTS
from smcspo.runtime.devices import MASTER, SLAVE, SimulatedDevice
from smcspo.runtime.records import CONTROL_REQUEST, DEV_FAULT, REQ_ALIGN, REQ_ENGAGE, REQ_STOP
from smcspo.runtime.safety import (
    ALIGNING, ENGAGED, STATE_NAMES, STOPPED, EventLog, MasterGuard, SafetyLimits, SlaveGuard,
)
from smcspo.runtime.simworld import T_TAU_CONTACT, T_TAU_DIST, T_TAU_E, T_TAU_H, SimulatedWorld
from smcspo.runtime.wire import (
    KIND_CONTROL, KIND_MASTER, KIND_SLAVE, SOURCES, Receiver, Sender,
)
from smcspo.sim.params import (
    L_PERT_M, L_PERT_S, L_TAU_CONTACT, L_TAU_DIST, L_TAU_E, L_TAU_E_HAT, L_TAU_H, L_TAU_H_HAT,
    L_THETA_M, L_THETA_S, L_U_M, L_U_S, N_LOG,
)
from smcspo.world.params import X_TH_M, X_TH_S

FAULTS = ("link-cut", "loss-burst", "delay-step", "nan-measurement", "replay", "forged",
          "malformed", "clock-step", "kill-master", "kill-slave", "kill-device-slave")
#: The key of the simulated system's links (the real runtime reads a 0600 file).
TEST_KEY = b"smcspo-simulated-system-key-0123"
FORGER_KEY = b"not-the-key-of-this-system-45678"


class Link:
    """One direction of the network: packets delivered ``delay`` seconds after they
    were sent, in order; cut, lossy, or with every packet replaced (faults)."""

    def __init__(self):
        self.queue: deque = deque()
        self.delay = 0.0
        self.cut = False
        self.loss_until = -np.inf
        self.replace = None  # packet -> packet

    def send(self, packet, now: float) -> None:
        if self.cut or now < self.loss_until:
            return
        p = bytes(packet)
        if self.replace is not None:
            p = self.replace(p)
        self.queue.append((now + self.delay, p))

    def deliver(self, now: float):
        q = self.queue
        while q and q[0][0] <= now + 1e-12:
            yield q.popleft()[1]


@dataclass
class Injection:
    """One fault: its kind, time [s] and argument (seconds for ``loss-burst``,
    ``delay-step``, ``clock-step``)."""

    kind: str
    t: float
    arg: float = 0.0

    @classmethod
    def parse(cls, text: str) -> "Injection":
        """``KIND[:ARG]@T``, as ``smcspo teleop --inject`` takes it."""
        from smcspo.errors import RuntimeSetupError

        what, at, t = text.partition("@")
        kind, _, arg = what.partition(":")
        if kind not in FAULTS or not at:
            raise RuntimeSetupError(f"--inject {text}: expected KIND[:SECONDS]@TIME with KIND "
                                    f"one of {', '.join(FAULTS)}")
        try:
            return cls(kind, float(t), float(arg) if arg else 0.0)
        except ValueError:
            raise RuntimeSetupError(f"--inject {text}: the time and argument are seconds") from None


class System:
    """Both stations, the link and the simulated devices on a simulated clock (module
    docstring). :meth:`run` runs periods; :meth:`restart` starts again from the
    scenario's initial state with the same compiled objects.

    Parameters
    ----------
    scenario : Scenario, str or Path
    limits : SafetyLimits, optional
        Default: :meth:`SafetyLimits.for_scenario`.
    audit : bool
        Check, at every packet the slave accepts, that its payload is one the master
        sealed (:attr:`unauthenticated_applied` counts the ones that are not).
    """

    def __init__(self, scenario, *, limits: SafetyLimits | None = None, audit: bool = True):
        sc = self.scenario = as_scenario(scenario)
        self.limits = limits or SafetyLimits.for_scenario(sc)
        self.world = SimulatedWorld(sc)
        self.dt = self.world.dt
        self.master = MasterStation(sc)
        self.slave = SlaveStation(sc)
        self.audit = audit
        self._control = np.zeros(1, CONTROL_REQUEST)
        self.restart()

    def restart(self, injections=()) -> None:
        """The initial state, with ``injections`` (:class:`Injection`) to come."""
        lim = self.limits
        self.world.reset()
        self.k = 0
        self.events = EventLog()
        self.mdev = SimulatedDevice(MASTER, world=self.world, clock=self._now,
                                    watchdog_s=lim.watchdog_s)
        self.sdev = SimulatedDevice(SLAVE, world=self.world, clock=self._now,
                                    watchdog_s=lim.watchdog_s)
        self.mdev.open()
        self.sdev.open()
        start = self.world.x[X_TH_M:X_TH_M + N_JOINTS].copy()
        self.master.reset(start)
        self.slave.reset(start)
        self.mguard = MasterGuard(self.master, lim, self.events)
        self.sguard = SlaveGuard(self.slave, lim, self.events)
        self.m_tx = Sender(TEST_KEY, source=SOURCES["master"])
        self.s_tx = Sender(TEST_KEY, source=SOURCES["slave"])
        self.forger = Sender(FORGER_KEY, source=SOURCES["master"])
        self.s_rx = Receiver(TEST_KEY, lim.watchdog_s, (KIND_MASTER, KIND_CONTROL),
                             on_reject=self._rejected("slave"))
        self.m_rx = Receiver(TEST_KEY, lim.watchdog_s, (KIND_SLAVE,),
                             on_reject=self._rejected("master"))
        self.to_slave, self.to_master = Link(), Link()
        self.clock_offset = 0.0
        self.alive = {"master": True, "slave": True, "device-slave": True}
        self.nan_measurement = False
        self.pending = sorted(injections, key=lambda i: i.t)
        self.injected: list[Injection] = []
        self.sent_master: dict[int, bytes] = {}
        self.captured: list[bytes] = []
        self.unauthenticated_applied = 0
        self.device_safe_at = np.nan
        self.auto_engage = True
        self._log = np.empty((1024, N_LOG, N_JOINTS))

    def _now(self) -> float:
        return self.k * self.dt

    def _rejected(self, side):
        def report(reason, count, now):
            self.events.write(now, "rejected", side=side, reason=reason, count=count)
        return report

    # ---------------------------------------------------------------- faults
    def _inject(self, f: Injection, t: float) -> None:
        self.events.write(t, "inject", kind=f.kind, arg=f.arg)
        self.injected.append(f)
        links = (self.to_slave, self.to_master)
        if f.kind == "link-cut":
            for link in links:
                link.cut = True
        elif f.kind == "loss-burst":
            for link in links:
                link.loss_until = t + f.arg
        elif f.kind == "delay-step":
            for link in links:
                link.delay += f.arg
        elif f.kind == "nan-measurement":
            self.nan_measurement = True
        elif f.kind == "clock-step":
            self.clock_offset += f.arg
        elif f.kind in ("kill-master", "kill-slave", "kill-device-slave"):
            self.alive[f.kind[5:]] = False
        elif f.kind == "replay":
            old = list(self.captured[-200:])
            it = iter(old[i % len(old)] for i in range(10 ** 9)) if old else None
            self.to_slave.replace = (lambda p: next(it)) if it else (lambda p: p[:10])
        elif f.kind == "forged":
            fake = np.zeros(1, self.master.message.dtype)

            def forge(p):
                fake[:] = self.master.message
                fake["xhat1_m"] += 0.5  # would send the slave half a radian away
                return bytes(self.forger.seal(KIND_MASTER, fake, self._now()))
            self.to_slave.replace = forge
        elif f.kind == "malformed":
            n = [0]

            def garble(p):
                n[0] += 1
                return p[: 5 + n[0] % 40] if n[0] % 2 else p[:1] + b"\x09" + p[2:]
            self.to_slave.replace = garble

    # ---------------------------------------------------------------- one period
    def period(self) -> None:
        t = self.k * self.dt
        while self.pending and self.pending[0].t <= t + 1e-12:
            self._inject(self.pending.pop(0), t)
        lim = self.limits
        if self.alive["master"]:
            y_m, _, _ = self.mdev.read()
            for p in self.to_master.deliver(t):
                self.m_rx.accept(p, t)
            r = self.m_rx
            u = self.mguard.period(t, y_m, r.records[KIND_SLAVE], r.header_seq[KIND_SLAVE],
                                   r.received_at[KIND_SLAVE])
            self.mdev.write(u)
            if self.mguard.state == STOPPED:
                self._control[0]["request"] = REQ_STOP
                self.to_slave.send(self.m_tx.seal(KIND_CONTROL, self._control, t), t)
            else:
                pkt = self.m_tx.seal(KIND_MASTER, self.master.message, t)
                if self.audit:
                    self.sent_master[self.m_tx.seq[KIND_MASTER]] = self.master.message.tobytes()
                    self.captured.append(bytes(pkt))
                self.to_slave.send(pkt, t)
        ts = t + self.clock_offset
        if self.alive["slave"]:
            y_s, t_read, status = self.sdev.read()
            if not self.alive["device-slave"]:
                y_s, t_read = self._frozen
            else:
                self._frozen = (y_s, t_read)
            if self.nan_measurement:
                y_s = y_s.copy()
                y_s[1] = np.nan
            r = self.s_rx
            for p in self.to_slave.deliver(t):
                kind = r.accept(p, ts)
                if kind == KIND_MASTER and self.audit:
                    if self.sent_master.get(r.header_seq[KIND_MASTER]) != r.records[KIND_MASTER].tobytes():
                        self.unauthenticated_applied += 1
                elif kind == KIND_CONTROL:
                    self.sguard.request(int(r.records[KIND_CONTROL][0]["request"]), ts, y_s,
                                        r.records[KIND_MASTER])
            g = self.sguard
            if g.state in (ALIGNING, ENGAGED) and (
                    status & DEV_FAULT or not (0.0 <= ts - t_read - self.clock_offset <= lim.watchdog_s)):
                g.stop(ts, "device silent or faulted")
            cmds, brake = g.period(ts, y_s, r.records[KIND_MASTER], r.header_seq[KIND_MASTER],
                                   r.received_at[KIND_MASTER])
            self.sdev.write(cmds, brake)
            g.status(self.slave.message)
            self.to_master.send(self.s_tx.seal(KIND_SLAVE, self.slave.message, ts), ts)
            self._console(t, ts, y_s)
        # the world: each device applies what it was written, or its safe state
        self.mdev.apply(t)
        if self.alive["device-slave"]:
            self.sdev.apply(t)
            if self.sdev.faulted and np.isnan(self.device_safe_at):
                self.device_safe_at = t
                self.events.write(t, "device", side="slave", state="safe",
                                  reason=self.sdev.fault_reason)
        else:  # a dead device's amplifiers drop to null, its brake falls in
            self.world.actuator[:] = 0.0
            self.sdev._braking(self.world.actuator)
        row = self._log_row(t)
        self.world.step()
        tr = self.world.truth  # the world's torques at t, from its step
        row[L_TAU_H] = tr[T_TAU_H]
        row[L_TAU_E] = tr[T_TAU_E]
        row[L_TAU_CONTACT] = tr[T_TAU_CONTACT]
        row[L_TAU_DIST] = tr[T_TAU_DIST]
        self.k += 1

    def _console(self, t: float, ts: float, y_s) -> None:
        """The operator's console: align after the first period, engage once aligned."""
        if not self.auto_engage:
            return
        if self.k == 1:
            self.mdev.enable()
            self.sdev.enable()
            self.mguard.request(REQ_ALIGN, t, self.mdev.read()[0])
            self.sguard.request(REQ_ALIGN, ts, y_s, self.s_rx.records[KIND_MASTER])
        elif self.sguard.state == ALIGNING and self.sguard.aligned:
            self.sguard.request(REQ_ENGAGE, ts, y_s, self.s_rx.records[KIND_MASTER])

    def _log_row(self, t: float) -> None:
        x = self.world.x
        if self.k >= len(self._log):
            self._log = np.concatenate([self._log, np.empty_like(self._log)])
        row = self._log[self.k]
        row[L_THETA_M] = x[X_TH_M:X_TH_M + N_JOINTS]
        row[L_THETA_S] = x[X_TH_S:X_TH_S + N_JOINTS]
        tel_m = self.master.telemetry[0]
        row[L_TAU_H_HAT] = tel_m["tau_h_hat"]
        row[L_PERT_M] = tel_m["perturbation"]
        row[L_TAU_E_HAT] = self.mguard._fb[0]["tau_e_hat"]
        row[L_PERT_S] = self.slave.telemetry[0]["perturbation"]
        row[L_U_M] = self.mguard.out
        row[L_U_S] = self.slave.commands[0]["u_s"]
        return row

    def run(self, duration_s: float) -> None:
        """Run ``duration_s`` seconds of periods."""
        for _ in range(int(round(duration_s / self.dt))):
            self.period()

    def result(self):
        """The log as a :class:`smcspo.sim.result.Result` (the columns of ``simulate``)."""
        from smcspo.sim.result import Result

        log = self.log
        return Result(scenario=self.scenario, time=np.arange(len(log)) * self.dt, log=log,
                      wall_time_s=0.0)

    def inject(self, injection: Injection) -> None:
        """A fault to come (or now, at the next period, if its time has passed)."""
        self.pending = sorted([*self.pending, injection], key=lambda i: i.t)

    def run_until(self, t: float) -> None:
        """Run periods until the next one starts at or after ``t`` [s]."""
        while self.k * self.dt < t - 1e-12:
            self.period()

    # ------------------------------------------------------------ snapshots
    def _parts(self):
        return (self, self.world, self.master, self.slave, self.mguard, self.sguard,
                self.mdev, self.sdev, self.m_tx, self.s_tx, self.forger, self.s_rx,
                self.m_rx, self.to_slave, self.to_master)

    def snapshot(self) -> list:
        """The state of every part (arrays copied), for :meth:`restore`: the fault
        campaigns run each injection from a snapshot of one fault-free run. The log
        before the snapshot is not kept (rows from then on are written again)."""
        return [_save(p) for p in self._parts()] + [len(self.events.events)]

    def restore(self, snap) -> None:
        for p, s in zip(self._parts(), snap):
            _load(p, s)
        del self.events.events[snap[-1]:]

    @property
    def log(self) -> np.ndarray:
        """``(k, N_LOG, 3)``: the periods run so far, :data:`smcspo.sim.params.LOG_SIGNALS`."""
        return self._log[:self.k]

    def state_names(self) -> dict[str, str]:
        return {"master": STATE_NAMES[self.mguard.state], "slave": STATE_NAMES[self.sguard.state]}


def simulate_safely(scenario, *, injections=(), limits: SafetyLimits | None = None):
    """``smcspo simulate --safety``: the scenario run offline, in simulated time, under
    the runtime's safety layer: :class:`System` (the stations, their guards' state
    machine, watchdogs and limits on every period, signed packets, the simulated
    devices), aligned and engaged by its console, with ``injections`` (:class:`Injection`)
    at their times; the watchdog is ``runtime.watchdog_s`` when the scenario has a
    ``[runtime]`` section. Returns ``(result, system)``: the log as
    :func:`smcspo.simulate`'s :class:`~smcspo.sim.result.Result`, and the system, whose
    ``events.events`` are the state changes, faults and refusals."""
    sc = as_scenario(scenario)
    if limits is None:
        kw = {"watchdog_s": sc.runtime.watchdog_s} if sc.runtime is not None else {}
        limits = SafetyLimits.for_scenario(sc, **kw)
    system = System(sc, limits=limits)
    system.restart(injections)
    system.run(sc.duration_s)
    return system.result(), system


#: Attributes a snapshot leaves alone: the compiled parameters (read-only) and the log.
_UNSAVED = frozenset({"params", "_log"})
_PLAIN = (int, float, bool, str, type(None), np.generic)


def _save(obj) -> dict:
    """A part's state: its arrays copied, its dicts of arrays and of numbers, its lists
    and plain values; references to other parts (stations, the world, callables,
    buffers' views) are not state and are left alone."""
    out = {}
    for k, v in vars(obj).items():
        if k in _UNSAVED:
            continue
        if isinstance(v, np.ndarray):
            out[k] = v.copy()
        elif isinstance(v, dict) and all(
                isinstance(vv, (*_PLAIN, bytes)) or (isinstance(vv, np.ndarray) and vv.base is None)
                for vv in v.values()):  # views of buffers are no state
            out[k] = {kk: vv.copy() if isinstance(vv, np.ndarray) else vv for kk, vv in v.items()}
        elif isinstance(v, (list, deque)):
            out[k] = copy.copy(v)
        elif isinstance(v, _PLAIN):
            out[k] = v
    return out


def _load(obj, saved: dict) -> None:
    """Put a :func:`_save` state back, arrays in place (views of them stay valid)."""
    for k, v in saved.items():
        if isinstance(v, np.ndarray):
            getattr(obj, k)[...] = v
        elif isinstance(v, dict):
            cur = getattr(obj, k)
            for kk in [kk for kk in cur if kk not in v and not isinstance(cur[kk], np.ndarray)]:
                del cur[kk]
            for kk, vv in v.items():
                if isinstance(vv, np.ndarray):
                    cur[kk][...] = vv
                else:
                    cur[kk] = vv
        elif isinstance(v, (list, deque)):
            setattr(obj, k, copy.copy(v))
        else:
            setattr(obj, k, v)


def run_safety_cli(sc, out, args) -> int:
    """``smcspo simulate --safety [--inject FAULT@T ...]``: :func:`simulate_safely`, its
    run written as ``simulate`` writes one, and its events as ``events.jsonl``."""
    import json
    import sys

    from smcspo.io import OutputFolder, write_run

    injections = [Injection.parse(s) for s in args.inject]
    with OutputFolder(out) as tmp:
        print(f"simulating {sc.name!r} under the safety layer: {sc.duration_s:g} s at "
              f"{sc.control_rate_hz:g} Hz in simulated time ...", file=sys.stderr)
        result, system = simulate_safely(sc, injections=injections)
        write_run(result, tmp, csv=args.csv, figures=not args.no_figures)
        with open(tmp / "events.jsonl", "w", encoding="utf-8") as f:
            for e in system.events.events:
                f.write(json.dumps(e) + "\n")
    names = system.state_names()
    print(f"  ended: master {names['master']}, slave {names['slave']}"
          + (f" (stopped at {system.sguard.stopped_at:.3f} s: {system.sguard.stop_reason})"
             if system.sguard.state == STOPPED else ""), file=sys.stderr)
    print(f"wrote {out}/", file=sys.stderr)
    return 0
