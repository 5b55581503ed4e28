"""Commissioning of the hydraulic slave (issue 18, part 3): what an engineer measures on
the machine before operation, written as what the slave station then believes
(``[hydraulic.interface.model]``, an override file for ``simulate --overrides``).

The slave station's interface inverts *its own* model of the valve-cylinder bridge
(:mod:`smcspo.control.interface`); by default that model is the datasheet (a centred
null, the datasheet's leakage), whatever the machine as built has. Commissioning finds,
per cylinder joint, with only what the real controller has (the measured angles, with
the scenario's sensor noise and quantisation, and its own commands; no pressures, which
Table 1's rig does not measure):

1. **Experiment** (one run of the closed-loop hold of :func:`smcspo.identify.excite`,
   both cylinder joints at once; the base is held still). The joint is held by
   ``u = tau_g(y) + kp (th0 - y) + exc`` (``kp = D_s HOLD_GAIN``; ``tau_g`` the
   station's gravity model) and the interface's linear map to volts (no rate estimate).

   a. *Small steps* (``STEP_S``): around mid-range, ``exc`` a train of steps of
      ``+-D_s STEP_AMPLITUDE`` (``STEP_AMPLITUDE / HOLD_GAIN`` = 1.9 deg at rest) with
      pseudo-random dwell times.
   b. *Holds at several angles* (``HOLD_FRACTIONS`` of the joint range, ``HOLD_S`` each,
      the set point ramped between them): the mean valve command and angle over the last
      ``HOLD_AVERAGE_S`` of each hold, where the joint stands still.

2. **Leakage and flow gain, from the steps**, by indirect inference against the
   station's model of the machine: eq. 48 (``J y'' + D y' + c = u``) is fitted by
   output error (:func:`smcspo.identify.fit_eq48`) to the measured steps, and to the same
   experiment run on the *model* of the machine (the plant equations with the believed
   parameters, the same noise draw). In the valve-cylinder bridge linearised at the
   centred spool (A9-A13; :func:`smcspo.hydraulic_params.centred_bridge`) the joint's
   time constant ``J/D`` goes as the leakage ``c_leak`` (``D = r^2 (A1^2 + A2^2)/(2
   c_leak)`` plus the seal friction) and its speed per volt ``1/D`` (input ``u``) as the
   land's flow gain ``k_q``, independently of the leakage (``x'/xv = k_q (A1 + A2)/(A1^2 +
   A2^2)``). So ``(log c_leak, log q_rated)`` is moved until the model's
   ``(log J/D, log D)`` equal the machine's: Broyden's method from that Jacobian
   (``STEP_TAU_EXPONENT``), ``ITERATIONS`` model runs, the null and mass of step 3
   refitted before each. The model error of eq. 48 on the oil column is the same in both
   fits and cancels; what the iteration fits is the machine's own valve-cylinder model.
3. **Null and gravity, from the holds.** Standing still, the bridge is in steady flow
   with the piston at rest (A7 with ``p' = x' = 0``, friction 0), so that the spool holds
   the link's gravity: ``F(V/u_max + xv_null) r(th) = M g L f(th)`` (eq. 3-4; ``F`` the
   believed steady bridge, :func:`smcspo.control.interface.steady_bridge_force`, with the
   leakage and flow gain of step 2; the hold's residual drift, a line fitted to the
   angle, is taken into the bridge's steady flow and friction,
   :func:`smcspo.control.interface.bridge_command_volts`). ``xv_null`` and ``M`` minimise the difference of the
   predicted and the measured hold command over the holds (least squares).

Uncertainty: 95 % half-widths. Of the leakage and flow gain, from the output-error fit's
intervals of ``J`` and ``D`` on the machine's data (:func:`smcspo.identify.fit_eq48`);
of the null and mass, from the hold fit's residual and Jacobian.

Functions never print; the CLI (``smcspo commission``) formats.
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

import numpy as np

from smcspo.paper import JOINTS, N_JOINTS

#: The cylinder joints commissioned, in the order of the ``[link2, end_effector]`` keys.
CYLINDERS = ("link2", "end_effector")
#: Hold loop ``kp = D_s HOLD_GAIN`` [rad/s] (closed-loop pole near ``-HOLD_GAIN``).
HOLD_GAIN = 3.0
#: Steps: amplitude ``D_s STEP_AMPLITUDE`` [rad/s of eq. 48's u], dwell times drawn
#: uniformly in ``STEP_DWELL_S`` [s], total length ``STEP_S`` [s].
STEP_AMPLITUDE = 0.1
STEP_DWELL_S = (0.3, 1.2)
STEP_S = 12.0
#: Holds: angles as fractions of the joint's range, length of each hold [s], of the ramp
#: of the set point into it [s], and of the stretch at its end that is averaged [s].
HOLD_FRACTIONS = (0.15, 0.325, 0.5, 0.675, 0.85)
HOLD_S = 5.0
HOLD_RAMP_S = 1.0
HOLD_AVERAGE_S = 1.5
#: Iterations of step 2 (each runs the experiment once on the model).
ITERATIONS = 12
#: Start of the iteration's slope ``d log tau / d log c_leak`` of the step fit: 0.5,
#: measured on the default slave (the hold's spool is off-centre, so tau does not go
#: as c_leak itself); the iteration (Broyden) corrects it. Largest step, log units.
STEP_TAU_EXPONENT = 0.5
MAX_LOG_STEP = 1.0
#: Largest drift of the angle over a hold's averaged stretch, deg/s, for it to count as
#: standing still (reported; a hold above it is flagged).
STILL_DEG_PER_S = 0.05
#: The keys of ``[hydraulic.interface.model]`` commissioning writes.
KEYS = ("null_offset", "leakage_m3_per_s_Pa", "rated_flow_lpm", "link_mass_kg")


@dataclass(frozen=True)
class JointCommission:
    """What commissioning found for one cylinder joint (each with its 95 % half-width)."""

    null_offset: float
    """Valve null, fraction of full opening."""
    null_offset_ci95: float
    leakage_m3_per_s_Pa: float
    leakage_ci95: float
    rated_flow_lpm: float
    rated_flow_ci95: float
    link_mass_kg: float
    link_mass_ci95: float
    believed_before: dict[str, float]
    """The same keys as the station believed them before commissioning."""
    hold_angles_deg: tuple[float, ...]
    hold_volts: tuple[float, ...]
    hold_residual_V: tuple[float, ...]
    """Measured minus predicted hold command, V."""
    hold_drift_deg_per_s: tuple[float, ...]
    step_fit: dict[str, float]
    """eq. 48 fitted to the machine's steps and to the model's at the end: J, D."""


@dataclass(frozen=True)
class Commission:
    """The result of :func:`commission`."""

    scenario: str
    joints: dict[str, JointCommission]
    history: list[dict[str, Any]] = field(default_factory=list)
    """Per iteration and joint, the leakage and flow gain and the model's step fit."""

    def overrides(self) -> dict[str, list[float]]:
        """The dotted ``hydraulic.interface.model.*`` keys to give ``simulate``."""
        return {f"hydraulic.interface.model.{k}": [getattr(self.joints[n], k) for n in CYLINDERS]
                for k in KEYS}


# ------------------------------------------------------------------------- experiment


def _schedule(sc, run, seed: int):
    """The experiment's set points ``th0`` (n, 3) [rad], excitation ``exc`` (n, 3) [u],
    and per cylinder joint the hold windows ``[(i0, i1), ...]`` (period indices)."""
    spo = run.slave["spo"]
    lo = np.radians(np.asarray(sc.slave.min_deg, float))
    hi = np.radians(np.asarray(sc.slave.max_deg, float))
    mid = np.where(hi - lo > math.pi, lo + math.radians(45.0), 0.5 * (lo + hi))
    dt = run.dt
    n_step = int(round(STEP_S / dt))
    n_hold = int(round(HOLD_S / dt))
    n = n_step + n_hold * len(HOLD_FRACTIONS)
    th0 = np.tile(mid, (n, 1))
    exc = np.zeros((n, N_JOINTS))
    rng = np.random.default_rng(seed + 1)
    k, sign = 0, 1.0
    while k < n_step:
        m = int(round(rng.uniform(*STEP_DWELL_S) / dt))
        exc[k:min(k + m, n_step)] = sign
        k, sign = k + m, -sign
    windows = []
    for j in range(N_JOINTS):
        if JOINTS[j] not in CYLINDERS:
            exc[:, j] = 0.0
            continue
        exc[:n_step, j] *= spo["B"][j] * STEP_AMPLITUDE
        prev = mid[j]
        for i, f in enumerate(HOLD_FRACTIONS):
            target = lo[j] + f * (hi[j] - lo[j])
            i0 = n_step + i * n_hold
            ramp = int(round(HOLD_RAMP_S / dt))
            th0[i0:i0 + ramp, j] = prev + (target - prev) * np.arange(1, ramp + 1) / ramp
            th0[i0 + ramp:i0 + n_hold, j] = target
            prev = target
    nav = int(round(HOLD_AVERAGE_S / dt))
    windows = [(n_step + (i + 1) * n_hold - nav, n_step + (i + 1) * n_hold)
               for i in range(len(HOLD_FRACTIONS))]
    return th0, exc, n_step, windows


def run_experiment(sc, seed: int = 0) -> dict[str, Any]:
    """Run the commissioning experiment (module docstring, step 1) on the scenario's
    slave; returns the time ``t`` (n,), measured angles ``y`` (n, 3) [rad], the station's
    ``u`` (n, 3) and valve commands ``volts`` (n, 3) [V], the steps' length ``n_step`` and
    the hold windows."""
    from smcspo.control.interface import actuator_command
    from smcspo.errors import ScenarioError
    from smcspo.identify import _start_state, excite
    from smcspo.sim.compile import compile_scenario

    run = compile_scenario(sc)
    th0, exc, n_step, windows = _schedule(sc, run, seed)
    n = th0.shape[0]
    kp = run.slave["spo"]["B"] * HOLD_GAIN
    x = _start_state(run, th0[0])
    noise = np.random.default_rng(seed).standard_normal((n, N_JOINTS))
    y = np.zeros((n, N_JOINTS))
    u = np.zeros((n, N_JOINTS))
    w = run.world
    done = excite(w.P, run.slave, w.cyl, w.sup, np.zeros((0, 5)), x, th0, kp, exc, noise,
                  run.dt, run.nsub, run.tol, y, u)
    if done < n:
        raise ScenarioError(sc.source_file, "slave", f"the commissioning experiment diverged "
                            f"at t = {done * run.dt:.3f} s")
    volts = np.zeros((n, N_JOINTS))
    itf = run.slave["interface"]
    for j in (JOINTS.index(c) for c in CYLINDERS):
        volts[:, j] = [actuator_command(itf[j], uk, yk) for uk, yk in zip(u[:, j], y[:, j])]
    return {"t": np.arange(n) * run.dt, "y": y, "u": u, "volts": volts, "n_step": n_step,
            "windows": windows, "run": run}


# ------------------------------------------------------------------------------- fits


def _step_fit(exp, j: int):
    """eq. 48 fitted by output error to the steps of joint ``j`` (u less the station's
    gravity model, as :func:`smcspo.identify.identify` does)."""
    from smcspo.identify import fit_eq48

    n = exp["n_step"]
    spo = exp["run"].slave["spo"]
    y = exp["y"][:n, j]
    ug = spo["g_amp"][j] * np.cos(y + spo["g_phase"][j])
    return fit_eq48(exp["t"][:n], y, exp["u"][:n, j] - ug)


def _belief(sc) -> dict[str, list[float]]:
    """The station's belief of the keys commissioning writes, ``{key: [link2, ee]}``."""
    from smcspo import hydraulic_params as hp
    from smcspo.control.compile import interface_machine

    m, _, _ = interface_machine(sc)
    out: dict[str, list[float]] = {k: [] for k in KEYS}
    for name in CYLINDERS:
        jp = getattr(m, name)
        out["null_offset"].append(jp.valve.xv_bias)
        out["leakage_m3_per_s_Pa"].append(jp.valve.c_leak)
        out["rated_flow_lpm"].append(jp.valve.q_rated / hp.LPM)
        out["link_mass_kg"].append(jp.link.M)
    return out


def model_overrides(sc, belief: Mapping[str, list[float]]) -> dict[str, Any]:
    """Overrides that make scenario ``sc``'s plant the station's model of the machine with
    ``belief`` (``{key: [link2, ee]}``): the plant's datasheet keys set to it, and the
    plant's variations (``[hydraulic.variation]``, ``[hydraulic.oil]``,
    :func:`smcspo.hydraulic_params.as_built`) at their neutral values.

    The one place that says which plant keys the model takes. The variations are the
    machine's own departure from its datasheet, which the controller does not know: left
    in, the model would carry them (a ``leakage_factor`` of 2 would double the believed
    leakage once more). The oil is put at its reference temperature, where the
    datasheet's laminar coefficients hold; what the temperature does to the leakage is
    then in the commissioned leakage, and what it does to the bypass and the seal
    friction (not commissioned) is left as a model error."""
    oil = sc.hydraulic.oil if sc.hydraulic is not None else None
    out = {"hydraulic.valve.null_offset": list(belief["null_offset"]),
           "hydraulic.valve.leakage_m3_per_s_Pa": list(belief["leakage_m3_per_s_Pa"]),
           "hydraulic.valve.rated_flow_lpm": list(belief["rated_flow_lpm"]),
           "hydraulic.links.mass_kg": list(belief["link_mass_kg"]),
           "hydraulic.variation.null_drift": [0.0, 0.0],
           "hydraulic.variation.flow_gain_factor": [1.0, 1.0],
           "hydraulic.variation.leakage_factor": [1.0, 1.0]}
    if oil is not None:
        out["hydraulic.oil.temperature_C"] = oil.reference_temperature_C
    return out


def _hold_fit(sc, exp, belief, k: int):
    """Null and link mass of cylinder ``k`` from the holds (module docstring, step 3),
    with the leakage and flow gain of ``belief``. Returns ``(null, mass, ci_null, ci_mass,
    angles, volts, residual, drift)``."""
    from scipy.optimize import least_squares

    from smcspo.control.compile import as_scenario, slave_params
    from smcspo.control.interface import bridge_command_volts

    name = CYLINDERS[k]
    j = JOINTS.index(name)
    trial = as_scenario(sc, {f"hydraulic.interface.model.{key}": list(belief[key])
                             for key in ("leakage_m3_per_s_Pa", "rated_flow_lpm", "link_mass_kg")})
    P = slave_params(trial)
    rec = P["interface"][j]
    g_amp, g_phase = float(P["spo"]["g_amp"][j]), float(P["spo"]["g_phase"][j])
    M0 = belief["link_mass_kg"][k]
    dt = float(exp["t"][1] - exp["t"][0])
    th, V, drift = [], [], []
    for i0, i1 in exp["windows"]:
        yy = exp["y"][i0:i1, j]
        th.append(float(yy.mean()))
        V.append(float(exp["volts"][i0:i1, j].mean()))
        drift.append(float(np.degrees(np.polyfit(np.arange(i1 - i0) * dt, yy, 1)[0])))
    th, V = np.array(th), np.array(V)
    om = np.radians(drift)  # what is left of the motion: its steady flow is in the bridge

    def predicted(p):
        b, M = p
        tau = g_amp * (M / M0) * np.cos(th + g_phase)
        return np.array([bridge_command_volts(rec, T, a, w, rec["ps"], rec["pt"])
                         for T, a, w in zip(tau, th, om)]) - rec["u_max"] * b

    sol = least_squares(lambda p: predicted(p) - V, [belief["null_offset"][k], M0],
                        x_scale=[1e-3, max(M0, 1.0)], method="lm")
    res = sol.fun
    dof = max(len(V) - 2, 1)
    s2 = float(res @ res) / dof
    try:
        cov = s2 * np.linalg.inv(sol.jac.T @ sol.jac)
        ci = 1.96 * np.sqrt(np.diag(cov))
    except np.linalg.LinAlgError:
        ci = np.array([np.inf, np.inf])
    return (float(sol.x[0]), float(sol.x[1]), float(ci[0]), float(ci[1]),
            tuple(np.degrees(th)), tuple(V), tuple(-res), tuple(drift))


def commission(scenario, *, overrides: Mapping[str, Any] | None = None, seed: int = 0,
               iterations: int = ITERATIONS) -> Commission:
    """Commission the scenario's hydraulic slave (module docstring).

    Parameters
    ----------
    scenario : Scenario, path or built-in name, with ``slave.model = "hydraulic"``
    overrides : dotted-key scenario overrides
    seed : sensor-noise seed (the model's runs take the same draw)
    iterations : fixed-point iterations of the leakage and flow gain

    Returns
    -------
    Commission
    """
    from smcspo.control.compile import as_scenario
    from smcspo.errors import ScenarioError

    sc = as_scenario(scenario, overrides)
    if sc.slave.model != "hydraulic":
        raise ScenarioError(sc.source_file, "slave.model",
                            f"commissioning measures the physical slave's valves and links; "
                            f"slave.model is {sc.slave.model!r}, allowed: 'hydraulic' (e.g. "
                            "--set 'slave.model=\"hydraulic\"' --set mismatch.slave_inertia=1 "
                            "--set mismatch.slave_damping=1)")
    before = _belief(sc)
    belief = {k: list(v) for k, v in before.items()}
    machine = run_experiment(sc, seed)
    meas = {name: _step_fit(machine, JOINTS.index(name)) for name in CYLINDERS}
    history: list[dict[str, Any]] = []
    model_fit: dict[str, Any] = {}
    holds: dict[str, Any] = {}
    # Broyden's method per joint on x = (log c_leak, log q_rated) -> the step fits'
    # f = (log tau_model/tau_meas, log D_model/D_meas); the start Jacobian is the centred
    # bridge's (tau ~ c_leak^0.5 at the operating point, measured; D ~ 1/q_rated)
    B = {name: np.diag([STEP_TAU_EXPONENT, -1.0]) for name in CYLINDERS}
    last: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for _ in range(iterations):
        for k, name in enumerate(CYLINDERS):
            holds[name] = _hold_fit(sc, machine, belief, k)
            belief["null_offset"][k], belief["link_mass_kg"][k] = holds[name][:2]
        model = run_experiment(as_scenario(sc, model_overrides(sc, belief)), seed)
        step = {}
        for k, name in enumerate(CYLINDERS):
            f_meas, f_model = meas[name], _step_fit(model, JOINTS.index(name))
            model_fit[name] = f_model
            step[name] = {key: belief[key][k] for key in KEYS}
            step[name].update(J_model=f_model.J, D_model=f_model.D, J_meas=f_meas.J,
                              D_meas=f_meas.D)
            x = np.log([belief["leakage_m3_per_s_Pa"][k], belief["rated_flow_lpm"][k]])
            f = np.log([(f_model.J / f_model.D) / (f_meas.J / f_meas.D), f_model.D / f_meas.D])
            if name in last:
                dx, df = x - last[name][0], f - last[name][1]
                if dx @ dx > 0.0:
                    B[name] = B[name] + np.outer(df - B[name] @ dx, dx) / (dx @ dx)
            last[name] = (x, f)
            try:
                step_x = -np.linalg.solve(B[name], f)
            except np.linalg.LinAlgError:
                step_x = -f / np.diag(np.diag([STEP_TAU_EXPONENT, -1.0]))
            step_x = np.clip(step_x, -MAX_LOG_STEP, MAX_LOG_STEP)
            belief["leakage_m3_per_s_Pa"][k] = float(math.exp(x[0] + step_x[0]))
            belief["rated_flow_lpm"][k] = float(math.exp(x[1] + step_x[1]))
        history.append(step)
    for k, name in enumerate(CYLINDERS):
        holds[name] = _hold_fit(sc, machine, belief, k)
        belief["null_offset"][k], belief["link_mass_kg"][k] = holds[name][:2]
    joints = {}
    for k, name in enumerate(CYLINDERS):
        f = meas[name]
        rel_tau = math.hypot(f.J_ci95 / f.J, f.D_ci95 / f.D)
        b, M, ci_b, ci_M, ang, V, res, drift = holds[name]
        ci_c = rel_tau * belief["leakage_m3_per_s_Pa"][k]
        ci_q = f.D_ci95 / f.D * belief["rated_flow_lpm"][k]
        # the holds' null and mass lean on the leakage and flow gain: their intervals
        # carried through (one-sided finite differences), in quadrature with the fit's own
        for key, ci in (("leakage_m3_per_s_Pa", ci_c), ("rated_flow_lpm", ci_q)):
            moved = {kk: list(v) for kk, v in belief.items()}
            moved[key][k] += ci
            b2, M2 = _hold_fit(sc, machine, moved, k)[:2]
            ci_b, ci_M = math.hypot(ci_b, b2 - b), math.hypot(ci_M, M2 - M)
        joints[name] = JointCommission(
            null_offset=b, null_offset_ci95=ci_b,
            leakage_m3_per_s_Pa=belief["leakage_m3_per_s_Pa"][k],
            leakage_ci95=ci_c, rated_flow_lpm=belief["rated_flow_lpm"][k],
            rated_flow_ci95=ci_q,
            link_mass_kg=M, link_mass_ci95=ci_M,
            believed_before={key: before[key][k] for key in KEYS},
            hold_angles_deg=ang, hold_volts=V, hold_residual_V=res,
            hold_drift_deg_per_s=drift,
            step_fit={"J_meas": f.J, "D_meas": f.D, "J_model": model_fit[name].J,
                      "D_model": model_fit[name].D})
    return Commission(scenario=sc.name, joints=joints, history=history)


# ------------------------------------------------------------------------------ output


def overrides_toml(result: Commission, command: str) -> str:
    """The override file: a header saying what it is, then the dotted keys."""
    import tomli_w

    head = (f"# Commissioned by `{command}` (smcspo commission) on {result.scenario!r}:\n"
            "# what the slave station believes of its valves and links, measured from the\n"
            "# angles and the station's own commands. Use with simulate --overrides FILE.\n")
    return head + tomli_w.dumps(result.overrides())


def write_overrides(path, result: Commission, command: str):
    """Write :func:`overrides_toml` to ``path`` atomically (:func:`smcspo.io.atomic_write`)."""
    from smcspo.io import atomic_write

    text = overrides_toml(result, command)
    return atomic_write(path, lambda tmp: tmp.write_text(text))


def _cli(args) -> int:
    import json
    import shlex
    from pathlib import Path

    from smcspo.config.cli import load_with_overrides

    sc = load_with_overrides(args.scenario, args)
    result = commission(sc, seed=args.seed)
    command = "smcspo commission " + " ".join(shlex.quote(a) for a in sys.argv[2:])
    out = Path(args.out) if args.out else Path("commission.toml")
    write_overrides(out, result, command)
    if args.json:
        print(json.dumps({k: asdict(v) for k, v in result.joints.items()}, indent=2))
    else:
        rows = (("null_offset", "null_offset_ci95", "{:+.5f}", "{:.1e}", ""),
                ("leakage_m3_per_s_Pa", "leakage_ci95", "{:.4e}", "{:.1e}", " m^3/(s Pa)"),
                ("rated_flow_lpm", "rated_flow_ci95", "{:.3f}", "{:.2g}", " l/min"),
                ("link_mass_kg", "link_mass_ci95", "{:.3f}", "{:.2g}", " kg"))
        for name, jc in result.joints.items():
            print(f"{name}:")
            for key, ci, fmt, cfmt, unit in rows:
                v, was = getattr(jc, key), jc.believed_before[key]
                print(f"  {key:20s} {fmt.format(v)} +/- {cfmt.format(getattr(jc, ci))}{unit}"
                      f"   (believed before: {fmt.format(was)})")
            still = max(abs(d) for d in jc.hold_drift_deg_per_s)
            print(f"  holds at {', '.join(f'{a:.1f}' for a in jc.hold_angles_deg)} deg; "
                  f"residual {max(abs(r) for r in jc.hold_residual_V):.2g} V, drift "
                  f"{still:.2g} deg/s" + ("" if still <= STILL_DEG_PER_S
                                          else "  (NOT STILL: a hold moved)"),
                  file=sys.stderr)
    print(f"wrote {out} (use: smcspo simulate {args.scenario} --overrides {out})",
          file=sys.stderr)
    return 0


def add_cli(sub) -> None:
    from smcspo.cli import examples
    from smcspo.config.cli import add_overrides_option, add_set_option

    p = sub.add_parser(
        "commission", help="measure the hydraulic slave's valve nulls, leakage, flow gain "
                           "and link masses; write them as the controller's belief",
        description="Run the commissioning experiment on the scenario's hydraulic slave "
                    "(small steps, holds at several angles), with only the measured angles "
                    "and the controller's commands, and write what was found as an override "
                    "file of [hydraulic.interface.model] keys for 'simulate --overrides'.",
        **examples("smcspo commission paper/end-effector-contact --set 'slave.model="
                   "\"hydraulic\"' --set mismatch.slave_inertia=1 --set "
                   "mismatch.slave_damping=1 --set hydraulic.valve.null_offset=0.01 "
                   "--out commission.toml",
                   "smcspo simulate paper/end-effector-contact --set 'slave.model="
                   "\"hydraulic\"' --set mismatch.slave_inertia=1 --set "
                   "mismatch.slave_damping=1 --set hydraulic.valve.null_offset=0.01 "
                   "--overrides commission.toml"))
    p.add_argument("scenario", help="a scenario .toml file or a built-in name "
                                    "(slave.model = \"hydraulic\")")
    p.add_argument("--out", metavar="FILE",
                   help="the override file to write (default commission.toml)")
    p.add_argument("--json", action="store_true", help="print the findings as JSON")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    add_set_option(p)
    add_overrides_option(p)
    p.set_defaults(handler=_cli)
