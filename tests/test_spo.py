"""The sliding perturbation observer (eq. 9-13) against its predicted transfer function."""

import math

import numpy as np
import pytest

from smcspo.control.params import SPO_PARAMS
from smcspo.control.spo import psi_hat, spo_reset, spo_update
from smcspo.gains import design_gains

from helpers import rk4_step


def run_open_loop(J, B, psi_fn, lam=13.0, eps0_deg=1.0, T=6.0, dt=1e-3, sub=10):
    """Plant ``x'' = -(B/J) x' + psi(t)`` (u = 0), integrated finely; SPO at ``dt``."""
    g = design_gains(lambda_d=lam, eps0_deg=eps0_deg)
    k1, k2, a3, eps0 = g.k1_rad, g.k2_rad, g.alpha3, g.eps0_rad
    sp = np.zeros(1, SPO_PARAMS)[0]
    sp["k1"], sp["k2"], sp["alpha3"], sp["eps0"], sp["J"], sp["B"] = k1, k2, a3, eps0, J, B
    n = int(round(T / dt))
    xhat = np.zeros(3)
    spo_reset(a3, xhat, 0.0, 0.0)
    x = np.zeros(2)
    t_log, psi_log, est_log = np.empty(n), np.empty(n), np.empty(n)
    h = dt / sub

    def f(t, s):
        return np.array([s[1], -(B / J) * s[1] + psi_fn(t)])

    for k in range(n):
        t = k * dt
        t_log[k], psi_log[k], est_log[k] = t, psi_fn(t), psi_hat(a3, xhat[1], xhat[2])
        y = x[0]
        for i in range(sub):  # the plant
            x = rk4_step(f, t + i * h, x, h)
        spo_update(sp, xhat, y, 0.0, dt)
    return t_log, psi_log, est_log


def test_step_perturbation_is_recovered():
    # a step of 0.2 rad/s^2 keeps the observer inside its 1 deg boundary layer
    t, psi, est = run_open_loop(1.0, 0.0, lambda t: 0.2 if t >= 0.5 else 0.0, T=4.0)
    late = t > 3.0
    np.testing.assert_allclose(est[late], 0.2, rtol=2e-3)
    # psihat/psi = lambda^3/(p+lambda)^3: the step response at 1/lambda after the step
    # is 1 - e^-1 (1 + 1 + 1/2) = 0.0803
    k = np.searchsorted(t, 0.5 + 1 / 13.0)
    assert est[k] / 0.2 == pytest.approx(1 - math.exp(-1) * 2.5, abs=0.02)


@pytest.mark.parametrize("J,B", [(1.0, 0.0), (303.26, 17355.5)])
@pytest.mark.parametrize("freq_hz", [0.5, 2.0])
def test_sine_perturbation_amplitude_matches_poles(J, B, freq_hz):
    """Amplitude ratio of psihat/psi = alpha3^2 b / (p (p+beta)(p+a) + b p + alpha3^2 b)
    (eq. 18's low-pass form; beta = B/J since f is evaluated at xhat, eq. 8)."""
    lam, w = 13.0, 2 * math.pi * freq_hz
    amp = 0.05
    t, psi, est = run_open_loop(J, B, lambda t: amp * math.sin(w * t), lam=lam, T=8.0)
    a, b, a3sq, beta = 3 * lam, 3 * lam**2, lam / 3, B / J
    p = 1j * w
    H = a3sq * b / (p * (p + beta) * (p + a) + b * p + a3sq * b)
    late = t > 4.0
    # least-squares fit of the estimate to A sin + C cos over whole periods
    M = np.column_stack([np.sin(w * t[late]), np.cos(w * t[late])])
    coef, *_ = np.linalg.lstsq(M, est[late], rcond=None)
    ratio = math.hypot(*coef) / amp
    assert ratio == pytest.approx(abs(H), rel=0.02)
    if B == 0.0:  # pole placement: exactly (lambda^2/(lambda^2+w^2))^(3/2)
        assert abs(H) == pytest.approx((lam**2 / (lam**2 + w**2)) ** 1.5, rel=1e-12)
