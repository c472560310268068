"""The mechanisms BENCHMARK.md states: each prediction of rover_cosim.mechanisms against runs of the built FMUs.

Two kinds of test: the prediction against a run made here (the FMUs under
test, through the master, often with one thing changed: the wheel limit, the
seed, the step, the anti-windup), and the committed report's sentences
against the committed numbers (render_markdown only claims a mechanism when
prediction and measurement agree; these tests say how closely they must).
"""
import copy
import functools
import math
from pathlib import Path

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report, mechanisms as mm
from rover_cosim.monitors import BenchmarkMonitor, MotorBenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import control_law, dynamics, kanayama, sliding_mode as sm
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import Trajectory, auto_time_scale

from mechanism_support import COMMITTED, GAINS, committed, fmus   # noqa: F401 (fixtures)

REPO = Path(__file__).resolve().parents[1]
OMEGA_N, ZETA, K_P, TAU = 100.0, 0.7, 1.0, 0.1


def _run(fmus, controller, scenario="nominal", path="I", **kw):
    config = RunConfig(path=path, plant=fmus["RoverPlant"], controller=fmus[controller],
                       sensor_fmu=fmus["PoseSensor"], **kw)
    config = apply_scenario(scenario, config)
    result, metrics, _ = run_case(prepare(config))
    return result, metrics


def _metrics(results, scenario, controller, path):
    (case,) = benchmark.cases_for(results, scenario, controller, path)
    return case["metrics"]


def _text():
    return (COMMITTED / benchmark.REPORT_NAME).read_text()


def _section(text, scenario):
    return text.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]


# -- 1. the integral controller's discrete steering loop (h20) ----------------------------------------


def test_the_discrete_steering_bound_is_where_a_root_leaves_the_unit_circle():
    bound = mm.stable_omega_n_h(ZETA)
    assert bound == pytest.approx(1.0413111231467, rel=1e-12)
    for zeta in (0.3, 0.7, 1.0, 2.0):
        a = mm.stable_omega_n_h(zeta)
        inside = abs(mm.steering_roots(1.0, zeta, a * (1 - 1e-6))[0])
        outside = abs(mm.steering_roots(1.0, zeta, a * (1 + 1e-6))[0])
        assert inside < 1.0 < outside, f"zeta = {zeta}: |lambda| = {inside}, {outside}"
        assert mm.steering_roots(1.0, zeta, a)[0].real == pytest.approx(-1.0, abs=1e-9), "it leaves through -1"
    # the other Jury condition, |det| = |1 - 2 zeta a| < 1, i.e. a < 1/zeta, is the looser one
    assert 1.0 / ZETA > bound
    # at 20 ms the heading error is multiplied by a real -5.15 per step
    root = mm.steering_roots(OMEGA_N, ZETA, 0.02)[0]
    assert root.imag == 0.0 and root.real == pytest.approx(-5.1495454, rel=1e-6)


@pytest.mark.parametrize("factor, stable", [(0.97, True), (1.03, False)])
def test_the_integral_controller_loses_the_path_just_beyond_the_predicted_step(fmus, factor, stable):
    """Path II, 1 mrad heading offset, 400 steps at h = 0.97 and 1.03 of the predicted 10.41 ms."""
    h = factor * mm.max_stable_step(OMEGA_N, ZETA)
    _, metrics = _run(fmus, "IntegralController", path="II", step=h, stop_time=400 * h, offset=(0.0, 1e-3),
                      output_interval=400 * h)
    m = metrics.as_dict()
    if stable:
        assert m["max_error_m"] < 1e-3 and m["saturated_fraction"] == 0.0, (h, m["max_error_m"])
    else:
        assert m["max_error_m"] > 0.05 and m["saturated_fraction"] > 0.5, (h, m["max_error_m"])


def test_at_20_ms_the_heading_error_grows_by_the_predicted_root(fmus):
    """h20 on path II from the reference start: the first step's round-off-sized heading gap theta - theta_des is
    multiplied by the root -5.15 at each step until the wheels reach their limit (the steering loop alone: the
    guidance's own dependence on the pose, k_p/omega_n = 1 % of it, is left out of the model)."""
    h = 0.02
    result, _ = _run(fmus, "IntegralController", scenario="h20", path="II", stop_time=10 * h, output_interval=h)
    gap = np.array(result["theta"]) - np.array(result["theta_des"])
    ratios = gap[3:6] / gap[2:5]
    root = mm.steering_roots(OMEGA_N, ZETA, h)[0].real
    np.testing.assert_allclose(ratios, root, rtol=0.025, err_msg="growth per step of the heading error")  # seen 1.6 %
    assert abs(gap[1]) < 1e-5 < 1e-3 < abs(gap[6]), "from round-off size to the wheel limit in five steps"


def test_the_committed_step_sentences_state_the_bound(committed):
    f = committed["mechanisms"]["integral_steering"]
    assert f["stable_omega_n_h"] == pytest.approx(mm.stable_omega_n_h(ZETA), rel=1e-15)
    by_step = {e["step_s"]: e for e in f["steps"]}
    assert by_step[0.02]["root_modulus"] > 1.0 > by_step[0.005]["root_modulus"] and by_step[0.001]["root_modulus"] < 1
    h20, h5 = _section(_text(), "h20"), _section(_text(), "h5")
    assert "Why the integral controller loses the path" in h20 and "= 1.041, h < 10.4 ms" in h20
    assert "multiplied by -5.15 at every step" in h20
    assert "The integral controller is stable at this step" in h5 and "here ω_n h = 0.5" in h5
    for p in committed["paths"]:
        assert _metrics(committed, "h20", "IntegralController", p)["tube_time_s"] is None, p


# -- 2. pose noise through the integral controller (noise) -------------------------------------------


def test_the_wheel_jitter_is_the_linearised_loops_response_to_the_noise(fmus):
    """Path I with the noise scenario's sensor and the wheel limit out of reach (1 m/s): the measured spread of
    (v_R - v_L)/2 is the discrete Lyapunov prediction, and the RMS error stays below 0.1 mm."""
    result, metrics = _run(fmus, "IntegralController", scenario="noise", stop_time=20.0, output_interval=0.001,
                           time_scale=auto_time_scale("I", WHEEL_BASE, V_MAX),   # the path of the benchmark
                           sets={"plant.v_max": 1.0, "controller.v_max": 1.0})
    t = np.array(result["time"])
    half = 0.5 * (np.array(result["v_R"]) - np.array(result["v_L"]))[t >= 5.0]
    speed = 4 * math.pi / auto_time_scale("I", WHEEL_BASE, V_MAX)
    sigma = mm.heading_noise(0.01, 0.002, K_P, speed)
    predicted = mm.wheel_jitter(OMEGA_N, ZETA, 0.001, WHEEL_BASE, sigma)
    assert half.std() == pytest.approx(predicted, rel=0.03), (half.std(), predicted)   # seen 1.0 %
    assert predicted == pytest.approx(mm.wheel_jitter_continuous(OMEGA_N, ZETA, 0.001, WHEEL_BASE, sigma), rel=0.05)
    assert metrics.as_dict()["rms_error_m"] < 1e-4, "without the limit the noise costs almost nothing"
    # both channels count: heading noise alone gives less
    assert mm.wheel_jitter(OMEGA_N, ZETA, 0.001, WHEEL_BASE, 0.01) < 0.8 * predicted


def _lag(m, radius):
    """The arc by which the robot ends the lap behind the target on a circle: radius x the heading it did not turn."""
    return radius * (abs(m["path_turned_rad"]) - abs(m["turned_rad"]))


def test_the_noise_lag_is_a_drift_the_same_for_another_seed(fmus, committed):
    """Seed 2 instead of 1: the same growth rate (a random walk would differ by its own size), the same lag, the
    outer wheel short of what the path needs, and the guidance asking for v_max."""
    m1 = _metrics(committed, "noise", "IntegralController", "I")
    monitor = BenchmarkMonitor(settle_time=20.0, tube=0.01, bins=10)
    config = apply_scenario("noise", RunConfig(path="I", plant=fmus["RoverPlant"], controller=fmus["IntegralController"],
                                               sensor_fmu=fmus["PoseSensor"], monitor=monitor, output_interval=0.01))
    config.sensor["seed"] = 2
    result, metrics, meta = run_case(prepare(config))
    assert meta["parameters"]["sensor"]["seed"] == 2
    m2 = metrics.as_dict()
    assert m2["settled_growth_m_s"] == pytest.approx(m1["settled_growth_m_s"], rel=0.15), (m1, m2)
    radius = committed["mechanisms"]["integral_noise"]["paths"]["I"]["radius_m"]
    assert radius == pytest.approx(2.0, rel=1e-12)
    for m in (m1, m2):
        assert m["final_error_m"] == pytest.approx(_lag(m, radius), rel=0.05), m        # seen 3 %
        assert m["settled_mean_v_L_m_s"] < 0.25 - 0.005, "the outer (left) wheel falls short of the 0.25 m/s needed"
    assert _lag(m2, radius) == pytest.approx(_lag(m1, radius), rel=0.15)
    t, v_ref = np.array(result["time"]), np.array(result["v_ref"])
    assert (v_ref[t >= 20.0] >= V_MAX).mean() > 0.9, "the guidance's speed sits at its cap v_max"


def _integral_loop_under_noise(path, clamp_states=True, seconds=None):
    """The noise scenario's loop in plain Python, as the master steps the FMUs: sensor sample k + 1, controller
    (one explicit step, states clamped or not), then the exact plant with the commands clipped.  Returns e(t_j)."""
    from rover_models import kinematics, sensor
    from rover_models.trajectories import reference_start

    h, seed, sigma = 0.001, 1, (0.002, 0.002, 0.01)
    trajectory = Trajectory(path, auto_time_scale(path, WHEEL_BASE, V_MAX))
    start = reference_start(trajectory, WHEEL_BASE)
    x, y, theta, z4, z5 = start["x0"], start["y0"], start["theta0"], start["v_R0"], start["v_L0"]
    n = round((seconds or trajectory.period) / h)
    errors = [0.0]
    for k in range(n):
        ref = trajectory.evaluate(k * h)
        seen = [v + sensor.offset(seed, c, k + 1, 0.0, s) for c, (v, s) in enumerate(zip((x, y, theta), sigma))]
        u1, u2, _, _ = control_law.controller_rates(z4, z5, *seen, *ref, control_law.GUIDANCE_TRACKING,
                                                    control_law.LAW_CORRECTED, OMEGA_N, ZETA, TAU, 0.01, K_P,
                                                    WHEEL_BASE, V_MAX)
        if clamp_states:
            z4, z5 = control_law.integrator_step(z4, z5, u1, u2, h, V_MAX)
        else:
            z4, z5 = z4 + h * u1, z5 + h * u2
        v, omega = kinematics.body_velocity(kinematics.saturate(z5, V_MAX), kinematics.saturate(z4, V_MAX), WHEEL_BASE)
        x, y, theta = kinematics.arc_step(x, y, theta, v, omega, h)
        x_d, y_d = trajectory.evaluate((k + 1) * h)[:2]
        errors.append(math.hypot(x - x_d, y - y_d))
    return np.array(errors)


def test_the_clamp_on_the_wheel_states_is_what_turns_the_noise_into_a_lag(committed):
    """The same loop in plain Python reproduces the committed run; with the states left unclamped (only the plant
    clipping the commands) the error no longer grows."""
    clamped = _integral_loop_under_noise("I")
    settled = clamped[20000:]
    m = _metrics(committed, "noise", "IntegralController", "I")
    assert math.sqrt(np.mean(settled ** 2)) == pytest.approx(m["settled_rms_error_m"], rel=1e-9), "the FMU run"
    free = _integral_loop_under_noise("I", clamp_states=False)[20000:]
    t = np.arange(len(free)) * 0.001
    assert np.polyfit(t, free, 1)[0] < 0.05 * m["settled_growth_m_s"], "no drift without the clamp"
    assert free.max() < 0.02 < settled.max()


def test_the_committed_noise_sentence_states_the_measured_drift(committed):
    m = _metrics(committed, "noise", "IntegralController", "I")
    f = committed["mechanisms"]["integral_noise"]["paths"]["I"]
    assert f["wheel_jitter_m_s"] > f["margin_m_s"] == pytest.approx(V_MAX - 0.25, rel=1e-3)
    assert f["outer_wheel"] == "v_L" and f["outer_wheel_need_m_s"] == pytest.approx(0.25, rel=1e-4)
    text = _section(_text(), "noise")
    assert f"ends {_lag(m, 2.0) / 2.0:.3f} rad behind the target on the 2 m circle" in text
    assert f"the lap's final error, {m['final_error_m']:.3f} m, is that lag" in text
    assert f"still grows at {1e3 * m['settled_growth_m_s']:.2f} mm/s" in text
    assert f"jitter (v_R − v_L)/2 of {f['wheel_jitter_m_s']:.4f} m/s" in text
    assert f"on average against {m['settled_mean_v_L_m_s']:.4f} m/s measured" in text   # noise_drift's sentence
    for p in ("II", "III"):
        other = _metrics(committed, "noise", "IntegralController", p)
        assert other["settled_growth_m_s"] < 0.2 * m["settled_growth_m_s"], f"path {p} does not drift like path I"
        assert committed["mechanisms"]["integral_noise"]["paths"][p]["near_limit_fraction"] < 0.2


# -- 7. the sliding mode's anti-windup (noise) ---------------------------------------------------------


def test_the_old_sliding_mode_anti_windup_holds_e_x_at_k_x_over_lambda_x(fmus):
    """anti_windup = 1 (conditional integration of s) under the noise scenario on path I: s leaves its layers and
    the errors settle where lambda balances k, the same for half the noise and a 10x wider layer; the default
    (re-initialise after phi/k) keeps the RMS error below 1 mm."""
    v_r, omega_r, _ = mm.circle_rates("I", auto_time_scale("I", WHEEL_BASE, V_MAX))
    floor = mm.sliding_mode_stuck_error(v_r, omega_r, sm.LAMBDA_X, sm.K_X, sm.LAMBDA_THETA, sm.K_THETA, sm.K_Y)
    for label, sets, sensor in [("as before", {}, {}),
                                ("half the noise", {}, {"sigma_x": 0.001, "sigma_y": 0.001, "sigma_theta": 0.005}),
                                ("layer 10x wider", {"controller.phi_x": 10 * sm.PHI_X}, {})]:
        config = apply_scenario("noise", RunConfig(path="I", plant=fmus["RoverPlant"],
                                                   controller=fmus["SlidingModeController"],
                                                   sensor_fmu=fmus["PoseSensor"], stop_time=40.0,
                                                   output_interval=0.01,
                                                   sets={"controller.anti_windup": 1, **sets}))
        config.sensor.update(sensor)
        result, metrics, _ = run_case(prepare(config))
        t = np.array(result["time"])
        late = t >= 20.0
        e = np.hypot(np.array(result["x"]) - np.array(result["x_d"]), np.array(result["y"]) - np.array(result["y_d"]))
        assert np.array(result["e_x"])[late].mean() == pytest.approx(sm.K_X / sm.LAMBDA_X, rel=0.03), label  # 0.1 %
        assert np.sqrt(np.mean(e[late] ** 2)) == pytest.approx(floor, rel=0.03), label       # seen 0.8 %
        assert (np.abs(np.array(result["s_x"])[late]) > 10 * sm.PHI_X).all(), f"{label}: s_x far outside its layer"
    _, metrics = _run(fmus, "SlidingModeController", scenario="noise", stop_time=30.0, output_interval=30.0)
    assert metrics.as_dict()["rms_error_m"] < 1e-3, "the default anti-windup has no floor"   # seen 2e-4 m


def test_the_sliding_modes_boundary_layer_passes_the_noise_to_the_wheels(fmus, committed):
    """Under the noise scenario on path I (20 s) a layer 10x wider, k/phi 10x lower, saturates the wheel commands
    on under a quarter as many steps, and tracks no worse."""
    runs = {}
    for label, sets in (("as built", {}), ("10x wider", {"controller.phi_x": 10 * sm.PHI_X,
                                                         "controller.phi_theta": 10 * sm.PHI_THETA})):
        runs[label] = _run(fmus, "SlidingModeController", scenario="noise", stop_time=20.0, output_interval=20.0,
                           sets=sets)[1].as_dict()
    assert runs["as built"]["saturated_fraction"] == pytest.approx(
        _metrics(committed, "noise", "SlidingModeController", "I")["saturated_fraction"], rel=0.1)
    assert runs["10x wider"]["saturated_fraction"] < 0.25 * runs["as built"]["saturated_fraction"], runs
    assert runs["10x wider"]["rms_error_m"] < runs["as built"]["rms_error_m"], runs
    assert "they are narrow for this noise" in _section(_text(), "noise")


def test_the_committed_sliding_mode_is_in_the_tube_under_noise(committed):
    for p in committed["paths"]:
        m = _metrics(committed, "noise", "SlidingModeController", p)
        assert m["tube_time_s"] is not None and m["settled_max_error_m"] < 0.01, p
    s = committed["mechanisms"]["sliding_mode_hold"]
    assert s["along_track_floor_m"] == sm.K_X / sm.LAMBDA_X and s["time_constant_s"] == sm.PHI_X / sm.K_X
    assert f"k_x/λ_x = {1e2 * s['along_track_floor_m']:.2f} cm" in _section(_text(), "noise")


# -- 3. the sample-and-hold (nominal) ----------------------------------------------------------------------


def test_the_committed_nominal_errors_are_the_half_step_delay(committed):
    delay = committed["mechanisms"]["hold_delay"]
    assert sorted(delay) == ["KanayamaController", "PIDController", "SlidingModeController"]
    for controller, by_path in delay.items():
        assert by_path["I"] < 1e-15, "a circle at constant speed: no disturbance (round-off of the derivatives)"
        assert _metrics(committed, "nominal", controller, "I")["settled_rms_error_m"] < benchmark.ROUND_OFF_M
        for p in ("II", "III"):
            measured = _metrics(committed, "nominal", controller, p)["settled_rms_error_m"]
            assert measured == pytest.approx(by_path[p], rel=0.01), (controller, p)   # seen 0.05 %
    order = sorted(delay, key=lambda c: delay[c]["II"])
    assert order[0] == "SlidingModeController" and delay["PIDController"]["II"] > 20 * delay[order[0]]["II"]
    assert "predicts every settled RMS error on the other paths within" in _section(_text(), "nominal")


@pytest.mark.parametrize("scenario", ["h5", "h20"])
def test_the_half_step_delay_predicts_the_coarser_steps_too(committed, scenario):
    h = {"h5": 0.005, "h20": 0.02}[scenario]
    s = auto_time_scale("II", WHEEL_BASE, V_MAX)
    for controller in ("KanayamaController", "SlidingModeController"):
        predicted = mm.hold_delay_error("II", s, benchmark.MECHANISM_LAWS[controller][0], GAINS[controller], h, 20.0)
        measured = _metrics(committed, scenario, controller, "II")["settled_rms_error_m"]
        assert measured == pytest.approx(predicted, rel=0.05), (scenario, controller)


def test_the_hold_delay_model_is_the_law_it_names():
    with pytest.raises(ValueError, match="law 'integral' has no continuous model here"):
        mm.hold_delay_error("II", 55.739, "integral", {}, 0.001, 20.0)


# -- 4. a pose bias ----------------------------------------------------------------------------------------


def test_the_committed_bias_errors_are_the_balanced_heading_terms(committed):
    bias = committed["mechanisms"]["bias"]
    assert sorted(bias) == sorted(benchmark.CONTROLLERS)
    for controller, by_path in bias.items():
        for p, predicted in by_path.items():
            measured = _metrics(committed, "bias", controller, p)["settled_rms_error_m"]
            assert measured == pytest.approx(predicted, rel=0.03), (controller, p)     # seen 2.1 %
    offsets = committed["mechanisms"]["bias_offsets"]
    assert offsets["KanayamaController"]["offset_m"] == pytest.approx(
        kanayama.K_THETA * math.sin(0.05) / kanayama.K_Y * math.hypot(1, 0.1169 / kanayama.K_X), rel=1e-3)
    assert offsets["SlidingModeController"]["offset_m"] == pytest.approx(math.tan(0.05) / sm.K_Y, rel=1e-12)
    assert offsets["PIDController"]["offset_m"] == 0.0
    assert offsets["IntegralController"]["offset_m"] == pytest.approx(
        2 * offsets["IntegralController"]["speed_m_s"] * math.sin(0.025) / K_P, rel=1e-12)
    last = committed["rankings"]["bias"][-1]["controller"]
    assert last == "KanayamaController" and max(offsets, key=lambda c: offsets[c]["offset_m"]) == last
    assert "Why Kanayama is last" in _section(_text(), "bias")


# -- 7. a wheel the controller does not know is slow (mismatch) ------------------------------------------


def test_the_committed_mismatch_error_of_the_integral_controller_is_its_proportional_position_loop(committed):
    f = committed["mechanisms"]["integral_mismatch"]
    for p, predicted in f.items():
        measured = _metrics(committed, "mismatch", "IntegralController", p)["settled_rms_error_m"]
        assert measured == pytest.approx(predicted, rel=0.02), p                          # seen 0.7 %
    # the path I number by hand: z4 = v + b w/2, z5 = (v - b w/2)/0.95 with b = 0.30, w < 0 (clockwise)
    v, w = Trajectory("I", auto_time_scale("I", WHEEL_BASE, V_MAX)).body_velocity(0.0)
    dv = 0.5 * ((v + 0.15 * w) + (v - 0.15 * w) / 0.95) - v
    assert f["I"] == pytest.approx((1 + TAU * K_P) * dv / K_P, rel=1e-9)
    assert "Why the integral controller is last" in _section(_text(), "mismatch")
    for c in ("PIDController", "SlidingModeController"):
        assert _metrics(committed, "mismatch", c, "II")["settled_rms_error_m"] < 0.2 * f["II"], c


# -- 5. a wheel limit below the path's need (tight) ---------------------------------------------------------


def test_the_committed_tight_integral_speed_is_the_turn_limited_speed(committed):
    t = committed["mechanisms"]["integral_tight"]["paths"]
    assert list(t) == ["I"], "path I, the circle, is the one over the limit all lap"
    speed = t["I"]["speed_m_s"]
    assert speed == pytest.approx(0.24 - 0.5 * WHEEL_BASE * 2 * math.pi / auto_time_scale("I", WHEEL_BASE, V_MAX),
                                  rel=1e-9)
    m = _metrics(committed, "tight", "IntegralController", "I")
    assert m["settled_mean_speed_m_s"] == pytest.approx(speed, rel=0.01)                    # seen 0.15 %
    turned = {c: _metrics(committed, "tight", c, "I")["turned_rad"] / _metrics(committed, "tight", c, "I")[
        "path_turned_rad"] for c in benchmark.CONTROLLERS}
    assert _metrics(committed, "tight", "IntegralController", "I")["path_turned_rad"] == pytest.approx(-2 * math.pi,
                                                                                                      rel=1e-9)
    assert turned["IntegralController"] > 0.95 and all(turned[c] < 0.8 for c in turned if c != "IntegralController")
    assert "Why the integral controller is first" in _section(_text(), "tight")


def test_the_inner_wheel_gives_way_when_the_outer_one_is_clamped():
    """One controller step with the outer (left) wheel state at the limit and the heading behind: the wheel
    difference still grows (the turn is kept), by lowering the inner wheel."""
    v_max = 0.24
    z5 = v_max                     # left, outer on path I (clockwise)
    z4 = v_max - 0.03
    u1, u2, _, _ = control_law.controller_rates(z4, z5, 0.0, 0.0, 0.01, 0.0, -0.01, 0.2338, 0.0, 0.0, 0.0,
                                                control_law.GUIDANCE_TRACKING, control_law.LAW_CORRECTED, OMEGA_N,
                                                ZETA, TAU, 0.01, K_P, WHEEL_BASE, v_max)
    z4n, z5n = control_law.integrator_step(z4, z5, u1, u2, 0.001, v_max)
    assert z5n == v_max and z4n < z4, "outer clamped, inner lowered"
    assert z5n - z4n > z5 - z4, "the clockwise turn grows"


def test_a_law_that_clips_its_wheels_loses_the_turn_as_it_falls_behind(fmus):
    """Kanayama in the tight scenario on path I: the outer (left) wheel command sits at the limit, the along-track
    error grows, the speed it asks for grows with it, and the turn rate falls short of the path's."""
    result, _ = _run(fmus, "KanayamaController", scenario="tight", stop_time=20.0, output_interval=0.01)
    t = np.array(result["time"])
    v_L, v_R, e_x = (np.array(result[k]) for k in ("v_L", "v_R", "e_x"))
    s = auto_time_scale("I", WHEEL_BASE, V_MAX)
    v_r, omega_r = Trajectory("I", s).body_velocity(0.0)
    late = (t >= 10.0) & (t <= 20.0)
    assert (v_L[late] >= 0.24 * (1 - 1e-9)).mean() > 0.95, "outer wheel at the limit"
    early, later = e_x[(t >= 5.0) & (t < 6.0)].mean(), e_x[(t >= 19.0) & (t <= 20.0)].mean()
    assert 0.0 < early < later, "falling behind, more and more"
    turn = (v_R[late] - v_L[late]) / WHEEL_BASE
    assert abs(turn.mean()) < 0.9 * abs(omega_r), "the turn rate goes"
    # the inner wheel: v_r cos e_theta + K_x e_x - b omega/2 rises with the speed demand
    assert v_R[late].mean() > 0.24 - WHEEL_BASE * abs(omega_r) + 0.005


# -- 6. a start off the path (offset) -----------------------------------------------------------------------


def test_the_committed_offset_decay_is_exp_minus_k_p_t(committed):
    f = committed["mechanisms"]["integral_offset"]
    assert f["decay_time_s"] == pytest.approx(math.log(5.0) / K_P, rel=1e-12)
    for p in committed["paths"]:
        m = _metrics(committed, "offset", "IntegralController", p)
        assert m["wide_tube_m"] == pytest.approx(0.05)
        assert m["tube_time_s"] - m["wide_tube_time_s"] == pytest.approx(f["decay_time_s"], rel=0.05), p  # seen 3 %
    for c in ("KanayamaController", "PIDController", "SlidingModeController"):
        decay = {p: _metrics(committed, "offset", c, p)["tube_time_s"] - _metrics(committed, "offset", c, p)[
            "wide_tube_time_s"] for p in committed["paths"]}
        assert decay["II"] > decay["I"] and decay["III"] > decay["I"], (c, decay)   # per metre: slower on II, III
    text = _section(_text(), "offset")
    assert "Why the integral controller recovers first" in text and "ln 5/k_p = 1.61 s" in text
    assert "their error falls more slowly on a slower path" in text


# -- 9. a pose held while the reference moves on (odometry) ----------------------------------------------

#: The odometry's defaults (rover_models.odometry): 1000 counts per 3 revolutions, T_s = 10 ms.
COUNTS_PER_REV, T_S = 1000.0 / 3.0, 0.01
#: Counts this many times finer: no dither (BENCHMARK.md states the factor from the same constant).
FINE = benchmark_report.FINE_COUNTS * COUNTS_PER_REV


@functools.lru_cache(maxsize=1)
def _retuned():
    """rover5.retuned_gains()'s parameters by controller (a root search: computed once)."""
    from rover_cosim import rover5

    return {k: dict(v["parameters"]) for k, v in rover5.retuned_gains()["controllers"].items()}


def _gains(controller, retuned=True):
    from rover_cosim import rover5

    return {**rover5.PUBLISHED[controller], **(_retuned()[controller] if retuned else {})}


def _path_I_rates():
    v_r, omega_r = Trajectory("I", auto_time_scale("I", WHEEL_BASE, V_MAX)).body_velocity(0.0)
    return v_r, omega_r, V_MAX - (v_r + 0.5 * WHEEL_BASE * abs(omega_r))


@pytest.mark.parametrize("retuned", [False, True], ids=["published", "retuned"])
def test_the_held_pose_ramp_is_the_laws_proportional_gains(retuned):
    """S = G_x v_r -/+ (b/2) G_theta omega_r, with the gains at zero error read off each law's equations."""
    for v_r, omega_r in ((0.2338, -0.1169), (0.25, 0.3)):
        for controller, g_x, g_theta in (
                ("KanayamaController", lambda g: g["K_x"], lambda g: v_r * g["K_theta"]),
                ("PIDController", lambda g: g["Kp_x"], lambda g: v_r * g["Kd_y"]),
                ("SlidingModeController", lambda g: g["lambda_x"] + g["k_x"] / g["phi_x"],
                 lambda g: g["lambda_theta"] + g["k_theta"] / g["phi_theta"] + g["k_y"] * v_r)):
            g = _gains(controller, retuned)
            ramp = mm.held_pose_ramp(benchmark.MECHANISM_LAWS[controller][0], g, v_r, omega_r, WHEEL_BASE)
            expected = (g_x(g) * v_r - 0.5 * WHEEL_BASE * g_theta(g) * omega_r,
                        g_x(g) * v_r + 0.5 * WHEEL_BASE * g_theta(g) * omega_r)
            np.testing.assert_allclose(ramp, expected, rtol=1e-6, err_msg=f"{controller}, omega_r = {omega_r}")


@pytest.mark.parametrize("half, headroom", [(0.099, 0.0278), (0.049, 0.0278), (0.5, 0.013), (0.02, 0.0278)])
def test_the_limit_share_is_where_the_clipped_mean_is_the_paths_wheel_speed(half, headroom):
    """The band [m - A, m + A] (uniform), and the N = 10 levels: find by bisection the centre m at which the
    clipped mean is the path's wheel speed, and count what is at the limit (measured relative to n = 0)."""
    def centre(values_at):
        lo, hi = -1.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if np.minimum(values_at(mid), headroom).mean() < 0.0 else (lo, mid)
        return 0.5 * (lo + hi)

    band = np.linspace(-half, half, 100001)
    m = centre(lambda c: c + band)
    assert mm.held_pose_limit_share(2 * half / T_S, T_S, headroom) == pytest.approx(
        (m + band >= headroom).mean(), abs=1e-4), (half, headroom)
    levels = (2 * half / T_S) * 0.001 * (np.arange(10) - 4.5)
    m = centre(lambda c: c + levels)
    assert mm.held_pose_limit_levels(2 * half / T_S, 0.001, T_S, headroom) == (m + levels >= headroom - 1e-12).mean()


def _odometry_share(fmu_dir, controller, sensor=None, step=0.001, stop_time=10.0, scenario="odometry", plant=None):
    """The share of steps at the limit of ``controller`` retuned, path I, an odometry scenario, 10 s (measured on
    the commands, as the benchmark measures it)."""
    fmus = {n: fmu_dir / f"{n}.fmu" for n in ("RoverPlant", "RoverPlantDynamic", "PoseSensor", "OdometrySensor",
                                               controller)}
    retuned = _retuned()[controller]
    sets = {f"controller.{k}": v for k, v in retuned.items()}
    config = apply_scenario(scenario, RunConfig(path="I", plant=fmus["RoverPlant"], controller=fmus[controller],
                                                  sensor_fmu=fmus["PoseSensor"], stop_time=stop_time, step=step,
                                                  output_interval=stop_time, sets=sets,
                                                  monitor=benchmark.MONITOR if scenario == "odometry" else
                                                  MotorBenchmarkMonitor(20.0, 0.01, 10)), fmus=fmus)
    config.sensor.update(sensor or {})
    config.sets.update({f"plant.{k}": v for k, v in (plant or {}).items()})   # the scenario's own plant's
    _, metrics, meta = run_case(prepare(config))
    assert all(meta["parameters"]["plant"][k] == v for k, v in (plant or {}).items())
    assert all(meta["parameters"]["controller"][k] == v for k, v in retuned.items()), "the retuned gains ran"
    return metrics.as_dict()["saturated_fraction"]


@pytest.mark.parametrize("controller, sensor, dither", [
    ("PIDController", {}, True),
    ("SlidingModeController", {}, True),
    ("KanayamaController", {}, True),
    ("PIDController", {"T_s": 0.005}, True),
    ("PIDController", {"T_s": 0.02}, True),
    ("PIDController", {"counts_per_rev": FINE}, False),
    ("KanayamaController", {"counts_per_rev": FINE}, False),
    ("PIDController", {"counts_per_rev": FINE, "T_s": 0.005}, False),
], ids=["PID", "sliding mode", "Kanayama", "PID T_s 5 ms", "PID T_s 20 ms", "PID fine counts", "Kanayama fine counts",
        "PID fine counts T_s 5 ms"])
def test_the_share_at_the_limit_is_the_held_pose_prediction(fmu_dir, controller, sensor, dither):
    """The retuned controller on path I with the odometry, 10 s from the reference start (the share is that of
    the whole lap within 0.001 on path I, a circle at constant speed: 0.474 for the PID over 10 s and the lap).
    With the Rover 5's counts the dithered band 1 - sqrt(H/A) holds within 0.015 (seen at most 0.0125, T_s = 5 ms;
    the band's width is the model's, uncertain by about one of the N levels' spacing S h); with counts 100 times
    finer there is no dither and the share is the whole number of levels at the limit, within 0.01 (seen 0.002)."""
    v_r, omega_r, headroom = _path_I_rates()
    T_s = sensor.get("T_s", T_S)
    law = benchmark.MECHANISM_LAWS[controller][0]
    slope = max(mm.held_pose_ramp(law, _gains(controller), v_r, omega_r, WHEEL_BASE))
    predicted = (mm.held_pose_limit_share(slope, T_s, headroom) if dither else
                 mm.held_pose_limit_levels(slope, 0.001, T_s, headroom))
    measured = _odometry_share(fmu_dir, controller, sensor)
    assert measured == pytest.approx(predicted, abs=0.015 if dither else 0.01), (controller, sensor, predicted)
    assert predicted == pytest.approx(mm.held_pose_saturation("I", auto_time_scale("I", WHEEL_BASE, V_MAX), law,
                                                              _gains(controller), WHEEL_BASE, V_MAX, T_s,
                                                              h=None if dither else 0.001, samples=8), abs=1e-9)


def test_stepping_at_the_sample_period_leaves_no_ramp(fmu_dir):
    """h = T_s = 10 ms: every step sees a fresh sample, the held pose does not ramp, and the retuned controllers'
    shares at the limit fall from 25-47 % to below 1 % (seen 0.4 %, the PID: the counts' dither alone)."""
    for controller in ("PIDController", "SlidingModeController", "KanayamaController"):
        assert _odometry_share(fmu_dir, controller, step=T_S, stop_time=20.0) < 0.01, controller


@pytest.mark.parametrize("controller", ["PIDController", "SlidingModeController", "KanayamaController"])
def test_on_the_motors_the_battery_adds_the_rest(fmu_dir, controller):
    """dynamic-odometry, path I, 10 s: with the battery at 14.4 V instead of 7.2 V (BATTERY_OUT_OF_REACH times),
    out of the PI driver's reach, the share at the limit is the kinematic plant's held-pose prediction within
    0.015 (MOTORS_HELD_POSE_WITHIN; seen at most 0.006); at 7.2 V it is above it by more than 0.03 (seen 0.07
    for the PID), as in the committed run, unless the driver's anti-windup is off."""
    v_r, omega_r, headroom = _path_I_rates()
    slope = max(mm.held_pose_ramp(benchmark.MECHANISM_LAWS[controller][0], _gains(controller), v_r, omega_r,
                                  WHEEL_BASE))
    predicted = mm.held_pose_limit_share(slope, T_S, headroom)
    within = benchmark_report.MOTORS_HELD_POSE_WITHIN   # the tolerance BENCHMARK.md states
    high = _odometry_share(fmu_dir, controller, scenario="dynamic-odometry",
                           plant={"V_bat": benchmark_report.BATTERY_OUT_OF_REACH * dynamics.V_RATED})
    assert high == pytest.approx(predicted, abs=within), (controller, predicted)
    if controller == "PIDController":
        assert _odometry_share(fmu_dir, controller, scenario="dynamic-odometry") > predicted + 0.03
        # at 7.2 V without the driver's back-calculation (T_t -> infinity) its integrator makes up what the
        # voltage limit loses, and the track's mean speed is its clipped command's again (seen 0.4757)
        no_anti_windup = _odometry_share(fmu_dir, controller, scenario="dynamic-odometry", plant={"T_t": 1e6})
        assert no_anti_windup == pytest.approx(predicted, abs=within)


def test_the_committed_odometry_shares_are_the_held_pose_prediction(committed):
    f = benchmark_report.held_pose_facts(committed, "odometry")
    assert f["T_s"] == T_S and f["count_m"] / f["reference_step_m"] > 2, "a count spans more than two steps"
    for label, c in f["controllers"].items():
        for p, predicted in c["predicted"].items():
            measured = c["measured"][p]
            if label.endswith(benchmark.RETUNED):
                within = 0.01 if p == "I" else benchmark_report.HELD_POSE_AGREE   # seen 0.4 and 1.6 points
                assert measured == pytest.approx(predicted, abs=within), (label, p)
                assert predicted > 0.02, (label, p)
            else:
                assert predicted == 0.0 and measured < 1e-3, (label, p)
    for label in ("IntegralController", "IntegralController" + benchmark.RETUNED):
        assert all(c["metrics"]["saturated_fraction"] == 0.0 for c in benchmark.cases_for(committed, "odometry", label))
    dynamic = benchmark_report.held_pose_facts(committed, "dynamic-odometry")["controllers"]
    for label, c in dynamic.items():
        assert all(c["measured"][p] >= c["predicted"][p] for p in c["predicted"]), f"{label}: a lower bound"
    top = max(benchmark.cases_for(committed, "odometry"), key=lambda c: c["metrics"]["saturated_fraction"])
    assert (top["controller"], top["path"]) == ("PIDController (retuned)", "I")
    pid = f["controllers"][top["controller"]]
    text = _section(_text(), "odometry")
    assert "Wheel commands are at the limit on up to 47.4 % of the steps (PID (retuned), path I)" in text
    assert f"S = {abs(pid['ramp_m_s2']):.3g}, " in text and f"headroom H = {pid['headroom_m_s']:.4f} m/s" in text
    assert f"predicted {100 * pid['predicted']['I']:.1f} %" in text and "against the measured 47.4 %" in text
    assert "It is the hold, not the counts" in text and "not to a defect of the implementation" in text
    assert f"with counts {benchmark_report.FINE_COUNTS} times finer" in text, "the factor the test above runs"
    dynamic_text = _section(_text(), "dynamic-odometry")
    assert "is below the measured 53.8 %" in dynamic_text
    # the battery the prose names is the one the test above doubles, and the tolerance is that test's
    assert committed["rover5"]["motors"]["V_bat_V"] == dynamics.V_RATED
    assert (f"out of the driver's reach ({benchmark_report.BATTERY_OUT_OF_REACH * dynamics.V_RATED:g} V)"
            in dynamic_text)
    assert f"within {100 * benchmark_report.MOTORS_HELD_POSE_WITHIN:.1f} percentage points" in dynamic_text


def test_the_held_pose_sentence_follows_the_numbers(committed):
    results = copy.deepcopy(committed)
    for c in benchmark.cases_for(results, "odometry", "PIDController (retuned)"):
        c["metrics"]["saturated_fraction"] += 0.05
    for c in benchmark.cases_for(results, "dynamic-odometry", "KanayamaController (retuned)", "II"):
        c["metrics"]["saturated_fraction"] = 0.0
    text = benchmark.render_markdown(results)
    assert "does not predict the shares of steps at the limit" in _section(text, "odometry")
    assert "It is the hold" not in _section(text, "odometry")
    assert "The same held pose drives" not in _section(text, "dynamic-odometry")


# -- the sentences follow the numbers ---------------------------------------------------------------------


def test_a_mechanism_is_claimed_only_when_prediction_and_measurement_agree(committed):
    results = copy.deepcopy(committed)
    for c in benchmark.cases_for(results, "bias", "KanayamaController"):
        c["metrics"]["settled_rms_error_m"] *= 1.2
    for c in benchmark.cases_for(results, "nominal", "PIDController"):
        c["metrics"]["settled_rms_error_m"] *= 1.2
    for c in benchmark.cases_for(results, "offset", "IntegralController"):
        c["metrics"]["wide_tube_time_s"] -= 1.0
    text = benchmark.render_markdown(results)
    assert "does not predict the settled RMS errors (off by up to" in _section(text, "bias")
    assert "does not predict the settled RMS errors (off by up to" in _section(text, "nominal")
    assert "not the ln 5/k_p = 1.61 s its guidance alone would give" in _section(text, "offset")
    assert "Why the integral controller recovers first" not in _section(text, "offset")
    assert "Why the integral controller recovers first" in _section(benchmark.render_markdown(committed), "offset")
