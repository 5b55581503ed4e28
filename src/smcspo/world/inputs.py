"""The world's time-dependent inputs of one control period: the operator's intended
motion (:mod:`smcspo.world.operator`) and the injected torques
(:mod:`smcspo.world.environment`), at the times the integrators sample them."""

from __future__ import annotations

from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT
from smcspo.world.environment import disturbance_torque
from smcspo.world.operator import blend, segment, segment_coefficients
from smcspo.world.params import N_JOINTS


@njit(cache=True, inline="always", **NO_REFCOUNT)
def world_inputs(knot_t, knot_q, knot_n, knot_kind, disturbances, t, dt, nsub, stage):
    """Fill the period's time-dependent inputs of every joint ``j``:
    ``stage[0|1, j, k]``, the intended angle and rate at ``t + k dt/2`` (``k = 0, 1, 2``,
    the exact steps' samples), and ``stage[2, j, m]``, the injected torque at the RK4
    stage times ``t + m dt/(2 nsub)`` (``m = 0 .. 2 nsub``; ``m = k nsub`` are the
    exact steps' samples). Without disturbances ``stage[2]`` is left as it is: zeros,
    from :func:`smcspo.sim.loop.period_scratch`."""
    half = 0.5 * dt / nsub
    n_stage = 2 * nsub + 1
    for j in range(N_JOINTS):
        n = knot_n[j]
        kind = knot_kind[j]
        i = segment(knot_t[j], n, t)
        t0, inv_T, q0, dq = segment_coefficients(knot_t[j], knot_q[j], n, i)
        if dq == 0.0 and (n < 2 or i == n - 2 or t + dt < knot_t[j, i + 1]):
            for k in range(3):  # held still over the whole period
                stage[0, j, k] = q0
                stage[1, j, k] = 0.0
        else:
            for k in range(3):
                tk = t + 0.5 * k * dt
                if i < n - 2 and tk >= knot_t[j, i + 1]:
                    while i < n - 2 and tk >= knot_t[j, i + 1]:
                        i += 1
                    t0, inv_T, q0, dq = segment_coefficients(knot_t[j], knot_q[j], n, i)
                q, w = blend(t0, inv_T, q0, dq, kind, tk)
                stage[0, j, k] = q
                stage[1, j, k] = w
        if disturbances.shape[0] > 0:  # else stage[2] keeps the zeros of period_scratch
            for m in range(n_stage):
                stage[2, j, m] = disturbance_torque(disturbances, j, t + m * half)
