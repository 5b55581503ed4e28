"""The world on the identified slave (eq. 39, 48) over one control period.

The control inputs are held over the period (zero-order hold). The master with the
operator's hand takes one exact step (:mod:`smcspo.world.master`); each slave joint
takes one exact step while it is clear of every obstacle (it is then linear), else
``nsub`` classical RK4 substeps (:mod:`smcspo.world.integrators.rk4`), since its contact
spring-damper is unilateral.

An injected torque's start or end within a period (an *edge*,
:func:`smcspo.world.environment.next_breakpoint`) is a jump the exact step's quadratic
input cannot follow, and RK4 stages straddling it would let it act before it happens.
In such a period the exact step takes the jumps out of its samples and adds each one's
exact response from its time on (:func:`exact_step_across_edges`), and RK4 splits the
period at the edges (:func:`integrate_slave_rk4_across_edges`), so that a torque has no
influence before its start. Periods without an edge take the plain steps.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT
from smcspo.world.environment import contact_torque, disturbance_torque, next_breakpoint
from smcspo.world.integrators.exact import exact_step, unit_step_response
from smcspo.world.master import integrate_masters
from smcspo.world.params import N_JOINTS, X_OM_S, X_TH_S
from smcspo.world.plants import identified_slave_accel


@njit(cache=True, inline="always")
def slave_rhs(inv_J_s, B_s, obstacles, j, tau_d, th_s, om_s, u_s):
    """``(th_s', om_s')`` of one identified slave joint (eq. 39) in contact with its
    obstacles and loaded by the injected torque ``tau_d``."""
    tau_e = tau_d + contact_torque(obstacles, j, th_s, om_s)
    return om_s, identified_slave_accel(inv_J_s, B_s, om_s, u_s, tau_e)


@njit(cache=True, **NO_REFCOUNT)
def integrate_slave_rk4(p, obstacles, stage, j, x, us, h, nsub):
    """``nsub`` classical RK4 steps of one identified slave joint, in scalars.

    Strict IEEE arithmetic (no ``fastmath``, as every kernel): the body is compiled once
    on its own and again inside each caller that links it, and a process runs whichever
    copy it loaded first; only without fast-math licences do all copies give the same
    bits (docs/performance.md, "Deterministic logs")."""
    inv_J_s = 1.0 / p.J_s
    B_s = p.B_s
    h2 = 0.5 * h
    h6 = h / 6.0
    c = x[X_TH_S + j]
    d = x[X_OM_S + j]
    for i in range(nsub):
        m = 2 * i
        c1, d1 = slave_rhs(inv_J_s, B_s, obstacles, j, stage[2, j, m], c, d, us)
        td = stage[2, j, m + 1]
        c2, d2 = slave_rhs(inv_J_s, B_s, obstacles, j, td, c + h2 * c1, d + h2 * d1, us)
        c3, d3 = slave_rhs(inv_J_s, B_s, obstacles, j, td, c + h2 * c2, d + h2 * d2, us)
        c4, d4 = slave_rhs(inv_J_s, B_s, obstacles, j, stage[2, j, m + 2],
                           c + h * c3, d + h * d3, us)
        c += h6 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
        d += h6 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
    x[X_TH_S + j] = c
    x[X_OM_S + j] = d


@njit(cache=True, inline="always")
def clear_of_obstacles(obstacles, j, th0, th1, reach):
    """Whether slave joint ``j`` stays out of all its obstacles over a period that goes
    from ``th0`` to ``th1`` [rad], allowing ``reach`` [rad] beyond the chord."""
    for i in range(obstacles.shape[0]):
        if int(obstacles[i, 0]) != j:
            continue
        side = obstacles[i, 2]
        pos = obstacles[i, 1]
        if max(side * (th0 - pos), side * (th1 - pos)) + reach >= 0.0:
            return False
    return True


@njit(cache=True, **NO_REFCOUNT)
def exact_step_across_edges(p, disturbances, j, th0, om0, us, t, dt):
    """One exact period ``[t, t + dt]`` of slave joint ``j`` clear of contact, under the
    injected torque with edges in ``(t, t + dt]``: ``(th, om)`` at ``t + dt``.

    The torque is ``tau_d = c + sum_i d_i 1(s >= t_i)``, the jumps ``d_i`` at the edges
    ``t_i`` and ``c`` without them. By linearity the step is the exact step on the
    samples of ``c`` (:func:`exact_step`) minus ``d_i`` times the unit step response
    over ``t + dt - t_i`` (:func:`unit_step_response`): exact for steps, and for a sine
    the quadratic interpolation of its jump-free part. Nothing of a jump at ``t_i``
    reaches the state at times before ``t_i`` (an edge on ``t + dt`` adds nothing to
    this period)."""
    s1 = t + 0.5 * dt
    s2 = t + dt
    c0 = disturbance_torque(disturbances, j, t)
    c1 = disturbance_torque(disturbances, j, s1)
    c2 = disturbance_torque(disturbances, j, s2)
    dth = 0.0
    dom = 0.0
    te = next_breakpoint(disturbances, j, t, s2)
    while te <= s2:
        jump = (disturbance_torque(disturbances, j, te)
                - disturbance_torque(disturbances, j, np.nextafter(te, -np.inf)))
        if te <= s1:
            c1 -= jump
        c2 -= jump
        a, b = unit_step_response(p.J_s, p.B_s, s2 - te)
        dth -= jump * a  # the torque enters as -tau_e (eq. 39)
        dom -= jump * b
        te = next_breakpoint(disturbances, j, te, s2)
    th1, om1 = exact_step(p.F_s, p.H_s, th0, om0, us - c0, us - c1, us - c2)
    return th1 + dth, om1 + dom


@njit(cache=True, **NO_REFCOUNT)
def integrate_slave_rk4_across_edges(p, obstacles, disturbances, stage, j, x, us, t, dt,
                                     nsub):
    """``nsub`` RK4 steps of slave joint ``j`` on each piece of ``[t, t + dt]`` between
    the injected torque's edges: the torque at each piece's stage times, the last stage
    of a piece seeing it just before the piece's end (before the jump), the next piece's
    first after. Rewrites ``stage[2, j]`` with each piece's torques (nothing reads them
    after the world's step)."""
    n_stage = 2 * nsub + 1
    a = t
    t_end = t + dt
    while a < t_end:
        b = min(next_breakpoint(disturbances, j, a, t_end), t_end)
        h = (b - a) / nsub
        b_left = np.nextafter(b, -np.inf)
        for m in range(n_stage):
            stage[2, j, m] = disturbance_torque(disturbances, j, min(a + 0.5 * h * m, b_left))
        integrate_slave_rk4(p, obstacles, stage, j, x, us, h, nsub)
        a = b


@njit(cache=True, inline="always", **NO_REFCOUNT)
def integrate_world(P, obstacles, disturbances, stage, x, u_m, u_s, t, dt, nsub):
    """Advance ``x`` (in place) over the control period ``[t, t + dt]`` on the identified
    model.

    Masters: exact (:func:`integrate_masters`). Each slave joint: exact while it stays
    clear of its obstacles, else ``nsub`` RK4 substeps from the period's start. The
    exact step is kept when both ends of the period are outside every obstacle by more
    than the period's reach beyond the chord, ``|om(t+dt) - om(t)| dt / 4``: twice the
    chord deviation ``a dt^2 / 8`` of a trajectory of constant acceleration ``a``. A
    joint with an injected torque's edge in ``(t, t + dt]`` takes the same steps across
    the edge (:func:`exact_step_across_edges`, :func:`integrate_slave_rk4_across_edges`);
    the others take the injected torque from ``stage[2]`` (:func:`world_inputs`).
    """
    integrate_masters(P, stage, x, u_m, dt, nsub)
    for j in range(N_JOINTS):
        p = P[j]
        th0 = x[X_TH_S + j]
        om0 = x[X_OM_S + j]
        us = u_s[j]
        edge = (disturbances.shape[0] > 0
                and next_breakpoint(disturbances, j, t, t + dt) <= t + dt)
        if edge:
            th1, om1 = exact_step_across_edges(p, disturbances, j, th0, om0, us, t, dt)
        else:
            th1, om1 = exact_step(p.F_s, p.H_s, th0, om0, us - stage[2, j, 0],
                                  us - stage[2, j, nsub], us - stage[2, j, 2 * nsub])
        if clear_of_obstacles(obstacles, j, th0, th1, abs(om1 - om0) * dt * 0.25):
            x[X_TH_S + j] = th1
            x[X_OM_S + j] = om1
        elif edge:
            integrate_slave_rk4_across_edges(p, obstacles, disturbances, stage, j, x, us, t,
                                             dt, nsub)
        else:
            integrate_slave_rk4(p, obstacles, stage, j, x, us, dt / nsub, nsub)
