"""Lawrence's 4-channel architecture (issue 13): perfect transparency of the
transparency-optimal gains on the linear model, the reductions to position-force and
position-position, the force channels C3 and C5 at the slave, a stable hard press, the
passivity of the channel with TDPA, and the refusals."""

from __future__ import annotations

import numpy as np
import pytest

import smcspo
from smcspo.config import load_scenario
from smcspo.errors import ScenarioError
from smcspo.experiments.compare import four_channel_gains, lawrence_impedance
from smcspo.paper import JOINTS

from helpers import CONTACT

SCENARIO = "paper/link2-contact"
FOUR = {"impedance.architecture": "4-channel"}
OPTIMAL = {**FOUR, "impedance.four_channel.c4": 1.0}


def _zt(sc, joint, w, H_e=1.0):
    s = 1j * w
    j = JOINTS.index(joint)
    ob = [o for o in sc.environment.obstacles if o.joint == joint][0]
    Ze = ob.damping + ob.stiffness / s
    return lawrence_impedance(*four_channel_gains(sc, j, s), Ze, H_e=H_e), Ze, sc.impedance.force_scale[j]


W = np.logspace(-1, 3, 60)


@pytest.mark.parametrize("extra", [{}, {"impedance.four_channel.c5": 0.0},
                                   {"impedance.four_channel.c6": 0.5,
                                    "impedance.four_channel.c5": -0.4}])
def test_transparency_optimal_gains_transmit_the_environment(extra):
    """Ideal estimates, ``C1 = Z_s + C_s`` (SMCSPO's loop, finite), ``C4 = -(Z_m + C_m)``
    (``c4 = 1``), ``C2 = k_f (1 + C6)``, ``C3 = (1 + C5)/k_f`` by the default rule:
    ``Z_t = k_f Z_e`` at every frequency (Lawrence 1993), whatever local force feedback."""
    sc = load_scenario(SCENARIO, overrides={**OPTIMAL, **extra})
    Zt, Ze, k_f = _zt(sc, "link2", W)
    np.testing.assert_allclose(Zt, k_f * Ze, rtol=1e-9)


@pytest.mark.parametrize("extra, least", [
    ({"impedance.four_channel.c4": 0.0}, 1e-3),  # the default: Z_d stays felt
    ({"impedance.four_channel.c5": 0.0, "impedance.four_channel.c3": 0.0}, 1e-3),
    ({"impedance.four_channel.c2": 0.5}, 0.1),
])
def test_transparency_fails_when_a_condition_is_broken(extra, least):
    """Negative controls: each broken condition leaves ``Z_t`` off ``k_f Z_e`` by at
    least ``least`` (relative) somewhere in the band."""
    sc = load_scenario(SCENARIO, overrides={**OPTIMAL, **extra})
    Zt, Ze, k_f = _zt(sc, "link2", W)
    assert np.max(np.abs(Zt / (k_f * Ze) - 1.0)) > least


def test_default_4_channel_transmits_the_target_impedance_plus_the_object():
    """The default gains (``c4 = 0``, ``C4 = -C_c``) with ideal estimates and the slave's
    loop taken as ideal (``Z_s + C_s`` large): ``Z_t -> Z_d + k_f Z_e``, position-force's
    ideal (``smcspo.experiments.compare.transmitted_impedance``)."""
    sc = load_scenario(SCENARIO, overrides=FOUR)
    s = 1j * W
    j = 1
    Zm, Zs, C1, C2, C3, C4, C5, C6 = four_channel_gains(sc, j, s)
    big = 1e9 * Zs
    ob = sc.environment.obstacles[0]
    Ze = ob.damping + ob.stiffness / s
    Zt = lawrence_impedance(Zm, big, big, C2, C3, C4, C5, C6, Ze)
    imp = sc.impedance
    Zd = imp.inertia[j] * s + imp.damping[j] + imp.stiffness[j] / s
    np.testing.assert_allclose(Zt, Zd + imp.force_scale[j] * Ze, rtol=1e-6)


def _run(text, **overrides):
    from smcspo.config import loads_scenario

    return smcspo.simulate(loads_scenario(text, file="<test>", overrides=overrides or None))


HELD = CONTACT.format(kf=0.1)


@pytest.mark.parametrize("channel", [{}, {"channel.delay_s": 0.02}])
def test_zeroed_channels_reduce_to_position_force(channel):
    """``c4 = 0``, no coupling, ``c2 = 1``, ``c3 = 0``, ``c5 = -1``: the position-force
    logs, to the last bit here (1e-12 asked), also through a delayed channel (the
    channel's energy rows aside: the 4-channel counts ``k_f tau_e_hat``'s power)."""
    from smcspo.sim.params import N_LOG

    pf = _run(HELD, **channel)
    fc = _run(HELD, **FOUR, **channel, **{"impedance.coupling_bandwidth": 0.0})
    assert pf.divergence is None
    np.testing.assert_allclose(fc.log[:, :N_LOG], pf.log[:, :N_LOG], rtol=0, atol=1e-12)


def test_zeroed_channels_reduce_to_position_position():
    """``c2 = 0``, ``c4 = 0`` with the coupling: the position-position logs."""
    pp = _run(HELD, **{"impedance.architecture": "position-position",
                       "impedance.coupling_bandwidth": 10.0})
    fc = _run(HELD, **FOUR, **{"impedance.coupling_bandwidth": 10.0,
                               "impedance.four_channel.c2": 0.0})
    assert pp.divergence is None
    np.testing.assert_allclose(fc.log, pp.log, rtol=0, atol=1e-12)


@pytest.mark.parametrize("channel", [
    {"channel.delay_s": 0.05, "channel.passivity": "tdpa"},
    {"channel.delay_s": 0.05, "channel.loss": 0.1, "channel.passivity": "tdpa",
     "channel.tdpa_reserve_J": 1.0}])
def test_position_position_through_tdpa_is_the_4_channel_without_force(channel):
    """Through TDPA, position-position's passivity controllers act on the coupling torque
    its master reflects, as the 4-channel's act on its port effort: the two give the same
    logs, energy and dissipation rows included, the controllers having acted."""
    pp = _run(HELD, **channel, **{"impedance.architecture": "position-position",
                                  "impedance.coupling_bandwidth": 10.0})
    fc = _run(HELD, **FOUR, **channel, **{"impedance.coupling_bandwidth": 10.0,
                                          "impedance.four_channel.c2": 0.0})
    assert pp.divergence is None
    np.testing.assert_allclose(fc.log, pp.log, rtol=0, atol=1e-12)
    assert pp.signal("dissipated", "link2")[-1] > 0


def test_position_position_channel_energy_is_the_couplings():
    """Position-position through 50 ms: without passivity the coupling's two-port makes
    energy (the observed energy goes negative), with TDPA it never does."""
    pp = {"impedance.architecture": "position-position", "impedance.coupling_bandwidth": 10.0,
          "channel.delay_s": 0.05}
    e = {p: _run(HELD, **pp, **{"channel.passivity": p}).signal("energy", "link2")
         for p in ("none", "tdpa")}
    assert e["none"].min() < -1e-3
    assert e["tdpa"].min() >= -1e-9 * max(1.0, float(np.abs(e["tdpa"]).max()))


def test_force_channels_reach_the_slave_command():
    """At the slave: ``u_s`` moves by ``c3 tau_h_hat / k_f - (1 + c5) tau_e_hat`` (C3 on
    the master's operator estimate, C5 the local force feedback), nothing else."""
    from smcspo.control.params import MASTER_MESSAGE
    from smcspo.control.slave import SlaveStation

    q = np.radians([0.0, 20.0, 0.0])
    msg = np.zeros(1, MASTER_MESSAGE)
    msg["xhat1_m"][0] = q
    msg["tau_h_hat"][0] = [0.0, 40.0, 0.0]
    u = {}
    for name, ov in (("pf", {}), ("4ch", {**FOUR, "impedance.four_channel.c3": 0.5,
                                          "impedance.four_channel.c5": -0.25})):
        st = SlaveStation(SCENARIO, overrides=ov)
        st.reset(q)
        st.state["obs"][0, 1, 2] += 0.3  # a perturbation estimate: tau_e_hat != 0
        tau_e_hat = -st.params[1]["spo"]["J"] * st.params[1]["spo"]["alpha3"] * (
            st.params[1]["spo"]["alpha3"] * st.state["obs"][0, 1, 1] - st.state["obs"][0, 1, 2])
        cmd, _ = st.step(q, msg, 0.0)
        u[name] = float(cmd["u_s"][0, 1])
        k_f = st.scenario.impedance.force_scale[1]
    assert tau_e_hat != 0
    assert u["4ch"] - u["pf"] == pytest.approx(0.5 * 40.0 / k_f - 0.75 * tau_e_hat, rel=1e-9)


def _press(overrides, duration_s=4.0):
    from smcspo.analysis.stability_sim import press_scenario

    sc, _ = press_scenario(SCENARIO, "link2", overrides=overrides, duration_s=duration_s)
    return smcspo.simulate(sc)


def test_default_4_channel_holds_the_hard_press_at_zero_delay():
    """The hard press of the 2nd link (1e5 N m/rad, :mod:`smcspo.analysis.delay`) with
    the default gains: no divergence and settled (the delay margin's verdict)."""
    from smcspo.analysis.delay import contact_verdict

    r = _press({**FOUR, "channel.delay_s": 0.0})
    assert r.divergence is None
    assert contact_verdict(r)[0], contact_verdict(r)


def test_tdpa_keeps_the_4_channel_channel_passive():
    """150 ms one way, 10 % loss: with TDPA the 4-channel's channel energy (its ports'
    effort, :func:`smcspo.sim.channel.four_channel_effort`) never goes below zero;
    without, it does."""
    over = {**FOUR, "channel.delay_s": 0.15, "channel.loss": 0.1}
    tdpa = _press({**over, "channel.passivity": "tdpa"})
    none = _press(over)
    e = tdpa.signal("energy", "link2")
    tol = 1e-9 * max(1.0, float(np.abs(e).max()))
    assert e.min() >= -tol
    assert tdpa.signal("dissipated", "link2")[-1] > 0
    assert none.signal("energy", "link2").min() < -1e3 * tol


@pytest.mark.parametrize("overrides, key, words", [
    ({**FOUR, "channel.passivity": "wave"}, "channel.passivity", "wave variables pair"),
    ({**FOUR, "controller.kind": "pid", "controller.pid.bandwidth": 13.0},
     "impedance.architecture", 'needs controller.kind = "smcspo"'),
    ({**FOUR, "impedance.four_channel.c4": 1.5}, "impedance.four_channel.c4", "<= 1"),
    ({**FOUR, "impedance.four_channel.c5": 0.5}, "impedance.four_channel.c5", "<= 0"),
    ({**FOUR, "impedance.four_channel.c3": 1.0, "impedance.force_scale": 0.0},
     "impedance.four_channel.c3", "force_scale is 0"),
    ({"impedance.four_channel.c4": 0.5}, "impedance", 'belongs to architecture = "4-channel"'),
    ({"impedance.architecture": "position-position", "impedance.coupling_bandwidth": 0.0},
     "impedance", "coupling_bandwidth > 0"),
    ({"impedance.architecture": "position-position", "impedance.coupling_bandwidth": 10.0,
      "channel.passivity": "wave"},
     "channel.passivity", "returns the slave's motion"),
])
def test_4_channel_refusals_name_the_key(overrides, key, words):
    with pytest.raises(ScenarioError) as e:
        load_scenario(SCENARIO, overrides=overrides)
    assert key in str(e.value) and words in str(e.value), str(e.value)


def test_compare_lists_the_4_channel_with_its_paper():
    from smcspo.experiments.compare import METHODS, delay_searches

    fc = [m for m in METHODS if m.architecture == "4-channel"]
    assert {m.key for m in fc} == {"smcspo-4ch", "sensor-4ch"}
    assert all("Lawrence 1993" in m.source for m in fc)
    assert not [s for s in delay_searches(fc) if s.passivity == "wave"]
    pp = [m for m in METHODS if m.architecture == "position-position"]
    assert pp and not [s for s in delay_searches(pp) if s.passivity == "wave"]
