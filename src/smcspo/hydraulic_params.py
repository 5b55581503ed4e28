"""Parameters of the physical hydraulic slave (eq. 2-4, Appendix A, Table 1).

Frozen dataclasses hold the user-facing constants, each with its unit and its source;
:func:`compile_hydraulic_params` turns them into the two flat record arrays that the
kernels of :mod:`smcspo.world.hydraulics` read:

* ``cyl``: ``CYL_PARAMS[2]``, one record per cylinder joint, ``[link2, end_effector]``
  (joint indices 1 and 2 of ``[base, link2, end_effector]``);
* ``sup``: ``SUP_PARAMS[1]``, the shared supply (pump, relief, tank) and the base drive.

Internal units: m, m^3/s, Pa (absolute), N, N*m, rad, s, V. Pressures are absolute so
that the cavitation floor is a small positive number; the tank is at 1 bar.

Where the paper is silent (linkage, masses, valve size, leakage, friction) the
defaults are chosen so that the paper's identification step, repeated on this plant
(``smcspo identify``), returns the identified model of Table 2 (eq. 48):
:data:`CALIBRATION`, found by :func:`smcspo.identify.calibrate_to_table2`. The earlier
calibration, the linearised model at mid-stroke with the spool centred equal to Table 2
(:func:`calibrated_joint`, :func:`linearised_joint`), is kept as
:func:`centred_calibration`; ``docs/hydraulic-model.md`` compares them.

References
----------
Paper: /work/shared/seed/000_423b61e9652ac007.txt, Section 2 (eq. 2-4), Section 5
(Table 1, Table 2) and Appendix A (eq. A1-A15).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from smcspo.models.linkage import joint_angle_at_length, moment_arm
from smcspo.paper import CYLINDER_JOINTS, JOINTS, TABLE1, TABLE2

G = 9.81  # gravity [m/s^2]
LPM = 1.0e-3 / 60.0  # one litre per minute [m^3/s]
BAR = 1.0e5  # [Pa]

#: Table 2 identified slave model, ``[base, link2, end_effector]`` (eq. 48), the target
#: of the calibration.
TABLE2_J_S = TABLE2.J_s  # [kg m^2]
TABLE2_D_S = TABLE2.B_s  # [N m s/rad]

N_CYL = 2

CYL_PARAMS = np.dtype([
    # servo valve (A1-A2 in rated-flow form)
    ("q_rated", "f8"),    # rated flow per land pair at dp_rated, full opening [m^3/s]
    ("dp_rated", "f8"),   # rated pressure drop per land [Pa]
    ("dp0", "f8"),        # square-root regularisation width [Pa]
    ("k_orifice", "f8"),  # q_rated / sqrt(dp_rated), land flow coefficient [m^3/(s Pa^0.5)]
    ("c_leak", "f8"),     # laminar leakage conductance per land [m^3/(s Pa)]
    ("w_v", "f8"),        # spool natural frequency [rad/s]
    ("zeta_v", "f8"),     # spool damping ratio [-]
    ("xv_bias", "f8"),    # null offset, normalised spool [-]
    ("u_max", "f8"),      # command saturation [V]
    # cylinder (A7-A8)
    ("A1", "f8"), ("A2", "f8"),   # piston-side / rod-side areas [m^2]
    ("stroke", "f8"),             # [m]
    ("V01", "f8"), ("V02", "f8"), # dead volumes incl. hoses [m^3]
    ("beta", "f8"),               # effective bulk modulus [Pa]
    ("beta_min", "f8"),           # bulk modulus at and below the cavitation floor [Pa]
    ("p_cav", "f8"),              # cavitation floor [Pa abs]
    ("p_air", "f8"),              # width of the low-pressure softening of beta [Pa]
    ("k_cav", "f8"),              # make-up conductance below p_cav [m^3/(s Pa)]
    ("c_bypass", "f8"),           # cross-port (A -> B) laminar conductance [m^3/(s Pa)]
    ("port_relief", "f8"),        # PORT_RELIEF_NONE / _TANK / _CROSS
    ("p_port", "f8"),             # port relief cracking pressure [Pa abs]
    ("k_port", "f8"),             # port relief conductance above cracking [m^3/(s Pa)]
    ("dp_port", "f8"),            # softplus width of the port relief's opening [Pa]
    ("load_holding", "f8"),       # LOAD_HOLDING_NONE / _COUNTERBALANCE
    ("p_cb", "f8"),               # counterbalance setting (cracking, pilot at 0) [Pa]
    ("psi_cb", "f8"),             # counterbalance pilot ratio [-]
    ("dp_cb", "f8"),              # counterbalance: rise from cracking to full opening [Pa]
    ("M_p", "f8"),                # piston + rod mass [kg]
    ("B_p", "f8"),                # viscous friction [N s/m]
    ("F_c", "f8"), ("v_c", "f8"), # Coulomb friction [N] and its tanh width [m/s]
    ("k_stop", "f8"), ("c_stop", "f8"),  # end stops [N/m], [N s/m]
    # linkage (triangle mount)
    ("a", "f8"), ("b", "f8"), ("phi0", "f8"),  # [m], [m], [rad]
    ("L0", "f8"),                 # pin-to-pin length at x = 0 (fully retracted) [m]
    # link (eq. 3-4): J th'' + ... + g_amp cos(th + g_phase)
    ("J_link", "f8"),             # link inertia about the joint [kg m^2]
    ("g_amp", "f8"), ("g_phase", "f8"),  # gravity torque amplitude [N m], phase [rad]
    # the same torque from the linkage's angle th + phi0, by angle addition:
    # g_amp cos(g_phase - phi0) and g_amp sin(g_phase - phi0) [N m]
    ("g_cos", "f8"), ("g_sin", "f8"),
    # a reciprocal the right-hand side multiplies by (a division costs several products)
    ("inv_v_c", "f8"),            # 1/v_c [s/m]
])

SUP_PARAMS = np.dtype([
    # supply node (pump, relief, compliance) and tank
    ("q_pump", "f8"),      # pump displacement flow [m^3/s]
    ("p_pump_max", "f8"),  # pump pressure limit [Pa abs]
    ("dp_pump_cut", "f8"), # pump flow falls to 0 over this band above p_pump_max [Pa]
    ("p_relief", "f8"),    # relief cracking pressure [Pa abs]
    ("k_relief", "f8"),    # relief conductance above cracking [m^3/(s Pa)]
    ("dp_relief", "f8"),   # softplus width of the relief opening [Pa]
    ("c_supply", "f8"),    # supply-node compliance [m^3/Pa]
    ("p_tank", "f8"),      # [Pa abs]
    # base: AC servo motor + gear
    ("n_gear", "f8"),      # gear ratio, motor/joint [-]
    ("eta_gear", "f8"),    # gear efficiency [-]
    ("J_rotor", "f8"),     # motor rotor inertia [kg m^2]
    ("J_load", "f8"),      # base load inertia about the vertical axis [kg m^2]
    ("B_motor", "f8"),     # motor viscous friction [N m s/rad, motor side]
    ("B_out", "f8"),       # output-side viscous friction [N m s/rad]
    ("T_c_out", "f8"),     # output-side Coulomb friction [N m]
    ("om_c", "f8"),        # tanh width of the Coulomb term [rad/s]
    ("T_motor_max", "f8"), # motor torque limit [N m, motor side]
    ("w_motor_knee", "f8"),# motor rated speed, end of the flat torque [rad/s]
    ("w_motor_max", "f8"), # motor speed at which torque reaches 0 [rad/s]
    # reciprocals the right-hand side multiplies by: 1/om_c [s/rad], 1/dp_pump_cut,
    # 1/dp_relief [1/Pa], 1/c_supply [Pa/m^3], and of the base's inertia about the
    # vertical axis with the reflected rotor, 1/(J_load + n_gear^2 J_rotor) [1/(kg m^2)]
    ("inv_om_c", "f8"), ("inv_dp_pump_cut", "f8"), ("inv_dp_relief", "f8"),
    ("inv_c_supply", "f8"), ("inv_J_base", "f8"),
])


@dataclass(frozen=True)
class ValveParams:
    """Moog D633-313A class direct-drive proportional valve (Table 1)."""

    #: 20 l/min per land pair at 35 bar/land: one of the D633 series' nominal flows
    #: (5/10/20/40 l/min), the one that matches the pump of Table 1. The flow code of
    #: "-313A" was not verified.
    q_rated: float = TABLE1.pump_flow_max_lpm * LPM  # [m^3/s]
    dp_rated: float = 35.0 * BAR  # [Pa], D633 rating is per land (70 bar valve drop)
    #: sqrt_reg error vs sqrt is < 0.1 % above 20 bar of drop and the orifice
    #: conductance stays finite at zero drop, so explicit integrators stay stable.
    dp0: float = 1.0 * BAR  # [Pa]
    #: 100 Hz, zeta 0.7: a second-order lag with zeta 0.7 has its -3 dB point near
    #: its natural frequency, the D633's small-signal bandwidth class (~100 Hz).
    f_n: float = 100.0  # [Hz]
    zeta: float = 0.7  # [-]
    #: null offset (spool bias), normalised; 0 = ideal null.
    xv_bias: float = 0.0  # [-]
    u_max: float = 10.0  # [V], +/-10 V command input
    #: laminar leakage conductance per land [m^3/(s Pa)]. Not in the paper; the default
    #: joints choose it so that the linearised damping (A13) equals Table 2
    #: (:func:`calibrated_joint`). Null P->T leakage is c_leak * dp.
    c_leak: float = 1.0e-12

    @property
    def k_orifice(self) -> float:
        """Land flow coefficient ``q_rated / sqrt(dp_rated)`` [m^3/(s Pa^0.5)]: A1-A2's
        ``Cd w sqrt(2/rho)`` at full opening."""
        return self.q_rated / math.sqrt(self.dp_rated)


#: Port relief valves (``CylinderParams.port_relief``): none; one per chamber to the tank;
#: cross-port (each chamber's relief into the other chamber).
PORT_RELIEF_KINDS = ("none", "tank", "cross")
PORT_RELIEF_NONE, PORT_RELIEF_TANK, PORT_RELIEF_CROSS = range(3)


#: Load-holding valves (``CylinderParams.load_holding``): none; a counterbalance valve in
#: each cylinder line, piloted by the other line (:func:`smcspo.world.hydraulics.
#: counterbalance_opening`).
LOAD_HOLDING_KINDS = ("none", "counterbalance")
LOAD_HOLDING_NONE, LOAD_HOLDING_COUNTERBALANCE = range(2)


@dataclass(frozen=True)
class CylinderParams:
    """Differential cylinder of Table 1 and its chamber model (A7-A8)."""

    d_piston: float = TABLE1.piston_diameter_m  # [m]
    d_rod: float = TABLE1.rod_diameter_m  # [m]
    stroke: float = TABLE1.stroke_m  # [m]
    #: valve-to-cylinder hose and port volume per chamber (about 1 m of 8 mm bore)
    V0: float = 5.0e-5  # [m^3]
    #: effective bulk modulus: mineral oil 1.4-1.8 GPa, lowered for hoses and air
    beta: float = 1.0e9  # [Pa]
    beta_min_frac: float = 1.0e-3  # beta at the cavitation floor, fraction of beta [-]
    p_cav: float = 0.2 * BAR  # [Pa abs], air release / vapour pressure order
    p_air: float = 1.0 * BAR  # [Pa], beta recovers to 63 % at p_cav + p_air
    #: make-up flow below p_cav (what an anti-cavitation check or vapour fills)
    k_cav: float = 1.0e-8  # [m^3/(s Pa)]
    M_p: float = 3.0  # [kg], piston + rod of a 40/22 x 200 cylinder (steel)
    B_p: float = 2.0e3  # [N s/m], seal viscous friction (eq. 2-3's beta_1, beta_2)
    F_c: float = 100.0  # [N], seal Coulomb friction, ~4 % of stall force at 20 bar
    v_c: float = 1.0e-3  # [m/s], tanh width
    #: end stops: 5e7 N/m gives ~0.1 mm at stall force; c_stop near critical
    k_stop: float = 5.0e7  # [N/m]
    c_stop: float = 2.0e5  # [N s/m]
    #: laminar cross-port leakage A -> B through the piston (a bypass/damping orifice),
    #: [m^3/(s Pa)]. 0 by default: the default joints meet Table 2's damping through the
    #: valve's leakage instead (:func:`calibrated_joint`).
    c_bypass: float = 0.0
    #: port relief valves, one per chamber (issue 18): "tank" (to the tank, the
    #: default), "cross" (into the other chamber) or "none". A load pushed against a
    #: closed valve compresses the trapped oil; without them 8 kN m on the end effector
    #: reached 852-1027 bar abs, which no rig survives.
    port_relief: str = "tank"
    #: cracking pressure: above the supply relief (200 bar) and the pump's 210 bar, so
    #: that the valve's own metering never opens it, below a 250 bar cylinder rating
    p_port_relief: float = 230.0 * BAR  # [Pa abs]
    #: the valve's rated flow passes at this rise above cracking
    dp_port_override: float = 10.0 * BAR  # [Pa]
    #: twice the valve's rated flow: a load driving the piston at 1 m/s (75 l/min on
    #: the piston side) lifts the pressure some 20 bar above cracking
    q_port_relief: float = 40.0 * LPM  # [m^3/s] at dp_port_override
    dp_port_width: float = 0.5 * BAR  # [Pa], softplus width of the opening
    #: load-holding valves (issue 18, part 5): "none" (the default) or "counterbalance",
    #: one counterbalance valve at each cylinder port, piloted by the other line: a
    #: chamber's oil leaves only when ``p_chamber + psi_cb p_other >= p_cb`` (the
    #: standard counterbalance characteristic; the oil enters freely through its check).
    load_holding: str = "none"
    #: setting: at least 1.3 times the highest pressure the load alone induces in a
    #: chamber, the usual rule (so that the valve reseats); here above the 100-120 bar a
    #: chamber holds at rest with the supply on (centred on (ps + pt)/2), far above the
    #: 10-20 bar the links' gravity induces, so that only the pilot opens it
    p_cb: float = 130.0 * BAR  # [Pa]
    #: pilot ratio 3:1, the common one for a load that does not change sign fast
    #: (the manufacturers' series: 1.5, 3, 4.5, 10:1)
    psi_cb: float = 3.0  # [-]
    #: the opening pressure rises this much from cracking to full opening
    dp_cb: float = 20.0 * BAR  # [Pa]

    @property
    def A1(self) -> float:
        """Piston-side area [m^2]."""
        return math.pi / 4.0 * self.d_piston**2

    @property
    def A2(self) -> float:
        """Rod-side (annulus) area [m^2]."""
        return self.A1 - math.pi / 4.0 * self.d_rod**2


@dataclass(frozen=True)
class LinkageParams:
    """Triangle mount ``L(th) = sqrt(a^2 + b^2 - 2ab cos(th + phi0))``.

    Not in the paper. Solved so that 0-90 deg uses the 0.20 m stroke from 15 mm to
    185 mm (15 mm margin at each end) with a 0.33 m retracted pin length; the moment
    arm is 0.085-0.120 m.
    """

    a: float = 0.12  # [m]
    b: float = 0.43829  # [m]
    phi0: float = math.radians(33.840)  # [rad]
    L0: float = 0.33  # [m], retracted pin-to-pin length


@dataclass(frozen=True)
class LinkParams:
    """Rigid link driven by one joint (eq. 3-4).

    ``J_link`` is the inertia about the joint of everything the joint moves except
    the cylinder's piston and rod; the default joints set it so that the linearised J
    equals Table 2 (:func:`calibrated_joint`).
    ``M`` and ``L`` only set the gravity torque (masses are not in the paper).
    """

    J_link: float  # [kg m^2]
    M: float  # [kg]
    L: float  # [m]
    #: "cos" for link2 (eq. 3: M L g cos th), "half_sin" for the end effector
    #: (eq. 4: 0.5 M L g sin th)
    gravity: str = "cos"

    def gravity_amp_phase(self) -> tuple[float, float]:
        """``(g_amp, g_phase)`` with ``tau_g = g_amp cos(th + g_phase)`` [N m, rad]."""
        if self.gravity == "cos":
            return self.M * self.L * G, 0.0
        if self.gravity == "half_sin":
            return 0.5 * self.M * self.L * G, -0.5 * math.pi
        raise ValueError(f"LinkParams.gravity: {self.gravity!r}, allowed 'cos', 'half_sin'")


@dataclass(frozen=True)
class CylinderJointParams:
    """One hydraulic joint: valve, cylinder, linkage and link."""

    link: LinkParams
    valve: ValveParams = field(default_factory=ValveParams)
    cylinder: CylinderParams = field(default_factory=CylinderParams)
    linkage: LinkageParams = field(default_factory=LinkageParams)


@dataclass(frozen=True)
class SupplyParams:
    """Pump, relief valve, supply compliance and tank (Table 1)."""

    q_pump: float = TABLE1.pump_flow_max_lpm * LPM  # [m^3/s]
    p_pump_max: float = TABLE1.pump_pressure_max_bar * BAR  # [Pa]
    dp_pump_cut: float = 5.0 * BAR  # [Pa]
    #: Table 1 prints 20 bar. Taken as 20 MPa = 200 bar (``smcspo.paper.DEPARTURES``,
    #: "Table 1"): a relief set just under the 210 bar pump maximum is the usual
    #: arrangement, and 20 bar (2.5 kN stall force) could not lift links whose identified
    #: inertias are hundreds of kg m^2. Set 20 bar here to reproduce the table literally.
    p_relief: float = 200.0 * BAR  # [Pa]
    #: the whole pump flow passes at 5 bar override
    dp_override: float = 5.0 * BAR  # [Pa]
    dp_relief: float = 0.5 * BAR  # [Pa], softplus width
    #: 0.1 l of oil per 100 bar: a small accumulator plus hoses
    c_supply: float = 1.0e-11  # [m^3/Pa]
    p_tank: float = 1.0 * BAR  # [Pa abs]


#: The base drive's gear ratio [-], rotor inertia [kg m^2] and motor bearing friction
#: [N m s/rad]: a 1 kW class AC servo; the load side is calibrated against them.
_N_GEAR, _J_ROTOR, _B_MOTOR = 100.0, 1.6e-4, 1.0e-3

#: The default plant's free parameters, calibrated against the identification experiment
#: itself (issue 18): ``smcspo identify`` on the default hydraulic slave
#: (``examples/free-motion --set slave.model="hydraulic"``) returns Table 2's J_s, D_s.
#: Found by :func:`smcspo.identify.calibrate_to_table2`, a fixed-point iteration
#: (J_link / (J_fit / J_s), c_leak * (D_fit / D_s), B_out - (D_fit - D_s)) that converged
#: in 5 steps from :func:`centred_calibration`; rounded to 5 digits. Keys: link inertia
#: ``J_link`` [kg m^2] and valve leakage ``c_leak`` [m^3/(s Pa)] per cylinder joint
#: ``(link2, end_effector)``, the base's output damping ``B_out`` [N m s/rad].
#: The linearised inertias (34 and 82 kg m^2 against Table 2's 59.5 and 303) are lower
#: because the oil column's resonance (docs/hydraulic-model.md) and the spool held open
#: at the gravity-hold point make a second-order fit read more inertia than there is.
CALIBRATION = {
    "J_link": (33.689, 82.432),
    "c_leak": (3.4649e-12, 8.7603e-13),
    "B_out": 1640.8,
}


@dataclass(frozen=True)
class BaseParams:
    """Base joint: AC servo motor and gear (1 kW class servo; not in the paper)."""

    n_gear: float = _N_GEAR  # [-]
    eta_gear: float = 0.9  # [-], planetary/harmonic reducer class
    J_rotor: float = _J_ROTOR  # [kg m^2], 1 kW AC servo rotor class
    #: base load inertia, set so that J_load + n^2 J_rotor = Table 2's J_s
    J_load: float = TABLE2.J_s[0] - _N_GEAR**2 * _J_ROTOR  # [kg m^2]
    B_motor: float = _B_MOTOR  # [N m s/rad], motor bearings
    #: output viscous friction, calibrated so that ``identify`` returns Table 2's D_s
    #: (:data:`CALIBRATION`; the Coulomb term looks like damping at the excitation's
    #: speeds); far above a bare gearbox's, it stands for the drive's speed loop
    B_out: float = CALIBRATION["B_out"]  # [N m s/rad]
    T_c_out: float = 20.0  # [N m]
    om_c: float = 0.01  # [rad/s]
    T_motor_max: float = 9.5  # [N m], peak torque of a 1 kW (3.18 N m rated) servo
    w_motor_knee: float = 3000.0 * 2.0 * math.pi / 60.0  # [rad/s], rated 3000 rpm
    w_motor_max: float = 5000.0 * 2.0 * math.pi / 60.0  # [rad/s], max 5000 rpm


def _significant(x: float, digits: int) -> float:
    """``x`` rounded to ``digits`` significant digits."""
    return float(f"{x:.{digits}g}")


def calibrated_joint(joint: str, link: LinkParams) -> CylinderJointParams:
    """A cylinder joint with the default valve, cylinder and linkage, and the link inertia
    and valve leakage that make its linearised model at mid-stroke (:func:`linearised_joint`)
    Table 2's ``J_s``, ``D_s`` (eq. 48):

        J_link = J_s - M_p r^2
        c_leak = (A1^2 + A2^2) / (2 (D_s / r^2 - B_p))

    the second from A13 for unequal areas without bypass, ``D = r^2 (B_p + (A1^2 +
    A2^2)/(2 c_leak))``, with ``r`` the moment arm at mid-stroke (:func:`mid_stroke_angle`).
    ``link.J_link`` is replaced. ``r`` is taken to 5 significant digits (10 um) and
    ``c_leak`` to 4, the precision of the defaults that the stored reference runs
    (``tests/reference``) were made with; the linearised J and D are then Table 2's
    within 4e-8 and 1.1e-4 relative, the rest left to :func:`identified_unit`.
    """
    j = JOINTS.index(joint)
    jp = CylinderJointParams(link=link)
    g, cy = jp.linkage, jp.cylinder
    r = _significant(moment_arm(g.a, g.b, g.phi0, mid_stroke_angle(jp)), 5)
    c_leak = _significant((cy.A1**2 + cy.A2**2) / (2.0 * (TABLE2.B_s[j] / r**2 - cy.B_p)), 4)
    return replace(jp, link=replace(link, J_link=TABLE2.J_s[j] - cy.M_p * r**2),
                   valve=replace(jp.valve, c_leak=c_leak))


_LINKS = {"link2": LinkParams(J_link=0.0, M=40.0, L=0.5, gravity="cos"),
          "end_effector": LinkParams(J_link=0.0, M=30.0, L=0.8, gravity="half_sin")}


def identification_calibrated_joint(joint: str) -> CylinderJointParams:
    """A default cylinder joint with :data:`CALIBRATION`'s link inertia and leakage."""
    k = ("link2", "end_effector").index(joint)
    jp = CylinderJointParams(link=replace(_LINKS[joint], J_link=CALIBRATION["J_link"][k]))
    return replace(jp, valve=replace(jp.valve, c_leak=CALIBRATION["c_leak"][k]))


def _default_link2() -> CylinderJointParams:
    return identification_calibrated_joint("link2")


def _default_end_effector() -> CylinderJointParams:
    return identification_calibrated_joint("end_effector")


@dataclass(frozen=True)
class HydraulicSlaveParams:
    """The whole physical slave: ``base`` (motor), ``link2``, ``end_effector``
    (cylinders) and the shared ``supply``."""

    base: BaseParams = field(default_factory=BaseParams)
    link2: CylinderJointParams = field(default_factory=_default_link2)
    end_effector: CylinderJointParams = field(default_factory=_default_end_effector)
    supply: SupplyParams = field(default_factory=SupplyParams)

    def cylinder_joints(self) -> tuple[CylinderJointParams, CylinderJointParams]:
        """``(link2, end_effector)``, the order of the ``cyl`` records."""
        return self.link2, self.end_effector


def centred_calibration() -> HydraulicSlaveParams:
    """The calibration before issue 18: link inertias, leakages and the base's damping
    that make the linearised model at mid-stroke, spool centred
    (:func:`linearised_joint`), Table 2's (:func:`calibrated_joint`). ``identify`` on it
    finds J 71 % (link2) and 143 % (end effector) above Table 2 and the base's D 32 %
    above (docs/hydraulic-model.md): the joint does not operate at that point."""
    b = BaseParams(B_out=TABLE2.B_s[0] - _N_GEAR**2 * _B_MOTOR)
    return HydraulicSlaveParams(base=b, link2=calibrated_joint("link2", _LINKS["link2"]),
                                end_effector=calibrated_joint("end_effector",
                                                              _LINKS["end_effector"]))


def compile_hydraulic_params(p: HydraulicSlaveParams) -> tuple[np.ndarray, np.ndarray]:
    """Flatten ``p`` into ``(cyl, sup)``: ``CYL_PARAMS[2]`` and ``SUP_PARAMS[1]``."""
    cyl = np.zeros(N_CYL, dtype=CYL_PARAMS)
    for k, jp in enumerate(p.cylinder_joints()):
        v, cy, g, l = jp.valve, jp.cylinder, jp.linkage, jp.link
        r = cyl[k]
        r["q_rated"], r["dp_rated"], r["dp0"], r["c_leak"] = (
            v.q_rated, v.dp_rated, v.dp0, v.c_leak)
        r["k_orifice"] = v.k_orifice
        r["w_v"], r["zeta_v"] = 2.0 * math.pi * v.f_n, v.zeta
        r["xv_bias"], r["u_max"] = v.xv_bias, v.u_max
        r["A1"], r["A2"], r["stroke"] = cy.A1, cy.A2, cy.stroke
        r["V01"], r["V02"], r["beta"] = cy.V0, cy.V0, cy.beta
        r["beta_min"] = cy.beta_min_frac * cy.beta
        r["p_cav"], r["p_air"], r["k_cav"] = cy.p_cav, cy.p_air, cy.k_cav
        r["c_bypass"] = cy.c_bypass
        r["port_relief"] = PORT_RELIEF_KINDS.index(cy.port_relief)
        r["p_port"], r["dp_port"] = cy.p_port_relief, cy.dp_port_width
        r["k_port"] = cy.q_port_relief / cy.dp_port_override
        r["load_holding"] = LOAD_HOLDING_KINDS.index(cy.load_holding)
        r["p_cb"], r["psi_cb"], r["dp_cb"] = cy.p_cb, cy.psi_cb, cy.dp_cb
        r["M_p"], r["B_p"], r["F_c"], r["v_c"] = cy.M_p, cy.B_p, cy.F_c, cy.v_c
        r["k_stop"], r["c_stop"] = cy.k_stop, cy.c_stop
        r["a"], r["b"], r["phi0"], r["L0"] = g.a, g.b, g.phi0, g.L0
        r["J_link"] = l.J_link
        r["g_amp"], r["g_phase"] = l.gravity_amp_phase()
        r["g_cos"] = r["g_amp"] * math.cos(r["g_phase"] - g.phi0)
        r["g_sin"] = r["g_amp"] * math.sin(r["g_phase"] - g.phi0)
        r["inv_v_c"] = 1.0 / cy.v_c
    sup = np.zeros(1, dtype=SUP_PARAMS)
    s, b, q = sup[0], p.base, p.supply
    s["q_pump"], s["p_pump_max"], s["dp_pump_cut"] = q.q_pump, q.p_pump_max, q.dp_pump_cut
    s["p_relief"], s["k_relief"] = q.p_relief, q.q_pump / q.dp_override
    s["dp_relief"], s["c_supply"], s["p_tank"] = q.dp_relief, q.c_supply, q.p_tank
    s["n_gear"], s["eta_gear"], s["J_rotor"], s["J_load"] = (
        b.n_gear, b.eta_gear, b.J_rotor, b.J_load)
    s["B_motor"], s["B_out"], s["T_c_out"], s["om_c"] = (
        b.B_motor, b.B_out, b.T_c_out, b.om_c)
    s["T_motor_max"], s["w_motor_knee"], s["w_motor_max"] = (
        b.T_motor_max, b.w_motor_knee, b.w_motor_max)
    s["inv_om_c"], s["inv_dp_pump_cut"] = 1.0 / b.om_c, 1.0 / q.dp_pump_cut
    s["inv_dp_relief"], s["inv_c_supply"] = 1.0 / q.dp_relief, 1.0 / q.c_supply
    s["inv_J_base"] = 1.0 / (b.J_load + b.n_gear * b.n_gear * b.J_rotor)
    # recarray views: attribute access from Python too (numba reads both alike)
    return cyl.view(np.recarray), sup.view(np.recarray)


def mid_stroke_angle(jp: CylinderJointParams) -> float:
    """Joint angle at which the piston is at half stroke [rad]."""
    g = jp.linkage
    return joint_angle_at_length(g.a, g.b, g.phi0, g.L0 + 0.5 * jp.cylinder.stroke)


def centred_bridge(p: HydraulicSlaveParams, joint: str) -> tuple[float, float, float]:
    """The valve-cylinder bridge linearised about the centred spool at mid-stroke, piston
    force in steady chamber balance (A7 with ``p' = 0``; A9-A11):

        qa - q_ab = A1 x',  qb - q_ab = A2 x'
        qa = k_q xv - 2 c_leak (p1 - pm),  qb = k_q xv + 2 c_leak (p2 - pm)
        q_ab = c_bypass (p1 - p2),  pm = (ps + pt)/2

    Returns ``(F0, F_xv, F_v)``: force at ``xv = x' = 0`` [N] (the unequal areas'
    ``(A1 - A2) pm``), its slope per unit of normalised spool [N] and per piston speed
    [N s/m] (without the seal friction ``B_p``).
    """
    jp: CylinderJointParams = getattr(p, joint)
    cy, v = jp.cylinder, jp.valve
    kq = centred_flow_gain(p, joint)
    cl, cb = v.c_leak, cy.c_bypass
    pm = 0.5 * (rest_supply_pressure(p) + p.supply.p_tank)
    # unknowns d1 = p1 - pm, d2 = p2 - pm
    M = np.array([[-2.0 * cl - cb, cb], [-cb, 2.0 * cl + cb]])
    d_xv = np.linalg.solve(M, [-kq, -kq])
    d_v = np.linalg.solve(M, [cy.A1, cy.A2])
    F_xv = cy.A1 * d_xv[0] - cy.A2 * d_xv[1]
    F_v = cy.A1 * d_v[0] - cy.A2 * d_v[1]
    return (cy.A1 - cy.A2) * pm, float(F_xv), float(F_v)


def linearised_joint(p: HydraulicSlaveParams, joint: str) -> tuple[float, float]:
    """Linearised joint inertia and damping ``(J, D)`` [kg m^2, N m s/rad] of the
    physical joint, in N m: the counterpart of eq. 48 / Table 2 up to the unit of the
    identified input (:func:`identified_unit`).

    Base: ``J = J_load + n^2 J_rotor``, ``D = B_out + n^2 B_motor``.

    Cylinder joints, at mid-stroke with the spool centred and the pressure terms of A7
    neglected as the paper does for A12-A13 (:func:`centred_bridge`):

        J = J_link + M_p r^2,   D = r^2 (B_p - F_v)

    Without bypass ``-F_v = (A1^2 + A2^2) / (2 c_leak)``, A13's ``A_e^2/k_p`` for unequal
    areas. The Coulomb term is left to the perturbation (A15's F_e).
    """
    if joint == "base":
        b = p.base
        return b.J_load + b.n_gear**2 * b.J_rotor, b.B_out + b.n_gear**2 * b.B_motor
    if joint not in ("link2", "end_effector"):
        raise ValueError(f"joint: {joint!r}, allowed 'base', 'link2', 'end_effector'")
    jp: CylinderJointParams = getattr(p, joint)
    g, cy = jp.linkage, jp.cylinder
    r = moment_arm(g.a, g.b, g.phi0, mid_stroke_angle(jp))
    J = jp.link.J_link + cy.M_p * r * r
    _, _, F_v = centred_bridge(p, joint)
    return J, r * r * (cy.B_p - F_v)


def identified_unit(p: HydraulicSlaveParams, joint: str, D_s: float) -> float:
    """``gamma``: units of the identified input ``u_s`` per N m of joint torque, given
    the controllers' damping ``D_s`` (eq. 48): ``gamma = D_s / D`` with ``D`` the
    physical linearised damping. Eq. 48 in the identified unit is then
    ``gamma J th'' + gamma D th' = u_s`` with ``u_s = gamma * torque``; 1 for the base.

    The identified input is not a torque (``docs/hydraulic-model.md``): Table 2's J and D
    are ``gamma`` times the physical ones, with one ``gamma`` per joint when the
    physical J/D equals Table 2's (the defaults are calibrated so).
    """
    if joint == "base":
        return 1.0
    return D_s / linearised_joint(p, joint)[1]


# ------------------------------------------------------------ controller interface


def rest_supply_pressure(p: HydraulicSlaveParams) -> float:
    """Supply pressure at rest, the whole pump flow over the relief valve [Pa abs]:
    ``p_relief + dp_override`` (the state :func:`hydraulic_slave_rest_state` starts in)."""
    return p.supply.p_relief + p.supply.dp_override


def centred_flow_gain(p: HydraulicSlaveParams, joint: str) -> float:
    """Flow gain ``k_q = dQ/dxv`` of one metering land at the centred, unloaded operating
    point [m^3/s per unit of normalised spool] (A10): each land sees half the supply-to-
    tank drop, ``dp = (ps - pt)/2``, so ``k_q = q_rated sqrt_reg(dp)/sqrt(dp_rated)``."""
    jp: CylinderJointParams = getattr(p, joint)
    v = jp.valve
    dp = 0.5 * (rest_supply_pressure(p) - p.supply.p_tank)
    return v.q_rated * dp / (dp * dp + v.dp0**2) ** 0.25 / math.sqrt(v.dp_rated)


def valve_torque_gain(p: HydraulicSlaveParams, joint: str) -> float:
    """``K_T``: steady joint torque per volt of valve command at mid-stroke, spool
    centred, piston held [N m/V] (A13's ``A_e k_q / k_p`` through the moment arm;
    :func:`centred_bridge`). Against the damping of :func:`linearised_joint` it gives the
    steady speed per volt ``K_T / D``, the valve's flow gain through the piston.

    The controllers' ``u_s`` (identified unit) becomes ``valve_V = u_s / K_u`` with
    ``K_u = gamma K_T`` (:func:`identified_unit`), so that eq. 48's steady speed
    ``u_s / D_s`` is the valve's.
    """
    jp: CylinderJointParams = getattr(p, joint)
    g, v = jp.linkage, jp.valve
    r = moment_arm(g.a, g.b, g.phi0, mid_stroke_angle(jp))
    _, F_xv, _ = centred_bridge(p, joint)
    return r * F_xv / v.u_max


def null_adjust_volts(p: HydraulicSlaveParams, joint: str) -> float:
    """Valve command [V] at which the centred bridge holds the unloaded piston: cancels
    the extending force ``(A1 - A2) pm`` of the unequal areas (see
    ``docs/hydraulic-model.md``), ``xv0 = -F0 / F_xv`` (:func:`centred_bridge`). The
    amplifier's null adjustment made at commissioning; it does not remove the valve's
    own ``xv_bias`` (a null offset the controllers must live with)."""
    jp: CylinderJointParams = getattr(p, joint)
    F0, F_xv, _ = centred_bridge(p, joint)
    return -F0 / F_xv * jp.valve.u_max


def base_torque_per_motor_torque(p: HydraulicSlaveParams) -> float:
    """Joint torque per N m of motor torque, ``eta n``: the base's ``u_s`` [N m at the
    joint] becomes the motor command ``u_s / (eta n)``."""
    return p.base.eta_gear * p.base.n_gear


# ------------------------------------------------- the machine as built (issue 18)

#: Oil temperatures at which the two viscosities of the Walther law are given [deg C]
#: (ASTM D341 takes its two points there; ISO 3448 grades oils by the 40 deg C one).
T_NU_LO_C, T_NU_HI_C = 40.0, 100.0
#: deg C to K
KELVIN = 273.15


@dataclass(frozen=True)
class OilParams:
    """The hydraulic oil and its temperature.

    Default: an ISO VG 46 mineral oil (HLP 46), 46 mm^2/s at 40 deg C (ISO 3448's
    midpoint of the grade) and 6.8 mm^2/s at 100 deg C (viscosity index about 100, a
    typical HLP 46 datasheet value), with the laminar coefficients of the valve and
    cylinder (leakage, bypass, seal viscous friction) taken to hold at
    ``reference_temperature`` = 40 deg C, the temperature the grade is rated at and the
    one servo valve datasheets quote their leakage at (Moog's catalogues: "HLP 46 at
    40 deg C"). :func:`oil_viscosity` gives the viscosity in between.
    """

    temperature: float = 40.0  # [deg C]
    reference_temperature: float = 40.0  # [deg C]
    nu_40: float = 46.0  # [mm^2/s]
    nu_100: float = 6.8  # [mm^2/s]


def oil_viscosity(temperature_C: float, nu_40: float, nu_100: float) -> float:
    """Kinematic viscosity [mm^2/s] at ``temperature_C`` [deg C] of an oil with the
    viscosities ``nu_40`` and ``nu_100`` [mm^2/s] at 40 and 100 deg C, by the Walther
    equation of ASTM D341:

        log10(log10(nu + 0.7)) = A - B log10(T),   T in K

    with ``A`` and ``B`` through the two points. ASTM D341 states it for ``nu >= 2``
    mm^2/s (a VG 46 oil is above that up to about 150 deg C)."""
    if not nu_40 > nu_100 > 0.0:
        raise ValueError(f"oil viscosities: need nu_40 > nu_100 > 0, got {nu_40}, {nu_100}")
    z_lo = math.log10(math.log10(nu_40 + 0.7))
    z_hi = math.log10(math.log10(nu_100 + 0.7))
    t_lo, t_hi = math.log10(T_NU_LO_C + KELVIN), math.log10(T_NU_HI_C + KELVIN)
    B = (z_lo - z_hi) / (t_hi - t_lo)
    A = z_lo + B * t_lo
    return 10.0 ** (10.0 ** (A - B * math.log10(temperature_C + KELVIN))) - 0.7


def viscosity_ratio(oil: OilParams) -> float:
    """``nu(temperature) / nu(reference_temperature)`` (:func:`oil_viscosity`); exactly 1
    at the reference temperature."""
    if oil.temperature == oil.reference_temperature:
        return 1.0
    return (oil_viscosity(oil.temperature, oil.nu_40, oil.nu_100)
            / oil_viscosity(oil.reference_temperature, oil.nu_40, oil.nu_100))


@dataclass(frozen=True)
class UnitVariation:
    """One cylinder's servo valve as built against its datasheet (the valve's own
    record, :class:`ValveParams`, is the datasheet).

    ``null_drift``: added to the datasheet null ``xv_bias`` [fraction of full opening]
    (thermal and pressure null shift of a D633 class valve: under 1.5 % over its
    range, the datasheet's); ``flow_gain_factor``: times the rated flow (the series'
    rated flow tolerance, +-10 %); ``leakage_factor``: times the laminar leakage
    (unit-to-unit spread and wear; a datasheet gives the new valve's leakage).
    """

    null_drift: float = 0.0  # [-]
    flow_gain_factor: float = 1.0  # [-]
    leakage_factor: float = 1.0  # [-]


@dataclass(frozen=True)
class PlantVariation:
    """How the machine as built differs from its datasheet: the oil's temperature and
    each valve's unit variation ``(link2, end_effector)``. The default is none."""

    oil: OilParams = field(default_factory=OilParams)
    units: tuple[UnitVariation, UnitVariation] = (UnitVariation(), UnitVariation())


def as_built(p: HydraulicSlaveParams, var: PlantVariation) -> HydraulicSlaveParams:
    """The machine as built: the datasheet ``p`` with the variations ``var``.

    Per cylinder joint, with ``r = nu(T) / nu(T_ref)`` (:func:`viscosity_ratio`):

        c_leak   -> c_leak * leakage_factor / r   (laminar: Q = (h^3 w / 12 mu L) dp)
        c_bypass -> c_bypass / r                  (laminar too)
        B_p      -> B_p * r                       (viscous: F = mu A v / h)
        q_rated  -> q_rated * flow_gain_factor    (the metering orifices' turbulent flow
                                                   does not depend on viscosity: Merritt,
                                                   Hydraulic Control Systems, 1967, ch. 3)
        xv_bias  -> xv_bias + null_drift

    The dynamic viscosity goes as the kinematic one (the density changes by under 4 %
    over 20-60 deg C); the bulk modulus's temperature dependence is left out. With no
    variation ``p`` comes back unchanged (the same floats).
    """
    r = viscosity_ratio(var.oil)
    joints = {}
    for name, u in zip(CYLINDER_JOINTS, var.units):
        jp: CylinderJointParams = getattr(p, name)
        v, cy = jp.valve, jp.cylinder
        joints[name] = replace(
            jp,
            valve=replace(v, c_leak=v.c_leak * u.leakage_factor / r,
                          q_rated=v.q_rated * u.flow_gain_factor,
                          xv_bias=v.xv_bias + u.null_drift),
            cylinder=replace(cy, c_bypass=cy.c_bypass / r, B_p=cy.B_p * r))
    return replace(p, **joints)


# ------------------------------------------------------------------ from a scenario


def from_scenario(sc) -> HydraulicSlaveParams:
    """The datasheet of a scenario's physical slave: its ``[hydraulic.*]`` sections
    without ``[hydraulic.oil]`` and ``[hydraulic.variation]``, in SI units (defaults when
    the scenario has none). What the controllers' model starts from
    (:class:`smcspo.config.hydraulic.InterfaceModelConfig`); the plant that runs is
    :func:`as_built_from_scenario`."""
    h = sc.hydraulic
    if h is None:
        return HydraulicSlaveParams()
    v, cy, g, lk, su, b = h.valve, h.cylinder, h.linkage, h.links, h.supply, h.base
    bar, lpm = BAR, LPM
    joints = []
    for k, gravity in enumerate(("cos", "half_sin")):
        joints.append(CylinderJointParams(
            link=LinkParams(J_link=lk.inertia[k], M=lk.mass_kg[k], L=lk.length_m[k],
                               gravity=gravity),
            valve=ValveParams(
                q_rated=v.rated_flow_lpm[k] * lpm, dp_rated=v.rated_drop_bar[k] * bar,
                dp0=v.sqrt_width_bar[k] * bar, f_n=v.natural_frequency_hz[k],
                zeta=v.damping_ratio[k], xv_bias=v.null_offset[k],
                u_max=v.command_limit_V[k], c_leak=v.leakage_m3_per_s_Pa[k]),
            cylinder=CylinderParams(
                d_piston=cy.piston_diameter_m[k], d_rod=cy.rod_diameter_m[k],
                stroke=cy.stroke_m[k], V0=cy.dead_volume_m3[k], beta=cy.bulk_modulus_Pa[k],
                beta_min_frac=cy.bulk_modulus_min_fraction[k], p_cav=cy.cavitation_bar[k] * bar,
                p_air=cy.air_release_bar[k] * bar,
                k_cav=cy.cavitation_conductance_m3_per_s_Pa[k], M_p=cy.piston_mass_kg[k],
                B_p=cy.viscous_friction_Ns_per_m[k], F_c=cy.coulomb_friction_N[k],
                v_c=cy.coulomb_width_m_per_s[k], k_stop=cy.stop_stiffness_N_per_m[k],
                c_stop=cy.stop_damping_Ns_per_m[k],
                c_bypass=cy.bypass_conductance_m3_per_s_Pa[k],
                port_relief=cy.port_relief, p_port_relief=cy.port_relief_bar[k] * bar,
                dp_port_override=cy.port_relief_override_bar[k] * bar,
                q_port_relief=cy.port_relief_flow_lpm[k] * lpm,
                dp_port_width=cy.port_relief_width_bar[k] * bar,
                load_holding=cy.load_holding, p_cb=cy.load_holding_bar[k] * bar,
                psi_cb=cy.load_holding_pilot_ratio[k], dp_cb=cy.load_holding_open_bar[k] * bar),
            linkage=LinkageParams(a=g.a_m[k], b=g.b_m[k], phi0=math.radians(g.phi0_deg[k]),
                                     L0=g.retracted_length_m[k])))
    rpm = 2.0 * math.pi / 60.0
    return HydraulicSlaveParams(
        base=BaseParams(
            n_gear=b.gear_ratio, eta_gear=b.gear_efficiency, J_rotor=b.rotor_inertia,
            J_load=b.load_inertia, B_motor=b.motor_damping, B_out=b.output_damping,
            T_c_out=b.coulomb_Nm, om_c=b.coulomb_width_rad_per_s,
            T_motor_max=b.torque_limit_Nm, w_motor_knee=b.rated_speed_rpm * rpm,
            w_motor_max=b.max_speed_rpm * rpm),
        link2=joints[0], end_effector=joints[1],
        supply=SupplyParams(
            q_pump=su.pump_flow_lpm * lpm, p_pump_max=su.pump_max_bar * bar,
            dp_pump_cut=su.pump_cutoff_bar * bar, p_relief=su.relief_bar * bar,
            dp_override=su.relief_override_bar * bar, dp_relief=su.relief_width_bar * bar,
            c_supply=su.compliance_m3_per_Pa, p_tank=su.tank_bar * bar))


def variation_from_scenario(sc) -> PlantVariation:
    """A scenario's ``[hydraulic.oil]`` and ``[hydraulic.variation]`` (none when the
    scenario has no ``[hydraulic]``)."""
    h = sc.hydraulic
    if h is None:
        return PlantVariation()
    o, v = h.oil, h.variation
    return PlantVariation(
        oil=OilParams(temperature=o.temperature_C, reference_temperature=o.reference_temperature_C,
                      nu_40=o.viscosity_40C_mm2_per_s, nu_100=o.viscosity_100C_mm2_per_s),
        units=tuple(UnitVariation(null_drift=v.null_drift[k], flow_gain_factor=v.flow_gain_factor[k],
                                  leakage_factor=v.leakage_factor[k]) for k in range(N_CYL)))


def as_built_from_scenario(sc) -> HydraulicSlaveParams:
    """The physical slave that runs: the datasheet (:func:`from_scenario`) with the
    scenario's variations (:func:`as_built`, :func:`variation_from_scenario`)."""
    return as_built(from_scenario(sc), variation_from_scenario(sc))
