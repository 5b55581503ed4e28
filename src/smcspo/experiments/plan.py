"""The plan of runs: every simulation the reproduction report needs.

The six experiments of the paper's Section 6 (built-in scenarios ``paper/*``,
imperfections on); the PID baseline of Fig. 10 on the same scenarios (same operator
motion, plant and imperfections, only ``controller.kind`` changed) and both controllers
on the exact model; and the diagnostics: the error budget of the free-motion runs
(:mod:`smcspo.experiments.probe`), each mismatch factor alone on the exact model, the
slave inertia sweep, the contact variants and ``k_f = 1``; Table 4 over the mismatch
draws of the built-in sweep :data:`ROBUST_SWEEP`, with each desired trajectory of
:data:`REFERENCES`. :func:`run_experiments` makes them all on one slave model of
:data:`SLAVE_MODELS`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

from smcspo.config import load_scenario
from smcspo.errors import ScenarioError
from smcspo.experiments.hydraulic import hydraulic_overrides
from smcspo.experiments.probe import probe_loop
from smcspo.paper import TABLE3
from smcspo.sim.engine import simulate
from smcspo.paper import JOINTS
from smcspo.sweep.spec import load_spec

__all__ = [
    "CONTACT",
    "CONTACT_VARIANTS",
    "EXACT_OVERRIDES",
    "EXPECTED_DIVERGENCE",
    "EXPERIMENTS",
    "FREE_MOTION",
    "MISMATCH_FACTORS",
    "PID_BANDWIDTH",
    "PID_OVERRIDES",
    "REFERENCES",
    "ROBUST_SWEEP",
    "SCENARIO",
    "SLAVE_MODELS",
    "SWEEP_INERTIA",
    "Experiment",
    "RunSummary",
    "net_master_damping",
    "robust_draws",
    "run_experiments",
    "slave_overrides",
]


#: Slave models the reproduction can run on: name -> scenario overrides applied to
#: every run (the run's own overrides, e.g. the exact model's, are applied after them
#: and win on a shared key). ``"identified"``: Table 2's linear model (eq. 48), as the
#: ``paper/*`` scenarios state it. ``"hydraulic"``: the physical slave of
#: :mod:`smcspo.world.hydraulics` (:func:`smcspo.experiments.hydraulic.hydraulic_overrides`);
#: its *exact model* runs keep that plant and drop only the master mismatch and the
#: sensor imperfections.
SLAVE_MODELS: dict[str, dict[str, Any]] = {
    "identified": {"slave.model": "identified"},
    "hydraulic": hydraulic_overrides(),
}

#: PID bandwidth [1/s]: the SPO/SMC design bandwidth lambda_d = 13 of Table 3
#: (k1 = 3 lambda_d, k2 = 3 lambda_d^2, c = lambda_d), so both controllers are asked for
#: the same closed-loop speed.
PID_BANDWIDTH = TABLE3.lambda_d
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

#: The slave's desired trajectories compared (``controller.reference``,
#: :mod:`smcspo.control.reference`); the paper scenarios use the first.
REFERENCES = ("filtered", "direct")
#: Table 4 over model mismatch of both signs: the built-in sweep (``smcspo sweep``)
#: whose draws (``run_values(0 .. runs-1)``) every free-motion experiment is run with,
#: once per reference of :data:`REFERENCES`; identified slave only (its true/model
#: ratios are what is drawn).
ROBUST_SWEEP = "table4-mismatch"

#: Runs made to show an unstable loop (not a failure of the reproduction when they
#: diverge, or, bounded by the devices' end stops, are thrown onto them), with what each
#: demonstrates.
EXPECTED_DIVERGENCE = {"kf_one": "the k_f = 1 demonstration: the slave's damping deficit "
                                 "reflected as negative damping on the master"}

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
#: Contact experiments per joint.
CONTACT = {"end_effector": "exp2", "link2": "exp4"}


@dataclass(frozen=True)
class RunSummary:
    """A run kept as its summary only (the many draws of the robust Table 4): the
    scenario, the divergence (``None`` if none), the drawn values (dotted override keys),
    :meth:`smcspo.sim.result.Result.summary`'s content and the wall time of loading and
    running it [s]."""

    scenario: Any
    divergence: Any
    values: dict[str, Any]
    metrics: dict[str, Any]
    wall_s: float

    def summary(self) -> dict[str, Any]:
        return self.metrics


def robust_draws() -> list[dict[str, Any]]:
    """The varied values of every run of :data:`ROBUST_SWEEP`, by ``run_id`` (the
    sweep's own drawing, :meth:`smcspo.sweep.SweepSpec.run_values`), each with the
    sweep's fixed ``[set]`` overrides."""
    spec = load_spec(ROBUST_SWEEP)
    return [spec.overrides(spec.run_values(i)) for i in range(spec.n_runs)]


def slave_overrides(slave: str) -> dict[str, Any]:
    """The scenario overrides of a slave model of :data:`SLAVE_MODELS`."""
    if slave not in SLAVE_MODELS:
        raise ScenarioError("<reproduce>", "slave",
                            f"must be one of {', '.join(sorted(SLAVE_MODELS))}, got {slave!r}")
    return dict(SLAVE_MODELS[slave])


def run_experiments(progress: Callable[[str], None] = print, *,
                    slave: str = "identified",
                    overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run every simulation the report needs on the slave model ``slave``; returns the
    results (:class:`smcspo.sim.result.Result`, or :class:`Probe` for ``probe_*``) by key.
    ``overrides`` (dotted keys, e.g. the tuned gains of ``smcspo tune``'s ``best.toml``)
    apply to every run after the slave model's and before the run's own."""
    base_ov = {**slave_overrides(slave), **(overrides or {})}
    runs: dict[str, Any] = {}

    def scenario(name: str, overrides: dict | None):
        return load_scenario(name, overrides={**base_ov, **(overrides or {})})

    def announce(message: str) -> None:
        progress(f"  {message} ...")

    def sim(key: str, label: str, name: str, overrides: dict | None = None):
        t0 = time.perf_counter()
        r = simulate(scenario(name, overrides), progress=announce)
        took = time.perf_counter() - t0 - (r.compile_time_s if r.compiled else 0.0)
        progress(f"  {label:44s} {name:28s} {took:5.2f} s"
                 + (f" (+ compile {r.compile_time_s:.1f} s)" if r.compiled else "")
                 + _divergence_note(key, r.divergence, r.summary()))
        runs[key] = r

    def probe(key: str, label: str, name: str, overrides: dict | None = None):
        t0 = time.perf_counter()
        p = probe_loop(scenario(name, overrides), progress=announce)
        progress(f"  {label:44s} {name:28s} {time.perf_counter() - t0:5.2f} s"
                 + _divergence_note(key, "" if p.diverged else None))
        runs[key] = p

    progress(f"[1/5] the six experiments (imperfections on, slave model '{slave}')")
    for ex in EXPERIMENTS:
        sim(ex.key, ex.key, ex.scenario)
    progress("[2/5] PID baseline (Fig. 10), and both controllers on the exact model")
    for joint, key in FREE_MOTION.items():
        name = SCENARIO[key]
        sim(f"pid_{key}", f"pid {joint}", name, PID_OVERRIDES)
        sim(f"exact_{key}", f"smcspo {joint}, exact model", name, EXACT_OVERRIDES)
        sim(f"exact_pid_{key}", f"pid {joint}, exact model", name,
            {**EXACT_OVERRIDES, **PID_OVERRIDES})
    progress("[3/5] diagnostics")
    for joint, key in FREE_MOTION.items():
        name = SCENARIO[key]
        probe(f"probe_{key}", f"error budget smcspo {joint}", name)
        probe(f"probe_pid_{key}", f"error budget pid {joint}", name, PID_OVERRIDES)
        probe(f"probe_exact_{key}", f"error budget smcspo {joint}, exact", name, EXACT_OVERRIDES)
    # each desired trajectory on the free-motion and contact experiments, as given and
    # exact: "ref_<reference>_<run>" is the run itself where that is the scenario's own
    for ref in REFERENCES:
        ref_ov = {"controller.reference": ref}
        for joint, key in FREE_MOTION.items():
            name = SCENARIO[key]
            for run, label, ov in ((key, joint, {}), (f"exact_{key}", f"{joint}, exact model",
                                                      EXACT_OVERRIDES)):
                pk = f"probe_{key}" if run == key else f"probe_{run}"
                if runs[run].scenario.controller.reference == ref:
                    runs[f"ref_{ref}_{run}"], runs[f"ref_{ref}_{pk}"] = runs[run], runs[pk]
                else:
                    sim(f"ref_{ref}_{run}", f"{label}, reference {ref}", name, {**ov, **ref_ov})
                    probe(f"ref_{ref}_{pk}", f"error budget {label}, reference {ref}", name,
                          {**ov, **ref_ov})
        for joint, key in CONTACT.items():
            if runs[key].scenario.controller.reference == ref:
                runs[f"ref_{ref}_{key}"] = runs[key]
            else:
                sim(f"ref_{ref}_{key}", f"contact {joint}, reference {ref}", SCENARIO[key], ref_ov)
    for joint, key in FREE_MOTION.items():
        name = SCENARIO[key]
        sc = runs[key].scenario
        j = JOINTS.index(joint)
        for f in MISMATCH_FACTORS:
            sim(f"factor_{key}_{f}", f"{joint}, exact + {f} only", name,
                {**EXACT_OVERRIDES, f"mismatch.{f}": list(getattr(sc.mismatch, f))})
        sim(f"nokf_{key}", f"{joint}, force reflection off (k_f = 0)", name,
            {"impedance.force_scale": 0.0})
        bd = net_master_damping(sc, j)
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
    sim("kf_one", "end effector, k_f = 1 (expected unstable)", "paper/end-effector",
        {"impedance.force_scale": 1.0})
    # Table 4 over the mismatch draws; a physical slave has no true/model ratio to draw
    draws = robust_draws() if slave == "identified" else []
    progress(f"[4/5] Table 4 over {len(draws)} mismatch draws ({ROBUST_SWEEP}), "
             f"{len(REFERENCES)} references"
             + ("" if draws else f": none on slave model '{slave}'"))
    for ref in REFERENCES:
        for joint, key in FREE_MOTION.items():
            t0 = time.perf_counter()
            n_div = 0
            for i, values in enumerate(draws):
                t1 = time.perf_counter()
                r = simulate(scenario(SCENARIO[key], {**values, "controller.reference": ref}))
                runs[f"robust_{ref}_{key}_{i}"] = RunSummary(
                    r.scenario, r.divergence, values, r.summary(), time.perf_counter() - t1)
                n_div += r.divergence is not None
            if draws:
                progress(f"  {f'{joint}, reference {ref}, {len(draws)} draws':44s} "
                         f"{SCENARIO[key]:28s} {time.perf_counter() - t0:5.2f} s"
                         + (f"  {n_div} DIVERGED" if n_div else ""))
    return runs


def first_end_stop(summary: dict | None) -> tuple[float, str] | None:
    """``(time [s], joint)`` of a run's first press of an end stop, or None."""
    hits = [(summary[j]["first_end_stop_s"], j) for j in JOINTS
            if summary and summary[j].get("first_end_stop_s") is not None]
    return min(hits) if hits else None


def _divergence_note(key: str, divergence: Any, summary: dict | None = None) -> str:
    """What a run's progress line says of its divergence (or, with its ``summary``, of
    being thrown onto an end stop): a run of :data:`EXPECTED_DIVERGENCE` is labelled as
    the demonstration it is."""
    expected = EXPECTED_DIVERGENCE.get(key)
    if divergence is None:
        stop = first_end_stop(summary)
        if expected and stop is not None:
            return (f"  thrown onto the {stop[1]}'s end stop at {stop[0]:.3g} s, as expected "
                    f"({expected})")
        return "  stayed stable, though expected not to (see the report)" if expected else ""
    what = f": {divergence}" if str(divergence) else ""
    if expected:
        return f"  diverged, as expected ({expected}){what}"
    return f"  DIVERGED{what}"


def net_master_damping(sc, j: int) -> float:
    """``B_d - k_f (1 - r_B) B_s`` of joint ``j``: the master impedance's damping minus the
    negative damping that the slave's damping deficit (true/model ratio ``r_B``) reflects
    through ``k_f`` [N m s/rad]."""
    return float(sc.impedance.damping[j] - sc.impedance.force_scale[j]
                 * (1.0 - sc.mismatch.slave_damping[j]) * sc.slave.damping[j])
