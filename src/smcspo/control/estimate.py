"""Operator and reaction torques from the perturbation estimates (eq. 34-37).

The slave's perturbation is ``psi_s = -tau_e / J_s`` plus model error, once every
modelled term (damping, gravity) is in the nominal model of eq. 8; hence

    tau_e_hat = -J_s psihat_s        (eq. 36-37, sign made consistent with eq. 39)
    tau_h_hat =  J_m psihat_m        (master, eq. 38: psi_m = tau_h / J_m)

The paper writes eq. 36-37 with the gravity and friction terms added back to
``J psihat``; here they sit in the observer's nominal model ``f(xhat)`` (eq. 8) instead,
so that ``psihat`` holds only what the model leaves out. The two readings give the same
``tau_e_hat`` when the modelled terms agree.

Each station reports its estimate by its estimator (``[estimator.*]``): the SPO's
``J psihat`` by default, a disturbance observer (:mod:`smcspo.control.dob`) on the
same model and the SPO's rate estimate, a linear extended state observer
(:mod:`smcspo.control.eso`) on the measured angle, a torque sensor through a low pass
(:mod:`smcspo.control.torque_sensor`), or, on the hydraulic slave's cylinder joints with
pressure transducers, the pressure-derived reaction torque (``kind = "pressure"``:
**uses pressure transducers, not sensorless**; :func:`pressure_update`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo.control.dob import dob_estimate, dob_update
from smcspo.control.eso import eso_estimate, eso_update
from smcspo.control.interface import pressure_joint_torque
from smcspo.control.params import EST_DOB, EST_ESO, EST_PRESSURE, EST_SENSOR
from smcspo.control.torque_sensor import sensor_update
from smcspo.models.gravity import gravity_torque


@njit(cache=True, inline="always")
def reaction_torque_hat(d_hat):
    """Estimated reaction torque of the environment on the slave [N*m], eq. 36-37, from
    the slave's estimate ``d_hat`` of the external torque along positive motion."""
    return -d_hat


@njit(cache=True, inline="always")
def operator_torque_hat(d_hat):
    """Estimated operator torque on the master [N*m] from the master's ``d_hat``."""
    return d_hat


@njit(cache=True, inline="always")
def external_torque_hat(p, S, j, psi, om):
    """The station's estimate of the external torque ``d`` along positive motion in
    ``J th'' + B th' = u + d`` [N m], by its estimator ``p.estimator``: the SPO's
    ``J psihat`` (``EST_SPO``, eq. 34-37), the disturbance observer's (``EST_DOB``,
    :mod:`smcspo.control.dob`, on the rate estimate ``om``), the ESO's ``J z3``
    (``EST_ESO``) or the torque sensor's filtered reading (``EST_SENSOR``). ``p``: the
    station's joint record; ``S``: its state record (``S.estimator``, ``S.eso``); ``psi``:
    the SPO's ``psihat`` [rad/s^2].

    A new estimator adds its kind here, its block module, its parameter record and its
    ``[estimator.*]`` key.
    """
    if p.estimator == EST_DOB:
        return dob_estimate(p.dob, S.estimator[j], om)
    if p.estimator == EST_ESO:
        return eso_estimate(p.eso, S.eso[j])
    if p.estimator == EST_SENSOR:
        return S.estimator[j]
    return p.spo.J * psi


@njit(cache=True, inline="always")
def update_estimator(p, S, j, th, om, u, y, d_meas):
    """Advance the station's estimator over the period (the SPO advances itself): ``th``,
    ``om`` the SPO's estimates at the period's start [rad, rad/s], ``u`` the applied
    command [N m], less the modelled gravity (the nominal model of eq. 8), ``y`` the
    measured angle [rad], ``d_meas`` the torque sensor's reading of ``d`` [N m]."""
    if p.estimator == EST_DOB:
        sp = p.spo
        dob_update(p.dob, S.estimator, j, om, u - gravity_torque(sp.g_amp, sp.g_phase, th))
    elif p.estimator == EST_ESO:
        sp = p.spo
        z = S.eso[j]
        eso_update(p.eso, z, y, u - gravity_torque(sp.g_amp, sp.g_phase, z[0]))
    elif p.estimator == EST_SENSOR:
        sensor_update(p.sensor, S.estimator, j, d_meas)


@njit(cache=True, inline="always")
def pressure_update(p, S, j, om, y, p_meas):
    """The slave station's pressure transducers of joint ``j`` over the period, when
    declared (``p.pressure.declared``): filter the readings ``p_meas = [p1, p2]`` [Pa abs]
    (first order, ``decay``; the first sample starts the filter), then advance the
    pressure-derived estimate, a disturbance observer (:mod:`smcspo.control.dob`) on

        J th'' + tau_g(th) = T_p + d,    T_p = r (A1 p1 - A2 p2 - F_seal)

    (:func:`smcspo.control.interface.pressure_joint_torque`, the believed areas, seal
    friction and linkage; ``J`` the believed mechanical inertia, ``tau_g`` the believed
    gravity, eq. 3-4), so that ``-d_hat`` is the reaction torque ``tau_e`` (eq. 39) the
    pressures show: **uses pressure transducers, not sensorless**. ``om``: the SPO's
    rate estimate at the period's start [rad/s]; ``y``: the measured angle [rad].
    Returns the filtered ``(p1, p2)`` [Pa abs]."""
    pp = p.pressure
    tr = S.transducers
    for i in range(2):
        m = p_meas[i]
        z = tr.p[j, i]
        tr.p[j, i] = m if z != z else m + pp.decay * (z - m)
    p1 = tr.p[j, 0]
    p2 = tr.p[j, 1]
    T = pressure_joint_torque(p.interface, y, om, p1, p2)
    dob_update(pp.dob, tr.est, j, om, T - gravity_torque(pp.g_amp, pp.g_phase, y))
    return p1, p2


@njit(cache=True, inline="always")
def pressure_reaction_hat(p, S, j, om):
    """The pressure-derived reaction torque ``tau_e`` estimate [N m] (eq. 39's sign) of
    joint ``j`` of the slave station from its filter state and the rate ``om``; NaN
    without transducers."""
    if p.pressure.declared > 0.0:
        return reaction_torque_hat(dob_estimate(p.pressure.dob, S.transducers.est[j], om))
    return np.nan


@njit(cache=True, inline="always")
def slave_external_torque_hat(p, S, j, psi, om):
    """:func:`external_torque_hat` of the slave station, which may also report its
    pressure-derived estimate (``EST_PRESSURE``; the master's records have no
    transducers)."""
    if p.estimator == EST_PRESSURE:
        return dob_estimate(p.pressure.dob, S.transducers.est[j], om)
    return external_torque_hat(p, S, j, psi, om)
