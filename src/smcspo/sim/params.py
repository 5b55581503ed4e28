"""The simulator's layouts: what one period exchanges between its stages, the log, and
the divergence status.

Internal units (rad, s, N m). The stations' records are :mod:`smcspo.control.params`,
the world's :mod:`smcspo.world.params`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from smcspo.control.params import (
    MASTER_MESSAGE, MASTER_TELEMETRY, SLAVE_COMMANDS, SLAVE_MESSAGE, SLAVE_TELEMETRY,
)
from smcspo.paper import N_JOINTS

#: Slave plant models (``Compiled.slave_model``).
SLAVE_IDENTIFIED = 0
SLAVE_HYDRAULIC = 1

#: The signals of one period, from stage to stage: the sensors' angles ``y_m``, ``y_s``
#: [rad] and torques ``d_m``, ``d_s`` [N m] (the external torque along positive motion,
#: :func:`smcspo.world.sensors.sense_torques`), the hydraulic slave's chamber pressures
#: as its transducers report them ``p_s`` ``[p1, p2]`` per joint [Pa abs] (the base's
#: row unused), the master's motor command ``u_m`` [N m],
#: the slave's commands, and what the stations report (:mod:`smcspo.control.params`).
PERIOD_SIGNALS = np.dtype([
    ("y_m", "f8", (N_JOINTS,)), ("y_s", "f8", (N_JOINTS,)),
    ("d_m", "f8", (N_JOINTS,)), ("d_s", "f8", (N_JOINTS,)), ("p_s", "f8", (N_JOINTS, 2)),
    ("u_m", "f8", (N_JOINTS,)),
    ("commands", SLAVE_COMMANDS), ("master", MASTER_TELEMETRY), ("slave", SLAVE_TELEMETRY),
])

#: The channel between the stations (:mod:`smcspo.sim.channel`): each direction's last
#: message sent and the message the receiving station sees.
CHANNEL = np.dtype([
    ("master_sent", MASTER_MESSAGE), ("slave_received", MASTER_MESSAGE),
    ("slave_sent", SLAVE_MESSAGE), ("master_received", SLAVE_MESSAGE),
])

#: A message in flight on a non-ideal channel (:mod:`smcspo.sim.channel`): the message,
#: the period it arrives in (-1: the slot is empty) and what the channel sends with it
#: per joint (TDPA: the sender's input energy so far [J]; wave variables: the wave [N^0.5
#: m^0.5 s^-0.5 rad^-0.5]).
TO_SLAVE_SLOT = np.dtype([("msg", MASTER_MESSAGE), ("arrive", "i8"), ("x", "f8", (N_JOINTS,))])
TO_MASTER_SLOT = np.dtype([("msg", SLAVE_MESSAGE), ("arrive", "i8"), ("x", "f8", (N_JOINTS,))])

#: Passivity schemes of the channel (``LINK_PARAMS.passivity``).
PASSIVITY_NONE = 0
PASSIVITY_TDPA = 1
PASSIVITY_WAVE = 2

#: The non-ideal channel's constants: the passivity scheme and the wave impedance ``b``
#: [N m s/rad] per joint; TDPA's energy reserve ``reserve`` [J]
#: (:func:`smcspo.sim.channel.reserve_allowance`, ``channel.tdpa_reserve_J``) and its
#: drift compensation's rate ``drift_rate`` [1/s] (``channel.tdpa_drift_rate_per_s``);
#: ``four`` (1: the port effort is the master's reflected torque from the slave's
#: message, Lawrence's 4-channel or position-position) and per
#: joint the coefficients of the 4-channel's effort at the ports
#: (:func:`smcspo.sim.channel.four_channel_effort`): ``g_f = c2 k_f`` [-], ``g_a = c4 J_d``
#: [kg m^2], ``g_v = c4 B_d + B_c`` [N m s/rad], ``g_x = c4 K_d + K_c`` [N m/rad],
#: ``x0 = c4 K_d th_ref`` [N m].
LINK_PARAMS = np.dtype([
    ("passivity", "i8"), ("b", "f8", (N_JOINTS,)), ("reserve", "f8"),
    ("drift_rate", "f8"), ("four", "i8"),
    ("g_f", "f8", (N_JOINTS,)), ("g_a", "f8", (N_JOINTS,)), ("g_v", "f8", (N_JOINTS,)),
    ("g_x", "f8", (N_JOINTS,)), ("x0", "f8", (N_JOINTS,)),
])

#: The non-ideal channel's state: the period count ``k``; each receiver's held message
#: (the newest received); per joint the energies that entered and left the channel at
#: the master's and the slave's port so far [J], the energy the passivity controllers
#: dissipated [J], the slave reference's offset from the master's position that the
#: slave-side passivity controller made [rad], the slave's position integrated from the
#: wave variables [rad], and what each side sends next with its message (``x`` of a slot).
LINK_STATE = np.dtype([
    ("k", "i8"), ("held_ms", TO_SLAVE_SLOT), ("held_sm", TO_MASTER_SLOT),
    ("e_in_m", "f8", (N_JOINTS,)), ("e_out_m", "f8", (N_JOINTS,)),
    ("e_in_s", "f8", (N_JOINTS,)), ("e_out_s", "f8", (N_JOINTS,)),
    ("dissipated", "f8", (N_JOINTS,)), ("drift", "f8", (N_JOINTS,)),
    ("x_sd", "f8", (N_JOINTS,)), ("out_m", "f8", (N_JOINTS,)), ("out_s", "f8", (N_JOINTS,)),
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

#: Extra signal logged on the hydraulic slave with pressure transducers
#: (``[hydraulic.transducers]``), after ``HYDRAULIC_LOG_SIGNALS`` (row
#: ``N_LOG_HYDRAULIC``): the pressure-derived reaction torque [N m] at the period's start
#: (NaN for the base; **uses pressure transducers: not sensorless**).
PRESSURE_LOG_SIGNALS = ("tau_e_hat_pressure",)
N_LOG_PRESSURE = N_LOG_HYDRAULIC + len(PRESSURE_LOG_SIGNALS)
L_TAU_E_HAT_PRESSURE = N_LOG_HYDRAULIC

#: Extra signals logged when the scenario has a ``[channel]`` section, after all the
#: others (the last ``N_LOG_CHANNEL`` rows), at the period's end: the energy in the
#: channel (what entered at both ports less what left, :mod:`smcspo.sim.channel`) and
#: the energy its passivity controllers dissipated, both since the start [J], and the
#: offset TDPA's slave port has put on the slave's reference, its position drift [rad]
#: (0 without TDPA).
CHANNEL_LOG_SIGNALS = ("energy", "dissipated", "drift")
N_LOG_CHANNEL = len(CHANNEL_LOG_SIGNALS)


def layout_rows(hydraulic: bool, channel: bool, pressure: bool = False) -> int:
    """Rows of a log period: ``LOG_SIGNALS``, then ``HYDRAULIC_LOG_SIGNALS`` on the
    hydraulic slave (and ``PRESSURE_LOG_SIGNALS`` with pressure transducers), then
    ``CHANNEL_LOG_SIGNALS`` with a ``[channel]``."""
    return ((N_LOG_PRESSURE if pressure else N_LOG_HYDRAULIC if hydraulic else N_LOG)
            + (N_LOG_CHANNEL if channel else 0))


#: Each log layout's row count -> ``(hydraulic, pressure, channel)``: the one place a
#: row count is read back as a layout (a kernel or a log knows its rows only).
LOG_LAYOUTS = {layout_rows(h, c, p): (h, p, c) for h in (False, True) for c in (False, True)
               for p in ((False, True) if h else (False,))}
if len(LOG_LAYOUTS) != 6:  # two layouts of one row count could not be told apart
    raise ImportError(f"smcspo.sim.params: log layouts share a row count: {LOG_LAYOUTS}")
#: The row counts of the layouts with the hydraulic rows, with a channel's rows, and
#: with the pressure row.
HYDRAULIC_ROWS = tuple(n for n, (h, _, _) in LOG_LAYOUTS.items() if h)
CHANNEL_ROWS = tuple(n for n, (_, _, c) in LOG_LAYOUTS.items() if c)
PRESSURE_ROWS = tuple(n for n, (_, p, _) in LOG_LAYOUTS.items() if p)
_HY0, _HY1, _HY2, _HY3 = HYDRAULIC_ROWS
_CH0, _CH1, _CH2 = CHANNEL_ROWS
_PR0, _PR1 = PRESSURE_ROWS


def log_layout(rows: int) -> tuple[bool, bool, bool]:
    """``(hydraulic, pressure, channel)`` of a log with ``rows`` rows a period."""
    try:
        return LOG_LAYOUTS[rows]
    except KeyError:
        raise ValueError(f"no log layout has {rows} rows a period (the layouts have "
                         f"{sorted(LOG_LAYOUTS)})") from None


@njit(cache=True, inline="always")
def logs_hydraulic(rows):
    """Whether a log row of ``rows`` signals has ``HYDRAULIC_LOG_SIGNALS`` (in a kernel:
    :data:`HYDRAULIC_ROWS`; more rows than ``N_LOG`` may be a channel's alone)."""
    return rows == _HY0 or rows == _HY1 or rows == _HY2 or rows == _HY3


@njit(cache=True, inline="always")
def logs_channel(rows):
    """Whether a log row of ``rows`` signals ends with ``CHANNEL_LOG_SIGNALS`` (in a
    kernel: :data:`CHANNEL_ROWS`)."""
    return rows == _CH0 or rows == _CH1 or rows == _CH2


@njit(cache=True, inline="always")
def logs_pressure(rows):
    """Whether a log row of ``rows`` signals has ``PRESSURE_LOG_SIGNALS`` (in a kernel:
    :data:`PRESSURE_ROWS`)."""
    return rows == _PR0 or rows == _PR1


#: Divergence status of a period: 0, or ``1 + 3 * slot + joint`` for the first state
#: found non-finite or out of its physical bounds, ``slot`` indexing these names (the
#: hydraulic states report joint 0 for the supply).
STATE_SIGNALS = ("theta_m", "omega_m", "theta_s", "omega_s",
                 "master observer", "slave observer", "hydraulic state")
STATUS_OK = 0
SLOT_MASTER_OBSERVER, SLOT_SLAVE_OBSERVER, SLOT_HYDRAULIC = 4, 5, 6
