"""Plants: the master device (eq. 38) and the slave's identified model (eq. 39, 48).

    master:  J_m th_m'' + B_m th_m' = u_m + tau_h          (eq. 38)
    slave:   J_s th_s'' + B_s th_s' = u_s - tau_e          (eq. 39, 48)

The parameters passed here are the *true* plant's (the controllers' model times the
scenario's mismatch). Models never integrate: they return accelerations, and
:mod:`smcspo.sim.world` integrates.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def master_accel(inv_J_m, B_m, om_m, u_m, tau_h):
    """Master joint acceleration, eq. 38 [rad/s^2] (``inv_J_m = 1/J_m``: the hot path
    multiplies)."""
    return (u_m + tau_h - B_m * om_m) * inv_J_m


@njit(cache=True, inline="always")
def identified_slave_accel(inv_J_s, B_s, om_s, u_s, tau_e):
    """Slave joint acceleration on the identified model, eq. 39/48 [rad/s^2]."""
    return (u_s - tau_e - B_s * om_s) * inv_J_s
