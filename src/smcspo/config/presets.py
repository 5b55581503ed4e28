"""Preset defaults a scenario file starts from (``preset = "paper"``).

Every preset is a plain nested dict in the scenario file's own format and
units; a file's sections override it key by key (see
:func:`smcspo.config.loader.merge_preset`). This module is the one place the
default values live.

Arrays are ``[base, link2, end_effector]``. The paper's values (Table 2, Table 3,
the joint ranges) are read from :mod:`smcspo.paper`; what the paper does not give
is chosen here, with its reason.

References
----------
Electronics 2018, "Estimated Reaction Force-Based Bilateral Control between
3DOF Master and Hydraulic Slave Manipulators for Dismantlement",
Table 2 (identified plants) and Table 3 (SMCSPO gains).
"""

from __future__ import annotations

import copy
from typing import Any

from smcspo.paper import JOINT_RANGES_DEG, TABLE2, TABLE3

PAPER: dict[str, Any] = {
    "duration_s": 30.0,
    "control_rate_hz": 1000.0,
    "plant_substeps": 10,
    "plant_integrator": "adaptive",
    "plant_tolerance": 1e-7,
    "seed": 0,
    "master": {
        # Table 2, master: J_m (kg m^2), B_m (N m s/rad).
        "inertia": list(TABLE2.J_m),
        "damping": list(TABLE2.B_m),
        "torque_limit_Nm": 200.0,
    },
    "slave": {
        "model": "identified",
        # Table 2, slave: J_s (kg m^2), B_s (N m s/rad).
        "inertia": list(TABLE2.J_s),
        "damping": list(TABLE2.B_s),
        "torque_limit_Nm": 50000.0,
        # Section 4 joint ranges.
        "min_deg": [lo for lo, _ in JOINT_RANGES_DEG],
        "max_deg": [hi for _, hi in JOINT_RANGES_DEG],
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
        # Table 3: k1, k2 (lambda_d = 13), eps0 and alpha3 per joint.
        "slave": {"k1": TABLE3.k1, "k2": TABLE3.k2, "alpha3": list(TABLE3.alpha3),
                  "eps0_deg": TABLE3.eps0_deg},
        # The paper gives no master SPO gains; use the same bandwidth, pole placement
        # (smcspo.paper.DEPARTURES, "Table 3").
        "master": {"lambda_d": TABLE3.lambda_d, "eps0_deg": TABLE3.eps0_deg},
    },
    "controller": {
        # Table 3: c, K per joint, the controller's boundary layer e.
        "c": TABLE3.c,
        "K": list(TABLE3.K),
        "boundary": TABLE3.boundary,
    },
    "sensors": {"noise_std_deg": 0.0, "resolution_deg": 0.0},
    "operator": {"stiffness": 200.0, "damping": 20.0},
}

PRESETS: dict[str, dict[str, Any]] = {"paper": PAPER}
"""All presets by name."""


def preset(name: str) -> dict[str, Any]:
    """A deep copy of the named preset (callers may modify it)."""
    return copy.deepcopy(PRESETS[name])
