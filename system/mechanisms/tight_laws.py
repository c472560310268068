"""The laws that clip each wheel, with the outer wheel at its limit: where the turn goes (scenario tight).

Kanayama, the PID and sliding mode command a speed v and a turn rate omega
and clip each wheel command v_L, v_R = v -/+ b omega / 2 to +/- v_max.  On
a clockwise circle (path I, omega_r < 0) the outer wheel is the left one; with
it clipped at v_max the robot moves with::

    v_a = (v_max + v_R) / 2,        omega_a = -(v_max - v_R) / b          (T1)

so the inner wheel's command v_R alone sets both, on the line
v_a + b |omega_a| / 2 = v_max.  Keeping the path's turn rate needs
v_R = v_max - b |omega_r| (the integral controller's steering loop holds it
there, :mod:`.tight`).  The laws' own inner wheel is::

    v_R = v - b |omega| / 2,  v = v_r cos e_theta + (along-track terms)    (T2)

and the along-track terms grow as the robot falls behind (Kanayama's K_x e_x,
the PID's Kp_x e_x, the sliding mode's lambda_x e_x + omega e_y): each raises
v_R, and by (T1) every m/s of it costs 1/b rad/s of turn.  (The PID's
integrators stay where they start, at 0: its conditional integration stops
each, since both would push the clipped outer wheel further out; the sliding
mode's s is re-initialised to 0, so its switching terms are off.)  Turning
less, the robot falls further behind, e_x grows, and the loop runs away: the
robot leaves on a wider curve.  With the along-track terms removed
(Kanayama's K_x = 0, the PID's Kp_x = Ki_x = 0), v_R stays where the
steering terms put it and the laws keep the turn as the integral controller
does (tests/test_mechanisms_tight.py).

Sliding mode's speed carries omega e_y: once e_y has grown, |v| is far above
v_max + b |omega| / 2, both wheels clip at the same limit and omega_a = 0 by
(T1): it drives straight.  When the path's heading has turned pi past the
robot's, e_theta wraps from -pi to +pi, sigma_theta = e_theta + atan(k_y e_y)
jumps by 2 pi, omega by 2 pi lambda_theta, omega e_y changes sign and both
commands jump from +v_max to -v_max in one step: it reverses.  That one step
is its effort, 2 (2 v_max)^2 / h, against which the rest of the lap is
negligible; it grows as 1/h, as any jump does.  It is not chattering: s
is re-initialised to 0 while a wheel is saturated, so sat(s/phi) = 0 and the
switching terms are off.

:func:`clipped_lap` integrates each law's continuous command (``laws.py``)
with both wheels clipped, the robot's pose in the world frame, the PID's
conditional integration (an integrator stops while it pushes a clipped wheel
further out) and the sliding mode's re-initialisation (s = 0 once a wheel has
been clipped for phi/k): no sample-and-hold, no FMU.  Set against the runs, it
says that the law and the clip make the numbers, not the discretisation.
"""
import math

import numpy as np

from .laws import law_command, trajectory_of


def wheel_clip_motion(v_L, v_R, b, v_max):
    """(v_a, omega_a) of the robot with each wheel command clipped to +/- v_max (eq. T1 when one is clipped)."""
    left, right = max(-v_max, min(v_max, v_L)), max(-v_max, min(v_max, v_R))
    return 0.5 * (left + right), (right - left) / b


def _errors(x, y, theta, xd, yd, theta_r):
    dx, dy = xd - x, yd - y
    c, s = math.cos(theta), math.sin(theta)
    e_theta = (theta_r - theta + math.pi) % (2.0 * math.pi) - math.pi
    return c * dx + s * dy, -s * dx + c * dy, e_theta


def clipped_loop(trajectory, law, gains, b, v_max):
    """A clipping law's continuous loop with the wheels clipped at +/- v_max (module docstring), as two closures.

    Parameters
    ----------
    trajectory : object
        The path at its time scale (:func:`rover_cosim.mechanisms.laws.trajectory_of`).
    law : str
        ``"kanayama"``, ``"pid"`` or ``"sliding_mode"`` (:data:`rover_cosim.mechanisms.laws.LAWS`).
    gains : dict
        The law's gains (:func:`rover_cosim.mechanisms.laws.law_command`).
    b, v_max : float
        Wheel base, m; wheel limit, m/s.

    Returns
    -------
    command : callable
        ``command(t, s)`` -> ``((e_x, e_y, e_theta, v_r, omega_r), u_L, u_R, d_1, d_2)``: the errors and the path's
        speed and turn rate, the unclipped wheel commands and the integrators' rates, at state
        s = (x, y, theta, integrator 1, integrator 2).
    rhs : callable
        ``rhs(t, s)`` -> ds/dt, with the plant's clip (:func:`wheel_clip_motion`) and the PID's conditional
        integration in it.
    """
    def command(t, s):
        x_d, y_d, xd, yd, xdd, ydd = trajectory.evaluate(t)
        v2 = xd * xd + yd * yd
        v_r, omega_r, theta_r = math.sqrt(v2), (xd * ydd - yd * xdd) / v2, math.atan2(yd, xd)
        e_x, e_y, e_theta = _errors(s[0], s[1], s[2], x_d, y_d, theta_r)
        v, omega, d_1, d_2 = law_command(law, gains, e_x, e_y, e_theta, s[3], s[4], v_r, omega_r)
        return (e_x, e_y, e_theta, v_r, omega_r), v - 0.5 * b * omega, v + 0.5 * b * omega, d_1, d_2

    def rhs(t, s):
        _, u_L, u_R, d_1, d_2 = command(t, s)
        if law == "pid":
            # conditional integration: xi_x acts on both wheels (+Ki_x), xi_y on v_L with -, v_R with +
            g = 0.5 * b * gains["Ki_y"]
            d_1 = 0.0 if _pushes_out(gains["Ki_x"] * d_1, gains["Ki_x"] * d_1, u_L, u_R, v_max) else d_1
            d_2 = 0.0 if _pushes_out(-g * d_2, g * d_2, u_L, u_R, v_max) else d_2
        v_a, omega_a = wheel_clip_motion(u_L, u_R, b, v_max)
        return np.array([v_a * math.cos(s[2]), v_a * math.sin(s[2]), omega_a, d_1, d_2])

    return command, rhs


def rk4_step(rhs, t, state, dt):
    """One classical Runge-Kutta step of ``rhs`` over ``dt`` from ``state`` at ``t``."""
    k1 = np.asarray(rhs(t, state))
    k2 = np.asarray(rhs(t + 0.5 * dt, state + 0.5 * dt * k1))
    k3 = np.asarray(rhs(t + 0.5 * dt, state + 0.5 * dt * k2))
    k4 = np.asarray(rhs(t + dt, state + dt * k3))
    return state + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def clipped_lap(path, time_scale, law, gains, b, v_max, settle_time, dt=0.002, stop_time=None):
    """One lap of a clipping law's continuous command with the wheels clipped (module docstring).

    Integrates the robot's pose (x, y, theta)' = (v_a cos theta, v_a sin
    theta, omega_a), (v_a, omega_a) from the clipped wheel commands
    (:func:`wheel_clip_motion`), from the reference start, by classical
    Runge-Kutta steps of ``dt``, with the law's integrals (the PID's
    xi_x, xi_y; the sliding mode's I_x, I_theta, s = sigma + lambda I) as
    states: the PID's stop while their rate pushes a clipped wheel further
    out; the sliding mode's are reset to s = 0 after each step once a wheel has
    been clipped for phi/k (per surface), as the FMU's re-initialisation does.

    Parameters
    ----------
    path : str or trajectory
    time_scale : float
    law : {"kanayama", "pid", "sliding_mode"}
    gains : dict
        The law's FMU parameters (names as in the FMUs).
    b, v_max : float
        Wheel base (m) and wheel limit (m/s) of controller and plant.
    settle_time : float
        Start of the settled window, s.
    dt : float
        Integration step, s.
    stop_time : float, optional
        Default: a lap.

    Returns
    -------
    dict
        ``turned_fraction`` (the robot's heading change over the path's),
        ``settled_mean_speed_m_s`` (mean v_a over t >= ``settle_time``),
        ``settled_rms_error_m``, ``final_error_m``, ``settled_mean_inner_m_s``
        (the mean clipped command of the path's inner wheel over the window),
        ``both_clipped_s`` (first time both wheels are clipped at the same
        limit, or None) and ``reversal_s`` (first time both jump from +v_max
        to -v_max within a step, or None).
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    steps = int(round(stop / dt))
    x, y, xd, yd, xdd, ydd = trajectory.evaluate(0.0)
    theta = math.atan2(yd, xd)
    state = np.array([x, y, theta, 0.0, 0.0])
    clipped_for = [0.0, 0.0]

    command, rhs = clipped_loop(trajectory, law, gains, b, v_max)

    first = int(math.ceil(settle_time / dt - 1e-9))
    theta0 = path_heading = theta
    path_turned = 0.0
    sum_e2 = sum_speed = sum_inner = 0.0
    count = 0
    both = reversal = None
    last = None
    inner_is_right = trajectory.body_velocity(0.0)[1] < 0.0
    for k in range(steps + 1):
        t = k * dt
        errs, u_L, u_R, _, _ = command(t, state)
        c_L, c_R = max(-v_max, min(v_max, u_L)), max(-v_max, min(v_max, u_R))
        at_limit = abs(c_L) >= v_max or abs(c_R) >= v_max
        if both is None and c_L == c_R and abs(c_L) >= v_max:
            both = t
        if reversal is None and last is not None and min(last) >= v_max and max(c_L, c_R) <= -v_max:
            reversal = t
        last = (c_L, c_R)
        x_d, y_d, xd, yd, _, _ = trajectory.evaluate(t)
        heading = math.atan2(yd, xd)
        d = heading - path_heading
        path_turned += d - 2.0 * math.pi * math.floor((d + math.pi) / (2.0 * math.pi))
        path_heading = heading
        e2 = (state[0] - x_d) ** 2 + (state[1] - y_d) ** 2
        if k >= first:
            sum_e2 += e2
            sum_speed += 0.5 * (c_L + c_R)
            sum_inner += c_R if inner_is_right else c_L
            count += 1
        if k == steps:
            break
        state = rk4_step(rhs, t, state, dt)
        if law == "sliding_mode":
            state = _reinitialised(state, clipped_for, at_limit, dt, gains, command(t + dt, state)[0])
    return {"turned_fraction": float(state[2] - theta0) / path_turned if path_turned else None,
            "settled_mean_speed_m_s": float(sum_speed / count) if count else None,
            "settled_rms_error_m": math.sqrt(sum_e2 / count) if count else None,
            "final_error_m": math.sqrt(e2), "settled_mean_inner_m_s": float(sum_inner / count) if count else None,
            "both_clipped_s": both, "reversal_s": reversal}


def _pushes_out(push_L, push_R, u_L, u_R, v_max):
    """Whether an integrator's rate pushes a clipped wheel further out (the PID's conditional integration)."""
    return ((u_L > v_max and push_L > 0.0) or (u_L < -v_max and push_L < 0.0)
            or (u_R > v_max and push_R > 0.0) or (u_R < -v_max and push_R < 0.0))


def _reinitialised(state, clipped_for, at_limit, dt, gains, errors):
    """The sliding mode's re-initialisation: s = 0 (I = -sigma/lambda) per surface once a wheel has been clipped
    for phi/k; ``clipped_for`` counts the clipped time, in place."""
    e_x, e_y, e_theta = errors[:3]
    if not at_limit:
        clipped_for[0] = clipped_for[1] = 0.0
        return state
    clipped_for[0] += dt
    clipped_for[1] += dt
    out = state.copy()
    if clipped_for[0] * gains["k_x"] >= gains["phi_x"] * (1.0 - 1e-9):
        out[3] = -e_x / gains["lambda_x"]
    if clipped_for[1] * gains["k_theta"] >= gains["phi_theta"] * (1.0 - 1e-9):
        out[4] = -(e_theta + math.atan(gains["k_y"] * e_y)) / gains["lambda_theta"]
    return out


def reversal_effort(v_max, h):
    """The effort of both wheel commands jumping from +v_max to -v_max in one step: 2 (2 v_max)^2 / h, m^2/s^3."""
    return 2.0 * (2.0 * v_max) ** 2 / h
