"""The world of a scenario stepped period by period for the simulated devices.

The same kernels as :func:`smcspo.sim.loop.control_period`'s world stage (the
operator's hand, both plants, the environment; :mod:`smcspo.world`), without the
stations, which run elsewhere: a device holds the commands its station last wrote
over each period. The world's exact steps are made for the scenario's period, so a
device paced by the wall clock advances its world by the whole periods its measured
time has covered (:meth:`SimulatedWorld.advance_to`): after an overrun it takes two
steps, and a run is not bit-identical to :func:`smcspo.simulate`, where each command
is held for exactly one period.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT, entry_point
from smcspo.control.compile import as_scenario
from smcspo.paper import N_JOINTS
from smcspo.sim.compile import compile_scenario
from smcspo.sim.loop import period_scratch
from smcspo.world.environment import contact_torque
from smcspo.world.hydraulic import integrate_hydraulic_world
from smcspo.world.identified import integrate_world
from smcspo.world.inputs import world_inputs
from smcspo.world.operator import LINEAR, hand_torque
from smcspo.world.params import X_OM_M, X_OM_S, X_TH_M, X_TH_S
from smcspo.world.sensors import sense_angles
from smcspo.control.state import flush_tiny

#: Rows of :attr:`SimulatedWorld.truth`: the world's torques at a period's start [N m],
#: as :func:`smcspo.sim.loop.log_period` logs them.
T_TAU_H, T_TAU_E, T_TAU_CONTACT, T_TAU_DIST = range(4)


@njit(cache=True, **NO_REFCOUNT)
def world_period(Pw, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles, disturbances,
                 x, integ, u_m, actuator, t, dt, nsub, tol, stage, work, truth):
    """Advance the world ``x`` over ``[t, t + dt)`` with the motor commands ``u_m``
    [N m] and the slave's actuator commands held; ``truth`` receives the torques at
    ``t`` (rows ``T_*``). Arguments as :func:`smcspo.sim.loop.control_period`'s."""
    world_inputs(knot_t, knot_q, knot_n, knot_kind, disturbances, t, dt, nsub, stage)
    for j in range(N_JOINTS):
        p = Pw[j]
        truth[T_TAU_H, j] = hand_torque(p.K_h, p.B_h, stage[0, j, 0], stage[1, j, 0],
                                        x[X_TH_M + j], x[X_OM_M + j])
        tau_c = contact_torque(obstacles, j, x[X_TH_S + j], x[X_OM_S + j])
        truth[T_TAU_E, j] = tau_c + stage[2, j, 0]
        truth[T_TAU_CONTACT, j] = tau_c
        truth[T_TAU_DIST, j] = stage[2, j, 0]
    if cyl is None:
        integrate_world(Pw, obstacles, disturbances, stage, x, u_m, actuator, t, dt, nsub)
    else:
        integrate_hydraulic_world(Pw, cyl, sup, obstacles, disturbances, stage, x, integ,
                                  u_m, actuator, t, dt, nsub, tol, work)
    flush_tiny(x)


@njit(cache=True, **NO_REFCOUNT)
def sense(Pw, x, draws, y):
    """The angles both devices' sensors report now: ``y[0]`` master, ``y[1]`` slave."""
    sense_angles(Pw, x, draws, y[0], y[1])


class SimulatedWorld:
    """A scenario's world, one period at a time (module docstring).

    :attr:`u_m` and :attr:`actuator` hold the commands the next period applies;
    :meth:`step` advances one period, :meth:`advance_to` to a time; :meth:`measure`
    gives the sensors' angles now. :attr:`x` is the world state
    (:mod:`smcspo.world.params`), :attr:`t` its time [s], :attr:`truth` the torques at
    the start of the last period stepped."""

    def __init__(self, scenario):
        self.scenario = as_scenario(scenario)
        self.compiled = c = compile_scenario(self.scenario)
        self.dt = c.dt
        self.hydraulic = c.world.cyl is not None
        self.u_m = np.zeros(N_JOINTS)
        self.actuator = np.zeros(N_JOINTS)
        self.truth = np.zeros((4, N_JOINTS))
        self._y = np.zeros((2, N_JOINTS))
        self.reset()
        w = c.world
        self._stage, self._work = period_scratch(c.nsub, self.x.shape[0])
        self._head = (w.P, w.cyl, w.sup, w.knot_t, w.knot_q, w.knot_n, w.knot_kind,
                      w.obstacles, w.disturbances, self.x, self.integ, self.u_m,
                      self.actuator)
        self._tail = (c.dt, c.nsub, c.tol, self._stage, self._work, self.truth)
        self._step = entry_point(world_period, (*self._head, 0.0, *self._tail))
        self._sense = entry_point(sense, (w.P, self.x, w.noise[0], self._y))

    def live_intention(self) -> None:
        """Replace the scenario's intended motion (the operator's moves) by one that the
        caller sets period by period with :meth:`intend` (a virtual master's input
        device): two knots per joint, joined linearly; held at the current angles."""
        q = self.x[X_TH_M:X_TH_M + N_JOINTS].copy()
        self.knot_t = np.zeros((N_JOINTS, 2))
        self.knot_t[:, 1] = self.dt
        self.knot_q = np.stack([q, q], axis=1)
        self.knot_n = np.full(N_JOINTS, 2, np.int64)
        self.knot_kind = np.full(N_JOINTS, LINEAR, np.int64)
        self._head = (*self._head[:3], self.knot_t, self.knot_q, self.knot_n, self.knot_kind,
                      *self._head[7:])

    def intend(self, q_start, q_end) -> None:
        """Over the next period ``[t, t + dt)``: the intended angles go linearly from
        ``q_start`` to ``q_end`` [rad] (after :meth:`live_intention`)."""
        self.knot_t[:, 0] = self.t
        self.knot_t[:, 1] = self.t + self.dt
        self.knot_q[:, 0] = q_start
        self.knot_q[:, 1] = q_end

    def reset(self) -> None:
        """Back to the scenario's initial state, at ``t = 0``."""
        w = self.compiled.world
        if not hasattr(self, "x"):
            self.x = w.x0.copy()
            self.integ = w.integ0.copy()
        self.x[:] = w.x0
        self.integ[:] = w.integ0
        self.k = 0
        self.u_m[:] = 0.0
        self.actuator[:] = 0.0

    @property
    def t(self) -> float:
        return self.k * self.dt

    def step(self) -> None:
        """One period with the commands held."""
        self._step(*self._head, self.k * self.dt, *self._tail)
        self.k += 1

    def advance_to(self, t: float) -> int:
        """Step whole periods until the world's time is the last period start at or
        before ``t`` [s]; returns how many were stepped."""
        n = int(np.floor((t - self.t) / self.dt + 1e-9))
        for _ in range(n):
            self.step()
        return max(n, 0)

    def measure(self) -> np.ndarray:
        """``(2, 3)``: the master's and the slave's measured angles [rad] now (the
        scenario's sensor noise; its draws repeat past the scenario's duration)."""
        noise = self.compiled.world.noise
        self._sense(self.compiled.world.P, self.x, noise[self.k % noise.shape[0]], self._y)
        return self._y
