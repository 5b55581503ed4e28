"""Sweep files: a base scenario, fixed overrides and the fields to vary.

A sweep file (TOML)::

    name = "mismatch-mc"               # optional; default: the file's stem
    description = "..."                # optional
    base = "examples/free-motion"      # a built-in scenario name or a scenario file
                                       # (relative paths: from the sweep file's folder)
    runs = 1000                        # random draws per grid point (ignored for a pure grid)
    seed = 0
    chunk_size = 16                    # optional: runs per task (default: chosen from the size)
    [set]                              # optional: overrides applied to every run
    duration_s = 10.0
    "controller.pid.bandwidth" = 13
    [vary]
    "mismatch.slave_inertia" = { dist = "uniform", low = 0.5, high = 2.0 }
    "mismatch.slave_damping" = { dist = "log-uniform", low = 0.5, high = 2.0 }
    "sensors.noise_std_deg" = { dist = "normal", mean = 0.01, std = 0.002 }
    "environment.obstacles.0.stiffness" = { values = [1.0e4, 1.0e5, 1.0e6] }

Keys of ``[set]`` and ``[vary]`` are the dotted override keys of
:func:`smcspo.load_scenario` (a per-joint field takes one value for all joints, or an
index: ``"mismatch.slave_inertia.2"`` is the end effector alone).

Expansion
---------
``values`` fields form a cartesian grid (in file order, the last field varying
fastest); random fields are drawn per run. With both, every grid point gets ``runs``
draws; a pure grid has one run per point; a pure random sweep ``runs`` runs. Run
``run_id = grid_index * draws + draw`` is stable: the draws of a run come from
``numpy.random.default_rng([seed, run_id])`` in file order of the random fields, so
they do not depend on the chunking, the number of workers or on how many runs were
done before a restart. Runs are made one at a time as the workers take them
(:meth:`SweepSpec.iter_runs`); a sweep has at most :data:`MAX_RUNS` runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Container, Iterator, Mapping

import numpy as np

from smcspo.errors import ScenarioError

#: Most runs a sweep may have (grid points times draws per point). The runs are made
#: lazily, but the finished table (about 0.4 kB a run) is merged in memory into
#: ``runs.parquet``: 4 GB at the limit, a day of a 64-core machine's time at ~10 ms a run.
MAX_RUNS = 10_000_000
#: Keys a sweep file may have at top level.
TOP_KEYS = ("name", "description", "base", "runs", "seed", "chunk_size", "set", "vary")
#: Distributions of random fields and the parameters each needs.
DISTS: dict[str, tuple[str, ...]] = {
    "uniform": ("low", "high"),
    "log-uniform": ("low", "high"),
    "normal": ("mean", "std"),
}


@dataclass(frozen=True)
class Random:
    """A field drawn per run: ``dist`` with parameters ``a``, ``b`` (low/high or mean/std)."""

    dist: str
    a: float
    b: float

    def draw(self, rng: np.random.Generator) -> float:
        if self.dist == "uniform":
            return float(rng.uniform(self.a, self.b))
        if self.dist == "log-uniform":
            return float(math.exp(rng.uniform(math.log(self.a), math.log(self.b))))
        return float(rng.normal(self.a, self.b))

    def centre(self) -> float:
        """The distribution's centre (mean, midpoint or geometric mean), for checks."""
        if self.dist == "log-uniform":
            return math.sqrt(self.a * self.b)
        return self.a if self.dist == "normal" else 0.5 * (self.a + self.b)


@dataclass(frozen=True)
class Grid:
    """A grid axis: the values it takes."""

    values: tuple[Any, ...]


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, checked sweep (see the module docstring for the file format)."""

    base: str
    runs: int = 1
    seed: int = 0
    vary: Mapping[str, Random | Grid] = field(default_factory=dict)
    fixed: Mapping[str, Any] = field(default_factory=dict)
    name: str = "sweep"
    description: str = ""
    chunk_size: int | None = None
    file: str = "<sweep>"

    @property
    def grid_fields(self) -> list[str]:
        return [k for k, v in self.vary.items() if isinstance(v, Grid)]

    @property
    def random_fields(self) -> list[str]:
        return [k for k, v in self.vary.items() if isinstance(v, Random)]

    @property
    def draws_per_point(self) -> int:
        """Runs per grid point: ``runs`` if anything is random, else 1."""
        return self.runs if self.random_fields else 1

    @property
    def n_grid(self) -> int:
        return math.prod(len(self.vary[k].values) for k in self.grid_fields)

    @property
    def n_runs(self) -> int:
        return self.n_grid * self.draws_per_point

    def run_values(self, run_id: int) -> dict[str, Any]:
        """The varied values of one run, keyed by dotted name, in file order."""
        if not 0 <= run_id < self.n_runs:
            raise IndexError(f"run_id {run_id} outside 0..{self.n_runs - 1}")
        g, _ = divmod(run_id, self.draws_per_point)
        point: dict[str, Any] = {}
        for k in reversed(self.grid_fields):
            vals = self.vary[k].values
            g, i = divmod(g, len(vals))
            point[k] = vals[i]
        rng = np.random.default_rng([self.seed, run_id])
        out: dict[str, Any] = {}
        for k, v in self.vary.items():
            out[k] = v.draw(rng) if isinstance(v, Random) else point[k]
        return out

    def iter_runs(self, skip: Container[int] = ()) -> Iterator[tuple[int, dict[str, Any]]]:
        """The runs as ``(run_id, varied values)``, by ``run_id``, made one at a time
        (nothing is built ahead: a sweep's first chunk starts at once whatever its size);
        ``skip``: run ids left out (those a resumed sweep has done)."""
        for i in range(self.n_runs):
            if i not in skip:
                yield i, self.run_values(i)

    def expand(self) -> list[tuple[int, dict[str, Any]]]:
        """Every run as ``(run_id, varied values)``, by ``run_id`` (a list: see
        :meth:`iter_runs` for the lazy form)."""
        return list(self.iter_runs())

    def overrides(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """The scenario overrides of a run: the fixed ``[set]`` ones, then its values."""
        out = dict(self.fixed)
        out.update(values)
        return out

    def fingerprint(self) -> str:
        """A hash of everything that decides the rows, to refuse resuming another sweep."""
        blob = json.dumps({
            "base": self.base, "runs": self.draws_per_point, "seed": self.seed,
            "fixed": dict(self.fixed),
            "vary": {k: (v.__dict__ if isinstance(v, Random) else list(v.values))
                     for k, v in self.vary.items()},
        }, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------- parsing


def _number(file: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(file, key, f"must be a finite number, got {value!r}")
    return float(value)


def parse_field(file: str, key: str, value: Any) -> Random | Grid:
    """One ``[vary]`` entry: ``{ values = [...] }`` or ``{ dist = ..., <params> }``."""
    where = f'vary."{key}"'
    if not isinstance(value, Mapping):
        raise ScenarioError(file, where, "must be a table: { values = [...] } or "
                                         "{ dist = \"uniform\"|\"normal\"|\"log-uniform\", ... }")
    if "values" in value:
        extra = sorted(set(value) - {"values"})
        if extra:
            raise ScenarioError(file, where, f"a grid axis takes only 'values'; unexpected: "
                                             f"{', '.join(extra)}")
        vals = value["values"]
        if not isinstance(vals, list) or not vals:
            raise ScenarioError(file, f"{where}.values", "must be a non-empty list")
        return Grid(tuple(vals))
    dist = value.get("dist")
    if dist not in DISTS:
        raise ScenarioError(file, f"{where}.dist",
                            f"unknown distribution {dist!r}; allowed: "
                            + ", ".join(repr(d) for d in DISTS) + " (or give 'values' for a grid)")
    need = DISTS[dist]
    extra = sorted(set(value) - {"dist", *need})
    if extra:
        raise ScenarioError(file, f"{where}.{extra[0]}",
                            f"unknown key for dist = {dist!r}; allowed: dist, {', '.join(need)}")
    for k in need:
        if k not in value:
            raise ScenarioError(file, f"{where}.{k}", f"missing; dist = {dist!r} needs "
                                                      f"{' and '.join(need)}")
    a = _number(file, f"{where}.{need[0]}", value[need[0]])
    b = _number(file, f"{where}.{need[1]}", value[need[1]])
    if dist == "normal":
        if b < 0:
            raise ScenarioError(file, f"{where}.std", f"must be >= 0, got {b:g}")
    else:
        if not a < b:
            raise ScenarioError(file, f"{where}.high", f"must be greater than low ({a:g}), got {b:g}")
        if dist == "log-uniform" and a <= 0:
            raise ScenarioError(file, f"{where}.low", f"log-uniform needs low > 0, got {a:g}")
    return Random(dist, a, b)


def spec_from_dict(data: Mapping[str, Any], *, file: str = "<sweep>",
                   base_dir: str | Path | None = None) -> SweepSpec:
    """Check a parsed sweep file and build its :class:`SweepSpec` (base not yet loaded)."""
    for k in data:
        if k not in TOP_KEYS:
            raise ScenarioError(file, str(k), f"unknown key; allowed keys: {', '.join(TOP_KEYS)}")
    if "base" not in data:
        raise ScenarioError(file, "base", "missing; give a built-in scenario name "
                                          "(see 'smcspo scenarios') or a scenario file")
    base = data["base"]
    if not isinstance(base, str) or not base:
        raise ScenarioError(file, "base", f"must be a scenario name or path, got {base!r}")
    if base_dir is not None and not Path(base).is_absolute() and (Path(base_dir) / base).is_file():
        base = str(Path(base_dir) / base)
    ints = {}
    for k, default, lo in (("runs", 1, 1), ("seed", 0, 0), ("chunk_size", None, 1)):
        v = data.get(k, default)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < lo):
            raise ScenarioError(file, k, f"must be an integer >= {lo}, got {v!r}")
        ints[k] = v
    for k in ("set", "vary"):
        if not isinstance(data.get(k, {}), Mapping):
            raise ScenarioError(file, k, "must be a table of dotted keys")
    vary = {str(k): parse_field(file, str(k), v) for k, v in data.get("vary", {}).items()}
    fixed = dict(data.get("set", {}))
    both = sorted(set(vary) & set(fixed))
    if both:
        raise ScenarioError(file, f'vary."{both[0]}"', "is also in [set]; give it in one place")
    name = data.get("name", Path(file).stem if file != "<sweep>" else "sweep")
    _check_size(file, vary, ints["runs"])
    return SweepSpec(base=base, runs=ints["runs"], seed=ints["seed"], vary=vary, fixed=fixed,
                     name=str(name), description=str(data.get("description", "")),
                     chunk_size=ints["chunk_size"], file=file)


def _check_size(file: str, vary: Mapping[str, Random | Grid], runs: int) -> None:
    """Refuse a sweep of more than :data:`MAX_RUNS` runs, naming the key that makes it so
    (computed from the axes' lengths, nothing expanded)."""
    axes = [(k, len(v.values)) for k, v in vary.items() if isinstance(v, Grid)]
    draws = runs if any(isinstance(v, Random) for v in vary.values()) else 1
    n_grid = math.prod(n for _, n in axes)
    if n_grid * draws <= MAX_RUNS:
        return
    shape = " x ".join(str(n) for _, n in axes)
    if n_grid > MAX_RUNS:
        biggest = max(axes, key=lambda a: a[1])[0]
        raise ScenarioError(file, f'vary."{biggest}"',
                            f"the grid has {shape} = {n_grid:.3g} points, more than the "
                            f"{MAX_RUNS:,} runs a sweep may have (MAX_RUNS); use fewer values "
                            "or split the sweep")
    grid = f" at each of {n_grid:,} grid points ({shape})" if axes else ""
    raise ScenarioError(file, "runs", f"{runs:,} draws{grid} make {n_grid * draws:.3g} runs, "
                                      f"more than the {MAX_RUNS:,} a sweep may have (MAX_RUNS); "
                                      "split the sweep (other seeds)")


def read_spec_file(path: str | Path, builtin_dir: Path, missing: str) -> tuple[dict, Path]:
    """The TOML of a spec file, ``path`` or the name of a built-in one in ``builtin_dir``,
    and the file read; ``missing`` opens the message when it is neither (the built-in
    names follow)."""
    p = Path(path)
    if not p.is_file():
        builtin = builtin_dir / f"{str(path).removesuffix('.toml')}.toml"
        if not builtin.is_file():
            found = sorted(f.stem for f in builtin_dir.glob("*.toml")) if builtin_dir.is_dir() else []
            raise ScenarioError(str(path), "", f"{missing}: {', '.join(found) or '(none)'}")
        p = builtin
    try:
        return tomllib.loads(p.read_text(encoding="utf-8")), p
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(p), "", f"cannot read the file: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(p), "", f"invalid TOML: {exc}") from None


def load_spec(path: str | Path) -> SweepSpec:
    """Read a sweep file (a path, or the name of a built-in sweep in
    ``smcspo/sweep/builtin``)."""
    data, p = read_spec_file(
        path, BUILTIN_DIR, "no such sweep file and not a built-in sweep; built-in sweeps")
    return spec_from_dict(data, file=str(p), base_dir=p.parent)


BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"


def list_builtin_sweeps() -> list[str]:
    """Names of the built-in example sweeps (files in ``smcspo/sweep/builtin``)."""
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml")) if BUILTIN_DIR.is_dir() else []


def grid_points(spec: SweepSpec) -> Iterator[dict[str, Any]]:
    """The grid points, one dict per point, made one at a time (file order, last field
    fastest)."""
    keys = spec.grid_fields
    for combo in itertools.product(*(spec.vary[k].values for k in keys)):
        yield dict(zip(keys, combo))
