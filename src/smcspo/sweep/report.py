"""A sweep's ``summary.json`` and figures, from its table of runs.

Distributions are over the runs that finished (``status == "ok"``); diverged runs are
counted in ``diverged_fraction`` (their metrics, over the periods before divergence,
stay in the table but not in the distributions). Every metric is a magnitude, so the
worst case is the largest value.
"""

from __future__ import annotations

import itertools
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


def categorical_fields(spec: SweepSpec, table: pd.DataFrame | None = None) -> list[str]:
    """Grid fields whose values are not numbers (e.g. ``controller.kind``, a bool), with
    at most :data:`MAX_GROUPS` values. ``table`` is accepted for symmetry with the
    callers that hold one; the fields come from the spec alone."""
    return [k for k, v in spec.vary.items() if isinstance(v, Grid) and len(v.values) <= MAX_GROUPS
            and not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v.values)]


def numeric_fields(spec: SweepSpec) -> list[str]:
    """Varied fields whose values are numbers (random fields, numeric grid axes)."""
    return [k for k in spec.vary if k not in categorical_fields(spec)
            and (not isinstance(spec.vary[k], Grid)
                 or all(isinstance(x, (int, float)) and not isinstance(x, bool)
                        for x in spec.vary[k].values))]


def breakdown(table: pd.DataFrame, spec: SweepSpec, field: str) -> list[dict[str, Any]]:
    """Per value of a categorical ``field``: the counts of :func:`summarize_sweep` and the
    worst (largest) value of each figure metric over the finished runs (``worst``)."""
    metrics = [m for m in figure_metrics(table) if m.endswith("max_abs_error_deg")]
    out = []
    for val, g in table.groupby(field, sort=False):
        ok = g[g["status"] == STATUS_OK]
        worst = {}
        for m in metrics:
            v = ok[m].to_numpy(float)
            if np.isfinite(v).any():
                worst[m] = float(np.nanmax(v))
        out.append({"value": val, **_counts(g), "worst": worst})
    return out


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


def _groups(table: pd.DataFrame, field: str | None) -> list[tuple[Any, pd.DataFrame]]:
    return list(table.groupby(field, sort=False)) if field else [(None, table)]


def histograms(table: pd.DataFrame, metrics: list[str], by: str | None = None,
               title: bool = True):
    """A histogram of each metric over the finished runs; with ``by`` (a categorical
    field), one outlined histogram per value on shared bins, each labelled with its
    finished and diverged counts; ``title``: the counts above."""
    plt = pyplot()

    ok = table[table["status"] == STATUS_OK]
    n = max(1, len(metrics))
    cols = min(3, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    groups = _groups(table, by)
    for ax, m in zip(axes.flat, metrics):
        v = ok[m].to_numpy(float)
        v = v[np.isfinite(v)]
        bins = np.histogram_bin_edges(v, bins=min(40, max(5, int(np.sqrt(max(v.size, 1))))))
        for i, (val, g) in enumerate(groups):
            gv = g.loc[g["status"] == STATUS_OK, m].to_numpy(float)
            gv = gv[np.isfinite(gv)]
            label = None if val is None else (f"{by} = {val}: {gv.size} ok, "
                                              f"{int(g['diverged'].sum())} diverged")
            if val is None:
                ax.hist(gv, bins=bins, color=CYCLE[0])
            else:
                ax.hist(gv, bins=bins, histtype="step", lw=1.5, color=CYCLE[i % len(CYCLE)], label=label)
        ax.set_xlabel(m)
        ax.set_ylabel("runs")
        if by:
            ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    if title:
        fig.suptitle(f"{len(ok)} finished runs, {int(table['diverged'].sum())} diverged"
                     + (f", by {by}" if by else ""))
    fig.tight_layout()
    return fig


def versus(table: pd.DataFrame, spec: SweepSpec, field: str, metrics: list[str]):
    """Each metric against one numeric varied field, one colour per categorical value.
    A diverged run has no value of the metric: it is drawn as a tick on the field's axis
    at its value (a rug below the points, in the group's colour, marked ``|``), not as a
    point at some height (colours: :data:`smcspo.analysis.plots.CYCLE`, safe for
    colour-blind readers)."""
    plt = pyplot()

    cats = [c for c in categorical_fields(spec) if c != field]
    groups = _groups(table, cats[0] if cats else None)
    n = max(1, len(metrics))
    fig, axes = plt.subplots(n, 1, figsize=(6.4, 2.6 * n), squeeze=False, sharex=True)
    for ax, m in zip(axes[:, 0], metrics):
        for i, (val, g) in enumerate(groups):
            ok = g[g["status"] == STATUS_OK]
            label = None if val is None else f"{cats[0]} = {val}"
            ax.plot(ok[field], ok[m], ".", ms=4, color=CYCLE[i % len(CYCLE)], label=label,
                    alpha=0.7)
            div = g[g["diverged"]]
            if len(div):
                # y in axes coordinates: the rug sits under the data, whatever its scale
                ax.plot(div[field], np.full(len(div), 0.03 + 0.05 * i), "|", ms=9, mew=1.5,
                        color=CYCLE[i % len(CYCLE)] if val is not None else OKABE_ITO["vermillion"],
                        transform=ax.get_xaxis_transform(),
                        label=f"diverged{'' if val is None else f' ({val})'}: {len(div)} runs, no value")
        ax.set_ylabel(m, fontsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    axes[-1, 0].set_xlabel(field)
    fig.tight_layout()
    return fig


#: Bins of a random (continuous) field in a heatmap.
HEATMAP_BINS = 8


def _cells(table: pd.DataFrame, spec: SweepSpec, field: str) -> tuple[np.ndarray, list[str]]:
    """Each run's cell index along ``field`` and the cells' labels: a grid axis's values,
    or :data:`HEATMAP_BINS` equal-count bins of a random field."""
    v = table[field].to_numpy(float)
    if isinstance(spec.vary[field], Grid):
        vals = sorted(set(float(x) for x in spec.vary[field].values))
        return np.searchsorted(vals, v), [f"{x:g}" for x in vals]
    edges = np.unique(np.quantile(v, np.linspace(0, 1, HEATMAP_BINS + 1)))
    idx = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, len(edges) - 2)
    return idx, [f"{0.5 * (a + b):.3g}" for a, b in zip(edges[:-1], edges[1:])]


def heatmap(table: pd.DataFrame, spec: SweepSpec, x: str, y: str, metric: str | None):
    """Two varied fields against each other, one row of panels per value of the first
    categorical field: the share of runs in each cell that diverged or were thrown onto
    an end stop (the stability region; a loop bounded by the end stops is no stable
    loop) and the worst ``metric`` over the cell's finished runs; a cell in which every
    run diverged has no value and is hatched, marked "div"."""
    plt = pyplot()

    cats = categorical_fields(spec)
    groups = _groups(table, cats[0] if cats else None)
    ix, xl = _cells(table, spec, x)
    iy, yl = _cells(table, spec, y)
    cols = 2 if metric else 1
    fig, axes = plt.subplots(len(groups), cols, figsize=(4.6 * cols, 3.6 * len(groups)),
                             squeeze=False)
    for r, (val, g) in enumerate(groups):
        gi = table.index.get_indexer(g.index)
        n = np.zeros((len(yl), len(xl)))
        nd = np.zeros_like(n)
        worst = np.full_like(n, np.nan)
        ok = (g["status"] == STATUS_OK).to_numpy()
        stops = [c for c in g.columns if c.endswith("end_stop_s") and not c.endswith("first_end_stop_s")]
        div = g["diverged"].to_numpy(bool) | (g[stops].fillna(0.0).to_numpy(float) > 0).any(axis=1)
        vals = g[metric].to_numpy(float) if metric else None
        for k, j in enumerate(gi):
            a, b = iy[j], ix[j]
            n[a, b] += 1
            nd[a, b] += div[k]
            if metric and ok[k] and np.isfinite(vals[k]):
                worst[a, b] = vals[k] if np.isnan(worst[a, b]) else max(worst[a, b], vals[k])
        frac = np.where(n > 0, nd / np.maximum(n, 1), np.nan)
        title = "" if val is None else f"{cats[0]} = {val}: "
        ax = axes[r, 0]
        im = ax.imshow(frac, origin="lower", cmap="Reds", vmin=0, vmax=1, aspect="auto")
        fig.colorbar(im, ax=ax, label="share diverged or in an end stop")
        ax.set_title(f"{title}stability region", fontsize=8)
        if metric:
            ax2 = axes[r, 1]
            im2 = ax2.imshow(worst, origin="lower", cmap="viridis", aspect="auto")
            fig.colorbar(im2, ax=ax2, label=f"worst {metric}")
            for a, b in zip(*np.nonzero((n > 0) & np.isnan(worst))):
                ax2.add_patch(plt.Rectangle((b - 0.5, a - 0.5), 1, 1, fill=False, hatch="xx",
                                            color="red", lw=0))
                ax2.text(b, a, "div", ha="center", va="center", fontsize=6, color="red")
            ax2.set_title(f"{title}worst {metric} (finished runs)", fontsize=8)
        for axx in axes[r, :]:
            axx.set_xticks(range(len(xl)), xl, fontsize=6, rotation=45)
            axx.set_yticks(range(len(yl)), yl, fontsize=6)
            axx.set_xlabel(x, fontsize=8)
            axx.set_ylabel(y, fontsize=8)
    fig.tight_layout()
    return fig


def write_report(table: pd.DataFrame, spec: SweepSpec, out: Path,
                 stats: Mapping[str, Any] | None = None, figures: bool = True,
                 figure_format: str = "png", titles: bool = True) -> list[Path]:
    """Write ``summary.json`` and the figures (``fmt``: ``figure_format``,
    :data:`smcspo.analysis.plots.FORMATS`; ``titles``: the histograms' title of counts):
    ``figures/histograms.<fmt>``, ``histograms_by_<field>.<fmt>`` per categorical field,
    ``vs_<field>.<fmt>`` per numeric varied field and ``heatmap_<x>__<y>.<fmt>`` per pair
    of them (:func:`heatmap`)."""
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
    for field in categorical_fields(spec):
        written.append(write_figure(out / "figures" / f"histograms_by_{_slug(field)}.{figure_format}",
                                    histograms(table, metrics, by=field, title=titles)))
    numeric = [f for f in numeric_fields(spec) if pd.api.types.is_numeric_dtype(table[f])
               and not pd.api.types.is_bool_dtype(table[f])]
    for field in numeric:
        written.append(write_figure(out / "figures" / f"vs_{_slug(field)}.{figure_format}",
                                    versus(table, spec, field, metrics)))
    error = next((m for m in metrics if m.endswith("max_abs_error_deg")), None)
    for x, y in itertools.islice(itertools.combinations(numeric, 2), MAX_HEATMAPS):
        written.append(write_figure(out / "figures" / f"heatmap_{_slug(x)}__{_slug(y)}.{figure_format}",
                                    heatmap(table, spec, x, y, error)))
    return written


#: Pairs of varied fields drawn as heatmaps (the first ones, in file order).
MAX_HEATMAPS = 6


def _slug(field: str) -> str:
    return field.replace("/", "_")
