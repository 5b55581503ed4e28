"""The engine: fixed-rate control, the world between samples (:mod:`smcspo.sim.world`),
deterministic for a given seed.

:func:`simulate` runs a whole scenario through :func:`smcspo.sim.loop.run`;
:class:`Stepper` calls the very same :func:`smcspo.sim.loop.control_period` one period
at a time, for a real-time loop or an interactive session.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from smcspo.config import Scenario, load_scenario, validate_raw
from smcspo.sim.compile import Compiled, compile_scenario
from smcspo.sim.loop import control_period, period_scratch, run
from smcspo.sim.world import W_ACCEPTED, W_MISC, W_REJECTED
from smcspo.sim.params import (
    JOINTS, N_JOINTS, N_LOG, N_LOG_HYDRAULIC, SLAVE_HYDRAULIC, STATE_SIGNALS,
)


def log_rows(c: Compiled) -> int:
    """Rows of the log per period: the hydraulic slave logs its pressures, spools and
    valve commands too."""
    return N_LOG_HYDRAULIC if c.slave_model == SLAVE_HYDRAULIC else N_LOG


@dataclass(frozen=True)
class Divergence:
    """Where a run left the physical range: time [s], joint name and signal."""

    time_s: float
    joint: str
    signal: str

    @classmethod
    def from_status(cls, status: int, time_s: float) -> "Divergence":
        slot, joint = divmod(status - 1, N_JOINTS)
        return cls(time_s, JOINTS[joint], STATE_SIGNALS[slot])

    def __str__(self) -> str:
        return (f"simulation diverged at t = {self.time_s:.3f} s: {self.signal} of joint "
                f"{self.joint} is non-finite or beyond its physical bounds")


def _as_scenario(scenario: Scenario | str | Path, overrides: Mapping[str, Any] | None) -> Scenario:
    if isinstance(scenario, Scenario):
        if overrides:
            return validate_raw(scenario.raw, file=scenario.source_file,
                                base_dir=Path(scenario.source_file).parent, overrides=overrides)
        return scenario
    return load_scenario(scenario, overrides=overrides)


def simulate(scenario: Scenario | str | Path, *, overrides: Mapping[str, Any] | None = None):
    """Simulate a scenario (a :class:`Scenario`, a file path or a built-in name).

    Returns a :class:`smcspo.sim.result.Result`; a run that diverges is returned too,
    truncated at the period where it left the physical range, with
    ``result.divergence`` set.
    """
    from smcspo.sim.result import Result

    sc = _as_scenario(scenario, overrides)
    c = compile_scenario(sc)
    log = np.empty((c.n_steps, log_rows(c), N_JOINTS))
    x, obs_m, obs_s = c.x0.copy(), c.obs_m0.copy(), c.obs_s0.copy()
    ctrl = c.ctrl0.copy()
    t0 = time.perf_counter()
    done, status, accepted, rejected = run(
        c.P, c.cyl, c.sup, c.knot_t, c.knot_q, c.knot_n, c.knot_kind, c.obstacles,
        c.disturbances, x, obs_m, obs_s, ctrl, c.dt, c.nsub, c.tol, c.n_steps, c.Z, log)
    wall = time.perf_counter() - t0
    divergence = Divergence.from_status(status, done * c.dt) if status else None
    return Result(scenario=sc, time=np.arange(done) * c.dt, log=log[:done],
                  wall_time_s=wall, divergence=divergence,
                  plant_steps=(accepted, rejected) if c.tol > 0.0 else None)


class Stepper:
    """One control period of both devices at a time, from Python.

    ``step()`` advances the loop by one period and returns the logged signals at the
    period's start (an ``(N_LOG, 3)`` view, :data:`smcspo.sim.params.LOG_SIGNALS`;
    ``(N_LOG_HYDRAULIC, 3)`` on the hydraulic slave).
    The arrays ``x`` (world), ``obs_m``, ``obs_s`` (observers) and ``ctrl`` (slave
    controller) are public state.
    """

    def __init__(self, scenario: Scenario | str | Path, *, overrides: Mapping[str, Any] | None = None):
        self.scenario = _as_scenario(scenario, overrides)
        self.compiled: Compiled = compile_scenario(self.scenario)
        c = self.compiled
        self.x = c.x0.copy()
        self.obs_m = c.obs_m0.copy()
        self.obs_s = c.obs_s0.copy()
        self.ctrl = c.ctrl0.copy()
        self.k = 0
        self._stage, self.y, self.u, self.cmd, self._work = period_scratch(c.nsub, self.x.shape[0])
        self.row = np.empty((log_rows(c), N_JOINTS))
        # the kernel's arguments, bound once: every array is updated in place
        self._head = (c.P, c.cyl, c.sup, c.knot_t, c.knot_q, c.knot_n,
                      c.knot_kind, c.obstacles, c.disturbances, self.x, self.obs_m,
                      self.obs_s, self.ctrl)
        self._tail = (self._stage, self.y, self.u, self.cmd, self._work, self.row)

    @property
    def plant_steps(self) -> tuple[int, int] | None:
        """``(accepted, rejected)`` adaptive steps of the hydraulic slave so far; None for
        fixed steps (``plant_integrator = "rk4"``, or the identified slave)."""
        if self.compiled.tol == 0.0:
            return None
        return int(self._work[W_MISC, W_ACCEPTED]), int(self._work[W_MISC, W_REJECTED])

    @property
    def t(self) -> float:
        """Time at the start of the next period [s]."""
        return self.k * self.compiled.dt

    def step(self) -> np.ndarray:
        c = self.compiled
        k = self.k
        Z = c.Z
        status = control_period(*self._head, k * c.dt, c.dt, c.nsub, c.tol, Z[k % Z.shape[0]],
                                *self._tail)
        self.k = k + 1
        if status:
            from smcspo.errors import DivergenceError

            raise DivergenceError(str(Divergence.from_status(status, self.k * c.dt)))
        return self.row
