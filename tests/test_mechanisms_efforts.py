"""The wheel effort of scenarios offset and noise (rover_cosim.mechanisms.efforts), against runs of the built FMUs.

Offset: the integral controller spends its effort where its 100 rad/s steering
loop takes its wheels off the clamp of its pivot turn (within 0.6 s); with the
limit out of reach it answers the whole step and spends hundreds of times as
much, as the linear loop says.  The clipping laws' effort is their continuous
law with the wheels clipped; raising the limit raises it, as the same model
says.  Noise: each law's wheel commands jump at every step by their white part;
with the limit out of reach the runs spend the linearised loops' prediction,
with it the clipping laws spend the clipped prediction.  Short runs (seconds)
show each; then the committed report's sentences against the committed numbers.
"""
import pytest

from rover_cosim import benchmark
from rover_cosim.mechanisms import efforts as ef
from rover_cosim.mechanisms.bias_start import step_effort, step_swing
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import auto_time_scale

from mechanism_support import COMMITTED, LAWS, committed, fmus   # noqa: F401 (fixtures)

OMEGA_N, ZETA, K_P, TAU, H = 100.0, 0.7, 1.0, 0.1, 0.001
OFFSET = (0.1, 0.3)
SIGMA_XY, SIGMA_THETA = 0.002, 0.01


def _scale(path):
    return auto_time_scale(path, WHEEL_BASE, V_MAX)


def _run(fmus, controller, path, scenario, stop_time, v_max=None):
    """A run of ``scenario`` cut to ``stop_time``, the wheel limit raised to ``v_max`` in plant and controller."""
    sets = {} if v_max is None else {"plant.v_max": v_max, "controller.v_max": v_max}
    config = RunConfig(path=path, plant=fmus["RoverPlant"], controller=fmus[controller], sensor_fmu=fmus["PoseSensor"],
                       time_scale=_scale(path), stop_time=stop_time, output_interval=stop_time or 1.0, sets=sets,
                       monitor=BenchmarkMonitor(settle_time=20.0, tube=0.01, bins=300))
    _, metrics, _ = run_case(prepare(apply_scenario(scenario, config)))
    return metrics.as_dict()


def _section(scenario):
    text = (COMMITTED / benchmark.REPORT_NAME).read_text()
    return text.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]


def test_the_integral_controller_spends_its_offset_effort_leaving_the_clamp_of_its_pivot_turn(fmus):
    """Path I, the first 0.6 s: the pivot release (O1) and the linear loop's answer from it predict the effort
    within 3 % (seen 1.5 %); with the limit out of reach (20 m/s, above the 4.58 m/s its linear answer swings to) the
    run answers the whole step delta_0 and spends (b^2 omega_n^2 / (2 h)) sum dW^2 from it, within 3 % (seen 0.8 %),
    over 500 times as much: the clamp is what keeps the effort small."""
    release = ef.pivot_release("I", _scale("I"), *OFFSET, OMEGA_N, ZETA, K_P, WHEEL_BASE, V_MAX, H)
    assert 0.25 < release["release_s"] < 0.4 and release["delta_rad"] == pytest.approx(
        -2 * ZETA * release["w_c"], abs=OMEGA_N * H * abs(release["w_c"]))
    predicted = ef.pivot_release_effort(release, OMEGA_N, ZETA, TAU, WHEEL_BASE, H)[0]
    clamped = _run(fmus, "IntegralController", "I", "offset", 0.6)
    assert clamped["effort_m2_s3"] == pytest.approx(predicted, rel=0.03), (clamped["effort_m2_s3"], predicted)
    step = (OMEGA_N, ZETA, H, WHEEL_BASE, release["start_delta_rad"], release["start_turn_rad_s"])
    assert step_swing(*step) < 5.0
    free = _run(fmus, "IntegralController", "I", "offset", 0.6, v_max=20.0)
    assert free["saturated_fraction"] == 0.0
    whole = step_effort(*step)
    assert free["effort_m2_s3"] == pytest.approx(whole, rel=0.03), (free["effort_m2_s3"], whole)
    assert free["effort_m2_s3"] > 500 * clamped["effort_m2_s3"]


@pytest.mark.parametrize("controller", ["KanayamaController", "PIDController", "SlidingModeController"])
def test_the_clipping_laws_offset_effort_is_their_clipped_continuous_law(fmus, controller):
    """Path I, the first 4 s (the transient: the lap adds under 0.5 %): the continuous law with its wheels clipped
    predicts the run's effort within 2 % (seen 0.1 to 0.6 %), and with the limit raised to 2 m/s (out of reach) the
    same model with that limit predicts the run's, which is 2x to 6x as much (seen 2.5x, 6.5x, 2.4x)."""
    law, gains = LAWS[controller]
    for v_max, low in ((V_MAX, None), (2.0, 2.0)):
        predicted = ef.clipped_start_effort("I", _scale("I"), law, gains, WHEEL_BASE, v_max, *OFFSET, H, 4.0, 4.0)
        m = _run(fmus, controller, "I", "offset", 4.0, v_max=None if v_max == V_MAX else v_max)
        assert m["effort_m2_s3"] == pytest.approx(predicted["effort_m2_s3"], rel=0.02), (controller, v_max)
        if low is None:
            clipped = m["effort_m2_s3"]
        else:
            assert m["effort_m2_s3"] > low * clipped, (controller, m["effort_m2_s3"], clipped)


@pytest.mark.parametrize("controller", ["SlidingModeController", "IntegralController"])
def test_under_noise_the_runs_spend_the_linearised_loops_effort(fmus, controller):
    """Path I, 3 s of noise with the limit out of reach (1 m/s): the run spends the linearised loop's effort within
    8 % (one sample of the noise; seen -3.7 % sliding mode, +3.5 % integral).  With the limit (path I's outer
    wheel within its jitter of v_max): sliding mode spends the clipped prediction within 8 % (seen -5.5 %), 35 %
    less than free; the integral controller, whose clamped states the model leaves out, spends less than free."""
    stop = 3.0
    free = _run(fmus, controller, "I", "noise", stop, v_max=1.0)
    limited = _run(fmus, controller, "I", "noise", stop)
    if controller == "IntegralController":
        predicted = ef.integral_noise_effort("I", _scale("I"), OMEGA_N, ZETA, K_P, WHEEL_BASE, SIGMA_XY, SIGMA_THETA,
                                             H, stop)
        assert free["effort_m2_s3"] == pytest.approx(predicted, rel=0.08), (free["effort_m2_s3"], predicted)
        assert limited["effort_m2_s3"] < 0.95 * free["effort_m2_s3"]
        return
    law, gains = LAWS[controller]
    predicted = ef.noise_effort("I", _scale("I"), law, gains, SIGMA_XY, SIGMA_THETA, H, WHEEL_BASE, V_MAX, stop,
                                samples=20)
    assert free["effort_m2_s3"] == pytest.approx(predicted["unclipped_m2_s3"], rel=0.08), free["effort_m2_s3"]
    assert limited["effort_m2_s3"] == pytest.approx(predicted["effort_m2_s3"], rel=0.08), limited["effort_m2_s3"]
    assert limited["effort_m2_s3"] < 0.7 * free["effort_m2_s3"]


def test_the_clipped_normals_moments_are_the_sampled_ones():
    """clipped_moments against 400 000 samples (within 3 standard errors), and the clip of a command far below the
    limit leaves its variance."""
    import numpy as np

    rng = np.random.default_rng(5)
    for mean, sd, limit in ((0.25, 0.05, 0.27778), (0.0, 1.0, 0.5), (-0.3, 0.1, 0.27778)):
        x = np.clip(rng.normal(mean, sd, 400_000), -limit, limit)
        m1, m2 = ef.clipped_moments(mean, sd, limit)
        assert m1 == pytest.approx(x.mean(), abs=3 * x.std() / 630), (mean, sd)
        assert m2 == pytest.approx((x * x).mean(), abs=3 * (x * x).std() / 630), (mean, sd)
    m1, m2 = ef.clipped_moments(0.1, 0.01, 0.27778)
    assert m2 - m1 * m1 == pytest.approx(1e-4, rel=1e-9)


def test_the_committed_efforts_are_the_predictions(committed):
    """Every committed offset effort, and the clipping laws' noise efforts, within 5 % of the committed predictions
    (seen 1.5 % offset, 3.6 % noise); the integral controller's noise runs spend less than its free prediction; the
    sentences state them."""
    facts = committed["mechanisms"]["efforts"]
    for scenario, tolerance in (("offset", 0.05), ("noise", 0.05)):
        for controller, by_path in facts[scenario].items():
            for path, f in by_path.items():
                (case,) = benchmark.cases_for(committed, scenario, controller, path)
                measured = case["metrics"]["effort_m2_s3"]
                if "effort_m2_s3" in f:
                    assert measured == pytest.approx(f["effort_m2_s3"], rel=tolerance), (scenario, controller, path)
                else:
                    assert measured < f["unclipped_m2_s3"], (scenario, controller, path)
    offset, noise = _section("offset"), _section("noise")
    assert "Why the integral controller spends the most" in offset
    assert "`rover_cosim.mechanisms.efforts.clipped_start_effort`" in offset
    assert "The clamp is what keeps the integral controller's effort that small" in offset
    assert "Why Sliding mode spends the most and Integral the least" in noise
    assert "the shortfall is the limit's, and mostly the lag it leaves" in noise
    assert "the runs on paths I and II spend the formula within 2 %" in noise

    def slash(rows, key):
        return " / ".join(format(rows[p][key], "#.3g") for p in ("I", "II", "III"))

    integral = facts["offset"]["IntegralController"]
    assert f"is {slash(integral, 'effort_m2_s3')} m²/s³ against" in offset
    assert f"= {integral['I']['free_effort_m2_s3']:.3g} m²/s³ there" in offset
    sliding = facts["noise"]["SlidingModeController"]
    assert f"Sliding mode {slash(sliding, 'effort_m2_s3')} against" in noise
    assert f"that gives {slash(facts['noise']['IntegralController'], 'unclipped_m2_s3')} m²/s³" in noise


@pytest.mark.parametrize("path", ["I", "II"])
def test_a_lap_of_noise_with_the_limit_out_of_reach_spends_the_integral_controllers_free_prediction(fmus, path):
    """A whole lap (slow: 54 s and 111 s of 1 ms steps) with the limit out of reach (1 m/s): the integral controller
    spends integral_noise_effort within EFFORT_FREE_AGREE (seen +2.1 % on I, -0.1 % on II); with the limit the
    committed runs spend 32 % and 20 % less: the shortfall is the limit's."""
    from rover_cosim.benchmark_report import EFFORT_FREE_AGREE

    m = _run(fmus, "IntegralController", path, "noise", None, v_max=1.0)
    predicted = ef.integral_noise_effort(path, _scale(path), OMEGA_N, ZETA, K_P, WHEEL_BASE, SIGMA_XY, SIGMA_THETA, H)
    assert m["effort_m2_s3"] == pytest.approx(predicted, rel=EFFORT_FREE_AGREE), (path, m["effort_m2_s3"], predicted)


@pytest.mark.parametrize("path", ["I", "II"])
def test_the_integral_controllers_noise_effort_with_the_limit_is_the_formula_at_its_own_lag(fmus, path):
    """A whole lap of the noise scenario (slow), the rows at every step: the guidance's |c| = |p_d' + k_p (p_d - p)|
    from the run's own pose; integral_noise_effort_along at it, times 1 - (share of steps at the limit)/2 (the
    increments a state at the limit loses), is the run's effort within EFFORT_LAG_AGREE (seen -0.5 % on I, +0.3 % on
    II), and the lag is most of the cut: at |c| = v_r (on the path) the formula is 20 % higher or more (seen 38 %,
    23 %)."""
    import numpy as np

    from rover_cosim.benchmark_report import EFFORT_LAG_AGREE, EFFORT_LAG_PATHS

    assert path in EFFORT_LAG_PATHS
    config = RunConfig(path=path, plant=fmus["RoverPlant"], controller=fmus["IntegralController"],
                       sensor_fmu=fmus["PoseSensor"], time_scale=_scale(path), output_interval=H,
                       monitor=BenchmarkMonitor(settle_time=20.0, tube=0.01, bins=300))
    result, metrics, _ = run_case(prepare(apply_scenario("noise", config)))
    m = metrics.as_dict()
    rows, columns = np.asarray(result.data), list(result.columns)

    def col(name):
        return rows[:, columns.index(name)]

    c = np.hypot(col("xdot_d") + K_P * (col("x_d") - col("x")), col("ydot_d") + K_P * (col("y_d") - col("y")))
    assert len(c) == m["samples"]
    # the step j >= 2 of (E1) is the command computed from the pose at sample j - 1
    along = ef.integral_noise_effort_along(c[1:-1], OMEGA_N, ZETA, K_P, WHEEL_BASE, SIGMA_XY, SIGMA_THETA, H)
    predicted = along * (1.0 - 0.5 * m["saturated_fraction"])
    assert m["effort_m2_s3"] == pytest.approx(predicted, rel=EFFORT_LAG_AGREE), (path, m["effort_m2_s3"], predicted)
    on_path = ef.integral_noise_effort(path, _scale(path), OMEGA_N, ZETA, K_P, WHEEL_BASE, SIGMA_XY, SIGMA_THETA, H)
    assert on_path > 1.2 * along, (path, on_path, along)
