"""The typed, frozen schema of a scenario file, section by section.

Every section of a scenario TOML file is a pydantic model with ``extra="forbid"`` and
``frozen=True``. This module names them all; each lives in the module called after what
it holds:

- :mod:`smcspo.config.fields`: strict numbers, per-joint and per-cylinder values, the
  section base;
- :mod:`smcspo.config.world`: ``[master]``, ``[slave]``, ``[mismatch]``, ``[sensors]``,
  ``[operator]``, ``[environment]``, ``[[disturbances]]``;
- :mod:`smcspo.config.control`: ``[impedance]``, ``[observer.*]``, ``[estimator.*]``, ``[controller]``
  and ``[controller.pid]``;
- :mod:`smcspo.config.hydraulic`: the ``[hydraulic.*]`` sections of the physical slave;
- :mod:`smcspo.config.channel`: ``[channel]`` and its ``[channel.to_slave]``,
  ``[channel.to_master]``, the network between the stations;
- :mod:`smcspo.config.runtime`: ``[runtime]``, ``[runtime.hosts]``, ``[runtime.ports]``,
  the real-time runtime's parts;
- :mod:`smcspo.config.scenario`: the :class:`Scenario` that holds them, with the checks
  that span sections.
"""

from smcspo.config.channel import ChannelConfig, LinkConfig
from smcspo.config.control import (
    OBSERVER_DESIGN_KEYS,
    OBSERVER_FORMS,
    ControllerConfig,
    EstimatorConfig,
    EstimatorsConfig,
    ImpedanceConfig,
    ObserverConfig,
    ObserverGains,
    ObserverMode,
    ObserversConfig,
    PidConfig,
    design_observer_gains,
)
from smcspo.config.fields import JointName
from smcspo.config.hydraulic import (
    BaseDriveConfig,
    CylinderConfig,
    HydraulicConfig,
    InterfaceConfig,
    InterfaceModelConfig,
    LinkageConfig,
    LinksConfig,
    SupplyConfig,
    ValveConfig,
)
from smcspo.config.keys import allowed_keys
from smcspo.config.runtime import HostsConfig, PortsConfig, RuntimeConfig
from smcspo.config.scenario import Scenario
from smcspo.config.world import (
    Disturbance,
    EnvironmentConfig,
    MasterConfig,
    MismatchConfig,
    Move,
    Obstacle,
    OperatorConfig,
    Replay,
    SensorsConfig,
    SlaveConfig,
    SlaveModelName,
)
from smcspo.paper import CYLINDER_JOINTS, JOINTS, N_JOINTS

__all__ = [
    "CYLINDER_JOINTS",
    "JOINTS",
    "N_JOINTS",
    "OBSERVER_DESIGN_KEYS",
    "OBSERVER_FORMS",
    "BaseDriveConfig",
    "ChannelConfig",
    "ControllerConfig",
    "EstimatorConfig",
    "EstimatorsConfig",
    "CylinderConfig",
    "Disturbance",
    "EnvironmentConfig",
    "HostsConfig",
    "HydraulicConfig",
    "ImpedanceConfig",
    "InterfaceConfig",
    "InterfaceModelConfig",
    "JointName",
    "LinkConfig",
    "LinkageConfig",
    "LinksConfig",
    "MasterConfig",
    "MismatchConfig",
    "Move",
    "ObserverConfig",
    "ObserverGains",
    "ObserverMode",
    "ObserversConfig",
    "Obstacle",
    "OperatorConfig",
    "PidConfig",
    "PortsConfig",
    "Replay",
    "RuntimeConfig",
    "Scenario",
    "SensorsConfig",
    "SlaveConfig",
    "SlaveModelName",
    "SupplyConfig",
    "ValveConfig",
    "allowed_keys",
    "design_observer_gains",
]
