"""``smcspo compare``: the fairness rule, the table's contract on a small configuration,
and its refusals."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import smcspo
from smcspo.experiments.compare import (
    COLUMNS, METHODS, PASSIVITY, TARGET_SETTINGS_SCENARIO, DelaySpec, compare,
    matched_bandwidth, method_overrides, observer_transfer,
)
from smcspo.gains.analysis import observer_error_polynomial
from smcspo.paper import JOINTS


def test_matched_bandwidth_is_the_designed_spo_pole():
    """A designed SPO (eq. 31-32, ``lambda_d``) has its triple pole at ``-lambda_d``: the
    rule's bandwidth is that ``lambda_d``."""
    sc = smcspo.load_scenario("paper/link2-contact",
                              overrides={"observer.slave": {"lambda_d": 17.0, "eps0_deg": 1.0}})
    assert matched_bandwidth(sc, "slave") == pytest.approx((17.0,) * 3, rel=1e-12)


def test_the_eso_at_the_matched_bandwidth_has_the_spo_poles():
    """The fairness rule: the ESO's error polynomial is the SPO's (with the plant's
    ``beta = B/J``) when the SPO is designed; the DOB's single pole sits at the same
    place."""
    sc = smcspo.load_scenario("paper/link2-contact",
                              overrides={"observer.slave": {"lambda_d": 13.0, "eps0_deg": 1.0}})
    by = {m.key: m for m in METHODS}
    s = 1j * np.logspace(-1, 3, 50)
    for j in range(3):
        g = sc.observer.slave.gains()
        beta = sc.slave.damping[j] / sc.slave.inertia[j]
        poly = observer_error_polynomial(g.k1[j], g.k2[j], g.alpha3[j], g.eps0_deg[j], beta=beta)
        np.testing.assert_allclose(observer_transfer(by["smcspo-eso"], sc, j, s),
                                   poly[-1] / np.polyval(poly, s), rtol=1e-9)
        np.testing.assert_allclose(observer_transfer(by["smcspo"], sc, j, s),
                                   observer_transfer(by["smcspo-eso"], sc, j, s), rtol=1e-9)
    ov = method_overrides(by["smcspo-dob"], sc)
    assert ov["estimator"]["slave"]["bandwidth"] == pytest.approx([13.0] * 3)


def test_every_method_is_a_valid_scenario():
    sc = smcspo.load_scenario("paper/end-effector-contact")
    for m in METHODS:
        got = smcspo.load_scenario("paper/end-effector-contact",
                                   overrides=method_overrides(m, sc))
        assert got.impedance.architecture == m.architecture
        assert got.estimator.slave.kind == m.observer
        assert got.controller.kind == m.controller


#: A bounded delay search for the contract test: to 10 ms, scan 5 ms, bracket 2 ms,
#: presses of the shortest length the verdict can judge.
SMALL_DELAY = DelaySpec(max_delay_s=0.01, scan_s=0.005, resolution_s=0.002, duration_s=4.4)


def test_compare_writes_the_contract_on_a_small_configuration(tmp_path):
    """Exp. 1, 2 and 4 cut to 1.5 s, a two-point robustness sweep and a bounded delay
    search: every method's rows with the contract's columns, ``delay_max_s`` from the
    bare search of ``delay.csv``, the figures and both reports."""
    out = tmp_path / "cmp"
    lines = []
    table = compare(out, experiments=["exp1", "exp2", "exp4"], robust=(1.0, 2.0),
                    extra={"duration_s": 1.5}, workers=2, figure_format="svg", titles=False,
                    delay=SMALL_DELAY, progress=lines.append)
    df = pd.read_csv(out / "compare.csv")
    assert tuple(df.columns) == COLUMNS
    assert len(df) == len(METHODS) * len(JOINTS)
    assert set(df["method"]) == {m.key for m in METHODS}
    assert df[df["joint"] == "base"]["delay_max_s"].isna().all()  # no object to press
    pressed = df[df["joint"] != "base"]
    assert np.isfinite(pressed["delay_max_s"]).all()
    assert pressed["delay_max_s"].between(0.0, SMALL_DELAY.max_delay_s).all()
    dl = pd.read_csv(out / "delay.csv")
    bare = dl[(dl["passivity"] == "none") & (dl["loss"] == 0.0)]
    assert len(bare) == len(pressed)
    for _, r in bare.iterrows():
        row = pressed[(pressed["method"] == r["method"]) & (pressed["joint"] == r["joint"])]
        want = 0.0 if math.isnan(r["delay_max_s"]) else r["delay_max_s"]
        assert row["delay_max_s"].item() == pytest.approx(want)
        if not math.isnan(r["unstable_s"]):
            assert r["unstable_s"] - want <= SMALL_DELAY.resolution_s + 1e-12
    assert set(dl["passivity"]) == set(PASSIVITY)
    target = dl[(dl["method"] == "smcspo") & (dl["loss"] == 0.1)]  # the target's, as it
    assert sorted(target["settings"].fillna("")) == ["", "", TARGET_SETTINGS_SCENARIO,
                                                     TARGET_SETTINGS_SCENARIO]  # is, and set
    ee = df[(df["joint"] == "end_effector")]
    assert np.isfinite(ee["max_abs_error_deg"]).all()
    np.testing.assert_allclose(table["max_abs_error_deg"], df["max_abs_error_deg"], rtol=1e-12)
    for f in ("transparency.png", "robustness.png", "transparency.svg", "robustness.svg",
              "delay-link2.png", "delay-link2.svg", "delay-end_effector.png",
              "delay-end_effector.svg", "report.md", "report.html"):
        assert (out / f).stat().st_size > 0
    assert "Mismatch robustness" not in (out / "robustness.svg").read_text()  # --no-titles
    assert "under delay" not in (out / "delay-link2.svg").read_text()
    md = (out / "report.md").read_text()
    for m in METHODS:
        assert m.source.split(",")[0] in md
    assert "not run" in md and "Fairness rule" in md
    assert "scanned every 5 ms from 0 to 10 ms" in md and "Delay margins" in md
    assert any("runs" in s for s in lines) and any("press runs" in s for s in lines)


@pytest.mark.parametrize("args, message", [
    (["--workers", "0"], "workers: must be a whole number >= 1"),
    (["--slave", "rigid"], "invalid choice: 'rigid'"),
    (["--format", "tiff"], "invalid choice: 'tiff'"),
])
def test_compare_refuses_bad_arguments(tmp_path, args, message):
    p = subprocess.run([sys.executable, "-m", "smcspo", "compare", "--out",
                        str(tmp_path / "x"), *args], capture_output=True, text=True)
    assert p.returncode == 2
    assert message in p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "x").exists()
