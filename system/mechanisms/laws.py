"""What every mechanism shares: the path's reference, and the laws' continuous-time commands.

The laws' equations are the FMUs' (``rover_models``), written here in
continuous time with their integrals as states, so that a mechanism can solve
the error equations instead of running an FMU.
"""
import math

import numpy as np

from rover_models.kinematics import WHEEL_BASE
from rover_models.trajectories import Trajectory

#: The laws the mechanisms know.
LAWS = ("kanayama", "pid", "sliding_mode", "integral")


def reference(trajectory, t):
    """(v_r, omega_r) of the path at t: its speed and turn rate."""
    _, _, xd, yd, xdd, ydd = trajectory.evaluate(t)
    v2 = xd * xd + yd * yd
    return math.sqrt(v2), (xd * ydd - yd * xdd) / v2


def reference_rates(trajectory, t, dt=1e-4):
    """(v_r', omega_r') by a central difference (the path's own rates are smooth)."""
    (v1, w1), (v0, w0) = reference(trajectory, t + dt), reference(trajectory, t - dt)
    return (v1 - v0) / (2 * dt), (w1 - w0) / (2 * dt)


def law_command(law, gains, e_x, e_y, e_theta, i_1, i_2, v_r, omega_r):
    """(v, omega, i_1', i_2') of a law in continuous time (the FMUs' equations, integrals as states)."""
    if law == "kanayama":
        v = v_r * math.cos(e_theta) + gains["K_x"] * e_x
        omega = omega_r + v_r * (gains["K_y"] * e_y + gains["K_theta"] * math.sin(e_theta))
        return v, omega, 0.0, 0.0
    if law == "pid":
        v = v_r * math.cos(e_theta) + gains["Kp_x"] * e_x + gains["Ki_x"] * i_1
        omega = omega_r + v_r * (gains["Kp_y"] * e_y + gains["Kd_y"] * math.sin(e_theta) + gains["Ki_y"] * i_2)
        return v, omega, e_x, v_r * e_y
    if law == "sliding_mode":
        k_y = gains["k_y"]
        sigma = e_theta + math.atan(k_y * e_y)
        s_x = e_x + gains["lambda_x"] * i_1
        s_theta = sigma + gains["lambda_theta"] * i_2
        omega = (omega_r + gains["lambda_theta"] * sigma + k_y * v_r * math.sin(e_theta) / (1.0 + (k_y * e_y) ** 2)
                 + gains["k_theta"] * max(-1.0, min(1.0, s_theta / gains["phi_theta"])))
        v = (v_r * math.cos(e_theta) + omega * e_y + gains["lambda_x"] * e_x
             + gains["k_x"] * max(-1.0, min(1.0, s_x / gains["phi_x"])))
        return v, omega, e_x, sigma
    raise ValueError(f"law {law!r} has no continuous model here: must be one of kanayama, pid, sliding_mode")


def trajectory_of(path, time_scale):
    """The trajectory to integrate: ``path`` itself when it is one (a case's, a table's), else path I, II or III."""
    if hasattr(path, "body_velocity"):
        return path
    return Trajectory(path, time_scale)


def circle_rates(path, time_scale, b=WHEEL_BASE):
    """(v_r, omega_r, peak wheel demand) at the path's first instant (constant on path I, a circle)."""
    trajectory = trajectory_of(path, time_scale)
    v_r, omega_r = trajectory.body_velocity(0.0)
    return v_r, omega_r, v_r + 0.5 * b * abs(omega_r)


def error_rates(v, omega, e_x, e_y, e_theta, v_r, omega_r):
    """(e_x', e_y', e_theta'): the exact robot-frame error kinematics of a robot at (v, omega) on the path::

        e_x' = omega e_y - v + v_r cos e_theta
        e_y' = -omega e_x + v_r sin e_theta
        e_theta' = omega_r - omega
    """
    return [omega * e_y - v + v_r * math.cos(e_theta), -omega * e_x + v_r * math.sin(e_theta), omega_r - omega]


def solve_from_rest(rhs, h, settle_time, stop, what):
    """Five error states from zero, solved by ``rhs`` (LSODA, rtol 1e-9) at the samples t_j = j h >= ``settle_time``
    up to ``stop``: the solution, or None when there is no such sample.  Raises RuntimeError("``what`` did not
    solve: ...") when the solver fails."""
    from scipy.integrate import solve_ivp

    first = math.ceil(settle_time / h - 1e-9)
    samples = np.arange(first, round(stop / h) + 1) * h
    if not samples.size:
        return None
    sol = solve_ivp(rhs, (0.0, samples[-1]), [0.0] * 5, method="LSODA", max_step=0.01, rtol=1e-9, atol=1e-15,
                    t_eval=samples)
    if not sol.success:
        raise RuntimeError(f"{what} did not solve: {sol.message}")
    return sol
