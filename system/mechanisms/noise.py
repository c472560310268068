"""Pose noise through the integral controller's steering loop: the wheel-speed jitter it makes (scenario noise).

The steering loop (:mod:`.steering`), driven by white noise eps of variance
sigma_eps^2 per step, has a stationary covariance P with P = M P M' + g g'
sigma_eps^2, g = (a^2, a). The wheel commands' difference (v_R - v_L)/2 = b
omega/2 then has the standard deviation (b/2) omega_n sqrt(P_WW); as h -> 0
this tends to (b/2) sigma_eps sqrt(h omega_n^3 / (4 zeta)), the continuous
loop's response to white noise of spectral density sigma_eps^2 h. The noise
the steering loop sees is the heading's own, sigma_theta, plus the guidance's:
theta_des = atan2(c), c = p_d' + k_p (p_d - p), turns by k_p n_perp/|c| for a
position noise n_perp across c, so sigma_eps^2 = sigma_theta^2 + (k_p sigma_xy
/ |c|)^2, |c| ~ v_r on the path.
"""
import math

import numpy as np

from .steering import stable_omega_n_h, steering_matrix


def heading_noise(sigma_theta, sigma_xy, k_p, speed):
    """Standard deviation of the heading error the steering loop sees, rad: sqrt(sigma_theta^2 + (k_p sigma_xy/|c|)^2)."""
    return math.hypot(sigma_theta, k_p * sigma_xy / speed)


def wheel_jitter(omega_n, zeta, h, b, sigma):
    """Standard deviation of (v_R - v_L)/2, m/s, when the steering loop sees white heading noise ``sigma`` (rad).

    Solves the discrete Lyapunov equation P = M P M' + g g' sigma^2 (the
    module docstring); raises ValueError for an unstable loop.
    """
    m, g = steering_matrix(omega_n, zeta, h)
    if max(abs(r) for r in np.linalg.eigvals(m)) >= 1.0:
        raise ValueError(f"omega_n h = {omega_n * h!r} is beyond the stable {stable_omega_n_h(zeta)!r}: no "
                         f"stationary jitter")
    q = np.outer(g, g) * sigma * sigma
    p = np.linalg.solve(np.eye(4) - np.kron(m, m), q.reshape(4)).reshape(2, 2)
    return 0.5 * b * omega_n * math.sqrt(p[1, 1])


def wheel_jitter_continuous(omega_n, zeta, h, b, sigma):
    """The h -> 0 limit of :func:`wheel_jitter`: (b/2) sigma sqrt(h omega_n^3 / (4 zeta))."""
    return 0.5 * b * sigma * math.sqrt(h * omega_n ** 3 / (4.0 * zeta))
