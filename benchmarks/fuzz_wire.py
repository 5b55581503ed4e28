"""``python -m benchmarks.fuzz_wire [N] [--seed S]``: N fuzzed packets (1e6 by default)
against a receiver: random bytes, truncations, bit flips, replays and packets signed
with another key, interleaved with valid ones. Every bad one must be refused and
counted and the station's record must change only on a valid one; prints the counts
by reason. The test suite runs 2e4 of them (tests/test_wire.py)."""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from smcspo.control.params import MASTER_MESSAGE
from smcspo.runtime.wire import KIND_MASTER, Receiver, Sender

KEY = b"k" * 32


def message(rng):
    """A master message of random estimates."""
    m = np.zeros(1, MASTER_MESSAGE)
    for name in ("xhat1_m", "xhat2_m", "xhat1_m_dot", "xhat2_m_dot"):
        m[name] = rng.normal(size=3)
    return m


def fuzz(n: int, seed: int = 0) -> dict:
    """``n`` packets against a receiver: valid ones interleaved with random bytes,
    truncations, bit flips, replays and other keys' packets. Returns the counts; asserts
    that every bad one is refused and that the record changes only on a valid one."""
    rng = np.random.default_rng(seed)
    s, r = Sender(KEY), Receiver(KEY, 1.0)
    forger = Sender(b"f" * 32)
    sent = []
    expected = r.records[KIND_MASTER].tobytes()
    bad = 0
    t = 0.0
    for _ in range(n):
        t += 1e-3
        what = rng.integers(6)
        if what == 0 or not sent:
            m = message(rng)
            pkt = bytes(s.seal(KIND_MASTER, m, t))
            sent.append(pkt)
            assert r.accept(pkt, t) == KIND_MASTER
            expected = m.tobytes()
            continue
        if what == 1:
            pkt = rng.bytes(int(rng.integers(0, 400)))
        elif what == 2:
            pkt = sent[-1][:int(rng.integers(0, len(sent[-1])))]
        elif what == 3:
            p = bytearray(sent[-1])
            for _ in range(int(rng.integers(1, 8))):
                p[int(rng.integers(len(p)))] ^= 1 << int(rng.integers(8))
            pkt = bytes(p)
        elif what == 4:
            pkt = sent[int(rng.integers(len(sent)))]
        else:
            pkt = bytes(forger.seal(KIND_MASTER, message(rng), t))
        bad += 1
        assert r.accept(pkt, t) == 0
        assert r.records[KIND_MASTER].tobytes() == expected
    c = r.counts()
    assert sum(c.values()) - c["accepted"] == bad
    assert c["accepted"] == len(sent)
    return c


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.fuzz_wire", description=__doc__)
    ap.add_argument("n", type=int, nargs="?", default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    c = fuzz(a.n, a.seed)
    print(json.dumps({"packets": a.n, "seconds": round(time.perf_counter() - t0, 1), **c}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
