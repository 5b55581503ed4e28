"""Disturbance observer (DOB): the torque a joint's model leaves unexplained, through a
first-order low pass (Ohnishi, Shibata & Murakami 1996; as a reaction force observer,
Murakami, Yu & Ohnishi 1993).

For the joint model ``J th'' + B th' = u + d`` with ``d`` the external torque (the
operator's ``tau_h`` on the master, eq. 38; ``-tau_e`` on the slave, eq. 39), the
estimate is

    d_hat = g/(s + g) (J s om + B om - u) = z + J g om,
    z' = g (B om - u - J g om - z),

which avoids differentiating the rate ``om``. With the true rate and model,
``d_hat/d = g/(s + g)`` exactly. Here ``om`` is the station's SPO rate estimate
``xhat2`` and ``z`` is advanced once a period with ``om`` and ``u`` held (the exact
zero-order-hold step, ``decay = exp(-g dt)``).

Parameters: a ``DOB_PARAMS`` record (:mod:`smcspo.control.params`): ``g`` [1/s], the
model ``J`` [kg m^2], ``B`` [N m s/rad], ``decay`` [-].
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def dob_estimate(dp, z, om):
    """``d_hat = z + J g om`` [N m]: the external torque along positive motion."""
    return z + dp.J * dp.g * om


@njit(cache=True, inline="always")
def dob_update(dp, z, j, om, u):
    """Advance ``z[j]`` over one period with the rate ``om`` [rad/s] and the applied
    command ``u`` [N m] held (the filter's exact step)."""
    w = dp.B * om - u - dp.J * dp.g * om
    z[j] = w + dp.decay * (z[j] - w)
