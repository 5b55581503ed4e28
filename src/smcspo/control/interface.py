"""The slave station's actuator interface: ``u_s`` (N m of eq. 48) to the actuators'
commands, with the interface's *own* model of the valve, cylinder and linkage.

A real controller does not know the plant; what it believes about the valve (orifice
coefficient, leakage, null, areas, friction, linkage, supply pressure) is a record of its
own, :data:`smcspo.control.params.INTERFACE_PARAMS`. By default a scenario compiles it
from the plant's datasheet keys (``[hydraulic.*]``), with the datasheet's leakage and a
centred null whatever the plant has; ``[hydraulic.interface.model]`` (e.g. the file
``smcspo commission`` writes) makes them differ.

Three kinds (``kind``):

- ``ITF_TORQUE``: the actuator takes ``u_s`` itself (the identified slave, eq. 48);
- ``ITF_LINEAR``: ``cmd_gain u_s (arm_ref / r(y_s)) + cmd_offset`` (the base's motor
  torque ``u_s / (eta n)``; or valve volts ``u_s / K_u + null_V``, the arm factor only
  with ``arm_ref > 0``);
- ``ITF_BRIDGE``: the volts whose steady joint torque at the measured angle and the
  slave SPO's rate is eq. 48's ``u_s - D_s th'`` (:func:`bridge_command_volts`), less
  the valve's null as the interface believes it (``xv_null``, 0 unless commissioned).
- ``ITF_PRESSURE`` (**uses pressure transducers: not sensorless**): the bridge's volts
  as feedforward with an inner load-pressure (force) loop on the measured chamber
  pressures, on the force error ``e = F_ref - (A1 p1 - A2 p2)`` (:func:`load_force_error`,
  ``F_ref`` the piston force the bridge aims at for ``u_s - D_s th'``): an integral
  action through the bridge's inverse, the force target ``F_ref + bias`` with ``bias``
  advanced by ``p_int e`` each period (:func:`pressure_bias_update`), plus an optional
  proportional correction ``p_gain e`` [V]. The force/pressure control of a
  valve-controlled cylinder (Merritt, *Hydraulic Control Systems*, 1967, ch. 9, the
  pressure-control servo; Jelali & Kroll, *Hydraulic Servo-systems*, 2003, ch. 7, force
  control with the load pressure ``p_L = p1 - (A2/A1) p2``): the loop removes what the
  believed valve gets wrong (leakage, null, flow gain) from the delivered force. The
  proportional gain is derived from a pole with the piston held
  (:func:`smcspo.control.compile.pressure_loop_gain`) and is 0 by default: see there.

The pressure-derived joint torque :func:`pressure_joint_torque` is also the reference
estimate of the reaction torque the slave station logs beside the SPO's when a scenario
declares transducers (``tau_e_hat_pressure``; it makes a sensorless estimate moot).

References: paper Appendix A (A1-A2, A7, A8, A12-A13); docs/hydraulic-model.md.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT
from smcspo.control.params import ITF_BRIDGE, ITF_PRESSURE, ITF_TORQUE
from smcspo.models.linkage import moment_arm
from smcspo.models.smooth import smooth_sign


@njit(cache=True, inline="always")
def actuator_command(itf, u_s, y_s, om_s=np.nan, previous=np.nan, p1=np.nan, p2=np.nan,
                     bias=0.0):
    """The actuator command of one joint for ``u_s`` [N m of eq. 48] at the measured
    angle ``y_s`` [rad] and the slave SPO's rate estimate ``om_s`` [rad/s] (module
    docstring). The bridge needs a rate: without one (NaN) it takes the linear map.
    ``previous`` (the last command) starts the bridge inversion's Newton iteration.
    ``p1``, ``p2``: the measured chamber pressures [Pa abs] the pressure kind's loop
    closes on (without them, NaN, it commands the bridge's volts alone); ``bias`` [N]:
    its integral action, the piston force added to the bridge's target
    (:func:`pressure_bias_update`)."""
    if itf.kind == ITF_TORQUE:
        return u_s
    if (itf.kind == ITF_BRIDGE or itf.kind == ITF_PRESSURE) and om_s == om_s:
        # the inversion is in spool; the valve's believed null shifts it to volts
        v0 = itf.u_max * itf.xv_null
        T = u_s - itf.D_s * om_s
        if itf.kind == ITF_BRIDGE:
            return bridge_command_volts(itf, T, y_s, om_s, itf.ps, itf.pt, previous + v0) - v0
        r = moment_arm(itf.a, itf.b, itf.phi0, y_s)
        v = bridge_command_volts(itf, T + r * bias, y_s, om_s, itf.ps, itf.pt,
                                 previous + v0) - v0
        return v + itf.p_gain * load_force_error(itf, T, y_s, om_s, p1, p2)
    g = itf.cmd_gain
    if itf.arm_ref > 0.0:
        g *= itf.arm_ref / moment_arm(itf.a, itf.b, itf.phi0, y_s)
    return g * u_s + itf.cmd_offset


@njit(cache=True, inline="always")
def actuator_range(itf, y_s, om):
    """``(lo, hi)``: the ``u_s`` [N m of eq. 48] the actuator can deliver at the measured
    angle ``y_s`` [rad] while the joint is meant to move at ``om`` [rad/s] (the slave
    station passes its reference rate ``x_d'``), by the interface's own model. For the
    bridge: its steady torque at the spool's full travel either way with the piston held
    (the stall range), plus eq. 48's ``D_s om``, which the bridge leaves to the rate
    (:func:`actuator_command`). Neither the range at the joint's own rate nor a shift by
    the SPO's rate estimate will do: either feeds the slave's motion back into the limit,
    and a slave pressing at its limit then chatters (0.1-0.3 deg on the 2nd link against
    1e5-1e6 N m/rad). For a linear command: the ``u_s`` whose command reaches ``+-u_max`` (the
    valve amplifier's volts, or the base motor's torque limit). Unbounded for the
    identified slave (``ITF_TORQUE``: the station's own ``u_max`` limits it) and where
    ``u_max`` is not set (0).

    The slave station limits ``u_s`` to this range before its SPO sees it, so that the
    perturbation estimate, and with it the reaction torque the operator feels, is built
    on a torque the actuator can deliver: a slave pressing harder than its cylinder or
    motor can push would otherwise report the shortfall as reaction.

    The bridge's stall torques are ``r(y_s)`` times the record's ``F_lo``, ``F_hi``
    (:func:`stall_forces`, compiled once: with the piston held they depend on neither
    the angle nor the rate), the very numbers :func:`steady_joint_torque` gives at zero
    rate, where its friction terms are zero."""
    if itf.kind == ITF_TORQUE or not (itf.u_max > 0.0):
        return -np.inf, np.inf
    if itf.kind == ITF_BRIDGE or itf.kind == ITF_PRESSURE:
        d = itf.D_s * om
        # the piston held: the stall forces (stall_forces), at the angle's moment arm
        r = moment_arm(itf.a, itf.b, itf.phi0, y_s)
        a = r * itf.F_lo + d
        b = r * itf.F_hi + d
    else:
        g = itf.cmd_gain
        if itf.arm_ref > 0.0:
            g *= itf.arm_ref / moment_arm(itf.a, itf.b, itf.phi0, y_s)
        a = (-itf.u_max - itf.cmd_offset) / g
        b = (itf.u_max - itf.cmd_offset) / g
    return min(a, b), max(a, b)


@njit(cache=True, **NO_REFCOUNT)
def stall_forces(itf):
    """``(F_lo, F_hi)``: the steady bridge's piston force [N] with the piston held, the
    command at ``-u_max`` and ``+u_max``, i.e. the spool at ``max(-1, xv_null - 1)`` and
    ``min(1, xv_null + 1)`` (the believed null shifts the travel). Stored in the
    interface record when it is compiled (:data:`smcspo.control.params.INTERFACE_PARAMS`)
    for :func:`actuator_range`."""
    lo = steady_bridge_force(itf, max(-1.0, itf.xv_null - 1.0), 0.0, itf.ps, itf.pt)[0]
    hi = steady_bridge_force(itf, min(1.0, itf.xv_null + 1.0), 0.0, itf.ps, itf.pt)[0]
    return lo, hi


# ------------------------------------------- steady bridge: u_s <-> joint torque
#
# ``cy`` below is a record with the fields of INTERFACE_PARAMS' valve model (the plant's
# CYL_PARAMS has them too, which the tests use to check the map against the plant).
#
# The valve-cylinder bridge with the chamber pressures in steady flow (A7 with p' = 0,
# the assumption of A12-A13) but keeping the orifice law's square root, the leakage of
# all four lands and the moment arm at the actual angle. For xv >= 0 (P->A, B->T), with
# K = q_rated / sqrt(dp_rated), P = ps - pt, d1 = ps - p1 and d2 = p2 - pt (the drops
# across the two metering lands), sigma = sign(d) sqrt|d|:
#
#     qa = K xv sigma1 + c (ps - p1) - c (p1 - pt) = A1 x'  ->  2 c d1 + K xv sigma1 = c P + A1 x'
#     qb = K xv sigma2 + c (p2 - pt) - c (ps - p2) = A2 x'  ->  2 c d2 + K xv sigma2 = c P + A2 x'
#
# mirrored for xv < 0 (d1 = p1 - pt, d2 = ps - p2, x' -> -x'). Each is a quadratic in
# sigma with one root of the sign of its right side, so the steady force
# F = A1 p1 - A2 p2 is explicit in (xv, x'). A negative right side is a load that drives
# the flow backwards through a land (an overrunning load); there the steady map can put a
# chamber below the tank (the real chamber cavitates) and F is no longer monotonic in xv,
# which :func:`spool_for_force` handles. The cross-port bypass (c_bypass, 0 by default)
# is not in this map.


@njit(cache=True, inline="always")
def _land_root(cl, X, Q):
    """Root ``sigma`` of ``2 cl sigma |sigma| + X sigma = Q``, of the sign of ``Q``: the
    signed square root of the drop across a metering land of conductance ``X`` in
    parallel with the bridge leakage, for a demanded net flow ``Q`` [Pa^(1/2)]."""
    m = abs(Q)
    w = 2.0 * m / (X + np.sqrt(X * X + 8.0 * cl * m))
    return w if Q >= 0.0 else -w


@njit(cache=True, inline="always", **NO_REFCOUNT)
def steady_bridge_force(cy, xv, xd, ps, pt):
    """Piston force of the valve-cylinder bridge in steady flow (A1-A2, A7 with
    ``p' = 0``) at normalised spool ``xv`` and piston speed ``xd`` [m/s], supply and
    tank pressures ``ps``, ``pt`` [Pa abs] (module comment above).

    Returns ``(F, dF/dxv, p1, p2)``: ``A1 p1 - A2 p2`` [N], its slope per unit of spool
    [N], the chamber pressures [Pa abs]. Without friction and end stops.
    """
    x = min(1.0, max(-1.0, xv))
    cl = cy.c_leak
    Kf = cy.k_orifice
    X = Kf * abs(x)
    cP = cl * (ps - pt)
    if x >= 0.0:
        s1 = _land_root(cl, X, cP + cy.A1 * xd)
        s2 = _land_root(cl, X, cP + cy.A2 * xd)
        p1 = ps - s1 * abs(s1)
        p2 = pt + s2 * abs(s2)
    else:
        s1 = _land_root(cl, X, cP - cy.A1 * xd)
        s2 = _land_root(cl, X, cP - cy.A2 * xd)
        p1 = pt + s1 * abs(s1)
        p2 = ps - s2 * abs(s2)
    # implicit derivative of each root: (4 cl |sigma| + X) dsigma = -K sigma d|xv|
    dF = 2.0 * Kf * (cy.A1 * s1 * abs(s1) / (4.0 * cl * abs(s1) + X + 1e-300)
                     + cy.A2 * s2 * abs(s2) / (4.0 * cl * abs(s2) + X + 1e-300))
    return cy.A1 * p1 - cy.A2 * p2, dF, p1, p2


@njit(cache=True, **NO_REFCOUNT)
def _spool_in(cy, F, xd, ps, pt, lo, hi, guess):
    """Root of ``steady_bridge_force(xv) = F`` in ``[lo, hi]``, given that the force
    at ``lo`` is below ``F`` and at ``hi`` above it: Newton's method from ``guess`` (the
    bracket's middle when it is outside, or NaN), kept inside the shrinking bracket
    (bisection when a step leaves it)."""
    x = guess if lo < guess < hi else 0.5 * (lo + hi)
    tol = 1e-12 * cy.A1 * ps
    for _ in range(80):
        f, df, _, _ = steady_bridge_force(cy, x, xd, ps, pt)
        f -= F
        if abs(f) <= tol:
            break
        if f > 0.0:
            hi = x
        else:
            lo = x
        xn = x - f / df if df > 0.0 else 0.5 * (lo + hi)
        if not (lo < xn < hi):
            xn = 0.5 * (lo + hi)
        if xn == x:
            break
        x = xn
    return x


@njit(cache=True, **NO_REFCOUNT)
def spool_for_force(cy, F, xd, ps, pt, guess=np.nan):
    """Inverse of :func:`steady_bridge_force`: the normalised spool ``xv`` in [-1, 1]
    whose steady force at piston speed ``xd`` is ``F`` [N]; ``guess`` starts the Newton
    iteration (the previous period's spool, in the loop).

    The half of the travel is chosen by the force at the closed spool, ``F(0)``. Where
    the wanted force is out of reach the spool goes to the end of its travel, or stays
    closed when opening that way would lower the force (an overrunning load, which a
    closed valve brakes hardest)."""
    F0, dF0, _, _ = steady_bridge_force(cy, 0.0, xd, ps, pt)
    if F >= F0:
        if dF0 <= 0.0 and steady_bridge_force(cy, 1e-6, xd, ps, pt)[0] <= F0:
            return 0.0
        F1 = steady_bridge_force(cy, 1.0, xd, ps, pt)[0]
        if F >= F1:
            return 1.0 if F1 > F0 else 0.0
        return _spool_in(cy, F, xd, ps, pt, 0.0, 1.0, guess)
    if steady_bridge_force(cy, -1e-6, xd, ps, pt)[0] >= F0:
        return 0.0
    Fm = steady_bridge_force(cy, -1.0, xd, ps, pt)[0]
    if F <= Fm:
        return -1.0 if Fm < F0 else 0.0
    return _spool_in(cy, F, xd, ps, pt, -1.0, 0.0, guess)


@njit(cache=True, **NO_REFCOUNT)
def steady_joint_torque(cy, xv, th, om, ps, pt):
    """Joint torque [N m] the cylinder joint delivers in steady flow at spool ``xv``,
    angle ``th`` and rate ``om``: ``r (F_bridge - B_p x' - F_c tanh(x'/v_c))`` with
    ``x' = r om`` (:func:`steady_bridge_force`, A8 without the piston's inertia)."""
    r = moment_arm(cy.a, cy.b, cy.phi0, th)
    xd = r * om
    F = steady_bridge_force(cy, xv, xd, ps, pt)[0]
    return r * (F - cy.B_p * xd - cy.F_c * smooth_sign(xd / cy.v_c))


@njit(cache=True, **NO_REFCOUNT)
def bridge_command_volts(cy, T, th, om, ps, pt, guess_volts=np.nan):
    """Valve command [V] whose steady joint torque at angle ``th`` and rate ``om`` is
    ``T`` [N m] (inverse of :func:`steady_joint_torque`; the valve's own null offset
    ``xv_bias`` is taken as unknown, i.e. 0). ``guess_volts``, e.g. the previous
    period's command, starts the inversion's Newton iteration."""
    r = moment_arm(cy.a, cy.b, cy.phi0, th)
    xd = r * om
    F = arm_force_reference(cy, T, r, om)
    return cy.u_max * spool_for_force(cy, F, xd, ps, pt, guess_volts / cy.u_max)


# ------------------------------------------- measured pressures (transducers)


@njit(cache=True, inline="always")
def piston_force_reference(cy, T, th, om):
    """The hydraulic force ``A1 p1 - A2 p2`` [N] whose joint torque at angle ``th`` and
    rate ``om`` is ``T`` [N m] by the interface's model (A8 without the piston's
    inertia): ``T / r + B_p x' + F_c tanh(x'/v_c)`` with ``x' = r om``; the force
    :func:`bridge_command_volts` inverts the bridge for."""
    return arm_force_reference(cy, T, moment_arm(cy.a, cy.b, cy.phi0, th), om)


@njit(cache=True, inline="always")
def arm_force_reference(cy, T, r, om):
    """:func:`piston_force_reference` at the moment arm ``r`` [m] of the joint's angle."""
    xd = r * om
    return T / r + cy.B_p * xd + cy.F_c * smooth_sign(xd / cy.v_c)


@njit(cache=True, inline="always")
def load_force_error(cy, T, th, om, p1, p2):
    """The inner loop's error [N]: the piston force wanted for the joint torque ``T``
    [N m] (:func:`piston_force_reference`) less the measured ``A1 p1 - A2 p2`` (``p1``,
    ``p2`` the filtered readings [Pa abs]); ``A1`` times the load-pressure error
    ``p_L,ref - (p1 - (A2/A1) p2)`` of Jelali & Kroll (2003). 0 when a reading is
    missing (NaN): the bridge's feedforward alone then."""
    e = piston_force_reference(cy, T, th, om) - (cy.A1 * p1 - cy.A2 * p2)
    return e if e == e else 0.0


@njit(cache=True, inline="always")
def pressure_joint_torque(cy, th, om, p1, p2):
    """The joint torque [N m] the measured chamber pressures ``p1``, ``p2`` [Pa abs]
    make at angle ``th`` [rad] and rate ``om`` [rad/s], by the interface's areas, seal
    friction and linkage: ``r (A1 p1 - A2 p2 - B_p x' - F_c tanh(x'/v_c))``, ``x' = r om``
    (A8 without the piston's inertia and the end stops). **Uses pressure transducers:
    not sensorless.**"""
    r = moment_arm(cy.a, cy.b, cy.phi0, th)
    xd = r * om
    return r * (cy.A1 * p1 - cy.A2 * p2 - cy.B_p * xd - cy.F_c * smooth_sign(xd / cy.v_c))


@njit(cache=True, inline="always")
def pressure_bias_update(itf, bias, T, th, om, p1, p2, command):
    """The pressure interface's integral action over one period: ``bias`` [N] plus
    ``p_int`` times the force error for the joint torque ``T`` [N m]
    (:func:`load_force_error`), kept within the believed stall force ``+-A1 ps``, and
    held while the valve ``command`` [V] is at its limit and the error would drive it
    further (conditional integration, the usual anti-windup). It
    acts through the bridge's inverse (the force target), where the steady map is the
    identity: it removes the believed valve's steady error (null, leakage, flow gain)
    without the stiffening of a high proportional gain, which on a valve's pressure gain
    would take the joint's natural damping away."""
    if itf.kind != ITF_PRESSURE:
        return bias
    e = load_force_error(itf, T, th, om, p1, p2)
    if (command >= itf.u_max and e > 0.0) or (command <= -itf.u_max and e < 0.0):
        return bias
    b = bias + itf.p_int * e
    lim = itf.A1 * itf.ps
    return min(lim, max(-lim, b))
