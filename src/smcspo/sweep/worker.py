"""What a worker does: run a chunk of a sweep's runs and return one row per run.

Workers receive the base scenario as its merged raw dict (not a path), so the same
function serves local processes and remote Dask workers that do not share a file
system. Nothing here writes files; the parent collects and flushes rows.
"""

from __future__ import annotations

import json
import math
import os
import time
from typing import Any, Mapping, Sequence

from smcspo.config import validate_raw
from smcspo.errors import ScenarioError
from smcspo.paper import JOINTS

#: Per-joint metrics of ``Result.summary()`` left out of the sweep table (not a metric).
SKIP_METRICS = frozenset({"t_max_abs_error_s"})
#: Columns every row has after the varied values and metrics.
TAIL_COLUMNS = ("diverged", "divergence_time_s", "divergence_joint", "divergence_signal",
                "status", "error")
STATUS_OK, STATUS_DIVERGED, STATUS_INVALID, STATUS_FAILED = "ok", "diverged", "invalid", "failed"


def table_value(v: Any) -> Any:
    """A varied value as stored in the table: scalars as they are, lists as JSON text."""
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return v


def metric_columns(summary: Mapping[str, Any]) -> dict[str, float]:
    """``<joint>.<metric>`` -> float (``None`` -> NaN) from a run's summary."""
    out: dict[str, float] = {}
    for j in JOINTS:
        for k, v in summary[j].items():
            if k in SKIP_METRICS or isinstance(v, bool):
                continue
            if v is None or isinstance(v, (int, float)):
                out[f"{j}.{k}"] = math.nan if v is None else float(v)
    return out


def run_one(raw: Mapping[str, Any], source: str, base_dir: str | None,
            overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Simulate one run of a sweep and return its metrics and status (no run_id).

    A run whose drawn values the scenario refuses (e.g. a negative inertia from a normal
    draw) is recorded with ``status = "invalid"`` and the refusal in ``error``; a run that
    diverges is recorded with ``diverged = True`` and its metrics over the periods done.
    """
    from smcspo.sim.engine import simulate

    row: dict[str, Any] = {"diverged": False, "divergence_time_s": math.nan,
                           "divergence_joint": "", "divergence_signal": "",
                           "status": STATUS_OK, "error": ""}
    try:
        sc = validate_raw(raw, file=source, base_dir=base_dir, overrides=overrides)
    except ScenarioError as exc:
        row.update(status=STATUS_INVALID, error=str(exc))
        return row
    try:
        result = simulate(sc)
        summary = result.summary()
    except Exception as exc:  # noqa: BLE001 - one broken run must not end the sweep
        row.update(status=STATUS_FAILED, error=f"{type(exc).__name__}: {exc}")
        return row
    row.update(metric_columns(summary))
    if result.divergence is not None:
        d = result.divergence
        row.update(diverged=True, divergence_time_s=float(d.time_s), divergence_joint=d.joint,
                   divergence_signal=d.signal, status=STATUS_DIVERGED, error=str(d))
    return row


def run_chunk(raw: Mapping[str, Any], source: str, base_dir: str | None,
              fixed: Mapping[str, Any],
              items: Sequence[tuple[int, Mapping[str, Any]]]) -> list[dict[str, Any]]:
    """Run ``items = [(run_id, varied values), ...]``; one row per run, in order.

    Each row: ``run_id``, the varied values under their dotted names, the metrics
    ``<joint>.<metric>`` and :data:`TAIL_COLUMNS`.
    """
    rows = []
    for run_id, values in items:
        overrides = dict(fixed)
        overrides.update(values)
        row: dict[str, Any] = {"run_id": int(run_id)}
        row.update({k: table_value(v) for k, v in values.items()})
        row.update(run_one(raw, source, base_dir, overrides))
        rows.append(row)
    return rows


#: How often a worker checks that the sweep that started it is still there [s].
PARENT_POLL_S = 1.0


def exit_with_parent(parent_pid: int) -> None:
    """End this worker process when the sweep that started it dies (kill -9 included):
    the kernel's parent-death signal where Linux offers it, and a watchdog thread on the
    parent's pid everywhere (a worker re-parented to init sees another parent)."""
    import signal
    import threading

    try:
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))
    except (OSError, AttributeError):
        pass  # not Linux: the watchdog below does it

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(PARENT_POLL_S)

    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(target=watch, name="smcspo-parent-watchdog", daemon=True).start()


def warm_up(parent_pid: int | None = None) -> None:
    """Load (or compile) the Numba kernels in this process: a 2-period run. With
    ``parent_pid``, the worker also ends when that process dies (:func:`exit_with_parent`)."""
    if parent_pid is not None:
        exit_with_parent(parent_pid)
    from smcspo.config import load_scenario
    from smcspo.sim.engine import simulate

    simulate(load_scenario("examples/free-motion", overrides={"duration_s": 0.002}))
