"""``smcspo master``, ``smcspo slave``, ``smcspo device {master|slave}``: each part alone,
configured by the scenario's ``[runtime]`` section, and the refusals of a bind or a host
beyond loopback without a key.

The multi-process test starts the four parts as separate commands on free loopback
ports (no console: the master part runs the session and merges), bounded in time, and
kills whatever is left. As in tests/test_runtime_processes.py, it checks the run's
contract (the same files as ``smcspo teleop``), not real-time performance, which the
shared machine does not give."""

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import smcspo
from smcspo.config import load_scenario
from smcspo.config.runtime import PARTS
from smcspo.errors import RuntimeSetupError, ScenarioError
from smcspo.runtime.processes import LOOPBACK, ROLES, _free_ports, part_command, part_config

#: The run's length [s], and how long the parts may take to load their kernels and to
#: end on this loaded machine [s] before the test gives up on them.
DURATION_S = 3.0
STARTUP_LIMIT_S = 900.0
END_LIMIT_S = 120.0
#: A part not told to shut down runs this long past the duration [s]: on a loaded
#: machine a part may start its loop seconds late, and must still meet the others.
END_WAIT_S = 20.0


def _env():
    return {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}


@pytest.fixture(scope="module")
def parts_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("parts")
    ports = dict(zip(PARTS, _free_ports(len(PARTS))))
    sets = [x for p, port in ports.items() for x in ("--set", f"runtime.ports.{p}={port}")]
    sets += ["--set", f"runtime.end_wait_s={END_WAIT_S}"]
    procs = {}
    try:
        for role in ROLES:
            procs[role] = subprocess.Popen(
                part_command(role, "examples/free-motion", out, "--duration", str(DURATION_S),
                             *sets),
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                text=True, env=_env())
        limit = time.monotonic() + STARTUP_LIMIT_S
        for role, p in procs.items():
            line = ""
            while "ready" not in line:
                assert time.monotonic() < limit, f"{role} not ready in {STARTUP_LIMIT_S} s"
                line = p.stdout.readline()
                assert line or p.poll() is None, f"{role} exited: {p.stderr.read()}"
        t0 = time.monotonic() + 0.5
        for p in procs.values():
            p.stdin.write(f"start {t0!r}\n")
            p.stdin.flush()
        codes, errors = {}, {}
        for role, p in procs.items():
            left = max(1.0, t0 + DURATION_S + END_LIMIT_S - time.monotonic())
            _, errors[role] = p.communicate(timeout=left)
            codes[role] = p.returncode
        pids = [p.pid for p in procs.values()]
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
    return out, codes, errors, pids


def test_four_separate_parts_write_what_teleop_writes(parts_run):
    out, codes, errors, _ = parts_run
    assert codes == {r: 0 for r in ROLES}, errors
    for name in ("log.parquet", "summary.json", "timing.json", "events.jsonl", "key"):
        assert (out / name).exists(), name
    # no key file given on loopback: the parts shared one they wrote, owner-only
    assert os.stat(out / "key").st_mode & 0o777 == 0o600
    df = pd.read_parquet(out / "log.parquet")
    ref = smcspo.simulate("examples/free-motion", overrides={"duration_s": 0.01}).to_pandas()
    assert list(df.columns) == list(ref.columns)
    assert len(df) == round(DURATION_S * 1000)
    timing = json.loads((out / "timing.json").read_text())
    assert set(timing) == set(ROLES)
    for role in ROLES:
        t = timing[role]
        assert not t.get("missing"), role
        # each part heard the others and judged their packets (accepted, or refused as
        # stale when the shared machine let a process lag past the watchdog)
        assert t["periods"] > 0 and sum(t["packets"].values()) > 0, role
        assert t["packets"]["forged"] == 0
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    assert {e["source"] for e in events} <= set(ROLES)
    # the master part ran the session: it asked to align (done, or refused and logged)
    assert any(e["source"] == "master" and (e.get("request") == "align" or e.get("to") == "aligning")
               for e in events)


def test_the_parts_end_and_leave_no_process(parts_run):
    *_, pids = parts_run
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


# ------------------------------------------------------------------ configuration

def test_a_bind_beyond_loopback_needs_a_key(tmp_path):
    sc = load_scenario("examples/free-motion")
    with pytest.raises(RuntimeSetupError, match="--bind 0.0.0.0: listening beyond loopback"):
        part_config(sc, "slave", out=tmp_path, bind="0.0.0.0")
    key = tmp_path / "k"
    key.write_text("0123456789abcdef0123456789abcdef")
    key.chmod(0o644)
    with pytest.raises(RuntimeSetupError, match="chmod 600"):
        part_config(sc, "slave", out=tmp_path, bind="0.0.0.0", key_file=key)
    key.chmod(0o600)
    cfg = part_config(sc, "slave", out=tmp_path, bind="0.0.0.0", key_file=key)
    assert cfg["bind"] == "0.0.0.0" and cfg["key_file"] == str(key)


def test_a_remote_host_needs_a_bind_and_a_key(tmp_path):
    sc = load_scenario("examples/free-motion", overrides={"runtime.hosts.slave": "10.0.0.2"})
    with pytest.raises(RuntimeSetupError, match="runtime.hosts.slave = '10.0.0.2' is not on loopback"):
        part_config(sc, "master", out=tmp_path)
    with pytest.raises(RuntimeSetupError, match="runtime.hosts.slave: talking to another host"):
        part_config(sc, "master", out=tmp_path, bind="10.0.0.1")


def test_the_runtime_section_is_validated():
    with pytest.raises(ScenarioError, match="runtime.ports.slave.*already runtime.ports.master"):
        load_scenario("examples/free-motion", overrides={"runtime.ports.slave": 47110})
    with pytest.raises(ScenarioError, match="runtime.watchdog_s"):
        load_scenario("examples/free-motion", overrides={"runtime.watchdog_s": 0})
    with pytest.raises(ScenarioError, match="runtime.clock"):
        load_scenario("examples/free-motion", overrides={"runtime.clock": "sundial"})
    # on another host the same port is allowed
    sc = load_scenario("examples/free-motion", overrides={"runtime.ports.slave": 47110,
                                                          "runtime.hosts.slave": "10.0.0.2"})
    assert sc.runtime.port("slave") == 47110 and sc.runtime.host("device-slave") == "127.0.0.1"


def test_a_part_refuses_a_bad_bind_without_a_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "smcspo", "slave", "examples/free-motion",
                        "--out", str(tmp_path), "--bind", "0.0.0.0"],
                       capture_output=True, text=True, env=_env(), timeout=300)
    assert r.returncode == 2 and "needs a key file" in r.stderr and "Traceback" not in r.stderr


# ------------------------------------------------------------------ one station's period

def _slave_on_loopback(tmp_path, **overrides):
    """The slave station's part in this process on loopback (``examples/free-motion``
    with ``overrides``), its time zero set as ``run()`` sets it, and what feeds it: the
    device's and the master's senders, one reading, master message and control request
    (zeros), a socket and the station's address."""
    import types

    from smcspo.control.params import MASTER_MESSAGE
    from smcspo.runtime.processes import _Station
    from smcspo.runtime.records import CONTROL_REQUEST, DEVICE_READING
    from smcspo.runtime.wire import SOURCES, Sender, load_key

    sc = load_scenario("examples/free-motion", overrides=overrides)
    cfg = part_config(sc, "slave", out=tmp_path)
    cfg["ports"] = dict(zip(ROLES, _free_ports(len(ROLES))))
    part = _Station(cfg, sc)
    part.t0 = part._source()  # the run's time zero, as run() sets it
    key = load_key(cfg["key_file"])
    return types.SimpleNamespace(
        part=part, device=Sender(key, source=SOURCES["device-slave"]),
        master=Sender(key, source=SOURCES["master"]), reading=np.zeros(1, DEVICE_READING),
        message=np.zeros(1, MASTER_MESSAGE), request=np.zeros(1, CONTROL_REQUEST),
        tx=socket.socket(socket.AF_INET, socket.SOCK_DGRAM),
        to=(LOOPBACK, cfg["ports"]["slave"]))


def test_a_station_judges_its_period_after_the_packets_it_took(tmp_path):
    """A station's process stamps each packet with the clock's time when it takes it,
    after its period's start: the period must go on from then, or every message just
    received is "from the future" and the first period of ``aligning`` is a stop.
    The slave station, in this process, on loopback: fed a fresh device reading and
    master message every period, asked to align, it stays aligning (or engaged)."""
    from smcspo.runtime.records import REQ_ALIGN
    from smcspo.runtime.safety import ALIGNING, ENGAGED
    from smcspo.runtime.wire import KIND_CONTROL, KIND_MASTER, KIND_READING

    # a watchdog of 1 s: the shared machine may hold this process up for a while
    f = _slave_on_loopback(tmp_path, **{"runtime.watchdog_s": 1.0})
    part, device, master, reading, message, request, tx, to = (
        f.part, f.device, f.master, f.reading, f.message, f.request, f.tx, f.to)
    request[0]["request"] = REQ_ALIGN
    states = []
    try:
        for k in range(40):
            now = part.now()
            reading[0]["t"], reading[0]["seq"] = now, k
            tx.sendto(device.seal(KIND_READING, reading, now), to)
            tx.sendto(master.seal(KIND_MASTER, message, now), to)
            if k == 10:
                tx.sendto(master.seal(KIND_CONTROL, request, now), to)
            time.sleep(0.002)  # delivered before the period starts
            part.step(part.now())
            states.append(part.guard.state)
    finally:
        tx.close()
        part.sock.close()
        part.events.close()
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    assert [e["to"] for e in events if e["event"] == "state"] == ["aligning"], events
    assert states[-1] in (ALIGNING, ENGAGED) and part.guard.stop_reason == ""


def test_a_device_process_logs_its_own_safe_state_when_its_station_falls_silent(tmp_path):
    """The slave device's process, in this process on loopback: enabled by its
    station's commands, it goes to its safe state once they stop for more than the
    watchdog time (the station killed), and says so in events.jsonl."""
    from smcspo.runtime.processes import _DeviceProcess
    from smcspo.runtime.records import DEVICE_COMMAND
    from smcspo.runtime.wire import KIND_COMMAND, SOURCES, Sender, load_key

    # a watchdog of 0.1 s: the shared machine may hold this process up for a while
    sc = load_scenario("examples/free-motion", overrides={"runtime.watchdog_s": 0.1})
    cfg = part_config(sc, "device-slave", out=tmp_path)
    cfg["ports"] = dict(zip(ROLES, _free_ports(len(ROLES))))
    part = _DeviceProcess(cfg, sc)
    part.t0 = part._source()  # the run's time zero, as run() sets it
    station = Sender(load_key(cfg["key_file"]), source=SOURCES["slave"])
    cmd = np.zeros(1, DEVICE_COMMAND)
    cmd[0]["enable"] = 1
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    last_sent = None
    try:
        start = part.now()
        while part.now() - start < 0.6:
            now = part.now()
            if now - start < 0.3:  # the station commands for 0.3 s, then is silent
                tx.sendto(station.seal(KIND_COMMAND, cmd, now),
                          (LOOPBACK, cfg["ports"]["device-slave"]))
                last_sent = now
            time.sleep(0.001)
            part.step(part.now())
    finally:
        tx.close()
        part.sock.close()
        part.events.close()
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    dev = [e for e in events if e["event"] == "device"]
    assert [(e["side"], e["state"]) for e in dev] == [("slave", "enabled"),
                                                      ("slave", "safe")], events
    assert dev[1]["reason"] == "station silent (watchdog)"
    assert dev[1]["t"] - last_sent >= part.limits.watchdog_s
    assert part.device.safe(part.now())


def _retained(periods, warm: int = 200) -> dict:
    """Bytes kept by ``periods(n)`` for n = 1000 and 10000, after ``warm`` periods,
    with the garbage collector frozen and disabled as in the loop."""
    import gc
    import tracemalloc

    tracemalloc.start()
    grown = {}
    try:
        periods(warm)
        gc.collect()
        gc.freeze()
        gc.disable()
        for n in (1000, 10000):
            first = tracemalloc.take_snapshot()
            periods(n)
            last = tracemalloc.take_snapshot()
            grown[n] = sum(s.size_diff for s in last.compare_to(first, "filename"))
    finally:
        tracemalloc.stop()
        gc.enable()
        gc.unfreeze()
    return grown


def test_a_stations_period_keeps_nothing(tmp_path):
    """The slave station's period in its process (packets taken, guard, station kernel,
    commands and message sent, the log row), engaged, with the garbage collector
    frozen as in the loop: ten times the periods keep no more memory (a byte kept a
    period would be 10 kB more)."""
    from smcspo.runtime.records import REQ_ALIGN, REQ_ENGAGE
    from smcspo.runtime.wire import KIND_CONTROL, KIND_MASTER, KIND_READING

    # a watchdog of 5 s: the shared machine may hold this process up for a while
    f = _slave_on_loopback(tmp_path, **{"duration_s": 30.0, "runtime.watchdog_s": 5.0})
    part, device, master, reading, message, request, tx, to = (
        f.part, f.device, f.master, f.reading, f.message, f.request, f.tx, f.to)
    k = [0]

    def periods(n):
        for _ in range(n):
            now = part.now()
            reading[0]["t"], reading[0]["seq"] = now, k[0]
            tx.sendto(device.seal(KIND_READING, reading, now), to)
            tx.sendto(master.seal(KIND_MASTER, message, now), to)
            if k[0] in (10, 50):
                request[0]["request"] = REQ_ALIGN if k[0] == 10 else REQ_ENGAGE
                tx.sendto(master.seal(KIND_CONTROL, request, now), to)
            k[0] += 1
            part.step(part.now())

    try:
        grown = _retained(periods)
    finally:
        tx.close()
        part.sock.close()
        part.events.close()
    assert part.guard.state_name == "engaged"  # no stop: the packets kept coming
    assert grown[10000] < 10000 and grown[1000] < 64 * 1024, grown


@pytest.mark.parametrize("role", ["master", "device-master", "device-slave"])
def test_the_other_parts_periods_keep_nothing(tmp_path, role):
    """As the slave station's test above, for the master station (fed device readings
    and an engaged slave's messages, it aligns and engages by its own session) and both
    devices (fed enabling commands, their worlds stepped to the clock): ten times the
    periods keep no more memory. The devices are judged by their resident memory
    (Linux's /proc/self/statm) over 10000 periods, not by tracemalloc: traced, their
    world kernel call (``SimWorld.step``, a Numba dispatcher call) showed 50-350 kB held
    at the end of a window whatever its length, 1000 or 10000 periods, while 400,000
    calls of it left the resident memory unchanged."""
    from smcspo.control.params import SLAVE_MESSAGE
    from smcspo.runtime.processes import _DeviceProcess, _Station
    from smcspo.runtime.records import DEVICE_COMMAND, DEVICE_READING
    from smcspo.runtime.safety import ENGAGED, STATE_SHIFT
    from smcspo.runtime.wire import KIND_COMMAND, KIND_READING, KIND_SLAVE, SOURCES, Sender, load_key

    sc = load_scenario("examples/free-motion",
                       overrides={"duration_s": 30.0, "runtime.watchdog_s": 5.0,
                                  "runtime.startup_s": 0.01})
    cfg = part_config(sc, role, out=tmp_path)
    cfg["ports"] = dict(zip(ROLES, _free_ports(len(ROLES))))
    part = (_Station if role == "master" else _DeviceProcess)(cfg, sc)
    part.t0 = part._source()
    key = load_key(cfg["key_file"])
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to = (LOOPBACK, cfg["ports"][role])
    k = [0]
    if role == "master":
        device, slave = Sender(key, source=SOURCES["device-master"]), Sender(key, source=SOURCES["slave"])
        reading, message = np.zeros(1, DEVICE_READING), np.zeros(1, SLAVE_MESSAGE)
        message[0]["status"] = ENGAGED << STATE_SHIFT

        def feed(now):
            reading[0]["t"], reading[0]["seq"] = now, k[0]
            tx.sendto(device.seal(KIND_READING, reading, now), to)
            tx.sendto(slave.seal(KIND_SLAVE, message, now), to)
    else:
        station = Sender(key, source=SOURCES["master" if role == "device-master" else "slave"])
        command = np.zeros(1, DEVICE_COMMAND)
        command[0]["enable"] = 1

        def feed(now):
            tx.sendto(station.seal(KIND_COMMAND, command, now), to)

    def periods(n):
        for _ in range(n):
            feed(part.now())
            k[0] += 1
            part.step(part.now())

    def resident() -> int:
        return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")

    try:
        if role == "master":
            grown = _retained(periods)
            assert part.guard.state_name == "engaged"  # it went through its session
            assert grown[10000] < 10000 and grown[1000] < 64 * 1024, grown
        else:
            periods(1000)
            before = resident()
            periods(10000)
            kept = resident() - before
            assert part.enabled_flag == 1 and part.k > 0  # enabled, its world stepped
            assert kept < 512 * 1024, kept  # 50 B a period would be 500 kB
    finally:
        tx.close()
        part.sock.close()
        part.events.close()


@pytest.mark.parametrize("fault, reasons", [
    ("nan-measurement@0.15", {"measurement not finite"}),
    ("clock-step:0.5@0.15", {"watchdog", "device silent"}),
    ("clock-step:-0.5@0.15", {"watchdog", "device silent"}),
])
def test_a_station_injects_into_itself_what_teleop_hands_it(tmp_path, monkeypatch,
                                                            fault, reasons):
    """``teleop --inject nan-measurement@T`` or ``clock-step:S@T``: the slave station's
    process (here in this one, on loopback, fed fresh packets every period), told by
    its environment, reads NaN angles or has its clock jump at T, logs the injection,
    and its guard stops it: a NaN at once, a clock step by a watchdog (the master's
    packets or the device's readings stale, or "from the future")."""
    from smcspo.runtime.processes import INJECT_ENV
    from smcspo.runtime.records import REQ_ALIGN
    from smcspo.runtime.safety import STOPPED
    from smcspo.runtime.wire import KIND_CONTROL, KIND_MASTER, KIND_READING

    monkeypatch.setenv(INJECT_ENV, fault)
    # a watchdog of 0.2 s (the shared machine may hold this process up), below the steps
    f = _slave_on_loopback(tmp_path, **{"runtime.watchdog_s": 0.2})
    part, device, master, reading, message, request, tx, to = (
        f.part, f.device, f.master, f.reading, f.message, f.request, f.tx, f.to)
    request[0]["request"] = REQ_ALIGN
    clock = part._source  # the senders' clock: the run's, which does not jump
    t0 = part.t0
    try:
        k = 0
        while clock() - t0 < 0.6:
            now = clock() - t0
            reading[0]["t"], reading[0]["seq"] = now, k
            tx.sendto(device.seal(KIND_READING, reading, now), to)
            tx.sendto(master.seal(KIND_MASTER, message, now), to)
            if k == 5:
                tx.sendto(master.seal(KIND_CONTROL, request, now), to)
            k += 1
            time.sleep(0.001)
            part.step(part.now())
    finally:
        tx.close()
        part.sock.close()
        part.events.close()
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    inject = [e for e in events if e["event"] == "inject"]
    assert len(inject) == 1 and inject[0]["kind"] == fault.split("@")[0].split(":")[0]
    states = [e for e in events if e["event"] == "state"]
    assert [e["to"] for e in states] == ["aligning", "protective_stop"], events
    # the stop is stamped on the stepped clock: back by the step if it went back
    step = float(fault.split("@")[0].split(":")[1]) if ":" in fault else 0.0
    assert states[0]["t"] < inject[0]["t"] <= states[1]["t"] - min(step, 0.0) + 1e-6
    assert part.guard.state == STOPPED and part.guard.stop_reason in reasons
