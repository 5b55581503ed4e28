"""The virtual master (keyboard, mouse, gamepad through pygame-ce), headless: synthetic
SDL events posted to the queue, the clock simulated, no wall-clock sleep.

Checks: the intention moves at the rate (``rate_deg_s * dt`` a period) while a key is
held, at the axis' share of it for a gamepad, not at all inside the dead zone, takes a
mouse drag at most at the rate, stays within the joint range; the master held by the
hand follows the intention; and the device passes the device contract."""

import os

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
pygame = pytest.importorskip("pygame")

from smcspo.runtime.devices import check_device  # noqa: E402
from smcspo.runtime.loop import SimulatedClock  # noqa: E402
from smcspo.runtime.virtual_master import DEAD_ZONE, VirtualMasterDevice  # noqa: E402

RATE_DEG_S = 30.0
#: Rounding of the sums of per-period steps [deg].
ANGLE_TOL_DEG = 1e-9
#: How far the master held by the hand may lag the intention once it has settled [deg].
SETTLED_TOL_DEG = 0.05


@pytest.fixture(scope="module")
def dev():
    clock = SimulatedClock()
    d = VirtualMasterDevice(rate_deg_s=RATE_DEG_S, mouse_deg_per_px=0.1, clock=clock.now)
    d.open()
    d.enable()
    d.clock = clock
    yield d
    d.close()


def run(d, periods):
    y = None
    for _ in range(periods):
        d.write(np.zeros(3))
        d.clock.spend(d.period_s)
        y, _, status = d.read()
        assert status == 0
    return np.degrees(y)


def post(kind, **fields):
    pygame.event.post(pygame.event.Event(kind, **fields))


def intention_deg(d):
    return np.degrees(d.intention)


def test_a_held_key_moves_its_joint_at_the_rate_and_stops_when_released(dev):
    q0 = intention_deg(dev)
    post(pygame.KEYDOWN, key=pygame.K_UP)
    run(dev, 100)
    step = RATE_DEG_S * dev.period_s
    np.testing.assert_allclose(intention_deg(dev) - q0, [0, 100 * step, 0], atol=ANGLE_TOL_DEG)
    post(pygame.KEYUP, key=pygame.K_UP)
    post(pygame.KEYDOWN, key=pygame.K_s)  # end effector down: held at its lower limit (0)
    q1 = intention_deg(dev)
    y = run(dev, 1500)
    np.testing.assert_allclose(intention_deg(dev), [q1[0], q1[1], max(q1[2] - 1500 * step, 0.0)],
                               atol=ANGLE_TOL_DEG)
    assert intention_deg(dev)[2] >= np.degrees(dev.lo[2])
    post(pygame.KEYUP, key=pygame.K_s)
    # the master, held by the hand and given no motor torque, settles on the intention
    np.testing.assert_allclose(y, intention_deg(dev), atol=SETTLED_TOL_DEG)


def test_the_intention_stays_within_the_joint_range(dev):
    post(pygame.KEYDOWN, key=pygame.K_UP)
    run(dev, int(round(120.0 / (RATE_DEG_S * dev.period_s))))  # 120 deg asked, 90 allowed
    post(pygame.KEYUP, key=pygame.K_UP)
    assert intention_deg(dev)[1] == pytest.approx(np.degrees(dev.hi[1]), abs=ANGLE_TOL_DEG)


def test_a_gamepad_axis_moves_at_its_share_of_the_rate_outside_the_dead_zone(dev):
    q0 = intention_deg(dev)
    post(pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=0, value=0.5)
    run(dev, 200)
    step = RATE_DEG_S * dev.period_s
    assert intention_deg(dev)[0] - q0[0] == pytest.approx(0.5 * 200 * step, abs=ANGLE_TOL_DEG)
    q1 = intention_deg(dev)
    post(pygame.JOYAXISMOTION, joy=0, instance_id=0, axis=0, value=0.5 * DEAD_ZONE)
    run(dev, 200)
    np.testing.assert_allclose(intention_deg(dev), q1, atol=ANGLE_TOL_DEG)


def test_a_mouse_drag_is_taken_at_most_at_the_rate(dev):
    q0 = intention_deg(dev)
    post(pygame.MOUSEBUTTONDOWN, button=1, pos=(10, 10))
    post(pygame.MOUSEMOTION, rel=(50, 0), pos=(60, 10), buttons=(1, 0, 0))  # 5 deg, base
    post(pygame.MOUSEBUTTONUP, button=1, pos=(60, 10))
    step = RATE_DEG_S * dev.period_s
    n = int(round(5.0 / step))
    run(dev, n // 2)
    assert intention_deg(dev)[0] - q0[0] == pytest.approx((n // 2) * step, abs=1e-6)
    run(dev, n)
    assert intention_deg(dev)[0] - q0[0] == pytest.approx(5.0, abs=1e-6)


def test_the_virtual_master_passes_the_device_contract():
    clock = SimulatedClock()
    rows = check_device(VirtualMasterDevice(clock=clock.now), sleep=clock.spend)
    failed = [r for r in rows if not r[1]]
    assert not failed, failed
