"""The mismatch scenario's mechanism for Kanayama, the PID and sliding mode (rover_cosim.mechanisms.mismatch_laws).

Their continuous error equations with the plant's own wheel gains and wheel
base, against the committed numbers and against runs of the built FMUs made
here: the PID with its integral gains at zero on path I (the constant
disturbance comes back as an offset, as the model without integral action
says), and the heading errors the PID and sliding mode leave on paths II and III.
"""
import copy
import math
from pathlib import Path

import numpy as np
import pytest

from rover_cosim import benchmark
from rover_cosim.mechanisms.mismatch_laws import mismatch_coefficients, mismatch_law_error, plant_velocity
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import kinematics, sliding_mode as sm
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import auto_time_scale

from mechanism_support import COMMITTED, LAWS, committed   # noqa: F401 (fixtures)

REPO = Path(__file__).resolve().parents[1]
#: The scenario's plant (rover_cosim.scenario.SCENARIOS["mismatch"]) and what the controllers assume.
K_L, K_R, B_PLANT, B_CONTROLLER = 0.95, 1.0, 0.30, WHEEL_BASE
GAINS = {law: gains for law, gains in LAWS.values() if law != "kanayama"}
FMU_OF = {"pid": "PIDController", "sliding_mode": "SlidingModeController"}


def _metrics(results, controller, path):
    (case,) = benchmark.cases_for(results, "mismatch", controller, path)
    return case["metrics"]


def _section(text=None):
    text = (COMMITTED / benchmark.REPORT_NAME).read_text() if text is None else text
    return text.split("\n## mismatch\n", 1)[1].split("\n## ", 1)[0]


def _run(fmu_dir, controller, path, **kw):
    config = RunConfig(path=path, plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / f"{controller}.fmu",
                       monitor=benchmark.MONITOR, **kw)
    config = apply_scenario("mismatch", config)
    assert config.sets["plant.k_L"] == K_L and config.sets["plant.b"] == B_PLANT, "the scenario is what this file models"
    result, metrics, _ = run_case(prepare(config))
    return result, metrics.as_dict()


def _predicted(law, path, **kw):
    return mismatch_law_error(path, auto_time_scale(path, WHEEL_BASE, V_MAX), law, GAINS[law], K_L, K_R,
                              B_CONTROLLER, B_PLANT, 20.0, 0.001, **kw)


def test_the_plant_velocity_is_the_plants_own_kinematics():
    for v, omega in ((0.2, 0.1), (0.05, -0.6), (0.25, 0.0)):
        c_L, c_R = kinematics.wheel_speeds(v, omega, B_CONTROLLER)
        expected = kinematics.body_velocity(kinematics.applied_wheel_speed(c_L, V_MAX, K_L),
                                            kinematics.applied_wheel_speed(c_R, V_MAX, K_R), B_PLANT)
        assert plant_velocity(v, omega, K_L, K_R, B_CONTROLLER, B_PLANT) == pytest.approx(expected, rel=1e-14)
        k = mismatch_coefficients(K_L, K_R, B_CONTROLLER, B_PLANT)
        assert expected == pytest.approx((k["a_v"] * v + k["c_v"] * omega, k["a_w"] * omega + k["c_w"] * v),
                                         rel=1e-12, abs=1e-15)
    # by hand: 10 % of the turn rate lost, 0.167 v of turning gained
    k = mismatch_coefficients(K_L, K_R, B_CONTROLLER, B_PLANT)
    assert k["a_w"] == pytest.approx(0.277 * 1.95 / 0.6, rel=1e-12) and k["c_w"] == pytest.approx(1 / 6, rel=1e-12)


def test_the_committed_errors_are_the_laws_on_the_mismatched_plant(committed):
    laws = committed["mechanisms"]["mismatch_laws"]["by_controller"]
    assert sorted(laws) == ["KanayamaController", "PIDController", "SlidingModeController"]
    for controller, by_path in laws.items():
        for p, entry in by_path.items():
            predicted, measured = entry["full"]["rms_m"], _metrics(committed, controller, p)["settled_rms_error_m"]
            if controller != "KanayamaController" and p == "I":
                # a constant disturbance, integrated away: round-off in the model and in the run
                assert predicted < benchmark.ROUND_OFF_M and measured < benchmark.ROUND_OFF_M, controller
                continue
            assert measured == pytest.approx(predicted, rel=0.005), (controller, p)      # seen 0.034 %
    # the brief's worst paths: Kanayama 4.10e-03, PID 8.12e-04, sliding mode 1.58e-05 m
    for controller, value in (("KanayamaController", 4.10e-3), ("PIDController", 8.12e-4),
                              ("SlidingModeController", 1.58e-5)):
        assert max(e["full"]["rms_m"] for e in laws[controller].values()) == pytest.approx(value, rel=0.005)


def test_without_its_integral_gains_the_pid_keeps_the_offset_the_model_says(fmu_dir):
    """Path I, where the disturbance is constant: the built PID with Ki_x = Ki_y = 0 keeps 1.41 mm, as the model
    with the integrators held at zero; with them, round-off."""
    _, m = _run(fmu_dir, "PIDController", "I", sets={"controller.Ki_x": 0.0, "controller.Ki_y": 0.0})
    predicted = _predicted("pid", "I", integral=False)["rms_m"]
    assert m["settled_rms_error_m"] == pytest.approx(predicted, rel=0.005)             # seen 1e-9
    assert predicted > 1e-3 > 1e-12 > _predicted("pid", "I")["rms_m"]


@pytest.mark.parametrize("law, path", [("pid", "II"), ("sliding_mode", "III")])
def test_the_heading_error_each_integrating_law_leaves_is_the_models(fmu_dir, law, path):
    """The largest heading error after 20 s on the law's worst path, in a run of its FMU (every 10 ms) against the
    model: the PID turns off the path by 0.035 rad, sliding mode by 0.0008 rad."""
    result, m = _run(fmu_dir, FMU_OF[law], path, output_interval=0.01)
    c, d = result.columns, result.data
    t, theta = d[:, c.index("time")], d[:, c.index("theta")]
    theta_r = np.arctan2(d[:, c.index("ydot_d")], d[:, c.index("xdot_d")])
    heading = np.abs(np.angle(np.exp(1j * (theta_r - theta))))[t >= 20.0 - 1e-9]
    predicted = _predicted(law, path)
    assert heading.max() == pytest.approx(predicted["max_heading_rad"], rel=0.02), law   # seen 0.1 %
    assert m["settled_rms_error_m"] == pytest.approx(predicted["rms_m"], rel=0.005), law
    assert (predicted["max_heading_rad"] > 0.03) if law == "pid" else (predicted["max_heading_rad"] < 1e-3)


def test_the_committed_sentences_state_the_model(committed):
    f = committed["mechanisms"]["mismatch_laws"]
    by = f["by_controller"]
    # what they leave comes from the turn rate's part: all of the PID's, most of sliding mode's
    assert by["PIDController"]["II"]["turn_only"]["rms_m"] == pytest.approx(by["PIDController"]["II"]["full"]["rms_m"],
                                                                             rel=0.01)
    assert by["SlidingModeController"]["III"]["turn_only"]["rms_m"] > 0.5 * by["SlidingModeController"]["III"]["full"][
        "rms_m"]
    # the PID turns off the path 44x further than sliding mode
    assert by["PIDController"]["II"]["full"]["max_heading_rad"] > 40 * by["SlidingModeController"]["III"]["full"][
        "max_heading_rad"]
    assert f["sliding_heading"] == {"proportional_1_s": sm.LAMBDA_THETA + sm.K_THETA / sm.PHI_THETA,
                                    "integral_1_s2": sm.K_THETA / sm.PHI_THETA * sm.LAMBDA_THETA}
    text = _section()
    assert "predict their settled RMS errors within 0.034 % on every path (round-off aside)" in text
    assert ("Kanayama 4.10e-03 m against 4.10e-03 m measured (path II), PID 8.12e-04 m against 8.12e-04 m measured "
            "(path II) and Sliding mode 1.58e-05 m against 1.58e-05 m measured (path III)") in text
    assert "Kanayama's law, static, keeps 3.82e-03 m" in text
    assert "they would keep PID 1.41e-03 m and Sliding mode 6.28e-04 m" in text
    assert "in the model its heading error reaches 0.035 rad (path II)" in text
    assert "its worst path's error is 51.6× less than the PID's" in text
    assert math.isclose(_metrics(committed, "PIDController", "II")["settled_rms_error_m"]
                        / _metrics(committed, "SlidingModeController", "III")["settled_rms_error_m"], 51.56, rel_tol=1e-3)


def test_the_sentences_follow_the_numbers(committed):
    results = copy.deepcopy(committed)
    for c in benchmark.cases_for(results, "mismatch", "PIDController"):
        c["metrics"]["settled_rms_error_m"] *= 1.2
    text = _section(benchmark.render_markdown(results))
    assert "Their continuous error equations with it do not predict their settled RMS errors (off by up to" in text
    assert "Kanayama's law, static, keeps" not in text
