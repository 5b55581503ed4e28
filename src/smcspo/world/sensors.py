"""Sensors: position measurement with noise and quantisation."""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo.world.params import N_JOINTS, X_TH_M, X_TH_S


@njit(cache=True, inline="always")
def measure(theta, noise_std, resolution, draw):
    """Measured angle [rad]: ``theta`` plus Gaussian noise ``noise_std * draw`` (``draw`` a
    standard normal draw), rounded to the transducer's ``resolution`` (0: none)."""
    y = theta + noise_std * draw
    if resolution > 0.0:
        y = resolution * np.round(y / resolution)
    return y


@njit(cache=True, inline="always")
def sense_angles(P, x, draws, y_m, y_s):
    """The angles both devices' sensors report at the period's start [rad]: ``y_m`` of
    the master, ``y_s`` of the slave (``WORLD_JOINT`` records ``P``, world state ``x``,
    standard normal ``draws = [master x3, slave x3]``)."""
    for j in range(N_JOINTS):
        p = P[j]
        y_m[j] = measure(x[X_TH_M + j], p.noise_std, p.resolution, draws[j])
        y_s[j] = measure(x[X_TH_S + j], p.noise_std, p.resolution, draws[N_JOINTS + j])


@njit(cache=True)
def standard_normal_draws(rng, out):
    """Fill ``out`` (C order) with ``rng``'s standard normal draws, the same numbers, bit
    for bit, as ``rng.standard_normal(out.shape)`` (Numba's port of NumPy's ziggurat on
    the same bit generator), about three times faster than NumPy's call for one run's
    draws (docs/performance.md)."""
    flat = out.reshape(-1)
    for i in range(flat.shape[0]):
        flat[i] = rng.standard_normal()
