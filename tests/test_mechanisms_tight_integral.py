"""Scenario tight: the integral controller with its outer wheel state clamped (rover_cosim.mechanisms.tight_integral).

Its lap on path I (K1, K2) and its start's effort (K3) against runs of the
built FMUs, the effort with the cause removed (a limit above the path's need:
the outer wheel never clamps); the efforts on path II through the first
stretch and its catch-up (K4) against runs, with the limit above the need;
and the committed report's sentences against the committed numbers.
"""
import math

import pytest

from rover_cosim import benchmark, benchmark_report
from rover_cosim.mechanisms.efforts import path_effort
from rover_cosim.mechanisms.tight_integral import (circle_lag, clamp_excess, clamped_lap, clamped_start_effort,
                                                   continuous_start_effort, reduced_lap, trace_effort)
from rover_cosim.mechanisms.tight_paths import clipped_trace
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models.kinematics import V_MAX, WHEEL_BASE
from rover_models.trajectories import auto_time_scale

from mechanism_support import COMMITTED, LAWS, committed, fmus, metrics_of, section   # noqa: F401 (fixtures)

TIGHT = 0.24
#: Above path I's and path II's peak need (0.25 m/s): the outer wheel never reaches the limit.
ABOVE = 0.2501
SCALE = {p: auto_time_scale(p, WHEEL_BASE, V_MAX) for p in ("I", "II")}
#: The integral controller's published gains (the FMU's defaults), as rover_cosim.benchmark reads them.
INTEGRAL = {"omega_n": 100.0, "zeta": 0.7, "tau": 0.1, "k_p": 1.0, "b": WHEEL_BASE}
ALL_LAWS = {**LAWS, "IntegralController": ("integral", INTEGRAL)}
H = 0.001
#: Path II's short runs' end: past the first stretch's catch-up for every law (as tests/test_mechanisms_tight23.py).
SHORT = 31.0


def _run(fmus, controller, path, stop=None, v_max=TIGHT):
    sets = {"plant.v_max": v_max, "controller.v_max": v_max} if v_max != TIGHT else {}
    # the time scale given: an "auto" one would be resolved for the changed limit, a different path
    config = apply_scenario("tight", RunConfig(path=path, time_scale=SCALE[path], plant=fmus["RoverPlant"],
                                               controller=fmus[controller],
                                               monitor=BenchmarkMonitor(settle_time=20.0, tube=0.01, bins=300),
                                               stop_time=stop, output_interval=1.0, sets=sets))
    _, metrics, _ = run_case(prepare(config))
    return metrics.as_dict()


# -- the models alone ----------------------------------------------------------------------------------------------

def test_the_discrete_start_effort_tends_to_the_continuous_one():
    """(K3) at a step 100 times finer is the continuous loop's (W'(0)^2 + beta Delta^2) / (2 alpha) within 0.5 %, and
    both scale as Delta^2 (the loop is linear in its start)."""
    excess = clamp_excess("I", SCALE["I"], WHEEL_BASE, TIGHT)
    assert excess == pytest.approx(0.0100, abs=1e-4), "path I's outer wheel needs 0.25 m/s"
    fine = clamped_start_effort(100.0, 0.7, 0.1, 1e-5, excess)
    assert fine == pytest.approx(continuous_start_effort(100.0, 0.7, 0.1, excess), rel=0.005)
    assert clamped_start_effort(100.0, 0.7, 0.1, H, 2 * excess) == pytest.approx(
        4 * clamped_start_effort(100.0, 0.7, 0.1, H, excess), rel=1e-9)


def test_the_steady_circle_is_inside_the_path():
    """(K2): r = v / |omega_r| with v the turn-limited speed, phi solves R cos phi - r = (v_r / k_p) sin phi, and the
    error is the chord between the two points; no lag without a pull (k_p -> infinity gives phi -> acos(r / R))."""
    c = circle_lag("I", SCALE["I"], WHEEL_BASE, TIGHT, 1.0)
    v_r = 2 * math.pi * c["path_radius_m"] / SCALE["I"]
    assert c["path_radius_m"] == pytest.approx(2.0, rel=1e-9) and c["radius_m"] < c["path_radius_m"]
    assert c["path_radius_m"] * math.cos(c["lag_rad"]) - c["radius_m"] == pytest.approx(
        v_r * math.sin(c["lag_rad"]), abs=1e-12)
    assert c["error_m"] == pytest.approx(math.hypot(c["path_radius_m"] - c["radius_m"] * math.cos(c["lag_rad"]),
                                                    c["radius_m"] * math.sin(c["lag_rad"])), rel=1e-12)
    stiff = circle_lag("I", SCALE["I"], WHEEL_BASE, TIGHT, 1e6)
    assert stiff["lag_rad"] == pytest.approx(math.acos(c["radius_m"] / c["path_radius_m"]), abs=1e-5)


def test_the_guidance_alone_settles_on_the_steady_circle():
    """(K1) run for four laps of path I ends at the steady state's error (K2) within 0.5 % (seen 0.03 %); after one
    lap, the benchmark's, it is still short of it by more than 15 %."""
    e_inf = circle_lag("I", SCALE["I"], WHEEL_BASE, TIGHT, 1.0)["error_m"]
    long = reduced_lap("I", SCALE["I"], WHEEL_BASE, TIGHT, 1.0, 0.0, stop_time=4 * SCALE["I"])
    assert long["final_error_m"] == pytest.approx(e_inf, rel=0.005)
    assert reduced_lap("I", SCALE["I"], WHEEL_BASE, TIGHT, 1.0, 0.0)["final_error_m"] < 0.85 * e_inf


# -- against runs of the built FMUs -----------------------------------------------------------------------------

def test_the_start_effort_is_the_clamped_inner_wheel(fmus):
    """Path I, the first 2 s: the run's effort is (K3) within 1 % (seen 0.2 % over the lap). The cause removed (the
    limit above the need, so the outer wheel is never clamped): the effort falls by more than 1000 times."""
    predicted = clamped_start_effort(100.0, 0.7, 0.1, H, clamp_excess("I", SCALE["I"], WHEEL_BASE, TIGHT))
    clamped = _run(fmus, "IntegralController", "I", stop=2.0)
    assert clamped["saturated_fraction"] == 1.0, "the outer wheel is at the limit at every step"
    assert clamped["effort_m2_s3"] == pytest.approx(predicted, rel=0.01)
    free = _run(fmus, "IntegralController", "I", stop=2.0, v_max=ABOVE)
    assert free["saturated_fraction"] == 0.0 and free["effort_m2_s3"] < predicted / 1000, free["effort_m2_s3"]


def test_the_clamped_loop_makes_the_runs_lap(fmus):
    """Path I, a lap (about 2.5 s of CPU): the continuous loop with the outer wheel state clamped (K1-K3, dt = 10 ms) and the guidance
    alone (K1) against the run: settled RMS and largest error, the share of the path's turning, the mean speed
    after 20 s and the effort, each within 0.5 % (seen: 0.01 % for the loop, 0.05 % for K1, 0.2 % for the effort);
    its error is below the steady state's (K2) and still growing."""
    m = _run(fmus, "IntegralController", "I")
    model = clamped_lap("I", SCALE["I"], INTEGRAL, WHEEL_BASE, TIGHT, 20.0, H)
    reduced = reduced_lap("I", SCALE["I"], WHEEL_BASE, TIGHT, 1.0, 20.0)
    assert model["outer_clamped"]
    for key in ("settled_rms_error_m", "settled_max_error_m"):
        assert model[key] == pytest.approx(m[key], rel=0.005), key
        assert reduced[key] == pytest.approx(m[key], rel=0.005), ("K1", key)
    assert model["turned_fraction"] == pytest.approx(m["turned_rad"] / m["path_turned_rad"], rel=0.005)
    assert model["settled_mean_speed_m_s"] == pytest.approx(m["settled_mean_speed_m_s"], rel=0.005)
    assert model["effort_m2_s3"] == pytest.approx(m["effort_m2_s3"], rel=0.005)
    assert m["settled_growth_m_s"] > 0 and m["final_error_m"] < circle_lag("I", SCALE["I"], WHEEL_BASE, TIGHT,
                                                                            1.0)["error_m"]


@pytest.mark.parametrize("controller", sorted(ALL_LAWS))
def test_the_stretched_paths_effort_is_the_paths_plus_the_catch_up(fmus, controller):
    """Path II to 31 s (the first stretch and its catch-up): the run's effort is the continuous law's with the
    wheels clipped (K4) within 2 % (seen 0.6 % over the lap), above the path's own (E1); with the limit above the
    need the run spends the path's own within 1 %, and what the law adds falls by more than 10 times."""
    law, gains = ALL_LAWS[controller]
    own = path_effort("II", SCALE["II"], WHEEL_BASE, 0.0, SHORT)
    model = trace_effort(clipped_trace("II", SCALE["II"], law, gains, WHEEL_BASE, TIGHT, dt=0.01, stop_time=SHORT))
    m = _run(fmus, controller, "II", stop=SHORT)
    assert m["effort_m2_s3"] == pytest.approx(model, rel=0.02), controller
    assert model > own, controller
    free = _run(fmus, controller, "II", stop=SHORT, v_max=ABOVE)
    assert free["effort_m2_s3"] == pytest.approx(own, rel=0.01), controller
    assert abs(free["effort_m2_s3"] - own) < (m["effort_m2_s3"] - own) / 10, controller


# -- the committed report -----------------------------------------------------------------------------------------

def test_the_committed_tight_integral_sentences_are_the_committed_numbers(committed):
    """The committed facts against the committed runs within AGREE, and the sentences that say so."""
    f = committed["mechanisms"]["tight_integral"]
    model, m = f["circles"]["I"]["model"], metrics_of(committed, "tight", "IntegralController", "I")
    agree = benchmark_report.AGREE
    assert model["settled_rms_error_m"] == pytest.approx(m["settled_rms_error_m"], rel=agree)
    assert model["settled_max_error_m"] == pytest.approx(m["settled_max_error_m"], rel=agree)
    assert model["turned_fraction"] == pytest.approx(m["turned_rad"] / m["path_turned_rad"], rel=agree)
    assert model["effort_m2_s3"] == pytest.approx(m["effort_m2_s3"], rel=agree)
    text = section("tight")
    assert "`rover_cosim.mechanisms.tight_integral.clamped_lap`" in text
    assert f"an RMS error of {model['settled_rms_error_m']:.2e} m ({m['settled_rms_error_m']:.2e} m measured)" in text
    assert f"spends {model['start_effort_m2_s3']:.3e} m²/s³, of the {m['effort_m2_s3']:.3e} m²/s³ measured" in text
    for path in ("II", "III"):
        e = f["efforts"][path]
        for c, predicted in e["by_controller"].items():
            measured = metrics_of(committed, "tight", c, path)["effort_m2_s3"]
            assert predicted == pytest.approx(measured, rel=agree), (c, path)
            assert predicted > e["path_m2_s3"], (c, path)
            if path == "II":
                assert f"{predicted:.2e} (" in text and f"{measured:.2e} measured)" in text, c
    assert "Their efforts there are the path's own wheel accelerations" in text
