"""A virtual master for users without a haptic device: keyboard, mouse or gamepad set
the operator's intended motion, the role the hand plays in the simulator.

:class:`VirtualMasterDevice` is the simulated master device (:class:`SimulatedDevice`,
the world's master kernels paced by the clock: eq. 38 with the hand's impedance,
:mod:`smcspo.world.operator`), whose hand follows an intention read from SDL input
through pygame-ce (the ``virtual-master`` extra) instead of the scenario's
``operator.moves``. The station drives it through the same device contract
(``smcspo device-check smcspo.runtime.virtual_master:VirtualMasterDevice``).

Input, per joint ``base``, ``link2``, ``end_effector``:

- keyboard: Left/Right, Down/Up, S/W move the joint at the full rate while held;
- gamepad: axes 0, 1 (pushed up is +) and 3 (the right stick's vertical, up is +)
  move it at the axis' share of the rate (a dead zone of :data:`DEAD_ZONE`);
- mouse: dragging with the left button held moves ``base`` (x) and ``link2`` (y,
  up is +) by ``mouse_deg_per_px``, taken at most at the rate.

The intended angle moves at most ``rate_deg_s`` per second on every joint (per period:
``rate_deg_s * dt``), and stays within the master's joint range (``master.min_deg``,
``master.max_deg``; the slave's when the master has none). Over each period the
intention goes linearly from its last angle to the new one, so the hand's rate is the
intention's.

Without a display, set ``SDL_VIDEODRIVER=dummy``: the window is then virtual, and input
comes only from events posted to SDL's queue (what the tests do).

With ``input="console"`` (``smcspo teleop --console --virtual``) the velocity command
comes from the live console's page instead (:mod:`smcspo.view.live`), and pygame is not
used: the console sends it as one datagram of :data:`JOG_FORMAT` (:func:`jog_message`)
to ``127.0.0.1:jog_port``; each period the device takes what has arrived without
blocking, and a command older than :data:`JOG_STALE_S` by the device's time goes to
zero, so a console that has ended cannot leave the master moving.
"""

from __future__ import annotations

import os
import socket
import struct

import numpy as np

from smcspo.errors import RuntimeSetupError
from smcspo.paper import N_JOINTS
from smcspo.runtime.devices import MASTER, SimulatedDevice
from smcspo.units import DEG

#: Gamepad deflection below this share of full scale is ignored.
DEAD_ZONE = 0.1
#: The gamepad axis of each joint, and its sign (+1: the axis' positive direction moves
#: the joint up; SDL's vertical axes are positive down).
GAMEPAD_AXES = ((0, 1.0), (1, -1.0), (3, -1.0))
#: The console's jog datagram: a tag, then each joint's velocity command in [-1, 1].
JOG_TAG = b"SMJG"
JOG_FORMAT = "<4s3d"
#: A console command older than this, by the device's time, is taken as zero [s].
JOG_STALE_S = 0.2
#: Where the velocity command comes from.
INPUTS = ("sdl", "console")


def jog_message(velocity) -> bytes:
    """The console's datagram carrying ``velocity`` (one share of the rate per joint)."""
    return struct.pack(JOG_FORMAT, JOG_TAG, *(float(v) for v in velocity))


def _pygame():
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError:
        raise RuntimeSetupError("the virtual master needs pygame-ce: pip install "
                                "'smcspo[virtual-master]'") from None
    return pygame


def master_range(sc) -> tuple[np.ndarray, np.ndarray]:
    """The master's joint range [rad] (the slave's unless ``[master]`` gives one)."""
    lo = sc.slave.min_deg if sc.master.min_deg is None else sc.master.min_deg
    hi = sc.slave.max_deg if sc.master.max_deg is None else sc.master.max_deg
    return np.multiply(lo, DEG), np.multiply(hi, DEG)


class VirtualMasterDevice(SimulatedDevice):
    """The simulated master device held by a virtual hand (module docstring).

    Parameters
    ----------
    scenario : Scenario, str or Path, optional
        The scenario (default ``examples/free-motion``): the master's dynamics, hand
        impedance, range and start angles; its ``operator.moves`` are not used.
    rate_deg_s : float or str
        The fastest the intention moves on any joint [deg/s].
    mouse_deg_per_px : float or str
        The intention's displacement per pixel dragged [deg].
    window : bool or str
        Open a small window (SDL takes keyboard input from a focused window); with
        ``SDL_VIDEODRIVER=dummy`` it is virtual.
    input : {"sdl", "console"}
        Where the velocity command comes from: SDL through pygame (the default), or the
        live console's datagrams on ``jog_port`` (module docstring).
    jog_port : int or str, optional
        ``input="console"``: the loopback UDP port to listen on (0: any free one, then
        read :attr:`jog_address`).
    clock, watchdog_s
        As :class:`~smcspo.runtime.devices.SimulatedDevice`.
    """

    def __init__(self, scenario=None, *, rate_deg_s=30.0, mouse_deg_per_px=0.1,
                 window=True, input="sdl", jog_port=None, clock=None, watchdog_s=0.02):
        super().__init__(MASTER, scenario, clock=clock, watchdog_s=float(watchdog_s))
        self.rate = float(rate_deg_s) * DEG
        if not self.rate > 0:
            raise RuntimeSetupError(f"rate_deg_s: must be > 0 deg/s, got {rate_deg_s}")
        self.mouse_gain = float(mouse_deg_per_px) * DEG
        self.window = window not in (False, "0", "false", "False", "no")
        #: The operator's intended angles [rad] (3,), and the velocity command of
        #: each joint from keys and axes, a share of the rate in [-1, 1].
        self.intention = np.zeros(N_JOINTS)
        self.velocity = np.zeros(N_JOINTS)
        self._keys = np.zeros((N_JOINTS, 2), bool)  # held: (down, up) per joint
        self._axes = np.zeros(N_JOINTS)
        self._pending = np.zeros(N_JOINTS)  # mouse displacement not yet taken [rad]
        self._dragging = False
        self._joysticks = []
        if input not in INPUTS:
            raise RuntimeSetupError(f"input: must be one of {', '.join(INPUTS)}, got {input!r}")
        self.input = input
        if input == "console":
            try:
                self.jog_port = int(jog_port)
            except (TypeError, ValueError):
                raise RuntimeSetupError("jog_port: the console input needs a UDP port "
                                        f"(0..65535), got {jog_port!r}") from None
            if not 0 <= self.jog_port <= 65535:
                raise RuntimeSetupError(f"jog_port: must be in 0..65535, got {jog_port!r}")
        self._jog_sock = None
        self._jog_at = -np.inf  # the device's time of the last console command [s]

    def open(self) -> None:
        pg = _pygame() if self.input == "sdl" else None
        super().open()
        sc = self.world.scenario
        self.lo, self.hi = master_range(sc)
        self.world.live_intention()
        self.intention[:] = np.clip(self.world.x[0:N_JOINTS], self.lo, self.hi)
        if pg is None:
            from smcspo.runtime.processes import LOOPBACK

            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.bind((LOOPBACK, self.jog_port))
            except OSError as e:
                sock.close()
                raise RuntimeSetupError(f"jog_port {self.jog_port}: cannot listen on "
                                        f"{LOOPBACK} ({e.strerror})") from None
            sock.setblocking(False)
            self._jog_sock = sock
            #: where the console sends its commands (host, port)
            self.jog_address = sock.getsockname()
            self._pg = None
            return
        pg.display.init()
        pg.joystick.init()
        if self.window:
            try:
                pg.display.set_mode((360, 120))
                pg.display.set_caption("smcspo virtual master: arrows, S/W, mouse, gamepad")
            except pg.error as e:
                raise RuntimeSetupError(f"the virtual master cannot open its window ({e}); "
                                        "without a display set SDL_VIDEODRIVER=dummy") from None
        self._bindings = {pg.K_LEFT: (0, 0), pg.K_RIGHT: (0, 1), pg.K_DOWN: (1, 0),
                          pg.K_UP: (1, 1), pg.K_s: (2, 0), pg.K_w: (2, 1)}
        self._joysticks = [pg.joystick.Joystick(i) for i in range(pg.joystick.get_count())]
        self._pg = pg

    def poll(self) -> None:
        """Take the input events queued since the last poll into the velocity command
        and the mouse's pending displacement."""
        if self._jog_sock is not None:
            self._poll_console()
            return
        pg = self._pg
        for e in pg.event.get():
            if e.type in (pg.KEYDOWN, pg.KEYUP) and e.key in self._bindings:
                j, up = self._bindings[e.key]
                self._keys[j, up] = e.type == pg.KEYDOWN
            elif e.type == pg.JOYAXISMOTION:
                for j, (axis, sign) in enumerate(GAMEPAD_AXES):
                    if e.axis == axis:
                        v = float(e.value)
                        self._axes[j] = 0.0 if abs(v) < DEAD_ZONE else sign * max(-1.0, min(1.0, v))
            elif e.type == pg.JOYDEVICEADDED:
                self._joysticks.append(pg.joystick.Joystick(e.device_index))
            elif e.type == pg.MOUSEBUTTONDOWN and e.button == 1:
                self._dragging = True
            elif e.type == pg.MOUSEBUTTONUP and e.button == 1:
                self._dragging = False
            elif e.type == pg.MOUSEMOTION and self._dragging:
                self._pending[0] += e.rel[0] * self.mouse_gain
                self._pending[1] -= e.rel[1] * self.mouse_gain
        keys = self._keys[:, 1].astype(float) - self._keys[:, 0]
        np.clip(keys + self._axes, -1.0, 1.0, out=self.velocity)

    def _poll_console(self) -> None:
        """Take the console's newest command (datagrams not of :data:`JOG_FORMAT`, or
        not finite, are ignored; values are clipped to [-1, 1]), or zero once the last
        one is older than :data:`JOG_STALE_S`. Never blocks."""
        size = struct.calcsize(JOG_FORMAT)
        while True:
            try:
                data = self._jog_sock.recv(64)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. an ICMP error of an earlier send: nothing to take
                continue
            if len(data) != size:
                continue
            tag, *v = struct.unpack(JOG_FORMAT, data)
            if tag != JOG_TAG or not np.all(np.isfinite(v)):
                continue
            np.clip(v, -1.0, 1.0, out=self.velocity)
            self._jog_at = self.world.t
        if self.world.t - self._jog_at > JOG_STALE_S:
            self.velocity[:] = 0.0

    def apply(self, now: float) -> None:
        """The period's motor commands (as the simulated device), and the intention
        over the period: moved by the velocity command and the mouse, at most
        ``rate * dt`` per joint, within the joint range."""
        super().apply(now)
        step_max = self.rate * self.world.dt
        want = self.velocity * step_max + self._pending
        step = np.clip(want, -step_max, step_max)
        start = self.intention.copy()
        moved = start + step
        np.clip(moved, self.lo, self.hi, out=self.intention)
        if self._pending.any():
            # what the mouse asked beyond the rate waits; against a limit it is dropped
            self._pending = np.where(moved == self.intention, want - step, 0.0)
        self.world.intend(start, self.intention)

    def read(self):
        self.poll()
        return super().read()

    def close(self) -> None:
        super().close()
        if self._jog_sock is not None:
            self._jog_sock.close()
            self._jog_sock = None
        pg = getattr(self, "_pg", None)
        if pg is not None:
            pg.display.quit()
            pg.joystick.quit()
