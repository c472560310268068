"""Scenario bias, seen from the first step (rover_cosim.mechanisms.bias_start): the integral controller's effort and
each law's time into the tube.

The integral controller's effort is its steering loop's answer to the step
the bias makes at t0: runs with the wheel limit out of reach give the linear
prediction, and a heading bias that cancels the position bias's turn of the
velocity field (no step) leaves almost none.  The time into the tube is the
last time the quasi-static error (the balanced offset plus the position bias)
is outside it: without the position bias the sliding mode never leaves it.
Then the committed report's sentences against the committed numbers.
"""
import math

import pytest

from rover_cosim import benchmark
from rover_cosim.mechanisms.bias import bias_offset
from rover_cosim.mechanisms.bias_start import bias_step, outside_angle, step_effort, step_swing, tube_exit_time
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import sliding_mode as sm
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import Trajectory, auto_time_scale

from mechanism_support import COMMITTED, committed, fmus   # noqa: F401 (fixtures)

OMEGA_N, ZETA, K_P, H = 100.0, 0.7, 1.0, 0.001
B_X, B_THETA = 0.005, 0.05


def _scale(path):
    return auto_time_scale(path, WHEEL_BASE, V_MAX)


def _run(fmus, controller, path, sensor, **kw):
    """A run with the bias scenario's sensor replaced by ``sensor``, at the benchmark's time scale of ``path``."""
    config = RunConfig(path=path, plant=fmus["RoverPlant"], controller=fmus[controller], sensor_fmu=fmus["PoseSensor"],
                       sensor=sensor, time_scale=_scale(path),
                       monitor=BenchmarkMonitor(settle_time=20.0, tube=0.01, bins=300), **kw)
    _, metrics, _ = run_case(prepare(apply_scenario("nominal", config)))
    return metrics.as_dict()


def _step(path, b_theta=B_THETA):
    return bias_step(path, _scale(path), B_X, 0.0, b_theta, K_P, V_MAX)


def _section(scenario):
    text = (COMMITTED / benchmark.REPORT_NAME).read_text()
    return text.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]


def test_the_bias_step_is_the_heading_bias_less_the_turn_of_the_velocity_field():
    """Paths I and III start heading +x, along the +x position bias: the step is b_theta; path II starts heading +y,
    across it, and c = p_d' - k_p b_p is turned by atan(k_p b_x / v_r) the same way: the step is the difference.
    The turn rate to follow moves by about k_p b_theta (the measured heading taken for the direction of travel)."""
    for path in ("I", "III"):
        assert Trajectory(path, _scale(path)).pose(0.0)[2] == pytest.approx(0.0, abs=1e-12)
        assert _step(path)[0] == pytest.approx(B_THETA, rel=1e-9), path
    v_r = Trajectory("II", _scale("II")).body_velocity(0.0)[0]
    assert Trajectory("II", _scale("II")).pose(0.0)[2] == pytest.approx(math.pi / 2, rel=1e-12)
    assert _step("II")[0] == pytest.approx(B_THETA - math.atan(K_P * B_X / v_r), rel=1e-9)
    for path in ("I", "II", "III"):
        assert _step(path)[1] == pytest.approx(K_P * B_THETA, rel=0.1), path          # seen 0.054, 0.046, 0.053
    # the effort of the loop's answer scales with the step squared (a linear loop)
    d0, w0 = _step("I")
    assert step_effort(OMEGA_N, ZETA, H, WHEEL_BASE, 2 * d0, 2 * w0) == pytest.approx(
        4 * step_effort(OMEGA_N, ZETA, H, WHEEL_BASE, d0, w0), rel=1e-12)


@pytest.mark.parametrize("path", ["I", "II", "III"])
def test_with_the_limit_out_of_reach_the_effort_is_the_steering_loops_answer_to_the_step(fmus, path):
    """The integral controller under the bias, the first 2 s (where the lap's effort is spent), v_max = 1 m/s in
    plant and controller at the benchmark's time scale: no command at the limit, and the effort is the linearised
    discrete loop's answer to (delta_0, W_0) within 2 % (seen 1.0 / 1.2 / 1.0 %).  With the limit: on I and III,
    where the linear swing is 11.9x and 2.9x the path's margin below v_max, commands reach it and the run spends
    less; on II (1.1x) none does, and the run spends the prediction."""
    sensor = {"bias_x": B_X, "bias_theta": B_THETA}
    m = _run(fmus, "IntegralController", path, sensor, stop_time=2.0, output_interval=1.0,
             sets={"plant.v_max": 1.0, "controller.v_max": 1.0})
    predicted = step_effort(OMEGA_N, ZETA, H, WHEEL_BASE, *_step(path))
    assert m["saturated_fraction"] == 0.0, path
    assert m["effort_m2_s3"] == pytest.approx(predicted, rel=0.02), (path, m["effort_m2_s3"], predicted)
    limited = _run(fmus, "IntegralController", path, sensor, stop_time=2.0, output_interval=1.0)
    v_r, omega_r = Trajectory(path, _scale(path)).body_velocity(0.0)
    margin = V_MAX - (v_r + 0.5 * WHEEL_BASE * abs(omega_r))
    if step_swing(OMEGA_N, ZETA, H, WHEEL_BASE, *_step(path)) > 2 * margin:
        assert limited["saturated_fraction"] > 0 and limited["effort_m2_s3"] < 0.9 * predicted, path
    else:
        assert limited["saturated_fraction"] == 0 and limited["effort_m2_s3"] == pytest.approx(predicted, rel=0.02)


def test_a_bias_that_makes_no_step_costs_no_effort(fmus):
    """Path II with b_theta = atan(k_p b_x / v_r): the heading bias cancels the position bias's turn of the velocity
    field at t0, the steering loop sees no step (delta_0 = 0), and the integral controller's effort over the first
    2 s falls from 4.1 m^2/s^3 to below a hundredth of it (seen 1/1265)."""
    v_r = Trajectory("II", _scale("II")).body_velocity(0.0)[0]
    b_theta = math.atan(K_P * B_X / v_r)
    assert _step("II", b_theta)[0] == pytest.approx(0.0, abs=1e-12)
    stepped = _run(fmus, "IntegralController", "II", {"bias_x": B_X, "bias_theta": B_THETA}, stop_time=2.0,
                   output_interval=1.0)
    none = _run(fmus, "IntegralController", "II", {"bias_x": B_X, "bias_theta": b_theta}, stop_time=2.0,
                output_interval=1.0)
    assert stepped["effort_m2_s3"] > 3.0 and none["effort_m2_s3"] < 0.01 * stepped["effort_m2_s3"], (
        stepped["effort_m2_s3"], none["effort_m2_s3"])


def test_without_the_position_bias_the_sliding_mode_never_leaves_the_tube(fmus):
    """Sliding mode on path I: the balanced offset tan(b_theta)/k_y = 6.3 mm alone stays inside the 1 cm tube
    (predicted: never outside), and the run is in it from the start; with the 5 mm position bias the two add up to
    more than 1 cm while the offset points within 55 degrees of the bias, and the run enters at the predicted 22 s."""
    offset = math.tan(B_THETA) / sm.K_Y
    assert math.degrees(outside_angle(offset, B_X, 0.01)) == pytest.approx(55.0, abs=0.1)
    assert outside_angle(offset, 0.0005, 0.01) == 0.0 and outside_angle(0.02, B_X, 0.01) == math.pi

    def exit_time(b_x):
        return tube_exit_time("I", _scale("I"), lambda v, w, th: bias_offset("sliding_mode", {"k_y": sm.K_Y}, v, w,
                                                                            th, B_THETA), b_x, 0.0, 0.01, H)

    assert exit_time(0.0) is None
    m = _run(fmus, "SlidingModeController", "I", {"bias_theta": B_THETA}, output_interval=1.0)
    assert m["tube_time_s"] == 0.0 and m["settled_max_error_m"] < 0.0075, m["settled_max_error_m"]
    biased = _run(fmus, "SlidingModeController", "I", {"bias_x": B_X, "bias_theta": B_THETA}, output_interval=1.0)
    assert biased["tube_time_s"] == pytest.approx(exit_time(B_X), abs=0.5), (biased["tube_time_s"], exit_time(B_X))


def test_the_committed_bias_sentences_state_the_step_and_the_tube_times(committed):
    facts = committed["mechanisms"]["bias_start"]
    for path, f in facts.items():
        (case,) = benchmark.cases_for(committed, "bias", "IntegralController", path)
        m = case["metrics"]
        if m["saturated_fraction"] == 0.0:
            assert m["effort_m2_s3"] == pytest.approx(f["effort_m2_s3"], rel=0.05), path       # seen 2.6 % (II)
        else:
            assert m["effort_m2_s3"] < f["effort_m2_s3"] and f["swing_m_s"] > f["margin_m_s"], path
        for controller, predicted in f["tube_exit_s"].items():
            (case,) = benchmark.cases_for(committed, "bias", controller, path)
            measured = case["metrics"]["tube_time_s"]
            if predicted is None:
                assert measured == 0.0, (controller, path)
            elif predicted >= case["stop_time"] - 10 * case["step"] - 1e-9:
                assert measured is None, (controller, path)          # the lap ends outside: never
            else:
                assert measured == pytest.approx(predicted, rel=0.02), (controller, path)   # seen 1.2 %
    sliding = [benchmark.cases_for(committed, "bias", "SlidingModeController", p)[0]["metrics"]["tube_time_s"]
               for p in ("I", "II", "III")]
    assert [round(t) for t in sliding] == [22, 87, 40]
    text = _section("bias")
    assert "so its quasi-static true error is last outside the tube at 22.07 / 87.10 / 39.56 s" in text
    assert "Why the integral controller's effort is the most" in text and "δ_0 = 0.0186 rad" in text
    assert "the prediction within 2.6 %" in text and "with the limit out of reach they spend the prediction" in text
