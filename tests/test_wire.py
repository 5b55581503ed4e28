"""The wire format: signed packets, and the refusal of everything else, counted."""

import os

import numpy as np
import pytest

from benchmarks.fuzz_wire import fuzz, message as _message
from smcspo.control.params import MASTER_MESSAGE, SLAVE_MESSAGE
from smcspo.errors import RuntimeSetupError
from smcspo.runtime import wire
from smcspo.runtime.wire import (
    KIND_MASTER, KIND_SLAVE, MAX_PACKET, REASONS, Receiver, Sender, load_key, write_key,
)

KEY = b"k" * 32
AGE = 0.02


def test_a_sealed_packet_round_trips_and_has_the_documented_layout():
    s, r = Sender(KEY), Receiver(KEY, AGE)
    m = _message(np.random.default_rng(0))
    pkt = bytes(s.seal(KIND_MASTER, m, 1.0))
    assert len(pkt) == 22 + MASTER_MESSAGE.itemsize + 32 <= MAX_PACKET
    assert pkt[0] == wire.WIRE_VERSION and pkt[1] == KIND_MASTER
    assert int.from_bytes(pkt[6:14], "little") == 1
    assert r.accept(pkt, 1.001) == KIND_MASTER
    assert r.records[KIND_MASTER].tobytes() == m.tobytes()
    assert r.counts() == {"accepted": 1, **{k: 0 for k in REASONS}}


@pytest.mark.parametrize("reason, mangle", [
    ("truncated", lambda p: p[:30]),
    ("truncated", lambda p: p[:-1]),
    ("oversized", lambda p: p + b"\0"),
    ("oversized", lambda p: p + bytes(3000)),
    ("version", lambda p: b"\x07" + p[1:]),
    ("malformed", lambda p: p[:1] + b"\x63" + p[2:]),
    ("forged", lambda p: p[:40] + bytes([p[40] ^ 1]) + p[41:]),  # corrupted payload
    ("forged", lambda p: p[:-32] + bytes(32)),  # a made-up tag
])
def test_each_bad_packet_is_refused_for_its_reason(reason, mangle):
    s, r = Sender(KEY), Receiver(KEY, AGE)
    pkt = bytes(s.seal(KIND_MASTER, _message(np.random.default_rng(1)), 0.0))
    assert r.accept(mangle(pkt), 0.0) == 0
    assert r.counts()[reason] == 1 and r.accepted == 0
    assert not r.records[KIND_MASTER]["xhat1_m"].any()  # nothing reached the record


def test_another_key_is_a_forgery():
    pkt = bytes(Sender(b"x" * 32).seal(KIND_SLAVE, np.zeros(1, SLAVE_MESSAGE), 0.0))
    r = Receiver(KEY, AGE)
    assert r.accept(pkt, 0.0) == 0 and r.counts()["forged"] == 1


def test_replay_window_tells_replays_from_reordering():
    s, r = Sender(KEY), Receiver(KEY, AGE)
    m = np.zeros(1, MASTER_MESSAGE)
    p = [bytes(s.seal(KIND_MASTER, m, 0.0)) for _ in range(5)]  # seq 1..5
    assert r.accept(p[0], 0.0) == KIND_MASTER
    assert r.accept(p[2], 0.0) == KIND_MASTER  # seq 2 skipped (lost)
    assert r.accept(p[0], 0.0) == 0  # a replay of an accepted one
    assert r.accept(p[1], 0.0) == 0  # late: never accepted, still refused
    assert r.accept(p[2], 0.0) == 0  # a replay of the newest
    assert r.accept(p[4], 0.0) == KIND_MASTER
    c = r.counts()
    assert (c["replayed"], c["reordered"], c["accepted"]) == (2, 1, 3)


def test_each_source_has_its_own_sequence():
    a, b = Sender(KEY, source=1), Sender(KEY, source=5)
    r = Receiver(KEY, AGE)
    m = np.zeros(1, wire.KIND_RECORDS[wire.KIND_CONTROL])
    for _ in range(10):
        assert r.accept(bytes(a.seal(wire.KIND_CONTROL, m, 0.0)), 0.0)
    assert r.accept(bytes(b.seal(wire.KIND_CONTROL, m, 0.0)), 0.0)  # its seq 1 is new
    p = bytearray(b.seal(wire.KIND_CONTROL, m, 0.0))
    p[2] = 1  # claim another source: the tag covers the header
    assert r.accept(bytes(p), 0.0) == 0 and r.counts()["forged"] == 1


def test_stale_and_future_packets_are_refused():
    s, r = Sender(KEY), Receiver(KEY, AGE)
    m = np.zeros(1, MASTER_MESSAGE)
    assert r.accept(bytes(s.seal(KIND_MASTER, m, 1.0)), 1.0 + AGE + 1e-6) == 0
    assert r.accept(bytes(s.seal(KIND_MASTER, m, 1.0)), 1.0 - AGE - 1e-6) == 0
    assert r.accept(bytes(s.seal(KIND_MASTER, m, np.nan)), 1.0) == 0
    c = r.counts()
    assert (c["stale"], c["future"]) == (2, 1)


def test_a_signed_payload_with_a_nan_is_refused():
    s, r = Sender(KEY), Receiver(KEY, AGE)
    m = np.zeros(1, MASTER_MESSAGE)
    m["xhat2_m"][0, 1] = np.inf
    assert r.accept(bytes(s.seal(KIND_MASTER, m, 0.0)), 0.0) == 0
    assert r.counts()["not_finite"] == 1


def test_refusals_are_reported_at_a_bounded_rate():
    reports = []
    r = Receiver(KEY, AGE, on_reject=lambda reason, n, t: reports.append((reason, n, t)),
                 report_interval_s=1.0)
    for k in range(3000):  # 3 s of garbage at 1 kHz
        r.accept(b"junk", k * 1e-3)
    assert r.counts()["truncated"] == 3000
    assert [x[0] for x in reports] == ["truncated"] * 3
    assert sum(x[1] for x in reports) == 3000 - 999  # the last second is not reported yet


def test_fuzzed_packets_are_all_refused_and_counted():
    c = fuzz(20_000)
    assert c["forged"] > 0 and c["truncated"] > 0 and c["replayed"] > 0


def test_key_file_must_be_the_owners_alone(tmp_path):
    p = tmp_path / "key"
    key = write_key(p)
    assert os.stat(p).st_mode & 0o777 == 0o600 and load_key(p) == key
    with pytest.raises(RuntimeSetupError, match="exists"):
        write_key(p)
    os.chmod(p, 0o644)
    with pytest.raises(RuntimeSetupError, match="chmod 600"):
        load_key(p)
    short = tmp_path / "short"
    short.write_bytes(b"abc")
    os.chmod(short, 0o600)
    with pytest.raises(RuntimeSetupError, match="at least"):
        load_key(short)
    with pytest.raises(RuntimeSetupError, match="cannot read"):
        load_key(tmp_path / "missing")
