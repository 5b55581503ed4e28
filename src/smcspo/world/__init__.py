"""What stands in for the hardware: the master device with the operator's hand, the
identified slave (eq. 48) and the hydraulic slave (eq. 2-4, Appendix A), the environment
and the sensors. They take commands and return measurements, and know nothing of the
controllers (:mod:`smcspo.control`).

Models never integrate: the plants return derivatives (:mod:`.plants`,
:mod:`.hydraulics`); the integrators are modules of their own (:mod:`.integrators`), and
:mod:`.identified` and :mod:`.hydraulic` advance the world one control period with the
commands held.
"""

from smcspo import _kernel_cache  # noqa: F401  (keys Numba's cache by source; first)
