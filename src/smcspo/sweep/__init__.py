"""Parameter sweeps: grids and Monte Carlo draws over a base scenario, on all local
cores or a Dask cluster, flushed as runs finish and resumable.

    from smcspo.sweep import Sweep
    table = Sweep("mismatch.toml", out="runs/mismatch").run()   # a pandas DataFrame

See :mod:`smcspo.sweep.spec` for the sweep file, :mod:`smcspo.sweep.run` for the output
folder and :mod:`smcspo.sweep.report` for ``summary.json`` and the figures.
"""

from smcspo.sweep.report import summarize_sweep
from smcspo.sweep.run import Sweep
from smcspo.sweep.spec import SweepSpec, list_builtin_sweeps, load_spec, spec_from_dict

__all__ = ["Sweep", "SweepSpec", "list_builtin_sweeps", "load_spec", "spec_from_dict",
           "summarize_sweep"]
