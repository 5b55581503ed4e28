"""``smcspo simulate --safety``: the offline simulator under the runtime's safety layer,
in simulated time (no wall clock), writing the run as ``simulate`` does plus its
events; a NaN measurement and a soft limit stop it exactly as they stop the
simulated-time runtime (:class:`smcspo.runtime.system.System`)."""

import json

import numpy as np
import pandas as pd
import pytest

import smcspo
from smcspo.cli import main
from smcspo.config import load_scenario
from smcspo.runtime.safety import SafetyLimits
from smcspo.runtime.system import Injection, System, simulate_safely
from smcspo.units import DEG

DURATION_S = 0.5
NAN_AT_S = 0.3


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("examples/free-motion", overrides={"duration_s": DURATION_S})


def stop_event(events):
    stops = [e for e in events if e["event"] == "state" and e["to"] == "protective_stop"
             and e["side"] == "slave"]
    assert stops, events
    return stops[0]


def test_simulate_safety_writes_the_run_and_stops_on_a_nan_measurement(scenario, tmp_path):
    out = tmp_path / "run"
    code = main(["simulate", "examples/free-motion", "--set", f"duration_s={DURATION_S}",
                 "--safety", "--inject", f"nan-measurement@{NAN_AT_S}", "--no-figures",
                 "--out", str(out)])
    assert code == 0
    df = pd.read_parquet(out / "log.parquet")
    ref = smcspo.simulate(scenario.model_copy(update={"duration_s": 0.01})).to_pandas()
    assert list(df.columns) == list(ref.columns) and len(df) == round(DURATION_S * 1000)
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    stop = stop_event(events)
    assert stop["reason"] == "measurement not finite"
    dt = scenario.dt_s
    assert NAN_AT_S <= stop["t"] <= NAN_AT_S + SafetyLimits().watchdog_s + 2 * dt
    # the simulated-time runtime, run period by period, stops at the same period
    s = System(scenario)
    s.restart([Injection("nan-measurement", NAN_AT_S)])
    s.run(DURATION_S)
    assert s.sguard.stop_reason == "measurement not finite"
    assert s.sguard.stopped_at == pytest.approx(stop["t"], abs=1e-6)
    logged = s.result().to_pandas()
    np.testing.assert_array_equal(logged.filter(like="theta_s").to_numpy(),
                                  df.filter(like="theta_s").to_numpy())


def test_a_soft_limit_holds_the_offline_run_as_the_runtime(scenario):
    # a soft limit at 1 deg on the end effector, which the operator moves on to 81 deg
    # (past 2 deg by 4 s): the slave's reference is clipped to the limit and slowed in
    # the deceleration zone while the master goes on; the slave stays near the limit
    # (it would follow the master without it), or, past limit + margin, is stopped;
    # the offline run and the simulated-time system end alike
    sc = scenario.model_copy(update={"duration_s": 4.0})
    soft = 1.0
    lim = SafetyLimits.for_scenario(sc, soft_hi=np.array([np.inf, np.inf, soft * DEG]),
                                    decel_zone=np.full(3, 0.5 * DEG))
    res, offline = simulate_safely(sc, limits=lim)
    s = System(sc, limits=lim)
    s.run(sc.duration_s)
    assert offline.state_names() == s.state_names()
    assert offline.sguard.stop_reason == s.sguard.stop_reason
    np.testing.assert_array_equal(res.log, s.log)
    theta_m, theta_s = np.degrees(res.log[:, 0, 2]), np.degrees(res.log[:, 1, 2])
    assert theta_m.max() > 2.0 * soft
    if offline.sguard.stop_reason:
        assert offline.sguard.stop_reason == "beyond a soft limit"
    else:
        # held: within a tenth of a degree of the limit, well short of the master
        assert theta_s.max() <= soft + 0.1
        assert theta_m[-1] - theta_s[-1] > 0.5 * soft


def test_inject_needs_a_known_fault(tmp_path):
    assert main(["simulate", "examples/free-motion", "--inject", "explode@1",
                 "--out", str(tmp_path / "x")]) == 2
