"""Loading scenario files: TOML -> preset merge -> overrides -> validated :class:`Scenario`.

The pipeline, in order:

1. parse the TOML (``tomllib``);
2. refuse unknown keys, naming the key and the keys allowed there;
3. merge the file over its preset (:func:`merge_preset`);
4. apply dotted-key overrides (:func:`apply_overrides`);
5. load and check ``operator.replay_csv`` (:func:`load_replay_csv`);
6. validate with the pydantic schema, turning every refusal into
   :class:`smcspo.errors.ScenarioError` (file, dotted key, what is allowed).
"""

from __future__ import annotations

import copy
import difflib
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from pydantic import BaseModel, ValidationError

from smcspo.config.presets import PRESETS, preset as _preset
from smcspo.config.schema import (
    JOINTS,
    OBSERVER_DESIGN_KEYS,
    ObserverConfig,
    OBSERVER_FORMS,
    Replay,
    Scenario,
    _per_joint,
    _Section,
    allowed_keys,
)
from smcspo.errors import ScenarioError

OVERRIDE_FILE = "<override>"

BUILTIN_DIR = Path(__file__).resolve().parent.parent / "scenarios"
"""Folder of the built-in scenarios (``src/smcspo/scenarios``)."""

REPLAY_TIME_COLUMN = "t"
REPLAY_ANGLE_PREFIX = "theta_m_deg."

# ------------------------------------------------------------------------- public


def list_builtin() -> list[str]:
    """Names of the built-in scenarios, e.g. ``"examples/free-motion"``, sorted."""
    if not BUILTIN_DIR.is_dir():
        return []
    return sorted(p.relative_to(BUILTIN_DIR).with_suffix("").as_posix()
                  for p in BUILTIN_DIR.rglob("*.toml"))


def resolve(source: str | Path) -> Path:
    """The file a scenario source names: an existing path, or a built-in name.

    Raises
    ------
    ScenarioError
        If it is neither, listing the built-in names.
    """
    path = Path(source)
    if path.is_file():
        return path
    name = str(source).removesuffix(".toml")
    builtin = BUILTIN_DIR / f"{name}.toml"
    if name in list_builtin() and builtin.is_file():
        return builtin
    names = ", ".join(list_builtin()) or "(none)"
    reason = "is a folder, not a file" if path.is_dir() else "no such file"
    raise ScenarioError(str(source), "", f"{reason} and not a built-in scenario; "
                                         f"built-in scenarios: {names}")


def load_scenario(source: str | Path,
                  overrides: Mapping[str, object] | None = None) -> Scenario:
    """Load and validate a scenario file or built-in scenario.

    Parameters
    ----------
    source : str or Path
        Path to a ``.toml`` file, or a built-in name (see :func:`list_builtin`).
    overrides : mapping of str to object, optional
        Dotted keys and values applied after the preset merge, e.g.
        ``{"mismatch.slave_inertia": 1.5, "environment.obstacles.0.stiffness": 1e5}``;
        list indices are integers in the path; a per-joint field takes an
        index 0-2 (``"master.inertia.1"``).

    Raises
    ------
    ScenarioError
        For any refusal, naming the file (``"<override>"`` for overrides), the
        dotted key and what is allowed.
    """
    path = resolve(source)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "", f"cannot read the file: {exc}") from None
    return loads_scenario(text, file=str(path), base_dir=path.parent, overrides=overrides)


def loads_scenario(text: str, file: str = "<string>", base_dir: str | Path | None = None,
                   overrides: Mapping[str, object] | None = None) -> Scenario:
    """Validate a scenario given as TOML text.

    ``base_dir`` is the folder relative paths (``operator.replay_csv``) are
    taken from; the current folder if ``None``. See :func:`load_scenario`.
    """
    try:
        user = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(file, "", f"invalid TOML: {exc}") from None
    return validate_raw(user, file=file, base_dir=base_dir, overrides=overrides)


def validate_raw(user: Mapping[str, Any], file: str = "<dict>",
                 base_dir: str | Path | None = None,
                 overrides: Mapping[str, object] | None = None) -> Scenario:
    """Validate a scenario given as a parsed (unmerged) dict; see :func:`load_scenario`."""
    user = copy.deepcopy(dict(user))
    check_keys(Scenario, user, file)
    name = user.get("preset", "paper")
    if not isinstance(name, str) or name not in PRESETS:
        raise ScenarioError(file, "preset", f"unknown preset {name!r}; allowed: "
                                            + ", ".join(repr(p) for p in PRESETS))
    merged = merge_preset(_preset(name), user)
    override_keys = apply_overrides(merged, overrides or {})

    data = copy.deepcopy(merged)
    data["source_file"] = file
    op = data.get("operator")
    if isinstance(op, dict) and op.get("replay_csv") is not None:
        csv_file = OVERRIDE_FILE if "operator.replay_csv" in override_keys else file
        op["replay"] = load_replay_csv(op["replay_csv"], base_dir, csv_file)
    data["raw"] = merged
    try:
        return Scenario.model_validate(data, context={"file": file})
    except ValidationError as exc:
        raise _from_validation_error(exc, file, override_keys, data) from None
    except ScenarioError as exc:
        if _from_override(exc.key, override_keys):
            raise ScenarioError(OVERRIDE_FILE, exc.key, exc.message) from None
        raise


# ------------------------------------------------------------------- preset merge


def merge_preset(base: dict[str, Any], user: Mapping[str, Any]) -> dict[str, Any]:
    """Deep-merge a file's dict over a preset's (modifies and returns ``base``).

    Dicts merge key by key; anything else (numbers, lists, arrays of tables)
    replaces. In ``observer.slave`` and ``observer.master``, if the file gives
    any design key (``lambda_d``, ``tau_hw_s``, ``k1``, ``k2``, ``alpha3``) the
    preset's design keys are dropped first, so a file may change the form;
    ``eps0_deg`` still defaults from the preset.
    """
    obs_user = user.get("observer")
    obs_base = base.get("observer")
    if isinstance(obs_user, Mapping) and isinstance(obs_base, dict):
        for side, section in obs_user.items():
            if (isinstance(section, Mapping) and isinstance(obs_base.get(side), dict)
                    and any(k in section for k in OBSERVER_DESIGN_KEYS)):
                for k in OBSERVER_DESIGN_KEYS:
                    obs_base[side].pop(k, None)
    return _deep_merge(base, user)


def _deep_merge(base: dict[str, Any], user: Mapping[str, Any]) -> dict[str, Any]:
    for key, value in user.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _deep_merge(base[key], value)
        else:
            base[key] = copy.deepcopy(value)
    return base


# ---------------------------------------------------------------------- overrides


def apply_overrides(raw: dict[str, Any], overrides: Mapping[str, object]) -> list[str]:
    """Set dotted keys in a merged raw dict, checking each key against the schema.

    Returns the overridden keys in the form errors use (``"a.b[0].c"``).
    An override of an observer design key drops the keys of the other forms in
    that section (``observer.slave.lambda_d`` replaces Table 3's k1, k2, alpha3).

    Raises
    ------
    ScenarioError
        With file ``"<override>"`` for a key the schema does not have, an
        index out of range, or a path through a value that is not a table.
    """
    done = []
    for dotted, value in overrides.items():
        if not isinstance(dotted, str) or not dotted:
            raise ScenarioError(OVERRIDE_FILE, str(dotted), "override keys must be dotted strings")
        path: list[str | int] = [int(s) if s.isdigit() else s for s in dotted.split(".")]
        _set_path(raw, path, copy.deepcopy(value))
        done.append(format_key(path))
    return done


def _set_path(node: Any, path: list[str | int], value: Any,
              model: type[BaseModel] = Scenario, start: int = 0) -> None:
    """Set ``path[start:]`` below ``node`` (a table of section ``model``)."""
    seg = path[start]
    here = format_key(path[: start + 1])
    if isinstance(seg, int):
        raise ScenarioError(OVERRIDE_FILE, here, "expected a key name here, not an index")
    allowed = allowed_keys(model)  # type: ignore[arg-type]
    if seg not in allowed:
        raise ScenarioError(OVERRIDE_FILE, here, _unknown_key_message(seg, allowed))
    if not isinstance(node, dict):
        raise ScenarioError(OVERRIDE_FILE, here, f"{format_key(path[:start])} is not a table")
    if model is ObserverConfig and seg in OBSERVER_DESIGN_KEYS:
        form = next(ks for ks in OBSERVER_FORMS.values() if seg in ks)
        for k in OBSERVER_DESIGN_KEYS:
            if k not in form:
                node.pop(k, None)
    rest = path[start + 1:]
    if not rest:
        node[seg] = value
        return
    field = model.model_fields[seg]
    sub, is_seq = _nested_model(field.annotation)
    if sub is None:
        if len(rest) == 1 and isinstance(rest[0], int) and _is_per_joint(field):
            j = rest[0]
            if not 0 <= j < len(JOINTS):
                raise ScenarioError(OVERRIDE_FILE, format_key(path),
                                    "joint index must be 0 (base), 1 (link2) or 2 (end_effector)")
            cur = node.get(seg)
            if isinstance(cur, list) and len(cur) == len(JOINTS):
                cur = list(cur)
            elif isinstance(cur, (int, float)) and not isinstance(cur, bool):
                cur = [cur] * len(JOINTS)
            else:
                raise ScenarioError(OVERRIDE_FILE, format_key(path),
                                    f"{here} has no per-joint value to index; override it whole")
            cur[j] = value
            node[seg] = cur
            return
        raise ScenarioError(OVERRIDE_FILE, format_key(path[: start + 2]),
                            f"{here} is a value, it has no sub-keys")
    if not is_seq:
        _set_path(node.setdefault(seg, {}), path, value, sub, start + 1)
        return
    idx = rest[0]
    items = node.get(seg)
    n = len(items) if isinstance(items, list) else 0
    if not isinstance(idx, int) or not 0 <= idx < n:
        raise ScenarioError(OVERRIDE_FILE, format_key(path[: start + 2]),
                            f"{here} has {n} entr{'y' if n == 1 else 'ies'}; "
                            + (f"expected an index 0..{n - 1}" if n else "nothing to override"))
    if len(rest) == 1:
        items[idx] = value
        return
    _set_path(items[idx], path, value, sub, start + 2)


# ----------------------------------------------------------------- replay CSV


def load_replay_csv(csv_path: Any, base_dir: str | Path | None, file: str) -> Replay:
    """Read and check a recorded master trajectory (``operator.replay_csv``).

    The CSV has a column ``t`` (s, finite, >= 0, strictly increasing) and one or
    more columns ``theta_m_deg.<joint>`` (deg, finite).
    """
    key = "operator.replay_csv"
    if not isinstance(csv_path, str) or not csv_path:
        raise ScenarioError(file, key, f"must be a path (string), got {csv_path!r}")
    path = Path(csv_path)
    if not path.is_absolute():
        path = Path(base_dir if base_dir is not None else Path.cwd()) / path
    if not path.is_file():
        raise ScenarioError(file, key, f"CSV file not found: {path} (paths are relative to "
                                       "the scenario file's folder)")
    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError,
            OSError, ValueError) as exc:
        raise ScenarioError(file, key, f"{path}: cannot read the CSV: {exc}") from None

    allowed = [REPLAY_TIME_COLUMN] + [REPLAY_ANGLE_PREFIX + j for j in JOINTS]
    cols = [str(c) for c in df.columns]
    for c in cols:
        if c not in allowed:
            raise ScenarioError(file, key, f"{path}: unknown column {c!r}; allowed columns: "
                                           + ", ".join(allowed))
    if REPLAY_TIME_COLUMN not in cols:
        raise ScenarioError(file, key, f"{path}: missing the time column 't' (s)")
    joints = [c for c in cols if c != REPLAY_TIME_COLUMN]
    if not joints:
        raise ScenarioError(file, key, f"{path}: no angle column; give one or more of "
                                       + ", ".join(allowed[1:]))
    if len(df) == 0:
        raise ScenarioError(file, key, f"{path}: no data rows")

    arrays: dict[str, np.ndarray] = {}
    for c in cols:
        num = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(num))
        if bad.size:
            r = int(bad[0])
            raise ScenarioError(file, key, f"{path}: column {c!r}, row {r + 1}: "
                                           f"{df[c].iloc[r]!r} is not a finite number")
        arrays[c] = num
    t = arrays[REPLAY_TIME_COLUMN]
    if t[0] < 0:
        raise ScenarioError(file, key, f"{path}: column 't', row 1: times must be >= 0")
    steps = np.flatnonzero(np.diff(t) <= 0)
    if steps.size:
        r = int(steps[0]) + 1
        raise ScenarioError(file, key, f"{path}: column 't', row {r + 1}: times must be "
                                       f"strictly increasing ({t[r]:g} follows {t[r - 1]:g})")
    return Replay(
        file=str(path),
        t=tuple(float(x) for x in t),
        theta_m_deg={c.removeprefix(REPLAY_ANGLE_PREFIX): tuple(float(x) for x in arrays[c])
                     for c in joints},
    )


# ----------------------------------------------------------------------- errors


def format_key(path: typing.Sequence[str | int]) -> str:
    """``["operator", "moves", 0, "angles_deg"]`` -> ``"operator.moves[0].angles_deg"``."""
    out = ""
    for seg in path:
        if isinstance(seg, int):
            out += f"[{seg}]"
        else:
            out += ("." if out else "") + str(seg)
    return out


def check_keys(model: type[BaseModel], data: Any, file: str,
               path: tuple[str | int, ...] = ()) -> None:
    """Refuse keys the schema does not have, naming the keys allowed there."""
    if not isinstance(data, Mapping):
        return
    allowed = allowed_keys(model)  # type: ignore[arg-type]
    for key, value in data.items():
        if key not in allowed:
            raise ScenarioError(file, format_key(path + (key,)),
                                _unknown_key_message(str(key), allowed))
        sub, is_seq = _nested_model(model.model_fields[key].annotation)
        if sub is None:
            continue
        if is_seq:
            if isinstance(value, list):
                for i, item in enumerate(value):
                    check_keys(sub, item, file, path + (key, i))
        else:
            check_keys(sub, value, file, path + (key,))


def _unknown_key_message(key: str, allowed: list[str]) -> str:
    close = difflib.get_close_matches(key, allowed, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"unknown key{hint}; allowed keys here: {', '.join(allowed)}"


def _nested_model(annotation: Any) -> tuple[type[BaseModel] | None, bool]:
    """(model, is_sequence) for a field holding a section or a list of sections."""
    ann = _unwrap(annotation)
    origin = typing.get_origin(ann)
    if origin is tuple:
        args = typing.get_args(ann)
        if len(args) == 2 and args[1] is Ellipsis:
            inner = _unwrap(args[0])
            if isinstance(inner, type) and issubclass(inner, _Section):
                return inner, True
        return None, False
    if isinstance(ann, type) and issubclass(ann, _Section):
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


def _is_per_joint(field: Any) -> bool:
    """Whether a pydantic field takes one number or a list of 3 (per joint)."""
    if any(getattr(m, "func", None) is _per_joint for m in field.metadata):
        return True
    ann = field.annotation
    while True:
        origin = typing.get_origin(ann)
        if origin is typing.Annotated:
            if any(getattr(m, "func", None) is _per_joint for m in typing.get_args(ann)[1:]):
                return True
            ann = typing.get_args(ann)[0]
        elif origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(ann) if a is not type(None)]
            if len(args) != 1:
                return False
            ann = args[0]
        else:
            return False


def _from_override(key: str, override_keys: list[str]) -> bool:
    return any(key == k or key.startswith(k + ".") or key.startswith(k + "[")
               for k in override_keys)


_MESSAGES = {
    "greater_than": "must be > {gt}",
    "greater_than_equal": "must be >= {ge}",
    "less_than": "must be < {lt}",
    "less_than_equal": "must be <= {le}",
    "finite_number": "must be a finite number (nan and inf are not allowed)",
    "missing": "required key is missing",
    "too_short": "must have at least {min_length} entr{ies}",
    "string_too_short": "must not be empty",
    "literal_error": "allowed: {expected}",
    "tuple_type": "must be a list",
    "model_type": "must be a table",
    "model_attributes_type": "must be a table",
    "dict_type": "must be a table",
}


def _from_validation_error(exc: ValidationError, file: str, override_keys: list[str],
                           data: Mapping[str, Any]) -> ScenarioError:
    """The first pydantic error as a ScenarioError (file, dotted key, allowed values).

    ``data`` is the dict that was validated: an error inside a per-joint value
    the file wrote as one number is reported at that key, without an index.
    """
    errors = exc.errors(include_url=False)
    err = errors[0]
    loc = list(err["loc"])
    broadcast = (len(loc) >= 2 and isinstance(loc[-1], int) and _field_is_per_joint(loc[:-1])
                 and not isinstance(_lookup(data, loc[:-1]), (list, tuple)))
    if broadcast:
        loc = loc[:-1]
        errors = [e for e in errors if list(e["loc"][: len(loc)]) != loc] + [err]
    key = format_key(loc)
    ctx = dict(err.get("ctx") or {})
    etype = err["type"]
    if etype == "too_short" and isinstance(err.get("input"), str):
        etype = "string_too_short"
    if etype == "literal_error":
        # Pydantic writes "'a', 'b' or 'c'"; say it as a list.
        ctx["expected"] = ctx.get("expected", "").replace(" or ", ", ")
    if etype == "too_short":
        ctx["ies"] = "y" if ctx.get("min_length") == 1 else "ies"
    template = _MESSAGES.get(etype)
    if template is not None:
        try:
            message = template.format(**ctx)
        except (KeyError, IndexError):
            message = err["msg"]
    else:
        message = err["msg"]
    if etype not in ("missing",) and "input" in err and not isinstance(err["input"], (dict, list)):
        value = err["input"]
        if etype not in ("number_type", "int_type", "string_type", "per_joint_type",
                         "per_cylinder_type", "list_type"):
            message += f", got {value!r}"
    if loc and isinstance(loc[-1], int) and len(loc) >= 2 and isinstance(loc[-2], str):
        j = loc[-1]
        if 0 <= j < len(JOINTS) and _field_is_per_joint(loc[:-1]):
            message = f"joint {JOINTS[j]}: {message}"
    if len(errors) > 1:
        message += f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
    if _from_override(key, override_keys):
        file = OVERRIDE_FILE
    return ScenarioError(file, key, message)


def _lookup(data: Any, loc: list[Any]) -> Any:
    for seg in loc:
        try:
            data = data[seg]
        except (KeyError, IndexError, TypeError):
            return None
    return data


def _field_is_per_joint(loc: list[Any]) -> bool:
    model: Any = Scenario
    field = None
    for seg in loc:
        if isinstance(seg, int):
            continue
        if model is None or seg not in getattr(model, "model_fields", {}):
            return False
        field = model.model_fields[seg]
        model, _ = _nested_model(field.annotation)
    return field is not None and model is None and _is_per_joint(field)
