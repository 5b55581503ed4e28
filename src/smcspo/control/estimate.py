"""Operator and reaction torques from the perturbation estimates (eq. 34-37).

The slave's perturbation is ``psi_s = -tau_e / J_s`` plus model error, once every
modelled term (damping, gravity) is in the nominal model of eq. 8; hence

    tau_e_hat = -J_s psihat_s        (eq. 36-37, sign made consistent with eq. 39)
    tau_h_hat =  J_m psihat_m        (master, eq. 38: psi_m = tau_h / J_m)

The paper writes eq. 36-37 with the gravity and friction terms added back to
``J psihat``; here they sit in the observer's nominal model ``f(xhat)`` (eq. 8) instead,
so that ``psihat`` holds only what the model leaves out. The two readings give the same
``tau_e_hat`` when the modelled terms agree.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def reaction_torque_hat(J_s, psihat_s):
    """Estimated reaction torque of the environment on the slave [N*m], eq. 36-37."""
    return -J_s * psihat_s


@njit(cache=True, inline="always")
def operator_torque_hat(J_m, psihat_m):
    """Estimated operator torque on the master [N*m]."""
    return J_m * psihat_m
