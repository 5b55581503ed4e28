"""A run directory as the console's data source: the log at every period, the scenario,
the state machine's events and the loop timing, looked up by time.

A run directory is what ``smcspo simulate --out DIR`` and ``smcspo teleop --out DIR``
write (:func:`smcspo.io.write_run`, :func:`smcspo.runtime.processes.merge`):
``log.parquet`` (required: the columns of :meth:`smcspo.sim.result.Result.columns`,
degrees and N m), ``scenario.json`` (required: the obstacles and lengths drawn),
``summary.json``, and from ``teleop`` also ``events.jsonl`` and ``timing.json``. A
sweep keeps one row per run in ``runs.parquet``, not the runs' logs: it is refused with
a message saying so.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smcspo.errors import SmcspoError
from smcspo.paper import JOINTS

#: The log's signals the console shows, by the log's column prefix (``<name>.<joint>``).
SIGNALS = ("theta_m_deg", "theta_s_deg", "error_deg", "tau_h_hat_Nm", "tau_e_Nm",
           "tau_e_hat_Nm", "tau_contact_Nm")
#: Most points a plot is sent (the log keeps every period; the display is decimated).
PLOT_POINTS = 1500
#: The state shown when a run has no events (``simulate``: the loop runs engaged).
NO_STATE_MACHINE = "engaged"


class RunDirError(SmcspoError):
    """A run directory that cannot be replayed (exit 2): it names the folder and why."""


@dataclass
class Run:
    """One run, loaded: ``time`` [s] shape (n,), ``signals[name]`` shape (n, 3) in the
    log's units (columns ordered like :data:`smcspo.paper.JOINTS`), the scenario as a
    dict, the events (in time order), and ``timing.json``'s content (``{}`` if none)."""

    path: Path
    time: np.ndarray
    signals: dict[str, np.ndarray]
    scenario: dict
    events: list[dict] = field(default_factory=list)
    timing: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    #: Whether the run had the stations' state machine (``teleop``); ``None``: it had if
    #: it wrote events.
    state_machine: bool | None = None

    @property
    def duration_s(self) -> float:
        return float(self.time[-1]) if self.time.size else 0.0

    def index_at(self, t: float) -> int:
        """The last period at or before ``t`` (clipped to the run)."""
        return int(np.clip(np.searchsorted(self.time, t, side="right") - 1, 0,
                           self.time.size - 1))

    def sample(self, t: float) -> dict[str, np.ndarray]:
        """Every signal at ``t`` (the period at or before it), shape (3,) each."""
        k = self.index_at(t)
        return {name: v[k] for name, v in self.signals.items()}

    def plot_index(self, n: int = PLOT_POINTS) -> np.ndarray:
        """Indices of at most ``n`` periods spread evenly over the run (the last one
        included), the decimation of every plot."""
        return np.unique(np.linspace(0, self.time.size - 1, min(n, self.time.size)).astype(int))

    def events_until(self, t: float) -> list[dict]:
        return [e for e in self.events if float(e.get("t", 0.0)) <= t]

    def state_at(self, t: float) -> dict[str, str]:
        """The recorded safety state of each station at ``t``: the ``to`` of its last
        ``state`` event; :data:`NO_STATE_MACHINE` for a run without events."""
        if not (self.events if self.state_machine is None else self.state_machine):
            return {"master": NO_STATE_MACHINE, "slave": NO_STATE_MACHINE}
        out = {"master": "idle", "slave": "idle"}
        for e in self.events_until(t):
            if e.get("event") == "state" and e.get("side") in out:
                out[e["side"]] = str(e.get("to"))
        return out

    def link_at(self, t: float) -> dict:
        """What the events say of the link and the watchdogs up to ``t``: packets
        refused by reason (the last count each ``rejected`` event reported), and the
        watchdog stops (``reason`` watchdog or device silent)."""
        refused: dict[str, int] = {}
        watchdog = []
        for e in self.events_until(t):
            if e.get("event") == "rejected":
                refused[str(e.get("reason"))] = int(e.get("count", 0))
            elif e.get("event") == "state" and e.get("reason") in ("watchdog", "device silent"):
                watchdog.append(f"{e.get('side')} {e.get('reason')} at {float(e['t']):.3f} s")
        return {"refused": refused, "watchdog": watchdog}


def _read_events(path: Path) -> list[dict]:
    """``events.jsonl``'s lines in time order; a torn last line (a killed writer) is
    skipped."""
    if not path.is_file():
        return []
    events = []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            e = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(e, dict) and isinstance(e.get("t"), (int, float)):
            events.append(e)
    return sorted(events, key=lambda e: e["t"])


def _read_json(path: Path) -> dict:
    if not path.is_file():
        return {}
    try:
        d = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RunDirError(f"{path}: not readable JSON ({exc})") from None
    return d if isinstance(d, dict) else {}


def load_run(path: str | Path) -> Run:
    """Load the run directory ``path`` (module docstring); :class:`RunDirError` names
    what is missing or unreadable."""
    import pandas as pd

    path = Path(path)
    if not path.is_dir():
        raise RunDirError(f"run directory {path}: not a folder (give the --out folder of "
                          "'smcspo simulate' or 'smcspo teleop')")
    log = path / "log.parquet"
    if not log.is_file():
        if (path / "runs.parquet").is_file() or (path / "sweep.json").is_file():
            raise RunDirError(f"{path} is a sweep's folder: it keeps one row per run, not "
                              "the runs' logs; run the one to replay with 'smcspo simulate "
                              "SCENARIO --set ... --out DIR' and view DIR")
        raise RunDirError(f"run directory {path}: no log.parquet (give the --out folder "
                          "of 'smcspo simulate' or 'smcspo teleop')")
    if not (path / "scenario.json").is_file():
        raise RunDirError(f"run directory {path}: no scenario.json")
    try:
        df = pd.read_parquet(log)
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise RunDirError(f"{log}: not a readable Parquet file ({exc})") from None
    missing = [f"{s}.{j}" for s in SIGNALS for j in JOINTS if f"{s}.{j}" not in df.columns]
    if "t" not in df.columns or missing:
        raise RunDirError(f"{log}: missing the columns {', '.join((['t'] if 't' not in df.columns else []) + missing[:6])}"
                          f"{' ...' if len(missing) > 6 else ''}")
    if len(df) == 0:
        raise RunDirError(f"{log}: no periods in the log")
    t = df["t"].to_numpy(float)
    signals = {s: np.stack([df[f"{s}.{j}"].to_numpy(float) for j in JOINTS], axis=1)
               for s in SIGNALS}
    return Run(path=path, time=t, signals=signals, scenario=_read_json(path / "scenario.json"),
               events=_read_events(path / "events.jsonl"),
               timing=_read_json(path / "timing.json"), summary=_read_json(path / "summary.json"))
