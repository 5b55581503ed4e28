"""One control period of the bilateral loop: the paper's Fig. 5, in data-flow order.

    operator -> master SPO -> master controller (impedance, eq. 40-41)
             -> channel (x_d, x_d', x_d'') -> slave controller (SMCSPO, eq. 26, 47)
             -> actuators -> world (master, slave, environment; exact steps where
                linear, RK4 substeps in contact, adaptive or RK4 steps on the
                hydraulic slave)
             -> observers (SPO, eq. 9-12) -> reaction-torque estimate (eq. 36-37)
             -> channel -> master (next period)

:func:`control_period` is the single implementation used offline (:func:`run`), by
sweeps and from Python one step at a time (:class:`smcspo.sim.engine.Stepper`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT

from smcspo.blocks.environment import contact_torque
from smcspo.blocks.estimate import operator_torque_hat, reaction_torque_hat
from smcspo.blocks.master_controller import impedance_control
from smcspo.blocks.operator import hand_torque
from smcspo.blocks.pid import pid_control
from smcspo.blocks.reference import reference_rates
from smcspo.blocks.sensors import measure, saturate
from smcspo.blocks.slave_controller import smcspo_control
from smcspo.blocks.spo import psi_hat, spo_rhs, spo_update
from smcspo.blocks.linkage import moment_arm
from smcspo.blocks.hydraulics import (
    N_Z, Z_CYL, Z_P1, Z_P2, Z_XV, bridge_command_volts, valve_volts,
)
from smcspo.sim.params import (
    C_PID, C_XD, CTRL_PID, L_P1, L_P2, L_PERT_M, L_PERT_S, L_SPOOL, L_TAU_E, L_TAU_E_HAT,
    L_TAU_H, L_TAU_H_HAT, L_THETA_M, L_THETA_S, L_U_M, L_U_S, L_VALVE_V, N_JOINTS, N_LOG,
    N_X, X_OM_M, X_OM_S, X_TH_M, X_TH_S, X_Z,
)
from smcspo.sim.world import (
    N_WORK, W_ACCEPTED, W_MISC, W_REJECTED, integrate_hydraulic_world, integrate_world,
    world_inputs,
)


@njit(cache=True, inline="always", **NO_REFCOUNT)
def control_period(P, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles,
                   disturbances, x, obs_m, obs_s, ctrl, t, dt, nsub, tol, z, stage, y, u, cmd,
                   work, log_row):
    """Run one control period ``[t, t + dt)`` in place and return a status.

    Inlined (Numba level) into :func:`run_periods`, as are the world's per-period steps:
    a call passes each of its 17 arrays as a struct of 7-11 words, and the call cost
    about a sixth of the period (30 s run: 7.0 -> 5.9 ms, then 5.2 ms with the world's
    steps inlined too; cold compile 5.7 -> 6.8 s). :class:`~smcspo.sim.engine.Stepper`
    compiles it as its own entry point.

    Parameters
    ----------
    P : record array (3,) of ``JOINT_PARAMS``
    cyl, sup : record arrays ``CYL_PARAMS[2]``, ``SUP_PARAMS[1]``, or None
        The hydraulic slave's parameters (eq. 2-4, Appendix A); ``None`` selects the
        identified model (eq. 48) and prunes the hydraulic branches at compile time.
    knot_t, knot_q : (3, K) float arrays; knot_n, knot_kind : (3,) int arrays
        The operator's intended motion (see :mod:`smcspo.blocks.operator`).
    obstacles : (N, 5) float array; disturbances : (M, 7) float array
        See :mod:`smcspo.blocks.environment`.
    x : (12,) or (12 + N_Z,) float array
        World state ``[th_m, om_m, th_s, om_s]`` (three joints each) [rad, rad/s], then
        on the hydraulic slave its valve, chamber and supply states (``N_Z``).
    obs_m, obs_s : (3, 3) float arrays
        Master and slave SPO states, one row ``[xhat1, xhat2, xhat3]`` per joint.
    ctrl : (3, 3) float array
        Slave controller state per joint: the desired angle ``x_d`` (column ``C_XD``,
        see :mod:`smcspo.blocks.reference`) and the PID baseline's ``[I, e_f]``
        (columns ``C_PID:``).
    t, dt : float
        Start of the period and its length [s]; ``nsub``: the world's RK4 substeps where
        it takes them; ``tol``: the hydraulic slave's adaptive-step tolerance, 0 for
        ``nsub`` RK4 steps (:mod:`smcspo.sim.world`).
    z : (6,) float array
        Standard normal draws for the sensor noise ``[master x3, slave x3]``.
    stage, y, u, cmd, work : scratch of shapes (3, 3, 2 nsub + 1), (2, 3), (2, 3), (3,),
        (N_WORK, len(x)), as :func:`period_scratch` makes them (``work`` carries the
        adaptive step size from period to period). ``y`` returns the measured
        angles, ``u`` the applied inputs ``[u_m, u_s]`` and ``cmd`` (hydraulic slave)
        the actuator commands ``cmd_gain u_s + cmd_offset``:
        base motor torque [N m, motor side], valve volts.
    log_row : (N_LOG, 3) or (N_LOG_HYDRAULIC, 3) float array
        Receives the logged signals at ``t`` (:data:`smcspo.sim.params.LOG_SIGNALS`,
        then, if it has the rows, ``HYDRAULIC_LOG_SIGNALS``).

    Returns
    -------
    int
        0, or ``1 + 3 * slot + joint`` for the first state found non-finite or out of
        its physical bounds after the period (slot indexes ``STATE_SIGNALS``).
    """
    world_inputs(knot_t, knot_q, knot_n, knot_kind, disturbances, t, dt, nsub, stage)
    for j in range(N_JOINTS):
        p = P[j]
        # sensors
        y_m = measure(x[X_TH_M + j], p.noise_std, p.resolution, z[j])
        y_s = measure(x[X_TH_S + j], p.noise_std, p.resolution, z[3 + j])
        # estimates from the observers (eq. 12, 36-37); tau_e_hat crosses the channel
        psi_m = psi_hat(p.alpha3_m, obs_m[j, 1], obs_m[j, 2])
        psi_s = psi_hat(p.alpha3_s, obs_s[j, 1], obs_s[j, 2])
        tau_h_hat = operator_torque_hat(p.J_m, psi_m)
        tau_e_hat = reaction_torque_hat(p.J_s, psi_s)
        # master controller: impedance (eq. 40-41)
        th_m_hat = obs_m[j, 0]
        om_m_hat = obs_m[j, 1]
        u_m = impedance_control(p.J_m, p.B_m, p.J_d, p.B_d, p.K_d, p.k_f, p.th_ref,
                                th_m_hat, om_m_hat, tau_h_hat, tau_e_hat)
        # channel master -> slave: the master SPO's estimates and their rates (eq. 9-10)
        xh1_m_dot, xh2_m_dot, _ = spo_rhs(p.k1_m, p.k2_m, p.alpha3_m, p.eps0_m, p.J_m, p.B_m,
                                          0.0, 0.0, th_m_hat, om_m_hat, obs_m[j, 2], y_m, u_m)
        # the slave's desired trajectory (x_d is a controller state, see blocks.reference)
        x_d = ctrl[j, C_XD]
        xd_dot, xd_ddot = reference_rates(p.c, th_m_hat, om_m_hat, xh1_m_dot, xh2_m_dot, x_d)
        # slave controller: SMCSPO (eq. 26, 47), or the PID baseline on the same x_d
        if p.ctrl_kind == CTRL_PID:
            u_s = pid_control(p.kp, p.ki, p.kd, p.tau_f, p.i_lim, p.u_s_max,
                              ctrl[j, C_PID:], x_d - y_s, dt)
        else:
            u_s = smcspo_control(p.k1_s, p.k2_s, p.alpha3_s, p.eps0_s, p.c, p.K, p.e,
                                 p.J_s, p.B_s, p.g_amp_s, p.g_phase_s,
                                 obs_s[j, 0], obs_s[j, 1], obs_s[j, 2], y_s,
                                 x_d, xd_dot, xd_ddot)
        ctrl[j, C_XD] = x_d + dt * xd_dot
        # actuators
        u[0, j] = saturate(u_m, p.u_m_max)
        u[1, j] = saturate(u_s, p.u_s_max)
        y[0, j] = y_m
        y[1, j] = y_s
        # log at t
        th_s = x[X_TH_S + j]
        log_row[L_THETA_M, j] = x[X_TH_M + j]
        log_row[L_THETA_S, j] = th_s
        log_row[L_TAU_H, j] = hand_torque(p.K_h, p.B_h, stage[0, j, 0], stage[1, j, 0],
                                          x[X_TH_M + j], x[X_OM_M + j])
        log_row[L_TAU_E, j] = contact_torque(obstacles, j, th_s, x[X_OM_S + j]) + stage[2, j, 0]
        log_row[L_TAU_H_HAT, j] = tau_h_hat
        log_row[L_TAU_E_HAT, j] = tau_e_hat
        log_row[L_PERT_M, j] = p.J_m * psi_m
        log_row[L_PERT_S, j] = p.J_s * psi_s
        log_row[L_U_M, j] = u[0, j]
        log_row[L_U_S, j] = u[1, j]
        # hydraulic slave: u_s (N m of eq. 48) to valve volts / motor torque
        if cyl is not None:
            cmd[j] = actuator_command(p, cyl, j, u[1, j], y_s, obs_s[j, 1], cmd[j])
    if cyl is not None:
        if log_row.shape[0] > N_LOG:
            log_row[L_P1, 0] = np.nan
            log_row[L_P2, 0] = np.nan
            log_row[L_SPOOL, 0] = np.nan
            log_row[L_VALVE_V, 0] = np.nan
            for k in range(2):
                o = X_Z + Z_CYL * k
                log_row[L_P1, k + 1] = x[o + Z_P1]
                log_row[L_P2, k + 1] = x[o + Z_P2]
                log_row[L_SPOOL, k + 1] = x[o + Z_XV]
                log_row[L_VALVE_V, k + 1] = valve_volts(cyl[k], cmd[k + 1])

    # world: operator, plants and environment over the period (the identified model
    # passes cyl = sup = None, so Numba never compiles the hydraulic world for it)
    if cyl is None:
        integrate_world(P, obstacles, stage, x, u[0], u[1], dt, nsub)
    else:
        integrate_hydraulic_world(P, cyl, sup, obstacles, disturbances, stage, x, u[0], cmd, t,
                                  dt, nsub, tol, work)

    # observers see the held measurement and input of this period
    for j in range(N_JOINTS):
        p = P[j]
        spo_update(p.k1_m, p.k2_m, p.alpha3_m, p.eps0_m, p.J_m, p.B_m, 0.0, 0.0,
                   obs_m[j], y[0, j], u[0, j], dt)
        spo_update(p.k1_s, p.k2_s, p.alpha3_s, p.eps0_s, p.J_s, p.B_s, p.g_amp_s,
                   p.g_phase_s, obs_s[j], y[1, j], u[1, j], dt)
    flush_tiny(x, obs_m, obs_s, ctrl)
    return check_state(P, x, obs_m, obs_s)


@njit(cache=True, inline="always")
def actuator_command(p, cyl, j, u_s, y_s, om_s=np.nan, previous=np.nan):
    """The hydraulic slave's actuator command for ``u_s`` [N m of eq. 48] at the measured
    angle ``y_s`` [rad] and the slave SPO's rate estimate ``om_s`` [rad/s].

    Base: motor torque ``cmd_gain u_s``. Cylinders with the bridge interface
    (``cyl.itf_bridge``) and a rate given: the volts whose steady joint torque at
    ``(y_s, om_s)`` is eq. 48's ``u_s - B_s om_s``
    (:func:`smcspo.blocks.hydraulics.bridge_command_volts`, its iteration started from
    the ``previous`` command); otherwise the linear map ``cmd_gain u_s (arm_ref /
    r(y_s)) + cmd_offset`` (valve volts)."""
    if j > 0 and om_s == om_s:
        c = cyl[j - 1]
        if c.itf_bridge > 0.0:
            return bridge_command_volts(c, u_s - p.B_s * om_s, y_s, om_s, c.itf_ps, c.itf_pt,
                                        previous)
    g = p.cmd_gain
    if p.arm_ref > 0.0:
        c = cyl[j - 1]
        g *= p.arm_ref / moment_arm(c.a, c.b, c.phi0, y_s)
    return g * u_s + p.cmd_offset


#: States smaller than this are set to 0 after each period [rad, rad/s, N*m...].
TINY = 1e-100


@njit(cache=True, **NO_REFCOUNT)
def flush_tiny(x, obs_m, obs_s, ctrl):
    """Set magnitudes below :data:`TINY` to exactly 0.

    A joint at rest decays towards 0 exponentially and its states would end in the
    subnormal range (below 2.2e-308), where floating-point arithmetic is one to two
    orders of magnitude slower; 1e-100 rad is physically nothing, and every product of
    such a value with the loop's coefficients stays a normal number.
    """
    for i in range(x.shape[0]):
        v = x[i]
        x[i] = 0.0 if abs(v) < TINY else v
    for j in range(obs_m.shape[0]):
        for i in range(obs_m.shape[1]):
            v = obs_m[j, i]
            obs_m[j, i] = 0.0 if abs(v) < TINY else v
            v = obs_s[j, i]
            obs_s[j, i] = 0.0 if abs(v) < TINY else v
        for i in range(ctrl.shape[1]):
            v = ctrl[j, i]
            ctrl[j, i] = 0.0 if abs(v) < TINY else v


@njit(cache=True, **NO_REFCOUNT)
def check_state(P, x, obs_m, obs_s):
    """0 if every state is finite and within bounds, else ``1 + 3 * slot + joint``.

    Each test is one comparison that a NaN fails (``not (lo <= v <= hi)``)."""
    for j in range(N_JOINTS):
        p = P[j]
        for slot in range(4):
            v = x[3 * slot + j]
            if slot % 2 == 0:
                if not (p.th_lo <= v <= p.th_hi):
                    return 1 + 3 * slot + j
            elif not (abs(v) <= p.om_max):
                return 1 + 3 * slot + j
        for i in range(3):
            if not (abs(obs_m[j, i]) < np.inf):
                return 1 + 3 * 4 + j
            if not (abs(obs_s[j, i]) < np.inf):
                return 1 + 3 * 5 + j
    for i in range(N_X, x.shape[0]):
        if not (abs(x[i]) < np.inf):
            k = i - N_X
            return 1 + 3 * 6 + (k // Z_CYL + 1 if k < N_Z - 1 else 0)
    return 0


@njit(cache=True)
def period_scratch(nsub, n_x):
    """The scratch arrays of :func:`control_period` for ``nsub`` world substeps and a world
    state of ``n_x`` entries: ``(stage, y, u, cmd, work)``; ``stage`` starts at zero (no
    injected torque, see :func:`smcspo.sim.world.world_inputs`), and so do ``cmd`` (the
    first bridge inversion starts from a closed valve) and ``work`` (no step size carried
    yet, no steps counted)."""
    return (np.zeros((3, N_JOINTS, 2 * nsub + 1)), np.empty((2, N_JOINTS)),
            np.empty((2, N_JOINTS)), np.zeros(N_JOINTS), np.zeros((N_WORK, n_x)))


@njit(cache=True)
def run(P, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles,
        disturbances, x, obs_m, obs_s, ctrl, dt, nsub, tol, n_steps, Z, log):
    """Run ``n_steps`` control periods from ``t = 0``, logging each into ``log[k]``.

    ``Z`` holds the standard normal sensor draws, one row of six per period (a single
    row is reused when the sensors are noise-free). ``log`` has ``N_LOG`` rows per
    period, or ``N_LOG_HYDRAULIC`` to log the hydraulic signals too. Returns
    ``(steps_done, status, accepted, rejected)``: on divergence ``steps_done`` counts the
    periods logged, the last one included; the last two count the hydraulic slave's
    adaptive steps (0 otherwise).
    """
    stage, y, u, cmd, work = period_scratch(nsub, x.shape[0])
    done, status = run_periods(P, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles,
                               disturbances, x, obs_m, obs_s, ctrl, dt, nsub, tol, n_steps,
                               Z, log, stage, y, u, cmd, work)
    return done, status, int(work[W_MISC, W_ACCEPTED]), int(work[W_MISC, W_REJECTED])


@njit(cache=True, **NO_REFCOUNT)
def run_periods(P, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles,
                disturbances, x, obs_m, obs_s, ctrl, dt, nsub, tol, n_steps, Z, log,
                stage, y, u, cmd, work):
    """The loop of :func:`run` on its scratch arrays (no reference counting: the row
    views ``Z[k]``, ``log[k]`` of every period are free)."""
    nz = Z.shape[0]
    for k in range(n_steps):
        status = control_period(P, cyl, sup, knot_t, knot_q, knot_n, knot_kind,
                                obstacles, disturbances, x, obs_m, obs_s, ctrl, k * dt, dt,
                                nsub, tol, Z[k % nz], stage, y, u, cmd, work, log[k])
        if status != 0:
            return k + 1, status
    return n_steps, 0
