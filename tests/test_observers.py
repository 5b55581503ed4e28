"""The alternative torque estimators against their linear transfer functions: the
extended state observer (:mod:`smcspo.control.eso`, also against pyadrc's published
implementation) and the torque sensor's filter (:mod:`smcspo.control.torque_sensor`);
the position-position architecture."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

import smcspo
from smcspo.control.eso import eso_estimate, eso_matrices, eso_transfer, eso_update
from smcspo.control.params import (
    ARCH_POSITION_FORCE, ARCH_POSITION_POSITION, ESO_PARAMS, EST_ESO, EST_SENSOR,
    SENSOR_PARAMS,
)
from smcspo.control.torque_sensor import sensor_update
from smcspo.errors import ScenarioError

from helpers import CONTACT as HELD_CONTACT
from helpers import rk4_step

#: The ESO agrees with pyadrc's (``pyadrc.StateSpace``, order 2) on the same samples to
#: this fraction of the disturbance step, over the whole run: the two differ only in
#: their discrete form (pyadrc's "current" observer takes ``y[k+1]`` into the estimate
#: of ``t_{k+1}``, this one predicts it from ``y[k]``; both place the discrete poles at
#: ``exp(-w_o dt)``).
ESO_AGREEMENT_TOL = 0.01


def eso_record(w, J, B, dt):
    ep = np.zeros(1, ESO_PARAMS)[0]
    ep["w"], ep["J"] = w, J
    ep["phi"], ep["gam"] = eso_matrices(w, J, B, dt)
    return ep


def on_a_plant(d_fn, estimator, J=2.0, B=3.0, dt=1e-3, T=3.0, sub=20):
    """A plant ``J th'' + B th' = u + d(t)`` with ``u = -10 th'`` (held per period),
    integrated finely; ``estimator(y, om, u, d) -> d_hat`` called once a period with
    the period's samples (it advances itself). Returns ``(t, d, d_hat)`` per period."""
    n = int(round(T / dt))
    x = np.zeros(2)
    out = np.empty((3, n))
    h = dt / sub
    for k in range(n):
        t = k * dt
        u = -10.0 * x[1]
        out[:, k] = t, d_fn(t), estimator(x[0], x[1], u, d_fn(t))

        def f(tt, s, u=u):
            return np.array([s[1], (u + d_fn(tt) - B * s[1]) / J])

        for i in range(sub):
            x = rk4_step(f, t + i * h, x, h)
    return out


def eso_on_a_plant(d_fn, w=15.0, J=2.0, B=3.0, dt=1e-3, **kw):
    ep = eso_record(w, J, B, dt)
    z = np.zeros(3)

    def est(y, om, u, d):
        d_hat = eso_estimate(ep, z)
        eso_update(ep, z, y, u)
        return d_hat

    return on_a_plant(d_fn, est, J=J, B=B, dt=dt, **kw)


def sensor_on_a_plant(d_fn, g=15.0, dt=1e-3, **kw):
    sp = np.zeros(1, SENSOR_PARAMS)[0]
    sp["g"], sp["decay"] = g, math.exp(-g * dt)
    z = np.zeros(1)

    def est(y, om, u, d):
        d_hat = z[0]
        sensor_update(sp, z, 0, d)
        return d_hat

    return on_a_plant(d_fn, est, dt=dt, **kw)


def sine_fit(t, y, w):
    """Least-squares amplitude and phase [rad] of ``y`` at ``w``."""
    A = np.column_stack([np.sin(w * t), np.cos(w * t)])
    a, b = np.linalg.lstsq(A, y, rcond=None)[0]
    return math.hypot(a, b), math.atan2(b, a)


def eso_tf(w, J, B):
    beta = B / J
    return signal.lti([w ** 3], [1.0, 3 * w + beta, 3 * w ** 2 + 3 * w * beta, w ** 3])


def test_eso_recovers_a_step_as_its_transfer_function_predicts():
    w, J, B = 15.0, 2.0, 3.0
    t, d, d_hat = eso_on_a_plant(lambda t: 50.0 if t >= 0.5 else 0.0, w=w, J=J, B=B)
    on = t > 0.5
    _, expected = signal.step(eso_tf(w, J, B), T=t[on] - 0.5)
    # the estimate reported at t_k was made from the samples of t_{k-1}: a period late
    assert np.max(np.abs(d_hat[on] - 50.0 * expected)) < 0.02 * 50.0
    assert d_hat[-1] == pytest.approx(50.0, rel=1e-4)
    # the third-order low pass does not overshoot beyond its own prediction's
    assert d_hat.max() < 50.0 * max(expected.max(), 1.0) + 0.02 * 50.0


@pytest.mark.parametrize("B", [0.0, 3.0])
def test_eso_recovers_a_sine_with_the_predicted_amplitude_and_phase(B):
    w_o, J, w = 15.0, 2.0, 2.0 * math.pi * 2.0
    t, d, d_hat = eso_on_a_plant(lambda t: 40.0 * math.sin(w * t), w=w_o, J=J, B=B, T=4.0)
    late = t > 2.0
    amp, ph = sine_fit(t[late], d_hat[late], w)
    H = eso_transfer(w_o, B / J, 1j * w)
    assert amp / 40.0 == pytest.approx(abs(H), rel=0.01)
    # less one period for the sample the estimate is a period behind
    assert ph == pytest.approx(np.angle(H) - w * 1e-3, abs=0.01)


def test_eso_places_its_discrete_poles_at_the_continuous_ones():
    w, J, B, dt = 13.0, 1.5, 9.0, 1e-3
    phi, _ = eso_matrices(w, J, B, dt)
    beta = B / J
    cont = np.roots([1.0, 3 * w + beta, 3 * w ** 2 + 3 * w * beta, w ** 3])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(phi)),
                               np.sort_complex(np.exp(cont * dt)), atol=1e-9)
    # with B = 0, Gao's triple pole at -w_o
    phi0, _ = eso_matrices(w, J, 0.0, dt)
    np.testing.assert_allclose(np.linalg.eigvals(phi0).real, math.exp(-w * dt), atol=2e-5)




def eso_against_pyadrc(w_mine, w_ref, J=2.0, dt=1e-3, T=2.0, sub=20):
    """Both ESOs on the same samples of a plant ``J th'' = u + d`` (``B = 0``, Gao's
    form) under a torque step: the largest difference of ``d_hat`` at the same instants,
    over the step."""
    pyadrc = pytest.importorskip("pyadrc")
    k_eso = 10.0
    ref = pyadrc.StateSpace(order=2, delta=dt, b0=1.0 / J, w_cl=w_ref / k_eso, k_eso=k_eso)
    ep = eso_record(w_mine, J, 0.0, dt)
    z = np.zeros(3)
    step = 50.0
    d_fn = lambda t: step if t >= 0.2 else 0.0  # noqa: E731
    n = int(round(T / dt))
    x = np.zeros(2)
    h = dt / sub
    u_prev = 0.0
    mine, theirs = [], []
    for k in range(n):
        t = k * dt
        # pyadrc's estimate of t_k, from y[k] and u[k-1]
        ref(x[0], u_prev, 0.0)
        theirs.append(J * float(ref.eso_states[2, 0]))
        mine.append(eso_estimate(ep, z))  # this ESO's of t_k, from y[k-1] and u[k-1]
        u = -40.0 * x[1] - 200.0 * x[0]
        eso_update(ep, z, x[0], u)

        def f(tt, s, u=u):
            return np.array([s[1], (u + d_fn(tt)) / J])

        for i in range(sub):
            x = rk4_step(f, t + i * h, x, h)
        u_prev = u
    return np.max(np.abs(np.array(mine) - np.array(theirs))) / step


def test_eso_agrees_with_pyadrc():
    assert eso_against_pyadrc(15.0, 15.0) < ESO_AGREEMENT_TOL
    assert eso_against_pyadrc(40.0, 40.0) < ESO_AGREEMENT_TOL


def test_eso_agreement_check_catches_a_wrong_bandwidth():
    """Negative control: an ESO at 1.3 times pyadrc's bandwidth fails the tolerance."""
    assert eso_against_pyadrc(15.0 * 1.3, 15.0) > ESO_AGREEMENT_TOL


def test_sensor_filter_recovers_a_step_and_a_sine_as_a_first_order_lag():
    g = 15.0
    t, d, d_hat = sensor_on_a_plant(lambda t: 50.0 if t >= 0.5 else 0.0, g=g)
    on = t > 0.5
    # the filter's exact step on the held sample: exactly 1 - exp(-g (t - t0)), a
    # period late
    k = np.round((t[on] - 0.5) / 1e-3)
    np.testing.assert_allclose(d_hat[on], 50.0 * (1.0 - np.exp(-g * k * 1e-3)), atol=1e-9)
    w = 2.0 * math.pi * 2.0
    t, d, d_hat = sensor_on_a_plant(lambda t: 40.0 * math.sin(w * t), g=g, T=4.0)
    late = t > 2.0
    amp, ph = sine_fit(t[late], d_hat[late], w)
    assert amp / 40.0 == pytest.approx(g / math.hypot(g, w), rel=0.01)
    assert ph == pytest.approx(-math.atan2(w, g) - w * 1e-3, abs=0.01)


#: A held contact (:data:`helpers.CONTACT`) with both stations' estimators ``{kind}``.
def contact(kind, bw=20.0, extra=""):
    return HELD_CONTACT.format(kf=0.1) + f"""
[estimator.slave]
kind = "{kind}"
bandwidth = {bw}
[estimator.master]
kind = "{kind}"
bandwidth = {bw}
""" + extra


@pytest.mark.parametrize("kind", ["eso", "sensor"])
def test_stations_hold_a_steady_contact(scenario_text, kind):
    """Pressed and held against the object, the reaction estimate (on the slave
    station) and the operator estimate (on the master's) settle on the true torques.

    The slave ESO's error polynomial has the SPO's slow pole where ``beta = B_s/J_s``
    exceeds ``w_o`` (2nd link, ``w_o = 20``: -1.27 1/s; :mod:`smcspo.control.eso`), so
    the contact settles later than with the DOB: the last 1.5 s are judged."""
    r = smcspo.simulate(scenario_text(contact(kind)))
    assert r.divergence is None
    late = r.time > 10.5
    tau_e = r.signal("tau_e", "link2")[late]
    assert tau_e.min() > 50.0
    np.testing.assert_allclose(r.signal("tau_e_hat", "link2")[late], tau_e, rtol=0.01)
    np.testing.assert_allclose(r.signal("tau_h_hat", "link2")[late],
                               r.signal("tau_h", "link2")[late], rtol=0.01)


def test_sensor_noise_passes_the_filter_with_the_predicted_variance(scenario_text):
    """White noise ``sigma`` through the filter's step ``z <- d + a (z - d)`` leaves
    ``sigma^2 (1 - a)/(1 + a)`` of variance on the held contact's estimate."""
    sigma, g, dt = 5.0, 20.0, 1e-3
    sc = scenario_text(contact("sensor", g, f"[sensors]\ntorque_noise_std_Nm = {sigma}\n"))
    r = smcspo.simulate(sc)
    late = r.time > 9.0
    err = r.signal("tau_e_hat", "link2")[late] - r.signal("tau_e", "link2")[late]
    a = math.exp(-g * dt)
    assert np.std(err) == pytest.approx(sigma * math.sqrt((1 - a) / (1 + a)), rel=0.1)
    assert abs(np.mean(err)) < 0.1 * sigma


def test_estimator_kinds_compile(scenario_text):
    from smcspo.sim.compile import compile_scenario

    c = compile_scenario(scenario_text(contact("eso", 13.0)))
    assert set(c.slave["estimator"]) == set(c.master["estimator"]) == {EST_ESO}
    assert c.slave["eso"]["w"][1] == 13.0
    c = compile_scenario(scenario_text(contact("sensor")))
    assert set(c.slave["estimator"]) == {EST_SENSOR}
    assert set(c.master["architecture"]) == {ARCH_POSITION_FORCE}


PP = """
[impedance]
architecture = "position-position"
coupling_bandwidth = 10.0
"""


def test_position_position_reflects_the_coupling_not_the_reaction(scenario_text):
    """The master's law (:func:`smcspo.control.impedance.reflected_torque`): at rest
    (no operator torque estimated, ``K_d = 0``), eq. 41 commands ``u_m = -(J_m/J_d)
    tau_r``; position-position's ``tau_r = K_c (xhat1_m - xhat1_s) + B_c (xhat2_m -
    xhat2_s)`` whatever ``tau_e_hat`` the slave sends, position-force's ``k_f
    tau_e_hat``."""
    from smcspo.control.master import MasterStation
    from smcspo.control.params import SLAVE_MESSAGE

    pf = scenario_text(HELD_CONTACT.format(kf=0.1))
    pp = scenario_text(HELD_CONTACT.format(kf=0.1).replace("[impedance]\n", PP))
    q = np.radians([0.0, 20.0, 0.0])
    msg = np.zeros(1, SLAVE_MESSAGE)
    msg["xhat1_s"][0] = q - np.radians([0.0, 2.0, 0.0])
    msg["xhat2_s"][0] = [0.0, -0.1, 0.0]
    msg["tau_e_hat"][0] = [0.0, 300.0, 0.0]
    for sc, arch in ((pp, ARCH_POSITION_POSITION), (pf, ARCH_POSITION_FORCE)):
        st = MasterStation(sc)
        st.reset(q)
        P = st.params[1]
        assert P["architecture"] == arch
        u_m, _ = st.step(q, msg, 0.0)
        J_m, J_d = P["spo"]["J"], P["impedance"]["J_d"]
        if arch == ARCH_POSITION_POSITION:
            lam = 10.0
            assert P["coupling"]["K_c"] == pytest.approx(J_d * lam ** 2)
            assert P["coupling"]["B_c"] == pytest.approx(2.0 * J_d * lam)
            tau_r = J_d * lam ** 2 * math.radians(2.0) + 2.0 * J_d * lam * 0.1
        else:
            tau_r = 0.1 * 300.0
        assert u_m[1] == pytest.approx(-J_m / J_d * tau_r, rel=1e-12)


def test_position_position_slave_follows_the_master_in_free_motion(scenario_text):
    """Position-position in free motion: the slave still follows the master (the same
    slave station), and the master, pulled toward it, stays within a degree of it."""
    text = HELD_CONTACT.format(kf=0.1).replace("[impedance]\n", PP)
    text = text[:text.index("[[environment.obstacles]]")]
    r = smcspo.simulate(scenario_text(text))
    assert r.divergence is None
    err = np.degrees(r.signal("theta_m", "link2") - r.signal("theta_s", "link2"))
    assert np.max(np.abs(err)) < 1.0
    assert math.degrees(r.signal("theta_s", "link2")[-1]) == pytest.approx(35.0, abs=1.0)


@pytest.mark.parametrize("section, message", [
    ('[estimator.slave]\nkind = "eso"\n', 'kind = "eso" needs a bandwidth'),
    ('[estimator.master]\nkind = "sensor"\n', 'kind = "sensor" needs a bandwidth'),
    ('[estimator.master]\nkind = "kalman"\n', "allowed: 'spo', 'dob', 'eso', 'sensor'"),
    ('[estimator.slave]\nkind = "eso"\nbandwidth = -3.0\n', "bandwidth"),
    ('[sensors]\ntorque_noise_std_Nm = -1.0\n', "torque_noise_std_Nm"),
    ('[impedance]\ninertia = 2.0\ndamping = 1.0\nstiffness = 0.0\nforce_scale = 0.1\n'
     'architecture = "position-position"\n', "needs coupling_bandwidth"),
    ('[impedance]\ninertia = 2.0\ndamping = 1.0\nstiffness = 0.0\nforce_scale = 0.1\n'
     'coupling_bandwidth = 5.0\n', 'belongs to architecture = "position-position"'),
    ('[impedance]\ninertia = 2.0\ndamping = 1.0\nstiffness = 0.0\nforce_scale = 0.1\n'
     'architecture = "position"\n',
     "allowed: 'position-force', 'position-position', '4-channel'"),
])
def test_alternative_fields_are_validated(scenario_text, section, message):
    with pytest.raises(ScenarioError, match=message):
        scenario_text('name = "x"\nduration_s = 1\n' + section)


def spo_on_a_plant(d_fn, lam=15.0, J=2.0, B=3.0, dt=1e-3, **kw):
    """The SPO (eq. 9-12) designed at ``lambda_d`` (eq. 31-32) on the plant's model,
    reporting ``J psihat``."""
    from smcspo.control.params import SPO_PARAMS
    from smcspo.control.spo import psi_hat, spo_update

    eps0 = math.radians(1.0)
    sp = np.zeros(1, SPO_PARAMS)[0]
    sp["k1"], sp["k2"] = 3 * lam * eps0, 3 * lam ** 2 * eps0
    sp["alpha3"], sp["eps0"], sp["J"], sp["B"] = math.sqrt(lam / 3), eps0, J, B
    xh = np.zeros(3)

    def est(y, om, u, d):
        d_hat = J * psi_hat(sp["alpha3"], xh[1], xh[2])
        spo_update(sp, xh, y, u, dt)
        return d_hat

    return on_a_plant(d_fn, est, J=J, B=B, dt=dt, **kw)


def spo_tf(lam, beta, s):
    """The SPO's ``psihat/psi`` inside its boundary layer (:mod:`smcspo.control.spo`)."""
    a, b, a3sq = 3 * lam, 3 * lam ** 2, lam / 3
    return a3sq * b / (s * (s + beta) * (s + a) + b * s + a3sq * b)


def test_spo_recovers_a_step_and_a_sine_as_its_linear_part_predicts():
    """Small torques keep the SPO inside its boundary layer, where it is linear (eq.
    18 with the model's damping): the same checks as the alternatives'."""
    lam, J, B = 15.0, 2.0, 3.0
    t, d, d_hat = spo_on_a_plant(lambda t: 5.0 if t >= 0.5 else 0.0, lam=lam, J=J, B=B)
    on = t > 0.5
    tf = signal.lti([lam ** 3], np.polymul([1.0, 0.0], np.polymul([1.0, B / J], [1.0, 3 * lam]))
                    + np.array([0, 0, 3 * lam ** 2, lam ** 3]))
    _, expected = signal.step(tf, T=t[on] - 0.5)
    assert np.max(np.abs(d_hat[on] - 5.0 * expected)) < 0.02 * 5.0
    w = 2.0 * math.pi * 2.0
    t, d, d_hat = spo_on_a_plant(lambda t: 4.0 * math.sin(w * t), lam=lam, J=J, B=B, T=4.0)
    late = t > 2.0
    amp, ph = sine_fit(t[late], d_hat[late], w)
    H = spo_tf(lam, B / J, 1j * w)
    assert amp / 4.0 == pytest.approx(abs(H), rel=0.01)
    assert ph == pytest.approx(np.angle(H) - w * 1e-3, abs=0.02)
