"""The master itself: exchange plans, algorithms, bad arguments."""
import numpy as np
import pytest

from rover_cosim.master import Master
from rover_cosim.results import TrackingMetrics
from rover_cosim.scenario import ConfigError, RunConfig, diagram_for, prepare


@pytest.fixture
def case(plant_fmu, controller_fmu):
    return prepare(RunConfig(path="III", start="rest", stop_time=3.0, output_interval=0.01,
                             plant=plant_fmu, controller=controller_fmu))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_shared_buffers_change_speed_not_results(case, algorithm):
    runs = []
    for share in (True, False):
        metrics = TrackingMetrics(0.27778)
        r = Master(diagram_for(case), share_buffers=share).run(3.0, 0.001, output_interval=0.01,
                                                                algorithm=algorithm, monitor=metrics)
        runs.append((r, metrics.as_dict()))
    (a, ma), (b, mb) = runs
    assert a.columns == b.columns
    np.testing.assert_array_equal(a.data, b.data)
    assert ma == mb


def test_recorded_rows_are_consistent_at_each_time(case):
    # the controller's error outputs are recorded at the same instant as the pose and the reference
    r = Master(diagram_for(case)).run(3.0, 0.001, output_interval=0.01)
    np.testing.assert_allclose(r["z1"], r["x"] - r["x_d"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(r["z2"], r["y"] - r["y_d"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(r["v_L"], r["v_L_cmd"], rtol=0, atol=0)   # within limits: applied = commanded
    assert r["time"][0] == 0.0 and r["time"][-1] == 3.0 and len(r["time"]) == 301


def test_time_is_an_integer_count(case):
    r = Master(diagram_for(case)).run(3.0, 0.001, output_interval=0.001)
    np.testing.assert_array_equal(r["time"], np.arange(3001) * 0.001)


@pytest.mark.parametrize("changes, fragment", [
    ({"step": 0.0}, "step = 0.0 is out of range"),
    ({"step": float("nan")}, "step = nan is out of range"),
    ({"stop_time": -1.0}, "stop time = -1.0 is out of range"),
    ({"stop_time": 1.0005}, "stop time 1.0005 is not a whole number of steps"),
    ({"output_interval": 0.0025}, "not a whole multiple of the step"),
    ({"path": "IV"}, "path 'IV' is unknown: must be one of I, II, III"),
    ({"time_scale": 0.0}, "time scale = 0.0 is out of range"),
    ({"guidance": "pid"}, "guidance 'pid' is unknown"),
    ({"start": "moving"}, "start 'moving' is unknown"),
    ({"algorithm": "newton"}, "algorithm 'newton' is unknown"),
    ({"sets": {"controller.nope": 1.0}}, "controller has no parameter 'nope'; it has: omega_n"),
    ({"sets": {"robot.b": 1.0}}, "unknown instance 'robot'"),
])
def test_bad_configuration_through_the_python_api(plant_fmu, controller_fmu, changes, fragment):
    with pytest.raises(ConfigError, match=None) as info:
        prepare(RunConfig(plant=plant_fmu, controller=controller_fmu, **changes))
    assert fragment in str(info.value)


def test_cached_fmus_give_the_same_results_and_are_freed(plant_fmu, controller_fmu, tmp_path, monkeypatch):
    import tempfile
    from rover_cosim.components import FMUCache
    from rover_cosim.scenario import run_case

    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", None)
    cases = [prepare(RunConfig(path="II", stop_time=2.0, plant=plant_fmu, controller=controller_fmu,
                               sets={"controller.k_p": k})) for k in (1.0, 2.0, 1.0)]
    fresh = [run_case(c)[1].as_dict() for c in cases]
    with FMUCache() as cache:
        cached = [run_case(c, cache=cache)[1].as_dict() for c in cases]
        assert len(list(tmp_path.iterdir())) == 2          # plant and controller, extracted once
    assert cached == fresh
    assert cached[0] == cached[2] and cached[0] != cached[1]
    assert list(tmp_path.iterdir()) == []
