"""The arm as the console draws it: forward kinematics of the paper's three joints and
the geometry of the obstacles and torque arrows, as plain arrays (no server, no GUI).

The joints (paper Fig. 3-4, Section 2): the base turns about the vertical axis (AC
servo motor); the 2nd link and the end effector turn in the vertical plane the base
sets (hydraulic cylinders). Angle conventions follow the gravity terms of the model:

- ``base``: azimuth about +z, rad;
- ``link2``: elevation above the horizontal (eq. 3's gravity ``M2 L2 g cos th2`` is
  largest with the link horizontal, at 0);
- ``end_effector``: measured from the downward vertical (eq. 4's gravity
  ``0.5 M3 L3 g sin th3`` is zero with the end effector hanging, at 0), in the arm's
  plane and not relative to the 2nd link (eq. 4 has no ``th2`` in it).

Lengths: the paper gives none in numbers. ``L2`` is "the length from joint to the centre
of mass of the second link" and ``L3`` "the length of the end effector" (Section 2,
after eq. 4); their values are the model's, ``hydraulic.links.length_m`` of the
scenario (:class:`smcspo.config.hydraulic.LinksConfig`, defaults from
:data:`smcspo.hydraulic_params._LINKS`: 0.5 m and 0.8 m). The 2nd link is drawn
``2 L2`` long (a uniform link has its centre of mass at half its length). The base
column's height is not in the paper nor in the model (it has no dynamics in eq. 2): it
is :data:`BASE_HEIGHT_M`, for display only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from smcspo.paper import JOINTS

#: Height of the base column's top (the 2nd link's pivot) above the floor, m. Display
#: only: neither the paper nor the model gives it.
BASE_HEIGHT_M = 0.4
#: Length, m, that the largest |torque| of a run is drawn with (arrows scale linearly).
ARROW_MAX_M = 0.35


@dataclass(frozen=True)
class ArmGeometry:
    """Lengths of the drawn arm [m]: base column, 2nd link (pivot to elbow), end
    effector (elbow to tip)."""

    base_height_m: float
    link2_m: float
    end_effector_m: float

    @classmethod
    def from_scenario(cls, scenario: Mapping | None = None) -> "ArmGeometry":
        """From a scenario's dict (``scenario.json``): its
        ``slave.hydraulic.links.length_m`` if it has one, else the model's defaults
        (module docstring)."""
        from smcspo.config.hydraulic import LinksConfig

        lengths = LinksConfig().length_m
        hyd = ((scenario or {}).get("slave") or {}).get("hydraulic") or {}
        lengths = tuple((hyd.get("links") or {}).get("length_m") or lengths)
        return cls(BASE_HEIGHT_M, 2.0 * float(lengths[0]), float(lengths[1]))


def _radial(th_base: float) -> np.ndarray:
    return np.array([math.cos(th_base), math.sin(th_base), 0.0])


def forward(g: ArmGeometry, theta_rad) -> np.ndarray:
    """Points of the arm, shape (4, 3) [m]: foot of the base, 2nd link's pivot, elbow
    (2nd link's end, the end effector's pivot), tip of the end effector."""
    th1, th2, th3 = (float(v) for v in theta_rad)
    r, z = _radial(th1), np.array([0.0, 0.0, 1.0])
    foot = np.zeros(3)
    pivot = foot + g.base_height_m * z
    elbow = pivot + g.link2_m * (math.cos(th2) * r + math.sin(th2) * z)
    tip = elbow + g.end_effector_m * (math.sin(th3) * r - math.cos(th3) * z)
    return np.stack([foot, pivot, elbow, tip])


def tangent(g: ArmGeometry, theta_rad, joint: str) -> tuple[np.ndarray, np.ndarray]:
    """Where a torque on ``joint`` is drawn and which way is positive: ``(point, unit
    vector)``, the point at the end of the link the joint turns, the vector the way that
    end moves when the joint's angle grows (so a positive torque's arrow points there)."""
    th1, th2, th3 = (float(v) for v in theta_rad)
    p = forward(g, theta_rad)
    r, z = _radial(th1), np.array([0.0, 0.0, 1.0])
    if joint == "base":
        return p[3], np.array([-math.sin(th1), math.cos(th1), 0.0])
    if joint == "link2":
        return p[2], -math.sin(th2) * r + math.cos(th2) * z
    if joint == "end_effector":
        return p[3], math.cos(th3) * r + math.sin(th3) * z
    raise ValueError(f"joint {joint!r}: expected one of {', '.join(JOINTS)}")


def joint_axis(theta_rad, joint: str) -> np.ndarray:
    """Unit vector of ``joint``'s axis of rotation (right-handed: the angle grows
    counter-clockwise seen from its tip)."""
    th1 = float(theta_rad[0])
    if joint == "base":
        return np.array([0.0, 0.0, 1.0])
    # link2 and end effector turn in the vertical plane through the base's azimuth, both
    # growing upward/outward: about minus the plane's normal z x r
    return np.array([math.sin(th1), -math.cos(th1), 0.0])


def torque_arrow(g: ArmGeometry, theta_rad, joint: str, tau: float,
                 tau_max: float, offset_m: float = 0.0) -> np.ndarray:
    """The arrow of a torque ``tau`` [N m] on ``joint``, shape (2, 3): from the link's
    end (:func:`tangent`), moved ``offset_m`` along the joint's axis (so that the true
    torque and its estimate are side by side), ``ARROW_MAX_M * tau / tau_max`` long."""
    p, d = tangent(g, theta_rad, joint)
    p = p + offset_m * joint_axis(theta_rad, joint)
    length = ARROW_MAX_M * (tau / tau_max if tau_max > 0 else 0.0)
    return np.stack([p, p + length * d])


def obstacle_wall(g: ArmGeometry, theta_rad, obstacle: Mapping) -> np.ndarray:
    """An obstacle (``environment.obstacles[i]``: a one-sided wall on one joint at
    ``position_deg``) as a segment, shape (2, 3): the line that joint's link lies on
    when contact begins, 1.25 times the link's length (the base's wall: the vertical
    half-plane at that azimuth, drawn at the pivot's height)."""
    th = np.array(theta_rad, dtype=float)
    j = JOINTS.index(obstacle["joint"])
    th[j] = math.radians(float(obstacle["position_deg"]))
    p = forward(g, th)
    if j == 0:
        a, b = p[1] - [0, 0, g.base_height_m * 0.5], p[1] + 1.25 * g.link2_m * _radial(th[0])
    elif j == 1:
        a, b = p[1], p[1] + 1.25 * (p[2] - p[1])
    else:
        a, b = p[2], p[2] + 1.25 * (p[3] - p[2])
    return np.stack([a, b])
