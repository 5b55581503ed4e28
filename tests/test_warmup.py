"""Cold start: ``smcspo warmup`` fills the kernel cache so that the next process's run
loads its kernels instead of compiling them, and the cache is shared by installs of the
same source at other paths."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import smcspo
from smcspo.cli import main

PACKAGE = Path(smcspo.__file__).resolve().parent
ROOT = PACKAGE.parent.parent


def _smcspo(*args, env=None):
    env = {**os.environ, **(env or {}),
           "PYTHONPATH": os.pathsep.join([str(PACKAGE.parent), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "smcspo", *args], capture_output=True,
                          text=True, env=env, timeout=3600)


def test_after_warmup_a_new_process_simulates_without_compiling(tmp_path):
    # the default cache: compiles only where nothing has run this source yet
    first = _smcspo("warmup", "--slave", "identified")
    assert first.returncode == 0, first.stderr
    assert "simulate identified" in " ".join(first.stderr.split())
    again = _smcspo("warmup", "--slave", "identified")
    assert again.returncode == 0, again.stderr
    assert "in the cache already" in again.stderr and "compiled in" not in again.stderr
    assert "compiling kernels" not in again.stderr
    run = _smcspo("simulate", "paper/link2-contact", "--set", "duration_s=0.05", "--no-figures",
                  "--out", str(tmp_path / "run"))
    assert run.returncode == 0, run.stderr
    assert "compiling kernels" not in run.stderr and "first run only" not in run.stderr
    assert (tmp_path / "run" / "summary.json").is_file()


def test_warmup_refuses_an_unknown_kernel_or_slave_model(capsys):
    assert main(["warmup", "--kernels", "simulate,fast"]) == 2
    err = capsys.readouterr().err
    assert "unknown kernel 'fast'" in err and "simulate, api, sweep, stepper" in err
    assert "Traceback" not in err
    assert main(["warmup", "--slave", "pneumatic"]) == 2
    assert "unknown slave model 'pneumatic'; allowed: identified, hydraulic" in capsys.readouterr().err


LOAD = """
from smcspo.models.linkage import joint_angle_at_length as f
f(0.12, 0.43829, 0.59, 0.40)
print(sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values()), f.stats.cache_path)
"""


def test_two_installs_of_the_same_source_share_one_compile(tmp_path):
    """A copy of the package at another path (another virtual environment) loads the
    kernel the first copy compiled; a copy with an edited kernel file compiles anew."""
    cache = tmp_path / "cache"
    out = []
    for name, edit in (("a", False), ("b", False), ("edited", True)):
        dest = tmp_path / name / "smcspo"
        # without the kernels a wheel's build put in (an installed package has them)
        shutil.copytree(PACKAGE, dest, ignore=shutil.ignore_patterns("__pycache__", "_kernels"))
        if edit:
            with open(dest / "models" / "linkage.py", "a") as fh:
                fh.write("\n# edited\n")
        env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(dest.parent)}
        r = subprocess.run([sys.executable, "-c", LOAD], capture_output=True, text=True,
                           env=env, cwd=tmp_path, timeout=600)
        assert r.returncode == 0, r.stderr
        out.append(r.stdout.split())
    (hits_a, misses_a, path_a), (hits_b, misses_b, path_b), (_, misses_e, path_e) = out
    assert (hits_a, misses_a) == ("0", "1")      # compiled
    assert (hits_b, misses_b) == ("1", "0")      # loaded: the same cache folder
    assert path_a == path_b and str(tmp_path / "a") not in path_a
    assert misses_e == "1" and path_e != path_a  # another source: another folder


def test_the_cold_start_benchmark_reads_the_timing_the_command_prints():
    pytest.importorskip("benchmarks.cold_start", reason="run from the repository")
    from benchmarks.cold_start import _printed
    from smcspo.sim.cli import timing

    class Run:
        wall_time_s, compile_time_s, compiled = 0.123, 95.4, True

    said = "  compiling kernels, first run only, about 10 s (then cached) ...\n" \
           f"wrote out/ ({timing(Run)})"
    assert _printed(said) == {"kernel_s": 0.123, "compile_s": 95.4, "cache_load_s": 0.0,
                              "announced": True}
    Run.compile_time_s, Run.compiled = 0.4, False
    assert _printed(f"wrote out/ ({timing(Run)})") == {
        "kernel_s": 0.123, "compile_s": 0.0, "cache_load_s": 0.4, "announced": False}


def test_the_cache_key_covers_every_kernel_source_and_the_compile_flags(tmp_path, monkeypatch):
    """The source hash that names the cache folder changes with a kernel file outside
    the kernel folders (the summary's limit-cycle kernel) and with the file that holds
    the kernels' compile flags (``NO_REFCOUNT``, ``FAST``), not with other code."""
    from smcspo import _kernel_cache

    copy = tmp_path / "smcspo"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "_kernels"))
    monkeypatch.setattr(_kernel_cache, "_PACKAGE", copy)
    base = _kernel_cache.source_hash()
    assert base == _kernel_cache.source_hash()
    seen = {base}
    for rel, edited in (("cli.py", False), ("analysis/summary.py", True),
                        ("_kernel_cache.py", True), ("sim/loop.py", True)):
        with open(copy / rel, "a") as fh:
            fh.write("\n# edited\n")
        h = _kernel_cache.source_hash()
        assert (h not in seen) == edited, rel
        seen.add(h)
