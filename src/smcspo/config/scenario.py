"""The scenario: one simulation's configuration, and the checks that span its sections.

Checks that involve more than one field (joint ranges, observer forms, waypoints,
duplicates, the cylinders against the joint range) are made once, in :class:`Scenario`,
so that each refusal can name its full dotted key. They raise
:class:`smcspo.errors.ScenarioError` directly; the file name comes from the validation
context (``{"file": ...}``) given by the loader.

Units: angles in degrees where the key ends in ``_deg`` (and the observer and controller
gains ``k1``, ``k2``, ``K``, ``boundary``, ``eps0_deg``, which the paper states in
degrees); everything else SI, with radians inside stiffness and damping. Conversion to the
internal unit system happens when the scenario is compiled into numeric parameters, not
here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Optional

from pydantic import Field, ValidationInfo, model_validator

from smcspo.config.channel import DIRECTIONS, ChannelConfig
from smcspo.config.control import (
    ControllerConfig, EstimatorsConfig, ImpedanceConfig, ObserversConfig, resolve_observer,
    spo_matched_bandwidth,
)
from smcspo.config.fields import Int, Num, Section, Str
from smcspo.config.hydraulic import HydraulicConfig
from smcspo.config.runtime import PARTS, RuntimeConfig
from smcspo.config.world import (
    Disturbance,
    EnvironmentConfig,
    MasterConfig,
    MismatchConfig,
    OperatorConfig,
    SensorsConfig,
    SlaveConfig,
)
from smcspo.errors import ScenarioError
from smcspo.paper import CYLINDER_JOINTS, JOINTS


class Scenario(Section):
    """A validated scenario: one simulation's configuration, immutable.

    ``raw`` is the merged raw dict (preset + file + overrides) that was
    validated, ready to be written beside the results; ``source_file`` the file
    it came from.
    """

    internal_keys: ClassVar[frozenset[str]] = frozenset({"source_file", "raw"})
    #: The sections whose values :meth:`check_sections` derives from other sections
    #: (the 4-channel ``impedance.coupling_bandwidth`` from ``observer.master``):
    #: :func:`smcspo.config.loader.revalidate` validates them anew with those.
    derived_from: ClassVar[dict[str, frozenset[str]]] = {"impedance": frozenset({"observer"})}

    name: Annotated[Str, Field(min_length=1)]
    """The run's name: its output folder is ``runs/<name>`` unless ``--out`` gives
    one."""
    description: Str = ""
    """One line saying what the run shows (``smcspo scenarios`` lists it)."""
    preset: Str = "paper"
    """The preset the file starts from; ``"paper"`` (Tables 2 and 3) is the only one."""
    duration_s: Annotated[Num, Field(gt=0, le=1e5)]
    """Length of the run, s."""
    control_rate_hz: Annotated[Num, Field(gt=0, le=1e6)] = 1000.0
    """Control rate of both stations, Hz (1 kHz in the paper)."""
    plant_substeps: Annotated[Int, Field(ge=1, le=1000)] = 10
    """RK4 substeps per control period where the world takes them: the identified slave
    in contact, the hydraulic slave with ``plant_integrator = "rk4"``."""
    plant_integrator: Literal["adaptive", "rk4"] = "adaptive"
    """Hydraulic slave: ``adaptive`` (error-controlled Dormand-Prince 5(4) steps to
    ``plant_tolerance``) or ``rk4`` (``plant_substeps`` fixed steps, constant cost per
    period). The identified slave always steps exactly, by RK4 substeps in contact."""
    plant_tolerance: Annotated[Num, Field(ge=1e-12, le=1e-2)] = 1e-7
    """Local error per adaptive step, relative to each state's scale plus its size."""
    seed: Annotated[Int, Field(ge=0)] = 0
    """Seed of the sensor noise (``numpy.random.default_rng``); the same seed gives the
    same log."""

    master: MasterConfig
    slave: SlaveConfig
    mismatch: MismatchConfig = MismatchConfig()
    impedance: ImpedanceConfig
    observer: ObserversConfig
    controller: ControllerConfig
    estimator: EstimatorsConfig = EstimatorsConfig()
    sensors: SensorsConfig = SensorsConfig()
    operator: OperatorConfig
    environment: EnvironmentConfig = EnvironmentConfig()
    disturbances: tuple[Disturbance, ...] = ()
    hydraulic: Optional[HydraulicConfig] = None
    """Physical slave parameters; filled with defaults when ``slave.model = "hydraulic"``."""
    channel: Optional[ChannelConfig] = None
    """The network between the stations; none: an ideal channel (no delay, no loss)."""
    runtime: Optional[RuntimeConfig] = None
    """The real-time runtime's parts (``smcspo teleop``, ``master``, ``slave``,
    ``device``): addresses, ports, clock, watchdog, key; none: their defaults, on
    loopback. ``smcspo simulate`` ignores it."""

    source_file: str = "<unknown>"
    raw: dict[str, Any] = Field(default_factory=dict, repr=False)

    def to_dict(self, *, include_raw: bool = False) -> dict[str, Any]:
        """The validated scenario as plain JSON-able data (tuples become lists)."""
        exclude = set() if include_raw else {"raw"}
        if self.hydraulic is None:
            exclude.add("hydraulic")
        if self.channel is None:
            exclude.add("channel")
        if self.runtime is None:
            exclude.add("runtime")
        return self.model_dump(mode="json", exclude=exclude or None)

    def model_copy(self, *, update: Mapping[str, Any] | None = None,
                   deep: bool = False) -> "Scenario":
        """A copy; with ``update``, validated like the file with those top-level keys
        overridden (``sc.model_copy(update={"duration_s": 2})`` is
        ``load_scenario(file, overrides={"duration_s": 2})`` on this scenario's ``raw``),
        so that the copy's ``raw`` stays the dict it was validated from. Pydantic's own
        ``model_copy`` would skip validation; a refusal is a
        :class:`~smcspo.errors.ScenarioError` blamed on ``"<override>"``.

        Section values (``update={"mismatch": MismatchConfig(...)}``) are taken as the
        keys they were given with; ``raw`` and ``source_file`` cannot be updated."""
        if not update:
            return super().model_copy(deep=deep)
        if not isinstance(update, Mapping):
            raise TypeError(f"update: expected a mapping of field names to values, got "
                            f"{type(update).__name__}")
        from smcspo.config.loader import validate_raw
        from smcspo.config.messages import OVERRIDE_FILE

        overrides: dict[str, Any] = {}
        for key, value in update.items():
            if key in self.internal_keys:
                raise ScenarioError(OVERRIDE_FILE, str(key), "is set by the loader; give the "
                                    "scenario's fields instead")
            if isinstance(value, Section):
                value = value.model_dump(mode="json", exclude_unset=True)
            elif isinstance(value, tuple) and value and all(isinstance(v, Section) for v in value):
                value = [v.model_dump(mode="json", exclude_unset=True) for v in value]
            overrides[str(key)] = value
        source = self.source_file
        base_dir = Path(source).parent if Path(source).is_file() else None
        return validate_raw(self.raw, file=source, base_dir=base_dir, overrides=overrides)

    @property
    def dt_s(self) -> float:
        """Control period, s."""
        return 1.0 / self.control_rate_hz

    @model_validator(mode="after")
    def _check(self, info: ValidationInfo) -> "Scenario":
        self.check_sections((info.context or {}).get("file", self.source_file))
        return self

    def check_sections(self, file: str) -> None:
        """The checks that span sections, each refusal a
        :class:`~smcspo.errors.ScenarioError` blamed on ``file``: validation runs them
        last, and :func:`smcspo.config.loader.revalidate` runs them on a scenario whose
        overridden sections it validated alone."""

        def fail(key: str, message: str) -> None:
            raise ScenarioError(file, key, message)

        if round(self.duration_s * self.control_rate_hz) < 1:
            fail("duration_s", f"{self.duration_s:g} s is less than one control period "
                               f"({1.0 / self.control_rate_hz:g} s at control_rate_hz = "
                               f"{self.control_rate_hz:g})")
        lo, hi = self.slave.min_deg, self.slave.max_deg
        for j, name in enumerate(JOINTS):
            if not lo[j] < hi[j]:
                fail(f"slave.max_deg[{j}]",
                     f"joint {name}: max_deg ({hi[j]:g}) must be > min_deg ({lo[j]:g})")
        m = self.master
        if (m.min_deg is None) != (m.max_deg is None):
            fail("master.min_deg" if m.min_deg is None else "master.max_deg",
                 "give both master.min_deg and master.max_deg, or neither (the master's "
                 "range is then the slave's)")
        if m.min_deg is not None:
            for j, name in enumerate(JOINTS):
                if not m.min_deg[j] < m.max_deg[j]:
                    fail(f"master.max_deg[{j}]", f"joint {name}: max_deg ({m.max_deg[j]:g}) "
                                                 f"must be > min_deg ({m.min_deg[j]:g})")

        def in_range(key: str, j: int, angle: float) -> None:
            if not lo[j] <= angle <= hi[j]:
                fail(key, f"{angle:g} deg is outside the {JOINTS[j]} joint range "
                          f"[{lo[j]:g}, {hi[j]:g}] deg (slave.min_deg, slave.max_deg)")

        for side in ("slave", "master"):
            resolve_observer(getattr(self.observer, side), f"observer.{side}", fail)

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
        self._check_channel(fail)
        self._check_four_channel(fail)
        self._check_runtime(fail)

    def _check_runtime(self, fail: Any) -> None:
        """Two parts on one host cannot listen on one port."""
        rt = self.runtime
        if rt is None:
            return
        seen: dict[tuple[str, int], str] = {}
        for part in PARTS:
            where = (getattr(rt.hosts, part), getattr(rt.ports, part))
            if where in seen:
                fail(f"runtime.ports.{part}",
                     f"{where[1]} is already runtime.ports.{seen[where]} on host {where[0]}; "
                     "give each part on a host its own port")
            seen[where] = part

    def _check_channel(self, fail: Any) -> None:
        """Delays in whole control periods, loss bursts of at least a period that the
        Gilbert-Elliott chain can realise, the wave impedance with wave variables only."""
        ch = self.channel
        if ch is None:
            return
        dt = 1.0 / self.control_rate_hz
        for direction in DIRECTIONS:
            link = ch.link(direction)
            over = getattr(ch, direction)

            def key(name: str) -> str:
                return (f"channel.{direction}.{name}" if getattr(over, name) is not None
                        else f"channel.{name}")

            n = link.delay_s / dt
            if abs(n - round(n)) > 1e-6:
                lo, hi = math.floor(n) * dt, math.ceil(n) * dt
                fail(key("delay_s"), f"{link.delay_s:g} s is {n:.4g} control periods of "
                                     f"{dt:g} s; the delay is realised in whole periods: "
                                     f"give {lo:.6g} or {hi:.6g}")
            b = link.loss_burst_s
            if b > 0.0:
                if b < dt:
                    fail(key("loss_burst_s"), f"{b:g} s is shorter than one control period "
                                              f"({dt:g} s); give 0 for independent losses")
                if link.loss > 0.0 and link.loss / (1.0 - link.loss) * dt / b > 1.0:
                    fail(key("loss_burst_s"), f"{b:g} s is too short for loss = "
                                              f"{link.loss:g}: bursts that short cannot "
                                              f"make that share; give at least "
                                              f"{link.loss / (1.0 - link.loss) * dt:.3g} s")
        for k in ("tdpa_reserve_J", "tdpa_drift_rate_per_s"):
            if getattr(ch, k) > 0 and ch.passivity != "tdpa":
                fail(f"channel.{k}", 'only used with channel.passivity = "tdpa" '
                                     f"(passivity is {ch.passivity!r})")
        if ch.wave_impedance is not None and ch.passivity != "wave":
            fail("channel.wave_impedance", 'only used with channel.passivity = "wave" '
                                           f"(passivity is {ch.passivity!r})")

    def _check_four_channel(self, fail: Any) -> None:
        """Lawrence's 4-channel: on SMCSPO (its ``C5 = -1`` is SMCSPO's own cancellation
        of its reaction estimate), with ``k_f > 0`` where ``C3 = c3 / k_f`` is used, and
        not through wave variables (nor position-position)."""
        imp = self.impedance
        if (imp.architecture == "position-position" and self.channel is not None
                and self.channel.passivity == "wave"):
            fail("channel.passivity", 'wave variables pair one rate with one force per '
                                      'direction, and architecture = "position-position" '
                                      "returns the slave's motion, not a force; use "
                                      'passivity = "tdpa" or "none"')
        if imp.architecture != "4-channel":
            return
        if imp.coupling_bandwidth is None:  # the default rule: the master SPO's bandwidth
            imp.__dict__["coupling_bandwidth"] = spo_matched_bandwidth(
                self.observer.master.gains())
        if self.controller.kind != "smcspo":
            fail("impedance.architecture", '"4-channel" needs controller.kind = "smcspo" '
                                           "(its C1 = Z_s + C_s and C5 are SMCSPO's model "
                                           f"inversion and compensation); got {self.controller.kind!r}")
        c3 = imp.four_channel.gains()["c3"]
        for j, name in enumerate(JOINTS):
            if c3[j] != 0.0 and imp.force_scale[j] == 0.0:
                fail(f"impedance.four_channel.c3[{j}]",
                     f"joint {name}: c3 = {c3[j]:g} sends tau_h_hat / k_f to the slave, and "
                     "impedance.force_scale is 0 there; give c3 = 0 or k_f > 0")
        if self.channel is not None and self.channel.passivity == "wave":
            fail("channel.passivity", 'wave variables pair one rate with one force per '
                                      'direction, and architecture = "4-channel" sends both '
                                      'each way; use passivity = "tdpa" or "none"')

    def _check_hydraulic(self, fail: Any) -> None:
        """The ``[hydraulic]`` sections belong to ``slave.model = "hydraulic"``: default
        them there, refuse them elsewhere, and check the cylinders fit the joint range."""
        if self.estimator.master.kind == "pressure":
            fail("estimator.master.kind", '"pressure" is the hydraulic slave\'s (its '
                                          "cylinders' transducers); the master has none: "
                                          'allowed "spo", "dob", "eso", "sensor"')
        if self.slave.model != "hydraulic":
            if self.hydraulic is not None:
                fail("hydraulic", 'the [hydraulic] sections need slave.model = "hydraulic" '
                                  f"(slave.model is {self.slave.model!r})")
            if self.estimator.slave.kind == "pressure":
                fail("estimator.slave.kind", '"pressure" needs slave.model = "hydraulic" '
                                             "with [hydraulic.transducers] (slave.model is "
                                             f"{self.slave.model!r}: no cylinders, no "
                                             "pressures)")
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
        if h.transducers is None:
            if h.interface.command == "pressure":
                fail("hydraulic.interface.command",
                     '"pressure" closes a load-pressure loop on measured chamber pressures: '
                     "declare the transducers in [hydraulic.transducers] (Table 1's rig has "
                     'none), or use "bridge" or "linear"')
            if self.estimator.slave.kind == "pressure":
                fail("estimator.slave.kind",
                     '"pressure" estimates the reaction torque from measured chamber '
                     "pressures: declare the transducers in [hydraulic.transducers] "
                     "(Table 1's rig has none)")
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
