"""Sweep rate beside the single-run rate: 30 s runs of ``paper/end-effector`` with
mismatch draws on the identified slave, and 30 s runs on the hydraulic slave with drawn
cylinder friction.

``python -m benchmarks.sweep_rate [--short 400] [--long 4000] [--repeats 3]
[--hydraulic-short 40] [--hydraulic-long 200] [--cpu-runs 100] [--out FILE]``

Three figures per slave model, each a median of repeats:

- ``single``: runs/s of ``simulate(...)`` then ``.summary()``, one after the other in
  this process (the path a user's loop takes), and its CPU time per run;
- ``sweep_cpu_ms``: CPU time (``time.process_time``) per run of a sweep's chunk in this
  process (:func:`smcspo.sweep.worker.run_chunk`, what a worker does): on a shared
  machine the least noisy figure;
- ``sweep_marginal``: runs/s on all cores, the marginal rate between a short and a long
  sweep, ``(long - short) / (wall_long - wall_short)``: pool start-up cancels out.

Only public entry points are used (``Sweep``, ``run_chunk``, ``simulate``), so that
:mod:`benchmarks.compare_revisions` loads this file for any revision's tree.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

#: The identified-slave sweep of the issue: the slave's inertia and damping mismatch.
IDENTIFIED = {"base": "paper/end-effector", "seed": 0, "vary": {
    "mismatch.slave_inertia": {"dist": "uniform", "low": 0.8, "high": 1.25},
    "mismatch.slave_damping": {"dist": "log-uniform", "low": 0.8, "high": 1.25}}}
#: The hydraulic-slave sweep: the same motion on the physical model (no identified
#: mismatch there), the cylinders' viscous friction drawn.
HYDRAULIC = {"base": "paper/end-effector", "seed": 0,
             "set": {"slave.model": "hydraulic", "mismatch.slave_inertia": 1.0,
                     "mismatch.slave_damping": 1.0},
             "vary": {"hydraulic.cylinder.viscous_friction_Ns_per_m": {
                 "dist": "uniform", "low": 1000.0, "high": 4000.0}}}


def single_rate(spec: dict, repeats: int) -> tuple[float, float]:
    """``(runs/s, CPU ms a run)`` of ``simulate(...).summary()`` of the base with the
    sweep's ``[set]``, medians of ``repeats``."""
    from smcspo import load_scenario, simulate

    sc = load_scenario(spec["base"], overrides=spec.get("set"))
    simulate(sc).summary()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        simulate(sc).summary()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return 1.0 / statistics.median(wall), statistics.median(cpu) * 1e3


def sweep_cpu_ms(spec: dict, runs: int, repeats: int) -> float:
    """CPU ms per run of one worker's chunk of ``runs`` runs in this process (the base
    loaded and the kernels warm first), median of ``repeats``."""
    from smcspo.sweep import Sweep
    from smcspo.sweep.worker import run_chunk

    sw = Sweep(dict(spec, runs=runs), workers=1)
    items = list(sw.spec.iter_runs())
    args = (sw.base.raw, sw.base.source_file, str(Path(sw.base.source_file).parent),
            dict(sw.spec.fixed))
    run_chunk(*args, items[:8])  # enough runs for a batch of lanes (smcspo.sim.lanes)
    per = []
    for _ in range(repeats):
        c0 = time.process_time()
        run_chunk(*args, items)
        per.append((time.process_time() - c0) / len(items))
    return statistics.median(per) * 1e3


def sweep_marginal(spec: dict, short: int, long: int, repeats: int) -> float:
    """Runs/s on all cores between a ``short`` and a ``long`` sweep, median of
    ``repeats`` pairs. A pair whose long sweep took no longer than its short one gives
    no rate (said on stderr: something else, a compile or the machine's load, took the
    short one's time); NaN if no pair gives one."""
    from smcspo.sweep import Sweep

    rates = []
    for _ in range(repeats):
        wall = {}
        for n in (short, long):
            t0 = time.perf_counter()
            Sweep(dict(spec, runs=n)).run()
            wall[n] = time.perf_counter() - t0
        if wall[long] <= wall[short]:
            print(f"sweep_marginal: the {long}-run sweep took {wall[long]:.2f} s, no longer "
                  f"than the {short}-run one ({wall[short]:.2f} s): no rate from this pair",
                  file=sys.stderr)
            continue
        rates.append((long - short) / (wall[long] - wall[short]))
    return statistics.median(rates) if rates else math.nan


def measure(*, short: int = 400, long: int = 4000, hydraulic_short: int = 40,
            hydraulic_long: int = 200, cpu_runs: int = 100, repeats: int = 3,
            marginal: bool = True) -> dict[str, float]:
    """Every figure, by row label (the form :mod:`benchmarks.compare_revisions` prints)."""
    out: dict[str, float] = {}
    for label, spec, a, b, n in (
            ("identified 30 s", IDENTIFIED, short, long, cpu_runs),
            ("hydraulic 30 s", HYDRAULIC, hydraulic_short, hydraulic_long,
             max(4, cpu_runs // 10))):
        print(f"sweep rate: {label} ...", file=sys.stderr)
        rate, cpu = single_rate(spec, repeats)
        out[f"{label}: single run, runs/s"] = rate
        out[f"{label}: single run, CPU ms"] = cpu
        out[f"{label}: sweep, CPU ms a run"] = sweep_cpu_ms(spec, n, repeats)
        if marginal:
            out[f"{label}: sweep, runs/s (marginal, all cores)"] = sweep_marginal(
                spec, a, b, repeats)
    return out


def print_rows(rows: dict[str, float], out: Path | None = None) -> None:
    """One line a row: the label padded to the longest, the figure to 4 digits; and the
    rows as JSON to ``out`` when given."""
    width = max(map(len, rows))
    for k, v in rows.items():
        print(f"{k:{width}s} {v:10.4g}")
    if out is not None:
        out.write_text(json.dumps(rows, indent=2) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.sweep_rate",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--short", type=int, default=400)
    ap.add_argument("--long", type=int, default=4000)
    ap.add_argument("--hydraulic-short", type=int, default=40)
    ap.add_argument("--hydraulic-long", type=int, default=200)
    ap.add_argument("--cpu-runs", type=int, default=100,
                    help="runs of the in-process chunk (a tenth of them on the hydraulic slave)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-marginal", action="store_true", help="skip the all-core sweeps")
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    rows = measure(short=a.short, long=a.long, hydraulic_short=a.hydraulic_short,
                   hydraulic_long=a.hydraulic_long, cpu_runs=a.cpu_runs, repeats=a.repeats,
                   marginal=not a.no_marginal)
    print_rows(rows, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
