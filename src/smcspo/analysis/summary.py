"""Metrics of a run, as written to ``summary.json``."""

from __future__ import annotations

from typing import Any

import numpy as np

from smcspo.sim.params import JOINTS
from smcspo.units import DEG



def rms(a: np.ndarray) -> float:
    """Root mean square (0 for an empty array)."""
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else 0.0


def max_abs(a: np.ndarray) -> float:
    """Largest magnitude (0 for an empty array)."""
    return float(np.max(np.abs(a))) if a.size else 0.0


def joint_metrics(result, joint: str) -> dict[str, Any]:
    """Metrics of one joint: tracking error [deg], trajectory, torques and estimates [N*m].

    ``*_contact`` metrics are over the periods where the true external torque is
    non-zero (``contact_s`` long); they are ``None`` when there is none. ``*_pct`` are
    in percent of the peak true external torque. Hydraulic runs add the extreme chamber
    pressures and valve command of the cylinder joints.
    """
    t = result.time
    err = result.signal("error", joint) / DEG
    th_m = result.signal("theta_m", joint) / DEG
    tau_e = result.signal("tau_e", joint)
    tau_e_hat = result.signal("tau_e_hat", joint)
    i_err = int(np.argmax(np.abs(err))) if err.size else 0
    active = tau_e != 0.0
    est_err = tau_e_hat - tau_e
    peak_contact = max_abs(tau_e)
    out = {
        "max_abs_error_deg": max_abs(err),
        "t_max_abs_error_s": float(t[i_err]) if t.size else 0.0,
        "rms_error_deg": rms(err),
        "max_abs_theta_m_deg": max_abs(th_m),
        "max_abs_tau_e_Nm": peak_contact,
        "rms_tau_e_error_Nm": rms(est_err),
        "max_abs_perturbation_m_Nm": max_abs(result.signal("perturbation_m", joint)),
        "max_abs_perturbation_s_Nm": max_abs(result.signal("perturbation_s", joint)),
        "contact_s": float(np.count_nonzero(active) * result.scenario.dt_s),
        "rms_tau_e_error_contact_Nm": rms(est_err[active]) if active.any() else None,
        "rms_tau_e_error_contact_pct": (100.0 * rms(est_err[active]) / peak_contact
                                        if active.any() and peak_contact > 0 else None),
        "max_abs_tau_e_error_contact_Nm": max_abs(est_err[active]) if active.any() else None,
        "max_abs_tau_e_error_contact_pct": (100.0 * max_abs(est_err[active]) / peak_contact
                                            if active.any() and peak_contact > 0 else None),
    }
    if getattr(result, "hydraulic", False) and joint != "base":
        # physical slave: chamber pressures [bar abs] and valve command [V]
        out["max_p1_bar"] = float(np.max(result.signal("p1", joint))) * 1e-5
        out["max_p2_bar"] = float(np.max(result.signal("p2", joint))) * 1e-5
        out["min_p1_bar"] = float(np.min(result.signal("p1", joint))) * 1e-5
        out["min_p2_bar"] = float(np.min(result.signal("p2", joint))) * 1e-5
        out["max_abs_valve_V"] = max_abs(result.signal("valve_V", joint))
    return out


def summarize(result) -> dict[str, Any]:
    """The run's ``summary.json``: one object per joint, then the run's figures."""
    sc = result.scenario
    out: dict[str, Any] = {j: joint_metrics(result, j) for j in JOINTS}
    out.update({
        "scenario": sc.name,
        "slave_model": sc.slave.model,
        "duration_s": float(sc.duration_s),
        "simulated_s": float(result.time.size * sc.dt_s),
        "control_rate_hz": float(sc.control_rate_hz),
        "plant_substeps": int(sc.plant_substeps),
        "seed": int(sc.seed),
        "wall_time_s": float(result.wall_time_s),
        "diverged": result.divergence is not None,
        "divergence": None if result.divergence is None else {
            "time_s": result.divergence.time_s, "joint": result.divergence.joint,
            "signal": result.divergence.signal},
    })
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
