"""What runs on the real-time computers: the master station and the slave station.

Each station is a kernel of (parameters, state, inputs) -> outputs in SI units (rad,
rad/s, N m, V), made of the blocks of the paper's Fig. 5, one module each: the SPO
(:mod:`.spo`), impedance control (:mod:`.impedance`), the slave's reference
(:mod:`.reference`), SMCSPO (:mod:`.sliding_mode`), the PID baseline (:mod:`.pid`), the
torque estimates (:mod:`.estimate`) and the actuator interface (:mod:`.interface`). The
stations exchange fixed-layout messages (:mod:`.params`).

Nothing here imports the world or the simulator (``tests/test_architecture.py``): what
runs on hardware cannot see the plant.

Within a period, in this order::

    u_m, to_slave = master.step(y_m, to_master_last, t)   # the slave's last message
    commands, to_master = slave.step(y_s, to_slave, t)   # the master's message of t
    # apply u_m and commands; to_master is the master's input at t + dt
"""

from smcspo import _kernel_cache  # noqa: F401  (keys Numba's cache by source; first)
from smcspo.control.master import MasterStation
from smcspo.control.slave import SlaveStation

__all__ = ["MasterStation", "SlaveStation"]
