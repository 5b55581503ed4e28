"""Running a sweep: chunks of runs on local processes or a Dask cluster, rows flushed
as chunks finish, resumable.

Output folder ``DIR``:

- ``sweep.json``: the sweep and its fingerprint (a folder is never resumed with a
  different sweep);
- ``parts/part-<first run_id>-<n>.parquet``: one file per finished chunk, each written
  whole or not at all (write, then rename);
- ``runs.parquet``: all rows sorted by ``run_id`` (the parts are merged into it and
  removed at the end);
- ``summary.json`` and ``figures/*.png`` (:mod:`smcspo.sweep.report`).

Resuming: the runs already in ``runs.parquet`` or in a part are skipped, the others are
chunked again. A kill loses at most the chunks in flight, which are redone; since a
run's values and its simulation depend only on ``(seed, run_id)``, the final table is
the one an uninterrupted sweep writes.
"""

from __future__ import annotations

import itertools
import math
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping

import numpy as np
import pandas as pd

from smcspo.config import load_scenario
from smcspo.errors import ScenarioError
from smcspo.io import write_json, write_table
from smcspo.sweep.spec import Grid, SweepSpec, grid_points, load_spec, spec_from_dict
from smcspo.sweep.worker import TAIL_COLUMNS, run_chunk, warm_up

PARTS = "parts"
#: Largest number of runs per task: enough to amortise the per-task overhead
#: (pickling, scheduling, the worker's look-up of its validated base: ~1 ms) against
#: 6-10 ms per 30 s identified-slave run, small enough to flush often.
MAX_CHUNK = 64


class Sweep:
    """A parameter sweep over a base scenario (see :mod:`smcspo.sweep.spec`).

    Parameters
    ----------
    spec : SweepSpec, str, Path or mapping
        A parsed sweep, a sweep file (or built-in sweep name) or the file's content as a dict.
    out : str or Path, optional
        Output folder; rows are flushed there as they finish and a later call with the
        same folder resumes. ``None``: nothing is written, nothing resumes.
    workers : int, optional
        Local worker processes (default: all cores, ``os.cpu_count()``); 1 runs in this
        process. Ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``"tcp://host:8786"``) or a client: run the chunks on
        that cluster instead (needs the ``dask`` extra).
    progress : bool
        Draw a progress bar on stderr.

    Examples
    --------
    >>> sw = Sweep({"base": "examples/free-motion", "runs": 4, "set": {"duration_s": 1.0},
    ...             "vary": {"mismatch.slave_inertia": {"dist": "uniform", "low": 0.5, "high": 2}}})
    >>> df = sw.run()          # doctest: +SKIP
    """

    def __init__(self, spec: SweepSpec | str | Path | Mapping[str, Any], *,
                 out: str | Path | None = None, workers: int | None = None,
                 scheduler: Any = None, progress: bool = False, restart: bool = False,
                 figure_format: str = "png", titles: bool = True):
        if isinstance(spec, SweepSpec):
            self.spec = spec
        elif isinstance(spec, Mapping):
            self.spec = spec_from_dict(spec)
        else:
            self.spec = load_spec(spec)
        self.out = None if out is None else Path(out)
        #: start afresh: remove what an earlier sweep left in ``out`` (:meth:`_prepare_out`)
        self.restart = restart
        #: the figures' file format and whether they have titles (:mod:`smcspo.sweep.report`)
        self.figure_format, self.titles = figure_format, titles
        #: workers asked for beyond the cores (capped to the cores: more processes than
        #: cores only share them and add start-up), else None
        self.workers, self.workers_asked = check_workers(workers)
        self.scheduler = (check_scheduler_address(scheduler) if isinstance(scheduler, str)
                          or (scheduler is not None and not hasattr(scheduler, "submit"))
                          else scheduler)
        self.progress = progress
        self.stats: dict[str, Any] = {}
        self._check()

    # ----------------------------------------------------------------- checking

    def _check(self) -> None:
        """Load the base and validate the first run of every grid point (cheap: ~1 ms
        each), so that a bad key or value is reported before anything runs, naming the
        sweep file and its key."""
        spec = self.spec
        try:
            self.base = load_scenario(spec.base)
        except ScenarioError as exc:
            raise ScenarioError(spec.file, "base", f"{spec.base!r}: {exc}") from None
        # keys first: a path the schema does not have is fatal whatever the value
        import copy

        from smcspo.config.loader import apply_overrides

        for section, keys in (("set", spec.fixed), ("vary", spec.vary)):
            for k in keys:
                try:
                    apply_overrides(copy.deepcopy(self.base.raw), {k: 0.0})
                except ScenarioError as exc:
                    raise ScenarioError(spec.file, f'{section}."{k}"', exc.message) from None
        # values: every grid point with the random fields at their centre; a single
        # random draw the schema refuses is recorded per run instead (status "invalid")
        centre = {k: v.centre() for k, v in spec.vary.items() if not isinstance(v, Grid)}
        for point in itertools.islice(grid_points(spec), 1000):
            try:
                load_scenario(spec.base, overrides=spec.overrides({**point, **centre}))
            except ScenarioError as exc:
                if exc.file != "<override>":
                    raise
                key = _owner_key(spec, exc.key) or exc.key
                section = "set" if key in spec.fixed else "vary"
                raise ScenarioError(spec.file, f'{section}."{key}"', exc.message) from None

    # ------------------------------------------------------------------ running

    def plan(self) -> pd.DataFrame:
        """The runs of the sweep (``run_id`` and the varied values), without running them."""
        rows = [{"run_id": i, **v} for i, v in self.spec.expand()]
        return pd.DataFrame(rows)

    def run(self, *, on_chunk: Callable[[list[dict]], None] | None = None) -> pd.DataFrame:
        """Run the sweep (or the runs a previous, interrupted call left) and return the
        table: one row per run, sorted by ``run_id``.

        ``on_chunk(rows)`` is called after each chunk is flushed (for progress hooks and
        tests); an exception raised there stops the sweep like a kill, the flushed rows
        kept.
        """
        spec = self.spec
        t0 = time.perf_counter()
        done_rows = self._prepare_out()
        done = {int(i) for i in done_rows["run_id"]} if len(done_rows) else set()
        n_new = spec.n_runs - len(done)
        collected: list[pd.DataFrame] = [done_rows] if len(done_rows) else []
        bar = _Progress(spec.n_runs, len(done), self.progress)

        def sink(rows: list[dict]) -> None:
            df = pd.DataFrame(rows)
            if self.out is not None:
                first = int(df["run_id"].min())
                write_table(self.out / PARTS / f"part-{first:09d}-{len(df)}.parquet", df)
            collected.append(df)
            bar.advance(len(rows))
            if on_chunk is not None:
                on_chunk(rows)

        if n_new:
            # made lazily: the first chunk runs at once, whatever the sweep's size
            chunks = _chunks(spec.iter_runs(skip=done), self._chunk_size(n_new))
            n_chunks = math.ceil(n_new / self._chunk_size(n_new))
            raw = self.base.raw
            base_dir = str(Path(self.base.source_file).parent)
            args = (raw, self.base.source_file, base_dir, dict(spec.fixed))
            if self.scheduler is not None:
                run_on_dask(self.scheduler, run_chunk, ((None, (*args, c)) for c in chunks),
                            lambda _tag, rows: sink(rows), ahead_per_core=IN_FLIGHT_PER_WORKER)
            elif self.workers == 1 or n_chunks == 1:
                for chunk in chunks:
                    sink(run_chunk(*args, chunk))
            else:
                _run_local(min(self.workers, n_chunks), args, chunks, sink)
        bar.close()
        table = merge_rows(collected, spec)
        wall = time.perf_counter() - t0
        self.stats = {"wall_time_s": wall, "runs_done_now": n_new,
                      "runs_per_s": n_new / wall if n_new and wall > 0 else None,
                      "workers": "dask" if self.scheduler is not None else self.workers}
        if self.out is not None:
            write_table(self.out / "runs.parquet", table)
            for p in (self.out / PARTS).glob("*part*"):
                p.unlink(missing_ok=True)
            if (self.out / PARTS).is_dir() and not any((self.out / PARTS).iterdir()):
                (self.out / PARTS).rmdir()
            from smcspo.sweep.report import write_report

            write_report(table, spec, self.out, self.stats, figure_format=self.figure_format,
                         titles=self.titles)
        return table

    def _chunk_size(self, n: int) -> int:
        if self.spec.chunk_size:
            return self.spec.chunk_size
        # about 8 tasks per worker: balance the load, flush often, amortise overhead
        return max(1, min(MAX_CHUNK, math.ceil(n / (8 * self.workers))))

    def fingerprint(self) -> str:
        """A hash of everything that decides the rows: the sweep spec, the resolved base
        scenario (its content, not its name) and the package's version."""
        import hashlib
        import json

        import smcspo

        blob = json.dumps({"spec": self.spec.fingerprint(), "base": self.base.to_dict(),
                           "version": smcspo.__version__}, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def _prepare_out(self) -> pd.DataFrame:
        """Create or check the output folder; return the rows already done there.

        A folder is resumed only by the same sweep (:meth:`fingerprint`); rows without a
        ``sweep.json``, a corrupt ``sweep.json`` or ``runs.parquet`` are refused (start
        afresh with ``restart``); a corrupt part is removed and its runs done again."""
        import json
        import shutil

        if self.out is None:
            return pd.DataFrame()
        spec = self.spec
        meta_path = self.out / "sweep.json"
        afresh = "; run it again with --restart to start afresh (the folder's rows are lost)"
        if self.restart:
            for name in ("sweep.json", "runs.parquet", "summary.json"):
                (self.out / name).unlink(missing_ok=True)
            for name in (PARTS, "figures"):
                shutil.rmtree(self.out / name, ignore_errors=True)
        fp = self.fingerprint()
        has_rows = ((self.out / "runs.parquet").is_file()
                    or any((self.out / PARTS).glob("part-*.parquet")))
        if meta_path.is_file():
            try:
                old = json.loads(meta_path.read_text()).get("fingerprint")
            except (ValueError, AttributeError, OSError):
                raise ScenarioError(spec.file, "", f"{meta_path} is not a sweep's record "
                                    "(corrupt or foreign)" + afresh) from None
            if old != fp:
                raise ScenarioError(spec.file, "", f"{self.out} holds the rows of a different "
                                    "sweep (other base scenario content, seed, runs, [set], "
                                    "[vary] or smcspo version)" + afresh)
        elif has_rows:
            raise ScenarioError(spec.file, "", f"{self.out} holds sweep rows but no "
                                "sweep.json to say which sweep they belong to" + afresh)
        else:
            write_json(meta_path, {"name": spec.name, "file": spec.file, "base": spec.base,
                                   "fingerprint": fp, "n_runs": spec.n_runs})
        frames = []
        if (self.out / "runs.parquet").is_file():
            try:
                frames.append(pd.read_parquet(self.out / "runs.parquet"))
            except Exception:  # noqa: BLE001 - pyarrow raises several kinds on a bad file
                raise ScenarioError(spec.file, "", f"{self.out / 'runs.parquet'} cannot be "
                                    "read" + afresh) from None
        for p in sorted((self.out / PARTS).glob("part-*.parquet")):
            try:
                frames.append(pd.read_parquet(p))
            except Exception:  # noqa: BLE001 - a torn part: its runs are done again
                print(f"smcspo: warning: {p} cannot be read; its runs are done again",
                      file=sys.stderr)
                p.unlink(missing_ok=True)
        if not frames:
            return pd.DataFrame()
        df = pd.concat(frames, ignore_index=True).drop_duplicates("run_id", keep="first")
        return df[df["run_id"] < spec.n_runs]


def _owner_key(spec: SweepSpec, key: str) -> str | None:
    """The ``[set]``/``[vary]`` key an override error's dotted key comes from."""
    norm = key.replace("[", ".").replace("]", "")
    for k in list(spec.vary) + list(spec.fixed):
        if norm == k or norm.startswith(k + ".") or k.startswith(norm + "."):
            return k
    return None


def _chunks(items: Iterable, size: int) -> Iterator[list]:
    """``items`` in lists of ``size`` (the last shorter), taken as they are needed."""
    it = iter(items)
    while chunk := list(itertools.islice(it, size)):
        yield chunk


#: Chunks submitted ahead per worker: enough to keep every worker busy while the parent
#: flushes rows, few enough that a sweep of any size holds only these in memory.
IN_FLIGHT_PER_WORKER = 4


def _run_local(workers: int, args: tuple, chunks: Iterator[list], sink) -> None:
    """Chunks on a process pool, each worker warmed once (Numba's cache loaded) and bound
    to this process's life (:func:`smcspo.sweep.worker.exit_with_parent`); at most
    :data:`IN_FLIGHT_PER_WORKER` chunks per worker are submitted ahead."""
    with ProcessPoolExecutor(max_workers=workers, initializer=warm_up,
                             initargs=(os.getpid(),)) as pool:
        ahead = IN_FLIGHT_PER_WORKER * workers
        pending = {pool.submit(run_chunk, *args, c) for c in itertools.islice(chunks, ahead)}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    sink(fut.result())
                pending |= {pool.submit(run_chunk, *args, c)
                            for c in itertools.islice(chunks, ahead - len(pending))}
        except BaseException:
            # a kill or Ctrl-C must not wait for the chunks in flight (a cold worker may
            # be compiling for tens of seconds): they are redone on resume, so the
            # workers are killed now (they write nothing) and the pool's exit reaps them.
            # The pending futures are left to the broken pool, not cancelled: Python
            # 3.11's pool thread fails on a cancelled future when its workers die
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.kill()
            pool.shutdown(wait=False)
            raise


#: Schemes of a Dask scheduler address the sweep accepts.
SCHEDULER_SCHEMES = ("tcp", "tls", "inproc", "ws", "wss")
#: How long the sweep waits for a scheduler to answer [s].
SCHEDULER_TIMEOUT_S = 10.0


def check_workers(workers: Any) -> tuple[int, int | None]:
    """``(workers, asked)`` of a ``--workers`` value: ``None`` is every core; more than
    the cores is capped to them (more processes than cores only share them and add
    start-up), and ``asked`` is then the number asked for, else None. Anything but a
    whole number >= 1 is refused, naming the cores."""
    cores = os.cpu_count() or 1
    if workers is None:
        return cores, None
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ScenarioError("<--workers>", "workers",
                            f"must be a whole number >= 1 (this machine has {cores} cores), "
                            f"got {workers!r}")
    return min(int(workers), cores), (int(workers) if workers > cores else None)


def check_scheduler_address(address: Any) -> str:
    """A Dask scheduler address ``scheme://host:port``, checked before anything runs."""
    from urllib.parse import urlsplit

    allowed = (f"an address {'|'.join(SCHEDULER_SCHEMES)}://HOST:PORT, e.g. "
               "tcp://127.0.0.1:8786")
    if not isinstance(address, str) or not address.strip():
        raise ScenarioError("<--scheduler>", "scheduler", f"must be {allowed}, got {address!r}")
    try:
        parts = urlsplit(address.strip())
        port = parts.port
    except ValueError:
        port = parts = None
    if (parts is None or parts.scheme not in SCHEDULER_SCHEMES
            or (parts.scheme != "inproc" and (not parts.hostname or port is None))):
        raise ScenarioError("<--scheduler>", "scheduler", f"must be {allowed}, got {address!r}")
    return address.strip()


def run_on_dask(scheduler: Any, fn: Callable, jobs: Iterator[tuple[Any, tuple]],
                sink: Callable[[Any, Any], None], *, ahead_per_core: int = 1) -> None:
    """``fn(*args)`` for each ``(tag, args)`` of ``jobs`` on a Dask cluster, handing
    ``sink(tag, result)`` each result as it completes; ``ahead_per_core`` jobs per core
    of the cluster are in flight at once (a bounded queue, as on local processes).

    ``scheduler`` is an address (a client is made and closed here, waiting at most
    :data:`SCHEDULER_TIMEOUT_S`) or a ``distributed.Client`` (left open). Sweeps and
    tuning (:mod:`smcspo.tune.run`) both go through it."""
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - depends on the install
        raise ScenarioError("<--scheduler>", "scheduler", "the Dask path needs the 'dask' "
                            "extra: pip install 'smcspo[dask]'") from None
    own = not isinstance(scheduler, Client)
    if own:
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise ScenarioError("<--scheduler>", "scheduler",
                                f"no Dask scheduler answered at {scheduler} within "
                                f"{SCHEDULER_TIMEOUT_S:g} s ({type(exc).__name__})") from None
    else:
        client = scheduler
    try:
        cores = sum(client.nthreads().values()) or 1
        tags = {}
        for tag, args in itertools.islice(jobs, ahead_per_core * cores):
            tags[client.submit(fn, *args, pure=False)] = tag
        queue = as_completed(list(tags))
        try:
            for fut in queue:
                tag = tags.pop(fut)
                sink(tag, fut.result())
                for nxt_tag, nxt_args in itertools.islice(jobs, 1):
                    nxt = client.submit(fn, *nxt_args, pure=False)
                    tags[nxt] = nxt_tag
                    queue.add(nxt)
        except BaseException:
            client.cancel(list(tags))
            raise
    finally:
        if own:
            client.close()


def merge_rows(frames: list[pd.DataFrame], spec: SweepSpec) -> pd.DataFrame:
    """One table from rows gathered in any order and chunking: sorted by ``run_id``,
    columns ``run_id``, varied fields (file order), metrics, then :data:`TAIL_COLUMNS`,
    with dtypes that do not depend on how the rows were chunked."""
    frames = [f for f in frames if len(f)]
    if not frames:
        return pd.DataFrame(columns=["run_id", *spec.vary, *TAIL_COLUMNS])
    df = pd.concat(frames, ignore_index=True).drop_duplicates("run_id", keep="first")
    df = df.sort_values("run_id", kind="stable").reset_index(drop=True)
    varied = list(spec.vary)
    tail = list(TAIL_COLUMNS)
    # order of appearance is the summary's order (stable sort keeps it within a joint)
    metrics = sorted((c for c in df.columns if c not in varied and c not in tail and c != "run_id"),
                     key=_joint_index)
    df = df.reindex(columns=["run_id", *varied, *metrics, *tail])
    df["run_id"] = df["run_id"].astype("int64")
    for c in metrics + ["divergence_time_s"]:
        df[c] = df[c].astype("float64")
    df["diverged"] = df["diverged"].astype(bool)
    for c in ("divergence_joint", "divergence_signal", "status", "error"):
        df[c] = df[c].fillna("").astype(str)
    for k, v in spec.vary.items():
        vals = v.values if isinstance(v, Grid) else (0.0,)
        if all(isinstance(x, bool) for x in vals):
            df[k] = df[k].astype(bool)
        elif all(isinstance(x, int) and not isinstance(x, bool) for x in vals):
            df[k] = df[k].astype("int64")
        elif all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in vals):
            df[k] = df[k].astype("float64")
    return df


def _joint_index(col: str) -> int:
    from smcspo.paper import JOINTS

    joint = col.split(".", 1)[0]
    return JOINTS.index(joint) if joint in JOINTS else len(JOINTS)


class _Progress:
    """A one-line progress bar on stderr (runs done, runs/s, time left)."""

    def __init__(self, total: int, done: int, enabled: bool, clock=time.perf_counter):
        self.total, self.done, self.enabled, self.clock = total, done, enabled, clock
        self.start_done = done
        self.t0 = clock()
        self._last = -1.0
        if enabled and done:
            print(f"resuming: {done}/{total} runs already done", file=sys.stderr)

    def advance(self, n: int) -> None:
        self.done += n
        if not self.enabled:
            return
        now = self.clock()
        if now - self._last < 0.2 and self.done < self.total:
            return
        self._last = now
        rate = (self.done - self.start_done) / max(now - self.t0, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 30
        fill = int(width * self.done / max(self.total, 1))
        eta = f"{left:5.0f} s left" if math.isfinite(left) else ""
        print(f"\r[{'#' * fill}{' ' * (width - fill)}] {self.done}/{self.total} runs "
              f"{rate:6.1f} runs/s {eta}", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and self._last >= 0:
            print(file=sys.stderr)
