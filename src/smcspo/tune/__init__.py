"""Tuning: search the gains of a scenario (controller, observers, impedance, PID) for the
lowest objective over model-mismatch draws, with Optuna's TPE sampler; resumable, on
all local cores or a Dask cluster.

    from smcspo.tune import Tuner
    summary = Tuner("smcspo-identified", out="tune/smcspo-identified").run()
    summary["best"], summary["best_objective"], summary["default_objective"]

See :mod:`smcspo.tune.spec` for the spec file, :mod:`smcspo.tune.objective` for the
score, :mod:`smcspo.tune.run` for the output folder and :mod:`smcspo.tune.report` for
``best.toml``, ``summary.json`` and the report. Needs the ``tune`` extra (Optuna).
"""

from smcspo.tune.objective import Score, combine, score
from smcspo.tune.run import Tuner, evaluate, tune
from smcspo.tune.spec import TuneSpec, list_builtin_specs, load_spec, spec_from_dict

__all__ = ["Score", "TuneSpec", "Tuner", "combine", "evaluate", "list_builtin_specs",
           "load_spec", "score", "spec_from_dict", "tune"]
