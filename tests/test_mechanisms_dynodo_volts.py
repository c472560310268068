"""The motors' voltages and currents with the odometry (scenario dynamic-odometry): rover_cosim.mechanisms.
odometry_voltage against runs of the built FMUs and against the committed report.

* (V1, V2) the held pose's sawtooth and the counts' steps through the driver: after the lap's start, the run's
  peak voltage is the open-loop model's (Kanayama, path I); with counts 100 times finer it falls to the model's
  without the counts (the counts' part removed, the effect goes);
* (V4) Kanayama's steps at the battery on path I all come at the lap's start, which the model puts at
  7.46 V before clipping;
* the peak current on path II comes at the lap's start (PID (retuned)), which the model's window leaves out;
* the integral controller's tracks swing several times as much as Kanayama's (the loop's reaction the open-loop
  model leaves out).

The runs are short (path I's first 3 s; path II's first 10 s, which hold the left track at 5.3 and 7.9 s).
"""
import functools
import math

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report, rover5
from rover_cosim.mechanisms import odometry_voltage as ov
from rover_cosim.scenario import prepare, run_case
from rover_models import dynamics, odometry
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import auto_time_scale

from mechanism_support import COMMITTED, GAINS, committed, rover5_config   # noqa: F401 (fixtures)

P = dynamics.DEFAULTS
T_S, H = odometry.SAMPLE_PERIOD, 0.001
COUNT = dynamics.SPROCKET_RADIUS * odometry.count_angle()
#: Counts this many times finer (the counts' steps removed, the held pose kept).
FINE = {"counts_per_rev": benchmark_report.EXACT_COUNTS * odometry.COUNTS_PER_REV}
#: After this (s) the lap's start is over (the law's along-track time constant, 1/K_x = 0.1 s, ten times).
SETTLED = 1.0


def _scale(path):
    return auto_time_scale(path, WHEEL_BASE, V_MAX)


@functools.lru_cache(maxsize=None)
def _run(fmu_dir, label, path="I", stop_time=3.0, fine=False):
    """One dynamic-odometry run of ``label``, every step recorded: (columns by name, as arrays)."""
    _, _, config = rover5_config(fmu_dir, label, "dynamic-odometry", path, stop_time, H)
    if fine:
        config.sensor.update(FINE)
    result, _, meta = run_case(prepare(config))
    assert result.status == "complete", (label, path, result.reason)
    return {c: result.data[:, i] for i, c in enumerate(result.columns)}


def _volts(r):
    """Per step after the first: the larger |u| of the two motors."""
    return np.maximum(np.abs(r["u_L"]), np.abs(r["u_R"]))[1:]


# -- the closed forms ----------------------------------------------------------------------------------------


def test_a_count_steps_kanayamas_wheel_commands_by_its_gains():
    """(V2): a count missing from the right track's travel steps the right wheel's command by (K_x + v_r K_theta)
    r dphi / 2 and the left's by (K_x - v_r K_theta) r dphi / 2; the integral controller has none (its commands
    are integrator states)."""
    g, v_r = GAINS["KanayamaController"], 0.2338
    (ll, lr), (rl, rr) = ov.count_gains("kanayama", g, v_r, 0.12, WHEEL_BASE, COUNT)
    assert rr == pytest.approx((g["K_x"] + v_r * g["K_theta"]) * COUNT / 2, rel=1e-6)
    assert lr == pytest.approx((g["K_x"] - v_r * g["K_theta"]) * COUNT / 2, rel=1e-6)
    assert ll == pytest.approx(rr, rel=1e-6) and rl == pytest.approx(lr, rel=1e-6), "the two sides mirror"
    assert ov.count_gains("integral", {}, v_r, 0.12, WHEEL_BASE, COUNT) is None
    # (V1): the sawtooth's top step on path I, 6.77 V + K_p S (T_s - h)/2
    top = ov.sawtooth_top(P, 0.25, 2.4, T_S, H)
    assert top == pytest.approx(6.768 + P["K_p"] * 2.4 * 0.0045, abs=1e-3) and top < P["V_bat"]


# -- against runs ------------------------------------------------------------------------------------------------


def test_after_the_start_the_peak_is_the_sawtooth_plus_the_counts_steps(fmu_dir):
    """Kanayama, path I, 3 s: every step at the battery is in the first VOLTAGE_START_SPAN s (seen: 10 steps, the
    last at 60 ms), as (V4) puts the start's top at 7.46 V; after SETTLED s the run's peak is the open-loop model's
    within 0.015 V (seen 7.100 V against 7.104 V); with counts 100 times finer the peak falls to the model's
    without the counts within 0.015 V (seen 7.05 V), at least 0.03 V below (the counts' part gone)."""
    g, s = GAINS["KanayamaController"], _scale("I")
    run = _run(fmu_dir, "KanayamaController")
    u, t = _volts(run), run["time"][1:]
    at = t[u >= P["V_bat"] * (1 - 1e-9)]
    assert at.size and at.max() <= benchmark_report.VOLTAGE_START_SPAN, at
    start = ov.voltage_prediction(P, "kanayama", g, "I", s, WHEEL_BASE, T_S, H, COUNT, 0.0, SETTLED)["peak_V"]
    offset = ov.start_offset("kanayama", g, "I", s, WHEEL_BASE, T_S, H, COUNT)
    assert start + P["K_p"] * offset > P["V_bat"], "the start's top is beyond the battery"
    after = t > SETTLED
    model = ov.voltage_prediction(P, "kanayama", g, "I", s, WHEEL_BASE, T_S, H, COUNT, SETTLED, 3.0)
    bare = ov.voltage_prediction(P, "kanayama", g, "I", s, WHEEL_BASE, T_S, H, COUNT, SETTLED, 3.0, counts=False)
    assert u[after].max() == pytest.approx(model["peak_V"], abs=0.015), (u[after].max(), model)
    assert u[after].max() < P["V_bat"], "no step at the battery after the start"
    fine = _volts(_run(fmu_dir, "KanayamaController", fine=True))[after]
    assert fine.max() == pytest.approx(bare["peak_V"], abs=0.015), (fine.max(), bare)
    assert u[after].max() - fine.max() > 0.03, "the counts' steps add to the peak"
    # the start's peak current (start_run: the robot gaining L at its tracks' own speed) is the run's (seen 1.145 A
    # against 1.156 A), and the start's steps at the battery as many within 5 (seen 10 against 8)
    first = ov.start_run(P, "kanayama", g, "I", s, WHEEL_BASE, T_S, H, COUNT, span=SETTLED)
    i = np.maximum(np.abs(run["i_L"]), np.abs(run["i_R"]))[1:]
    assert i.max() == pytest.approx(first["peak_A"], abs=benchmark_report.VOLTAGE_CURRENT_AGREE), (i.max(), first)
    assert abs(first["limited_steps"] - at.size) <= 5, (first, at.size)


def test_the_integral_controllers_tracks_swing_where_kanayamas_hold_their_speed(fmu_dir):
    """Path I, 3 s, after SETTLED s: the integral controller's outer track's speed has a standard deviation more
    than 3 times Kanayama's (seen about 6 mm/s against 0.7 mm/s over 20 s), though the open-loop model gives its
    commands less swing than the run's: the loop's reaction (a phase margin of 17 deg with the hold) amplifies."""
    kan, integral = _run(fmu_dir, "KanayamaController"), _run(fmu_dir, "IntegralController")
    after = kan["time"] > SETTLED
    spread = {k: max(np.std(r["v_L"][after]), np.std(r["v_R"][after])) for k, r in (("K", kan), ("I", integral))}
    assert spread["I"] > 3 * spread["K"], spread
    _, pm = rover5.phase_margin(P, 100.0, 0.7, True, T_S / 2)
    assert math.degrees(pm) < 20.0, math.degrees(pm)


def test_on_path_ii_the_peak_current_comes_at_the_start_not_at_a_reversal(fmu_dir):
    """PID (retuned), path II, 10 s (the left track reverses at 5.3 and 7.9 s): the largest current is within the
    first VOLTAGE_START_SPAN s (seen at 0.1 s, both tracks above 0.14 m/s), above the model's 1.28 A about the top
    speed by more than 0.2 A: the start, which the model's window leaves out, not a track breaking away."""
    run = _run(fmu_dir, "PIDController (retuned)", path="II", stop_time=10.0)
    i = np.maximum(np.abs(run["i_L"]), np.abs(run["i_R"]))
    k = int(np.argmax(i))
    assert run["time"][k] <= benchmark_report.VOLTAGE_START_SPAN + 1e-9, run["time"][k]
    assert min(abs(run["v_L"][k]), abs(run["v_R"][k])) > 0.1, "no track near rest there"
    assert i[k] > 1.28 + 0.2, i[k]


# -- the committed report ------------------------------------------------------------------------------------------


def _section(text, name):
    start = text.index(f"## {name}\n")
    return text[start:text.index("\n## ", start + 1)]


def test_the_committed_sentences_state_the_models_numbers(committed):
    f = benchmark_report.rover5_findings(committed, "dynamic-odometry")["odometry_voltage"]
    rows = {(r["controller"], r["path"]): r for r in f["rows"]}
    for k in ("KanayamaController", "PIDController"):
        r = rows[(k, "I")]
        assert r["steady_V"] < P["V_bat"] <= r["start_top_V"] and r["predicted_V"] == P["V_bat"], r
        assert r["measured_share"] < 0.001, "a few steps, the start's"
        for p in ("II", "III"):
            assert rows[(k, p)]["peak_agrees"] and not rows[(k, p)]["start"], (k, p)
    assert {r["controller"] for r in f["starts"]} == {"KanayamaController", "PIDController"}
    for r in f["rows"]:
        assert r["peak_agrees"] == (abs(r["predicted_V"] - r["measured_V"]) <= benchmark_report.VOLTAGE_PEAK_AGREE)
    assert rows[("IntegralController (retuned)", "I")]["peak_agrees"]
    assert not rows[("IntegralController", "I")]["share_agrees"], "the model does not explain the integral's share"
    assert [x["controller"] for x in f["unexplained"]] == ["IntegralController"]
    for r in f["rows"]:
        assert r["predicted_A"] == max(r["steady_A"], r["start_A"] or 0.0), r
        assert r["current_agrees"] == (abs(r["predicted_A"] - r["measured_A"]) <= benchmark_report.VOLTAGE_CURRENT_AGREE)
    # the retuned Kanayama's 1.44 A on path II is its start's
    assert rows[("KanayamaController (retuned)", "II")]["current_agrees"]
    assert rows[("KanayamaController (retuned)", "II")]["start_A"] > rows[("KanayamaController (retuned)", "II")]["steady_A"]
    text = _section((COMMITTED / benchmark.REPORT_NAME).read_text(), "dynamic-odometry")
    assert "The counts' steps lift the sawtooth's top (eq. V2 of `rover_cosim.mechanisms.odometry_voltage`)" in text
    assert f"{rows[('KanayamaController', 'I')]['steady_V']:.2f} V (Kanayama; " in text
    assert "is the lap's start (eq. V4)" in text
    assert "it does not explain Integral's peak and share" in text
    agree = len(f["currents_agree"])
    assert f"within {benchmark_report.VOLTAGE_CURRENT_AGREE:.2f} A in {agree} of {len(f['rows'])}" in text


def test_the_sentences_follow_the_numbers(committed):
    """A measured peak moved off the prediction is listed as not explained; the start's sentence goes with the start."""
    import copy

    results = copy.deepcopy(committed)
    for c in benchmark.cases_for(results, "dynamic-odometry", "KanayamaController", "II"):
        c["motors"]["max_voltage_V"] = 7.2
    for by in results["mechanisms"]["odometry_voltage"].values():
        for x in by.values():
            if x["start_top_V"] is not None:
                x["start_top_V"] = 7.0
    text = _section(benchmark.render_markdown(results), "dynamic-odometry")
    assert "Kanayama on path II, 7.10 V against 7.20 V" in text and "Kanayama on path I, 7.10 V against 7.20 V" in text
    assert "in 19 of the 24 runs" in text, "Kanayama on path II, and without the start Kanayama and PID on path I"
    assert "is the lap's start (eq. V4)" not in text


# -- the integral controller's closed loop against the counts' steps (eqs. V5, V6) -----------------------------------


def _fast_sigma(r):
    """The larger of the two motors' voltage standard deviations about their 0.2 s moving mean, after SETTLED s."""
    after = r["time"] > SETTLED
    window = int(round(ov.MEAN_WINDOW / H))
    return max(float(np.std((r[k] - ov._moving_mean(r[k][:, None], window)[:, 0])[after])) for k in ("u_L", "u_R"))


def test_the_integral_controllers_loop_passes_the_counts_steps_to_the_voltage_as_v5_predicts(fmu_dir):
    """Path I, 3 s (after SETTLED s): the run's voltage deviates from its moving mean by the standard deviation eq. (V5)
    predicts within 15 % (seen 0.206 V against 0.197 V; retuned 0.036 V against 0.040 V), and with the counts 100
    times finer (the cause removed, the hold kept) the run's falls by more than a factor of 3."""
    run, fine = _run(fmu_dir, "IntegralController"), _run(fmu_dir, "IntegralController", fine=True)
    sigma = ov.count_noise_voltage(P, 100.0, 0.7, T_S, WHEEL_BASE, COUNT)[1]
    assert _fast_sigma(run) == pytest.approx(sigma, rel=0.15), (_fast_sigma(run), sigma)
    assert _fast_sigma(fine) < _fast_sigma(run) / 3, ("finer counts", _fast_sigma(fine), _fast_sigma(run))
    retuned = _run(fmu_dir, "IntegralController (retuned)")
    omega_n = rover5_config(fmu_dir, "IntegralController (retuned)", "dynamic-odometry", "I", 3.0, H)[1]["omega_n"]
    sigma = ov.count_noise_voltage(P, omega_n, 0.7, T_S, WHEEL_BASE, COUNT)[1]
    assert _fast_sigma(retuned) == pytest.approx(sigma, rel=0.15), ("retuned", _fast_sigma(retuned), sigma)


def test_the_committed_count_noise_sentence_states_its_numbers(committed):
    """The report's V6 rows: the published gains' share on path I within COUNT_NOISE_SHARE_AGREE (1.4 %), the retuned
    at the battery on no step, as measured; the sentence says which agree."""
    n = benchmark_report.rover5_findings(committed, "dynamic-odometry")["odometry_voltage"]["count_noise"]
    rows = {(r["controller"], r["path"]): r for r in n["rows"]}
    first = rows[("IntegralController", "I")]
    assert first["share_agrees"] and first["measured_share"] > 0.01, first
    assert abs(first["predicted_share"] - first["measured_share"]) <= benchmark_report.COUNT_NOISE_SHARE_AGREE
    for p in ("I", "II", "III"):
        r = rows[("IntegralController (retuned)", p)]
        assert r["predicted_share"] < 1e-6 and r["measured_share"] == 0.0, r
    for r in n["rows"]:
        assert r["peak_agrees"] == (abs(r["predicted_V"] - r["measured_V"]) <= benchmark_report.VOLTAGE_PEAK_AGREE), r
    text = _section((COMMITTED / benchmark.REPORT_NAME).read_text(), "dynamic-odometry")
    assert "(eqs. V5 and V6 of `rover_cosim.mechanisms.odometry_voltage`)" in text
    assert f"{first['sigma_V']:.3f} V (Integral, resonant at" in text
    assert f"for {len(n['agree'])} of {len(n['rows'])}" in text
