"""The wire format between the runtime's processes: a fixed binary layout, signed.

One packet, little-endian::

    offset  size  field
    0       1     version            (WIRE_VERSION)
    1       1     kind               (KIND_*: which record the payload holds)
    2       1     source             who sent it (SOURCES), 0 if unnamed
    3       1     (zero)
    4       2     payload length     [bytes], the kind's record size
    6       8     sequence number    int64, per sender and kind, from 1
    14      8     send time          float64 [s], the sender's clock
    22      n     payload            one record (MASTER_MESSAGE, SLAVE_MESSAGE, ...)
    22 + n  32    HMAC-SHA256 tag    over bytes 0 .. 22 + n, pre-shared key

A :class:`Receiver` accepts a packet only if, in this order, its size is one a packet
can have, its version and kind are known and the length is the kind's, its tag is the
key's, its sequence number is newer than the last accepted of its kind and source (a replay
window of :data:`REPLAY_WINDOW` numbers tells a replay from a reordering), its send
time is within ``max_age_s`` of the receiver's clock either way, and every float of
the payload is finite. Anything else is counted by reason (:data:`REASONS`) and
reported at a bounded rate; only an accepted payload is copied into the record the
station reads, so nothing unauthenticated reaches a controller.

The send time is compared with the receiver's clock: on one machine the processes
share CLOCK_MONOTONIC; between machines the clocks must be synchronised (PTP) to well
within ``max_age_s``, or every packet is refused as stale or from the future.

Per packet, nothing is allocated but the 32-byte digest ``hmac.digest`` returns (the
standard library has no in-place HMAC) and the integers of the replay window: buffers,
views and counters are made once (an object's containers are not touched in the loop,
so the frozen garbage collector has nothing to do).
"""

from __future__ import annotations

import hmac
import os
import secrets
import stat
import struct
from pathlib import Path
from typing import Callable

import numpy as np

from smcspo.control.params import MASTER_MESSAGE, SLAVE_MESSAGE
from smcspo.errors import RuntimeSetupError
from smcspo.runtime.records import CONTROL_REQUEST, DEVICE_COMMAND, DEVICE_READING

WIRE_VERSION = 1
KIND_MASTER = 1  # master station -> slave station (MASTER_MESSAGE)
KIND_SLAVE = 2  # slave station -> master station (SLAVE_MESSAGE)
KIND_READING = 3  # device -> its station (DEVICE_READING)
KIND_COMMAND = 4  # station -> its device (DEVICE_COMMAND)
KIND_CONTROL = 5  # console -> station (CONTROL_REQUEST)
#: The record each kind carries.
KIND_RECORDS: dict[int, np.dtype] = {
    KIND_MASTER: MASTER_MESSAGE, KIND_SLAVE: SLAVE_MESSAGE, KIND_READING: DEVICE_READING,
    KIND_COMMAND: DEVICE_COMMAND, KIND_CONTROL: CONTROL_REQUEST,
}
KIND_NAMES = {KIND_MASTER: "master", KIND_SLAVE: "slave", KIND_READING: "reading",
              KIND_COMMAND: "command", KIND_CONTROL: "control"}

HEADER = struct.Struct("<BBBxHqd")
HEADER_SIZE = HEADER.size  # 22
#: Who sends (the header's source byte): each sender counts its own sequence numbers.
SOURCES = {"master": 1, "slave": 2, "device-master": 3, "device-slave": 4, "console": 5}
TAG_SIZE = 32
MIN_PACKET = HEADER_SIZE + TAG_SIZE
MAX_PACKET = HEADER_SIZE + max(d.itemsize for d in KIND_RECORDS.values()) + TAG_SIZE
#: Receive buffer [bytes]: larger than any packet, so that an oversized datagram (cut
#: to this size by recv_into) is still seen to be too long.
RECV_BUFFER = 2048
#: Sequence numbers behind the newest accepted one that are remembered: a packet among
#: them is a replay if it was accepted before, else a reordering (refused too: a
#: controller never goes back to an older message). Older ones count as replays.
REPLAY_WINDOW = 64

#: Why a packet was refused, in the order of the checks; ``REASONS[i]`` counts in
#: ``Receiver.rejected[i]``.
REASONS = ("truncated", "oversized", "version", "malformed", "forged", "replayed",
           "reordered", "stale", "future", "not_finite")
(R_TRUNCATED, R_OVERSIZED, R_VERSION, R_MALFORMED, R_FORGED, R_REPLAYED, R_REORDERED,
 R_STALE, R_FUTURE, R_NOT_FINITE) = range(len(REASONS))

#: Key material shorter than this [bytes] is refused.
MIN_KEY_BYTES = 16


def load_key(path: str | Path) -> bytes:
    """The pre-shared key in ``path``: its bytes, surrounding whitespace removed.

    Refused (:class:`~smcspo.errors.RuntimeSetupError`) unless it is a regular file
    that only its owner can read or write (mode 0600 or 0400) and holds at least
    :data:`MIN_KEY_BYTES` bytes."""
    p = Path(path)
    try:
        st = os.stat(p)
    except OSError as e:
        raise RuntimeSetupError(f"{p}: cannot read the key file ({e.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise RuntimeSetupError(f"{p}: the key file is not a regular file")
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o077:
        raise RuntimeSetupError(
            f"{p}: mode {mode:04o} lets others read or change the key; the key file must "
            f"be its owner's alone (chmod 600 {p})")
    key = p.read_bytes().strip()
    if len(key) < MIN_KEY_BYTES:
        raise RuntimeSetupError(f"{p}: {len(key)} bytes of key; at least {MIN_KEY_BYTES} "
                                "are needed (smcspo's own keys are 64 hex digits)")
    return key


def write_key(path: str | Path) -> bytes:
    """Create ``path`` (mode 0600, refusing to overwrite) holding a new random key of
    256 bits as 64 hex digits; returns the key as :func:`load_key` reads it."""
    p = Path(path)
    key = secrets.token_hex(32).encode()
    try:
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise RuntimeSetupError(f"{p}: exists; a key file is never overwritten") from None
    with os.fdopen(fd, "wb") as f:
        f.write(key + b"\n")
    return key


def shared_key(path: str | Path) -> bytes:
    """The key in ``path``, written there first (mode 0600) if nobody has: several
    processes may call this at once, and none reads a half-written key (the new key is
    written to a file of its own, then hard-linked to ``path``, which is atomic)."""
    p = Path(path)
    if not p.exists():
        tmp = p.with_name(f".{p.name}.{os.getpid()}")
        write_key(tmp)
        try:
            os.link(tmp, p)
        except FileExistsError:
            pass
        finally:
            tmp.unlink()
    return load_key(p)


def packet_size(kind: int) -> int:
    """Bytes of a packet of ``kind``."""
    return HEADER_SIZE + KIND_RECORDS[kind].itemsize + TAG_SIZE


class Sender:
    """Seals records into packets: one buffer and one sequence counter per kind.

    ``seal(kind, record, t)`` returns a memoryview of the packet, valid until the next
    ``seal`` of that kind."""

    def __init__(self, key: bytes, kinds=tuple(KIND_RECORDS), *, source: int = 0):
        self._key = key
        self.source = int(source)
        self.seq = {k: 0 for k in kinds}
        self._buf = {k: bytearray(packet_size(k)) for k in kinds}
        self._view = {k: memoryview(b) for k, b in self._buf.items()}
        self._signed = {k: v[:packet_size(k) - TAG_SIZE] for k, v in self._view.items()}
        self._payload = {k: np.frombuffer(b, np.uint8, KIND_RECORDS[k].itemsize, HEADER_SIZE)
                         for k, b in self._buf.items()}
        self._tag = {k: slice(packet_size(k) - TAG_SIZE, packet_size(k)) for k in kinds}

    def seal(self, kind: int, record: np.ndarray, t: float, *, seq: int | None = None):
        """The packet of ``record`` (a one-element array of the kind's record) sent at
        ``t`` [s]; ``seq`` forces a sequence number (tests of the replay window)."""
        if seq is None:
            self.seq[kind] += 1
            seq = self.seq[kind]
        buf = self._buf[kind]
        n = KIND_RECORDS[kind].itemsize
        HEADER.pack_into(buf, 0, WIRE_VERSION, kind, self.source, n, seq, t)
        np.copyto(self._payload[kind], record.view(np.uint8))
        buf[self._tag[kind]] = hmac.digest(self._key, self._signed[kind], "sha256")
        return self._view[kind]


class Receiver:
    """Checks packets (module docstring) and keeps the last accepted record of each kind.

    ``check(n, now)`` judges the ``n`` bytes in :attr:`buffer` (where ``recv_into``
    put them) at the receiver's time ``now`` [s] and returns the kind accepted, or 0.
    :attr:`records` ``[kind]`` (a one-element record array) then holds the payload,
    :attr:`received_at` ``[kind]`` when, :attr:`header_seq` and :attr:`header_time`
    the packet's header. ``rejected[i]`` counts the refusals for ``REASONS[i]``;
    ``on_reject(reason, count, now)`` (if given) is told about them, at most once per
    reason every ``report_interval_s``, with the count since its last report.

    Parameters
    ----------
    key : bytes
        The pre-shared key (:func:`load_key`).
    max_age_s : float
        A packet older than this, or sent this much in the future by the receiver's
        clock, is refused (the watchdog's age: a message that old is of no use).
    kinds : iterable of int
        The kinds this receiver takes; any other is malformed.
    """

    def __init__(self, key: bytes, max_age_s: float, kinds=tuple(KIND_RECORDS), *,
                 on_reject: Callable[[str, int, float], None] | None = None,
                 report_interval_s: float = 1.0):
        self._key = key
        self.max_age_s = float(max_age_s)
        self.kinds = frozenset(kinds)
        self.buffer = bytearray(RECV_BUFFER)
        self._view = memoryview(self.buffer)
        self._bytes = np.frombuffer(self.buffer, np.uint8)
        self.records = {k: np.zeros(1, KIND_RECORDS[k]) for k in self.kinds}
        self._dst = {k: r.view(np.uint8) for k, r in self.records.items()}
        self._src = {k: self._bytes[HEADER_SIZE:HEADER_SIZE + KIND_RECORDS[k].itemsize]
                     for k in self.kinds}
        self._signed = {k: self._view[:packet_size(k) - TAG_SIZE] for k in self.kinds}
        self._tag = {k: self._view[packet_size(k) - TAG_SIZE:packet_size(k)]
                     for k in self.kinds}
        self._size = {k: packet_size(k) for k in self.kinds}
        # the payload's 8-byte words as floats, and which of them are floats
        self._words = {k: self._bytes[HEADER_SIZE:HEADER_SIZE + KIND_RECORDS[k].itemsize]
                       .view(np.float64) for k in self.kinds}
        self._not_float = {k: _int_words(KIND_RECORDS[k]) for k in self.kinds}
        self._finite = {k: np.zeros(KIND_RECORDS[k].itemsize // 8, bool) for k in self.kinds}
        # per kind and source (key 256 kind + source): the newest sequence number
        # accepted, and bit i set if last - 1 - i was accepted too
        self.last_seq: dict[int, int] = {}
        self._seen: dict[int, int] = {}
        self.received_at = {k: -np.inf for k in self.kinds}
        self.header_seq = {k: 0 for k in self.kinds}
        self.header_source = {k: 0 for k in self.kinds}
        self.header_time = {k: -np.inf for k in self.kinds}
        self.accepted = 0
        self.rejected = np.zeros(len(REASONS), np.int64)
        self._unreported = np.zeros(len(REASONS), np.int64)
        self._reported_at = np.full(len(REASONS), -np.inf)
        self.on_reject = on_reject
        self.report_interval_s = float(report_interval_s)

    def accept(self, data, now: float) -> int:
        """:meth:`check` on the bytes ``data`` (copied into :attr:`buffer`, cut to its
        size as a datagram socket would)."""
        n = min(len(data), RECV_BUFFER)
        self._view[:n] = memoryview(data)[:n]
        return self.check(n, now)

    def check(self, n: int, now: float) -> int:
        """Judge the ``n`` bytes in :attr:`buffer` at time ``now`` [s]; the kind
        accepted, or 0 (counted in :attr:`rejected`)."""
        if n < MIN_PACKET:
            return self._reject(R_TRUNCATED, now)
        if n > MAX_PACKET:
            return self._reject(R_OVERSIZED, now)
        buf = self.buffer
        if buf[0] != WIRE_VERSION:
            return self._reject(R_VERSION, now)
        kind = buf[1]
        if kind not in self.kinds:
            return self._reject(R_MALFORMED, now)
        size = self._size[kind]
        if n < size:
            return self._reject(R_TRUNCATED, now)
        if n > size:
            return self._reject(R_OVERSIZED, now)
        _, _, source, length, seq, t_sent = HEADER.unpack_from(buf, 0)
        if length != size - HEADER_SIZE - TAG_SIZE:
            return self._reject(R_MALFORMED, now)
        if not hmac.compare_digest(hmac.digest(self._key, self._signed[kind], "sha256"),
                                   self._tag[kind]):
            return self._reject(R_FORGED, now)
        ks = kind * 256 + source
        last = self.last_seq.get(ks, 0)
        if seq <= last:
            back = last - seq
            if back == 0 or back > REPLAY_WINDOW or (self._seen.get(ks, 0) >> (back - 1)) & 1:
                return self._reject(R_REPLAYED, now)
            return self._reject(R_REORDERED, now)
        if not (now - t_sent <= self.max_age_s):  # NaN send time is stale too
            return self._reject(R_STALE, now)
        if t_sent - now > self.max_age_s:
            return self._reject(R_FUTURE, now)
        ok = self._finite[kind]
        np.isfinite(self._words[kind], out=ok)
        np.logical_or(ok, self._not_float[kind], out=ok)
        if not ok.all():
            return self._reject(R_NOT_FINITE, now)
        shift = seq - last
        self._seen[ks] = (((self._seen.get(ks, 0) << 1) | 1) << (shift - 1)
                          if shift <= REPLAY_WINDOW else 0) & ((1 << REPLAY_WINDOW) - 1)
        self.last_seq[ks] = seq
        np.copyto(self._dst[kind], self._src[kind])
        self.received_at[kind] = now
        self.header_seq[kind] = seq
        self.header_source[kind] = source
        self.header_time[kind] = t_sent
        self.accepted += 1
        return kind

    def _reject(self, reason: int, now: float) -> int:
        self.rejected[reason] += 1
        self._unreported[reason] += 1
        if self.on_reject is not None and now - self._reported_at[reason] >= self.report_interval_s:
            self.on_reject(REASONS[reason], int(self._unreported[reason]), now)
            self._unreported[reason] = 0
            self._reported_at[reason] = now
        return 0

    def counts(self) -> dict[str, int]:
        """``{"accepted": n, reason: n, ...}`` so far."""
        return {"accepted": self.accepted,
                **{r: int(c) for r, c in zip(REASONS, self.rejected)}}


def _int_words(dtype: np.dtype) -> np.ndarray:
    """Which 8-byte words of a record are not floats (ints pass the finite check)."""
    out = np.zeros(dtype.itemsize // 8, bool)
    for name in dtype.names:
        sub, offset = dtype.fields[name][:2]
        if sub.base.kind != "f":
            out[offset // 8: (offset + sub.itemsize) // 8] = True
    return out
