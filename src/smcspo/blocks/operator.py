"""Operator model: the person holding the master.

An intended motion per joint (knots joined by minimum-jerk segments, or a recorded
trajectory interpolated linearly) and a hand impedance that turns the difference
between intention and the master's actual motion into the operator torque

    tau_h = K_h (th_int - th_m) + B_h (th_int' - th_m')            [N*m]

Knot tables: ``knot_t[j, :n[j]]`` [s], ``knot_q[j, :n[j]]`` [rad]; ``kind[j]`` is
:data:`MIN_JERK` or :data:`LINEAR`. Before the first knot and after the last the
intention is held.
"""

from __future__ import annotations

import numpy as np
from numba import njit

MIN_JERK = 0
LINEAR = 1


@njit(cache=True)
def segment(knot_t, n, t):
    """Index ``i`` of the knot interval ``[knot_t[i], knot_t[i+1])`` holding ``t``
    (clipped to ``0 .. n-2``; 0 when ``n == 1``)."""
    lo = 0
    hi = n - 2
    if hi <= 0:
        return 0
    while lo < hi:  # bisection: the last i <= n - 2 with knot_t[i] <= t
        mid = (lo + hi + 1) // 2
        if knot_t[mid] <= t:
            lo = mid
        else:
            hi = mid - 1
    return lo


@njit(cache=True, inline="always")
def intended_motion_in(knot_t, knot_q, n, kind, t, i):
    """Intended angle [rad] and rate [rad/s] of one joint at ``t``, given the knot
    interval ``i`` that holds ``t`` (see :func:`segment`)."""
    if n == 1 or t <= knot_t[0]:
        return knot_q[0], 0.0
    if t >= knot_t[n - 1]:
        return knot_q[n - 1], 0.0
    t0 = knot_t[i]
    T = knot_t[i + 1] - t0
    q0 = knot_q[i]
    dq = knot_q[i + 1] - q0
    r = (t - t0) / T
    if kind == LINEAR:
        return q0 + dq * r, dq / T
    r2 = r * r
    # minimum-jerk blend 10 r^3 - 15 r^4 + 6 r^5 and its derivative
    pos = q0 + dq * r2 * r * (10.0 - 15.0 * r + 6.0 * r2)
    vel = dq / T * 30.0 * r2 * (1.0 - 2.0 * r + r2)
    return pos, vel


@njit(cache=True)
def intended_motion(knot_t, knot_q, n, kind, t):
    """Intended angle [rad] and rate [rad/s] of one joint at time ``t``.

    ``knot_t``, ``knot_q`` are 1-D rows (length >= ``n``); ``n >= 1``.
    """
    return intended_motion_in(knot_t, knot_q, n, kind, t, segment(knot_t, n, t))


@njit(cache=True, inline="always")
def hand_torque(K_h, B_h, q_int, w_int, th_m, om_m):
    """Operator torque from the hand impedance [N*m]."""
    return K_h * (q_int - th_m) + B_h * (w_int - om_m)
