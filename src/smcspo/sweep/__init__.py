"""Parameter sweeps: grids and Monte Carlo draws over a base scenario, on all local
cores or a Dask cluster, flushed as runs finish and resumable.

    from smcspo.sweep import Sweep
    table = Sweep("mismatch.toml", out="runs/mismatch").run()   # a pandas DataFrame

See :mod:`smcspo.sweep.spec` for the sweep file, :mod:`smcspo.sweep.run` for the output
folder and :mod:`smcspo.sweep.report` for ``summary.json`` and the figures.
"""

from smcspo.sweep.spec import SweepSpec, list_builtin_sweeps, load_spec, spec_from_dict

#: Loaded on first use (PEP 562): they need pandas, which a command that only reads a
#: sweep file (``smcspo reproduce``'s plan, ``smcspo --help``) does not.
_LAZY = {"Sweep": "smcspo.sweep.run", "summarize_sweep": "smcspo.sweep.report"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'smcspo.sweep' has no attribute {name!r}")


__all__ = ["Sweep", "SweepSpec", "list_builtin_sweeps", "load_spec", "spec_from_dict",
           "summarize_sweep"]
