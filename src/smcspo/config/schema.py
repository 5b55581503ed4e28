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

from smcspo.errors import ScenarioError

JOINTS: tuple[str, str, str] = ("base", "link2", "end_effector")
"""Joint names, in array order (from the ground up)."""

N_JOINTS = len(JOINTS)

SlaveModelName = Literal["identified"]
"""Slave plant models a scenario may ask for (``"hydraulic"`` to come)."""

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


def _per_joint(value: Any) -> Any:
    """Broadcast one number to the three joints; check a list has three entries."""
    if isinstance(value, (list, tuple)):
        if len(value) != N_JOINTS:
            raise PydanticCustomError(
                "per_joint_length",
                "must be one number or a list of 3 numbers [base, link2, end_effector]; "
                "got a list of {n}",
                {"n": len(value)},
            )
        return tuple(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PydanticCustomError(
            "per_joint_type",
            "must be one number or a list of 3 numbers [base, link2, end_effector], "
            "got {kind} {value}",
            {"kind": type(value).__name__, "value": repr(value)},
        )
    return (value,) * N_JOINTS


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

    source_file: str = "<unknown>"
    raw: dict[str, Any] = Field(default_factory=dict, repr=False)

    def to_dict(self, *, include_raw: bool = False) -> dict[str, Any]:
        """The validated scenario as plain JSON-able data (tuples become lists)."""
        exclude = None if include_raw else {"raw"}
        return self.model_dump(mode="json", exclude=exclude)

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
        return self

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
