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


@njit(cache=True)
def standard_normal_draws(rng, out):
    """Fill ``out`` (C order) with ``rng``'s standard normal draws, the same numbers, bit
    for bit, as ``rng.standard_normal(out.shape)`` (Numba's port of NumPy's ziggurat on
    the same bit generator): a 30 s run's (30 000, 6) draws in 0.65 ms instead of 1.9 ms,
    which was a fifth of a sweep run."""
    flat = out.reshape(-1)
    for i in range(flat.shape[0]):
        flat[i] = rng.standard_normal()


@njit(cache=True, inline="always")
def saturate(u, limit):
    """Actuator saturation ``|u| <= limit``."""
    if u > limit:
        return limit
    if u < -limit:
        return -limit
    return u
