"""``smcspo identify``: eq. 48 recovered from a closed-loop chirp excitation."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from smcspo.identify import chirp, fit_eq48, identify
from smcspo.hydraulic_params import TABLE2_D_S, TABLE2_J_S

from smcspo.paper import JOINTS  # noqa: E402
#: identify on an exactly linear plant (the identified model): relative tolerance
LINEAR_RTOL = 0.01
#: identify on the hydraulic defaults vs Table 2 (docs/hydraulic-model.md, calibration):
#: the oil-column resonance and Coulomb friction that eq. 48 leaves out bias the fit
HYDRAULIC_RTOL = 0.5


def test_fit_recovers_a_linear_plant_from_an_exact_simulation():
    from scipy.signal import lsim

    J, D = 12.0, 150.0
    t = np.arange(20000) * 1e-3
    c_true = 5.0  # a constant input offset: J y'' + D y' + c = u
    u = 30.0 * chirp(t) + c_true
    _, y, _ = lsim(([1.0], [J, D, 0.0]), u - c_true, t)
    Jf, Df, c, vaf = fit_eq48(t, y, u)
    assert c == pytest.approx(c_true, abs=0.05 * 30.0)
    assert Jf == pytest.approx(J, rel=LINEAR_RTOL)
    assert Df == pytest.approx(D, rel=LINEAR_RTOL)
    assert vaf > 99.0


@pytest.mark.parametrize("mismatch", [1.0, 1.5])
def test_identify_recovers_the_identified_plant(mismatch):
    """The identified model is exactly eq. 48: J and D (true = model x mismatch) within 1 %."""
    fits = identify("examples/free-motion", duration_s=20.0,
                    overrides={"mismatch.slave_inertia": mismatch,
                               "mismatch.slave_damping": 1.0 / mismatch})
    for j, name in enumerate(JOINTS):
        f = fits[name]
        assert f.J == pytest.approx(TABLE2_J_S[j] * mismatch, rel=LINEAR_RTOL)
        assert f.D == pytest.approx(TABLE2_D_S[j] / mismatch, rel=LINEAR_RTOL)
        assert f.vaf > 99.0
        assert f.input_unit.startswith("N m")


def test_identify_on_the_hydraulic_defaults_is_near_table2():
    fits = identify("examples/free-motion", overrides={"slave.model": "hydraulic"})
    for j, name in enumerate(JOINTS):
        f = fits[name]
        assert f.J == pytest.approx(TABLE2_J_S[j], rel=HYDRAULIC_RTOL), name
        assert f.D == pytest.approx(TABLE2_D_S[j], rel=HYDRAULIC_RTOL), name
        assert f.vaf > 40.0
        lo, hi = f.range_deg
        assert 0.0 < lo and hi < 90.0  # within the joint's range (safe excitation)


def test_cli_json_is_keyed_by_joint():
    out = subprocess.run([sys.executable, "-m", "smcspo", "identify", "examples/free-motion",
                          "--joint", "link2", "--json", "--duration", "10"],
                         capture_output=True, text=True, check=True)
    d = json.loads(out.stdout)
    assert list(d) == ["link2"]
    assert {"J", "D", "input_unit", "vaf"} <= set(d["link2"])
    assert d["link2"]["J"] == pytest.approx(59.52, rel=LINEAR_RTOL)
