"""Preset defaults a scenario file starts from (``preset = "paper"``).

Every preset is a plain nested dict in the scenario file's own format and
units; a file's sections override it key by key (see
:func:`smcspo.config.loader.merge_preset`). This module is the one place the
default values live.

Arrays are ``[base, link2, end_effector]``. The paper's Tables 2 and 3 list
rows in the order end effector, 2nd link, base, so they appear reversed here.

References
----------
Electronics 2018, "Estimated Reaction Force-Based Bilateral Control between
3DOF Master and Hydraulic Slave Manipulators for Dismantlement",
Table 2 (identified plants) and Table 3 (SMCSPO gains).
"""

from __future__ import annotations

import copy
from typing import Any

PAPER: dict[str, Any] = {
    "duration_s": 30.0,
    "control_rate_hz": 1000.0,
    "plant_substeps": 10,
    "plant_integrator": "adaptive",
    "plant_tolerance": 1e-7,
    "seed": 0,
    "master": {
        # Table 2, master: J_m (kg m^2), B_m (N m s/rad).
        "inertia": [0.74, 1.5, 1.35135],
        "damping": [3.99, 3.99, 3.99],
        "torque_limit_Nm": 200.0,
    },
    "slave": {
        "model": "identified",
        # Table 2, slave: J_s (kg m^2), B_s (N m s/rad).
        "inertia": [355.91, 59.52, 303.26],
        "damping": [2214.0, 5241.66, 17355.5],
        "torque_limit_Nm": 50000.0,
        # Section 4 joint ranges: base 0-360 deg, 2nd link and end effector 0-90 deg.
        "min_deg": [0.0, 0.0, 0.0],
        "max_deg": [360.0, 90.0, 90.0],
    },
    "mismatch": {
        "slave_inertia": 1.0,
        "slave_damping": 1.0,
        "master_inertia": 1.0,
        "master_damping": 1.0,
    },
    "impedance": {
        # Not given in the paper (eq. 40): a light target inertia, moderate damping,
        # no spring, force scale 1 as in the paper.
        "inertia": 2.0,
        "damping": 50.0,
        "stiffness": 0.0,
        "force_scale": 1.0,
        "reference_deg": 0.0,
    },
    "observer": {
        # Table 3: k1 = 39, k2 = 507 (lambda_d = 13), eps0 = 1 deg,
        # alpha3 = 4.08 (end effector), 10 (2nd link), 2.58 (base).
        "slave": {"k1": 39.0, "k2": 507.0, "alpha3": [2.58, 10.0, 4.08], "eps0_deg": 1.0},
        # The paper gives no master SPO gains; use the same bandwidth, pole placement.
        "master": {"lambda_d": 13.0, "eps0_deg": 1.0},
    },
    "controller": {
        # Table 3: c = 13, K = 25 (end effector), 250 (2nd link), 8 (base), e = 1.
        "c": 13.0,
        "K": [8.0, 250.0, 25.0],
        "boundary": 1.0,
    },
    "sensors": {"noise_std_deg": 0.0, "resolution_deg": 0.0},
    "operator": {"stiffness": 200.0, "damping": 20.0},
}

PRESETS: dict[str, dict[str, Any]] = {"paper": PAPER}
"""All presets by name."""


def preset(name: str) -> dict[str, Any]:
    """A deep copy of the named preset (callers may modify it)."""
    return copy.deepcopy(PRESETS[name])
