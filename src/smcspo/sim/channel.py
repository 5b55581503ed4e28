"""The channel between the stations: delay, jitter, loss, and the passivity of the
two-port.

**Ideal channel** (no ``[channel]`` section): each direction carries the last message
its station sent; a message sent in period ``k`` is seen in period ``k`` by the slave and
in period ``k + 1`` by the master (it was sent after the master's step):
:func:`deliver_to_slave`, :func:`deliver_to_master`.

**Network** (a ``[channel]`` section, :mod:`smcspo.config.channel`): a message sent in
period ``k`` with a delay of ``d_k`` whole periods (``delay_s`` plus its jitter draw)
arrives in period ``k + d_k``, or never (lost). It waits in a ring of slots indexed by its
arrival period (one slot per period of the longest delay: two messages in the ring never
share a slot unless they arrive in the same period, when the newer one wins). On
arrival the receiver keeps it only if its sequence number is above that of the message
it holds, so stale and reordered messages are discarded and the receiver holds the last
good message through losses. The slave sees what arrived by its period, the master what
arrived by the end of the slave's (with no delay: today's ideal channel, and so the
same numbers). The delays and losses of every period are drawn before the run from the
scenario's seed (:func:`compile_link`), so a run is exact and deterministic.

**Power variables.** The architecture is position-force: the master sends its state, of
which the velocity ``v_m = xhat2_m`` [rad/s] (the master SPO's rate at the period's start)
is the port's flow; the slave returns ``f = tau_e_hat`` [N m], the reaction the
environment opposes to positive motion (eq. 36-37), which the master reflects (eq. 40).
On each joint the channel is the two-port between

    master port:  v_m, and f_m, the tau_e_hat the master station is given (after any
                  passivity controller)
    slave port:   v_s, the rate the slave station is given, and f_s, the tau_e_hat the
                  slave last sent

with the powers *into the channel* ``P_m = f_m v_m`` (the master pushing against the
reflected reaction) and ``P_s = -f_s v_s`` (the channel driving the slave against its
load). Over period ``n`` (length ``dt``) each port splits its energy into what entered
and what left,

    E_in_m(n) = sum_k max(P_m(k), 0) dt,        E_out_m(n) = sum_k max(-P_m(k), 0) dt,

likewise ``E_in_s``, ``E_out_s``, and the channel is passive when the energy it holds,

    E(n) = E_in_m(n) + E_in_s(n) - E_out_m(n) - E_out_s(n) >= 0,               (P)

never goes negative (logged as ``energy`` [J] per joint). With no delay ``f_m v_m`` and
``f_s v_s`` cancel up to the one-period offset; with delay the channel can generate
energy, which is what makes a delayed force-reflecting loop unstable in hard contact.

**Position-position and 4-channel** (``impedance.architecture``,
:mod:`smcspo.control.impedance`). Position-position's master reflects the coupling
``K_c (xhat1_m - xhat1_s) + B_c (xhat2_m - xhat2_s)``, not ``tau_e_hat``: its port effort
is the coupling's part made of what the slave sends, as the 4-channel's with ``c2 = c4 =
0`` (below), and the master adds the passivity controller's ``tau_pc`` to it likewise.
Wave variables are refused for it (the slave returns its motion, not a force). The
4-channel (``impedance.architecture = "4-channel"``):
the effort at both ports is not ``tau_e_hat`` but the part of the master's reflected
torque made of what the slave sends (:func:`four_channel_effort`: ``c2 k_f tau_e_hat``
and the ``C4`` terms on the slave's motion), the flows as above. The master-side
passivity controller does not rewrite ``tau_e_hat`` then; it sends its correction as
``tau_pc``, which the master adds to its reflected torque. The operator torque the master
sends (``C3``, 0 by default) carries no flow of this two-port and is outside the
energy account. Wave variables pair one rate with one force and are refused for it
(:class:`smcspo.config.Scenario`).

**TDPA** (``passivity = "tdpa"``): a passivity observer and controller on each port, the
two-port network of Artigas et al. (2010) after Ryu and Hannaford (2002). Each side
sends its ``E_in`` with its messages; each side's observer compares what left at its
own port with what entered at the other, as received (delayed, held through losses):

    W_m(n) = E_in_s(n - d_sm) - E_out_m(n),    W_s(n) = E_in_m(n - d_ms) - E_out_s(n).

When a period's output would make ``W`` negative, its controller lowers the output to
what ``W`` allows: at the master (an impedance port: flow in, effort out) a variable
damping on the force, ``f_m = f + alpha v_m`` with ``alpha >= 0`` such that ``W_m = 0``;
at the slave (an admittance port: effort in, flow out) a variable damping on the rate,
``v_s = v - beta f_s`` with ``beta >= 0``, likewise; both only move the output towards
zero, never past it.
The slave's reference position is offset by the integral of the rate taken away
(``drift``): the position drift known of TDPA. With ``channel.tdpa_drift_rate_per_s =
k_c > 0`` the slave port asks for ``v - k_c drift`` instead of ``v`` (position drift
compensation, Artigas, Ryu and Preusche 2010), and its controller treats that like any
output: the compensation goes through where the observed energy allows it (in free
motion, where ``f`` is near zero, it costs next to nothing) and is cut like the rest
where it does not, so (P) holds as before and the drift decays at ``k_c`` where energy
permits. Since ``E_in`` only grows, the received
values are at most the current ones and (P) follows from ``W_m, W_s >= 0``, through any
delay, jitter or loss. ``dissipated`` [J] logs the energy the controllers took.

With an energy reserve ``E_r = channel.tdpa_reserve_J > 0`` a controller does not wait
for ``W`` to run out: while ``W < E_r`` it lets out only ``W / E_r`` of the period's
output (:func:`reserve_allowance`), never more than ``W``, so (P) holds as before. Why:
on the hydraulic slave's end-effector press (150 ms, 10 % loss both ways) the plain
controller sits at ``W = 0``, and a period whose message was lost brings no new energy,
so the master's controller cuts the reflected torque to zero in it; those
zero-torque periods keep a 0.5-4 deg limit cycle going (it appears with loss toward the
master only, not toward the slave, and with the master's controller alone; the slave's
alone settles). With ``E_r`` = 1 and 10 J that press's ``delay_max_s`` (``smcspo
delay-margin``) went from 0.043 s to 0.240 and 0.412 s, the object still pressed at
150 ms. On the 2nd link the reserve alone does not do it: there the drift (above) takes
the slave off the object, which the drift compensation prevents, and the press cycles
unless the master's damping is raised (docs/stability.md, "TDPA at 150 ms"). The reserve
and the compensation are settings, not tuned per scenario; 0 (the defaults) is the plain
controller.

**Wave variables** (``passivity = "wave"``; Niemeyer and Slotine 1991), with the wave
impedance ``b`` [N m s/rad] per joint: the master sends ``u = sqrt(2b) v_m - w`` and is
given ``f_m = b v_m - sqrt(2b) w`` from the wave ``w`` it received; the slave, from the
``u`` it received, is given the rate ``v_s = (sqrt(2b) u - f_s) / b`` (its position the
integral of ``v_s``) and sends back ``w = u - sqrt(2/b) f_s``. Each port's power is half
the difference of the squared waves (``f_m v_m = (u^2 - w^2)/2``), so a constant delay
stores energy and generates none; with no delay the pair is the identity (``v_s = v_m``,
``f_m = f_s``). A period in which no new wave arrives (a loss, or jitter) takes a zero
wave, which carries no energy, rather than repeating the held one (which would create
energy): the channel stays passive through losses and jitter, at the price of a
period of pure damping (``f_m = b v_m``, ``v_s = -f_s / b``). The slave position follows
the integrated wave rate, not the master's position: it drifts by what the waves lose
(no drift correction is made).

References
----------
Ryu, J.-H., Kwon, D.-S., Hannaford, B. (2004), Stable teleoperation with time-domain
passivity control, IEEE Trans. Robot. Autom. 20(2). Ryu and Hannaford (2002), Time domain
passivity control of haptic interfaces, IEEE Trans. Robot. Autom. 18(1).
Artigas, J., Ryu, J.-H., Preusche, C. (2010), Time domain passivity control for
position-position teleoperation architectures, Presence 19(5). Artigas, J., Ryu, J.-H.,
Preusche, C. (2010), Position drift compensation in time domain passivity based
teleoperation, IEEE/RSJ IROS.
Niemeyer, G., Slotine, J.-J. E. (1991), Stable adaptive teleoperation, IEEE J. Oceanic
Eng. 16(1).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from smcspo._kernel_cache import NO_REFCOUNT
from smcspo.paper import N_JOINTS
from smcspo.sim.params import (
    LINK_PARAMS, LINK_STATE, N_LOG_CHANNEL, PASSIVITY_NONE, PASSIVITY_TDPA, PASSIVITY_WAVE,
    TO_MASTER_SLOT, TO_SLAVE_SLOT,
)

#: The scheme names of ``channel.passivity``.
PASSIVITY = {"none": PASSIVITY_NONE, "tdpa": PASSIVITY_TDPA, "wave": PASSIVITY_WAVE}
#: The first word of the channel's random streams' spawn key (the sensors draw from
#: ``default_rng(seed)`` itself): ``SeedSequence(seed, spawn_key=(13, direction))``.
STREAM = 13


@njit(cache=True, inline="always")
def copy_master_message(src, dst):
    """``dst = src`` for ``MASTER_MESSAGE`` records."""
    dst.t_sent = src.t_sent
    dst.seq = src.seq
    for j in range(N_JOINTS):
        dst.xhat1_m[j] = src.xhat1_m[j]
        dst.xhat2_m[j] = src.xhat2_m[j]
        dst.xhat1_m_dot[j] = src.xhat1_m_dot[j]
        dst.xhat2_m_dot[j] = src.xhat2_m_dot[j]
        dst.tau_h_hat[j] = src.tau_h_hat[j]


@njit(cache=True, inline="always")
def copy_slave_message(src, dst):
    """``dst = src`` for ``SLAVE_MESSAGE`` records."""
    dst.t_sent = src.t_sent
    dst.seq = src.seq
    dst.status = src.status
    for j in range(N_JOINTS):
        dst.tau_e_hat[j] = src.tau_e_hat[j]
        dst.xhat1_s[j] = src.xhat1_s[j]
        dst.xhat2_s[j] = src.xhat2_s[j]
        dst.xhat2_s_dot[j] = src.xhat2_s_dot[j]
        dst.tau_pc[j] = src.tau_pc[j]


@njit(cache=True, inline="always")
def deliver_to_slave(ch):
    """The master's message of this period, as the slave station sees it (ideal channel)."""
    copy_master_message(ch.master_sent, ch.slave_received)


@njit(cache=True, inline="always")
def deliver_to_master(ch):
    """The slave's message of this period, as the master station sees it next period
    (ideal channel)."""
    copy_slave_message(ch.slave_sent, ch.master_received)


# ------------------------------------------------------------------ the network


@njit(cache=True, inline="always", **NO_REFCOUNT)
def link_to_slave(link, ch, dt):
    """Master -> slave in period ``k``, after the master's step: the master's message
    goes into the ring (unless lost), the message arriving in ``k`` replaces the held one
    if newer, and the slave's port (:func:`slave_port`) makes ``ch.slave_received``."""
    lp, ls, ring, _, sched, _ = link
    s = ls[0]
    k = s.k
    R = ring.shape[0]
    d = sched[k % sched.shape[0]]
    if d >= 0:
        slot = ring[(k + d) % R]
        slot.arrive = k + d
        copy_master_message(ch.master_sent, slot.msg)
        for j in range(N_JOINTS):
            slot.x[j] = s.out_m[j]
    slot = ring[k % R]
    held = s.held_ms
    fresh = slot.arrive == k and slot.msg.seq > held.msg.seq
    if fresh:
        copy_master_message(slot.msg, held.msg)
        for j in range(N_JOINTS):
            held.x[j] = slot.x[j]
    slave_port(lp[0], s, ch, dt, fresh)


@njit(cache=True, inline="always", **NO_REFCOUNT)
def link_to_master(link, ch, obs_m, dt):
    """Slave -> master at the end of period ``k``, after the slave's step: as
    :func:`link_to_slave`, then the master's port (:func:`master_port`) makes
    ``ch.master_received`` for period ``k + 1``; the period count advances."""
    lp, ls, _, ring, _, sched = link
    s = ls[0]
    k = s.k
    R = ring.shape[0]
    d = sched[k % sched.shape[0]]
    if d >= 0:
        slot = ring[(k + d) % R]
        slot.arrive = k + d
        copy_slave_message(ch.slave_sent, slot.msg)
        for j in range(N_JOINTS):
            slot.x[j] = s.out_s[j]
    slot = ring[k % R]
    held = s.held_sm
    fresh = slot.arrive == k and slot.msg.seq > held.msg.seq
    if fresh:
        copy_slave_message(slot.msg, held.msg)
        for j in range(N_JOINTS):
            held.x[j] = slot.x[j]
    master_port(lp[0], s, ch, obs_m, dt, fresh)
    s.k = k + 1


@njit(cache=True, inline="always")
def port_energy(s_in, s_out, j, power, dt):
    """Add a period's ``power`` into the channel [W] to a port's entered (``s_in``) or
    left (``s_out``) energy of joint ``j``."""
    if power > 0.0:
        s_in[j] += power * dt
    else:
        s_out[j] -= power * dt


@njit(cache=True, inline="always")
def wave_master(b, v_m, w):
    """The master's side of the wave transform: ``(f_m, u)``, the force given to the
    master [N m] and the wave it sends, from its rate ``v_m`` and the received wave ``w``."""
    r = math.sqrt(2.0 * b)
    return b * v_m - r * w, r * v_m - w


@njit(cache=True, inline="always")
def wave_slave(b, u, f_s):
    """The slave's side of the wave transform: ``(v_s, w)``, the rate given to the slave
    [rad/s] and the wave it returns, from the received wave ``u`` and its force ``f_s``."""
    return (math.sqrt(2.0 * b) * u - f_s) / b, u - math.sqrt(2.0 / b) * f_s


@njit(cache=True, inline="always")
def reserve_allowance(out, avail, reserve):
    """The energy a TDPA port may give out this period [J] with an energy reserve
    ``reserve`` [J] (``channel.tdpa_reserve_J``): the output ``out`` scaled by
    ``W / reserve`` while the observed energy ``W = avail`` is below the reserve, never
    more than ``W``. The controller then acts gradually as ``W`` falls instead of
    cutting the output to zero the period ``W`` runs out (a lost message brings no new
    energy that period): ``W`` stays >= 0 as before."""
    w = max(avail, 0.0)
    return min(out * min(1.0, w / reserve), w)


@njit(cache=True, inline="always")
def slave_port(p, s, ch, dt, fresh):
    """The slave station's input from the held master message, by the passivity scheme
    (module docstring): the rate and position it is given, the port's energy. ``fresh``:
    a new message arrived this period (wave variables take a zero wave otherwise)."""
    src = s.held_ms.msg
    dst = ch.slave_received
    for j in range(N_JOINTS):
        f = (four_channel_effort(p, ch.slave_sent, j) if p.four
             else ch.slave_sent.tau_e_hat[j])
        if p.passivity == PASSIVITY_WAVE:
            v, w = wave_slave(p.b[j], s.held_ms.x[j] if fresh else 0.0, f)
            s.out_s[j] = w
            dst.xhat2_m_dot[j] = (v - dst.xhat2_m[j]) / dt
            dst.xhat1_m[j] = s.x_sd[j]
            dst.xhat2_m[j] = v
            dst.xhat1_m_dot[j] = v
            s.x_sd[j] += dt * v
        else:
            v0 = src.xhat2_m[j]
            v = v0
            dv = 0.0
            if p.passivity == PASSIVITY_TDPA:
                if p.drift_rate > 0.0:  # drift compensation, paid for like any output
                    v = v0 - p.drift_rate * s.drift[j]
                    dv = v - v0
                out = f * v * dt  # energy the channel would give the slave
                avail = s.held_ms.x[j] - s.e_out_s[j]  # W_s before this period
                if p.reserve > 0.0:
                    avail = reserve_allowance(out, avail, p.reserve)
                if out > 0.0 and out > avail:
                    v_new = max(avail, 0.0) / (f * dt)
                    dv = v_new - v0
                    s.dissipated[j] += out - f * v_new * dt
                    v = v_new
            dst.xhat1_m[j] = src.xhat1_m[j] + s.drift[j]
            dst.xhat2_m[j] = v
            dst.xhat1_m_dot[j] = src.xhat1_m_dot[j] + dv
            dst.xhat2_m_dot[j] = src.xhat2_m_dot[j]
            s.drift[j] += dv * dt
        port_energy(s.e_in_s, s.e_out_s, j, -f * v, dt)
        if p.passivity == PASSIVITY_TDPA:
            s.out_s[j] = s.e_in_s[j]
    dst.t_sent = src.t_sent
    dst.seq = src.seq


@njit(cache=True, inline="always")
def master_port(p, s, ch, obs_m, dt, fresh):
    """The master station's input for the next period from the held slave message, by
    the passivity scheme: the reaction torque it reflects, the port's energy. The port's
    rate is the master SPO's rate estimate at the next period's start (``obs_m[j, 1]``),
    the ``xhat2_m`` the master sends then; ``fresh`` as for :func:`slave_port`."""
    copy_slave_message(s.held_sm.msg, ch.master_received)
    dst = ch.master_received
    for j in range(N_JOINTS):
        v = obs_m[j, 1]
        if p.passivity == PASSIVITY_WAVE:
            f, u = wave_master(p.b[j], v, s.held_sm.x[j] if fresh else 0.0)
            s.out_m[j] = u
        else:
            f = four_channel_effort(p, dst, j) if p.four else dst.tau_e_hat[j]
            f0 = f
            if p.passivity == PASSIVITY_TDPA:
                out = -f * v * dt  # energy the channel would give the master
                avail = s.held_sm.x[j] - s.e_out_m[j]  # W_m before this period
                if p.reserve > 0.0:
                    avail = reserve_allowance(out, avail, p.reserve)
                if out > 0.0 and out > avail:
                    f_new = -max(avail, 0.0) / (v * dt)
                    s.dissipated[j] += out + f_new * v * dt
                    f = f_new
            if p.four:
                dst.tau_pc[j] = f - f0
                f = f0 + dst.tau_pc[j]
        if not p.four:
            dst.tau_e_hat[j] = f
        port_energy(s.e_in_m, s.e_out_m, j, f * v, dt)
        if p.passivity == PASSIVITY_TDPA:
            s.out_m[j] = s.e_in_m[j]


@njit(cache=True, inline="always")
def four_channel_effort(p, msg, j):
    """The effort the 4-channel's slave message ``msg`` (a ``SLAVE_MESSAGE``) puts on the
    master's port for joint ``j`` [N m]: the part of the reflected torque ``tau_r``
    (:mod:`smcspo.control.impedance`) made of what the slave sent, ``g_f tau_e_hat -
    g_a xhat2_s' - g_v xhat2_s - g_x xhat1_s + x0`` (``p``: ``LINK_PARAMS``). The rest
    of ``tau_r`` (``K_c xhat1_m + B_c xhat2_m - c6 tau_h_hat``) is the master's own."""
    return (p.g_f[j] * msg.tau_e_hat[j] - p.g_a[j] * msg.xhat2_s_dot[j]
            - p.g_v[j] * msg.xhat2_s[j] - p.g_x[j] * msg.xhat1_s[j] + p.x0[j])


@njit(cache=True, inline="always")
def log_channel(link, log_row):
    """The channel's log rows (the last ``N_LOG_CHANNEL``): its energy (P) and the energy
    dissipated, per joint [J], and TDPA's drift of the slave's reference [rad]."""
    s = link[1][0]
    r = log_row.shape[0] - N_LOG_CHANNEL
    for j in range(N_JOINTS):
        log_row[r, j] = s.e_in_m[j] + s.e_in_s[j] - s.e_out_m[j] - s.e_out_s[j]
        log_row[r + 1, j] = s.dissipated[j]
        log_row[r + 2, j] = s.drift[j]


# ------------------------------------------------------------------ compile


class Link(NamedTuple):
    """A non-ideal channel as the kernel takes it (``link``, the tuple itself): its
    constants, its state and the two rings (the initial ones: a run copies them,
    :meth:`fresh`), and per direction the delay of each period's message in periods
    (-1: lost; one entry when every period's is the same)."""

    params: np.ndarray  # (1,) LINK_PARAMS, read-only
    state: np.ndarray  # (1,) LINK_STATE
    ring_to_slave: np.ndarray  # (R_ms,) TO_SLAVE_SLOT
    ring_to_master: np.ndarray  # (R_sm,) TO_MASTER_SLOT
    sched_to_slave: np.ndarray  # (n,) or (1,) int64
    sched_to_master: np.ndarray

    def fresh(self) -> "Link":
        """A copy with its own state and rings (the schedules are constants)."""
        return self._replace(state=self.state.copy(), ring_to_slave=self.ring_to_slave.copy(),
                             ring_to_master=self.ring_to_master.copy())


def schedule(link, dt: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """Each period's delay in whole periods (-1: lost) of one direction
    (:class:`smcspo.config.channel.Link`) over ``n`` periods: ``delay_s`` plus a draw
    uniform on ``[0, jitter_s]``, rounded to the nearest period; losses Bernoulli, or by
    the Gilbert-Elliott chain when ``loss_burst_s > 0`` (leaving the bad state with
    probability ``dt / loss_burst_s`` a period, entering it with ``loss / (1 - loss)``
    times that, so that its stationary share is ``loss``; the chain starts in its
    stationary distribution). One entry when neither jitter nor loss vary it."""
    d = int(round(link.delay_s / dt))
    if link.jitter_s == 0.0 and link.loss == 0.0:
        return np.array([d], np.int64)
    sched = np.full(n, d, np.int64)
    if link.jitter_s > 0.0:
        sched += np.rint(rng.random(n) * (link.jitter_s / dt)).astype(np.int64)
    if link.loss > 0.0:
        if link.loss_burst_s == 0.0:
            lost = rng.random(n) < link.loss
        else:
            p_bg = dt / link.loss_burst_s
            p_gb = link.loss / (1.0 - link.loss) * p_bg
            lost = np.zeros(n, bool)
            k, bad = 0, bool(rng.random() < link.loss)
            while k < n:
                m = int(rng.geometric(p_bg if bad else p_gb))
                if bad:
                    lost[k:k + m] = True
                k, bad = k + m, not bad
        sched[lost] = -1
    return sched


def compile_link(sc, start: np.ndarray, n_steps: int) -> Link | None:
    """The scenario's channel (None: ideal) with its state at rest: the slave holds a
    master message at rest on ``start`` [rad] (what it follows until the first arrives),
    the wave variables' slave position starts there. The held slave message is the
    slave's first (:class:`smcspo.sim.engine._RunState` fills it in)."""
    ch = sc.channel
    if ch is None:
        return None
    dt = sc.dt_s
    params = np.zeros(1, LINK_PARAMS)
    params["passivity"] = PASSIVITY[ch.passivity]
    params["b"] = ch.wave_impedance if ch.wave_impedance is not None else sc.impedance.damping
    params["reserve"] = ch.tdpa_reserve_J if ch.passivity == "tdpa" else 0.0
    params["drift_rate"] = ch.tdpa_drift_rate_per_s if ch.passivity == "tdpa" else 0.0
    _four_channel_link(params, sc)
    params.flags.writeable = False
    scheds = []
    for i, direction in enumerate(("to_slave", "to_master")):
        rng = np.random.default_rng(np.random.SeedSequence(sc.seed, spawn_key=(STREAM, i)))
        scheds.append(schedule(ch.link(direction), dt, n_steps, rng))
    rings = [np.zeros(int(max(s.max(), 0)) + 1, dtype) for s, dtype in
             zip(scheds, (TO_SLAVE_SLOT, TO_MASTER_SLOT))]
    for r in rings:
        r["arrive"] = -1
    state = np.zeros(1, LINK_STATE)
    state["held_ms"]["msg"]["xhat1_m"] = start
    state["x_sd"] = start
    return Link(params, state, rings[0], rings[1], scheds[0], scheds[1])


def _four_channel_link(params: np.ndarray, sc) -> None:
    """The effort coefficients (``LINK_PARAMS``) of the architectures whose master
    reflects the slave's motion, from the master's records
    (:func:`smcspo.control.compile.master_params`: the same numbers the master uses):
    the 4-channel's, and position-position's, whose coupling is the 4-channel with
    ``c2 = c4 = 0`` (``g_f = g_a = x0 = 0``, ``g_v = B_c``, ``g_x = K_c``), so that TDPA
    acts on the coupling torque the master feels, not on a ``tau_e_hat`` it ignores."""
    arch = sc.impedance.architecture
    if arch not in ("4-channel", "position-position"):
        return
    from smcspo.control.compile import master_params

    P = master_params(sc)
    imp, c, g = P["impedance"], P["coupling"], P["four"]
    params["four"] = 1
    if arch == "position-position":
        params["g_v"] = c["B_c"]
        params["g_x"] = c["K_c"]
        return
    params["g_f"] = g["c2"] * imp["k_f"]
    params["g_a"] = g["c4"] * imp["J_d"]
    params["g_v"] = g["c4"] * imp["B_d"] + c["B_c"]
    params["g_x"] = g["c4"] * imp["K_d"] + c["K_c"]
    params["x0"] = g["c4"] * imp["K_d"] * imp["th_ref"]


def link_bytes(sc) -> int:
    """What :func:`compile_link`'s schedules take [bytes] (8 per period and direction
    whose delays or losses vary)."""
    ch = sc.channel
    if ch is None:
        return 0
    n = int(round(sc.duration_s * sc.control_rate_hz))
    return sum(8 * n for d in ("to_slave", "to_master")
               if ch.link(d).jitter_s > 0.0 or ch.link(d).loss > 0.0)
