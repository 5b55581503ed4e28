"""What several test modules share: scenario texts and small reference integrators."""

from __future__ import annotations

import json as _json
import math
import re as _re
import shutil as _shutil
import subprocess as _subprocess
from pathlib import Path

import numpy as np

#: The end effector's move of the paper's Fig. 11, for ``duration_s = {T}``.
EE_MOVE = """
name = "ee"
duration_s = {T}
[[operator.moves]]
joint = "end_effector"
times_s = [0.0, 14.0, 28.0]
angles_deg = [0.0, 81.0, 0.0]
"""

#: The slave pushes into an object at 30 deg and holds: the operator leans 5 deg past it.
CONTACT = """
name = "contact"
duration_s = 12.0
[impedance]
damping = 300.0
force_scale = {kf}
[[operator.moves]]
joint = "link2"
times_s = [0.0, 1.0, 5.0]
angles_deg = [20.0, 20.0, 35.0]
[[environment.obstacles]]
joint = "link2"
position_deg = 30.0
side = "above"
stiffness = 2.0e4
damping = 500.0
"""


def damped(th0, zeta_w, wd):
    """Free response from rest of ``th'' + 2 zeta_w th' + (zeta_w^2 + wd^2) th = 0``."""
    return lambda t: th0 * math.exp(-zeta_w * t) * (math.cos(wd * t) + zeta_w / wd * math.sin(wd * t))


def hold_still():
    """Knot tables of an operator whose intention stays at 0 on every joint."""
    return np.zeros((3, 1)), np.zeros((3, 1)), np.ones(3, np.int64), np.zeros(3, np.int64)


def rk4_step(f, t, x, h):
    """One classical RK4 step of ``x' = f(t, x)`` (a fine reference for the plants)."""
    s1 = f(t, x)
    s2 = f(t + h / 2, x + h / 2 * s1)
    s3 = f(t + h / 2, x + h / 2 * s2)
    s4 = f(t + h, x + h * s3)
    return x + h / 6 * (s1 + 2 * s2 + 2 * s3 + s4)


# ------------------------------------------------- the report in a real browser

CHROMIUM = next((_shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")
                 if _shutil.which(n)), None)

#: Written into the page's body after load; --dump-dom prints the DOM after the scripts ran.
PROBE = """<script>
window.addEventListener('load', () => {
  const b = document.documentElement, body = document.body;
  const fr = [...document.querySelectorAll('mfrac')].map(f => {
    const [num, den] = f.children;
    const n = num.getBoundingClientRect(), d = den.getBoundingClientRect();
    return {above: n.bottom <= d.top + 1, w: f.getBoundingClientRect().width};
  });
  const maths = [...document.querySelectorAll('math')].map(m => m.getBoundingClientRect().width);
  const wide = [...document.querySelectorAll('.table-wrap')].filter(w => w.scrollWidth > w.clientWidth).length;
  const out = {inner: window.innerWidth, scroll: Math.max(b.scrollWidth, body.scrollWidth),
               client: b.clientWidth, fracs: fr, maths: maths, scrolling_tables: wide,
               tables: document.querySelectorAll('table').length};
  const pre = document.createElement('pre'); pre.id = 'probe';
  pre.textContent = 'PROBE' + JSON.stringify(out) + 'PROBE';
  body.appendChild(pre);
});
</script>"""


def browser_measure(page: str, width: int, tmp_path: Path) -> dict:
    """Load ``page`` (HTML text) in headless Chromium at ``width`` px and return what
    :data:`PROBE` measured: the page's scroll and client widths, the MathML laid out."""
    f = tmp_path / f"page{width}.html"
    f.write_text(page.replace("</body>", PROBE + "</body>"))
    out = _subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                          "--hide-scrollbars", f"--window-size={width},900",
                          "--virtual-time-budget=5000", "--dump-dom", f.as_uri()],
                         capture_output=True, text=True, timeout=180)
    m = _re.search(r"PROBE(\{.*?\})PROBE", out.stdout)
    assert m, out.stderr[-2000:]
    return _json.loads(m.group(1))


