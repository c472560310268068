"""The sample-and-hold: a held command is the continuous law's, h/2 late (scenario nominal).

A command computed at t_k and held over [t_k, t_k + h) differs from the one
the continuous law would give at t by about -(t - t_k) du/dt, on average
-(h/2) du/dt: to first order in h, holding delays the command by h/2. On the
path (all errors 0) the command is the feed-forward (v_r, omega_r), so the
held loop is the continuous one with the disturbance -(h/2) (v_r', omega_r')
added to (v, omega). That disturbance is zero on a circle run at constant
speed (path I) and the errors are round-off; on II and III each law's error is
its response to it, which solving the continuous error equations with it
predicts.

What each law's integral action does to that response is seen by holding its
integrators at zero in the same equations (:func:`hold_delay_parts` with
``integral=False``: the PID's xi_x, xi_y, i.e. Ki_x = Ki_y = 0; the sliding
mode's I_x, I_theta, so that its switching terms act on e_x and sigma_theta
alone): against a disturbance slow next to the loop, an integrator turns the
steady error d/K_p of the proportional loop into one of order d'/K_i, but one
that acts through a slow loop (the PID's cross-track integrator, per metre
travelled) leaves the error that loop has anyway.  The parts along (e_x) and
across (e_y) the track say where it acts.
"""
import numpy as np

from .laws import error_rates, law_command, reference, reference_rates, solve_from_rest, trajectory_of


def hold_delay_error(path, time_scale, law, gains, h, settle_time, stop_time=None):
    """The settled RMS error the sample-and-hold causes, m: the continuous loop with the feed-forward h/2 late.

    Integrates the exact error kinematics in the robot frame (for the robot's
    v, omega)::

        e_x' = omega e_y - v + v_r cos e_theta
        e_y' = -omega e_x + v_r sin e_theta
        e_theta' = omega_r - omega

    from e = 0, with the law's (v, omega) plus -(h/2) (v_r', omega_r') (the
    module docstring), and returns the RMS of |(e_x, e_y)| over
    the samples t_j = j h >= ``settle_time`` up to ``stop_time`` (default: a
    lap; None when the run ends before ``settle_time``).  ``gains`` are the FMU
    parameters of the law (names as in the FMUs).
    """
    parts = hold_delay_parts(path, time_scale, law, gains, h, settle_time, stop_time)
    return None if parts is None else parts["rms_m"]


def hold_delay_parts(path, time_scale, law, gains, h, settle_time, stop_time=None, integral=True):
    """:func:`hold_delay_error` with its parts: {"rms_m", "along_m", "cross_m"}, the RMS of |(e_x, e_y)|, of e_x
    and of e_y over the same samples (None when the run ends before ``settle_time``).

    ``integral=False`` holds the law's integrators at zero (the PID's xi_x,
    xi_y; the sliding mode's I_x, I_theta, so that s_x = e_x and s_theta =
    sigma_theta): the same law without its integral action.
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time

    def rhs(t, state):
        e_x, e_y, e_theta, i_1, i_2 = state
        if not integral:
            i_1 = i_2 = 0.0
        v_r, omega_r = reference(trajectory, t)
        dv, dw = reference_rates(trajectory, t)
        v, omega, d_1, d_2 = law_command(law, gains, e_x, e_y, e_theta, i_1, i_2, v_r, omega_r)
        v -= 0.5 * h * dv
        omega -= 0.5 * h * dw
        return [*error_rates(v, omega, e_x, e_y, e_theta, v_r, omega_r), d_1, d_2]

    sol = solve_from_rest(rhs, h, settle_time, stop, f"path {path}, {law}: the error equations")
    if sol is None:
        return None
    return {"rms_m": float(np.sqrt(np.mean(sol.y[0] ** 2 + sol.y[1] ** 2))),
            "along_m": float(np.sqrt(np.mean(sol.y[0] ** 2))), "cross_m": float(np.sqrt(np.mean(sol.y[1] ** 2)))}
