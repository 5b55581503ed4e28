"""The world on the hydraulic slave (eq. 2-4 and Appendix A, the cylinders sharing the
supply) over one control period, commands held.

The master with the operator's hand takes one exact step (:mod:`smcspo.world.master`);
the slave's coupled states (joints, spools, chambers, supply) take error-controlled
Dormand-Prince 5(4) steps by default (:mod:`smcspo.world.integrators.dopri5`), or ``nsub``
fixed RK4 steps (:mod:`smcspo.world.integrators.rk4`) for a constant cost per period.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT
from smcspo.world.environment import contact_torque, disturbance_torque, next_breakpoint
from smcspo.world.hydraulics import (
    N_HELD, Z_CYL, Z_P1, Z_P2, Z_PS, Z_VV, Z_XV, slave_input_rhs, slave_state_rhs,
)
from smcspo.world.integrators.dopri5 import (
    DP5_A, DP5_C, DP5_E, ERR_GROWS_MOST, FAC_MAX, FAC_MIN, H_MIN, MAX_STEPS, SAFETY,
)
from smcspo.world.integrators.rk4 import RK4_A
from smcspo.world.master import integrate_masters
from smcspo.world.params import I_ACCEPTED, I_H, I_REJECTED, N_JOINTS, X_OM_S, X_TH_S, X_Z

#: Rows of the hydraulic world's scratch ``work`` (:func:`smcspo.sim.loop.period_scratch`):
#: seven stage derivatives, the trial state, the error scales, and the injected/external
#: torques of a stage (first three entries; the entries from ``X_TH_S`` on take a step's
#: error ratios). What the adaptive steps carry to the next
#: period is the state ``integ``; the scratch keeps only what saves work at the next
#: period's start, checked before use: the last stage's derivative at the state the
#: period ended on (the next first stage but for the inputs' terms, which its entries
#: ``[:N_HELD]`` hold, :func:`hydraulic_world_rhs`), valid while ``work[W_TAU, W_HELD]``
#: is 1 and the trial state ``work[W_XT]`` is the world's state.
W_XT, W_SCALE, W_TAU = 7, 8, 9
W_HELD = N_JOINTS
N_WORK = 10
@njit(cache=True, inline="always", **NO_REFCOUNT)
def hydraulic_world_rhs(obstacles, cyl, sup, x, cmd, tau_e, dx):
    """Derivatives of the hydraulic slave's states (``x[X_TH_S:]``, into ``dx[X_TH_S:]``):
    the physical slave (:func:`smcspo.world.hydraulics.hydraulic_slave_rhs`) loaded by
    the environment; ``dx[:N_HELD]`` (the masters' entries, which this integrator does
    not use) receives the terms the inputs act on
    (:func:`smcspo.world.hydraulics.slave_state_rhs`), for :func:`hydraulic_input_rhs`.

    ``x``, ``dx``: ``(N_X + N_Z,)``; ``cmd``: the slave's actuator commands (base motor
    torque [N m], valve volts); ``tau_e``: (3,), the injected torques on entry, the
    external torques (injected plus contact) on return.
    """
    held = slave_state_rhs(cyl, sup, x[X_TH_S:X_TH_S + N_JOINTS],
                           x[X_OM_S:X_OM_S + N_JOINTS], x[X_Z:], dx[X_TH_S:X_TH_S + N_JOINTS],
                           dx[X_Z:])
    dx[0], dx[1], dx[2], dx[3], dx[4] = held  # N_HELD terms, within the masters' X_TH_S
    hydraulic_input_rhs(obstacles, cyl, sup, x, cmd, tau_e, dx)


@njit(cache=True, inline="always", **NO_REFCOUNT)
def hydraulic_input_rhs(obstacles, cyl, sup, x, cmd, tau_e, dx):
    """The entries of :func:`hydraulic_world_rhs` that the inputs (``cmd``, the injected
    torques ``tau_e``, the contacts) act on, from the terms ``dx[:N_HELD]`` it stored
    for the state ``x``: the joints' and the spools' accelerations, in place."""
    if obstacles.shape[0] > 0:
        for j in range(N_JOINTS):
            tau_e[j] += contact_torque(obstacles, j, x[X_TH_S + j], x[X_OM_S + j])
    slave_input_rhs(cyl, sup, x[X_OM_S:X_OM_S + N_JOINTS], x[X_Z:], cmd, tau_e, dx[0], dx[1],
                    dx[2], dx[3], dx[4], dx[X_OM_S:X_OM_S + N_JOINTS], dx[X_Z:])


@njit(cache=True, inline="always")
def stage_state(A, st, h, x, work, xt, lo, n):
    """A Runge-Kutta stage's state ``xt = x + h sum_r A[st, r] k_r`` over ``r < st``
    (``k_r = work[r]``), entries ``lo:n``; the sum in that order, written out for each
    stage so that each entry is one expression of the stage's coefficients."""
    k0, k1, k2, k3, k4, k5 = work[0], work[1], work[2], work[3], work[4], work[5]
    if st == 1:
        a0 = A[1, 0]
        for q in range(lo, n):
            xt[q] = x[q] + h * (0.0 + a0 * k0[q])
    elif st == 2:
        a0, a1 = A[2, 0], A[2, 1]
        for q in range(lo, n):
            xt[q] = x[q] + h * ((0.0 + a0 * k0[q]) + a1 * k1[q])
    elif st == 3:
        a0, a1, a2 = A[3, 0], A[3, 1], A[3, 2]
        for q in range(lo, n):
            xt[q] = x[q] + h * (((0.0 + a0 * k0[q]) + a1 * k1[q]) + a2 * k2[q])
    elif st == 4:
        a0, a1, a2, a3 = A[4, 0], A[4, 1], A[4, 2], A[4, 3]
        for q in range(lo, n):
            xt[q] = x[q] + h * ((((0.0 + a0 * k0[q]) + a1 * k1[q]) + a2 * k2[q])
                                + a3 * k3[q])
    elif st == 5:
        a0, a1, a2, a3, a4 = A[5, 0], A[5, 1], A[5, 2], A[5, 3], A[5, 4]
        for q in range(lo, n):
            xt[q] = x[q] + h * (((((0.0 + a0 * k0[q]) + a1 * k1[q]) + a2 * k2[q])
                                 + a3 * k3[q]) + a4 * k4[q])
    else:
        a0, a1, a2, a3, a4, a5 = A[6, 0], A[6, 1], A[6, 2], A[6, 3], A[6, 4], A[6, 5]
        for q in range(lo, n):
            xt[q] = x[q] + h * ((((((0.0 + a0 * k0[q]) + a1 * k1[q]) + a2 * k2[q])
                                  + a3 * k3[q]) + a4 * k4[q]) + a5 * k5[q])


@njit(cache=True, inline="always")
def error_scales(cyl, sup, scale):
    """Per-state scales of the step-size control: 1 rad, 1 rad/s, a full spool stroke,
    the spool's ``w_v`` strokes per second, the relief pressure (the tolerance is relative
    to ``scale + |x|``)."""
    for j in range(N_JOINTS):
        scale[X_TH_S + j] = 1.0
        scale[X_OM_S + j] = 1.0
    for k in range(2):
        o = X_Z + Z_CYL * k
        scale[o + Z_XV] = 1.0
        scale[o + Z_VV] = cyl[k].w_v
        scale[o + Z_P1] = sup[0].p_relief
        scale[o + Z_P2] = sup[0].p_relief
    scale[X_Z + Z_PS] = sup[0].p_relief


@njit(cache=True, **NO_REFCOUNT)
def integrate_hydraulic_world(P, cyl, sup, obstacles, disturbances, stage, x, integ, u_m,
                              cmd, t, dt, nsub, tol, work):
    """Advance ``x`` (``N_X + N_Z`` states, in place) over the control period ``[t, t +
    dt]`` on the hydraulic slave, inputs held: the masters exactly
    (:func:`integrate_masters`), the slave's coupled state by

    - ``tol > 0``: error-controlled Dormand-Prince 5(4) steps (:data:`DP5_A`), each
      step's local error at most ``tol (scale + |x|)`` in every state
      (:func:`error_scales`); the step size is carried from period to period in the
      state ``integ`` (:data:`smcspo.world.params.I_H`, with the step counts), the
      period's last step is shortened to end on ``t + dt``, and a step
      ends on an injected torque's start or end (:func:`next_breakpoint`), the torques
      evaluated at each stage's time;
    - ``tol == 0``: ``nsub`` classical RK4 steps (constant cost, for real time), the
      torques taken from ``stage[2]`` (:func:`world_inputs`).

    See docs/hydraulic-model.md, "Integration", for the accuracy and cost of both.

    ``work``: scratch of shape ``(N_WORK, N_X + N_Z)`` (rows :data:`W_XT` ...), owned by
    the caller so that a period allocates nothing; with adaptive steps it keeps the last
    stage for the next period's first (:data:`W_HELD`): a caller passes the same
    ``work`` from period to period of one plant (``cyl``, ``sup``), or a fresh one (zeros). Both methods go through one call site
    of the right-hand side, inlined there: each call site is a copy of the whole
    hydraulic model for Numba to compile.
    """
    integrate_masters(P, stage, x, u_m, dt, nsub)
    n = x.shape[0]
    xt = work[W_XT]
    tau_e = work[W_TAU, :N_JOINTS]
    adaptive = tol > 0.0
    if adaptive:
        A, ns = DP5_A, 7
        scale = work[W_SCALE]
        error_scales(cyl, sup, scale)
        h = integ[I_H]
        if not (0.0 < h < dt):
            h = dt
    else:
        A, ns = RK4_A, 4
        h = dt / nsub
    # the last period's last stage was at this state (first same as last but for the
    # inputs, which have changed): the first stage takes only the inputs' terms anew
    held = adaptive and work[W_TAU, W_HELD] == 1.0
    if held:
        for q in range(X_TH_S, n):
            if xt[q] != x[q] or math.copysign(1.0, xt[q]) != math.copysign(1.0, x[q]):
                held = False
                break
    work[W_TAU, W_HELD] = 0.0
    s = 0.0  # time into the period
    i = 0  # steps tried in this period
    have_k1 = False  # work[0] holds f at (t + s, x)
    rejected = False
    cut = last = False
    tb = tb_left = t_floor = -np.inf
    breaks = adaptive and disturbances.shape[0] > 0
    while True:
        h_try = h  # the step size control's proposal
        if adaptive:
            if s + 1.01 * h >= dt:
                h = dt - s
                last = True
            cut = False
            if breaks:
                # an injected torque that starts or ends within the step: the step ends on
                # it, its stages there see the torque before the jump, the next one after
                tb = next_breakpoint(disturbances, -1, t + s, t + s + h)
                if tb <= t + s + h:
                    cut = True
                    if tb < t + s + h:
                        h = tb - (t + s)
                        last = False
                    tb_left = np.nextafter(tb, -np.inf)
        for st in range(ns):
            if st == 0:
                if have_k1:
                    continue
                if not held:
                    for q in range(X_TH_S, n):
                        xt[q] = x[q]
            else:
                stage_state(A, st, h, x, work, xt, X_TH_S, n)
            if breaks:
                ts = max(t + s + DP5_C[st] * h, t_floor)
                if cut:
                    ts = min(ts, tb_left)
                for j in range(N_JOINTS):
                    tau_e[j] = disturbance_torque(disturbances, j, ts)
            elif adaptive:
                for j in range(N_JOINTS):
                    tau_e[j] = 0.0
            else:
                for j in range(N_JOINTS):
                    tau_e[j] = stage[2, j, 2 * i + (st + 1) // 2]
            if held:  # st == 0: work[0] is the last period's last stage
                for q in range(N_HELD):
                    work[0, q] = work[6, q]
                hydraulic_input_rhs(obstacles, cyl, sup, xt, cmd, tau_e, work[0])
                held = False
            else:
                hydraulic_world_rhs(obstacles, cyl, sup, xt, cmd, tau_e, work[st])
        if not adaptive:
            k1, k2, k3, k4 = work[0], work[1], work[2], work[3]
            for q in range(X_TH_S, n):
                x[q] += h / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
            i += 1
            if i == nsub:
                return
            continue
        # the 7th stage was evaluated at the 5th-order solution xt (DP5_A's last row)
        ratio = work[W_TAU]  # its entries from X_TH_S on
        e0, e1, e2, e3, e4, e5, e6 = (DP5_E[0], DP5_E[1], DP5_E[2], DP5_E[3], DP5_E[4],
                                      DP5_E[5], DP5_E[6])
        k0, k1, k2, k3, k4, k5, k6 = work[0], work[1], work[2], work[3], work[4], work[5], work[6]
        for q in range(X_TH_S, n):
            e = ((((((0.0 + e0 * k0[q]) + e1 * k1[q]) + e2 * k2[q]) + e3 * k3[q])
                  + e4 * k4[q]) + e5 * k5[q]) + e6 * k6[q]
            ratio[q] = abs(h * e) / (tol * (scale[q] + max(abs(x[q]), abs(xt[q]))))
        err = 0.0
        for q in range(X_TH_S, n):
            e = ratio[q]
            if e > err or e != e:  # a NaN sticks
                err = e
        i += 1
        have_k1 = True  # work[0] is still f(x) at t + s if the step is rejected
        if err <= 1.0:
            for q in range(X_TH_S, n):
                x[q] = xt[q]
                work[0, q] = work[6, q]  # first same as last
            integ[I_ACCEPTED] += 1.0
            fac = FAC_MAX if err <= ERR_GROWS_MOST else min(FAC_MAX, SAFETY * err ** -0.2)
            if rejected:
                fac = min(fac, 1.0)
            if last:
                # carry what the control asked for before the step was cut to the period
                integ[I_H] = min(dt, h_try, h * fac)
                work[W_TAU, W_HELD] = 1.0  # work[6] is f at x (the state), work[W_XT] = x
                return
            s += h
            if cut:
                have_k1 = False  # the last stage saw the torque before the jump
                t_floor = tb
                h = h_try
            else:
                h *= fac
            rejected = False
        else:
            integ[I_REJECTED] += 1.0
            if not (err == err) or i >= MAX_STEPS or h < H_MIN * dt:
                x[X_Z + Z_PS] = np.nan
                return
            last = False
            rejected = True
            h *= max(FAC_MIN, SAFETY * err ** -0.2)
