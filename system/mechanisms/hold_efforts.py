"""The wheel effort on the motors (scenario dynamic): what the holds add to the path's own.

The benchmark's effort (``rover_cosim.monitors``) is, over the steps j of a run, with the plant's applied wheel
speeds v_L, v_R at the samples t_j = j h::

    E = sum_{j=2..n} ((v_L,j - v_L,j-1)^2 + (v_R,j - v_R,j-1)^2) / h  ~  integral (a_L^2 + a_R^2) dt      (E2)

the integral of the tracks' squared accelerations.  A robot on the path needs the path's own wheel speeds
v_r -/+ b omega_r / 2, whose (E2) is the path's effort (E1 of :mod:`.efforts`, :func:`.efforts.path_effort`:
5.56e-02 m^2/s^3 a lap on paths II and III).  On the motors every controller's runs spend more there, 2 to 9
times that: where a track reverses, static friction holds it at rest while its command runs on, and the loop
frees it (eq. H3 of :mod:`.retune_holds`) toward a command already 1.7 to 10.5 times the path's demand then; the
freed track accelerates from rest to catch it within its speed loop's time, far faster than the path's own
rate, and a fast law (the retuned sliding mode) brings the command back through zero and the track to rest once
more.  Each such catch is a large a^2 over a short time, and it is those, not the path, that set the effort.

:func:`lap_effort` takes the tracks' speeds r w_L, r w_R at the steps from the solution of the loop with the
tracks' motors, PI drivers and stick-slip (:func:`.retune_holds.hold_lap`, eqs. H1 and H2, which gives the runs'
holds and RMS errors) and sums (E2) over them: every run's effort on paths II and III within 6 % (the retuned
sliding mode's is the farthest: its command, held for a step in the runs, moves a freed track by steps).  With the
friction removed (tau_c = tau_s = 0: no hold) the same loop's (E2), and a run's, is the path's own (E1) within 1 %:
the holds are what the efforts add (tests/test_mechanisms_hold_efforts.py).

:func:`track_speeds` asks ``hold_lap`` for the tracks' speeds at the steps (``tracks=True``) and checks them at
t = 0 against the path's own speeds, where ``hold_lap`` starts the tracks.  What it leaves out against the runs
is ``hold_lap``'s: the controller's and the plant's sampling (the command is held for h in the runs, continuous
here).
"""
import numpy as np

from .laws import reference, trajectory_of
from .retune_holds import hold_lap

#: A track's speed at t = 0 from the loop "is" the path's own within this (m/s).
START_TOL = 1e-9


def track_speeds(path, time_scale, law, gains, p, settle_time, step=1e-3, stop_time=None):
    """The tracks' speeds at the steps t_j = j ``step`` of :func:`.retune_holds.hold_lap`'s loop (its parameters).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, numpy.ndarray, dict)
        t_j (s), v_L,j and v_R,j (m/s: r w at the steps), and ``hold_lap``'s own findings.

    Raises
    ------
    RuntimeError
        When the solution's samples are not the step grid, or its tracks at t = 0 are not the path's own speeds
        (``hold_lap`` has changed).
    """
    found = hold_lap(path, time_scale, law, gains, p, settle_time, step, stop_time, tracks=True)
    t, v_L, v_R = found.pop("tracks")
    stop = trajectory_of(path, time_scale).period if stop_time is None else stop_time
    grid = np.arange(0, round(stop / step) + 1) * step
    if t.shape != grid.shape or np.abs(t - grid).max() > 1e-9 * max(1.0, stop):
        raise RuntimeError(f"path {getattr(path, 'name', path)}, {law}: hold_lap's tracks are not sampled at the "
                           f"{len(grid)} steps of {step} s (got {len(t)} samples)")
    b = p["b"]
    v0, w0 = reference(trajectory_of(path, time_scale), 0.0)
    if abs(v_L[0] - (v0 - 0.5 * b * w0)) > START_TOL or abs(v_R[0] - (v0 + 0.5 * b * w0)) > START_TOL:
        raise RuntimeError(f"path {getattr(path, 'name', path)}, {law}: hold_lap's tracks at t = 0 are not at the "
                           f"path's speeds ({v_L[0]:.6g}, {v_R[0]:.6g} m/s)")
    return t, v_L, v_R, found


def speeds_effort(v_L, v_R, step):
    """(E2) of the wheel speeds at the samples j = 0 .. n, from j = 1 on, as ``monitors.BenchmarkMetrics`` sums
    it (the first sample, t0, has no applied speed in a run), m^2/s^3."""
    v_L, v_R = np.asarray(v_L, dtype=float), np.asarray(v_R, dtype=float)
    return float((np.diff(v_L[1:]) ** 2 + np.diff(v_R[1:]) ** 2).sum() / step)


def lap_effort(path, time_scale, law, gains, p, settle_time, step=1e-3, stop_time=None, friction=True):
    """(E2) of the tracks' speeds in :func:`.retune_holds.hold_lap`'s loop over the lap (its parameters).

    ``friction=False`` removes the tracks' friction (tau_c = tau_s = 0: no hold), which leaves the path's own
    effort (E1) and the laws' own answers to the tracks' lag.

    Returns
    -------
    dict
        ``effort_m2_s3``, ``holds`` (hold_lap's count), ``steps`` (n).
    """
    plant = p if friction else dict(p, tau_c=0.0, tau_s=0.0)
    t, v_L, v_R, found = track_speeds(path, time_scale, law, gains, plant, settle_time, step, stop_time)
    return {"effort_m2_s3": speeds_effort(v_L, v_R, step), "holds": found["holds"], "steps": len(t) - 1}
