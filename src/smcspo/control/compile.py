"""A validated scenario compiled into the stations' parameter records.

This is the edge where units change: degrees from the file become radians, and the
paper's degree-unit gains (``k1`` [deg/s], ``k2`` [deg/s^2], ``eps0`` [deg], ``K``
[deg/s^2], ``e`` [deg/s]) become radian-unit gains (the ratios ``k1/eps0`` etc. are
unit-free and unchanged). Only configuration and the machine's datasheet parameters are
read here: what the controllers believe, never the simulated plant's state.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from smcspo import hydraulic_params as hp
from smcspo.config import Scenario, load_scenario, validate_raw
from smcspo.control.params import (
    ARCH_FOUR_CHANNEL, ARCH_POSITION_FORCE, ARCH_POSITION_POSITION, CTRL_PID, CTRL_SMCSPO,
    EST_DOB, EST_ESO, EST_PRESSURE, EST_SENSOR, EST_SPO, ITF_BRIDGE, ITF_LINEAR, ITF_PRESSURE,
    ITF_TORQUE,
    MASTER_PARAMS, MASTER_STATE, REF_DIRECT, REF_FILTERED, SLAVE_PARAMS, SLAVE_STATE,
    readonly,
)
from smcspo.control.eso import eso_matrices
from smcspo.control.interface import stall_forces
from smcspo.control.pid import pid_gains_from_bandwidth
from smcspo.control.spo import spo_reset
from smcspo.models.linkage import moment_arm
from smcspo.paper import CYLINDER_JOINTS, JOINTS, N_JOINTS
from smcspo.units import DEG


def as_scenario(scenario: Scenario | str | Path,
                overrides: Mapping[str, Any] | None = None) -> Scenario:
    """A :class:`Scenario` from a scenario, a file path or a built-in name, with
    ``overrides`` applied (a validated scenario is validated again from its raw dict)."""
    if isinstance(scenario, Scenario):
        if overrides:
            return validate_raw(scenario.raw, file=scenario.source_file,
                                base_dir=Path(scenario.source_file).parent, overrides=overrides)
        return scenario
    return load_scenario(scenario, overrides=overrides)


def start_angles(sc: Scenario) -> np.ndarray:
    """The angles both devices start at [rad]: each joint's first intended angle (the
    first waypoint of its move or the first row of the replay), else 0."""
    q = np.zeros(N_JOINTS)
    for mv in sc.operator.moves:
        q[JOINTS.index(mv.joint)] = mv.angles_deg[0] * DEG
    rp = sc.operator.replay
    if rp is not None:
        for name, angles in rp.theta_m_deg.items():
            q[JOINTS.index(name)] = angles[0] * DEG
    return q


def master_state(P: np.ndarray, start) -> np.ndarray:
    """The master station's state at rest on the angles ``start`` [rad]: its observers
    there with zero perturbation, no message sent; a one-element ``MASTER_STATE`` array."""
    S = np.zeros(1, MASTER_STATE)
    for j, q in enumerate(np.broadcast_to(np.asarray(start, float), (N_JOINTS,))):
        spo_reset(P[j]["spo"]["alpha3"], S["obs"][0, j], float(q), 0.0)
        S["eso"][0, j] = (float(q), 0.0, 0.0)
    return S


def slave_state(P: np.ndarray, start) -> np.ndarray:
    """The slave station's state at rest on the angles ``start`` [rad]: its observers
    there with zero perturbation, the desired angles there, the PID states and the last
    commands 0, no message sent; a one-element ``SLAVE_STATE`` array."""
    S = np.zeros(1, SLAVE_STATE)
    for j, q in enumerate(np.broadcast_to(np.asarray(start, float), (N_JOINTS,))):
        spo_reset(P[j]["spo"]["alpha3"], S["obs"][0, j], float(q), 0.0)
        S["x_d"][0, j] = float(q)
        S["eso"][0, j] = (float(q), 0.0, 0.0)
        if P[j]["pressure"]["declared"] > 0.0:  # the first reading starts the filter
            S["transducers"]["p"][0, j] = np.nan
    return S


def _spo(rec: np.ndarray, observer, J, B) -> None:
    g = observer.gains()
    rec["k1"] = np.multiply(g.k1, DEG)
    rec["k2"] = np.multiply(g.k2, DEG)
    rec["alpha3"] = g.alpha3
    rec["eps0"] = np.multiply(g.eps0_deg, DEG)
    rec["J"] = J
    rec["B"] = B


#: ``[estimator.*] kind`` -> ``EST_*`` (``"pressure"``: the cylinder joints only, the
#: base keeps the SPO's, :func:`_pressure_transducers`).
ESTIMATOR_KINDS = {"spo": EST_SPO, "dob": EST_DOB, "eso": EST_ESO, "sensor": EST_SENSOR,
                   "pressure": EST_SPO}


def _estimator(P: np.ndarray, cfg, J, B, dt: float) -> None:
    """The station's torque estimator (``[estimator.*]``): its kind and, for the
    disturbance observer and the ESO, its bandwidth on the station's model; for the
    torque sensor its filter."""
    P["estimator"] = ESTIMATOR_KINDS[cfg.kind]
    if cfg.kind == "dob":
        dob = P["dob"]
        dob["g"] = cfg.bandwidth
        dob["J"] = J
        dob["B"] = B
        dob["decay"] = np.exp(-np.asarray(cfg.bandwidth) * dt)
    elif cfg.kind == "eso":
        eso = P["eso"]
        for j in range(N_JOINTS):
            eso[j]["w"] = cfg.bandwidth[j]
            eso[j]["J"] = J[j]
            eso[j]["phi"], eso[j]["gam"] = eso_matrices(cfg.bandwidth[j], J[j], B[j], dt)
    elif cfg.kind == "sensor":
        P["sensor"]["g"] = cfg.bandwidth
        P["sensor"]["decay"] = np.exp(-np.asarray(cfg.bandwidth) * dt)


#: ``impedance.architecture`` -> ``ARCH_*``.
ARCHITECTURES = {"position-force": ARCH_POSITION_FORCE,
                 "position-position": ARCH_POSITION_POSITION,
                 "4-channel": ARCH_FOUR_CHANNEL}


def _four_channel(P: np.ndarray, sc: Scenario) -> None:
    """The 4-channel's gains (``[impedance.four_channel]`` with its default rule) into a
    station's ``four`` records; zeros for the other architectures."""
    fc = sc.impedance.four_channel
    if fc is None:
        return
    for name, v in fc.gains().items():
        P["four"][name] = v
    k_f = np.asarray(sc.impedance.force_scale, float)
    P["four"]["inv_k_f"] = np.divide(1.0, k_f, out=np.zeros(N_JOINTS), where=k_f > 0)


def master_params(sc: Scenario) -> np.ndarray:
    """The master station's ``MASTER_PARAMS`` per joint (read-only): its SPO on the
    master's model (eq. 38, Table 2), the impedance (eq. 40), the motor's limit."""
    P = np.zeros(N_JOINTS, MASTER_PARAMS)
    _spo(P["spo"], sc.observer.master, sc.master.inertia, sc.master.damping)
    imp = P["impedance"]
    imp["J_d"] = sc.impedance.inertia
    imp["B_d"] = sc.impedance.damping
    imp["K_d"] = sc.impedance.stiffness
    imp["k_f"] = sc.impedance.force_scale
    imp["th_ref"] = np.multiply(sc.impedance.reference_deg, DEG)
    P["u_max"] = sc.master.torque_limit_Nm
    P["architecture"] = ARCHITECTURES[sc.impedance.architecture]
    if sc.impedance.coupling_bandwidth is not None:
        lam = np.asarray(sc.impedance.coupling_bandwidth)
        P["coupling"]["K_c"] = imp["J_d"] * lam ** 2
        P["coupling"]["B_c"] = 2.0 * imp["J_d"] * lam
    _four_channel(P, sc)
    _estimator(P, sc.estimator.master, sc.master.inertia, sc.master.damping, sc.dt_s)
    return readonly(P)


def slave_params(sc: Scenario) -> np.ndarray:
    """The slave station's ``SLAVE_PARAMS`` per joint (read-only): its SPO on the
    slave's model (eq. 48, Table 2; with the links' gravity on the hydraulic slave), the
    controller and its desired trajectory, the input limit and the actuator interface."""
    P = np.zeros(N_JOINTS, SLAVE_PARAMS)
    _spo(P["spo"], sc.observer.slave, sc.slave.inertia, sc.slave.damping)
    ctl = sc.controller
    P["controller"] = CTRL_PID if ctl.kind == "pid" else CTRL_SMCSPO
    P["reference"] = REF_DIRECT if ctl.reference == "direct" else REF_FILTERED
    pid = P["pid"]
    if ctl.pid is not None:
        if ctl.pid.bandwidth is not None:
            gains = [pid_gains_from_bandwidth(J, B, lam, tau_f) for J, B, lam, tau_f in
                     zip(sc.slave.inertia, sc.slave.damping, ctl.pid.bandwidth,
                         ctl.pid.derivative_filter_s)]
            pid["kp"], pid["ki"], pid["kd"] = (np.array(g) for g in zip(*gains))
        else:
            pid["kp"], pid["ki"], pid["kd"] = ctl.pid.kp, ctl.pid.ki, ctl.pid.kd
        pid["tau_f"] = ctl.pid.derivative_filter_s
        pid["i_lim"] = ctl.pid.integral_limit_Nm
    else:
        pid["tau_f"] = 1.0
    smc = P["smc"]
    smc["c"] = ctl.c
    smc["K"] = np.multiply(ctl.K, DEG)
    smc["e"] = np.multiply(ctl.boundary, DEG)
    P["u_max"] = sc.slave.torque_limit_Nm
    P["interface"]["D_s"] = sc.slave.damping
    P["architecture"] = ARCHITECTURES[sc.impedance.architecture]
    _four_channel(P, sc)
    _estimator(P, sc.estimator.slave, sc.slave.inertia, sc.slave.damping, sc.dt_s)
    if sc.slave.model == "hydraulic":
        _hydraulic_interface(sc, P)
    else:
        P["interface"]["kind"] = ITF_TORQUE
    return readonly(P)


def interface_machine(sc: Scenario) -> tuple[hp.HydraulicSlaveParams, float, float]:
    """The machine as the slave station's interface and gravity model believe it, and the
    supply and tank pressures [Pa abs] its bridge inversion assumes: the plant's
    ``[hydraulic.*]`` parameters (:func:`smcspo.hydraulic_params.from_scenario`) with the
    keys of ``[hydraulic.interface.model]`` in their place, except the valves' leakage
    and null, which default to the datasheet's (``hydraulic_params`` defaults; a centred
    null), not the plant's: a controller does not know how the machine as built departs
    from them (issue 18) until it is commissioned (:mod:`smcspo.commission`)."""
    plant = hp.from_scenario(sc)
    datasheet = hp.HydraulicSlaveParams()
    mdl = sc.hydraulic.interface.model
    joints = {}
    for k, name in enumerate(CYLINDER_JOINTS):
        jp = getattr(plant, name)

        def pick(key, default, scale=1.0):
            v = getattr(mdl, key)
            return default if v is None else v[k] * scale

        v, cy, g, ln = jp.valve, jp.cylinder, jp.linkage, jp.link
        joints[name] = dataclasses.replace(
            jp,
            valve=dataclasses.replace(
                v, q_rated=pick("rated_flow_lpm", v.q_rated, hp.LPM),
                dp_rated=pick("rated_drop_bar", v.dp_rated, hp.BAR),
                # the leakage, not a datasheet key of the plant's: the datasheet's
                c_leak=pick("leakage_m3_per_s_Pa", getattr(datasheet, name).valve.c_leak),
                xv_bias=pick("null_offset", 0.0),
                u_max=pick("command_limit_V", v.u_max)),
            cylinder=dataclasses.replace(
                cy, d_piston=pick("piston_diameter_m", cy.d_piston),
                d_rod=pick("rod_diameter_m", cy.d_rod),
                B_p=pick("viscous_friction_Ns_per_m", cy.B_p),
                F_c=pick("coulomb_friction_N", cy.F_c),
                v_c=pick("coulomb_width_m_per_s", cy.v_c)),
            linkage=dataclasses.replace(
                g, a=pick("a_m", g.a), b=pick("b_m", g.b), phi0=pick("phi0_deg", g.phi0, DEG)),
            link=dataclasses.replace(ln, M=pick("link_mass_kg", ln.M),
                                     L=pick("link_length_m", ln.L)))
    believed = dataclasses.replace(plant, **joints)
    ps = (hp.rest_supply_pressure(believed) if mdl.supply_bar is None
          else mdl.supply_bar * hp.BAR)
    pt = believed.supply.p_tank if mdl.tank_bar is None else mdl.tank_bar * hp.BAR
    return believed, ps, pt


def _hydraulic_interface(sc: Scenario, P: np.ndarray) -> None:
    """The hydraulic slave's interface records and the links' gravity in the SPO's
    nominal model (eq. 3-4, 34-37), from what the controller believes of the machine."""
    itf_cfg = sc.hydraulic.interface
    m, ps, pt = interface_machine(sc)
    itf = P["interface"]
    itf[0]["kind"] = ITF_LINEAR
    itf[0]["cmd_gain"] = 1.0 / hp.base_torque_per_motor_torque(m)
    itf[0]["u_max"] = m.base.T_motor_max  # the drive's torque limit [N m, motor side]
    for k, name in enumerate(CYLINDER_JOINTS):
        j = JOINTS.index(name)
        jp = getattr(m, name)
        v, cy, g = jp.valve, jp.cylinder, jp.linkage
        rec = itf[j]
        rec["kind"] = {"bridge": ITF_BRIDGE, "pressure": ITF_PRESSURE}.get(itf_cfg.command,
                                                                          ITF_LINEAR)
        K_u = (itf_cfg.valve_gain_Nm_per_V[k] if itf_cfg.valve_gain_Nm_per_V is not None
               else hp.valve_torque_gain(m, name))
        rec["cmd_gain"] = 1.0 / K_u
        # the believed null (valve.xv_bias of the belief) is part of the null adjustment
        rec["xv_null"] = v.xv_bias if itf_cfg.null_adjust else 0.0
        rec["cmd_offset"] = ((hp.null_adjust_volts(m, name) - v.xv_bias * v.u_max)
                             if itf_cfg.null_adjust else 0.0)
        if itf_cfg.arm_compensation:
            rec["arm_ref"] = moment_arm(g.a, g.b, g.phi0, hp.mid_stroke_angle(jp))
        rec["k_orifice"] = v.k_orifice
        rec["c_leak"] = v.c_leak
        rec["u_max"] = v.u_max
        rec["A1"], rec["A2"] = cy.A1, cy.A2
        rec["B_p"], rec["F_c"], rec["v_c"] = cy.B_p, cy.F_c, cy.v_c
        rec["a"], rec["b"], rec["phi0"] = g.a, g.b, g.phi0
        rec["ps"], rec["pt"] = ps, pt
        rec["F_lo"], rec["F_hi"] = stall_forces(rec)
        if itf_cfg.gravity_compensation:
            P[j]["spo"]["g_amp"], P[j]["spo"]["g_phase"] = jp.link.gravity_amp_phase()
        if itf_cfg.command == "pressure":
            rec["p_gain"] = (itf_cfg.pressure_gain_V_per_bar[k] / (hp.BAR * cy.A1)
                             if itf_cfg.pressure_gain_V_per_bar is not None else
                             pressure_loop_gain(m, name, itf_cfg.pressure_loop_bandwidth_rad_s))
            rec["p_int"] = itf_cfg.pressure_integral_rate_per_s * sc.dt_s
    if sc.hydraulic.transducers is not None:
        _pressure_transducers(sc, P, m)


def pressure_loop_gain(m: hp.HydraulicSlaveParams, name: str, bandwidth: float) -> float:
    """The load-pressure loop's gain [V per N of piston force error] that puts the
    loop's pole at ``bandwidth`` [rad/s] on the machine ``m`` as the interface believes
    it, at mid-stroke with the piston held (Merritt 1967, ch. 9; Jelali & Kroll 2003,
    ch. 7).

    With the piston held, a spool step ``dxv`` changes the force at the rate
    ``F' = beta (A1/V1 + A2/V2) k_q dxv`` (A7, each land's flow gain ``k_q`` at the
    centred operating point, :func:`smcspo.hydraulic_params.centred_flow_gain`; the
    chambers' volumes ``V1``, ``V2`` at mid-stroke), so the loop ``xv = K (F_ref - F)``
    has its pole at ``K beta (A1/V1 + A2/V2) k_q``; with the link free to move the
    loop and the hydraulic spring make ``s^2 + K rate s + w_h^2`` (``w_h`` the oil
    column's frequency), damped by the loop. This is the held piston's design only: in
    the closed teleoperation loop a proportional gain on the valve's pressure gain takes
    away the valve's natural damping that eq. 48's ``D_s`` stands for, and the paper's
    contact runs went unstable from some 20-50 rad/s (docs/hydraulic-model.md), which is
    why the default is 0 and the interface's integral action does the work."""
    jp = getattr(m, name)
    cy, v = jp.cylinder, jp.valve
    V1 = cy.V0 + cy.A1 * 0.5 * cy.stroke
    V2 = cy.V0 + cy.A2 * 0.5 * cy.stroke
    rate = cy.beta * (cy.A1 / V1 + cy.A2 / V2) * hp.centred_flow_gain(m, name)
    return v.u_max * bandwidth / rate


def _pressure_transducers(sc: Scenario, P: np.ndarray, m: hp.HydraulicSlaveParams) -> None:
    """The slave station's use of ``[hydraulic.transducers]``: the readings' filter, the
    pressure-derived reaction torque's low pass on the believed inertia and gravity of
    each cylinder joint, and, with ``[estimator.slave] kind = "pressure"``, that
    estimate as the reaction torque sent to the master (the base keeps the SPO's: it
    has no cylinder). Uses pressure transducers: not sensorless."""
    tc = sc.hydraulic.transducers
    dt = sc.dt_s
    for k, name in enumerate(CYLINDER_JOINTS):
        j = JOINTS.index(name)
        jp = getattr(m, name)
        pr = P[j]["pressure"]
        pr["declared"] = 1.0
        tau = tc.filter_time_constant_s[k]
        pr["decay"] = np.exp(-dt / tau) if tau > 0.0 else 0.0
        pr["g_amp"], pr["g_phase"] = jp.link.gravity_amp_phase()
        g = tc.estimate_bandwidth_rad_s[k]
        r = moment_arm(jp.linkage.a, jp.linkage.b, jp.linkage.phi0, hp.mid_stroke_angle(jp))
        pr["dob"]["g"] = g
        pr["dob"]["J"] = jp.link.J_link + jp.cylinder.M_p * r * r
        pr["dob"]["B"] = 0.0
        pr["dob"]["decay"] = np.exp(-g * dt)
        if sc.estimator.slave.kind == "pressure":
            P[j]["estimator"] = EST_PRESSURE
