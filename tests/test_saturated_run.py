"""A run whose slave command sits at its limit is not reported as a healthy one (issue 18,
part 5): ``summary.json`` flags it per joint and for the run, and ``smcspo simulate``
warns and exits as it does for a diverged run (1), with the run's files kept."""

import json

import pytest

from smcspo.analysis.summary import SATURATED_SHARE
from smcspo.cli import main
from smcspo.paper import JOINTS

#: The hydraulic free-motion example, 2 s (the end effector still at 0 deg, where its
#: gravity 0.5 M L g sin(th) is 0; link2 at 0 deg needs M L g = 196 N m to be held).
HYDRAULIC_FREE = ["examples/free-motion", "--no-figures", "--set", 'slave.model="hydraulic"',
                  "--set", "duration_s=2"]


def _simulate(tmp_path, capsys, *sets):
    out = tmp_path / "run"
    rc = main(["simulate", *HYDRAULIC_FREE, *[a for s in sets for a in ("--set", s)],
               "--out", str(out)])
    return rc, json.loads((out / "summary.json").read_text()), capsys.readouterr().err


def _flags_follow_the_rule(s):
    for j in JOINTS:
        m = s[j]
        assert m["saturated_fraction"] == pytest.approx(m["saturated_s"] / s["simulated_s"])
        assert m["saturated"] is (m["saturated_fraction"] >= SATURATED_SHARE
                                  and m["saturated_s"] > 0.0)
    assert s["saturated"] is any(s[j]["saturated"] for j in JOINTS)


def test_a_run_saturated_from_the_start_is_flagged_and_exits_1(tmp_path, capsys):
    """u_s limited to 10 N m cannot hold link2 (196 N m of gravity at 0 deg): it sits
    at the limit from the first periods; the run finishes (``diverged: false``) but is
    flagged ``saturated``, warned about, and the command exits 1."""
    rc, s, err = _simulate(tmp_path, capsys, "slave.torque_limit_Nm=10")
    assert s["diverged"] is False
    _flags_follow_the_rule(s)
    link2 = s["link2"]
    assert link2["saturated"] is True and s["saturated"] is True
    assert link2["first_saturated_s"] < 0.1 and link2["saturated_fraction"] > 0.75
    assert "smcspo: warning: link2: the slave's command sat at its limit" in err
    assert "smcspo: error: the slave's command saturated on link2" in err
    assert "Traceback" not in err
    assert rc == 1


def test_the_default_hydraulic_run_is_not_flagged_and_exits_0(tmp_path, capsys):
    """Negative control: the preset's limit (50 kN m) on the same run."""
    rc, s, err = _simulate(tmp_path, capsys)
    _flags_follow_the_rule(s)
    assert s["saturated"] is False and s["diverged"] is False
    assert all(s[j]["saturated_fraction"] == 0.0 for j in JOINTS)
    assert "saturated" not in err
    assert rc == 0
