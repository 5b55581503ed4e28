"""Pressure transducers on the hydraulic slave and the load-pressure interface (issue 18,
part 3, last paragraph): a reference for machines that have transducers. **Uses pressure
transducers: not sensorless.**

Contracts: the readings are the world's pressures (noise-free), quantised to their step;
the pressure-derived reaction torque matches the true one in contact; selected as the
slave's estimator it is what the master receives; the pressure interface's inner loop
brings the delivered torque back to ``u_s`` under a plant the interface does not know
(leakage x2, null 1 %), where the bridge alone does not; refusals name the field.
"""

import subprocess
import sys

import numpy as np
import pytest

import smcspo
from smcspo.control import SlaveStation
from smcspo.control.compile import as_scenario
from smcspo.errors import ScenarioError
from smcspo.experiments.hydraulic import hydraulic_overrides
from smcspo.hydraulic_params import BAR
from smcspo.models.linkage import moment_arm
from smcspo.sim.compile import compile_scenario
from smcspo.sim.engine import Stepper, simulate
from smcspo.units import DEG
from smcspo.world.hydraulics import Z_CYL, Z_P1, Z_P2
from smcspo.world.params import X_Z

CONTACT = "paper/end-effector-contact"
#: Noise-free transducers on both cylinders.
TRANSDUCERS = {"hydraulic.transducers.noise_std_bar": 0.0}
#: The issue's plant the interface does not know: leakage x2, a null offset of 1 %.
PLANT = {"hydraulic.variation.leakage_factor": 2.0, "hydraulic.variation.null_drift": 0.01}
#: Issue 18's target for a contact estimate: within 10 % RMS of its peak.
TARGET_PCT = 10.0
#: The pressure-derived reaction torque against the true one in contact, RMS of the peak
#: (0.54 % measured on the end effector: its low pass and the believed inertia).
PRESSURE_ESTIMATE_TOL_PCT = 1.5


def _scenario(extra=None, name=CONTACT):
    return as_scenario(name, hydraulic_overrides({**TRANSDUCERS, **(extra or {})}))


def contact_rms_pct(result, joint, column):
    """RMS over the periods in contact of ``column`` less the true ``tau_e``, in % of the
    peak ``|tau_e|`` in contact (the summary's ``rms_tau_e_error_contact_pct``)."""
    c = result.columns()
    te = c[f"tau_e_Nm.{joint}"]
    m = c[f"tau_contact_Nm.{joint}"] != 0
    e = c[f"{column}.{joint}"][m] - te[m]
    return 100.0 * np.sqrt(np.mean(e * e)) / np.max(np.abs(te[m]))


def delivered_torque_rms_pct(result, joint):
    """RMS over the periods in contact of the joint torque the true chamber pressures
    deliver, ``r (A1 p1 - A2 p2 - B_p x' - F_c tanh(x'/v_c))``, less the torque eq. 48
    asks of the actuator, ``u_s - D_s th'`` (``th'`` from the true angle's central
    differences), in % of the peak ``|u_s|`` there."""
    sc = result.scenario
    k = 1 if joint == "end_effector" else 0
    cy, g = sc.hydraulic.cylinder, sc.hydraulic.linkage
    A1 = np.pi / 4 * cy.piston_diameter_m[k] ** 2
    A2 = A1 - np.pi / 4 * cy.rod_diameter_m[k] ** 2
    c = result.columns()
    th_all = c[f"theta_s_deg.{joint}"] * DEG
    om_all = np.gradient(th_all, sc.dt_s)
    m = c[f"tau_contact_Nm.{joint}"] != 0
    th, om = th_all[m], om_all[m]
    r = moment_arm(g.a_m[k], g.b_m[k], g.phi0_deg[k] * DEG, th)
    xd = r * om
    F = (A1 * c[f"p1_bar.{joint}"][m] - A2 * c[f"p2_bar.{joint}"][m]) * BAR
    T = r * (F - cy.viscous_friction_Ns_per_m[k] * xd
             - cy.coulomb_friction_N[k] * np.tanh(xd / cy.coulomb_width_m_per_s[k]))
    u = c[f"u_s.{joint}"][m]
    want = u - sc.slave.damping[sc_joint(joint)] * om
    return 100.0 * np.sqrt(np.mean((T - want) ** 2)) / np.max(np.abs(u))


def sc_joint(joint):
    from smcspo.paper import JOINTS

    return JOINTS.index(joint)


# ------------------------------------------------------------------ the readings


def test_noise_free_readings_are_the_worlds_pressures():
    """Identity: the pressures the slave station receives are the world's chamber
    pressures at the period's start, bit for bit."""
    st = Stepper(_scenario({"duration_s": 0.05}))
    for _ in range(20):
        x = st.x.copy()
        st.step()
        p_s = st.signals["p_s"][0]
        for k in range(2):
            o = X_Z + Z_CYL * k
            assert p_s[k + 1, 0] == x[o + Z_P1]
            assert p_s[k + 1, 1] == x[o + Z_P2]


def test_quantised_noisy_readings():
    """Readings on the transducer's step, within a few standard deviations of the truth."""
    step_bar, noise_bar = 0.1, 0.3
    st = Stepper(_scenario({"duration_s": 0.05, "hydraulic.transducers.noise_std_bar": noise_bar,
                            "hydraulic.transducers.resolution_bar": step_bar}))
    dev = []
    for _ in range(50):
        x = st.x.copy()
        st.step()
        p_s = st.signals["p_s"][0]
        for k in range(2):
            for i, z in enumerate((Z_P1, Z_P2)):
                q = p_s[k + 1, i] / (step_bar * BAR)
                assert abs(q - round(q)) < 1e-9
                dev.append((p_s[k + 1, i] - x[X_Z + Z_CYL * k + z]) / BAR)
    dev = np.array(dev)
    assert 0.5 * noise_bar < dev.std() < 2.0 * noise_bar
    assert np.max(np.abs(dev)) < 6 * noise_bar + step_bar


def test_without_transducers_nothing_is_read_or_logged():
    """Absent by default (Table 1): no pressure row in the log, no pressure columns."""
    sc = as_scenario(CONTACT, hydraulic_overrides({"duration_s": 0.01}))
    assert sc.hydraulic.transducers is None
    c = compile_scenario(sc)
    assert not c.pressure
    assert (c.slave["pressure"]["declared"] == 0).all()
    r = simulate(sc)
    assert not r.pressure
    assert not any("pressure" in k for k in r.columns())


# ------------------------------------------------- the pressure-derived estimate


@pytest.fixture(scope="module")
def bridge_nominal():
    return simulate(_scenario())


def test_pressure_estimate_matches_the_true_reaction_in_contact(bridge_nominal):
    """In contact (the joint held by the wall) the torque of the measured pressures less
    the believed gravity and inertia is the environment's reaction."""
    r = bridge_nominal
    assert r.divergence is None
    pct = contact_rms_pct(r, "end_effector", "tau_e_hat_pressure_Nm")
    assert pct < PRESSURE_ESTIMATE_TOL_PCT
    # and the base, which has no cylinder, logs none
    assert "tau_e_hat_pressure_Nm.base" not in r.columns()


def test_pressure_estimator_is_what_the_master_receives():
    """``[estimator.slave] kind = "pressure"``: the message's ``tau_e_hat`` on the
    cylinder joints is the logged pressure-derived estimate (ideal channel: the row's
    ``tau_e_hat`` was sent at the end of the previous period, the pressure column is
    taken at this period's start from the same state); the base keeps the SPO's."""
    r = simulate(_scenario({"estimator.slave.kind": "pressure", "duration_s": 2.0}))
    for j in ("link2", "end_effector"):
        a = r.signal("tau_e_hat", j)[1:]
        b = r.signal("tau_e_hat_pressure", j)[1:]
        assert np.allclose(a, b, rtol=1e-12, atol=1e-9)
    assert np.isfinite(r.signal("tau_e_hat", "base")).all()


# ------------------------------------------------------ the load-pressure loop


@pytest.fixture(scope="module")
def changed_plant():
    return {kind: simulate(_scenario({**PLANT, "hydraulic.interface.command": kind}))
            for kind in ("bridge", "pressure")}


def test_inner_loop_delivers_u_s_where_the_bridge_does_not(changed_plant):
    """Leakage x2 and a 1 % null, unknown to the interface: in contact the bridge's
    delivered torque misses ``u_s - D_s th'`` by 18.3 % RMS of the peak ``|u_s|``, the
    pressure interface's by 5.4 % (measured; the bridge on the plant it believes: 5.9 %,
    the rest being the SPO's rate against the true one)."""
    bridge = delivered_torque_rms_pct(changed_plant["bridge"], "end_effector")
    pressure = delivered_torque_rms_pct(changed_plant["pressure"], "end_effector")
    assert changed_plant["pressure"].divergence is None
    assert pressure < 0.5 * bridge
    assert pressure < 8.0


def test_inner_loop_brings_the_sensorless_contact_estimate_back(changed_plant):
    """The SPO's contact estimate, on the same plant: 25.1 % RMS of the peak with the
    bridge, 3.5 % with the pressure interface (measured, end effector)."""
    s = {k: r.summary()["end_effector"]["rms_tau_e_error_contact_pct"]
         for k, r in changed_plant.items()}
    assert s["bridge"] > TARGET_PCT
    assert s["pressure"] <= TARGET_PCT


# ------------------------------------------------------------------ refusals


@pytest.mark.parametrize("extra, key", [
    ({"hydraulic.interface.command": "pressure"}, "hydraulic.interface.command"),
    ({"estimator.slave.kind": "pressure"}, "estimator.slave.kind"),
    ({"estimator.master.kind": "pressure"}, "estimator.master.kind"),
])
def test_pressure_kinds_without_transducers_are_refused(extra, key):
    with pytest.raises(ScenarioError, match=key.replace(".", r"\.")) as e:
        as_scenario(CONTACT, hydraulic_overrides(extra))
    assert "transducers" in str(e.value) or "master" in str(e.value)


def test_pressure_estimator_on_the_identified_slave_is_refused():
    with pytest.raises(ScenarioError, match="estimator.slave.kind") as e:
        smcspo.load_scenario(CONTACT, overrides={"estimator.slave.kind": "pressure"})
    assert "hydraulic" in str(e.value)


@pytest.mark.parametrize("key, value, says", [
    ("hydraulic.transducers.noise_std_bar", -1.0, "0"),
    ("hydraulic.transducers.filter_time_constant_s", 2.0, "1"),
    ("hydraulic.interface.pressure_integral_rate_per_s", -1.0, "0"),
])
def test_bad_values_name_field_and_range(key, value, says):
    with pytest.raises(ScenarioError, match=key.rsplit(".", 1)[1]) as e:
        as_scenario(CONTACT, hydraulic_overrides({**TRANSDUCERS, key: value}))
    assert says in str(e.value)


def test_cli_refuses_without_traceback():
    out = subprocess.run(
        [sys.executable, "-m", "smcspo", "simulate", CONTACT, "--set", "slave.model=hydraulic",
         "--set", "mismatch.slave_inertia=1", "--set", "mismatch.slave_damping=1",
         "--set", "hydraulic.interface.command=pressure"],
        capture_output=True, text=True)
    assert out.returncode != 0
    assert "hydraulic.interface.command" in out.stderr and "transducers" in out.stderr
    assert "Traceback" not in out.stderr


def test_station_needs_its_pressures_and_the_runtime_refuses_them():
    """The slave station takes the readings from its caller, shape (2, 2) [Pa abs]; the
    real-time runtime's devices report angles only, so it refuses the scenario with a
    message naming the section."""
    from smcspo.control.params import MASTER_MESSAGE
    from smcspo.runtime.system import System

    sc = _scenario({"hydraulic.interface.command": "pressure"})
    st = SlaveStation(sc)
    msg = np.zeros(1, MASTER_MESSAGE)
    y = np.zeros(3)
    with pytest.raises(ValueError, match="pressures"):
        st.step(y, msg, 0.0)
    with pytest.raises(ValueError, match="shape"):
        st.step(y, msg, 0.0, pressures=np.zeros((3, 3)))
    cmd, _ = st.step(y, msg, 0.0, pressures=[[100e5, 100e5], [100e5, 100e5]])
    assert np.isfinite(cmd["actuator"]).all()
    with pytest.raises(ValueError, match="no pressure transducers"):
        SlaveStation(as_scenario(CONTACT, hydraulic_overrides())).step(
            y, msg, 0.0, pressures=np.zeros((2, 2)))
    with pytest.raises(ScenarioError, match="hydraulic.transducers"):
        System(sc)


def test_the_linear_analysis_refuses_a_scenario_with_transducers():
    """Its slave piece has no pressure input: a pressure interface would be analysed as
    the bridge alone. Refused, naming the section, with no traceback."""
    r = subprocess.run([sys.executable, "-m", "smcspo", "stability",
                        "examples/hydraulic-pressure-feedback"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode != 0
    assert "hydraulic.transducers" in r.stderr and "Traceback" not in r.stderr
