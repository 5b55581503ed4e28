"""Figures in the paper's style: degrees over seconds, master blue and slave red."""

from __future__ import annotations

import numpy as np

from smcspo.paper import JOINTS
from smcspo.units import DEG

MASTER = "tab:blue"
SLAVE = "tab:red"
TRUE = "black"
LABELS = {"base": "base", "link2": "2nd link", "end_effector": "end effector"}
KINDS = ("trajectories", "error", "torques", "perturbation")


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend (unless one is chosen)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def active_joints(result) -> list[str]:
    """Joints that move or meet an external torque (all three if none does)."""
    out = []
    for j in JOINTS:
        th = result.signal("theta_m", j)
        if (th.size and np.ptp(th) > 1e-6) or np.any(result.signal("tau_e", j) != 0.0):
            out.append(j)
    return out or list(JOINTS)


def figure(result, kind: str, joints=None):
    """One figure of ``kind`` (see :data:`KINDS`), a row of axes per joint."""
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
            ax.plot(t, result.signal("theta_m", j) / DEG, color=MASTER, label="master")
            ax.plot(t, result.signal("theta_s", j) / DEG, color=SLAVE, ls="--", label="slave")
            ax.set_ylabel(f"{name} [deg]")
        elif kind == "error":
            ax.plot(t, result.signal("error", j) / DEG, color=SLAVE)
            ax.set_ylabel(f"{name} error [deg]")
        elif kind == "torques":
            ax.plot(t, result.signal("tau_e", j), color=TRUE, label=r"$\tau_e$ (true)")
            ax.plot(t, result.signal("tau_e_hat", j), color=SLAVE, ls="--", label=r"$\hat\tau_e$")
            ax.plot(t, result.signal("tau_h", j), color="0.6", label=r"$\tau_h$ (true)")
            ax.plot(t, result.signal("tau_h_hat", j), color=MASTER, ls="--", label=r"$\hat\tau_h$")
            ax.set_ylabel(f"{name} [N m]")
        else:
            ax.plot(t, result.signal("perturbation_m", j), color=MASTER, label=r"master $J_m\hat\psi_m$")
            ax.plot(t, result.signal("perturbation_s", j), color=SLAVE, label=r"slave $J_s\hat\psi_s$")
            ax.set_ylabel(f"{name} [N m]")
        ax.grid(True, alpha=0.3)
        if kind != "error":
            ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"{result.scenario.name}: {kind}", fontsize=10)
    fig.tight_layout()
    return fig
