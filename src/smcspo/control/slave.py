"""The slave station: what runs on the slave's real-time computer.

Once a period, on the slave device's measured angles ``y_s`` and the master's message
of this period (:data:`~smcspo.control.params.MASTER_MESSAGE`):

    desired trajectory (eq. 42-46)     x_d and its rates (:mod:`.reference`)
    slave controller                   SMCSPO (eq. 26, 47) or the PID baseline; the
                                       4-channel's force terms C3, C5 (control.impedance)
    pressure transducers (if declared) filtered readings, pressure-derived tau_e (a
                                       reference: uses transducers, not sensorless)
    actuator interface                 u_s (N m of eq. 48) -> motor torque, valve volts
    slave SPO update (eq. 9-11)        on y_s and the applied u_s, forward Euler
    message to the master              tau_e_hat = -J_s psihat_s (eq. 36-37), xhat_s
                                       (and xhat2_s' for the 4-channel)

The message is made from the updated observer, so the master's next period reflects
the estimate of this period's sample. :func:`slave_step` is the kernel (parameters,
state, inputs -> outputs); :class:`SlaveStation` is the same kernel behind a Python
object.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT
from smcspo.control.estimate import (
    pressure_reaction_hat, pressure_update, reaction_torque_hat, slave_external_torque_hat,
    update_estimator,
)
from smcspo.control.interface import actuator_command, actuator_range, pressure_bias_update
from smcspo.control.limits import saturate
from smcspo.control.params import (
    ARCH_FOUR_CHANNEL, CTRL_PID, MASTER_MESSAGE, SLAVE_COMMANDS, SLAVE_MESSAGE, SLAVE_STATE, SLAVE_TELEMETRY,
    STATUS_COMMAND_NOT_FINITE, STATUS_OBSERVER_NOT_FINITE, STATUS_OK,
)
from smcspo.control.pid import pid_control
from smcspo.control.reference import desired_trajectory
from smcspo.control.sliding_mode import smcspo_control
from smcspo.control.spo import psi_hat, spo_update
from smcspo.control.state import flush_tiny, flush_tiny_rows
from smcspo.control.station import Station
from smcspo.paper import N_JOINTS


@njit(cache=True, inline="always", **NO_REFCOUNT)
def slave_step(P, S, y_s, d_s, p_s, msg_in, t, dt, cmd, msg_out, tel):
    """One period ``[t, t + dt)`` of the slave station, in place.

    Parameters
    ----------
    P : (3,) ``SLAVE_PARAMS`` records (read-only)
    S : ``SLAVE_STATE`` record, updated: SPO states, desired angles, PID states, the last
        actuator commands, the message count.
    y_s : (3,) float array
        The slave device's measured angles at ``t`` [rad].
    d_s : (3,) float array
        Its torque sensors' readings of ``-tau_e`` at ``t`` [N m] (read by
        ``estimator.kind = "sensor"`` only).
    p_s : (3, 2) float array
        Its pressure transducers' readings ``[p1, p2]`` per joint at ``t`` [Pa abs] (read
        on the joints that declare transducers only, ``P[j].pressure.declared``; NaN
        where there are none: the pressure interface then commands the bridge alone).
    msg_in : ``MASTER_MESSAGE`` record
        The master's message the slave follows.
    t, dt : float
        Start of the period and its length [s].
    cmd : ``SLAVE_COMMANDS`` record
        Receives ``u_s`` [N m] after the input limit and the actuator commands.
    msg_out : ``SLAVE_MESSAGE`` record
        Receives the message to the master (:func:`slave_message`).
    tel : ``SLAVE_TELEMETRY`` record
        Receives ``J_s psihat_s`` and the pressure-derived reaction torque at ``t``
        [N m].
    """
    for j in range(N_JOINTS):
        p = P[j]
        sp = p.spo
        obs = S.obs[j]
        psi = psi_hat(sp.alpha3, obs[1], obs[2])
        tel.perturbation[j] = sp.J * psi
        tel.tau_e_hat_pressure[j] = pressure_reaction_hat(p, S, j, obs[1])
        # the desired trajectory (filtered: x_d is a controller state; see control.reference)
        x_d, xd_dot, xd_ddot = desired_trajectory(
            p.reference, p.smc.c, msg_in.xhat1_m[j], msg_in.xhat2_m[j],
            msg_in.xhat1_m_dot[j], msg_in.xhat2_m_dot[j], S.x_d[j])
        y = y_s[j]
        p1 = p2 = np.nan
        if p.pressure.declared > 0.0:
            p1, p2 = pressure_update(p, S, j, obs[1], y, p_s[j])
        if p.controller == CTRL_PID:
            u = pid_control(p.pid, p.u_max, S.pid[j], x_d - y, dt)
        else:
            u = smcspo_control(sp, p.smc, obs[0], obs[1], obs[2], y, x_d, xd_dot, xd_ddot)
        four = p.architecture == ARCH_FOUR_CHANNEL
        if four:
            # Lawrence's C3 (the operator's torque, scaled by 1/k_f) and C5 (c5 = -1 is
            # SMCSPO's own cancellation of tau_e_hat; c5 > -1 gives part of it back)
            g = p.four
            tau_e = reaction_torque_hat(slave_external_torque_hat(p, S, j, psi, obs[1]))
            u += g.c3 * g.inv_k_f * msg_in.tau_h_hat[j] - (1.0 + g.c5) * tau_e
        S.x_d[j] = x_d + dt * xd_dot
        # the input limit, then what the actuator can deliver (control.interface)
        lo, hi = actuator_range(p.interface, y, xd_dot)
        u_applied = min(max(saturate(u, p.u_max), lo), hi)
        cmd.u_s[j] = u_applied
    # the second half in a loop of its own: each joint's arithmetic is one long chain of
    # dependent divisions, and two short loops let the processor overlap the joints'
    # chains (the same operations on each joint, in the same order: the same numbers)
    for j in range(N_JOINTS):
        p = P[j]
        sp = p.spo
        obs = S.obs[j]
        y = y_s[j]
        u_applied = cmd.u_s[j]
        p1 = p2 = np.nan
        if p.pressure.declared > 0.0:  # the readings pressure_update filtered above
            p1 = S.transducers.p[j, 0]
            p2 = S.transducers.p[j, 1]
        # the actuator interface, on the SPO's rate at the period's start
        itf = p.interface
        bias = S.transducers.bias[j]
        a = actuator_command(itf, u_applied, y, obs[1], S.command[j], p1, p2, bias)
        S.transducers.bias[j] = pressure_bias_update(
            itf, bias, u_applied - itf.D_s * obs[1], y, obs[1], p1, p2, a)
        cmd.actuator[j] = a
        S.command[j] = a
        update_estimator(p, S, j, obs[0], obs[1], u_applied, y, d_s[j])
        om0 = obs[1]
        spo_update(sp, obs, y, u_applied, dt)
        if p.architecture == ARCH_FOUR_CHANNEL:  # the rate of xhat2_s over the period
            # (eq. 10): the 4-channel's C4
            msg_out.xhat2_s_dot[j] = (obs[1] - om0) / dt
    flush_tiny_rows(S.obs)
    flush_tiny(S.x_d)
    flush_tiny_rows(S.pid)
    slave_message(P, S, cmd, t, msg_out)


@njit(cache=True, inline="always", **NO_REFCOUNT)
def slave_message(P, S, cmd, t, msg_out):
    """The message to the master from the slave's state: ``tau_e_hat`` (eq. 36-37, by
    the station's estimator) and the SPO's estimates, the status bits, stamped ``t`` and
    the next sequence number."""
    status = STATUS_OK
    for j in range(N_JOINTS):
        p = P[j]
        obs = S.obs[j]
        psi = psi_hat(p.spo.alpha3, obs[1], obs[2])
        msg_out.tau_e_hat[j] = reaction_torque_hat(
            slave_external_torque_hat(p, S, j, psi, obs[1]))
        msg_out.xhat1_s[j] = obs[0]
        msg_out.xhat2_s[j] = obs[1]
        for i in range(3):
            if not (abs(obs[i]) < np.inf):
                status |= STATUS_OBSERVER_NOT_FINITE
        if not (abs(cmd.actuator[j]) < np.inf):
            status |= STATUS_COMMAND_NOT_FINITE
    S.seq += 1
    msg_out.seq = S.seq
    msg_out.status = status
    msg_out.t_sent = t


#: The pressure readings of a slave station that has no transducers [Pa abs].
NO_PRESSURES = np.full((N_JOINTS, 2), np.nan)


@njit(cache=True, **NO_REFCOUNT)
def slave_period(P, state, y_s, d_s, msg_in, t, dt, cmd, msg_out, tel):
    """:func:`slave_step` on one-element arrays of its records (the entry point from
    Python), without pressure readings (:data:`NO_PRESSURES`)."""
    slave_step(P, state[0], y_s, d_s, NO_PRESSURES, msg_in[0], t, dt, cmd[0], msg_out[0],
               tel[0])


@njit(cache=True, **NO_REFCOUNT)
def slave_period_pressures(P, state, y_s, d_s, msg_in, t, dt, cmd, msg_out, tel, p_s):
    """:func:`slave_period` with the pressure transducers' readings ``p_s`` (3, 2)
    [Pa abs] (a scenario with ``[hydraulic.transducers]``)."""
    slave_step(P, state[0], y_s, d_s, p_s, msg_in[0], t, dt, cmd[0], msg_out[0], tel[0])


@njit(cache=True, **NO_REFCOUNT)
def first_message(P, state, cmd, t, msg_out):
    """:func:`slave_message` of the initial state: what the master reflects in its first
    period, before the slave has run one."""
    slave_message(P, state[0], cmd[0], t, msg_out[0])


class SlaveStation(Station):
    """The slave station of a scenario, one control period per :meth:`step`.

    ``SlaveStation(scenario).step(y_s, message_from_master, t)`` returns ``(commands,
    message_to_master)``: a ``SLAVE_COMMANDS`` record array of shape (1,) (``u_s`` [N m]
    and the actuator commands: the identified slave's torque; on the hydraulic slave the
    base motor torque [N m] and the cylinders' valve volts) and the ``SLAVE_MESSAGE``
    for the master. Both are the station's own buffers, rewritten by the next step.
    :attr:`message` holds the message before the first step (from the initial state).

    Parameters
    ----------
    scenario : Scenario, str or Path
        A validated scenario, a scenario file or a built-in name.
    overrides : mapping, optional
        Dotted-key overrides, as :func:`smcspo.load_scenario` takes them.
    """

    _period = staticmethod(slave_period)
    _inputs = ("y_s", MASTER_MESSAGE, "message_from_master", "MASTER_MESSAGE")

    def _compile(self, sc) -> None:
        from smcspo.control.compile import slave_params

        self.params = slave_params(sc)
        #: whether the station reads pressure transducers (``[hydraulic.transducers]``)
        self.has_transducers = bool((self.params["pressure"]["declared"] > 0.0).any())
        self._pressures = NO_PRESSURES.copy()
        self._pressures_given = False
        if self.has_transducers:
            self._period = slave_period_pressures
            self._extra = (self._pressures,)
        self.state = np.zeros(1, SLAVE_STATE)
        self.commands = self._output = np.zeros(1, SLAVE_COMMANDS)
        self.message = np.zeros(1, SLAVE_MESSAGE)
        self.telemetry = np.zeros(1, SLAVE_TELEMETRY)

    def reset(self, angles) -> None:
        """Start at rest on ``angles`` [rad]: observers there with zero perturbation,
        the desired angles there, PID states and commands at 0, the message count at 0;
        :attr:`message` is then the initial state's."""
        from smcspo.control.compile import slave_state

        self.state[:] = slave_state(self.params, angles)
        self.commands[:] = 0
        first_message(self.params, self.state, self.commands, 0.0, self.message)

    def step(self, y_s, message_from_master: np.ndarray, t: float, torques=None,
             pressures=None):
        """One period at time ``t`` [s] on the measured angles ``y_s`` [rad] and the
        master's ``MASTER_MESSAGE`` (a record array of shape (1,), as
        :meth:`MasterStation.step` returns it); ``torques``: the torque sensors' readings
        of ``-tau_e`` [N m] (``estimator.kind = "sensor"``; kept from the last step when
        omitted); ``pressures``: the pressure transducers' readings, shape (2, 2)
        ``[[p1, p2] of link2, [p1, p2] of the end effector]`` [Pa abs] (a scenario with
        ``[hydraulic.transducers]``: required at the first step, then kept from the last
        step when omitted). Returns ``(commands, message_to_master)``."""
        if pressures is not None:
            if not self.has_transducers:
                raise ValueError("pressures: the scenario declares no pressure transducers "
                                 "([hydraulic.transducers]); give none")
            p = np.asarray(pressures, dtype=np.float64)
            if p.shape != (2, 2):
                raise ValueError("pressures: expected shape (2, 2) [Pa abs] ([p1, p2] of "
                                 f"link2 and of the end effector), got {p.shape}")
            self._pressures[1:] = p
            self._pressures_given = True
        elif self.has_transducers and not self._pressures_given:
            raise ValueError("pressures: the scenario declares pressure transducers "
                             "([hydraulic.transducers]); pass their readings, shape (2, 2) "
                             "[Pa abs], to the first step")
        return self._step(y_s, message_from_master, t, torques)
