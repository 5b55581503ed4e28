"""Cold start: the kernels a wheel's build compiled (``smcspo/_kernels/<source hash>/``)
are used by an install on the host they were compiled for, and passed over (the kernels
compile, nothing breaks) anywhere else; the figures' line envelope keeps each column's
extremes."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import smcspo
from smcspo import _kernel_cache
from smcspo.analysis.plots import envelope

PACKAGE = Path(smcspo.__file__).resolve().parent


def _packaged(root: Path, **change) -> Path:
    """A packaged cache of this source under ``root`` with one index file, its manifest
    this host's key with ``change`` applied."""
    folder = root / _kernel_cache._SOURCE / "smcspo_sim"
    folder.mkdir(parents=True)
    (folder / "loop.run-1.py311.nbi").write_bytes(b"index")
    (root / _kernel_cache._SOURCE / "manifest.json").write_text(
        json.dumps({**_kernel_cache.host_key(), **change}))
    return root


def test_a_packaged_cache_of_this_host_is_copied_into_an_empty_user_cache(tmp_path, monkeypatch):
    pkg, target = _packaged(tmp_path / "pkg"), tmp_path / "user"
    monkeypatch.setenv("SMCSPO_NO_PACKAGED_KERNELS", "1")  # unless told not to
    assert not _kernel_cache.seed_from_package(pkg, target) and not target.exists()
    monkeypatch.delenv("SMCSPO_NO_PACKAGED_KERNELS")
    assert _kernel_cache.seed_from_package(pkg, target)
    assert (target / "smcspo_sim" / "loop.run-1.py311.nbi").read_bytes() == b"index"
    assert not (target / "manifest.json").exists()


@pytest.mark.parametrize("change", [{"cpu_name": "another-cpu"}, {"cpu_features": "+sse2"},
                                    {"numba": "0.0.1"}, {"python": "cpython-399"}])
def test_a_packaged_cache_of_another_host_is_ignored(tmp_path, change):
    pkg, target = _packaged(tmp_path / "pkg", **change), tmp_path / "user"
    assert not _kernel_cache.seed_from_package(pkg, target)
    assert not target.exists()


def test_a_packaged_cache_never_overwrites_a_user_cache_or_breaks_on_a_bad_manifest(tmp_path):
    pkg = _packaged(tmp_path / "pkg")
    used = tmp_path / "used" / "smcspo_sim"
    used.mkdir(parents=True)
    (used / "loop.run-1.py311.nbi").write_bytes(b"the user's")
    assert not _kernel_cache.seed_from_package(pkg, used.parent)
    assert (used / "loop.run-1.py311.nbi").read_bytes() == b"the user's"
    (pkg / _kernel_cache._SOURCE / "manifest.json").write_text("{not json")
    assert not _kernel_cache.seed_from_package(pkg, tmp_path / "fresh")
    assert not _kernel_cache.seed_from_package(tmp_path / "no-such-folder", tmp_path / "fresh")
    assert not (tmp_path / "fresh").exists()


#: Compiles (or loads) one small kernel; with argv[1], packages the cache there as a
#: wheel's build does. Prints whether the import seeded the cache, the hits and misses.
LOAD = """
import sys
from smcspo import _kernel_cache
from smcspo.models.linkage import joint_angle_at_length as f
f(0.12, 0.43829, 0.59, 0.40)
if len(sys.argv) > 1:
    _kernel_cache.package_cache(sys.argv[1])
print(_kernel_cache.SEEDED, sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values()))
"""


def _run(package: Path, cache: Path, cpu: str | None, *args) -> list[str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES",
                        "SMCSPO_NO_PACKAGED_KERNELS")}
    env.update(XDG_CACHE_HOME=str(cache), PYTHONPATH=str(package.parent))
    if cpu:
        env["NUMBA_CPU_NAME"] = cpu
    r = subprocess.run([sys.executable, "-c", LOAD, *args], capture_output=True, text=True,
                       env=env, cwd=cache.parent, timeout=600)
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


@pytest.mark.parametrize("built_for, run_on, loads", [(None, None, True), ("generic", None, False)])
def test_an_install_loads_the_kernels_its_wheel_built_for_its_cpu_and_compiles_otherwise(
        tmp_path, built_for, run_on, loads):
    """The build's kernels, packaged into an installed copy of the package, load on the
    CPU they were compiled for; compiled for another (``NUMBA_CPU_NAME=generic``) they
    are not copied, and the kernel compiles and runs."""
    installed = tmp_path / "site" / "smcspo"
    shutil.copytree(PACKAGE, installed, ignore=shutil.ignore_patterns("__pycache__", "_kernels"))
    built = _run(installed, tmp_path / "build-cache", built_for, str(installed / "_kernels"))
    assert built == ["False", "0", "1"]
    assert (installed / "_kernels" / _kernel_cache._SOURCE / "manifest.json").is_file()
    first = _run(installed, tmp_path / "user-cache", run_on)
    assert first == (["True", "1", "0"] if loads else ["False", "0", "1"])


def _columns(x, columns):
    return np.minimum(((x - x[0]) * (columns / (x[-1] - x[0]))).astype(int), columns - 1)


@pytest.mark.parametrize("seed", range(4))
def test_the_envelope_keeps_each_columns_first_last_least_and_greatest_point(seed):
    rng = np.random.default_rng(seed)
    n, columns = 30_001, 700 + 37 * seed
    x = np.arange(n) * 1e-3
    y = np.cumsum(rng.standard_normal(n)) + 5.0 * (rng.random(n) < 1e-3)  # walk and spikes
    keep = envelope(x, y, columns)
    assert np.all(np.diff(keep) > 0) and keep.size <= 4 * columns
    col_all, col_kept = _columns(x, columns), _columns(x, columns)[keep]
    for c in range(columns):
        here = np.flatnonzero(col_all == c)
        kept = keep[col_kept == c]
        assert y[kept].min() == y[here].min() and y[kept].max() == y[here].max()
        assert kept[0] == here[0] and kept[-1] == here[-1]
    assert keep[0] == 0 and keep[-1] == n - 1  # the same x range: the same axes


def test_the_envelope_keeps_a_short_or_non_finite_line_whole():
    x = np.arange(100.0)
    assert np.array_equal(envelope(x, np.sin(x), 25), np.arange(100))   # <= 4 per column
    y = np.sin(np.arange(10_000.0))
    y[-1] = np.nan                                                        # a diverged run
    assert np.array_equal(envelope(np.arange(10_000.0), y, 10), np.arange(10_000))


def test_a_figure_laid_out_once_saves_the_same_picture_as_with_its_layout_engine(tmp_path):
    """:func:`smcspo.analysis.plots.finish` drops the placeholder layout engine that
    ``tight_layout`` leaves (which makes ``savefig`` draw twice): the file is the same."""
    import matplotlib.image as mpimg

    from smcspo.analysis import plots
    from smcspo.sim.params import LOG_SIGNALS, N_LOG
    from smcspo.sim.result import Result

    t = np.arange(2000) * 1e-3
    log = np.zeros((t.size, N_LOG, 3))
    log[:, LOG_SIGNALS.index("tau_e"), 2] = 40.0 * np.sin(7 * t)
    log[:, LOG_SIGNALS.index("tau_e_hat"), 2] = 40.0 * np.sin(7 * t) + np.cos(300 * t)
    r = Result(scenario=smcspo.load_scenario("examples/free-motion"), time=t, log=log,
               wall_time_s=0.0)
    once = plots.figure(r, "torques")
    assert once.get_layout_engine() is None
    with_engine = plots.figure(r, "torques")
    with_engine.tight_layout()  # the placeholder engine back, as tight_layout leaves it
    assert with_engine.get_layout_engine() is not None
    for name, fig in (("once", once), ("engine", with_engine)):
        fig.savefig(tmp_path / f"{name}.png", dpi=120)
        plots.pyplot().close(fig)
    assert np.array_equal(mpimg.imread(tmp_path / "once.png"), mpimg.imread(tmp_path / "engine.png"))


def _torque_run():
    from smcspo.sim.params import LOG_SIGNALS, N_LOG
    from smcspo.sim.result import Result

    t = np.arange(3000) * 1e-3
    log = np.zeros((t.size, N_LOG, 3))
    for i, name in enumerate(("theta_m", "theta_s", "tau_e", "tau_e_hat", "perturbation_s")):
        log[:, LOG_SIGNALS.index(name), 2] = (1 + i) * np.sin((3 + i) * t)
    return Result(scenario=smcspo.load_scenario("examples/free-motion"), time=t, log=log,
                  wall_time_s=0.0)


@pytest.mark.skipif(not sys.platform.startswith("linux") or (os.cpu_count() or 1) < 2,
                    reason="the pool forks, on a machine of two cores or more")
def test_the_figure_pool_draws_the_same_files_as_one_process(tmp_path):
    import matplotlib.image as mpimg

    from smcspo.analysis.plots import KINDS, FigurePool, write_figures

    r = _torque_run()
    alone = write_figures(r, tmp_path / "alone")
    with FigurePool(2, idle=2.0) as pool:
        assert pool.workers == 2
        pooled = write_figures(r, tmp_path / "pooled", pool=pool)
    assert [p.name for p in alone] == [p.name for p in pooled] == [f"{k}.png" for k in KINDS]
    for a, b in zip(alone, pooled):
        assert np.array_equal(mpimg.imread(a), mpimg.imread(b)), a.name


@pytest.mark.skipif(not sys.platform.startswith("linux") or (os.cpu_count() or 1) < 2,
                    reason="the pool forks, on a machine of two cores or more")
def test_figures_a_dead_pool_did_not_draw_are_drawn_by_the_caller(tmp_path):
    from smcspo.analysis.plots import KINDS, FigurePool, write_figures

    pool = FigurePool(2, idle=2.0)
    assert pool.workers == 2
    for p, _ in pool._procs:
        p.kill()
        p.join()
    paths = write_figures(_torque_run(), tmp_path, pool=pool)
    assert [p.name for p in paths] == [f"{k}.png" for k in KINDS]
    assert all(p.stat().st_size > 0 for p in paths)
    assert pool.workers == 0  # closed


def test_the_figure_pool_starts_no_process_on_a_busy_machine():
    from smcspo.analysis.plots import FigurePool

    assert FigurePool(2, idle=0.3).workers == 0
    assert FigurePool(0, idle=2.0).workers == 0
    with FigurePool(2, idle=1.2) as pool:
        assert pool.workers == (1 if sys.platform.startswith("linux") else 0)


@pytest.mark.skipif(not sys.platform.startswith("linux") or (os.cpu_count() or 1) < 2,
                    reason="the pool forks, on a machine of two cores or more")
def test_the_figure_pool_ends_when_the_process_that_started_it_dies(tmp_path):
    """Killed without a word (SIGKILL), the parent leaves no drawing process behind."""
    code = ("import os, sys; from smcspo.analysis.plots import FigurePool\n"
            "pool = FigurePool(2, idle=2.0)\n"
            "print(' '.join(str(p.pid) for p, _ in pool._procs), flush=True)\n"
            "os.kill(os.getpid(), 9)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(PACKAGE.parent)}, timeout=120)
    pids = [int(x) for x in r.stdout.split()]
    assert len(pids) == 2
    import time

    deadline = time.monotonic() + 60  # each imports Matplotlib first, then sees the end
    while time.monotonic() < deadline:
        alive = [p for p in pids if os.path.exists(f"/proc/{p}")
                 and "Z" not in Path(f"/proc/{p}/stat").read_text().split()[2]]
        if not alive:
            break
        time.sleep(0.2)
    assert not alive
