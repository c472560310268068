"""The holds where a track reverses with the Rover 5's odometry: rover_cosim.mechanisms.odometry_holds against runs.

The loop of one reversal, closed and solved without FMUs (the plant's DriveModel, the odometry's counts and
sample-and-hold, the law's own step), against a run of the built FMUs around the first reversal of path II
(5.33 s: the first 6 s of the lap); with the odometry made exact in the model the extra holds go; the spacing of
the holds is the sample period; and the committed report's sentence against the committed numbers.
"""
import copy
import statistics

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report, rover5
from rover_cosim.mechanisms import odometry_holds as oh
from rover_cosim.scenario import prepare, run_case
from rover_models import dynamics, odometry

from mechanism_support import COMMITTED, committed, rover5_config   # noqa: F401 (fixtures)

H = 0.001
#: The first reversal of path II (the left track, 5.33 s) is over, its last hold ended, by this time (s).
FIRST_REVERSAL_DONE = 6.0


def _case(fmu_dir, label, path="II", stop_time=FIRST_REVERSAL_DONE):
    """The prepared case of ``label`` (a controller or its retuned variant) in dynamic-odometry."""
    base, _, config = rover5_config(fmu_dir, label, "dynamic-odometry", path, stop_time, H)
    return base, prepare(config)


def _window(case, base, fractions, **kw):
    plant, sensor = case.parameters["plant"], case.parameters["sensor"]
    p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
    t, side, _ = rover5.track_reversals(case.trajectory, plant["b"])[0]
    kw.setdefault("counts_per_rev", sensor["counts_per_rev"])
    kw.setdefault("T_s", sensor["T_s"])
    return oh.window_holds(p, case.trajectory, t, benchmark.MECHANISM_LAWS[base][0], case.parameters["controller"],
                           kw.pop("T_s"), case.config.step, kw.pop("counts_per_rev"), sensor["r"], sensor["b"],
                           fractions, side=side, **kw)


def _run_holds(case):
    """The run's holds of the left track: [(t of its first held step, steps held)]."""
    result, _, _ = run_case(case)
    assert result.status == "complete", result.reason
    r = {c: result.data[:, i] for i, c in enumerate(result.columns)}
    held = r["v_L"] == 0.0
    held[0] = False
    out = []
    for s in np.flatnonzero(held[1:] & ~held[:-1]) + 1:
        e = s
        while e < len(held) and held[e]:
            e += 1
        out.append((float(r["time"][s]), int(e - s)))
    return out


def test_the_loop_of_a_reversal_holds_the_track_as_the_run_does(fmu_dir):
    """PID, path II's first reversal (5.33 s), the first 6 s run through the FMUs: the run's holds (seen 4: three
    of 6-7 steps one sample period apart, then 341 steps from 5.361 s) against the model's at the 3 x 3 counts'
    fractions (seen 1 to 4, mean 2.3): the run's count within the model's range, and the last, long hold (R2's,
    shortened by the loop) starting within 25 ms of the model's mean start and as long within 10 %."""
    base, case = _case(fmu_dir, "PIDController")
    seen = _run_holds(case)
    grid = [(i / 3, j / 3) for i in range(3) for j in range(3)]
    model = [_window(case, base, f) for f in grid]
    counts = [len(m) for m in model]
    assert min(counts) <= len(seen) <= max(counts), (seen, counts)
    last_start = statistics.mean(m[-1][0] for m in model)
    last_length = statistics.mean(m[-1][1] for m in model)
    assert seen[-1][0] == pytest.approx(last_start, abs=0.025), (seen[-1], last_start)
    assert seen[-1][1] == pytest.approx(last_length, rel=0.10), (seen[-1], last_length)


def test_with_the_odometry_exact_the_loop_holds_the_track_once(fmu_dir):
    """PID (retuned), the model alone (no FMU run), at three counts' fractions (0, 1/3, 2/3 of a count on both
    tracks): with the odometry exact (counts 100 times finer, sampled every step) the reversal is one hold at
    each, as on the true pose; with the Rover 5's odometry more than three on average; with only the held pose
    (finer counts) more than one at each (seen 8, 9, 8), with only the counts (sampled every step) more than one on
    average (seen 6, 1, 9: where the counts' steps fall against the stop decides): both make holds of their own."""
    base, case = _case(fmu_dir, "PIDController (retuned)")
    cpr = benchmark_report.EXACT_COUNTS * case.parameters["sensor"]["counts_per_rev"]
    fractions = [(f, f) for f in (0.0, 1 / 3, 2 / 3)]
    assert [len(_window(case, base, f, counts_per_rev=cpr, sampled=False)) for f in fractions] == [1, 1, 1]
    full = [len(_window(case, base, f)) for f in fractions]
    assert statistics.mean(full) > 3, full
    held_pose = [len(_window(case, base, f, counts_per_rev=cpr)) for f in fractions]
    counts = [len(_window(case, base, f, sampled=False)) for f in fractions]
    assert min(held_pose) > 1, held_pose
    assert statistics.mean(counts) > 1, counts


@pytest.mark.parametrize("label", ["PIDController (retuned)", "KanayamaController (retuned)"])
def test_with_only_the_held_pose_the_loop_makes_the_runs_holds(fmu_dir, label):
    """Path II's first reversal, counts 100 times finer in the run (6 s through the FMUs) and in the model: the
    held pose's holds do not depend on the counts' fractions (the model's the same at three) and are the run's
    within HOLDS_HELD_POSE_WITHIN (seen 7 against 7 for Kanayama (retuned))."""
    base, case = _case(fmu_dir, label)
    cpr = benchmark_report.EXACT_COUNTS * case.parameters["sensor"]["counts_per_rev"]
    model = [len(_window(case, base, (f, f), counts_per_rev=cpr)) for f in (0.0, 1 / 3, 2 / 3)]
    assert max(model) - min(model) <= 1, (label, model)
    case.config.sensor.update(counts_per_rev=cpr)
    seen = len(_run_holds(prepare(case.config)))
    assert seen == pytest.approx(statistics.mean(model), rel=benchmark_report.HOLDS_HELD_POSE_WITHIN), (label, model, seen)


def test_the_extra_holds_come_once_a_sample_period(fmu_dir):
    """Kanayama (retuned), the model: the holds before the last start one sample period apart, 10 ms, within
    2 ms (median of the spacings at three counts' fractions); the held pose's sample makes each."""
    base, case = _case(fmu_dir, "KanayamaController (retuned)")
    gaps = []
    for f in [(i / 3, i / 3) for i in range(3)]:
        starts = [t for t, _, _ in _window(case, base, f)]
        gaps += [b - a for a, b in zip(starts, starts[1:])]
    assert len(gaps) > 5, gaps
    assert statistics.median(gaps) == pytest.approx(odometry.SAMPLE_PERIOD, abs=0.002), sorted(gaps)


# -- the committed report ------------------------------------------------------------------------------------


def _section(text, scenario):
    return text.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]


def test_the_committed_facts_are_the_models(committed, fmu_dir):
    """The committed prediction for the sliding mode's first reversal on path II is what the model computes now."""
    base, case = _case(fmu_dir, "SlidingModeController")
    committed_ = committed["mechanisms"]["odometry_holds"]["SlidingModeController"]["II"]
    n = committed_["phases"]
    assert n == benchmark.HOLD_GRID
    got = [len(_window(case, base, (i / n, j / n))) for i in range(n) for j in range(n)]
    assert got == committed_["per_reversal"][0]


def test_the_committed_holds_sentence_says_what_the_loop_predicts(committed):
    f = benchmark_report.rover5_findings(committed, "dynamic-odometry")["odometry_motors"]["holds_loop"]
    assert len(f["rows"]) == len(committed["controllers"]), "every controller, the integral one too"
    for r in f["rows"]:
        case = benchmark.cases_for(committed, "dynamic-odometry", r["controller"], r["path"])[0]
        assert r["measured"] == case["motors"]["holds"], r
        assert r["within"] == (abs(r["measured"] - r["mean"]) <= benchmark_report.HOLDS_LOOP_SDS * r["sd"]), r
        assert r["least"] <= r["mean"] <= r["most"], r
    text = _section((COMMITTED / benchmark.REPORT_NAME).read_text(), "dynamic-odometry")
    said = text.split("Closed, the loop of each reversal", 1)[1].split("it predicts", 1)[1].split("; for", 1)[0]
    for r in f["agree"]:
        name = benchmark.short_name(r["controller"])
        row = (f"{r['mean']:.0f} ± {r['sd']:.0f} ({name}, measured {r['measured']})" if r["sd"] else
               f"{r['mean']:.0f} ({name}, measured {r['measured']}, at every fraction)")
        assert row in said, (r, row)
    if f["disagree"]:
        assert "does not explain" in text.split("Closed, the loop of each reversal", 1)[1].split("\n", 1)[0]


def test_the_holds_sentence_follows_the_numbers(committed):
    """A measured count moved far beyond the model's spread is said not to be explained."""
    results = copy.deepcopy(committed)
    for c in benchmark.cases_for(results, "dynamic-odometry", "SlidingModeController"):
        c["motors"]["holds"] = 40
    text = _section(benchmark.render_markdown(results), "dynamic-odometry")
    para = text.split("Closed, the loop of each reversal", 1)[1].split("\n", 1)[0]
    assert "(Sliding mode, measured 40" in para.split("it does not")[0].rsplit("; for", 1)[1], para
    assert "does not explain them" in para, "two now disagree"


# -- the loop from the lap's start (start_holds) ---------------------------------------------------------------


def _start(case, base, t_end=None, **kw):
    plant, sensor = case.parameters["plant"], case.parameters["sensor"]
    p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
    reversals = rover5.track_reversals(case.trajectory, plant["b"])
    return oh.start_holds(p, case.trajectory, reversals, benchmark.MECHANISM_LAWS[base][0],
                          case.parameters["controller"], sensor["T_s"], case.config.step, sensor["counts_per_rev"],
                          sensor["r"], sensor["b"], tuple(plant[k] for k in ("x0", "y0", "theta0", "v_L0", "v_R0")),
                          t_end=t_end, **kw)


def test_from_the_lap_start_the_loop_makes_the_runs_holds(fmu_dir):
    """Kanayama (retuned), path II's first reversal (the left track, 5.33 s), the first 6 s through the FMUs: the loop
    run from the lap's start holds the left track as often as the run (seen 14 and 14), where the window started on
    the reference 2 s before the crossing gives fewer at every one of the 3 x 3 counts' fractions (seen 1 to 10); with
    the odometry's pose set to the true pose 2 s before the crossing (its drift since the start removed) the same loop
    from the start gives fewer again (seen 5): the drift accumulated since the start makes the run's count."""
    base, case = _case(fmu_dir, "KanayamaController (retuned)")
    seen = _run_holds(case)
    _, every = _start(case, base, t_end=FIRST_REVERSAL_DONE)
    left = [x for x in every if x[2] == "L"]
    assert len(left) == len(seen), (seen, left)
    assert [t for t, _, _ in left] == pytest.approx([t for t, _ in seen], abs=1.5 * H), (seen, left)
    window = [len(_window(case, base, (i / 3, j / 3))) for i in range(3) for j in range(3)]
    assert max(window) < len(seen), (window, len(seen))
    t_cross = rover5.track_reversals(case.trajectory, case.parameters["plant"]["b"])[0][0]
    _, corrected = _start(case, base, t_end=FIRST_REVERSAL_DONE, true_pose_at=[t_cross - benchmark.HOLD_DRIFT_LEAD])
    assert 2 * len([x for x in corrected if x[2] == "L"]) <= len(seen), (corrected, len(seen))


def test_the_committed_from_start_facts_are_the_models(committed, fmu_dir):
    """The committed from-start count of Kanayama (retuned) on path II (the lap's loop from its start to the last
    reversal's end) is what start_holds computes now, with and without the drift."""
    base, case = _case(fmu_dir, "KanayamaController (retuned)")
    facts = committed["mechanisms"]["odometry_holds"]["KanayamaController (retuned)"]["II"]["from_start"]
    per, every = _start(case, base)
    assert (len(every), [len(x) for x in per]) == (facts["holds"], facts["per_reversal"])
    reversals = rover5.track_reversals(case.trajectory, case.parameters["plant"]["b"])
    _, corrected = _start(case, base, true_pose_at=[t - facts["drift_removed_lead_s"] for t, _, _ in reversals])
    assert len(corrected) == facts["drift_removed"]


def test_the_committed_from_start_sentence_says_what_the_loop_gives(committed):
    """Every controller's from-start count is the measured (seen: all 8 exactly, the integral controller's two since its
    command is the FMU's, eq. H2), Kanayama (retuned)'s 47 among them, and the report says so; its count with the
    drift removed is at most half of it and within the window model's 2 sd."""
    f = benchmark_report.rover5_findings(committed, "dynamic-odometry")["odometry_motors"]["holds_loop"]
    st = f["start"]
    assert len(st["rows"]) == len(committed["controllers"])
    assert not st["disagree"], st["disagree"]
    assert len(st["exact"]) == len(st["rows"]), [(r["controller"], r["from_start"], r["measured"]) for r in st["rows"]]
    kr = next(r for r in st["rows"] if r["controller"] == "KanayamaController (retuned)")
    assert kr["from_start"] == kr["measured"], kr
    assert [d["controller"] for d in st["drift"]] == ["KanayamaController (retuned)"], st["drift"]
    assert 2 * kr["drift_removed"] <= kr["from_start"], kr
    assert abs(kr["drift_removed"] - kr["mean"]) <= benchmark_report.HOLDS_LOOP_SDS * kr["sd"], kr
    text = _section((COMMITTED / benchmark.REPORT_NAME).read_text(), "dynamic-odometry")
    said = text.split("Run from the lap's start as the runs are", 1)[1].split("\n", 1)[0]
    for r in st["rows"]:
        assert f"{r['from_start']} ({benchmark.short_name(r['controller'])}, measured {r['measured']})" in said, r
    assert f"{kr['drift_removed']} for {benchmark.short_name(kr['controller'])} (against {kr['from_start']}" in said


# -- the integral controller's command: its states after its step (eq. H2 of odometry_holds.law_stepper) ------------


def _all_run_holds(case):
    """Every hold of the run, both tracks: [(t of its first held step, steps held, side)], by time."""
    result, _, _ = run_case(case)
    assert result.status == "complete", result.reason
    r = {c: result.data[:, i] for i, c in enumerate(result.columns)}
    out = []
    for side in "LR":
        held = r[f"v_{side}"] == 0.0
        held[0] = False
        for s in np.flatnonzero(held[1:] & ~held[:-1]) + 1:
            e = s
            while e < len(held) and held[e]:
                e += 1
            out.append((float(r["time"][s]), int(e - s), side))
    return sorted(out)


def _same_holds(seen, model):
    """Whether the model's holds are the run's: as many, each starting at the same step (within 1.5 h) on the same
    track and as many steps long."""
    model = sorted(model)
    return len(seen) == len(model) and all(
        abs(a[0] - b[0]) <= 1.5 * H and a[1:] == b[1:] for a, b in zip(seen, model))


@pytest.mark.parametrize("label", ["IntegralController", "IntegralController (retuned)"])
def test_the_integral_controllers_holds_are_the_runs_with_its_command_after_its_step(fmu_dir, label):
    """Path II's first reversal (the left track, 5.33 s), the first 6 s through the FMUs: the loop from the lap's start
    with the integral controller's command as its FMU hands it to the plant under Gauss-Seidel (its states after its
    step, z(t_k+1): eq. H2) holds the tracks as the run does, hold by hold (seen for Integral: 2 holds, from 5.239 s
    for 64 steps and 5.362 s for 265); with the states at t_k, a step behind (``lag=1``, the model before), it does
    not (seen 3 holds, from 5.062, 5.192, 5.321 s; Integral (retuned) 3 against the run's 2): that step is the
    difference."""
    base, case = _case(fmu_dir, label)
    seen = _all_run_holds(case)
    assert len(seen) >= 2, (label, seen)
    _, every = _start(case, base, t_end=FIRST_REVERSAL_DONE)
    assert _same_holds(seen, every), (label, seen, sorted(every))
    _, lagged = _start(case, base, t_end=FIRST_REVERSAL_DONE, lag=1)
    assert not _same_holds(seen, lagged), (label, seen, sorted(lagged))
    assert len(lagged) != len(seen), (label, seen, sorted(lagged))


def test_over_the_lap_the_integral_controllers_holds_are_the_runs(fmu_dir):
    """Integral, path II, the lap to 0.8 s past its last reversal through the FMUs (slow: 64 s): every one of the
    run's holds (seen 17) is the loop's from the lap's start, same track, same step, as many steps; a step behind
    (lag=1) the loop has 16."""
    base, case = _case(fmu_dir, "IntegralController")
    reversals = rover5.track_reversals(case.trajectory, case.parameters["plant"]["b"])
    t_end = round(max(t for t, _, _ in reversals) + oh.TAIL, 3)
    base, case = _case(fmu_dir, "IntegralController", stop_time=t_end)
    seen = _all_run_holds(case)
    _, every = _start(case, base, t_end=t_end)
    assert _same_holds(seen, every), (seen, sorted(every))
    _, lagged = _start(case, base, t_end=t_end, lag=1)
    assert len(lagged) != len(seen), (len(seen), len(lagged))


def test_the_committed_lagged_facts_are_the_models(committed, fmu_dir):
    """The committed from-start counts of Integral on path II, with its command as the FMU hands it and a step behind
    (lag=1), are what start_holds computes now."""
    base, case = _case(fmu_dir, "IntegralController")
    facts = committed["mechanisms"]["odometry_holds"]["IntegralController"]["II"]["from_start"]
    per, every = _start(case, base)
    assert (len(every), [len(x) for x in per]) == (facts["holds"], facts["per_reversal"])
    per, every = _start(case, base, lag=1)
    assert (len(every), [len(x) for x in per]) == (facts["lagged"], facts["lagged_per_reversal"])


def test_the_committed_sentence_says_what_the_integral_controllers_step_is_worth(committed):
    """Both integral controllers: the loop as the FMU steps them gives the measured count, a step behind it does not
    (seen 16 against 17, 8 against 7), and the report's sentence says so with those numbers."""
    st = benchmark_report.rover5_findings(committed, "dynamic-odometry")["odometry_motors"]["holds_loop"]["start"]
    names = {r["controller"] for r in st["lagged"]}
    assert names == {"IntegralController", "IntegralController (retuned)"}, names
    for r in st["lagged"]:
        assert r["from_start"] == r["measured"] != r["lagged"], r
    assert st["lag_parts"]
    text = _section((COMMITTED / benchmark.REPORT_NAME).read_text(), "dynamic-odometry")
    said = text.split("For the integral controller the loop steps the plant", 1)[1].split("\n", 1)[0]
    for r in st["lagged"]:
        assert f"{r['lagged']} ({benchmark.short_name(r['controller'])}, measured {r['measured']})" in said, r
    assert "that step is what parted the model from the runs" in said


def test_the_lagged_sentence_follows_the_numbers(committed):
    """Were a step behind to give the measured count too, the report would not say the step parted them."""
    results = copy.deepcopy(committed)
    facts = results["mechanisms"]["odometry_holds"]
    for label in ("IntegralController", "IntegralController (retuned)"):
        for f in facts[label].values():
            f["from_start"]["lagged"] = f["from_start"]["holds"]
    text = _section(benchmark.render_markdown(results), "dynamic-odometry")
    said = text.split("For the integral controller the loop steps the plant", 1)[1].split("\n", 1)[0]
    assert "parted" not in said, said


def test_the_lag_is_the_integral_laws_only():
    """lag=1 names the integral controller's states before its step; for a law with direct feed-through it has no
    meaning and is refused, naming the law."""
    with pytest.raises(ValueError, match="'kanayama'"):
        oh.law_stepper("kanayama", {"b": 0.2, "v_max": 0.3}, lag=1)


# -- the longest hold of the lap (odometry_holds.longest_hold) ---------------------------------------------------


def test_the_longest_hold_is_the_lists_longest_and_where_it_is():
    """longest_hold names the longest of a lap's holds (the first of equals), in steps times h, the reversal whose
    window holds it and each reversal's longest; a lap without holds has none."""
    per = [[(5.1, 3, "L"), (5.3, 170, "L")], [(7.9, 170, "L")], []]
    every = [(5.1, 3, "L"), (5.3, 170, "L"), (7.9, 170, "L")]
    found = oh.longest_hold(per, every, H)
    assert found == {"longest_s": pytest.approx(0.170), "t_s": 5.3, "side": "L", "reversal": 0,
                     "per_reversal_s": [pytest.approx(0.170), pytest.approx(0.170), 0.0]}, found
    assert oh.longest_hold([[]], [], H)["longest_s"] == 0.0


def test_the_committed_longest_holds_are_the_models(committed, fmu_dir):
    """The committed from-start longest holds of PID (retuned) on paths II and III (0.220 s and 0.177 s in the runs)
    are what start_holds and longest_hold compute now, reversal by reversal (slow: two laps of the loop)."""
    label = "PIDController (retuned)"
    for path in ("II", "III"):
        base, case = _case(fmu_dir, label, path, stop_time=None)
        facts = committed["mechanisms"]["longest_holds"][label][path]
        found = oh.longest_hold(*_start(case, base), H)
        assert found["longest_s"] == pytest.approx(facts["longest_s"], abs=1e-12), (path, found, facts)
        assert found["per_reversal_s"] == pytest.approx(facts["per_reversal_s"], abs=1e-12), (path, found, facts)
        assert (found["reversal"], found["side"]) == (facts["reversal"], facts["side"]), (path, found, facts)


def test_a_start_moved_far_less_than_a_micrometre_changes_the_late_holds(fmu_dir):
    """PID (retuned), path II, the loop from the start with the start pose's x moved by 1e-12 m (a thousand times
    the rounding of x0 = 2 m, far below anything a run resolves): the lap's holds change (seen: 44 to 31, the
    longest 0.220 s to 0.246 s): why the mirror paths II and III, equal but for rounding, part at their late
    reversals (slow: two laps of the loop)."""
    base, case = _case(fmu_dir, "PIDController (retuned)", stop_time=None)
    _, every = _start(case, base)
    plant, sensor = case.parameters["plant"], case.parameters["sensor"]
    p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
    start = tuple(plant[k] for k in ("x0", "y0", "theta0", "v_L0", "v_R0"))
    _, moved = oh.start_holds(p, case.trajectory, rover5.track_reversals(case.trajectory, plant["b"]),
                              benchmark.MECHANISM_LAWS[base][0], case.parameters["controller"], sensor["T_s"],
                              case.config.step, sensor["counts_per_rev"], sensor["r"], sensor["b"],
                              (start[0] + 1e-12,) + start[1:])
    assert sorted(moved) != sorted(every), len(every)
    assert len(moved) != len(every), (len(moved), len(every))


def test_the_committed_longest_holds_sentence_says_what_the_loop_gives(committed):
    """Every committed run's longest hold with the odometry is the loop's from the start within LONGEST_HOLD_TOL_S
    (seen: to the step in all 16); PID (retuned)'s, 0.220 s on path II and 0.177 s on path III, are the only ones
    that differ between the mirror paths, in the runs and in the model, and the report names the reversal and the
    track of each."""
    lh = benchmark_report.rover5_findings(committed, "dynamic-odometry")["longest_holds"]
    assert lh["agree"] and len(lh["rows"]) == 2 * len(committed["controllers"]), lh["disagree"]
    assert [m["controller"] for m in lh["mirrors"]] == ["PIDController (retuned)"], lh["mirrors"]
    (m,) = lh["mirrors"]
    assert {r["path"]: r["measured_s"] for r in m["rows"]} == pytest.approx({"II": 0.220, "III": 0.177}), m
    text = _section((COMMITTED / benchmark.REPORT_NAME).read_text(), "dynamic-odometry")
    said = text.split("The same loop from the start gives each run's longest hold", 1)[1].split("\n", 1)[0]
    nth = ("first", "second", "third", "fourth")
    for r in m["rows"]:
        side = "left" if r["side"] == "L" else "right"
        assert f"on path {r['path']} the {side} track's at the {nth[r['reversal'] - 1]} reversal " \
               f"({r['predicted_s']:.3f} s" in said, r
    assert f"{lh['shortest']['predicted_s']:.3f} s for {benchmark.short_name(lh['shortest']['controller'])}" in said


def test_the_longest_holds_sentence_follows_the_numbers(committed):
    """Were the loop's longest hold 5 ms off a run's, the report would say it does not give every run's."""
    results = copy.deepcopy(committed)
    f = results["mechanisms"]["longest_holds"]["KanayamaController"]["II"]
    f["longest_s"] += 0.005
    text = _section(benchmark.render_markdown(results), "dynamic-odometry")
    said = text.split("The same loop from the start does not give every run's longest hold", 1)[1].split("\n", 1)[0]
    assert "(Kanayama, path II)" in said, said
