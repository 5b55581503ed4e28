"""The world's integrators, each tested by its order of convergence or exactness: the
exact step of a linear two-state system (:mod:`smcspo.world.integrators.exact`),
classical RK4 (:mod:`.rk4`, as the identified slave takes it in contact) and the
Dormand-Prince 5(4) tableau (:mod:`.dopri5`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcspo
from smcspo.sim.compile import compile_scenario
from smcspo.world.identified import integrate_world
from smcspo.world.inputs import world_inputs
from smcspo.world.integrators.dopri5 import DP5_A, DP5_C, DP5_E
from smcspo.world.integrators.exact import exact_step, exact_step_matrices

from helpers import EE_MOVE
from helpers import damped as _damped
from helpers import hold_still as _hold_still

def test_exact_step_is_fourth_order_for_a_smooth_input():
    """For an input that is not quadratic over a period (a sine), the exact step's error
    is that of the input's quadratic interpolation through ``t, t + dt/2, t + dt``, whose
    leading term integrates to zero over the period (Simpson's rule is exact for cubics):
    global error ``O(dt^4)``."""
    from scipy.integrate import solve_ivp

    J, B, K, w, T = 2.0, 3.0, 40.0, 7.0, 1.0
    v = lambda t: 100.0 * math.sin(w * t)
    ref = solve_ivp(lambda t, x: [x[1], (v(t) - B * x[1] - K * x[0]) / J], (0.0, T),
                    [0.1, 0.0], method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
    errors = []
    for n in (25, 50, 100, 200):
        dt = T / n
        F, H = exact_step_matrices(J, B, K, dt)
        a, b = 0.1, 0.0
        for k in range(n):
            a, b = exact_step(F, H, a, b, v(k * dt), v((k + 0.5) * dt), v((k + 1) * dt))
        errors.append(abs(a - ref[0]))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(3)]
    assert all(3.8 < p < 4.2 for p in orders), (errors, orders)


@pytest.mark.parametrize("K", [0.0, 40.0])
def test_exact_step_is_exact_for_a_quadratic_input(K):
    """``F x0 + H [v(0), v(dt/2), v(dt)]`` against a tight adaptive solve of
    ``J th'' + B th' + K th = v(t)`` with ``v`` quadratic."""
    from scipy.integrate import solve_ivp

    J, B, dt = 2.0, 3.0, 0.05
    x0 = np.array([0.2, -1.5])
    v = lambda t: 4.0 - 30.0 * t + 900.0 * t * t
    F, H = exact_step_matrices(J, B, K, dt)
    got = F @ x0 + H @ np.array([v(0.0), v(dt / 2), v(dt)])
    ref = solve_ivp(lambda t, x: [x[1], (v(t) - B * x[1] - K * x[0]) / J], (0.0, dt), x0,
                    method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
    np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-14)



def _free_step_reference(J: float, B: float, dt: float):
    """The ten entries of :func:`exact_step_matrices` with ``K = 0`` to 120 digits
    (:mod:`decimal`), from the closed forms in :func:`free_step_entries`."""
    import decimal

    D = decimal.Decimal
    with decimal.localcontext(prec=120):  # the closed forms cancel ~z^3 at small z
        J, B, dt = D(J), D(B), D(dt)
        z = -B * dt / J
        if z == 0:
            b, a = [D(1) / 6, D(2) / 3, D(1) / 6], [D(1) / 6, D(1) / 3, D(0)]
            f01 = dt
        else:
            e = z.exp()
            b = [(e * (z * z - 3 * z + 4) - z - 4) / z**3,
                 (e * (4 * z - 8) + 4 * z + 8) / z**3,
                 (e * (4 - z) - z * z - 3 * z - 4) / z**3]
            a = [(bk - b0) / z for bk, b0 in zip(b, (D(1) / 6, D(2) / 3, D(1) / 6))]
            f01 = dt * (e - 1) / z
        entries = [1, f01, 0, z.exp()] + [dt * dt * ak / J for ak in a] + [dt * bk / J for bk in b]
    return np.array([float(v) for v in entries])


def test_free_step_closed_form_is_the_exponential_to_round_off():
    """``K = 0`` (the identified slave, eq. 39, 48): the closed form of the exact step's
    matrices agrees with the exponential computed to 120 digits within a few units of
    round-off (times ``|z|`` above 1), each row relative to its largest entry, over
    ``|z| = B dt / J`` from 0 to 50 (both sides of the series' bound). The augmented
    ``expm`` it replaces for ``K = 0`` is off by up to 7e-10 near ``|z| = 0.01``, where
    the paper's slave joints are."""
    from smcspo.world.integrators.exact import FREE_SERIES_BELOW, _van_loan

    rng = np.random.default_rng(3)
    zs = np.concatenate([[0.0, 1e-12, FREE_SERIES_BELOW * (1 - 1e-9), FREE_SERIES_BELOW],
                         np.logspace(-9, math.log10(50.0), 120)])
    worst = worst_expm = 0.0
    for z in zs:
        J, dt = rng.uniform(1e-2, 400.0), float(rng.choice([1e-3, 5e-4, 2e-3]))
        B = z * J / dt
        F, H = exact_step_matrices(J, B, 0.0, dt)
        ref = _free_step_reference(J, B, dt)
        got = np.concatenate([F.ravel(), H.ravel()])
        rows = [slice(0, 2), slice(2, 4), slice(4, 7), slice(7, 10)]
        # z's own rounding moves e^z by |z| units of round-off, in both forms
        worst = max(worst, max(np.max(np.abs(got[r] - ref[r])) / np.max(np.abs(ref[r]))
                               for r in rows) / max(1.0, z))
        Fe, He = _van_loan(np.array([J]), np.array([B]), np.array([0.0]), dt)
        old = np.concatenate([Fe.ravel(), He.ravel()])
        worst_expm = max(worst_expm, max(np.max(np.abs(old[r] - ref[r]))
                                         / np.max(np.abs(ref[r])) for r in rows))
    assert worst < 1e-15, worst
    assert worst_expm > 1e3 * worst  # the reason for the closed form: the expm's error


def test_free_step_matches_the_general_form_where_both_apply():
    """A stiffness of 1e-300 goes through the augmented exponential; its matrices equal
    the closed form's (``K = 0``) to that exponential's accuracy."""
    for J, B, dt in ((2.0, 3.0, 0.05), (355.91, 2214.0, 1e-3), (1.0, 0.0, 1e-3)):
        F0, H0 = exact_step_matrices(J, B, 0.0, dt)
        F1, H1 = exact_step_matrices(J, B, 1e-300, dt)
        np.testing.assert_allclose(F0, F1, rtol=1e-12, atol=1e-15 * dt)
        np.testing.assert_allclose(H0, H1, rtol=1e-7, atol=1e-12 * np.abs(H0).max())


def test_each_joints_matrices_do_not_depend_on_the_others():
    """:func:`smcspo.world.compile.device_steps` computes and keeps one device's three
    joints at a time; the matrices are those of the six joints computed together (the
    old compile), bit for bit, over random plants and periods, and the kept ones are
    read-only."""
    from smcspo.world.compile import device_steps

    rng = np.random.default_rng(7)
    for _ in range(200):
        J = rng.uniform(1e-3, 60.0, 6)
        B = rng.uniform(0.0, 600.0, 6)
        K = np.concatenate([rng.uniform(0.0, 3000.0, 3), np.zeros(3)])
        dt = float(rng.choice([1e-3, 5e-4, 2e-3]))
        F, H = exact_step_matrices(J, B, K, dt)
        for d in range(2):
            s = slice(3 * d, 3 * d + 3)
            f, h = device_steps(tuple(J[s]), tuple(B[s]), tuple(K[s]), dt)
            assert np.array_equal(f, F[s]) and np.array_equal(h, H[s])
    assert not f.flags.writeable and not h.flags.writeable


def test_rk4_in_contact_is_fourth_order():
    """A slave joint pressed into an object oscillates about its equilibrium inside it,
    ``J th'' + (B + b) th' + k (th - pos) = u``, never leaving: the world takes RK4
    substeps there, and the error falls as ``nsub^-4``."""
    j = 1
    pos, k_obs, b_obs = 0.5, 400.0, 2.0
    J, B, u = 1.0, 0.5, 400.0 * 0.1  # equilibrium 0.1 rad inside the object
    sc = smcspo.loads_scenario(EE_MOVE.format(T=1.0), file="<test>")
    c = compile_scenario(sc)
    P = c.world.P.copy()
    P["J_s"][j], P["B_s"][j] = J, B
    obstacles = np.array([[j, pos, 1.0, k_obs, b_obs]])
    th_eq = pos + u / k_obs
    zeta_w = (B + b_obs) / (2 * J)
    exact = _damped(0.05, zeta_w, math.sqrt(k_obs / J - zeta_w**2))  # starts 0.05 from th_eq
    dt, T = 0.02, 1.0
    errors = []
    for nsub in (1, 2, 4, 8):
        x = np.zeros(12)
        x[6 + j] = th_eq + 0.05
        stage = np.zeros((3, 3, 2 * nsub + 1))
        u_s = np.zeros(3)
        u_s[j] = u
        for k in range(int(round(T / dt))):
            world_inputs(*_hold_still(), c.world.disturbances, k * dt, dt, nsub, stage)
            integrate_world(P, obstacles, c.world.disturbances, stage, x, np.zeros(3), u_s,
                            k * dt, dt, nsub)
        errors.append(abs(x[6 + j] - th_eq - exact(T)))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(3)]
    assert all(3.8 < p < 4.3 for p in orders), orders


def _dp5_fixed_step(f, t, y, h):
    """One Dormand-Prince step of the module's tableau: ``(5th order, embedded 4th)``."""
    k = []
    for st in range(7):
        k.append(f(t + DP5_C[st] * h, y + h * sum(DP5_A[st, r] * k[r] for r in range(st))))
    y5 = y + h * sum(DP5_A[6, r] * k[r] for r in range(6))
    return y5, y5 - h * sum(DP5_E[r] * k[r] for r in range(7))


def test_dormand_prince_tableau_has_orders_five_and_four():
    """The tableau's weights give a 5th-order solution and a 4th-order embedded one
    (typos in a coefficient would drop the order): fixed steps on a nonlinear,
    non-autonomous ODE, global error at t = 1 against DOP853 at rtol 1e-13."""
    from scipy.integrate import solve_ivp

    assert np.allclose(DP5_A.sum(axis=1), DP5_C, rtol=0, atol=1e-15)  # row sums = nodes

    def f(t, y):
        return np.array([y[1], -y[0] - 0.5 * y[1] * (y[0] ** 2 - 1.0) + np.sin(3.0 * t)])

    y0 = np.array([1.0, 0.5])
    exact = solve_ivp(f, (0.0, 1.0), y0, method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    errs = {}
    for n in (8, 16, 32):  # errors 3e-8 .. 1e-11 (5th order), above DOP853's 1e-13
        y5 = y4 = y0
        for i in range(n):
            # each solution on its own trajectory, so that the global order shows
            y5 = _dp5_fixed_step(f, i / n, y5, 1.0 / n)[0]
            y4 = _dp5_fixed_step(f, i / n, y4, 1.0 / n)[1]
        errs[n] = (np.abs(y5 - exact).max(), np.abs(y4 - exact).max())
    for a, b in ((8, 16), (16, 32)):
        p5 = math.log2(errs[a][0] / errs[b][0])
        p4 = math.log2(errs[a][1] / errs[b][1])
        assert 4.6 < p5 < 6.5 and 3.6 < p4 < 4.6, (errs, p5, p4)


# ------------------------------------------------------------ injected torques' edges
#: Agreement of the world's steps with a fine RK4 solution across a step torque,
#: relative to the largest excursion the torque causes.
EDGE_RTOL = 1e-10


def _step_world(P, obstacles, disturbances, x0, u_s, dt, nsub, n):
    """``n`` periods of the identified world, commands held; the slave states at every
    period's end, ``(n + 1, 2, 3)`` (``th_s``, ``om_s``)."""
    x = x0.copy()
    stage = np.zeros((3, 3, 2 * nsub + 1))
    out = [x[6:12].reshape(2, 3).copy()]
    for k in range(n):
        world_inputs(*_hold_still(), disturbances, k * dt, dt, nsub, stage)
        integrate_world(P, obstacles, disturbances, stage, x, np.zeros(3), u_s, k * dt, dt, nsub)
        out.append(x[6:12].reshape(2, 3).copy())
    return np.array(out)


def _fine_rk4(J, B, u, tau_d, edges, obstacle, th0, times):
    """The slave joint ``J th'' + B th' = u - tau_d(t) - contact`` by RK4 steps of at
    most 2 us that end on every edge of ``tau_d`` (the torque of a step's stages is
    taken at the step's midpoint, inside the piece): ``th, om`` at ``times``."""
    from helpers import rk4_step

    pos, k_obs, b_obs = obstacle

    def contact(th, om):
        d = th - pos
        return max(0.0, k_obs * d + b_obs * om) if d > 0.0 else 0.0

    x, t, out = np.array([th0, 0.0]), 0.0, []
    stops = sorted(set(edges) | set(times))
    for stop in stops:
        n = max(1, int(math.ceil((stop - t) / 2e-6)))
        h = (stop - t) / n
        for _ in range(n):
            td = tau_d(t + h / 2)  # constant over a piece between edges
            x = rk4_step(lambda s, z: np.array([z[1], (u - td - contact(z[0], z[1]) - B * z[1]) / J]),
                         t, x, h)
            t += h
        if stop in times:
            out.append(x.copy())
    return np.array(out)


@pytest.mark.parametrize("t_on", [0.0234567, 0.025], ids=["inside-a-period", "on-a-boundary"])
@pytest.mark.parametrize("contact", [False, True], ids=["exact-step", "rk4-in-contact"])
def test_a_step_torque_has_no_influence_before_its_start(t_on, contact):
    """A step torque on the end effector from ``t_on`` to 41.2345 ms: every slave state
    at a period's end up to ``t_on`` is bit for bit that of the run without it, and
    after it the states match a fine RK4 solution whose steps end on the edges; both
    for the exact step (clear of objects) and for RK4 substeps (pressed into one)."""
    sc = smcspo.loads_scenario(EE_MOVE.format(T=1.0), file="<test>")
    c = compile_scenario(sc)
    P, j, dt, nsub, n = c.world.P, 2, 1e-3, 10, 60
    J, B = P["J_s"][j], P["B_s"][j]
    t_off, amp = 0.0412345, 4000.0
    dist = np.array([[j, 0.0, amp, 0.0, t_on, t_off, 0.0]])  # STEP
    x0 = np.zeros(12)
    u_s = np.zeros(3)
    if contact:  # held 0.1 rad deep in a 2e5 N m/rad object at 0.5 rad
        obstacle = (0.5, 2e5, 500.0)
        obstacles = np.array([[j, obstacle[0], 1.0, obstacle[1], obstacle[2]]])
        u_s[j] = obstacle[1] * 0.1
        x0[6 + j] = 0.6
    else:
        obstacle = (np.inf, 0.0, 0.0)
        obstacles = np.zeros((0, 5))
        u_s[j] = 1000.0
    with_step = _step_world(P, obstacles, dist, x0, u_s, dt, nsub, n)
    without = _step_world(P, obstacles, np.zeros((0, 7)), x0, u_s, dt, nsub, n)
    t = np.arange(n + 1) * dt
    before = t <= t_on
    np.testing.assert_array_equal(with_step[before], without[before])
    assert np.all(with_step[~before, 0, j] != without[~before, 0, j])
    after = t[~before]
    ref = _fine_rk4(J, B, u_s[j], lambda s: amp if t_on <= s < t_off else 0.0, (t_on, t_off),
                    obstacle, x0[6 + j], list(after))
    ref_free = _fine_rk4(J, B, u_s[j], lambda s: 0.0, (), obstacle, x0[6 + j], list(after))
    effect = np.abs(ref - ref_free).max(axis=0)  # the step's largest effect on th, om
    err = np.abs(with_step[~before][:, :, j] - ref).max(axis=0)
    assert np.all(err <= EDGE_RTOL * effect), (err, effect)
