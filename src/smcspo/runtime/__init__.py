"""The real-time runtime: the stations as processes at 1 kHz against their devices,
linked by signed packets, under a latched safety layer.

- :mod:`.wire`: the packets' fixed binary layout, HMAC-SHA256, the replay window;
- :mod:`.safety`: the state machine ``idle -> aligning -> engaged -> protective_stop``,
  watchdogs and limits, events as JSON lines;
- :mod:`.loop`: pacing against absolute deadlines on an injected clock;
- :mod:`.devices`: the device interface, the simulated devices, the contract checker;
- :mod:`.system`: both stations, the link and the simulated devices in one process on
  a simulated clock, with fault injection (what the tests and docs/safety.md run);
- :mod:`.processes`: ``smcspo teleop`` and its parts, each in a process of its own,
  over UDP on loopback.

The stations are :class:`smcspo.MasterStation` and :class:`smcspo.SlaveStation`, the
kernels :func:`smcspo.simulate` runs.
"""
