"""The layout's contracts, checked on the import graph of the source.

What runs on the real-time computers (:mod:`smcspo.control`) never imports what stands
in for the hardware (:mod:`smcspo.world`) or the simulator (:mod:`smcspo.sim`), directly
or through another module: what runs on hardware cannot see the plant. The shared
equations (:mod:`smcspo.models`) know neither side.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import smcspo

PACKAGE = Path(smcspo.__file__).resolve().parent

#: Packages a side may not reach, by the side.
FORBIDDEN = {
    "smcspo.control": ("smcspo.world", "smcspo.sim", "smcspo.sweep", "smcspo.experiments",
                       "smcspo.analysis", "smcspo.identify"),
    "smcspo.models": ("smcspo.world", "smcspo.sim", "smcspo.control", "smcspo.config"),
    "smcspo.world": ("smcspo.control", "smcspo.sim", "smcspo.sweep", "smcspo.experiments"),
}


def module_of(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def imports(path: Path) -> set[str]:
    """The smcspo modules a file imports, at any depth of its code (function-level
    imports included)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("smcspo"))
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.startswith("smcspo"):
                out.add(node.module)
                out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def graph() -> dict[str, set[str]]:
    mods = {module_of(p): p for p in PACKAGE.rglob("*.py")}
    g = {}
    for name, path in mods.items():
        # an imported name that is not a module counts as its module
        g[name] = {m if m in mods else m.rsplit(".", 1)[0] for m in imports(path)}
        g[name] = {m for m in g[name] if m in mods}
    return g


def reachable(g: dict[str, set[str]], start: str) -> dict[str, list[str]]:
    """Every module reachable from ``start``, with one import chain to it."""
    seen = {start: [start]}
    todo = [start]
    while todo:
        m = todo.pop()
        for n in g.get(m, ()):
            # importing smcspo.x runs smcspo/__init__, which is not the side's choice
            if n == "smcspo" or n in seen:
                continue
            seen[n] = seen[m] + [n]
            todo.append(n)
    return seen


@pytest.mark.parametrize("side", list(FORBIDDEN))
def test_side_does_not_import_what_it_must_not_see(side):
    g = graph()
    members = [m for m in g if m == side or m.startswith(side + ".")]
    assert members, side
    bad = []
    for m in members:
        for n, chain in reachable(g, m).items():
            if any(n == f or n.startswith(f + ".") for f in FORBIDDEN[side]):
                bad.append(" -> ".join(chain))
    assert not bad, "\n".join(sorted(bad))


def test_the_graph_sees_a_forbidden_import():
    """Negative control: the check finds the simulator's imports of the world."""
    g = graph()
    assert any(n.startswith("smcspo.world") for n in reachable(g, "smcspo.sim.loop"))
