"""The ``[channel]`` section: the network between the master and the slave station.

Each direction (``to_slave``: the master's state; ``to_master``: the slave's
``tau_e_hat``) has its own delay, jitter and loss. The keys written directly in
``[channel]`` apply to both directions; a key written in ``[channel.to_slave]`` or
``[channel.to_master]`` overrides it for that direction only::

    [channel]
    delay_s = 0.15          # both directions
    loss = 0.1
    passivity = "tdpa"

    [channel.to_master]
    delay_s = 0.05          # the slave -> master direction only

- ``delay_s``: constant one-way delay [s], a whole number of control periods (a
  message sent in period ``k`` arrives in period ``k + d``; other values are refused,
  naming the nearest multiples).
- ``jitter_s``: each message's extra delay, independent per message and uniform on
  ``[0, jitter_s]``, rounded to the nearest whole period. Messages may then arrive out
  of order; the receiver discards any older (by sequence number) than the one it holds.
- ``loss``: the share of messages lost [0, 1). With ``loss_burst_s = 0`` each message
  is lost independently (Bernoulli); with ``loss_burst_s > 0`` losses come in bursts,
  by a Gilbert-Elliott chain with a good state (nothing lost) and a bad state
  (everything lost) whose mean stay is ``loss_burst_s`` and whose stationary share is
  ``loss``.
- The receiver holds the last good message (the newest received).

The draws come from the scenario's ``seed`` (their own stream: adding a channel leaves
the sensors' noise as it was). ``passivity`` (``"none"``, ``"tdpa"``, ``"wave"``) and
``wave_impedance`` are the two-port's passivity scheme (:mod:`smcspo.sim.channel`).
Without a ``[channel]`` section the channel is ideal: no delay, nothing lost, the logs
of the scenarios as they were before the section existed.
"""

from __future__ import annotations

from typing import Annotated, Literal, NamedTuple, Optional

from pydantic import Field

from smcspo.config.fields import NonNeg, Num, PosJoint3, Section

#: The largest delay and jitter a file may ask for [s] (the channel holds every message
#: in flight, one slot per period of the longest delay).
MAX_DELAY_S = 10.0

Delay = Annotated[NonNeg, Field(le=MAX_DELAY_S)]
Loss = Annotated[Num, Field(ge=0, lt=1)]

#: The directions, as the file names them.
DIRECTIONS = ("to_slave", "to_master")


class Link(NamedTuple):
    """One direction of the channel, resolved (:meth:`ChannelConfig.link`)."""

    delay_s: float
    jitter_s: float
    loss: float
    loss_burst_s: float


class LinkConfig(Section):
    """One direction's overrides of the symmetric keys of ``[channel]`` (unset: the
    symmetric key's value)."""

    delay_s: Optional[Delay] = None
    """Constant one-way delay, s (a whole number of control periods)."""
    jitter_s: Optional[Delay] = None
    """Extra delay per message, uniform on [0, jitter_s], s."""
    loss: Optional[Loss] = None
    """Share of the messages lost, [0, 1)."""
    loss_burst_s: Optional[NonNeg] = None
    """Mean length of a loss burst, s (0: independent losses)."""


class ChannelConfig(Section):
    """The network between the stations (module docstring)."""

    delay_s: Delay = 0.0
    """Constant one-way delay of both directions, s (a whole number of control periods)."""
    jitter_s: Delay = 0.0
    """Extra delay per message, uniform on [0, jitter_s] and rounded to whole periods, s."""
    loss: Loss = 0.0
    """Share of the messages lost, [0, 1)."""
    loss_burst_s: NonNeg = 0.0
    """Mean length of a loss burst (Gilbert-Elliott), s; 0: independent (Bernoulli) losses."""
    to_slave: LinkConfig = LinkConfig()
    """Master -> slave overrides."""
    to_master: LinkConfig = LinkConfig()
    """Slave -> master overrides."""
    passivity: Literal["none", "tdpa", "wave"] = "none"
    """``none``; ``tdpa``: time-domain passivity observer and controller on each port
    (Ryu and Hannaford 2002; Artigas et al. 2010); ``wave``: wave variables (Niemeyer and
    Slotine 1991)."""
    tdpa_reserve_J: NonNeg = 0.0
    """TDPA's energy reserve, J: below it a port's passivity controller scales its
    output by the observed energy over the reserve (0: the plain controller, which
    cuts the output to what the observed energy allows)."""
    tdpa_drift_rate_per_s: NonNeg = 0.0
    """TDPA's position-drift compensation, 1/s: the slave port adds ``-rate * drift`` to
    the rate it gives the slave, within what the observed energy allows (Artigas et al.
    2010), so that the drift of the slave's reference decays where the energy permits
    (free motion costs none); 0: no compensation."""
    wave_impedance: Optional[PosJoint3] = None
    """The wave impedance b of ``passivity = "wave"``, N m s/rad (default: the master's
    target damping, ``impedance.damping``)."""

    def link(self, direction: str) -> Link:
        """The resolved keys of ``direction`` (``"to_slave"`` or ``"to_master"``)."""
        over = getattr(self, direction)
        return Link(*(getattr(self, k) if getattr(over, k) is None else getattr(over, k)
                      for k in Link._fields))
