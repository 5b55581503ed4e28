"""The paper's data, in one place: the machine's joints, Tables 1-4, the figure captions
and the departures from the printed paper.

Electronics 2018, "Estimated Reaction Force-Based Bilateral Control between 3DOF Master
and Hydraulic Slave Manipulators for Dismantlement" (``shared/seed``). Presets, gains,
the hydraulic calibration, the experiments and the README's list read from here.
"""

from __future__ import annotations

#: Joint names, in array order (from the ground up): the AC servo base, the 2nd link and
#: the end effector (Section 2). The paper's Tables 2-3 list rows end effector first.
JOINTS: tuple[str, str, str] = ("base", "link2", "end_effector")
N_JOINTS = len(JOINTS)
#: The joints driven by a valve and cylinder, in the order of per-cylinder lists.
CYLINDER_JOINTS: tuple[str, str] = ("link2", "end_effector")
