"""Hostile input to the tools we ship: no file read and echoed where it should not be,
no output written outside its folder (issue 12's classes, one test each)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

import smcspo
from smcspo.errors import ScenarioError
from smcspo.io import SLUG_MAX, default_out, output_slug

SECRET = "s3cr3t-token-8d1f"


def _scenario(tmp_path, replay: str) -> str:
    p = tmp_path / "sc.toml"
    p.write_text(f'name = "x"\nduration_s = 1\n[operator]\nreplay_csv = {replay!r}\n'.replace("'", '"'))
    return str(p)


@pytest.mark.parametrize("content", [
    f"root:{SECRET}:19000:0:99999:7:::\ndaemon:*:19000:0:99999:7:::\n",  # a shadow file
    f"PATH=/usr/bin\0TOKEN={SECRET}\0",                                 # an environment
    f"t,theta_m_deg.base\n0,1\n1,{SECRET}\n",                           # a bad cell
    f"{SECRET}\n1\n",                                                   # a one-word header
])
def test_replay_refusal_never_echoes_the_files_content(tmp_path, content):
    data = tmp_path / "data.csv"
    data.write_text(content)
    with pytest.raises(ScenarioError) as info:
        smcspo.load_scenario(_scenario(tmp_path, str(data)))
    msg = str(info.value)
    assert info.value.key == "operator.replay_csv"
    assert str(data) in msg and ("theta_m_deg.base" in msg or "finite number" in msg)
    assert SECRET not in msg and "19000" not in msg and "/usr/bin" not in msg


@pytest.mark.parametrize("target, words", [
    ("/proc/self/environ", ["is empty"]),       # procfs files have no size: never read
    ("/dev/null", ["not a regular file"]),
    ("/", ["not a regular file"]),
    ("x" * 5000, ["at most 4096 characters"]),
    ("a\0b", ["without NUL bytes"]),
    ("missing.csv", ["cannot open", "No such file"]),
])
def test_replay_refuses_what_is_not_a_small_regular_file(tmp_path, target, words):
    p = tmp_path / "sc.toml"
    p.write_text('name = "x"\nduration_s = 1\n')
    with pytest.raises(ScenarioError) as info:
        smcspo.load_scenario(str(p), overrides={"operator.replay_csv": target})
    for w in words:
        assert w in info.value.message, info.value.message
    assert "LANG" not in info.value.message and "HOME" not in info.value.message


def test_replay_larger_than_the_limit_is_refused_unread(tmp_path, monkeypatch):
    from smcspo.config import replay

    data = tmp_path / "big.csv"
    data.write_text("t,theta_m_deg.base\n" + "0,1\n" * 100)
    monkeypatch.setattr(replay, "MAX_REPLAY_BYTES", 100)
    with pytest.raises(ScenarioError, match="more than the 0 MiB"):
        smcspo.load_scenario(_scenario(tmp_path, str(data)))


@pytest.mark.parametrize("name", [
    "/../../tmp/victim", "..", ".", "a/../../b", "\0evil", "x" * 300, "../" * 40, "",
    "C:\\windows\\system32", "~/.ssh/id_rsa", "名前", " ", ".hidden", "run\nnext",
])
def test_default_output_folders_stay_inside_their_root(tmp_path, name):
    slug = output_slug(name)
    assert 0 < len(slug) <= SLUG_MAX
    assert "/" not in slug and "\\" not in slug and "\0" not in slug and "\n" not in slug
    assert slug not in (".", "..") and not slug.startswith(".")
    for root in ("runs", "sweeps"):
        out = default_out(root, name)
        assert out.parent.as_posix() == root
        resolved = (tmp_path / out).resolve()
        assert resolved.parent == (tmp_path / root).resolve()


def test_simulate_with_a_hostile_name_writes_inside_runs(tmp_path):
    """No ``--out``: the run's folder is a slug of the name below ``runs/``, whatever the
    name; nothing is written anywhere else."""
    sc = tmp_path / "sc.toml"
    sc.write_text('name = "/../../victim"\nduration_s = 0.01\n')
    env = dict(os.environ, MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, "-m", "smcspo", "simulate", str(sc), "--no-figures"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    made = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")
                  if p.is_file() and p != sc)
    assert made and all(m.startswith("runs/victim/") or m == "runs/.victim.lock"
                        for m in made), made


@pytest.mark.parametrize("workers", [0, -1, 1.5, True, "2"])
def test_sweep_refuses_a_worker_count_that_is_not_a_count(workers):
    from smcspo.sweep import Sweep

    with pytest.raises(ScenarioError, match="whole number >= 1"):
        Sweep({"base": "examples/free-motion", "runs": 2,
               "vary": {"seed": {"values": [0, 1]}}}, workers=workers)


def test_sweep_caps_workers_at_the_cores():
    from smcspo.sweep import Sweep

    cores = os.cpu_count() or 1
    sw = Sweep({"base": "examples/free-motion", "runs": 2, "vary": {"seed": {"values": [0, 1]}}},
               workers=cores + 3)
    assert sw.workers == cores and sw.workers_asked == cores + 3


def test_a_scenario_of_zero_periods_is_refused(scenario_text):
    with pytest.raises(ScenarioError, match="less than one control period") as info:
        scenario_text('name = "x"\nduration_s = 2\ncontrol_rate_hz = 0.1\n')
    assert info.value.key == "duration_s"


def test_an_override_of_the_preset_is_checked_and_blamed_on_the_override(scenario_text):
    with pytest.raises(ScenarioError, match="unknown preset 'nope'") as info:
        scenario_text('name = "x"\nduration_s = 1\n', preset="nope")
    assert info.value.file == "<override>" and info.value.key == "preset"
    assert scenario_text('name = "x"\nduration_s = 1\n', preset="paper").preset == "paper"


def test_numpy_scalars_are_numbers_and_overrides_must_be_a_mapping():
    import numpy as np

    sc = smcspo.load_scenario("examples/free-motion", overrides={
        "mismatch.slave_inertia": np.float32(1.5), "seed": np.int64(3),
        "master.inertia": np.array([1.0, 1.5, 1.35])})
    assert sc.mismatch.slave_inertia == (1.5, 1.5, 1.5) and sc.seed == 3
    with pytest.raises(ScenarioError, match="must be one number .* got bool"):
        smcspo.load_scenario("examples/free-motion",
                             overrides={"mismatch.slave_inertia": np.bool_(True)})
    with pytest.raises(TypeError, match="mapping of dotted keys"):
        smcspo.load_scenario("examples/free-motion", overrides=[("seed", 1)])


def test_summary_with_a_non_finite_value_is_written_as_null_with_a_note(tmp_path):
    import json

    from smcspo.io import NON_FINITE_KEY, write_json

    write_json(tmp_path / "s.json", {"a": {"x": float("inf"), "y": 1.0}, "b": [float("nan")]})
    got = json.loads((tmp_path / "s.json").read_text())
    assert got["a"] == {"x": None, "y": 1.0} and got["b"] == [None]
    assert got[NON_FINITE_KEY] == ["a.x", "b[0]"]


def test_a_run_that_blows_up_reports_its_divergence(tmp_path):
    """A 1e300 N m disturbance: the run diverges, the summary (with non-finite metrics)
    is written, the divergence is printed, exit 1, no traceback."""
    sc = tmp_path / "sc.toml"
    sc.write_text('name = "boom"\nduration_s = 0.5\n[[disturbances]]\njoint = "link2"\n'
                  'kind = "step"\namplitude_Nm = 1e300\nstart_s = 0.1\n')
    env = dict(os.environ, MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, "-m", "smcspo", "simulate", str(sc), "--no-figures",
                          "--out", str(tmp_path / "out")], env=env, capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 1, res.stderr
    assert "diverged" in res.stderr and "Traceback" not in res.stderr
    assert (tmp_path / "out" / "summary.json").is_file()


@pytest.mark.parametrize("duration", [-1.0, 0.0, float("nan"), float("inf"), 1e9])
def test_identify_refuses_a_duration_out_of_range(duration):
    from smcspo.identify import identify

    with pytest.raises(ScenarioError, match="excitation's length") as info:
        identify("examples/free-motion", duration_s=duration)
    assert info.value.key == "duration"


def test_stepper_x_assignment_takes_effect_or_is_refused():
    import numpy as np

    from smcspo.sim.params import LOG_SIGNALS

    st = smcspo.Stepper("examples/free-motion", overrides={"duration_s": 0.1})
    x = st.x.copy()
    x[6] += 0.1  # move the slave's base
    st.x = x
    assert st.x[6] == x[6]
    row = st.step()
    assert row[LOG_SIGNALS.index("theta_s"), 0] == x[6]
    with pytest.raises(ValueError, match="shape"):
        st.x = np.zeros(3)


def test_a_run_folder_is_replaced_whole_or_left_untouched(tmp_path):
    from smcspo.io import OutputFolder, write_json

    out = tmp_path / "runs" / "x"
    with OutputFolder(out) as tmp:
        write_json(tmp / "summary.json", {"run": 1})
        (tmp / "log.parquet").write_text("first")
    assert sorted(p.name for p in out.iterdir()) == ["log.parquet", "summary.json"]
    # a run that fails half-way (a full disk at the figures) leaves the first run whole
    with pytest.raises(smcspo.SmcspoError, match="previous run's folder is untouched"):
        with OutputFolder(out) as tmp:
            (tmp / "log.parquet").write_text("second")
            raise OSError(28, "No space left on device")
    assert (out / "log.parquet").read_text() == "first"
    # an interrupted run's leftovers are removed by the next run; nothing else remains
    (tmp_path / "runs" / ".x.part-stale").mkdir()
    with OutputFolder(out) as tmp:
        (tmp / "log.parquet").write_text("third")
    assert (out / "log.parquet").read_text() == "third"
    assert not (out / "summary.json").exists()  # the folder is the new run's, whole
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == [".x.lock", "x"]


def test_a_second_run_on_the_same_folder_is_refused(tmp_path):
    from smcspo.io import OutputFolder, OutputError

    out = tmp_path / "x"
    with OutputFolder(out):
        with pytest.raises(OutputError, match="another run is writing it"):
            OutputFolder(out).__enter__()


@pytest.mark.parametrize("make", ["file", "below a file"])
def test_out_that_cannot_be_a_folder_is_refused_before_the_run(tmp_path, make):
    (tmp_path / "f").write_text("")
    out = tmp_path / "f" if make == "file" else tmp_path / "f" / "sub"
    sc = tmp_path / "sc.toml"
    sc.write_text('name = "x"\nduration_s = 600\n')  # would take long: refused first
    res = subprocess.run([sys.executable, "-m", "smcspo", "simulate", str(sc), "--out",
                          str(out)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert "cannot write the output folder" in res.stderr and "simulating" not in res.stderr


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d))
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_an_interrupt_lost_in_a_c_callback_is_delivered_again_not_printed(capsys):
    # Numba compiling in the parent: SIGTERM raised KeyboardInterrupt inside llvmlite's
    # ctypes callback, where Python prints it ("Exception ignored", a traceback) and drops it
    import signal
    import types

    from smcspo.cli import _unraisable

    args = types.SimpleNamespace(exc_type=KeyboardInterrupt, exc_value=KeyboardInterrupt(),
                                 exc_traceback=None, err_msg=None, object=None)
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            _unraisable(args)
            for _ in range(1000):  # the interpreter raises it between these bytecodes
                pass
    finally:
        signal.signal(signal.SIGINT, old)
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads the process table in /proc")
@pytest.mark.parametrize("sig", ["SIGKILL", "SIGTERM"])
def test_killing_a_sweep_ends_its_workers(tmp_path, sig):
    import signal
    import time

    spec = tmp_path / "sw.toml"
    spec.write_text('base = "paper/end-effector"\nruns = 100000\nseed = 0\n'
                    '[vary]\n"mismatch.slave_inertia" = { dist = "uniform", low = 0.9, high = 1.1 }\n')
    proc = subprocess.Popen([sys.executable, "-m", "smcspo", "sweep", str(spec), "--out",
                             str(tmp_path / "out"), "--workers", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.2)
            workers = _children(proc.pid)
        assert workers, "the sweep started no workers"
        time.sleep(1.0)
        proc.send_signal(getattr(signal, sig))
        proc.wait(timeout=30)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), "workers outlived the sweep"
        if sig == "SIGTERM":
            assert proc.returncode == 130 and "Traceback" not in proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)


@pytest.mark.parametrize("address", ["", "127.0.0.1", "tcp://127.0.0.1:abc", "foo://127.0.0.1:8786",
                                     "tcp://:8786", 8786])
def test_a_malformed_scheduler_address_is_refused_before_anything_runs(address):
    from smcspo.sweep import Sweep

    with pytest.raises(ScenarioError, match="tcp://127.0.0.1:8786") as info:
        Sweep({"base": "examples/free-motion", "runs": 2, "vary": {"seed": {"values": [0, 1]}}},
              scheduler=address)
    assert info.value.key == "scheduler"


def test_an_unreachable_scheduler_gets_a_timeout_and_a_message(monkeypatch):
    pytest.importorskip("distributed")
    import socket

    from smcspo.sweep import Sweep
    from smcspo.sweep import run as sweep_run

    with socket.socket() as s:  # a free loopback port that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    sw = Sweep({"base": "examples/free-motion", "runs": 2, "set": {"duration_s": 0.01},
                "vary": {"seed": {"values": [0, 1]}}}, scheduler=f"tcp://127.0.0.1:{port}")
    monkeypatch.setattr(sweep_run, "SCHEDULER_TIMEOUT_S", 2.0)
    with pytest.raises(ScenarioError, match="no Dask scheduler answered"):
        sw.run()


def _smcspo(*args: str, cwd=None, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "smcspo", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("args, key", [
    (["--lambda-d", "1e300", "--eps0", "1"], "lambda_d"),
    (["--lambda-d", "inf", "--eps0", "1"], "lambda_d"),
    (["--lambda-d", "nan", "--eps0", "1"], "lambda_d"),
    (["--lambda-d", "-13", "--eps0", "1"], "lambda_d"),
    (["--tau-hw", "1e-300", "--eps0", "1"], "tau_hw_s"),
    (["--lambda-d", "13", "--eps0", "1e300"], "eps0_deg"),
    (["--lambda-d", "1e9", "--eps0", "1e9"], "lambda_d/eps0_deg"),
    (["--k1", "39", "--k2", "507", "--alpha3", "1e300", "--eps0", "1"], "alpha3"),
    (["--k1", "1e300", "--k2", "507", "--alpha3", "2", "--eps0", "1", "--c", "13",
      "--K", "13", "--plant", "1", "1"], "k1"),
    (["--lambda-d", "13", "--eps0", "1", "--plant", "1e-300", "1"], "plant.J"),
    (["--table3", "--alpha3", "1e300"], "alpha3"),
])
def test_gains_refuses_values_that_overflow_its_arithmetic(args, key):
    res = _smcspo("gains", *args)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert f"<arguments>: {key}:" in res.stderr, res.stderr


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes through folder modes")
def test_out_in_a_read_only_folder_is_refused_before_the_run(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    sc = tmp_path / "sc.toml"
    sc.write_text('name = "x"\nduration_s = 600\n')  # would take long: refused first
    try:
        for out in (ro / "x", ro / "a" / "b"):
            res = _smcspo("simulate", str(sc), "--out", str(out), timeout=60)
            assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
            assert "is not writable" in res.stderr and "simulating" not in res.stderr
        assert not any(ro.iterdir())
    finally:
        ro.chmod(0o755)


def test_out_on_a_read_only_file_system_is_refused_before_anything_is_made(tmp_path,
                                                                           monkeypatch):
    """``os.access`` is what says a file system is read-only (EROFS, root included)."""
    from smcspo.io import OutputError, OutputFolder

    real = os.access
    ro = tmp_path / "mnt"
    ro.mkdir()
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: (
        False if mode & os.W_OK and os.path.abspath(p) == str(ro) else real(p, mode, **kw)))
    for out in (ro / "x", ro / "a" / "b"):
        with pytest.raises(OutputError, match=f"{ro} is not writable"):
            OutputFolder(out).__enter__()
    assert not any(ro.iterdir())


def test_output_files_have_the_users_mode_not_the_temporary_files(tmp_path):
    from smcspo.io import OutputFolder, write_json, write_table

    import pandas as pd

    old = os.umask(0o027)
    try:
        out = tmp_path / "x"
        with OutputFolder(out) as tmp:
            write_json(tmp / "summary.json", {"a": 1})
            write_table(tmp / "log.parquet", pd.DataFrame({"t": [0.0]}))
            write_table(tmp / "sub" / "log.csv", pd.DataFrame({"t": [0.0]}))
    finally:
        os.umask(old)
    assert out.stat().st_mode & 0o777 == 0o750
    for f in ("summary.json", "log.parquet", "sub/log.csv"):
        assert (out / f).stat().st_mode & 0o777 == 0o640, f


def test_simulate_writes_its_files_with_the_umask(tmp_path):
    res = subprocess.run(["sh", "-c", f'umask 022 && exec "{sys.executable}" -m smcspo simulate '
                          f'examples/free-motion --set duration_s=0.05 --out {tmp_path / "o"}'],
                         env=dict(os.environ, MPLBACKEND="Agg"), capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    files = [p for p in (tmp_path / "o").rglob("*")]
    assert any(p.suffix == ".png" for p in files) and any(p.name == "log.parquet" for p in files)
    for p in files:
        assert p.stat().st_mode & 0o777 == (0o755 if p.is_dir() else 0o644), p


def test_reproduce_leaves_the_previous_report_whole_when_it_fails(tmp_path, monkeypatch):
    from smcspo.experiments import reproduce as rp

    out = tmp_path / "results"
    out.mkdir()
    (out / "report.md").write_text("previous")

    def boom(progress, slave):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rp, "run_experiments", boom)
    with pytest.raises(smcspo.SmcspoError, match="previous run's folder is untouched"):
        rp.reproduce(out, progress=lambda s: None)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".results.lock", "results"]
    assert (out / "report.md").read_text() == "previous" and len(list(out.iterdir())) == 1


@pytest.mark.parametrize("sets, key, overridden", [
    (["duration_s=-1"], "duration_s", None),                               # its own key
    (["slave.min_deg=[100, 100, 100]"], "slave.max_deg[1]", "slave.min_deg"),  # spans fields
    (["control_rate_hz=0.1"], "duration_s", "control_rate_hz"),           # zero periods
    (["seed=3", "operator.moves.0.angles_deg=[0, 500]"], "operator.moves[0].angles_deg[1]",
     None),
])
def test_a_bad_set_is_blamed_on_the_override_not_the_file(tmp_path, sets, key, overridden):
    sc = tmp_path / "sc.toml"
    sc.write_text('name = "x"\nduration_s = 2\n[[operator.moves]]\njoint = "link2"\n'
                  'times_s = [0, 1]\nangles_deg = [0, 10]\n')
    res = _smcspo("simulate", str(sc), *[a for s in sets for a in ("--set", s)],
                  "--out", str(tmp_path / "o"), timeout=60)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    assert f"smcspo: error: <override>: {key}:" in res.stderr, res.stderr
    assert str(sc) not in res.stderr
    if overridden:
        assert f"override of {overridden}" in res.stderr
    assert not (tmp_path / "o").exists()


def test_a_file_error_stays_the_files_with_overrides_given(tmp_path):
    sc = tmp_path / "sc.toml"
    sc.write_text('name = "x"\nduration_s = -1\n')
    with pytest.raises(ScenarioError) as info:
        smcspo.load_scenario(str(sc), overrides={"seed": 1})
    assert info.value.file == str(sc) and info.value.key == "duration_s"


@pytest.mark.parametrize("change, key", [
    (lambda raw: raw.__setitem__("duration_s", -1.0), "duration_s"),
    (lambda raw: raw.__setitem__("bogus", 1), "bogus"),
    (lambda raw: raw["mismatch"].__setitem__("slave_inertia", 0.0), "mismatch.slave_inertia"),
])
def test_a_changed_raw_dict_is_blamed_not_the_built_in_file(change, key):
    sc = smcspo.load_scenario("examples/free-motion", overrides={"mismatch.slave_inertia": 1.2})
    change(sc.raw)
    with pytest.raises(ScenarioError) as info:
        smcspo.simulate(sc, overrides={"seed": 1})
    assert info.value.file == "<Scenario.raw>" and info.value.key == key
    assert "changed after loading" in info.value.message
    # unchanged, the same call blames nothing and runs
    ok = smcspo.load_scenario("examples/free-motion", overrides={"mismatch.slave_inertia": 1.2})
    assert smcspo.simulate(ok, overrides={"duration_s": 0.01}).time.size == 10


def test_model_copy_with_an_update_is_validated_and_keeps_raw_in_step():
    from smcspo.config.world import MismatchConfig

    sc = smcspo.load_scenario("examples/free-motion")
    c = sc.model_copy(update={"duration_s": 2, "mismatch": MismatchConfig(slave_inertia=1.5)})
    assert c.duration_s == 2.0 and c.raw["duration_s"] == 2 and sc.duration_s == 30.0
    assert c.mismatch.slave_inertia == (1.5,) * 3
    # raw is what was validated: overriding the copy again keeps the update
    assert smcspo.load_scenario("examples/free-motion").model_copy() == sc
    again = smcspo.Stepper(c, overrides={"seed": 1}).scenario
    assert again.duration_s == 2.0 and again.mismatch.slave_inertia == (1.5,) * 3
    for update, key in (({"duration_s": -1}, "duration_s"),
                        ({"control_rate_hz": 0.01}, "duration_s"),
                        ({"mismatch": {"slave_inertia": -2}}, "mismatch.slave_inertia"),
                        ({"raw": {}}, "raw"), ({"nope": 1}, "nope")):
        with pytest.raises(ScenarioError) as info:
            sc.model_copy(update=update)
        assert info.value.file == "<override>" and info.value.key == key


@pytest.mark.parametrize("spec, key, words", [
    ({"runs": 1_000_000_000, "vary": {"seed": {"dist": "uniform", "low": 0, "high": 1}}},
     "runs", "1e+09 runs"),
    ({"vary": {f"mismatch.slave_inertia.{i}": {"values": [1.0 + k / 100 for k in range(100)]}
               for i in range(3)} | {"mismatch.slave_damping.0": {"values": [1.0] * 100}}},
     'vary."mismatch.slave_inertia.0"', "100 x 100 x 100 x 100 = 1e+08 points"),
    ({"runs": 2000, "vary": {"seed": {"values": list(range(10_000))},
                             "mismatch.slave_inertia": {"dist": "uniform", "low": 1, "high": 2}}},
     "runs", "at each of 10,000 grid points"),
])
def test_a_sweep_beyond_the_limit_is_refused_naming_the_key(spec, key, words):
    from smcspo.sweep import spec_from_dict
    from smcspo.sweep.spec import MAX_RUNS

    with pytest.raises(ScenarioError) as info:
        spec_from_dict({"base": "examples/free-motion", **spec}, file="sw.toml")
    assert info.value.file == "sw.toml" and info.value.key == key
    assert words in info.value.message and f"{MAX_RUNS:,}" in info.value.message


def test_a_sweep_at_the_limit_makes_only_the_runs_it_runs(tmp_path, monkeypatch):
    """MAX_RUNS runs: the first chunk runs at once; no run list is built ahead (only the
    runs of the chunks done are drawn), and the interrupted sweep resumes by run_id."""
    from smcspo.sweep import Sweep
    from smcspo.sweep.spec import MAX_RUNS, SweepSpec

    drawn: list[int] = []
    real = SweepSpec.run_values
    monkeypatch.setattr(SweepSpec, "run_values", lambda self, i: drawn.append(i) or real(self, i))
    spec = {"base": "examples/free-motion", "runs": MAX_RUNS, "chunk_size": 2,
            "set": {"duration_s": 0.01},
            "vary": {"mismatch.slave_inertia": {"dist": "uniform", "low": 0.9, "high": 1.1}}}

    class Stop(Exception):
        pass

    def stop_after(n):
        seen = []

        def hook(rows):
            seen.extend(rows)
            if len(seen) >= n:
                raise Stop
        return hook

    with pytest.raises(Stop):
        Sweep(spec, out=tmp_path / "o", workers=1).run(on_chunk=stop_after(4))
    assert drawn == [0, 1, 2, 3]
    drawn.clear()
    with pytest.raises(Stop):
        Sweep(spec, out=tmp_path / "o", workers=1).run(on_chunk=stop_after(2))
    assert drawn == [4, 5]  # resumed past the runs done, nothing drawn for them


HYDRAULIC = {"slave.model": "hydraulic", "mismatch.slave_inertia": 1.0,
             "mismatch.slave_damping": 1.0}


def test_a_failure_of_the_hydraulic_supply_is_named_as_the_supply():
    """A 1e300 N m torque on the 2nd link: the adaptive steps cannot meet the tolerance
    and the supply pressure becomes NaN; the joints' states stay finite."""
    from smcspo.sim.engine import SUPPLY_SIGNAL

    r = smcspo.simulate("examples/free-motion", overrides={
        **HYDRAULIC, "duration_s": 0.5, "disturbances": [
            {"joint": "link2", "kind": "step", "amplitude_Nm": 1e300, "start_s": 0.1}]})
    d = r.divergence
    assert d is not None and d.joint == "" and d.signal == SUPPLY_SIGNAL and d.non_finite
    assert "the hydraulic supply pressure went non-finite" in str(d)
    assert "joint base" not in str(d)
    assert r.summary()["divergence"]["signal"] == SUPPLY_SIGNAL


@pytest.mark.parametrize("side, signal", [(0, "master observer"), (1, "slave observer")])
def test_divergence_names_the_first_non_finite_signal_not_the_state_check(side, signal):
    """A NaN measurement of one joint: the observer fed by it goes non-finite first
    (then the commands and the world); the report names that observer, not the command
    or the angle the state check trips on."""
    import numpy as np

    st = smcspo.Stepper("examples/free-motion", overrides={"duration_s": 1.0})
    st.step()
    y = np.zeros((2, 3))
    y[:, :] = st.x[[0, 1, 2]], st.x[[6, 7, 8]]
    y[side, 1] = np.nan
    with pytest.raises(smcspo.SmcspoError) as info:
        for _ in range(5):
            st.step(y)
    assert f"{signal} of joint link2 went non-finite" in str(info.value)


def test_a_non_finite_row_is_not_logged_and_the_divergence_names_it():
    import numpy as np

    from smcspo.sim.engine import diagnose, row_is_finite
    from smcspo.sim.params import LOG_SIGNALS, N_LOG, N_LOG_HYDRAULIC

    row = np.ones((N_LOG, 3))
    x = np.zeros(12)
    obs = np.zeros((3, 3))
    assert row_is_finite(row)
    row[LOG_SIGNALS.index("u_s"), 2] = np.nan
    x[6 + 2] = np.inf  # the slave's angle, which the state check would name
    assert not row_is_finite(row)
    d = diagnose(1 + 3 * 2 + 2, 1.0, row, x, obs, obs)
    assert (d.joint, d.signal, d.non_finite) == ("end_effector", "u_s", True)
    hyd = np.ones((N_LOG_HYDRAULIC, 3))
    hyd[N_LOG:, 0] = np.nan  # the base has no cylinder: NaN by design, still data
    assert row_is_finite(hyd)


def test_a_diverged_period_with_a_nan_command_is_dropped_from_the_log(monkeypatch):
    """The kernel's last row (the diverged period) holds a NaN command: simulate keeps the
    periods before it, the divergence names the command."""
    import numpy as np

    from smcspo.sim import engine
    from smcspo.sim.params import LOG_SIGNALS

    real = engine.run

    def run_with_a_nan_command(*args):
        done, status = real(*args)
        log = args[-2]
        log[done - 1, LOG_SIGNALS.index("u_s"), 1] = np.nan
        return done, status

    monkeypatch.setattr(engine, "run", run_with_a_nan_command)
    monkeypatch.setattr(engine, "prepare", lambda *args: (0.0, False))  # a plain function
    # a 1e12 N m push on the 2nd link: no end stop holds it, the loop diverges
    r = smcspo.simulate("examples/free-motion", overrides={"duration_s": 10.0, "disturbances": [{"joint": "link2", "kind": "step", "amplitude_Nm": 1e12, "start_s": 1.0}]})
    d = r.divergence
    assert d is not None and (d.signal, d.joint) == ("u_s", "link2")
    assert r.time.size == round(d.time_s * 1000) - 1  # the NaN row is not in the log
    assert np.isfinite(r.log).all()


@pytest.mark.parametrize("key, value", [("observer.slave.lambda_d", 1e150),
                                        ("observer.master.tau_hw_s", 1e-300)])
def test_an_observer_design_out_of_range_is_blamed_on_the_scenarios_key(tmp_path, key, value):
    sc = tmp_path / "sc.toml"
    section, field = key.rsplit(".", 1)
    sc.write_text(f'name = "x"\nduration_s = 1\n[{section}]\n{field} = {value!r}\n'
                  'eps0_deg = 1\n')
    with pytest.raises(ScenarioError) as info:
        smcspo.load_scenario(str(sc))
    assert info.value.file == str(sc) and info.value.key == key
