"""``smcspo compare``: SMCSPO against the alternatives on the same plant and the same runs.

Each method is a set of scenario overrides of the paper's experiments (:data:`METHODS`):
the reaction-torque observer of both stations (``[estimator.*]``), the architecture
(``impedance.architecture``) and the slave controller. Pipeline, in order:

1. the paper's six experiments (:data:`smcspo.experiments.plan.EXPERIMENTS`, their
   contact runs among them) for every method, and on the identified slave a mismatch
   sweep of the slave's inertia on the 2nd-link contact run, all on the sweep engine's
   workers (:func:`smcspo.sweep.worker.run_one`, on all cores);
2. ``compare.csv``: one row per method and joint (:data:`COLUMNS`);
3. figures: the transmitted impedance against the environment's over frequency
   (:func:`transparency_figure`) and the robustness sweep (:func:`robustness_figure`);
4. ``report.md`` and ``report.html`` (:func:`smcspo.experiments.report.report_html`).

Fairness rule
-------------
Every observer is placed at the pole location of the SPO's linear part it replaces, and
every controller by the same bandwidth:

- the SPO's error polynomial inside its boundary layer is ``p^3 + a p^2 + b p +
  alpha3^2 b`` (``a = k1/eps0``, ``b = k2/eps0``, :mod:`smcspo.gains`), placed at
  ``(p + lambda_d)^3`` by eq. 31-32; its *matched bandwidth* is the cube root of the
  constant term, ``lambda = (alpha3^2 k2/eps0)^(1/3)`` (:func:`matched_bandwidth`,
  exactly ``lambda_d`` for a designed SPO and the poles' geometric mean otherwise);
- the ESO's ``w_o = lambda``: Gao's gains then give the SPO's own polynomial
  (:mod:`smcspo.control.eso`), the same poles;
- the DOB's and the torque sensor filter's single pole at ``-lambda``;
- the slave controllers at one closed-loop bandwidth, the sliding surface's ``c`` of
  the scenario (Table 3: ``c = lambda_d = 13``): the PID's bandwidth is ``c`` (as
  :data:`smcspo.experiments.plan.PID_BANDWIDTH` in the reproduction);
- the position-position coupling's double pole at ``-lambda`` of the master SPO on the
  target inertia (``K_c = J_d lambda^2``, ``B_c = 2 J_d lambda``).

Not here yet
------------
``delay_max_s`` (the largest one-way delay at which a method stays stable in hard
contact) is a column of ``compare.csv`` that stays NaN, "not run", until the channel's
delay bisection exists: :func:`delay_columns` is the one function to fill it (and
:func:`delay_figures` the one to add the delay-axis figures). Lawrence's 4-channel
architecture is not built.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from smcspo.config import Scenario, load_scenario
from smcspo.errors import ScenarioError
from smcspo.experiments.plan import (
    CONTACT, EXPERIMENTS, FREE_MOTION, SCENARIO, SLAVE_MODELS, slave_overrides,
)
from smcspo.io import OutputFolder, write_figure, write_table, write_text
from smcspo.paper import JOINTS

__all__ = ["COLUMNS", "METHODS", "Method", "add_cli", "compare", "delay_columns",
           "matched_bandwidth", "method_overrides"]

#: The columns of ``compare.csv``, in order: one row per method and joint.
COLUMNS = ("method", "observer", "architecture", "joint", "max_abs_error_deg",
           "rms_tau_e_error_contact_pct", "transparency_rms_error_pct",
           "free_tau_e_hat_max_Nm", "delay_max_s")

#: Noise of the torque sensors of the ``sensor`` method [N m rms, every joint]: a
#: strain-gauge joint torque sensor of about 2 kN m range at 0.05 % of it (an assumed
#: figure: the paper's machine has no torque sensor).
SENSOR_NOISE_NM = 1.0

#: Slave inertia ratios (true/model) of the robustness sweep, on :data:`ROBUST_RUN`.
ROBUST_INERTIA = (0.5, 0.8, 1.0, 1.2, 1.5, 2.0, 3.0)
#: The experiment the robustness sweep varies (the 2nd link pressed on a hard object).
ROBUST_RUN = "exp4"


@dataclass(frozen=True)
class Method:
    """One scheme compared: its observer (``[estimator.*] kind`` of both stations), the
    architecture (``impedance.architecture``), the slave controller, and the paper it
    comes from."""

    key: str
    observer: str
    architecture: str
    controller: str
    source: str


METHODS: tuple[Method, ...] = (
    Method("smcspo", "spo", "position-force", "smcspo",
           "Electronics 2018, \"Estimated Reaction Force-Based Bilateral Control between 3DOF "
           "Master and Hydraulic Slave Manipulators for Dismantlement\" (SMCSPO; Moura, Elmali "
           "& Olgac 1997 for the SPO)"),
    Method("smcspo-dob", "dob", "position-force", "smcspo",
           "Ohnishi, Shibata & Murakami 1996, \"Motion control for advanced mechatronics\" "
           "(disturbance observer); Murakami, Yu & Ohnishi 1993 (reaction force observer)"),
    Method("smcspo-eso", "eso", "position-force", "smcspo",
           "Gao 2003, \"Scaling and bandwidth-parameterization based controller tuning\" "
           "(linear ESO); Han 2009, \"From PID to active disturbance rejection control\""),
    Method("smcspo-sensor", "sensor", "position-force", "smcspo",
           "a joint torque sensor (the upper bound of sensorless estimation), noise "
           f"{SENSOR_NOISE_NM:g} N m rms, first-order filter"),
    Method("pid", "spo", "position-force", "pid",
           "the paper's PID baseline (Fig. 10), bandwidth-placed"),
    Method("smcspo-pp", "spo", "position-position", "smcspo",
           "Lawrence 1993, \"Stability and transparency in bilateral teleoperation\" "
           "(position-position, 2-channel)"),
)


def matched_bandwidth(sc: Scenario, side: str) -> tuple[float, float, float]:
    """The pole location of the SPO of ``side`` (``"master"``, ``"slave"``) per joint
    [1/s]: ``(alpha3^2 k2/eps0)^(1/3)``, the cube root of the constant term of its error
    polynomial (module docstring); ``k2/eps0`` is unit-free of the degrees."""
    g = getattr(sc.observer, side).gains()
    return tuple(float((a3 ** 2 * k2 / e0) ** (1.0 / 3.0))
                 for a3, k2, e0 in zip(g.alpha3, g.k2, g.eps0_deg))


def method_overrides(method: Method, sc: Scenario) -> dict[str, Any]:
    """The scenario overrides that make ``sc`` run ``method`` under the fairness rule."""
    lam_m, lam_s = list(matched_bandwidth(sc, "master")), list(matched_bandwidth(sc, "slave"))
    ov: dict[str, Any] = {}
    if method.observer != "spo":
        ov["estimator"] = {"master": {"kind": method.observer, "bandwidth": lam_m},
                           "slave": {"kind": method.observer, "bandwidth": lam_s}}
    if method.observer == "sensor":
        ov["sensors.torque_noise_std_Nm"] = SENSOR_NOISE_NM
    if method.architecture == "position-position":
        ov["impedance.architecture"] = "position-position"
        ov["impedance.coupling_bandwidth"] = lam_m
    if method.controller == "pid":
        ov["controller.kind"] = "pid"
        ov["controller.pid"] = {"bandwidth": list(sc.controller.c)}
    return ov


def delay_columns(methods: Sequence[Method], slave: str) -> dict[str, float]:
    """``delay_max_s`` per method key: NaN ("not run") until the delayed channel's
    bisection exists; the one place to compute it (the table and the report take it
    from here)."""
    return {m.key: math.nan for m in methods}


def delay_figures(methods: Sequence[Method], slave: str) -> dict[str, Any]:
    """The delay-axis figures (tracking and force-estimation error against one-way
    delay), by file stem: none until the delayed channel exists."""
    return {}


# ------------------------------------------------------------------------- running


@dataclass(frozen=True)
class Job:
    """One run: a key, the base scenario, and the overrides of the run."""

    key: tuple
    base: Scenario
    overrides: Mapping[str, Any]


def _check_workers(workers) -> None:
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ScenarioError("<--workers>", "workers",
                            f"must be a whole number >= 1, got {workers!r}")


def run_jobs(jobs: Sequence[Job], *, workers: int | None = None,
             progress: Callable[[str], None] = print) -> dict[tuple, dict[str, Any]]:
    """Run ``jobs`` on the sweep engine's worker (:func:`smcspo.sweep.worker.run_one`:
    metric columns ``<joint>.<metric>``, divergence and status) in a pool of ``workers``
    processes (default: all cores), each warmed once; rows by job key."""
    from smcspo.sweep.worker import run_one, warm_up

    _check_workers(workers)
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    rows: dict[tuple, dict[str, Any]] = {}
    t0 = time.perf_counter()

    def report(n: int) -> None:
        el = time.perf_counter() - t0
        progress(f"  {n}/{len(jobs)} runs, {el:5.1f} s")

    def args(j: Job):
        sc = j.base
        return (sc.raw, sc.source_file, str(Path(sc.source_file).parent), dict(j.overrides))

    if workers == 1:
        for i, j in enumerate(jobs):
            rows[j.key] = run_one(*args(j))
            report(i + 1)
        return rows
    with ProcessPoolExecutor(max_workers=workers, initializer=warm_up,
                             initargs=(os.getpid(),)) as pool:
        pending = {pool.submit(run_one, *args(j)): j.key for j in jobs}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    rows[pending.pop(fut)] = fut.result()
                report(len(rows))
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return rows


def plan_jobs(methods: Sequence[Method], slave: str, *, experiments=None,
              robust: Sequence[float] | None = None,
              extra: Mapping[str, Any] | None = None) -> list[Job]:
    """The runs: every experiment (``experiments``: keys of
    :data:`smcspo.experiments.plan.SCENARIO`, default all six) with every method, then
    the robustness sweep (``robust``: the slave inertia ratios on :data:`ROBUST_RUN`;
    default :data:`ROBUST_INERTIA` on the identified slave, none on the hydraulic one,
    which has no true/model ratio). ``extra``: overrides applied to every run first
    (tests shorten the runs with it)."""
    base_ov = {**slave_overrides(slave), **(extra or {})}
    keys = experiments or [e.key for e in EXPERIMENTS]
    if robust is None:
        robust = ROBUST_INERTIA if slave == "identified" else ()
    jobs = []
    bases = {k: load_scenario(SCENARIO[k], overrides=base_ov) for k in
             set(keys) | ({ROBUST_RUN} if robust else set())}
    for k in keys:
        for m in methods:
            jobs.append(Job(("exp", k, m.key), bases[k], method_overrides(m, bases[k])))
    for ratio in robust:
        for m in methods:
            jobs.append(Job(("robust", ratio, m.key), bases[ROBUST_RUN],
                            {**method_overrides(m, bases[ROBUST_RUN]),
                             "mismatch.slave_inertia": ratio}))
    return jobs


def _metric(rows, key, joint, name) -> float:
    row = rows.get(key)
    if row is None:
        return math.nan
    v = row.get(f"{joint}.{name}", math.nan)
    return float(v) if v is not None else math.nan


def compare_table(rows: Mapping[tuple, dict], methods: Sequence[Method],
                  delay_max: Mapping[str, float]):
    """``compare.csv``'s rows: per method and joint,

    - ``max_abs_error_deg``: the largest tracking error of the joint's free-motion
      experiment and the combined one (exp. 6);
    - ``rms_tau_e_error_contact_pct``, ``transparency_rms_error_pct``: of the joint's
      contact experiment (NaN for the base, which the paper does not press);
    - ``free_tau_e_hat_max_Nm``: the reaction estimate while free, over the same runs as
      the tracking error;
    - ``delay_max_s``: :func:`delay_columns`.
    """
    import pandas as pd

    out = []
    for m in methods:
        for joint in JOINTS:
            free = [k for k in (FREE_MOTION.get(joint), "exp6") if k]
            contact = CONTACT.get(joint)
            errs = [_metric(rows, ("exp", k, m.key), joint, "max_abs_error_deg") for k in free]
            frees = [_metric(rows, ("exp", k, m.key), joint, "free_tau_e_hat_max_Nm")
                     for k in free]
            ck = ("exp", contact, m.key) if contact else None
            out.append({
                "method": m.key, "observer": m.observer, "architecture": m.architecture,
                "joint": joint,
                "max_abs_error_deg": _nanmax(errs),
                "rms_tau_e_error_contact_pct": (_metric(rows, ck, joint,
                                                        "rms_tau_e_error_contact_pct")
                                                if ck else math.nan),
                "transparency_rms_error_pct": (_metric(rows, ck, joint,
                                                       "transparency_rms_error_pct")
                                               if ck else math.nan),
                "free_tau_e_hat_max_Nm": _nanmax(frees),
                "delay_max_s": float(delay_max.get(m.key, math.nan)),
            })
    return pd.DataFrame(out, columns=list(COLUMNS))


def _nanmax(v) -> float:
    v = [x for x in v if not math.isnan(x)]
    return max(v) if v else math.nan


# ------------------------------------------------------------------------- figures


def observer_transfer(method: Method, sc: Scenario, joint: int, s):
    """``tau_e_hat/tau_e`` of ``method``'s slave observer at the complex frequency ``s``
    [1/s] on the scenario's slave model: the SPO's linear part inside its boundary layer
    (:mod:`smcspo.control.spo`), the ESO's (the same polynomial at the matched
    bandwidth), or the single pole of the DOB and the sensor's filter."""
    from smcspo.control.eso import eso_transfer

    lam = matched_bandwidth(sc, "slave")[joint]
    beta = sc.slave.damping[joint] / sc.slave.inertia[joint]
    if method.observer in ("dob", "sensor"):
        return lam / (s + lam)
    if method.observer == "eso":
        return eso_transfer(lam, beta, s)
    g = sc.observer.slave.gains()
    a, b = g.k1[joint] / g.eps0_deg[joint], g.k2[joint] / g.eps0_deg[joint]
    a3 = g.alpha3[joint]
    return a3 ** 2 * b / (s * (s + beta) * (s + a) + b * s + a3 ** 2 * b)


def transmitted_impedance(method: Method, sc: Scenario, joint: int, w: np.ndarray):
    """``(Z_t, Z_e)`` over the frequencies ``w`` [rad/s] of the joint's hard contact
    [N m s/rad], in Lawrence's sense (``Z_t = tau_h / th_m'``), from the linear parts of
    the blocks with the slave's position tracking taken as ideal (``th_s = th_m`` in
    contact) and the devices' own dynamics cancelled by eq. 41:

    - position-force: ``Z_t = Z_d + k_f H(s) Z_e`` (``Z_d = J_d s + B_d + K_d/s`` the
      target impedance, ``H`` :func:`observer_transfer`, ``Z_e = b_e + k_e/s`` the
      object);
    - position-position: ``Z_t = Z_d + B_c + K_c/s`` (the object stiffer than the
      coupling: the slave is held, the coupling stretched).

    The ideal is ``Z_t = k_f Z_e``: the object, scaled."""
    s = 1j * np.asarray(w, float)
    imp = sc.impedance
    Zd = imp.inertia[joint] * s + imp.damping[joint] + imp.stiffness[joint] / s
    ob = [o for o in sc.environment.obstacles if o.joint == JOINTS[joint]][0]
    Ze = ob.damping + ob.stiffness / s
    if method.architecture == "position-position":
        lam = matched_bandwidth(sc, "master")[joint]
        J_d = imp.inertia[joint]
        return Zd + 2.0 * J_d * lam + J_d * lam ** 2 / s, Ze
    return Zd + imp.force_scale[joint] * observer_transfer(method, sc, joint, s) * Ze, Ze


def transparency_figure(methods: Sequence[Method], bases: Mapping[str, Scenario]):
    """|Z_t| of every method against ``k_f |Z_e|`` over frequency, per contact joint."""
    import matplotlib.pyplot as plt

    w = np.logspace(-1, 3, 400)
    fig, axes = plt.subplots(1, len(CONTACT), figsize=(11, 4.2), squeeze=False)
    for ax, (joint, key) in zip(axes[0], CONTACT.items()):
        sc = bases[key]
        j = JOINTS.index(joint)
        for m in methods:
            Zt, Ze = transmitted_impedance(m, sc, j, w)
            ax.loglog(w, np.abs(Zt), label=m.key)
        ax.loglog(w, sc.impedance.force_scale[j] * np.abs(Ze), "k--", lw=2,
                  label="ideal: k_f Z_e")
        ax.set_title(f"{joint} ({SCENARIO[key]})")
        ax.set_xlabel("frequency [rad/s]")
        ax.set_ylabel("|Z| [N m s/rad]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def robustness_figure(rows: Mapping[tuple, dict], methods: Sequence[Method], ratios):
    """The 2nd link's tracking error and reaction-estimate error against the slave
    inertia's true/model ratio, per method (diverged runs marked x)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for m in methods:
        keys = [("robust", r, m.key) for r in ratios]
        err = [_metric(rows, k, "link2", "max_abs_error_deg") for k in keys]
        est = [_metric(rows, k, "link2", "rms_tau_e_error_contact_pct") for k in keys]
        line, = axes[0].semilogy(ratios, err, "o-", label=m.key)
        axes[1].semilogy(ratios, est, "o-", color=line.get_color())
        for r, k, e in zip(ratios, keys, err):
            if rows.get(k, {}).get("diverged"):
                axes[0].plot([r], [e if math.isfinite(e) else 1.0], "x", color="k", ms=10)
    axes[0].set_ylabel("max |theta_m - theta_s| [deg]")
    axes[1].set_ylabel("RMS tau_e_hat error in contact [% of peak]")
    for ax in axes:
        ax.set_xlabel("slave inertia true/model")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Mismatch robustness: {SCENARIO[ROBUST_RUN]}")
    fig.tight_layout()
    return fig


# -------------------------------------------------------------------------- report


def _fmt(v) -> str:
    if isinstance(v, float):
        return "not run" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def report_markdown(table, methods: Sequence[Method], slave: str, wall: float,
                    diverged: Sequence[str], figures: Sequence[str], lam: Mapping) -> str:
    """``report.md``: the rule, the methods and their papers, the table, the figures."""
    lines = [f"# smcspo compare: SMCSPO and the alternatives (slave model `{slave}`)", "",
             f"Every method ran the paper's six experiments on the same plant, operator and "
             f"imperfections ({wall:.1f} s wall).", "", "## Methods", "",
             "| method | observer | architecture | slave controller | source |",
             "|---|---|---|---|---|"]
    for m in methods:
        lines.append(f"| {m.key} | {m.observer} | {m.architecture} | {m.controller} | "
                     f"{m.source} |")
    lines += ["", "Lawrence's 4-channel architecture is not built yet.", "",
              "## Fairness rule", "",
              "Every observer is placed at the pole location of the SPO's linear part: "
              "`lambda = (alpha3^2 k2/eps0)^(1/3)` per joint (the SPO's error polynomial's "
              "constant term; `lambda_d` of eq. 31-32 for a designed SPO). The ESO's "
              "bandwidth `w_o = lambda` (Gao's gains give the SPO's own polynomial); the "
              "DOB's and the sensor filter's single pole at `-lambda`; the position-position "
              "coupling's double pole (`K_c = J_d lambda^2`, `B_c = 2 J_d lambda`) at the "
              "master's `lambda`. The slave controllers at one closed-loop bandwidth: the "
              "PID's bandwidth is SMC's sliding-surface slope `c` (Table 3: 13 1/s). Table "
              "3's slave SPO gains are not a triple pole, so its `lambda` is the poles' "
              "geometric mean.", "",
              "| experiment | master lambda [1/s] | slave lambda [1/s] |", "|---|---|---|"]
    for k, (lm, ls) in lam.items():
        lines.append(f"| {k} | {', '.join(f'{v:.3g}' for v in lm)} | "
                     f"{', '.join(f'{v:.3g}' for v in ls)} |")
    lines += ["", "## Results (`compare.csv`)", "",
              "`max_abs_error_deg`: the joint's free-motion experiment and exp. 6; the "
              "contact columns: the joint's contact experiment (none for the base); "
              "`delay_max_s`: not run (the delayed channel's bisection is not in this "
              "build).", "",
              "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for _, r in table.iterrows():
        lines.append("| " + " | ".join(_fmt(r[c]) for c in COLUMNS) + " |")
    lines += ["", "Runs that diverged: " + (", ".join(diverged) if diverged else "none") + ".",
              "", "## Figures", ""]
    captions = {
        "transparency.png": "Transmitted impedance `|Z_t|` against the object's, scaled "
                            "(`k_f |Z_e|`), in Lawrence's sense, from the blocks' linear "
                            "parts with ideal position tracking (not from the simulator's "
                            "linearised loop). Methods with the same observer coincide "
                            "there (smcspo and pid; the slave controller does not enter), "
                            "and so do the DOB and the sensor (one pole at the same "
                            "place).",
        "robustness.png": f"Mismatch robustness: the slave inertia's true/model ratio on "
                          f"{SCENARIO[ROBUST_RUN]}.",
    }
    for f in figures:
        lines += [f"![{captions.get(f, f)}]({f})", "", captions.get(f, ""), ""]
    return "\n".join(lines) + "\n"


def compare(out: str | Path = "compare", *, slave: str = "identified",
            methods: Sequence[Method] = METHODS, experiments=None,
            robust: Sequence[float] | None = None, extra: Mapping[str, Any] | None = None,
            workers: int | None = None, figure_format: str = "png", titles: bool = True,
            progress: Callable[[str], None] = print):
    """Run every method (module docstring) and write ``compare.csv``, the figures,
    ``report.md`` and ``report.html`` into ``out`` (written whole,
    :class:`smcspo.io.OutputFolder`); returns the table. ``experiments``, ``robust``,
    ``extra``: see :func:`plan_jobs`. The figures are PNG, and also ``figure_format``
    (``"svg"`` or ``"pdf"``, :data:`smcspo.analysis.plots.FORMATS`) when it is not
    ``"png"``; ``titles=False`` drops each figure's title (its suptitle; the subplots'
    own labels stay), as ``smcspo reproduce --no-titles`` does."""
    from smcspo.analysis.plots import check_format

    slave_overrides(slave)  # refuse an unknown model, worker count or format before running
    _check_workers(workers)
    check_format(figure_format)
    t0 = time.perf_counter()
    out = Path(out)
    with OutputFolder(out) as tmp:
        jobs = plan_jobs(methods, slave, experiments=experiments, robust=robust, extra=extra)
        progress(f"[1/3] {len(jobs)} runs: {len(methods)} methods, slave model '{slave}'")
        rows = run_jobs(jobs, workers=workers, progress=progress)
        progress("[2/3] table and figures")
        table = compare_table(rows, methods, delay_columns(methods, slave))
        write_table(tmp / "compare.csv", table)
        bases = {j.key[1]: j.base for j in jobs if j.key[0] == "exp"}
        figs: dict[str, Any] = {}
        if all(k in bases for k in CONTACT.values()):
            figs["transparency"] = transparency_figure(methods, bases)
        ratios = sorted({j.key[1] for j in jobs if j.key[0] == "robust"})
        if ratios:
            figs["robustness"] = robustness_figure(rows, methods, ratios)
        figs.update(delay_figures(methods, slave))
        images = {}
        for stem, fig in figs.items():
            if not titles:
                fig.suptitle("")
            images[f"{stem}.png"] = write_figure(tmp / f"{stem}.png", fig,
                                                 also=(figure_format,)).read_bytes()
        progress("[3/3] report")
        from smcspo.experiments.report import report_html

        diverged = ["/".join(map(str, k)) for k, r in rows.items() if r.get("diverged")
                    or r.get("status") not in ("ok", "diverged")]
        lam = {k: (matched_bandwidth(sc, "master"), matched_bandwidth(sc, "slave"))
               for k, sc in sorted(bases.items())}
        md = report_markdown(table, methods, slave, time.perf_counter() - t0, diverged,
                             list(images), lam)
        write_text(tmp / "report.md", md)
        write_text(tmp / "report.html", report_html(md, images))
    progress(f"wrote {out}/ ({time.perf_counter() - t0:.1f} s)")
    return table


def _cli(args: argparse.Namespace) -> int:
    table = compare(args.out, slave=args.slave, workers=args.workers,
                    figure_format=args.figure_format, titles=args.titles,
                    progress=lambda s: print(s, file=sys.stderr, flush=True))
    print(table.to_string(index=False))
    return 0


def add_cli(sub) -> None:
    """Register ``smcspo compare [--out DIR] [--slave MODEL] [--workers N]
    [--format F] [--no-titles]``."""
    from smcspo.analysis.plots import add_figure_options
    from smcspo.cli import examples

    p = sub.add_parser("compare", help="compare SMCSPO with other observers and architectures",
                       description="Run the paper's six experiments with each method (SPO, "
                                   "DOB, ESO, torque sensor; PID; position-position) under "
                                   "one fairness rule; write compare.csv, figures and "
                                   "report.md/.html.",
                       **examples("smcspo compare --out compare/",
                                  "smcspo compare --slave hydraulic --out compare-hydraulic/",
                                  "smcspo compare --format svg --no-titles   # figures for a paper"))
    p.add_argument("--out", default="compare", help="output folder (default compare/)")
    p.add_argument("--slave", default="identified", choices=sorted(SLAVE_MODELS),
                   help="slave plant model every run uses (default identified)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: all cores)")
    add_figure_options(p)
    p.set_defaults(handler=_cli)
