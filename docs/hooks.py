"""MkDocs hooks: the pages written from the code, so that they cannot drift from it.

- ``scenario-reference.md``: :func:`smcspo.config.reference.reference_markdown`, from the
  scenario schema;
- ``departures.md``: :data:`smcspo.paper.DEPARTURES`, the records the README and the
  reproduce report print;
- ``examples/<name>.md``: each jupytext percent script of ``examples/notebooks/`` as a
  page, its Markdown cells as text and its code cells as code (``tests/test_notebooks.py``
  runs the scripts themselves).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "examples" / "notebooks"
sys.path.insert(0, str(ROOT / "src"))  # this tree's smcspo, installed or not

_CELL = re.compile(r"^# %%(.*)$", re.M)


def notebook_markdown(text: str, name: str) -> str:
    """A jupytext percent script as Markdown: ``# %% [markdown]`` cells uncommented, code
    cells fenced; the YAML header (before the first cell) dropped."""
    parts = _CELL.split(text)
    out = []
    for marker, body in zip(parts[1::2], parts[2::2]):
        if "[markdown]" in marker:
            lines = [ln[2:] if ln.startswith("# ") else ln.lstrip("#")
                     for ln in body.strip("\n").splitlines()]
            out.append("\n".join(lines))
        elif body.strip():
            out.append("```python\n" + body.strip("\n") + "\n```")
    src = f"examples/notebooks/{name}"
    out.append(f"*The script `{src}`, run as it is by the tests (`tests/test_notebooks.py`); "
               f"`jupytext --to notebook {src}` opens it as a notebook.*")
    return "\n\n".join(out) + "\n"


def departures_markdown() -> str:
    from smcspo.paper import DEPARTURES

    L = ["# Where the code departs from the printed paper", "",
         "Each departure is derived from the paper's own definitions and explained in the "
         "docstring of the code it concerns. This page is written from "
         "`smcspo.paper.DEPARTURES`, the records the README lists and `smcspo reproduce` "
         "reports, each there with what its run shows of it.", ""]
    for d in DEPARTURES:
        L += [f"## {d.equation}", "",
              f"- **The paper prints**: {d.printed}.", f"- **The code**: {d.code}.",
              f"- **Why**: {d.why}.", ""]
    return "\n".join(L)


def generated_pages() -> dict[str, str]:
    """Every generated page, by its path in the site's sources."""
    from smcspo.config.reference import reference_markdown

    pages = {"scenario-reference.md": reference_markdown(),
             "departures.md": departures_markdown()}
    for path in sorted(NOTEBOOKS.glob("*.py")):
        pages[f"examples/{path.stem}.md"] = notebook_markdown(path.read_text(), path.name)
    return pages


def on_files(files, config):
    from mkdocs.structure.files import File

    for path, content in generated_pages().items():
        files.append(File.generated(config, path, content=content))
    return files
