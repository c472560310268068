"""Skid-steer slip with the Rover 5's motors and odometry (scenario slip): what the slip does to the tracks.

The plant (``rover_models.dynamics``, eqs. S1 and D4) turns by the ICR model::

    v = r (w_R + w_L) / 2,      omega = r (w_R - w_L) / (chi b)                      (S1)

and the chassis' kinetic energy under (S1) puts its yaw inertia J on each track as::

    [M] = [[a + c + J_d, a - c], [a - c, a + c + J_d]],  a = m r^2 / 4,  c = J r^2 / (chi b)^2   (D4)

The loop is closed through the sprockets alone (SL1)
----------------------------------------------------
The controller sees the odometry's pose (OdometrySensor, ``rover_models.odometry`` O1-O3): dead-reckoned from
the counts n_j = floor(phi_j / dphi) with the nominal r and b, so a function of the sprocket angles phi_j only.
The tracks' equations (D1-D3: the motor, the driver, the friction, [M]) have the chassis' pose nowhere in them.
So the loop law -> drivers -> tracks -> counts -> odometry -> law is closed through (phi_L, phi_R), and the
robot's true pose (x, y, theta) is an output of it, not a part::

    chi enters the loop only through c = J r^2 / (chi b)^2                           (SL1)

Three consequences:

* The odometry's pose follows the path as it does without slip (scenario dynamic-odometry): the law asks for the
  path's own track speeds, v_r -/+ b omega_r / 2 with the nominal b, and a track reverses where that passes
  through zero (``rover5.track_reversals`` with b, not chi b), 4 times a lap on paths II and III, as there.  It is
  the robot that is off the path: it turns 1/chi of each turn the odometry sees (``rover5.slip_prediction``).
* The loop with slip is the loop without slip whose chassis has the yaw inertia J / chi^2: c(chi, J) =
  c(1, J / chi^2).  Equally, a slipping chassis of yaw inertia chi^2 J (:func:`inertia_restored`) has the loop of
  dynamic-odometry exactly, voltages, currents, holds and commands, whatever the robot's pose
  (tests/test_mechanisms_slip.py: the same to rounding over a lap).
* What slip changes on the tracks is that inertia: each track carries c, 1/chi^2 = 0.444 of it at chi = 1.5
  (:func:`yaw_inertia`), so the tracks' turning speed loop is faster (their turning mechanical time constant,
  ``rover_models.dynamics.mechanical_time_constant``, 26.1 -> 22.7 ms), and every mechanism of dynamic-odometry
  that has the tracks in it applies with that c: the hold counts of the loop from the lap's start
  (``odometry_holds.start_holds``, :func:`slip_holds`), the integral controller's steering loop against the
  counts' steps (``odometry_voltage.count_noise_voltage``, eqs. V5 and V6: its phase margin with the hold 17.0 ->
  20.7 deg, so a smaller resonance).  The models that have no track inertia in them (the held pose's share, eq.
  M2 of ``odometry_motors``; the commands' effort) predict what they predict without slip.

Nothing here runs an FMU: the models are called with the case's own plant parameters, chi in them.
"""
from rover_models import dynamics

from .odometry_holds import start_holds


def yaw_inertia(p):
    """c of eq. (D4) (kg m^2, at the sprocket): the share of the chassis' yaw inertia each track carries,
    J r^2 / (chi b)^2."""
    return p["J"] * p["r"] ** 2 / (p["chi"] * p["b"]) ** 2


def inertia_restored(p):
    """``p`` with the chassis' yaw inertia J chi^2: the slipping plant whose tracks carry the c of the plant without
    slip (eq. SL1), so that its loop, closed through the sprockets, is the loop without slip."""
    return {**p, "J": p["J"] * p["chi"] ** 2}


def turning_time_constant(p):
    """The tracks' turning mechanical time constant (s) with the plant's chi
    (``rover_models.dynamics.mechanical_time_constant``, turning)."""
    return dynamics.mechanical_time_constant(p, turning=True)


def slip_holds(p, trajectory, reversals, law, params, T_s, h, counts_per_rev, odometry_r, odometry_b, start, t_end):
    """The holds of the lap's loop from t = 0 with the plant's slip (``odometry_holds.start_holds`` with ``p``'s chi,
    run to ``t_end``, the run's stop time), counted as the benchmark's monitor counts them.

    Returns
    -------
    dict
        ``holds`` (both tracks, the lap), ``longest_s`` (the longest, in steps times h), ``per_reversal`` (the
        holds of each reversal of ``reversals``, its side).
    """
    per, every = start_holds(p, trajectory, reversals, law, params, T_s, h, counts_per_rev, odometry_r, odometry_b,
                             start, t_end=t_end)
    return {"holds": len(every), "longest_s": max((steps for _, steps, _ in every), default=0) * h,
            "per_reversal": [len(x) for x in per]}
