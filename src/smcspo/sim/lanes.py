"""Several runs of the identified slave side by side in one compiled loop: a sweep's runs
in SIMD lanes (issue 16).

:func:`smcspo.sim.loop.run_reduced` runs one run's periods; its stations loop over the
joints with record parameters, and a division checks its divisor, so none of it
vectorizes across runs (docs/performance.md, "What lanes would buy"). Here each joint of
each run is a *lane*: on the identified slave with the ideal channel the three joints'
loops (master, channel, slave, world) are independent, so lane ``n = j LP + r`` (joint
``j`` of run ``r``, up to :data:`LP` runs) carries one joint's whole bilateral loop: the
master device with the hand (eq. 38), the master SPO (eq. 9-12) and impedance control
(eq. 40-41), the slave's reference (eq. 42-46), SMCSPO (eq. 26, 47), the slave SPO and
``tau_e_hat = -J_s psihat_s`` (eq. 36-37), the identified slave (eq. 39, 48). Every
parameter and state is a row over the lanes (a structure of arrays), the innermost loop
runs over the lanes, and the kernel is compiled with IEEE division
(``error_model="numpy"``): LLVM then advances four lanes per instruction.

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
from smcspo.sim.loop import check_state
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

# The rows of ``A`` (run_lanes): each row holds one number of every lane.
#: Parameters: the master's SPO, impedance and limit; the slave's SPO, sliding mode and
#: limit; the exact steps' F, H (entries in C order) of the master with the hand and
#: of the slave; the hand; the sensors; the bounds; the summary's thresholds.
(Q_MK1, Q_MK2, Q_MA3, Q_MEPS, Q_MJ, Q_MB, Q_JD, Q_BD, Q_KD, Q_KF, Q_THREF, Q_UMAX_M,
 Q_SK1, Q_SK2, Q_SA3, Q_SEPS, Q_SJ, Q_SB, Q_C, Q_K, Q_E, Q_UMAX_S,
 Q_FM, Q_HM, Q_FS, Q_HS) = (*range(22), 22, 26, 32, 36)
(Q_KH, Q_BH, Q_NOISE, Q_RES, Q_TH_LO, Q_TH_HI, Q_OM_MAX, Q_STOP_LO_M, Q_STOP_HI_M,
 Q_LO_S, Q_HI_S, Q_LO_M, Q_HI_M, Q_SAT_U, Q_KF_METRIC) = range(42, 57)
N_Q = 57
#: States: the world's joint, the master's and the slave's SPO, the slave's reference
#: state and the reaction estimate the master reflects (the slave's last message).
(S_TH_M, S_OM_M, S_TH_S, S_OM_S, S_M1, S_M2, S_M3, S_S1, S_S2, S_S3, S_XD,
 S_TEH) = range(N_Q, N_Q + 12)
#: The summary's accumulators: row ``O_R + R_*`` (:mod:`smcspo.sim.metrics`).
O_R = N_Q + 12
#: Scratch of one period: what one phase leaves the next.
(W_TAUC, W_V0, W_V1, W_V2, W_US, W_TH1, W_REACH, W_FB_M, W_FB_S, W_YS, W_H1,
 W_H2, W_D1, W_D2, W_UM, W_PERT_M, W_TEH0, W_PERT_S, W_TH0_M, W_OM0_M, W_TH0_S,
 W_OM0_S) = range(O_R + N_R, O_R + N_R + 22)
N_A = O_R + N_R + 22

#: Lanes of one batch at most: a row of ``A`` has ``N_JOINTS * LP`` entries, so that the
#: rows' distances are constants to the vectorizer (16 was the fastest of 8-64).
LP = 16
#: Entries of a row of ``A``.
ROW = N_JOINTS * LP
#: Fewest runs worth a batch. The kernel alone would gain from two (a batch of 1, 2, 3
#: runs takes 260, 261, 274 ns a period, the scalar kernel with its summary about 204
#: a run), but a batch's arrays (:func:`lane_arrays`) cost up to about 1 ms of Python, which
#: short runs do not earn back.
MIN_LANES = 4
#: Lanes of one pass of the vectorized loops' body (four lanes an instruction, two
#: instructions interleaved): the phases loop over the batch's lanes rounded up to a
#: multiple of it (:func:`loop_lanes`), since the lanes left over from the body ran as
#: scalar code, about 170 ns a lane-period against 30 (a batch of 15 runs took 1409 ns a
#: period, one of 16 runs 478; docs/performance.md, seventh round).
VEC = 8


@njit(cache=True)
def loop_lanes(n_runs: int) -> int:
    """The lanes the phases of a batch of ``n_runs`` runs loop over: ``n_runs`` rounded
    up to a multiple of :data:`VEC` (at most :data:`LP`); :func:`lane_arrays` fills the
    lanes past the runs with copies of the first run, so that they compute finite
    numbers nobody reads."""
    return min(LP, -(-n_runs // VEC) * VEC)


@njit(cache=True, inline="always")
def _at(row, n):
    """Where lane ``n = j LP + r`` (joint ``j`` of run ``r``) has row ``row`` in ``A``."""
    return row * ROW + n


@njit(cache=True, inline="always")
def _flush(v):
    """:func:`smcspo.control.state.flush_tiny` of one value."""
    return 0.0 if abs(v) < TINY else v


#: Compile options of the lanes' kernels: IEEE division (no zero test, which would stop
#: the vectorizer), no reference counting (docs/performance.md, "What lanes would buy").
LANES = {"error_model": "numpy", **NO_REFCOUNT}


@njit(cache=True, **LANES)
def run_lanes(A, ring, Pw, obstacles, knot_t, knot_q, knot_n, knot_kind, disturbances,
              noise, dt, nsub, n_steps, ref_kind, status, done, alive, stage, xs, obs):
    """Run ``L = len(status)`` runs side by side for ``n_steps`` periods from ``t = 0``.

    ``A`` (``N_A * ROW``,): every lane's numbers, row ``row`` of lane ``n = j LP + r``
    (joint ``j`` of run ``r``) at ``row * ROW + n``: parameters (rows ``Q_*``), states
    (``S_*``), the summary's accumulators (``O_R + R_*``, updated) and a period's
    scratch (``W_*``), one array so that the vectorizer need not check rows for
    overlap; ``ring`` (m, 2, 3, LP): the summary's final window. ``Pw`` (L, 3): the
    runs' ``WORLD_JOINT`` records (read by the lane-by-lane steps near end stops and
    obstacles); ``obstacles`` ... ``noise``: the runs' shared world
    (:class:`smcspo.world.compile.World`); ``ref_kind``: the slaves' reference
    (``SLAVE_PARAMS.reference``). ``status``, ``done`` (L,) int arrays, zero on entry:
    a run that leaves its bounds gets :func:`smcspo.sim.loop.check_state`'s status and
    the periods done, its last included (its lanes' numbers are then meaningless).
    Scratch (:func:`lane_scratch`): ``alive`` (L,) int ones, ``stage`` (3, 3,
    2 nsub + 1) zeros, ``xs`` (12,), ``obs`` (2, 3, 3).

    A period is phases, each a loop over the lanes (:func:`loop_lanes`, the lanes
    past the runs copies of the first run) in a function of its own
    (:func:`_contact`, :func:`_master`, :func:`_slave`, :func:`_world`,
    :func:`_near_obstacles`, :func:`_bounds`), whose values end with the loop, as the
    vectorizer needs (one loop with values used after it was not vectorized). Each
    counts its lanes from 0 (a lane index of unknown sign makes Numba's negative-index
    wraparound an indirect address, which also stops the vectorizer).
    """
    n_lanes = status.shape[0]
    n_loop = loop_lanes(n_lanes)
    n_alive = n_lanes
    nz = noise.shape[0]
    m = ring.shape[0]
    kz = 0
    slot = 0
    h = dt / nsub
    for k in range(n_steps):
        t = k * dt
        world_inputs(knot_t, knot_q, knot_n, knot_kind, disturbances, t, dt, nsub, stage)
        _contact(A, ring, obstacles, slot, n_loop)
        _master(A, noise[kz], dt, n_loop)
        _slave(A, dt, ref_kind, n_loop)
        n_fb = _world(A, stage, k, dt, nsub, n_loop)
        n_fb += _near_obstacles(A, obstacles, n_loop)
        if n_fb:  # lane by lane: RK4 near the end stops and obstacles
            _fallbacks(A, Pw, obstacles, stage, xs, alive, dt, h, nsub)
        if _bounds(A, n_lanes):
            for r in range(n_lanes):
                if alive[r]:
                    code = _status(A, Pw, xs, obs, r)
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
    """At the period's start: the obstacles' torque on each slave (``W_TAUC``,
    :func:`smcspo.world.environment.contact_torque`), and the angles into the summary's
    final window."""
    for j in range(N_JOINTS):
        for r in range(L):
            n = j * LP + r
            A[_at(W_TAUC, n)] = 0.0
            ring[slot, 0, j, r] = A[_at(S_TH_S, n)]
            ring[slot, 1, j, r] = A[_at(S_TH_M, n)]
        for i in range(obstacles.shape[0]):
            if int(obstacles[i, 0]) != j:
                continue
            pos, side, ko, bo = obstacles[i, 1], obstacles[i, 2], obstacles[i, 3], obstacles[i, 4]
            for r in range(L):
                n = j * LP + r
                A[_at(W_TAUC, n)] += wall_torque(pos, side, ko, bo, A[_at(S_TH_S, n)],
                                                 A[_at(S_OM_S, n)])


@njit(cache=True, **LANES)
def _master(A, draws, dt, L):
    """Both sensors (:func:`smcspo.world.sensors.sense_angles`, the period's standard
    normal ``draws``) and the master station
    (:func:`smcspo.control.master.master_step`: position-force, the SPO's estimate):
    ``tau_h_hat = J_m psihat_m`` (eq. 12), ``u_m`` (eq. 41, reflecting ``k_f tau_e_hat``),
    the SPO's forward Euler step (eq. 9-11) and its rates, sent to the slave."""
    for j in range(N_JOINTS):
        dm = draws[j]
        ds = draws[N_JOINTS + j]
        for r in range(L):
            n = j * LP + r
            noise = A[_at(Q_NOISE, n)]
            res = A[_at(Q_RES, n)]
            y_m = measure(A[_at(S_TH_M, n)], noise, res, dm)
            A[_at(W_YS, n)] = measure(A[_at(S_TH_S, n)], noise, res, ds)
            sp = _SPO(A[_at(Q_MK1, n)], A[_at(Q_MK2, n)], A[_at(Q_MA3, n)], A[_at(Q_MEPS, n)],
                      A[_at(Q_MJ, n)], A[_at(Q_MB, n)], 0.0, 0.0)
            h1 = A[_at(S_M1, n)]
            h2 = A[_at(S_M2, n)]
            h3 = A[_at(S_M3, n)]
            psi = psi_hat(sp.alpha3, h2, h3)
            tau_h_hat = sp.J * psi
            teh = A[_at(S_TEH, n)]
            imp = _IMP(A[_at(Q_JD, n)], A[_at(Q_BD, n)], A[_at(Q_KD, n)], A[_at(Q_THREF, n)])
            u = impedance_control(imp, sp.J, sp.B, h1, h2, tau_h_hat, A[_at(Q_KF, n)] * teh)
            u_m = saturate(u, A[_at(Q_UMAX_M, n)])
            d1, d2, d3 = spo_rhs(sp, h1, h2, h3, y_m, u_m)
            A[_at(S_M1, n)] = _flush(h1 + dt * d1)
            A[_at(S_M2, n)] = _flush(h2 + dt * d2)
            A[_at(S_M3, n)] = _flush(h3 + dt * d3)
            # the message to the slave, the command, and the log row's master signals
            A[_at(W_H1, n)] = h1
            A[_at(W_H2, n)] = h2
            A[_at(W_D1, n)] = d1
            A[_at(W_D2, n)] = d2
            A[_at(W_UM, n)] = u_m
            A[_at(W_PERT_M, n)] = tau_h_hat
            A[_at(W_TEH0, n)] = teh


@njit(cache=True, **LANES)
def _slave(A, dt, ref_kind, L):
    """The slave station on the master's message of this period
    (:func:`smcspo.control.slave.slave_step`: the reference ``ref_kind``, eq. 42-46;
    SMCSPO, eq. 26 and 47; the torque interface; the SPO, eq. 9-11), and its message to
    the master, ``tau_e_hat = -J_s psihat_s`` (eq. 36-37)."""
    for j in range(N_JOINTS):
        for r in range(L):
            n = j * LP + r
            sp = _SPO(A[_at(Q_SK1, n)], A[_at(Q_SK2, n)], A[_at(Q_SA3, n)], A[_at(Q_SEPS, n)],
                      A[_at(Q_SJ, n)], A[_at(Q_SB, n)], 0.0, 0.0)
            s1 = A[_at(S_S1, n)]
            s2 = A[_at(S_S2, n)]
            s3 = A[_at(S_S3, n)]
            y_s = A[_at(W_YS, n)]
            A[_at(W_PERT_S, n)] = sp.J * psi_hat(sp.alpha3, s2, s3)
            c = A[_at(Q_C, n)]
            x_d, xd_dot, xd_ddot = desired_trajectory(
                ref_kind, c, A[_at(W_H1, n)], A[_at(W_H2, n)], A[_at(W_D1, n)],
                A[_at(W_D2, n)], A[_at(S_XD, n)])
            u = smcspo_control(sp, _SMC(c, A[_at(Q_K, n)], A[_at(Q_E, n)]), s1, s2, s3, y_s,
                               x_d, xd_dot, xd_ddot)
            A[_at(S_XD, n)] = _flush(x_d + dt * xd_dot)
            u_s = min(max(saturate(u, A[_at(Q_UMAX_S, n)]), -np.inf), np.inf)
            A[_at(W_US, n)] = u_s
            e1, e2, e3 = spo_rhs(sp, s1, s2, s3, y_s, u_s)
            s1 = _flush(s1 + dt * e1)
            s2 = _flush(s2 + dt * e2)
            s3 = _flush(s3 + dt * e3)
            A[_at(S_S1, n)] = s1
            A[_at(S_S2, n)] = s2
            A[_at(S_S3, n)] = s3
            A[_at(S_TEH, n)] = -(sp.J * psi_hat(sp.alpha3, s2, s3))


@njit(cache=True, **LANES)
def _world(A, stage, k, dt, nsub, L):
    """The summary's reductions of the period's log row
    (:func:`smcspo.sim.metrics.accumulate_period` as selects), then the world's exact
    steps: the master with the hand (:func:`smcspo.world.master.integrate_masters`),
    and the slave clear of contact, their starts kept (``W_TH0_*``, ``W_OM0_*``) for
    the lanes near an end stop or obstacle, whose steps :func:`_fallbacks` takes again.
    Returns the number of masters near an end stop (``W_FB_M``; the slaves':
    :func:`_near_obstacles`)."""
    kf = float(k)
    k1 = k + 1.0
    n_fb = 0
    for j in range(N_JOINTS):
        q0, q1, q2 = stage[0, j, 0], stage[0, j, 1], stage[0, j, 2]
        w0, w1, w2 = stage[1, j, 0], stage[1, j, 1], stage[1, j, 2]
        td0, td1, td2 = stage[2, j, 0], stage[2, j, nsub], stage[2, j, 2 * nsub]
        for r in range(L):
            n = j * LP + r
            th_m = A[_at(S_TH_M, n)]
            om_m = A[_at(S_OM_M, n)]
            th_s = A[_at(S_TH_S, n)]
            om_s = A[_at(S_OM_S, n)]
            u_s = A[_at(W_US, n)]
            teh = A[_at(W_TEH0, n)]
            K_h = A[_at(Q_KH, n)]
            B_h = A[_at(Q_BH, n)]
            # the summary
            tau_c = A[_at(W_TAUC, n)]
            te = tau_c + td0
            e = th_s - th_m
            ae = abs(e)
            # A store of "new if c else old" becomes a masked store, which is slow (tens
            # of cycles on AMD Zen 2), and Numba's max() is such a select: each select
            # is written as a max or a sum, and each max stored plus 0.0 (the value's
            # own bits: the accumulators are never negative, and k rises).
            i = _at(O_R + R_MAX_ERR, n)
            better = ae > A[i]
            A[i] = max(A[i], ae) + 0.0
            i = _at(O_R + R_ARG_ERR, n)
            A[i] = max(A[i], kf if better else 0.0) + 0.0
            A[_at(O_R + R_SQ_ERR, n)] += e * e
            i = _at(O_R + R_MAX_TH_M, n)
            A[i] = max(A[i], abs(th_m)) + 0.0
            i = _at(O_R + R_MAX_TAU_E, n)
            A[i] = max(A[i], abs(te)) + 0.0
            dd = teh - te
            A[_at(O_R + R_SQ_EST, n)] += dd * dd
            i = _at(O_R + R_MAX_PERT_M, n)
            A[i] = max(A[i], abs(A[_at(W_PERT_M, n)])) + 0.0
            i = _at(O_R + R_MAX_PERT_S, n)
            A[i] = max(A[i], abs(A[_at(W_PERT_S, n)])) + 0.0
            contact = tau_c != 0.0
            free = (not contact) & (te == 0.0)
            A[_at(O_R + R_N_CONTACT, n)] += 1.0 if contact else 0.0
            i = _at(O_R + R_LAST_CONTACT, n)
            A[i] = max(A[i], k1 if contact else 0.0) + 0.0
            A[_at(O_R + R_SQ_EST_CONTACT, n)] += dd * dd if contact else 0.0
            i = _at(O_R + R_MAX_EST_CONTACT, n)
            A[i] = max(A[i], abs(dd) if contact else 0.0) + 0.0
            i = _at(O_R + R_MAX_TAU_CONTACT, n)
            A[i] = max(A[i], abs(te) if contact else 0.0) + 0.0
            g = hand_torque(K_h, B_h, q0, w0, th_m, om_m) - A[_at(Q_KF_METRIC, n)] * te
            A[_at(O_R + R_SQ_TRANSP_CONTACT, n)] += g * g if contact else 0.0
            A[_at(O_R + R_N_FREE, n)] += 1.0 if free else 0.0
            A[_at(O_R + R_SQ_EST_FREE, n)] += teh * teh if free else 0.0
            i = _at(O_R + R_MAX_EST_FREE, n)
            A[i] = max(A[i], abs(teh) if free else 0.0) + 0.0
            A[_at(O_R + R_N_DIST, n)] += 1.0 if td0 != 0.0 else 0.0
            stop_s = (th_s < A[_at(Q_LO_S, n)]) | (th_s > A[_at(Q_HI_S, n)])
            stop_m = (th_m < A[_at(Q_LO_M, n)]) | (th_m > A[_at(Q_HI_M, n)])
            A[_at(O_R + R_N_STOP_S, n)] += 1.0 if stop_s else 0.0
            A[_at(O_R + R_N_STOP_M, n)] += 1.0 if stop_m else 0.0
            i = _at(O_R + R_FIRST_STOP, n)
            A[i] += k1 if (stop_s | stop_m) & (A[i] == 0.0) else 0.0
            sat = abs(u_s) >= A[_at(Q_SAT_U, n)]
            A[_at(O_R + R_N_SAT, n)] += 1.0 if sat else 0.0
            i = _at(O_R + R_FIRST_SAT, n)
            A[i] += k1 if sat & (A[i] == 0.0) else 0.0
            # the world over the period, the commands held
            u_m = A[_at(W_UM, n)]
            v0 = u_m + K_h * q0 + B_h * w0
            v1 = u_m + K_h * q1 + B_h * w1
            v2 = u_m + K_h * q2 + B_h * w2
            a, b = exact_step_entries(
                A[_at(Q_FM, n)], A[_at(Q_FM + 1, n)], A[_at(Q_FM + 2, n)],
                A[_at(Q_FM + 3, n)], A[_at(Q_HM, n)], A[_at(Q_HM + 1, n)],
                A[_at(Q_HM + 2, n)], A[_at(Q_HM + 3, n)], A[_at(Q_HM + 4, n)],
                A[_at(Q_HM + 5, n)], th_m, om_m, v0, v1, v2)
            reach = abs(b - om_m) * dt * 0.25
            clear_m = ((min(th_m, a) - reach > A[_at(Q_STOP_LO_M, n)])
                       & (max(th_m, a) + reach < A[_at(Q_STOP_HI_M, n)]))
            # both steps' ends stored, the starts kept for _fallbacks
            A[_at(S_TH_M, n)] = _flush(a)
            A[_at(S_OM_M, n)] = _flush(b)
            A[_at(W_TH0_M, n)] = th_m
            A[_at(W_OM0_M, n)] = om_m
            A[_at(W_FB_M, n)] = 0.0 if clear_m else 1.0
            A[_at(W_V0, n)] = v0
            A[_at(W_V1, n)] = v1
            A[_at(W_V2, n)] = v2
            th1, om1 = exact_step_entries(
                A[_at(Q_FS, n)], A[_at(Q_FS + 1, n)], A[_at(Q_FS + 2, n)],
                A[_at(Q_FS + 3, n)], A[_at(Q_HS, n)], A[_at(Q_HS + 1, n)],
                A[_at(Q_HS + 2, n)], A[_at(Q_HS + 3, n)], A[_at(Q_HS + 4, n)],
                A[_at(Q_HS + 5, n)], th_s, om_s, u_s - td0, u_s - td1, u_s - td2)
            A[_at(S_TH_S, n)] = _flush(th1)
            A[_at(S_OM_S, n)] = _flush(om1)
            A[_at(W_TH0_S, n)] = th_s
            A[_at(W_OM0_S, n)] = om_s
            A[_at(W_TH1, n)] = th1
            A[_at(W_REACH, n)] = abs(om1 - om_s) * dt * 0.25
            A[_at(W_FB_S, n)] = 0.0
            n_fb += 0 if clear_m else 1
    return n_fb


@njit(cache=True, **LANES)
def _near_obstacles(A, obstacles, L):
    """Flag the slaves whose exact step comes near an obstacle
    (:func:`smcspo.world.identified.clear_of_obstacles`; ``W_FB_S``, the number of
    obstacles near) for :func:`_fallbacks`, and return their number; the others keep
    their exact step."""
    n_fb = 0
    for j in range(N_JOINTS):
        for i in range(obstacles.shape[0]):
            if int(obstacles[i, 0]) != j:
                continue
            pos, side = obstacles[i, 1], obstacles[i, 2]
            for r in range(L):
                n = j * LP + r
                near = (max(side * (A[_at(W_TH0_S, n)] - pos), side * (A[_at(W_TH1, n)] - pos))
                        + A[_at(W_REACH, n)] >= 0.0)
                A[_at(W_FB_S, n)] += 1.0 if near else 0.0
        for r in range(L):
            n_fb += 1 if A[_at(W_FB_S, j * LP + r)] != 0.0 else 0
    return n_fb


@njit(cache=True, **LANES)
def _fallbacks(A, Pw, obstacles, stage, xs, alive, dt, h, nsub):
    """The flagged lanes one by one, with the scalar code: a master near its end stops
    (:func:`smcspo.world.master.master_rk4`), a slave near an obstacle
    (:func:`smcspo.world.identified.integrate_slave_rk4`); runs that left their bounds
    are skipped."""
    for j in range(N_JOINTS):
        for r in range(alive.shape[0]):
            n = j * LP + r
            if not alive[r]:
                continue
            p = Pw[r, j]
            if A[_at(W_FB_M, n)] != 0.0:
                a, b = master_rk4(p, A[_at(W_TH0_M, n)], A[_at(W_OM0_M, n)], A[_at(W_V0, n)],
                                  A[_at(W_V1, n)], A[_at(W_V2, n)], dt, nsub)
                A[_at(S_TH_M, n)] = _flush(a)
                A[_at(S_OM_M, n)] = _flush(b)
            if A[_at(W_FB_S, n)] != 0.0:
                xs[X_TH_S + j] = A[_at(W_TH0_S, n)]
                xs[X_OM_S + j] = A[_at(W_OM0_S, n)]
                integrate_slave_rk4(p, obstacles, stage, j, xs, A[_at(W_US, n)], h, nsub)
                A[_at(S_TH_S, n)] = _flush(xs[X_TH_S + j])
                A[_at(S_OM_S, n)] = _flush(xs[X_OM_S + j])


@njit(cache=True, **LANES)
def _bounds(A, L):
    """The number of lanes that left their bounds after the period
    (:func:`smcspo.sim.loop.check_state`'s tests; :func:`_status` then judges each
    run's)."""
    n_fail = 0
    for j in range(N_JOINTS):
        for r in range(L):
            n = j * LP + r
            lo = A[_at(Q_TH_LO, n)]
            hi = A[_at(Q_TH_HI, n)]
            om_max = A[_at(Q_OM_MAX, n)]
            th_m = A[_at(S_TH_M, n)]
            th_s = A[_at(S_TH_S, n)]
            ok = ((lo <= th_m) & (th_m <= hi) & (abs(A[_at(S_OM_M, n)]) <= om_max)
                  & (lo <= th_s) & (th_s <= hi) & (abs(A[_at(S_OM_S, n)]) <= om_max))
            for row in (S_M1, S_M2, S_M3, S_S1, S_S2, S_S3):
                ok &= abs(A[_at(row, n)]) < np.inf
            n_fail += 0 if ok else 1
    return n_fail


@njit(cache=True, **LANES)
def _status(A, Pw, xs, obs, r):
    """:func:`smcspo.sim.loop.check_state`'s status of run ``r``: its lanes' world state
    and observers gathered into the scalar layout (``xs`` (12,), ``obs`` (2, 3, 3)
    scratch) and judged by that function itself."""
    for j in range(N_JOINTS):
        n = j * LP + r
        for i, row in enumerate((S_TH_M, S_OM_M, S_TH_S, S_OM_S)):
            xs[3 * i + j] = A[_at(row, n)]
        for i in range(3):
            obs[0, j, i] = A[_at(S_M1 + i, n)]
            obs[1, j, i] = A[_at(S_S1 + i, n)]
    return check_state(Pw[r], xs, obs[0], obs[1])


# ----------------------------------------------------------------- Python side


def lane_scratch(n_runs: int, nsub: int) -> tuple:
    """``(alive, stage, xs, obs)``: the scratch arrays of :func:`run_lanes`."""
    return (np.ones(n_runs, np.int64),
            np.zeros((3, N_JOINTS, 2 * nsub + 1)), np.zeros(N_X), np.zeros((2, N_JOINTS, 3)))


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
    """What the runs of one batch share: the operator's motion and the obstacles (by
    content), the noise draws (by identity: runs compiled from one another share them,
    :func:`smcspo.sim.compile.compile_mismatched`, and a sweep worker gives runs of the
    same draws the same array, :meth:`smcspo.sweep.worker._Base.compile`), period,
    substeps, duration and the slaves' reference."""
    w = compiled.world
    arrays = (w.knot_t, w.knot_q, w.knot_n, w.knot_kind, w.obstacles)
    return (tuple((a.shape, a.tobytes()) for a in arrays), id(w.noise), compiled.dt,
            compiled.nsub, compiled.n_steps, float(compiled.slave["reference"][0]))


def lane_arrays(compileds: Sequence, metrics: Sequence) -> tuple:
    """``(A, ring, Pw)`` of :func:`run_lanes` for the runs ``compileds`` with their
    summaries' accumulators ``metrics`` (:class:`smcspo.analysis.summary.Metrics`):
    parameters and initial states in ``A`` (the lanes past the runs' zero), the
    accumulators and ``ring`` zero."""
    from smcspo.sim.engine import _RunState

    L = len(compileds)
    if not 1 <= L <= LP:
        raise ValueError(f"{L} runs: a batch of lanes holds 1 to {LP}")
    c0 = compileds[0]
    # records filled row by row (np.stack promotes structured dtypes field by field)
    Pm = np.empty((L, N_JOINTS), c0.master.dtype)
    Ps = np.empty((L, N_JOINTS), c0.slave.dtype)
    Pw = np.empty((L, N_JOINTS), c0.world.P.dtype)
    for i, c in enumerate(compileds):
        Pm[i] = c.master
        Ps[i] = c.slave
        Pw[i] = c.world.P
    states = [_RunState(c) for c in compileds]
    x = np.stack([s.x for s in states])
    obs_m = np.stack([s.master["obs"][0] for s in states])  # (L, 3, 3)
    obs_s = np.stack([s.slave["obs"][0] for s in states])
    stops = np.stack([mt.stops for mt in metrics])  # (L, 6, 3)
    rows = [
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
        (Q_STOP_LO_M, Pw["stop_lo_m"]), (Q_STOP_HI_M, Pw["stop_hi_m"]),
        (Q_KF_METRIC, np.stack([mt.k_f for mt in metrics])),
        (S_TH_M, x[:, 0:3]), (S_OM_M, x[:, 3:6]), (S_TH_S, x[:, 6:9]), (S_OM_S, x[:, 9:12]),
        (S_M1, obs_m[:, :, 0]), (S_M2, obs_m[:, :, 1]), (S_M3, obs_m[:, :, 2]),
        (S_S1, obs_s[:, :, 0]), (S_S2, obs_s[:, :, 1]), (S_S3, obs_s[:, :, 2]),
        (S_XD, np.stack([s.slave["x_d"][0] for s in states])),
        (S_TEH, np.stack([s.channel["master_received"]["tau_e_hat"][0] for s in states])),
    ]
    for i, row in enumerate((Q_LO_S, Q_HI_S, Q_LO_M, Q_HI_M, Q_SAT_U)):
        rows.append((row, stops[:, i]))
    for row, f in ((Q_FM, "F_m"), (Q_HM, "H_m"), (Q_FS, "F_s"), (Q_HS, "H_s")):
        flat = Pw[f].reshape(L, N_JOINTS, -1)  # F[0, 0], F[0, 1], F[1, 0], ...
        rows.extend((row + i, flat[:, :, i]) for i in range(flat.shape[2]))
    A = aligned_zeros(N_A * ROW).reshape(N_A, N_JOINTS, LP)
    for row, v in rows:
        A[row, :, :L] = v.T  # (L, 3) by run and joint -> [joint, run]
    A[:, :, L:loop_lanes(L)] = A[:, :, :1]  # the loops' lanes past the runs: the first's
    ring = aligned_zeros(metrics[0].ring.shape[0] * 2 * ROW).reshape(-1, 2, N_JOINTS, LP)
    return A.reshape(-1), ring, Pw


#: Where the lanes' arrays start [bytes]: a cache line. A row of ``A`` is 384 bytes, so
#: every row then starts on a 32-byte boundary and no four-lane load or store straddles
#: two cache lines; NumPy's own 16 bytes leave it to chance, and the kernel took about
#: 1.1 times as long when they straddled (docs/performance.md, sixth round).
ALIGN = 64


def aligned_zeros(n: int) -> np.ndarray:
    """``np.zeros(n)`` starting at a multiple of :data:`ALIGN` bytes (a view into a
    slightly larger array)."""
    pad = ALIGN // 8
    buf = np.zeros(n + pad)
    start = (-buf.ctypes.data % ALIGN) // 8
    return buf[start:start + n]


def simulate_summaries(scenarios: Sequence, compileds: Sequence, *,
                       operator_still: Sequence[bool | None] | None = None
                       ) -> list[dict[str, Any]]:
    """:func:`smcspo.sim.engine.simulate_summary` of each run (the validated
    ``scenarios`` and their ``compileds``), in order: the runs the lanes cover
    (:func:`lanes_refusal`) that share a :func:`batch_key` side by side, in batches of
    :data:`MIN_LANES` to :data:`LP` (a group split evenly), the others one by one. Each
    summary is the single run's, bit for bit; ``wall_time_s`` of a run in lanes is its
    share of its batch's kernel time."""
    from smcspo.sim.engine import simulate_summary

    n = len(compileds)
    still = list(operator_still) if operator_still is not None else [None] * n
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(compileds):
        if lanes_refusal(c) is None:
            groups.setdefault(batch_key(c), []).append(i)
    out: list[dict[str, Any] | None] = [None] * n
    for runs in groups.values():
        for batch in np.array_split(runs, -(-len(runs) // LP)):
            if len(batch) >= MIN_LANES:
                for i, summary in zip(batch, _summaries_in_lanes(
                        [scenarios[i] for i in batch], [compileds[i] for i in batch],
                        [still[i] for i in batch])):
                    out[i] = summary
    return [s if s is not None else
            simulate_summary(scenarios[i], compiled=compileds[i], operator_still=still[i])
            for i, s in enumerate(out)]


def _summaries_in_lanes(scenarios, compileds, still) -> list[dict[str, Any]]:
    """The summaries of one batch of runs (at most :data:`LP`, one :func:`batch_key`,
    covered) from :func:`run_lanes`; a run that diverges is run again alone, for its
    divergence report and the periods :func:`~smcspo.sim.engine.simulate` keeps."""
    from smcspo.analysis.summary import Metrics, run_summary
    from smcspo.sim.engine import simulate_summary

    L = len(compileds)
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
    R = A.reshape(N_A, N_JOINTS, LP)[O_R:O_R + N_R]
    out = []
    for r, (sc, mt) in enumerate(zip(scenarios, metrics)):
        if status[r]:
            out.append(simulate_summary(sc, compiled=compileds[r], operator_still=still[r]))
            continue
        mt.r[:] = R[:, :, r]
        mt.ring[:] = ring[:, :, :, r]
        mt.n = int(done[r])
        out.append(run_summary(mt, sc, periods=int(done[r]), wall_time_s=wall,
                               divergence=None, plant_steps=None, operator_still=still[r]))
    return out
