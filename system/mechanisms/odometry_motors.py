"""The Rover 5 as built (scenario dynamic-odometry): what the odometry adds on the motors.

RoverPlantDynamic's tracks follow their commands through a PI speed driver,
u = K_p (v_c - r w) + K_i xi, limited to +/- V_bat, against static and
Coulomb friction (``rover_models.dynamics``); the controller sees the pose
OdometrySensor dead-reckons from the encoder counts, sampled every T_s = N h
and held (``rover_models.odometry``).  Three numbers of the scenario follow.

The largest error, where a track reverses (M1)
-----------------------------------------------
On the true pose (scenario dynamic) the largest error on paths II and III
comes where a track reverses and static friction holds it (R2 of
``rover_cosim.rover5``): e_dyn.  With the odometry the controller steers
the pose the odometry reports, p_meas, and the robot is off that by the
odometry's own lag: the sample the controller sees is on average
(T_s - h)/2 old (the sample of step k is held over the next N - 1 steps), and
each track's count n_j = floor(phi_j / dphi) lags its angle by a fraction of
a count, on average half of one, r dphi / 2, on either track and so at the
robot's centre.  Both lie along the direction of travel, so the robot runs
ahead of the pose it steers by::

    L = v (T_s - h) / 2 + r dphi / 2                                     (M1)

v the robot's speed where the track reverses (there the moving track runs
at 2 v, the other at 0).  Near a reversal the held track's error is along the
track too (the robot's centre falls behind or runs ahead of the desired point
with the mean of its tracks), so the two add: e_max = e_dyn + L.  A held
track's count is frozen at whatever fraction f of a count its angle had when
it stopped, so the count's share of L is r dphi (1/2 + f)/2, not r dphi / 2:
e_max is e_dyn + L within r dphi / 4 either way (:func:`reversal_error`).

The battery's voltage reached (M2)
----------------------------------
Held over N steps, the pose the law sees makes each wheel command ramp at S
(``held_pose_ramp``) and fall back by S T_s at each sample: a sawtooth of
+/- A, A = |S| T_s / 2, about the command's mean.  The track cannot follow a
ramp of period T_s = 10 ms (its speed loop's bandwidth, about 60 rad/s, is a
tenth of 2 pi / T_s), so the speed error v_c - r w carries the sawtooth
whole, and the driver's proportional gain puts it on the voltage at once:
+/- A_V, A_V = K_p A, about the voltage the wheel's speed n needs in steady
state, u_ss(n) = R tau_c / (eta N k_m) + k_m N |n| / r
(``rover_models.dynamics.steady_state``).  The counts spread the ramp's
levels evenly over the band (as in ``held_pose``), and the loop keeps the
track's mean speed, so the mean voltage, at u_ss: with the headroom
H_V = V_bat - u_ss, a share::

    f_V = 1 - sqrt(H_V / A_V)       (A_V > H_V; else 0)                 (M2)

of the steps is at the battery's limit, the held-pose share
(``held_pose_limit_share``) with the voltage for the command.  On path I the
outer wheel needs 0.2500 m/s, u_ss = 6.77 V, H_V = 0.43 V; the published
gains' ramps are S = 2.40, 2.43, 3.78 m/s^2 (Kanayama, PID, sliding mode), so
A_V = 0.31, 0.31, 0.49 V: only the sliding mode's reaches the battery.  Over
a lap (:func:`voltage_limit_saturation`) the share is averaged along the path
as ``held_pose_saturation`` averages the commands' (the wheel's need n and
its ramp S at each instant; the clipping of the commands at v_max is left
out).  The integral controller's commands are its own integrator states,
which a held pose does not make jump: (M2) does not apply to it.

The holds where a track reverses (M3)
--------------------------------------
A track that comes to rest does so with the current that balanced Coulomb
friction while it moved, i_c = tau_c / (eta N k_m), and static friction holds
no more than that (tau_s = tau_c: no drop after breakaway is assumed).  So a
track at rest with the voltage near R i_c is freed by any rise of the
voltage and stopped again by any fall.  Near a reversal the sawtooth gives
the voltage a rise of K_p |S| (T_s - h) in every sample period, and the
track is freed and stopped once a period until the command's own trend
through zero, a t on the held track, has taken the voltage out of the
sawtooth's reach: each sample period there is a new hold.  Without the
sawtooth (S = 0) the track is held once, for R2's time.  The count is
found by integrating the plant's own equations (``rover_models.dynamics.
DriveModel``, the FMU's) for both tracks on the command
c_k = a t_k + S h (i - (N - 1)/2), i = k mod N (the held pose's ramp, its
centre on the command's trend), through zero at the path's rate a, the
other track at the path's speed there, for
``phases`` phases of the sawtooth against the zero crossing
(:func:`reversal_holds`): open loop, so the controller's reaction to the
hold (it pushes the held track's command on) and the counts' own steps are
left out.
"""
from rover_models import dynamics

from .held_pose import held_pose_limit_share, held_pose_ramp
from .laws import trajectory_of


def odometry_lag(v, T_s, h, count_m):
    """L (m), eq. (M1): how far a robot at speed v runs ahead of the pose the odometry reports, on average:
    v (T_s - h)/2, the sample's mean age, and count_m / 2, half a count (``count_m`` = r dphi)."""
    return v * (T_s - h) / 2.0 + count_m / 2.0


def reversal_error(dynamic_error, v, T_s, h, count_m):
    """(predicted, tolerance), m: the largest error where a track reverses, with the odometry, eq. (M1):
    the true pose's ``dynamic_error`` plus :func:`odometry_lag` at the robot's speed v there, within
    count_m / 4 (the stopped track's frozen count)."""
    return dynamic_error + odometry_lag(v, T_s, h, count_m), count_m / 4.0


def reversal_speed(path, time_scale, t):
    """The robot's speed (m/s) on the path at t: where a track reverses, half the moving track's."""
    return trajectory_of(path, time_scale).body_velocity(t)[0]


def steady_voltage(p, speed):
    """u_ss (V): the voltage a track at the constant ``speed`` (m/s) needs, |R i_c + k_m N w| (dynamics.steady_state)."""
    return abs(dynamics.steady_state(p, speed / p["r"])[1])


def voltage_ripple(slope, T_s, K_p):
    """A_V (V), eq. (M2): the held pose's ramp +/- |S| T_s / 2 on the command, through the driver's K_p."""
    return K_p * abs(slope) * T_s / 2.0


def voltage_limit_share(slope, T_s, p, speed):
    """The share of steps a motor's voltage is at the battery's limit, eq. (M2): 1 - sqrt(H_V / A_V)."""
    headroom = p["V_bat"] - steady_voltage(p, speed)
    if headroom <= 0.0:
        return 1.0
    # held_pose_limit_share in volts: a "slope" whose T_s/2 band is A_V, against H_V
    return held_pose_limit_share(2.0 * voltage_ripple(slope, T_s, p["K_p"]) / T_s, T_s, headroom)


def voltage_limit_saturation(path, time_scale, law, gains, b, p, T_s, samples=2000):
    """The lap's share of steps with a motor voltage at the battery's limit, predicted, eq. (M2).

    At ``samples`` instants of a lap: each wheel's share (:func:`voltage_limit_share`) from its ramp
    (``held_pose_ramp``) and its need v -/+ b omega / 2; combined as ``held_pose_saturation`` combines the
    commands' (the larger when the two ramp the same way, else their sum, at most 1); averaged.
    """
    trajectory = trajectory_of(path, time_scale)
    total = 0.0
    for i in range(samples):
        v_r, omega_r = trajectory.body_velocity(trajectory.period * i / samples)
        slopes = held_pose_ramp(law, gains, v_r, omega_r, b)
        needs = (v_r - 0.5 * b * omega_r, v_r + 0.5 * b * omega_r)
        f_l, f_r = (voltage_limit_share(s, T_s, p, n) for s, n in zip(slopes, needs))
        total += max(f_l, f_r) if slopes[0] * slopes[1] >= 0.0 else min(1.0, f_l + f_r)
    return total / samples


def reversal_holds(p, a, slope, T_s, h, other=0.0, phases=10, lead=0.3, tail=0.8):
    """Holds of a track whose command passes through zero at rate ``a`` (m/s^2) with the held pose's sawtooth
    of slope ``slope`` (m/s^2) on it, eq. (M3): one count per phase of the sawtooth against the crossing.

    The left track gets the command c_k = v_0 + a k h + S h (i - (N - 1)/2), i = (k + k_0) mod N, N = T_s/h,
    from ``lead`` s before the crossing (v_0 = -a lead, started there in steady state) to ``tail`` s after
    it, the right track the constant ``other`` (m/s: the moving track's speed there, 2 v), stepped by h
    through :class:`rover_models.dynamics.DriveModel` (RoverPlantDynamic's own equations, parameters ``p``);
    a hold is a step at whose end the left track is at rest after one at which it was not.  Returns the list of counts, one per k_0 = round(j N / phases), j = 0 .. phases - 1.
    """
    n_levels = max(1, round(T_s / h))
    steps = round((lead + tail) / h)
    v0 = -a * lead
    counts = []
    for j in range(phases):
        k0 = round(j * n_levels / phases)
        model = dynamics.DriveModel(p)
        model.start(0.0, 0.0, 0.0, v0, other)
        holds, was_held = 0, False
        for k in range(steps):
            i = (k + k0) % n_levels
            c = v0 + a * k * h + slope * h * (i - (n_levels - 1) / 2.0)
            model.step((c, other), h)
            held = model.x[dynamics.W_] == 0.0
            holds += held and not was_held
            was_held = held
        counts.append(holds)
    return counts
