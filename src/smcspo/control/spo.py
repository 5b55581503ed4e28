"""Sliding perturbation observer, SPO (eq. 8-13).

For a second-order plant ``x'' = f(x) + b u + psi`` with the perturbation ``psi`` (all
that the nominal model leaves out), the nominal part is lumped into a new input at the
*estimated* state (eq. 8), ``alpha3 ubar = f(xhat) + b u``. For the joint models used
here

    J x'' + B x' + tau_g(x) = u + (perturbation torque),
    f(x) = -(B x2 + tau_g(x1)) / J,  b = 1/J,

with the modelled gravity torque ``tau_g(x1) = g_amp * cos(x1 + g_phase)`` (zero on the
identified model of eq. 48). With the measured position ``y`` and
``x1tilde = xhat1 - y``:

    xhat1' = xhat2 - k1 sat(x1tilde)                          (eq. 9)
    xhat2' = alpha3 ubar - k2 sat(x1tilde) + psihat           (eq. 10)
    xhat3' = alpha3^2 (alpha3 xhat2 - xhat3 + ubar)           (eq. 11)
    psihat = alpha3 (alpha3 xhat2 - xhat3)                    (eq. 12)

``sat`` is the symmetric saturation of eq. 13 with boundary layer ``eps0``.

Inside the boundary layer ``psihat/psi = alpha3^2 b / (p (p + beta)(p + a) + b p +
alpha3^2 b)`` with ``a = k1/eps0``, ``b = k2/eps0`` and ``beta = B/J`` (the damping
enters because ``f`` is evaluated at ``xhat``); with ``beta = 0`` this is the low-pass
form of eq. 18 (the printed eq. 18 has ``k1`` where its denominator needs ``k2``).
See :mod:`smcspo.gains` for the poles.

Parameters: a ``SPO_PARAMS`` record (:mod:`smcspo.control.params`), in radians: ``k1``
[rad/s], ``k2`` [rad/s^2], ``eps0`` [rad].
"""

from __future__ import annotations

from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT

from smcspo.models.gravity import gravity_torque


@njit(cache=True, inline="always")
def sat(z, width):
    """Symmetric saturation of eq. 13: ``z/width`` inside ``|z| <= width``, else ``sign(z)``."""
    r = z / width
    if r > 1.0:
        return 1.0
    if r < -1.0:
        return -1.0
    return r


@njit(cache=True, inline="always")
def psi_hat(alpha3, xhat2, xhat3):
    """Estimated perturbation, eq. 12 [rad/s^2]."""
    return alpha3 * (alpha3 * xhat2 - xhat3)


@njit(cache=True, inline="always")
def nominal_accel(sp, x1, x2, u):
    """``f(x) + b u`` of the observer's nominal joint model (left side of eq. 8) [rad/s^2]."""
    return (u - sp.B * x2 - gravity_torque(sp.g_amp, sp.g_phase, x1)) / sp.J


@njit(cache=True, inline="always")
def spo_rhs(sp, xh1, xh2, xh3, y, u):
    """Right-hand side of the SPO ``sp`` (a ``SPO_PARAMS`` record), eq. 9-11, for the
    measured position ``y`` and input ``u``.

    Returns the three derivatives ``(xhat1', xhat2', xhat3')``.
    """
    alpha3 = sp.alpha3
    s = sat(xh1 - y, sp.eps0)
    ubar = nominal_accel(sp, xh1, xh2, u) / alpha3  # eq. 8
    psi = alpha3 * (alpha3 * xh2 - xh3)
    d1 = xh2 - sp.k1 * s
    d2 = alpha3 * ubar - sp.k2 * s + psi
    d3 = alpha3 * alpha3 * (alpha3 * xh2 - xh3 + ubar)
    return d1, d2, d3


@njit(cache=True, inline="always")
def spo_update(sp, xhat, y, u, dt):
    """Advance one observer ``xhat = [xhat1, xhat2, xhat3]`` (in place) over one control
    period ``dt``: forward Euler on the sample ``y`` taken at the period's start."""
    d1, d2, d3 = spo_rhs(sp, xhat[0], xhat[1], xhat[2], y, u)
    spo_advance(xhat, d1, d2, d3, dt)


@njit(cache=True, inline="always")
def spo_advance(xhat, d1, d2, d3, dt):
    """The forward Euler step of :func:`spo_update` on the rates ``d1, d2, d3`` of
    :func:`spo_rhs` at the period's start, for a caller that has them already (the
    master station sends them to the slave)."""
    xhat[0] += dt * d1
    xhat[1] += dt * d2
    xhat[2] += dt * d3


@njit(cache=True, **NO_REFCOUNT)
def spo_reset(alpha3, xhat, x1, x2):
    """Start an observer at position ``x1``, velocity ``x2`` and zero perturbation
    (``xhat3 = alpha3 xhat2`` makes eq. 12 vanish)."""
    xhat[0] = x1
    xhat[1] = x2
    xhat[2] = alpha3 * x2
