"""The stations' torque estimators: the plug-in point beside the SPO, and the disturbance
observer (:mod:`smcspo.control.dob`) against its transfer function ``g/(s + g)``."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcspo
from smcspo.control.dob import dob_estimate, dob_update
from smcspo.control.params import DOB_PARAMS, EST_DOB, EST_SPO
from smcspo.errors import ScenarioError

from helpers import CONTACT as HELD_CONTACT
from helpers import rk4_step

#: A held contact (:data:`helpers.CONTACT`) with both stations' estimators the DOB.
CONTACT = HELD_CONTACT.format(kf=0.1) + """
[estimator.slave]
kind = "dob"
bandwidth = 20.0
[estimator.master]
kind = "dob"
bandwidth = 20.0
"""


def dob_on_a_plant(d_fn, J=2.0, B=3.0, g=15.0, dt=1e-3, T=3.0, sub=20):
    """A plant ``J th'' + B th' = u + d(t)`` with ``u = -10 th'`` (held per period),
    integrated finely; the DOB sampled at ``dt`` on the true rate. Returns ``(t, d,
    d_hat)`` per period."""
    dp = np.zeros(1, DOB_PARAMS)[0]
    dp["g"], dp["J"], dp["B"], dp["decay"] = g, J, B, math.exp(-g * dt)
    z = np.zeros(1)
    n = int(round(T / dt))
    x = np.zeros(2)
    out = np.empty((3, n))
    h = dt / sub
    for k in range(n):
        t = k * dt
        u = -10.0 * x[1]
        out[:, k] = t, d_fn(t), dob_estimate(dp, z[0], x[1])
        dob_update(dp, z, 0, x[1], u)
        def f(tt, s, u=u):
            return np.array([s[1], (u + d_fn(tt) - B * s[1]) / J])

        for i in range(sub):  # the plant, u held
            x = rk4_step(f, t + i * h, x, h)
    return out


def test_dob_recovers_a_step_as_a_first_order_lag():
    g = 15.0
    t, d, d_hat = dob_on_a_plant(lambda t: 50.0 if t >= 0.5 else 0.0, g=g)
    on = t > 0.5
    expected = 50.0 * (1.0 - np.exp(-g * (t[on] - 0.5)))
    # the first period after the step sees the rate it caused one period late
    assert np.max(np.abs(d_hat[on] - expected)) < 0.05 * 50.0
    assert d_hat[-1] == pytest.approx(50.0, rel=1e-3)


def test_dob_recovers_a_sine_with_the_predicted_amplitude_and_phase():
    g, w = 15.0, 2.0 * math.pi * 2.0
    t, d, d_hat = dob_on_a_plant(lambda t: 40.0 * math.sin(w * t), g=g, T=4.0)
    late = t > 2.0
    # least-squares amplitude and phase of the estimate at w
    A = np.column_stack([np.sin(w * t[late]), np.cos(w * t[late])])
    a, b = np.linalg.lstsq(A, d_hat[late], rcond=None)[0]
    assert math.hypot(a, b) / 40.0 == pytest.approx(g / math.hypot(g, w), rel=0.01)
    assert math.atan2(b, a) == pytest.approx(-math.atan2(w, g), abs=0.02)


def test_estimator_is_the_spo_by_default_and_a_dob_on_request(scenario_text):
    from smcspo.sim.compile import compile_scenario

    sc = smcspo.load_scenario("paper/link2-contact")
    c = compile_scenario(sc)
    assert set(c.master["estimator"]) == set(c.slave["estimator"]) == {EST_SPO}
    sc = scenario_text(CONTACT)
    c = compile_scenario(sc)
    assert set(c.slave["estimator"]) == {EST_DOB}
    assert c.slave["dob"]["g"][1] == 20.0 and c.slave["dob"]["J"][1] == sc.slave.inertia[1]


def test_dob_stations_hold_a_steady_contact(scenario_text):
    """Pressed and held against the object, the DOB's reaction estimate (on the slave
    station) and operator estimate (on the master's) settle on the true torques."""
    r = smcspo.simulate(scenario_text(CONTACT))
    assert r.divergence is None
    late = r.time > 9.0
    tau_e = r.signal("tau_e", "link2")[late]
    assert tau_e.min() > 50.0
    np.testing.assert_allclose(r.signal("tau_e_hat", "link2")[late], tau_e, rtol=0.01)
    np.testing.assert_allclose(r.signal("tau_h_hat", "link2")[late],
                               r.signal("tau_h", "link2")[late], rtol=0.01)


@pytest.mark.parametrize("section, message", [
    ('[estimator.slave]\nkind = "dob"\n', "needs a bandwidth"),
    ('[estimator.slave]\nbandwidth = 10.0\n', 'belongs to kind = "dob"'),
    ('[estimator.master]\nkind = "luenberger"\n', "allowed: 'spo', 'dob', 'eso', 'sensor'"),
])
def test_estimator_sections_are_validated(scenario_text, section, message):
    with pytest.raises(ScenarioError, match=message):
        scenario_text('name = "x"\nduration_s = 1\n' + section)
