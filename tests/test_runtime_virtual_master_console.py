"""The virtual master with the live console as its input (``input="console"``): the
console's datagrams on loopback, the clock simulated, no browser and no pygame.

Checks: a command moves the intention at its share of the rate (``rate_deg_s * dt`` a
period at full command), values beyond [-1, 1] are clipped, a malformed datagram is
ignored, and a command older than ``JOG_STALE_S`` by the device's time goes to zero
(the master stops), as it would once the console's page or process has gone."""

import socket

import numpy as np
import pytest

from smcspo.errors import RuntimeSetupError
from smcspo.runtime.loop import SimulatedClock
from smcspo.runtime.virtual_master import JOG_STALE_S, VirtualMasterDevice, jog_message

RATE_DEG_S = 30.0
#: Rounding of the sums of per-period steps [deg].
ANGLE_TOL_DEG = 1e-9


@pytest.fixture
def dev():
    clock = SimulatedClock()
    d = VirtualMasterDevice(rate_deg_s=RATE_DEG_S, input="console", jog_port=0, clock=clock.now)
    d.open()
    d.enable()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield d, clock, lambda data: tx.sendto(data, d.jog_address)
    tx.close()
    d.close()


def run(d, clock, periods):
    for _ in range(periods):
        d.write(np.zeros(3))
        clock.spend(d.period_s)
        _, _, status = d.read()
        assert status == 0


def intention_deg(d):
    return np.degrees(d.intention)


def test_a_console_command_moves_the_intention_at_its_share_of_the_rate(dev):
    d, clock, send = dev
    q0 = intention_deg(d)
    step = RATE_DEG_S * d.period_s
    n = 100  # 0.1 s at 1 kHz: fresher than JOG_STALE_S throughout
    send(jog_message([0.5, 1.0, -3.0]))  # the end effector's -3 is clipped to -1
    run(d, clock, n)
    want = q0 + n * step * np.array([0.5, 1.0, -1.0])
    want[2] = max(want[2], np.degrees(d.lo[2]))
    np.testing.assert_allclose(intention_deg(d), want, atol=ANGLE_TOL_DEG)


def test_a_stale_command_goes_to_zero_and_the_master_stops(dev):
    d, clock, send = dev
    q0 = intention_deg(d)
    step = RATE_DEG_S * d.period_s
    n_stale = int(round(JOG_STALE_S / d.period_s))
    send(jog_message([0.0, 1.0, 0.0]))  # sent once, never renewed
    run(d, clock, 3 * n_stale)
    q = intention_deg(d)
    assert d.velocity.tolist() == [0.0, 0.0, 0.0]
    # it moved at the full rate while the command was fresh (a period's rounding)
    assert (n_stale - 1) * step <= q[1] - q0[1] <= (n_stale + 1) * step
    run(d, clock, n_stale)
    np.testing.assert_allclose(intention_deg(d), q, atol=ANGLE_TOL_DEG)
    # a new command moves it again
    send(jog_message([0.0, -1.0, 0.0]))
    run(d, clock, 10)
    assert intention_deg(d)[1] == pytest.approx(q[1] - 10 * step, abs=ANGLE_TOL_DEG)


def test_a_malformed_datagram_is_ignored(dev):
    d, clock, send = dev
    q0 = intention_deg(d)
    send(b"SMJG" + b"\0" * 5)
    send(jog_message([np.nan, 1.0, 0.0]))
    send(b"XXXX" + jog_message([1.0, 1.0, 1.0])[4:])
    run(d, clock, 50)
    np.testing.assert_allclose(intention_deg(d), q0, atol=ANGLE_TOL_DEG)


def test_the_console_input_needs_a_port():
    with pytest.raises(RuntimeSetupError, match="jog_port"):
        VirtualMasterDevice(input="console")
    with pytest.raises(RuntimeSetupError, match="input"):
        VirtualMasterDevice(input="joystick")
