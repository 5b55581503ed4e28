"""The scenario reference, written from the schema itself so that it cannot drift from it.

:func:`reference_markdown` walks the sections of :class:`~smcspo.config.scenario.Scenario`
the way the loader does (:mod:`smcspo.config.keys`) and gives, for every key a file may
write: its type and allowed range (from the field's annotation and its constraints), the
value it takes from the ``paper`` preset or the schema's default, and its meaning (the
attribute docstring beside the field in the schema's source). The documentation site
builds its *Scenario reference* page from it (``docs/hooks.py``), and
``tests/test_docs.py`` checks that it names every key.
"""

from __future__ import annotations

import ast
import functools
import inspect
import textwrap
import types
import typing
from typing import Any

import annotated_types as at
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from smcspo.config.fields import Section, broadcast_per_cylinder, broadcast_per_joint
from smcspo.config.keys import allowed_keys, nested_model
from smcspo.config.presets import PRESETS
from smcspo.config.scenario import Scenario
from smcspo.paper import CYLINDER_JOINTS, JOINTS

__all__ = ["reference_markdown", "reference_keys"]

#: The bounds pydantic keeps as ``annotated_types`` metadata, and how they read.
_BOUNDS = ((at.Gt, "gt", "> {}"), (at.Ge, "ge", ">= {}"), (at.Lt, "lt", "< {}"),
           (at.Le, "le", "<= {}"), (at.MinLen, "min_length", "at least {} entries"))


@functools.cache
def _attribute_docs(cls: type) -> dict[str, str]:
    """The string literal that follows each annotated attribute in a class body (and its
    bases'), as Sphinx and mkdocstrings read attribute docstrings."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass in (object, BaseModel) or not issubclass(klass, BaseModel):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for stmt, nxt in zip(body, body[1:]):
            if (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)
                    and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                    and isinstance(nxt.value.value, str)):
                docs[stmt.target.id] = inspect.cleandoc(nxt.value.value)
    return docs


def _walk(ann: Any, found: dict[str, Any]) -> Any:
    """Strip ``Annotated`` and ``Optional`` from ``ann``, collecting the bounds and the
    broadcast validators met on the way into ``found``; returns the bare type."""
    while True:
        origin = typing.get_origin(ann)
        if origin is typing.Annotated:
            base, *meta = typing.get_args(ann)
            _collect(meta, found)
            ann = base
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(ann) if a is not type(None)]
            if len(args) != 1:
                return ann
            ann = args[0]
        else:
            return ann


def _collect(meta: list[Any], found: dict[str, Any]) -> None:
    for m in meta:
        func = getattr(m, "func", None)
        if func is broadcast_per_joint:
            found["per"] = "joint"
        elif func is broadcast_per_cylinder:
            found["per"] = "cylinder"
        elif isinstance(m, FieldInfo):
            _collect(m.metadata, found)
        for kind, attr, text in _BOUNDS:
            if isinstance(m, kind):
                found.setdefault("bounds", []).append(text.format(f"{getattr(m, attr):g}"))


def _type_text(field: FieldInfo) -> str:
    """``number > 0, per joint`` and the like: what the file may write for ``field``."""
    found: dict[str, Any] = {}
    _collect(field.metadata, found)
    ann = _walk(field.annotation, found)
    origin = typing.get_origin(ann)
    if origin is tuple:
        args = typing.get_args(ann)
        if len(args) == 2 and args[1] is Ellipsis:
            inner = _walk(args[0], found)
            kind = "list of numbers" if inner is float else f"list of {getattr(inner, '__name__', inner)}"
        else:
            inner = _walk(args[0], found)  # a per-joint or per-cylinder tuple
            kind = "number" if inner is float else str(inner)
    elif origin is typing.Literal:
        kind = "one of " + ", ".join(f'`"{a}"`' for a in typing.get_args(ann))
    elif origin is dict:
        kind = "table"
    else:
        kind = {float: "number", int: "integer", str: "string", bool: "true or false"}.get(
            ann, getattr(ann, "__name__", str(ann)))
    bounds = found.get("bounds", [])
    if kind == "string" and "at least 1 entries" in bounds:
        kind, bounds = "non-empty string", [b for b in bounds if b != "at least 1 entries"]
    parts = [kind] + [b.replace("at least 1 entries", "at least one entry") for b in bounds]
    text = " ".join(parts[:1]) + ("" if len(parts) == 1 else " " + ", ".join(parts[1:]))
    if found.get("per") == "joint":
        text += f"; one, or a list `[{', '.join(JOINTS)}]`"
    elif found.get("per") == "cylinder":
        text += f"; one, or a list `[{', '.join(CYLINDER_JOINTS)}]`"
    return text


def _value_text(value: Any) -> str:
    if value is None or value is PydanticUndefined:
        return ""
    if isinstance(value, (tuple, list)):
        if value and len(set(map(repr, value))) == 1 and len(value) in (2, 3):
            return _value_text(value[0])
        return "[" + ", ".join(_value_text(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, BaseModel):
        return ""
    return str(value)


def _default(field: FieldInfo, preset: Any) -> str:
    if preset is not None and not isinstance(preset, dict):
        return f"{_value_text(preset)} (preset)"
    if field.is_required():
        return "required"
    if field.default_factory is not None:
        return ""
    return _value_text(field.default)


def _sections(model: type[Section], path: str, preset: Any, is_list: bool,
              out: list[tuple[str, bool, type[Section], Any]]) -> None:
    out.append((path, is_list, model, preset))
    for key in allowed_keys(model):
        sub, seq = nested_model(model.model_fields[key].annotation)
        if sub is not None:
            sub_preset = preset.get(key) if isinstance(preset, dict) else None
            _sections(sub, f"{path}.{key}" if path else key, sub_preset, seq, out)


def reference_keys() -> list[str]:
    """Every dotted key a scenario file may write (sections' keys under their path)."""
    keys = []
    for path, _, model, _ in _all_sections():
        for key in allowed_keys(model):
            if nested_model(model.model_fields[key].annotation)[0] is None:
                keys.append(f"{path}.{key}" if path else key)
    return keys


def _all_sections() -> list[tuple[str, bool, type[Section], Any]]:
    out: list[tuple[str, bool, type[Section], Any]] = []
    _sections(Scenario, "", PRESETS["paper"], False, out)
    return out


def _cell(text: str) -> str:
    return " ".join(text.replace("|", "\\|").split())


def reference_markdown() -> str:
    """The scenario reference as Markdown: one table a section, every key of the schema."""
    L = ["# Scenario reference", "",
         "Generated from the schema (`smcspo.config.reference`, from the pydantic models "
         "of `smcspo.config.schema`), so it names every key the loader accepts and no "
         "other. A scenario file is TOML; it starts from a preset (`preset = \"paper\"`, "
         "the only one: Tables 2 and 3 of the paper and the choices of "
         "`smcspo/config/presets.py`) and overrides it key by key. *Default* is the "
         "preset's value where it has one, else the schema's; *required* keys must be in "
         "the file. A per-joint value is one number for all three joints or a list "
         f"`[{', '.join(JOINTS)}]`. Angles are in degrees where the key says `_deg` (and "
         "the SPO and controller gains `k1`, `k2`, `K`, `boundary`, which the paper "
         "states in degrees); everything else is SI, with radians inside stiffness and "
         "damping.", "",
         "`smcspo scenario show NAME` prints a built-in scenario with every key resolved; "
         "`smcspo scenario new --from NAME FILE` writes one to edit.", "",
         "There is no key for the initial angles: each joint starts at the first "
         "waypoint of its `[[operator.moves]]` (or the first row of `replay_csv`), "
         "0 deg on a joint with neither.", ""]
    for path, is_list, model, preset in _all_sections():
        docs = _attribute_docs(model)
        title = "Top level" if not path else (f"`[[{path}]]`" if is_list else f"`[{path}]`")
        L += [f"## {title}", ""]
        doc = inspect.getdoc(model) if model is not Scenario else None
        if doc and doc != inspect.getdoc(Section):
            L += [_cell(doc.split("\n\n")[0]), ""]
        if is_list:
            L += ["An array of tables: each `[[" + path + "]]` block adds one entry.", ""]
        rows = []
        for key in allowed_keys(model):
            field = model.model_fields[key]
            if nested_model(field.annotation)[0] is not None:
                continue
            p = preset.get(key) if isinstance(preset, dict) else None
            rows.append(f"| `{key}` | {_cell(_type_text(field))} | {_cell(_default(field, p))} "
                        f"| {_cell(docs.get(key, ''))} |")
        if rows:
            L += ["| key | type, allowed | default | meaning |", "|---|---|---|---|", *rows, ""]
        else:
            L += ["Sections only (below).", ""]
    return "\n".join(L)
