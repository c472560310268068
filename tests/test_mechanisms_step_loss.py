"""What the unstable integral controller leaves at h = 20 ms, and the nominal efforts (rover_cosim.mechanisms.step_loss,
rover_cosim.mechanisms.efforts.path_effort).

* a run of the built FMUs (scenario h20, path II, a whole lap at 20 ms, about a second of CPU): the robot never gets
  further than 0.5 m from its start, a seventh of the path's distance from it, so its settled errors are (P1)'s
  within that wander; both commands swap sides on most steps and the effort stays under (P2);
* the committed numbers: (P1) within PARKED_AGREE of every path's settled RMS and largest error, the effort at or
  under (P2), the nominal efforts the path's own within AGREE, and the sentences state them.
"""
import math

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report
from rover_cosim.mechanisms.efforts import path_effort
from rover_cosim.mechanisms.step_loss import parked_error, swap_effort_bound
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case

from mechanism_support import committed, metrics_of, section   # noqa: F401 (fixture)

#: The farthest the robot may wander from its start for (P1) to hold as stated (m): the path's distance from the
#: start is over 3 m on average after 20 s.
WANDER_M = 0.5


def test_an_unstable_run_goes_nowhere_and_its_error_is_the_paths_distance_from_the_start(fmu_dir, committed):
    """h20, path II: the robot stays within WANDER_M of its start all lap; the settled RMS and largest errors are
    (P1)'s within the robot's own largest wander (the triangle inequality), both commands change sides on more than
    85 % of the steps, and the effort is under (P2) and above 85 % of it."""
    config = apply_scenario("h20", RunConfig(path="II", plant=fmu_dir / "RoverPlant.fmu",
                                             controller=fmu_dir / "IntegralController.fmu",
                                             sensor_fmu=fmu_dir / "PoseSensor.fmu", step=0.02, output_interval=0.02))
    case = prepare(config)
    result, _, _ = run_case(case)
    assert result.status == "complete", result.reason
    c = {k: result.data[:, i] for i, k in enumerate(result.columns)}
    wander = np.hypot(c["x"] - c["x"][0], c["y"] - c["y"][0])
    assert wander.max() < WANDER_M, f"the robot wandered {wander.max():.3f} m from its start"
    settle = benchmark.MONITOR.settle_time
    window = c["time"] >= settle - 1e-9
    e = np.hypot(c["x_d"] - c["x"], c["y_d"] - c["y"])[window]
    parked = parked_error("II", case.time_scale, settle, case.stop_time, config.step)
    rms = math.sqrt(np.mean(e ** 2))
    assert abs(rms - parked["rms_m"]) <= wander.max(), (rms, parked)
    assert abs(e.max() - parked["max_m"]) <= wander.max(), (e.max(), parked)
    # the commands the plant held over each step: both change sign on most steps
    left, right = np.sign(c["v_L_cmd"][1:]), np.sign(c["v_R_cmd"][1:])
    both = np.mean((left[1:] != left[:-1]) & (right[1:] != right[:-1]))
    assert both > 0.85, f"both commands change sides on {both:.1%} of the steps"
    v_max = case.parameters["plant"]["v_max"]
    effort = float(np.sum(np.diff(c["v_L"][1:]) ** 2 + np.diff(c["v_R"][1:]) ** 2) / config.step)
    bound = swap_effort_bound(v_max, config.step, case.stop_time)
    assert 0.85 * bound < effort <= bound * (1 + 1e-9), (effort, bound)
    assert effort == pytest.approx(metrics_of(committed, "h20", "IntegralController", "II")["effort_m2_s3"], rel=1e-6), \
        "the benchmark's effort, as its run measured it"


def test_the_committed_h20_errors_are_the_parked_robots(committed):
    """Every path's settled RMS and largest errors within PARKED_AGREE of (P1), the effort at or under (P2); the h20
    section says so with the facts' numbers."""
    facts = committed["mechanisms"]["step_loss"]["h20"]
    for path in committed["paths"]:
        m = metrics_of(committed, "h20", "IntegralController", path)
        f = facts[path]
        assert m["settled_rms_error_m"] == pytest.approx(f["rms_m"], rel=benchmark_report.PARKED_AGREE), path
        assert m["settled_max_error_m"] == pytest.approx(f["max_m"], rel=benchmark_report.PARKED_AGREE), path
        assert m["effort_m2_s3"] <= f["effort_bound_m2_s3"], path
        assert m["settled_mean_speed_m_s"] < 0.1 * m["settled_path_speed_m_s"], path
    text = section("h20")
    assert "Then the robot goes nowhere" in text
    rms = " / ".join(f"{facts[p]['rms_m']:.2f}" for p in committed["paths"])
    assert f"RMS {rms} m" in text


def test_the_committed_nominal_efforts_are_the_paths_own(committed):
    """(E1) over the lap: nothing on the circle, and every nominal run's effort on the other paths within AGREE (in
    fact within 0.1 %); the sentence says so."""
    own = committed["mechanisms"]["path_effort"]
    for path in committed["paths"]:
        ts, period = committed["path_facts"][path]["time_scale"], committed["path_facts"][path]["period_s"]
        assert own[path] == pytest.approx(path_effort(path, ts, 0.277, 0.0, period), rel=1e-9, abs=1e-15)
        for controller in committed["rankings"]["nominal"]:
            measured = metrics_of(committed, "nominal", controller["controller"], path)["effort_m2_s3"]
            if own[path] < benchmark_report.EFFORT_ROUND_OFF:
                assert measured < benchmark_report.EFFORT_ROUND_OFF, (controller, path)
            else:
                assert measured == pytest.approx(own[path], rel=1e-3), (controller, path)
    assert "The effort is the path's own" in section("nominal")


@pytest.mark.parametrize("scenario", ["h5", "h20"])
def test_the_committed_coarse_step_errors_are_the_sample_and_holds(committed, scenario):
    """At h = 5 and 20 ms the other laws' settled RMS errors are hold_delay_error's at that step within AGREE on
    every path (1.3 % at most, sliding mode at 20 ms), and the section says so."""
    facts = committed["mechanisms"]["hold_delay_steps"][scenario]
    for controller, by_path in facts.items():
        for path, predicted in by_path.items():
            measured = metrics_of(committed, scenario, controller, path)["settled_rms_error_m"]
            if predicted < benchmark.ROUND_OFF_M:
                assert measured < 1e-9, (scenario, controller, path)   # path I: a circle at constant speed
            else:
                assert measured == pytest.approx(predicted, rel=benchmark_report.AGREE), (scenario, controller, path)
    assert "For Kanayama, PID and sliding mode the error is the sample-and-hold's" in section(scenario)
