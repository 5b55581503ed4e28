"""The world's numbers: the simulated plant's parameters per joint and its state layout.

Everything here is the machine as built (the truth the controllers estimate), in the
internal unit system (rad, s, N m). The hydraulic slave's own records are
:data:`smcspo.hydraulic_params.CYL_PARAMS` and ``SUP_PARAMS``.
"""

from __future__ import annotations

import numpy as np

from smcspo.paper import N_JOINTS  # noqa: F401  (re-exported for the kernels)

#: One joint of the world: the master device (eq. 38) with the operator's hand, the
#: identified slave (eq. 39, 48), the sensors, the bounds of divergence, and the exact
#: one-period steps (:mod:`smcspo.world.integrators.exact`) of the master with the hand
#: (``F_m``, ``H_m``) and of the identified slave clear of contact (``F_s``, ``H_s``).
WORLD_JOINT = np.dtype([
    # the plants as built [kg m^2, N m s/rad]
    ("J_m", "f8"), ("B_m", "f8"), ("J_s", "f8"), ("B_s", "f8"),
    # the operator's hand impedance [N m/rad, N m s/rad]
    ("K_h", "f8"), ("B_h", "f8"),
    # the angle sensors of both devices: noise std [rad], resolution [rad]
    ("noise_std", "f8"), ("resolution", "f8"),
    # the joint torque sensors of both devices: noise std [N m]
    ("torque_noise_std", "f8"),
    # the hydraulic slave's chamber pressure transducers (a cylinder joint with
    # [hydraulic.transducers]; 0 elsewhere): declared [1 or 0], noise std [Pa],
    # resolution [Pa]
    ("p_declared", "f8"), ("p_noise_std", "f8"), ("p_resolution", "f8"),
    # physical bounds for divergence detection: angle [rad], rate [rad/s]
    ("th_lo", "f8"), ("th_hi", "f8"), ("om_max", "f8"),
    # the master's end stops: range [rad], stiffness [N m/rad], damping [N m s/rad]
    # (the slave's are rows of the obstacle table, smcspo.world.compile.end_stops)
    ("stop_lo_m", "f8"), ("stop_hi_m", "f8"), ("k_stop_m", "f8"), ("b_stop_m", "f8"),
    ("F_m", "f8", (2, 2)), ("H_m", "f8", (2, 3)), ("F_s", "f8", (2, 2)), ("H_s", "f8", (2, 3)),
])

#: Layout of the world state ``x``: 12 joint states, then (hydraulic slave only) the
#: ``N_Z = 9`` valve, chamber and supply states of :mod:`smcspo.world.hydraulics`.
X_TH_M, X_OM_M, X_TH_S, X_OM_S = 0, 3, 6, 9
N_X = 12
X_Z = N_X

#: The adaptive integrator's state ``integ`` (carried from period to period): the step
#: size proposed for the next period [s], the accepted and rejected steps so far.
I_H, I_ACCEPTED, I_REJECTED = 0, 1, 2
N_INTEG = 3
