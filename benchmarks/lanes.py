"""What several runs in SIMD lanes would buy a sweep, measured on one piece of the period.

``python -m benchmarks.lanes [--lanes 8,64] [--periods 30000] [--repeats 7] [--out FILE]``

The piece: the slave joint's SPO (eq. 9-11) and SMCSPO law (eq. 26 with eq. 8), the
project's own inline kernels (:func:`smcspo.control.spo.spo_rhs`,
:func:`smcspo.control.sliding_mode.smcspo_control`), driving a second-order joint
(Euler steps) along a reference of its own per run, for ``L`` runs whose nominal
inertia and damping differ (a mismatch sweep's shape). It is about a third of a control
period's arithmetic on the identified slave (docs/performance.md: the slave station is
the largest part). Three shapes of the same arithmetic:

- ``sequential``: run after run, each run's periods in turn: what a sweep does today;
- ``lanes``: all runs advanced period by period, the innermost loop over the runs, the
  state a structure of arrays (one array per state, a run's entry in each) and each
  run's parameters a tuple built from those arrays;
- ``lanes, records``: the same with each run's parameters a ``SPO_PARAMS`` /
  ``SMC_PARAMS`` record (an array of structures, as the stations' parameters are).

each compiled with Numba's default ``error_model="python"`` (a division checks its
divisor for zero and raises, as the project's kernels do) and with
``error_model="numpy"`` (IEEE: no check). Printed: ns per run and period, the speed-up
over ``sequential`` of the same error model, and the largest difference of the final
states from ``sequential``'s (the lanes do the same operations in the same order: 0).
Medians of ``--repeats``, the shapes timed in turn within each repeat; the machine is
shared, so read the ratios.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections import namedtuple
from pathlib import Path

import numpy as np
from numba import njit

from smcspo.control.params import SMC_PARAMS, SPO_PARAMS
from smcspo.control.sliding_mode import smcspo_control
from smcspo.control.spo import spo_rhs

SP = namedtuple("SP", "k1 k2 alpha3 eps0 J B g_amp g_phase")
SM = namedtuple("SM", "c K e")
#: The state rows of ``X``: joint angle, rate, and the observer's three states.
N_STATE = 5


def _sequential(P, M, X, n, dt):
    """Run after run (``P``, ``M``: parameter rows by run; ``X``: state rows by run)."""
    for r in range(X.shape[1]):
        sp = SP(P[0, r], P[1, r], P[2, r], P[3, r], P[4, r], P[5, r], 0.0, 0.0)
        smc = SM(M[0, r], M[1, r], M[2, r])
        J_t, B_t, a = P[6, r], P[7, r], P[8, r]
        x1, x2, h1, h2, h3 = X[0, r], X[1, r], X[2, r], X[3, r], X[4, r]
        for i in range(n):
            t = i * dt
            u = smcspo_control(sp, smc, h1, h2, h3, x1, a * t * (30.0 - t),
                               a * (30.0 - 2.0 * t), -2.0 * a)
            d1, d2, d3 = spo_rhs(sp, h1, h2, h3, x1, u)
            h1, h2, h3 = h1 + dt * d1, h2 + dt * d2, h3 + dt * d3
            x2 = x2 + dt * (u - B_t * x2) / J_t
            x1 = x1 + dt * x2
        X[0, r], X[1, r], X[2, r], X[3, r], X[4, r] = x1, x2, h1, h2, h3


@njit(inline="always")
def _lane_period(sp, smc, P, X, r, t, dt):
    """One period of run ``r`` in the lanes' arrays (inlined: it takes its caller's
    error model)."""
    J_t, B_t, a = P[6, r], P[7, r], P[8, r]
    x1, x2, h1, h2, h3 = X[0, r], X[1, r], X[2, r], X[3, r], X[4, r]
    u = smcspo_control(sp, smc, h1, h2, h3, x1, a * t * (30.0 - t),
                       a * (30.0 - 2.0 * t), -2.0 * a)
    d1, d2, d3 = spo_rhs(sp, h1, h2, h3, x1, u)
    X[2, r], X[3, r], X[4, r] = h1 + dt * d1, h2 + dt * d2, h3 + dt * d3
    x2 = x2 + dt * (u - B_t * x2) / J_t
    X[1, r] = x2
    X[0, r] = x1 + dt * x2


def _lanes(P, M, X, n, dt):
    """All runs period by period, the runs the innermost loop."""
    for i in range(n):
        t = i * dt
        for r in range(X.shape[1]):
            _lane_period(SP(P[0, r], P[1, r], P[2, r], P[3, r], P[4, r], P[5, r], 0.0, 0.0),
                         SM(M[0, r], M[1, r], M[2, r]), P, X, r, t, dt)


def _lanes_records(R, S, P, X, n, dt):
    """:func:`_lanes` with each run's parameters a record (``R[r]``, ``S[r]``)."""
    for i in range(n):
        t = i * dt
        for r in range(X.shape[1]):
            _lane_period(R[r], S[r], P, X, r, t, dt)


def runs(L: int, seed: int = 0):
    """Parameters of ``L`` runs: the end effector's observer and sliding mode of
    ``paper/end-effector`` (Table 3) and its identified joint (J 303.26 kg m^2, B 17355.5
    N m s/rad), the nominal inertia and damping drawn ×0.8-1.25, each run its own
    reference amplitude (peaks of 11-34 deg at 15 s). ``(P, M, R, S)``: rows by run, and
    the same as records."""
    rng = np.random.default_rng(seed)
    J, B = 303.26, 17355.5
    P = np.empty((9, L))
    P[0], P[1], P[2], P[3] = 0.6806784082777885, 8.848819307611251, 4.08, np.deg2rad(1.0)
    P[4], P[5] = J * rng.uniform(0.8, 1.25, L), B * rng.uniform(0.8, 1.25, L)
    P[6], P[7], P[8] = J, B, rng.uniform(0.00085, 0.0026, L)
    M = np.empty((3, L))
    M[0], M[1], M[2] = 13.0, np.deg2rad(25.0), np.deg2rad(1.0)
    R, S = np.zeros(L, SPO_PARAMS), np.zeros(L, SMC_PARAMS)
    for k, f in enumerate(("k1", "k2", "alpha3", "eps0", "J", "B")):
        R[f] = P[k]
    for k, f in enumerate(("c", "K", "e")):
        S[f] = M[k]
    return P, M, R, S


def measure(lanes=(8, 64), periods: int = 30000, repeats: int = 7) -> list[dict]:
    """One row per (lanes, error model, shape): ``ns`` per run and period, ``speedup``
    over ``sequential`` of the same error model, ``max_abs_diff`` of the final states
    from ``sequential``'s, ``max_abs_state`` the largest final state."""
    dt = 1e-3
    out = []
    for em in ("python", "numpy"):
        kernels = {name: njit(error_model=em)(f) for name, f in (
            ("sequential", _sequential), ("lanes", _lanes), ("lanes, records", _lanes_records))}
        for L in lanes:
            P, M, R, S = runs(L)
            args = {"sequential": (P, M), "lanes": (P, M), "lanes, records": (R, S, P)}
            final, times = {}, {name: [] for name in kernels}
            for name, k in kernels.items():
                k(*args[name], np.zeros((N_STATE, L)), 10, dt)  # compile
            for _ in range(repeats):  # the shapes in turn, so that the load hits all alike
                for name, k in kernels.items():
                    X = np.zeros((N_STATE, L))
                    t0 = time.perf_counter()
                    k(*args[name], X, periods, dt)
                    times[name].append(time.perf_counter() - t0)
                    final[name] = X
            ns = {name: statistics.median(t) / (periods * L) * 1e9 for name, t in times.items()}
            for name in kernels:
                out.append({"lanes": L, "error_model": em, "shape": name, "ns": ns[name],
                            "speedup": ns["sequential"] / ns[name],
                            "max_abs_diff": float(np.max(np.abs(final[name]
                                                                - final["sequential"]))),
                            "max_abs_state": float(np.max(np.abs(final[name])))})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.lanes",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--lanes", default="8,64", help="runs advanced together, comma-separated")
    ap.add_argument("--periods", type=int, default=30000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    try:
        lanes = tuple(int(v) for v in a.lanes.split(","))
        if min(lanes) < 1 or a.periods < 1 or a.repeats < 1:
            raise ValueError
    except ValueError:
        print(f"--lanes {a.lanes!r}, --periods {a.periods}, --repeats {a.repeats}: "
              "positive integers expected", file=sys.stderr)
        return 2
    rows = measure(lanes, a.periods, a.repeats)
    print(f"{'lanes':>5s}  {'error model':11s}  {'shape':15s}  {'ns a run-period':>15s}  "
          f"{'speed-up':>8s}  {'max |diff|':>10s}")
    for r in rows:
        print(f"{r['lanes']:5d}  {r['error_model']:11s}  {r['shape']:15s}  {r['ns']:15.2f}  "
              f"{r['speedup']:8.2f}  {r['max_abs_diff']:10.1e}")
    if a.out is not None:
        a.out.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
