"""The peak currents of the retuned PID and sliding mode with the odometry in the loop (scenario dynamic-odometry):
where each run's peak comes, and the closed loop that predicts it.

The current at a step (I1)
--------------------------
With L/R = 0.35 ms against the 1 ms step the motor current is the voltage's across R less the back-EMF (eq. V3 of
``odometry_voltage``)::

    i_j = (u_j - k_m N w_j) / R = i_c + (u_j - u_ss(r w_j)) / R,    u_ss(v) = R i_c + k_m N v / r          (I1)

(i_c = tau_c / (eta N k_m) = 1.0 A, the current that carries the friction), so a run's peak current is the step at
which a driver's voltage stands highest above the steady voltage of its track's speed *at that step*.  The held
pose's sawtooth (M2 of ``odometry_motors``) makes each wheel command ramp at S for T_s = 10 ms and fall back at each
sample; the track follows only part of it (its speed loop, about 60 rad/s, behind a 20 ms motor), so the current
peaks at the sawtooth's top step, just before a sample, with the voltage at or just below the battery's V_bat and
the track slower than it will be: i = (V_bat - k_m N w)/R is larger the slower the track is there.

What the open-loop model leaves out
-----------------------------------
``odometry_voltage.voltage_run`` drives the tracks open loop with the law's commands for a robot on the path (its
peak taken about the path's top wheel speed; ``start_run`` at the lap's start).  For the retuned PID and sliding
mode the runs' peaks are higher (1.74 A against 1.66 A, 1.47 A against 1.36 A), for two reasons the closed loop has
and the open loop has not:

* the counts' steps *through the loop*: the pose the odometry reports is short of the robot by a fraction of a
  count on each track, new at every sample (V2).  Open loop that is a step of the law's command on a robot that
  stays on the path; closed, the robot answers it, the law answers the robot, and the retuned gains (the PID's
  Kp_x = 81.5 1/s, Kp_y = 1.3e4 1/m^2; the sliding mode's layers) make the commands swing further than the open
  loop's (path II, about 58.5 s: the retuned PID's left command spans 0.03 to 0.22 m/s within 0.5 s, the open
  loop's 0.13 m/s).  A larger swing reaches the battery at a lower track speed, and (I1) gives a larger current.
  With counts 100 times finer the closed loop's peak falls to the open-loop model's;
* where on the lap: the current's peak comes where the sawtooth's top reaches the battery with the track slow, not
  where the voltage is highest.  The retuned PID's on path II comes 58.5 s into the lap, where the path's left
  track runs at 0.117 m/s (its top speed is 0.25 m/s), not at the start and not where a track reverses (5.3, 7.9,
  61.1 and 63.6 s); the retuned sliding mode's on path I at the start, 80 ms in: the robot starts on the path,
  not the odometry's lag L ahead of it (V4), the law first pushes the commands up, the robot gains L within about
  50 ms, the commands fall below the path's, the inner track slows (0.218 to 0.19 m/s), and the next step at the
  battery finds it slow.  Started with the odometry L behind the robot (nothing to gain) the start's peak falls
  below the rest of the lap's (1.39 A against 1.42 A).  The retuned PID's peak on path III comes at the start too
  (0.1 s), but not for that reason: the start's lead removed, its start peaks as high.

The model (:func:`loop_currents`)
---------------------------------
So the prediction is the closed loop itself, run from the lap's start as the run is: the loop of
``odometry_holds.start_holds``, whose holds are the runs' (RoverPlantDynamic's equations,
``rover_models.dynamics.DriveModel``; the odometry's counts and sample-and-hold, ``rover_models.odometry``; the
law's own discrete step, ``odometry_holds.law_stepper``; the master's Gauss-Seidel order: the commands over
[t_k, t_k+1] are the law's of the pose sampled at t_k), from the case's start pose and speeds, each step's
currents read after the step, as the benchmark's monitor reads them.  It returns the peak current, the step it
comes at and that step's voltage, track speed and the path's speed of that track, so that (I1) splits the peak
into the friction current and the voltage's excess over the track's steady voltage.  ``counts_per_rev`` 100 times
the Rover 5's removes the counts' steps (the held pose kept); ``seen_lead`` starts the odometry L behind the robot
(the start's lead removed); ``T_s = h`` removes the held pose.
"""
import math

from rover_models import dynamics, odometry

from .odometry_holds import law_stepper, odometry_sample


def steady_voltage(p, speed):
    """u_ss (V), eq. (I1): the voltage a track moving steadily at ``speed`` (m/s) needs, R i_c + k_m N v / r."""
    return dynamics.steady_state(p, speed / p["r"])[1]


def current_at(p, voltage, speed):
    """i (A), eq. (I1): i_c + (u - u_ss(v)) / R, the current of a motor at ``voltage`` (V) whose track runs at
    ``speed`` (m/s), its inductance aside."""
    return (voltage - steady_voltage(p, speed)) / p["R"] + dynamics.steady_state(p, speed / p["r"])[0]


def loop_currents(p, trajectory, law, params, T_s, h, counts_per_rev, odometry_r, odometry_b, start, t_end,
                  spans=(), seen_lead=0.0):
    """The closed loop from the lap's start to ``t_end`` (s), as the run starts it: its peak current and where.

    Parameters
    ----------
    p : dict
        The plant's parameters (``rover_models.dynamics``: the case's).
    trajectory : rover_models.trajectories.Trajectory
        The path at its time scale.
    law, params
        The law (``odometry_holds.LAWS``) and the controller's parameters as the case ran them.
    T_s, h : float
        The odometry's sample period and the communication step (s); ``T_s = h`` samples every step.
    counts_per_rev, odometry_r, odometry_b : float
        The odometry's counts per sprocket revolution and its nominal r and b (m).
    start : tuple
        (x0, y0, theta0, v_L0, v_R0): the plant's start pose and track speeds.
    t_end : float
        How long to run (s): a lap, or a part of one.
    spans : sequence of (float, float)
        Intervals (s, by the step's end) whose own peak current is also returned (e.g. the lap's start, the rest).
    seen_lead : float
        The odometry's start pose this far (m) behind the true start pose along its heading, as the robot settles
        ahead of its odometry (M1's lag L), so that the start has no lead to gain (default 0: the run's start).

    Returns
    -------
    dict
        ``peak_A`` and, at that step, ``t_s`` (its end), ``side`` ("L"/"R"), ``voltage_V``, ``speed_m_s`` (the
        track's), ``need_m_s`` (the path's speed of that track), ``steady_V`` (u_ss of the track's speed, I1),
        ``i1_A`` (I1 from that voltage and speed); ``spans``: the peak current of each of ``spans``.
    """
    x0, y0, th0, v_L0, v_R0 = start
    model = dynamics.DriveModel(p)
    model.start(x0, y0, th0, v_L0, v_R0)
    begin, step = law_stepper(law, params)
    begin(v_L0, v_R0)
    pose_seen = (x0 - seen_lead * math.cos(th0), y0 - seen_lead * math.sin(th0), th0)
    counts = [odometry.count(model.x[dynamics.P_ + j], counts_per_rev) for j in (0, 1)]
    sample = 0
    best = {"peak_A": -1.0}
    span_peaks = [0.0 for _ in spans]
    for k in range(round(t_end / h)):
        t = k * h
        index = odometry.sample_index(t, T_s)
        if index > sample:                                     # OdometrySensor.step at t_k: counts of t_k
            sample = index
            pose_seen, counts = odometry_sample(model, pose_seen, counts, counts_per_rev, odometry_r, odometry_b)
        commands = step(pose_seen, trajectory.evaluate(t), h)
        model.step(commands, h)
        x = model.x
        for j in (0, 1):
            i = abs(x[dynamics.I_ + j])
            if i > best["peak_A"]:
                best = {"peak_A": i, "t_s": t + h, "side": "LR"[j], "voltage_V": abs(model.voltage(j, commands[j])),
                        "speed_m_s": abs(p["r"] * x[dynamics.W_ + j])}
            for n, (a, z) in enumerate(spans):
                if a <= t + h <= z and i > span_peaks[n]:
                    span_peaks[n] = i
    v, omega = trajectory.body_velocity(best["t_s"])
    best["need_m_s"] = v + (0.5 if best["side"] == "R" else -0.5) * p["b"] * omega
    best["steady_V"] = steady_voltage(p, best["speed_m_s"])
    best["i1_A"] = current_at(p, best["voltage_V"], best["speed_m_s"])
    best["spans"] = span_peaks
    return best
