"""Numeric parameters of a run: what a scenario compiles to.

``JOINT_PARAMS`` is the record of one joint; a run holds an array of three of them,
``[base, link2, end_effector]``. Everything is in the internal unit system (rad, s,
N*m). Fields ending in ``_true`` belong to the simulated plant; the others are what
the controllers and observers believe.
"""

from __future__ import annotations

import numpy as np

JOINTS = ("base", "link2", "end_effector")
N_JOINTS = 3

JOINT_PARAMS = np.dtype([
    # controllers' model of the master (eq. 38) and slave (eq. 39/48)
    ("J_m", "f8"), ("B_m", "f8"), ("J_s", "f8"), ("B_s", "f8"),
    # modelled slave gravity torque g_amp cos(th + g_phase) [N*m] (0 on the identified model)
    ("g_amp_s", "f8"), ("g_phase_s", "f8"),
    # the simulated plant
    ("J_m_true", "f8"), ("B_m_true", "f8"), ("J_s_true", "f8"), ("B_s_true", "f8"),
    # actuator limits [N*m]
    ("u_m_max", "f8"), ("u_s_max", "f8"),
    # master SPO (eq. 9-13): k1 [rad/s], k2 [rad/s^2], alpha3, eps0 [rad]
    ("k1_m", "f8"), ("k2_m", "f8"), ("alpha3_m", "f8"), ("eps0_m", "f8"),
    # slave SPO
    ("k1_s", "f8"), ("k2_s", "f8"), ("alpha3_s", "f8"), ("eps0_s", "f8"),
    # slave SMC (eq. 26): c [1/s], K [rad/s^2], boundary e [rad/s]
    ("c", "f8"), ("K", "f8"), ("e", "f8"),
    # slave controller kind (CTRL_SMCSPO or CTRL_PID) and the PID baseline's gains
    ("ctrl_kind", "f8"), ("kp", "f8"), ("ki", "f8"), ("kd", "f8"), ("tau_f", "f8"),
    ("i_lim", "f8"),
    # master impedance (eq. 40): J_d, B_d, K_d, k_f, reference angle [rad]
    ("J_d", "f8"), ("B_d", "f8"), ("K_d", "f8"), ("k_f", "f8"), ("th_ref", "f8"),
    # operator's hand impedance
    ("K_h", "f8"), ("B_h", "f8"),
    # sensors: noise std [rad], resolution [rad]
    ("noise_std", "f8"), ("resolution", "f8"),
    # physical bounds for divergence detection: angle [rad], rate [rad/s]
    ("th_lo", "f8"), ("th_hi", "f8"), ("om_max", "f8"),
    # hydraulic slave only: actuator command = cmd_gain * u_s + cmd_offset
    # (valve volts per N m and the null-adjust volts; base: motor N m per joint N m, 0)
    ("cmd_gain", "f8"), ("cmd_offset", "f8"),
    # moment arm at which cmd_gain holds [m]; 0: fixed gain. Else the valve command is
    # scaled by arm_ref / r(y_s) so that u_s stays N m over the stroke
    ("arm_ref", "f8"),
    # the world's exact one-period steps (smcspo.sim.world.exact_step_matrices) of the
    # master with the hand and of the identified slave clear of contact
    ("F_m", "f8", (2, 2)), ("H_m", "f8", (2, 3)), ("F_s", "f8", (2, 2)), ("H_s", "f8", (2, 3)),
])

#: Slave plant models (``Compiled.slave_model``).
SLAVE_IDENTIFIED = 0
SLAVE_HYDRAULIC = 1

CTRL_SMCSPO = 0.0
CTRL_PID = 1.0
#: Columns of the slave controller state ``ctrl[j]``: desired angle, PID ``[I, e_f]``.
C_XD = 0
C_PID = 1
N_CTRL = 3

#: Signals logged per control period, in this order; each has one value per joint.
LOG_SIGNALS = (
    "theta_m", "theta_s", "tau_h", "tau_h_hat", "tau_e", "tau_e_hat",
    "perturbation_m", "perturbation_s", "u_m", "u_s",
)
N_LOG = len(LOG_SIGNALS)
(L_THETA_M, L_THETA_S, L_TAU_H, L_TAU_H_HAT, L_TAU_E, L_TAU_E_HAT,
 L_PERT_M, L_PERT_S, L_U_M, L_U_S) = range(N_LOG)

#: Extra signals logged on the hydraulic slave after ``LOG_SIGNALS`` (rows ``N_LOG`` to
#: ``N_LOG_HYDRAULIC - 1``), internal units: chamber pressures [Pa abs], normalised
#: spool position [-], valve command after saturation [V]; NaN for the base.
HYDRAULIC_LOG_SIGNALS = ("p1", "p2", "spool", "valve_V")
N_LOG_HYDRAULIC = N_LOG + len(HYDRAULIC_LOG_SIGNALS)
L_P1, L_P2, L_SPOOL, L_VALVE_V = range(N_LOG, N_LOG_HYDRAULIC)

#: Layout of the plant state vector ``x``: 12 joint states, then (hydraulic slave only)
#: the ``N_Z = 9`` valve, chamber and supply states of :mod:`smcspo.blocks.hydraulics`.
X_TH_M, X_OM_M, X_TH_S, X_OM_S = 0, 3, 6, 9
N_X = 12
X_Z = N_X
#: Names of the state signals, for divergence reports (index = slot // 3).
STATE_SIGNALS = ("theta_m", "omega_m", "theta_s", "omega_s",
                 "master observer", "slave observer", "hydraulic state")


def empty_joint_params() -> np.ndarray:
    """Three zeroed joint records."""
    return np.zeros(N_JOINTS, dtype=JOINT_PARAMS)
