"""Linear stability of the bilateral loop in contact, per joint: ``smcspo stability``.

For each joint the loop is linearised (:mod:`smcspo.analysis.linear`) at a contact
operating point: the joint pressed into its object with the operator holding still.
Reported: the closed-loop eigenvalues of the period map (discrete time at the control
rate) and their spectral radius, and three margins found on the linear model:

- ``force_scale_max``: the largest stable ``k_f`` (eq. 40) of the joint, by bisection
  with the equilibrium found again for each value;
- ``stiffness_max_Nm_per_rad``: the largest stable object stiffness, likewise;
- ``delay_max_periods`` (``delay_max_s``): the largest stable one-way channel delay, by
  shift registers in the channel (a linear prediction; :mod:`smcspo.analysis.delay`
  finds the simulated margin with the ``[channel]`` section's delay).

The operating point (:func:`operating_point`): the scenario's first object on the joint
(or :data:`DEFAULT_OBJECT` where it has none), the operator's intended angle
``press_deg`` past it (:data:`DEFAULT_PRESS_DEG`), the other joints held free at their
start angles, sensors ideal, no injected torques, the hydraulic slave on fixed RK4 steps.
Where the linear model cannot be trusted the result says so (``flags``): an actuator at
its limit, an SPO outside its boundary layer, the sliding variable outside the
controller's layer, the PID's integral at its clamp, the contact not loaded; on the
hydraulic slave the eigenvalues are checked against a Jacobian with twice the RK4
substeps. The derivation is in docs/stability.md.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from smcspo.analysis.linear import (
    EquilibriumError, LinearLoop, Layout, Pieces, assemble, joint_block, state_labels,
)
from smcspo.control.params import (
    CTRL_PID, EST_DOB, EST_ESO, EST_SENSOR, MASTER_MESSAGE, SLAVE_COMMANDS, SLAVE_MESSAGE,
)
from smcspo.control.reference import reference_rates
from smcspo.control.sliding_mode import sliding_variable
from smcspo.control.slave import first_message
from smcspo.control.compile import as_scenario, start_angles
from smcspo.errors import ScenarioError, SmcspoError
from smcspo.models.gravity import gravity_torque
from smcspo.paper import JOINTS
from smcspo.units import DEG
from smcspo.world.params import X_OM_M, X_OM_S, X_TH_M, X_TH_S

__all__ = [
    "DEFAULT_OBJECT", "DEFAULT_PRESS_DEG", "FORCE_SCALE_RANGE", "STIFFNESS_RANGE",
    "DELAY_RANGE_S", "JointStability", "OperatingPoint", "StabilityAnalysis", "analyse",
    "operating_point", "add_cli",
]

#: How far past the object the operator means to go [deg]: enough to load the contact
#: by ``K_h press`` (10 N m with the preset's 200 N m/rad hand, 105 N m with the paper
#: scenarios' 2000 N m/rad) so that small perturbations keep it closed, and little
#: enough that the master's command (200 N m limit) and the joint range stay clear. On
#: the identified slave the loop is linear in contact, so the eigenvalues do not depend
#: on it; on the hydraulic slave they do, a little (pressures, moment arm).
DEFAULT_PRESS_DEG = 3.0
#: The object used on a joint that has none in the scenario: the paper scenarios' hard
#: object (1e5 N m/rad, 2000 N m s/rad); the preset has no object of its own. It is
#: placed at the joint's start angle, above it (below where the press would leave the
#: range).
DEFAULT_OBJECT = {"stiffness": 1.0e5, "damping": 2000.0}
#: Search ranges of the margins: ``k_f`` [-], stiffness [N m/rad]; one-way delay [s].
FORCE_SCALE_RANGE = (1e-3, 1e2)
STIFFNESS_RANGE = (1e2, 1e8)
DELAY_RANGE_S = 0.1
#: The margins are bracketed to this relative width (stiffness, force scale).
MARGIN_RTOL = 0.01
#: Stable: spectral radius below ``1 - STABLE_TOL``.
STABLE_TOL = 1e-9


# ------------------------------------------------------------------- operating point


@dataclass(frozen=True)
class OperatingPoint:
    """Where the loop of one joint is linearised (angles in degrees)."""

    joint: str
    scenario: Any
    obstacle_deg: float
    side: str
    stiffness_Nm_per_rad: float
    damping_Nms_per_rad: float
    default_object: bool
    press_deg: float
    intended_deg: float


def operating_point(scenario, joint: str, press_deg: float = DEFAULT_PRESS_DEG,
                    overrides: Mapping[str, Any] | None = None) -> OperatingPoint:
    """The contact operating point of ``joint`` in ``scenario`` (module docstring), with
    the scenario it is simulated by: the operator holding ``press_deg`` past the object
    on this joint and every other joint's start angle, no other joint's objects, ideal
    sensors, no injected torques, ``plant_integrator = "rk4"``."""
    sc = as_scenario(scenario, overrides)
    if joint not in JOINTS:
        raise ScenarioError("<--joint>", "joint", f"unknown joint {joint!r}; allowed: "
                            + ", ".join(JOINTS))
    if not (isinstance(press_deg, (int, float)) and math.isfinite(press_deg) and press_deg > 0):
        raise ScenarioError("<--press-deg>", "press_deg", f"must be a finite number > 0, got {press_deg!r}")
    j = JOINTS.index(joint)
    raw = copy.deepcopy(sc.raw)
    start_deg = start_angles(sc) / DEG
    lo, hi = sc.slave.min_deg[j], sc.slave.max_deg[j]
    mine = [o for o in sc.environment.obstacles if o.joint == joint]
    if mine:
        ob = mine[0]
        pos, side, k, b = ob.position_deg, ob.side, ob.stiffness, ob.damping
        default = False
        objects = [o.model_dump(mode="json") for o in mine]
    else:
        pos = float(start_deg[j])
        side = "above" if pos + press_deg <= hi else "below"
        k, b = DEFAULT_OBJECT["stiffness"], DEFAULT_OBJECT["damping"]
        default = True
        objects = [{"joint": joint, "position_deg": pos, "side": side, "stiffness": k,
                    "damping": b}]
    intended = pos + press_deg if side == "above" else pos - press_deg
    if not lo <= intended <= hi:
        raise ScenarioError("<--press-deg>", "press_deg",
                            f"pressing {press_deg:g} deg past the object at {pos:g} deg puts "
                            f"the intended angle at {intended:g} deg, outside the {joint} "
                            f"range [{lo:g}, {hi:g}] deg")
    angles = [float(a) for a in start_deg]
    angles[j] = intended
    raw["operator"] = {k_: v for k_, v in raw.get("operator", {}).items()
                       if k_ not in ("moves", "replay_csv")}
    raw["operator"]["moves"] = [{"joint": n, "times_s": [0.0], "angles_deg": [a]}
                                for n, a in zip(JOINTS, angles)]
    raw["environment"] = {**raw.get("environment", {}), "obstacles": objects}
    raw["sensors"] = {"noise_std_deg": 0.0, "resolution_deg": 0.0}
    raw["disturbances"] = []
    raw["plant_integrator"] = "rk4"
    raw["name"] = f"{sc.name}-stability-{joint}"
    from smcspo.config import validate_raw

    op = validate_raw(raw, file=sc.source_file)
    return OperatingPoint(joint, op, pos, side, k, b, default, float(press_deg), intended)


# ------------------------------------------------------------------- one joint


def _sorted_eigs(ev: np.ndarray) -> np.ndarray:
    return ev[np.lexsort((ev.imag, -np.abs(ev)))]


@dataclass
class JointStability:
    """What the analysis found for one joint (see :meth:`to_dict` for the units)."""

    joint: str
    point: OperatingPoint
    stable: bool
    spectral_radius: float
    eigenvalues: np.ndarray
    force_scale: float
    force_scale_max: float | None
    force_scale_result: str
    stiffness: float
    stiffness_max: float | None
    stiffness_result: str
    delay_max_periods: int | None
    delay_result: str
    dt: float
    signals: dict[str, float]
    flags: list[str]
    model: dict[str, Any]
    notes: list[str] = field(default_factory=list)

    @property
    def delay_max_s(self) -> float | None:
        return None if self.delay_max_periods is None else self.delay_max_periods * self.dt

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: margins ``null`` where there is no finite bound in the range."""
        p = self.point
        return {
            "stable": self.stable,
            "spectral_radius": self.spectral_radius,
            "force_scale_max": self.force_scale_max,
            "stiffness_max_Nm_per_rad": self.stiffness_max,
            "delay_max_s": self.delay_max_s,
            "delay_max_periods": self.delay_max_periods,
            "delay_prediction": "linear model (simulated: smcspo delay-margin)",
            "force_scale": self.force_scale,
            "stiffness_Nm_per_rad": self.stiffness,
            "search": {
                "force_scale": {"range": list(FORCE_SCALE_RANGE), "result": self.force_scale_result},
                "stiffness_Nm_per_rad": {"range": list(STIFFNESS_RANGE),
                                         "result": self.stiffness_result},
                "delay_periods": {"range": [0, _delay_range_periods(self.dt)],
                                  "result": self.delay_result},
                "relative_tolerance": MARGIN_RTOL,
            },
            "operating_point": {
                "object_deg": p.obstacle_deg, "side": p.side,
                "object_stiffness_Nm_per_rad": p.stiffness_Nm_per_rad,
                "object_damping_Nms_per_rad": p.damping_Nms_per_rad,
                "default_object": p.default_object, "press_deg": p.press_deg,
                "intended_deg": p.intended_deg, **self.signals,
            },
            "trusted": not self.flags,
            "flags": list(self.flags),
            "eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues],
            "model": self.model,
            "notes": list(self.notes),
        }


def _delay_range_periods(dt: float) -> int:
    return max(1, int(round(DELAY_RANGE_S / dt)))


class StabilityAnalysis:
    """The linear model of one joint's loop at its contact operating point, with the
    equilibrium found again when ``k_f`` or the object's stiffness change.

    Parameters
    ----------
    scenario : Scenario, str or Path
    joint : str
    press_deg : float
        The operator's intended angle past the object [deg].
    overrides : mapping, optional
        Dotted-key overrides of the scenario.
    nsub : int, optional
        The world's RK4 substeps per period (default: the scenario's ``plant_substeps``).
    """

    def __init__(self, scenario, joint: str, *, press_deg: float = DEFAULT_PRESS_DEG,
                 overrides: Mapping[str, Any] | None = None, nsub: int | None = None):
        from smcspo.sim.compile import compile_scenario

        self.point = operating_point(scenario, joint, press_deg, overrides)
        self.j = JOINTS.index(joint)
        self.compiled = c = compile_scenario(self.point.scenario)
        self.hydraulic = c.world.cyl is not None
        Ps = c.slave
        for side, P in (("master", c.master), ("slave", Ps)):
            if np.any(P["estimator"] == EST_SENSOR):
                raise SmcspoError(
                    f"estimator.{side}.kind = \"sensor\": the linear model does not route the "
                    "world's torque to the station's sensor; analyse a sensorless estimator")
        self.layout = Layout.build(
            (0, 1, 2) if self.hydraulic else (self.j,), hydraulic=self.hydraulic,
            pid=bool(np.any(Ps["controller"] == CTRL_PID)),
            dob_m=bool(np.any(c.master["estimator"] == EST_DOB)),
            dob_s=bool(np.any(Ps["estimator"] == EST_DOB)),
            eso_m=bool(np.any(c.master["estimator"] == EST_ESO)),
            eso_s=bool(np.any(Ps["estimator"] == EST_ESO)))
        self.Pm = c.master.copy()
        self.obstacles = c.world.obstacles.copy()
        self.i_obs = int(np.flatnonzero(self.obstacles[:, 0] == self.j)[0])
        self.loop = LinearLoop(c, self.layout, Pm=self.Pm, obstacles=self.obstacles, nsub=nsub)
        self.nsub = self.loop.nsub

    # ------------------------------------------------------------ parameters

    @property
    def force_scale(self) -> float:
        return float(self.Pm[self.j]["impedance"]["k_f"])

    @force_scale.setter
    def force_scale(self, v: float) -> None:
        self.Pm[self.j]["impedance"]["k_f"] = v

    @property
    def stiffness(self) -> float:
        return float(self.obstacles[self.i_obs, 3])

    @stiffness.setter
    def stiffness(self, v: float) -> None:
        self.obstacles[self.i_obs, 3] = v

    # ------------------------------------------------------------ equilibrium

    def guess(self) -> np.ndarray:
        """A state near the equilibrium from the contact statics: at rest the slave
        follows the master exactly (``x_d = xhat1_m``, shat = 0) and the master's
        impedance balances ``K_h (q - th) = k_f k_e (th - p) + K_d (th - th_ref)``; the
        observers hold ``psihat = tau / J`` of their model."""
        c, j = self.compiled, self.j
        w = c.world
        x = w.x0.copy()
        sm = c.master0.copy()
        ss = c.slave0.copy()
        r = np.zeros(1, SLAVE_MESSAGE)
        cmd = np.zeros(1, SLAVE_COMMANDS)
        pw, pm, ps = w.P[j], self.Pm[j], c.slave[j]
        imp = pm["impedance"]
        q = self.point.intended_deg * DEG
        p = self.obstacles[self.i_obs, 1]
        k_e = self.stiffness
        K_h, k_f, K_d = float(pw["K_h"]), float(imp["k_f"]), float(imp["K_d"])
        th = (K_h * q + k_f * k_e * p + K_d * float(imp["th_ref"])) / (K_h + k_f * k_e + K_d)
        tau_e = k_e * (th - p)
        tau_h = K_h * (q - th)
        x[X_TH_M + j] = x[X_TH_S + j] = th
        x[X_OM_M + j] = x[X_OM_S + j] = 0.0
        sp_m, sp_s = pm["spo"], ps["spo"]
        sm["obs"][0, j] = (th, 0.0, -tau_h / (sp_m["J"] * sp_m["alpha3"]))
        g = gravity_torque(float(sp_s["g_amp"]), float(sp_s["g_phase"]), th)
        u_s = tau_e + g
        ss["obs"][0, j] = (th, 0.0, tau_e / (sp_s["J"] * sp_s["alpha3"]))
        ss["x_d"][0, j] = th
        pid = ps["pid"]
        ss["pid"][0, j] = (u_s / pid["ki"] if pid["ki"] > 0 else 0.0, 0.0)
        ss["command"][0, j] = u_s if not self.hydraulic else ss["command"][0, j]
        sm["estimator"][0, j] = tau_h
        ss["estimator"][0, j] = -tau_e
        sm["eso"][0, j] = (th, 0.0, tau_h / sp_m["J"])
        ss["eso"][0, j] = (th, 0.0, -tau_e / sp_s["J"])
        first_message(c.slave, ss, cmd, 0.0, r)
        r["tau_e_hat"][0, j] = tau_e
        self._contact_steps(th)
        return self.loop.gather(x, sm, ss, r)

    def _contact_steps(self, th: float) -> None:
        """Finite-difference steps of the contact joint's angle and rate: a hundredth of
        the penetration (and of the rate at which the damper would cancel the spring),
        so that the stencil stays in contact."""
        ob = self.obstacles[self.i_obs]
        d = abs(th - ob[1])
        self.loop.contact_steps = {self.j: (0.01 * d, 0.01 * d * ob[3] / max(ob[4], 1e-300))}

    def solve(self) -> tuple[np.ndarray, Pieces, int]:
        """The equilibrium ``z``, the pieces there and Newton's iterations."""
        return self.loop.equilibrium(self.guess())

    def radius(self, pieces: Pieces, *, delay_to_slave: int = 0, delay_to_master: int = 0,
               eigenvalues: bool = False):
        """Spectral radius of the joint's block of the closed loop (and its eigenvalues)."""
        A = assemble(pieces, delay_to_slave=delay_to_slave, delay_to_master=delay_to_master)
        if self.hydraulic:
            ix = joint_block(state_labels(self.layout, pieces, delay_to_slave,
                                          delay_to_master), self.j)
            A = A[np.ix_(ix, ix)]
        ev = np.linalg.eigvals(A)
        rho = float(np.max(np.abs(ev)))
        return (rho, _sorted_eigs(ev)) if eigenvalues else rho

    def radius_at(self, *, force_scale: float | None = None,
                  stiffness: float | None = None) -> float:
        """Spectral radius with the joint's ``k_f`` or object stiffness changed (the
        equilibrium found again); the parameters are restored afterwards."""
        keep = self.force_scale, self.stiffness
        try:
            if force_scale is not None:
                self.force_scale = force_scale
            if stiffness is not None:
                self.stiffness = stiffness
            return self.radius(self.solve()[1])
        finally:
            self.force_scale, self.stiffness = keep

    # ------------------------------------------------------------ the report

    def run(self, *, margins: bool = True) -> JointStability:
        """The analysis of the joint: eigenvalues, flags and (``margins``) the margins."""
        c = self.compiled
        z, pieces, iters = self.solve()
        rho, ev = self.radius(pieces, eigenvalues=True)
        signals, flags = self._signals_and_flags(z)
        signals["newton_iterations"] = iters
        model = {"slave": "hydraulic" if self.hydraulic else "identified",
                 "states": int(ev.size), "control_period_s": c.dt,
                 "world_rk4_substeps": self.nsub,
                 "block": ("the joint's block (its states, its cylinder's, the supply) of "
                           "the three joints' Jacobian at their common equilibrium"
                           if self.hydraulic else "the joint alone (the joints are decoupled)")}
        notes = []
        if self.point.default_object:
            notes.append(f"the scenario has no object on {self.point.joint}: the default "
                         f"object ({DEFAULT_OBJECT['stiffness']:g} N m/rad, "
                         f"{DEFAULT_OBJECT['damping']:g} N m s/rad) at "
                         f"{self.point.obstacle_deg:g} deg, {self.point.side}")
        if self.hydraulic:
            fine = StabilityAnalysis(self.point.scenario, self.point.joint,
                                     press_deg=self.point.press_deg, nsub=2 * self.nsub)
            fine.Pm[...] = self.Pm
            fine.obstacles[...] = self.obstacles
            rho2 = fine.radius(fine.solve()[1])
            A = assemble(pieces)
            model["rk4_check"] = {"substeps": self.nsub, "spectral_radius": rho,
                                  "substeps_doubled": 2 * self.nsub,
                                  "spectral_radius_doubled": rho2}
            model["spectral_radius_three_joints"] = float(np.max(np.abs(np.linalg.eigvals(A))))
            if abs(rho2 - rho) > 0.1 * max(abs(1.0 - rho), 1e-6):
                flags.append(f"hydraulic Jacobian not converged in the RK4 substeps: spectral "
                             f"radius {rho:.6f} with {self.nsub}, {rho2:.6f} with {2 * self.nsub}")
        fs = self.force_scale
        k = self.stiffness
        if margins:
            fs_max, fs_res = _largest_stable(lambda v: self.radius_at(force_scale=v),
                                             *FORCE_SCALE_RANGE)
            k_max, k_res = _largest_stable(lambda v: self.radius_at(stiffness=v),
                                           *STIFFNESS_RANGE)
            d_max, d_res = self._delay_margin(pieces)
        else:
            fs_max = k_max = d_max = None
            fs_res = k_res = d_res = "not searched"
        return JointStability(self.point.joint, self.point, bool(rho < 1.0 - STABLE_TOL), rho, ev,
                              fs, fs_max, fs_res, k, k_max, k_res, d_max, d_res, c.dt,
                              signals, flags, model, notes)

    def _delay_margin(self, pieces: Pieces) -> tuple[int | None, str]:
        """The largest one-way delay ``d`` [periods] that keeps the loop stable, ``d``
        each way. The only paths between the two sides are the channel's, so the
        eigenvalues depend on the round trip only (the registers add zeros): the search
        puts the round trip ``2 d`` on the slave's message (one field, ``tau_e_hat``,
        after :meth:`Pieces.pruned`)."""
        pp = pieces.pruned()
        d_top = _delay_range_periods(self.compiled.dt)

        def stable(d: int) -> bool:
            return self.radius(pp, delay_to_master=2 * d) < 1.0 - STABLE_TOL

        if not stable(0):
            return None, "unstable without delay"
        lo, hi = 0, 1
        while hi <= d_top and stable(hi):
            lo, hi = hi, 2 * hi
        if hi > d_top:
            if stable(d_top):
                return None, f"stable up to the range's end ({d_top} periods)"
            hi = d_top
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        return lo, "bounded"

    def _signals_and_flags(self, z: np.ndarray) -> tuple[dict[str, float], list[str]]:
        """The operating point's signals (deg, N m) and where the linearisation is not
        to be trusted there."""
        loop, j, c = self.loop, self.j, self.compiled
        L = self.layout
        s = loop.period(z)
        i = L.joints.index(j)
        u_s = float(loop.slave.cmd["u_s"][0, j])
        u_m = float(s.u_m[i])
        a = float(s.a[i])
        x = c.world.x0.copy()
        sm, ss = c.master0.copy(), c.slave0.copy()
        r = np.zeros(1, SLAVE_MESSAGE)
        loop.scatter(z, x, sm, ss, r)
        th_m, th_s, om_s = x[X_TH_M + j], x[X_TH_S + j], x[X_OM_S + j]
        ob = self.obstacles[self.i_obs]
        pen = ob[2] * (th_s - ob[1])
        force = ob[3] * pen + ob[4] * ob[2] * om_s
        K_h = float(c.world.P[j]["K_h"])
        signals = {"theta_m_deg": th_m / DEG, "theta_s_deg": th_s / DEG,
                   "penetration_deg": pen / DEG, "tau_e_Nm": float(ob[2] * max(force, 0.0)),
                   "tau_e_hat_Nm": float(r["tau_e_hat"][0, j]),
                   "tau_h_Nm": K_h * (self.point.intended_deg * DEG - th_m),
                   "u_m_Nm": u_m, "u_s_Nm": u_s}
        flags = []
        if not (pen > 0 and force > 0):
            flags.append("the joint is not pressed into the object at the equilibrium")
        pm, ps = self.Pm[j], c.slave[j]
        if abs(u_m) >= pm["u_max"] * (1 - 1e-12):
            flags.append(f"master command at its limit ({pm['u_max']:g} N m): saturated")
        if abs(u_s) >= ps["u_max"] * (1 - 1e-12):
            flags.append(f"slave command at its limit ({ps['u_max']:g} N m): saturated")
        if self.hydraulic and j > 0:
            v_max = float(ps["interface"]["u_max"])
            signals["valve_V"] = a
            if abs(a) >= v_max * (1 - 1e-9):
                flags.append(f"valve command at its limit ({v_max:g} V): saturated")
        for side, obs, th, sp in (("master", sm["obs"][0, j], th_m, pm["spo"]),
                                  ("slave", ss["obs"][0, j], th_s, ps["spo"])):
            x1t = obs[0] - th
            if abs(x1t) > sp["eps0"]:
                flags.append(f"{side} SPO outside its boundary layer (|x1tilde| = "
                             f"{abs(x1t) / DEG:.3g} deg > eps0 = {sp['eps0'] / DEG:.3g} deg)")
        if ps["controller"] == CTRL_PID:
            pid = ps["pid"]
            if pid["ki"] > 0 and abs(pid["ki"] * ss["pid"][0, j, 0]) >= pid["i_lim"] * (1 - 1e-9):
                flags.append(f"PID integral at its clamp ({pid['i_lim']:g} N m)")
        else:
            m = np.zeros(1, MASTER_MESSAGE).view(np.float64)
            m[L.m_idx] = s.m
            m = m.view(MASTER_MESSAGE)
            so = ss["obs"][0, j]
            xd = ss["x_d"][0, j]
            xd_dot, _ = reference_rates(ps["smc"]["c"], m["xhat1_m"][0, j], m["xhat2_m"][0, j],
                                        m["xhat1_m_dot"][0, j], m["xhat2_m_dot"][0, j], xd)
            shat = sliding_variable(ps["spo"]["k1"], ps["spo"]["eps0"], ps["smc"]["c"],
                                    so[0], so[1], th_s, xd, xd_dot)
            if abs(shat) > ps["smc"]["e"]:
                flags.append(f"sliding variable outside the controller's boundary layer "
                             f"(|shat| = {abs(shat) / DEG:.3g} deg/s > e = "
                             f"{ps['smc']['e'] / DEG:.3g} deg/s)")
        return signals, flags


def _largest_stable(radius: Callable[[float], float], lo: float, hi: float,
                    factor: float = 2.0) -> tuple[float | None, str]:
    """The upper end of the stable interval that holds ``lo``: a geometric scan up from
    ``lo`` by ``factor``, then bisection (geometric) to :data:`MARGIN_RTOL`. Returns
    ``(value, result)``; ``value`` is None where no bound lies in ``[lo, hi]``. A value
    with no equilibrium counts as unstable."""

    def stable(v: float) -> bool:
        try:
            return radius(v) < 1.0 - STABLE_TOL
        except EquilibriumError:
            return False

    if not stable(lo):
        return None, f"unstable at the range's start ({lo:g})"
    a, b = lo, lo * factor
    while b < hi and stable(b):
        a, b = b, b * factor
    if b >= hi:
        if stable(hi):
            return None, f"stable over the whole range (up to {hi:g})"
        b = hi
    while b / a > 1.0 + MARGIN_RTOL:
        mid = math.sqrt(a * b)
        a, b = (mid, b) if stable(mid) else (a, mid)
    return a, "bounded"


def analyse(scenario, *, joints=None, press_deg: float = DEFAULT_PRESS_DEG,
            overrides: Mapping[str, Any] | None = None,
            margins: bool = True) -> dict[str, JointStability]:
    """:class:`JointStability` of each of ``joints`` (default: all three)."""
    sc = as_scenario(scenario, overrides)
    return {name: StabilityAnalysis(sc, name, press_deg=press_deg).run(margins=margins)
            for name in (joints or JOINTS)}


# ------------------------------------------------------------------- command line


def _fmt(v: float | None, unit: str = "", spec: str = ".3g") -> str:
    return "none in range" if v is None else f"{v:{spec}}{unit}"


def format_report(name: str, results: dict[str, JointStability | str]) -> str:
    """A human-readable table of the analysis of each joint."""
    lines = [f"stability of {name!r}: the loop linearised in contact, discrete time at "
             "the control rate (docs/stability.md)"]
    head = (f"{'joint':13s} {'stable':7s} {'radius':>10s} {'k_f':>8s} {'k_f max':>14s} "
            f"{'k_e [N m/rad]':>13s} {'k_e max':>14s} {'delay max':>18s}")
    lines.append(head)
    for joint, r in results.items():
        if isinstance(r, str):
            lines.append(f"{joint:13s} error: {r}")
            continue
        d = (f"{r.delay_max_periods} T = {r.delay_max_s * 1e3:.3g} ms"
             if r.delay_max_periods is not None else r.delay_result)
        lines.append(f"{joint:13s} {'yes' if r.stable else 'NO':7s} {r.spectral_radius:10.6f} "
                     f"{r.force_scale:8.4g} {_fmt(r.force_scale_max):>14s} "
                     f"{r.stiffness:13.4g} {_fmt(r.stiffness_max):>14s} {d:>18s}")
    lines.append(f"search ranges: k_f {FORCE_SCALE_RANGE[0]:g}..{FORCE_SCALE_RANGE[1]:g}, "
                 f"stiffness {STIFFNESS_RANGE[0]:g}..{STIFFNESS_RANGE[1]:g} N m/rad, one-way "
                 f"delay up to {DELAY_RANGE_S:g} s (a linear prediction; simulated: "
                 "smcspo delay-margin)")
    for joint, r in results.items():
        if isinstance(r, str):
            continue
        p = r.point
        s = r.signals
        lines.append(f"{joint}: object at {p.obstacle_deg:g} deg ({p.side}, "
                     f"{p.stiffness_Nm_per_rad:g} N m/rad), operator {p.press_deg:g} deg past "
                     f"it; equilibrium th_s = {s['theta_s_deg']:.4g} deg, tau_e = "
                     f"{s['tau_e_Nm']:.4g} N m, u_m = {s['u_m_Nm']:.4g} N m")
        for f in r.flags:
            lines.append(f"  not trusted: {f}")
        for n in r.notes:
            lines.append(f"  note: {n}")
        if "rk4_check" in r.model:
            ck = r.model["rk4_check"]
            lines.append(f"  hydraulic check: radius {ck['spectral_radius']:.6f} with "
                         f"{ck['substeps']} RK4 substeps, {ck['spectral_radius_doubled']:.6f} "
                         f"with {ck['substeps_doubled']}")
    return "\n".join(lines)


def _cli(args: argparse.Namespace) -> int:
    from smcspo.config import load_scenario
    from smcspo.config.cli import parse_sets

    sc = load_scenario(args.scenario, overrides=parse_sets(args.set))
    joints = [args.joint] if args.joint else list(JOINTS)
    if not math.isfinite(args.press_deg) or args.press_deg <= 0:
        raise ScenarioError("<--press-deg>", "press_deg", f"must be a finite number > 0, got {args.press_deg:g}")
    results: dict[str, JointStability | str] = {}
    failed = False
    for name in joints:
        try:
            results[name] = StabilityAnalysis(sc, name, press_deg=args.press_deg).run(
                margins=not args.no_margins)
        except EquilibriumError as exc:
            results[name] = str(exc)
            failed = True
    if args.json:
        out = {k: ({"error": v} if isinstance(v, str) else v.to_dict()) for k, v in results.items()}
        print(json.dumps(out, indent=2, allow_nan=False))
    else:
        print(format_report(sc.name, results))
    return 1 if failed else 0


def add_cli(sub) -> None:
    p = sub.add_parser(
        "stability", help="linear stability of the loop in contact, per joint, and its margins",
        description="Linearise the bilateral loop of each joint at a contact operating point "
                    "(the joint pressed into its object, the operator holding still), in "
                    "discrete time at the control rate, and report the eigenvalues, the "
                    "spectral radius and the largest stable force scale (k_f, eq. 40), "
                    "object stiffness and one-way channel delay. See docs/stability.md.")
    p.add_argument("scenario", help="a scenario .toml file or a built-in name (see 'smcspo scenarios')")
    p.add_argument("--joint", choices=JOINTS, help="analyse one joint (default: all three)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--press-deg", type=float, default=DEFAULT_PRESS_DEG,
                   help=f"the operator's intended angle past the object [deg] (default {DEFAULT_PRESS_DEG:g})")
    p.add_argument("--no-margins", action="store_true", help="eigenvalues only, no margin search")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario field, e.g. --set impedance.force_scale=0.1")
    p.set_defaults(handler=_cli)
