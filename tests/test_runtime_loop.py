"""The real-time loop on a simulated clock: absolute deadlines, overruns without catch-up
bursts, the garbage collector frozen, nothing kept per period; and the device contract."""

import gc
import tracemalloc

import numpy as np
import pytest

from smcspo.runtime.devices import SimulatedSlaveDevice, check_device
from smcspo.runtime.loop import LoopStats, SimulatedClock, realtime_setup, run_loop


def test_periods_are_paced_on_absolute_deadlines():
    clock = SimulatedClock(5.0)
    costs = np.random.default_rng(0).uniform(1e-4, 9e-4, 1000)
    starts = []

    def step(now):
        starts.append(now)
        clock.spend(costs[len(starts) - 1])

    st = run_loop(step, 1e-3, clock, 1000)
    # every start on the grid t0 + k dt, whatever the work took: no drift
    np.testing.assert_allclose(np.array(starts) - 5.0, np.arange(1000) * 1e-3, atol=1e-9)
    assert st.overruns == 0 and st.summary(1e-3)["period_us"]["max"] == pytest.approx(1000)


def test_an_overrun_is_counted_and_not_caught_up_with_a_burst():
    clock = SimulatedClock()
    starts = []

    def step(now):
        starts.append(now)
        clock.spend(3.5e-3 if len(starts) == 10 else 2e-4)  # one period takes 3.5 ms

    st = run_loop(step, 1e-3, clock, 30)
    gaps = np.diff(starts)
    assert st.overruns == 1 and st.skipped == 3
    assert gaps.min() >= 1e-3 - 1e-12  # never two periods closer than one period
    # after the overrun, back on the grid: the next deadline ahead (t = 13 ms)
    assert starts[10] == pytest.approx(13e-3)
    np.testing.assert_allclose(np.diff(starts[10:]), 1e-3)


def test_the_garbage_collector_is_frozen_inside_and_restored_after():
    clock = SimulatedClock()
    seen = []
    run_loop(lambda now: seen.append(gc.isenabled()) or clock.spend(1e-4), 1e-3, clock, 5)
    assert seen == [False] * 5 and gc.isenabled() and gc.get_freeze_count() == 0


def test_the_loop_keeps_nothing_per_period():
    clock = SimulatedClock()

    def step(now):
        clock.spend(1e-4)

    for n in (2000, 20000):
        stats = LoopStats(n)
        tracemalloc.start()
        before = tracemalloc.take_snapshot()
        run_loop(step, 1e-3, clock, n, stats)
        after = tracemalloc.take_snapshot()
        tracemalloc.stop()
        grown = sum(s.size_diff for s in after.compare_to(before, "filename"))
        assert grown < 4096, (n, grown)  # the same few bytes for 2e3 and 2e4 periods


def test_the_loop_ends_when_the_step_says_so():
    clock = SimulatedClock()
    st = run_loop(lambda now: now >= 4.5e-3, 1e-3, clock, 100)
    assert st.n == 6


def test_realtime_setup_reports_what_the_os_allowed():
    """SCHED_FIFO and the CPU asked for, or the reason each was refused; the test
    process gets its own policy and CPUs back."""
    import os

    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    cpus = os.sched_getaffinity(0)
    cpu = max(cpus)
    try:
        r = realtime_setup(priority=1, cpu=cpu)
    finally:
        os.sched_setscheduler(0, policy, param)
        os.sched_setaffinity(0, cpus)
    assert isinstance(r["sched_fifo"], bool)
    assert r["sched_fifo"] or any("SCHED_FIFO" in n for n in r["notes"])
    assert r["affinity"] == [cpu] or any("affinity" in n for n in r["notes"])


def test_the_parts_spread_over_the_cpus_a_station_beside_its_device():
    import os

    from smcspo.runtime.processes import ROLES, part_cpu

    cpus = sorted(os.sched_getaffinity(0))
    got = {r: part_cpu(r) for r in ROLES}
    assert set(got.values()) <= set(cpus)
    assert len(set(got.values())) == min(len(cpus), len(ROLES))
    if len(cpus) == 2:
        assert got["master"] == got["device-master"] != got["slave"] == got["device-slave"]


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t

    def sleep(self, s):
        self.t += s


def test_the_simulated_device_meets_the_contract():
    c = _Clock()
    rows = check_device(SimulatedSlaveDevice(clock=c), sleep=c.sleep)
    assert [r for r in rows if not r[1]] == []
    assert len(rows) == 11


class _Reckless(SimulatedSlaveDevice):
    """A device that applies whatever it is written, NaN and disabled alike."""

    def write(self, commands, brake=False):
        self.commands[:] = commands
        self._last_write = self.now()

    def safe(self, now):
        return False


def test_the_contract_checker_catches_a_reckless_device():
    c = _Clock()
    rows = check_device(_Reckless(clock=c), sleep=c.sleep)
    failed = {r[0] for r in rows if not r[1]}
    assert {"NaN command refused", "disabled after disable", "own watchdog"} <= failed
