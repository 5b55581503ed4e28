"""The master station: what runs on the master's real-time computer.

Once a period, on the master device's measured angles ``y_m`` and the last message from
the slave (:data:`~smcspo.control.params.SLAVE_MESSAGE`, holding ``tau_e_hat``):

    master SPO estimates (eq. 12)       tau_h_hat = J_m psihat_m
    impedance control (eq. 40-41)       u_m, saturated at the motor's limit
    message to the slave                xhat1_m, xhat2_m and their rates (eq. 9-10),
                                        tau_h_hat (the 4-channel's C3 channel)
    master SPO update (eq. 9-11)        on y_m and the applied u_m, forward Euler

The rates sent and the update are eq. 9-11 with the same arguments, the applied
(saturated) command among them: the rates sent are those the observer moves at.

The force the operator feels is the impedance's reflection of ``k_f tau_e_hat``
(eq. 40). :func:`master_step` is the kernel (parameters, state, inputs -> outputs);
:class:`MasterStation` is the same kernel behind a Python object, for a real-time loop
or a device driver.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT
from smcspo.control.estimate import (
    external_torque_hat, operator_torque_hat, update_estimator,
)
from smcspo.control.impedance import impedance_control, reflected_torque
from smcspo.control.limits import saturate
from smcspo.control.params import (
    MASTER_MESSAGE, MASTER_STATE, MASTER_TELEMETRY, SLAVE_MESSAGE,
)
from smcspo.control.spo import psi_hat, spo_advance, spo_rhs
from smcspo.control.state import flush_tiny_rows
from smcspo.control.station import Station
from smcspo.paper import N_JOINTS


@njit(cache=True, inline="always", **NO_REFCOUNT)
def master_step(P, S, y_m, d_m, msg_in, t, dt, u_m, msg_out, tel):
    """One period ``[t, t + dt)`` of the master station, in place.

    Parameters
    ----------
    P : (3,) ``MASTER_PARAMS`` records (read-only)
    S : ``MASTER_STATE`` record: the SPO states ``S.obs[j] = [xhat1, xhat2, xhat3]``
        [rad, rad/s, ...], updated; ``S.seq`` counts the messages sent.
    y_m : (3,) float array
        The master device's measured angles at ``t`` [rad].
    d_m : (3,) float array
        Its torque sensors' readings of the operator's torque at ``t`` [N m] (read by
        ``estimator.kind = "sensor"`` only).
    msg_in : ``SLAVE_MESSAGE`` record
        The last message from the slave (its ``tau_e_hat`` [N m] is reflected).
    t, dt : float
        Start of the period and its length [s].
    u_m : (3,) float array
        Receives the motor command [N m], after the torque limit.
    msg_out : ``MASTER_MESSAGE`` record
        Receives the message to the slave, stamped ``t`` and ``S.seq``.
    tel : ``MASTER_TELEMETRY`` record
        Receives ``tau_h_hat`` and ``J_m psihat_m`` at ``t`` [N m].
    """
    for j in range(N_JOINTS):
        p = P[j]
        sp = p.spo
        obs = S.obs[j]
        th_hat = obs[0]
        om_hat = obs[1]
        psi = psi_hat(sp.alpha3, om_hat, obs[2])
        tau_h_hat = operator_torque_hat(external_torque_hat(p, S, j, psi, om_hat))
        u = impedance_control(p.impedance, sp.J, sp.B, th_hat, om_hat, tau_h_hat,
                              reflected_torque(p, msg_in, j, th_hat, om_hat, tau_h_hat))
        u_m[j] = saturate(u, p.u_max)
        tel.tau_h_hat[j] = tau_h_hat
        tel.perturbation[j] = sp.J * psi
    # the observers in a loop of their own: each joint's arithmetic is one long chain of
    # dependent divisions, and two short loops let the processor overlap the joints'
    # chains (the same operations on each joint, in the same order: the same numbers)
    for j in range(N_JOINTS):
        p = P[j]
        sp = p.spo
        obs = S.obs[j]
        th_hat = obs[0]
        om_hat = obs[1]
        u_applied = u_m[j]
        # the estimates and their rates go to the slave (its reference, eq. 42-46): the
        # rates on the applied command, the one the observer is advanced with below, so
        # that they are the rates of the estimates the slave receives next (computed
        # once, for both)
        xh1_dot, xh2_dot, xh3_dot = spo_rhs(sp, th_hat, om_hat, obs[2], y_m[j], u_applied)
        msg_out.xhat1_m[j] = th_hat
        msg_out.xhat2_m[j] = om_hat
        msg_out.xhat1_m_dot[j] = xh1_dot
        msg_out.xhat2_m_dot[j] = xh2_dot
        msg_out.tau_h_hat[j] = tel.tau_h_hat[j]
        # the observers see the period's sample and the applied command
        update_estimator(p, S, j, th_hat, om_hat, u_applied, y_m[j], d_m[j])
        spo_advance(obs, xh1_dot, xh2_dot, xh3_dot, dt)
    flush_tiny_rows(S.obs)
    S.seq += 1
    msg_out.seq = S.seq
    msg_out.t_sent = t


@njit(cache=True, **NO_REFCOUNT)
def master_period(P, state, y_m, d_m, msg_in, t, dt, u_m, msg_out, tel):
    """:func:`master_step` on one-element arrays of its records (the entry point from
    Python)."""
    master_step(P, state[0], y_m, d_m, msg_in[0], t, dt, u_m, msg_out[0], tel[0])


class MasterStation(Station):
    """The master station of a scenario, one control period per :meth:`step`.

    ``MasterStation(scenario).step(y_m, message_from_slave, t)`` returns ``(u_m,
    message_to_slave)``: the motor command [N m] of each joint and the
    ``MASTER_MESSAGE`` record array (shape (1,)) for the slave. Both are the station's
    own buffers, rewritten by the next step (copy them to keep them). The station starts
    with its observers at rest on the scenario's start angles (:meth:`reset` starts them
    elsewhere).

    Parameters
    ----------
    scenario : Scenario, str or Path
        A validated scenario, a scenario file or a built-in name.
    overrides : mapping, optional
        Dotted-key overrides, as :func:`smcspo.load_scenario` takes them.
    """

    _period = staticmethod(master_period)
    _inputs = ("y_m", SLAVE_MESSAGE, "message_from_slave", "SLAVE_MESSAGE")

    def _compile(self, sc) -> None:
        from smcspo.control.compile import master_params

        self.params = master_params(sc)
        self.state = np.zeros(1, MASTER_STATE)
        self.u_m = self._output = np.zeros(N_JOINTS)
        self.message = np.zeros(1, MASTER_MESSAGE)
        self.telemetry = np.zeros(1, MASTER_TELEMETRY)

    def reset(self, angles) -> None:
        """Start the observers at rest on ``angles`` [rad] (one per joint) with zero
        perturbation, and the message count at 0."""
        from smcspo.control.compile import master_state

        self.state[:] = master_state(self.params, angles)

    def step(self, y_m, message_from_slave: np.ndarray, t: float, torques=None):
        """One period at time ``t`` [s] on the measured angles ``y_m`` [rad] and the last
        ``SLAVE_MESSAGE`` (a record array of shape (1,), as :meth:`SlaveStation.step`
        returns it); ``torques``: the torque sensors' readings of the operator's torque
        [N m] (``estimator.kind = "sensor"``; kept from the last step when omitted).
        Returns ``(u_m, message_to_slave)``."""
        return self._step(y_m, message_from_slave, t, torques)
