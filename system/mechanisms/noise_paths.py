"""Pose noise on paths II and III, which are one path reflected, and the sliding mode without its surfaces' integrals
(scenario noise).

**Paths II and III are one path reflected.**  Let S be the reflection in the
line y = x, S(x, y) = (y, x).  As read (eq. (23)-(24), PAPER_NOTES.md)::

    II:  x_d = 2 sin(pi tau + pi/2),    y_d = 2 sin(2 pi tau + pi/4)
    III: x_d = 2 sin(2 pi tau + pi/4),  y_d = 2 sin(pi tau + pi/2)

so p_III(t) = S p_II(t) at every t: the same speed, the same |curvature|, the
turns in the other sense.  S maps a pose (x, y, theta) to (y, x, pi/2 - theta)
and reverses the sense of rotation: a robot's (v, omega) becomes (v, -omega),
its wheels swap, v_L <-> v_R.  Then, step for step:

* the plant's exact arc of (v, omega) (``rover_models.kinematics.arc_step``)
  commutes with S under the swap;
* the robot-frame errors e_x = cos(theta) dx + sin(theta) dy, e_y = -sin(theta)
  dx + cos(theta) dy, e_theta = wrap(theta_r - theta) map to (e_x, -e_y,
  -e_theta), the path's (v_r, omega_r) to (v_r, -omega_r); Kanayama's, the
  PID's and the sliding mode's v is even and omega odd in (e_y, e_theta,
  omega_r), and so are their integrals of e_x (even) and of e_y, sigma_theta
  (odd): their commands reflect with the wheels swapped;
* the integral controller works in the world frame: its guidance c = p_d' +
  k_p (p_d - p) reflects to S c, theta_des = atan2(c_y, c_x) to pi/2 -
  theta_des, so its heading error wrap(theta_des - theta) changes sign and
  (u1, u2), (z4, z5) swap;
* the wheel limit +/- v_max and the clamps are the same for both wheels.

Hence a lap of path III that sees the pose noise (n_y, n_x, -n_theta) is the
reflection of the lap of path II that sees (n_x, n_y, n_theta) (to round-off:
:data:`REFLECTED_NOISE`).  When the noise's law is itself symmetric under S
(sigma_x = sigma_y, no bias: (n_y, n_x, -n_theta) then has the law of (n_x,
n_y, n_theta)), every statistic of a lap's errors (its RMS, its final error,
whether it ends in the tube) has the same distribution on both paths: a
difference between one run on each is the noise's realisation (one seed gives
the two paths the same samples in other roles), and only the seeds' scatter
can tell them apart.

**The sliding mode without its surfaces' integrals.**  The integral sliding
surfaces s = sigma + lambda I (``rover_models.sliding_mode``) give the law
integral action: inside the boundary layer the switching term is (k/phi) s =
(k/phi) sigma + (k lambda/phi) I.  With s = sigma instead (the integrals
removed, the rest of the law kept, lambda sigma in its equivalent control
too), the law is static, as Kanayama's::

    v     = v_r cos(e_theta) + omega e_y + lambda_x e_x + k_x sat(e_x / phi_x)
    omega = omega_r + lambda_theta sigma_theta + k_y v_r sin(e_theta) / (1 + (k_y e_y)^2)
            + k_theta sat(sigma_theta / phi_theta)

and only a steady error can raise its mean command by the clip's mean loss
(``rover_cosim.mechanisms.noise_laws``, (C1) and (M1)): the mean field of
that loop (:func:`without_surface_integrals`, the loop's error states alone)
predicts the mean error the clip leaves, and, with the clip left out, the
linear loop's error alone.  (The FMU has no parameter that removes only the
integrals: lambda weights the equivalent control as well, and s(0) = 0 would
keep the first step's noisy sigma in s for lambda -> 0.)
"""
import math

#: Path b's noise that reflects a lap of path a (S, the module docstring): channel of b <- (channel of a, sign).
REFLECTED_NOISE = {"x": ("y", 1.0), "y": ("x", 1.0), "theta": ("theta", -1.0)}


def reflect_pose(x, y, theta):
    """S(x, y, theta) = (y, x, pi/2 - theta): the pose reflected in the line y = x."""
    return y, x, 0.5 * math.pi - theta


def reflection_deviation(trajectory_a, trajectory_b, samples=4000):
    """The largest distance, m, between path b's reference and path a's reflected in y = x, over a lap.

    Compares the positions and the velocities (m/s, times 1 s) at ``samples``
    equally spaced times of a's lap; infinite when the laps differ in length.
    """
    if abs(trajectory_a.period - trajectory_b.period) > 1e-12 * trajectory_a.period:
        return math.inf
    worst = 0.0
    for i in range(samples):
        t = trajectory_a.period * i / samples
        xa, ya, vxa, vya = trajectory_a.evaluate(t)[:4]
        xb, yb, vxb, vyb = trajectory_b.evaluate(t)[:4]
        worst = max(worst, math.hypot(xb - ya, yb - xa), math.hypot(vxb - vya, vyb - vxa))
    return worst


def reflection_symmetric_noise(sensor):
    """Whether a PoseSensor's noise has the same law reflected: sigma_x = sigma_y, no bias (``sensor``: its
    parameters)."""
    return (sensor.get("sigma_x", 0.0) == sensor.get("sigma_y", 0.0)
            and all(sensor.get(f"bias_{c}", 0.0) == 0.0 for c in ("x", "y", "theta")))


def without_surface_integrals(path, time_scale, gains, sigma_xy, sigma_theta, h, b, v_max, settle_time, stop_time=None):
    """The sliding mode's loop under pose noise with s = sigma (its surfaces' integrals removed; module docstring).

    Returns
    -------
    dict or None
        ``clipped``: ``noise_laws.noise_prediction`` of that loop with the
        wheel limit (its ``rms_m``, ``offset_rms_m`` the mean error the clip
        leaves, ``mean_error_m``, ...); ``unclipped``: the same with the limit
        out of reach (the linear loop alone).  None when the run ends before
        ``settle_time``.
    """
    from .noise_laws import noise_prediction

    args = (path, time_scale, "sliding_mode", gains, sigma_xy, sigma_theta, h, b, v_max, settle_time, stop_time)
    clipped = noise_prediction(*args, integrals=False)
    if clipped is None:
        return None
    return {"clipped": clipped, "unclipped": noise_prediction(*args, clip=False, integrals=False)}
