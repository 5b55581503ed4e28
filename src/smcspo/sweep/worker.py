"""What a worker does: run a chunk of a sweep's runs and return one row per run.

Workers receive the base scenario as its merged raw dict (not a path), so the same
function serves local processes and remote Dask workers that do not share a file
system. Nothing here writes files; the parent collects and flushes rows.

The fast path (issue 16): a worker validates the base once (:class:`_Base`) and applies
each run's overrides to it (:func:`smcspo.config.loader.revalidate`); a run whose
overrides differ from an earlier run's in ``[mismatch]`` alone is compiled from that
run's arrays (:meth:`_Base.compile`); a run keeps no
log, its summary accumulated in the kernel (:func:`smcspo.sim.engine.simulate_summary`).
A row is the one ``simulate(...).summary()`` of the same scenario gives
(tests/test_sweep_fast.py).
"""

from __future__ import annotations

import json
import math
import os
import time
from typing import Any, Mapping, Sequence

import numpy as np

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


#: Compiled runs a worker keeps for the next runs that differ from them in
#: ``[mismatch]`` alone (:meth:`_Base.compile`).
KEPT_COMPILES = 8
#: Largest compile kept, its noise draws and channel schedules [bytes] (a 30 s run at
#: 1 kHz: 1.4 MB of draws, shared by the runs of one seed).
KEPT_COMPILE_BYTES = 16 << 20

#: Top-level sections whose overrides can change the operator's motion or the injected
#: torques, on which the limit-cycle judgement's ``operator_still`` depends.
MOTION_SECTIONS = frozenset({"operator", "disturbances", "preset"})


class _Base:
    """A worker's validated base scenario, kept from chunk to chunk of one sweep: each
    run applies its overrides to it (:func:`smcspo.config.loader.revalidate`) instead
    of validating the whole raw dict again, and the final window's ``operator_still``
    is computed once per window for runs that leave the motion alone."""

    last: "_Base | None" = None

    def __init__(self, key: tuple, scenario):
        self.key = key
        self.scenario = scenario
        self.still: dict[tuple[float, float], bool] = {}
        #: compiled runs by their overrides outside ``[mismatch]`` (as JSON), the last
        #: :data:`KEPT_COMPILES` used
        self.compiled: dict[str, Any] = {}

    @classmethod
    def get(cls, raw: Mapping[str, Any], source: str, base_dir: str | None) -> "_Base | None":
        """The base for ``raw`` (validated here the first time), None if it does not
        validate alone (each run is then validated whole, as before)."""
        key = (source, base_dir, json.dumps(raw, sort_keys=True, default=str))
        if cls.last is None or cls.last.key != key:
            try:
                cls.last = cls(key, validate_raw(raw, file=source, base_dir=base_dir))
            except ScenarioError:
                cls.last = cls(key, None)
        return cls.last if cls.last.scenario is not None else None

    def compile(self, sc, overrides: Mapping[str, Any]):
        """:func:`~smcspo.sim.compile.compile_scenario` of ``sc`` (this base with
        ``overrides``): from a kept compile of the same overrides outside ``[mismatch]``
        where there is one (:func:`~smcspo.sim.compile.compile_mismatched`: the world's
        joint records anew, the same arrays as a full compile), else in full, and kept.
        A sweep that draws the mismatch beside a few values of other fields (an
        obstacle's stiffness, the controller) compiles in full once per value."""
        from smcspo.sim.channel import link_bytes
        from smcspo.sim.compile import compile_mismatched, compile_scenario, only_mismatch

        key = json.dumps({k: v for k, v in overrides.items() if not only_mismatch((k,))},
                         sort_keys=True, default=str)
        like = self.compiled.pop(key, None)
        if like is not None:
            self.compiled[key] = like  # the latest last
            return compile_mismatched(like, sc)
        compiled = compile_scenario(sc)
        # the same draws as a kept run's: its array, so that the runs can share a batch
        # of lanes (smcspo.sim.lanes.batch_key); the last row compared first
        new = compiled.world.noise
        for n in {id(k.world.noise): k.world.noise for k in self.compiled.values()}.values():
            if (n.shape == new.shape and np.array_equal(n[-1], new[-1])
                    and np.array_equal(n, new)):
                compiled = compiled._replace(world=compiled.world._replace(noise=n))
                break
        if compiled.world.noise.nbytes + link_bytes(sc) <= KEPT_COMPILE_BYTES:
            self.compiled[key] = compiled
            while len(self.compiled) > KEPT_COMPILES:
                del self.compiled[next(iter(self.compiled))]
        return compiled

    def operator_still(self, sc, overrides: Mapping[str, Any]) -> bool | None:
        """``operator_still`` of ``sc``'s final window, None where the overrides may
        change the motion (then the summary computes it)."""
        from smcspo.analysis.summary import final_window, operator_still

        if any(str(k).split(".", 1)[0] in MOTION_SECTIONS for k in overrides):
            return None
        window = final_window(sc, int(round(sc.duration_s * sc.control_rate_hz)))
        if window not in self.still:
            self.still[window] = operator_still(sc, *window)
        return self.still[window]


def run_one(raw: Mapping[str, Any], source: str, base_dir: str | None,
            overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Simulate one run of a sweep and return its metrics and status (no run_id).

    A run whose drawn values the scenario refuses (e.g. a negative inertia from a normal
    draw) is recorded with ``status = "invalid"`` and the refusal in ``error``; a run that
    diverges is recorded with ``diverged = True`` and its metrics over the periods done.
    The metrics are those of ``simulate(...).summary()`` of the same scenario, computed
    without a log (:func:`smcspo.sim.engine.simulate_summary`).
    """
    return _run(_Base.get(raw, source, base_dir), raw, source, base_dir, overrides)


def _run(base: _Base | None, raw: Mapping[str, Any], source: str, base_dir: str | None,
         overrides: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`run_one` on the worker's base (:meth:`_Base.get`, looked up once a chunk)."""
    row, prepared = _prepare(base, raw, source, base_dir, overrides)
    if prepared is None:
        return row
    return _finish(row, lambda: _summary(*prepared))


def _prepare(base: _Base | None, raw: Mapping[str, Any], source: str, base_dir: str | None,
             overrides: Mapping[str, Any]) -> tuple[dict[str, Any], tuple | None]:
    """A run's row of status columns and ``(scenario, compiled, operator_still)``, or
    ``(row, None)`` when it is already decided (invalid, failed to compile); ``compiled``
    is None without a base (:func:`~smcspo.sim.engine.simulate_summary` compiles)."""
    from smcspo.config.loader import revalidate

    row: dict[str, Any] = {"diverged": False, "divergence_time_s": math.nan,
                           "divergence_joint": "", "divergence_signal": "",
                           "status": STATUS_OK, "error": ""}
    try:
        if base is None:
            sc = validate_raw(raw, file=source, base_dir=base_dir, overrides=overrides)
        else:
            sc = revalidate(base.scenario, overrides, base_dir)
    except ScenarioError as exc:
        row.update(status=STATUS_INVALID, error=str(exc))
        return row, None
    if base is None:
        return row, (sc, None, None)
    try:
        return row, (sc, base.compile(sc, overrides), base.operator_still(sc, overrides))
    except Exception as exc:  # noqa: BLE001 - one broken run must not end the sweep
        row.update(status=STATUS_FAILED, error=f"{type(exc).__name__}: {exc}")
        return row, None


def _summary(sc, compiled, still) -> dict[str, Any]:
    """:func:`~smcspo.sim.engine.simulate_summary` of one prepared run."""
    from smcspo.sim.engine import simulate_summary

    return simulate_summary(sc, operator_still=still, compiled=compiled)


def _finish(row: dict[str, Any], summary) -> dict[str, Any]:
    """``row`` with the metrics and divergence of ``summary()`` (a run's summary), or
    the failure it raised."""
    try:
        summary = summary()
    except Exception as exc:  # noqa: BLE001 - one broken run must not end the sweep
        row.update(status=STATUS_FAILED, error=f"{type(exc).__name__}: {exc}")
        return row
    row.update(metric_columns(summary))
    if summary["divergence"] is not None:
        d = summary["divergence"]
        from smcspo.sim.engine import Divergence

        row.update(diverged=True, divergence_time_s=float(d["time_s"]),
                   divergence_joint=d["joint"], divergence_signal=d["signal"],
                   status=STATUS_DIVERGED, error=str(Divergence(**d)))
    return row


def run_chunk(raw: Mapping[str, Any], source: str, base_dir: str | None,
              fixed: Mapping[str, Any],
              items: Sequence[tuple[int, Mapping[str, Any]]]) -> list[dict[str, Any]]:
    """Run ``items = [(run_id, varied values), ...]``; one row per run, in order.

    Each row: ``run_id``, the varied values under their dotted names, the metrics
    ``<joint>.<metric>`` and :data:`TAIL_COLUMNS`.

    The chunk's runs are validated and compiled first, then summarised together
    (:func:`smcspo.sim.lanes.simulate_summaries`: the runs the lanes cover side by side,
    the others one by one; the summaries are the single runs'). Should that fail, each
    run is summarised alone, with its own error in its row.
    """
    from smcspo.sim.lanes import simulate_summaries

    rows: list[dict[str, Any]] = []
    todo: list[tuple[dict[str, Any], tuple]] = []
    base = _Base.get(raw, source, base_dir)
    for run_id, values in items:
        overrides = dict(fixed)
        overrides.update(values)
        row: dict[str, Any] = {"run_id": int(run_id)}
        row.update({k: table_value(v) for k, v in values.items()})
        status, prepared = _prepare(base, raw, source, base_dir, overrides)
        row.update(status)
        rows.append(row)
        if prepared is None:
            continue
        if prepared[1] is None:  # no base: validated and compiled alone
            _finish(row, lambda p=prepared: _summary(*p))
        else:
            todo.append((row, prepared))
    try:
        summaries = simulate_summaries([p[0] for _, p in todo], [p[1] for _, p in todo],
                                       operator_still=[p[2] for _, p in todo])
    except Exception:  # noqa: BLE001 - one by one, each run's own error in its row
        summaries = [None] * len(todo)
    for (row, p), summary in zip(todo, summaries):
        _finish(row, (lambda s=summary: s) if summary is not None
                else (lambda p=p: _summary(*p)))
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
    ``parent_pid``, the worker also ends when that process dies (:func:`exit_with_parent`).

    A worker is one of as many processes as there are cores: it keeps the BLAS libraries
    (NumPy's and SciPy's OpenBLAS) to one thread for its life, since their idle threads
    spin after a call and take a core from the other workers, and it moves what the
    imports and the warm-up allocated out of the garbage collector's generations
    (``gc.freeze``), which its full collections would otherwise traverse again and
    again. Neither changes a number of a run."""
    if parent_pid is not None:
        exit_with_parent(parent_pid)
    import gc

    from threadpoolctl import threadpool_limits

    from smcspo.config import load_scenario
    from smcspo.sim.engine import simulate_summary

    simulate_summary(load_scenario("examples/free-motion", overrides={"duration_s": 0.002}))
    # after the run, which loads SciPy's BLAS (the exact steps' expm) if it was not yet:
    # the limit applies to the libraries loaded when it is set
    threadpool_limits(limits=1, user_api="blas")
    gc.collect()
    gc.freeze()
