"""Sensors: position measurement with noise and quantisation; joint torque sensors with
noise (read by the stations' ``"sensor"`` estimator, :mod:`smcspo.control.torque_sensor`);
the hydraulic slave's chamber pressure transducers with noise and quantisation
(``[hydraulic.transducers]``)."""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo.world.environment import contact_torque
from smcspo.world.operator import hand_torque
from smcspo.world.hydraulics import Z_CYL, Z_P1
from smcspo.world.params import N_JOINTS, X_OM_M, X_OM_S, X_TH_M, X_TH_S, X_Z

#: First column of the pressure transducers' draws in a row of noise draws (after the
#: angle sensors' and the torque sensors', :func:`smcspo.world.compile.noise_columns`).
PRESSURE_DRAWS = 4 * N_JOINTS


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


@njit(cache=True, inline="always")
def sense_torques(P, obstacles, stage, x, draws, d_m, d_s):
    """The external torque on each device along its positive motion, as its joint torque
    sensor reports it at the period's start [N m]: ``d_m = tau_h`` on the master (eq.
    38), ``d_s = -tau_e`` on the slave (eq. 39; the obstacles', end stops' and injected
    torques), plus ``torque_noise_std`` times the draws ``[6 + j]``, ``[9 + j]`` when the
    torque sensors are noisy (``draws`` then has 12 entries). ``stage``: the period's
    operator and injected inputs (:func:`smcspo.world.inputs.world_inputs`)."""
    for j in range(N_JOINTS):
        p = P[j]
        d_m[j] = hand_torque(p.K_h, p.B_h, stage[0, j, 0], stage[1, j, 0], x[X_TH_M + j],
                             x[X_OM_M + j])
        d_s[j] = -(contact_torque(obstacles, j, x[X_TH_S + j], x[X_OM_S + j]) + stage[2, j, 0])
        if p.torque_noise_std > 0.0:
            d_m[j] += p.torque_noise_std * draws[2 * N_JOINTS + j]
            d_s[j] += p.torque_noise_std * draws[3 * N_JOINTS + j]


@njit(cache=True, inline="always")
def sense_pressures(P, x, draws, p_s):
    """The chamber pressures the hydraulic slave's transducers report at the period's
    start [Pa abs]: ``p_s[j] = [p1, p2]`` of each cylinder joint ``j`` that has them
    (``p_declared``; rows 1, 2, the others left alone), the world's ``p1``, ``p2`` plus
    ``p_noise_std`` times the
    draws ``[PRESSURE_DRAWS + 2 k + i]`` when noisy (``draws`` then has 16 entries),
    rounded to ``p_resolution`` (0: none) as :func:`measure` does the angles."""
    for k in range(2):
        j = k + 1
        p = P[j]
        if not p.p_declared > 0.0:
            continue
        o = X_Z + Z_CYL * k + Z_P1
        for i in range(2):
            d = draws[PRESSURE_DRAWS + 2 * k + i] if p.p_noise_std > 0.0 else 0.0
            p_s[j, i] = measure(x[o + i], p.p_noise_std, p.p_resolution, d)


@njit(cache=True)
def standard_normal_draws(rng, out):
    """Fill ``out`` (C order) with ``rng``'s standard normal draws, the same numbers, bit
    for bit, as ``rng.standard_normal(out.shape)`` (Numba's port of NumPy's ziggurat on
    the same bit generator), about three times faster than NumPy's call for one run's
    draws (docs/performance.md)."""
    flat = out.reshape(-1)
    for i in range(flat.shape[0]):
        flat[i] = rng.standard_normal()
