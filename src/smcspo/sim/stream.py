"""Long runs: the log streamed to disk chunk by chunk, the summary accumulated.

:func:`stream_run` is what ``smcspo simulate`` does. It runs the kernel
(:func:`smcspo.sim.loop.run_periods`, which continues from the state it is given) on
:data:`CHUNK_PERIODS` periods at a time and appends each chunk to ``log.parquet`` as a
Parquet row group (pyarrow), so that memory stays bounded whatever the duration: an
operator's 8 h shift at 1 kHz is 2.9e7 periods, an 8 GB log.

- The threshold: a run of at most :data:`CHUNK_PERIODS` periods (4.4 min at 1 kHz) is
  one chunk, the log and figures of :func:`smcspo.sim.engine.simulate`; a longer run
  streams.
- The summary: streaming accumulators (:class:`smcspo.analysis.summary.Metrics`), equal
  bit for bit to the summary of the whole log in memory.
- The figures: a decimated copy, every ``s``-th period with ``s`` the smallest stride
  that keeps at most :data:`FIGURE_ROWS` periods (so a run of one chunk is drawn
  whole). A stride can step over a short spike: the summary's maxima are exact, the
  figures are not.
- The sensors' noise draws are made chunk by chunk from the scenario's seed: the same
  numbers as the whole run's (:func:`smcspo.world.sensors.standard_normal_draws` draws
  one value at a time, in order).
"""

from __future__ import annotations

import math
import shutil
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from pydantic import BaseModel

from smcspo._kernel_cache import prepare
from smcspo.analysis.summary import Metrics, run_summary
from smcspo.paper import N_JOINTS
from smcspo.sim.compile import compile_scenario
from smcspo.sim.engine import (
    _kind,
    _RunState, Divergence, check_memory, log_rows, run_bytes, size_text,
)
from smcspo.control.compile import start_angles
from smcspo.sim.channel import compile_link
from smcspo.sim.loop import period_scratch, run_periods
from smcspo.sim.params import SLAVE_HYDRAULIC
from smcspo.world.compile import noise_columns
from smcspo.world.params import I_ACCEPTED, I_REJECTED
from smcspo.world.sensors import standard_normal_draws

#: Periods per chunk: the row group of ``log.parquet`` and the largest run made in one
#: piece. 2^18 periods: 63 MB of log (86 MB on the hydraulic slave) and about three
#: times that for its table on the way to Parquet.
CHUNK_PERIODS = 1 << 18
#: Most periods the figures of a run draw (:mod:`smcspo.analysis.plots`).
FIGURE_ROWS = 1 << 18
#: Bytes per table cell on disk, an upper bound (float64 columns, before compression).
_CELL = 8


class StreamedRun(NamedTuple):
    """What :func:`stream_run` returns: ``summary.json``'s content, the divergence (or
    None), the kernel's wall time [s], the periods logged, and ``preview``: a
    :class:`~smcspo.sim.result.Result` of every ``stride``-th period, for figures."""

    summary: dict[str, Any]
    divergence: Divergence | None
    wall_time_s: float
    periods: int
    preview: Any
    stride: int
    #: the kernel's compile (or cache load) before the run [s], and whether it compiled
    compile_time_s: float = 0.0
    compiled: bool = False


def _columns(sc) -> int:
    hydraulic = sc.slave.model == "hydraulic"
    from smcspo.paper import CYLINDER_JOINTS
    from smcspo.sim.compile import has_transducers
    from smcspo.sim.result import COLUMNS, HYDRAULIC_COLUMNS, PRESSURE_COLUMNS

    return (1 + len(COLUMNS) * N_JOINTS
            + (len(HYDRAULIC_COLUMNS) * len(CYLINDER_JOINTS) if hydraulic else 0)
            + (len(PRESSURE_COLUMNS) * len(CYLINDER_JOINTS) if has_transducers(sc) else 0))


def check_disk(sc, folder: Path, *, csv: bool = False) -> None:
    """Refuse a run whose log cannot fit on the disk of ``folder``, before it runs:
    the uncompressed size of its table (8 bytes a cell; Parquet's compression takes
    little off noisy floats), and about 2.5 times that again as CSV."""
    periods = int(round(sc.duration_s * sc.control_rate_hz))
    need = periods * _columns(sc) * _CELL * (3.5 if csv else 1.0)
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return
    if need > free:
        from smcspo.errors import ScenarioError

        raise ScenarioError(sc.source_file, "duration_s",
                            f"duration_s = {sc.duration_s:g} s at control_rate_hz = "
                            f"{sc.control_rate_hz:g} is {periods:,} periods: the log needs "
                            f"about {size_text(need)} on disk, more than the "
                            f"{size_text(free)} free in {folder}; shorten the run or lower "
                            "the rate")


def _short(sc):
    """``sc`` cut to one period, to compile the world without a whole run's noise draws
    (:func:`stream_run` draws them chunk by chunk). Pydantic's unvalidated copy on
    purpose: one period of a valid scenario is valid, and nothing else changes."""
    return BaseModel.model_copy(sc, update={"duration_s": 1.0 / sc.control_rate_hz})


def stream_run(sc, out: str | Path, *, chunk_periods: int = CHUNK_PERIODS,
               figure_rows: int = FIGURE_ROWS, csv: bool = False, mcap: bool = False,
               figures: bool = True, figure_format: str = "png", titles: bool = True,
               progress=None, figure_pool=None) -> StreamedRun:
    """Simulate ``sc`` and write its ``log.parquet`` (``csv``: also ``log.csv``; ``mcap``:
    also ``log.mcap``, :class:`smcspo.logs.McapLog`), ``summary.json``, ``scenario.json``
    and ``figures/*.<figure_format>`` (``titles``: with a title) into the folder ``out``,
    holding at most ``chunk_periods`` periods of log in memory.

    The log, the summary and (for a run of at most ``figure_rows`` periods) the figures
    equal those of :func:`smcspo.sim.engine.simulate` and :func:`smcspo.io.write_run`;
    ``chunk_periods`` and ``figure_rows`` are parameters so that tests can force many
    chunks on a short run. ``figure_pool``: a started
    :class:`smcspo.analysis.plots.FigurePool` that draws the figures.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from smcspo.io import write_json
    from smcspo.sim.result import Result

    if chunk_periods < 1 or figure_rows < 1:
        raise ValueError("chunk_periods and figure_rows must be >= 1")
    if figures:
        from smcspo.analysis.plots import check_format

        check_format(figure_format)
    if mcap:
        from smcspo.logs.mcap_log import require_mcap

        require_mcap()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    check_disk(sc, out, csv=csv)
    full = compile_scenario(_short(sc))
    n_all = int(round(sc.duration_s * sc.control_rate_hz))
    # the channel's delays and losses are drawn for the whole run
    compiled = full._replace(n_steps=n_all, link=compile_link(sc, start_angles(sc), n_all))
    n, dt, rows = compiled.n_steps, compiled.dt, log_rows(compiled)
    chunk = min(chunk_periods, n)
    noisy = run_bytes(sc)["noise"] > 0
    stride = max(1, math.ceil(n / figure_rows))
    cols = noise_columns(sc)
    buffers = chunk * (rows * N_JOINTS + cols) * 8
    check_memory(sc, buffers + math.ceil(n / stride) * rows * N_JOINTS * 8,
                 what="a chunk and the figures' copy")
    log = np.empty((chunk, rows, N_JOINTS))
    noise = np.empty((chunk, cols)) if noisy else compiled.world.noise
    rng = np.random.default_rng(sc.seed)
    preview = np.empty((math.ceil(n / stride), rows, N_JOINTS))
    metrics = Metrics(sc, hydraulic=compiled.slave_model == SLAVE_HYDRAULIC)
    s = _RunState(compiled)
    stage, work = period_scratch(compiled.nsub, s.x.shape[0])
    head = s.arrays(compiled)
    writer = None
    wall = 0.0
    done = status = 0
    kept = 0
    compile_s, compiled_now = prepare(
        run_periods, (*head, dt, compiled.nsub, compiled.tol, chunk,
                      noise[:chunk] if noisy else noise, log, stage, work, s.io, 0),
        _kind("run_periods", compiled), progress)
    mlog = None
    if mcap:
        from smcspo.logs import McapLog

        mlog = McapLog(out / "log.mcap", sc, hydraulic=compiled.slave_model == SLAVE_HYDRAULIC)
    try:
        for k0 in range(0, n, chunk):
            m = min(chunk, n - k0)
            if noisy:
                standard_normal_draws(rng, noise[:m])
            t0 = time.perf_counter()
            got, status = run_periods(*head, dt, compiled.nsub, compiled.tol, m,
                                      noise[:m] if noisy else noise, log[:m], stage, work,
                                      s.io, k0)
            wall += time.perf_counter() - t0
            done = k0 + got
            divergence = None
            if status:
                divergence, done = s.diverged(status, done, dt, log[got - 1])
            part = log[: done - k0]
            metrics.add(part)
            first = (-k0) % stride
            picked = part[first::stride]
            preview[kept: kept + len(picked)] = picked
            kept += len(picked)
            table = Result(scenario=sc, time=np.arange(k0, done) * dt, log=part,
                           wall_time_s=0.0).to_pandas()
            arrow = pa.Table.from_pandas(table, preserve_index=False)
            if writer is None:
                writer = pq.ParquetWriter(out / "log.parquet", arrow.schema)
            writer.write_table(arrow)
            if csv:
                table.to_csv(out / "log.csv", mode="a", header=k0 == 0, index=False)
            if mlog is not None:
                mlog.write(table)
            if status:
                break
    except BaseException:
        if mlog is not None:
            mlog.abandon()
        raise
    finally:
        if writer is not None:
            writer.close()
    plant_steps = ((int(s.integ[I_ACCEPTED]), int(s.integ[I_REJECTED]))
                   if compiled.tol > 0.0 else None)
    summary = run_summary(metrics, sc, periods=done, wall_time_s=wall,
                          divergence=divergence, plant_steps=plant_steps)
    shown = Result(scenario=sc, time=np.arange(0, done, stride) * dt, log=preview[:kept],
                   wall_time_s=wall, divergence=divergence, plant_steps=plant_steps)
    shown._summary = summary
    if mlog is not None:
        mlog.close(summary)
    write_json(out / "summary.json", summary)
    write_json(out / "scenario.json", sc.to_dict())
    if figures and done:
        from smcspo.analysis.plots import write_figures

        write_figures(shown, out / "figures", figure_format=figure_format, titles=titles,
                      pool=figure_pool)
    return StreamedRun(summary, divergence, wall, done, shown, stride, compile_s, compiled_now)
