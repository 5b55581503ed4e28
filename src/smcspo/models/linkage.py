"""Cylinder linkages and link gravity of the hydraulic joints (eq. 2-4).

Each of ``link2`` and ``end_effector`` is driven by a cylinder pinned between a point
at distance ``a`` from the joint axis on one body and a point at distance ``b`` on the
other, the angle between the two arms being ``th + phi0``. By the law of cosines the
pin-to-pin length and the moment arm are

    L(th) = sqrt(a^2 + b^2 - 2 a b cos(th + phi0))            [m]
    r(th) = dL/dth = a b sin(th + phi0) / L(th)                [m]

so the piston position is ``x = L(th) - L0`` (``L0``: retracted pin length), the piston
speed ``x' = r(th) th'`` and the joint torque of a cylinder force ``F`` is ``F r(th)``
(virtual work). For ``0 < th + phi0 < pi``, ``r > 0``: extending the cylinder turns the
joint positively.

Gravity (eq. 3, 4), written as ``tau_g = g_amp cos(th + g_phase)`` like the SPO's
nominal model: link2 ``M L g cos th`` (phase 0), end effector ``0.5 M L g sin th``
(phase -pi/2); the base turns about the vertical axis and has none.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT



@njit(cache=True, inline="always")
def cylinder_length(a, b, phi0, th):
    """Pin-to-pin cylinder length ``L(th)`` [m] (law of cosines)."""
    return np.sqrt(a * a + b * b - 2.0 * a * b * np.cos(th + phi0))


@njit(cache=True, inline="always")
def moment_arm(a, b, phi0, th):
    """Moment arm ``r(th) = dL/dth = a b sin(th + phi0) / L`` [m]: joint torque per
    newton of cylinder force and piston speed per rad/s of joint rate."""
    return a * b * np.sin(th + phi0) / cylinder_length(a, b, phi0, th)


@njit(cache=True, inline="always")
def moment_arm_slope(a, b, phi0, th):
    """``dr/dth = (a b cos(th + phi0) - r^2) / L`` [m/rad]; gives the velocity-product
    term ``M_p r r' th'^2`` of the piston's reflected inertia."""
    L = cylinder_length(a, b, phi0, th)
    r = a * b * np.sin(th + phi0) / L
    return (a * b * np.cos(th + phi0) - r * r) / L


@njit(cache=True, **NO_REFCOUNT)
def joint_angle_at_length(a, b, phi0, L):
    """Inverse of :func:`cylinder_length` on the branch ``0 <= th + phi0 <= pi`` [rad]."""
    c = (a * a + b * b - L * L) / (2.0 * a * b)
    c = min(1.0, max(-1.0, c))
    return np.arccos(c) - phi0
