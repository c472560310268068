"""A pose bias seen from the first step: the integral controller's steering loop answers a step (scenario bias).

The run starts on the path with the path's wheel speeds, but the controller
sees the pose p_m = p + b_p, theta_m = theta + b_theta from its first step.
To the integral controller's guidance (``rover_models.control_law``) that is a
step at t0, in its two inputs:

* the heading error delta = theta_m - theta_des: b_theta, less the turn the
  position bias gives the velocity field c = p_d' + k_p (p_d - p_m), which
  points atan(k_p b_perp / v_r) towards -b_p, b_perp the bias across the
  path's direction (0 where the path starts along the bias: paths I and III
  start heading +x; path II starts heading +y, across it, and there the two
  nearly cancel);
* the feed-forward theta_des': c' = p_d'' + k_p (p_d' - v u(theta_m)) takes
  the measured heading for the robot's direction of travel, which turns
  theta_des' by about -k_p b_theta; the turn rate must follow, a step of
  W0 = (omega_r - theta_des') / omega_n in the loop's other state.

Its steering loop (ω_n = 100 rad/s; :mod:`.steering`) answers that step as
the linearised discrete loop does from (delta_0, W_0): W is the turn-rate
error over omega_n, so the wheel commands swing by -/+ (b/2) omega_n (W_k -
W_0) about the path's speeds, and the effort, summed from the second step on
as the benchmark's monitor does (the first change, from the wheels' initial
speeds, is left out), is::

    E = 2 sum_k ((b/2) omega_n (W_k+1 - W_k))^2 / h
      = (b^2 omega_n^2 / (2 h)) sum_{k >= 1} (W_k+1 - W_k)^2

(the speed loop's share, (k_p b_par)^2 / tau per wheel for a bias b_par along
the path, is 2.5e-4 m^2/s^3 here, and left out).  It is a response to a step,
spent within a few 1/(zeta omega_n) = 14 ms: the rest of the lap adds
nothing like it.  Where the swing carries a wheel command beyond v_max, the
controller's wheel states are clamped there, the swing is cut, and the effort
is less than E; the limit out of reach, the runs give E
(tests/test_mechanisms_bias.py).  The other laws' heading loops are slow
(Kanayama's v_r K_theta = 3.7 rad/s), and the same step costs them little.
"""
import math

import numpy as np

from rover_models.control_law import guidance_tracking, wrap

from .laws import trajectory_of
from .steering import steering_matrix


def bias_step(path, time_scale, bias_x, bias_y, bias_theta, k_p, v_max):
    """(delta_0, W_0 omega_n): the step the bias makes at t0 in the steering loop's heading error (rad) and in the
    turn rate it must follow, omega_r - theta_des' (rad/s), from the guidance at the biased reference start."""
    trajectory = trajectory_of(path, time_scale)
    x_d, y_d, xd, yd, xdd, ydd = trajectory.evaluate(0.0)
    v_r, omega_r = trajectory.body_velocity(0.0)
    theta_m = math.atan2(yd, xd) + bias_theta
    theta_des, _, theta_des_dot, _ = guidance_tracking(x_d + bias_x, y_d + bias_y, theta_m, v_r, x_d, y_d, xd, yd,
                                                       xdd, ydd, k_p, v_max)
    return wrap(theta_m - theta_des), omega_r - theta_des_dot


def step_response(omega_n, zeta, h, delta_0, turn_step, duration=1.0):
    """W_k, k = 0 .. duration/h: the linearised discrete steering loop (:mod:`.steering`) from (delta_0, W_0),
    W_0 = ``turn_step``/omega_n."""
    m, _ = steering_matrix(omega_n, zeta, h)
    x = np.array([delta_0, turn_step / omega_n])
    out = [x[1]]
    for _ in range(int(round(duration / h))):
        x = m @ x
        out.append(x[1])
    return np.array(out)


def step_effort(omega_n, zeta, h, b, delta_0, turn_step):
    """E = (b^2 omega_n^2 / (2 h)) sum_{k >= 1} (W_k+1 - W_k)^2, m^2/s^3: the effort of the steering loop's answer
    to the bias's step (module docstring)."""
    dw = np.diff(step_response(omega_n, zeta, h, delta_0, turn_step))
    return float(b * b * omega_n * omega_n / (2.0 * h) * np.sum(dw[1:] ** 2))


def step_swing(omega_n, zeta, h, b, delta_0, turn_step):
    """The largest swing of a wheel command about the path's speed, (b/2) omega_n max|W_k - W_0|, m/s."""
    w = step_response(omega_n, zeta, h, delta_0, turn_step)
    return float(0.5 * b * omega_n * np.max(np.abs(w - w[0])))


def tube_exit_time(path, time_scale, offset, bias_x, bias_y, tube, h, stop_time=None, every=10):
    """The last time the quasi-static true error |offset(t) + b_p| is outside ``tube``, s (None: never; the lap's
    end: it ends outside), at every ``every``-th step of ``h``.

    ``offset(v_r, omega_r, theta_r)`` is p_d - p_m in the world frame (:func:`.bias.bias_offset` for a law).
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    last = None
    n = round(stop / h)
    for j in list(range(0, n + 1, every)) + ([n] if n % every else []):
        _, _, xd, yd, xdd, ydd = trajectory.evaluate(j * h)
        v2 = xd * xd + yd * yd
        dx, dy = offset(math.sqrt(v2), (xd * ydd - yd * xdd) / v2, math.atan2(yd, xd))
        if math.hypot(dx + bias_x, dy + bias_y) > tube:
            last = j * h
    return last


def outside_angle(offset_m, bias_m, tube):
    """The half-angle, rad, of the directions of a cross-track offset ``offset_m`` (m) about the position bias's
    direction within which |offset + bias| > ``tube``; 0 when never, pi when always."""
    c = (tube * tube - offset_m * offset_m - bias_m * bias_m) / (2.0 * offset_m * bias_m)
    return math.acos(max(-1.0, min(1.0, c)))
