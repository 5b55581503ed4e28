"""Physics of the hydraulic slave (smcspo.world.hydraulics, smcspo.models.linkage,
hydraulic_params).

Steady states against hand calculations, sign conventions, mass balance, valve
passivity, linkage identities and the linearised model against Table 2. Runs use a
fixed-step RK4 written here so the kernels are tested, not an integrator.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from smcspo.control import interface as itf
from smcspo.models.gravity import gravity_torque
from smcspo.world import hydraulics as hy
from smcspo.models.linkage import (
    cylinder_length, joint_angle_at_length, moment_arm, moment_arm_slope,
)
from smcspo.hydraulic_params import (
    BAR, TABLE2_D_S, TABLE2_J_S, HydraulicSlaveParams, compile_hydraulic_params,
    centred_calibration, linearised_joint, mid_stroke_angle, rest_supply_pressure,
)

from smcspo.paper import JOINTS  # noqa: E402
#: relative tolerance on the linearised model vs Table 2
TABLE2_RTOL = 0.01



def piston_positions(cyl, th):
    """Piston positions ``[link2, end_effector]`` at the joint angles ``th`` [m]."""
    return np.array([cylinder_length(c["a"], c["b"], c["phi0"], th[k + 1]) - c["L0"]
                     for k, c in enumerate(cyl)])

def params(**cyl_changes):
    """Default parameters with fields of both cylinders' ``CylinderParams`` or
    ``ValveParams`` replaced (``cylinder__F_c=0.0``, ``valve__c_leak=...``)."""
    p = HydraulicSlaveParams()
    out = {}
    for name in ("link2", "end_effector"):
        jp = getattr(p, name)
        sub = {}
        for key, val in cyl_changes.items():
            part, fieldname = key.split("__")
            sub.setdefault(part, {})[fieldname] = val
        for part, ch in sub.items():
            jp = dataclasses.replace(jp, **{part: dataclasses.replace(getattr(jp, part), **ch)})
        out[name] = jp
    return dataclasses.replace(p, **out)


# ---------------------------------------------------------------- test integrator

N_EXTRA = 12  # per cylinder k (offset 6k): int(qa + qcav1), int(-qb + qcav2),
#               int(V1/beta p1'), int(V2/beta p2'), hydraulic power in, F_p x'


def deriv(cyl, sup, Y, cmd, tau_e, lock):
    th, om, z = Y[0:3], Y[3:6], Y[6:6 + hy.N_Z]
    dth, dom, dz = np.zeros(3), np.zeros(3), np.zeros(hy.N_Z)
    hy.hydraulic_slave_rhs(cyl, sup, th, om, z, cmd, tau_e, dth, dom, dz)
    for j in range(3):
        if lock[j]:
            dth[j] = 0.0
            dom[j] = 0.0
    ex = np.zeros(N_EXTRA)
    s = sup[0]
    ps, pt = z[hy.Z_PS], s.p_tank
    for k in range(2):
        c = cyl[k]
        o = hy.Z_CYL * k
        p1, p2 = z[o + hy.Z_P1], z[o + hy.Z_P2]
        x, xd, r, _, _ = hy.piston_kinematics(c, th[k + 1], om[k + 1])
        qa, qb, qs, qt = hy.valve_flows(c, ps, pt, p1, p2, z[o + hy.Z_XV])
        V1, V2 = hy.chamber_volumes(c, x)
        e = 6 * k
        ex[e + 0] = qa + hy.cavitation_flow(c, p1)
        ex[e + 1] = -qb + hy.cavitation_flow(c, p2)
        ex[e + 2] = V1 / hy.effective_bulk_modulus(c, p1) * dz[o + hy.Z_P1]
        ex[e + 3] = V2 / hy.effective_bulk_modulus(c, p2) * dz[o + hy.Z_P2]
        ex[e + 4] = ps * qs - pt * qt
        ex[e + 5] = (c.A1 * p1 - c.A2 * p2) * xd
    return np.concatenate((dth, dom, dz, ex))


def simulate(p, th0, *, cmd=(0.0, 0.0, 0.0), tau_e=(0.0, 0.0, 0.0), T=0.5, dt=1e-4,
             lock=(True, False, False), z0=None, every=None):
    """RK4 run from rest at ``th0``; returns (final Y, list of sampled Y)."""
    cyl, sup = compile_hydraulic_params(p)
    th0 = np.asarray(th0, float)
    z = np.zeros(hy.N_Z)
    hy.hydraulic_slave_rest_state(cyl, sup, th0, z)
    if z0 is not None:
        z[:] = z0
    Y = np.concatenate((th0, np.zeros(3), z, np.zeros(N_EXTRA)))
    cmd, tau_e = np.asarray(cmd, float), np.asarray(tau_e, float)
    samples = []
    for i in range(int(round(T / dt))):
        k1 = deriv(cyl, sup, Y, cmd, tau_e, lock)
        k2 = deriv(cyl, sup, Y + 0.5 * dt * k1, cmd, tau_e, lock)
        k3 = deriv(cyl, sup, Y + 0.5 * dt * k2, cmd, tau_e, lock)
        k4 = deriv(cyl, sup, Y + dt * k3, cmd, tau_e, lock)
        Y = Y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if every and i % every == 0:
            samples.append(Y.copy())
    return Y, samples, cyl, sup


def steady_supply(cyl, sup, leak_flow):
    """Supply pressure where pump flow = relief flow + ``leak_flow(ps)`` [Pa]."""
    s = sup[0]

    def f(ps):
        qp, qr = hy.supply_flows(s, ps)
        return qp - qr - leak_flow(ps)
    return brentq(f, s.p_relief - 20 * BAR, s.p_pump_max + s.dp_pump_cut)


TH_MID = mid_stroke_angle(HydraulicSlaveParams().link2)
TH0 = (0.0, TH_MID, TH_MID)


# ---------------------------------------------------------------- sqrt regularisation

def test_sqrt_reg_is_odd_smooth_and_converges():
    dp0 = 1.0e5
    dp = np.linspace(-5e6, 5e6, 2001)
    f = np.array([hy.sqrt_reg(v, dp0) for v in dp])
    g = np.array([hy.sqrt_reg(-v, dp0) for v in dp])
    np.testing.assert_allclose(f, -g, rtol=0, atol=1e-12)
    # smooth: finite slope dp0^-1/2 at zero, central differences agree with it
    h = 1.0
    slope0 = (hy.sqrt_reg(h, dp0) - hy.sqrt_reg(-h, dp0)) / (2 * h)
    assert slope0 == pytest.approx(dp0**-0.5, rel=1e-6)
    # the slope is continuous (no kink): one-sided differences agree at small dp
    for v in (0.0, 0.3 * dp0, dp0, 3 * dp0):
        left = (hy.sqrt_reg(v, dp0) - hy.sqrt_reg(v - h, dp0)) / h
        right = (hy.sqrt_reg(v + h, dp0) - hy.sqrt_reg(v, dp0)) / h
        assert left == pytest.approx(right, rel=1e-4)
    # converges to sqrt: relative error (1 + (dp0/dp)^2)^(-1/4) - 1
    for m in (20.0, 100.0, 1000.0):
        v = m * dp0
        err = hy.sqrt_reg(v, dp0) / math.sqrt(v) - 1.0
        assert err == pytest.approx((1 + m**-2) ** -0.25 - 1.0, rel=1e-9)
        assert abs(err) < 0.26 / m**2 + 1e-15


# ---------------------------------------------------------------- valve

def test_flow_fully_open_valve_matches_rated_flow():
    p = params(valve__c_leak=0.0)
    cyl, sup = compile_hydraulic_params(p)
    c = cyl[0]
    q_rated, dp_r, dp0 = c.q_rated, c.dp_rated, c.dp0
    pt = 1.0 * BAR
    corr = lambda dp: (1.0 + (dp0 / dp) ** 2) ** -0.25  # noqa: E731  sqrt_reg / sqrt
    for dp in (35.0 * BAR, 80.0 * BAR):
        ps, p1, p2 = 150.0 * BAR, 150.0 * BAR - dp, pt + dp
        qa, qb, qs, qt = hy.valve_flows(c, ps, pt, p1, p2, 1.0)
        hand = q_rated * math.sqrt(dp / dp_r) * corr(dp)  # Q = Q_rated xv sqrt(dp/dp_rated)
        assert qa == pytest.approx(hand, rel=1e-12)
        assert qb == pytest.approx(hand, rel=1e-12)
        assert qs == pytest.approx(qa) and qt == pytest.approx(qb)
        # negative spool: P->B, A->T
        p1n, p2n = pt + dp, ps - dp
        qa, qb, qs, qt = hy.valve_flows(c, ps, pt, p1n, p2n, -1.0)
        assert qa == pytest.approx(-hand, rel=1e-12)
        assert qb == pytest.approx(-hand, rel=1e-12)
    # at the rated drop (35 bar per land) and full opening: the rated flow (20 l/min)
    qa = hy.valve_flows(c, 100 * BAR, pt, 65 * BAR, 36 * BAR, 1.0)[0]
    assert qa == pytest.approx(20.0e-3 / 60.0, rel=1e-3)
    # beyond full travel the flow does not grow
    assert hy.valve_flows(c, 100 * BAR, pt, 65 * BAR, 36 * BAR, 1.3)[0] == qa


def test_valve_flow_identity_and_leakage():
    cyl, _ = compile_hydraulic_params(HydraulicSlaveParams())
    c = cyl[1]
    rng = np.random.default_rng(0)
    for _ in range(200):
        ps, pt = 200 * BAR, 1 * BAR
        p1, p2 = rng.uniform(0.5, 210, 2) * BAR
        xv = rng.uniform(-1.2, 1.2)
        qa, qb, qs, qt = hy.valve_flows(c, ps, pt, p1, p2, xv)
        assert qs - qt == pytest.approx(qa - qb, rel=1e-12, abs=1e-18)
    # centred spool: only the laminar leakage c_leak * dp across each land
    qa, qb, qs, qt = hy.valve_flows(c, 200 * BAR, 1 * BAR, 100 * BAR, 100 * BAR, 0.0)
    assert qs == pytest.approx(c.c_leak * 2 * 100 * BAR)
    assert qa == pytest.approx(c.c_leak * ((200 - 100) - (100 - 1)) * BAR)


def test_spool_dynamics_saturation_and_bias():
    p = HydraulicSlaveParams()
    cyl, _ = compile_hydraulic_params(p)
    c = cyl[0]
    assert hy.valve_volts(c, 25.0) == 10.0 and hy.valve_volts(c, -25.0) == -10.0
    # static gain: xv_ref = u / 10 V
    assert hy.spool_rhs(c, 5.0, 0.5, 0.0) == (0.0, pytest.approx(0.0, abs=1e-9))
    # step response of the 2nd-order spool: overshoot exp(-pi z / sqrt(1 - z^2))
    xv, vv, dt, peak = 0.0, 0.0, 1e-6, 0.0
    for _ in range(20000):
        a1 = hy.spool_rhs(c, 1.0, xv, vv)
        xv, vv = xv + dt * a1[0], vv + dt * a1[1]
        peak = max(peak, xv)
    z = c.zeta_v
    assert peak / 0.1 - 1 == pytest.approx(math.exp(-math.pi * z / math.sqrt(1 - z * z)),
                                          abs=2e-3)
    pb = params(valve__xv_bias=0.02)
    cb, _ = compile_hydraulic_params(pb)
    assert hy.spool_rhs(cb[0], 0.0, 0.02, 0.0)[1] == pytest.approx(0.0, abs=1e-9)


# ---------------------------------------------------------------- steady states

def test_stall_force_at_relief_pressure():
    """Fully open valve, piston locked: p1 -> ps, p2 -> pt, ps -> the relief setting
    (plus its override for the leakage-reduced pump flow); force A1 p_s - A2 p_t."""
    p = HydraulicSlaveParams()
    cmd = (0.0, 10.0, 10.0)
    Y, _, cyl, sup = simulate(p, TH0, cmd=cmd, T=1.0, dt=1e-4,
                              lock=(True, True, True))
    z = Y[6:6 + hy.N_Z]
    s = sup[0]
    pt = s.p_tank
    ps = z[hy.Z_PS]
    # hand: pump = relief + leakage of the two open valves (p1 = ps, p2 = pt)
    leak = lambda q: sum(cyl[k].c_leak * 2 * (q - pt) for k in range(2))  # noqa: E731
    ps_hand = steady_supply(cyl, sup, leak)
    # hand value takes p1 = ps, p2 = pt exactly; the open lands' small drops shift it
    assert ps == pytest.approx(ps_hand, rel=1e-4)
    assert s.p_relief <= ps <= s.p_relief + p.supply.dp_override
    for k in range(2):
        c = cyl[k]
        o = hy.Z_CYL * k
        p1, p2 = z[o + hy.Z_P1], z[o + hy.Z_P2]
        F = c.A1 * p1 - c.A2 * p2
        # hand: the open land P->A (B->T) carries the leakage A->T (P->B), so p1 sits
        # below ps (p2 above pt) by the orifice drop that passes it
        q1 = lambda x: hy.orifice_flow(c, 1.0, ps - x) + c.c_leak * (ps - 2 * x + pt)  # noqa: E731
        q2 = lambda x: hy.orifice_flow(c, 1.0, x - pt) - c.c_leak * (ps - 2 * x + pt)  # noqa: E731
        p1_hand = brentq(q1, pt, ps)
        p2_hand = brentq(q2, pt, ps)
        assert p1 == pytest.approx(p1_hand, rel=1e-6)
        assert p2 == pytest.approx(p2_hand, rel=1e-4)
        assert F == pytest.approx(c.A1 * ps - c.A2 * pt, rel=0.02)
        assert F == pytest.approx(c.A1 * s.p_relief - c.A2 * pt, rel=0.03)
        assert F / 1e3 == pytest.approx(25.1, rel=0.03)  # kN at 200 bar


def test_pressure_equilibrium_with_centred_spool():
    """Spool centred, piston locked, leakage only: p1 = p2 = (ps + pt)/2."""
    p = HydraulicSlaveParams()
    cyl, sup = compile_hydraulic_params(p)
    s = sup[0]
    pt = s.p_tank
    # centred: P->A and P->B each pass c_leak (ps - pm) = c_leak (ps - pt)/2
    leak = lambda q: sum(cyl[k].c_leak * (q - pt) for k in range(2))  # noqa: E731
    ps = steady_supply(cyl, sup, leak)
    pm = 0.5 * (ps + pt)
    # the right-hand side vanishes at the hand-computed equilibrium
    z = np.zeros(hy.N_Z)
    z[hy.Z_PS] = ps
    for k in range(2):
        z[hy.Z_CYL * k + hy.Z_P1] = pm
        z[hy.Z_CYL * k + hy.Z_P2] = pm
    dth, dom, dz = np.zeros(3), np.zeros(3), np.zeros(hy.N_Z)
    hy.hydraulic_slave_rhs(cyl, sup, np.array(TH0), np.zeros(3), z, np.zeros(3),
                           np.zeros(3), dth, dom, dz)
    scale = s.p_relief * 1e-9
    np.testing.assert_allclose(dz[[2, 3, 6, 7]], 0.0, atol=scale)
    assert abs(dz[hy.Z_PS]) < 1e2  # Pa/s: brentq's residual over c_supply
    # and it attracts: from the gravity-holding split it returns to pm
    z0 = z.copy()
    z0[2], z0[3], z0[6], z0[7] = 150 * BAR, 40 * BAR, 20 * BAR, 170 * BAR
    Y, _, _, _ = simulate(p, TH0, T=2.0, dt=2e-4, lock=(True, True, True), z0=z0)
    zf = Y[6:6 + hy.N_Z]
    np.testing.assert_allclose(zf[[2, 3, 6, 7]], pm, rtol=1e-4)


def hand_drift_speed(p, name, th, F_c_zero=True):
    """Piston speed with the spool centred (leakage bridge, quasi-static):
    ((A1 - A2)(ps + pt)/2 - F_g) / (B_p + (A1^2 + A2^2)/(2 c_leak))."""
    cyl, sup = compile_hydraulic_params(p)
    k = 0 if name == "link2" else 1
    c = cyl[k]
    pt = sup[0].p_tank
    leak = lambda q: sum(cyl[i].c_leak * (q - pt) for i in range(2))  # noqa: E731
    ps = steady_supply(cyl, sup, leak)
    r = moment_arm(c.a, c.b, c.phi0, th)
    Fg = gravity_torque(c.g_amp, c.g_phase, th) / r
    Bh = c.B_p + (c.A1**2 + c.A2**2) / (2 * c.c_leak)
    return ((c.A1 - c.A2) * 0.5 * (ps + pt) - Fg) / Bh, r


def test_centred_valve_holds_load_apart_from_leakage_drift():
    """A centred valve holds the links against gravity; the only motion is the leakage
    drift, bounded by (and without Coulomb friction equal to) the hand value. The
    differential areas make a centred, symmetric-leakage valve push the rod out."""
    for F_c, rtol in ((0.0, 0.03), (None, None)):
        p = params(cylinder__F_c=F_c) if F_c is not None else HydraulicSlaveParams()
        Y, _, cyl, _ = simulate(p, TH0, T=1.5, dt=5e-4)
        for k, name in ((0, "link2"), (1, "end_effector")):
            th, om = Y[1 + k], Y[4 + k]
            v_hand, r = hand_drift_speed(p, name, th)
            v = r * om
            assert v > 0.0
            assert abs(th - TH0[1 + k]) < math.radians(6.0)  # bounded: < 6 deg in 1.5 s
            if rtol is not None:
                assert v == pytest.approx(v_hand, rel=rtol)
            else:
                assert v <= v_hand * 1.01
    # with no leakage the centred valve locks the joint (only oil compliance moves it)
    p = params(valve__c_leak=0.0)
    Y, _, _, _ = simulate(p, TH0, T=0.5, dt=2e-4)
    assert abs(Y[1] - TH0[1]) < math.radians(0.5) and abs(Y[4]) < 1e-3


# ---------------------------------------------------------------- signs

@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_positive_command_extends_cylinder_and_moves_joint_positively(sign):
    p = HydraulicSlaveParams()
    u = 3.0 * sign
    Y, _, cyl, _ = simulate(p, TH0, cmd=(0.0, u, u), T=0.2, dt=1e-4)
    x0 = piston_positions(cyl, np.array(TH0))
    x1 = piston_positions(cyl, Y[0:3])
    assert np.all(sign * (x1 - x0) > 1e-3)
    assert np.all(sign * (Y[1:3] - np.array(TH0[1:])) > 0.01)
    assert np.all(sign * Y[4:6] > 0.0)
    # spools follow the command: xv = u / 10 V
    z = Y[6:6 + hy.N_Z]
    np.testing.assert_allclose([z[hy.Z_CYL * k + hy.Z_XV] for k in range(2)], u / 10.0,
                               rtol=1e-3)
    assert [hy.valve_volts(cyl[k], u) for k in range(2)] == [u, u]


def test_base_motor_limits_and_sign():
    cyl, sup = compile_hydraulic_params(HydraulicSlaveParams())
    s = sup[0]
    ng, eta = s.n_gear, s.eta_gear
    assert hy.base_motor_torque(s, 5.0, 0.0) == pytest.approx(eta * ng * 5.0)
    assert hy.base_motor_torque(s, 50.0, 0.0) == pytest.approx(eta * ng * s.T_motor_max)
    om_max = s.w_motor_max / ng
    om_knee = s.w_motor_knee / ng
    # flat up to the knee (rated speed), then linear to zero at the maximum speed
    assert hy.base_motor_torque(s, 50.0, 0.9 * om_knee) == pytest.approx(
        eta * ng * s.T_motor_max)
    assert hy.base_motor_torque(s, 50.0, 0.5 * (om_knee + om_max)) == pytest.approx(
        0.5 * eta * ng * s.T_motor_max)
    assert hy.base_motor_torque(s, 50.0, 1.2 * om_max) == 0.0
    # braking against the motion is not speed limited
    assert hy.base_motor_torque(s, -5.0, 0.9 * om_max) == pytest.approx(-eta * ng * 5.0)
    # steady speed under a torque command: eta n T = D om + T_c tanh(om/om_c)
    T = 5.0
    Y, _, _, _ = simulate(HydraulicSlaveParams(), TH0, cmd=(T, 0.0, 0.0), T=1.5,
                          dt=1e-3, lock=(False, True, True))
    D = s.B_out + ng**2 * s.B_motor
    assert Y[3] == pytest.approx((eta * ng * T - s.T_c_out) / D, rel=2e-3)


# ---------------------------------------------------------------- conservation

def test_chamber_mass_balance():
    """Integrated valve (+ make-up) flow = swept volume change + compressed volume."""
    p = HydraulicSlaveParams()
    Y, _, cyl, _ = simulate(p, TH0, cmd=(0.0, 4.0, -6.0), T=0.3, dt=1e-4)
    ex = Y[6 + hy.N_Z:]
    x0 = piston_positions(cyl, np.array(TH0))
    x1 = piston_positions(cyl, Y[0:3])
    for k in range(2):
        c = cyl[k]
        dx = x1[k] - x0[k]
        assert abs(dx) > 5e-3  # the piston really moved
        e = 6 * k
        vol1 = c.A1 * dx + ex[e + 2]
        vol2 = -c.A2 * dx + ex[e + 3]
        assert ex[e + 0] == pytest.approx(vol1, rel=1e-6, abs=1e-12)
        assert ex[e + 1] == pytest.approx(vol2, rel=1e-6, abs=1e-12)
        # and the compressibility term is a small part of it
        assert abs(ex[e + 2]) < 0.1 * abs(c.A1 * dx)


def test_valve_creates_no_energy():
    """Hydraulic power into the valves >= mechanical power of the pistons, per sample
    (orifices and leakage only dissipate) and over a run against a load."""
    p = HydraulicSlaveParams()
    cyl, sup = compile_hydraulic_params(p)
    s = sup[0]
    Y, samples, _, _ = simulate(p, TH0, cmd=(0.0, 6.0, -8.0), tau_e=(0.0, 150.0, -100.0),
                                T=0.4, dt=1e-4, every=10)
    for Ys in samples:
        z = Ys[6:6 + hy.N_Z]
        ps = z[hy.Z_PS]
        for k in range(2):
            o = hy.Z_CYL * k
            p1, p2 = z[o + hy.Z_P1], z[o + hy.Z_P2]
            qa, qb, qs, qt = hy.valve_flows(cyl[k], ps, s.p_tank, p1, p2, z[o])
            assert ps * qs - s.p_tank * qt - (p1 * qa - p2 * qb) >= -1e-9
    ex = Y[6 + hy.N_Z:]
    for k in range(2):
        e_in, e_mech = ex[6 * k + 4], ex[6 * k + 5]
        assert e_mech > 10.0  # J: the piston did work
        assert e_in >= e_mech


# ---------------------------------------------------------------- linkage

def test_moment_arm_is_derivative_of_length():
    g = HydraulicSlaveParams().link2.linkage
    h = 1e-6
    for th in np.linspace(0.0, 0.5 * math.pi, 19):
        dL = (cylinder_length(g.a, g.b, g.phi0, th + h)
              - cylinder_length(g.a, g.b, g.phi0, th - h)) / (2 * h)
        assert moment_arm(g.a, g.b, g.phi0, th) == pytest.approx(dL, rel=1e-7)
        dr = (moment_arm(g.a, g.b, g.phi0, th + h)
              - moment_arm(g.a, g.b, g.phi0, th - h)) / (2 * h)
        assert moment_arm_slope(g.a, g.b, g.phi0, th) == pytest.approx(dr, rel=1e-6,
                                                                       abs=1e-9)
        L = cylinder_length(g.a, g.b, g.phi0, th)
        assert joint_angle_at_length(g.a, g.b, g.phi0, L) == pytest.approx(th, abs=1e-9)


def test_stroke_covers_zero_to_ninety_degrees_with_margin():
    for name in ("link2", "end_effector"):
        jp = getattr(HydraulicSlaveParams(), name)
        g, stroke = jp.linkage, jp.cylinder.stroke
        x = lambda th: cylinder_length(g.a, g.b, g.phi0, th) - g.L0  # noqa: E731
        assert x(0.0) >= 0.010
        assert x(0.5 * math.pi) <= stroke - 0.010
        ths = np.linspace(0, 0.5 * math.pi, 91)
        r = np.array([moment_arm(g.a, g.b, g.phi0, t) for t in ths])
        assert np.all(r > 0.05)  # positive: extension turns the joint positively


def test_gravity_torques_eq_3_4():
    p = HydraulicSlaveParams()
    cyl, _ = compile_hydraulic_params(p)
    l2, ee = p.link2.link, p.end_effector.link
    for th in (0.0, 0.4, 1.2):
        assert gravity_torque(cyl[0].g_amp, cyl[0].g_phase, th) == pytest.approx(
            l2.M * l2.L * 9.81 * math.cos(th))
        assert gravity_torque(cyl[1].g_amp, cyl[1].g_phase, th) == pytest.approx(
            0.5 * ee.M * ee.L * 9.81 * math.sin(th), abs=1e-9)


# ---------------------------------------------------------------- Table 2

@pytest.mark.parametrize("j", range(3))
def test_centred_calibration_linearises_to_table_2(j):
    """The calibration at the centred spool (the defaults calibrate against the
    identification instead: tests/test_identify.py)."""
    J, D = linearised_joint(centred_calibration(), JOINTS[j])
    assert J == pytest.approx(TABLE2_J_S[j], rel=TABLE2_RTOL)
    assert D == pytest.approx(TABLE2_D_S[j], rel=TABLE2_RTOL)


def test_linearised_damping_matches_simulated_velocity_gain():
    """A13's D predicts the simulated force-to-speed ratio with the spool centred:
    an extra joint torque dT changes the steady drift rate by dT / D."""
    p = params(cylinder__F_c=0.0)
    J, D = linearised_joint(p, "end_effector")
    runs = []
    for te in (0.0, -400.0):
        Y, _, _, _ = simulate(p, TH0, tau_e=(0.0, 0.0, te), T=1.5, dt=5e-4)
        runs.append(Y[5])
    assert (runs[1] - runs[0]) == pytest.approx(400.0 / D, rel=0.05)


# ------------------------------------------------- steady bridge (u_s <-> torque)


def _records():
    cyl, sup = compile_hydraulic_params(HydraulicSlaveParams())
    return cyl.view(np.ndarray), sup.view(np.ndarray)


#: The supply and tank pressures the bridge interface assumes [Pa abs].
PS_PT = (rest_supply_pressure(HydraulicSlaveParams()), HydraulicSlaveParams().supply.p_tank)


@pytest.mark.parametrize("k", [0, 1])
def test_steady_bridge_pressures_balance_the_valve_flows(k):
    """At the pressures of ``steady_bridge_force`` the kernel's own valve flows equal the
    piston's swept flows (A7 with p' = 0), to the square-root regularisation (< 0.1 %
    above 20 bar of drop), and the centred, held bridge sits at ``pm`` on both sides."""
    cyl, _ = _records()
    c = cyl[k]
    ps, pt = PS_PT
    for xv in (-0.6, -0.05, -0.004, 0.003, 0.04, 0.5):
        for xd in (-0.01, 0.0, 0.012):
            F, _, p1, p2 = itf.steady_bridge_force(c, xv, xd, ps, pt)
            drops = (ps - p1, p2 - pt) if xv >= 0.0 else (p1 - pt, ps - p2)
            if min(drops) < 20.0 * BAR:
                continue  # a nearly closed land: sqrt_reg is not the square root there
            qa, qb, _, _ = hy.valve_flows(c, ps, pt, p1, p2, xv)
            scale = c["q_rated"] * abs(xv)
            assert abs(qa - c["A1"] * xd) < 2e-3 * scale
            assert abs(qb - c["A2"] * xd) < 2e-3 * scale
            assert F == pytest.approx(c["A1"] * p1 - c["A2"] * p2)
    F0, _, p1, p2 = itf.steady_bridge_force(c, 0.0, 0.0, ps, pt)
    pm = 0.5 * (ps + pt)
    assert p1 == pytest.approx(pm) and p2 == pytest.approx(pm)
    assert F0 == pytest.approx((c["A1"] - c["A2"]) * pm)


@pytest.mark.parametrize("k", [0, 1])
def test_steady_bridge_slope_is_its_derivative(k):
    cyl, _ = _records()
    c = cyl[k]
    ps, pt = PS_PT
    for xv in (-0.3, -0.01, 0.02, 0.4):
        for xd in (-0.01, 0.0, 0.01):
            h = 1e-6
            num = (itf.steady_bridge_force(c, xv + h, xd, ps, pt)[0]
                   - itf.steady_bridge_force(c, xv - h, xd, ps, pt)[0]) / (2 * h)
            assert itf.steady_bridge_force(c, xv, xd, ps, pt)[1] == pytest.approx(num, rel=1e-5)


@pytest.mark.parametrize("k", [0, 1])
def test_spool_for_force_inverts_the_steady_bridge(k):
    cyl, _ = _records()
    c = cyl[k]
    ps, pt = PS_PT
    for xv in (-0.8, -0.1, -0.003, 0.0, 0.002, 0.07, 0.9):
        for xd in (-0.01, 0.0, 0.01):
            F = itf.steady_bridge_force(c, xv, xd, ps, pt)[0]
            assert itf.spool_for_force(c, F, xd, ps, pt) == pytest.approx(xv, abs=1e-9)
            # started from a previous spool (the loop's warm start), near, far, outside
            # the half-travel or at its end: the same root
            for guess in (xv + 1e-3, -xv, 0.5, 1.0, 7.0):
                assert itf.spool_for_force(c, F, xd, ps, pt, guess) == pytest.approx(
                    xv, abs=1e-9), guess
    # out of reach: the end of the travel
    assert itf.spool_for_force(c, 1e6, 0.0, ps, pt) == 1.0
    assert itf.spool_for_force(c, -1e6, 0.0, ps, pt) == -1.0


@pytest.mark.parametrize("k", [0, 1])
def test_bridge_command_gives_the_wanted_steady_torque(k):
    """``bridge_command_volts`` is the inverse of ``steady_joint_torque`` over the joint
    range, moving and held; held at mid-stroke its slope is the linear
    interface's K_u (``valve_torque_gain``) about the centred spool."""
    from smcspo.hydraulic_params import valve_torque_gain

    cyl, _ = _records()
    c = cyl[k]
    ps, pt = PS_PT
    for th_deg in (2.0, 44.3, 80.0):
        th = math.radians(th_deg)
        for om in (-0.2, 0.0, 0.2):
            for T in (-1500.0, -100.0, 0.0, 300.0, 1500.0):
                V = itf.bridge_command_volts(c, T, th, om, ps, pt)
                assert abs(V) < c["u_max"]
                assert itf.steady_joint_torque(c, V / c["u_max"], th, om, ps, pt) == pytest.approx(
                    T, abs=1e-6)
    name = ("link2", "end_effector")[k]
    p = HydraulicSlaveParams()
    th = mid_stroke_angle(getattr(p, name))
    # about the centred spool, where K_u is linearised (it holds the unequal areas' force)
    T0 = moment_arm(c["a"], c["b"], c["phi0"], th) * (c["A1"] - c["A2"]) * 0.5 * (ps + pt)
    assert itf.bridge_command_volts(c, T0, th, 0.0, ps, pt) == pytest.approx(0.0, abs=1e-9)
    dV = (itf.bridge_command_volts(c, T0 + 1.0, th, 0.0, ps, pt)
          - itf.bridge_command_volts(c, T0 - 1.0, th, 0.0, ps, pt)) / 2.0
    assert 1.0 / dV == pytest.approx(valve_torque_gain(p, name), rel=1e-3)


# ------------------------------------------------ overloads (issue 18, part 5)

#: A load pushed against the nearly closed valve [N m] (issue 18: 852-1027 bar without
#: port reliefs).
OVERLOAD_NM = 8000.0


def _overload_pressures(p, tau):
    """Chamber pressures [Pa abs] ``(samples, [p1, p2] link2 + [p1, p2] end effector)``
    under ``tau`` [N m] on each cylinder joint against valves commanded to 0 V (spool at
    null), from rest at mid-stroke, while both pistons stay within their stroke (the
    reliefs let the load move the joint: it reaches the end of the stroke in 0.1 s)."""
    cyl, _ = compile_hydraulic_params(p)
    _, samples, _, _ = simulate(p, TH0, tau_e=(0.0, tau, tau), T=0.3, dt=1e-4, every=1)
    S = np.array(samples)
    x = np.array([piston_positions(cyl, y[0:3]) for y in S])
    inside = np.all((x >= 0.0) & (x <= cyl[0].stroke), axis=1)
    n = len(inside) if inside.all() else int(np.argmin(inside))
    assert n > 500  # 50 ms of overload at least
    Z = S[:n, 6:6 + hy.N_Z]
    return Z[:, [hy.Z_P1, hy.Z_P2, hy.Z_CYL + hy.Z_P1, hy.Z_CYL + hy.Z_P2]]


#: The bound the port reliefs keep under the overload [Pa abs]: cracking (230 bar) plus
#: what the relieved flow of a piston driven at up to 1 m/s adds (about 20 bar).
RELIEVED_MAX = 260.0 * BAR


def test_port_reliefs_bound_the_pressure():
    """8 kN m pushed into a closed valve either way: no chamber above RELIEVED_MAX with
    the default port reliefs to the tank; the negative control without reliefs compresses
    the trapped oil to 850-1090 bar (issue 18: 852-1027)."""
    for tau in (OVERLOAD_NM, -OVERLOAD_NM):
        assert _overload_pressures(HydraulicSlaveParams(), tau).max() <= RELIEVED_MAX, tau
        assert _overload_pressures(params(cylinder__port_relief="none"), tau).max() > 800 * BAR


def test_cross_port_reliefs_bound_a_rod_side_overload_only():
    """Cross-port reliefs pass the relieved oil into the other chamber. Loaded on the rod
    side (the load pulls the piston out) the piston side takes it and more (A1 > A2):
    bounded. Loaded on the piston side the rod side cannot take the A1/A2 more oil the
    piston displaces, and the trapped oil is compressed anyway (documented limitation of
    cross-port reliefs on a differential cylinder)."""
    p = params(cylinder__port_relief="cross")
    assert _overload_pressures(p, -OVERLOAD_NM).max() <= RELIEVED_MAX
    assert _overload_pressures(p, OVERLOAD_NM).max() > 400 * BAR


def test_relief_flows_vanish_below_cracking_and_cross_port_conserves_oil():
    cyl, _ = compile_hydraulic_params(params(cylinder__port_relief="cross"))
    c = cyl[1]
    assert hy.port_relief_flows(c, 150.0 * BAR, 100.0 * BAR) == (0.0, 0.0)
    q1, q2 = hy.port_relief_flows(c, 250.0 * BAR, 100.0 * BAR)
    assert q1 > 0.0 and q1 + q2 == 0.0  # what leaves chamber 1 enters chamber 2
    # above cracking the flow rises by the conductance: rated flow at the override
    q_hi = hy.relief_flow(c.k_port, c.p_port, c.dp_port, c.p_port + 10.0 * BAR)
    assert q_hi == pytest.approx(40.0 * 1e-3 / 60.0, rel=0.01)


def test_no_chamber_pressure_goes_below_zero_absolute():
    """The overloads above let one chamber of each cylinder expand while the valve is
    closed: it falls to the cavitation floor (checked: below p_cav), never below 0 bar
    absolute (issue 18 saw -0.14 bar with the bulk modulus's softening alone), with and
    without port reliefs."""
    p = HydraulicSlaveParams()
    lowest = min(_overload_pressures(q, tau).min() for tau in (OVERLOAD_NM, -OVERLOAD_NM)
                 for q in (p, params(cylinder__port_relief="none")))
    assert lowest < p.end_effector.cylinder.p_cav  # the floor was reached
    assert lowest >= 0.0


# ---------------------------------------------------------------- load-holding valves

#: Drift of a joint held by counterbalance valves after the supply is lost [rad]: the
#: trapped oil's compression as the chambers fall from ~100 bar to the valves'
#: closing (~30 bar) is about 1 mm of rod, under 0.05 deg here.
HELD_DRIFT_MAX = math.radians(0.1)
#: What the same joints sag without them in the same second [rad] (link2, end
#: effector): the valve's leakage drains the loaded chamber to the tank.
SAG_MIN = (math.radians(1.0), math.radians(0.05))


def _supply_lost(load_holding):
    """Both joints from rest at mid-stroke, valves commanded to null (0 V), supply line at
    tank pressure and the pump stopped: ``(final Y, start angles)`` after 1 s."""
    p = params(cylinder__load_holding=load_holding)
    p = dataclasses.replace(p, supply=dataclasses.replace(p.supply, q_pump=1e-12))
    cyl, sup = compile_hydraulic_params(HydraulicSlaveParams())
    z0 = np.zeros(hy.N_Z)
    hy.hydraulic_slave_rest_state(cyl, sup, np.array(TH0), z0)
    z0[hy.Z_PS] = sup[0].p_tank
    Y, _, _, _ = simulate(p, TH0, T=1.0, dt=2e-4, z0=z0)
    return Y


def test_counterbalance_valves_hold_the_load_when_the_supply_is_lost():
    """Issue 18, part 5: with the valve at null and the supply lost, counterbalance
    valves (``load_holding = "counterbalance"``) hold both joints: drift below
    HELD_DRIFT_MAX and the joints at rest; without them (the default) the valve's
    leakage lets the links sag under gravity, still moving at the end."""
    held = _supply_lost("counterbalance")
    sag = _supply_lost("none")
    for k in range(2):
        j = k + 1
        assert abs(held[j] - TH0[j]) < HELD_DRIFT_MAX, j
        assert abs(held[3 + j]) < 1e-4, j
        assert TH0[j] - sag[j] > SAG_MIN[k], j  # sags: gravity lowers the link
        assert sag[3 + j] < -1e-3, j  # and is still going
