"""benchmarks/soak.py, bounded and in simulated time: the whole system's periods in the
runtime's loop, with a slow period every ``SLOW_EVERY``; the soak counts exactly those
as overruns, skips the deadlines they missed (no burst of periods to catch up), and
draws the period histogram."""

import numpy as np
import pytest

from benchmarks.soak import PERIOD_S, histogram_figure, soak
from smcspo.runtime.loop import SimulatedClock

SECONDS = 2.0
SLOW_EVERY = 100
SLOW_S = 1.5e-3


def test_the_soak_counts_overruns_and_does_not_catch_up(tmp_path):
    clock = SimulatedClock()

    def work(k):
        if k % SLOW_EVERY == SLOW_EVERY - 1:
            clock.spend(SLOW_S)

    stats, _ = soak(SECONDS, clock=clock, work=work)
    n = round(SECONDS / PERIOD_S)
    assert stats.n == n
    assert stats.overruns == n // SLOW_EVERY
    assert stats.skipped == n // SLOW_EVERY  # each slow period misses one deadline
    p = stats.period_s[1:stats.n]
    # a period after a slow one lasts two; none is shorter than one (no burst)
    assert p.min() == pytest.approx(PERIOD_S, abs=1e-12)
    assert np.sum(np.isclose(p, 2 * PERIOD_S)) == n // SLOW_EVERY - (1 if n % SLOW_EVERY == 0 else 0)
    s = stats.summary(PERIOD_S)
    assert s["period_us"]["p50"] == pytest.approx(1000.0)
    assert s["period_us"]["max"] == pytest.approx(2000.0)
    histogram_figure(stats, tmp_path / "soak.png", "test")
    assert (tmp_path / "soak.png").stat().st_size > 1000
