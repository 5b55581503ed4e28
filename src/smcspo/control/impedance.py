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
pulled toward the slave, which keeps following the master (eq. 42-46).
"""

from __future__ import annotations

from numba import njit

from smcspo.control.params import ARCH_POSITION_POSITION


@njit(cache=True, inline="always")
def reflected_torque(p, msg_in, j, th_hat, om_hat):
    """The torque the master's impedance reflects for joint ``j`` [N m]: ``k_f
    tau_e_hat`` (position-force) or the coupling's torque (position-position, module
    docstring). ``p``: the joint's ``MASTER_PARAMS`` record; ``msg_in``: the slave's
    last ``SLAVE_MESSAGE``; ``th_hat``, ``om_hat``: the master SPO's estimates."""
    if p.architecture == ARCH_POSITION_POSITION:
        c = p.coupling
        return c.K_c * (th_hat - msg_in.xhat1_s[j]) + c.B_c * (om_hat - msg_in.xhat2_s[j])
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
