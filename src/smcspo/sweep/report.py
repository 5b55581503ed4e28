"""A sweep's ``summary.json`` and figures, from its table of runs.

Distributions are over the runs that finished (``status == "ok"``); diverged runs are
counted in ``diverged_fraction`` (their metrics, over the periods before divergence,
stay in the table but not in the distributions). Every metric is a magnitude, so the
worst case is the largest value.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from smcspo.io import write_figure, write_json
from smcspo.paper import JOINTS
from smcspo.sweep.spec import Grid, SweepSpec
from smcspo.sweep.worker import STATUS_OK, TAIL_COLUMNS
from smcspo.analysis.plots import CYCLE, OKABE_ITO, check_format, pyplot

#: Metrics drawn in the figures, for each joint that moved or touched something.
KEY_METRICS = ("max_abs_error_deg", "rms_error_deg", "rms_tau_e_error_Nm")
#: Categorical grid fields with at most this many values get per-value distributions.
MAX_GROUPS = 12


def metric_names(table: pd.DataFrame, spec: SweepSpec) -> list[str]:
    skip = set(spec.vary) | set(TAIL_COLUMNS) | {"run_id"}
    return [c for c in table.columns if c not in skip]


def _stats(df: pd.DataFrame, metrics: list[str]) -> dict[str, Any]:
    out = {}
    ok = df[df["status"] == STATUS_OK]
    for m in metrics:
        v = ok[m].to_numpy(float)
        fin = np.isfinite(v)
        if not fin.any():
            continue
        i = int(np.argmax(np.where(fin, v, -np.inf)))
        out[m] = {"median": float(np.median(v[fin])), "p95": float(np.percentile(v[fin], 95)),
                  "worst": float(v[i]), "worst_run_id": int(ok["run_id"].iloc[i]),
                  "n": int(fin.sum())}
    return out


def _counts(df: pd.DataFrame) -> dict[str, Any]:
    n = len(df)
    nd = int(df["diverged"].sum()) if n else 0
    return {"n_runs": n, "n_ok": int((df["status"] == STATUS_OK).sum()), "n_diverged": nd,
            "n_invalid": int((df["status"] == "invalid").sum()),
            "n_failed": int((df["status"] == "failed").sum()),
            "diverged_fraction": nd / n if n else 0.0}


def categorical_fields(spec: SweepSpec) -> list[str]:
    """Grid fields whose values are not numbers (e.g. ``controller.kind``)."""
    return [k for k, v in spec.vary.items() if isinstance(v, Grid) and len(v.values) <= MAX_GROUPS
            and not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v.values)]


def summarize_sweep(table: pd.DataFrame, spec: SweepSpec,
                    stats: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The content of ``summary.json``: counts, then per metric median, p95 and worst;
    ``by`` repeats them for each value of a categorical grid field."""
    metrics = metric_names(table, spec)
    out: dict[str, Any] = {"sweep": spec.name, "base": spec.base, "seed": spec.seed,
                           "varied": list(spec.vary), **_counts(table)}
    out.update({k: v for k, v in (stats or {}).items()})
    out["metrics"] = _stats(table, metrics)
    by: dict[str, Any] = {}
    for field in categorical_fields(spec):
        by[field] = {str(val): {**_counts(g), "metrics": _stats(g, metrics)}
                     for val, g in table.groupby(field, sort=False)}
    if by:
        out["by"] = by
    return out


def figure_metrics(table: pd.DataFrame) -> list[str]:
    """Key metrics of the joints that moved or were in contact in some run."""
    out = []
    for j in JOINTS:
        moved = table.get(f"{j}.max_abs_theta_m_deg")
        touched = table.get(f"{j}.max_abs_tau_e_Nm")
        if not any(c is not None and np.nanmax(c.to_numpy(float), initial=0.0) > 0
                   for c in (moved, touched)):
            continue
        out += [f"{j}.{m}" for m in KEY_METRICS if f"{j}.{m}" in table]
    return out


def histograms(table: pd.DataFrame, metrics: list[str], title: bool = True):
    """A histogram of each metric over the finished runs; ``title``: the counts above."""
    plt = pyplot()

    ok = table[table["status"] == STATUS_OK]
    n = max(1, len(metrics))
    cols = min(3, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, m in zip(axes.flat, metrics):
        v = ok[m].to_numpy(float)
        v = v[np.isfinite(v)]
        ax.hist(v, bins=min(40, max(5, int(np.sqrt(v.size)))), color=CYCLE[0])
        ax.set_xlabel(m)
        ax.set_ylabel("runs")
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    if title:
        fig.suptitle(f"{len(ok)} finished runs, {int(table['diverged'].sum())} diverged")
    fig.tight_layout()
    return fig


def versus(table: pd.DataFrame, spec: SweepSpec, field: str, metrics: list[str]):
    """Each metric against one numeric varied field, one colour per categorical value;
    diverged runs marked with a black x at the top of each panel (colours:
    :data:`smcspo.analysis.plots.CYCLE`, safe for colour-blind readers)."""
    plt = pyplot()

    cats = [c for c in categorical_fields(spec) if c != field]
    groups = list(table.groupby(cats[0], sort=False)) if cats else [(None, table)]
    n = max(1, len(metrics))
    fig, axes = plt.subplots(n, 1, figsize=(6.4, 2.6 * n), squeeze=False, sharex=True)
    for ax, m in zip(axes[:, 0], metrics):
        top = np.nanmax(table.loc[table["status"] == STATUS_OK, m].to_numpy(float), initial=0.0)
        for i, (val, g) in enumerate(groups):
            ok = g[g["status"] == STATUS_OK]
            label = None if val is None else f"{cats[0]} = {val}"
            ax.plot(ok[field], ok[m], ".", ms=4, color=CYCLE[i % len(CYCLE)], label=label,
                    alpha=0.7)
            div = g[g["diverged"]]
            if len(div):
                ax.plot(div[field], np.full(len(div), top), "x", color=OKABE_ITO["black"], ms=5,
                        label="diverged" if i == 0 else None)
        ax.set_ylabel(m, fontsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel(field)
    fig.tight_layout()
    return fig


def write_report(table: pd.DataFrame, spec: SweepSpec, out: Path,
                 stats: Mapping[str, Any] | None = None, figures: bool = True,
                 figure_format: str = "png", titles: bool = True) -> list[Path]:
    """Write ``summary.json`` and ``figures/histograms.<fmt>``, ``figures/vs_<field>.<fmt>``
    (``fmt``: ``figure_format``, :data:`smcspo.analysis.plots.FORMATS`; ``titles``: the
    histograms' title of counts)."""
    out = Path(out)
    check_format(figure_format)
    written = [write_json(out / "summary.json", summarize_sweep(table, spec, stats))]
    if not figures or not len(table):
        return written
    metrics = figure_metrics(table)
    if not metrics:
        return written
    written.append(write_figure(out / "figures" / f"histograms.{figure_format}",
                                histograms(table, metrics, title=titles)))
    for field in spec.vary:
        if pd.api.types.is_numeric_dtype(table[field]) and not pd.api.types.is_bool_dtype(table[field]):
            name = field.replace("/", "_")
            written.append(write_figure(out / "figures" / f"vs_{name}.{figure_format}",
                                        versus(table, spec, field, metrics)))
    return written
