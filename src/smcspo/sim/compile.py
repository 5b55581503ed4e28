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
from smcspo.blocks.sensors import standard_normal_draws
from smcspo.blocks.spo import spo_reset
from smcspo import hydraulic_params as hp
from smcspo.blocks.hydraulics import N_Z, hydraulic_slave_rest_state
from smcspo.blocks.linkage import moment_arm
from smcspo.sim.params import (
    C_XD, CTRL_PID, CTRL_SMCSPO, JOINTS, N_CTRL, N_JOINTS, N_X, SLAVE_HYDRAULIC,
    SLAVE_IDENTIFIED, X_TH_M, X_TH_S, X_Z, empty_joint_params,
)
from smcspo.sim.world import exact_step_matrices
from smcspo.units import DEG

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
    #: local error tolerance of the hydraulic slave's adaptive steps; 0: nsub RK4 steps
    tol: float
    n_steps: int
    Z: np.ndarray
    #: SLAVE_IDENTIFIED or SLAVE_HYDRAULIC
    slave_model: int = SLAVE_IDENTIFIED
    #: hydraulic slave records (CYL_PARAMS[2], SUP_PARAMS[1]); the defaults, unused,
    #: on the identified model (one kernel signature for both)
    cyl: np.ndarray | None = None
    sup: np.ndarray | None = None


def hydraulic_params(sc) -> hp.HydraulicSlaveParams:
    """The physical slave of a scenario's ``[hydraulic.*]`` sections, in SI units
    (defaults when the scenario has none)."""
    h = sc.hydraulic
    if h is None:
        return hp.HydraulicSlaveParams()
    v, c, g, lk, su, b = h.valve, h.cylinder, h.linkage, h.links, h.supply, h.base
    bar, lpm = hp.BAR, hp.LPM
    joints = []
    for k, gravity in enumerate(("cos", "half_sin")):
        joints.append(hp.CylinderJointParams(
            link=hp.LinkParams(J_link=lk.inertia[k], M=lk.mass_kg[k], L=lk.length_m[k],
                               gravity=gravity),
            valve=hp.ValveParams(
                q_rated=v.rated_flow_lpm[k] * lpm, dp_rated=v.rated_drop_bar[k] * bar,
                dp0=v.sqrt_width_bar[k] * bar, f_n=v.natural_frequency_hz[k],
                zeta=v.damping_ratio[k], xv_bias=v.null_offset[k],
                u_max=v.command_limit_V[k], c_leak=v.leakage_m3_per_s_Pa[k]),
            cylinder=hp.CylinderParams(
                d_piston=c.piston_diameter_m[k], d_rod=c.rod_diameter_m[k],
                stroke=c.stroke_m[k], V0=c.dead_volume_m3[k], beta=c.bulk_modulus_Pa[k],
                beta_min_frac=c.bulk_modulus_min_fraction[k], p_cav=c.cavitation_bar[k] * bar,
                p_air=c.air_release_bar[k] * bar,
                k_cav=c.cavitation_conductance_m3_per_s_Pa[k], M_p=c.piston_mass_kg[k],
                B_p=c.viscous_friction_Ns_per_m[k], F_c=c.coulomb_friction_N[k],
                v_c=c.coulomb_width_m_per_s[k], k_stop=c.stop_stiffness_N_per_m[k],
                c_stop=c.stop_damping_Ns_per_m[k],
                c_bypass=c.bypass_conductance_m3_per_s_Pa[k]),
            linkage=hp.LinkageParams(a=g.a_m[k], b=g.b_m[k], phi0=math.radians(g.phi0_deg[k]),
                                     L0=g.retracted_length_m[k])))
    rpm = 2.0 * math.pi / 60.0
    return hp.HydraulicSlaveParams(
        base=hp.BaseParams(
            n_gear=b.gear_ratio, eta_gear=b.gear_efficiency, J_rotor=b.rotor_inertia,
            J_load=b.load_inertia, B_motor=b.motor_damping, B_out=b.output_damping,
            T_c_out=b.coulomb_Nm, om_c=b.coulomb_width_rad_per_s,
            T_motor_max=b.torque_limit_Nm, w_motor_knee=b.rated_speed_rpm * rpm,
            w_motor_max=b.max_speed_rpm * rpm),
        link2=joints[0], end_effector=joints[1],
        supply=hp.SupplyParams(
            q_pump=su.pump_flow_lpm * lpm, p_pump_max=su.pump_max_bar * bar,
            dp_pump_cut=su.pump_cutoff_bar * bar, p_relief=su.relief_bar * bar,
            dp_override=su.relief_override_bar * bar, dp_relief=su.relief_width_bar * bar,
            c_supply=su.compliance_m3_per_Pa, p_tank=su.tank_bar * bar))


def actuator_interface(sc, hpar: hp.HydraulicSlaveParams) -> tuple[np.ndarray, np.ndarray]:
    """``(cmd_gain, cmd_offset)`` per joint: the hydraulic slave's actuator command is
    ``cmd_gain * u_s + cmd_offset``. Base: motor torque ``u_s / (eta n)`` [N m, motor
    side]. Cylinders: ``valve_V = u_s / K_u + null_V`` with ``K_u`` from
    :func:`smcspo.hydraulic_params.valve_torque_gain` (or the scenario's
    ``valve_gain_Nm_per_V``) and ``null_V`` from
    :func:`smcspo.hydraulic_params.null_adjust_volts` (0 with ``null_adjust = false``)."""
    itf = sc.hydraulic.interface
    gain = np.zeros(N_JOINTS)
    offset = np.zeros(N_JOINTS)
    gain[0] = 1.0 / hp.base_torque_per_motor_torque(hpar)
    for k, name in enumerate(("link2", "end_effector")):
        j = JOINTS.index(name)
        K_u = (itf.valve_gain_Nm_per_V[k] if itf.valve_gain_Nm_per_V is not None
               else hp.valve_torque_gain(hpar, name))
        gain[j] = 1.0 / K_u
        offset[j] = hp.null_adjust_volts(hpar, name) if itf.null_adjust else 0.0
    return gain, offset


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
    P["cmd_gain"] = 1.0
    F, H = exact_step_matrices(np.concatenate([P["J_m_true"], P["J_s_true"]]),
                               np.concatenate([P["B_m_true"] + P["B_h"], P["B_s_true"]]),
                               np.concatenate([P["K_h"], np.zeros(N_JOINTS)]), sc.dt_s)
    P["F_m"], P["F_s"] = F[:N_JOINTS], F[N_JOINTS:]
    P["H_m"], P["H_s"] = H[:N_JOINTS], H[N_JOINTS:]
    if sc.slave.model == "hydraulic":
        hpar = hydraulic_params(sc)
        P["cmd_gain"], P["cmd_offset"] = actuator_interface(sc, hpar)
        if sc.hydraulic.interface.arm_compensation:
            for name in ("link2", "end_effector"):
                jp = getattr(hpar, name)
                g = jp.linkage
                P[JOINTS.index(name)]["arm_ref"] = moment_arm(g.a, g.b, g.phi0,
                                                              hp.mid_stroke_angle(jp))
        if sc.hydraulic.interface.gravity_compensation:
            # the controllers' model holds the links' gravity (eq. 3-4, 34-37)
            for name in ("link2", "end_effector"):
                g_amp, g_phase = getattr(hpar, name).link.gravity_amp_phase()
                P[JOINTS.index(name)]["g_amp_s"] = g_amp
                P[JOINTS.index(name)]["g_phase_s"] = g_phase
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
    hydraulic = sc.slave.model == "hydraulic"
    # plain structured ndarrays of the module's own dtype objects: a np.recarray, or a
    # fresh dtype object per run, misses Numba's fast argument dispatch (up to ~10 us per
    # call of the kernel from Python)
    cyl, sup = hp.compile_hydraulic_params(hydraulic_params(sc))
    cyl = cyl.view(np.ndarray).view(hp.CYL_PARAMS)
    sup = sup.view(np.ndarray).view(hp.SUP_PARAMS)
    x0 = np.zeros(N_X + (N_Z if hydraulic else 0))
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
    if hydraulic:
        hydraulic_slave_rest_state(cyl, sup, x0[X_TH_S:X_TH_S + N_JOINTS], x0[X_Z:])
        cyl["itf_bridge"] = 1.0 if sc.hydraulic.interface.command == "bridge" else 0.0
    if np.any(P["noise_std"] > 0.0):
        Z = np.empty((n_steps, 2 * N_JOINTS))
        standard_normal_draws(np.random.default_rng(sc.seed), Z)
    else:
        Z = np.zeros((1, 2 * N_JOINTS))
    if not hydraulic:  # None: the kernels prune the hydraulic branches when compiled
        cyl = sup = None
    return Compiled(P, knot_t, knot_q, knot_n, knot_kind, obstacles, disturbances,
                    x0, obs_m0, obs_s0, ctrl0, dt, int(sc.plant_substeps),
                    float(sc.plant_tolerance) if hydraulic and sc.plant_integrator == "adaptive"
                    else 0.0, n_steps, Z,
                    SLAVE_HYDRAULIC if hydraulic else SLAVE_IDENTIFIED, cyl, sup)
