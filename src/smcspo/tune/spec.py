"""Tuning specs: the scenarios to score on, the mismatch draws, the fields to tune, the
objective and the constraints.

A tuning spec (TOML)::

    name = "smcspo-identified"        # optional; default: the file's stem
    description = "..."               # optional
    scenarios = ["paper/end-effector", "paper/end-effector-contact"]   # names or files
    trials = 200                      # trials to finish (a resumed run counts those done)
    seed = 0                          # the sampler's seed and the mismatch draws' seed
    draws = 8                         # mismatch draws per scenario, the same every trial
    startup_trials = 10               # optional: random trials before TPE models (default
                                      # min(10, trials // 4), at least 1)
    [set]                             # optional: overrides applied to every run
    "slave.model" = "hydraulic"
    [mismatch]                        # drawn like a sweep's [vary] (smcspo.sweep.spec)
    "mismatch.slave_inertia" = { dist = "uniform", low = 0.8, high = 1.25 }
    [tune]                            # the fields tuned: bounds, and log or linear scale
    "controller.K.2" = { low = 8.0, high = 3000.0, scale = "log" }
    "controller.c" = { low = 5.0, high = 40.0 }          # scale = "linear" by default
    [objective]                       # summed: weight * (the metric combined by "over")
    "end_effector.max_abs_error_deg" = { weight = 1.0, over = "max",
                                         scenarios = ["paper/end-effector"] }
    "end_effector.rms_tau_e_error_contact_pct" = { weight = 0.05, over = "p95",
                                                   at_most = 5.0 }   # optional: a constraint
    [constraints]                     # optional
    stable = true                     # every draw finishes without diverging (default)
    no_end_stop = true                # no device pressed into an end stop (default)
    stability_margin = 2.0            # optional: smcspo stability's k_f margin >= 2

Objective keys are ``<joint>.<metric>``, the per-joint keys of ``simulate``'s
``summary.json`` (the sweep table's columns). ``over`` combines the metric's values over
the draws of the term's ``scenarios`` (default: all of the spec's), runs without the
metric (a contact metric of a free-motion run) left out: ``"max"``, ``"mean"`` or
``"pNN"``, the NN-th percentile (``"p95"``, linear interpolation, ``numpy.percentile``).
A term's ``at_most`` makes its combined value a constraint on the result: a trial above
it is infeasible (by how much it is above, in ``trials.parquet``), so that the best
trial holds a target such as issue 16's 5 % contact estimate rather than trading it
against the other terms. The sampler is not constrained by it, only by the runs'
constraints: Optuna's constrained TPE given the bound too explored worse (on
``smcspo-hydraulic``, 21 feasible trials of 100 and a best objective of 10.9, against 4.6
within the bound without it).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from smcspo.errors import ScenarioError
from smcspo.paper import JOINTS
from smcspo.sweep.spec import Grid, Random, parse_field, read_spec_file

#: Keys a tuning spec may have at top level.
TOP_KEYS = ("name", "description", "scenarios", "trials", "seed", "draws", "startup_trials",
            "set", "mismatch", "tune", "objective", "constraints")
#: Keys of a ``[tune]`` entry, of an ``[objective]`` term and of ``[constraints]``.
TUNE_KEYS = ("low", "high", "scale")
OBJECTIVE_KEYS = ("weight", "over", "scenarios", "at_most")
CONSTRAINT_KEYS = ("stable", "no_end_stop", "stability_margin")
SCALES = ("linear", "log")
#: Most trials and draws a spec may ask for (a bound to catch typos, not a resource limit).
MAX_TRIALS = 100_000
MAX_DRAWS = 10_000
_PERCENTILE = re.compile(r"^p(\d{1,2}(?:\.\d+)?|100)$")
#: Metrics that measure tracking and those that measure force transparency: the two
#: parts of a Pareto front (:func:`TuneSpec.parts`).
FORCE_WORDS = ("tau_e", "transparency", "perturbation")


@dataclass(frozen=True)
class Bound:
    """A tuned field: ``low <= value <= high`` on a ``"linear"`` or ``"log"`` scale."""

    low: float
    high: float
    scale: str = "linear"


@dataclass(frozen=True)
class Term:
    """One part of the objective: ``weight * over(metric over the scenarios' draws)``."""

    metric: str
    weight: float
    over: str
    scenarios: tuple[str, ...] = ()
    #: the combined value must not exceed this (a constraint beside the weighted term)
    at_most: float | None = None

    @property
    def part(self) -> str:
        """``"force"`` for a torque-estimate or transparency metric, else ``"tracking"``."""
        return "force" if any(w in self.metric for w in FORCE_WORDS) else "tracking"


@dataclass(frozen=True)
class Constraints:
    stable: bool = True
    no_end_stop: bool = True
    stability_margin: float | None = None


@dataclass(frozen=True)
class TuneSpec:
    """A parsed, checked tuning spec (see the module docstring for the file format)."""

    scenarios: tuple[str, ...]
    tune: Mapping[str, Bound]
    objective: tuple[Term, ...]
    trials: int = 100
    seed: int = 0
    draws: int = 1
    mismatch: Mapping[str, Random | Grid] = field(default_factory=dict)
    fixed: Mapping[str, Any] = field(default_factory=dict)
    constraints: Constraints = Constraints()
    startup_trials: int | None = None
    name: str = "tune"
    description: str = ""
    file: str = "<tune>"

    @property
    def n_startup(self) -> int:
        if self.startup_trials is not None:
            return self.startup_trials
        return max(1, min(10, self.trials // 4))

    def parts(self) -> dict[str, list[Term]]:
        """The objective's terms by part (``"tracking"``, ``"force"``), parts with terms."""
        out: dict[str, list[Term]] = {}
        for t in self.objective:
            out.setdefault(t.part, []).append(t)
        return out

    def sweep_dict(self, scenario: str, values: Mapping[str, Any]) -> dict[str, Any]:
        """The sweep (:mod:`smcspo.sweep.spec`, as a dict) that scores ``values`` on one
        scenario: ``[set]`` the spec's fixed overrides and the tuned values, ``[vary]``
        the mismatch distribution, ``draws`` runs with the spec's seed (so every trial
        sees the same draws), all in one chunk: a trial's sweep runs in one process, and
        its draws then go side by side in lanes (:mod:`smcspo.sim.lanes`) where they
        can, instead of one run a chunk."""
        vary: dict[str, Any] = {}
        for k, v in self.mismatch.items():
            if isinstance(v, Grid):
                vary[k] = {"values": list(v.values)}
            elif v.dist == "normal":
                vary[k] = {"dist": v.dist, "mean": v.a, "std": v.b}
            else:
                vary[k] = {"dist": v.dist, "low": v.a, "high": v.b}
        return {"base": scenario, "runs": self.draws, "seed": self.seed,
                "chunk_size": self.draws, "set": fold_indices({**self.fixed, **values}),
                "vary": vary}

    def fingerprint(self) -> str:
        """A hash of everything that decides a trial's score (not ``trials``: a finished
        run may be resumed with a bigger budget)."""
        blob = json.dumps({
            "scenarios": self.scenarios, "seed": self.seed, "draws": self.draws,
            "fixed": dict(self.fixed),
            "mismatch": {k: (v.__dict__ if isinstance(v, Random) else list(v.values))
                         for k, v in self.mismatch.items()},
            "tune": {k: v.__dict__ for k, v in self.tune.items()},
            # at_most only where given: a spec without it keeps its fingerprint
            "objective": [{k: v for k, v in t.__dict__.items()
                           if not (k == "at_most" and v is None)} for t in self.objective],
            "constraints": self.constraints.__dict__,
        }, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def fold_indices(overrides: Mapping[str, Any], n: int = len(JOINTS)) -> dict[str, Any]:
    """``overrides`` with each per-joint index key (``"controller.pid.bandwidth.0"``)
    folded into an earlier key that sets its field (``"controller.pid" = { bandwidth =
    13 }`` becomes ``{ bandwidth = [x, 13, 13] }``): the same scenario when applied in
    order, and a set of keys each of which stands alone (as a sweep's ``[set]`` checks
    them)."""
    import copy

    out: dict[str, Any] = {}
    for k, v in overrides.items():
        head, _, last = k.rpartition(".")
        folded = False
        if last.isdecimal() and head:
            parts = head.split(".")
            for i in range(len(parts), 0, -1):
                p = ".".join(parts[:i])
                if p not in out:
                    continue
                rest = parts[i:]
                node = out[p] = copy.deepcopy(out[p])
                if rest:
                    if not isinstance(node, dict):
                        break
                    for r in rest[:-1]:
                        node = node.get(r)
                        if not isinstance(node, dict):
                            break
                    else:
                        cur = node.get(rest[-1])
                        if isinstance(cur, (int, float)) and not isinstance(cur, bool):
                            cur = [cur] * n
                        if isinstance(cur, list) and int(last) < len(cur):
                            node[rest[-1]] = [*cur[:int(last)], v, *cur[int(last) + 1:]]
                            folded = True
                    break
                cur = node
                if isinstance(cur, (int, float)) and not isinstance(cur, bool):
                    cur = [cur] * n
                if isinstance(cur, list) and int(last) < len(cur):
                    out[p] = [*cur[:int(last)], v, *cur[int(last) + 1:]]
                    folded = True
                break
        if not folded:
            out[k] = v
    return out


# ----------------------------------------------------------------------- parsing


def _number(file: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(file, key, f"must be a finite number, got {value!r}")
    return float(value)


def _table(file: str, key: str, value: Any, allowed: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ScenarioError(file, key, f"must be a table with keys {', '.join(allowed)}")
    for k in value:
        if k not in allowed:
            raise ScenarioError(file, f"{key}.{k}", f"unknown key; allowed: {', '.join(allowed)}")
    return value


def parse_bound(file: str, key: str, value: Any) -> Bound:
    """One ``[tune]`` entry: ``{ low = ..., high = ..., scale = "linear"|"log" }``."""
    where = f'tune."{key}"'
    value = _table(file, where, value, TUNE_KEYS)
    for k in ("low", "high"):
        if k not in value:
            raise ScenarioError(file, f"{where}.{k}", "missing; a tuned field needs low and high")
    low = _number(file, f"{where}.low", value["low"])
    high = _number(file, f"{where}.high", value["high"])
    if not low < high:
        raise ScenarioError(file, f"{where}.high", f"must be greater than low ({low:g}), got {high:g}")
    scale = value.get("scale", "linear")
    if scale not in SCALES:
        raise ScenarioError(file, f"{where}.scale", f"must be one of {', '.join(map(repr, SCALES))}, "
                                                    f"got {scale!r}")
    if scale == "log" and low <= 0:
        raise ScenarioError(file, f"{where}.low", f'scale = "log" needs low > 0, got {low:g}')
    return Bound(low, high, scale)


def check_over(file: str, key: str, over: Any) -> str:
    """``"max"``, ``"mean"`` or ``"pNN"`` (0 <= NN <= 100)."""
    if over in ("max", "mean"):
        return over
    m = _PERCENTILE.match(over) if isinstance(over, str) else None
    if m is None or not 0.0 <= float(m.group(1)) <= 100.0:
        raise ScenarioError(file, key, f'must be "max", "mean" or a percentile "pNN" '
                                       f'(e.g. "p95"), got {over!r}')
    return over


def parse_term(file: str, key: str, value: Any, scenarios: tuple[str, ...]) -> Term:
    """One ``[objective]`` term."""
    where = f'objective."{key}"'
    joint, _, metric = key.partition(".")
    if joint not in JOINTS or not metric:
        raise ScenarioError(file, where, f"must be <joint>.<metric> with a joint of "
                                         f"{', '.join(JOINTS)}, e.g. end_effector.max_abs_error_deg")
    value = _table(file, where, value, OBJECTIVE_KEYS)
    weight = _number(file, f"{where}.weight", value.get("weight", 1.0))
    if weight <= 0:
        raise ScenarioError(file, f"{where}.weight", f"must be > 0, got {weight:g}")
    over = check_over(file, f"{where}.over", value.get("over", "max"))
    own = value.get("scenarios", [])
    if not isinstance(own, list) or not all(isinstance(s, str) for s in own):
        raise ScenarioError(file, f"{where}.scenarios", "must be a list of the spec's scenarios")
    for s in own:
        if s not in scenarios:
            raise ScenarioError(file, f"{where}.scenarios", f"{s!r} is not one of the spec's "
                                f"scenarios ({', '.join(scenarios)})")
    at_most = value.get("at_most")
    if at_most is not None:
        at_most = _number(file, f"{where}.at_most", at_most)
        if not at_most > 0:
            raise ScenarioError(file, f"{where}.at_most", f"must be > 0, got {at_most:g}")
    return Term(key, weight, over, tuple(own), at_most)


def _int(file: str, data: Mapping[str, Any], key: str, default: int | None, lo: int,
         hi: int) -> int | None:
    v = data.get(key, default)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ScenarioError(file, key, f"must be an integer in {lo}..{hi:,}, got {v!r}")
    return v


def spec_from_dict(data: Mapping[str, Any], *, file: str = "<tune>",
                   base_dir: str | Path | None = None) -> TuneSpec:
    """Check a parsed tuning spec and build its :class:`TuneSpec` (scenarios not yet
    loaded: :class:`smcspo.tune.Tuner` does that, naming this file on a refusal)."""
    for k in data:
        if k not in TOP_KEYS:
            raise ScenarioError(file, str(k), f"unknown key; allowed keys: {', '.join(TOP_KEYS)}")
    scen = data.get("scenarios")
    if (not isinstance(scen, list) or not scen
            or not all(isinstance(s, str) and s for s in scen)):
        raise ScenarioError(file, "scenarios", "must be a non-empty list of built-in scenario "
                                               "names (see 'smcspo scenarios') or files")
    if len(set(scen)) != len(scen):
        raise ScenarioError(file, "scenarios", "names a scenario twice")
    resolved = []
    for s in scen:
        if base_dir is not None and not Path(s).is_absolute() and (Path(base_dir) / s).is_file():
            s = str(Path(base_dir) / s)
        resolved.append(s)
    # terms name scenarios as written in the file; keep the resolved path beside it
    names = tuple(scen)
    trials = _int(file, data, "trials", 100, 1, MAX_TRIALS)
    seed = _int(file, data, "seed", 0, 0, 2**63 - 1)
    draws = _int(file, data, "draws", 1, 1, MAX_DRAWS)
    startup = _int(file, data, "startup_trials", None, 1, MAX_TRIALS)
    for k in ("set", "mismatch", "tune", "objective", "constraints"):
        if not isinstance(data.get(k, {}), Mapping):
            raise ScenarioError(file, k, "must be a table" + (" of dotted keys" if k != "constraints" else ""))
    mismatch = {}
    for k, v in data.get("mismatch", {}).items():
        try:
            mismatch[str(k)] = parse_field(file, str(k), v)
        except ScenarioError as exc:  # the sweep's message, under this file's section
            raise ScenarioError(file, exc.key.replace("vary.", "mismatch.", 1), exc.message) from None
    tune = {str(k): parse_bound(file, str(k), v) for k, v in data.get("tune", {}).items()}
    if not tune:
        raise ScenarioError(file, "tune", 'missing or empty; name at least one field to tune, '
                                          'e.g. "controller.K" = { low = 8.0, high = 3000.0, scale = "log" }')
    fixed = dict(data.get("set", {}))
    for section, keys in (("set", fixed), ("mismatch", mismatch)):
        both = sorted(set(keys) & set(tune))
        if both:
            raise ScenarioError(file, f'tune."{both[0]}"', f"is also in [{section}]; give it in one place")
    both = sorted(set(fixed) & set(mismatch))
    if both:
        raise ScenarioError(file, f'mismatch."{both[0]}"', "is also in [set]; give it in one place")
    terms = tuple(parse_term(file, str(k), v, names) for k, v in data.get("objective", {}).items())
    if not terms:
        raise ScenarioError(file, "objective", 'missing or empty; give at least one term, e.g. '
                                               '"end_effector.max_abs_error_deg" = { weight = 1.0, over = "max" }')
    # a term's scenarios, as the resolved paths the runs are keyed by
    by_name = dict(zip(names, resolved))
    terms = tuple(Term(t.metric, t.weight, t.over, tuple(by_name[s] for s in t.scenarios),
                       t.at_most) for t in terms)
    c = _table(file, "constraints", data.get("constraints", {}), CONSTRAINT_KEYS)
    for k in ("stable", "no_end_stop"):
        if not isinstance(c.get(k, True), bool):
            raise ScenarioError(file, f"constraints.{k}", f"must be true or false, got {c[k]!r}")
    margin = c.get("stability_margin")
    if margin is not None:
        margin = _number(file, "constraints.stability_margin", margin)
        if margin < 1.0:
            raise ScenarioError(file, "constraints.stability_margin",
                                f"must be >= 1 (the factor by which the largest stable k_f "
                                f"exceeds the scenario's), got {margin:g}")
    name = data.get("name", Path(file).stem if file != "<tune>" else "tune")
    return TuneSpec(scenarios=tuple(resolved), tune=tune, objective=terms, trials=trials,
                    seed=seed, draws=draws, mismatch=mismatch, fixed=fixed,
                    constraints=Constraints(c.get("stable", True), c.get("no_end_stop", True),
                                            margin),
                    startup_trials=startup, name=str(name),
                    description=str(data.get("description", "")), file=file)


BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"


def list_builtin_specs() -> list[str]:
    """Names of the built-in tuning specs (files in ``smcspo/tune/builtin``)."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml")) if BUILTIN_DIR.is_dir() else []


def load_spec(path: str | Path) -> TuneSpec:
    """Read a tuning spec (a path, or the name of a built-in spec)."""
    data, p = read_spec_file(
        path, BUILTIN_DIR, "no such tuning spec and not a built-in one; built-in specs")
    return spec_from_dict(data, file=str(p), base_dir=p.parent)
