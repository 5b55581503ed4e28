"""The stations' output limits."""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def saturate(u, limit):
    """Actuator saturation ``|u| <= limit``."""
    if u > limit:
        return limit
    if u < -limit:
        return -limit
    return u
