"""The summary's reductions, one log row at a time: the kernels behind
:class:`smcspo.analysis.summary.Metrics`.

:func:`accumulate_period` adds one period's log row to the accumulators. The same
function reduces a whole log in memory (:func:`reduce_log`, which ``Metrics.add``
calls) and, inlined into the loop, a run that keeps no log at all
(:func:`smcspo.sim.loop.run_reduced`, the sweeps' fast path): both give the same
numbers bit for bit, since each period is added in the same order with the same
operations.

Accumulators (all float arrays, updated in place):

- ``r``: ``(N_R, 3)`` per-joint maxima, sums of squares and period counts (rows ``R_*``);
- ``h``: ``(5, 2)`` extremes of the hydraulic rows per cylinder joint (``H_*``: max p1,
  max p2, min p1, min p2, max |valve_V|), NaN spreading as in ``np.max``; ``(0, 2)``
  on the identified slave;
- ``ring``: ``(m, 2, 3)`` the last ``m`` periods' ``[theta_s, theta_m]``, period ``k``
  at ``k % m`` (the final window :func:`smcspo.analysis.summary.final_oscillation`
  judges).
"""

from __future__ import annotations

from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT
from smcspo.sim.params import (
    L_P1, L_P2, L_PERT_M, L_PERT_S, L_TAU_CONTACT, L_TAU_DIST, L_TAU_E, L_TAU_E_HAT,
    L_TAU_H, L_THETA_M, L_THETA_S, L_U_S, L_VALVE_V, logs_channel, logs_hydraulic,
)

#: Rows of ``r``.
(R_MAX_ERR, R_ARG_ERR, R_SQ_ERR, R_MAX_TH_M, R_MAX_TAU_E, R_SQ_EST, R_MAX_PERT_M,
 R_MAX_PERT_S, R_N_CONTACT, R_SQ_EST_CONTACT, R_MAX_EST_CONTACT, R_MAX_TAU_CONTACT,
 R_SQ_TRANSP_CONTACT, R_N_FREE, R_SQ_EST_FREE, R_MAX_EST_FREE, R_N_STOP_S,
 R_N_STOP_M, R_N_DIST, R_FIRST_STOP, R_N_SAT, R_FIRST_SAT, R_LAST_CONTACT,
 R_MAX_DRIFT) = range(24)
N_R = 24
#: Rows of ``h``.
H_MAX_P1, H_MAX_P2, H_MIN_P1, H_MIN_P2, H_MAX_VALVE = range(5)
N_H = 5


@njit(cache=True, inline="always", **NO_REFCOUNT)
def accumulate_period(row, k, slot, r, h, ring, k_f, stops):
    """Add period ``k``'s log row ``row`` (``(rows, 3)``, a layout of
    :data:`smcspo.sim.params.LOG_LAYOUTS`)
    to ``r``, ``h`` and ``ring`` (see the module; ``slot = k % len(ring)``, which the
    loop counts rather than divides for). ``k_f``: the force scale per joint (eq. 40);
    ``stops``: ``(6, 3)`` end-stop angles ``[lo_s, hi_s, lo_m, hi_m]`` [rad], then the
    thresholds at which ``|u_s|`` [N m] and, on the hydraulic slave, ``|valve_V|`` [V]
    count as saturated (rows ``R_N_SAT``, ``R_FIRST_SAT``: periods at the limit, and
    the first such period + 1).

    With a ``[channel]`` (the log's last rows, ``CHANNEL_LOG_SIGNALS``) row
    ``R_MAX_DRIFT`` keeps the largest TDPA drift of the slave's reference.

    Contact: the obstacles' torque (end stops included) is non-zero (row
    ``R_LAST_CONTACT``: the last such period + 1); free motion: the whole external
    torque (contact and injected) is zero."""
    for j in range(r.shape[1]):
        th_s = row[L_THETA_S, j]
        th_m = row[L_THETA_M, j]
        e = th_s - th_m
        ae = abs(e)
        if ae > r[R_MAX_ERR, j]:
            r[R_MAX_ERR, j] = ae
            r[R_ARG_ERR, j] = k
        r[R_SQ_ERR, j] += e * e
        r[R_MAX_TH_M, j] = max(r[R_MAX_TH_M, j], abs(th_m))
        te = row[L_TAU_E, j]
        teh = row[L_TAU_E_HAT, j]
        r[R_MAX_TAU_E, j] = max(r[R_MAX_TAU_E, j], abs(te))
        d = teh - te
        r[R_SQ_EST, j] += d * d
        r[R_MAX_PERT_M, j] = max(r[R_MAX_PERT_M, j], abs(row[L_PERT_M, j]))
        r[R_MAX_PERT_S, j] = max(r[R_MAX_PERT_S, j], abs(row[L_PERT_S, j]))
        if row[L_TAU_CONTACT, j] != 0.0:
            r[R_N_CONTACT, j] += 1.0
            r[R_LAST_CONTACT, j] = k + 1.0  # 0: never
            r[R_SQ_EST_CONTACT, j] += d * d
            r[R_MAX_EST_CONTACT, j] = max(r[R_MAX_EST_CONTACT, j], abs(d))
            r[R_MAX_TAU_CONTACT, j] = max(r[R_MAX_TAU_CONTACT, j], abs(te))
            g = row[L_TAU_H, j] - k_f[j] * te  # felt against meant (eq. 40 at rest)
            r[R_SQ_TRANSP_CONTACT, j] += g * g
        elif te == 0.0:
            r[R_N_FREE, j] += 1.0
            r[R_SQ_EST_FREE, j] += teh * teh
            r[R_MAX_EST_FREE, j] = max(r[R_MAX_EST_FREE, j], abs(teh))
        if row[L_TAU_DIST, j] != 0.0:
            r[R_N_DIST, j] += 1.0
        stop = False
        if th_s < stops[0, j] or th_s > stops[1, j]:
            r[R_N_STOP_S, j] += 1.0
            stop = True
        if th_m < stops[2, j] or th_m > stops[3, j]:
            r[R_N_STOP_M, j] += 1.0
            stop = True
        if stop and r[R_FIRST_STOP, j] == 0.0:
            r[R_FIRST_STOP, j] = k + 1.0  # 0: never
        sat = abs(row[L_U_S, j]) >= stops[4, j]
        # a valve row in the hydraulic layouts only (an identified log with a channel's
        # rows has more rows than N_LOG, and no valve)
        if logs_hydraulic(row.shape[0]) and abs(row[L_VALVE_V, j]) >= stops[5, j]:
            sat = True
        if sat:
            r[R_N_SAT, j] += 1.0
            if r[R_FIRST_SAT, j] == 0.0:
                r[R_FIRST_SAT, j] = k + 1.0  # 0: never
        ring[slot, 0, j] = th_s
        ring[slot, 1, j] = th_m
    n = row.shape[0]
    if logs_channel(n):  # a [channel]: its drift, the last row
        for j in range(r.shape[1]):
            r[R_MAX_DRIFT, j] = max(r[R_MAX_DRIFT, j], abs(row[n - 1, j]))
    if h.shape[0] and logs_hydraulic(row.shape[0]):
        for c in range(h.shape[1]):
            j = c + 1  # the cylinder joints: link2, end effector
            _max_into(h, H_MAX_P1, c, row[L_P1, j])
            _max_into(h, H_MAX_P2, c, row[L_P2, j])
            _min_into(h, H_MIN_P1, c, row[L_P1, j])
            _min_into(h, H_MIN_P2, c, row[L_P2, j])
            _max_into(h, H_MAX_VALVE, c, abs(row[L_VALVE_V, j]))


@njit(cache=True, inline="always", **NO_REFCOUNT)
def _max_into(h, i, c, v):
    """``h[i, c] = max(h[i, c], v)``, a NaN on either side giving NaN (``np.max``)."""
    if h[i, c] == h[i, c] and not v <= h[i, c]:
        h[i, c] = v


@njit(cache=True, inline="always", **NO_REFCOUNT)
def _min_into(h, i, c, v):
    """``h[i, c] = min(h[i, c], v)``, a NaN on either side giving NaN (``np.min``)."""
    if h[i, c] == h[i, c] and not v >= h[i, c]:
        h[i, c] = v


@njit(cache=True, **NO_REFCOUNT)
def reduce_log(log, k0, r, h, ring, k_f, stops):
    """:func:`accumulate_period` over the periods ``k0, k0 + 1, ...`` of a log
    ``(period, signal, joint)``: passes over consecutive chunks give the numbers, bit
    for bit, of one pass over the whole log."""
    m = ring.shape[0]
    for k in range(log.shape[0]):
        accumulate_period(log[k], k0 + k, (k0 + k) % m, r, h, ring, k_f, stops)
