"""The records the runtime's processes exchange besides the stations' messages.

The stations' own messages are :data:`smcspo.control.params.MASTER_MESSAGE` and
``SLAVE_MESSAGE``; a device and its station exchange a reading and a command, and the
console (``smcspo teleop``) sends requests to the stations' safety layers. Internal
units (rad, s, N m, V); every field is 8 bytes, so a record's bytes are also a
``float64``/``int64`` array (:mod:`smcspo.runtime.wire` checks the floats are finite).
"""

from __future__ import annotations

import numpy as np

from smcspo.paper import N_JOINTS

#: Device -> station, once a period: the device's timestamp ``t`` [s] of the sample (its
#: own clock), a count of its samples, a status word (``DEV_*`` bits) and the measured
#: angles [rad].
DEVICE_READING = np.dtype([
    ("t", "f8"), ("seq", "i8"), ("status", "i8"), ("angles", "f8", (N_JOINTS,)),
])

#: Station -> device, once a period: when it was sent [s], a count, whether the device
#: is to be enabled and its brake released (``enable`` 1), the brake applied (``brake``
#: 1), and the commands (master: motor torques [N m]; slave: the actuator commands of
#: :data:`smcspo.control.params.SLAVE_COMMANDS`, base motor torque [N m] and valve
#: volts [V] on the hydraulic slave).
DEVICE_COMMAND = np.dtype([
    ("t_sent", "f8"), ("seq", "i8"), ("enable", "i8"), ("brake", "i8"),
    ("u", "f8", (N_JOINTS,)),
])

#: Device status bits.
DEV_OK = 0
DEV_DISABLED = 1
DEV_STALE = 2  # the sample is not newer than the last one read
DEV_FAULT = 4  # the device's own watchdog has put it in its safe state

#: Console -> station: a request to the safety layer (``REQ_*``).
CONTROL_REQUEST = np.dtype([("t_sent", "f8"), ("seq", "i8"), ("request", "i8")])

REQ_NONE = 0
REQ_ALIGN = 1
REQ_ENGAGE = 2
REQ_STOP = 3
REQ_RESET = 4
REQ_SHUTDOWN = 5
REQUESTS = {"align": REQ_ALIGN, "engage": REQ_ENGAGE, "stop": REQ_STOP,
            "reset": REQ_RESET, "shutdown": REQ_SHUTDOWN}
