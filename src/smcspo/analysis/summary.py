"""Metrics of a run, as written to ``summary.json``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from smcspo.paper import JOINTS
from smcspo.sim.metrics import (
    N_H, N_R, R_ARG_ERR, R_FIRST_SAT, R_FIRST_STOP, R_LAST_CONTACT, R_MAX_DRIFT, R_MAX_ERR,
    R_MAX_EST_CONTACT, R_MAX_EST_FREE, R_MAX_PERT_M, R_MAX_PERT_S, R_MAX_TAU_CONTACT,
    R_MAX_TAU_E, R_MAX_TH_M, R_N_CONTACT, R_N_DIST, R_N_FREE, R_N_SAT, R_N_STOP_M,
    R_N_STOP_S, R_SQ_ERR, R_SQ_EST, R_SQ_EST_CONTACT, R_SQ_EST_FREE, R_SQ_TRANSP_CONTACT,
    reduce_log,
)
from smcspo.units import DEG
from smcspo.world.compile import end_stop_angles


def rms(a: np.ndarray) -> float:
    """Root mean square (0 for an empty array)."""
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else 0.0


def max_abs(a: np.ndarray) -> float:
    """Largest magnitude (0 for an empty array)."""
    return float(np.max(np.abs(a))) if a.size else 0.0


#: A command counts as saturated within this share of its limit.
SATURATION_RTOL = 1e-9
#: A run is ``saturated`` when a joint's command sat at its limit for at least this share
#: of the run: its errors and estimates then describe a loop out of control (issue 18).
SATURATED_SHARE = 0.1


def _pct(value, peak):
    return None if value is None or not peak > 0 else float(100.0 * value / peak)


class Metrics:
    """The metrics of :func:`joint_metrics`, accumulated chunk by chunk (:meth:`add`):
    a run streamed to disk is summarised without holding its log, with the numbers of
    the whole log in memory (the same reductions in the same order,
    :func:`smcspo.sim.metrics.accumulate_period`). A run that keeps no log
    (:func:`smcspo.sim.engine.simulate_summary`) has the kernel update the same
    accumulators (:meth:`kernel_arrays`) period by period. It also keeps the last
    :data:`SETTLE_WINDOW_S` of both devices' angles (:attr:`tail`), which
    :func:`final_oscillation` judges."""

    def __init__(self, sc, hydraulic: bool = False):
        self.sc = sc
        self.hydraulic = hydraulic
        #: periods added
        self.n = 0
        self.r = np.zeros((N_R, len(JOINTS)))
        self.k_f = np.asarray(sc.impedance.force_scale, float)
        #: the slave's input limit per joint [N m] and, hydraulic, the valves' [V]
        u_lim = np.broadcast_to(np.asarray(sc.slave.torque_limit_Nm, float),
                                (len(JOINTS),)).copy()
        if hydraulic and sc.hydraulic is not None:
            v_lim = np.asarray(sc.hydraulic.valve.command_limit_V, float)
        else:  # the default valves'
            from smcspo.hydraulic_params import ValveParams

            v_lim = np.full(2, ValveParams().u_max)
        #: end-stop angles [lo_s, hi_s, lo_m, hi_m] [rad], then the saturation thresholds
        #: of |u_s| [N m] and |valve_V| [V] (none on the base's valve row)
        self.stops = np.vstack([np.array(end_stop_angles(sc)),
                                (1.0 - SATURATION_RTOL) * u_lim,
                                np.concatenate([[np.inf], (1.0 - SATURATION_RTOL) * v_lim])])
        #: hydraulic extremes per cylinder joint (rows ``smcspo.sim.metrics.H_*``)
        self.h = np.zeros((0, len(JOINTS) - 1))
        if hydraulic:
            self.h = np.array([[-np.inf], [-np.inf], [np.inf], [np.inf], [-np.inf]]
                              ).repeat(len(JOINTS) - 1, axis=1)
        m = max(1, int(round(SETTLE_WINDOW_S / sc.dt_s)))
        #: (m, [theta_s, theta_m], joint): period k's angles at k % m
        self.ring = np.zeros((m, 2, len(JOINTS)))

    def kernel_arrays(self) -> tuple:
        """``(r, h, ring, k_f, stops)``: the accumulators and constants of
        :func:`smcspo.sim.metrics.accumulate_period`, updated in place."""
        return self.r, self.h, self.ring, self.k_f, self.stops

    @property
    def tail(self) -> np.ndarray:
        """``(periods, [theta_s, theta_m], joint)``: the last periods added, at most
        :data:`SETTLE_WINDOW_S` of them, oldest first."""
        m = self.ring.shape[0]
        if self.n <= m:
            return self.ring[: self.n].copy()
        i = self.n % m
        return np.concatenate([self.ring[i:], self.ring[:i]])

    def add(self, log: np.ndarray) -> None:
        """The next ``len(log)`` periods of the run's log."""
        if not len(log):
            return
        reduce_log(log, self.n, *self.kernel_arrays())
        self.n += len(log)

    def result(self, dt: float) -> dict[str, dict[str, Any]]:
        """``{joint: {metric: value}}`` over the periods added, ``dt`` the period [s]."""
        r, n = self.r, self.n
        k_f = self.k_f
        out: dict[str, dict[str, Any]] = {}
        for j, joint in enumerate(JOINTS):
            n_c = int(r[R_N_CONTACT, j])
            n_f = int(r[R_N_FREE, j])
            peak_c = float(r[R_MAX_TAU_CONTACT, j])
            rms_c = float(np.sqrt(r[R_SQ_EST_CONTACT, j] / n_c)) if n_c else None
            max_c = float(r[R_MAX_EST_CONTACT, j]) if n_c else None
            transp = float(np.sqrt(r[R_SQ_TRANSP_CONTACT, j] / n_c)) if n_c else None
            out[joint] = {
                "max_abs_error_deg": float(r[R_MAX_ERR, j]) / DEG,
                "t_max_abs_error_s": float(int(r[R_ARG_ERR, j]) * dt) if n else 0.0,
                "rms_error_deg": float(np.sqrt(r[R_SQ_ERR, j] / n)) / DEG if n else 0.0,
                "max_abs_theta_m_deg": float(r[R_MAX_TH_M, j]) / DEG,
                "max_abs_tau_e_Nm": float(r[R_MAX_TAU_E, j]),
                "rms_tau_e_error_Nm": float(np.sqrt(r[R_SQ_EST, j] / n)) if n else 0.0,
                "max_abs_perturbation_m_Nm": float(r[R_MAX_PERT_M, j]),
                "max_abs_perturbation_s_Nm": float(r[R_MAX_PERT_S, j]),
                "contact_s": float(n_c * dt),
                "last_contact_s": (float((r[R_LAST_CONTACT, j] - 1.0) * dt)
                                   if r[R_LAST_CONTACT, j] else None),
                "disturbance_s": float(r[R_N_DIST, j] * dt),
                "max_abs_tau_e_contact_Nm": peak_c if n_c else None,
                "rms_tau_e_error_contact_Nm": rms_c,
                "rms_tau_e_error_contact_pct": _pct(rms_c, peak_c),
                "max_abs_tau_e_error_contact_Nm": max_c,
                "max_abs_tau_e_error_contact_pct": _pct(max_c, peak_c),
                "transparency_rms_error_pct": _pct(transp, k_f[j] * peak_c),
                "free_tau_e_hat_max_Nm": float(r[R_MAX_EST_FREE, j]) if n_f else None,
                "free_tau_e_hat_rms_Nm": (float(np.sqrt(r[R_SQ_EST_FREE, j] / n_f))
                                          if n_f else None),
                "end_stop_s": float(r[R_N_STOP_S, j] * dt),
                "master_end_stop_s": float(r[R_N_STOP_M, j] * dt),
                "first_end_stop_s": (float((r[R_FIRST_STOP, j] - 1.0) * dt)
                                     if r[R_FIRST_STOP, j] else None),
                "saturated_s": float(r[R_N_SAT, j] * dt),
                "saturated_fraction": float(r[R_N_SAT, j] / n) if n else 0.0,
                "first_saturated_s": (float((r[R_FIRST_SAT, j] - 1.0) * dt)
                                      if r[R_FIRST_SAT, j] else None),
                "max_abs_tdpa_drift_deg": float(r[R_MAX_DRIFT, j]) / DEG,
            }
            if self.hydraulic and joint != "base":
                # physical slave: chamber pressures [bar abs] and valve command [V]
                h = self.h[:, j - 1] if n else np.full(N_H, np.nan)
                out[joint].update(max_p1_bar=float(h[0]) * 1e-5, max_p2_bar=float(h[1]) * 1e-5,
                                  min_p1_bar=float(h[2]) * 1e-5, min_p2_bar=float(h[3]) * 1e-5,
                                  max_abs_valve_V=float(h[4]))
        return out


def joint_metrics(result) -> dict[str, dict[str, Any]]:
    """Metrics of every joint (``{joint: {metric: value}}``): tracking error [deg],
    trajectory, torques and estimates [N*m], what the operator felt, end stops.

    - ``*_contact`` metrics are over the periods of contact (the obstacles' torque
      ``tau_contact`` non-zero, end stops included; ``contact_s`` long), ``None``
      without contact; their ``*_pct`` are in percent of the peak true external torque
      over contact. ``disturbance_s``: periods with an injected torque.
    - ``transparency_rms_error_pct``: the RMS over contact of ``tau_h - k_f tau_e``, the
      hand's torque on the master against the scaled reaction it should feel (eq. 40
      at rest), in percent of ``k_f`` times the peak contact torque.
    - ``last_contact_s``: the start of the last period in contact (None: never), which
      tells a contact held to the end of the run from one lost on the way.
    - ``max_abs_tdpa_drift_deg``: the largest offset TDPA's slave port put on the slave's
      reference (its position drift; 0 without TDPA).
    - ``free_tau_e_hat_max_Nm``, ``free_tau_e_hat_rms_Nm``: the reaction estimate the
      master reflects while the slave is free (no contact, no injected torque): felt by
      the operator as ``k_f tau_e_hat`` though nothing touches the slave.
    - ``saturated_s``, ``first_saturated_s``: time the slave's command sat at its limit
      (``u_s`` at ``slave.torque_limit_Nm``; on the hydraulic slave also the valve at
      its command limit, full opening) and when it first did (None: never);
      ``saturated_fraction``: ``saturated_s`` as a share of the periods summarised.
      :func:`run_summary` adds the joint's ``saturated`` flag (:func:`saturated`).
    - ``end_stop_s``, ``master_end_stop_s``: time pressed into an end stop (beyond the
      joint range by its ``end_stop_margin_deg``); ``first_end_stop_s``: when the slave
      or the master first pressed one (None: never).

    Hydraulic runs add the extreme chamber pressures and valve command of the cylinder
    joints. The reductions are one compiled pass over the log (a sweep computes this
    for every run).
    """
    m = Metrics(result.scenario, hydraulic=bool(getattr(result, "hydraulic", False)))
    m.add(result.log)
    return m.result(result.scenario.dt_s)


#: The final window in which a run is checked for a sustained oscillation [s] (at most
#: half the run).
SETTLE_WINDOW_S = 3.0
#: Peak-to-peak of the detrended angle, in the window's second half, above which an
#: oscillation counts [deg]: above the jitter that the sensors' noise and quantisation
#: (paper/*-contact: 0.009 deg noise, 0.00275 deg steps) leave in a settled loop.
LIMIT_CYCLE_PP_DEG = 0.02
#: An oscillation is sustained when its second half keeps at least this share of the
#: first half's peak-to-peak (a mode decaying slower than about 0.46 1/s).
LIMIT_CYCLE_KEEP = 0.5
#: ... and crosses its trend line at least this often in the second half (2 cycles).
LIMIT_CYCLE_CROSSINGS = 4


@njit(cache=True)
def _halves(y):
    """``(pp1, pp2, crossings)`` of the two halves of ``y`` (``h = y.size // 2`` samples
    each), each less its least-squares line: the peak-to-peak of the first and of the
    second half, and how often the second half changes sign (``np.signbit``, so that
    ``-0.0`` counts as negative). One compiled pass per half, nothing allocated: every
    run of a sweep calls this six times."""
    h = y.size // 2
    if h < 1:
        return 0.0, 0.0, 0
    pp1 = pp2 = 0.0
    crossings = 0
    for k in range(2):
        lo = k * h
        ym = 0.0
        for i in range(h):
            ym += y[lo + i]
        ym /= h
        xm = 0.5 * (h - 1)
        sxy = 0.0
        sxx = 0.0
        for i in range(h):
            x = i - xm
            sxy += x * (y[lo + i] - ym)
            sxx += x * x
        slope = sxy / sxx if h > 1 else 0.0
        r_min = np.inf
        r_max = -np.inf
        neg_prev = False
        for i in range(h):
            r = (y[lo + i] - ym) - slope * (i - xm)
            r_min = min(r_min, r)
            r_max = max(r_max, r)
            neg = math.copysign(1.0, r) < 0.0
            if k == 1 and i > 0 and neg != neg_prev:
                crossings += 1
            neg_prev = neg
        if k == 0:
            pp1 = r_max - r_min
        else:
            pp2 = r_max - r_min
    return pp1, pp2, crossings


def oscillation(y: np.ndarray, dt: float) -> tuple[bool, float, float]:
    """``(sustained, pp, hz)`` of a window's signal ``y`` [deg] sampled every ``dt``:
    whether it oscillates without settling (:func:`final_oscillation` gives the
    criterion), the peak-to-peak of its second half less its trend line, and the
    frequency of that half's crossings of its trend line (two per cycle)."""
    h = y.size // 2
    pp1, pp2, crossings = _halves(np.ascontiguousarray(y, dtype=np.float64))
    sustained = bool(pp2 > LIMIT_CYCLE_PP_DEG and pp2 >= LIMIT_CYCLE_KEEP * pp1
                     and crossings >= LIMIT_CYCLE_CROSSINGS)
    return sustained, float(pp2), crossings / (2.0 * h * dt)


def operator_still(sc, t0: float, t1: float) -> bool:
    """Whether the operator's intended motion is constant on ``[t0, t1]`` on every joint
    and no sine torque is injected there (a forced oscillation is no limit cycle)."""
    from smcspo.world.compile import operator_knots
    from smcspo.world.operator import intended_motion

    knot_t, knot_q, knot_n, knot_kind = operator_knots(sc)
    ts = np.linspace(t0, t1, 64)
    for j in range(knot_n.size):
        q = [intended_motion(knot_t[j], knot_q[j], knot_n[j], knot_kind[j], t)[0] for t in ts]
        if np.ptp(q) > 1e-12:
            return False
    for d in sc.disturbances:
        if d.kind == "sine" and d.start_s < t1 and (d.end_s is None or d.end_s > t0):
            return False
    return True


def final_window(sc, periods: int) -> tuple[float, float]:
    """``(t0, t1)`` [s]: the final window of a run of ``periods`` periods, its last
    :data:`SETTLE_WINDOW_S` (at most half the run)."""
    dt = sc.dt_s
    t_end = periods * dt
    return t_end - min(SETTLE_WINDOW_S, 0.5 * periods * dt), t_end


def final_oscillation(sc, tail: np.ndarray, periods: int, diverged: bool,
                      still: bool | None = None) -> dict[str, dict[str, Any]]:
    """Whether each joint ends in a sustained oscillation (a limit cycle), per joint:
    ``limit_cycle`` (``None`` where it cannot be judged: the run diverged, is shorter
    than 2 s, or the operator still moves, or a sine is injected in the final window),
    ``final_pp_deg`` (the larger, of slave and master, of the detrended peak-to-peak in
    the second half of the final window) and ``final_hz`` (its frequency).

    The final window is the last :data:`SETTLE_WINDOW_S` (at most half the run). A
    joint is in a limit cycle when the slave's or the master's angle, less its trend
    line, oscillates by more than :data:`LIMIT_CYCLE_PP_DEG` peak to peak in the
    window's second half, keeps :data:`LIMIT_CYCLE_KEEP` of its first half, and crosses
    its trend line :data:`LIMIT_CYCLE_CROSSINGS` times or more. A slow creep to rest is
    no oscillation (its trend line takes it out).
    ``tail``: the run's last periods of ``[theta_s, theta_m]`` per joint [rad]
    (:attr:`Metrics.tail`), ``periods`` the run's length; ``still``: the caller's
    :func:`operator_still` of the final window (see :func:`final_window`), None:
    computed here.
    """
    dt = sc.dt_s
    span = min(SETTLE_WINDOW_S, 0.5 * periods * dt)
    m = min(int(round(span / dt)), len(tail))
    t_end = periods * dt
    judged = (not diverged and span >= 1.0
              and (operator_still(sc, t_end - span, t_end) if still is None else still))
    out: dict[str, dict[str, Any]] = {}
    for j, joint in enumerate(JOINTS):
        if not judged:
            out[joint] = {"limit_cycle": None, "final_pp_deg": None, "final_hz": None}
            continue
        cycle, pp, hz = False, 0.0, 0.0
        for i in range(2):
            c, p, f = oscillation(tail[len(tail) - m:, i, j] / DEG, dt)
            cycle |= c
            if p > pp:
                pp, hz = p, f
        out[joint] = {"limit_cycle": cycle, "final_pp_deg": pp,
                      "final_hz": hz if pp > 0 else None}
    return out


def saturated(joint_summary: dict[str, Any], simulated_s: float) -> bool:
    """Whether a joint's command sat at its limit for :data:`SATURATED_SHARE` of the run
    or more (``simulated_s``: the run's simulated time, the periods summarised)."""
    t = joint_summary.get("saturated_s") or 0.0
    return bool(t > 0.0 and t >= SATURATED_SHARE * simulated_s)


#: TDPA's drift of the slave's reference above which a run warns [deg] (about 100 times
#: the paper's sensor noise: an offset the operator would see).
TDPA_DRIFT_WARN_DEG = 1.0


def warnings(summary: dict[str, Any]) -> list[str]:
    """The lines a run's summary warns about: a saturated command, a limit cycle, TDPA's
    position drift, end stops."""
    out = []
    for joint in JOINTS:
        m = summary[joint]
        if saturated(m, summary.get("simulated_s", np.inf)):
            out.append(f"{joint}: the slave's command sat at its limit for "
                       f"{m['saturated_s']:.3g} s of {summary['simulated_s']:.3g} s, from "
                       f"t = {m['first_saturated_s']:.3g} s (saturated): the loop was not "
                       "under control there and its errors and estimates do not describe "
                       "the controller (check the slave's gains, impedance and model)")
        if m.get("limit_cycle"):
            out.append(f"{joint}: the run ends in a sustained oscillation (limit cycle) of "
                       f"{m['final_pp_deg']:.3g} deg peak to peak at {m['final_hz']:.3g} Hz "
                       "with the operator still; the loop is not settled (try a smaller "
                       "impedance.force_scale, more impedance.damping or gentler slave "
                       "controller gains; smcspo stability)")
        if m.get("max_abs_tdpa_drift_deg", 0.0) > TDPA_DRIFT_WARN_DEG:
            out.append(f"{joint}: TDPA's position drift put the slave's reference up to "
                       f"{m['max_abs_tdpa_drift_deg']:.3g} deg off the master's: the slave "
                       "followed the master offset by that much and can miss or leave an "
                       "object (channel.tdpa_drift_rate_per_s sets the drift's compensation; "
                       "tdpa_drift_deg in the log)")
        for key, who in (("end_stop_s", "slave"), ("master_end_stop_s", "master")):
            if m.get(key):
                out.append(f"{joint}: the {who} was pressed into an end stop for "
                           f"{m[key]:.3g} s")
    return out


def summarize(result) -> dict[str, Any]:
    """The run's ``summary.json`` (:func:`run_summary`)."""
    sc = result.scenario
    m = Metrics(sc, hydraulic=bool(getattr(result, "hydraulic", False)))
    m.add(result.log)
    return run_summary(m, sc, periods=result.time.size, wall_time_s=result.wall_time_s,
                       divergence=result.divergence, plant_steps=result.plant_steps)


def run_summary(metrics: Metrics, sc, *, periods: int, wall_time_s: float,
                divergence=None, plant_steps=None,
                operator_still: bool | None = None) -> dict[str, Any]:
    """``summary.json`` from a run's :class:`Metrics`, its scenario and how it went:
    ``periods`` logged, kernel wall time, :class:`~smcspo.sim.engine.Divergence` or
    None, adaptive steps or None. One object per joint (with :func:`final_oscillation`
    and its ``saturated`` flag, :func:`saturated`), the run's figures, ``saturated``
    (any joint's), ``limit_cycle`` (any joint's; None where none was judged) and the
    ``warnings`` (:func:`warnings`). ``operator_still``: see
    :func:`final_oscillation`."""
    out: dict[str, Any] = metrics.result(sc.dt_s)
    osc = final_oscillation(sc, metrics.tail, periods, divergence is not None,
                            operator_still)
    for joint in JOINTS:
        out[joint].update(osc[joint])
    out.update({
        "scenario": sc.name,
        "slave_model": sc.slave.model,
        "duration_s": float(sc.duration_s),
        "simulated_s": float(periods * sc.dt_s),
        "control_rate_hz": float(sc.control_rate_hz),
        "plant_substeps": int(sc.plant_substeps),
        "seed": int(sc.seed),
        "wall_time_s": float(wall_time_s),
        "diverged": divergence is not None,
        "divergence": None if divergence is None else divergence.to_dict(),
    })
    if sc.slave.model == "hydraulic":  # the identified slave: exact steps, RK4 in contact
        out["plant_integrator"] = sc.plant_integrator
    if plant_steps is not None:
        acc, rej = plant_steps
        out["plant_tolerance"] = float(sc.plant_tolerance)
        out["plant_steps"] = {"accepted": acc, "rejected": rej,
                              "per_period": acc / max(periods, 1)}
    for joint in JOINTS:
        out[joint]["saturated"] = saturated(out[joint], out["simulated_s"])
    out["saturated"] = any(out[j]["saturated"] for j in JOINTS)
    cycles = [osc[j]["limit_cycle"] for j in JOINTS]
    out["limit_cycle"] = None if all(c is None for c in cycles) else any(bool(c) for c in cycles)
    out["warnings"] = warnings(out)
    return out


def normalise_master(a: np.ndarray) -> np.ndarray:
    """Eq. 49: ``(a - min a) / (max a - min a)``, in [0, 1]."""
    a = np.asarray(a, float)
    span = a.max() - a.min()
    return (a - a.min()) / span if span > 0 else np.zeros_like(a)


def normalise_slave(a: np.ndarray) -> np.ndarray:
    """Eq. 50: ``(a - max a) / (max a - min a)``, in [-1, 0]."""
    a = np.asarray(a, float)
    span = a.max() - a.min()
    return (a - a.max()) / span if span > 0 else np.zeros_like(a)
