"""The stations' numbers: parameter records per block, explicit state, messages.

Everything is in the internal unit system (rad, rad/s, s, N m, V). A station's
parameters are a read-only array of three records, one per joint ``[base, link2,
end_effector]``, each nesting the records of its blocks; its state is one record that
holds everything the station remembers from one period to the next. Kernels take
``(params, state, inputs) -> outputs`` and keep nothing else (MuJoCo's ``Model`` and
``Data``).
"""

from __future__ import annotations

import numpy as np

from smcspo.paper import N_JOINTS

#: Sliding perturbation observer (eq. 9-13) with the nominal joint model it cancels
#: (eq. 8): ``J x'' + B x' + g_amp cos(x + g_phase) = u``. ``k1`` [rad/s], ``k2``
#: [rad/s^2], ``alpha3`` [s^-1/2] (``alpha3^2`` is a rate, eq. 11), ``eps0`` [rad]; ``J`` [kg m^2], ``B``
#: [N m s/rad], ``g_amp`` [N m], ``g_phase`` [rad].
SPO_PARAMS = np.dtype([
    ("k1", "f8"), ("k2", "f8"), ("alpha3", "f8"), ("eps0", "f8"),
    ("J", "f8"), ("B", "f8"), ("g_amp", "f8"), ("g_phase", "f8"),
])

#: Master target impedance (eq. 40): ``J_d`` [kg m^2], ``B_d`` [N m s/rad], ``K_d``
#: [N m/rad], force scale ``k_f`` [-], rest angle of the stiffness ``th_ref`` [rad].
IMPEDANCE_PARAMS = np.dtype([
    ("J_d", "f8"), ("B_d", "f8"), ("K_d", "f8"), ("k_f", "f8"), ("th_ref", "f8"),
])

#: Sliding mode control (eq. 19-27): slope ``c`` [1/s] (also the bandwidth of the
#: reference state, :mod:`smcspo.control.reference`), robust gain ``K`` [rad/s^2],
#: boundary layer ``e`` [rad/s].
SMC_PARAMS = np.dtype([("c", "f8"), ("K", "f8"), ("e", "f8")])

#: The PID baseline (:mod:`smcspo.control.pid`): ``kp`` [N m/rad], ``ki`` [N m/(rad s)],
#: ``kd`` [N m s/rad], derivative filter ``tau_f`` [s], integral clamp ``i_lim`` [N m].
PID_PARAMS = np.dtype([
    ("kp", "f8"), ("ki", "f8"), ("kd", "f8"), ("tau_f", "f8"), ("i_lim", "f8"),
])

#: How the slave station turns ``u_s`` (N m of eq. 48) into the actuator's command
#: (:mod:`smcspo.control.interface`).
ITF_TORQUE = 0.0  # the actuator takes u_s itself (the identified slave)
ITF_LINEAR = 1.0  # cmd_gain u_s (arm_ref / r(y_s)) + cmd_offset: motor N m or valve V
ITF_BRIDGE = 2.0  # the inverse of the interface's own steady valve-cylinder bridge
ITF_PRESSURE = 3.0  # the bridge plus a load-pressure loop on the measured chamber pressures

#: The actuator interface of one joint, with the interface's *own* model of the valve,
#: cylinder and linkage (what the controller believes; by default the plant's values):
#: ``cmd_gain`` [V/N m or N m/N m], ``cmd_offset`` [V], ``arm_ref`` [m] (0: no arm
#: scaling), ``D_s`` [N m s/rad] (eq. 48's damping, which the bridge's steady torque
#: leaves to the rate); the bridge's land coefficient ``k_orifice`` [m^3/(s Pa^0.5)],
#: leakage ``c_leak`` [m^3/(s Pa)], command range ``u_max`` [V, or the base motor's N m;
#: 0: unbounded] (:func:`smcspo.control.interface.actuator_range`), areas ``A1``, ``A2``
#: [m^2], seal friction ``B_p`` [N s/m], ``F_c`` [N], ``v_c`` [m/s], linkage ``a``,
#: ``b`` [m], ``phi0`` [rad], the supply and tank pressures it assumes ``ps``,
#: ``pt`` [Pa abs], the valve's null it believes ``xv_null`` [-, normalised spool;
#: the bridge commands ``xv - xv_null``], and the load-pressure loop's gain ``p_gain``
#: [V per N of piston force error, ``ITF_PRESSURE`` only; a load-pressure gain in V/Pa is
#: ``p_gain A1``] and its integral action's gain per period ``p_int`` [-, ``w_I dt``: the
#: force error added to the bridge's force target each period]; and, derived from the
#: fields above by :func:`smcspo.control.interface.stall_forces` when the record is
#: compiled, the bridge's steady piston force with the piston held at the spool's full
#: travel either way ``F_lo``, ``F_hi`` [N] (the actuator's range per metre of moment arm).
INTERFACE_PARAMS = np.dtype([
    ("kind", "f8"), ("cmd_gain", "f8"), ("cmd_offset", "f8"), ("arm_ref", "f8"),
    ("D_s", "f8"),
    ("k_orifice", "f8"), ("c_leak", "f8"), ("u_max", "f8"), ("A1", "f8"), ("A2", "f8"),
    ("B_p", "f8"), ("F_c", "f8"), ("v_c", "f8"), ("a", "f8"), ("b", "f8"), ("phi0", "f8"),
    ("ps", "f8"), ("pt", "f8"), ("xv_null", "f8"), ("p_gain", "f8"), ("p_int", "f8"),
    ("F_lo", "f8"), ("F_hi", "f8"),
])

#: Torque estimators a station can report (``MASTER_PARAMS.estimator``,
#: ``SLAVE_PARAMS.estimator``; :func:`smcspo.control.estimate.external_torque_hat`).
EST_SPO = 0.0  # J psihat of the station's SPO (eq. 34-37)
EST_DOB = 1.0  # a disturbance observer on the SPO's rate (smcspo.control.dob)
EST_ESO = 2.0  # a linear extended state observer on the measured angle (smcspo.control.eso)
EST_SENSOR = 3.0  # a torque sensor through a low pass (smcspo.control.torque_sensor)
EST_PRESSURE = 4.0  # the cylinder's pressures (transducers: not sensorless; control.interface)

#: Disturbance observer (:mod:`smcspo.control.dob`): bandwidth ``g`` [1/s], the joint
#: model ``J`` [kg m^2], ``B`` [N m s/rad], and ``decay = exp(-g dt)`` [-].
DOB_PARAMS = np.dtype([("g", "f8"), ("J", "f8"), ("B", "f8"), ("decay", "f8")])

#: Extended state observer (:mod:`smcspo.control.eso`): bandwidth ``w`` [1/s], the joint
#: inertia ``J`` [kg m^2] (``d_hat = J z3``) and the exact step ``z <- phi z + gam [y,
#: u]`` over the period.
ESO_PARAMS = np.dtype([("w", "f8"), ("J", "f8"), ("phi", "f8", (3, 3)), ("gam", "f8", (3, 2))])

#: The hydraulic slave's pressure transducers as the slave station uses them, per joint
#: (:mod:`smcspo.control.interface`; all 0 on the base and without transducers):
#: ``declared`` [1: the cylinder has transducers on both chambers], the station's
#: first-order filter of the readings ``decay = exp(-dt / tau)`` [-] (0: none), the
#: links' gravity as the station believes it ``g_amp`` [N m], ``g_phase`` [rad], and the
#: pressure-derived reaction torque's low pass ``dob`` (a disturbance observer on the
#: pressures' joint torque, :mod:`smcspo.control.dob`, with the joint's believed
#: mechanical inertia ``J`` and ``B = 0``: the seal friction is in the torque).
PRESSURE_PARAMS = np.dtype([
    ("declared", "f8"), ("decay", "f8"), ("g_amp", "f8"), ("g_phase", "f8"),
    ("dob", DOB_PARAMS),
])

#: Torque sensor's filter (:mod:`smcspo.control.torque_sensor`): bandwidth ``g`` [1/s] and
#: ``decay = exp(-g dt)`` [-].
SENSOR_PARAMS = np.dtype([("g", "f8"), ("decay", "f8")])

#: Bilateral architectures: what the master's impedance (eq. 40) reflects
#: (``MASTER_PARAMS.architecture``; :func:`smcspo.control.impedance.reflected_torque`).
ARCH_POSITION_FORCE = 0.0  # k_f tau_e_hat, the slave's reaction estimate (the paper's)
ARCH_POSITION_POSITION = 1.0  # a spring-damper coupling to the slave's returned position
ARCH_FOUR_CHANNEL = 2.0  # Lawrence's 4-channel: both positions and both forces cross

#: Lawrence's 4-channel gains (Lawrence 1993; Hashtrudi-Zaad and Salcudean 2001/2002 for
#: the local force feedback ``C5``, ``C6``; :mod:`smcspo.control.impedance`), unit-free
#: weights: ``c2`` on ``k_f tau_e_hat`` at the master, ``c3`` on ``tau_h_hat / k_f`` at
#: the slave, ``c4`` on the master's target impedance acting on the slave's returned
#: motion, ``c5`` the slave's local force feedback (-1: SMCSPO's own compensation of its
#: reaction estimate), ``c6`` the master's local force feedback; ``inv_k_f = 1/k_f``
#: [-] (0 where ``k_f = 0``).
FOUR_CHANNEL_PARAMS = np.dtype([
    ("c2", "f8"), ("c3", "f8"), ("c4", "f8"), ("c5", "f8"), ("c6", "f8"), ("inv_k_f", "f8"),
])

#: Position-position coupling (:func:`smcspo.control.impedance.reflected_torque`):
#: stiffness ``K_c`` [N m/rad] and damping ``B_c`` [N m s/rad] on ``xhat_m - xhat_s``.
COUPLING_PARAMS = np.dtype([("K_c", "f8"), ("B_c", "f8")])

#: Slave controller kinds (``SLAVE_PARAMS.controller``).
CTRL_SMCSPO = 0.0
CTRL_PID = 1.0

#: The slave's desired trajectory (``SLAVE_PARAMS.reference``,
#: :mod:`smcspo.control.reference`).
REF_FILTERED = 0.0  # x_d a state following xhat1_m at the bandwidth c (lags it)
REF_DIRECT = 1.0  # x_d = xhat1_m with its exact rate, x_d'' = xhat2_m'

#: One joint of the master station: its SPO, the impedance, the motor's torque limit
#: ``u_max`` [N m], the estimator of the operator's torque (``EST_*``) and its records,
#: the architecture (``ARCH_*``), the position-position coupling (also the 4-channel's
#: optional one) and the 4-channel gains.
MASTER_PARAMS = np.dtype([
    ("spo", SPO_PARAMS), ("impedance", IMPEDANCE_PARAMS), ("u_max", "f8"),
    ("estimator", "f8"), ("dob", DOB_PARAMS), ("eso", ESO_PARAMS), ("sensor", SENSOR_PARAMS),
    ("architecture", "f8"), ("coupling", COUPLING_PARAMS), ("four", FOUR_CHANNEL_PARAMS),
])

#: One joint of the slave station: its SPO, the controller (``CTRL_SMCSPO`` or
#: ``CTRL_PID``) and its gains, the input limit ``u_max`` [N m], the actuator
#: interface, the estimator of the reaction torque (``EST_*``) and its records, the
#: desired trajectory's kind (``REF_*``), the architecture (``ARCH_*``) and the
#: 4-channel gains.
SLAVE_PARAMS = np.dtype([
    ("spo", SPO_PARAMS), ("controller", "f8"), ("smc", SMC_PARAMS), ("pid", PID_PARAMS),
    ("u_max", "f8"), ("interface", INTERFACE_PARAMS), ("estimator", "f8"),
    ("dob", DOB_PARAMS), ("eso", ESO_PARAMS), ("sensor", SENSOR_PARAMS), ("reference", "f8"),
    ("pressure", PRESSURE_PARAMS), ("architecture", "f8"), ("four", FOUR_CHANNEL_PARAMS),
])

#: The master station's state: its SPO per joint ``[xhat1, xhat2, xhat3]``, its torque
#: estimator's state per joint (the DOB's ``z``, the torque sensor's filter), the ESO's
#: ``[z1, z2, z3]`` per joint and the sequence number of the last message it sent.
MASTER_STATE = np.dtype([
    ("obs", "f8", (N_JOINTS, 3)), ("estimator", "f8", (N_JOINTS,)),
    ("eso", "f8", (N_JOINTS, 3)), ("seq", "i8"),
])

#: The slave station's memory of its pressure transducers: the filtered chamber pressures
#: ``p`` [Pa abs] per joint ``[p1, p2]`` (NaN until the first sample) and the
#: pressure-derived estimate's filter state ``est`` [N m] (:mod:`smcspo.control.dob`'s
#: ``z``) and the pressure interface's integral ``bias`` [N]: the piston force added to
#: the bridge's target. A nested record, so that the linear analysis (:mod:`smcspo.analysis.linear`),
#: which takes the per-joint float fields as states, leaves it out.
PRESSURE_STATE = np.dtype([("p", "f8", (N_JOINTS, 2)), ("est", "f8", (N_JOINTS,)),
                           ("bias", "f8", (N_JOINTS,))])

#: The slave station's state: its SPO per joint, the desired angle ``x_d`` [rad]
#: (:mod:`smcspo.control.reference`), the PID's ``[integral, filtered error]``, the last
#: actuator command (the bridge inversion starts its iteration there), its torque
#: estimator's state per joint, the ESO's per joint, the sequence number of the last
#: message it sent and its pressure transducers' (``PRESSURE_STATE``).
SLAVE_STATE = np.dtype([
    ("obs", "f8", (N_JOINTS, 3)), ("x_d", "f8", (N_JOINTS,)), ("pid", "f8", (N_JOINTS, 2)),
    ("command", "f8", (N_JOINTS,)), ("estimator", "f8", (N_JOINTS,)),
    ("eso", "f8", (N_JOINTS, 3)), ("seq", "i8"), ("transducers", PRESSURE_STATE),
])

#: Master -> slave, once a period: the master SPO's position and rate estimates
#: ``xhat1_m`` [rad], ``xhat2_m`` [rad/s] and their rates (eq. 9-10) [rad/s, rad/s^2],
#: from which the slave builds its desired trajectory, and the operator-torque estimate
#: ``tau_h_hat`` [N m] (the 4-channel's ``C3`` channel; the master's estimator: its SPO,
#: or its torque sensor with ``[estimator.master] kind = "sensor"``).
MASTER_MESSAGE = np.dtype([
    ("t_sent", "f8"), ("seq", "i8"),
    ("xhat1_m", "f8", (N_JOINTS,)), ("xhat2_m", "f8", (N_JOINTS,)),
    ("xhat1_m_dot", "f8", (N_JOINTS,)), ("xhat2_m_dot", "f8", (N_JOINTS,)),
    ("tau_h_hat", "f8", (N_JOINTS,)),
])

#: Slave -> master, once a period: the reaction-torque estimate ``tau_e_hat`` [N m]
#: (eq. 36-37), the slave SPO's state estimate ``xhat1_s`` [rad], ``xhat2_s`` [rad/s],
#: the rate of ``xhat2_s`` over the period just run [rad/s^2] (eq. 10; sent by the
#: 4-channel only, else 0), a status word (``STATUS_*`` bits), and ``tau_pc`` [N m], the
#: correction the channel's master-side passivity controller adds to the 4-channel's
#: reflected torque (:mod:`smcspo.sim.channel`; the slave sends 0).
SLAVE_MESSAGE = np.dtype([
    ("t_sent", "f8"), ("seq", "i8"), ("status", "i8"),
    ("tau_e_hat", "f8", (N_JOINTS,)), ("xhat1_s", "f8", (N_JOINTS,)),
    ("xhat2_s", "f8", (N_JOINTS,)), ("xhat2_s_dot", "f8", (N_JOINTS,)),
    ("tau_pc", "f8", (N_JOINTS,)),
])

#: Status bits of a slave message.
STATUS_OK = 0
STATUS_OBSERVER_NOT_FINITE = 1
STATUS_COMMAND_NOT_FINITE = 2

#: What the slave station commands each period: ``u_s`` [N m of eq. 48], after the
#: input limit, and the actuator command the interface made of it (base: motor torque
#: [N m, motor side] on the hydraulic slave; cylinders: valve volts; the identified
#: slave: ``u_s`` itself).
SLAVE_COMMANDS = np.dtype([("u_s", "f8", (N_JOINTS,)), ("actuator", "f8", (N_JOINTS,))])

#: What a station reports about its period besides its outputs (for logs and displays):
#: the master's ``tau_h_hat = J_m psihat_m`` [N m]; each SPO's ``J psihat`` at the
#: period's start, the perturbation as the paper plots it [N m]; the slave's
#: pressure-derived reaction torque at the period's start [N m] (NaN on the base and
#: without transducers; uses pressure transducers: not sensorless).
MASTER_TELEMETRY = np.dtype([
    ("tau_h_hat", "f8", (N_JOINTS,)), ("perturbation", "f8", (N_JOINTS,)),
])
SLAVE_TELEMETRY = np.dtype([("perturbation", "f8", (N_JOINTS,)),
                            ("tau_e_hat_pressure", "f8", (N_JOINTS,))])


def readonly(a: np.ndarray) -> np.ndarray:
    """``a`` marked read-only: parameter records are constants of a run."""
    a.flags.writeable = False
    return a
