"""The channel between the stations (issue 13): delay in whole periods, jitter and loss
drawn from the seed, sequence numbers, the passivity of the two-port, and the bisection
for ``delay_max_s``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from smcspo.analysis.delay import bisect_periods, contact_verdict, delay_margin
from smcspo.config import load_scenario
from smcspo.errors import ScenarioError
from smcspo.sim.channel import (
    compile_link, link_to_master, link_to_slave, wave_master, wave_slave,
)
from smcspo.sim.params import CHANNEL

SCENARIO = "paper/link2-contact"


def _link(overrides, duration_s=20.0):
    sc = load_scenario(SCENARIO, overrides={"duration_s": duration_s, **overrides})
    n = int(round(sc.duration_s * sc.control_rate_hz))
    return sc, compile_link(sc, np.zeros(3), n), n


@njit(cache=False)
def _drive(link, ch, obs, dt, n, seq_s, seq_m):
    """Both directions for ``n`` periods, each station sending sequence number k + 1 in
    period k; what each receiver holds after its delivery."""
    c = ch[0]
    for k in range(n):
        c.master_sent.seq = k + 1
        c.master_sent.xhat1_m[0] = k
        link_to_slave(link, c, dt)
        seq_s[k] = c.slave_received.seq
        c.slave_sent.seq = k + 1
        c.slave_sent.tau_e_hat[0] = 0.0
        link_to_master(link, c, obs, dt)
        seq_m[k] = c.master_received.seq


def _delivered(link, n, dt=1e-3):
    ch = np.zeros(1, CHANNEL)
    seq_s, seq_m = np.zeros(n, np.int64), np.zeros(n, np.int64)
    _drive(tuple(link.fresh()), ch, np.zeros((3, 3)), dt, n, seq_s, seq_m)
    return seq_s, seq_m


def test_delay_shifts_a_message_by_exactly_d_periods():
    """A message sent in period k is held by the slave from period k + d on, and by the
    master from the end of period k + d (it sees it in k + d + 1): with d = 0 the
    ideal channel's timing."""
    for d_ms, d_sm in ((0, 0), (150, 40)):
        sc, link, n = _link({"channel.to_slave.delay_s": d_ms * 1e-3,
                             "channel.to_master.delay_s": d_sm * 1e-3}, duration_s=1.0)
        seq_s, seq_m = _delivered(link, n)
        k = np.arange(n)
        np.testing.assert_array_equal(seq_s, np.where(k >= d_ms, k - d_ms + 1, 0))
        np.testing.assert_array_equal(seq_m, np.where(k >= d_sm, k - d_sm + 1, 0))


def test_loss_and_jitter_reproducible_for_a_seed_and_as_stated():
    over = {"channel.delay_s": 0.02, "channel.jitter_s": 0.01, "channel.loss": 0.1,
            "channel.to_master.loss_burst_s": 0.05}
    _, a, n = _link(over)
    _, b, _ = _link(over)
    _, c, _ = _link({**over, "seed": 1})
    for x, y, z in ((a.sched_to_slave, b.sched_to_slave, c.sched_to_slave),
                    (a.sched_to_master, b.sched_to_master, c.sched_to_master)):
        np.testing.assert_array_equal(x, y)
        assert not np.array_equal(x, z)
    # to_slave: Bernoulli 10 %, jitter uniform on [0, 10] periods after the 20
    s = a.sched_to_slave
    lost = s < 0
    assert abs(lost.mean() - 0.1) < 4 * math.sqrt(0.1 * 0.9 / n)
    got = s[~lost]
    assert got.min() == 20 and got.max() == 30
    assert abs(got.mean() - 25.0) < 4 * (10 / math.sqrt(12)) / math.sqrt(got.size)
    # to_master: Gilbert-Elliott bursts of 50 periods on average, 10 % lost
    lost = a.sched_to_master < 0
    edges = np.flatnonzero(np.diff(np.r_[0, lost.astype(int), 0]))
    bursts = edges[1::2] - edges[::2]
    assert 0.05 < lost.mean() < 0.15
    assert 35 < bursts.mean() < 65
    # the sensors' noise does not move when a channel is added
    sc0 = load_scenario(SCENARIO, overrides={"duration_s": 1.0})
    sc1 = load_scenario(SCENARIO, overrides={"duration_s": 1.0, **over})
    from smcspo.sim.compile import compile_scenario

    np.testing.assert_array_equal(compile_scenario(sc0).world.noise,
                                  compile_scenario(sc1).world.noise)


def test_receiver_holds_the_newest_message_through_loss_and_reordering():
    """Jitter reorders messages and losses drop them: what a receiver holds never goes
    back to an older message, and it is the newest that has arrived."""
    _, link, n = _link({"channel.delay_s": 0.005, "channel.jitter_s": 0.02,
                        "channel.loss": 0.3}, duration_s=2.0)
    seq_s, _ = _delivered(link, n)
    assert np.all(np.diff(seq_s) >= 0)
    s = link.sched_to_slave
    arrive = np.where(s >= 0, np.arange(n) + s, np.iinfo(np.int64).max)
    newest = np.array([np.max(np.flatnonzero(arrive <= k), initial=-1) + 1 for k in range(n)])
    np.testing.assert_array_equal(seq_s, newest)
    assert np.any(np.diff(arrive[s >= 0]) < 0)  # some did arrive out of order


def test_wave_variables_at_zero_delay_are_the_static_identity():
    """Without delay the wave transforms meet (u and w pass unchanged) and the two-port
    is the identity: the slave is given the master's rate, the master the slave's force
    (Niemeyer and Slotine 1991); each port's power is half the squared waves' difference."""
    rng = np.random.default_rng(0)
    for b in (3.0, 200.0, 5e3):
        for v_m, f_s in rng.normal(size=(5, 2)) * [0.3, 50.0]:
            # the loop of the two transforms, solved: w = (sqrt(2b) v_m - sqrt(2/b) f_s) / 2
            w = (math.sqrt(2 * b) * v_m - math.sqrt(2 / b) * f_s) / 2
            f_m, u = wave_master(b, v_m, w)
            v_s, w_back = wave_slave(b, u, f_s)
            assert w_back == pytest.approx(w, rel=1e-12, abs=1e-12)
            assert v_s == pytest.approx(v_m, rel=1e-12, abs=1e-12)
            assert f_m == pytest.approx(f_s, rel=1e-12, abs=1e-9)
            assert f_m * v_m == pytest.approx((u * u - w * w) / 2, rel=1e-12, abs=1e-9)
            assert f_s * v_s == pytest.approx((u * u - w_back * w_back) / 2, rel=1e-12, abs=1e-9)


def _press(overrides):
    from smcspo.analysis.stability_sim import press_scenario
    from smcspo.sim.engine import simulate

    sc, _ = press_scenario(SCENARIO, "link2", overrides=overrides, duration_s=4.0)
    return simulate(sc)


def test_tdpa_keeps_the_channel_passive_and_without_it_the_channel_makes_energy():
    """Pressing a hard object (1e5 N m/rad) through 150 ms one way with 10 % loss: with
    TDPA the energy in the channel never goes below zero (round-off: 1e-9 of what
    entered); without, the delayed channel gives out energy it never took in."""
    over = {"channel.delay_s": 0.15, "channel.loss": 0.1}
    tdpa = _press({**over, "channel.passivity": "tdpa"})
    none = _press(over)
    e = tdpa.signal("energy", "link2")
    d = tdpa.signal("dissipated", "link2")
    tol = 1e-9 * max(1.0, float(np.abs(e).max()))
    assert e.min() >= -tol
    assert d[-1] > 0 and np.all(np.diff(d) >= 0)
    assert none.signal("energy", "link2").min() < -1e3 * tol
    assert np.all(none.signal("dissipated", "link2") == 0)


def test_zero_delay_channel_is_bit_identical_to_no_section():
    """A [channel] without delay, loss or passivity delivers what the ideal channel does:
    the same log, bit for bit, plus its energy rows."""
    from smcspo.sim.engine import simulate
    from smcspo.sim.params import N_LOG

    base = simulate(SCENARIO, overrides={"duration_s": 2.0})
    with_ch = simulate(SCENARIO, overrides={"duration_s": 2.0, "channel.delay_s": 0.0})
    assert with_ch.channel and not base.channel
    np.testing.assert_array_equal(with_ch.log[:, :N_LOG], base.log)
    assert "energy_J.link2" in with_ch.columns() and "energy_J.link2" not in base.columns()


def test_bisection_brackets_a_known_boundary():
    calls = []

    def stable(n):
        calls.append(n)
        return n <= 137

    assert bisect_periods(stable, 500, 1) == (137, 138)
    assert len(calls) <= 2 + math.ceil(math.log2(500))  # 0, 500, then halvings
    a, b = bisect_periods(stable, 500, 10)
    assert a <= 137 < b and b - a <= 10
    # an unstable band the bare bisection steps over, found by the scan
    band = lambda n: n < 150 or 250 <= n < 430  # noqa: E731
    assert bisect_periods(band, 500, 1) == (429, 430)
    assert bisect_periods(band, 500, 1, scan=50) == (149, 150)
    assert bisect_periods(lambda n: True, 50, scan=20) == (50, None)
    assert bisect_periods(lambda n: True, 50) == (50, None)
    assert bisect_periods(lambda n: False, 50) == (None, 0)


#: The linear model's largest stable one-way delay of paper/link2-contact's 2nd link in
#: contact (``smcspo stability``: 4 periods, README "Stability in contact").
LINEAR_DELAY_MAX_PERIODS = 4


def test_delay_margin_brackets_the_linear_prediction():
    """The press of the 2nd link on its 1e5 N m/rad object, no passivity, no loss: the
    simulated bracket lies within a period of the linear model's margin, and its ends'
    runs say stable and unstable."""
    m = delay_margin(SCENARIO, "link2", max_delay_s=0.02, resolution_s=0.001, scan_s=0.0)
    assert m.delay_max_s is not None and m.unstable_s is not None
    assert m.unstable_s - m.delay_max_s == pytest.approx(0.001)
    assert abs(m.delay_max_s / 1e-3 - LINEAR_DELAY_MAX_PERIODS) <= 1
    verdict = {r.delay_s: r.stable for r in m.runs}
    assert verdict[0.0] and not verdict[m.unstable_s] and verdict[m.delay_max_s]


def test_channel_refusals_name_the_key():
    cases = [({"channel.delay_s": 0.1505}, "channel.delay_s", "0.15 or 0.151"),
             ({"channel.to_master.delay_s": 1e-4}, "channel.to_master.delay_s", "whole periods"),
             ({"channel.loss": 0.5, "channel.loss_burst_s": 0.0005}, "channel.loss_burst_s",
              "shorter than one control period"),
             ({"channel.loss": 0.9, "channel.loss_burst_s": 0.002}, "channel.loss_burst_s",
              "too short"),
             ({"channel.wave_impedance": 100.0}, "channel.wave_impedance", "wave"),
             ({"channel.loss": 1.0}, "channel.loss", "< 1"),
             ({"channel.passivity": "smith"}, "channel.passivity", "tdpa")]
    for over, key, words in cases:
        with pytest.raises(ScenarioError) as e:
            load_scenario(SCENARIO, overrides=over)
        assert key in str(e.value) and words in str(e.value), str(e.value)


def test_contact_verdict_reads_the_summary():
    r = _press({"channel.delay_s": 0.0})
    assert contact_verdict(r) == (True, "settled")


def test_stepper_threads_the_channel_as_simulate_does():
    """Period by period the channel's state (ring, held messages, energies) carries over
    exactly as in one run: the Stepper's rows equal simulate's, energy and drift rows
    included."""
    import smcspo

    over = {"duration_s": 0.6, "channel.delay_s": 0.02, "channel.jitter_s": 0.01,
            "channel.loss": 0.2, "channel.passivity": "tdpa"}
    r = smcspo.simulate(SCENARIO, overrides=over)
    st = smcspo.Stepper(SCENARIO, overrides=over)
    rows = np.array([st.step().copy() for _ in range(r.time.size)])
    assert st.signal_names[-3:] == ("energy", "dissipated", "drift")
    np.testing.assert_array_equal(rows, r.log)
