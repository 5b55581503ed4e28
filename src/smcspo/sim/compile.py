"""Compile a validated :class:`~smcspo.config.Scenario` into the arrays of a run: the
world (:func:`smcspo.world.compile.compile_world`), the two stations
(:mod:`smcspo.control.compile`) and the run's settings.

A sweep run that differs from an earlier one in ``[mismatch]`` alone (the plants as
built against the controllers' models) is compiled from that run's arrays by
:func:`compile_mismatched`: only the world's joint records are made anew
(:meth:`smcspo.sweep.worker._Base.compile`).
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

import numpy as np

from smcspo.control.compile import (
    master_params, master_state, slave_params, slave_state, start_angles,
)
from smcspo.sim.channel import Link, compile_link
from smcspo.sim.params import SLAVE_HYDRAULIC, SLAVE_IDENTIFIED
from smcspo.world.compile import World, compile_world, world_params


class Compiled(NamedTuple):
    """Everything :func:`smcspo.sim.loop.run` needs, as plain arrays."""

    world: World
    #: (3,) ``MASTER_PARAMS`` and ``SLAVE_PARAMS`` records (read-only)
    master: np.ndarray
    slave: np.ndarray
    #: the stations' initial states, one-element ``MASTER_STATE``, ``SLAVE_STATE`` arrays
    master0: np.ndarray
    slave0: np.ndarray
    dt: float
    nsub: int
    #: local error tolerance of the hydraulic slave's adaptive steps; 0: nsub RK4 steps
    tol: float
    n_steps: int
    #: SLAVE_IDENTIFIED or SLAVE_HYDRAULIC
    slave_model: int = SLAVE_IDENTIFIED
    #: the non-ideal channel (:func:`smcspo.sim.channel.compile_link`), None if ideal
    link: Link | None = None
    #: whether the hydraulic slave has pressure transducers (``[hydraulic.transducers]``:
    #: the log then has ``PRESSURE_LOG_SIGNALS``)
    pressure: bool = False


def compile_scenario(sc) -> Compiled:
    """Turn a validated scenario into the arrays of a run, initial state included.

    Both devices start at rest at the operator's first intended angle of each joint;
    the observers start on that position with zero perturbation.
    """
    start = start_angles(sc)
    world = compile_world(sc, start)
    Pm, Ps = master_params(sc), slave_params(sc)
    sm, ss = master_state(Pm, start), slave_state(Ps, start)
    hydraulic = sc.slave.model == "hydraulic"
    n_steps = int(round(sc.duration_s * sc.control_rate_hz))
    return Compiled(world, Pm, Ps, sm, ss, 1.0 / sc.control_rate_hz, int(sc.plant_substeps),
                    float(sc.plant_tolerance) if hydraulic and sc.plant_integrator == "adaptive"
                    else 0.0, n_steps, SLAVE_HYDRAULIC if hydraulic else SLAVE_IDENTIFIED,
                    compile_link(sc, start, n_steps), has_transducers(sc))


#: The scenario sections that only :func:`smcspo.world.compile.world_params` reads (the
#: world's truth: the identified plants are the controllers' models times
#: ``[mismatch]``); tests/test_sweep_fast.py checks that nothing else reads them.
WORLD_RECORDS_ONLY = frozenset({"mismatch"})


def only_mismatch(keys: Iterable[str]) -> bool:
    """Whether every dotted override key in ``keys`` is in a section of
    :data:`WORLD_RECORDS_ONLY` (so that :func:`compile_mismatched` applies)."""
    return all(str(k).split(".", 1)[0] in WORLD_RECORDS_ONLY for k in keys)


def compile_mismatched(base: Compiled, sc) -> Compiled:
    """:func:`compile_scenario` of ``sc``, a scenario that differs from the one ``base``
    was compiled from in :data:`WORLD_RECORDS_ONLY` alone (:func:`only_mismatch` of the
    keys that differ): ``base`` with the world's ``WORLD_JOINT`` records of ``sc``,
    everything else shared (the kernels only read a :class:`Compiled`; each run copies
    the initial states it changes). The same arrays as a full compile, bit for bit
    (tests/test_sweep_fast.py), at 0.56-0.59 times its cost (``paper/end-effector``,
    slave inertia and damping drawn): the records' exact-step matrices (eq. 38-39, 48)
    are most of what is left."""
    return base._replace(world=base.world._replace(P=world_params(sc)))


def has_transducers(sc) -> bool:
    """Whether a scenario's hydraulic slave has pressure transducers
    (``[hydraulic.transducers]``)."""
    return sc.hydraulic is not None and sc.hydraulic.transducers is not None
