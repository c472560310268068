"""A wheel limit below the path's need on a stretch only: the lost distance and how each law recovers (tight, II, III).

On paths II and III (Lissajous figures) the outer wheel's need
v_r + b |omega_r| / 2 passes v_max = 0.24 m/s on two stretches a lap, each
ending where the need falls back below the limit (:func:`over_limit_stretches`;
the second is the first a half period later, mirrored, so each number of a
lap is made twice).  On a stretch the need exceeds the limit by little
(at most v_peak - v_max, 0.01 m/s), and the turn rate is small, so the laws
lose distance, not the turn as on path I (:mod:`.tight_laws`).  On part of a stretch the path's
speed itself is above the limit: its inner wheel too needs more than v_max
(:func:`inner_over_time`).

**The stretch's lost distance.**  A robot that keeps the path's turn with the
outer wheel at v_max runs at v_max - b |omega_r| / 2 (:mod:`.tight`) and
falls behind the path at the need's excess over the limit::

    d_lost = integral over the stretch of (v_r + b |omega_r| / 2 - v_max) dt        (P1)

(:func:`lost_distance`).  The integral controller does this: its steering loop
holds the turn with its outer wheel state clamped, so it leaves the stretch
with an along-track error d_lost and no other.  The clipping laws
(Kanayama, the PID, sliding mode) give the turn way to their along-track
terms (eq. T1, T2 of :mod:`.tight_laws`): behind, their speed
v = v_r cos e_theta + (K_x e_x, Kp_x e_x, lambda_x e_x + omega e_y) passes
v_max + b |omega| / 2, both wheels clip at +v_max and the robot drives
straight (omega_a = 0 by T1), leaving the path's turn on the stretch undone,
for as long as the speed term keeps v - b |omega| / 2 above v_max: they leave
the stretch with a heading and cross-track error beside the lag.  Without the
speed terms the steering term soon brings the inner wheel back under the
limit and the law keeps the turn, as the integral controller does.

**The recovery.**  After the stretch the need stays close under the limit,
v_max - (v_r + b |omega_r| / 2) growing from 0, so that to catch up each law
runs its outer wheel at the limit again, until what is left of its error is
small enough for its linear loop; from there its error equations take it
into the tube.  The integral controller's guidance asks for k_p e of extra
speed (c = p_d' + k_p (p_d - p)) and with its wheels free decays as
exp(-k_p t); the clipping laws' extra speed is their along-track term
(K_x e_x, Kp_x e_x, lambda_x e_x), and their heading and cross-track errors
decay by their own loops.  The share of steps at the limit is then::

    share = sum over the stretches of (stretch + time at the limit after it) / lap   (P3)

and the time into the tube is the last stretch's end plus its catch-up.  For
the integral controller the catch-up is a scalar equation of its lag,
e' = -min(k_p e, v_max - v_r - b |omega_r| / 2) (:func:`catch_up`, P2); the
clipping laws leave the stretch with a heading error as well, which they must
turn away with the outer wheel near the limit, and catch up later the longer
they drove straight.

:func:`clipped_trace` integrates each law's continuous command with the
wheels clipped (no sample-and-hold, no FMU): the clipping laws as
:func:`.tight_laws.clipped_lap` does (the PID's conditional integration, the
sliding mode's re-initialisation), the integral controller as the
continuous loop of :mod:`rover_cosim.reference` (its wheel states stop
while they push past v_max), with its wheel states stepped by the same
Runge-Kutta steps and clamped after each.  :func:`lap_numbers` turns a trace
into the benchmark's numbers (the settled max and RMS error, the time into the
tube, the share of steps at the limit) and the state where each stretch ends.
"""
import math

import numpy as np

from rover_models import control_law

from ..reference import closed_loop_rhs
from .laws import trajectory_of
from .tight_laws import _errors, _reinitialised, clipped_loop, rk4_step


def over_limit_stretches(path, time_scale, b, v_max, samples=20000):
    """The stretches of a lap where the path's outer wheel needs more than v_max: [(start, end), ...] in s.

    The need v_r + b |omega_r| / 2 is sampled on ``samples`` points of the
    period and each crossing of v_max refined by bisection to 1e-9 s.  A
    stretch that runs over the lap's end is returned as two (the lap starts
    at t = 0).
    """
    trajectory = trajectory_of(path, time_scale)
    period = trajectory.period
    grid = np.linspace(0.0, period, samples + 1)

    def excess(t):
        return trajectory.wheel_demand(t, b) - v_max

    over = np.array([excess(t) > 0.0 for t in grid])
    out, start = [], (0.0 if over[0] else None)
    for i in np.nonzero(over[1:] != over[:-1])[0]:
        lo, hi = grid[i], grid[i + 1]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if (excess(mid) > 0.0) == over[i]:
                lo = mid
            else:
                hi = mid
        t = float(0.5 * (lo + hi))
        if over[i]:
            out.append((start, t))
            start = None
        else:
            start = t
    if start is not None:
        out.append((start, float(period)))
    return out


def lost_distance(path, time_scale, b, v_max, start, end, n=2000):
    """Eq. (P1): the distance a robot that keeps the path's turn with its outer wheel at v_max loses over
    [start, end], the integral of the need's excess over v_max (Simpson's rule on ``n`` intervals), m."""
    trajectory = trajectory_of(path, time_scale)
    n += n % 2
    t = np.linspace(start, end, n + 1)
    f = np.array([max(0.0, trajectory.wheel_demand(x, b) - v_max) for x in t])
    return float((end - start) / (3 * n) * (f[0] + f[-1] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum()))


def clipped_trace(path, time_scale, law, gains, b, v_max, dt=0.005, stop_time=None):
    """One lap of a law's continuous command with the wheels clipped, sampled every ``dt`` (module docstring).

    Parameters
    ----------
    path : str or trajectory
    time_scale : float
    law : {"kanayama", "pid", "sliding_mode", "integral"}
    gains : dict
        The law's FMU parameters (names as in the FMUs; the integral controller's ``omega_n``, ``zeta``,
        ``tau``, ``k_p``, ``b``, with the tracking guidance and the corrected law).
    b, v_max : float
        Wheel base (m) and wheel limit (m/s) of controller and plant.
    dt : float
        Integration step (classical Runge-Kutta) and sample interval, s.
    stop_time : float, optional
        Default: a lap.

    Returns
    -------
    dict of numpy arrays
        ``time``; ``error`` |p - p_d|; ``e_x``, ``e_y``, ``e_theta`` (robot frame); ``v_L``, ``v_R`` (the
        clipped wheel commands) and ``saturated`` (a command at the limit), each at the samples.
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    steps = int(round(stop / dt))
    x, y, xd, yd, _, _ = trajectory.evaluate(0.0)
    theta = math.atan2(yd, xd)
    v_r0, omega_r0 = trajectory.body_velocity(0.0)
    if law == "integral":
        rhs = closed_loop_rhs(trajectory, {"b": b, "v_max": v_max},
                              {**gains, "guidance": control_law.GUIDANCE_TRACKING, "law": control_law.LAW_CORRECTED,
                               "v_des": 0.0, "v_max": v_max})
        state = np.array([x, y, theta, v_r0 + 0.5 * b * omega_r0, v_r0 - 0.5 * b * omega_r0])

        def wheels(t, s):
            return s[4], s[3]
    else:
        state = np.array([x, y, theta, 0.0, 0.0])
        clipped_for = [0.0, 0.0]

        command, rhs = clipped_loop(trajectory, law, gains, b, v_max)

        def wheels(t, s):
            _, u_L, u_R, _, _ = command(t, s)
            return max(-v_max, min(v_max, u_L)), max(-v_max, min(v_max, u_R))

    out = np.empty((steps + 1, 8))
    for k in range(steps + 1):
        t = k * dt
        x_d, y_d, xd, yd, _, _ = trajectory.evaluate(t)
        e = _errors(state[0], state[1], state[2], x_d, y_d, math.atan2(yd, xd))
        c_L, c_R = wheels(t, state)
        out[k] = (t, math.hypot(state[0] - x_d, state[1] - y_d), *e, c_L, c_R,
                  max(abs(c_L), abs(c_R)) >= v_max * (1.0 - 1e-12))
        if k == steps:
            break
        at_limit = bool(out[k, 7])
        state = rk4_step(rhs, t, state, dt)
        if law == "integral":
            state[3:] = np.clip(state[3:], -v_max, v_max)
        elif law == "sliding_mode":
            state = _reinitialised(state, clipped_for, at_limit, dt, gains, command(t + dt, state)[0])
    names = ("time", "error", "e_x", "e_y", "e_theta", "v_L", "v_R")
    trace = {n: out[:, i] for i, n in enumerate(names)}
    trace["saturated"] = out[:, 7] > 0.5
    return trace


def lap_numbers(trace, v_max, settle_time, tube, stretches=()):
    """The benchmark's numbers of a trace (:func:`clipped_trace`) and its state where each stretch ends.

    Returns
    -------
    dict
        ``settled_max_error_m``, ``settled_rms_error_m`` (samples t >= ``settle_time``), ``tube_time_s`` (the
        sample after the last one outside the tube; None when the last is outside), ``saturated_fraction``
        (samples 1 .. n at the limit), and per stretch (start, end) in ``stretches``: ``error_m``, ``e_x_m``,
        ``e_y_m``, ``e_theta_rad`` at its end, ``max_error_m`` over it and to the next stretch,
        ``limit_after_s`` (the time at the limit from its end to the next stretch), ``tube_after_s`` (from
        its end to the last sample outside the tube before the next stretch, plus one sample), ``straight_s``
        (the time with both commands at the same limit, the robot driving straight, from its start to the next
        stretch) and ``straight_from_s`` (when that begins; None: never).
    """
    t, e, sat = trace["time"], trace["error"], trace["saturated"]
    dt = t[1] - t[0]
    settled = t >= settle_time - 1e-9
    outside = np.nonzero(e > tube)[0]
    if not outside.size:
        tube_time = 0.0
    elif outside[-1] == len(t) - 1:
        tube_time = None
    else:
        tube_time = float(t[outside[-1] + 1])
    straight = (trace["v_L"] == trace["v_R"]) & (np.abs(trace["v_L"]) >= v_max * (1.0 - 1e-12))
    out = {"settled_max_error_m": float(e[settled].max()) if settled.any() else None,
           "settled_rms_error_m": float(np.sqrt(np.mean(e[settled] ** 2))) if settled.any() else None,
           "tube_time_s": tube_time, "saturated_fraction": float(sat[1:].mean()), "stretches": []}
    for i, (start, end) in enumerate(stretches):
        following = stretches[i + 1][0] if i + 1 < len(stretches) else t[-1] + dt
        k = int(round(end / dt))
        window = (t >= start - 1e-9) & (t < following - 1e-9)
        after = (t >= end - 1e-9) & (t < following - 1e-9)
        out_after = np.nonzero(after & (e > tube))[0]
        out["stretches"].append({
            "start_s": start, "end_s": end, "error_m": float(e[k]), "e_x_m": float(trace["e_x"][k]),
            "e_y_m": float(trace["e_y"][k]), "e_theta_rad": float(trace["e_theta"][k]),
            "max_error_m": float(e[window].max()), "limit_after_s": float(sat[after].sum() * dt),
            "straight_s": float(straight[window].sum() * dt),
            "straight_from_s": float(t[window & straight][0]) if (window & straight).any() else None,
            "tube_after_s": float(t[out_after[-1]] + dt - end) if out_after.size else 0.0})
    return out


def peak_excess(path, time_scale, b, v_max, start, end, n=2000):
    """The largest excess of the need over v_max on [start, end] (``n`` + 1 samples), m/s."""
    trajectory = trajectory_of(path, time_scale)
    return max(trajectory.wheel_demand(t, b) for t in np.linspace(start, end, n + 1)) - v_max


def inner_over_time(path, time_scale, b, v_max, start, end, n=20000):
    """How long on [start, end] the path's inner wheel too needs more than v_max, v_r - b |omega_r| / 2 > v_max
    (``n`` intervals), s: there any command at or above the path's wheel speeds clips both wheels."""
    trajectory = trajectory_of(path, time_scale)
    t = np.linspace(start, end, n + 1)
    inner = np.array([v - 0.5 * b * abs(w) for v, w in (trajectory.body_velocity(x) for x in t)])
    return float(np.count_nonzero(inner[:-1] > v_max) * (end - start) / n)


def path_turn(path, time_scale, start, end, n=2000):
    """The path's turning over [start, end], the integral of omega_r (trapezoidal, ``n`` intervals), rad."""
    trajectory = trajectory_of(path, time_scale)
    t = np.linspace(start, end, n + 1)
    return float(np.trapezoid([trajectory.body_velocity(x)[1] for x in t], t))


def catch_up(path, time_scale, b, v_max, k_p, e_0, t_0, tube):
    """The integral controller's catch-up after a stretch: the time from ``t_0`` until its lag, from ``e_0``, is
    inside ``tube``, by::

        e' = -min(k_p e, v_max - (v_r + b |omega_r| / 2))                                (P2)

    Its guidance asks for k_p e of speed beyond the path's (c = p_d' + k_p (p_d - p)), which a free wheel gives
    (the exp(-k_p t) of :mod:`.offset`); the outer wheel can give at most the need's margin under the limit.
    Solved by LSODA (rtol 1e-10) with an event at e = tube; None when it is not inside within a lap.
    """
    from scipy.integrate import solve_ivp

    trajectory = trajectory_of(path, time_scale)
    if e_0 <= tube:
        return 0.0

    def rhs(t, e):
        return [-min(k_p * e[0], v_max - trajectory.wheel_demand(t, b))]

    def inside(t, e):
        return e[0] - tube
    inside.terminal, inside.direction = True, -1
    sol = solve_ivp(rhs, (t_0, t_0 + trajectory.period), [e_0], method="LSODA", rtol=1e-10, atol=1e-14,
                    events=inside, max_step=0.01)
    return float(sol.t_events[0][0] - t_0) if sol.t_events[0].size else None
