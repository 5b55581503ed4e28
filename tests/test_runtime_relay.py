"""The console's relay between the master and slave processes (smcspo.runtime.relay),
which injects the link's faults into ``smcspo teleop``: on loopback in this process,
on a clock the test sets (``Relay.poll(now)``), judged by the slave's own receiver."""

import select
import socket

import numpy as np
import pytest

from smcspo.control.params import MASTER_MESSAGE, SLAVE_MESSAGE
from smcspo.runtime.relay import Relay
from smcspo.runtime.system import TEST_KEY, Injection
from smcspo.runtime.wire import KIND_MASTER, KIND_SLAVE, SOURCES, Receiver, Sender

LOOPBACK = "127.0.0.1"
DT = 1e-3


class Link:
    """A fake master and slave station (sockets, sender, receiver) and a relay."""

    def __init__(self, *faults):
        self.socks = {}
        for side in ("master", "slave"):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind((LOOPBACK, 0))
            self.socks[side] = s
        addr = {k: s.getsockname() for k, s in self.socks.items()}
        self.relay = Relay(addr["master"], addr["slave"], faults)
        self.tx = {"master": Sender(TEST_KEY, source=SOURCES["master"]),
                   "slave": Sender(TEST_KEY, source=SOURCES["slave"])}
        self.rx = {"slave": Receiver(TEST_KEY, 1.0, (KIND_MASTER,)),
                   "master": Receiver(TEST_KEY, 1.0, (KIND_SLAVE,))}
        self.msg = {"master": np.zeros(1, MASTER_MESSAGE), "slave": np.zeros(1, SLAVE_MESSAGE)}

    def period(self, t: float) -> dict[str, int]:
        """Each station sends one message at ``t``; the relay runs; what each accepted."""
        for side, kind, port in (("master", KIND_MASTER, self.relay.slave_port),
                                 ("slave", KIND_SLAVE, self.relay.master_port)):
            self.socks[side].sendto(self.tx[side].seal(kind, self.msg[side], t), (LOOPBACK, port))
        for _ in range(5):  # loopback delivers at once; poll until all is through
            self.relay.poll(t, timeout_s=0.002)
        got = {}
        for side in ("master", "slave"):
            got[side] = 0
            while select.select([self.socks[side]], [], [], 0.01)[0]:
                if self.rx[side].accept(self.socks[side].recv(65536), t):
                    got[side] += 1
        return got

    def close(self):
        self.relay.stop()
        for s in self.socks.values():
            s.close()


@pytest.fixture
def link():
    made = []

    def make(*faults):
        made.append(Link(*faults))
        return made[-1]
    yield make
    for lk in made:
        lk.close()


def run(lk, seconds, t0=0.0):
    return [(t0 + k * DT, lk.period(t0 + k * DT)) for k in range(int(round(seconds / DT)))]


def test_without_faults_every_message_passes_both_ways(link):
    lk = link()
    rows = run(lk, 0.02)
    assert all(g == {"master": 1, "slave": 1} for _, g in rows)
    counts = lk.relay.counts
    assert counts["to_slave"]["forwarded"] == 20 == counts["to_master"]["forwarded"]


def test_a_link_cut_stops_everything_both_ways_from_its_time(link):
    lk = link(Injection("link-cut", 0.01))
    for t, g in run(lk, 0.03):
        assert g == ({"master": 1, "slave": 1} if t < 0.01 - 1e-9 else {"master": 0, "slave": 0}), t


def test_a_loss_burst_drops_for_its_duration_only(link):
    lk = link(Injection("loss-burst", 0.01, 0.005))
    for t, g in run(lk, 0.03):
        lost = 0.01 - 1e-9 <= t < 0.015 - 1e-9
        assert g == ({"master": 0, "slave": 0} if lost else {"master": 1, "slave": 1}), t


def test_a_delay_step_holds_every_message_that_long(link):
    lk = link(Injection("delay-step", 0.01, 0.004))
    got = run(lk, 0.03)
    # sent at 10 ms on are delivered 4 ms later: none arrive from 10 to 13 ms
    for t, g in got:
        assert g["slave"] == (0 if 0.01 - 1e-9 <= t < 0.014 - 1e-9 else 1), t


@pytest.mark.parametrize("kind, reasons", [
    ("replay", {"replayed", "reordered"}),
    ("forged", {"forged"}),
    ("malformed", {"truncated", "version", "malformed", "oversized"}),
])
def test_what_the_relay_replaces_the_slave_refuses(link, kind, reasons):
    lk = link(Injection(kind, 0.01))
    got = run(lk, 0.03)
    assert all(g["slave"] == (1 if t < 0.01 - 1e-9 else 0) for t, g in got)
    assert all(g["master"] == 1 for _, g in got)  # the slave's way is left alone
    counts = lk.rx["slave"].counts()
    assert sum(counts[r] for r in reasons) == 20
    assert counts["accepted"] == 10
    assert lk.relay.counts["to_slave"]["replaced"] == 20
