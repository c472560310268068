"""Kanayama et al. (1990) tracking law, the paper's ref. [2], as a swap-in controller.

Y. Kanayama, Y. Kimura, F. Miyazaki, T. Noguchi, "A stable tracking control
method for an autonomous mobile robot", Proc. IEEE ICRA 1990, pp. 384-389.

Reference posture from the desired trajectory p_d(t) and its derivatives::

    theta_r = atan2(ydot_d, xdot_d)
    v_r     = |p_d'| = sqrt(xdot_d^2 + ydot_d^2)                       m/s
    omega_r = (xdot_d yddot_d - ydot_d xddot_d) / v_r^2                rad/s

Error posture in the robot frame::

    e_x =  cos(theta) (x_d - x) + sin(theta) (y_d - y)                 m
    e_y = -sin(theta) (x_d - x) + cos(theta) (y_d - y)                 m
    e_theta = wrap(theta_r - theta)                                    rad

Control law::

    v     = v_r cos(e_theta) + K_x e_x
    omega = omega_r + v_r (K_y e_y + K_theta sin(e_theta))

and wheel commands v_L, v_R = v -/+ b omega / 2, each clamped to +/- v_max.

Gains.  Linearised about e = 0 at constant v_r, omega_r, the error dynamics are
e_x' = -K_x e_x + omega_r e_y, e_y' = -omega_r e_x + v_r e_theta,
e_theta' = -v_r (K_y e_y + K_theta e_theta).  On a straight reference
(omega_r = 0), (e_y, e_theta) has s^2 + v_r K_theta s + v_r^2 K_y = 0, and
Kanayama's critical damping is
K_theta = 2 sqrt(K_y): a double pole at s = -v_r sqrt(K_y).  The defaults are
the paper's own values converted to SI: K_x = 10 1/s, K_y = 6.4e-3 1/cm^2 =
64 1/m^2, K_theta = 0.16 1/cm = 16 1/m (= 2 sqrt(64)).

Plain floats and the ``math`` module only: this file is bundled into every FMU.
"""
import math

from .control_law import wrap
from .kinematics import saturate, wheel_speeds

#: Kanayama et al. 1990, converted to SI.
K_X = 10.0        # 1/s
K_Y = 64.0        # 1/m^2
K_THETA = 16.0    # 1/m, = 2 sqrt(K_Y): critical damping

# Below this reference speed (m/s) the reference heading and turn rate are undefined.
_V_EPS = 1e-12


def reference_posture(xdot_d, ydot_d, xddot_d, yddot_d):
    """Return (theta_r, v_r, omega_r) of the desired trajectory (rad, m/s, rad/s).

    At a standstill (v_r below 1e-12 m/s) theta_r = 0 and omega_r = 0.
    """
    v2 = xdot_d * xdot_d + ydot_d * ydot_d
    if v2 < _V_EPS * _V_EPS:
        return 0.0, 0.0, 0.0
    return math.atan2(ydot_d, xdot_d), math.sqrt(v2), (xdot_d * yddot_d - ydot_d * xddot_d) / v2


def error_posture(x, y, theta, x_d, y_d, theta_r):
    """Return (e_x, e_y, e_theta): the desired posture seen in the robot frame (m, m, rad)."""
    dx, dy = x_d - x, y_d - y
    c, s = math.cos(theta), math.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy, wrap(theta_r - theta)


def body_command(e_x, e_y, e_theta, v_r, omega_r, k_x, k_y, k_theta):
    """Kanayama's law: return (v, omega) = (v_r cos e_th + K_x e_x, omega_r + v_r (K_y e_y + K_th sin e_th))."""
    v = v_r * math.cos(e_theta) + k_x * e_x
    omega = omega_r + v_r * (k_y * e_y + k_theta * math.sin(e_theta))
    return v, omega


def wheel_commands(x, y, theta, x_d, y_d, xdot_d, ydot_d, xddot_d, yddot_d, k_x, k_y, k_theta, b, v_max):
    """The whole law, pose and reference in, clamped wheel commands out.

    Returns
    -------
    (v_L, v_R, theta_r, e_x, e_y, e_theta)
        Wheel commands (m/s), each within +/- v_max, then the reference heading
        and the error posture.
    """
    theta_r, v_r, omega_r = reference_posture(xdot_d, ydot_d, xddot_d, yddot_d)
    e_x, e_y, e_theta = error_posture(x, y, theta, x_d, y_d, theta_r)
    v, omega = body_command(e_x, e_y, e_theta, v_r, omega_r, k_x, k_y, k_theta)
    v_L, v_R = wheel_speeds(v, omega, b)
    return saturate(v_L, v_max), saturate(v_R, v_max), theta_r, e_x, e_y, e_theta
