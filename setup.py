"""setuptools' build, with the Numba kernels compiled into the wheel
(build_tools/smcspo_backend.py says how; the project's metadata is in pyproject.toml)."""

import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

sys.path.insert(0, str(Path(__file__).resolve().parent / "build_tools"))
from smcspo_backend import precompile  # noqa: E402


class build_py_with_kernels(build_py):
    """``build_py``, then the kernels into the build folder (not for an editable install,
    whose kernels compile on first use)."""

    def run(self):
        super().run()
        if not getattr(self, "editable_mode", False):
            precompile(self.build_lib)


setup(cmdclass={"build_py": build_py_with_kernels})
