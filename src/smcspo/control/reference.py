"""The slave's desired trajectory, built from the master SPO (the channel master -> slave).

Eq. 42-46 take ``x_d = th_m_hat``, ``x_d' = th_m_hat'`` and an ``x_d''``; the sliding
law (eq. 26) cancels ``x_d''`` and ``c x_d'`` exactly, so any gap between ``x_d'`` and the
true derivative of ``x_d`` drives ``shat`` like a disturbance. With ``x_d = xhat1_m`` and
``x_d' = xhat2_m`` that gap is ``c k1 sat(x1tilde_m)`` (``xhat1_m' = xhat2_m - k1 sat``,
eq. 9): on the base, where Table 3's robust gain is only ``K = 8 deg/s^2``, it exceeds
``K`` and the slave lags the master by tens of degrees (on an exact model of the base:
17.8 deg, and 0.47 deg with ``K = 80``; with the reference state below, 0.42 deg for
either ``K``, ``tests/test_engine.py``).

So ``x_d`` is a state of the slave controller, integrated from its own rate

    x_d'  = xhat2_m + gamma (xhat1_m - x_d)
    x_d'' = xhat2_m' + gamma (xhat1_m' - x_d'),   xhat1_m' = xhat2_m - k1 sat(x1tilde_m)

whose derivatives are exact: ``xhat1_m'`` and ``xhat2_m'`` are the master SPO's own
right-hand side (eq. 9-10). ``x_d`` follows ``xhat1_m`` with bandwidth ``gamma`` (the
sliding slope ``c``), and in steady motion lags it by ``k1 sat(x1tilde_m) / gamma``.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def reference_rates(gamma, xh1_m, xh2_m, xh1_m_dot, xh2_m_dot, x_d):
    """``(x_d', x_d'')`` of the desired trajectory [rad/s, rad/s^2]."""
    xd_dot = xh2_m + gamma * (xh1_m - x_d)
    xd_ddot = xh2_m_dot + gamma * (xh1_m_dot - xd_dot)
    return xd_dot, xd_ddot
