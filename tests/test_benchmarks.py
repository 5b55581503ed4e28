"""The benchmark's agreement check: every alternative engine reproduces smcspo's
trajectories within its stated tolerance, and a deliberately wrong one is caught.
No timing is asserted here."""

from __future__ import annotations

import pytest

import smcspo
from smcspo.sim.compile import compile_scenario

from benchmarks import engines
from benchmarks.agreement import SAME_DISCRETISATION, TOLERANCES, check_agreement, reference_log
from benchmarks.engines import ENGINES, problem_from_compiled

N_STEPS = 300  # 0.3 s: the end effector is moving fast, the 2nd link is in contact
SHORT = {
    "duration_s": 0.3,
    "operator.moves.0.times_s": [0.0, 0.3],
    "operator.moves.0.angles_deg": [0.0, 20.0],
    # the paper's sensor model: quantised, noisy measurements
    "sensors.noise_std_deg": 0.009,
    "sensors.resolution_deg": 0.00275,
}


def scenario(kind: str, reference: str = "direct"):
    ov = dict(SHORT)
    ov["controller.kind"] = kind
    ov["controller.pid.bandwidth"] = 13.0
    ov["controller.reference"] = reference
    return smcspo.load_scenario("examples/free-motion", overrides=ov)


def contact_scenario():
    return smcspo.load_scenario("examples/contact-link2", overrides={
        "duration_s": 0.3, "environment.obstacles.0.position_deg": 20.05,
        "operator.moves.0.times_s": [0.0, 0.3], "operator.moves.0.angles_deg": [20.0, 21.0]})


CASES = {"smcspo": lambda: scenario("smcspo"), "pid": lambda: scenario("pid"),
         "smcspo-filtered": lambda: scenario("smcspo", "filtered"), "contact": contact_scenario}


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    sc = CASES[request.param]()
    result = smcspo.simulate(sc)
    assert result.divergence is None
    c = compile_scenario(sc)
    return c, reference_log(result, N_STEPS)


@pytest.mark.parametrize("engine", list(ENGINES))
def test_alternatives_agree_with_smcspo(case, engine):
    c, ref = case
    log = ENGINES[engine](problem_from_compiled(c), N_STEPS)
    agr = check_agreement(ref, log, TOLERANCES[engine])
    assert agr.ok, str(agr)


def test_contact_case_touches_the_obstacle():
    result = smcspo.simulate(contact_scenario())
    assert abs(result.signal("tau_e", "link2")).max() > 10.0


@pytest.mark.parametrize("engine", ["python", "scipy"])
@pytest.mark.parametrize("alter", [{"B_s_true": 1.1}, {"J_m_true": 0.9}, {"alpha3_s": 1.05}])
def test_a_wrong_alternative_fails_the_check(case, engine, alter):
    c, ref = case
    log = ENGINES[engine](problem_from_compiled(c, **alter), N_STEPS)
    agr = check_agreement(ref, log, TOLERANCES[engine])
    assert not agr.ok, f"{engine} with {alter} passed: {agr}"


def spo_rk4_held(args, xh, y, u, dt):
    """The observer step smcspo used before ca8b2dc: one RK4 step with ``y`` held."""
    f = engines.spo_f
    a = f(*args, *xh, y, u)
    b = f(*args, *[v + 0.5 * dt * d for v, d in zip(xh, a)], y, u)
    c = f(*args, *[v + 0.5 * dt * d for v, d in zip(xh, b)], y, u)
    d = f(*args, *[v + dt * k for v, k in zip(xh, c)], y, u)
    return [v + dt / 6.0 * (p + 2 * q + 2 * r + s) for v, p, q, r, s in zip(xh, a, b, c, d)]


@pytest.mark.parametrize("engine", ["python", "scipy"])
def test_an_alternative_with_the_former_observer_step_fails_the_check(case, engine, monkeypatch):
    c, ref = case
    monkeypatch.setattr(engines, "spo_step", spo_rk4_held)
    log = ENGINES[engine](problem_from_compiled(c), N_STEPS)
    agr = check_agreement(ref, log, TOLERANCES[engine])
    assert not agr.ok, f"{engine} with the RK4 observer passed: {agr}"


def test_check_refuses_short_or_nonfinite_logs(case):
    _, ref = case
    assert not check_agreement(ref, ref[:-1], SAME_DISCRETISATION).ok
    bad = ref.copy()
    bad[5, 0, 0] = float("nan")
    assert not check_agreement(ref, bad, SAME_DISCRETISATION).ok
    assert check_agreement(ref, ref.copy(), SAME_DISCRETISATION).ok


def test_runs_in_lanes_do_the_arithmetic_of_runs_one_after_another():
    """benchmarks/lanes.py's bounded form: every shape and error model ends each run in
    the very state the run-after-run loop reaches (the same operations in the same
    order), on lane counts that do and do not fill a SIMD register."""
    from benchmarks.lanes import measure

    rows = measure(lanes=(3, 8), periods=400, repeats=1)
    assert {(r["lanes"], r["error_model"], r["shape"]) for r in rows} == {
        (L, em, s) for L in (3, 8) for em in ("python", "numpy")
        for s in ("sequential", "lanes", "lanes, records")}
    assert all(r["max_abs_diff"] == 0.0 for r in rows)
    # the runs went somewhere: the joints follow their references (0.02 rad at 0.4 s)
    assert all(1e-3 < r["max_abs_state"] < 1e3 for r in rows)


def test_a_sweep_pair_whose_long_sweep_was_not_longer_gives_no_rate(monkeypatch, capsys):
    """``sweep_marginal`` leaves out a pair whose long sweep took no longer than its
    short one (a compile or the machine's load in the short one), says so, and gives
    NaN if no pair is left, where it used to print a rate of about 1e12 runs/s; the
    side-by-side table takes the median of the finite rounds."""
    import math

    import smcspo.sweep
    from benchmarks import sweep_rate
    from benchmarks.compare_revisions import _median

    walls = iter([3.0, 2.0, 1.0, 10.0])  # pair 1: long 2 s after short 3 s; pair 2: 1 s, 10 s
    clock = [0.0]

    class FakeSweep:
        def __init__(self, spec):
            pass

        def run(self):
            clock[0] += next(walls)

    monkeypatch.setattr(smcspo.sweep, "Sweep", FakeSweep)
    monkeypatch.setattr(sweep_rate.time, "perf_counter", lambda: clock[0])
    rate = sweep_rate.sweep_marginal({}, 400, 4000, repeats=2)
    assert rate == pytest.approx(3600 / 9.0)
    assert "no rate from this pair" in capsys.readouterr().err
    walls = iter([3.0, 2.0])
    assert math.isnan(sweep_rate.sweep_marginal({}, 400, 4000, repeats=1))
    assert _median([math.nan, 500.0, 700.0]) == 600.0 and math.isnan(_median([math.nan]))
