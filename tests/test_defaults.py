"""The preset is a stable loop in hard contact; end stops, limit cycles and what the
operator feels are reported (issue 11, sections 1 and 3).

The contact runs start from the preset alone, as a user's first scenario would: one
joint driven from 20 deg 5 deg past an undamped object at 30 deg (the obstacle's default
damping is 0), then held still. "Settled" is the summary's own judgement
(``limit_cycle`` False over the last 3 s) and the reaction estimate, averaged over the
last second, within ``ESTIMATE_TOL`` of the truth.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

import smcspo
from smcspo.analysis.summary import (
    LIMIT_CYCLE_PP_DEG, final_oscillation, joint_metrics, oscillation,
)
from smcspo.paper import JOINTS
from smcspo.sim.params import LOG_SIGNALS, N_LOG

#: Largest error of the settled reaction estimate, relative to the true torque.
ESTIMATE_TOL = 0.10
#: The object's stiffness range the preset must hold [N m/rad].
STIFFNESS = (1e3, 1e4, 1e5, 1e6)

USER_CONTACT = """
name = "user-contact"
duration_s = {T}
[slave]
model = "{slave}"
[[operator.moves]]
joint = "{joint}"
times_s = [0.0, 1.0, 4.0]
angles_deg = [20.0, 20.0, {target}]
[[environment.obstacles]]
joint = "{joint}"
position_deg = 30.0
side = "above"
stiffness = {K}
"""


def contact_run(tmp_path, joint, K, slave="identified", press=5.0, T=12.0, overrides=None):
    path = tmp_path / f"{joint}-{K:g}-{slave}.toml"
    path.write_text(USER_CONTACT.format(T=T, slave=slave, joint=joint, target=30.0 + press,
                                        K=K))
    return smcspo.simulate(path, overrides=overrides)


def settled_estimate_error(r, joint):
    j = JOINTS.index(joint)
    w = r.time >= r.time[-1] - 1.0
    te = r.log[w, LOG_SIGNALS.index("tau_e"), j].mean()
    teh = r.log[w, LOG_SIGNALS.index("tau_e_hat"), j].mean()
    return te, abs(teh - te) / abs(te)


@pytest.mark.parametrize("slave", ["identified", "hydraulic"])
@pytest.mark.parametrize("joint", JOINTS)
def test_preset_settles_in_hard_contact(tmp_path, slave, joint):
    for K in STIFFNESS:
        r = contact_run(tmp_path, joint, K, slave)
        s = r.summary()
        assert r.divergence is None, (joint, K)
        assert s[joint]["limit_cycle"] is False, (joint, K, s[joint]["final_pp_deg"])
        te, err = settled_estimate_error(r, joint)
        assert te > 50.0, (joint, K, te)  # the slave does press
        assert err <= ESTIMATE_TOL, (joint, K, te, err)
        assert s["warnings"] == []


def test_hydraulic_slave_at_its_actuator_limit_reports_the_torque_it_delivers(tmp_path):
    """A press the base motor cannot hold (its drive limit is about 855 N m at the
    joint): the slave stalls at the limit and the estimate is the torque delivered, not
    the torque asked for (which was 2.5 times more before u_s was limited)."""
    r = contact_run(tmp_path, "base", 1e6, "hydraulic", press=10.0)
    te, err = settled_estimate_error(r, "base")
    assert 800.0 < te < 900.0
    assert err <= 0.01
    u_s = r.signal("u_s", "base")
    assert u_s.max() <= 900.0


def test_a_large_force_scale_is_flagged_as_a_limit_cycle(tmp_path):
    """k_f = 0.3, beyond the stable range (``smcspo stability``), on a held 2nd-link
    contact: a sustained oscillation, flagged in the summary and warned about, and not a
    divergence."""
    r = contact_run(tmp_path, "link2", 1e5, overrides={"impedance.force_scale": 0.3})
    s = r.summary()
    assert r.divergence is None
    assert s["link2"]["limit_cycle"] is True and s["limit_cycle"] is True
    assert s["link2"]["final_pp_deg"] > 1.0
    assert 0.5 < s["link2"]["final_hz"] < 50.0
    assert any("limit cycle" in w and w.startswith("link2") for w in s["warnings"])


def test_the_old_preset_force_scale_ends_on_the_end_stops(tmp_path):
    """k_f = 1 (the preset before issue 11): the reflected force throws both devices
    onto their end stops, where they stay; said in the summary and the warnings."""
    r = contact_run(tmp_path, "link2", 1e5, overrides={"impedance.force_scale": 1.0})
    s = r.summary()
    assert r.divergence is None
    assert s["link2"]["end_stop_s"] > 1.0 and s["link2"]["master_end_stop_s"] > 1.0
    assert sum("end stop" in w for w in s["warnings"]) == 2


def test_cli_prints_the_limit_cycle_warning(tmp_path, capsys):
    from smcspo.cli import main

    path = tmp_path / "s.toml"
    path.write_text(USER_CONTACT.format(T=12.0, slave="identified", joint="link2",
                                        target=35.0, K=1e5))
    rc = main(["simulate", str(path), "--out", str(tmp_path / "out"), "--no-figures",
               "--set", "impedance.force_scale=0.3"])
    assert rc == 0
    err = capsys.readouterr().err
    assert "smcspo: warning: link2: the run ends in a sustained oscillation" in err


def test_limit_cycle_is_not_judged_while_the_operator_moves():
    r = smcspo.simulate("paper/end-effector", overrides={"duration_s": 10.0})
    tail = np.stack([r.log[-3000:, LOG_SIGNALS.index(n), :] for n in ("theta_s", "theta_m")],
                    axis=1)
    osc = final_oscillation(r.scenario, tail, r.time.size, False)
    assert all(osc[j]["limit_cycle"] is None for j in JOINTS)
    assert r.summary()["limit_cycle"] is None
    held = smcspo.simulate("paper/end-effector", overrides={"duration_s": 32.0})
    assert held.summary()["limit_cycle"] is False  # the move ends at 28 s: judged, settled


def test_oscillation_separates_a_cycle_from_a_creep():
    dt = 1e-3
    t = np.arange(3000) * dt
    cycle = 0.5 * np.sin(2 * np.pi * 4.0 * t) + 0.1 * t
    sustained, pp, hz = oscillation(cycle, dt)
    # the trend line of a window of whole cycles takes a little of the sine: 1.0-1.15
    assert sustained and 1.0 <= pp <= 1.15
    assert hz == pytest.approx(4.0, rel=0.1)
    decaying = np.exp(-t / 0.5) * np.sin(2 * np.pi * 4.0 * t)  # settles: not sustained
    assert not oscillation(decaying, dt)[0]
    creep = 5.0 * (1.0 - np.exp(-t / 0.8))  # to rest with no oscillation: its residual
    sustained, pp, _ = oscillation(creep, dt)  # bends about the trend line (2 crossings)
    assert not sustained and pp > LIMIT_CYCLE_PP_DEG
    assert not oscillation(1e-3 * np.sin(2 * np.pi * 4.0 * t), dt)[0]  # below the jitter


def test_an_end_stop_stops_the_joint_and_the_run_goes_on():
    """A 20 kN m push down on the 2nd link at rest at 5 deg drives it into its lower end
    stop (1 deg below the range): the run completes, the joint rests on the stop at the
    penetration k/stiffness predicts, and the summary and warnings say so."""
    ov = {"duration_s": 4.0,
          "operator.moves": [{"joint": "link2", "times_s": [0.0], "angles_deg": [5.0]}],
          "disturbances": [{"joint": "link2", "kind": "step", "amplitude_Nm": 2.0e4,
                            "start_s": 1.0}]}
    r = smcspo.simulate("paper/link2", overrides=ov)
    s = r.summary()
    assert r.divergence is None and r.time.size == 4000
    assert s["link2"]["end_stop_s"] > 1.0
    th = np.degrees(r.signal("theta_s", "link2"))
    assert th.min() > -1.0 - 2.0  # stopped near the stop at -1 deg, not 90 deg past it
    assert any("end stop" in w and w.startswith("link2") for w in s["warnings"])


def test_a_full_turn_range_has_no_end_stops():
    from smcspo.world.compile import end_stop_angles, end_stops

    sc = smcspo.load_scenario("paper/base")
    lo_s, hi_s, lo_m, hi_m = end_stop_angles(sc)
    assert np.isinf(lo_s[0]) and np.isinf(hi_m[0])  # base: 0-360 deg
    assert np.degrees(lo_s[1]) == pytest.approx(-1.0)
    assert np.degrees(hi_m[2]) == pytest.approx(91.0)
    assert set(end_stops(sc)[:, 0].astype(int)) == {1, 2}


def test_master_end_stop_holds_the_master():
    """The operator's hand pulls the master past its range: with the master's stop the
    master stops about 1 deg beyond, and the hand's spring torque balances the stop."""
    from smcspo.world.master import end_stop_torque

    assert end_stop_torque(0.0, 1.0, 1e4, 10.0, 1.1, 0.0) == pytest.approx(1e3)
    assert end_stop_torque(0.0, 1.0, 1e4, 10.0, -0.1, 0.0) == pytest.approx(-1e3)
    assert end_stop_torque(0.0, 1.0, 1e4, 10.0, 1.1, -200.0) == 0.0  # never pulls
    assert end_stop_torque(0.0, 1.0, 1e4, 10.0, 0.5, 3.0) == 0.0
    ov = {"duration_s": 3.0, "master.min_deg": [0.0, 0.0, 0.0],
          "master.max_deg": [360.0, 20.0, 90.0],
          "operator.moves": [{"joint": "link2", "times_s": [0.0, 1.0], "angles_deg": [10.0, 40.0]}]}
    r = smcspo.simulate("paper/link2", overrides=ov)
    th_m = np.degrees(r.signal("theta_m", "link2"))
    s = r.summary()
    assert r.divergence is None
    assert 21.0 < th_m[-1] < 23.0  # the stop at 21 deg, pressed in by the hand's pull
    assert s["link2"]["master_end_stop_s"] > 1.0


def _fake_result(log, k_f=(0.1, 0.1, 0.1), dt=1e-3):
    sc = smcspo.load_scenario("paper/link2", overrides={
        "impedance.force_scale": list(k_f), "control_rate_hz": 1.0 / dt,
        "duration_s": log.shape[0] * dt})
    return types.SimpleNamespace(scenario=sc, time=np.arange(log.shape[0]) * dt, log=log,
                                 hydraulic=False)


def test_transparency_and_free_motion_metrics_by_hand():
    """Four periods of contact and four free, on joint 1 (k_f = 0.1): every metric
    against its hand computation."""
    n = 10
    log = np.zeros((n, N_LOG, 3))
    L = LOG_SIGNALS.index
    contact = np.array([0, 0, 1, 1, 1, 1, 0, 0, 0, 0], bool)
    tau_c = np.where(contact, [0, 0, 100, 200, 400, 200, 0, 0, 0, 0], 0.0)
    tau_d = np.zeros(n)
    tau_d[8:] = 50.0  # an injected torque, not contact
    log[:, L("tau_contact"), 1] = tau_c
    log[:, L("tau_dist"), 1] = tau_d
    log[:, L("tau_e"), 1] = tau_c + tau_d
    tau_h = np.array([0, 0, 5, 25, 30, 20, 0, 0, 0, 0], float)
    log[:, L("tau_h"), 1] = tau_h
    teh = np.array([10, -20, 90, 210, 380, 190, 30, 0, 40, 60], float)
    log[:, L("tau_e_hat"), 1] = teh
    m = joint_metrics(_fake_result(log))["link2"]
    assert m["contact_s"] == pytest.approx(4e-3)
    assert m["disturbance_s"] == pytest.approx(2e-3)
    assert m["max_abs_tau_e_contact_Nm"] == 400.0
    gap = tau_h[contact] - 0.1 * tau_c[contact]  # -5, 5, -10, 0
    assert m["transparency_rms_error_pct"] == pytest.approx(
        100 * np.sqrt(np.mean(gap**2)) / (0.1 * 400.0))
    est = (teh - tau_c)[contact]  # -10, 10, -20, -10
    assert m["rms_tau_e_error_contact_pct"] == pytest.approx(
        100 * np.sqrt(np.mean(est**2)) / 400.0)
    assert m["max_abs_tau_e_error_contact_pct"] == pytest.approx(100 * 20 / 400.0)
    free = ~contact & (tau_d == 0)  # periods 0, 1, 6, 7
    assert m["free_tau_e_hat_max_Nm"] == 30.0
    assert m["free_tau_e_hat_rms_Nm"] == pytest.approx(np.sqrt(np.mean(teh[free] ** 2)))
    assert m["end_stop_s"] == 0.0  # every angle is 0 deg: inside the range
    other = joint_metrics(_fake_result(log))["base"]
    assert other["contact_s"] == 0.0 and other["transparency_rms_error_pct"] is None


def test_a_saturated_slave_is_flagged():
    """A slave whose input limit (50 N m) is far below what the motion needs (D_s om is
    some 2 kN m on the end effector): u_s sits at the limit from the start of the motion,
    flagged as ``saturated`` and warned about, not only ``diverged: false``. Negative
    control: the same run with the preset's limit is not flagged."""
    from smcspo.config import load_scenario
    from smcspo.sim.engine import simulate

    ok = simulate(load_scenario("examples/free-motion", overrides={"duration_s": 6.0})).summary()
    assert ok["saturated"] is False and ok["end_effector"]["saturated_s"] == 0.0
    assert ok["end_effector"]["first_saturated_s"] is None and ok["warnings"] == []
    s = simulate(load_scenario("examples/free-motion", overrides={
        "duration_s": 6.0, "slave.torque_limit_Nm": 50.0})).summary()
    assert s["diverged"] is False and s["saturated"] is True
    e = s["end_effector"]
    assert e["saturated_s"] > 3.0 and 2.0 <= e["first_saturated_s"] < 2.5  # motion at 2 s
    assert any(w.startswith("end_effector") and "saturated" in w for w in s["warnings"])
