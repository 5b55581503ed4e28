"""The benchmark's agreement check: every alternative engine reproduces smcspo's
trajectories within its stated tolerance, and a deliberately wrong one is caught.
No timing is asserted here."""

from __future__ import annotations

import math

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


def test_the_hydraulic_budget_fits_a_line_and_bounds_the_rate():
    """benchmarks/hydraulic_budget.py's arithmetic on figures made up to be exact: the
    line through the RK4 kernels, the default's steps in RK4 steps, and the two rates."""
    from benchmarks.hydraulic_budget import budget, fit_steps

    # kernel = 30 ms + 20 ms per RK4 step a period
    kernels = {1: 50.0, 2: 70.0, 4: 110.0}
    a, b = fit_steps(kernels)
    assert a == pytest.approx(30.0, rel=1e-12) and b == pytest.approx(20.0, rel=1e-12)
    rows = budget(kernels, adaptive_ms=108.0, python=2.0, cores=2, target=80.0)
    assert rows["the default's world, in RK4 steps a period"] == pytest.approx(3.9)
    assert rows["budget for 80 runs/s on 2 cores: ms a run"] == 25.0
    assert rows["runs/s on 2 cores, the world as it is"] == pytest.approx(2000.0 / 110.0)
    assert rows["runs/s on 2 cores, a world that cost nothing"] == pytest.approx(2000.0 / 32.0)
    # 25 - 30 - 2 ms: the budget leaves the world nothing (-7 ms, -1.4 right-hand sides)
    assert rows["left of the budget for the world: ms a run"] == pytest.approx(-7.0)
    assert rows["that, in the slave's right-hand sides a period"] == pytest.approx(-1.4)
    with pytest.raises(ValueError, match="two step counts"):
        fit_steps({1: 50.0})


def test_the_hydraulic_budget_compares_metrics_as_documented():
    from benchmarks.hydraulic_budget import metric_difference

    def summ(err, contact=None):
        row = {"max_abs_error_deg": err, "rms_error_deg": 0.0, "free_tau_e_hat_rms_Nm": 1.0,
               "rms_tau_e_error_contact_pct": contact, "max_abs_tau_e_contact_Nm": None}
        return {"link2": dict(row), "end_effector": dict(row)}

    assert metric_difference(summ(1.0), summ(1.0)) == 0.0
    assert metric_difference(summ(1.01), summ(1.0)) == pytest.approx(0.01)
    assert metric_difference(summ(1.0, 2.2), summ(1.0, 2.0)) == pytest.approx(0.1)
    assert metric_difference(summ(1.0, None), summ(1.0, 2.0)) == float("inf")
    assert metric_difference(summ(1.0, 2.0), summ(1.0, None)) == 0.0


def test_the_hydraulic_budget_runs_in_its_bounded_form():
    """The benchmark on 2.5 s runs (the paper's motions start at 2 s), one repeat: every
    row is there and finite, and four RK4 steps a period give the metrics of the
    ``plant_tolerance = 1e-9`` reference to 1e-3, free and in contact."""
    from benchmarks.hydraulic_budget import WORLDS, measure

    rows = measure(repeats=1, duration_s=2.5, cores=2)
    assert all(math.isfinite(v) for v in rows.values())
    assert all(rows[f"{w}: kernel ms a run"] > 0.0 for w in WORLDS)
    assert rows["RK4, 4 steps a period: metrics' largest relative difference"] < 1e-3
    assert rows["RK4, 4 steps a period: the same, in contact"] < 1e-3
    assert rows["budget for 80 runs/s on 2 cores: ms a run"] == 25.0
