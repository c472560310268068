"""The integral controller with its outer wheel state clamped at v_max: its lap on the circle, its effort (tight).

On path I (a circle, R = v_r / |omega_r|) the outer wheel needs
v_r + b |omega_r| / 2 = 0.25 m/s all lap, above v_max = 0.24 m/s.  The
integral controller's wheel states are integrators with anti-windup (an
update that would push a state past v_max is dropped), so the outer one,
z_o, sits at v_max from the first step and the inner one, z_i, carries both
of its loops (:mod:`.tight`: it keeps the turn and falls behind).

**The lap (K1).**  Its guidance points the heading along
c = p_d' + k_p (p_d - p) and asks for v_des = min(|c|, v_max); its steering
loop (omega_n = 100 rad/s) holds theta on theta_des = arg c to within
|omega| / (tau omega_n^2), so the robot turns at theta_des' and, with the outer
wheel at v_max, runs at what is left for the speed::

    p' = v (cos theta_des, sin theta_des),   v = v_max - b |theta_des'| / 2
    theta_des' = c x (p_d'' + k_p p_d') / |c|^2                              (K1)

(the k_p v (cos theta, sin theta) term of c' is along c and drops out of the
cross product, so theta_des' does not depend on v).  It falls behind, and the
pull k_p (p_d - p) turns c inwards: it cuts inside the path.  The steady
state of (K1) is a circle inside the path's, concentric, at the path's turn
rate: radius r = v / |omega_r| with v = v_max - b |omega_r| / 2, at an angle
phi behind the reference point, where c is tangent to the robot's circle::

    R cos phi - r = (v_r / k_p) sin phi,      e_inf^2 = R^2 + r^2 - 2 R r cos phi      (K2)

(:func:`circle_lag`).  Over a lap the robot approaches it from the start on
the path: its error grows towards e_inf and its heading lags the path's by
up to phi, which is the share of the path's turning it misses.
:func:`clamped_lap` integrates the whole continuous loop (guidance, steering
and speed loops, the states clamped: :func:`.tight_paths.clipped_trace`,
no FMU, no sample-and-hold) for the lap's numbers; :func:`reduced_lap`
integrates (K1) alone.

**The effort (K3).**  With z_o clamped, z_i alone closes the steering
loop: b theta'' = z_i' instead of u1 - u2 = 2 diff, so the loop runs at
omega_n / sqrt(2) with half the damping.  With W = z_i - z_o - b theta_des'
(b times the turn-rate error, the sign of the path's turn taken out) and
D = b (theta_des - theta), linearised on the circle (theta_des'' = 0)::

    W' = -(zeta omega_n + 1 / (2 tau)) W + (omega_n^2 / 2) (D - D_inf),   D' = -W

(the speed loop's (v_des - v) / tau = (2 Delta - W) / (2 tau) adds the
1 / (2 tau); its constant part sets D_inf = -2 Delta / (tau omega_n^2)).  At the
start the wheel states are the path's, the outer one clipped: W_0 = Delta =
v_r + b |omega_r| / 2 - v_max, the outer wheel's excess, D_0 = 0.  The FMU
advances z_i by one explicit step a communication step, and the plant then
turns the robot with the new speed held (:mod:`.steering`)::

    W_k+1 = W_k + h (-alpha W_k + beta Dt_k),   Dt_k+1 = Dt_k - h W_k+1        (K3)

(alpha = zeta omega_n + 1 / (2 tau), beta = omega_n^2 / 2, Dt = D - D_inf), and
the effort (eq. E1 of :mod:`.efforts`: the speeds held over steps 1, 2, ...
are z_1, z_2, ..., the change from the initial speeds to z_1 left out) is
sum_{k >= 1} (W_k+1 - W_k)^2 / h = x_1' P x_1 / h with P the discrete Lyapunov
solution (:func:`clamped_start_effort`).  Its continuous limit is
(W'(0)^2 + beta Delta^2) / (2 alpha) (the loop's energy, dissipated by alpha;
:func:`continuous_start_effort`).  The rest of the lap, the slow drift of z_i
as the lag grows, adds the integral of z_i'^2 (from the model's samples).

**The stretched paths' effort (K4).**  On paths II and III each law's effort
is the path's own wheel accelerations (eq. E1 of :mod:`.efforts`,
:func:`.efforts.path_effort`) plus what its catching up after each stretch adds;
:func:`trace_effort` sums (E1) over the commands of
:func:`.tight_paths.clipped_trace` (smooth: the clip has corners, not jumps, so a
10 ms sample is enough).
"""
import math

import numpy as np

from .laws import reference, trajectory_of
from .tight import turn_limited_speed
from .tight_paths import clipped_trace, lap_numbers, path_turn


def clamp_excess(path, time_scale, b, v_max, t=0.0):
    """Delta = v_r + b |omega_r| / 2 - v_max at ``t``: by how much the path's outer wheel needs more than the limit, m/s."""
    v_r, omega_r = reference(trajectory_of(path, time_scale), t)
    return v_r + 0.5 * b * abs(omega_r) - v_max


def clamped_loop_matrix(omega_n, zeta, tau, h):
    """(A, c) of eq. (K3): x_k+1 = A x_k for x = (W, D - D_inf), and W_k+1 - W_k = c x_k."""
    alpha, beta = zeta * omega_n + 0.5 / tau, 0.5 * omega_n * omega_n
    a = np.array([[1.0 - h * alpha, h * beta], [-h * (1.0 - h * alpha), 1.0 - h * h * beta]])
    return a, np.array([-h * alpha, h * beta])


def clamped_start_effort(omega_n, zeta, tau, h, excess):
    """Eq. (K3): the effort sum_{k >= 1} (W_k+1 - W_k)^2 / h of the start with the outer wheel clamped, m^2/s^3.

    Parameters
    ----------
    omega_n, zeta, tau : float
        The integral controller's steering and speed reference models.
    h : float
        Communication step, s.
    excess : float
        Delta, the outer wheel's need above v_max at the start (:func:`clamp_excess`), m/s.
    """
    from scipy.linalg import solve_discrete_lyapunov

    a, c = clamped_loop_matrix(omega_n, zeta, tau, h)
    p = solve_discrete_lyapunov(a.T, np.outer(c, c))
    x_1 = a @ np.array([excess, 2.0 * excess / (tau * omega_n * omega_n)])
    return float(x_1 @ p @ x_1 / h)


def continuous_start_effort(omega_n, zeta, tau, excess):
    """The continuous limit of (K3), the integral of W'^2: (W'(0)^2 + beta Delta^2) / (2 alpha), m^2/s^3."""
    alpha, beta = zeta * omega_n + 0.5 / tau, 0.5 * omega_n * omega_n
    w_dot = -alpha * excess + beta * 2.0 * excess / (tau * omega_n * omega_n)
    return (w_dot * w_dot + beta * excess * excess) / (2.0 * alpha)


def circle_lag(path, time_scale, b, v_max, k_p, t=0.0):
    """Eq. (K2): the steady state of (K1) on a circle path.

    Returns
    -------
    dict
        ``path_radius_m`` R, ``radius_m`` r = (v_max - b |omega_r| / 2) / |omega_r|, ``lag_rad`` phi (the root
        in (0, pi/2) of R cos phi - r = (v_r / k_p) sin phi, by bisection to 1e-15 rad) and ``error_m`` e_inf.
    """
    v_r, omega_r = reference(trajectory_of(path, time_scale), t)
    big_r = v_r / abs(omega_r)
    r = turn_limited_speed(v_max, b, omega_r) / abs(omega_r)

    def f(phi):
        return big_r * math.cos(phi) - r - v_r / k_p * math.sin(phi)
    lo, hi = 0.0, 0.5 * math.pi
    if f(lo) <= 0.0:
        raise ValueError(f"no lag: the robot's circle (r = {r!r} m) is not inside the path's (R = {big_r!r} m)")
    while hi - lo > 1e-15:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0.0 else (lo, mid)
    phi = 0.5 * (lo + hi)
    return {"path_radius_m": big_r, "radius_m": r, "lag_rad": phi,
            "error_m": math.sqrt(big_r * big_r + r * r - 2.0 * big_r * r * math.cos(phi))}


def trace_effort(trace):
    """(E1) over a :func:`.tight_paths.clipped_trace`'s commands from its second sample on, m^2/s^3 (the change from
    the first sample, the initial wheel speeds, left out)."""
    dt = trace["time"][1] - trace["time"][0]
    return float((np.sum(np.diff(trace["v_L"][1:]) ** 2) + np.sum(np.diff(trace["v_R"][1:]) ** 2)) / dt)


def clamped_lap(path, time_scale, gains, b, v_max, settle_time, h, dt=0.01, stop_time=None, window=1.0):
    """The integral controller's lap with its wheel states clamped at v_max (module docstring: K1, K3).

    Parameters
    ----------
    path : str or trajectory
    time_scale : float
    gains : dict
        ``omega_n``, ``zeta``, ``tau``, ``k_p``, ``b`` (the FMU's parameters).
    b, v_max : float
        Wheel base (m) and wheel limit (m/s).
    settle_time : float
        Start of the settled window, s.
    h : float
        The runs' communication step (for the start's effort, K3), s.
    dt : float
        About the model's step (made to divide the lap), s.
    stop_time : float, optional
        Default: a lap.
    window : float
        The start's part of the effort is (K3); the model's samples from ``window`` on give the rest.

    Returns
    -------
    dict
        ``settled_max_error_m``, ``settled_rms_error_m``, ``settled_mean_speed_m_s`` (t >= ``settle_time``);
        ``turned_fraction`` (the robot's turning over the path's); ``end_lag_rad`` (|e_theta| at the end);
        ``final_error_m``; ``excess_m_s`` Delta; ``start_effort_m2_s3`` (K3), ``continuous_start_effort_m2_s3``,
        ``rest_effort_m2_s3`` and ``effort_m2_s3`` (the first plus the rest); ``outer_clamped`` (the outer
        wheel state at v_max at every sample after the first).
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    steps = max(1, int(round(stop / dt)))
    trace = clipped_trace(trajectory, time_scale, "integral", gains, b, v_max, dt=stop / steps, stop_time=stop)
    numbers = lap_numbers(trace, v_max, settle_time, 0.01)
    e_theta = trace["e_theta"]
    if np.max(np.abs(e_theta)) >= 0.5 * math.pi:
        raise ValueError(f"heading error {np.max(np.abs(e_theta))!r} rad: the lap's turning cannot be read from it")
    path_turned = path_turn(trajectory, time_scale, 0.0, stop, n=2 * steps)
    settled = trace["time"] >= settle_time - 1e-9
    omega_r = reference(trajectory, 0.0)[1]
    outer = trace["v_L"] if omega_r < 0 else trace["v_R"]
    later = trace["time"] >= window - 1e-9
    rest = trace_effort({k: trace[k][later] for k in ("time", "v_L", "v_R")}) if later.sum() > 2 else 0.0
    excess = clamp_excess(trajectory, time_scale, b, v_max)
    start = clamped_start_effort(gains["omega_n"], gains["zeta"], gains["tau"], h, excess)
    return {"settled_max_error_m": numbers["settled_max_error_m"],
            "settled_rms_error_m": numbers["settled_rms_error_m"],
            "settled_mean_speed_m_s": float(np.mean(0.5 * (trace["v_L"][settled] + trace["v_R"][settled]))),
            "turned_fraction": float((path_turned - (e_theta[-1] - e_theta[0])) / path_turned),
            "end_lag_rad": float(abs(e_theta[-1])), "final_error_m": float(trace["error"][-1]),
            "excess_m_s": excess, "start_effort_m2_s3": start,
            "continuous_start_effort_m2_s3": continuous_start_effort(gains["omega_n"], gains["zeta"], gains["tau"],
                                                                     excess),
            "rest_effort_m2_s3": rest, "effort_m2_s3": start + rest,
            "outer_clamped": bool(np.all(outer[1:] == v_max))}


def reduced_lap(path, time_scale, b, v_max, k_p, settle_time, stop_time=None, dt=0.01):
    """Eq. (K1) alone: the robot moving along its guidance at v_max - b |theta_des'| / 2 (no steering or speed
    loop), solved by LSODA (rtol 1e-10) and sampled every ``dt`` (made to divide the lap).

    Returns
    -------
    dict
        ``settled_max_error_m``, ``settled_rms_error_m`` (t >= ``settle_time``), ``final_error_m``.
    """
    from scipy.integrate import solve_ivp

    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    steps = max(1, int(round(stop / dt)))

    def rhs(t, p):
        x_d, y_d, xd, yd, xdd, ydd = trajectory.evaluate(t)
        cx, cy = xd + k_p * (x_d - p[0]), yd + k_p * (y_d - p[1])
        c2 = cx * cx + cy * cy
        turn = (cx * (ydd + k_p * yd) - cy * (xdd + k_p * xd)) / c2
        v = v_max - 0.5 * b * abs(turn)
        c = math.sqrt(c2)
        return [v * cx / c, v * cy / c]

    x0, y0 = trajectory.evaluate(0.0)[:2]
    t = np.linspace(0.0, stop, steps + 1)
    sol = solve_ivp(rhs, (0.0, stop), [x0, y0], method="LSODA", rtol=1e-10, atol=1e-12, t_eval=t, max_step=0.05)
    if not sol.success:
        raise RuntimeError(f"the reduced lap (K1) did not solve: {sol.message}")
    ref = np.array([trajectory.evaluate(x)[:2] for x in t])
    e = np.hypot(sol.y[0] - ref[:, 0], sol.y[1] - ref[:, 1])
    settled = t >= settle_time - 1e-9
    return {"settled_max_error_m": float(e[settled].max()), "settled_rms_error_m": float(np.sqrt(np.mean(e[settled] ** 2))),
            "final_error_m": float(e[-1])}
