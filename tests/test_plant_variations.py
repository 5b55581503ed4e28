"""The machine as built against its datasheet (issue 18, part 2): the oil's temperature
and each valve's null drift, flow-gain tolerance and leakage spread act on the plant
(``[hydraulic.oil]``, ``[hydraulic.variation]``); the controllers' model keeps the
datasheet."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import smcspo
from smcspo import hydraulic_params as hp
from smcspo.experiments.hydraulic import hydraulic_overrides
from smcspo.sim.compile import compile_scenario
from smcspo.world import hydraulics as hy

#: Relative tolerance of identities that hold up to rounding (a few ulps of float64).
ROUNDING_RTOL = 1e-12

SCENARIO = "paper/end-effector-contact"
#: A machine well away from its datasheet: hot oil, both nulls drifted, flow gain off.
AS_BUILT = {
    "hydraulic.oil.temperature_C": 60.0,
    "hydraulic.variation.null_drift": [0.01, -0.01],
    "hydraulic.variation.flow_gain_factor": [0.8, 1.2],
    "hydraulic.variation.leakage_factor": [2.0, 0.5],
}


def _compiled(extra=None):
    return compile_scenario(smcspo.load_scenario(SCENARIO, overrides=hydraulic_overrides(extra)))


# ------------------------------------------------------------------ the oil's viscosity

def test_walther_law_passes_its_two_points_and_falls_with_temperature():
    """ASTM D341's Walther equation through the grade's 40 and 100 deg C viscosities
    gives them back, and the viscosity falls monotonically over a rig's range."""
    for nu40, nu100 in ((46.0, 6.8), (32.0, 5.4), (68.0, 8.7)):
        assert hp.oil_viscosity(40.0, nu40, nu100) == pytest.approx(nu40, rel=ROUNDING_RTOL)
        assert hp.oil_viscosity(100.0, nu40, nu100) == pytest.approx(nu100, rel=ROUNDING_RTOL)
        nu = [hp.oil_viscosity(T, nu40, nu100) for T in np.linspace(0.0, 120.0, 61)]
        assert np.all(np.diff(nu) < 0.0)
    with pytest.raises(ValueError):
        hp.oil_viscosity(40.0, 6.8, 46.0)
    assert hp.viscosity_ratio(hp.OilParams()) == 1.0
    # over 20-60 deg C a VG 46 oil's viscosity spans more than 2:1 each way of 40 deg C
    assert hp.viscosity_ratio(hp.OilParams(temperature=20.0)) > 2.0
    assert hp.viscosity_ratio(hp.OilParams(temperature=60.0)) < 0.5


# ------------------------------------------------------------------ defaults: no change

def test_no_variation_leaves_the_plant_its_datasheet_bit_for_bit():
    """The default oil and variation reproduce the plant as it was: the world's records
    of the default scenario are the datasheet's, the same floats (so the stored
    reference runs are unchanged)."""
    p = hp.HydraulicSlaveParams()
    assert hp.as_built(p, hp.PlantVariation()) == p
    sc = smcspo.load_scenario(SCENARIO, overrides=hydraulic_overrides())
    cyl_as_built, _ = hp.compile_hydraulic_params(hp.as_built_from_scenario(sc))
    cyl_sheet, _ = hp.compile_hydraulic_params(hp.from_scenario(sc))
    assert cyl_as_built.tobytes() == cyl_sheet.tobytes()


# ------------------------------------------------------------------ the plant as built

def test_variations_change_the_plants_flows_as_their_laws_say():
    """On the compiled plant: the null leakage flow goes as 1/viscosity times the
    leakage factor, the full-open flow at rated drop as the flow-gain factor, and the
    spool rests at the drifted null with the command at 0 V."""
    sheet = _compiled().world.cyl
    built = _compiled(AS_BUILT).world.cyl
    r = hp.viscosity_ratio(hp.OilParams(temperature=60.0))
    ps, pt, pm = 200.0e5, 1.0e5, 100.5e5
    for k, (leak, flow, drift) in enumerate(((2.0, 0.8, 0.01), (0.5, 1.2, -0.01))):
        q_null = [hy.valve_flows(c[k], ps, pt, pm, pm, 0.0)[3] for c in (sheet, built)]
        assert q_null[1] / q_null[0] == pytest.approx(leak / r, rel=ROUNDING_RTOL)
        dp = sheet[k]["dp_rated"]
        q_open = [hy.orifice_flow(c[k], 1.0, dp) for c in (sheet, built)]
        assert q_open[1] / q_open[0] == pytest.approx(flow, rel=ROUNDING_RTOL)
        # spool at rest where the spring centres it: xv'' = 0 at xv = drift, 0 V
        assert hy.spool_rhs(built[k], 0.0, drift, 0.0)[1] == pytest.approx(0.0, abs=1e-9)
        assert hy.spool_rhs(sheet[k], 0.0, 0.0, 0.0)[1] == 0.0
        # the seal's viscous friction goes as the viscosity
        assert built[k]["B_p"] == pytest.approx(sheet[k]["B_p"] * r, rel=ROUNDING_RTOL)


def test_the_controllers_model_keeps_the_datasheet():
    """The interface and the SPO's gravity model are compiled from the datasheet: the
    variations change the world's plant and none of the slave station's numbers
    (a real controller does not know the oil's temperature or the valves' drift)."""
    base, built = _compiled(), _compiled(AS_BUILT)
    assert built.world.cyl.tobytes() != base.world.cyl.tobytes()
    assert built.slave.tobytes() == base.slave.tobytes()
    assert built.master.tobytes() == base.master.tobytes()
    # an explicit belief still goes to the controller only
    told = _compiled({**AS_BUILT, "hydraulic.interface.model.leakage_m3_per_s_Pa": 5.0e-12})
    assert told.world.cyl.tobytes() == built.world.cyl.tobytes()
    assert list(told.slave["interface"]["c_leak"][1:]) == [5.0e-12, 5.0e-12]


def test_variation_fields_are_validated():
    from smcspo.errors import ScenarioError

    for key, bad in (("hydraulic.variation.null_drift", 1.5),
                     ("hydraulic.variation.flow_gain_factor", 0.0),
                     ("hydraulic.variation.leakage_factor", -1.0),
                     ("hydraulic.oil.temperature_C", 400.0),
                     ("hydraulic.oil.viscosity_100C_mm2_per_s", 50.0)):
        with pytest.raises(ScenarioError, match=key.rsplit(".", 1)[0]):
            smcspo.load_scenario(SCENARIO, overrides=hydraulic_overrides({key: bad}))


def test_builtin_hydraulic_sweep_draws_the_plant_within_its_stated_ranges():
    """``robustness-hydraulic-plant`` varies only the plant as built (oil 20-60 deg C,
    null drift +-1 %, flow gain +-10 %) and each draw loads."""
    from smcspo.sweep.spec import load_spec

    spec = load_spec("robustness-hydraulic-plant")
    runs = list(spec.iter_runs())
    assert len(runs) == spec.n_runs >= 20
    lo_hi = {"hydraulic.oil.temperature_C": (20.0, 60.0),
             "hydraulic.variation.null_drift": (-0.01, 0.01),
             "hydraulic.variation.flow_gain_factor": (0.9, 1.1)}
    for _, over in runs:
        assert set(over) == set(lo_hi)
        for key, v in over.items():
            assert lo_hi[key][0] <= v <= lo_hi[key][1], key
    _, over = runs[0]
    sc = smcspo.load_scenario(spec.base, overrides={**spec.fixed, **over})
    var = hp.variation_from_scenario(sc)
    assert var.oil.temperature == over["hydraulic.oil.temperature_C"]
    assert var.units[1].null_drift == over["hydraulic.variation.null_drift"]


# ------------------------------------------------------------------ load-holding valves

def test_counterbalance_valves_keep_the_valve_flow_identity_and_block_outflow_only():
    """With counterbalance valves the valve's flows still balance (``qs - qt = qa -
    qb``); with the pilot low a loaded chamber's oil cannot leave, while oil still
    enters freely through the check."""
    p = hp.HydraulicSlaveParams()
    cyl, _ = hp.compile_hydraulic_params(dataclasses.replace(p, link2=dataclasses.replace(
        p.link2, cylinder=dataclasses.replace(p.link2.cylinder, load_holding="counterbalance"))))
    c = cyl[0]
    rng = np.random.default_rng(0)
    for _ in range(200):
        ps, p1, p2 = rng.uniform(1e5, 230e5, 3)
        xv = rng.uniform(-1.0, 1.0)
        qa, qb, qs, qt = hy.valve_flows(c, ps, 1e5, p1, p2, xv)
        assert qs - qt == pytest.approx(qa - qb, rel=1e-12, abs=1e-18)
    # supply gone (ps = tank), chamber A loaded at 60 bar, pilot (B) at 5 bar: closed
    assert 60e5 + c["psi_cb"] * 5e5 < c["p_cb"]
    qa, qb, _, _ = hy.valve_flows(c, 1e5, 1e5, 60e5, 5e5, 0.0)
    assert qa == 0.0  # nothing leaves A
    assert qb > 0.0  # B's valve is piloted open by A's 60 bar: its oil leaves
    # oil into A passes: supply above the chamber, spool open P -> A
    qa_in = hy.valve_flows(c, 150e5, 1e5, 20e5, 5e5, 0.5)[0]
    assert qa_in > 0.0
