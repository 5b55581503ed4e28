"""The result of a run: arrays in internal units, tables and figures in the paper's."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smcspo.paper import CYLINDER_JOINTS, JOINTS
from smcspo.sim.params import (
    CHANNEL_LOG_SIGNALS, HYDRAULIC_LOG_SIGNALS, LOG_SIGNALS, N_LOG, N_LOG_CHANNEL,
    N_LOG_HYDRAULIC, PRESSURE_LOG_SIGNALS, log_layout,
)
from smcspo.units import DEG


#: Log columns: (signal in LOG_SIGNALS or "error", column stem, scale from internal unit).
#: Units: angles deg; torques N m, ``u_m`` (the master's motor torque, eq. 41) and ``u_s``
#: (the slave controller's output in N m of eq. 48, eq. 47; on the hydraulic slave the
#: interface turns it into valve volts, ``valve_V``) included.
COLUMNS = (
    ("theta_m", "theta_m_deg", 1.0 / DEG),
    ("theta_s", "theta_s_deg", 1.0 / DEG),
    ("error", "error_deg", 1.0 / DEG),
    ("tau_h", "tau_h_Nm", 1.0),
    ("tau_h_hat", "tau_h_hat_Nm", 1.0),
    ("tau_e", "tau_e_Nm", 1.0),
    ("tau_e_hat", "tau_e_hat_Nm", 1.0),
    ("perturbation_m", "perturbation_m_Nm", 1.0),
    ("perturbation_s", "perturbation_s_Nm", 1.0),
    ("u_m", "u_m", 1.0),
    ("u_s", "u_s", 1.0),
    ("tau_contact", "tau_contact_Nm", 1.0),
    ("tau_dist", "tau_dist_Nm", 1.0),
)

#: Extra columns of a hydraulic run, for the two cylinder joints only: chamber
#: pressures [bar abs], normalised spool [-], valve command [V].
HYDRAULIC_COLUMNS = (
    ("p1", "p1_bar", 1.0e-5),
    ("p2", "p2_bar", 1.0e-5),
    ("spool", "spool", 1.0),
    ("valve_V", "valve_V", 1.0),
)

#: Extra column of a hydraulic run with pressure transducers (``[hydraulic.transducers]``),
#: for the two cylinder joints only: the pressure-derived reaction torque [N m], a
#: reference beside ``tau_e_hat_Nm`` (**uses pressure transducers: not sensorless**).
PRESSURE_COLUMNS = (
    ("tau_e_hat_pressure", "tau_e_hat_pressure_Nm", 1.0),
)

#: Extra columns of a run with a ``[channel]`` section, every joint: the energy in the
#: channel and the energy its passivity controllers dissipated [J], and TDPA's position
#: drift of the slave's reference [deg] (:mod:`smcspo.sim.channel`).
CHANNEL_COLUMNS = (
    ("energy", "energy_J", 1.0),
    ("dissipated", "dissipated_J", 1.0),
    ("drift", "tdpa_drift_deg", 1.0 / DEG),
)


#: A column stem's name in SI units (``Result.columns(units="si")``): radians, pascals.
_SI_STEM = {"_deg": "_rad", "_bar": "_Pa"}


def _si(stem: str) -> str:
    for unit, si in _SI_STEM.items():
        if stem.endswith(unit):
            return stem.removesuffix(unit) + si
    return stem


@dataclass
class Result:
    """A simulated run.

    Attributes
    ----------
    scenario : Scenario
        The validated scenario that was run.
    time : (n,) array
        Start of each control period [s].
    log : (n, N_LOG, 3) array, or (n, N_LOG_HYDRAULIC, 3) on the hydraulic slave
        Signals per period and joint in internal units (rad, N*m, Pa, J), in the order of
        :data:`smcspo.sim.params.LOG_SIGNALS` then ``HYDRAULIC_LOG_SIGNALS``; with a
        ``[channel]`` section ``N_LOG_CHANNEL`` rows more, ``CHANNEL_LOG_SIGNALS``, last.
    wall_time_s : float
        Wall time of the simulation kernel (the run alone, its compile apart).
    divergence : Divergence or None
        Set when the run stopped early.
    plant_steps : (accepted, rejected) or None
        The hydraulic slave's adaptive steps over the run (``plant_integrator =
        "adaptive"``); None for fixed steps.
    compile_time_s : float
        Time spent before the run compiling the kernel (a cold Numba cache) or loading it
        from the cache; 0 when the process had it in memory.
    compiled : bool
        Whether the kernel was compiled for this run (not found in memory or the cache).
    """

    scenario: Any
    time: np.ndarray
    log: np.ndarray
    wall_time_s: float
    divergence: Any = None
    plant_steps: tuple[int, int] | None = None
    compile_time_s: float = 0.0
    compiled: bool = False
    _summary: dict | None = field(default=None, repr=False)

    def signal(self, name: str, joint: str | int) -> np.ndarray:
        """One logged signal of one joint, internal units (``"error"``: slave minus master)."""
        j = joint if isinstance(joint, int) else JOINTS.index(joint)
        if name == "error":
            return self.log[:, LOG_SIGNALS.index("theta_s"), j] - self.log[:, LOG_SIGNALS.index("theta_m"), j]
        if name in HYDRAULIC_LOG_SIGNALS:
            if not self.hydraulic:
                raise KeyError(f"{name!r} is logged on the hydraulic slave only")
            return self.log[:, N_LOG + HYDRAULIC_LOG_SIGNALS.index(name), j]
        if name in PRESSURE_LOG_SIGNALS:
            if not self.pressure:
                raise KeyError(f"{name!r} is logged with [hydraulic.transducers] only")
            return self.log[:, N_LOG_HYDRAULIC + PRESSURE_LOG_SIGNALS.index(name), j]
        if name in CHANNEL_LOG_SIGNALS:
            if not self.channel:
                raise KeyError(f"{name!r} is logged with a [channel] section only")
            return self.log[:, self.log.shape[1] - N_LOG_CHANNEL + CHANNEL_LOG_SIGNALS.index(name), j]
        return self.log[:, LOG_SIGNALS.index(name), j]

    @property
    def hydraulic(self) -> bool:
        """Whether the run logged the hydraulic slave's signals."""
        return log_layout(self.log.shape[1])[0]

    @property
    def pressure(self) -> bool:
        """Whether the run logged the pressure-derived reaction torque (a hydraulic slave
        with ``[hydraulic.transducers]``)."""
        return log_layout(self.log.shape[1])[1]

    @property
    def channel(self) -> bool:
        """Whether the run logged a non-ideal channel's energies (``[channel]``)."""
        return log_layout(self.log.shape[1])[2]

    def columns(self, units: str = "deg") -> dict[str, np.ndarray]:
        """The log as named columns: ``t`` [s] and ``<stem>.<joint>``.

        ``units="deg"`` (the files' units, the paper's): angles in deg (``theta_m_deg``,
        ``theta_s_deg``, ``error_deg``), torques in N m (``tau_h_Nm``, ``tau_h_hat_Nm``,
        ``tau_e_Nm``, ``tau_e_hat_Nm``, ``perturbation_m_Nm``, ``perturbation_s_Nm``, and
        ``u_m``, ``u_s``: the master's motor torque and the slave controller's output,
        both N m); hydraulic runs add ``p1_bar``, ``p2_bar`` [bar abs], ``spool`` [-] and
        ``valve_V`` [V] for ``link2`` and ``end_effector`` (with
        ``[hydraulic.transducers]`` also ``tau_e_hat_pressure_Nm``, the pressure-derived
        reaction torque: not sensorless); runs with a ``[channel]`` add
        ``energy_J`` and ``dissipated_J`` [J] and ``tdpa_drift_deg`` for every joint. ``units="si"``: the same in
        radians and pascals, the stems named so (``theta_m_rad``, ``error_rad``,
        ``p1_Pa``).
        """
        if units not in ("deg", "si"):
            raise ValueError(f"units: expected 'deg' or 'si', got {units!r}")
        si = units == "si"
        out = {"t": self.time}
        for table, joints in ((COLUMNS, JOINTS),
                              (HYDRAULIC_COLUMNS if self.hydraulic else (), CYLINDER_JOINTS),
                              (PRESSURE_COLUMNS if self.pressure else (), CYLINDER_JOINTS),
                              (CHANNEL_COLUMNS if self.channel else (), JOINTS)):
            for name, stem, scale in table:
                stem, scale = (_si(stem), 1.0) if si else (stem, scale)
                for joint in joints:
                    out[f"{stem}.{joint}"] = self.signal(name, joint) * scale
        return out

    def to_pandas(self, index: str | None = None, columns: str = "flat", units: str = "deg"):
        """The log as a :class:`pandas.DataFrame` (columns as :meth:`columns`). The
        defaults give the table ``smcspo simulate`` writes to ``log.parquet``.

        Parameters
        ----------
        index : None or "time"
            ``None`` (default): a range index, the time in column ``t`` [s]; ``"time"``:
            indexed by the time [s], named ``t``.
        columns : "flat" or "multi"
            ``"flat"`` (default): names ``<stem>.<joint>`` as in ``log.parquet``;
            ``"multi"``: a two-level index ``(signal, joint)``, so that
            ``df["theta_s_deg"]`` holds one column per joint (``t``, if a column, is
            ``("t", "")``).
        units : "deg" or "si"
            ``"deg"`` (default): the paper's and the files' units; ``"si"``: angles in
            rad and pressures in Pa, the stems named so (``theta_s_rad``).
        """
        import pandas as pd

        if index not in (None, "time"):
            raise ValueError(f"index: expected None or 'time', got {index!r}")
        if columns not in ("flat", "multi"):
            raise ValueError(f"columns: expected 'flat' or 'multi', got {columns!r}")
        df = pd.DataFrame(self.columns(units))
        if index == "time":
            df = df.set_index("t")
        if columns == "multi":
            df.columns = pd.MultiIndex.from_tuples(
                [tuple(c.split(".", 1)) if "." in c else (c, "") for c in df.columns],
                names=["signal", "joint"])
        return df

    def __repr__(self) -> str:
        sc = self.scenario
        if self.divergence is not None:
            status = f"diverged at t = {self.divergence.time_s:.3f} s"
        else:
            status = "complete"
        slave = "hydraulic" if self.hydraulic else "identified"
        return (f"<Result {sc.name!r}: {self.time.size * sc.dt_s:g} of {sc.duration_s:g} s "
                f"at {sc.control_rate_hz:g} Hz, {slave} slave, {status}; "
                f"log {self.log.shape} [period, signal, joint]>")

    def summary(self) -> dict[str, Any]:
        """Per-joint metrics and the run's figures (see :mod:`smcspo.analysis.summary`)."""
        if self._summary is None:
            from smcspo.analysis.summary import summarize

            self._summary = summarize(self)
        return self._summary

    def plot(self, kind: str = "trajectories", joints=None, ax=None):
        """Draw one figure (``trajectories``, ``error``, ``torques``, ``perturbation``);
        returns the matplotlib Figure."""
        from smcspo.analysis import plots

        return plots.figure(self, kind, joints=joints)
