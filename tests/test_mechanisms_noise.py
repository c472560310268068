"""Pose noise through Kanayama's, the PID's and the sliding mode's loops (rover_cosim.mechanisms.noise_laws), and
the integral controller's tube at the end of paths II and III: predictions against runs of the built FMUs, and the
committed report's sentences against the committed numbers.

The noise scenario: sigma 2 mm in x and y, 0.01 rad in theta, a new sample every 1 ms step, seed 1.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from rover_cosim import benchmark_report as br
from rover_cosim.mechanisms import noise_laws as nl
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import kanayama, pid
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import Trajectory, auto_time_scale

from mechanism_support import metrics_of, section, LAWS, committed, fmus   # noqa: F401 (fixtures)

REPO = Path(__file__).resolve().parents[1]
SIGMA_XY, SIGMA_THETA, H, SETTLE = 0.002, 0.01, 0.001, 20.0
SCALE_I = auto_time_scale("I", WHEEL_BASE, V_MAX)


def _section(scenario="noise"):
    return section(scenario)


def _noise_run(fmus, controller, path="I", seed=1, sets=None, output_interval=None):
    """The noise scenario's run of ``controller`` (the benchmark's time scale, kept when v_max is raised)."""
    monitor = BenchmarkMonitor(settle_time=SETTLE, tube=0.01, bins=10)
    config = apply_scenario("noise", RunConfig(
        path=path, plant=fmus["RoverPlant"], controller=fmus[controller], sensor_fmu=fmus["PoseSensor"],
        monitor=monitor, time_scale=auto_time_scale(path, WHEEL_BASE, V_MAX), sets=sets or {},
        output_interval=output_interval))
    config.sensor["seed"] = seed
    result, metrics, meta = run_case(prepare(config))
    assert meta["parameters"]["sensor"]["seed"] == seed
    return result, metrics.as_dict()


def _predict(controller, path="I", **kw):
    law, gains = LAWS[controller]
    return nl.noise_prediction(path, auto_time_scale(path, WHEEL_BASE, V_MAX), law, gains, SIGMA_XY, SIGMA_THETA, H,
                               WHEEL_BASE, V_MAX, SETTLE, **kw)


# -- the pieces of the prediction ----------------------------------------------------------------------------------


def test_the_gaussian_expectations_are_their_integrals():
    from scipy import integrate
    from scipy.stats import multivariate_normal, norm

    for a, c, rho in [(0.3, -0.5, 0.6), (-1.2, 0.8, -0.4), (1e-14, 0.7, 0.2), (2.0, 1.5, 0.9)]:
        expected = multivariate_normal([0, 0], [[1, rho], [rho, 1]]).cdf([-a, -c])
        assert nl.bivariate_upper(a, c, rho) == pytest.approx(expected, abs=1e-7), (a, c, rho)
    mu_x, s_x, mu_u, s_u, c, rho = 0.3e-3, 2e-3, 0.25, 0.021, 0.2778, 0.7
    cond_s = s_u * math.sqrt(1 - rho * rho)

    def integrand(x):
        return x * norm.pdf(x, mu_x, s_x) * norm.sf((c - mu_u - rho * s_u / s_x * (x - mu_x)) / cond_s)

    expected = integrate.quad(integrand, 0.0, mu_x + 12 * s_x)[0]
    assert nl.upper_mean(mu_x, s_x, 0.0, mu_u, s_u, c, rho) == pytest.approx(expected, rel=1e-6)
    expected = integrate.quad(lambda u: (u - c) * norm.pdf(u, mu_u, s_u), c, mu_u + 12 * s_u)[0]
    assert nl.clip_excess(mu_u, s_u, c) == pytest.approx(expected, rel=1e-7)


@pytest.mark.parametrize("controller", sorted(LAWS))
def test_the_continuous_covariance_is_the_held_discrete_loops(controller):
    """The white-noise form of (L1) against the loop held over each 1 ms step (zero-order hold, discrete Lyapunov)."""
    from scipy.linalg import expm, solve_discrete_lyapunov

    law, gains = LAWS[controller]
    v_r = 4 * math.pi / SCALE_I
    a, n, _ = nl.linear_loop(law, gains, v_r, -v_r / 2)
    size = a.shape[0]
    block = np.zeros((size + 3, size + 3))
    block[:size, :size], block[:size, size:] = a * H, n * H
    e = expm(block)
    phi, gamma = e[:size, :size], e[:size, size:]
    p_d = solve_discrete_lyapunov(phi, gamma @ np.diag([SIGMA_XY ** 2, SIGMA_XY ** 2, SIGMA_THETA ** 2]) @ gamma.T)
    p_c = nl.stationary_covariance(law, gains, v_r, -v_r / 2, SIGMA_XY, SIGMA_THETA, H)
    assert math.sqrt(p_d[0, 0] + p_d[1, 1]) == pytest.approx(math.sqrt(p_c[0, 0] + p_c[1, 1]), rel=0.01)


def test_on_the_circle_the_mean_field_settles_where_the_clip_balances():
    """Path I: Kanayama's mean error (integrated from the start by noise_prediction) is the static balance of its
    clipped wheels: each wheel's command raised by its clip's mean loss Delta_W = E[(shift_W + w_W - m_W)^+], with
    K_x e_x - (Delta_L + Delta_R)/2 = omega_r e_y (e_x' = 0), v_r (K_y e_y + K_theta e_theta) = (Delta_R - Delta_L)/b
    (e_theta' = 0) and e_theta = omega_r e_x / v_r (e_y' = 0); the sliding mode keeps no mean error."""
    from scipy.optimize import fsolve

    v_r = 4 * math.pi / SCALE_I
    omega_r = -v_r / 2
    found = _predict("KanayamaController")
    law, gains = LAWS["KanayamaController"]
    sigma = [nl.wheel_jitter(law, gains, v_r, omega_r, SIGMA_XY, SIGMA_THETA, H, WHEEL_BASE, w) for w in "LR"]
    margin = [V_MAX - (v_r - 0.5 * WHEEL_BASE * omega_r), V_MAX - (v_r + 0.5 * WHEEL_BASE * omega_r)]
    assert margin[0] == pytest.approx(0.1 * V_MAX, rel=1e-4), "the left wheel is the outer one, at 90 % of v_max"

    def balance(e):
        e_x, e_y = e * 1e-4
        e_theta = omega_r * e_x / v_r
        dv = kanayama.K_X * e_x
        dw = v_r * (kanayama.K_Y * e_y + kanayama.K_THETA * e_theta)
        shift = (dv - 0.5 * WHEEL_BASE * dw, dv + 0.5 * WHEEL_BASE * dw)
        loss = [nl.clip_excess(s, sg, m) for s, sg, m in zip(shift, sigma, margin)]
        return [1e3 * (dv - 0.5 * (loss[0] + loss[1]) - omega_r * e_y), 1e3 * (dw - (loss[1] - loss[0]) / WHEEL_BASE)]

    e_x, e_y = fsolve(balance, [0.5, -2.0], xtol=1e-12) * 1e-4
    assert found["mean_error_m"][0] == pytest.approx(e_x, rel=0.01)
    assert found["mean_error_m"][1] == pytest.approx(e_y, rel=0.01)
    assert found["rms_m"] == pytest.approx(math.sqrt(found["noise_rms_m"] ** 2 + e_x ** 2 + e_y ** 2), rel=0.01)
    assert _predict("SlidingModeController")["offset_rms_m"] < 1e-9


# -- against runs of the FMUs -------------------------------------------------------------------------------------


def test_with_the_limit_out_of_reach_every_error_is_the_linear_loops(fmus, committed):
    """Path I with v_max raised in plant and controller (the same path, the same time scale): each law's settled RMS
    error is the linearised loop's, within 5 %; sliding mode's is the one it has with the limit (the clip cost it
    nothing), Kanayama's and the PID's fall by more than a third; the outer (left) wheel's command jitters with the
    predicted standard deviation."""
    raised = {"plant.v_max": br.RAISED_V_MAX, "controller.v_max": br.RAISED_V_MAX}
    for controller in LAWS:
        result, m = _noise_run(fmus, controller, sets=raised, output_interval=H)
        assert m["saturated_fraction"] == 0.0, controller
        late = np.array(result["time"]) >= SETTLE
        jitter = committed["mechanisms"]["noise_laws"][controller]["I"]["jitter_m_s"]
        assert np.array(result["v_L_cmd"])[late].std() == pytest.approx(jitter, rel=br.AGREE), controller
        linear = committed["mechanisms"]["noise_laws"][controller]["I"]["noise_rms_m"]
        assert m["settled_rms_error_m"] == pytest.approx(linear, rel=br.AGREE), controller   # seen 0.3 - 1.3 %
        limited = metrics_of(committed, "noise", controller, "I")["settled_rms_error_m"]
        if controller == "SlidingModeController":
            assert limited == pytest.approx(m["settled_rms_error_m"], rel=0.03)             # seen 1.5 %
        else:
            assert m["settled_rms_error_m"] < 0.67 * limited, controller


@pytest.mark.parametrize("controller", sorted(LAWS))
def test_over_seeds_the_mean_square_is_the_prediction(fmus, committed, controller):
    """Seeds 1 to NOISE_SEEDS on path I: the settled RMS over the seeds (root of the mean square) is the mean-field
    prediction within AGREE, every seed's within NOISE_AGREE, the shares of the steps at the limit within SHARE_AGREE."""
    predicted = committed["mechanisms"]["noise_laws"][controller]["I"]
    runs = [metrics_of(committed, "noise", controller, "I")]
    runs += [_noise_run(fmus, controller, seed=seed)[1] for seed in range(2, br.NOISE_SEEDS + 1)]
    rms = [m["settled_rms_error_m"] for m in runs]
    assert math.sqrt(np.mean(np.square(rms))) == pytest.approx(predicted["rms_m"], rel=br.AGREE), rms
    for m in runs:
        assert m["settled_rms_error_m"] == pytest.approx(predicted["rms_m"], rel=br.NOISE_AGREE), rms
        assert abs(m["saturated_fraction"] - predicted["saturated_fraction"]) < br.SHARE_AGREE, m


def _pid_loop_under_noise(conditional=True, seed=1, path="I"):
    """The noise scenario's PID loop in plain Python, as the master steps the FMUs (sensor sample k + 1, the
    controller's step, then the exact plant): its integrators as the FMU's (conditional) or free.  Returns e(t_j)."""
    from rover_models import kinematics, sensor
    from rover_models.trajectories import reference_start

    trajectory = Trajectory(path, auto_time_scale(path, WHEEL_BASE, V_MAX))
    start = reference_start(trajectory, WHEEL_BASE)
    x, y, theta = start["x0"], start["y0"], start["theta0"]
    xi_x = xi_y = 0.0
    gains = (pid.KP_X, pid.KI_X, pid.KP_Y, pid.KI_Y, pid.KD_Y)
    sigmas = (SIGMA_XY, SIGMA_XY, SIGMA_THETA)
    errors = [0.0]
    for k in range(round(trajectory.period / H)):
        ref = trajectory.evaluate(k * H)
        seen = [sensor.measure(v, sensor.offset(seed, c, k + 1, 0.0, s))
                for c, (v, s) in enumerate(zip((x, y, theta), sigmas))]
        if conditional:
            v_L, v_R, xi_x, xi_y = pid.controller_step(*seen, *ref, xi_x, xi_y, H, *gains, WHEEL_BASE, V_MAX)
        else:
            theta_r, v_r, omega_r = kanayama.reference_posture(*ref[2:])
            e_x, e_y, e_theta = kanayama.error_posture(*seen, ref[0], ref[1], theta_r)
            v, omega = pid.body_command(e_x, e_y, e_theta, xi_x, xi_y, v_r, omega_r, *gains)
            v_L, v_R = (kinematics.saturate(u, V_MAX) for u in kinematics.wheel_speeds(v, omega, WHEEL_BASE))
            xi_x, xi_y = xi_x + H * e_x, xi_y + H * v_r * e_y
        v, omega = kinematics.body_velocity(v_L, v_R, WHEEL_BASE)
        x, y, theta = kinematics.arc_step(x, y, theta, v, omega, H)
        x_d, y_d = trajectory.evaluate((k + 1) * H)[:2]
        errors.append(math.hypot(x - x_d, y - y_d))
    return np.array(errors)


def test_the_pids_conditional_integration_is_what_costs_it_on_path_I(committed):
    """The PID loop in plain Python reproduces the committed run; with its integrators free (the wheels still
    clipped at v_max) the settled error is the linearised loop's within 5 %: the clip alone costs it nothing, its
    anti-windup's rectification costs the rest."""
    settled = _pid_loop_under_noise()[round(SETTLE / H):]
    m = metrics_of(committed, "noise", "PIDController", "I")
    assert math.sqrt(np.mean(settled ** 2)) == pytest.approx(m["settled_rms_error_m"], rel=1e-9), "the FMU run"
    free = _pid_loop_under_noise(conditional=False)[round(SETTLE / H):]
    linear = committed["mechanisms"]["noise_laws"]["PIDController"]["I"]["noise_rms_m"]
    assert math.sqrt(np.mean(free ** 2)) == pytest.approx(linear, rel=br.AGREE)
    assert math.sqrt(np.mean(free ** 2)) < 0.5 * m["settled_rms_error_m"]


def test_the_integral_controller_ends_paths_II_and_III_with_a_shrinking_lag_for_other_seeds(fmus, committed):
    """Seeds TUBE_END_SEEDS: both paths end near the tube with the error shrinking over the last second, an
    along-track lag; after T_s the error grows on average (over 1 s) while the path's outer wheel is within
    NEAR_LIMIT_SIGMAS of the jitter from v_max and shrinks while it is not.  (Which side of the tube a lap ends on is
    the seed's: tests/test_mechanisms_noise23.py.)"""
    for seed in br.TUBE_END_SEEDS:
        for path in ("II", "III"):
            result, m = _noise_run(fmus, "IntegralController", path=path, seed=seed, output_interval=0.01)
            jitter = committed["mechanisms"]["integral_noise"]["paths"][path]["wheel_jitter_m_s"]
            trajectory = Trajectory(path, auto_time_scale(path, WHEEL_BASE, V_MAX))
            t_all = np.array(result["time"])
            need = np.array([v + 0.5 * WHEEL_BASE * abs(w) for v, w in map(trajectory.body_velocity, t_all)])
            e_all = np.hypot(np.array(result["x"]) - np.array(result["x_d"]), np.array(result["y"]) - np.array(result["y_d"]))
            growth = np.gradient(np.convolve(e_all, np.ones(100) / 100, mode="same"), t_all)
            window = (t_all >= SETTLE) & (t_all <= t_all[-1] - 1.0)
            near = need > V_MAX - br.NEAR_LIMIT_SIGMAS * jitter
            assert growth[window & near].mean() > 0.002 and growth[window & ~near].mean() < -0.002, (seed, path)
            t, theta = np.array(result["time"]), np.array(result["theta"])
            dx, dy = np.array(result["x_d"]) - np.array(result["x"]), np.array(result["y_d"]) - np.array(result["y"])
            e, along = np.hypot(dx, dy), np.cos(theta) * dx + np.sin(theta) * dy
            last = t >= t[-1] - 1.0
            assert e[last][0] > 0.01 and np.polyfit(t[last], np.log(e[last]), 1)[0] < -0.3, (seed, path)
            assert along[last].mean() > 0.9 * e[last].mean(), f"seed {seed}, path {path}: a lag along the track"
            assert abs(m["final_error_m"] / 0.01 - 1) < 3 * br.NEAR_TIE, (seed, path, m["final_error_m"])


# -- the committed report -------------------------------------------------------------------------------------------


def test_the_committed_noise_laws_paragraph_states_the_predictions(committed):
    facts = committed["mechanisms"]["noise_laws"]
    text = _section()
    for controller, short in (("KanayamaController", "Kanayama"), ("PIDController", "PID"),
                              ("SlidingModeController", "Sliding mode")):
        predicted = " / ".join(f"{facts[controller][p]['rms_m']:.2e}" for p in committed["paths"])
        measured = " / ".join(f"{metrics_of(committed, 'noise', controller, p)['settled_rms_error_m']:.2e}"
                              for p in committed["paths"])
        assert f"{short} {predicted} m against {measured} m measured" in text, controller
        for p in committed["paths"]:
            m = metrics_of(committed, "noise", controller, p)
            assert m["settled_rms_error_m"] == pytest.approx(facts[controller][p]["rms_m"], rel=br.NOISE_AGREE), p
            assert abs(m["saturated_fraction"] - facts[controller][p]["saturated_fraction"]) < br.SHARE_AGREE, p
        assert facts[controller]["I"]["near_limit_fraction"] == 1.0
    assert facts["SlidingModeController"]["I"]["offset_rms_m"] < 1e-9
    assert "so the clip costs no accuracy" in text
    assert (f"a predicted mean error (the errors' mean, to which the noise adds its spread) of "
            f"{facts['PIDController']['I']['offset_rms_m']:.2e} m on path I") in text
    assert "(tests/test_mechanisms_noise.py)" in text


def test_the_committed_tube_at_the_end_is_a_near_tie(committed):
    ii, iii = (metrics_of(committed, "noise", "IntegralController", p) for p in ("II", "III"))
    assert ii["tube_time_s"] is not None and ii["final_error_m"] < 0.01 < iii["final_error_m"] < 0.011
    assert iii["tube_time_s"] is None
    assert (f"{ii['final_error_m']:.4f} m on path II, in the tube since {ii['tube_time_s']:.2f} s" in _section())
    assert "The two paths differ in the noise's realisation alone" in _section()
