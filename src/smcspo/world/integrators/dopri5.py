"""Dormand-Prince 5(4): an embedded explicit Runge-Kutta pair with error control, the pair
of SciPy's ``RK45`` (Dormand & Prince 1980; Hairer, Norsett & Wanner, Solving ODEs I,
II.4-II.5). The tableau and the step-size control's constants; the stage loop that uses
them is :func:`smcspo.world.hydraulic.integrate_hydraulic_world`.
"""

from __future__ import annotations

import numpy as np

#: Dormand-Prince 5(4) (Dormand & Prince 1980; Hairer, Norsett & Wanner, Solving ODEs I,
#: Table II.5.2): nodes, stage matrix, 5th-order weights (the last stage is evaluated at
#: the new state: first same as last) and the error weights ``b - b_hat``.
DP5_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
DP5_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
])
DP5_E = np.array([71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525,
                  -1 / 40])
#: Step-size control (Hairer et al., II.4): safety factor, bounds of the change per step.
SAFETY, FAC_MIN, FAC_MAX = 0.9, 0.2, 5.0
#: An error estimate at most this small grows the step by ``FAC_MAX`` for certain
#: (``SAFETY err^(-1/5) >= 1.01 FAC_MAX``): the power need not be evaluated.
ERR_GROWS_MOST = 0.95 * (SAFETY / FAC_MAX) ** 5
#: A period that needs more steps than this, or a step shorter than ``H_MIN dt``, is a
#: singular plant: the supply pressure is set to NaN, which the loop reports as diverged.
MAX_STEPS, H_MIN = 100000, 1e-12
