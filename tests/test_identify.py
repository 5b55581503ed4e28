"""``smcspo identify``: eq. 48 recovered from a closed-loop chirp excitation."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from smcspo.identify import _equation_error, _svf, chirp, fit_eq48, identify, simulate_eq48
from smcspo.hydraulic_params import TABLE2_D_S, TABLE2_J_S

from smcspo.paper import JOINTS  # noqa: E402
#: identify on an exactly linear plant (the identified model): relative tolerance
LINEAR_RTOL = 0.01
#: the same with the paper's sensors (noise 0.009 deg, quantisation 0.00275 deg), issue 18
NOISY_RTOL = 0.05
#: identify on the hydraulic defaults vs Table 2: the defaults are calibrated against the
#: identification itself (hydraulic_params.CALIBRATION, issue 18)
HYDRAULIC_RTOL = 0.10


def test_fit_recovers_a_linear_plant_from_an_exact_simulation():
    from scipy.signal import lsim

    J, D = 12.0, 150.0
    t = np.arange(20000) * 1e-3
    c_true = 5.0  # a constant input offset: J y'' + D y' + c = u
    u = 30.0 * chirp(t) + c_true
    _, y, _ = lsim(([1.0], [J, D, 0.0]), u - c_true, t)
    f = fit_eq48(t, y, u)
    assert f.offset == pytest.approx(c_true, abs=0.05 * 30.0)
    assert f.J == pytest.approx(J, rel=LINEAR_RTOL)
    assert f.D == pytest.approx(D, rel=LINEAR_RTOL)
    assert f.vaf > 99.0


def test_zero_order_hold_simulation_is_exact():
    """simulate_eq48 against the closed form of a held step: from rest,
    ``y(t) = (u/D) (t - tau (1 - exp(-t/tau)))``, ``tau = J/D``."""
    J, D, dt = 12.0, 150.0, 1e-3
    t = np.arange(500) * dt
    y = simulate_eq48(J, D, dt, np.full(t.size, 3.0))
    tau = J / D
    assert np.allclose(y, 3.0 / D * (t - tau * (1.0 - np.exp(-t / tau))), rtol=1e-12, atol=1e-15)


def _noisy_chirp_response(seed, J=300.0, D=17000.0, noise=1.6e-4, n=20000, dt=1e-3):
    t = np.arange(n) * dt
    u = 0.05 * D * chirp(t)
    y = simulate_eq48(J, D, dt, u) + noise * np.random.default_rng(seed).standard_normal(n)
    return t, y, u


def test_output_error_is_unbiased_by_sensor_noise_and_its_intervals_cover_the_truth():
    """Eq. 48 with J/D of the end effector, white angle noise of the paper's sensors
    (0.009 deg): over 20 noise draws the 95 % intervals hold the true J in at least 16
    (binomial: 16 or more of 20 at 95 % has probability 0.98), and the mean J is within
    its standard error's reach (no bias). Negative control: the equation-error fit on the
    same data is far low (errors in variables)."""
    J, D = 300.0, 17000.0
    covered, Js, Jee = 0, [], []
    for seed in range(20):
        t, y, u = _noisy_chirp_response(seed, J, D)
        f = fit_eq48(t, y, u)
        covered += abs(f.J - J) <= f.J_ci95
        Js.append(f.J)
        dt = t[1] - t[0]
        Jee.append(_equation_error(t, y, u, _svf(dt, 2 * np.pi * 20.0), t >= 1.0)[0])
    assert covered >= 16
    assert abs(np.mean(Js) - J) < 3.0 * np.std(Js) / np.sqrt(len(Js)) + 1e-3 * J
    assert np.mean(Jee) < 0.9 * J


def test_identify_with_the_papers_sensors_on_the_exact_linear_plant():
    """Issue 18's target: the paper's sensors on every joint, the identified plant exactly
    Table 2 (no mismatch): J and D within 5 % on every joint, and within reach of their
    own confidence intervals."""
    fits = identify("paper/end-effector", overrides={"mismatch.slave_inertia": 1.0,
                                                     "mismatch.slave_damping": 1.0})
    for j, name in enumerate(JOINTS):
        f = fits[name]
        assert f.J == pytest.approx(TABLE2_J_S[j], rel=NOISY_RTOL), name
        assert f.D == pytest.approx(TABLE2_D_S[j], rel=NOISY_RTOL), name
        assert abs(f.J - TABLE2_J_S[j]) < 2.0 * f.J_ci95 + 1e-4 * TABLE2_J_S[j], name
        assert abs(f.D - TABLE2_D_S[j]) < 2.0 * f.D_ci95 + 1e-4 * TABLE2_D_S[j], name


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
        assert f.vaf > 60.0  # the oil column: eq. 48 is a poor model of the end effector
        lo, hi = f.range_deg
        assert 0.0 < lo and hi < 90.0  # within the joint's range (safe excitation)


def test_centred_calibration_is_far_from_table2_in_identification():
    """Negative control for the test above: the calibration at the centred spool, where
    the linearised model is Table 2 exactly, is not where the joint operates, and
    identify finds the end effector's J far above Table 2."""
    from smcspo.hydraulic_params import centred_calibration

    c = centred_calibration()
    fits = identify("examples/free-motion", joint="end_effector", overrides={
        "slave.model": "hydraulic",
        "hydraulic.links.inertia": [c.link2.link.J_link, c.end_effector.link.J_link],
        "hydraulic.valve.leakage_m3_per_s_Pa": [c.link2.valve.c_leak,
                                                c.end_effector.valve.c_leak],
        # that calibration's datasheet: the interface believes its leakage
        "hydraulic.interface.model.leakage_m3_per_s_Pa": [c.link2.valve.c_leak,
                                                          c.end_effector.valve.c_leak]})
    assert fits["end_effector"].J > 1.5 * TABLE2_J_S[2]


def test_cli_json_is_keyed_by_joint():
    out = subprocess.run([sys.executable, "-m", "smcspo", "identify", "examples/free-motion",
                          "--joint", "link2", "--json", "--duration", "10"],
                         capture_output=True, text=True, check=True)
    d = json.loads(out.stdout)
    assert list(d) == ["link2"]
    assert {"J", "D", "J_ci95", "D_ci95", "input_unit", "vaf"} <= set(d["link2"])
    assert d["link2"]["J"] == pytest.approx(59.52, rel=LINEAR_RTOL)
