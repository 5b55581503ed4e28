"""The documentation site builds with warnings as errors, and its generated pages say
what the code does: the scenario reference names every key a scenario file can hold."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from smcspo.config import list_builtin, load_scenario
from smcspo.config.dump import file_dict
from smcspo.config.reference import reference_keys, reference_markdown

ROOT = Path(__file__).resolve().parent.parent


def _flat_keys(tree, prefix=""):
    """Dotted keys of a scenario file's tree, list indices dropped."""
    for key, value in tree.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            yield from _flat_keys(value, path)
        elif isinstance(value, list) and (not value or isinstance(value[0], dict)):
            for item in value:
                yield from _flat_keys(item, path)
        else:
            yield path


def test_the_site_builds_strict(tmp_path):
    pytest.importorskip("mkdocs", reason="the docs extra: pip install '.[docs]'")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1",
           "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict",
                          "--site-dir", str(tmp_path / "site")],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-4000:]
    site = tmp_path / "site"
    ref = (site / "scenario-reference" / "index.html").read_text()
    assert "force_scale" in ref and "[[environment.obstacles]]" in ref
    for page in ("departures", "api", "examples/stepper_device", "howto/tuning"):
        assert (site / page / "index.html").is_file(), page
    api = (site / "api" / "index.html").read_text()
    import smcspo

    for name in smcspo.__all__:
        assert f'id="smcspo.{name}"' in api, name


def test_the_scenario_reference_names_every_key_the_built_in_scenarios_write():
    keys = set(reference_keys())
    text = reference_markdown()
    for name in list_builtin():
        for key in _flat_keys(file_dict(load_scenario(name))):
            assert key in keys, (name, key)
            section, _, leaf = key.rpartition(".")
            # the key's row sits under its section's heading
            block = re.split(r"^## ", text, flags=re.M)
            title = "Top level" if not section else section
            rows = [b for b in block if b.startswith(("Top level" if not section
                                                      else f"`[{title}]`", f"`[[{title}]]`"))]
            assert rows and f"| `{leaf}` |" in rows[0], (name, key)


def test_the_scenario_reference_gives_ranges_and_preset_values():
    text = reference_markdown()
    assert "| `duration_s` | number > 0, <= 100000 | 30 (preset) |" in text
    assert "| `force_scale` | number >= 0; one, or a list `[base, link2, end_effector]` | 0.004 (preset) |" in text
    assert '| `side` | one of `"above"`, `"below"` | required |' in text


def test_every_scenario_key_has_a_meaning_in_the_reference():
    """No row of the reference has an empty meaning column: every field of every
    section (the hydraulic ones included) carries its attribute docstring."""
    text = reference_markdown()
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    assert len(rows) >= len(reference_keys())
    meaning = {row: row.rstrip().rstrip("|").rsplit("|", 1)[1].strip() for row in rows}
    empty = [row.split("|")[1].strip() for row, text in meaning.items() if not text]
    assert not empty, f"keys without a meaning: {empty}"
    hydraulic = re.search(r"^## `\[hydraulic\.cylinder\]`.*?(?=^## )", text, flags=re.M | re.S)
    assert hydraulic and "| `piston_mass_kg` |" in hydraulic.group(0)
    assert "A8's M_p" in hydraulic.group(0)


def test_notebook_pages_keep_text_and_code_apart():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        from hooks import notebook_markdown
    finally:
        sys.path.pop(0)
    md = notebook_markdown("# ---\n# header\n# ---\n\n# %% [markdown]\n# # Title\n#\n# Text.\n\n"
                           "# %%\nx = 1\n", "n.py")
    assert md.startswith("# Title\n\nText.\n\n```python\nx = 1\n```")
