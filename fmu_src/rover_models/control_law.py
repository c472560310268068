"""The paper's integral controller, eq. (12)-(21), and the guidance laws that feed it.

The controller has two integral ("dummy") states, eq. (12)::

    z4 = v_R,  z5 = v_L,   z4' = u1,  z5' = u2

and imposes two reference models, eq. (14) and (15)::

    steering:  theta'' + 2 zeta omega_n theta' + omega_n^2 theta = omega_n^2 theta_des
    speed:     tau v' + v = v_des

Since b*theta'' = u1 - u2 and v' = (u1 + u2)/2, the inner loops are
(with optional feed-forward of theta_des' and v_des')::

    (u1 + u2)/2 = (v_des - v)/tau + v_des'                                   eq. (19)
    (u1 - u2)/2 = -zeta omega_n (z4 - z5 - b theta_des')
                  + (omega_n^2 b / 2) wrap(theta_des - theta)                eq. (17)

The printed eq. (20)-(21) have ``zeta omega_n (z4 + z5)``: a slip, because
b*theta' = z4 - z5.  ``LAW_PRINTED`` keeps it for the reproduction.

Guidance decides where theta_des and v_des come from:

* ``GUIDANCE_PAPER``, eq. (25) as printed: theta_des = atan2(y_d, x_d), the
  bearing of the desired point seen from the origin; v_des a constant.
* ``GUIDANCE_TRACKING``: a velocity field with feed-forward that uses the
  position error (the paper's law never does).

Plain floats and the ``math`` module only: this file is bundled into every FMU.
"""
import math

from .kinematics import saturate

LAW_CORRECTED = 0
LAW_PRINTED = 1

GUIDANCE_PAPER = 0
GUIDANCE_TRACKING = 1

_TWO_PI = 2.0 * math.pi
# Below this |c| (m/s) the velocity field has no direction.
_C_EPS = 1e-12


def wrap(angle):
    """Map an angle to (-pi, pi], rad."""
    return angle - _TWO_PI * math.ceil((angle - math.pi) / _TWO_PI)


def guidance_paper(x_d, y_d, v_des):
    """Eq. (25) as printed: return (theta_des, v_des, theta_des', v_des').

    theta_des = atan2(y_d, x_d) is read as atan2 (the printed tan^-1(y_d/x_d)
    jumps by pi whenever x_d crosses zero).  No feed-forward.
    """
    return math.atan2(y_d, x_d), v_des, 0.0, 0.0


def guidance_tracking(x, y, theta, v, x_d, y_d, xdot_d, ydot_d, xddot_d, yddot_d, k_p, v_max):
    """Velocity-field guidance with feed-forward.

    With p = (x, y), p_d = (x_d, y_d)::

        c      = p_d' + k_p (p_d - p)
        theta_des = atan2(c_y, c_x),   v_des = min(|c|, v_max)
        c'     = p_d'' + k_p (p_d' - v (cos theta, sin theta))
        theta_des' = (c_x c_y' - c_y c_x') / |c|^2
        v_des' = c.c' / |c|   (0 while v_des is capped at v_max)

    ``v`` is the controller's own speed estimate (z4 + z5)/2.  When |c| is ~0
    the direction is undefined: hold theta_des = theta, no feed-forward.

    Returns
    -------
    (theta_des, v_des, theta_des', v_des') : tuple of float
    """
    cx = xdot_d + k_p * (x_d - x)
    cy = ydot_d + k_p * (y_d - y)
    c2 = cx * cx + cy * cy
    if c2 < _C_EPS * _C_EPS:
        return theta, 0.0, 0.0, 0.0
    c = math.sqrt(c2)
    cx_dot = xddot_d + k_p * (xdot_d - v * math.cos(theta))
    cy_dot = yddot_d + k_p * (ydot_d - v * math.sin(theta))
    theta_des_dot = (cx * cy_dot - cy * cx_dot) / c2
    if c >= v_max:
        return math.atan2(cy, cx), v_max, theta_des_dot, 0.0
    return math.atan2(cy, cx), c, theta_des_dot, (cx * cx_dot + cy * cy_dot) / c


def inner_loops(z4, z5, theta, theta_des, v_des, theta_des_dot, v_des_dot,
                omega_n, zeta, tau, b, law=LAW_CORRECTED):
    """Reference-model integral law, eq. (17)-(21): return (u1, u2) in m/s^2.

    ``law=LAW_PRINTED`` uses the printed damping term zeta omega_n (z4 + z5) of
    eq. (20)-(21) instead of the corrected zeta omega_n (z4 - z5 - b theta_des').
    """
    v = 0.5 * (z4 + z5)
    total = (v_des - v) / tau + v_des_dot                              # eq. (19)
    if law == LAW_PRINTED:
        damping = zeta * omega_n * (z4 + z5)                           # eq. (20)-(21) as printed
    else:
        damping = zeta * omega_n * (z4 - z5 - b * theta_des_dot)
    diff = -damping + 0.5 * omega_n * omega_n * b * wrap(theta_des - theta)   # eq. (17)
    return total + diff, total - diff


def controller_rates(z4, z5, x, y, theta, x_d, y_d, xdot_d, ydot_d, xddot_d, yddot_d,
                     guidance, law, omega_n, zeta, tau, v_des, k_p, b, v_max):
    """Guidance then inner loops: the whole controller right-hand side.

    Used by the controller FMU (one explicit step per communication step) and by
    the continuous-time reference (integrated by an ODE solver), so both run the
    same law.

    Returns
    -------
    (u1, u2, theta_des, v_des_used) : tuple of float
        u1 = z4', u2 = z5' in m/s^2; theta_des in rad; v_des_used in m/s.
    """
    if guidance == GUIDANCE_PAPER:
        theta_des, v_ref, theta_des_dot, v_ref_dot = guidance_paper(x_d, y_d, v_des)
    else:
        theta_des, v_ref, theta_des_dot, v_ref_dot = guidance_tracking(
            x, y, theta, 0.5 * (z4 + z5), x_d, y_d, xdot_d, ydot_d, xddot_d, yddot_d,
            k_p, v_max)
    u1, u2 = inner_loops(z4, z5, theta, theta_des, v_ref, theta_des_dot, v_ref_dot,
                         omega_n, zeta, tau, b, law)
    return u1, u2, theta_des, v_ref


def integrator_step(z4, z5, u1, u2, h, v_max):
    """One explicit step of the integral states with anti-windup: z <- clamp(z + h u, v_max)."""
    return saturate(z4 + h * u1, v_max), saturate(z5 + h * u2, v_max)
