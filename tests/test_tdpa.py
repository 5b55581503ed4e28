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


def _passive(r, joint):
    """The channel's observed energy of ``joint`` never below zero (to round-off)."""
    e = r.signal("energy", joint)
    return e.min() >= -1e-9 * max(1.0, float(np.abs(e).max()))


def test_the_reserve_keeps_the_channel_passive():
    """The 2nd link's hard press through 150 ms with 10 % loss: with a reserve the
    channel's energy still never goes below zero, and the controllers still act."""
    r = _press("paper/link2-contact", "link2", {**LOSSY, "channel.tdpa_reserve_J": 1.0},
               duration_s=4.0)
    assert _passive(r, "link2")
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
    assert _passive(res, "end_effector")


@pytest.mark.parametrize("key, overrides, words", [
    ("channel.tdpa_reserve_J", {"channel.tdpa_reserve_J": -1.0}, ">= 0"),
    ("channel.tdpa_reserve_J", {"channel.tdpa_reserve_J": 1.0, "channel.passivity": "wave"},
     "only used with"),
    ("channel.tdpa_drift_rate_per_s", {"channel.tdpa_drift_rate_per_s": -1.0}, ">= 0"),
    ("channel.tdpa_drift_rate_per_s",
     {"channel.tdpa_drift_rate_per_s": 1.0, "channel.passivity": "none"}, "only used with"),
])
def test_reserve_and_drift_refusals(key, overrides, words):
    with pytest.raises(ScenarioError) as e:
        load_scenario("paper/link2-contact", overrides=overrides)
    assert key in str(e.value) and words in str(e.value), str(e.value)


# ------------------------------------------------ a held contact, and TDPA's drift


def test_last_contact_s_is_the_last_period_in_contact():
    """``last_contact_s`` is the start of the last period whose obstacle torque is not
    zero (the same reduction as ``contact_s``), None without contact."""
    r = smcspo.simulate(load_scenario("paper/link2-contact", overrides={"duration_s": 55.0}))
    touching = np.flatnonzero(r.signal("tau_contact", "link2") != 0.0)
    s = r.summary()
    assert touching.size and s["link2"]["last_contact_s"] == pytest.approx(r.time[touching[-1]])
    assert s["base"]["last_contact_s"] is None and s["base"]["contact_s"] == 0.0
    assert s["link2"]["max_abs_tdpa_drift_deg"] == 0.0  # no channel, no drift


def test_a_press_that_lets_go_of_its_object_is_not_stable():
    """The hydraulic 2nd link through 50 ms with 10 % loss, TDPA with a 10 J reserve and no
    drift compensation: the run settles, but off the object (TDPA's drift moved the
    slave's reference away), which the summary's verdict alone called stable. With the
    joint pressed named, the verdict is "contact lost"."""
    from smcspo.analysis.delay import HELD_WITHIN_S, summary_verdict
    from smcspo.experiments.hydraulic import hydraulic_overrides

    base = {**hydraulic_overrides(), **LOSSY, "channel.delay_s": 0.05,
            "channel.tdpa_reserve_J": 10.0}
    off = _press("paper/link2-contact", "link2", base)
    s = off.summary()
    assert summary_verdict(s) == (True, "settled")  # the old, hollow verdict
    ok, why = contact_verdict(off, "link2")
    assert not ok and "contact lost" in why, why
    assert s["link2"]["last_contact_s"] < off.time[-1] - 1.0 - HELD_WITHIN_S
    # the drift that took it off: logged, summarised (the log's largest) and warned about
    drift = np.abs(off.signal("drift", "link2"))
    assert s["link2"]["max_abs_tdpa_drift_deg"] == pytest.approx(np.degrees(drift.max()))
    assert s["link2"]["max_abs_tdpa_drift_deg"] > 1.0
    assert any("link2: TDPA's position drift" in w for w in s["warnings"]), s["warnings"]


def test_drift_compensation_brings_the_hydraulic_slave_to_its_object():
    """``examples/delayed-link2-contact`` on the hydraulic slave, the paper's whole motion
    (55 s, 150 ms, 10 % loss): without drift compensation TDPA's drift keeps the slave
    off the object for the whole run (measured: no contact, RMS error 4.7 deg); with it
    (1/s) the slave presses the object for over 5 s and follows within 2 deg RMS, the
    channel still passive (the compensation is paid for out of the observed energy)."""
    from smcspo.experiments.hydraulic import hydraulic_overrides

    runs = {rate: smcspo.simulate(load_scenario(
        "examples/delayed-link2-contact",
        overrides={**hydraulic_overrides(), "channel.tdpa_drift_rate_per_s": rate}))
        for rate in (0.0, 1.0)}
    without, comp = (runs[k].summary()["link2"] for k in (0.0, 1.0))
    assert without["contact_s"] == 0.0 and without["rms_error_deg"] > 4.0
    assert comp["contact_s"] > 5.0 and comp["rms_error_deg"] < 2.0
    assert _passive(runs[1.0], "link2")


@pytest.mark.parametrize("model", ["identified", "hydraulic"])
@pytest.mark.parametrize("joint, scenario", [
    ("link2", "examples/delayed-link2-contact"), ("end_effector", "paper/end-effector-contact")])
def test_issue_13_target_150_ms_with_10_percent_loss(model, joint, scenario):
    """Issue 13's target: the hard press (1e5 N m/rad) through 150 ms one-way delay with
    10 % loss, TDPA with the example's settings (10 J reserve, drift compensation at 1/s,
    the 2nd link's master damping x8), settles with the object held to the end on both
    slave models, the channel passive (seed 0; docs/stability.md gives other seeds)."""
    from smcspo.experiments.hydraulic import hydraulic_overrides

    example = load_scenario("examples/delayed-link2-contact")
    ov = {"channel.delay_s": 0.15, "channel.loss": 0.1, "channel.passivity": "tdpa",
          "channel.tdpa_reserve_J": 10.0, "channel.tdpa_drift_rate_per_s": 1.0,
          "impedance.damping": list(example.impedance.damping)}
    if model == "hydraulic":
        ov.update(hydraulic_overrides())
    r = _press(scenario, joint, ov)
    assert contact_verdict(r, joint) == (True, "settled")
    assert _passive(r, joint)
    assert r.signal("dissipated", joint)[-1] > 0  # the controllers did act

