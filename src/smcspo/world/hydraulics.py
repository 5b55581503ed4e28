"""Physical model of the hydraulic slave (eq. 2-4, Appendix A) as pure Numba kernels.

Joints ``[base, link2, end_effector]``, all obeying

    J th'' + B th' + tau_g(th) = T - tau_e                        (eq. 2-4)

with ``tau_e`` the external torque (positive opposes positive motion). ``base``: an AC
servo motor through a gear. ``link2`` and ``end_effector``: a servo valve, a
differential cylinder and a triangle linkage (:mod:`smcspo.models.linkage`) each:

    valve command u [V] -> spool xv (2nd order) -> orifice flows (A1-A2)
    -> chamber pressures p1, p2 (A7, per chamber; with a laminar cross-port bypass
       c_bypass (p1 - p2) through the piston) -> force A1 p1 - A2 p2 (A8)
    -> joint torque F r(th).

A shared supply node (pump, relief valve, compliance) feeds both valves; the tank is at
constant pressure. Internal units: m, m^3/s, Pa (absolute), N, N*m, rad, s, V.
Parameters: the record arrays ``cyl`` (``CYL_PARAMS[2]``, ``[link2, end_effector]``)
and ``sup`` (``SUP_PARAMS[1]``) of :mod:`smcspo.hydraulic_params`.

Models never integrate: :func:`hydraulic_slave_rhs` returns derivatives.

State layout of the extra states ``z`` (``N_Z = 9``), cylinder ``k`` at offset
``Z_CYL * k`` (``k = 0`` link2, ``k = 1`` end_effector):

    z[4k + 0]  xv   normalised spool position [-]
    z[4k + 1]  vv   spool velocity [1/s]
    z[4k + 2]  p1   piston-side chamber pressure [Pa abs]
    z[4k + 3]  p2   rod-side chamber pressure [Pa abs]
    z[8]       ps   supply pressure [Pa abs]

The base motor is modelled without states (torque loop taken as instantaneous).

References: paper /work/shared/seed/000_423b61e9652ac007.txt, Appendix A (A1-A15),
Section 2 (eq. 2-4), Table 1; docs/hydraulic-model.md.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT

from smcspo.models.gravity import gravity_torque
from smcspo.models.linkage import moment_arm
from smcspo.models.smooth import smooth_sign

Z_XV, Z_VV, Z_P1, Z_P2 = 0, 1, 2, 3
Z_CYL = 4  # states per cylinder
Z_PS = 8
N_Z = 9

#: Argument beyond which ``exp(-x)`` is below half a unit in the last place of 1
#: (2^-53 = 1.1e-16; e^-40 = 4e-18): the kernels skip that evaluation there, with
#: bit-identical results.
EXP_NEGLIGIBLE = 40.0


@njit(cache=True, inline="always")
def sqrt_reg(dp, dp0):
    """Regularised signed square root ``dp / (dp^2 + dp0^2)^(1/4)`` [Pa^(1/2)].

    Odd and smooth; equals ``sign(dp) sqrt(|dp|) (1 + (dp0/dp)^2)^(-1/4)``, so it tends
    to the orifice law's square root for ``|dp| >> dp0`` and is linear (slope
    ``dp0^(-1/2)``) near zero, which keeps the orifice conductance finite (A1-A2)."""
    return dp / np.sqrt(np.sqrt(dp * dp + dp0 * dp0))


@njit(cache=True, inline="always")
def softplus(x):
    """``log(1 + e^x)``, overflow-free."""
    return max(x, 0.0) + np.log1p(np.exp(-abs(x)))


@njit(cache=True, inline="always")
def valve_volts(cy, u):
    """Command after the valve amplifier's saturation [V]."""
    return min(cy.u_max, max(-cy.u_max, u))


@njit(cache=True, inline="always")
def spool_rhs(cy, u, xv, vv):
    """Spool dynamics ``xv'' = w^2 (xv_ref - xv) - 2 zeta w xv'`` with
    ``xv_ref = sat(u)/u_max + xv_bias`` (the K_sv of Fig. A1, normalised).

    Returns ``(xv', vv')`` [1/s, 1/s^2]."""
    xref = valve_volts(cy, u) / cy.u_max + cy.xv_bias
    w = cy.w_v
    return vv, w * w * (xref - xv) - 2.0 * cy.zeta_v * w * vv


@njit(cache=True, inline="always")
def orifice_flow(cy, xv_abs, dp):
    """Flow through one metering land ``Q = q_rated |xv| sqrt_reg(dp)/sqrt(dp_rated)``
    [m^3/s]; the rated-flow form of A1-A2 (``Cd w sqrt(2/rho) = q_rated /
    sqrt(dp_rated)`` at full opening, precomputed as ``k_orifice``). Negative ``dp``
    gives reverse flow."""
    return cy.k_orifice * xv_abs * sqrt_reg(dp, cy.dp0)


@njit(cache=True, inline="always")
def counterbalance_opening(cy, p_load, p_pilot):
    """Opening [0-1] of a counterbalance valve on a chamber at ``p_load`` piloted by the
    other line at ``p_pilot`` [Pa abs]: the standard counterbalance characteristic, closed
    while ``p_load + psi_cb p_pilot < p_cb`` and fully open ``dp_cb`` above it, a
    smoothstep ``3 s^2 - 2 s^3`` between (the valve's flow area against its opening
    pressure). That is the standard counterbalance characteristic: a pilot-assisted relief
    from the load port to the valve port, the pilot lowering the effective setting by
    the pilot ratio (e.g. Sun Hydraulics' CBEA, 3:1), with a check in parallel for free
    flow into the load (:func:`valve_flows`)."""
    s_ = (p_load + cy.psi_cb * p_pilot - cy.p_cb) / cy.dp_cb
    if s_ <= 0.0:
        return 0.0
    if s_ >= 1.0:
        return 1.0
    return s_ * s_ * (3.0 - 2.0 * s_)


@njit(cache=True, **NO_REFCOUNT)
def valve_flows(cy, ps, pt, p1, p2, xv):
    """Flows of a 4/3 proportional valve, A1-A2 for both spool directions plus
    laminar leakage across each of its four lands.

    ``xv > 0``: P->A, B->T; ``xv < 0``: P->B, A->T (``xv`` clipped to [-1, 1], the
    spool's mechanical travel). Leakage ``c_leak * dp`` on P->A, A->T, P->B, B->T.

    With load-holding valves (``cy.load_holding``), each flow that leaves a chamber is
    times its counterbalance valve's opening (:func:`counterbalance_opening`, piloted
    by the other chamber), a flow into it passes the valve's check freely. The line
    between servo valve and counterbalance valve has no volume of its own and an open
    counterbalance valve no pressure drop: the lands see the chamber pressures.

    Returns ``(qa, qb, qs, qt)`` [m^3/s]: net flow into chamber A, net flow out of
    chamber B, flow drawn from the supply, flow returned to the tank. Identity:
    ``qs - qt = qa - qb``.
    """
    x = min(1.0, max(-1.0, xv))
    cl = cy.c_leak
    lpa = cl * (ps - p1)
    lat = cl * (p1 - pt)
    lpb = cl * (ps - p2)
    lbt = cl * (p2 - pt)
    if x >= 0.0:
        qpa = orifice_flow(cy, x, ps - p1)
        qbt = orifice_flow(cy, x, p2 - pt)
        qpb = 0.0
        qat = 0.0
    else:
        qpa = 0.0
        qbt = 0.0
        qpb = orifice_flow(cy, -x, ps - p2)
        qat = orifice_flow(cy, -x, p1 - pt)
    if cy.load_holding != 0.0:
        oa = counterbalance_opening(cy, p1, p2)
        ob = counterbalance_opening(cy, p2, p1)
        # out of A: A -> T, and P -> A reversed; out of B: B -> T, and P -> B reversed
        qat = qat * oa if qat > 0.0 else qat
        lat = lat * oa if lat > 0.0 else lat
        qpa = qpa * oa if qpa < 0.0 else qpa
        lpa = lpa * oa if lpa < 0.0 else lpa
        qbt = qbt * ob if qbt > 0.0 else qbt
        lbt = lbt * ob if lbt > 0.0 else lbt
        qpb = qpb * ob if qpb < 0.0 else qpb
        lpb = lpb * ob if lpb < 0.0 else lpb
    qa = qpa + lpa - qat - lat
    qb = qbt + lbt - qpb - lpb
    qs = qpa + qpb + lpa + lpb
    qt = qat + qbt + lat + lbt
    return qa, qb, qs, qt


@njit(cache=True, inline="always")
def effective_bulk_modulus(cy, p):
    """Bulk modulus with low-pressure softening [Pa]:
    ``beta_min + (beta - beta_min)(1 - exp(-max(p - p_cav, 0)/p_air))``.

    Released air makes oil soft near the cavitation floor; the factor slows any
    pressure fall there, so ``p`` cannot run far below ``p_cav`` (see
    :func:`cavitation_flow`) without a stiff clamp."""
    dp = max(p - cy.p_cav, 0.0)
    if dp > EXP_NEGLIGIBLE * cy.p_air:
        return cy.beta  # exp(-40) = 4e-18: below the last bit of (1 - exp)
    return cy.beta_min + (cy.beta - cy.beta_min) * (1.0 - np.exp(-dp / cy.p_air))


@njit(cache=True, inline="always")
def cavitation_flow(cy, p):
    """Make-up flow ``k_cav max(p_cav - p, 0)`` into a chamber below the floor
    [m^3/s] (vapour and anti-cavitation refill); counted in the mass balance."""
    return cy.k_cav * max(cy.p_cav - p, 0.0)


@njit(cache=True, inline="always")
def relief_flow(k, p_crack, width, p):
    """Flow of a relief valve ``k width softplus((p - p_crack)/width)`` [m^3/s]: smooth
    opening, linear above cracking (slope ``k``); exactly 0 far below cracking."""
    d = p - p_crack
    if d < -(EXP_NEGLIGIBLE + 1.0) * width:
        return 0.0  # x < -40 for certain, without the division (a chamber far below)
    x = d / width
    if x < -EXP_NEGLIGIBLE:
        return 0.0
    return k * width * softplus(x)


@njit(cache=True, inline="always")
def port_relief_flows(cy, p1, p2):
    """``(q1, q2)`` [m^3/s]: flow out of chamber 1 and out of chamber 2 through the port
    relief valves (``cy.port_relief``: none, to the tank, or cross-port, where what leaves
    one chamber enters the other)."""
    if cy.port_relief == 0.0:
        return 0.0, 0.0
    r1 = relief_flow(cy.k_port, cy.p_port, cy.dp_port, p1)
    r2 = relief_flow(cy.k_port, cy.p_port, cy.dp_port, p2)
    if cy.port_relief == 2.0:
        return r1 - r2, r2 - r1
    return r1, r2


@njit(cache=True, inline="always")
def vapour_factor(cy, p, net):
    """Share of a chamber's net outflow ``net < 0`` [m^3/s] that lowers its pressure:
    1 above the cavitation floor, ``max(p, 0)/p_cav`` below it (vapour and released air
    fill the rest of the volume the oil leaves). The pressure then tends to 0 bar
    absolute without crossing it (issue 18: -0.14 bar was seen with the bulk modulus's
    softening alone)."""
    if net >= 0.0 or p >= cy.p_cav:
        return 1.0
    return max(p, 0.0) / cy.p_cav


@njit(cache=True, inline="always")
def chamber_volumes(cy, x):
    """``(V1, V2)`` [m^3]: dead volumes plus swept volumes, floored at 10 % of the dead
    volume so an end-stop penetration cannot make them vanish."""
    V1 = max(cy.V01 + cy.A1 * x, 0.1 * cy.V01)
    V2 = max(cy.V02 + cy.A2 * (cy.stroke - x), 0.1 * cy.V02)
    return V1, V2


@njit(cache=True, inline="always")
def chamber_rhs(cy, x, xd, p1, p2, qa, qb):
    """Chamber pressure rates, A7 written per chamber [Pa/s]:

        p1' = beta(p1)/V1(x) n1 f(p1, n1),  n1 =  qa + q_cav1 - q_rel1 - A1 x'
        p2' = beta(p2)/V2(x) n2 f(p2, n2),  n2 = -qb + q_cav2 - q_rel2 + A2 x'

    ``q_rel``: the port reliefs (:func:`port_relief_flows`); ``f``: the cavitation
    floor's :func:`vapour_factor`.
    """
    V1, V2 = chamber_volumes(cy, x)
    r1, r2 = port_relief_flows(cy, p1, p2)
    n1 = qa + cavitation_flow(cy, p1) - r1 - cy.A1 * xd
    n2 = -qb + cavitation_flow(cy, p2) - r2 + cy.A2 * xd
    dp1 = effective_bulk_modulus(cy, p1) / V1 * n1 * vapour_factor(cy, p1, n1)
    dp2 = effective_bulk_modulus(cy, p2) / V2 * n2 * vapour_factor(cy, p2, n2)
    return dp1, dp2


@njit(cache=True, inline="always")
def end_stop_force(cy, x, xd):
    """One-sided spring-damper end stops at ``x = 0`` and ``x = stroke`` [N]; never
    pulls (a stop can only push the piston back into the stroke)."""
    f = 0.0
    if x < 0.0:
        f += max(0.0, cy.k_stop * (-x) - cy.c_stop * xd)
    elif x > cy.stroke:
        f -= max(0.0, cy.k_stop * (x - cy.stroke) + cy.c_stop * xd)
    return f


@njit(cache=True, inline="always")
def cylinder_force(cy, x, xd, p1, p2):
    """Net force on the piston rod, extending positive [N] (A8 without ``M_p x''``):
    ``A1 p1 - A2 p2 - B_p x' - F_c tanh(x'/v_c) + F_stop``."""
    return (cy.A1 * p1 - cy.A2 * p2 - cy.B_p * xd - cy.F_c * smooth_sign(xd * cy.inv_v_c)
            + end_stop_force(cy, x, xd))


@njit(cache=True, inline="always")
def supply_flows(s, ps):
    """``(q_pump, q_relief)`` [m^3/s]: pump flow, cut off over ``dp_pump_cut`` above
    ``p_pump_max``; relief flow ``k_relief dp_relief softplus((ps - p_relief)/dp_relief)``
    (smooth opening, linear above cracking)."""
    cut = min(1.0, max(0.0, 1.0 - (ps - s.p_pump_max) * s.inv_dp_pump_cut))
    qr = s.k_relief * s.dp_relief * softplus((ps - s.p_relief) * s.inv_dp_relief)
    return s.q_pump * cut, qr


@njit(cache=True, inline="always")
def base_motor_torque(s, T_cmd, om):
    """Joint torque delivered by the base servo [N m] for a motor torque command
    ``T_cmd`` [N m, motor side] at joint rate ``om`` [rad/s]: saturated at
    ``T_motor_max``; when driving (torque along the motion) the limit is flat up to the
    rated speed ``w_motor_knee`` and falls linearly to 0 at ``w_motor_max`` (the
    drive's voltage limit); braking is not limited. Then times ``eta n``."""
    T = min(s.T_motor_max, max(-s.T_motor_max, T_cmd))
    wm = s.n_gear * om
    if T * wm > 0.0:
        T *= min(1.0, max(0.0, (s.w_motor_max - abs(wm))
                          / (s.w_motor_max - s.w_motor_knee)))
    return s.eta_gear * s.n_gear * T


@njit(cache=True, inline="always")
def base_friction(s, om):
    """Base friction torque, viscous (output + reflected motor) and tanh Coulomb [N m]."""
    B = s.B_out + s.n_gear * s.n_gear * s.B_motor
    return B * om + s.T_c_out * smooth_sign(om * s.inv_om_c)


@njit(cache=True, inline="always")
def piston_kinematics(cy, th, om):
    """``(x, x', r, r', tau_g)``: piston position [m] and speed [m/s], moment arm [m]
    and its slope [m/rad] at joint angle ``th`` [rad] and rate ``om`` [rad/s], and the
    link's gravity torque ``g_amp cos(th + g_phase)`` [N m] (eq. 3-4,
    :func:`smcspo.models.gravity.gravity_torque`) from the same angle's cosine and sine
    by angle addition (``cy.g_cos``, ``cy.g_sin``; equal to round-off)."""
    # one cosine, sine and square root for L, r and r' (smcspo.models.linkage's formulas)
    ab = cy.a * cy.b
    phi = th + cy.phi0
    cs = np.cos(phi)
    sn = np.sin(phi)
    L = np.sqrt(cy.a * cy.a + cy.b * cy.b - 2.0 * ab * cs)
    inv_L = 1.0 / L
    r = ab * sn * inv_L
    rp = (ab * cs - r * r) * inv_L
    return L - cy.L0, r * om, r, rp, cy.g_cos * cs - cy.g_sin * sn


#: How many terms :func:`slave_state_rhs` returns for :func:`slave_input_rhs`.
N_HELD = 5


@njit(cache=True, inline="always", **NO_REFCOUNT)
def hydraulic_slave_rhs(cyl, sup, th, om, z, cmd, tau_e, dth, dom, dz):
    """Derivatives of the physical slave (eq. 2-4, A1-A8), written in place.

    Parameters
    ----------
    cyl : CYL_PARAMS[2]   cylinder joints ``[link2, end_effector]``
    sup : SUP_PARAMS[1]   supply and base drive
    th, om : float64[3]   joint angles [rad], rates [rad/s], ``[base, link2, end_effector]``
    z : float64[N_Z]      extra states (module docstring)
    cmd : float64[3]      base motor torque [N m, motor side]; valve commands [V]
    tau_e : float64[3]    external torques [N m], positive opposing positive motion
    dth, dom, dz          outputs: ``th'``, ``om'`` [rad/s^2], ``z'``

    Joint dynamics: base ``J om' = T_motor - B om - T_c tanh - tau_e``; cylinder joints
    ``(J_link + M_p r^2) om' + M_p r r' om^2 + tau_g(th) = F r - tau_e`` (the piston's
    kinetic energy ``M_p (r om)^2 / 2`` through the Lagrangian).

    In two parts: what the state alone decides (:func:`slave_state_rhs`), then what the
    inputs ``cmd`` and ``tau_e`` act on (:func:`slave_input_rhs`), so that a caller
    holding the first part's terms for a state can take new inputs at that state
    without the rest (:func:`smcspo.world.hydraulic.integrate_hydraulic_world`).
    """
    tf, tq1, J1, tq2, J2 = slave_state_rhs(cyl, sup, th, om, z, dth, dz)
    slave_input_rhs(cyl, sup, om, z, cmd, tau_e, tf, tq1, J1, tq2, J2, dom, dz)


@njit(cache=True, inline="always", **NO_REFCOUNT)
def slave_state_rhs(cyl, sup, th, om, z, dth, dz):
    """The part of :func:`hydraulic_slave_rhs` that depends on the state alone: writes
    ``dth`` and ``dz`` but for the spools' accelerations ``dz[Z_CYL k + Z_VV]``, and
    returns the :data:`N_HELD` terms the inputs then act on: the base's friction torque
    ``B om + T_c tanh`` [N m], and for each cylinder joint (link2, then the end effector)
    its torque before the external one ``F r - M_p r r' om^2 - tau_g`` [N m] and its
    inertia ``J_link + M_p r^2`` [kg m^2]."""
    s = sup[0]
    pt = s.p_tank
    ps = z[Z_PS]
    for j in range(3):
        dth[j] = om[j]
    tf = base_friction(s, om[0])
    q_out = 0.0
    tq1 = J1 = tq2 = J2 = 0.0
    for k in range(2):
        cy = cyl[k]
        j = k + 1
        o = Z_CYL * k
        xv = z[o + Z_XV]
        p1 = z[o + Z_P1]
        p2 = z[o + Z_P2]
        dz[o + Z_XV] = z[o + Z_VV]
        x, xd, r, rp, tau_g = piston_kinematics(cy, th[j], om[j])
        qa, qb, qs, qt = valve_flows(cy, ps, pt, p1, p2, xv)
        q_out += qs
        # cross-port (piston bypass) laminar flow A -> B: damps without drawing supply
        q_ab = cy.c_bypass * (p1 - p2)
        dz[o + Z_P1], dz[o + Z_P2] = chamber_rhs(cy, x, xd, p1, p2, qa - q_ab, qb - q_ab)
        F = cylinder_force(cy, x, xd, p1, p2)
        tq = F * r - cy.M_p * r * rp * om[j] * om[j] - tau_g
        Jj = cy.J_link + cy.M_p * r * r
        if k == 0:
            tq1, J1 = tq, Jj
        else:
            tq2, J2 = tq, Jj
    qp, qr = supply_flows(s, ps)
    dz[Z_PS] = (qp - qr - q_out) * s.inv_c_supply
    return tf, tq1, J1, tq2, J2


@njit(cache=True, inline="always", **NO_REFCOUNT)
def slave_input_rhs(cyl, sup, om, z, cmd, tau_e, tf, tq1, J1, tq2, J2, dom, dz):
    """The part of :func:`hydraulic_slave_rhs` the inputs act on, from the terms
    :func:`slave_state_rhs` returned for the state ``(om, z)``: the joints'
    accelerations ``dom`` (the motor torque ``cmd[0]``, the external torques ``tau_e``)
    and the spools' accelerations (the valve commands ``cmd[1:]``)."""
    s = sup[0]
    dom[0] = (base_motor_torque(s, cmd[0], om[0]) - tf - tau_e[0]) * s.inv_J_base
    for k in range(2):
        o = Z_CYL * k
        dz[o + Z_VV] = spool_rhs(cyl[k], cmd[k + 1], z[o + Z_XV], z[o + Z_VV])[1]
    dom[1] = (tq1 - tau_e[1]) / J1
    dom[2] = (tq2 - tau_e[2]) / J2


@njit(cache=True, **NO_REFCOUNT)
def hydraulic_slave_rest_state(cyl, sup, th, z):
    """Fill ``z`` with a state at rest at angles ``th``: spools centred, supply at the
    relief pressure plus the override that passes the whole pump flow, chamber pressures centred on ``(ps + pt)/2`` and split so that
    ``A1 p1 - A2 p2`` holds the gravity torque (``p1 - pm = -(p2 - pm)``). Not an
    equilibrium: the leakage then moves the pressures (see the tests)."""
    s = sup[0]
    ps = s.p_relief + s.q_pump / s.k_relief
    pm = 0.5 * (ps + s.p_tank)
    for k in range(2):
        cy = cyl[k]
        o = Z_CYL * k
        r = moment_arm(cy.a, cy.b, cy.phi0, th[k + 1])
        Fg = gravity_torque(cy.g_amp, cy.g_phase, th[k + 1]) / r
        d = (Fg - (cy.A1 - cy.A2) * pm) / (cy.A1 + cy.A2)
        z[o + Z_XV] = 0.0
        z[o + Z_VV] = 0.0
        z[o + Z_P1] = pm + d
        z[o + Z_P2] = pm - d
    z[Z_PS] = ps
