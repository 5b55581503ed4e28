"""Every command of the README's ``bash`` blocks runs, in order, in a fresh folder, as a
new user would type it (through ``python -m smcspo``, so that this tree is the one run).

Left out, each for its reason (:data:`SKIP`): the two install lines, the timing benchmarks
and anything that needs a Dask cluster or the network. A command that is too long for CI
would run as a variant (:data:`VARIANTS`), said so beside it; none is at present (on the
shared 2-core machine, loaded, the whole README took 299 s: 89 s for ``reproduce --slave
hydraulic``, 57 s for ``reproduce``, 30 s for the sweep, 6-29 s for each other command, of
which about 7 s is the loaded machine's Python start-up). A line this module does not know
runs as written, so a new README command is tested at once.
"""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"

#: Commands not run, by their first words, with the reason.
SKIP = {
    # an install line is skipped whole: "pip install . && smcspo reproduce" runs the
    # reproduce below, "pip install .[test] && pytest" this very test suite
    ("python3", "-m", "pip"): "installs the package (what CI does before the tests)",
    ("python", "-m", "benchmarks"): "a timing benchmark; its agreement checks are "
                                    "tests/test_benchmarks.py",
    ("python", "-m", "benchmarks.compare_revisions"): "needs two checkouts (OLD, NEW) and "
                                                      "is a timing benchmark",
    ("python", "-m", "benchmarks.hydraulic_budget"): "a timing benchmark; its bounded form "
                                                     "is tests/test_benchmarks.py",
    ("smcspo", "view"): "serves the console until stopped; tests/test_view.py starts it on "
                        "a run and drives the page in a browser",
}
#: Words that mark a command needing a Dask cluster or the network.
NEEDS_CLUSTER = ("--scheduler", "dask", "tcp://", "tls://")

#: Commands run with changes, by the README's line: (the arguments added, why).
VARIANTS: dict[str, tuple[list[str], str]] = {}

#: Seconds any one command may take (a bound, not a timing test).
TIMEOUT_S = 900


def readme_commands() -> list[str]:
    """The lines of the README's ``bash`` blocks, comments and blank lines dropped."""
    blocks = re.findall(r"^```bash\n(.*?)^```", README.read_text(), re.M | re.S)
    return [line.strip() for block in blocks for line in block.splitlines()
            if line.strip() and not line.strip().startswith("#")]


def skip_reason(words: list[str]) -> str | None:
    for prefix, reason in SKIP.items():
        if tuple(words[: len(prefix)]) == prefix:
            return reason
    if any(w.startswith(NEEDS_CLUSTER) or w in NEEDS_CLUSTER for w in words):
        return "needs a Dask cluster or the network"
    return None


def test_the_readme_has_commands_and_the_install_lines_are_known():
    lines = readme_commands()
    assert len(lines) >= 10
    assert sum(skip_reason(shlex.split(line, comments=True)) is not None
               and "pip" in line for line in lines) == 2  # the two install lines


def test_every_readme_command_runs(tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    ran = []
    for line in readme_commands():
        for part in line.split(" && "):
            words = shlex.split(part, comments=True)
            if skip_reason(words):
                break
            extra = VARIANTS.get(part.split("#")[0].strip(), ([], ""))[0]
            if words[0] == "smcspo":
                argv = [sys.executable, "-m", "smcspo", *words[1:], *extra]
            elif words[0] in ("python", "python3"):
                argv = [sys.executable, *words[1:], *extra]
            else:
                pytest.fail(f"README command of an unknown program: {part!r}")
            r = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, env=env,
                               timeout=TIMEOUT_S, stdin=subprocess.DEVNULL)
            assert r.returncode == 0, f"{part!r} exited {r.returncode}:\n{r.stderr[-3000:]}"
            assert "Traceback" not in r.stderr, part
            # "# -> runs/x/": the folder the README says the command writes
            said = re.search(r"#\s*->\s*(\S+/)", part)
            if said and "<" not in said.group(1):
                assert (tmp_path / said.group(1)).is_dir(), f"{part!r}: no {said.group(1)}"
            ran.append(words[:3])
    assert ["smcspo", "scenario", "new"] in ran and ["smcspo", "reproduce", "--out"] in ran
