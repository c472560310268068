"""The motors' peak currents in the scenario dynamic (rover_cosim.mechanisms.currents).

* (C1), (C2) from the datasheet: the running and breakaway currents are I_stall tau/T_stall = 1.000 A;
* (C3)-(C4) against a run of the built FMUs: Kanayama on path II, the first hold (the left track, 5.3 s):
  from the run's own command at its breakaway and its rate there, the model's peak current is the run's within
  1 % (seen 0.2 %), its excess over the breakaway current within 10 % (seen 3 %), some 20 ms after it;
* the committed numbers: on path I, where no track is held, every run's peak is (C1); on paths II and III each is
  at or above (C4) with the ramp (C5) of its own longest hold, and the sentence states it.
"""
import copy

import numpy as np
import pytest

from rover_cosim import benchmark
from rover_cosim.mechanisms import currents
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.rover5 import stick_time
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import dynamics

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


def test_the_breakaway_peak_is_the_runs(fmu_dir):
    """Kanayama, path II, the first 6.5 s (one hold of the left track): (C3)-(C4) from the run's command at the
    breakaway, v_b, and its rate there (over the last 5 ms of the hold) predict the run's peak current."""
    fmus = {n: fmu_dir / f"{n}.fmu" for n in ("RoverPlantDynamic", "OdometrySensor")}
    config = apply_scenario("dynamic", RunConfig(
        path="II", plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / "KanayamaController.fmu", stop_time=6.5,
        output_interval=0.001, monitor=BenchmarkMonitor(20.0, 0.01, 10)), fmus=fmus)
    result, _, _ = run_case(prepare(config))
    c, d = result.columns, result.data
    t, v, cmd, i = (d[:, c.index(k)] for k in ("time", "v_L", "v_L_cmd", "i_L"))
    held = np.nonzero(v == 0.0)[0]
    assert held.size and np.all(np.diff(held) == 1), "one hold of the left track in the first 6.5 s"
    j = held[-1]                                      # the last held sample: the breakaway
    v_b, a = -cmd[j], -(cmd[j] - cmd[j - 5]) / (t[j] - t[j - 5])
    predicted, after = currents.breakaway_peak(P, v_b, a)
    k = int(np.argmax(np.abs(i)))
    measured = abs(i[k])
    i_b = currents.breakaway_current(P)
    assert measured == pytest.approx(predicted, rel=0.01), ("Kanayama, path II", measured, predicted)
    assert measured - i_b == pytest.approx(predicted - i_b, rel=0.1), ("the excess over i_b", measured, predicted)
    assert t[k] - t[j] == pytest.approx(after, abs=0.005), ("when", t[k] - t[j], after)
    # the ramp of the run's own hold (C5) is below: the loop's command speeds up through the hold
    assert currents.peak_after_hold(P, (held.size) * 0.001) < measured


def test_the_committed_peaks_are_the_models(committed):
    f = committed["mechanisms"]["currents"]
    assert f["running_A"] == pytest.approx(1.0, rel=1e-12)
    for case in benchmark.cases_for(committed, "dynamic"):
        m = case["motors"]
        if not m["holds"]:
            assert m["max_current_A"] == pytest.approx(f["running_A"], rel=1e-9), case["controller"]
            continue
        bound = currents.peak_after_hold(f["plant"], m["longest_hold_s"])
        assert bound <= m["max_current_A"] * (1 + 1e-3), (case["controller"], case["path"])
        assert m["max_current_A"] == pytest.approx(bound, rel=0.07), (case["controller"], case["path"])  # seen 6.2 %
        assert m["max_current_A"] > f["paths"][case["path"]]["at_path_rate_A"], (case["controller"], case["path"])


def test_the_committed_sentence_states_it(committed):
    text = _section()
    assert "The peak current, 1.00 A on path I for every run, is the current that carries the tracks' friction" in text
    assert "τ_c/(η N k_m) = 1.000 A at any speed" in text
    assert "that peak would be 1.063 A for every controller, below every run" in text
    assert "Kanayama 1.080 A (held 0.380 s) against 1.087 A" in text
    assert "every run is at or above it" in text
    assert "within 5 % of it for all but Sliding mode (retuned) (6.2 % above)" in text


def test_the_sentence_follows_the_numbers(committed):
    results = copy.deepcopy(committed)
    for case in benchmark.cases_for(results, "dynamic", "KanayamaController"):
        if case["motors"]["holds"]:
            case["motors"]["max_current_A"] = 1.01
    text = _section(benchmark.render_markdown(results))
    assert "not every run is above it, so the bound does not hold" in text
    assert "every run is at or above it" not in text
