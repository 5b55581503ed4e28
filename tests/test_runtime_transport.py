"""benchmarks/transport.py, bounded: one second at 1 kHz per transport installed, one
idle gap. It checks the measurement, not the speed (no timed unit tests; the 60 s table
is in the README): every message is accounted for, latencies are positive (both
processes read one CLOCK_MONOTONIC) and ordered, and no message takes a second."""

import numpy as np
import pytest

from benchmarks.transport import TRANSPORTS, available, measure

SECONDS = 1.0
#: No message on loopback may take this long [us] (a lost clock or a stuck receiver).
MAX_LATENCY_US = 1e6


@pytest.mark.parametrize("name", TRANSPORTS)
def test_transport_measurement(name):
    if not available(name):
        pytest.skip(f"{name} is not installed (the transport extra)")
    r = measure(name, seconds=SECONDS, gaps=1, gap_s=0.2)
    assert r["sent"] == round(SECONDS * 1000)
    assert 0 < r["received"] <= r["sent"] - r["dropped_at_send"]
    q = [r["p50_us"], r["p99_us"], r["p99.9_us"], r["max_us"]]
    assert 0 < q[0] and np.all(np.diff(q) >= 0) and q[-1] < MAX_LATENCY_US
    if name == "udp":  # a datagram on loopback is lost only when a buffer is full
        assert r["received"] == r["sent"] and r["gaps_received"] == 1
    if r["gaps_received"]:
        assert 0 < r["after_gap_max_us"] < MAX_LATENCY_US


def test_realtime_measurement_reports_the_policy_and_gives_it_back():
    """--realtime: each side says what the OS allowed (SCHED_FIFO may be refused, as
    on an unprivileged CI runner: then the notes say why); the benchmark's own process
    ends on the scheduling policy and CPUs it had."""
    import os

    before = os.sched_getscheduler(0), os.sched_getaffinity(0)
    r = measure("udp", seconds=0.2, gaps=1, gap_s=0.05, realtime=True)
    assert (os.sched_getscheduler(0), os.sched_getaffinity(0)) == before
    for side in ("receiver", "sender"):
        rt = r["realtime"][side]
        assert isinstance(rt["sched_fifo"], bool)
        assert rt["sched_fifo"] or rt["notes"]
    assert r["received"] == r["sent"]
