"""What the stations' Python objects share: a scenario compiled once, the station's
buffers bound once to its compiled kernel, and the checks of what a step is given."""

from __future__ import annotations

from typing import Any

import numpy as np

from smcspo._kernel_cache import entry_point
from smcspo.paper import N_JOINTS


class Station:
    """A station's kernel behind a Python object, one control period per step.

    Subclasses name their kernel (``_period``, taking ``(params, state, y, d, message_in,
    t, dt, output, message_out, telemetry)`` on one-element record arrays, ``d`` the
    torque sensors' readings, then the buffers of ``_extra``: the slave's pressure
    readings when it has transducers), how they
    compile and reset (``_compile``, :meth:`reset`), and the dtypes of their buffers.
    Every buffer is the station's own and is rewritten by the next step; the compiled
    kernel is called directly (:func:`smcspo._kernel_cache.entry_point`), since the
    arguments' types never change.
    """

    _period: Any = None
    #: (name of the measurement, dtype of the message it takes, its name, who sends it)
    _inputs: tuple[str, np.dtype, str, str] = ("y", np.dtype("f8"), "", "")
    #: further measurement buffers the kernel takes last (set by ``_compile``)
    _extra: tuple = ()

    def __init__(self, scenario: Any, *, overrides=None):
        from smcspo.control.compile import as_scenario, start_angles

        self.scenario = as_scenario(scenario, overrides)
        self.dt = self.scenario.dt_s
        self._y = np.zeros(N_JOINTS)
        self._d = np.zeros(N_JOINTS)
        self._compile(self.scenario)
        self._kernel = entry_point(self._period, (
            self.params, self.state, self._y, self._d, np.zeros(1, self._inputs[1]), 0.0,
            self.dt,
            self._output, self.message, self.telemetry, *self._extra))
        self.reset(start_angles(self.scenario))

    def _compile(self, sc) -> None:
        raise NotImplementedError

    def reset(self, angles) -> None:
        raise NotImplementedError

    def _step(self, y, message: np.ndarray, t: float, torques=None):
        name, dtype, msg_name, sender = self._inputs
        y = np.asarray(y, dtype=np.float64)
        if y.shape != (N_JOINTS,):
            raise ValueError(f"{name}: expected {N_JOINTS} angles [rad], got shape {y.shape}")
        if not (isinstance(message, np.ndarray) and message.dtype == dtype
                and message.shape == (1,)):
            raise TypeError(f"{msg_name}: expected a {sender} record array of shape (1,), "
                            f"as the other station's step returns it")
        self._y[:] = y
        if torques is not None:
            d = np.asarray(torques, dtype=np.float64)
            if d.shape != (N_JOINTS,):
                raise ValueError(f"torques: expected {N_JOINTS} torques [N m], got shape "
                                 f"{d.shape}")
            self._d[:] = d
        self._kernel(self.params, self.state, self._y, self._d, message, float(t), self.dt,
                     self._output, self.message, self.telemetry, *self._extra)
        return self._output, self.message
