"""``smcspo reproduce``: the paper's Section 6, Table 4 and Figures 10-23 in one command.

Pipeline, in order:

1. run the six experiments, the PID baseline of Fig. 10 and the diagnostics
   (:mod:`smcspo.experiments.plan`, :mod:`smcspo.experiments.probe`);
2. compute every number of the report (:mod:`smcspo.experiments.metrics`), including the
   Table 3 gain finding (:func:`smcspo.gains.check_table3`) and the departures from the
   printed paper (:data:`smcspo.paper.DEPARTURES`);
3. draw ``fig10.png`` .. ``fig23.png`` (:mod:`smcspo.experiments.figures`), and each
   also as ``.svg`` or ``.pdf`` when asked (the report embeds the PNGs);
4. write ``table4.csv``, ``perturbation.csv``, ``pid_comparison.csv``, ``summary.json``,
   ``report.md`` and ``report.html`` (:mod:`smcspo.experiments.report`).

Every run is made on one slave model, chosen by name from
:data:`smcspo.experiments.plan.SLAVE_MODELS` (a set of scenario overrides applied to every
run, before the run's own overrides).

References
----------
Electronics 2018, "Estimated Reaction Force-Based Bilateral Control between 3DOF
Master and Hydraulic Slave Manipulators for Dismantlement", Section 6, Tables 3-4,
eq. 49-50.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Callable

from smcspo.analysis.plots import add_figure_options, check_format
from smcspo.experiments.figures import make_figures
from smcspo.experiments.metrics import numbers
from smcspo.experiments.plan import (
    EXPECTED_DIVERGENCE,
    SLAVE_MODELS,
    run_experiments,
    slave_overrides,
)
from smcspo.experiments.probe import Probe
from smcspo.experiments.report import report_html, report_markdown
from smcspo.io import OutputFolder, write_figure, write_json, write_table, write_text

__all__ = ["add_cli", "reproduce"]


def reproduce(out: str | Path = "results", *, slave: str = "identified",
              figure_format: str = "png", titles: bool = True,
              overrides: dict[str, Any] | None = None, overrides_file: str | None = None,
              progress: Callable[[str], None] = print) -> dict[str, Any]:
    """Run everything on the slave model ``slave`` (:data:`SLAVE_MODELS`) and write the
    report into ``out``; returns ``summary.json``'s content.

    The figures are PNG, and also ``figure_format`` (``"svg"`` or ``"pdf"``,
    :data:`smcspo.analysis.plots.FORMATS`) when it is not ``"png"``; ``titles=False``
    draws them without their captions as titles (the report gives the captions).
    ``overrides`` (dotted keys; ``overrides_file`` the file they came from, for the
    report) apply to every run: the report then says, at its top, that it is made with
    those values (e.g. tuned gains) and not the paper's.

    ``out`` is written as a whole (:class:`smcspo.io.OutputFolder`): it is checked and
    locked before the first run, and holds either the complete new report or, after a
    failure or an interrupt, the previous one untouched."""
    slave_overrides(slave)  # refuse an unknown model or format before running anything
    check_format(figure_format)
    t0 = time.perf_counter()
    out = Path(out)
    with OutputFolder(out) as tmp:  # checked and locked before the runs, swapped in whole
        num = _write_report(tmp, slave, progress, t0, figure_format, titles, overrides or {},
                            overrides_file)
    progress(f"wrote {out}/ ({num['wall_time_s']:.1f} s)")
    return num


def _write_report(tmp: Path, slave: str, progress: Callable[[str], None],
                  t0: float, figure_format: str = "png", titles: bool = True,
                  overrides: dict[str, Any] | None = None,
                  overrides_file: str | None = None) -> dict[str, Any]:
    """Run everything and write the report's files into ``tmp`` (the output folder's
    hidden sibling, :class:`smcspo.io.OutputFolder`)."""
    import pandas as pd

    extra = {"overrides": overrides} if overrides else {}
    runs = run_experiments(progress, slave=slave, **extra)
    diverged = [k for k, r in runs.items() if k not in EXPECTED_DIVERGENCE
                and (r.diverged if isinstance(r, Probe) else r.divergence is not None)]
    num = numbers(runs, slave=slave)
    if overrides:
        num["overrides"] = {"file": overrides_file, "values": dict(overrides)}
    num["diverged_runs"] = diverged
    progress("[5/5] figures and report")
    images: dict[str, bytes] = {}
    for stem, fig in make_figures(runs, titles=titles).items():
        path = write_figure(tmp / f"{stem}.png", fig, also=(figure_format,))
        images[f"{stem}.png"] = path.read_bytes()
    write_table(tmp / "table4.csv", pd.DataFrame(num["table4"])[
        ["joint", "paper_max_error_deg", "sim_max_error_deg",
         "paper_max_trajectory_deg", "sim_max_trajectory_deg"]])
    write_table(tmp / "perturbation.csv",
                pd.DataFrame([{k: v for k, v in r.items() if k != "episodes"} for r in num["perturbation"]]))
    write_table(tmp / "pid_comparison.csv", pd.DataFrame(num["pid_comparison"]["rows"]))
    wall = time.perf_counter() - t0
    num["wall_time_s"] = round(wall, 2)
    md = report_markdown(num, wall)
    write_text(tmp / "report.md", md)
    write_text(tmp / "report.html", report_html(md, images))
    write_json(tmp / "summary.json", num)
    return num


def _cli(args: argparse.Namespace) -> int:
    from smcspo.config.cli import cli_overrides

    num = reproduce(args.out, slave=args.slave, figure_format=args.figure_format,
                    titles=args.titles, overrides=cli_overrides(args),
                    overrides_file=args.overrides,
                    progress=lambda s: print(s, file=sys.stderr, flush=True))
    for r in num["table4"]:
        print(f"{r['joint']:13s} max error {r['sim_max_error_deg']:.3f} deg "
              f"(paper {r['paper_max_error_deg']}), max trajectory "
              f"{r['sim_max_trajectory_deg']:.1f} deg (paper {r['paper_max_trajectory_deg']:g})")
    return 0


def add_cli(sub) -> None:
    """Register ``smcspo reproduce [--out DIR] [--slave MODEL]``."""
    from smcspo.cli import examples

    p = sub.add_parser("reproduce", help="run the paper's experiments and write the report",
                       description="Run the paper's six experiments and the PID comparison; "
                                   "write figures, Table 4, summary.json and report.md/.html.",
                       **examples("smcspo reproduce --out results/",
                                  "smcspo reproduce --slave hydraulic --out results-hydraulic/",
                                  "smcspo reproduce --format pdf --no-titles   # figures for a paper"))
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--slave", default="identified", choices=sorted(SLAVE_MODELS),
                   help="slave plant model every run uses (default identified: Table 2, eq. 48)")
    add_figure_options(p)
    from smcspo.config.cli import add_overrides_option

    add_overrides_option(p)
    p.set_defaults(handler=_cli)
