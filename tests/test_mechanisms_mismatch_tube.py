"""When each mismatch run last leaves the 1 cm tube (rover_cosim.mechanisms.mismatch_tube).

* the committed facts against the committed runs: every predicted time into the tube within
  benchmark_report.TUBE_AGREE_S of the run's, every largest error over the lap within AGREE;
* the mismatch is the cause: over the first 12 s of path III a run of the built Kanayama FMU on the mismatched
  plant leaves the tube last at the time the error equations predict (seen 10.815 s against 10.818 s), and
  with the plant the controller assumes (scenario nominal) its error stays far inside the tube (seen 1.08e-05 m);
* the committed report's sentence states it, and follows the numbers.
"""
import copy

import pytest

from rover_cosim import benchmark, benchmark_report
from rover_cosim.mechanisms.mismatch_tube import entry_time, integral_tube_time, law_tube_time
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import auto_time_scale

from mechanism_support import COMMITTED, GAINS, committed   # noqa: F401 (fixtures)

#: The scenario's plant (rover_cosim.scenario.SCENARIOS["mismatch"]) and what the controllers assume.
K_L, K_R, B_PLANT = 0.95, 1.0, 0.30
TUBE, H = 0.01, 0.001


def _section(text=None):
    text = (COMMITTED / benchmark.REPORT_NAME).read_text() if text is None else text
    return text.split("\n## mismatch\n", 1)[1].split("\n## ", 1)[0]


def _metrics(results, controller, path):
    (case,) = benchmark.cases_for(results, "mismatch", controller, path)
    return case["metrics"]


def test_entry_time_is_the_monitors():
    """(last j outside + 1) h, 0 when never outside, None when the last sample is outside (monitors.entered)."""
    assert entry_time([0.0, 0.02, 0.0, 0.0], TUBE, H) == pytest.approx(2 * H)
    assert entry_time([0.0, 0.005], TUBE, H) == 0.0
    assert entry_time([0.0, 0.02], TUBE, H) is None


def test_the_committed_tube_times_are_the_runs(committed):
    """Each run's time into the tube and largest error over the lap, predicted against measured: Kanayama 66.559 s
    against 66.557 s (path II) and 10.818 s against 10.815 s (path III), every other run 0 s in both."""
    f = committed["mechanisms"]["mismatch_tube"]["by_controller"]
    assert sorted(f) == sorted(benchmark.MECHANISM_LAWS), "every controller of the mismatch scenario is modelled"
    for controller, paths in f.items():
        for path, pred in paths.items():
            m = _metrics(committed, controller, path)
            assert (pred["tube_time_s"] is None) == (m["tube_time_s"] is None), (controller, path)
            assert abs(pred["tube_time_s"] - m["tube_time_s"]) <= benchmark_report.TUBE_AGREE_S, \
                (controller, path, pred["tube_time_s"], m["tube_time_s"])                       # seen 3 ms
            assert m["max_error_m"] == pytest.approx(pred["max_error_m"], rel=benchmark_report.AGREE), \
                (controller, path)                                                                # seen 0.67 %
            late = controller == "KanayamaController" and path in ("II", "III")
            assert (m["tube_time_s"] > 10.0) if late else (m["tube_time_s"] == 0.0), (controller, path)


def test_the_committed_facts_are_what_the_code_computes(committed):
    """Two of the committed predictions recomputed (Kanayama on path III, the integral controller on path I)."""
    f = committed["mechanisms"]["mismatch_tube"]["by_controller"]
    s = auto_time_scale("III", WHEEL_BASE, V_MAX)
    kanayama = law_tube_time("III", s, "kanayama", GAINS["KanayamaController"], K_L, K_R, WHEEL_BASE, B_PLANT, TUBE,
                             H)
    assert kanayama["tube_time_s"] == pytest.approx(f["KanayamaController"]["III"]["tube_time_s"], abs=H / 2)
    integral = integral_tube_time("I", auto_time_scale("I", WHEEL_BASE, V_MAX), 1.0, 0.1, K_L, K_R, B_PLANT, TUBE, H)
    assert integral["max_error_m"] == pytest.approx(f["IntegralController"]["I"]["max_error_m"], rel=1e-12)
    assert integral["tube_time_s"] == 0.0 and integral["max_error_m"] < TUBE


def _run(fmu_dir, scenario, stop):
    config = RunConfig(path="III", plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / "KanayamaController.fmu",
                       stop_time=stop, monitor=benchmark.MONITOR)
    return run_case(prepare(apply_scenario(scenario, config)))[1].as_dict()


def test_the_mismatch_takes_kanayama_out_of_the_tube_when_the_equations_say(fmu_dir):
    """Path III, the first 12 s: with the mismatch the run's error last leaves the tube at the predicted time
    (within TUBE_AGREE_S; seen 3 ms); without it (scenario nominal) it stays inside by a factor of more than 10
    (seen 900)."""
    stop = 12.0
    mismatched = _run(fmu_dir, "mismatch", stop)
    nominal = _run(fmu_dir, "nominal", stop)
    predicted = law_tube_time("III", auto_time_scale("III", WHEEL_BASE, V_MAX), "kanayama",
                              GAINS["KanayamaController"], K_L, K_R, WHEEL_BASE, B_PLANT, TUBE, H, stop_time=stop)
    assert mismatched["tube_time_s"] == pytest.approx(predicted["tube_time_s"], abs=benchmark_report.TUBE_AGREE_S), \
        ("Kanayama, path III, mismatch", mismatched["tube_time_s"], predicted["tube_time_s"])
    assert mismatched["max_error_m"] == pytest.approx(predicted["max_error_m"], rel=benchmark_report.AGREE)
    assert mismatched["tube_time_s"] > 10.0
    assert nominal["tube_time_s"] == 0.0 and nominal["max_error_m"] < TUBE / 10, \
        ("Kanayama, path III, nominal: the mismatch removed", nominal["max_error_m"])


def test_the_committed_sentence_states_the_tube_times(committed):
    text = _section()
    assert ("say when each run last leaves the 1 cm tube: Kanayama at 66.56 s on path II (the run: 66.56 s; its "
            "error up to 1.20e-02 m, the run's 1.20e-02 m) and Kanayama at 10.82 s on path III (the run: 10.81 s;")\
        in text
    assert "the other runs never leave it, as in the model" in text
    assert "(every time within 3 ms, every largest error within 0.67 %)" in text
    assert "Every run enters the 1 cm tube and stays in it to the end of the lap, the last at 66.56 s" in text


def test_the_sentence_follows_the_numbers(committed):
    results = copy.deepcopy(committed)
    (case,) = benchmark.cases_for(results, "mismatch", "KanayamaController", "II")
    case["metrics"]["tube_time_s"] += 1.0
    text = _section(benchmark.render_markdown(results))
    assert "do not predict when each run last leaves the 1 cm tube" in text
    assert "say when each run last leaves" not in text


def test_kanayama_leaves_the_tube_after_the_clockwise_reversals(committed):
    """Where the right track reverses the path turns clockwise, and both terms of the turn-rate disturbance are
    positive (they add: 0.047 rad/s); where the left one does they have opposite signs (0.029 rad/s).  Kanayama's
    largest error, on paths II and III, comes 1.6 s after a right-track reversal in both (the model's and, within
    the tube time's agreement, the run's)."""
    from rover_cosim.mechanisms.mismatch_laws import mismatch_coefficients
    from rover_cosim.mechanisms.laws import reference, trajectory_of

    f = committed["mechanisms"]["mismatch_tube"]
    c = mismatch_coefficients(K_L, K_R, WHEEL_BASE, B_PLANT)
    for path in ("II", "III"):
        trajectory = trajectory_of(path, auto_time_scale(path, WHEEL_BASE, V_MAX))
        for r in f["reversals"][path]:
            v_r, omega_r = reference(trajectory, r["t_s"])
            parts = ((c["a_w"] - 1.0) * omega_r, c["c_w"] * v_r)
            assert (omega_r < 0) == (r["side"] == "R"), (path, r)
            assert (parts[0] > 0) == (r["side"] == "R") and parts[1] > 0, (path, r, parts)
        at = f["by_controller"]["KanayamaController"][path]["max_at_s"]
        last = [r for r in f["reversals"][path] if r["t_s"] <= at][-1]
        assert last["side"] == "R" and 0.0 < at - last["t_s"] < 2.0, (path, at, last)
        assert abs(last["rad_s"]) > 1.5 * max(abs(r["rad_s"]) for r in f["reversals"][path] if r["side"] == "L")
    text = _section()
    assert ("Kanayama's error peaks after the right track's reversals (at 65.20 s on path II, 1.61 s after the one "
            "at 63.59 s") in text
    assert "have the same sign and add, to 0.047 rad/s, against 0.029 rad/s where the other track reverses" in text
