"""One model of a law's loop with the tracks' stick-slip (rover_cosim.mechanisms.stick_slip), two solutions of it.

* the loop starts where the plant does: each track's current, speed and driver integrator are
  ``rover_models.dynamics.DriveModel.start``'s at the path's first speeds, to the bit;
* ``retune_holds.hold_lap`` (inductance kept, holds as ODE events) and ``currents.loop_peak`` (L/R -> 0,
  RK4 at 1 ms, holds found at the steps) solve the same equations: over loop_peak's window of path II
  (Kanayama, every pole twice as fast) they give the same holds, each one's start and length within
  AGREE_S, without slip and with it (chi = 1.5, which moves the first hold 0.3 s earlier in both);
* (slow) with slip, a run of the built FMUs has hold_lap's holds, within benchmark_report.HOLD_AGREE_S.
"""
import dataclasses
import functools

import pytest
from rover_cosim import benchmark_report
from rover_cosim.mechanisms import currents
from rover_cosim.mechanisms.laws import reference
from rover_cosim.mechanisms.retune_holds import hold_lap
from rover_cosim.mechanisms.stick_slip import Loop
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case
from rover_models import dynamics, kanayama
from rover_models.trajectories import auto_time_scale

from test_mechanisms_currents import _holds   # the held runs of a speed trace, as that file counts them

P = dynamics.DEFAULTS
#: Kanayama with every pole twice as fast, on path II (as tests/test_mechanisms_currents.py's new run).
KANAYAMA_2 = {"K_x": kanayama.K_X * 2.0, "K_y": kanayama.K_Y * 4.0, "K_theta": kanayama.K_THETA * 2.0}
S_II = auto_time_scale("II", P["b"], P["v_max"])
#: loop_peak finds a hold at the step after the track stops and a release at the start of a step: each edge of a
#: hold within one 1 ms step of hold_lap's event, a hold's length within two (set after seeing 0.5 ms at most).
AGREE_S = 2e-3
#: The slip the agreement is checked with besides none: the first hold comes 0.3 s earlier than at chi = 1.
CHI = 1.5


@functools.lru_cache(maxsize=None)
def _both(chi):
    """(loop_peak's holds, hold_lap's released holds, each [(side, start s, length s)], hold_lap's result)."""
    p = {**P, "chi": chi}
    peak = currents.loop_peak("II", S_II, "kanayama", KANAYAMA_2, p)
    lap = hold_lap("II", S_II, "kanayama", KANAYAMA_2, p, 0.0, 1e-3, peak["stop_s"])
    # loop_peak lists the holds that end in its window: so does hold_lap, with the command at the release
    released = [(side, t0, d) for t0, side, d, at, _ in lap["hold_list"] if at is not None]
    return [(h["side"], h["start_s"], h["length_s"]) for h in peak["holds"]], released, lap


def test_the_loop_starts_where_the_plant_does():
    """Loop.start's tracks are DriveModel.start's at the same speeds (eq. D1-D3 in steady state), to the bit."""
    for path, law, gains in (("II", "kanayama", KANAYAMA_2), ("III", "kanayama", KANAYAMA_2)):
        loop = Loop(path, auto_time_scale(path, P["b"], P["v_max"]), law, gains, P)
        _, tracks, motion = loop.start()
        v0, w0 = reference(loop.trajectory, 0.0)
        plant = dynamics.DriveModel(P)
        plant.start(0.0, 0.0, 0.0, v0 - 0.5 * P["b"] * w0, v0 + 0.5 * P["b"] * w0)
        x = plant.x
        for j in (0, 1):
            assert tracks[j] == (x[dynamics.I_ + j], x[dynamics.W_ + j], x[dynamics.XI_ + j]), (path, j, tracks, x)
        assert motion == plant.motion, (path, motion, plant.motion)


@pytest.mark.parametrize("chi", [1.0, CHI])
def test_the_two_solutions_give_the_same_holds(chi):
    """Path II, Kanayama x2, loop_peak's window (8.855 s: two reversals of the left track and a second): the same
    holds in both, each start and length within AGREE_S (seen: 0.5 ms at most at either chi)."""
    stepped, evented, _ = _both(chi)
    assert len(stepped) == len(evented) >= 1, (chi, stepped, evented)
    for (s1, t1, d1), (s2, t2, d2) in zip(stepped, evented):
        assert s1 == s2, (chi, stepped, evented)
        assert t1 == pytest.approx(t2, abs=AGREE_S), (chi, "start", stepped, evented)
        assert d1 == pytest.approx(d2, abs=AGREE_S), (chi, "length", stepped, evented)


def test_the_slip_reaches_both_solutions():
    """chi = 1.5 turns the robot 1.5 times less for the same track speeds (S1): in both solutions the first hold
    comes more than 0.2 s earlier than at chi = 1 (seen: 0.31 s)."""
    flat, slip = _both(1.0), _both(CHI)
    for k in (0, 1):
        assert flat[k][0][1] - slip[k][0][1] > 0.2, (k, flat[k][0], slip[k][0])


def test_with_slip_the_runs_holds_are_the_loops(fmu_dir):
    """A run of the built FMUs with chi = 1.5 (Kanayama x2, path II, loop_peak's window): its left track's holds
    start and last as hold_lap's within benchmark_report.HOLD_AGREE_S (stated before the run; a hold the window
    ends in is counted to the window's end in both)."""
    _, _, lap = _both(CHI)
    stop = currents.loop_peak("II", S_II, "kanayama", KANAYAMA_2, P)["stop_s"]       # the window alike at any chi
    fmus = {n: fmu_dir / f"{n}.fmu" for n in ("RoverPlantDynamic", "OdometrySensor")}
    config = apply_scenario("dynamic", RunConfig(
        path="II", plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / "KanayamaController.fmu", stop_time=stop,
        output_interval=0.001, monitor=BenchmarkMonitor(20.0, 0.01, 10)), fmus=fmus)
    sets = {**config.sets, "plant.chi": CHI, **{f"controller.{k}": v for k, v in KANAYAMA_2.items()}}
    result, _, _ = run_case(prepare(dataclasses.replace(config, sets=sets)))
    c, d = result.columns, result.data
    t, v = d[:, c.index("time")], d[:, c.index("v_L")]
    seen = [(float(t[a]), float(t[b] - t[a]) + 0.001) for a, b in _holds(t, v)]
    predicted = [(t0, d_) for t0, side, d_, _, _ in lap["hold_list"] if side == "L" and d_ > 0.0]
    assert len(seen) == len(predicted) >= 1, (seen, predicted)
    for (t1, d1), (t2, d2) in zip(seen, predicted):
        assert t1 == pytest.approx(t2, abs=benchmark_report.HOLD_AGREE_S), ("start", seen, predicted)
        assert d1 == pytest.approx(d2, abs=benchmark_report.HOLD_AGREE_S), ("length", seen, predicted)
