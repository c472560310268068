"""Why the benchmark's numbers are what they are: each mechanism as a prediction from the parameters.

The benchmark (:mod:`rover_cosim.benchmark`) measures; this module predicts,
from the laws' equations and the scenario's parameters, the numbers a
mechanism implies, so that BENCHMARK.md can set one beside the other and
tests/test_mechanisms.py can check that they agree.  Nothing here runs an
FMU: the predictions are closed forms, a discrete Lyapunov equation, or the
continuous-time error equations solved by an ODE solver.

Notation as in ``rover_models``: robot-frame errors e_x (along-track), e_y
(cross-track), e_theta = wrap(theta_r - theta); the path's speed v_r and turn
rate omega_r; h the communication step; b the wheel base.

The mechanisms
--------------
1. **The integral controller's discrete steering loop** (:func:`steering_roots`,
   :func:`max_stable_step`; scenario h20).  The FMU advances the wheel states
   by one explicit step per communication step, and the plant then turns the
   robot exactly with the new wheel speeds held.  Linearised about the path,
   with delta = theta - theta_des, W = (turn rate - theta_des')/omega_n and
   a = omega_n h (eq. 17: b theta'' = u1 - u2 = 2 diff)::

       W_{k+1}     = (1 - 2 zeta a) W_k - a delta_k + a eps_k
       delta_{k+1} = delta_k + a W_{k+1}

   where eps is the noise in the heading error the controller sees.  The
   matrix M = [[1 - a^2, a (1 - 2 zeta a)], [-a, 1 - 2 zeta a]] has trace
   2 - a^2 - 2 zeta a and determinant 1 - 2 zeta a.  Jury's conditions for a
   2x2 map, |det| < 1 and 1 -/+ trace + det > 0, give 0 < a < 1/zeta and
   a^2 + 4 zeta a - 4 < 0, the tighter of which (for zeta > 0) is::

       omega_n h < 2 (sqrt(1 + zeta^2) - zeta)        (1.041 at zeta = 0.7)

   Beyond it a real root leaves the unit circle through -1: the heading error
   changes sign at every step and grows by |lambda| per step.

2. **Pose noise through the integral controller** (:func:`heading_noise`,
   :func:`wheel_jitter`; scenario noise).  The loop above, driven by white
   noise eps of variance sigma_eps^2 per step, has a stationary covariance P
   with P = M P M' + g g' sigma_eps^2, g = (a^2, a).  The wheel commands'
   difference (v_R - v_L)/2 = b omega/2 then has the standard deviation
   (b/2) omega_n sqrt(P_WW); as h -> 0 this tends to
   (b/2) sigma_eps sqrt(h omega_n^3 / (4 zeta)), the continuous loop's
   response to white noise of spectral density sigma_eps^2 h.  The noise the
   steering loop sees is the heading's own, sigma_theta, plus the guidance's:
   theta_des = atan2(c), c = p_d' + k_p (p_d - p), turns by k_p n_perp/|c|
   for a position noise n_perp across c, so
   sigma_eps^2 = sigma_theta^2 + (k_p sigma_xy / |c|)^2, |c| ~ v_r on the path.

3. **The sample-and-hold** (:func:`hold_delay_error`; scenario nominal).  A
   command computed at t_k and held over [t_k, t_k + h) differs from the one
   the continuous law would give at t by about -(t - t_k) du/dt, on average
   -(h/2) du/dt: to first order in h, holding delays the command by h/2.  On
   the path (all errors 0) the command is the feed-forward (v_r, omega_r), so
   the held loop is the continuous one with the disturbance
   -(h/2) (v_r', omega_r') added to (v, omega).  That disturbance is zero on a
   circle run at constant speed (path I) and the errors are round-off; on II
   and III each law's error is its response to it, which solving the
   continuous error equations with it predicts.

4. **A pose bias** (:func:`bias_error`; scenario bias).  With the measured
   pose p_m = p + b_p, theta_m = theta + b_theta, the robot runs along the path
   at its own heading theta_r when, in the measured frame, e_theta = -b_theta
   and each law's remaining terms balance.  Quasi-statically (the path's
   rates slow against the loops):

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

5. **A wheel limit below the path's need** (:func:`turn_limited_speed`;
   scenario tight).  With the outer wheel at v_max, keeping the path's turn
   rate omega_r leaves the speed v = v_max - b |omega_r| / 2.

6. **A start off the path** (:func:`decay_time`; scenario offset).  When the
   inner loops follow it, the integral controller's guidance makes the robot's
   velocity c = p_d' + k_p (p_d - p), so (p_d - p)' = -k_p (p_d - p): the error
   decays as exp(-k_p t), from r1 to r2 in ln(r1/r2)/k_p.

7. **A wheel the controller does not know is slow** (:func:`mismatch_error`;
   scenario mismatch).  The integral controller's integrators are its own
   wheel-speed states z4 = v_R, z5 = v_L (eq. 12); its speed loop drives their
   mean to v_des, not the robot's measured speed, and nothing integrates the
   position error.  To move a plant with wheel gains k_L, k_R and wheel base
   b_p along the path at (v_r, omega_r) the states must be
   z4 = (v_r + b_p omega_r/2)/k_R, z5 = (v_r - b_p omega_r/2)/k_L, whose mean
   exceeds v_r by dv.  Only the guidance's proportional term supplies it:
   |c| = v_r + k_p e, and in steady state the speed loop leaves
   v_des - v = -tau v_des' with v_des' = -k_p dv (c' uses the controller's own v),
   so e = (1 + tau k_p) dv / k_p along the track.

8. **The sliding mode's earlier anti-windup** (:func:`sliding_mode_stuck_error`;
   scenario noise, ``anti_windup = 1``).  When the switching terms are stuck at
   sat = sign_x, sign_theta (s outside its boundary layer), the errors settle
   where lambda balances k: e_x = -sign_x k_x / lambda_x and
   sigma_theta = -sign_theta k_theta / lambda_theta.

9. **A pose held while the reference moves on** (:func:`held_pose_ramp`,
   :func:`held_pose_limit_share`, :func:`held_pose_saturation`; scenario
   odometry).  The odometry samples the pose every T_s = N h and holds it;
   the controller steps every h against a reference that moves on.  With the
   robot on the path at the sample, the errors the law sees over the hold
   grow as the reference leaves the held pose: in the held frame
   e_x = v_r tau, e_theta = omega_r tau (e_y is second order in tau), so
   each wheel command ramps at::

       S_L,R = dv/dtau -/+ (b/2) domega/dtau,   d/dtau = v_r d/de_x + omega_r d/de_theta

   (the law's proportional gains at zero error: Kanayama's K_x and v_r K_theta,
   the PID's Kp_x and v_r Kd_y, the sliding mode's lambda_x + k_x/phi_x and
   lambda_theta + k_theta/phi_theta + k_y v_r inside its layers; the
   integrators add only O(tau^2)), and falls back by S T_s at the next
   sample.  A robot that stays on the path averages the path's wheel speed n
   on each wheel; a command beyond v_max is clipped, so the loop (its
   integrators, or a steady error) raises the ramp's centre m until the
   clipped mean is n again.  The encoder counts dither where each hold's ramp
   starts (one count, 0.565 mm, is 2.4 of the reference's 0.234 mm steps on
   path I), so over many holds a command is spread evenly over the band
   [m - A, m + A], A = |S| T_s / 2.  With the headroom H = v_max - n and the
   excess x = m + A - v_max, E[min(u, v_max)] = m - x^2/(4A) = n gives
   x = 2A - 2 sqrt(A H), and the share of steps at the limit::

       f = x / (2A) = 1 - sqrt(H / A)       (A > H; else 0)

   Without the dither (finer counts) the command takes the N levels
   m + S h (i - (N - 1)/2) and the share is a whole number of steps of the N
   (:func:`held_pose_limit_levels`).  Two wheels ramping the same way reach
   the limit in the same (last) steps of a hold, so the lap's share is, at
   each instant, the larger of the two wheels' shares, averaged over the lap
   (quasi-statically: the loops settle fast against the path's changes).  On
   RoverPlantDynamic the share is higher: while the battery's voltage limits a
   track's PI driver, its back-calculation anti-windup keeps the driver's
   integrator from making up the loss, the track runs below its clipped
   command's mean, and the loop raises the ramp further (with the limit out of
   reach, or no anti-windup, the share is this one: tests/test_mechanisms.py).
"""
import math

import numpy as np

from rover_models.kinematics import WHEEL_BASE
from rover_models.trajectories import Trajectory

#: The laws :func:`hold_delay_error` and :func:`bias_error` know.
LAWS = ("kanayama", "pid", "sliding_mode", "integral")


# -- 1. the integral controller's discrete steering loop ------------------------------------------


def steering_matrix(omega_n, zeta, h):
    """(M, g) of the linearised discrete steering loop, state (delta, W/omega_n), input the heading noise."""
    a = omega_n * h
    m = np.array([[1.0 - a * a, a * (1.0 - 2.0 * zeta * a)], [-a, 1.0 - 2.0 * zeta * a]])
    return m, np.array([a * a, a])


def steering_roots(omega_n, zeta, h):
    """The two roots of the discrete steering loop (per step), largest modulus first."""
    roots = np.linalg.eigvals(steering_matrix(omega_n, zeta, h)[0])
    return sorted(roots, key=lambda r: -abs(r))


def stable_omega_n_h(zeta):
    """The largest omega_n h for which the discrete steering loop is stable: 2 (sqrt(1 + zeta^2) - zeta)."""
    return 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta)


def max_stable_step(omega_n, zeta):
    """The largest stable communication step h, s: :func:`stable_omega_n_h` / omega_n."""
    return stable_omega_n_h(zeta) / omega_n


# -- 2. pose noise through the integral controller ----------------------------------------------------


def heading_noise(sigma_theta, sigma_xy, k_p, speed):
    """Standard deviation of the heading error the steering loop sees, rad: sqrt(sigma_theta^2 + (k_p sigma_xy/|c|)^2)."""
    return math.hypot(sigma_theta, k_p * sigma_xy / speed)


def wheel_jitter(omega_n, zeta, h, b, sigma):
    """Standard deviation of (v_R - v_L)/2, m/s, when the steering loop sees white heading noise ``sigma`` (rad).

    Solves the discrete Lyapunov equation P = M P M' + g g' sigma^2 (the
    module docstring, mechanism 2); raises ValueError for an unstable loop.
    """
    m, g = steering_matrix(omega_n, zeta, h)
    if max(abs(r) for r in np.linalg.eigvals(m)) >= 1.0:
        raise ValueError(f"omega_n h = {omega_n * h!r} is beyond the stable {stable_omega_n_h(zeta)!r}: no "
                         f"stationary jitter")
    q = np.outer(g, g) * sigma * sigma
    p = np.linalg.solve(np.eye(4) - np.kron(m, m), q.reshape(4)).reshape(2, 2)
    return 0.5 * b * omega_n * math.sqrt(p[1, 1])


def wheel_jitter_continuous(omega_n, zeta, h, b, sigma):
    """The h -> 0 limit of :func:`wheel_jitter`: (b/2) sigma sqrt(h omega_n^3 / (4 zeta))."""
    return 0.5 * b * sigma * math.sqrt(h * omega_n ** 3 / (4.0 * zeta))


# -- 3. the sample-and-hold ----------------------------------------------------------------------------


def _reference(trajectory, t):
    _, _, xd, yd, xdd, ydd = trajectory.evaluate(t)
    v2 = xd * xd + yd * yd
    return math.sqrt(v2), (xd * ydd - yd * xdd) / v2


def _reference_rates(trajectory, t, dt=1e-4):
    """(v_r', omega_r') by a central difference (the path's own rates are smooth)."""
    (v1, w1), (v0, w0) = _reference(trajectory, t + dt), _reference(trajectory, t - dt)
    return (v1 - v0) / (2 * dt), (w1 - w0) / (2 * dt)


def _law_command(law, gains, e_x, e_y, e_theta, i_1, i_2, v_r, omega_r):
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


def _trajectory(path, time_scale):
    """The trajectory to integrate: ``path`` itself when it is one (a case's, a table's), else path I, II or III."""
    if hasattr(path, "body_velocity"):
        return path
    return Trajectory(path, time_scale)


def hold_delay_error(path, time_scale, law, gains, h, settle_time, stop_time=None):
    """The settled RMS error the sample-and-hold causes, m: the continuous loop with the feed-forward h/2 late.

    Integrates the exact error kinematics in the robot frame (for the robot's
    v, omega)::

        e_x' = omega e_y - v + v_r cos e_theta
        e_y' = -omega e_x + v_r sin e_theta
        e_theta' = omega_r - omega

    from e = 0, with the law's (v, omega) plus -(h/2) (v_r', omega_r') (the
    module docstring, mechanism 3), and returns the RMS of |(e_x, e_y)| over
    the samples t_j = j h >= ``settle_time`` up to ``stop_time`` (default: a
    lap; None when the run ends before ``settle_time``).  ``gains`` are the FMU
    parameters of the law (names as in the FMUs).
    """
    from scipy.integrate import solve_ivp

    trajectory = _trajectory(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time

    def rhs(t, state):
        e_x, e_y, e_theta, i_1, i_2 = state
        v_r, omega_r = _reference(trajectory, t)
        dv, dw = _reference_rates(trajectory, t)
        v, omega, d_1, d_2 = _law_command(law, gains, e_x, e_y, e_theta, i_1, i_2, v_r, omega_r)
        v -= 0.5 * h * dv
        omega -= 0.5 * h * dw
        return [omega * e_y - v + v_r * math.cos(e_theta), -omega * e_x + v_r * math.sin(e_theta), omega_r - omega,
                d_1, d_2]

    first = math.ceil(settle_time / h - 1e-9)
    samples = np.arange(first, round(stop / h) + 1) * h
    if not samples.size:
        return None
    sol = solve_ivp(rhs, (0.0, samples[-1]), [0.0] * 5, method="LSODA", max_step=0.01, rtol=1e-9, atol=1e-15,
                    t_eval=samples)
    if not sol.success:
        raise RuntimeError(f"path {path}, {law}: the error equations did not solve: {sol.message}")
    return float(np.sqrt(np.mean(sol.y[0] ** 2 + sol.y[1] ** 2)))


# -- 4. a pose bias ------------------------------------------------------------------------------------


def bias_offset(law, gains, v_r, omega_r, theta_r, bias_theta):
    """p_d - p_m in the world frame, m: where each law keeps the *measured* pose (module docstring, mechanism 4)."""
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
    trajectory = _trajectory(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    total, count = 0.0, 0
    for j in range(math.ceil(settle_time / h - 1e-9), round(stop / h) + 1):
        _, _, xd, yd, xdd, ydd = trajectory.evaluate(j * h)
        v2 = xd * xd + yd * yd
        dx, dy = bias_offset(law, gains, math.sqrt(v2), (xd * ydd - yd * xdd) / v2, math.atan2(yd, xd), bias_theta)
        total += (dx + bias_x) ** 2 + (dy + bias_y) ** 2
        count += 1
    return math.sqrt(total / count) if count else None


# -- 5., 6. wheel limits and offsets --------------------------------------------------------------------


def turn_limited_speed(v_max, b, omega_r):
    """The fastest speed that keeps the turn rate omega_r with the outer wheel at v_max: v_max - b |omega_r| / 2."""
    return v_max - 0.5 * b * abs(omega_r)


def decay_time(k_p, ratio):
    """Time for an error decaying as exp(-k_p t) to fall by ``ratio``: ln(ratio) / k_p, s."""
    return math.log(ratio) / k_p


# -- 7. an unknown wheel mismatch -----------------------------------------------------------------------


def mismatch_error(path, time_scale, k_p, tau, k_L, k_R, b_plant, settle_time, h, stop_time=None):
    """The integral controller's settled RMS error, m, with wheel gains k_L, k_R and wheel base b_plant it does not
    know: (1 + tau k_p) dv / k_p along the path, quasi-statically (module docstring, mechanism 7); None when the
    run ends before ``settle_time``."""
    trajectory = _trajectory(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    total, count = 0.0, 0
    for j in range(math.ceil(settle_time / h - 1e-9), round(stop / h) + 1):
        v_r, omega_r = trajectory.body_velocity(j * h)
        z4, z5 = (v_r + 0.5 * b_plant * omega_r) / k_R, (v_r - 0.5 * b_plant * omega_r) / k_L
        e = (1.0 + tau * k_p) * (0.5 * (z4 + z5) - v_r) / k_p
        total += e * e
        count += 1
    return math.sqrt(total / count) if count else None


# -- 8. the sliding mode stuck outside its boundary layers ----------------------------------------------


def sliding_mode_stuck_error(v_r, omega_r, lambda_x, k_x, lambda_theta, k_theta, k_y, sign_x=-1.0, sign_theta=1.0):
    """|(e_x, e_y)|, m, where the sliding mode settles with sat(s_x/phi_x) = sign_x, sat(s_theta/phi_theta) = sign_theta

    (module docstring, mechanism 8).

    On a circle (constant v_r, omega_r), all errors constant: the along-track
    surface gives lambda_x e_x + k_x sign_x = 0; e_theta' = 0 gives
    omega = omega_r; e_y' = 0 gives sin e_theta = omega_r e_x / v_r; and the
    heading surface sigma_theta = e_theta + atan(k_y e_y) = -sign_theta k_theta/lambda_theta.
    """
    e_x = -sign_x * k_x / lambda_x
    e_theta = math.asin(omega_r * e_x / v_r)
    e_y = math.tan(-sign_theta * k_theta / lambda_theta - e_theta) / k_y
    return math.hypot(e_x, e_y)


def circle_rates(path, time_scale, b=WHEEL_BASE):
    """(v_r, omega_r, peak wheel demand) at the path's first instant (constant on path I, a circle)."""
    trajectory = _trajectory(path, time_scale)
    v_r, omega_r = trajectory.body_velocity(0.0)
    return v_r, omega_r, v_r + 0.5 * b * abs(omega_r)


# -- 9. a pose held while the reference moves on (odometry) ---------------------------------------------


def held_pose_ramp(law, gains, v_r, omega_r, b):
    """(S_L, S_R): the wheel commands' rate of change, m/s^2, while the pose the law sees is held on the path.

    Module docstring, mechanism 9: the directional derivative of the law's
    wheel commands v -/+ b omega / 2 at zero error (integrators at zero),
    along the errors' growth (e_x, e_y, e_theta)' = (v_r, 0, omega_r) as the
    reference leaves the held pose; by central differences of the law's
    continuous form (the FMUs' equations).

    Parameters
    ----------
    law : {"kanayama", "pid", "sliding_mode"}
    gains : dict
        The law's FMU parameters (names as in the FMUs).
    v_r, omega_r : float
        The path's speed (m/s) and turn rate (rad/s).
    b : float
        The wheel base the controller turns omega into wheel speeds with, m.
    """
    eps = 1e-7

    def wheels(tau):
        v, omega, _, _ = _law_command(law, gains, v_r * tau, 0.0, omega_r * tau, 0.0, 0.0, v_r, omega_r)
        return v - 0.5 * b * omega, v + 0.5 * b * omega

    (l1, r1), (l0, r0) = wheels(eps), wheels(-eps)
    return (l1 - l0) / (2 * eps), (r1 - r0) / (2 * eps)


def held_pose_limit_share(slope, T_s, headroom):
    """The share of steps a wheel command is at the limit: 1 - sqrt(H / A), A = |S| T_s / 2 (0 when A <= H).

    Module docstring, mechanism 9: the command spread evenly over the band
    [m - A, m + A] by the counts' dither, its centre m raised until the
    clipped mean is the path's wheel speed.  ``headroom`` H = v_max - n > 0, m/s.
    """
    half = 0.5 * abs(slope) * T_s
    return 0.0 if half <= headroom else 1.0 - math.sqrt(headroom / half)


def held_pose_limit_levels(slope, h, T_s, headroom):
    """Without the dither: the share of the N = T_s/h levels m + |S| h (i - (N - 1)/2) at or beyond the limit.

    The n top levels are at the limit when, with the centre m that makes the
    clipped mean the path's wheel speed, level N - n reaches v_max and level
    N - n - 1 does not (module docstring, mechanism 9).  Returns n / N.
    """
    n_levels = max(1, round(T_s / h))
    d = abs(slope) * h
    for n in range(n_levels):
        rest = n_levels - n
        # levels i < rest keep their value u_i = m + d (i - (N - 1)/2); the n above are clipped to H (relative to n)
        centre = (-n * headroom - d * rest * (rest - 1) / 2.0) / rest + d * (n_levels - 1) / 2.0
        top_kept = centre + d * (rest - 1 - (n_levels - 1) / 2.0)
        first_clipped = centre + d * (rest - (n_levels - 1) / 2.0)
        if top_kept < headroom and (n == 0 or first_clipped >= headroom):
            return n / n_levels
    return (n_levels - 1) / n_levels


def held_pose_saturation(path, time_scale, law, gains, b, v_max, T_s, h=None, samples=2000):
    """The lap's share of steps with a wheel command at the limit, predicted (module docstring, mechanism 9).

    At ``samples`` instants of a lap: each wheel's share at the limit it is
    nearer to (:func:`held_pose_limit_share`, or :func:`held_pose_limit_levels`
    when ``h`` is given: no dither), from the ramp :func:`held_pose_ramp` and
    the path's wheel speeds v -/+ b omega / 2; the larger of the two wheels'
    shares when they ramp the same way, their sum otherwise; averaged.
    """
    trajectory = _trajectory(path, time_scale)
    total = 0.0
    for i in range(samples):
        v_r, omega_r = trajectory.body_velocity(trajectory.period * i / samples)
        shares = []
        for slope, need in zip(held_pose_ramp(law, gains, v_r, omega_r, b),
                               (v_r - 0.5 * b * omega_r, v_r + 0.5 * b * omega_r)):
            headroom = v_max - abs(need)
            if headroom <= 0.0:
                shares.append((1.0, slope))
                continue
            share = (held_pose_limit_share(slope, T_s, headroom) if h is None else
                     held_pose_limit_levels(slope, h, T_s, headroom))
            shares.append((share, slope))
        (f_l, s_l), (f_r, s_r) = shares
        total += max(f_l, f_r) if s_l * s_r >= 0.0 else min(1.0, f_l + f_r)
    return total / samples
