"""Master controller: impedance control (eq. 40-41).

Target impedance ``J_d th'' + B_d th' + K_d (th - th_ref) = tau_h_hat - k_f tau_e_hat``
(eq. 40). Substituting the master plant ``J_m th'' + B_m th' = u_m + tau_h`` (eq. 38)
with the master SPO's estimates in place of the true states gives eq. 41:

    u_m = (B_m - (J_m/J_d) B_d) th_hat' + (J_m/J_d - 1) tau_h_hat
          - (J_m/J_d) (k_f tau_e_hat + K_d (th_hat - th_ref))

The paper's eq. 41 has ``K_d th_hat``; ``th_ref`` (0 by default) is the rest angle of the
stiffness.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def impedance_accel(imp, th_hat, om_hat, tau_h_hat, tau_e_hat):
    """Acceleration the target impedance ``imp`` (``IMPEDANCE_PARAMS``) prescribes (eq. 40
    solved for ``th''``) [rad/s^2].

    Eq. 44-46 use it as the slave's ``x_d''``; the stations build the slave's reference
    from the master SPO's own rates instead (:mod:`smcspo.control.reference`), whose
    ``xhat2_m' = impedance_accel - k2 sat(x1tilde_m)`` on the master's model.
    """
    return (tau_h_hat - imp.k_f * tau_e_hat - imp.B_d * om_hat
            - imp.K_d * (th_hat - imp.th_ref)) / imp.J_d


@njit(cache=True, inline="always")
def impedance_control(imp, J_m, B_m, th_hat, om_hat, tau_h_hat, tau_e_hat):
    """Master control torque ``u_m`` of eq. 41 [N*m]: ``J_m th_d'' + B_m th_hat' - tau_h_hat``
    with ``th_d''`` the target impedance's acceleration and ``J_m``, ``B_m`` the master's
    model (eq. 38)."""
    acc = impedance_accel(imp, th_hat, om_hat, tau_h_hat, tau_e_hat)
    return J_m * acc + B_m * om_hat - tau_h_hat
