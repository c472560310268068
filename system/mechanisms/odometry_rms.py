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
(Q1-Q2), with the motors as without.

Commands at the limit: the PID's conditional integration (Q5-Q7)
----------------------------------------------------------------
Q1 needs the commands unclipped.  Over a hold each wheel command ramps at S
(``held_pose_ramp``), a band [m - A, m + A], A = |S| T_s / 2, which the
counts' dither spreads evenly (``held_pose``).  On the kinematic plant the
track runs at the clipped command, so the loop raises the ramp's centre m
until E[min(c, v_max)] is the wheel's need n: with the headroom H =
v_max - |n|, m - n = H + A - 2 sqrt(A H) (``held_pose``'s derivation).  On
RoverPlantDynamic the driver's voltage u = K_p (c - r w) + K_i xi is
clipped at the battery's V_bat first: with back-calculation at T_t = T_i
(K_i T_t = K_p) its integrator settles where the mean of
(c - r w) + (u - u_PI)/(K_i T_t) is zero, i.e. K_i xi = mean(u), and the
track's mean speed needs mean(u) = u_ss(n)
(``rover_models.dynamics.steady_state``).  So u = min(u_ss + K_p (c - n),
V_bat), the track speed's ripple left out (the motors cannot follow T_s),
and E[min(c - n, H_V / K_p)] = 0, H_V = V_bat - u_ss: the same balance with
the tighter headroom H_e = min(H, H_V / K_p)::

    m - n = H_e + A - 2 sqrt(A H_e),    f_c = (m - n + A - H) / (2 A)    (Q5)

f_c (clipped to [0, 1]) the share of steps the command is beyond v_max (on
the motors the voltage reaches V_bat on 1 - sqrt(H_e / A) of them, eq. M2 of
``odometry_motors``).  The PID's integrators (``rover_models.pid``) do not
step while a wheel is beyond the limit and the step pushes it further out:
on the ramping-up wheel those are the last f_c of each hold, where the pose
seen is oldest.  In a steady state the integrators' steps over a hold sum to
zero, so the error seen averages zero over the first (1 - f_c) T_s of the
hold only, and the lead is that part's mean age::

    L_c = v ((1 - f_c) T_s - h) / 2                                    (Q6)

(Q1 when f_c = 0).  Its proportional terms and integrators then give the
command whatever centre Q5 asks: the lead does not depend on the gains
except through f_c.  PID (retuned) on path I: f_c = 0.533 on the motors
(0.538 in the benchmark's run; 0.470 and 0.474 without them), L_c = 0.43 mm
against Q1's 1.05 mm; with fine counts (no dither) the hold's levels put 5
of its 10 steps beyond v_max, L_c = 2 v h = 0.468 mm against 0.465 mm
measured, and with the controller's limit doubled (nothing clipped, the
battery still limiting the voltage) the run has Q1's lead, 1.049 mm
(tests/test_mechanisms_odometry_rms.py).  A law without integrators can raise the centre only
with its proportional terms: Kanayama's speed command v_r cos e_theta +
K_x e_x puts the wheels' centres at n + K_x e_x' (e_x' the error seen,
averaged over the hold), so the mean error it sees is (dm_L + dm_R)/(2 K_x),
dm = m - n of Q5 on each wheel (toward its need's side), and the lead::

    L_k = L - (dm_L + dm_R) / (2 K_x)                                  (Q7)

The sliding mode's gain lambda_x + k_x/phi_x holds only inside its layer,
and Q7 does not describe it (for its retuned gains on the motors it gives
0.75 mm on path I against the run's 0.99 mm: left out).  Q4 with L_c or L_k in place of L
along the path (:func:`limited_count_error_rms`: Q5 at each instant from
the wheels' ramps and needs there, quasi-statically) gives the RMS.  Left
out: the cross-track integrator's blocked steps and Kanayama's cross-track
shift (the seen e_y moves by (dm_R - dm_L)/(b v_r K_y); the true one
hardly), a wheel at -v_max, and on the kinematic plant the odometry's
arcs, exact only while the tracks' speeds are steady over a sample period:
with the commands clipped the tracks jump within it (RoverPlantDynamic's
tracks cannot) and the dead reckoning errs a little at every sample.  For
PID (retuned) on path I that is 0.56 um across the track per sample, which
carried round the circle is a lead of about 0.48 mm more (and as much along
the start's heading, the other way): Q4 with it is 10 % and 13 % above the
runs with fine and with the Rover 5's counts, a first estimate only; the
model leaves it out, so without the motors Q6 is 22 % below PID (retuned)'s
run on path I (on its worst path, II, 8 % above).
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


# -- commands at the limit: eqs. (Q5)-(Q6) --------------------------------------------------------------------

def limit_headroom(need, v_max, plant=None):
    """H_e (m/s), eq. (Q5): how far the ramp's centre may sit above a wheel's ``need`` (m/s) before what limits the
    track binds: v_max - |need| on the kinematic plant; with a RoverPlantDynamic ``plant`` (its parameters: V_bat,
    K_p and those of ``rover_models.dynamics.steady_state``) the smaller of that and (V_bat - u_ss(|need|)) / K_p,
    the command the driver's voltage reaches the battery at.  Negative when the need itself is out of reach."""
    headroom = v_max - abs(need)
    if plant is not None:
        from rover_models import dynamics

        u_ss = abs(dynamics.steady_state(plant, abs(need) / plant["r"])[1])
        headroom = min(headroom, (plant["V_bat"] - u_ss) / plant["K_p"])
    return headroom


def command_limit_share(slope, T_s, need, v_max, plant=None):
    """f_c, eq. (Q5): the share of steps a wheel command ramping at ``slope`` (m/s^2) over holds of ``T_s`` (s) is
    beyond v_max, its centre raised until the track makes its ``need`` (m/s) on average against the tighter of the
    limits (:func:`limit_headroom`): m - n = H_e + A - 2 sqrt(A H_e), f_c = (m - n + A - H) / (2 A), in [0, 1]."""
    half = 0.5 * abs(slope) * T_s
    headroom = limit_headroom(need, v_max, plant)
    if headroom <= 0.0:
        return 1.0
    if half <= headroom:
        return 0.0
    raised = headroom + half - 2.0 * math.sqrt(half * headroom)
    return min(1.0, max(0.0, (raised + half - (v_max - abs(need))) / (2.0 * half)))


def command_limit_levels(slope, h, T_s, need, v_max, plant=None):
    """f_c without the counts' dither (eq. Q5 on the N = T_s/h levels m + |S| h (i - (N - 1)/2) of a hold, as
    ``held_pose_limit_levels``): the centre m where the levels' mean of min(c - n, H_e) is zero (bisection), and the
    share of the levels beyond v_max there; arguments as :func:`command_limit_share`, ``h`` the controller's step."""
    n_levels = max(1, round(T_s / h))
    step = abs(slope) * h
    headroom = limit_headroom(need, v_max, plant)
    if headroom <= 0.0:
        return 1.0
    offsets = [step * (i - 0.5 * (n_levels - 1)) for i in range(n_levels)]

    def balance(x):
        return sum(min(x + o, headroom) for o in offsets)

    low, high = 0.0, headroom + step * n_levels
    if balance(low) >= 0.0:
        high = 0.0
    for _ in range(200):
        if high - low <= 1e-15:
            break
        mid = 0.5 * (low + high)
        low, high = (mid, high) if balance(mid) < 0.0 else (low, mid)
    beyond = v_max - abs(need)
    return sum(1 for o in offsets if high + o > beyond + 1e-12) / n_levels


def clipped_lead(v, T_s, h, share):
    """L_c (m), eq. (Q6): the lead of a law whose integrators do not step on the last ``share`` of each hold (its
    commands beyond the limit there): the mean age of the rest, v ((1 - share) T_s - h) / 2."""
    return v * ((1.0 - share) * T_s - h) / 2.0


def blocked_share(law, gains, v_r, omega_r, b, v_max, T_s, plant=None):
    """The share of a hold's steps the PID's integrators do not step on (eq. Q6): the larger f_c
    (:func:`command_limit_share`) of the wheels whose command ramps up (S > 0) toward +v_max (need > 0), at the
    path's speed ``v_r`` (m/s) and turn rate ``omega_r`` (rad/s); ``b`` the wheel base the law turns omega with."""
    from .held_pose import held_pose_ramp

    share = 0.0
    for slope, need in zip(held_pose_ramp(law, gains, v_r, omega_r, b), (v_r - 0.5 * b * omega_r,
                                                                          v_r + 0.5 * b * omega_r)):
        if slope > 0.0 and need > 0.0:
            share = max(share, command_limit_share(slope, T_s, need, v_max, plant))
    return share


def lap_blocked_share(path, time_scale, gains, wheel_base, v_max, T_s, plant=None, samples=2000):
    """The PID's :func:`blocked_share` averaged over a lap at ``samples`` evenly spaced instants (eq. Q5 along the
    path, quasi-statically): the lap's predicted share of steps with a command beyond the limit (the outer wheel's),
    to set beside a run's share of steps with a command at the limit."""
    trajectory = trajectory_of(path, time_scale)
    total = 0.0
    for i in range(samples):
        v_r, omega_r = trajectory.body_velocity(trajectory.period * i / samples)
        total += blocked_share("pid", gains, v_r, omega_r, wheel_base, v_max, T_s, plant)
    return total / samples


def centre_raise(slope, T_s, need, v_max, plant=None):
    """m - n (m/s), eq. (Q5): how far the loop moves a wheel command's centre off the wheel's ``need`` so that the
    track makes the need on average against the tighter of its limits (:func:`limit_headroom`), toward the need's
    side of zero: H_e + A - 2 sqrt(A H_e) when A = |S| T_s / 2 > H_e, else 0."""
    half = 0.5 * abs(slope) * T_s
    headroom = limit_headroom(need, v_max, plant)
    if half <= headroom:
        return 0.0
    raised = headroom + half - 2.0 * math.sqrt(half * max(headroom, 0.0))
    return math.copysign(raised, need)


def limited_lead(law, gains, v_r, omega_r, b, v_max, T_s, h, plant=None):
    """The lead (m) at the path's speed ``v_r`` and turn rate ``omega_r`` with the commands' limits, eqs. (Q6)-(Q7):
    the PID's L_c (:func:`clipped_lead` at :func:`blocked_share`); Kanayama's L - (dm_L + dm_R) / (2 K_x), dm the
    wheels' :func:`centre_raise` (eq. Q7).  ``b`` the wheel base the law turns omega with, m."""
    from .held_pose import held_pose_ramp

    if law == "pid":
        return clipped_lead(v_r, T_s, h, blocked_share(law, gains, v_r, omega_r, b, v_max, T_s, plant))
    if law != "kanayama":
        raise ValueError(f"law {law!r} has no limited lead (eqs. Q6-Q7): must be pid or kanayama")
    raises = [centre_raise(slope, T_s, need, v_max, plant) for slope, need in
              zip(held_pose_ramp(law, gains, v_r, omega_r, b), (v_r - 0.5 * b * omega_r, v_r + 0.5 * b * omega_r))]
    return lead_error(v_r, T_s, h) - sum(raises) / (2.0 * along_track_gain(law, gains))


def limited_count_error_rms(path, time_scale, T_s, h, count_m, b, settle_time, stop_time, law, gains, wheel_base,
                            v_max, plant=None, f_L=0.5, f_R=0.5, dt=0.005):
    """The RMS (m) over [``settle_time``, ``stop_time``] of the true error, eq. (Q4) with the lead of
    :func:`limited_lead` at each instant (eqs. Q5-Q7, quasi-statically along the path):
    e(t) = L_c(t) t(t) + mu t_0 - beta integral_0^t v n dt.

    Parameters
    ----------
    path, time_scale, T_s, h, count_m, b, settle_time, stop_time, f_L, f_R, dt
        As :func:`count_error_rms` (``b`` the track width the odometry assumes).
    law : {"pid", "kanayama"}
    gains : dict
        The law's FMU parameters.
    wheel_base : float
        The wheel base the law turns omega into wheel commands with, m.
    v_max : float
        The commands' limit, m/s.
    plant : dict or None
        RoverPlantDynamic's parameters (the driver at the battery, eq. Q5), or None: the kinematic plant.
    """
    trajectory = trajectory_of(path, time_scale)
    times = np.arange(0.0, stop_time + 0.5 * dt, dt)
    v = np.empty(times.size)
    heading = np.empty(times.size)
    lead = np.empty(times.size)
    for i, t in enumerate(times):
        _, _, xd, yd, _, _ = trajectory.evaluate(t)
        v[i], heading[i] = math.hypot(xd, yd), math.atan2(yd, xd)
        v_r, omega_r = trajectory.body_velocity(t)
        lead[i] = limited_lead(law, gains, v_r, omega_r, wheel_base, v_max, T_s, h, plant)
    tangent = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    mu, beta = count_fraction_effect(count_m, b, f_L, f_R)
    flow = v[:, None] * normal
    drift = np.concatenate([np.zeros((1, 2)), np.cumsum(0.5 * (flow[1:] + flow[:-1]) * dt, axis=0)])
    error = lead[:, None] * tangent + mu * tangent[0] - beta * drift
    window = times >= settle_time - 1e-9
    return float(np.sqrt(np.mean(np.sum(error[window] ** 2, axis=1))))
