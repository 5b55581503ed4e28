"""One control period of the bilateral loop: the paper's Fig. 5, in data-flow order.

    sensors         the world's angles, measured (noise, quantisation); the external
                    torques, as joint torque sensors report them
    master station  master SPO, impedance control (eq. 40-41) -> u_m, message
    channel         master -> slave (ideal, or delay, loss and passivity: sim.channel)
    slave station   reference, SMCSPO (eq. 26, 47) or PID, actuator interface,
                    slave SPO, tau_e_hat (eq. 36-37) -> commands, message
    channel         slave -> master (seen in the next period)
    world           operator's hand, both plants, environment over the period, the
                    commands held (exact steps where linear, RK4 substeps in contact,
                    adaptive or RK4 steps on the hydraulic slave)

The stations are :mod:`smcspo.control`'s kernels, the world :mod:`smcspo.world`'s.
:func:`control_period` is the single composition used offline (:func:`run`), by sweeps
and from Python one step at a time (:class:`smcspo.sim.engine.Stepper`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT
from smcspo.control.master import master_step
from smcspo.control.slave import slave_step
from smcspo.control.state import flush_tiny
from smcspo.sim.channel import (
    deliver_to_master, deliver_to_slave, link_to_master, link_to_slave, log_channel,
)
from smcspo.sim.metrics import accumulate_period
from smcspo.sim.params import (
    L_P1, L_P2, L_PERT_M, L_PERT_S, L_SPOOL, L_TAU_CONTACT, L_TAU_DIST, L_TAU_E, L_TAU_E_HAT, L_TAU_H, L_TAU_H_HAT,
    L_TAU_E_HAT_PRESSURE, L_THETA_M, L_THETA_S, L_U_M, L_U_S, L_VALVE_V,
    PERIOD_SIGNALS, CHANNEL, logs_hydraulic, logs_pressure,
    SLOT_HYDRAULIC, SLOT_MASTER_OBSERVER, SLOT_SLAVE_OBSERVER,
)
from smcspo.world.environment import contact_torque
from smcspo.world.hydraulic import N_WORK, integrate_hydraulic_world
from smcspo.world.hydraulics import N_Z, Z_CYL, Z_P1, Z_P2, Z_XV, valve_volts
from smcspo.world.identified import integrate_world
from smcspo.world.inputs import world_inputs
from smcspo.world.operator import hand_torque
from smcspo.world.params import N_JOINTS, N_X, X_OM_M, X_OM_S, X_TH_M, X_TH_S, X_Z
from smcspo.world.sensors import sense_angles, sense_pressures, sense_torques


@njit(cache=True, inline="always", **NO_REFCOUNT)
def control_period(Pw, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles,
                   disturbances, Pm, Ps, x, integ, sm, ss, ch, link, t, dt, nsub, tol,
                   draws, measured, stage, work, io, log_row):
    """Run one control period ``[t, t + dt)`` in place and return a status.

    Inlined (Numba level) into :func:`run_periods`, as are the stations and the world's
    steps (a call would pass each array as a struct of several words, a sizeable part
    of a period; docs/performance.md). :class:`~smcspo.sim.engine.Stepper` compiles it
    as its own entry point (:func:`step_period`).

    Parameters
    ----------
    Pw : (3,) ``WORLD_JOINT`` records; cyl, sup : ``CYL_PARAMS[2]``, ``SUP_PARAMS[1]`` or None
        The world (:mod:`smcspo.world.params`, :mod:`smcspo.hydraulic_params`); ``None``
        selects the identified slave (eq. 48) and prunes the hydraulic branches.
    knot_t, knot_q : (3, K) float arrays; knot_n, knot_kind : (3,) int arrays
        The operator's intended motion (:mod:`smcspo.world.operator`).
    obstacles : (N, 5) float array; disturbances : (M, 7) float array
        :mod:`smcspo.world.environment`.
    Pm, Ps : (3,) ``MASTER_PARAMS``, ``SLAVE_PARAMS`` records
        The stations (:mod:`smcspo.control.params`).
    x : (12,) or (12 + N_Z,) float array; integ : (3,) float array
        World state ``[th_m, om_m, th_s, om_s]`` (three joints each) [rad, rad/s], then
        on the hydraulic slave its valve, chamber and supply states; the adaptive
        integrator's state (:data:`smcspo.world.params.I_H` ...).
    sm, ss : ``MASTER_STATE``, ``SLAVE_STATE`` records; ch : ``CHANNEL`` record
        The stations' states and the channel (:data:`smcspo.sim.params.CHANNEL`).
    link : tuple or None
        A non-ideal channel (:class:`smcspo.sim.channel.Link`: delays, losses,
        passivity); ``None`` is the ideal channel and prunes its branches.
    t, dt : float
        Start of the period and its length [s]; ``nsub``: the world's RK4 substeps where
        it takes them; ``tol``: the hydraulic slave's adaptive-step tolerance, 0 for
        ``nsub`` RK4 steps.
    draws : (6,) or (12,) float array
        Standard normal draws for the sensor noise ``[master x3, slave x3]``, then the
        torque sensors' when they are noisy (:func:`smcspo.world.compile.noise_columns`).
    measured : bool
        The stations take ``io.y_m``, ``io.y_s`` and ``io.d_m``, ``io.d_s`` as given
        (measurements from outside) instead of the simulated sensors'.
    stage, work : scratch of shapes (3, 3, 2 nsub + 1), (N_WORK, len(x))
        (:func:`period_scratch`); nothing in them outlives the period.
    io : ``PERIOD_SIGNALS`` record
        The period's measurements, commands and the stations' reports.
    log_row : (N_LOG, 3) or (N_LOG_HYDRAULIC, 3) float array
        Receives the logged signals at ``t`` (:data:`smcspo.sim.params.LOG_SIGNALS`,
        then, if it has the rows, ``HYDRAULIC_LOG_SIGNALS`` and, with pressure
        transducers, ``PRESSURE_LOG_SIGNALS``; with a ``link``, its last
        rows ``CHANNEL_LOG_SIGNALS`` at the period's end).

    Returns
    -------
    int
        0, or ``1 + 3 * slot + joint`` for the first state found non-finite or out of
        its physical bounds after the period (``slot`` indexes ``STATE_SIGNALS``).
    """
    world_inputs(knot_t, knot_q, knot_n, knot_kind, disturbances, t, dt, nsub, stage)
    # sensors
    if not measured:
        sense_angles(Pw, x, draws, io.y_m, io.y_s)
        sense_torques(Pw, obstacles, stage, x, draws, io.d_m, io.d_s)
    if cyl is not None:  # the pressure transducers where declared, always simulated
        sense_pressures(Pw, x, draws, io.p_s)
    # master station, on its measurement and the slave's last message
    master_step(Pm, sm, io.y_m, io.d_m, ch.master_received, t, dt, io.u_m, ch.master_sent,
                io.master)
    # channel master -> slave
    if link is None:
        deliver_to_slave(ch)
    else:
        link_to_slave(link, ch, dt)
    # log at t: the world's true signals and what the stations saw and did
    log_period(Pw, obstacles, stage, x, ch, io, log_row)
    # slave station
    slave_step(Ps, ss, io.y_s, io.d_s, io.p_s, ch.slave_received, t, dt, io.commands,
               ch.slave_sent, io.slave)
    log_slave(io, log_row)
    # channel slave -> master
    if link is None:
        deliver_to_master(ch)
    else:
        link_to_master(link, ch, sm.obs, dt)
        log_channel(link, log_row)
    # world: operator, plants and environment over the period, commands held
    if cyl is None:
        integrate_world(Pw, obstacles, disturbances, stage, x, io.u_m, io.commands.actuator,
                        t, dt, nsub)
    else:
        log_hydraulic(cyl, x, io, log_row)
        integrate_hydraulic_world(Pw, cyl, sup, obstacles, disturbances, stage, x, integ,
                                  io.u_m, io.commands.actuator, t, dt, nsub, tol, work)
    flush_tiny(x)
    return check_state(Pw, x, sm.obs, ss.obs)


@njit(cache=True, inline="always", **NO_REFCOUNT)
def log_period(Pw, obstacles, stage, x, ch, io, log_row):
    """The log row's signals at the period's start that precede the slave's step: the
    true angles and torques (the external torque ``tau_e`` split into the obstacles'
    ``tau_contact`` and the injected ``tau_dist``), the master's command and estimates,
    and the reaction-torque estimate the master reflected."""
    for j in range(N_JOINTS):
        p = Pw[j]
        th_s = x[X_TH_S + j]
        log_row[L_THETA_M, j] = x[X_TH_M + j]
        log_row[L_THETA_S, j] = th_s
        log_row[L_TAU_H, j] = hand_torque(p.K_h, p.B_h, stage[0, j, 0], stage[1, j, 0],
                                          x[X_TH_M + j], x[X_OM_M + j])
        tau_c = contact_torque(obstacles, j, th_s, x[X_OM_S + j])
        tau_d = stage[2, j, 0]
        log_row[L_TAU_E, j] = tau_c + tau_d
        log_row[L_TAU_CONTACT, j] = tau_c
        log_row[L_TAU_DIST, j] = tau_d
        log_row[L_TAU_H_HAT, j] = io.master.tau_h_hat[j]
        log_row[L_TAU_E_HAT, j] = ch.master_received.tau_e_hat[j]
        log_row[L_PERT_M, j] = io.master.perturbation[j]
        log_row[L_U_M, j] = io.u_m[j]


@njit(cache=True, inline="always", **NO_REFCOUNT)
def log_slave(io, log_row):
    """The slave station's part of the log row."""
    for j in range(N_JOINTS):
        log_row[L_PERT_S, j] = io.slave.perturbation[j]
        log_row[L_U_S, j] = io.commands.u_s[j]


@njit(cache=True, inline="always", **NO_REFCOUNT)
def log_hydraulic(cyl, x, io, log_row):
    """The hydraulic slave's rows of the log, if ``log_row`` has them: chamber
    pressures and spools at the period's start, and the valve commands after the
    amplifier's saturation (NaN for the base); with pressure transducers, the
    pressure-derived reaction torque at the period's start (``PRESSURE_LOG_SIGNALS``)."""
    if logs_hydraulic(log_row.shape[0]):
        log_row[L_P1, 0] = np.nan
        log_row[L_P2, 0] = np.nan
        log_row[L_SPOOL, 0] = np.nan
        log_row[L_VALVE_V, 0] = np.nan
        for k in range(2):
            o = X_Z + Z_CYL * k
            log_row[L_P1, k + 1] = x[o + Z_P1]
            log_row[L_P2, k + 1] = x[o + Z_P2]
            log_row[L_SPOOL, k + 1] = x[o + Z_XV]
            log_row[L_VALVE_V, k + 1] = valve_volts(cyl[k], io.commands.actuator[k + 1])
        if logs_pressure(log_row.shape[0]):
            for j in range(N_JOINTS):
                log_row[L_TAU_E_HAT_PRESSURE, j] = io.slave.tau_e_hat_pressure[j]


@njit(cache=True, inline="always", **NO_REFCOUNT)
def check_state(Pw, x, obs_m, obs_s):
    """0 if every state is finite and within bounds, else ``1 + 3 * slot + joint``
    (:data:`smcspo.sim.params.STATE_SIGNALS`).

    Each test is one comparison that a NaN fails (``not (lo <= v <= hi)``)."""
    for j in range(N_JOINTS):
        p = Pw[j]
        for slot in range(4):
            v = x[3 * slot + j]
            if slot % 2 == 0:
                if not (p.th_lo <= v <= p.th_hi):
                    return 1 + 3 * slot + j
            elif not (abs(v) <= p.om_max):
                return 1 + 3 * slot + j
        for i in range(3):
            if not (abs(obs_m[j, i]) < np.inf):
                return 1 + 3 * SLOT_MASTER_OBSERVER + j
            if not (abs(obs_s[j, i]) < np.inf):
                return 1 + 3 * SLOT_SLAVE_OBSERVER + j
    for i in range(N_X, x.shape[0]):
        if not (abs(x[i]) < np.inf):
            k = i - N_X
            return 1 + 3 * SLOT_HYDRAULIC + (k // Z_CYL + 1 if k < N_Z - 1 else 0)
    return 0


@njit(cache=True)
def period_scratch(nsub, n_x):
    """The scratch arrays of :func:`control_period` for ``nsub`` world substeps and a world
    state of ``n_x`` entries: ``(stage, work)``. ``stage`` starts at zero: without
    injected torques :func:`smcspo.world.inputs.world_inputs` leaves its torque rows so."""
    return np.zeros((3, N_JOINTS, 2 * nsub + 1)), np.zeros((N_WORK, n_x))


def period_buffers() -> tuple[np.ndarray, np.ndarray]:
    """``(io, ch)``: the period's signals (``PERIOD_SIGNALS``) and the channel
    (``CHANNEL``), one-element record arrays of zeros."""
    return np.zeros(1, PERIOD_SIGNALS), np.zeros(1, CHANNEL)


@njit(cache=True)
def run(Pw, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles, disturbances, Pm, Ps,
        x, integ, sm, ss, ch, link, dt, nsub, tol, n_steps, noise, log, io):
    """Run ``n_steps`` control periods from ``t = 0``, logging each into ``log[k]``.

    ``sm``, ``ss``, ``ch``, ``io``: one-element record arrays (the stations' states, the
    channel, the period's signals); ``link``: the non-ideal channel or None. ``noise``
    holds the standard normal sensor draws, one row of six per period (a single row is
    reused when the sensors are noise-free).
    ``log`` has ``N_LOG`` rows per period, or ``N_LOG_HYDRAULIC`` to log the hydraulic
    signals too. Returns ``(steps_done, status)``: on divergence ``steps_done`` counts
    the periods logged, the last one included.
    """
    stage, work = period_scratch(nsub, x.shape[0])
    return run_periods(Pw, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles,
                       disturbances, Pm, Ps, x, integ, sm, ss, ch, link, dt, nsub, tol,
                       n_steps, noise, log, stage, work, io, 0)


@njit(cache=True, **NO_REFCOUNT)
def run_periods(Pw, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles, disturbances,
                Pm, Ps, x, integ, sm, ss, ch, link, dt, nsub, tol, n_steps, noise, log, stage,
                work, io, k0):
    """The loop of :func:`run` on its scratch arrays (no reference counting: the row
    views ``noise[k]``, ``log[k]`` of every period are free), for the periods ``k0`` to
    ``k0 + n_steps - 1``: it continues from the state it is given, so a long run is
    made chunk by chunk (:mod:`smcspo.sim.stream`; ``noise`` and ``log`` then hold the
    chunk's rows)."""
    nz = noise.shape[0]
    for k in range(n_steps):
        status = control_period(Pw, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles,
                                disturbances, Pm, Ps, x, integ, sm[0], ss[0], ch[0], link,
                                (k0 + k) * dt, dt, nsub, tol, noise[k % nz], False, stage,
                                work, io[0], log[k])
        if status != 0:
            return k + 1, status
    return n_steps, 0


@njit(cache=True, **NO_REFCOUNT)
def run_reduced(Pw, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles, disturbances,
                Pm, Ps, x, integ, sm, ss, ch, link, dt, nsub, tol, n_steps, noise, log_row,
                stage, work, io, r, h, ring, k_f, stops):
    """The loop of :func:`run_periods` keeping no log: each period's row goes into the
    one row ``log_row`` and from there into the summary's accumulators ``r``, ``h``,
    ``ring`` (:func:`smcspo.sim.metrics.accumulate_period`, inlined), the sweeps' fast
    path (:func:`smcspo.sim.engine.simulate_summary`). Returns ``(steps_done, status)``
    as :func:`run`; the row of a period that diverged is left in ``log_row``, not
    accumulated (the caller decides whether it holds data)."""
    nz = noise.shape[0]
    m = ring.shape[0]
    kz = 0  # k % nz and k % m, counted (an integer division is a sizeable part of a period)
    slot = 0
    for k in range(n_steps):
        status = control_period(Pw, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles,
                                disturbances, Pm, Ps, x, integ, sm[0], ss[0], ch[0], link,
                                k * dt, dt, nsub, tol, noise[kz], False, stage, work, io[0],
                                log_row)
        if status != 0:
            return k + 1, status
        accumulate_period(log_row, k, slot, r, h, ring, k_f, stops)
        kz += 1
        if kz == nz:
            kz = 0
        slot += 1
        if slot == m:
            slot = 0
    return n_steps, 0


@njit(cache=True, **NO_REFCOUNT)
def step_period(Pw, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles, disturbances,
                Pm, Ps, x, integ, sm, ss, ch, link, t, dt, nsub, tol, draws, measured, stage,
                work, io, log_row):
    """:func:`control_period` on one-element arrays of its records: the entry point of
    :class:`smcspo.sim.engine.Stepper`."""
    return control_period(Pw, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles,
                          disturbances, Pm, Ps, x, integ, sm[0], ss[0], ch[0], link, t, dt,
                          nsub, tol, draws, measured, stage, work, io[0], log_row)
