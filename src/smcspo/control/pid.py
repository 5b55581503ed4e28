"""Baseline PID slave controller, for the paper's Fig. 10 comparison.

Discrete at the control rate, on the tracking error ``e = x_d - y_s`` [rad]:

    u = kp e + ki I + kd (e - e_f) / tau_f

with ``e_f`` the error through a first-order low-pass of time constant ``tau_f`` (so the
derivative is ``s/(tau_f s + 1)``, filtered), and ``I`` the integral of ``e``. The
integral term ``ki I`` is clamped to ``+/- i_lim`` and frozen while the actuator
saturates in the direction the error pushes (anti-windup).

State per joint: ``[I, e_f]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def pid_control(pid, u_max, state, e, dt):
    """PID torque [N*m] of the gains ``pid`` (``PID_PARAMS``) for error ``e`` with the
    actuator limit ``u_max``; advances ``state = [I, e_f]`` in place."""
    kp, ki, kd, tau_f = pid.kp, pid.ki, pid.kd, pid.tau_f
    d = (e - state[1]) / tau_f
    i_term = ki * state[0]
    u = kp * e + i_term + kd * d
    saturated = (u > u_max and e > 0.0) or (u < -u_max and e < 0.0)
    if not saturated and ki > 0.0:
        i_new = state[0] + e * dt
        lim = pid.i_lim / ki
        if i_new > lim:
            i_new = lim
        elif i_new < -lim:
            i_new = -lim
        state[0] = i_new
    state[1] += (1.0 - np.exp(-dt / tau_f)) * (e - state[1])
    return u


def pid_gains_from_bandwidth(J: float, B: float, bandwidth: float) -> tuple[float, float, float]:
    """``(kp, ki, kd)`` placing the closed-loop poles of ``J s^2 + B s`` with PID at
    ``-bandwidth`` (triple): ``J s^3 + (B + kd) s^2 + kp s + ki = J (s + l)^3``.
    ``kd`` is clipped at 0 where the plant's own damping exceeds ``3 l J``."""
    lam = bandwidth
    return 3.0 * lam**2 * J, lam**3 * J, max(0.0, 3.0 * lam * J - B)
