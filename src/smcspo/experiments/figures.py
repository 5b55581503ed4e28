"""The figures of the reproduction report: the paper's Figs. 10-23 redrawn from the runs.

Trajectories and errors are :func:`smcspo.analysis.plots.figure` with the paper's
caption as title; the perturbation figures (one side, with the true torque beside the
estimate), the normalised perturbations (eq. 49-50), the PID comparison and the combined
run are drawn here in the same style (master blue, slave red, degrees over seconds).
"""

from __future__ import annotations

from typing import Any

from smcspo.analysis.plots import LABELS, MASTER, SLAVE, TRUE, figure, pyplot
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


def fig_trajectories(r, joint: str, title: str):
    """Master and slave angle of one joint [deg] (:func:`smcspo.analysis.plots.figure`)."""
    fig = figure(r, "trajectories", [joint])
    fig.suptitle(title, fontsize=10)
    return fig


def fig_error(r, joint: str, title: str):
    """The master-slave error of one joint [deg] (:func:`smcspo.analysis.plots.figure`)."""
    fig = figure(r, "error", [joint])
    fig.suptitle(title, fontsize=10)
    return fig


def _axes(title: str, ylabel: str, figsize=(7.0, 3.2)):
    """One titled axes over time [s], gridded."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=figsize)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def fig_perturbation(r, joint: str, side: str, title: str):
    """The estimated perturbation ``J psihat`` [N m] of the master (``side = "m"``, with the
    true operator torque) or the slave (``"s"``, with the true ``-tau_e``, eq. 36-37)."""
    fig, ax = _axes(title, "estimated perturbation [N m]")
    if side == "m":
        ax.plot(r.time, r.signal("perturbation_m", joint), color=MASTER,
                label=r"master $J_m\hat\psi_m$")
        ax.plot(r.time, r.signal("tau_h", joint), color="0.5", lw=0.8, ls=":",
                label=r"true operator torque $\tau_h$")
    else:
        ax.plot(r.time, r.signal("perturbation_s", joint), color=SLAVE,
                label=r"slave $J_s\hat\psi_s = -\hat\tau_e$")
        ax.plot(r.time, -r.signal("tau_e", joint), color=TRUE, lw=0.9, ls="--",
                label=r"true $-\tau_e$ (contact)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def fig_normalised(r, joint: str, title: str):
    """Master and slave perturbation normalised by eq. 49 and eq. 50."""
    fig, ax = _axes(title, "normalised perturbation")
    ax.plot(r.time, normalise_master(r.signal("perturbation_m", joint)), color=MASTER,
            label="master (eq. 49)")
    ax.plot(r.time, normalise_slave(r.signal("perturbation_s", joint)), color=SLAVE,
            label="slave (eq. 50)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def fig_pid(runs):
    """Fig. 10: the master-slave error of PID and SMCSPO, one axes per free-motion run."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.0), sharex=False)
    for ax, (joint, key) in zip(axes, FREE_MOTION.items()):
        s, p = runs[key], runs[f"pid_{key}"]
        ax.plot(p.time, p.signal("error", joint) / DEG, color="tab:green", label="PID")
        ax.plot(s.time, s.signal("error", joint) / DEG, color=SLAVE, label="SMCSPO")
        ax.set_ylabel(f"{LABELS[joint]} error [deg]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(FIGURES["fig10"], fontsize=10)
    fig.tight_layout()
    return fig


def fig_combined(r):
    """Fig. 23: master and slave angles of all three joints in the combined run."""
    fig, ax = _axes(FIGURES["fig23"], "angle [deg]", figsize=(8.0, 3.6))
    styles = {"end_effector": (MASTER, SLAVE, "-", "--"),
              "link2": ("0.5", "hotpink", "-", ":"),
              "base": ("tab:olive", "tab:cyan", "-", "-.")}
    for joint, (cm, cs, lm, ls) in styles.items():
        ax.plot(r.time, r.signal("theta_m", joint) / DEG, color=cm, ls=lm,
                label=f"master {LABELS[joint]}")
        ax.plot(r.time, r.signal("theta_s", joint) / DEG, color=cs, ls=ls,
                label=f"slave {LABELS[joint]}")
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    fig.tight_layout()
    return fig


def make_figures(runs) -> dict[str, Any]:
    """All paper figures, by file stem."""
    e1, e2, e3, e4, e5, e6 = (runs[f"exp{i}"] for i in range(1, 7))
    ee, l2 = "end_effector", "link2"
    return {
        "fig10": fig_pid(runs),
        "fig11": fig_trajectories(e1, ee, FIGURES["fig11"]),
        "fig12": fig_error(e1, ee, FIGURES["fig12"]),
        "fig13": fig_perturbation(e2, ee, "m", FIGURES["fig13"]),
        "fig14": fig_perturbation(e2, ee, "s", FIGURES["fig14"]),
        "fig15": fig_normalised(e2, ee, FIGURES["fig15"]),
        "fig16": fig_trajectories(e3, l2, FIGURES["fig16"]),
        "fig17": fig_error(e3, l2, FIGURES["fig17"]),
        "fig18": fig_perturbation(e4, l2, "m", FIGURES["fig18"]),
        "fig19": fig_perturbation(e4, l2, "s", FIGURES["fig19"]),
        "fig20": fig_normalised(e4, l2, FIGURES["fig20"]),
        "fig21": fig_trajectories(e5, "base", FIGURES["fig21"]),
        "fig22": fig_error(e5, "base", FIGURES["fig22"]),
        "fig23": fig_combined(e6),
    }
