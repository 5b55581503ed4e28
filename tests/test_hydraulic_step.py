"""The hydraulic slave's right-hand side as the integrator steps it
(:mod:`smcspo.world.hydraulics`): the link's gravity torque taken from the linkage's
angle by angle addition is eq. 3-4's ``g_amp cos(th + g_phase)``."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from smcspo.hydraulic_params import HydraulicSlaveParams, compile_hydraulic_params
from smcspo.models.gravity import gravity_torque
from smcspo.world import hydraulics as hy


def _plants():
    """The default slave, and one whose linkages are mounted 25 and -40 deg off theirs
    (another ``phi0``: the angle addition's constants must follow the mount)."""
    p = HydraulicSlaveParams()
    yield p
    joints = {}
    for name, dphi in (("link2", 25.0), ("end_effector", -40.0)):
        jp = getattr(p, name)
        g = dataclasses.replace(jp.linkage, phi0=jp.linkage.phi0 + math.radians(dphi))
        joints[name] = dataclasses.replace(jp, linkage=g)
    yield dataclasses.replace(p, **joints)


@pytest.mark.parametrize("plant", list(_plants()), ids=["default", "remounted"])
def test_gravity_by_angle_addition_is_eq_3_4(plant):
    cyl, _ = compile_hydraulic_params(plant)
    for k in range(2):
        c = cyl[k]
        assert c.g_amp != 0.0
        for th in np.linspace(-math.pi, math.pi, 721):
            tau_g = hy.piston_kinematics(c, th, 0.3)[4]
            # to round-off of the amplitude: cos(th + phi0 + (g_phase - phi0)) in other
            # roundings, never another torque
            assert tau_g == pytest.approx(gravity_torque(c.g_amp, c.g_phase, th),
                                          abs=1e-13 * abs(c.g_amp))


def test_gravity_by_angle_addition_is_not_another_phase():
    # negative control: constants of another phase give another torque
    cyl, _ = compile_hydraulic_params(HydraulicSlaveParams())
    c = cyl[0].copy()
    c["g_sin"] = c["g_amp"] * math.sin(c["g_phase"] - c["phi0"] + 1e-6)
    worst = max(abs(hy.piston_kinematics(c, th, 0.0)[4]
                    - gravity_torque(c["g_amp"], c["g_phase"], th))
                for th in np.linspace(-math.pi, math.pi, 73))
    assert worst > 1e-7 * abs(c["g_amp"])
