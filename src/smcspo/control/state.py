"""Housekeeping of the stations' state."""

from __future__ import annotations

from numba import njit

#: States smaller than this are set to 0 after each period [rad, rad/s, N*m...].
TINY = 1e-100


@njit(cache=True, inline="always")
def flush_tiny(a):
    """Set the magnitudes below :data:`TINY` in the 1-D array ``a`` to exactly 0.

    A joint at rest decays towards 0 exponentially and its states would end in the
    subnormal range (below 2.2e-308), where floating-point arithmetic is one to two
    orders of magnitude slower; 1e-100 rad is physically nothing, and every product of
    such a value with the loop's coefficients stays a normal number.
    """
    for i in range(a.shape[0]):
        v = a[i]
        a[i] = 0.0 if abs(v) < TINY else v


@njit(cache=True, inline="always")
def flush_tiny_rows(a):
    """:func:`flush_tiny` on every row of the 2-D array ``a``."""
    for i in range(a.shape[0]):
        flush_tiny(a[i])
