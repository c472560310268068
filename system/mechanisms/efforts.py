"""The wheel effort of the offset start and of the pose noise, law by law (scenarios offset, noise).

The benchmark's effort (:mod:`rover_cosim.monitors`) is, with the applied
wheel speeds u_j held over step j (the commands, clipped at +/- v_max)::

    E = sum_{j >= 1} ((u_L,j+1 - u_L,j)^2 + (u_R,j+1 - u_R,j)^2) / h       (E1)

the change from the wheels' initial speeds to the first command left out.

**The offset start, through the clipping laws.**  Kanayama, the PID and
sliding mode command smooth functions of the errors, clipped per wheel; the
start's error decays over seconds, so the commands change little from step to
step and (E1) is the integral of the squared wheel accelerations of the
continuous law with its wheels clipped, sampled at h.  :func:`clipped_start_effort`
integrates the robot's pose from the offset start (as
:func:`rover_cosim.mechanisms.tight_laws.clipped_lap` does from the reference
start: the PID's conditional integration, the sliding mode's re-initialisation
once a wheel has been clipped for phi/k) by classical Runge-Kutta steps of h,
sums (E1) over the clipped commands at t_j = j h for the transient window,
and adds the path's own wheel accelerations for the rest of the lap (0.0556
m^2/s^3 over a lap of paths II and III, none on the circle).

**The offset start, through the integral controller.**  Its steering loop
(omega_n = 100 rad/s, :mod:`.steering`) meets the start's heading error
delta = theta - theta_des (the 0.3 rad of the start and the turn of the
velocity field c = p_d' + k_p (p_d - p) towards the path, atan(k_p 0.1 / v_r))
with (omega_n^2 b / 2) delta = hundreds of m/s^2: in one step its wheel states
are clamped at +/- v_max, and it turns on the spot at Omega_c = -/+ 2 v_max / b
(that first change is left out of (E1)).  While clamped it spends nothing.  The
clamp holds while the unclamped update would push further out: with W = (turn
rate - theta_des') / omega_n, W_k+1 - W_k = -a (2 zeta W_k + delta_k), a =
omega_n h, so the wheel states leave the clamp at the first step where::

    delta_k <= -2 zeta W_c,    W_c = (Omega_c - theta_des') / omega_n          (O1)

(:func:`pivot_release`: the robot stands while it turns, so delta_k follows
from the guidance at the start's position).  From there the steering loop is
the linear discrete loop of :mod:`.steering` from (delta_rel, W_c), and the two
wheels' differences give (b^2 omega_n^2 / (2 h)) sum (W_k+1 - W_k)^2; their
mean, the speed, rises from 0 with the speed model's tau to v_des = min(|c|,
v_max), adding 2 sum (v_j+1 - v_j)^2 / h = v_des^2 / tau (the cross terms of
the two cancel in (E1)).  :func:`pivot_release_effort` is the sum.

**The pose noise, through the clipping laws.**  Linearised about the path
(:func:`rover_cosim.mechanisms.noise_laws.linear_loop`: x' = A x + N n, the
command u = u_path + c (x + n)), a wheel command is a white part c_n n_k (c_n
the first three entries of c: the noise of this step) on a slow part c x_k.
Its increment over a step is::

    u_k+1 - u_k = c_n n_k+1 - (c_n - h c N) n_k + h c A x_k                   (N1)

of variance c_n S c_n' + (c_n - h c N) S (c_n - h c N)' + h^2 c A P A' c'
(S = diag(sigma_xy^2, sigma_xy^2, sigma_theta^2), P the loop's stationary
covariance): about twice the white part's variance, the jitter, per step, and
(E1) is the sum over the lap's steps of both wheels' (quasi-stationary along
the lap: :func:`noise_effort` with ``clip=False``).  Where a wheel's command is
within its jitter of v_max (path I's outer wheel, all lap) the clip takes the
top off the jitter: for a command u = mu + m + w, m ~ N(0, c P c') slow and
w ~ N(0, c_n S c_n') white, the clipped increment's mean square is, m held
over the two steps::

    E[(clip(u_k+1) - clip(u_k))^2] = E_m[2 Var_w(clip(mu + m + w))]          (N2)

(plus the small rest of (N1)), with mu where the clipped mean is the path's
wheel speed, E[clip(u)] = u_path (a loop that tracks must drive the path's
speeds on average; how it raises its mean command is the law's,
:mod:`.noise_laws`).  The clipped normal's moments are closed forms
(:func:`clipped_moments`).

**The pose noise, through the integral controller.**  Its wheel states are
integrators: the noise reaches their increments through the steering loop,
W_k+1 - W_k = -a (2 zeta W_k + delta_k) + a eps_k (eps the heading noise it
sees, sigma_eps^2 = sigma_theta^2 + (k_p sigma_xy / v_r)^2, :mod:`.noise`), of
variance a^2 sigma_eps^2 + r P r', r = (-a, -2 zeta a), P the discrete
Lyapunov solution per unit sigma_eps^2, and each wheel moves by (b/2) omega_n
of it: (E1) = sum over the steps of 2 ((b/2) omega_n)^2 Var(dW) / h
(:func:`integral_noise_effort`; the speed loop's share, of order (h k_p sigma_xy
/ tau)^2 a step, is left out).  That is the loop with its wheel states free and
the robot on the path.  Clamped at v_max, the states leave the robot a lag e
(:mod:`.noise`), which raises |c| = |p_d' + k_p (p_d - p)| to about v_r + k_p e:
the guidance turns less of the position noise into heading noise, and the run
spends less (:func:`integral_noise_effort_along` at the run's own |c|); and a
state at the limit loses the increments that would push it further out, about
half a step's variance at each step at the limit.
"""
import math

import numpy as np

from .laws import reference, trajectory_of
from .noise_laws import linear_loop, stationary_covariance
from .offset_start import offset_errors
from .steering import steering_matrix
from .tight_laws import _reinitialised, clipped_loop, rk4_step

#: Gauss-Hermite nodes for the slow part's expectation in (N2).
_NODES = 24


# -- the offset start --------------------------------------------------------------------------

def path_effort(path, time_scale, b, start, stop, dt=0.01):
    """(E1) of the path's own wheel speeds v_r -/+ b omega_r / 2 from ``start`` to ``stop``, m^2/s^3 (the integral of
    their squared accelerations, sampled every ``dt``)."""
    trajectory = trajectory_of(path, time_scale)
    n = max(1, int(round((stop - start) / dt)))
    ts = np.linspace(start, stop, n + 1)
    wheels = np.array([(v - 0.5 * b * w, v + 0.5 * b * w) for v, w in (reference(trajectory, t) for t in ts)])
    return float(np.sum(np.diff(wheels, axis=0) ** 2) / ((stop - start) / n))


def clipped_start_effort(path, time_scale, law, gains, b, v_max, offset_y, offset_theta, h, window, stop_time=None):
    """(E1) of a clipping law from the offset start, m^2/s^3 (module docstring): its continuous command with the
    wheels clipped, integrated by Runge-Kutta steps of ``h`` and sampled at every step for ``window`` s, then the
    path's own wheel accelerations to ``stop_time`` (default: a lap).

    Returns
    -------
    dict
        ``effort_m2_s3`` the sum; ``window_m2_s3`` the transient's part; ``saturated_fraction`` the share of the
        window's steps at which a clipped command is at +/- v_max (of the lap's steps: the run's measure).
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    window = min(window, stop)
    x_d, y_d, xd, yd, _, _ = trajectory.evaluate(0.0)
    heading = math.atan2(yd, xd)
    # the start: offset_y to the left of the path's direction, heading offset_theta further left
    state = np.array([x_d - math.sin(heading) * offset_y, y_d + math.cos(heading) * offset_y,
                      heading + offset_theta, 0.0, 0.0])
    e_x, e_y, e_theta = offset_errors(offset_y, offset_theta)
    if law == "sliding_mode":        # its integrals start with s = 0 (the FMU's initial re-initialisation)
        state[3] = -e_x / gains["lambda_x"]
        state[4] = -(e_theta + math.atan(gains["k_y"] * e_y)) / gains["lambda_theta"]
    clipped_for = [0.0, 0.0]

    command, rhs = clipped_loop(trajectory, law, gains, b, v_max)

    steps = int(round(window / h))
    effort, last, saturated = 0.0, None, 0
    for k in range(steps + 1):
        t = k * h
        _, u_L, u_R, _, _ = command(t, state)
        c_L, c_R = max(-v_max, min(v_max, u_L)), max(-v_max, min(v_max, u_R))
        at_limit = abs(c_L) >= v_max or abs(c_R) >= v_max
        saturated += at_limit
        if last is not None:
            effort += ((c_L - last[0]) ** 2 + (c_R - last[1]) ** 2) / h
        last = (c_L, c_R)
        if k == steps:
            break
        state = rk4_step(rhs, t, state, h)
        if law == "sliding_mode":
            state = _reinitialised(state, clipped_for, at_limit, h, gains, command(t + h, state)[0])
    rest = path_effort(trajectory, time_scale, b, window, stop) if stop > window else 0.0
    return {"effort_m2_s3": effort + rest, "window_m2_s3": effort, "window_s": window,
            "saturated_fraction": saturated / max(1, round(stop / h))}


def pivot_release(path, time_scale, offset_y, offset_theta, omega_n, zeta, k_p, b, v_max, h, limit_s=5.0):
    """Where the integral controller's pivot turn from the offset start ends (O1): the first step k at which
    delta_k <= -2 zeta W_c, the robot standing at the start's position and turning at -/+ 2 v_max / b.

    Returns
    -------
    dict
        ``release_s`` t_k; ``delta_rad`` delta_k; ``w_c`` W_c; ``theta_des_dot_rad_s``, ``v_des_m_s`` the guidance's
        turn rate and speed there; ``start_delta_rad`` delta_0; ``start_turn_rad_s`` omega_r - theta_des' at t0 with
        the wheels at the path's speeds (the step's W_0 omega_n, for :func:`.bias_start.step_effort`: the loop's
        answer with the limit out of reach).
    """
    from rover_models.control_law import guidance_tracking, wrap

    trajectory = trajectory_of(path, time_scale)
    x_d, y_d, xd, yd, _, _ = trajectory.evaluate(0.0)
    heading = math.atan2(yd, xd)
    x, y = x_d - math.sin(heading) * offset_y, y_d + math.cos(heading) * offset_y
    theta = heading + offset_theta
    v_r, omega_r = trajectory.body_velocity(0.0)
    start_turn = omega_r - guidance_tracking(x, y, theta, v_r, *trajectory.evaluate(0.0), k_p, v_max)[2]
    theta_des0 = None
    spin = None
    for k in range(int(round(limit_s / h)) + 1):
        t = k * h
        theta_des, v_des, theta_des_dot, _ = guidance_tracking(x, y, theta, 0.0, *trajectory.evaluate(t), k_p, v_max)
        delta = wrap(theta - theta_des)
        if theta_des0 is None:
            theta_des0, spin = delta, -math.copysign(2.0 * v_max / b, delta)
        w_c = (spin - theta_des_dot) / omega_n
        if k and abs(delta) <= abs(2.0 * zeta * w_c) or delta * theta_des0 <= 0.0:
            return {"release_s": t, "delta_rad": delta, "w_c": w_c, "theta_des_dot_rad_s": theta_des_dot,
                    "v_des_m_s": v_des, "start_delta_rad": theta_des0, "start_turn_rad_s": start_turn}
        theta += spin * h
    raise RuntimeError(f"path {path}: the pivot turn did not end within {limit_s} s")


def pivot_release_effort(release, omega_n, zeta, tau, b, h, duration=1.0):
    """(E1) of the integral controller's release from its pivot turn (module docstring): the linear discrete
    steering loop from (delta_rel, W_c), (b^2 omega_n^2 / (2 h)) sum (W_k+1 - W_k)^2, plus the speed's rise to
    v_des with tau, v_des^2 / tau; returns (total, steering's part, speed's part), m^2/s^3."""
    m, _ = steering_matrix(omega_n, zeta, h)
    x = np.array([release["delta_rad"], release["w_c"]])
    ws = [x[1]]
    for _ in range(int(round(duration / h))):
        x = m @ x
        ws.append(x[1])
    steering = float(b * b * omega_n * omega_n / (2.0 * h) * np.sum(np.diff(ws) ** 2))
    speed = release["v_des_m_s"] ** 2 / tau
    return steering + speed, steering, speed


# -- the pose noise ----------------------------------------------------------------------------

def clipped_moments(mean, sd, limit):
    """(E[Y], E[Y^2]) of Y = clip(X, -limit, limit), X ~ N(mean, sd^2)."""
    from scipy.special import ndtr

    pdf = lambda z: math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)   # noqa: E731
    alpha, beta = (-limit - mean) / sd, (limit - mean) / sd
    inside = float(ndtr(beta) - ndtr(alpha))
    low, high = float(ndtr(alpha)), float(ndtr(-beta))
    m1 = mean * inside + sd * (pdf(alpha) - pdf(beta))
    m2 = (mean * mean + sd * sd) * inside + 2.0 * mean * sd * (pdf(alpha) - pdf(beta)) \
        + sd * sd * (alpha * pdf(alpha) - beta * pdf(beta))
    return m1 + limit * (high - low), m2 + limit * limit * (high + low)


def command_increments(law, gains, v_r, omega_r, sigma_xy, sigma_theta, h, b):
    """Per wheel (L, R) of the linearised loop under the pose noise (N1): (white variance c_n S c_n', slow variance
    c P c', the increment's variance), (m/s)^2."""
    a, n, jac = linear_loop(law, gains, v_r, omega_r)
    p = stationary_covariance(law, gains, v_r, omega_r, sigma_xy, sigma_theta, h)
    s = np.diag([sigma_xy ** 2, sigma_xy ** 2, sigma_theta ** 2])
    out = []
    for sign in (-1.0, 1.0):
        c = np.array([1.0, sign * 0.5 * b]) @ jac[:2]
        white = float(c[:3] @ s @ c[:3])
        d = c[:3] - h * (c @ n)
        out.append((white, float(c @ p @ c), white + float(d @ s @ d) + h * h * float(c @ a @ p @ a.T @ c)))
    return out


def clipped_increment(need, white, slow, increment, limit):
    """E[(clip(u_k+1) - clip(u_k))^2] of a wheel command (N2), its mean set so that E[clip(u)] = ``need``; the
    rest of (N1) beyond twice the white part is added as is.  Returns (that, the share of steps at the limit)."""
    from scipy.optimize import brentq
    from scipy.special import ndtr

    total = math.sqrt(white + slow)
    if abs(need) >= limit:
        raise ValueError(f"a wheel need of {need!r} m/s is beyond the limit {limit!r} m/s: no clipped steady state")
    mu = brentq(lambda m: clipped_moments(m, total, limit)[0] - need, need - 10 * total - limit,
                need + 10 * total + limit, xtol=1e-12)
    nodes, weights = np.polynomial.hermite_e.hermegauss(_NODES)
    weights = weights / weights.sum()
    sd = math.sqrt(white)
    second = 0.0
    for z, w in zip(nodes, weights):
        m1, m2 = clipped_moments(mu + z * math.sqrt(slow), sd, limit)
        second += w * 2.0 * (m2 - m1 * m1)
    at_limit = float(ndtr((mu - limit) / total) + ndtr((-limit - mu) / total))
    return second + (increment - 2.0 * white), at_limit


def noise_effort(path, time_scale, law, gains, sigma_xy, sigma_theta, h, b, v_max, stop_time=None, samples=400,
                 clip=True):
    """(E1) of a clipping law under the pose noise over the run, m^2/s^3 (module docstring, N1 and N2): the
    quasi-stationary increments' mean square at ``samples`` instants along the run, times the steps, over h.
    ``clip=False``: the wheel limit out of reach.

    Returns
    -------
    dict
        ``effort_m2_s3``; ``unclipped_m2_s3`` the same without the clip; ``jitter_m_s`` the largest wheel command's
        white part's standard deviation.
    """
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    ts = (np.arange(samples) + 0.5) * stop / samples
    clipped = free = jitter = 0.0
    for t in ts:
        v_r, omega_r = reference(trajectory, t)
        wheels = (v_r - 0.5 * b * omega_r, v_r + 0.5 * b * omega_r)
        for need, (white, slow, increment) in zip(wheels, command_increments(law, gains, v_r, omega_r, sigma_xy,
                                                                             sigma_theta, h, b)):
            free += increment
            clipped += clipped_increment(need, white, slow, increment, v_max)[0] if clip else increment
            jitter = max(jitter, math.sqrt(white))
    steps = round(stop / h)
    return {"effort_m2_s3": clipped / samples * steps / h, "unclipped_m2_s3": free / samples * steps / h,
            "jitter_m_s": jitter}


def step_effort_per_sigma2(omega_n, zeta, h, b):
    """2 ((b/2) omega_n)^2 (a^2 + r P r') / h: (E1) of one step of the integral controller's steering loop per unit
    variance of the heading noise it sees, m^2/s^3/rad^2 (module docstring); ValueError for an unstable loop."""
    m, g = steering_matrix(omega_n, zeta, h)
    if max(abs(r) for r in np.linalg.eigvals(m)) >= 1.0:
        raise ValueError(f"omega_n h = {omega_n * h!r}: the steering loop is unstable, no stationary effort")
    p = np.linalg.solve(np.eye(4) - np.kron(m, m), np.outer(g, g).reshape(4)).reshape(2, 2)
    a = omega_n * h
    r = np.array([-a, -2.0 * zeta * a])
    return 2.0 * (0.5 * b * omega_n) ** 2 * (a * a + float(r @ p @ r)) / h


def integral_noise_effort(path, time_scale, omega_n, zeta, k_p, b, sigma_xy, sigma_theta, h, stop_time=None,
                          samples=4000):
    """(E1) of the integral controller's steering loop under the pose noise, its wheel states free and the robot on
    the path (|c| = v_r), m^2/s^3 (module docstring): sum over the steps of 2 ((b/2) omega_n)^2 (a^2 + r P r')
    sigma_eps(t)^2 / h."""
    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    ts = (np.arange(samples) + 0.5) * stop / samples
    return integral_noise_effort_along([reference(trajectory, t)[0] for t in ts], omega_n, zeta, k_p, b, sigma_xy,
                                       sigma_theta, h) / samples * round(stop / h)


def integral_noise_effort_along(speeds, omega_n, zeta, k_p, b, sigma_xy, sigma_theta, h):
    """(E1) of the steps at which the guidance's velocity field has the lengths |c| = ``speeds`` (m/s), one per
    step, m^2/s^3: as :func:`integral_noise_effort`, with sigma_eps^2 = sigma_theta^2 + (k_p sigma_xy / |c|)^2.

    A lag e behind the desired point raises |c| = |p_d' + k_p (p_d - p)| to about v_r + k_p e, and the guidance
    then turns less of the position noise into heading noise: a run whose clamp leaves a lag spends less
    (tests/test_mechanisms_efforts.py evaluates this at a run's own |c|).
    """
    c = np.asarray(speeds, dtype=float)
    s2 = sigma_theta ** 2 + (k_p * sigma_xy / c) ** 2
    return step_effort_per_sigma2(omega_n, zeta, h, b) * float(np.sum(s2))
