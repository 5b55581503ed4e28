"""``delay_max_s`` of ``smcspo compare`` (issue 13): the batched search is the serial
bisection, the table takes the right search, and compare's margin is that of
``smcspo delay-margin`` on the same press."""

from __future__ import annotations

import math

import pytest

from smcspo.analysis.delay import bisect_batch, bisect_periods, delay_margin, press_run
from smcspo.errors import ScenarioError
from smcspo.experiments.compare import (
    METHODS, PASSIVITY, TARGET_SETTINGS_SCENARIO, DelaySearch, DelaySpec, Runner,
    delay_columns, delay_max_by_row, method_overrides, plan_jobs,
)

#: Known stable(n) functions: a threshold, one with an unstable band that a bare
#: bisection steps over, always stable, never stable, stable only at 0.
KNOWN = {
    "threshold": lambda n: n <= 137,
    "band": lambda n: n < 150 or 250 <= n < 430,
    "always": lambda n: True,
    "never": lambda n: False,
    "only0": lambda n: n == 0,
}


@pytest.mark.parametrize("scan, grid", [(None, ()), (50, ()), (50, tuple(range(0, 501, 50))),
                                        (7, (0, 3, 500))])
@pytest.mark.parametrize("resolution", [1, 10])
def test_bisect_batch_is_the_serial_bisection(scan, grid, resolution):
    asked = []

    def stable_many(pairs):
        asked.extend(pairs)
        return {(k, n): KNOWN[k](n) for k, n in pairs}

    got = bisect_batch(list(KNOWN), stable_many, 500, resolution, scan, grid)
    for k, f in KNOWN.items():
        assert got[k] == bisect_periods(f, 500, resolution, scan)
    assert len(asked) == len(set(asked))  # no delay run twice
    a, b = got["threshold"]
    assert a <= 137 < b and b - a <= resolution  # brackets the known case
    assert got["never"] == (None, 0) and got["always"] == (500, None)
    if scan:
        assert got["band"][0] < 150  # the scan stops at the band, below 429


def test_delay_max_by_row_takes_the_bare_search():
    """``compare.csv``'s column: no passivity, nothing lost; 0 where unstable with no
    delay, the largest delay tried where every one was stable."""
    margins = {
        DelaySearch("smcspo", "link2", "none"): (0.004, 0.005),
        DelaySearch("smcspo", "link2", "tdpa"): (0.2, 0.205),
        DelaySearch("smcspo", "link2", "tdpa", 0.1): (0.17, 0.175),
        DelaySearch("smcspo", "link2", "none", 0.0, TARGET_SETTINGS_SCENARIO): (0.3, 0.31),
        DelaySearch("smcspo", "end_effector", "none"): (None, 0.0),
        DelaySearch("pid", "link2", "none"): (0.5, None),
        DelaySearch("pid", "end_effector", "wave"): (0.3, 0.31),
    }
    assert delay_max_by_row(margins) == {("smcspo", "link2"): 0.004,
                                         ("smcspo", "end_effector"): 0.0,
                                         ("pid", "link2"): 0.5}


@pytest.mark.parametrize("kw, field", [({"duration_s": 3.0}, "delay.duration_s"),
                                       ({"scan_s": 0.0}, "delay.scan_s"),
                                       ({"max_delay_s": math.nan}, "delay.max_delay_s"),
                                       ({"grid_s": (0.0, 0.6)}, "delay.grid_s")])
def test_delay_spec_refuses_what_the_search_cannot_judge(kw, field):
    with pytest.raises(ScenarioError, match=field):
        DelaySpec(**kw)


def test_compare_margin_is_the_delay_margin_of_the_same_press():
    """SMCSPO's searches on the identified slave (the 2nd link's press on its 1e5 N m/rad
    object, to 10 ms, scan 5 ms, bracket 1 ms), run in this process: the bare search is
    ``delay_margin``'s bracket on the same press, its ends' runs say stable and unstable,
    and the searches with passivity and loss are brackets too."""
    spec = DelaySpec(max_delay_s=0.01, scan_s=0.005, resolution_s=0.001)
    smcspo = [m for m in METHODS if m.key == "smcspo"]
    bases = {j.key[1]: j.base for j in plan_jobs(smcspo, "identified",
                                                 experiments=["exp2", "exp4"])}
    with Runner(1, progress=lambda s: None) as runner:
        margins, rows = delay_columns(smcspo, bases, spec=spec,
                                      run=lambda js: runner.run(js, press_run))
    target = TARGET_SETTINGS_SCENARIO
    assert {(k.joint, k.passivity, k.loss, k.settings) for k in margins} == (
        {(j, p, 0.0, "") for j in ("link2", "end_effector") for p in PASSIVITY}
        | {(j, "tdpa", 0.1, s) for j in ("link2", "end_effector") for s in ("", target)})
    # the target's settings are applied: the 2nd link's TDPA press with 10 % loss cycles
    # within 10 ms as it is, and holds every delay tried with the example's settings
    assert margins[DelaySearch("smcspo", "link2", "tdpa", 0.1)][1] is not None
    assert margins[DelaySearch("smcspo", "link2", "tdpa", 0.1, target)] == (0.01, None)
    bare = delay_margin(bases["exp4"], "link2", max_delay_s=spec.max_delay_s,
                        overrides=method_overrides(smcspo[0], bases["exp4"]),
                        resolution_s=spec.resolution_s, scan_s=spec.scan_s)
    assert margins[DelaySearch("smcspo", "link2", "none")] == (bare.delay_max_s,
                                                               bare.unstable_s)
    for k, (a, b) in margins.items():
        verdict = {r["delay_s"]: r["stable"] for (kk, _), r in rows.items() if kk == k}
        assert set(verdict) >= {0.0, 0.005, 0.01}  # the grid, run whole for the figures
        if a is not None:
            assert verdict[a]
        if b is not None:
            assert not verdict[b] and b - (a or 0.0) <= spec.resolution_s + 1e-12
        for (kk, _), r in rows.items():
            if kk == k:
                assert math.isfinite(r["max_abs_error_deg"])
