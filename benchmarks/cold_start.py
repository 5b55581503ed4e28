"""Cold start: the first ``smcspo simulate`` of a fresh install against the warm run.

``python -m benchmarks.cold_start [--scenario NAME] [--repeats N] [--set KEY=VALUE]``
(or ``python -m benchmarks --cold-start N``). Each repeat runs, in subprocesses:

``cold``
    ``smcspo simulate SCENARIO`` with an empty kernel cache (``NUMBA_CACHE_DIR`` a
    fresh temporary folder): a fresh install;
``warm``
    the same command again on that cache;
``other install``
    the same command from a copy of the package at another path (another virtual
    environment or checkout of the same version), on that cache: loads, does not
    compile (:mod:`smcspo._kernel_cache`'s locator);
``import``
    ``python -c "import smcspo.cli"`` alone.

With ``--wheel``, once before the repeats: the wheel is built from the repository as
``pip install .`` builds it (``pip wheel --no-deps``, build isolation on), with and
without its precompiled kernels (``SMCSPO_NO_PRECOMPILE=1``), each timed; the wheel is
installed (``--no-deps``) into a throwaway virtual environment that sees this
interpreter's packages (``--system-site-packages``). Each repeat then adds

``installed``
    the first ``smcspo simulate SCENARIO`` of that install, by a user whose kernel
    cache is empty (a fresh ``XDG_CACHE_HOME``): what a newcomer's first command takes
    right after ``pip install .``.

The build compiles in an empty cache of its own (``XDG_CACHE_HOME`` a fresh folder, so
it does not reuse this machine's cache): the install time a fresh machine pays.

Each is timed in wall-clock and CPU seconds (the child's user + system time, which a
loaded machine inflates less than the wall). The cold run also reports where its time
went: the compile and the kernel as the command prints them, and every Numba compile
by function (``numba.core.event``'s ``numba:compile`` events, nested ones included;
the top-level entries sum to the compile). Medians over the repeats; the numbers
depend on the machine and its load: quote them with both.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # python PATH/TO/REPO/benchmarks/cold_start.py
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

#: The child of the cold run: records every Numba compile (function, seconds, depth)
#: into the JSON file named by its first argument, then runs the command.
_CHILD = r"""
import json, sys, time
from numba.core import event
t_start = time.perf_counter()
compiles, stack = [], []
class Listener(event.Listener):
    def on_start(self, ev):
        stack.append(time.perf_counter())
    def on_end(self, ev):
        t0 = stack.pop()
        f = ev.data["dispatcher"].py_func
        compiles.append({"function": f"{f.__module__}.{f.__qualname__}",
                         "seconds": time.perf_counter() - t0, "depth": len(stack)})
event.register("numba:compile", Listener())
t0 = time.perf_counter()
import smcspo.cli
t_import = time.perf_counter() - t0
try:
    status = smcspo.cli.main(sys.argv[2:])
finally:
    with open(sys.argv[1], "w") as fh:
        json.dump({"import_s": t_import, "compiles": compiles,
                   "total_s": time.perf_counter() - t_start}, fh)
sys.exit(status)
"""

_TIMING = re.compile(r"kernel ([\d.]+) s(?:; compile ([\d.]+) s|; kernels loaded from the "
                     r"cache in ([\d.]+) s)?")


def _package_dir() -> Path:
    import smcspo

    return Path(smcspo.__file__).resolve().parent


def _timed(cmd: list[str], env: dict) -> tuple[float, float, str]:
    """``(wall, cpu, stderr)`` of a child process; cpu is its user + system time."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:4])} ... failed ({out.returncode}):\n{out.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, out.stderr


def _printed(stderr: str) -> dict:
    """The kernel and compile (or cache load) seconds the command printed."""
    m = _TIMING.search(stderr)
    if not m:
        return {}
    return {"kernel_s": float(m.group(1)), "compile_s": float(m.group(2) or 0.0),
            "cache_load_s": float(m.group(3) or 0.0),
            "announced": "compiling kernels, first run only" in stderr}


def _repository() -> Path:
    return Path(__file__).resolve().parent.parent


def build_and_install(where: Path, say) -> dict:
    """Build the wheel with and without its precompiled kernels (timed) and install the
    first into a virtual environment at ``where / "venv"``; returns the timings and
    ``python``, the environment's interpreter."""
    res = {}
    base = {k: v for k, v in os.environ.items()
            if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH", "SMCSPO_NO_PRECOMPILE",
                         "SMCSPO_NO_PACKAGED_KERNELS")}
    for name, extra in (("build_plain", {"SMCSPO_NO_PRECOMPILE": "1"}), ("build", {})):
        say(f"pip wheel ({'without' if extra else 'with'} precompiled kernels)")
        cache = where / f"{name}-cache"
        cache.mkdir()
        out = where / name
        # a copy of the repository: pip builds in the tree, whose build/ setuptools reuses
        tree = where / f"{name}-tree"
        shutil.copytree(_repository(), tree, ignore=shutil.ignore_patterns(
            ".git", "build", "dist", "runs", "results", "site", ".venv", "*.egg-info",
            "__pycache__", ".pytest_cache", ".hypothesis"))
        wall, cpu, _ = _timed([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                               str(out), str(tree)],
                              {**base, **extra, "XDG_CACHE_HOME": str(cache)})
        res[name] = {"wall_s": wall, "cpu_s": cpu}
    wheel = next((where / "build").glob("smcspo-*.whl"))
    res["wheel_bytes"] = wheel.stat().st_size
    res["plain_wheel_bytes"] = next((where / "build_plain").glob("smcspo-*.whl")).stat().st_size
    say("virtual environment, pip install --no-deps the wheel")
    venv = where / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    python = venv / "bin" / "python"
    wall, cpu, _ = _timed([str(python), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], base)
    res["install"] = {"wall_s": wall, "cpu_s": cpu}
    res["python"] = str(python)
    res["env"] = base
    return res


def installed_run(install: dict, scenario: str, sets: list[str], tmp: Path) -> dict:
    """The first ``simulate`` of the install, with an empty user cache."""
    args = ["simulate", scenario, *[x for s in sets for x in ("--set", s)]]
    cache = tmp / "user-cache"
    cache.mkdir()
    wall, cpu, err = _timed([install["python"], "-m", "smcspo", *args, "--out", str(tmp / "installed")],
                            {**install["env"], "XDG_CACHE_HOME": str(cache)})
    return {"wall_s": wall, "cpu_s": cpu, **_printed(err)}


def one_repeat(scenario: str, sets: list[str], progress=None, install: dict | None = None) -> dict:
    """One cold, warm, other-install and import measurement in a fresh cache (and, given
    an ``install`` of :func:`build_and_install`, its first run)."""
    say = progress or (lambda m: None)
    with tempfile.TemporaryDirectory(prefix="smcspo-cold-") as tmp:
        tmp = Path(tmp)
        # a package that carries a wheel's kernels must not seed the cold run's cache
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp / "cache"),
               "SMCSPO_NO_PACKAGED_KERNELS": "1",
               "PYTHONPATH": os.pathsep.join([str(_package_dir().parent),
                                              os.environ.get("PYTHONPATH", "")])}
        args = ["simulate", scenario, *[x for s in sets for x in ("--set", s)]]
        res = {}
        if install is not None:
            say("first run of the installed wheel (empty user cache)")
            res["installed"] = installed_run(install, scenario, sets, tmp)
        say("cold run (empty kernel cache)")
        rec = tmp / "compiles.json"
        wall, cpu, err = _timed([sys.executable, "-c", _CHILD, str(rec), *args,
                                 "--out", str(tmp / "cold")], env)
        detail = json.loads(rec.read_text())
        top = [c for c in detail["compiles"] if c["depth"] == 0]
        res["cold"] = {"wall_s": wall, "cpu_s": cpu, **_printed(err),
                       "import_s": detail["import_s"],
                       "numba_compile_s": sum(c["seconds"] for c in top),
                       "compiles": sorted(detail["compiles"], key=lambda c: -c["seconds"])}
        say("warm run")
        wall, cpu, err = _timed([sys.executable, "-m", "smcspo", *args,
                                 "--out", str(tmp / "warm")], env)
        res["warm"] = {"wall_s": wall, "cpu_s": cpu, **_printed(err)}
        say("other install of the same source, same cache")
        other = tmp / "other" / "smcspo"
        shutil.copytree(_package_dir(), other,
                        ignore=shutil.ignore_patterns("__pycache__", "_kernels"))
        env_other = {**env, "PYTHONPATH": os.pathsep.join([str(other.parent),
                                                           os.environ.get("PYTHONPATH", "")])}
        wall, cpu, err = _timed([sys.executable, "-m", "smcspo", *args,
                                 "--out", str(tmp / "other-run")], env_other)
        res["other_install"] = {"wall_s": wall, "cpu_s": cpu, **_printed(err)}
        say("import alone")
        wall, cpu, _ = _timed([sys.executable, "-c", "import smcspo.cli"], env)
        res["import"] = {"wall_s": wall, "cpu_s": cpu}
    return res


def _median(rows: list[dict], run: str, key: str) -> float | None:
    vals = [r[run][key] for r in rows if key in r[run]]
    return statistics.median(vals) if vals else None


def measure(scenario: str = "paper/end-effector", repeats: int = 3, sets: list[str] | None = None,
            progress: bool = False, partial: Path | None = None, wheel: bool = False) -> dict:
    """Medians over ``repeats`` of :func:`one_repeat`, the repeats themselves, and the
    machine's load average at the start and the end. ``partial``: a file the results
    so far are written to after each repeat (a cold repeat takes minutes). ``wheel``:
    build and install the wheel first (:func:`build_and_install`) and time its first
    run in each repeat."""
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    rows = []

    def say(m, what="cold start"):
        if progress:
            print(f"[{time.perf_counter() - t0:7.1f} s] {what}: {m}", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory(prefix="smcspo-wheel-") as where:
        install = build_and_install(Path(where), say) if wheel else None
        for i in range(repeats):
            rows.append(one_repeat(scenario, sets or [],
                                   lambda m, i=i: say(m, f"cold start {i + 1}/{repeats}"), install))
            if partial is not None:
                partial.write_text(json.dumps(_summarise(scenario, sets, rows, load0, t0, install),
                                              indent=2))
    return _summarise(scenario, sets, rows, load0, t0, install)


def _summarise(scenario, sets, rows, load0, t0, install=None) -> dict:
    repeats = len(rows)
    runs = ("cold", "warm", "other_install", "import") + (("installed",) if install else ())
    keys = ("wall_s", "cpu_s", "kernel_s", "compile_s", "cache_load_s", "import_s",
            "numba_compile_s")
    median = {run: {k: v for k in keys if (v := _median(rows, run, k)) is not None}
              for run in runs}
    return {"scenario": scenario, "sets": sets or [], "repeats": repeats,
            "cpus": os.cpu_count(), "load_avg_start": load0, "load_avg_end": os.getloadavg(),
            "median": median, "runs": rows, "total_s": time.perf_counter() - t0,
            "wheel": None if install is None else {k: v for k, v in install.items()
                                                   if k not in ("env", "python")}}


def format_table(res: dict) -> str:
    m = res["median"]
    lines = [f"cold start of 'smcspo simulate {res['scenario']}'"
             + (f" --set {' --set '.join(res['sets'])}" if res["sets"] else "")
             + f": median of {res['repeats']}, {res['cpus']} CPUs, load average "
             f"{res['load_avg_start'][0]:.1f} -> {res['load_avg_end'][0]:.1f}",
             f"{'run':15s} {'wall s':>8s} {'CPU s':>8s} {'compile s':>10s} {'kernel s':>9s}"]
    for run in ("cold", "warm", "other_install", "import", "installed"):
        if run not in m:
            continue
        r = m[run]
        comp = r.get("compile_s") or r.get("cache_load_s")
        comp_text = "" if comp is None else f"{comp:.1f}"
        kernel_text = "" if "kernel_s" not in r else f"{r['kernel_s']:.3f}"
        lines.append(f"{run:15s} {r['wall_s']:8.1f} {r['cpu_s']:8.1f} {comp_text:>10s} "
                     f"{kernel_text:>9s}")
    if m["warm"].get("cpu_s"):
        lines.append(f"cold / warm CPU: {m['cold']['cpu_s'] / m['warm']['cpu_s']:.1f}x")
    w = res.get("wheel")
    if w:
        lines.append(f"pip wheel: {w['build']['wall_s']:.1f} s wall, {w['build']['cpu_s']:.1f} s CPU "
                     f"with the precompiled kernels ({w['wheel_bytes'] / 1e6:.2f} MB); "
                     f"{w['build_plain']['wall_s']:.1f} s wall, {w['build_plain']['cpu_s']:.1f} s CPU "
                     f"without ({w['plain_wheel_bytes'] / 1e6:.2f} MB); pip install of the wheel "
                     f"{w['install']['wall_s']:.1f} s wall")
        if m["installed"].get("compile_s"):
            lines.append("  the installed wheel's first run compiled: its kernels were not used")
    first = res["runs"][0]["cold"]["compiles"]
    lines.append("Numba compiles of the first cold run (seconds wall; nested ones indented):")
    for c in first[:12]:
        lines.append(f"  {'  ' * c['depth']}{c['seconds']:8.2f}  {c['function']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.cold_start", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="paper/end-effector")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help='a scenario override, repeatable (e.g. slave.model="hydraulic")')
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    ap.add_argument("--wheel", action="store_true",
                    help="also build the wheel (timed, with and without its precompiled "
                         "kernels), install it into a throwaway virtual environment and time "
                         "its first run with an empty user cache")
    a = ap.parse_args(argv)
    res = measure(a.scenario, a.repeats, a.set, progress=True, partial=a.out, wheel=a.wheel)
    print(format_table(res))
    if a.out is not None:
        a.out.write_text(json.dumps(res, indent=2) + "\n")
        print(f"wrote {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
