"""The device interface the stations drive, the simulated devices, and the contract
checker any implementation can be run against (``smcspo device-check MODULE:CLASS``).

A device is the station's hardware: the master's haptic device (encoders, motors) or
the slave's machine (encoders, the base motor, the valve amplifiers). Its contract:

- ``open()``; ``close()``.
- ``read() -> (angles, timestamp, status)``: the measured angles [rad] (3,), the
  time of the sample [s] on the runtime's clock, status bits
  (:data:`~smcspo.runtime.records.DEV_DISABLED`, ``DEV_STALE`` when the sample is not
  newer than the last one read, ``DEV_FAULT`` once the device's own protection acted).
- ``write(commands, brake=False)``: the commands of the next period (master: motor
  torques [N m]; slave: the station's actuator commands, :data:`SLAVE_COMMANDS`
  ``actuator``); ``brake`` applies the brake. A command that is not finite is never
  applied: the device goes to its safe state and reports ``DEV_FAULT``.
- ``enable()``, ``disable()``: a disabled device applies its safe state (no motor
  torque, valves at null, brake on) whatever it is written.
- Its own watchdog: written nothing for ``watchdog_s``, it applies its safe state
  and reports ``DEV_FAULT`` (a station that died cannot leave its device driving).

:func:`check_device` checks these on any implementation.
"""

from __future__ import annotations

import importlib
import time
from typing import Callable

import numpy as np

from smcspo.errors import RuntimeSetupError
from smcspo.paper import N_JOINTS
from smcspo.runtime.records import DEV_DISABLED, DEV_FAULT, DEV_OK, DEV_STALE

MASTER, SLAVE = "master", "slave"


class Device:
    """The interface (module docstring); subclasses implement every method.

    ``period_s`` is the rate the device is meant to be read at [s]."""

    period_s: float = 1e-3

    def open(self) -> None:
        raise NotImplementedError

    def read(self) -> tuple[np.ndarray, float, int]:
        raise NotImplementedError

    def write(self, commands, brake: bool = False) -> None:
        raise NotImplementedError

    def enable(self) -> None:
        raise NotImplementedError

    def disable(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class SimulatedDevice(Device):
    """One side of a scenario's simulated world as a device (:mod:`.simworld`).

    With its own world (the default) :meth:`read` advances the world to the clock's
    time by whole periods, the last commands held; given a shared ``world``, the
    caller steps it (:class:`smcspo.runtime.system.System` does, in simulated time).

    The safe state: the master's motors off; the slave's valves at null (0 V: the
    simulated valve has no offset) and the brake on, which the simulation makes a
    viscous torque ``-brake_gain om`` on each joint the station drives by torque (all
    three on the identified slave, the base on the hydraulic slave), with the gain
    at half of what a period's explicit step can take.

    Parameters
    ----------
    side : "master" or "slave"
    scenario : Scenario, str or Path, optional
        The scenario (default ``examples/free-motion``) when the device has its own world.
    world : SimulatedWorld, optional
        A world shared with the other side's device.
    clock : callable, optional
        The runtime's clock [s] (default: ``time.monotonic`` from when the device was
        opened).
    watchdog_s : float
        The device's own watchdog.
    """

    def __init__(self, side: str = SLAVE, scenario=None, *, world=None,
                 clock: Callable[[], float] | None = None, watchdog_s: float = 0.02):
        if side not in (MASTER, SLAVE):
            raise ValueError(f"side: expected 'master' or 'slave', got {side!r}")
        self.side = side
        self._scenario = scenario if scenario is not None else "examples/free-motion"
        self.world = world
        self._owns = world is None
        self._clock = clock
        self.watchdog_s = float(watchdog_s)
        self.enabled = False
        self.faulted = False
        #: Why the device is in its safe state ("" while it is not faulted).
        self.fault_reason = ""
        self.brake = True
        self.commands = np.zeros(N_JOINTS)
        self._last_write = -np.inf
        self._last_read_t = -np.inf
        self.is_open = False

    def open(self) -> None:
        from smcspo.runtime.simworld import SimulatedWorld

        if self.world is None:
            self.world = SimulatedWorld(self._scenario)
        w = self.world
        self.period_s = w.dt
        if self._clock is None:
            t0 = time.monotonic()
            self._clock = lambda: time.monotonic() - t0
        J = w.compiled.world.P["J_s"] if self.side == SLAVE else w.compiled.world.P["J_m"]
        self.brake_gain = 0.5 * J / w.dt
        self._torque_joint = np.ones(N_JOINTS, bool)
        if self.side == SLAVE and w.hydraulic:
            self._torque_joint[1:] = False
        self.is_open = True

    def now(self) -> float:
        return self._clock()

    def enable(self) -> None:
        self.enabled = True
        self.faulted = False
        self.fault_reason = ""
        self._last_write = self.now()

    def disable(self) -> None:
        self.enabled = False

    def write(self, commands, brake: bool = False) -> None:
        c = np.asarray(commands, dtype=np.float64)
        if c.shape != (N_JOINTS,) or not np.isfinite(c).all():
            self.faulted = True  # never applied
            self.fault_reason = "command refused (not finite or not 3 values)"
            return
        self.commands[:] = c
        self.brake = bool(brake)
        self._last_write = self.now()

    def safe(self, now: float) -> bool:
        """Whether the device is in its safe state now (disabled, faulted, or its
        watchdog expired, which latches a fault until :meth:`enable`)."""
        if self.enabled and not self.faulted and now - self._last_write > self.watchdog_s:
            self.faulted = True
            self.fault_reason = "station silent (watchdog)"
        return not self.enabled or self.faulted

    def apply(self, now: float) -> None:
        """Put what the device applies over the next period into the world's commands."""
        w = self.world
        out = w.u_m if self.side == MASTER else w.actuator
        if self.safe(now):
            out[:] = 0.0
            if self.side == SLAVE:
                self._braking(out)
            return
        out[:] = self.commands
        if self.side == SLAVE and self.brake:
            out[:] = 0.0
            self._braking(out)

    def _braking(self, out) -> None:
        om = self.world.x[9:12]
        out[self._torque_joint] = -self.brake_gain[self._torque_joint] * om[self._torque_joint]

    def read(self):
        now = self.now()
        w = self.world
        if self._owns:
            while w.t + w.dt <= now + 1e-9:
                self.apply(w.t)
                w.step()
        y = w.measure()[0 if self.side == MASTER else 1]
        t = w.t
        status = DEV_OK
        if self.safe(now):
            status |= DEV_DISABLED if not self.enabled else 0
            status |= DEV_FAULT if self.faulted else 0
        if not t > self._last_read_t:
            status |= DEV_STALE
        self._last_read_t = t
        return y.copy(), t, status

    def close(self) -> None:
        self.enabled = False
        self.is_open = False


class SimulatedMasterDevice(SimulatedDevice):
    """:class:`SimulatedDevice` of the master side."""

    def __init__(self, scenario=None, **kw):
        super().__init__(MASTER, scenario, **kw)


class SimulatedSlaveDevice(SimulatedDevice):
    """:class:`SimulatedDevice` of the slave side."""

    def __init__(self, scenario=None, **kw):
        super().__init__(SLAVE, scenario, **kw)


# ------------------------------------------------------------------ the contract

def check_device(device: Device, *, sleep: Callable[[float], None] = time.sleep,
                 periods: int = 200) -> list[tuple[str, bool, str]]:
    """Run ``device`` through the contract (module docstring); returns ``(check, passed,
    detail)`` rows. ``sleep`` waits a period between reads (the wall clock by default;
    a simulated clock's advance in the tests). The device is opened, driven with zero
    commands, one NaN command, a stale read and after disable, and closed."""
    rows: list[tuple[str, bool, str]] = []

    def check(name, ok, detail=""):
        rows.append((name, bool(ok), detail))

    device.open()
    try:
        period = float(device.period_s)
        y, t, status = device.read()
        y = np.asarray(y)
        check("read shape", y.shape == (N_JOINTS,), f"{y.shape}")
        check("read finite", np.isfinite(y).all(), f"{y}")
        check("disabled before enable", status & DEV_DISABLED, f"status {status}")
        device.enable()
        ts, statuses, ys = [], [], []
        for _ in range(periods):
            device.write(np.zeros(N_JOINTS))
            sleep(period)
            y, t, status = device.read()
            ts.append(t)
            statuses.append(status)
            ys.append(np.asarray(y, float).copy())
        d = np.diff(ts)
        check("timestamps increase", (d > 0).all(), f"min step {d.min():.3g} s")
        med = float(np.median(d))
        check("rate", abs(med - period) <= 0.2 * period,
              f"median period {med * 1e3:.3f} ms, nominal {period * 1e3:.3f} ms; "
              f"p99 {np.percentile(d, 99) * 1e3:.3f} ms")
        check("status ok when enabled and written", all(s == DEV_OK for s in statuses),
              f"{sorted(set(statuses))}")
        _, t1, _ = device.read()
        y2, t2, s2 = device.read()  # at once: nothing newer to report
        check("stale read flagged", (s2 & DEV_STALE) or t2 > t1, f"status {s2}")
        y0 = np.asarray(y2, float).copy()
        device.write(np.array([np.nan, 0.0, 0.0]))
        for _ in range(20):
            sleep(period)
            y, t, status = device.read()
        check("NaN command refused", status & DEV_FAULT, f"status {status}")
        device.enable()
        device.disable()
        for _ in range(20):
            device.write(np.full(N_JOINTS, 1e3))
            sleep(period)
            y, t, status = device.read()
        check("disabled after disable", status & DEV_DISABLED, f"status {status}")
        moved = float(np.abs(np.asarray(y, float) - y0).max())
        check("no motion from commands while disabled", moved < 0.05,
              f"moved {np.degrees(moved):.3f} deg")
        device.enable()
        for _ in range(int(np.ceil(0.05 / period))):  # write nothing for 50 ms
            sleep(period)
            y, t, status = device.read()
        check("own watchdog", status & DEV_FAULT, f"status {status} after 50 ms unwritten")
    finally:
        device.disable()
        device.close()
    return rows


def load_device(spec: str, **kwargs) -> Device:
    """The device ``MODULE:CLASS`` made with ``kwargs``."""
    mod, _, cls = spec.partition(":")
    if not mod or not cls:
        raise RuntimeSetupError(f"{spec}: expected MODULE:CLASS, e.g. "
                                "smcspo.runtime.devices:SimulatedSlaveDevice")
    try:
        obj = getattr(importlib.import_module(mod), cls)
    except (ImportError, AttributeError) as e:
        raise RuntimeSetupError(f"{spec}: cannot load it ({e})") from None
    try:
        return obj(**kwargs)
    except TypeError as e:
        raise RuntimeSetupError(f"{spec}: cannot make one ({e})") from None


def add_cli(sub) -> None:
    from smcspo.cli import examples

    p = sub.add_parser(
        "device-check", help="check a device implementation against the device contract",
        description="Open the device MODULE:CLASS (made with no arguments, or the --arg "
                    "ones), read it at its rate on the wall clock, write it zeros, a NaN, "
                    "nothing for 50 ms, and commands after disable, and report each check "
                    "of the contract (docs/devices.md). Exit 1 if one fails.",
        **examples("smcspo device-check smcspo.runtime.devices:SimulatedSlaveDevice",
                   "smcspo device-check mydriver:ValveCard --arg port=/dev/ttyUSB0"))
    p.add_argument("device", metavar="MODULE:CLASS")
    p.add_argument("--arg", action="append", default=[], metavar="KEY=VALUE",
                   help="a keyword argument of the class (repeatable)")
    p.add_argument("--periods", type=int, default=200, help="periods read for the rate check")
    p.set_defaults(handler=_main)


def _main(a) -> int:
    kw = {}
    for item in a.arg:
        k, sep, v = item.partition("=")
        if not sep:
            raise RuntimeSetupError(f"--arg {item}: expected KEY=VALUE")
        kw[k] = v
    rows = check_device(load_device(a.device, **kw), periods=a.periods)
    for name, ok, detail in rows:
        print(f"{'ok  ' if ok else 'FAIL'}  {name:42s} {detail}")
    return 0 if all(ok for _, ok, _ in rows) else 1
