"""A trial's score: the objective's terms combined over the draws and scenarios, and
whether the trial is feasible (every draw stable, no end stop, optional stability
margin).

The runs of a trial are the rows of the sweep table (:mod:`smcspo.sweep.worker`) of each
scenario, with a ``scenario`` column added.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import pandas as pd

from smcspo.paper import JOINTS
from smcspo.sweep.worker import STATUS_OK
from smcspo.tune.spec import Term, TuneSpec


def combine(values: Sequence[float] | np.ndarray, over: str) -> float:
    """``values`` combined by ``over``: ``"max"``, ``"mean"`` or ``"pNN"`` (the NN-th
    percentile, ``numpy.percentile``'s linear interpolation); NaN values are left out, NaN
    if none is left."""
    v = np.asarray(values, float)
    v = v[~np.isnan(v)]
    if not v.size:
        return math.nan
    if over == "max":
        return float(np.max(v))
    if over == "mean":
        return float(np.mean(v))
    return float(np.percentile(v, float(over[1:])))


@dataclass
class Score:
    """What a trial scored: ``objective`` (sum of the weighted terms; NaN where a term
    has no value), each term's combined value (``terms``, by metric), each part's
    weighted sum (``parts``), and the constraint violations (``violations``: counts, 0 =
    met; ``feasible`` when all are 0)."""

    objective: float
    terms: dict[str, float]
    parts: dict[str, float]
    violations: dict[str, float] = field(default_factory=dict)

    @property
    def feasible(self) -> bool:
        return all(v <= 0 for v in self.violations.values()) and math.isfinite(self.objective)

    def reasons(self) -> str:
        """Why the trial is infeasible, in words ('' if it is feasible)."""
        words = {"unstable": "run(s) diverged or failed", "end_stop": "run(s) in an end stop",
                 "stability_margin": "joint(s) below the stability margin"}
        out = [f"{k[len('at_most.'):]} above its at_most by {v:.4g}" if k.startswith("at_most.")
               else f"{int(v)} {words.get(k, k)}" for k, v in self.violations.items() if v > 0]
        if not math.isfinite(self.objective):
            out.append("objective not finite")
        return "; ".join(out)

    def to_row(self) -> dict[str, Any]:
        return {"objective": self.objective, "feasible": self.feasible,
                **{f"term.{k}": v for k, v in self.terms.items()},
                **{f"part.{k}": v for k, v in self.parts.items()},
                **{f"violation.{k}": v for k, v in self.violations.items()},
                "infeasible_reason": self.reasons()}


def term_value(runs: pd.DataFrame, term: Term) -> float:
    """The term's metric combined over its scenarios' finished runs (unweighted)."""
    rows = runs
    if term.scenarios:
        rows = rows[rows["scenario"].isin(term.scenarios)]
    rows = rows[rows["status"] == STATUS_OK]
    if term.metric not in rows:
        return math.nan
    return combine(rows[term.metric].to_numpy(float), term.over)


def end_stop_runs(runs: pd.DataFrame) -> int:
    """Runs in which a device was pressed into an end stop (slave or master, any joint)."""
    cols = [c for j in JOINTS for c in (f"{j}.end_stop_s", f"{j}.master_end_stop_s") if c in runs]
    if not cols or not len(runs):
        return 0
    return int((runs[cols].fillna(0.0).to_numpy(float) > 0).any(axis=1).sum())


def score(runs: pd.DataFrame, spec: TuneSpec, margin_violations: int = 0) -> Score:
    """Score a trial's runs by ``spec``'s objective and constraints; ``margin_violations``:
    joints found below ``constraints.stability_margin`` (:func:`smcspo.tune.run.margins`)."""
    terms = {t.metric: term_value(runs, t) for t in spec.objective}
    parts: dict[str, float] = {}
    for t in spec.objective:
        parts[t.part] = parts.get(t.part, 0.0) + t.weight * terms[t.metric]
    objective = float(sum(t.weight * terms[t.metric] for t in spec.objective))
    violations: dict[str, float] = {}
    c = spec.constraints
    if c.stable:
        violations["unstable"] = float((runs["status"] != STATUS_OK).sum())
    if c.no_end_stop:
        violations["end_stop"] = float(end_stop_runs(runs))
    if c.stability_margin is not None:
        violations["stability_margin"] = float(margin_violations)
    for t in spec.objective:
        if t.at_most is not None:
            # by how much the term is above its bound; a term with no value leaves the
            # objective NaN, which makes the trial infeasible already
            v = terms[t.metric]
            violations[f"at_most.{t.metric}"] = max(0.0, v - t.at_most) if math.isfinite(v) else 0.0
    return Score(objective, terms, parts, violations)
