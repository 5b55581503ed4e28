"""Slave controller: SMCSPO tracking the master (eq. 19-27, 42-47).

The desired trajectory ``(x_d, x_d', x_d'')`` follows the master; eq. 42-46 take the
master's estimates and the impedance model's acceleration (eq. 40), here it is a
reference state with exact rates built from the master SPO (:mod:`smcspo.control.reference`,
which says why). With ``ehat = xhat1 - x_d`` and its
derivative taken along the observer, ``ehat' = xhat2 - k1 sat(x1tilde) - x_d'``, the
estimated sliding variable is ``shat = ehat' + c ehat`` (eq. 22, 42), and

    ubar = (1/alpha3) { -K sat_e(shat) + [k2/eps0 + c k1/eps0 - (k1/eps0)^2] x1tilde
                        + x_d'' - c (xhat2 - x_d') - psihat }        (eq. 26, 46)
    u    = J alpha3 ubar + B xhat2 + tau_g(xhat1)                   (eq. 47 with eq. 8)

Deviations from the printed paper, following its own derivation:

- eq. 46 as printed flips the sign of the impedance term against eq. 26 and eq. 40;
  here ``x_d''`` enters with the sign of eq. 26 (eq. 44 is ``shat'`` with ``x_d''``
  substituted);
- eq. 47 as printed, ``u_s = J_s ubar_s + B_s th_s'``, drops the ``alpha3`` that eq. 8
  puts in front of ``ubar``; here ``u = J alpha3 ubar + ...`` inverts eq. 8 exactly;
- the ``x1tilde`` term of eq. 26 assumes the observer inside its boundary layer. It
  comes from ``-k2 sat(x1tilde) - c k1 sat(x1tilde) - k1 d/dt sat(x1tilde)`` in
  ``shat'``; with ``sat = x1tilde/eps0`` that is eq. 25's bracket. Written with ``sat``,
  the compensation is ``(k2 + c k1) sat(x1tilde) - (k1^2/eps0) sat(x1tilde)`` inside the
  layer (identical to eq. 26) and ``(k2 + c k1) sat(x1tilde)`` outside, where ``sat`` is
  constant and its derivative vanishes, so it stays bounded after a sensor glitch.

Units: rad; ``k1`` [rad/s], ``k2`` [rad/s^2], ``eps0`` [rad], ``c`` [1/s],
``K`` [rad/s^2], ``e`` [rad/s].
"""

from __future__ import annotations

from numba import njit

from smcspo.control.spo import psi_hat, sat
from smcspo.models.gravity import gravity_torque


@njit(cache=True, inline="always")
def sliding_variable(k1, eps0, c, xh1, xh2, y, xd, xd_dot):
    """Estimated sliding variable ``shat = ehat' + c ehat`` (eq. 22, 42) [rad/s]."""
    return xh2 - k1 * sat(xh1 - y, eps0) - xd_dot + c * (xh1 - xd)


@njit(cache=True, inline="always")
def smcspo_control(sp, smc, xh1, xh2, xh3, y, xd, xd_dot, xd_ddot):
    """Slave control torque ``u`` (eq. 26 and 47 with eq. 8) [N*m] of the SPO ``sp``
    (``SPO_PARAMS``: its gains and the nominal model ``J``, ``B``, gravity) and the
    sliding mode ``smc`` (``SMC_PARAMS``)."""
    k1, k2, alpha3, eps0 = sp.k1, sp.k2, sp.alpha3, sp.eps0
    c = smc.c
    x1t = xh1 - y
    s_obs = sat(x1t, eps0)
    shat = sliding_variable(k1, eps0, c, xh1, xh2, y, xd, xd_dot)
    obs_term = (k2 + c * k1) * s_obs
    if abs(x1t) <= eps0:
        obs_term -= (k1 * k1 / eps0) * s_obs
    psi = psi_hat(alpha3, xh2, xh3)
    ubar = (-smc.K * sat(shat, smc.e) + obs_term + xd_ddot - c * (xh2 - xd_dot) - psi) / alpha3
    return sp.J * alpha3 * ubar + sp.B * xh2 + gravity_torque(sp.g_amp, sp.g_phase, xh1)
