"""The sliding mode's earlier anti-windup: where the errors settle with the switching terms stuck (scenario noise).

When the switching terms are stuck at sat = sign_x, sign_theta (s outside its
boundary layer), the errors settle where lambda balances k: e_x = -sign_x k_x
/ lambda_x and sigma_theta = -sign_theta k_theta / lambda_theta.
"""
import math


def sliding_mode_stuck_error(v_r, omega_r, lambda_x, k_x, lambda_theta, k_theta, k_y, sign_x=-1.0, sign_theta=1.0):
    """|(e_x, e_y)|, m, where the sliding mode settles with sat(s_x/phi_x) = sign_x, sat(s_theta/phi_theta) = sign_theta

    (module docstring).

    On a circle (constant v_r, omega_r), all errors constant: the along-track
    surface gives lambda_x e_x + k_x sign_x = 0; e_theta' = 0 gives
    omega = omega_r; e_y' = 0 gives sin e_theta = omega_r e_x / v_r; and the
    heading surface sigma_theta = e_theta + atan(k_y e_y) = -sign_theta k_theta/lambda_theta.
    """
    e_x = -sign_x * k_x / lambda_x
    e_theta = math.asin(omega_r * e_x / v_r)
    e_y = math.tan(-sign_theta * k_theta / lambda_theta - e_theta) / k_y
    return math.hypot(e_x, e_y)
