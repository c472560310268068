"""What sets the RMS errors with encoder odometry, and so the rankings and ratios (scenarios odometry, dynamic-odometry).

The pose the controller sees is the odometry's: dead-reckoned from the
encoder counts at the samples t_j = j T_s (T_s = N h) and held for N steps
(``rover_models.odometry``).  Three parts of the true error follow from that.

The lead (Q1)
-------------
At step i of a hold the pose seen is i h old: the robot has run v i h past
it, so the along-track error the law sees is the true one less v i h.  Every
law here must, to keep pace with the path, run at the path's speed on
average; its speed is the path's plus its gains on the error it sees (with
integral action, plus the integral of that error), so in a periodic steady
state the error it sees averages zero over a hold, and the true error
averages the sample's mean age times the speed::

    L = v (T_s - h) / 2                                               (Q1)

ahead of the path, whatever the gains, and whatever the plant between the
command and the track: a lag T_m of the tracks (RoverPlantDynamic) delays
the correction but does not move the mean the loop drives to zero.  Over the
settling window [T_0, T] of a path whose speed v_r(t) changes, its RMS is
``(T_s - h)/2 sqrt(mean v_r^2)`` (:func:`lead_rms`).

The sawtooth left in the true error (Q2)
-----------------------------------------
Between samples the error seen falls by v h a step, a sawtooth of
+/- v T_s / 2 about its mean.  The law's along-track gain K (its
proportional gain on e_x) turns it into a speed error, and the robot
integrates that: over a hold the true error moves by
(K v / 2) tau (T_s - tau), a parabola whose RMS about its mean is::

    R = K v T_s^2 / sqrt(720)                                          (Q2)

(the loop's transfer from the held pose's error to the true error at the
hold's frequency, 2 pi / T_s, is K / (j 2 pi / T_s) in magnitude, small
for K T_s << 2 pi).  For the gains here, K <= 82 1/s, R <= 0.07 mm on
path I against L = 1.05 mm: it adds in quadrature, under 0.3 %.  The tracks'
lag T_m only filters it further.

The counts (Q3, Q4)
-------------------
A count is n = floor(phi / dphi): each track's distance as the odometry counts
it trails the track's by the count's fraction f, between 0 and 1 count
(r dphi).  Were f a fresh uniform draw at each sample, it would be a white
noise of RMS r dphi / sqrt(12) on each track (0.163 mm for the Rover 5,
eq. Q3), which the loop, tens of rad/s against a sample rate of 628 rad/s,
would average away: in the odometry runs on path I the error's part
faster than the lap is under 0.06 mm RMS.  What the counts leave is slow.  With q = r dphi (f_L + f_R)/2 the
distance's lag and its mean mu = r dphi (f_L' + f_R')/2 over the samples
(f' the mean fraction), the dead-reckoned position, p_o = integral of t dp
with the counted distance s - q, is p - q t + integral q dt, and with q
about mu, ``p_o = p - (q - mu) t - mu t_0``: the half count is not a lag
along the track but a fixed offset along the start's heading t_0 (the
counts are exact at the start).  The heading telescopes, theta_o =
theta - r dphi (f_R - f_L)/b, so with f_R' != f_L' the odometry's heading
is biased by beta = r dphi (f_L' - f_R')/b and its position drifts by
beta times integral v n dt (n the path's left normal; on a circle of
signed radius R_s = v/omega, beta R_s (t - t_0)).  The loop keeps the
odometry's (held) pose on the path, so the true error is::

    e(t) = L t + mu t_0 - beta integral_0^t v n dt                       (Q4)

With the fractions uniform (f' = 1/2: mu = r dphi/2, beta = 0) that is the
same for every gain: on path I over [20 s, lap] |L t + (r dphi/2) t_0| has
an RMS of 1.04 mm.  The runs' fractions are not uniform: each loop reacts to
every count it sees, and so moves its tracks' phase against the count edges
at the samples; a mean fraction of 0.58 on one track (the integral
controller, path I) biases the heading by 0.17 mrad, which over path I's
2 m radius moves the error by 0.34 mm.  Q4 with a run's own mean fractions
(:func:`count_error_rms`) gives its RMS (tests/test_mechanisms_odometry_rms.py);
it does not predict the fractions, which depend on the gains, the plant and
the start, so the counts, not the gains, order controllers whose errors
differ by less than this.  With counts 100 times finer the fractions' part
is 100 times smaller and every published controller's error is the lead
(Q1-Q2), with the motors as without.  Q1 needs the commands unclipped: a
controller whose commands are at the limit on a large share of the steps
(PID (retuned), on 47 % of path I's: ``held_pose``; its integrators are
frozen there by conditional integration) keeps its proportional terms off
zero to raise the clipped ramp, so the mean error it sees is not zero and
its lead is smaller, with fine counts too: the model leaves it out.
"""
import math

import numpy as np

from .laws import trajectory_of


def lead_error(v, T_s, h):
    """L (m), eq. (Q1): how far ahead of the path the robot runs, on average, at speed ``v`` (m/s), when it
    tracks a pose sampled every ``T_s`` and held for the controller's steps of ``h`` (s): v (T_s - h)/2."""
    return v * (T_s - h) / 2.0


def lead_rms(path, time_scale, T_s, h, settle_time, stop_time, samples=4000):
    """The lead's RMS (m) over the settling window [``settle_time``, ``stop_time``], eq. (Q1):
    (T_s - h)/2 sqrt(mean v_r^2), the path's speed v_r(t) at ``samples`` evenly spaced instants of the window.

    Parameters
    ----------
    path : str or Trajectory
        "I", "II", "III" (at ``time_scale``), or a trajectory.
    time_scale : float
        The path's time scale s (ignored for a trajectory).
    T_s, h : float
        The odometry's sample period and the controller's step, s.
    settle_time, stop_time : float
        The window the RMS is taken over, s.
    samples : int
        Instants of the window averaged over.
    """
    trajectory = trajectory_of(path, time_scale)
    span = stop_time - settle_time
    total = 0.0
    for i in range(samples):
        v_r, _ = trajectory.body_velocity(settle_time + span * (i + 0.5) / samples)
        total += v_r * v_r
    return 0.5 * (T_s - h) * math.sqrt(total / samples)


def sawtooth_ripple(gain, v, T_s):
    """R (m), eq. (Q2): the RMS the held pose's sawtooth leaves in the true along-track error, for a law whose
    proportional gain on e_x is ``gain`` (1/s), at speed ``v`` (m/s) and sample period ``T_s`` (s):
    gain v T_s^2 / sqrt(720)."""
    return abs(gain) * v * T_s * T_s / math.sqrt(720.0)


def exact_counts_rms(lead, ripple):
    """The RMS error (m) with the counts exact, eqs. (Q1)-(Q2): the lead and the sawtooth's ripple in quadrature."""
    return math.hypot(lead, ripple)


def count_noise(count_m):
    """r dphi / sqrt(12) (m), eq. (Q3): the RMS of a count's fraction were it a fresh uniform draw at each sample
    (``count_m`` = r dphi, one count's length along the track)."""
    return count_m / math.sqrt(12.0)


def along_track_gain(law, gains):
    """The law's proportional gain on e_x at zero error (1/s): Kanayama's K_x, the PID's Kp_x, the sliding mode's
    lambda_x + k_x / phi_x inside its layer; the integral controller's position loop k_p."""
    if law == "kanayama":
        return gains["K_x"]
    if law == "pid":
        return gains["Kp_x"]
    if law == "sliding_mode":
        return gains["lambda_x"] + gains["k_x"] / gains["phi_x"]
    if law == "integral":
        return gains["k_p"]
    raise ValueError(f"law {law!r} unknown: must be one of kanayama, pid, sliding_mode, integral")


def count_fraction_effect(count_m, b, f_L=0.5, f_R=0.5):
    """(mu, beta), eq. (Q4): the counted distance's mean lag r dphi (f_L + f_R)/2 (m) and the odometry's heading
    bias r dphi (f_L - f_R)/b (rad), from the tracks' mean count fractions at the samples (1/2: uniform)."""
    return count_m * (f_L + f_R) / 2.0, count_m * (f_L - f_R) / b


def count_error_rms(path, time_scale, T_s, h, count_m, b, settle_time, stop_time, f_L=0.5, f_R=0.5, dt=0.005):
    """The RMS (m) over [``settle_time``, ``stop_time``] of the true error eq. (Q4) leaves,
    e(t) = L(t) t(t) + mu t_0 - beta integral_0^t v n dt, L = v (T_s - h)/2 (Q1).

    Parameters
    ----------
    path, time_scale
        As :func:`lead_rms`.
    T_s, h : float
        The odometry's sample period and the controller's step, s.
    count_m : float
        One count's length along a track, r dphi, m.
    b : float
        The track width the odometry assumes, m.
    settle_time, stop_time : float
        The window, s (the path from its start at 0).
    f_L, f_R : float
        The tracks' mean count fractions at the samples (0.5: uniform, the prediction for any gains).
    dt : float
        The step of the integration along the path, s.
    """
    trajectory = trajectory_of(path, time_scale)
    times = np.arange(0.0, stop_time + 0.5 * dt, dt)
    v = np.empty(times.size)
    heading = np.empty(times.size)
    for i, t in enumerate(times):
        _, _, xd, yd, _, _ = trajectory.evaluate(t)
        v[i], heading[i] = math.hypot(xd, yd), math.atan2(yd, xd)
    tangent = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    mu, beta = count_fraction_effect(count_m, b, f_L, f_R)
    flow = v[:, None] * normal
    drift = np.concatenate([np.zeros((1, 2)), np.cumsum(0.5 * (flow[1:] + flow[:-1]) * dt, axis=0)])
    error = lead_error(v, T_s, h)[:, None] * tangent + mu * tangent[0] - beta * drift
    window = times >= settle_time - 1e-9
    return float(np.sqrt(np.mean(np.sum(error[window] ** 2, axis=1))))
