"""The paper's experiments on the physical slave (``smcspo reproduce --slave hydraulic``).

:func:`hydraulic_overrides` switches any paper scenario to ``slave.model =
"hydraulic"``: the physical plant of :mod:`smcspo.world.hydraulics` replaces the
identified model, so the slave's true/model ratios of ``[mismatch]`` no longer apply
(the physics is the true plant; the controllers keep Table 2). Everything else (sensor
noise and quantisation, master mismatch, impedance, gains) is left as the scenario has
it. :func:`run_paper_hydraulic` runs the Table 4 and contact scenarios on it.
"""

from __future__ import annotations

from typing import Any, Mapping

from smcspo.paper import TABLE4

#: Paper scenarios with their Table 4 maximum error [deg] (``None``: not in Table 4).
PAPER_SCENARIOS: dict[str, tuple[str, float | None]] = {
    "paper/end-effector": ("end_effector", TABLE4["end_effector"].max_error_deg),
    "paper/link2": ("link2", TABLE4["link2"].max_error_deg),
    "paper/base": ("base", TABLE4["base"].max_error_deg),
    "paper/end-effector-contact": ("end_effector", None),
    "paper/link2-contact": ("link2", None),
}


def hydraulic_overrides(extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Scenario overrides that put the paper scenarios on the hydraulic slave.

    ``extra`` (dotted keys, e.g. ``{"hydraulic.interface.gravity_compensation": False}``)
    is merged last.
    """
    out: dict[str, Any] = {
        "slave.model": "hydraulic",
        # the physical model is the true slave: no identified-model mismatch on top
        "mismatch.slave_inertia": 1.0,
        "mismatch.slave_damping": 1.0,
    }
    out.update(extra or {})
    return out


def run_paper_hydraulic(scenarios=None, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Run paper scenarios on the hydraulic slave; per scenario the joint's maximum
    tracking error [deg] against Table 4, the contact estimate metrics and wall time."""
    from smcspo.config import load_scenario
    from smcspo.sim.engine import simulate

    out: dict[str, Any] = {}
    for name in scenarios or PAPER_SCENARIOS:
        joint, table4 = PAPER_SCENARIOS[name]
        r = simulate(load_scenario(name, overrides=hydraulic_overrides(extra)))
        m = r.summary()[joint]
        out[name] = {
            "joint": joint, "max_abs_error_deg": m["max_abs_error_deg"],
            "table4_max_error_deg": table4,
            "within_table4": None if table4 is None else m["max_abs_error_deg"] <= table4,
            "rms_tau_e_error_contact_pct": m["rms_tau_e_error_contact_pct"],
            "max_abs_tau_e_error_contact_pct": m.get("max_abs_tau_e_error_contact_pct"),
            "max_abs_tau_e_Nm": m["max_abs_tau_e_Nm"],
            "diverged": r.divergence is not None, "wall_time_s": r.wall_time_s,
        }
    return out
