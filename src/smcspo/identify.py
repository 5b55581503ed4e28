"""System identification of the slave: eq. 48, ``J x'' + D x' = u``, per joint.

The paper identified Table 2 on the rig by signal compression (its refs. 43-45).
:func:`identify` does the equivalent step on the simulated slave of a scenario (either
model):

1. **Excitation, closed loop.** Each joint in turn is held near the middle of its range
   by a low-gain proportional loop ``u = tau_g(y) + kp (th0 - y) + A chirp(t)``
   (``kp = D_s w_c`` with ``w_c = 1 rad/s``: the closed loop ``J s^2 + D s + kp`` of the
   model has one pole near ``-w_c``, the other near ``-D/J``), with a logarithmic chirp
   from 0.1 to 10 Hz of amplitude ``A = D_s * 0.05 rad/s`` (``A/kp`` = 2.9 deg at low
   frequency, less above ``w_c``). The other joints are held by the same loop without
   excitation. ``tau_g`` is the controllers' gravity model (``g_amp_s``); the input is
   the controllers' ``u_s`` (for the hydraulic slave ``valve_V = u_s / K_u + null_V``,
   base motor torque ``u_s / (eta n)``), measured with the scenario's sensors.
2. **Fit, output error** (:func:`fit_eq48`). The model ``1/(s (J s + D))`` driven by
   the logged ``u - tau_g(y) - c`` (held over each period: its exact zero-order-hold
   discretisation) is simulated from rest, and ``J``, ``D``, ``c`` (a constant offset,
   e.g. a valve null or the unequal-area force, reported) minimise the difference of the
   simulated and the measured angle, both through the same state-variable filter
   ``s F = w_f^3 s / (s + w_f)^3`` (``w_f = 2 pi 20 Hz``, bilinear; the filtered velocity,
   so that the model's free integrator and a slow drift do not enter), by
   ``scipy.optimize.least_squares`` (Levenberg-Marquardt) from an equation-error start.
   Why output error: sensor noise then enters only the residual, not a regressor, so
   it does not bias the estimate. The equation-error least squares on filtered
   derivatives this replaces (``J s^2 F y + D s F y + c = F (u - tau_g)``) has the
   noise in its ``s^2 F y`` column (errors in variables) and found J 27-31 % low with
   the paper's sensors on the exactly linear plant. The input ``u`` is the
   controller's own number, known exactly; it carries the noise back through the
   low-gain hold loop, about 0.3 % of the chirp, which the tests show to be harmless.
3. **Confidence intervals and fit quality.** 95 % half-widths ``1.96 sigma`` from the
   Jacobian ``G`` of the residual at the optimum, with the residual's autocorrelation
   (the filter colours it) taken into account: ``cov = (G'G)^-1 (sum_k w_k G' R_k G)
   (G'G)^-1``, Bartlett weights over ``HAC_LAG_S`` (Newey-West). Where eq. 48 does not
   describe the plant (the hydraulic slave's oil column), the interval says how well the
   data fix the best second-order fit, not how far that fit is from the physics.
   ``vaf = 100 (1 - var(residual)/var(filtered velocity))`` [%].

Functions never print; the CLI (``smcspo identify``) formats.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np
from numba import njit

from smcspo.control.interface import actuator_command
from smcspo.control.limits import saturate
from smcspo.models.gravity import gravity_torque
from smcspo.paper import JOINTS, N_JOINTS
from smcspo.sim.loop import period_scratch
from smcspo.sim.params import SLAVE_HYDRAULIC
from smcspo.world.hydraulic import integrate_hydraulic_world
from smcspo.world.identified import integrate_world
from smcspo.world.params import N_INTEG, N_X, X_OM_S, X_TH_S
from smcspo.world.sensors import measure

#: Excitation: chirp band [Hz], velocity scale of the amplitude [rad/s], hold bandwidth
#: [rad/s], length [s].
CHIRP_F0_HZ, CHIRP_F1_HZ = 0.1, 10.0
AMPLITUDE_RAD_S = 0.05
HOLD_BANDWIDTH = 1.0
DURATION_S = 40.0
#: Longest excitation accepted [s]: the chirp's band needs tens of seconds, an hour is
#: far beyond what the fit gains from.
MAX_DURATION_S = 3600.0
#: State-variable filter corner [Hz]; the first 1 s (filter transient) is not fitted.
FILTER_HZ = 20.0
SKIP_S = 1.0
#: Longest residual autocorrelation the confidence intervals allow for [s] (the 20 Hz
#: filter's response lasts some 50 ms; the rest covers model error, which lasts longer).
HAC_LAG_S = 0.2


@dataclass(frozen=True)
class JointFit:
    """Eq. 48 identified for one joint."""

    J: float
    """kg m^2 (in ``input_unit`` per rad/s^2)."""
    D: float
    """N m s/rad (in ``input_unit`` per rad/s)."""
    offset: float
    """Constant input offset the fit found, ``input_unit``."""
    vaf: float
    """Variance accounted for of the simulated filtered velocity, %."""
    J_ci95: float
    """95 % confidence half-width of ``J`` (module docstring, step 3)."""
    D_ci95: float
    input_unit: str
    J_model: float
    """The controllers' J_s (Table 2 in the paper preset)."""
    D_model: float
    amplitude: float
    """Chirp amplitude, ``input_unit``."""
    range_deg: tuple[float, float]
    """Excursion of the joint during the excitation, deg."""


@njit(cache=True)
def excite(Pw, Ps, cyl, sup, obstacles, x, th0, kp, exc, noise, dt, nsub, tol, ylog, ulog):
    """Run the closed-loop excitation in place; returns the periods completed.

    ``u_j = tau_g(y_j) + kp_j (th0[k, j] - y_j) + exc[k, j]`` saturated at the slave's input
    limit, held over the period, with the slave station's gravity model and actuator
    interface (``Ps``, linear map: no rate estimate); the world ``Pw``, ``cyl``, ``sup``;
    the master is left at rest (no hand motion, no input). ``th0`` (n, 3): the hold
    angle of each period [rad].
    """
    n = exc.shape[0]
    stage, work = period_scratch(nsub, x.shape[0])  # zeros: the hand rests
    integ = np.zeros(N_INTEG)
    u_m = np.zeros(N_JOINTS)
    u_s = np.zeros(N_JOINTS)
    cmd = np.zeros(N_JOINTS)
    no_disturbances = np.zeros((0, 7))
    for k in range(n):
        for j in range(N_JOINTS):
            p = Pw[j]
            ps = Ps[j]
            y = measure(x[X_TH_S + j], p.noise_std, p.resolution, noise[k, j])
            u = (gravity_torque(ps.spo.g_amp, ps.spo.g_phase, y) + kp[j] * (th0[k, j] - y)
                 + exc[k, j])
            u = saturate(u, ps.u_max)
            u_s[j] = u
            cmd[j] = actuator_command(ps.interface, u, y)
            ylog[k, j] = y
            ulog[k, j] = u
        if cyl is None:
            integrate_world(Pw, obstacles, no_disturbances, stage, x, u_m, u_s, k * dt, dt, nsub)
        else:
            integrate_hydraulic_world(Pw, cyl, sup, obstacles, no_disturbances, stage, x, integ,
                                      u_m, cmd, k * dt, dt, nsub, tol, work)
        for i in range(x.shape[0]):
            if not np.isfinite(x[i]):
                return k + 1
        for j in range(N_JOINTS):
            if abs(x[X_OM_S + j]) > Pw[j].om_max:
                return k + 1
    return n


def chirp(t: np.ndarray, f0: float = CHIRP_F0_HZ, f1: float = CHIRP_F1_HZ) -> np.ndarray:
    """Logarithmic sine sweep from ``f0`` to ``f1`` [Hz] over ``t``, unit amplitude."""
    T = t[-1] if t[-1] > 0 else 1.0
    k = math.log(f1 / f0)
    return np.sin(2.0 * math.pi * f0 * T / k * (np.exp(k * t / T) - 1.0))


def _svf(dt: float, w: float):
    """Bilinear discretisations of ``w^3 s^i / (s + w)^3``, i = 0, 1, 2."""
    from scipy.signal import cont2discrete

    den = np.poly([-w, -w, -w])
    out = []
    for num in ([w**3], [w**3, 0.0], [w**3, 0.0, 0.0]):
        b, a, _ = cont2discrete((num, den), dt, method="bilinear")
        out.append((np.ravel(b), np.ravel(a)))
    return out


@dataclass(frozen=True)
class Eq48Fit:
    """The output-error fit of eq. 48 to one logged excitation (:func:`fit_eq48`)."""

    J: float
    D: float
    offset: float
    """Constant input offset ``c`` in ``J y'' + D y' + c = u``, unit of ``u``."""
    vaf: float
    """Variance of the filtered velocity accounted for by the fitted model, %."""
    J_ci95: float
    """95 % confidence half-width of ``J`` (module docstring, step 3)."""
    D_ci95: float
    offset_ci95: float


def _equation_error(t, y, u, b, skip):
    """Equation-error least squares ``J s^2 F y + D s F y + c = F u`` (the start of the
    output-error fit; biased by sensor noise, module docstring)."""
    from scipy.signal import lfilter

    (b0, a0), (b1, a1), (b2, a2) = b
    fu = lfilter(b0, a0, u)
    fu = np.concatenate(([fu[0]], 0.5 * (fu[1:] + fu[:-1])))  # u held: the period's middle
    A = np.column_stack((lfilter(b2, a2, y)[skip], lfilter(b1, a1, y)[skip],
                         np.ones(int(skip.sum()))))
    (J, D, c), *_ = np.linalg.lstsq(A, fu[skip], rcond=None)
    return float(J), float(D), float(c)


def simulate_eq48(J: float, D: float, dt: float, u: np.ndarray) -> np.ndarray:
    """Angle of ``J y'' + D y' = u`` from rest at ``y = 0`` [rad], sampled at the
    period starts, for ``u`` held over each period (exact zero-order hold):
    ``v_k+1 = a v_k + (1 - a) u_k / D``, ``a = exp(-D dt / J)``, and the angle gains
    ``tau (1 - a) v_k + (dt - tau (1 - a)) u_k / D`` per period, ``tau = J / D``."""
    from scipy.signal import lfilter

    a = math.exp(-D * dt / J)
    g = (J / D) * (1.0 - a)
    v = lfilter([0.0, (1.0 - a) / D], [1.0, -a], u)
    dy = g * v + (dt - g) / D * u
    return np.concatenate(([0.0], np.cumsum(dy[:-1])))


def fit_eq48(t: np.ndarray, y: np.ndarray, u: np.ndarray, *, filter_hz: float = FILTER_HZ,
             skip_s: float = SKIP_S) -> Eq48Fit:
    """Output-error fit of ``J y'' + D y' + c = u`` (module docstring, steps 2-3).

    Parameters
    ----------
    t : (n,) array, uniform [s], the excitation starting from rest
    y : (n,) measured angle [rad] at ``t``
    u : (n,) input, held over ``[t_k, t_k+1)``
    filter_hz : corner of the state-variable filter [Hz]
    skip_s : initial stretch left out of the residual (the filter's transient) [s]

    Returns
    -------
    Eq48Fit
    """
    from scipy.optimize import least_squares
    from scipy.signal import lfilter

    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float) - float(y[0])
    u = np.asarray(u, dtype=float)
    dt = float(t[1] - t[0])
    filters = _svf(dt, 2.0 * math.pi * filter_hz)
    b1, a1 = filters[1]
    keep = t >= t[0] + skip_s
    v = lfilter(b1, a1, y)[keep]
    J0, D0, c0 = _equation_error(t, y, u, filters, keep)
    if not (J0 > 0.0 and D0 > 0.0):  # no usable start: take the excitation's own scale
        J0, D0 = 1.0, 1.0

    def residual(p):
        J, D, c = p
        return lfilter(b1, a1, simulate_eq48(J, D, dt, u - c))[keep] - v

    scale = np.array([J0, D0, max(abs(c0), 1e-3 * D0)])
    # J and D through their logarithms: both stay positive without bounds
    sol = least_squares(lambda q: residual((J0 * math.exp(q[0]), D0 * math.exp(q[1]),
                                            scale[2] * q[2])),
                        [0.0, 0.0, c0 / scale[2]], method="lm")
    J, D, c = J0 * math.exp(sol.x[0]), D0 * math.exp(sol.x[1]), scale[2] * sol.x[2]
    G = sol.jac * np.array([1.0 / J, 1.0 / D, 1.0 / scale[2]])  # d residual / d (J, D, c)
    ci = 1.96 * np.sqrt(np.diag(_hac_covariance(G, sol.fun, int(round(HAC_LAG_S / dt)))))
    vaf = 100.0 * (1.0 - np.var(sol.fun) / np.var(v)) if np.var(v) > 0 else 0.0
    return Eq48Fit(J=float(J), D=float(D), offset=float(c), vaf=float(vaf),
                   J_ci95=float(ci[0]), D_ci95=float(ci[1]), offset_ci95=float(ci[2]))


def _hac_covariance(G: np.ndarray, r: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West covariance of least-squares parameters with autocorrelated residuals
    ``r`` (n,) and Jacobian ``G`` (n, p): ``H S H``, ``H = (G'G)^-1``, ``S`` the
    Bartlett-weighted sum of ``sum_i g_i g_i-k'`` over lags ``0..lags``, ``g_i = G_i r_i``."""
    g = G * r[:, None]
    S = g.T @ g
    for k in range(1, min(lags, len(r) - 1) + 1):
        C = g[k:].T @ g[:-k]
        S += (1.0 - k / (lags + 1.0)) * (C + C.T)
    H = np.linalg.inv(G.T @ G)
    return H @ S @ H


def input_unit(sc, joint: str, K_u: float | None) -> str:
    """What the identified input ``u`` is, in words."""
    if sc.slave.model != "hydraulic":
        return "N m (u_s of eq. 48)"
    if joint == "base":
        return "N m at the joint (u_s; motor torque = u_s / (eta n))"
    return f"N m equivalent (u_s; valve_V = u_s / K_u + null_V, K_u = {K_u:.1f} N m/V)"


def identify(scenario, *, joint: str | None = None, overrides: Mapping[str, Any] | None = None,
             duration_s: float = DURATION_S, seed: int = 0) -> dict[str, JointFit]:
    """Excite the scenario's slave and fit eq. 48 per joint (module docstring).

    Parameters
    ----------
    scenario : Scenario, path or built-in name
    joint : one of ``JOINTS``, or None for all three (one excitation run each)
    overrides : dotted-key scenario overrides
    duration_s : length of each excitation [s]
    seed : sensor-noise seed

    Returns
    -------
    dict of joint name to :class:`JointFit`
    """
    from smcspo.errors import ScenarioError
    from smcspo.control.compile import as_scenario
    from smcspo.sim.compile import compile_scenario

    if (isinstance(duration_s, bool) or not isinstance(duration_s, (int, float))
            or not 1.0 <= duration_s <= MAX_DURATION_S):
        raise ScenarioError("<--duration>", "duration",
                            f"the excitation's length must be a number of seconds in "
                            f"[1, {MAX_DURATION_S:g}], got {duration_s!r}")
    sc = as_scenario(scenario, overrides)
    joints = list(JOINTS) if joint is None else [joint]
    for name in joints:
        if name not in JOINTS:
            raise ScenarioError("<--joint>", "joint", f"unknown joint {name!r}; allowed: "
                                + ", ".join(JOINTS))
    run = compile_scenario(sc)
    w = run.world
    spo = run.slave["spo"]
    lo = np.radians(np.asarray(sc.slave.min_deg))
    hi = np.radians(np.asarray(sc.slave.max_deg))
    th0 = np.where(hi - lo > math.pi, lo + math.radians(45.0), 0.5 * (lo + hi))
    n = int(round(duration_s / run.dt))
    t = np.arange(n) * run.dt
    kp = spo["B"] * HOLD_BANDWIDTH
    rng = np.random.default_rng(seed)
    out: dict[str, JointFit] = {}
    for name in joints:
        j = JOINTS.index(name)
        x = _start_state(run, th0)
        amp = float(spo["B"][j] * AMPLITUDE_RAD_S)
        exc = np.zeros((n, N_JOINTS))
        exc[:, j] = amp * chirp(t)
        noise = rng.standard_normal((n, N_JOINTS))
        ylog = np.zeros((n, N_JOINTS))
        ulog = np.zeros((n, N_JOINTS))
        done = excite(w.P, run.slave, w.cyl, w.sup, np.zeros((0, 5)), x,
                      np.tile(th0, (n, 1)), kp, exc,
                      noise, run.dt, run.nsub, run.tol, ylog, ulog)
        if done < n:
            raise ScenarioError(sc.source_file, "slave", f"identification of {name} diverged "
                                f"at t = {done * run.dt:.3f} s")
        y = ylog[:, j]
        ug = spo["g_amp"][j] * np.cos(y + spo["g_phase"][j])
        fit = fit_eq48(t, y, ulog[:, j] - ug)
        K_u = 1.0 / run.slave["interface"]["cmd_gain"][j] if sc.slave.model == "hydraulic" else None
        out[name] = JointFit(J=fit.J, D=fit.D, offset=fit.offset, vaf=fit.vaf,
                             J_ci95=fit.J_ci95, D_ci95=fit.D_ci95,
                             input_unit=input_unit(sc, name, K_u),
                             J_model=float(spo["J"][j]), D_model=float(spo["B"][j]),
                             amplitude=amp,
                             range_deg=(float(np.degrees(y.min())), float(np.degrees(y.max()))))
    return out


def calibrate_to_table2(scenario="examples/free-motion", *, iterations: int = 6,
                        duration_s: float = DURATION_S) -> dict[str, Any]:
    """The hydraulic plant's free parameters for which :func:`identify` returns Table 2
    (``hydraulic_params.CALIBRATION``, issue 18): a fixed-point iteration from the
    scenario's ``[hydraulic.*]`` values, each step one identification of every joint,
    then ``J_link /= J_fit / J_s``, ``c_leak *= D_fit / D_s`` (the fitted D goes as the
    valve bridge's ``1/c_leak``) and ``B_out -= D_fit - D_s`` (base).

    Returns ``{"J_link": (link2, end_effector), "c_leak": (...), "B_out": float,
    "history": [per step {joint: (J_fit, D_fit)}]}``. Takes minutes (two hydraulic
    identifications of 40 s excitation per step and joint pair).
    """
    from smcspo.control.compile import as_scenario
    from smcspo.hydraulic_params import from_scenario

    sc = as_scenario(scenario, {"slave.model": "hydraulic"})
    p = from_scenario(sc)
    J_link = [p.link2.link.J_link, p.end_effector.link.J_link]
    c_leak = [p.link2.valve.c_leak, p.end_effector.valve.c_leak]
    B_out = p.base.B_out
    J_s, D_s = np.asarray(sc.slave.inertia, float), np.asarray(sc.slave.damping, float)
    history = []
    for _ in range(iterations):
        fits = identify(sc, duration_s=duration_s, overrides={
            "hydraulic.links.inertia": list(J_link),
            "hydraulic.valve.leakage_m3_per_s_Pa": list(c_leak),
            # the interface's K_u follows the leakage being calibrated (the datasheet's)
            "hydraulic.interface.model.leakage_m3_per_s_Pa": list(c_leak),
            "hydraulic.base.output_damping": B_out})
        history.append({k: (f.J, f.D) for k, f in fits.items()})
        B_out -= fits["base"].D - D_s[0]
        for k, name in enumerate(JOINTS[1:]):
            J_link[k] /= fits[name].J / J_s[k + 1]
            c_leak[k] *= fits[name].D / D_s[k + 1]
    return {"J_link": tuple(J_link), "c_leak": tuple(c_leak), "B_out": B_out,
            "history": history}


def _start_state(run, th0: np.ndarray) -> np.ndarray:
    """The compiled start state with every slave joint (and the master) at ``th0``."""
    from smcspo.world.hydraulics import hydraulic_slave_rest_state

    x = run.world.x0.copy()
    x[:N_X] = 0.0
    x[0:3] = th0
    x[X_TH_S:X_TH_S + N_JOINTS] = th0
    if run.slave_model == SLAVE_HYDRAULIC:
        w = run.world
        hydraulic_slave_rest_state(w.cyl, w.sup, x[X_TH_S:X_TH_S + N_JOINTS], x[N_X:])
    return x


# --------------------------------------------------------------------------- CLI


def _cli(args) -> int:
    from smcspo.config.cli import parse_sets

    fits = identify(args.scenario, joint=args.joint, overrides=parse_sets(args.set),
                    duration_s=args.duration)
    if args.json:
        print(json.dumps({k: asdict(v) for k, v in fits.items()}, indent=2))
        return 0
    for name, f in fits.items():
        print(f"{name:13s} J = {f.J:10.5g} +/- {f.J_ci95:<8.2g} (model {f.J_model:.5g}, "
              f"{100 * (f.J / f.J_model - 1):+.1f} %)"
              f"  D = {f.D:10.6g} +/- {f.D_ci95:<8.2g} (model {f.D_model:.6g}, "
              f"{100 * (f.D / f.D_model - 1):+.1f} %)"
              f"  VAF {f.vaf:.1f} %  offset {f.offset:.4g}")
        print(f"{'':13s} input: {f.input_unit}; excursion {f.range_deg[0]:.1f} to "
              f"{f.range_deg[1]:.1f} deg", file=sys.stderr)
    return 0


def add_cli(sub) -> None:
    from smcspo.cli import examples

    p = sub.add_parser("identify", help="identify eq. 48 (J, D) of the simulated slave",
                       description="Excite the scenario's slave (closed loop, chirp) and fit "
                                   "J x'' + D x' = u per joint (eq. 48).",
                       **examples("smcspo identify examples/free-motion --joint link2",
                                  "smcspo identify examples/free-motion --set "
                                  "'slave.model=\"hydraulic\"' --json"))
    p.add_argument("scenario", help="a scenario .toml file or a built-in name")
    p.add_argument("--joint", choices=JOINTS, help="one joint (default: all three)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object keyed by joint (J, D, input_unit, vaf, ...)")
    p.add_argument("--duration", type=float, default=DURATION_S, help="excitation length per joint [s]")
    from smcspo.config.cli import add_set_option

    add_set_option(p)
    p.set_defaults(handler=_cli)
