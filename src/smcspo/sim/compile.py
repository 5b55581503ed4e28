"""Compile a validated :class:`~smcspo.config.Scenario` into the numeric arrays of a run.

This is the edge where units change: degrees from the file become radians, and the
paper's degree-unit gains (``k1`` [deg/s], ``k2`` [deg/s^2], ``eps0`` [deg], ``K``
[deg/s^2], ``e`` [deg/s]) become radian-unit gains (the ratios ``k1/eps0`` etc. are
unit-free and unchanged).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from smcspo.blocks.environment import ABOVE, BELOW, SINE, STEP
from smcspo.blocks.operator import LINEAR, MIN_JERK
from smcspo.blocks.pid import pid_gains_from_bandwidth
from smcspo.blocks.spo import spo_reset
from smcspo.sim.params import C_XD, CTRL_PID, CTRL_SMCSPO, JOINTS, N_CTRL, N_JOINTS, N_X, X_TH_M, X_TH_S, empty_joint_params

DEG = math.pi / 180.0
#: Rate bound beyond which a joint is taken to have diverged [rad/s] (about 2900 deg/s).
OMEGA_MAX = 50.0
#: Angle margin beyond the joint range before a state is taken as diverged [rad].
ANGLE_MARGIN = math.pi / 2


class Compiled(NamedTuple):
    """Everything :func:`smcspo.sim.loop.run` needs, as plain arrays."""

    P: np.ndarray
    knot_t: np.ndarray
    knot_q: np.ndarray
    knot_n: np.ndarray
    knot_kind: np.ndarray
    obstacles: np.ndarray
    disturbances: np.ndarray
    x0: np.ndarray
    obs_m0: np.ndarray
    obs_s0: np.ndarray
    ctrl0: np.ndarray
    dt: float
    nsub: int
    n_steps: int
    Z: np.ndarray


def joint_params(sc) -> np.ndarray:
    """The per-joint parameter records of a scenario (radian units)."""
    P = empty_joint_params()
    mm = sc.mismatch
    P["J_m"] = sc.master.inertia
    P["B_m"] = sc.master.damping
    P["J_s"] = sc.slave.inertia
    P["B_s"] = sc.slave.damping
    P["J_m_true"] = np.multiply(sc.master.inertia, mm.master_inertia)
    P["B_m_true"] = np.multiply(sc.master.damping, mm.master_damping)
    P["J_s_true"] = np.multiply(sc.slave.inertia, mm.slave_inertia)
    P["B_s_true"] = np.multiply(sc.slave.damping, mm.slave_damping)
    P["u_m_max"] = sc.master.torque_limit_Nm
    P["u_s_max"] = sc.slave.torque_limit_Nm
    for side, suffix in ((sc.observer.master, "_m"), (sc.observer.slave, "_s")):
        g = side.gains()
        P["k1" + suffix] = np.multiply(g.k1, DEG)
        P["k2" + suffix] = np.multiply(g.k2, DEG)
        P["alpha3" + suffix] = g.alpha3
        P["eps0" + suffix] = np.multiply(g.eps0_deg, DEG)
    ctl = sc.controller
    P["ctrl_kind"] = CTRL_PID if ctl.kind == "pid" else CTRL_SMCSPO
    if ctl.pid is not None:
        if ctl.pid.bandwidth is not None:
            gains = [pid_gains_from_bandwidth(J, B, lam) for J, B, lam in
                     zip(sc.slave.inertia, sc.slave.damping, ctl.pid.bandwidth)]
            P["kp"], P["ki"], P["kd"] = (np.array(g) for g in zip(*gains))
        else:
            P["kp"], P["ki"], P["kd"] = ctl.pid.kp, ctl.pid.ki, ctl.pid.kd
        P["tau_f"] = ctl.pid.derivative_filter_s
        P["i_lim"] = ctl.pid.integral_limit_Nm
    else:
        P["tau_f"] = 1.0
    P["c"] = sc.controller.c
    P["K"] = np.multiply(sc.controller.K, DEG)
    P["e"] = np.multiply(sc.controller.boundary, DEG)
    P["J_d"] = sc.impedance.inertia
    P["B_d"] = sc.impedance.damping
    P["K_d"] = sc.impedance.stiffness
    P["k_f"] = sc.impedance.force_scale
    P["th_ref"] = np.multiply(sc.impedance.reference_deg, DEG)
    P["K_h"] = sc.operator.stiffness
    P["B_h"] = sc.operator.damping
    P["noise_std"] = np.multiply(sc.sensors.noise_std_deg, DEG)
    P["resolution"] = np.multiply(sc.sensors.resolution_deg, DEG)
    P["th_lo"] = np.multiply(sc.slave.min_deg, DEG) - ANGLE_MARGIN
    P["th_hi"] = np.multiply(sc.slave.max_deg, DEG) + ANGLE_MARGIN
    P["om_max"] = OMEGA_MAX
    return P


def operator_knots(sc):
    """Knot tables of the operator's intended motion (moves and CSV replay)."""
    rows: list[tuple[np.ndarray, np.ndarray, int]] = [
        (np.zeros(1), np.zeros(1), MIN_JERK) for _ in JOINTS]
    for mv in sc.operator.moves:
        j = JOINTS.index(mv.joint)
        rows[j] = (np.asarray(mv.times_s, float), np.multiply(mv.angles_deg, DEG), MIN_JERK)
    rp = sc.operator.replay
    if rp is not None:
        for name, angles in rp.theta_m_deg.items():
            j = JOINTS.index(name)
            rows[j] = (np.asarray(rp.t, float), np.multiply(angles, DEG), LINEAR)
    width = max(len(r[0]) for r in rows)
    knot_t = np.zeros((N_JOINTS, width))
    knot_q = np.zeros((N_JOINTS, width))
    knot_n = np.zeros(N_JOINTS, np.int64)
    knot_kind = np.zeros(N_JOINTS, np.int64)
    for j, (t, q, kind) in enumerate(rows):
        knot_t[j, : len(t)] = t
        knot_q[j, : len(q)] = q
        knot_n[j] = len(t)
        knot_kind[j] = kind
    return knot_t, knot_q, knot_n, knot_kind


def environment_tables(sc):
    """Obstacle and disturbance tables (see :mod:`smcspo.blocks.environment`)."""
    obstacles = np.array(
        [(JOINTS.index(o.joint), o.position_deg * DEG, ABOVE if o.side == "above" else BELOW,
          o.stiffness, o.damping) for o in sc.environment.obstacles], float).reshape(-1, 5)
    disturbances = np.array(
        [(JOINTS.index(d.joint), SINE if d.kind == "sine" else STEP, d.amplitude_Nm,
          d.frequency_hz or 0.0, d.start_s, math.inf if d.end_s is None else d.end_s,
          (d.phase_deg or 0.0) * DEG) for d in sc.disturbances], float).reshape(-1, 7)
    return obstacles, disturbances


def compile_scenario(sc) -> Compiled:
    """Turn a validated scenario into the arrays of a run, initial state included.

    Both devices start at rest at the operator's first intended angle of each joint;
    the observers start on the measured position with zero perturbation. Sensor noise
    draws come from ``numpy.random.default_rng(seed)``.
    """
    P = joint_params(sc)
    knot_t, knot_q, knot_n, knot_kind = operator_knots(sc)
    obstacles, disturbances = environment_tables(sc)
    dt = 1.0 / sc.control_rate_hz
    n_steps = int(round(sc.duration_s * sc.control_rate_hz))
    x0 = np.zeros(N_X)
    obs_m0 = np.zeros((N_JOINTS, 3))
    obs_s0 = np.zeros((N_JOINTS, 3))
    ctrl0 = np.zeros((N_JOINTS, N_CTRL))
    for j in range(N_JOINTS):
        q0 = knot_q[j, 0]
        x0[X_TH_M + j] = q0
        x0[X_TH_S + j] = q0
        ctrl0[j, C_XD] = q0
        spo_reset(P[j]["alpha3_m"], obs_m0[j], q0, 0.0)
        spo_reset(P[j]["alpha3_s"], obs_s0[j], q0, 0.0)
    if np.any(P["noise_std"] > 0.0):
        Z = np.random.default_rng(sc.seed).standard_normal((n_steps, 2 * N_JOINTS))
    else:
        Z = np.zeros((1, 2 * N_JOINTS))
    return Compiled(P, knot_t, knot_q, knot_n, knot_kind, obstacles, disturbances,
                    x0, obs_m0, obs_s0, ctrl0, dt, int(sc.plant_substeps), n_steps, Z)
