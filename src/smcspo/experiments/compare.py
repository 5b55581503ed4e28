"""``smcspo compare``: SMCSPO against the alternatives on the same plant and the same runs.

Each method is a set of scenario overrides of the paper's experiments (:data:`METHODS`):
the reaction-torque observer of both stations (``[estimator.*]``), the architecture
(``impedance.architecture``) and the slave controller. Pipeline, in order:

1. the paper's six experiments (:data:`smcspo.experiments.plan.EXPERIMENTS`, their
   contact runs among them) for every method, and on the identified slave a mismatch
   sweep of the slave's inertia on the 2nd-link contact run, all on the sweep engine's
   workers (:func:`smcspo.sweep.worker.run_one`, on all cores);
2. the delay margins (:func:`delay_columns`): each method's hard press of each contact
   joint (:mod:`smcspo.analysis.delay`) on the scan's grid of one-way delays (0 to
   500 ms) without passivity, with TDPA and with wave variables, then a bisection of
   each search's boundary, every round of runs on the same workers; SMCSPO with TDPA
   and 10 % loss besides (the issue's target);
3. ``compare.csv``: one row per method and joint (:data:`COLUMNS`), ``delay.csv``: one
   row per delay search;
4. figures: the transmitted impedance against the environment's over frequency
   (:func:`transparency_figure`), the robustness sweep (:func:`robustness_figure`) and
   the errors against delay (:func:`delay_figures`);
5. ``report.md`` and ``report.html`` (:func:`smcspo.experiments.report.report_html`).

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

- the 4-channel's gains by their default rule
  (:class:`smcspo.config.control.FourChannelConfig`), its coupling (``C4 = -C_c``) at
  the same pole as position-position's; ``smcspo-4ch`` with both stations' SPO
  estimates, ``sensor-4ch`` with both devices' torque sensors (sensed forces). Wave
  variables do not apply to the 4-channel nor to position-position (refused: they pair
  one rate with one force), so their delay searches are without passivity and with TDPA
  only; TDPA acts on the torque their masters reflect.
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

from smcspo.analysis import delay as dl
from smcspo.config import Scenario, load_scenario
from smcspo.errors import ScenarioError
from smcspo.experiments.plan import (
    CONTACT, EXPERIMENTS, FREE_MOTION, SCENARIO, SLAVE_MODELS, slave_overrides,
)
from smcspo.io import OutputFolder, write_figure, write_table, write_text
from smcspo.paper import JOINTS

__all__ = ["COLUMNS", "METHODS", "DelaySpec", "Method", "add_cli", "compare",
           "delay_columns", "delay_figures", "delay_max_by_row", "matched_bandwidth",
           "method_overrides"]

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
    Method("smcspo-4ch", "spo", "4-channel", "smcspo",
           "Lawrence 1993, \"Stability and transparency in bilateral teleoperation\" (4-channel); "
           "Hashtrudi-Zaad & Salcudean 2001, \"Analysis of control architectures for "
           "teleoperation systems with impedance/admittance master and slave manipulators\" "
           "(local force feedback); forces estimated by both stations' SPOs"),
    Method("sensor-4ch", "sensor", "4-channel", "smcspo",
           "Lawrence 1993 (4-channel) with sensed forces: joint torque sensors on both "
           f"devices, noise {SENSOR_NOISE_NM:g} N m rms, first-order filter"),
)


def matched_bandwidth(sc: Scenario, side: str) -> tuple[float, float, float]:
    """The pole location of the SPO of ``side`` (``"master"``, ``"slave"``) per joint
    [1/s]: ``(alpha3^2 k2/eps0)^(1/3)``, the cube root of the constant term of its error
    polynomial (module docstring); ``k2/eps0`` is unit-free of the degrees."""
    from smcspo.config.control import spo_matched_bandwidth

    return spo_matched_bandwidth(getattr(sc.observer, side).gains())


def method_overrides(method: Method, sc: Scenario) -> dict[str, Any]:
    """The scenario overrides that make ``sc`` run ``method`` under the fairness rule."""
    lam_m, lam_s = list(matched_bandwidth(sc, "master")), list(matched_bandwidth(sc, "slave"))
    ov: dict[str, Any] = {}
    if method.observer != "spo":
        ov["estimator"] = {"master": {"kind": method.observer, "bandwidth": lam_m},
                           "slave": {"kind": method.observer, "bandwidth": lam_s}}
    if method.observer == "sensor":
        ov["sensors.torque_noise_std_Nm"] = SENSOR_NOISE_NM
    if method.architecture in ("position-position", "4-channel"):
        ov["impedance.architecture"] = method.architecture
        ov["impedance.coupling_bandwidth"] = lam_m
    if method.controller == "pid":
        ov["controller.kind"] = "pid"
        ov["controller.pid"] = {"bandwidth": list(sc.controller.c)}
    return ov


#: The passivity schemes of the delay axis (``channel.passivity``); ``delay_max_s`` of
#: ``compare.csv`` is each method as it is, ``"none"``.
PASSIVITY = ("none", "tdpa", "wave")
#: The targets' extra search (issue 13): SMCSPO with TDPA and this share of the messages
#: lost, both directions.
TARGET_LOSS = 0.1
#: The one-way delay the target asks SMCSPO with TDPA and :data:`TARGET_LOSS` to survive [s]
#: (Hejrati et al. 2025 report 150 ms for force-sensorless heavy-duty teleoperation).
TARGET_DELAY_S = 0.15
#: The built-in scenario whose channel and master damping meet that target (issue 13):
#: its TDPA energy reserve, drift compensation and ``impedance.damping`` are one more
#: SMCSPO search with TDPA and :data:`TARGET_LOSS` (:func:`target_settings`).
TARGET_SETTINGS_SCENARIO = "examples/delayed-link2-contact"


def target_settings() -> dict[str, Any]:
    """The overrides of the target's search, read from
    :data:`TARGET_SETTINGS_SCENARIO`: ``channel.tdpa_reserve_J``,
    ``channel.tdpa_drift_rate_per_s`` and ``impedance.damping``."""
    from smcspo.config import load_scenario

    sc = load_scenario(TARGET_SETTINGS_SCENARIO)
    return {"channel.tdpa_reserve_J": sc.channel.tdpa_reserve_J,
            "channel.tdpa_drift_rate_per_s": sc.channel.tdpa_drift_rate_per_s,
            "impedance.damping": list(sc.impedance.damping)}


@dataclass(frozen=True)
class DelaySpec:
    """The delay searches' settings [s] (defaults: :mod:`smcspo.analysis.delay`'s): the
    largest one-way delay tried, the scan's step, the bracket's width, the press runs'
    length, and ``grid_s``, the delays run for every search in the first round (None:
    the scan's grid, ``0, scan_s, ..., max_delay_s``, which the delay figures plot).
    Smaller values bound a test's run; the report states the values used."""

    max_delay_s: float = dl.MAX_DELAY_S
    scan_s: float = dl.SCAN_S
    resolution_s: float = dl.RESOLUTION_S
    duration_s: float = dl.DURATION_S
    grid_s: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        from smcspo.analysis.stability_sim import PRESS_S, PRESS_START_S
        from smcspo.analysis.summary import SETTLE_WINDOW_S

        for name in ("max_delay_s", "scan_s", "resolution_s", "duration_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ScenarioError("<compare>", f"delay.{name}",
                                    f"must be a finite number > 0, got {v!r}")
        # the verdict's final window (the last SETTLE_WINDOW_S, at most half the run)
        # must begin after the press, with the operator still
        least = min(PRESS_START_S + PRESS_S + SETTLE_WINDOW_S, 2 * (PRESS_START_S + PRESS_S))
        if self.duration_s < least:
            raise ScenarioError("<compare>", "delay.duration_s",
                                f"must be >= {least:g} s (the limit-cycle verdict's window "
                                f"after the press), got {self.duration_s:g}")
        for g in self.grid_s or ():
            if not (math.isfinite(g) and 0 <= g <= self.max_delay_s):
                raise ScenarioError("<compare>", "delay.grid_s",
                                    f"must lie in [0, {self.max_delay_s:g}] s, got {g!r}")

    def grid(self) -> tuple[float, ...]:
        """The first round's delays [s]."""
        if self.grid_s is not None:
            return tuple(self.grid_s)
        n = int(math.floor(self.max_delay_s / self.scan_s + 1e-9))
        return tuple(round(i * self.scan_s, 12) for i in range(n + 1))


@dataclass(frozen=True)
class DelaySearch:
    """One delay search: a method on one contact joint's hard press, with a passivity
    scheme and a loss share."""

    method: str
    joint: str
    passivity: str
    loss: float = 0.0
    #: "" (the method as it is) or the scenario whose :func:`target_settings` it adds
    settings: str = ""


def delay_searches(methods: Sequence[Method]) -> list[DelaySearch]:
    """Every method on every contact joint with every :data:`PASSIVITY` (wave variables
    not for the 4-channel nor position-position, which refuse them), and SMCSPO with TDPA at
    :data:`TARGET_LOSS`, as it is and with :func:`target_settings` (when SMCSPO is
    among ``methods``)."""
    out = [DelaySearch(m.key, joint, p) for m in methods for joint in CONTACT
           for p in PASSIVITY
           if not (p == "wave" and m.architecture in ("4-channel", "position-position"))]
    if any(m.key == "smcspo" for m in methods):
        out += [DelaySearch("smcspo", joint, "tdpa", TARGET_LOSS) for joint in CONTACT]
        out += [DelaySearch("smcspo", joint, "tdpa", TARGET_LOSS, TARGET_SETTINGS_SCENARIO)
                for joint in CONTACT]
    return out


def press_bases(methods: Sequence[Method], bases: Mapping[str, Scenario],
                duration_s: float = dl.DURATION_S) -> dict:
    """The hard press (:func:`smcspo.analysis.stability_sim.press_scenario`, the run of
    :mod:`smcspo.analysis.delay`, ``duration_s`` long) of every method on every contact
    joint, by ``(method key, joint)``: the joint's contact experiment with the method's
    overrides. The object must be hard (:data:`smcspo.analysis.delay.HARD_CONTACT_NM_PER_RAD`)."""
    from smcspo.analysis.stability_sim import press_scenario

    out = {}
    for joint, key in CONTACT.items():
        sc = bases[key]
        ob = [o for o in sc.environment.obstacles if o.joint == joint][0]
        if ob.stiffness < dl.HARD_CONTACT_NM_PER_RAD:
            raise ScenarioError(sc.source_file, "environment.obstacles.stiffness",
                                f"the delay margin wants a hard contact (>= "
                                f"{dl.HARD_CONTACT_NM_PER_RAD:g} N m/rad), got {ob.stiffness:g}")
        for m in methods:
            out[(m.key, joint)] = press_scenario(sc, joint, overrides=method_overrides(m, sc),
                                                 duration_s=duration_s)[0]
    return out


def delay_columns(methods: Sequence[Method], bases: Mapping[str, Scenario], *,
                  run: Callable[[Sequence["Job"]], dict], spec: DelaySpec = DelaySpec()):
    """The delay margins (:mod:`smcspo.analysis.delay`: the hard press of each contact
    joint, the scan every ``spec.scan_s`` then the bisection to ``spec.resolution_s``,
    up to ``spec.max_delay_s``) of every :func:`delay_searches` search, all searches side
    by side on ``run``'s workers (:func:`smcspo.analysis.delay.bisect_batch`: one round
    of runs at a time; ``run(jobs)`` returns :func:`smcspo.analysis.delay.press_run`'s
    rows by job key). ``spec.grid()`` is run whole for every search first (the delay
    figures plot it).

    Returns ``(margins, rows)``: ``margins[search] = (delay_max_s, unstable_s)`` (None:
    unstable with no delay / stable up to ``spec.max_delay_s``), ``rows[(search,
    periods)]`` the runs' rows with ``delay_s`` added. ``compare.csv``'s ``delay_max_s``
    is :func:`delay_max_by_row` of it."""
    press = press_bases(methods, bases, spec.duration_s)
    dt = next(iter(press.values())).dt_s
    hi = int(math.floor(spec.max_delay_s / dt + 1e-9))
    scan = int(round(spec.scan_s / dt))
    grid = tuple(sorted({min(hi, int(round(g / dt))) for g in spec.grid()}))
    searches = delay_searches(methods)
    extra = target_settings() if any(k.settings for k in searches) else {}
    rows: dict[tuple, dict] = {}

    def stable_many(asked):
        jobs = []
        for srch, n in asked:
            ov = {"channel.delay_s": round(n * dt, 12), "channel.passivity": srch.passivity}
            if srch.loss:
                ov["channel.loss"] = srch.loss
            if srch.settings:
                ov.update(extra)
            jobs.append(Job((srch, n), press[(srch.method, srch.joint)], ov, (srch.joint,)))
        got = run(jobs)
        for (srch, n), r in got.items():
            r["delay_s"] = round(n * dt, 12)
        rows.update(got)
        return {k: bool(r.get("stable")) for k, r in got.items()}

    found = dl.bisect_batch(searches, stable_many, hi,
                            max(1, int(round(spec.resolution_s / dt))), scan or None, grid)
    margins = {}
    for k in searches:  # in the searches' order, not the order they ended
        a, b = found[k]
        margins[k] = (None if a is None else round(a * dt, 12),
                      None if b is None else round(b * dt, 12))
    return margins, rows


def delay_max_by_row(margins: Mapping[DelaySearch, tuple]) -> dict[tuple[str, str], float]:
    """``compare.csv``'s ``delay_max_s`` by ``(method, joint)``: the method as it is (no
    passivity, nothing lost) on the joint's hard press; 0 where it is unstable with no
    delay, the largest delay tried where every delay was stable (the report says so)."""
    out = {}
    for k, (a, b) in margins.items():
        if k.passivity == "none" and not k.loss and not k.settings:
            out[(k.method, k.joint)] = 0.0 if a is None else float(a)
    return out


def delay_figures(methods: Sequence[Method], rows: Mapping) -> dict[str, Any]:
    """The delay-axis figures, by file stem ``delay-<joint>``: the press's tracking error
    and reaction-estimate error (against the truth at the slave) against one-way delay,
    per method, one column per :data:`PASSIVITY` (no loss); unstable runs marked x."""
    import matplotlib.pyplot as plt

    figs = {}
    for joint in CONTACT:
        fig, axes = plt.subplots(2, len(PASSIVITY), figsize=(13, 6.5), sharex=True,
                                 squeeze=False)
        for c, pas in enumerate(PASSIVITY):
            for m in methods:
                srch = DelaySearch(m.key, joint, pas)
                pts = sorted((n, r) for (k, n), r in rows.items() if k == srch)
                if not pts:
                    continue
                d_ms = np.array([1e3 * r["delay_s"] for _, r in pts])
                bad = np.array([not r["stable"] for _, r in pts])
                color = None
                for ax, metric in zip(axes[:, c], ("max_abs_error_deg",
                                                   "rms_tau_e_error_contact_pct")):
                    v = np.array([r[metric] for _, r in pts])
                    line, = ax.semilogy(d_ms, v, ".-", color=color, label=m.key)
                    color = line.get_color()
                    if bad.any():
                        ax.plot(d_ms[bad], np.where(np.isfinite(v[bad]), v[bad], 1.0), "x",
                                color="k", ms=8)
            axes[0, c].set_title(f"passivity: {pas}")
            axes[1, c].set_xlabel("one-way delay [ms]")
            for ax in axes[:, c]:
                ax.grid(True, which="both", alpha=0.3)
        axes[0, 0].set_ylabel("max |theta_m - theta_s| [deg]")
        axes[1, 0].set_ylabel("RMS tau_e_hat error in contact [% of peak]")
        axes[0, 0].legend(fontsize=8)
        fig.suptitle(f"Hard press of {joint} under delay (x: unstable)")
        fig.tight_layout()
        figs[f"delay-{joint}"] = fig
    return figs


def stability_crosscheck(methods: Sequence[Method], bases: Mapping[str, Scenario],
                         margins: Mapping) -> list[dict[str, Any]]:
    """The simulated bracket against ``smcspo stability``'s linear model
    (:class:`smcspo.analysis.stability.StabilityAnalysis` at the same operating point,
    the round trip in the channel's shift registers): the linear model's spectral radius
    at the simulated ``delay_max_s`` and ``unstable_s``, and whether it agrees (below 1
    at the first, at least 1 at the second). Only where it applies: the identified
    slave, no passivity and no loss, sensorless observers, and delays within the linear
    model's own range (:data:`smcspo.analysis.stability.DELAY_RANGE_S`; beyond it the
    shift registers make the matrix too large to be worth its eigenvalues: None, not
    checked). ``agree`` is None where neither end was checked."""
    from smcspo.analysis.stability import DELAY_RANGE_S, STABLE_TOL, StabilityAnalysis

    out = []
    for m in methods:
        if m.observer == "sensor" or m.architecture == "4-channel":
            continue  # the linear model's delay is on tau_e_hat alone (its _delay_margin)
        for joint, key in CONTACT.items():
            a, b = margins.get(DelaySearch(m.key, joint, "none"), (None, None))
            sc = bases[key]
            if sc.slave.model != "identified":
                continue
            within = [d for d in (a, b) if d is not None and d <= DELAY_RANGE_S + 1e-12]
            rho: dict[str, float | None] = {"stable_at": None, "unstable_at": None}
            if within:
                sa = StabilityAnalysis(sc, joint, overrides=method_overrides(m, sc))
                pp = sa.solve()[1].pruned()
                dt = sa.compiled.dt
                for name, d in (("stable_at", a), ("unstable_at", b)):
                    if d is not None and d <= DELAY_RANGE_S + 1e-12:
                        rho[name] = float(sa.radius(pp, delay_to_master=2 * int(round(d / dt))))
            agree = (None if not within else
                     (rho["stable_at"] is None or rho["stable_at"] < 1.0 - STABLE_TOL)
                     and (rho["unstable_at"] is None or rho["unstable_at"] >= 1.0 - STABLE_TOL))
            out.append({"method": m.key, "joint": joint, "delay_max_s": a, "unstable_s": b,
                        "rho_at_delay_max": rho["stable_at"],
                        "rho_at_unstable": rho["unstable_at"], "agree": agree})
    return out


# ------------------------------------------------------------------------- running


@dataclass(frozen=True)
class Job:
    """One run: a key, the base scenario, and the overrides of the run."""

    key: tuple
    base: Scenario
    overrides: Mapping[str, Any]
    extra: tuple = ()


class Runner:
    """A pool of ``workers`` processes (default: all cores), each warmed once
    (:func:`smcspo.sweep.worker.warm_up`), kept over every round of runs of one
    comparison: the experiments, then the delay searches' rounds. A context manager;
    one worker runs in this process."""

    def __init__(self, workers: int | None = None,
                 progress: Callable[[str], None] = print):
        from smcspo.sweep.run import check_workers

        self.workers = check_workers(workers)[0]
        self.progress = progress
        self.pool = None
        self.t0 = time.perf_counter()

    def __enter__(self) -> "Runner":
        from smcspo.sweep.worker import warm_up

        if self.workers > 1:
            self.pool = ProcessPoolExecutor(max_workers=self.workers, initializer=warm_up,
                                            initargs=(os.getpid(),))
        return self

    def __exit__(self, exc_type, *_) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=exc_type is None, cancel_futures=exc_type is not None)

    def run(self, jobs: Sequence[Job], fn: Callable | None = None,
            what: str = "runs") -> dict[tuple, dict[str, Any]]:
        """Run ``jobs`` with ``fn(raw, source, base_dir, overrides, *job.extra)``
        (default :func:`smcspo.sweep.worker.run_one`: metric columns
        ``<joint>.<metric>``, divergence and status); rows by job key."""
        from smcspo.sweep.worker import run_one

        fn = fn or run_one
        rows: dict[tuple, dict[str, Any]] = {}
        t0 = time.perf_counter()

        def report(n: int) -> None:
            self.progress(f"  {n}/{len(jobs)} {what}, {time.perf_counter() - t0:5.1f} s "
                          f"(total {time.perf_counter() - self.t0:5.1f} s)")

        def args(j: Job):
            sc = j.base
            return (sc.raw, sc.source_file, str(Path(sc.source_file).parent),
                    dict(j.overrides), *j.extra)

        if self.pool is None:
            for i, j in enumerate(jobs):
                rows[j.key] = fn(*args(j))
                report(i + 1)
            return rows
        pending = {self.pool.submit(fn, *args(j)): j.key for j in jobs}
        every = max(1, len(jobs) // 20)
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                rows[pending.pop(fut)] = fut.result()
            if len(rows) % every < len(done) or not pending:
                report(len(rows))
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
    - ``delay_max_s``: ``delay_max[(method key, joint)]`` (:func:`delay_max_by_row`),
      NaN where it was not run (the base).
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
                "delay_max_s": float(delay_max.get((m.key, joint), math.nan)),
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

    - 4-channel: :func:`lawrence_impedance` of :func:`four_channel_gains` (the
      slave's SMCSPO loop finite, not ideal), ``H`` on the reaction estimate.

    The ideal is ``Z_t = k_f Z_e``: the object, scaled."""
    s = 1j * np.asarray(w, float)
    imp = sc.impedance
    Zd = imp.inertia[joint] * s + imp.damping[joint] + imp.stiffness[joint] / s
    ob = [o for o in sc.environment.obstacles if o.joint == JOINTS[joint]][0]
    Ze = ob.damping + ob.stiffness / s
    if method.architecture == "4-channel":
        from smcspo.control.compile import as_scenario

        sc4 = (sc if sc.impedance.architecture == "4-channel"
               else as_scenario(sc, method_overrides(method, sc)))
        return lawrence_impedance(*four_channel_gains(sc4, joint, s), Ze,
                                  H_e=observer_transfer(method, sc, joint, s)), Ze
    if method.architecture == "position-position":
        lam = matched_bandwidth(sc, "master")[joint]
        J_d = imp.inertia[joint]
        return Zd + 2.0 * J_d * lam + J_d * lam ** 2 / s, Ze
    return Zd + imp.force_scale[joint] * observer_transfer(method, sc, joint, s) * Ze, Ze


def lawrence_impedance(Zm_Cm, Zs_Cs, C1, C2, C3, C4, C5, C6, Ze, H_e=1.0, H_h=1.0):
    """The transmitted impedance ``Z_t = f_h / v_m`` of the general 4-channel
    teleoperator (Lawrence 1993, Fig. 3; with the local force feedback of
    Hashtrudi-Zaad and Salcudean 2001), all arguments complex values at one or many
    frequencies:

        master:  (Z_m + C_m) v_m + C4 v_s = (1 + C6) f_h - C2 fhat_e
        slave:   (Z_s + C_s) v_s - C1 v_m = C3 fhat_h - f_e - C5 fhat_e
        object:  f_e = Z_e v_s

    with the estimates ``fhat_e = H_e f_e``, ``fhat_h = H_h f_h`` (1: ideal); SMCSPO's
    cancellation of its own reaction estimate is ``C5 = -1``. Perfect transparency,
    ``Z_t = k_f Z_e`` for every ``Z_e``, needs ``C1 = Z_s + C_s``, ``C4 = -(Z_m + C_m)``,
    ``C2 = k_f (1 + C6)``, ``C3 = (1 + C5)/k_f`` with ideal estimates (Lawrence's
    transparency conditions with force scaling; HZ&S for ``C5``, ``C6``). Solved for
    ``v_m = 1`` as two linear equations in ``(v_s, f_h)`` (Cramer's rule)."""
    Ze, H_e, H_h = np.asarray(Ze), np.asarray(H_e), np.asarray(H_h)
    # slave:  a11 v_s + a12 f_h = C1 ;  master: a21 v_s + a22 f_h = -(Z_m + C_m)
    a11 = Zs_Cs + Ze * (1.0 + C5 * H_e)
    a12 = -C3 * H_h
    a21 = C4 + C2 * H_e * Ze
    a22 = -(1.0 + C6) * np.ones_like(Ze)
    det = a11 * a22 - a12 * a21
    return (a11 * (-Zm_Cm) - a21 * C1) / det


def four_channel_gains(sc: Scenario, joint: int, s):
    """The 4-channel's ``(Z_m + C_m, Z_s + C_s, C1, C2, C3, C4, C5, C6)`` of the
    scenario's joint at the complex frequencies ``s`` [1/s] (:mod:`smcspo.control.impedance`):
    eq. 41 puts the target impedance ``Z_d`` and the coupling ``C_c`` in place of ``Z_m
    + C_m``; SMCSPO inside its boundary layers with ideal estimates closes
    ``(Z_s + C_s)(v_s - v_m) = w`` with ``Z_s + C_s = J_s (s + K/e)(s + c)/s`` (eq. 26:
    ``s' = -(K/e) s + w/J_s`` on the sliding variable ``s = e' + c e``), ``C1`` the
    same."""
    imp = sc.impedance
    g = imp.four_channel.gains()
    J_d = imp.inertia[joint]
    Zd = J_d * s + imp.damping[joint] + imp.stiffness[joint] / s
    lam = (imp.coupling_bandwidth or (0.0, 0.0, 0.0))[joint]
    Cc = 2.0 * J_d * lam + J_d * lam ** 2 / s
    ctl = sc.controller
    c, K_over_e = ctl.c[joint], ctl.K[joint] / ctl.boundary[joint]
    Zs_Cs = sc.slave.inertia[joint] * (s + K_over_e) * (s + c) / s
    k_f = imp.force_scale[joint]
    C3 = g["c3"][joint] / k_f if g["c3"][joint] else 0.0
    return (Zd + Cc, Zs_Cs, Zs_Cs, g["c2"][joint] * k_f, C3,
            -(g["c4"][joint] * Zd + Cc), g["c5"][joint], g["c6"][joint])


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
    if v is None:
        return "-"
    if isinstance(v, float):
        return "not run" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def report_markdown(table, methods: Sequence[Method], slave: str, wall: float,
                    diverged: Sequence[str], figures: Sequence[str], lam: Mapping, *,
                    margins: Mapping | None = None, delay_rows: Mapping | None = None,
                    cross: Sequence[Mapping] = (), run_count: int | None = None,
                    cpu_parent_s: float | None = None, spec: DelaySpec = DelaySpec()) -> str:
    """``report.md``: the rule, the methods and their papers, the table, the delay
    margins (searched with ``spec``) and their cross-check, the figures."""
    margins = margins or {}
    lines = [f"# smcspo compare: SMCSPO and the alternatives (slave model `{slave}`)", "",
             f"Every method ran the paper's six experiments on the same plant, operator and "
             f"imperfections, and the delay searches on the contact joints' hard presses "
             f"({run_count if run_count is not None else '?'} runs, {wall:.1f} s wall"
             + (f", {cpu_parent_s:.1f} s CPU in the parent process" if cpu_parent_s is not None
                else "") + ").", "", "## Methods", "",
             "| method | observer | architecture | slave controller | source |",
             "|---|---|---|---|---|"]
    for m in methods:
        lines.append(f"| {m.key} | {m.observer} | {m.architecture} | {m.controller} | "
                     f"{m.source} |")
    lines += ["", "## Fairness rule", "",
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
              "`delay_max_s`: " + (
                  "the largest one-way delay (both directions, no passivity, nothing "
                  "lost) at which the joint's hard press stays stable. The search "
                  "(`smcspo.analysis.delay`, as `smcspo delay-margin`): the joint starts "
                  "just short of its object (stiffness >= "
                  f"{dl.HARD_CONTACT_NM_PER_RAD:g} N m/rad), the operator presses past it "
                  f"and holds still, {spec.duration_s:g} s; a run is stable with no "
                  "divergence, no end stop and no limit cycle in the final window. The "
                  f"delays are scanned every {1e3 * spec.scan_s:g} ms from 0 to "
                  f"{1e3 * spec.max_delay_s:g} ms; between the first delay found unstable "
                  "and the one before, a bisection to "
                  f"{1e3 * spec.resolution_s:g} ms. 0: unstable with no delay; "
                  f"{spec.max_delay_s:g} (the largest tried): every delay tried was "
                  "stable; longer delays were not searched. An unstable band narrower than "
                  "the scan's step can be missed. Not run for the base, which has no "
                  "object." if margins else "not run."), "",
              "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for _, r in table.iterrows():
        lines.append("| " + " | ".join(_fmt(r[c]) for c in COLUMNS) + " |")
    lines += ["", "Runs that diverged: " + (", ".join(diverged) if diverged else "none") + ".",
              ""]
    if margins:
        lines += ["## Delay margins (`delay.csv`)", "",
                  "Each method on each contact joint's hard press (object stiffness >= "
                  f"{dl.HARD_CONTACT_NM_PER_RAD:g} N m/rad), without and with the channel's "
                  "passivity schemes (TDPA: Ryu & Hannaford 2002, Artigas et al. 2010; wave "
                  "variables: Niemeyer & Slotine 1991), and SMCSPO with TDPA and "
                  f"{100 * TARGET_LOSS:g} % loss (the issue's target: stable at "
                  f"{1e3 * TARGET_DELAY_S:g} ms one way), as it is and with the settings "
                  f"of `{TARGET_SETTINGS_SCENARIO}` (TDPA's energy reserve and drift "
                  "compensation, the master's damping: "
                  + ", ".join(f"`{k_} = {v}`" for k_, v in target_settings().items())
                  + "). A press is stable when it neither diverges, nor presses an end "
                  "stop, nor ends in a limit cycle, and holds its object to the end. "
                  "`delay_max_s` is the largest delay "
                  "found stable below which every delay tried was stable; an unstable band "
                  "narrower than the scan's step can be missed.", "",
                  "| method | joint | passivity | loss | settings | delay_max_s | unstable_s | "
                  f"at {1e3 * TARGET_DELAY_S:g} ms |", "|---|---|---|---|---|---|---|---|"]
        for k, (a, b) in margins.items():
            at = _verdict_at(k, delay_rows or {}, TARGET_DELAY_S)
            lines.append(f"| {k.method} | {k.joint} | {k.passivity} | {k.loss:g} | "
                         f"{k.settings or 'as it is'} | "
                         f"{'unstable at 0' if a is None else f'{a:.4g}'} | "
                         f"{'none up to the range' if b is None else f'{b:.4g}'} | {at} |")
        lines.append("")
    if cross:
        lines += ["## Cross-check against `smcspo stability`", "",
                  "The linear model of `smcspo stability` at the same operating point, the "
                  "round trip in the channel's shift registers: its spectral radius at the "
                  "simulated `delay_max_s` (should be < 1) and `unstable_s` (should be >= 1). "
                  "The identified slave only, sensorless observers, no passivity.", "",
                  "| method | joint | delay_max_s | rho there | unstable_s | rho there | agree |",
                  "|---|---|---|---|---|---|---|"]
        from smcspo.analysis.stability import DELAY_RANGE_S

        for c in cross:
            agree = ("not checked" if c["agree"] is None else "yes" if c["agree"] else "no")
            lines.append(f"| {c['method']} | {c['joint']} | {_fmt(c['delay_max_s'])} | "
                         f"{_fmt(c['rho_at_delay_max'])} | {_fmt(c['unstable_s'])} | "
                         f"{_fmt(c['rho_at_unstable'])} | {agree} |")
        checked = [c for c in cross if c["agree"] is not None]
        n_ok = sum(bool(c["agree"]) for c in checked)
        lines += ["", f"Agreement: {n_ok} of {len(checked)} brackets checked (delays up to "
                  f"{1e3 * DELAY_RANGE_S:g} ms, the linear model's range; beyond it: not "
                  "checked, `-`).", ""]
    lines += ["## Figures", ""]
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
    for joint in CONTACT:
        captions[f"delay-{joint}.png"] = (
            f"The hard press of {joint} against one-way delay: the tracking error and the "
            "reaction estimate's error against the true torque at the slave, per method, "
            "without and with TDPA and wave variables (x: unstable run).")
    for f in figures:
        lines += [f"![{captions.get(f, f)}]({f})", "", captions.get(f, ""), ""]
    return "\n".join(lines) + "\n"


def _verdict_at(search, rows: Mapping, delay_s: float) -> str:
    """The press run's verdict of ``search`` at ``delay_s`` (``"not run"`` if none)."""
    for (k, n), r in rows.items():
        if k == search and r.get("delay_s") is not None and abs(r["delay_s"] - delay_s) < 1e-9:
            return ("stable" if r["stable"] else f"unstable ({r['why']})")
    return "not run"


def compare(out: str | Path = "compare", *, slave: str = "identified",
            methods: Sequence[Method] = METHODS, experiments=None,
            robust: Sequence[float] | None = None, extra: Mapping[str, Any] | None = None,
            workers: int | None = None, figure_format: str = "png", titles: bool = True,
            delay: DelaySpec | None = DelaySpec(),
            progress: Callable[[str], None] = print):
    """Run every method (module docstring) and write ``compare.csv``, the figures,
    ``report.md`` and ``report.html`` into ``out`` (written whole,
    :class:`smcspo.io.OutputFolder`); returns the table. ``experiments``, ``robust``,
    ``extra``: see :func:`plan_jobs`. The figures are PNG, and also ``figure_format``
    (``"svg"`` or ``"pdf"``, :data:`smcspo.analysis.plots.FORMATS`) when it is not
    ``"png"``; ``titles=False`` drops each figure's title (its suptitle; the subplots'
    own labels stay), as ``smcspo reproduce --no-titles`` does. ``delay``: the delay
    searches' settings (:func:`delay_columns`, on the contact experiments' hard presses;
    they need both contact experiments among ``experiments``); None: not run."""
    from smcspo.analysis.delay import press_run
    from smcspo.analysis.plots import check_format

    slave_overrides(slave)  # refuse an unknown model, worker count or format before running
    from smcspo.sweep.run import check_workers

    check_workers(workers)
    check_format(figure_format)
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    out = Path(out)
    with OutputFolder(out) as tmp, Runner(workers, progress) as runner:
        jobs = plan_jobs(methods, slave, experiments=experiments, robust=robust, extra=extra)
        bases = {j.key[1]: j.base for j in jobs if j.key[0] == "exp"}
        do_delay = delay is not None and all(k in bases for k in CONTACT.values())
        progress(f"[1/4] {len(jobs)} runs: {len(methods)} methods, slave model '{slave}' "
                 f"({runner.workers} workers)")
        rows = runner.run(jobs)
        margins: dict = {}
        delay_rows: dict = {}
        cross: list = []
        if do_delay:
            progress(f"[2/4] delay margins: {len(delay_searches(methods))} searches on the "
                     f"hard presses, scan then bisection ({time.perf_counter() - t0:.1f} s)")
            margins, delay_rows = delay_columns(
                methods, bases, spec=delay,
                run=lambda js: runner.run(js, press_run, "press runs"))
            if slave == "identified":
                progress("      cross-check against smcspo stability (linear model, "
                         f"{time.perf_counter() - t0:.1f} s)")
                cross = stability_crosscheck(methods, bases, margins)
        else:
            progress("[2/4] delay margins: not run")
        progress(f"[3/4] table and figures ({time.perf_counter() - t0:.1f} s)")
        table = compare_table(rows, methods, delay_max_by_row(margins))
        write_table(tmp / "compare.csv", table)
        if margins:
            write_table(tmp / "delay.csv", delay_table(margins, delay_rows))
        figs: dict[str, Any] = {}
        if all(k in bases for k in CONTACT.values()):
            figs["transparency"] = transparency_figure(methods, bases)
        ratios = sorted({j.key[1] for j in jobs if j.key[0] == "robust"})
        if ratios:
            figs["robustness"] = robustness_figure(rows, methods, ratios)
        if delay_rows:
            figs.update(delay_figures(methods, delay_rows))
        images = {}
        for stem, fig in figs.items():
            if not titles:
                fig.suptitle("")
            images[f"{stem}.png"] = write_figure(tmp / f"{stem}.png", fig,
                                                 also=(figure_format,)).read_bytes()
        progress(f"[4/4] report ({time.perf_counter() - t0:.1f} s)")
        from smcspo.experiments.report import report_html

        diverged = ["/".join(map(str, k)) for k, r in rows.items() if r.get("diverged")
                    or r.get("status") not in ("ok", "diverged")]
        lam = {k: (matched_bandwidth(sc, "master"), matched_bandwidth(sc, "slave"))
               for k, sc in sorted(bases.items())}
        md = report_markdown(table, methods, slave, time.perf_counter() - t0, diverged,
                             list(images), lam, margins=margins, delay_rows=delay_rows,
                             cross=cross, run_count=len(jobs) + len(delay_rows),
                             cpu_parent_s=time.process_time() - cpu0,
                             spec=delay or DelaySpec())
        write_text(tmp / "report.md", md)
        write_text(tmp / "report.html", report_html(md, images))
    progress(f"wrote {out}/ ({time.perf_counter() - t0:.1f} s)")
    return table


def delay_table(margins: Mapping[DelaySearch, tuple], rows: Mapping) -> "Any":
    """``delay.csv``: one row per delay search (method, joint, passivity, loss, settings):
    ``delay_max_s`` and ``unstable_s`` (empty: unstable with no delay / stable to the
    largest delay tried), the runs made, and the verdict at :data:`TARGET_DELAY_S`."""
    import pandas as pd

    out = []
    for k, (a, b) in margins.items():
        out.append({"method": k.method, "joint": k.joint, "passivity": k.passivity,
                    "loss": k.loss, "settings": k.settings, "delay_max_s": a, "unstable_s": b,
                    "runs": sum(1 for kk, _ in rows if kk == k),
                    f"at_{1e3 * TARGET_DELAY_S:g}ms": _verdict_at(k, rows, TARGET_DELAY_S)})
    return pd.DataFrame(out)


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
                                   "DOB, ESO, torque sensor; PID; position-position; Lawrence's "
                                   "4-channel with estimated and sensed forces) under "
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
