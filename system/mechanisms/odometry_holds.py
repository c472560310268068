"""The holds where a track reverses, with the Rover 5's odometry (scenario dynamic-odometry): one reversal closed loop.

Where a track's demand passes through zero, the track decelerates to rest and
static friction holds it (the deadband, R2 of ``rover_cosim.rover5``).  It
comes to rest with the voltage u ~ R i_c, i_c = tau_c / (eta N k_m), and
static friction holds no more than that (tau_s = tau_c), so at rest::

    held while  |u| <= U_s = R tau_s / (eta N k_m),    u = K_p v_c + K_i xi   (w = 0)   (H1)

and the held voltage falls, du/dt = K_p dv_c/dt + K_i v_c, at the command's
trend through zero: with a smooth command the track is held once, until u
reaches -U_s (R2).  Any *rise* of u while it is still near +U_s frees the
track forward again, and the next fall stops it again: a new hold.  On the
true pose (scenario dynamic) nothing makes u rise there, and each reversal is
one hold (or two, where a law's own reaction does).  With the odometry the
command has two kinds of rises (``rover_models.odometry``):

* the held pose: the law sees a pose sampled every T_s = N h and held, so its
  command ramps at S between samples and falls back by S T_s at each
  (``held_pose_ramp``), a rise of K_p |S| h every step while S is the rise's
  sign (eq. M3 of ``odometry_motors``, open loop);
* the counts: each track's count n_j = floor(phi_j / dphi) steps by one at
  each r dphi = 0.565 mm of track, and each step of either track's count
  moves the pose the law sees by r dphi / 2 along the track and turns it by
  r dphi / b; the law answers at once with a step of its wheel command, which
  the driver's K_p puts on the voltage.  The moving track (at 2 v ~ 0.1 m/s)
  steps its count by one or two in each sample period (1.9 on average at
  0.106 m/s), the held one not at all, so the pose the law sees turns by one
  or two counts' r dphi / b, unevenly, at each sample.

How many holds a reversal makes is then the number of sample periods in
which one of these rises, while u is still within its reach of +U_s, is big
enough, and that depends on the law's answer to a step of the pose (its
gains), on where the samples and the counts' steps fall against the
crossing, and on the controller's reaction to the hold itself (the held
track falls behind; the law pushes its command on, which shortens the dwell
near +U_s).  No closed form counts that; :func:`window_holds` (one reversal)
and :func:`lap_holds` (a lap) integrate it: the loop of one reversal as the runs have it, without FMUs,

* the plant's own equations (``rover_models.dynamics.DriveModel``, the
  FMU's), both tracks;
* the odometry's counts and sample-and-hold (``rover_models.odometry``: O1-O3,
  sampled at the steps k with floor(k h / T_s) new, as OdometrySensor does);
* the law's own discrete step (``rover_models.kanayama / pid / sliding_mode
  / control_law``: the functions the controller FMUs call), with the gains the
  case ran with, under the master's Gauss-Seidel order (sensor, controller,
  plant: the commands over [t_k, t_k+1] are the law's of the pose at t_k; the
  integral controller's are its integrators' states after its step, H2 of
  :func:`law_stepper`),

started ``lead`` s before the crossing on the reference (the true pose and
the odometry's pose at the reference's, the tracks in steady state at its
demands, the laws' integrators empty, each count at a fraction f of a count)
and run to ``tail`` s after it.  The sample grid's phase against the crossing
is the run's own (samples at the multiples of T_s from t = 0); the counts'
fractions at the start are not known without the run from t = 0 (the
tracking errors move them by a few tenths of a count), so the count is made
at the phases x phases fractions (i / phases, j / phases) of the two counts
(:func:`lap_holds`), and the prediction is the mean over them, with its
standard deviation, least and most.  Removing the
counts (counts 100 times finer) or the held pose (sampled every step) in
the same model shows which of the two makes each law's holds
(:func:`window_holds`, ``counts_per_rev`` and ``sampled``).

What it finds (tests/test_mechanisms_dynodo_holds.py)
------------------------------------------------------
* With the odometry exact (counts 100 times finer, sampled every step) the
  loop holds the track once a reversal, at every counts' fraction, as the
  true pose does; with only the held pose or only the counts it holds it
  more often: both make holds.
* The holds before the last one start one sample period apart: each sample
  of the held pose is a rise that frees the track (H1) while the voltage is
  within reach of U_s; the last, long one is R2's, shortened by the loop.
* With only the held pose the count does not depend on the counts'
  fractions, and it is the runs' (with counts 100 times finer) within 20 %
  at path II's first reversal for PID (retuned) and Kanayama (retuned): the
  held pose's part, with the controller's reaction, is predicted.
* With the Rover 5's counts the count of one reversal ranges widely over
  the counts' fractions at the window's start (PID (retuned): 5 to 24 at one
  reversal): where the counts' steps fall against the stop decides how many
  of the sample periods near the stop free the track.  A lap's measured count
  is one draw of that; the prediction is the mean over the fractions with
  its standard deviation (the reversals taken as independent).  Where a
  run's count lies far above the mean at every reversal (Kanayama (retuned):
  about 12 a reversal in the run, 6 in the model, whatever the lead, 0.5 to
  2 s), the window, started on the reference, misses what the run has
  accumulated since the lap's start.
* Run from the lap's start as the run is (:func:`start_holds`: the plant at
  the case's start, the sprockets at angle 0, the odometry dead-reckoning from
  there: one run, nothing to guess), the loop makes the runs' lap counts,
  exactly for the 8 controllers on path II, Kanayama (retuned)'s 47 among them
  (the window: 23 +- 8).  For the integral controller only with its command
  as its FMU hands it to the plant (H2, the states at t_k+1): with the states
  at t_k, a step behind, no reversal's holds are the run's (Integral, path II:
  3, 7, 2, 3 a reversal against the run's 2, 5, 5, 5), and the lap's 16 and 8
  (Integral (retuned)) against the measured 17 and 7; with them every hold of
  the lap starts at the run's step and lasts as many steps.  Its odometry's drift since the start is what the
  window lacks: set the odometry's pose to the true pose 2 s before each
  crossing (``true_pose_at``; the counts' phases kept) and the same loop
  gives 23, the window's.  A reversal's count is sensitive to that state: a
  third of a count's fraction at the lap's start moves Kanayama (retuned)'s
  lap between 42 and 50 (9 fractions, mean 46), and its second reversal
  between 8 and 17.
* The same run's longest hold (:func:`longest_hold`) is the run's, to the step, for the 8 controllers on paths
  II and III.  Paths II and III are each other's reflection in y = x, and for most controllers the two runs hold
  the tracks alike; for PID (retuned) the longest is 0.220 s on II and 0.177 s on III in the runs and in the loop
  alike: the first two reversals' holds are the same on both, the last two (after some 53 s of dead reckoning)
  are not.  The reflection is exact in real arithmetic but not in floating point (theta0 = pi/2 against
  4.3e-17 rad, x and y swapped through cos and sin), and a hold's length depends on where the counts' steps fall
  against the stop (above), so a difference of rounding size, carried round the lap, parts the mirrored runs'
  late holds: the loop is that sensitive (PID (retuned), path II: the start's x moved by 1e-12 m makes the lap's
  44 holds 31 and its longest 0.220 s 0.246 s).  On II the longest is the right track's at the third reversal
  (61.07 s), where III's left track is held 0.129 s at most; on III the left track's at the fourth (63.59 s).
"""
import math

from rover_models import control_law, dynamics, kanayama, odometry, pid, sliding_mode
from rover_models.kinematics import saturate

#: The laws the window model steps, by their name in ``benchmark.MECHANISM_LAWS``.
LAWS = ("kanayama", "pid", "sliding_mode", "integral")
#: The window (s): started this long before the crossing, as long as the reversals 2.5 s apart on paths II and III
#: allow (the PID's cross-track loop, -8 1/m x 0.053 m/s there, is slower still: its start is not wholly forgotten),
#: run this long after it (R2's hold is about 0.4 s); holds are counted from BEFORE s before the crossing (the
#: first of them come up to about 0.15 s before it).
LEAD, TAIL, BEFORE = 2.0, 0.8, 0.3


def law_stepper(law, params, lag=0):
    """The law's own discrete step as the controller FMU calls it, with the case's parameters ``params``.

    Returns ``(start, step)``: ``start(v_L, v_R)`` resets the law's states (integrators empty; the integral
    controller's commands z4, z5 at the wheel speeds), ``step(pose, ref, h)`` returns the wheel commands the plant
    is stepped with over [t_k, t_k+1] for the pose the law sees and the reference ``(x_d, y_d, xdot_d, ydot_d,
    xddot_d, yddot_d)`` at t_k, and advances the states to t_k+1.

    The commands are the controller FMU's outputs after its step at t_k, which the master's Gauss-Seidel order
    (sensor, controller, plant) hands the plant.  The laws with direct feed-through output the law of the pose at
    t_k; the integral controller has none: its outputs are its integrators' states (eq. 20-21), and after its step
    they are the new ones::

        z_k+1 = clamp(z_k + h u(z_k, pose_k, ref_k), v_max),    (v_L, v_R) over [t_k, t_k+1] = (z5, z4)_k+1    (H2)

    ``lag=1`` (integral law only) returns the states before the step, z_k, instead: the command a step behind the
    runs' (how this model stepped it before; kept to show what that step is worth).
    """
    if lag not in (0, 1) or (lag and law != "integral"):
        raise ValueError(f"lag must be 0, or 1 for the integral law, got {lag!r} for {law!r}")
    g = dict(params)
    b, v_max = g["b"], g["v_max"]
    state = {}

    if law == "kanayama":
        def start(v_L, v_R):
            return None

        def step(pose, ref, h):
            return kanayama.wheel_commands(*pose, *ref, g["K_x"], g["K_y"], g["K_theta"], b, v_max)[:2]
    elif law == "pid":
        def start(v_L, v_R):
            state["xi"] = (0.0, 0.0)

        def step(pose, ref, h):
            v_L, v_R, xi_x, xi_y = pid.controller_step(*pose, *ref, *state["xi"], h, g["Kp_x"], g["Ki_x"],
                                                       g["Kp_y"], g["Ki_y"], g["Kd_y"], b, v_max)
            state["xi"] = (xi_x, xi_y)
            return v_L, v_R
    elif law == "sliding_mode":
        def start(v_L, v_R):
            state["s"] = None

        def step(pose, ref, h):
            v_L, v_R, state["s"] = sliding_mode.controller_step(
                *pose, *ref, state["s"], h, g["lambda_x"], g["k_x"], g["phi_x"], g["k_y"], g["lambda_theta"],
                g["k_theta"], g["phi_theta"], b, v_max, g.get("anti_windup", sliding_mode.ANTI_WINDUP_REINIT))
            return v_L, v_R
    elif law == "integral":
        def start(v_L, v_R):
            state["z"] = (saturate(v_R, v_max), saturate(v_L, v_max))      # z4 = v_R, z5 = v_L

        def step(pose, ref, h):
            z4, z5 = state["z"]
            u1, u2, _, _ = control_law.controller_rates(z4, z5, *pose, *ref, g["guidance"], g["law"], g["omega_n"],
                                                        g["zeta"], g["tau"], g["v_des"], g["k_p"], b, v_max)
            state["z"] = control_law.integrator_step(z4, z5, u1, u2, h, v_max)
            return (z5, z4) if lag else state["z"][::-1]                   # H2: the states at t_k+1 (lag: at t_k)
    else:
        raise ValueError(f"law must be one of {', '.join(LAWS)}, got {law!r}")
    return start, step


def _count_holds(model, t, holds, current):
    """After a step ending at ``t``: extend each held track's hold by a step, or open one, in ``holds``
    ([start, steps, side] lists); ``current`` is each side's open hold's index or None, updated in place."""
    for j, name in enumerate("LR"):
        if model.x[dynamics.W_ + j] == 0.0:
            if current[j] is None:
                current[j] = len(holds)
                holds.append([t, 0, name])
            holds[current[j]][1] += 1
        else:
            current[j] = None


def window_holds(p, trajectory, t_cross, law, params, T_s, h, counts_per_rev, odometry_r, odometry_b,
                 fractions=(0.0, 0.0), lead=LEAD, tail=TAIL, sampled=True, side=None, before=BEFORE):
    """Holds (both tracks) from ``lead`` s before ``t_cross`` to ``tail`` s after it, in the loop of one reversal.

    Parameters
    ----------
    p : dict
        The plant's parameters (``rover_models.dynamics``: the case's).
    trajectory : rover_models.trajectories.Trajectory
        The path at its time scale.
    t_cross : float
        Where the track's demand passes through zero (s: ``rover5.track_reversals``).
    law, params
        The law (:data:`LAWS`) and the controller's parameters as the case ran them.
    T_s, h : float
        The odometry's sample period and the communication step (s); ``sampled=False`` samples every step.
    counts_per_rev, odometry_r, odometry_b : float
        The odometry's counts per sprocket revolution and its nominal r and b (m).
    fractions : (float, float)
        Each track's count's fraction of a count at the start.
    lead, tail : float
        The window, s.

    Returns
    -------
    list of (float, int, str)
        (t s, steps held, side "L"/"R") of each hold, a hold being a step at whose end a track is at rest
        after one at which it was not, as ``monitors.MotorBenchmarkMetrics`` counts them.
    """
    n_levels = max(1, round(T_s / h)) if sampled else 1
    k0 = n_levels * math.floor((t_cross - lead) / (n_levels * h))    # a sample instant: the run's grid
    k1 = round((t_cross + tail) / h)
    dphi = odometry.count_angle(counts_per_rev)
    b = p["b"]
    t0 = k0 * h
    x_d, y_d, heading = trajectory.pose(t0)
    v, omega = trajectory.body_velocity(t0)
    demand = (v - 0.5 * b * omega, v + 0.5 * b * omega)
    model = dynamics.DriveModel(p)
    model.start(x_d, y_d, heading, *demand)
    for j, f in enumerate(fractions):
        model.x[dynamics.P_ + j] = (1000.0 + f) * dphi            # any whole count, and the fraction f
    start, step = law_stepper(law, params)
    start(*demand)
    # the odometry's pose at its sample at t0: the true pose less the counts' fractions (O1: floor)
    pose_seen = odometry.dead_reckon((x_d, y_d, heading), -fractions[0], -fractions[1], odometry_r, odometry_b,
                                     counts_per_rev)
    counts = [odometry.count(model.x[dynamics.P_ + j], counts_per_rev) for j in (0, 1)]
    sample = odometry.sample_index(t0, T_s) if sampled else k0
    holds, current = [], [None, None]
    for k in range(k0, k1):
        t = k * h
        index = odometry.sample_index(t, T_s) if sampled else k
        if index > sample:                                     # OdometrySensor.step at t_k: counts of t_k
            sample = index
            pose_seen, counts = odometry_sample(model, pose_seen, counts, counts_per_rev, odometry_r, odometry_b)
        commands = step(pose_seen, trajectory.evaluate(t), h)
        model.step(commands, h)
        _count_holds(model, t + h, holds, current)
    return [tuple(x) for x in holds if x[0] >= t_cross - before and (side is None or x[2] == side)]


def odometry_sample(model, pose_seen, counts, counts_per_rev, odometry_r, odometry_b):
    """OdometrySensor.step at a sample, on the plant model ``model``: (the pose dead-reckoned on from ``pose_seen``
    by each track's counts since ``counts``, the counts now)."""
    now = [odometry.count(model.x[dynamics.P_ + j], counts_per_rev) for j in (0, 1)]
    return odometry.dead_reckon(pose_seen, now[0] - counts[0], now[1] - counts[1], odometry_r, odometry_b,
                                counts_per_rev), now


def lap_holds(p, trajectory, reversals, law, params, T_s, h, counts_per_rev, odometry_r, odometry_b, phases=3,
              lead=LEAD, tail=TAIL, sampled=True):
    """The holds a lap makes, predicted: each reversal's loop (:func:`window_holds`) for the phases x phases
    fractions (i / phases, j / phases) of the two counts at its window's start, summed over the ``reversals``
    (``rover5.track_reversals``: (t, side, rate)).

    Returns
    -------
    dict
        ``mean`` (the sum of each reversal's mean over the fractions), ``sd`` (the lap's standard deviation over
        the fractions, the reversals' counts taken as independent), ``least``, ``most`` (the sums of each
        reversal's least and most), ``per_reversal`` (each reversal's counts), ``phases``, ``lead_s``, ``tail_s``.
    """
    grid = [(i / phases, j / phases) for i in range(phases) for j in range(phases)]
    per = []
    for t, side, _ in reversals:
        per.append([len(window_holds(p, trajectory, t, law, params, T_s, h, counts_per_rev, odometry_r, odometry_b,
                                     f, lead, tail, sampled, side)) for f in grid])
    means = [sum(c) / len(c) for c in per]
    var = sum(sum((x - m) ** 2 for x in c) / len(c) for c, m in zip(per, means))
    return {"mean": sum(means), "sd": math.sqrt(var), "least": sum(min(c) for c in per),
            "most": sum(max(c) for c in per), "per_reversal": per, "phases": phases, "lead_s": lead, "tail_s": tail}


def start_holds(p, trajectory, reversals, law, params, T_s, h, counts_per_rev, odometry_r, odometry_b, start,
                t_end=None, tail=TAIL, before=BEFORE, true_pose_at=(), parts=(0, 1, 2), lag=0):
    """The holds of the lap's loop from t = 0, as the run starts it: one run, no counts' fractions to guess.

    The loop of :func:`window_holds` (the plant's equations, the odometry's counts and sample-and-hold, the law's
    own step, Gauss-Seidel), but started where the run starts: the plant at ``start = (x0, y0, theta0, v_L0,
    v_R0)`` (the case's plant parameters), each track in steady state at its speed, each sprocket at angle 0 (so
    the counts' fractions are 0 at t = 0, as the plant FMU's phi_L, phi_R), the odometry's pose the true start
    pose, sampled at the multiples of T_s from t = 0 (OdometrySensor), the law's states at their start.  From
    there the counts' phases and the odometry's dead-reckoning drift are the run's own, accumulated since the
    lap's start, not a window's guess.

    Returns
    -------
    list of list of (float, int, str)
        Per reversal of ``reversals`` ((t, side, rate)), the holds of its side from ``before`` s before its crossing
        to ``tail`` s after it; the loop runs to ``t_end`` (default: ``tail`` s after the last crossing); and every
        hold of the run, both tracks.  ``true_pose_at``: times (s) at whose first sample the odometry's pose is set
        to the true pose (its dead-reckoning drift removed, the counts' phases kept); ``parts``: which of (x, y,
        theta) are set (default all); ``lag``: :func:`law_stepper`'s (1: the integral controller's command a step
        behind the run's, eq. H2).
    """
    x0, y0, th0, v_L0, v_R0 = start
    if t_end is None:
        t_end = max(t for t, _, _ in reversals) + tail
    model = dynamics.DriveModel(p)
    model.start(x0, y0, th0, v_L0, v_R0)
    begin, step = law_stepper(law, params, lag)
    begin(v_L0, v_R0)
    pose_seen = (x0, y0, th0)
    counts = [odometry.count(model.x[dynamics.P_ + j], counts_per_rev) for j in (0, 1)]
    sample = 0
    resets = sorted(true_pose_at)
    holds, current = [], [None, None]
    for k in range(round(t_end / h)):
        t = k * h
        index = odometry.sample_index(t, T_s)
        if index > sample:
            sample = index
            pose_seen, counts = odometry_sample(model, pose_seen, counts, counts_per_rev, odometry_r, odometry_b)
            if resets and t >= resets[0]:
                resets.pop(0)
                pose_seen = tuple(model.pose[i] if i in parts else pose_seen[i] for i in range(3))
        model.step(step(pose_seen, trajectory.evaluate(t), h), h)
        _count_holds(model, t + h, holds, current)
    return [[tuple(x) for x in holds if x[2] == side and t - before <= x[0] <= t + tail]
            for t, side, _ in reversals], [tuple(x) for x in holds]


def longest_hold(per, every, h):
    """The longest hold of :func:`start_holds`'s lap, in steps times ``h`` as the benchmark measures it.

    Parameters
    ----------
    per, every
        :func:`start_holds`'s two lists: each reversal's holds of its side, and every hold of the run.
    h : float
        The communication step, s.

    Returns
    -------
    dict
        ``longest_s`` (0 without holds), ``t_s`` (its first held step's end, s) and ``side`` ("L"/"R") of the
        longest hold (the first of equals), ``reversal`` (the index in ``per`` of the reversal whose window holds
        it, or None), ``per_reversal_s`` (each reversal's longest, s; 0 for a reversal without holds).
    """
    if not every:
        return {"longest_s": 0.0, "t_s": None, "side": None, "reversal": None,
                "per_reversal_s": [0.0 for _ in per]}
    t, steps, side = max(every, key=lambda x: (x[1], -x[0]))
    where = next((i for i, x in enumerate(per) if (t, steps, side) in x), None)
    return {"longest_s": steps * h, "t_s": t, "side": side, "reversal": where,
            "per_reversal_s": [max((s for _, s, _ in x), default=0) * h for x in per]}
