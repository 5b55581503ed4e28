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

from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT

MIN_JERK = 0
LINEAR = 1


@njit(cache=True, inline="always", **NO_REFCOUNT)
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
def segment_coefficients(knot_t, knot_q, n, i):
    """``(t0, inv_T, q0, dq)`` of knot interval ``i``; a single knot is a hold
    (``inv_T = dq = 0``)."""
    if n < 2:
        return knot_t[0], 0.0, knot_q[0], 0.0
    t0 = knot_t[i]
    return t0, 1.0 / (knot_t[i + 1] - t0), knot_q[i], knot_q[i + 1] - knot_q[i]


@njit(cache=True, inline="always")
def blend(t0, inv_T, q0, dq, kind, t):
    """Angle [rad] and rate [rad/s] on one knot interval at ``t``, held at its ends:
    minimum jerk ``10 r^3 - 15 r^4 + 6 r^5`` (or linear) in ``r = (t - t0)/T``."""
    r = (t - t0) * inv_T
    if r <= 0.0:
        return q0, 0.0
    if r >= 1.0:
        return q0 + dq, 0.0
    if kind == LINEAR:
        return q0 + dq * r, dq * inv_T
    r2 = r * r
    pos = q0 + dq * r2 * r * (10.0 - 15.0 * r + 6.0 * r2)
    vel = dq * inv_T * 30.0 * r2 * (1.0 - 2.0 * r + r2)
    return pos, vel


@njit(cache=True, **NO_REFCOUNT)
def intended_motion(knot_t, knot_q, n, kind, t):
    """Intended angle [rad] and rate [rad/s] of one joint at time ``t``.

    ``knot_t``, ``knot_q`` are 1-D rows (length >= ``n``); ``n >= 1``.
    """
    t0, inv_T, q0, dq = segment_coefficients(knot_t, knot_q, n, segment(knot_t, n, t))
    return blend(t0, inv_T, q0, dq, kind, t)


@njit(cache=True, inline="always")
def hand_torque(K_h, B_h, q_int, w_int, th_m, om_m):
    """Operator torque from the hand impedance [N*m]."""
    return K_h * (q_int - th_m) + B_h * (w_int - om_m)
