"""Continuous-time reference: the whole Figure 3 loop as one ODE, solved tightly with scipy.

State (x, y, theta, z4, z5).  The right-hand side calls the same functions as
the FMUs (``rover_models``), but nothing is sampled or held: the controller sees
the pose continuously.  The co-simulation converges to this solution at first
order in the communication step h, because the sampled-data coupling holds each
input constant over a step.

Anti-windup is the continuous counterpart of the FMU's clamp: an integrator at
+/- v_max stops while its rate pushes it further out.
"""
import numpy as np
from scipy.integrate import solve_ivp

from rover_models import control_law, kinematics


def closed_loop_rhs(trajectory, plant, controller):
    """Return f(t, state) for the Figure 3 loop.

    ``plant`` and ``controller`` are parameter dicts with the FMUs' names
    (b, v_max, optionally k_L, k_R; omega_n, zeta, tau, v_des, k_p, b, v_max, guidance, law).
    """
    b_p, vmax_p = plant["b"], plant["v_max"]
    k_L, k_R = plant.get("k_L", 1.0), plant.get("k_R", 1.0)   # wheel gains (plants built before them: 1)
    c = controller
    guidance, law = int(c["guidance"]), int(c["law"])
    omega_n, zeta, tau, v_des, k_p, b_c, vmax_c = (c[k] for k in ("omega_n", "zeta", "tau", "v_des", "k_p", "b", "v_max"))
    evaluate = trajectory.evaluate
    applied = kinematics.applied_wheel_speed

    def rhs(t, s):
        x, y, theta, z4, z5 = s
        v, omega = kinematics.body_velocity(applied(z5, vmax_p, k_L), applied(z4, vmax_p, k_R), b_p)
        ref = evaluate(t)
        u1, u2, _, _ = control_law.controller_rates(z4, z5, x, y, theta, *ref, guidance, law,
                                                    omega_n, zeta, tau, v_des, k_p, b_c, vmax_c)
        if (z4 >= vmax_c and u1 > 0.0) or (z4 <= -vmax_c and u1 < 0.0):
            u1 = 0.0
        if (z5 >= vmax_c and u2 > 0.0) or (z5 <= -vmax_c and u2 < 0.0):
            u2 = 0.0
        return [v * np.cos(theta), v * np.sin(theta), omega, u1, u2]

    return rhs


def simulate_reference(trajectory, plant, controller, times, rtol=1e-11, atol=1e-12):
    """Solve the closed loop and sample it at ``times``.

    Parameters
    ----------
    trajectory : rover_models.trajectories.Trajectory
    plant, controller : dict
        Full parameter sets, as in a run's metadata (``x0, y0, theta0`` and
        ``v_L0, v_R0`` give the initial state).
    times : array_like
        Increasing sample times; the first is the start time.

    Returns
    -------
    dict of numpy arrays: time, x, y, theta, v_R_cmd (z4), v_L_cmd (z5)
    """
    times = np.asarray(times, dtype=float)
    vmax_c = controller["v_max"]
    s0 = [plant["x0"], plant["y0"], plant["theta0"],
          kinematics.saturate(controller["v_R0"], vmax_c), kinematics.saturate(controller["v_L0"], vmax_c)]
    sol = solve_ivp(closed_loop_rhs(trajectory, plant, controller), (times[0], times[-1]), s0,
                    method="DOP853", t_eval=times, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"reference solver failed: {sol.message}")
    x, y, theta, z4, z5 = sol.y
    return {"time": sol.t, "x": x, "y": y, "theta": theta, "v_R_cmd": z4, "v_L_cmd": z5}
