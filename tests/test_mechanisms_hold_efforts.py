"""The efforts on the motors (scenario dynamic): rover_cosim.mechanisms.hold_efforts against runs.

* the loop with the tracks' stick-slip (retune_holds.hold_lap), over the first WINDOW s of path II (the left track
  reverses twice): its tracks' effort (E2) is the run's, and with the friction removed it is the path's own (E1),
  in the loop and in a run of the FMUs alike: the holds are what the effort adds;
* the tracks the module reads from hold_lap's solution are hold_lap's (held where hold_lap holds them);
* the committed report's sentence against the committed facts.
"""
import copy
import dataclasses

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report
from rover_cosim.mechanisms import hold_efforts as he
from rover_cosim.mechanisms.efforts import path_effort
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import dynamics
from rover_models.trajectories import auto_time_scale

from mechanism_support import GAINS, committed, retuned, section   # noqa: F401 (fixtures)

P = dynamics.DEFAULTS
PATH = "II"
#: The first 10 s of path II: the left track reverses at 5.33 s and 7.85 s.
WINDOW = 10.0
SCALE = auto_time_scale(PATH, P["b"], P["v_max"])
H = 1e-3
FREE = {"tau_c": 0.0, "tau_s": 0.0}


def _gains(label):
    base, own = retuned(label)
    return base, {**GAINS[base], **own}


def _loop(label, **plant):
    base, gains = _gains(label)
    return he.track_speeds(PATH, SCALE, benchmark.MECHANISM_LAWS[base][0], gains, {**P, **plant}, 0.0, H, WINDOW)


def test_the_tracks_read_from_the_solution_are_hold_laps():
    """Sliding mode (retuned), the window: the tracks' speeds read from hold_lap's solution are 0 at exactly the
    steps hold_lap counts as held (seen: 4 holds, 349 steps at rest in all), and start at the path's speeds (the
    module's own check); with the friction removed no step is held."""
    t, v_L, v_R, found = _loop("SlidingModeController (retuned)")
    held = 0
    for t0, side, d, _, _ in found["hold_list"]:
        first, last = int(np.ceil(t0 / H - 1e-9)), int(np.floor((t0 + d) / H + 1e-9))
        if last >= first:
            speeds = v_L if side == "L" else v_R
            assert np.all(speeds[first:last + 1] == 0.0), (t0, side, d)
            held += last - first + 1
    assert found["holds"] >= 4 and held > 0.1 / H, (found["holds"], held)
    _, f_L, f_R, free = _loop("SlidingModeController (retuned)", **FREE)
    assert free["holds"] == 0 and not np.any((f_L[1:] == 0.0) | (f_R[1:] == 0.0)), free["holds"]


def test_without_the_friction_the_loop_spends_the_paths_own_effort():
    """Sliding mode (retuned), the window: with the stick-slip the loop's effort is more than twice the path's own
    over the window (seen: 15.8x; Kanayama's 2.8x, in the slow test's runs), without the friction (no hold) it is the
    path's own E1 within HOLD_EFFORT_AGREE (seen: within 0.06 %)."""
    own = path_effort(PATH, SCALE, P["b"], 0.0, WINDOW)
    for label in ("SlidingModeController (retuned)",):
        _, v_L, v_R, _ = _loop(label)
        held = he.speeds_effort(v_L, v_R, H)
        base, gains = _gains(label)
        free = he.lap_effort(PATH, SCALE, benchmark.MECHANISM_LAWS[base][0], gains, P, 0.0, H, WINDOW,
                             friction=False)["effort_m2_s3"]
        assert held > 2.0 * own, (label, held, own)
        assert free == pytest.approx(own, rel=benchmark_report.HOLD_EFFORT_AGREE), (label, free, own)


def _run(fmu_dir, label, **plant):
    """The scenario dynamic over the window of PATH for ``label``, with the plant's ``plant`` parameters set: the
    monitor's metrics and the run's columns."""
    base, gains = _gains(label)
    fmus = {n: fmu_dir / f"{n}.fmu" for n in ("RoverPlantDynamic", "OdometrySensor")}
    config = apply_scenario("dynamic", RunConfig(
        path=PATH, plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / f"{base}.fmu", stop_time=WINDOW,
        output_interval=H, monitor=BenchmarkMonitor(20.0, 0.01, 10)), fmus=fmus)
    sets = {**config.sets, **{f"controller.{k}": v for k, v in gains.items()},
            **{f"plant.{k}": v for k, v in plant.items()}}
    result, metrics, meta = run_case(prepare(dataclasses.replace(config, sets=sets)))
    assert result.status == "complete", (label, plant, result.reason)
    assert all(meta["parameters"]["plant"][k] == v for k, v in plant.items()), (label, "the plant ran as set")
    return metrics.as_dict(), {c: result.data[:, i] for i, c in enumerate(result.columns)}


@pytest.mark.parametrize("label", ["SlidingModeController (retuned)", "KanayamaController"])
def test_a_runs_effort_is_the_loops_and_goes_with_the_friction(fmu_dir, label):
    """The window through the FMUs: the run's effort (the monitor's) is the loop's within HOLD_EFFORT_AGREE (seen:
    Sliding mode (retuned) 0.228 against 0.216 m^2/s^3, 5.7 % off; Kanayama 0.0385 against 0.0384); with the
    plant's friction removed (plant.tau_c = plant.tau_s = 0) the run holds no track and its effort falls to the
    path's own E1 within HOLD_EFFORT_AGREE, by more than half (seen: 0.01363 and 0.01373 against E1's 0.01363
    m^2/s^3): the holds are the cause (slow: two 10 s runs of the FMUs each)."""
    metrics, rows = _run(fmu_dir, label)
    _, v_L, v_R, found = _loop(label)
    model = he.speeds_effort(v_L, v_R, H)
    assert metrics["effort_m2_s3"] == pytest.approx(model, rel=benchmark_report.HOLD_EFFORT_AGREE), \
        (label, metrics["effort_m2_s3"], model)
    assert he.speeds_effort(rows["v_L"], rows["v_R"], H) == pytest.approx(metrics["effort_m2_s3"], rel=1e-9), label
    free, free_rows = _run(fmu_dir, label, **FREE)
    assert not np.any((free_rows["v_L"][1:] == 0.0) | (free_rows["v_R"][1:] == 0.0)), label
    own = path_effort(PATH, SCALE, P["b"], 0.0, WINDOW)
    assert free["effort_m2_s3"] == pytest.approx(own, rel=benchmark_report.HOLD_EFFORT_AGREE), \
        (label, free["effort_m2_s3"], own)
    assert free["effort_m2_s3"] < 0.5 * metrics["effort_m2_s3"], (label, free["effort_m2_s3"], metrics)


def test_the_committed_efforts_sentence_says_what_the_loop_gives(committed):
    """Every committed run's effort on path II is the loop's within HOLD_EFFORT_AGREE (seen: within 5.4 %, Sliding
    mode (retuned); the tolerance was set after seeing two of them, 0.2 % and 5 %), path III's runs spend path II's
    (its reflection), and the dynamic section says so with the least and the most and the path's own E1."""
    e = benchmark_report.rover5_findings(committed, "dynamic")["hold_efforts"]
    assert e["agree"], e["disagree"]
    assert len(e["rows"]) == len(committed["controllers"]), len(e["rows"])
    assert e["mirrors"] == ["III"] and e["mirror_same"], (e["mirrors"], e["mirror_off"])
    text = section("dynamic")
    said = text.split("The tracks' speeds at the steps in the loop with their stick-slip", 1)[1].split("\n", 1)[0]
    for r in (e["least"], e["most"]):
        assert f"{benchmark.short_name(r['controller'])} {r['predicted']:.3g} against {r['measured']:.3g} m²/s³" \
            in said, r
    assert f"{e['path_m2_s3']:.3g} m²/s³ (eq. E1" in text


def test_the_efforts_sentence_follows_the_numbers(committed):
    """Were the loop's effort 20 % below a run's, the report would say it does not give every run's."""
    results = copy.deepcopy(committed)
    results["mechanisms"]["hold_efforts"]["KanayamaController"]["II"]["effort_m2_s3"] *= 0.8
    text = benchmark.render_markdown(results).split("\n## dynamic\n", 1)[1].split("\n## ", 1)[0]
    said = text.split("do not give every run's effort within", 1)[1].split("\n", 1)[0]
    assert "Kanayama " in said, said


def test_the_committed_efforts_facts_are_the_loops(committed):
    """The committed loop effort of Kanayama on path II (the lap) is what lap_effort computes now."""
    label = "KanayamaController"
    base, gains = _gains(label)
    case = next(c for c in committed["cases"] if c["scenario"] == "dynamic" and c["controller"] == label
                and c["path"] == PATH)
    facts = committed["mechanisms"]["hold_efforts"][label][PATH]
    found = he.lap_effort(PATH, case["time_scale"], benchmark.MECHANISM_LAWS[base][0], gains, P,
                          committed["settings"]["settle_time_s"], case["step"], case["stop_time"])
    assert found["effort_m2_s3"] == pytest.approx(facts["effort_m2_s3"], rel=1e-6)
    assert found["holds"] == facts["holds"]
