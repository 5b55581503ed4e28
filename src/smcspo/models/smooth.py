"""Smooth stand-ins for discontinuous friction laws."""

from __future__ import annotations

import numpy as np
from numba import njit

#: Beyond this argument ``tanh(x)`` is 1 to the last bit (``1 - tanh(20) = 8e-18``, below
#: half a unit in the last place of 1): :func:`smooth_sign` skips the evaluation there.
TANH_ONE = 20.0


@njit(cache=True, inline="always")
def smooth_sign(x):
    """``tanh(x)``, returning +/-1 without evaluating it where it is 1 to the last bit.

    Evaluated as ``(1 - e)/(1 + e)`` with ``e = exp(-2|x|)``: one ``exp`` instead of
    libm's ``tanh`` (which calls ``expm1``); the same function to 2e-16 absolute (the
    cancellation in ``1 - e`` near 0 costs relative, not absolute, precision, and the
    smooth Coulomb friction multiplies it by a force)."""
    if x > TANH_ONE:
        return 1.0
    if x < -TANH_ONE:
        return -1.0
    e = np.exp(-2.0 * abs(x))
    t = (1.0 - e) / (1.0 + e)
    return t if x >= 0.0 else -t
