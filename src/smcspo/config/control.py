"""Sections of the controllers: the master's impedance (eq. 40-41), the SPO of each device
(eq. 9-13, 31-33) and the slave's controller, SMCSPO (eq. 19-27) or the baseline PID.

Gains the paper states in degrees (``k1``, ``k2``, ``K``, ``boundary``, ``eps0_deg``) are
written in degrees; they are converted when the scenario is compiled.
"""

from __future__ import annotations

from typing import Annotated, Any, Callable, ClassVar, Literal, NamedTuple, Optional

from pydantic import BeforeValidator, Field, model_validator

from smcspo.config.fields import (
    Joint3, NonNegJoint3, Num, PosJoint3, Section, broadcast_per_joint,
)
from smcspo.errors import ScenarioError
from smcspo.paper import JOINTS

ObserverMode = Literal["lambda_d", "tau_hw", "explicit"]

#: Design keys of each observer form (eq. 31-33); ``eps0_deg`` belongs to all.
OBSERVER_FORMS: dict[str, tuple[str, ...]] = {
    "lambda_d": ("lambda_d",),
    "tau_hw": ("tau_hw_s",),
    "explicit": ("k1", "k2", "alpha3"),
}
OBSERVER_DESIGN_KEYS: tuple[str, ...] = tuple(k for ks in OBSERVER_FORMS.values() for k in ks)


#: Bilateral architectures (:func:`smcspo.control.impedance.reflected_torque`): what the
#: master's impedance reflects.
Architecture = Literal["position-force", "position-position", "4-channel"]

#: The ranges of the 4-channel's unit-free gains (:class:`FourChannelConfig`).
FOUR_CHANNEL_RANGES = {"c2": (0.0, 10.0), "c3": (0.0, 10.0), "c4": (0.0, 1.0),
                       "c5": (-1.0, 0.0), "c6": (-0.9, 10.0)}


def _gain3(lo: float, hi: float):
    return Annotated[tuple[Annotated[Num, Field(ge=lo, le=hi)],
                           Annotated[Num, Field(ge=lo, le=hi)],
                           Annotated[Num, Field(ge=lo, le=hi)]],
                     BeforeValidator(broadcast_per_joint)]


class FourChannelConfig(Section):
    """Lawrence's 4-channel gains (``[impedance.four_channel]``; Lawrence 1993,
    Hashtrudi-Zaad and Salcudean 2001/2002; :mod:`smcspo.control.impedance` for the law),
    unit-free weights per joint. ``C1 = Z_s + C_s`` is the slave's SMCSPO itself and
    has no key.

    Default rule, matched to the existing controllers: ``C1`` is the slave's SMCSPO;
    ``C4 = -C_c``, the master's local position controller, the coupling
    (``coupling_bandwidth``, by default the master SPO's matched bandwidth as for
    position-position), so ``c4 = 0``: the target impedance ``Z_d`` of eq. 40 stays on
    the master's absolute motion; ``C2 = k_f`` (``c2 = 1 + c6``) and ``C6 = 0`` (eq. 40's
    operator term as the paper has it); ``C5 = -1`` (SMCSPO cancels its whole reaction
    estimate, eq. 26: its own local force feedback, the transparency-optimal value with
    ``C3 = (1 + C5)/k_f = 0``). Lawrence's transparency-optimal ``C4 = -(Z_m + C_m)`` is
    ``c4 = 1``; it is not the default because it leaves the master no damping of its
    own motion, and the reaction estimate carries the slave's model error as negative
    damping (the paper scenarios' ``[impedance]`` comment): on the tests' link-2 contact
    (mismatched plant, ``k_f = 0.1``) ``c4 = 1`` and ``c4 = 0.9`` ran into the end stops
    while ``c4 <= 0.8`` held the contact. A key left out takes its rule's value from the
    keys given (``c2`` from ``c6``, ``c3`` from ``c5``)."""

    c2: Optional[_gain3(*FOUR_CHANNEL_RANGES["c2"])] = None
    """Weight on ``k_f tau_e_hat`` at the master, [0, 10] (default ``1 + c6``)."""
    c3: Optional[_gain3(*FOUR_CHANNEL_RANGES["c3"])] = None
    """Weight on ``tau_h_hat / k_f`` at the slave, [0, 10] (default ``1 + c5``)."""
    c4: _gain3(*FOUR_CHANNEL_RANGES["c4"]) = (0.0, 0.0, 0.0)
    """Share of the master's target impedance ``Z_d`` in ``C4``, [0, 1] (1: Lawrence's
    ``C4 = -(Z_m + C_m)``)."""
    c5: _gain3(*FOUR_CHANNEL_RANGES["c5"]) = (-1.0, -1.0, -1.0)
    """Slave's local force feedback, [-1, 0] (-1: SMCSPO's full cancellation)."""
    c6: _gain3(*FOUR_CHANNEL_RANGES["c6"]) = (0.0, 0.0, 0.0)
    """Master's local force feedback, [-0.9, 10]."""

    def gains(self) -> dict[str, tuple[float, float, float]]:
        """``c2`` ... ``c6`` per joint, the rule's values in place of the keys left out."""
        c2 = self.c2 if self.c2 is not None else tuple(1.0 + v for v in self.c6)
        c3 = self.c3 if self.c3 is not None else tuple(1.0 + v for v in self.c5)
        return {"c2": c2, "c3": c3, "c4": self.c4, "c5": self.c5, "c6": self.c6}


class ImpedanceConfig(Section):
    """Master target impedance (eq. 40-41): J_d th'' + B_d th' + K_d (th - ref) =
    tau_h_hat - tau_r, with ``tau_r = k_f tau_e_hat`` (``architecture =
    "position-force"``, the paper's) or the spring-damper ``K_c (xhat1_m - xhat1_s) +
    B_c (xhat2_m - xhat2_s)`` pulling the master toward the slave's returned position
    (``"position-position"``), placed by ``coupling_bandwidth`` ``l`` [1/s] on the target
    inertia: ``K_c = J_d l^2``, ``B_c = 2 J_d l`` (a double pole of ``J_d s^2 + B_c s +
    K_c`` at ``-l``)."""

    inertia: PosJoint3
    """J_d, kg m^2."""
    damping: NonNegJoint3
    """B_d, N m s/rad."""
    stiffness: NonNegJoint3
    """K_d, N m/rad."""
    force_scale: NonNegJoint3
    """k_f, reflected force scale (1 in the paper)."""
    reference_deg: Joint3 = (0.0, 0.0, 0.0)
    """The angle K_d pulls the master towards, deg."""
    architecture: Architecture = "position-force"
    """``"position-force"`` (the paper's, eq. 40-41), ``"position-position"`` or
    ``"4-channel"`` (Lawrence 1993)."""
    coupling_bandwidth: Optional[NonNegJoint3] = None
    """Position-position coupling's bandwidth, 1/s (``architecture = "position-position"``,
    > 0; for ``"4-channel"`` 0 is no coupling, and the default the master SPO's matched
    bandwidth, :func:`spo_matched_bandwidth`)."""
    four_channel: Optional[FourChannelConfig] = None
    """The 4-channel's gains (``architecture = "4-channel"``; default: the
    transparency-optimal ones, :class:`FourChannelConfig`)."""

    @model_validator(mode="after")
    def _coupling_for_position_position(self) -> "ImpedanceConfig":
        if self.architecture == "position-position" and self.coupling_bandwidth is None:
            raise ValueError('architecture = "position-position" needs coupling_bandwidth [1/s]')
        if (self.architecture == "position-position"
                and not all(v > 0 for v in self.coupling_bandwidth)):
            raise ValueError('architecture = "position-position" needs coupling_bandwidth > 0 '
                             f"[1/s], got {list(self.coupling_bandwidth)}")
        if self.architecture == "position-force" and self.coupling_bandwidth is not None:
            raise ValueError('coupling_bandwidth belongs to architecture = "position-position" '
                             'or "4-channel"')
        if self.four_channel is not None and self.architecture != "4-channel":
            raise ValueError('[impedance.four_channel] belongs to architecture = "4-channel" '
                             f"(architecture is {self.architecture!r})")
        if self.architecture == "4-channel" and self.four_channel is None:
            self.__dict__["four_channel"] = FourChannelConfig()
        return self


def spo_matched_bandwidth(gains: "ObserverGains") -> tuple[float, float, float]:
    """The pole location of an SPO per joint [1/s]: ``(alpha3^2 k2/eps0)^(1/3)``, the cube
    root of the constant term of its error polynomial inside the boundary layer
    (``lambda_d`` of eq. 31-32 for a designed SPO, the poles' geometric mean otherwise;
    ``k2/eps0`` is free of the degrees)."""
    return tuple(float((a3 ** 2 * k2 / e0) ** (1.0 / 3.0))
                 for a3, k2, e0 in zip(gains.alpha3, gains.k2, gains.eps0_deg))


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


class ObserverConfig(Section):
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
    """1/s (square root of a bandwidth; eq. 8, 31)."""
    eps0_deg: PosJoint3
    """SPO boundary layer, deg (> 0)."""

    def gains(self) -> ObserverGains:
        """The gains in use, whatever form the file gave."""
        return ObserverGains(self.k1, self.k2, self.alpha3, self.eps0_deg)  # type: ignore[arg-type]


class ObserversConfig(Section):
    slave: ObserverConfig
    master: ObserverConfig


def resolve_observer(ob: ObserverConfig, key: str, fail: Callable[[str, str], Any]) -> None:
    """Check that the observer section ``ob`` (at dotted ``key``) gives exactly one form, and
    fill its gains in use (eq. 32-33); ``fail(key, message)`` raises the refusal.

    The section is frozen, so the derived fields are written once, here, during the
    validation of the scenario that holds it. A section that already has a ``mode`` was
    resolved before (a copy of a validated scenario) and is left as it is.
    """
    if ob.mode is not None:
        return
    given = [k for k in OBSERVER_DESIGN_KEYS if getattr(ob, k) is not None]
    forms = [m for m, ks in OBSERVER_FORMS.items() if any(k in given for k in ks)]
    allowed = ("give exactly one of: lambda_d (with eps0_deg); tau_hw_s (with eps0_deg); "
               "k1, k2 and alpha3 (with eps0_deg)")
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
            from smcspo.gains import lambda_from_tau_hw  # eq. 33, defined once
            lam = tuple(lambda_from_tau_hw(tau) for tau in ob.tau_hw_s)
        else:
            lam = ob.lambda_d
        designed = []
        for j, (l, e) in enumerate(zip(lam, ob.eps0_deg)):
            try:
                designed.append(design_observer_gains(l, e))
            except ScenarioError as exc:  # the design's range (smcspo.gains.VALUE_RANGE)
                given = "tau_hw_s" if mode == "tau_hw" else "lambda_d"
                fail(f"{key}.{given}", f"joint {JOINTS[j]}: {exc.key} {exc.message}")
        ob.__dict__["k1"] = tuple(g[0] for g in designed)
        ob.__dict__["k2"] = tuple(g[1] for g in designed)
        ob.__dict__["alpha3"] = tuple(g[2] for g in designed)
    ob.__dict__["lambda_d"] = lam
    ob.__dict__["mode"] = mode


class PidConfig(Section):
    """Baseline PID slave controller (the paper's Fig. 10 comparison).

    Either ``bandwidth`` ``l`` [1/s] or explicit ``kp`` [N m/rad], ``ki`` [N m/(rad s)],
    ``kd`` [N m s/rad]. ``bandwidth`` places the dominant closed-loop poles of the model
    plant ``J s^2 + B s`` (the ``[slave]`` inertia and damping) at ``-l`` with ``kd >= 0``
    (:func:`smcspo.control.pid.pid_gains_from_bandwidth`): where ``3 l J >= B`` a
    triple pole at ``-l`` (and the derivative filter's pole), else ``kd = 0``, a double
    pole at ``-l`` and the third at ``-(B/J - 2 l)``, where the plant's own damping puts
    it. With Table 2 and ``l = 13``: base ``-13`` (triple) and ``-167``; 2nd link ``-13``
    (double) and ``-62.1``; end effector ``-13`` (double) and ``-31.2``. The derivative
    acts on the filtered error (first order, ``derivative_filter_s``, part of the
    placement); the integral term is clamped to ``integral_limit_Nm`` and frozen while
    the actuator saturates (anti-windup).
    """

    bandwidth: Optional[PosJoint3] = None
    """Dominant closed-loop pole ``l``, 1/s (or give kp, ki, kd)."""
    kp: Optional[NonNegJoint3] = None
    """Proportional gain, N m/rad."""
    ki: Optional[NonNegJoint3] = None
    """Integral gain, N m/(rad s)."""
    kd: Optional[NonNegJoint3] = None
    """Derivative gain, N m s/rad."""
    derivative_filter_s: PosJoint3 = (0.005, 0.005, 0.005)
    """Time constant of the derivative's first-order filter, s."""
    integral_limit_Nm: PosJoint3 = (2.0e4, 2.0e4, 2.0e4)
    """Clamp of the integral term, N m."""

    @model_validator(mode="after")
    def _one_form(self) -> "PidConfig":
        explicit = [k for k in ("kp", "ki", "kd") if getattr(self, k) is not None]
        if self.bandwidth is not None and explicit:
            raise ValueError("give either bandwidth or explicit kp, ki, kd, not both")
        if self.bandwidth is None and len(explicit) != 3:
            raise ValueError("give bandwidth, or all of kp, ki, kd")
        return self


#: The slave's desired trajectory built from the master SPO (eq. 42-46,
#: :mod:`smcspo.control.reference`): ``"filtered"``, a state following ``xhat1_m`` at
#: the bandwidth ``c`` (it lags it by ``k1 sat(x1tilde_m)/c``), or ``"direct"``,
#: ``xhat1_m`` itself with its exact rate and ``xhat2_m'`` as acceleration.
Reference = Literal["filtered", "direct"]


class ControllerConfig(Section):
    """Slave controller: sliding mode with SPO (eq. 19-27; ``kind = "smcspo"``, the
    default) or the baseline PID (``kind = "pid"`` with a ``[controller.pid]`` section),
    on the desired trajectory ``reference`` (both kinds follow it)."""

    kind: Literal["smcspo", "pid"] = "smcspo"
    """``"smcspo"`` (eq. 26, 47) or ``"pid"`` (with ``[controller.pid]``)."""
    pid: Optional[PidConfig] = None
    reference: Reference = "direct"
    """The desired trajectory (:data:`Reference`). ``"direct"`` by default: on Table 4
    over mismatch draws of both signs (``smcspo reproduce``) its median and worst error
    are below the filtered one's on every joint; the paper scenarios set ``"filtered"``."""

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


class EstimatorConfig(Section):
    """The torque estimate one station reports: the operator's torque on the master
    (felt through the impedance, eq. 40) or the environment's reaction on the slave (sent
    to the master, eq. 36-37).

    ``kind = "spo"`` (the default, the paper's): ``J psihat`` of the station's SPO.
    ``kind = "dob"``: a disturbance observer (:mod:`smcspo.control.dob`), the first-order
    low pass ``bandwidth`` [1/s] of the torque the station's model leaves unexplained,
    on the SPO's rate estimate. ``kind = "eso"``: a linear extended state observer
    (:mod:`smcspo.control.eso`) on the measured angle, Gao's gains at the observer
    bandwidth ``bandwidth`` ``w_o`` [1/s]. ``kind = "sensor"``: the device's joint torque
    sensor (noise: ``[sensors] torque_noise_std_Nm``) through a first-order low pass at
    ``bandwidth`` [1/s] (:mod:`smcspo.control.torque_sensor`). ``kind = "pressure"``
    (the slave only, hydraulic with ``[hydraulic.transducers]``): the cylinder joints'
    pressure-derived reaction torque, the base's SPO estimate; its low pass is
    ``[hydraulic.transducers] estimate_bandwidth_rad_s`` (**uses pressure transducers:
    not sensorless**).
    """

    kind: Literal["spo", "dob", "eso", "sensor", "pressure"] = "spo"
    """``"spo"`` (``J psihat``, eq. 34-37), ``"dob"`` (a disturbance observer), ``"eso"``
    (a linear extended state observer), ``"sensor"`` (a joint torque sensor) or
    ``"pressure"`` (the slave's pressure transducers: not sensorless)."""
    bandwidth: Optional[PosJoint3] = None
    """The estimator's bandwidth [1/s] (``kind = "dob"``, ``"eso"``, ``"sensor"``)."""

    @model_validator(mode="after")
    def _bandwidth_for_dob(self) -> "EstimatorConfig":
        if self.kind not in ("spo", "pressure") and self.bandwidth is None:
            raise ValueError(f'kind = "{self.kind}" needs a bandwidth [1/s]')
        if self.kind == "pressure" and self.bandwidth is not None:
            raise ValueError('kind = "pressure" takes its low pass from [hydraulic.'
                             "transducers] estimate_bandwidth_rad_s; remove bandwidth")
        if self.kind == "spo" and self.bandwidth is not None:
            raise ValueError('bandwidth belongs to kind = "dob", "eso" or "sensor"; the '
                             "SPO's bandwidth is set in [observer.*]")
        return self


class EstimatorsConfig(Section):
    """The torque estimate of each station (``[estimator.master]``, ``[estimator.slave]``)."""

    master: EstimatorConfig = EstimatorConfig()
    slave: EstimatorConfig = EstimatorConfig()
