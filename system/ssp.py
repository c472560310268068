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
import math
import re
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

from .archive import UNPACK_LIMIT_ENV, ZIP_ERRORS, check_archive, read_member, show, write_member
from .archive import unpack_limit as unpack_limit_bytes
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


#: Component names become instance names, "INSTANCE.PORT" keys and file names: identifiers only.
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
#: Parameter and connector names are FMI variable names (may hold '.', '[', ...): bounded, printable.
_MAX_NAME = 256
_INT32 = (-2 ** 31, 2 ** 31 - 1)
_INTEGER = re.compile(r"[+-]?[0-9]{1,12}")
#: XML members of an SSP that fmpy parses (the SSD, parameter values, mappings, signal dictionaries).
_XML_SUFFIXES = (".ssd", ".ssv", ".ssm", ".ssb", ".xml")


def _variable_name(name, what, where):
    if not (isinstance(name, str) and 0 < len(name) <= _MAX_NAME and name.isprintable()):
        raise FMUError(f"{where}: {what} name {show(name)} is not allowed: must be 1..{_MAX_NAME} printable "
                       f"characters")
    return name


def _convert(param, where):
    kind, text = param.type, param.value
    name = _variable_name(param.name, "parameter", where)
    value = None
    if isinstance(text, str):
        if kind == "Real":
            try:
                value = float(text)
            except ValueError:
                value = None
            if value is not None and not math.isfinite(value):
                raise FMUError(f"{where}: parameter {name} = {show(text)} is out of range: must be a finite number")
        elif kind in ("Integer", "Enumeration"):
            if _INTEGER.fullmatch(text.strip()):
                value = int(text)
                if not _INT32[0] <= value <= _INT32[1]:
                    raise FMUError(f"{where}: parameter {name} = {show(text)} is out of range: an FMI 2.0 "
                                   f"Integer is in {_INT32[0]}..{_INT32[1]}")
        elif kind == "Boolean":
            value = {"true": True, "1": True, "false": False, "0": False}.get(text.strip())
    if value is None:
        raise FMUError(f"{where}: parameter {name} of type {show(kind)} with value {show(text)} is not supported "
                       f"(Real: a finite number, Integer/Enumeration: a whole number, Boolean: true or false)")
    return value


def _number(experiment, attribute, default, where):
    text = experiment.get(attribute, default)
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not math.isfinite(value):
        raise FMUError(f"{where}: {attribute} = {show(text)} is out of range: must be a finite number")
    return value


def _default_experiment(ssd_bytes, where="SystemStructure.ssd"):
    root = ElementTree.fromstring(ssd_bytes)   # after read_ssd's schema check, and with no DTD
    experiment = root.find(f"{{{SSD_NS}}}DefaultExperiment")
    if experiment is None:
        return 0.0, None, None
    start = _number(experiment, "startTime", "0", f"{where}: DefaultExperiment")
    stop = _number(experiment, "stopTime", None, f"{where}: DefaultExperiment")
    if stop is not None and not stop > start:
        raise FMUError(f"{where}: DefaultExperiment stopTime = {stop!r} is out of range: must be > startTime "
                       f"= {start!r}")
    step = None
    for annotation in experiment.iter(f"{{{SSC_NS}}}Annotation"):
        if annotation.get("type") == OSP_ANNOTATION:
            fixed = annotation.find(f"{{{OSPA_NS}}}Algorithm/{{{OSPA_NS}}}FixedStepAlgorithm")
            if fixed is not None and fixed.get("baseStepSize"):
                step = _number(fixed, "baseStepSize", None, f"{where}: osp:FixedStepAlgorithm")
                if not step > 0:
                    raise FMUError(f"{where}: osp:FixedStepAlgorithm baseStepSize = {step!r} is out of range: "
                                   f"must be > 0")
    return start, stop, step


def _check_xml(data, label, member):
    if b"\x00" in data:
        raise FMUError(f"refusing {label}: its {show(member)} is not UTF-8 text (it holds NUL bytes)")
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
        raise FMUError(f"refusing {label}: its {show(member)} has a DTD (<!DOCTYPE or <!ENTITY); SSP files have none")


def load_ssp(path, unpack_limit=None):
    """Unpack and read ``path``; return an :class:`SSPSystem` (the caller closes it).

    Nothing in the file is trusted.  Before anything is written: the archive is
    checked as an FMU is (:func:`rover_cosim.archive.check_archive`: entry names,
    links, sizes, with ``unpack_limit`` bytes, default
    :func:`rover_cosim.archive.unpack_limit`), its XML has no DTD, component names
    are identifiers, sources are entries of the archive, parameters are finite
    numbers of their type.  Each FMU is then written as ``<folder>/<component>.fmu``
    (the name derived from the checked identifier, never from the file) and
    checked with :func:`rover_cosim.components.read_fmu`.

    Raises
    ------
    FMUError
        The file is missing, not an SSP, fails the schema, uses what is not
        supported, or holds a name, path or number that is not allowed.
    """
    from fmpy.ssp.ssd import Component, read_ssd

    from .components import read_fmu

    path = Path(path)
    label = str(path)
    if not path.is_file():
        raise FMUError(f"SSP file {path} does not exist")
    if not zipfile.is_zipfile(path):
        raise FMUError(f"{path} is not an SSP: not a zip archive")
    members = {name: info for name, is_dir, info in check_archive(path, label, "SSP", unpack_limit, FMUError)
               if not is_dir}
    if "SystemStructure.ssd" not in members:
        raise FMUError(f"{path} is not an SSP: it has no SystemStructure.ssd")
    try:
        with zipfile.ZipFile(path) as archive:
            for name, info in members.items():
                if name.lower().endswith(_XML_SUFFIXES):
                    data = read_member(archive, info, label, error=FMUError)
                    _check_xml(data, label, name)
                    if name == "SystemStructure.ssd":
                        ssd_bytes = data
    except (zipfile.BadZipFile, OSError) as exc:
        raise FMUError(f"{path} is not an SSP: {exc}") from None
    try:
        ssd = read_ssd(str(path), validate=True)
    except Exception as exc:
        raise FMUError(f"{path}: SystemStructure.ssd is not valid SSP 1.0: "
                       f"{show(' '.join(str(exc).split()), 400)}") from None
    start, stop, step = _default_experiment(ssd_bytes, path.name)

    # Everything is checked before anything is written.
    limit = unpack_limit_bytes(unpack_limit, FMUError)
    planned = []
    copied = 0
    for element in ssd.system.elements:
        name = element.name
        if not (isinstance(name, str) and _IDENTIFIER.fullmatch(name)):
            raise FMUError(f"refusing {path}: component name {show(name)} is not an identifier "
                           f"([A-Za-z_][A-Za-z0-9_]*, at most 64 characters)")
        where = f"{path.name}: component {name}"
        if not isinstance(element, Component):
            raise FMUError(f"{where} is a {type(element).__name__}; rover-cosim runs flat systems of FMU components")
        if (element.type or _FMU_TYPE) != _FMU_TYPE or not element.source:
            raise FMUError(f"{where} has type {show(element.type)}; only FMUs ({_FMU_TYPE}) are supported")
        if any(other == name for other, *_ in planned):
            raise FMUError(f"refusing {path}: component name {name} appears twice")
        source = element.source
        if source not in members:
            raise FMUError(f"{where}: source {show(source)} is not a file inside the archive")
        copied += members[source].file_size   # one copy per component, however often a source is named
        if copied > limit:
            raise FMUError(f"refusing {path}: its components' FMUs add up to more than {copied} bytes; the unpack "
                           f"limit is {limit} bytes ({limit / (1 << 20):g} MiB; raise it with --unpack-limit MIB "
                           f"or ${UNPACK_LIMIT_ENV})")
        params = {}
        for binding in element.parameterBindings:
            if binding.prefix:
                raise FMUError(f"{where}: parameter binding prefixes are not supported")
            if binding.parameterMapping:
                raise FMUError(f"{where}: parameter mappings are not supported")
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    params[p.name] = _convert(p, where)
        planned.append((name, source, members[source], params))
    if not planned:
        raise FMUError(f"{path}: its system has no components; rover-cosim runs a system of FMU components")
    # fmpy looks for transformations as ssd:LinearTransformation, the schema has ssc:...: read them here
    transformed = [conn for conn in ElementTree.fromstring(ssd_bytes).iter(f"{{{SSD_NS}}}Connection")
                   if any(child.tag.endswith("Transformation") for child in conn)]
    if transformed:
        c = transformed[0]
        raise FMUError(f"{path.name}: connection {show(c.get('startElement'))}.{show(c.get('startConnector'))} -> "
                       f"{show(c.get('endElement'))}.{show(c.get('endConnector'))}: transformations (linear, "
                       f"mappings) are not supported")
    connections = []
    for c in ssd.system.connections:
        if c.startElement is None or c.endElement is None:
            raise FMUError(f"{path.name}: connection to the system's own connector {show(c.startConnector)} -> "
                           f"{show(c.endConnector)} is not supported; connect components only")
        for element_name, connector in ((c.startElement, c.startConnector), (c.endElement, c.endConnector)):
            if not any(other == element_name for other, *_ in planned):
                raise FMUError(f"{path.name}: a connection names component {show(element_name)}, which the "
                               f"system does not have")
            _variable_name(connector, "connector", f"{path.name}: component {element_name}")
        connections.append((f"{c.startElement}.{c.startConnector}", f"{c.endElement}.{c.endConnector}"))

    folder = Path(tempfile.mkdtemp(prefix="rover_cosim_ssp_"))
    try:
        root = folder.resolve()
        instances = []
        with zipfile.ZipFile(path) as archive:
            for name, source, info, params in planned:
                dest = root / f"{name}.fmu"
                if dest.resolve().parent != root:   # an identifier never leaves the folder; belt and braces
                    raise FMUError(f"refusing {path}: component {name} would be written outside its folder")
                try:
                    write_member(archive, info, dest, label, FMUError)
                except ZIP_ERRORS as exc:
                    raise FMUError(f"{path}: entry {show(source)} is damaged: {show(str(exc), 200)}") from None
                try:
                    read_fmu(dest, unpack_limit)
                except FMUError as exc:   # name the FMU by where it is in the SSP, not by the temporary file
                    raise FMUError(str(exc).replace(str(dest), f"{path}:{source}")) from None
                instances.append(Instance(name, fmu=dest, parameters=params))
        names = [i.name for i in instances]
        order = next((o for o in (FIGURE3_ORDER, FIGURE3_SENSOR_ORDER) if sorted(names) == sorted(o)), tuple(names))
        try:
            diagram = Diagram(instances, tuple(connections), order)
        except ValueError as exc:
            raise FMUError(f"{path.name}: {exc}") from None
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
