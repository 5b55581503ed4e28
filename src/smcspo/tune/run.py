"""Running a tuning: Optuna's TPE sampler asks for trials, each trial is scored by the
sweep engine (:class:`smcspo.sweep.Sweep`, one sweep per scenario over the spec's
mismatch draws), trials run in parallel on local processes or a Dask cluster, and the
study lives in a SQLite file so that a killed run resumes.

Output folder ``DIR``:

- ``tune.json``: the spec and its fingerprint (a folder is never resumed with another);
- ``study.db``: the Optuna study (SQLite); a trial counts as done once told there;
- ``runs/trial-<number>.parquet``, ``runs/default.parquet``: every run of each trial
  (and of the scenarios' own values), written before the trial is told;
- ``default.json``: the score of the scenarios' own values (``default_objective``);
- at the end, :mod:`smcspo.tune.report`: ``best.toml``, ``trials.parquet``,
  ``summary.json``, ``figures/``, ``report.md`` and ``report.html``.

Resuming: the trials told to the study are kept; trials asked but not told (in flight
when the run was killed) are marked failed and their values asked again first.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Callable, Mapping

import pandas as pd

from smcspo.errors import ScenarioError
from smcspo.io import write_json, write_table
from smcspo.tune.objective import Score, score
from smcspo.tune.spec import Bound, TuneSpec, load_spec, spec_from_dict

RUNS = "runs"
STUDY_FILE = "study.db"


def _optuna():
    try:
        import optuna
    except ImportError:  # pragma: no cover - depends on the install
        raise ScenarioError("<tune>", "", "smcspo tune needs the 'tune' extra: "
                                          "pip install 'smcspo[tune]'") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def distribution(bound: Bound):
    """The Optuna distribution of a tuned field."""
    return _optuna().distributions.FloatDistribution(bound.low, bound.high,
                                                     log=bound.scale == "log")


def centre(bound: Bound) -> float:
    """The middle of a tuned field's range on its scale."""
    if bound.scale == "log":
        return math.sqrt(bound.low * bound.high)
    return 0.5 * (bound.low + bound.high)


# ------------------------------------------------------------------ evaluation


def evaluate(spec: TuneSpec, values: Mapping[str, Any]) -> pd.DataFrame:
    """Every run of one trial: each scenario of ``spec`` over its mismatch draws, with
    the tuned ``values`` (dotted override keys; ``{}``: the scenarios' own values), by
    the sweep engine in this process. One row per run (the sweep table's columns) with
    ``scenario`` first. A value the scenario refuses makes its runs ``"invalid"``."""
    from smcspo.sweep import Sweep
    from smcspo.sweep.worker import STATUS_INVALID, TAIL_COLUMNS

    frames = []
    for s in spec.scenarios:
        try:
            df = Sweep(spec.sweep_dict(s, values), workers=1).run()
        except ScenarioError as exc:
            df = pd.DataFrame([{"run_id": i, "diverged": False, "divergence_time_s": math.nan,
                                "divergence_joint": "", "divergence_signal": "",
                                "status": STATUS_INVALID, "error": str(exc)}
                               for i in range(spec.draws)], columns=["run_id", *TAIL_COLUMNS])
        df.insert(0, "scenario", s)
        frames.append(df)
    return pd.concat(frames, ignore_index=True)


def margin_violations(spec: TuneSpec, values: Mapping[str, Any]) -> int:
    """Joints of the objective whose linearised contact loop (``smcspo stability``) is
    unstable or stable only to ``k_f`` below ``stability_margin`` times the scenario's,
    analysed on the first scenario of the joint's terms with the tuned values and no
    mismatch draw. 0 where the spec asks for no margin."""
    factor = spec.constraints.stability_margin
    if factor is None:
        return 0
    from smcspo.analysis.stability import analyse
    from smcspo.config import load_scenario

    bad = 0
    joints: dict[str, str] = {}
    for t in spec.objective:
        joints.setdefault(t.metric.split(".", 1)[0], (t.scenarios or spec.scenarios)[0])
    for joint, s in joints.items():
        try:
            sc = load_scenario(s, overrides={**spec.fixed, **values})
            r = analyse(sc, joints=[joint])[joint]
        except Exception:  # noqa: BLE001 - no equilibrium, refused values: no margin
            bad += 1
            continue
        if not r.stable:
            bad += 1
        elif r.force_scale_max is not None and r.force_scale_max < factor * r.force_scale:
            bad += 1
    return bad


def evaluate_trial(spec: TuneSpec, values: Mapping[str, Any]) -> tuple[pd.DataFrame, int, float]:
    """:func:`evaluate` and :func:`margin_violations` of one trial, and its wall time
    [s]: what a worker returns to the tuner."""
    t0 = time.perf_counter()
    runs = evaluate(spec, values)
    return runs, margin_violations(spec, values), time.perf_counter() - t0


def constraint_values(trial) -> list[float]:
    """Optuna's ``constraints_func``: the trial's violations (<= 0 is feasible)."""
    return list(trial.user_attrs.get("constraint", [0.0]))


# ---------------------------------------------------------------------- tuner


class Tuner:
    """Tune the fields of a spec (:mod:`smcspo.tune.spec`) against its objective.

    Parameters
    ----------
    spec : TuneSpec, str, Path or mapping
        A parsed spec, a spec file (or built-in spec name) or the file's content as a dict.
    out : str or Path, optional
        Output folder (the study, every trial's runs, the report); a later call with the
        same folder resumes. ``None``: an in-memory study, nothing written.
    workers : int, optional
        Trials scored at once on local processes (default: all cores); 1 scores them in
        this process. Ignored with ``scheduler``.
    scheduler : str, optional
        A Dask scheduler address: score the trials on that cluster (``dask`` extra).
    restart : bool
        Start afresh: remove what an earlier tuning left in ``out``.
    progress : callable, optional
        Called with a line of text after each trial.
    """

    def __init__(self, spec: TuneSpec | str | Path | Mapping[str, Any], *,
                 out: str | Path | None = None, workers: int | None = None,
                 scheduler: Any = None, restart: bool = False,
                 progress: Callable[[str], None] | None = None):
        if isinstance(spec, TuneSpec):
            self.spec = spec
        elif isinstance(spec, Mapping):
            self.spec = spec_from_dict(spec)
        else:
            self.spec = load_spec(spec)
        self.out = None if out is None else Path(out)
        from smcspo.sweep.run import check_workers

        self.workers, self.workers_asked = check_workers(workers)
        if scheduler is not None and isinstance(scheduler, str):
            from smcspo.sweep.run import check_scheduler_address

            scheduler = check_scheduler_address(scheduler)
        self.scheduler = scheduler
        self.restart = restart
        self.progress = progress or (lambda s: None)
        self.stats: dict[str, Any] = {}
        _optuna()
        self._check()

    # ----------------------------------------------------------------- checking

    def _check(self) -> None:
        """Load every scenario with the spec's overrides and each tuned field at both
        ends of its range (the others at their centre): a bad key, a bound outside the
        schema's range or a metric that does not exist is refused before anything runs,
        naming the spec file and its key."""
        from smcspo.analysis.summary import Metrics
        from smcspo.config import load_scenario
        from smcspo.config.loader import apply_overrides

        spec = self.spec
        self.scenarios = {}
        for s in spec.scenarios:
            try:
                self.scenarios[s] = load_scenario(s)
            except ScenarioError as exc:
                raise ScenarioError(spec.file, "scenarios", f"{s!r}: {exc}") from None
        first = self.scenarios[spec.scenarios[0]]
        with_set = copy.deepcopy(first.raw)
        apply_overrides(with_set, {k: v for k, v in spec.fixed.items()
                                   if _key_ok(first.raw, k)})
        for section, keys in (("set", spec.fixed), ("mismatch", spec.mismatch), ("tune", spec.tune)):
            for k in keys:
                try:
                    apply_overrides(copy.deepcopy(first.raw if section == "set" else with_set),
                                    {k: 0.0})
                except ScenarioError as exc:
                    raise ScenarioError(spec.file, f'{section}."{k}"', exc.message) from None
        mid = {k: centre(b) for k, b in spec.tune.items()}
        draws = {k: (v.centre() if hasattr(v, "centre") else v.values[0])
                 for k, v in spec.mismatch.items()}
        for s in spec.scenarios:
            tries = [("", mid)] + [(k, {**mid, k: getattr(b, end)})
                                   for k, b in spec.tune.items() for end in ("low", "high")]
            for key, values in tries:
                try:
                    load_scenario(s, overrides={**spec.fixed, **draws, **values})
                except ScenarioError as exc:
                    if exc.file != "<override>":
                        raise
                    owner = key or _owner(exc.key, spec)
                    section = ("tune" if owner in spec.tune else
                               "mismatch" if owner in spec.mismatch else "set")
                    end = ""
                    if key:
                        end = f" (at {'low' if values[key] == spec.tune[key].low else 'high'} = {values[key]:g})"
                    raise ScenarioError(spec.file, f'{section}."{owner}"',
                                        f"scenario {s!r}: {exc.message}{end}") from None
        #: the first scenario with the spec's [set]: what the tuned fields start from
        self.own = load_scenario(spec.scenarios[0], overrides=dict(spec.fixed))
        names = {f"{j}.{m}" for j, ms in Metrics(first).result(first.dt_s).items() for m in ms}
        for t in spec.objective:
            if t.metric not in names:
                from difflib import get_close_matches

                near = get_close_matches(t.metric, sorted(names), n=1)
                hint = f"; did you mean {near[0]!r}?" if near else ""
                raise ScenarioError(spec.file, f'objective."{t.metric}"',
                                    f"not a metric of simulate's summary.json{hint}")

    def fingerprint(self) -> str:
        import hashlib

        import smcspo

        blob = json.dumps({"spec": self.spec.fingerprint(),
                           "scenarios": {k: v.to_dict() for k, v in self.scenarios.items()},
                           "version": smcspo.__version__}, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def _prepare_out(self) -> None:
        import shutil

        if self.out is None:
            return
        spec = self.spec
        afresh = "; run it again with --restart to start afresh (its trials are lost)"
        if self.restart:
            for name in ("tune.json", STUDY_FILE, "default.json", "best.toml", "trials.parquet",
                         "summary.json", "report.md", "report.html"):
                (self.out / name).unlink(missing_ok=True)
            for name in (RUNS, "figures"):
                shutil.rmtree(self.out / name, ignore_errors=True)
        meta = self.out / "tune.json"
        fp = self.fingerprint()
        if meta.is_file():
            try:
                old = json.loads(meta.read_text()).get("fingerprint")
            except (ValueError, AttributeError, OSError):
                raise ScenarioError(spec.file, "", f"{meta} is not a tuning's record "
                                    "(corrupt or foreign)" + afresh) from None
            if old != fp:
                raise ScenarioError(spec.file, "", f"{self.out} holds the trials of a different "
                                    "tuning (other scenarios, draws, seed, [tune], [objective], "
                                    "[constraints] or smcspo version)" + afresh)
        elif (self.out / STUDY_FILE).exists():
            raise ScenarioError(spec.file, "", f"{self.out} holds a study but no tune.json to "
                                "say which tuning it belongs to" + afresh)
        else:
            write_json(meta, {"name": spec.name, "file": spec.file, "fingerprint": fp})

    def _study(self):
        optuna = _optuna()
        # constraints: Trial.set_constraint where Optuna has it (5.0 on), else the
        # sampler's constraints_func reading the trial's "constraint" attribute
        extra = ({} if hasattr(optuna.trial.Trial, "set_constraint")
                 else {"constraints_func": constraint_values})
        sampler = optuna.samplers.TPESampler(seed=self.spec.seed,
                                             n_startup_trials=self.spec.n_startup,
                                             multivariate=True, constant_liar=True, **extra)
        storage = None
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
            storage = f"sqlite:///{(self.out / STUDY_FILE).resolve()}"
        return optuna.create_study(storage=storage, study_name=self.spec.name, sampler=sampler,
                                   direction="minimize", load_if_exists=True)

    # ------------------------------------------------------------------ running

    def run(self, *, on_trial: Callable[[int, Score], None] | None = None) -> dict[str, Any]:
        """Run the trials the study does not have yet, then write the outputs; returns
        ``summary.json``'s content. ``on_trial(number, score)`` is called after each
        trial is told (an exception there stops the run like a kill)."""
        _optuna()  # refuses, with the install command, when Optuna is missing
        from optuna.trial import TrialState

        spec = self.spec
        t0 = time.perf_counter()
        self._prepare_out()
        study = self._study()
        dists = {k: distribution(b) for k, b in spec.tune.items()}
        # trials in flight when a run was killed: failed, their values asked again first
        for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING, TrialState.WAITING)):
            if t.state == TrialState.RUNNING:
                study.tell(t.number, state=TrialState.FAIL)
                study.enqueue_trial(t.params, skip_if_exists=False)
        done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
        if done:
            self.progress(f"resuming: {done}/{spec.trials} trials already done")
        default = self._load_default()
        todo = max(0, spec.trials - done)
        jobs: list[tuple[str, Any, dict]] = []
        if default is None:
            jobs.append(("default", None, {}))

        def asked():
            for _ in range(todo):
                trial = study.ask(dists)
                yield ("trial", trial, dict(trial.params))

        source = itertools.chain(jobs, asked())
        n_now = 0

        def sink(kind: str, trial, values: dict, result) -> None:
            nonlocal default, n_now
            runs, n_margin, wall = result
            sc = score(runs, spec, n_margin)
            if kind == "default":
                self._check_terms(runs, sc)
                default = self._save_default(runs, sc)
                self.progress(f"scenarios' own values: objective {sc.objective:.4g}"
                              + ("" if sc.feasible else f" (infeasible: {sc.reasons()})"))
                return
            self._save_trial(trial.number, runs)
            for k, v in sc.to_row().items():
                trial.set_user_attr(k, v)
            trial.set_user_attr("wall_s", wall)
            # the sampler is steered by the run constraints, not by the terms' at_most
            # (those decide which trial is best): Optuna's constrained TPE with the
            # at_most bound too found 21 feasible trials of 100 on smcspo-hydraulic and a
            # best objective of 10.9, against 4.6 (within the bound) without it
            steer = {k: v for k, v in sc.violations.items() if not k.startswith("at_most.")}
            trial.set_user_attr("constraint", [float(v) for v in steer.values()] or [0.0])
            if hasattr(trial, "set_constraint"):
                for k, v in (steer or {"none": 0.0}).items():
                    trial.set_constraint(k, float(v))
            study.tell(trial, sc.objective if math.isfinite(sc.objective) else math.inf)
            n_now += 1
            best = _best(study)
            self.progress(f"trial {trial.number}: objective {sc.objective:.4g}"
                          + ("" if sc.feasible else f" INFEASIBLE ({sc.reasons()})")
                          + (f"; best {best.value:.4g} (trial {best.number})" if best else "")
                          + f"  [{done + n_now}/{spec.trials}, {wall:.1f} s]")
            if on_trial is not None:
                on_trial(trial.number, sc)

        if self.scheduler is not None:
            _run_dask(self.scheduler, spec, source, sink)
        elif self.workers == 1:
            for kind, trial, values in source:
                sink(kind, trial, values, evaluate_trial(spec, values))
        else:
            _run_local(self.workers, spec, source, sink)
        wall = time.perf_counter() - t0
        self.stats = {"wall_time_s": wall, "trials_done_now": n_now,
                      "workers": "dask" if self.scheduler is not None else self.workers}
        from smcspo.tune.report import summarize, write_outputs

        if self.out is not None:
            return write_outputs(self, study, default)
        return summarize(self, study, default)

    # ---------------------------------------------------------------- storage

    def _check_terms(self, runs: pd.DataFrame, sc: Score) -> None:
        """Refuse a term no finished run has (a contact metric without a contact
        scenario): found on the scenarios' own values, before any trial is told."""
        from smcspo.sweep.worker import STATUS_OK

        if not (runs["status"] == STATUS_OK).any():
            return
        for t in self.spec.objective:
            if math.isnan(sc.terms[t.metric]):
                where = ", ".join(t.scenarios or self.spec.scenarios)
                raise ScenarioError(self.spec.file, f'objective."{t.metric}"',
                                    f"no run of {where} has this metric (a *_contact metric "
                                    "needs a scenario with contact)")

    def _load_default(self) -> dict[str, Any] | None:
        if self.out is None or not (self.out / "default.json").is_file():
            return getattr(self, "_default", None)
        return json.loads((self.out / "default.json").read_text())

    def _save_default(self, runs: pd.DataFrame, sc: Score) -> dict[str, Any]:
        d = sc.to_row()
        self._default = d
        self._default_runs = runs
        if self.out is not None:
            write_table(self.out / RUNS / "default.parquet", runs)
            write_json(self.out / "default.json", d)
        return d

    def _save_trial(self, number: int, runs: pd.DataFrame) -> None:
        if self.out is None:
            self._trial_runs = getattr(self, "_trial_runs", {})
            self._trial_runs[number] = runs
            return
        write_table(self.out / RUNS / f"trial-{number:06d}.parquet", runs)

    def trial_runs(self, number: int | None) -> pd.DataFrame | None:
        """The runs of trial ``number`` (``None``: the scenarios' own values), if kept."""
        if self.out is None:
            if number is None:
                return getattr(self, "_default_runs", None)
            return getattr(self, "_trial_runs", {}).get(number)
        p = self.out / RUNS / ("default.parquet" if number is None else f"trial-{number:06d}.parquet")
        return pd.read_parquet(p) if p.is_file() else None


def _key_ok(raw: dict, key: str) -> bool:
    """Whether the dotted ``key`` is one the schema has (checked, with its refusal, in
    :meth:`Tuner._check`)."""
    from smcspo.config.loader import apply_overrides

    try:
        apply_overrides(copy.deepcopy(raw), {key: 0.0})
    except ScenarioError:
        return False
    return True


def _best(study):
    """The feasible complete trial with the lowest objective, or None."""
    from optuna.trial import TrialState

    ok = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
          if t.user_attrs.get("feasible") and t.value is not None and math.isfinite(t.value)]
    return min(ok, key=lambda t: (t.value, t.number)) if ok else None


def _owner(key: str, spec: TuneSpec) -> str:
    norm = key.replace("[", ".").replace("]", "")
    for k in [*spec.tune, *spec.mismatch, *spec.fixed]:
        if norm == k or norm.startswith(k + ".") or k.startswith(norm + "."):
            return k
    return key


def _run_local(workers: int, spec: TuneSpec, source, sink) -> None:
    """Trials on a process pool, ``workers`` at once, each worker warmed once and bound
    to this process's life (:func:`smcspo.sweep.worker.warm_up`)."""
    from smcspo.sweep.worker import warm_up

    with ProcessPoolExecutor(max_workers=workers, initializer=warm_up,
                             initargs=(os.getpid(),)) as pool:
        pending: dict = {}

        def submit(n: int) -> None:
            for job in itertools.islice(source, n):
                pending[pool.submit(evaluate_trial, spec, job[2])] = job

        submit(workers)
        try:
            while pending:
                finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
                for fut in finished:
                    job = pending.pop(fut)
                    sink(*job, fut.result())
                submit(workers - len(pending))
        except BaseException:
            for fut in pending:
                fut.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _run_dask(scheduler: Any, spec: TuneSpec, source, sink) -> None:
    """Trials on a Dask cluster, one per core of the cluster at once."""
    from smcspo.sweep.run import run_on_dask

    run_on_dask(scheduler, evaluate_trial, ((job, (spec, job[2])) for job in source),
                lambda job, score: sink(*job, score))


def tune(spec, *, out=None, workers=None, scheduler=None, restart=False,
         progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run a tuning (:class:`Tuner`) and return ``summary.json``'s content."""
    return Tuner(spec, out=out, workers=workers, scheduler=scheduler, restart=restart,
                 progress=progress).run()


def print_progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
