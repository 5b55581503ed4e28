"""The engine: fixed-rate control, the world between samples, deterministic for a given
seed.

:func:`simulate` runs a whole scenario through :func:`smcspo.sim.loop.run`;
:class:`Stepper` calls the very same composition (:func:`smcspo.sim.loop.step_period`)
one period at a time, for a real-time loop or an interactive session.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from smcspo._kernel_cache import entry_point, prepare
from smcspo.config import Scenario
from smcspo.control.compile import as_scenario
from smcspo.control.slave import first_message
from smcspo.sim.compile import Compiled, compile_scenario
from smcspo.sim.loop import period_buffers, period_scratch, run, run_reduced, step_period
from smcspo.paper import CYLINDER_JOINTS, JOINTS, N_JOINTS
from smcspo.sim.channel import link_bytes
from smcspo.sim.params import (
    CHANNEL_LOG_SIGNALS, HYDRAULIC_LOG_SIGNALS, LOG_SIGNALS, N_LOG, N_LOG_HYDRAULIC,
    N_LOG_PRESSURE, PRESSURE_LOG_SIGNALS, SLAVE_HYDRAULIC, SLOT_HYDRAULIC,
    SLOT_MASTER_OBSERVER, SLOT_SLAVE_OBSERVER, STATE_SIGNALS, layout_rows, log_layout,
)
from smcspo.world.hydraulics import Z_CYL, Z_P1, Z_P2, Z_PS, Z_VV, Z_XV
from smcspo.world.params import (
    I_ACCEPTED, I_REJECTED, N_X, X_OM_M, X_OM_S, X_TH_M, X_TH_S, X_Z,
)


def log_rows(compiled: Compiled) -> int:
    """Rows of the log per period: the hydraulic slave logs its pressures, spools and
    valve commands too (and, with pressure transducers, the pressure-derived reaction
    torque), a non-ideal channel its energies last."""
    return layout_rows(compiled.slave_model == SLAVE_HYDRAULIC, compiled.link is not None,
                       compiled.pressure)


def signal_names(hydraulic: bool, channel: bool, pressure: bool = False) -> tuple[str, ...]:
    """The names of a log's rows: :data:`smcspo.sim.params.LOG_SIGNALS`, then
    ``HYDRAULIC_LOG_SIGNALS`` on the hydraulic slave (and ``PRESSURE_LOG_SIGNALS`` with
    pressure transducers), then ``CHANNEL_LOG_SIGNALS`` with a ``[channel]`` section."""
    return (LOG_SIGNALS + (HYDRAULIC_LOG_SIGNALS if hydraulic else ())
            + (PRESSURE_LOG_SIGNALS if pressure else ())
            + (CHANNEL_LOG_SIGNALS if channel else ()))


@dataclass(frozen=True)
class Divergence:
    """Where a run left the physical range: time [s] (the end of the period in which it
    did), joint name (``""`` for the hydraulic supply, which belongs to no joint), the
    signal (:func:`diagnose`: the first non-finite one in the loop's data-flow order),
    and whether it went non-finite (else it left its physical bounds)."""

    time_s: float
    joint: str
    signal: str
    non_finite: bool = False

    @classmethod
    def from_status(cls, status: int, time_s: float) -> "Divergence":
        """The state the period's check named (``1 + 3 * slot + joint``)."""
        slot, joint = divmod(status - 1, N_JOINTS)
        if slot == SLOT_HYDRAULIC and joint == 0:  # the supply, not the (electric) base
            return cls(time_s, "", SUPPLY_SIGNAL)
        return cls(time_s, JOINTS[joint], STATE_SIGNALS[slot])

    def to_dict(self) -> dict[str, Any]:
        return {"time_s": self.time_s, "joint": self.joint, "signal": self.signal,
                "non_finite": self.non_finite}

    def __str__(self) -> str:
        what = f"{self.signal} of joint {self.joint}" if self.joint else f"the {self.signal}"
        how = "went non-finite" if self.non_finite else "left its physical bounds"
        return f"simulation diverged at t = {self.time_s:.3f} s: {what} {how}"


#: The signal a divergence of the hydraulic supply names (it has no joint).
SUPPLY_SIGNAL = "hydraulic supply pressure"
#: The period's signals in the loop's data-flow order: the world's at the period's start
#: (log rows), then the master station (its observer's state, then its log rows), then
#: the slave station's; ``None`` marks the observer's state.
_WORLD_ROWS = ("theta_m", "theta_s", "tau_h", "tau_e")
_MASTER_ROWS = ("perturbation_m", "tau_h_hat", "u_m")
_SLAVE_ROWS = ("perturbation_s", "tau_e_hat", "u_s")
#: The hydraulic slave's states after the period, causes before effects: the supply,
#: then per cylinder its spool and chambers (``x[X_Z + Z_CYL * cylinder + i]``).
_CYLINDER_STATES = ((Z_XV, "spool position"), (Z_VV, "spool velocity"),
                    (Z_P1, "chamber pressure p1"), (Z_P2, "chamber pressure p2"))


def row_is_finite(row: np.ndarray) -> bool:
    """Whether a log row ``(signal, joint)`` holds data: every value finite, the NaN the
    hydraulic rows give the base (it has no cylinder) aside."""
    if not np.isfinite(row[:N_LOG]).all():
        return False
    hydraulic, pressure, _ = log_layout(row.shape[0])
    end = N_LOG_PRESSURE if pressure else N_LOG_HYDRAULIC if hydraulic else N_LOG
    return bool(np.isfinite(row[N_LOG:end, 1:]).all() and np.isfinite(row[end:]).all())


def diagnose(status: int, time_s: float, row: np.ndarray, x: np.ndarray,
             obs_m: np.ndarray, obs_s: np.ndarray) -> Divergence:
    """The signal that went non-finite first in the period that ended with ``status``
    (after the fact, nothing added to the loop): in data-flow order the period's log
    ``row`` for the world at its start, the master station (its observer's state, then
    its outputs), the slave station likewise, then the world's states after the period,
    causes before effects (supply, spools and chambers, rates, angles). With everything finite, the state that
    left its bounds, as the period's check (:func:`smcspo.sim.loop.check_state`) named it."""
    stages = ((None, _WORLD_ROWS), ((obs_m, STATE_SIGNALS[SLOT_MASTER_OBSERVER]), _MASTER_ROWS),
              ((obs_s, STATE_SIGNALS[SLOT_SLAVE_OBSERVER]), _SLAVE_ROWS))
    for observer, names in stages:
        if observer is not None:  # updated in the station's step, before its outputs
            bad = ~np.isfinite(observer[0]).all(axis=1)
            if bad.any():
                return Divergence(time_s, JOINTS[int(np.argmax(bad))], observer[1], True)
        for name in names:
            bad = ~np.isfinite(row[LOG_SIGNALS.index(name)])
            if bad.any():
                return Divergence(time_s, JOINTS[int(np.argmax(bad))], name, True)
    if x.shape[0] > N_X:  # the hydraulic slave's rows
        for name in HYDRAULIC_LOG_SIGNALS:
            bad = ~np.isfinite(row[N_LOG + HYDRAULIC_LOG_SIGNALS.index(name), 1:])
            if bad.any():
                return Divergence(time_s, CYLINDER_JOINTS[int(np.argmax(bad))], name, True)
    if x.shape[0] > N_X:
        if not np.isfinite(x[X_Z + Z_PS]):
            return Divergence(time_s, "", SUPPLY_SIGNAL, True)
        for c, joint in enumerate(CYLINDER_JOINTS):
            for i, name in _CYLINDER_STATES:
                if not np.isfinite(x[X_Z + Z_CYL * c + i]):
                    return Divergence(time_s, joint, name, True)
    for start, name in ((X_OM_M, "omega_m"), (X_OM_S, "omega_s"), (X_TH_M, "theta_m"),
                        (X_TH_S, "theta_s")):
        bad = ~np.isfinite(x[start:start + N_JOINTS])
        if bad.any():
            return Divergence(time_s, JOINTS[int(np.argmax(bad))], name, True)
    return Divergence.from_status(status, time_s)


# ------------------------------------------------------------------ memory

#: Bytes per float.
_F8 = 8


def run_bytes(sc) -> dict[str, int]:
    """What :func:`simulate` allocates for a scenario's arrays, by part [bytes], before
    anything is allocated: the log (``N_LOG`` or ``N_LOG_HYDRAULIC`` signals, and
    ``N_LOG_CHANNEL`` with a ``[channel]``, x 3 joints per period), the sensors' noise
    draws (6 or 12 per period when the sensors are noisy,
    :func:`smcspo.world.compile.noise_columns`) and the channel's delays and losses
    (:func:`smcspo.sim.channel.link_bytes`).
    ``Result.to_pandas()``/``columns()`` need about as much again as the log."""
    from smcspo.world.compile import noise_columns

    n = int(round(sc.duration_s * sc.control_rate_hz))
    from smcspo.sim.compile import has_transducers

    rows = layout_rows(sc.slave.model == "hydraulic", sc.channel is not None,
                       has_transducers(sc))
    return {"log": n * rows * N_JOINTS * _F8, "noise": n * noise_columns(sc) * _F8,
            "channel": link_bytes(sc)}


def available_memory() -> int | None:
    """Memory this process can still take [bytes]: ``MemAvailable`` of /proc/meminfo
    (Linux), else the physical memory; None where neither is known."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (OSError, ValueError, AttributeError):
        return None


def size_text(n: float) -> str:
    """Bytes as ``21.8 TiB``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return f"{n:.3g} PiB"  # pragma: no cover


def check_memory(sc, need: int, *, what: str, available: int | None = None) -> None:
    """Refuse a run whose arrays (``need`` bytes) do not fit in the memory available,
    naming ``duration_s`` and ``control_rate_hz``, the estimate and what is free."""
    free = available_memory() if available is None else available
    if free is None or need <= free:
        return
    from smcspo.errors import ScenarioError

    periods = int(round(sc.duration_s * sc.control_rate_hz))
    raise ScenarioError(sc.source_file, "duration_s",
                        f"duration_s = {sc.duration_s:g} s at control_rate_hz = "
                        f"{sc.control_rate_hz:g} is {periods:,} periods: {what} needs "
                        f"{size_text(need)}, more than the {size_text(free)} of memory "
                        "available; shorten the run or lower the rate (smcspo simulate "
                        "streams a long run's log to disk)")


class _RunState:
    """The mutable arrays of one run, fresh copies of a :class:`Compiled`'s initial
    state: world ``x`` and ``integ``, the stations' states, the channel (holding the
    slave's first message; a non-ideal one's ``link`` holding it and the master's at
    rest) and the period's signals."""

    def __init__(self, compiled: Compiled):
        w = compiled.world
        self.x = w.x0.copy()
        self.integ = w.integ0.copy()
        self.master = compiled.master0.copy()
        self.slave = compiled.slave0.copy()
        self.io, self.channel = period_buffers()
        first_message(compiled.slave, self.slave, self.io["commands"], 0.0,
                      self.channel["master_received"])
        self.link = None
        if compiled.link is not None:
            self.link = compiled.link.fresh()
            ch, held = self.channel, self.link.state
            held["held_sm"]["msg"] = ch["master_received"]
            ch["slave_sent"] = ch["master_received"]  # the force at the slave's port
            ch["slave_received"] = held["held_ms"]["msg"]
            self.link = tuple(self.link)

    def diverged(self, status: int, done: int, dt: float,
                 last_row: np.ndarray) -> tuple[Divergence, int]:
        """The divergence of a run whose kernel stopped with ``status`` after ``done``
        periods (:func:`diagnose`), and the periods to keep in the log: the last one only
        if its row holds data (:func:`row_is_finite`; a NaN command is not logged)."""
        d = diagnose(status, done * dt, last_row, self.x, self.master["obs"][0],
                     self.slave["obs"][0])
        return d, done if row_is_finite(last_row) else done - 1

    def arrays(self, compiled: Compiled) -> tuple:
        """The kernel's arguments up to the channel, in :func:`smcspo.sim.loop.run`'s order."""
        w = compiled.world
        return (w.P, w.cyl, w.sup, w.knot_t, w.knot_q, w.knot_n, w.knot_kind, w.obstacles,
                w.disturbances, compiled.master, compiled.slave, self.x, self.integ, self.master,
                self.slave, self.channel, self.link)


def _kind(kernel: str, compiled: Compiled) -> str:
    """The key of a kernel's compile-time estimate: its name, the slave model, and
    whether the channel is non-ideal."""
    model = "hydraulic" if compiled.slave_model == SLAVE_HYDRAULIC else "identified"
    return f"{kernel}:{model}" + (":channel" if compiled.link is not None else "")


def simulate(scenario: Scenario | str | Path, *, overrides: Mapping[str, Any] | None = None,
             progress: Callable[[str], None] | None = None):
    """Simulate a scenario (a :class:`Scenario`, a file path or a built-in name).

    Returns a :class:`smcspo.sim.result.Result`; a run that diverges is returned too,
    truncated at the period where it left the physical range, with
    ``result.divergence`` set (:func:`diagnose`). That period's row is kept only if it
    holds data (:func:`row_is_finite`): a command gone NaN in it is not logged. The
    kernel is compiled (or loaded from Numba's cache) before the run:
    ``result.wall_time_s`` is the run's alone, ``result.compile_time_s`` the compile's.
    ``progress`` (e.g. ``print``) is told when a compile is about to start, with its
    expected length.

    The log is held in memory: a run whose log and noise draws (:func:`run_bytes`) do
    not fit in the memory available is refused before anything is allocated
    (:func:`check_memory`); ``smcspo simulate`` streams long runs to disk instead
    (:func:`smcspo.sim.stream.stream_run`).
    """
    from smcspo.sim.result import Result

    sc = as_scenario(scenario, overrides)
    check_memory(sc, sum(run_bytes(sc).values()), what="the run's log and noise draws")
    compiled = compile_scenario(sc)
    log = np.empty((compiled.n_steps, log_rows(compiled), N_JOINTS))
    s = _RunState(compiled)
    args = (*s.arrays(compiled), compiled.dt, compiled.nsub, compiled.tol, compiled.n_steps,
            compiled.world.noise, log, s.io)
    compile_s, compiled_now = prepare(run, args, _kind("run", compiled), progress)
    t0 = time.perf_counter()
    done, status = run(*args)
    wall = time.perf_counter() - t0
    divergence = None
    if status:
        divergence, done = s.diverged(status, done, compiled.dt, log[done - 1])
    return Result(scenario=sc, time=np.arange(done) * compiled.dt, log=log[:done],
                  wall_time_s=wall, divergence=divergence,
                  plant_steps=((int(s.integ[I_ACCEPTED]), int(s.integ[I_REJECTED]))
                               if compiled.tol > 0.0 else None),
                  compile_time_s=compile_s, compiled=compiled_now)


def simulate_summary(scenario: Scenario | str | Path, *,
                     overrides: Mapping[str, Any] | None = None,
                     operator_still: bool | None = None,
                     compiled: Compiled | None = None) -> dict[str, Any]:
    """``simulate(scenario).summary()`` without the log: the kernel adds each period's
    row to the summary's accumulators as it goes (:func:`smcspo.sim.loop.run_reduced`),
    the sweeps' fast path. The summary is that of :func:`simulate`'s result, number for
    number (the same reductions in the same order), ``wall_time_s`` (the kernel's)
    aside; a run that diverges is summarised over the periods :func:`simulate` keeps.

    ``operator_still``: :func:`smcspo.analysis.summary.operator_still` of the run's
    final window, when the caller knows it (a sweep whose varied fields leave the
    operator and the injected torques alone computes it once); None: computed here.
    ``compiled``: the scenario's :func:`~smcspo.sim.compile.compile_scenario`, when
    the caller has it (a sweep run compiled from an earlier run's arrays,
    :func:`~smcspo.sim.compile.compile_mismatched`); None: compiled here.
    Memory is a few rows, whatever the duration.
    """
    from smcspo.analysis.summary import Metrics, run_summary

    sc = as_scenario(scenario, overrides)
    if compiled is None:
        compiled = compile_scenario(sc)
    metrics = Metrics(sc, hydraulic=compiled.slave_model == SLAVE_HYDRAULIC)
    row = np.empty((log_rows(compiled), N_JOINTS))
    s = _RunState(compiled)
    stage, work = period_scratch(compiled.nsub, s.x.shape[0])
    args = (*s.arrays(compiled), compiled.dt, compiled.nsub, compiled.tol, compiled.n_steps,
            compiled.world.noise, row, stage, work, s.io, *metrics.kernel_arrays())
    prepare(run_reduced, args, _kind("run_reduced", compiled))
    t0 = time.perf_counter()
    done, status = run_reduced(*args)
    wall = time.perf_counter() - t0
    divergence = None
    metrics.n = done
    if status:
        metrics.n = done - 1
        divergence, done = s.diverged(status, done, compiled.dt, row)
        if done > metrics.n:
            metrics.add(row[None])
    return run_summary(metrics, sc, periods=done, wall_time_s=wall, divergence=divergence,
                       plant_steps=((int(s.integ[I_ACCEPTED]), int(s.integ[I_REJECTED]))
                                    if compiled.tol > 0.0 else None),
                       operator_still=operator_still)


class Stepper:
    """One control period of both stations and the world at a time, from Python.

    ``step()`` advances the loop by one period and returns the logged signals at the
    period's start (an ``(N_LOG, 3)`` view, :data:`smcspo.sim.params.LOG_SIGNALS`;
    ``(N_LOG_HYDRAULIC, 3)`` on the hydraulic slave), the fast path;
    ``step_named()`` returns the same signals by name. ``step(y)`` takes the period's
    measurements from outside: ``y`` of shape (2, 3), the master's and the slave's
    angles [rad], which the stations then see in place of the simulated sensors' (the
    world is still simulated and advanced).

    Public state, updated in place (assigning ``x`` copies into it; replace the other
    arrays' values with ``a[...] = ...``): ``x`` (world, :mod:`smcspo.world.params`),
    ``master_state`` and
    ``slave_state`` (one-element ``MASTER_STATE``, ``SLAVE_STATE`` record arrays), the
    channel ``channel`` and the period's signals ``signals`` (``PERIOD_SIGNALS``).
    Past the scenario's duration the sensor noise draws start again from the first
    period's; :attr:`t` keeps counting.
    """

    def __init__(self, scenario: Scenario | str | Path, *,
                 overrides: Mapping[str, Any] | None = None,
                 progress: Callable[[str], None] | None = None):
        self.scenario = as_scenario(scenario, overrides)
        self.compiled: Compiled = compile_scenario(self.scenario)
        compiled = self.compiled
        s = _RunState(compiled)
        self._x = s.x
        self.master_state = s.master
        self.slave_state = s.slave
        self.channel = s.channel
        self.signals = s.io
        self._integ = s.integ
        self.k = 0
        self._stage, self._work = period_scratch(compiled.nsub, self._x.shape[0])
        self.row = np.empty((log_rows(compiled), N_JOINTS))
        self._measured = self.signals["y_m"][0], self.signals["y_s"][0]
        # the kernel's arguments, bound once: every array is updated in place, so the
        # compiled function is called directly (smcspo._kernel_cache.entry_point)
        self._head = s.arrays(compiled)
        self._tail = (self._stage, self._work, self.signals, self.row)
        args = (*self._head, 0.0, compiled.dt, compiled.nsub, compiled.tol,
                compiled.world.noise[0], False, *self._tail)
        #: Seconds spent compiling the step kernel (or loading it from the cache) here.
        self.compile_time_s = prepare(step_period, args, _kind("step_period", compiled),
                                      progress)[0]
        self._step = entry_point(step_period, args)

    @property
    def x(self) -> np.ndarray:
        """The world state (:mod:`smcspo.world.params`), the array the kernel updates.
        Assigning to it copies the new values in (same shape), so that the next step
        starts from them."""
        return self._x

    @x.setter
    def x(self, value) -> None:
        value = np.asarray(value, dtype=np.float64)
        if value.shape != self._x.shape:
            raise ValueError(f"x: expected shape {self._x.shape}, got {value.shape}")
        self._x[...] = value

    @property
    def plant_steps(self) -> tuple[int, int] | None:
        """``(accepted, rejected)`` adaptive steps of the hydraulic slave so far; None for
        fixed steps (``plant_integrator = "rk4"``, or the identified slave)."""
        if self.compiled.tol == 0.0:
            return None
        return int(self._integ[I_ACCEPTED]), int(self._integ[I_REJECTED])

    @property
    def t(self) -> float:
        """Time at the start of the next period [s]."""
        return self.k * self.compiled.dt

    def step(self, y=None) -> np.ndarray:
        """One period; ``y`` (optional, shape (2, 3) [rad]): the master's and the slave's
        measured angles to use instead of the simulated sensors'."""
        compiled = self.compiled
        k = self.k
        noise = compiled.world.noise
        measured = y is not None
        if measured:
            y = np.asarray(y, dtype=np.float64)
            if y.shape != (2, N_JOINTS):
                raise ValueError(f"y: expected shape (2, {N_JOINTS}) [rad] (master, slave), "
                                 f"got {y.shape}")
            self._measured[0][:] = y[0]
            self._measured[1][:] = y[1]
        status = self._step(*self._head, k * compiled.dt, compiled.dt, compiled.nsub,
                            compiled.tol, noise[k % noise.shape[0]], measured, *self._tail)
        self.k = k + 1
        if status:
            from smcspo.errors import DivergenceError

            raise DivergenceError(str(diagnose(status, self.k * compiled.dt, self.row, self._x,
                                               self.master_state["obs"][0],
                                               self.slave_state["obs"][0])))
        return self.row

    @property
    def signal_names(self) -> tuple[str, ...]:
        """The names of :meth:`step`'s rows (:func:`signal_names`)."""
        return signal_names(self.compiled.slave_model == SLAVE_HYDRAULIC,
                            self.compiled.link is not None, self.compiled.pressure)

    def step_named(self, y=None) -> dict[str, np.ndarray]:
        """:meth:`step`, its signals by name: ``{"theta_m": (3,) array, ...}``, one value
        per joint ``[base, link2, end_effector]`` in internal units (rad; N m for the
        torques, ``u_m`` and ``u_s`` included; on the hydraulic slave also ``p1``, ``p2``
        [Pa abs], ``spool`` [-], ``valve_V`` [V], NaN for the base). The arrays are
        copies: they keep their values after the next step."""
        row = self.step(y)
        return {name: row[i].copy() for i, name in enumerate(self.signal_names)}
