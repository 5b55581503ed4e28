"""Figures in the paper's style: degrees over seconds, master blue and slave red.

Colours are Okabe and Ito's palette, told apart by readers with any of the common colour
vision deficiencies (and lines differ in style as well); an axes whose data span less
than its quantity's :data:`MIN_SPAN` is drawn over that span, so that an idle joint shows
a flat line, not its noise autoscaled to full height.

A long run's lines are drawn through :func:`envelope`, the points that a line drawn at
the figure's resolution passes through (M4: first, last, least and greatest of each
pixel column): the same picture from a fraction of the points, which makes drawing,
the legend's placement and saving the figure cheaper (docs/performance.md, "Cold start").

References
----------
M. Okabe and K. Ito, "Color Universal Design (CUD): how to make figures and
presentations that are friendly to colorblind people", 2002 (the palette's hex values).

U. Jugel, Z. Jerzak, G. Hackenbroich and V. Markl, "M4: a visualization-oriented time
series data aggregation", Proc. VLDB Endowment 7(10), 2014 (:func:`envelope`).
"""

from __future__ import annotations

import numpy as np

from smcspo.paper import JOINTS
from smcspo.units import DEG

#: Okabe-Ito palette: name -> hex.
OKABE_ITO = {"black": "#000000", "orange": "#E69F00", "sky_blue": "#56B4E9",
             "bluish_green": "#009E73", "yellow": "#F0E442", "blue": "#0072B2",
             "vermillion": "#D55E00", "reddish_purple": "#CC79A7", "grey": "#999999"}
MASTER = OKABE_ITO["blue"]
SLAVE = OKABE_ITO["vermillion"]
TRUE = OKABE_ITO["black"]
#: the true operator torque, drawn beside its estimate
TRUE_H = OKABE_ITO["grey"]
#: the PID baseline (Fig. 10)
PID = OKABE_ITO["bluish_green"]
#: the order in which further series take colours (sweeps' groups)
CYCLE = tuple(OKABE_ITO[k] for k in ("blue", "vermillion", "bluish_green", "orange",
                                     "reddish_purple", "sky_blue", "yellow", "black"))
LABELS = {"base": "base", "link2": "2nd link", "end_effector": "end effector"}
KINDS = ("trajectories", "error", "torques", "perturbation")
#: Figure file formats (``--format``): raster PNG, vector SVG and PDF.
FORMATS = ("png", "svg", "pdf")
#: Least span of a y axis by quantity, in the plotted unit: angles [deg], master-slave
#: errors [deg], torques [N m], normalised perturbations [-].
MIN_SPAN = {"angle": 1.0, "error": 0.05, "torque": 1.0, "normalised": 0.2}


#: Columns per inch of figure width that :func:`envelope` keeps a line's extremes in:
#: twice the 120 dpi the figures are saved at (:func:`smcspo.io.write_figure`), so that a
#: pixel column of the saved figure spans at least two of them.
COLUMNS_PER_INCH = 240


def envelope(x: np.ndarray, y: np.ndarray, columns: int) -> np.ndarray:
    """Indices of the points of the line ``(x, y)`` that draw it over ``columns`` columns
    of equal width in x: in each column its first and last point and the first points of
    its least and its greatest ``y``, in order (M4, Jugel et al. 2014). The line through
    them has, in every column, the same extremes as the whole line, and joins the
    neighbouring columns at the same points; so it draws the same picture at that
    resolution, from at most ``4 columns`` points.

    ``x`` is non-decreasing (time). A line of at most ``4 columns`` points, or with a
    non-finite value (a diverged run's last rows), or a decreasing or constant ``x``, is
    kept whole: ``arange(len(x))``.
    """
    n = len(x)
    every = np.arange(n)
    if n <= 4 * columns or columns < 1:
        return every
    span = x[-1] - x[0]
    if not (span > 0 and np.isfinite(span) and np.isfinite(y).all()) or np.any(np.diff(x) < 0):
        return every
    col = np.minimum(((x - x[0]) * (columns / span)).astype(np.intp), columns - 1)
    starts = np.flatnonzero(np.r_[True, col[1:] != col[:-1]])
    ends = np.r_[starts[1:], n] - 1
    seg = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, n]))

    def first(where: np.ndarray) -> np.ndarray:  # the first index of each column in where
        idx = np.flatnonzero(where)
        s = seg[idx]
        return idx[np.r_[True, s[1:] != s[:-1]]]

    lo = first(y == np.minimum.reduceat(y, starts)[seg])
    hi = first(y == np.maximum.reduceat(y, starts)[seg])
    return np.unique(np.concatenate((starts, ends, lo, hi)))


def plot_line(ax, x, y, **kwargs):
    """``ax.plot(x, y, **kwargs)`` of the points of :func:`envelope` at the figure's
    width times :data:`COLUMNS_PER_INCH` columns."""
    x, y = np.asarray(x), np.asarray(y)
    keep = envelope(x, y, int(ax.figure.get_figwidth() * COLUMNS_PER_INCH))
    return ax.plot(x[keep], y[keep], **kwargs)


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend (unless one is chosen)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def min_span(ax, span: float) -> None:
    """Widen ``ax``'s y range to at least ``span``, about the middle of its data, so that
    a nearly constant signal is drawn flat rather than as autoscaled noise."""
    lo, hi = ax.dataLim.intervaly
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi - lo >= span:
        return
    mid = 0.5 * (lo + hi)
    ax.set_ylim(mid - 0.5 * span, mid + 0.5 * span)


def finish(fig, title: str | None):
    """Set the figure's title (none when ``title`` is None or empty: the caption is then
    in the report) and lay it out; returns ``fig``.

    The layout is done once, here: ``tight_layout`` leaves a placeholder layout engine
    behind, for which ``savefig`` draws the whole figure once more before drawing it
    into the file; removing it keeps the layout and saves that draw (the file is the
    same)."""
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.set_layout_engine(None)
    return fig


def check_format(fmt: str) -> str:
    """``fmt`` if it is one of :data:`FORMATS`, else a :class:`smcspo.errors.SmcspoError`."""
    if fmt not in FORMATS:
        from smcspo.errors import SmcspoError

        raise SmcspoError(f"figure format {fmt!r}: expected one of {', '.join(FORMATS)}")
    return fmt


def add_figure_options(parser) -> None:
    """``--format`` and ``--no-titles``, the figure options of every command that draws."""
    parser.add_argument("--format", dest="figure_format", default="png", choices=FORMATS,
                        help="figure file format: png (default), or vector svg or pdf")
    parser.add_argument("--no-titles", dest="titles", action="store_false",
                        help="figures without a title (for a paper: the caption goes below "
                             "the figure, as in the report)")


def active_joints(result) -> list[str]:
    """Joints that move or meet an external torque (all three if none does)."""
    out = []
    for j in JOINTS:
        th = result.signal("theta_m", j)
        if (th.size and np.ptp(th) > 1e-6) or np.any(result.signal("tau_e", j) != 0.0):
            out.append(j)
    return out or list(JOINTS)


def figure(result, kind: str, joints=None, title: bool | str = True):
    """One figure of ``kind`` (see :data:`KINDS`), a row of axes per joint; ``title``:
    True for ``"<scenario>: <kind>"``, a string for that title, False for none."""
    if kind not in KINDS:
        raise ValueError(f"unknown figure kind {kind!r}; allowed: {', '.join(KINDS)}")
    plt = pyplot()
    joints = list(joints or active_joints(result))
    fig, axes = plt.subplots(len(joints), 1, figsize=(7.0, 2.6 * len(joints)), sharex=True,
                             squeeze=False)
    t = result.time
    for ax, j in zip(axes[:, 0], joints):
        name = LABELS[j]
        if kind == "trajectories":
            plot_line(ax, t, result.signal("theta_m", j) / DEG, color=MASTER, label="master")
            plot_line(ax, t, result.signal("theta_s", j) / DEG, color=SLAVE, ls="--", label="slave")
            ax.set_ylabel(f"{name} [deg]")
            min_span(ax, MIN_SPAN["angle"])
        elif kind == "error":
            plot_line(ax, t, result.signal("error", j) / DEG, color=SLAVE)
            ax.set_ylabel(f"{name} error [deg]")
            min_span(ax, MIN_SPAN["error"])
        elif kind == "torques":
            plot_line(ax, t, result.signal("tau_e", j), color=TRUE, label=r"$\tau_e$ (true)")
            plot_line(ax, t, result.signal("tau_e_hat", j), color=SLAVE, ls="--", label=r"$\hat\tau_e$")
            plot_line(ax, t, result.signal("tau_h", j), color=TRUE_H, label=r"$\tau_h$ (true)")
            plot_line(ax, t, result.signal("tau_h_hat", j), color=MASTER, ls="--", label=r"$\hat\tau_h$")
            ax.set_ylabel(f"{name} [N m]")
            min_span(ax, MIN_SPAN["torque"])
        else:
            plot_line(ax, t, result.signal("perturbation_m", j), color=MASTER, label=r"master $J_m\hat\psi_m$")
            plot_line(ax, t, result.signal("perturbation_s", j), color=SLAVE, ls="--",
                    label=r"slave $J_s\hat\psi_s$")
            ax.set_ylabel(f"{name} [N m]")
            min_span(ax, MIN_SPAN["torque"])
        ax.grid(True, alpha=0.3)
        if kind != "error":
            ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    if title is True:
        title = f"{result.scenario.name}: {kind}"
    return finish(fig, title or None)


#: Relative drawing cost of each kind (measured, docs/performance.md "Cold start"), to
#: share the figures out evenly between :class:`FigurePool`'s processes.
_COST = {"torques": 4, "perturbation": 3, "trajectories": 2, "error": 2}


def write_figures(result, folder, *, kinds=KINDS, figure_format: str = "png",
                  titles: bool = True, pool: "FigurePool | None" = None) -> list:
    """Draw and save ``result``'s figures of ``kinds`` as ``folder/<kind>.<figure_format>``
    (``titles``: with a title); returns the paths. With a started ``pool``, its
    processes draw them side by side; without one (or for what they fail to draw),
    this process does."""
    from pathlib import Path

    from smcspo.io import write_figure

    jobs = [(Path(folder) / f"{kind}.{check_format(figure_format)}", kind, titles) for kind in kinds]
    left = pool.draw(result, jobs) if pool is not None else jobs
    for path, kind, title in left:
        write_figure(path, figure(result, kind, title=title))
    return [path for path, _, _ in jobs]


class FigurePool:
    """Processes that draw a run's figures beside each other, started before the run.

    On a machine of several cores, the figures of ``smcspo simulate`` (Matplotlib's
    import and four figures, more than the rest of a short warm run) are drawn by up to
    ``workers`` processes forked before the run: each imports Matplotlib while the run
    goes on, then draws its share of the figures (:data:`_COST`) when it is sent the
    result (pickled through a pipe). The picture is the same as drawn in one process.

    It starts no more processes than the machine has idle cores (its core count less
    the load average of the last minute, rounded): on a busy machine the processes would
    only add their Matplotlib imports to the work (measured, docs/performance.md). Forked
    processes only (Linux): elsewhere, with no idle core, or with ``workers < 1``, the
    pool starts none and :func:`write_figures` draws in this process. A process that
    fails leaves its figures to the caller (:meth:`draw` returns them). Use as a
    context manager: leaving it stops the processes.
    """

    def __init__(self, workers: int = 2, idle: float | None = None):
        import os
        import sys

        self._procs: list = []
        if idle is None:
            idle = (os.cpu_count() or 1) - (os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0)
        n = min(workers, round(idle))
        if n < 1 or not sys.platform.startswith("linux"):
            return
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        for _ in range(n):
            parent, child = ctx.Pipe()
            # the child closes the parent's ends it inherits, so that it sees the end of
            # its pipe (and exits) if this process dies
            ends = [c for _, c in self._procs] + [parent]
            p = ctx.Process(target=_figure_worker, args=(child, ends), daemon=True)
            p.start()
            child.close()
            self._procs.append((p, parent))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def workers(self) -> int:
        return len(self._procs)

    def draw(self, result, jobs: list) -> list:
        """Have the processes draw ``jobs`` (``(path, kind, title)``) of ``result``;
        returns the jobs not drawn (all of them if the pool has no process)."""
        if not self._procs:
            return list(jobs)
        shares: list[list] = [[] for _ in self._procs]
        for job in sorted(jobs, key=lambda j: -_COST.get(j[1], 1)):
            min(shares, key=lambda s: sum(_COST.get(j[1], 1) for j in s)).append(job)
        sent = []
        for (p, conn), share in zip(self._procs, shares):
            try:
                conn.send((result, share) if share else None)
                sent.append((conn, share))
            except (OSError, EOFError, ValueError):
                sent.append((None, share))
        left = []
        for conn, share in sent:
            try:
                ok = conn is not None and (not share or conn.recv() == "ok")
            except (OSError, EOFError):
                ok = False
            if not ok:
                left.extend(share)
        self.close()
        return left

    def close(self) -> None:
        for p, conn in self._procs:
            try:
                conn.send(None)
            except (OSError, ValueError):
                pass
            conn.close()
        for p, _ in self._procs:
            p.join(timeout=5)
            if p.is_alive():
                p.kill()
                p.join()
        self._procs = []


def _figure_worker(conn, inherited=()) -> None:
    """:class:`FigurePool`'s process: import Matplotlib, then draw what is sent."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops it
    for end in inherited:
        end.close()
    try:
        pyplot()
        msg = conn.recv()
        if msg is None:
            return
        result, jobs = msg
        from smcspo.io import write_figure

        for path, kind, title in jobs:
            write_figure(path, figure(result, kind, title=title))
        conn.send("ok")
    except (EOFError, OSError, KeyboardInterrupt):
        pass
    except Exception as exc:  # noqa: BLE001  (the parent draws what is left, and says why)
        try:
            conn.send(f"{type(exc).__name__}: {exc}")
        except (OSError, ValueError):
            pass
