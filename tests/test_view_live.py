"""``smcspo teleop --console``: the live console (:mod:`smcspo.view.live`) beside the
four parts, on loopback.

A bounded run (:data:`DURATION_S` of loops, after the parts have loaded their kernels)
is started with ``--console --virtual`` (the master device is the virtual master,
driven by the page's jog sliders); while it runs the page is fetched (HTTP 200) and, where
Chromium is installed, driven in headless Chromium as ``tests/test_view.py`` drives the
replay: the 3-D canvas has the slave arm drawn (on pixels), the time shown advances,
stop reaches the stations and the state shown becomes ``protective_stop``, reset
brings it back to ``idle``, and engage reaches them too (the stations answer it in
``events.jsonl``: aligning, or a refusal with its reason on a loaded machine); a jog
slider set to +1 moves the master's angle shown on the page, and "all to 0" stops it. Then
``teleop`` is ended as Ctrl-C ends it (SIGTERM), and none of the processes it started
is left. Every wait is bounded.

The tap itself (what the parts send, how the console puts it on the grid) is tested
without processes in :func:`test_the_live_tap_carries_the_stations_rows_onto_the_grid`.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
import types
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from helpers import CHROMIUM
from test_view import (
    LOAD_S, MIN_ARM_PIXELS, _env, _free_port, _slave_mask, _wait_for_arm, console_page,
)

SCENARIO = "examples/free-motion"  # a built-in scenario
#: The run's length [s], a bound: the test ends it (SIGTERM, as Ctrl-C) once checked.
DURATION_S = 300.0
#: Longest ``teleop`` may take to end once told [s].
END_S = 120.0

needs_browser = pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium on this machine (Debian: apt-get install chromium)")


def _children(pid: int) -> dict[int, str]:
    """The processes whose parent is ``pid``, with their command lines (from /proc)."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                out[int(d.name)] = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError, ValueError):
            continue
    return out


def _alive(pid: int, cmdline: str) -> bool:
    try:
        d = Path(f"/proc/{pid}")
        stat = (d / "stat").read_text()
        return (stat.rsplit(")", 1)[1].split()[0] != "Z"
                and (d / "cmdline").read_bytes().replace(b"\0", b" ").decode() == cmdline)
    except OSError:
        return False


@pytest.fixture(scope="module")
def teleop(tmp_path_factory):
    """``smcspo teleop ... --console --virtual --port P`` in its own process: its URL, output
    folder, process, the lines of its standard error, and the processes it started."""
    pytest.importorskip("viser", reason="no viser (pip install 'smcspo[view]')")
    out = tmp_path_factory.mktemp("live") / "run"
    port = _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "smcspo", "teleop", str(SCENARIO), "--duration", str(DURATION_S),
         "--out", str(out), "--console", "--virtual", "--port", str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    lines: list[str] = []
    ready = threading.Event()

    def read():
        for line in proc.stderr:
            lines.append(line)
            if line.startswith("console (live): "):
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    run = types.SimpleNamespace(proc=proc, out=out, lines=lines, started={})
    try:
        deadline = time.monotonic() + LOAD_S
        while time.monotonic() < deadline and len(run.started) < 5 and proc.poll() is None:
            run.started.update(_children(proc.pid))  # the console and the four parts
            time.sleep(0.2)
        assert ready.wait(LOAD_S), "".join(lines)[-3000:]
        run.url = next(s for s in lines if s.startswith("console (live): ")).split()[2]
        assert run.url == f"http://127.0.0.1:{port}/"  # loopback by default
        yield run
    finally:
        if proc.poll() is None:
            proc.terminate()  # teleop ends its processes in its finally
        try:
            proc.wait(timeout=END_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _events(out: Path) -> list[dict]:
    return [json.loads(s) for s in (out / "events.jsonl").read_text().splitlines()
            if s.endswith("}")]  # a line being written is not whole yet


def _n_events(out: Path) -> int:
    return len(_events(out))


def test_the_page_is_served_while_the_stations_run(teleop):
    with urllib.request.urlopen(teleop.url, timeout=60) as r:
        assert r.status == 200
        assert b"<html" in r.read().lower()
    assert teleop.proc.poll() is None
    roles = " ".join(teleop.started.values())
    assert "smcspo.view.live" in roles and "--tap" in roles
    for part in ("smcspo master", "smcspo slave", "smcspo device master", "smcspo device slave"):
        assert part in roles, roles


@needs_browser
def test_the_live_page_shows_the_arm_the_time_and_passes_the_buttons_on(teleop, tmp_path):
    out = teleop.out
    with console_page(teleop.url) as pg:
        a = _wait_for_arm(pg, tmp_path / "live-start.png")
        assert _slave_mask(a).sum() >= MIN_ARM_PIXELS, "no slave-coloured pixels in the 3-D view"
        slider = pg.locator("[role=slider]").first
        deadline = time.monotonic() + LOAD_S
        while float(slider.get_attribute("aria-valuenow")) <= 0.0:  # the loops began
            assert time.monotonic() < deadline and teleop.proc.poll() is None, "no time"
            pg.wait_for_timeout(500)
        t1 = float(slider.get_attribute("aria-valuenow"))
        pg.wait_for_function(
            f"Number(document.querySelector('[role=slider]').getAttribute('aria-valuenow')) > {t1}")
        state = pg.locator(".smcspo-state")
        assert "live" in state.inner_text()
        # the loops' timing, carried by the tap, is shown while they run
        pg.wait_for_function("document.body.innerText.includes('longest recent period')",
                             timeout=LOAD_S * 1000)

        if "protective_stop" in (state.get_attribute("data-master"), state.get_attribute("data-slave")):
            # stopped by itself (a loaded machine: a watchdog): reset it first
            pg.get_by_role("button", name="reset", exact=True).click()
            pg.wait_for_function("['master', 'slave'].every(s => document.querySelector("
                                 "'.smcspo-state').dataset[s] === 'idle')")
        n = _n_events(out)
        pg.get_by_role("button", name="stop", exact=True).click()
        pg.wait_for_function("['master', 'slave'].every(s => document.querySelector("
                             "'.smcspo-state').dataset[s] === 'protective_stop')")
        pg.screenshot(path=str(tmp_path / "live-stopped.png"), timeout=LOAD_S * 1000)
        # by the request (the other station may follow the first's state before its own
        # request comes)
        assert any(e.get("reason") == "stop requested" for e in _events(out)[n:])

        pg.get_by_role("button", name="reset", exact=True).click()
        pg.wait_for_function("['master', 'slave'].every(s => document.querySelector("
                             "'.smcspo-state').dataset[s] === 'idle')")

        n = _n_events(out)
        pg.get_by_role("button", name="engage", exact=True).click()
        deadline = time.monotonic() + LOAD_S
        while True:  # the stations answer the align: they align, or say why not
            new = _events(out)[n:]
            answers = [e for e in new if e.get("request") == "align"
                       or (e.get("event") == "state" and e.get("to") == "aligning")]
            if answers or time.monotonic() > deadline:
                break
            pg.wait_for_timeout(200)
        assert answers, new
        assert teleop.proc.poll() is None, "the run ended before the checks"


#: How far a full jog must move the master's angle shown [deg] (30 deg/s: 0.1 s of it).
JOG_MOVED_DEG = 3.0
#: How much the master may still move once the jog is back to 0 and it has settled [deg]
#: (the test's jog moves it 6 deg in the same second).
JOG_HELD_DEG = 0.5
#: The jog slider's steps of 0.05 the test presses: a fifth of the full rate.
JOG_STEPS = 4


@needs_browser
def test_a_jog_slider_drives_the_virtual_master(teleop, tmp_path):
    with console_page(teleop.url) as pg:
        master = pg.locator(".smcspo-master")
        master.wait_for()

        def link2():
            return float(master.get_attribute("data-link2"))

        deadline = time.monotonic() + LOAD_S
        while not np.isfinite(q0 := link2()):  # the master device's rows reach the console
            assert time.monotonic() < deadline and teleop.proc.poll() is None, "no theta_m"
            pg.wait_for_timeout(500)
        # the sliders: time, then the jog of base, link2, end_effector
        thumb = pg.locator("[role=slider]").nth(2)
        thumb.focus()
        # a fifth of the virtual master's rate (four steps of 0.05), 6 deg/s: slow enough
        # that the page's latency before the click below cannot carry the master to the
        # end of link2's range (90 deg), where the hand presses it into the slave's end
        # stop and it creeps on after the jog is back to 0 (at full rate it got there)
        for _ in range(JOG_STEPS):
            thumb.press("ArrowRight")
        assert float(thumb.get_attribute("aria-valuenow")) == pytest.approx(0.05 * JOG_STEPS)
        pg.wait_for_function(
            f"Number(document.querySelector('.smcspo-master').dataset.link2) > {q0 + JOG_MOVED_DEG}")
        pg.get_by_role("button", name="jog: all to 0", exact=True).click()
        pg.wait_for_function("Number(document.querySelectorAll('[role=slider]')[2]"
                             ".getAttribute('aria-valuenow')) === 0")
        pg.wait_for_timeout(2000)  # the hand settles on the intention
        q1 = link2()
        pg.wait_for_timeout(1000)
        assert abs(link2() - q1) < JOG_HELD_DEG, (q1, link2())
        assert q1 > q0 + JOG_MOVED_DEG
        pg.screenshot(path=str(tmp_path / "live-jog.png"), timeout=LOAD_S * 1000)
    assert teleop.proc.poll() is None, "the run ended before the checks"


def test_teleop_ends_its_processes(teleop):
    p = teleop.proc
    assert p.poll() is None, "".join(teleop.lines)[-3000:]
    assert len(teleop.started) == 5, teleop.started
    p.terminate()  # what Ctrl-C does (smcspo.cli: SIGTERM ends a command as Ctrl-C)
    p.wait(timeout=END_S)
    assert p.returncode == 130, "".join(teleop.lines)[-3000:]
    assert not any("Traceback" in s for s in teleop.lines), "".join(teleop.lines)[-3000:]
    left = {pid: c for pid, c in teleop.started.items() if _alive(pid, c)}
    assert not left, left
    with socket.socket() as s:  # nobody listens on the console's port (TIME_WAIT aside)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", int(teleop.url.rsplit(":", 1)[1].strip("/"))))


def test_the_live_tap_carries_the_stations_rows_onto_the_grid():
    """The rows the processes send to the tap (``_Part._tap``, the code the stations
    run) arrive in the console's grid in the log's units: angles in degrees, each row
    held back to the previous one, the error from both sides' newest angles."""
    from smcspo.config import load_scenario
    from smcspo.runtime.loop import LoopStats
    from smcspo.runtime.processes import LOOPBACK, ROLES, TAP_EVERY, _Part
    from smcspo.view.live import LiveRun, listen

    port = _free_port()
    sc = load_scenario(SCENARIO, overrides={"duration_s": 1.0})
    live = LiveRun(sc, 1.0, Path("."))
    stop = threading.Event()
    th = threading.Thread(target=listen, args=(live, port, stop), daemon=True)
    th.start()
    send = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    # the slave device's loop: 2 TAP_EVERY periods done, 3 overruns, the longest of the
    # last TAP_EVERY 4 ms (an older, longer one not among them)
    stats = LoopStats(100)
    stats.n, stats.overruns = 2 * TAP_EVERY, 3
    stats.period_s[:stats.n] = 1e-3
    stats.period_s[2], stats.period_s[2 * TAP_EVERY - 5] = 9e-3, 4e-3

    def part(role, k):
        return types.SimpleNamespace(tap_addr=(LOOPBACK, port), k=k, sock=send,
                                     tap_head=np.array([ROLES.index(role)], np.float64).tobytes(),
                                     **({"stats": stats} if role == "device-slave" else {}))

    slave_deg, master_deg = np.array([5.0, 20.0, 40.0]), np.array([5.0, 21.0, 42.0])
    deadline = time.monotonic() + 60
    while np.isnan(live.heard["device-master"]) and time.monotonic() < deadline:
        _Part._tap(part("device-master", TAP_EVERY), (0.1, *np.radians(master_deg), 0, 0, 0))
        time.sleep(0.05)  # UDP: resend until heard, the master's row first
    while live.t < 0.2 and time.monotonic() < deadline:
        _Part._tap(part("device-slave", 2 * TAP_EVERY), (0.2, *np.radians(slave_deg), 0, 7.5, 0,
                                                         0, 7.5, 0, 0, 0, 0))
        _Part._tap(part("device-slave", 2 * TAP_EVERY + 1),  # not a tap period: not sent
                   (0.2, *np.radians(slave_deg), 0, 0, 0, 0, 0, 0, 0, 0, 0))
        time.sleep(0.05)
    stop.set()
    th.join(5)
    s, k = live.run.signals, int(round(0.2 / sc.dt_s))
    assert live.t == pytest.approx(0.2)
    np.testing.assert_allclose(s["theta_s_deg"][: k + 1], np.tile(slave_deg, (k + 1, 1)))
    np.testing.assert_allclose(s["tau_e_Nm"][k], [0.0, 7.5, 0.0])
    np.testing.assert_allclose(s["error_deg"][k], master_deg - slave_deg)
    assert np.isnan(s["theta_s_deg"][k + 1:]).all()
    assert live.timing["device-slave"] == (2 * TAP_EVERY, 3, 4e-3)
    assert live.timing["device-master"][:2] == (0, 0)  # a part without its loop's stats
