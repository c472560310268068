"""Layer 3b: the closed loop of built FMUs against the continuous-time reference."""
import numpy as np
import pytest

from rover_cosim.reference import simulate_reference
from rover_cosim.scenario import RunConfig, prepare, run_case


def _run(plant_fmu, controller_fmu, **kw):
    case = prepare(RunConfig(plant=plant_fmu, controller=controller_fmu, **kw))
    result, metrics, meta = run_case(case)
    return case, result, metrics, meta


def _distance_to_reference(case, result):
    ref = simulate_reference(case.trajectory, case.parameters["plant"], case.parameters["controller"], result["time"])
    return float(np.max(np.hypot(result["x"] - ref["x"], result["y"] - ref["y"])))


def test_path_I_tracks_within_1e_5_m_inside_the_wheel_limits(plant_fmu, controller_fmu):
    case, result, m, _ = _run(plant_fmu, controller_fmu, path="I")
    assert case.time_scale == 53.746 and result.steps == 53746
    assert m.max_error <= 1e-5, f"max tracking error {m.max_error:.3e} m"
    assert m.max_wheel < m.v_max and m.saturated == 0


@pytest.mark.parametrize("path, start, stop", [("II", "reference", None), ("II", "reference", 20.0),
                                               ("I", "rest", 10.0)])
def test_cosimulation_converges_to_reference_at_first_order(plant_fmu, controller_fmu, path, start, stop):
    errors = []
    for h in (0.002, 0.001, 0.0005):
        case, result, _, _ = _run(plant_fmu, controller_fmu, path=path, start=start, step=h, stop_time=stop,
                                  output_interval=0.1)
        errors.append(_distance_to_reference(case, result))
    if path == "II":
        assert errors[1] <= 2e-5, f"path II at h = 1 ms: {errors[1]:.3e} m from the reference"
    for coarse, fine in zip(errors, errors[1:]):
        assert 1.8 < coarse / fine < 2.2, f"path {path}, start {start}: errors {errors} are not first order"


def test_jacobi_also_converges(plant_fmu, controller_fmu):
    errors = []
    for h in (0.001, 0.0005):
        case, result, _, _ = _run(plant_fmu, controller_fmu, path="I", start="rest", step=h, stop_time=5.0,
                                  output_interval=0.1, algorithm="jacobi")
        errors.append(_distance_to_reference(case, result))
    assert 1.8 < errors[0] / errors[1] < 2.2, errors


def test_paper_mode_as_printed_reports_its_large_error(plant_fmu, controller_fmu):
    case, result, m, meta = _run(plant_fmu, controller_fmu, path="I", guidance="paper", time_scale=1.0)
    assert case.peak_wheel_demand / m.v_max > 45     # the path needs ~48x the Rover 5's top speed
    assert m.max_error > 3.9                          # the target runs round a 2 m circle; the robot cannot follow
    assert m.saturated_fraction > 0.9
    assert meta["parameters"]["controller"]["guidance"] == 0
    # and the co-simulation still agrees with the continuous model of the same (bad) loop
    assert _distance_to_reference(case, result) < 1e-4


def test_printed_law_runs_too(plant_fmu, controller_fmu):
    _, _, m, meta = _run(plant_fmu, controller_fmu, path="II", guidance="paper", time_scale=1.0,
                         sets={"controller.law": 1})
    assert meta["parameters"]["controller"]["law"] == 1
    assert m.max_error > 1.0


def test_rejected_parameter_fails_at_initialization_with_the_fmus_message(plant_fmu, controller_fmu):
    from rover_cosim.components import StepFailed
    case = prepare(RunConfig(plant=plant_fmu, controller=controller_fmu, sets={"controller.tau": -1.0}))
    with pytest.raises(StepFailed, match=r"parameter tau = -1.0 is out of range: must be a finite number > 0"):
        run_case(case)
