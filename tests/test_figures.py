"""Figures a paper can use: vector formats, a colour-blind-safe palette, no titles on
request, and idle joints drawn flat instead of as autoscaled noise."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_hex

import smcspo
from smcspo.analysis import plots
from smcspo.analysis.plots import FORMATS, KINDS, MIN_SPAN, OKABE_ITO, figure
from smcspo.experiments.figures import FIGURES, make_figures
from smcspo.experiments.plan import FREE_MOTION
from smcspo.io import write_figure
from smcspo.sim.params import LOG_SIGNALS, N_LOG
from smcspo.sim.result import Result
from smcspo.units import DEG

PALETTE = {c.lower() for c in OKABE_ITO.values()}


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plots.pyplot().close("all")


def _result(idle_noise_deg: float = 1e-7) -> Result:
    """A run whose end effector moves 20 deg and whose base and 2nd link stand still, but
    for a noise of ``idle_noise_deg``; torques on the end effector only."""
    sc = smcspo.load_scenario("examples/free-motion")
    n = 400
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(0)
    log = np.zeros((n, N_LOG, 3))
    for name in ("theta_m", "theta_s"):
        i = LOG_SIGNALS.index(name)
        log[:, i, :2] = (10.0 + idle_noise_deg * rng.standard_normal((n, 2))) * DEG
        log[:, i, 2] = 20.0 * DEG * np.sin(2 * np.pi * t)
    log[:, LOG_SIGNALS.index("theta_s"), 2] += 0.5 * DEG * np.sin(6 * t)
    for name in ("tau_e", "tau_e_hat", "tau_h", "tau_h_hat", "perturbation_m", "perturbation_s",
                 "tau_contact"):
        log[:, LOG_SIGNALS.index(name), 2] = 50.0 * np.cos(3 * t)
    return Result(scenario=sc, time=t, log=log, wall_time_s=0.0)


def _runs():
    r = _result()
    return {**{f"exp{i}": r for i in range(1, 7)},
            **{k: r for k in FREE_MOTION.values()}, **{f"pid_{k}": r for k in FREE_MOTION.values()}}


def _line_colours(fig) -> set[str]:
    return {to_hex(line.get_color()) for ax in fig.axes for line in ax.get_lines()}


def _titles(fig) -> list[str]:
    texts = [ax.get_title() for ax in fig.axes]
    if fig._suptitle is not None:
        texts.append(fig._suptitle.get_text())
    return [t for t in texts if t]


@pytest.mark.parametrize("kind", KINDS)
def test_run_figures_use_the_colour_blind_safe_palette(kind):
    fig = figure(_result(), kind, joints=["link2", "end_effector"])
    assert _line_colours(fig) <= PALETTE


def test_report_figures_use_the_palette_and_titles_only_on_request():
    plt = plots.pyplot()
    titled = make_figures(_runs())
    assert set(titled) == set(FIGURES)
    for stem in FIGURES:
        assert _line_colours(titled[stem]) <= PALETTE, stem
        assert _titles(titled[stem]) == [FIGURES[stem]], stem
    plt.close("all")  # one set open at a time (pyplot warns past 20 figures)
    bare = make_figures(_runs(), titles=False)
    assert set(bare) == set(FIGURES)
    for stem in FIGURES:
        assert _titles(bare[stem]) == [], stem


def test_a_run_figure_without_title():
    r = _result()
    assert _titles(figure(r, "error")) == [f"{r.scenario.name}: error"]
    assert _titles(figure(r, "error", title=False)) == []
    assert _titles(figure(r, "error", title="Fig. 12")) == ["Fig. 12"]


@pytest.mark.parametrize("kind, quantity", [("trajectories", "angle"), ("error", "error")])
def test_an_idle_joint_is_not_autoscaled_into_noise(kind, quantity):
    fig = figure(_result(), kind, joints=["base", "end_effector"])
    idle, moving = fig.axes
    lo, hi = idle.get_ylim()
    assert hi - lo == pytest.approx(MIN_SPAN[quantity])
    data = idle.dataLim.intervaly
    assert lo < data[0] and data[1] < hi  # centred on the data
    lo, hi = moving.get_ylim()
    assert hi - lo > MIN_SPAN[quantity]  # a joint that moves keeps matplotlib's autoscale


def test_min_span_leaves_a_wide_axis_alone():
    plt = plots.pyplot()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 5])
    before = ax.get_ylim()
    plots.min_span(ax, 1.0)
    assert ax.get_ylim() == before
    plt.close(fig)


@pytest.mark.parametrize("fmt, magic", [("png", b"\x89PNG"), ("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_every_format_is_written_as_itself(tmp_path, fmt, magic):
    assert fmt in FORMATS
    path = write_figure(tmp_path / f"error.{fmt}", figure(_result(), "error"))
    assert path.read_bytes().startswith(magic)


def test_write_figure_writes_a_vector_copy_beside_the_png(tmp_path):
    write_figure(tmp_path / "fig12.png", make_figures(_runs())["fig12"], also=("pdf",))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig12.pdf", "fig12.png"]
    assert (tmp_path / "fig12.pdf").read_bytes().startswith(b"%PDF")


def test_an_unknown_format_is_refused_before_a_run(tmp_path):
    from smcspo.cli import main

    with pytest.raises(SystemExit) as info:
        main(["simulate", "examples/free-motion", "--format", "jpg", "--out", str(tmp_path / "x")])
    assert info.value.code == 2
    from smcspo.errors import SmcspoError
    from smcspo.sim.stream import stream_run

    with pytest.raises(SmcspoError, match="figure format 'jpg'"):
        stream_run(smcspo.load_scenario("examples/free-motion"), tmp_path / "y",
                   figure_format="jpg")
    assert not (tmp_path / "x").exists()
