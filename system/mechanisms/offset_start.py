"""A start off the path with the wheel limit out of reach: when the clipping laws come within the wide tube and
the tube (scenario offset).

From the offset start (0.1 m to the left of the path, heading 0.3 rad further
left) Kanayama, the PID and sliding mode command wheel speeds beyond v_max for
the first second or more, and the commands are clipped: the robot then turns
back more slowly than the law asks, and its error stays above the wide tube
(5 cm) for longer.  The same laws unclipped are the continuous error
equations (as :mod:`.hold_delay` integrates them, without the hold's delay)::

    e_x' = omega e_y - v + v_r cos e_theta
    e_y' = -omega e_x + v_r sin e_theta
    e_theta' = omega_r - omega

from the offset start's errors (the desired point 0.1 m to the robot's right
as the path runs, seen in a frame turned 0.3 rad further left), each law's
integrals at their first step's values (the PID's at 0; the sliding mode's
with s = 0: I = -sigma(0)/lambda), with the law's own (v, omega).  The
last time |(e_x, e_y)| exceeds the wide tube is then the law's time to
come within it, :func:`wide_tube_time` (:func:`tube_times` for any tubes, the
benchmark's 1 cm one too): what a run gives when its wheel
limit is out of reach (tests/test_mechanisms_offset.py raises v_max, keeping
the path's time scale).  Their rates are per metre travelled
(Kanayama's double pole at -v_r sqrt(K_y)), so on a slower start the
same offset takes longer.
"""
import math

import numpy as np

from .laws import law_command, reference, trajectory_of


def offset_errors(offset_y, offset_theta):
    """(e_x, e_y, e_theta) of a start ``offset_y`` m to the left of the path, heading ``offset_theta`` rad further
    left: the desired point at -offset_y along the path's left normal, seen from a heading turned by offset_theta."""
    c, s = math.cos(offset_theta), math.sin(offset_theta)
    # p_d - p = (0, -offset_y) in the path's frame; in the robot's frame, turned by offset_theta:
    return -s * offset_y, -c * offset_y, -offset_theta


def wide_tube_time(path, time_scale, law, gains, b, offset_y, offset_theta, wide, stop_time=20.0, samples=20000):
    """The last time the unclipped law's error |(e_x, e_y)| exceeds ``wide`` (m) from the offset start, s, and the
    largest wheel command |v -/+ b omega / 2| it asks for on the way, m/s (module docstring): :func:`tube_times`
    with the one tube.

    Returns
    -------
    (float or None, float)
        None: never outside ``wide``.
    """
    (time,), peak = tube_times(path, time_scale, law, gains, b, offset_y, offset_theta, (wide,), stop_time, samples)
    return time, peak


def tube_times(path, time_scale, law, gains, b, offset_y, offset_theta, tubes, stop_time=20.0, samples=20000):
    """For each tube radius in ``tubes`` (m), the last time the unclipped law's error |(e_x, e_y)| exceeds it from
    the offset start, s (from then on it stays inside: the time into that tube as the benchmark measures it), and
    the largest wheel command |v -/+ b omega / 2| it asks for on the way, m/s (module docstring).

    Returns
    -------
    (list of float or None, float)
        None: never outside that tube.
    """
    from scipy.integrate import solve_ivp

    trajectory = trajectory_of(path, time_scale)
    e_x, e_y, e_theta = offset_errors(offset_y, offset_theta)
    i_1 = i_2 = 0.0
    if law == "sliding_mode":
        i_1 = -e_x / gains["lambda_x"]
        i_2 = -(e_theta + math.atan(gains["k_y"] * e_y)) / gains["lambda_theta"]

    def rhs(t, state):
        e_x, e_y, e_theta, i_1, i_2 = state
        v_r, omega_r = reference(trajectory, t)
        v, omega, d_1, d_2 = law_command(law, gains, e_x, e_y, e_theta, i_1, i_2, v_r, omega_r)
        return [omega * e_y - v + v_r * math.cos(e_theta), -omega * e_x + v_r * math.sin(e_theta), omega_r - omega,
                d_1, d_2]

    times = np.linspace(0.0, stop_time, samples + 1)
    sol = solve_ivp(rhs, (0.0, stop_time), [e_x, e_y, e_theta, i_1, i_2], method="LSODA", max_step=0.005,
                    rtol=1e-9, atol=1e-12, t_eval=times)
    if not sol.success:
        raise RuntimeError(f"path {path}, {law}: the error equations did not solve: {sol.message}")
    error = np.hypot(sol.y[0], sol.y[1])
    outs = [np.nonzero(error > tube)[0] for tube in tubes]
    peak = 0.0
    for k, t in enumerate(sol.t):
        v_r, omega_r = reference(trajectory, t)
        v, omega, _, _ = law_command(law, gains, *sol.y[:, k], v_r, omega_r)
        peak = max(peak, abs(v - 0.5 * b * omega), abs(v + 0.5 * b * omega))
    return [float(sol.t[out[-1]]) if out.size else None for out in outs], peak
