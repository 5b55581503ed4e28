"""Linear extended state observer (ESO) of a joint, with Gao's bandwidth
parametrisation (Gao 2003, "Scaling and bandwidth-parameterization based controller
tuning"; as in ADRC, Han 2009).

For the joint model ``J th'' + B th' + tau_g(th) = u + d`` (``d`` the external torque
along positive motion: the operator's ``tau_h`` on the master, eq. 38; ``-tau_e`` on the
slave, eq. 39), in the ADRC form ``th'' = f0(th, th') + b0 u + f`` with ``b0 = 1/J``,
the known part ``f0 = -(B th' + tau_g)/J`` and the extended state ``f = d/J``:

    z1' = z2 + l1 (y - z1)
    z2' = z3 + f0(z1, z2) + b0 u + l2 (y - z1)
    z3' = l3 (y - z1),          d_hat = J z3,

on the measured angle ``y``, with Gao's gains ``l1 = 3 w_o``, ``l2 = 3 w_o^2``, ``l3 =
w_o^3``. The error dynamics' polynomial is then ``s^3 + (3 w_o + beta) s^2 + (3 w_o^2 +
3 w_o beta) s + w_o^3`` (``beta = B/J``) and

    d_hat / d = w_o^3 / (s^3 + (3 w_o + beta) s^2 + (3 w_o^2 + 3 w_o beta) s + w_o^3),

the polynomial of the SPO's linear part inside its boundary layer (:mod:`.spo`, with
``a = k1/eps0 = 3 lambda_d``, ``b = k2/eps0 = 3 lambda_d^2``, ``alpha3^2 b =
lambda_d^3``): at ``w_o = lambda_d`` both place the same poles (the comparison's fairness
rule, :mod:`smcspo.experiments.compare`). With ``beta = 0`` it is Gao's ``(s + w_o)^3``.
Where ``beta`` is large against ``w_o`` one pole is slow, about ``-w_o^3/(3 w_o^2 + 3
w_o beta)`` (the identified slave's 2nd link, ``beta = 88`` 1/s, at ``w_o = 20``: -1.27
1/s), as in the SPO's linear part.

Discrete time: the observer is linear in ``(y, u - tau_g)``, which are held over the
period, so it is advanced by its exact zero-order-hold step ``z <- Phi z + Gamma [y,
u - tau_g]`` (:func:`eso_matrices`, made once when the scenario is compiled); its
discrete poles are ``exp(p dt)`` of the continuous ones.

Parameters: an ``ESO_PARAMS`` record (:mod:`smcspo.control.params`): ``w`` [1/s],
``J`` [kg m^2], ``phi`` (3, 3), ``gam`` (3, 2).
"""

from __future__ import annotations

import numpy as np
from numba import njit


def eso_gains(w_o: float) -> tuple[float, float, float]:
    """Gao's bandwidth parametrisation ``(l1, l2, l3) = (3 w_o, 3 w_o^2, w_o^3)`` [1/s,
    1/s^2, 1/s^3] of the second-order ESO."""
    return 3.0 * w_o, 3.0 * w_o ** 2, w_o ** 3


def eso_system(w_o: float, J: float, B: float) -> tuple[np.ndarray, np.ndarray]:
    """The continuous observer ``z' = A z + G [y, u]``: ``(A, G)`` of shapes (3, 3),
    (3, 2) for the bandwidth ``w_o`` [1/s] on the model ``J`` [kg m^2], ``B``
    [N m s/rad]."""
    l1, l2, l3 = eso_gains(w_o)
    A = np.array([[-l1, 1.0, 0.0], [-l2, -B / J, 1.0], [-l3, 0.0, 0.0]])
    G = np.array([[l1, 0.0], [l2, 1.0 / J], [l3, 0.0]])
    return A, G


def eso_matrices(w_o: float, J: float, B: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Gamma)``: the exact zero-order-hold step of :func:`eso_system` over ``dt``
    [s] (the matrix exponential of the augmented system)."""
    from scipy.linalg import expm

    A, G = eso_system(w_o, J, B)
    M = np.zeros((5, 5))
    M[:3, :3] = A
    M[:3, 3:] = G
    E = expm(M * dt)
    return E[:3, :3].copy(), E[:3, 3:].copy()


def eso_transfer(w_o: float, beta: float, s):
    """``d_hat/d`` at the complex frequency ``s`` [1/s] (module docstring)."""
    return w_o ** 3 / (s ** 3 + (3 * w_o + beta) * s ** 2 + (3 * w_o ** 2 + 3 * w_o * beta) * s
                       + w_o ** 3)


@njit(cache=True, inline="always")
def eso_estimate(ep, z):
    """``d_hat = J z3`` [N m] of the ESO state ``z = [z1, z2, z3]``."""
    return ep.J * z[2]


@njit(cache=True, inline="always")
def eso_update(ep, z, y, u):
    """Advance ``z`` (in place) over one period with the measured angle ``y`` [rad] and
    the command ``u`` [N m], less the modelled gravity, held."""
    z0, z1, z2 = z[0], z[1], z[2]
    for i in range(3):
        z[i] = (ep.phi[i, 0] * z0 + ep.phi[i, 1] * z1 + ep.phi[i, 2] * z2
                + ep.gam[i, 0] * y + ep.gam[i, 1] * u)


@njit(cache=True, inline="always")
def eso_reset(z, th, om, d_over_J):
    """Start ``z`` at the angle ``th`` [rad], rate ``om`` [rad/s] and ``f = d/J``."""
    z[0] = th
    z[1] = om
    z[2] = d_over_J
