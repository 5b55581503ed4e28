"""The worked examples (``examples/notebooks/*.py``, jupytext percent scripts) run to the
end as they are, so that they cannot rot. Each asserts what it shows (the paper's Table 4
met, the estimate's RMS error equal to the summary's, Stepper equal to simulate, ...)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "examples" / "notebooks").glob("*.py"))


def test_there_are_the_four_worked_examples():
    assert {p.stem for p in NOTEBOOKS} >= {"paper_end_effector", "contact_estimate",
                                           "robustness_sweep", "stepper_device"}


@pytest.mark.parametrize("script", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_worked_example_runs(script, tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg",
           "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
