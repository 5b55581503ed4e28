"""``smcspo reproduce``: the paper's Section 6, Table 4 and Figures 10-23 in one command.

Pipeline, in order:

1. run the six experiments (built-in scenarios ``paper/*``, imperfections on);
2. run the PID baseline (Fig. 10) on the same scenarios: same operator motion, same
   plant, same imperfections, only ``controller.kind`` changed; and both controllers
   on the exact model;
3. run the diagnostics: the error budget of the free-motion runs (signals inside the
   loop, stepped from Python), the exact-model-versus-mismatch study, the slave
   inertia sweep, the contact estimate variants and ``k_f = 1``;
4. the Table 3 gain finding (:func:`smcspo.gains.check_table3`);
5. write ``fig10.png`` .. ``fig23.png``, ``table4.csv``, ``perturbation.csv``,
   ``pid_comparison.csv``, ``summary.json``, ``report.md`` and ``report.html``.

Every run is made on one slave model, chosen by name from :data:`SLAVE_MODELS` (a set of
scenario overrides applied to every run, before the run's own overrides). Every
sentence of the report that states a result is built from the numbers of the run;
the rest states fixed facts of the method.

References
----------
Electronics 2018, "Estimated Reaction Force-Based Bilateral Control between 3DOF
Master and Hydraulic Slave Manipulators for Dismantlement", Section 6, Tables 3-4,
eq. 49-50.
"""

from __future__ import annotations

import argparse
import base64
import html
import math
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from smcspo.analysis.plots import LABELS, MASTER, SLAVE, TRUE, pyplot
from smcspo.analysis.summary import max_abs, normalise_master, normalise_slave, rms
from smcspo.config import load_scenario
from smcspo.experiments.hydraulic import hydraulic_overrides
from smcspo.errors import DivergenceError, ScenarioError
from smcspo.io import write_figure, write_json, write_table, write_text
from smcspo.sim.engine import Stepper, simulate
from smcspo.units import DEG
from smcspo.sim.params import JOINTS, LOG_SIGNALS
from smcspo.world.params import X_TH_M, X_TH_S


#: Slave models the reproduction can run on: name -> scenario overrides applied to
#: every run (the run's own overrides, e.g. the exact model's, are applied after them
#: and win on a shared key). ``"identified"``: Table 2's linear model (eq. 48), as the
#: ``paper/*`` scenarios state it. ``"hydraulic"``: the physical slave of
#: :mod:`smcspo.blocks.hydraulics` (:func:`smcspo.experiments.hydraulic.hydraulic_overrides`);
#: its *exact model* runs keep that plant and drop only the master mismatch and the
#: sensor imperfections.
SLAVE_MODELS: dict[str, dict[str, Any]] = {
    "identified": {"slave.model": "identified"},
    "hydraulic": hydraulic_overrides(),
}

#: PID bandwidth [1/s]: the SPO/SMC design bandwidth lambda_d = 13 of Table 3
#: (k1 = 3 lambda_d, k2 = 3 lambda_d^2, c = lambda_d), so both controllers are asked for
#: the same closed-loop speed.
PID_BANDWIDTH = 13.0
PID_OVERRIDES = {"controller.kind": "pid", "controller.pid": {"bandwidth": PID_BANDWIDTH}}

#: Overrides that make the plant the controller's exact model, noise-free.
EXACT_OVERRIDES = {
    "mismatch.slave_inertia": 1.0, "mismatch.slave_damping": 1.0,
    "mismatch.master_inertia": 1.0, "mismatch.master_damping": 1.0,
    "sensors.noise_std_deg": 0.0, "sensors.resolution_deg": 0.0,
}
#: The mismatch factors, each put back alone on the exact model.
MISMATCH_FACTORS = ("master_inertia", "master_damping", "slave_inertia", "slave_damping")

#: Slave inertia ratios (true/model) of the mismatch sweep on the end effector.
SWEEP_INERTIA = (1.0, 1.2, 2.0, 3.0)

#: Contact episodes: touches (periods of non-zero true contact torque) closer than this
#: to the previous touch belong to the same episode [s]. 50 ms is far shorter than any
#: press of the operator and far longer than the spring-damper's release chatter.
CONTACT_GAP_S = 0.050
#: A re-touch (any touch of an episode but its longest) is brief when it lasts at most
#: this long [s] (10 control periods) ...
RETOUCH_MAX_S = 0.010
#: ... and its torque stays below this fraction of the episode's peak torque.
RETOUCH_MAX_FRACTION = 0.01

#: Runs made to show a divergence (not a failure of the reproduction when they diverge).
EXPECTED_DIVERGENCE = ("kf_one",)

#: Target of the contact estimate: RMS of (tau_e_hat - tau_e) during contact [% of peak].
CONTACT_TARGET_PCT = 5.0

#: Variants of the end-effector contact experiment (exp. 2), to see what the estimate
#: error is made of and whether a reasoned operator motion or obstacle reaches the 5 %
#: target. The imperfections are never changed. (label, overrides, kind) with kind
#: "press" for the variants that change only the press timing.
CONTACT_VARIANTS: dict[str, tuple[tuple[str, dict[str, Any], str], ...]] = {
    "end_effector": (
        # the contact's own damping is the only velocity term of tau_e
        ("no contact damping (0 instead of 2000 N m s/rad)",
         {"environment.obstacles.0.damping": 0.0}, "obstacle"),
        # steel rather than a stiff fixture: 10x stiffer
        ("stiffer object (1e6 instead of 1e5 N m/rad)",
         {"environment.obstacles.0.stiffness": 1.0e6}, "obstacle"),
        # the slowest press that keeps the paper's peak time: approach from rest at 2 s in
        # 3 s, press 5-14 s, release 14-23 s (the paper protocol presses 9-14 s)
        ("slower press: approach 2-5 s, press 5-14 s, release 14-23 s",
         {"operator.moves.0.times_s": [0.0, 2.0, 5.0, 14.0, 23.0, 26.0, 28.0]}, "press"),
        # the same press with a slow release (the paper does not time the release): the
        # longest contact that keeps the paper's peak time and the approach from rest
        ("slowest press, slow release: approach 2-5 s, press 5-14 s, release 14-30 s",
         {"operator.moves.0.times_s": [0.0, 2.0, 5.0, 14.0, 30.0, 33.0, 35.0],
          "duration_s": 37.0}, "press"),
        # slower still: the approach squeezed into 2 s
        ("slower still: approach 2-4 s, press 4-14 s, release 14-24 s",
         {"operator.moves.0.times_s": [0.0, 2.0, 4.0, 14.0, 24.0, 27.0, 29.0]}, "press"),
    ),
}


@dataclass(frozen=True)
class Experiment:
    """One of the paper's Section 6 experiments."""

    key: str
    scenario: str
    joint: str
    title: str


EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment("exp1", "paper/end-effector", "end_effector", "End effector: trajectories and error"),
    Experiment("exp2", "paper/end-effector-contact", "end_effector", "End effector: contact, estimated perturbation"),
    Experiment("exp3", "paper/link2", "link2", "2nd link: trajectories and error"),
    Experiment("exp4", "paper/link2-contact", "link2", "2nd link: contact, estimated perturbation"),
    Experiment("exp5", "paper/base", "base", "Base: trajectories and error"),
    Experiment("exp6", "paper/combined", "all", "All three joints, 131 s"),
)
SCENARIO = {e.key: e.scenario for e in EXPERIMENTS}

#: Free-motion experiments per joint (Table 4 and the PID comparison).
FREE_MOTION = {"end_effector": "exp1", "link2": "exp3", "base": "exp5"}
CONTACT = {"end_effector": "exp2", "link2": "exp4"}

#: The paper's numbers (paper-figures.md).
PAPER_TABLE4 = {
    "end_effector": {"max_error_deg": 0.62, "max_trajectory_deg": 81.0, "t_max_error_s": 15.5},
    "link2": {"max_error_deg": 0.41, "max_trajectory_deg": 60.0, "t_max_error_s": 49.0},
    "base": {"max_error_deg": 1.3, "max_trajectory_deg": 100.0, "t_max_error_s": 26.5},
}
PAPER_PERTURBATION = {
    "end_effector": {"master_Nm": 67.56162, "master_t_s": 14.0, "slave_Nm": 1516.7, "slave_t_s": 14.0},
    "link2": {"master_Nm": 326.6367, "master_t_s": 38.5, "slave_Nm": 1296.9, "slave_t_s": 38.5},
}
PAPER_COMBINED_MAX = {"end_effector": 88.0, "link2": 27.0, "base": 52.0}

#: Figures: file stem -> caption (the paper's).
FIGURES = {
    "fig10": "Comparison between PID and SMCSPO (master-slave error, same motion and plant)",
    "fig11": "Master-slave trajectories for end effector",
    "fig12": "Error between master-slave trajectories for end effector",
    "fig13": "Estimated perturbation of master for end effector",
    "fig14": "Estimated perturbation of slave for end effector (with the true reaction torque)",
    "fig15": "Normalized estimated perturbation of master and slave for end effector",
    "fig16": "Master-slave trajectories for 2nd link",
    "fig17": "Error between master-slave trajectories for 2nd link",
    "fig18": "Estimated perturbation of master for 2nd link",
    "fig19": "Estimated perturbation of slave for 2nd link (with the true reaction torque)",
    "fig20": "Normalized estimated perturbation of master and slave for 2nd link",
    "fig21": "Master-slave trajectories for base",
    "fig22": "Error between master-slave trajectories for base",
    "fig23": "Master-slave trajectories for end effector, 2nd link and base",
}

#: Departures from the printed paper that are fixed facts of the method (the ones whose
#: reason is a number of the run are written by :func:`departures`).
FIXED_DEPARTURES = (
    "Eq. 46's impedance term has its sign flipped against eq. 26 and eq. 40; eq. 26 is followed.",
    "Eq. 47 drops the alpha3 that eq. 8 puts in front of ubar; u_s = J_s alpha3 ubar + B_s xhat2 is used.",
    "Eq. 18 prints (k1/eps0) p where the derivation needs (k2/eps0) p in the denominator; "
    "the observer transfer functions use k2.",
    "Eq. 36-37: tau_e_hat = -J_s psihat_s (sign made consistent with eq. 39), so that the "
    "master's and slave's J psihat have opposite signs during contact, as the paper reports.",
    "Impedance J_d, B_d, K_d, the hand impedance, the obstacle position and stiffness and "
    "the operator's motions are not in the paper; each is chosen, with its reason, in "
    "the scenario files src/smcspo/scenarios/paper/*.toml.",
    "The combined run's base interval is read as 80-112 s (the paper's '32 s'); its "
    "'115 to 131 s' for the base repeats the next sentence's interval.",
    "The paper's Fig. 15/20 text draws the master red and the slave blue; here master is "
    "blue and slave red in every figure, as in its trajectory figures.",
)


# ------------------------------------------------------------------------ running


def slave_overrides(slave: str) -> dict[str, Any]:
    """The scenario overrides of a slave model of :data:`SLAVE_MODELS`."""
    if slave not in SLAVE_MODELS:
        raise ScenarioError("<reproduce>", "slave",
                            f"must be one of {', '.join(sorted(SLAVE_MODELS))}, got {slave!r}")
    return dict(SLAVE_MODELS[slave])


@dataclass(frozen=True)
class Probe:
    """Signals inside the loop that the log does not keep, per period, shape (n, 3).

    ``theta_m``, ``theta_s`` true angles, ``xhat1_m`` the master SPO's position
    estimate, ``x_d`` the slave's desired angle (:mod:`smcspo.blocks.reference`) [rad];
    ``tau_h`` the operator torque [N*m]; ``dt`` the control period [s]. ``diverged``
    when the run left its physical range (the arrays then stop there).
    """

    theta_m: np.ndarray
    theta_s: np.ndarray
    xhat1_m: np.ndarray
    x_d: np.ndarray
    tau_h: np.ndarray
    dt: float
    diverged: bool


def probe_loop(scenario) -> Probe:
    """Step a scenario from Python (:class:`smcspo.sim.engine.Stepper`, the same kernel
    as :func:`simulate`) and record :class:`Probe`'s signals at each period's start."""
    st = Stepper(scenario)
    n = st.compiled.n_steps
    rec = np.empty((5, n, len(JOINTS)))
    i_tau_h = LOG_SIGNALS.index("tau_h")
    diverged = False
    k = 0
    for k in range(n):
        rec[0, k] = st.x[X_TH_M:X_TH_M + 3]
        rec[1, k] = st.x[X_TH_S:X_TH_S + 3]
        rec[2, k] = st.master_state["obs"][0, :, 0]
        rec[3, k] = st.slave_state["x_d"][0]
        try:
            rec[4, k] = st.step()[i_tau_h]
        except DivergenceError:
            diverged = True
            break
    else:
        k = n
    rec = rec[:, :k]
    return Probe(*rec, dt=st.compiled.dt, diverged=diverged)


def run_experiments(progress: Callable[[str], None] = print, *,
                    slave: str = "identified") -> dict[str, Any]:
    """Run every simulation the report needs on the slave model ``slave``; returns the
    results (:class:`smcspo.sim.result.Result`, or :class:`Probe` for ``probe_*``) by key."""
    base_ov = slave_overrides(slave)
    runs: dict[str, Any] = {}

    def scenario(name: str, overrides: dict | None):
        return load_scenario(name, overrides={**base_ov, **(overrides or {})})

    def sim(key: str, label: str, name: str, overrides: dict | None = None):
        t0 = time.perf_counter()
        r = simulate(scenario(name, overrides))
        progress(f"  {label:44s} {name:28s} {time.perf_counter() - t0:5.2f} s"
                 + (f"  DIVERGED: {r.divergence}" if r.divergence else ""))
        runs[key] = r

    def probe(key: str, label: str, name: str, overrides: dict | None = None):
        t0 = time.perf_counter()
        p = probe_loop(scenario(name, overrides))
        progress(f"  {label:44s} {name:28s} {time.perf_counter() - t0:5.2f} s"
                 + ("  DIVERGED" if p.diverged else ""))
        runs[key] = p

    progress(f"[1/4] the six experiments (imperfections on, slave model '{slave}')")
    for ex in EXPERIMENTS:
        sim(ex.key, ex.key, ex.scenario)
    progress("[2/4] PID baseline (Fig. 10), and both controllers on the exact model")
    for joint, key in FREE_MOTION.items():
        name = SCENARIO[key]
        sim(f"pid_{key}", f"pid {joint}", name, PID_OVERRIDES)
        sim(f"exact_{key}", f"smcspo {joint}, exact model", name, EXACT_OVERRIDES)
        sim(f"exact_pid_{key}", f"pid {joint}, exact model", name,
            {**EXACT_OVERRIDES, **PID_OVERRIDES})
    progress("[3/4] diagnostics")
    for joint, key in FREE_MOTION.items():
        name = SCENARIO[key]
        probe(f"probe_{key}", f"error budget smcspo {joint}", name)
        probe(f"probe_pid_{key}", f"error budget pid {joint}", name, PID_OVERRIDES)
        probe(f"probe_exact_{key}", f"error budget smcspo {joint}, exact", name, EXACT_OVERRIDES)
    for joint, key in FREE_MOTION.items():
        name = SCENARIO[key]
        sc = runs[key].scenario
        j = JOINTS.index(joint)
        for f in MISMATCH_FACTORS:
            sim(f"factor_{key}_{f}", f"{joint}, exact + {f} only", name,
                {**EXACT_OVERRIDES, f"mismatch.{f}": list(getattr(sc.mismatch, f))})
        sim(f"nokf_{key}", f"{joint}, force reflection off (k_f = 0)", name,
            {"impedance.force_scale": 0.0})
        bd = _net_master_damping(sc, j)
        if bd > 0.0:
            sim(f"bd_{key}", f"{joint}, exact, B_d = {bd:.0f}", name,
                {**EXACT_OVERRIDES, f"impedance.damping.{j}": bd})
    # the slave-inertia sweep scales the identified model's true/model ratio; a physical
    # slave has no such ratio (its [hydraulic.*] parameters are the plant)
    for ratio in (SWEEP_INERTIA if slave == "identified" else ()):
        for ctrl, extra in (("smcspo", {}), ("pid", PID_OVERRIDES)):
            sim(f"sweep_{ctrl}_{ratio:g}", f"{ctrl} slave inertia x{ratio:g}",
                "paper/end-effector", {"mismatch.slave_inertia": ratio, **extra})
    for joint, key in CONTACT.items():
        sim(f"exact_{key}", f"contact {joint}, exact model", SCENARIO[key], EXACT_OVERRIDES)
        for i, (label, ov, _) in enumerate(CONTACT_VARIANTS.get(joint, ())):
            sim(f"cv_{key}_{i}", f"contact {joint}, variant {i + 1}", SCENARIO[key], ov)
    sim("kf_one", "end effector, k_f = 1", "paper/end-effector", {"impedance.force_scale": 1.0})
    return runs


def _net_master_damping(sc, j: int) -> float:
    """``B_d - k_f (1 - r_B) B_s`` of joint ``j``: the master impedance's damping minus the
    negative damping that the slave's damping deficit (true/model ratio ``r_B``) reflects
    through ``k_f`` [N m s/rad]."""
    return float(sc.impedance.damping[j] - sc.impedance.force_scale[j]
                 * (1.0 - sc.mismatch.slave_damping[j]) * sc.slave.damping[j])


# ------------------------------------------------------------------------ analysis


def _peak(t: np.ndarray, a: np.ndarray) -> tuple[float, float]:
    """Largest |a| (signed) and its time."""
    if a.size == 0:
        return 0.0, 0.0
    i = int(np.argmax(np.abs(a)))
    return float(a[i]), float(t[i])


def _round(v, n: int = 4):
    return None if v is None else round(float(v), n)


def contact_touches(result, joint: str) -> list[tuple[int, int]]:
    """Touches: maximal runs of periods with non-zero true contact torque, as
    ``(first, last + 1)`` period indices."""
    active = np.concatenate(([0], (result.signal("tau_e", joint) != 0.0).astype(np.int8), [0]))
    edges = np.diff(active)
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


@dataclass(frozen=True)
class Episode:
    """One contact episode: touches separated by less than the gap [s, N*m]."""

    start_s: float
    end_s: float
    touches: int
    peak_Nm: float
    #: Duration [s] and largest |tau_e| [N*m] of each touch but the longest.
    retouch_s: tuple[float, ...]
    retouch_peak_Nm: tuple[float, ...]
    #: Smallest penetration of the object during the gaps between its touches [deg]
    #: (> 0: the slave never left the object, only the contact force dropped to zero);
    #: None without gaps.
    gap_min_penetration_deg: float | None

    def retouches_brief(self) -> bool:
        """Every re-touch within :data:`RETOUCH_MAX_S` and :data:`RETOUCH_MAX_FRACTION`."""
        return all(d <= RETOUCH_MAX_S + 1e-12 for d in self.retouch_s) and all(
            p <= RETOUCH_MAX_FRACTION * self.peak_Nm for p in self.retouch_peak_Nm)


def contact_episodes(result, joint: str, gap_s: float = CONTACT_GAP_S) -> list[Episode]:
    """Contact episodes of one slave joint: a touch starting less than ``gap_s`` after the
    previous touch ended belongs to that touch's episode."""
    sc = result.scenario
    dt = float(sc.dt_s)
    tau = np.abs(result.signal("tau_e", joint))
    th_s = result.signal("theta_s", joint) / DEG
    obst = [o for o in sc.environment.obstacles if o.joint == joint]
    pen = (np.max([(1.0 if o.side == "above" else -1.0) * (th_s - o.position_deg) for o in obst], axis=0)
           if obst else np.full_like(th_s, np.nan))
    groups: list[list[tuple[int, int]]] = []
    for a, b in contact_touches(result, joint):
        if groups and (a - groups[-1][-1][1]) * dt < gap_s:
            groups[-1].append((a, b))
        else:
            groups.append([(a, b)])
    out = []
    for g in groups:
        longest = max(range(len(g)), key=lambda i: g[i][1] - g[i][0])
        rest = [g[i] for i in range(len(g)) if i != longest]
        gaps = [pen[g[i][1]:g[i + 1][0]] for i in range(len(g) - 1)]
        out.append(Episode(
            start_s=g[0][0] * dt, end_s=g[-1][1] * dt, touches=len(g),
            peak_Nm=float(tau[g[0][0]:g[-1][1]].max()),
            retouch_s=tuple((b - a) * dt for a, b in rest),
            retouch_peak_Nm=tuple(float(tau[a:b].max()) for a, b in rest),
            gap_min_penetration_deg=float(min(x.min() for x in gaps)) if gaps else None))
    return out


def estimate_lag(result, joint: str) -> dict[str, Any]:
    """What the slave's reaction-torque estimate error during contact is made of.

    Inside its boundary layers the SPO is linear: ``psihat = H(p) psi`` with
    ``H = alpha3^2 b / (p (p + beta)(p + a) + b p + alpha3^2 b)``, ``a = k1/eps0``,
    ``b = k2/eps0``, ``beta = B_s/J_s`` (:mod:`smcspo.blocks.spo`). Passing the true
    ``tau_e`` through ``H`` gives the estimate an exact model would make; the rest,
    ``tau_e_hat - H tau_e``, is what the imperfections (model error, sensors) add. For a
    slowly changing torque ``H`` is a delay ``tau_lag = (a beta + b)/(alpha3^2 b)``.
    """
    from scipy import signal

    from smcspo.gains import observer_error_polynomial

    sc = result.scenario
    j = JOINTS.index(joint)
    g = sc.observer.slave.gains()
    beta = sc.slave.damping[j] / sc.slave.inertia[j]
    den = observer_error_polynomial(g.k1[j], g.k2[j], g.alpha3[j], g.eps0_deg[j], beta=beta)
    num = [den[-1]]
    a, b = g.k1[j] / g.eps0_deg[j], g.k2[j] / g.eps0_deg[j]
    tau_lag = (a * beta + b) / (g.alpha3[j] ** 2 * b)
    dt = float(sc.dt_s)
    bd, ad, _ = signal.cont2discrete((num, den), dt, method="zoh")
    te = result.signal("tau_e", joint)
    te_hat = result.signal("tau_e_hat", joint)
    h_te = signal.lfilter(np.ravel(bd), ad, te)
    act = te != 0.0
    peak = max_abs(te)
    if not act.any() or peak == 0.0:
        return {"tau_lag_s": tau_lag, "alpha3": g.alpha3[j], "beta_per_s": beta,
                "lag_pct": None, "rest_pct": None, "total_pct": None,
                "max_abs_error_Nm": None, "rms_rate_pct_per_s": None}
    rate = np.gradient(te, dt)
    m = result.summary()[joint]
    return {
        "tau_lag_s": tau_lag, "alpha3": g.alpha3[j], "beta_per_s": beta,
        "total_pct": m["rms_tau_e_error_contact_pct"],
        "lag_pct": 100.0 * rms((h_te - te)[act]) / peak,
        "rest_pct": 100.0 * rms((te_hat - h_te)[act]) / peak,
        "max_abs_error_Nm": m["max_abs_tau_e_error_contact_Nm"],
        "rms_rate_pct_per_s": 100.0 * rms(rate[act]) / peak,
    }


def error_budget(p: Probe, joint: str, sc) -> dict[str, Any] | None:
    """Split the master-slave error ``theta_s - theta_m`` into

    - ``master_observer``: ``xhat1_m - theta_m``, the master SPO's position error;
    - ``reference_lag``: ``x_d - xhat1_m``, the reference state's lag behind it
      (``k1 sat(x1tilde_m)/c`` in steady motion, :mod:`smcspo.blocks.reference`);
    - ``slave_tracking``: ``theta_s - x_d``, the slave controller's error;

    at the instant of the largest error and as maxima over the run [deg]. Also the
    reference gap that the printed eq. 42-46 (``x_d' = xhat2_m``) would have left in
    ``shat'``, ``c k1 sat(x1tilde_m)`` [deg/s^2], and the slave's peak speed [deg/s].
    """
    if p.diverged or p.theta_m.shape[0] == 0:
        return None
    j = JOINTS.index(joint)
    th_m, th_s, xh, xd = (a[:, j] / DEG for a in (p.theta_m, p.theta_s, p.xhat1_m, p.x_d))
    err = th_s - th_m
    parts = {"master_observer": xh - th_m, "reference_lag": xd - xh, "slave_tracking": th_s - xd}
    i = int(np.argmax(np.abs(err)))
    gm = sc.observer.master.gains()
    k1, eps0, c = gm.k1[j], gm.eps0_deg[j], sc.controller.c[j]
    x1t = parts["master_observer"]
    tau_h = p.tau_h[:, j]
    d_tau_h = np.gradient(tau_h, p.dt)
    corr = float(np.corrcoef(x1t, d_tau_h)[0, 1]) if np.std(x1t) > 0 and np.std(d_tau_h) > 0 else None
    out = {
        "max_error_deg": float(abs(err[i])),
        "t_max_error_s": i * p.dt,
        **{f"{k}_deg": float(v[i]) for k, v in parts.items()},
        **{f"max_{k}_deg": float(np.max(np.abs(v))) for k, v in parts.items()},
        "channel_share_pct": 100.0 * float((parts["master_observer"][i] + parts["reference_lag"][i]) / err[i])
        if err[i] != 0 else None,
        "reference_lag_per_x1tilde": float(parts["reference_lag"][i] / x1t[i]) if x1t[i] != 0 else None,
        "reference_lag_per_x1tilde_predicted": k1 / (c * eps0),
        "printed_reference_gap_deg_s2": float(c * k1 * np.max(np.minimum(np.abs(x1t) / eps0, 1.0))),
        "K_deg_s2": float(sc.controller.K[j]),
        "max_tau_h_Nm": float(np.max(np.abs(tau_h))),
        "corr_x1tilde_m_dtau_h": corr,
        "peak_slave_speed_deg_s": float(np.max(np.abs(np.gradient(th_s, p.dt)))),
    }
    return out


def numbers(runs: dict[str, Any], *, slave: str = "identified") -> dict[str, Any]:
    """Every number the report states, machine-readable (``summary.json``)."""
    from smcspo.gains import check_table3

    sc1 = runs["exp1"].scenario
    out: dict[str, Any] = {"slave_model": slave, "slave_overrides": slave_overrides(slave),
                           "experiments": {}, "imperfections": imperfections(sc1)}
    for ex in EXPERIMENTS:
        r = runs[ex.key]
        joints = list(PAPER_TABLE4) if ex.joint == "all" else [ex.joint]
        out["experiments"][ex.key] = {
            "scenario": ex.scenario, "title": ex.title,
            "diverged": r.divergence is not None,
            "joints": {j: {**r.summary()[j], "diverged": r.divergence is not None} for j in joints},
        }
    # Table 4
    table4 = []
    for joint, key in FREE_MOTION.items():
        r = runs[key]
        m = r.summary()[joint]
        pk, tpk = _peak(r.time, r.signal("theta_m", joint) / DEG)
        table4.append({
            "joint": joint,
            "paper_max_error_deg": PAPER_TABLE4[joint]["max_error_deg"],
            "sim_max_error_deg": round(m["max_abs_error_deg"], 4),
            "paper_max_trajectory_deg": PAPER_TABLE4[joint]["max_trajectory_deg"],
            "sim_max_trajectory_deg": round(abs(pk), 3),
            "paper_t_max_error_s": PAPER_TABLE4[joint]["t_max_error_s"],
            "sim_t_max_error_s": round(m["t_max_abs_error_s"], 3),
            "sim_t_max_trajectory_s": round(tpk, 3),
            "target_met": bool(r.divergence is None
                               and m["max_abs_error_deg"] <= PAPER_TABLE4[joint]["max_error_deg"]),
        })
    out["table4"] = table4
    # Error budget of the free-motion runs
    budget = []
    for joint, key in FREE_MOTION.items():
        for run_label, pk_ in (("smcspo", f"probe_{key}"), ("pid", f"probe_pid_{key}"),
                               ("smcspo, exact model", f"probe_exact_{key}")):
            b = error_budget(runs[pk_], joint, runs[key].scenario)
            budget.append({"joint": joint, "run": run_label,
                           **({k: _round(v) for k, v in b.items()} if b else {"diverged": True})})
    out["error_budget"] = budget
    # Perturbation table and contact
    pert = []
    for joint, key in CONTACT.items():
        r = runs[key]
        t = r.time
        pm, tpm = _peak(t, r.signal("perturbation_m", joint))
        ps_sig = r.signal("perturbation_s", joint)
        ps, tps = _peak(t, ps_sig)
        te_sig = r.signal("tau_e", joint)
        te, tte = _peak(t, te_sig)
        act = te_sig != 0.0
        m = r.summary()[joint]
        ex = runs[f"exact_{key}"].summary()[joint]
        eps = contact_episodes(r, joint)
        lag = estimate_lag(r, joint)
        pm_sig = r.signal("perturbation_m", joint)
        pert.append({
            "joint": joint,
            "paper_master_max_Nm": PAPER_PERTURBATION[joint]["master_Nm"],
            "paper_master_t_s": PAPER_PERTURBATION[joint]["master_t_s"],
            "sim_master_max_Nm": round(pm, 2), "sim_master_t_s": round(tpm, 3),
            "paper_slave_max_Nm": PAPER_PERTURBATION[joint]["slave_Nm"],
            "paper_slave_t_s": PAPER_PERTURBATION[joint]["slave_t_s"],
            "sim_slave_max_Nm": round(ps, 2), "sim_slave_t_s": round(tps, 3),
            "sim_slave_max_free_motion_Nm": _round(np.max(np.abs(ps_sig[~act])) if (~act).any() else 0.0, 2),
            "slave_peak_in_contact": bool(act[int(np.argmax(np.abs(ps_sig)))]) if ps_sig.size else False,
            "sim_true_tau_e_max_Nm": round(te, 2), "sim_true_tau_e_t_s": round(tte, 3),
            "master_slave_corr_contact": _round(np.corrcoef(pm_sig[act], ps_sig[act])[0, 1])
            if act.sum() > 2 else None,
            "contact_s": m["contact_s"],
            "contact_episodes": len(eps),
            "contact_touches": sum(e.touches for e in eps),
            "episodes": [{"start_s": round(e.start_s, 3), "end_s": round(e.end_s, 3),
                          "touches": e.touches, "peak_Nm": round(e.peak_Nm, 2),
                          "retouch_s": [round(d, 4) for d in e.retouch_s],
                          "retouch_peak_Nm": [round(v, 3) for v in e.retouch_peak_Nm],
                          "retouches_brief": e.retouches_brief(),
                          "gap_min_penetration_deg": _round(e.gap_min_penetration_deg, 5)}
                         for e in eps],
            "rms_tau_e_error_contact_Nm": _round(m["rms_tau_e_error_contact_Nm"]),
            "rms_tau_e_error_contact_pct": _round(m["rms_tau_e_error_contact_pct"]),
            "exact_model_rms_tau_e_error_contact_pct": _round(ex["rms_tau_e_error_contact_pct"]),
            "estimate_lag_s": _round(lag["tau_lag_s"]),
            "alpha3_s": lag["alpha3"], "beta_s_per_s": _round(lag["beta_per_s"], 3),
            "lag_part_pct": _round(lag["lag_pct"]),
            "imperfection_part_pct": _round(lag["rest_pct"]),
            "max_abs_estimate_error_Nm": _round(lag["max_abs_error_Nm"], 2),
            "rms_rate_pct_per_s": _round(lag["rms_rate_pct_per_s"], 2),
            "target_met": bool(r.divergence is None and m["rms_tau_e_error_contact_pct"] is not None
                               and m["rms_tau_e_error_contact_pct"] <= CONTACT_TARGET_PCT),
        })
    out["perturbation"] = pert
    # Contact variants
    variants = []
    for joint, key in CONTACT.items():
        rows = [("paper protocol", runs[key], "protocol"),
                ("paper protocol, exact model", runs[f"exact_{key}"], "exact")]
        rows += [(label, runs[f"cv_{key}_{i}"], kind)
                 for i, (label, _, kind) in enumerate(CONTACT_VARIANTS.get(joint, ()))]
        for label, r, kind in rows:
            m = r.summary()[joint]
            eps = contact_episodes(r, joint)
            pct = m["rms_tau_e_error_contact_pct"]
            mv = next(m_ for m_ in r.scenario.operator.moves if m_.joint == joint)
            approach_end = mv.times_s[max(int(np.argmax(mv.angles_deg)) - 1, 0)]
            variants.append({
                "joint": joint, "variant": label, "kind": kind,
                "approach_end_s": float(approach_end),
                "first_contact_s": _round(eps[0].start_s, 3) if eps else None,
                "rms_tau_e_error_contact_pct": _round(pct),
                "contact_s": _round(m["contact_s"], 3),
                "pct_times_contact_s": _round(pct * m["contact_s"], 2) if pct is not None else None,
                "peak_tau_e_Nm": _round(m["max_abs_tau_e_Nm"], 1),
                "episodes": len(eps), "touches": sum(e.touches for e in eps),
                "max_error_deg": _round(m["max_abs_error_deg"]),
                "diverged": r.divergence is not None,
                "target_met": bool(pct is not None and pct <= CONTACT_TARGET_PCT and r.divergence is None),
            })
    out["contact_variants"] = variants
    # PID comparison
    pid = []
    for joint, key in FREE_MOTION.items():
        row = {"joint": joint}
        for label, rk in (("smcspo", key), ("pid", f"pid_{key}"),
                          ("exact_smcspo", f"exact_{key}"), ("exact_pid", f"exact_pid_{key}")):
            m = runs[rk].summary()[joint]
            row[f"{label}_max_error_deg"] = round(m["max_abs_error_deg"], 4)
            row[f"{label}_rms_error_deg"] = round(m["rms_error_deg"], 4)
            row[f"{label}_diverged"] = runs[rk].divergence is not None
        for label in ("smcspo", "pid"):
            b = next(x for x in budget if x["joint"] == joint and x["run"] == label)
            row[f"{label}_max_slave_tracking_deg"] = b.get("max_slave_tracking_deg")
        row["smcspo_better"] = bool(not row["smcspo_diverged"]
                                    and row["smcspo_max_error_deg"] < row["pid_max_error_deg"])
        pid.append(row)
    out["pid_comparison"] = {"bandwidth_per_s": PID_BANDWIDTH, "rows": pid}
    # Exact model against mismatch, one factor at a time
    study = []
    for joint, key in FREE_MOTION.items():
        sc = runs[key].scenario
        j = JOINTS.index(joint)

        def row(label, rk):
            r = runs[rk]
            m = r.summary()[joint]
            return {"joint": joint, "run": label, "max_error_deg": round(m["max_abs_error_deg"], 4),
                    "max_tau_h_Nm": round(float(np.max(np.abs(r.signal("tau_h", joint)))), 2),
                    "diverged": r.divergence is not None}

        study.append(row("exact model", f"exact_{key}"))
        for f in MISMATCH_FACTORS:
            study.append({**row(f"exact + {f} x{getattr(sc.mismatch, f)[j]:g}", f"factor_{key}_{f}"),
                          "factor": f})
        study.append(row("imperfections on", key))
        study.append(row("imperfections on, k_f = 0", f"nokf_{key}"))
        if f"bd_{key}" in runs:
            study.append({**row(f"exact model, B_d = {_net_master_damping(sc, j):.0f}", f"bd_{key}"),
                          "B_d": round(_net_master_damping(sc, j), 2)})
    out["exact_vs_mismatch"] = study
    sweep = []
    for ratio in (SWEEP_INERTIA if slave == "identified" else ()):
        row_ = {"slave_inertia_ratio": ratio}
        for ctrl in ("smcspo", "pid"):
            r = runs[f"sweep_{ctrl}_{ratio:g}"]
            m = r.summary()["end_effector"]
            row_[f"{ctrl}_max_error_deg"] = round(m["max_abs_error_deg"], 4)
            row_[f"{ctrl}_rms_error_deg"] = round(m["rms_error_deg"], 4)
            row_[f"{ctrl}_diverged"] = r.divergence is not None
        sweep.append(row_)
    out["mismatch_sweep_end_effector"] = sweep
    combined = runs["exp6"]
    out["combined_max_trajectory"] = {
        j: {"paper_deg": PAPER_COMBINED_MAX[j],
            "sim_deg": round(combined.summary()[j]["max_abs_theta_m_deg"], 3),
            "sim_max_error_deg": round(combined.summary()[j]["max_abs_error_deg"], 4)}
        for j in PAPER_COMBINED_MAX}
    kf1 = runs["kf_one"]
    out["k_f_one"] = {
        "diverged": kf1.divergence is not None,
        "time_s": None if kf1.divergence is None else round(kf1.divergence.time_s, 3),
        "joint": None if kf1.divergence is None else kf1.divergence.joint,
        "max_error_deg": round(kf1.summary()["end_effector"]["max_abs_error_deg"], 4),
        "negative_damping_Nms": {
            j: round(float((1.0 - sc1.mismatch.slave_damping[i]) * sc1.slave.damping[i]), 1)
            for i, j in enumerate(JOINTS)},
        "B_d": dict(zip(JOINTS, sc1.impedance.damping)),
    }
    t3 = check_table3()
    t3m = check_table3(side="master")
    t3pp = check_table3(alpha3=math.sqrt(13.0 / 3.0))
    out["table3"] = {
        "slave": {j: r.to_dict() for j, r in t3.items()},
        "master": {j: r.to_dict() for j, r in t3m.items()},
        "pole_placement_alpha3": {j: r.to_dict() for j, r in t3pp.items()},
    }
    out["departures"] = departures(out, sc1)
    out["targets"] = {
        "max_error_at_most_paper": {r["joint"]: r["target_met"] for r in table4},
        "smcspo_below_pid": {r["joint"]: r["smcspo_better"] for r in pid},
        "contact_estimate_rms_at_most_5pct": {r["joint"]: r["target_met"] for r in pert},
    }
    return out


def _values(v: tuple) -> str:
    """A per-joint tuple as one value when the joints agree, else base/link2/end effector."""
    if len(set(v)) == 1:
        return f"{v[0]:g}"
    return " / ".join(f"{x:g}" for x in v) + " (base / 2nd link / end effector)"


def imperfections(sc) -> list[str]:
    """The imperfections of a scenario, from its values (the sensor chain's derivation is
    the scenario files')."""
    s, mm = sc.sensors, sc.mismatch
    return [
        f"Slave model: '{sc.slave.model}'.",
        f"Sensors: position quantisation {_values(s.resolution_deg)} deg on every joint of "
        "both devices (the paper's displacement transducer, 20 cm = 10 V, through a 16-bit "
        "ADC over +/-10 V and a 0.127 m moment arm; the base's AC servo as a 17-bit "
        f"encoder); white noise of {_values(s.noise_std_deg)} deg rms (1 mV rms on the "
        "transducer signal).",
        f"Model mismatch (true/model): slave inertia x{_values(mm.slave_inertia)}, slave "
        f"damping x{_values(mm.slave_damping)}, master inertia x{_values(mm.master_inertia)}, "
        f"master damping x{_values(mm.master_damping)}.",
    ]


def departures(num: dict[str, Any], sc) -> list[str]:
    """Every place the reproduction departs from the printed paper, with its reason; the
    reasons that are numbers come from this run (``num``)."""
    bud = {b["joint"]: b for b in num["error_budget"] if b["run"] == "smcspo" and not b.get("diverged")}
    gap = "; ".join(f"{LABELS[j]} up to {b['printed_reference_gap_deg_s2']:.3g} deg/s^2 against "
                    f"K = {b['K_deg_s2']:g}" for j, b in bud.items())
    lag = "; ".join(f"{LABELS[j]} {b['reference_lag_per_x1tilde']:.3g} (k1/(c eps0) = "
                    f"{b['reference_lag_per_x1tilde_predicted']:.3g})"
                    for j, b in bud.items() if b.get("reference_lag_per_x1tilde") is not None)
    dt = float(sc.dt_s)
    half = "; ".join(f"{LABELS[j]} {b['peak_slave_speed_deg_s'] * dt / 2:.2g} deg at "
                     f"{b['peak_slave_speed_deg_s']:.3g} deg/s" for j, b in bud.items())
    t3m = num["table3"]["master"]
    kf = num["k_f_one"]
    kf_text = (f"with k_f = 1 the end-effector run diverges at {kf['time_s']:g} s "
               f"({LABELS.get(kf['joint'], kf['joint'])})" if kf["diverged"] else
               f"with k_f = 1 the end-effector run does not diverge (max error "
               f"{kf['max_error_deg']:.3g} deg)")
    nd = kf["negative_damping_Nms"]
    master_unstable = [LABELS[j] for j, r in t3m.items() if not r.get("observer_stable_with_plant", True)]
    out = [
        "The slave's desired trajectory (eq. 42-46 take x_d = xhat1_m, x_d' = xhat2_m and "
        "the impedance acceleration of eq. 40 as x_d'') is a state of the slave controller: "
        "x_d' = xhat2_m + c (xhat1_m - x_d), x_d'' = xhat2_m' + c (xhat1_m' - x_d'), with "
        "xhat1_m', xhat2_m' the master SPO's own right-hand side (eq. 9-10), so that x_d' "
        "and x_d'' are the exact derivatives of x_d. Reason: eq. 26 cancels x_d'' and "
        "c x_d' exactly, so with the printed choice the gap c k1 sat(x1tilde_m) between "
        "x_d' and the derivative of xhat1_m drives s_hat like a disturbance, which only "
        f"the robust gain K can reject; in this run it would be {gap}. The price: x_d lags "
        "xhat1_m by k1 sat(x1tilde_m)/c, measured at the largest error as a multiple of "
        f"x1tilde_m: {lag} (see the error budget).",
        "The SPO (eq. 9-12) is advanced by forward Euler on the sample taken at the start "
        "of each control period (the synchronous sample). Reason (measured when the kernel "
        "was changed, commit ca8b2dc): RK4 with that sample held over the period lagged the "
        "measurement by v dt/2 (in this run's free-motion experiments up to "
        f"{half}), which eq. 27's (k1/eps0) x2tilde term amplified beyond K.",
        "The master SPO (gains not given in the paper) uses pole placement at "
        "lambda_d = 13 (alpha3 = sqrt(13/3)): Table 3's alpha3 = 10 on the master's light "
        + (f"plant would be unstable ({', '.join(master_unstable)}, with the master's damping)."
           if master_unstable else "plant is stable here too, but is not the paper's master setting."),
        f"Force scale k_f (eq. 40, 1 in the paper) is {_values(sc.impedance.force_scale)}: "
        "the ratio of the paper's own master and slave perturbation maxima at the same "
        "instant. The slave's damping deficit (1 - r) B_s (here "
        + ", ".join(f"{LABELS[j]} {v:g}" for j, v in nd.items())
        + " N m s/rad) is estimated as a reaction torque and reflected to the master as "
        f"negative damping k_f (1 - r) B_s, which must stay below B_d; {kf_text}.",
    ]
    return out + list(FIXED_DEPARTURES)


# ------------------------------------------------------------------------ figures


def _axes(title: str, ylabel: str, figsize=(7.0, 3.2)):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=figsize)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def fig_trajectories(r, joint: str, title: str):
    fig, ax = _axes(title, "angle [deg]")
    ax.plot(r.time, r.signal("theta_m", joint) / DEG, color=MASTER, label="master")
    ax.plot(r.time, r.signal("theta_s", joint) / DEG, color=SLAVE, ls="--", label="slave")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def fig_error(r, joint: str, title: str):
    fig, ax = _axes(title, "error slave - master [deg]")
    ax.plot(r.time, r.signal("error", joint) / DEG, color=SLAVE)
    fig.tight_layout()
    return fig


def fig_perturbation(r, joint: str, side: str, title: str):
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
    fig, ax = _axes(title, "normalised perturbation")
    ax.plot(r.time, normalise_master(r.signal("perturbation_m", joint)), color=MASTER,
            label="master (eq. 49)")
    ax.plot(r.time, normalise_slave(r.signal("perturbation_s", joint)), color=SLAVE,
            label="slave (eq. 50)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def fig_pid(runs):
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


# ------------------------------------------------------------------------ report


def _table(rows: list[dict], cols: list[str] | None = None) -> str:
    cols = cols or list(rows[0])
    fmt = lambda v: "-" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))  # noqa: E731
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines)


def _poles(ps) -> str:
    return ", ".join(f"{re_:.3g}" if abs(im) < 1e-9 else f"{re_:.3g} {'+' if im > 0 else '-'} {abs(im):.3g}j"
                     for re_, im in ps)


def _by_joint(items, fmt: Callable[[Any], str]) -> str:
    """``"end effector a, 2nd link b, base c"`` from ``(joint, item)`` pairs."""
    return ", ".join(f"{LABELS[j]} {fmt(x)}" for j, x in items)


def _range(vals, fmt: str = ".3g", unit: str = "") -> str:
    vals = [v for v in vals if v is not None]
    if not vals:
        return "-"
    lo, hi = min(vals), max(vals)
    return f"{lo:{fmt}}{unit}" if f"{lo:{fmt}}" == f"{hi:{fmt}}" else f"{lo:{fmt}}-{hi:{fmt}}{unit}"


def _budget_text(num: dict[str, Any]) -> list[str]:
    bud = [b for b in num["error_budget"] if not b.get("diverged")]
    sm = [b for b in bud if b["run"] == "smcspo"]
    ex = [b for b in bud if b["run"] == "smcspo, exact model"]
    if not sm:
        return ["The error budget runs diverged; no budget."]
    shares = [b["channel_share_pct"] for b in sm]
    channel = [b for b in sm if b["channel_share_pct"] is not None and b["channel_share_pct"] > 50.0]
    L = ["Each error is split into three parts that add up to it: the master SPO's position "
         "error x1tilde_m = xhat1_m - theta_m, the reference state's lag x_d - xhat1_m "
         "(k1 sat(x1tilde_m)/c in steady motion, i.e. k1/(c eps0) times x1tilde_m inside "
         "the observer's layer) and the slave's tracking error theta_s - x_d; the first two "
         "are the channel master -> slave, on which the slave controller acts only through "
         "the reflected force, so it is nearly the same for both controllers. Values at the "
         "instant of the largest error, and the largest slave tracking error over the run."]
    if len(channel) == len(sm):
        L.append(
            f"At the largest error the channel makes {_range(shares, '.0f')} % of the SMCSPO "
            "error on every joint"
            + (" (above 100 %: the slave runs slightly ahead of x_d there)" if max(shares) > 100.5 else "")
            + ", and the slave's own tracking error stays below "
            f"{max(b['max_slave_tracking_deg'] for b in sm):.2g} deg over the whole run: the "
            "master-slave error is set by the master SPO's x1tilde_m and the reference lag "
            f"it causes (measured {_range([b['reference_lag_per_x1tilde'] for b in sm], '.2f')} "
            f"times x1tilde_m, predicted {sm[0]['reference_lag_per_x1tilde_predicted']:.3g}), "
            "not by the slave controller (the only part the robust gain K acts on).")
    else:
        slave_side = [LABELS[b["joint"]] for b in sm if b not in channel]
        L.append(f"The slave's tracking error is the larger part on {', '.join(slave_side)}; "
                 f"the channel makes {_range(shares, '.0f')} % of the error at the maximum.")
    corr = [(b["joint"], b["corr_x1tilde_m_dtau_h"]) for b in ex
            if b.get("corr_x1tilde_m_dtau_h") is not None]
    if corr:
        L.append("The master SPO's x1tilde_m follows the rate of change of the operator torque, "
                 "which that observer must estimate as the master's perturbation "
                 "(tau_h = J_m psi_m): on the exact model their correlation is "
                 f"{_by_joint(corr, lambda c: f'{c:.3f}')}.")
    return [" ".join(L), ""]


def _contact_text(num: dict[str, Any]) -> list[str]:
    pert = num["perturbation"]
    L = []
    for p in pert:
        j = LABELS[p["joint"]]
        if p["slave_peak_in_contact"]:
            s = (f"{j}: the slave's largest estimated perturbation ({p['sim_slave_max_Nm']:.4g} N m at "
                 f"{p['sim_slave_t_s']:.3g} s) is the contact; in free motion it reaches "
                 f"{p['sim_slave_max_free_motion_Nm']:.4g} N m (the slave's model error).")
        else:
            s = (f"{j}: the slave's largest estimated perturbation ({p['sim_slave_max_Nm']:.4g} N m at "
                 f"{p['sim_slave_t_s']:.3g} s) is in free motion, i.e. the slave's model error, "
                 f"not the contact (true peak {p['sim_true_tau_e_max_Nm']:.4g} N m).")
        s += (f" The true contact torque peaks at {p['sim_true_tau_e_t_s']:.3g} s (the paper's "
              f"perturbation peaks: {p['paper_slave_t_s']:g} s).")
        if p["master_slave_corr_contact"] is not None:
            s += (" During contact the master's and slave's J psihat correlate at "
                  f"{p['master_slave_corr_contact']:.2f}"
                  + (" (opposite signs, as in the paper)." if p["master_slave_corr_contact"] < 0
                     else " (the paper reports opposite signs)."))
        L += [s, ""]
    # episodes
    L += ["### Contact episodes", "",
          f"A contact episode is a run of touches (periods of non-zero true contact torque) "
          f"each starting less than {CONTACT_GAP_S * 1e3:g} ms after the previous one ended; a "
          f"re-touch (any touch of an episode but its longest) counts as brief when it lasts at "
          f"most {RETOUCH_MAX_S * 1e3:g} ms and stays below {100 * RETOUCH_MAX_FRACTION:g} % "
          "of the episode's peak torque.", ""]
    for p in pert:
        j = LABELS[p["joint"]]
        s = f"- {j}: {p['contact_episodes']} episode(s), {p['contact_touches']} touch(es)"
        for e in p["episodes"]:
            s += f"; {e['start_s']:.3f}-{e['end_s']:.3f} s, peak {e['peak_Nm']:.4g} N m"
            if e["retouch_s"]:
                s += (f", re-touches of {_range([d * 1e3 for d in e['retouch_s']], '.0f')} ms "
                      f"and at most {max(e['retouch_peak_Nm']):.3g} N m "
                      f"({'brief' if e['retouches_brief'] else '**not brief**'})")
                pen = e["gap_min_penetration_deg"]
                if pen is not None and pen > 0:
                    s += (f"; the slave stays at least {pen:.2g} deg inside the object between the "
                          "touches, so only the spring-damper force max(0, k d + b d') dropped to "
                          "zero as the slave withdrew, not the contact itself")
                elif pen is not None:
                    s += "; the slave leaves the object between the touches"
        L.append(s + ".")
    L.append("")
    # estimate error
    L += ["### What the reaction-torque estimate error is made of", "",
          "The SPO is linear inside its layers, psihat = H(p) psi with H = alpha3^2 b / "
          "(p (p + beta)(p + a) + b p + alpha3^2 b), a = k1/eps0, b = k2/eps0, beta = B_s/J_s; "
          "for a slowly changing torque H is a delay tau_lag = (a beta + b)/(alpha3^2 b). "
          "Passing the true tau_e through H gives the estimate an exact model would make "
          "(*lag part*); tau_e_hat - H tau_e is what the imperfections add. RMS during "
          "contact, % of the peak contact torque:", "",
          _table(pert, ["joint", "rms_tau_e_error_contact_pct", "lag_part_pct", "imperfection_part_pct",
                        "exact_model_rms_tau_e_error_contact_pct", "estimate_lag_s", "alpha3_s",
                        "beta_s_per_s", "max_abs_estimate_error_Nm"]), ""]
    for p in pert:
        j = LABELS[p["joint"]]
        verdict = "met" if p["target_met"] else "**missed**"
        lag_dominates = (p["lag_part_pct"] is not None and p["imperfection_part_pct"] is not None
                         and p["lag_part_pct"] > p["imperfection_part_pct"])
        s = (f"{j}: {p['rms_tau_e_error_contact_pct']:.3g} % ({verdict}); the observer's lag "
             f"accounts for {p['lag_part_pct']:.3g} % and the imperfections for "
             f"{p['imperfection_part_pct']:.3g} %, so the error is "
             + ("mostly lag" if lag_dominates else "mostly the imperfections") + ".")
        if not p["target_met"] and lag_dominates:
            need = CONTACT_TARGET_PCT / p["estimate_lag_s"]
            s += (f" With alpha3 = {p['alpha3_s']:g} (Table 3) and beta = B_s/J_s = "
                  f"{p['beta_s_per_s']:.3g} 1/s, tau_lag = {p['estimate_lag_s']:.3g} s; an error of "
                  "tau_lag times the torque's rate stays within 5 % of the peak only if the "
                  f"contact torque changes by at most 5 %/tau_lag = {need:.3g} % of its peak per "
                  f"second (RMS); in this run it changes by {p['rms_rate_pct_per_s']:.3g} %/s.")
        L.append(s)
    L.append("")
    # variants
    for joint in CONTACT:
        vs = [v for v in num["contact_variants"] if v["joint"] == joint]
        if len(vs) <= 2:
            continue
        L += [f"### {LABELS[joint].capitalize()}: contact variants (imperfections unchanged)", "",
              _table(vs, ["variant", "rms_tau_e_error_contact_pct", "contact_s", "pct_times_contact_s",
                          "peak_tau_e_Nm", "episodes", "touches", "max_error_deg", "target_met"]), ""]
        ok = [v for v in vs if v["target_met"] and v["episodes"] == 1 and v["kind"] != "exact"]
        s = []
        proto = next(v for v in vs if v["kind"] == "protocol")
        if ok:
            s.append("Reaches 5 % with one contact episode: "
                     + "; ".join(f"'{v['variant']}' ({v['rms_tau_e_error_contact_pct']:.3g} %, "
                                 f"{v['contact_s']:.3g} s of contact, master-slave error "
                                 f"{v['max_error_deg']:.3g} deg against the protocol's "
                                 f"{proto['max_error_deg']:.3g} deg)" for v in ok)
                     + ". Reported, not adopted: the target is judged on the paper-protocol "
                     "press, and a motion chosen after the fact to pass it would be a tuning.")
        else:
            s.append("No variant reaches 5 % with one contact episode.")
        for v in vs:
            if v["kind"] == "obstacle":
                d = v["rms_tau_e_error_contact_pct"] - proto["rms_tau_e_error_contact_pct"]
                s.append(f"{v['variant'][0].upper()}{v['variant'][1:]}: "
                         f"{v['rms_tau_e_error_contact_pct']:.3g} % ({d:+.2g} points).")
        press = [v for v in vs if v["kind"] in ("protocol", "press") and v["episodes"] == 1]
        prods = [v["pct_times_contact_s"] for v in press if v["pct_times_contact_s"] is not None]
        if len(prods) >= 2:
            need_s = float(np.mean(prods)) / CONTACT_TARGET_PCT
            s.append("Over the press timings with one contact episode, RMS % times contact "
                     f"duration stays at {_range(prods, '.3g')} % s: a fixed lag error spread "
                     f"over a longer contact. 5 % would need about {need_s:.3g} s of contact, "
                     f"against {proto['contact_s']:.3g} s in the paper protocol.")
        for v in vs:
            if v["kind"] == "press" and v["episodes"] > 1:
                early = v["first_contact_s"] is not None and v["first_contact_s"] < v["approach_end_s"]
                s.append(f"'{v['variant']}' makes {v['episodes']} contact episodes"
                         + (f", the first at {v['first_contact_s']:.3g} s, before the approach ends "
                            f"({v['approach_end_s']:g} s): the fast approach carries the slave into "
                            "the object" if early else "")
                         + f" (master-slave error {v['max_error_deg']:.3g} deg), so the press "
                         "cannot start much earlier before the paper's 14 s peak with the operator "
                         "starting from rest at 2 s.")
        L += [" ".join(s), ""]
    return L


def _margin(r: dict[str, Any]) -> str:
    """PID's maximum error minus SMCSPO's, in deg and % of PID's."""
    d = r["pid_max_error_deg"] - r["smcspo_max_error_deg"]
    return f"{d:+.2g} deg ({100 * d / r['pid_max_error_deg']:+.0f} %)"


def _pid_text(num: dict[str, Any]) -> list[str]:
    pid = num["pid_comparison"]["rows"]
    bud = {(b["joint"], b["run"]): b for b in num["error_budget"] if not b.get("diverged")}
    better = [r for r in pid if r["smcspo_better"]]
    worse = [r for r in pid if not r["smcspo_better"]]
    L = [f"SMCSPO's maximum error is below PID's on {len(better)} of {len(pid)} joints"
         + (f" (not on {', '.join(LABELS[r['joint']] for r in worse)})" if worse else "")
         + ", by " + _by_joint([(r["joint"], r) for r in pid], _margin)
         + ". Both follow the same master and channel, so the channel part of their error is "
         "nearly the same (error budget above); they differ in the slave's tracking part "
         "theta_s - x_d."]
    for r in pid:
        j = r["joint"]
        bs, bp = bud.get((j, "smcspo")), bud.get((j, "pid"))
        if bs is None or bp is None:
            continue
        s = (f"{LABELS[j]}: at the largest error SMCSPO's tracking part is "
             f"{bs['slave_tracking_deg']:+.3g} deg, PID's {bp['slave_tracking_deg']:+.3g} deg; "
             f"over the run max |theta_s - x_d| is {bs['max_slave_tracking_deg']:.3g} vs "
             f"{bp['max_slave_tracking_deg']:.3g} deg.")
        if r["smcspo_better"] and bs["max_slave_tracking_deg"] >= bp["max_slave_tracking_deg"]:
            channel = bs["master_observer_deg"] + bs["reference_lag_deg"]
            s += (" SMCSPO wins here although its slave is not closer to x_d over the run"
                  + (": at the largest error its tracking part has the opposite sign of the "
                     "channel part and takes a little off it." if channel * bs["slave_tracking_deg"] < 0
                     else "."))
        L.append(s)
    larger = [r for r in pid if r["exact_smcspo_max_error_deg"] > r["smcspo_max_error_deg"]
              and r["exact_pid_max_error_deg"] > r["pid_max_error_deg"]]
    if larger:
        L.append("On the exact model both controllers' errors are larger than with the "
                 "imperfections on, on " + ", ".join(LABELS[r["joint"]] for r in larger) + " ("
                 + _by_joint([(r["joint"], r) for r in larger],
                             lambda r: f"SMCSPO {r['exact_smcspo_max_error_deg']:.3g} vs "
                                       f"{r['smcspo_max_error_deg']:.3g}, PID "
                                       f"{r['exact_pid_max_error_deg']:.3g} vs {r['pid_max_error_deg']:.3g} deg")
                 + "); the next section finds why.")
    return [" ".join(L), ""]


def _mismatch_text(num: dict[str, Any]) -> list[str]:
    st = num["exact_vs_mismatch"]
    L = []
    confirmed = []
    for joint in FREE_MOTION:
        rows = [r for r in st if r["joint"] == joint]
        ex = next(r for r in rows if r["run"] == "exact model")
        imp = next(r for r in rows if r["run"] == "imperfections on")
        nokf = next(r for r in rows if r["run"] == "imperfections on, k_f = 0")
        fac = [r for r in rows if "factor" in r]
        top = max(fac, key=lambda r: abs(r["max_error_deg"] - ex["max_error_deg"]))
        master = max(abs(r["max_error_deg"] - ex["max_error_deg"]) for r in fac
                     if r["factor"].startswith("master"))
        bd = next((r for r in rows if "B_d" in r), None)
        master_txt = "less than 0.001 deg" if master < 5e-4 else f"at most {master:.2g} deg"
        s = (f"{LABELS[joint]}: exact model {ex['max_error_deg']:.3g} deg, imperfections on "
             f"{imp['max_error_deg']:.3g} deg. One factor at a time on the exact model, "
             f"{top['factor']} moves it most ({top['max_error_deg']:.3g} deg); the master's "
             f"inertia and damping change it by {master_txt}. With force reflection "
             f"off (k_f = 0) the mismatched run gives {nokf['max_error_deg']:.3g} deg")
        if bd is not None:
            s += (f"; the exact model with B_d lowered by k_f (1 - r) B_s to {bd['B_d']:.3g} N m s/rad "
                  f"gives {bd['max_error_deg']:.3g} deg")
        s += (f". Peak operator torque: exact {ex['max_tau_h_Nm']:.3g}, imperfections on "
              f"{imp['max_tau_h_Nm']:.3g}, k_f = 0 {nokf['max_tau_h_Nm']:.3g} N m.")
        L.append("- " + s)
        if (top["factor"] == "slave_damping"
                and abs(nokf["max_error_deg"] - ex["max_error_deg"]) <= 0.25 * ex["max_error_deg"]
                and (bd is None or bd["max_error_deg"] < ex["max_error_deg"])):
            confirmed.append(joint)
    L.append("")
    mech = ("the slave plant's damping is lower than its model by (1 - r) B_s, so the slave SPO "
            "reads (1 - r) B_s omega_s as an external torque pushing the slave along; the master "
            "reflects k_f tau_e_hat, a negative damping k_f (1 - r) B_s that cancels part of the "
            "impedance's B_d; the operator then pushes against less, the master's perturbation "
            "tau_h/J_m changes more slowly, the master SPO's x1tilde_m is smaller, and with it the "
            "channel part of the error (error budget), for both controllers alike")
    if len(confirmed) == len(FREE_MOTION):
        L += [f"Why the exact model gives the larger error, on every joint: {mech}. The "
              "master's own mismatch (which would slow the master) plays no part.", ""]
    elif confirmed:
        L += [f"On {', '.join(LABELS[j] for j in confirmed)} the larger exact-model error has this "
              f"reason: {mech}. On the other joints these runs do not confirm it.", ""]
    else:
        L += ["These runs do not single out slave damping reflected through k_f as the reason "
              "for the exact model's larger error.", ""]
    return L


def _sweep_text(num: dict[str, Any]) -> list[str]:
    sw = [r for r in num["mismatch_sweep_end_effector"] if not (r["smcspo_diverged"] or r["pid_diverged"])]
    if not sw:
        return []
    below = sum(r["smcspo_max_error_deg"] < r["pid_max_error_deg"] for r in sw)
    ratios = [r["slave_inertia_ratio"] for r in sw]
    return [f"Over slave inertia x{min(ratios):g}-x{max(ratios):g} the SMCSPO maximum error spans "
            f"{_range([r['smcspo_max_error_deg'] for r in sw])} deg and PID's "
            f"{_range([r['pid_max_error_deg'] for r in sw])} deg; SMCSPO is below PID at {below} of "
            f"{len(sw)} ratios.", ""]


def report_markdown(num: dict[str, Any], wall_s: float) -> str:
    """The report, as Markdown; figures referenced as ``figNN.png`` beside it."""
    t4 = num["table4"]
    pert = num["perturbation"]
    pid = num["pid_comparison"]["rows"]
    tg = num["targets"]
    L = []
    L += ["# SMCSPO bilateral teleoperation: reproduction of the paper's Section 6", "",
          "Electronics 2018, *Estimated Reaction Force-Based Bilateral Control between 3DOF "
          "Master and Hydraulic Slave Manipulators for Dismantlement*. Produced by "
          f"`smcspo reproduce --slave {num['slave_model']}` in {wall_s:.1f} s. Every number "
          "below is in `summary.json`.", "",
          "## Imperfections on in every run (unless marked *exact model*)", ""]
    L += [f"- {s}" for s in num["imperfections"]]
    if num.get("diverged_runs"):
        L += [f"- **Diverged runs**: {', '.join(num['diverged_runs'])}."]
    L += ["", "## Targets", ""]

    def verdict(d):
        return ", ".join(f"{LABELS[j]}: {'met' if ok else '**missed**'}" for j, ok in d.items())
    L += [f"- Simulated maximum error at most the paper's (0.62, 0.41, 1.3 deg): {verdict(tg['max_error_at_most_paper'])}.",
          f"- SMCSPO's error below PID's on every joint: {verdict(tg['smcspo_below_pid'])}.",
          f"- Contact estimate RMS error at most 5 % of the peak contact torque: {verdict(tg['contact_estimate_rms_at_most_5pct'])}.",
          ""]
    L += ["## Table 4: maximum master-slave error and maximum trajectory", "",
          "Written to `table4.csv`.", "",
          _table(t4, ["joint", "paper_max_error_deg", "sim_max_error_deg",
                      "paper_max_trajectory_deg", "sim_max_trajectory_deg",
                      "paper_t_max_error_s", "sim_t_max_error_s", "target_met"]), ""]
    L += ["### What the master-slave error is made of", "",
          _table(num["error_budget"], ["joint", "run", "max_error_deg", "t_max_error_s",
                                       "master_observer_deg", "reference_lag_deg",
                                       "slave_tracking_deg", "channel_share_pct",
                                       "max_slave_tracking_deg"]), ""]
    L += _budget_text(num)
    L += ["## Experiments", ""]
    for stem, cap in FIGURES.items():
        L += [f"### {stem}: {cap}", "", f"![{stem}]({stem}.png)", ""]
        if stem in ("fig12", "fig17", "fig22"):
            r = next(x for x in t4 if x["joint"] == {"fig12": "end_effector", "fig17": "link2",
                                                       "fig22": "base"}[stem])
            L += [f"Paper: max {r['paper_max_error_deg']:g} deg at {r['paper_t_max_error_s']:g} s. "
                  f"Simulation: {r['sim_max_error_deg']:.3g} deg at {r['sim_t_max_error_s']:.3g} s.", ""]
    L += ["## Perturbation (experiments 2 and 4)", "",
          "Paper maxima and times beside the simulation's; the simulation also knows the true "
          "reaction torque (the paper had no force sensor). Written to `perturbation.csv`.", "",
          _table(pert, ["joint", "paper_master_max_Nm", "paper_master_t_s", "sim_master_max_Nm",
                        "sim_master_t_s", "paper_slave_max_Nm", "paper_slave_t_s",
                        "sim_slave_max_Nm", "sim_slave_t_s", "sim_true_tau_e_max_Nm",
                        "sim_true_tau_e_t_s", "rms_tau_e_error_contact_Nm",
                        "rms_tau_e_error_contact_pct", "exact_model_rms_tau_e_error_contact_pct",
                        "contact_episodes", "contact_touches"]), ""]
    L += _contact_text(num)
    L += ["## PID against SMCSPO (Fig. 10)", "",
          f"PID on the slave, tuned to the same closed-loop bandwidth as the SMCSPO design "
          f"(three poles of the model plant at -{PID_BANDWIDTH:g} 1/s: kp = 3 l^2 J_s, "
          "ki = l^3 J_s, kd = max(0, 3 l J_s - B_s), clipped to 0 where the plant's own damping "
          "exceeds it), derivative filtered (5 ms), integrator clamped and frozen in "
          "saturation. Same operator motion, same plant, same imperfections, same master, "
          "force reflection and x_d. Written to `pid_comparison.csv`.", "",
          _table(pid, ["joint", "smcspo_max_error_deg", "pid_max_error_deg", "smcspo_rms_error_deg",
                       "pid_rms_error_deg", "smcspo_max_slave_tracking_deg",
                       "pid_max_slave_tracking_deg", "exact_smcspo_max_error_deg",
                       "exact_pid_max_error_deg"]), ""]
    L += _pid_text(num)
    L += ["### Exact model against mismatch", "",
          "SMCSPO, free-motion experiments: the exact model, each mismatch factor put back "
          "alone, the imperfect run, the imperfect run without force reflection, and the exact "
          "model with the master's damping lowered as the reflected slave damping deficit "
          "lowers it.", "",
          _table(num["exact_vs_mismatch"], ["joint", "run", "max_error_deg", "max_tau_h_Nm"]), ""]
    L += _mismatch_text(num)
    if num["mismatch_sweep_end_effector"]:
        L += ["Mismatch sweep, end effector (slave inertia ratio true/model, other imperfections as above):", "",
              _table(num["mismatch_sweep_end_effector"]), ""]
    else:
        L += ["No slave-inertia sweep on this slave model: its true/model ratio belongs to the "
              "identified model (the physical slave's parameters are the plant).", ""]
    L += _sweep_text(num)
    L += ["## Combined run (Fig. 23)", "",
          _table([{"joint": j, **v} for j, v in num["combined_max_trajectory"].items()]), ""]
    L += ["## Table 3 (gain check)", ""]
    t3 = num["table3"]
    for j in ("end_effector", "link2", "base"):
        s = t3["slave"][j]
        L += [f"- {LABELS[j]} (alpha3 = {s['alpha3']:g}, K = {s['K']:g}): observer alone (eq. 31) "
              f"{'stable' if s['stable'] else '**unstable**'}, poles {_poles(s['observer_poles'])}; "
              f"closed loop with the plant's damping {'stable' if s['closed_loop_stable'] else 'unstable'}, "
              f"poles {_poles(s['closed_loop_poles'])}; eq. 28 (K >= k1^2/eps0 = 1521) "
              f"{'satisfied' if s['eq28_satisfied'] else 'fails'}."]
    pp = t3["pole_placement_alpha3"]
    L += [f"- Pole-placement alpha3 = sqrt(13/3) leaves a slow closed-loop pole at "
          f"{pp['end_effector']['closed_loop_poles'][0][0]:.3g} (end effector) and "
          f"{pp['link2']['closed_loop_poles'][0][0]:.3g} (2nd link) 1/s, which may be why the "
          "authors raised alpha3.",
          "- On the master's light plant alpha3 = 10 is "
          f"{'unstable' if not t3['master']['link2']['observer_stable_with_plant'] else 'stable'} "
          "with the master's damping; the master SPO uses lambda_d = 13.", ""]
    L += ["## Departures from the printed paper", ""]
    L += [f"- {d}" for d in num["departures"]]
    L += ["", "## Files", "",
          "`fig10.png` .. `fig23.png`, `table4.csv`, `perturbation.csv`, `pid_comparison.csv`, "
          "`summary.json`, `report.md`, `report.html`.", ""]
    return "\n".join(L)


def _inline(text: str) -> str:
    t = html.escape(text, quote=False)
    t = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", t)
    t = re.sub(r"\*(.+?)\*", r"<em>\1</em>", t)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", t)


def markdown_to_html(md: str, images: dict[str, bytes]) -> str:
    """A self-contained HTML page from the report's Markdown subset (headings, lists,
    tables, images as base64 ``data:`` URIs, paragraphs)."""
    body: list[str] = []
    lines = md.split("\n")
    i = 0
    while i < len(lines):
        ln = lines[i]
        if ln.startswith("#"):
            level = len(ln) - len(ln.lstrip("#"))
            body.append(f"<h{level}>{_inline(ln[level:].strip())}</h{level}>")
        elif ln.startswith("!["):
            m = re.match(r"!\[(.*?)\]\((.*?)\)", ln)
            src = m.group(2)
            data = base64.b64encode(images[src]).decode("ascii")
            body.append(f'<p><img alt="{html.escape(m.group(1))}" src="data:image/png;base64,{data}"></p>')
        elif ln.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip("|").split("|")])
                i += 1
            out = ["<table>", "<tr>" + "".join(f"<th>{_inline(c)}</th>" for c in rows[0]) + "</tr>"]
            out += ["<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in rows[2:]]
            body.append("\n".join(out + ["</table>"]))
            continue
        elif ln.startswith("- "):
            items = []
            while i < len(lines) and lines[i].startswith("- "):
                items.append(f"<li>{_inline(lines[i][2:])}</li>")
                i += 1
            body.append("<ul>" + "".join(items) + "</ul>")
            continue
        elif ln.strip():
            body.append(f"<p>{_inline(ln)}</p>")
        i += 1
    style = ("body{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.4}"
             "table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #999;"
             "padding:2px 6px}img{max-width:100%}code{background:#eee}")
    return ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>smcspo reproduce</title>"
            f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def referenced_figures(md: str) -> list[str]:
    """The figure files a report names (``![..](figNN.png)``)."""
    return re.findall(r"!\[.*?\]\((.*?)\)", md)


# ------------------------------------------------------------------------ entry point


def reproduce(out: str | Path = "results", *, slave: str = "identified",
              progress: Callable[[str], None] = print) -> dict[str, Any]:
    """Run everything on the slave model ``slave`` (:data:`SLAVE_MODELS`) and write the
    report into ``out``; returns ``summary.json``'s content."""
    import pandas as pd

    slave_overrides(slave)  # refuse an unknown model before running anything
    t0 = time.perf_counter()
    out = Path(out)
    runs = run_experiments(progress, slave=slave)
    diverged = [k for k, r in runs.items() if k not in EXPECTED_DIVERGENCE
                and (r.diverged if isinstance(r, Probe) else r.divergence is not None)]
    num = numbers(runs, slave=slave)
    num["diverged_runs"] = diverged
    progress("[4/4] figures and report")
    images: dict[str, bytes] = {}
    for stem, fig in make_figures(runs).items():
        path = write_figure(out / f"{stem}.png", fig)
        images[f"{stem}.png"] = path.read_bytes()
    write_table(out / "table4.csv", pd.DataFrame(num["table4"])[
        ["joint", "paper_max_error_deg", "sim_max_error_deg",
         "paper_max_trajectory_deg", "sim_max_trajectory_deg"]])
    write_table(out / "perturbation.csv",
                pd.DataFrame([{k: v for k, v in r.items() if k != "episodes"} for r in num["perturbation"]]))
    write_table(out / "pid_comparison.csv", pd.DataFrame(num["pid_comparison"]["rows"]))
    wall = time.perf_counter() - t0
    num["wall_time_s"] = round(wall, 2)
    md = report_markdown(num, wall)
    write_text(out / "report.md", md)
    write_text(out / "report.html", markdown_to_html(md, images))
    write_json(out / "summary.json", num)
    progress(f"wrote {out}/ ({wall:.1f} s)")
    return num


def _cli(args: argparse.Namespace) -> int:
    num = reproduce(args.out, slave=args.slave,
                    progress=lambda s: print(s, file=sys.stderr, flush=True))
    for r in num["table4"]:
        print(f"{r['joint']:13s} max error {r['sim_max_error_deg']:.3f} deg "
              f"(paper {r['paper_max_error_deg']}), max trajectory "
              f"{r['sim_max_trajectory_deg']:.1f} deg (paper {r['paper_max_trajectory_deg']:g})")
    return 0


def add_cli(sub) -> None:
    """Register ``smcspo reproduce [--out DIR] [--slave MODEL]``."""
    p = sub.add_parser("reproduce", help="run the paper's experiments and write the report",
                       description="Run the paper's six experiments and the PID comparison; "
                                   "write figures, Table 4, summary.json and report.md/.html.")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--slave", default="identified", choices=sorted(SLAVE_MODELS),
                   help="slave plant model every run uses (default identified: Table 2, eq. 48)")
    p.set_defaults(handler=_cli)
