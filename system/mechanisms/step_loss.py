"""What the integral controller leaves when its sampled steering loop is unstable (scenario h20).

At ω_n h beyond the stability bound (:func:`rover_cosim.mechanisms.max_stable_step`) the heading error is
multiplied by a root of modulus > 1 at every step, so within a few steps the controller's wheel states, which are
its commands, sit at the limits and swap between them. Two consequences follow without a model of the loop:

**The robot goes nowhere** (P1).  Wheel commands that swap between +v_max and -v_max from step to step move the
robot back and forth by v_max h at most and turn it on the spot; it does not follow the path.  If it stayed at its
start point p_0 = p_d(0) the tracking error would be the path's own distance from the start,

    e_park(t) = |p_d(t) - p_d(0)|,                                                                   (P1)

and a robot that wanders d from its start has an error within d of it (the triangle inequality), so (P1) predicts
the settled RMS and largest errors as long as the robot's wander is small against the path's extent.

**The effort is a bound's** (P2).  The effort sums (Δu)²/h over the steps for both wheels; a command limited to
±v_max changes by at most 2 v_max in a step, so over N steps

    effort <= 2 (2 v_max)² / h · N,                                                                  (P2)

reached when both commands swap sides at every step.  The runs' share of that bound is the share of the swaps.
"""
import math

import numpy as np

from .laws import trajectory_of


def parked_error(path, time_scale, settle_time, stop_time, step):
    """(P1): the RMS and largest of |p_d(t) - p_d(0)| over the samples t_j = j h in [settle_time, stop_time], m.

    Returns
    -------
    dict
        ``rms_m``, ``max_m``.
    """
    trajectory = trajectory_of(path, time_scale)
    x0, y0 = trajectory.evaluate(0.0)[:2]
    ts = np.arange(math.ceil(settle_time / step - 1e-9), math.floor(stop_time / step + 1e-9) + 1) * step
    d = np.array([math.hypot(x - x0, y - y0) for x, y in (trajectory.evaluate(t)[:2] for t in ts)])
    return {"rms_m": float(np.sqrt(np.mean(d ** 2))), "max_m": float(d.max())}


def swap_effort_bound(v_max, step, stop_time):
    """(P2): the largest effort two commands within ±``v_max`` can make over a run of ``stop_time`` s at steps of
    ``step``, m²/s³ (the first change left out, as the effort leaves it out)."""
    steps = int(round(stop_time / step)) - 1
    return 2.0 * (2.0 * v_max) ** 2 / step * steps
