"""Commissioning of the hydraulic slave (``smcspo commission``, issue 18 part 3): the
controller does not know the plant until it measures it, with the angles and its own
commands only."""

import subprocess
import sys

import numpy as np
import pytest

import smcspo
from smcspo.commission import CYLINDERS, commission, model_overrides, write_overrides
from smcspo.control.compile import as_scenario
from smcspo.config.cli import load_overrides
from smcspo.errors import ScenarioError
from smcspo.experiments.hydraulic import hydraulic_overrides
from smcspo.hydraulic_params import LPM, HydraulicSlaveParams
from smcspo.sim.compile import compile_scenario

DATASHEET = HydraulicSlaveParams()
C_LEAK = [DATASHEET.link2.valve.c_leak, DATASHEET.end_effector.valve.c_leak]
#: The issue's plant: leakage x2, a null offset of 1 % of the spool's travel.
LEAK_FACTOR = 2.0
NULL = 0.01
PLANT = {"hydraulic.valve.leakage_m3_per_s_Pa": [LEAK_FACTOR * c for c in C_LEAK],
         "hydraulic.valve.null_offset": NULL}
#: The same plant given as the machine's variation against its datasheet.
PLANT_AS_VARIATION = {"hydraulic.variation.leakage_factor": LEAK_FACTOR,
                      "hydraulic.variation.null_drift": NULL}
#: Commissioning's tolerances against the injected plant: the null within 0.3 % of the
#: spool's travel (a third of the injected 1 %), the leakage within 5 %.
NULL_TOL = 0.003
LEAK_REL_TOL = 0.05
#: Issue 18's target: the contact estimate within 10 % RMS of its peak.
CONTACT_TARGET_PCT = 10.0


@pytest.fixture(scope="module")
def commissioned():
    sc = smcspo.load_scenario("paper/end-effector-contact", overrides=hydraulic_overrides(PLANT))
    return commission(sc)


def test_the_interface_does_not_know_the_plant_until_told():
    """By default the interface believes the datasheet: the plant at datasheet is what it
    believes; a plant with other leakage and null leaves the belief where it was, and
    ``[hydraulic.interface.model]`` sets it."""
    def itf(extra=None):
        sc = smcspo.load_scenario("paper/end-effector-contact", overrides=hydraulic_overrides(extra))
        c = compile_scenario(sc)
        return c.slave["interface"][1:], c.world.cyl

    nominal, cyl = itf()
    for k in range(2):
        assert nominal[k]["c_leak"] == cyl[k]["c_leak"] == C_LEAK[k]
        assert nominal[k]["xv_null"] == cyl[k]["xv_bias"] == 0.0
    changed, cyl = itf(PLANT)
    assert list(cyl["c_leak"]) == [LEAK_FACTOR * c for c in C_LEAK]
    assert list(cyl["xv_bias"]) == [NULL, NULL]
    assert np.array_equal(changed, nominal)  # the controller does not see the plant
    told, _ = itf({**PLANT, "hydraulic.interface.model.null_offset": [0.004, -0.002],
                   "hydraulic.interface.model.leakage_m3_per_s_Pa": [5e-12, 1e-12]})
    assert list(told["xv_null"]) == [0.004, -0.002]
    assert list(told["c_leak"]) == [5e-12, 1e-12]
    # the bridge commands the believed null away: the same u_s, V lower by u_max xv_null
    from smcspo.control.interface import actuator_command

    j = 1  # end effector (told[1])
    base_rec = told[j].copy()
    base_rec["xv_null"] = 0.0
    V0 = actuator_command(base_rec, 1500.0, 0.6, 0.05, np.nan)
    V1 = actuator_command(told[j], 1500.0, 0.6, 0.05, np.nan)
    assert V1 == pytest.approx(V0 - told[j]["u_max"] * told[j]["xv_null"], abs=1e-9)


def test_both_spellings_of_the_plant_build_the_same_machine():
    """Leakage x2 and a 1 % null as ``[hydraulic.valve]`` keys or as
    ``[hydraulic.variation]`` factors: the same plant, the same (datasheet) belief."""
    def built(extra):
        c = compile_scenario(smcspo.load_scenario("paper/end-effector-contact",
                                                  overrides=hydraulic_overrides(extra)))
        return c.world.cyl, c.slave["interface"]

    (cyl_v, itf_v), (cyl_f, itf_f) = built(PLANT), built(PLANT_AS_VARIATION)
    for key in ("c_leak", "xv_bias", "q_rated", "c_bypass", "B_p"):
        assert np.allclose(cyl_v[key], cyl_f[key], rtol=1e-12, atol=0.0), key
    assert np.array_equal(itf_v, itf_f)


def test_the_model_does_not_carry_the_plants_variations():
    """The model commissioning runs is the belief, whatever the machine's variations: a
    leakage factor, null drift, flow tolerance or oil temperature of the plant must not
    reach it (they would count twice once the belief has measured them)."""
    sc = smcspo.load_scenario("paper/end-effector-contact", overrides=hydraulic_overrides({
        **PLANT_AS_VARIATION, "hydraulic.variation.flow_gain_factor": [0.9, 1.1],
        "hydraulic.oil.temperature_C": 60.0}))
    belief = {"null_offset": [0.004, -0.002], "leakage_m3_per_s_Pa": [5e-12, 1e-12],
              "rated_flow_lpm": [18.0, 21.0], "link_mass_kg": [41.0, 29.0]}
    plant = compile_scenario(sc).world.cyl
    assert plant["c_leak"][0] > LEAK_FACTOR * C_LEAK[0]  # the plant: x2, and thinner hot oil
    model = compile_scenario(as_scenario(sc, model_overrides(sc, belief))).world.cyl
    assert list(model["xv_bias"]) == belief["null_offset"]
    assert np.allclose(model["c_leak"], belief["leakage_m3_per_s_Pa"], rtol=1e-12, atol=0.0)
    assert np.allclose(model["q_rated"], [q * LPM for q in belief["rated_flow_lpm"]],
                       rtol=1e-12, atol=0.0)
    datasheet = [getattr(DATASHEET, n).cylinder for n in CYLINDERS]
    assert np.allclose(model["c_bypass"], [c.c_bypass for c in datasheet], rtol=1e-12, atol=0.0)
    assert np.allclose(model["B_p"], [c.B_p for c in datasheet], rtol=1e-12, atol=0.0)


def test_commissioning_recovers_the_injected_null_and_leakage(commissioned):
    for k, name in enumerate(CYLINDERS):
        jc = commissioned.joints[name]
        assert jc.believed_before["null_offset"] == 0.0  # it started from the datasheet
        assert jc.believed_before["leakage_m3_per_s_Pa"] == C_LEAK[k]
        assert abs(jc.null_offset - NULL) <= NULL_TOL, (name, jc.null_offset)
        assert abs(jc.leakage_m3_per_s_Pa / (LEAK_FACTOR * C_LEAK[k]) - 1.0) <= LEAK_REL_TOL, (
            name, jc.leakage_m3_per_s_Pa)
        for ci in (jc.null_offset_ci95, jc.leakage_ci95, jc.rated_flow_ci95, jc.link_mass_ci95):
            assert 0.0 < ci < np.inf
        # the holds stood still and the believed bridge explains them
        assert max(abs(d) for d in jc.hold_drift_deg_per_s) < 0.05
        assert max(abs(r) for r in jc.hold_residual_V) < 1e-3


def test_override_file_is_accepted_by_simulate(commissioned, tmp_path):
    path = write_overrides(tmp_path / "c.toml", commissioned, "smcspo commission test")
    keys = load_overrides(path)
    assert set(keys) == set(commissioned.overrides())
    sc = smcspo.load_scenario("paper/end-effector-contact",
                              overrides=hydraulic_overrides({**PLANT, **keys}))
    itf = compile_scenario(sc).slave["interface"]
    assert list(itf["xv_null"][1:]) == keys["hydraulic.interface.model.null_offset"]


@pytest.mark.parametrize("name, joint", [("paper/end-effector-contact", "end_effector"),
                                         ("paper/link2-contact", "link2")])
def test_commissioning_brings_the_contact_estimate_back(commissioned, name, joint):
    """Issue 18's target: with the plant at leakage x2 and a 1 % null, the contact
    estimate within 10 % RMS of its peak once the controller uses what commissioning
    found; without it (the belief at the datasheet) it is not (docs/howto/commission.md)."""
    def rms_pct(extra):
        r = smcspo.simulate(smcspo.load_scenario(name, overrides=hydraulic_overrides(extra)))
        assert r.divergence is None
        return r.summary()[joint]["rms_tau_e_error_contact_pct"]

    assert rms_pct(PLANT) > CONTACT_TARGET_PCT  # the plant's change matters
    assert rms_pct({**PLANT, **commissioned.overrides()}) <= CONTACT_TARGET_PCT


def test_identified_slave_is_refused():
    with pytest.raises(ScenarioError, match="slave.model"):
        commission("paper/end-effector")
    out = subprocess.run([sys.executable, "-m", "smcspo", "commission", "paper/end-effector"],
                         capture_output=True, text=True)
    assert out.returncode != 0
    assert "slave.model" in out.stderr and "hydraulic" in out.stderr
    assert "Traceback" not in out.stderr
