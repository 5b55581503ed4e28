"""Does an alternative engine reproduce smcspo's trajectories? One named tolerance each.

The check compares, period by period over the alternative's horizon, the master and
slave angles (in degrees) and the estimated reaction torque ``tau_e_hat`` (relative to
its peak) against smcspo's own run of the same scenario. A benchmark whose alternative
fails it reports ``agrees = false`` and its timing is void.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from smcspo.sim.params import LOG_SIGNALS


class Tolerance(NamedTuple):
    """Largest accepted deviation: angles [deg] and ``tau_e_hat`` relative to its peak."""

    angle_deg: float
    tau_rel: float


#: Engines with smcspo's discretisation of the controller (one forward-Euler step of each
#: observer and of ``x_d`` per period) and a world of RK4 in ``nsub`` substeps throughout.
#: smcspo steps the world's linear parts exactly (masters with the hand, the slave clear
#: of contact), where RK4 at h = 1e-4 s is exact to round-off, and takes the same RK4
#: substeps in contact: measured at most 8e-14 deg and 8e-13 of the peak torque.
SAME_DISCRETISATION = Tolerance(angle_deg=1e-8, tau_rel=1e-8)
#: ``solve_ivp`` integrates the world adaptively (RK45, rtol 1e-10) instead of by fixed
#: RK4 substeps: about 1e-11 deg in free motion; across a contact's kink smcspo's fixed
#: substeps are the less accurate side: 3.4e-5 deg and 1.4e-4 of the peak torque after
#: 0.15 s of contact with 10 substeps, 3.4e-6 deg with 40 and 1e-7 deg with 160 (measured
#: on the test's contact case; the same at rtol 1e-12). A wrong engine (10 % damping,
#: 10 % master inertia, 5 % alpha3, the former RK4 observer) deviates by 1e-2 deg or
#: more within 0.3 s.
ADAPTIVE_WORLD = Tolerance(angle_deg=1e-4, tau_rel=1e-3)

TOLERANCES = {"python": SAME_DISCRETISATION, "numpy": SAME_DISCRETISATION,
              "control": SAME_DISCRETISATION, "scipy": ADAPTIVE_WORLD}


class Agreement(NamedTuple):
    ok: bool
    angle_dev_deg: float
    tau_dev_rel: float
    tolerance: Tolerance

    def __str__(self) -> str:
        verdict = "agrees" if self.ok else "DISAGREES"
        return (f"{verdict}: max |d theta| {self.angle_dev_deg:.2e} deg (tol "
                f"{self.tolerance.angle_deg:g}), max |d tau_e_hat|/peak {self.tau_dev_rel:.2e} "
                f"(tol {self.tolerance.tau_rel:g})")


def reference_log(result, n_steps: int | None = None) -> np.ndarray:
    """smcspo's ``theta_m, theta_s, tau_e_hat`` as ``(n, 3, 3)`` (period, signal, joint)."""
    idx = [LOG_SIGNALS.index(s) for s in ("theta_m", "theta_s", "tau_e_hat")]
    log = result.log[:, idx, :]
    return log if n_steps is None else log[:n_steps]


def check_agreement(reference: np.ndarray, alternative: np.ndarray,
                    tolerance: Tolerance) -> Agreement:
    """Compare two ``(n, 3, 3)`` logs of the same periods (see :func:`reference_log`)."""
    n = min(len(reference), len(alternative))
    if n == 0 or len(reference) != len(alternative):
        return Agreement(False, np.inf, np.inf, tolerance)
    ref, alt = reference[:n], alternative[:n]
    if not np.all(np.isfinite(alt)):
        return Agreement(False, np.inf, np.inf, tolerance)
    ang = float(np.degrees(np.max(np.abs(alt[:, :2] - ref[:, :2]))))
    peak = float(np.max(np.abs(ref[:, 2])))
    tau = float(np.max(np.abs(alt[:, 2] - ref[:, 2]))) / max(peak, 1e-12)
    return Agreement(ang <= tolerance.angle_deg and tau <= tolerance.tau_rel, ang, tau, tolerance)
