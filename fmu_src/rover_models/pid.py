"""PID tracking controller after Hazry et al. (2006), the paper's ref. [3].

What was found of the source: the abstract of D. Hazry, M. Sugisaka et al.,
"Development of a proportional control method for a mobile robot" (one
proportional loop per wheel, gains picked by the smallest RMS deviation of the
wheel rotations, on straight-line runs), and the paper's own summary of [3]
(Section 1).  Neither gives the equations.  **This module is a standard form of
PID trajectory tracking with feed-forward, not the authors' exact law.**

Errors in the robot frame and the reference's own speed and turn rate are those
of Kanayama et al. (``rover_models.kanayama``)::

    e_x =  cos(theta) (x_d - x) + sin(theta) (y_d - y)         along-track, m
    e_y = -sin(theta) (x_d - x) + cos(theta) (y_d - y)         cross-track, m
    e_theta = wrap(theta_r - theta),  theta_r = atan2(ydot_d, xdot_d)
    v_r = |p_d'|,  omega_r = (xdot_d yddot_d - ydot_d xddot_d) / v_r^2

Two loops, each turned into the wheel commands v_L, v_R = v -/+ b omega / 2
(each clamped to +/- v_max)::

    speed (PI on e_x, in time):
        v     = v_r cos(e_theta) + Kp_x e_x + Ki_x xi_x,         xi_x' = e_x
    steering (PID on e_y, in distance travelled along the reference, ds = v_r dt):
        omega = omega_r + v_r (Kp_y e_y + Kd_y sin(e_theta) + Ki_y xi_y),
                                                                 xi_y' = v_r e_y

The first terms (v_r cos e_theta, omega_r) are the feed-forward of the
reference's speed and turn rate: at zero error the command is exactly the
reference's own wheel speeds.  The derivative of the cross-track error is not
differenced from samples: de_y/ds = sin(e_theta) - omega e_x / v_r, and the
second term (a product of errors) is dropped, so the D term is the measured
heading error.  The along-track loop has no D term: its plant is a pure
integrator from the speed command (e_x' = -(v - v_r cos e_theta) + omega e_y),
so e_x' contains the command itself and a D term would only rescale Kp_x and
Ki_x.  The steering gains are per metre, like Kanayama's K_y and K_theta, so
the steering loop's poles in time scale with the reference speed and nothing
is divided by v_r.

Gains.  On a straight reference at constant v_r, linearised about zero error,
the along-track error obeys e_x'' + Kp_x e_x' + Ki_x e_x = 0 and the
cross-track error, in distance s, xi_y''' + Kd_y xi_y'' + Kp_y xi_y' + Ki_y xi_y = 0
(xi_y' = e_y).  The defaults place a double pole at -5 rad/s (Kp_x = 10 1/s,
Kanayama's K_x, and Ki_x = 25 1/s^2: critical damping) and a triple pole at
-8 1/m (Kd_y = 24 1/m, Kp_y = 192 1/m^2, Ki_y = 512 1/m^3), the spatial rate of
Kanayama's critically damped double pole (sqrt(K_y) = 8 1/m): -1.9 rad/s at
0.23 m/s.

Integrators.  The FMU advances xi_x, xi_y by one explicit (Euler) step per
communication step.  Anti-windup is **conditional integration (clamping)**:
while a wheel command is beyond +/- v_max, an integrator does not take a step
that would push that wheel further out (steps that unwind it are taken), and
no step carries a wheel that is within its limit past it (see
:func:`clamped_increments`).

Plain floats and the ``math`` module only: this file is bundled into every FMU.
"""
import math

from .kanayama import error_posture, reference_posture
from .kinematics import saturate, wheel_speeds

#: Along-track PI: a double pole at -5 rad/s.
KP_X = 10.0        # 1/s
KI_X = 25.0        # 1/s^2
#: Cross-track PID in distance: a triple pole at -8 1/m.
KD_Y = 24.0        # 1/m
KP_Y = 192.0       # 1/m^2
KI_Y = 512.0       # 1/m^3


def body_command(e_x, e_y, e_theta, xi_x, xi_y, v_r, omega_r, kp_x, ki_x, kp_y, ki_y, kd_y):
    """The two loops: return (v, omega) in m/s, rad/s (see the module docstring)."""
    v = v_r * math.cos(e_theta) + kp_x * e_x + ki_x * xi_x
    omega = omega_r + v_r * (kp_y * e_y + kd_y * math.sin(e_theta) + ki_y * xi_y)
    return v, omega


def clamped_increments(increments, gains, u_L, u_R, v_max):
    """Conditional integration (clamping): the integrator increments that may be taken.

    Two rules, for integrators that act on both wheels:

    1. While a wheel command is beyond +/- v_max, no integrator takes a step
       that pushes that wheel further out (steps that unwind it are taken).
    2. The remaining steps are scaled down together, if need be, so that
       (other terms unchanged) no wheel command within its limit is carried
       past it: the integrators stop at the limit instead of stepping over it.
       Without this, a wheel riding at its limit while the error shrinks
       flickers between the limit and just below it (integrate, saturate,
       hold, unsaturate, ...): a limit cycle of one integration step.

    Parameters
    ----------
    increments : sequence of float
        What each integrator would add this step.
    gains : sequence of (g_L, g_R)
        d(v_L command)/d(integrator) and d(v_R command)/d(integrator) for each
        integrator, m/s per unit of the integrator.
    u_L, u_R : float
        The wheel commands before clamping, m/s.
    v_max : float

    Returns
    -------
    list of float
    """
    steps = []
    for d, (g_L, g_R) in zip(increments, gains):
        push_L, push_R = g_L * d, g_R * d
        blocked = ((u_L > v_max and push_L > 0.0) or (u_L < -v_max and push_L < 0.0)
                   or (u_R > v_max and push_R > 0.0) or (u_R < -v_max and push_R < 0.0))
        steps.append(0.0 if blocked else d)
    scale = 1.0
    for u, g in ((u_L, 0), (u_R, 1)):
        if -v_max <= u <= v_max:
            du = sum(d * gain[g] for d, gain in zip(steps, gains))
            if u + du > v_max:
                scale = min(scale, (v_max - u) / du)
            elif u + du < -v_max:
                scale = min(scale, (-v_max - u) / du)
    return steps if scale == 1.0 else [scale * d for d in steps]


def controller_step(x, y, theta, x_d, y_d, xdot_d, ydot_d, xddot_d, yddot_d, xi_x, xi_y, h,
                    kp_x, ki_x, kp_y, ki_y, kd_y, b, v_max):
    """One communication step of the PID controller.

    Evaluates the law from the inputs at t_k and the integrators xi(t_k), then
    advances the integrators to t_{k+1} (explicit Euler, conditional integration).

    Returns
    -------
    (v_L, v_R, xi_x', xi_y')
        The wheel commands to hold over the step (m/s, within +/- v_max) and
        the integrators at t_{k+1} (m s, m^2).
    """
    theta_r, v_r, omega_r = reference_posture(xdot_d, ydot_d, xddot_d, yddot_d)
    e_x, e_y, e_theta = error_posture(x, y, theta, x_d, y_d, theta_r)
    v, omega = body_command(e_x, e_y, e_theta, xi_x, xi_y, v_r, omega_r, kp_x, ki_x, kp_y, ki_y, kd_y)
    u_L, u_R = wheel_speeds(v, omega, b)
    # d(wheel)/d(xi): xi_x acts on both wheels through v, xi_y through omega (v_L = v - b omega/2).
    g_y = 0.5 * b * v_r * ki_y
    d_x, d_y = clamped_increments((h * e_x, h * v_r * e_y), ((ki_x, ki_x), (-g_y, g_y)), u_L, u_R, v_max)
    return saturate(u_L, v_max), saturate(u_R, v_max), xi_x + d_x, xi_y + d_y


def errors(x, y, theta, x_d, y_d, xdot_d, ydot_d, xddot_d, yddot_d):
    """Return (theta_r, e_x, e_y, e_theta): the reference heading and the error posture."""
    theta_r = reference_posture(xdot_d, ydot_d, xddot_d, yddot_d)[0]
    return (theta_r,) + error_posture(x, y, theta, x_d, y_d, theta_r)
