"""``smcspo sweep SWEEP.toml [--out DIR] [--workers N] [--scheduler ADDRESS]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _sweep(args: argparse.Namespace) -> int:
    from smcspo.io import default_out
    from smcspo.sweep.run import Sweep
    from smcspo.sweep.spec import load_spec

    spec = load_spec(args.sweep)
    if args.overrides:
        spec = with_overrides(spec, args.overrides)
    out = Path(args.out) if args.out else default_out("sweeps", spec.name)
    sw = Sweep(spec, out=out, workers=args.workers, scheduler=args.scheduler,
               restart=args.restart, figure_format=args.figure_format, titles=args.titles,
               progress=not args.quiet)
    if sw.workers_asked is not None and not args.scheduler:
        print(f"smcspo: warning: --workers {sw.workers_asked} is more than this machine's "
              f"{sw.workers} cores; using {sw.workers}", file=sys.stderr)
    where = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{sw.workers} worker(s)"
    print(f"sweep {spec.name!r}: {spec.n_runs} runs of {spec.base!r} on {where} -> {out}/",
          file=sys.stderr)
    table = sw.run()
    s = sw.stats
    rate = f", {s['runs_per_s']:.1f} runs/s" if s.get("runs_per_s") else ""
    n_div = int(table["diverged"].sum())
    print(f"{len(table)} runs ({s['runs_done_now']} now, {s['wall_time_s']:.1f} s{rate}); "
          f"{n_div} diverged; wrote {out}/runs.parquet, summary.json, figures/", file=sys.stderr)
    for line in breakdown_lines(table, spec):
        print(line, file=sys.stderr)
    return 0


def with_overrides(spec, path: str):
    """``spec`` with the override file ``path`` (``--overrides``) applied to every run: its
    keys join ``[set]`` and win over it; a key the sweep varies is refused."""
    import dataclasses

    from smcspo.config.cli import load_overrides
    from smcspo.errors import ScenarioError

    ov = load_overrides(path)
    both = sorted(set(ov) & set(spec.vary))
    if both:
        raise ScenarioError(path, both[0], f"the sweep {spec.file} varies this key ([vary]); "
                                           "an override file cannot fix it too")
    return dataclasses.replace(spec, fixed={**spec.fixed, **ov})


def breakdown_lines(table, spec) -> list[str]:
    """The end-of-sweep summary per value of each categorical field (e.g.
    ``controller.kind``): runs, finished, diverged, and the worst of the key metrics."""
    from smcspo.sweep.report import breakdown, categorical_fields

    lines = []
    for field in categorical_fields(spec, table):
        lines.append(f"by {field}:")
        for r in breakdown(table, spec, field):
            worst = ", ".join(f"{m} worst {v:.4g}" for m, v in r["worst"].items())
            lines.append(f"  {str(r['value']):16s} {r['n_runs']:6d} runs, {r['n_ok']:6d} ok, "
                         f"{r['n_diverged']:6d} diverged ({100 * r['diverged_fraction']:.1f} %)"
                         + (f"; {worst}" if worst else ""))
    return lines


def _sweeps(args: argparse.Namespace) -> int:
    from smcspo.sweep.spec import list_builtin_sweeps, load_spec

    for name in list_builtin_sweeps():
        spec = load_spec(name)
        print(f"{name:32s} {spec.n_runs:6d} runs  {spec.description}")
    return 0


def add_cli(sub) -> None:
    p = sub.add_parser("sweep", help="run a parameter sweep (grid or Monte Carlo)",
                       description="Run every run of a sweep file; rows go to DIR/runs.parquet "
                                   "as they finish, then DIR/summary.json and DIR/figures/. "
                                   "Run the same command again to resume an interrupted sweep.")
    p.add_argument("sweep", help="a sweep .toml file or a built-in sweep (see 'smcspo sweeps')")
    p.add_argument("--out", help="output folder (default sweeps/<name>, the name's letters, digits, '-', '_' and '.')")
    p.add_argument("--workers", type=int, help="local worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask cluster, e.g. tcp://host:8786 (needs smcspo[dask])")
    from smcspo.config.cli import add_overrides_option

    add_overrides_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--restart", action="store_true",
                   help="start afresh: remove the rows an earlier sweep left in the folder")
    from smcspo.analysis.plots import add_figure_options

    add_figure_options(p)
    p.set_defaults(handler=_sweep)
    q = sub.add_parser("sweeps", help="list the built-in example sweeps")
    q.set_defaults(handler=_sweeps)
