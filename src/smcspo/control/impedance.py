"""Master controller: impedance control (eq. 40-41).

Target impedance ``J_d th'' + B_d th' + K_d (th - th_ref) = tau_h_hat - k_f tau_e_hat``
(eq. 40). Substituting the master plant ``J_m th'' + B_m th' = u_m + tau_h`` (eq. 38)
with the master SPO's estimates in place of the true states gives eq. 41:

    u_m = (B_m - (J_m/J_d) B_d) th_hat' + (J_m/J_d - 1) tau_h_hat
          - (J_m/J_d) (k_f tau_e_hat + K_d (th_hat - th_ref))

The paper's eq. 41 has ``K_d th_hat``; ``th_ref`` (0 by default) is the rest angle of the
stiffness.

The architecture decides the reflected torque ``tau_r`` that takes the place of ``k_f
tau_e_hat`` (:func:`reflected_torque`): position-force (the paper's) reflects the
slave's reaction estimate; position-position (Lawrence 1993, "Stability and transparency
in bilateral teleoperation", the 2-channel position-position scheme) reflects a
spring-damper stretched between the master's estimates and the slave's returned ones,

    tau_r = K_c (xhat1_m - xhat1_s) + B_c (xhat2_m - xhat2_s),

so that ``J_d th'' + B_d th' + K_d (th - th_ref) = tau_h_hat - tau_r``: the master is
pulled toward the slave, which keeps following the master (eq. 42-46). Through a channel
with TDPA, ``tau_pc`` (below) is added to it: the channel's two-port then carries the
coupling's torque, not ``tau_e_hat`` (:mod:`smcspo.sim.channel`).

**Lawrence's 4-channel** (Lawrence 1993, Fig. 3 and eq. 11-14; the local force
feedback terms ``C5``, ``C6`` of Hashtrudi-Zaad and Salcudean 2001, 2002) sends both
positions and both forces. In the velocity form of Hashtrudi-Zaad and Salcudean,

    master:  Z_m v_m = f_h - f_cm,   f_cm = C_m v_m + C4 v_s + C2 f_e - C6 f_h
    slave:   Z_s v_s = f_cs - f_e,   f_cs = C1 v_m - C_s v_s + C3 f_h - C5 f_e

and the teleoperator is perfectly transparent (``f_h = f_e``, ``v_s = v_m``, for any
environment ``Z_e``) when ``C1 = Z_s + C_s``, ``C4 = -(Z_m + C_m)``, ``C2 = 1 + C6``,
``C3 = 1 + C5`` (with the force scale: ``C2 = k_f (1 + C6)``, ``C3 = (1 + C5) / k_f``,
so that ``f_h = k_f f_e``). Eq. 41 cancels the master's own dynamics and puts the target
impedance ``Z_d = J_d s + B_d + K_d/s`` (eq. 40) in its place, so that here ``Z_m +
C_m`` is ``Z_d + C_c`` (``C_c = B_c + K_c/s``, the optional coupling of
position-position). The 4-channel's reflected torque is

    tau_r = K_c (xhat1_m - xhat1_s) + B_c (xhat2_m - xhat2_s)
            + c2 k_f tau_e_hat - c6 tau_h_hat
            - c4 [J_d xhat2_s' + B_d xhat2_s + K_d (xhat1_s - th_ref)] + tau_pc,

so that with ``c4 = 1`` eq. 40 becomes ``Z_d`` and ``C_c`` acting on the master's
motion *relative to the slave's*: ``C4 = -(c4 Z_d + C_c)`` [Lawrence's ``C4 = -(Z_m +
C_m)`` at ``c4 = 1``], ``C2 = c2 k_f``, ``C6 = c6``. ``tau_pc`` is the channel's
passivity controller's correction (:mod:`smcspo.sim.channel`, 0 without TDPA). The
slave's side (:mod:`smcspo.control.slave`): ``C1 = Z_s + C_s`` is SMCSPO itself (the
model inversion of eq. 47 with ``x_d''`` fed forward is ``Z_s``, the sliding loop
``C_s``), ``C3 = c3 / k_f`` on the master's ``tau_h_hat`` and ``C5 = c5``, where SMCSPO's
cancellation of its own perturbation estimate is ``C5 = -1`` (it applies ``+tau_e_hat``)
and ``c5 > -1`` gives part of it back. The default gains are the transparency-optimal
ones for this slave: ``c4 = 1``, ``c6 = 0``, ``c2 = 1 + c6``, ``c5 = -1``, ``c3 = 1 +
c5 = 0`` (:class:`smcspo.config.control.FourChannelConfig`). With ``c4 = 0`` and no
coupling the law is position-force; with ``c2 = c4 = 0`` and the coupling it is
position-position, to the last bit (``tests/test_fourch.py``).
"""

from __future__ import annotations

from numba import njit

from smcspo.control.params import ARCH_FOUR_CHANNEL, ARCH_POSITION_POSITION


@njit(cache=True, inline="always")
def reflected_torque(p, msg_in, j, th_hat, om_hat, tau_h_hat):
    """The torque the master's impedance reflects for joint ``j`` [N m]: ``k_f
    tau_e_hat`` (position-force), the coupling's torque (position-position) or the
    4-channel's ``tau_r`` (module docstring). ``p``: the joint's ``MASTER_PARAMS``
    record; ``msg_in``: the slave's last ``SLAVE_MESSAGE``; ``th_hat``, ``om_hat``: the
    master SPO's estimates; ``tau_h_hat``: the master's operator-torque estimate [N m]."""
    if p.architecture == ARCH_POSITION_POSITION:
        c = p.coupling
        return (c.K_c * (th_hat - msg_in.xhat1_s[j]) + c.B_c * (om_hat - msg_in.xhat2_s[j])
                + msg_in.tau_pc[j])
    if p.architecture == ARCH_FOUR_CHANNEL:
        c = p.coupling
        g = p.four
        imp = p.impedance
        tau = c.K_c * (th_hat - msg_in.xhat1_s[j]) + c.B_c * (om_hat - msg_in.xhat2_s[j])
        tau += g.c2 * imp.k_f * msg_in.tau_e_hat[j] - g.c6 * tau_h_hat
        tau -= g.c4 * (imp.J_d * msg_in.xhat2_s_dot[j] + imp.B_d * msg_in.xhat2_s[j]
                       + imp.K_d * (msg_in.xhat1_s[j] - imp.th_ref))
        return tau + msg_in.tau_pc[j]
    return p.impedance.k_f * msg_in.tau_e_hat[j]


@njit(cache=True, inline="always")
def impedance_accel(imp, th_hat, om_hat, tau_h_hat, tau_r):
    """Acceleration the target impedance ``imp`` (``IMPEDANCE_PARAMS``) prescribes (eq. 40
    solved for ``th''``, ``tau_r`` the reflected torque, ``k_f tau_e_hat`` in the paper)
    [rad/s^2].

    Eq. 44-46 use it as the slave's ``x_d''``; the stations build the slave's reference
    from the master SPO's own rates instead (:mod:`smcspo.control.reference`), whose
    ``xhat2_m' = impedance_accel - k2 sat(x1tilde_m)`` on the master's model.
    """
    return (tau_h_hat - tau_r - imp.B_d * om_hat
            - imp.K_d * (th_hat - imp.th_ref)) / imp.J_d


@njit(cache=True, inline="always")
def impedance_control(imp, J_m, B_m, th_hat, om_hat, tau_h_hat, tau_r):
    """Master control torque ``u_m`` of eq. 41 [N*m]: ``J_m th_d'' + B_m th_hat' - tau_h_hat``
    with ``th_d''`` the target impedance's acceleration (the reflected torque ``tau_r``,
    :func:`reflected_torque`) and ``J_m``, ``B_m`` the master's model (eq. 38)."""
    acc = impedance_accel(imp, th_hat, om_hat, tau_h_hat, tau_r)
    return J_m * acc + B_m * om_hat - tau_h_hat
