"""The hydraulic slave in the closed loop (``slave.model = "hydraulic"``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcspo
from smcspo.errors import ScenarioError
from smcspo.blocks.hydraulics import hydraulic_slave_rest_state
from smcspo.experiments.hydraulic import hydraulic_overrides
from smcspo.identify import excite
from smcspo.sim.compile import compile_scenario

DEG = math.pi / 180.0

HOLD = """
name = "hold"
duration_s = 4.0
[slave]
model = "hydraulic"
[impedance]
force_scale = 0.0
[hydraulic.interface]
gravity_compensation = {gc}
[[operator.moves]]
joint = "link2"
times_s = [0.0, 1.0]
angles_deg = [10.0, 10.0]
[[operator.moves]]
joint = "end_effector"
times_s = [0.0, 1.0]
angles_deg = [60.0, 60.0]
"""


def test_paper_scenario_runs_closed_loop_on_the_hydraulic_slave():
    r = smcspo.simulate("paper/end-effector", overrides=hydraulic_overrides({"duration_s": 16.0}))
    assert r.divergence is None
    s = r.summary()
    assert s["slave_model"] == "hydraulic"
    assert s["end_effector"]["max_abs_theta_m_deg"] > 75.0
    assert s["end_effector"]["max_abs_error_deg"] < 1.5
    cols = r.columns()
    for stem in ("p1_bar", "p2_bar", "spool", "valve_V"):
        assert f"{stem}.link2" in cols and f"{stem}.end_effector" in cols
        assert f"{stem}.base" not in cols
    p1 = cols["p1_bar.end_effector"]
    assert np.all((p1 > 0.0) & (p1 < 215.0))  # absolute, below relief + override


def test_identified_log_columns_are_unchanged():
    r = smcspo.simulate("examples/free-motion", overrides={"duration_s": 0.01})
    assert not r.hydraulic
    assert not any(k.startswith(("p1_bar", "valve_V")) for k in r.columns())
    assert "hydraulic" not in r.scenario.to_dict()


def test_positive_command_moves_each_joint_positively():
    """Open loop (kp = 0), a positive u_s on one joint: positive valve volts (or motor
    torque), the cylinder extends and the joint turns positively."""
    sc = smcspo.load_scenario("examples/free-motion", overrides={"slave.model": "hydraulic"})
    c = compile_scenario(sc)
    n = 300
    for j in range(3):
        th0 = np.array([0.5, 0.6, 0.6])
        x = c.x0.copy()
        x[6:9] = th0
        hydraulic_slave_rest_state(c.cyl, c.sup, x[6:9], x[12:])
        exc = np.zeros((n, 3))
        exc[:, j] = 0.5 * c.P["B_s"][j] * 0.1  # 0.05 rad/s worth of u_s
        ylog, ulog = np.zeros((n, 3)), np.zeros((n, 3))
        # kp = 0 everywhere; the other joints get only their gravity model
        excite(c.P, c.cyl, c.sup, np.zeros((0, 5)), x, th0, np.zeros(3), exc,
               np.zeros((n, 3)), c.dt, c.nsub, ylog, ulog)
        assert ulog[-1, j] > 0.0
        assert c.P["cmd_gain"][j] > 0.0
        assert ylog[-1, j] > th0[j] + 0.002, j


def test_gravity_compensation_makes_the_hold_estimate_small():
    on = smcspo.simulate(smcspo.loads_scenario(HOLD.format(gc="true")))
    off = smcspo.simulate(smcspo.loads_scenario(HOLD.format(gc="false")))
    late = on.time > 3.0
    for joint in ("link2", "end_effector"):
        assert on.signal("error", joint)[late].max() < 0.01 * DEG
        est_on = np.abs(on.signal("tau_e_hat", joint)[late]).max()
        est_off = np.abs(off.signal("tau_e_hat", joint)[late]).max()
        # without the model, tau_e_hat holds the link's gravity; with it, the residual
        # of the valve's nonlinearity (docs/hydraulic-model.md): under 40 N m
        assert est_on < 40.0, joint
        assert est_on < 0.5 * est_off, joint


def test_hydraulic_sections_are_validated():
    base = 'name = "x"\nduration_s = 1\n'
    with pytest.raises(ScenarioError, match="need slave.model"):
        smcspo.loads_scenario(base + "[hydraulic.valve]\nnull_offset = 0.01\n")
    with pytest.raises(ScenarioError, match="unknown key"):
        smcspo.loads_scenario(base + '[slave]\nmodel = "hydraulic"\n[hydraulic.valve]\nflow = 1\n')
    with pytest.raises(ScenarioError, match="mismatch.slave_inertia"):
        smcspo.loads_scenario(base + '[slave]\nmodel = "hydraulic"\n[mismatch]\nslave_inertia = 1.2\n')
    with pytest.raises(ScenarioError, match="outside the stroke"):
        smcspo.loads_scenario(base + '[slave]\nmodel = "hydraulic"\n[hydraulic.linkage]\n'
                                     'retracted_length_m = 0.40\n')
    sc = smcspo.loads_scenario(base + '[slave]\nmodel = "hydraulic"\n[hydraulic.valve]\n'
                                      'leakage_m3_per_s_Pa = [4e-12, 1e-12]\n')
    assert sc.hydraulic.valve.leakage_m3_per_s_Pa == (4e-12, 1e-12)


def test_stepper_matches_simulate_on_the_hydraulic_slave():
    sc = smcspo.load_scenario("examples/free-motion",
                              overrides={"slave.model": "hydraulic", "duration_s": 0.2})
    r = smcspo.simulate(sc)
    st = smcspo.Stepper(sc)
    rows = np.array([st.step().copy() for _ in range(r.time.size)])
    assert np.array_equal(rows, r.log, equal_nan=True)


def test_bridge_interface_realises_eq48_in_steady_flow():
    """``command = "bridge"``: with a rate given, the valve volts make the steady joint
    torque eq. 48's ``u_s - D_s om``; without one, ``actuator_command`` keeps the linear
    map (so a caller that passes no rate is unchanged)."""
    from smcspo.blocks.hydraulics import steady_joint_torque
    from smcspo.sim.loop import actuator_command

    c = compile_scenario(smcspo.load_scenario(
        "paper/end-effector-contact",
        overrides=hydraulic_overrides({"hydraulic.interface.command": "bridge"})))
    assert list(c.cyl["itf_bridge"]) == [1.0, 1.0]
    lin = compile_scenario(smcspo.load_scenario(
        "paper/end-effector-contact",
        overrides=hydraulic_overrides({"hydraulic.interface.command": "linear"})))
    assert list(lin.cyl["itf_bridge"]) == [0.0, 0.0]
    for j in (1, 2):
        p, cy = c.P[j], c.cyl[j - 1]
        for th, om, u in ((0.1, 0.3, 3000.0), (1.4, 0.0, 1500.0), (0.8, -0.2, -2000.0)):
            V = actuator_command(p, c.cyl, j, u, th, om)
            T = steady_joint_torque(cy, V / cy["u_max"], th, om, cy["itf_ps"], cy["itf_pt"])
            assert T == pytest.approx(u - p["B_s"] * om, abs=1e-6)
            assert actuator_command(p, c.cyl, j, u, th) == pytest.approx(
                p["cmd_gain"] * u + p["cmd_offset"])


#: One step of the paper's position transducer (sensors.resolution_deg).
SENSOR_STEP_DEG = 0.00275


def test_three_substeps_stay_within_a_sensor_step_of_forty_on_contact():
    """The hydraulic world's RK4 converges: on the 2nd link's contact run, 3 and 10
    substeps both stay within one sensor step of 40 (docs/hydraulic-model.md,
    "Substeps"), and the contact estimate's RMS error agrees to 0.01 points."""
    runs = {n: smcspo.simulate("paper/link2-contact",
                               overrides=hydraulic_overrides({"plant_substeps": n}))
            for n in (3, 10, 40)}
    ref = runs[40]
    for n in (3, 10):
        r = runs[n]
        assert r.divergence is None
        dev = np.abs(r.signal("theta_s", "link2") - ref.signal("theta_s", "link2")).max() / DEG
        assert dev < SENSOR_STEP_DEG, (n, dev)
        a = r.summary()["link2"]["rms_tau_e_error_contact_pct"]
        b = ref.summary()["link2"]["rms_tau_e_error_contact_pct"]
        assert abs(a - b) < 0.01, (n, a, b)
