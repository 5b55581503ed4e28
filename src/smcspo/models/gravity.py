"""Link gravity torque of eq. 2-4, shared by the physical slave (the plant) and the
controllers' nominal model (eq. 8), so both use one formula."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def gravity_torque(g_amp, g_phase, th):
    """Gravity torque ``g_amp cos(th + g_phase)`` [N m]: eq. 3, ``M L g cos th``
    (``g_phase = 0``); eq. 4, ``0.5 M L g sin th`` (``g_phase = -pi/2``); none on the
    identified model (``g_amp = 0``, where the cosine is skipped: it would be most of the
    observers' cost)."""
    if g_amp == 0.0:
        return 0.0
    return g_amp * np.cos(th + g_phase)
