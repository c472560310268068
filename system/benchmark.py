"""The controller benchmark: every controller over every path and scenario, measured, ranked, drawn, written up.

:func:`run_benchmark` plans one case per (scenario, controller, path)
(:data:`rover_cosim.scenario.SCENARIOS`, one lap each), runs them through the
sweep machinery (:func:`rover_cosim.sweep.plan_each`, :func:`~rover_cosim.sweep.run_sweep`:
a local process pool or Dask, every finished case cached), measures each with
:class:`rover_cosim.monitors.BenchmarkMetrics` at every step, and writes

* ``results.json``: every measured number, the scenario table and the settings;
* ``figures/error-<scenario>.png``: the controllers' tracking error over time, one figure per scenario;
* ``BENCHMARK.md``, rendered from ``results.json`` alone (:func:`render_markdown`):
  the rankings, the tables and the sentences are computed from the numbers.

Nothing machine-specific (paths, wall times) goes into those files: the same
code gives the same bytes, from a fresh run or from the cache.
"""
import json
import math
from functools import lru_cache
from pathlib import Path

from rover_models.trajectories import PATHS, make_trajectory

from . import __version__
from .monitors import MOTOR_METRICS, BenchmarkMonitor, MotorBenchmarkMonitor
from .options import BENCHMARK_CACHE, BENCHMARK_CONTROLLERS, BENCHMARK_OUT
from .scenario import SCENARIOS, ConfigError, RunConfig, apply_scenario, ensure_fmus, scenario_named

DEFAULT_OUT = BENCHMARK_OUT
#: The sweep folder (summary.csv and the case cache); not part of the report.
DEFAULT_CACHE = BENCHMARK_CACHE
REPORT_NAME = "BENCHMARK.md"
RESULTS_NAME = "results.json"
FIGURE_DIR = "figures"
#: The controllers rover-cosim builds, in the order they are listed.
CONTROLLERS = BENCHMARK_CONTROLLERS
SHORT_NAMES = {"IntegralController": "Integral", "KanayamaController": "Kanayama", "PIDController": "PID",
               "SlidingModeController": "Sliding mode"}
#: What each controller is (the sources and the laws are in docs/INTERFACE.md).
ABOUT = {
    "IntegralController": "the paper's integral controller (reference-model inner loops, Table 1), guidance `tracking`",
    "KanayamaController": "Kanayama et al. 1990 (the paper's ref. [2]), Kanayama's gains",
    "PIDController": "PID on the robot-frame errors with feed-forward, after Hazry et al. 2006 (ref. [3]; a standard "
                     "form, not the authors' law)",
    "SlidingModeController": "integral sliding mode with boundary layers, after Defoort et al. (ref. [4]; a standard "
                             "form, not the authors' law)",
}
#: The monitor of the committed benchmark: settling window T_s = 20 s, 1 cm tube.
MONITOR = BenchmarkMonitor(settle_time=20.0, tube=0.01, bins=300)
#: What the mechanism sentences use (rover_cosim.mechanisms), kept per case beside METRICS.
MECHANISM_METRICS = ("wide_tube_m", "wide_tube_time_s", "settled_growth_m_s", "settled_mean_speed_m_s",
                     "settled_path_speed_m_s", "settled_mean_v_L_m_s", "settled_mean_v_R_m_s", "final_error_m",
                     "turned_rad", "path_turned_rad")
#: The metrics kept per case in results.json (the trace goes to the figures only).
METRICS = ("settled_max_error_m", "settled_rms_error_m", "max_error_m", "rms_error_m", "tube_time_s",
           "tube_first_entry_s", "effort_m2_s3", "saturated_fraction", "applied_saturated_fraction",
           "max_command_m_s", "max_wheel_speed_m_s", "v_max_m_s", "samples", "settled_samples",
           *MECHANISM_METRICS)
#: Metrics a complete run may lack a value for (no settled samples, never in the tube, no step).
OPTIONAL_METRICS = ("rms_error_m", "saturated_fraction", "settled_max_error_m", "settled_rms_error_m",
                    "tube_time_s", "tube_first_entry_s", "applied_saturated_fraction")
#: A retuned variant's label: the controller's, with this after it (gains: rover_cosim.rover5.retuned_gains).
RETUNED = " (retuned)"


def _cache_schema():
    """What the benchmark reads from each cached run: METRICS for results.json, the trace for the figures."""
    from .sweep import COUNT, FINITE, NONNEGATIVE, POSITIVE, PROFILE, SWEEP_CACHE

    metrics = {k: NONNEGATIVE.optional() if k in OPTIONAL_METRICS else NONNEGATIVE for k in METRICS}
    metrics.update({k: FINITE.optional() for k in MECHANISM_METRICS})   # signed: growth, mean speeds, turns
    metrics.update(samples=COUNT, settled_samples=COUNT, trace_max_error_m=PROFILE, trace_samples=COUNT,
                   step_s=POSITIVE)
    # a plant with motors (MotorBenchmarkMetrics): its runs have these too, the others do not
    metrics.update({k: check.where_measured() for k, check in (
        ("max_voltage_V", NONNEGATIVE), ("voltage_limited_fraction", NONNEGATIVE.optional()),
        ("max_current_A", NONNEGATIVE), ("holds", COUNT), ("longest_hold_s", NONNEGATIVE))})
    return SWEEP_CACHE.extend("benchmark", metrics)


#: Two values within this factor of each other are "about the same" in the sentences.
SAME = 1.1
#: A run's peak motor voltage is "the steady voltage of a track at the path's top speed" within this, V.
STEADY_V = 0.05
#: The errors where a track is held are "within" the displacement (R2) when at most this many times it.
HOLD_ERROR_BOUND = 1.25
#: Errors below this are round-off (as in rover_cosim.plots).
ROUND_OFF_M = 1e-12


# -- planning and running ------------------------------------------------------------------------


def resolve_controllers(names, fmus=None, log=None):
    """{label: FMU path} for controller names (the four built here) or FMU files (``*.fmu``, label = file stem)."""
    fmus = dict(fmus or {})
    out = {}
    for name in names:
        if str(name).endswith(".fmu"):
            label = Path(name).stem
            path = Path(name)
        elif name in CONTROLLERS:
            label = name
            path = fmus.get(name)
            if path is None:
                path = ensure_fmus(names=(name,), log=log)[name]
        else:
            raise ConfigError(f"controller {name!r} is unknown: must be one of {', '.join(CONTROLLERS)} or an "
                              f"FMU file (*.fmu)")
        if label in out:
            raise ConfigError(f"controller {label} is given twice")
        out[label] = Path(path)
    return out


def benchmark_items(paths, controllers, scenarios, fmus=None, stop_time=None, monitor=MONITOR, log=None,
                    retuned=None):
    """The sweep items ``[(coords, RunConfig)]``: scenario-major, then controller, then path.

    ``controllers`` maps label -> FMU path (:func:`resolve_controllers`);
    ``fmus`` may give ``RoverPlant``, ``PoseSensor`` and the scenarios' own FMUs
    (``RoverPlantDynamic``, ``OdometrySensor``; default: build/fmus/).
    ``retuned`` maps a retuned variant's label -> (the label it retunes, {controller parameter: value}):
    run after the published controllers, in the scenarios that ask for them (``Scenario.retuned``).
    A scenario with a plant of its own (motors) is measured by a :class:`MotorBenchmarkMonitor`.
    """
    fmus = dict(fmus or {})
    needed = {"RoverPlant", "PoseSensor"} | {n for s in scenarios for n in (s.plant, s.sensor_fmu) if n}
    missing = sorted(needed - set(fmus))
    if missing:
        fmus = {**ensure_fmus(names=missing, log=log), **fmus}
    items = []
    for scenario in scenarios:
        watch = monitor if not scenario.plant else \
            MotorBenchmarkMonitor(monitor.settle_time, monitor.tube, monitor.bins, monitor.wide)
        variants = [(label, controller, {}) for label, controller in controllers.items()]
        if scenario.retuned:
            variants += [(label, controllers[base], {f"controller.{k}": v for k, v in params.items()})
                         for label, (base, params) in (retuned or {}).items() if base in controllers]
        for label, controller, sets in variants:
            for path in paths:
                base = RunConfig(path=path, stop_time=stop_time, plant=fmus["RoverPlant"], controller=controller,
                                 sensor_fmu=fmus["PoseSensor"], monitor=watch, sets=dict(sets))
                config = apply_scenario(scenario, base, log=log, fmus=fmus)
                items.append(({"path": path, "controller": label, "scenario": scenario.name}, config))
    return items


def retuned_variants(labels, scenarios):
    """{retuned label: (label, {parameter: value})} for the controllers of ``labels`` that
    :func:`rover_cosim.rover5.retuned_gains` retunes, if a scenario asks for them; else {}."""
    from .rover5 import RETUNABLE, retuned_gains

    if not any(s.retuned for s in scenarios):
        return {}
    gains = retuned_gains()["controllers"]
    return {label + RETUNED: (label, dict(gains[label]["parameters"])) for label in labels if label in RETUNABLE}


#: The command that writes the committed benchmark, docs/benchmark/.
COMMAND = "rover-cosim benchmark"


def run_benchmark(out_dir=DEFAULT_OUT, cache_dir=DEFAULT_CACHE, paths=tuple(PATHS), controllers=CONTROLLERS,
                  scenarios=None, workers=None, dask=None, client=None, stop_time=None, fmt="png", dpi=110,
                  fmus=None, monitor=MONITOR, timeout=None, stop_signals=None, progress=True, log=None,
                  command=None):
    """Run the benchmark, write results.json, the figures and BENCHMARK.md into ``out_dir``; return the results.

    ``command``: the command line that regenerates what is written, which the
    report quotes (default: :data:`COMMAND`, the command that writes docs/benchmark/).

    ``scenarios``: names (default: all of :data:`~rover_cosim.scenario.SCENARIOS`);
    ``controllers``: names or FMU files (see :func:`resolve_controllers`);
    ``fmus``: {FMU name: path} to use instead of build/fmus/ (e.g. the tests' builds).
    The runs go into the sweep folder ``cache_dir`` (summary.csv, cache/);
    ``workers``, ``dask``, ``client``, ``timeout``, ``stop_signals`` are
    :func:`rover_cosim.sweep.run_sweep`'s.

    Raises
    ------
    rover_cosim.sweep.SweepInterrupted
        On a stop request (nothing is written into ``out_dir`` then).
    """
    from .components import read_fmu
    from .sweep import load_outcome, plan_each, run_sweep

    say = log or (lambda msg: None)
    scenarios = [scenario_named(s) if isinstance(s, str) else s for s in (scenarios or [s.name for s in SCENARIOS])]
    order = [s.name for s in SCENARIOS]
    scenarios.sort(key=lambda s: order.index(s.name) if s.name in order else len(order))
    paths = [p for p in PATHS if p in paths] + [p for p in paths if p not in PATHS]   # then FILE.csv path tables
    labels = resolve_controllers(controllers, fmus, log=say)
    retuned = retuned_variants(labels, scenarios)
    items = benchmark_items(paths, labels, scenarios, fmus=fmus, stop_time=stop_time, monitor=monitor, log=say,
                            retuned=retuned)
    plan_ = plan_each(items, log=say)
    schema = _cache_schema()
    summary = run_sweep(plan_, cache_dir, workers=workers, dask=dask, client=client, progress=progress,
                        timeout=timeout, stop_signals=stop_signals, schema=schema, log=say)
    say(f"{len(summary.rows)} runs: {summary.computed} run now, {summary.cached} from the cache in {cache_dir}/, "
        f"{len(summary.failed)} failed")

    cases, traces = [], {}
    for point, row in zip(plan_.points, summary.rows):
        outcome = load_outcome(cache_dir, point, schema) or {}
        metrics = outcome.get("metrics") if row["status"] == "complete" else None
        c = point.case
        entry = {**point.coords, "status": row["status"], "reason": row["reason"] or None,
                 "time_scale": c.time_scale if c else None, "step": c.config.step if c else None,
                 "stop_time": c.stop_time if c else None,
                 "metrics": {k: metrics.get(k) for k in METRICS} if metrics else None}
        if metrics and "max_voltage_V" in metrics:   # a plant with motors
            entry["motors"] = {k: metrics.get(k) for k in MOTOR_METRICS}
        cases.append(entry)
        if metrics:
            traces[_key(entry)] = {"values": metrics["trace_max_error_m"], "samples": metrics["trace_samples"],
                                   "step": metrics["step_s"]}
    results = {
        "generated_by": command or COMMAND,
        "rover_cosim_version": __version__,
        "settings": {"settle_time_s": monitor.settle_time, "tube_m": monitor.tube, "trace_bins": monitor.bins,
                     "stop_time_s": stop_time, "algorithm": "gauss-seidel", "start": "reference",
                     "guidance": "tracking"},
        "paths": paths,
        "controllers": list(labels) + list(retuned),
        "scenarios": [s.as_dict() for s in scenarios],
        # by GUID, which the build derives from the sources (the same on every machine with the same Python),
        # not by SHA-256: the FMU's loader binary is compiled on the machine that builds it
        "fmus": {label: read_fmu(plan_.fmus[label]).guid for label in sorted(plan_.fmus)},
        "path_facts": path_facts(plan_),
        "cases": cases,
    }
    tables = {p.coords["path"]: p.case.path_file.record() for p in plan_.points if p.case and p.case.path_file}
    if tables:   # FILE.csv paths: which table each name was, by SHA-256 (no machine-specific file paths)
        results["path_tables"] = {name: {k: v for k, v in r.items() if k != "file"} for name, r in tables.items()}
    if retuned:
        results["retuned"] = {label: {"controller": base, "parameters": params} for label, (base, params) in
                              retuned.items()}
    if retuned or any(s.plant for s in scenarios):
        from .rover5 import analysis
        results["rover5"] = analysis(paths=[p for p in paths if p in PATHS],
                                     time_scales={p.coords["path"]: p.case.time_scale for p in plan_.points
                                                  if p.case})
    results["mechanisms"] = cached_mechanism_facts(plan_, monitor, cache_dir)
    results["rankings"] = {s.name: ranking(results, s.name) for s in scenarios}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    results["figures"] = {}
    for s in scenarios:
        out = out_dir / FIGURE_DIR / f"error-{s.name}.{fmt}"
        plot_scenario(results, traces, s.name, out, fmt=fmt, dpi=dpi, root=out_dir)
        results["figures"][s.name] = out.relative_to(out_dir).as_posix()
    text = json.dumps(results, indent=1, sort_keys=True, allow_nan=False) + "\n"
    results = json.loads(text)   # the Markdown is rendered from what results.json holds, key order included
    _write(out_dir / RESULTS_NAME, text, out_dir)
    _write(out_dir / REPORT_NAME, render_markdown(results), out_dir)
    return results


def _key(case):
    return f"{case['scenario']}/{case['controller']}/{case['path']}"


def _write(path, text, root=None):
    from .outputs import write_atomic

    write_atomic(path, text, root)


@lru_cache(maxsize=64)
def demand_over_limit(path, time_scale, b, v_max, k_L=1.0, k_R=1.0, samples=20000):
    """Share of one lap in which following the path exactly needs a wheel command beyond +/- v_max.

    ``path``: a name or a :class:`~rover_models.trajectories.PathTable`.
    The exact wheel speeds are v -/+ b omega / 2 (the path's own speed and turn
    rate); the commands that give them through wheel gains k are those over k.
    """
    trajectory = make_trajectory(path, time_scale)
    over = 0
    for i in range(samples):
        v, omega = trajectory.body_velocity(trajectory.period * i / samples)
        if max(abs(v - 0.5 * b * omega) / k_L, abs(v + 0.5 * b * omega) / k_R) > v_max:
            over += 1
    return over / samples


def path_facts(plan_):
    """Per path: time scale and lap; per scenario and path: the share of the lap the path needs beyond v_max."""
    facts = {}
    for point in plan_.points:
        case = point.case
        if case is None:
            continue
        path, scenario = point.coords["path"], point.coords["scenario"]
        f = facts.setdefault(path, {"time_scale": case.time_scale, "period_s": case.trajectory.period,
                                    "demand_over_limit": {}})
        plant = case.parameters["plant"]
        f["demand_over_limit"][scenario] = demand_over_limit(
            case.trajectory.source, case.time_scale, plant["b"], plant["v_max"], plant.get("k_L", 1.0),
            plant.get("k_R", 1.0))
    return facts


def _controller_parameters(plan_, controller, scenario="nominal"):
    """The parameters ``controller`` ran with in ``scenario`` (the first path's case), or None."""
    for point in plan_.points:
        if point.case is not None and point.coords["controller"] == controller and point.coords["scenario"] == scenario:
            return point.case.parameters["controller"]
    return None


def _cases_of(plan_, scenario):
    return [p for p in plan_.points if p.case is not None and p.coords["scenario"] == scenario]


#: The laws rover_cosim.mechanisms models, by controller, and the FMU parameters each uses.
MECHANISM_LAWS = {
    "KanayamaController": ("kanayama", ("K_x", "K_y", "K_theta")),
    "PIDController": ("pid", ("Kp_x", "Ki_x", "Kp_y", "Ki_y", "Kd_y")),
    "SlidingModeController": ("sliding_mode", ("lambda_x", "k_x", "phi_x", "k_y", "lambda_theta", "k_theta",
                                               "phi_theta")),
    "IntegralController": ("integral", ("omega_n", "zeta", "tau", "k_p", "b")),
}


def cached_mechanism_facts(plan_, monitor, cache_dir):
    """:func:`mechanism_facts`, kept in ``cache_dir/mechanisms/`` under a key of the cases and of the code that
    computes them (some predictions solve ODEs: seconds each), so that a rerun from the cache stays quick."""
    import hashlib

    here = Path(__file__).resolve().parent
    key = hashlib.sha256(json.dumps({
        "cases": sorted(p.case_id for p in plan_.points if p.case is not None), "monitor": repr(monitor),
        "code": [hashlib.sha256((here / name).read_bytes()).hexdigest() for name in ("benchmark.py", "mechanisms.py")],
    }, sort_keys=True).encode()).hexdigest()[:32]
    path = Path(cache_dir) / "mechanisms" / f"{key}.json"
    if path.is_file():
        try:
            return json.loads(path.read_text())
        except ValueError:
            pass          # a torn file: compute again
    facts = json.loads(json.dumps(mechanism_facts(plan_, monitor), sort_keys=True, allow_nan=False))
    _write(path, json.dumps(facts, sort_keys=True) + "\n")
    return facts


def mechanism_facts(plan_, monitor=MONITOR):
    """What :mod:`rover_cosim.mechanisms` predicts for the planned cases, from their parameters.

    Only for the scenarios and controllers planned (a subset gives a subset);
    every number is a function of the cases' parameters, so the same plan
    gives the same bytes.
    """
    from . import mechanisms as mm

    out = {}
    settle = monitor.settle_time
    gains = {}
    for controller, (law, names) in MECHANISM_LAWS.items():
        params = _controller_parameters(plan_, controller) or next(
            (p.case.parameters["controller"] for p in plan_.points
             if p.case is not None and p.coords["controller"] == controller), None)
        if params is not None and all(n in params for n in names):
            gains[controller] = {n: params[n] for n in names}
    integral = gains.get("IntegralController")
    if integral is not None:
        steps = sorted({p.case.config.step for p in plan_.points if p.case is not None
                        and p.coords["controller"] == "IntegralController"})
        out["integral_steering"] = {
            "omega_n": integral["omega_n"], "zeta": integral["zeta"],
            "stable_omega_n_h": mm.stable_omega_n_h(integral["zeta"]),
            "max_stable_step_s": mm.max_stable_step(integral["omega_n"], integral["zeta"]),
            "steps": [{"step_s": h, "omega_n_h": integral["omega_n"] * h,
                       "root": float(mm.steering_roots(integral["omega_n"], integral["zeta"], h)[0].real),
                       "root_modulus": float(abs(mm.steering_roots(integral["omega_n"], integral["zeta"], h)[0]))}
                      for h in steps]}
        noise = [p for p in _cases_of(plan_, "noise") if p.coords["controller"] == "IntegralController"]
        if noise:
            paths = {}
            for point in noise:
                case = point.case
                sensor = case.parameters.get("sensor", {})
                plant = case.parameters["plant"]
                speed, omega_r, peak = _peak_demand_rates(case.trajectory, plant["b"])
                sigma = mm.heading_noise(sensor.get("sigma_theta", 0.0), math.hypot(sensor.get("sigma_x", 0.0),
                                                                                     sensor.get("sigma_y", 0.0))
                                         / math.sqrt(2.0), integral["k_p"], speed)
                jitter = mm.wheel_jitter(integral["omega_n"], integral["zeta"], case.config.step, integral["b"], sigma)
                paths[point.coords["path"]] = {
                    "speed_m_s": speed, "heading_noise_rad": sigma, "wheel_jitter_m_s": jitter,
                    "margin_m_s": plant["v_max"] - peak, "outer_wheel_need_m_s": peak,
                    "near_limit_fraction": _near_limit_fraction(case.trajectory, plant["b"], plant["v_max"], jitter)}
                if _is_circle(case.trajectory):
                    paths[point.coords["path"]].update(radius_m=speed / abs(omega_r),
                                                       outer_wheel="v_L" if omega_r < 0 else "v_R")
            out["integral_noise"] = {"k_p": integral["k_p"], "tau": integral["tau"], "paths": paths}
        offset = _cases_of(plan_, "offset")
        if offset:
            out["integral_offset"] = {"k_p": integral["k_p"], "ratio": monitor.wide,
                                      "decay_time_s": mm.decay_time(integral["k_p"], monitor.wide)}
        tight = [p for p in _cases_of(plan_, "tight") if p.coords["controller"] == "IntegralController"]
        circles = {}
        for point in tight:
            case = point.case
            if _is_circle(case.trajectory):
                v_r, omega_r = case.trajectory.body_velocity(0.0)
                v_max = min(case.parameters["plant"]["v_max"], case.parameters["controller"]["v_max"])
                circles[point.coords["path"]] = {"path_speed_m_s": v_r, "omega_r_rad_s": omega_r, "v_max_m_s": v_max,
                                                 "speed_m_s": mm.turn_limited_speed(v_max, case.parameters["plant"]["b"],
                                                                                    omega_r)}
        if circles:
            out["integral_tight"] = {"paths": circles}
    delay = {}
    for point in _cases_of(plan_, "nominal"):
        controller = point.coords["controller"]
        if controller in gains and MECHANISM_LAWS[controller][0] != "integral":
            case = point.case
            delay.setdefault(controller, {})[point.coords["path"]] = mm.hold_delay_error(
                case.trajectory, case.time_scale, MECHANISM_LAWS[controller][0], gains[controller],
                case.config.step, settle, case.stop_time)
    if delay:
        out["hold_delay"] = delay
    bias = {}
    for point in _cases_of(plan_, "bias"):
        controller = point.coords["controller"]
        if controller in gains:
            case = point.case
            sensor = case.parameters.get("sensor", {})
            bias.setdefault(controller, {})[point.coords["path"]] = mm.bias_error(
                case.trajectory, case.time_scale, MECHANISM_LAWS[controller][0], gains[controller],
                sensor.get("bias_x", 0.0), sensor.get("bias_y", 0.0), sensor.get("bias_theta", 0.0), settle,
                case.config.step, case.stop_time)
    if bias:
        out["bias"] = bias
        points = _cases_of(plan_, "bias")
        circle = next((p for p in points if _is_circle(p.case.trajectory)), points[0])
        v_r, omega_r = circle.case.trajectory.body_velocity(0.0)
        theta_r = circle.case.trajectory.pose(0.0)[2]
        b_theta = circle.case.parameters.get("sensor", {}).get("bias_theta", 0.0)
        out["bias_offsets"] = {
            c: {"path": circle.coords["path"], "speed_m_s": v_r,
                "offset_m": math.hypot(*mm.bias_offset(MECHANISM_LAWS[c][0], gains[c], v_r, omega_r, theta_r, b_theta))}
            for c in bias}
    mismatch = [p for p in _cases_of(plan_, "mismatch") if p.coords["controller"] == "IntegralController"]
    if integral is not None and mismatch:
        out["integral_mismatch"] = {}
        for point in mismatch:
            case = point.case
            plant = case.parameters["plant"]
            out["integral_mismatch"][point.coords["path"]] = mm.mismatch_error(
                case.trajectory, case.time_scale, integral["k_p"], integral["tau"], plant.get("k_L", 1.0),
                plant.get("k_R", 1.0), plant["b"], settle, case.config.step, case.stop_time)
    sliding = gains.get("SlidingModeController")
    if sliding is not None and _cases_of(plan_, "noise"):
        out["sliding_mode_hold"] = {"along_track_floor_m": sliding["k_x"] / sliding["lambda_x"],
                                    "heading_floor_rad": sliding["k_theta"] / sliding["lambda_theta"],
                                    "time_constant_s": sliding["phi_x"] / sliding["k_x"] if sliding["k_x"] else None}
    return out


def _is_circle(trajectory, samples=64):
    rates = [trajectory.body_velocity(trajectory.period * i / samples) for i in range(samples)]
    return max(abs(v - rates[0][0]) + abs(w - rates[0][1]) for v, w in rates) < 1e-12


def _near_limit_fraction(trajectory, b, v_max, within, samples=4000):
    """Share of the lap in which the path's own fastest wheel is within ``within`` of v_max."""
    near = 0
    for i in range(samples):
        v, w = trajectory.body_velocity(trajectory.period * i / samples)
        near += v_max - (v + 0.5 * b * abs(w)) < within
    return near / samples


def _peak_demand_rates(trajectory, b, samples=4000):
    """(v_r, omega_r, wheel demand) where the path needs its fastest wheel."""
    best = None
    for i in range(samples):
        v, w = trajectory.body_velocity(trajectory.period * i / samples)
        demand = v + 0.5 * b * abs(w)
        if best is None or demand > best[2]:
            best = (v, w, demand)
    return best


# -- ranking and sentences -------------------------------------------------------------------------

#: What a ranking can be by: the metric, and how the sentences and tables name it.
RANK_METRICS = {
    "settled_rms_error_m": "RMS error after T_s",
    "tube_time_s": "time into the tube",
}


def cases_for(results, scenario=None, controller=None, path=None):
    return [c for c in results["cases"] if (scenario is None or c["scenario"] == scenario)
            and (controller is None or c["controller"] == controller) and (path is None or c["path"] == path)]


def ranking(results, scenario):
    """The controllers of ``scenario``, best first, by the scenario's ``rank_by`` metric on the worst path.

    For each controller the value is the largest over the paths (the worst
    path); lower is better.  A controller with a failed run ranks after every
    one without (then by its number of failed runs), one whose metric has no
    value on some path (never in the tube, no settled samples) after those
    whose metric has one everywhere.  Ties keep the listed order.
    """
    metric = _scenario(results, scenario)["rank_by"]
    rows = []
    for order, controller in enumerate(results["controllers"]):
        cases = cases_for(results, scenario, controller)
        if not cases:   # not run in this scenario (a retuned variant outside the Rover 5's)
            continue
        failed = [c for c in cases if c["status"] != "complete"]
        done = [c for c in cases if c["status"] == "complete"]
        values = [c["metrics"][metric] for c in done]
        worst = max(values) if values and None not in values else None
        worst_path = next((c["path"] for c in done if c["metrics"][metric] == worst), None) \
            if worst is not None else None
        rows.append({"controller": controller, "metric": metric, "worst": worst, "worst_path": worst_path,
                     "missing": [c["path"] for c in done if c["metrics"][metric] is None],
                     "failed": len(failed), "runs": len(cases), "_order": order})
    rows.sort(key=lambda r: (r["failed"], r["worst"] is None, r["worst"] or 0.0, r["_order"]))
    for rank, r in enumerate(rows, 1):
        r["rank"] = rank
        del r["_order"]
    return rows


def ranking_cells(results, scenario):
    """The cells of a row of the rankings table: what it is ranked by, then each controller, best first."""
    metric = _scenario(results, scenario)["rank_by"]
    cells = [RANK_METRICS[metric].replace("T_s", f"{results['settings']['settle_time_s']:g} s")]
    for r in results["rankings"][scenario]:
        value = f"{r['failed']} failed" if r["failed"] else (
            _value(metric, r["worst"]) if r["worst"] is not None else "never" if metric == "tube_time_s" else "n/a")
        cells.append(f"{_name(r['controller'])} ({value})")
    return cells


def _name(controller):
    if controller.endswith(RETUNED):
        return _name(controller[:-len(RETUNED)]) + RETUNED
    return SHORT_NAMES.get(controller, controller)


def _m(value):
    """A length: 3 significant digits (None: n/a)."""
    if value is None:
        return "n/a"
    return f"{value:.2e} m"


def _num(value, digits=3):
    return "n/a" if value is None else f"{value:.{digits}g}"


def _pct(fraction):
    if fraction is None:
        return "n/a"
    if 0 < fraction < 0.0005:
        return "< 0.1 %"
    return f"{100 * fraction:.1f} %"


def _s(value):
    return "never" if value is None else f"{value:.2f} s"


def _list(items):
    items = list(items)
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


def _times(ratio):
    return f"{ratio:.3g}×" if ratio < 1000 else f"{ratio:.1e}×"


def _e(value):
    """A number for the tables: 3 significant digits in scientific notation."""
    return "n/a" if value is None else f"{value:.2e}"


def _capital(text):
    return text[:1].upper() + text[1:]


def _scenario(results, name):
    return next(s for s in results["scenarios"] if s["name"] == name)


def _value(metric, value):
    return _s(value) if metric == "tube_time_s" else _m(value)


def _settled(results, scenario, controller, path):
    case = next(iter(cases_for(results, scenario, controller, path)), None)
    if case is None or case["status"] != "complete":
        return None
    return case["metrics"]["settled_rms_error_m"]


def _worst_settled(results, scenario, controller):
    values = [_settled(results, scenario, controller, p) for p in results["paths"]]
    return max(values) if values and None not in values else None


def _ran_in(results, scenario):
    """``results`` with only the controllers that ran in ``scenario`` (retuned variants run in some only)."""
    return {**results, "controllers": [c for c in results["controllers"] if cases_for(results, scenario, c)]}


def sentences(results, scenario):
    """What the numbers of ``scenario`` show, each sentence computed from them."""
    results = _ran_in(results, scenario)
    ranks = results["rankings"][scenario]
    paths = results["paths"]
    settle = results["settings"]["settle_time_s"]
    tube = results["settings"]["tube_m"]
    s = _scenario(results, scenario)
    metric = s["rank_by"]
    what = {"settled_rms_error_m": f"the worst path's RMS error after {settle:g} s",
            "tube_time_s": f"the worst path's time into the {100 * tube:g} cm tube"}[metric]
    out = []
    ranked = [r for r in ranks if r["worst"] is not None and not r["failed"]]
    if ranked:
        first = ranked[0]
        if metric == "settled_rms_error_m" and ranked[-1]["worst"] < ROUND_OFF_M:
            out.append(f"Every settled error is round-off (below {ROUND_OFF_M:.0e} m): the order means nothing.")
        text = f"Ranked by {what}, {_name(first['controller'])} comes first ({_value(metric, first['worst'])}, " \
               f"path {first['worst_path']})"
        rest = [f"{_name(r['controller'])} ({_value(metric, r['worst'])}, path {r['worst_path']})" for r in ranked[1:]]
        if rest:
            text += ", then " + _list(rest)
        out.append(text + ".")
        if len(ranked) > 1:
            a, last = first["worst"], ranked[-1]
            if a > 0 and last["worst"] > SAME * a:
                ratio = _times(last["worst"] / a)
                out.append(f"The last, {_name(last['controller'])}, takes {ratio} as long as the first."
                           if metric == "tube_time_s" else
                           f"The last, {_name(last['controller'])}, has {ratio} the first's error.")
            close = [(x, y) for x, y in zip(ranked, ranked[1:]) if x["worst"] > 0 and y["worst"] <= SAME * x["worst"]]
            if close:
                out.append(f"Within {round(100 * (SAME - 1))} % of each other, so about the same on this measure: "
                           + "; ".join(f"{_name(x['controller'])} and {_name(y['controller'])}" for x, y in close)
                           + ".")
    for r in ranks:
        if r["failed"]:
            out.append(f"{_name(r['controller'])} ranks after the others: {r['failed']} of its {r['runs']} runs failed "
                       f"(reasons below).")
        elif r["worst"] is None:
            why = "it never enters the tube for good" if metric == "tube_time_s" else "its runs end before T_s"
            out.append(f"{_name(r['controller'])} is not ranked by value on path{'s' if len(r['missing']) > 1 else ''} "
                       f"{_list(r['missing'])}: {why} there.")

    # the tube
    done = [c for c in cases_for(results, scenario) if c["status"] == "complete"]
    never = [c for c in done if c["metrics"]["tube_time_s"] is None]
    if done and not never:
        late = max(done, key=lambda c: c["metrics"]["tube_time_s"])
        if late["metrics"]["tube_time_s"] == 0:
            out.append(f"Every run stays within the {100 * tube:g} cm tube from the start to the end of the lap.")
        elif metric != "tube_time_s":
            out.append(f"Every run enters the {100 * tube:g} cm tube and stays in it to the end of the lap, the last "
                       f"at {_s(late['metrics']['tube_time_s'])} ({_name(late['controller'])}, path {late['path']}).")
    elif never:
        by_controller = {}
        for c in never:
            by_controller.setdefault(c["controller"], []).append(c["path"])
        groups = {}
        for controller, where in by_controller.items():
            groups.setdefault(tuple(where), []).append(controller)
        parts = []
        for where, controllers in groups.items():
            who = "every controller" if len(controllers) == len(results["controllers"]) else \
                _list(_name(c) for c in controllers)
            parts.append(f"{who} on path{'s' if len(where) > 1 else ''} {_list(where)}")
        out.append(f"The lap ends outside the {100 * tube:g} cm tube for {'; '.join(parts)}.")

    # saturation and effort
    if done:
        top = max(done, key=lambda c: c["metrics"]["saturated_fraction"] or 0.0)
        frac = top["metrics"]["saturated_fraction"] or 0.0
        if frac == 0:
            out.append("No wheel command reaches the limit.")
        else:
            share = "fewer than 0.1 %" if frac < 0.0005 else f"up to {_pct(frac)}"
            out.append(f"Wheel commands are at the limit on {share} of the steps "
                       f"({_name(top['controller'])}, path {top['path']}).")
        effort = {}
        for c in done:
            effort.setdefault(c["controller"], []).append(c["metrics"]["effort_m2_s3"])
        full = {k: sum(v) for k, v in effort.items() if len(v) == len(paths)}
        if len(full) > 1:
            lo, hi = min(full, key=full.get), max(full, key=full.get)
            if full[lo] > 0 and full[hi] <= SAME * full[lo]:
                out.append(f"Effort, summed over the paths, is about the same for all ({_num(full[lo])} to "
                           f"{_num(full[hi])} m²/s³).")
            else:
                text = (f"Effort, summed over the paths, is least for {_name(lo)} ({_num(full[lo])} m²/s³) and most "
                        f"for {_name(hi)} ({_num(full[hi])} m²/s³")
                text += f", {_times(full[hi] / full[lo])} as much)." if full[lo] > 0 else ")."
                out.append(text)

    # what the scenario itself implies, checked against the numbers
    nominal = any(x["name"] == "nominal" for x in results["scenarios"]) and scenario != "nominal"
    if s["offset"] is not None and nominal and done:
        def forgotten(c):
            ref = _settled(results, "nominal", c["controller"], c["path"])
            value = c["metrics"]["settled_rms_error_m"]
            return ref is not None and value is not None and (abs(value - ref) <= 0.05 * ref or
                                                              max(value, ref) < ROUND_OFF_M)
        keep = [c for c in done if not forgotten(c)]
        what = f"its nominal run's, or both are round-off (below {ROUND_OFF_M:.0e} m)"
        if not keep:
            out.append(f"After {settle:g} s the offset is forgotten: every run's RMS error after {settle:g} s is "
                       f"within 5 % of {what}.")
        else:
            out.append(f"After {settle:g} s the offset is forgotten except by "
                       + _list(f"{_name(c['controller'])} on path {c['path']} ({_m(c['metrics']['settled_rms_error_m'])}"
                               f" against {_m(_settled(results, 'nominal', c['controller'], c['path']))} nominal)"
                               for c in keep)
                       + f": every other run's RMS error after {settle:g} s is within 5 % of {what}.")
    bias = math.hypot((s["sensor"] or {}).get("bias_x", 0.0), (s["sensor"] or {}).get("bias_y", 0.0))
    if bias > 0 and done:
        def near_bias(controller):
            cases = cases_for(results, scenario, controller)
            return len(cases) == len(paths) and all(
                c["status"] == "complete" and c["metrics"]["settled_rms_error_m"] is not None
                and abs(c["metrics"]["settled_rms_error_m"] / bias - 1) <= 0.05 for c in cases)
        near = [c for c in results["controllers"] if near_bias(c)]
        text = (f"A position bias of {1e3 * bias:g} mm cannot be seen in the measured pose: a controller that puts the "
                f"measured pose on the path leaves exactly that error")
        if near:
            text += (f"; {_list(_name(c) for c in near)} settle{'s' if len(near) == 1 else ''} within 5 % of it on "
                     f"every path")
        out.append(text + ".")
    facts = results["path_facts"]
    over = {p: facts[p]["demand_over_limit"].get(scenario, 0.0) for p in paths if p in facts}
    if any(over.values()):
        out.append("Following the path exactly would need a wheel command beyond the limit for "
                   + _list(f"{_pct(v)} of the lap on path {p}" for p, v in over.items()) + ".")
    if s["step"] is not None and nominal:
        parts = []
        for c in results["controllers"]:
            here, ref = _worst_settled(results, scenario, c), _worst_settled(results, "nominal", c)
            if here is not None and ref:
                parts.append(f"{_name(c)} {_times(here / ref)}")
        if parts:
            out.append(f"Against h = 1 ms (nominal), the worst path's RMS error after {settle:g} s is multiplied "
                       f"by: {', '.join(parts)}.")
    return [_capital(t) for t in out]


# -- why: the mechanisms behind the numbers ---------------------------------------------------------

#: A prediction "agrees" with its measurement when within this relative difference (stated in the sentences).
AGREE = 0.05


def _metrics_of(results, scenario, controller, path):
    case = next(iter(cases_for(results, scenario, controller, path)), None)
    return case["metrics"] if case is not None and case["status"] == "complete" else None


def _pct1(fraction):
    """A relative difference: 2 significant digits, in %."""
    return f"{100 * fraction:.2g} %"


def _agreement(pairs):
    """The largest |measured / predicted - 1| of (predicted, measured) pairs, or None if one is missing."""
    if not pairs or any(p is None or m is None or p <= 0 for p, m in pairs):
        return None
    return max(abs(m / p - 1.0) for p, m in pairs)


def _worst_path(results, scenario, controller):
    r = next((r for r in results["rankings"].get(scenario, []) if r["controller"] == controller), None)
    return r["worst_path"] if r else None


def why(results, scenario):
    """The sentences that explain ``scenario``'s ranking, each computed from the runs and ``results["mechanisms"]``.

    Each mechanism is derived in :mod:`rover_cosim.mechanisms` and checked
    against runs in tests/test_mechanisms.py; a sentence that sets a
    prediction beside a measurement says how close they are, and claims the
    mechanism only when they agree within :data:`AGREE`.
    """
    facts = results.get("mechanisms") or {}
    fn = {"nominal": _why_nominal, "offset": _why_offset, "noise": _why_noise, "bias": _why_bias,
          "mismatch": _why_mismatch, "tight": _why_tight, "h5": _why_step, "h20": _why_step}.get(scenario)
    return fn(_ran_in(results, scenario), scenario, facts) if fn else []


def _why_nominal(results, scenario, facts):
    delay = facts.get("hold_delay")
    if not delay:
        return []
    rows = []
    for controller, by_path in delay.items():
        for path, predicted in by_path.items():
            m = _metrics_of(results, scenario, controller, path)
            if predicted is not None:
                rows.append((controller, path, predicted, m["settled_rms_error_m"] if m else None))
    if not rows:
        return []
    zero = sorted({p for _, p, pred, meas in rows if pred < ROUND_OFF_M})
    if any(meas is None or meas >= ROUND_OFF_M for _, p, _, meas in rows if p in zero):
        zero = []
    modelled = [r for r in rows if r[2] >= ROUND_OFF_M]
    out = ["Why: these errors come from sampling (they grow in proportion to h: see h5). For Kanayama, PID and "
           "sliding mode it is the sample-and-hold: a command computed at t_k and held over the step is, on "
           "average, the continuous law's command h/2 late; on the path that command is the feed-forward "
           "(v_r, ω_r), so the held loop is the continuous one with −(h/2)(v_r′, ω_r′) added"
           + (f"; on path {_list(zero)}, a circle at constant speed, that is zero, and the errors there are "
              f"round-off" if zero else "") + "."]
    dev = _agreement([(pred, meas) for _, _, pred, meas in modelled])
    if dev is None:
        return out
    worst = {}
    for controller, path, pred, meas in modelled:
        if controller not in worst or meas > worst[controller][2]:
            worst[controller] = (path, pred, meas)
    listed = _list(f"{_name(c)} {_m(p)} against {_m(m)} measured (path {path})"
                   for c, (path, p, m) in sorted(worst.items(), key=lambda kv: kv[1][2]))
    if dev <= AGREE:
        out.append(f"Solving each law's continuous error equations with that disturbance "
                   f"(`rover_cosim.mechanisms.hold_delay_error`) predicts every settled RMS error on the other paths "
                   f"within {_pct1(dev)}: {listed}.")
        if "SlidingModeController" in worst and len(worst) > 1 and \
                min(worst, key=lambda c: worst[c][1]) == "SlidingModeController":
            out.append("Sliding mode rejects that slowly varying disturbance best: its integral surfaces act on e_x "
                       "and σ_θ behind the boundary layer's gain k/φ; the PID integrates e_x and e_y; Kanayama's law "
                       "has no integral action. (The integral controller's error, also proportional to h, is not "
                       "modelled here.)")
    else:
        out.append(f"Solving each law's continuous error equations with that disturbance does not predict the settled "
                   f"RMS errors (off by up to {_pct1(dev)}): {listed}.")
    return out


def _why_offset(results, scenario, facts):
    f = facts.get("integral_offset")
    if not f or "IntegralController" not in results["controllers"]:
        return []
    wide = None
    times = {}
    for c in results["controllers"]:
        for p in results["paths"]:
            m = _metrics_of(results, scenario, c, p)
            if m is None or m.get("wide_tube_time_s") is None or m["tube_time_s"] is None:
                continue
            wide = m["wide_tube_m"]
            times[c, p] = (m["wide_tube_time_s"], m["tube_time_s"] - m["wide_tube_time_s"])
    mine = [times.get(("IntegralController", p)) for p in results["paths"]]
    if wide is None or None in mine:
        return []
    dev = _agreement([(f["decay_time_s"], t[1]) for t in mine])
    tube = results["settings"]["tube_m"]
    span = f"from {100 * wide:g} cm to {100 * tube:g} cm"
    decays = " / ".join(f"{t[1]:.2f}" for t in mine)
    if dev > AGREE:
        return [f"The integral controller's error takes {decays} s {span} on paths {' / '.join(results['paths'])}, "
                f"not the ln {f['ratio']:g}/k_p = {f['decay_time_s']:.2f} s its guidance alone would give "
                f"(off by {_pct1(dev)})."]
    out = [f"Why the integral controller recovers first: its guidance sets the robot's velocity to "
           f"c = p_d′ + k_p (p_d − p), so once its fast inner loops follow, the error decays as exp(−k_p t) in time, "
           f"on every path: {span} it takes {decays} s on paths {' / '.join(results['paths'])}, "
           f"ln {f['ratio']:g}/k_p = {f['decay_time_s']:.2f} s at k_p = {f['k_p']:g} 1/s (within {_pct1(dev)})."]
    others = [c for c in results["controllers"] if c != "IntegralController"]
    slow = max(results["paths"], key=lambda p: max((times.get((c, p), (0, 0))[1] for c in others), default=0))
    steady = next((p for p in results["paths"] if p != slow and all((c, p) in times for c in others)), None)
    pairs = [(c, times[c, slow][1], times[c, steady][1]) for c in others if (c, slow) in times and steady
             and (c, steady) in times]
    if pairs and all(a > b for _, a, b in pairs):
        out.append(f"The others' cross-track loops act per metre travelled (their rates scale with v_r: Kanayama's "
                   f"double pole is at −v_r √K_y), so their error falls more slowly on a slower path: {span} they "
                   f"take " + _list(f"{a:.2f} s on path {slow} against {b:.2f} s on path {steady} ({_name(c)})"
                                    for c, a, b in pairs) + ".")
    start = min(results["paths"], key=lambda p: -max((times.get((c, p), (0, 0))[0] for c in others), default=0))
    if ("IntegralController", start) in times:
        late = [c for c in others if (c, start) in times and times[c, start][0] > times["IntegralController", start][0]]
        if late:
            sat = {c: _metrics_of(results, scenario, c, start)["saturated_fraction"] for c in late + ["IntegralController"]}
            out.append(f"On path {start} the start costs them more: they are within {100 * wide:g} cm for good at "
                       + _list(f"{times[c, start][0]:.2f} s ({_name(c)}, {_pct(sat[c])} of the steps at the limit)"
                               for c in late)
                       + f", the integral controller at {times['IntegralController', start][0]:.2f} s "
                         f"({_pct(sat['IntegralController'])}).")
    return out


def _why_noise(results, scenario, facts):
    out = []
    f = facts.get("integral_noise")
    path = _worst_path(results, scenario, "IntegralController")
    m = _metrics_of(results, scenario, "IntegralController", path) if path else None
    p = (f or {}).get("paths", {}).get(path)
    if p and m and "radius_m" in p and m["settled_growth_m_s"] is not None and m["path_turned_rad"]:
        settle = results["settings"]["settle_time_s"]
        lag = abs(m["path_turned_rad"]) - abs(m["turned_rad"])
        arc = p["radius_m"] * lag
        outer = m["settled_mean_" + p["outer_wheel"] + "_m_s"]
        dev = abs(m["final_error_m"] / arc - 1) if arc > 0 else None
        if dev is not None and dev <= AGREE and m["settled_growth_m_s"] > 0 and p["wheel_jitter_m_s"] > p["margin_m_s"] \
                and outer < p["outer_wheel_need_m_s"]:
            out.append(f"Why the integral controller's error grows: on path {path} its heading turns through "
                       f"{_pct(m['turned_rad'] / m['path_turned_rad'])} of the path's turning over the lap, so it ends "
                       f"{lag:.3f} rad behind the target on the {p['radius_m']:.3g} m circle, an arc of {arc:.3f} m: "
                       f"the lap's final error, {m['final_error_m']:.3f} m, is that lag (within {_pct1(dev)}), and "
                       f"after {settle:g} s the error still grows at {1e3 * m['settled_growth_m_s']:.2f} mm/s "
                       f"(least-squares slope). With another seed it does the same: a drift, not a random walk "
                       f"(tests/test_mechanisms.py).")
            out.append(f"Its steering loop passes the pose noise to the wheels: linearised as the FMU discretises it, "
                       f"the loop turns the {p['heading_noise_rad']:.4f} rad of heading noise it sees (σ_θ, and the "
                       f"guidance's k_p σ_xy/v_r) into a wheel-speed jitter (v_R − v_L)/2 of "
                       f"{p['wheel_jitter_m_s']:.4f} m/s, more than the {p['margin_m_s']:.4f} m/s by which path "
                       f"{path}'s outer wheel stays below v_max. Its wheel states are integrators clamped at v_max, "
                       f"so the part of a step beyond the limit is lost, only ever from the top (left unclamped, with "
                       f"only the plant clipping, the error does not grow: tests/test_mechanisms.py). After "
                       f"{settle:g} s the outer wheel runs at {outer:.4f} m/s on average against the "
                       f"{p['outer_wheel_need_m_s']:.4f} m/s the path needs, and the speed loop, which can ask for "
                       f"v_des = v_max at most (τ = {f['tau']:g} s), does not make up the loss.")
            rest = [(q, _metrics_of(results, scenario, "IntegralController", q)) for q in results["paths"] if q != path]
            rest = [(q, mq) for q, mq in rest if mq is not None and q in f["paths"]]
            if rest:
                out.append(f"The path's own outer wheel is within that jitter of the limit on "
                           f"{_pct(p['near_limit_fraction'])} of the lap on path {path}, on "
                           + _list(f"{_pct(f['paths'][q]['near_limit_fraction'])} on path {q}" for q, _ in rest)
                           + ", where the settled RMS error stays at "
                           + _list(f"{_m(mq['settled_rms_error_m'])}" for _, mq in rest) + ".")
            out.append("This belongs to the law with its published gains (ω_n = 100 rad/s, against noise sampled at "
                       "1 kHz) meeting the wheel limit, not to a defect of the implementation: without the limit the "
                       "same noise leaves an RMS error below 0.1 mm (tests/test_mechanisms.py).")
    s = facts.get("sliding_mode_hold")
    if s and "SlidingModeController" in results["controllers"] and s["time_constant_s"]:
        out.append(f"Sliding mode re-initialises its sliding surfaces only after {s['time_constant_s']:g} s (φ/k) of "
                   f"saturation. Conditional integration of s instead (`anti_windup = 1`, the rule until the "
                   f"benchmark found it) keeps or drops the increments of s, which are differences of noisy "
                   f"samples, by their sign while a wheel is at the limit: that rectifies the noise, carries s out of "
                   f"its boundary layer and holds the along-track error at k_x/λ_x = "
                   f"{1e2 * s['along_track_floor_m']:.2f} cm, above the tube (tests/test_mechanisms.py). That was a "
                   f"defect of the implementation, and is fixed.")
        sat = {c: max((_metrics_of(results, scenario, c, q) or {}).get("saturated_fraction") or 0.0
                      for q in results["paths"]) for c in results["controllers"]}
        top = max(sat, key=sat.get)
        if top == "SlidingModeController" and sat[top] > 0:
            q = max(results["paths"], key=lambda q: (_metrics_of(results, scenario, top, q) or {}).get(
                "saturated_fraction") or 0.0)
            out.append(f"Its wheel commands, though, are at the limit on {_pct(sat[top])} of the steps on path {q}, "
                       f"more than any other controller's: inside its boundary layers the switching term is a gain "
                       f"k/φ = {1 / s['time_constant_s']:g} 1/s on s, which carries the measured errors themselves, "
                       f"so the noise reaches the wheels amplified; layers 10× wider (k/φ = "
                       f"{0.1 / s['time_constant_s']:g} 1/s) bring that under a quarter (tests/test_mechanisms.py). The "
                       f"layers were chosen for a noiseless loop; they are narrow for this noise.")
    return out


def _why_bias(results, scenario, facts):
    bias = facts.get("bias")
    offsets = facts.get("bias_offsets")
    if not bias:
        return []
    pairs = []
    for controller, by_path in bias.items():
        for path, predicted in by_path.items():
            m = _metrics_of(results, scenario, controller, path)
            pairs.append((predicted, m["settled_rms_error_m"] if m else None))
    dev = _agreement(pairs)
    s = _scenario(results, scenario)["sensor"] or {}
    if dev is None or not s.get("bias_theta"):
        return []
    last = results["rankings"][scenario][-1]["controller"]
    parts = {
        "KanayamaController": "Kanayama's K_θ sin e_θ must be matched by K_y e_y, a cross-track offset "
                              "K_θ sin(b_θ)/K_y = {}",
        "IntegralController": "the integral controller's velocity field must turn the robot by b_θ, an offset of "
                              "v_r b_θ/k_p ({} at path {}'s speed)",
        "SlidingModeController": "sliding mode's surface σ_θ = e_θ + atan(k_y e_y) = 0 holds tan(b_θ)/k_y = {}",
        "PIDController": "the PID integrates the offset away",
    }
    listed = []
    for c in results["controllers"]:
        if c in parts and c in bias:
            o = (offsets or {}).get(c)
            if c == "PIDController":
                listed.append(parts[c])
            elif o is not None and c == "IntegralController":
                listed.append(parts[c].format(f"{1e3 * o['offset_m']:.1f} mm", o["path"]))
            elif o is not None:
                listed.append(parts[c].format(f"{1e3 * o['offset_m']:.1f} mm"))
    head = f"Why {_name(last)} is last: " if last in bias else "Why: "
    text = (head + f"the heading bias b_θ = {s['bias_theta']:g} rad cannot be seen either, and each law keeps the "
            f"measured pose where its heading term is balanced: " + "; ".join(listed) + ". ")
    if dev <= AGREE:
        return [text + f"That offset plus the position bias, evaluated along each path "
                       f"(`rover_cosim.mechanisms.bias_error`), predicts every settled RMS error within {_pct1(dev)}."]
    return [text + f"Evaluated along each path with the position bias, that does not predict the settled RMS errors "
                   f"(off by up to {_pct1(dev)})."]


def _why_mismatch(results, scenario, facts):
    f = facts.get("integral_mismatch")
    if not f:
        return []
    pairs = [(pred, (_metrics_of(results, scenario, "IntegralController", p) or {}).get("settled_rms_error_m"))
             for p, pred in f.items()]
    dev = _agreement(pairs)
    if dev is None:
        return []
    last = results["rankings"][scenario][-1]["controller"]
    head = "Why the integral controller is last: " if last == "IntegralController" else "The integral controller: "
    text = (head + "its integrators are its own wheel-speed states (eq. 12), and its speed loop drives their mean to "
            "v_des, not the robot's speed; nothing integrates the position error. The states must exceed the path's "
            "speed by Δv to move the mismatched plant along it, and only the guidance's proportional term "
            "k_p (p_d − p) asks for that, with a steady error (1 + τ k_p) Δv / k_p along the track")
    if dev <= AGREE:
        text += (f", which predicts its settled RMS error within {_pct1(dev)} on every path "
                 f"(`rover_cosim.mechanisms.mismatch_error`): " + _list(
                     f"{_m(pred)} against {_m(meas)} (path {p})" for p, (pred, meas) in zip(f, pairs)) + ".")
        text += (" Kanayama's law, static, also keeps an offset; the PID and sliding mode integrate the errors "
                 "themselves and leave far less.")
    else:
        text += f"; that does not predict its settled RMS error (off by up to {_pct1(dev)})."
    return [text]


def _why_tight(results, scenario, facts):
    f = (facts.get("integral_tight") or {}).get("paths") or {}
    out = []
    for path, t in f.items():
        m = _metrics_of(results, scenario, "IntegralController", path)
        if m is None or m["settled_mean_speed_m_s"] is None:
            continue
        dev = abs(m["settled_mean_speed_m_s"] / t["speed_m_s"] - 1)
        turned = {c: mc["turned_rad"] / mc["path_turned_rad"] for c in results["controllers"]
                  if (mc := _metrics_of(results, scenario, c, path)) is not None and mc["path_turned_rad"]}
        others = [c for c in results["controllers"] if c != "IntegralController" and c in turned]
        if dev > AGREE or not others:
            continue
        settle = results["settings"]["settle_time_s"]
        out.append(f"Why the integral controller is first: on path {path} the wheel limit is below the outer wheel's "
                   f"need all lap long. The integral controller keeps turning (its heading turns through "
                   f"{_pct(turned['IntegralController'])} of the path's turning over the lap, against "
                   + _list(f"{_pct(turned[c])} ({_name(c)})" for c in others)
                   + f") and only falls behind: after {settle:g} s it runs at {m['settled_mean_speed_m_s']:.4f} m/s, "
                     f"the fastest speed that keeps the path's turn rate with the outer wheel at the limit, "
                     f"v_max − b|ω_r|/2 = {t['speed_m_s']:.4f} m/s (within {_pct1(dev)}). Its steering loop acts on "
                     f"the difference of its two wheel states, so with the outer one clamped at the limit the inner "
                     f"one gives way. The others command a speed and a turn rate and clip each wheel: falling behind, "
                     f"they ask for more speed, the clipped outer wheel cannot give it, and the turn rate goes instead.")
    return out


def _why_step(results, scenario, facts):
    f = facts.get("integral_steering")
    s = _scenario(results, scenario)
    if not f or s["step"] is None or "IntegralController" not in results["controllers"]:
        return []
    entry = next((e for e in f["steps"] if e["step_s"] == s["step"]), None)
    if entry is None:
        return []
    bound = (f"ω_n h < 2(√(1 + ζ²) − ζ) = {f['stable_omega_n_h']:.3f}, h < {1e3 * f['max_stable_step_s']:.1f} ms at "
             f"ω_n = {f['omega_n']:g} rad/s, ζ = {f['zeta']:g}")
    if entry["root_modulus"] < 1.0:
        return [f"The integral controller is stable at this step: its steering loop, discretised as the FMU does it, "
                f"needs {bound}, and here ω_n h = {entry['omega_n_h']:.3g}."]
    m = [_metrics_of(results, scenario, "IntegralController", p) for p in results["paths"]]
    if any(x is None for x in m) or any(x["tube_time_s"] is not None for x in m):
        return []
    top = max(x["saturated_fraction"] for x in m)
    return [f"Why the integral controller loses the path: its steering loop, discretised as the FMU does it (one "
            f"explicit step of the wheel states, then the heading advanced exactly with them), is stable only for "
            f"{bound} (`rover_cosim.mechanisms.max_stable_step`); here ω_n h = {entry['omega_n_h']:.3g}, and the "
            f"heading error is multiplied by {entry['root']:.3g} at every step until the wheel commands sit at the "
            f"limit (up to {_pct(top)} of the steps). That belongs to the law's gain ω_n = {f['omega_n']:g} rad/s "
            f"sampled this slowly, not to a defect."]


# -- the figures --------------------------------------------------------------------------------

COLORS = {"IntegralController": "#1f5fbf", "KanayamaController": "#e69f00", "PIDController": "#009e73",
          "SlidingModeController": "#c0392b"}
EXTRA_COLORS = ("#7b3294", "#555555", "#a6611a", "#018571")


def plot_scenario(results, traces, scenario, out, fmt="png", dpi=110, root=None):
    """One figure: a panel per path, each controller's tracking error over the lap (max per bin, log axis).

    ``root``: the output folder the user named, when ``out`` is below it (see rover_cosim.outputs.NewFile).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from . import plots

    s = _scenario(results, scenario)
    settle = results["settings"]["settle_time_s"]
    tube = results["settings"]["tube_m"]
    paths = results["paths"]
    import textwrap

    step = s["step"] or 0.001
    bins = results["settings"]["trace_bins"]
    title = [f"{s['title']}: tracking error, largest in each of {bins} bins of the lap (h = {1e3 * step:g} ms)",
             *textwrap.wrap(s["what"], 100)]
    shown_here = [c for c in results["controllers"] if cases_for(results, scenario, c)]
    legend_rows = -(-len(shown_here) // 4)
    header = 0.2 * len(title) + 0.35 + 0.2 * (legend_rows - 1)   # inches: title lines, then the legend
    height = 2.35 * len(paths) + header + 0.5
    with plt.rc_context(plots.STYLE):
        fig, axes = plt.subplots(len(paths), 1, figsize=(7.6, height), squeeze=False)
        for ax, path in zip(axes[:, 0], paths):
            lows, highs, end, failed = [], [], 0.0, []
            for i, controller in enumerate(results["controllers"]):
                case = next(iter(cases_for(results, scenario, controller, path)), None)
                color, dashes = _style(results, controller, i)
                trace = traces.get(f"{scenario}/{controller}/{path}")
                if case is None:
                    continue
                if case["status"] != "complete" or trace is None:
                    failed.append(_name(controller))
                    continue
                values = np.array(trace["values"])
                bins = len(values)
                edges = np.arange(bins + 1) * (trace["samples"] / bins) * trace["step"]
                edges[-1] = (trace["samples"] - 1) * trace["step"]
                end = max(end, edges[-1])
                shown = np.where(values > 0, values, np.nan)
                ax.stairs(shown, edges, color=color, lw=1.3, baseline=None, ls=dashes)
                positive = values[values > 0]
                if positive.size:
                    lows.append(positive.min())
                    highs.append(positive.max())
            if not highs:
                ax.text(0.5, 0.5, "no completed run", transform=ax.transAxes, ha="center")
                continue
            ax.set_yscale("log")
            low = max(min(lows) / 3, 1e-16)
            high = max(max(highs) * 3, tube * 3)
            ax.set_ylim(low, high)
            ax.set_xlim(0, end)
            ax.axvspan(0, min(settle, end), color="0.92", zorder=0, lw=0)
            ax.axhline(tube, color="0.35", ls="--", lw=0.9)
            notes = [f"shaded: first {settle:g} s (not in the settled error)", f"dashed: {100 * tube:g} cm tube"]
            if low < ROUND_OFF_M:
                ax.axhspan(low, ROUND_OFF_M, color="0.8", alpha=0.5, lw=0, zorder=0)
                notes.append(f"band: round-off (< {ROUND_OFF_M:.0e} m)")
            ax.set_title("; ".join(notes), loc="right", fontsize=7, color="0.35")
            scale = results["path_facts"].get(path, {}).get("time_scale")
            ax.set_title(f"path {path}" + (f" (s = {scale:g})" if scale else ""), loc="left")
            ax.set_ylabel("|p − p_d| (m)")
            if failed:
                ax.text(0.99, 0.97, f"failed: {', '.join(failed)}", transform=ax.transAxes, ha="right", va="top",
                        fontsize=7, color="0.2")
        axes[-1, 0].set_xlabel("time (s)")
        handles = [plt.Line2D([], [], color=_style(results, c, i)[0], ls=_style(results, c, i)[1], lw=1.6)
                   for i, c in enumerate(shown_here)]
        fig.suptitle("\n".join(title), fontsize=9, y=1 - 0.05 / height, va="top")
        fig.legend(handles, [_name(c) for c in shown_here], loc="upper center", ncol=min(len(handles), 4),
                   bbox_to_anchor=(0.5, 1 - (0.2 * len(title) + 0.08) / height), frameon=False, fontsize=8)
        fig.subplots_adjust(top=1 - (header + 0.25) / height, bottom=0.5 / height, left=0.1, right=0.98,
                            hspace=0.5)
        out = Path(out)
        plots._save(fig, out, fmt, dpi, root=root)
        plt.close(fig)
    return out


# -- the Markdown -----------------------------------------------------------------------------------


def _cells(results, scenario, controller, fn):
    parts = []
    for path in results["paths"]:
        case = next(iter(cases_for(results, scenario, controller, path)), None)
        if case is None:
            parts.append("–")
        elif case["status"] != "complete":
            parts.append("failed")
        else:
            parts.append(fn(case["metrics"]))
    return " / ".join(parts)


def _sets_text(s):
    parts = [f"plant {s['plant']}"] if s.get("plant") else []
    parts += [f"{k} = {v:g}" for k, v in s["sets"].items()]
    if s["step"] is not None:
        parts.append(f"h = {1e3 * s['step']:g} ms")
    if s["offset"] is not None:
        parts.append(f"offset {s['offset'][0]:g} m, {s['offset'][1]:g} rad")
    if s["sensor"] is not None:
        parts.append((s.get("sensor_fmu") or "PoseSensor") + " " + (", ".join(f"{k} = {v:g}" for k, v in s["sensor"].items()) or "at its defaults"))
    return "; ".join(parts) or "nothing"


def render_markdown(results):
    """BENCHMARK.md from the results dict alone (every number below comes from ``results``)."""
    st = results["settings"]
    settle, tube = st["settle_time_s"], st["tube_m"]
    paths = results["paths"]
    facts = results["path_facts"]
    L = []
    add = L.append
    n = len([c for c in results["controllers"] if c not in results.get("retuned", {})])
    count = {1: "one tracking law", 2: "two tracking laws", 3: "three tracking laws", 4: "four tracking laws",
             5: "five tracking laws", 6: "six tracking laws"}.get(n, f"{n} tracking laws")
    add(f"# Controller benchmark: {count} for a differential-drive robot")
    add("")
    add("<!-- Generated by `rover-cosim benchmark`. Do not edit: every number comes from results.json, "
        "written by the same run. -->")
    add("")
    add("Regenerate everything on this page (figures, `results.json`, this file) with:")
    add("")
    add("```sh")
    command = results.get("generated_by") or COMMAND
    add(f"{COMMAND}         # writes docs/benchmark/; the runs are cached in build/benchmark/" if command == COMMAND
        else command)
    add("```")
    add("")
    laps = "; ".join(f"path {p}: s = {facts[p]['time_scale']:g}, a lap of {facts[p]['period_s']:.6g} s" for p in paths
                     if p in facts)
    add(f"rover-cosim {results['rover_cosim_version']}. Every controller runs every path in every scenario below: "
        f"one lap of the path at the time scale that keeps the fastest wheel at 90 % of the Rover 5's limit "
        f"({laps}), from the reference start (on the path, heading along it, wheels at the path's speeds), "
        f"Gauss-Seidel, h = 1 ms unless the scenario says otherwise, each controller with its default gains "
        f"([docs/INTERFACE.md](../INTERFACE.md) gives the laws and the gains). "
        f"{len(results['cases'])} runs, each measured at every communication step."
        + (f" **Every run stops at t = {st['stop_time_s']:g} s**, not after a lap (`--stop-time`)."
           if st["stop_time_s"] is not None else ""))
    add("")
    add("| controller | what it is |")
    add("| --- | --- |")
    for c in results["controllers"]:
        add(f"| {c} | {_about(results, c)} |")
    add("")

    add("## How it is measured")
    add("")
    add("With e(t) = |p(t) − p_d(t)| the distance between the robot (the plant's true pose, not what a sensor "
        "reports) and the desired point, at t0 and after every step:")
    add("")
    add(f"- **Settled error**: max and RMS of e over t ≥ T_s = {settle:g} s, the settling window: the first "
        f"{settle:g} s are left out, so that correcting a start off the path does not count"
        + (" ([offset](#offset) says whether that is long enough)." if any(
            x["name"] == "offset" for x in results["scenarios"]) else "."))
    add(f"- **Into the {100 * tube:g} cm tube**: the time from which e ≤ {tube:g} m holds to the end of the lap "
        "(enter *and stay*); 0 when e never leaves the tube, *never* when the lap ends outside it.")
    add("- **Effort**: ∫ (a_L² + a_R²) dt in m²/s³, a = the applied wheel speed's change over a step divided by h "
        "(the wheel speed is held over each step), from the first step on. A command that jumps at every step, as "
        "noise passed through does, makes this large and grows as h shrinks.")
    add("- **Saturated**: the share of steps at which a wheel *command* is at or beyond ±v_max of the plant "
        "(counted on the commands, since with a wheel gain k < 1 the applied speed k·v_max never reaches the "
        "limit).")
    L.extend(rover5_measures(results))
    add("- **Failed**: a run that did not complete (an FMU error, a rejected parameter); it is listed with its "
        "reason.")
    add(f"- **Rank**: by the worst path's RMS error after {settle:g} s (the largest of the paths' values), or, in a "
        f"scenario that tests how fast a controller recovers (an offset start), by the worst path's time into the "
        f"tube; lower is better. A controller with a failed run ranks after those without, one that never enters "
        f"the tube for good after those that do.")
    add("")
    add("Cells with one value per path give them in the order " + " / ".join(paths) + ".")
    add("")

    add("## Scenarios")
    add("")
    add("Defined once, as data (`rover_cosim.scenario.SCENARIOS`; `apply_scenario(name, RunConfig(...))` gives the "
        "run of any of them, for any path and controller). A scenario changes only what it names: the controllers "
        "keep their defaults (b = 0.277 m, unit wheel gains), and the path keeps the nominal time scale.")
    add("")
    add("| scenario | what it models | what it sets |")
    add("| --- | --- | --- |")
    for s in results["scenarios"]:
        add(f"| {s['name']} | {s['title']}: {s['what']} | {_sets_text(s)} |")
    add("")

    add("## Rankings")
    add("")
    n = len(results["controllers"])
    add("Best first, with the value each is ranked by (worst path).")
    add("")
    add("| scenario | ranked by | " + " | ".join(f"{i}." for i in range(1, n + 1)) + " |")
    add("| --- | --- |" + " --- |" * n)
    for s in results["scenarios"]:
        add(f"| [{s['name']}](#{s['name']}) | " + " | ".join(ranking_cells(results, s["name"])) + " |")
    add("")

    for s in results["scenarios"]:
        name = s["name"]
        add(f"## {name}")
        add("")
        add(f"**{_capital(s['title'])}**: {s['what']}.")
        add("")
        add(" ".join(sentences(results, name) + rover5_sentences(results, name)))
        add("")
        reasons = why(results, name)
        if reasons:
            add(" ".join(reasons))
            add("")
        add(f"| rank | controller | max error after {settle:g} s | RMS error after {settle:g} s | into the "
            f"{100 * tube:g} cm tube | effort (m²/s³) | commands saturated | failed |")
        add("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for r in results["rankings"][name]:
            c = r["controller"]
            add(f"| {r['rank']} | {c} "
                f"| {_cells(results, name, c, lambda m: _e(m['settled_max_error_m']))} "
                f"| {_cells(results, name, c, lambda m: _e(m['settled_rms_error_m']))} "
                f"| {_cells(results, name, c, lambda m: _s(m['tube_time_s']))} "
                f"| {_cells(results, name, c, lambda m: _e(m['effort_m2_s3']))} "
                f"| {_cells(results, name, c, lambda m: _pct(m['saturated_fraction']))} "
                f"| {r['failed']} of {r['runs']} |")
        add("")
        add("Errors in m, paths " + " / ".join(paths) + ".")
        add("")
        L.extend(rover5_motor_table(results, name))
        if name in results["figures"]:
            add(f"![{s['title']}: tracking error over the lap, per path]({results['figures'][name]})")
            add("")

    L.extend(rover5_section(results))
    add("## Failed runs")
    add("")
    failed = [c for c in results["cases"] if c["status"] != "complete"]
    if not failed:
        add(f"None: all {len(results['cases'])} runs completed.")
    for c in failed:
        add(f"- {c['scenario']}, {c['controller']}, path {c['path']}: {c['reason']}")
    add("")
    add("## One run on its own")
    add("")
    example_scenarios = [x for x in results["scenarios"] if not _rover5(x)] or results["scenarios"]
    add("Any run of the tables, e.g. the " + (f"{example_scenarios[-1]['name']}" if example_scenarios else "")
        + " scenario with the PID controller on path II, with the monitor that measured it:")
    add("")
    add("```python")
    add("from rover_cosim.monitors import BenchmarkMonitor")
    add("from rover_cosim.scenario import RunConfig, apply_scenario, prepare, run_case")
    add("")
    add(f"monitor = BenchmarkMonitor(settle_time={settle!r}, tube={tube!r}, bins={st['trace_bins']!r})")
    name = example_scenarios[-1]["name"] if example_scenarios else "nominal"
    stop = f", stop_time={st['stop_time_s']!r}" if st["stop_time_s"] is not None else ""
    add(f"config = apply_scenario(\"{name}\", RunConfig(path=\"II\", controller=\"build/fmus/PIDController.fmu\"{stop}, "
        f"monitor=monitor))")
    add("result, metrics, metadata = run_case(prepare(config))")
    add("print(metrics.as_dict()[\"settled_rms_error_m\"])")
    add("```")
    add("")
    example = next((c for c in cases_for(results, name, "PIDController", "II") if c["status"] == "complete"), None)
    if example is not None:
        add(f"prints {example['metrics']['settled_rms_error_m']!r} (m), the table's "
            f"{_e(example['metrics']['settled_rms_error_m'])}.")
        add("")
    add("## Reading the figures")
    add("")
    add(f"One figure per scenario, one panel per path: each controller's tracking error e(t) over the lap, on a log "
        f"axis, as the largest e in each of {st['trace_bins']} equal parts of the lap (so spikes and noise show at "
        f"their full height). The shaded start is the part left out of the settled error, the dashed line the {100 * tube:g} cm tube; "
        f"errors below {ROUND_OFF_M:.0e} m are round-off.")
    return "\n".join(L).rstrip() + "\n"


# -- the Rover 5 scenarios: motors, encoders, slip (issue 18) -------------------------------------------


def _rover5(s):
    """Whether scenario ``s`` (a dict) is one of the Rover 5's: a plant of its own, or the odometry."""
    return bool(s.get("plant") or s.get("sensor_fmu"))


def _published(results):
    return [c for c in results["controllers"] if c not in results.get("retuned", {})]


def _style(results, controller, i):
    """(colour, line style) of a controller's trace: a retuned variant dashed, in its controller's colour."""
    base = results.get("retuned", {}).get(controller, {}).get("controller")
    if base is not None:
        j = results["controllers"].index(base) if base in results["controllers"] else i
        return COLORS.get(base, EXTRA_COLORS[j % len(EXTRA_COLORS)]), (0, (4, 2))
    return COLORS.get(controller, EXTRA_COLORS[i % len(EXTRA_COLORS)]), "-"


def _about(results, controller):
    retuned = results.get("retuned", {}).get(controller)
    if retuned is None:
        return ABOUT.get(controller, "an FMU given to `rover-cosim benchmark --controller`")
    params = ", ".join(f"{k} = {v:.4g}" for k, v in retuned["parameters"].items())
    return (f"{_name(retuned['controller'])}, retuned for the Rover 5's motors "
            f"([below](#the-rover-5s-motors-against-the-steering-loop)): {params}")


def rover5_measures(results):
    """The "How it is measured" lines for the motor metrics (when a run had a plant with motors)."""
    if not any("motors" in c for c in results["cases"]):
        return []
    V = results.get("rover5", {}).get("motors", {}).get("V_bat_V")
    return [f"- **Motors** (scenarios on RoverPlantDynamic): the peak voltage |u| and current |i| of the two "
            f"motors over the steps; the share of steps at which a voltage is at the battery's limit"
            + (f" ±{V:g} V" if V else "")
            + " (on this plant the driver clamps the voltage, so that is where the actuators saturate; the "
              "commands are still clamped at ±v_max); and the **holds**: how many times a track came to rest and "
              "static friction held it there, and the longest hold."]


def _ratios(results, scenario, against, controllers):
    parts = []
    for c in controllers:
        here, ref = _worst_settled(results, scenario, c), _worst_settled(results, against, c)
        if here is not None and ref:
            parts.append(f"{_name(c)} {_times(here / ref)}")
    return parts


def _motor(results, scenario, controller, path, key):
    case = next(iter(cases_for(results, scenario, controller, path)), None)
    return None if case is None or "motors" not in case else case["motors"][key]


def rover5_sentences(results, scenario):
    """What the numbers of a Rover 5 scenario show, beyond :func:`sentences`; each computed from ``results``.

    The mechanisms they state are checked by tests/test_rover5.py: the holds where a
    track reverses (R2), the odometry's sample-and-hold lag, the slip's geometry.
    """
    s = _scenario(results, scenario)
    if not _rover5(s):
        return []
    names = [x["name"] for x in results["scenarios"]]
    settle = results["settings"]["settle_time_s"]
    facts = results.get("rover5", {})
    paths = results["paths"]
    published = _published(results)
    retuned = [c for c in results.get("retuned", {}) if cases_for(results, scenario, c)]
    out = []
    odometry = s.get("sensor_fmu") == "OdometrySensor"
    motors = bool(s.get("plant"))
    chi = s["sets"].get("plant.chi", 1.0)
    # against the scenario it adds to
    against = ("dynamic-odometry" if chi != 1.0 else "odometry" if motors and odometry else "nominal")
    if against in names:
        parts = _ratios(results, scenario, against, published)
        if parts:
            out.append(f"Against {against}, the worst path's RMS error after {settle:g} s is multiplied by: "
                       f"{', '.join(parts)}.")
    done = [c for c in cases_for(results, scenario) if c["status"] == "complete"]

    if motors and done and chi == 1.0:
        # where the tracks reverse, static friction holds them
        quiet = [p for p in paths if p in facts.get("paths", {}) and not facts["paths"][p]["reversals"]]
        busy = {p: facts["paths"][p]["reversals"] for p in paths if facts.get("paths", {}).get(p, {}).get("reversals")}
        if quiet and not any(_motor(results, scenario, c["controller"], p, "holds") for c in done for p in quiet
                             if c["path"] == p):
            out.append(f"On path{'s' if len(quiet) > 1 else ''} {_list(quiet)} both tracks run forward all lap and "
                       f"no track is ever held.")
        if busy:
            counts = sorted({len(r) for r in busy.values()})
            longest = max((c["motors"]["longest_hold_s"] for c in done if "motors" in c and c["path"] in busy),
                          default=None)
            stick = max(r["stick_s"] for rs in busy.values() for r in rs)
            deficit = max(r["deficit_m"] for rs in busy.values() for r in rs)
            shift = max(r["displacement_m"] for rs in busy.values() for r in rs)
            there = [c for c in done if c["path"] in busy]
            low = min(there, key=lambda c: c["metrics"]["max_error_m"])
            high = max(there, key=lambda c: c["metrics"]["max_error_m"])
            held = sorted({_motor(results, scenario, c["controller"], c["path"], "holds") for c in there})
            out.append(
                f"On path{'s' if len(busy) > 1 else ''} {_list(busy)} a track's speed changes sign "
                f"{_list(str(n) for n in counts)} times a lap, and each time static friction holds it at rest "
                f"(the deadband): the runs count {_list(str(n) for n in held)} holds a lap, the longest "
                f"{_s(longest)}. Held, the track's PI driver must swing the motor current from Coulomb friction one "
                f"way to static friction the other before the track turns again: at the path's own rate of "
                f"command that is {_s(stick)} after the command passes through zero (eq. R2 of "
                f"`rover_cosim.rover5`"
                + ("; in the loop sooner, as the controller pushes the held track's command on" if longest is not None
                   and longest < stick else "") + "). "
                f"Meanwhile the held track falls up to {_m(deficit)} behind its command, which would take the "
                f"robot's centre {_m(shift)} off if nothing corrected it; the largest errors there are "
                f"{_m(low['metrics']['max_error_m'])} ({_name(low['controller'])}) to "
                f"{_m(high['metrics']['max_error_m'])} ({_name(high['controller'])})"
                + (f", at most {_times(high['metrics']['max_error_m'] / shift)} that displacement"
                   if high["metrics"]["max_error_m"] <= HOLD_ERROR_BOUND * shift else "") + ".")
        peak = max(done, key=lambda c: c["motors"]["max_voltage_V"] if "motors" in c else 0.0)
        V = facts.get("motors", {}).get("V_bat_V")
        limited = max((c["motors"]["voltage_limited_fraction"] or 0.0) for c in done if "motors" in c)
        if "motors" in peak and V:
            steady = facts.get("paths", {}).get(peak["path"], {})
            # the peak is a track's steady voltage at the path's top speed when the two agree to STEADY_V
            steady = steady if steady and abs(peak["motors"]["max_voltage_V"] -
                                              steady["steady_voltage_at_peak_V"]) <= STEADY_V else None
            if limited == 0:
                out.append(f"No motor voltage reaches the battery's {V:g} V: the highest is "
                           f"{peak['motors']['max_voltage_V']:.2f} V ({_name(peak['controller'])}, path "
                           f"{peak['path']})"
                           + (f", the steady voltage of a track at the path's top speed, "
                              f"{steady['peak_track_speed_m_s']:.3f} m/s ({steady['steady_voltage_at_peak_V']:.2f} V)"
                              if steady else "")
                           + ", so the driver never saturates.")
            else:
                out.append(f"A motor voltage is at the battery's {V:g} V on up to {_pct(limited)} of the steps.")
    if odometry and not motors and done:
        lag = {p: f for p, f in facts.get("paths", {}).items() if p in paths}
        odo = facts.get("odometry", {})
        if "I" in lag and odo:
            values = [_settled(results, scenario, c, "I") for c in published]
            values = [v for v in values if v is not None]
            if values:
                out.append(
                    f"On path I, at its constant {lag['I']['speed_m_s']:.3f} m/s, the controllers track the pose "
                    f"the odometry sampled last, on average (T_s − h)/2 = {1e3 * (odo['T_s'] - odo['step_s']) / 2:g} "
                    f"ms old, so the robot runs ahead of the path by v (T_s − h)/2 = "
                    f"{1e3 * lag['I']['sample_hold_lag_m']:.2f} mm; the counts' quantisation (one count: "
                    f"r dφ = {1e3 * odo['count_m']:.3f} mm) moves that, and the published controllers' RMS errors "
                    f"after {settle:g} s on path I are {1e3 * min(values):.2f} to {1e3 * max(values):.2f} mm.")
    if odometry and done and chi == 1.0:
        out.extend(held_pose_sentences(results, scenario))
    if chi != 1.0 and done:
        pred = {p: facts["paths"][p]["slip"]["settled_max_error_m"] for p in paths if p in facts.get("paths", {})}
        if pred:
            seen = {p: [c["metrics"]["settled_max_error_m"] for c in done if c["path"] == p] for p in pred}
            out.append(
                f"With chi = {chi:g} the odometry sees every turn {chi:g} times too large, so a robot that keeps "
                f"its odometry's pose on the path turns only 1/{chi:g} of each of the path's turns: a robot that "
                f"did so exactly would end up, after {settle:g} s, at most "
                + _list(f"{_m(v)} off on path {p}" for p, v in pred.items())
                + "; the runs' max errors after " + f"{settle:g} s are "
                + _list(f"{_m(min(v))} to {_m(max(v))} on path {p}" for p, v in seen.items() if v)
                + ". No gain can see it: the odometry's pose is all any controller gets.")
    if retuned:
        parts = []
        for label in retuned:
            base = results["retuned"][label]["controller"]
            here, ref = _worst_settled(results, scenario, label), _worst_settled(results, scenario, base)
            if here is not None and ref:
                parts.append(f"{_name(base)} {_times(here / ref)}")
        if parts:
            out.append(f"Retuned for the motors, the worst path's RMS error after {settle:g} s is, against the "
                       f"published gains: {', '.join(parts)}.")
        rule = facts.get("rule", {})
        if odometry and rule.get("omega_star_with_odometry_rad_s") is not None:
            out.append(f"The retuning is for the motors alone: with the odometry's sample-and-hold in the loop "
                       f"too, the same {rule['pm_min_deg']:g}° of phase margin allows the integral controller's "
                       f"steering loop only ω_n = {rule['omega_star_with_odometry_rad_s']:.1f} rad/s, below the "
                       f"ω* = {rule['omega_star_rad_s']:.1f} rad/s the variants are tuned to "
                       f"([below](#the-rover-5s-motors-against-the-steering-loop)).")
    return out


#: Predicted and measured shares of steps at the limit "agree" within this, absolute (held_pose_sentences).
HELD_POSE_AGREE = 0.02


def held_pose_facts(results, scenario):
    """What mechanism 9 of :mod:`rover_cosim.mechanisms` (a pose held while the reference moves on) predicts for
    the runs of an odometry ``scenario``, from ``results`` alone (no run): per controller whose law it models,
    the share of steps with a wheel command at the limit on each of paths I-III, and on the circle (path I) the
    outer wheel's ramp S and the headroom H = v_max - its need.  The gains are the published ones
    (:data:`rover_cosim.rover5.PUBLISHED`, the FMUs' defaults) with a retuned variant's parameters over them;
    T_s, h and the count are the odometry's (``results["rover5"]["odometry"]``).  None if there is nothing to
    predict.
    """
    from rover_models.kinematics import WHEEL_BASE

    from . import mechanisms as mm
    from .rover5 import PUBLISHED

    odo = results.get("rover5", {}).get("odometry")
    paths = [p for p in results["paths"] if p in PATHS and p in results["path_facts"]]
    if not odo or "I" not in paths:
        return None
    out = {"T_s": odo["T_s"], "step_s": odo["step_s"], "count_m": odo["count_m"], "controllers": {}}
    v_r, omega_r = make_trajectory("I", results["path_facts"]["I"]["time_scale"]).body_velocity(0.0)
    out.update(speed_m_s=v_r, omega_r_rad_s=omega_r, reference_step_m=v_r * odo["step_s"])
    for label in results["controllers"]:
        base = results.get("retuned", {}).get(label, {}).get("controller", label)
        law = MECHANISM_LAWS.get(base, (None,))[0]
        cases = {c["path"]: c for c in cases_for(results, scenario, label) if c["status"] == "complete"}
        if law in (None, "integral") or base not in PUBLISHED or "I" not in cases:
            continue
        gains = {**PUBLISHED[base], **results.get("retuned", {}).get(label, {}).get("parameters", {})}
        v_max = next(iter(cases.values()))["metrics"]["v_max_m_s"]
        ramps = mm.held_pose_ramp(law, gains, v_r, omega_r, WHEEL_BASE)
        outer = 0 if omega_r < 0 else 1
        out["controllers"][label] = {
            "ramp_m_s2": ramps[outer], "headroom_m_s": v_max - (v_r + 0.5 * WHEEL_BASE * abs(omega_r)),
            "predicted": {p: mm.held_pose_saturation(p, results["path_facts"][p]["time_scale"], law, gains,
                                                     WHEEL_BASE, v_max, odo["T_s"]) for p in paths if p in cases},
            "measured": {p: cases[p]["metrics"]["saturated_fraction"] or 0.0 for p in paths if p in cases}}
    return out if out["controllers"] else None


def held_pose_sentences(results, scenario):
    """Why a controller's wheel commands are at the limit so often with the odometry: mechanism 9 of
    :mod:`rover_cosim.mechanisms`, predicted by :func:`held_pose_facts` and set beside the measured shares
    (checked by tests/test_mechanisms.py).  [] when no controller's commands are at the limit on 1 % of the
    steps or more, or the prediction does not apply."""
    f = held_pose_facts(results, scenario)
    if f is None:
        return []
    c = f["controllers"]
    busy = sorted((k for k in c if max(c[k]["measured"].values()) >= 0.01), key=lambda k: -c[k]["measured"]["I"])
    if not busy:
        return []
    quiet = [k for k in c if k not in busy]
    motors = bool(_scenario(results, scenario).get("plant"))
    T, H = f["T_s"], c[busy[0]]["headroom_m_s"]
    others = [p for p in results["paths"] if p != "I" and all(p in c[k]["predicted"] for k in busy)]
    dev = max(abs(c[k]["measured"][p] - c[k]["predicted"][p]) for k in busy for p in c[k]["predicted"])

    def shares(key, path):
        return ", ".join(_pct(c[k][key][path]) for k in busy)

    names = _list(_name(k) for k in busy)
    if motors:
        low = all(c[k]["measured"][p] >= c[k]["predicted"][p] for k in busy for p in c[k]["predicted"])
        V = results.get("rover5", {}).get("motors", {}).get("V_bat_V")
        if not low or not V:
            return []
        return [f"The same held pose drives {names} to the limit here, and more: the kinematic plant's prediction "
                f"(as in [odometry](#odometry)), {shares('predicted', 'I')} of the steps on path I, is below the "
                f"measured {shares('measured', 'I')} on every path. The rest is the motors' own limit, the "
                f"battery's voltage: while it holds a track's driver at {V:g} V, the driver's anti-windup "
                f"(back-calculation) stops its integrator from making up the loss, so the track runs slower on "
                f"average than its clipped command and the loop raises the ramp further. With the battery out of "
                f"the driver's reach ({2 * V:g} V), or the anti-windup off, the shares on path I are the prediction "
                f"within 1.5 percentage points (tests/test_mechanisms.py)."]
    if dev > HELD_POSE_AGREE:
        return [f"A pose held for T_s = {1e3 * T:g} ms while the reference moves on does not predict the shares of "
                f"steps at the limit of {names} (off by up to {100 * dev:.1f} percentage points; "
                f"`rover_cosim.mechanisms.held_pose_saturation`)."]
    top = max(abs(c[k]["ramp_m_s2"]) * T / 2 for k in quiet) if quiet else None
    integral = [k for k in results["controllers"] if results.get("retuned", {}).get(k, {}).get("controller", k)
                == "IntegralController" and cases_for(results, scenario, k)]
    integral_zero = integral and all(not (x["metrics"]["saturated_fraction"] or 0.0) for k in integral
                                     for x in cases_for(results, scenario, k) if x["status"] == "complete")
    text = (f"Why {names} are at the limit so often: between two odometry samples the pose they see is held for "
            f"T_s = {1e3 * T:g} ms while the reference moves on, so the along-track error they see ramps up by "
            f"v_r T_s = {1e3 * f['speed_m_s'] * T:.2f} mm on path I (the heading error by |ω_r| T_s = "
            f"{1e3 * abs(f['omega_r_rad_s']) * T:.2f} mrad) and falls back at each sample. Through each law's gains "
            f"on those errors the outer wheel's command ramps at S = "
            + ", ".join(f"{abs(c[k]['ramp_m_s2']):.3g}" for k in busy)
            + f" m/s² in that order, ±S T_s/2 = ±" + ", ".join(f"{abs(c[k]['ramp_m_s2']) * T / 2:.3f}" for k in busy)
            + f" m/s about the path's wheel speed, against the headroom H = {H:.4f} m/s by which path I's outer "
              f"wheel stays below v_max")
    if top is not None and top <= H:
        text += f" (the published gains: ±{top:.4f} m/s at most, within it)"
    text += (f". A robot that stays on the path averages the path's wheel speeds, so the loop raises the ramp "
             f"until its clipped mean is the path's again; the counts' quantisation (one count, "
             f"{1e3 * f['count_m']:.3f} mm, is {f['count_m'] / f['reference_step_m']:.1f} of the reference's "
             f"{1e3 * f['reference_step_m']:.3f} mm steps) spreads the ramp evenly, and a share 1 − √(H/A), "
             f"A = S T_s/2, of the steps is at the limit: predicted {shares('predicted', 'I')} on path I against the "
             f"measured {shares('measured', 'I')}")
    groups = {}
    for p in others:   # paths with the same shares (II and III have the same speeds) said once
        groups.setdefault((shares("predicted", p), shares("measured", p)), []).append(p)
    if groups:
        text += ("; " + "; ".join(f"{pred} on path{'s' if len(ps) > 1 else ''} {_list(ps)} against {meas}"
                                  for (pred, meas), ps in groups.items())
                 + ", where the outer wheel is near v_max for part of the lap only")
    text += f" (within {100 * dev:.1f} percentage points, `rover_cosim.mechanisms.held_pose_saturation`)."
    out = [text, f"It is the hold, not the counts: with counts 100 times finer the shares are whole numbers of "
                 f"steps of the {round(T / f['step_s'])} in a hold, as predicted, and with the controller stepping "
                 f"at T_s the ramp and nearly every step at the limit are gone (tests/test_mechanisms.py)."]
    if integral_zero:
        out.append("The integral controller's wheel commands are its own integrator states (eq. 12), which a held "
                   "pose does not make jump: none is at the limit, retuned or not.")
    out.append("This belongs to the laws with gains this high seeing a pose held for many of their steps, not to "
               "a defect of the implementation.")
    return out


def _motor_cells(results, scenario, controller, key, fmt):
    parts = []
    for path in results["paths"]:
        value = _motor(results, scenario, controller, path, key)
        parts.append("–" if value is None else fmt(value))
    return " / ".join(parts)


def rover5_motor_table(results, scenario):
    """The motor table of a scenario on RoverPlantDynamic (lines), or []."""
    if not any("motors" in c for c in cases_for(results, scenario)):
        return []
    lines = ["| controller | peak voltage (V) | at the battery limit | peak current (A) | holds | longest hold |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in results["rankings"][scenario]:
        c = r["controller"]
        lines.append(f"| {c} | {_motor_cells(results, scenario, c, 'max_voltage_V', lambda v: f'{v:.2f}')} "
                     f"| {_motor_cells(results, scenario, c, 'voltage_limited_fraction', _pct)} "
                     f"| {_motor_cells(results, scenario, c, 'max_current_A', lambda v: f'{v:.2f}')} "
                     f"| {_motor_cells(results, scenario, c, 'holds', lambda v: f'{v:d}')} "
                     f"| {_motor_cells(results, scenario, c, 'longest_hold_s', lambda v: f'{v:.3f} s')} |")
    return lines + ["", "Paths " + " / ".join(results["paths"]) + ".", ""]


def rover5_section(results):
    """The section on the motors against the integral controller's steering loop, and the retuning (lines)."""
    f = results.get("rover5")
    if not f:
        return []
    m, paper, rule = f["motors"], f["paper"], f["rule"]
    L = ["## The Rover 5's motors against the steering loop", ""]
    L.append(
        f"The tracks follow their speed commands through the PI driver with a bandwidth of "
        f"{m['bandwidth_straight_rad_s']:.1f} rad/s on a straight run and {m['bandwidth_turning_rad_s']:.1f} rad/s "
        f"turning ([docs/INTERFACE.md](../INTERFACE.md#roverplantdynamic-the-rover-5-with-its-motors)). The "
        f"integral controller's steering loop, L(s) = ω_n² T_m(s) / (s (s + 2ζω_n)) with T_m the tracks' speed "
        f"loop (`rover_cosim.rover5`), has Table 1's ω_n = {paper['omega_n_rad_s']:g} rad/s and ζ = "
        f"{paper['zeta']:g}: on the kinematic plant (T_m = 1) it crosses over at "
        f"{paper['crossover_kinematic_rad_s']:.1f} rad/s with a phase margin of "
        f"{paper['phase_margin_kinematic_deg']:.1f}°. There the tracks pass {paper['motor_gain_at_crossover']:.3f} "
        f"of a commanded speed difference, {paper['motor_lag_at_crossover_deg']:.1f}° late, so with the motors in "
        f"the loop it crosses over at {paper['crossover_rad_s']:.1f} rad/s with "
        f"{paper['phase_margin_deg']:.1f}°: **the steering loop is faster than the motors can follow**. An "
        f"initial heading error overshoots the path by {100 * paper['heading_overshoot']:.1f} % of itself instead "
        f"of the reference model's {100 * paper['heading_overshoot_kinematic']:.2f} % (`tests/test_rover5.py` "
        f"checks both against runs). The largest ω_n that keeps a phase margin of {rule['pm_min_deg']:g}° is "
        f"ω* = {rule['omega_star_rad_s']:.1f} rad/s, {rule['omega_star_over_bandwidth']:.2f} of the turning "
        f"bandwidth, where the overshoot is {100 * rule['heading_overshoot']:.1f} %; with the odometry's "
        f"sample-and-hold (about T_s/2 of delay) in the loop as well it is "
        f"{rule['omega_star_with_odometry_rad_s']:.1f} rad/s.")
    L.append("")
    integral = "IntegralController"
    label = integral + RETUNED
    if "dynamic" in [x["name"] for x in results["scenarios"]] and label in results.get("retuned", {}):
        here, ref = _worst_settled(results, "dynamic", label), _worst_settled(results, "dynamic", integral)
        if here is not None and ref:
            L.append(f"On the dynamic plant the integral controller's worst-path RMS error after "
                     f"{results['settings']['settle_time_s']:g} s is {_m(ref)} with ω_n = {paper['omega_n_rad_s']:g} "
                     f"rad/s and {_m(here)} with ω* ({_times(here / ref)})"
                     + (": from the reference start the paths ask little of the steering loop, and what limits it "
                        "there is the tracks' friction (the [dynamic](#dynamic) scenario says where; "
                        "`tests/test_rover5.py` removes the friction and the error falls below a third), not the "
                        "loop's bandwidth." if here / ref > 1.0 / SAME else "."))
            L.append("")
    if results.get("retuned"):
        L.append("**The retuning.** " + rule["method"].replace("omega*", "ω*").replace("omega_n", "ω_n")
                 .replace("zeta", "ζ").replace("alpha", "α").replace("lambda", "λ").replace("theta", "θ")
                 .replace("p_max", "p_max").replace(" deg", "°")
                 + " The variants run in the scenarios "
                 + _list(x["name"] for x in results["scenarios"] if x.get("retuned"))
                 + ", beside the published gains; the others test the published gains only.")
        L.append("")
        L.append("| controller | fastest published pole p_max (rad/s) | α | retuned parameters |")
        L.append("| --- | --- | --- | --- |")
        for label, r in results["retuned"].items():
            base = r["controller"]
            info = f["retuning"].get(base, {})
            alpha = info.get("alpha")
            L.append(f"| {label} | {_num(info.get('p_max_rad_s'), 4)} | {_num(alpha, 4) if alpha else '–'} | "
                     + ", ".join(f"{k} = {v:.4g}" for k, v in r["parameters"].items()) + " |")
        L.append("")
    return L
