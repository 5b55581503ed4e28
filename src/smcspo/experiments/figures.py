"""The figures of the reproduction report: the paper's Figs. 10-23 redrawn from the runs.

Trajectories and errors are :func:`smcspo.analysis.plots.figure` with the paper's
caption as title; the perturbation figures (one side, with the true torque beside the
estimate), the normalised perturbations (eq. 49-50), the PID comparison and the combined
run are drawn here in the same style (master blue, slave red, degrees over seconds, the
colour-blind-safe palette and least spans of :mod:`smcspo.analysis.plots`). With
``titles=False`` the figures have no title: the report gives each its caption.
"""

from __future__ import annotations

from typing import Any

from smcspo.analysis.plots import (
    LABELS, MASTER, MIN_SPAN, OKABE_ITO, PID, SLAVE, TRUE, TRUE_H, figure, finish, min_span,
    pyplot,
)
from smcspo.analysis.summary import normalise_master, normalise_slave
from smcspo.experiments.plan import FREE_MOTION
from smcspo.paper import FIGURE_CAPTIONS
from smcspo.units import DEG

__all__ = ["FIGURES", "make_figures"]

#: What the reproduction's figures show beyond the paper's caption.
_CAPTION_ADDITIONS = {
    10: " (master-slave error, same motion and plant)",
    14: " (with the true reaction torque)",
    19: " (with the true reaction torque)",
}
#: Figures: file stem -> caption (the paper's, :data:`smcspo.paper.FIGURE_CAPTIONS`).
FIGURES = {f"fig{n}": cap + _CAPTION_ADDITIONS.get(n, "") for n, cap in FIGURE_CAPTIONS.items()}


def fig_trajectories(r, joint: str, title: str | None):
    """Master and slave angle of one joint [deg] (:func:`smcspo.analysis.plots.figure`)."""
    return figure(r, "trajectories", [joint], title=title or False)


def fig_error(r, joint: str, title: str | None):
    """The master-slave error of one joint [deg] (:func:`smcspo.analysis.plots.figure`)."""
    return figure(r, "error", [joint], title=title or False)


def _axes(title: str | None, ylabel: str, figsize=(7.0, 3.2)):
    """One axes over time [s], gridded, titled unless ``title`` is None."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=figsize)
    if title:
        ax.set_title(title, fontsize=10)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def fig_perturbation(r, joint: str, side: str, title: str | None):
    """The estimated perturbation ``J psihat`` [N m] of the master (``side = "m"``, with the
    true operator torque) or the slave (``"s"``, with the true ``-tau_e``, eq. 36-37)."""
    fig, ax = _axes(title, "estimated perturbation [N m]")
    if side == "m":
        ax.plot(r.time, r.signal("perturbation_m", joint), color=MASTER,
                label=r"master $J_m\hat\psi_m$")
        ax.plot(r.time, r.signal("tau_h", joint), color=TRUE_H, lw=0.8, ls=":",
                label=r"true operator torque $\tau_h$")
    else:
        ax.plot(r.time, r.signal("perturbation_s", joint), color=SLAVE,
                label=r"slave $J_s\hat\psi_s = -\hat\tau_e$")
        ax.plot(r.time, -r.signal("tau_e", joint), color=TRUE, lw=0.9, ls="--",
                label=r"true $-\tau_e$ (contact)")
    ax.legend(loc="best", fontsize=8)
    min_span(ax, MIN_SPAN["torque"])
    return finish(fig, None)


def fig_normalised(r, joint: str, title: str | None):
    """Master and slave perturbation normalised by eq. 49 and eq. 50."""
    fig, ax = _axes(title, "normalised perturbation")
    ax.plot(r.time, normalise_master(r.signal("perturbation_m", joint)), color=MASTER,
            label="master (eq. 49)")
    ax.plot(r.time, normalise_slave(r.signal("perturbation_s", joint)), color=SLAVE, ls="--",
            label="slave (eq. 50)")
    ax.legend(loc="best", fontsize=8)
    min_span(ax, MIN_SPAN["normalised"])
    return finish(fig, None)


def fig_pid(runs, title: str | None = FIGURES["fig10"]):
    """Fig. 10: the master-slave error of PID and SMCSPO, one axes per free-motion run."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.0), sharex=False)
    for ax, (joint, key) in zip(axes, FREE_MOTION.items()):
        s, p = runs[key], runs[f"pid_{key}"]
        ax.plot(p.time, p.signal("error", joint) / DEG, color=PID, label="PID")
        ax.plot(s.time, s.signal("error", joint) / DEG, color=SLAVE, ls="--", label="SMCSPO")
        ax.set_ylabel(f"{LABELS[joint]} error [deg]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        min_span(ax, MIN_SPAN["error"])
    axes[-1].set_xlabel("time [s]")
    return finish(fig, title)


def fig_combined(r, title: str | None = FIGURES["fig23"]):
    """Fig. 23: master and slave angles of all three joints in the combined run."""
    fig, ax = _axes(title, "angle [deg]", figsize=(8.0, 3.6))
    o = OKABE_ITO
    styles = {"end_effector": (MASTER, SLAVE, "-", "--"),
              "link2": (o["sky_blue"], o["orange"], "-", ":"),
              "base": (o["bluish_green"], o["reddish_purple"], "-", "-.")}
    for joint, (cm, cs, lm, ls) in styles.items():
        ax.plot(r.time, r.signal("theta_m", joint) / DEG, color=cm, ls=lm,
                label=f"master {LABELS[joint]}")
        ax.plot(r.time, r.signal("theta_s", joint) / DEG, color=cs, ls=ls,
                label=f"slave {LABELS[joint]}")
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    min_span(ax, MIN_SPAN["angle"])
    return finish(fig, None)


def make_figures(runs, titles: bool = True) -> dict[str, Any]:
    """All paper figures, by file stem; ``titles=False``: without their captions as
    titles (the report gives them)."""
    e1, e2, e3, e4, e5, e6 = (runs[f"exp{i}"] for i in range(1, 7))
    ee, l2 = "end_effector", "link2"
    cap = FIGURES if titles else dict.fromkeys(FIGURES)
    return {
        "fig10": fig_pid(runs, cap["fig10"]),
        "fig11": fig_trajectories(e1, ee, cap["fig11"]),
        "fig12": fig_error(e1, ee, cap["fig12"]),
        "fig13": fig_perturbation(e2, ee, "m", cap["fig13"]),
        "fig14": fig_perturbation(e2, ee, "s", cap["fig14"]),
        "fig15": fig_normalised(e2, ee, cap["fig15"]),
        "fig16": fig_trajectories(e3, l2, cap["fig16"]),
        "fig17": fig_error(e3, l2, cap["fig17"]),
        "fig18": fig_perturbation(e4, l2, "m", cap["fig18"]),
        "fig19": fig_perturbation(e4, l2, "s", cap["fig19"]),
        "fig20": fig_normalised(e4, l2, cap["fig20"]),
        "fig21": fig_trajectories(e5, "base", cap["fig21"]),
        "fig22": fig_error(e5, "base", cap["fig22"]),
        "fig23": fig_combined(e6, cap["fig23"]),
    }
