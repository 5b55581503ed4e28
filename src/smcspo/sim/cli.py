"""``smcspo simulate`` and ``smcspo scenarios``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from smcspo.analysis.plots import FigurePool, add_figure_options
from smcspo.config.cli import add_overrides_option, add_set_option, load_with_overrides
from smcspo.errors import ScenarioError, SmcspoError


def _simulate(args: argparse.Namespace) -> int:
    from smcspo.io import OutputFolder, default_out
    from smcspo.sim.stream import CHUNK_PERIODS, stream_run

    sc = load_with_overrides(args.scenario, args)
    out = Path(args.out) if args.out else default_out("runs", sc.name)
    if args.safety or args.inject:
        from smcspo.runtime.system import run_safety_cli  # the runtime's safety layer, offline

        return run_safety_cli(sc, out, args)
    workers = 0 if args.no_figures else figure_workers()
    with OutputFolder(out) as tmp:  # checked and locked before the run
        periods = round(sc.duration_s * sc.control_rate_hz)
        chunks = f", streamed in chunks of {CHUNK_PERIODS:,} periods" if periods > CHUNK_PERIODS else ""
        print(f"simulating {sc.name!r}: {sc.duration_s:g} s at {sc.control_rate_hz:g} Hz"
              f"{chunks} ...", file=sys.stderr)
        # the figures' processes import Matplotlib while the run goes on (FigurePool)
        with FigurePool(workers) as pool:
            run = stream_run(sc, tmp, csv=args.csv, mcap=args.mcap, figures=not args.no_figures,
                             figure_format=args.figure_format, titles=args.titles,
                             progress=lambda m: print(f"  {m} ...", file=sys.stderr, flush=True),
                             figure_pool=pool)
    s = run.summary
    for joint in ("base", "link2", "end_effector"):
        m = s[joint]
        print(f"  {joint:13s} max |error| {m['max_abs_error_deg']:.3f} deg at "
              f"{m['t_max_abs_error_s']:.2f} s, rms {m['rms_error_deg']:.3f} deg, "
              f"max |tau_e| {m['max_abs_tau_e_Nm']:.1f} N m, "
              f"rms tau_e error {m['rms_tau_e_error_Nm']:.2f} N m")
    print(f"wrote {out}/ ({timing(run)})", file=sys.stderr)
    for line in s["warnings"]:
        print(f"smcspo: warning: {line}", file=sys.stderr)
    if run.divergence is not None:
        print(f"smcspo: error: {run.divergence}; the log up to that point is in {out}",
              file=sys.stderr)
        return 1
    if s["saturated"]:  # finished, but not under control: reported as a diverged run is
        from smcspo.paper import JOINTS

        joints = ", ".join(j for j in JOINTS if s[j]["saturated"])
        print(f"smcspo: error: the slave's command saturated on {joints} (summary.json: "
              f"saturated); the run's log is in {out}", file=sys.stderr)
        return 1
    return 0


def figure_workers() -> int:
    """Processes that draw ``simulate``'s figures (:class:`~smcspo.analysis.plots.FigurePool`):
    ``SMCSPO_FIGURE_WORKERS``, default 2 (at most the machine's idle cores are used); 0
    draws them in the command's process."""
    text = os.environ.get("SMCSPO_FIGURE_WORKERS", "2")
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= 16:
        raise SmcspoError(f"SMCSPO_FIGURE_WORKERS={text!r}: expected a whole number from 0 to 16 "
                          "(0: the figures are drawn in the command's process)")
    return n


def timing(result) -> str:
    """The run's kernel time, and its compile (or cache load) time apart."""
    text = f"kernel {result.wall_time_s:.3f} s"
    if result.compiled:
        text += f"; compile {result.compile_time_s:.1f} s, first run only"
    elif result.compile_time_s >= 0.05:
        text += f"; kernels loaded from the cache in {result.compile_time_s:.1f} s"
    return text


def _scenarios(args: argparse.Namespace) -> int:
    from smcspo.config import list_builtin, load_scenario

    for name in list_builtin():
        try:
            desc = load_scenario(name).description
        except ScenarioError as exc:  # a broken built-in is a bug worth seeing
            desc = f"(invalid: {exc})"
        print(f"{name:40s} {desc}")
    return 0


def add_cli(sub) -> None:
    from smcspo.cli import examples

    p = sub.add_parser("simulate", help="simulate a scenario file or built-in scenario",
                       description="Simulate a scenario and write log, summary and figures.",
                       **examples(
                           "smcspo simulate paper/end-effector-contact   # -> runs/paper_end-effector-contact/",
                           "smcspo simulate my.toml --out runs/x --csv --set mismatch.slave_inertia=1.5",
                           "smcspo simulate paper/link2-contact --mcap --format svg   # + log.mcap, SVG figures",
                           "smcspo simulate paper/end-effector --overrides tune/smcspo-identified/best.toml",
                           "smcspo simulate examples/free-motion --set duration_s=5 "
                           "--set 'slave.model=\"hydraulic\"'"))
    p.add_argument("scenario", help="a scenario .toml file or a built-in name (see 'smcspo scenarios')")
    p.add_argument("--out", help="output folder (default runs/<name>, the name's letters, digits, '-', '_' and '.')")
    p.add_argument("--csv", action="store_true", help="also write log.csv")
    p.add_argument("--mcap", action="store_true",
                   help="also write log.mcap (Foxglove, Lichtblick; needs smcspo[mcap])")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--safety", action="store_true",
                   help="run under the real-time runtime's safety layer, in simulated time "
                        "(state machine, watchdogs, limits, signed packets; + events.jsonl)")
    p.add_argument("--inject", action="append", default=[], metavar="FAULT@T",
                   help="a fault at T seconds, under --safety (implied): link-cut, nan-measurement, "
                        "loss-burst:D, ... (docs/safety.md)")
    add_figure_options(p)
    add_set_option(p)
    add_overrides_option(p)
    p.set_defaults(handler=_simulate)
    q = sub.add_parser("scenarios", help="list the built-in scenarios",
                       description="List the built-in scenarios, each with its description. "
                                   "Any of the names runs with 'smcspo simulate NAME'; "
                                   "'smcspo scenario show NAME' prints its every field and "
                                   "'smcspo scenario new --from NAME FILE' copies it to edit.",
                       **examples("smcspo scenarios"))
    q.set_defaults(handler=_scenarios)
