"""Loading scenario files: TOML -> preset merge -> overrides -> validated :class:`Scenario`.

The pipeline, in order:

1. parse the TOML (``tomllib``);
2. refuse unknown keys, naming the key and the keys allowed there;
3. merge the file over its preset (:func:`merge_preset`);
4. apply dotted-key overrides (:func:`apply_overrides`);
5. load and check ``operator.replay_csv`` (:func:`smcspo.config.replay.load_replay_csv`);
6. validate with the pydantic schema, turning every refusal into
   :class:`smcspo.errors.ScenarioError` (file, dotted key, what is allowed;
   :mod:`smcspo.config.messages`).
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from smcspo.config.control import OBSERVER_DESIGN_KEYS, OBSERVER_FORMS, ObserverConfig
from smcspo.config.fields import Section
from smcspo.config.keys import (
    MAX_NESTING,
    allowed_keys,
    check_keys,
    check_nesting,
    format_key,
    is_per_joint,
    nested_model,
    unknown_key_message,
)
from smcspo.config.messages import OVERRIDE_FILE, from_override, from_validation_error
from smcspo.config.presets import PRESETS, preset as _preset
from smcspo.config.replay import load_replay_csv
from smcspo.config.scenario import Scenario
from smcspo.errors import ScenarioError
from smcspo.paper import JOINTS

BUILTIN_DIR = Path(__file__).resolve().parent.parent / "scenarios"
"""Folder of the built-in scenarios (``src/smcspo/scenarios``)."""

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
    except RecursionError:
        # tomllib parses nested arrays and inline tables recursively.
        raise ScenarioError(file, "", "invalid TOML: arrays or inline tables nested too deeply "
                                      f"to parse (a value nests at most {MAX_NESTING} levels)"
                            ) from None
    return validate_raw(user, file=file, base_dir=base_dir, overrides=overrides)


def validate_raw(user: Mapping[str, Any], file: str = "<dict>",
                 base_dir: str | Path | None = None,
                 overrides: Mapping[str, object] | None = None) -> Scenario:
    """Validate a scenario given as a parsed (unmerged) dict, or a scenario's merged
    ``raw``; see :func:`load_scenario`.

    A refusal names where the bad value came from (:func:`_blame`): ``"<override>"``
    when the overrides caused it (also when the check that failed spans fields and the
    key it names was not itself overridden), ``"<Scenario.raw>"`` when ``user`` is not
    what ``file`` holds (a ``raw`` dict changed after loading), else ``file``.
    """
    try:
        return _validate(user, file, base_dir, overrides)
    except ScenarioError as exc:
        if exc.file != file:
            raise
        raise _blame(exc, user, file, base_dir, overrides) from None


def revalidate(sc: Scenario, overrides: Mapping[str, object],
               base_dir: str | Path | None = None) -> Scenario:
    """``validate_raw(sc.raw, file=sc.source_file, base_dir=base_dir,
    overrides=overrides)``, the same scenario, made for the many runs of a sweep.

    A validated scenario's ``raw`` is merged over its preset already, so the merge is
    not done again, and only the dicts and lists on the overrides' paths are copied
    (the rest is shared with ``sc.raw``, which nothing here changes) instead of the
    whole dict three times: the schema validates the result as it would the full copy.
    Anything the shortcut does not cover (an override of the preset, a replayed CSV, a
    refusal, whose message must name where the bad value came from) goes through
    :func:`validate_raw` itself.
    """
    raw = sc.raw
    file = sc.source_file
    op = raw.get("operator")
    if ("preset" in overrides or not isinstance(raw, dict)
            or (isinstance(op, Mapping) and op.get("replay_csv") is not None)
            or any(k.startswith("operator.replay_csv") for k in overrides)):
        return validate_raw(raw, file=file, base_dir=base_dir, overrides=overrides)
    merged = _copy_paths(raw, overrides)
    try:
        apply_overrides(merged, overrides)
        fast = _revalidate_sections(sc, merged, overrides, file)
        if fast is not None:
            return fast
        data = dict(merged)
        data["source_file"] = file
        data["raw"] = merged
        return Scenario.model_validate(data, context={"file": file})
    except (ScenarioError, ValidationError):
        return validate_raw(raw, file=file, base_dir=base_dir, overrides=overrides)


def _revalidate_sections(sc: Scenario, merged: dict[str, Any], overrides: Mapping[str, object],
                         file: str) -> Scenario | None:
    """The scenario ``merged`` (``sc.raw`` with ``overrides`` applied) where every
    override is inside a section (``controller.K``, ``mismatch.slave_inertia``): the
    overridden sections validated alone, the others kept from ``sc`` (validated from the
    same values), and the checks that span sections run on the result
    (:meth:`~smcspo.config.scenario.Scenario.check_sections`), so that it equals the
    whole schema's validation of ``merged`` (tests/test_sweep_fast.py) at about a third
    of its cost. None where an override is outside such a section (a top-level value, an
    optional section, a list of tables): the whole schema validates it. The sections
    :attr:`Scenario.derived_from` an overridden one are validated anew too."""
    tops = {str(k).split(".", 1)[0] for k in overrides}
    tops |= {sec for sec, deps in Scenario.derived_from.items() if deps & tops}
    update: dict[str, Any] = {}
    for top in tops:
        field = Scenario.model_fields.get(top)
        model = None if field is None else field.annotation
        if not (isinstance(model, type) and issubclass(model, Section)) or top not in merged:
            return None
        update[top] = model.model_validate(merged[top], context={"file": file})
    update["raw"] = merged
    new = BaseModel.model_copy(sc, update=update)
    new.check_sections(file)
    return new


def _copy_paths(raw: dict[str, Any], keys) -> dict[str, Any]:
    """``raw`` with the dicts and lists along each dotted key copied (shallow), so that
    setting the keys changes none of ``raw``'s own."""
    top = dict(raw)
    for dotted in keys:
        node: Any = top
        for seg in str(dotted).split("."):
            key: str | int = int(seg) if seg.isdecimal() else seg
            if isinstance(node, dict) and not isinstance(key, int):
                child = node.get(key)
            elif isinstance(node, list) and isinstance(key, int) and 0 <= key < len(node):
                child = node[key]
            else:
                break
            if isinstance(child, dict):
                child = dict(child)
            elif isinstance(child, list):
                child = list(child)
            else:
                break
            node[key] = child
            node = child
    return top


def _blame(exc: ScenarioError, user: Mapping[str, Any], file: str,
           base_dir: str | Path | None, overrides: Mapping[str, object] | None) -> ScenarioError:
    """``exc`` (blamed on ``file``) re-addressed to where its value came from. Only on a
    refusal: it validates once more without the overrides and re-reads ``file``."""
    if overrides:
        try:
            _validate(user, file, base_dir, None)
        except ScenarioError:
            pass  # refused without the overrides too: not theirs
        else:
            keys = ", ".join(str(k) for k in overrides)
            return ScenarioError(OVERRIDE_FILE, exc.key,
                                 f"{exc.message} (refused with the override of {keys})")
    if not _holds(file, user):
        return ScenarioError("<Scenario.raw>", exc.key,
                             f"{exc.message} (the scenario's raw dict is not what {file} "
                             "holds: was it changed after loading?)")
    return exc


def _holds(file: str, user: Mapping[str, Any]) -> bool:
    """Whether the scenario file ``file`` gives ``user`` once both are merged over their
    preset (True when ``file`` is not a file to compare with)."""
    path = Path(file)
    try:
        if not path.is_file():
            return True
        text = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return True
    try:
        ours = merge_preset(_preset(str(user.get("preset", "paper"))), copy.deepcopy(dict(user)))
        theirs = merge_preset(_preset(str(text.get("preset", "paper"))), text)
        return bool(ours == theirs)
    except (KeyError, TypeError, ValueError):
        return False  # an unknown preset or a value that does not compare: not the file's


def _validate(user: Mapping[str, Any], file: str, base_dir: str | Path | None,
              overrides: Mapping[str, object] | None) -> Scenario:
    """:func:`validate_raw` without :func:`_blame`."""
    if not isinstance(user, Mapping):
        raise TypeError(f"a scenario must be a mapping of its keys, got {type(user).__name__}")
    if overrides is not None and not isinstance(overrides, Mapping):
        raise TypeError("overrides: expected a mapping of dotted keys to values, e.g. "
                        f"{{'mismatch.slave_inertia': 1.5}}, got {type(overrides).__name__}")
    check_keys(Scenario, user, file)
    user = copy.deepcopy(dict(user))
    # the preset is chosen before anything merges, so an override of it is taken here
    name, where = user.get("preset", "paper"), file
    if overrides and "preset" in overrides:
        name, where = overrides["preset"], OVERRIDE_FILE
        user["preset"] = name
    if not isinstance(name, str) or name not in PRESETS:
        raise ScenarioError(where, "preset", f"unknown preset {name!r}; allowed: "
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
        raise from_validation_error(exc, file, override_keys, data) from None
    except ScenarioError as exc:
        if from_override(exc.key, override_keys):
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
        path: list[str | int] = [int(s) if s.isdecimal() else s for s in dotted.split(".")]
        check_nesting(value, OVERRIDE_FILE, format_key(path))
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
        raise ScenarioError(OVERRIDE_FILE, here, unknown_key_message(seg, allowed))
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
    sub, is_seq = nested_model(field.annotation)
    if sub is None:
        if len(rest) == 1 and isinstance(rest[0], int) and is_per_joint(field):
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
