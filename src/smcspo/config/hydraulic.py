"""Sections of the hydraulic slave (``slave.model = "hydraulic"``, eq. 2-4 and Appendix A):
valves, cylinders, linkages, links, supply, base drive, and the interface between the
controllers' ``u_s`` and the valve volts and motor torque.

Defaults come from the physics module (:mod:`smcspo.hydraulic_params`), where each value's
source and reasoning is written; here they are converted to the file's units (bar, l/min,
degrees, rpm). Per-cylinder fields take one number (both cylinders) or
``[link2, end_effector]``.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Optional

from pydantic import BeforeValidator, Field, model_validator

from smcspo import hydraulic_params as _hp
from smcspo.config.fields import (
    Bool, Cyl2, NonNeg, NonNegCyl2, Num, Pos, PosCyl2, Section, broadcast_per_cylinder,
)

_V = _hp.ValveParams()
_C = _hp.CylinderParams()
_G = _hp.LinkageParams()
_S = _hp.SupplyParams()
_B = _hp.BaseParams()
_L2 = _hp.HydraulicSlaveParams().link2
_EE = _hp.HydraulicSlaveParams().end_effector
_BAR = _hp.BAR
_LPM = _hp.LPM


class ValveConfig(Section):
    """Servo valves, Moog D633-313A class, one per cylinder (A1-A2)."""

    rated_flow_lpm: PosCyl2 = (_V.q_rated / _LPM,) * 2
    """Flow per land pair at full opening and ``rated_drop_bar`` per land, l/min."""
    rated_drop_bar: PosCyl2 = (_V.dp_rated / _BAR,) * 2
    """Pressure drop per metering land at which ``rated_flow_lpm`` is rated, bar."""
    sqrt_width_bar: PosCyl2 = (_V.dp0 / _BAR,) * 2
    """Width of the square-root regularisation near zero drop, bar."""
    leakage_m3_per_s_Pa: PosCyl2 = (_L2.valve.c_leak, _EE.valve.c_leak)
    """Laminar leakage conductance per land, m^3/(s Pa); sets the identified damping."""
    natural_frequency_hz: PosCyl2 = (_V.f_n,) * 2
    """Spool natural frequency, Hz."""
    damping_ratio: PosCyl2 = (_V.zeta,) * 2
    """Spool damping ratio."""
    null_offset: Cyl2 = (_V.xv_bias,) * 2
    """Spool null offset, fraction of full opening (-1 to 1)."""
    command_limit_V: PosCyl2 = (_V.u_max,) * 2
    """Valve command saturation, V (full opening at this command)."""


class CylinderConfig(Section):
    """Differential cylinders (Table 1) and their chambers (A7-A8)."""

    piston_diameter_m: PosCyl2 = (_C.d_piston,) * 2
    """Piston (bore) diameter, m (Table 1: 0.04 m); sets the piston-side area A1."""
    rod_diameter_m: PosCyl2 = (_C.d_rod,) * 2
    """Rod diameter, m (Table 1: 0.022 m); the rod-side area is A1 minus the rod's."""
    stroke_m: PosCyl2 = (_C.stroke,) * 2
    """Piston stroke, m (Table 1: 20 cm); end stops at 0 and the stroke."""
    dead_volume_m3: PosCyl2 = (_C.V0,) * 2
    """Hose and port volume per chamber, m^3."""
    bulk_modulus_Pa: PosCyl2 = (_C.beta,) * 2
    """Effective bulk modulus of the oil, hoses and air, Pa (A7's beta)."""
    bulk_modulus_min_fraction: PosCyl2 = (_C.beta_min_frac,) * 2
    """Bulk modulus at the cavitation floor, fraction of bulk_modulus_Pa."""
    cavitation_bar: PosCyl2 = (_C.p_cav / _BAR,) * 2
    """Cavitation floor, bar absolute."""
    air_release_bar: PosCyl2 = (_C.p_air / _BAR,) * 2
    """Pressure band above the floor over which the bulk modulus recovers, bar."""
    cavitation_conductance_m3_per_s_Pa: PosCyl2 = (_C.k_cav,) * 2
    """Make-up flow conductance into a chamber below ``cavitation_bar``, m^3/(s Pa)."""
    piston_mass_kg: NonNegCyl2 = (_C.M_p,) * 2
    """Piston and rod mass, kg (A8's M_p)."""
    viscous_friction_Ns_per_m: NonNegCyl2 = (_C.B_p,) * 2
    """Seal viscous friction, N s/m (A8's B_p)."""
    coulomb_friction_N: NonNegCyl2 = (_C.F_c,) * 2
    """Seal Coulomb friction, N (part of A8's F_p)."""
    coulomb_width_m_per_s: PosCyl2 = (_C.v_c,) * 2
    """Piston speed over which the Coulomb friction rises (tanh width), m/s."""
    stop_stiffness_N_per_m: PosCyl2 = (_C.k_stop,) * 2
    """Stiffness of the end stops at either end of the stroke, N/m."""
    stop_damping_Ns_per_m: NonNegCyl2 = (_C.c_stop,) * 2
    """Damping of the end stops, N s/m."""
    bypass_conductance_m3_per_s_Pa: NonNegCyl2 = (_C.c_bypass,) * 2
    """Laminar cross-port leakage A -> B through the piston, m^3/(s Pa) (0: none)."""
    port_relief: Literal["tank", "cross", "none"] = _C.port_relief
    """Port relief valves, one per chamber: to the ``"tank"``, ``"cross"``-port into the
    other chamber, or ``"none"``."""
    port_relief_bar: PosCyl2 = (_C.p_port_relief / _BAR,) * 2
    """Port relief cracking pressure, bar absolute."""
    port_relief_override_bar: PosCyl2 = (_C.dp_port_override / _BAR,) * 2
    """Rise above cracking at which a port relief passes ``port_relief_flow_lpm``, bar."""
    port_relief_flow_lpm: PosCyl2 = (_C.q_port_relief / _LPM,) * 2
    """Flow a port relief passes at ``port_relief_override_bar`` above cracking, l/min."""
    port_relief_width_bar: PosCyl2 = (_C.dp_port_width / _BAR,) * 2
    """Width of the port relief's smooth opening, bar."""
    load_holding: Literal["none", "counterbalance"] = _C.load_holding
    """Load-holding valves: ``"counterbalance"``, one at each cylinder port, piloted by the
    other line (a chamber's oil leaves only when its pressure plus
    ``load_holding_pilot_ratio`` times the other's reaches ``load_holding_bar``), or
    ``"none"``."""
    load_holding_bar: PosCyl2 = (_C.p_cb / _BAR,) * 2
    """Counterbalance setting: its opening pressure at which it cracks, bar."""
    load_holding_pilot_ratio: PosCyl2 = (_C.psi_cb,) * 2
    """Counterbalance pilot ratio (area ratio of pilot to load side)."""
    load_holding_open_bar: PosCyl2 = (_C.dp_cb / _BAR,) * 2
    """Rise of the opening pressure from cracking to full opening, bar."""


class LinkageConfig(Section):
    """Triangle mounts ``L(th) = sqrt(a^2 + b^2 - 2 a b cos(th + phi0))`` (not in the
    paper; see docs/hydraulic-model.md)."""

    a_m: PosCyl2 = (_G.a,) * 2
    """First side of the mount triangle (joint to one pin), m: ``a`` of L(th)."""
    b_m: PosCyl2 = (_G.b,) * 2
    """Second side of the mount triangle (joint to the other pin), m: ``b`` of L(th)."""
    phi0_deg: Cyl2 = (math.degrees(_G.phi0),) * 2
    """Angle offset of the mount triangle, degrees: ``phi0`` of L(th)."""
    retracted_length_m: PosCyl2 = (_G.L0,) * 2
    """Pin-to-pin length with the piston fully retracted, m."""


class LinksConfig(Section):
    """The links the cylinders move (eq. 3-4): inertia about the joint without the
    piston, and the mass and length that set gravity (``M L g cos th`` for link2, eq. 3;
    ``0.5 M L g sin th`` for the end effector, eq. 4)."""

    inertia: PosCyl2 = (_L2.link.J_link, _EE.link.J_link)
    """Link inertia about its joint without the piston, kg m^2."""
    mass_kg: NonNegCyl2 = (_L2.link.M, _EE.link.M)
    """Link mass that sets the gravity torque, kg (M of eq. 3-4)."""
    length_m: NonNegCyl2 = (_L2.link.L, _EE.link.L)
    """Link length that sets the gravity torque, m (L of eq. 3-4)."""


class SupplyConfig(Section):
    """Pump, relief valve and tank (Table 1; pressures bar absolute)."""

    pump_flow_lpm: Pos = _S.q_pump / _LPM
    """Pump delivery, l/min (Table 1's Q_max: 20 l/min)."""
    pump_max_bar: Pos = _S.p_pump_max / _BAR
    """Pump pressure limit, bar absolute (Table 1's P_max: 210 bar)."""
    pump_cutoff_bar: Pos = _S.dp_pump_cut / _BAR
    """Band above pump_max_bar over which the pump flow falls to 0, bar."""
    relief_bar: Pos = _S.p_relief / _BAR
    """Relief cracking pressure, bar (Table 1 prints 20; 200 taken, see the docs)."""
    relief_override_bar: Pos = _S.dp_override / _BAR
    """Rise above cracking at which the relief passes the whole pump flow, bar."""
    relief_width_bar: Pos = _S.dp_relief / _BAR
    """Width of the relief valve's smooth opening, bar."""
    compliance_m3_per_Pa: Pos = _S.c_supply
    """Compliance of the supply node (accumulator and hoses), m^3/Pa."""
    tank_bar: Pos = _S.p_tank / _BAR
    """Tank (return) pressure, bar absolute."""


class BaseDriveConfig(Section):
    """Base: AC servo motor and gear (1 kW class; not in the paper)."""

    gear_ratio: Pos = _B.n_gear
    """Gear ratio, motor turns per joint turn."""
    gear_efficiency: Annotated[Num, Field(gt=0, le=1)] = _B.eta_gear
    """Gear efficiency, fraction (0 to 1]."""
    rotor_inertia: NonNeg = _B.J_rotor
    """Motor rotor inertia, kg m^2, motor side."""
    load_inertia: Pos = _B.J_load
    """Base load inertia about the vertical axis, kg m^2, joint side."""
    motor_damping: NonNeg = _B.B_motor
    """Motor viscous friction, N m s/rad, motor side."""
    output_damping: NonNeg = _B.B_out
    """Output viscous friction, N m s/rad, joint side (stands for the drive's speed loop)."""
    coulomb_Nm: NonNeg = _B.T_c_out
    """Coulomb friction, N m, joint side."""
    coulomb_width_rad_per_s: Pos = _B.om_c
    """Joint speed over which the Coulomb friction rises (tanh width), rad/s."""
    torque_limit_Nm: Pos = _B.T_motor_max
    """Motor peak torque, N m, motor side."""
    rated_speed_rpm: Pos = _B.w_motor_knee * 60.0 / (2.0 * math.pi)
    """Motor rated speed, rpm, motor side: the end of the flat peak torque."""
    max_speed_rpm: Pos = _B.w_motor_max * 60.0 / (2.0 * math.pi)
    """Motor speed at which the available torque falls to 0, rpm, motor side."""


class InterfaceModelConfig(Section):
    """The machine as the slave station believes it: the valve, cylinder, linkage, links
    and supply of its actuator interface and of its SPO's gravity model.

    A real controller does not know the plant. Every key left out takes the machine's
    **datasheet** value, the one ``[hydraulic.valve]``, ``[hydraulic.cylinder]``,
    ``[hydraulic.linkage]``, ``[hydraulic.links]`` and ``[hydraulic.supply]`` give
    (:func:`smcspo.hydraulic_params.from_scenario`), never the machine as built: the oil's
    temperature (``[hydraulic.oil]``) and each valve's null drift, flow-gain tolerance
    and leakage spread (``[hydraulic.variation]``) act on the plant only
    (:func:`smcspo.hydraulic_params.as_built`). The valves' leakage and null are not
    taken even from ``[hydraulic.valve]``: they default to the datasheet constants (the
    keys' defaults; a centred null), since a changed leakage or null there is the plant
    departing from its datasheet. What the machine is really like the controller learns
    by commissioning (``smcspo commission``), into the keys below."""

    rated_flow_lpm: Optional[PosCyl2] = None
    """Believed valve rated flow, l/min (``[hydraulic.valve]``'s key)."""
    rated_drop_bar: Optional[PosCyl2] = None
    """Believed valve rated drop per land, bar (``[hydraulic.valve]``'s key)."""
    leakage_m3_per_s_Pa: Optional[PosCyl2] = None
    """The valves' leakage as the interface believes it, m^3/(s Pa). Default: the
    datasheet's (the default of ``[hydraulic.valve] leakage_m3_per_s_Pa``), not the
    plant's: a leakage changed on the plant is unknown to the controller until
    ``smcspo commission`` measures it."""
    command_limit_V: Optional[PosCyl2] = None
    """Believed valve command saturation, V (``[hydraulic.valve]``'s key)."""
    piston_diameter_m: Optional[PosCyl2] = None
    """Believed piston diameter, m (``[hydraulic.cylinder]``'s key)."""
    rod_diameter_m: Optional[PosCyl2] = None
    """Believed rod diameter, m (``[hydraulic.cylinder]``'s key)."""
    viscous_friction_Ns_per_m: Optional[NonNegCyl2] = None
    """Believed seal viscous friction B_p, N s/m (``[hydraulic.cylinder]``'s key)."""
    coulomb_friction_N: Optional[NonNegCyl2] = None
    """Believed seal Coulomb friction, N (``[hydraulic.cylinder]``'s key)."""
    coulomb_width_m_per_s: Optional[PosCyl2] = None
    """Believed Coulomb tanh width, m/s (``[hydraulic.cylinder]``'s key)."""
    a_m: Optional[PosCyl2] = None
    """Believed mount side ``a``, m (``[hydraulic.linkage]``'s key)."""
    b_m: Optional[PosCyl2] = None
    """Believed mount side ``b``, m (``[hydraulic.linkage]``'s key)."""
    phi0_deg: Optional[Cyl2] = None
    """Believed mount angle offset ``phi0``, degrees (``[hydraulic.linkage]``'s key)."""
    link_mass_kg: Optional[NonNegCyl2] = None
    """The links' masses in the SPO's gravity model (eq. 3-4, 34-37), kg."""
    link_length_m: Optional[NonNegCyl2] = None
    """The links' lengths in the SPO's gravity model (eq. 3-4, 34-37), m."""
    supply_bar: Optional[Pos] = None
    """The supply pressure the bridge inversion assumes, bar abs (default: the plant's
    relief pressure plus its override, where the pump's whole flow passes)."""
    tank_bar: Optional[Pos] = None
    """The tank pressure the bridge inversion assumes, bar abs (default: the plant's)."""
    null_offset: Optional[Cyl2] = None
    """The valves' null as the interface believes it, fraction of full opening (-1 to
    1): the interface commands the spool this much less than its bridge inversion wants
    (with ``null_adjust``). Default 0, the datasheet's centred null, not the plant's
    ``[hydraulic.valve] null_offset``; ``smcspo commission`` measures it."""


class InterfaceConfig(Section):
    """Between the controllers and the physical slave.

    ``u_s`` (the controllers' output, N m of eq. 48) becomes the valve command
    ``valve_V = u_s / K_u * r_mid / r(y_s) + null_V`` (the arm factor only with
    ``arm_compensation``) and the base motor torque ``u_s / (eta n)``.
    ``K_u`` [N m/V] is computed from the linearised valve at mid-stroke unless
    ``valve_gain_Nm_per_V`` gives it; ``null_V`` is the amplifier's null adjustment that
    holds the unloaded piston, less the valve's null as the interface believes it
    (``[hydraulic.interface.model] null_offset``; ``null_adjust = false``: 0 V).
    ``gravity_compensation``: the controllers' model includes the link gravity
    (``tau_g`` of eq. 3-4 from ``[hydraulic.links]``), so that the reaction-torque
    estimate excludes it (eq. 34-37); ``false`` leaves gravity to the perturbation.
    """

    gravity_compensation: Bool = True
    """Include the links' gravity (eq. 3-4) in the controllers' model (see above)."""
    null_adjust: Bool = True
    """Add the valve null ``null_V`` that holds the unloaded piston (false: 0 V)."""
    arm_compensation: Bool = False
    """Scale the valve command by ``r(mid-stroke) / r(y_s)`` (the linkage's moment arm at
    the measured angle), so that ``u_s`` is the same torque over the whole stroke."""
    valve_gain_Nm_per_V: Optional[PosCyl2] = None
    """``K_u``, joint torque per valve volt, N m/V (default: the linearised valve's at
    mid-stroke)."""
    command: Literal["linear", "bridge", "pressure"] = "bridge"
    """How ``u_s`` becomes valve volts: ``"bridge"`` (default), the inverse of the
    valve-cylinder bridge in steady flow at the measured angle and the slave SPO's rate
    estimate, so that the joint delivers eq. 48's ``u_s - D_s th'`` in N m wherever the
    linkage and the chamber pressures put it; ``"linear"``, ``u_s / K_u + null_V``
    (exact only at mid-stroke with the valve centred: the reaction-torque estimate is then
    off by the arm ratio and the orifice's pressure factor, docs/hydraulic-model.md); or
    ``"pressure"``, the bridge plus an inner load-pressure loop on the measured chamber
    pressures (needs ``[hydraulic.transducers]``; **uses pressure transducers: not
    sensorless**, a reference for machines that have them)."""
    pressure_loop_bandwidth_rad_s: Annotated[Num, Field(ge=0, le=2000)] = 0.0
    """``command = "pressure"``: the proportional correction's pole with the piston
    held, rad/s (its gain in V per N of force error follows from the believed valve and
    chambers at mid-stroke, :func:`smcspo.control.compile.pressure_loop_gain`); 0 (the
    default): none. On the valve's pressure gain a proportional loop stiffens the
    actuator and takes the valve's natural damping (eq. 48's D_s) away: in the paper's
    contact runs it went unstable from some 20-50 rad/s (docs/hydraulic-model.md)."""
    pressure_integral_rate_per_s: Annotated[Num, Field(ge=0, le=1000)] = 5.0
    """``command = "pressure"``: the integral action's rate, 1/s: each period the force
    error (``A1`` times the load-pressure error) times this rate and the period is added
    to the bridge's force target; 0: none. 5/s: measured best of 1-50/s on the paper's
    contact runs with leakage x2 and a 1 % null (docs/hydraulic-model.md)."""
    pressure_gain_V_per_bar: Optional[PosCyl2] = None
    """``command = "pressure"``: the loop's gain, V per bar of load-pressure error
    ``p_L = p1 - (A2/A1) p2`` (default: from ``pressure_loop_bandwidth_rad_s``)."""
    model: InterfaceModelConfig = InterfaceModelConfig()
    """What the interface believes of the machine (``[hydraulic.interface.model]``)."""


class TransducersConfig(Section):
    """Pressure transducers on both chambers of each cylinder (``[link2,
    end_effector]``; the two chambers of a cylinder alike), read by the slave station
    once a period. **Absent by default**: Table 1's rig has none, and the sensorless
    estimate is the paper's point. Declaring them logs the pressure-derived reaction
    torque ``tau_e_hat_pressure_Nm`` beside the SPO's estimate, and allows
    ``[hydraulic.interface] command = "pressure"`` and ``[estimator.slave] kind =
    "pressure"``. **Uses pressure transducers: not sensorless.** Readings in bar here,
    Pa inside."""

    noise_std_bar: NonNegCyl2 = (0.0, 0.0)
    """Standard deviation of each reading's Gaussian noise, bar (a 0.25 % class 250 bar
    transducer: about 0.3 bar)."""
    resolution_bar: NonNegCyl2 = (0.0, 0.0)
    """Quantisation step of the readings, bar; 0: none (a 12-bit 250 bar channel: 0.06
    bar)."""
    filter_time_constant_s: Annotated[tuple[Annotated[Num, Field(ge=0, le=1)],
                                            Annotated[Num, Field(ge=0, le=1)]],
                                      BeforeValidator(broadcast_per_cylinder)] = (0.0, 0.0)
    """The station's first-order filter of the readings, s (0 to 1; 0: none)."""
    estimate_bandwidth_rad_s: Annotated[tuple[Annotated[Num, Field(gt=0, le=5000)],
                                              Annotated[Num, Field(gt=0, le=5000)]],
                                        BeforeValidator(broadcast_per_cylinder)] = (
        100.0, 100.0)
    """Low pass of the pressure-derived reaction torque, rad/s (a disturbance observer
    on the pressures' torque less the believed inertia and gravity)."""


_OIL = _hp.OilParams()
Celsius = Annotated[Num, Field(ge=-20, le=150)]
NullDrift = Annotated[Num, Field(ge=-1, le=1)]
Factor = Annotated[Num, Field(gt=0, le=10)]


class OilConfig(Section):
    """The oil and its temperature (the plant as built; the controllers' model does not
    see it). The laminar coefficients of ``[hydraulic.valve]`` and ``[hydraulic.cylinder]``
    (leakage, bypass, seal viscous friction) hold at ``reference_temperature_C``; at
    ``temperature_C`` the plant's leakage and bypass go as ``1/nu`` and its viscous
    friction as ``nu``, the viscosity ``nu`` of the Walther law (ASTM D341) through the
    two viscosities below (:func:`smcspo.hydraulic_params.oil_viscosity`). Default: ISO VG
    46 at its 40 deg C rating, the plant as calibrated."""

    temperature_C: Celsius = _OIL.temperature
    """Oil temperature, deg C (a rig's oil runs at 20-60 deg C)."""
    reference_temperature_C: Celsius = _OIL.reference_temperature
    """Temperature at which the valve's and cylinder's laminar coefficients hold, deg C."""
    viscosity_40C_mm2_per_s: Pos = _OIL.nu_40
    """Kinematic viscosity at 40 deg C, mm^2/s (ISO VG 46: 46)."""
    viscosity_100C_mm2_per_s: Pos = _OIL.nu_100
    """Kinematic viscosity at 100 deg C, mm^2/s (below the 40 deg C one)."""

    @model_validator(mode="after")
    def _viscosity_falls_with_temperature(self) -> "OilConfig":
        if not self.viscosity_100C_mm2_per_s < self.viscosity_40C_mm2_per_s:
            raise ValueError(
                "viscosity_100C_mm2_per_s must be below viscosity_40C_mm2_per_s (got "
                f"{self.viscosity_100C_mm2_per_s:g} and {self.viscosity_40C_mm2_per_s:g})")
        return self


class VariationConfig(Section):
    """Each servo valve as built against its datasheet (``[hydraulic.valve]``), per
    cylinder ``[link2, end_effector]``; the controllers' model does not see it
    (:class:`InterfaceModelConfig`). Default: none."""

    null_drift: Annotated[tuple[NullDrift, NullDrift], BeforeValidator(broadcast_per_cylinder)] = (
        0.0, 0.0)
    """Null drift added to the datasheet's ``null_offset``, fraction of full opening
    (a D633 class valve's null shift: about +-1 %)."""
    flow_gain_factor: Annotated[tuple[Factor, Factor], BeforeValidator(broadcast_per_cylinder)] = (
        1.0, 1.0)
    """Factor on the rated flow (the series' rated flow tolerance: +-10 %)."""
    leakage_factor: Annotated[tuple[Factor, Factor], BeforeValidator(broadcast_per_cylinder)] = (
        1.0, 1.0)
    """Factor on the valve's leakage at the reference temperature (unit spread, wear)."""


class HydraulicConfig(Section):
    """The physical slave (``slave.model = "hydraulic"``); every sub-section defaults."""

    valve: ValveConfig = ValveConfig()
    cylinder: CylinderConfig = CylinderConfig()
    linkage: LinkageConfig = LinkageConfig()
    links: LinksConfig = LinksConfig()
    supply: SupplyConfig = SupplyConfig()
    base: BaseDriveConfig = BaseDriveConfig()
    interface: InterfaceConfig = InterfaceConfig()
    oil: OilConfig = OilConfig()
    variation: VariationConfig = VariationConfig()
    transducers: Optional[TransducersConfig] = None
    """Pressure transducers on the cylinders' chambers; none by default (Table 1)."""
