"""The motors' voltages and currents with the odometry (scenario dynamic-odometry): rover_cosim.mechanisms.
odometry_voltage against runs of the built FMUs and against the committed report.

* (V1, V2) the held pose's sawtooth and the counts' steps through the driver: after the lap's start, the run's
  peak voltage is the open-loop model's (Kanayama, path I); with counts 100 times finer it falls to the model's
  without the counts (the counts' part removed, the effect goes);
* (V4) Kanayama's steps at the battery on path I all come at the lap's start, which the model puts at
  7.46 V before clipping;
* the peak current on path II comes at the lap's start (PID (retuned)), which the model's window leaves out;
* the integral controller's tracks swing several times as much as Kanayama's (the loop's reaction the open-loop
  model leaves out);
* (V7, V8) the integral controller's loop with the counts as the odometry counts them: it follows a run's first
  samples step by step, its voltage's swing at path II's top speed follows the run's when the count size changes
  (slow), and the retuned gains' peak current on path II comes where a held track breaks free, which it leaves out.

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
    # the V6 rows stated are path I's (on paths II and III the loop with the counts, V7, takes over)
    on_first = [r for r in n["rows"] if r["path"] == "I"]
    assert all(r["share_agrees"] and r["peak_agrees"] for r in on_first), on_first
    assert "predicts on path I 1.4 % of the steps at the battery" in text and "each within 0.2 percentage points" in text


# -- the same loop with the counts as the odometry counts them (eqs. V7, V8) ------------------------------------------


def _path_need(path, stop_time):
    """The path's track speeds (n x 2, m/s) at the steps' starts t_k = k H over ``stop_time`` s, and t_k."""
    from rover_cosim.mechanisms.laws import trajectory_of

    trajectory = trajectory_of(path, _scale(path))
    t = H * np.arange(int(round(stop_time / H)))
    vel = np.array([trajectory.body_velocity(x) for x in t])
    return np.column_stack([vel[:, 0] - 0.5 * WHEEL_BASE * vel[:, 1], vel[:, 0] + 0.5 * WHEEL_BASE * vel[:, 1]]), t


def _half_difference(r, need):
    """Per step after the first: the run's half-difference of the two voltages less the steady voltages' (the
    right driver's deviation u_D of eq. V8, the common mode removed)."""
    steady = np.vectorize(lambda x: dynamics.steady_state(P, float(x) / P["r"])[1])(need)
    return 0.5 * (r["u_R"][1:] - r["u_L"][1:]) - 0.5 * (steady[:, 1] - steady[:, 0])


def test_the_loop_with_the_counts_follows_a_runs_first_samples_and_swings_less(fmu_dir):
    """(V7) Integral, path I, 3 s: over the first 60 ms (six samples, the phases of the counts still the path's) the
    model's voltage deviation is the run's within 0.01 V at every step (seen 0.004 V; it swings by 0.22 V there), so
    it is the FMUs' loop; after SETTLED s its standard deviation is below the run's by 5 to 25 % (seen 0.171 V against
    0.193 V): what the report says ("below the runs'").  With the counts removed it falls by more than 5 times (seen
    0.017 V)."""
    need, _ = _path_need("I", 3.0)
    u_D, _ = ov.count_loop_run(P, 100.0, 0.7, T_S, WHEEL_BASE, COUNT, need, H)
    run = _half_difference(_run(fmu_dir, "IntegralController"), need)
    early = slice(0, 60)
    assert np.abs(run[early]).max() > 0.15, "the counts' steps move the voltage at the start"
    assert np.abs(u_D[early] - run[early]).max() < 0.01, np.abs(u_D[early] - run[early]).max()
    after = H * np.arange(1, len(need) + 1) > SETTLED
    ratio = np.std(u_D[after]) / np.std(run[after])
    assert 0.75 <= ratio <= 0.95, (np.std(u_D[after]), np.std(run[after]))
    exact, _ = ov.count_loop_run(P, 100.0, 0.7, T_S, WHEEL_BASE, COUNT, need, H, counts="exact")
    assert np.std(exact[after]) < np.std(u_D[after]) / 5, ("without the counts", np.std(exact[after]))


def _top_sigma(u, need, band=ov.TOP_BAND):
    """The standard deviation of u over the steps after SETTLED s where the faster track is within ``band`` of its top."""
    fastest = np.abs(need).max(axis=1)
    t = H * np.arange(1, len(need) + 1)
    near = (fastest >= fastest.max() - band) & (t > SETTLED)
    return float(np.std(u[near]))


def test_at_path_iis_top_speed_the_counts_order_sets_the_swing_as_the_loop_with_the_counts_predicts(fmu_dir):
    """(V7) Integral, path II, 25 s (its first pass through the top speed, 0.25 m/s, at about 21 s): there both tracks
    run about 4.4 counts a sample, so their fractions repeat fast, far above the loop's resonance, and the run's
    voltage swings less there than fresh fractions (V5's assumption) would make it: the loop with the counts predicts
    the run's standard deviation at the top within 20 % (seen 0.139 V against 0.167 V), below the fresh fractions'
    and below the run's own over the rest of the 25 s.  With 294 counts a revolution instead of 333.3 (the
    tracks at 3.9 counts a sample, 0.1 of a count short of a whole: the fractions repeat near the resonance) the run's
    swing at the top rises by more than 1.3 times (seen 1.47 times; fresh fractions scale with the count, 1.13
    times), and the loop with the counts predicts it within 20 % again (seen 0.251 V against 0.245 V)."""
    need, _ = _path_need("II", 25.0)
    seen = {}
    for cpr in (odometry.COUNTS_PER_REV, 294.0):
        count = dynamics.SPROCKET_RADIUS * odometry.count_angle(cpr)
        run = _half_difference(_run_counts(fmu_dir, cpr), need)
        model, _ = ov.count_loop_run(P, 100.0, 0.7, T_S, WHEEL_BASE, count, need, H)
        fresh, _ = ov.count_loop_run(P, 100.0, 0.7, T_S, WHEEL_BASE, count, need, H, counts="fresh")
        seen[cpr] = {"run": _top_sigma(run, need), "model": _top_sigma(model, need), "fresh": _top_sigma(fresh, need)}
        assert seen[cpr]["model"] == pytest.approx(seen[cpr]["run"], rel=0.2), (cpr, seen[cpr])
    default = seen[odometry.COUNTS_PER_REV]
    assert default["run"] < default["fresh"] and default["model"] < 0.9 * default["fresh"], default
    t = H * np.arange(1, len(need) + 1)
    run = _half_difference(_run_counts(fmu_dir, odometry.COUNTS_PER_REV), need)
    below = (np.abs(need).max(axis=1) < np.abs(need).max() - 0.03) & (t > SETTLED)
    assert default["run"] < 0.9 * float(np.std(run[below])), ("the rest of the 25 s", float(np.std(run[below])))
    assert seen[294.0]["run"] > 1.3 * default["run"], seen


@functools.lru_cache(maxsize=None)
def _run_counts(fmu_dir, counts_per_rev):
    """Integral, path II, 25 s, with ``counts_per_rev`` counts a sprocket revolution: (columns by name, as arrays)."""
    _, _, config = rover5_config(fmu_dir, "IntegralController", "dynamic-odometry", "II", 25.0, H)
    config.sensor.update({"counts_per_rev": counts_per_rev})
    result, _, meta = run_case(prepare(config))
    assert result.status == "complete", (counts_per_rev, result.reason)
    assert meta["parameters"]["sensor"]["counts_per_rev"] == counts_per_rev
    return {c: result.data[:, i] for i, c in enumerate(result.columns)}


def test_the_retuned_integral_controllers_peak_current_on_path_ii_comes_where_a_held_track_breaks_free(fmu_dir):
    """Integral (retuned), path II, 6 s (the left track held from 5.35 to 5.65 s): the largest current comes within
    50 ms after a held track moves again (seen 30 ms after), where the linear loop (V7, V8) has no hold: above the
    loop's peak over the same 6 s by more than 0.05 A (seen 1.127 A against 1.036 A)."""
    run = _run(fmu_dir, "IntegralController (retuned)", path="II", stop_time=6.0)
    i = np.maximum(np.abs(run["i_L"]), np.abs(run["i_R"]))
    k = int(np.argmax(i))
    held = (run["v_L"] == 0.0) | (run["v_R"] == 0.0)
    released = [j for j in range(1, len(held)) if held[j - 1] and not held[j]]
    assert any(0 <= k - j <= 50 for j in released), (run["time"][k], [run["time"][j] for j in released])
    from rover_cosim.mechanisms.laws import trajectory_of

    omega_n = rover5_config(fmu_dir, "IntegralController (retuned)", "dynamic-odometry", "II", 6.0, H)[1]["omega_n"]
    model = ov.count_loop_prediction(P, omega_n, 0.7, T_S, WHEEL_BASE, COUNT, trajectory_of("II", _scale("II")), H, 6.0)
    assert i[k] > model["peak_A"] + benchmark_report.VOLTAGE_CURRENT_AGREE, (i[k], model["peak_A"])


def test_the_committed_count_loop_sentence_states_its_numbers(committed):
    """The report's V7 rows: the share on paths II and III against path I's within COUNT_LOOP_RATIO_AGREE (V6's fresh
    fractions: 3.8 times too high), the retuned peaks within VOLTAGE_PEAK_AGREE, the peak currents within
    VOLTAGE_CURRENT_AGREE but for the retuned gains' on the reversing paths; the sentence says so."""
    c = benchmark_report.rover5_findings(committed, "dynamic-odometry")["odometry_voltage"]["count_loop"]
    rows = {(r["controller"], r["path"]): r for r in c["rows"]}
    assert {(r["controller"], r["path"]) for r in c["ratios"]} == {("IntegralController", "II"),
                                                                   ("IntegralController", "III")}
    for r in c["ratios"]:
        assert r["ratio_agrees"] and r["normal_ratio"] > 3 * r["measured_ratio"], r
    for p in ("I", "II", "III"):
        r = rows[("IntegralController (retuned)", p)]
        assert r["peak_agrees"] and r["measured_V"] < P["V_bat"], r
        assert rows[("IntegralController", p)]["current_agrees"], p
    assert {(r["controller"], r["path"]) for r in c["currents_released"]} == {
        ("IntegralController (retuned)", "II"), ("IntegralController (retuned)", "III")}
    assert not c["currents_disagree"]
    text = _section((COMMITTED / benchmark.REPORT_NAME).read_text(), "dynamic-odometry")
    assert "The fractions are not fresh draws, though (eq. V7, `count_loop_run`" in text
    r = c["ratios"][0]
    assert f"{r['predicted_ratio']:.3f} on path {r['path']} against {r['measured_ratio']:.3f} measured" in text
    assert f"within {c['within_ratio'] * 100:.0f} %; the shares themselves it puts low" in text
    r = rows[("IntegralController (retuned)", "II")]
    assert f"{r['predicted_V']:.2f} V against {r['measured_V']:.2f} V (Integral (retuned), path II" in text
    assert "which comes just after a held track breaks free" in text
