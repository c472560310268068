"""The integral controller's drift under pose noise (scenario noise): mechanisms.noise_drift against the runs.

The model steps the integral controller's loop with its clamped wheel states, linearised in the noise, over many
noise sequences that share one pose.  The committed report's sentences are checked against the committed numbers
(the tolerances are benchmark_report's DRIFT_*, stated before the comparison); the cause is checked by halving the
noise in a run of the built FMUs, where the model says the drift goes away.
"""
import pytest

from rover_cosim import benchmark_report as br
from rover_cosim.mechanisms.noise_drift import drift_run, drift_summary
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import Trajectory, auto_time_scale

from mechanism_support import committed, fmus, metrics_of, section   # noqa: F401 (fixtures)

OMEGA_N, ZETA, TAU, K_P, H = 100.0, 0.7, 0.1, 1.0, 0.001
SIGMA_XY, SIGMA_THETA = 0.002, 0.01


def _circle():
    return Trajectory("I", auto_time_scale("I", WHEEL_BASE, V_MAX))


def test_without_noise_the_model_stays_on_the_path():
    """sigma = 0: the clamp never acts (the outer wheel needs 0.25 m/s, below v_max) and the model follows the circle
    from the path's own start, as the exact loop does."""
    run = drift_run(_circle(), 2.0, OMEGA_N, ZETA, TAU, K_P, WHEEL_BASE, V_MAX, H, 0.0, 0.0, chains=4)
    assert run["error"].max() < 1e-6, run["error"].max()
    assert run["at_limit"].max() == 0.0 and run["v_L"][-1] == pytest.approx(0.25, rel=1e-4)


def test_the_models_prediction_is_its_own_not_its_seeds():
    """Two seeds of the model's own noise over 10 s of path I give the same outer wheel after 5 s (within 0.5 mm/s)
    and share at the limit (within 0.5 points): its sequences average the noise out."""
    a, b = (drift_summary(drift_run(_circle(), 10.0, OMEGA_N, ZETA, TAU, K_P, WHEEL_BASE, V_MAX, H, SIGMA_XY,
                                    SIGMA_THETA, saturation_tol=1e-9, seed=s), 5.0) for s in (1, 2))
    assert abs(a["settled_mean_v_L_m_s"] - b["settled_mean_v_L_m_s"]) < 5e-4, (a, b)
    assert abs(a["saturated_fraction"] - b["saturated_fraction"]) < 5e-3, (a, b)
    assert a["settled_mean_v_L_m_s"] < 0.25 - 0.003, "already short of the path's 0.25 m/s"


def test_the_committed_drift_is_the_models_within_the_stated_tolerances(committed):
    f = committed["mechanisms"]["noise_drift"]
    m = metrics_of(committed, "noise", "IntegralController", "I")
    p = f["paths"]["I"]
    assert p["growth_m_s"] == pytest.approx(m["settled_growth_m_s"], rel=br.DRIFT_AGREE), "growth, path I"  # 9 %
    assert p["final_error_m"] == pytest.approx(m["final_error_m"], rel=br.DRIFT_AGREE), "final error, path I"
    assert abs(p["settled_mean_v_L_m_s"] - m["settled_mean_v_L_m_s"]) < br.DRIFT_WHEEL_AGREE, "outer wheel, path I"
    assert abs(p["turned_rad"] / m["path_turned_rad"] - m["turned_rad"] / m["path_turned_rad"]) < br.DRIFT_TURN_AGREE
    for q in ("I", "II", "III"):
        mq = metrics_of(committed, "noise", "IntegralController", q)
        assert abs(f["paths"][q]["saturated_fraction"] - mq["saturated_fraction"]) < br.SHARE_AGREE, f"share, {q}"
    for q in ("II", "III"):
        mq = metrics_of(committed, "noise", "IntegralController", q)
        assert f["paths"][q]["settled_rms_error_m"] == pytest.approx(mq["settled_rms_error_m"], rel=br.DRIFT_AGREE), q
        assert f["paths"][q]["settled_max_error_m"] == pytest.approx(mq["settled_max_error_m"], rel=br.DRIFT_AGREE), q
    assert f["paths"]["III"]["reflection_of"] == "II"
    assert f["paths"]["III"]["settled_mean_v_L_m_s"] == f["paths"]["II"]["settled_mean_v_R_m_s"], "wheels swapped"
    # the model's outer wheel is short of the path's need by more than its scatter: the drift is predicted, not assumed
    need = committed["mechanisms"]["integral_noise"]["paths"]["I"]["outer_wheel_need_m_s"]
    assert p["settled_mean_v_L_m_s"] < need - 5e-3 and p["growth_m_s"] > 0.5 * m["settled_growth_m_s"]
    # half the noise: the outer wheel within the headroom, no growth
    half = f["half_noise"]
    assert half["settled_mean_v_L_m_s"] > need - 1e-3 and abs(half["growth_m_s"]) < 0.02 * m["settled_growth_m_s"]


def test_the_error_grows_at_the_radius_times_the_headings_lag_rate(committed):
    """The measured run: it runs slower than the path and inside its circle, and the growth is R (|omega_r| - |omega|)
    with omega from the settled mean wheel speeds (within 5 %; seen 1 %), far less than the speed deficit."""
    m = metrics_of(committed, "noise", "IntegralController", "I")
    facts = committed["mechanisms"]["integral_noise"]["paths"]["I"]
    radius, v_r = facts["radius_m"], facts["speed_m_s"]
    omega = abs(m["settled_mean_v_R_m_s"] - m["settled_mean_v_L_m_s"]) / WHEEL_BASE
    assert m["settled_mean_speed_m_s"] < v_r - 5e-3, "slower than the path"
    assert m["settled_mean_speed_m_s"] / omega < radius - 0.02, "inside the circle"
    assert radius * (v_r / radius - omega) == pytest.approx(m["settled_growth_m_s"], rel=0.05)
    assert m["settled_growth_m_s"] < 0.5 * (v_r - m["settled_mean_speed_m_s"])


def test_the_committed_noise_sentence_states_the_model(committed):
    f, m = committed["mechanisms"]["noise_drift"], metrics_of(committed, "noise", "IntegralController", "I")
    text = section("noise")
    p = f["paths"]["I"]
    assert f"predicts after 20 s the outer wheel at {p['settled_mean_v_L_m_s']:.4f} m/s on average against " \
           f"{m['settled_mean_v_L_m_s']:.4f} m/s measured" in text
    assert f"the error growing at {1e3 * p['growth_m_s']:.2f} mm/s ({1e3 * m['settled_growth_m_s']:.2f} mm/s " \
           f"measured) to {p['final_error_m']:.3f} m at the lap's end ({m['final_error_m']:.3f} m)" in text
    assert f"over {f['chains']} sequences of the sensor's noise" in text
    assert "stated before the comparison (tests/test_mechanisms_noise_drift.py)" in text
    assert f"the model: {f['paths']['II']['settled_rms_error_m']:.2e} m on paths II and III" in text
    assert "does not make up the loss" not in text, "the measured-only sentence is replaced"
    half = f["half_noise"]
    assert f"With half the noise the model's outer wheel stays at {half['settled_mean_v_L_m_s']:.4f} m/s, within the " \
           f"headroom, and its error stays near {1e2 * half['settled_rms_error_m']:.1f} cm (settled RMS) instead of " \
           f"growing, and so does a run of the FMUs" in text


def test_half_the_noise_takes_the_drift_away_as_the_model_says(fmus, committed):
    """Path I, 30 s, the noise scenario with sigma halved (seed 1): the run's error stays near the model's (settled
    RMS within DRIFT_AGREE; seen 3 %) and bounded (its largest after 20 s under twice the model's, under a tenth of
    the full noise's final error), its outer wheel within 0.5 mm/s of the model's, inside the path's headroom, and
    its share at the limit the model's within SHARE_AGREE (seen 0.01 points).  A lag that wanders by the noise's
    size: its slope over 20-30 s is under 10 % of the full noise's growth (seen 5.3 %; over the whole lap 3.3 %)."""
    half = committed["mechanisms"]["noise_drift"]["half_noise"]
    full = metrics_of(committed, "noise", "IntegralController", "I")
    need = committed["mechanisms"]["integral_noise"]["paths"]["I"]["outer_wheel_need_m_s"]
    base = RunConfig(path="I", plant=fmus["RoverPlant"], controller=fmus["IntegralController"],
                     sensor_fmu=fmus["PoseSensor"], stop_time=half["stop_time_s"], output_interval=0.01,
                     monitor=BenchmarkMonitor(settle_time=20.0, tube=0.01, bins=10))
    config = apply_scenario("noise", base)
    config.sensor.update({"sigma_x": 0.5 * SIGMA_XY, "sigma_y": 0.5 * SIGMA_XY, "sigma_theta": 0.5 * SIGMA_THETA})
    _, metrics, meta = run_case(prepare(config))
    assert meta["parameters"]["sensor"]["sigma_theta"] == 0.5 * SIGMA_THETA
    m = metrics.as_dict()
    assert m["settled_rms_error_m"] == pytest.approx(half["settled_rms_error_m"], rel=br.DRIFT_AGREE), (m, half)
    assert m["settled_max_error_m"] < min(2 * half["settled_max_error_m"], 0.1 * full["final_error_m"]), m
    assert abs(m["settled_mean_v_L_m_s"] - half["settled_mean_v_L_m_s"]) < 5e-4, (m, half)
    assert need - m["settled_mean_v_L_m_s"] < 1e-3 < need - full["settled_mean_v_L_m_s"], "within the headroom"
    assert abs(m["saturated_fraction"] - half["saturated_fraction"]) < br.SHARE_AGREE, (m, half)
    assert abs(m["settled_growth_m_s"]) < 0.1 * full["settled_growth_m_s"], m["settled_growth_m_s"]
