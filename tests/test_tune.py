"""smcspo tune: objective combination on known numbers, feasibility, a tiny tuning end to
end that resumes after an interruption without redoing trials, best.toml read back with
--overrides reproducing the best trial's objective, bad specs refused with file, key and
allowed range."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("optuna")

from smcspo.cli import main  # noqa: E402
from smcspo.config.cli import load_overrides  # noqa: E402
from smcspo.errors import ScenarioError  # noqa: E402
from smcspo.tune import Tuner, combine, evaluate, score, spec_from_dict  # noqa: E402
from smcspo.tune.report import pareto_front  # noqa: E402
from smcspo.tune.spec import list_builtin_specs, load_spec  # noqa: E402

#: Two short scenarios (3 s): a free motion and a press of the 2nd link into an object.
TINY = {
    "scenarios": ["examples/free-motion", "examples/contact-link2"],
    "trials": 3, "seed": 3, "draws": 2, "startup_trials": 2,
    "set": {"duration_s": 3.0, "operator.moves.0.times_s": [0.0, 0.2, 1.5, 2.5, 3.0],
            "operator.moves.0.angles_deg": [20.0, 20.0, 40.0, 40.0, 20.0]},
    "mismatch": {"mismatch.slave_inertia": {"dist": "uniform", "low": 0.9, "high": 1.1}},
    "tune": {"controller.c": {"low": 8.0, "high": 20.0},
             "controller.K.1": {"low": 100.0, "high": 500.0, "scale": "log"}},
    "objective": {
        "link2.max_abs_error_deg": {"weight": 1.0, "over": "max"},
        "link2.rms_tau_e_error_contact_pct": {"weight": 0.05, "over": "p95",
                                              "scenarios": ["examples/contact-link2"]}},
}


# ------------------------------------------------------------------ objective


def test_combine_on_known_numbers():
    v = [3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0]
    assert combine(v, "max") == 9.0
    assert combine(v, "mean") == pytest.approx(31.0 / 8)
    # p95 of 1..21 by linear interpolation: rank 0.95 * 20 = 19 -> the 20th value
    assert combine(np.arange(1.0, 22.0), "p95") == pytest.approx(20.0)
    assert combine([0.0, 10.0], "p95") == pytest.approx(9.5)
    assert combine([0.0, 10.0], "p50") == pytest.approx(5.0)
    # runs without the metric (NaN) are left out, not counted as zero
    assert combine([math.nan, 2.0, 4.0], "mean") == pytest.approx(3.0)
    assert math.isnan(combine([math.nan], "max"))


def _runs(**cols):
    n = len(next(iter(cols.values())))
    base = {"scenario": ["a"] * n, "status": ["ok"] * n,
            "end_effector.end_stop_s": [0.0] * n, "end_effector.master_end_stop_s": [0.0] * n}
    base.update(cols)
    return pd.DataFrame(base)


def test_score_weights_terms_and_judges_feasibility():
    spec = spec_from_dict({**TINY, "scenarios": ["a"], "objective": {
        "end_effector.max_abs_error_deg": {"weight": 2.0, "over": "max"},
        "end_effector.rms_tau_e_error_contact_pct": {"weight": 0.5, "over": "mean"}}})
    runs = _runs(**{"end_effector.max_abs_error_deg": [0.1, 0.3, 0.2],
                    "end_effector.rms_tau_e_error_contact_pct": [4.0, 6.0, math.nan]})
    s = score(runs, spec)
    assert s.objective == pytest.approx(2.0 * 0.3 + 0.5 * 5.0)
    assert s.parts == pytest.approx({"tracking": 0.6, "force": 2.5})
    assert s.feasible and s.reasons() == ""
    # a diverged draw: infeasible, and the finished draws still give the terms
    div = runs.assign(status=["ok", "diverged", "ok"])
    s = score(div, spec)
    assert not s.feasible and s.violations["unstable"] == 1
    assert s.terms["end_effector.max_abs_error_deg"] == pytest.approx(0.2)
    assert "1 run(s) diverged" in s.reasons()
    # an end stop (of the master) makes it infeasible too
    stop = runs.assign(**{"end_effector.master_end_stop_s": [0.0, 0.0, 0.4]})
    s = score(stop, spec)
    assert not s.feasible and s.violations["end_stop"] == 1


def test_a_terms_at_most_is_a_constraint_by_how_much_it_is_exceeded():
    obj = {"end_effector.max_abs_error_deg": {"weight": 2.0, "over": "max"},
           "end_effector.rms_tau_e_error_contact_pct": {"weight": 0.5, "over": "max",
                                                        "at_most": 5.0}}
    spec = spec_from_dict({**TINY, "scenarios": ["a"], "objective": obj})
    runs = _runs(**{"end_effector.max_abs_error_deg": [0.1, 0.3],
                    "end_effector.rms_tau_e_error_contact_pct": [4.0, 6.5]})
    s = score(runs, spec)
    # the weighted sum is unchanged; the term's max, 6.5, is 1.5 above its bound
    assert s.objective == pytest.approx(2.0 * 0.3 + 0.5 * 6.5)
    assert s.violations["at_most.end_effector.rms_tau_e_error_contact_pct"] == pytest.approx(1.5)
    assert not s.feasible
    assert "end_effector.rms_tau_e_error_contact_pct above its at_most by 1.5" in s.reasons()
    ok = score(runs.assign(**{"end_effector.rms_tau_e_error_contact_pct": [4.0, 5.0]}), spec)
    assert ok.feasible and ok.violations["at_most.end_effector.rms_tau_e_error_contact_pct"] == 0
    # the bound decides feasibility, so a study with another bound is another tuning
    plain = {**obj, "end_effector.rms_tau_e_error_contact_pct": {"weight": 0.5, "over": "max"}}
    assert spec_from_dict({**TINY, "scenarios": ["a"], "objective": plain}).fingerprint() \
        != spec.fingerprint()
    with pytest.raises(ScenarioError) as exc:
        spec_from_dict({**TINY, "objective": {"link2.max_abs_error_deg": {"at_most": 0.0}}},
                       file="my.toml")
    assert exc.value.key == 'objective."link2.max_abs_error_deg".at_most'
    assert "must be > 0" in exc.value.message


def test_pareto_front_keeps_the_undominated():
    x = np.array([1.0, 2.0, 3.0, 2.5, 0.5])
    y = np.array([5.0, 2.0, 1.0, 3.0, 6.0])
    assert sorted(pareto_front(x, y).tolist()) == [0, 1, 2, 4]


# ------------------------------------------------------------------ end to end


class Stop(Exception):
    pass


def test_tiny_tuning_runs_resumes_and_best_toml_reproduces(tmp_path, capsys):
    out = tmp_path / "t"
    seen = []

    def stop_after_one(number, sc):
        seen.append(number)
        raise Stop

    with pytest.raises(Stop):
        Tuner(TINY, out=out, workers=1).run(on_trial=stop_after_one)
    first = out / "runs" / "trial-000000.parquet"
    assert seen == [0] and first.is_file()
    stamp = first.stat().st_mtime_ns
    # a trial asked but never told (in flight when the run was killed)
    import optuna

    study = optuna.load_study(study_name="tune", storage=f"sqlite:///{out / 'study.db'}")
    study.ask({"controller.c": optuna.distributions.FloatDistribution(8.0, 20.0)})
    lines = []
    s = Tuner(TINY, out=out, workers=1, progress=lines.append).run()
    assert lines[0] == "resuming: 1/3 trials already done"
    assert first.stat().st_mtime_ns == stamp  # trial 0 was not run again
    trials = pd.read_parquet(out / "trials.parquet")
    done = trials[trials["state"] == "complete"]
    assert len(done) == 3 and (trials["state"] == "fail").sum() == 1
    assert {"controller.c", "controller.K.1", "objective", "feasible"} <= set(trials.columns)
    # the summary: both objectives, the tuned values, every output written
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads(json.dumps(s))
    assert summary["best_objective"] == pytest.approx(done.loc[done["feasible"], "objective"].min())
    assert math.isfinite(summary["default_objective"])
    assert set(summary["best"]) == {"controller.c", "controller.K.1"}
    for name in ("best.toml", "report.md", "report.html", "figures/convergence.png",
                 "figures/pareto.png"):
        assert (out / name).is_file(), name
    md = (out / "report.md").read_text()
    assert "(tuned)" in md and "Table 3" in md
    # best.toml, read as --overrides, scores the best trial's objective again
    ov = load_overrides(out / "best.toml")
    assert set(ov) == set(TINY["set"]) | set(summary["best"])  # the spec's [set] too
    assert {k: ov[k] for k in summary["best"]} == summary["best"]
    spec = spec_from_dict(TINY)
    again = score(evaluate(spec, ov), spec)
    assert again.objective == pytest.approx(summary["best_objective"], rel=1e-12)
    # and simulate takes it beside --set
    code = main(["simulate", "examples/free-motion", "--overrides", str(out / "best.toml"),
                 "--set", "duration_s=0.5", "--no-figures", "--out", str(tmp_path / "sim")])
    assert code == 0
    shown = tmp_path / "shown.toml"
    assert main(["scenario", "show", "examples/free-motion", "--overrides",
                 str(out / "best.toml")]) == 0
    shown.write_text(capsys.readouterr().out)
    assert "c = " in shown.read_text()
    # a finished tuning run again does nothing more
    lines.clear()
    Tuner(TINY, out=out, workers=1, progress=lines.append).run()
    assert lines == ["resuming: 3/3 trials already done"]


def test_a_folder_of_another_tuning_is_refused(tmp_path):
    out = tmp_path / "t"
    Tuner({**TINY, "trials": 1}, out=out, workers=1).run()
    other = {**TINY, "trials": 1, "seed": 4}
    with pytest.raises(ScenarioError, match="different tuning"):
        Tuner(other, out=out, workers=1).run()
    Tuner(other, out=out, workers=1, restart=True).run()


# ------------------------------------------------------------------ bad specs


@pytest.mark.parametrize("change, key, words", [
    ({"trails": 3}, "trails", "allowed keys"),
    ({"scenarios": []}, "scenarios", "non-empty list"),
    ({"draws": 0}, "draws", "integer in 1..10,000"),
    ({"tune": {}}, "tune", "at least one field"),
    ({"tune": {"controller.c": {"low": 20.0, "high": 8.0}}}, 'tune."controller.c".high',
     "greater than low"),
    ({"tune": {"controller.c": {"low": 0.0, "high": 8.0, "scale": "log"}}},
     'tune."controller.c".low', "log\" needs low > 0"),
    ({"tune": {"controller.c": {"low": 1.0, "high": 8.0, "scale": "exp"}}},
     'tune."controller.c".scale', "'linear', 'log'"),
    ({"objective": {"link2.max_abs_error_deg": {"over": "p200"}}},
     'objective."link2.max_abs_error_deg".over', '"pNN"'),
    ({"objective": {"elbow.max_abs_error_deg": {}}}, 'objective."elbow.max_abs_error_deg"',
     "base, link2, end_effector"),
    ({"objective": {"link2.max_abs_error_deg": {"scenarios": ["paper/base"]}}},
     'objective."link2.max_abs_error_deg".scenarios', "not one of the spec's scenarios"),
    ({"mismatch": {"mismatch.slave_inertia": {"dist": "gauss"}}},
     'mismatch."mismatch.slave_inertia".dist', "'uniform', 'log-uniform', 'normal'"),
    ({"constraints": {"stability_margin": 0.5}}, "constraints.stability_margin", "must be >= 1"),
])
def test_bad_specs_are_refused_naming_file_and_key(change, key, words):
    with pytest.raises(ScenarioError) as exc:
        spec_from_dict({**TINY, **change}, file="my.toml")
    assert exc.value.file == "my.toml" and exc.value.key == key
    assert words in exc.value.message


@pytest.mark.parametrize("change, key, words", [
    # a key the scenario schema does not have
    ({"tune": {"controller.kk": {"low": 1.0, "high": 2.0}}}, 'tune."controller.kk"', "allowed keys here"),
    # a range the schema refuses at one end: the message says which end and the allowed range
    ({"tune": {"controller.c": {"low": -1.0, "high": 8.0}}}, 'tune."controller.c"', "at low = -1"),
    ({"objective": {"link2.max_abs_eror_deg": {}}}, 'objective."link2.max_abs_eror_deg"',
     "did you mean 'link2.max_abs_error_deg'"),
    ({"scenarios": ["no/such"], "objective": {"link2.max_abs_error_deg": {}}}, "scenarios",
     "built-in scenarios"),
])
def test_specs_the_scenarios_refuse_are_refused_before_running(change, key, words):
    with pytest.raises(ScenarioError) as exc:
        Tuner({**TINY, **change}, workers=1)
    assert exc.value.key == key and words in exc.value.message


def test_cli_refuses_a_bad_spec_file_cleanly(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('scenarios = ["examples/free-motion"]\n[tune]\n'
                   '"controller.c" = { low = 5.0, high = 2.0 }\n')
    assert main(["tune", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f'{bad}: tune."controller.c".high: must be greater than low' in err
    assert "Traceback" not in err
    assert main(["tune", str(tmp_path / "missing.toml")]) == 2
    assert "built-in specs: pid-identified" in capsys.readouterr().err


def test_builtin_specs_load_and_share_the_budget():
    assert set(list_builtin_specs()) >= {"smcspo-identified", "smcspo-hydraulic", "pid-identified"}
    smc, pid = load_spec("smcspo-identified"), load_spec("pid-identified")
    # the fair comparison: the same scenarios, draws, objective and budget
    for attr in ("scenarios", "trials", "seed", "draws", "mismatch", "objective"):
        assert getattr(smc, attr) == getattr(pid, attr), attr
    for name in list_builtin_specs():
        Tuner(name, workers=1)  # every key and bound is one the scenarios accept


# ------------------------------------------------------------------ --overrides


def test_override_files_are_checked_and_blamed(tmp_path, capsys):
    f = tmp_path / "ov.toml"
    f.write_text('"controller.kk" = 1.0\n')
    assert main(["simulate", "examples/free-motion", "--overrides", str(f)]) == 2
    assert f"{f}: controller.kk: " in capsys.readouterr().err
    # tables are read key by key; a value the scenario refuses names the file
    f.write_text('[controller]\nc = -3.0\n')
    assert load_overrides(f) == {"controller.c": -3.0}
    assert main(["simulate", "examples/free-motion", "--overrides", str(f),
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert f"{f}: controller.c" in err and "Traceback" not in err
    # --set wins over the file
    code = main(["simulate", "examples/free-motion", "--overrides", str(f), "--set",
                 "controller.c=13", "--set", "duration_s=0.2", "--no-figures",
                 "--out", str(tmp_path / "y")])
    assert code == 0
    assert main(["simulate", "examples/free-motion", "--overrides", str(tmp_path / "no.toml")]) == 2


def test_sweep_overrides_join_set_and_refuse_a_varied_key(tmp_path, capsys):
    from smcspo.sweep.cli import with_overrides
    from smcspo.sweep.spec import load_spec as load_sweep

    spec = load_sweep("robustness-smcspo-vs-pid")
    f = tmp_path / "ov.toml"
    f.write_text('"controller.pid.bandwidth" = 20.0\n"controller.K.2" = 30.0\n')
    got = with_overrides(spec, str(f))
    assert got.fixed["controller.pid.bandwidth"] == 20.0 and got.fixed["controller.K.2"] == 30.0
    assert got.fingerprint() != spec.fingerprint()  # a folder of the other is not resumed
    f.write_text('"mismatch.slave_inertia" = 1.5\n')
    with pytest.raises(ScenarioError, match="varies this key"):
        with_overrides(spec, str(f))



def test_fold_indices_gives_keys_that_stand_alone():
    from smcspo.tune.spec import fold_indices

    got = fold_indices({"controller.kind": "pid", "controller.pid": {"bandwidth": 13.0},
                        "controller.pid.bandwidth.0": 5.0, "controller.pid.bandwidth.2": 7.0,
                        "controller.K.1": 3.0})
    assert got == {"controller.kind": "pid", "controller.pid": {"bandwidth": [5.0, 13.0, 7.0]},
                   "controller.K.1": 3.0}
    assert fold_indices({"controller.K": [1.0, 2.0, 3.0], "controller.K.1": 9.0}) == {
        "controller.K": [1.0, 9.0, 3.0]}


def test_stability_margin_constraint_counts_joints_below_the_factor():
    from smcspo.analysis.stability import analyse
    from smcspo.config import load_scenario
    from smcspo.tune.run import margin_violations

    spec = {**TINY, "scenarios": ["examples/contact-link2"],
            "objective": {"link2.max_abs_error_deg": {}}}
    r = analyse(load_scenario("examples/contact-link2"), joints=["link2"])["link2"]
    assert r.stable and r.force_scale_max is not None
    factor = r.force_scale_max / r.force_scale  # the scenario's own margin
    assert factor > 1.0
    ok = spec_from_dict({**spec, "constraints": {"stability_margin": max(1.0, 0.5 * factor)}})
    tight = spec_from_dict({**spec, "constraints": {"stability_margin": 2.0 * factor}})
    assert margin_violations(ok, {}) == 0
    assert margin_violations(tight, {}) == 1
    assert margin_violations(spec_from_dict(spec), {}) == 0  # no margin asked: not analysed


def test_reproduce_applies_the_overrides_to_every_run(monkeypatch, tmp_path):
    import smcspo.experiments.plan as plan

    seen = []

    def fake(sc, **kw):
        seen.append(sc)
        raise Stop

    monkeypatch.setattr(plan, "simulate", fake)
    f = tmp_path / "best.toml"
    f.write_text('"controller.K.2" = 123.0\n')
    with pytest.raises(Stop):
        plan.run_experiments(lambda s: None, overrides=load_overrides(f))
    assert seen[0].controller.K[2] == 123.0
    # after the slave model's overrides, so a tuned value cannot undo the model switch
    with pytest.raises(Stop):
        plan.run_experiments(lambda s: None, slave="hydraulic", overrides={"controller.c": 20.0})
    assert seen[1].slave.model == "hydraulic" and seen[1].controller.c == (20.0, 20.0, 20.0)


def test_dask_path_scores_the_trials_as_locally():
    distributed = pytest.importorskip("dask.distributed")
    spec = {**TINY, "trials": 1}
    local = Tuner(spec, workers=1).run()
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        remote = Tuner(spec, scheduler=cluster.scheduler_address).run()
    # the first trial is drawn by the seeded sampler before any result: the same values
    assert remote["best"] == local["best"]
    assert remote["best_objective"] == pytest.approx(local["best_objective"], rel=1e-12)
    assert remote["default_objective"] == pytest.approx(local["default_objective"], rel=1e-12)
