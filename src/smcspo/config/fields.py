"""The field types of a scenario file: strict numbers, per-joint and per-cylinder values,
and the base of every section.

Numbers are strict: an int is accepted where a float is expected, but a string or a bool
is refused, and so are ``nan`` and ``inf``. Per-joint fields take either one number
(broadcast to all joints) or a list of three ``[base, link2, end_effector]`` and are
normalised to ``tuple[float, float, float]``; per-cylinder fields likewise take one number
or ``[link2, end_effector]``. Each refusal is a pydantic error with its own type
(``number_type``, ``per_joint_length``, ...), which :mod:`smcspo.config.messages` words
for people.
"""

from __future__ import annotations

import numbers

from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field
from pydantic_core import PydanticCustomError

from smcspo.paper import CYLINDER_JOINTS, JOINTS

JointName = Literal[JOINTS]  # type: ignore[valid-type]
"""A joint's name, as a file writes it (``joint = "link2"``)."""


def _number(value: Any) -> float:
    """Accept a real number, NumPy's scalars included (not a bool, not a string); return
    a float."""
    if type(value) is float:  # the common case, without the ABC checks below
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise PydanticCustomError(
            "number_type", "must be a number, got {kind} {value}",
            {"kind": type(value).__name__, "value": repr(value)},
        )
    try:
        return float(value)
    except OverflowError:
        raise PydanticCustomError("finite_number", "must be a finite number") from None


def _integer(value: Any) -> int:
    """Accept an integer, NumPy's included (not a bool); return an int."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise PydanticCustomError(
            "int_type", "must be an integer, got {kind} {value}",
            {"kind": type(value).__name__, "value": repr(value)},
        )
    return int(value)


def _string(value: Any) -> str:
    if not isinstance(value, str):
        raise PydanticCustomError(
            "string_type", "must be a string, got {kind} {value}",
            {"kind": type(value).__name__, "value": repr(value)},
        )
    return value


def _broadcaster(names: tuple[str, ...], kind: str):
    """A validator that broadcasts one number to the joints ``names`` and checks that a
    list has one entry per joint; its errors are ``<kind>_length`` and ``<kind>_type``."""
    n = len(names)
    expected = f"must be one number or a list of {n} numbers [{', '.join(names)}]"

    def validate(value: Any) -> Any:
        if type(value) is tuple and len(value) == n:  # the common cases first
            return value
        if type(value) is float or type(value) is int:
            return (value,) * n
        if isinstance(value, np.ndarray) and value.ndim == 1:
            value = value.tolist()
        if isinstance(value, (list, tuple)):
            if len(value) != n:
                raise PydanticCustomError(f"{kind}_length", expected + "; got a list of {n}",
                                          {"n": len(value)})
            return tuple(value)
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            raise PydanticCustomError(f"{kind}_type", expected + ", got {kind} {value}",
                                      {"kind": type(value).__name__, "value": repr(value)})
        return (value,) * n

    validate.__doc__ = f"Broadcast one number to the joints {list(names)}; check a list's length."
    return validate


#: The per-joint validator (the loader recognises per-joint fields by it).
broadcast_per_joint = _broadcaster(JOINTS, "per_joint")
broadcast_per_cylinder = _broadcaster(CYLINDER_JOINTS, "per_cylinder")


def _boolean(value: Any) -> bool:
    if not isinstance(value, bool):
        raise PydanticCustomError("bool_type", "must be true or false (a TOML boolean)")
    return value


def _sequence(value: Any) -> Any:
    if not isinstance(value, (list, tuple)):
        raise PydanticCustomError(
            "list_type", "must be a list, got {kind} {value}",
            {"kind": type(value).__name__, "value": repr(value)},
        )
    return value


Num = Annotated[float, BeforeValidator(_number), Field(allow_inf_nan=False)]
Pos = Annotated[Num, Field(gt=0)]
NonNeg = Annotated[Num, Field(ge=0)]
Int = Annotated[int, BeforeValidator(_integer)]
Str = Annotated[str, BeforeValidator(_string)]

Joint3 = Annotated[tuple[Num, Num, Num], BeforeValidator(broadcast_per_joint)]
PosJoint3 = Annotated[tuple[Pos, Pos, Pos], BeforeValidator(broadcast_per_joint)]
NonNegJoint3 = Annotated[tuple[NonNeg, NonNeg, NonNeg], BeforeValidator(broadcast_per_joint)]
NumList = Annotated[tuple[Num, ...], BeforeValidator(_sequence), Field(min_length=1)]
Bool = Annotated[bool, BeforeValidator(_boolean)]

Cyl2 = Annotated[tuple[Num, Num], BeforeValidator(broadcast_per_cylinder)]
PosCyl2 = Annotated[tuple[Pos, Pos], BeforeValidator(broadcast_per_cylinder)]
NonNegCyl2 = Annotated[tuple[NonNeg, NonNeg], BeforeValidator(broadcast_per_cylinder)]


class Section(BaseModel):
    """Base of every scenario section: unknown keys refused, immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    #: Fields filled by the loader or by validation, never written in a file.
    internal_keys: ClassVar[frozenset[str]] = frozenset()
