"""The sweeps' fast path gives the rows of single runs: a sweep row equals
``simulate(...).summary()`` of the same draw to 1e-9 (identified and hydraulic slave,
diverging draws included); the summary without a log equals the summary of the log;
re-validating the base with a run's overrides gives the scenario of a full validation,
and the same refusal; a run that varies ``[mismatch]`` alone, compiled from its base's
arrays, has the arrays of a full compile."""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path

import numpy as np
import pytest

from smcspo.config import load_scenario, validate_raw
from smcspo.config.loader import revalidate
from smcspo.errors import ScenarioError
from smcspo.experiments.hydraulic import hydraulic_overrides
from smcspo.sim.compile import (
    WORLD_RECORDS_ONLY, compile_mismatched, compile_scenario, only_mismatch,
)
from smcspo.sim.engine import simulate, simulate_summary
from smcspo.sweep import Sweep
from smcspo.sweep.worker import TAIL_COLUMNS, metric_columns

#: Agreement of a sweep row with the single run of the same draw (relative, and
#: absolute below 1).
TOL = 1e-9
#: 1 s, the base's sine torque from 0.1 s: at 1e12 N m the base leaves its range.
SHORT = {"duration_s": 1.0, "disturbances.0.start_s": 0.1}
DISTURBED = "examples/disturbance-pole-placement"


def close(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (a == b or (math.isnan(a) and math.isnan(b))
                or abs(a - b) <= TOL * max(1.0, abs(a)))
    return a == b


def assert_summaries_agree(got: dict, want: dict) -> None:
    assert set(got) == set(want)
    for key, w in want.items():
        if key == "wall_time_s":
            continue
        if isinstance(w, dict) and key != "divergence":
            for k, v in w.items():
                assert close(got[key][k], v), (key, k, got[key][k], v)
        else:
            assert got[key] == w, key


def assert_rows_are_single_runs(sw: Sweep, df) -> None:
    """Every row of ``df`` against ``simulate`` of its scenario."""
    for _, row in df.iterrows():
        overrides = dict(sw.spec.fixed)
        overrides.update({k: row[k] for k in sw.spec.vary})
        result = simulate(load_scenario(sw.spec.base, overrides=overrides))
        for col, v in metric_columns(result.summary()).items():
            assert close(float(row[col]), v), (int(row["run_id"]), col, row[col], v)
        d = result.divergence
        assert bool(row["diverged"]) == (d is not None)
        if d is not None:
            assert row["status"] == "diverged" and row["error"] == str(d)
            assert (row["divergence_time_s"], row["divergence_joint"],
                    row["divergence_signal"]) == (d.time_s, d.joint, d.signal)


def test_identified_rows_equal_single_runs_diverged_included():
    sw = Sweep({"base": DISTURBED, "runs": 2, "seed": 5, "set": SHORT, "vary": {
        "disturbances.0.amplitude_Nm": {"values": [500.0, 1e12]},
        "mismatch.slave_inertia": {"dist": "uniform", "low": 0.8, "high": 1.25},
        "mismatch.slave_damping": {"dist": "log-uniform", "low": 0.8, "high": 1.25}}},
        workers=1)
    df = sw.run()
    assert df["diverged"].sum() == 2 and (~df["diverged"]).sum() == 2
    assert list(df.columns[-len(TAIL_COLUMNS):]) == list(TAIL_COLUMNS)
    assert_rows_are_single_runs(sw, df)


def test_hydraulic_rows_equal_single_runs_diverged_included():
    sw = Sweep({"base": DISTURBED, "runs": 1, "seed": 0,
                "set": dict(SHORT, **hydraulic_overrides()), "vary": {
        "disturbances.0.amplitude_Nm": {"values": [50.0, 1e12]},
        "hydraulic.cylinder.viscous_friction_Ns_per_m": {"dist": "uniform",
                                                         "low": 500.0, "high": 2000.0}}},
        workers=1)
    df = sw.run()
    assert df["diverged"].tolist() == [False, True]
    assert np.isfinite(df["end_effector.max_p1_bar"]).all()
    assert_rows_are_single_runs(sw, df)



def test_mismatch_rows_equal_single_runs(monkeypatch):
    """Runs that differ from an earlier one in ``[mismatch]`` alone are compiled from its
    arrays (:func:`compile_mismatched`): contact (the slave's records in its RK4
    substeps), a fixed ``[set]`` beside the draws, every drawn device, a list-valued
    joint, and an obstacle's two stiffnesses (one full compile each)."""
    import smcspo.sim.compile as compile_module

    full = []
    monkeypatch.setattr(compile_module, "compile_scenario",
                        lambda sc: full.append(1) or compile_scenario(sc))
    sw = Sweep({"base": "examples/contact-link2", "runs": 2, "seed": 2,
                "set": {"duration_s": 6.5, "controller.K": 60.0}, "vary": {
        "mismatch.slave_inertia": {"dist": "uniform", "low": 0.6, "high": 1.6},
        "mismatch.slave_damping.1": {"dist": "log-uniform", "low": 0.5, "high": 2.0},
        "mismatch.master_inertia": {"values": [0.9, 1.1]},
        "environment.obstacles.0.stiffness": {"values": [2.0e4, 5.0e4]}}}, workers=1)
    df = sw.run()
    assert len(full) == 2  # the in-process sweep (workers=1): one per stiffness
    assert len(df) == 8 and (df["status"] == "ok").all()
    assert df["link2.max_abs_error_deg"].nunique() == 8  # the draws reach the runs
    assert (df["link2.rms_tau_e_error_contact_pct"] > 0.0).all()  # in contact
    assert_rows_are_single_runs(sw, df)


def test_channel_rows_equal_single_runs():
    """The identified slave with a ``[channel]`` (TDPA, loss): its log rows end with the
    channel's, and the sweep's one-row buffer is summarised as ``simulate``'s log
    (tests/test_log_layouts.py: no valve row read past it)."""
    sw = Sweep({"base": "examples/delayed-link2-contact", "runs": 3, "seed": 1,
                "set": {"duration_s": 4.0}, "vary": {
        "mismatch.slave_inertia": {"dist": "uniform", "low": 0.8, "high": 1.25}}},
        workers=1)
    df = sw.run()
    assert (df["status"] == "ok").all() and df["link2.max_abs_error_deg"].nunique() == 3
    assert_rows_are_single_runs(sw, df)


def _same_arrays(a, b, path="compiled") -> None:
    """``a`` and ``b`` (namedtuples of arrays, scalars and None) hold the same bytes."""
    if isinstance(a, tuple):
        assert type(a) is type(b) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _same_arrays(x, y, f"{path}.{getattr(a, '_fields', range(len(a)))[i]}")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), path
    else:
        assert a == b, path


@pytest.mark.parametrize("name", ["paper/end-effector", "examples/delayed-link2-contact"])
def test_compile_mismatched_equals_a_full_compile(name):
    """Every ``[mismatch]`` key, alone and together, on a base with a channel or without:
    the arrays of :func:`compile_scenario`, bit for bit."""
    base = load_scenario(name)
    compiled = compile_scenario(base)
    keys = [f"mismatch.{k}" for k in base.mismatch.model_dump()]
    for overrides in [{k: 1.3} for k in keys] + [{f"{k}.1": 0.7 for k in keys}]:
        assert only_mismatch(overrides)
        sc = revalidate(base, overrides)
        _same_arrays(compile_mismatched(compiled, sc), compile_scenario(sc))
    assert not only_mismatch({"mismatch.slave_inertia": 1.0, "duration_s": 2.0})


def test_only_the_world_records_read_the_mismatch():
    """:func:`compile_mismatched` remakes the world's joint records alone: it holds
    while ``world_params`` is the only code a run's compile, kernels and summary go
    through that reads a :data:`WORLD_RECORDS_ONLY` section (the callers that plan runs
    and report them, ``experiments`` and ``tune``, are not such code). A new reader must
    be made known there."""
    import inspect

    from smcspo.world.compile import world_params

    src = Path(__file__).resolve().parents[1] / "src" / "smcspo"
    run_code = [p for d in ("sim", "world", "control", "analysis", "sweep", "models")
                for p in (src / d).rglob("*.py")] + [src / "hydraulic_params.py"]
    readers = []
    for section in WORLD_RECORDS_ONLY:
        pattern = re.compile(rf"\.{section}\b|\[[\"']{section}[\"']\]")
        for path in run_code:
            for line in path.read_text().splitlines():
                if pattern.search(line.split("#", 1)[0]):
                    readers.append((path.relative_to(src).as_posix(), line.strip()))
    assert readers == [("world/compile.py", "mm = sc.mismatch")], readers
    assert "mm = sc.mismatch" in inspect.getsource(world_params)


@pytest.mark.parametrize("name", ["paper/end-effector-contact", "examples/contact-link2"])
def test_summary_without_log_equals_summary_of_log(name):
    # contact, end stops and the limit-cycle judgement of the final window
    sc = load_scenario(name, overrides={"duration_s": 6.0})
    assert_summaries_agree(simulate_summary(sc), simulate(sc).summary())
    # the caller's operator_still is the one the summary would compute
    still = simulate_summary(sc, operator_still=False)
    assert all(still[j]["limit_cycle"] in (None, False) for j in ("base", "link2"))


def test_diverged_summary_keeps_the_periods_simulate_keeps():
    sc = load_scenario(DISTURBED, overrides=dict(SHORT, **{"disturbances.0.amplitude_Nm": 1e12}))
    result = simulate(sc)
    got = simulate_summary(sc)
    assert result.divergence is not None and got["diverged"]
    assert got["simulated_s"] == result.summary()["simulated_s"]
    assert_summaries_agree(got, result.summary())


OVERRIDES = [
    {"mismatch.slave_inertia": 1.2, "mismatch.slave_damping.2": 0.9},
    {"observer.slave.lambda_d": 30.0, "controller.K": 50.0},  # the observer's other form
    {"environment.obstacles.0.stiffness": 2.0e4, "duration_s": 2.0},
    dict(hydraulic_overrides(), **{"hydraulic.cylinder.viscous_friction_Ns_per_m": [800.0, 900.0]}),
    # inside sections alone: validated section by section (_revalidate_sections)
    {"impedance.force_scale": [0.5, 0.6, 0.7], "controller.boundary": 0.2},
    {"slave.model": "hydraulic", "mismatch.slave_inertia": 1.0, "mismatch.slave_damping": 1.0,
     "environment.obstacles.0.stiffness": 3.0e4},
]


@pytest.mark.parametrize("overrides", OVERRIDES)
def test_revalidate_equals_full_validation(overrides):
    base = load_scenario("paper/end-effector-contact")
    before = copy.deepcopy(base.raw)
    got = revalidate(base, overrides)
    want = validate_raw(base.raw, file=base.source_file, overrides=overrides)
    assert got == want and got.raw == want.raw
    assert base.raw == before  # the base is shared, never changed


def test_revalidate_validates_only_the_overridden_sections(monkeypatch):
    """Overrides inside sections (a sweep's ``[mismatch]``, a tuning's gains) validate
    those sections alone, not the whole schema; a top-level value validates it whole.
    Both give the full validation's scenario."""
    from smcspo.config.scenario import Scenario

    base = load_scenario("paper/end-effector")
    whole = []
    real = Scenario.model_validate
    monkeypatch.setattr(Scenario, "model_validate",
                        classmethod(lambda cls, *a, **k: whole.append(1) or real(*a, **k)))
    for overrides, schema in (({"mismatch.slave_inertia": [1.3, 1.0, 0.9]}, 0),
                              ({"observer.master.lambda_d": 25.0, "controller.K": 80.0}, 0),
                              ({"duration_s": 2.0}, 1)):
        whole.clear()
        got = revalidate(base, overrides)
        assert len(whole) == schema, overrides
        assert got == validate_raw(base.raw, file=base.source_file, overrides=overrides)


def test_revalidate_derives_anew_what_depends_on_an_overridden_section():
    """The 4-channel coupling bandwidth is derived from the master observer's
    (``Scenario.derived_from``): a kept ``[impedance]`` would keep the base's."""
    base = load_scenario("paper/end-effector", overrides={"impedance.architecture": "4-channel"})
    overrides = {"observer.master.lambda_d": 25.0}
    got = revalidate(base, overrides)
    want = validate_raw(base.raw, file=base.source_file, overrides=overrides)
    assert got == want
    assert got.impedance.coupling_bandwidth != base.impedance.coupling_bandwidth


def test_revalidate_refuses_as_full_validation():
    base = load_scenario("paper/end-effector")
    for bad in ({"mismatch.slave_inertia": -1.0}, {"mismatch.nope": 1.0},
                {"environment.obstacles.5.stiffness": 1.0}):
        with pytest.raises(ScenarioError) as full:
            validate_raw(base.raw, file=base.source_file, overrides=bad)
        with pytest.raises(ScenarioError) as fast:
            revalidate(base, bad)
        assert str(fast.value) == str(full.value)


def _blas_threads() -> list[int]:
    """The thread counts of this process's BLAS libraries (run in a pool's worker)."""
    from threadpoolctl import threadpool_info

    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_pool_workers_keep_blas_to_one_thread():
    """A sweep worker keeps every BLAS library it has to one thread (idle OpenBLAS threads
    spin and take a core from the other workers), whatever the parent process uses."""
    import os
    from concurrent.futures import ProcessPoolExecutor

    from smcspo.sweep.worker import warm_up

    with ProcessPoolExecutor(max_workers=1, initializer=warm_up,
                             initargs=(os.getpid(),)) as pool:
        counts = pool.submit(_blas_threads).result()
    assert counts and all(n == 1 for n in counts)
