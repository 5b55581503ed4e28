"""Typed, frozen schema of a scenario file.

Every section of a scenario TOML file is a pydantic model with
``extra="forbid"`` and ``frozen=True``. Numbers are strict: an int is accepted
where a float is expected, but a string or a bool is refused, and so are
``nan`` and ``inf``. Per-joint fields take either one number (broadcast to all
joints) or a list of three ``[base, link2, end_effector]`` and are normalised
to ``tuple[float, float, float]``.

Units: angles in degrees where the key ends in ``_deg`` (and the observer and
controller gains ``k1``, ``k2``, ``K``, ``boundary``, ``eps0_deg``, which the
paper states in degrees); everything else SI, with radians inside stiffness and
damping. Conversion to the internal unit system happens when the scenario is
compiled into numeric parameters, not here.

Checks that involve more than one field (joint ranges, observer forms,
waypoints, duplicates) are made once, in :class:`Scenario`, so that each
refusal can name its full dotted key. They raise
:class:`smcspo.errors.ScenarioError` directly; the file name comes from the
validation context (``{"file": ...}``) given by the loader.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, ClassVar, Literal, NamedTuple, Optional

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationInfo,
    model_validator,
)
from pydantic_core import PydanticCustomError

from smcspo import hydraulic_params as _hp
from smcspo.errors import ScenarioError

JOINTS: tuple[str, str, str] = ("base", "link2", "end_effector")
"""Joint names, in array order (from the ground up)."""

N_JOINTS = len(JOINTS)

SlaveModelName = Literal["identified", "hydraulic"]
"""Slave plant models a scenario may ask for: ``"identified"`` (eq. 48, the default, fast)
or ``"hydraulic"`` (eq. 2-4 and Appendix A, with the ``[hydraulic.*]`` sections)."""

CYLINDER_JOINTS: tuple[str, str] = ("link2", "end_effector")
"""The joints driven by a valve and cylinder, in the order of per-cylinder lists."""

JointName = Literal["base", "link2", "end_effector"]

ObserverMode = Literal["lambda_d", "tau_hw", "explicit"]

#: Design keys of each observer form (eq. 31-33); ``eps0_deg`` belongs to all.
OBSERVER_FORMS: dict[str, tuple[str, ...]] = {
    "lambda_d": ("lambda_d",),
    "tau_hw": ("tau_hw_s",),
    "explicit": ("k1", "k2", "alpha3"),
}
OBSERVER_DESIGN_KEYS: tuple[str, ...] = tuple(k for ks in OBSERVER_FORMS.values() for k in ks)


# --------------------------------------------------------------------------- types


def _number(value: Any) -> float:
    """Accept int or float (not bool, not str); return a float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PydanticCustomError(
            "number_type", "must be a number, got {kind} {value}",
            {"kind": type(value).__name__, "value": repr(value)},
        )
    try:
        return float(value)
    except OverflowError:
        raise PydanticCustomError("finite_number", "must be a finite number") from None


def _integer(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise PydanticCustomError(
            "int_type", "must be an integer, got {kind} {value}",
            {"kind": type(value).__name__, "value": repr(value)},
        )
    return value


def _string(value: Any) -> str:
    if not isinstance(value, str):
        raise PydanticCustomError(
            "string_type", "must be a string, got {kind} {value}",
            {"kind": type(value).__name__, "value": repr(value)},
        )
    return value


def _broadcaster(names: tuple[str, ...], kind: str):
    """A validator that broadcasts one number to the joints ``names`` and checks that a
    list has one entry per joint; its errors are ``<kind>_length`` and ``<kind>_type``."""
    n = len(names)
    expected = f"must be one number or a list of {n} numbers [{', '.join(names)}]"

    def validate(value: Any) -> Any:
        if isinstance(value, (list, tuple)):
            if len(value) != n:
                raise PydanticCustomError(f"{kind}_length", expected + "; got a list of {n}",
                                          {"n": len(value)})
            return tuple(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PydanticCustomError(f"{kind}_type", expected + ", got {kind} {value}",
                                      {"kind": type(value).__name__, "value": repr(value)})
        return (value,) * n

    validate.__doc__ = f"Broadcast one number to the joints {list(names)}; check a list's length."
    return validate


#: The per-joint validator (the loader recognises per-joint fields by it).
_per_joint = _broadcaster(JOINTS, "per_joint")
_per_cylinder = _broadcaster(CYLINDER_JOINTS, "per_cylinder")


def _boolean(value: Any) -> bool:
    if not isinstance(value, bool):
        raise PydanticCustomError("bool_type", "must be true or false (a TOML boolean)")
    return value


def _sequence(value: Any) -> Any:
    if not isinstance(value, (list, tuple)):
        raise PydanticCustomError(
            "list_type", "must be a list, got {kind} {value}",
            {"kind": type(value).__name__, "value": repr(value)},
        )
    return value


Num = Annotated[float, BeforeValidator(_number), Field(allow_inf_nan=False)]
Pos = Annotated[Num, Field(gt=0)]
NonNeg = Annotated[Num, Field(ge=0)]
Int = Annotated[int, BeforeValidator(_integer)]
Str = Annotated[str, BeforeValidator(_string)]

Joint3 = Annotated[tuple[Num, Num, Num], BeforeValidator(_per_joint)]
PosJoint3 = Annotated[tuple[Pos, Pos, Pos], BeforeValidator(_per_joint)]
NonNegJoint3 = Annotated[tuple[NonNeg, NonNeg, NonNeg], BeforeValidator(_per_joint)]
NumList = Annotated[tuple[Num, ...], BeforeValidator(_sequence), Field(min_length=1)]
Bool = Annotated[bool, BeforeValidator(_boolean)]

Cyl2 = Annotated[tuple[Num, Num], BeforeValidator(_per_cylinder)]
PosCyl2 = Annotated[tuple[Pos, Pos], BeforeValidator(_per_cylinder)]
NonNegCyl2 = Annotated[tuple[NonNeg, NonNeg], BeforeValidator(_per_cylinder)]


class _Section(BaseModel):
    """Base of every scenario section: unknown keys refused, immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    #: Fields filled by the loader or by validation, never written in a file.
    internal_keys: ClassVar[frozenset[str]] = frozenset()


# ------------------------------------------------------------------------ sections


class MasterConfig(_Section):
    """Master device, identified model (eq. 38, Table 2)."""

    inertia: PosJoint3
    """J_m, kg m^2."""
    damping: NonNegJoint3
    """B_m, N m s/rad."""
    torque_limit_Nm: PosJoint3
    """Saturation of the master motor torque u_m, N m."""


class SlaveConfig(_Section):
    """Slave device (eq. 39, 48, Table 2) and its joint range."""

    model: SlaveModelName = "identified"
    inertia: PosJoint3
    """J_s, kg m^2 (model value used by the controller and observer)."""
    damping: NonNegJoint3
    """B_s, N m s/rad."""
    torque_limit_Nm: PosJoint3
    """Saturation of the slave input u_s, N m."""
    min_deg: Joint3
    max_deg: Joint3


class MismatchConfig(_Section):
    """Ratios true/model of the plant parameters (1 = the model is exact)."""

    slave_inertia: PosJoint3 = (1.0, 1.0, 1.0)
    slave_damping: PosJoint3 = (1.0, 1.0, 1.0)
    master_inertia: PosJoint3 = (1.0, 1.0, 1.0)
    master_damping: PosJoint3 = (1.0, 1.0, 1.0)


class ImpedanceConfig(_Section):
    """Master target impedance (eq. 40-41): J_d th'' + B_d th' + K_d (th - ref) = ..."""

    inertia: PosJoint3
    """J_d, kg m^2."""
    damping: NonNegJoint3
    """B_d, N m s/rad."""
    stiffness: NonNegJoint3
    """K_d, N m/rad."""
    force_scale: NonNegJoint3
    """k_f, reflected force scale (1 in the paper)."""
    reference_deg: Joint3 = (0.0, 0.0, 0.0)


class ObserverGains(NamedTuple):
    """SPO gains of one device, per joint (eq. 9-13); angles in degrees."""

    k1: tuple[float, float, float]
    """deg/s."""
    k2: tuple[float, float, float]
    """deg/s^2."""
    alpha3: tuple[float, float, float]
    """1/s (square root of a bandwidth)."""
    eps0_deg: tuple[float, float, float]


def design_observer_gains(lambda_d: float, eps0: float) -> tuple[float, float, float]:
    """Pole placement of eq. 31-32 (:func:`smcspo.gains.design_gains`): ``(k1, k2, alpha3)``
    with ``k1`` [deg/s] and ``k2`` [deg/s^2] in the unit of ``eps0`` [deg]."""
    from smcspo.gains import design_gains

    g = design_gains(lambda_d=lambda_d, eps0_deg=eps0)
    return g.k1, g.k2, g.alpha3


class ObserverConfig(_Section):
    """SPO of one device, in one of three forms (eq. 31-33).

    In a file, exactly one of: ``lambda_d``; ``tau_hw_s`` (``lambda_d =
    1/(15 tau_hw_s)``, eq. 33); or explicit ``k1``, ``k2``, ``alpha3``. After
    validation ``mode`` says which form was given and ``k1``, ``k2``,
    ``alpha3`` always hold the gains in use (computed by eq. 32 for the first
    two forms); ``lambda_d`` holds the design bandwidth (``None`` for explicit
    gains) and ``tau_hw_s`` the given time constant (or ``None``).
    """

    internal_keys: ClassVar[frozenset[str]] = frozenset({"mode"})

    mode: Optional[ObserverMode] = None
    lambda_d: Optional[PosJoint3] = None
    """Design bandwidth, 1/s."""
    tau_hw_s: Optional[PosJoint3] = None
    """Hardware time constant, s."""
    k1: Optional[PosJoint3] = None
    """deg/s."""
    k2: Optional[PosJoint3] = None
    """deg/s^2."""
    alpha3: Optional[PosJoint3] = None
    eps0_deg: PosJoint3
    """SPO boundary layer, deg (> 0)."""

    def gains(self) -> ObserverGains:
        """The gains in use, whatever form the file gave."""
        return ObserverGains(self.k1, self.k2, self.alpha3, self.eps0_deg)  # type: ignore[arg-type]


class ObserversConfig(_Section):
    slave: ObserverConfig
    master: ObserverConfig


class PidConfig(_Section):
    """Baseline PID slave controller (the paper's Fig. 10 comparison).

    Either ``bandwidth`` (1/s: gains placing the three closed-loop poles of the model
    plant ``J s^2 + B s`` at ``-bandwidth``, ``kp = 3 l^2 J``, ``ki = l^3 J``,
    ``kd = max(0, 3 l J - B)``) or explicit ``kp`` [N m/rad], ``ki`` [N m/(rad s)],
    ``kd`` [N m s/rad]. The derivative acts on the filtered error (first order,
    ``derivative_filter_s``); the integral term is clamped to ``integral_limit_Nm`` and
    frozen while the actuator saturates (anti-windup).
    """

    bandwidth: Optional[PosJoint3] = None
    kp: Optional[NonNegJoint3] = None
    ki: Optional[NonNegJoint3] = None
    kd: Optional[NonNegJoint3] = None
    derivative_filter_s: PosJoint3 = (0.005, 0.005, 0.005)
    integral_limit_Nm: PosJoint3 = (2.0e4, 2.0e4, 2.0e4)

    @model_validator(mode="after")
    def _one_form(self) -> "PidConfig":
        explicit = [k for k in ("kp", "ki", "kd") if getattr(self, k) is not None]
        if self.bandwidth is not None and explicit:
            raise ValueError("give either bandwidth or explicit kp, ki, kd, not both")
        if self.bandwidth is None and len(explicit) != 3:
            raise ValueError("give bandwidth, or all of kp, ki, kd")
        return self


class ControllerConfig(_Section):
    """Slave controller: sliding mode with SPO (eq. 19-27; ``kind = "smcspo"``, the
    default) or the baseline PID (``kind = "pid"`` with a ``[controller.pid]`` section)."""

    kind: Literal["smcspo", "pid"] = "smcspo"
    pid: Optional[PidConfig] = None

    c: PosJoint3
    """Sliding surface slope, 1/s."""
    K: PosJoint3
    """Robust gain, deg/s^2."""
    boundary: PosJoint3
    """Controller boundary layer e, deg/s (> 0)."""

    @model_validator(mode="after")
    def _pid_needs_section(self) -> "ControllerConfig":
        if self.kind == "pid" and self.pid is None:
            raise ValueError('kind = "pid" needs a [controller.pid] section (bandwidth, or kp, ki, kd)')
        return self


class SensorsConfig(_Section):
    """Joint angle sensors of both devices."""

    noise_std_deg: NonNegJoint3 = (0.0, 0.0, 0.0)
    resolution_deg: NonNegJoint3 = (0.0, 0.0, 0.0)
    """Quantisation step; 0 means no quantisation."""


class Move(_Section):
    """Waypoints of the operator's hand on one joint (piecewise between them)."""

    joint: JointName
    times_s: NumList
    angles_deg: NumList


class Replay(_Section):
    """Recorded master trajectory the operator replays (from ``replay_csv``).

    ``theta_m_deg`` maps joint names to angle samples at the times ``t``.
    """

    file: str
    t: tuple[float, ...]
    theta_m_deg: dict[str, tuple[float, ...]]


class OperatorConfig(_Section):
    """The operator's hand: a spring-damper pulling the master to its target."""

    internal_keys: ClassVar[frozenset[str]] = frozenset({"replay"})

    stiffness: NonNegJoint3
    """N m/rad."""
    damping: NonNegJoint3
    """N m s/rad."""
    replay_csv: Optional[Str] = None
    """Path relative to the scenario file's folder."""
    moves: tuple[Move, ...] = ()
    replay: Optional[Replay] = None


class Obstacle(_Section):
    """A one-sided spring-damper wall on one slave joint."""

    joint: JointName
    position_deg: Num
    side: Literal["above", "below"]
    """``above``: contact when the slave angle exceeds position_deg; ``below``: under it."""
    stiffness: Pos
    """N m/rad."""
    damping: NonNeg = 0.0
    """N m s/rad."""


class EnvironmentConfig(_Section):
    obstacles: tuple[Obstacle, ...] = ()


class Disturbance(_Section):
    """External torque injected on a slave joint, between start_s and end_s."""

    joint: JointName
    kind: Literal["step", "sine"]
    amplitude_Nm: Num
    frequency_hz: Optional[Pos] = None
    """Required for sine, refused for step."""
    start_s: NonNeg = 0.0
    end_s: Optional[Num] = None
    phase_deg: Num = 0.0
    """Sine only."""



# ------------------------------------------------------------- hydraulic slave
#
# Defaults come from the physics module (smcspo.hydraulic_params), where each value's
# source and reasoning is written; here they are converted to the file's units.
# Per-cylinder fields take one number (both cylinders) or [link2, end_effector].

_V = _hp.ValveParams()
_C = _hp.CylinderParams()
_G = _hp.LinkageParams()
_S = _hp.SupplyParams()
_B = _hp.BaseParams()
_L2 = _hp.HydraulicSlaveParams().link2
_EE = _hp.HydraulicSlaveParams().end_effector
_BAR = _hp.BAR
_LPM = _hp.LPM


class ValveConfig(_Section):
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


class CylinderConfig(_Section):
    """Differential cylinders (Table 1) and their chambers (A7-A8)."""

    piston_diameter_m: PosCyl2 = (_C.d_piston,) * 2
    rod_diameter_m: PosCyl2 = (_C.d_rod,) * 2
    stroke_m: PosCyl2 = (_C.stroke,) * 2
    dead_volume_m3: PosCyl2 = (_C.V0,) * 2
    """Hose and port volume per chamber, m^3."""
    bulk_modulus_Pa: PosCyl2 = (_C.beta,) * 2
    bulk_modulus_min_fraction: PosCyl2 = (_C.beta_min_frac,) * 2
    """Bulk modulus at the cavitation floor, fraction of bulk_modulus_Pa."""
    cavitation_bar: PosCyl2 = (_C.p_cav / _BAR,) * 2
    """Cavitation floor, bar absolute."""
    air_release_bar: PosCyl2 = (_C.p_air / _BAR,) * 2
    """Pressure band above the floor over which the bulk modulus recovers, bar."""
    cavitation_conductance_m3_per_s_Pa: PosCyl2 = (_C.k_cav,) * 2
    piston_mass_kg: NonNegCyl2 = (_C.M_p,) * 2
    viscous_friction_Ns_per_m: NonNegCyl2 = (_C.B_p,) * 2
    coulomb_friction_N: NonNegCyl2 = (_C.F_c,) * 2
    coulomb_width_m_per_s: PosCyl2 = (_C.v_c,) * 2
    stop_stiffness_N_per_m: PosCyl2 = (_C.k_stop,) * 2
    stop_damping_Ns_per_m: NonNegCyl2 = (_C.c_stop,) * 2
    bypass_conductance_m3_per_s_Pa: NonNegCyl2 = (_C.c_bypass,) * 2
    """Laminar cross-port leakage A -> B through the piston, m^3/(s Pa) (0: none)."""


class LinkageConfig(_Section):
    """Triangle mounts ``L(th) = sqrt(a^2 + b^2 - 2 a b cos(th + phi0))`` (not in the
    paper; see docs/hydraulic-model.md)."""

    a_m: PosCyl2 = (_G.a,) * 2
    b_m: PosCyl2 = (_G.b,) * 2
    phi0_deg: Cyl2 = (math.degrees(_G.phi0),) * 2
    retracted_length_m: PosCyl2 = (_G.L0,) * 2
    """Pin-to-pin length with the piston fully retracted, m."""


class LinksConfig(_Section):
    """The links the cylinders move (eq. 3-4): inertia about the joint without the
    piston, and the mass and length that set gravity (``M L g cos th`` for link2, eq. 3;
    ``0.5 M L g sin th`` for the end effector, eq. 4)."""

    inertia: PosCyl2 = (_L2.link.J_link, _EE.link.J_link)
    """kg m^2."""
    mass_kg: NonNegCyl2 = (_L2.link.M, _EE.link.M)
    length_m: NonNegCyl2 = (_L2.link.L, _EE.link.L)


class SupplyConfig(_Section):
    """Pump, relief valve and tank (Table 1; pressures bar absolute)."""

    pump_flow_lpm: Pos = _S.q_pump / _LPM
    pump_max_bar: Pos = _S.p_pump_max / _BAR
    pump_cutoff_bar: Pos = _S.dp_pump_cut / _BAR
    """Band above pump_max_bar over which the pump flow falls to 0, bar."""
    relief_bar: Pos = _S.p_relief / _BAR
    """Relief cracking pressure, bar (Table 1 prints 20; 200 taken, see the docs)."""
    relief_override_bar: Pos = _S.dp_override / _BAR
    """Rise above cracking at which the relief passes the whole pump flow, bar."""
    relief_width_bar: Pos = _S.dp_relief / _BAR
    compliance_m3_per_Pa: Pos = _S.c_supply
    tank_bar: Pos = _S.p_tank / _BAR


class BaseDriveConfig(_Section):
    """Base: AC servo motor and gear (1 kW class; not in the paper)."""

    gear_ratio: Pos = _B.n_gear
    gear_efficiency: Annotated[Num, Field(gt=0, le=1)] = _B.eta_gear
    rotor_inertia: NonNeg = _B.J_rotor
    """kg m^2, motor side."""
    load_inertia: Pos = _B.J_load
    """kg m^2, joint side."""
    motor_damping: NonNeg = _B.B_motor
    """N m s/rad, motor side."""
    output_damping: NonNeg = _B.B_out
    """N m s/rad, joint side (stands for the drive's speed loop)."""
    coulomb_Nm: NonNeg = _B.T_c_out
    coulomb_width_rad_per_s: Pos = _B.om_c
    torque_limit_Nm: Pos = _B.T_motor_max
    """Motor peak torque, N m, motor side."""
    rated_speed_rpm: Pos = _B.w_motor_knee * 60.0 / (2.0 * math.pi)
    max_speed_rpm: Pos = _B.w_motor_max * 60.0 / (2.0 * math.pi)


class InterfaceConfig(_Section):
    """Between the controllers and the physical slave.

    ``u_s`` (the controllers' output, N m of eq. 48) becomes the valve command
    ``valve_V = u_s / K_u * r_mid / r(y_s) + null_V`` (the arm factor only with
    ``arm_compensation``) and the base motor torque ``u_s / (eta n)``.
    ``K_u`` [N m/V] is computed from the linearised valve at mid-stroke unless
    ``valve_gain_Nm_per_V`` gives it; ``null_V`` is the amplifier's null adjustment that
    holds the unloaded piston (``null_adjust = false``: 0 V).
    ``gravity_compensation``: the controllers' model includes the link gravity
    (``tau_g`` of eq. 3-4 from ``[hydraulic.links]``), so that the reaction-torque
    estimate excludes it (eq. 34-37); ``false`` leaves gravity to the perturbation.
    """

    gravity_compensation: Bool = True
    null_adjust: Bool = True
    arm_compensation: Bool = False
    """Scale the valve command by ``r(mid-stroke) / r(y_s)`` (the linkage's moment arm at
    the measured angle), so that ``u_s`` is the same torque over the whole stroke."""
    valve_gain_Nm_per_V: Optional[PosCyl2] = None
    command: Literal["linear", "bridge"] = "bridge"
    """How ``u_s`` becomes valve volts: ``"bridge"`` (default), the inverse of the
    valve-cylinder bridge in steady flow at the measured angle and the slave SPO's rate
    estimate, so that the joint delivers eq. 48's ``u_s - D_s th'`` in N m wherever the
    linkage and the chamber pressures put it; or ``"linear"``, ``u_s / K_u + null_V``
    (exact only at mid-stroke with the valve centred: the reaction-torque estimate is then
    off by the arm ratio and the orifice's pressure factor, docs/hydraulic-model.md)."""


class HydraulicConfig(_Section):
    """The physical slave (``slave.model = "hydraulic"``); every sub-section defaults."""

    valve: ValveConfig = ValveConfig()
    cylinder: CylinderConfig = CylinderConfig()
    linkage: LinkageConfig = LinkageConfig()
    links: LinksConfig = LinksConfig()
    supply: SupplyConfig = SupplyConfig()
    base: BaseDriveConfig = BaseDriveConfig()
    interface: InterfaceConfig = InterfaceConfig()

# ------------------------------------------------------------------------ scenario


class Scenario(_Section):
    """A validated scenario: one simulation's configuration, immutable.

    ``raw`` is the merged raw dict (preset + file + overrides) that was
    validated, ready to be written beside the results; ``source_file`` the file
    it came from.
    """

    internal_keys: ClassVar[frozenset[str]] = frozenset({"source_file", "raw"})

    name: Annotated[Str, Field(min_length=1)]
    description: Str = ""
    preset: Str = "paper"
    duration_s: Annotated[Num, Field(gt=0, le=1e5)]
    control_rate_hz: Annotated[Num, Field(gt=0, le=1e6)] = 1000.0
    plant_substeps: Annotated[Int, Field(ge=1, le=1000)] = 10
    plant_integrator: Literal["adaptive", "rk4"] = "adaptive"
    """Hydraulic slave: ``adaptive`` (error-controlled Dormand-Prince 5(4) steps to
    ``plant_tolerance``) or ``rk4`` (``plant_substeps`` fixed steps, constant cost per
    period). The identified slave always steps exactly, by RK4 substeps in contact."""
    plant_tolerance: Annotated[Num, Field(ge=1e-12, le=1e-2)] = 1e-7
    """Local error per adaptive step, relative to each state's scale plus its size."""
    seed: Annotated[Int, Field(ge=0)] = 0

    master: MasterConfig
    slave: SlaveConfig
    mismatch: MismatchConfig = MismatchConfig()
    impedance: ImpedanceConfig
    observer: ObserversConfig
    controller: ControllerConfig
    sensors: SensorsConfig = SensorsConfig()
    operator: OperatorConfig
    environment: EnvironmentConfig = EnvironmentConfig()
    disturbances: tuple[Disturbance, ...] = ()
    hydraulic: Optional[HydraulicConfig] = None
    """Physical slave parameters; filled with defaults when ``slave.model = "hydraulic"``."""

    source_file: str = "<unknown>"
    raw: dict[str, Any] = Field(default_factory=dict, repr=False)

    def to_dict(self, *, include_raw: bool = False) -> dict[str, Any]:
        """The validated scenario as plain JSON-able data (tuples become lists)."""
        exclude = set() if include_raw else {"raw"}
        if self.hydraulic is None:
            exclude.add("hydraulic")
        return self.model_dump(mode="json", exclude=exclude or None)

    @property
    def dt_s(self) -> float:
        """Control period, s."""
        return 1.0 / self.control_rate_hz

    @model_validator(mode="after")
    def _check(self, info: ValidationInfo) -> "Scenario":
        file = (info.context or {}).get("file", self.source_file)

        def fail(key: str, message: str) -> None:
            raise ScenarioError(file, key, message)

        lo, hi = self.slave.min_deg, self.slave.max_deg
        for j, name in enumerate(JOINTS):
            if not lo[j] < hi[j]:
                fail(f"slave.max_deg[{j}]",
                     f"joint {name}: max_deg ({hi[j]:g}) must be > min_deg ({lo[j]:g})")

        def in_range(key: str, j: int, angle: float) -> None:
            if not lo[j] <= angle <= hi[j]:
                fail(key, f"{angle:g} deg is outside the {JOINTS[j]} joint range "
                          f"[{lo[j]:g}, {hi[j]:g}] deg (slave.min_deg, slave.max_deg)")

        for side in ("slave", "master"):
            self._resolve_observer(side, fail)

        seen: dict[str, int] = {}
        for i, mv in enumerate(self.operator.moves):
            key = f"operator.moves[{i}]"
            j = JOINTS.index(mv.joint)
            if mv.joint in seen:
                fail(f"{key}.joint", f"joint {mv.joint!r} already has a move "
                                     f"(operator.moves[{seen[mv.joint]}]); at most one move per joint")
            seen[mv.joint] = i
            if len(mv.angles_deg) != len(mv.times_s):
                fail(f"{key}.angles_deg", f"must have as many entries as times_s "
                                          f"({len(mv.times_s)}), got {len(mv.angles_deg)}")
            for k, t in enumerate(mv.times_s):
                if t < 0:
                    fail(f"{key}.times_s[{k}]", f"must be >= 0, got {t:g}")
                if k and not t > mv.times_s[k - 1]:
                    fail(f"{key}.times_s[{k}]", f"times must be strictly increasing; "
                                                f"{t:g} follows {mv.times_s[k - 1]:g}")
            for k, a in enumerate(mv.angles_deg):
                in_range(f"{key}.angles_deg[{k}]", j, a)

        rp = self.operator.replay
        if self.operator.replay_csv is not None and rp is None:
            fail("operator.replay_csv", "the CSV was not loaded (use load_scenario/loads_scenario)")
        if rp is not None:
            for name, series in rp.theta_m_deg.items():
                j = JOINTS.index(name)
                if name in seen:
                    fail("operator.replay_csv",
                         f"joint {name!r} is both in operator.moves[{seen[name]}] and in "
                         f"{rp.file}; give each joint one source")
                for k, a in enumerate(series):
                    if not lo[j] <= a <= hi[j]:
                        fail("operator.replay_csv",
                             f"{rp.file}: column theta_m_deg.{name}, row {k + 1}: {a:g} deg is "
                             f"outside the joint range [{lo[j]:g}, {hi[j]:g}] deg")

        for i, ob in enumerate(self.environment.obstacles):
            in_range(f"environment.obstacles[{i}].position_deg", JOINTS.index(ob.joint),
                     ob.position_deg)

        for i, d in enumerate(self.disturbances):
            key = f"disturbances[{i}]"
            if d.kind == "sine" and d.frequency_hz is None:
                fail(f"{key}.frequency_hz", "required for kind = 'sine' (must be > 0, Hz)")
            if d.kind == "step":
                for extra in ("frequency_hz", "phase_deg"):
                    if extra in d.model_fields_set:
                        fail(f"{key}.{extra}", "only allowed for kind = 'sine'; "
                                               "remove it for kind = 'step'")
            if d.end_s is not None and not d.end_s > d.start_s:
                fail(f"{key}.end_s", f"must be > start_s ({d.start_s:g}), got {d.end_s:g}")
        self._check_hydraulic(fail)
        return self

    def _check_hydraulic(self, fail: Any) -> None:
        """The ``[hydraulic]`` sections belong to ``slave.model = "hydraulic"``: default
        them there, refuse them elsewhere, and check the cylinders fit the joint range."""
        if self.slave.model != "hydraulic":
            if self.hydraulic is not None:
                fail("hydraulic", 'the [hydraulic] sections need slave.model = "hydraulic" '
                                  f"(slave.model is {self.slave.model!r})")
            return
        if self.hydraulic is None:
            self.__dict__["hydraulic"] = HydraulicConfig()
        h = self.hydraulic
        assert h is not None
        for key in ("slave_inertia", "slave_damping"):
            if getattr(self.mismatch, key) != (1.0, 1.0, 1.0):
                fail(f"mismatch.{key}", 'must be 1 with slave.model = "hydraulic": the '
                                        "physical model is the true plant (set its "
                                        "[hydraulic.*] parameters instead)")
        c, g = h.cylinder, h.linkage
        for k, name in enumerate(CYLINDER_JOINTS):
            if not c.rod_diameter_m[k] < c.piston_diameter_m[k]:
                fail(f"hydraulic.cylinder.rod_diameter_m[{k}]",
                     f"joint {name}: must be < piston_diameter_m ({c.piston_diameter_m[k]:g} m)")
            j = JOINTS.index(name)
            a, b, phi0, L0 = g.a_m[k], g.b_m[k], math.radians(g.phi0_deg[k]), g.retracted_length_m[k]
            for end, th_deg in (("min_deg", self.slave.min_deg[j]), ("max_deg", self.slave.max_deg[j])):
                th = math.radians(th_deg)
                if not 0.0 < th + phi0 < math.pi:
                    fail(f"hydraulic.linkage.phi0_deg[{k}]",
                         f"joint {name}: at slave.{end} = {th_deg:g} deg the moment arm "
                         "vanishes or reverses (need 0 < th + phi0 < 180 deg)")
                x = math.sqrt(a * a + b * b - 2 * a * b * math.cos(th + phi0)) - L0
                if not 0.0 <= x <= c.stroke_m[k]:
                    fail(f"hydraulic.linkage.retracted_length_m[{k}]",
                         f"joint {name}: at slave.{end} = {th_deg:g} deg the piston is at "
                         f"{1e3 * x:.1f} mm, outside the stroke [0, {1e3 * c.stroke_m[k]:g}] mm")

    def _resolve_observer(self, side: str, fail: Any) -> None:
        """Check one observer section gives exactly one form; fill its gains."""
        ob: ObserverConfig = getattr(self.observer, side)
        key = f"observer.{side}"
        given = [k for k in OBSERVER_DESIGN_KEYS if getattr(ob, k) is not None]
        forms = [m for m, ks in OBSERVER_FORMS.items() if any(k in given for k in ks)]
        allowed = ("give exactly one of: lambda_d (with eps0_deg); tau_hw_s (with eps0_deg); "
                   "k1, k2 and alpha3 (with eps0_deg)")
        if ob.mode is not None:  # already resolved (e.g. a copy of a validated scenario)
            return
        if not forms:
            fail(key, f"no observer gains given; {allowed}")
        if len(forms) > 1:
            fail(key, f"mixes observer forms ({', '.join(given)}); {allowed}")
        mode = forms[0]
        if mode == "explicit":
            missing = [k for k in OBSERVER_FORMS["explicit"] if getattr(ob, k) is None]
            if missing:
                fail(f"{key}.{missing[0]}",
                     f"explicit gains need k1, k2 and alpha3; missing: {', '.join(missing)}")
            lam = None
        else:
            if mode == "tau_hw":
                lam = tuple(1.0 / (15.0 * tau) for tau in ob.tau_hw_s)  # eq. 33
            else:
                lam = ob.lambda_d
            designed = [design_observer_gains(l, e) for l, e in zip(lam, ob.eps0_deg)]
            ob.__dict__["k1"] = tuple(g[0] for g in designed)
            ob.__dict__["k2"] = tuple(g[1] for g in designed)
            ob.__dict__["alpha3"] = tuple(g[2] for g in designed)
        # Frozen model: fill the derived fields once, during validation.
        ob.__dict__["lambda_d"] = lam
        ob.__dict__["mode"] = mode


def allowed_keys(model: type[_Section]) -> list[str]:
    """Keys a file may write in the section described by ``model``."""
    return [k for k in model.model_fields if k not in model.internal_keys]
