"""The paper's controller on a Rover 5: the steering loop against the motors, the retuned gains, the report's numbers.

One question, "does the paper's controller work on a Rover 5?", in three parts:

* **The steering loop with the motors in it** (:func:`steering_loop`, :func:`phase_margin`,
  :func:`max_omega_n`, :func:`heading_response`): the linear analysis that says whether the
  integral controller's steering loop is faster than the tracks can follow, and what
  bandwidth they allow.
* **The retuned gains** (:func:`retuned_gains`): every controller's gains moved to what the
  motors allow, computed from the plant's parameters by one stated rule.
* **The report's section** (:func:`section`): every number the "On a real Rover 5" section of the
  reproduction report quotes (templates/REPRODUCTION.md.j2), computed from the benchmark's results
  (:func:`report_input`, which ``rover-cosim report`` keeps in its own results.json).

The steering loop
-----------------
With the corrected law (eq. 17) and the tracking guidance, let d = z4 - z5 be the commanded
difference of the track speeds.  Eq. (17) gives::

    d' = u1 - u2 = -2 zeta omega_n (d - b theta_des') + omega_n^2 b wrap(theta_des - theta)

and the robot turns at theta' = dv / b, dv = v_R - v_L the tracks' own difference.  On the
kinematic plant dv = d; on RoverPlantDynamic each track follows its command through its PI
speed loop, dv = T_m(s) d, with T_m the loop's closed-loop response in the differential
(turning) mode (:func:`rover_models.dynamics.speed_loop_response`, ``turning=True``).
Linearised about the path (the guidance's position loop, k_p = 1 1/s, is much slower), the
heading error sees the loop gain::

    L(s) = omega_n^2 T_m(s) / (s (s + 2 zeta omega_n))                                  (R1)

With T_m = 1 the closed loop is the reference model eq. (14) exactly: crossover
omega_c = omega_n sqrt(sqrt(1 + 4 zeta^4) - 2 zeta^2) and phase margin
PM = atan(2 zeta / sqrt(sqrt(1 + 4 zeta^4) - 2 zeta^2)): 64.8 rad/s and 65.2 deg for
Table 1 (omega_n = 100 rad/s, zeta = 0.7).  The motors add the phase of T_m(j omega_c).
An initial heading error delta decays as delta y(t), y the step response of the
sensitivity S = 1/(1 + L); -min y is how far the heading overshoots the path (4.60 % for
T_m = 1, exp(-pi zeta / sqrt(1 - zeta^2))).  With T_m = N_T/D_T (numerator
g (K_p s + K_i), denominator s den_G(s) + g (K_p s + K_i), g = r eta N k_m,
den_G = (L s + R)(J_turn s + c_v) + eta N^2 k_m^2) the closed loop's characteristic
polynomial is s (s + 2 zeta omega_n) D_T(s) + omega_n^2 N_T(s), of degree 5.

The retuning rule
-----------------
:data:`RETUNING_METHOD` states it; :func:`retuned_gains` computes it.
"""
import math

from rover_models import dynamics, kanayama, pid, sliding_mode

#: Table 1's steering reference model.
OMEGA_N_PAPER = 100.0
ZETA_PAPER = 0.7
#: The phase margin the retuned steering loop keeps with the motor lag in it (degrees).
PM_MIN_DEG = 45.0

#: The retuning, in one paragraph (BENCHMARK.md and the report quote it).
RETUNING_METHOD = (
    "The integral controller keeps zeta = 0.7 and gets the largest omega_n whose steering loop, "
    "L(s) = omega_n^2 T_m(s) / (s (s + 2 zeta omega_n)) with T_m the tracks' PI speed loop (turning mode), "
    "keeps a phase margin of at least {pm:g} deg: omega* = {omega:.4g} rad/s, computed from the plant's "
    "parameters. Each other controller's gains are scaled by one factor alpha = omega* / p_max, p_max its "
    "fastest closed-loop pole with the published gains (linearised on a straight path at v_r = v_max), so "
    "that every pole moves by alpha and the fastest sits at omega* as well: Kanayama K_x alpha, K_y alpha^2, "
    "K_theta alpha; PID Kp_x alpha, Ki_x alpha^2, Kd_y alpha, Kp_y alpha^2, Ki_y alpha^3; sliding mode "
    "lambda_x, lambda_theta, k_x, k_theta, k_y times alpha (boundary layers kept).")


# -- the steering loop with the motors in it ---------------------------------------------------


def motor_response(p, omega):
    """T_m(j omega): the tracks' PI speed loop in the differential (turning) mode, complex."""
    return dynamics.speed_loop_response(p, omega, turning=True)


def steering_loop(p, omega, omega_n=OMEGA_N_PAPER, zeta=ZETA_PAPER, motors=True, delay=0.0):
    """L(j omega), eq. (R1): the heading loop gain; ``motors=False`` is the kinematic plant (T_m = 1).

    ``delay`` (s) adds e^(-j omega delay), e.g. the odometry's sample-and-hold, about T_s/2.
    """
    s = 1j * omega
    T = motor_response(p, omega) if motors else 1.0
    return omega_n * omega_n * T / (s * (s + 2.0 * zeta * omega_n)) * complex(math.cos(omega * delay),
                                                                              -math.sin(omega * delay))


def crossover(p, omega_n=OMEGA_N_PAPER, zeta=ZETA_PAPER, motors=True, delay=0.0):
    """omega_c (rad/s), where |L(j omega_c)| = 1 (|L| falls monotonically here; bisection in log omega)."""
    lo, hi = 1e-6 * omega_n, 1e3 * omega_n
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        if abs(steering_loop(p, mid, omega_n, zeta, motors, delay)) > 1.0:
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)


def phase_margin(p, omega_n=OMEGA_N_PAPER, zeta=ZETA_PAPER, motors=True, delay=0.0):
    """(omega_c rad/s, phase margin rad): pi + arg L(j omega_c), with arg L taken continuously from -pi/2:

    arg L = -pi/2 - atan(omega / (2 zeta omega_n)) + arg T_m - omega delay.
    """
    wc = crossover(p, omega_n, zeta, motors, delay)
    phase = -math.pi / 2 - math.atan2(wc, 2.0 * zeta * omega_n) + _unwrapped_phase(p, wc, motors) - wc * delay
    return wc, math.pi + phase


def _unwrapped_phase(p, omega, motors, points=400):
    """arg T_m(j omega), continued from 0 at omega -> 0 (T_m's own phase stays above -pi here, but be safe)."""
    if not motors:
        return 0.0
    phase, last = 0.0, 1.0 + 0j
    for k in range(1, points + 1):
        t = motor_response(p, omega * k / points)
        step = math.atan2((t / last).imag, (t / last).real)
        phase += step
        last = t
    return phase


def motor_lag(p, omega):
    """(|T_m|, arg T_m in rad) at omega: how much of a commanded track-speed difference the tracks pass, and how late."""
    T = motor_response(p, omega)
    return abs(T), _unwrapped_phase(p, omega, True)


def max_omega_n(p, pm_min_deg=PM_MIN_DEG, zeta=ZETA_PAPER, delay=0.0):
    """The largest omega_n (rad/s) whose steering loop, motors in it, keeps a phase margin >= pm_min_deg.

    The margin falls as omega_n grows (the crossover moves up into the motors' lag;
    ``tests/test_rover5.py`` checks it on a grid), so bisection finds the one crossing.
    """
    target = math.radians(pm_min_deg)
    if phase_margin(p, 1e-3, zeta, True, delay)[1] < target:
        raise ValueError(f"pm_min_deg = {pm_min_deg!r} is out of range: even omega_n -> 0 has less")
    lo, hi = 1e-3, 1.0
    while phase_margin(p, hi, zeta, True, delay)[1] >= target:
        lo, hi = hi, 2.0 * hi
        if hi > 1e7:
            return math.inf
    for _ in range(100):
        mid = math.sqrt(lo * hi)
        if phase_margin(p, mid, zeta, True, delay)[1] >= target:
            lo = mid
        else:
            hi = mid
    return lo


#: The order of the Pade approximation of a delay in :func:`characteristic_polynomial`.
PADE_ORDER = 6


def characteristic_polynomial(p, omega_n=OMEGA_N_PAPER, zeta=ZETA_PAPER, motors=True, delay=0.0):
    """(numerator of S, characteristic polynomial), coefficients highest power first (numpy polynomials).

    S = 1/(1 + L) = s (s + 2 zeta omega_n) D_T / (s (s + 2 zeta omega_n) D_T + omega_n^2 N_T);
    without motors N_T = D_T = 1.  A ``delay`` d (s) in L is e^(-s d) ~ P(s)/Q(s), the Pade approximation of
    order :data:`PADE_ORDER` (its phase is the delay's to 1e-6 rad while omega d < 2): N_T P and D_T Q.
    """
    import numpy as np

    base = np.array([1.0, 2.0 * zeta * omega_n, 0.0])
    if delay:
        # e^(-x) ~ sum c_k (-x)^k / sum c_k x^k, c_k = (2n - k)! n! / ((2n)! k! (n - k)!), x = s delay
        n = PADE_ORDER
        f = math.factorial
        c = [f(2 * n - k) * f(n) / (f(2 * n) * f(k) * f(n - k)) * delay ** k for k in range(n + 1)]
        P = np.array([(-1) ** k * c[k] for k in range(n, -1, -1)])
        Q = np.array([c[k] for k in range(n, -1, -1)])
        num, den = characteristic_polynomial(p, omega_n, zeta, motors)
        gain = np.polysub(den, num)                 # omega_n^2 N_T, the loop gain's numerator
        numerator = np.polymul(num, Q)
        return numerator, np.polyadd(numerator, np.polymul(gain, P))
    if not motors:
        return base, np.polyadd(base, [omega_n * omega_n])
    J_d = p["eta"] * p["N"] ** 2 * p["J_m"]
    J = J_d + 2.0 * p["J"] * p["r"] ** 2 / (p["chi"] * p["b"]) ** 2
    den_G = np.array([p["L"] * J, p["L"] * p["c_v"] + p["R"] * J, p["R"] * p["c_v"] + p["eta"] * p["N"] ** 2 *
                      p["k_m"] ** 2])
    g = p["r"] * p["eta"] * p["N"] * p["k_m"]
    N_T = g * np.array([p["K_p"], p["K_i"]])
    D_T = np.polyadd(np.polymul([1.0, 0.0], den_G), N_T)
    numerator = np.polymul(base, D_T)
    return numerator, np.polyadd(numerator, omega_n * omega_n * N_T)


def closed_loop_poles(p, omega_n=OMEGA_N_PAPER, zeta=ZETA_PAPER, motors=True):
    """The steering loop's closed-loop poles (rad/s, complex), slowest first."""
    import numpy as np

    return sorted(np.roots(characteristic_polynomial(p, omega_n, zeta, motors)[1]), key=abs)


def heading_response(p, omega_n=OMEGA_N_PAPER, zeta=ZETA_PAPER, motors=True, t_end=None, points=20001, delay=0.0):
    """(t, y): an initial heading error of 1 rad decays as y(t), the step response of S = 1/(1 + L).

    Its overshoot past the path is -min y (:func:`heading_overshoot`).  ``delay``: in L, as
    :func:`characteristic_polynomial` (the odometry's sample-and-hold: :func:`sample_hold_delay`).
    """
    import numpy as np
    from scipy import signal

    num, den = characteristic_polynomial(p, omega_n, zeta, motors, delay)
    slowest = min(abs(r.real) for r in np.roots(den) if abs(r) > 0)
    t = np.linspace(0.0, t_end if t_end is not None else 12.0 / slowest, points)
    _, y = signal.step((num, den), T=t)
    return t, y


def heading_overshoot(p, omega_n=OMEGA_N_PAPER, zeta=ZETA_PAPER, motors=True, delay=0.0):
    """How far an initial heading error overshoots the path, as a fraction of it: -min y of :func:`heading_response`."""
    return float(-min(heading_response(p, omega_n, zeta, motors, delay=delay)[1]))


def sample_hold_delay(T_s):
    """The delay (s) the odometry's sample-and-hold puts into the steering loop: T_s/2.

    The controller sees the pose sampled every T_s and held in between: a zero-order hold, whose
    frequency response is e^(-j omega T_s/2) sin(omega T_s/2)/(omega T_s/2).  Its phase is exactly
    that of a delay T_s/2; its gain, 0.997 at omega = 25 rad/s for T_s = 10 ms, is left out (it
    moves the crossover by 0.3 %).  (The controller steps at h inside the hold, so the pose it sees is,
    on average, (T_s - h)/2 old: the delay T_s/2 is within h/2 of that.)
    """
    return 0.5 * T_s


def max_omega_n_sampled(p, T_s, pm_min_deg=PM_MIN_DEG, zeta=ZETA_PAPER):
    """The largest omega_n (rad/s) that keeps a phase margin >= pm_min_deg with the motors and the odometry's
    sample-and-hold in the steering loop: :func:`max_omega_n` with L(s) e^(-s T_s/2) (:func:`sample_hold_delay`).

    At it, with omega_c where |L(j omega_c)| = |omega_n^2 T_m(j omega_c) / (j omega_c (j omega_c + 2 zeta
    omega_n))| = 1 (the delay has gain 1)::

        pm_min = pi/2 - atan(omega_c / (2 zeta omega_n)) + arg T_m(j omega_c) - omega_c T_s / 2          (R3)
    """
    return max_omega_n(p, pm_min_deg, zeta, delay=sample_hold_delay(T_s))


# -- the retuned gains -------------------------------------------------------------------------------


#: The published gains (the FMUs' defaults), by controller.
PUBLISHED = {
    "IntegralController": {"omega_n": OMEGA_N_PAPER, "zeta": ZETA_PAPER, "tau": 0.1},
    "KanayamaController": {"K_x": kanayama.K_X, "K_y": kanayama.K_Y, "K_theta": kanayama.K_THETA},
    "PIDController": {"Kp_x": pid.KP_X, "Ki_x": pid.KI_X, "Kd_y": pid.KD_Y, "Kp_y": pid.KP_Y, "Ki_y": pid.KI_Y},
    "SlidingModeController": {"lambda_x": sliding_mode.LAMBDA_X, "k_x": sliding_mode.K_X, "phi_x": sliding_mode.PHI_X,
                              "k_y": sliding_mode.K_Y, "lambda_theta": sliding_mode.LAMBDA_THETA,
                              "k_theta": sliding_mode.K_THETA, "phi_theta": sliding_mode.PHI_THETA},
}


def poles(controller, gains=None, v_r=dynamics.V_TOP):
    """The closed-loop poles (rad/s, complex) of ``controller`` with ``gains`` (default: the published ones,
    :data:`PUBLISHED`; a partial dict overrides them), linearised on a straight path at speed v_r, slowest first.

    The linearisations of docs/INTERFACE.md: the integral controller's steering reference model (eq. 14) and
    speed model -1/tau; Kanayama -K_x and s^2 + v_r K_theta s + v_r^2 K_y; PID s^2 + Kp_x s + Ki_x and v_r times
    the roots of sigma^3 + Kd_y sigma^2 + Kp_y sigma + Ki_y; sliding mode -lambda_x, -k_x/phi_x, -lambda_theta,
    -k_theta/phi_theta, -v_r k_y.
    """
    import numpy as np

    if controller not in PUBLISHED:
        raise ValueError(f"controller {controller!r} is unknown: must be one of {', '.join(PUBLISHED)}")
    g = {**PUBLISHED[controller], **(gains or {})}
    if controller == "IntegralController":
        out = list(np.roots([1.0, 2 * g["zeta"] * g["omega_n"], g["omega_n"] ** 2])) + [-1.0 / g["tau"]]
    elif controller == "KanayamaController":
        out = [-g["K_x"]] + list(np.roots([1.0, v_r * g["K_theta"], v_r * v_r * g["K_y"]]))
    elif controller == "PIDController":
        out = list(np.roots([1.0, g["Kp_x"], g["Ki_x"]])) + list(v_r * np.roots([1.0, g["Kd_y"], g["Kp_y"], g["Ki_y"]]))
    else:
        out = [-g["lambda_x"], -g["k_x"] / g["phi_x"], -g["lambda_theta"], -g["k_theta"] / g["phi_theta"],
               -v_r * g["k_y"]]
    return sorted((complex(z) for z in out), key=abs)


#: The controllers :func:`retuned_gains` retunes.
RETUNABLE = ("IntegralController", "KanayamaController", "PIDController", "SlidingModeController")


def retuned_gains(p=None, pm_min_deg=PM_MIN_DEG):
    """Every controller's retuned parameters, by :data:`RETUNING_METHOD`, from the plant's parameters ``p``.

    Returns
    -------
    dict
        {"omega_star": omega* rad/s, "pm_min_deg": ..., "controllers": {name: {"alpha": alpha or None,
        "p_max": its published fastest pole (rad/s), "parameters": {FMU parameter: value}}}}.
    """
    p = dynamics.DEFAULTS if p is None else p
    omega = max_omega_n(p, pm_min_deg)
    out = {"omega_star": omega, "pm_min_deg": pm_min_deg, "controllers": {}}
    for name in RETUNABLE:
        p_max = max(abs(z) for z in poles(name))
        alpha = omega / p_max
        if name == "IntegralController":
            params, alpha = {"omega_n": omega}, None
        elif name == "KanayamaController":
            params = {"K_x": kanayama.K_X * alpha, "K_y": kanayama.K_Y * alpha ** 2,
                      "K_theta": kanayama.K_THETA * alpha}
        elif name == "PIDController":
            params = {"Kp_x": pid.KP_X * alpha, "Ki_x": pid.KI_X * alpha ** 2, "Kd_y": pid.KD_Y * alpha,
                      "Kp_y": pid.KP_Y * alpha ** 2, "Ki_y": pid.KI_Y * alpha ** 3}
        else:
            m = sliding_mode
            params = {"lambda_x": m.LAMBDA_X * alpha, "k_x": m.K_X * alpha, "lambda_theta": m.LAMBDA_THETA * alpha,
                      "k_theta": m.K_THETA * alpha, "k_y": m.K_Y * alpha}
        out["controllers"][name] = {"alpha": alpha, "p_max": p_max, "parameters": params}
    return out


# -- what the motors' friction does where a track reverses --------------------------------------------


def track_reversals(trajectory, b=dynamics.TRACK_WIDTH, step=1e-3):
    """Where a track's path demand v -/+ b omega / 2 changes sign over one lap: [(t s, side "L"/"R", a m/s^2)].

    ``a`` is the demand's rate of change there (central difference); found on a grid of
    ``step`` and refined by bisection to 1e-9 s.
    """
    def demand(t, j):
        v, omega = trajectory.body_velocity(t)
        return v - 0.5 * b * omega if j == 0 else v + 0.5 * b * omega

    out = []
    n = max(1, round(trajectory.period / step))
    for j, side in enumerate("LR"):
        prev = demand(0.0, j)
        for k in range(1, n + 1):
            t = trajectory.period * k / n
            now = demand(t, j)
            if (prev > 0.0) != (now > 0.0) and prev != 0.0:
                lo, hi = trajectory.period * (k - 1) / n, t
                while hi - lo > 1e-9:
                    mid = 0.5 * (lo + hi)
                    if (demand(mid, j) > 0.0) == (prev > 0.0):
                        lo = mid
                    else:
                        hi = mid
                tc = 0.5 * (lo + hi)
                a = (demand(tc + 1e-4, j) - demand(tc - 1e-4, j)) / 2e-4
                out.append((tc, side, a))
            prev = now
    return sorted(out)


def stick_time(p, a):
    """tau (s): how long static friction holds a track whose command passes through zero at rate a (m/s^2).

    At rest the track is held until its motor's torque reaches tau_s the other way
    (the share the other side's acceleration takes through [M] is left out).  The
    current must swing from +tau_c/(eta N k_m), which held the track against Coulomb
    friction while it moved, to -tau_s/(eta N k_m); held, i = u/R (L/R = 0.35 ms), so
    the PI driver's voltage must fall by du = R (tau_c + tau_s)/(eta N k_m).  Held,
    its speed error is the command itself, v_c = a t from the zero crossing, so
    u(t) - u(0) = a (K_p t + K_i t^2/2), and::

        K_i |a| tau^2 / 2 + K_p |a| tau = R (tau_c + tau_s) / (eta N k_m)              (R2)
    """
    du = p["R"] * (p["tau_c"] + p["tau_s"]) / (p["eta"] * p["N"] * p["k_m"])
    A, B = 0.5 * p["K_i"] * abs(a), p["K_p"] * abs(a)
    return (-B + math.sqrt(B * B + 4.0 * A * du)) / (2.0 * A)


def stick_displacement(p, a):
    """(deficit m, displacement m): the held track falls |a| tau^2 / 2 behind its command (the integral of
    v_c over the hold), and the robot's centre, which moves with the mean of its tracks, half of that."""
    tau = stick_time(p, a)
    deficit = 0.5 * abs(a) * tau * tau
    return deficit, 0.5 * deficit


# -- what the odometry hides ------------------------------------------------------------------------


def sample_hold_lag(v, T_s, h):
    """The distance (m) a robot at speed v runs ahead when its controller tracks a pose sampled every T_s.

    The sample is taken at a communication point and held for the next T_s/h - 1
    steps, so the controller sees, on average, a pose (T_s - h)/2 old, and the robot
    settles where that pose is on the path: v (T_s - h)/2 ahead of it.
    """
    return v * (T_s - h) / 2.0


def slip_prediction(trajectory, chi, start, settle_time=0.0, step=1e-3):
    """Where slip takes a robot that tracks its odometry exactly: (max |p - p_d| over t >= settle_time, at the end).

    The odometry sees the tracks' travel, right in length (no slip along the tracks)
    and chi times too large in turn (it assumes b, the robot turns as if its track
    were chi b).  So if the odometry's pose follows the path, the robot's heading is
    theta_0 + (theta_path - theta_0)/chi and it moves at the path's speed along it:
    p' = v (cos theta, sin theta), from the start pose.  Integrated by the midpoint rule.
    """
    x, y, theta0 = start["x0"], start["y0"], start["theta0"]
    n = max(1, round(trajectory.period / step))
    dt = trajectory.period / n
    worst, last_heading, unwrapped = 0.0, theta0, theta0
    for k in range(n):
        tm = (k + 0.5) * dt
        _, _, heading = trajectory.pose(tm)
        unwrapped += (heading - last_heading + math.pi) % (2 * math.pi) - math.pi
        last_heading = heading
        v, _ = trajectory.body_velocity(tm)
        th = theta0 + (unwrapped - theta0) / chi
        x += v * math.cos(th) * dt
        y += v * math.sin(th) * dt
        t = (k + 1) * dt
        if t >= settle_time - 1e-12:
            xd, yd, _ = trajectory.pose(t)
            worst = max(worst, math.hypot(x - xd, y - yd))
    xd, yd, _ = trajectory.pose(trajectory.period)
    return worst, math.hypot(x - xd, y - yd)


# -- everything the benchmark and the report quote, from the plant's parameters -------------------------


def analysis(p=None, paths=("I", "II", "III"), time_scales=None, settle_time=20.0, chi=1.5, step=1e-3):
    """The numbers BENCHMARK.md's Rover 5 sections quote that come from the analysis, not the runs, as plain data.

    ``time_scales``: {path: s} the runs used.  ``chi``: the slip scenario's expansion factor.
    """
    from rover_models import odometry
    from rover_models.trajectories import make_trajectory, peak_wheel_demand, reference_start

    p = dynamics.DEFAULTS if p is None else p
    deg = math.degrees
    wc0, pm0 = phase_margin(p, motors=False)
    wc, pm = phase_margin(p)
    gain, lag = motor_lag(p, wc0)
    retuning = retuned_gains(p)
    omega_star = retuning["omega_star"]
    count = p["r"] * odometry.count_angle()
    out = {
        "motors": {"bandwidth_straight_rad_s": dynamics.speed_loop_bandwidth(p),
                   "bandwidth_turning_rad_s": dynamics.speed_loop_bandwidth(p, turning=True),
                   "tau_mech_s": dynamics.mechanical_time_constant(p), "V_bat_V": p["V_bat"],
                   "I_stall_A": p["V_bat"] / p["R"]},
        "paper": {"omega_n_rad_s": OMEGA_N_PAPER, "zeta": ZETA_PAPER,
                  "crossover_kinematic_rad_s": wc0, "phase_margin_kinematic_deg": deg(pm0),
                  "motor_gain_at_crossover": gain, "motor_lag_at_crossover_deg": -deg(lag),
                  "crossover_rad_s": wc, "phase_margin_deg": deg(pm),
                  "heading_overshoot_kinematic": heading_overshoot(p, motors=False),
                  "heading_overshoot": heading_overshoot(p)},
        "rule": {"pm_min_deg": PM_MIN_DEG, "omega_star_rad_s": omega_star,
                 "phase_margin_deg": deg(phase_margin(p, omega_star)[1]),
                 "heading_overshoot": heading_overshoot(p, omega_star),
                 "omega_star_over_bandwidth": omega_star / dynamics.speed_loop_bandwidth(p, turning=True),
                 "omega_star_with_odometry_rad_s": max_omega_n_sampled(p, odometry.SAMPLE_PERIOD),
                 "method": RETUNING_METHOD.format(pm=PM_MIN_DEG, omega=omega_star)},
        "retuning": {name: {"alpha": c["alpha"], "p_max_rad_s": c["p_max"]}
                     for name, c in retuning["controllers"].items()},
        "odometry": {"count_m": count, "T_s": odometry.SAMPLE_PERIOD, "step_s": step},
        "paths": {},
    }
    for path in paths:
        s = (time_scales or {}).get(path)
        if s is None:
            continue
        trajectory = make_trajectory(path, s)
        reversals = [{"t_s": t, "side": side, "accel_m_s2": a, "stick_s": stick_time(p, a),
                      "deficit_m": stick_displacement(p, a)[0], "displacement_m": stick_displacement(p, a)[1]}
                     for t, side, a in track_reversals(trajectory)]
        v_first, _ = trajectory.body_velocity(0.0)
        peak, _ = peak_wheel_demand(path, p["b"], s)
        worst, end = slip_prediction(trajectory, chi, reference_start(trajectory, p["b"]), settle_time)
        out["paths"][path] = {
            "reversals": reversals,
            "speed_m_s": v_first,
            "peak_track_speed_m_s": peak,
            "steady_voltage_at_peak_V": dynamics.steady_state(p, peak / p["r"])[1],
            "sample_hold_lag_m": sample_hold_lag(v_first, odometry.SAMPLE_PERIOD, step),
            "slip": {"chi": chi, "settled_max_error_m": worst, "end_error_m": end},
        }
    return out


# -- the report's section "On a real Rover 5" --------------------------------------------------------------

#: The benchmark's scenarios the section quotes, by the name the section gives each.
SECTION_SCENARIOS = {"kinematic": "nominal", "dynamic": "dynamic", "odometry": "odometry",
                     "dynamic_odometry": "dynamic-odometry", "slip": "slip"}
SECTION_PATHS = ("I", "II", "III")
#: The paper's controller with Table 1's gains, and its retuned variant (rover_cosim.benchmark.RETUNED).
PAPER_CONTROLLER = "IntegralController"
RETUNED_CONTROLLER = "IntegralController (retuned)"
#: Two numbers within this factor are "about the same" (as in rover_cosim.benchmark).
SAME = 1.1


def report_input(bench):
    """What the reproduction report keeps of the benchmark's results (docs/benchmark/results.json) for its section
    "On a real Rover 5": the settings, the Rover 5 analysis, the retuned gains and the cases of the scenarios in
    :data:`SECTION_SCENARIOS`, every controller; None when the benchmark has no ``dynamic`` scenario.

    :func:`section` computes the section's numbers from it (or from the benchmark's results themselves).
    """
    wanted = set(SECTION_SCENARIOS.values())
    if not any(s["name"] == "dynamic" for s in bench["scenarios"]) or "rover5" not in bench:
        return None
    return {"generated_by": bench["generated_by"], "rover_cosim_version": bench["rover_cosim_version"],
            "settings": bench["settings"], "rover5": bench["rover5"], "retuned": bench.get("retuned", {}),
            "controllers": bench["controllers"],
            "scenarios": [s for s in bench["scenarios"] if s["name"] in wanted],
            "cases": [c for c in bench["cases"] if c["scenario"] in wanted]}


def _case(results, scenario, controller, path):
    """{metrics..., motors...} of a complete case, or None."""
    case = next((c for c in results["cases"] if (c["scenario"], c["controller"], c["path"]) ==
                 (scenario, controller, path) and c["status"] == "complete"), None)
    if case is None:
        return None
    out = dict(case["metrics"])
    if "motors" in case:
        out.update(case["motors"], battery_limit_reached=case["motors"]["voltage_limited_fraction"] > 0)
    return out


def _summary(cases):
    """Over a controller's paths in one scenario: the worst max error, whether it tracks (into the tube and stays
    there) on every path, and on the motors the peaks; None when no path ran."""
    cases = [c for c in cases if c is not None]
    if not cases:
        return None
    out = {"worst_max_error_m": max(c["max_error_m"] for c in cases),
           "worst_settled_rms_error_m": max(c["settled_rms_error_m"] for c in cases),
           "tracks_on_every_path": len(cases) == len(SECTION_PATHS) and all(c["tube_time_s"] is not None
                                                                           for c in cases),
           "paths_tracked": [p for p, c in zip(SECTION_PATHS, cases) if c["tube_time_s"] is not None],
           "latest_tube_time_s": max((c["tube_time_s"] for c in cases if c["tube_time_s"] is not None),
                                     default=None)}
    if "max_voltage_V" in cases[0]:
        out.update(max_voltage_V=max(c["max_voltage_V"] for c in cases),
                   max_current_A=max(c["max_current_A"] for c in cases),
                   battery_limit_reached=any(c["battery_limit_reached"] for c in cases),
                   longest_hold_s=max(c["longest_hold_s"] for c in cases))
    return out


def section(results):
    """Every number of the report's section "On a real Rover 5", from the benchmark's results (or their
    :func:`report_input`), as structured data for the template.

    The paper's controller is the integral controller with Table 1's gains (:data:`PAPER_CONTROLLER`) in the
    tracking configuration at the benchmark's time scale (the printed guidance cannot track on any plant: the
    report's other sections); the retuned one is :data:`RETUNED_CONTROLLER`.  Keys:

    * ``rows``: per path, ``{"path", "reversals": track reversals a lap, SCENARIO: case, SCENARIO_retuned: case}``
      with SCENARIO a key of :data:`SECTION_SCENARIOS` and a case the benchmark's metrics (and motor metrics) or
      None when it did not run;
    * ``summary``: {SCENARIO[_retuned]: :func:`_summary`} for the paper's controller;
    * ``controllers``: on the motors, every controller the benchmark ran (published gains, then retuned):
      ``{"name", "controller" (the one it retunes, or itself), "retuned", "dynamic": summary, "dynamic_odometry":
      summary, "slip": summary}``; ``speedups``: the retuned laws that scale every pole by alpha, ``{"name",
      "alpha", "dynamic_over_published"}`` (worst max error on the motors, retuned over published);
    * ``motors``, ``paper``, ``rule``, ``odometry`` (the analysis, ``results["rover5"]``), ``stick`` (the longest
      hold R2 predicts at the paths' own rates, and the displacement it causes), ``slip_chi``, ``ratios``.
    """
    a = results["rover5"]
    rows = []
    for path in SECTION_PATHS:
        row = {"path": path, "reversals": len(a["paths"].get(path, {}).get("reversals", []))}
        for key, scenario in SECTION_SCENARIOS.items():
            row[key] = _case(results, scenario, PAPER_CONTROLLER, path)
            row[key + "_retuned"] = _case(results, scenario, RETUNED_CONTROLLER, path)
        rows.append(row)
    summary = {}
    for key in SECTION_SCENARIOS:
        for tag in ("", "_retuned"):
            summary[key + tag] = _summary([r[key + tag] for r in rows])
    controllers = []
    for name in results["controllers"]:
        per = {key: _summary([_case(results, SECTION_SCENARIOS[key], name, p) for p in SECTION_PATHS])
               for key in ("dynamic", "dynamic_odometry", "slip")}
        if per["dynamic"] is not None:
            base = results.get("retuned", {}).get(name, {}).get("controller")
            controllers.append({"name": name, "controller": base or name, "retuned": base is not None, **per})
    reversals = [r for p in SECTION_PATHS for r in a["paths"].get(p, {}).get("reversals", [])]
    # the other laws, retuned: every pole alpha times faster; their largest error on the motors against the published
    speedups = []
    by_name = {c["name"]: c for c in controllers}
    for c in controllers:
        base = by_name.get(c["controller"])
        alpha = a.get("retuning", {}).get(c["controller"], {}).get("alpha")
        if c["retuned"] and alpha is not None and base is not None and base["dynamic"]["worst_max_error_m"]:
            speedups.append({"name": c["controller"], "alpha": alpha, "dynamic_over_published":
                             c["dynamic"]["worst_max_error_m"] / base["dynamic"]["worst_max_error_m"]})

    def ratio(over, under):
        x, y = summary.get(over), summary.get(under)
        return x["worst_max_error_m"] / y["worst_max_error_m"] if x and y and y["worst_max_error_m"] else None

    slip = next((s for s in results["scenarios"] if s["name"] == "slip"), None)
    quiet = [r for r in rows if r["dynamic"] and not r["reversals"]]
    busy = [r for r in rows if r["dynamic"] and r["reversals"]]
    retuned_over = ratio("dynamic_retuned", "dynamic")
    return {
        # Table 1's crossover on the kinematic plant lies above the tracks' turning bandwidth
        "loop_faster_than_motors": a["paper"]["crossover_kinematic_rad_s"] > a["motors"]["bandwidth_turning_rad_s"],
        # retuned to omega*, the largest error is not 10 % smaller: the bandwidth is not what sets it
        "bandwidth_not_the_limit": retuned_over is not None and retuned_over > 1.0 / SAME,
        "quiet_paths": [r["path"] for r in quiet],
        "quiet_max_error_m": max((r["dynamic"]["max_error_m"] for r in quiet), default=None),
        "busy_paths": [r["path"] for r in busy],
        "busy_max_error_m": max((r["dynamic"]["max_error_m"] for r in busy), default=None),
        "count_mm": 1e3 * a["odometry"]["count_m"],
        "rows": rows, "summary": summary, "controllers": controllers, "speedups": speedups,
        "motors": a["motors"], "paper": a["paper"], "rule": a["rule"], "odometry": a["odometry"],
        "tube_m": results["settings"]["tube_m"], "settle_time_s": results["settings"]["settle_time_s"],
        "tau_paper_s": PUBLISHED[PAPER_CONTROLLER]["tau"], "gear_ratio": dynamics.GEAR_RATIO,
        "odometry_rate_hz": 1.0 / a["odometry"]["T_s"],
        "reversals_per_lap": max((r["reversals"] for r in rows), default=0),
        "stick": {"time_s": max((r["stick_s"] for r in reversals), default=None),
                  "displacement_m": max((r["displacement_m"] for r in reversals), default=None)},
        "slip_chi": slip["sets"].get("plant.chi") if slip else None,
        "ratios": {"dynamic_over_kinematic": ratio("dynamic", "kinematic"),
                   "retuned_over_dynamic": ratio("dynamic_retuned", "dynamic"),
                   "dynamic_odometry_over_dynamic": ratio("dynamic_odometry", "dynamic")},
        "source": {"generated_by": results["generated_by"], "rover_cosim_version": results["rover_cosim_version"]},
    }
