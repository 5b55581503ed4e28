"""``smcspo scenario show`` and ``new``: the resolved scenario as a file that runs to the
same log, and a commented starting file."""

import subprocess
import sys
import tomllib

import numpy as np
import pytest

from smcspo.cli import main
from smcspo.config import list_builtin, load_scenario, loads_scenario
from smcspo.config.cli import renamed
from smcspo.config.dump import dumps_scenario, file_dict
from smcspo.experiments.hydraulic import hydraulic_overrides
from smcspo.sim.engine import simulate

#: The fields a scenario file can give (the loader fills source_file and raw).
LOADER_FILLED = {"source_file", "raw"}


def same_scenario(a, b) -> bool:
    return a.model_dump(exclude=LOADER_FILLED) == b.model_dump(exclude=LOADER_FILLED)


def shown(name, overrides=None, tmp_path=None) -> str:
    """What ``smcspo scenario show`` prints, through the command's own entry point."""
    args = ["scenario", "show", name]
    for k, v in (overrides or {}).items():
        args += ["--set", f"{k}={v}"]
    r = subprocess.run([sys.executable, "-m", "smcspo", *args], capture_output=True,
                       text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    return r.stdout


@pytest.mark.parametrize("name", list_builtin())
def test_show_of_every_builtin_loads_to_the_same_scenario(name):
    sc = load_scenario(name)
    again = loads_scenario(dumps_scenario(sc), file="<shown>")
    assert same_scenario(sc, again)
    # every key a section holds a value for is written
    assert set(file_dict(sc)) >= {"name", "duration_s", "master", "slave", "impedance",
                                  "observer", "controller", "sensors", "operator"}


@pytest.mark.parametrize("name", list_builtin())
def test_show_runs_to_the_same_log(name):
    short = {"duration_s": 1.5}
    sc = load_scenario(name, overrides=short)
    text = dumps_scenario(sc)
    assert tomllib.loads(text)["duration_s"] == 1.5
    a, b = simulate(sc), simulate(loads_scenario(text, file="<shown>"))
    assert a.divergence is None and b.divergence is None
    # bit-identical (a hydraulic log holds NaN for the base's cylinder rows)
    assert np.array_equal(a.time, b.time) and np.array_equal(a.log, b.log, equal_nan=True)


def test_show_of_the_hydraulic_slave_runs_to_the_same_log():
    # all of [hydraulic.*] is written, the interface model's fields that default to the
    # plant's left out (they hold no value)
    sc = load_scenario("paper/end-effector-contact",
                       overrides=hydraulic_overrides({"duration_s": 0.3}))
    text = dumps_scenario(sc)
    raw = tomllib.loads(text)
    assert raw["slave"]["model"] == "hydraulic" and "valve" in raw["hydraulic"]
    assert raw["hydraulic"]["interface"]["model"] == {}
    again = loads_scenario(text, file="<shown>")
    assert same_scenario(sc, again)
    a, b = simulate(sc), simulate(again)
    assert np.array_equal(a.log, b.log, equal_nan=True)  # the base has no cylinder: NaN


def test_show_writes_the_observer_form_the_file_gave(scenario_text):
    sc = scenario_text('name = "x"\nduration_s = 1\n[observer.slave]\ntau_hw_s = 0.004\n'
                       "eps0_deg = 1\n[[disturbances]]\njoint = \"link2\"\nkind = \"step\"\n"
                       "amplitude_Nm = 5\n")
    raw = file_dict(sc)
    assert set(raw["observer"]["slave"]) == {"tau_hw_s", "eps0_deg"}  # not eq. 32's gains
    assert set(raw["observer"]["master"]) == {"lambda_d", "eps0_deg"}
    assert "phase_deg" not in raw["disturbances"][0]  # refused for a step
    assert same_scenario(sc, loads_scenario(dumps_scenario(sc)))


def test_show_names_a_replay_csv_so_that_it_loads_from_anywhere(tmp_path):
    (tmp_path / "rec.csv").write_text("t,theta_m_deg.link2\n0,0\n0.5,1.5\n1,3\n")
    f = tmp_path / "replay.toml"
    f.write_text('name = "replay"\nduration_s = 1\n[operator]\nreplay_csv = "rec.csv"\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    text = shown(str(f), tmp_path=elsewhere)
    again, sc = loads_scenario(text, file="<shown>", base_dir=elsewhere), load_scenario(f)
    assert again.operator.replay_csv == str((tmp_path / "rec.csv").resolve())
    assert again.operator.replay == sc.operator.replay
    assert same_scenario(sc.model_copy(update={"operator": again.operator}), again)
    assert np.array_equal(simulate(sc).log, simulate(again).log)


def test_show_command_applies_overrides_and_says_what_it_shows():
    text = shown("paper/end-effector", {"impedance.damping": 150, "slave.model": '"hydraulic"',
                                        "mismatch.slave_inertia": 1, "mismatch.slave_damping": 1})
    assert text.startswith("# paper/end-effector --set impedance.damping=150")
    sc = loads_scenario(text)
    assert sc.impedance.damping == (150.0,) * 3 and sc.slave.model == "hydraulic"


def test_show_refuses_a_bad_scenario_cleanly(tmp_path):
    r = subprocess.run([sys.executable, "-m", "smcspo", "scenario", "show", "paper/nope"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "built-in scenarios" in r.stderr


# ----------------------------------------------------------------------------- new


def test_new_copies_the_builtin_with_its_comments_under_the_files_name(tmp_path):
    dest = tmp_path / "my-contact.toml"
    assert main(["scenario", "new", "--from", "paper/end-effector-contact", str(dest)]) == 0
    text = dest.read_text()
    original = load_scenario("paper/end-effector-contact")
    assert "# A \"hard object\": 1e5 N m/rad" in text  # the built-in's comments kept
    sc = load_scenario(dest)
    assert sc.name == "my-contact"
    assert same_scenario(sc, original.model_copy(update={"name": "my-contact"}))
    assert (dest.stat().st_mode & 0o777) == 0o666 & ~_umask()  # the user's umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["my-contact.toml"]  # no temporary


def test_new_refuses_to_overwrite(tmp_path):
    dest = tmp_path / "mine.toml"
    dest.write_text("precious")
    r = subprocess.run([sys.executable, "-m", "smcspo", "scenario", "new", str(dest)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "already exists" in r.stderr and "Traceback" not in r.stderr
    assert dest.read_text() == "precious"


def test_new_refuses_a_missing_folder_and_a_name_without_toml(tmp_path):
    assert main(["scenario", "new", str(tmp_path / "no" / "x.toml")]) == 2
    assert main(["scenario", "new", str(tmp_path / "x.txt")]) == 2
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("text, expected_head", [
    ('# c\nname = "old" # why\nx = 1\n[t]\nname = "inner"\n', '# c\nname = "new \\"q\\"" # why\nx = 1\n'),
    ("name='old'\n", 'name="new \\"q\\""\n'),
    ("# only a comment\nduration_s = 1\n", '# only a comment\nname = "new \\"q\\""\nduration_s'),
])
def test_renamed_changes_the_top_level_name_only(text, expected_head):
    out = renamed(text, 'new "q"')
    assert out.startswith(expected_head)
    assert 'name = "inner"' in out or "inner" not in text
    assert tomllib.loads(out)["name"] == 'new "q"'


def _umask() -> int:
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask
