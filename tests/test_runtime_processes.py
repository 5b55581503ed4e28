"""``smcspo teleop``: four processes on loopback, bounded in time, cleaned up.

The machine the tests run on is shared: whether the stations engage within the short
run depends on what else it is doing, so this test checks the contract of the run (the
processes start, exchange signed packets, stop, leave no process behind, write their
files), not real-time performance."""

import json
import os
import subprocess
import sys

import pandas as pd
import pytest

import smcspo
from smcspo.runtime.processes import ROLES


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("teleop")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    p = subprocess.run([sys.executable, "-m", "smcspo", "teleop", "examples/free-motion",
                        "--duration", "2", "--out", str(out), "--inject", "kill-device-slave@1.5"],
                       capture_output=True, text=True, timeout=900, env=env)
    return p, out


def test_teleop_writes_the_run(run):
    p, out = run
    assert p.returncode == 0, p.stderr
    for name in ("log.parquet", "summary.json", "timing.json", "events.jsonl", "key"):
        assert (out / name).exists(), name
    assert os.stat(out / "key").st_mode & 0o777 == 0o600
    df = pd.read_parquet(out / "log.parquet")
    ref = smcspo.simulate("examples/free-motion", overrides={"duration_s": 0.01}).to_pandas()
    assert list(df.columns) == list(ref.columns)
    assert len(df) == 2000


def test_teleop_writes_log_mcap_with_its_events_on_their_own_channel(run):
    pytest.importorskip("mcap")
    from smcspo.logs import read_mcap

    _, out = run
    m = read_mcap(out / "log.mcap")
    assert m.complete and len(m.columns["t"]) == 2000
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    # every state change, fault and refusal of events.jsonl, in time order, on /safety
    assert m.topics.get("/safety") == len(events) > 0
    assert sorted(m.safety, key=lambda e: e["t"]) == sorted(events, key=lambda e: e["t"])
    assert m.scenario is not None and m.summary is not None


def test_every_process_reports_its_timing_and_packets(run):
    _, out = run
    timing = json.loads((out / "timing.json").read_text())
    assert set(timing) == set(ROLES)
    killed = timing["device-slave"]
    assert killed.get("missing")  # SIGKILLed: it wrote nothing
    for role in ("master", "slave", "device-master"):
        t = timing[role]
        assert t["periods"] > 0 and t["packets"]["accepted"] > 0
        assert {"p50", "p99", "p99.9", "max"} <= set(t["period_us"])
        assert t["packets"]["forged"] == 0


def test_events_are_json_lines_and_no_process_is_left(run):
    _, out = run
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    assert any(e["event"] == "inject" and e["kind"] == "kill-device-slave" for e in events)
    pids = [json.loads((out / f"timing-{r}.json").read_text())["pid"]
            for r in ("master", "slave", "device-master")]
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


@pytest.mark.parametrize("args, says", [
    (["--inject", "explode@1"], "expected KIND[:SECONDS]@TIME"),
    (["--inject", "clock-step@1"], "give the step"),
    (["--inject", "loss-burst@1"], "give its duration"),
    (["--inject", "link-cut@-1"], "the time must be >= 0 s"),
    (["--duration", "0"], "--duration"),
    (["--virtual"], "give --console too"),
])
def test_teleop_refuses_bad_arguments_without_a_traceback(args, says, tmp_path):
    r = subprocess.run([sys.executable, "-m", "smcspo", "teleop", "examples/free-motion",
                        "--out", str(tmp_path / "x"), *args], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr


def test_a_jog_port_needs_the_virtual_master(tmp_path):
    r = subprocess.run([sys.executable, "-m", "smcspo", "device", "master", "examples/free-motion",
                        "--out", str(tmp_path / "x"), "--jog", "5000"], capture_output=True,
                       text=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert r.returncode == 2 and "--jog 5000: needs --virtual" in r.stderr
    assert "Traceback" not in r.stderr


def test_the_link_faults_pass_through_the_consoles_relay(tmp_path):
    """``--inject forged@T1 --inject link-cut@T2``: the stations' packets to each other
    go through the console's relay, which replaces the master's with forged ones from
    T1 and drops everything both ways from T2 (its counts in the ``relay`` event); the
    master part, fooled about where the slave listens, still runs and the run is
    written. Whether the stations engaged first depends on the shared machine: the
    checks are of the relay's contract."""
    out = tmp_path / "relay"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    p = subprocess.run([sys.executable, "-m", "smcspo", "teleop", "examples/free-motion",
                        "--duration", "2", "--out", str(out), "--inject", "forged@0.6",
                        "--inject", "link-cut@1.4"], capture_output=True, text=True,
                       timeout=900, env=env)
    assert p.returncode == 0, p.stderr
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    injected = [(e["kind"], e["t"]) for e in events if e["event"] == "inject"]
    assert [k for k, _ in injected] == ["forged", "link-cut"]
    relay = [e for e in events if e["event"] == "relay"]
    assert len(relay) == 1
    to_slave, to_master = relay[0]["to_slave"], relay[0]["to_master"]
    # the master's shutdown requests at the end are sent after the cut: dropped
    assert to_slave["dropped"] > 0
    assert to_master["replaced"] == 0  # only the way to the slave is tampered with
    timing = json.loads((out / "timing.json").read_text())
    slave = timing["slave"]["packets"]
    # nothing the relay forged was accepted: the slave refused as forged at most what
    # was replaced, and every replaced packet it judged was refused
    assert slave["forged"] <= to_slave["replaced"]
    assert (out / "log.parquet").exists()
    for pid in (json.loads((out / f"timing-{r}.json").read_text())["pid"] for r in ROLES):
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
