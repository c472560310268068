"""Scenario offset, the start (rover_cosim.mechanisms.offset_start): the wheel limit is what keeps the clipping laws
outside the wide tube for seconds.

Runs of the built FMUs from the offset start on path I with the wheel limit
out of reach (v_max above every command the unclipped laws ask for, the
benchmark's time scale kept) come within 5 cm when the laws' continuous error
equations, unclipped, say; with the limit they take several times as long.
Into the 1 cm tube too, and the integral controller (its limit out of reach at
5 m/s) as its exp(-k_p t) decay says: unclipped the order is not the one run.
As run, the laws' continuous loops with the wheels clipped give every run's time into the tube, and the PID
without integral action (Ki_x = Ki_y = 0) enters on path II when its loop says, three times sooner.
Then the committed report's sentence against the committed numbers.
"""

import pytest

from rover_cosim import benchmark, benchmark_report
from rover_cosim.mechanisms.offset import decay_time
from rover_cosim.mechanisms.offset_start import clipped_tube_times, offset_errors, tube_times, wide_tube_time
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import auto_time_scale

from mechanism_support import COMMITTED, LAWS, committed, fmus   # noqa: F401 (fixtures)

SCALE = auto_time_scale("I", WHEEL_BASE, V_MAX)
WIDE = 0.05
#: The wheel limit out of reach: above the largest command any unclipped law asks for from the start (1.30 m/s).
OUT_OF_REACH = 2.0
#: The integral controller's start asks for more (4.82 m/s: its inner loops turn the heading at once); at 2 m/s it is
#: still at the limit on 0.34 % of the steps and enters the 1 cm tube at 2.49 s, 8 % after its decay.
INTEGRAL_OUT_OF_REACH = 5.0
TUBE = 0.01


def _run(fmus, controller, **kw):
    config = apply_scenario("offset", RunConfig(path="I", plant=fmus["RoverPlant"], controller=fmus[controller],
                                                time_scale=SCALE, output_interval=1.0,
                                                monitor=BenchmarkMonitor(settle_time=20.0, tube=0.01, bins=300), **kw))
    _, metrics, _ = run_case(prepare(config))
    return metrics.as_dict()


def _section(scenario):
    text = (COMMITTED / benchmark.REPORT_NAME).read_text()
    return text.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]


def test_the_offset_start_errors_are_the_runs(fmus):
    """The start 0.1 m to the left, heading 0.3 rad further left, in the robot frame: as the FMU sees it at t0."""
    config = apply_scenario("offset", RunConfig(path="I", plant=fmus["RoverPlant"],
                                                controller=fmus["KanayamaController"], stop_time=0.002,
                                                output_interval=0.001))
    result, _, _ = run_case(prepare(config))
    first = [result[k][0] for k in ("e_x", "e_y", "e_theta")]
    assert first == pytest.approx(offset_errors(0.1, 0.3), abs=1e-12)


@pytest.mark.parametrize("controller", sorted(LAWS))
def test_with_the_limit_out_of_reach_the_clipping_laws_come_within_5_cm_when_their_laws_say(fmus, controller):
    """Path I, the first 5 s: v_max = 2 m/s in plant and controller, nothing at the limit, and the time into 5 cm is
    the unclipped law's within 2 % (seen 0.0 / 0.0 / 0.1 %); with the limit (the offset scenario as benchmarked)
    the run takes at least twice as long (seen 4.0x, 4.9x, 5.9x)."""
    law, gains = LAWS[controller]
    predicted, peak = wide_tube_time("I", SCALE, law, gains, WHEEL_BASE, 0.1, 0.3, WIDE, stop_time=5.0)
    assert peak < OUT_OF_REACH, (controller, peak)
    free = _run(fmus, controller, stop_time=5.0, sets={"plant.v_max": OUT_OF_REACH, "controller.v_max": OUT_OF_REACH})
    assert free["saturated_fraction"] == 0.0, controller
    assert free["wide_tube_time_s"] == pytest.approx(predicted, rel=0.02), (controller, free["wide_tube_time_s"])
    limited = _run(fmus, controller, stop_time=8.0)
    assert limited["saturated_fraction"] > 0 and limited["wide_tube_time_s"] > 2 * predicted, (
        controller, limited["wide_tube_time_s"], predicted)


@pytest.mark.parametrize("controller", sorted(LAWS) + ["IntegralController"])
def test_with_the_limit_out_of_reach_every_controller_enters_the_1_cm_tube_when_its_model_says(fmus, committed,
                                                                                              controller):
    """Path I, the first 10 s, the limit out of reach: the time into the 1 cm tube (enter and stay) is the clipping
    law's unclipped continuous law's within 2 % (seen 0.0 / 0.02 / 0.0 % for Kanayama / PID / Sliding mode:
    2.208 / 2.876 / 1.662 s against 2.208 / 2.8765 / 1.662 s), and the integral controller's
    ln(0.1/0.01)/k_p = 2.30 s within benchmark_report.AGREE = 5 % (seen 2.333 s, 1.3 %: its inner loops' lag)."""
    if controller in LAWS:
        law, gains = LAWS[controller]
        (predicted,), peak = tube_times("I", SCALE, law, gains, WHEEL_BASE, 0.1, 0.3, (TUBE,), stop_time=10.0)
        assert peak < OUT_OF_REACH, (controller, peak)
        v_max, tolerance = OUT_OF_REACH, 0.02
    else:
        k_p = committed["mechanisms"]["offset_start"]["I"][controller]["k_p"]
        predicted, v_max, tolerance = decay_time(k_p, 0.1 / TUBE), INTEGRAL_OUT_OF_REACH, benchmark_report.AGREE
    free = _run(fmus, controller, stop_time=10.0, sets={"plant.v_max": v_max, "controller.v_max": v_max})
    assert free["saturated_fraction"] == 0.0 and free["max_command_m_s"] < v_max, controller
    assert free["tube_time_s"] == pytest.approx(predicted, rel=tolerance), (controller, free["tube_time_s"], predicted)


def test_the_committed_offset_sentence_states_the_unclipped_ranking(committed):
    """The committed 1 cm times on path I: the unclipped ones are the facts, the measured ones the runs', each order
    fastest first; the sentence names both, and says the order is the limit's only when they differ."""
    facts = committed["mechanisms"]["offset_start"]["I"]
    unclipped = sorted(facts, key=lambda c: facts[c]["tube_s"])
    measured = {c: benchmark.cases_for(committed, "offset", c, "I")[0]["metrics"]["tube_time_s"] for c in facts}
    ran = sorted(measured, key=measured.get)
    short = benchmark.SHORT_NAMES

    def listed(order, times):
        cells = [f"{short[c]} ({times[c]:.2f} s)" for c in order]
        return ", ".join(cells[:-1]) + " and " + cells[-1]
    text = _section("offset")
    assert f"the order on path I is {listed(unclipped, {c: facts[c]['tube_s'] for c in facts})}" in text
    assert f"as run it is {listed(ran, measured)}" in text
    assert (unclipped != ran) == ("on path I the wheel limit reorders them" in text)


def test_the_committed_offset_sentence_states_the_unclipped_times(committed):
    facts = committed["mechanisms"]["offset_start"]["I"]
    for controller, f in facts.items():
        if controller == "IntegralController":
            continue
        (case,) = benchmark.cases_for(committed, "offset", controller, "I")
        m = case["metrics"]
        assert m["wide_tube_time_s"] > 2 * f["wide_tube_s"] and m["saturated_fraction"] > 0.05, controller
        assert f["peak_command_m_s"] > m["v_max_m_s"] and f["peak_command_m_s"] < OUT_OF_REACH, controller
    text = _section("offset")
    assert "On path I the start costs them more: they are within 5 cm for good at 4.09 s (Kanayama" in text
    assert ("The limit is what costs them the time: unclipped, their continuous laws "
            "(`rover_cosim.mechanisms.offset_start.wide_tube_time`) come within 5 cm of the path at 1.03 s (Kanayama), "
            "0.45 s (PID) and 0.77 s (Sliding mode)") in text
    assert "tests/test_mechanisms_offset.py" in text


# -- as run: the clipped loops (rover_cosim.mechanisms.offset_start.clipped_tube_times) -------------------------

#: Path II, the PID's worst path in the offset ranking.
SCALE_II = auto_time_scale("II", WHEEL_BASE, V_MAX)
#: The PID without integral action: what the model and the run set, and nothing else.
NO_INTEGRAL = {"Ki_x": 0.0, "Ki_y": 0.0}


def test_without_integral_action_the_pid_enters_the_tube_on_path_ii_when_the_clipped_loop_says(fmus, committed):
    """Path II, the offset start, the first 8 s, the wheel limit kept, Ki_x = Ki_y = 0 in the FMU: the run enters the
    1 cm tube when the clipped continuous loop without integral action says, within 2 % (tolerance set before the
    run; seen 2.209 s against 2.210 s), at the limit on its share of the steps within 0.1 percentage points; the
    committed run with its integral action (6.755 s) takes more than 2.5 times as long (seen 3.06x)."""
    law, gains = LAWS["PIDController"]
    (predicted,), share = clipped_tube_times("II", SCALE_II, law, {**gains, **NO_INTEGRAL}, WHEEL_BASE, V_MAX, 0.1,
                                             0.3, (TUBE,), 0.001, 8.0)
    config = apply_scenario("offset", RunConfig(path="II", plant=fmus["RoverPlant"], controller=fmus["PIDController"],
                                                time_scale=SCALE_II, output_interval=1.0, stop_time=8.0,
                                                sets={f"controller.{k}": v for k, v in NO_INTEGRAL.items()},
                                                monitor=BenchmarkMonitor(settle_time=20.0, tube=TUBE, bins=300)))
    _, metrics, _ = run_case(prepare(config))
    run = metrics.as_dict()
    assert run["tube_time_s"] == pytest.approx(predicted, rel=0.02), ("PID, Ki = 0, path II", run["tube_time_s"])
    assert run["saturated_fraction"] == pytest.approx(share, abs=1e-3), ("PID, Ki = 0, path II",
                                                                          run["saturated_fraction"])
    with_integral = benchmark.cases_for(committed, "offset", "PIDController", "II")[0]["metrics"]["tube_time_s"]
    assert with_integral > 2.5 * run["tube_time_s"], ("PID, path II", with_integral, run["tube_time_s"])


def test_the_committed_clipped_loops_give_every_runs_tube_time_and_share(committed):
    """Every clipping law on every path: the committed facts' clipped loop enters the 1 cm tube within AGREE = 5 % of
    the run (seen 0.14 % at most) and is at the limit on the run's share of the steps within 0.1 percentage points
    (seen 0.01); the PID's clipped loop enters sooner than its unclipped law and than with its integrators free on
    paths II and III, and without integral action sooner still."""
    facts = committed["mechanisms"]["offset_clipped"]
    unclipped = committed["mechanisms"]["offset_start"]
    for path, by in facts.items():
        for controller, f in by.items():
            m = benchmark.cases_for(committed, "offset", controller, path)[0]["metrics"]
            assert f["tube_s"] == pytest.approx(m["tube_time_s"], rel=benchmark_report.AGREE), (controller, path)
            assert f["saturated_fraction"] == pytest.approx(m["saturated_fraction"], abs=1e-3), (controller, path)
    for path in ("II", "III"):
        pid = facts[path]["PIDController"]
        assert (pid["without_integral"]["tube_s"] < pid["tube_s"] < unclipped[path]["PIDController"]["tube_s"]
                < pid["integrators_free"]["tube_s"]), path


def test_the_committed_offset_sentences_state_the_clipped_loops_and_the_pids_integral_action(committed):
    """The sentences name each law's clipped tube times from the facts, and the PID's worst path without integral
    action ahead of the committed ranking's first, because it is (the ranking from results.json)."""
    facts = committed["mechanisms"]["offset_clipped"]
    short = benchmark.SHORT_NAMES
    text = _section("offset")
    for controller in facts["I"]:
        times = " / ".join(f"{facts[p][controller]['tube_s']:.2f}" for p in ("I", "II", "III"))
        assert f"{short[controller]} {times} s" in text, controller
    without = {p: facts[p]["PIDController"]["without_integral"]["tube_s"] for p in facts}
    worst = max(without, key=without.get)
    ranking = committed["rankings"]["offset"]
    first = ranking[0]
    assert ranking[-1]["controller"] == "PIDController" and without[worst] < first["worst"]
    assert (f"Why PID is last: its integral action. Without it (Ki_x = Ki_y = 0, the rest of its law kept) the same "
            f"loop enters at {' / '.join(f'{without[p]:.2f}' for p in ('I', 'II', 'III'))} s, its worst path "
            f"{without[worst]:.2f} s (path {worst}), which would rank it first, ahead of {short[first['controller']]} "
            f"({first['worst']:.2f} s)") in text
    assert "on path I the wheel limit reorders them" in text


def test_decay_tail_is_the_sampled_exponential():
    """decay_tail's max and RMS over the window are those of tube exp(-k_p (t - t_tube)) sampled every 1 ms (within
    1e-3 relative: the sum against the integral), and its delay is t_tube - ln(start/tube)/k_p."""
    import math

    import numpy as np
    from rover_cosim.mechanisms.offset_start import decay_tail

    tail = decay_tail(1.0, 0.1, 0.01, 3.728, 20.0, 53.746)
    t = np.arange(20000, 53747) * 1e-3
    e = 0.01 * np.exp(-(t - 3.728))
    assert tail["max_m"] == pytest.approx(e[0], rel=1e-12)
    assert tail["rms_m"] == pytest.approx(math.sqrt(np.mean(e * e)), rel=1e-3)
    assert tail["delay_s"] == pytest.approx(3.728 - math.log(10.0), rel=1e-12)


def test_the_committed_integral_tail_is_its_decay_from_the_tube(committed):
    """Path I, the integral controller: its settled max and RMS error are the exp(-k_p t) decay's tail from the tube's
    edge at its run's tube time, within AGREE = 5 % (tolerance set after the audit's probe had seen 0.5 %; seen 0.59 %),
    above its nominal run's round-off; the sentence says so and calls the delay measured, not predicted."""
    from rover_cosim.mechanisms.offset_start import decay_tail

    m = benchmark.cases_for(committed, "offset", "IntegralController", "I")[0]
    nominal = benchmark.cases_for(committed, "nominal", "IntegralController", "I")[0]["metrics"]
    k_p = committed["mechanisms"]["integral_offset"]["k_p"]
    tail = decay_tail(k_p, 0.1, TUBE, m["metrics"]["tube_time_s"], 20.0, m["stop_time"])
    assert m["metrics"]["settled_max_error_m"] == pytest.approx(tail["max_m"], rel=benchmark_report.AGREE)
    assert m["metrics"]["settled_rms_error_m"] == pytest.approx(tail["rms_m"], rel=benchmark_report.AGREE)
    assert nominal["settled_rms_error_m"] < 1e-3 * tail["rms_m"]
    text = _section("offset")
    assert (f"The integral controller enters the tube on path I at {m['metrics']['tube_time_s']:.2f} s, "
            f"{tail['delay_s']:.2f} s after its ideal decay") in text
    assert "that delay is measured, not predicted" in text
    assert f"= {tail['max_m']:.2e} m at 20 s and an RMS of {tail['rms_m']:.2e} m" in text
