"""The motors' peak currents in the scenario dynamic (rover_cosim.mechanisms.currents).

* (C1), (C2) from the datasheet: the running and breakaway currents are I_stall tau/T_stall = 1.000 A;
* against a run of the built FMUs with gains the benchmark never ran (Kanayama, every pole twice as fast, path
  II through its first two reversals): (C3)-(C4) from the run's own command at its first breakaway and its rate
  there give the run's peak current after it within 1 %, its excess over the breakaway current within 10 %, some
  20 ms after it; and loop_peak predicts the run's peak within 1 % and its holds within 5 ms;
* the committed numbers: on path I, where no track is held, every run's peak is (C1); on paths II and III each is
  the loop's (``loop_peak``: the law, both tracks and the holds solved together) within 1 %, its longest hold
  within 5 ms, and at or above (C4) with the ramp (C5) of its own longest hold; the sentence states it;
"""
import copy
import dataclasses

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report
from rover_cosim.mechanisms import currents
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.rover5 import stick_time
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import dynamics, kanayama
from rover_models.trajectories import auto_time_scale

from mechanism_support import COMMITTED, committed   # noqa: F401 (fixtures)

P = dynamics.DEFAULTS


def _section(text=None):
    text = (COMMITTED / benchmark.REPORT_NAME).read_text() if text is None else text
    return text.split("\n## dynamic\n", 1)[1].split("\n## ", 1)[0]


def test_the_running_and_breakaway_currents_are_the_datasheets():
    """c_v = 0: the friction current is the same at every speed, I_stall tau_c / T_stall; breakaway at tau_s."""
    assert P["c_v"] == 0.0
    expected = dynamics.I_STALL * P["tau_c"] / dynamics.T_STALL
    for speed in (0.01, 0.25, dynamics.V_TOP):
        assert currents.running_current(P, speed) == pytest.approx(expected, rel=1e-12), speed
    assert currents.breakaway_current(P) == pytest.approx(dynamics.I_STALL * P["tau_s"] / dynamics.T_STALL, rel=1e-12)
    assert expected == pytest.approx(1.0, rel=1e-12)


def test_the_ramp_of_a_hold_is_r2_inverted():
    """(C5) is R2 solved for the rate: stick_time(hold_ramp(tau)) = tau."""
    for hold in (0.16, 0.38, 0.49):
        assert stick_time(P, currents.hold_ramp(P, hold)) == pytest.approx(hold, rel=1e-9), hold


#: Kanayama with every pole twice as fast (rover_cosim.rover5.retuned_gains' rule at alpha = 2, not the retuned
#: variant's 4.07): gains the committed benchmark never ran, so the loop's prediction is checked on a new run.
ALPHA = 2.0
KANAYAMA_2 = {"K_x": kanayama.K_X * ALPHA, "K_y": kanayama.K_Y * ALPHA ** 2, "K_theta": kanayama.K_THETA * ALPHA}
S_II = auto_time_scale("II", P["b"], P["v_max"])


@pytest.fixture(scope="module")
def faster_run(fmu_dir):
    """The run, over path II through its first two reversals and a second beyond (loop_peak's window): its rows."""
    stop = currents.loop_peak("II", S_II, "kanayama", KANAYAMA_2, P)["stop_s"]
    fmus = {n: fmu_dir / f"{n}.fmu" for n in ("RoverPlantDynamic", "OdometrySensor")}
    config = apply_scenario("dynamic", RunConfig(
        path="II", plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / "KanayamaController.fmu", stop_time=stop,
        output_interval=0.001, monitor=BenchmarkMonitor(20.0, 0.01, 10)), fmus=fmus)
    config = dataclasses.replace(config, sets={**config.sets, **{f"controller.{k}": v for k, v in KANAYAMA_2.items()}})
    result, _, _ = run_case(prepare(config))
    c, d = result.columns, result.data
    return {k: d[:, c.index(k)] for k in ("time", "v_L", "v_L_cmd", "i_L", "i_R")}


def _holds(t, v):
    """(start index, end index) of each run of samples at which the track is held (its speed output exactly 0)."""
    held = np.nonzero(v == 0.0)[0]
    if not held.size:
        return []
    breaks = np.nonzero(np.diff(held) > 1)[0]
    return list(zip(held[np.r_[0, breaks + 1]], held[np.r_[breaks, held.size - 1]]))


def test_the_breakaway_peak_is_the_runs(faster_run):
    """The first hold of the left track (5.3 s): (C3)-(C4) from the run's command at the breakaway, v_b, and its
    rate there (over the last 5 ms of the hold) predict the run's peak current after it within 1 % (seen 1.0993 A
    against 1.0945 A; its excess over the breakaway current within 10 %, seen 5 %), some 20 ms after the breakaway
    (seen 21 ms against 23 ms)."""
    t, v, cmd, i = faster_run["time"], faster_run["v_L"], faster_run["v_L_cmd"], faster_run["i_L"]
    (first, j), *_ = _holds(t, v)
    v_b, a = -cmd[j], -(cmd[j] - cmd[j - 5]) / (t[j] - t[j - 5])
    predicted, after = currents.breakaway_peak(P, v_b, a)
    window = (t > t[j]) & (t < t[j] + 0.2)
    k = int(np.argmax(np.abs(i) * window))
    measured, i_b = abs(i[k]), currents.breakaway_current(P)
    assert measured == pytest.approx(predicted, rel=0.01), ("Kanayama x2, path II", measured, predicted)
    assert measured - i_b == pytest.approx(predicted - i_b, rel=0.1), ("the excess over i_b", measured, predicted)
    assert t[k] - t[j] == pytest.approx(after, abs=0.005), ("when", t[k] - t[j], after)
    # the ramp of the run's own hold (C5) is below: the loop's command speeds up through the hold
    assert currents.peak_after_hold(P, (j - first + 1) * 0.001) < measured


def test_the_loop_predicts_a_new_runs_peak_and_holds(faster_run):
    """loop_peak for gains the benchmark never ran: the run's peak current within LOOP_CURRENT_AGREE, each hold's
    length within HOLD_AGREE_S, as many holds (seen 1.0952 A against 1.0966 A; holds 0.345 s and 0.340 s in both)."""
    loop = currents.loop_peak("II", S_II, "kanayama", KANAYAMA_2, P)
    measured = max(np.abs(faster_run["i_L"]).max(), np.abs(faster_run["i_R"]).max())
    assert measured == pytest.approx(loop["peak_A"], rel=benchmark_report.LOOP_CURRENT_AGREE), \
        ("Kanayama x2, path II", measured, loop["peak_A"])
    holds = [(b - a + 1) * 0.001 for a, b in _holds(faster_run["time"], faster_run["v_L"])]
    assert len(holds) == len(loop["holds_s"]) == 2, (holds, loop["holds_s"])
    for seen, predicted in zip(holds, loop["holds_s"]):
        assert seen == pytest.approx(predicted, abs=benchmark_report.HOLD_AGREE_S), (holds, loop["holds_s"])


def test_the_committed_peaks_are_the_models(committed):
    """Path I (no hold): every run's peak is (C1). Paths II and III: every run's peak within LOOP_CURRENT_AGREE of
    the loop's (seen 0.68 %, sliding mode retuned), its longest hold within HOLD_AGREE_S (seen 1.5 ms), its holds a
    lap twice the loop's over the first half (4; 8 for sliding mode retuned), and above the peak at the path's own
    rate and (C4) with the ramp of its own hold (C5, a lower bound)."""
    f = committed["mechanisms"]["currents"]
    assert f["running_A"] == pytest.approx(1.0, rel=1e-12)
    cases = benchmark.cases_for(committed, "dynamic")
    assert len(cases) == 24
    for case in cases:
        m, name = case["motors"], (case["controller"], case["path"])
        if not m["holds"]:
            assert case["path"] == "I" and m["max_current_A"] == pytest.approx(f["running_A"], rel=1e-9), name
            continue
        loop = f["loop"][case["controller"]][case["path"]]
        assert m["max_current_A"] == pytest.approx(loop["peak_A"], rel=benchmark_report.LOOP_CURRENT_AGREE), name
        assert m["longest_hold_s"] == pytest.approx(max(loop["holds_s"]), abs=benchmark_report.HOLD_AGREE_S), name
        assert m["holds"] == 2 * len(loop["holds_s"]), name
        assert m["max_current_A"] > f["paths"][case["path"]]["at_path_rate_A"], name
        assert currents.peak_after_hold(f["plant"], m["longest_hold_s"]) <= m["max_current_A"], name


def test_the_committed_sentence_states_it(committed):
    text = _section()
    assert "The peak current, 1.00 A on path I for every run, is the current that carries the tracks' friction" in text
    assert "τ_c/(η N k_m) = 1.000 A at any speed" in text
    assert "that would be 1.063 A for every controller, below every run" in text
    assert "predicts each controller's peak within 1 % and its longest hold within 5 ms" in text
    assert "Kanayama 1.086 A against 1.087 A (held up to 0.379 s against 0.380 s)" in text
    assert "Sliding mode (retuned) 1.248 A against 1.256 A (held up to 0.161 s against 0.162 s)" in text
    assert "and the holds a lap: 4 (Sliding mode (retuned)'s 8: the freed track comes to rest once more" in text


def test_the_sentence_follows_the_numbers(committed):
    results = copy.deepcopy(committed)
    for case in benchmark.cases_for(results, "dynamic", "KanayamaController"):
        if case["motors"]["holds"]:
            case["motors"]["max_current_A"] = 1.2
    text = _section(benchmark.render_markdown(results))
    assert "does not predict the peaks within 1 % and the longest holds within 5 ms" in text
    assert "predicts each controller's peak within" not in text
