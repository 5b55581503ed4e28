"""TDPA's energy reserve (``channel.tdpa_reserve_J``, :func:`smcspo.sim.channel.reserve_allowance`):
the allowance's contract, passivity kept with it, and the hydraulic end-effector press it
was made for (issue 13's target with loss)."""

from __future__ import annotations

import numpy as np
import pytest

import smcspo
from smcspo.analysis.delay import contact_verdict
from smcspo.config import load_scenario
from smcspo.errors import ScenarioError
from smcspo.sim.channel import reserve_allowance


@pytest.mark.parametrize("out", [1e-4, 0.01, 0.5, 3.0])
def test_reserve_allowance_never_exceeds_the_observed_energy(out):
    """Never more than ``W`` (passivity), never more than asked, ``out W / E_r`` below the
    reserve, everything asked once ``W >= E_r`` and ``out <= W``, 0 when ``W <= 0``."""
    E_r = 1.0
    for W in (-1.0, 0.0, 1e-6, 0.3, 0.99, 1.0, 2.0, 10.0):
        a = reserve_allowance(out, W, E_r)
        assert a <= max(W, 0.0) and a <= out
        if W <= 0:
            assert a == 0.0
        elif W < E_r:
            assert a == pytest.approx(min(out * W / E_r, W))
        elif out <= W:
            assert a == out


def _press(scenario, joint, overrides, duration_s=8.0):
    from smcspo.analysis.stability_sim import press_scenario

    sc, _ = press_scenario(scenario, joint, overrides=overrides, duration_s=duration_s)
    return smcspo.simulate(sc)


LOSSY = {"channel.delay_s": 0.15, "channel.loss": 0.1, "channel.passivity": "tdpa"}


def test_the_reserve_keeps_the_channel_passive():
    """The 2nd link's hard press through 150 ms with 10 % loss: with a reserve the
    channel's energy still never goes below zero, and the controllers still act."""
    r = _press("paper/link2-contact", "link2", {**LOSSY, "channel.tdpa_reserve_J": 1.0},
               duration_s=4.0)
    e = r.signal("energy", "link2")
    assert e.min() >= -1e-9 * max(1.0, float(np.abs(e).max()))
    assert r.signal("dissipated", "link2")[-1] > 0


def test_the_reserve_ends_the_hydraulic_end_effector_limit_cycle():
    """Hydraulic slave, end effector pressed through 150 ms with 10 % loss both ways: the
    plain controller leaves a limit cycle; with a 1 J reserve the press settles and the
    object is still pressed (the truth at the slave, within 10 % of the zero-delay
    press's), the channel passive."""
    from smcspo.experiments.plan import hydraulic_overrides

    base = {**hydraulic_overrides(), **LOSSY}
    plain = _press("paper/end-effector-contact", "end_effector", base)
    res = _press("paper/end-effector-contact", "end_effector",
                 {**base, "channel.tdpa_reserve_J": 1.0})
    still = _press("paper/end-effector-contact", "end_effector",
                   {**hydraulic_overrides(), "channel.delay_s": 0.0})
    assert not contact_verdict(plain)[0]
    assert contact_verdict(res) == (True, "settled")
    late = res.time > res.time[-1] - 1.0
    tau_e, ref = res.signal("tau_e", "end_effector")[late], still.signal("tau_e", "end_effector")[late]
    assert tau_e.mean() == pytest.approx(ref.mean(), rel=0.1)
    assert res.signal("energy", "end_effector").min() >= -1e-9 * max(
        1.0, float(np.abs(res.signal("energy", "end_effector")).max()))


@pytest.mark.parametrize("overrides, words", [
    ({"channel.tdpa_reserve_J": -1.0}, ">= 0"),
    ({"channel.tdpa_reserve_J": 1.0, "channel.passivity": "wave"}, 'only used with'),
])
def test_reserve_refusals(overrides, words):
    with pytest.raises(ScenarioError) as e:
        load_scenario("paper/link2-contact", overrides=overrides)
    assert "channel.tdpa_reserve_J" in str(e.value) and words in str(e.value), str(e.value)
