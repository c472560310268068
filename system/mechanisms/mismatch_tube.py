"""When each run on the mismatched plant last leaves the 1 cm tube (scenario mismatch).

The benchmark's time into the tube is (j + 1) h for the last sample j at which
e_j = |p - p_d| exceeds the tube (0 when none does, no time when the last one
does: ``rover_cosim.monitors.BenchmarkMetrics``).  The same solution that
predicts the settled errors predicts it:

* Kanayama, the PID and sliding mode: the error equations of
  :mod:`.mismatch_laws` (the exact error kinematics with the robot's own
  v_p = a_v v + c_v omega, omega_p = a_w omega + c_w v), solved from e = 0 (the
  reference start) and sampled at every step t_j = j h from t_j = 0, not only
  after the settling window (:func:`law_tube_time`);
* the integral controller: its quasi-static steady error along the track
  (:func:`rover_cosim.mechanisms.mismatch.mismatch_error`)::

      e(t) = (1 + tau k_p) dv(t) / k_p,   dv = (z4 + z5)/2 - v_r,
      z4 = (v_r + b_p omega_r/2) / k_R,   z5 = (v_r - b_p omega_r/2) / k_L

  at every step (:func:`integral_tube_time`).  From the reference start the
  error rises from 0 to it at the guidance's rate k_p; e(t) is what it
  settles to, so where max e < tube the run never leaves the tube.
"""
import numpy as np

from .laws import error_rates, law_command, reference, solve_from_rest, trajectory_of
from .mismatch_laws import plant_velocity


def entry_time(errors, tube, h):
    """The benchmark's time into the tube from the errors e_j at t_j = j h, j = 0 .. n, s: (last j with
    e_j > ``tube`` + 1) h, 0.0 when no e_j exceeds it, None when e_n does (the lap ends outside)."""
    out = np.nonzero(np.asarray(errors) > tube)[0]
    if not out.size:
        return 0.0
    if out[-1] == len(errors) - 1:
        return None
    return float((out[-1] + 1) * h)


def law_tube_time(path, time_scale, law, gains, k_L, k_R, b_controller, b_plant, tube, h, stop_time=None):
    """A law's time into ``tube`` (m) on the mismatched plant, from :mod:`.mismatch_laws`' error equations.

    Parameters
    ----------
    path, time_scale
        The path (a name or a trajectory) and its time scale.
    law : {"kanayama", "pid", "sliding_mode"}
    gains : dict
        The law's FMU parameters.
    k_L, k_R, b_controller, b_plant : float
        As :func:`.mismatch_laws.mismatch_law_error`.
    tube, h : float
        The tube's radius (m) and the communication step (s): the samples t_j = j h.

    Returns
    -------
    dict
        {"tube_time_s": :func:`entry_time` of the solution's |(e_x, e_y)|, "max_error_m": its largest value over
        the lap, "max_at_s": when}.
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time

    def rhs(t, state):
        e_x, e_y, e_theta, i_1, i_2 = state
        v_r, omega_r = reference(trajectory, t)
        v, omega, d_1, d_2 = law_command(law, gains, e_x, e_y, e_theta, i_1, i_2, v_r, omega_r)
        v_p, omega_p = plant_velocity(v, omega, k_L, k_R, b_controller, b_plant)
        return [*error_rates(v_p, omega_p, e_x, e_y, e_theta, v_r, omega_r), d_1, d_2]

    sol = solve_from_rest(rhs, h, 0.0, stop, f"path {path}, {law}: the mismatch's error equations")
    e = np.hypot(sol.y[0], sol.y[1])
    k = int(np.argmax(e))
    return {"tube_time_s": entry_time(e, tube, h), "max_error_m": float(e[k]), "max_at_s": float(sol.t[k])}


def integral_tube_time(path, time_scale, k_p, tau, k_L, k_R, b_plant, tube, h, stop_time=None):
    """The integral controller's time into ``tube`` (m) on the mismatched plant, from its quasi-static error
    (1 + tau k_p) dv / k_p at every step t_j = j h (module docstring; :func:`.mismatch.mismatch_error`).

    Returns
    -------
    dict
        {"tube_time_s": :func:`entry_time` of it, "max_error_m": its largest value, "max_at_s": when}.
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    errors = []
    for j in range(round(stop / h) + 1):
        v_r, omega_r = trajectory.body_velocity(j * h)
        z4, z5 = (v_r + 0.5 * b_plant * omega_r) / k_R, (v_r - 0.5 * b_plant * omega_r) / k_L
        errors.append(abs((1.0 + tau * k_p) * (0.5 * (z4 + z5) - v_r) / k_p))
    k = int(np.argmax(errors))
    return {"tube_time_s": entry_time(errors, tube, h), "max_error_m": float(errors[k]), "max_at_s": k * h}



def reversal_disturbances(path, time_scale, k_L, k_R, b_controller, b_plant):
    """Where the path reverses a track, the mismatch's turn-rate disturbance there: [{"t_s", "side", "rad_s"}].

    On the path the law commands the feed-forward, so the plant turns at a_w omega_r + c_w v_r, off by
    d_omega = (a_w - 1) omega_r + c_w v_r (:mod:`.mismatch_laws`).  Where track j's demand v_r -/+ b omega_r / 2
    passes zero, omega_r = +/- 2 v_r / b: the path turns hard, counter-clockwise where the left track reverses and
    clockwise where the right one does.  With the left wheel slow (k_L < k_R: c_w > 0, a_w < 1) the two terms of
    d_omega add where it turns clockwise and partly cancel where it turns counter-clockwise.
    """
    from ..rover5 import track_reversals
    from .mismatch_laws import mismatch_coefficients

    trajectory = trajectory_of(path, time_scale)
    c = mismatch_coefficients(k_L, k_R, b_controller, b_plant)
    out = []
    for t, side, _ in track_reversals(trajectory, b_controller):
        v_r, omega_r = reference(trajectory, t)
        out.append({"t_s": t, "side": side, "rad_s": (c["a_w"] - 1.0) * omega_r + c["c_w"] * v_r})
    return out
