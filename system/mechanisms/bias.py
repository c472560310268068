"""A pose bias: where each law keeps the measured pose, and the true error that leaves (scenario bias).

With the measured pose p_m = p + b_p, theta_m = theta + b_theta, the robot
runs along the path at its own heading theta_r when, in the measured frame,
e_theta = -b_theta and each law's remaining terms balance. Quasi-statically
(the path's rates slow against the loops):

* Kanayama, omega = omega_r + v_r (K_y e_y + K_theta sin e_theta) = omega_r:
  e_y = K_theta sin(b_theta) / K_y, and e_x = omega_r e_y / K_x from the
  speed;
* sliding mode, whose integral surface drives sigma_theta =
  e_theta + atan(k_y e_y) to 0: e_y = tan(b_theta) / k_y, e_x = 0;
* PID: its integrators take the offset, e_x = e_y = 0;
* the integral controller: the robot heads theta_des - b_theta, so the
  velocity field c = p_d' + k_p (p_d - p_m) must point b_theta off the
  tangent with |c| = v_r: p_d - p_m = v_r (u(theta_r + b_theta) - u(theta_r)) / k_p.

The true error is then p_d - p = (p_d - p_m) + b_p, evaluated along the path.
"""
import math

from .laws import LAWS, trajectory_of


def bias_offset(law, gains, v_r, omega_r, theta_r, bias_theta):
    """p_d - p_m in the world frame, m: where each law keeps the *measured* pose (module docstring)."""
    theta_m = theta_r + bias_theta
    if law == "integral":
        k_p = gains["k_p"]
        return (v_r * (math.cos(theta_m) - math.cos(theta_r)) / k_p,
                v_r * (math.sin(theta_m) - math.sin(theta_r)) / k_p)
    if law == "kanayama":
        e_y = gains["K_theta"] * math.sin(bias_theta) / gains["K_y"]
        e_x = omega_r * e_y / gains["K_x"]
    elif law == "sliding_mode":
        e_y, e_x = math.tan(bias_theta) / gains["k_y"], 0.0
    elif law == "pid":
        e_x = e_y = 0.0
    else:
        raise ValueError(f"law {law!r} is unknown: must be one of {', '.join(LAWS)}")
    c, s = math.cos(theta_m), math.sin(theta_m)
    return c * e_x - s * e_y, s * e_x + c * e_y


def bias_error(path, time_scale, law, gains, bias_x, bias_y, bias_theta, settle_time, h, stop_time=None):
    """The settled RMS of the true error |(p_d - p_m) + b_p|, m, along the path, quasi-statically.

    Evaluated at the samples t_j = j h >= ``settle_time`` (every one), up to
    ``stop_time`` (default: a lap); None when the run ends before ``settle_time``.
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    total, count = 0.0, 0
    for j in range(math.ceil(settle_time / h - 1e-9), round(stop / h) + 1):
        _, _, xd, yd, xdd, ydd = trajectory.evaluate(j * h)
        v2 = xd * xd + yd * yd
        dx, dy = bias_offset(law, gains, math.sqrt(v2), (xd * ydd - yd * xdd) / v2, math.atan2(yd, xd), bias_theta)
        total += (dx + bias_x) ** 2 + (dy + bias_y) ** 2
        count += 1
    return math.sqrt(total / count) if count else None
