"""The odometry on the motors (scenario dynamic-odometry): rover_cosim.mechanisms.odometry_motors against runs.

Three mechanisms BENCHMARK.md's dynamic-odometry paragraph states, each tested
as in tests/test_mechanisms.py: the prediction against runs of the built FMUs
made here (path II's first 10 s, which hold the left track at its two
reversals, 5.3 and 7.9 s; or path I's first 10 s), with the odometry made
exact, or only its hold or only its counts removed, to show which part is
the cause; and the committed report's sentences against the committed numbers.

* (M1) the largest error where a track reverses is the true pose's plus the
  odometry's lag L = v (T_s - h)/2 + r dphi/2;
* (M2) the held pose's sawtooth through the driver's K_p puts the published
  laws' voltages at the battery's 7.2 V on 1 - sqrt(H_V/A_V) of the steps;
* (M3) the odometry's ripple makes a new hold every sample period where a
  track reverses; exact, one hold a reversal, as on the true pose.
"""
import copy
import math
from pathlib import Path

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report, rover5
from rover_cosim.mechanisms import odometry_motors as om
from rover_cosim.mechanisms.held_pose import held_pose_ramp
from rover_models import dynamics, odometry
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import Trajectory, auto_time_scale

from mechanism_support import COMMITTED, committed, retuned, rover5_run   # noqa: F401 (fixtures)

REPO = Path(__file__).resolve().parents[1]
P = dynamics.DEFAULTS
T_S, H = odometry.SAMPLE_PERIOD, 0.001
COUNT = dynamics.SPROCKET_RADIUS * odometry.count_angle()
#: The odometry made exact: counts EXACT_COUNTS times finer, sampled every step (the page states the factor).
EXACT = {"counts_per_rev": benchmark_report.EXACT_COUNTS * odometry.COUNTS_PER_REV, "T_s": H}
ONLY_HOLD = {"counts_per_rev": EXACT["counts_per_rev"]}
ONLY_COUNTS = {"T_s": H}


def _run(fmu_dir, label, scenario="dynamic-odometry", path="II", sensor=None, stop_time=10.0):
    """One run of ``label`` (a controller, or its retuned variant) in ``scenario``, ``stop_time`` s, every step
    recorded: (columns by name, as arrays)."""
    return rover5_run(fmu_dir, label, scenario, path, stop_time, H, sensor)


def _max_error(r):
    return float(np.hypot(r["x"] - r["x_d"], r["y"] - r["y_d"]).max())


def _holds(r):
    """Holds as the benchmark counts them: a track's speed output exactly 0 after a step at which it was not."""
    n = 0
    for side in "LR":
        held = r[f"v_{side}"][1:] == 0.0
        n += int(held[0]) + int(np.count_nonzero(held[1:] & ~held[:-1]))
    return n


def _voltage_share(r):
    u = np.maximum(np.abs(r["u_L"]), np.abs(r["u_R"]))[1:]
    return float(np.mean(u >= P["V_bat"] * (1 - 1e-9))), float(u.max())


def _reversal_speed():
    """The robot's speed on path II where its first track reverses (5.33 s)."""
    t, _, _ = rover5.track_reversals(_trajectory("II"))[0]
    return _trajectory("II").body_velocity(t)[0]


def _trajectory(path):
    return Trajectory(path, auto_time_scale(path, WHEEL_BASE, V_MAX))


# -- the closed forms -----------------------------------------------------------------------------------


def test_the_lag_is_the_samples_mean_age_and_half_a_count():
    assert om.odometry_lag(0.2, 0.01, 0.001, COUNT) == pytest.approx(0.2 * 0.0045 + COUNT / 2, rel=1e-12)
    assert om.odometry_lag(0.0, 0.01, 0.001, COUNT) == pytest.approx(COUNT / 2, rel=1e-12), "at rest: half a count"
    predicted, tolerance = om.reversal_error(3e-3, 0.05, 0.01, 0.001, COUNT)
    assert predicted == pytest.approx(3e-3 + 0.05 * 0.0045 + COUNT / 2) and tolerance == pytest.approx(COUNT / 4)


def test_the_voltage_share_is_the_held_pose_share_in_volts():
    """1 - sqrt(H_V / A_V), A_V = K_p |S| T_s / 2, H_V = V_bat - u_ss(n), u_ss = R i_c + k_m N n / r."""
    need = 0.25
    u_ss = P["R"] * P["tau_c"] / (P["eta"] * P["N"] * P["k_m"]) + P["k_m"] * P["N"] * need / P["r"]
    assert om.steady_voltage(P, need) == pytest.approx(u_ss, rel=1e-12)
    assert u_ss == pytest.approx(6.768, abs=1e-3), "the 6.77 V of the dynamic scenario's peak"
    for slope in (2.4, 3.78, 19.8):
        a_v = P["K_p"] * slope * T_S / 2
        expected = 0.0 if a_v <= P["V_bat"] - u_ss else 1 - math.sqrt((P["V_bat"] - u_ss) / a_v)
        assert om.voltage_limit_share(slope, T_S, P, need) == pytest.approx(expected, abs=1e-12), slope
        assert om.voltage_ripple(-slope, T_S, P["K_p"]) == pytest.approx(a_v, rel=1e-12), "either sign"


def test_without_the_sawtooth_the_model_holds_the_track_once_for_r2s_time():
    """reversal_holds with S = 0: one hold a phase (R2's, test_rover5 checks its time); with the PID's ramp at a
    reversal of path II (S = 0.46 m/s^2) two or three, with PID (retuned)'s (3.8 m/s^2) more than ten."""
    a = -0.0476
    assert om.reversal_holds(P, a, 0.0, T_S, H, other=0.106, phases=3) == [1, 1, 1]
    assert all(c in (2, 3) for c in om.reversal_holds(P, a, 0.464, T_S, H, other=0.106, phases=4))
    assert all(c > 10 for c in om.reversal_holds(P, a, 3.78, T_S, H, other=0.106, phases=2))


# -- M1: the largest error where a track reverses --------------------------------------------------------


def test_the_largest_error_is_the_true_poses_plus_the_odometrys_lag(fmu_dir):
    """Integral, path II, 10 s (its largest error of the lap is at 5.71 s, after the first hold): with the odometry
    the largest error is the true pose's (dynamic) plus L within r dphi/4 (seen 3.806e-3 against 3.280e-3 +
    0.522e-3); with the odometry exact it is the true pose's within 1 % (seen 3.282e-3 against 3.280e-3); with only
    the hold or only the counts it lies between the two (seen 3.58e-3 and 3.48e-3)."""
    label = "IntegralController"
    true = _max_error(_run(fmu_dir, label, "dynamic"))
    lag = om.odometry_lag(_reversal_speed(), T_S, H, COUNT)
    run = _run(fmu_dir, label)
    seen = _max_error(run)
    assert seen == pytest.approx(true + lag, abs=COUNT / 4), (seen, true, lag)
    # both along the track: the error at its largest (seen 3.76 of its 3.81 mm), and the odometry's offset from the
    # robot over the 50 ms about it, on average L within r dphi/4 (seen 0.39 mm against 0.52 mm)
    k = int(np.argmax(np.hypot(run["x"] - run["x_d"], run["y"] - run["y_d"])))
    c, s = math.cos(run["theta"][k]), math.sin(run["theta"][k])
    assert c * (run["x"][k] - run["x_d"][k]) + s * (run["y"][k] - run["y_d"][k]) > 0.95 * seen, "along the track"
    near = slice(k - 25, k + 25)
    ahead = np.mean(c * (run["x"][near] - run["x_meas"][near]) + s * (run["y"][near] - run["y_meas"][near]))
    assert ahead == pytest.approx(lag, abs=COUNT / 4), (ahead, lag)
    assert seen > 1.1 * true, "the odometry's lag is a tenth of it and more"
    assert _max_error(_run(fmu_dir, label, sensor=EXACT)) == pytest.approx(true, rel=0.01)
    for sensor in (ONLY_HOLD, ONLY_COUNTS):
        part = _max_error(_run(fmu_dir, label, sensor=sensor))
        assert true + 0.1 * lag < part < seen - 0.1 * lag, (sensor, part, true, seen)


# -- M2: the battery's voltage reached by the published laws ------------------------------------------------


@pytest.mark.parametrize("label, within", [("SlidingModeController", 0.01), ("PIDController (retuned)", 0.015)])
def test_the_share_at_the_battery_is_the_held_pose_band_through_k_p(fmu_dir, label, within):
    """Path I, 10 s: the share of steps with a motor voltage at 7.2 V is 1 - sqrt(H_V/A_V) within a point (the
    sliding mode: predicted 6.10 %, seen 6.35 %; PID (retuned): 58.96 % against 59.7 % over the lap); with the
    odometry sampled every step (no held pose) none is, and the sliding mode's highest voltage is below 7.2 V."""
    base, params = retuned(label)
    law = benchmark.MECHANISM_LAWS[base][0]
    gains = {**rover5.PUBLISHED[base], **params}
    v_r, omega_r = _trajectory("I").body_velocity(0.0)
    need = v_r + 0.5 * WHEEL_BASE * abs(omega_r)
    slope = held_pose_ramp(law, gains, v_r, omega_r, WHEEL_BASE)[0 if omega_r < 0 else 1]
    predicted = om.voltage_limit_share(slope, T_S, P, need)
    assert predicted == pytest.approx(om.voltage_limit_saturation("I", auto_time_scale("I", WHEEL_BASE, V_MAX), law,
                                                                  gains, WHEEL_BASE, P, T_S, samples=8), abs=1e-9)
    share, _ = _voltage_share(_run(fmu_dir, label, path="I"))
    assert share == pytest.approx(predicted, abs=within), (label, predicted)
    without, peak = _voltage_share(_run(fmu_dir, label, path="I", sensor=ONLY_COUNTS))
    if label == "SlidingModeController":
        assert without == 0.0 and peak < P["V_bat"], (label, without, peak)
    else:
        assert without < predicted / 2, (label, without)


def test_the_integral_controller_reaches_the_battery_only_with_the_hold_and_the_counts(fmu_dir):
    """Path I, 10 s: at 7.2 V on more than 0.5 % of the steps (seen 1.03 %; 1.4 % over the lap); with only the hold
    (finer counts) or only the counts (sampled every step) on none (seen highest 6.90 V and 6.86 V)."""
    share, _ = _voltage_share(_run(fmu_dir, "IntegralController", path="I"))
    assert share > 0.005, share
    for sensor in (ONLY_HOLD, ONLY_COUNTS):
        without, peak = _voltage_share(_run(fmu_dir, "IntegralController", path="I", sensor=sensor))
        assert without == 0.0 and peak < P["V_bat"], (sensor, without, peak)


# -- M3: the holds where a track reverses -----------------------------------------------------------------


@pytest.mark.parametrize("label", list(benchmark_report.HOLDS_TESTED) + ["SlidingModeController (retuned)"])
def test_the_odometry_makes_the_extra_holds(fmu_dir, label):
    """Path II, 10 s (two reversals): with the odometry exact the holds are the true pose's (seen 2, 2 and 4:
    the retuned sliding mode stops its track twice a reversal on the true pose as well); with the Rover 5's
    odometry more than five times as many for PID (retuned) and Kanayama (retuned) (seen 23 and 25), and with only
    the hold or only the counts more than the true pose's too (seen 17, 6; 14, 32)."""
    true = _holds(_run(fmu_dir, label, "dynamic"))
    assert _holds(_run(fmu_dir, label, sensor=EXACT)) == true, label
    seen = _holds(_run(fmu_dir, label))
    assert seen > true, (label, seen, true)
    if label in benchmark_report.HOLDS_TESTED:
        assert seen > 5 * true, (label, seen, true)
        for sensor in (ONLY_HOLD, ONLY_COUNTS):
            assert _holds(_run(fmu_dir, label, sensor=sensor)) > true, (label, sensor)


@pytest.mark.parametrize("label", list(benchmark_report.HOLDS_MODELLED))
def test_the_sawtooth_alone_holds_the_tracks_as_runs_with_only_the_held_pose(fmu_dir, label):
    """Path II, 10 s (the left track's two reversals): reversal_holds (the sawtooth alone, open loop) against a run
    with only the held pose (counts 100 times finer), within HOLDS_MODEL_FACTOR either way (seen: PID (retuned)
    29.2 against 17, Kanayama (retuned) 17.7 against 14, PID 5.0 against 4, Kanayama 5.3 against 6): the
    controller's reaction to the hold, which the model leaves out, takes some of them away or adds some."""
    base, params = retuned(label)
    law = benchmark.MECHANISM_LAWS[base][0]
    gains = {**rover5.PUBLISHED[base], **params}
    trajectory = _trajectory("II")
    predicted = 0.0
    for t, side, a in rover5.track_reversals(trajectory)[:2]:
        assert side == "L" and t < 10.0
        v, omega = trajectory.body_velocity(t)
        counts = om.reversal_holds(P, a, held_pose_ramp(law, gains, v, omega, WHEEL_BASE)[0], T_S, H, other=2 * v,
                                   phases=benchmark.HOLD_PHASES)
        predicted += sum(counts) / len(counts)
    seen = _holds(_run(fmu_dir, label, sensor=ONLY_HOLD))
    factor = benchmark_report.HOLDS_MODEL_FACTOR
    assert predicted / factor <= seen <= predicted * factor, (label, predicted, seen)


# -- the committed report ------------------------------------------------------------------------------------


def _section(text, scenario):
    return text.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]


def test_the_committed_largest_errors_are_the_true_poses_plus_the_lag(committed):
    f = benchmark_report.rover5_findings(committed, "dynamic-odometry")["odometry_motors"]
    lag = f["lag"]
    assert lag["lag_m"] == pytest.approx(om.odometry_lag(lag["speed_m_s"], T_S, H, COUNT), rel=1e-12)
    assert lag["tolerance_m"] == pytest.approx(COUNT / 4, rel=1e-12)
    assert [r["controller"] for r in f["over"]] == ["IntegralController", "IntegralController" + benchmark.RETUNED]
    for r in f["over"]:
        assert abs(r["measured_m"] - r["predicted_m"]) <= COUNT / 4, r
        assert abs(r["settled_measured_m"] - r["settled_predicted_m"]) <= COUNT / 4, r
        assert r["measured_m"] > benchmark_report.hold_bound(committed)["bound_m"], r
    assert f["over_agree"] and f["within_bound"]
    text = _section(_text(), "dynamic-odometry")
    assert "so the holds alone do not explain it" not in text
    assert f"L = v (T_s − h)/2 + r dφ/2 = {1e3 * (lag['lag_m'] - COUNT / 2):.2f} + {1e3 * COUNT / 2:.2f}" in text
    assert "predicts Integral 3.80e-03 m against 3.81e-03 m measured" in text
    assert f"with the odometry exact (counts {benchmark_report.EXACT_COUNTS} times finer" in text


def test_the_committed_voltage_shares_are_the_held_pose_band(committed):
    f = benchmark_report.rover5_findings(committed, "dynamic-odometry")["odometry_motors"]["voltage"]
    assert f["agree"] and f["deviation"] <= benchmark_report.ODOMETRY_VOLTAGE_AGREE
    assert f["dynamic_peak_V"] < f["start"]["steady_V"] + 0.01, "the true pose's peak is the steady voltage"
    bands = {r["controller"]: r["start"]["ripple_V"] for r in f["published"]}
    # only the sliding mode's band reaches beyond the headroom on path I (the published gains)
    assert [k for k, a in bands.items() if a > f["start"]["headroom_V"]] == ["SlidingModeController"]
    for r in f["rows"]:
        for p, predicted in r["predicted"].items():
            assert r["measured"][p] == pytest.approx(predicted, abs=benchmark_report.ODOMETRY_VOLTAGE_AGREE), (r, p)
    assert [x["controller"] for x in f["unmodelled"]] == ["IntegralController"]
    text = _section(_text(), "dynamic-odometry")
    assert "though on the true pose (dynamic) no motor voltage passes 6.77 V" in text
    assert "Sliding mode on 6.2 %, Integral on 1.4 % of the steps on path I" in text
    assert "within 2.1 percentage points everywhere" in text


def test_the_committed_holds_sentence_says_what_the_model_predicts(committed):
    f = benchmark_report.rover5_findings(committed, "dynamic-odometry")["odometry_motors"]["holds"]
    for r in f["rows"]:
        assert r["within"] == (r["least"] <= r["measured"] <= r["most"]), r
    assert {r["controller"] for r in f["agree"]} == {"PIDController", "SlidingModeController"}
    text = _section(_text(), "dynamic-odometry")
    assert "gives 10 (PID, measured 11) and 4 (Sliding mode, measured 4) a lap" in text
    assert "it does not predict" in text
    names = " and ".join([", ".join(benchmark.short_name(k) for k in benchmark_report.HOLDS_MODELLED[:-1]),
                          benchmark.short_name(benchmark_report.HOLDS_MODELLED[-1])])
    assert f"within a factor of {benchmark_report.HOLDS_MODEL_FACTOR} either way for {names}" in text, names


def test_the_sentences_follow_the_numbers(committed):
    results = copy.deepcopy(committed)
    for c in benchmark.cases_for(results, "dynamic-odometry", "IntegralController"):
        c["metrics"]["max_error_m"] *= 1.2
    for c in benchmark.cases_for(results, "dynamic-odometry", "SlidingModeController", "I"):
        c["motors"]["voltage_limited_fraction"] += 0.05
    text = _section(benchmark.render_markdown(results), "dynamic-odometry")
    assert "does not predict Integral" in text and "plus L predicts" not in text
    assert "does not predict the shares of steps at the battery's limit" in text


def _text():
    return (COMMITTED / benchmark.REPORT_NAME).read_text()
