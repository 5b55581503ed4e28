"""The safety layer around each station: a latched state machine, watchdogs, limits.

States, per station::

    idle --align--> aligning --engage--> engaged
      ^                 |                   |
      +----reset---- protective_stop <------+   (any fault, or a stop request)

- ``aligning`` (slave) resets the slave station on its measured angles and moves its
  reference from there to the master's estimate at ``align_rate`` [rad/s]; ``engage``
  is refused unless the reference has arrived and the slave is within ``align_tol``
  of the master on every joint. The master reflects no force until engaged.
- A stop latches: only ``reset`` leaves it, to ``idle``, and a reset only changes the
  state (the outputs of ``idle`` are those the stop ended in: nothing moves).
- In a stop (and in ``idle``) the slave's actuator commands ramp over ``ramp_s`` from
  the last one to their calibrated null (a centred valve holds a cylinder) and the
  brake is applied; the master's reflected force ramps to zero over ``ramp_s``, then
  its motor is off.

Faults that stop a station: no valid message from the other station for more than
``watchdog_s`` (by the clock and by the count of periods, so that a clock step either
way cannot hide it), a NaN or Inf in a measurement or a station's output, the other
station's fault or stop (the slave's status word; the master's stop request), a
slave joint faster than ``speed_trip`` times its velocity limit.

Limits on what the slave follows: the master's estimate clamped to the soft limits
``soft_lo``, ``soft_hi``, its rate (the reference's change from one period to the next,
and its velocity) to ``velocity_max`` and, within ``decel_zone`` of a soft limit and
heading for it, to ``velocity_max`` times the fraction of the zone left.
The slave lags its reference (by some degrees at 90 deg/s on the identified slave with
the paper's gains) and overshoots a stopped one, so a measured angle more than
``limit_margin`` beyond a soft limit is a fault too.
The actuator commands change by at most ``command_rate_max`` [unit/s] a period; the
reflected reaction torque at the master, ``k_f tau_e_hat`` (eq. 40-41), is clipped to
``force_feedback_max`` [N m at the master], by default the master motor's torque limit
(``master.torque_limit_Nm``): the estimate the master station is given is clipped to
``force_feedback_max / k_f`` (no clip on a joint with ``k_f = 0``, which reflects
nothing).

Every transition, fault and refusal is an event (:class:`EventLog`, JSON lines).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smcspo.control.params import ITF_LINEAR, MASTER_MESSAGE, SLAVE_MESSAGE
from smcspo.paper import N_JOINTS
from smcspo.runtime.records import REQ_ALIGN, REQ_ENGAGE, REQ_RESET, REQ_STOP
from smcspo.units import DEG

IDLE, ALIGNING, ENGAGED, STOPPED = 0, 1, 2, 3
STATE_NAMES = ("idle", "aligning", "engaged", "protective_stop")

#: The slave's safety state rides in its message's status word, above the station's
#: own fault bits (:data:`smcspo.control.params.STATUS_OBSERVER_NOT_FINITE` ...).
STATE_SHIFT = 8
FAULT_MASK = (1 << STATE_SHIFT) - 1


@dataclass(frozen=True)
class SafetyLimits:
    """The safety layer's numbers (internal units; per joint where an array).

    ``watchdog_s`` [s]: the longest a station goes without a valid message from the
    other. ``ramp_s`` [s]: the ramp of the commands to their null in a stop. The rest:
    module docstring."""

    watchdog_s: float = 0.020
    ramp_s: float = 0.010
    align_tol: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, 1.0 * DEG))
    align_rate: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, 10.0 * DEG))
    soft_lo: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, -np.inf))
    soft_hi: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, np.inf))
    decel_zone: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, 5.0 * DEG))
    limit_margin: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, 2.0 * DEG))
    velocity_max: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, 120.0 * DEG))
    speed_trip: float = 1.5
    force_feedback_max: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, np.inf))
    command_rate_max: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, np.inf))

    @classmethod
    def for_scenario(cls, sc, **overrides) -> "SafetyLimits":
        """Limits for a scenario: soft limits at the slave's joint range (none on a joint
        that turns a full circle), the command rate at the slave's full input range in
        5 ms, the reflected torque at the master motor's torque limit; ``overrides``
        replace any field."""
        from smcspo.control.compile import slave_params

        lo = np.multiply(sc.slave.min_deg, DEG)
        hi = np.multiply(sc.slave.max_deg, DEG)
        free = hi - lo >= 2 * np.pi
        Ps = slave_params(sc)
        itf = Ps["interface"]
        span = np.where(itf["u_max"] > 0, 2 * itf["u_max"], 2 * Ps["u_max"])
        kw: dict[str, Any] = dict(soft_lo=np.where(free, -np.inf, lo),
                                  soft_hi=np.where(free, np.inf, hi),
                                  command_rate_max=span / 0.005,
                                  force_feedback_max=np.asarray(sc.master.torque_limit_Nm,
                                                                float).copy())
        kw.update(overrides)
        return cls(**kw)


class EventLog:
    """Events as JSON objects, one a line: to ``path`` (each line flushed and fsynced
    as it is written) and/or kept in :attr:`events` (a list of dicts)."""

    def __init__(self, path=None, *, keep: bool = True, source: str = ""):
        self.events: list[dict] = []
        self.keep = keep
        self.source = source
        self._f = open(path, "a", encoding="utf-8") if path is not None else None

    def write(self, t: float, event: str, **fields) -> None:
        e = {"t": round(float(t), 6), "source": self.source, "event": event, **fields}
        if self.keep:
            self.events.append(e)
        if self._f is not None:
            self._f.write(json.dumps(e) + "\n")
            self._f.flush()
            os.fsync(self._f.fileno())

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


class _Guard:
    """What both stations' safety layers share: the state, transitions, the watchdog."""

    side = ""

    def __init__(self, station, limits: SafetyLimits, events: EventLog):
        self.station = station
        self.limits = limits
        self.events = events
        self.dt = station.dt
        self.state = IDLE
        self.stop_reason = ""
        self.stopped_at = np.nan
        self.last_seq = 0  # header sequence number of the last valid message seen
        self.periods_silent = 0
        self._max_silent = int(np.floor(limits.watchdog_s / self.dt + 1e-9))

    def _to(self, state: int, now: float, **why) -> None:
        self.events.write(now, "state", side=self.side, **{"from": STATE_NAMES[self.state]},
                          to=STATE_NAMES[state], **why)
        self.state = state

    def stop(self, now: float, reason: str, **detail) -> None:
        """Enter the protective stop (latched) for ``reason``; a no-op if stopped."""
        if self.state == STOPPED:
            return
        self.stop_reason = reason
        self.stopped_at = now
        self._begin_stop()
        self._to(STOPPED, now, reason=reason, **detail)

    def _begin_stop(self) -> None:
        pass

    def refuse(self, now: float, request: str, why: str, **detail) -> bool:
        self.events.write(now, "refused", side=self.side, request=request, why=why,
                          state=STATE_NAMES[self.state], **detail)
        return False

    def reset(self, now: float) -> bool:
        """``protective_stop -> idle``. Changes nothing but the state."""
        if self.state != STOPPED:
            return self.refuse(now, "reset", "only a protective stop is reset")
        self.stop_reason = ""
        self._to(IDLE, now)
        return True

    def watchdog(self, now: float, seq: int, received_at: float) -> bool:
        """Whether the other station is alive: a valid message newer than the last one
        seen arrived within ``watchdog_s`` by the clock, and within as many periods by
        count; a message received "in the future" (a clock stepped back) is a fault."""
        if seq != self.last_seq:
            self.last_seq = seq
            self.periods_silent = 0
        else:
            self.periods_silent += 1
        age = now - received_at
        return (0.0 <= age <= self.limits.watchdog_s + 1e-9
                and self.periods_silent <= self._max_silent)

    @property
    def state_name(self) -> str:
        return STATE_NAMES[self.state]


class SlaveGuard(_Guard):
    """The slave station behind its safety layer (module docstring).

    ``period(now, y_s, message, seq, received_at)`` runs one period on the measured
    angles and the last valid master message (its header sequence number and when it
    was accepted) and returns ``(commands, brake)``: the actuator commands to write (a
    buffer of this object) and whether the brake is to be applied."""

    side = "slave"

    def __init__(self, station, limits: SafetyLimits, events: EventLog):
        if getattr(station, "has_transducers", False):
            from smcspo.errors import ScenarioError

            raise ScenarioError(
                station.scenario.source_file, "hydraulic.transducers",
                "the real-time runtime's devices report joint angles only, no chamber "
                "pressures: remove [hydraulic.transducers] (and a \"pressure\" interface "
                "or estimator) to run it here; smcspo simulate runs it")
        super().__init__(station, limits, events)
        itf = station.params["interface"]
        #: the commands that hold the slave still: the valve's calibrated null for a
        #: linear valve interface, else 0 (motor torque; a bridge's null is 0 V)
        self.null = np.where(itf["kind"] == ITF_LINEAR, itf["cmd_offset"], 0.0)
        self.out = self.null.copy()
        self._from = self.null.copy()  # the command a stop ramps from
        self._ref = np.zeros(1, MASTER_MESSAGE)  # what the station follows
        self._target = np.zeros(N_JOINTS)
        self.aligned = False
        self.brake = True
        self._max_step = limits.command_rate_max * self.dt
        self._speed_trip = limits.speed_trip * limits.velocity_max
        self._v_per_zone = limits.velocity_max / limits.decel_zone
        self._x, self._v, self._w = np.zeros(N_JOINTS), np.zeros(N_JOINTS), np.zeros(N_JOINTS)
        self._up, self._down = np.zeros(N_JOINTS), np.zeros(N_JOINTS)
        self._limited = np.zeros(N_JOINTS, bool)  # the joints whose reference was limited
        self._limited_v = np.zeros(N_JOINTS, bool)
        self._lo_step, self._hi_step = np.zeros(N_JOINTS), np.zeros(N_JOINTS)

    def _begin_stop(self) -> None:
        self._from[:] = self.out
        self.brake = True
        self.aligned = False

    def request(self, req: int, now: float, y_s, message, received_at: float | None = None) -> bool:
        """A request (``REQ_*``) from the console or the master; whether it was done.
        ``received_at``: when the last valid master message came (align is refused
        unless it is within the watchdog time)."""
        if req == REQ_STOP:
            self.stop(now, "stop requested")
            return True
        if req == REQ_RESET:
            return self.reset(now)
        if req == REQ_ALIGN:
            if self.state != IDLE:
                return self.refuse(now, "align", "aligning starts from idle")
            y = np.asarray(y_s, float)
            if not np.isfinite(y).all():
                return self.refuse(now, "align", "the measured angles are not finite")
            if received_at is not None and not (0.0 <= now - received_at <= self.limits.watchdog_s):
                return self.refuse(now, "align", "no valid message from the master")
            self.station.reset(y)
            self._ref[0]["xhat1_m"] = y
            self._ref[0]["xhat2_m"] = 0.0
            self._ref[0]["xhat1_m_dot"] = 0.0
            self._ref[0]["xhat2_m_dot"] = 0.0
            self.aligned = False
            self.brake = False
            self._to(ALIGNING, now)
            return True
        if req == REQ_ENGAGE:
            if self.state != ALIGNING:
                return self.refuse(now, "engage", "engage follows aligning")
            err = np.abs(np.asarray(message[0]["xhat1_m"]) - np.asarray(y_s))
            if not (self.aligned and (err <= self.limits.align_tol).all()):
                return self.refuse(now, "engage", "master and slave are not aligned",
                                   error_deg=np.round(err / DEG, 3).tolist())
            self._to(ENGAGED, now)
            return True
        return self.refuse(now, str(req), "unknown request")

    def period(self, now: float, y_s, message, seq: int, received_at: float):
        lim = self.limits
        if self.state in (ALIGNING, ENGAGED):
            if not np.isfinite(y_s).all():
                self.stop(now, "measurement not finite")
            elif ((y_s > lim.soft_hi + lim.limit_margin) | (y_s < lim.soft_lo - lim.limit_margin)).any():
                self.stop(now, "beyond a soft limit", angles_deg=np.round(y_s / DEG, 3).tolist())
            elif not self.watchdog(now, seq, received_at):
                self.stop(now, "watchdog", silent_s=round(float(now - received_at), 6))
        if self.state == ALIGNING:
            self._align(message[0], now)
        elif self.state == ENGAGED:
            self._limit_reference(message[0])
        if self.state in (ALIGNING, ENGAGED):
            commands, to_master = self.station.step(y_s, self._ref, now)
            a = commands[0]["actuator"]
            speed = np.abs(self.station.state[0]["obs"][:, 1])
            if not (np.isfinite(a).all() and to_master[0]["status"] == 0):
                self.stop(now, "station output not finite")
            elif (speed > self._speed_trip).any():
                self.stop(now, "over-speed", joint=int(np.argmax(speed / self._speed_trip)))
            else:
                # the command rate limit
                np.subtract(self.out, self._max_step, out=self._lo_step)
                np.add(self.out, self._max_step, out=self._hi_step)
                np.minimum(np.maximum(a, self._lo_step, out=self.out), self._hi_step, out=self.out)
        if self.state in (IDLE, STOPPED):
            f = min(1.0, (now - self.stopped_at) / self.limits.ramp_s) \
                if self.state == STOPPED and lim.ramp_s > 0 else 1.0
            f = 1.0 if not (f >= 0.0) else f  # idle after a reset, or a clock stepped back
            np.copyto(self.out, self._from + f * (self.null - self._from))
        return self.out, self.brake

    def _align(self, m, now: float) -> None:
        """Move the reference towards the master's estimate under the rate limit."""
        lim = self.limits
        target = np.clip(m["xhat1_m"], lim.soft_lo, lim.soft_hi, out=self._target)
        ref = self._ref[0]
        step = lim.align_rate * self.dt
        d = np.clip(target - ref["xhat1_m"], -step, step)
        ref["xhat1_m"] += d
        ref["xhat2_m"] = d / self.dt
        ref["xhat1_m_dot"] = d / self.dt
        ref["xhat2_m_dot"] = 0.0
        err = np.abs(target - self.station.state[0]["obs"][:, 0])
        aligned = bool((ref["xhat1_m"] == target).all() and (err <= lim.align_tol).all())
        if aligned and not self.aligned:
            self.events.write(now, "aligned", side=self.side)
        self.aligned = aligned

    def _limit_reference(self, m) -> None:
        """The master's message as the slave may follow it: soft limits, deceleration
        zones, velocity limits (module docstring)."""
        lim = self.limits
        ref = self._ref[0]
        x, v, w, up, down = self._x, self._v, self._w, self._up, self._down
        last = ref["xhat1_m"]  # the last period's (the master's estimate when engaged)
        # the rates allowed each way: velocity_max, and heading for a soft limit within
        # decel_zone of it, velocity_max times the fraction of the zone left
        np.subtract(lim.soft_hi, last, out=up)
        np.multiply(up, self._v_per_zone, out=up)
        np.maximum(np.minimum(up, lim.velocity_max, out=up), 0.0, out=up)
        np.subtract(last, lim.soft_lo, out=down)
        np.multiply(down, self._v_per_zone, out=down)
        np.maximum(np.minimum(down, lim.velocity_max, out=down), 0.0, out=down)
        # the position: the master's, within the soft limits, moved from the last at
        # most at those rates; the velocity: the master's, within the same rates
        np.minimum(np.maximum(m["xhat1_m"], lim.soft_lo, out=x), lim.soft_hi, out=x)
        np.minimum(x, np.add(last, np.multiply(up, self.dt, out=w), out=w), out=x)
        np.maximum(x, np.subtract(last, np.multiply(down, self.dt, out=w), out=w), out=x)
        np.minimum(np.maximum(m["xhat2_m"], np.negative(down, out=w), out=v), up, out=v)
        # a joint whose position or velocity was limited follows the limited ones, with
        # the limited velocity as its rate and no acceleration; every other joint follows
        # the master's message as it is, with the observer's own derivatives (eq. 26's
        # x_d, x_d', x_d''): one joint at a soft limit changes nothing of the others
        limited, lv = self._limited, self._limited_v
        np.not_equal(x, m["xhat1_m"], out=limited)
        np.not_equal(v, m["xhat2_m"], out=lv)
        np.logical_or(limited, lv, out=limited)
        ref["xhat1_m"] = x
        ref["xhat2_m"] = v
        ref["xhat1_m_dot"] = m["xhat1_m_dot"]
        ref["xhat2_m_dot"] = m["xhat2_m_dot"]
        if limited.any():
            np.copyto(ref["xhat1_m_dot"], v, where=limited)
            np.copyto(ref["xhat2_m_dot"], 0.0, where=limited)
        ref["t_sent"] = m["t_sent"]
        ref["seq"] = m["seq"]

    def status(self, message) -> None:
        """Put the safety state into the slave's message's status word."""
        message[0]["status"] = (message[0]["status"] & FAULT_MASK) | (self.state << STATE_SHIFT)


class MasterGuard(_Guard):
    """The master station behind its safety layer (module docstring).

    ``period(now, y_m, message, seq, received_at)`` runs one period on the measured
    angles and the last valid slave message and returns the motor commands [N m] (a
    buffer of this object). The master is engaged while the slave says it is; it stops
    when the slave stops, falls silent or reports a fault."""

    side = "master"

    def __init__(self, station, limits: SafetyLimits, events: EventLog):
        from smcspo.control.params import ARCH_POSITION_FORCE

        if (station.params["architecture"] != ARCH_POSITION_FORCE).any():
            from smcspo.errors import ScenarioError

            # the guard passes the master station a message of its own: the status and
            # the reaction estimate, clipped and ramped in a stop; the other
            # architectures read the slave's position, rate and more besides
            raise ScenarioError(
                station.scenario.source_file, "impedance.architecture",
                "the real-time runtime's safety layer reflects the slave's reaction "
                "estimate only (position-force, the paper's): it does not pass the "
                "position-position coupling's or the 4-channel's fields, nor ramp them "
                "in a stop; smcspo simulate runs them")
        super().__init__(station, limits, events)
        self.out = np.zeros(N_JOINTS)
        self._fb = np.zeros(1, SLAVE_MESSAGE)
        self._gain_from = 0.0
        self.gain = 0.0  # the share of the reaction torque reflected
        # the estimate's clip: the reflected torque k_f tau_e_hat within force_feedback_max
        k_f = np.abs(np.asarray(station.params["impedance"]["k_f"], float)).reshape(N_JOINTS)
        with np.errstate(divide="ignore", invalid="ignore"):
            self._fb_max = np.where(k_f > 0, limits.force_feedback_max / k_f, np.inf)

    def _begin_stop(self) -> None:
        self._gain_from = self.gain

    def request(self, req: int, now: float, y_m, received_at: float | None = None) -> bool:
        """A request (``REQ_*``) from the console; ``received_at`` as
        :meth:`SlaveGuard.request` takes it, of the slave's messages."""
        if req == REQ_STOP:
            self.stop(now, "stop requested")
            return True
        if req == REQ_RESET:
            ok = self.reset(now)
            if ok and np.isfinite(y_m).all():
                self.station.reset(y_m)  # the observers restart on the device; no motion
            return ok
        if req == REQ_ALIGN:
            if self.state != IDLE:
                return self.refuse(now, "align", "aligning starts from idle")
            if received_at is not None and not (0.0 <= now - received_at <= self.limits.watchdog_s):
                return self.refuse(now, "align", "no valid message from the slave")
            self._to(ALIGNING, now)
            return True
        if req == REQ_ENGAGE:
            return True  # the master follows the slave's state (period)
        return self.refuse(now, str(req), "unknown request")

    def period(self, now: float, y_m, message, seq: int, received_at: float):
        lim = self.limits
        m = message[0]
        slave_state = int(m["status"]) >> STATE_SHIFT
        if self.state in (ALIGNING, ENGAGED):
            if not np.isfinite(y_m).all():
                self.stop(now, "measurement not finite")
            elif not self.watchdog(now, seq, received_at):
                self.stop(now, "watchdog", silent_s=round(float(now - received_at), 6))
            elif int(m["status"]) & FAULT_MASK:
                self.stop(now, "slave fault", status=int(m["status"]) & FAULT_MASK)
            elif slave_state == STOPPED:
                self.stop(now, "slave stopped")
            elif slave_state == ENGAGED and self.state == ALIGNING:
                self._to(ENGAGED, now)
        if self.state == ENGAGED:
            self.gain = 1.0
        elif self.state == STOPPED:
            f = (now - self.stopped_at) / lim.ramp_s if lim.ramp_s > 0 else 1.0
            self.gain = self._gain_from * (1.0 - min(1.0, f)) if f >= 0.0 else 0.0
        else:
            self.gain = 0.0
        fb = self._fb[0]
        fb["status"] = m["status"]
        np.clip(m["tau_e_hat"], -self._fb_max, self._fb_max, out=fb["tau_e_hat"])
        fb["tau_e_hat"] *= self.gain
        y = y_m if np.isfinite(y_m).all() else self.station.state[0]["obs"][:, 0]
        motor_on = self.state != STOPPED or self.gain > 0.0
        u_m, _ = self.station.step(y, self._fb, now)
        if motor_on and not np.isfinite(u_m).all():
            self.stop(now, "station output not finite")
            motor_on = self.gain > 0.0
        if motor_on and np.isfinite(u_m).all():
            np.copyto(self.out, u_m)
        else:
            self.out[:] = 0.0
        return self.out
