"""The paper's Figure 3 as a runnable case: trajectory source, controller FMU, plant FMU.

:class:`RunConfig` holds every choice of a run; :func:`run_case` builds the
diagram, runs the master and returns results, metrics and metadata.  The CLI
is a thin layer over this module, and so are the report, the sweeps and the
benchmark.

The path is one of the paper's (``RunConfig.path`` "I", "II", "III") or a
path table, a FILE.csv with the columns ``time,x_d,y_d``
(:func:`read_path_file`; interpolated by
:class:`rover_models.trajectories.PathTable`).

A run may also start off the path (``RunConfig.offset``) and see its pose
through a ``PoseSensor`` FMU placed between plant and controller
(``RunConfig.sensor``); without them the diagram is Figure 3 exactly.
:data:`SCENARIOS` names the disturbances the benchmark runs every controller
through, as data; :func:`apply_scenario` turns one into a :class:`RunConfig`.
"""
import functools
import hashlib
import math
import os
import stat
from dataclasses import dataclass, field, replace
from pathlib import Path

from rover_models import control_law
from rover_models.trajectories import (MAX_TABLE_BYTES, MAX_TABLE_ROWS, PATHS, TABLE_COLUMNS, PathTableError,
                                       Trajectory, auto_time_scale, make_trajectory, parse_path_table,
                                       peak_wheel_demand, reference_start)

from . import __version__
from .components import read_fmu, slave_module
from .errors import ConfigError  # noqa: F401  (part of this module's interface)
from .diagram import FIGURE3_CONNECTIONS, FIGURE3_ODOMETRY_CONNECTIONS, FIGURE3_ORDER, FIGURE3_SENSOR_CONNECTIONS, \
    FIGURE3_SENSOR_ORDER, Diagram, Instance
from .master import MAX_STEPS, Master, SimulationFailed, TooManySteps, interval_steps, steps_between
from .results import TrackingMetrics, sha256

DEFAULT_FMU_DIR = Path("build/fmus")
GUIDANCE = {"paper": control_law.GUIDANCE_PAPER, "tracking": control_law.GUIDANCE_TRACKING}
STARTS = ("reference", "rest")
INSTANCES = ("plant", "controller")
#: The instance a pose sensor runs as, when a run has one (RunConfig.sensor).
SENSOR = "sensor"
#: Default number of output intervals per run.
DEFAULT_ROWS = 2000


@dataclass
class RunConfig:
    """Every choice of one Figure 3 run.  ``None`` means "the default"."""

    path: str = "I"                      # "I", "II", "III", or a FILE.csv path table
    time_scale: object = "auto"          # float > 0, or "auto"
    stop_time: float = None              # default: one period of the scaled path
    step: float = 0.001
    output_interval: float = None        # default: about DEFAULT_ROWS rows
    guidance: str = "tracking"
    algorithm: str = "gauss-seidel"
    start: str = "reference"
    sets: dict = field(default_factory=dict)   # {"controller.tau": 0.2, ...}
    plant: Path = None
    controller: Path = None
    #: Start off the path: (lateral m, heading rad) added to the reference start,
    #: lateral to the left of the direction of travel.  None: on the path.
    offset: tuple = None
    #: PoseSensor parameters ({} for its defaults, which pass the pose through
    #: unchanged); None: no sensor, the diagram is Figure 3.
    sensor: dict = None
    sensor_fmu: Path = None              # default: build/fmus/PoseSensor.fmu
    #: What watches every step: monitor(case) -> an object with ``ports``,
    #: ``attach``, ``update`` and ``as_dict`` (see results.TrackingMetrics, the
    #: default).  Its repr must name everything that sets its numbers: it is
    #: part of a sweep's case id.
    monitor: object = None


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} = {value!r} is out of range: must be a finite number > 0")
    return float(value)


def resolve_time_scale(config, b, v_max, source=None):
    """Return (s, s_auto, peak wheel demand at s).

    ``source``: the path's name or its :class:`~rover_models.trajectories.PathTable`
    (default: ``config.path``, a name).
    """
    return _time_scale(config.path if source is None else source, config.time_scale, b, v_max)


# Pure in its arguments, and most of prepare()'s time: a sweep of many cases
# over controller parameters asks the same question again and again.  A path
# table is hashed by its SHA-256: its content, not its file name.
@functools.lru_cache(maxsize=256)
def _time_scale(path, time_scale, b, v_max):
    s_auto = auto_time_scale(path, b, v_max)
    if time_scale == "auto" and not math.isfinite(s_auto):
        raise ConfigError(f"no time scale slows path {getattr(path, 'label', path)} enough for plant.b = {b!r} and "
                          f"plant.v_max = {v_max!r} (it would be infinite); give --time-scale")
    s = s_auto if time_scale == "auto" else _positive("time scale", time_scale)
    peak, _ = peak_wheel_demand(path, b, s)
    return s, s_auto, peak


# -- path tables: FILE.csv with the columns time,x_d,y_d -----------------------------------------


@dataclass(frozen=True)
class PathFile:
    """A path table as read from a file: the name it was given by, the file, its SHA-256, the table."""

    name: str             # as given (--path)
    file: str             # resolved
    sha256: str           # of the file's bytes
    table: object         # rover_models.trajectories.PathTable

    def record(self):
        """What results, sidecars and sweep records say of the path: name, file, SHA-256, shape."""
        t = self.table
        return {"name": self.name, "file": self.file, "sha256": self.sha256, "rows": t.rows, "closed": t.closed,
                "first_time_s": t.t0, "duration_s": t.duration, "interpolant": t.interpolant}


#: Path tables parsed in this process, by (SHA-256, file name): a sweep reads its table for every point.
_TABLES = {}


def is_path_file(path):
    """Whether ``path`` names a path table (a FILE.csv) rather than one of paths I-III."""
    return isinstance(path, (str, os.PathLike)) and str(path) not in PATHS and str(path).lower().endswith(".csv")


def unknown_path(path):
    """The ConfigError for a --path that is neither a path name nor a FILE.csv."""
    return ConfigError(f"path {str(path)!r} is unknown: must be one of {', '.join(PATHS)}, or a FILE.csv path table "
                       f"with the columns {','.join(TABLE_COLUMNS)}")


def read_path_file(path):
    """Read and check the path table ``path`` (FILE.csv); return a :class:`PathFile`.

    The file is data from disk: it must be a regular file of at most
    MAX_TABLE_BYTES bytes whose text :func:`~rover_models.trajectories.parse_path_table`
    takes.  Anything else is a ConfigError of one line naming the file, and
    the line, the column, the value and what is allowed.
    """
    name = str(path)
    where = f"path file {name}"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ConfigError(f"{where} does not exist; --path takes {', '.join(PATHS)} or a FILE.csv path table") \
            from None
    except OSError as exc:
        raise ConfigError(f"{where} cannot be read: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError(f"{where} is not a regular file")
        if info.st_size > MAX_TABLE_BYTES:
            raise ConfigError(f"{where} is {info.st_size} bytes: a path table may have at most "
                              f"{MAX_TABLE_BYTES >> 20} MiB ({MAX_TABLE_ROWS} rows)")
        with os.fdopen(fd, "rb") as f:
            fd = None
            data = f.read(MAX_TABLE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{where} cannot be read: {exc.strerror or exc}") from None
    finally:
        if fd is not None:
            os.close(fd)
    digest = hashlib.sha256(data).hexdigest()
    key = (digest, Path(name).name)
    table = _TABLES.get(key)
    if table is None:
        try:
            table = parse_path_table(data, label=Path(name).name)
        except PathTableError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if len(_TABLES) >= 16:
            _TABLES.clear()
        _TABLES[key] = table
    return PathFile(name, str(Path(path).resolve()), digest, table)


def path_source(config):
    """(the path's name or PathTable, PathFile or None) of a config; ConfigError for an unknown or bad path."""
    if isinstance(config.path, str) and config.path in PATHS:
        return config.path, None
    if is_path_file(config.path):
        path_file = read_path_file(config.path)
        return path_file.table, path_file
    raise unknown_path(config.path)


def fmu_build_hash(path):
    """The build hash an FMU built by rover-cosim carries (from resources/slavemodule.txt), or None."""
    module = slave_module(path)
    if module is None:
        return None
    return module.rpartition("_")[2] or None


def ensure_fmus(out_dir=DEFAULT_FMU_DIR, names=("RoverPlant", "IntegralController"), log=None):
    """Build the named FMUs into ``out_dir`` if they are missing or built from other sources."""
    from rover_cosim_build import build_fmus

    out_dir = Path(out_dir)
    stale = []
    for name in names:
        path = out_dir / f"{name}.fmu"
        script = build_fmus._source_dir() / build_fmus.FMUS[name]
        if not path.is_file() or fmu_build_hash(path) != build_fmus.build_hash(script):
            stale.append(name)
    if stale:
        if log:
            log(f"building {', '.join(stale)} into {out_dir}/ ...")
        build_fmus.build(out_dir, stale, log=log)
    return {name: out_dir / f"{name}.fmu" for name in names}


#: fmi2Integer is a C int.
INT32 = (-2 ** 31, 2 ** 31 - 1)


def _typed_start(var):
    """A parameter's start value as Python: float, int, bool or str by its FMI type."""
    text = var.start
    if var.type == "Real":
        return float(text)
    if var.type in ("Integer", "Enumeration"):
        return int(text)
    if var.type == "Boolean":
        return str(text).strip().lower() in ("true", "1")
    return str(text)


def parameter_types(fmu_path):
    """{parameter: its FMI type} of an FMU."""
    return {v.name: v.type for v in read_fmu(fmu_path).modelVariables if v.causality == "parameter"}


def built_if_ours(path, log=None):
    """``path`` as a Path; if it names one of rover-cosim's FMUs in build/fmus/, built there first when missing or stale.

    So `--controller build/fmus/KanayamaController.fmu` works right after the
    Quick start, which builds only the plant and the integral controller.
    """
    from rover_cosim_build import build_fmus

    path = Path(path)
    name = path.stem
    if name in build_fmus.FMUS and path.suffix == ".fmu" and path.parent.resolve() == DEFAULT_FMU_DIR.resolve():
        ensure_fmus(DEFAULT_FMU_DIR, names=(name,), log=log)
    return path


def parameter_defaults(fmu_path):
    """{parameter: start value} of an FMU, typed (Real float, Integer int, Boolean bool, String str)."""
    return {v.name: _typed_start(v) for v in read_fmu(fmu_path).modelVariables if v.causality == "parameter"}


def check_parameter_value(what, kind, value, var=None):
    """A number from the command line as a value of an FMU parameter of type ``kind``; ConfigError if it is not one.

    Real: any float (the FMU judges its own range; a min/max its model
    description declares is checked here).  Integer and Enumeration: an exact
    whole number that fits a C int.  Boolean: 0 or 1.  String: refused (--set
    and --grid take numbers).
    """
    if kind == "Real":
        value = float(value)
        low, high = (_bound(var, "min"), _bound(var, "max")) if var is not None else (None, None)
        if math.isfinite(value) and ((low is not None and value < low) or (high is not None and value > high)):
            raise ConfigError(f"{what} = {value!r} is out of range: the FMU declares "
                              f"{'' if low is None else f'min {low!r}'}{', ' if low is not None and high is not None else ''}"
                              f"{'' if high is None else f'max {high!r}'}")
        return value
    if kind in ("Integer", "Enumeration"):
        if not (math.isfinite(value) and value == int(value) and INT32[0] <= value <= INT32[1]):
            raise ConfigError(f"{what} = {value!r} is out of range: it is an {kind} parameter, so it must be a "
                              f"whole number in {INT32[0]}..{INT32[1]}")
        return int(value)
    if kind == "Boolean":
        if value not in (0, 1):
            raise ConfigError(f"{what} = {value!r} is out of range: it is a Boolean parameter, so it must be 0 or 1")
        return bool(value)
    raise ConfigError(f"{what}: it is a {kind} parameter, which rover-cosim cannot set (it sets numbers)")


def _bound(var, attr):
    text = getattr(var, attr, None)
    try:
        value = float(text) if text is not None else None
    except (TypeError, ValueError):
        return None
    return value if value is not None and math.isfinite(value) else None


def parse_set(text):
    """'controller.tau=0.2' -> ('controller', 'tau', 0.2)."""
    target, eq, value = text.partition("=")
    if not eq:
        raise ConfigError(f"--set {text!r}: expected INSTANCE.PARAM=VALUE")
    inst, dot, param = target.strip().partition(".")
    if not dot or not param:
        raise ConfigError(f"--set {text!r}: expected INSTANCE.PARAM=VALUE, with INSTANCE one of {', '.join(INSTANCES)}")
    if inst not in INSTANCES:
        raise ConfigError(f"--set {text!r}: unknown instance {inst!r}; instances are {', '.join(INSTANCES)}")
    try:
        number = float(value)
    except ValueError:
        raise ConfigError(f"--set {text!r}: value {value.strip()!r} is not a number") from None
    return inst, param, number


def parse_sets(texts):
    """Repeated --set options -> ``{instance: {param: value}}`` (a later one for the same parameter wins)."""
    sets = {}
    for text in texts:
        inst, param, value = parse_set(text)
        sets.setdefault(inst, {})[param] = value
    return sets


@dataclass
class Case:
    """A resolved, ready-to-run configuration."""

    config: RunConfig
    trajectory: Trajectory
    time_scale: float
    auto_time_scale: float
    peak_wheel_demand: float
    stop_time: float
    output_interval: float
    fmus: dict
    parameters: dict          # {"plant": {...all...}, "controller": {...all...}} (and "sensor")
    overrides: dict           # what rover-cosim sets, per instance (the rest are FMU defaults)
    #: instance -> SHA-256 of its FMU, when a sweep's plan set it (a Dask worker finds the
    #: case's FMUs among those shipped by it); None otherwise.
    fmu_digests: dict = None
    #: The path table, when the path is a FILE.csv (:class:`PathFile`); None for paths I-III.
    path_file: PathFile = None


def prepare(config, log=None):
    """Resolve defaults, check everything, and return a :class:`Case` (no simulation yet)."""
    source, path_file = path_source(config)
    if config.guidance not in GUIDANCE:
        raise ConfigError(f"guidance {config.guidance!r} is unknown: must be one of {', '.join(GUIDANCE)}")
    if config.start not in STARTS:
        raise ConfigError(f"start {config.start!r} is unknown: must be one of {', '.join(STARTS)}")
    if config.algorithm not in ("gauss-seidel", "jacobi"):
        raise ConfigError(f"algorithm {config.algorithm!r} is unknown: must be gauss-seidel or jacobi")
    step = _positive("step", config.step)

    fmus = {}
    if config.plant is None or config.controller is None:
        built = ensure_fmus(log=log)
        fmus = {"plant": built["RoverPlant"], "controller": built["IntegralController"]}
    if config.plant is not None:
        fmus["plant"] = built_if_ours(config.plant, log)
    if config.controller is not None:
        fmus["controller"] = built_if_ours(config.controller, log)
    instances = INSTANCES
    if config.sensor is not None:
        if not isinstance(config.sensor, dict):
            raise ConfigError(f"sensor = {config.sensor!r}: must be a dict of PoseSensor parameters, or None")
        fmus[SENSOR] = built_if_ours(config.sensor_fmu, log) if config.sensor_fmu is not None else \
            ensure_fmus(names=("PoseSensor",), log=log)["PoseSensor"]
        instances = INSTANCES + (SENSOR,)
    descriptions = {inst: read_fmu(path) for inst, path in fmus.items()}
    defaults = {inst: {v.name: _typed_start(v) for v in md.modelVariables if v.causality == "parameter"}
                for inst, md in descriptions.items()}
    variables = {inst: {v.name: v for v in md.modelVariables} for inst, md in descriptions.items()}

    sets = {inst: {} for inst in instances}
    for key, value in [*((f"{SENSOR}.{k}", v) for k, v in (config.sensor or {}).items()), *config.sets.items()]:
        inst, _, param = key.partition(".")
        if inst not in sets:
            raise ConfigError(f"--set {key}: unknown instance {inst!r}; instances are {', '.join(instances)}")
        if param not in defaults[inst]:
            raise ConfigError(f"--set {key}: {inst} has no parameter {param!r}; "
                              f"it has: {', '.join(defaults[inst])}")
        var = variables[inst][param]
        sets[inst][param] = check_parameter_value(f"parameter {key}", var.type, value, var)

    b = sets["plant"].get("b", defaults["plant"].get("b"))
    v_max = sets["plant"].get("v_max", defaults["plant"].get("v_max"))
    for name, value in (("plant.b", b), ("plant.v_max", v_max)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigError(f"parameter {name} = {value!r} is out of range: must be a finite number > 0")
    s, s_auto, peak = resolve_time_scale(config, b, v_max, source)
    trajectory = make_trajectory(source, s)
    label = trajectory.name

    period = trajectory.period
    if config.stop_time is None:
        if not (math.isfinite(period) and period / step <= MAX_STEPS):
            raise ConfigError(f"one period of path {label} at time scale {s:g} is {period:g} s, "
                              f"{period / step:.3g} steps of {step!r}; a run has at most {MAX_STEPS:.0e}: "
                              f"give --stop-time")
        if trajectory.closed:
            stop = max(1, round(period / step)) * step
        else:   # an open path ends: the last whole step before its end
            n = math.floor(period / step + 1e-9)
            if n < 1:
                raise ConfigError(f"path {label} is open and lasts {period:.9g} s at time scale {s:g}, less than "
                                  f"one step of {step!r}")
            stop = n * step
    else:
        stop = _positive("stop time", config.stop_time)
        if not trajectory.closed and stop > period * (1 + 1e-9):
            raise ConfigError(f"stop time {stop!r} is out of range: path {label} is open (its last point is "
                              f"{trajectory.table.gap:.3g} m from its first) and ends at {period:.9g} s at time "
                              f"scale {s:g}; give --stop-time at most that, or end the table where it starts "
                              f"to run laps")
    try:
        n = steps_between(0.0, stop, step)
    except TooManySteps as exc:
        raise ConfigError(str(exc)) from None
    except ValueError:
        raise ConfigError(f"stop time {stop!r} is not a whole number of steps of {step!r}") from None
    if config.output_interval is None:
        interval = max(1, round(n / DEFAULT_ROWS)) * step
    else:
        interval = _positive("output interval", config.output_interval)
        if interval > stop:
            raise ConfigError(f"output interval {interval!r} is out of range: must be at most the stop time "
                              f"{stop!r} (the first and the last step are always recorded)")
        try:
            interval_steps(interval, step)
        except ValueError:
            m = max(1, round(interval / step))
            raise ConfigError(f"output interval {interval!r} is not a whole multiple of the step {step!r}; "
                              f"use e.g. {m * step:.9g}") from None

    # What --start and --guidance mean, applied only where the FMU has the parameter
    # (a swapped-in controller need not have them); --set comes last and wins.
    start = reference_start(trajectory, b)
    if config.start == "rest":
        start["v_L0"] = start["v_R0"] = 0.0
    if config.offset is not None:
        start.update(offset_start(start, config.offset))
    overrides = {
        # a plant with motors (RoverPlantDynamic) starts its tracks at the same speeds
        "plant": {k: start[k] for k in ("x0", "y0", "theta0", "v_L0", "v_R0") if k in defaults["plant"]},
        "controller": {k: v for k, v in (("v_L0", start["v_L0"]), ("v_R0", start["v_R0"]),
                                         ("guidance", GUIDANCE[config.guidance]))
                       if k in defaults["controller"]},
    }
    if SENSOR in instances:
        overrides[SENSOR] = {}
    for inst in instances:
        overrides[inst].update(sets[inst])
    parameters = {inst: {**defaults[inst], **overrides[inst]} for inst in instances}
    return Case(config, trajectory, s, s_auto, peak, stop, interval, fmus, parameters, overrides,
                path_file=path_file)


def offset_start(start, offset):
    """The start pose moved ``offset = (lateral, heading)`` off the reference start.

    ``lateral`` (m) is along the left normal of the heading (so the initial
    tracking error is exactly |lateral|), ``heading`` (rad) is added to theta0.
    """
    try:
        lateral, turn = (float(v) for v in offset)
    except (TypeError, ValueError):
        raise ConfigError(f"offset = {offset!r}: must be (lateral m, heading rad)") from None
    if not (math.isfinite(lateral) and math.isfinite(turn)):
        raise ConfigError(f"offset = {offset!r} is out of range: both must be finite numbers")
    theta = start["theta0"]
    return {"x0": start["x0"] - lateral * math.sin(theta), "y0": start["y0"] + lateral * math.cos(theta),
            "theta0": theta + turn}


def diagram_for(case):
    """Figure 3 for a prepared case; with a sensor, the pose goes through it (diagram.SENSOR_CONNECTIONS).

    A sensor with inputs phi_L, phi_R (OdometrySensor) also gets the plant's
    sprocket angles (diagram.ODOMETRY_CONNECTIONS).
    """
    from .components import TrajectoryBlock

    instances = [
        Instance("trajectory", block=TrajectoryBlock("trajectory", case.trajectory)),
        Instance("controller", fmu=case.fmus["controller"], parameters=case.overrides["controller"]),
        Instance("plant", fmu=case.fmus["plant"], parameters=case.overrides["plant"]),
    ]
    if SENSOR not in case.fmus:
        return Diagram(instances, FIGURE3_CONNECTIONS, FIGURE3_ORDER)
    instances.append(Instance(SENSOR, fmu=case.fmus[SENSOR], parameters=case.overrides[SENSOR]))
    inputs = {v.name for v in read_fmu(case.fmus[SENSOR]).modelVariables if v.causality == "input"}
    # an encoder odometry (OdometrySensor) also counts the plant's sprocket angles
    connections = FIGURE3_ODOMETRY_CONNECTIONS if {"phi_L", "phi_R"} <= inputs else FIGURE3_SENSOR_CONNECTIONS
    return Diagram(instances, connections, FIGURE3_SENSOR_ORDER)


def metadata_for(case, result, metrics):
    config = case.config
    meta = {
        "rover_cosim_version": __version__,
        "status": result.status,
        "reason": result.reason,
        "path": config.path if case.path_file is None else None,   # a table: "path_table" says which
        "time_scale": case.time_scale,
        "auto_time_scale": case.auto_time_scale,
        "peak_wheel_demand_m_s": case.peak_wheel_demand,
        "guidance": config.guidance,
        "start": config.start,
        "algorithm": config.algorithm,
        "step": config.step,
        "output_interval": case.output_interval,
        "start_time": 0.0,
        "stop_time": case.stop_time,
        "end_time": result.end_time,
        "steps": result.steps,
        "fmus": {inst: {"path": str(Path(p).resolve()), "guid": read_fmu(p).guid, "sha256": sha256(p)}
                 for inst, p in case.fmus.items()},
        "parameters": case.parameters,
        "sets": dict(config.sets),
        "metrics": metrics.as_dict(),
    }
    if case.path_file is not None:
        meta["path_table"] = case.path_file.record()
    if result.units:   # column -> unit, from the FMUs' model descriptions
        meta["units"] = dict(result.units)
    return meta


def run_case(case, progress=None, cache=None, sink=None, stop=None, on_chunk=None, metrics=None, timeout=None):
    """Run a prepared case, in this process.

    ``cache`` (a :class:`rover_cosim.components.FMUCache`) keeps the FMUs loaded
    for the next case: a sweep then pays extraction and loading once.  ``sink``,
    ``stop``, ``on_chunk`` and ``timeout`` go to :meth:`rover_cosim.master.Master.run`;
    ``metrics`` is the TrackingMetrics to fill (default: a new one, or what
    ``case.config.monitor`` makes).  To run a
    case where a crashing FMU cannot take the caller along, see
    :func:`rover_cosim.supervise.run_supervised`.

    Returns
    -------
    (RunResult, TrackingMetrics, metadata dict)

    Raises
    ------
    SimulationFailed
        With ``.result``, ``.metrics`` and ``.metadata`` of the partial run attached.
    """
    if metrics is None:
        metrics = case.config.monitor(case) if case.config.monitor is not None else \
            TrackingMetrics(case.parameters["plant"]["v_max"])
    master = Master(diagram_for(case), cache=cache)
    try:
        result = master.run(case.stop_time, case.config.step, output_interval=case.output_interval,
                            algorithm=case.config.algorithm, monitor=metrics, progress=progress, sink=sink,
                            stop=stop, on_chunk=on_chunk, timeout=timeout)
    except SimulationFailed as exc:
        exc.metrics = metrics
        exc.metadata = metadata_for(case, exc.result, metrics)
        raise
    return result, metrics, metadata_for(case, result, metrics)


# -- scenarios: the disturbances the benchmark runs every controller through ---------------


from .scenarios import SCENARIO_BY_NAME, SCENARIOS, Scenario  # noqa: E402,F401  (data, kept light; re-exported)


def scenario_named(name):
    """The :class:`Scenario` called ``name`` (ConfigError naming the known ones otherwise)."""
    try:
        return SCENARIO_BY_NAME[name]
    except KeyError:
        raise ConfigError(f"scenario {name!r} is unknown: must be one of {', '.join(SCENARIO_BY_NAME)}") from None


def apply_scenario(scenario, config, log=None, fmus=None):
    """``config`` with ``scenario`` (a :class:`Scenario` or its name) applied; a new :class:`RunConfig`.

    An ``auto`` time scale is resolved first, for ``config`` as given, so that
    a scenario that changes the plant (its wheel base or limit, or the plant
    itself) runs the same path as the nominal run instead of one slowed down
    for the changed plant.  The scenario's step, offset and sensor replace the
    config's; its ``sets`` come before the config's own, which win.  A
    scenario's own plant or sensor FMU (named, e.g. ``RoverPlantDynamic``) is
    ``fmus[name]`` when given, else build/fmus/NAME.fmu (built when missing).
    """
    if isinstance(scenario, str):
        scenario = scenario_named(scenario)
    time_scale = config.time_scale
    if time_scale == "auto":
        time_scale = prepare(config, log=log).time_scale

    def fmu(name):
        return Path(fmus[name]) if fmus and name in fmus else DEFAULT_FMU_DIR / f"{name}.fmu"

    return replace(config, time_scale=time_scale,
                   step=scenario.step if scenario.step is not None else config.step,
                   sets={**dict(scenario.sets), **config.sets},
                   offset=scenario.offset if scenario.offset is not None else config.offset,
                   sensor=dict(scenario.sensor) if scenario.sensor is not None else config.sensor,
                   plant=fmu(scenario.plant) if scenario.plant else config.plant,
                   sensor_fmu=fmu(scenario.sensor_fmu) if scenario.sensor_fmu else config.sensor_fmu)
