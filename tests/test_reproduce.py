"""Tests of ``smcspo reproduce``: the paper scenarios, the report and regression.

Regression values live in ``tests/reference/paper_experiments.json``. After an intended
change of the kernels or scenarios, regenerate them with

    python tests/test_reproduce.py --regenerate

(it runs each ``paper/*`` scenario, SMCSPO and PID, and stores the keys of
:data:`TOLERANCES`), and say why in the commit.
"""

from __future__ import annotations

import base64
import csv
import json
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from helpers import CHROMIUM, browser_measure

import smcspo
from smcspo import paper
from smcspo.analysis.plots import LABELS
from smcspo.analysis.summary import normalise_master, normalise_slave
from smcspo.errors import ScenarioError
from smcspo.experiments import metrics, plan, report
from smcspo.experiments.probe import probe_loop
from smcspo.experiments.reproduce import reproduce
from smcspo.sim.params import LOG_SIGNALS
from smcspo.sweep import load_spec
from smcspo.units import DEG

REFERENCE = Path(__file__).parent / "reference" / "paper_experiments.json"
README = Path(__file__).parent.parent / "README.md"

#: Regression tolerances: (relative, absolute) per metric. Runs are deterministic for a
#: seed, so these only absorb floating-point and compiler noise: errors get 3 % or
#: 0.005 deg (the smallest stored maximum error is 0.11 deg, the smallest RMS 0.036 deg);
#: torques 2 % or 5 N m; the trajectory peak 0.1 deg; the contact estimate error 0.5
#: percentage points; the contact duration 10 ms (ten control periods).
TOLERANCES = {
    "max_abs_error_deg": (0.03, 0.005),
    "rms_error_deg": (0.03, 0.005),
    "max_abs_theta_m_deg": (0.0, 0.1),
    "max_abs_tau_e_Nm": (0.02, 5.0),
    "max_abs_perturbation_m_Nm": (0.02, 5.0),
    "max_abs_perturbation_s_Nm": (0.02, 5.0),
    "rms_tau_e_error_contact_pct": (0.0, 0.5),
    "contact_s": (0.0, 0.010),
}

PAPER_SCENARIOS = [e.scenario for e in plan.EXPERIMENTS]
#: Scenario -> the joints it is about.
JOINTS_OF = {e.scenario: (list(paper.TABLE4) if e.joint == "all" else [e.joint])
             for e in plan.EXPERIMENTS}
PID_SCENARIOS = [plan.SCENARIO[k] for k in plan.FREE_MOTION.values()]


def _key_numbers(name: str, overrides: dict | None = None) -> dict:
    s = smcspo.simulate(name, overrides=overrides).summary()
    return {j: {k: s[j][k] for k in TOLERANCES} for j in JOINTS_OF[name]}


def regenerate(path: Path = REFERENCE) -> None:
    """Write the regression reference from the current kernels and scenarios."""
    data = {
        "_doc": "Key numbers of each paper/* scenario (imperfections on, seed 0, identified "
                "slave), SMCSPO under 'experiments' and the PID baseline under 'pid'; written "
                "by `python tests/test_reproduce.py --regenerate`. Tolerances (relative, "
                "absolute) in '_tolerances', copied from TOLERANCES in tests/test_reproduce.py.",
        "_tolerances": {k: list(v) for k, v in TOLERANCES.items()},
        "experiments": {name: _key_numbers(name) for name in PAPER_SCENARIOS},
        "pid": {name: _key_numbers(name, plan.PID_OVERRIDES) for name in PID_SCENARIOS},
    }
    path.write_text(json.dumps(data, indent=2) + "\n")


def _check(got_all: dict, ref: dict, name: str) -> None:
    for joint, by_key in ref.items():
        for key, expected in by_key.items():
            got = got_all[joint][key]
            if expected is None:
                assert got is None, (name, joint, key)
                continue
            rtol, atol = TOLERANCES[key]
            assert math.isclose(got, expected, rel_tol=rtol, abs_tol=atol), (name, joint, key, got, expected)


def test_every_paper_scenario_is_builtin():
    names = smcspo.list_builtin()
    for name in PAPER_SCENARIOS:
        assert name in names


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_paper_scenario_loads_and_runs(name):
    sc = smcspo.load_scenario(name, overrides={"duration_s": 3.0})
    # imperfections are on in every paper scenario
    assert sc.mismatch.slave_inertia != (1.0, 1.0, 1.0)
    assert max(sc.sensors.resolution_deg) > 0
    r = smcspo.simulate(sc)
    assert r.divergence is None
    assert r.time.size == 3000
    assert np.all(np.isfinite(r.log))


def test_pid_counterpart_runs_with_same_motion_and_plant():
    sc = smcspo.load_scenario("paper/end-effector", overrides={"duration_s": 3.0, **plan.PID_OVERRIDES})
    base = smcspo.load_scenario("paper/end-effector", overrides={"duration_s": 3.0})
    assert sc.controller.kind == "pid"
    assert sc.operator == base.operator and sc.mismatch == base.mismatch and sc.sensors == base.sensors
    assert smcspo.simulate(sc).divergence is None


def test_reference_tolerances_are_the_tests():
    assert json.loads(REFERENCE.read_text())["_tolerances"] == {k: list(v) for k, v in TOLERANCES.items()}


@pytest.mark.parametrize("name", PAPER_SCENARIOS)
def test_regression_against_reference(name):
    ref = json.loads(REFERENCE.read_text())["experiments"][name]
    _check(smcspo.simulate(name).summary(), ref, name)


@pytest.mark.parametrize("name", PID_SCENARIOS)
def test_pid_regression_against_reference(name):
    ref = json.loads(REFERENCE.read_text())["pid"][name]
    _check(smcspo.simulate(name, overrides=plan.PID_OVERRIDES).summary(), ref, name)


# ---------------------------------------------------------------- contact


def _fake_contact(tau: list[float], dt: float = 0.001, theta_deg: list[float] | None = None):
    """A stand-in for a Result with a given tau_e (and slave angle) per period."""
    tau = np.asarray(tau, float)
    th = np.full(tau.shape, 1.0) if theta_deg is None else np.asarray(theta_deg, float)
    sig = {"tau_e": tau, "theta_s": th * DEG}
    sc = SimpleNamespace(dt_s=dt, environment=SimpleNamespace(obstacles=[
        SimpleNamespace(joint="link2", position_deg=0.0, side="above")]))
    return SimpleNamespace(scenario=sc, signal=lambda name, joint: sig[name])


def test_contact_episodes_hand_computed():
    # touch A: 100 periods at 500 N m; gap 20 ms; touch B: 3 periods at 2 N m (a re-touch);
    # gap 200 ms; touch C: 50 periods at 300 N m. With a 50 ms gap: episodes {A, B}, {C}.
    tau = [0.0] * 5 + [500.0] * 100 + [0.0] * 20 + [2.0] * 3 + [0.0] * 200 + [300.0] * 50 + [0.0] * 5
    r = _fake_contact(tau)
    assert metrics.contact_touches(r, "link2") == [(5, 105), (125, 128), (328, 378)]
    eps = metrics.contact_episodes(r, "link2", gap_s=0.050)
    assert [e.touches for e in eps] == [2, 1]
    a, c = eps
    assert math.isclose(a.start_s, 0.005) and math.isclose(a.end_s, 0.128)
    assert a.peak_Nm == 500.0 and c.peak_Nm == 300.0
    assert np.allclose(a.retouch_s, [0.003]) and a.retouch_peak_Nm == (2.0,)
    assert a.retouches_brief()  # 3 ms <= 10 ms and 2 N m <= 1 % of 500 N m
    assert a.gap_min_penetration_deg == 1.0  # the slave stayed 1 deg inside the object
    assert c.retouch_s == () and c.gap_min_penetration_deg is None
    # a gap of 20 ms is a new episode when the allowed gap is shorter
    assert len(metrics.contact_episodes(r, "link2", gap_s=0.010)) == 3
    # a re-touch of 12 ms, or of 2 % of the peak, is not brief
    long = _fake_contact([500.0] * 100 + [0.0] * 20 + [2.0] * 12)
    assert not metrics.contact_episodes(long, "link2")[0].retouches_brief()
    strong = _fake_contact([500.0] * 100 + [0.0] * 20 + [10.0] * 3)
    assert not metrics.contact_episodes(strong, "link2")[0].retouches_brief()


@pytest.mark.parametrize("name, joint", [("paper/end-effector-contact", "end_effector"),
                                         ("paper/link2-contact", "link2")])
def test_contact_is_one_episode_per_press(name, joint):
    """Each press makes one contact episode (touches closer than 50 ms), and any re-touch
    within it is brief: at most 10 ms and below 1 % of the peak contact torque."""
    r = smcspo.simulate(name)
    eps = metrics.contact_episodes(r, joint)
    assert len(eps) == 1
    assert eps[0].retouches_brief(), (eps[0].retouch_s, eps[0].retouch_peak_Nm)
    assert metrics.RETOUCH_MAX_S == 0.010 and metrics.RETOUCH_MAX_FRACTION == 0.01
    # the true contact torque does not oscillate: its sample-to-sample changes are
    # small against its peak once the contact is made
    te = r.signal("tau_e", joint)
    assert np.max(np.abs(np.diff(te))) < 0.1 * np.max(np.abs(te))


def test_estimate_is_the_observer_transfer_function_on_the_exact_model():
    """On the exact model the slave's reaction-torque estimate is the true torque through
    the SPO's linear transfer function (spo.py): what is left is under 0.1 % of the peak."""
    r = smcspo.simulate("paper/end-effector-contact", overrides=plan.EXACT_OVERRIDES)
    lag = metrics.estimate_lag(r, "end_effector")
    assert lag["rest_pct"] < 0.1
    assert math.isclose(lag["lag_pct"], lag["total_pct"], abs_tol=0.1)
    # tau_lag = (a beta + b)/(alpha3^2 b), a = 39, b = 507, beta = 17355.5/303.26, alpha3 = 4.08
    beta = 17355.5 / 303.26
    assert math.isclose(lag["tau_lag_s"], (39 * beta + 507) / (4.08**2 * 507), rel_tol=1e-12)


# ---------------------------------------------------------------- error budget


def test_error_budget_parts_add_up_to_the_error():
    sc = smcspo.load_scenario("paper/base", overrides={"duration_s": 6.0})
    p = probe_loop(sc)
    assert not p.diverged and p.theta_m.shape == (6000, 3)
    b = metrics.error_budget(p, "base", sc)
    total = b["master_observer_deg"] + b["reference_lag_deg"] + b["slave_tracking_deg"]
    assert math.isclose(abs(total), b["max_error_deg"], rel_tol=1e-9)
    # the probe steps the same kernel as simulate(): the same trajectory
    r = smcspo.simulate(sc)
    np.testing.assert_array_equal(p.theta_s, r.log[:, LOG_SIGNALS.index("theta_s"), :])


# ---------------------------------------------------------------- slave model


def test_unknown_slave_model_is_refused():
    with pytest.raises(ScenarioError, match="slave"):
        plan.slave_overrides("no-such-slave")
    with pytest.raises(ScenarioError):
        reproduce("/nonexistent-never-written", slave="no-such-slave", progress=lambda s: None)


@pytest.mark.parametrize("slave", ["test-slave", "identified"])
def test_slave_overrides_reach_every_run(monkeypatch, slave):
    """Every scenario the reproduction loads carries the slave model's overrides; the
    mismatch draws of the robust Table 4 are made on the identified slave only."""
    marker = {"slave.torque_limit_Nm": [40000.0, 40000.0, 40000.0]}
    monkeypatch.setitem(plan.SLAVE_MODELS, slave, {**plan.SLAVE_MODELS.get(slave, {}), **marker})
    seen = []
    real = plan.load_scenario

    def spy(name, overrides=None):
        seen.append((name, dict(overrides or {})))
        return real(name, overrides={**(overrides or {}), "duration_s": 0.2})

    monkeypatch.setattr(plan, "load_scenario", spy)
    runs = plan.run_experiments(lambda s: None, slave=slave)
    # one load per run; a run of the scenario's own reference is also kept as ref_<ref>_*
    assert len(seen) == len({id(r) for r in runs.values()}) > 40
    n_draws = len(plan.robust_draws()) if slave == "identified" else 0
    assert sum(k.startswith("robust_") for k in runs) == len(plan.REFERENCES) * 3 * n_draws
    for name, ov in seen:
        assert ov["slave.torque_limit_Nm"] == marker["slave.torque_limit_Nm"], name
    for r in runs.values():
        if hasattr(r, "scenario"):
            assert r.scenario.slave.torque_limit_Nm == (40000.0, 40000.0, 40000.0)


def test_paper_protocol_peaks():
    """Operator motions reproduce the paper's peaks and times (within 1 deg, 1 s)."""
    for name, joint in (("paper/end-effector", "end_effector"), ("paper/link2", "link2"),
                        ("paper/base", "base")):
        peak, t_peak = paper.TRAJECTORY_PEAKS[joint]
        r = smcspo.simulate(name)
        th = r.signal("theta_m", joint) / DEG
        assert abs(th.max() - peak) < 1.0
        assert abs(r.time[np.argmax(th)] - t_peak) < 1.0
    r = smcspo.simulate("paper/combined")
    for joint, peak in paper.COMBINED_MAX_TRAJECTORY_DEG.items():
        assert abs(r.summary()[joint]["max_abs_theta_m_deg"] - peak) < 1.0


# ---------------------------------------------------------------- eq. 49-50


def test_normalise_master_hand_computed():
    # a = [2, 4, 6, 10]: min 2, span 8 -> [0, 0.25, 0.5, 1]
    np.testing.assert_allclose(normalise_master([2.0, 4.0, 6.0, 10.0]), [0.0, 0.25, 0.5, 1.0])
    # negative values: a = [-3, -1, 1]: min -3, span 4 -> [0, 0.5, 1]
    np.testing.assert_allclose(normalise_master([-3.0, -1.0, 1.0]), [0.0, 0.5, 1.0])


def test_normalise_slave_hand_computed():
    # a = [2, 4, 6, 10]: max 10, span 8 -> [-1, -0.75, -0.5, 0]
    np.testing.assert_allclose(normalise_slave([2.0, 4.0, 6.0, 10.0]), [-1.0, -0.75, -0.5, 0.0])
    # a = [0, -1500, -750]: max 0, span 1500 -> [0, -1, -0.5]
    np.testing.assert_allclose(normalise_slave([0.0, -1500.0, -750.0]), [0.0, -1.0, -0.5])


def test_normalise_constant_signal_is_zero():
    np.testing.assert_array_equal(normalise_master([5.0, 5.0]), [0.0, 0.0])
    np.testing.assert_array_equal(normalise_slave([5.0, 5.0]), [0.0, 0.0])


def test_normalised_ranges_and_mirror():
    a = np.sin(np.linspace(0, 3, 50)) * 300.0
    m, s = normalise_master(a), normalise_slave(a)
    assert m.min() == 0.0 and m.max() == 1.0
    assert s.min() == -1.0 and s.max() == 0.0
    np.testing.assert_allclose(m - s, 1.0)  # eq. 49 minus eq. 50 is (max - min)/span = 1


# ---------------------------------------------------------------- the report


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    num = reproduce(out, progress=lambda s: None)
    return out, num


def test_table4_csv(results):
    out, num = results
    with open(out / "table4.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["joint"] for r in rows] == ["end_effector", "link2", "base"]
    assert list(rows[0]) == ["joint", "paper_max_error_deg", "sim_max_error_deg",
                             "paper_max_trajectory_deg", "sim_max_trajectory_deg"]
    paper = {r["joint"]: float(r["paper_max_error_deg"]) for r in rows}
    assert paper == {"end_effector": 0.62, "link2": 0.41, "base": 1.3}


def test_report_names_every_figure_and_they_exist(results):
    out, _ = results
    md = (out / "report.md").read_text()
    figs = report.referenced_figures(md)
    assert figs == [f"fig{i}.png" for i in range(10, 24)]
    for f in figs:
        assert (out / f).stat().st_size > 1000
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == len(figs)
    assert 'src="fig' not in page  # self-contained
    assert page.count("<table>") == md.count("\n|---") and "|---|" not in page


def test_report_html_renders_the_markdown_and_embeds_the_figures():
    png = b"\x89PNG\r\n\x1a\n not really a picture"
    md = ("# Title\n\nA **verdict**, `code`, *emphasis* and x_d_hat - xhat1_m.\n\n"
          "| a | b |\n|---|---|\n| 1 | 2 |\n\n![fig10](fig10.png)\n")
    page = report.report_html(md, {"fig10.png": png})
    assert page.startswith("<!DOCTYPE html>")
    for part in ('<h1 id="title">Title</h1>', "<strong>verdict</strong>", "<code>code</code>",
                 "<em>emphasis</em>", "<th>a</th>", "<td>2</td>", 'alt="fig10"'):
        assert part in page, part
    assert "x_d_hat - xhat1_m" in page  # underscores inside words are not emphasis
    assert f'src="data:image/png;base64,{base64.b64encode(png).decode()}"' in page
    assert report.referenced_figures(md) == ["fig10.png"]


@pytest.mark.skipif(CHROMIUM is None,
                    reason="no Chromium on this machine (Debian: apt-get install chromium)")
@pytest.mark.parametrize("width", [1400, 1024])
def test_the_report_fits_the_window_and_shows_its_equations(results, width, tmp_path):
    """reproduce's report.html in headless Chromium at a desktop and a laptop width: the
    page does not run off the right edge (its wide tables scroll inside their boxes), and
    its equations are MathML laid out as mathematics (tests/test_report_browser.py)."""
    out, _ = results
    page = (out / "report.html").read_text()
    assert '<nav class="toc">' in page and '<h2 id="summary">' in page
    m = browser_measure(page, width, tmp_path)
    assert m["scroll"] <= m["client"], m
    assert len(m["maths"]) >= 10 and all(w > 0 for w in m["maths"]), m
    assert m["fracs"] and all(f["above"] for f in m["fracs"]), m


def _readme_departures_section() -> str:
    text = README.read_text()
    start = text.index("## Where the code departs from the printed paper")
    end = text.find("\n## ", start + 1)
    return text[start:end if end >= 0 else None]


def test_readme_names_every_departure():
    """The README cannot import smcspo.paper; its list is written by hand from
    paper.DEPARTURES, and must name every departure by its equation label."""
    section = _readme_departures_section()
    missing = [d.equation for d in paper.DEPARTURES if d.equation not in section]
    assert not missing, f"README.md's departures section does not name {missing}"


def test_report_states_every_departure_with_this_run(results):
    out, num = results
    md = (out / "report.md").read_text()
    assert [d["equation"] for d in num["departures"]] == [d.equation for d in paper.DEPARTURES]
    for d in paper.DEPARTURES:
        assert f"- {paper.departure_sentence(d)}" in md, d.equation
    shown = {d["equation"]: d["in_this_run"] for d in num["departures"] if d["in_this_run"]}
    assert set(shown) == {"Eq. 9-12", "Eq. 40", "Eq. 42-46", "Table 3"}
    assert all(text in md for text in shown.values())
    # the k_f = 1 run of the plan is unstable, thrown onto the end stops, and the report
    # says when
    kf = num["k_f_one"]
    assert kf["unstable"] and not kf["diverged"]
    assert f"thrown onto the end stops at {kf['end_stop_time_s']:g} s" in shown["Eq. 40"]


def test_summary_json_has_all_numbers(results):
    out, num = results
    s = json.loads((out / "summary.json").read_text())
    for key in ("table4", "perturbation", "pid_comparison", "table3", "departures",
                "imperfections", "targets", "mismatch_sweep_end_effector", "error_budget",
                "exact_vs_mismatch", "contact_variants", "slave_model", "robust_table4",
                "reference_budget", "reference_contact"):
        assert key in s
    assert s["slave_model"] == "identified"
    assert {r["joint"] for r in s["perturbation"]} == {"end_effector", "link2"}
    assert not s["table3"]["slave"]["link2"]["stable"]  # eq. 31 alone: link2 unstable
    assert s["table3"]["slave"]["link2"]["closed_loop_stable"]
    assert len(s["departures"]) >= 5
    assert s["diverged_runs"] == []


def test_robust_table4_is_the_draws_statistics(results):
    """Table 4 over the mismatch draws: every joint with each reference, the draws of the
    built-in sweep, median/worst and met/missed computed from the draws, every draw
    above the paper listed, and the report says each verdict."""
    out, num = results
    rb = num["robust_table4"]
    spec = load_spec(plan.ROBUST_SWEEP)
    assert rb["draws"] == spec.n_runs and rb["runs"] == spec.n_runs * 3 * len(plan.REFERENCES)
    assert {(r["joint"], r["reference"]) for r in rb["rows"]} == {
        (j, ref) for j in plan.FREE_MOTION for ref in plan.REFERENCES}
    md = (out / "report.md").read_text()
    for r in rb["rows"]:
        paper_ = paper.TABLE4[r["joint"]].max_error_deg
        assert r["paper_max_error_deg"] == paper_
        assert r["median_met"] == (r["median_deg"] <= paper_)
        assert r["worst_met"] == (r["diverged"] == 0 and r["worst_deg"] <= paper_)
        assert r["median_deg"] <= r["worst_deg"]
        listed = [x for x in rb["above_paper"] if (x["joint"], x["reference"]) == (r["joint"], r["reference"])]
        assert len(listed) == r["draws_above_paper"]
        assert all(x["diverged"] or x["max_error_deg"] > paper_ for x in listed)
        if listed:
            worst = max(listed, key=lambda x: x["max_error_deg"] or math.inf)
            assert worst["run_id"] == r["worst_run_id"] or worst["diverged"]
    for ref in plan.REFERENCES:
        rows = [r for r in rb["rows"] if r["reference"] == ref]
        assert ("worst case " + ", ".join(f"{LABELS[r['joint']]} {'met' if r['worst_met'] else '**missed**'}"
                                          for r in rows)) in md
    # the single run of the scenario's own reference is Table 4's
    t4 = {r["joint"]: r["sim_max_error_deg"] for r in num["table4"]}
    own = rb["default_reference"]["paper_scenarios"]
    for r in rb["rows"]:
        if r["reference"] == own:
            assert math.isclose(r["single_run_deg"], t4[r["joint"]], abs_tol=1e-4)


def test_reference_budget_shares_add_up_and_the_lag_is_as_predicted(results):
    _, num = results
    rows = num["reference_budget"]
    assert len(rows) == 3 * len(plan.REFERENCES) * 2
    for b in rows:
        total = (b["reference_lag_share_pct"] + b["master_observer_share_pct"]
                 + b["slave_tracking_share_pct"])
        assert math.isclose(total, 100.0, abs_tol=0.01), b
        if b["reference"] == "direct":
            assert b["reference_lag_deg"] == 0.0
        elif b["run"] == "exact model":
            # the steady lag k1 sat(x1tilde_m)/c: 3/4 of the error, as predicted
            assert math.isclose(b["reference_lag_deg"], b["predicted_reference_lag_deg"], abs_tol=2e-3)
            assert math.isclose(b["reference_lag_share_pct"], 75.0, abs_tol=1.0)


def test_report_verdicts_follow_the_numbers(results):
    """The report's met/missed words are the summary's booleans."""
    out, num = results
    md = (out / "report.md").read_text()
    for target, rows in num["targets"].items():
        for joint, ok in rows.items():
            assert f"{LABELS[joint]}: {'met' if ok else '**missed**'}" in md
    for p in num["perturbation"]:
        assert f"{LABELS[p['joint']]}: {p['contact_episodes']} episode(s), " \
               f"{p['contact_touches']} touch(es)" in md


if __name__ == "__main__":  # pragma: no cover
    if sys.argv[1:] == ["--regenerate"]:
        regenerate()
        print(f"wrote {REFERENCE}")
    else:
        sys.exit("usage: python tests/test_reproduce.py --regenerate")
