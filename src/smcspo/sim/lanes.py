"""Several runs of the identified slave side by side in one compiled loop: a sweep's runs
in SIMD lanes (issue 16).

:func:`smcspo.sim.loop.run_reduced` runs one run's periods; its stations loop over the
joints with record parameters, and a division checks its divisor, so none of it
vectorizes across runs (docs/performance.md, "What lanes would buy"). Here each joint of
each run is a *lane*: on the identified slave with the ideal channel the three joints'
loops (master, channel, slave, world) are independent, so lane ``n = j L + r`` (joint
``j`` of run ``r`` of ``L``) carries one joint's whole bilateral loop. Every parameter
and state is a row over the lanes (a structure of arrays), the innermost loop runs over
the lanes, and the kernel is compiled with IEEE division (``error_model="numpy"``):
LLVM then advances four lanes per instruction.

The arithmetic is the stations' and the world's own inline kernels
(:func:`~smcspo.control.spo.spo_rhs`, :func:`~smcspo.control.sliding_mode.smcspo_control`,
:func:`~smcspo.control.impedance.impedance_control`,
:func:`~smcspo.control.reference.desired_trajectory`,
:func:`~smcspo.world.sensors.measure`,
:func:`~smcspo.world.integrators.exact.exact_step_entries`,
:func:`~smcspo.world.environment.wall_torque`), given each lane's parameters as a tuple,
in :func:`smcspo.sim.loop.control_period`'s order, and the summary's reductions are
:func:`smcspo.sim.metrics.accumulate_period`'s as selects: a lane ends with the
accumulators of its run's :func:`~smcspo.sim.engine.simulate_summary`, bit for bit
(tests/test_lanes.py). What is rare runs lane by lane with the scalar code: a master near
its end stops (:func:`~smcspo.world.master.master_rk4`), a slave near an obstacle
(:func:`~smcspo.world.identified.integrate_slave_rk4`). A run that leaves its bounds
stops counting in the lanes and is run again alone (:func:`simulate_summaries`), for its
divergence report.

Covered (:func:`lanes_refusal` names what is not): the identified slave, the ideal
channel, the position-force architecture, the SPO's estimates on both stations, SMCSPO
on the slave, no injected torques and no noise on torque sensors; the runs of one batch
share the operator's motion, the obstacles, the noise draws, the period and duration.
Each run's gains, plants (``[mismatch]``), sensors and limits are its own.
"""

from __future__ import annotations

import time
from collections import namedtuple
from typing import Any, Sequence

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT
from smcspo.control.impedance import impedance_control
from smcspo.control.limits import saturate
from smcspo.control.params import (
    ARCH_FOUR_CHANNEL, ARCH_POSITION_FORCE, CTRL_SMCSPO, EST_SPO, ITF_TORQUE,
)
from smcspo.control.reference import desired_trajectory
from smcspo.control.sliding_mode import smcspo_control
from smcspo.control.spo import psi_hat, spo_rhs
from smcspo.control.state import TINY
from smcspo.sim.metrics import (
    N_R, R_ARG_ERR, R_FIRST_SAT, R_FIRST_STOP, R_LAST_CONTACT, R_MAX_ERR, R_MAX_EST_CONTACT,
    R_MAX_EST_FREE, R_MAX_PERT_M, R_MAX_PERT_S, R_MAX_TAU_CONTACT, R_MAX_TAU_E, R_MAX_TH_M,
    R_N_CONTACT, R_N_DIST, R_N_FREE, R_N_SAT, R_N_STOP_M, R_N_STOP_S, R_SQ_ERR, R_SQ_EST,
    R_SQ_EST_CONTACT, R_SQ_EST_FREE, R_SQ_TRANSP_CONTACT,
)
from smcspo.sim.params import SLOT_MASTER_OBSERVER, SLOT_SLAVE_OBSERVER
from smcspo.world.environment import wall_torque
from smcspo.world.identified import integrate_slave_rk4
from smcspo.world.inputs import world_inputs
from smcspo.world.integrators.exact import exact_step_entries
from smcspo.world.master import master_rk4
from smcspo.world.operator import hand_torque
from smcspo.world.params import N_JOINTS, N_X, X_OM_S, X_TH_S
from smcspo.world.sensors import measure

#: A lane's SPO (the fields of ``SPO_PARAMS`` the kernels read; no gravity on the
#: identified model), sliding mode and target impedance, as tuples.
_SPO = namedtuple("_SPO", "k1 k2 alpha3 eps0 J B g_amp g_phase")
_SMC = namedtuple("_SMC", "c K e")
_IMP = namedtuple("_IMP", "J_d B_d K_d th_ref")

#: Parameter rows over the lanes (``Q``).
(Q_MK1, Q_MK2, Q_MA3, Q_MEPS, Q_MJ, Q_MB, Q_JD, Q_BD, Q_KD, Q_KF, Q_THREF, Q_UMAX_M,
 Q_SK1, Q_SK2, Q_SA3, Q_SEPS, Q_SJ, Q_SB, Q_C, Q_K, Q_E, Q_UMAX_S,
 Q_FM, Q_HM, Q_FS, Q_HS) = (*range(22), 22, 26, 32, 36)
(Q_KH, Q_BH, Q_NOISE, Q_RES, Q_TH_LO, Q_TH_HI, Q_OM_MAX, Q_STOP_LO_M, Q_STOP_HI_M,
 Q_LO_S, Q_HI_S, Q_LO_M, Q_HI_M, Q_SAT_U, Q_KF_METRIC) = range(42, 57)
N_Q = 57
#: State rows (``X``): the world's joint, the master's and the slave's SPO, the slave's
#: reference state and the reaction estimate the master reflects (the slave's message).
X_LTH_M, X_LOM_M, X_LTH_S, X_LOM_S, X_M1, X_M2, X_M3, X_S1, X_S2, X_S3, X_XD, X_TEH = range(12)
N_XL = 12
#: Scratch rows (``W``) of one period.
(W_TAUC, W_V0, W_V1, W_V2, W_US, W_TH1, W_OM1, W_REACH, W_FB_M, W_FB_S, W_FAIL) = range(11)
N_W = 11
#: Where the states, the accumulators and the scratch start among the rows of ``A``.
O_X = N_Q
O_R = O_X + N_XL
O_W = O_R + N_R
N_A = O_W + N_W


#: Lanes of one batch at most: the rows of ``A`` are this many entries apart, so that
#: the vectorizer sees the rows' distances as constants.
LP = 16


@njit(cache=True, inline="always")
def _at(row, j, r):
    """Where lane ``r`` of joint ``j`` has row ``row`` in ``A``."""
    return (row * N_JOINTS + j) * LP + r


@njit(cache=True, inline="always")
def _flush(v):
    """:func:`smcspo.control.state.flush_tiny` of one value."""
    return 0.0 if abs(v) < TINY else v


#: Compile options of the lanes' kernels: IEEE division (no zero test, which would stop
#: the vectorizer), no reference counting (docs/performance.md, "What lanes would buy").
LANES = {"error_model": "numpy", **NO_REFCOUNT}


@njit(cache=True, **LANES)
def run_lanes(A, ring, Pw, obstacles, knot_t, knot_q, knot_n, knot_kind, disturbances,
              noise, dt, nsub, n_steps, ref_kind, status, done, alive, stage, xs):
    """Run ``L = len(status)`` runs side by side for ``n_steps`` periods from ``t = 0``.

    ``A`` (:data:`N_A`, 3, L): every lane's numbers, ``A[_at(row, j, r)]`` for joint ``j`` of
    run ``r``: the parameters (rows ``Q_*``), the states (``O_X + X_*``), the summary's
    accumulators (``O_R + R_*``, :mod:`smcspo.sim.metrics`) and a period's scratch
    (``O_W + W_*``), in one array so that the vectorizer need not check the rows for
    overlap; ``ring`` (m, 2, 3, L): the summary's final window (:mod:`smcspo.sim.metrics`), updated; ``Pw`` (L, 3): the
    runs' ``WORLD_JOINT`` records (read by the lane-by-lane steps near end stops and
    obstacles); ``obstacles`` ... ``noise``: the runs' shared world
    (:class:`smcspo.world.compile.World`); ``ref_kind``: the slaves' reference
    (``SLAVE_PARAMS.reference``). ``status``, ``done`` (L,) int arrays, zero on entry:
    a run that leaves its bounds gets :func:`smcspo.sim.loop.check_state`'s status and
    the periods done, its last included (its lanes' numbers are then meaningless).
    Scratch (:func:`lane_scratch`): ``alive`` (L,) int ones,
    ``stage`` (3, 3, 2 nsub + 1) zeros, ``xs`` (12,).

    Each loop over the lanes is a function of its own (:func:`_contact`,
    :func:`_period`, :func:`_near_obstacles`, :func:`_bounds`), whose values the
    vectorizer sees end with the loop; each counts its lanes from 0 (a lane index of
    unknown sign makes Numba's negative-index wraparound an indirect address, which
    stops the vectorizer).
    """
    n_lanes = status.shape[0]
    n_alive = n_lanes
    nz = noise.shape[0]
    m = ring.shape[0]
    kz = 0
    slot = 0
    h = dt / nsub
    for k in range(n_steps):
        t = k * dt
        world_inputs(knot_t, knot_q, knot_n, knot_kind, disturbances, t, dt, nsub, stage)
        _contact(A, ring, obstacles, slot, n_lanes)
        n_fb = _period(A, stage, noise[kz], k, dt, nsub, ref_kind, n_lanes)
        n_fb += _near_obstacles(A, obstacles, n_lanes)
        if n_fb:  # lane by lane: RK4 near the end stops and obstacles
            _fallbacks(A, Pw, obstacles, stage, xs, alive, dt, h, nsub)
        n_fail = _bounds(A, n_lanes)
        if n_fail:
            for r in range(n_lanes):
                if alive[r]:
                    code = _status(A, r)
                    if code:
                        status[r] = code
                        done[r] = k + 1
                        alive[r] = 0
                        n_alive -= 1
            if n_alive == 0:
                break
        kz += 1
        if kz == nz:
            kz = 0
        slot += 1
        if slot == m:
            slot = 0
    for r in range(n_lanes):
        if alive[r]:
            done[r] = n_steps


@njit(cache=True, **LANES)
def _contact(A, ring, obstacles, slot, L):
    """``W_TAUC``: the obstacles' torque on the lanes of joint ``j`` at the
    period's start (:func:`smcspo.world.environment.contact_torque`)."""
    for j in range(N_JOINTS):
        for r in range(L):
            A[_at(O_W + W_TAUC, j, r)] = 0.0
            ring[slot, 0, j, r] = A[_at(O_X + X_LTH_S, j, r)]  # the summary's final window
            ring[slot, 1, j, r] = A[_at(O_X + X_LTH_M, j, r)]
        for i in range(obstacles.shape[0]):
            if int(obstacles[i, 0]) != j:
                continue
            pos, side, ko, bo = obstacles[i, 1], obstacles[i, 2], obstacles[i, 3], obstacles[i, 4]
            for r in range(L):
                A[_at(O_W + W_TAUC, j, r)] += wall_torque(pos, side, ko, bo, A[_at(O_X + X_LTH_S, j, r)], A[_at(O_X + X_LOM_S, j, r)])


@njit(cache=True, **LANES)
def _period(A, stage, draws, k, dt, nsub, ref_kind, L):
    """One period of the lanes of joint ``j``, in
    :func:`smcspo.sim.loop.control_period`'s order: sensors (the draws ``dm``, ``ds``),
    master station, slave station, the summary's reductions of the period's log row,
    and the world's exact steps (the slave's kept by :func:`_near_obstacles`). Returns
    the number of masters near an end stop (``W_FB_M``: their RK4 steps left to
    :func:`_fallbacks`)."""
    kf = float(k)
    k1 = k + 1.0
    n_fb = 0
    for j in range(N_JOINTS):
        q0, q1, q2 = stage[0, j, 0], stage[0, j, 1], stage[0, j, 2]
        w0, w1, w2 = stage[1, j, 0], stage[1, j, 1], stage[1, j, 2]
        td0, td1, td2 = stage[2, j, 0], stage[2, j, nsub], stage[2, j, 2 * nsub]
        dm = draws[j]
        ds = draws[N_JOINTS + j]
        for r in range(L):
            th_m = A[_at(O_X + X_LTH_M, j, r)]
            om_m = A[_at(O_X + X_LOM_M, j, r)]
            th_s = A[_at(O_X + X_LTH_S, j, r)]
            om_s = A[_at(O_X + X_LOM_S, j, r)]
            # sensors (world.sensors.sense_angles)
            y_m = measure(th_m, A[_at(Q_NOISE, j, r)], A[_at(Q_RES, j, r)], dm)
            y_s = measure(th_s, A[_at(Q_NOISE, j, r)], A[_at(Q_RES, j, r)], ds)
            # master station (control.master.master_step: position-force, SPO)
            spm = _SPO(A[_at(Q_MK1, j, r)], A[_at(Q_MK2, j, r)], A[_at(Q_MA3, j, r)], A[_at(Q_MEPS, j, r)], A[_at(Q_MJ, j, r)],
                       A[_at(Q_MB, j, r)], 0.0, 0.0)
            h1 = A[_at(O_X + X_M1, j, r)]
            h2 = A[_at(O_X + X_M2, j, r)]
            h3 = A[_at(O_X + X_M3, j, r)]
            psi = psi_hat(spm.alpha3, h2, h3)
            tau_h_hat = spm.J * psi
            teh = A[_at(O_X + X_TEH, j, r)]
            u = impedance_control(_IMP(A[_at(Q_JD, j, r)], A[_at(Q_BD, j, r)], A[_at(Q_KD, j, r)], A[_at(Q_THREF, j, r)]),
                                  spm.J, spm.B, h1, h2, tau_h_hat, A[_at(Q_KF, j, r)] * teh)
            u_m = saturate(u, A[_at(Q_UMAX_M, j, r)])
            d1, d2, d3 = spo_rhs(spm, h1, h2, h3, y_m, u_m)
            A[_at(O_X + X_M1, j, r)] = _flush(h1 + dt * d1)
            A[_at(O_X + X_M2, j, r)] = _flush(h2 + dt * d2)
            A[_at(O_X + X_M3, j, r)] = _flush(h3 + dt * d3)
            # slave station (control.slave.slave_step: SMCSPO, torque interface, SPO)
            sps = _SPO(A[_at(Q_SK1, j, r)], A[_at(Q_SK2, j, r)], A[_at(Q_SA3, j, r)], A[_at(Q_SEPS, j, r)], A[_at(Q_SJ, j, r)],
                       A[_at(Q_SB, j, r)], 0.0, 0.0)
            s1 = A[_at(O_X + X_S1, j, r)]
            s2 = A[_at(O_X + X_S2, j, r)]
            s3 = A[_at(O_X + X_S3, j, r)]
            pert_s = sps.J * psi_hat(sps.alpha3, s2, s3)
            c = A[_at(Q_C, j, r)]
            x_d, xd_dot, xd_ddot = desired_trajectory(ref_kind, c, h1, h2, d1, d2,
                                                      A[_at(O_X + X_XD, j, r)])
            u = smcspo_control(sps, _SMC(c, A[_at(Q_K, j, r)], A[_at(Q_E, j, r)]), s1, s2, s3, y_s, x_d,
                               xd_dot, xd_ddot)
            A[_at(O_X + X_XD, j, r)] = _flush(x_d + dt * xd_dot)
            u_s = min(max(saturate(u, A[_at(Q_UMAX_S, j, r)]), -np.inf), np.inf)
            e1, e2, e3 = spo_rhs(sps, s1, s2, s3, y_s, u_s)
            s1 = _flush(s1 + dt * e1)
            s2 = _flush(s2 + dt * e2)
            s3 = _flush(s3 + dt * e3)
            A[_at(O_X + X_S1, j, r)] = s1
            A[_at(O_X + X_S2, j, r)] = s2
            A[_at(O_X + X_S3, j, r)] = s3
            A[_at(O_X + X_TEH, j, r)] = -(sps.J * psi_hat(sps.alpha3, s2, s3))  # the slave's message
            # the summary (sim.metrics.accumulate_period on the period's log row)
            tau_c = A[_at(O_W + W_TAUC, j, r)]
            te = tau_c + td0
            e = th_s - th_m
            ae = abs(e)
            better = ae > A[_at(O_R + R_MAX_ERR, j, r)]
            A[_at(O_R + R_MAX_ERR, j, r)] = ae if better else A[_at(O_R + R_MAX_ERR, j, r)]
            A[_at(O_R + R_ARG_ERR, j, r)] = kf if better else A[_at(O_R + R_ARG_ERR, j, r)]
            A[_at(O_R + R_SQ_ERR, j, r)] += e * e
            A[_at(O_R + R_MAX_TH_M, j, r)] = max(A[_at(O_R + R_MAX_TH_M, j, r)], abs(th_m))
            A[_at(O_R + R_MAX_TAU_E, j, r)] = max(A[_at(O_R + R_MAX_TAU_E, j, r)], abs(te))
            dd = teh - te
            A[_at(O_R + R_SQ_EST, j, r)] += dd * dd
            A[_at(O_R + R_MAX_PERT_M, j, r)] = max(A[_at(O_R + R_MAX_PERT_M, j, r)], abs(spm.J * psi))
            A[_at(O_R + R_MAX_PERT_S, j, r)] = max(A[_at(O_R + R_MAX_PERT_S, j, r)], abs(pert_s))
            contact = tau_c != 0.0
            free = (not contact) & (te == 0.0)
            A[_at(O_R + R_N_CONTACT, j, r)] += 1.0 if contact else 0.0
            A[_at(O_R + R_LAST_CONTACT, j, r)] = k1 if contact else A[_at(O_R + R_LAST_CONTACT, j, r)]
            A[_at(O_R + R_SQ_EST_CONTACT, j, r)] += dd * dd if contact else 0.0
            v = A[_at(O_R + R_MAX_EST_CONTACT, j, r)]
            A[_at(O_R + R_MAX_EST_CONTACT, j, r)] = max(v, abs(dd)) if contact else v
            v = A[_at(O_R + R_MAX_TAU_CONTACT, j, r)]
            A[_at(O_R + R_MAX_TAU_CONTACT, j, r)] = max(v, abs(te)) if contact else v
            g = hand_torque(A[_at(Q_KH, j, r)], A[_at(Q_BH, j, r)], q0, w0, th_m, om_m) - A[_at(Q_KF_METRIC, j, r)] * te
            A[_at(O_R + R_SQ_TRANSP_CONTACT, j, r)] += g * g if contact else 0.0
            A[_at(O_R + R_N_FREE, j, r)] += 1.0 if free else 0.0
            A[_at(O_R + R_SQ_EST_FREE, j, r)] += teh * teh if free else 0.0
            v = A[_at(O_R + R_MAX_EST_FREE, j, r)]
            A[_at(O_R + R_MAX_EST_FREE, j, r)] = max(v, abs(teh)) if free else v
            A[_at(O_R + R_N_DIST, j, r)] += 1.0 if td0 != 0.0 else 0.0
            stop_s = (th_s < A[_at(Q_LO_S, j, r)]) | (th_s > A[_at(Q_HI_S, j, r)])
            stop_m = (th_m < A[_at(Q_LO_M, j, r)]) | (th_m > A[_at(Q_HI_M, j, r)])
            A[_at(O_R + R_N_STOP_S, j, r)] += 1.0 if stop_s else 0.0
            A[_at(O_R + R_N_STOP_M, j, r)] += 1.0 if stop_m else 0.0
            v = A[_at(O_R + R_FIRST_STOP, j, r)]
            A[_at(O_R + R_FIRST_STOP, j, r)] = k1 if (stop_s | stop_m) & (v == 0.0) else v
            sat = abs(u_s) >= A[_at(Q_SAT_U, j, r)]
            A[_at(O_R + R_N_SAT, j, r)] += 1.0 if sat else 0.0
            v = A[_at(O_R + R_FIRST_SAT, j, r)]
            A[_at(O_R + R_FIRST_SAT, j, r)] = k1 if sat & (v == 0.0) else v
            # world: the master with the hand (world.master.integrate_masters) and the
            # slave clear of contact (world.identified.integrate_world), exact steps
            K_h = A[_at(Q_KH, j, r)]
            B_h = A[_at(Q_BH, j, r)]
            v0 = u_m + K_h * q0 + B_h * w0
            v1 = u_m + K_h * q1 + B_h * w1
            v2 = u_m + K_h * q2 + B_h * w2
            a, b = exact_step_entries(
                A[_at(Q_FM, j, r)], A[_at(Q_FM + 1, j, r)], A[_at(Q_FM + 2, j, r)], A[_at(Q_FM + 3, j, r)], A[_at(Q_HM, j, r)],
                A[_at(Q_HM + 1, j, r)], A[_at(Q_HM + 2, j, r)], A[_at(Q_HM + 3, j, r)], A[_at(Q_HM + 4, j, r)],
                A[_at(Q_HM + 5, j, r)], th_m, om_m, v0, v1, v2)
            reach = abs(b - om_m) * dt * 0.25
            clear_m = ((min(th_m, a) - reach > A[_at(Q_STOP_LO_M, j, r)])
                       & (max(th_m, a) + reach < A[_at(Q_STOP_HI_M, j, r)]))
            A[_at(O_X + X_LTH_M, j, r)] = _flush(a) if clear_m else th_m
            A[_at(O_X + X_LOM_M, j, r)] = _flush(b) if clear_m else om_m
            A[_at(O_W + W_FB_M, j, r)] = 0.0 if clear_m else 1.0
            A[_at(O_W + W_V0, j, r)] = v0
            A[_at(O_W + W_V1, j, r)] = v1
            A[_at(O_W + W_V2, j, r)] = v2
            A[_at(O_W + W_US, j, r)] = u_s
            th1, om1 = exact_step_entries(
                A[_at(Q_FS, j, r)], A[_at(Q_FS + 1, j, r)], A[_at(Q_FS + 2, j, r)], A[_at(Q_FS + 3, j, r)], A[_at(Q_HS, j, r)],
                A[_at(Q_HS + 1, j, r)], A[_at(Q_HS + 2, j, r)], A[_at(Q_HS + 3, j, r)], A[_at(Q_HS + 4, j, r)],
                A[_at(Q_HS + 5, j, r)], th_s, om_s, u_s - td0, u_s - td1, u_s - td2)
            A[_at(O_W + W_TH1, j, r)] = th1
            A[_at(O_W + W_OM1, j, r)] = om1
            A[_at(O_W + W_REACH, j, r)] = abs(om1 - om_s) * dt * 0.25
            A[_at(O_W + W_FB_S, j, r)] = 0.0
            n_fb += 0 if clear_m else 1
    return n_fb


@njit(cache=True, **LANES)
def _near_obstacles(A, obstacles, L):
    """Keep the slave's exact step on the lanes of joint ``j`` that stay clear
    of every obstacle (:func:`smcspo.world.identified.clear_of_obstacles`); flag the
    others (``W_FB_S``) for :func:`_fallbacks` and return their number."""
    n_fb = 0
    for j in range(N_JOINTS):
        for i in range(obstacles.shape[0]):
            if int(obstacles[i, 0]) != j:
                continue
            pos, side = obstacles[i, 1], obstacles[i, 2]
            for r in range(L):
                near = (max(side * (A[_at(O_X + X_LTH_S, j, r)] - pos), side * (A[_at(O_W + W_TH1, j, r)] - pos))
                        + A[_at(O_W + W_REACH, j, r)] >= 0.0)
                A[_at(O_W + W_FB_S, j, r)] = 1.0 if near else A[_at(O_W + W_FB_S, j, r)]
        for r in range(L):
            near = A[_at(O_W + W_FB_S, j, r)] != 0.0
            A[_at(O_X + X_LTH_S, j, r)] = A[_at(O_X + X_LTH_S, j, r)] if near else _flush(A[_at(O_W + W_TH1, j, r)])
            A[_at(O_X + X_LOM_S, j, r)] = A[_at(O_X + X_LOM_S, j, r)] if near else _flush(A[_at(O_W + W_OM1, j, r)])
            n_fb += 1 if near else 0
    return n_fb


@njit(cache=True, **LANES)
def _fallbacks(A, Pw, obstacles, stage, xs, alive, dt, h, nsub):
    """The flagged lanes of joint ``j`` one by one, with the scalar code: a master near
    its end stops (:func:`smcspo.world.master.master_rk4`), a slave near an obstacle
    (:func:`smcspo.world.identified.integrate_slave_rk4`); runs that left their bounds
    are skipped."""
    for j in range(N_JOINTS):
        for r in range(alive.shape[0]):
            if not alive[r]:
                continue
            p = Pw[r, j]
            if A[_at(O_W + W_FB_M, j, r)] != 0.0:
                a, b = master_rk4(p, A[_at(O_X + X_LTH_M, j, r)], A[_at(O_X + X_LOM_M, j, r)], A[_at(O_W + W_V0, j, r)], A[_at(O_W + W_V1, j, r)],
                                  A[_at(O_W + W_V2, j, r)], dt, nsub)
                A[_at(O_X + X_LTH_M, j, r)] = _flush(a)
                A[_at(O_X + X_LOM_M, j, r)] = _flush(b)
            if A[_at(O_W + W_FB_S, j, r)] != 0.0:
                xs[X_TH_S + j] = A[_at(O_X + X_LTH_S, j, r)]
                xs[X_OM_S + j] = A[_at(O_X + X_LOM_S, j, r)]
                integrate_slave_rk4(p, obstacles, stage, j, xs, A[_at(O_W + W_US, j, r)], h, nsub)
                A[_at(O_X + X_LTH_S, j, r)] = _flush(xs[X_TH_S + j])
                A[_at(O_X + X_LOM_S, j, r)] = _flush(xs[X_OM_S + j])


@njit(cache=True, **LANES)
def _bounds(A, L):
    """``W_FAIL``: which lanes of joint ``j`` left their bounds after the period
    (:func:`smcspo.sim.loop.check_state`'s tests); returns their number."""
    n_fail = 0
    n_fail = 0
    for j in range(N_JOINTS):
        for r in range(L):
            ok = ((A[_at(Q_TH_LO, j, r)] <= A[_at(O_X + X_LTH_M, j, r)]) & (A[_at(O_X + X_LTH_M, j, r)] <= A[_at(Q_TH_HI, j, r)])
                  & (abs(A[_at(O_X + X_LOM_M, j, r)]) <= A[_at(Q_OM_MAX, j, r)])
                  & (A[_at(Q_TH_LO, j, r)] <= A[_at(O_X + X_LTH_S, j, r)]) & (A[_at(O_X + X_LTH_S, j, r)] <= A[_at(Q_TH_HI, j, r)])
                  & (abs(A[_at(O_X + X_LOM_S, j, r)]) <= A[_at(Q_OM_MAX, j, r)])
                  & (abs(A[_at(O_X + X_M1, j, r)]) < np.inf) & (abs(A[_at(O_X + X_M2, j, r)]) < np.inf)
                  & (abs(A[_at(O_X + X_M3, j, r)]) < np.inf) & (abs(A[_at(O_X + X_S1, j, r)]) < np.inf)
                  & (abs(A[_at(O_X + X_S2, j, r)]) < np.inf) & (abs(A[_at(O_X + X_S3, j, r)]) < np.inf))
            A[_at(O_W + W_FAIL, j, r)] = 0.0 if ok else 1.0
            n_fail += 0 if ok else 1
    return n_fail


@njit(cache=True, **LANES)
def _status(A, r):
    """:func:`smcspo.sim.loop.check_state`'s status of run ``r`` from its lanes, in its
    order (joint by joint: the angles and rates, then the observers)."""
    for j in range(N_JOINTS):
        if A[_at(O_W + W_FAIL, j, r)] == 0.0:
            continue
        for slot in range(4):
            v = A[_at(O_X + (X_LTH_M, X_LOM_M, X_LTH_S, X_LOM_S)[slot], j, r)]
            if slot % 2 == 0:
                if not (A[_at(Q_TH_LO, j, r)] <= v <= A[_at(Q_TH_HI, j, r)]):
                    return 1 + 3 * slot + j
            elif not (abs(v) <= A[_at(Q_OM_MAX, j, r)]):
                return 1 + 3 * slot + j
        for i in range(3):
            if not (abs(A[_at(O_X + X_M1 + i, j, r)]) < np.inf):
                return 1 + 3 * SLOT_MASTER_OBSERVER + j
            if not (abs(A[_at(O_X + X_S1 + i, j, r)]) < np.inf):
                return 1 + 3 * SLOT_SLAVE_OBSERVER + j
    return 0


# ----------------------------------------------------------------- Python side


def lane_scratch(n_runs: int, nsub: int) -> tuple:
    """``(alive, stage, xs)``: the scratch arrays of :func:`run_lanes`."""
    return (np.ones(n_runs, np.int64),
            np.zeros((3, N_JOINTS, 2 * nsub + 1)), np.zeros(N_X))


def lanes_refusal(compiled) -> str | None:
    """Why the compiled run ``compiled`` (:func:`smcspo.sim.compile.compile_scenario`)
    cannot run in lanes, or None if it can."""
    from smcspo.sim.compile import SLAVE_IDENTIFIED

    w = compiled.world
    m, s = compiled.master, compiled.slave
    checks = (
        (compiled.slave_model == SLAVE_IDENTIFIED, "the hydraulic slave"),
        (compiled.link is None, "a non-ideal [channel]"),
        (w.disturbances.shape[0] == 0, "injected torques ([[disturbances]])"),
        (bool((w.P["torque_noise_std"] == 0.0).all()), "noisy torque sensors"),
        (bool((m["estimator"] == EST_SPO).all() and (s["estimator"] == EST_SPO).all()),
         "an estimator other than the SPO"),
        (bool((m["architecture"] == ARCH_POSITION_FORCE).all()
              and (s["architecture"] != ARCH_FOUR_CHANNEL).all()),
         "an architecture other than position-force"),
        (bool((s["controller"] == CTRL_SMCSPO).all()), "the PID slave controller"),
        (bool((s["interface"]["kind"] == ITF_TORQUE).all()), "an actuator interface"),
        (bool((s["pressure"]["declared"] == 0.0).all()), "pressure transducers"),
        (bool((m["spo"]["g_amp"] == 0.0).all() and (s["spo"]["g_amp"] == 0.0).all()),
         "an observer model with gravity"),
        (len(np.unique(s["reference"])) == 1, "references differing between joints"),
    )
    for ok, what in checks:
        if not ok:
            return what
    return None


def batch_key(compiled) -> tuple:
    """What the runs of one batch share: the operator's motion, obstacles, noise draws
    (by identity: runs compiled from one another share them,
    :func:`smcspo.sim.compile.compile_mismatched`), period, substeps, duration and the
    slaves' reference."""
    w = compiled.world
    return (id(w.knot_t), id(w.knot_q), id(w.knot_n), id(w.knot_kind), id(w.obstacles),
            id(w.noise), compiled.dt, compiled.nsub, compiled.n_steps,
            float(compiled.slave["reference"][0]))


def _rows(values: np.ndarray) -> np.ndarray:
    """(L, 3) values by run and joint -> one row over the lanes, ``j L + r``."""
    return np.ascontiguousarray(values.T).reshape(-1)


def lane_arrays(compileds: Sequence, metrics: Sequence) -> tuple:
    """``(A, ring, Pw)`` of :func:`run_lanes` for the runs ``compileds`` with their
    summaries' accumulators ``metrics`` (:class:`smcspo.analysis.summary.Metrics`):
    parameters and initial states in ``A`` (flat: rows of ``N_JOINTS * LP``, the
    lanes past ``L`` zero), the accumulators and ``ring`` zero."""
    from smcspo.sim.engine import _RunState

    L = len(compileds)
    Pm = np.stack([c.master for c in compileds])
    Ps = np.stack([c.slave for c in compileds])
    Pw = np.stack([c.world.P for c in compileds])
    if not 1 <= L <= LP:
        raise ValueError(f"{L} runs: a batch of lanes holds 1 to {LP}")
    A3 = np.zeros((N_A, N_JOINTS, LP))
    Q = np.zeros((N_Q, 3 * L))
    for row, v in (
            (Q_MK1, Pm["spo"]["k1"]), (Q_MK2, Pm["spo"]["k2"]), (Q_MA3, Pm["spo"]["alpha3"]),
            (Q_MEPS, Pm["spo"]["eps0"]), (Q_MJ, Pm["spo"]["J"]), (Q_MB, Pm["spo"]["B"]),
            (Q_JD, Pm["impedance"]["J_d"]), (Q_BD, Pm["impedance"]["B_d"]),
            (Q_KD, Pm["impedance"]["K_d"]), (Q_KF, Pm["impedance"]["k_f"]),
            (Q_THREF, Pm["impedance"]["th_ref"]), (Q_UMAX_M, Pm["u_max"]),
            (Q_SK1, Ps["spo"]["k1"]), (Q_SK2, Ps["spo"]["k2"]), (Q_SA3, Ps["spo"]["alpha3"]),
            (Q_SEPS, Ps["spo"]["eps0"]), (Q_SJ, Ps["spo"]["J"]), (Q_SB, Ps["spo"]["B"]),
            (Q_C, Ps["smc"]["c"]), (Q_K, Ps["smc"]["K"]), (Q_E, Ps["smc"]["e"]),
            (Q_UMAX_S, Ps["u_max"]), (Q_KH, Pw["K_h"]), (Q_BH, Pw["B_h"]),
            (Q_NOISE, Pw["noise_std"]), (Q_RES, Pw["resolution"]), (Q_TH_LO, Pw["th_lo"]),
            (Q_TH_HI, Pw["th_hi"]), (Q_OM_MAX, Pw["om_max"]),
            (Q_STOP_LO_M, Pw["stop_lo_m"]), (Q_STOP_HI_M, Pw["stop_hi_m"])):
        Q[row] = _rows(v)
    for row, f, shape in ((Q_FM, "F_m", (2, 2)), (Q_HM, "H_m", (2, 3)),
                          (Q_FS, "F_s", (2, 2)), (Q_HS, "H_s", (2, 3))):
        flat = Pw[f].reshape(L, N_JOINTS, -1)  # F[0, 0], F[0, 1], F[1, 0], ...
        for i in range(shape[0] * shape[1]):
            Q[row + i] = _rows(flat[:, :, i])
    stops = np.stack([mt.stops for mt in metrics])  # (L, 6, 3)
    for i, row in enumerate((Q_LO_S, Q_HI_S, Q_LO_M, Q_HI_M, Q_SAT_U)):
        Q[row] = _rows(stops[:, i])
    Q[Q_KF_METRIC] = _rows(np.stack([mt.k_f for mt in metrics]))
    X = np.zeros((N_XL, 3 * L))
    states = [_RunState(c) for c in compileds]
    x = np.stack([s.x for s in states])
    obs_m = np.stack([s.master["obs"][0] for s in states])  # (L, 3, 3)
    obs_s = np.stack([s.slave["obs"][0] for s in states])
    for row, v in ((X_LTH_M, x[:, 0:3]), (X_LOM_M, x[:, 3:6]), (X_LTH_S, x[:, 6:9]),
                   (X_LOM_S, x[:, 9:12]),
                   (X_M1, obs_m[:, :, 0]), (X_M2, obs_m[:, :, 1]), (X_M3, obs_m[:, :, 2]),
                   (X_S1, obs_s[:, :, 0]), (X_S2, obs_s[:, :, 1]), (X_S3, obs_s[:, :, 2]),
                   (X_XD, np.stack([s.slave["x_d"][0] for s in states])),
                   (X_TEH, np.stack([s.channel["master_received"]["tau_e_hat"][0]
                                     for s in states]))):
        X[row] = _rows(v)
    A3[:N_Q, :, :L] = Q.reshape(N_Q, N_JOINTS, L)
    A3[O_X:O_R, :, :L] = X.reshape(N_XL, N_JOINTS, L)
    ring = np.zeros((metrics[0].ring.shape[0], 2, N_JOINTS, LP))
    return A3.reshape(-1), ring, Pw


def simulate_summaries(scenarios: Sequence, compileds: Sequence, *,
                       operator_still: Sequence[bool | None] | None = None
                       ) -> list[dict[str, Any]]:
    """:func:`smcspo.sim.engine.simulate_summary` of each run, the runs side by side in
    lanes (:func:`run_lanes`): the validated ``scenarios`` and their ``compileds``,
    which must share :func:`batch_key` and pass :func:`lanes_refusal`. A run that
    diverges is run again alone, for its divergence report and the periods
    :func:`~smcspo.sim.engine.simulate` keeps. ``wall_time_s`` of a lanes run is its
    share of the batch's kernel time."""
    from smcspo.analysis.summary import Metrics, run_summary
    from smcspo.sim.engine import simulate_summary

    L = len(compileds)
    still = list(operator_still) if operator_still is not None else [None] * L
    metrics = [Metrics(sc) for sc in scenarios]
    A, ring, Pw = lane_arrays(compileds, metrics)
    c0 = compileds[0]
    w = c0.world
    status = np.zeros(L, np.int64)
    done = np.zeros(L, np.int64)
    t0 = time.perf_counter()
    run_lanes(A, ring, Pw, w.obstacles, w.knot_t, w.knot_q, w.knot_n, w.knot_kind,
              w.disturbances, w.noise, c0.dt, c0.nsub, c0.n_steps,
              float(c0.slave["reference"][0]), status, done, *lane_scratch(L, c0.nsub))
    wall = (time.perf_counter() - t0) / L
    out = []
    for r, (sc, mt) in enumerate(zip(scenarios, metrics)):
        if status[r]:
            out.append(simulate_summary(sc, compiled=compileds[r], operator_still=still[r]))
            continue
        mt.r[:] = A.reshape(N_A, N_JOINTS, LP)[O_R:O_W, :, r]
        mt.ring[:] = ring[:, :, :, r]
        mt.n = int(done[r])
        out.append(run_summary(mt, sc, periods=int(done[r]), wall_time_s=wall,
                               divergence=None, plant_steps=None,
                               operator_still=still[r]))
    return out
