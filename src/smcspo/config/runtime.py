"""The ``[runtime]`` section: where the real-time runtime's parts run and how they talk.

``smcspo master``, ``smcspo slave`` and ``smcspo device {master|slave}`` each run one
part of the system (:mod:`smcspo.runtime.processes`), possibly on separate machines;
``smcspo teleop`` runs all four on this machine. They read the scenario, and this
section for what the scenario's physics does not say::

    [runtime]
    watchdog_s = 0.02
    clock = "monotonic"          # "realtime" (PTP-synchronised) between machines
    key_file = "/etc/smcspo/key" # mode 0600; needed when a part listens beyond loopback

    [runtime.hosts]              # where each part runs (its packets are sent there)
    slave = "10.0.0.2"
    device_slave = "10.0.0.2"

    [runtime.ports]              # the UDP port each part listens on
    master = 47110

- Every part binds the loopback address unless its command line gives ``--bind ADDR``
  (an explicit option, never the file alone); a part that listens beyond loopback, or
  talks to a host that is not loopback, needs ``key_file`` (a regular file of mode
  0600 or 0400, :func:`smcspo.runtime.wire.load_key`). On loopback without a key file
  the parts share a new key written (mode 0600) in their output folder.
- The rate is the scenario's ``control_rate_hz`` (the station kernels are compiled for
  it); the devices are read and written once per control period.
- ``clock``: the clock the parts' start time and the packets' send times are read
  on. On one machine ``monotonic`` (CLOCK_MONOTONIC, shared by the processes); between
  machines ``realtime`` (CLOCK_REALTIME), which must be synchronised (PTP) to well
  within ``watchdog_s`` or every packet is refused as stale.
"""

from __future__ import annotations

from typing import Annotated, Literal, Optional

from pydantic import Field

from smcspo.config.fields import Bool, Int, Num, Section, Str

#: The parts, as ``[runtime.hosts]`` and ``[runtime.ports]`` name them (the runtime's
#: roles with ``_`` for ``-``), and the console that starts and stops a run.
PARTS = ("master", "slave", "device_master", "device_slave", "console")
LOOPBACK = "127.0.0.1"
#: Loopback names and addresses a part may bind without a key file.
LOOPBACK_NAMES = frozenset({"127.0.0.1", "localhost", "::1"})

Port = Annotated[Int, Field(ge=1024, le=65535)]
Host = Annotated[Str, Field(min_length=1, max_length=253)]


class HostsConfig(Section):
    """Each part's address (a name or an IP address), where its packets are sent."""

    master: Host = LOOPBACK
    """The master station's host."""
    slave: Host = LOOPBACK
    """The slave station's host."""
    device_master: Host = LOOPBACK
    """The master device's host (the master station's machine, as a rule)."""
    device_slave: Host = LOOPBACK
    """The slave device's host (the slave station's machine, as a rule)."""
    console: Host = LOOPBACK
    """The console's host (what sends align, engage and shutdown: the master part
    when it runs alone)."""


class PortsConfig(Section):
    """The UDP port each part listens on (all different on one host)."""

    master: Port = 47110
    """The master station's port."""
    slave: Port = 47111
    """The slave station's port."""
    device_master: Port = 47112
    """The master device's port."""
    device_slave: Port = 47113
    """The slave device's port."""
    console: Port = 47114
    """The console's port (the one its requests come from)."""


class RuntimeConfig(Section):
    """The runtime's parts: addresses, ports, clock, watchdogs, key (module docstring)."""

    watchdog_s: Annotated[Num, Field(gt=0, le=10.0)] = 0.02
    """Time without a valid message after which a station stops (protective stop) and a
    device applies its safe state, s; also the oldest a packet may be."""
    clock: Literal["monotonic", "realtime"] = "monotonic"
    """The clock of start times and packet send times: ``monotonic`` on one machine,
    ``realtime`` (PTP-synchronised) between machines."""
    key_file: Optional[Str] = None
    """The pre-shared HMAC-SHA256 key, a file of mode 0600; required when a part
    listens beyond loopback or talks to a host that is not loopback (none: a new key
    in the output folder, loopback only)."""
    startup_s: Annotated[Num, Field(gt=0, le=3600.0)] = 0.3
    """When the master part, running alone, first asks the stations to align, s after
    the start (asked again 0.1 and 0.2 s later; engage 0.3 s after the first)."""
    end_wait_s: Annotated[Num, Field(ge=0, le=600.0)] = 5.0
    """How long a part runs on past the scenario's duration when nobody tells it to
    shut down, s; and how long the master part waits for the others' files before it
    merges the run."""
    realtime: Bool = False
    """Ask the OS for SCHED_FIFO (each part reports what it got)."""
    hosts: HostsConfig = HostsConfig()
    """Where each part runs."""
    ports: PortsConfig = PortsConfig()
    """The port each part listens on."""

    def host(self, part: str) -> str:
        """The address of ``part`` (a runtime role such as ``device-slave``)."""
        return getattr(self.hosts, part.replace("-", "_"))

    def port(self, part: str) -> int:
        """The port of ``part`` (a runtime role such as ``device-slave``)."""
        return getattr(self.ports, part.replace("-", "_"))

    def remote_hosts(self) -> list[str]:
        """The ``runtime.hosts.*`` keys whose address is not loopback."""
        return [f"runtime.hosts.{p}" for p in PARTS
                if getattr(self.hosts, p) not in LOOPBACK_NAMES]
