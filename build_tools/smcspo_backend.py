"""The build backend: setuptools', with the Numba kernels compiled into the wheel.

A wheel has no post-install hook, so the kernels that the first ``smcspo simulate``
would compile (about 40 s of CPU for each slave model, docs/performance.md "Cold
start") are compiled while the wheel is built: ``setup.py``'s ``build_py`` runs
:func:`precompile`, which runs ``smcspo warmup``'s kernels in a child process and puts
the cache, with the manifest of the host it was compiled for, into the wheel as
``smcspo/_kernels/<source hash>/``. On first import :mod:`smcspo._kernel_cache` copies
it to the user's cache if the manifest matches this host (same source, Numba, Python
and CPU); otherwise the kernels compile on first use, as without it.

The child runs in the environment the wheel is installed into when that one can import
the project's dependencies (``pip install .`` over an existing environment: the Numba
that will run the kernels compiles them), else in the build's isolated environment, to
which :func:`get_requires_for_build_wheel` then adds the project's dependencies (a
fresh virtual environment: pip resolves them there as for the install).

- ``SMCSPO_NO_PRECOMPILE=1``: build without it (a wheel for another machine).
- ``SMCSPO_PRECOMPILE_KERNELS``: the entry points, comma-separated, of
  ``smcspo warmup --kernels`` (default ``simulate``; ``all`` for every one).
- A failed precompile never fails the build: it warns and the wheel has no kernels.
- Editable installs (``pip install -e``) skip it.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F401,F403  (the rest of the PEP 517 hooks)

_ROOT = Path(__file__).resolve().parent.parent
#: Exit status of the child when the environment it runs in lacks a dependency.
_MISSING = 3
_CHILD = r"""
import sys
try:
    from smcspo.warmup import build_package_cache
except ImportError as exc:
    print(f"smcspo: precompile: {exc}", file=sys.stderr)
    sys.exit(3)
build_package_cache(sys.argv[1], sys.argv[2].split(","))
"""


def wanted() -> bool:
    return os.environ.get("SMCSPO_NO_PRECOMPILE", "") in ("", "0")


def kernels() -> str:
    from_env = os.environ.get("SMCSPO_PRECOMPILE_KERNELS", "simulate")
    return "simulate,api,sweep,stepper" if from_env == "all" else from_env


def runtime_dependencies() -> list[str]:
    """``[project] dependencies`` of pyproject.toml."""
    import tomllib

    return tomllib.loads((_ROOT / "pyproject.toml").read_text())["project"]["dependencies"]


def target_env() -> dict:
    """The environment of the interpreter that builds without the build isolation's
    path (pip puts its isolated environment on ``PYTHONPATH``): the environment the
    wheel is installed into."""
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    env.pop("PYTHONNOUSERSITE", None)
    return env


def target_ready() -> bool:
    """Whether the target environment finds every runtime dependency."""
    names = [re.split(r"[<>=!~;\[ ]", d, maxsplit=1)[0].replace("-", "_").lower()
             for d in runtime_dependencies()]
    code = ("import importlib.util, sys; sys.exit(any(importlib.util.find_spec(n) is None "
            f"for n in {names!r}))")
    return subprocess.run([sys.executable, "-c", code], env=target_env()).returncode == 0


def get_requires_for_build_wheel(config_settings=None):
    extra = [] if not wanted() or target_ready() else runtime_dependencies()
    return _setuptools.get_requires_for_build_wheel(config_settings) + extra


def _user_cache() -> str:
    return str(Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "smcspo" / "numba")


def precompile(build_lib: str | Path) -> bool:
    """Compile the kernels into ``build_lib/smcspo/_kernels/`` (see the module's
    docstring); returns whether it did. Never raises: a failure warns."""
    dest = Path(build_lib) / "smcspo" / "_kernels"
    shutil.rmtree(dest, ignore_errors=True)  # a kernel folder of an earlier build
    if not wanted():
        print("smcspo: SMCSPO_NO_PRECOMPILE set: the wheel has no precompiled kernels",
              file=sys.stderr)
        return False
    t0, why = time.perf_counter(), "no environment could import the dependencies"
    try:
        with tempfile.TemporaryDirectory(prefix="smcspo-precompile-") as tmp:
            build_path = os.environ.get("PYTHONPATH", "")
            for where, env in (("target", target_env()), ("build", dict(os.environ))):
                env.pop("NUMBA_CACHE_DIR", None)
                env.update(XDG_CACHE_HOME=tmp, SMCSPO_USER_CACHE=_user_cache(),
                           PYTHONPATH=os.pathsep.join(
                               [str(build_lib)] + ([build_path] if where == "build" and build_path else [])))
                print(f"smcspo: precompiling the kernels ({kernels()}) in the {where} "
                      "environment ...", file=sys.stderr, flush=True)
                r = subprocess.run([sys.executable, "-c", _CHILD, str(dest), kernels()], env=env)
                if r.returncode == 0:
                    print(f"smcspo: kernels precompiled in {time.perf_counter() - t0:.0f} s",
                          file=sys.stderr)
                    return True
                why = f"the precompile exited with status {r.returncode}"
                if r.returncode != _MISSING:
                    break
    except Exception as exc:  # noqa: BLE001  (the build must not fail for it)
        why = f"{type(exc).__name__}: {exc}"
    shutil.rmtree(dest, ignore_errors=True)
    print(f"smcspo: warning: the kernels were not precompiled ({why}); the first run "
          "compiles them ('smcspo warmup' does it ahead)", file=sys.stderr)
    return False
