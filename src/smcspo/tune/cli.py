"""``smcspo tune SPEC.toml [--out DIR] [--workers N] [--scheduler ADDRESS]`` and
``smcspo tunings`` (the built-in specs)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _tune(args: argparse.Namespace) -> int:
    from smcspo.io import default_out
    from smcspo.tune.run import Tuner, print_progress
    from smcspo.tune.spec import load_spec

    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else default_out("tune", spec.name)
    tuner = Tuner(spec, out=out, workers=args.workers, scheduler=args.scheduler,
                  restart=args.restart, progress=None if args.quiet else print_progress)
    if tuner.workers_asked is not None and not args.scheduler:
        print(f"smcspo: warning: --workers {tuner.workers_asked} is more than this machine's "
              f"{tuner.workers} cores; using {tuner.workers}", file=sys.stderr)
    where = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{tuner.workers} worker(s)"
    print(f"tune {spec.name!r}: {spec.trials} trials x {len(spec.scenarios)} scenario(s) x "
          f"{spec.draws} draws on {where} -> {out}/", file=sys.stderr)
    s = tuner.run()
    own = s["default_objective"]
    if s["best"] is None:
        print(f"no feasible trial in {s['trials']}; objective with the scenarios' own values "
              f"{own:.4g}; wrote {out}/summary.json, trials.parquet, report.md", file=sys.stderr)
        return 1
    print(f"best objective {s['best_objective']:.4g} (trial {s['best_trial']}, tuned) against "
          f"{own:.4g} with the scenarios' own values; {s['feasible_trials']}/{s['trials']} "
          f"trials feasible", file=sys.stderr)
    for k, v in s["best"].items():
        print(f"  {k:40s} {v:.5g}  (scenario's own: {s['defaults'][k]})")
    print(f"wrote {out}/best.toml, trials.parquet, summary.json, report.md, report.html, figures/",
          file=sys.stderr)
    return 0


def _tunings(args: argparse.Namespace) -> int:
    from smcspo.tune.spec import list_builtin_specs, load_spec

    for name in list_builtin_specs():
        spec = load_spec(name)
        print(f"{name:24s} {spec.trials:5d} trials x {len(spec.scenarios)} scenarios x "
              f"{spec.draws} draws  {spec.description}")
    return 0


def add_cli(sub) -> None:
    from smcspo.cli import examples

    p = sub.add_parser(
        "tune", help="tune gains against an objective over mismatch draws (Optuna)",
        description="Search the spec's fields for the lowest objective over its scenarios and "
                    "mismatch draws (Optuna TPE; needs smcspo[tune]). Writes DIR/best.toml "
                    "(overrides for --overrides), trials.parquet, summary.json, figures/, "
                    "report.md and report.html. Run the same command again to resume an "
                    "interrupted tuning, or with a bigger 'trials' to go on.",
        **examples("smcspo tune smcspo-identified            # a built-in spec (see smcspo tunings)",
                   "smcspo tune my-spec.toml --out tune/mine --workers 2",
                   "smcspo simulate paper/end-effector --overrides tune/mine/best.toml"))
    p.add_argument("spec", help="a tuning spec .toml file or a built-in spec (see 'smcspo tunings')")
    p.add_argument("--out", help="output folder (default tune/<name>)")
    p.add_argument("--workers", type=int, help="trials scored at once on local processes "
                                               "(default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="score the trials on a Dask cluster, e.g. tcp://host:8786 (needs smcspo[dask])")
    p.add_argument("--quiet", action="store_true", help="no line per trial")
    p.add_argument("--restart", action="store_true",
                   help="start afresh: remove the trials an earlier tuning left in the folder")
    p.set_defaults(handler=_tune)
    q = sub.add_parser("tunings", help="list the built-in tuning specs",
                       description="List the built-in tuning specs. Run one with "
                                   "'smcspo tune NAME'.", **examples("smcspo tunings"))
    q.set_defaults(handler=_tunings)
