"""``smcspo warmup``: compile the Numba kernels once, ahead of the first run.

A fresh install (or an edit of a kernel's source, :mod:`smcspo._kernel_cache`) has an
empty kernel cache: the first run of each entry point compiles the whole control loop
(docs/performance.md, "Cold start"), once per slave model. :func:`warmup` pays that
cost up front, right after ``pip install``, by running each entry point for two
control periods through its ordinary code path, so that it compiles exactly the
signature the real runs call and stores it in the cache; the runs after it load the
kernels in a fraction of a second. Nothing of the results is kept.

Entry points (``KERNELS``), each compiled once per slave model:

``simulate``
    the ``smcspo simulate`` command (:func:`smcspo.sim.stream.stream_run`,
    :func:`smcspo.sim.loop.run_periods`);
``api``
    :func:`smcspo.simulate` and the commands built on it (``reproduce``, ``compare``,
    ``stability``; :func:`smcspo.sim.loop.run`);
``sweep``
    the sweeps' and tuning's summaries (:func:`smcspo.sim.engine.simulate_summary`,
    :func:`smcspo.sim.loop.run_reduced`);
``stepper``
    :class:`smcspo.Stepper` (:func:`smcspo.sim.loop.step_period`).

A scenario with a non-ideal channel (delay, loss, passivity) compiles a variant of its
own (the ideal channel's branches are pruned); ``--channel`` warms that variant too.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterable

from smcspo.errors import SmcspoError

#: The entry points :func:`warmup` knows, in the order it warms them.
KERNELS = ("simulate", "api", "sweep", "stepper")
#: Slave models (``slave.model``); each compiles its own loop.
SLAVE_MODELS = ("identified", "hydraulic")
#: The scenario each warm-up runs (any scenario has the same argument types), for two
#: control periods.
SCENARIO = "paper/end-effector-contact"
#: The one of the hydraulic slave: the paper's scenarios set a model mismatch, which the
#: hydraulic slave refuses (its physical model is the true plant).
SCENARIO_HYDRAULIC = "examples/free-motion"
PERIODS = 2
#: ``[channel]`` keys that make the channel non-ideal (its compiled variant).
_CHANNEL_OVERRIDES = {"channel.delay_s": 0.005}


def _dispatchers():
    from smcspo.sim.loop import run, run_periods, run_reduced, step_period

    return {"simulate": run_periods, "api": run, "sweep": run_reduced, "stepper": step_period}


def _misses(dispatcher) -> int:
    """Overloads compiled (not loaded from the cache) by ``dispatcher`` in this process."""
    return sum(dispatcher.stats.cache_misses.values())


def _run(kernel: str, sc, progress: Callable[[str], None] | None) -> None:
    from smcspo.sim.engine import Stepper, simulate, simulate_summary
    from smcspo.sim.stream import stream_run

    if kernel == "simulate":
        with tempfile.TemporaryDirectory(prefix="smcspo-warmup-") as tmp:
            stream_run(sc, Path(tmp), figures=False, progress=progress)
    elif kernel == "api":
        simulate(sc, progress=progress)
    elif kernel == "sweep":
        simulate_summary(sc)
    else:
        Stepper(sc, progress=progress).step()


def _summary_kernels() -> None:
    """Compile the summary's limit-cycle kernel (:func:`smcspo.analysis.summary._halves`),
    which a two-period run does not reach (a run shorter than 2 s is not judged)."""
    import numpy as np

    from smcspo.analysis.summary import _halves

    _halves(np.zeros(4))


def warmup(*, kernels: Iterable[str] = ("simulate",), models: Iterable[str] = SLAVE_MODELS,
           channel: bool = False,
           progress: Callable[[str], None] | None = None) -> list[dict]:
    """Compile (or load from the cache) ``kernels`` for each slave model of ``models``.

    Returns one record per (kernel, model, channel): ``kernel``, ``slave``, ``channel``,
    ``compiled`` (True if it was compiled here, False if the cache had it) and
    ``seconds`` (wall) and ``cpu_s`` (this process's CPU time) it took, the two-period
    run included. ``progress`` is told before each, and of a compile's expected length.
    """
    from smcspo.config import load_scenario

    kernels, models = list(kernels), list(models)
    for name, given, allowed in (("kernel", kernels, KERNELS), ("slave model", models, SLAVE_MODELS)):
        bad = [k for k in given if k not in allowed]
        if bad:
            raise SmcspoError(f"warmup: unknown {name} {bad[0]!r}; allowed: {', '.join(allowed)}")
    dispatchers = _dispatchers()
    _summary_kernels()
    out = []
    for model in models:
        for link in ((False, True) if channel else (False,)):
            overrides = {"duration_s": PERIODS / 1000.0, "control_rate_hz": 1000.0,
                         "slave.model": model, **(_CHANNEL_OVERRIDES if link else {})}
            sc = load_scenario(SCENARIO_HYDRAULIC if model == "hydraulic" else SCENARIO,
                               overrides=overrides)
            for kernel in kernels:
                if progress is not None:
                    progress(f"{kernel}, {model} slave" + (", non-ideal channel" if link else ""))
                d = dispatchers[kernel]
                before = _misses(d)
                t0, c0 = time.perf_counter(), time.process_time()
                _run(kernel, sc, progress)
                out.append({"kernel": kernel, "slave": model, "channel": link,
                            "compiled": _misses(d) > before,
                            "seconds": time.perf_counter() - t0,
                            "cpu_s": time.process_time() - c0})
    return out


def build_package_cache(dest: Path, kernels: Iterable[str] = ("simulate",)) -> Path:
    """Warm ``kernels`` up for every slave model and copy the cache to ``dest/<source
    hash>/`` with its manifest (:func:`smcspo._kernel_cache.package_cache`): what the
    wheel's build runs (``setup.py``), in a process whose user cache is a fresh folder.

    If the user's own cache (``~/.cache/smcspo/numba``, the ``SMCSPO_USER_CACHE`` the
    build passes) already holds this source's kernels, they are copied in first, so that
    a rebuild of an unchanged source loads them instead of compiling again.
    """
    import os
    import shutil

    from smcspo import _kernel_cache

    user = os.environ.get("SMCSPO_USER_CACHE")
    if user:
        seen = Path(user) / _kernel_cache._SOURCE
        if seen.is_dir() and seen.resolve() != _kernel_cache.source_dir().resolve():
            shutil.copytree(seen, _kernel_cache.source_dir(), dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns(".*"))
    rows = warmup(kernels=kernels, models=SLAVE_MODELS)
    for r in rows:
        print(f"smcspo: precompiled {r['kernel']} ({r['slave']} slave): "
              + (f"compiled in {r['cpu_s']:.1f} s of CPU" if r["compiled"]
                 else "from the user's cache"), file=sys.stderr)
    return _kernel_cache.package_cache(dest)


def _main(args: argparse.Namespace) -> int:
    from smcspo import _kernel_cache

    kernels = KERNELS if args.all else tuple(k for k in args.kernels.split(",") if k)
    models = tuple(m for m in args.slave.split(",") if m)

    def say(message: str) -> None:
        print(f"  {message} ...", file=sys.stderr, flush=True)

    print(f"warming up the kernels (cache: {_kernel_cache.cache_dir()}) ...", file=sys.stderr)
    rows = warmup(kernels=kernels, models=models, channel=args.channel, progress=say)
    for r in rows:
        what = (f"compiled in {r['seconds']:.1f} s (CPU {r['cpu_s']:.1f} s)" if r["compiled"]
                else f"in the cache already ({r['seconds']:.1f} s)")
        print(f"  {r['kernel']:8s} {r['slave']:10s} {'channel' if r['channel'] else '':7s} {what}",
              file=sys.stderr)
    total = sum(r["seconds"] for r in rows)
    print(f"done in {total:.1f} s: the next runs of these load their kernels from the cache",
          file=sys.stderr)
    return 0


def add_cli(sub: argparse._SubParsersAction) -> None:
    from smcspo.cli import examples

    p = sub.add_parser(
        "warmup", help="compile the kernels now, so that the first run does not wait",
        description="Compile the Numba kernels of the given entry points for each slave "
                    "model and store them in the kernel cache, so that the first "
                    "'smcspo simulate' (or sweep, or Python run) after an install loads "
                    "them instead of compiling (each compile takes a minute or more of "
                    "CPU, once per kernel, slave model and version). Runs each entry point "
                    "for two control periods; nothing is written outside the cache.",
        **examples("smcspo warmup                       # what 'smcspo simulate' needs",
                   "smcspo warmup --all                 # every entry point, both slaves",
                   "smcspo warmup --kernels sweep --slave identified"))
    p.add_argument("--kernels", default="simulate",
                   help=f"comma-separated, of: {', '.join(KERNELS)} (default: simulate)")
    p.add_argument("--all", action="store_true", help="every entry point (--kernels "
                   + ",".join(KERNELS) + ")")
    p.add_argument("--slave", default=",".join(SLAVE_MODELS),
                   help=f"slave models, comma-separated, of: {', '.join(SLAVE_MODELS)} "
                        "(default: both)")
    p.add_argument("--channel", action="store_true",
                   help="also the variant of a non-ideal channel (delay, loss, passivity)")
    p.set_defaults(handler=_main)
