"""A log is the same bits whatever process compiled the kernels: the process that
compiles them into an empty cache and a later one that loads them from that cache give
the same contact log.

A non-inlined kernel (the contact RK4, :func:`smcspo.world.identified.integrate_slave_rk4`)
exists twice in a process: compiled on its own, and as a copy inside every caller that
links it. The compiling process runs the standalone one (compiled first), a process that
loads the caller from the cache runs the caller's copy. With fast-math licences the two
copies rounded differently and the contact torque of the log moved by an ulp in 2 % of
the rows (docs/performance.md, "Deterministic logs"). This compiles the run's kernel once
(a minute or more on a loaded machine): one short scenario, in contact for its last
half-second.
"""

from __future__ import annotations

import os
import subprocess
import sys

#: Runs ``paper/end-effector-contact`` (sensor noise on, 11 s: contact from 10.39 s) and
#: prints whether it compiled, how many log rows are in contact, and the log's SHA-256.
RUN = """
import hashlib
import numpy as np
import smcspo
sc = smcspo.load_scenario("paper/end-effector-contact", overrides={
    "sensors.noise_std_deg": 0.01, "sensors.resolution_deg": 0.001, "duration_s": 11.0})
r = smcspo.simulate(sc)
contact = int(np.count_nonzero(r.signal("tau_contact", 2)))
print(r.compiled, contact, hashlib.sha256(np.ascontiguousarray(r.log).tobytes()).hexdigest())
"""


def _run(cache) -> list[str]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "SMCSPO_NO_PACKAGED_KERNELS": "1"}
    r = subprocess.run([sys.executable, "-c", RUN], capture_output=True, text=True, env=env,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


def test_the_compiling_process_and_a_cached_one_give_the_same_contact_log(tmp_path):
    compiled_now = _run(tmp_path / "cache")
    from_cache = _run(tmp_path / "cache")
    assert compiled_now[0] == "True" and from_cache[0] == "False"  # what each one tests
    assert int(compiled_now[1]) > 100  # the RK4 in contact ran
    assert from_cache[1:] == compiled_now[1:]


def test_no_kernel_takes_fast_math_licences():
    """Every Numba kernel of the package compiles with strict IEEE arithmetic, the
    condition for the copies of a kernel in one process to agree bit for bit (the test
    above needs a compile to see it; this names the kernel at once)."""
    import importlib
    import pkgutil

    from numba.core.registry import CPUDispatcher

    from smcspo import _kernel_cache

    names = [f"smcspo.{f[:-3].replace('/', '.')}" for f in _kernel_cache._KERNEL_FILES]
    for folder in _kernel_cache._KERNEL_DIRS:
        package = importlib.import_module(f"smcspo.{folder}")
        names += [package.__name__] + [i.name for i in pkgutil.walk_packages(
            package.__path__, f"{package.__name__}.")]
    kernels = {}
    for name in names:
        module = importlib.import_module(name)
        kernels.update({f"{name}.{k}": v for k, v in vars(module).items()
                        if isinstance(v, CPUDispatcher) and v.__module__ == name})
    assert len(kernels) > 50  # the walk found the kernels
    licensed = sorted(k for k, d in kernels.items() if d.targetoptions.get("fastmath"))
    assert not licensed, f"kernels with fastmath: {licensed}"
