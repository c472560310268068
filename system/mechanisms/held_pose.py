"""A pose held while the reference moves on: the wheel commands' ramp and the share at the limit (scenario odometry).

The odometry samples the pose every T_s = N h and holds it; the controller
steps every h against a reference that moves on. With the robot on the path at
the sample, the errors the law sees over the hold grow as the reference leaves
the held pose: in the held frame e_x = v_r tau, e_theta = omega_r tau (e_y is
second order in tau), so each wheel command ramps at::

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

from .laws import law_command, trajectory_of


def held_pose_ramp(law, gains, v_r, omega_r, b):
    """(S_L, S_R): the wheel commands' rate of change, m/s^2, while the pose the law sees is held on the path.

    The module docstring: the directional derivative of the law's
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
        v, omega, _, _ = law_command(law, gains, v_r * tau, 0.0, omega_r * tau, 0.0, 0.0, v_r, omega_r)
        return v - 0.5 * b * omega, v + 0.5 * b * omega

    (l1, r1), (l0, r0) = wheels(eps), wheels(-eps)
    return (l1 - l0) / (2 * eps), (r1 - r0) / (2 * eps)


def held_pose_limit_share(slope, T_s, headroom):
    """The share of steps a wheel command is at the limit: 1 - sqrt(H / A), A = |S| T_s / 2 (0 when A <= H).

    The module docstring: the command spread evenly over the band
    [m - A, m + A] by the counts' dither, its centre m raised until the
    clipped mean is the path's wheel speed.  ``headroom`` H = v_max - n > 0, m/s.
    """
    half = 0.5 * abs(slope) * T_s
    return 0.0 if half <= headroom else 1.0 - math.sqrt(headroom / half)


def held_pose_limit_levels(slope, h, T_s, headroom):
    """Without the dither: the share of the N = T_s/h levels m + |S| h (i - (N - 1)/2) at or beyond the limit.

    The n top levels are at the limit when, with the centre m that makes the
    clipped mean the path's wheel speed, level N - n reaches v_max and level
    N - n - 1 does not (module docstring).  Returns n / N.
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
    """The lap's share of steps with a wheel command at the limit, predicted (module docstring).

    At ``samples`` instants of a lap: each wheel's share at the limit it is
    nearer to (:func:`held_pose_limit_share`, or :func:`held_pose_limit_levels`
    when ``h`` is given: no dither), from the ramp :func:`held_pose_ramp` and
    the path's wheel speeds v -/+ b omega / 2; the larger of the two wheels'
    shares when they ramp the same way, their sum otherwise; averaged.
    """
    trajectory = trajectory_of(path, time_scale)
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
