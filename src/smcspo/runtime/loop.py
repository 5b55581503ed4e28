"""The real-time loop: one step per period, paced against absolute deadlines on an
injected clock.

- The next deadline is the last one plus the period (never "now plus the period", which
  would let the jitter accumulate); the loop sleeps until shortly before it, then spins.
- A period whose work ends past the next deadline is an overrun: counted, and the loop
  goes on at the next deadline still ahead (the missed ones are skipped, not caught up
  with a burst of periods).
- The garbage collector is frozen and disabled inside the loop (everything made before
  it is moved out of its reach); the loop's own bookkeeping writes into arrays made
  before it starts.
- :func:`realtime_setup` asks the OS for SCHED_FIFO and a CPU and reports what it
  allowed.

The clock is injected: :class:`MonotonicClock` on the wall clock, :class:`SimulatedClock`
in the tests, which never sleep.
"""

from __future__ import annotations

import gc
import os
import time
from typing import Callable

import numpy as np


class MonotonicClock:
    """``time.monotonic`` (CLOCK_MONOTONIC, shared by the processes of one machine), or
    the ``source`` given (``time.time`` between machines synchronised by PTP);
    :meth:`sleep_until` sleeps until ``spin_s`` before the deadline, then spins."""

    def __init__(self, spin_s: float = 2e-4, source: Callable[[], float] = time.monotonic):
        self.spin_s = spin_s
        self.now = source

    def sleep_until(self, deadline: float) -> None:
        now = self.now
        left = deadline - now()
        if left > self.spin_s:
            time.sleep(left - self.spin_s)
        while now() < deadline:
            pass


class SimulatedClock:
    """A clock that moves only when told: :meth:`sleep_until` jumps to the deadline,
    :meth:`spend` advances by the time a piece of work is taken to cost."""

    def __init__(self, t0: float = 0.0):
        self.t = float(t0)

    def now(self) -> float:
        return self.t

    def sleep_until(self, deadline: float) -> None:
        if deadline > self.t:
            self.t = deadline

    def spend(self, seconds: float) -> None:
        self.t += seconds


class LoopStats:
    """What a loop measured, in arrays made before it runs: each period's length (start
    to start) [s] and its work's duration [s], overruns and the deadlines skipped."""

    def __init__(self, n: int):
        self.period_s = np.zeros(n)
        self.work_s = np.zeros(n)
        self.n = 0
        self.overruns = 0
        self.skipped = 0

    def summary(self, nominal_s: float) -> dict:
        """p50, p99, p99.9 and max of the period and of the work [us], overruns."""
        p = self.period_s[1:self.n]  # the first has no predecessor
        w = self.work_s[:self.n]
        out = {"periods": int(self.n), "nominal_us": nominal_s * 1e6,
               "overruns": int(self.overruns), "skipped_deadlines": int(self.skipped)}
        for name, a in (("period", p), ("work", w)):
            if a.size:
                q = np.percentile(a, [50, 99, 99.9]) * 1e6
                out[name + "_us"] = {"p50": float(q[0]), "p99": float(q[1]),
                                     "p99.9": float(q[2]), "max": float(a.max() * 1e6)}
        return out


def run_loop(step: Callable[[float], bool | None], period_s: float, clock, n_periods: int,
             stats: LoopStats | None = None) -> LoopStats:
    """Call ``step(now)`` once per period for up to ``n_periods`` periods (it returns
    True to end the loop), paced on ``clock`` (module docstring)."""
    stats = stats or LoopStats(n_periods)
    now, sleep_until = clock.now, clock.sleep_until
    periods, works = stats.period_s, stats.work_s
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        deadline = now()
        last = deadline
        for k in range(n_periods):
            sleep_until(deadline)
            start = now()
            periods[k] = start - last
            last = start
            done = step(start)
            end = now()
            works[k] = end - start
            stats.n = k + 1
            if done:
                break
            deadline += period_s
            if end > deadline:  # overrun: go on at the next deadline ahead, no burst
                stats.overruns += 1
                missed = int((end - deadline) // period_s) + 1
                stats.skipped += missed
                deadline += missed * period_s
    finally:
        gc.enable()
        gc.unfreeze()
    return stats


def realtime_setup(priority: int = 80, cpu: int | None = None) -> dict:
    """Ask for SCHED_FIFO at ``priority`` and, with ``cpu``, to run on that CPU only;
    returns what the OS allowed (for timing.json): ``{"sched_fifo": bool, "affinity":
    list or None, "notes": [...]}``."""
    out: dict = {"sched_fifo": False, "affinity": None, "notes": []}
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        out["sched_fifo"] = True
    except (PermissionError, OSError, AttributeError) as e:
        out["notes"].append(f"SCHED_FIFO refused: {e} (needs CAP_SYS_NICE or an rtprio limit)")
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
        except (OSError, AttributeError, ValueError) as e:
            out["notes"].append(f"affinity to CPU {cpu} refused: {e}")
    try:
        out["affinity"] = sorted(os.sched_getaffinity(0))
    except AttributeError:
        pass
    return out
