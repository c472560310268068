"""Pose noise through the integral controller's clamped wheel states: the lag it leaves and its growth (scenario noise).

The integral controller's wheel speeds are its states z4 = v_R, z5 = v_L, one
explicit step per communication step h with the anti-windup clamp
(``rover_models.control_law.integrator_step``)::

    z <- min(z + h u, v_max)                                             (D1)

With S = (z4 + z5)/2 and D = (z4 - z5)/2 the inner loops (eq. 17, 19 of the
paper) are::

    (u1 + u2)/2 = (v_des - S)/tau                  v_des = min(|c|, v_max)
    (u1 - u2)/2 = -zeta omega_n (2 D - b theta_des') + (omega_n^2 b / 2)(delta + eps)   (D2)

where delta = theta_des - theta and eps is the heading noise the loop sees,
sigma_eps^2 = sigma_theta^2 + (k_p sigma_xy/|c|)^2 (:mod:`.noise`): the
guidance turns theta_des by k_p n_perp/|c| for a position noise n_perp across
c = p_d' + k_p (p_d - p), and changes |c| by k_p n_par along it, which reaches
v_des while |c| < v_max.  Its effect on theta_des' (a term zeta omega_n b k_p
v sigma_theta/|c|, under 1 % of the (omega_n^2 b/2) eps term) is left out.

**Why the clamp makes a lag.**  Without noise, on a turn of rate Omega the
outer state sits at the clamp and the speed loop holds S = v_max -
b |Omega|/2; on path I that is v_max - 0.0162 = 0.2616 m/s, above the path's
0.2338 m/s, so a lag would close.  With noise the steering loop gives D a
jitter of about 0.036 m/s (:func:`.noise.wheel_jitter`) and the clamp (D1)
takes off the part of a step beyond v_max, on the outer wheel only: the outer
state is a random walk reflected at v_max, with memory (a state at the clamp
stays there until a step takes it down), and its mean sits a distance H below
v_max.  In the mean over steps, with L the clamp's loss per second, z4 free
and z5 clamped::

    E[u1] = (v_max - S)/tau + d = 0,    E[u2] = (v_max - S)/tau - d = L     (D3)

so the speed loop pushes both wheels up at L/2 and the steering loop (d =
-L/2, a heading offset L/(omega_n^2 b), about 0.4 mrad on path I) moves the rest of the push
to the outer wheel, where the clamp takes it off.  The robot's speed is then
S = v_max - H - b |Omega|/2, short of the path's v_r whenever H exceeds the
path's headroom v_max - v_r - b |Omega|/2 (0.0278 m/s on path I): the outer
wheel's mean v_max - H falls short of what the path needs by H - 0.0278 m/s,
the lag grows, |c| = |p_d' + k_p (p_d - p)| rises to v_r + k_p e > v_max,
and v_des stays capped at v_max.  A larger |c| lowers sigma_eps, hence the
jitter and H: the lag's growth slows as it grows.

**The slow geometry.**  Behind the target by an arc s on a circle of radius
R, the chord p_d - p leads the robot's tangent, so theta_des does too and the
robot runs inside the circle, whose centre it circles at nearly its own turn
rate: the error grows at R (Omega - omega), R times the heading's lag rate,
which is much less than the speed deficit v_r - S.

**The model** (:func:`drift_run`) steps (D1)-(D2) at h for ``chains``
independent noise sequences at once, each with its own heading deviation
phi_i from a shared heading theta; the pose is shared (a mean-field
reduction): theta advances at the chains' mean turn rate (z4 - z5)/b, the
position exactly on an arc (``rover_models.kinematics.arc_step``) at the
chains' mean speed S, and the guidance (``rover_models.control_law.
guidance_tracking``) is evaluated at that pose without noise, giving
theta_des, theta_des', |c| and v_des; chain i sees delta_i = theta_des -
theta - phi_i + eps_i.  Nothing in it is fitted to a run; its noise is its own
(seeded) draw of the sensor's law, not the run's samples.
"""
import math

import numpy as np

from rover_models import control_law
from rover_models.kinematics import arc_step
from rover_models.trajectories import reference_start

#: Independent noise sequences the model averages over, and its own seed.
CHAINS = 128
SEED = 20261218
#: Steps drawn at once (memory: BLOCK x CHAINS x 2 normals).
BLOCK = 2000


def drift_run(trajectory, stop_time, omega_n, zeta, tau, k_p, b, v_max, h, sigma_xy, sigma_theta,
              saturation_tol=0.0, chains=CHAINS, seed=SEED):
    """The mean-field model of the module docstring over ``stop_time`` s from the path's own start.

    Parameters
    ----------
    trajectory : rover_models.trajectories.Trajectory
        The path (its ``evaluate(t)`` gives the reference).
    stop_time, h : float
        Length of the run and the communication step, s.
    omega_n, zeta, tau, k_p, b : float
        The integral controller's gains (b its wheel base, m, also the plant's).
    v_max : float
        The wheel limit, m/s (controller clamp and plant).
    sigma_xy, sigma_theta : float
        The sensor's noise per position axis (m) and in heading (rad), per sample.
    saturation_tol : float
        A state counts as at the limit when |z| >= v_max (1 - saturation_tol).
    chains, seed : int
        The number of noise sequences and the seed of their generator.

    Returns
    -------
    dict of numpy.ndarray
        ``time`` (n + 1 samples, t_j = j h), ``error`` |p - p_d| at t_j (m), ``v_L``, ``v_R`` (the chains' mean
        wheel states over step j, j = 1 .. n; entry 0 the start), ``at_limit`` (the chains' share with a state at
        the limit over step j), ``theta`` (the shared heading at t_j, rad).
    """
    n = round(stop_time / h)
    rng = np.random.default_rng(seed)
    start = reference_start(trajectory, b)
    x, y, theta = start["x0"], start["y0"], start["theta0"]
    z4 = np.full(chains, float(start["v_R0"]))
    z5 = np.full(chains, float(start["v_L0"]))
    phi = np.zeros(chains)
    limit = v_max * (1.0 - saturation_tol)
    out = {k: np.empty(n + 1) for k in ("error", "v_L", "v_R", "at_limit", "theta")}
    out["error"][0], out["v_L"][0], out["v_R"][0] = 0.0, z5.mean(), z4.mean()
    out["at_limit"][0], out["theta"][0] = 0.0, theta
    damping, stiffness = zeta * omega_n, 0.5 * omega_n * omega_n * b
    add, count, inv = np.add.reduce, np.count_nonzero, 1.0 / chains

    def clamp(z):
        return np.maximum(np.minimum(z, v_max, out=z), -v_max, out=z)

    sums = [float(add(z4)), float(add(z5))]
    for k in range(n):
        if k % BLOCK == 0:
            draws = rng.standard_normal((BLOCK, 2, chains))
        noise_across, noise_along = draws[k % BLOCK]
        ref = trajectory.evaluate(k * h)
        speed = 0.5 * (sums[0] + sums[1]) * inv
        theta_des, _, theta_des_dot, _ = control_law.guidance_tracking(x, y, theta, speed, *ref, k_p, v_max)
        c = math.hypot(ref[2] + k_p * (ref[0] - x), ref[3] + k_p * (ref[1] - y))
        eps = math.hypot(sigma_theta, k_p * sigma_xy / max(c, 1e-12)) * noise_across
        v_des = np.minimum(c + k_p * sigma_xy * noise_along, v_max)
        total = (v_des - 0.5 * (z4 + z5)) / tau
        diff = -damping * (z4 - z5 - b * theta_des_dot) + stiffness * (control_law.wrap(theta_des - theta) - phi + eps)
        z4 = clamp(z4 + h * (total + diff))                                       # (D1)
        z5 = clamp(z5 + h * (total - diff))
        rate = (z4 - z5) / b
        sums = [float(add(z4)), float(add(z5))]
        mean_rate = (sums[0] - sums[1]) * inv / b
        phi += h * (rate - mean_rate)
        x, y, theta = arc_step(x, y, theta, 0.5 * (sums[0] + sums[1]) * inv, mean_rate, h)
        x_d, y_d = trajectory.evaluate((k + 1) * h)[:2]
        out["error"][k + 1] = math.hypot(x - x_d, y - y_d)
        out["v_L"][k + 1], out["v_R"][k + 1] = sums[1] * inv, sums[0] * inv
        out["at_limit"][k + 1] = count((np.abs(z4) >= limit) | (np.abs(z5) >= limit)) * inv
        out["theta"][k + 1] = theta
    out["time"] = np.arange(n + 1) * h
    return out


def growth(t, e):
    """The least-squares slope of e against t, m/s (the benchmark monitor's settled growth)."""
    return float(np.polyfit(t, e, 1)[0])


def drift_summary(run, settle):
    """What the report compares: the model's run reduced as the benchmark monitor reduces a case.

    Parameters
    ----------
    run : dict
        :func:`drift_run`'s result.
    settle : float
        The settle time, s: the settled window is t_j >= settle.

    Returns
    -------
    dict
        ``growth_m_s``, ``final_error_m``, ``settled_rms_error_m``, ``settled_max_error_m``,
        ``settled_mean_v_L_m_s``, ``settled_mean_v_R_m_s``, ``saturated_fraction`` (over steps 1 .. n),
        ``turned_rad`` (theta_n - theta_0).
    """
    t, e = run["time"], run["error"]
    late = t >= settle
    wheels = late.copy()
    wheels[0] = False
    return {"growth_m_s": growth(t[late], e[late]), "final_error_m": float(e[-1]),
            "settled_rms_error_m": float(np.sqrt(np.mean(e[late] ** 2))),
            "settled_max_error_m": float(e[late].max()),
            "settled_mean_v_L_m_s": float(run["v_L"][wheels].mean()),
            "settled_mean_v_R_m_s": float(run["v_R"][wheels].mean()),
            "saturated_fraction": float(run["at_limit"][1:].mean()),
            "turned_rad": float(run["theta"][-1] - run["theta"][0])}
