"""A validated scenario compiled into the world's arrays: the plants as built, the
operator's intention, the environment, the sensors' noise draws and the initial state.

Degrees from the file become radians here. The world's numbers are the truth the
controllers estimate: the identified plants are the controllers' models times the
scenario's ``[mismatch]``, the hydraulic slave is ``[hydraulic.*]`` as built (the
datasheet sections with ``[hydraulic.oil]`` and ``[hydraulic.variation]``).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from smcspo import hydraulic_params as hp
from smcspo.world.environment import ABOVE, BELOW, SINE, STEP
from smcspo.world.hydraulics import N_Z, hydraulic_slave_rest_state
from smcspo.world.integrators.exact import exact_step_matrices
from smcspo.world.operator import LINEAR, MIN_JERK
from smcspo.world.params import N_INTEG, N_X, WORLD_JOINT, X_TH_M, X_TH_S, X_Z
from smcspo.world.sensors import standard_normal_draws
from smcspo.paper import JOINTS, N_JOINTS
from smcspo.units import DEG

#: Rate bound beyond which a joint is taken to have diverged [rad/s] (about 2900 deg/s).
OMEGA_MAX = 50.0
#: Angle margin beyond the joint range before a state is taken as diverged [rad].
ANGLE_MARGIN = math.pi / 2
#: A joint range of at least a full turn has no end stops (it turns freely) [deg].
FULL_TURN_DEG = 360.0


class World(NamedTuple):
    """The world of a run, as plain arrays (internal units)."""

    #: (3,) ``WORLD_JOINT`` records (read-only)
    P: np.ndarray
    #: the hydraulic slave's ``CYL_PARAMS[2]`` and ``SUP_PARAMS[1]``; None on the
    #: identified slave (the kernels then prune the hydraulic branches when compiled)
    cyl: np.ndarray | None
    sup: np.ndarray | None
    #: the operator's intended motion (:mod:`smcspo.world.operator`)
    knot_t: np.ndarray
    knot_q: np.ndarray
    knot_n: np.ndarray
    knot_kind: np.ndarray
    #: (N, 5) obstacles and (M, 7) injected torques (:mod:`smcspo.world.environment`)
    obstacles: np.ndarray
    disturbances: np.ndarray
    #: initial state ``x`` (:data:`smcspo.world.params.X_TH_M` ...) and the adaptive
    #: integrator's ``integ``
    x0: np.ndarray
    integ0: np.ndarray
    #: standard normal draws of the sensors, one row ``[master x3, slave x3]`` per
    #: period (one row of zeros for noise-free sensors)
    noise: np.ndarray


def world_params(sc) -> np.ndarray:
    """The per-joint ``WORLD_JOINT`` records of a scenario (read-only)."""
    P = np.zeros(N_JOINTS, WORLD_JOINT)
    mm = sc.mismatch
    P["J_m"] = np.multiply(sc.master.inertia, mm.master_inertia)
    P["B_m"] = np.multiply(sc.master.damping, mm.master_damping)
    P["J_s"] = np.multiply(sc.slave.inertia, mm.slave_inertia)
    P["B_s"] = np.multiply(sc.slave.damping, mm.slave_damping)
    P["K_h"] = sc.operator.stiffness
    P["B_h"] = sc.operator.damping
    P["noise_std"] = np.multiply(sc.sensors.noise_std_deg, DEG)
    P["resolution"] = np.multiply(sc.sensors.resolution_deg, DEG)
    P["torque_noise_std"] = sc.sensors.torque_noise_std_Nm
    tc = sc.hydraulic.transducers if sc.hydraulic is not None else None
    if tc is not None:  # the cylinder joints' pressure transducers [bar -> Pa]
        P["p_declared"][1:] = 1.0
        P["p_noise_std"][1:] = np.multiply(tc.noise_std_bar, hp.BAR)
        P["p_resolution"][1:] = np.multiply(tc.resolution_bar, hp.BAR)
    P["th_lo"] = np.multiply(sc.slave.min_deg, DEG) - ANGLE_MARGIN
    P["th_hi"] = np.multiply(sc.slave.max_deg, DEG) + ANGLE_MARGIN
    P["om_max"] = OMEGA_MAX
    _, _, P["stop_lo_m"], P["stop_hi_m"] = end_stop_angles(sc)
    P["k_stop_m"] = sc.master.end_stop_stiffness
    P["b_stop_m"] = sc.master.end_stop_damping
    P["F_m"], P["H_m"] = device_steps(tuple(P["J_m"]), tuple(P["B_m"] + P["B_h"]),
                                      tuple(P["K_h"]), sc.dt_s)
    P["F_s"], P["H_s"] = device_steps(tuple(P["J_s"]), tuple(P["B_s"]), (0.0,) * N_JOINTS,
                                      sc.dt_s)
    P.flags.writeable = False
    return P


@functools.lru_cache(maxsize=16)
def device_steps(J: tuple, B: tuple, K: tuple, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(F, H)`` of one device's three joints (:func:`exact_step_matrices`, read-only),
    kept for the next runs: a sweep that varies the slave leaves the master's alone
    (the master's, with the hand's stiffness, is a matrix exponential; the slave's is in
    closed form). Each joint's matrices are computed from its own ``J, B, K`` alone, so
    they are the same, bit for bit, whether the joints are computed together with others
    or not (tests/test_integrators.py)."""
    F, H = exact_step_matrices(np.array(J), np.array(B), np.array(K), dt)
    F.flags.writeable = False
    H.flags.writeable = False
    return F, H


def operator_knots(sc):
    """Knot tables of the operator's intended motion (moves and CSV replay)."""
    rows: list[tuple[np.ndarray, np.ndarray, int]] = [
        (np.zeros(1), np.zeros(1), MIN_JERK) for _ in JOINTS]
    for mv in sc.operator.moves:
        j = JOINTS.index(mv.joint)
        rows[j] = (np.asarray(mv.times_s, float), np.multiply(mv.angles_deg, DEG), MIN_JERK)
    rp = sc.operator.replay
    if rp is not None:
        for name, angles in rp.theta_m_deg.items():
            j = JOINTS.index(name)
            rows[j] = (np.asarray(rp.t, float), np.multiply(angles, DEG), LINEAR)
    width = max(len(r[0]) for r in rows)
    knot_t = np.zeros((N_JOINTS, width))
    knot_q = np.zeros((N_JOINTS, width))
    knot_n = np.zeros(N_JOINTS, np.int64)
    knot_kind = np.zeros(N_JOINTS, np.int64)
    for j, (t, q, kind) in enumerate(rows):
        knot_t[j, : len(t)] = t
        knot_q[j, : len(q)] = q
        knot_n[j] = len(t)
        knot_kind[j] = kind
    return knot_t, knot_q, knot_n, knot_kind


def environment_tables(sc):
    """Obstacle and disturbance tables (see :mod:`smcspo.world.environment`)."""
    obstacles = np.array(
        [(JOINTS.index(o.joint), o.position_deg * DEG, ABOVE if o.side == "above" else BELOW,
          o.stiffness, o.damping) for o in sc.environment.obstacles], float).reshape(-1, 5)
    disturbances = np.array(
        [(JOINTS.index(d.joint), SINE if d.kind == "sine" else STEP, d.amplitude_Nm,
          d.frequency_hz or 0.0, d.start_s, math.inf if d.end_s is None else d.end_s,
          (d.phase_deg or 0.0) * DEG) for d in sc.disturbances], float).reshape(-1, 7)
    return obstacles, disturbances


def end_stop_angles(sc) -> tuple[np.ndarray, ...]:
    """``(lo_s, hi_s, lo_m, hi_m)``: where the slave's and the master's end stops are, per
    joint [rad]: ``end_stop_margin_deg`` beyond each device's range (the master's is the
    slave's unless ``[master]`` gives one); infinite on a joint whose range spans a full
    turn (:data:`FULL_TURN_DEG`), which has none."""
    out = []
    for dev, lo, hi in (
            (sc.slave, sc.slave.min_deg, sc.slave.max_deg),
            (sc.master, sc.slave.min_deg if sc.master.min_deg is None else sc.master.min_deg,
             sc.slave.max_deg if sc.master.max_deg is None else sc.master.max_deg)):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        free = hi - lo >= FULL_TURN_DEG
        out.append(np.where(free, -np.inf, (lo - dev.end_stop_margin_deg) * DEG))
        out.append(np.where(free, np.inf, (hi + dev.end_stop_margin_deg) * DEG))
    return tuple(out)


def end_stops(sc) -> np.ndarray:
    """The slave's end stops as obstacle rows (:mod:`smcspo.world.environment`): a stiff,
    damped, one-sided wall ``end_stop_margin_deg`` below ``min_deg`` and one as far above
    ``max_deg`` on every joint.
    A joint that reaches one stops there, and the run goes on (the summary's
    ``end_stop_s``); only a state beyond ``ANGLE_MARGIN`` past its range is divergence.
    A joint whose range spans a full turn (the base's 0-360 deg) turns freely: no stops."""
    s = sc.slave
    lo, hi, _, _ = end_stop_angles(sc)
    rows = []
    for j in range(N_JOINTS):
        if not np.isfinite(lo[j]):
            continue
        k, b = s.end_stop_stiffness[j], s.end_stop_damping[j]
        rows.append((j, lo[j], BELOW, k, b))
        rows.append((j, hi[j], ABOVE, k, b))
    return np.array(rows, float).reshape(-1, 5)


def hydraulic_records(sc) -> tuple[np.ndarray, np.ndarray]:
    """``(cyl, sup)`` of a scenario's hydraulic slave as built (its datasheet with the
    oil's temperature and the valves' variations, :func:`smcspo.hydraulic_params.
    as_built_from_scenario`): plain structured arrays of the module's own dtypes (a
    ``np.recarray``, or a fresh dtype object per run, misses Numba's fast argument
    dispatch)."""
    cyl, sup = hp.compile_hydraulic_params(hp.as_built_from_scenario(sc))
    return (cyl.view(np.ndarray).view(hp.CYL_PARAMS), sup.view(np.ndarray).view(hp.SUP_PARAMS))


#: Largest draw table :func:`sensor_draws` keeps for the next run [bytes] (a 30 s run at
#: 1 kHz: 1.4 MB).
DRAWS_KEPT_BYTES = 16 << 20
_draws_kept: dict[tuple[int, int, int], np.ndarray] = {}


def sensor_draws(seed: int, n_steps: int, cols: int = 2 * N_JOINTS) -> np.ndarray:
    """``(n_steps, cols)`` standard normal draws of the sensors (:func:`noise_columns`)
    from ``numpy.random.default_rng(seed)``.

    The draws depend on the seed, the length and the columns only, so the runs of a sweep (which
    vary other fields) share one table: the last one of at most
    :data:`DRAWS_KEPT_BYTES` is kept and given again, not drawn again (0.65 ms a 30 s
    run). The kernels only read it; it is left writeable (a read-only array is another
    Numba type, another compile of every kernel)."""
    key = (seed, n_steps, cols)
    noise = _draws_kept.get(key)
    if noise is None:
        noise = np.empty((n_steps, cols))
        standard_normal_draws(np.random.default_rng(seed), noise)
        _draws_kept.clear()
        if noise.nbytes <= DRAWS_KEPT_BYTES:
            _draws_kept[key] = noise
    return noise


def noise_columns(sc) -> int:
    """Standard normal draws per period: 0 for noise-free sensors, 6 for noisy angle
    sensors ``[master x3, slave x3]``, 12 when the torque sensors are noisy too
    (:func:`smcspo.world.sensors.sense_torques` reads columns 6-11), 16 when the
    hydraulic slave's pressure transducers are noisy (``[hydraulic.transducers]``,
    :func:`smcspo.world.sensors.sense_pressures` reads columns 12-15)."""
    tc = sc.hydraulic.transducers if sc.hydraulic is not None else None
    if tc is not None and any(v > 0.0 for v in tc.noise_std_bar):
        return 4 * N_JOINTS + 4
    if any(v > 0.0 for v in sc.sensors.torque_noise_std_Nm):
        return 4 * N_JOINTS
    return 2 * N_JOINTS if any(v > 0.0 for v in sc.sensors.noise_std_deg) else 0


def compile_world(sc, start: np.ndarray) -> World:
    """The world of a scenario, at rest at the angles ``start`` [rad] (both devices).

    The hydraulic slave starts with its spools centred and its chambers holding the
    links' gravity (:func:`smcspo.world.hydraulics.hydraulic_slave_rest_state`). Sensor
    noise draws come from ``numpy.random.default_rng(seed)``.
    """
    P = world_params(sc)
    knot_t, knot_q, knot_n, knot_kind = operator_knots(sc)
    obstacles, disturbances = environment_tables(sc)
    obstacles = np.vstack([obstacles, end_stops(sc)])
    hydraulic = sc.slave.model == "hydraulic"
    x0 = np.zeros(N_X + (N_Z if hydraulic else 0))
    x0[X_TH_M:X_TH_M + N_JOINTS] = start
    x0[X_TH_S:X_TH_S + N_JOINTS] = start
    cyl = sup = None
    if hydraulic:
        cyl, sup = hydraulic_records(sc)
        hydraulic_slave_rest_state(cyl, sup, x0[X_TH_S:X_TH_S + N_JOINTS], x0[X_Z:])
    n_steps = int(round(sc.duration_s * sc.control_rate_hz))
    cols = noise_columns(sc)
    if cols:
        noise = sensor_draws(int(sc.seed), n_steps, cols)
    else:
        noise = np.zeros((1, 2 * N_JOINTS))
    return World(P, cyl, sup, knot_t, knot_q, knot_n, knot_kind, obstacles, disturbances,
                 x0, np.zeros(N_INTEG), noise)
