"""The report page as a reader sees it, in headless Chromium at a desktop (1400 px) and a
laptop (1024 px) width: nothing runs off the right edge (the body's scrollWidth within
its clientWidth; wide tables scroll inside their own box) and the equations are laid out
as mathematics (MathML, native in Chromium: a fraction's numerator above its
denominator), with nothing loaded from outside the file.

Needs a Chromium (Debian: ``apt-get install chromium``; ``.ci/run`` installs it where apt
is available); skipped, saying so, where there is none.
"""

import pytest

from helpers import CHROMIUM, browser_measure
from smcspo.experiments import report

needs_browser = pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium on this machine (Debian: apt-get install chromium)")

def _page() -> str:
    """A report with what the reproduce report has: a summary, sections, a table wider
    than any screen, inline and displayed equations, a figure."""
    wide = "| " + " | ".join(f"col_{i}_deg" for i in range(24)) + " |\n" + "|---" * 24 + "|\n"
    wide += "| " + " | ".join(f"{1000.0 + i:.4f}" for i in range(24)) + " |\n"
    md = ("# A report\n\nIntro.\n\n## Summary\n\n**3 of 4 targets met**.\n\n"
          "## Method\n\nThe error $\\tilde{x}_{1m} = \\hat{x}_{1m} - \\theta_m$ and\n\n"
          "$$H(p) = \\frac{\\alpha_3^2 b}{p (p + \\beta)(p + a) + b p + \\alpha_3^2 b}$$\n\n"
          "### Numbers\n\n" + report._table(
              [{"joint": "end_effector", "sim_max_error_deg": 0.142, "paper_max_error_deg": 0.62,
                "target_met": True}]) + "\n\n" + wide)
    return report.report_html(md, {})


def test_the_page_loads_nothing_from_outside():
    page = _page()
    assert "<script" not in page and "http://" not in page.replace(
        'xmlns="http://www.w3.org/1998/Math/MathML"', "")
    assert "https://" not in page and "<link" not in page


@needs_browser
@pytest.mark.parametrize("width", [1400, 1024])
def test_no_horizontal_overflow_and_the_math_is_laid_out(width, tmp_path):
    m = browser_measure(_page(), width, tmp_path)
    assert m["inner"] == width
    assert m["scroll"] <= m["client"], m       # the page does not run off the right edge
    assert m["scrolling_tables"] == 1, m       # the 24-column table scrolls in its box
    assert m["tables"] == 2
    assert len(m["maths"]) == 2 and all(w > 20 for w in m["maths"]), m
    assert m["fracs"] and all(f["above"] for f in m["fracs"]), m  # a real fraction
