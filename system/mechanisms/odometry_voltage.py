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
"""
import math

import numpy as np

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
