"""The reproduction report: every case of the paper, run, measured, drawn and written up.

Each path I, II, III runs in three configurations:

- **a, as printed**: s = 1, guidance paper (eq. 25, v_des = 0.01 m/s), corrected law, Table 1;
- **b, as printed with the literal law**: as a, with the printed zeta omega_n (z4 + z5);
- **c, tracking**: guidance tracking at the automatic time scale, one period.

:func:`run_report` runs them, draws the figures (the paper's Figs. 4-24 for a
and c, an overview page for every case) and writes ``results.json`` (every
measured number) and ``REPRODUCTION.md``.  The cases, their continuous
references and figures run on the sweep's worker processes (one per core), with
the same files, byte for byte, as one after another.  The Markdown is rendered from
``results.json`` alone (:func:`render_markdown`), so every number in it comes
from a run; the tests re-render it and re-run cases to check the committed copy.
"""
import json
import math
import os
import signal
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rover_models import control_law
from rover_models.trajectories import PATHS, Trajectory

from . import __version__
from . import plots
from .options import BENCHMARK_OUT, REPORT_OUT
from .outputs import make_folders
from .reference import simulate_reference
from .scenario import RunConfig, prepare, run_case

DEFAULT_OUT = REPORT_OUT
REPORT_NAME = "REPRODUCTION.md"
RESULTS_NAME = "results.json"
TEMPLATE_NAME = "REPRODUCTION.md.j2"
#: The paper's headline: errors "of order 10^-6 or 10^-5".  On a log scale "order
#: 1e-5" ends half a decade up, so the claim holds when max |z1|, |z2| < 10^-4.5 m.
CLAIM_ERROR_BOUND = 10.0 ** -4.5
#: The benchmark's results, whose Rover 5 runs the section "On a real Rover 5" quotes (``rover-cosim benchmark``
#: writes them; relative to the working directory, as the output folders are).
BENCHMARK_RESULTS = BENCHMARK_OUT / "results.json"


@dataclass(frozen=True)
class Configuration:
    key: str
    title: str
    guidance: str
    time_scale: object
    sets: dict = field(default_factory=dict)
    figures: bool = True           # the paper's seven figures per path (else the overview only)
    reference_figure: bool = False  # co-simulation against the continuous-time loop

    @property
    def folder(self):
        return f"{self.key}-{self.title.replace(',', '').replace(' ', '-')}"

    def command(self, path):
        """The ``rover-cosim run`` command that runs this case on its own."""
        parts = ["rover-cosim run", f"--path {path}", f"--guidance {self.guidance}", f"--time-scale {self.time_scale}"]
        parts += [f"--set {k}={v:g}" for k, v in self.sets.items()]
        return " ".join(parts)


#: What each configuration means is said in templates/REPRODUCTION.md.j2.
CONFIGURATIONS = (
    Configuration("a", "as printed", "paper", 1),
    Configuration("b", "literal law", "paper", 1, {"controller.law": 1.0}, figures=False),
    Configuration("c", "tracking", "tracking", "auto", reference_figure=True),
)
CONFIG_BY_KEY = {c.key: c for c in CONFIGURATIONS}


# -- measuring -------------------------------------------------------------------------------------

def prepare_one(path, config, step=0.001, fmus=None, log=None):
    """The prepared case (scenario.Case) of ``path`` in ``config``.

    ``fmus`` = {"plant": path, "controller": path} uses those FMUs instead of
    build/fmus/ (built there if missing or stale).
    """
    fmus = fmus or {}
    return prepare(RunConfig(path=path, guidance=config.guidance, time_scale=config.time_scale,
                             step=step, sets=dict(config.sets), plant=fmus.get("plant"),
                             controller=fmus.get("controller")), log=log)


def run_one(path, config, step=0.001, fmus=None, log=None):
    """Run one case; return (plots.Run, row dict of its measured numbers)."""
    return measure(prepare_one(path, config, step, fmus, log), config)


def measure(case, config, cache=None, stop=None):
    """Run a prepared case of ``config`` and its continuous reference; return (plots.Run, row dict).

    ``cache`` and ``stop`` go to :func:`~rover_cosim.scenario.run_case`.
    """
    path, step = case.config.path, case.config.step
    result, metrics, meta = run_case(case, cache=cache, stop=stop)
    ref = simulate_reference(case.trajectory, case.parameters["plant"], case.parameters["controller"],
                             result["time"])
    ref_distance = float(np.max(np.hypot(result["x"] - ref["x"], result["y"] - ref["y"])))
    ref_error = float(np.max(np.hypot(ref["x"] - result["x_d"], ref["y"] - result["y_d"])))
    m = metrics.as_dict()
    stride = max(1, round(case.output_interval / step))
    row = {
        "path": path,
        "configuration": config.key,
        "command": config.command(path),
        "time_scale": case.time_scale,
        "auto_time_scale": case.auto_time_scale,
        "stop_time": case.stop_time,
        "step": step,
        "peak_wheel_demand_m_s": case.peak_wheel_demand,
        "law": int(case.parameters["controller"]["law"]),
        "guidance": config.guidance,
        "max_abs_z1_m": m["max_abs_z1_m"],
        "max_abs_z2_m": m["max_abs_z2_m"],
        "max_error_m": m["max_error_m"],
        "rms_error_m": m["rms_error_m"],
        "max_wheel_speed_m_s": m["max_wheel_speed_m_s"],
        "v_max_m_s": m["v_max_m_s"],
        "saturated_fraction": m["saturated_fraction"],
        "samples": m["samples"],
        "max_distance_to_reference_m": ref_distance,
        "reference_max_error_m": ref_error,
        "robot_travel_m": _travel(result["x"], result["y"]),
        "target_travel_m": _travel(result["x_d"], result["y_d"]),
        "row_stride": stride,
        "wheel_speed_spread_m_s": _spread(result["v_L"], result["v_R"]),
        # how the error figures draw z1 and z2: "positive"/"negative" (one side of the axis) or "both"
        "error_axis_sides": {z: plots._error_limits(result[z], m[f"max_abs_{z}_m"])[2] or "both"
                             for z in ("z1", "z2")},
    }
    if stride == 1:   # quantities that need every step
        row["heading_reversals"] = heading_reversals(result["time"], result["theta"], result["theta_des"],
                                                     result["omega"])
        row["gap_sign_changes_s"] = [float(result["time"][j])
                                     for j, _ in gap_sign_changes(result["theta"], result["theta_des"])]
        row["spin_fraction"] = spin_fraction(result["v_L"], result["v_R"], m["v_max_m_s"])
        row["saturation_is_spinning"] = saturation_is_spinning(result["v_L"], result["v_R"], m["v_max_m_s"])
    row["claim_holds"] = claim_holds(row)
    # The plots need only what a sidecar carries; leave out machine-specific paths.
    meta = {k: v for k, v in meta.items() if k != "fmus"}
    run = plots.Run.from_result(result, meta)
    run.reference = ref
    return run, row


def _travel(x, y):
    """Length of a recorded path, m (sum of the chords between samples)."""
    return float(np.sum(np.hypot(np.diff(x), np.diff(y))))


def _spread(*columns):
    """Largest max - min over the recorded rows of the given columns."""
    return float(max(np.ptp(c) for c in columns))


def gap_sign_changes(theta, theta_des):
    """Rows at which wrap(theta_des - theta) has just changed sign: [(row, |gap| on the row before)]."""
    gap = [control_law.wrap(float(a)) for a in np.asarray(theta_des) - np.asarray(theta)]
    return [(j + 1, abs(gap[j])) for j in range(len(gap) - 1)
            if gap[j] != 0 and gap[j + 1] != 0 and (gap[j] > 0) != (gap[j + 1] > 0)]


def heading_reversals(t, theta, theta_des, omega):
    """Where the turn of the robot reverses, each with the sign change of wrap(theta_des - theta) before it.

    The law steers by wrap(theta_des - theta), the short way round, so with the
    wheels at their limits the turn reverses when that changes sign: where theta_des
    sweeps through theta (the gap passes 0) or where the gap passes +/- pi.  Needs
    rows at every step.  A reversal is a row k with omega_k and omega_k+1 non-zero
    and of opposite sign (theta has an extremum at t_k); it is paired with the
    last sign change of the gap at or before row k + 1.

    Returns a list of dicts: ``time_s`` (t_k), ``gap_sign_change_s`` (first row
    with the new sign of the gap, or None), ``through`` ("0" or "pi": |gap| before
    the change below or above pi/2, or None), ``lag_s``.
    """
    changes = gap_sign_changes(theta, theta_des)
    events = []
    for k in range(len(omega) - 1):
        if omega[k] != 0 and omega[k + 1] != 0 and (omega[k] > 0) != (omega[k + 1] > 0):
            before = [c for c in changes if c[0] <= k + 1]
            j, size = before[-1] if before else (None, None)
            events.append({
                "time_s": float(t[k]),
                "gap_sign_change_s": None if j is None else float(t[j]),
                "through": None if j is None else ("0" if size < math.pi / 2 else "pi"),
                "lag_s": None if j is None else float(t[k] - t[j]),
            })
    return events


def _wheels_at_limits(v_L, v_R, v_max):
    """(saturated, spinning) per row: a wheel at its limit; both, in opposite directions."""
    from .results import SATURATION_TOL

    limit = v_max * (1.0 - SATURATION_TOL)
    v_L, v_R = np.asarray(v_L), np.asarray(v_R)
    left, right = np.abs(v_L) >= limit, np.abs(v_R) >= limit
    return left | right, left & right & (v_L * v_R < 0)


def spin_fraction(v_L, v_R, v_max):
    """Share of the recorded rows with both wheels at their limits, in opposite directions (turning on the spot)."""
    _, spinning = _wheels_at_limits(v_L, v_R, v_max)
    return float(np.count_nonzero(spinning) / len(spinning))


def saturation_is_spinning(v_L, v_R, v_max):
    """Whether, after the first row, every row with a wheel at its limit has both at opposite limits."""
    saturated, spinning = _wheels_at_limits(v_L, v_R, v_max)
    return bool(np.array_equal(saturated[1:], spinning[1:]))


def claim_holds(row):
    """The headline claim: errors of order 1e-5 or below, wheels within their limits, never saturated."""
    return bool(max(row["max_abs_z1_m"], row["max_abs_z2_m"]) < CLAIM_ERROR_BOUND
                and row["max_wheel_speed_m_s"] <= row["v_max_m_s"] and row["saturated_fraction"] == 0.0)


def paper_facts(b, v_max, samples=200000):
    """Numbers behind the printed paper's errors, per path at s = 1 (see :func:`render_markdown`)."""
    return {name: path_facts(name, b, v_max, samples) for name in PATHS}


def path_facts(name, b, v_max, samples=200000):
    """:func:`paper_facts` of one path."""
    from rover_models.trajectories import auto_time_scale, peak_wheel_demand

    traj = Trajectory(name, 1.0)
    t = np.linspace(0.0, traj.period, samples, endpoint=False)
    x_d, y_d, xd, yd = (np.array(v) for v in zip(*(traj.evaluate(tk)[:4] for tk in t)))
    speed = np.hypot(xd, yd)
    # turn rate of the bearing atan2(y_d, x_d) that guidance paper steers by
    bearing_rate = np.abs(x_d * yd - y_d * xd) / (x_d ** 2 + y_d ** 2)
    # eq. (25) as printed, tan^-1(y_d / x_d): count its jumps over one period
    with np.errstate(divide="ignore", invalid="ignore"):
        printed = np.arctan(y_d / x_d)
    jumps = np.abs(np.diff(np.append(printed, printed[0])))
    peak, _ = peak_wheel_demand(name, b)
    return {
        "period_s": traj.period,
        "max_path_speed_m_s": float(speed.max()),
        "mean_path_speed_m_s": float(speed.mean()),
        "peak_wheel_demand_m_s": peak,
        "peak_wheel_demand_over_v_max": peak / v_max,
        "max_bearing_rate_rad_s": float(bearing_rate.max()),
        "robot_max_turn_rate_rad_s": 2 * v_max / b,
        "min_distance_from_origin_m": float(np.hypot(x_d, y_d).min()),
        "bearing_faster_than_robot_fraction": float(np.mean(bearing_rate > 2 * v_max / b)),
        "auto_time_scale": auto_time_scale(name, b, v_max),
        "x_d_zero_crossings_per_period": int(np.count_nonzero(np.diff(np.signbit(np.append(x_d, x_d[0]))))),
        "printed_atan_jumps_per_period": int(np.count_nonzero(jumps > 0.5 * math.pi)),
        "printed_atan_max_jump_rad": float(jumps.max()),
    }


def heading_step(law, omega_n=100.0, zeta=0.7, tau=0.1, b=0.277, theta_des=0.1, t_end=0.5):
    """theta(t) of the inner loops alone under a theta_des step, v_des = 0, no limits (eq. 14)."""
    from scipy.integrate import solve_ivp

    def rhs(t, s):
        theta, z4, z5 = s
        u1, u2 = control_law.inner_loops(z4, z5, theta, theta_des, 0.0, 0.0, 0.0, omega_n, zeta, tau, b, law)
        return [(z4 - z5) / b, u1, u2]

    t = np.linspace(0.0, t_end, 50001)
    sol = solve_ivp(rhs, (0.0, t_end), [0.0, 0.0, 0.0], t_eval=t, rtol=1e-12, atol=1e-14, method="DOP853")
    theta = sol.y[0]
    late = theta[t >= 0.8 * t_end]
    return {
        "theta_des_rad": theta_des,
        "overshoot": float(theta.max() / theta_des - 1.0),
        "peak_time_s": float(t[theta.argmax()]),
        "late_window_s": [0.8 * t_end, t_end],
        "late_min_rad": float(late.min()),
        "late_max_rad": float(late.max()),
    }


def law_facts(controller):
    omega_n, zeta, tau, b = (controller[k] for k in ("omega_n", "zeta", "tau", "b"))
    return {
        "omega_n": omega_n, "zeta": zeta, "tau": tau, "b": b,
        "expected_overshoot": math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)),
        "expected_peak_time_s": math.pi / (omega_n * math.sqrt(1 - zeta ** 2)),
        "corrected": heading_step(control_law.LAW_CORRECTED, omega_n, zeta, tau, b),
        "printed": heading_step(control_law.LAW_PRINTED, omega_n, zeta, tau, b),
    }


def load_benchmark(path=None):
    """The benchmark's Rover 5 runs for the section "On a real Rover 5" (:func:`rover_cosim.rover5.report_input`
    of its results.json), or None when ``path`` is None and :data:`BENCHMARK_RESULTS` does not exist (the
    section is left out then).

    Raises
    ------
    rover_cosim.errors.ConfigError
        When ``path`` is given and is missing or unreadable, is not a benchmark's results.json, or has no
        ``dynamic`` scenario (run ``rover-cosim benchmark`` with it).
    """
    from .errors import ConfigError
    from .rover5 import report_input

    if path is None and not BENCHMARK_RESULTS.is_file():
        return None
    file = Path(path if path is not None else BENCHMARK_RESULTS)
    try:
        bench = json.loads(file.read_text())
        data = report_input(bench)
    except FileNotFoundError:
        raise ConfigError(f"--benchmark {file}: no such file (`rover-cosim benchmark` writes it)") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"--benchmark {file}: not a benchmark's results.json ({type(exc).__name__}: {exc})") \
            from None
    if data is None:
        raise ConfigError(f"--benchmark {file}: has no `dynamic` scenario: must be written by `rover-cosim "
                          f"benchmark` with the Rover 5 scenarios")
    return data


def run_report(out_dir=DEFAULT_OUT, paths=tuple(PATHS), fmt="png", dpi=plots.DEFAULT_DPI, fmus=None, log=None,
               workers=None, benchmark=None):
    """Run every case, draw every figure, write results.json and REPRODUCTION.md; return the results dict.

    ``benchmark``: the benchmark's results.json whose Rover 5 runs the section "On a real Rover 5" quotes
    (:func:`load_benchmark`; default :data:`BENCHMARK_RESULTS`, left out when that is missing); read first,
    so that a bad file stops the report before anything runs.

    The cases (each with its continuous reference and its figures) and the
    paper's numbers are tasks on the sweep's local worker pool
    (:func:`rover_cosim.sweep.run_tasks`): ``workers`` processes, default every
    core; ``workers=1`` runs them one after another in this process.  Either
    way the files are the same, byte for byte: every task is a deterministic
    function of its arguments, this process writes every file (atomically) and
    assembles the results in the same order.

    With more than one worker, SIGINT, SIGTERM and SIGHUP (to this process or to
    a worker) stop the report: the workers are killed, no file is left
    half-written, and the signal is then raised again in this process for the
    caller's handler (Ctrl-C: KeyboardInterrupt).  Called from another thread
    than the main one, the report leaves signals alone; a signal that reaches a
    worker still stops it, with KeyboardInterrupt.
    """
    from .sweep import _workers

    say = log or (lambda msg: None)
    workers = _workers(workers)
    rover5 = load_benchmark(benchmark)
    if rover5 is None:
        say(f"{BENCHMARK_RESULTS} is missing: the section 'On a real Rover 5' is left out (`rover-cosim benchmark` "
            f"writes it)")
    out_dir = Path(out_dir)
    os.close(make_folders(out_dir))   # as mkdir -p; a link planted below the nearest existing parent is refused
    cases = [(path, config, prepare_one(path, config, fmus=fmus, log=say)) for path in paths
             for config in CONFIGURATIONS]
    first = cases[0][2].parameters
    b, v_max = first["plant"]["b"], first["plant"]["v_max"]
    tasks = [(_case_task, (case, config.key, fmt, dpi)) for _, config, case in cases]
    tasks += [(path_facts, (name, b, v_max)) for name in PATHS]
    tasks.append((law_facts, (first["controller"],)))

    rows, figures, params, values = [], {}, None, {}

    def take(i, value):
        """Keep the value of task i; write the figures and log the lines of the cases now complete, in order."""
        nonlocal params
        values[i] = value
        while len(rows) < len(cases) and len(rows) in values:
            path, config, _ = cases[len(rows)]
            done = values[len(rows)]
            for name, data in done["files"]:
                _write_bytes(out_dir / name, data, root=out_dir)
            params = params or done["parameters"]
            row = done["row"]
            figures[f"{path}/{config.key}"] = [name for name, _ in done["files"]]
            rows.append(row)
            say(f"path {path:>3} ({config.key}) {config.title:<12} s = {row['time_scale']:<7g} "
                f"max |z1| {row['max_abs_z1_m']:.3e} m, max |z2| {row['max_abs_z2_m']:.3e} m, "
                f"max |wheel| {row['max_wheel_speed_m_s']:.5f} m/s, saturated {100 * row['saturated_fraction']:.1f} %")

    def finish():
        plant, controller = params["plant"], params["controller"]
        results = {
            "generated_by": "rover-cosim report",
            "rover_cosim_version": __version__,
            "paths": list(paths),
            "figure_format": fmt,
            "claim_error_bound_m": CLAIM_ERROR_BOUND,
            "table1": {k: controller[k] for k in ("omega_n", "zeta", "tau", "v_des")},
            "plant": {k: plant[k] for k in ("b", "v_max")},
            "cases": rows,
            "figures": figures,
            "paper": {name: values[len(cases) + i] for i, name in enumerate(PATHS)},
            "law": values[len(tasks) - 1],
            # the benchmark's Rover 5 runs, as read (None: left out)
            "rover5": rover5,
        }
        _write(out_dir / RESULTS_NAME, json.dumps(results, indent=2, sort_keys=True) + "\n", out_dir)
        _write(out_dir / REPORT_NAME, render_markdown(results), out_dir)
        return results

    if workers == 1:
        from .master import SimulationFailed
        from .signals import Interrupted, active

        for i, (function, args) in enumerate(tasks):
            try:
                take(i, function(*args))
            except SimulationFailed as exc:   # a run stopped by a signal: the report stops there
                if exc.result.status != "interrupted":
                    raise
                stop = active()
                raise Interrupted(stop.first if stop is not None and stop.requested else signal.SIGINT) from None
        return finish()
    return _run_parallel(tasks, workers, take, finish)


def make_report(out_dir=DEFAULT_OUT, paths=None, fmt="png", dpi=plots.DEFAULT_DPI, workers=None, benchmark=None,
                log=None):
    """Write the reproduction report as ``rover-cosim report`` does: the inputs checked, then :func:`run_report`.

    In this order: a ``benchmark`` file given is read (a bad one is refused
    before anything is made); ``out_dir`` is made, with its parents; then every
    case of ``paths`` runs, in the order I, II, III whatever the order given.
    :func:`run_report` watches its own signals: it stops its workers, then
    raises the signal again here.

    Parameters
    ----------
    out_dir : path
    paths : list of str, optional
        Some of I, II, III (default: all).
    fmt, dpi, workers, benchmark, log
        As for :func:`run_report`.

    Returns
    -------
    pathlib.Path
        The REPRODUCTION.md written.

    Raises
    ------
    rover_cosim.errors.ConfigError
        A ``benchmark`` file that is missing or cannot be quoted.
    rover_cosim.errors.OutputPathError
        ``out_dir`` cannot be made or written.
    """
    from .outputs import output_folder

    if benchmark is not None:
        load_benchmark(benchmark)   # a bad file is refused before the output folder is made
    output_folder(out_dir, parents=Path(out_dir) == REPORT_OUT)
    paths = [p for p in PATHS if p in (paths or PATHS)]
    run_report(out_dir, paths=paths, fmt=fmt, dpi=dpi, workers=workers, log=log, benchmark=benchmark)
    return Path(out_dir) / REPORT_NAME


def _case_task(case, key, fmt, dpi):
    """Run, measure and draw one case (in whatever process); return its row, parameters and figure files.

    The figures are drawn into a private temporary folder and returned as
    [(path relative to the report folder, bytes)]: the process that runs the
    report writes every file, so a worker killed halfway leaves nothing behind.
    """
    import shutil

    from .supervise import make_workdir
    from .sweep import task_context

    config = CONFIG_BY_KEY[key]
    cache, stop = task_context()
    run, row = measure(case, config, cache=cache, stop=stop)
    folder = make_workdir("rover_cosim_report_")
    try:
        files = plots.plot_run(run, folder / config.folder, fmt=fmt, dpi=dpi, figures=config.figures)
        if config.reference_figure:
            files.append(plots.plot_reference(run, run.reference, folder / config.folder /
                                              f"reference-path-{case.config.path}.{fmt}", fmt=fmt, dpi=dpi))
        return {"row": row, "parameters": run.metadata["parameters"],
                "files": [(f.relative_to(folder).as_posix(), f.read_bytes()) for f in files]}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


#: Order in which the pool starts the tasks: the longest first (the tracking
#: cases, which run 55 times longer and have a continuous reference), so that
#: the short ones fill in at the end.
_START_ORDER = {"c": 0, "a": 1, "b": 2}


def _run_parallel(tasks, workers, take, finish):
    """Run ``tasks`` on the sweep's pool, longest first, passing each value to ``take`` (see :func:`run_report`)."""
    import contextlib

    from .signals import Interrupted, active, watching
    from .sweep import Task, run_tasks, task_error

    def rank(i):
        function, args = tasks[i]
        return (_START_ORDER[args[1]] if function is _case_task else len(_START_ORDER), i)

    order = sorted(range(len(tasks)), key=rank)
    outer = active()   # the command line's watch: its signals are recorded here, and raised once all is written
    watch = watching()
    stop = watch.__enter__()
    signum = None
    try:
        with contextlib.closing(run_tasks([Task(*tasks[i]) for i in order], workers, stop_signals=stop)) as stream:
            for position, outcome in stream:
                if stop is not None and stop.requested:
                    break
                if outcome["status"] == "interrupted":   # a signal reached a worker only: stop, as on Ctrl-C
                    signum = signal.SIGINT
                    break
                if outcome["status"] != "complete":
                    raise task_error(outcome)
                take(order[position], outcome["value"])
        if stop is not None and stop.requested:
            signum = stop.first
        if signum is None:
            results = finish()
            signum = stop.first if stop is not None and stop.requested else None
    finally:
        watch.__exit__(None, None, None)
    if signum is None:
        return results
    # Every worker is gone and every file written is whole: hand the signal to the
    # caller (the command line's watch: Interrupted), or to its handler (Ctrl-C:
    # KeyboardInterrupt), as if it had arrived now.
    if outer is not None:
        raise Interrupted(signum)
    if stop is not None:
        signal.raise_signal(signum)
    raise KeyboardInterrupt


def _write(path, text, root=None):
    _write_bytes(path, text.encode("utf-8"), root)


def _write_bytes(path, data, root=None):
    """Write ``data`` to ``path`` atomically, never through a link (rover_cosim.outputs.write_atomic).

    ``root``: the report folder; the folders between it and ``path`` are made
    if missing and never followed through a link.
    """
    from .outputs import write_atomic
    write_atomic(path, data, root)


# -- writing ---------------------------------------------------------------------------------------

def render_markdown(results):
    """REPRODUCTION.md from the results dict alone (every number in it comes from ``results``).

    The sentences are in ``templates/REPRODUCTION.md.j2``; :func:`markdown_context` selects
    the numbers they need.
    """
    from .templating import render

    return render(TEMPLATE_NAME, markdown_context(results)).rstrip() + "\n"


def markdown_context(results):
    """The values REPRODUCTION.md.j2 prints, selected from ``results``, and the choices its sentences make."""
    from rover_models.trajectories import FEASIBILITY_MARGIN

    paths, paper = results["paths"], results["paper"]
    as_printed, literal, tracking = (rows_for(results, key=k) for k in ("a", "b", "c"))
    ctx = {
        "version": results["rover_cosim_version"],
        "step_s": rows_for(results)[0]["step"],
        "plant": results["plant"],
        "table1": results["table1"],
        "claim_error_bound_m": results["claim_error_bound_m"],
        "law": results["law"],
        "paper": paper,
        "paths": paths,
        "cases": results["cases"],
        "config": CONFIG_BY_KEY,
        "feasibility_margin": FEASIBILITY_MARGIN,
        "round_off_m": plots.ROUND_OFF_M,
        "error_linthresh_m": plots.ERROR_LINTHRESH,
        # the claims table: per path, the row of each configuration (None: not run)
        "claims": [{"path": p, **{k: next(iter(rows_for(results, p, k)), None) for k in CONFIG_BY_KEY}}
                   for p in paths],
        "sampling_groups": _sampling_groups(results),
        "as_printed": as_printed,
        "literal_law": _literal_law(as_printed, literal),
        # atan2(y_d, x_d) is continuous on every path: none comes within 1 cm of the origin
        "paths_avoid_origin": all(paper[p]["min_distance_from_origin_m"] > 0.01 for p in paths),
        "tracking": tracking,
        "tracking_meets_claim": all(r["claim_holds"] for r in tracking),
        "tracking_circle": next((r for r in tracking if r["path"] == "I"), None),
        "tracking_not_circle": [r for r in tracking if r["path"] != "I"],
        "reference_figures": [{"path": p, "file": f} for p in paths for f in results["figures"].get(f"{p}/c", [])
                              if _stem(f).startswith("reference-")],
        "one_sided_error_figures": _error_figures(
            results, lambda r, z: r.get("error_axis_sides", {}).get(z, "both") != "both"),
        "round_off_error_figures": _error_figures(results, lambda r, z: r[f"max_abs_{z}_m"] < plots.ROUND_OFF_M),
        "figure_table": _figure_table(results),
        "overviews": [{"path": p, "figures": [{"configuration": k, "file": f} for k in CONFIG_BY_KEY
                                              for f in _figures(results, p, k, "overview")[:1]]} for p in paths],
    }
    if as_printed:
        ctx.update(_as_printed_facts(as_printed, paper))
    ctx["rover5"] = _rover5_context(results.get("rover5"))
    return ctx


def _rover5_context(data):
    """The section "On a real Rover 5": :func:`rover_cosim.rover5.section` of the benchmark's runs, or None."""
    if not data:
        return None
    from .rover5 import section

    return section(data)


def _as_printed_facts(rows, paper):
    """What the section on configuration (a) says of its rows (all of them as printed, guidance paper)."""
    faster = [paper[r["path"]]["bearing_faster_than_robot_fraction"] for r in rows]
    spinning = [r for r in rows if r.get("spin_fraction") is not None]
    return {
        "as_printed_max_error_m": max(r["max_error_m"] for r in rows),
        "target_max_speed_m_s": max(paper[r["path"]]["max_path_speed_m_s"] for r in rows),
        "robot_max_turn_rate_rad_s": paper[rows[0]["path"]]["robot_max_turn_rate_rad_s"],
        "robot_max_travel_m": max(r["robot_travel_m"] for r in rows),
        "bearing_faster_throughout": {r["path"]: f == 1.0 for r, f in zip(rows, faster)},
        "bearing_outruns_robot": "always" if min(faster) == 1.0 else "mostly" if min(faster) > 0.5 else "at times",
        "spinning": spinning,
        "saturation_is_spinning": all(r["saturation_is_spinning"] for r in spinning),
        "reversals": _reversals([r for r in rows if r.get("heading_reversals") is not None]),
    }


def _reversals(rows):
    """How the turn of the robot reverses in ``rows`` (with heading_reversals): None if no row has them.

    ``paired``: one reversal after each sign change of the gap wrap(theta_des - theta),
    and none without one.  ``through_zero``/``through_pi``: the reversals after the gap
    passed 0 or +/- pi: whether there are any (``seen``), their ``places`` (per path,
    the times, and whether the first is path I's first reversal) and the longest lag.
    """
    if not rows:
        return None
    events = [e for r in rows for e in r["heading_reversals"]]
    paired = bool(events) and all(
        sorted(e["gap_sign_change_s"] for e in r["heading_reversals"] if e["gap_sign_change_s"] is not None)
        == r["gap_sign_changes_s"] and all(e["through"] is not None for e in r["heading_reversals"]) for r in rows)

    def way(kind):
        places = [{"path": r["path"], "times_s": times,
                   "first_reversal_on_path_I": r["path"] == "I" and r["heading_reversals"][0]["through"] == kind}
                  for r in rows for times in [[e["time_s"] for e in r["heading_reversals"] if e["through"] == kind]]
                  if times]
        lag = max((e["lag_s"] for e in events if e["through"] == kind), default=None)
        return {"seen": any(e["through"] == kind for e in events), "places": places, "max_lag_s": lag,
                "at_once": lag == 0}

    zero, pi = way("0"), way("pi")
    return {"paired": paired, "through_zero": zero, "through_pi": pi, "both_ways_seen": zero["seen"] and pi["seen"]}


def _literal_law(as_printed, literal):
    """How far the literal law (b) moves the numbers of (a): None unless both ran."""
    if not (as_printed and literal):
        return None
    saturated = [r["saturated_fraction"] for r in literal]
    differences = [abs(b["max_error_m"] - a["max_error_m"]) for a, b in zip(as_printed, literal)]
    return {"max_error_difference_m": max(differences),
            "min_saturated_fraction": min(saturated), "max_saturated_fraction": max(saturated)}


def _stem(file):
    return file.rsplit("/", 1)[-1]


def _figures(results, path, key, prefix):
    """The figure files of path ``path`` in configuration ``key`` whose names start with ``prefix``."""
    return [f for f in results["figures"].get(f"{path}/{key}", []) if _stem(f).startswith(prefix)]


def _figure_table(results):
    """One entry per paper figure (Figs. 4-24): its number, path, panel, and the file drawn in (a) and in (c)."""
    table = []
    for p in results["paths"]:
        first = plots.FIRST_FIGURE[p]
        for i, (panel, _) in enumerate(plots.PANELS):
            drawn = {k: next(iter(_figures(results, p, k, f"fig{first + i:02d}-")), None) for k in ("a", "c")}
            table.append({"number": first + i, "path": p, "panel": panel, **drawn})
    return table


def _error_figures(results, test):
    """The error figures (z1, z2) of the drawn configurations where test(row, z) holds.

    [{"configuration": key, "numbers": [figure numbers, ascending]}], in the order the configurations first appear.
    """
    by_key = {}
    for r in results["cases"]:
        if not CONFIG_BY_KEY[r["configuration"]].figures:
            continue
        first = plots.FIRST_FIGURE[r["path"]]
        for z, offset in (("z1", 2), ("z2", 4)):
            if test(r, z):
                by_key.setdefault(r["configuration"], []).append(first + offset)
    return [{"configuration": k, "numbers": sorted(n)} for k, n in by_key.items()]


def _sampling_groups(results):
    """How the recorded rows sample each configuration, configurations sampled alike on the same paths together.

    [{"stride": rows per step (None: unknown), "every_step": stride == 1, "configurations": [keys],
    "paths": [paths], "on_every_path": whether those are all the report's paths}].
    """
    merged = {}
    for key in CONFIG_BY_KEY:
        strides = {}
        for r in rows_for(results, key=key):
            strides.setdefault(r.get("row_stride"), []).append(r["path"])
        for stride, paths in strides.items():
            merged.setdefault((stride or None, tuple(paths)), []).append(key)
    return [{"stride": stride, "every_step": stride == 1, "configurations": keys, "paths": list(paths),
             "on_every_path": list(paths) == list(results["paths"])} for (stride, paths), keys in merged.items()]


def rows_for(results, path=None, key=None):
    return [r for r in results["cases"] if (path is None or r["path"] == path) and (key is None or r["configuration"] == key)]
