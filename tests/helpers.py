"""What several test modules share: scenario texts and small reference integrators."""

from __future__ import annotations

import math

import numpy as np

#: The end effector's move of the paper's Fig. 11, for ``duration_s = {T}``.
EE_MOVE = """
name = "ee"
duration_s = {T}
[[operator.moves]]
joint = "end_effector"
times_s = [0.0, 14.0, 28.0]
angles_deg = [0.0, 81.0, 0.0]
"""

#: The slave pushes into an object at 30 deg and holds: the operator leans 5 deg past it.
CONTACT = """
name = "contact"
duration_s = 12.0
[impedance]
damping = 300.0
force_scale = {kf}
[[operator.moves]]
joint = "link2"
times_s = [0.0, 1.0, 5.0]
angles_deg = [20.0, 20.0, 35.0]
[[environment.obstacles]]
joint = "link2"
position_deg = 30.0
side = "above"
stiffness = 2.0e4
damping = 500.0
"""


def damped(th0, zeta_w, wd):
    """Free response from rest of ``th'' + 2 zeta_w th' + (zeta_w^2 + wd^2) th = 0``."""
    return lambda t: th0 * math.exp(-zeta_w * t) * (math.cos(wd * t) + zeta_w / wd * math.sin(wd * t))


def hold_still():
    """Knot tables of an operator whose intention stays at 0 on every joint."""
    return np.zeros((3, 1)), np.zeros((3, 1)), np.ones(3, np.int64), np.zeros(3, np.int64)


def rk4_step(f, t, x, h):
    """One classical RK4 step of ``x' = f(t, x)`` (a fine reference for the plants)."""
    s1 = f(t, x)
    s2 = f(t + h / 2, x + h / 2 * s1)
    s3 = f(t + h / 2, x + h / 2 * s2)
    s4 = f(t + h, x + h * s3)
    return x + h / 6 * (s1 + 2 * s2 + 2 * s3 + s4)
