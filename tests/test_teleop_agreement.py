"""benchmarks/teleop_agreement.py's comparison, on made-up runs: the window it reads
from the events, the figures of a known error, and the target's verdict (the 20 s
multi-process run itself is the benchmark's, docs/safety.md)."""

import numpy as np
import pytest

from benchmarks.teleop_agreement import FLOOR, TARGET, engaged_at, stopped_at, verdicts, window_figures
from smcspo.view.replay import SIGNALS, Run


def _run(t, err_deg, tau, est):
    n = t.size
    sig = {s: np.zeros((n, 3)) for s in SIGNALS}
    sig["theta_m_deg"][:, 2] = 10.0
    sig["theta_s_deg"][:, 2] = 10.0 + err_deg
    sig["tau_e_Nm"][:, 2] = tau
    sig["tau_e_hat_Nm"][:, 2] = est
    return Run(path=None, time=t, signals=sig, scenario={})


def test_the_window_starts_when_the_slave_engaged_and_ends_at_a_stop():
    ev = [{"event": "state", "side": "master", "from": "aligning", "to": "engaged", "t": 0.5},
          {"event": "state", "side": "slave", "from": "aligning", "to": "engaged", "t": 0.6},
          {"event": "state", "side": "slave", "from": "engaged", "to": "protective_stop", "t": 3.0}]
    assert engaged_at(ev) == 0.6
    assert stopped_at(ev, 0.6) == 3.0
    assert engaged_at(ev[:1]) is None


def test_figures_of_a_known_error():
    t = np.arange(0, 4, 1e-3)
    err = 0.5 * np.sin(2 * np.pi * t)  # RMS 0.5/sqrt(2), max 0.5 deg
    tau = np.where(t > 2, 100.0, 0.0)
    run = _run(t, err, tau, tau + 3.0)
    f = window_figures(run, 1.0, 3.999)["end_effector"]
    assert f["max_abs_error_deg"] == pytest.approx(0.5, rel=1e-6)
    assert f["rms_error_deg"] == pytest.approx(0.5 / np.sqrt(2), rel=1e-3)
    assert f["rms_tau_e_error_Nm"] == pytest.approx(3.0)
    assert f["rms_tau_e_error_pct"] == pytest.approx(3.0)
    assert window_figures(run, 1.0, 3.999)["base"]["rms_tau_e_error_pct"] is None  # not pressed


def test_the_verdict_is_the_target_or_the_floor():
    sim = {"end_effector": {"max_abs_error_deg": 1.0, "rms_error_deg": 0.5, "rms_tau_e_error_Nm": 100.0}}
    inside = {"end_effector": {"max_abs_error_deg": 1.0 + 0.99 * TARGET, "rms_error_deg": 0.5,
                               "rms_tau_e_error_Nm": 100.0 * (1 - 0.99 * TARGET)}}
    outside = {"end_effector": {"max_abs_error_deg": 1.0 + 1.01 * TARGET, "rms_error_deg": 0.5,
                                "rms_tau_e_error_Nm": 100.0}}
    assert all(r["within"] for r in verdicts(inside, sim)["end_effector"].values())
    assert not verdicts(outside, sim)["end_effector"]["max_abs_error_deg"]["within"]
    tiny_sim = {"link2": {"max_abs_error_deg": 0.001, "rms_error_deg": 0.001, "rms_tau_e_error_Nm": 0.1}}
    tiny = {"link2": {"max_abs_error_deg": 0.001 + 0.9 * FLOOR["deg"], "rms_error_deg": 0.002,
                      "rms_tau_e_error_Nm": 0.1 + 0.9 * FLOOR["Nm"]}}
    assert all(r["within"] for r in verdicts(tiny, tiny_sim)["link2"].values())
