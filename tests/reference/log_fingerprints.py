"""Fingerprints of the logs of every built-in scenario, to hold a refactoring to the same
results.

``python tests/reference/log_fingerprints.py OUT.npz`` runs every case of :func:`cases`
and stores, per case: the SHA-256 of the log's bytes (bit identity), each column's peak
``max |value|``, and every 50th row of the log (for a tolerance check when the bits
differ). The stored file ``log_fingerprints.npz`` was written by the code before the
stations redesign (issue 10), except five cases rewritten after issue 11 changed them on
purpose: ``examples/free-motion``, ``examples/contact-link2`` and its hydraulic case (the
preset's force scale, the base's eps0 and the direct reference for user scenarios),
``paper/end-effector pid`` and ``paper/link2-contact pid hydraulic`` (the PID gains
placed at the stated bandwidth); ``examples/hydraulic-pressure-feedback`` (issue 18) and
``examples/delayed-link2-contact`` (issue 13) were added to it as those examples were
written, each its own case only. ``tests/test_reference_logs.py`` checks the current code
against it. Only public API is used (``load_scenario``, ``simulate``, ``Result.signal``), so
the script runs against either version of the package.
"""

from __future__ import annotations

import hashlib
import sys

import numpy as np

#: Every ``ROW_STRIDE``-th row of a log is stored.
ROW_STRIDE = 50

PID = {"controller.kind": "pid", "controller.pid": {"bandwidth": [13.0, 13.0, 13.0]}}
HYDRAULIC = {"slave.model": "hydraulic", "mismatch.slave_inertia": 1.0,
             "mismatch.slave_damping": 1.0}


def cases() -> dict[str, tuple[str, dict]]:
    """``label -> (scenario name, overrides)``: every built-in scenario on the identified
    slave, the paper's on the hydraulic slave (adaptive and fixed RK4 steps), and the PID
    baseline on both."""
    import smcspo

    out: dict[str, tuple[str, dict]] = {}
    for name in smcspo.list_builtin():
        out[name] = (name, {})
    for name in ("paper/end-effector", "paper/link2", "paper/end-effector-contact",
                 "paper/link2-contact", "examples/contact-link2"):
        out[f"{name} hydraulic"] = (name, dict(HYDRAULIC))
    out["paper/link2-contact hydraulic rk4"] = (
        "paper/link2-contact", dict(HYDRAULIC, plant_integrator="rk4", plant_substeps=4))
    out["paper/end-effector pid"] = ("paper/end-effector", dict(PID))
    out["paper/link2-contact pid hydraulic"] = ("paper/link2-contact", dict(PID, **HYDRAULIC))
    out["paper/link2-contact ideal sensors"] = (
        "paper/link2-contact", {"sensors.noise_std_deg": 0.0, "sensors.resolution_deg": 0.0})
    return out


def fingerprint(log: np.ndarray) -> dict[str, np.ndarray]:
    """``sha256`` of the log's bytes, the peak of each column, every ``ROW_STRIDE``-th row."""
    log = np.ascontiguousarray(log, dtype=np.float64)
    digest = hashlib.sha256(log.tobytes()).hexdigest()
    return {"sha256": np.array(digest), "shape": np.array(log.shape),
            "peak": (np.abs(np.nan_to_num(log, nan=0.0)).max(axis=0) if log.shape[0]
                     else np.zeros(log.shape[1:])),
            "rows": log[::ROW_STRIDE].copy()}


#: The signals of the stored fingerprints, in their stored order (the log's rows when
#: they were written); signals added to the log since are not part of the fingerprint.
SIGNALS = ("theta_m", "theta_s", "tau_h", "tau_h_hat", "tau_e", "tau_e_hat",
           "perturbation_m", "perturbation_s", "u_m", "u_s")
HYDRAULIC_SIGNALS = ("p1", "p2", "spool", "valve_V")


def run_case(name: str, overrides: dict) -> np.ndarray:
    """The case's log as ``(period, signal, joint)`` over :data:`SIGNALS` (then
    :data:`HYDRAULIC_SIGNALS` on the hydraulic slave), read by name."""
    import smcspo

    r = smcspo.simulate(smcspo.load_scenario(name, overrides=overrides or None))
    names = SIGNALS + (HYDRAULIC_SIGNALS if r.hydraulic else ())
    return np.stack([np.stack([r.signal(n, j) for j in range(3)], axis=-1) for n in names],
                    axis=1)


def main(out: str) -> int:
    store: dict[str, np.ndarray] = {}
    for label, (name, ov) in cases().items():
        fp = fingerprint(run_case(name, ov))
        for k, v in fp.items():
            store[f"{label}|{k}"] = v
        print(f"{label}: {fp['sha256'][()][:12]} {tuple(fp['shape'])}", file=sys.stderr)
    np.savez_compressed(out, **store)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
