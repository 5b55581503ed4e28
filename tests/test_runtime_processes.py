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
    (["--inject", "clock-step:0.1@1"], "simulated time"),
    (["--inject", "nan-measurement@1"], "simulated time"),
    (["--inject", "loss-burst@1"], "give its duration"),
    (["--duration", "0"], "--duration"),
])
def test_teleop_refuses_bad_arguments_without_a_traceback(args, says, tmp_path):
    r = subprocess.run([sys.executable, "-m", "smcspo", "teleop", "examples/free-motion",
                        "--out", str(tmp_path / "x"), *args], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr
