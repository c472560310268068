"""The controller benchmark (issue 12, parts 2 and 3).

Scenarios as data, the pose sensor in the diagram, the per-step monitor, the
sweep planning over several controllers, `rover-cosim benchmark` on a tiny
subset (local pool and Dask, fresh and cached: the same bytes), and the
committed docs/benchmark/ against its results.json, without rerunning it
(a few cheap committed runs are rerun and compared).
"""
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rover_cosim import benchmark
from rover_cosim.diagram import FIGURE3_CONNECTIONS, FIGURE3_ORDER, FIGURE3_SENSOR_CONNECTIONS, FIGURE3_SENSOR_ORDER
from rover_cosim.monitors import BenchmarkMetrics, BenchmarkMonitor
from rover_cosim.results import TrackingMetrics
from rover_cosim.scenario import (SCENARIOS, ConfigError, RunConfig, apply_scenario, diagram_for, parameter_defaults,
                                  prepare, run_case, scenario_named)

REPO = Path(__file__).resolve().parents[1]
COMMITTED = REPO / "docs" / "benchmark"
CONTROLLERS = benchmark.CONTROLLERS


@pytest.fixture
def fmus(fmu_dir):
    """Every FMU the benchmark needs, from the session's build."""
    return {name: fmu_dir / f"{name}.fmu" for name in ("RoverPlant", "PoseSensor", "RoverPlantDynamic",
                                                       "OdometrySensor") + CONTROLLERS}


def _config(fmus, controller="IntegralController", **kw):
    return RunConfig(plant=fmus["RoverPlant"], controller=fmus[controller], sensor_fmu=fmus["PoseSensor"], **kw)


# -- the diagram and the scenarios ----------------------------------------------------------------


def test_figure3_is_unchanged_without_a_sensor(fmus):
    case = prepare(_config(fmus, path="II", stop_time=1))
    d = diagram_for(case)
    assert d.connections == FIGURE3_CONNECTIONS and d.order == FIGURE3_ORDER
    assert [i.name for i in d.instances] == ["trajectory", "controller", "plant"]
    assert set(case.parameters) == {"plant", "controller"} and case.fmu_digests is None


def test_a_sensor_goes_between_plant_and_controller(fmus):
    case = prepare(_config(fmus, path="II", stop_time=1, sensor={"seed": 3, "sigma_x": 0.001},
                           sets={"sensor.bias_y": 0.002}))
    d = diagram_for(case)
    assert d.connections == FIGURE3_SENSOR_CONNECTIONS and d.order == FIGURE3_SENSOR_ORDER
    assert ("plant.x", "sensor.x") in d.connections and ("sensor.x_meas", "controller.x") in d.connections
    assert not any(src.startswith("plant.") and dst.startswith("controller.") for src, dst in d.connections), \
        "no pose reaches the controller around the sensor"
    assert {k: v for k, v in case.parameters["sensor"].items() if v} == {"seed": 3, "sigma_x": 0.001, "bias_y": 0.002}
    with pytest.raises(ConfigError, match="sensor has no parameter 'gain'; it has: seed, sigma_x"):
        prepare(_config(fmus, stop_time=1, sensor={"gain": 1.0}))
    with pytest.raises(ConfigError, match="unknown instance 'sensor'; instances are plant, controller"):
        prepare(_config(fmus, stop_time=1, sets={"sensor.sigma_x": 0.1}))


@pytest.mark.parametrize("path", ["I", "II", "III"])
def test_offset_start_is_the_lateral_offset_away_from_the_path_to_the_left(fmus, path):
    on = prepare(_config(fmus, path=path, stop_time=1)).parameters["plant"]
    off = prepare(_config(fmus, path=path, stop_time=1, offset=(0.1, 0.3))).parameters["plant"]
    dx, dy = off["x0"] - on["x0"], off["y0"] - on["y0"]
    assert math.hypot(dx, dy) == pytest.approx(0.1, abs=1e-15), f"path {path}: initial error 0.1 m"
    assert math.cos(on["theta0"]) * dy - math.sin(on["theta0"]) * dx == pytest.approx(0.1, abs=1e-15), \
        f"path {path}: to the left of the heading"
    assert off["theta0"] == on["theta0"] + 0.3
    with pytest.raises(ConfigError, match="offset"):
        prepare(_config(fmus, stop_time=1, offset=(0.1, math.nan)))


def test_scenarios_are_data_and_change_only_what_they_name(fmus):
    names = [s.name for s in SCENARIOS]
    assert names == ["nominal", "offset", "noise", "bias", "mismatch", "tight", "h5", "h20", "dynamic", "odometry",
                     "dynamic-odometry", "slip"]
    nominal = prepare(_config(fmus, path="II"))
    for s in SCENARIOS:
        case = prepare(apply_scenario(s.name, _config(fmus, path="II"), fmus=fmus))
        assert case.time_scale == nominal.time_scale, f"{s.name}: the nominal path"
        assert case.config.step == (s.step or 0.001), s.name
        assert ("sensor" in case.parameters) == (s.sensor is not None), s.name
        assert case.fmus["plant"] == fmus[s.plant or "RoverPlant"], s.name
        if s.sensor is not None:
            assert case.fmus["sensor"] == fmus[s.sensor_fmu or "PoseSensor"], s.name
        if s.plant:   # another plant: its own parameters; the start and what the scenario sets are the nominal's
            defaults = parameter_defaults(fmus[s.plant])
            assert {k for k, v in case.parameters["plant"].items() if v != defaults[k]} == \
                {"x0", "y0", "theta0", "v_L0", "v_R0"} | {k.split(".")[1] for k in dict(s.sets)}, s.name
            for k in ("x0", "y0", "theta0"):
                assert case.parameters["plant"][k] == nominal.parameters["plant"][k], (s.name, k)
            assert case.parameters["controller"] == nominal.parameters["controller"], s.name
            continue
        changed = {f"{inst}.{k}" for inst in ("plant", "controller") for k, v in case.parameters[inst].items()
                   if v != nominal.parameters[inst][k]}
        expected = set(dict(s.sets)) | ({"plant.x0", "plant.y0", "plant.theta0"} if s.offset else set())
        if s.name == "mismatch":   # the wheel base also sets the start's wheel speeds (v -/+ b omega / 2)
            expected |= {"controller.v_L0", "controller.v_R0"}
        if s.offset:   # along the normal: on path II the start heads along y, so y0 moves by 6e-18 m, i.e. not at all
            assert expected - {"plant.y0"} <= changed <= expected, s.name
        else:
            assert changed == expected, s.name
    assert dict(scenario_named("mismatch").sets) == {"plant.k_L": 0.95, "plant.b": 0.30}, "the controller keeps b"
    assert dict(scenario_named("tight").sets) == {"plant.v_max": 0.24, "controller.v_max": 0.24}
    with pytest.raises(ConfigError, match="scenario 'fog' is unknown: must be one of nominal, offset"):
        scenario_named("fog")


def test_a_scenario_keeps_the_users_own_settings(fmus):
    config = apply_scenario("tight", _config(fmus, path="I", sets={"plant.v_max": 0.26}, time_scale=60.0))
    assert config.sets == {"plant.v_max": 0.26, "controller.v_max": 0.24} and config.time_scale == 60.0


# -- the monitor ------------------------------------------------------------------------------------


class _Loop:
    """Drive a monitor by hand: ``feed(e, v_L, v_R, cmd_L, cmd_R, theta, xdot, ydot)`` is one sample (t0, then
    after each step)."""

    def __init__(self, monitor):
        self.values = [0.0] * 11
        monitor.attach({p: (self.values, i) for i, p in enumerate(BenchmarkMetrics.ports)})
        self.monitor = monitor

    def feed(self, e, v_L=0.0, v_R=0.0, cmd_L=None, cmd_R=None, theta=0.0, xdot=1.0, ydot=0.0):
        self.values[:] = [e, 0.0, 0.0, 0.0, v_L, v_R, v_L if cmd_L is None else cmd_L, v_R if cmd_R is None else cmd_R,
                          theta, xdot, ydot]
        self.monitor.update()


def _metrics(errors, step=0.1, settle=0.25, tube=0.01, v_max=0.3, **wheels):
    m = BenchmarkMetrics(v_max, step, len(errors) - 1, settle, tube, bins=2)
    loop = _Loop(m)
    for j, e in enumerate(errors):
        loop.feed(e, **{k: v[j] for k, v in wheels.items()})
    return m.as_dict()


def test_settled_error_is_taken_from_the_settling_window_on():
    d = _metrics([0.5, 0.4, 0.3, 0.02, 0.01, 0.03])   # t = 0, 0.1, ..., 0.5; window t >= 0.25: samples 3, 4, 5
    assert d["settled_samples"] == 3
    assert d["settled_max_error_m"] == pytest.approx(0.03, rel=1e-15)
    assert d["settled_rms_error_m"] == pytest.approx(math.sqrt((0.02 ** 2 + 0.01 ** 2 + 0.03 ** 2) / 3), rel=1e-15)
    assert d["max_error_m"] == pytest.approx(0.5, rel=1e-15)
    assert d["trace_max_error_m"] == pytest.approx([0.5, 0.03]), "the largest error in each bin"


@pytest.mark.parametrize("errors, entered, first", [
    ([0.05, 0.005, 0.02, 0.004, 0.003], 0.3, 0.1),   # in at 0.1 s, out again, in for good at 0.3 s
    ([0.005, 0.004, 0.003], 0.0, 0.0),               # never out: 0
    ([0.05, 0.005, 0.02], None, 0.1),                # ends outside: never
    ([0.05, 0.04], None, None),
])
def test_tube_time_is_when_the_error_enters_for_good(errors, entered, first):
    d = _metrics(errors)
    assert d["tube_time_s"] == (pytest.approx(entered) if entered is not None else None), errors
    assert d["tube_first_entry_s"] == (pytest.approx(first) if first is not None else None), errors


def test_growth_is_the_least_squares_slope_of_the_settled_error():
    # settled window t >= 0.25: samples 3..7 at t = 0.3 ... 0.7, e = 0.01 + 0.02 t, plus noise that sums to 0
    errors = [0.5, 0.4, 0.3] + [0.01 + 0.02 * (0.1 * j) + n for j, n in zip(range(3, 8), (1e-3, -1e-3, 0, -1e-3, 1e-3))]
    d = _metrics(errors)
    slope = np.polyfit([0.1 * j for j in range(3, 8)], errors[3:], 1)[0]
    assert d["settled_growth_m_s"] == pytest.approx(slope, rel=1e-12) and slope == pytest.approx(0.02, rel=1e-12)
    assert _metrics([0.5, 0.4, 0.3, 0.02])["settled_growth_m_s"] is None, "one settled sample: no slope"


def test_settled_speeds_are_the_robots_mean_and_the_paths_mean():
    m = BenchmarkMetrics(0.3, 0.1, 4, 0.25, 0.01, bins=2)
    loop = _Loop(m)
    # samples 3 and 4 are settled; the robot's speed over those steps 0.2 and 0.1, the path's 0.25 and 0.15
    for j, (v, (xd, yd)) in enumerate(zip((0.9, 0.9, 0.9, 0.2, 0.1), ((1, 0), (1, 0), (1, 0), (0.15, 0.2), (0.09, 0.12)))):
        loop.feed(0.0, v_L=v, v_R=v, xdot=xd, ydot=yd)
    d = m.as_dict()
    assert d["settled_mean_speed_m_s"] == pytest.approx(0.15, rel=1e-12)
    assert d["settled_mean_v_L_m_s"] == d["settled_mean_v_R_m_s"] == d["settled_mean_speed_m_s"]
    assert d["settled_path_speed_m_s"] == pytest.approx(0.2, rel=1e-12)


def test_turning_is_the_robots_heading_change_and_the_paths_tangent_unwrapped():
    m = BenchmarkMetrics(0.3, 0.1, 8, 0.25, 0.01, bins=2)
    loop = _Loop(m)
    # the path's tangent turns clockwise through -pi - 0.5 rad, across the wrap at +-pi; the robot turns -3 rad
    for j in range(9):
        a = -j * (math.pi + 0.5) / 8
        loop.feed(0.0, theta=1.0 - 3.0 * j / 8, xdot=math.cos(a), ydot=math.sin(a))
    d = m.as_dict()
    assert d["path_turned_rad"] == pytest.approx(-math.pi - 0.5, rel=1e-12)
    assert d["turned_rad"] == pytest.approx(-3.0, rel=1e-12)


def test_the_wide_tube_is_entered_for_good_like_the_tube():
    d = _metrics([0.08, 0.04, 0.06, 0.03, 0.02, 0.005, 0.004])   # 5 cm for good at 0.3 s, 1 cm at 0.5 s
    assert d["final_error_m"] == pytest.approx(0.004, rel=1e-15)
    assert d["wide_tube_m"] == pytest.approx(0.05) and d["wide_tube_time_s"] == pytest.approx(0.3)
    assert d["tube_time_s"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="wide = 1.0 is out of range: must be a finite number > 1"):
        BenchmarkMonitor(10.0, 0.01, 10, wide=1.0)


def test_effort_sums_the_squared_wheel_changes_from_the_first_step_over_h():
    # sample 0 (t0) is before any command; changes between the steps' speeds: 0.1 (left), then 0.05 (right)
    d = _metrics([0, 0, 0, 0], step=0.01, v_L=[9.0, 0.1, 0.2, 0.2], v_R=[9.0, 0.1, 0.1, 0.15])
    assert d["effort_m2_s3"] == pytest.approx((0.1 ** 2 + 0.05 ** 2) / 0.01, rel=1e-12)


def test_saturation_counts_the_commands_not_the_applied_speeds():
    # wheel gain 0.9: the command is at the limit, the applied speed 0.9 of it never is
    d = _metrics([0, 0, 0, 0, 0], v_max=0.25, v_L=[0, 0.225, 0.225, 0.2, 0.2], v_R=[0.0] * 5,
                 cmd_L=[0, 0.25, 0.25, 0.2, 0.3], cmd_R=[0.0] * 5)
    assert d["saturated_fraction"] == 0.75, "3 of the 4 steps: at and beyond the limit"
    assert d["applied_saturated_fraction"] == 0.0
    assert d["max_command_m_s"] == 0.3


def test_in_the_loop_the_monitor_agrees_with_tracking_metrics_and_run_keeps_its_default(fmus):
    config = _config(fmus, path="I", stop_time=2, offset=(0.1, 0.3), sets={"plant.k_L": 0.9, "plant.k_R": 0.9})
    plain = run_case(prepare(config))[1]
    assert isinstance(plain, TrackingMetrics), "without RunConfig.monitor, run_case keeps TrackingMetrics"
    d = run_case(prepare(replace(config, monitor=BenchmarkMonitor(0.5, 0.01, 10))))[1].as_dict()
    t = plain.as_dict()
    assert d["max_error_m"] == t["max_error_m"] and d["rms_error_m"] == t["rms_error_m"], "the same error, bit for bit"
    assert d["samples"] == t["samples"] == 2001
    assert d["applied_saturated_fraction"] == 0.0 == t["saturated_fraction"], "k = 0.9: applied speeds under v_max"
    assert d["saturated_fraction"] > 0.1, "while the commands are at the limit on part of the steps"


# -- planning over several controllers --------------------------------------------------------------


def test_plan_each_gives_every_case_its_own_fmus_and_keeps_plain_ids(fmus):
    from rover_cosim.results import sha256
    from rover_cosim.sweep import plan, plan_each

    items = benchmark.benchmark_items(["I"], {c: fmus[c] for c in CONTROLLERS[:2]},
                                      [scenario_named("nominal"), scenario_named("noise")], fmus=fmus, stop_time=1)
    p = plan_each(items)
    assert [pt.coords for pt in p.points][:2] == [
        {"path": "I", "controller": "IntegralController", "scenario": "nominal"},
        {"path": "I", "controller": "KanayamaController", "scenario": "nominal"}]
    assert p.columns[:3] == ["path", "controller", "scenario"]
    assert sorted(p.fmus) == ["IntegralController", "KanayamaController", "PoseSensor", "RoverPlant"]
    for pt in p.points:
        assert pt.case.fmu_digests == {inst: sha256(path) for inst, path in pt.case.fmus.items()}
    assert len({pt.case_id for pt in p.points}) == 4
    # without a monitor or sensor, a case has the id plan() gives it
    config = _config(fmus, path="I", stop_time=1)
    assert plan_each([({"path": "I"}, config)]).points[0].case_id == plan(config, ["I"], {}).points[0].case_id
    with_monitor = plan_each([({"path": "I"}, replace(config, monitor=benchmark.MONITOR))])
    assert with_monitor.points[0].case_id != plan(config, ["I"], {}).points[0].case_id


def test_a_dask_task_finds_its_cases_fmus_by_digest(fmus):
    """dask_point with every FMU of the sweep shipped: the case runs with its own (no cluster needed)."""
    from rover_cosim.sweep import dask_cleanup, dask_point, plan_each, run_point

    items = benchmark.benchmark_items(["II"], {"PIDController": fmus["PIDController"]}, [scenario_named("bias")],
                                      fmus=fmus, stop_time=0.5)
    p = plan_each(items)
    shipped = {label: (p.digests[label], path.name, path.read_bytes()) for label, path in p.fmus.items()}
    case = p.points[0].case
    try:
        local = run_point(case)
        remote = dask_point(replace(case, fmus={}), shipped)
    finally:
        # unload this process's FMUs: a sweep forked from here later would inherit them (see the report)
        dask_cleanup()
    assert remote["status"] == local["status"] == "complete", remote["reason"]
    assert remote["metrics"] == local["metrics"]


# -- `rover-cosim benchmark` on a tiny subset ----------------------------------------------------------


def _tiny(fmus, out, cache, log=None, **kw):
    return benchmark.run_benchmark(out, cache, paths=("I",), controllers=("IntegralController", "PIDController"),
                                   scenarios=("noise", "offset"), stop_time=3.0, fmus=fmus,
                                   monitor=BenchmarkMonitor(settle_time=1.0, tube=0.01, bins=40), progress=False,
                                   log=log, **kw)


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_benchmark_writes_a_report_from_its_results_and_the_same_bytes_fresh_or_cached(fmus, tmp_path):
    said = []
    results = _tiny(fmus, tmp_path / "a", tmp_path / "cache", log=said.append, workers=2)
    files = _files(tmp_path / "a")
    assert sorted(files) == ["BENCHMARK.md", "figures/error-noise.png", "figures/error-offset.png", "results.json"]
    assert files["figures/error-offset.png"][:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(files["results.json"]) == results
    assert files["BENCHMARK.md"].decode() == benchmark.render_markdown(results)
    assert [s["name"] for s in results["scenarios"]] == ["offset", "noise"], "in the table's order"
    assert len(results["cases"]) == 4 and all(c["status"] == "complete" for c in results["cases"])
    assert "4 runs: 4 run now, 0 from the cache" in said[-1]
    assert b"**Every run stops at t = 3 s**" in files["BENCHMARK.md"]

    said.clear()
    _tiny(fmus, tmp_path / "b", tmp_path / "cache", log=said.append, workers=1)   # from the cache
    assert "4 runs: 0 run now, 4 from the cache" in said[-1]
    assert _files(tmp_path / "b") == files, "cached: the same bytes"
    _tiny(fmus, tmp_path / "c", tmp_path / "cache2", workers=1)                     # fresh, one worker
    assert _files(tmp_path / "c") == files, "fresh, another worker count: the same bytes"


def test_benchmark_command_on_dask_writes_the_same_bytes_as_the_local_pool(fmus, tmp_path):
    """`rover-cosim benchmark --dask local` in its own process (a LocalCluster leaves threads behind in this one)."""
    import shutil
    import subprocess
    import sys

    pytest.importorskip("distributed")
    (tmp_path / "build" / "fmus").mkdir(parents=True)
    for path in fmus.values():   # the FMUs under test, where the command looks for them
        shutil.copy(path, tmp_path / "build" / "fmus")
    subset = ["--path", "II", "--controller", "KanayamaController,SlidingModeController", "--scenario", "bias,h20",
              "--stop-time", "2"]
    p = subprocess.run([sys.executable, "-m", "rover_cosim.cli", "benchmark", *subset, "--dask", "local",
                        "--workers", "2", "--out", "dask", "--cache", "dask-cache"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[-1] == "dask/BENCHMARK.md" and "Traceback" not in p.stderr, p.stderr
    assert [line.split()[0] for line in p.stdout.splitlines()[:2]] == ["bias", "h20"], "a ranking per scenario"
    benchmark.run_benchmark(tmp_path / "local", tmp_path / "local-cache", paths=("II",),
                            controllers=("KanayamaController", "SlidingModeController"), scenarios=("bias", "h20"),
                            stop_time=2.0, fmus=fmus, workers=2, progress=False,
                            command="rover-cosim benchmark --out dask --scenario bias,h20 "
                                    "--controller KanayamaController,SlidingModeController --path II --stop-time 2")
    assert _files(tmp_path / "dask") == _files(tmp_path / "local"), "on Dask: the same bytes (and the command quoted)"


def test_benchmark_command_help_and_bad_input(tmp_path, capsys, monkeypatch):
    from rover_cosim.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["benchmark", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert "--scenario NAME,..." in text and "mismatch:" in text and "--dask ADDRESS" in text
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("not a folder\n")
    for args, fragment in [
        (["--scenario", "fog"], "scenario 'fog' is unknown: must be one of nominal, offset"),
        (["--controller", "Bang"], "--controller 'Bang' is unknown: must be one of IntegralController"),
        (["--controller", "mine.fmu"], "--controller mine.fmu: no such FMU file"),
        (["--workers", "0"], "--workers 0 is out of range"),
        (["--path", "IV"], "unknown path 'IV'"),
        (["--out", "afile/dir"], "afile exists and is a file, not a folder"),   # missing parents are made
        (["--stop-time", "-1"], "must be a finite number of seconds > 0"),
        (["--out", "x", "--cache", "x"], "--out and --cache are both x"),
    ]:
        assert main(["benchmark", *args]) == 2, args
        err = capsys.readouterr().err
        assert fragment in err and len(err.strip().splitlines()) == 1, (args, err)
    assert not (tmp_path / "docs").exists() and not (tmp_path / "build").exists(), "nothing written"


# -- the committed report -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def committed():
    path = COMMITTED / benchmark.RESULTS_NAME
    if not path.is_file():
        pytest.fail(f"{path} is missing: run `rover-cosim benchmark` and commit docs/benchmark/")
    return json.loads(path.read_text())


def test_committed_markdown_is_rendered_from_committed_results(committed):
    assert (COMMITTED / benchmark.REPORT_NAME).read_text() == benchmark.render_markdown(committed), \
        "docs/benchmark/BENCHMARK.md differs from render_markdown(results.json): run `rover-cosim benchmark`"


def test_committed_report_is_the_full_benchmark_with_todays_scenarios(committed):
    assert committed["paths"] == ["I", "II", "III"]
    retuned = [c + benchmark.RETUNED for c in CONTROLLERS]
    assert committed["controllers"] == list(CONTROLLERS) + retuned
    assert committed["scenarios"] == [s.as_dict() for s in SCENARIOS], "the scenario table changed: rerun"
    assert committed["settings"] == {"settle_time_s": benchmark.MONITOR.settle_time, "tube_m": benchmark.MONITOR.tube,
                                     "trace_bins": benchmark.MONITOR.bins, "stop_time_s": None,
                                     "algorithm": "gauss-seidel", "start": "reference", "guidance": "tracking"}
    keys = [(c["scenario"], c["controller"], c["path"]) for c in committed["cases"]]
    assert sorted(keys) == sorted((s.name, c, p) for s in SCENARIOS for c in CONTROLLERS + tuple(retuned if s.retuned
                                                                                               else ())
                                  for p in ("I", "II", "III"))
    for c in committed["cases"]:
        if c["status"] == "complete":
            assert set(c["metrics"]) == set(benchmark.METRICS), c
            plant = scenario_named(c["scenario"]).plant
            assert ("motors" in c) == bool(plant) and set(c.get("motors", benchmark.MOTOR_METRICS)) == \
                set(benchmark.MOTOR_METRICS), c
    for name, f in committed["figures"].items():
        assert (COMMITTED / f).is_file(), f"{f} is listed in results.json but not committed"
        assert (COMMITTED / f).stat().st_size < 250_000, f"{f} is large"
    assert sorted(committed["figures"]) == sorted(s.name for s in SCENARIOS)


def test_committed_rankings_follow_from_the_committed_numbers(committed):
    for s in SCENARIOS:
        assert committed["rankings"][s.name] == benchmark.ranking(committed, s.name), s.name
        ranks = committed["rankings"][s.name]
        values = [r["worst"] for r in ranks if r["worst"] is not None and not r["failed"]]
        assert values == sorted(values), f"{s.name}: best first"


def _section(page, scenario):
    return page.split(f"\n## {scenario}\n", 1)[1].split("\n## ", 1)[0]


def test_no_range_on_the_page_has_equal_ends(committed):
    """A range whose two ends print the same says one value (for every controller) instead."""
    import re

    page = benchmark.render_markdown(committed)
    same = re.findall(r"(\d[\d.e+-]*( m| m²/s³| mm| V)?) to \1(?![\d.])", page)
    assert not same, same


def test_the_sentences_name_every_run_that_shares_the_top(committed):
    """Where several runs print the value a sentence quotes as the largest, the sentence names them all, or says
    every controller / every run (tight: every controller at the limit on all of path I; dynamic: every run's
    peak voltage the same; nominal: the same effort for all; slip: the same errors)."""
    from rover_cosim import benchmark_report
    from rover_cosim.templating import share

    page = benchmark.render_markdown(committed)
    tight = [c for c in committed["cases"] if c["scenario"] == "tight"]
    assert all(share(c["metrics"]["saturated_fraction"]) == "100.0 %" for c in tight if c["path"] == "I")
    assert "at the limit on up to 100.0 % of the steps (every controller, path I)." in _section(page, "tight")
    dynamic = [c for c in committed["cases"] if c["scenario"] == "dynamic"]
    assert len({format(c["motors"]["max_voltage_V"], ".2f") for c in dynamic}) == 1
    assert f"every run's highest is {dynamic[0]['motors']['max_voltage_V']:.2f} V, the steady voltage" in \
        _section(page, "dynamic")
    assert "Effort, summed over the paths, is 0.111 m²/s³ for every controller." in _section(page, "nominal")
    slip = [c for c in committed["cases"] if c["scenario"] == "slip"]
    errors = {p: {format(c["metrics"]["settled_max_error_m"], ".2e") for c in slip if c["path"] == p}
              for p in committed["paths"]}
    assert all(len(v) == 1 for v in errors.values()), errors
    said = [f"{next(iter(errors[p]))} m on path {p}" for p in committed["paths"]]
    assert (f"the runs' max errors after 20 s are the same for every controller, {', '.join(said[:-1])} and "
            f"{said[-1]}.") in _section(page, "slip")
    # the grouping itself: the runs at the top by path, the paths with the same controllers said once
    runs = [{"controller": c, "path": p, "v": v} for c, p, v in
            [("A", "I", 1.0), ("B", "I", 1.0), ("A", "II", 0.5), ("A", "III", 1.0), ("B", "III", 1.0),
             ("B", "II", 0.999)]]
    t = benchmark_report._tied(runs, lambda c: c["v"], lambda v: f"{v:.3f}")
    assert t == {"every_run": False, "groups": [{"controllers": ["A", "B"], "everyone": True, "paths": ["I", "III"]}]}
    t = benchmark_report._tied(runs, lambda c: c["v"], lambda v: f"{v:.2f}")
    assert t["every_run"] is False and t["groups"] == [
        {"controllers": ["A", "B"], "everyone": True, "paths": ["I", "III"]},
        {"controllers": ["B"], "everyone": False, "paths": ["II"]}]


def test_close_groups_are_runs_of_the_ranking_whose_ends_are_within_same():
    from rover_cosim import benchmark_report

    ranked = [{"controller": c, "worst": w} for c, w in zip("ABCDEFG", [1.0, 1.05, 1.09, 1.15, 2.0, 2.1, 3.0])]
    # a chain of pairs within 10 % (A-B, B-C, C-D) is two groups: D is not within 10 % of A
    assert benchmark_report._close_groups(ranked) == [["A", "B", "C"], ["E", "F"]]
    assert benchmark_report._close_groups(ranked[3:4] + ranked[6:]) == []


def _close_sentence(text):
    """The controllers' groups "about the same" in a scenario's paragraph: [[short names]], or None."""
    import re

    one = re.search(r"(?:^|\. )([^.:]+) are within 10 % of each other, so about the same on this measure\.", text)
    several = re.search(r"About the same on this measure, each group within 10 % of each other: ([^.]+)\.", text)
    if one is None and several is None:
        return None
    groups = [one.group(1)] if one else several.group(1).split("; ")
    return [re.split(r", | and ", g) for g in groups]


def test_the_pages_close_controllers_are_groups_not_chains(committed):
    """Each group of controllers the page calls about the same is consecutive in the ranking, its last within 10 %
    of its first, and as long as it can be (the next is not); no controller in two groups; when every ranked one is
    within 10 % of the first, one sentence says so with the spread (slip)."""
    from rover_cosim import benchmark_report

    page = benchmark.render_markdown(committed)
    seen = 0
    for s in SCENARIOS:
        text = next(x for x in _section(page, s.name).split("\n\n") if x.startswith("Ranked by"))
        short = {benchmark.short_name(c): c for c in committed["controllers"]}
        ranked = [r for r in committed["rankings"][s.name] if r["worst"] is not None and not r["failed"]]
        order = [r["controller"] for r in ranked]
        worst = {r["controller"]: r["worst"] for r in ranked}
        groups = _close_sentence(text)
        if ranked and worst[order[-1]] <= benchmark_report.SAME * worst[order[0]]:
            spread = worst[order[-1]] / worst[order[0]] - 1
            assert f"are within {100 * spread:.2g} % of each other, so about the same on this measure." in text, s.name
            assert groups is None, s.name
            seen += 1
            continue
        named = [short[n] for g in groups or [] for n in g]
        assert len(named) == len(set(named)), f"{s.name}: a controller in two groups: {groups}"
        for g in groups or []:
            i, j = order.index(short[g[0]]), order.index(short[g[-1]])
            assert order[i:j + 1] == [short[n] for n in g], f"{s.name}: {g} consecutive in the ranking"
            assert worst[order[j]] <= benchmark_report.SAME * worst[order[i]], f"{s.name}: {g} within 10 %"
            assert j + 1 == len(order) or worst[order[j + 1]] > benchmark_report.SAME * worst[order[i]], s.name
            seen += 1
    assert seen >= 5, "the committed page has groups in offset, dynamic, odometry, dynamic-odometry and slip"


def test_a_list_of_ratios_is_in_one_format(committed):
    """Every list of ratios on the page ("... is multiplied by: Integral 4.99×, Kanayama 5.00×, ...") writes them
    alike: all with 3 significant digits, or all in scientific notation (one over 1000 in the list)."""
    import re

    lists = re.findall(r"(?:multiplied by|against the published gains): ([^.]*(?:\.\d[^.]*)*)\.(?: |$)",
                       benchmark.render_markdown(committed), flags=re.MULTILINE)
    assert len(lists) >= 8, lists
    for text in lists:
        values = [x.rsplit(" ", 1)[1] for x in text.split(", ")]
        assert all(v.endswith("×") for v in values), text
        sci = [bool(re.fullmatch(r"\d\.\d\de[+-]\d\d×", v)) for v in values]
        assert all(sci) or not any(sci), f"one format: {text}"
        if not any(sci):
            digits = [len(re.sub(r"^[0.]+", "", v[:-1]).replace(".", "")) for v in values]
            assert all(d == 3 for d in digits), f"3 significant digits each: {text}"


def test_the_page_says_what_the_time_scale_is(committed):
    """The opening gives s its meaning (p_d(t) = P(t/s)) and each lap as s times the path's own period in the
    paper's time (rover_models.trajectories.PATHS: 1 for path I, 2 for II and III), which the committed laps are."""
    from rover_models.trajectories import PATHS

    page = benchmark.render_markdown(committed)
    assert "slowed down by s: p_d(t) = P(t/s), so a lap takes s times P's period" in page
    for p in committed["paths"]:
        f, period = committed["path_facts"][p], PATHS[p][2]
        assert f["period_s"] == pytest.approx(period * f["time_scale"], rel=1e-12), p
        assert f"path {p}: s = {f['time_scale']:g}, a lap of {period:g} × s = {f['period_s']:.6g} s" in page, p


@pytest.mark.parametrize("scenario, controller, path", [
    ("h20", "IntegralController", "I"), ("h20", "SlidingModeController", "II"), ("h5", "KanayamaController", "I"),
    # the Rover 5's: a full lap of path I, 53 746 steps, 10 s of CPU each
    pytest.param("odometry", "PIDController", "I", marks=pytest.mark.slow),
    pytest.param("dynamic", "IntegralController", "I", marks=pytest.mark.slow),
])
def test_committed_numbers_are_what_the_code_gives_now(committed, fmus, scenario, controller, path):
    """Cheap committed runs (coarse steps: 2687 to 10 750 steps; path I's 53 746 on the Rover 5's), rerun."""
    (_, config), = benchmark.benchmark_items([path], {controller: fmus[controller]}, [scenario_named(scenario)],
                                             fmus=fmus)
    metrics = run_case(prepare(config))[1].as_dict()
    (old,) = [c for c in committed["cases"] if (c["scenario"], c["controller"], c["path"]) == (scenario, controller,
                                                                                            path)]
    for name in benchmark.METRICS:
        if old["metrics"][name] is None:
            assert metrics[name] is None, name
        else:
            assert_allclose(metrics[name], old["metrics"][name], rtol=1e-9, atol=1e-15,
                            err_msg=f"{scenario}, {controller}, path {path}: {name}")
    for name in old.get("motors", {}):
        assert_allclose(metrics[name], old["motors"][name], rtol=1e-9, atol=1e-15,
                        err_msg=f"{scenario}, {controller}, path {path}: {name}")


def test_readme_quotes_the_committed_ranking(committed):
    text = (REPO / "README.md").read_text()
    assert "\n## Controller benchmark\n" in text
    assert text.index("\n## Controller benchmark\n") > text.index("\n## Reproduction report\n")
    section = text.split("\n## Controller benchmark\n", 1)[1].split("\n## ", 1)[0]
    assert "docs/benchmark/BENCHMARK.md" in section
    # the committed report's rankings table (test_committed_markdown_is_rendered_from_committed_results checks
    # that the report is the committed results')
    report = (COMMITTED / benchmark.REPORT_NAME).read_text().split("\n## Rankings\n", 1)[1].split("\n## ", 1)[0]
    for s in SCENARIOS:
        line = next((l for l in section.splitlines() if l.startswith(f"| {s.name} |")), None)
        assert line is not None, f"README: no row for {s.name}"
        ranked = next((l for l in report.splitlines() if l.startswith(f"| [{s.name}](#{s.name}) |")), None)
        assert ranked is not None, f"BENCHMARK.md: no ranking of {s.name}"
        assert [c.strip() for c in line.split("|")[2:-1]] == [c.strip() for c in ranked.split("|")[2:-1]], \
            f"README, {s.name}: not the committed ranking"


def test_the_committed_reports_python_example_prints_its_number(committed, fmus, tmp_path, monkeypatch, capsys):
    import shutil

    text = (COMMITTED / benchmark.REPORT_NAME).read_text()
    code = text.split("## One run on its own", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    printed = text.split("## One run on its own", 1)[1].split("\nprints ", 1)[1].split(" ", 1)[0]
    (tmp_path / "build" / "fmus").mkdir(parents=True)
    for path in fmus.values():   # the FMUs under test where the example looks for them
        shutil.copy(path, tmp_path / "build" / "fmus")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "BENCHMARK.md", "exec"), {})
    assert float(capsys.readouterr().out) == pytest.approx(float(printed), rel=1e-9)
