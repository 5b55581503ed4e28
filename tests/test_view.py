"""``smcspo view`` in a real browser: the console is started on a stored run (a short
simulation made here) and driven with Playwright in headless Chromium (Debian's
package, software WebGL). Checked on pixels, not on the DOM: the 3-D canvas has the
slave arm drawn in its colour, moving the slider to the run's end moves the arm, the
uPlot plots are redrawn, and the stop button turns the displayed state into
``protective_stop``. Nothing is requested from outside the loopback server. Screenshots
are kept in ``$SMCSPO_VIEW_ARTIFACTS`` (default: the test's tmp folder).

Needs Chromium (``apt-get install chromium``) and the ``playwright`` package (the test
extra); skipped, saying which, where either is missing. Every wait is bounded
(:data:`LOAD_S`, generous: software WebGL on a loaded machine).
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import CHROMIUM
from smcspo.view import scene

needs_browser = pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium on this machine (Debian: apt-get install chromium)")

#: Longest wait for the server to print its address, the page to load, a redraw [s].
LOAD_S = 300.0
#: The slave's colour (server.SLAVE_RGB) as the canvas shows it, lit and blended: a
#: pixel counts as "slave" when red leads blue by this much and green sits between.
SLAVE_RED_OVER_BLUE = 50
#: Fewest slave-coloured pixels the arm must cover at 1000x650 (it covers thousands).
MIN_ARM_PIXELS = 300
#: Fewest pixels the slider's move must change, and least move of the arm's centroid [px].
MIN_CHANGED_PIXELS = 300
MIN_CENTROID_MOVE_PX = 10.0

#: The run: the end effector swung 0 -> 70 deg onto an object at 55 deg, the 2nd link
#: raised 10 -> 30 deg; 3 s.
RUN = """
name = "view-test"
duration_s = 3.0
[[operator.moves]]
joint = "end_effector"
times_s = [0.0, 0.2, 2.5]
angles_deg = [0.0, 0.0, 70.0]
[[operator.moves]]
joint = "link2"
times_s = [0.0, 0.2, 2.5]
angles_deg = [10.0, 10.0, 30.0]
[[environment.obstacles]]
joint = "end_effector"
position_deg = 55.0
side = "above"
stiffness = 2.0e4
damping = 500.0
"""


def _env() -> dict:
    env = dict(os.environ)
    src = str(Path(__file__).resolve().parents[1] / "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory) -> Path:
    d = os.environ.get("SMCSPO_VIEW_ARTIFACTS")
    out = Path(d) if d else tmp_path_factory.mktemp("view-artifacts")
    out.mkdir(parents=True, exist_ok=True)
    return out


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("view-run")
    (d / "run.toml").write_text(RUN)
    p = subprocess.run([sys.executable, "-m", "smcspo", "simulate", str(d / "run.toml"),
                        "--out", str(d / "run")], capture_output=True, text=True,
                       env=_env(), timeout=1200)
    assert p.returncode == 0, p.stderr[-2000:]
    return d / "run"


@pytest.fixture(scope="module")
def server(run_dir):
    """``smcspo view RUN --port P`` in its own process; the URL it prints."""
    pytest.importorskip("viser", reason="no viser (pip install 'smcspo[view]')")
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "smcspo", "view", str(run_dir),
                             "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=_env())
    lines: list[str] = []
    ready = threading.Event()

    def read():
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("smcspo console: "):
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        assert ready.wait(LOAD_S), "".join(lines)[-2000:]
        url = next(s for s in lines if s.startswith("smcspo console: ")).split()[2]
        assert url == f"http://127.0.0.1:{port}/"  # loopback by default
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextlib.contextmanager
def console_page(url: str):
    """The console at ``url`` in headless Chromium, once its 3-D canvas (marked
    ``data-smcspo=scene``) and its safety state are on the page; ``.requests``: every
    URL it asked for."""
    playwright_api = pytest.importorskip("playwright.sync_api",
                                         reason="no playwright (pip install 'smcspo[test]')")
    requests: list[str] = []
    with playwright_api.sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=CHROMIUM, headless=True,
            args=["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                  "--ignore-gpu-blocklist"])
        try:
            pg = browser.new_page(viewport={"width": 1400, "height": 900})
            pg.set_default_timeout(LOAD_S * 1000)
            pg.on("request", lambda r: requests.append(r.url))
            pg.on("websocket", lambda ws: requests.append(ws.url))
            pg.goto(url)
            pg.wait_for_function("document.querySelectorAll('canvas').length >= 2")
            # viser's notice of software WebGL sits over the canvas: not the arm's
            pg.add_style_tag(content=".mantine-Notifications-root{display:none !important}")
            pg.evaluate("""() => { const c = [...document.querySelectorAll('canvas')]
                .filter(c => !c.closest('.u-wrap'))
                .sort((a, b) => b.width * b.height - a.width * a.height)[0];
                c.dataset.smcspo = 'scene'; }""")
            pg.wait_for_function("document.querySelector('.smcspo-state') !== null")
            pg.requests = requests
            yield pg
        finally:
            browser.close()


@pytest.fixture(scope="module")
def page(server):
    with console_page(server) as pg:
        yield pg


def _pixels(pg, path: Path) -> np.ndarray:
    """The 3-D canvas as RGB, cut left of the GUI panel (which floats over it: its red
    stop button is not the arm)."""
    from PIL import Image

    canvas = pg.locator("canvas[data-smcspo=scene]").bounding_box()
    # the page cut to the canvas: an element's screenshot waits for the element to be
    # still, which a live page never is
    pg.screenshot(path=str(path), clip=canvas, timeout=LOAD_S * 1000)
    a = np.asarray(Image.open(path).convert("RGB")).astype(int)
    panel_left = pg.get_by_role("button", name="stop", exact=True).bounding_box()["x"] - 40
    return a[:, : int(panel_left - canvas["x"])]


def _slave_mask(a: np.ndarray) -> np.ndarray:
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    return (r - b > SLAVE_RED_OVER_BLUE) & (r >= g) & (g >= b)


def _wait_for_arm(pg, path: Path, changed_from: np.ndarray | None = None) -> np.ndarray:
    """Screenshots until the arm is drawn (and differs from ``changed_from``)."""
    deadline = time.monotonic() + LOAD_S
    while True:
        a = _pixels(pg, path)
        m = _slave_mask(a)
        if m.sum() >= MIN_ARM_PIXELS and (
                changed_from is None or (m != _slave_mask(changed_from)).sum() >= MIN_CHANGED_PIXELS):
            return a
        if time.monotonic() > deadline:
            return a
        pg.wait_for_timeout(2000)


def _slider_to(pg, key: str) -> str:
    thumb = pg.locator("[role=slider]").first
    thumb.focus()
    thumb.press(key)
    return thumb.get_attribute("aria-valuenow")


def _plots(pg) -> list[str]:
    return pg.evaluate("[...document.querySelectorAll('.u-wrap canvas')].map(c => c.toDataURL())")


def test_the_kinematics_put_the_links_where_the_angles_say():
    """Contract of the drawing: link2 horizontal and the end effector hanging at zero
    angles; rotating the base turns the whole arm about +z, lengths unchanged."""
    g = scene.ArmGeometry.from_scenario({})
    p = scene.forward(g, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(p[1], [0, 0, g.base_height_m])
    np.testing.assert_allclose(p[2], [g.link2_m, 0, g.base_height_m])
    np.testing.assert_allclose(p[3], [g.link2_m, 0, g.base_height_m - g.end_effector_m])
    q = scene.forward(g, [math.pi / 2, math.radians(30), math.radians(40)])
    np.testing.assert_allclose(np.linalg.norm(np.diff(q, axis=0), axis=1),
                               [g.base_height_m, g.link2_m, g.end_effector_m], atol=1e-12)
    np.testing.assert_allclose(q[:, 0], 0.0, atol=1e-12)  # base at 90 deg: the arm in +y
    for j in ("base", "link2", "end_effector"):  # positive torque arrow: the way th grows
        th = np.radians([20.0, 30.0, 40.0])
        k = ("base", "link2", "end_effector").index(j)
        th2 = th.copy()
        th2[k] += 1e-6
        end = 3 if j != "link2" else 2
        move = scene.forward(g, th2)[end] - scene.forward(g, th)[end]
        _, d = scene.tangent(g, th, j)
        np.testing.assert_allclose(d, move / np.linalg.norm(move), atol=1e-5)
        # and it is the joint's axis crossed with the lever from the joint to that end
        lever = scene.forward(g, th)[end] - scene.forward(g, th)[(0, 1, 2)[k]]
        turn = np.cross(scene.joint_axis(th, j), lever)
        np.testing.assert_allclose(d, turn / np.linalg.norm(turn), atol=1e-12)


@needs_browser
def test_the_scene_renders_the_arm(page, artifacts):
    a = _wait_for_arm(page, artifacts / "view-start.png")
    assert _slave_mask(a).sum() >= MIN_ARM_PIXELS, "no slave-coloured pixels in the 3-D view"


@needs_browser
def test_the_slider_moves_the_arm_and_the_plots_update(page, artifacts):
    _slider_to(page, "Home")
    start = _wait_for_arm(page, artifacts / "view-slider-start.png")
    plots_start = _plots(page)
    assert len(plots_start) == 4
    assert _slider_to(page, "End") == page.locator("[role=slider]").first.get_attribute("aria-valuemax")
    end = _wait_for_arm(page, artifacts / "view-slider-end.png", changed_from=start)
    m0, m1 = _slave_mask(start), _slave_mask(end)
    assert (m0 != m1).sum() >= MIN_CHANGED_PIXELS
    c0 = np.argwhere(m0).mean(axis=0)
    c1 = np.argwhere(m1).mean(axis=0)
    assert np.hypot(*(c1 - c0)) >= MIN_CENTROID_MOVE_PX, (c0, c1)
    deadline = time.monotonic() + LOAD_S
    while True:  # the plots are redrawn once the new data reached the page
        plots_end = _plots(page)
        if all(a != b for a, b in zip(plots_start, plots_end)) or time.monotonic() > deadline:
            break
        page.wait_for_timeout(1000)
    assert all(a != b for a, b in zip(plots_start, plots_end)), "a plot was not redrawn"
    page.screenshot(path=str(artifacts / "view-page-end.png"), full_page=True,
                    timeout=LOAD_S * 1000)


@needs_browser
def test_stop_shows_the_protective_stop_and_reset_clears_it(page, artifacts):
    state = page.locator(".smcspo-state")
    assert state.get_attribute("data-slave") == "engaged"  # simulate: engaged throughout
    page.get_by_role("button", name="stop", exact=True).click()
    page.wait_for_function(
        "document.querySelector('.smcspo-state').dataset.slave === 'protective_stop'")
    assert "protective_stop" in state.inner_text()
    page.screenshot(path=str(artifacts / "view-stopped.png"), timeout=LOAD_S * 1000)
    page.get_by_role("button", name="reset", exact=True).click()
    page.wait_for_function("document.querySelector('.smcspo-state').dataset.slave === 'engaged'")


@needs_browser
def test_nothing_is_requested_from_outside(page, server):
    outside = [u for u in page.requests
               if not u.startswith((server, server.replace("http", "ws"), "blob:", "data:"))]
    assert page.requests and not outside, outside


def test_a_folder_that_is_not_a_run_is_refused(tmp_path):
    (tmp_path / "sweep.json").write_text("{}")
    p = subprocess.run([sys.executable, "-m", "smcspo", "view", str(tmp_path)],
                       capture_output=True, text=True, env=_env(), timeout=120)
    assert p.returncode == 2
    assert "sweep's folder" in p.stderr and "Traceback" not in p.stderr

