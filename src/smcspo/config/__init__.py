"""Scenario configuration: typed schema, presets, loading and validation.

A scenario file (TOML) names a preset, overrides its sections key by key, and
is validated once into a frozen :class:`Scenario`; every refusal raises
:class:`smcspo.errors.ScenarioError` naming the file, the dotted key and what
is allowed.
"""

from smcspo.config.loader import (
    apply_overrides,
    list_builtin,
    load_scenario,
    loads_scenario,
    merge_preset,
    resolve,
    validate_raw,
)
from smcspo.config.presets import PRESETS
from smcspo.config.schema import (
    JOINTS,
    ControllerConfig,
    Disturbance,
    EnvironmentConfig,
    ImpedanceConfig,
    MasterConfig,
    MismatchConfig,
    Move,
    ObserverConfig,
    ObserverGains,
    ObserversConfig,
    Obstacle,
    OperatorConfig,
    Replay,
    Scenario,
    SensorsConfig,
    SlaveConfig,
    design_observer_gains,
)

__all__ = [
    "JOINTS",
    "PRESETS",
    "ControllerConfig",
    "Disturbance",
    "EnvironmentConfig",
    "ImpedanceConfig",
    "MasterConfig",
    "MismatchConfig",
    "Move",
    "ObserverConfig",
    "ObserverGains",
    "ObserversConfig",
    "Obstacle",
    "OperatorConfig",
    "Replay",
    "Scenario",
    "SensorsConfig",
    "SlaveConfig",
    "apply_overrides",
    "design_observer_gains",
    "list_builtin",
    "load_scenario",
    "loads_scenario",
    "merge_preset",
    "resolve",
    "validate_raw",
]
