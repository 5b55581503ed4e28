"""The console on a running ``smcspo teleop --console``: a process apart from the
stations (``python -m smcspo.view.live SCENARIO --out DIR --duration S --tap PORT
--port P``), started by ``smcspo teleop --console``.

The stations' 1 kHz loops are not slowed: each process sends every
:data:`smcspo.runtime.processes.TAP_EVERY`-th row of the log it keeps anyway as one
non-blocking datagram to this process's tap port (the parts' ``--tap PORT``); nothing
waits for it, and nothing comes back. This process puts the rows onto the periods' grid
(the same columns as ``log.parquet``: angles in degrees, torques in N m; each value held
until the next row), reads ``events.jsonl`` for the safety state, and draws the same
page as the replay (:class:`smcspo.view.server.Console`) at the newest time received.

The page's engage, stop and reset are printed on this process's standard output
(:func:`request`); ``teleop`` reads it and sends them to the stations as its own signed
requests (:func:`smcspo.runtime.processes._relay_to`), the path its shutdown takes. The
state shown is the one the stations write to ``events.jsonl``, so a stop shows once a
station has made it.

With ``--jog PORT`` (``smcspo teleop --console --virtual``) the page has the virtual
master's jog sliders (:class:`smcspo.view.server.Console`), and this process sends
their velocity command every :data:`JOG_EVERY_S` as one non-blocking datagram to the
master device on ``127.0.0.1:PORT``
(:func:`smcspo.runtime.virtual_master.jog_message`); the device takes a command older
than :data:`smcspo.runtime.virtual_master.JOG_STALE_S` as zero, so the master stops if
this process ends. The mouse on the sliders is the input: no keyboard, no gamepad
(docs/console.md).
"""

from __future__ import annotations

import argparse
import contextlib
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np

from smcspo.paper import N_JOINTS
from smcspo.view.replay import SIGNALS, Run, _read_events

#: What each role's log row holds after its time, in the log's signal names (the
#: layout of :class:`smcspo.runtime.processes._Station` and ``_DeviceProcess``).
ROW_LAYOUT = {"master": ("tau_h_hat_Nm", "tau_e_hat_Nm", None, None),
              "slave": (None, None),
              "device-master": ("theta_m_deg", None),
              "device-slave": ("theta_s_deg", "tau_e_Nm", "tau_contact_Nm", None)}
#: Redraws of the arm and the state per second (the plots: server.LIVE_PLOT_HZ); a
#: browser drawing with software WebGL on a loaded machine keeps up with this.
LIVE_HZ = 5.0
#: How often the jog command is sent to the virtual master [s] (well inside its
#: JOG_STALE_S, so one lost datagram does not stop it).
JOG_EVERY_S = 0.05


class LiveRun:
    """A :class:`smcspo.view.replay.Run` filled as the tap's rows arrive."""

    def __init__(self, scenario, duration_s: float, path: Path):
        self.dt = scenario.dt_s
        n = int(round(duration_s / self.dt))
        self.run = Run(path=path, time=np.arange(n) * self.dt,
                       signals={s: np.full((n, N_JOINTS), np.nan) for s in SIGNALS},
                       scenario=scenario.to_dict(), state_machine=True)
        self._last = {role: -1 for role in ROW_LAYOUT}
        self._latest = {"theta_m_deg": np.full(N_JOINTS, np.nan),
                        "theta_s_deg": np.full(N_JOINTS, np.nan)}
        self.t = 0.0
        self.heard = {role: float("nan") for role in ROW_LAYOUT}
        #: each part's loop as its newest datagram told it: (periods, overruns, longest
        #: of its last TAP_EVERY periods [s])
        self.timing: dict[str, tuple[float, float, float]] = {}

    def put(self, role: str, row: np.ndarray, now: float) -> None:
        """Write ``row`` (a log row of ``role``, its time first) at its period, holding
        it back to that role's previous row."""
        run = self.run
        k = int(np.clip(round(row[0] / self.dt), 0, run.time.size - 1))
        k0 = self._last[role] + 1 if self._last[role] < k else k
        for i, name in enumerate(ROW_LAYOUT[role]):
            if name is None:
                continue
            v = row[1 + i * N_JOINTS: 1 + (i + 1) * N_JOINTS]
            if name.endswith("_deg"):
                v = np.degrees(v)
            run.signals[name][k0:k + 1] = v
            if name in self._latest:
                self._latest[name] = v
        self._last[role] = max(self._last[role], k)
        if role.startswith("device"):  # the error of the newest angles of both sides
            run.signals["error_deg"][k0:k + 1] = (self._latest["theta_m_deg"]
                                                  - self._latest["theta_s_deg"])
            self.t = max(self.t, float(run.time[k]))
        self.heard[role] = now


def listen(live: LiveRun, port: int, stop: threading.Event, clock=time.monotonic) -> None:
    """Receive the tap's datagrams on ``port`` (loopback) into ``live`` until ``stop``."""
    from smcspo.runtime.processes import LOOPBACK, ROLES, TAP_TIMING

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((LOOPBACK, port))
    sock.settimeout(0.2)
    try:
        while not stop.is_set():
            try:
                data = sock.recv(4096)
            except socket.timeout:
                continue
            a = np.frombuffer(data[: len(data) // 8 * 8], np.float64)
            if a.size < 2 or not 0 <= a[0] < len(ROLES):
                continue
            role = ROLES[int(a[0])]
            n_row = 2 + len(ROW_LAYOUT[role]) * N_JOINTS  # role, t, the values
            if a.size in (n_row, n_row + TAP_TIMING):
                live.put(role, a[1:n_row], clock())
                if a.size > n_row:
                    live.timing[role] = tuple(float(v) for v in a[n_row:])
    finally:
        sock.close()


def send_jog(command, port: int, stop: threading.Event, every_s: float = JOG_EVERY_S) -> None:
    """Until ``stop``, send ``command()`` (each joint's velocity command) to the virtual
    master on loopback ``port`` every ``every_s``; a send that fails is not retried."""
    from smcspo.runtime.processes import LOOPBACK
    from smcspo.runtime.virtual_master import jog_message

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    try:
        while not stop.wait(every_s):
            try:
                sock.sendto(jog_message(command()), (LOOPBACK, port))
            except OSError:  # the device not there (yet, or any more)
                pass
    finally:
        sock.close()


def main(argv=None) -> int:
    """``python -m smcspo.view.live SCENARIO --out DIR --duration S --tap PORT --port P``
    (what ``smcspo teleop --console`` starts)."""
    from smcspo.config import load_scenario
    from smcspo.view.server import Console

    ap = argparse.ArgumentParser(prog="python -m smcspo.view.live")
    ap.add_argument("scenario")
    ap.add_argument("--out", type=Path, required=True, help="the run's folder (events.jsonl)")
    ap.add_argument("--duration", type=float, required=True, help="the run's duration [s]")
    ap.add_argument("--tap", type=int, required=True, help="the UDP port the parts send to")
    ap.add_argument("--jog", type=int, default=None, help="the virtual master's UDP port")
    ap.add_argument("--port", type=int, default=8080)
    ap.add_argument("--host", default="127.0.0.1")
    a = ap.parse_args(argv)
    sc = load_scenario(a.scenario, overrides={"duration_s": a.duration})
    live = LiveRun(sc, a.duration, a.out)
    stop = threading.Event()
    threading.Thread(target=listen, args=(live, a.tap, stop), daemon=True).start()
    with contextlib.redirect_stdout(sys.stderr):  # stdout carries the requests only
        console = Console(live.run, host=a.host, port=a.port, live=True, on_request=request,
                          jog=a.jog is not None)
    if a.jog is not None:
        threading.Thread(target=send_jog, args=(console.jog_command, a.jog, stop),
                         daemon=True).start()
    print(f"console (live): http://{a.host}:{console.port}/", flush=True)
    try:
        while True:
            time.sleep(1.0 / LIVE_HZ)
            live.run.events = _read_events(a.out / "events.jsonl")
            now = time.monotonic()
            console.live_status = {r: now - h for r, h in live.heard.items()}
            console.live_timing = dict(live.timing)
            console.follow(live.t)
    except KeyboardInterrupt:
        return 0
    finally:
        stop.set()
        console.close()


def request(name: str) -> None:
    """Ask ``smcspo teleop`` (which reads this process's standard output) to send the
    request ``name`` (``engage``, ``stop``, ``reset``:
    :data:`smcspo.runtime.processes.CONSOLE_REQUESTS`) to the stations, signed, as
    its own requests: this process holds no key and sends nothing to a part."""
    print(f"request {name}", flush=True)


if __name__ == "__main__":
    import signal

    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    sys.exit(main())
