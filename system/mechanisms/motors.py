"""The holds as a disturbance: why faster gains cut three laws' error on the motors, and not the integral law's
(scenario dynamic).

On RoverPlantDynamic each track follows its command through its PI speed loop, T_m(s) (``rover_cosim.rover5``),
and where the path reverses a track (paths II and III, 4 times a lap) static friction holds it at rest: for
R2's stick time tau (``rover_cosim.rover5.stick_time``) the track stays at 0 while its demand ramps through zero
at the rate a.  To the controller that is a disturbance on the track's speed::

    delta_j(t) = -a (t - t_c)    for t_c <= t < t_c + tau, else 0                         (M1)

i.e. on the robot's speed and turn rate d_v = delta_j / 2, d_omega = -/+ delta_j / b (left/right track).  The
settled error is each law's response to (M1) and to the tracks' lag T_m behind the commands (alone, without the
pulses: ``friction=False``, :func:`motor_speedup`'s ``lag_only_m``; on path II a few per cent of sliding mode's
error, a quarter to a third of PID's and Kanayama's, half of the integral controller's).  Written as the laws'
continuous error equations (robot frame, as in :mod:`.hold_delay`), with the tracks in them in their two modes::

    e_x' = omega e_y - v + v_r cos e_theta,  e_y' = -omega e_x + v_r sin e_theta,  e_theta' = omega_r - omega
    v = T_straight(s) v_c + d_v,             omega = T_turn(s) omega_c + d_omega                 (M2)

(v_c, omega_c) the law's command (:func:`.laws.law_command`), T_straight, T_turn the speed loop's closed-loop
response for both tracks alike and opposite (``rover_models.dynamics.speed_loop_response``) as state-space
systems started in their steady state at the path's first speeds.  :func:`motor_error` solves (M2) over a lap
and returns the settled RMS error, as the benchmark measures it.

Why every pole alpha times faster cuts the error by about alpha^k
-----------------------------------------------------------------
Linearised on a straight path at v_r and with T_m = 1, each law's disturbance-to-error transfer functions are,
with the gains scaled as ``rover_cosim.rover5.retuned_gains`` scales them (every pole times alpha)::

    Kanayama  e_x = -d_v / (s + alpha K_x)                                       G_alpha(s) = alpha^-1 G_1(s/alpha)
              e_y = -v_r d_omega / (s^2 + alpha v_r K_theta s + alpha^2 v_r^2 K_y)              alpha^-2 G_1(s/alpha)
    PID       e_x = -s d_v / (s^2 + alpha Kp_x s + alpha^2 Ki_x)                               alpha^-1 G_1(s/alpha)
              e_y = -v_r s d_omega / (s^3 + alpha v_r Kd_y s^2 + alpha^2 v_r^2 Kp_y s + alpha^3 v_r^3 Ki_y)
                                                                                                alpha^-2 G_1(s/alpha)
    sliding   (boundary layers kept, inside them; a = lambda_x + k_x/phi_x, c = lambda_x k_x/phi_x, and the
              same with theta; sigma = e_theta + atan(k_y e_y))
              e_x = -s d_v / (s^2 + alpha a_x s + alpha^2 c_x)                                 alpha^-1 G_1(s/alpha)
              sigma = -s d_omega / (s^2 + alpha a_theta s + alpha^2 c_theta),
              e_y = v_r sigma / (s + alpha v_r k_y)                                            alpha^-2 G_1(s/alpha)

So G_alpha(s) = alpha^-k G_1(s/alpha) with k = 1 along the track and 2 across it.  A disturbance much slower than
the loop is cut by alpha^-k where G_1(0) != 0 (Kanayama), by alpha^-(k+1) where the law's integral action makes
G_1(0) = 0 (the PID, sliding mode: s in the numerator); one much faster (an impulse to the loop) leaves a response alpha^(1-k) as large that
lasts 1/alpha as long, its RMS over a fixed window cut by alpha^(1/2-k).  The hold (M1) lasts tau = 0.49 s,
between the two regimes for the published poles (about 1 to 10 rad/s at the paths' speeds), so the reduction is
computed, not a power: :func:`motor_speedup` solves (M2) with the published and the retuned gains and returns
their ratio and the effective exponent k = -ln(ratio) / ln(alpha).

Why the integral controller's does not change
----------------------------------------------
Its position error is corrected by the guidance's velocity field c = p_d' + k_p (p_d - p) (eq. of
``rover_models.control_law.guidance_tracking``), which the inner loops turn into the robot's velocity: the
steering loop (omega_n) sets the heading to the direction of c, the speed loop (tau) its length.  With the inner
loops fast (omega_n, 1/tau much larger than k_p)::

    e' = -k_p e + (d_v, d_omega terms of M1)                                                    (M3)

whose only rate is k_p = 1 1/s: omega_n, 100 rad/s or the retuned 40.7, does not appear, and the error the holds
leave decays at k_p whatever omega_n is (the steering loop's own error, of order k_p / omega_n of it, aside).
:func:`motor_error` with ``law="integral"`` solves the whole law (``rover_models.control_law.controller_rates``,
world frame) with (M1) and T_m, so the ratio it predicts for omega_n -> omega* is computed too, as is the one for
a doubled k_p, which (M3) says does change it.
"""
import math

import numpy as np

from .laws import law_command, reference, trajectory_of


#: The ODE solver's longest step, s (the pulses' edges are integrated to exactly).
MAX_STEP = 0.02


def track_modes(p):
    """((A, B, C, D) straight, (A, B, C, D) turning): the tracks' PI speed loop T_m as state-space systems.

    T_m = N_T / D_T, N_T = g (K_p s + K_i), D_T = s den_G(s) + N_T, g = r eta N k_m,
    den_G = (L s + R)(J s + c_v) + eta N^2 k_m^2, J = eta N^2 J_m + m r^2 / 2 (straight) or
    + 2 J r^2 / (chi b)^2 (turning): ``rover_models.dynamics.speed_loop_response`` as a rational function.
    """
    from scipy import signal

    out = []
    J_d = p["eta"] * p["N"] ** 2 * p["J_m"]
    for share in (p["m"] * p["r"] ** 2 / 2.0, 2.0 * p["J"] * p["r"] ** 2 / (p["chi"] * p["b"]) ** 2):
        J = J_d + share
        den_G = np.array([p["L"] * J, p["L"] * p["c_v"] + p["R"] * J,
                          p["R"] * p["c_v"] + p["eta"] * p["N"] ** 2 * p["k_m"] ** 2])
        N_T = p["r"] * p["eta"] * p["N"] * p["k_m"] * np.array([p["K_p"], p["K_i"]])
        out.append(signal.tf2ss(N_T, np.polyadd(np.polymul([1.0, 0.0], den_G), N_T)))
    return tuple(out)


def hold_pulses(trajectory, p):
    """[(t_c s, side "L"/"R", a m/s^2, tau s)]: where the path reverses a track, and R2's hold there (M1)."""
    from ..rover5 import stick_time, track_reversals

    return [(t, side, a, stick_time(p, a)) for t, side, a in track_reversals(trajectory, p["b"])]


def _disturbance(pulses, t, b):
    """(d_v, d_omega) of (M1) at t."""
    d_L = d_R = 0.0
    for t_c, side, a, tau in pulses:
        if t_c <= t < t_c + tau:
            if side == "L":
                d_L -= a * (t - t_c)
            else:
                d_R -= a * (t - t_c)
    return 0.5 * (d_L + d_R), (d_R - d_L) / b


def motor_error(path, time_scale, law, gains, p, settle_time, friction=True, stop_time=None, step=1e-3):
    """(settled RMS error m, max error m) of ``law`` on the motors, from (M2) with the holds (M1).

    Parameters
    ----------
    path, time_scale
        The path (a name or a trajectory) and its time scale.
    law : str
        "kanayama", "pid", "sliding_mode" (:func:`.laws.law_command`) or "integral" (the paper's law, tracking
        guidance, ``rover_models.control_law.controller_rates``).
    gains : dict
        The law's FMU parameters (for "integral": omega_n, zeta, tau, k_p, b).
    p : dict
        The plant's parameters (``rover_models.dynamics.DEFAULTS``).
    settle_time : float
        The RMS is over the samples t_j = j ``step`` >= settle_time up to ``stop_time`` (default: a lap).
    friction : bool
        False: no holds, the tracks' lag T_m alone.

    Returns
    -------
    (float, float) or None
        None when the lap ends before ``settle_time``.
    """
    from scipy.integrate import solve_ivp

    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    (A1, B1, C1, D1), (A2, B2, C2, D2) = track_modes(p)
    n1, n2 = A1.shape[0], A2.shape[0]
    b = p["b"]
    pulses = hold_pulses(trajectory, p) if friction else []
    v0, w0 = reference(trajectory, 0.0)
    start = [-np.linalg.solve(A1, B1[:, 0]) * v0, -np.linalg.solve(A2, B2[:, 0]) * w0]
    lo = 5

    # plain floats: the right-hand side is called some 10^5 times a lap
    A1, A2 = A1.tolist(), A2.tolist()
    B1, B2, C1, C2 = B1[:, 0].tolist(), B2[:, 0].tolist(), C1[0].tolist(), C2[0].tolist()
    D1, D2 = float(D1[0, 0]), float(D2[0, 0])

    def flow(A, B, z, u):
        return [sum(a * x for a, x in zip(row, z)) + b_ * u for row, b_ in zip(A, B)]

    def tracks(z1, z2, v_c, w_c, t):
        d_v, d_w = _disturbance(pulses, t, b)
        return (sum(c * x for c, x in zip(C1, z1)) + D1 * v_c + d_v,
                sum(c * x for c, x in zip(C2, z2)) + D2 * w_c + d_w)

    if law == "integral":
        from rover_models import control_law

        x0, y0, th0 = trajectory.pose(0.0)
        v_L0, v_R0 = v0 - 0.5 * b * w0, v0 + 0.5 * b * w0

        def rhs(t, s):
            x, y, th, z4, z5 = s[:5]
            z1, z2 = s[lo:lo + n1], s[lo + n1:lo + n1 + n2]
            x_d, y_d, xd, yd, xdd, ydd = trajectory.evaluate(t)
            u1, u2, _, _ = control_law.controller_rates(
                z4, z5, x, y, th, x_d, y_d, xd, yd, xdd, ydd, control_law.GUIDANCE_TRACKING, control_law.LAW_CORRECTED,
                gains["omega_n"], gains["zeta"], gains["tau"], 0.0, gains["k_p"], gains["b"], p["v_max"])
            v_c, w_c = 0.5 * (z4 + z5), (z4 - z5) / b
            v, w = tracks(z1, z2, v_c, w_c, t)
            return [v * math.cos(th), v * math.sin(th), w, u1, u2, *flow(A1, B1, z1, v_c),
                    *flow(A2, B2, z2, w_c)]

        first = [x0, y0, th0, v_R0, v_L0]
    else:
        def rhs(t, s):
            e_x, e_y, e_t, i_1, i_2 = s[:5]
            z1, z2 = s[lo:lo + n1], s[lo + n1:lo + n1 + n2]
            v_r, w_r = reference(trajectory, t)
            v_c, w_c, d_1, d_2 = law_command(law, gains, e_x, e_y, e_t, i_1, i_2, v_r, w_r)
            v, w = tracks(z1, z2, v_c, w_c, t)
            return [w * e_y - v + v_r * math.cos(e_t), -w * e_x + v_r * math.sin(e_t), w_r - w, d_1, d_2,
                    *flow(A1, B1, z1, v_c), *flow(A2, B2, z2, w_c)]

        first = [0.0] * 5
    samples = np.arange(0, round(stop / step) + 1) * step
    # the pulses' edges are breaks in the right-hand side: integrate piecewise between them
    edges = sorted({0.0, samples[-1], *(e for t_c, _, _, tau in pulses for e in (t_c, t_c + tau)
                                        if 0.0 < e < samples[-1])})
    state = np.concatenate([first, *start])
    rows = []
    for k, (a, z) in enumerate(zip(edges, edges[1:])):
        last = k == len(edges) - 2
        inside = samples[(samples >= a) & ((samples <= z) if last else (samples < z))]
        t_eval = inside if inside.size and inside[-1] == z else np.append(inside, z)
        sol = solve_ivp(rhs, (a, z), state, method="LSODA", max_step=MAX_STEP, rtol=1e-8, atol=1e-12, t_eval=t_eval)
        if not sol.success:
            raise RuntimeError(f"path {path}, {law}: the error equations did not solve: {sol.message}")
        rows.append(sol.y[:, :inside.size])
        state = sol.y[:, -1]
    y = np.concatenate(rows, axis=1)
    if law == "integral":
        ref = np.array([trajectory.pose(t)[:2] for t in samples])
        e = np.hypot(y[0] - ref[:, 0], y[1] - ref[:, 1])
    else:
        e = np.hypot(y[0], y[1])
    keep = samples >= settle_time - 1e-9
    if not keep.any():
        return None
    return float(np.sqrt(np.mean(e[keep] ** 2))), float(e.max())


def motor_speedup(path, time_scale, law, published, retuned, p, settle_time, alpha=None):
    """What (M2) predicts for the retuned gains against the published ones on the motors.

    Returns
    -------
    dict
        {"published_m", "retuned_m": settled RMS errors, "ratio": retuned / published, "alpha",
        "exponent": -ln(ratio) / ln(alpha) (None without alpha or when alpha is 1), "lag_only_m", "lag_only_max_m": the
        published gains' settled RMS and largest error over the lap without the holds (the tracks' lag alone)}; None when the lap ends before settle_time.
    """
    pub = motor_error(path, time_scale, law, published, p, settle_time)
    ret = motor_error(path, time_scale, law, retuned, p, settle_time)
    lag = motor_error(path, time_scale, law, published, p, settle_time, friction=False)
    if pub is None or ret is None or not pub[0]:
        return None
    ratio = ret[0] / pub[0]
    k = -math.log(ratio) / math.log(alpha) if alpha and alpha != 1.0 and ratio > 0 else None
    return {"published_m": pub[0], "retuned_m": ret[0], "ratio": ratio, "alpha": alpha, "exponent": k,
            "lag_only_m": lag[0], "lag_only_max_m": lag[1]}
