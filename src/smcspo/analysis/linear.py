"""The bilateral loop linearised at an operating point, in discrete time at the control
rate, from the simulator's own kernels.

One control period (:func:`smcspo.sim.loop.control_period`) is three pieces joined by
the channel. Each piece is the kernel the simulator runs, called on its records, and is
linearised on its own by central finite differences, with the messages as explicit
inputs and outputs (docs/stability.md)::

    master station  (s_m, y_m, r) -> (s_m', u_m, m)   control.master.master_period
    slave station   (s_s, y_s, m) -> (s_s', a, r')    control.slave.slave_period
    world           (x, u_m, a)   -> x'               world.identified.integrate_world,
                                                      world.hydraulic.integrate_hydraulic_world

``s_m``, ``s_s``: the float entries of ``MASTER_STATE``, ``SLAVE_STATE`` that the
configuration uses (the PID's states only under the PID, a disturbance observer's state
only with ``estimator.kind = "dob"``, the ESO's only with ``"eso"``: an unused entry is
a constant, an eigenvalue 1 that is no mode of the loop); ``m``, ``r``: the float fields of ``MASTER_MESSAGE`` and
``SLAVE_MESSAGE`` (not ``t_sent``, a time stamp; integer fields are not states); ``a``
the slave's actuator commands; ``x`` the world state. The sensors are ideal,
``y = angle``; the operator's intention is held (the scenario's knots); the hydraulic
slave takes fixed RK4 steps (``tol = 0``).

The closed loop (:func:`assemble`) treats the channel as shift registers: with no delay
it is exactly today's composition (the master's message reaches the slave in the same
period, the slave's reaches the master in the next, so ``r`` is a state); a delay of
``d`` periods each way adds ``d`` registers per message field each way.

The equilibrium (:func:`LinearLoop.equilibrium`) is the fixed point of the period map,
by Newton's method on ``f(z) - z`` with the assembled Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smcspo._kernel_cache import entry_point
from smcspo.control.master import master_period
from smcspo.control.params import (
    MASTER_MESSAGE, MASTER_STATE, MASTER_TELEMETRY, SLAVE_COMMANDS, SLAVE_MESSAGE,
    SLAVE_STATE, SLAVE_TELEMETRY,
)
from smcspo.control.slave import slave_period
from smcspo.errors import SmcspoError
from smcspo.paper import JOINTS, N_JOINTS
from smcspo.world.hydraulic import N_WORK, integrate_hydraulic_world
from smcspo.world.hydraulics import Z_CYL, Z_P1, Z_P2, Z_PS, Z_VV, Z_XV
from smcspo.world.identified import integrate_world
from smcspo.world.inputs import world_inputs
from smcspo.world.params import X_OM_M, X_OM_S, X_TH_M, X_TH_S, X_Z

#: Relative step of the central differences: ``h = FD_STEP * max(1, |v|)`` in the
#: entry's internal unit (rad, rad/s, N m, Pa, ...). Small against the linear bands of
#: the saturations (1 deg, 1 deg/s) and the contact's penetration, large against
#: round-off; the contact states' steps are cut further to a hundredth of the
#: penetration (:class:`LinearLoop`).
FD_STEP = 1e-6

#: Newton's method on ``f(z) - z``: converged when every entry's residual is below
#: ``NEWTON_TOL * max(1, |z|)``; at most ``NEWTON_MAX_ITER`` iterations.
NEWTON_TOL = 1e-11
NEWTON_MAX_ITER = 30

#: Fields of the records that are not states: time stamps.
_NOT_STATES = ("t_sent",)


class EquilibriumError(SmcspoError):
    """Newton's method found no fixed point of the period map."""

    exit_code = 1


# --------------------------------------------------------------------------- layout


def record_entries(dtype: np.dtype, joints, skip=()) -> tuple[np.ndarray, tuple[str, ...]]:
    """The float entries of a station record (``MASTER_STATE`` ...) that belong to
    ``joints``: their indices in the record's float64 view and their labels
    (``"obs[link2,0]"``). Fields of a per-joint shape only; integer fields, time stamps
    and the fields named in ``skip`` are left out."""
    idx: list[int] = []
    labels: list[str] = []
    for name in dtype.names:
        sub, offset = dtype.fields[name][:2]
        if name in _NOT_STATES or name in skip or sub.base != np.float64:
            continue
        shape = sub.shape
        if not shape or shape[0] != N_JOINTS:
            continue
        base = offset // 8
        for j in joints:
            for rest in np.ndindex(*shape[1:]):
                idx.append(base + int(np.ravel_multi_index((j, *rest), shape)))
                labels.append(f"{name}[{','.join([JOINTS[j], *map(str, rest)])}]")
    return np.array(idx, np.int64), tuple(labels)


def world_entries(joints, hydraulic: bool) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """The world state's entries of ``joints`` (``th_m, om_m, th_s, om_s`` per joint and,
    on the hydraulic slave, the joint's cylinder and the shared supply once), their
    labels, and the unit of each (1, or 1e5 Pa for a pressure)."""
    idx, labels, unit = [], [], []
    for j in joints:
        for off, name in ((X_TH_M, "th_m"), (X_OM_M, "om_m"), (X_TH_S, "th_s"),
                          (X_OM_S, "om_s")):
            idx.append(off + j)
            labels.append(f"{name}[{JOINTS[j]}]")
            unit.append(1.0)
        if hydraulic and j > 0:
            for off, name, u in ((Z_XV, "xv", 1.0), (Z_VV, "vv", 1.0), (Z_P1, "p1", 1e5),
                                 (Z_P2, "p2", 1e5)):
                idx.append(X_Z + Z_CYL * (j - 1) + off)
                labels.append(f"{name}[{JOINTS[j]}]")
                unit.append(u)
    if hydraulic and any(j > 0 for j in joints):
        idx.append(X_Z + Z_PS)
        labels.append("ps")
        unit.append(1e5)
    return np.array(idx, np.int64), tuple(labels), np.array(unit)


@dataclass(frozen=True)
class Layout:
    """Which entries of the loop's records the linear model holds, in order.

    The closed-loop state (no delay) is ``z = [x, s_m, s_s, r]``: world, master station,
    slave station, the slave's message held by the channel. ``*_idx`` index the float64
    views of the records (the world's ``x`` directly); ``joints`` are the joints
    perturbed (one joint, or all three where the slave couples them).
    """

    joints: tuple[int, ...]
    x_idx: np.ndarray
    x_unit: np.ndarray
    sm_idx: np.ndarray
    ss_idx: np.ndarray
    m_idx: np.ndarray
    r_idx: np.ndarray
    labels: tuple[str, ...]
    m_labels: tuple[str, ...]
    r_labels: tuple[str, ...]

    @classmethod
    def build(cls, joints, *, hydraulic: bool, pid: bool, dob_m: bool, dob_s: bool,
              eso_m: bool = False, eso_s: bool = False) -> "Layout":
        joints = tuple(joints)
        x_idx, x_lab, x_unit = world_entries(joints, hydraulic)
        skip_m = tuple(n for n, used in (("estimator", dob_m), ("eso", eso_m)) if not used)
        sm_idx, sm_lab = record_entries(MASTER_STATE, joints, skip_m)
        skip_s = tuple(n for n, used in (("pid", pid), ("estimator", dob_s), ("eso", eso_s))
                       if not used)
        ss_idx, ss_lab = record_entries(SLAVE_STATE, joints, skip_s)
        m_idx, m_lab = record_entries(MASTER_MESSAGE, joints)
        r_idx, r_lab = record_entries(SLAVE_MESSAGE, joints)
        labels = (x_lab + tuple(f"master.{s}" for s in sm_lab)
                  + tuple(f"slave.{s}" for s in ss_lab) + tuple(f"to_master.{s}" for s in r_lab))
        return cls(joints, x_idx, x_unit, sm_idx, ss_idx, m_idx, r_idx, labels,
                   tuple(f"to_slave.{s}" for s in m_lab), tuple(f"to_master.{s}" for s in r_lab))

    @property
    def sizes(self) -> tuple[int, int, int, int]:
        """``(n_x, n_sm, n_ss, n_r)``."""
        return len(self.x_idx), len(self.sm_idx), len(self.ss_idx), len(self.r_idx)

    @property
    def n(self) -> int:
        return sum(self.sizes)

    def split(self, z: np.ndarray):
        """``z`` as ``(x, s_m, s_s, r)``."""
        a, b, c, _ = self.sizes
        return z[:a], z[a:a + b], z[a + b:a + b + c], z[a + b + c:]

    def angle_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions in ``x`` of ``th_m`` and ``th_s`` of each joint (the ideal sensors)."""
        xi = list(self.x_idx)
        return (np.array([xi.index(X_TH_M + j) for j in self.joints]),
                np.array([xi.index(X_TH_S + j) for j in self.joints]))

    def block(self, joint: int) -> np.ndarray:
        """Positions in ``z`` of the entries of one joint (with the shared supply)."""
        return joint_block(self.labels, joint)


# --------------------------------------------------------------------------- pieces


class _Piece:
    """A kernel on its records: ``__call__`` writes the layout's inputs over the base
    records, runs one period and returns the layout's outputs."""

    def jacobian(self, v: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Central differences of ``self(v)`` with steps ``h``: ``(n_out, n_in)``."""
        cols = []
        for i in range(v.size):
            vp = v.copy()
            vm = v.copy()
            vp[i] += h[i]
            vm[i] -= h[i]
            cols.append((self(vp) - self(vm)) / (vp[i] - vm[i]))
        return np.array(cols).T


class StationPiece(_Piece):
    """``(s, y, msg_in) -> (s', command, msg_out)``: one station's period kernel on its
    records (:class:`MasterPiece`, :class:`SlavePiece` say which)."""

    #: the period kernel, the output buffer's maker, the command's reader, the message
    #: and telemetry dtypes, and the layout's index names of state, message in and out
    period = staticmethod(master_period)
    s_idx = in_idx = out_idx = ""

    def __init__(self, L: Layout, P: np.ndarray, dt: float, state0: np.ndarray,
                 msg0: np.ndarray, y0: np.ndarray):
        self.L, self.P, self.dt = L, P, dt
        self.base_state, self.base_msg, self.base_y = state0.copy(), msg0.copy(), y0.copy()
        self.S = state0.copy()
        self.msg_in = msg0.copy()
        self.y = y0.copy()
        # the torque sensors' readings: not modelled (``estimator.kind = "sensor"`` is
        # refused by smcspo.analysis.stability)
        self.d = np.zeros_like(self.y)
        self.cmd = self._command_buffer()
        self.out = np.zeros(1, self.out_dtype)
        self.tel = np.zeros(1, self.tel_dtype)
        self._views = self.S.view(np.float64), self.msg_in.view(np.float64), self.out.view(np.float64)
        self._k = entry_point(self.period, self._args())
        self._s, self._in, self._out = (getattr(L, k) for k in (self.s_idx, self.in_idx,
                                                                 self.out_idx))

    def _args(self):
        return (self.P, self.S, self.y, self.d, self.msg_in, 0.0, self.dt, self.cmd, self.out,
                self.tel)

    def __call__(self, v):
        j = list(self.L.joints)
        S_f, msg_f, out_f = self._views
        self.S[...] = self.base_state
        self.msg_in[...] = self.base_msg
        self.y[:] = self.base_y
        ns = len(self._s)
        S_f[self._s] = v[:ns]
        self.y[j] = v[ns:ns + len(j)]
        msg_f[self._in] = v[ns + len(j):]
        self._k(*self._args())
        return np.concatenate([S_f[self._s], self._command(j), out_f[self._out]])


class MasterPiece(StationPiece):
    """``(s_m, y_m, r) -> (s_m', u_m, m)``: :func:`smcspo.control.master.master_period`."""

    period = staticmethod(master_period)
    out_dtype, tel_dtype = MASTER_MESSAGE, MASTER_TELEMETRY
    s_idx, in_idx, out_idx = "sm_idx", "r_idx", "m_idx"

    def _command_buffer(self):
        return np.zeros(N_JOINTS)  # u_m [N m]

    def _command(self, j):
        return self.cmd[j]


class SlavePiece(StationPiece):
    """``(s_s, y_s, m) -> (s_s', a, r')``: :func:`smcspo.control.slave.slave_period`."""

    period = staticmethod(slave_period)
    out_dtype, tel_dtype = SLAVE_MESSAGE, SLAVE_TELEMETRY
    s_idx, in_idx, out_idx = "ss_idx", "m_idx", "r_idx"

    def _command_buffer(self):
        return np.zeros(1, SLAVE_COMMANDS)

    def _command(self, j):
        return self.cmd["actuator"][0, j]


class WorldPiece(_Piece):
    """``(x, u_m, a) -> x'``: the world's integration over one period, inputs held,
    the operator's intention as the knots give it at ``t = 0``
    (:func:`smcspo.world.inputs.world_inputs`), no injected torques."""

    def __init__(self, L: Layout, world, obstacles: np.ndarray, dt: float, nsub: int,
                 x0: np.ndarray, u_m0: np.ndarray, a0: np.ndarray):
        self.L, self.dt, self.nsub = L, dt, nsub
        self.w, self.obstacles = world, obstacles
        self.base_x, self.base_u, self.base_a = x0.copy(), u_m0.copy(), a0.copy()
        self.x = x0.copy()
        self.u = u_m0.copy()
        self.a = a0.copy()
        self.none = np.zeros((0, 7))
        self.stage = np.zeros((3, N_JOINTS, 2 * nsub + 1))
        world_inputs(world.knot_t, world.knot_q, world.knot_n, world.knot_kind, self.none,
                     0.0, dt, nsub, self.stage)
        self.hydraulic = world.cyl is not None
        if self.hydraulic:
            self.integ = np.zeros(3)
            self.work = np.zeros((N_WORK, x0.shape[0]))
            self._k = entry_point(integrate_hydraulic_world, self._args())
        else:
            self._k = entry_point(integrate_world, self._args())
        self.n_x = len(L.x_idx)

    def _args(self):
        w = self.w
        if self.hydraulic:
            return (w.P, w.cyl, w.sup, self.obstacles, self.none, self.stage, self.x,
                    self.integ, self.u, self.a, 0.0, self.dt, self.nsub, 0.0, self.work)
        return (w.P, self.obstacles, self.none, self.stage, self.x, self.u, self.a, 0.0,
                self.dt, self.nsub)

    def __call__(self, v):
        L, j = self.L, list(self.L.joints)
        self.x[:] = self.base_x
        self.u[:] = self.base_u
        self.a[:] = self.base_a
        nx, nj = self.n_x, len(j)
        self.x[L.x_idx] = v[:nx]
        self.u[j] = v[nx:nx + nj]
        self.a[j] = v[nx + nj:]
        self._k(*self._args())
        return self.x[L.x_idx].copy()


# --------------------------------------------------------------------------- assembly


@dataclass(frozen=True)
class Pieces:
    """The three pieces' Jacobians at one operating point, split by input and output.

    Master: ``s_m' = Mss s_m + Msy y_m + Msr r``, ``u_m = Mus ...``, ``m = Mms ...``;
    slave: ``s_s' = Sss s_s + Ssy y_s + Ssm m``, ``a = Sas ...``, ``r' = Srs ...``;
    world: ``x' = Wxx x + Wxu u_m + Wxa a``; sensors ``y_m = Cm x``, ``y_s = Cs x``.
    """

    M: np.ndarray
    S: np.ndarray
    W: np.ndarray
    Cm: np.ndarray
    Cs: np.ndarray
    n_x: int
    n_sm: int
    n_ss: int
    n_m: int
    n_r: int
    n_j: int
    #: the message fields kept (positions in the layout's ``m``, ``r``)
    m_keep: np.ndarray | None = None
    r_keep: np.ndarray | None = None

    def pruned(self) -> "Pieces":
        """The pieces without the message fields their receiver never reads (an exactly
        zero column of its Jacobian, e.g. ``xhat1_s`` at the master): such a field is a
        state no other state depends on, an eigenvalue 0, and its delay registers add
        only zeros. The other eigenvalues are unchanged."""
        nsm, nj, nss = self.n_sm, self.n_j, self.n_ss
        r_read = np.flatnonzero(np.any(self.M[:, nsm + nj:] != 0.0, axis=0))
        m_read = np.flatnonzero(np.any(self.S[:, nss + nj:] != 0.0, axis=0))
        M = np.delete(self.M, nsm + nj + np.setdiff1d(np.arange(self.n_r), r_read), axis=1)
        M = np.delete(M, nsm + nj + np.setdiff1d(np.arange(self.n_m), m_read), axis=0)
        S = np.delete(self.S, nss + nj + np.setdiff1d(np.arange(self.n_m), m_read), axis=1)
        S = np.delete(S, nss + nj + np.setdiff1d(np.arange(self.n_r), r_read), axis=0)
        return Pieces(M, S, self.W, self.Cm, self.Cs, self.n_x, nsm, nss, len(m_read),
                      len(r_read), nj, m_read, r_read)


def assemble(p: Pieces, delay: int = 0, *, delay_to_slave: int | None = None,
             delay_to_master: int | None = None) -> np.ndarray:
    """The closed loop's matrix ``A``, ``z' = A z``, from the pieces.

    State ``[x, s_m, s_s, R_1 .. R_(1+d_sm), M_1 .. M_d_ms]``: ``R_i`` the slave's
    message sent ``i`` periods ago (the master reads ``R_(1+d_sm)``; with no delay
    ``R_1`` is the channel's ``master_received``), ``M_i`` the master's sent ``i``
    periods ago (the slave reads ``M_d_ms``, or this period's message when
    ``d_ms = 0``). ``delay`` sets both directions; ``delay_to_slave`` (``d_ms``) and
    ``delay_to_master`` (``d_sm``) set one each [periods].
    """
    d_ms = delay if delay_to_slave is None else delay_to_slave
    d_sm = delay if delay_to_master is None else delay_to_master
    nx, nsm, nss, nm, nr, nj = p.n_x, p.n_sm, p.n_ss, p.n_m, p.n_r, p.n_j
    o_sm, o_ss = nx, nx + nsm
    o_r = o_ss + nss
    o_mb = o_r + nr * (1 + d_sm)
    n = o_mb + nm * d_ms
    E = np.eye(n)
    X = E[:nx]
    Ym, Ys = p.Cm @ X, p.Cs @ X
    r_in = E[o_r + nr * d_sm:o_r + nr * (d_sm + 1)]
    # master: inputs [s_m, y_m, r], outputs [s_m', u_m, m]
    M_in = np.vstack([E[o_sm:o_ss], Ym, r_in])
    M_out = p.M @ M_in
    sm_next, u_m, m = M_out[:nsm], M_out[nsm:nsm + nj], M_out[nsm + nj:]
    m_in = m if d_ms == 0 else E[o_mb + nm * (d_ms - 1):o_mb + nm * d_ms]
    S_in = np.vstack([E[o_ss:o_r], Ys, m_in])
    S_out = p.S @ S_in
    ss_next, a, r_next = S_out[:nss], S_out[nss:nss + nj], S_out[nss + nj:]
    x_next = p.W @ np.vstack([X, u_m, a])
    rows = [x_next, sm_next, ss_next, r_next]
    rows += [E[o_r + nr * i:o_r + nr * (i + 1)] for i in range(d_sm)]
    if d_ms:
        rows.append(m)
        rows += [E[o_mb + nm * i:o_mb + nm * (i + 1)] for i in range(d_ms - 1)]
    return np.vstack(rows)


def state_labels(L: Layout, p: Pieces, delay_to_slave: int = 0,
                 delay_to_master: int = 0) -> tuple[str, ...]:
    """Labels of the state of :func:`assemble` (registers marked ``@i``, ``i`` periods
    old)."""
    nx, nsm, nss, _ = L.sizes
    r_lab = L.r_labels if p.r_keep is None else tuple(L.r_labels[i] for i in p.r_keep)
    m_lab = L.m_labels if p.m_keep is None else tuple(L.m_labels[i] for i in p.m_keep)
    out = L.labels[:nx + nsm + nss] + r_lab
    for i in range(2, delay_to_master + 2):
        out += tuple(f"{s}@{i}" for s in r_lab)
    for i in range(1, delay_to_slave + 1):
        out += tuple(f"{s}@{i}" for s in m_lab)
    return out


def joint_block(labels, joint: int) -> np.ndarray:
    """Positions of one joint's entries among ``labels`` (with the shared supply)."""
    name = JOINTS[joint]
    return np.array([i for i, lab in enumerate(labels)
                     if f"[{name}]" in lab or f"[{name}," in lab or lab == "ps"], np.int64)


# --------------------------------------------------------------------------- the loop


@dataclass(frozen=True)
class Signals:
    """The signals of one period at a loop state (the layout's entries)."""

    y_m: np.ndarray
    y_s: np.ndarray
    u_m: np.ndarray
    m: np.ndarray
    a: np.ndarray
    next: np.ndarray


class LinearLoop:
    """The loop of a compiled scenario around a state ``z`` of its :class:`Layout`.

    ``compiled``: a :class:`smcspo.sim.compile.Compiled` whose operator holds still and
    whose sensors are ideal (:func:`smcspo.analysis.stability.operating_point`); ``Pm``,
    ``obstacles`` may replace its master parameters and obstacle table (margins);
    ``contact_steps``: the finite-difference steps of ``th_s``, ``om_s`` of the joints
    in contact (``{joint: (h_th, h_om)}``).
    """

    def __init__(self, compiled, layout: Layout, *, Pm=None, obstacles=None,
                 nsub: int | None = None, contact_steps=None):
        from smcspo.control.slave import first_message

        c = compiled
        w = c.world
        if (c.slave["pressure"]["declared"] > 0.0).any():
            # the slave piece is control.slave.slave_period, which has no pressure input:
            # a pressure interface would be linearised as the bridge alone, a "pressure"
            # estimator as NaN; refused rather than analysed as another loop
            raise SmcspoError(
                "hydraulic.transducers: the linear analysis models the slave station on "
                "its joint angles only; a scenario with pressure transducers (a "
                "\"pressure\" interface or estimator) is not analysed: remove "
                "[hydraulic.transducers] for it, or judge the loop with smcspo simulate")
        self.compiled, self.L = c, layout
        self.Pm = c.master if Pm is None else Pm
        self.obstacles = w.obstacles if obstacles is None else obstacles
        self.nsub = c.nsub if nsub is None else nsub
        self.dt = c.dt
        x0 = w.x0.copy()
        msg0 = np.zeros(1, SLAVE_MESSAGE)
        cmd0 = np.zeros(1, SLAVE_COMMANDS)
        ss0 = c.slave0.copy()
        first_message(c.slave, ss0, cmd0, 0.0, msg0)
        ss0["seq"] = 0
        mm0 = np.zeros(1, MASTER_MESSAGE)
        self.master = MasterPiece(layout, self.Pm, c.dt, c.master0, msg0, x0[X_TH_M:X_TH_M + 3])
        self.slave = SlavePiece(layout, c.slave, c.dt, ss0, mm0, x0[X_TH_S:X_TH_S + 3])
        self.world = WorldPiece(layout, w, self.obstacles, c.dt, self.nsub, x0,
                                np.zeros(N_JOINTS), cmd0["actuator"][0])
        self._base_rest(x0)
        self.i_th_m, self.i_th_s = layout.angle_positions()
        self.contact_steps = contact_steps or {}

    def _base_rest(self, x0):
        """The base records of the joints outside the layout: one period of the
        unperturbed loop from the compiled initial state, so that their messages and
        commands are those of the rest they hold."""
        mp, sp, wp = self.master, self.slave, self.world
        mp(self._gather_master(x0, mp.base_state, mp.base_msg))
        mp.base_msg_out = mp.out.copy()
        sp.base_msg[...] = mp.out
        sp(self._gather_slave(x0, sp.base_state, mp.out))
        mp.base_msg[...] = sp.out
        wp.base_u[:] = mp.cmd
        wp.base_a[:] = sp.cmd["actuator"][0]

    def _gather_master(self, x, S, r):
        L, j = self.L, list(self.L.joints)
        return np.concatenate([S.view(np.float64)[L.sm_idx], x[X_TH_M + np.array(j)],
                               r.view(np.float64)[L.r_idx]])

    def _gather_slave(self, x, S, m):
        L, j = self.L, list(self.L.joints)
        return np.concatenate([S.view(np.float64)[L.ss_idx], x[X_TH_S + np.array(j)],
                               m.view(np.float64)[L.m_idx]])

    # ------------------------------------------------------------ state <-> records

    def gather(self, x, master_state, slave_state, master_received) -> np.ndarray:
        """The layout's state ``z`` from the simulator's arrays (world ``x``, one-element
        ``MASTER_STATE``, ``SLAVE_STATE`` and ``SLAVE_MESSAGE`` arrays)."""
        L = self.L
        return np.concatenate([np.asarray(x)[L.x_idx], master_state.view(np.float64)[L.sm_idx],
                               slave_state.view(np.float64)[L.ss_idx],
                               master_received.view(np.float64)[L.r_idx]])

    def scatter(self, z, x, master_state, slave_state, master_received) -> None:
        """Write ``z`` into the simulator's arrays (in place; other entries kept)."""
        L = self.L
        xs, sm, ss, r = L.split(np.asarray(z, float))
        x[L.x_idx] = xs
        master_state.view(np.float64)[L.sm_idx] = sm
        slave_state.view(np.float64)[L.ss_idx] = ss
        master_received.view(np.float64)[L.r_idx] = r

    # ------------------------------------------------------------ the period map

    def steps(self, v: np.ndarray, which: str) -> np.ndarray:
        """Finite-difference steps of a piece's input vector (``FD_STEP``, cut for the
        contact states)."""
        h = FD_STEP * np.maximum(1.0, np.abs(v))
        if which == "world":
            h[:len(self.L.x_idx)] = FD_STEP * np.maximum(self.L.x_unit, np.abs(v[:len(self.L.x_idx)]))
            for j, (h_th, h_om) in self.contact_steps.items():
                for pos, cut in ((self.i_th_s[self.L.joints.index(j)], h_th),
                                 (list(self.L.x_idx).index(X_OM_S + j), h_om)):
                    h[pos] = min(h[pos], cut)
        return h

    def period(self, z: np.ndarray) -> Signals:
        """One period of the nonlinear loop from ``z`` (no delay): the signals."""
        x, sm, ss, r = self.L.split(z)
        y_m, y_s = x[self.i_th_m], x[self.i_th_s]
        nj = len(self.L.joints)
        mo = self.master(np.concatenate([sm, y_m, r]))
        sm1, u_m, m = mo[:len(sm)], mo[len(sm):len(sm) + nj], mo[len(sm) + nj:]
        so = self.slave(np.concatenate([ss, y_s, m]))
        ss1, a, r1 = so[:len(ss)], so[len(ss):len(ss) + nj], so[len(ss) + nj:]
        x1 = self.world(np.concatenate([x, u_m, a]))
        return Signals(y_m, y_s, u_m, m, a, np.concatenate([x1, sm1, ss1, r1]))

    def pieces(self, z: np.ndarray) -> Pieces:
        """The pieces' Jacobians at ``z`` (each at the inputs the loop gives it there)."""
        L = self.L
        x, sm, ss, r = L.split(z)
        s = self.period(z)
        vm = np.concatenate([sm, s.y_m, r])
        vs = np.concatenate([ss, s.y_s, s.m])
        vw = np.concatenate([x, s.u_m, s.a])
        nx, nsm, nss, nr = L.sizes
        nj = len(L.joints)
        Cm = np.zeros((nj, nx))
        Cs = np.zeros((nj, nx))
        Cm[np.arange(nj), self.i_th_m] = 1.0
        Cs[np.arange(nj), self.i_th_s] = 1.0
        return Pieces(self.master.jacobian(vm, self.steps(vm, "master")),
                      self.slave.jacobian(vs, self.steps(vs, "slave")),
                      self.world.jacobian(vw, self.steps(vw, "world")),
                      Cm, Cs, nx, nsm, nss, len(L.m_idx), nr, nj)

    def equilibrium(self, z0: np.ndarray) -> tuple[np.ndarray, Pieces, int]:
        """The fixed point of the period map from the guess ``z0``: Newton's method on
        ``f(z) - z`` with the assembled Jacobian (it converges where the loop is
        unstable, too). Returns ``(z, pieces at z, iterations)``; raises
        :class:`EquilibriumError` when it does not converge."""
        z = np.asarray(z0, float).copy()
        res_norm = np.inf
        for it in range(NEWTON_MAX_ITER + 1):
            res = self.period(z).next - z
            norm = _residual_norm(res, z)
            if not np.isfinite(norm):
                break
            if norm <= NEWTON_TOL:
                return z, self.pieces(z), it
            if it == NEWTON_MAX_ITER:
                break
            p = self.pieces(z)
            A = assemble(p)
            try:
                dz = np.linalg.solve(A - np.eye(z.size), -res)
            except np.linalg.LinAlgError:
                break
            # a damped step where the full one does not reduce the residual
            lam = 1.0
            for _ in range(8):
                z_try = z + lam * dz
                n_try = _residual_norm(self.period(z_try).next - z_try, z_try)
                if np.isfinite(n_try) and n_try < max(norm, res_norm):
                    break
                lam *= 0.5
            z = z_try
            res_norm = norm
        raise EquilibriumError(
            f"no equilibrium found: Newton's method on the period map did not converge "
            f"(residual {norm:.3g} after {it} iterations)")


def _residual_norm(res: np.ndarray, z: np.ndarray) -> float:
    """The largest residual of ``f(z) - z``, each relative to ``max(1, |z|)``."""
    return float(np.max(np.abs(res) / np.maximum(1.0, np.abs(z)))) if z.size else 0.0
