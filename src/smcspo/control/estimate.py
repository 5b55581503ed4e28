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
``J psihat`` by default, or a disturbance observer (:mod:`smcspo.control.dob`) on the
same model and the SPO's rate estimate.
"""

from __future__ import annotations

from numba import njit

from smcspo.control.dob import dob_estimate, dob_update
from smcspo.control.params import EST_DOB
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
def external_torque_hat(p, est, j, psi, om):
    """The station's estimate of the external torque ``d`` along positive motion in
    ``J th'' + B th' = u + d`` [N m], by its estimator ``p.estimator``: the SPO's
    ``J psihat`` (``EST_SPO``, eq. 34-37) or the disturbance observer's (``EST_DOB``,
    :mod:`smcspo.control.dob`, on the rate estimate ``om``). ``p``: the station's joint
    record; ``est``: its estimators' states; ``psi``: the SPO's ``psihat`` [rad/s^2].

    A new estimator adds its kind here, its block module, its parameter record and its
    ``[estimator.*]`` key.
    """
    if p.estimator == EST_DOB:
        return dob_estimate(p.dob, est[j], om)
    return p.spo.J * psi


@njit(cache=True, inline="always")
def update_estimator(p, est, j, th, om, u):
    """Advance the station's estimator over the period (the SPO advances itself): ``th``,
    ``om`` the SPO's estimates at the period's start [rad, rad/s], ``u`` the applied
    command [N m], less the modelled gravity (the nominal model of eq. 8)."""
    if p.estimator == EST_DOB:
        sp = p.spo
        dob_update(p.dob, est, j, om, u - gravity_torque(sp.g_amp, sp.g_phase, th))
