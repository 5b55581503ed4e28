"""The schema read as a tree of keys: which keys a section allows, which fields hold
sections or per-joint values, and how a path through it is written (``a.b[0].c``).

The loader walks this tree to refuse unknown keys before validation, to apply dotted
overrides, and to name the key an error belongs to.
"""

from __future__ import annotations

import difflib
import functools
import types
import typing
from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel

from smcspo.config.fields import Section, broadcast_per_joint
from smcspo.config.scenario import Scenario
from smcspo.errors import ScenarioError


def allowed_keys(model: type[Section]) -> list[str]:
    """Keys a file may write in the section described by ``model``."""
    return list(_allowed(model))


@functools.cache
def _allowed(model: type[Section]) -> tuple[str, ...]:
    return tuple(k for k in model.model_fields if k not in model.internal_keys)


@functools.cache
def _field_model(model: type[BaseModel], key: str) -> tuple[type[BaseModel] | None, bool]:
    """:func:`nested_model` of a section's field (the schema is fixed: computed once)."""
    return nested_model(model.model_fields[key].annotation)


def format_key(path: typing.Sequence[str | int]) -> str:
    """``["operator", "moves", 0, "angles_deg"]`` -> ``"operator.moves[0].angles_deg"``."""
    out = ""
    for seg in path:
        if isinstance(seg, int):
            out += f"[{seg}]"
        else:
            out += ("." if out else "") + str(seg)
    return out


#: Lists and tables inside one value, at most. A scenario's values are numbers, strings,
#: booleans or lists of them; the bound lets a tree built from a file or a caller be
#: copied, merged and validated without exhausting Python's recursion limit.
MAX_NESTING = 16


def check_keys(model: type[BaseModel], data: Any, file: str,
               path: tuple[str | int, ...] = ()) -> None:
    """Refuse keys the schema does not have, naming the keys allowed there, and values
    nested deeper than :data:`MAX_NESTING` (see :func:`check_nesting`)."""
    if not isinstance(data, Mapping):
        check_nesting(data, file, path)
        return
    allowed = _allowed(model)  # type: ignore[arg-type]
    for key, value in data.items():
        if key not in allowed:
            raise ScenarioError(file, format_key(path + (key,)),
                                unknown_key_message(str(key), list(allowed)))
        sub, is_seq = _field_model(model, key)
        if sub is not None and is_seq and isinstance(value, list):
            for i, item in enumerate(value):
                check_keys(sub, item, file, path + (key, i))
        elif sub is not None and not is_seq:
            check_keys(sub, value, file, path + (key,))
        else:
            check_nesting(value, file, path + (key,))


def check_nesting(value: Any, file: str, path: str | tuple[str | int, ...]) -> None:
    """Refuse a value with lists or tables nested more than :data:`MAX_NESTING` deep,
    naming the dotted key ``path`` (a key, or the path of one).

    The walk keeps its own stack, so that the check itself cannot exhaust the recursion
    limit, and stops at the bound, so that it ends on a structure that contains itself.
    """
    if not isinstance(value, (Mapping, list, tuple)):
        return
    if not isinstance(value, Mapping) and not any(isinstance(v, (Mapping, list, tuple))
                                                  for v in value):
        return  # a list of values: the common case, one level
    key = path if isinstance(path, str) else None
    stack = [(value, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, Mapping):
            children = list(node.values())
        elif isinstance(node, (list, tuple)):
            children = list(node)
        else:
            continue
        if depth == MAX_NESTING:
            raise ScenarioError(file, key if key is not None else format_key(path),
                                f"lists or tables nested more than {MAX_NESTING} "
                                           "levels deep; a value is a number, a string, a "
                                           "boolean or a list of them")
        stack.extend((child, depth + 1) for child in children)


def unknown_key_message(key: str, allowed: list[str]) -> str:
    """The refusal of an unknown ``key``: the closest allowed key, and all of them."""
    close = difflib.get_close_matches(key, allowed, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"unknown key{hint}; allowed keys here: {', '.join(allowed)}"


def nested_model(annotation: Any) -> tuple[type[BaseModel] | None, bool]:
    """(model, is_sequence) for a field holding a section or a list of sections."""
    ann = _unwrap(annotation)
    origin = typing.get_origin(ann)
    if origin is tuple:
        args = typing.get_args(ann)
        if len(args) == 2 and args[1] is Ellipsis:
            inner = _unwrap(args[0])
            if isinstance(inner, type) and issubclass(inner, Section):
                return inner, True
        return None, False
    if isinstance(ann, type) and issubclass(ann, Section):
        return ann, False
    return None, False


def _unwrap(ann: Any) -> Any:
    while True:
        origin = typing.get_origin(ann)
        if origin is typing.Annotated:
            ann = typing.get_args(ann)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(ann) if a is not type(None)]
            if len(args) != 1:
                return ann
            ann = args[0]
        else:
            return ann


def is_per_joint(field: Any) -> bool:
    """Whether a pydantic field takes one number or a list of 3 (per joint)."""
    if any(getattr(m, "func", None) is broadcast_per_joint for m in field.metadata):
        return True
    ann = field.annotation
    while True:
        origin = typing.get_origin(ann)
        if origin is typing.Annotated:
            if any(getattr(m, "func", None) is broadcast_per_joint
                   for m in typing.get_args(ann)[1:]):
                return True
            ann = typing.get_args(ann)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(ann) if a is not type(None)]
            if len(args) != 1:
                return False
            ann = args[0]
        else:
            return False


def field_is_per_joint(loc: list[Any]) -> bool:
    """Whether the path ``loc`` (from the top of a scenario) ends at a per-joint field."""
    model: Any = Scenario
    field = None
    for seg in loc:
        if isinstance(seg, int):
            continue
        if model is None or seg not in getattr(model, "model_fields", {}):
            return False
        field = model.model_fields[seg]
        model, _ = nested_model(field.annotation)
    return field is not None and model is None and is_per_joint(field)
