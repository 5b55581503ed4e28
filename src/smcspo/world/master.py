"""The master device (eq. 38) held by the operator's hand, over one control period.

The hand is a spring-damper to the intended motion (:mod:`smcspo.world.operator`), so
the master with the hand is linear and takes one exact step per period
(:mod:`smcspo.world.integrators.exact`) on both slave models.
"""

from __future__ import annotations

from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT
from smcspo.world.integrators.exact import exact_step
from smcspo.world.params import N_JOINTS, X_OM_M, X_TH_M


@njit(cache=True, inline="always", **NO_REFCOUNT)
def integrate_masters(P, stage, x, u_m):
    """Advance every master (eq. 38) with the operator's hand over one period, exactly:
    ``v = u_m + K_h q + B_h q'`` on the model ``J_m th'' + (B_m + B_h) th' + K_h th = v``."""
    for j in range(N_JOINTS):
        p = P[j]
        K_h = p.K_h
        B_h = p.B_h
        u = u_m[j]
        a, b = exact_step(p.F_m, p.H_m, x[X_TH_M + j], x[X_OM_M + j],
                          u + K_h * stage[0, j, 0] + B_h * stage[1, j, 0],
                          u + K_h * stage[0, j, 1] + B_h * stage[1, j, 1],
                          u + K_h * stage[0, j, 2] + B_h * stage[1, j, 2])
        x[X_TH_M + j] = a
        x[X_OM_M + j] = b
