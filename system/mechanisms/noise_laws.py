"""Pose noise through Kanayama's, the PID's and the sliding mode's loops: the error it leaves (scenario noise).

**The linearised loop.**  Each law (:func:`rover_cosim.mechanisms.laws.law_command`)
computes (v, omega) and its integrals' rates from the *measured* errors
e_m = e + n, where n = (n_x, n_y, n_theta) is the sensor's noise seen in the
robot frame: the position noise, isotropic with sigma_xy per axis, rotated by
the heading, stays white with sigma_xy per axis, and the heading noise enters
e_theta with sigma_theta.  About the path (e = 0, the integrals 0) the state
x = (e_x, e_y, e_theta, i_1, i_2) obeys, with J the Jacobian of the law's
(v - v_r, omega - omega_r, i_1', i_2') in (e_m, i)::

    x' = A x + N n,    A = A_0 + M J,    N = (M J)[:, :3]

where A_0 carries the error kinematics (e_x' = omega_r e_y - (v - v_r),
e_y' = -omega_r e_x + v_r e_theta, e_theta' = -(omega - omega_r)) and M maps
(v - v_r, omega - omega_r, i_1', i_2') into x'.  A sample held over each step h
is, for loops slow against 1/h, white noise of spectral density Sigma h,
Sigma = diag(sigma_xy^2, sigma_xy^2, sigma_theta^2).  The covariance P of x then
obeys the Lyapunov equation::

    P' = A P + P A' + N Sigma h N'                                   (L1)

stationary on a circle (path I: A P + P A' + N Sigma h N' = 0), and solved
along the lap where v_r, omega_r vary (paths II, III).  The settled RMS error
is sqrt(mean over t >= T_s of P_xx + P_yy): |p - p_d| = |(e_x, e_y)|.

**The wheel commands.**  The left wheel's command is v_L = v - b omega / 2, so
its jitter about the path's wheel speed is w_L = c_L (x + (n, 0)), c_L = (1,
-b/2) J_(v, omega): variance c_L P c_L' + c_L Sigma c_L' (the noise of this
step is independent of the state it meets).  Its white part is a
high-frequency jitter at the sample rate.

**Clipping at v_max: the mean field.**  On path I the outer wheel's path speed
sits a margin m = v_max - (v_r + b |omega_r| / 2) below the limit, within the
jitter (m / sigma_w about 1), and the clamp takes off what is beyond.  The
plant integrates the wheel speeds, so the part clipped acts through its *mean*:
the high-frequency rest the loop integrates away, as it does the unclipped
jitter.  A command u ~ N(mu, sigma_w^2) clipped at v_max loses on average::

    E[(u - v_max)^+] = sigma_w phi(z) + (mu - v_max) Phi(z),  z = (mu - v_max) / sigma_w     (C1)

(and the same below -v_max).  Taking the state as Gaussian, mean xbar and
covariance P (the "statistical linearisation" of the clip), the mean obeys::

    xbar' = A xbar + M_(v, omega) (deficits) + (the integrals' mean rates)           (M1)

with the wheels' deficits (C1), turned into (v, omega) by v = (v_L + v_R)/2,
omega = (v_R - v_L)/b, taken off the commands.  The robot stays on the path
only where each law raises its mean command by the deficit; how is the law's:

* with free integral action on the errors (the sliding mode's surfaces: its
  anti-windup re-initialises s only after phi/k of saturation, which noise, a
  step or a few beyond the limit at a time, never reaches), the integrals carry
  the deficit and the errors' mean is 0: the clip costs no accuracy;
* Kanayama's law is static, so only a steady error carries it: the outer wheel
  up by Delta means v up by Delta/2 and omega down by Delta/b, K_x e_x =
  Delta/2 and v_r (K_y e_y + K_theta e_theta) = -Delta/b, with e_theta =
  omega_r e_x / v_r: an offset that adds to the noise's RMS;
* the PID's integrators integrate *conditionally* (``CONDITIONAL``,
  ``rover_models.pid.clamped_increments``): while a wheel's command is beyond
  v_max an increment pushing it further out is dropped.  Under noise the wheel
  is beyond the limit mostly when the measured e_x (or -e_y, by the sign of the
  integral's effect on that wheel) has a large sample, so the increments
  dropped are large samples of one sign, a rectifier: the integral's mean rate
  is E[d] - E[d ; u_W > v_max, g_W d > 0] (d the increment, g_W its effect on
  wheel W), for jointly normal (d, u_W) (:func:`upper_mean`), and the
  integrator comes to rest only at a true mean error of the other sign.

  An increment is dropped once, however many wheels it pushes out: for an
  integral that moves both wheels the same way (the PID's xi_x, through v)
  the blocked set is {d > 0, u_L > v_max} u {d > 0, u_R > v_max}, and the
  sum of the two wheels' terms counts their intersection twice, so it is
  added back once::

      E[d ; blocked] = sum_W E[d ; d > 0, u_W > v_max] - E[d ; d > 0, u_L > v_max, u_R > v_max]     (B1)

  (:func:`both_upper_mean`; xi_y moves the wheels oppositely, so its two
  events, d > 0 and d < 0, are disjoint).  Where the path is fast rather than
  curved both wheels near the limit together: on paths II and III the PID's
  bursts at the limit are of that kind, and counted twice the rectified
  drift, and the mean error it holds, come out too large.

The prediction is then E|e|^2 = |(xbar_x, xbar_y)|^2 + P_xx + P_yy over the
settled window, and the share of steps at the limit P(u_L or u_R beyond
+/- v_max) for the wheels' joint normal law.  P is the unclipped loop's (the
clip lowers it by a few per cent where it acts).

**One seed is one sample.**  The settled RMS of one run scatters about the
prediction from seed to seed: (S1) estimates that scatter for the linear
Gaussian part, the window mean of |e|^2 over T having the variance
(4/T) [tr(S X) + xbar' S (G + G') S xbar], A X + X A' + P S P = 0, G = -A^-1 P,
S picking (e_x, e_y) (quasi-stationary along the lap).  It leaves out how
the clipped mean itself scatters, and runs of other seeds scatter up to about
twice as much (tests/test_mechanisms_noise.py).
"""
import math

import numpy as np

from .laws import law_command, reference, trajectory_of

#: Central-difference step for the laws' Jacobians (the laws are smooth, sat linear, about e = 0).
_DE = 1e-7


def linear_loop(law, gains, v_r, omega_r):
    """(A, N, J) of the law's loop linearised about the path at (v_r, omega_r) (module docstring).

    J is the Jacobian of (v - v_r, omega - omega_r, i_1', i_2') in (e_x, e_y,
    e_theta, i_1, i_2), A the closed loop's matrix and N (states x 3) how the
    measurement noise (n_x, n_y, n_theta) enters it.  The states are the
    errors and the integrals the law has: none for Kanayama's (3 states).
    """
    jac = np.zeros((4, 5))
    for j in range(5):
        up, down = [0.0] * 5, [0.0] * 5
        up[j], down[j] = _DE, -_DE
        jac[:, j] = (np.array(law_command(law, gains, *up, v_r, omega_r))
                     - np.array(law_command(law, gains, *down, v_r, omega_r))) / (2 * _DE)
    a0 = np.zeros((5, 5))
    a0[0, 1], a0[1, 0], a0[1, 2] = omega_r, -omega_r, v_r
    m = np.zeros((5, 4))
    m[0, 0], m[2, 1], m[3, 2], m[4, 3] = -1.0, -1.0, 1.0, 1.0
    mj = m @ jac
    keep = [0, 1, 2] + [3 + j for j in range(2) if jac[2 + j].any()]   # a law without integrals (Kanayama): 3 states
    return (a0 + mj)[np.ix_(keep, keep)], mj[keep, :3], jac[:, keep]


def _noise_intensity(sigma_xy, sigma_theta, h):
    return np.diag([sigma_xy ** 2, sigma_xy ** 2, sigma_theta ** 2]) * h


def stationary_covariance(law, gains, v_r, omega_r, sigma_xy, sigma_theta, h):
    """P of (L1) at constant (v_r, omega_r): A P + P A' + N Sigma h N' = 0; ValueError for an unstable loop."""
    from scipy.linalg import solve_continuous_lyapunov

    a, n, _ = linear_loop(law, gains, v_r, omega_r)
    if max(np.linalg.eigvals(a).real) >= 0.0:
        raise ValueError(f"{law} at v_r = {v_r!r} m/s: the linearised loop is not stable: no stationary covariance")
    return solve_continuous_lyapunov(a, -n @ _noise_intensity(sigma_xy, sigma_theta, h) @ n.T)


def wheel_jitter(law, gains, v_r, omega_r, sigma_xy, sigma_theta, h, b, wheel="L"):
    """Standard deviation of a wheel command about the path's, m/s: c (P + Sigma) c' (module docstring)."""
    p = stationary_covariance(law, gains, v_r, omega_r, sigma_xy, sigma_theta, h)
    _, _, jac = linear_loop(law, gains, v_r, omega_r)
    c = np.array([1.0, -0.5 * b if wheel == "L" else 0.5 * b]) @ jac[:2]
    sigma = np.diag([sigma_xy ** 2, sigma_xy ** 2, sigma_theta ** 2])
    return math.sqrt(c @ p @ c + c[:3] @ sigma @ c[:3])


#: The laws whose integrators integrate conditionally (``rover_models.pid.clamped_increments``): an increment
#: that would push a wheel beyond the limit further out is dropped.  The sliding mode's default anti-windup
#: re-initialises s only after phi/k of saturation, which pose noise (a step or a few) never reaches: under
#: noise its integrals integrate freely.
CONDITIONAL = frozenset({"pid"})


def bivariate_upper(a, c, rho):
    """P(Z_1 > a, Z_2 > c) for standard normals of correlation rho (Owen's T function; |rho| < 1)."""
    from scipy.special import ndtr, owens_t

    h, k = -a, -c                                  # P(Z_1 > a, Z_2 > c) = Phi_2(-a, -c; rho)
    h = h if abs(h) > 1e-12 else 1e-12
    k = k if abs(k) > 1e-12 else 1e-12
    r = math.sqrt(1.0 - rho * rho)
    beta = 0.5 if h * k < 0.0 else 0.0
    return float(0.5 * (ndtr(h) + ndtr(k)) - owens_t(h, (k - rho * h) / (h * r)) - owens_t(k, (h - rho * k) / (k * r))
                 - beta)


def upper_mean(mu_x, s_x, a, mu_u, s_u, c, rho):
    """E[X ; X > a, U > c] for jointly normal X ~ N(mu_x, s_x^2), U ~ N(mu_u, s_u^2) of correlation rho."""
    from scipy.special import ndtr

    alpha, gamma = (a - mu_x) / s_x, (c - mu_u) / s_u
    r = math.sqrt(1.0 - rho * rho)
    pdf = lambda z: math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)   # noqa: E731
    tail = (pdf(alpha) * ndtr(-(gamma - rho * alpha) / r) + rho * pdf(gamma) * ndtr(-(alpha - rho * gamma) / r))
    return mu_x * bivariate_upper(alpha, gamma, rho) + s_x * float(tail)


#: Gauss-Legendre nodes and weights on [-1, 1] for :func:`both_upper_mean`.
_LEGENDRE = np.polynomial.legendre.leggauss(64)


def both_upper_mean(mu_x, s_x, mu_u, s_u, c, corr):
    """E[X ; X > 0, U_L > c, U_R > c] for jointly normal (X, U_L, U_R): the dropped increments counted twice (B1).

    ``mu_u``, ``s_u`` are the two wheel commands' means and standard
    deviations, ``corr`` the 3 x 3 correlation matrix of (X, U_L, U_R).  By
    conditioning on X = mu_x + s_x z (the wheels then jointly normal, of means
    mu_u + s_u corr[1:, 0] z, variances s_u^2 (1 - corr[i, 0]^2))::

        E = int_{z_0}^inf (mu_x + s_x z) phi(z) P(U_L > c, U_R > c | z) dz,   z_0 = -mu_x / s_x

    by Gauss-Legendre quadrature over z_0 .. z_0 + 10 (deterministic; the
    integrand beyond is below phi(10)).  0 when either wheel's tail is below
    1e-12 (the event then does not occur).
    """
    from scipy.special import ndtr, owens_t

    tails = [float(ndtr((mu_u[i] - c) / s_u[i])) for i in range(2)]
    if min(tails) < 1e-12:
        return 0.0
    r = [corr[0, 1], corr[0, 2]]
    sd = [math.sqrt(max(1.0 - r[i] ** 2, 1e-300)) for i in range(2)]
    rho = (corr[1, 2] - r[0] * r[1]) / (sd[0] * sd[1])
    nodes, weights = _LEGENDRE
    z = -mu_x / s_x + 5.0 * (nodes + 1.0)
    a = [(c - mu_u[i] - s_u[i] * r[i] * z) / (s_u[i] * sd[i]) for i in range(2)]
    if rho < -1.0 + 1e-6:                          # given X the wheels move oppositely: a_L < Z < -a_R
        both = np.maximum(0.0, ndtr(-a[1]) - ndtr(a[0]))
    elif rho > 1.0 - 1e-6:
        both = ndtr(-np.maximum(a[0], a[1]))
    else:                                          # bivariate_upper, on the nodes at once
        h, k = [np.where(np.abs(-x) > 1e-12, -x, 1e-12) for x in a]
        q = math.sqrt(1.0 - rho * rho)
        both = (0.5 * (ndtr(h) + ndtr(k)) - owens_t(h, (k - rho * h) / (h * q)) - owens_t(k, (h - rho * k) / (k * q))
                - np.where(h * k < 0.0, 0.5, 0.0))
    total = float(np.sum(weights * (mu_x + s_x * z) * np.exp(-0.5 * z * z) * both))
    return 5.0 * total / math.sqrt(2.0 * math.pi)


def clip_excess(mean, sigma, limit):
    """E[(u - limit)^+] for u ~ N(mean, sigma^2): the mean of what a clip at ``limit`` takes off (C1)."""
    from scipy.special import ndtr

    z = (mean - limit) / sigma
    return sigma * math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi) + (mean - limit) * float(ndtr(z))


def _wheel_rows(jac, b):
    """d(v_L, v_R command)/d(state) of the linearised law (v_L, v_R = v -/+ b omega / 2)."""
    return np.array([[1.0, -0.5 * b], [1.0, 0.5 * b]]) @ jac[:2]


def _noise_of_states(size, sigma_xy, sigma_theta):
    sigma = np.zeros((size, size))
    sigma[0, 0] = sigma[1, 1] = sigma_xy ** 2
    sigma[2, 2] = sigma_theta ** 2
    return sigma


def _mean_rates(law, jac, rows, mean, cov, wheels, v_max, both_once=True):
    """The mean field: the mean commands' part the clip takes off, and the integrals' mean rates.

    ``mean`` is the state's mean, ``cov`` the covariance of the state the
    law sees (the state's and this step's noise), ``wheels`` the path's own
    wheel speeds.  ``both_once=False`` counts an increment dropped while both
    wheels are beyond the limit twice, once per wheel (the model before (B1)).
    Returns (deficit_L, deficit_R, rates of the integrals).
    """
    u = wheels + rows @ mean
    s = np.sqrt(np.einsum("ij,jk,ik->i", rows, cov, rows))
    deficit = np.array([clip_excess(u[i], s[i], v_max) - clip_excess(-u[i], s[i], v_max) for i in range(2)])
    n_int = jac.shape[1] - 3
    rates = jac[2:2 + n_int] @ mean if n_int else np.zeros(0)
    if law in CONDITIONAL:
        rates = rates.copy()
        for j in range(n_int):
            d = jac[2 + j]                          # the integral's rate, linear in the state the law sees
            mu_x, s_x = d @ mean, math.sqrt(d @ cov @ d)
            for i in range(2):
                gain = rows[i, 3 + j]               # how the integral moves the wheel
                rho = float(d @ cov @ rows[i]) / (s_x * s[i])
                # blocked: the wheel beyond +v_max and the step pushing it further out (gain * rate > 0)
                if gain > 0.0:
                    rates[j] -= upper_mean(mu_x, s_x, 0.0, u[i], s[i], v_max, rho)
                elif gain < 0.0:
                    rates[j] += upper_mean(-mu_x, s_x, 0.0, u[i], s[i], v_max, -rho)
            sign = np.sign(rows[0, 3 + j])
            if both_once and sign != 0.0 and sign == np.sign(rows[1, 3 + j]):
                # an increment is dropped once when both wheels are beyond: the sum above counts it twice (B1)
                joint = np.vstack([d, rows])
                c3 = joint @ cov @ joint.T
                sd3 = np.sqrt(np.diag(c3))
                rates[j] += sign * both_upper_mean(sign * mu_x, s_x, u, s, v_max,
                                                   c3 / np.outer(sd3, sd3) * np.array([[1, sign, sign],
                                                                                       [sign, 1, 1],
                                                                                       [sign, 1, 1]]))
    return deficit, rates


def _window_variance_rate(a, p, mean):
    """T Var(mean of |e|^2 over a window T), m^4 s, of the stationary loop (A, P) about ``mean`` (module docstring, S1)."""
    from scipy.linalg import solve_continuous_lyapunov

    sel = np.zeros_like(p)
    sel[0, 0] = sel[1, 1] = 1.0
    x = solve_continuous_lyapunov(a, -p @ sel @ p)
    g = -np.linalg.solve(a, p)
    return 4.0 * (float(np.trace(sel @ x)) + float(mean @ sel @ (g + g.T) @ sel @ mean))


def noise_prediction(path, time_scale, law, gains, sigma_xy, sigma_theta, h, b, v_max, settle_time, stop_time=None,
                     clip=True, integrals=True, both_once=True):
    """What the pose noise does to the law's loop over the lap: the settled RMS error, m, and how it comes about.

    Integrates, from the run's start (all zero), the covariance (L1) of the
    linearised loop together with the state's mean under the clip at
    +/- v_max (the module docstring): the mean field

        xbar' = A xbar + M_uv (deficits) + (integrals' rates, rectified where CONDITIONAL)

    with each wheel's deficit E[(u - v_max)^+] - E[(-u - v_max)^+] (C1) for its
    command u ~ N(path's + c xbar, c (P + Sigma) c').  ``clip=False`` leaves
    the clip out (the wheel limit out of reach); ``integrals=False`` the
    law's integrals (its commands as if they stayed 0: for the sliding mode,
    surfaces s = sigma, :mod:`.noise_paths`); ``both_once=False`` counts
    the PID's increments dropped while both wheels are beyond the limit once
    per wheel (:func:`_mean_rates`).  Averaged over the samples
    t_j = j h >= ``settle_time`` (every 10th) up to ``stop_time`` (default: a
    lap).

    Returns
    -------
    dict or None
        ``rms_m`` sqrt(mean of P_xx + P_yy + |(xbar_x, xbar_y)|^2), the
        prediction; ``noise_rms_m`` sqrt(mean of P_xx + P_yy), the linear
        loop's alone; ``offset_rms_m`` the mean's RMS; ``saturated_fraction``
        the mean share of steps at which a wheel command is at or beyond
        +/- v_max (the wheels' joint normal law); ``jitter_m_s`` the largest
        standard deviation of a wheel command; ``mean_error_m`` the mean
        (e_x, e_y) at the end.  None when the run ends before ``settle_time``.
    """
    from scipy.integrate import solve_ivp
    from scipy.stats import multivariate_normal

    trajectory = trajectory_of(path, time_scale)
    stop = trajectory.period if stop_time is None else stop_time
    if stop < settle_time:
        return None
    v0, w0 = reference(trajectory, 0.0)
    size = linear_loop(law, gains, v0, w0)[0].shape[0] if integrals else 3
    q = _noise_intensity(sigma_xy, sigma_theta, h)
    sigma = _noise_of_states(size, sigma_xy, sigma_theta)
    m_map = np.zeros((size, 2))                     # how a (v, omega) taken off moves the errors: e_x' = -v, e_theta' = -omega
    m_map[0, 0], m_map[2, 1] = 1.0, 1.0

    def loop(t):
        v_r, omega_r = reference(trajectory, t)
        a, n, jac = linear_loop(law, gains, v_r, omega_r)
        if not integrals:                           # the error states alone, the integrals' columns dropped
            a, n, jac = a[:3, :3], n[:3], jac[:, :3]
        return a, n, jac, _wheel_rows(jac, b), np.array([v_r - 0.5 * b * omega_r, v_r + 0.5 * b * omega_r])

    def rhs(t, y):
        a, n, jac, rows, wheels = loop(t)
        mean, p = y[:size], y[size:].reshape(size, size)
        dp = a @ p + p @ a.T + n @ q @ n.T
        dmean = a @ mean
        if clip:
            deficit, rates = _mean_rates(law, jac, rows, mean, p + sigma, wheels, v_max, both_once)
            dmean = dmean + m_map @ np.array([0.5 * (deficit[0] + deficit[1]), (deficit[1] - deficit[0]) / b])
            dmean[3:] = rates
        return np.concatenate([dmean, dp.reshape(-1)])

    samples = np.arange(math.ceil(settle_time / h - 1e-9), round(stop / h) + 1, 10) * h
    sol = solve_ivp(rhs, (0.0, samples[-1]), np.zeros(size + size * size), method="LSODA", rtol=1e-6,
                    atol=np.concatenate([np.full(size, 1e-10), np.full(size * size, 1e-16)]), max_step=0.05,
                    t_eval=samples)
    if not sol.success:
        raise RuntimeError(f"path {path}, {law}: the mean and covariance equations did not solve: {sol.message}")
    mean, p = sol.y[:size], sol.y[size:].reshape(size, size, -1)
    noise2 = p[0, 0] + p[1, 1]
    offset2 = mean[0] ** 2 + mean[1] ** 2
    rms = math.sqrt(np.mean(noise2 + offset2))
    window = sol.t[-1] - sol.t[0]
    var = []
    for j in range(0, len(sol.t), 10):
        a = loop(sol.t[j])[0]
        var.append(_window_variance_rate(a, p[:, :, j], mean[:, j]))
    saturated, jitter = [], 0.0
    for j, t in enumerate(sol.t):
        _, _, _, rows, wheels = loop(t)
        c = rows @ (p[:, :, j] + sigma) @ rows.T
        s = np.sqrt(np.diag(c))
        jitter = max(jitter, float(s.max()))
        u = wheels + rows @ mean[:, j]
        inside = multivariate_normal(u, c).cdf(np.full(2, v_max), lower_limit=np.full(2, -v_max))
        saturated.append(1.0 - float(inside))
    spread = math.sqrt(max(np.mean(var), 0.0) / window) / (2.0 * rms) if window > 0 else None
    return {"rms_m": float(rms), "noise_rms_m": float(math.sqrt(np.mean(noise2))), "spread_m": spread,
            "offset_rms_m": float(math.sqrt(np.mean(offset2))), "saturated_fraction": float(np.mean(saturated)),
            "jitter_m_s": jitter, "mean_error_m": [float(mean[0, -1]), float(mean[1, -1])]}
