"""The paper's controller on a Rover 5 (issue 18, parts 4 and 6): the analysis, its checks against runs, the
mechanisms BENCHMARK.md states for the Rover 5 scenarios, and the facts of the report's section.

* the steering loop with the motors in it: phase margin, crossover, the largest omega_n for 45 deg, and the
  predicted heading overshoot against runs of the built FMUs (an omega_n sweep on RoverPlantDynamic);
* the retuned gains: every pole moved by one factor, the fastest at omega*;
* the deadband where a track reverses: the hold time (R2) against the plant's integrator, and the error it
  causes, with and without the friction;
* the odometry's sample-and-hold lag, with exact and with the Rover 5's counts;
* the slip's geometry against a closed form and the committed slip runs;
* the tracks' bandwidth, predicted and measured on the built FMU;
* the committed benchmark's Rover 5 numbers, and :func:`rover_cosim.rover5.section`, which the reproduction
  report's section "On a real Rover 5" prints.

``python tests/test_rover5.py`` prints the predicted and measured figures.
"""
import cmath
import json
import math
from pathlib import Path

import numpy as np
import pytest

from rover_cosim import benchmark, benchmark_report, rover5
from rover_cosim.monitors import BenchmarkMonitor
from rover_cosim.scenario import SCENARIOS, RunConfig, apply_scenario, prepare, run_case
from rover_models import dynamics, odometry
from rover_models.control_law import wrap
from rover_models.trajectories import make_trajectory, reference_start

REPO = Path(__file__).resolve().parents[1]
COMMITTED = REPO / "docs" / "benchmark" / "results.json"
P = dynamics.DEFAULTS
CONTROLLERS = ("IntegralController", "KanayamaController", "PIDController", "SlidingModeController")


@pytest.fixture(scope="module")
def committed():
    if not COMMITTED.is_file():
        pytest.fail(f"{COMMITTED} is missing: run `rover-cosim benchmark` and commit docs/benchmark/")
    return json.loads(COMMITTED.read_text())


# -- the steering loop with the motors in it ------------------------------------------------------------


def test_without_motors_the_steering_loop_is_the_reference_model():
    z = rover5.ZETA_PAPER
    root = math.sqrt(math.sqrt(1 + 4 * z ** 4) - 2 * z * z)
    wc, pm = rover5.phase_margin(P, 100.0, motors=False)
    assert wc == pytest.approx(100.0 * root, rel=1e-9), "crossover omega_n sqrt(sqrt(1 + 4 zeta^4) - 2 zeta^2)"
    assert pm == pytest.approx(math.atan(2 * z / root), rel=1e-9), "phase margin atan(2 zeta / ...)"
    assert rover5.heading_overshoot(P, 100.0, motors=False) == pytest.approx(
        math.exp(-math.pi * z / math.sqrt(1 - z * z)), abs=2e-4), "4.60 % at zeta = 0.7"


@pytest.mark.parametrize("omega_n", [5.0, 40.0, 100.0, 300.0])
def test_the_phase_margin_is_the_phase_of_the_loop_gain(omega_n):
    wc, pm = rover5.phase_margin(P, omega_n)
    L = rover5.steering_loop(P, wc, omega_n)
    assert abs(L) == pytest.approx(1.0, abs=1e-9), f"omega_n = {omega_n}: |L| = 1 at the crossover"
    assert pm == pytest.approx(math.pi + cmath.phase(L), abs=1e-9), f"omega_n = {omega_n}: unwrapped phase"
    gain, lag = rover5.motor_lag(P, wc)
    assert gain == pytest.approx(abs(dynamics.speed_loop_response(P, wc, turning=True)), rel=1e-12)
    assert lag == pytest.approx(cmath.phase(dynamics.speed_loop_response(P, wc, turning=True)), abs=1e-9)


def test_the_papers_steering_loop_is_faster_than_the_motors_can_follow():
    wc0, pm0 = rover5.phase_margin(P, 100.0, motors=False)
    gain, lag = rover5.motor_lag(P, wc0)
    wc, pm = rover5.phase_margin(P, 100.0)
    assert wc0 > dynamics.speed_loop_bandwidth(P, turning=True), "its crossover lies above the tracks' bandwidth"
    assert 0.6 < gain < 0.75 and math.degrees(-lag) > 40, (gain, math.degrees(lag))
    assert math.degrees(pm0) - math.degrees(pm) > 30, "the motors cost it more than 30 deg of its 65 deg"
    assert math.degrees(pm) == pytest.approx(31.6, abs=0.05)


def test_the_margin_falls_as_omega_n_grows_and_the_rule_finds_45_degrees():
    grid = [1.0, 3.0, 10.0, 20.0, 40.0, 60.0, 100.0, 200.0, 500.0, 1000.0]
    margins = [rover5.phase_margin(P, w)[1] for w in grid]
    assert all(a > b for a, b in zip(margins, margins[1:])), [round(math.degrees(m), 2) for m in margins]
    star = rover5.max_omega_n(P, 45.0)
    assert math.degrees(rover5.phase_margin(P, star)[1]) == pytest.approx(45.0, abs=1e-9)
    assert 30.0 < star < dynamics.speed_loop_bandwidth(P, turning=True), star
    assert rover5.max_omega_n(P, 45.0, delay=0.005) < star, "the odometry's sample-and-hold costs phase too"
    with pytest.raises(ValueError, match="pm_min_deg = 70"):
        rover5.max_omega_n(P, 70.0)


def _sine_response(fmu, turning, w, v0=0.15, a=0.01, h=1e-4, periods=12):
    """RoverPlantDynamic alone (fmpy), commands v0 -/+ a sin(w t) (turning) or v0 + a sin(w t) on both tracks
    (straight): (gain, phase) of (v_R - v_L)/2 or (v_R + v_L)/2 - v0 against a sin(w t), fitted over the last
    half of ``periods`` periods."""
    import fmpy

    stop = periods * 2 * math.pi / w
    t = np.arange(0.0, stop + h, h)
    d = a * np.sin(w * t)
    signal = np.zeros(len(t), dtype=[("time", float), ("v_L_cmd", float), ("v_R_cmd", float)])
    signal["time"], signal["v_L_cmd"], signal["v_R_cmd"] = t, v0 - d if turning else v0 + d, v0 + d
    r = fmpy.simulate_fmu(str(fmu), start_time=0.0, stop_time=stop, step_size=h, output_interval=h, input=signal,
                          start_values={"v_L0": v0, "v_R0": v0}, output=["v_L", "v_R"])
    y = (r["v_R"] - r["v_L"]) / 2 if turning else (r["v_R"] + r["v_L"]) / 2 - v0
    keep = r["time"] >= stop / 2
    tk = r["time"][keep]
    c = np.linalg.lstsq(np.column_stack([np.sin(w * tk), np.cos(w * tk), np.ones(tk.size)]), y[keep], rcond=None)[0]
    return math.hypot(c[0], c[1]) / a, math.atan2(c[1], c[0])


@pytest.mark.parametrize("turning", [False, True], ids=["straight", "turning"])
def test_the_tracks_pass_a_command_at_the_predicted_bandwidth_at_minus_3_db(fmu_dir, turning):
    """The bandwidth the motors allow, predicted (dynamics.speed_loop_bandwidth: 58.5 rad/s straight, 60.5 rad/s
    turning) and measured: the built RoverPlantDynamic, driven at that frequency about 0.15 m/s (moving, so the
    friction's sign holds), passes 1/sqrt 2 of it, to 1e-4 (seen: 2e-6), at the predicted phase to 0.01 rad (seen:
    3 mrad, the step's h/2 = 50 us)."""
    w = dynamics.speed_loop_bandwidth(P, turning=turning)
    gain, phase = _sine_response(fmu_dir / "RoverPlantDynamic.fmu", turning, w)
    assert gain == pytest.approx(1 / math.sqrt(2), abs=1e-4), f"turning={turning}: |T| at {w:.2f} rad/s"
    assert phase == pytest.approx(cmath.phase(dynamics.speed_loop_response(P, w, turning=turning)), abs=0.01), \
        f"turning={turning}: arg T at {w:.2f} rad/s"


#: omega_n on RoverPlantDynamic (and 100 on RoverPlant): an omega_n sweep of the heading's response.
#: Table 1's omega_n on both plants in the default suite; the rest of the sweep under -m slow (10k to 25k steps each).
SWEEP = [("RoverPlant", 100.0), pytest.param("RoverPlantDynamic", 10.0, marks=pytest.mark.slow),
         pytest.param("RoverPlantDynamic", None, marks=pytest.mark.slow), ("RoverPlantDynamic", 100.0),
         pytest.param("RoverPlantDynamic", 200.0, marks=pytest.mark.slow)]
#: Initial heading error, rad: small enough that no integrator or voltage reaches its limit.
DELTA = 1e-3
#: Absolute tolerance on the overshoot (fraction of DELTA); seen: at most 0.003.
OVERSHOOT_TOL = 0.01


def _heading_run(fmu_dir, plant, omega_n, step=1e-4):
    """The integral controller on path I from a heading DELTA off the path, position loop off (k_p = 0), so that
    theta_des is the path's heading and the error is the steering loop's alone; (time, error / DELTA)."""
    stop = 2.5 if omega_n < 20 else 1.0
    config = RunConfig(path="I", plant=fmu_dir / f"{plant}.fmu", controller=fmu_dir / "IntegralController.fmu",
                       offset=(0.0, DELTA), stop_time=stop, step=step, output_interval=step,
                       sets={"controller.k_p": 0.0, "controller.omega_n": omega_n})
    r, _, _ = run_case(prepare(config))
    return r["time"], np.array([wrap(a - b) for a, b in zip(r["theta"], r["theta_des"])]) / DELTA


@pytest.mark.parametrize("plant, omega_n", SWEEP)
def test_the_predicted_heading_overshoot_is_what_the_fmus_do(fmu_dir, plant, omega_n):
    """The overshoot past the path grows with omega_n as the analysis says: 4.6 % without motors, 9 % at
    omega_n = 10, 24 % at omega*, 41 % at Table 1's 100 rad/s, 55 % at 200.  At h = 0.1 ms (at 1 ms the
    controller's Euler step takes about a point off: 3.6 % instead of 4.6 % without motors)."""
    omega_n = rover5.max_omega_n(P) if omega_n is None else omega_n
    t, e = _heading_run(fmu_dir, plant, omega_n)
    predicted = rover5.heading_overshoot(P, omega_n, motors=plant == "RoverPlantDynamic")
    assert e[0] == pytest.approx(1.0, abs=1e-9)
    assert -e.min() == pytest.approx(predicted, abs=OVERSHOOT_TOL), f"{plant}, omega_n = {omega_n:g}"
    t_pred, y = rover5.heading_response(P, omega_n, motors=plant == "RoverPlantDynamic", t_end=t[-1],
                                        points=len(t))
    assert t[np.argmin(e)] == pytest.approx(t_pred[np.argmin(y)], rel=0.05), f"{plant}, omega_n = {omega_n:g}: when"


# -- the retuned gains ---------------------------------------------------------------------------------


def test_the_retuned_gains_move_every_pole_by_one_factor_and_the_fastest_to_omega_star():
    tuned = rover5.retuned_gains(P)
    star = tuned["omega_star"]
    assert star == rover5.max_omega_n(P, rover5.PM_MIN_DEG)
    for name, c in tuned["controllers"].items():
        new = rover5.poles(name, c["parameters"])
        assert max(abs(z) for z in new) == pytest.approx(star, rel=1e-9), f"{name}: fastest pole at omega*"
        if c["alpha"] is not None:
            old = rover5.poles(name)
            # rel 1e-4: PID's triple pole, a triple root, comes out of numpy.roots to about eps^(1/3)
            assert sorted(abs(z) for z in new) == pytest.approx(sorted(c["alpha"] * abs(z) for z in old), rel=1e-4), \
                f"{name}: every pole times alpha"
            assert all(z.real < 0 for z in new), name
    assert tuned["controllers"]["IntegralController"]["parameters"] == {"omega_n": star}
    slower = dict(P, K_p=P["K_p"] / 2, K_i=P["K_i"] / 2)
    assert rover5.retuned_gains(slower)["omega_star"] < star, "computed from the plant: a slower driver, a lower omega*"


def test_the_benchmark_runs_the_retuned_variants_with_the_gains_computed_now(committed):
    tuned = rover5.retuned_gains()["controllers"]
    assert committed["retuned"] == {f"{c}{benchmark.RETUNED}": {"controller": c, "parameters": tuned[c]["parameters"]}
                                    for c in CONTROLLERS}
    for s in SCENARIOS:
        ran = {c["controller"] for c in committed["cases"] if c["scenario"] == s.name}
        assert ran == set(CONTROLLERS) | (set(committed["retuned"]) if s.retuned else set()), s.name
    assert [s.name for s in SCENARIOS if s.retuned] == ["dynamic", "odometry", "dynamic-odometry"]


# -- where a track reverses: the deadband ------------------------------------------------------------------


@pytest.mark.parametrize("a", [-0.02, -0.05, -0.1, -0.3, 0.05])
def test_a_track_whose_command_passes_through_zero_breaks_away_when_r2_says(a):
    """RoverPlantDynamic's own integrator (rover_models.dynamics), PI driver, both tracks on one ramp through zero:
    the time from the command's zero crossing to breakaway is (R2)'s within 1 % (seen: 0.6 %; the track comes to
    rest 17.6 ms after its command, the speed loop's lag, and is then held)."""
    model = dynamics.DriveModel(P)
    v0 = -0.05 if a > 0 else 0.05
    model.start(0.0, 0.0, 0.0, v0, v0)
    h = 1e-4
    zero = -v0 / a
    held = breakaway = None
    for k in range(1, 200000):
        command = v0 + a * (k - 1) * h
        model.step((command, command), h)
        w = model.x[dynamics.W_]
        if w == 0.0 and held is None:
            held = k * h
        elif held is not None and w != 0.0:
            breakaway = k * h
            break
    assert held is not None and breakaway is not None, f"a = {a}: the track was held and broke away"
    assert held - zero == pytest.approx(1.0 / dynamics.speed_loop_bandwidth(P), rel=0.05), "at rest a lag later"
    assert breakaway - zero == pytest.approx(rover5.stick_time(P, a), rel=0.01), f"a = {a}"


def test_paths_ii_and_iii_reverse_a_track_four_times_a_lap_and_path_i_never():
    for path, s, expected in (("I", 53.746, 0), ("II", 55.739, 4), ("III", 55.739, 4)):
        reversals = rover5.track_reversals(make_trajectory(path, s))
        assert len(reversals) == expected, (path, reversals)
        for t, side, a in reversals:
            v, omega = make_trajectory(path, s).body_velocity(t)
            assert abs(v + (-0.5 if side == "L" else 0.5) * dynamics.TRACK_WIDTH * omega) < 1e-9, (path, t, side)


def _first_reversals(fmu_dir, controller, friction):
    sets = {} if friction else {"plant.tau_s": 0.0, "plant.tau_c": 0.0}
    config = RunConfig(path="II", plant=fmu_dir / "RoverPlantDynamic.fmu", controller=fmu_dir / f"{controller}.fmu",
                       stop_time=10.0, output_interval=0.001, sets=sets)
    r, m, _ = run_case(prepare(config))
    return r, m.as_dict()


@pytest.mark.parametrize("controller", ["IntegralController",
                                        pytest.param("KanayamaController", marks=pytest.mark.slow)])
def test_the_error_on_path_ii_is_the_tracks_static_friction(fmu_dir, controller):
    """The first 10 s of path II (two reversals of the left track, at 5.3 and 7.9 s): each time the track is held,
    shorter than (R2) says for the path's own rate (the controller pushes the command on), the largest error comes
    within 0.5 s of the end of a hold and is at least 3 times the error just before; without the friction
    (tau_s = tau_c = 0) the track is never held and the largest error is at most a third of it."""
    r, m = _first_reversals(fmu_dir, controller, friction=True)
    t = r["time"]
    e = np.hypot(r["x"] - r["x_d"], r["y"] - r["y_d"])
    held = np.flatnonzero(r["v_L"] == 0.0)
    runs = np.split(held, np.flatnonzero(np.diff(held) > 1) + 1)
    assert len(runs) == 2, f"{controller}: two holds, got {len(runs)}"
    trajectory = make_trajectory("II", 55.739)
    reversals = rover5.track_reversals(trajectory)[:2]
    for run, (tc, side, a) in zip(runs, reversals):
        assert side == "L" and abs(t[run[0]] - tc) < 0.1, f"{controller}: held where the path reverses the track"
        assert t[run[-1]] - tc < rover5.stick_time(P, a), f"{controller}: freed sooner than the open-loop (R2)"
    worst = int(np.argmax(e))
    assert any(0 <= t[worst] - t[run[-1]] <= 0.5 for run in runs), f"{controller}: max error at {t[worst]} s"
    before = e[np.searchsorted(t, reversals[0][0]) - 1]
    assert e[worst] > 3 * before, (controller, e[worst], before)
    r0, m0 = _first_reversals(fmu_dir, controller, friction=False)
    assert not np.any(r0["v_L"] == 0.0), f"{controller}: without friction no hold"
    assert m0["max_error_m"] < e[worst] / 3, (controller, m0["max_error_m"], e[worst])


@pytest.mark.parametrize("scenario", ["dynamic", "dynamic-odometry"])
def test_the_committed_motor_runs_hold_a_track_at_every_reversal(committed, scenario):
    """What BENCHMARK.md's dynamic and dynamic-odometry sections say: a hold at every reversal (on the true pose,
    one each with the published gains) and none on path I, each shorter than (R2) for the path's own rate; on the
    true pose no error larger than the uncorrected displacement (R2's |a| tau^2 / 4) and the tracks' lag behind
    their commands (the largest error without the friction, eq. M2 of rover_cosim.mechanisms.motors):
    benchmark_report.hold_bound (tests/test_hold_bound.py checks the lag against runs). With the odometry the bound
    is not met (the page says so, and why: the next test, and tests/test_mechanisms_dynodo.py)."""
    analysis = committed["rover5"]["paths"]
    bound = benchmark_report.hold_bound(committed)["bound_m"]
    over = []
    for c in committed["cases"]:
        if c["scenario"] != scenario:
            continue
        reversals = analysis[c["path"]]["reversals"]
        assert c["status"] == "complete" and "motors" in c, c
        # a hold at every reversal; a retuned variant's faster loop, or the odometry's, may stop a track more
        # than once there
        assert c["motors"]["holds"] >= len(reversals), (scenario, c["controller"], c["path"])
        if c["controller"] in CONTROLLERS and scenario == "dynamic":
            assert c["motors"]["holds"] == len(reversals), (c["controller"], c["path"])
        if reversals:
            assert 0 < c["motors"]["longest_hold_s"] < max(r["stick_s"] for r in reversals), \
                (scenario, c["controller"], c["path"])
            if c["metrics"]["max_error_m"] > bound:
                over.append((c["controller"], c["path"]))
        else:
            assert c["motors"]["longest_hold_s"] == 0.0
    assert not over if scenario == "dynamic" else over, (scenario, over)


def _section(page, scenario):
    return page.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]


@pytest.mark.parametrize("scenario", ["dynamic", "dynamic-odometry"])
def test_the_page_says_whether_the_holds_explain_the_largest_errors(committed, scenario):
    """The holds' sentence names the error it quotes (the whole lap's, not the table's after T_s), and says the
    largest error's multiple of the displacement whether or not it is within benchmark_report.hold_bound, and, when it is
    not, what adds the rest (with the odometry: its lag) or that the holds alone do not explain it."""
    h = benchmark_report.rover5_findings(committed, scenario)["holds"]
    there = [c for c in committed["cases"] if c["scenario"] == scenario and c["path"] in h["paths"]]
    most = max(there, key=lambda c: c["metrics"]["max_error_m"])
    shift = max(r["displacement_m"] for p in h["paths"] for r in committed["rover5"]["paths"][p]["reversals"])
    ratio = most["metrics"]["max_error_m"] / shift
    assert h["most_over_displacement"] == pytest.approx(ratio, rel=1e-12), scenario
    text = _section(benchmark.render_markdown(committed), scenario)
    short = benchmark.short_name(most["controller"])
    assert (f"Over the whole lap (the table's errors are after {committed['settings']['settle_time_s']:g} s) the "
            f"largest errors on paths II and III are ") in text, scenario
    assert f"{most['metrics']['max_error_m']:.2e} m ({short}, path {most['path']})" in text, scenario
    bound = benchmark_report.hold_bound(committed)
    assert bound["bound"] == pytest.approx((shift + bound["lag_m"]) / shift, rel=1e-12) and h["bound"] == bound["bound"]
    if ratio <= bound["bound"]:
        assert f"at most {ratio:.3g}× that displacement" in text, scenario
        assert "do not explain" not in text, scenario
    else:
        assert (f"the largest is {ratio:.3g}× that displacement, more than the "
                f"{bound['bound']:.3g}×") in text, scenario
        # what explains the rest: the odometry's lag (rover_cosim.mechanisms.odometry_motors,
        # tests/test_mechanisms_dynodo.py), else the admission that the holds alone do not
        assert ("The rest is the odometry's" in text) != ("so the holds alone do not explain it" in text), scenario
        assert scenario != "dynamic-odometry" or "The rest is the odometry's" in text
    assert f"the lag is the largest error the laws leave without the friction, {bound['lag_m']:.2e} m" in text
    assert scenario == "dynamic" or ratio > bound["bound"], "dynamic-odometry: over the bound"


# -- effort on the motors ---------------------------------------------------------------------------------------


def _effort_run(fmu_dir, scenario, label="PIDController (retuned)", stop=3.0):
    """(the monitor's effort, the same sum on the plant's v_L, v_R rows, on the clamped commands' rows, v_max) of
    ``label`` on path I in ``scenario`` over ``stop`` s, h = 1 ms."""
    retuned = json.loads(COMMITTED.read_text())["retuned"][label]
    config = apply_scenario(scenario, RunConfig(
        path="I", plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / f"{retuned['controller']}.fmu",
        stop_time=stop, output_interval=0.001, sets={f"controller.{k}": v for k, v in retuned["parameters"].items()},
        monitor=BenchmarkMonitor(1.0, 0.01, 10)),
        fmus={name: fmu_dir / f"{name}.fmu" for name in ("RoverPlantDynamic", "OdometrySensor")})
    r, m, _ = run_case(prepare(config))
    d = m.as_dict()
    lim = d["v_max_m_s"]

    def effort(left, right):  # from the first step on: rows 1 .. n
        return (np.sum(np.diff(left[1:]) ** 2) + np.sum(np.diff(right[1:]) ** 2)) / 0.001

    return (d["effort_m2_s3"], effort(r["v_L"], r["v_R"]),
            effort(np.clip(r["v_L_cmd"], -lim, lim), np.clip(r["v_R_cmd"], -lim, lim)), d["saturated_fraction"])


def test_on_the_motors_effort_is_the_tracks_and_the_motors_filter_the_commands_jumps(fmu_dir):
    """What the Metrics' definition of effort says for RoverPlantDynamic: the monitor differences the plant's
    v_L, v_R, the track speeds after the motors; the same sum on the held (clamped) commands of the same run is more
    than 100 times as large (PID (retuned) on path I with the odometry, 3 s: seen 17.7 against 8.1e+03 m^2/s^3), of
    the order of the kinematic plant's, where effort is the commands' own."""
    motors, tracks, commands, saturated = _effort_run(fmu_dir, "dynamic-odometry")
    assert motors == pytest.approx(tracks, rel=1e-9), "dynamic-odometry: the effort is the track speeds'"
    assert commands > 100 * motors, ("dynamic-odometry: the commands jump", commands, motors)
    assert saturated > 0.3, ("dynamic-odometry: the commands at the limit", saturated)
    kinematic, wheels, kinematic_commands, _ = _effort_run(fmu_dir, "odometry")
    assert kinematic == pytest.approx(wheels, rel=1e-9) and wheels == pytest.approx(kinematic_commands, rel=1e-9), \
        "odometry: the applied wheel speeds are the held commands"
    assert kinematic > 100 * motors and 0.5 < commands / kinematic < 2, ("the commands alike", commands, kinematic)


def test_the_effort_definition_says_what_it_is_on_the_motors(committed):
    """The Metrics' list states that on RoverPlantDynamic effort is the tracks' (not comparable with the kinematic
    plant's), with the committed example: the controller with the most effort on the kinematic plant with the
    odometry, against its effort on the motors with the odometry, and its commands' share at the limit there."""
    def total(scenario, c):
        runs = [x for x in committed["cases"] if x["scenario"] == scenario and x["controller"] == c]
        return sum(x["metrics"]["effort_m2_s3"] for x in runs), max(x["metrics"]["saturated_fraction"] for x in runs)

    label = max((c for c in committed["controllers"]
                 if any(x["scenario"] == "dynamic-odometry" and x["controller"] == c for x in committed["cases"])),
                key=lambda c: total("odometry", c)[0])
    assert label == "PIDController (retuned)"
    (kinematic, _), (motors, saturated) = total("odometry", label), total("dynamic-odometry", label)
    line = next(x for x in benchmark.render_markdown(committed).splitlines() if x.startswith("- **Effort**"))
    assert "On RoverPlantDynamic the applied wheel speeds are the plant's track speeds" in line
    assert "not comparable with the kinematic plant's" in line
    assert (f"PID (retuned), summed over the paths, has {kinematic:.3g} m²/s³ in odometry and {motors:.3g} m²/s³ in "
            f"dynamic-odometry ({kinematic / motors:.3g}× less), though its commands there are at the limit on up to "
            f"{100 * saturated:.1f} %") in line, line


# -- the odometry's sample-and-hold ---------------------------------------------------------------------------


def _along_track(fmu_dir, controller, counts_per_rev, stop=16.0):
    config = RunConfig(path="I", plant=fmu_dir / "RoverPlant.fmu", controller=fmu_dir / f"{controller}.fmu",
                       sensor={"counts_per_rev": counts_per_rev}, sensor_fmu=fmu_dir / "OdometrySensor.fmu",
                       stop_time=stop, output_interval=0.001)
    r, _, _ = run_case(prepare(config))
    w = r["time"] >= 10.0
    tx, ty = r["xdot_d"][w], r["ydot_d"][w]
    along = ((r["x"][w] - r["x_d"][w]) * tx + (r["y"][w] - r["y_d"][w]) * ty) / np.hypot(tx, ty)
    return along.mean(), np.sqrt(np.mean((r["x"][w] - r["x_d"][w]) ** 2 + (r["y"][w] - r["y_d"][w]) ** 2))


def _lag():
    v, _ = make_trajectory("I", 53.746).body_velocity(0.0)
    return rover5.sample_hold_lag(v, odometry.SAMPLE_PERIOD, 0.001)


@pytest.mark.parametrize("controller", [CONTROLLERS[0]] + [pytest.param(c, marks=pytest.mark.slow)
                                                           for c in CONTROLLERS[1:]])
def test_with_odometry_the_robot_runs_ahead_by_the_sample_and_hold_lag(fmu_dir, controller):
    """Path I at its constant 0.234 m/s, odometry at 100 Hz with exact counts (1e6 a revolution): over t = 10-16 s
    the robot runs v (T_s - h)/2 = 1.05 mm ahead of the path, within 5 % (seen: 2 %)."""
    ahead, _ = _along_track(fmu_dir, controller, 1e6)
    assert ahead == pytest.approx(_lag(), rel=0.05), controller


@pytest.mark.slow
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_with_the_rover_5s_counts_the_error_is_the_lag_within_a_count(fmu_dir, controller):
    """As above with the Rover 5's counts: the RMS error stays within one count, r dphi = 0.57 mm, of the lag (the
    committed odometry runs are checked the same way below, in the default suite)."""
    _, rms = _along_track(fmu_dir, controller, odometry.COUNTS_PER_REV)
    assert abs(rms - _lag()) <= P["r"] * odometry.count_angle(), (controller, rms, _lag())


def test_the_committed_odometry_runs_on_path_i_are_the_lag_within_a_count(committed):
    f = committed["rover5"]
    lag, count = f["paths"]["I"]["sample_hold_lag_m"], f["odometry"]["count_m"]
    for c in CONTROLLERS:
        (case,) = [x for x in committed["cases"] if (x["scenario"], x["controller"], x["path"]) == ("odometry", c, "I")]
        assert abs(case["metrics"]["settled_rms_error_m"] - lag) <= count, c


# -- slip ----------------------------------------------------------------------------------------------------


def test_the_slip_prediction_on_path_i_is_the_wider_circle():
    """Tracking its odometry exactly, a robot with chi = 1.5 drives path I's 2 m circle as a 3 m one: after the lap
    (2 pi of the odometry's heading, 2 pi / 1.5 of its own) it is the chord 2 R sin(pi/1.5) = 5.196 m from the
    start, where the path ends."""
    trajectory = make_trajectory("I", 53.746)
    worst, end = rover5.slip_prediction(trajectory, 1.5, reference_start(trajectory, dynamics.TRACK_WIDTH))
    assert end == pytest.approx(2 * 3.0 * math.sin(math.pi / 1.5), rel=1e-6)
    assert worst == pytest.approx(end, rel=1e-9), "the error grows all lap"
    # without slip the robot is on the path, to the midpoint rule's O(step^2) (seen: 2.3e-9 m at step 1 ms)
    assert rover5.slip_prediction(trajectory, 1.0, reference_start(trajectory, dynamics.TRACK_WIDTH))[0] < 1e-8


def test_the_committed_slip_runs_are_the_predicted_geometry(committed):
    f = committed["rover5"]["paths"]
    for c in committed["cases"]:
        if c["scenario"] == "slip":
            predicted = f[c["path"]]["slip"]["settled_max_error_m"]
            assert c["metrics"]["settled_max_error_m"] == pytest.approx(predicted, rel=0.05), (c["controller"],
                                                                                                c["path"])


# -- the committed Rover 5 numbers ----------------------------------------------------------------------------


def test_the_committed_analysis_is_what_the_code_computes_now(committed):
    time_scales = {p: committed["path_facts"][p]["time_scale"] for p in committed["paths"]}
    assert committed["rover5"] == json.loads(json.dumps(rover5.analysis(paths=committed["paths"],
                                                                          time_scales=time_scales)))


def test_the_committed_dynamic_runs_stay_below_the_battery(committed):
    V = committed["rover5"]["motors"]["V_bat_V"]
    for c in committed["cases"]:
        if "motors" in c:
            m = c["motors"]
            assert 0 < m["max_voltage_V"] <= V * (1 + 1e-12), c
            assert (m["voltage_limited_fraction"] > 0) == (m["max_voltage_V"] >= V * (1 - 1e-9)), c
            assert m["max_current_A"] < committed["rover5"]["motors"]["I_stall_A"], c
        if c["scenario"] == "dynamic":   # the peak is the steady voltage of the fastest track
            steady = committed["rover5"]["paths"][c["path"]]["steady_voltage_at_peak_V"]
            assert c["motors"]["max_voltage_V"] == pytest.approx(steady, abs=0.05), (c["controller"], c["path"])


def test_the_benchmark_cache_keeps_the_motor_metrics_where_a_run_has_them(tmp_path):
    """The benchmark's cache schema: a run on the motors keeps its motor metrics (checked), a run without motors is
    complete without them, and a motor metric out of range is a damaged entry."""
    from types import SimpleNamespace

    from rover_cosim import sweep
    from rover_cosim.monitors import MOTOR_METRICS

    schema = benchmark._cache_schema()
    assert {k for k, c in schema.metrics.items() if c.absent_ok} == set(MOTOR_METRICS)
    base = {k: 0.0 for k, c in schema.metrics.items() if not c.absent_ok}
    base.update(samples=3, settled_samples=1, trace_samples=3, trace_max_error_m=[0.0], step_s=0.001)
    motors = {"max_voltage_V": 6.77, "voltage_limited_fraction": 0.0, "max_current_A": 1.1, "holds": 4,
              "longest_hold_s": 0.32}
    point = SimpleNamespace(coords={"path": "II", "controller": "IntegralController", "scenario": "dynamic"})
    for metrics, kept in ((base, False), ({**base, **motors}, True), ({**base, **motors, "holds": -1}, None)):
        entry = tmp_path / "entry.json"
        entry.write_text(json.dumps({"status": "complete", "reason": None, "wall_time_s": 1.0, "metrics": metrics,
                                     "coords": point.coords}))
        outcome, why = sweep.check_cache_entry(entry, point, schema)
        if kept is None:
            assert outcome is None and why.startswith("metrics.holds = -1"), why
        else:
            assert why is None and ("max_voltage_V" in outcome["metrics"]) == kept, why
            if kept:
                assert {k: outcome["metrics"][k] for k in MOTOR_METRICS} == motors


# -- the report's section: facts ---------------------------------------------------------------------------


REPRODUCTION = REPO / "docs" / "reproduction" / "results.json"


def test_the_section_is_the_committed_numbers(committed):
    """rover5.section: each row the benchmark's case of the paper's controller, each summary over its paths."""
    f = rover5.section(committed)
    assert [r["path"] for r in f["rows"]] == ["I", "II", "III"]
    for row in f["rows"]:
        for key, scenario in rover5.SECTION_SCENARIOS.items():
            for tag, label in (("", "IntegralController"), ("_retuned", "IntegralController (retuned)")):
                cases = [c for c in committed["cases"] if (c["scenario"], c["controller"], c["path"]) ==
                         (scenario, label, row["path"])]
                if not cases:
                    assert row[key + tag] is None, (key + tag, row["path"])
                    continue
                (case,) = cases
                assert row[key + tag] == {**case["metrics"], **case.get("motors", {}), **(
                    {"battery_limit_reached": case["motors"]["voltage_limited_fraction"] > 0} if "motors" in case
                    else {})}, (key + tag, row["path"])
    dyn = f["summary"]["dynamic"]
    assert dyn["worst_max_error_m"] == max(r["dynamic"]["max_error_m"] for r in f["rows"])
    assert dyn["tracks_on_every_path"] == all(r["dynamic"]["tube_time_s"] is not None for r in f["rows"])
    assert dyn["max_voltage_V"] == max(r["dynamic"]["max_voltage_V"] for r in f["rows"])
    assert f["summary"]["slip_retuned"] is None, "the slip scenario runs the published gains only"
    assert f["rule"]["omega_star_rad_s"] == committed["rover5"]["rule"]["omega_star_rad_s"]
    assert f["loop_faster_than_motors"] == (f["paper"]["crossover_kinematic_rad_s"] >
                                            f["motors"]["bandwidth_turning_rad_s"])
    assert [c["name"] for c in f["controllers"]] == committed["controllers"], "every controller the benchmark ran"
    assert f["quiet_paths"] == ["I"] and f["busy_paths"] == ["II", "III"], "path I never reverses a track"
    assert [x["name"] for x in f["speedups"]] == ["KanayamaController", "PIDController", "SlidingModeController"]
    for x in f["speedups"]:
        worst = {c["name"]: c["dynamic"]["worst_max_error_m"] for c in f["controllers"]}
        assert x["dynamic_over_published"] == worst[x["name"] + benchmark.RETUNED] / worst[x["name"]], x
        assert x["alpha"] == committed["rover5"]["retuning"][x["name"]]["alpha"], x


def test_the_reproduction_report_quotes_the_committed_benchmark(committed):
    """docs/reproduction/results.json keeps what its section uses of docs/benchmark/results.json, as it is now:
    regenerate the report after the benchmark (`rover-cosim report`)."""
    kept = json.loads(REPRODUCTION.read_text()).get("rover5")
    assert kept is not None, "the committed report has no section 'On a real Rover 5': run `rover-cosim report`"
    assert kept == rover5.report_input(committed), \
        "docs/reproduction/ quotes another benchmark than docs/benchmark/: run `rover-cosim report`"


@pytest.mark.parametrize("content, message", [
    (None, "no such file"),
    ("not json", "not a benchmark's results.json (JSONDecodeError"),
    ("{}", "not a benchmark's results.json (KeyError: 'scenarios')"),
    ('{"scenarios": [{"name": "nominal"}], "rover5": {}}', "has no `dynamic` scenario"),
])
def test_report_refuses_a_benchmark_file_it_cannot_quote_in_one_line(tmp_path, capsys, content, message):
    """`rover-cosim report --benchmark FILE`: a missing or unusable file is refused with exit 2 and one line naming
    it, before the output folder is made or anything runs."""
    from rover_cosim import cli

    file = tmp_path / "results.json"
    if content is not None:
        file.write_text(content)
    out = tmp_path / "rep"
    code = cli.main(["report", "--benchmark", str(file), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, (content, err)
    assert err.count("\n") == 1 and err.startswith(f"rover-cosim: --benchmark {file}: ") and message in err, err
    assert not out.exists(), "nothing made"


if __name__ == "__main__":   # print the predicted and measured figures
    wc0, pm0 = rover5.phase_margin(P, 100.0, motors=False)
    wc, pm = rover5.phase_margin(P, 100.0)
    print(f"steering loop, omega_n = 100: kinematic crossover {wc0:.2f} rad/s, PM {math.degrees(pm0):.2f} deg; "
          f"with the motors {wc:.2f} rad/s, PM {math.degrees(pm):.2f} deg; omega* (45 deg) = "
          f"{rover5.max_omega_n(P):.3f} rad/s")
    from rover_cosim_build import build_fmus
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        build_fmus.build(Path(tmp), ["RoverPlant", "RoverPlantDynamic", "IntegralController"])
        for plant, omega_n in (getattr(item, "values", item) for item in SWEEP):
            omega_n = rover5.max_omega_n(P) if omega_n is None else omega_n
            t, e = _heading_run(Path(tmp), plant, omega_n)
            print(f"{plant:18} omega_n = {omega_n:7.3f}: heading overshoot measured {-e.min():.4f}, predicted "
                  f"{rover5.heading_overshoot(P, omega_n, motors=plant == 'RoverPlantDynamic'):.4f}")
