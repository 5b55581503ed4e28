"""The simulator's layouts: what one period exchanges between its stages, the log, and
the divergence status.

Internal units (rad, s, N m). The stations' records are :mod:`smcspo.control.params`,
the world's :mod:`smcspo.world.params`.
"""

from __future__ import annotations

import numpy as np

from smcspo.control.params import (
    MASTER_MESSAGE, MASTER_TELEMETRY, SLAVE_COMMANDS, SLAVE_MESSAGE, SLAVE_TELEMETRY,
)
from smcspo.paper import N_JOINTS

#: Slave plant models (``Compiled.slave_model``).
SLAVE_IDENTIFIED = 0
SLAVE_HYDRAULIC = 1

#: The signals of one period, from stage to stage: the sensors' angles ``y_m``, ``y_s``
#: [rad] and torques ``d_m``, ``d_s`` [N m] (the external torque along positive motion,
#: :func:`smcspo.world.sensors.sense_torques`), the master's motor command ``u_m`` [N m],
#: the slave's commands, and what the stations report (:mod:`smcspo.control.params`).
PERIOD_SIGNALS = np.dtype([
    ("y_m", "f8", (N_JOINTS,)), ("y_s", "f8", (N_JOINTS,)),
    ("d_m", "f8", (N_JOINTS,)), ("d_s", "f8", (N_JOINTS,)), ("u_m", "f8", (N_JOINTS,)),
    ("commands", SLAVE_COMMANDS), ("master", MASTER_TELEMETRY), ("slave", SLAVE_TELEMETRY),
])

#: The channel between the stations (:mod:`smcspo.sim.channel`): each direction's last
#: message sent and the message the receiving station sees.
CHANNEL = np.dtype([
    ("master_sent", MASTER_MESSAGE), ("slave_received", MASTER_MESSAGE),
    ("slave_sent", SLAVE_MESSAGE), ("master_received", SLAVE_MESSAGE),
])

#: Signals logged per control period, in this order; each has one value per joint.
LOG_SIGNALS = (
    "theta_m", "theta_s", "tau_h", "tau_h_hat", "tau_e", "tau_e_hat",
    "perturbation_m", "perturbation_s", "u_m", "u_s", "tau_contact", "tau_dist",
)
N_LOG = len(LOG_SIGNALS)
(L_THETA_M, L_THETA_S, L_TAU_H, L_TAU_H_HAT, L_TAU_E, L_TAU_E_HAT,
 L_PERT_M, L_PERT_S, L_U_M, L_U_S, L_TAU_CONTACT, L_TAU_DIST) = range(N_LOG)

#: Extra signals logged on the hydraulic slave after ``LOG_SIGNALS`` (rows ``N_LOG`` to
#: ``N_LOG_HYDRAULIC - 1``), internal units: chamber pressures [Pa abs], normalised
#: spool position [-], valve command after saturation [V]; NaN for the base.
HYDRAULIC_LOG_SIGNALS = ("p1", "p2", "spool", "valve_V")
N_LOG_HYDRAULIC = N_LOG + len(HYDRAULIC_LOG_SIGNALS)
L_P1, L_P2, L_SPOOL, L_VALVE_V = range(N_LOG, N_LOG_HYDRAULIC)

#: Divergence status of a period: 0, or ``1 + 3 * slot + joint`` for the first state
#: found non-finite or out of its physical bounds, ``slot`` indexing these names (the
#: hydraulic states report joint 0 for the supply).
STATE_SIGNALS = ("theta_m", "omega_m", "theta_s", "omega_s",
                 "master observer", "slave observer", "hydraulic state")
STATUS_OK = 0
SLOT_MASTER_OBSERVER, SLOT_SLAVE_OBSERVER, SLOT_HYDRAULIC = 4, 5, 6
