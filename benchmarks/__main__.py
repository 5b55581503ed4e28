"""``python -m benchmarks [--horizon S] [--repeats N] [--engines a,b] [--out FILE]``:
smcspo against a plain-Python loop, a NumPy-per-step loop, SciPy ``solve_ivp`` and
python-control, on the paper's scenarios; then the sweep rate beside the single-run rate
(:mod:`benchmarks.sweep_rate`); prints the tables, writes ``results.json``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from benchmarks.suite import RESULTS, format_table, run_all


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    ap.add_argument("--horizon", type=float, default=3.0,
                    help="seconds the slow alternatives simulate (extrapolated per step)")
    ap.add_argument("--repeats", type=int, default=11,
                    help="repeats of smcspo (median; its runs take 0.01-1 s on a shared machine)")
    ap.add_argument("--alt-repeats", type=int, default=3, help="repeats of each alternative")
    ap.add_argument("--engines", default="python,numpy,scipy,control")
    ap.add_argument("--sweep", type=int, nargs=2, default=(400, 4000), metavar=("SHORT", "LONG"),
                    help="runs of the short and the long identified-slave sweep (marginal rate)")
    ap.add_argument("--no-sweep", action="store_true", help="skip the sweep rate")
    ap.add_argument("--out", type=Path, default=RESULTS)
    a = ap.parse_args(argv)
    res = run_all(horizon_s=a.horizon, repeats=a.repeats, alt_repeats=a.alt_repeats,
                  engines=[e for e in a.engines.split(",") if e], out=a.out)
    print(format_table(res))
    if not a.no_sweep:
        import json

        from benchmarks.sweep_rate import measure

        res["sweep"] = measure(short=a.sweep[0], long=a.sweep[1])
        if a.out is not None:
            a.out.write_text(json.dumps(res, indent=2) + "\n")
        width = max(map(len, res["sweep"]))
        for k, v in res["sweep"].items():
            print(f"{k:{width}s} {v:10.4g}")
    print(f"wrote {a.out} ({res['total_s']:.0f} s)", file=sys.stderr)
    bad = [(r["scenario"], n) for r in res["scenarios"] for n, e in r["engines"].items()
           if not e.get("agrees", True)]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
