"""The internal unit system: SI with angles in radians. Degrees exist only at the edges
(scenario files, logs, figures, reports); convert with :data:`DEG`."""

import math

#: One degree in radians: ``angle_rad = angle_deg * DEG``.
DEG = math.pi / 180.0
