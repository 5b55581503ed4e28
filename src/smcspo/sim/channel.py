"""The channel between the stations.

Each direction carries the last message its station sent; the receiving station sees
the message the channel delivered. Today's channel has zero delay in the same process:
a message sent in period ``k`` is seen in period ``k`` by the slave and in period
``k + 1`` by the master (it was sent after the master's step). Later channels (delay,
loss, passivity) replace :func:`deliver_to_slave` and :func:`deliver_to_master`.
"""

from __future__ import annotations

from numba import njit

from smcspo.paper import N_JOINTS


@njit(cache=True, inline="always")
def deliver_to_slave(ch):
    """The master's message of this period, as the slave station sees it."""
    src = ch.master_sent
    dst = ch.slave_received
    dst.t_sent = src.t_sent
    dst.seq = src.seq
    for j in range(N_JOINTS):
        dst.xhat1_m[j] = src.xhat1_m[j]
        dst.xhat2_m[j] = src.xhat2_m[j]
        dst.xhat1_m_dot[j] = src.xhat1_m_dot[j]
        dst.xhat2_m_dot[j] = src.xhat2_m_dot[j]


@njit(cache=True, inline="always")
def deliver_to_master(ch):
    """The slave's message of this period, as the master station sees it next period."""
    src = ch.slave_sent
    dst = ch.master_received
    dst.t_sent = src.t_sent
    dst.seq = src.seq
    dst.status = src.status
    for j in range(N_JOINTS):
        dst.tau_e_hat[j] = src.tau_e_hat[j]
        dst.xhat1_s[j] = src.xhat1_s[j]
        dst.xhat2_s[j] = src.xhat2_s[j]
