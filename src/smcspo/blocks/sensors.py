"""Sensors and actuators: position measurement with noise and quantisation, and
actuator saturation."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def measure(theta, noise_std, resolution, z):
    """Measured angle [rad]: ``theta`` plus Gaussian noise ``noise_std * z`` (``z`` a
    standard normal draw), rounded to the transducer's ``resolution`` (0: none)."""
    y = theta + noise_std * z
    if resolution > 0.0:
        y = resolution * np.round(y / resolution)
    return y


@njit(cache=True, inline="always")
def saturate(u, limit):
    """Actuator saturation ``|u| <= limit``."""
    if u > limit:
        return limit
    if u < -limit:
        return -limit
    return u
