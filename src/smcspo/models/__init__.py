"""The machine's equations that both sides use, each written once: the link gravity
(eq. 3-4), the cylinder linkage's geometry, the smooth sign of Coulomb friction.

The world's plant evaluates them with the machine's parameters; the controllers'
nominal models (:mod:`smcspo.control`) with their own. Nothing here knows either side.
"""

from smcspo import _kernel_cache  # noqa: F401  (keys Numba's cache by source; first)
