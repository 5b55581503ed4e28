"""``python -m benchmarks [--horizon S] [--repeats N] [--engines a,b] [--out FILE]``:
smcspo against a plain-Python loop, a NumPy-per-step loop, SciPy ``solve_ivp`` and
python-control, on the paper's scenarios; then the sweep rate beside the single-run
rate (:mod:`benchmarks.sweep_rate`) and where a hydraulic sweep run's time goes
(:mod:`benchmarks.hydraulic_budget`; ``--no-sweep`` skips both); prints the tables and writes the results as
JSON to ``--out``, by default a fresh file ``benchmark-results-<UTC time>.json`` in the
current folder (the tracked ``benchmarks/results.json`` only when given as ``--out``).
``--cold-start N`` adds the first run in a fresh kernel cache against the warm run
(:mod:`benchmarks.cold_start`, also runnable alone: ``python -m benchmarks.cold_start``).

Run it from the repository's root (``python -m benchmarks``) or, from any folder, as
``python PATH/TO/REPO/benchmarks``. The python-control engine needs the ``bench`` extra
(``pip install ".[bench]"``, python-control); without it that engine is skipped, saying
so. Progress goes to stderr, one line per measurement with the elapsed time.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a folder: python PATH/TO/REPO/benchmarks
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    __package__ = "benchmarks"

from benchmarks.suite import format_table, run_all  # noqa: E402
from benchmarks.engines import ENGINES  # noqa: E402


def default_out() -> Path:
    """A file that does not exist yet, in the current folder."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    out = Path(f"benchmark-results-{stamp}.json")
    n = 1
    while out.exists():
        n += 1
        out = Path(f"benchmark-results-{stamp}-{n}.json")
    return out


def available_engines(names: list[str]) -> tuple[list[str], list[str]]:
    """(engines that can run, notes on those that cannot): python-control is an extra."""
    ok, notes = [], []
    for name in names:
        if name not in ENGINES:
            raise SystemExit(f"--engines: unknown engine {name!r}; known: {', '.join(ENGINES)}")
        if name == "control":
            try:
                import control  # noqa: F401
            except ImportError:
                notes.append("engine 'control' skipped: python-control is not installed "
                             "(the bench extra: pip install \"smcspo[bench]\" or \".[bench]\")")
                continue
        ok.append(name)
    return ok, notes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--horizon", type=float, default=3.0,
                    help="seconds the slow alternatives simulate (extrapolated per step)")
    ap.add_argument("--repeats", type=int, default=11,
                    help="repeats of smcspo (median; its runs take 0.01-1 s on a shared machine)")
    ap.add_argument("--alt-repeats", type=int, default=3, help="repeats of each alternative")
    ap.add_argument("--engines", default="python,numpy,scipy,control",
                    help=f"comma-separated, of: {', '.join(ENGINES)}")
    ap.add_argument("--out", type=Path, default=None,
                    help="results file (default: a fresh benchmark-results-<UTC time>.json "
                         "here; give benchmarks/results.json to update the tracked one)")
    ap.add_argument("--sweep", type=int, nargs=2, default=(400, 4000), metavar=("SHORT", "LONG"),
                    help="runs of the short and the long identified-slave sweep (marginal rate)")
    ap.add_argument("--no-sweep", action="store_true", help="skip the sweep rate and the hydraulic budget")
    ap.add_argument("--cold-start", type=int, default=0, metavar="REPEATS",
                    help="also time a first simulate in a fresh kernel cache against the "
                         "warm run, REPEATS times (benchmarks.cold_start; minutes each)")
    a = ap.parse_args(argv)
    out = a.out if a.out is not None else default_out()
    engines, notes = available_engines([e for e in a.engines.split(",") if e])
    for note in notes:
        print(note, file=sys.stderr)
    res = run_all(horizon_s=a.horizon, repeats=a.repeats, alt_repeats=a.alt_repeats,
                  engines=engines, out=out, progress=True, notes=notes)
    print(format_table(res))
    if not a.no_sweep:
        import json

        from benchmarks.sweep_rate import measure, print_rows

        res["sweep"] = measure(short=a.sweep[0], long=a.sweep[1])
        out.write_text(json.dumps(res, indent=2) + "\n")
        print_rows(res["sweep"])
        from benchmarks import hydraulic_budget

        res["hydraulic_budget"] = hydraulic_budget.measure(progress=True)
        out.write_text(json.dumps(res, indent=2) + "\n")
        print_rows(res["hydraulic_budget"])
    if a.cold_start > 0:
        import json

        from benchmarks import cold_start

        res["cold_start"] = cold_start.measure(repeats=a.cold_start, progress=True)
        out.write_text(json.dumps(res, indent=2) + "\n")
        print(cold_start.format_table(res["cold_start"]))
    print(f"wrote {out} ({res['total_s']:.0f} s)", file=sys.stderr)
    bad = [(r["scenario"], n) for r in res["scenarios"] for n, e in r["engines"].items()
           if not e.get("agrees", True)]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
