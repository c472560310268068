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

**As run, the wheels clipped.**  :func:`clipped_tube_times` integrates the
same laws with the wheels clipped at +/- v_max, the robot's pose in the world
frame, the PID's conditional integration and the sliding mode's
re-initialisation (:func:`rover_cosim.mechanisms.tight_laws.clipped_loop`,
as :func:`rover_cosim.mechanisms.efforts.clipped_start_effort` steps it), by
Runge-Kutta steps of h from the offset start, and takes the time into each
tube as the benchmark's monitor does (t_{J+1}, J the last step outside) and
the share of the steps at which a clipped command is at the limit: no
sample-and-hold, no FMU.  Where it gives the runs' times, the law and the clip
make them.  The PID's integrators then answer for its place: from the start
its xi_x, xi_y wind up on the 10 cm error, and the wind-up decays at the
cross-track loop's rate per metre, slowest on the slow paths II and III; with
Ki_x = Ki_y = 0 (``gains`` changed, nothing else) the same loop is the PID's
proportional-derivative law alone.  Clipped, its conditional integration stops
an integrator while it pushes a clipped wheel further out, so part of the
wind-up never builds, and the clipped loop enters the tube sooner than the
unclipped law (:func:`tube_times`); with its integrators left free while
clipped (``conditional=False``) it enters later than both.
"""
import math

import numpy as np

from .laws import law_command, reference, trajectory_of
from .tight_laws import _reinitialised, clipped_loop, rk4_step, wheel_clip_motion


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


def offset_start_state(trajectory, law, gains, offset_y, offset_theta):
    """The clipped loop's state (x, y, theta, integrator 1, integrator 2) at the offset start: ``offset_y`` m to the
    left of the path's direction at t0, heading ``offset_theta`` rad further left; the PID's integrators at 0, the
    sliding mode's with s = 0 (I = -sigma(0)/lambda, the FMU's initial re-initialisation)."""
    x_d, y_d, xd, yd, _, _ = trajectory.evaluate(0.0)
    heading = math.atan2(yd, xd)
    state = np.array([x_d - math.sin(heading) * offset_y, y_d + math.cos(heading) * offset_y,
                      heading + offset_theta, 0.0, 0.0])
    if law == "sliding_mode":
        e_x, e_y, e_theta = offset_errors(offset_y, offset_theta)
        state[3] = -e_x / gains["lambda_x"]
        state[4] = -(e_theta + math.atan(gains["k_y"] * e_y)) / gains["lambda_theta"]
    return state


def clipped_tube_times(path, time_scale, law, gains, b, v_max, offset_y, offset_theta, tubes, h, stop_time,
                       lap_time=None, conditional=True):
    """A clipping law's continuous loop with the wheels clipped, from the offset start (module docstring, "As run"):
    for each tube radius in ``tubes`` (m) the time from which the error |p - p_d| stays inside it, t_{J+1} with J
    the last step of ``h`` at which it is outside (0 if never outside; None if outside at ``stop_time``), s, and the
    share of the steps at which a clipped wheel command is at +/- v_max.

    Parameters
    ----------
    path : str or trajectory
    time_scale : float
    law : {"kanayama", "pid", "sliding_mode"}
    gains : dict
        The law's FMU parameters (the PID without integral action: ``Ki_x = Ki_y = 0``).
    b, v_max : float
        Wheel base, m; wheel limit, m/s.
    offset_y, offset_theta : float
        The start, as :func:`offset_errors`.
    tubes : sequence of float
    h : float
        Runge-Kutta step, s: the runs' communication step.
    stop_time : float
        End of the integration, s (the steps at the limit are counted up to it).
    lap_time : float, optional
        The share's denominator, the run's length (the benchmark's measure: steps at the limit over the run's
        steps); default ``stop_time``.
    conditional : bool
        False: the PID's integrators left free while a wheel is clipped (the clip kept; to show what its
        conditional integration does).

    Returns
    -------
    (list of float or None, float)
    """
    trajectory = trajectory_of(path, time_scale)
    state = offset_start_state(trajectory, law, gains, offset_y, offset_theta)
    command, rhs = clipped_loop(trajectory, law, gains, b, v_max)
    if not conditional:
        def rhs(t, s):
            _, u_L, u_R, d_1, d_2 = command(t, s)
            v_a, omega_a = wheel_clip_motion(u_L, u_R, b, v_max)
            return np.array([v_a * math.cos(s[2]), v_a * math.sin(s[2]), omega_a, d_1, d_2])
    clipped_for = [0.0, 0.0]
    last_out = [-1] * len(tubes)
    tubes2 = [r * r for r in tubes]
    steps = int(round(stop_time / h))
    saturated = 0
    for k in range(steps + 1):
        t = k * h
        _, u_L, u_R, _, _ = command(t, state)
        at_limit = max(abs(u_L), abs(u_R)) >= v_max
        saturated += at_limit
        x_d, y_d = trajectory.evaluate(t)[:2]
        e2 = (state[0] - x_d) ** 2 + (state[1] - y_d) ** 2
        for i, r2 in enumerate(tubes2):
            if e2 > r2:
                last_out[i] = k
        if k == steps:
            break
        state = rk4_step(rhs, t, state, h)
        if law == "sliding_mode":
            state = _reinitialised(state, clipped_for, at_limit, h, gains, command(t + h, state)[0])
    times = [None if j == steps else (0.0 if j < 0 else (j + 1) * h) for j in last_out]
    return times, float(saturated / max(1, round((stop_time if lap_time is None else lap_time) / h)))


def decay_tail(k_p, start_error, tube, tube_time, settle_time, stop_time):
    """The integral controller's error after the tube, if it decays as exp(-k_p t) from the tube's edge (its
    guidance's decay, :mod:`.offset`): e(t) = tube exp(-k_p (t - t_tube)) for t >= t_tube.

    Over the settled window T_s <= t <= T its largest value is e(T_s) and its RMS::

        e_rms = e(T_s) sqrt((1 - exp(-2 k_p W)) / (2 k_p W)),   W = T - T_s

    (the integral of e^2 over the window over W).  The delay is how much later than its ideal decay from the start's
    error it enters the tube: t_tube - ln(start_error / tube) / k_p (what the pivot turn and the clamp cost it).

    Returns
    -------
    dict
        ``max_m``, ``rms_m``, ``delay_s``.
    """
    top = tube * math.exp(-k_p * (settle_time - tube_time))
    width = stop_time - settle_time
    rms = top * math.sqrt(-math.expm1(-2.0 * k_p * width) / (2.0 * k_p * width)) if width > 0 else top
    return {"max_m": top, "rms_m": rms, "delay_s": tube_time - math.log(start_error / tube) / k_p}
