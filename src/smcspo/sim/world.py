"""The physical world between two control samples: operator, plants, environment.

The control inputs are held over the period (zero-order hold) and the world is
integrated with classical RK4 in ``nsub`` equal substeps. Time-dependent inputs (the
operator's intended motion, injected disturbances) are evaluated once per period at the
``2 nsub + 1`` stage times ``t + m h/2`` that RK4 visits.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo.blocks.environment import contact_torque, disturbance_torque
from smcspo.blocks.operator import hand_torque, intended_motion
from smcspo.blocks.plants import identified_slave_accel, master_accel
from smcspo.sim.params import N_JOINTS, X_OM_M, X_OM_S, X_TH_M, X_TH_S


@njit(cache=True)
def world_inputs(knot_t, knot_q, knot_n, knot_kind, disturbances, t, dt, nsub, stage):
    """Fill ``stage[0|1|2, j, m]`` with the intended angle, intended rate and injected
    torque of joint ``j`` at the RK4 stage times ``t + m dt/(2 nsub)``."""
    half = 0.5 * dt / nsub
    for m in range(2 * nsub + 1):
        tm = t + m * half
        for j in range(N_JOINTS):
            q, w = intended_motion(knot_t[j], knot_q[j], knot_n[j], knot_kind[j], tm)
            stage[0, j, m] = q
            stage[1, j, m] = w
            stage[2, j, m] = disturbance_torque(disturbances, j, tm)


#: Rows of the per-period coefficient table ``W[row, joint]`` of the world.
W_K_H, W_B_H, W_INV_J_M, W_B_M, W_INV_J_S, W_B_S = range(6)


@njit(cache=True)
def world_coefficients(P, W):
    """Copy the true plant's and the hand's coefficients into the plain table ``W``
    (6, 3): the RK4 stages read plain floats instead of records."""
    for j in range(N_JOINTS):
        p = P[j]
        W[W_K_H, j] = p.K_h
        W[W_B_H, j] = p.B_h
        W[W_INV_J_M, j] = 1.0 / p.J_m_true
        W[W_B_M, j] = p.B_m_true
        W[W_INV_J_S, j] = 1.0 / p.J_s_true
        W[W_B_S, j] = p.B_s_true


@njit(cache=True, inline="always")
def world_rhs(W, obstacles, stage, m, x, u_m, u_s, dx):
    """Derivative of the world state at stage ``m``: operator -> master; slave <- environment."""
    has_contact = obstacles.shape[0] > 0
    for j in range(N_JOINTS):
        th_m = x[X_TH_M + j]
        om_m = x[X_OM_M + j]
        th_s = x[X_TH_S + j]
        om_s = x[X_OM_S + j]
        tau_h = hand_torque(W[W_K_H, j], W[W_B_H, j], stage[0, j, m], stage[1, j, m], th_m, om_m)
        tau_e = stage[2, j, m]
        if has_contact:
            tau_e += contact_torque(obstacles, j, th_s, om_s)
        dx[X_TH_M + j] = om_m
        dx[X_OM_M + j] = master_accel(W[W_INV_J_M, j], W[W_B_M, j], om_m, u_m[j], tau_h)
        dx[X_TH_S + j] = om_s
        dx[X_OM_S + j] = identified_slave_accel(W[W_INV_J_S, j], W[W_B_S, j], om_s, u_s[j], tau_e)


@njit(cache=True)
def integrate_world(P, obstacles, stage, x, u_m, u_s, dt, nsub, rk):
    """Advance ``x`` (in place) over one control period: ``nsub`` RK4 steps.

    ``rk`` is scratch of shape ``(5, len(x))``.
    """
    W = np.empty((6, N_JOINTS))
    world_coefficients(P, W)
    h = dt / nsub
    n = x.shape[0]
    k1 = rk[0]
    k2 = rk[1]
    k3 = rk[2]
    k4 = rk[3]
    xt = rk[4]
    for i in range(nsub):
        m = 2 * i
        world_rhs(W, obstacles, stage, m, x, u_m, u_s, k1)
        for q in range(n):
            xt[q] = x[q] + 0.5 * h * k1[q]
        world_rhs(W, obstacles, stage, m + 1, xt, u_m, u_s, k2)
        for q in range(n):
            xt[q] = x[q] + 0.5 * h * k2[q]
        world_rhs(W, obstacles, stage, m + 1, xt, u_m, u_s, k3)
        for q in range(n):
            xt[q] = x[q] + h * k3[q]
        world_rhs(W, obstacles, stage, m + 2, xt, u_m, u_s, k4)
        for q in range(n):
            x[q] += h / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
