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
    assert made and all(m.startswith("runs/victim/") for m in made), made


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
