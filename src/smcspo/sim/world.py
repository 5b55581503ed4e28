"""The physical world between two control samples: operator, plants, environment.

The control inputs are held over the period (zero-order hold) and the world is
integrated with classical RK4 in ``nsub`` equal substeps. Time-dependent inputs (the
operator's intended motion, injected disturbances) are evaluated once per period at the
``2 nsub + 1`` stage times ``t + m h/2`` that RK4 visits.

Two integrators, one per slave model: :func:`integrate_world` (identified model, eq. 48:
the joints decouple and are stepped one by one, in scalars) and
:func:`integrate_hydraulic_world` (physical model, eq. 2-4 and Appendix A: one coupled
RK4 over the whole state, the cylinders sharing the supply).
"""

from __future__ import annotations

from numba import njit

import numpy as np

from smcspo.blocks.environment import contact_torque, disturbance_torque
from smcspo.blocks.hydraulics import hydraulic_slave_rhs
from smcspo.blocks.operator import blend, hand_torque, segment, segment_coefficients
from smcspo.blocks.plants import identified_slave_accel, master_accel
from smcspo.sim.params import N_JOINTS, X_OM_M, X_OM_S, X_TH_M, X_TH_S, X_Z


#: Floating-point licences for the identified world's RK4: fused multiply-add and
#: reassociation; no "nnan"/"ninf", so non-finite states still reach the divergence check.
FAST = {"contract", "reassoc", "nsz", "arcp"}


@njit(cache=True)
def world_inputs(knot_t, knot_q, knot_n, knot_kind, disturbances, t, dt, nsub, stage):
    """Fill ``stage[0|1|2, j, m]`` with the intended angle, intended rate and injected
    torque of joint ``j`` at the RK4 stage times ``t + m dt/(2 nsub)``."""
    half = 0.5 * dt / nsub
    n_stage = 2 * nsub + 1
    for j in range(N_JOINTS):
        n = knot_n[j]
        kind = knot_kind[j]
        i = segment(knot_t[j], n, t)
        t0, inv_T, q0, dq = segment_coefficients(knot_t[j], knot_q[j], n, i)
        t_last = t + (n_stage - 1) * half
        if dq == 0.0 and (n < 2 or i == n - 2 or t_last < knot_t[j, i + 1]):
            for m in range(n_stage):  # held still over the whole period
                stage[0, j, m] = q0
                stage[1, j, m] = 0.0
        else:
            for m in range(n_stage):
                tm = t + m * half
                if i < n - 2 and tm >= knot_t[j, i + 1]:
                    while i < n - 2 and tm >= knot_t[j, i + 1]:
                        i += 1
                    t0, inv_T, q0, dq = segment_coefficients(knot_t[j], knot_q[j], n, i)
                q, w = blend(t0, inv_T, q0, dq, kind, tm)
                stage[0, j, m] = q
                stage[1, j, m] = w
        for m in range(n_stage):
            stage[2, j, m] = 0.0
        if disturbances.shape[0] > 0:
            for m in range(n_stage):
                stage[2, j, m] = disturbance_torque(disturbances, j, t + m * half)


@njit(cache=True, inline="always", fastmath=FAST)
def joint_rhs(K_h, B_h, inv_J_m, B_m, inv_J_s, B_s, obstacles, with_contact, j,
              q_int, w_int, tau_d, th_m, om_m, th_s, om_s, u_m, u_s):
    """Derivatives ``(th_m', om_m', th_s', om_s')`` of one joint: the operator's hand
    drives the master (eq. 38), the environment loads the slave (eq. 39)."""
    tau_h = hand_torque(K_h, B_h, q_int, w_int, th_m, om_m)
    tau_e = tau_d
    if with_contact:
        tau_e += contact_torque(obstacles, j, th_s, om_s)
    return (om_m, master_accel(inv_J_m, B_m, om_m, u_m, tau_h),
            om_s, identified_slave_accel(inv_J_s, B_s, om_s, u_s, tau_e))


@njit(cache=True, fastmath=FAST)
def integrate_joint(p, obstacles, with_contact, stage, j, x, um, us, h, nsub):
    """``nsub`` classical RK4 steps of one joint's four states, in scalars."""
    K_h = p.K_h
    B_h = p.B_h
    inv_J_m = 1.0 / p.J_m_true
    B_m = p.B_m_true
    inv_J_s = 1.0 / p.J_s_true
    B_s = p.B_s_true
    h2 = 0.5 * h
    h6 = h / 6.0
    a = x[X_TH_M + j]
    b = x[X_OM_M + j]
    c = x[X_TH_S + j]
    d = x[X_OM_S + j]
    for i in range(nsub):
        m = 2 * i
        a1, b1, c1, d1 = joint_rhs(K_h, B_h, inv_J_m, B_m, inv_J_s, B_s, obstacles,
                                   with_contact, j, stage[0, j, m], stage[1, j, m],
                                   stage[2, j, m], a, b, c, d, um, us)
        q = stage[0, j, m + 1]
        w = stage[1, j, m + 1]
        td = stage[2, j, m + 1]
        a2, b2, c2, d2 = joint_rhs(K_h, B_h, inv_J_m, B_m, inv_J_s, B_s, obstacles,
                                   with_contact, j, q, w, td, a + h2 * a1, b + h2 * b1,
                                   c + h2 * c1, d + h2 * d1, um, us)
        a3, b3, c3, d3 = joint_rhs(K_h, B_h, inv_J_m, B_m, inv_J_s, B_s, obstacles,
                                   with_contact, j, q, w, td, a + h2 * a2, b + h2 * b2,
                                   c + h2 * c2, d + h2 * d2, um, us)
        a4, b4, c4, d4 = joint_rhs(K_h, B_h, inv_J_m, B_m, inv_J_s, B_s, obstacles,
                                   with_contact, j, stage[0, j, m + 2], stage[1, j, m + 2],
                                   stage[2, j, m + 2], a + h * a3, b + h * b3,
                                   c + h * c3, d + h * d3, um, us)
        a += h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        b += h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        c += h6 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
        d += h6 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
    x[X_TH_M + j] = a
    x[X_OM_M + j] = b
    x[X_TH_S + j] = c
    x[X_OM_S + j] = d


@njit(cache=True, fastmath=FAST)
def integrate_world(P, obstacles, stage, x, u_m, u_s, dt, nsub):
    """Advance ``x`` (in place) over one control period: ``nsub`` classical RK4 steps.

    On the identified model the joints are decoupled, so each joint's four states are
    integrated on their own, in scalars; a joint without obstacles takes a copy of the
    step compiled without the contact model (the mere presence of the contact loop in
    the stages costs about 3x in speed).
    """
    h = dt / nsub
    for j in range(N_JOINTS):
        touching = False
        for i in range(obstacles.shape[0]):
            if int(obstacles[i, 0]) == j:
                touching = True
        if touching:
            integrate_joint(P[j], obstacles, True, stage, j, x, u_m[j], u_s[j], h, nsub)
        else:
            integrate_joint(P[j], obstacles, False, stage, j, x, u_m[j], u_s[j], h, nsub)


@njit(cache=True)
def hydraulic_world_rhs(P, cyl, sup, obstacles, stage, m, x, u_m, cmd, tau_e, dx):
    """Derivatives of the whole world on the hydraulic slave at RK4 stage time ``m``:
    masters (eq. 38) driven by the hand, the physical slave
    (:func:`smcspo.blocks.hydraulics.hydraulic_slave_rhs`) loaded by the environment.

    ``x``, ``dx``: ``(N_X + N_Z,)``; ``cmd``: the slave's actuator commands (base motor
    torque [N m], valve volts); ``tau_e``: scratch (3,), the external torques.
    """
    for j in range(N_JOINTS):
        p = P[j]
        th_m = x[X_TH_M + j]
        om_m = x[X_OM_M + j]
        tau_h = hand_torque(p.K_h, p.B_h, stage[0, j, m], stage[1, j, m], th_m, om_m)
        dx[X_TH_M + j] = om_m
        dx[X_OM_M + j] = master_accel(1.0 / p.J_m_true, p.B_m_true, om_m, u_m[j], tau_h)
        te = stage[2, j, m]
        if obstacles.shape[0] > 0:
            te += contact_torque(obstacles, j, x[X_TH_S + j], x[X_OM_S + j])
        tau_e[j] = te
    hydraulic_slave_rhs(cyl, sup, x[X_TH_S:X_TH_S + N_JOINTS], x[X_OM_S:X_OM_S + N_JOINTS],
                        x[X_Z:], cmd, tau_e, dx[X_TH_S:X_TH_S + N_JOINTS],
                        dx[X_OM_S:X_OM_S + N_JOINTS], dx[X_Z:])


@njit(cache=True)
def integrate_hydraulic_world(P, cyl, sup, obstacles, stage, x, u_m, cmd, dt, nsub, work):
    """Advance ``x`` (``N_X + N_Z`` states, in place) over one control period on the
    hydraulic slave: ``nsub`` classical RK4 steps of the coupled state, inputs held.

    ``work``: scratch of shape ``(6, N_X + N_Z)`` (the stages, the trial state and the
    external torques), owned by the caller so that a period allocates nothing.
    """
    n = x.shape[0]
    h = dt / nsub
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xt = work[4]
    tau_e = work[5, :N_JOINTS]
    for i in range(nsub):
        m = 2 * i
        hydraulic_world_rhs(P, cyl, sup, obstacles, stage, m, x, u_m, cmd, tau_e, k1)
        for q in range(n):
            xt[q] = x[q] + 0.5 * h * k1[q]
        hydraulic_world_rhs(P, cyl, sup, obstacles, stage, m + 1, xt, u_m, cmd, tau_e, k2)
        for q in range(n):
            xt[q] = x[q] + 0.5 * h * k2[q]
        hydraulic_world_rhs(P, cyl, sup, obstacles, stage, m + 1, xt, u_m, cmd, tau_e, k3)
        for q in range(n):
            xt[q] = x[q] + h * k3[q]
        hydraulic_world_rhs(P, cyl, sup, obstacles, stage, m + 2, xt, u_m, cmd, tau_e, k4)
        for q in range(n):
            x[q] += h / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
