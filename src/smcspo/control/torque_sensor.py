"""A joint torque sensor as the torque estimator: the upper bound that sensorless
estimation is measured against.

The device's sensor reports the external torque ``d`` along positive motion (the
operator's ``tau_h`` on the master; ``-tau_e`` on the slave) with its noise
(:func:`smcspo.world.sensors.sense_torques`); the station passes it through a
first-order low pass at the bandwidth ``g`` [1/s],

    d_hat = g/(s + g) d_meas,

advanced by its exact step with the sample held (``decay = exp(-g dt)``). Parameters: a
``SENSOR_PARAMS`` record (:mod:`smcspo.control.params`).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def sensor_update(sp, z, j, d_meas):
    """Advance the filter ``z[j]`` [N m] over one period on the sample ``d_meas`` [N m]."""
    z[j] = d_meas + sp.decay * (z[j] - d_meas)
