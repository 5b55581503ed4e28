"""Where a 30 s hydraulic sweep run's CPU goes, against the issue's budget of 80 runs/s.

``python -m benchmarks.hydraulic_budget [--repeats 7] [--target 80] [--cores N] [--out FILE]``

The sweep run of :data:`benchmarks.sweep_rate.HYDRAULIC` (``paper/end-effector`` on the
hydraulic slave), through the sweeps' fast path (:func:`smcspo.sim.engine.simulate_summary`,
no log), with the world integrated in several ways:

- the default, error-controlled Dormand-Prince steps (``plant_tolerance = 1e-7``), and
  looser tolerances;
- fixed RK4 steps, ``n`` a period (``plant_integrator = "rk4"``, ``plant_substeps = n``):
  the kernel's time is linear in ``n``, ``a + b n``; ``b`` is one RK4 step a period (4
  right-hand sides of the slave), and ``a`` everything but the world's steps (the
  stations, the bridge interface, the sensors, the summary's accumulators); the same
  line with a linear valve command instead of the bridge's inverse gives the bridge
  interface's part of ``a``;

and, for each, how far the run's metrics are from a reference with ``plant_tolerance =
1e-9``: the largest relative difference over the moving joints' :data:`METRICS`, on the
sweep's run and on the same motion pressing an obstacle (``paper/end-effector-contact``).

The budget: ``cores / target`` seconds of CPU a run. Two bounds follow: the rate with
today's world, and the rate if the world cost nothing (``a`` plus a run's Python); and
what the budget leaves the world, also counted in the slave's right-hand sides a period. Kernel
times are ``wall_time_s`` of the kernel, the least of ``repeats`` (:func:`kernel_ms`); a
run's Python (validation and compile, as a sweep worker does it for a new base) is CPU
time, the median. On a shared machine read ratios, not digits.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a file: python PATH/TO/REPO/benchmarks/hydraulic_budget.py
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    __package__ = "benchmarks"

from benchmarks.sweep_rate import HYDRAULIC, IDENTIFIED, print_rows  # noqa: E402

#: The world's integrations measured, by label: overrides on top of the sweep's ``[set]``.
WORLDS = {
    "adaptive, tolerance 1e-7 (the default)": {},
    "adaptive, tolerance 1e-6": {"plant_tolerance": 1e-6},
    "adaptive, tolerance 1e-5": {"plant_tolerance": 1e-5},
    "RK4, 1 step a period": {"plant_integrator": "rk4", "plant_substeps": 1},
    "RK4, 2 steps a period": {"plant_integrator": "rk4", "plant_substeps": 2},
    "RK4, 4 steps a period": {"plant_integrator": "rk4", "plant_substeps": 4},
}
#: The same RK4 steps with the valve command linear in ``u_s`` instead of the steady
#: bridge's inverse (``[hydraulic.interface] command``): the difference of the two lines'
#: ``a`` is the bridge interface's cost.
LINEAR = {"hydraulic.interface.command": "linear"}
LINEAR_STEPS = (1, 2)
#: The identified slave's run beside them, for scale.
IDENTIFIED_LABEL = "identified slave, for scale"
#: The reference the metrics are compared with.
REFERENCE = {"plant_tolerance": 1e-9}
#: The metrics compared, per moving joint (those the reference has: the contact metrics
#: only in contact).
METRICS = ("max_abs_error_deg", "rms_error_deg", "free_tau_e_hat_rms_Nm",
           "rms_tau_e_error_contact_pct", "max_abs_tau_e_contact_Nm")
JOINTS = ("link2", "end_effector")
#: The run the accuracy is also measured on: the sweep's motion in contact.
CONTACT = dict(HYDRAULIC, base="paper/end-effector-contact")


def _scenario(spec: dict, extra: dict, duration_s: float | None):
    from smcspo import load_scenario

    ov = dict(spec.get("set", {}), **extra)
    if duration_s is not None:
        ov["duration_s"] = duration_s
    return load_scenario(spec["base"], overrides=ov)


def kernel_ms(scenarios: dict, repeats: int) -> tuple[dict[str, float], dict[str, dict]]:
    """``({label: least kernel ms}, {label: summary})`` of ``repeats`` runs of each
    scenario through ``simulate_summary``, compiled once and warmed by one run, the
    scenarios taken in turn within each repeat (so that the machine's slow spells fall
    on all of them alike). The least time, not the median: noise only adds to a run's
    time, and the bounds this benchmark gives are rates at most, which the least times
    make the most favourable to the target."""
    from smcspo.sim.compile import compile_scenario
    from smcspo.sim.engine import simulate_summary

    compiled = {k: (sc, compile_scenario(sc)) for k, sc in scenarios.items()}
    summaries = {k: simulate_summary(sc, compiled=cp) for k, (sc, cp) in compiled.items()}
    times: dict[str, list[float]] = {k: [] for k in scenarios}
    for _ in range(repeats):
        for k, (sc, cp) in compiled.items():
            times[k].append(simulate_summary(sc, compiled=cp)["wall_time_s"])
    return {k: min(t) * 1e3 for k, t in times.items()}, summaries


def summarise(sc) -> dict:
    """The summary of one run of ``sc`` (the sweeps' fast path)."""
    from smcspo.sim.engine import simulate_summary

    return simulate_summary(sc)


def python_ms(spec: dict, repeats: int, duration_s: float | None) -> float:
    """CPU ms of a run's validation and compile (median of ``repeats``)."""
    from smcspo.sim.compile import compile_scenario

    per = []
    for _ in range(repeats):
        c0 = time.process_time()
        compile_scenario(_scenario(spec, {}, duration_s))
        per.append(time.process_time() - c0)
    return statistics.median(per) * 1e3


def metric_difference(summary: dict, reference: dict) -> float:
    """The largest relative difference of :data:`METRICS` over :data:`JOINTS` between
    two summaries (``|a - b| / |b|``; a metric that is 0 in both counts 0, one the
    reference does not have is left out, and one only the reference has counts inf)."""
    worst = 0.0
    for j in JOINTS:
        for m in METRICS:
            if reference[j][m] is None:
                continue
            if summary[j][m] is None:
                return math.inf
            a, b = float(summary[j][m]), float(reference[j][m])
            if a == b:
                continue
            worst = max(worst, abs(a - b) / abs(b) if b != 0.0 else math.inf)
    return worst


def fit_steps(kernel_by_steps: dict[int, float]) -> tuple[float, float]:
    """``(a, b)`` of the least-squares line ``a + b n`` through ``{n: kernel ms}``: ``b``
    the cost of one RK4 step a period, ``a`` the rest of the kernel."""
    if len(kernel_by_steps) < 2:
        raise ValueError("fit_steps needs kernel times at two step counts at least, got "
                         f"{sorted(kernel_by_steps)}")
    n = np.array(sorted(kernel_by_steps), dtype=float)
    t = np.array([kernel_by_steps[k] for k in sorted(kernel_by_steps)])
    b, a = np.polyfit(n, t, 1)
    return float(a), float(b)


def budget(kernel_by_steps: dict[int, float], adaptive_ms: float, python: float,
           cores: int, target: float) -> dict[str, float]:
    """The budget's rows from the measured figures (module docstring): the line's
    ``a`` and ``b``, the default's steps in RK4 steps a period, the budget a run, the
    rates with today's world and with a world that cost nothing, and what the budget
    leaves the world (ms a run, and as right-hand sides a period at a quarter of ``b``
    each; below 1, no integration that evaluates the slave once a period fits)."""
    a, b = fit_steps(kernel_by_steps)
    left = cores * 1e3 / target - a - python
    return {
        "one RK4 step a period: kernel ms a run": b,
        "all but the world's steps: kernel ms a run": a,
        "the default's world, in RK4 steps a period": (adaptive_ms - a) / b,
        "a run's Python (validation, compile): CPU ms": python,
        f"budget for {target:g} runs/s on {cores} cores: ms a run": cores * 1e3 / target,
        f"runs/s on {cores} cores, the world as it is": cores * 1e3 / (adaptive_ms + python),
        f"runs/s on {cores} cores, a world that cost nothing": cores * 1e3 / (a + python),
        "left of the budget for the world: ms a run": left,
        "that, in the slave's right-hand sides a period": 4.0 * left / b,
    }


def _linear_label(n: int) -> str:
    return f"RK4, {n} step{'s' if n > 1 else ''} a period, linear valve command"


def measure(*, repeats: int = 7, target: float = 80.0, cores: int | None = None,
            duration_s: float | None = None, progress: bool = False) -> dict[str, float]:
    """Every figure, by row label. ``duration_s`` shortens the runs (the tests' bounded
    form); ``cores``: by default the cores this process may run on."""
    cores = cores or len(os.sched_getaffinity(0))
    say = (lambda s: print(s, file=sys.stderr, flush=True)) if progress else (lambda s: None)
    say("hydraulic budget: the references (tolerance 1e-9) ...")
    ref = summarise(_scenario(HYDRAULIC, REFERENCE, duration_s))
    ref_contact = summarise(_scenario(CONTACT, REFERENCE, duration_s))
    say(f"hydraulic budget: {len(WORLDS)} worlds and the identified slave, "
        f"{repeats} repeats ...")
    scenarios = {label: _scenario(HYDRAULIC, extra, duration_s)
                 for label, extra in WORLDS.items()}
    for n in LINEAR_STEPS:
        scenarios[_linear_label(n)] = _scenario(
            HYDRAULIC, dict(LINEAR, plant_integrator="rk4", plant_substeps=n), duration_s)
    scenarios[IDENTIFIED_LABEL] = _scenario({"base": IDENTIFIED["base"]}, {}, duration_s)
    ms, summaries = kernel_ms(scenarios, repeats)
    out: dict[str, float] = {}
    steps: dict[int, float] = {}
    for label, extra in WORLDS.items():
        out[f"{label}: kernel ms a run"] = ms[label]
        out[f"{label}: metrics' largest relative difference"] = metric_difference(
            summaries[label], ref)
        out[f"{label}: the same, in contact"] = metric_difference(
            summarise(_scenario(CONTACT, extra, duration_s)), ref_contact)
        if extra.get("plant_integrator") == "rk4":
            steps[extra["plant_substeps"]] = ms[label]
    for n in LINEAR_STEPS:
        out[f"{_linear_label(n)}: kernel ms a run"] = ms[_linear_label(n)]
    out[f"{IDENTIFIED_LABEL}: kernel ms a run"] = ms[IDENTIFIED_LABEL]
    out.update(budget(steps, ms[next(iter(WORLDS))],
                      python_ms(HYDRAULIC, repeats, duration_s), cores, target))
    a_linear, _ = fit_steps({n: ms[_linear_label(n)] for n in LINEAR_STEPS})
    out["of that, the bridge interface (against a linear command): kernel ms a run"] = (
        out["all but the world's steps: kernel ms a run"] - a_linear)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.hydraulic_budget",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--target", type=float, default=80.0, help="runs/s (the issue's: 80)")
    ap.add_argument("--cores", type=int, default=None,
                    help="cores of the budget (default: those this process may use)")
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    if a.repeats < 1 or a.target <= 0 or (a.cores is not None and a.cores < 1):
        ap.error("--repeats and --cores must be at least 1, --target above 0")
    rows = measure(repeats=a.repeats, target=a.target, cores=a.cores, progress=True)
    print_rows(rows, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
