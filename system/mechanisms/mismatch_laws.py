"""A plant the laws do not know: Kanayama, the PID and sliding mode with the mismatched wheels (scenario mismatch).

Each law computes (v, omega) and turns it into wheel commands with its own
wheel base b_c: c_L,R = v -/+ b_c omega / 2.  The plant runs each wheel at
k_L,R times its command and turns with its own wheel base b_p, so the robot
moves at (:func:`plant_velocity`)::

    v_p     = a_v v + c_v omega,      a_v = (k_R + k_L) / 2,           c_v = b_c (k_R - k_L) / 4
    omega_p = a_w omega + c_w v,      a_w = b_c (k_R + k_L) / (2 b_p), c_w = (k_R - k_L) / b_p

(k_L = 0.95, b_p = 0.30 m, b_c = 0.277 m: a_w = 0.900, c_w = 0.167 1/m: a turn
rate 10 % short of the command, and 0.167 v of turning the law never
asked for).  The error equations are the exact kinematics with the robot's
own (v_p, omega_p)::

    e_x' = omega_p e_y - v_p + v_r cos e_theta
    e_y' = -omega_p e_x + v_r sin e_theta
    e_theta' = omega_r - omega_p

On the path the law commands the feed-forward (v_r, omega_r), so the mismatch
is a disturbance (a_v - 1) v_r + c_v omega_r on the speed and
(a_w - 1) omega_r + c_w v_r on the turn rate, constant on a circle at constant
speed (path I) and changing along paths II and III.

* Kanayama's law is static: it meets the disturbance with a steady error
  (on path I, where it is constant, one that does not decay).
* The PID and sliding mode integrate, so a constant disturbance leaves no
  error (path I: round-off).  A changing one leaves what their loops do not
  follow.  Both integrate the along-track error in time (the PID Ki_x e_x,
  the sliding mode (k_x lambda_x / phi_x) e_x inside its layer), and both
  leave little there.  The turn-rate part they meet differently: the PID's
  integrator and proportional steering act on e_y (per metre travelled:
  xi_y' = v_r e_y, gains times v_r), which the disturbance reaches only
  after it has turned the robot off the path (e_y' = v_r sin e_theta);
  sliding mode's integral surface s_theta = sigma_theta + lambda_theta
  I_theta has the heading error itself in sigma_theta = e_theta + atan(k_y e_y),
  and inside its layer answers a turn-rate disturbance d in time::

      sigma' = -(lambda_theta + k_theta/phi_theta) sigma - (k_theta lambda_theta/phi_theta) I_theta - d

  before the robot turns: sigma stays of the order of d'/(k_theta lambda_theta / phi_theta).

:func:`mismatch_law_error` solves the error equations (with either part of
the disturbance alone, or the integrators held at zero, to show which does
what).  The sample-and-hold (:mod:`.hold_delay`) adds what it adds in the
nominal scenario, well inside the agreement, and is left out.
"""
import numpy as np

from .laws import error_rates, law_command, reference, solve_from_rest, trajectory_of


def plant_velocity(v, omega, k_L, k_R, b_controller, b_plant):
    """(v_p, omega_p): the robot's speed and turn rate when a law with wheel base ``b_controller`` asks for
    (v, omega) of a plant with wheel gains k_L, k_R and wheel base ``b_plant`` (module docstring)."""
    c_L, c_R = v - 0.5 * b_controller * omega, v + 0.5 * b_controller * omega
    return 0.5 * (k_R * c_R + k_L * c_L), (k_R * c_R - k_L * c_L) / b_plant


def mismatch_coefficients(k_L, k_R, b_controller, b_plant):
    """{"a_v", "c_v", "a_w", "c_w"}: v_p = a_v v + c_v omega, omega_p = a_w omega + c_w v (module docstring)."""
    return {"a_v": 0.5 * (k_R + k_L), "c_v": 0.25 * b_controller * (k_R - k_L),
            "a_w": 0.5 * b_controller * (k_R + k_L) / b_plant, "c_w": (k_R - k_L) / b_plant}


def mismatch_law_error(path, time_scale, law, gains, k_L, k_R, b_controller, b_plant, settle_time, h,
                       stop_time=None, integral=True, speed=True, turn=True):
    """The settled errors of a law on the mismatched plant, m: {"rms_m", "along_m", "cross_m",
    "max_heading_rad"} (or None when the run ends before ``settle_time``).

    Solves the error equations of the module docstring from e = 0 (the
    reference start) with the law's continuous command
    (:func:`rover_cosim.mechanisms.laws.law_command`, the FMUs' equations)
    turned into the plant's (v_p, omega_p) by :func:`plant_velocity`; the RMS
    of |(e_x, e_y)|, of e_x and of e_y, and the largest |e_theta|, over the
    samples t_j = j h >= ``settle_time`` up to ``stop_time`` (default: a lap).

    ``integral=False`` holds the law's integrators at zero; ``speed=False``
    (``turn=False``) leaves the speed (turn rate) as the law commands it,
    so that only the other part of the mismatch acts.

    Parameters
    ----------
    law : {"kanayama", "pid", "sliding_mode"}
    gains : dict
        The law's FMU parameters (names as in the FMUs).
    k_L, k_R, b_plant : float
        The plant's wheel gains and wheel base (m).
    b_controller : float
        The wheel base the law turns omega into wheel commands with, m.
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time

    def rhs(t, state):
        e_x, e_y, e_theta, i_1, i_2 = state
        if not integral:
            i_1 = i_2 = 0.0
        v_r, omega_r = reference(trajectory, t)
        v, omega, d_1, d_2 = law_command(law, gains, e_x, e_y, e_theta, i_1, i_2, v_r, omega_r)
        v_p, omega_p = plant_velocity(v, omega, k_L, k_R, b_controller, b_plant)
        v_p, omega_p = v_p if speed else v, omega_p if turn else omega
        return [*error_rates(v_p, omega_p, e_x, e_y, e_theta, v_r, omega_r), d_1, d_2]

    sol = solve_from_rest(rhs, h, settle_time, stop, f"path {path}, {law}: the error equations")
    if sol is None:
        return None
    e_x, e_y = sol.y[0], sol.y[1]
    return {"rms_m": float(np.sqrt(np.mean(e_x ** 2 + e_y ** 2))), "along_m": float(np.sqrt(np.mean(e_x ** 2))),
            "cross_m": float(np.sqrt(np.mean(e_y ** 2))), "max_heading_rad": float(np.max(np.abs(sol.y[2])))}
