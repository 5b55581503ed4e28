"""Sections of the simulated world: the two devices (eq. 38-39, 48, Table 2), how far the
true plants differ from the controllers' model, the joint sensors, the operator's hand,
the obstacles and the injected disturbances.

The hydraulic slave's own sections are in :mod:`smcspo.config.hydraulic`.
"""

from __future__ import annotations

from typing import ClassVar, Literal, Optional

from smcspo.config.fields import (
    JointName,
    Joint3,
    NonNeg,
    NonNegJoint3,
    Num,
    NumList,
    Pos,
    PosJoint3,
    Section,
    Str,
)

SlaveModelName = Literal["identified", "hydraulic"]
"""Slave plant models a scenario may ask for: ``"identified"`` (eq. 48, the default, fast)
or ``"hydraulic"`` (eq. 2-4 and Appendix A, with the ``[hydraulic.*]`` sections)."""


class MasterConfig(Section):
    """Master device, identified model (eq. 38, Table 2)."""

    inertia: PosJoint3
    """J_m, kg m^2."""
    damping: NonNegJoint3
    """B_m, N m s/rad."""
    torque_limit_Nm: PosJoint3
    """Saturation of the master motor torque u_m, N m."""
    min_deg: Optional[Joint3] = None
    """The master's joint range, deg: its end stops (default: the slave's range)."""
    max_deg: Optional[Joint3] = None
    """Upper end of the master's range, deg (with ``min_deg``, or neither)."""
    end_stop_margin_deg: NonNeg = 1.0
    """The end stops lie this far beyond the range, deg (the range stays usable)."""
    end_stop_stiffness: PosJoint3
    """Stiffness of the master's end stops, N m/rad (one-sided spring-damper)."""
    end_stop_damping: NonNegJoint3
    """N m s/rad."""


class SlaveConfig(Section):
    """Slave device (eq. 39, 48, Table 2) and its joint range."""

    model: SlaveModelName = "identified"
    """``"identified"`` (eq. 48, fast) or ``"hydraulic"`` (eq. 2-4, Appendix A: valves,
    cylinders, supply, linkages, gravity, AC servo base; the ``[hydraulic.*]``
    sections)."""
    inertia: PosJoint3
    """J_s, kg m^2 (model value used by the controller and observer)."""
    damping: NonNegJoint3
    """B_s, N m s/rad."""
    torque_limit_Nm: PosJoint3
    """Saturation of the slave input u_s, N m."""
    min_deg: Joint3
    """The slave's joint range, deg; its end stops (one-sided spring-dampers) lie
    ``end_stop_margin_deg`` beyond it, none on a joint whose range is a full turn."""
    max_deg: Joint3
    """Upper end of the slave's joint range, deg."""
    end_stop_margin_deg: NonNeg = 1.0
    """deg."""
    end_stop_stiffness: PosJoint3
    """Stiffness of the slave's end stops, N m/rad."""
    end_stop_damping: NonNegJoint3
    """N m s/rad."""


class MismatchConfig(Section):
    """Ratios true/model of the plant parameters (1 = the model is exact)."""

    slave_inertia: PosJoint3 = (1.0, 1.0, 1.0)
    """True slave inertia over J_s (the controllers keep J_s)."""
    slave_damping: PosJoint3 = (1.0, 1.0, 1.0)
    """True slave damping over B_s."""
    master_inertia: PosJoint3 = (1.0, 1.0, 1.0)
    """True master inertia over J_m."""
    master_damping: PosJoint3 = (1.0, 1.0, 1.0)
    """True master damping over B_m."""


class SensorsConfig(Section):
    """Joint angle sensors of both devices, and their joint torque sensors (read only by
    ``[estimator.*] kind = "sensor"``)."""

    noise_std_deg: NonNegJoint3 = (0.0, 0.0, 0.0)
    """Standard deviation of the Gaussian angle noise, deg."""
    resolution_deg: NonNegJoint3 = (0.0, 0.0, 0.0)
    """Quantisation step; 0 means no quantisation."""
    torque_noise_std_Nm: NonNegJoint3 = (0.0, 0.0, 0.0)
    """Gaussian noise of the torque sensors' readings, N m (white, once a period)."""


class Move(Section):
    """Waypoints of the operator's hand on one joint (piecewise between them)."""

    joint: JointName
    """The joint the hand moves."""
    times_s: NumList
    """Waypoint times, s, strictly increasing; the hand holds the last angle after the
    last time."""
    angles_deg: NumList
    """The hand's intended angle at each time, deg, inside the slave's range; minimum-
    jerk segments join them. The first is the joint's initial angle (both devices start
    there, at rest)."""


class Replay(Section):
    """Recorded master trajectory the operator replays (from ``replay_csv``).

    ``theta_m_deg`` maps joint names to angle samples at the times ``t``.
    """

    file: str
    t: tuple[float, ...]
    theta_m_deg: dict[str, tuple[float, ...]]


class OperatorConfig(Section):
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


class Obstacle(Section):
    """A one-sided spring-damper wall on one slave joint."""

    joint: JointName
    """The slave joint the object stops."""
    position_deg: Num
    """Where contact begins, deg (inside the joint range)."""
    side: Literal["above", "below"]
    """``above``: contact when the slave angle exceeds position_deg; ``below``: under it."""
    stiffness: Pos
    """N m/rad."""
    damping: NonNeg = 0.0
    """N m s/rad."""


class EnvironmentConfig(Section):
    obstacles: tuple[Obstacle, ...] = ()


class Disturbance(Section):
    """External torque injected on a slave joint, between start_s and end_s."""

    joint: JointName
    """The slave joint the torque acts on."""
    kind: Literal["step", "sine"]
    """``"step"`` (constant ``amplitude_Nm`` from ``start_s``) or ``"sine"``
    (``amplitude_Nm sin(2 pi frequency_hz (t - start_s) + phase_deg)``)."""
    amplitude_Nm: Num
    """N m: the step's value, or the sine's peak (not peak-to-peak)."""
    frequency_hz: Optional[Pos] = None
    """Required for sine, refused for step."""
    start_s: NonNeg = 0.0
    """When the torque starts, s; a sine's phase is measured from here."""
    end_s: Optional[Num] = None
    """When it stops, s (> start_s; default: the end of the run)."""
    phase_deg: Num = 0.0
    """Sine only."""
