"""The loader's contract, checked on random input: whatever tree a file or a caller gives,
``validate_raw`` returns a :class:`Scenario` or raises :class:`ScenarioError` (a message
naming the file and the key) and never any other exception.

The trees mix the schema's real keys (so that generation reaches deep sections and the
checks that span them) with random ones, and values of every TOML type: numbers including
nan, inf and integers beyond a float's range, strings, booleans, dates and times, lists,
tables, and nesting deeper than Python's recursion limit.
"""

from __future__ import annotations

import datetime
import math
import sys

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smcspo.config import Scenario, validate_raw
from smcspo.config.keys import allowed_keys, nested_model
from smcspo.errors import ScenarioError

FILE = "<fuzz>"


def _schema_keys() -> list[str]:
    """Every key some section of the schema allows."""
    keys: set[str] = set()
    todo = [Scenario]
    seen = set()
    while todo:
        model = todo.pop()
        if model in seen:
            continue
        seen.add(model)
        for key in allowed_keys(model):
            keys.add(key)
            sub, _ = nested_model(model.model_fields[key].annotation)
            if sub is not None:
                todo.append(sub)
    return sorted(keys)


SCHEMA_KEYS = _schema_keys()
#: Strings the schema gives a meaning to (literals, joint names, the preset).
WORDS = ["paper", "identified", "hydraulic", "smcspo", "pid", "adaptive", "rk4", "base",
         "link2", "end_effector", "above", "below", "step", "sine", "linear", "bridge"]

keys = st.one_of(st.sampled_from(SCHEMA_KEYS), st.text(max_size=12))

scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324]),
    st.integers(),
    st.integers(min_value=-(2**80), max_value=2**80),
    st.sampled_from([2**64, -(2**63) - 1, 10**400]),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(WORDS),
    st.dates(),
    st.times(),
    st.datetimes(),
    st.datetimes(timezones=st.just(datetime.timezone.utc)),
)

values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=5),
        st.dictionaries(keys, inner, max_size=5),
    ),
    max_leaves=12,
)


def _nest(depth: int, leaf: object, as_table: bool, key: str) -> object:
    """A value nested ``depth`` levels deep, in lists or in tables under ``key``."""
    for _ in range(depth):
        leaf = {key: leaf} if as_table else [leaf]
    return leaf


#: Nesting from a few levels to well past the interpreter's recursion limit.
deep = st.builds(_nest, st.integers(1, 3 * sys.getrecursionlimit()), scalars, st.booleans(),
                 st.sampled_from(SCHEMA_KEYS))


#: Values of the shapes the schema takes (mostly in range), so that trees get past the
#: type checks to the checks that span sections.
plausible = st.one_of(
    st.floats(-1e3, 1e3),
    st.integers(0, 100),
    st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=3),
    st.sampled_from(WORDS),
    st.booleans(),
)


def _guided(model: type, depth: int = 0) -> st.SearchStrategy[dict]:
    """Tables that follow ``model``'s layout: a few of its keys, each holding mostly a table
    of the right section or a value of a plausible shape, else a value of any type or a deep
    nest; now and then a stray key."""
    fields = {}
    for key in allowed_keys(model):
        sub, is_seq = nested_model(model.model_fields[key].annotation)
        if sub is not None and depth < 4:
            table = _guided(sub, depth + 1)
            right = st.lists(table, max_size=2) if is_seq else table
        else:
            right = plausible
        fields[key] = st.one_of(right, right, right, values, deep)
    chosen = st.lists(st.sampled_from(sorted(fields)), unique=True, max_size=4).flatmap(
        lambda names: st.fixed_dictionaries({k: fields[k] for k in names}))
    stray = st.one_of(st.just({}), st.just({}), st.just({}), st.dictionaries(keys, values, max_size=1))
    return st.builds(lambda table, extra: {**table, **extra}, chosen, stray)


#: Trees that follow the schema, and trees of random values under the scenario's own
#: top-level keys or random ones.
trees = st.one_of(
    _guided(Scenario),
    st.dictionaries(st.one_of(st.sampled_from(allowed_keys(Scenario)), st.text(max_size=12)),
                    st.one_of(values, deep), max_size=6),
)

#: Override paths: dotted schema keys with indices (ASCII and other Unicode digits).
override_keys = st.lists(
    st.one_of(st.sampled_from(SCHEMA_KEYS), st.sampled_from(["0", "1", "2", "5", "007", "²", "١"]),
              st.text(max_size=6)),
    min_size=1, max_size=5,
).map(".".join)


def _refuses_cleanly(**kwargs) -> None:
    try:
        result = validate_raw(file=FILE, **kwargs)
    except ScenarioError as exc:
        assert exc.file in (FILE, "<override>"), str(exc)
        assert exc.message, str(exc)
        str(exc)  # the message a person reads can always be formatted
    else:
        assert isinstance(result, Scenario)


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(tree=trees)
def test_any_tree_gives_a_scenario_or_a_scenario_error(tree, tmp_path_factory):
    base_dir = tmp_path_factory.getbasetemp()
    _refuses_cleanly(user={"name": "fuzz", **tree}, base_dir=base_dir)


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(overrides=st.dictionaries(override_keys, st.one_of(values, deep), min_size=1, max_size=3))
def test_any_override_gives_a_scenario_or_a_scenario_error(overrides, tmp_path_factory):
    base_dir = tmp_path_factory.getbasetemp()
    _refuses_cleanly(user={"name": "fuzz"}, base_dir=base_dir, overrides=overrides)
