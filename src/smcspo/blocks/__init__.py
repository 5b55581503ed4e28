"""The blocks of the paper's Fig. 5, one module each, as pure Numba kernels.

Each kernel is a function of plain numbers (parameters, state, inputs) and never imports
a plant or the simulator, so the same code runs offline, in sweeps and in a real-time
loop. Internal units: rad, rad/s, s, N*m; gains given in degrees by the paper are
converted when a scenario is compiled (``smcspo.sim.params``).
"""

from smcspo import _kernel_cache  # noqa: F401  (keys Numba's cache by source; first)
