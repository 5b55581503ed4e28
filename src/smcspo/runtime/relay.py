"""The link between the master and slave processes of ``smcspo teleop`` through the
console, so that the network's faults can be injected into the real processes: the
master part is told the slave listens on one of the relay's ports, the slave part that
the master listens on the other, and the relay forwards each datagram to the real
port, or does to it what the faults in force say (the faults of
:class:`smcspo.runtime.system.Link`, in simulated time there, on the wall clock here):

- ``link-cut``: from its time on, nothing passes either way;
- ``loss-burst:D``: nothing passes either way for ``D`` seconds;
- ``delay-step:S``: from its time on, every datagram either way is held ``S`` seconds
  more;
- ``replay``: every datagram to the slave is replaced by one of the last 200 the
  master sent before (refused by the slave as replayed);
- ``forged``: every datagram to the slave is replaced by one signed with another key,
  the master's estimate moved by half a radian (refused as forged);
- ``malformed``: every datagram to the slave is cut short or its version garbled
  (refused as truncated, oversized, version or malformed).

The relay never signs with the system's key: what it changes cannot be accepted. It
runs in a thread of the console, polling its two sockets; what it forwarded, dropped
and replaced each way is returned by :meth:`Relay.stop` (``teleop`` logs it as a
``relay`` event). The devices' links do not pass through it.
"""

from __future__ import annotations

import hmac
import itertools
import select
import socket
import threading
import time
from collections import deque

import numpy as np

from smcspo.control.params import MASTER_MESSAGE

#: The faults the relay injects (the others: kill-* by the console, nan-measurement and
#: clock-step only in simulated time).
RELAYED = ("link-cut", "loss-burst", "delay-step", "replay", "forged", "malformed")
#: Bytes before the payload, and of the tag after it (smcspo.runtime.wire's layout).
_HEADER, _TAG = 22, 32
_KIND_MASTER = 1


class Relay:
    """Two loopback sockets between the master part and the slave part (module
    docstring). ``master_addr``, ``slave_addr``: where the parts really listen;
    ``injections``: :class:`~smcspo.runtime.system.Injection` of :data:`RELAYED` kinds,
    their times on the run's clock (``time.monotonic() - t0``, :meth:`start`)."""

    def __init__(self, master_addr, slave_addr, injections=(), *, host: str = "127.0.0.1"):
        from smcspo.runtime.system import FORGER_KEY

        self._forger_key = FORGER_KEY
        self.to_slave_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.to_master_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for s in (self.to_slave_sock, self.to_master_sock):
            s.bind((host, 0))
            s.setblocking(False)
        #: The ports the parts are to send to instead of each other's.
        self.slave_port = self.to_slave_sock.getsockname()[1]
        self.master_port = self.to_master_sock.getsockname()[1]
        self.dest = {"to_slave": tuple(slave_addr), "to_master": tuple(master_addr)}
        self.pending = sorted((i for i in injections if i.kind in RELAYED), key=lambda i: i.t)
        self.cut = False
        self.loss_until = -np.inf
        self.delay = 0.0
        self.replace = None
        self.captured: deque = deque(maxlen=200)
        self.held: deque = deque()
        self.counts = {d: {"forwarded": 0, "dropped": 0, "replaced": 0}
                       for d in ("to_slave", "to_master")}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._n = 0

    # ------------------------------------------------------------ faults
    def _inject(self, f, now: float) -> None:
        if f.kind == "link-cut":
            self.cut = True
        elif f.kind == "loss-burst":
            self.loss_until = now + f.arg
        elif f.kind == "delay-step":
            self.delay += f.arg
        elif f.kind == "replay":
            it = itertools.cycle(list(self.captured)) if self.captured else None
            self.replace = (lambda p: next(it)) if it else (lambda p: p[:10])
        elif f.kind == "forged":
            self.replace = self._forge
        elif f.kind == "malformed":
            self.replace = self._garble

    def _forge(self, p: bytes) -> bytes:
        body = bytearray(p[:-_TAG])
        if (len(p) > _HEADER and p[1] == _KIND_MASTER
                and len(body) - _HEADER == MASTER_MESSAGE.itemsize):
            rec = np.frombuffer(body, MASTER_MESSAGE, offset=_HEADER, count=1)
            rec["xhat1_m"] += 0.5  # would send the slave half a radian away
        return bytes(body) + hmac.digest(self._forger_key, bytes(body), "sha256")

    def _garble(self, p: bytes) -> bytes:
        self._n += 1
        return p[: 5 + self._n % 40] if self._n % 2 else p[:1] + b"\x09" + p[2:]

    # ------------------------------------------------------------ forwarding
    def _send(self, direction: str, p: bytes) -> None:
        sock = self.to_slave_sock if direction == "to_slave" else self.to_master_sock
        try:
            sock.sendto(p, self.dest[direction])
            self.counts[direction]["forwarded"] += 1
        except OSError:  # the part is gone: its watchdog-side acts
            self.counts[direction]["dropped"] += 1

    def handle(self, direction: str, p: bytes, now: float) -> None:
        """One datagram that arrived for ``direction`` at ``now``."""
        c = self.counts[direction]
        if self.cut or now < self.loss_until:
            c["dropped"] += 1
            return
        if direction == "to_slave":
            if self.replace is not None:
                p = self.replace(p)
                c["replaced"] += 1
            else:
                self.captured.append(p)
        if self.delay > 0:
            self.held.append((now + self.delay, direction, p))
        else:
            self._send(direction, p)

    def poll(self, now: float, timeout_s: float = 0.0005) -> None:
        """Faults that are due, what arrived, what is due to leave."""
        while self.pending and self.pending[0].t <= now:
            self._inject(self.pending.pop(0), now)
        ready, _, _ = select.select([self.to_slave_sock, self.to_master_sock], [], [], timeout_s)
        for sock in ready:
            direction = "to_slave" if sock is self.to_slave_sock else "to_master"
            while True:
                try:
                    p = sock.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    continue
                self.handle(direction, p, now)
        while self.held and self.held[0][0] <= now + 1e-9:
            _, direction, p = self.held.popleft()
            self._send(direction, p)

    def start(self, t0: float) -> None:
        """Relay in a thread, on the clock ``time.monotonic() - t0``."""
        def run():
            while not self._stop.is_set():
                self.poll(time.monotonic() - t0)

        self._thread = threading.Thread(target=run, name="relay", daemon=True)
        self._thread.start()

    def stop(self) -> dict:
        """Stop relaying, close the sockets; the counts each way."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)
        for s in (self.to_slave_sock, self.to_master_sock):
            s.close()
        return self.counts
