"""Two source trees of smcspo side by side, in one run: every smcspo row of the benchmark
(offline runs and ``Stepper.step()``, identified and hydraulic) and the sweep rate.

``python -m benchmarks.compare_revisions OLD NEW [--rounds 3] [--out FILE]``

``OLD`` and ``NEW`` are checkouts of the repository (e.g. ``git worktree add /tmp/old
REV``). Each round runs the benchmark of ``OLD`` then of ``NEW``, each in a fresh
process with that tree's own ``benchmarks`` and ``src`` on the path, so that a noisy
machine affects both alike; the table gives the median over the rounds and the ratio
NEW / OLD (below 1: NEW is faster, except for the rates in runs/s). The sweep rows are
:mod:`benchmarks.sweep_rate`'s: single-run rate, CPU time per sweep run, and the
marginal rate between a short and a long sweep of the same spec on all cores (pool
start-up cancels out).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
from pathlib import Path

#: What one tree's process measures; prints one JSON object. The sweep rows come from
#: this tree's :mod:`benchmarks.sweep_rate`, loaded by path (an older tree may not have
#: it; it uses only public entry points).
PROBE = r"""
import importlib.util, json, sys
repeats, short, long, sweep_only, path = sys.argv[1:6]
out = {}
if sweep_only != "1":
    from benchmarks.suite import bench_scenario, scenarios
    for label, sc in scenarios():
        row = bench_scenario(label, sc, horizon_s=3.0, repeats=int(repeats), alt_repeats=1,
                             engines=[])
        out[label + ": wall s"] = row["engines"]["smcspo"]["wall_s"]
        out[label + ": Stepper us"] = row["stepper_us_per_step"]
spec = importlib.util.spec_from_file_location("sweep_rate", path)
sweep_rate = importlib.util.module_from_spec(spec)
spec.loader.exec_module(sweep_rate)
out.update(sweep_rate.measure(short=int(short), long=int(long), repeats=1))
print(json.dumps(out))
"""
SWEEP_RATE = Path(__file__).resolve().parent / "sweep_rate.py"


def measure(tree: Path, repeats: int, short: int, long: int,
            sweep_only: bool = False) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=f"{tree / 'src'}{os.pathsep}{tree}")
    res = subprocess.run([sys.executable, "-c", PROBE, str(repeats), str(short), str(long),
                          "1" if sweep_only else "0", str(SWEEP_RATE)],
                         cwd=tree, env=env, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.compare_revisions",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=11, help="repeats of each run (median)")
    ap.add_argument("--sweep", type=int, nargs=2, default=(400, 4000), metavar=("SHORT", "LONG"),
                    help="runs of the short and the long identified-slave sweep")
    ap.add_argument("--sweep-only", action="store_true",
                    help="only the sweep rows (benchmarks.sweep_rate), not the kernels'")
    ap.add_argument("--out", type=Path, help="write the medians and ratios as JSON")
    a = ap.parse_args(argv)
    runs: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    for r in range(a.rounds):
        for side in ("old", "new"):
            print(f"round {r + 1}/{a.rounds}: {side} ({getattr(a, side)})", file=sys.stderr)
            runs[side].append(measure(getattr(a, side).resolve(), a.repeats, *a.sweep,
                                      sweep_only=a.sweep_only))
    rows = {}
    for key in runs["old"][0]:
        old, new = (_median([m[key] for m in runs[side]]) for side in ("old", "new"))
        rows[key] = {"old": old, "new": new, "new_over_old": new / old}
    width = max(map(len, rows))
    print(f"{'row':{width}s} {'old':>10s} {'new':>10s} {'new/old':>8s}")
    for key, v in rows.items():
        print(f"{key:{width}s} {v['old']:10.4g} {v['new']:10.4g} {v['new_over_old']:8.3f}")
    if a.out is not None:
        a.out.write_text(json.dumps({"rounds": a.rounds, "rows": rows}, indent=2) + "\n")
    return 0


def _median(values: list[float]) -> float:
    """The median of a row's finite values over the rounds (a sweep pair that gave no
    rate is NaN, :func:`benchmarks.sweep_rate.sweep_marginal`); NaN if none is."""
    finite = [v for v in values if math.isfinite(v)]
    return statistics.median(finite) if finite else math.nan


if __name__ == "__main__":
    sys.exit(main())
