"""The operator's intended motion: minimum-jerk waypoints and recorded replay."""

import math

import numpy as np
import pytest

from smcspo.world.operator import LINEAR, MIN_JERK, intended_motion

KT = np.array([0.0, 2.0, 6.0, 10.0])
KQ = np.array([0.0, 0.5, 0.5, -0.2])


def test_min_jerk_passes_waypoints_at_rest_and_holds_outside():
    for t, q in zip(KT, KQ):
        pos, vel = intended_motion(KT, KQ, 4, MIN_JERK, t)
        assert pos == pytest.approx(q, abs=1e-15) and vel == pytest.approx(0.0, abs=1e-15)
    assert intended_motion(KT, KQ, 4, MIN_JERK, -1.0) == (0.0, 0.0)
    assert intended_motion(KT, KQ, 4, MIN_JERK, 99.0) == pytest.approx((-0.2, 0.0), abs=1e-15)
    assert intended_motion(KT, KQ, 1, MIN_JERK, 3.0) == (0.0, 0.0)  # a single knot holds


def test_min_jerk_segment_shape_and_rate_is_the_derivative():
    # midpoint of a minimum-jerk segment: half the move, peak rate 15/8 dq/T
    pos, vel = intended_motion(KT, KQ, 4, MIN_JERK, 1.0)
    assert pos == pytest.approx(0.25, rel=1e-12)
    assert vel == pytest.approx(15 / 8 * 0.5 / 2.0, rel=1e-12)
    t = np.linspace(0.01, 9.99, 997)
    pos = np.array([intended_motion(KT, KQ, 4, MIN_JERK, ti)[0] for ti in t])
    vel = np.array([intended_motion(KT, KQ, 4, MIN_JERK, ti)[1] for ti in t])
    h = 1e-6
    num = np.array([(intended_motion(KT, KQ, 4, MIN_JERK, ti + h)[0]
                     - intended_motion(KT, KQ, 4, MIN_JERK, ti - h)[0]) / (2 * h) for ti in t])
    np.testing.assert_allclose(vel, num, atol=1e-6)
    assert np.all(np.diff(pos[t < 2.0]) > 0) and np.all(np.diff(pos[t > 6.0]) < 0)


def test_linear_replay_interpolates_samples():
    pos, vel = intended_motion(KT, KQ, 4, LINEAR, 8.0)
    assert pos == pytest.approx(0.5 + (-0.7) * 0.5) and vel == pytest.approx(-0.7 / 4.0)
    assert math.isclose(intended_motion(KT, KQ, 4, LINEAR, 6.0)[0], 0.5)
