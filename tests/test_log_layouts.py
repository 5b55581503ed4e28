"""A log's layout is read back from its row count in one place (``sim.params``): the six
layouts have distinct counts, Python and the kernels read them alike, and the
summary's reductions touch the hydraulic rows only where a layout has them (an
identified log with a channel's rows has more rows than ``N_LOG`` and no valve)."""

from __future__ import annotations

import numpy as np
import pytest

from smcspo.sim.metrics import N_H, N_R, R_N_SAT, reduce_log
from smcspo.sim.params import (
    CHANNEL_ROWS, HYDRAULIC_ROWS, L_THETA_M, L_VALVE_V, LOG_LAYOUTS, N_LOG, PRESSURE_ROWS,
    layout_rows, log_layout, logs_channel, logs_hydraulic, logs_pressure,
)


def test_layouts_round_trip_and_are_distinct():
    seen = set()
    for hydraulic in (False, True):
        for channel in (False, True):
            for pressure in ((False, True) if hydraulic else (False,)):
                n = layout_rows(hydraulic, channel, pressure)
                assert log_layout(n) == (hydraulic, pressure, channel)
                seen.add(n)
    assert seen == set(LOG_LAYOUTS) and len(seen) == 6
    with pytest.raises(ValueError, match="no log layout has 13 rows"):
        log_layout(13)


def test_kernels_read_the_layouts_as_python_does():
    for n in range(40):
        h, p, c = LOG_LAYOUTS.get(n, (False, False, False))
        assert logs_hydraulic(n) == h == (n in HYDRAULIC_ROWS)
        assert logs_pressure(n) == p == (n in PRESSURE_ROWS)
        assert logs_channel(n) == c == (n in CHANNEL_ROWS)


def _reduce(log: np.ndarray, hydraulic: bool) -> np.ndarray:
    r = np.zeros((N_R, 3))
    h = (np.array([[-np.inf], [-np.inf], [np.inf], [np.inf], [-np.inf]]).repeat(2, axis=1)
         if hydraulic else np.zeros((0, 2)))
    stops = np.full((6, 3), np.inf)
    stops[:4] = [[-10.0] * 3, [10.0] * 3, [-10.0] * 3, [10.0] * 3]
    stops[5, 1:] = 9.9  # |valve_V| at which a cylinder joint counts as saturated [V]
    reduce_log(log, 0, r, h, np.zeros((4, 2, 3)), np.ones(3), stops)
    assert h.shape == ((N_H, 2) if hydraulic else (0, 2))
    return r


def test_no_valve_is_read_from_an_identified_log_with_a_channel():
    """Identified slave with a ``[channel]``: 15 rows, the valve's index (15) is past the
    row. The next period's ``theta_m`` (what a read past the row finds in a log) is
    above the valve threshold: no period counts as saturated."""
    n = layout_rows(False, True)
    assert n > N_LOG and not logs_hydraulic(n) and L_VALVE_V >= n
    log = np.zeros((4, n, 3))
    log[:, L_THETA_M, :] = 9.95  # rad, inside the stops (10) of this test
    assert _reduce(log, hydraulic=False)[R_N_SAT].tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("channel", [False, True])
def test_the_hydraulic_valve_rows_are_read(channel):
    log = np.zeros((4, layout_rows(True, channel), 3))
    log[1:, L_VALVE_V, 2] = 10.0  # the end effector's valve at its limit from period 1
    assert _reduce(log, hydraulic=True)[R_N_SAT].tolist() == [0.0, 0.0, 3.0]
