"""Read an SSP 1.0 archive into a :class:`~rover_cosim.diagram.Diagram` for our own master.

Supported: one flat ``ssd:System`` of FMU components (``resources/*.fmu``),
parameters as inline ParameterBindings (or ``.ssv`` files, which fmpy reads),
connections between component connectors, a DefaultExperiment
(``startTime``/``stopTime``) and the fixed step in libcosim's
``com.opensimulationplatform`` annotation (``osp:FixedStepAlgorithm
baseStepSize``), which :mod:`rover_cosim.export` writes.

The SSD is checked against the SSP schema (fmpy's ``read_ssd(validate=True)``).
Anything outside the supported subset is refused with one line naming it.
"""
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

from .components import FMUError
from .diagram import FIGURE3_ORDER, FIGURE3_SENSOR_ORDER, Diagram, Instance
from .export import OSP_ANNOTATION, OSPA_NS, SSC_NS, SSD_NS

_FMU_TYPE = "application/x-fmu-sharedlibrary"


@dataclass
class SSPSystem:
    """An SSP unpacked into a folder, as a diagram plus its default experiment.

    ``close()`` deletes the folder; use it as a context manager.
    """

    diagram: Diagram
    start_time: float
    stop_time: float        # None when the SSD has no stopTime
    step: float             # None when the SSD has no fixed-step annotation
    folder: Path

    def close(self):
        shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _convert(param, where):
    kind, text = param.type, param.value
    try:
        if kind == "Real":
            return float(text)
        if kind in ("Integer", "Enumeration"):
            return int(text)
        if kind == "Boolean":
            return text in ("true", "1")
    except (TypeError, ValueError):
        pass
    raise FMUError(f"{where}: parameter {param.name} of type {kind} with value {text!r} is not supported")


def _default_experiment(ssd_bytes):
    root = ElementTree.fromstring(ssd_bytes)
    experiment = root.find(f"{{{SSD_NS}}}DefaultExperiment")
    if experiment is None:
        return 0.0, None, None
    start = float(experiment.get("startTime", "0"))
    stop = experiment.get("stopTime")
    step = None
    for annotation in experiment.iter(f"{{{SSC_NS}}}Annotation"):
        if annotation.get("type") == OSP_ANNOTATION:
            fixed = annotation.find(f"{{{OSPA_NS}}}Algorithm/{{{OSPA_NS}}}FixedStepAlgorithm")
            if fixed is not None and fixed.get("baseStepSize"):
                step = float(fixed.get("baseStepSize"))
    return start, (float(stop) if stop is not None else None), step


def load_ssp(path):
    """Unpack and read ``path``; return an :class:`SSPSystem` (the caller closes it).

    Raises
    ------
    FMUError
        The file is missing, not an SSP, fails the schema, or uses what is not supported.
    """
    from fmpy.ssp.ssd import Component, read_ssd

    path = Path(path)
    if not path.is_file():
        raise FMUError(f"SSP file {path} does not exist")
    if not zipfile.is_zipfile(path):
        raise FMUError(f"{path} is not an SSP: not a zip archive")
    with zipfile.ZipFile(path) as archive:
        if "SystemStructure.ssd" not in archive.namelist():
            raise FMUError(f"{path} is not an SSP: it has no SystemStructure.ssd")
        ssd_bytes = archive.read("SystemStructure.ssd")
    try:
        ssd = read_ssd(str(path), validate=True)
    except Exception as exc:
        raise FMUError(f"{path}: SystemStructure.ssd is not valid SSP 1.0: {' '.join(str(exc).split())}") from None

    folder = Path(tempfile.mkdtemp(prefix="rover_cosim_ssp_"))
    try:
        instances = []
        with zipfile.ZipFile(path) as archive:
            for element in ssd.system.elements:
                where = f"{path.name}: component {element.name}"
                if not isinstance(element, Component):
                    raise FMUError(f"{where} is a nested system; rover-cosim runs flat systems of FMUs")
                if (element.type or _FMU_TYPE) != _FMU_TYPE or not element.source:
                    raise FMUError(f"{where} has type {element.type!r}; only FMUs ({_FMU_TYPE}) are supported")
                source = element.source
                if source not in archive.namelist():
                    raise FMUError(f"{where}: source {source!r} is not inside the archive")
                dest = folder / element.name / Path(source).name
                dest.parent.mkdir(parents=True)
                dest.write_bytes(archive.read(source))
                params = {}
                for binding in element.parameterBindings:
                    if binding.prefix:
                        raise FMUError(f"{where}: parameter binding prefixes are not supported")
                    for pset in binding.parameterValues:
                        for p in pset.parameters:
                            params[p.name] = _convert(p, where)
                instances.append(Instance(element.name, fmu=dest, parameters=params))
        connections = tuple((f"{c.startElement}.{c.startConnector}", f"{c.endElement}.{c.endConnector}")
                            for c in ssd.system.connections)
        names = [i.name for i in instances]
        order = next((o for o in (FIGURE3_ORDER, FIGURE3_SENSOR_ORDER) if sorted(names) == sorted(o)), tuple(names))
        try:
            diagram = Diagram(instances, connections, order)
        except ValueError as exc:
            raise FMUError(f"{path.name}: {exc}") from None
        start, stop, step = _default_experiment(ssd_bytes)
        return SSPSystem(diagram, start, stop, step, folder)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise


@dataclass
class SystemRun:
    """An SSP system with its step, stop time, output interval and algorithm resolved (see :func:`resolve_system`)."""

    diagram: Diagram
    start_time: float
    stop_time: float
    step: float
    output_interval: float
    algorithm: str
    v_max: float            # of the plant, when the system has Figure 3's plant and trajectory; else None
    meta: dict

    @property
    def steps(self):
        return round((self.stop_time - self.start_time) / self.step)

    def make_metrics(self):
        from .results import TrackingMetrics
        return TrackingMetrics(self.v_max) if self.v_max is not None else None

    def metadata(self, result, metrics):
        meta = dict(self.meta, status=result.status, reason=result.reason, steps=result.steps,
                    end_time=result.end_time)
        if metrics is not None:
            meta["metrics"] = metrics.as_dict()
        return meta

    def run(self, progress=None, sink=None, stop=None, on_chunk=None, metrics=None):
        """Run in this process; return (RunResult, metrics or None, metadata).  Raises SimulationFailed."""
        from .master import Master, SimulationFailed

        if metrics is None:
            metrics = self.make_metrics()
        try:
            result = Master(self.diagram).run(self.stop_time, self.step, start_time=self.start_time,
                                              output_interval=self.output_interval, algorithm=self.algorithm,
                                              monitor=metrics, progress=progress, sink=sink, stop=stop,
                                              on_chunk=on_chunk)
        except SimulationFailed as exc:
            exc.metrics = metrics
            exc.metadata = self.metadata(exc.result, metrics)
            raise
        return result, metrics, self.metadata(result, metrics)


def resolve_system(system, step=None, stop_time=None, output_interval=None, algorithm="gauss-seidel", sets=None):
    """Check an :class:`SSPSystem`'s run settings against the options; return a :class:`SystemRun`.

    ``step`` and ``stop_time`` default to the file's; ``sets`` ({instance: {param: value}})
    overrides its parameter bindings.  Tracking metrics are kept when the system has
    ``plant`` and ``trajectory`` instances with Figure 3's ports.

    Raises
    ------
    ConfigError
        Step or stop time missing or inconsistent.
    """
    from .master import interval_steps, steps_between
    from .scenario import DEFAULT_ROWS, ConfigError, parameter_defaults

    diagram = system.diagram
    step = system.step if step is None else step
    stop = system.stop_time if stop_time is None else stop_time
    if step is None:
        raise ConfigError("the SSP gives no fixed step (osp:FixedStepAlgorithm baseStepSize); pass --step")
    if stop is None:
        raise ConfigError("the SSP's DefaultExperiment has no stopTime; pass --stop-time")
    for name, value in (("step", step), ("stop time", stop)):
        if not (value > 0 and value == value and value != float("inf")):
            raise ConfigError(f"{name} = {value!r} is out of range: must be a finite number > 0")
    try:
        n = steps_between(system.start_time, stop, step)
    except ValueError as exc:
        raise ConfigError(f"stop time {stop!r} is not a whole number of steps of {step!r} "
                          f"from {system.start_time!r}" if "whole number" in str(exc) else str(exc)) from None
    interval = max(1, round(n / DEFAULT_ROWS)) * step if output_interval is None else output_interval
    try:
        interval_steps(interval, step)
    except ValueError as exc:
        raise ConfigError(f"output interval {interval!r} is not a whole multiple of the step {step!r}"
                          if "whole multiple" in str(exc) else str(exc)) from None
    for inst, values in (sets or {}).items():
        try:
            diagram.instance(inst).parameters.update(values)
        except KeyError:
            raise ConfigError(f"--set {inst}.*: the system has no instance {inst!r}; it has "
                              f"{', '.join(i.name for i in diagram.instances)}") from None

    v_max = None
    names = {i.name for i in diagram.instances}
    if {"plant", "trajectory"} <= names:
        plant = diagram.instance("plant")
        v_max = plant.parameters.get("v_max", parameter_defaults(plant.fmu).get("v_max"))
    meta = {"start_time": system.start_time, "stop_time": stop, "step": step, "output_interval": interval,
            "algorithm": algorithm,
            "parameters": {i.name: dict(i.parameters) for i in diagram.instances},
            "connections": [list(c) for c in diagram.connections]}
    return SystemRun(diagram, system.start_time, stop, step, interval, algorithm, v_max, meta)


def run_system(system, step=None, stop_time=None, output_interval=None, algorithm="gauss-seidel",
               sets=None, progress=None):
    """Run an :class:`SSPSystem` with our master, in this process (see :func:`resolve_system`).

    Returns
    -------
    (RunResult, TrackingMetrics or None, metadata dict)

    Raises
    ------
    ConfigError
        Step or stop time missing or inconsistent.
    SimulationFailed
        With ``.metrics`` and ``.metadata`` attached.
    """
    run = resolve_system(system, step=step, stop_time=stop_time, output_interval=output_interval,
                         algorithm=algorithm, sets=sets)
    return run.run(progress=progress)
