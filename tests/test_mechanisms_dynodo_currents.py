"""The peak currents of the retuned PID and sliding mode with motors and odometry (scenario dynamic-odometry):
rover_cosim.mechanisms.odometry_currents against runs of the built FMUs and against the committed report.

* the closed loop from the lap's start (loop_currents) gives a run's peak current at the run's own step, within
  ODOMETRY_CURRENT_AGREE (0.05 A, the open-loop model's tolerance, stated before comparing);
* Sliding mode (retuned), path I: the peak is the start's (80 ms): with the odometry started M1's lag L behind the
  robot (no lead to gain) the start's peak falls by more than 0.05 A; with counts 100 times finer by more than
  0.05 A too (the counts' steps through the loop), to the open-loop model's within 0.05 A;
* PID (retuned), path III: the peak at 0.1 s; with counts 100 times finer it is the open-loop start model's
  (odometry_voltage.start_run) within 0.05 A;
* PID (retuned), path II (slow: 58.6 s of the lap): the peak at 58.52 s, not at the start nor where a track
  reverses; without the counts' steps the lap after the start peaks over 0.1 A lower.

The default runs are the first 0.3 s of a lap (the start's peaks come within 0.12 s).
"""
import copy
import functools
import math
from pathlib import Path

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report
from rover_cosim.mechanisms import odometry_currents as oc
from rover_cosim.mechanisms import odometry_voltage as ov
from rover_cosim.mechanisms.odometry_motors import odometry_lag
from rover_cosim.scenario import prepare, run_case
from rover_models import dynamics, odometry

from mechanism_support import COMMITTED, committed, rover5_config   # noqa: F401 (fixtures)

H = 0.001
AGREE = benchmark_report.ODOMETRY_CURRENT_AGREE
PID, SLIDING = "PIDController (retuned)", "SlidingModeController (retuned)"
#: The first part of a lap the default tests run (s): the start's peaks come at 0.08 and 0.10 s.
SHORT = 0.3


def _prepared(fmu_dir, label, path, stop_time, fine=False):
    """The prepared Case of ``label`` on ``path`` for ``stop_time`` s, every step recorded; ``fine``: the odometry's
    counts CURRENT_FINE_COUNTS times finer."""
    _, _, config = rover5_config(fmu_dir, label, "dynamic-odometry", path, stop_time, H)
    if fine:
        config.sensor.update(counts_per_rev=benchmark.CURRENT_FINE_COUNTS * odometry.COUNTS_PER_REV)
    return prepare(config)


@functools.lru_cache(maxsize=None)
def _case(fmu_dir, label, path, stop_time, fine=False):
    """(:func:`_prepared`'s Case, its columns by name after a run)."""
    case = _prepared(fmu_dir, label, path, stop_time, fine)
    result, _, _ = run_case(case)
    assert result.status == "complete", (label, path, result.reason)
    return case, {c: result.data[:, i] for i, c in enumerate(result.columns)}


def _loop(case, t_end, lead=0.0, spans=()):
    """odometry_currents.loop_currents for ``case``'s parameters (as benchmark._odometry_currents_facts calls it)."""
    plant, sensor = case.parameters["plant"], case.parameters["sensor"]
    p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
    base = next(c for c in benchmark.MECHANISM_LAWS if Path(case.config.controller).stem == c)
    return oc.loop_currents(p, case.trajectory, benchmark.MECHANISM_LAWS[base][0], case.parameters["controller"],
                            sensor["T_s"], case.config.step, sensor["counts_per_rev"], sensor["r"], sensor["b"],
                            tuple(plant[k] for k in ("x0", "y0", "theta0", "v_L0", "v_R0")), t_end, spans,
                            seen_lead=lead)


def _start_run(case, base, path):
    """odometry_voltage.start_run, the open-loop model's start, for ``case``'s parameters (as the facts call it)."""
    law, names = benchmark.MECHANISM_LAWS[base]
    sensor, params = case.parameters["sensor"], case.parameters["controller"]
    return ov.start_run(dynamics.DEFAULTS, law, {k: params[k] for k in names}, path, case.time_scale,
                        params.get("b", case.parameters["plant"]["b"]), sensor["T_s"], H,
                        sensor["r"] * 2 * math.pi / sensor["counts_per_rev"], span=benchmark.START_SPAN)


def _peak(run):
    """(the run's peak current, A, and the time of its step's end, s), as the benchmark's monitor reads them."""
    i = np.maximum(np.abs(run["i_L"]), np.abs(run["i_R"]))[1:]
    k = int(np.argmax(i))
    return float(i[k]), float(run["time"][1:][k])


def _check_loop(case, run, t_end, name):
    """The loop's peak is the run's, within AGREE, at the run's step; (I1) from that step's voltage and the track's
    speed is the peak within 0.01 A (the inductance's lag aside).  Returns the loop's record."""
    got, t = _peak(run)
    loop = _loop(case, t_end)
    assert loop["peak_A"] == pytest.approx(got, abs=AGREE), (name, loop, got)
    assert loop["t_s"] == pytest.approx(t, abs=1e-9), (name, loop["t_s"], t)
    assert loop["i1_A"] == pytest.approx(loop["peak_A"], abs=0.01), (name, loop)
    return loop


def test_the_current_is_the_voltages_excess_over_the_tracks_steady_voltage():
    """(I1): at the steady voltage of a track's speed the current is the friction current i_c = 1.0 A, and each volt
    more adds 1/R: at the battery with a track at 0.142 m/s, 1.73 A."""
    p = dynamics.DEFAULTS
    assert oc.current_at(p, oc.steady_voltage(p, 0.2), 0.2) == pytest.approx(1.0, abs=1e-9)
    assert oc.current_at(p, p["V_bat"], 0.142) == pytest.approx(
        (p["V_bat"] - p["k_m"] * p["N"] * 0.142 / p["r"]) / p["R"], abs=1e-9)
    assert oc.current_at(p, 7.194, 0.1421) == pytest.approx(1.73, abs=0.01)


def test_the_retuned_sliding_modes_peak_on_path_i_is_the_starts_through_the_counts(fmu_dir):
    """Sliding mode (retuned), path I, the first SHORT s: the run's peak (seen 1.468 A at 0.080 s, the right track at
    0.191 m/s, the path's 0.218) is the loop's at the same step; with the start's lead removed the loop's start peaks
    more than AGREE lower (seen 1.387 A); with counts 100 times finer the run's peak is more than AGREE lower (seen
    1.389 A), the loop's then too, and the open-loop start model's (1.354 A) within AGREE."""
    case, run = _case(fmu_dir, SLIDING, "I", SHORT)
    loop = _check_loop(case, run, SHORT, "Rover 5 counts")
    assert loop["t_s"] <= benchmark.CURRENT_START_S and loop["speed_m_s"] < loop["need_m_s"] - 0.02, loop
    sensor = case.parameters["sensor"]
    lead = odometry_lag(case.trajectory.body_velocity(0.0)[0], sensor["T_s"], H,
                        sensor["r"] * 2 * math.pi / sensor["counts_per_rev"])
    led = _loop(case, SHORT, lead=lead)
    assert led["peak_A"] < loop["peak_A"] - AGREE, ("the start's lead removed", led, loop)
    fine_case, fine_run = _case(fmu_dir, SLIDING, "I", SHORT, fine=True)
    fine = _check_loop(fine_case, fine_run, SHORT, "counts 100 times finer")
    assert fine["peak_A"] < loop["peak_A"] - AGREE, ("the counts' steps removed", fine, loop)
    open_loop = _start_run(case, "SlidingModeController", "I")
    assert fine["peak_A"] == pytest.approx(open_loop["peak_A"], abs=AGREE), (fine, open_loop)


def test_the_retuned_pids_peak_on_path_iii_without_the_counts_is_the_open_loop_starts(fmu_dir):
    """PID (retuned), path III, the first SHORT s: the run's peak (seen 1.722 A at 0.100 s) is the loop's at the same
    step; with counts 100 times finer the run's peak falls by more than AGREE (seen 1.657 A), to the open-loop start
    model's (odometry_voltage.start_run, seen 1.657 A) within AGREE."""
    case, run = _case(fmu_dir, PID, "III", SHORT)
    loop = _check_loop(case, run, SHORT, "Rover 5 counts")
    fine_case, fine_run = _case(fmu_dir, PID, "III", SHORT, fine=True)
    fine = _check_loop(fine_case, fine_run, SHORT, "counts 100 times finer")
    assert fine["peak_A"] < loop["peak_A"] - AGREE, (fine, loop)
    open_loop = _start_run(case, "PIDController", "III")
    assert fine["peak_A"] == pytest.approx(open_loop["peak_A"], abs=AGREE), (fine, open_loop)


def test_the_retuned_pids_peak_on_path_ii_comes_mid_lap_not_at_the_start_nor_a_reversal(fmu_dir):
    """PID (retuned), path II, 58.6 s (slow): the run's peak (seen 1.737 A at 58.520 s, the left track at 0.142 m/s
    where the path's is 0.117) is the loop's at the same step, above the start's (seen 1.722 A), more than 2 s from
    each reversal; with counts 100 times finer the loop's lap after the start peaks more than 0.1 A lower (seen
    1.549 A)."""
    stop = 58.6
    case, run = _case(fmu_dir, PID, "II", stop)
    loop = _check_loop(case, run, stop, "Rover 5 counts")
    assert loop["t_s"] > benchmark.CURRENT_START_S and loop["side"] == "L", loop
    i = np.maximum(np.abs(run["i_L"]), np.abs(run["i_R"]))
    start = float(i[(run["time"] > 0) & (run["time"] <= benchmark.CURRENT_START_S)].max())
    assert start < loop["peak_A"], (start, loop)
    from rover_cosim.rover5 import track_reversals
    assert all(abs(loop["t_s"] - t) > 2.0 for t, _, _ in track_reversals(case.trajectory, case.parameters["plant"]["b"]))
    fine = _loop(_prepared(fmu_dir, PID, "II", stop, fine=True), stop, spans=((benchmark.CURRENT_START_S, stop),))
    assert fine["spans"][0] < loop["peak_A"] - 0.1, (fine, loop)


# -- the committed report ------------------------------------------------------------------------------------------


def _section(text, name):
    start = text.index(f"## {name}\n")
    return text[start:text.index("\n## ", start + 1)]


def test_the_committed_sentence_states_the_loops_numbers(committed):
    """Every run of the two controllers agrees within AGREE; the three the open-loop model missed are the ones the
    sentence places (Sliding mode (retuned) on path I at the start; PID (retuned) on path II mid-lap, on path III at
    the start), and the open-loop sentence no longer names them."""
    f = benchmark_report.rover5_findings(committed, "dynamic-odometry")
    c, o = f["odometry_currents"], f["odometry_voltage"]
    assert len(c["rows"]) == 6 and not c["disagree"], c["disagree"]
    for r in c["rows"]:
        assert r["agrees"] == (abs(r["predicted_A"] - r["measured_A"]) <= AGREE), r
    missed = {(r["controller"], r["path"]): r for r in c["missed"]}
    assert set(missed) == {(SLIDING, "I"), (PID, "II"), (PID, "III")}, set(missed)
    assert missed[(SLIDING, "I")]["at_start"] and missed[(PID, "III")]["at_start"]
    assert not missed[(PID, "II")]["at_start"] and missed[(PID, "II")]["reversal_gap_s"] > 2.0
    assert missed[(SLIDING, "I")]["lead_start_A"] < missed[(SLIDING, "I")]["predicted_A"] - AGREE
    assert c["missed_fine_agree"] and c["missed_at_top"], "each at the step that ends at a sample"
    left = {(r["controller"], r["path"]) for r in c["left_disagree"] + c["left_reversing"]}
    assert not left & set(missed) and left == {(r["controller"], r["path"]) for r in
                                               o["currents_disagree"] + o["currents_reversing"]} - set(missed)
    text = _section((COMMITTED / benchmark.REPORT_NAME).read_text(), "dynamic-odometry")
    r = missed[(PID, "II")]
    assert (f"PID (retuned)'s peak on path II comes at {r['t_s']:.2f} s, not at the start ({r['start_A']:.2f} A there) nor "
            f"where a track reverses ({r['reversal_gap_s']:.1f} s away)") in text
    assert f"each of their 6 runs' within {AGREE:.2f} A" in text
    assert "PID (retuned) on path II, 1.66 A against 1.74 A" not in text
    assert "Sliding mode (retuned) on path I, 1.36 A against 1.47 A" not in text
    assert "peak current on path II comes at the start" not in text


def test_the_sentence_follows_the_numbers(committed):
    """A measured peak moved off the loop's is listed as not predicted; without the loop's facts the open-loop
    sentence names all its misses again."""
    results = copy.deepcopy(committed)
    for case in benchmark.cases_for(results, "dynamic-odometry", PID, "II"):
        case["motors"]["max_current_A"] = 1.90
    text = _section(benchmark.render_markdown(results), "dynamic-odometry")
    assert "5 of their 6 runs' within" in text and "PID (retuned) on path II, 1.74 A against 1.90 A" in text
    del results["mechanisms"]["odometry_currents"]
    text = _section(benchmark.render_markdown(results), "dynamic-odometry")
    assert "Sliding mode (retuned) on path I, 1.36 A against 1.47 A" in text and "Closed, the loop predicts" not in text
