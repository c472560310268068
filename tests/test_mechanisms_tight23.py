"""Scenario tight on paths II and III: stretches of the lap above v_max (rover_cosim.mechanisms.tight_paths).

The stretches and the distance lost on them (no FMU); runs of the built FMUs on
path II through the first stretch and the catch-up after it (to 31 s: the
second stretch is the first half a lap later, mirrored, so the lap's numbers
are made here) against the laws' continuous commands with the wheels clipped;
the same with a cause removed (the limit above the path's need; the clipping
laws' speed terms); and the committed report's sentences against the committed
numbers.
"""
import math

import numpy as np
import pytest

from rover_cosim import benchmark
from rover_cosim.mechanisms.tight_paths import (catch_up, clipped_trace, inner_over_time, lap_numbers, lost_distance,
                                                over_limit_stretches, path_turn)
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import Trajectory, auto_time_scale

from mechanism_support import COMMITTED, LAWS, committed, fmus   # noqa: F401 (fixtures)

TIGHT = 0.24
SCALE = auto_time_scale("II", WHEEL_BASE, V_MAX)
#: The integral controller's published gains (the FMU's defaults), as rover_cosim.benchmark reads them.
INTEGRAL = {"omega_n": 100.0, "zeta": 0.7, "tau": 0.1, "k_p": 1.0, "b": WHEEL_BASE}
ALL_LAWS = {**LAWS, "IntegralController": ("integral", INTEGRAL)}
#: The short runs' end: past the first stretch's catch-up for every law (Kanayama is in the tube at 30.0 s).
SHORT = 31.0
#: The model's step and the runs' output interval, s.
DT = 0.01


def _stretches():
    return over_limit_stretches("II", SCALE, WHEEL_BASE, TIGHT)


def _run(fmus, controller, stop, v_max=TIGHT, **sets):
    overrides = {f"controller.{k}": v for k, v in sets.items()}
    if v_max != TIGHT:
        overrides.update({"plant.v_max": v_max, "controller.v_max": v_max})
    config = apply_scenario("tight", RunConfig(path="II", plant=fmus["RoverPlant"], controller=fmus[controller],
                                               monitor=BenchmarkMonitor(settle_time=20.0, tube=0.01, bins=300),
                                               stop_time=stop, output_interval=DT, sets=overrides))
    result, metrics, _ = run_case(prepare(config))
    return result, metrics.as_dict()


def _heading_error(result, k):
    theta_r = math.atan2(result["ydot_d"][k], result["xdot_d"][k])
    return (theta_r - result["theta"][k] + math.pi) % (2 * math.pi) - math.pi


def _section(scenario):
    text = (COMMITTED / benchmark.REPORT_NAME).read_text()
    return text.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]


def test_two_stretches_a_lap_mirrored_and_the_distance_lost_on_each():
    """Path II at the benchmark's time scale: the need passes 0.24 m/s on two stretches of 5.52 s, the second the
    first half a lap later (the turn mirrored), 9.9 % of the lap; path III has the same stretches.  The lost distance
    (P1) against a plain Riemann sum of the need's excess on a 0.1 ms grid (within 1e-4), and the path's speed above
    the limit for 4.58 s of the stretch (its inner wheel's need above v_max)."""
    trajectory = Trajectory("II", SCALE)
    (a0, e0), (a1, e1) = _stretches()
    assert e0 - a0 == pytest.approx(5.5216, abs=1e-3) and e1 - a1 == pytest.approx(e0 - a0, abs=1e-9)
    assert a1 - a0 == pytest.approx(trajectory.period / 2, abs=1e-9), "the second stretch is half a lap later"
    assert path_turn("II", SCALE, a1, e1) == pytest.approx(-path_turn("II", SCALE, a0, e0), rel=1e-9), "mirrored"
    assert 2 * (e0 - a0) / trajectory.period == pytest.approx(0.099, abs=0.0005)
    assert np.ravel(over_limit_stretches("III", SCALE, WHEEL_BASE, TIGHT)) == pytest.approx(np.ravel(_stretches()),
                                                                                           abs=1e-9)
    t = np.arange(a0, e0, 1e-4)
    riemann = sum(max(0.0, trajectory.wheel_demand(x, WHEEL_BASE) - TIGHT) for x in t) * 1e-4
    assert lost_distance("II", SCALE, WHEEL_BASE, TIGHT, a0, e0) == pytest.approx(riemann, rel=1e-4)
    assert inner_over_time("II", SCALE, WHEEL_BASE, TIGHT, a0, e0) == pytest.approx(4.58, abs=0.01)
    assert over_limit_stretches("II", SCALE, WHEEL_BASE, 0.2501) == [], "the need peaks at 0.25 m/s"


@pytest.mark.parametrize("controller", sorted(ALL_LAWS))
def test_the_clipped_continuous_law_makes_the_first_stretch_and_its_catch_up(fmus, controller, committed):
    """Path II to 31 s: the run (h = 1 ms, sampled every 10 ms) against the law's continuous command with the wheels
    clipped (dt = 10 ms): the largest error within 1 %; the time the run drives straight (both commands at +v_max)
    within 0.05 s (never, for the integral controller); its heading error at the stretch's end within 10 % (below 5 mrad
    for the integral controller, which keeps the turn); the time at the limit after the stretch within 0.05 s; the
    time into the tube within 20 ms.  The run's time into the tube plus half a lap is the committed lap's (within
    2 ms), and its largest error the committed lap's (within 0.1 %): the second stretch repeats the first."""
    law, gains = ALL_LAWS[controller]
    (start, end), _ = _stretches()
    result, m = _run(fmus, controller, SHORT)
    model = lap_numbers(clipped_trace("II", SCALE, law, gains, WHEEL_BASE, TIGHT, dt=DT, stop_time=SHORT),
                        TIGHT, 20.0, 0.01, [(start, end)])
    s = model["stretches"][0]
    t = np.array(result["time"])
    v_l, v_r = np.array(result["v_L_cmd"]), np.array(result["v_R_cmd"])
    straight = float(np.count_nonzero((v_l >= TIGHT) & (v_r >= TIGHT)) * DT)
    at_limit = np.maximum(np.abs(v_l), np.abs(v_r)) >= TIGHT * (1 - 1e-12)
    limit_after = float(np.count_nonzero(at_limit[1:] & (t[1:] > end)) * DT)
    k_end = int(round(end / DT))
    heading = _heading_error(result, k_end)
    assert m["max_error_m"] == pytest.approx(s["max_error_m"], rel=0.01), controller
    assert straight == pytest.approx(s["straight_s"], abs=0.05), controller
    assert limit_after == pytest.approx(s["limit_after_s"], abs=0.05), controller
    assert m["tube_time_s"] == pytest.approx(end + s["tube_after_s"], abs=0.02), controller
    if law == "integral":
        assert straight == 0.0 and abs(heading) < 5e-3 and abs(s["e_theta_rad"]) < 5e-3, "it keeps the turn"
    else:
        assert heading == pytest.approx(s["e_theta_rad"], rel=0.1), controller
        assert abs(heading) > 0.6 * abs(path_turn("II", SCALE, start, end)), "the stretch's turn left undone"
    (case,) = benchmark.cases_for(committed, "tight", controller, "II")
    lap = case["metrics"]
    assert m["tube_time_s"] + case["stop_time"] / 2 == pytest.approx(lap["tube_time_s"], abs=0.002), controller
    assert m["max_error_m"] == pytest.approx(lap["settled_max_error_m"], rel=1e-3), controller


def test_the_integral_controllers_lost_distance_and_catch_up(fmus):
    """Its largest error is the distance P1 says a robot that keeps the turn loses (within 2 %; seen 1.0 %), and P2
    takes that lag into the tube when the run is (within 2 %; seen 0.8 %); its time at the limit after the
    stretch (1.95 s) is less than half of the clipping laws' (3.3 to 3.9 s, in the committed facts)."""
    (start, end), _ = _stretches()
    _, m = _run(fmus, "IntegralController", 27.5)
    lost = lost_distance("II", SCALE, WHEEL_BASE, TIGHT, start, end)
    assert m["max_error_m"] == pytest.approx(lost, rel=0.02)
    assert m["tube_time_s"] - end == pytest.approx(catch_up("II", SCALE, WHEEL_BASE, TIGHT, 1.0, lost, end, 0.01),
                                                   rel=0.02)


def test_with_the_limit_above_the_need_the_error_stays_in_the_tube(fmus):
    """The cause removed: v_max = 0.2501 m/s, above the path's peak need (0.25 m/s): Kanayama, the worst on path II,
    stays within the tube from the start, and its largest error over the stretch is below 1/50 of the 6.8 cm it
    makes at 0.24 m/s."""
    _, m = _run(fmus, "KanayamaController", 27.0, v_max=0.2501)
    assert m["tube_time_s"] == 0.0 and m["max_error_m"] < 0.068 / 50, m["max_error_m"]


@pytest.mark.parametrize("controller, zeroed", [("KanayamaController", ("K_x",)),
                                                ("PIDController", ("Kp_x", "Ki_x"))])
def test_without_the_speed_terms_the_clipping_laws_keep_the_turn(fmus, controller, zeroed):
    """The cause of driving straight: the speed terms.  Set to 0, the run to the stretch's end is less than 0.01 rad
    off the path's heading there (against 0.0635 rad, the stretch's turn, with them: a factor 6 at least) and behind by
    the lost distance (P1, within 5 %), as the model says (heading within 3 mrad, error within 2 %)."""
    law, gains = LAWS[controller]
    (start, end), _ = _stretches()
    stop = DT * math.ceil(end / DT)
    result, m = _run(fmus, controller, stop, **dict.fromkeys(zeroed, 0.0))
    model = lap_numbers(clipped_trace("II", SCALE, law, {**gains, **dict.fromkeys(zeroed, 0.0)}, WHEEL_BASE, TIGHT,
                                      dt=DT, stop_time=stop), TIGHT, 20.0, 0.01, [(start, end)])["stretches"][0]
    k = int(round(end / DT))
    heading = _heading_error(result, k)
    error = math.hypot(result["x"][k] - result["x_d"][k], result["y"][k] - result["y_d"][k])
    assert abs(heading) < 0.01, (controller, heading)
    assert abs(heading) < abs(path_turn("II", SCALE, start, end)) / 6, controller
    assert heading == pytest.approx(model["e_theta_rad"], abs=3e-3), controller
    assert error == pytest.approx(lost_distance("II", SCALE, WHEEL_BASE, TIGHT, start, end), rel=0.05), controller
    assert error == pytest.approx(model["error_m"], rel=0.02), controller


def test_the_committed_tight_sentences_on_paths_ii_and_iii(committed):
    """The committed facts against the committed runs (the model's lap numbers within 0.5 %, the share from the
    stretches and the catch-ups within 0.5 %), path III's numbers path II's, and the sentences rendered from them."""
    facts = committed["mechanisms"]["tight_paths"]
    assert sorted(facts) == ["II", "III"]
    lap = facts["II"]["lap_s"]
    for path in ("II", "III"):
        for controller, f in facts[path]["by_controller"].items():
            (case,) = benchmark.cases_for(committed, "tight", controller, path)
            m = case["metrics"]
            for key in ("settled_max_error_m", "settled_rms_error_m", "tube_time_s", "saturated_fraction"):
                assert f[key] == pytest.approx(m[key], rel=0.005), (controller, path, key)
            parts = sum(s["end_s"] - s["start_s"] + x["limit_after_s"]
                        for s, x in zip(facts[path]["stretches"], f["stretches"])) / lap
            assert parts == pytest.approx(m["saturated_fraction"], rel=0.005), (controller, path)
            (twin,) = benchmark.cases_for(committed, "tight", controller, "III" if path == "II" else "II")
            assert m["tube_time_s"] == twin["metrics"]["tube_time_s"], "path III is path II mirrored"
    order = sorted(facts["II"]["by_controller"], key=lambda c: facts["II"]["by_controller"][c]["tube_time_s"])
    assert order == ["IntegralController", "SlidingModeController", "PIDController", "KanayamaController"]
    text = _section("tight")
    assert "On paths II and III the outer wheel needs more than v_max on two stretches of the lap" in text
    assert "its largest error is 3.64 cm" in text and "= 3.67 cm a stretch" in text
    assert "they drive straight, leaving the path's turn there, 0.0635 rad, undone" in text
    assert "The order there, Integral, Sliding mode, PID and Kanayama, is the same" in text
    assert "make the same lap: largest errors Integral 3.64e-02 m (3.64e-02 m)" in text
    assert "path III is path II mirrored, and its numbers are path II's" in text
