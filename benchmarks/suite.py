"""The benchmark: smcspo against the alternatives, same scenarios, same run.

Per scenario and engine: wall time (median of repeats), real-time factor, microseconds
per control step, peak memory (tracemalloc, in a separate untimed run) and the ratio to
smcspo; each alternative's trajectories are checked against smcspo's
(:mod:`benchmarks.agreement`) and the deviation printed.

smcspo runs the whole scenario. The alternatives are 100-10000 times slower, so they
run the first ``horizon_s`` seconds (default 3 s: the paper runs start moving at 2 s) and their full-run wall time is
extrapolated per step (the cost per step does not depend on the horizon: no adaptive
step in the world, and solve_ivp restarts every period); their peak memory is that of
the short run. Timings come from ``time.perf_counter`` on a shared, noisy 2-core machine:
read ratios, not digits.
"""

from __future__ import annotations

import gc
import json
import os
import platform
import statistics
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any, Callable

import numpy as np

import smcspo
from smcspo.errors import ScenarioError
from smcspo.sim.compile import compile_scenario

from benchmarks.agreement import TOLERANCES, check_agreement, reference_log
from benchmarks.engines import ENGINES, problem_from_compiled
from smcspo.experiments.hydraulic import hydraulic_overrides

#: The tracked results (the README's table); written only when given as ``out``.
RESULTS = Path(__file__).resolve().parent / "results.json"


class Progress:
    """One line on stderr per measurement: ``[2/6 +14 s] combined 131 s, identified: scipy
    (3 repeats of 3 s)``; silent when not ``enabled``."""

    def __init__(self, total: int, enabled: bool, clock=time.perf_counter):
        self.total, self.enabled, self.clock = total, enabled, clock
        self.t0 = clock()
        self.i = 0

    def scenario(self) -> None:
        self.i += 1

    def __call__(self, what: str) -> None:
        if self.enabled:
            print(f"[{self.i}/{self.total} +{self.clock() - self.t0:.0f} s] {what}",
                  file=sys.stderr, flush=True)


def scenarios(skipped: list[str] | None = None) -> list[tuple[str, Any]]:
    """(label, scenario) pairs: the paper's runs when they exist, else stand-ins.

    ``skipped`` receives why a variant (the hydraulic slave) could not be set up."""
    names = smcspo.list_builtin()
    out = []
    if "paper/end-effector" in names:
        out.append(("end-effector 30 s, identified", smcspo.load_scenario("paper/end-effector")))
    else:
        out.append(("free-motion 30 s, identified", smcspo.load_scenario("examples/free-motion")))
    if "paper/combined" in names:
        out.append(("combined 131 s, identified", smcspo.load_scenario("paper/combined")))
    else:
        out.append(("combined 131 s, identified (stand-in)", smcspo.load_scenario(
            "examples/free-motion", overrides={"duration_s": 131.0})))
    for label, sc in list(out):
        try:
            hyd = smcspo.load_scenario(sc.source_file, overrides=hydraulic_overrides())
        except ScenarioError as exc:
            if skipped is not None:
                skipped.append(f"{label.replace('identified', 'hydraulic')}: {exc}")
            continue
        out.append((label.replace("identified", "hydraulic"), hyd))
        # the default is adaptive (cost follows the physics); fixed RK4 substeps are the
        # constant-cost choice for a real-time loop (docs/hydraulic-model.md, "Integration")
        out.append((label.replace("identified", "hydraulic, RK4 10 substeps"),
                    smcspo.load_scenario(sc.source_file, overrides=hydraulic_overrides(
                        {"plant_integrator": "rk4", "plant_substeps": 10}))))
    return out


def median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    times, last = [], None
    for _ in range(repeats):
        gc.collect()
        t0 = time.perf_counter()
        last = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), last


def peak_memory(fn: Callable[[], Any]) -> float:
    """Peak Python-heap (incl. NumPy) allocation of one call [MB], by tracemalloc."""
    gc.collect()
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


def time_stepper(sc, batches: int = 30, per_batch: int = 1000) -> float:
    """Median microseconds of one ``Stepper.step()`` (both devices, one period)."""
    st = smcspo.Stepper(sc)
    for _ in range(100):
        st.step()
    per = []
    for _ in range(batches):
        if st.k + per_batch >= st.compiled.n_steps:
            st = smcspo.Stepper(sc)
        step = st.step
        t0 = time.perf_counter()
        for _ in range(per_batch):
            step()
        per.append((time.perf_counter() - t0) / per_batch)
    return statistics.median(per) * 1e6


def bench_scenario(label: str, sc, *, horizon_s: float, repeats: int, alt_repeats: int,
                   engines: list[str], progress=lambda what: None) -> dict[str, Any]:
    c = compile_scenario(sc)
    n_full = c.n_steps
    progress(f"{label}: smcspo, first run (compiles the kernels or loads them)")
    smcspo.simulate(sc)  # compile / load the Numba cache
    progress(f"{label}: smcspo ({repeats} repeats)")
    wall, result = median_time(lambda: smcspo.simulate(sc), repeats)
    kernel = result.wall_time_s
    row: dict[str, Any] = {"scenario": label, "name": sc.name, "duration_s": sc.duration_s,
                           "control_steps": n_full, "engines": {}}
    row["engines"]["smcspo"] = {
        "horizon_s": sc.duration_s, "wall_s": wall, "kernel_s": kernel,
        "real_time_factor": sc.duration_s / wall, "us_per_step": wall / n_full * 1e6,
        "peak_memory_MB": peak_memory(lambda: smcspo.simulate(sc)), "ratio": 1.0,
        "agrees": True, "extrapolated": False}
    progress(f"{label}: Stepper.step()")
    row["stepper_us_per_step"] = time_stepper(sc)
    if sc.slave.model != "identified":
        for name in engines:  # the alternatives implement the identified slave only
            row["engines"][name] = {"skipped": f"implements slave.model = 'identified' "
                                               f"(eq. 48) only, not {sc.slave.model!r}"}
        return row
    ref = reference_log(result)
    n = min(n_full, int(round(horizon_s / c.dt)))
    pr = problem_from_compiled(c)
    for name in engines:
        fn = ENGINES[name]
        progress(f"{label}: {name} ({alt_repeats} repeats of {n * c.dt:g} s)")
        w, log = median_time(lambda: fn(pr, n), alt_repeats)
        agr = check_agreement(ref[:n], log, TOLERANCES[name])
        per_step = w / n
        full = per_step * n_full
        row["engines"][name] = {
            "horizon_s": n * c.dt, "wall_s": w, "wall_full_s_extrapolated": full,
            "real_time_factor": c.dt / per_step, "us_per_step": per_step * 1e6,
            "peak_memory_MB": peak_memory(lambda: fn(pr, n)),
            "ratio": full / wall, "agrees": agr.ok, "angle_dev_deg": agr.angle_dev_deg,
            "tau_dev_rel": agr.tau_dev_rel, "tolerance": agr.tolerance._asdict(),
            "extrapolated": n < n_full}
        print(f"  {label}: {name:8s} {agr}", file=sys.stderr)
    return row


def machine() -> dict[str, Any]:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba
    import scipy

    vers = {"python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "scipy": scipy.__version__, "smcspo": smcspo.__version__}
    try:
        import control

        vers["control"] = control.__version__
    except ImportError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "versions": vers}


def format_table(results: dict[str, Any]) -> str:
    lines = [f"{'scenario':38s} {'engine':8s} {'wall s':>9s} {'x real time':>12s} "
             f"{'us/step':>9s} {'peak MB':>8s} {'vs smcspo':>10s}  agreement"]
    for row in results["scenarios"]:
        for name, e in row["engines"].items():
            if "skipped" in e:
                lines.append(f"{row['scenario']:38s} {name:8s} skipped: {e['skipped']}")
                continue
            wall = e.get("wall_full_s_extrapolated", e["wall_s"])
            star = "*" if e["extrapolated"] else " "
            agr = ("-" if name == "smcspo" else
                   f"{'ok ' if e['agrees'] else 'FAIL'} {e['angle_dev_deg']:.1e} deg, "
                   f"{e['tau_dev_rel']:.1e} rel")
            lines.append(f"{row['scenario']:38s} {name:8s} {wall:8.2f}{star} "
                         f"{e['real_time_factor']:12.1f} {e['us_per_step']:9.2f} "
                         f"{e['peak_memory_MB']:8.2f} {e['ratio']:10.1f}  {agr}")
        lines.append(f"{row['scenario']:38s} Stepper.step(): {row['stepper_us_per_step']:.2f} us "
                     "per control step of both devices (median)")
    lines.append("* extrapolated per step from the first "
                 f"{results['settings']['horizon_s']:g} s; peak memory of that short run")
    return "\n".join(lines)


def run_all(*, horizon_s: float = 3.0, repeats: int = 5, alt_repeats: int = 3,
            engines: list[str] | None = None, out: Path | None = None,
            progress: bool = False, notes: list[str] | None = None) -> dict[str, Any]:
    """Every scenario against every engine; the results, also written to ``out`` (JSON)
    when given. ``progress``: a line on stderr per measurement (:class:`Progress`);
    ``notes``: why an engine was left out, kept in the results' ``note``."""
    engines = list(ENGINES) if engines is None else engines
    t0 = time.perf_counter()
    rows = []
    skipped: list[str] = []
    todo = scenarios(skipped)
    prog = Progress(len(todo), progress)
    for label, sc in todo:
        prog.scenario()
        rows.append(bench_scenario(label, sc, horizon_s=horizon_s, repeats=repeats,
                                   alt_repeats=alt_repeats, engines=engines, progress=prog))
    results = {"machine": machine(),
               "settings": {"horizon_s": horizon_s, "repeats": repeats,
                            "alt_repeats": alt_repeats, "engines": engines},
               "scenarios": rows, "total_s": time.perf_counter() - t0,
               "note": "; ".join([*(f"not benchmarked: {m}" for m in skipped), *(notes or [])])}
    if out is not None:
        Path(out).write_text(json.dumps(results, indent=2) + "\n")
    return results
