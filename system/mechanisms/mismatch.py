"""A wheel the controller does not know is slow: the integral controller's steady error (scenario mismatch).

The integral controller's integrators are its own wheel-speed states z4 = v_R,
z5 = v_L (eq. 12); its speed loop drives their mean to v_des, not the robot's
measured speed, and nothing integrates the position error. To move a plant
with wheel gains k_L, k_R and wheel base b_p along the path at (v_r, omega_r)
the states must be z4 = (v_r + b_p omega_r/2)/k_R, z5 = (v_r - b_p
omega_r/2)/k_L, whose mean exceeds v_r by dv. Only the guidance's proportional
term supplies it: |c| = v_r + k_p e, and in steady state the speed loop leaves
v_des - v = -tau v_des' with v_des' = -k_p dv (c' uses the controller's own
v), so e = (1 + tau k_p) dv / k_p along the track.
"""
import math

from .laws import trajectory_of


def mismatch_error(path, time_scale, k_p, tau, k_L, k_R, b_plant, settle_time, h, stop_time=None):
    """The integral controller's settled RMS error, m, with wheel gains k_L, k_R and wheel base b_plant it does not
    know: (1 + tau k_p) dv / k_p along the path, quasi-statically (module docstring); None when the
    run ends before ``settle_time``."""
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    total, count = 0.0, 0
    for j in range(math.ceil(settle_time / h - 1e-9), round(stop / h) + 1):
        v_r, omega_r = trajectory.body_velocity(j * h)
        z4, z5 = (v_r + 0.5 * b_plant * omega_r) / k_R, (v_r - 0.5 * b_plant * omega_r) / k_L
        e = (1.0 + tau * k_p) * (0.5 * (z4 + z5) - v_r) / k_p
        total += e * e
        count += 1
    return math.sqrt(total / count) if count else None
