"""The controller benchmark: every controller over every path and scenario, measured, ranked, drawn, written up.

:func:`run_benchmark` plans one case per (scenario, controller, path)
(:data:`rover_cosim.scenario.SCENARIOS`, one lap each), runs them through the
sweep machinery (:func:`rover_cosim.sweep.plan_each`, :func:`~rover_cosim.sweep.run_sweep`:
a local process pool or Dask, every finished case cached), measures each with
:class:`rover_cosim.monitors.BenchmarkMetrics` at every step, and writes

* ``results.json``: every measured number, the scenario table and the settings;
* ``figures/error-<scenario>.png``: the controllers' tracking error over time, one figure per scenario;
* ``BENCHMARK.md``, rendered from ``results.json`` alone (:func:`render_markdown`, in
  :mod:`rover_cosim.benchmark_report`: the facts computed from the numbers, the sentences in the template
  ``templates/BENCHMARK.md.j2``).

Nothing machine-specific (paths, wall times) goes into those files: the same
code gives the same bytes, from a fresh run or from the cache.
"""
import json
import math
import os
from functools import lru_cache
from pathlib import Path

from rover_models.trajectories import PATHS, make_trajectory

from . import __version__
from .monitors import MOTOR_METRICS, BenchmarkMonitor, MotorBenchmarkMonitor
from .options import BENCHMARK_CACHE, BENCHMARK_CONTROLLERS, BENCHMARK_OUT
from .outputs import make_folders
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


def command_line(out=DEFAULT_OUT, scenarios=None, controllers=None, paths=None, stop_time=None, fmt="png",
                 dpi=None):
    """The command line that writes what a benchmark with these options writes (the report quotes it): the
    options that change the report, in one order; :data:`COMMAND` for the committed benchmark.

    ``--workers``, ``--dask``, ``--timeout`` and ``--cache`` change where and how fast the runs go, not what is
    written, and are not in it.  ``dpi``: None is the default resolution.
    """
    import os
    import shlex

    from .options import DEFAULT_DPI

    words = COMMAND.split()
    if Path(out) != Path(DEFAULT_OUT):
        words += ["--out", str(out)]
    for option, value in (("--scenario", scenarios), ("--controller", controllers), ("--path", paths)):
        if value:
            words += [option, ",".join(map(str, value))]
    if stop_time is not None:
        words += ["--stop-time", f"{stop_time:g}"]
    if fmt != "png":
        words += ["--format", fmt]
    if dpi is not None and dpi != DEFAULT_DPI:
        words += ["--dpi", str(dpi)]
    # a name the locale could not decode (LC_ALL=C, 'bé') holds surrogates: shown as the bytes it was, in UTF-8
    return os.fsencode(shlex.join(words)).decode("utf-8", "replace")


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
    os.close(make_folders(out_dir))   # as mkdir -p; a link planted below the nearest existing parent is refused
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


def make_benchmark(out_dir=DEFAULT_OUT, cache_dir=DEFAULT_CACHE, paths=None, scenarios=None, controllers=None,
                   stop_time=None, workers=None, dask=None, timeout=None, fmt="png", dpi=None, stop_signals=None,
                   log=None):
    """Run the benchmark as ``rover-cosim benchmark`` does: the options checked, then :func:`run_benchmark`.

    In this order: the scenario names are looked up; the controllers must be
    names of :data:`CONTROLLERS` or existing FMU files, with different names;
    ``out_dir`` and ``cache_dir`` must differ; the FMU files given are checked
    against the controller's contract
    (:func:`rover_cosim.run_command.guard_parts`); both folders are made (with
    their parents); then the runs go and the report is written, quoting the
    command line that writes the same (:func:`command_line`).

    Parameters
    ----------
    out_dir, cache_dir : path
        BENCHMARK.md, results.json and figures/; the runs' sweep folder.
    paths : list of str, optional
        Default: I, II, III.
    scenarios : list of str, optional
        Scenario names (default: all).
    controllers : list of str, optional
        Controller names or FMU files (default: :data:`CONTROLLERS`).
    stop_time, workers, dask, timeout, fmt, stop_signals, log
        As for :func:`run_benchmark`.
    dpi : int, optional
        Figure resolution (default :data:`rover_cosim.options.DEFAULT_DPI`).

    Returns
    -------
    (pathlib.Path, dict)
        The BENCHMARK.md written, and the results (as results.json holds them).

    Raises
    ------
    rover_cosim.errors.ConfigError
        An unknown scenario or controller, a missing FMU file, two controllers
        of one name, or ``out_dir`` the same folder as ``cache_dir``.
    rover_cosim.errors.FMUError
        An FMU the controller's contract refuses.
    rover_cosim.sweep.SweepInterrupted
        On a stop request (nothing is written into ``out_dir`` then).
    """
    from .options import DEFAULT_DPI
    from .outputs import output_folder
    from .run_command import guard_parts

    dpi = DEFAULT_DPI if dpi is None else dpi
    resolved = [scenario_named(name) for name in scenarios] if scenarios else None
    for name in controllers or ():
        if name.endswith(".fmu"):
            if not Path(name).is_file():
                raise ConfigError(f"rover-cosim benchmark: --controller {name}: no such FMU file")
        elif name not in CONTROLLERS:
            raise ConfigError(f"rover-cosim benchmark: --controller {name!r} is unknown: must be one of "
                              f"{', '.join(CONTROLLERS)}, or an FMU file (*.fmu)")
    if controllers and len({Path(c).stem for c in controllers}) != len(controllers):
        raise ConfigError(f"rover-cosim benchmark: --controller {','.join(controllers)}: two controllers with the "
                          f"same name")
    if Path(out_dir).resolve() == Path(cache_dir).resolve():
        raise ConfigError(f"rover-cosim benchmark: --out and --cache are both {out_dir}; give them different "
                          f"folders")
    for name in controllers or ():
        if name.endswith(".fmu"):
            guard_parts({"controller": Path(name)}, parameters={}, log=log)
    out = output_folder(out_dir, parents=Path(out_dir) == DEFAULT_OUT)
    cache = output_folder(cache_dir, option="--cache", parents=Path(cache_dir) == DEFAULT_CACHE)
    kwargs = {"controllers": controllers} if controllers else {}
    results = run_benchmark(out, cache, paths=paths or tuple(PATHS), scenarios=resolved,
                            command=command_line(out=out_dir, scenarios=scenarios, controllers=controllers,
                                                 paths=paths, stop_time=stop_time, fmt=fmt, dpi=dpi),
                            workers=workers, dask=dask, stop_time=stop_time, fmt=fmt, dpi=dpi, timeout=timeout,
                            stop_signals=stop_signals, log=log, **kwargs)
    return out / REPORT_NAME, results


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
        "code": [hashlib.sha256(path.read_bytes()).hexdigest()
                 for path in (here / "benchmark.py", *sorted((here / "mechanisms").glob("*.py")))],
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
    out.update(_odometry_motors_facts(plan_, gains, settle))
    out.update(_odometry_voltage_facts(plan_, gains, settle))
    out.update(_odometry_count_noise_facts(plan_, gains, settle))
    out.update(_odometry_count_loop_facts(plan_, gains, settle))
    sliding = gains.get("SlidingModeController")
    if sliding is not None and _cases_of(plan_, "noise"):
        out["sliding_mode_hold"] = {"along_track_floor_m": sliding["k_x"] / sliding["lambda_x"],
                                    "heading_floor_rad": sliding["k_theta"] / sliding["lambda_theta"],
                                    "time_constant_s": sliding["phi_x"] / sliding["k_x"] if sliding["k_x"] else None}
    out.update(_clip_bias_start_facts(plan_, gains, monitor))
    out.update(_tight_paths_facts(plan_, gains, monitor))
    out.update(_tight_integral_facts(plan_, gains, monitor))
    out.update(_nominal_mismatch_facts(plan_, gains, settle))
    out.update(_motor_speedup_facts(plan_, gains, settle))
    out.update(_noise_laws_facts(plan_, gains, settle))
    out.update(_efforts_facts(plan_, gains, settle))
    out.update(_noise_paths_facts(plan_, gains, settle))
    out.update(_odometry_rms_facts(plan_, gains, settle))
    out.update(_odometry_holds_facts(plan_, gains, settle))
    out.update(_retune_holds_facts(plan_, gains, settle))
    out.update(_tube_current_facts(plan_, gains, monitor))
    out.update(_slip_facts(plan_, gains, settle))
    out.update(_step_loss_facts(plan_, gains, monitor))
    out.update(_path_effort_facts(plan_))
    out.update(_hold_delay_step_facts(plan_, gains, settle))
    out.update(_offset_clipped_facts(plan_, gains, monitor))
    out.update(_odometry_currents_facts(plan_, gains, settle))
    out.update(_noise_drift_facts(plan_, gains, settle))
    out.update(_longest_hold_facts(plan_, gains, settle))
    out.update(_hold_effort_facts(plan_, gains, settle))
    return out


def _hold_delay_step_facts(plan_, gains, settle):
    """The sample-and-hold delay's settled RMS error (:func:`rover_cosim.mechanisms.hold_delay_error`) at the coarser
    steps of the scenarios h5 and h20, for the laws it models: ``{"hold_delay_steps": {scenario: {controller:
    {path: m}}}}``."""
    from . import mechanisms as mm

    out = {}
    for scenario in ("h5", "h20"):
        for point in _cases_of(plan_, scenario):
            controller, case = point.coords["controller"], point.case
            if controller in gains and MECHANISM_LAWS[controller][0] != "integral":
                out.setdefault(scenario, {}).setdefault(controller, {})[point.coords["path"]] = mm.hold_delay_error(
                    case.trajectory, case.time_scale, MECHANISM_LAWS[controller][0], gains[controller],
                    case.config.step, settle, case.stop_time)
    return {"hold_delay_steps": out} if out else {}


def _step_loss_facts(plan_, gains, monitor):
    """Where the integral controller's sampled steering loop is unstable (its root's modulus above 1 at the case's
    step): what :mod:`rover_cosim.mechanisms.step_loss` says it leaves, the parked robot's error (P1) and the effort
    bound (P2), ``{"step_loss": {scenario: {path: {"rms_m", "max_m", "effort_bound_m2_s3"}}}}``."""
    from . import mechanisms as mm
    from .mechanisms.step_loss import parked_error, swap_effort_bound

    integral = gains.get("IntegralController")
    if integral is None:
        return {}
    found = {}
    for point in plan_.points:
        case = point.case
        if case is None or point.coords["controller"] != "IntegralController":
            continue
        h = case.config.step
        if abs(mm.steering_roots(integral["omega_n"], integral["zeta"], h)[0]) <= 1.0:
            continue
        v_max = min(case.parameters["plant"]["v_max"], case.parameters["controller"]["v_max"])
        found.setdefault(point.coords["scenario"], {})[point.coords["path"]] = {
            **parked_error(case.trajectory, case.time_scale, monitor.settle_time, case.stop_time, h),
            "effort_bound_m2_s3": swap_effort_bound(v_max, h, case.stop_time)}
    return {"step_loss": found} if found else {}


def _path_effort_facts(plan_):
    """The path's own wheel accelerations over the lap (eq. E1 of :mod:`rover_cosim.mechanisms.efforts`), the
    effort of a robot that follows the path exactly: ``{"path_effort": {path: m²/s³}}`` for the nominal cases' paths
    (their wheel base and time scale)."""
    from .mechanisms.efforts import path_effort

    out = {}
    for point in _cases_of(plan_, "nominal"):
        path, case = point.coords["path"], point.case
        if path not in out:
            out[path] = path_effort(case.trajectory, case.time_scale, case.parameters["plant"]["b"], 0.0,
                                    case.stop_time)
    return {"path_effort": out} if out else {}


def _tube_current_facts(plan_, gains, monitor):
    """Scenario mismatch: each run's time into the tube from the error equations that predict its settled error
    (rover_cosim.mechanisms.mismatch_tube), per path and controller; scenario dynamic: the running and breakaway
    currents and the peak after a hold at the path's own rate (rover_cosim.mechanisms.currents), with the plant's
    parameters (the report puts each run's own hold into the same equations)."""
    from rover_models import dynamics

    from .mechanisms.currents import breakaway_current, loop_peak, peak_at_path_rate, running_current
    from .mechanisms.mismatch_tube import integral_tube_time, law_tube_time, reversal_disturbances

    out = {}
    tubes = {}
    for point in _cases_of(plan_, "mismatch"):
        controller = point.coords["controller"]
        if controller not in gains:
            continue
        case, law = point.case, MECHANISM_LAWS[controller][0]
        plant, params = case.parameters["plant"], case.parameters["controller"]
        k_L, k_R = plant.get("k_L", 1.0), plant.get("k_R", 1.0)
        if law == "integral":
            found = integral_tube_time(case.trajectory, case.time_scale, gains[controller]["k_p"],
                                       gains[controller]["tau"], k_L, k_R, plant["b"], monitor.tube, case.config.step,
                                       case.stop_time)
        else:
            found = law_tube_time(case.trajectory, case.time_scale, law, gains[controller], k_L, k_R, params["b"],
                                  plant["b"], monitor.tube, case.config.step, case.stop_time)
        tubes.setdefault(controller, {})[point.coords["path"]] = found
    if tubes:
        out["mismatch_tube"] = {"tube_m": monitor.tube, "by_controller": tubes, "reversals": {}}
        for point in _cases_of(plan_, "mismatch"):
            path, case = point.coords["path"], point.case
            if path not in out["mismatch_tube"]["reversals"]:
                plant, params = case.parameters["plant"], case.parameters["controller"]
                out["mismatch_tube"]["reversals"][path] = reversal_disturbances(
                    case.trajectory, case.time_scale, plant.get("k_L", 1.0), plant.get("k_R", 1.0), params["b"],
                    plant["b"])
    from .rover5 import track_reversals

    dynamic = [p for p in _cases_of(plan_, "dynamic") if p.case.parameters.get("plant", {}).get("chi", 1.0) == 1.0]
    if dynamic:
        plant = dynamic[0].case.parameters["plant"]
        p = {k: float(plant.get(k, v)) for k, v in dynamics.DEFAULTS.items()}
        paths, loop = {}, {}
        for point in dynamic:
            path, label = point.coords["path"], point.coords["controller"]
            if path not in paths:
                reversals = track_reversals(point.case.trajectory, p["b"])
                paths[path] = {"reversals": len(reversals),
                               "at_path_rate_A": max((peak_at_path_rate(p, a) for _, _, a in reversals),
                                                     default=None)}
            base = label[:-len(RETUNED)] if label.endswith(RETUNED) else label
            params = point.case.parameters["controller"]
            if base not in MECHANISM_LAWS or not paths[path]["reversals"] \
                    or not all(n in params for n in MECHANISM_LAWS[base][1]):
                continue
            law, names = MECHANISM_LAWS[base]
            loop.setdefault(label, {})[path] = loop_peak(point.case.trajectory, point.case.time_scale, law,
                                                         {n: params[n] for n in names}, p)
        out["currents"] = {"running_A": running_current(p, p["v_max"]), "breakaway_A": breakaway_current(p),
                           "c_v": p["c_v"], "plant": p, "paths": paths, "loop": loop}
    return out


#: The scenarios whose RMS errors rover_cosim.mechanisms.odometry_rms predicts: the odometry, with and without motors.
ODOMETRY_RMS = ("odometry", "dynamic-odometry")


def _odometry_rms_facts(plan_, gains, settle):
    """What :mod:`rover_cosim.mechanisms.odometry_rms` predicts for the runs of :data:`ODOMETRY_RMS`:
    ``{"odometry_rms": {"paths": {path: {"lead_m", "lead_rms_m", "uniform_rms_m", "speed_m_s"}}, "count_m",
    "count_noise_m", "T_s", "step_s", "ripple": {label: {"gain_1_s", "ripple_m"}}, "limited": ...}}`` (``limited``:
    :func:`_limited_lead_facts`, eqs. Q5-Q7 for the PID's and Kanayama's runs), from the cases' own
    parameters (the odometry's, the controller's as it ran); {} when neither scenario is planned.  The paths'
    predictions do not depend on the gains or the plant (eq. Q1, Q4 with uniform fractions); the ripple (Q2) is
    each controller's at path I's first speed.  ``gains`` is unused (the cases carry their gains)."""
    from .mechanisms import odometry_rms as orms

    points = [p for s in ODOMETRY_RMS for p in _cases_of(plan_, s)]
    if not points:
        return {}
    paths, ripple, common = {}, {}, None
    for point in points:
        case, path, label = point.case, point.coords["path"], point.coords["controller"]
        sensor = case.parameters.get("sensor", {})
        T_s, h = sensor["T_s"], case.config.step
        count_m = sensor["r"] * 2.0 * math.pi / sensor["counts_per_rev"]
        common = common or {"T_s": T_s, "step_s": h, "count_m": count_m, "count_noise_m": orms.count_noise(count_m),
                            "b": sensor["b"]}
        if path not in paths:
            v0 = case.trajectory.body_velocity(0.0)[0]
            paths[path] = {
                "speed_m_s": v0, "lead_m": orms.lead_error(v0, T_s, h),
                "lead_rms_m": orms.lead_rms(case.trajectory, case.time_scale, T_s, h, settle, case.stop_time),
                "uniform_rms_m": orms.count_error_rms(case.trajectory, case.time_scale, T_s, h, count_m, sensor["b"],
                                                      settle, case.stop_time)}
        base = next((c for c in MECHANISM_LAWS if Path(case.config.controller).stem == c), None)
        if base and label not in ripple and _is_circle(case.trajectory):
            g = case.parameters["controller"]
            gain = orms.along_track_gain(MECHANISM_LAWS[base][0], g)
            ripple[label] = {"gain_1_s": gain,
                             "ripple_m": orms.sawtooth_ripple(gain, case.trajectory.body_velocity(0.0)[0], T_s)}
    return {"odometry_rms": {**common, "paths": paths, "ripple": ripple, "limited": _limited_lead_facts(points, settle)}}


def _limited_lead_facts(points, settle):
    """Eqs. (Q5)-(Q7) of :mod:`rover_cosim.mechanisms.odometry_rms` for the PID's and Kanayama's runs among ``points``
    (the odometry scenarios'): ``{scenario: {label: {"paths": {path: RMS m after settle, Q4 with the lead at the
    commands' limits and uniform fractions}, "shares": {path: the lap's predicted share of steps beyond the limit,
    the PID's only}}}}``, with the case's gains, the controller's wheel base and limit, and on RoverPlantDynamic its
    driver's parameters (eq. Q5)."""
    from .mechanisms import odometry_rms as orms

    out = {}
    for point in points:
        case, label = point.case, point.coords["controller"]
        base = Path(case.config.controller).stem
        if base not in ("PIDController", "KanayamaController"):
            continue
        law, names = MECHANISM_LAWS[base]
        sensor, plant, params = case.parameters["sensor"], case.parameters["plant"], case.parameters["controller"]
        gains = {n: params[n] for n in names}
        v_max = min(plant["v_max"], params["v_max"])
        motors = plant if "V_bat" in plant else None
        count_m = sensor["r"] * 2.0 * math.pi / sensor["counts_per_rev"]
        entry = out.setdefault(point.coords["scenario"], {}).setdefault(label, {"paths": {}})
        entry["paths"][point.coords["path"]] = orms.limited_count_error_rms(
            case.trajectory, case.time_scale, sensor["T_s"], case.config.step, count_m, sensor["b"], settle,
            case.stop_time, law, gains, params["b"], v_max, motors)
        if law == "pid":
            entry.setdefault("shares", {})[point.coords["path"]] = orms.lap_blocked_share(
                case.trajectory, case.time_scale, gains, params["b"], v_max, sensor["T_s"], motors)
    return out


def _nominal_mismatch_facts(plan_, gains, settle):
    """The nominal and mismatch scenarios' mechanisms: the integral controller's sampling
    (:mod:`rover_cosim.mechanisms.integral_sampling`, nominal and h5), the sample-and-hold errors' parts with and
    without each law's integral action (nominal), and the other laws on the mismatched plant
    (:mod:`rover_cosim.mechanisms.mismatch_laws`)."""
    from .mechanisms.hold_delay import hold_delay_parts
    from .mechanisms.integral_sampling import integral_sampling_error
    from .mechanisms.mismatch_laws import mismatch_coefficients, mismatch_law_error

    out = {}
    integral = gains.get("IntegralController")
    sampling = {}
    for scenario in ("nominal", "h5"):
        for point in _cases_of(plan_, scenario):
            if point.coords["controller"] != "IntegralController" or integral is None:
                continue
            case, path = point.case, point.coords["path"]
            args = (case.trajectory, case.time_scale, integral, case.config.step, settle, case.stop_time)
            entry = {"predicted_m": integral_sampling_error(*args)}
            if scenario == "nominal":
                entry.update(speed_only_m=integral_sampling_error(*args, steering=False),
                             continuous_m=integral_sampling_error(case.trajectory, case.time_scale, integral, 0.0,
                                                                  settle, case.stop_time))
            sampling.setdefault(scenario, {})[path] = entry
    if sampling:
        out["integral_sampling"] = {"tau": integral["tau"], "k_p": integral["k_p"], "zeta": integral["zeta"],
                                    "omega_n": integral["omega_n"], **sampling}
    action = {}
    for point in _cases_of(plan_, "nominal"):
        controller = point.coords["controller"]
        if controller in gains and MECHANISM_LAWS[controller][0] != "integral":
            case = point.case
            args = (case.trajectory, case.time_scale, MECHANISM_LAWS[controller][0], gains[controller],
                    case.config.step, settle, case.stop_time)
            action.setdefault(controller, {})[point.coords["path"]] = {
                "with": hold_delay_parts(*args), "without": hold_delay_parts(*args, integral=False)}
    if action:
        out["hold_delay_integral"] = action
    laws = {}
    for point in _cases_of(plan_, "mismatch"):
        controller = point.coords["controller"]
        if controller not in gains or MECHANISM_LAWS[controller][0] == "integral":
            continue
        case = point.case
        plant, params = case.parameters["plant"], case.parameters["controller"]
        k = (plant.get("k_L", 1.0), plant.get("k_R", 1.0), params["b"], plant["b"])
        law = MECHANISM_LAWS[controller][0]
        args = (case.trajectory, case.time_scale, law, gains[controller], *k, settle, case.config.step, case.stop_time)
        entry = {"full": mismatch_law_error(*args)}
        if law != "kanayama":
            entry.update(without_integral=mismatch_law_error(*args, integral=False),
                         turn_only=mismatch_law_error(*args, speed=False),
                         speed_only=mismatch_law_error(*args, turn=False))
        laws.setdefault(controller, {})[point.coords["path"]] = entry
        coefficients = mismatch_coefficients(*k)
    if laws:
        out["mismatch_laws"] = {"coefficients": coefficients, "by_controller": laws}
        sliding = gains.get("SlidingModeController")
        if sliding is not None:
            layer = sliding["k_theta"] / sliding["phi_theta"]
            out["mismatch_laws"]["sliding_heading"] = {"proportional_1_s": sliding["lambda_theta"] + layer,
                                                       "integral_1_s2": layer * sliding["lambda_theta"]}
    return out


#: The along-track terms of each clipping law's speed (set to 0 to show they take the turn: scenario tight).
SPEED_TERMS = {"KanayamaController": ("K_x",), "PIDController": ("Kp_x", "Ki_x")}


def _clip_bias_start_facts(plan_, gains, monitor):
    """The wheel limit and the start: scenario tight's clipping laws with the wheels clipped (``tight_laws``); the
    bias's step at t0 in the integral controller's steering loop and each law's quasi-static tube time
    (``bias_start``); the clipping laws unclipped from the offset start (``offset_start``); each where planned."""
    out = {}
    for name, fn in (("tight_laws", _tight_laws_facts), ("bias_start", _bias_start_facts),
                     ("offset_start", _offset_start_facts)):
        found = fn(plan_, gains, monitor)
        if found:
            out[name] = found
    return out


def _tight_laws_facts(plan_, gains, monitor):
    """Per circle path of scenario tight and clipping law: its continuous command with the wheels clipped
    (rover_cosim.mechanisms.tight_laws.clipped_lap), with its speed terms and without, and the effort of one
    reversal of both wheels."""
    from .mechanisms.tight_laws import clipped_lap, reversal_effort

    found = {}
    for point in _cases_of(plan_, "tight"):
        controller, case = point.coords["controller"], point.case
        if controller not in gains or MECHANISM_LAWS[controller][0] == "integral" or not _is_circle(case.trajectory):
            continue
        law, params = MECHANISM_LAWS[controller][0], case.parameters["controller"]
        b = params.get("b", case.parameters["plant"]["b"])
        v_max = min(params["v_max"], case.parameters["plant"]["v_max"])
        entry = {"model": clipped_lap(case.trajectory, case.time_scale, law, gains[controller], b, v_max,
                                      monitor.settle_time, dt=0.01, stop_time=case.stop_time),
                 "reversal_effort_m2_s3": reversal_effort(v_max, case.config.step), "v_max_m_s": v_max}
        if controller in SPEED_TERMS:
            entry["without_speed_terms"] = {
                "zeroed": list(SPEED_TERMS[controller]),
                "model": clipped_lap(case.trajectory, case.time_scale, law,
                                     {**gains[controller], **dict.fromkeys(SPEED_TERMS[controller], 0.0)}, b, v_max,
                                     monitor.settle_time, dt=0.01, stop_time=case.stop_time)}
        found.setdefault(point.coords["path"], {})[controller] = entry
    return found


def _tight_paths_facts(plan_, gains, monitor):
    """Scenario tight on the paths that need more than v_max on stretches only (not circles): the stretches, the
    distance lost on each (P1), the path's turning over it, and per law its continuous command with the wheels
    clipped (the benchmark's numbers and each stretch's end state); for the integral controller its catch-up
    (P2) from the lost distance and from its model's error at the stretch's end
    (rover_cosim.mechanisms.tight_paths)."""
    from .mechanisms.tight_paths import catch_up, clipped_trace, inner_over_time, lap_numbers, lost_distance, \
        over_limit_stretches, path_turn, peak_excess

    found = {}
    for point in _cases_of(plan_, "tight"):
        controller, case = point.coords["controller"], point.case
        if controller not in gains or _is_circle(case.trajectory):
            continue
        law, params = MECHANISM_LAWS[controller][0], case.parameters["controller"]
        b = params.get("b", case.parameters["plant"]["b"])
        v_max = min(params["v_max"], case.parameters["plant"]["v_max"])
        path = found.get(point.coords["path"])
        if path is None:
            stretches = over_limit_stretches(case.trajectory, case.time_scale, b, v_max)
            if not stretches:
                continue
            path = found[point.coords["path"]] = {
                "v_max_m_s": v_max, "lap_s": case.stop_time, "stretches": [
                    {"start_s": a, "end_s": e, "lost_m": lost_distance(case.trajectory, case.time_scale, b, v_max,
                                                                       a, e),
                     "path_turn_rad": path_turn(case.trajectory, case.time_scale, a, e),
                     "peak_excess_m_s": peak_excess(case.trajectory, case.time_scale, b, v_max, a, e),
                     "inner_over_s": inner_over_time(case.trajectory, case.time_scale, b, v_max, a, e)}
                    for a, e in stretches],
                "by_controller": {}}
        stretches = [(s["start_s"], s["end_s"]) for s in path["stretches"]]
        trace = clipped_trace(case.trajectory, case.time_scale, law, gains[controller], b, v_max, dt=0.01,
                              stop_time=case.stop_time)
        entry = lap_numbers(trace, v_max, monitor.settle_time, monitor.tube, stretches)
        if law == "integral":
            first = path["stretches"][0]
            entry["catch_up_s"] = {
                "from_lost": catch_up(case.trajectory, case.time_scale, b, v_max, gains[controller]["k_p"],
                                      first["lost_m"], first["end_s"], monitor.tube),
                "from_model": catch_up(case.trajectory, case.time_scale, b, v_max, gains[controller]["k_p"],
                                       entry["stretches"][0]["error_m"], first["end_s"], monitor.tube)}
        if controller in SPEED_TERMS:   # to the first stretch's end: do they keep the turn without them?
            zeroed = {**gains[controller], **dict.fromkeys(SPEED_TERMS[controller], 0.0)}
            end = stretches[0][1]
            trace = clipped_trace(case.trajectory, case.time_scale, law, zeroed, b, v_max, dt=0.01,
                                  stop_time=0.01 * math.ceil(end / 0.01) + 0.01)
            entry["without_speed_terms"] = {"zeroed": list(SPEED_TERMS[controller]), **lap_numbers(
                trace, v_max, monitor.settle_time, monitor.tube, stretches[:1])["stretches"][0]}
        path["by_controller"][controller] = entry
    return {"tight_paths": found} if found else {}


def _tight_integral_facts(plan_, gains, monitor):
    """Scenario tight: on the circle paths the integral controller's lap with its outer wheel state clamped (K1,
    its steady state K2, its start's effort K3); on the other paths each law's effort, the path's own (E1) and its
    continuous command's with the wheels clipped (K4) (rover_cosim.mechanisms.tight_integral)."""
    from .mechanisms.efforts import path_effort
    from .mechanisms.tight_integral import circle_lag, clamped_lap, reduced_lap, trace_effort
    from .mechanisms.tight_paths import clipped_trace

    circles, efforts = {}, {}
    for point in _cases_of(plan_, "tight"):
        controller, case = point.coords["controller"], point.case
        if controller not in gains:
            continue
        law, params = MECHANISM_LAWS[controller][0], case.parameters["controller"]
        b = params.get("b", case.parameters["plant"]["b"])
        v_max = min(params["v_max"], case.parameters["plant"]["v_max"])
        if _is_circle(case.trajectory):
            if law == "integral":
                g = gains[controller]
                circles[point.coords["path"]] = {
                    "v_max_m_s": v_max, "k_p": g["k_p"],
                    "model": clamped_lap(case.trajectory, case.time_scale, g, b, v_max, monitor.settle_time,
                                         case.config.step, stop_time=case.stop_time),
                    "reduced": reduced_lap(case.trajectory, case.time_scale, b, v_max, g["k_p"], monitor.settle_time,
                                           stop_time=case.stop_time),
                    "circle": circle_lag(case.trajectory, case.time_scale, b, v_max, g["k_p"])}
            continue
        path = efforts.setdefault(point.coords["path"], {
            "path_m2_s3": path_effort(case.trajectory, case.time_scale, b, 0.0, case.stop_time), "by_controller": {}})
        path["by_controller"][controller] = trace_effort(clipped_trace(
            case.trajectory, case.time_scale, law, gains[controller], b, v_max, dt=0.01, stop_time=case.stop_time))
    found = {k: v for k, v in (("circles", circles), ("efforts", efforts)) if v}
    return {"tight_integral": found} if found else {}

def _bias_start_facts(plan_, gains, monitor):
    """Scenario bias, per path: the step the bias makes at t0 in the integral controller's steering loop and the
    linear loop's answer (effort, swing; rover_cosim.mechanisms.bias_start), the path's wheel margin; per law, the
    last time its quasi-static true error is outside the tube (None: never)."""
    from .mechanisms.bias import bias_offset
    from .mechanisms.bias_start import bias_step, outside_angle, step_effort, step_swing, tube_exit_time

    found = {}
    for point in _cases_of(plan_, "bias"):
        controller, case = point.coords["controller"], point.case
        if controller not in gains:
            continue
        sensor = case.parameters.get("sensor", {})
        b_x, b_y, b_theta = (sensor.get(k, 0.0) for k in ("bias_x", "bias_y", "bias_theta"))
        f = found.setdefault(point.coords["path"], {"tube_exit_s": {}})
        law = MECHANISM_LAWS[controller][0]
        f["tube_exit_s"][controller] = tube_exit_time(
            case.trajectory, case.time_scale,
            lambda v_r, omega_r, theta_r, law=law, g=gains[controller]: bias_offset(law, g, v_r, omega_r, theta_r,
                                                                                    b_theta),
            b_x, b_y, monitor.tube, case.config.step, case.stop_time)
        if law == "sliding_mode":
            f["sliding_mode_offset_m"] = math.tan(b_theta) / gains[controller]["k_y"]
            f["sliding_mode_outside_rad"] = outside_angle(f["sliding_mode_offset_m"], math.hypot(b_x, b_y),
                                                          monitor.tube)
        if law == "integral":
            g, params = gains[controller], case.parameters["controller"]
            v_max = min(params["v_max"], case.parameters["plant"]["v_max"])
            delta_0, turn_step = bias_step(case.trajectory, case.time_scale, b_x, b_y, b_theta, g["k_p"], v_max)
            v_r, omega_r = case.trajectory.body_velocity(0.0)
            f.update(delta_0_rad=delta_0, turn_step_rad_s=turn_step, bias_theta_rad=b_theta,
                     heading_rad=math.atan2(case.trajectory.evaluate(0.0)[3], case.trajectory.evaluate(0.0)[2]),
                     effort_m2_s3=step_effort(g["omega_n"], g["zeta"], case.config.step, g["b"], delta_0, turn_step),
                     swing_m_s=step_swing(g["omega_n"], g["zeta"], case.config.step, g["b"], delta_0, turn_step),
                     margin_m_s=v_max - (v_r + 0.5 * g["b"] * abs(omega_r)), v_max_m_s=v_max,
                     omega_n=g["omega_n"])
    return found


def _offset_start_facts(plan_, gains, monitor):
    """Scenario offset, per path and clipping law: the unclipped law's times to come within the wide tube and within
    the tube from the offset start, and the largest wheel command it asks for (rover_cosim.mechanisms.offset_start);
    for the integral controller its exp(-k_p t) decay's time from the start's position error into the tube
    (rover_cosim.mechanisms.offset.decay_time)."""
    from .mechanisms.offset import decay_time
    from .mechanisms.offset_start import tube_times

    found = {}
    for point in _cases_of(plan_, "offset"):
        controller, case = point.coords["controller"], point.case
        if controller not in gains or case.config.offset is None:
            continue
        offset_y, offset_theta = case.config.offset
        if MECHANISM_LAWS[controller][0] == "integral":
            k_p = gains[controller]["k_p"]
            found.setdefault(point.coords["path"], {})[controller] = {
                "k_p": k_p, "start_error_m": abs(offset_y),
                "tube_s": decay_time(k_p, abs(offset_y) / monitor.tube)}
            continue
        params = case.parameters["controller"]
        (wide, tube), peak = tube_times(case.trajectory, case.time_scale, MECHANISM_LAWS[controller][0],
                                        gains[controller], params.get("b", case.parameters["plant"]["b"]), offset_y,
                                        offset_theta, (monitor.wide * monitor.tube, monitor.tube),
                                        stop_time=min(monitor.settle_time, case.stop_time))
        found.setdefault(point.coords["path"], {})[controller] = {"wide_tube_s": wide, "tube_s": tube,
                                                                  "peak_command_m_s": peak}
    return found


#: The PID's integral gains, set to 0 to show that its integral action sets its place in scenario offset.
PID_INTEGRAL_GAINS = ("Ki_x", "Ki_y")


def _offset_clipped_facts(plan_, gains, monitor):
    """Scenario offset, per path and clipping law: its continuous loop with the wheels clipped from the offset start
    (rover_cosim.mechanisms.offset_start.clipped_tube_times), the times into the wide tube and the tube and the share
    of the steps at the limit, as run; for the PID the same with its integral gains at 0, and with its integrators
    left free while a wheel is clipped."""
    from .mechanisms.offset_start import clipped_tube_times

    found = {}
    for point in _cases_of(plan_, "offset"):
        controller, case = point.coords["controller"], point.case
        if controller not in gains or case.config.offset is None or MECHANISM_LAWS[controller][0] == "integral":
            continue
        law, g = MECHANISM_LAWS[controller][0], gains[controller]
        params, plant = case.parameters["controller"], case.parameters["plant"]
        b = params.get("b", plant["b"])
        v_max = min(plant["v_max"], params.get("v_max", plant["v_max"]))
        args = (case.trajectory, case.time_scale, law)
        rest = (b, v_max, *case.config.offset, (monitor.wide * monitor.tube, monitor.tube), case.config.step,
                min(monitor.settle_time, case.stop_time), case.stop_time)
        (wide, tube), share = clipped_tube_times(*args, g, *rest)
        entry = {"wide_tube_s": wide, "tube_s": tube, "saturated_fraction": share}
        if law == "pid":
            (_, tube), share = clipped_tube_times(*args, {**g, **{k: 0.0 for k in PID_INTEGRAL_GAINS}}, *rest)
            entry["without_integral"] = {"tube_s": tube, "saturated_fraction": share}
            (_, tube), share = clipped_tube_times(*args, g, *rest, conditional=False)
            entry["integrators_free"] = {"tube_s": tube, "saturated_fraction": share}
        found.setdefault(point.coords["path"], {})[controller] = entry
    return {"offset_clipped": found} if found else {}


#: The scenario whose runs :func:`_odometry_motors_facts` predicts (motors and odometry together).
ODOMETRY_MOTORS = "dynamic-odometry"
#: Phases of the held pose's sawtooth against a reversal at which the holds are counted (odometry_motors.reversal_holds).
HOLD_PHASES = 10


def _odometry_motors_facts(plan_, gains, settle):
    """What :mod:`rover_cosim.mechanisms.odometry_motors` predicts for the runs of :data:`ODOMETRY_MOTORS`:
    ``{"odometry_motors": {"paths": {path: {"reversals": [{t_s, side, accel_m_s2, speed_m_s, lag_m}], ...}},
    "controllers": {label: {"voltage_limited": {path: share}, "holds": {path: {"mean", "least", "most"}}}}}}``,
    each from the case's own parameters (the plant's, the odometry's, the controller's as it ran, retuned or
    not); {} when the scenario is not planned.  ``gains`` and ``settle`` are :func:`mechanism_facts`'s (unused:
    the cases carry their gains)."""
    from .mechanisms import odometry_motors as om
    from .mechanisms.held_pose import held_pose_ramp
    from .rover5 import track_reversals

    points = _cases_of(plan_, ODOMETRY_MOTORS)
    if not points:
        return {}
    paths, controllers = {}, {}
    for point in points:
        case, path, label = point.case, point.coords["path"], point.coords["controller"]
        plant, sensor = case.parameters["plant"], case.parameters.get("sensor", {})
        T_s, h = sensor["T_s"], case.config.step
        count_m = sensor["r"] * 2.0 * math.pi / sensor["counts_per_rev"]
        reversals = track_reversals(case.trajectory, plant["b"])
        if path not in paths:
            rows = []
            for t, side, a in reversals:
                v = case.trajectory.body_velocity(t)[0]
                rows.append({"t_s": t, "side": side, "accel_m_s2": a, "speed_m_s": v,
                             "lag_m": om.odometry_lag(v, T_s, h, count_m)})
            paths[path] = {"reversals": rows, "T_s": T_s, "step_s": h, "count_m": count_m,
                           "tolerance_m": count_m / 4.0}
        base = next((c for c, (law, names) in MECHANISM_LAWS.items()
                     if Path(case.config.controller).stem == c), None)
        law = MECHANISM_LAWS[base][0] if base else None
        if law in (None, "integral"):
            continue
        g = {n: case.parameters["controller"][n] for n in MECHANISM_LAWS[base][1]}
        b = case.parameters["controller"].get("b", plant["b"])
        entry = controllers.setdefault(label, {"voltage_limited": {}, "holds": {}, "start": {}})
        entry["voltage_limited"][path] = om.voltage_limit_saturation(case.trajectory, case.time_scale, law, g, b,
                                                                     plant, T_s)
        # at the lap's start (on path I, all lap): the outer wheel's ramp, its voltage band and headroom
        v0, omega0 = case.trajectory.body_velocity(0.0)
        outer = 0 if omega0 < 0 else 1
        need = v0 + 0.5 * b * abs(omega0)
        slope0 = held_pose_ramp(law, g, v0, omega0, b)[outer]
        entry["start"][path] = {"need_m_s": need, "slope_m_s2": slope0, "K_p": plant["K_p"],
                                "ripple_V": om.voltage_ripple(slope0, T_s, plant["K_p"]),
                                "steady_V": om.steady_voltage(plant, need),
                                "headroom_V": plant["V_bat"] - om.steady_voltage(plant, need),
                                "share": om.voltage_limit_share(slope0, T_s, plant, need)}
        counts = []
        for t, side, a in reversals:
            v, omega = case.trajectory.body_velocity(t)
            slope = held_pose_ramp(law, g, v, omega, b)[0 if side == "L" else 1]
            # the reversing track as the model's left one: its command's rate a, its ramp, the other at 2 v
            counts.append(om.reversal_holds(plant, a, slope, T_s, h, other=2.0 * v, phases=HOLD_PHASES))
        if counts:
            entry["holds"][path] = {"phases": HOLD_PHASES, "mean": sum(sum(c) / len(c) for c in counts),
                                    "least": sum(min(c) for c in counts), "most": sum(max(c) for c in counts)}
    return {"odometry_motors": {"paths": paths, "controllers": controllers}}


#: The counts' fractions per track at which each reversal's loop is started (odometry_holds.lap_holds: HOLD_GRID^2).
HOLD_GRID = 3


def _odometry_holds_facts(plan_, gains, settle):
    """``{"odometry_holds": {label: {path: rover_cosim.mechanisms.odometry_holds.lap_holds}}}``: for the runs of
    :data:`ODOMETRY_MOTORS` on the first path where a track reverses, the holds a lap each reversal's loop, closed
    (the plant's equations, the odometry, the law's own step, the case's parameters), predicts; {} without the
    scenario.  ``gains`` and ``settle`` are :func:`mechanism_facts`'s (unused: the cases carry their gains)."""
    from rover_models import dynamics

    from .mechanisms.odometry_holds import lap_holds, start_holds
    from .rover5 import track_reversals

    out = {}
    for point in _cases_of(plan_, ODOMETRY_MOTORS):
        case, label = point.case, point.coords["controller"]
        base = next((c for c in MECHANISM_LAWS if Path(case.config.controller).stem == c), None)
        plant, sensor = case.parameters["plant"], case.parameters.get("sensor", {})
        reversals = track_reversals(case.trajectory, plant["b"])
        if base is None or not reversals or label in out:
            continue    # the first path that reverses a track only (the model gives paths II and III alike, as the runs)
        p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
        out.setdefault(label, {})[point.coords["path"]] = lap_holds(
            p, case.trajectory, reversals, MECHANISM_LAWS[base][0], case.parameters["controller"], sensor["T_s"],
            case.config.step, sensor["counts_per_rev"], sensor["r"], sensor["b"], phases=HOLD_GRID)
        loop = (p, case.trajectory, reversals, MECHANISM_LAWS[base][0], case.parameters["controller"], sensor["T_s"],
                case.config.step, sensor["counts_per_rev"], sensor["r"], sensor["b"],
                tuple(plant[k] for k in ("x0", "y0", "theta0", "v_L0", "v_R0")))
        per, every = start_holds(*loop)
        _, corrected = start_holds(*loop, true_pose_at=[t - HOLD_DRIFT_LEAD for t, _, _ in reversals])
        out[label][point.coords["path"]]["from_start"] = {
            "holds": len(every), "per_reversal": [len(x) for x in per], "drift_removed": len(corrected),
            "drift_removed_lead_s": HOLD_DRIFT_LEAD}
        if MECHANISM_LAWS[base][0] == "integral":      # its command a step behind the run's (eq. H2, lag=1)
            lag_per, lag_every = start_holds(*loop, lag=1)
            out[label][point.coords["path"]]["from_start"].update(
                lagged=len(lag_every), lagged_per_reversal=[len(x) for x in lag_per])
    return {"odometry_holds": out} if out else {}


#: The odometry's pose is set to the true pose this long (s) before each crossing in the from-start loop's variant
#: without the drift (rover_cosim.mechanisms.odometry_holds.start_holds, true_pose_at): the window model's lead.
HOLD_DRIFT_LEAD = 2.0


#: The scenario with skid-steer slip whose tracks rover_cosim.mechanisms.slip models (as dynamic-odometry, chi > 1).
SLIP = "slip"


def _slip_facts(plan_, gains, settle):
    """What the models of dynamic-odometry predict with the slip's chi in the plant's parameters
    (:mod:`rover_cosim.mechanisms.slip`, eq. SL1: chi reaches the loop only through the yaw inertia each track
    carries), for the runs of :data:`SLIP`: ``{"slip": {"plant": {"chi", "yaw_inertia_kg_m2",
    "no_slip_yaw_inertia_kg_m2", "turning_tau_s", "no_slip_turning_tau_s"}, "controllers": {label: {"holds": {path:
    slip.slip_holds}, "count_noise": {path: {"sigma_u_V", "no_slip_sigma_u_V", "limited", "peak_V",
    "phase_margin_deg", "no_slip_phase_margin_deg"}}, "voltage_limited": {path: share}}}}}``; holds on the first
    path where a track reverses only (the model gives paths II and III alike, as the runs); {} without the
    scenario.  ``gains`` and ``settle`` are :func:`mechanism_facts`'s (unused: the cases carry their gains)."""
    from rover_models import dynamics

    from .mechanisms import odometry_motors as om
    from .mechanisms import odometry_voltage as ov
    from .mechanisms import slip as sl
    from .rover5 import phase_margin, track_reversals

    points = _cases_of(plan_, SLIP)
    if not points:
        return {}
    out = {"plant": None, "controllers": {}}
    for point in points:
        case, path, label = point.case, point.coords["path"], point.coords["controller"]
        base = next((c for c in MECHANISM_LAWS if Path(case.config.controller).stem == c), None)
        plant, sensor, params = case.parameters["plant"], case.parameters.get("sensor", {}), \
            case.parameters["controller"]
        p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
        bare = {**p, "chi": 1.0}
        if out["plant"] is None:
            out["plant"] = {"chi": p["chi"], "yaw_inertia_kg_m2": sl.yaw_inertia(p),
                            "no_slip_yaw_inertia_kg_m2": sl.yaw_inertia(bare),
                            "turning_tau_s": sl.turning_time_constant(p),
                            "no_slip_turning_tau_s": sl.turning_time_constant(bare)}
        if base is None:
            continue
        law, names = MECHANISM_LAWS[base]
        entry = out["controllers"].setdefault(label, {"holds": {}, "count_noise": {}, "voltage_limited": {}})
        T_s, h = sensor["T_s"], case.config.step
        count_m = sensor["r"] * 2.0 * math.pi / sensor["counts_per_rev"]
        b = params.get("b", plant["b"])
        reversals = track_reversals(case.trajectory, plant["b"])
        if reversals and not entry["holds"]:
            entry["holds"][path] = sl.slip_holds(
                p, case.trajectory, reversals, law, params, T_s, h, sensor["counts_per_rev"], sensor["r"],
                sensor["b"], tuple(plant[k] for k in ("x0", "y0", "theta0", "v_L0", "v_R0")), case.stop_time)
        if law == "integral":
            sigma = {}
            for key, q in (("", p), ("no_slip_", bare)):
                sigma[key] = ov.count_noise_voltage(q, params["omega_n"], params["zeta"], T_s, b, count_m)[1]
                sigma[key + "pm"] = math.degrees(phase_margin(q, params["omega_n"], params["zeta"], True,
                                                              T_s / 2.0)[1])
            need = ov.lap_demand(case.trajectory, b)
            entry["count_noise"][path] = {
                "sigma_u_V": sigma[""], "no_slip_sigma_u_V": sigma["no_slip_"], "phase_margin_deg": sigma["pm"],
                "no_slip_phase_margin_deg": sigma["no_slip_pm"], "limited": ov.normal_share(p, need, sigma[""]),
                "peak_V": ov.normal_peak(p, need, sigma[""], case.stop_time / h)}
        else:
            entry["voltage_limited"][path] = om.voltage_limit_saturation(
                case.trajectory, case.time_scale, law, {n: params[n] for n in names}, b, p, T_s)
    return {"slip": out}


def _longest_hold_facts(plan_, gains, settle):
    """``{"longest_holds": {label: {path: rover_cosim.mechanisms.odometry_holds.longest_hold}}}``: for every run of
    :data:`ODOMETRY_MOTORS` on a path where a track reverses, the longest hold of the lap's loop from its start
    (``odometry_holds.start_holds``, to its default end, :data:`~rover_cosim.mechanisms.odometry_holds.TAIL` s past
    the last reversal: no track is held after it), with its place and each reversal's longest; {} without the
    scenario.  ``gains`` and ``settle`` are :func:`mechanism_facts`'s (unused: the cases carry their gains)."""
    from rover_models import dynamics

    from .mechanisms.odometry_holds import longest_hold, start_holds
    from .rover5 import track_reversals

    out = {}
    for point in _cases_of(plan_, ODOMETRY_MOTORS):
        case, label = point.case, point.coords["controller"]
        base = next((c for c in MECHANISM_LAWS if Path(case.config.controller).stem == c), None)
        plant, sensor = case.parameters["plant"], case.parameters.get("sensor", {})
        reversals = track_reversals(case.trajectory, plant["b"])
        if base is None or not reversals:
            continue
        p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
        per, every = start_holds(p, case.trajectory, reversals, MECHANISM_LAWS[base][0], case.parameters["controller"],
                                 sensor["T_s"], case.config.step, sensor["counts_per_rev"], sensor["r"], sensor["b"],
                                 tuple(plant[k] for k in ("x0", "y0", "theta0", "v_L0", "v_R0")))
        found = longest_hold(per, every, case.config.step)
        found["reversals"] = [{"t_s": t, "side": side} for t, side, _ in reversals]
        out.setdefault(label, {})[point.coords["path"]] = found
    return {"longest_holds": out} if out else {}


#: The half-width (s) of the window about a path's peak wheel demand over which odometry_voltage's model runs.
VOLTAGE_WINDOW = 1.5
#: The span (s) at the lap's start over which odometry_voltage.start_offset and the start's peak are computed.
START_SPAN = 1.0


def _odometry_voltage_facts(plan_, gains, settle):
    """What :mod:`rover_cosim.mechanisms.odometry_voltage` predicts for the runs of :data:`ODOMETRY_MOTORS`:
    ``{"odometry_voltage": {label: {path: {"peak_V", "limited", "peak_A", "no_counts_peak_V", "sawtooth_top_V",
    "start_offset_V", "start_top_V"}}}}``, the open-loop model over :data:`VOLTAGE_WINDOW` s either side of the
    path's peak wheel demand, from the case's own parameters; {} when the scenario is not planned.  ``gains`` and
    ``settle`` are :func:`mechanism_facts`'s (unused: the cases carry their gains)."""
    from rover_models import dynamics

    from .mechanisms import odometry_voltage as ov
    from .mechanisms.held_pose import held_pose_ramp
    from .rover5 import phase_margin

    out = {}
    for point in _cases_of(plan_, ODOMETRY_MOTORS):
        case, path, label = point.case, point.coords["path"], point.coords["controller"]
        base = next((c for c in MECHANISM_LAWS if Path(case.config.controller).stem == c), None)
        if base is None:
            continue
        law, names = MECHANISM_LAWS[base]
        params = case.parameters["controller"]
        plant = case.parameters["plant"]
        p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
        sensor = case.parameters.get("sensor", {})
        T_s, h = sensor["T_s"], case.config.step
        count_m = sensor["r"] * 2.0 * math.pi / sensor["counts_per_rev"]
        b = params.get("b", plant["b"])
        g = {n: params[n] for n in names}
        integral = {**g, "v_des": params.get("v_des", 0.01)} if law == "integral" else None
        trajectory = case.trajectory
        demand = max((trajectory.wheel_demand(trajectory.period * i / 2000, b), trajectory.period * i / 2000)
                     for i in range(2000))
        t0 = max(0.0, demand[1] - VOLTAGE_WINDOW)
        args = (p, law, g, trajectory, case.time_scale, b, T_s, h, count_m)
        full = ov.voltage_prediction(*args, t0=t0, t1=t0 + 2 * VOLTAGE_WINDOW, integral_params=integral)
        bare = ov.voltage_prediction(*args, t0=t0, t1=t0 + 2 * VOLTAGE_WINDOW, counts=False, integral_params=integral)
        v_r, omega_r = trajectory.body_velocity(demand[1])
        outer = 0 if omega_r < 0 else 1
        slope = held_pose_ramp(law, g, v_r, omega_r, b)[outer] if law != "integral" else None
        entry = out.setdefault(label, {})[path] = {
            **full, "no_counts_peak_V": bare["peak_V"], "demand_m_s": demand[0], "demand_t_s": demand[1],
            "window_s": 2 * VOLTAGE_WINDOW, "start_offset_V": None, "start_top_V": None, "phase_margin_deg": None,
            "start_peak_V": None, "start_peak_A": None, "start_limited_steps": None,
            "sawtooth_top_V": ov.sawtooth_top(p, demand[0], slope, T_s, h) if slope is not None else None}
        if law == "integral":
            # its commands are integrator states (V4 does not apply): its steering loop's margin with the hold in it
            entry["phase_margin_deg"] = math.degrees(phase_margin(p, g["omega_n"], g["zeta"], True, T_s / 2.0)[1])
        else:
            # the lap's start (V4): the steady model over the first START_SPAN s, plus K_p times the start's excess
            offset = ov.start_offset(*args[1:], span=START_SPAN)
            first = ov.voltage_prediction(*args, t0=0.0, t1=START_SPAN)
            entry.update(start_offset_V=p["K_p"] * offset, start_top_V=first["peak_V"] + p["K_p"] * offset)
            run = ov.start_run(*args, span=START_SPAN)
            entry.update(start_peak_V=run["peak_V"], start_peak_A=run["peak_A"], start_limited_steps=run["limited_steps"])
    return {"odometry_voltage": out} if out else {}


#: The runs of :data:`ODOMETRY_MOTORS` whose peak currents rover_cosim.mechanisms.odometry_currents predicts.
CURRENT_LOOP_LABELS = ("PIDController" + RETUNED, "SlidingModeController" + RETUNED)
#: The lap's start (s) for odometry_currents: the steps up to it are the start's, the rest the lap's after it.
CURRENT_START_S = 0.5
#: The odometry's counts this many times finer in odometry_currents' loop without the counts' steps.
CURRENT_FINE_COUNTS = 100


def _odometry_currents_facts(plan_, gains, settle):
    """What :mod:`rover_cosim.mechanisms.odometry_currents` predicts for the runs of :data:`ODOMETRY_MOTORS` of
    :data:`CURRENT_LOOP_LABELS`: ``{"odometry_currents": {"start_s", "fine_counts", "by": {label: {path: {"loop":
    loop_currents (the lap's peak current, its step, the voltage, track speed and path's speed there; "spans": the
    start's and the rest's peaks), "fine": the same with counts CURRENT_FINE_COUNTS times finer, "lead_start_A": the
    start's peak with the odometry started M1's lag L behind the robot, "lead_m": L, "reversals_s": the path's
    track reversals}}}}}``, each from the case's own parameters; {} without the scenario.  ``gains`` and ``settle``
    are :func:`mechanism_facts`'s (unused: the cases carry their gains)."""
    from rover_models import dynamics

    from .mechanisms.odometry_currents import loop_currents
    from .mechanisms.odometry_motors import odometry_lag
    from .rover5 import track_reversals

    by = {}
    for point in _cases_of(plan_, ODOMETRY_MOTORS):
        case, label, path = point.case, point.coords["controller"], point.coords["path"]
        base = next((c for c in MECHANISM_LAWS if Path(case.config.controller).stem == c), None)
        if base is None or label not in CURRENT_LOOP_LABELS:
            continue
        plant, sensor = case.parameters["plant"], case.parameters.get("sensor", {})
        p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
        start = tuple(plant[k] for k in ("x0", "y0", "theta0", "v_L0", "v_R0"))
        spans = ((0.0, CURRENT_START_S), (CURRENT_START_S, case.stop_time))
        loop = (p, case.trajectory, MECHANISM_LAWS[base][0], case.parameters["controller"], sensor["T_s"],
                case.config.step)
        odo = (sensor["counts_per_rev"], sensor["r"], sensor["b"], start)
        count_m = sensor["r"] * 2.0 * math.pi / sensor["counts_per_rev"]
        lead = odometry_lag(case.trajectory.body_velocity(0.0)[0], sensor["T_s"], case.config.step, count_m)
        fine = (CURRENT_FINE_COUNTS * sensor["counts_per_rev"],) + odo[1:]
        by.setdefault(label, {})[path] = {
            "loop": loop_currents(*loop, *odo, case.stop_time, spans),
            "fine": loop_currents(*loop, *fine, case.stop_time, spans),
            "lead_m": lead,
            "lead_start_A": loop_currents(*loop, *odo, CURRENT_START_S, seen_lead=lead)["peak_A"],
            "reversals_s": [t for t, _, _ in track_reversals(case.trajectory, plant["b"])]}
    return {"odometry_currents": {"start_s": CURRENT_START_S, "fine_counts": CURRENT_FINE_COUNTS, "by": by}} \
        if by else {}


def _odometry_count_noise_facts(plan_, gains, settle):
    """The integral controller's closed steering loop against the counts' steps (eqs. V5, V6 of
    :mod:`rover_cosim.mechanisms.odometry_voltage`) for the runs of :data:`ODOMETRY_MOTORS`:
    ``{"odometry_count_noise": {label: {path: {"sigma_D_m_s", "sigma_u_V", "resonance_rad_s", "limited", "peak_V"}}}}``
    from the case's own parameters; {} when the scenario is not planned.  ``gains`` and ``settle`` are
    :func:`mechanism_facts`'s (unused: the cases carry their gains)."""
    from rover_models import dynamics

    from .mechanisms import odometry_voltage as ov

    out = {}
    for point in _cases_of(plan_, ODOMETRY_MOTORS):
        case, path, label = point.case, point.coords["path"], point.coords["controller"]
        base = next((c for c in MECHANISM_LAWS if Path(case.config.controller).stem == c), None)
        if base is None or MECHANISM_LAWS[base][0] != "integral":
            continue
        params, plant = case.parameters["controller"], case.parameters["plant"]
        p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
        sensor = case.parameters.get("sensor", {})
        count_m = sensor["r"] * 2.0 * math.pi / sensor["counts_per_rev"]
        b = params.get("b", plant["b"])
        sigma_D, sigma_u, resonance = ov.count_noise_voltage(p, params["omega_n"], params["zeta"], sensor["T_s"], b,
                                                             count_m)
        need = ov.lap_demand(case.trajectory, b)
        out.setdefault(label, {})[path] = {
            "sigma_D_m_s": sigma_D, "sigma_u_V": sigma_u, "resonance_rad_s": resonance,
            "limited": ov.normal_share(p, need, sigma_u),
            "peak_V": ov.normal_peak(p, need, sigma_u, case.stop_time / case.config.step)}
    return {"odometry_count_noise": out} if out else {}


def _odometry_count_loop_facts(plan_, gains, settle):
    """The integral controller's linearised steering loop with the counts as the odometry counts them (eqs. V7, V8 of
    :mod:`rover_cosim.mechanisms.odometry_voltage`) for the runs of :data:`ODOMETRY_MOTORS`, over each run's steps:
    ``{"odometry_count_loop": {label: {path: {"counts": count_loop_prediction, "fresh": the same with fresh
    fractions}}}}`` from the case's own parameters; {} when the scenario is not planned.  ``gains`` and ``settle``
    are :func:`mechanism_facts`'s (unused: the cases carry their gains)."""
    from rover_models import dynamics

    from .mechanisms import odometry_voltage as ov

    out = {}
    for point in _cases_of(plan_, ODOMETRY_MOTORS):
        case, path, label = point.case, point.coords["path"], point.coords["controller"]
        base = next((c for c in MECHANISM_LAWS if Path(case.config.controller).stem == c), None)
        if base is None or MECHANISM_LAWS[base][0] != "integral":
            continue
        params, plant = case.parameters["controller"], case.parameters["plant"]
        p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
        sensor = case.parameters.get("sensor", {})
        count_m = sensor["r"] * 2.0 * math.pi / sensor["counts_per_rev"]
        b = params.get("b", plant["b"])
        args = (p, params["omega_n"], params["zeta"], sensor["T_s"], b, count_m, case.trajectory, case.config.step,
                case.stop_time)
        out.setdefault(label, {})[path] = {"counts": ov.count_loop_prediction(*args),
                                           "fresh": ov.count_loop_prediction(*args, counts="fresh")}
    return {"odometry_count_loop": out} if out else {}


def _motor_speedup_facts(plan_, gains, settle):
    """{"motor_speedup": {controller: {path: rover_cosim.mechanisms.motors.motor_speedup}}}: on the motors (the
    scenario dynamic), what the holds as a disturbance predict for each retuned variant against the published
    gains, on the paths where a track reverses; {} without the scenario or a retuned variant."""
    from rover_models import dynamics, odometry

    from .mechanisms.motors import hold_pulses, motor_speedup
    from .rover5 import poles

    out = {}
    points = _cases_of(plan_, "dynamic")
    for point in points:
        label = point.coords["controller"]
        base = label[:-len(RETUNED)] if label.endswith(RETUNED) else None
        if base not in gains:
            continue
        law, names = MECHANISM_LAWS[base]
        case = point.case
        plant = case.parameters["plant"]
        p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
        if p["chi"] != 1.0 or not hold_pulses(case.trajectory, p):
            continue
        retuned = {**gains[base], **{n: case.parameters["controller"][n] for n in names}}
        alpha = None
        if law != "integral":
            alpha = max(abs(z) for z in poles(base, retuned)) / max(abs(z) for z in poles(base, gains[base]))
        found = motor_speedup(case.trajectory, case.time_scale, law, gains[base], retuned, p, settle, alpha)
        if found is not None:
            if law == "integral":
                found.update(omega_n_published=gains[base]["omega_n"], omega_n_retuned=retuned["omega_n"],
                             k_p=retuned["k_p"])
            out.setdefault(base, {})[point.coords["path"]] = found
    found = {"motor_speedup": out} if out else {}
    # the odometry's sample-and-hold in the steering loop (rover_cosim.rover5, eq. R3): the largest omega_n for the
    # margin, and the heading overshoot there, from the plant and the sample period of the runs with both
    sampled = next((q for q in _cases_of(plan_, "dynamic-odometry") if q.coords["controller"] == "IntegralController"),
                   None)
    if sampled is not None:
        from .rover5 import heading_overshoot, max_omega_n_sampled, sample_hold_delay

        plant = sampled.case.parameters["plant"]
        p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
        T_s = sampled.case.parameters.get("sensor", {}).get("T_s", odometry.SAMPLE_PERIOD)
        omega = max_omega_n_sampled(p, T_s)
        found["odometry_steering"] = {"T_s": T_s, "delay_s": sample_hold_delay(T_s), "omega_n_rad_s": omega,
                                      "heading_overshoot": heading_overshoot(p, omega, delay=sample_hold_delay(T_s))}
    return found


def _retune_holds_facts(plan_, gains, settle):
    """{"retune_holds": {controller label: {path: rover_cosim.mechanisms.retune_holds.hold_lap}}}: on the motors (the
    scenario dynamic, no slip), every controller the laws model, published and retuned, with the case's own gains,
    on the paths where a track reverses: the loop with the tracks' stick-slip (H1, H2), its settled RMS error, its
    holds and its longest hold (about 1.5 s of CPU a lap); {} without the scenario."""
    from rover_models import dynamics

    from .mechanisms.retune_holds import hold_lap
    from .rover5 import track_reversals

    out = {}
    for point in _cases_of(plan_, "dynamic"):
        label = point.coords["controller"]
        base = label[:-len(RETUNED)] if label.endswith(RETUNED) else label
        if base not in gains:
            continue
        law, names = MECHANISM_LAWS[base]
        case = point.case
        plant = case.parameters["plant"]
        p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
        if p["chi"] != 1.0 or not track_reversals(case.trajectory, p["b"]):
            continue
        params = case.parameters["controller"]
        own = {**gains[base], **{n: params[n] for n in names if n in params}}
        found = hold_lap(case.trajectory, case.time_scale, law, own, p, settle, case.config.step, case.stop_time)
        found["hold_list"] = [list(h) for h in found["hold_list"]]
        out.setdefault(label, {})[point.coords["path"]] = found
    return {"retune_holds": out} if out else {}


def _hold_effort_facts(plan_, gains, settle):
    """{"hold_efforts": {controller label: {path: ...}}}: on the motors (the scenario dynamic, no slip), for every
    controller the laws model, published and retuned, with the case's own gains, on the first path where a track
    reverses (the continuous loop gives its reflection alike): the effort (E2) of the tracks' speeds at the steps in
    the loop with their stick-slip (``rover_cosim.mechanisms.hold_efforts.lap_effort``'s ``effort_m2_s3``, about
    2 to 4 s of CPU a lap; its loop without the friction is left to tests/test_mechanisms_hold_efforts.py) and the
    path's own (E1, ``path_m2_s3``); {} without the scenario."""
    from rover_models import dynamics

    from .mechanisms.efforts import path_effort
    from .mechanisms.hold_efforts import lap_effort
    from .rover5 import track_reversals

    out = {}
    first = None
    for point in _cases_of(plan_, "dynamic"):
        label = point.coords["controller"]
        base = label[:-len(RETUNED)] if label.endswith(RETUNED) else label
        if base not in gains:
            continue
        law, names = MECHANISM_LAWS[base]
        case, path = point.case, point.coords["path"]
        plant = case.parameters["plant"]
        p = {k: plant.get(k, v) for k, v in dynamics.DEFAULTS.items()}
        if p["chi"] != 1.0 or not track_reversals(case.trajectory, p["b"]) or (first or path) != path:
            continue
        first = path
        params = case.parameters["controller"]
        own = {**gains[base], **{n: params[n] for n in names if n in params}}
        found = lap_effort(case.trajectory, case.time_scale, law, own, p, settle, case.config.step, case.stop_time)
        found["path_m2_s3"] = path_effort(case.trajectory, case.time_scale, p["b"], 0.0, case.stop_time)
        out.setdefault(label, {})[path] = found
    return {"hold_efforts": out} if out else {}


#: The path's own wheel is "within the jitter" of v_max when within this many of its standard deviations (the clip
#: then acts on more than 2 % of the steps).
NEAR_LIMIT_SIGMAS = 2.0


def _noise_laws_facts(plan_, gains, settle):
    """The pose noise through Kanayama's, the PID's and the sliding mode's loops, per case of the noise scenario:
    ``rover_cosim.mechanisms.noise_laws.noise_prediction`` (the linearised loop's covariance and the mean the
    clip at v_max leaves), with the margin by which the path's outer wheel stays below v_max."""
    from .mechanisms.noise_laws import noise_prediction

    laws = {}
    for point in _cases_of(plan_, "noise"):
        controller = point.coords["controller"]
        law = MECHANISM_LAWS.get(controller, (None,))[0]
        if controller not in gains or law not in ("kanayama", "pid", "sliding_mode"):
            continue
        case = point.case
        sensor, plant = case.parameters.get("sensor", {}), case.parameters["plant"]
        v_max = min(plant["v_max"], case.parameters["controller"].get("v_max", plant["v_max"]))
        found = noise_prediction(case.trajectory, case.time_scale, law, gains[controller],
                                 math.hypot(sensor.get("sigma_x", 0.0), sensor.get("sigma_y", 0.0)) / math.sqrt(2.0),
                                 sensor.get("sigma_theta", 0.0), case.config.step, plant["b"], v_max, settle,
                                 case.stop_time)
        if found is not None:
            found["near_limit_sigmas"] = NEAR_LIMIT_SIGMAS
            found["margin_m_s"] = v_max - _peak_demand_rates(case.trajectory, plant["b"])[2]
            found["near_limit_fraction"] = _near_limit_fraction(case.trajectory, plant["b"], v_max,
                                                                NEAR_LIMIT_SIGMAS * found["jitter_m_s"])
            laws.setdefault(controller, {})[point.coords["path"]] = found
    return {"noise_laws": laws} if laws else {}


def _efforts_facts(plan_, gains, settle):
    """The wheel effort predicted per case of scenarios offset and noise (rover_cosim.mechanisms.efforts): offset, the
    clipping laws' clipped continuous start over the settling window and the integral controller's pivot release;
    noise, each clipping law's increments with the clip and without, the integral controller's with its states
    free."""
    from .mechanisms import efforts as ef
    from .mechanisms.bias_start import step_effort, step_swing

    found = {}
    for point in _cases_of(plan_, "offset") + _cases_of(plan_, "noise"):
        controller, case, scenario = point.coords["controller"], point.case, point.coords["scenario"]
        if controller not in gains:
            continue
        law, g = MECHANISM_LAWS[controller][0], gains[controller]
        params, plant = case.parameters["controller"], case.parameters["plant"]
        b = params.get("b", plant["b"])
        v_max = min(plant["v_max"], params.get("v_max", plant["v_max"]))
        h = case.config.step
        if scenario == "offset":
            if case.config.offset is None:
                continue
            offset_y, offset_theta = case.config.offset
            if law == "integral":
                release = ef.pivot_release(case.trajectory, case.time_scale, offset_y, offset_theta, g["omega_n"],
                                           g["zeta"], g["k_p"], g["b"], v_max, h)
                total, steering, speed = ef.pivot_release_effort(release, g["omega_n"], g["zeta"], g["tau"], g["b"], h)
                step = (g["omega_n"], g["zeta"], h, g["b"], release["start_delta_rad"], release["start_turn_rad_s"])
                entry = {**release, "effort_m2_s3": total, "steering_m2_s3": steering, "speed_m2_s3": speed,
                         "free_effort_m2_s3": step_effort(*step), "free_swing_m_s": step_swing(*step)}
            else:
                entry = ef.clipped_start_effort(case.trajectory, case.time_scale, law, g, b, v_max, offset_y,
                                                offset_theta, h, min(settle, case.stop_time), case.stop_time)
        else:
            sensor = case.parameters.get("sensor", {})
            sigma_xy = math.hypot(sensor.get("sigma_x", 0.0), sensor.get("sigma_y", 0.0)) / math.sqrt(2.0)
            sigma_theta = sensor.get("sigma_theta", 0.0)
            if law == "integral":
                entry = {"unclipped_m2_s3": ef.integral_noise_effort(case.trajectory, case.time_scale, g["omega_n"],
                                                                     g["zeta"], g["k_p"], g["b"], sigma_xy,
                                                                     sigma_theta, h, case.stop_time)}
            else:
                entry = ef.noise_effort(case.trajectory, case.time_scale, law, g, sigma_xy, sigma_theta, h, b, v_max,
                                        case.stop_time)
        found.setdefault(scenario, {}).setdefault(controller, {})[point.coords["path"]] = entry
    return {"efforts": found} if found else {}


def _noise_paths_facts(plan_, gains, settle):
    """The noise scenario's paths that are another's reflection in y = x, whether its noise's law is symmetric under
    that reflection (``rover_cosim.mechanisms.noise_paths``), and the sliding mode's loop with its surfaces' integrals
    removed on the circle (path I), with the wheel limit and without."""
    from .mechanisms.noise_paths import reflection_deviation, reflection_symmetric_noise, without_surface_integrals

    points = {p.coords["path"]: p for p in _cases_of(plan_, "noise")}
    if not points:
        return {}
    cases = {path: p.case for path, p in points.items()}
    pairs = [{"paths": [a, b], "deviation_m": reflection_deviation(cases[a].trajectory, cases[b].trajectory)}
             for i, a in enumerate(cases) for b in list(cases)[i + 1:]]
    sensors = [p.case.parameters.get("sensor", {}) for p in _cases_of(plan_, "noise")]
    out = {"reflected": [q for q in pairs if q["deviation_m"] < REFLECTION_M],
           "symmetric_noise": all(reflection_symmetric_noise(s) for s in sensors), "tolerance_m": REFLECTION_M}
    sliding = gains.get("SlidingModeController")
    circle = next((p for p in _cases_of(plan_, "noise") if p.coords["controller"] == "SlidingModeController"
                   and _is_circle(p.case.trajectory)), None)
    if sliding is not None and circle is not None:
        case = circle.case
        sensor, plant = case.parameters.get("sensor", {}), case.parameters["plant"]
        v_max = min(plant["v_max"], case.parameters["controller"].get("v_max", plant["v_max"]))
        found = without_surface_integrals(case.trajectory, case.time_scale, sliding,
                                          math.hypot(sensor.get("sigma_x", 0.0), sensor.get("sigma_y", 0.0))
                                          / math.sqrt(2.0), sensor.get("sigma_theta", 0.0), case.config.step,
                                          plant["b"], v_max, settle, case.stop_time)
        if found is not None:
            out["sliding_without_integrals"] = {"path": circle.coords["path"], **found}
    return {"noise_paths": out}


def _noise_drift_facts(plan_, gains, settle):
    """The integral controller under the noise scenario's pose noise: the mean-field model of its clamped wheel
    states (``rover_cosim.mechanisms.noise_drift``) on each path, reduced as the monitor reduces a run, and on the
    circle with half the noise over NOISE_DRIFT_HALF_S (the cause made smaller). A path that is an earlier one
    reflected in y = x, under a noise whose law is symmetric under it, takes that path's prediction."""
    from .mechanisms.noise_drift import CHAINS, drift_run, drift_summary
    from .mechanisms.noise_paths import reflection_deviation, reflection_symmetric_noise
    from .results import SATURATION_TOL

    integral = gains.get("IntegralController")
    points = [p for p in _cases_of(plan_, "noise") if p.coords["controller"] == "IntegralController"]
    if integral is None or not points:
        return {}

    def model(case, scale, stop_time):
        sensor, plant = case.parameters.get("sensor", {}), case.parameters["plant"]
        v_max = min(plant["v_max"], case.parameters["controller"].get("v_max", plant["v_max"]))
        sigma_xy = math.hypot(sensor.get("sigma_x", 0.0), sensor.get("sigma_y", 0.0)) / math.sqrt(2.0)
        run = drift_run(case.trajectory, stop_time, integral["omega_n"], integral["zeta"], integral["tau"],
                        integral["k_p"], integral["b"], v_max, case.config.step, scale * sigma_xy,
                        scale * sensor.get("sigma_theta", 0.0), saturation_tol=SATURATION_TOL)
        return drift_summary(run, settle)

    paths, done = {}, []
    for point in points:
        case = point.case
        twin = next((q for q in done if reflection_symmetric_noise(case.parameters.get("sensor", {}))
                     and reflection_deviation(q.case.trajectory, case.trajectory) < REFLECTION_M), None)
        if twin is not None:
            first = paths[twin.coords["path"]]     # reflected: the wheels swap and the turns reverse
            paths[point.coords["path"]] = {**first, "settled_mean_v_L_m_s": first["settled_mean_v_R_m_s"],
                                           "settled_mean_v_R_m_s": first["settled_mean_v_L_m_s"],
                                           "turned_rad": -first["turned_rad"], "reflection_of": twin.coords["path"]}
            continue
        paths[point.coords["path"]] = model(case, 1.0, case.stop_time)
        done.append(point)
    out = {"paths": paths, "chains": CHAINS}
    circle = next((p for p in points if _is_circle(p.case.trajectory)), None)
    if circle is not None and circle.case.stop_time >= NOISE_DRIFT_HALF_S > settle:
        out["half_noise"] = {"path": circle.coords["path"], "scale": 0.5, "stop_time_s": NOISE_DRIFT_HALF_S,
                             **model(circle.case, 0.5, NOISE_DRIFT_HALF_S)}
    return {"noise_drift": out}


#: The model's run with half the noise (on the circle) lasts this long, s: long enough to settle.
NOISE_DRIFT_HALF_S = 30.0


#: Two paths are one reflected in y = x when their references, positions and velocities, are this close, m.
REFLECTION_M = 1e-9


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


# -- ranking -----------------------------------------------------------------------------------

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
    metric = scenario_entry(results, scenario)["rank_by"]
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


def short_name(controller):
    """How the sentences and the legends name a controller: "Integral", "PID (retuned)"; an FMU by its label."""
    if controller.endswith(RETUNED):
        return short_name(controller[:-len(RETUNED)]) + RETUNED
    return SHORT_NAMES.get(controller, controller)


def scenario_entry(results, name):
    """The scenario ``name`` of ``results`` (its dict in results.json)."""
    return next(s for s in results["scenarios"] if s["name"] == name)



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

    s = scenario_entry(results, scenario)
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
                    failed.append(short_name(controller))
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
        fig.legend(handles, [short_name(c) for c in shown_here], loc="upper center", ncol=min(len(handles), 4),
                   bbox_to_anchor=(0.5, 1 - (0.2 * len(title) + 0.08) / height), frameon=False, fontsize=8)
        fig.subplots_adjust(top=1 - (header + 0.25) / height, bottom=0.5 / height, left=0.1, right=0.98,
                            hspace=0.5)
        out = Path(out)
        plots._save(fig, out, fmt, dpi, root=root)
        plt.close(fig)
    return out


# -- the Markdown -----------------------------------------------------------------------------------


def render_markdown(results):
    """BENCHMARK.md from the results dict alone: :func:`rover_cosim.benchmark_report.render_markdown`."""
    from .benchmark_report import render_markdown as render

    return render(results)


# -- the Rover 5 scenarios: motors, encoders, slip (issue 18) -------------------------------------------


def _style(results, controller, i):
    """(colour, line style) of a controller's trace: a retuned variant dashed, in its controller's colour."""
    base = results.get("retuned", {}).get(controller, {}).get("controller")
    if base is not None:
        j = results["controllers"].index(base) if base in results["controllers"] else i
        return COLORS.get(base, EXTRA_COLORS[j % len(EXTRA_COLORS)]), (0, (4, 2))
    return COLORS.get(controller, EXTRA_COLORS[i % len(EXTRA_COLORS)]), "-"
