"""The motors' voltages and currents with the odometry in the loop (scenario dynamic-odometry): the held pose's
sawtooth and the counts' steps through the driver.

Eq. (M2) of ``odometry_motors`` puts the held pose's sawtooth on the voltage: over a sample period T_s = N h
the pose the law sees is held while the reference moves on, so each wheel command ramps at S and falls back
at the next sample, and the driver's K_p passes that ramp to the voltage whole (the track's speed loop, about
60 rad/s, cannot follow a ramp that starts again every 10 ms).  Its top, on the discrete steps::

    u_top = u_ss(n) + K_p |S| (T_s - h) / 2                                    (V1)

(u_ss(n) the voltage the wheel's speed n needs in steady state) stays below the battery's V_bat for the
published gains on path I (6.77 + 0.31 = 7.08 V for Kanayama and the PID), so (M2) predicts no step at the
battery; the runs have a few.

The counts' steps (V2)
----------------------
The pose the odometry reports at a sample is dead-reckoned from whole counts, n_j = floor(phi_j / dphi),
so each track's travel is seen short by q_j = phi_j - n_j dphi in [0, dphi) (times r), and the seen pose
lags the robot by r (q_L + q_R)/2 along the track and r (q_R - q_L)/b in heading.  q_j is frozen over the
hold and jumps at each sample, by a fraction of a count that changes from sample to sample (a track at
0.25 m/s runs 4.4 counts a sample); the law's gains turn the jump into a step of the wheel command, e.g.
Kanayama's right wheel::

    dc_R = (K_x + v_r K_theta) r q_R / 2 + (K_x - v_r K_theta) r q_L / 2               (V2)

(the PID's Kp_x, Kd_y in place of K_x, K_theta; the sliding mode's lambda_x + k_x/phi_x and
lambda_theta + k_theta/phi_theta inside its layers), which the driver's K_p passes to the voltage whole, as
it passes the sawtooth.  So the voltage's top is (V1) plus up to K_p times (V2)'s largest step about its
mean, and the share at the battery is the share of samples whose count step is large enough to lift the
sawtooth's top steps over V_bat.  The integral controller's wheel commands are integrator states (eq. 12):
a held heading error r (q_R - q_L)/b makes them ramp at omega_n^2 r (q_R - q_L)/2 for the whole sample
period (eq. 17), so neither the hold (its heading error ramps only at omega_r, slow) nor the counts
(without the hold the count's heading error changes every 2.3 ms and the integrators average it) reach the
battery alone; together they do.

The model (:func:`voltage_run`)
-------------------------------
Open loop: the robot is on the path (its true pose the reference's), the odometry counts the path's own
track angles phi_j = int n_j dt / r (from 0, so the counts start at 0) and samples every T_s, the law
sees that pose at every step h (the FMUs' equations: ``laws.law_command``; the integral controller's
``control_law.controller_rates`` stepped as its FMU steps, ``control_law.integrator_step``), and each
track's driver and motor (``rover_models.dynamics.DriveModel``, RoverPlantDynamic's own equations) is
driven by the path's track speed n_j plus the command's deviation from its own moving mean (the loop keeps
the mean: in the runs the robot settles where the mean command is the path's), plus a slow correction
delta_j' = G (n_j - r w_j), G = :data:`KEEP_MEAN`, that keeps the track's mean speed when the battery
clips it (the controller's loop raising the command: (M2)'s raised centre).  The peak voltage, the share
of steps at the battery and the peak current are read after each step, as the benchmark's monitor reads
them.  Left out: the robot's own error (about 1 mm; it changes the gains' operating point, not the steps)
and the controller's reaction to the tracks' response.  ``counts=False`` removes the counts (q = 0: the
held pose alone), ``T_s = h`` the hold (the counts alone).

The lap's start (V4)
--------------------
In steady state the robot runs ahead of the pose its odometry reports by (M1)'s lag L, so the law's mean
error is zero and its mean command the path's.  A run starts the robot on the path: until it has gained L,
each wheel command is the law's along-track gain G times what is left of L higher (Kanayama's K_x = 10 1/s
times 1.36 mm on path I: 13.6 mm/s, 0.35 V through K_p), on top of the sawtooth and the counts' steps, so the
start's top is the steady peak plus K_p G L (:func:`start_offset`).  :func:`start_run` follows it through the
plant's equations: the robot gains L at its tracks' own mean speed less the path's, a closed loop along the
track only; it gives the start's peak voltage, steps at the battery and peak current.

The peak current (V3)
---------------------
With L/R = 0.35 ms the current is the voltage's over R less the back-EMF: i = (u - k_m N w)/R; the track
does not follow the 10 ms steps, so at the voltage's peak i = i_c + (u_peak - u_ss)/R, i_c = tau_c /
(eta N k_m) = 1.0 A the current that balances friction: 1.15 A for a peak at the battery on path I.
:func:`voltage_run` gives it about the top speed, :func:`start_run` at the lap's start (where the retuned
laws' peaks come); where a held track breaks away (paths II and III) w is 0 and the whole voltage is across
R, which neither runs.

The integral controller's closed loop (V5, V6)
----------------------------------------------
Closed, the integral controller's steering loop answers the counts' heading error e_q = r (q_R - q_L)/b: the
fractions q_j are new at every sample (a track runs about 4 counts a sample), so e_q is a quantisation noise of
variance 2 (r dphi)^2 / (12 b^2) held over T_s, and with the hold as a delay T_s/2 the loop keeps only 17 deg of
phase margin (the published gains), so |1 + L| is small about its crossover and the loop resonates there.  Each
driver's voltage deviation is u = (K_p + K_i/s)(1 - T_m) C e^(-s T_s/2) / (1 + L) e_q (V5,
:func:`count_noise_voltage`), and on each track's steady voltage u_ss(n_j) over the lap its normal tail beyond
V_bat gives the share of steps at the battery and the level a lap's steps pass once, the peak (V6,
:func:`normal_share`, :func:`normal_peak`).

The same loop with the counts themselves (V7, V8)
-------------------------------------------------
(V5) takes each fraction q_j as a fresh uniform draw at every sample.  It is not one: q_j is the fraction of a
count of the track's own travel, q_j(t_k) = frac(x_j(t_k) / (r dphi)), so at a steady track speed n_j it advances
by a_j = n_j T_s / (r dphi) counts a sample, and the sequence's fraction of a count frac(a_j) sets where its power
lies: a sawtooth at frac(a_j) cycles a sample, aliased to min(frac(a_j), 1 - frac(a_j)) / T_s, with its harmonics.
At 0.25 m/s a track runs a_j = 4.42 counts a sample, so q_j repeats at about 42 Hz, far above the loop's resonance
(57 rad/s = 9 Hz), and passes less than fresh draws would; at 3.9 counts a sample (0.1 of a count short of a
whole) it repeats at 10 Hz, on the resonance, and passes more.  The loop's own swing of the tracks' speed (a few
mm/s) moves the phases, so neither the pure lines nor fresh draws hold; :func:`count_loop_run` integrates the
loop with the counts as the odometry counts them (V7): (V5)'s linearised loop in the time domain, step by step
under the master's Gauss-Seidel order (the odometry samples the counts of t_k at each multiple of T_s, the law
steps its half-difference D explicitly, eq. 17 linearised, D' = -2 zeta omega_n D + (omega_n^2 b/2) e_theta, and
the tracks' PI speed loop in the turning mode then steps with D held, exactly, :func:`differential_step`), with
each track's travel the path's, x_j = int n_j dt, plus the loop's own deviation, -/+ s, and the heading seen
r dphi (floor(x_R / r dphi) - floor(x_L / r dphi)) / b, held between samples.  Each driver's voltage and current
are then the track's steady values plus the loop's deviation, (V8)::

    u_j = u_ss(n_j) -/+ u_D,   i_j = i_ss(n_j) -/+ i_D,   u_D = K_p (D - v_D) + K_i xi,   L i_D' = u_D - R i_D - k_m N v_D / r

(left -, right +: D is the right wheel's half of the difference), read after each step as the benchmark's monitor
reads them (:func:`count_loop_prediction`: the share of steps with |u_j| >= V_bat, the peak voltage, clipped at
V_bat, and the peak current).  ``counts="fresh"`` draws the fractions instead (V5's assumption, seeded),
``counts="exact"`` removes them.  Left out: the loop's nonlinearity (the battery's clipping, the friction where a
track is held: a held track's release is not in it), the along-track channel, and the law's guidance terms.

What it finds (the published gains, tests/test_mechanisms_dynodo_volts.py): it follows a run's first 60 ms step by
step (within 0.004 V of a 0.22 V swing), so it is the FMUs' loop; where path II's tracks are at their top speed both
run about 4.4 counts a sample (the robot runs nearly straight) and its voltage's standard deviation there is 0.147 V
against 0.182 V with fresh fractions (path I, the inner track at 3.85 counts a sample: 0.177 V against 0.187 V), as
in the runs (0.167 V at path II's top over its first 25 s); with 294 counts a revolution (3.9 counts a sample) the
run's swing at the top rises 1.47 times and the loop follows it.  That is why the integral controller's share at the
battery on paths II and III is 0.024 of path I's (V7: 0.022; V6, the fresh fractions' normal tail: 0.091) and
the retuned gains' peak there 6.84 V (V7: 6.84 V, V6: 6.90 V).  Over a whole run its standard deviation is below
the runs', by about 12 % on path I (0.171 V against 0.193 V over 1-3 s: the runs' loop is less damped about its
resonance than this linearisation; over 1-6 s of path I the ratio is 0.91 at T_s = 10 ms, 0.95 at 5 ms and 0.98
with the odometry sampled every step, for both gains, so what it misses is in how the hold enters the loop, not in
the tracks' linearisation; not found), so its shares themselves, tails beyond 2 to 3 standard
deviations, come out 2 to 3 times low (path I: 0.62 % against 1.40 %).  Its peak currents are the runs' within
0.05 A but the retuned gains' on paths II and III, 1.13 A in the runs, which comes just after a held track breaks
free (the release, which it leaves out; ``currents.peak_after_hold`` with the run's hold before it, 0.30 s, gives
1.10 A as a lower bound).
"""
import math

import numpy as np
from scipy.linalg import expm

from rover_models import control_law, dynamics
from rover_models.kanayama import error_posture, reference_posture

from .laws import law_command, trajectory_of

#: The slow correction (1/s) that keeps a track's mean speed at the path's when the battery clips it.
KEEP_MEAN = 5.0
#: The window (s) of the moving mean a law's commands and errors deviate from (the loop keeps the mean).
MEAN_WINDOW = 0.2


def sawtooth_top(p, need, slope, T_s, h):
    """u_top (V), eq. (V1): u_ss(need) + K_p |S| (T_s - h)/2, the held pose's sawtooth's top step, without counts."""
    return abs(dynamics.steady_state(p, need / p["r"])[1]) + p["K_p"] * abs(slope) * (T_s - h) / 2.0


def count_gains(law, gains, v_r, omega_r, b, count_m):
    """((dL/dq_L, dL/dq_R), (dR/dq_L, dR/dq_R)), m/s per count: eq. (V2), each wheel command's step for a whole
    count r dphi = ``count_m`` missing from one track's travel, by central differences of the law's continuous
    form at zero error (the integral controller: None, its commands are integrator states)."""
    if law == "integral":
        return None
    eps = 1e-3

    def wheels(q_L, q_R):
        e_x, e_theta = count_m * (q_L + q_R) / 2.0, count_m * (q_R - q_L) / b
        v, omega, _, _ = law_command(law, gains, e_x, 0.0, e_theta, 0.0, 0.0, v_r, omega_r)
        return v - 0.5 * b * omega, v + 0.5 * b * omega

    out = []
    for side in (0, 1):
        row = []
        for q in ((eps, 0.0), (0.0, eps)):
            plus, minus = wheels(*q)[side], wheels(-q[0], -q[1])[side]
            row.append((plus - minus) / (2 * eps))
        out.append(tuple(row))
    return tuple(out)


def _moving_mean(x, n):
    """The centred moving mean of the columns of x over n rows (the ends: over what there is)."""
    if n <= 1:
        return x
    c = np.cumsum(np.vstack([np.zeros((1,) + x.shape[1:]), x]), axis=0)
    k = np.arange(len(x))
    lo, hi = np.clip(k - n // 2, 0, len(x)), np.clip(k - n // 2 + n, 0, len(x))
    return (c[hi] - c[lo]) / (hi - lo)[:, None]


def seen_errors(trajectory, b, T_s, h, count_m, t0, t1, counts=True):
    """The robot on the path from t0 to t1 (steps of h) and what its law sees through the odometry.

    Returns (t, need (n x 2: the tracks' speeds), the reference's (x_d, y_d, x_d', y_d', x_d'', y_d''), the seen
    pose (n x 3)): the odometry counts the tracks' angles phi_j = int n_j dt / r from 0 (``counts=False``: exact),
    samples them at every T_s (the first step at or after each multiple) and holds the pose between.
    """
    steps = int(round((t1 - t0) / h))
    t = t0 + h * np.arange(1, steps + 1)
    ref = np.array([trajectory.evaluate(x) for x in t])
    vel = np.array([trajectory.body_velocity(x) for x in t])
    need = np.column_stack([vel[:, 0] - 0.5 * b * vel[:, 1], vel[:, 0] + 0.5 * b * vel[:, 1]])
    travel = np.cumsum(need, axis=0) * h                          # r phi_j, from 0 at t0
    lag = travel - count_m * np.floor(travel / count_m) if counts else np.zeros_like(travel)
    heading = np.arctan2(ref[:, 3], ref[:, 2])
    # the seen pose at a sample: the robot's, short by r (q_L + q_R)/2 along the track, r (q_R - q_L)/b in heading
    along, turn = 0.5 * (lag[:, 0] + lag[:, 1]), (lag[:, 1] - lag[:, 0]) / b
    pose = np.column_stack([ref[:, 0] - along * np.cos(heading), ref[:, 1] - along * np.sin(heading),
                            heading - turn])
    every = max(1, int(round(T_s / h)))
    index = (np.arange(steps) // every) * every                   # the sample held at each step
    return t, need, ref, pose[index]


def law_commands(law, gains, trajectory, b, T_s, h, count_m, t0, t1, counts=True, v_max=dynamics.V_TOP,
                 integral_params=None):
    """(t, need, commands): each step's wheel commands (n x 2) of ``law`` seeing the odometry's pose of a robot on
    the path (:func:`seen_errors`), the law's integrators on the errors' deviation from their moving mean
    (:data:`MEAN_WINDOW`); the integral controller (``law="integral"``, ``integral_params`` its FMU parameters:
    omega_n, zeta, tau, k_p, v_des) stepped as its FMU is (``control_law``)."""
    t, need, ref, seen = seen_errors(trajectory, b, T_s, h, count_m, t0, t1, counts)
    n = len(t)
    out = np.empty((n, 2))
    if law == "integral":
        g = integral_params
        z4, z5 = need[0, 1], need[0, 0]
        for k in range(n):
            out[k] = z5, z4
            xd = ref[k]
            u1, u2, _, _ = control_law.controller_rates(
                z4, z5, *seen[k], *xd, control_law.GUIDANCE_TRACKING, control_law.LAW_CORRECTED, g["omega_n"],
                g["zeta"], g["tau"], g.get("v_des", 0.0), g["k_p"], b, v_max)
            z4, z5 = control_law.integrator_step(z4, z5, u1, u2, h, v_max)
        return t, need, out
    errors = np.empty((n, 5))
    for k in range(n):
        theta_r, v_r, omega_r = reference_posture(*ref[k][2:])
        errors[k, :3] = error_posture(*seen[k], ref[k][0], ref[k][1], theta_r)
        errors[k, 3:] = v_r, omega_r
    if law == "sliding_mode":
        sig = errors[:, 2] + np.arctan(gains["k_y"] * errors[:, 1])
        rates = np.column_stack([errors[:, 0], sig])
    else:
        rates = np.column_stack([errors[:, 0], errors[:, 3] * errors[:, 1]])
    window = max(1, int(round(MEAN_WINDOW / h)))
    states = np.cumsum(rates - _moving_mean(rates, window), axis=0) * h
    for k in range(n):
        e_x, e_y, e_theta, v_r, omega_r = errors[k]
        v, omega, _, _ = law_command(law, gains, e_x, e_y, e_theta, states[k, 0], states[k, 1], v_r, omega_r)
        out[k] = v - 0.5 * b * omega, v + 0.5 * b * omega
    return t, need, out


def voltage_run(p, need, commands, h):
    """Drive both tracks through RoverPlantDynamic's equations (``dynamics.DriveModel``, parameters ``p``) with the
    path's track speeds ``need`` (n x 2, m/s) plus the commands' deviation from their moving mean, plus the slow
    correction :data:`KEEP_MEAN` on each track's speed deficit; the commands clamped to +/- v_max as the FMU clamps.

    Returns {"peak_V", "limited": share of steps with |u| >= V_bat (1 - 1e-9), "peak_A", "u", "i"} (u, i: n x 2,
    after each step, as the benchmark's monitor reads them).
    """
    window = max(1, int(round(MEAN_WINDOW / h)))
    fed = need + commands - _moving_mean(commands, window)
    model = dynamics.DriveModel(p)
    model.start(0.0, 0.0, 0.0, float(need[0, 0]), float(need[0, 1]))
    delta = [0.0, 0.0]
    n = len(need)
    u, i = np.empty((n, 2)), np.empty((n, 2))
    r, v_max = p["r"], p["v_max"]
    for k in range(n):
        c = [max(-v_max, min(v_max, float(fed[k, j]) + delta[j])) for j in (0, 1)]
        model.step(c, h)
        for j in (0, 1):
            u[k, j] = model.voltage(j, c[j])
            i[k, j] = model.x[dynamics.I_ + j]
            delta[j] += KEEP_MEAN * h * (float(need[k, j]) - r * model.x[dynamics.W_ + j])
    limit = p["V_bat"] * (1.0 - 1e-9)
    au = np.abs(u).max(axis=1)
    return {"peak_V": float(au.max()), "limited": float(np.mean(au >= limit)), "peak_A": float(np.abs(i).max()),
            "u": u, "i": i}


def voltage_prediction(p, law, gains, path, time_scale, b, T_s, h, count_m, t0=0.0, t1=None, counts=True,
                       integral_params=None):
    """{"peak_V", "limited", "peak_A"}: :func:`voltage_run` on :func:`law_commands` from t0 to t1 (default: a lap)."""
    trajectory = trajectory_of(path, time_scale)
    t1 = trajectory.period if t1 is None else t1
    _, need, commands = law_commands(law, gains, trajectory, b, T_s, h, count_m, t0, t1, counts,
                                     p["v_max"], integral_params)
    out = voltage_run(p, need, commands, h)
    return {k: out[k] for k in ("peak_V", "limited", "peak_A")}


def start_offset(law, gains, path, time_scale, b, T_s, h, count_m, span=1.0, integral_params=None, v_max=dynamics.V_TOP):
    """The wheel command's mean excess (m/s) over the path's at the lap's start, the larger of the two wheels' (V4).

    In steady state the robot runs ahead of the pose the odometry reports by (M1)'s lag L, so that the law's mean
    error is zero and its mean command the path's.  A run starts the robot on the path, with the seen pose L short
    of where it will settle: until the robot has gained L (at the law's along-track rate, Kanayama's K_x), each wheel
    command is the law's along-track gain times L higher, and K_p puts that on the voltage on top of the sawtooth:
    the start's top is the steady peak plus K_p times this excess.  Computed from :func:`law_commands` over the
    first ``span`` s with the robot on the path, as the mean of the commands less the path's track speeds.
    """
    trajectory = trajectory_of(path, time_scale)
    _, need, commands = law_commands(law, gains, trajectory, b, T_s, h, count_m, 0.0, span, True, v_max,
                                     integral_params)
    return float(max(np.mean(commands - need, axis=0)))


def along_track_gain(law, gains, v_r, omega_r):
    """dv/de_x (1/s): the law's along-track gain at zero error (Kanayama's K_x, the PID's Kp_x, the sliding mode's
    lambda_x + k_x/phi_x inside its layer), by a central difference of its continuous form."""
    eps = 1e-7
    plus = law_command(law, gains, eps, 0.0, 0.0, 0.0, 0.0, v_r, omega_r)[0]
    minus = law_command(law, gains, -eps, 0.0, 0.0, 0.0, 0.0, v_r, omega_r)[0]
    return (plus - minus) / (2 * eps)


def start_run(p, law, gains, path, time_scale, b, T_s, h, count_m, span=1.0):
    """The lap's start, eq. (V4): {"peak_V", "limited_steps", "peak_A", "excess_m_s", "gain"}.

    Each wheel's command is the path's speed, plus the law's deviation from its moving mean (the sawtooth and the
    counts' steps, :func:`law_commands`), plus the start's excess: the along-track gain G (:func:`along_track_gain`)
    times what the robot has still to gain of the lead L_j = E_j / G where it settles, E_j the mean excess of the
    commands over the path's over ``span`` (:func:`start_offset`'s, per wheel).  The robot gains it at its tracks'
    own mean speed less the path's, ell' = r (w_L + w_R)/2 - (n_L + n_R)/2, through RoverPlantDynamic's equations
    (``dynamics.DriveModel``): a one-dimensional closed loop along the track, the rest open loop.
    """
    trajectory = trajectory_of(path, time_scale)
    t, need, commands = law_commands(law, gains, trajectory, b, T_s, h, count_m, 0.0, span, True, p["v_max"])
    v_r, omega_r = trajectory.body_velocity(0.0)
    gain = along_track_gain(law, gains, v_r, omega_r)
    excess = np.mean(commands - need, axis=0)
    lead = excess / gain
    window = max(1, int(round(MEAN_WINDOW / h)))
    deviation = commands - _moving_mean(commands, window)
    model = dynamics.DriveModel(p)
    model.start(0.0, 0.0, 0.0, float(need[0, 0]), float(need[0, 1]))
    gained, peak_u, peak_i, limited = 0.0, 0.0, 0.0, 0
    r, v_max, limit = p["r"], p["v_max"], p["V_bat"] * (1.0 - 1e-9)
    for k in range(len(t)):
        c = [max(-v_max, min(v_max, float(need[k, j] + deviation[k, j] + gain * (lead[j] - gained)))) for j in (0, 1)]
        model.step(c, h)
        x = model.x
        gained += h * (0.5 * r * (x[dynamics.W_] + x[dynamics.W_ + 1]) - 0.5 * float(need[k, 0] + need[k, 1]))
        u = max(abs(model.voltage(j, c[j])) for j in (0, 1))
        peak_u, limited = max(peak_u, u), limited + (u >= limit)
        peak_i = max(peak_i, abs(x[dynamics.I_]), abs(x[dynamics.I_ + 1]))
    return {"peak_V": peak_u, "limited_steps": limited, "peak_A": peak_i, "excess_m_s": float(max(excess)),
            "gain": gain}


def count_noise_voltage(p, omega_n, zeta, T_s, b, count_m, points=20000):
    """(sigma_D m/s, sigma_u V, omega_peak rad/s): the integral controller's closed steering loop's answer to the
    counts' steps, eq. (V5).

    The seen heading is short by e_q = r (q_R - q_L)/b, q_j the track's fraction of a count, fresh at each sample
    (a track runs about 4 counts a sample) and so taken as uniform and independent: var e_q = 2 (r dphi)^2 / (12
    b^2), held over T_s (its spectrum var T_s sinc^2(omega T_s/2) / pi, one-sided).  Eq. (17) makes the command's
    half-difference D = (z4 - z5)/2 answer the seen heading error with C(s) = (omega_n^2 b/2) / (s + 2 zeta
    omega_n); the tracks turn the robot by theta = (2/b) T_m D / s (T_m the tracks' turning speed loop), the hold a
    delay e^(-s T_s/2) (``rover5.steering_loop``'s L), so D/e_q = C e^(-s T_s/2) / (1 + L), and each driver's
    voltage u = (K_p + K_i/s)(1 - T_m) D.  sigma_u is the integral of |u/e_q|^2 times that spectrum up to
    pi/T_s: with the hold's phase margin of 17 deg (the published gains) |1 + L| is small about the crossover,
    where the loop resonates and amplifies the steps.
    """
    from ..rover5 import motor_response

    w = np.linspace(1e-3, math.pi / T_s, points)
    s = 1j * w
    hold = np.exp(-s * T_s / 2.0)
    T = np.array([motor_response(p, x) for x in w])
    C = (omega_n ** 2 * b / 2.0) / (s + 2.0 * zeta * omega_n)
    loop = omega_n ** 2 * T / (s * (s + 2.0 * zeta * omega_n)) * hold
    D = C * hold / (1.0 + loop)
    U = (p["K_p"] + p["K_i"] / s) * (1.0 - T) * D
    spectrum = 2.0 * count_m ** 2 / (12.0 * b ** 2) * T_s * np.sinc(w * T_s / (2.0 * math.pi)) ** 2 / math.pi
    dw = w[1] - w[0]
    return (float(np.sqrt(np.sum(np.abs(D) ** 2 * spectrum) * dw)), float(np.sqrt(np.sum(np.abs(U) ** 2 * spectrum) * dw)),
            float(w[np.argmax(np.abs(U))]))


def normal_share(p, need, sigma_u):
    """The share of steps at the battery, eq. (V6): each track's voltage u_ss(n_j) plus a normal deviation of
    sigma_u (:func:`count_noise_voltage`), the two tracks' deviations opposite (D is a half-difference), so the
    share is the sum over tracks of the normal tail beyond V_bat - |u_ss| (``need``: n x 2 track speeds, m/s)."""
    total = 0.0
    for j in (0, 1):
        head = np.array([p["V_bat"] - abs(dynamics.steady_state(p, float(x) / p["r"])[1]) for x in need[:, j]])
        total += np.mean(0.5 * np.vectorize(math.erfc)(head / (sigma_u * math.sqrt(2.0))))
    return float(total)


def normal_peak(p, need, sigma_u, steps):
    """The peak voltage eq. (V6) expects over ``steps`` steps (a lap): the level u* at which the expected number of
    steps beyond it, ``steps`` times the normal tail beyond u* of u_ss(n_j) + sigma_u summed over the tracks
    (``need`` n x 2 sampled over the lap), is one; V_bat when that is beyond the battery (bisection)."""
    tops = np.array([[abs(dynamics.steady_state(p, float(x) / p["r"])[1]) for x in need[:, j]] for j in (0, 1)])

    def expected(level):
        return steps * float(np.sum(np.mean(0.5 * np.vectorize(math.erfc)((level - tops) / (sigma_u * math.sqrt(2.0))),
                                            axis=1)))
    if expected(p["V_bat"]) >= 1.0:
        return float(p["V_bat"])
    lo, hi = float(tops.max()), float(p["V_bat"])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if expected(mid) > 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


def lap_demand(trajectory, b, points=4000):
    """The tracks' speeds (points x 2, m/s) at ``points`` instants evenly over a lap of ``trajectory``."""
    t = np.linspace(0.0, trajectory.period, points, endpoint=False)
    vel = np.array([trajectory.body_velocity(x) for x in t])
    return np.column_stack([vel[:, 0] - 0.5 * b * vel[:, 1], vel[:, 0] + 0.5 * b * vel[:, 1]])


#: The band (m/s) below the lap's top track speed in which :func:`count_loop_prediction` reads the voltage's
#: standard deviation "at the top".
TOP_BAND = 0.01


def differential_step(p, h):
    """(A_d, B_d): the tracks' PI speed loop in the differential (turning) mode, linearised and moving, over one
    step h with the half-difference command D held, exactly (the matrix exponential of the augmented system).

    The state is (xi, i_D, v_D, s): the PI's integrator of the speed error, the current's and the track speed's
    deviation from their steady values (right track +, left -) and the track's travel's, with (D1), (D2) of
    ``rover_models.dynamics`` about a steady motion (the Coulomb friction a constant the steady state carries)::

        xi' = D - v_D,  L i_D' = K_p (D - v_D) + K_i xi - R i_D - k_m N v_D / r,
        J_side v_D' / r = eta N k_m i_D - c_v v_D / r,  s' = v_D,

    J_side = J_d + 2 J r^2 / (chi b)^2 (``dynamics.speed_loop_response``'s turning mode).  x_{k+1} = A_d x_k +
    B_d D_k.
    """
    J_side = p["eta"] * p["N"] ** 2 * p["J_m"] + 2.0 * p["J"] * p["r"] ** 2 / (p["chi"] * p["b"]) ** 2
    r, L = p["r"], p["L"]
    A = np.zeros((4, 4))
    B = np.array([1.0, p["K_p"] / L, 0.0, 0.0])
    A[0, 2] = -1.0
    A[1, 0], A[1, 1], A[1, 2] = p["K_i"] / L, -p["R"] / L, -(p["K_p"] + p["k_m"] * p["N"] / r) / L
    A[2, 1], A[2, 2] = r * p["eta"] * p["N"] * p["k_m"] / J_side, -p["c_v"] / J_side
    A[3, 2] = 1.0
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4] = A * h, B * h
    E = expm(M)
    return E[:4, :4], E[:4, 4]


def count_loop_run(p, omega_n, zeta, T_s, b, count_m, need, h, counts="floor", seed=1):
    """(u_D, i_D), each n: the integral controller's linearised steering loop against the counts, eq. (V7).

    Parameters
    ----------
    p : dict
        The plant's parameters (``rover_models.dynamics``).
    omega_n, zeta : float
        The integral controller's gains.
    T_s, b, count_m : float
        The odometry's sample period (s), the wheel base (m) and a count of track, r dphi (m).
    need : ndarray
        n x 2: the tracks' speeds (m/s) at the steps' starts t_k = k h, k = 0 .. n-1 (the path's).
    h : float
        The communication step (s).
    counts : {"floor", "fresh", "exact"}
        The heading seen: from the counts of the tracks' own travel (the odometry's), from fresh uniform fractions
        at each sample (V5's assumption; ``seed`` seeds them), or exact (no counts).

    Returns
    -------
    (ndarray, ndarray)
        The right driver's voltage and current deviation after each step (the left's is their negative).
    """
    A, B = differential_step(p, h)
    a = [[float(x) for x in row] for row in A]
    bb = [float(x) for x in B]
    every = max(1, int(round(T_s / h)))
    travel = np.vstack([np.zeros((1, 2)), np.cumsum(need, axis=0)[:-1] * h])    # x_j(t_k) of the path, from 0
    rng = np.random.default_rng(seed)
    K_p, K_i = p["K_p"], p["K_i"]
    xi = i = v = s = D = 0.0
    error = 0.0
    n = len(need)
    u_out, i_out = np.empty(n), np.empty(n)
    for k in range(n):
        nominal = (travel[k, 1] - travel[k, 0]) / b
        if k % every == 0:                                   # OdometrySensor: the counts of t_k, held to the next
            x_L, x_R = travel[k, 0] - s, travel[k, 1] + s
            if counts == "floor":
                seen = count_m * (math.floor(x_R / count_m) - math.floor(x_L / count_m)) / b
            elif counts == "fresh":
                seen = (x_R - x_L - count_m * (rng.random() - rng.random())) / b
            else:
                seen = (x_R - x_L) / b
        error = nominal - seen                               # the reference's heading less the heading seen
        D += h * (-2.0 * zeta * omega_n * D + 0.5 * omega_n ** 2 * b * error)     # eq. (17), one explicit step
        xi, i, v, s = (a[0][0] * xi + a[0][1] * i + a[0][2] * v + a[0][3] * s + bb[0] * D,
                       a[1][0] * xi + a[1][1] * i + a[1][2] * v + a[1][3] * s + bb[1] * D,
                       a[2][0] * xi + a[2][1] * i + a[2][2] * v + a[2][3] * s + bb[2] * D,
                       a[3][0] * xi + a[3][1] * i + a[3][2] * v + a[3][3] * s + bb[3] * D)
        u_out[k], i_out[k] = K_p * (D - v) + K_i * xi, i
    return u_out, i_out


def count_loop_prediction(p, omega_n, zeta, T_s, b, count_m, trajectory, h, stop_time, counts="floor", seed=1):
    """Eq. (V8) over a run of ``stop_time`` s: {"limited", "peak_V", "peak_A", "sigma_V", "sigma_top_V", "top_m_s",
    "top_counts", "other_counts", "top_band_m_s"}.

    Each track's voltage and current are its steady values at the path's speed (``dynamics.steady_state``) plus
    :func:`count_loop_run`'s deviation (left -, right +), read after each step: ``limited`` the share of steps with
    a |u_j| >= V_bat (1 - 1e-9), ``peak_V`` the largest |u_j| (at most V_bat), ``peak_A`` the largest |i_j|;
    ``sigma_V`` the deviation's standard deviation over the run, ``sigma_top_V`` over the steps where a track's
    speed is within :data:`TOP_BAND` (``top_band_m_s``) of the run's top track speed ``top_m_s``; there the faster
    track runs ``top_counts`` counts a sample and the other ``other_counts`` (at the step of the top speed).
    """
    steps = int(round(stop_time / h))
    t = h * np.arange(steps)
    vel = np.array([trajectory.body_velocity(x) for x in t])
    need = np.column_stack([vel[:, 0] - 0.5 * b * vel[:, 1], vel[:, 0] + 0.5 * b * vel[:, 1]])
    u_D, i_D = count_loop_run(p, omega_n, zeta, T_s, b, count_m, need, h, counts, seed)
    steady = np.vectorize(lambda x: dynamics.steady_state(p, float(x) / p["r"]))
    i_ss, u_ss = steady(need)
    sign = np.array([-1.0, 1.0])
    u = u_ss + sign * u_D[:, None]
    i = i_ss + sign * i_D[:, None]
    au = np.abs(u).max(axis=1)
    fastest = np.abs(need).max(axis=1)
    k = int(np.argmax(fastest))
    top = float(fastest[k])
    near = fastest >= top - TOP_BAND
    return {"limited": float(np.mean(au >= p["V_bat"] * (1.0 - 1e-9))), "peak_V": float(min(au.max(), p["V_bat"])),
            "peak_A": float(np.abs(i).max()), "sigma_V": float(np.std(u_D)), "sigma_top_V": float(np.std(u_D[near])),
            "top_m_s": top, "top_counts": top * T_s / count_m,
            "other_counts": float(np.abs(need[k]).min()) * T_s / count_m, "top_band_m_s": TOP_BAND}
