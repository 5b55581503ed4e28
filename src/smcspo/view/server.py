"""The console's page, served by viser (a Python server and its three.js client, built
into the wheel: nothing is fetched from a CDN; docs/console.md says why viser).

What the page has (issue 15):

- the 3-D view: the slave arm (:mod:`smcspo.view.scene`), the master ghosted over it
  (thinner, light), the obstacles of ``environment.obstacles`` (dark; black and thick
  while the slave touches them), and at each joint's link the true reaction torque
  ``tau_e`` and its estimate ``tau_e_hat`` (eq. 45-46) as arrows;
- plots (uPlot) of the master's and the slave's angles, the error, ``tau_e`` against
  ``tau_e_hat`` and ``tau_h_hat`` (eq. 44), decimated to
  :data:`smcspo.view.replay.PLOT_POINTS` and drawn up to the current time;
- the playback (time slider, play/pause, speed), and the state machine's controls
  (engage, stop, reset) beside the safety state, the watchdogs, the link quality and the
  loop timing.

In replay the controls act on the display: stop shows ``protective_stop`` and pauses;
reset returns to the recorded state; engage plays on (refused while stopped, as the
state machine refuses an engage before a reset). Live (:mod:`smcspo.view.live`), they
are passed on to the stations, and the state shown is the one the stations report.

Live with the virtual master (``smcspo teleop --console --virtual``), a "Virtual master"
folder holds a jog slider per joint: the velocity command of
:class:`smcspo.runtime.virtual_master.VirtualMasterDevice`, a share in [-1, 1] of its
rate, moved with the mouse (viser passes no key presses and releases to Python, and no
gamepad). :meth:`Console.jog_command` is what :mod:`smcspo.view.live` sends the device;
it is zero while no page is connected, and a page that disconnects sets the sliders back
to zero.
"""

from __future__ import annotations

import threading
import time
from html import escape
from typing import Callable

import numpy as np

from smcspo.paper import JOINTS
from smcspo.view import scene
from smcspo.view.replay import Run

DEG = np.pi / 180.0
#: Colours (Okabe-Ito, safe for colour-blind readers), RGB.
SLAVE_RGB = (213, 94, 0)        # vermilion
MASTER_RGB = (86, 180, 233)     # sky blue
TAU_E_RGB = (0, 114, 178)       # blue
TAU_E_HAT_RGB = (204, 121, 167)  # reddish purple
OBSTACLE_RGB = (110, 110, 110)
CONTACT_RGB = (0, 0, 0)
#: How far the estimate's arrow is drawn beside the true torque's, along the joint's axis [m].
ESTIMATE_OFFSET_M = 0.07
#: Playback speeds offered, times real time.
SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "5", "10")
#: Screen updates per second while playing.
PLAY_HZ = 20.0
#: Live: plot updates per second (each sends the plots' data whole).
LIVE_PLOT_HZ = 1.0


def _hex(rgb) -> str:
    return "#%02x%02x%02x" % tuple(rgb)


def _absmax(v: np.ndarray) -> float:
    v = np.abs(v[np.isfinite(v)])
    return float(v.max()) if v.size else 0.0


def active_joints(run: Run) -> list[int]:
    """Indices of the joints that move or meet a torque (all three if none does): the
    joints the plots show."""
    out = [j for j in range(len(JOINTS))
           if np.ptp(run.signals["theta_m_deg"][:, j]) > 1e-6
           or np.any(run.signals["tau_e_Nm"][:, j] != 0.0)]
    return out or list(range(len(JOINTS)))


class Console:
    """The page of one run. ``clock``: seconds, monotonic (injected so a test can drive
    the playback without the wall clock). ``live``: the run is being filled as it
    happens (:mod:`smcspo.view.live`): no playback, and engage, stop and reset call
    ``on_request`` with their name instead of acting on the display. ``jog`` (live):
    show the virtual master's jog sliders (:meth:`jog_command`)."""

    def __init__(self, run: Run, *, host: str = "127.0.0.1", port: int = 8080,
                 clock: Callable[[], float] = time.monotonic, live: bool = False,
                 on_request: Callable[[str], None] | None = None, jog: bool = False):
        import viser

        self.run = run
        self.live = live
        self.on_request = on_request
        self.jog = bool(jog and live)
        self.jog_sliders = []
        self._jog_theta = np.full(len(JOINTS), np.nan)
        #: the angles drawn last [rad], held where a sample has none (render)
        self._drawn = {k: np.zeros(len(JOINTS)) for k in ("theta_s_deg", "theta_m_deg")}
        #: live: seconds since each process's last row reached the tap (smcspo.view.live)
        self.live_status: dict[str, float] = {}
        #: live: each process's loop, (periods, overruns, longest recent period [s])
        self.live_timing: dict[str, tuple[float, float, float]] = {}
        self.clock = clock
        self.geom = scene.ArmGeometry.from_scenario(run.scenario)
        self.obstacles = list((run.scenario.get("environment") or {}).get("obstacles") or ())
        self.joints = active_joints(run)
        self.plot_k = run.plot_index()
        self.tau_max = {j: max(_absmax(run.signals["tau_e_Nm"][:, j]),
                               _absmax(run.signals["tau_e_hat_Nm"][:, j])) for j in range(3)}
        self.t = 0.0
        self.playing = False
        self.stopped = False
        self.note = ""
        self._lock = threading.RLock()
        self._last_plot_n = -1
        self._plots_at = -np.inf
        self.server = viser.ViserServer(host=host, port=port, label="smcspo console",
                                        verbose=False)
        self._build_scene()
        self._build_gui()
        self.render(0.0)
        self._alive = True
        self._player = threading.Thread(target=self._play_loop, daemon=True)
        self._player.start()

    @property
    def port(self) -> int:
        return self.server.get_port()

    # ----------------------------------------------------------------- building

    def _build_scene(self) -> None:
        sc = self.server.scene
        sc.set_up_direction("+z")
        sc.add_grid("/floor", width=3.0, height=3.0, cell_size=0.25)
        g = self.geom
        reach = g.link2_m + g.end_effector_m
        self.server.initial_camera.position = (0.4 * reach, -2.2 * reach, 1.2 * reach)
        self.server.initial_camera.look_at = (0.3 * reach, 0.0, 0.3 * reach)
        zeros = np.zeros((3, 2, 3), np.float32)
        self.h_slave = sc.add_line_segments("/slave/links", zeros, SLAVE_RGB, thickness=0.06)
        self.h_slave_joints = [sc.add_icosphere(f"/slave/joint{i}", radius=0.05, color=SLAVE_RGB)
                               for i in range(3)]
        self.h_master = sc.add_line_segments("/master/links", zeros, MASTER_RGB, thickness=0.025)
        self.h_obstacles = [sc.add_line_segments(f"/environment/obstacle{i}",
                                                 np.zeros((1, 2, 3), np.float32),
                                                 OBSTACLE_RGB, thickness=0.02)
                            for i in range(len(self.obstacles))]
        one = np.zeros((1, 2, 3), np.float32)
        self.h_tau_e = [sc.add_arrows(f"/torque/tau_e_{JOINTS[j]}", one, TAU_E_RGB,
                                      shaft_radius=0.012, head_radius=0.03, head_length=0.06)
                        for j in range(3)]
        self.h_tau_e_hat = [sc.add_arrows(f"/torque/tau_e_hat_{JOINTS[j]}", one, TAU_E_HAT_RGB,
                                          shaft_radius=0.008, head_radius=0.022,
                                          head_length=0.05)
                            for j in range(3)]

    def _build_gui(self) -> None:
        from viser import uplot

        gui, run = self.server.gui, self.run
        name = run.scenario.get("name", run.path.name)
        gui.add_markdown(f"**smcspo console**: {'live, ' if self.live else 'replay of '}"
                         f"`{escape(str(run.path))}` ({escape(str(name))}, "
                         f"{run.duration_s:.3f} s)")
        with gui.add_folder("Playback"):
            step = float(np.median(np.diff(run.time))) if run.time.size > 1 else 0.001
            self.slider = gui.add_slider("time [s]", min=0.0, max=max(run.duration_s, step),
                                         step=step, initial_value=0.0)
            self.play_button = gui.add_button("play")
            self.speed = gui.add_dropdown("speed [x real time]", SPEEDS, initial_value="1")
            if self.live:  # the time is the system's
                self.slider.disabled = self.play_button.disabled = self.speed.disabled = True
        with gui.add_folder("Safety"):
            self.state_html = gui.add_html("")
            self.engage_button = gui.add_button("engage")
            self.stop_button = gui.add_button("stop", color="red")
            self.reset_button = gui.add_button("reset")
        if self.jog:
            with gui.add_folder("Virtual master"):
                gui.add_markdown("Jog: each joint's velocity command, a share of the "
                                 "virtual master's rate (held until set back to 0).")
                self.jog_sliders = [gui.add_slider(f"jog {name}", min=-1.0, max=1.0,
                                                   step=0.05, initial_value=0.0)
                                    for name in JOINTS]
                self.jog_zero_button = gui.add_button("jog: all to 0")
                self.jog_html = gui.add_html("")
            self.jog_zero_button.on_click(lambda ev: self.jog_zero())
            self.server.on_client_disconnect(lambda client: self._jog_disconnected())
        with gui.add_folder("Link and loop"):
            self.link_html = gui.add_html("")
            self.timing_html = gui.add_html(self._timing_html())
        with gui.add_folder("Torques now [N m]"):
            self.torque_html = gui.add_html("")
        self.plots = {}
        t = run.time[self.plot_k[:1]]
        x_scale = {"x": {"time": False, "auto": False, "range": (0.0, max(run.duration_s, 1e-3))}}
        palette = ((0, 114, 178), (213, 94, 0), (0, 158, 115), (204, 121, 167),
                   (230, 159, 0), (86, 180, 233))
        specs = {
            "angles": ("angles [deg]", [(f"theta_m {JOINTS[j]}", "theta_m_deg", j) for j in self.joints]
                       + [(f"theta_s {JOINTS[j]}", "theta_s_deg", j) for j in self.joints]),
            "error": ("error theta_m - theta_s [deg]",
                      [(f"error {JOINTS[j]}", "error_deg", j) for j in self.joints]),
            "tau_e": ("tau_e and tau_e_hat [N m]",
                      [(f"tau_e {JOINTS[j]}", "tau_e_Nm", j) for j in self.joints]
                      + [(f"tau_e_hat {JOINTS[j]}", "tau_e_hat_Nm", j) for j in self.joints]),
            "tau_h_hat": ("tau_h_hat [N m]",
                          [(f"tau_h_hat {JOINTS[j]}", "tau_h_hat_Nm", j) for j in self.joints]),
        }
        with gui.add_folder("Plots"):
            for key, (title, series) in specs.items():
                ser = [uplot.Series(label="t [s]")] + [
                    uplot.Series(label=lab, stroke=_hex(palette[i % len(palette)]), width=1.5)
                    for i, (lab, _, _) in enumerate(series)]
                data = (t, *(run.signals[s][self.plot_k[:1], j] for _, s, j in series))
                self.plots[key] = (gui.add_uplot(data, tuple(ser), title=title, scales=x_scale,
                                                 aspect=2.0), series)
        self.slider.on_update(lambda ev: self.render(float(self.slider.value)))
        self.play_button.on_click(lambda ev: self.toggle_play())
        self.engage_button.on_click(lambda ev: self.engage())
        self.stop_button.on_click(lambda ev: self.stop())
        self.reset_button.on_click(lambda ev: self.reset())

    def _timing_html(self) -> str:
        tim = self.run.timing
        if self.live:
            return ("<p><b>loop timing</b>: written at the end of the run (timing.json; "
                    "smcspo view DIR shows it)</p>")
        if not tim:
            return ("<p><b>loop timing</b>: none recorded (an offline simulation: no "
                    "timing.json)</p>")
        rows = []
        for role, t in tim.items():
            if not isinstance(t, dict):
                continue
            if t.get("missing"):
                rows.append(f"<tr><td>{escape(role)}</td><td colspan=3>no timing (killed?)</td></tr>")
                continue
            p, lat = t.get("period_us", {}), t.get("latency_us", {})
            rows.append(f"<tr><td>{escape(role)}</td><td>{p.get('p99', float('nan')):.0f}</td>"
                        f"<td>{t.get('overruns', 0)}/{t.get('periods', 0)}</td>"
                        f"<td>{lat.get('p99', float('nan')):.0f}</td></tr>")
        return ("<p><b>loop timing</b></p><table><tr><th>process</th><th>period p99 "
                "[us]</th><th>overruns</th><th>latency p99 [us]</th></tr>"
                + "".join(rows) + "</table>")

    # ----------------------------------------------------------------- actions

    def toggle_play(self) -> None:
        with self._lock:
            if self.playing:
                self.pause()
            else:
                self.play()

    def play(self) -> None:
        with self._lock:
            if self.stopped:
                self.note = "engage refused: protective stop (reset first)"
                self._show_state()
                return
            if self.t >= self.run.duration_s:
                self.slider.value = 0.0
            self.playing = True
            self._t_wall = self.clock()
            self.play_button.label = "pause"

    def pause(self) -> None:
        with self._lock:
            self.playing = False
            self.play_button.label = "play"

    def _ask(self, name: str) -> bool:
        """Live: pass the request on to the stations; whether it was live."""
        if not self.live:
            return False
        with self._lock:
            if self.on_request is None:
                self.note = f"{name}: this console cannot reach the stations"
            else:
                self.on_request(name)
                self.note = f"{name} sent at t = {self.t:.3f} s"
            self._show_state()
        return True

    def jog_command(self) -> np.ndarray:
        """Live with ``jog``: the velocity command of each joint in [-1, 1] (zero while no
        page is connected)."""
        if not self.jog_sliders or not self.server.get_clients():
            return np.zeros(len(JOINTS))
        return np.clip([float(h.value) for h in self.jog_sliders], -1.0, 1.0)

    def jog_zero(self) -> None:
        """Set every jog slider to 0 (the virtual master holds its intention)."""
        for h in self.jog_sliders:
            h.value = 0.0

    def _jog_disconnected(self) -> None:
        if not self.server.get_clients():
            self.jog_zero()

    def engage(self) -> None:
        if not self._ask("engage"):
            self.play()

    def stop(self) -> None:
        """Stop: the displayed state becomes ``protective_stop`` and the replay pauses
        (live: the stations are asked to stop, and show it once they have)."""
        if self._ask("stop"):
            return
        with self._lock:
            self.stopped = True
            self.note = f"stop pressed at t = {self.t:.3f} s"
            self.pause()
            self._show_state()

    def reset(self) -> None:
        if self._ask("reset"):
            return
        with self._lock:
            self.note = "reset: the recorded state" if self.stopped else "reset: not stopped"
            self.stopped = False
            self._show_state()

    def follow(self, t: float) -> None:
        """Live: draw the run at ``t`` [s], the newest time received; the (disabled)
        slider shows it."""
        with self._lock:
            step = float(self.slider.step)
            t = float(np.clip(round(t / step) * step, 0.0, self.slider.max))
            if self.slider.value != t:
                self.slider.value = t  # on_update draws it
            else:
                self.render(t)

    def _play_loop(self) -> None:
        while self._alive:
            time.sleep(1.0 / PLAY_HZ)
            with self._lock:
                if not self.playing:
                    continue
                now = self.clock()
                t = self.t + (now - self._t_wall) * float(self.speed.value)
                self._t_wall = now
                if t >= self.run.duration_s:
                    t = self.run.duration_s
                    self.pause()
                self.slider.value = t

    # ----------------------------------------------------------------- drawing

    def displayed_state(self) -> dict[str, str]:
        if self.stopped:
            return {"master": "protective_stop", "slave": "protective_stop"}
        return self.run.state_at(self.t)

    def _show_state(self) -> None:
        st = self.displayed_state()
        refused = next((f"{e.get('side')} {e.get('request')} at {float(e['t']):.3f} s "
                        f"({e.get('why')})" for e in reversed(self.run.events_until(self.t))
                        if e.get("event") == "refused"), "")
        source = ("live: the stations' events.jsonl as they write it" if self.live else
                  "operator stop in replay" if self.stopped else
                  "recorded (events.jsonl)" if self.run.events else
                  "no events.jsonl: an offline simulation runs engaged throughout")
        self.state_html.content = (
            f"<div class='smcspo-state' data-master='{st['master']}' data-slave='{st['slave']}'>"
            f"<b>safety state</b>: master <b>{st['master']}</b>, slave <b>{st['slave']}</b>"
            f"<br><small>{escape(source)}</small>"
            + (f"<br><small>{escape(self.note)}</small>" if self.note else "")
            + (f"<br><small>last refused request: {escape(refused)}</small>" if refused else "")
            + "</div>")

    def render(self, t: float) -> None:
        """Draw the run at ``t`` [s]: arm, ghost, obstacles, arrows, state, plots."""
        with self._lock:
            run = self.run
            self.t = float(np.clip(t, 0.0, run.duration_s))
            s = run.sample(self.t)
            # live: a joint with no value at t yet (the newest time may come from another
            # part's row) keeps the angle drawn last; nothing received yet is drawn at zero
            drawn = self._drawn
            for k in drawn:
                v = np.asarray(s[k], float) * DEG
                drawn[k] = np.where(np.isfinite(v), v, drawn[k])
            th_s, th_m = drawn["theta_s_deg"], drawn["theta_m_deg"]
            p_s, p_m = scene.forward(self.geom, th_s), scene.forward(self.geom, th_m)
            self.h_slave.points = np.stack([p_s[:-1], p_s[1:]], axis=1).astype(np.float32)
            for h, p in zip(self.h_slave_joints, p_s[1:]):
                h.position = tuple(p)
            self.h_master.points = np.stack([p_m[:-1], p_m[1:]], axis=1).astype(np.float32)
            for h, ob in zip(self.h_obstacles, self.obstacles):
                j = JOINTS.index(ob["joint"])
                touching = s["tau_contact_Nm"][j] != 0.0
                h.points = scene.obstacle_wall(self.geom, th_s, ob)[None].astype(np.float32)
                h.colors = np.array(CONTACT_RGB if touching else OBSTACLE_RGB, np.uint8)
                h.thickness = 0.05 if touching else 0.02
            for j in range(3):
                for h, name, off in ((self.h_tau_e[j], "tau_e_Nm", 0.0),
                                     (self.h_tau_e_hat[j], "tau_e_hat_Nm", ESTIMATE_OFFSET_M)):
                    tau = float(s[name][j])
                    if not np.isfinite(tau):
                        h.visible = False
                        continue
                    if self.live:  # the run's largest so far
                        self.tau_max[j] = max(self.tau_max[j], abs(tau))
                    arrow = scene.torque_arrow(self.geom, th_s, JOINTS[j], tau, self.tau_max[j],
                                               offset_m=off)
                    big = np.linalg.norm(arrow[1] - arrow[0]) > 0.01
                    h.visible = bool(big)
                    if big:
                        h.points = arrow[None].astype(np.float32)
            self.torque_html.content = "<table><tr><th></th><th>tau_e</th><th>tau_e_hat</th><th>tau_h_hat</th></tr>" + "".join(
                f"<tr><td>{JOINTS[j]}</td><td>{s['tau_e_Nm'][j]:.1f}</td>"
                f"<td>{s['tau_e_hat_Nm'][j]:.1f}</td><td>{s['tau_h_hat_Nm'][j]:.1f}</td></tr>"
                for j in range(3)) + "</table>"
            link = run.link_at(self.t)
            refused = ", ".join(f"{k} {v}" for k, v in link["refused"].items()) or "none"
            wd = "; ".join(link["watchdog"]) or "none tripped"
            heard = ", ".join(f"{r} {a * 1e3:.0f} ms" if np.isfinite(a) else f"{r} not yet"
                              for r, a in self.live_status.items())
            loop = ", ".join(f"{r} {int(o)}/{int(n)} overruns, longest recent period "
                             f"{p * 1e3:.2f} ms" for r, (n, o, p) in self.live_timing.items())
            self.link_html.content = (f"<p><b>link</b>: packets refused: {escape(refused)}"
                                      f"<br><b>watchdogs</b>: {escape(wd)}"
                                      + (f"<br><b>last row from</b>: {escape(heard)}"
                                         f"<br><b>loop</b>: {escape(loop or 'not yet')}"
                                         if self.live else "")
                                      + "</p>" if run.events or self.live else
                                      "<p><b>link</b>: none (an offline simulation: the "
                                      "channel is simulated, no packets)<br><b>watchdogs</b>: "
                                      "none (no events.jsonl)</p>")
            if self.jog:
                # the newest angle received (the time shown may be a slave row's, ahead)
                th = s["theta_m_deg"]
                self._jog_theta = np.where(np.isfinite(th), th, self._jog_theta)
                self.jog_html.content = (
                    "<p class='smcspo-master' " + " ".join(
                        f"data-{name.replace('_', '-')}='{self._jog_theta[j]:.3f}'"
                        for j, name in enumerate(JOINTS)) + "><b>theta_m [deg]</b>: "
                    + ", ".join(f"{name} {self._jog_theta[j]:.1f}"
                                for j, name in enumerate(JOINTS)) + "</p>")
            self._show_state()
            self._update_plots()

    def _update_plots(self) -> None:
        k = self.plot_k[self.plot_k <= self.run.index_at(self.t)]
        if k.size == self._last_plot_n:
            return
        if self.live:  # every plot's data is sent whole: not at every frame
            now = self.clock()
            if now - self._plots_at < 1.0 / LIVE_PLOT_HZ:
                return
            self._plots_at = now
        self._last_plot_n = k.size
        k = k if k.size else self.plot_k[:1]
        t = self.run.time[k]
        for handle, series in self.plots.values():
            handle.data = (t, *(self.run.signals[s][k, j] for _, s, j in series))

    def close(self) -> None:
        self._alive = False
        self.server.stop()
