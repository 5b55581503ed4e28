"""Sweeps: expansion, seeded draws, resume after an interruption, divergent and invalid
runs recorded, Dask path = local path, bad sweep files refused with file and key."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from smcspo.cli import main
from smcspo.errors import ScenarioError
from smcspo.sweep import Sweep, spec_from_dict
from smcspo.sweep.spec import Grid, Random, grid_points, list_builtin_sweeps, load_spec

#: A 1 s run with a 20 deg end-effector move: every test sim is short.
SHORT = {
    "duration_s": 1.0,
    "operator.moves.0.times_s": [0.0, 0.1, 0.5, 0.9, 1.0],
    "operator.moves.0.angles_deg": [0.0, 0.0, 20.0, 0.0, 0.0],
}
BASE = "examples/free-motion"


def sweep_dict(**kw):
    d = {"base": BASE, "runs": 3, "seed": 7, "set": dict(SHORT), "vary": {
        "mismatch.slave_inertia": {"dist": "uniform", "low": 0.8, "high": 1.25},
        "mismatch.slave_damping": {"values": [0.9, 1.1]},
    }}
    d.update(kw)
    return d


# ------------------------------------------------------------------- expansion


def test_grid_sizes_and_order():
    vary = {"a.x": {"values": [1, 2]}, "b.y": {"values": [10.0, 20.0, 30.0]}}
    pure = spec_from_dict({"base": BASE, "runs": 50, "vary": vary})
    assert pure.n_runs == 6  # a pure grid ignores runs
    assert [pure.run_values(i) for i in range(6)] == list(grid_points(pure))
    assert pure.run_values(1) == {"a.x": 1, "b.y": 20.0}  # last field fastest
    both = spec_from_dict({"base": BASE, "runs": 4, "vary": {
        **vary, "c.z": {"dist": "normal", "mean": 1.0, "std": 0.1}}})
    assert both.n_runs == 24  # every grid point gets `runs` draws
    points = {(v["a.x"], v["b.y"]) for _, v in both.expand()}
    assert len(points) == 6
    rand = spec_from_dict({"base": BASE, "runs": 5, "vary": {
        "c.z": {"dist": "log-uniform", "low": 0.5, "high": 2.0}}})
    assert rand.n_runs == 5 and rand.n_grid == 1


def test_seeded_draws_reproducible_and_stable():
    a = spec_from_dict(sweep_dict(runs=20))
    b = spec_from_dict(sweep_dict(runs=20))
    assert a.expand() == b.expand()
    other = spec_from_dict(sweep_dict(runs=20, seed=8))
    assert a.expand() != other.expand()
    # a run's draws depend on (seed, run_id) only, not on how many runs there are
    only_random = {"mismatch.slave_inertia": {"dist": "uniform", "low": 0.8, "high": 1.25}}
    small = spec_from_dict({**sweep_dict(runs=20), "vary": only_random})
    big = spec_from_dict({**sweep_dict(runs=40), "vary": only_random})
    assert [big.run_values(i) for i in range(20)] == [small.run_values(i) for i in range(20)]


def test_distributions_stay_in_range():
    s = spec_from_dict({"base": BASE, "runs": 2000, "vary": {
        "u": {"dist": "uniform", "low": 0.5, "high": 2.0},
        "l": {"dist": "log-uniform", "low": 0.5, "high": 2.0},
        "n": {"dist": "normal", "mean": 3.0, "std": 0.5}}})
    v = pd.DataFrame([s.run_values(i) for i in range(s.n_runs)])
    assert v["u"].between(0.5, 2.0).all() and v["l"].between(0.5, 2.0).all()
    # log-uniform: log is uniform, so the median is the geometric mean 1.0
    assert abs(np.median(np.log(v["l"]))) < 0.05
    assert abs(v["n"].mean() - 3.0) < 0.05 and abs(v["n"].std() - 0.5) < 0.05


def test_builtin_sweeps_parse_and_check():
    assert "robustness-smcspo-vs-pid" in list_builtin_sweeps()
    for name in list_builtin_sweeps():
        spec = load_spec(name)
        Sweep(spec)  # the base and every grid point validate
    rob = load_spec("robustness-smcspo-vs-pid")
    assert rob.n_runs == 2 * 7 * 7
    assert isinstance(rob.vary["controller.kind"], Grid)


# ---------------------------------------------------------------------- running


def test_rows_columns_and_metrics(tmp_path):
    df = Sweep(sweep_dict(), out=tmp_path, workers=1).run()
    assert list(df["run_id"]) == list(range(6))
    assert list(df.columns[:3]) == ["run_id", "mismatch.slave_inertia", "mismatch.slave_damping"]
    assert "end_effector.max_abs_error_deg" in df and "diverged" in df
    assert (df["end_effector.max_abs_error_deg"] > 0).all()
    assert not df["diverged"].any()
    on_disk = pd.read_parquet(tmp_path / "runs.parquet")
    pd.testing.assert_frame_equal(on_disk, df)
    summary = json.loads((tmp_path / "summary.json").read_text())
    m = summary["metrics"]["end_effector.max_abs_error_deg"]
    assert m["median"] <= m["p95"] <= m["worst"]
    assert summary["diverged_fraction"] == 0.0
    assert (tmp_path / "figures" / "histograms.png").is_file()
    assert (tmp_path / "figures" / "vs_mismatch.slave_inertia.png").is_file()


def test_resume_after_interruption_gives_identical_table(tmp_path):
    spec = sweep_dict(runs=4, chunk_size=2)  # 8 runs in 4 chunks
    full = Sweep(spec, out=tmp_path / "full", workers=1).run()

    out = tmp_path / "cut"
    calls = []

    def stop_after_two(rows):
        calls.append([r["run_id"] for r in rows])
        if len(calls) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Sweep(spec, out=out, workers=2).run(on_chunk=stop_after_two)
    parts = sorted((out / "parts").glob("part-*.parquet"))
    assert len(parts) == 2 and not (out / "runs.parquet").exists()
    # a part being written when the process died: a temporary file, never read
    (out / "parts" / ".part-000000006-2.parquet.x.part").write_bytes(b"garbage")

    seen = []
    resumed = Sweep(spec, out=out, workers=2).run(on_chunk=lambda rows: seen.extend(
        r["run_id"] for r in rows))
    done_before = {i for c in calls for i in c}
    assert sorted(seen) == sorted(set(range(8)) - done_before)  # nothing redone, nothing lost
    pd.testing.assert_frame_equal(resumed, full)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), full)
    # a completed sweep run again does nothing and returns the same table
    again = Sweep(spec, out=out, workers=1).run(on_chunk=lambda rows: pytest.fail("reran"))
    pd.testing.assert_frame_equal(again, full)


def test_resume_refuses_a_different_sweep(tmp_path):
    Sweep(sweep_dict(runs=1), out=tmp_path, workers=1).run()
    with pytest.raises(ScenarioError, match="different sweep"):
        Sweep(sweep_dict(runs=1, seed=99), out=tmp_path, workers=1).run()


def test_divergent_and_invalid_runs_are_recorded(tmp_path):
    spec = {"base": "examples/disturbance-pole-placement", "runs": 4, "seed": 3,
            "set": dict(SHORT, **{"disturbances.0.start_s": 0.1}), "vary": {
        # the base's sine torque at 1e12 N m: the joint leaves its range within 0.5 s
        "disturbances.0.amplitude_Nm": {"values": [500.0, 1e12]},
        # draws around 0 are refused by the scenario (inertia must be > 0)
        "mismatch.slave_inertia": {"dist": "normal", "mean": 0.3, "std": 0.4}}}
    sw = Sweep(spec, out=tmp_path, workers=1)
    values = [sw.spec.run_values(i)["mismatch.slave_inertia"] for i in range(8)]
    assert any(v <= 0 for v in values) and any(v > 0 for v in values)
    df = sw.run()
    assert len(df) == 8
    bad = df["mismatch.slave_inertia"] <= 0
    assert (df.loc[bad, "status"] == "invalid").all()
    assert df.loc[bad, "error"].str.contains("mismatch.slave_inertia").all()
    assert df.loc[bad, "end_effector.max_abs_error_deg"].isna().all()
    div = ~bad & (df["disturbances.0.amplitude_Nm"] == 1e12)
    assert div.any() and df.loc[div, "diverged"].all()
    assert (df.loc[div, "status"] == "diverged").all()
    assert (df.loc[div, "divergence_time_s"] < 1.0).all()
    assert not df.loc[~bad & ~div, "diverged"].any()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["n_diverged"] == int(div.sum())
    assert math.isclose(summary["diverged_fraction"], div.sum() / 8)
    assert summary["n_invalid"] == int(bad.sum())


def test_dask_path_gives_the_local_rows():
    distributed = pytest.importorskip("dask.distributed")
    spec = sweep_dict(runs=2, chunk_size=1)
    local = Sweep(spec, workers=1).run()
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        remote = Sweep(spec, scheduler=cluster.scheduler_address).run()
    pd.testing.assert_frame_equal(remote, local)


# ------------------------------------------------------------------- bad files


@pytest.mark.parametrize("text, key, words", [
    ('base = "examples/free-motion"\nrunz = 3\n', "runz", "allowed keys"),
    ('runs = 3\n', "base", "missing"),
    ('base = "examples/free-motion"\n[vary]\n"mismatch.slave_inertia" = { dist = "gauss", low = 1, high = 2 }\n',
     'vary."mismatch.slave_inertia".dist', "allowed: 'uniform', 'log-uniform', 'normal'"),
    ('base = "examples/free-motion"\n[vary]\n"mismatch.slave_inertia" = { dist = "uniform", low = 2, high = 1 }\n',
     'vary."mismatch.slave_inertia".high', "greater than low"),
    ('base = "examples/free-motion"\n[vary]\n"mismatch.slave_inertai" = { values = [1.0] }\n',
     'vary."mismatch.slave_inertai"', "did you mean 'slave_inertia'"),
    ('base = "examples/free-motion"\n[vary]\n"mismatch.slave_inertia" = { values = [-1.0] }\n',
     'vary."mismatch.slave_inertia"', "must be > 0"),
    ('base = "no/such-scenario"\n', "base", "built-in scenarios"),
])
def test_bad_sweep_files_name_file_and_key(tmp_path, capsys, text, key, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        Sweep(path)
    assert info.value.file == str(path) and info.value.key == key
    assert words in str(info.value)
    assert main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and key in err and "Traceback" not in err


def test_random_and_grid_field_types():
    s = spec_from_dict(sweep_dict())
    assert isinstance(s.vary["mismatch.slave_inertia"], Random)
    assert s.grid_fields == ["mismatch.slave_damping"]


def test_resume_refuses_the_same_name_with_another_base_content(tmp_path):
    """The fingerprint holds the base scenario's content: editing the base file between
    a kill and a resume is refused, and --restart starts afresh."""
    base = tmp_path / "base.toml"
    text = ('name = "b"\nduration_s = 1.0\n[[operator.moves]]\njoint = "end_effector"\n'
            'times_s = [0.0, 0.5, 1.0]\nangles_deg = [0.0, 10.0, 0.0]\n')
    base.write_text(text)
    spec = {"base": str(base), "runs": 2, "seed": 1,
            "vary": {"mismatch.slave_inertia": {"dist": "uniform", "low": 0.9, "high": 1.1}}}
    out = tmp_path / "out"
    first = Sweep(spec, out=out, workers=1).run()
    base.write_text(text.replace("10.0", "30.0"))
    with pytest.raises(ScenarioError, match="--restart"):
        Sweep(spec, out=out, workers=1).run()
    again = Sweep(spec, out=out, workers=1, restart=True).run()
    assert len(again) == 2 and not again.equals(first)


def test_rows_without_a_record_or_with_a_corrupt_one_are_refused(tmp_path):
    Sweep(sweep_dict(runs=1), out=tmp_path / "a", workers=1).run()
    (tmp_path / "a" / "sweep.json").unlink()  # another sweep's rows, adopted before
    with pytest.raises(ScenarioError, match="no sweep.json"):
        Sweep(sweep_dict(runs=1), out=tmp_path / "a", workers=1).run()
    Sweep(sweep_dict(runs=1), out=tmp_path / "b", workers=1).run()
    (tmp_path / "b" / "sweep.json").write_text("{not json")
    with pytest.raises(ScenarioError, match="not a sweep's record"):
        Sweep(sweep_dict(runs=1), out=tmp_path / "b", workers=1).run()


def test_a_corrupt_part_is_done_again(tmp_path):
    spec = sweep_dict(runs=1)
    full = Sweep(spec, workers=1).run()
    out = tmp_path / "c"
    Sweep(spec, out=out, workers=1).run()
    (out / "runs.parquet").unlink()
    (out / "parts").mkdir(exist_ok=True)
    (out / "parts" / "part-000000000-2.parquet").write_bytes(b"torn")
    again = Sweep(spec, out=out, workers=1).run()
    pd.testing.assert_frame_equal(again, full)


# ------------------------------------------------------------------- results users can read


def _robustness_table():
    """A table shaped like robustness-smcspo-vs-pid's, made up: PID diverges where the
    inertia ratio is 2; nothing is simulated."""
    from smcspo.sweep.worker import TAIL_COLUMNS

    spec = load_spec("robustness-smcspo-vs-pid")
    rows = []
    for i, v in spec.iter_runs():
        div = v["controller.kind"] == "pid" and v["mismatch.slave_inertia"] == 2.0
        err = 0.1 * v["mismatch.slave_inertia"] * (3.0 if v["controller.kind"] == "pid" else 1.0)
        rows.append({"run_id": i, **v, "end_effector.max_abs_error_deg": err,
                     "end_effector.rms_error_deg": err / 3, "end_effector.max_abs_theta_m_deg": 80.0,
                     "end_effector.rms_tau_e_error_Nm": 1.0, "end_effector.max_abs_tau_e_Nm": 5.0,
                     "diverged": div, "divergence_time_s": 1.0 if div else math.nan,
                     "divergence_joint": "end_effector" if div else "", "divergence_signal": "",
                     "status": "diverged" if div else "ok", "error": ""})
    df = pd.DataFrame(rows)
    assert set(TAIL_COLUMNS) <= set(df.columns)
    return spec, df


def test_breakdown_by_category_counts_the_diverged(capsys):
    from smcspo.sweep.cli import breakdown_lines
    from smcspo.sweep.report import breakdown

    spec, df = _robustness_table()
    by = {r["value"]: r for r in breakdown(df, spec, "controller.kind")}
    assert by["pid"]["n_runs"] == 49 and by["pid"]["n_diverged"] == 7
    assert by["smcspo"]["n_diverged"] == 0
    # the worst over the finished runs only (PID at x2 diverged: its worst is at x1.59)
    assert by["pid"]["worst"]["end_effector.max_abs_error_deg"] == pytest.approx(0.3 * 1.59)
    lines = breakdown_lines(df, spec)
    assert lines[0] == "by controller.kind:"
    assert any(line.split()[0] == "pid" and "7 diverged (14.3 %)" in line for line in lines)


def test_figures_heatmap_histograms_by_category_and_diverged_as_such(tmp_path):
    from smcspo.sweep.report import versus, write_report

    spec, df = _robustness_table()
    written = {p.name for p in write_report(df, spec, tmp_path)}
    assert {"histograms.png", "histograms_by_controller.kind.png",
            "vs_mismatch.slave_inertia.png",
            "heatmap_mismatch.slave_inertia__mismatch.slave_damping.png"} <= written
    # a diverged run is drawn on the field's axis (a rug in axes coordinates), at no
    # height of the metric: not a point pinned to the top of the data
    fig = versus(df, spec, "mismatch.slave_inertia", ["end_effector.max_abs_error_deg"])
    ax = fig.axes[0]
    rugs = [ln for ln in ax.get_lines() if (ln.get_label() or "").startswith("diverged")]
    assert len(rugs) == 1 and "7 runs, no value" in rugs[0].get_label()
    assert rugs[0].get_transform() == ax.get_xaxis_transform()
    assert sorted(set(rugs[0].get_xdata())) == [2.0]
    assert (np.asarray(rugs[0].get_ydata()) < 0.2).all()  # axes fraction, under the data


def test_heatmap_marks_the_cells_where_every_run_diverged():
    from smcspo.sweep.report import heatmap

    spec, df = _robustness_table()
    fig = heatmap(df, spec, "mismatch.slave_inertia", "mismatch.slave_damping",
                  "end_effector.max_abs_error_deg")
    # one row of panels per controller: stability region, then the worst error
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles[0].startswith("controller.kind = smcspo") and len(titles) == 4
    marks = [[t.get_text() for t in ax.texts].count("div") for ax in fig.axes if ax.get_title()]
    assert marks == [0, 0, 0, 7]  # PID, inertia x2: all 7 damping cells diverged
    share = fig.axes[0].images[0].get_array()
    assert float(np.nanmax(share)) == 0.0  # SMCSPO: stable everywhere
