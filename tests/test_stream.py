"""Long runs: the log streamed to disk in chunks equals the log in memory, the summary
accumulated chunk by chunk equals the summary of the whole log, and runs that cannot
fit are refused before anything is allocated (bounded forms: a small chunk forced on a
short run, never an hour-long run)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import smcspo
from smcspo.errors import ScenarioError
from smcspo.io import write_run
from smcspo.sim import engine
from smcspo.sim.stream import check_disk, stream_run

HYDRAULIC = {"slave.model": "hydraulic", "mismatch.slave_inertia": 1.0,
             "mismatch.slave_damping": 1.0}
NOISY = {"sensors.noise_std_deg": 0.01, "sensors.resolution_deg": 0.001}


def _both(tmp_path, name, overrides, chunk):
    sc = smcspo.load_scenario(name, overrides=overrides)
    streamed = stream_run(sc, tmp_path / "s", chunk_periods=chunk, figures=False, csv=True)
    result = smcspo.simulate(sc)
    write_run(result, tmp_path / "m", csv=True, figures=False)
    return sc, streamed, result


def _same_summary(a: dict, b: dict) -> None:
    a, b = dict(a), dict(b)
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b


@pytest.mark.parametrize("name, overrides, chunk", [
    # noise, contact: the two paths run different copies of the contact RK4, which must
    # round the same (docs/performance.md, "Deterministic logs")
    ("paper/end-effector-contact", {**NOISY, "duration_s": 14.0}, 997),
    ("paper/link2-contact", {**HYDRAULIC, "duration_s": 3.0}, 256),       # hydraulic slave
    ("examples/free-motion", {"duration_s": 5.0, "mismatch.slave_damping": 0.3, **NOISY},
     50),                                                                 # diverges mid-chunk
])
def test_streamed_log_and_summary_equal_the_runs_in_memory(tmp_path, name, overrides, chunk):
    sc, streamed, result = _both(tmp_path, name, overrides, chunk)
    assert streamed.periods == result.time.size > chunk
    got = pd.read_parquet(tmp_path / "s" / "log.parquet")
    ref = result.to_pandas()
    assert list(got.columns) == list(ref.columns)
    differ = {c: (int((got[c] != ref[c]).sum()), float((got[c] - ref[c]).abs().max()))
              for c in ref.columns if not got[c].equals(ref[c])}
    assert not differ, f"streamed != in memory: column -> (rows, largest difference) {differ}"
    pd.testing.assert_frame_equal(got, ref, check_exact=True)
    assert (tmp_path / "s" / "log.csv").read_text() == (tmp_path / "m" / "log.csv").read_text()
    _same_summary(streamed.summary, result.summary())
    _same_summary(json.loads((tmp_path / "s" / "summary.json").read_text()),
                  json.loads((tmp_path / "m" / "summary.json").read_text()))
    assert (streamed.divergence is None) == (result.divergence is None)
    if result.divergence is not None:
        assert streamed.divergence == result.divergence
    import pyarrow.parquet as pq

    assert pq.ParquetFile(tmp_path / "s" / "log.parquet").num_row_groups == \
        -(-streamed.periods // chunk)


def test_figures_of_a_long_run_are_drawn_from_every_sth_period(tmp_path):
    sc = smcspo.load_scenario("paper/end-effector-contact", overrides={"duration_s": 3.0})
    run = stream_run(sc, tmp_path / "s", chunk_periods=700, figure_rows=1000, figures=True)
    result = smcspo.simulate(sc)
    assert run.stride == 3
    np.testing.assert_array_equal(run.preview.log, result.log[::3])
    np.testing.assert_array_equal(run.preview.time, result.time[::3])
    assert sorted(p.name for p in (tmp_path / "s" / "figures").iterdir()) == [
        "error.png", "perturbation.png", "torques.png", "trajectories.png"]


@pytest.mark.parametrize("duration, rate, words", [
    (1e5, 1e6, "26.2 TiB"),   # the log alone: 1e11 periods x 288 B (12 signals x 3 joints)
    (1e5, 1e3, "26.8 GiB"),
])
def test_simulate_refuses_a_log_that_does_not_fit_before_allocating(monkeypatch, duration, rate,
                                                                    words):
    monkeypatch.setattr(engine, "available_memory", lambda: 16 << 30)
    sc = smcspo.load_scenario("examples/free-motion", overrides={
        "duration_s": duration, "control_rate_hz": rate, "sensors.noise_std_deg": 0.0})
    with pytest.raises(ScenarioError) as info:
        smcspo.simulate(sc)
    msg = info.value.message
    assert info.value.key == "duration_s"
    assert "duration_s" in msg and "control_rate_hz" in msg and words in msg and "16 GiB" in msg


def test_a_run_that_fits_is_not_refused():
    sc = smcspo.load_scenario("examples/free-motion", overrides={"duration_s": 1.0})
    need = sum(engine.run_bytes(sc).values())
    engine.check_memory(sc, need, what="x", available=need)
    with pytest.raises(ScenarioError):
        engine.check_memory(sc, need, what="x", available=need - 1)


def test_a_log_larger_than_the_free_disk_is_refused_before_the_run(tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(1 << 40, 0, 1 << 30))
    sc = smcspo.load_scenario("examples/free-motion", overrides={"duration_s": 8 * 3600.0})
    with pytest.raises(ScenarioError, match=r"about 8\.\d+ GiB on disk, more than the 1 GiB"):
        check_disk(sc, tmp_path)
    with pytest.raises(ScenarioError, match="on disk"):
        stream_run(sc, tmp_path / "s")
    assert not (tmp_path / "s" / "log.parquet").exists()
    check_disk(smcspo.load_scenario("examples/free-motion"), tmp_path)  # 30 s fits
