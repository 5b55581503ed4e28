"""The hydraulic slave in the closed loop (``slave.model = "hydraulic"``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smcspo
from smcspo.errors import ScenarioError
from smcspo.world.hydraulics import hydraulic_slave_rest_state
from smcspo.experiments.hydraulic import hydraulic_overrides
from smcspo.identify import excite
from smcspo.sim.compile import compile_scenario
from smcspo.units import DEG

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
        w = c.world
        x = w.x0.copy()
        x[6:9] = th0
        hydraulic_slave_rest_state(w.cyl, w.sup, x[6:9], x[12:])
        exc = np.zeros((n, 3))
        exc[:, j] = 0.5 * c.slave["spo"]["B"][j] * 0.1  # 0.05 rad/s worth of u_s
        ylog, ulog = np.zeros((n, 3)), np.zeros((n, 3))
        # kp = 0 everywhere; the other joints get only their gravity model
        excite(w.P, c.slave, w.cyl, w.sup, np.zeros((0, 5)), x, np.tile(th0, (n, 1)),
               np.zeros(3), exc,
               np.zeros((n, 3)), c.dt, c.nsub, c.tol, ylog, ulog)
        assert ulog[-1, j] > 0.0
        assert c.slave["interface"]["cmd_gain"][j] > 0.0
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
    assert st.plant_steps == r.plant_steps and r.plant_steps[0] >= r.time.size
    s = r.summary()
    assert s["plant_integrator"] == "adaptive"
    assert (s["plant_steps"]["accepted"], s["plant_steps"]["rejected"]) == r.plant_steps
    fixed = smcspo.simulate(sc.source_file, overrides={"slave.model": "hydraulic",
                                                       "duration_s": 0.2,
                                                       "plant_integrator": "rk4"})
    assert fixed.plant_steps is None and "plant_steps" not in fixed.summary()


def test_bridge_interface_realises_eq48_in_steady_flow():
    """``command = "bridge"``: with a rate given, the valve volts make the steady joint
    torque eq. 48's ``u_s - D_s om``; without one, ``actuator_command`` keeps the linear
    map (so a caller that passes no rate is unchanged)."""
    from smcspo.control.interface import actuator_command, steady_joint_torque
    from smcspo.control.params import ITF_BRIDGE, ITF_LINEAR

    c = compile_scenario(smcspo.load_scenario(
        "paper/end-effector-contact",
        overrides=hydraulic_overrides({"hydraulic.interface.command": "bridge"})))
    itf = c.slave["interface"]
    assert list(itf["kind"]) == [ITF_LINEAR, ITF_BRIDGE, ITF_BRIDGE]
    lin = compile_scenario(smcspo.load_scenario(
        "paper/end-effector-contact",
        overrides=hydraulic_overrides({"hydraulic.interface.command": "linear"})))
    assert list(lin.slave["interface"]["kind"]) == [ITF_LINEAR] * 3
    for j in (1, 2):
        p = itf[j]
        cy = c.world.cyl[j - 1]
        for th, om, u in ((0.1, 0.3, 3000.0), (1.4, 0.0, 1500.0), (0.8, -0.2, -2000.0)):
            V = actuator_command(p, u, th, om)
            # the interface's model is the plant's by default: the plant's record
            # gives the same steady torque
            for model in (p, cy):
                T = steady_joint_torque(model, V / p["u_max"], th, om, p["ps"], p["pt"])
                assert T == pytest.approx(u - p["D_s"] * om, abs=1e-6)
            assert actuator_command(p, u, th) == pytest.approx(
                p["cmd_gain"] * u + p["cmd_offset"])


def test_the_actuator_range_is_the_steady_bridge_held_at_full_travel():
    """``actuator_range`` takes the bridge's stall forces from the compiled record
    (``F_lo``, ``F_hi``, :func:`stall_forces`): its bounds are, to the bit,
    ``steady_joint_torque`` at zero rate with the spool at either end of its travel
    (shifted by a believed null) plus eq. 48's ``D_s om``, over the stroke and for a
    believed supply and null that differ from the plant's."""
    from smcspo.control.interface import actuator_range, steady_joint_torque

    for extra in ({}, {"hydraulic.interface.model.supply_bar": 190.0,
                       "hydraulic.interface.model.null_offset": [0.02, -0.03]}):
        c = compile_scenario(smcspo.load_scenario(
            "paper/end-effector-contact", overrides=hydraulic_overrides(extra)))
        for j in (1, 2):
            p = c.slave["interface"][j]
            ends = (max(-1.0, p["xv_null"] - 1.0), min(1.0, p["xv_null"] + 1.0))
            for th in np.linspace(0.1, 1.4, 7):
                for om in (0.0, 0.3, -0.2):
                    lo, hi = actuator_range(p, th, om)
                    held = [steady_joint_torque(p, x, th, 0.0, p["ps"], p["pt"])
                            + p["D_s"] * om for x in ends]
                    assert (lo, hi) == (min(held), max(held))
                    assert lo < hi
                    if om == 0.0:
                        assert lo < 0.0 < hi  # a held piston pushes and pulls


#: One step of the paper's position transducer (sensors.resolution_deg).
SENSOR_STEP_DEG = 0.00275


def test_adaptive_and_three_rk4_substeps_stay_within_a_sensor_step_of_forty_on_contact():
    """On the 2nd link's contact run with the paper's sensors, the adaptive default and
    3 and 10 fixed RK4 substeps all stay within one sensor step of 40 RK4 substeps
    (docs/hydraulic-model.md, "Integration"), and the contact estimate's RMS error
    agrees to 0.01 points."""
    runs = {n: smcspo.simulate("paper/link2-contact", overrides=hydraulic_overrides(
        {"plant_integrator": "rk4", "plant_substeps": n})) for n in (3, 10, 40)}
    runs["adaptive"] = smcspo.simulate("paper/link2-contact", overrides=hydraulic_overrides())
    ref = runs[40]
    for n in (3, 10, "adaptive"):
        r = runs[n]
        assert r.divergence is None
        dev = np.abs(r.signal("theta_s", "link2") - ref.signal("theta_s", "link2")).max() / DEG
        assert dev < SENSOR_STEP_DEG, (n, dev)
        a = r.summary()["link2"]["rms_tau_e_error_contact_pct"]
        b = ref.summary()["link2"]["rms_tau_e_error_contact_pct"]
        assert abs(a - b) < 0.01, (n, a, b)


# ------------------------------------------------- the adaptive integrator (DP5)


def _hydraulic_start():
    """A hydraulic world state away from rest (spools moving, pressures off balance),
    its held commands and an injected step that starts inside the first period and ends
    on the sixth period's end."""
    from smcspo.world.params import X_TH_S, X_Z

    sc = smcspo.load_scenario("paper/end-effector", overrides=hydraulic_overrides(
        {"disturbances": [{"joint": "link2", "kind": "step", "amplitude_Nm": -800.0,
                           "start_s": 3.7e-4, "end_s": 6e-3}]}))
    c = compile_scenario(sc)
    x = c.world.x0.copy()
    x[X_Z + 0] = 0.2   # link2 spool
    x[X_Z + 1] = -30.0
    x[X_Z + 4] = -0.1  # end-effector spool
    x[X_Z + 6] *= 1.3  # end-effector chamber A
    cmd = np.array([2.0, 3.0, -2.0])  # base motor torque [N m], valve volts
    return c, x, cmd, X_TH_S, X_Z


def _reference_slave(c, x, cmd, t_end, X_TH_S, X_Z):
    """The slave's states at ``t_end`` by DOP853 at rtol 1e-12, split at the step's
    start and end."""
    from scipy.integrate import solve_ivp
    from smcspo.world.environment import disturbance_torque
    from smcspo.world.hydraulics import hydraulic_slave_rhs

    w = c.world

    def f(t, y):
        tau = np.array([disturbance_torque(w.disturbances, j, t) for j in range(3)])
        d = np.empty_like(y)
        hydraulic_slave_rhs(w.cyl, w.sup, y[:3], y[3:6], y[6:], cmd, tau, d[:3], d[3:6],
                            d[6:])
        return d

    y = x[X_TH_S:].copy()
    t_on, t_off = w.disturbances[0, 4], w.disturbances[0, 5]
    for a, b in ((0.0, t_on), (t_on, t_off), (t_off, t_end)):
        y = solve_ivp(f, (a, b), y, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    return y


def test_adaptive_steps_meet_their_tolerance_against_dop853():
    """Ten periods of the hydraulic world with the commands held and a step torque on
    between 0.37 ms and 6 ms: every slave state ends within ``tol (scale + |x|)`` of
    DOP853 (the steps end on the step's edges, :func:`next_breakpoint`; without that the
    error at 1e-6 was 49 times the tolerance), and a tighter tolerance takes more
    steps."""
    from smcspo.sim.loop import period_scratch
    from smcspo.world.hydraulic import W_SCALE, integrate_hydraulic_world
    from smcspo.world.params import I_ACCEPTED, N_INTEG

    c, x0, cmd, X_TH_S, X_Z = _hydraulic_start()
    w = c.world
    n_periods = 10
    ref = _reference_slave(c, x0, cmd, n_periods * c.dt, X_TH_S, X_Z)
    steps = {}
    for tol in (1e-5, 1e-7, 1e-9):
        x = x0.copy()
        integ = np.zeros(N_INTEG)
        stage, work = period_scratch(c.nsub, x.shape[0])
        for k in range(n_periods):
            integrate_hydraulic_world(w.P, w.cyl, w.sup, w.obstacles, w.disturbances, stage,
                                      x, integ, np.zeros(3), cmd, k * c.dt, c.dt, c.nsub, tol,
                                      work)
        scale = work[W_SCALE, X_TH_S:]
        err = np.abs(x[X_TH_S:] - ref) / (tol * (scale + np.abs(ref)))
        assert err.max() < 1.0, (tol, err.max(), np.argmax(err))
        steps[tol] = integ[I_ACCEPTED]
    assert n_periods <= steps[1e-5] < steps[1e-7] < steps[1e-9], steps


def test_adaptive_integrator_refuses_a_tolerance_it_cannot_meet():
    """A tolerance below round-off can never be met: the step shrinks to ``H_MIN dt``,
    the supply pressure becomes NaN and the loop's state check reports the hydraulic
    states (a divergence, not an endless loop)."""
    from smcspo.sim.loop import check_state, period_scratch
    from smcspo.world.hydraulic import integrate_hydraulic_world
    from smcspo.world.params import N_INTEG

    c, x, cmd, X_TH_S, X_Z = _hydraulic_start()
    w = c.world
    stage, work = period_scratch(c.nsub, x.shape[0])
    integrate_hydraulic_world(w.P, w.cyl, w.sup, w.obstacles, w.disturbances, stage, x,
                              np.zeros(N_INTEG), np.zeros(3), cmd, 0.0, c.dt, c.nsub, 1e-30,
                              work)
    assert math.isnan(x[X_Z + 8])
    assert check_state(w.P, x, np.zeros((3, 3)), np.zeros((3, 3))) == 1 + 3 * 6


def test_adaptive_error_falls_with_the_tolerance_on_a_contact_run():
    """Ideal sensors (no noise or quantisation, so that the integration error alone
    shows), 2nd-link contact run: the largest ``theta_s`` difference from 640 RK4
    substeps falls with the tolerance (with the calibrated defaults' stiffer oil columns,
    40 substeps' own error, about 6e-6 deg, was above the adaptive steps' at 1e-7; 160
    still limited the tightest tolerance), and at the default tolerance is below that of
    10 RK4 substeps (docs/hydraulic-model.md, "Integration")."""
    ideal = {"sensors.noise_std_deg": 0.0, "sensors.resolution_deg": 0.0}

    def dev(extra):
        r = smcspo.simulate("paper/link2-contact", overrides=hydraulic_overrides({**ideal, **extra}))
        assert r.divergence is None
        return np.abs(r.signal("theta_s", "link2") - ref.signal("theta_s", "link2")).max() / DEG

    ref = smcspo.simulate("paper/link2-contact", overrides=hydraulic_overrides(
        {**ideal, "plant_integrator": "rk4", "plant_substeps": 640}))
    d5, d7, d9 = (dev({"plant_tolerance": tol}) for tol in (1e-5, 1e-7, 1e-9))
    rk4_10 = dev({"plant_integrator": "rk4", "plant_substeps": 10})
    assert d9 < d7 < d5 and d9 < d5 / 10.0, (d5, d7, d9)
    assert d7 < rk4_10, (d7, rk4_10)


def test_interface_inverts_the_valve_with_its_own_model():
    """The slave station's interface has its own record of the valve: by default the
    plant's values; ``[hydraulic.interface.model]`` changes what the controller believes
    and leaves the plant (``[hydraulic.*]``) as built."""
    from smcspo.control.interface import actuator_command, steady_joint_torque

    base = compile_scenario(smcspo.load_scenario("paper/end-effector-contact",
                                                 overrides=hydraulic_overrides()))
    believed = compile_scenario(smcspo.load_scenario(
        "paper/end-effector-contact", overrides=hydraulic_overrides({
            "hydraulic.interface.model.leakage_m3_per_s_Pa": [6.0e-12, 2.0e-12],
            "hydraulic.interface.model.supply_bar": 190.0,
            "hydraulic.interface.model.link_mass_kg": [44.0, 30.0]})))
    for j in (1, 2):
        plant = base.world.cyl[j - 1]
        itf = base.slave["interface"][j]
        for f in ("k_orifice", "c_leak", "A1", "A2", "B_p", "F_c", "v_c", "a", "b", "phi0",
                  "u_max"):
            assert itf[f] == plant[f], f  # by default the datasheet is the plant
    assert np.array_equal(believed.world.cyl, base.world.cyl)  # the plant is unchanged
    itf = believed.slave["interface"]
    assert list(itf["c_leak"][1:]) == [6.0e-12, 2.0e-12] and itf["ps"][1] == 190.0e5
    assert believed.slave["spo"]["g_amp"][1] == pytest.approx(44.0 / 40.0 * base.slave["spo"]["g_amp"][1])
    # the inversion realises u_s on the believed bridge, not on the plant's
    th, om, u = 0.8, 0.1, 2500.0
    p = itf[2]
    V = actuator_command(p, u, th, om)
    assert steady_joint_torque(p, V / p["u_max"], th, om, p["ps"], p["pt"]) == pytest.approx(
        u - p["D_s"] * om, abs=1e-6)
    cy = believed.world.cyl[1]
    on_plant = steady_joint_torque(cy, V / p["u_max"], th, om, base.slave["interface"]["ps"][2],
                                   p["pt"])
    assert abs(on_plant - (u - p["D_s"] * om)) > 10.0


def test_a_slave_saturated_from_the_start_is_flagged():
    """An input limit of 10 N m cannot hold link2 against gravity (M L g = 196 N m at
    0 deg): u_s sits at its limit from the first periods, and the run is flagged
    ``saturated`` (issue 18), though it does not diverge."""
    r = smcspo.simulate("examples/free-motion", overrides={
        "slave.model": "hydraulic", "duration_s": 2.0, "slave.torque_limit_Nm": 10.0})
    s = r.summary()
    assert s["saturated"] is True
    assert s["link2"]["first_saturated_s"] < 0.1
    assert s["link2"]["saturated_s"] > 1.5
    assert any("saturated" in w for w in s["warnings"])
