"""The integral controller's sampling: its wheel states take one explicit step, then are held (scenarios nominal, h5).

The controller's commands are its own integral states z = (z4, z5) = (v_R, v_L)
(eq. 12), z' = u(P, z, t), with u the inner loops of eq. (17)-(19) behind the
tracking guidance (``rover_models.control_law.controller_rates``).  The FMU
takes, at t_k, one explicit step z_{k+1} = z_k + h u(P_k, z_k, t_k), and under
Gauss-Seidel the plant then runs the whole step [t_k, t_k + h] at the new,
held, wheel speeds z_{k+1}: P_{k+1} = Phi_h(P_k, z_{k+1}), exactly
(``rover_models.kinematics.arc_step``).

Modified equation.  A smooth (P(t), z(t)) through the samples to O(h^2)
solves::

    z' = u - (h/2) u'                     (Euler's own error: z(t + h) = z + h z' + (h^2/2) z'')
    P' = G(P, z + (h/2) u)                (the plant runs on z_{k+1} = z + h u, not on z at mid-step)

with G the kinematics (x' = v cos theta, ...; v, omega from the wheels):
expanding both sides of each step to h^2 gives the same terms.  In the wheel
speeds the plant actually runs on, w = z + (h/2) u, this is::

    w' = u(P, w, t) - (h/2) (du/dz) u,      P' = G(P, w)

the continuous loop with the wheel accelerations disturbed by -(h/2) (du/dz) u.
On the path (all errors zero) u is the path's own wheel accelerations, and
du/dz the loops' gains on their own wheel states.  In the speed v = (z4 + z5)/2
and the difference d = z4 - z5 = b omega:

* the speed loop (u1 + u2)/2 = (v_des - v)/tau + v_des' depends on v through
  1/tau and through the guidance's feed-forward v_des' = c.c'/|c|, whose
  c' = p_d'' + k_p (p_d' - v (cos theta, sin theta)) uses the controller's
  own v: d v'/dv = -(1/tau + k_p) on the path (c along the heading);
* the steering loop (u1 - u2)/2 = -zeta omega_n (d - b theta_des') + ...: d d'/dd = -2 zeta omega_n
  (theta_des' depends on v only across c, zero on the path).

So, with v' = v_r', d' = b omega_r' on the path::

    delta_v = (h/2) (1/tau + k_p) v_r'        on the speed's rate v'
    delta_d = h zeta omega_n b omega_r'       on the wheels' difference d'

(:func:`sampling_forcing`).  Both vanish on a circle run at constant speed
(path I), where the discrete loop is exact.  The speed loop answers
delta_v with v - v_des = tau delta_v (quasi-statically), and only the
guidance's proportional term k_p (p_d - p) brings the position back, so the
robot runs behind (v_r' > 0) or ahead of the point by about::

    e_along = (h/2) (1 + tau k_p) v_r' / k_p         (:func:`quasi_static_lag`)

The steering term only changes the heading lag that the continuous law has
anyway (its reference model has no feed-forward of theta_des'', so it lags by
about omega_r'/omega_n^2), and that lag is across the error above: the two
add as sqrt(a^2 + (c h)^2), which is why the error is so nearly proportional
to h.  :func:`integral_sampling_error` solves the continuous loop with both
terms, and each alone.
"""
import math

import numpy as np

from rover_models import control_law
from rover_models.kinematics import V_MAX

from .laws import error_rates, reference, reference_rates, solve_from_rest, trajectory_of


def sampling_forcing(gains, h, v_r_dot, omega_r_dot):
    """(delta_v, delta_d): what the discretisation adds to v' and to (z4 - z5)' on the path (module docstring).

    Parameters
    ----------
    gains : dict
        The integral controller's ``omega_n`` (rad/s), ``zeta``, ``tau`` (s), ``k_p`` (1/s) and ``b`` (m).
    h : float
        Communication step, s.
    v_r_dot, omega_r_dot : float
        The path's v_r' (m/s^2) and omega_r' (rad/s^2).

    Returns
    -------
    (float, float)
        delta_v = (h/2) (1/tau + k_p) v_r', m/s^2; delta_d = h zeta omega_n b omega_r', m/s^2.
    """
    delta_v = 0.5 * h * (1.0 / gains["tau"] + gains["k_p"]) * v_r_dot
    delta_d = h * gains["zeta"] * gains["omega_n"] * gains["b"] * omega_r_dot
    return delta_v, delta_d


def quasi_static_lag(gains, h, v_r_dot):
    """The along-track error the speed term leaves, quasi-statically: (h/2) (1 + tau k_p) v_r' / k_p, m."""
    return 0.5 * h * (1.0 + gains["tau"] * gains["k_p"]) * v_r_dot / gains["k_p"]


def integral_sampling_error(path, time_scale, gains, h, settle_time, stop_time=None, speed=True, steering=True):
    """The integral controller's settled RMS error from its sampling, m: the continuous loop plus
    :func:`sampling_forcing`.

    Integrates, from the reference start (on the path, heading along it,
    wheels at the path's speeds), the robot-frame errors (e_x, e_y, e_theta)
    with their exact kinematics for the robot's v = (w4 + w5)/2, omega =
    (w4 - w5)/b (as :func:`rover_cosim.mechanisms.hold_delay_error`), and the
    wheel speeds the plant runs on, as their departures from the path's own
    wheel speeds v_r +/- b omega_r / 2::

        w4' = u1 + delta_v + delta_d / 2,   w5' = u2 + delta_v - delta_d / 2

    (all the states are departures from the path, so that the solver's
    tolerance applies to them, not to the pose).  (u1, u2) are the FMU's
    own equations (``control_law.controller_rates``, tracking guidance,
    corrected law) at the pose those errors give; the wheel limit is not
    reached on the nominal paths and is not modelled.  Returns the RMS of
    |(e_x, e_y)| over the samples t_j = j h >= ``settle_time`` up to
    ``stop_time`` (default: a lap), or None when the run ends before
    ``settle_time``.  ``speed``/``steering`` False leave out delta_v/delta_d;
    with h = 0 it is the continuous law's own error (sampled every 1 ms).

    Parameters
    ----------
    gains : dict
        ``omega_n``, ``zeta``, ``tau``, ``k_p``, ``b`` as in the FMU (``v_max`` optional: the guidance's cap).
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    omega_n, zeta, tau, k_p, b = (gains[k] for k in ("omega_n", "zeta", "tau", "k_p", "b"))
    v_max = gains.get("v_max", V_MAX)

    def rhs(t, state):
        e_x, e_y, e_theta, d_R, d_L = state
        x_d, y_d, xd, yd, xdd, ydd = trajectory.evaluate(t)
        v_r, omega_r = reference(trajectory, t)
        dv, dw = reference_rates(trajectory, t)
        theta = math.atan2(yd, xd) - e_theta
        c, s = math.cos(theta), math.sin(theta)
        w4, w5 = v_r + 0.5 * b * omega_r + d_R, v_r - 0.5 * b * omega_r + d_L
        u1, u2, _, _ = control_law.controller_rates(
            w4, w5, x_d - (c * e_x - s * e_y), y_d - (s * e_x + c * e_y), theta, x_d, y_d, xd, yd, xdd, ydd,
            control_law.GUIDANCE_TRACKING, control_law.LAW_CORRECTED, omega_n, zeta, tau, 0.0, k_p, b, v_max)
        delta_v, delta_d = sampling_forcing(gains, h, dv, dw)
        delta_v, delta_d = delta_v if speed else 0.0, delta_d if steering else 0.0
        v, omega = 0.5 * (w4 + w5), (w4 - w5) / b
        return [*error_rates(v, omega, e_x, e_y, e_theta, v_r, omega_r),
                u1 + delta_v + 0.5 * delta_d - (dv + 0.5 * b * dw), u2 + delta_v - 0.5 * delta_d - (dv - 0.5 * b * dw)]

    sol = solve_from_rest(rhs, h if h > 0 else 1e-3, settle_time, stop, f"path {path}, integral controller: the loop")
    if sol is None:
        return None
    return float(np.sqrt(np.mean(sol.y[0] ** 2 + sol.y[1] ** 2)))
