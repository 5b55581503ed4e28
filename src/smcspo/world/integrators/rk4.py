"""Classical Runge-Kutta of order 4 (Kutta 1901; Hairer, Norsett & Wanner, Solving ODEs I,
Table II.1.2)."""

from __future__ import annotations

import numpy as np

#: Classical RK4's stage matrix (its weights are applied as ``h/6 (k1 + 2 k2 + 2 k3 +
#: k4)``, its stage times are those of ``stage[2]``).
RK4_A = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.0]])
