"""Write a prepared Figure 3 case as a system file other tools run: OSP or SSP.

Three FMU instances, ``trajectory`` (TrajectorySource.fmu), ``controller`` and
``plant``, joined by :data:`rover_cosim.diagram.FIGURE3_CONNECTIONS` (and a fourth,
``sensor``, between plant and controller when the case has one, joined as the run
joins it, :func:`rover_cosim.scenario.diagram_for`: PoseSensor.fmu by
:data:`~rover_cosim.diagram.FIGURE3_SENSOR_CONNECTIONS`, OdometrySensor.fmu, which
also counts the plant's sprocket angles, by
:data:`~rover_cosim.diagram.FIGURE3_ODOMETRY_CONNECTIONS`), with every
parameter written out explicitly (the resolved values of
:func:`rover_cosim.scenario.prepare`, including the ``--start`` pose and wheel
speeds), so that the file does not depend on the FMUs' defaults.

* OSP (Open Simulation Platform, libcosim): ``DIR/OspSystemStructure.xml`` beside
  copies of the FMUs.  libcosim's ``fixedStep`` algorithm is Jacobi.
* SSP 1.0: ``FILE.ssp``, a zip holding ``SystemStructure.ssd`` (parameters as
  inline ParameterBindings, the step in libcosim's ``com.opensimulationplatform``
  DefaultExperiment annotation and in OMSimulator's ``org.openmodelica`` system
  annotation) and the FMUs under ``resources/``.  Its model name is an
  identifier, as OMSimulator requires.

Both formats describe a fixed-step Jacobi co-simulation (libcosim's
``fixedStep``, OMSimulator's ``oms-ma`` fixed-step master); neither has a place
for an output interval.

libcosim counts time in integer nanoseconds, so the step and the stop time must
be whole numbers of nanoseconds; :func:`system_for` refuses anything else.

A case whose path is a FILE.csv path table gets a TrajectorySource FMU built
for it, with the table in its resources (``build_fmus.build_table``); its only
parameter is ``time_scale``.
"""
import hashlib
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, indent, tostring

from rover_models.trajectories import PATH_NAMES

from .components import read_fmu
from .diagram import FIGURE3_CONNECTIONS, split_port
from .scenario import SENSOR, ConfigError, diagram_for, ensure_fmus

FORMATS = ("osp", "ssp")
#: Instance name -> FMU model identifier of the trajectory source.
TRAJECTORY_FMU = "TrajectorySource"

OSP_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSPA_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
#: The annotation type libcosim reads for the fixed step of an SSP.
OSP_ANNOTATION = "com.opensimulationplatform"
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
#: The system annotation without which OMSimulator takes the system for a TLM system.
OMS_ANNOTATION = "org.openmodelica"
#: The SSD's model name: OMSimulator requires an identifier, ^[a-zA-Z][a-zA-Z0-9_]*$.
MODEL_NAME = "rover_cosim_figure3"
SYSTEM_NAME = "figure3"


@dataclass
class SystemSpec:
    """A Figure 3 system ready to be written: instances, typed parameters, connections, timing.

    ``instances`` maps instance name -> (FMU path, {parameter: (type, value)}),
    in the order trajectory, controller, plant (then sensor, if any).
    """

    instances: dict
    connections: tuple
    start_time: float
    stop_time: float
    step: float


def _whole_nanoseconds(name, value):
    ns = round(value * 1e9)
    if ns < 1 or abs(ns * 1e-9 - value) > 1e-12 * max(1.0, abs(value)):
        raise ConfigError(f"{name} = {value!r} s is out of range for export: libcosim counts time in integer "
                          f"nanoseconds, so it must be a whole number of ns (e.g. {max(ns, 1) * 1e-9:.9g})")
    return ns


def _typed(fmu_path, values):
    md = read_fmu(fmu_path)
    types = {v.name: v.type for v in md.modelVariables if v.causality == "parameter"}
    out = {}
    for name, value in values.items():
        kind = types.get(name)
        if kind is None:
            raise ConfigError(f"{fmu_path}: has no parameter {name!r}")
        out[name] = (kind, int(value) if kind in ("Integer", "Enumeration") else
                     bool(value) if kind == "Boolean" else str(value) if kind == "String" else float(value))
    return out


def table_source(path_file, out_dir, log=None):
    """TrajectorySource.fmu with the table of ``path_file`` (a scenario.PathFile) in its resources, built in ``out_dir``.

    The file is read again and must still have the SHA-256 the case was prepared with.
    """
    from rover_cosim_build.build_fmus import build_table

    try:
        data = Path(path_file.file).read_bytes()
    except OSError as exc:
        raise ConfigError(f"path file {path_file.name} cannot be read again: {exc.strerror or exc}") from None
    if hashlib.sha256(data).hexdigest() != path_file.sha256:
        raise ConfigError(f"path file {path_file.name} changed while the export was prepared (SHA-256 "
                          f"{path_file.sha256} before); run the export again")
    table = Path(out_dir) / "table.csv"
    table.write_bytes(data)
    return build_table(table, Path(out_dir) / "fmu", log=log)


def system_for(case, trajectory_fmu=None, build_dir=None):
    """The :class:`SystemSpec` of a prepared case.

    ``trajectory_fmu`` defaults to build/fmus/TrajectorySource.fmu, built if
    missing or out of date.  A case with a path table gets a TrajectorySource
    built with it in ``build_dir`` (a folder the caller keeps until the FMU is
    written out, then deletes), and refuses ``trajectory_fmu``.
    """
    from .scenario import DEFAULT_FMU_DIR

    _whole_nanoseconds("step", case.config.step)
    _whole_nanoseconds("stop time", case.stop_time)
    if case.path_file is not None:
        if trajectory_fmu is not None:
            raise ConfigError(f"--trajectory cannot be combined with the path table {case.path_file.name}: export "
                              f"builds the TrajectorySource FMU with that table in its resources")
        if build_dir is None:
            raise ConfigError("a path table's TrajectorySource needs a build folder (system_for(..., build_dir=))")
        source = table_source(case.path_file, build_dir)
        return _spec(case, source, {"time_scale": case.time_scale})
    if trajectory_fmu is None:
        source = ensure_fmus(DEFAULT_FMU_DIR, names=(TRAJECTORY_FMU,))[TRAJECTORY_FMU]
    else:
        from .scenario import built_if_ours
        source = built_if_ours(trajectory_fmu)
    md = read_fmu(source)
    missing = [p for p in ("path", "time_scale") if p not in {v.name for v in md.modelVariables}]
    if missing:
        raise ConfigError(f"trajectory FMU {source} lacks the parameters {', '.join(missing)} of TrajectorySource")
    return _spec(case, source, {"path": PATH_NAMES[case.config.path], "time_scale": case.time_scale})


def _spec(case, source, trajectory_parameters):
    instances = {
        "trajectory": (source, _typed(source, trajectory_parameters)),
        "controller": (case.fmus["controller"], _typed(case.fmus["controller"], case.parameters["controller"])),
        "plant": (case.fmus["plant"], _typed(case.fmus["plant"], case.parameters["plant"])),
    }
    connections = FIGURE3_CONNECTIONS
    if SENSOR in case.fmus:
        instances[SENSOR] = (case.fmus[SENSOR], _typed(case.fmus[SENSOR], case.parameters[SENSOR]))
        connections = diagram_for(case).connections   # the pose sensor's, or the odometry's with the angles
    names = [Path(fmu).name for fmu, _ in instances.values()]
    if len(set(names)) != len(names):
        raise ConfigError(f"FMU file names must differ to sit side by side in the export, got "
                          f"{', '.join(f'{i}: {Path(f)}' for i, (f, _) in instances.items())}")
    return SystemSpec(instances, connections, 0.0, case.stop_time, case.config.step)


def _value(kind, value):
    if kind == "Real":
        return repr(float(value))   # shortest string that reads back to the same double
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "String":
        return str(value)
    return str(int(value))


def _xml(root):
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8") + b"\n"


# -- OSP -------------------------------------------------------------------------

def osp_xml(spec, sources):
    """OspSystemStructure.xml as bytes; ``sources`` maps instance -> FMU file name relative to the file."""
    root = Element("OspSystemStructure", xmlns=OSP_NS, version="0.1")
    SubElement(root, "StartTime").text = repr(spec.start_time)
    SubElement(root, "BaseStepSize").text = repr(spec.step)
    SubElement(root, "Algorithm").text = "fixedStep"   # required by libcosim beside BaseStepSize
    sims = SubElement(root, "Simulators")
    for name, (_, params) in spec.instances.items():
        sim = SubElement(sims, "Simulator", name=name, source=sources[name])
        if params:
            values = SubElement(sim, "InitialValues")
            for pname, (kind, value) in params.items():
                SubElement(SubElement(values, "InitialValue", variable=pname), kind, value=_value(kind, value))
    conns = SubElement(root, "Connections")
    for src, dst in spec.connections:
        conn = SubElement(conns, "VariableConnection")
        for port in (src, dst):
            inst, var = split_port(port)
            SubElement(conn, "Variable", simulator=inst, name=var)
    return _xml(root)


def write_osp(spec, out_dir):
    """Write ``out_dir/OspSystemStructure.xml`` and copy the FMUs beside it; return the XML path.

    Every file is written whole under a temporary name and renamed into place
    (rover_cosim.outputs.NewFile): a link planted at any of the names is replaced,
    never written through.
    """
    from .outputs import atomic_file, write_atomic

    out_dir = Path(out_dir)
    sources = {}
    for name, (fmu, _) in spec.instances.items():
        dest = out_dir / Path(fmu).name
        if not _same_file(fmu, dest):
            with open(fmu, "rb") as src, atomic_file(dest, "wb") as out:
                shutil.copyfileobj(src, out, 1 << 20)
        sources[name] = dest.name
    return write_atomic(out_dir / "OspSystemStructure.xml", osp_xml(spec, sources))


def _same_file(a, b):
    """Whether ``b`` is the file ``a`` itself (an export into the FMUs' own folder), not a link to it."""
    try:
        sa, sb = Path(a).stat(), Path(b).lstat()
    except OSError:
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


# -- SSP -------------------------------------------------------------------------

def _q(ns, tag):
    return f"{{{ns}}}{tag}"


def ssd_xml(spec, sources, name=MODEL_NAME):
    """SystemStructure.ssd (SSP 1.0) as bytes; ``sources`` maps instance -> path inside the archive.

    The prefixes are the conventional ssd/ssc/ssv/osp/oms: libcosim's parser
    looks elements up by prefixed name.
    """
    from xml.etree.ElementTree import register_namespace

    for prefix, ns in (("ssd", SSD_NS), ("ssc", SSC_NS), ("ssv", SSV_NS), ("osp", OSPA_NS), ("oms", OMS_NS)):
        register_namespace(prefix, ns)
    ssd, ssc, ssv = (lambda t: _q(SSD_NS, t)), (lambda t: _q(SSC_NS, t)), (lambda t: _q(SSV_NS, t))

    # Connector kinds and types: from the connections and each FMU's model description.
    ports = {inst: {} for inst in spec.instances}
    for src, dst in spec.connections:
        for port, kind in ((src, "output"), (dst, "input")):
            inst, var = split_port(port)
            ports[inst][var] = kind
    definitions = _unit_definitions(spec)
    units = set()

    def unit_of(var):
        """The variable's unit, if a reader can check it (its definition goes into ssd:Units); else None."""
        from .ssp import variable_unit

        unit = variable_unit(var)
        return unit if unit in definitions else None

    root = Element(ssd("SystemStructureDescription"), version="1.0", name=name)
    system = SubElement(root, ssd("System"), name=SYSTEM_NAME)
    elements = SubElement(system, ssd("Elements"))
    for inst, (fmu, params) in spec.instances.items():
        md = read_fmu(fmu)
        variables = {v.name: v for v in md.modelVariables}
        comp = SubElement(elements, ssd("Component"), name=inst, source=sources[inst],
                          type="application/x-fmu-sharedlibrary")
        connectors = SubElement(comp, ssd("Connectors"))
        for var in (v for v in md.modelVariables if v.name in ports[inst]):
            conn = SubElement(connectors, ssd("Connector"), name=var.name, kind=ports[inst][var.name])
            attrs = {"unit": unit_of(var)} if var.type == "Real" and unit_of(var) else {}
            units.update(attrs.values())
            SubElement(conn, ssc(var.type), attrs)
        if params:
            binding = SubElement(SubElement(comp, ssd("ParameterBindings")), ssd("ParameterBinding"))
            pset = SubElement(SubElement(binding, ssd("ParameterValues")), ssv("ParameterSet"),
                              version="1.0", name=f"{inst} parameters")
            plist = SubElement(pset, ssv("Parameters"))
            for pname, (kind, value) in params.items():
                attrs = {"value": _value(kind, value)}
                if kind == "Real" and unit_of(variables[pname]):
                    attrs["unit"] = unit_of(variables[pname])
                    units.add(attrs["unit"])
                SubElement(SubElement(plist, ssv("Parameter"), name=pname), ssv(kind), attrs)
    conns = SubElement(system, ssd("Connections"))
    for src, dst in spec.connections:
        si, sp = split_port(src)
        di, dp = split_port(dst)
        SubElement(conns, ssd("Connection"), startElement=si, startConnector=sp, endElement=di, endConnector=dp)
    # OMSimulator: a weakly coupled (co-simulation) system with its fixed-step master
    oms = SubElement(SubElement(system, ssd("Annotations")), ssc("Annotation"), type=OMS_ANNOTATION)
    info = SubElement(SubElement(oms, _q(OMS_NS, "Annotations")), _q(OMS_NS, "SimulationInformation"))
    SubElement(info, _q(OMS_NS, "FixedStepMaster"), description="oms-ma", stepSize=repr(spec.step),
               absoluteTolerance="0.0001", relativeTolerance="0.0001")

    if units:
        from .ssp import BASE_UNITS

        unit_defs = SubElement(root, ssd("Units"))
        for unit in sorted(units):
            u = SubElement(unit_defs, ssc("Unit"), name=unit)
            d = definitions[unit]
            attrs = {b: str(e) for b, e in zip(BASE_UNITS, d.exponents) if e}
            if d.factor != 1:
                attrs["factor"] = repr(d.factor)
            if d.offset != 0:
                attrs["offset"] = repr(d.offset)
            SubElement(u, ssc("BaseUnit"), attrs)
    experiment = SubElement(root, ssd("DefaultExperiment"), startTime=repr(spec.start_time),
                            stopTime=repr(spec.stop_time))
    annotations = SubElement(experiment, ssd("Annotations"))
    osp = SubElement(annotations, ssc("Annotation"), type=OSP_ANNOTATION)
    SubElement(SubElement(osp, _q(OSPA_NS, "Algorithm")), _q(OSPA_NS, "FixedStepAlgorithm"),
               baseStepSize=repr(spec.step))
    return _xml(root)


def write_ssp(spec, out_file):
    """Write an SSP archive: SystemStructure.ssd plus resources/<FMU>.fmu; return its path.

    The archive is written whole under a temporary name and renamed into place
    (rover_cosim.outputs.NewFile; zipfile is given the open file, never a path).
    """
    from .outputs import atomic_file

    out_file = Path(out_file)
    sources = {name: f"resources/{Path(fmu).name}" for name, (fmu, _) in spec.instances.items()}
    entries = {"SystemStructure.ssd": ssd_xml(spec, sources)}
    for name, (fmu, _) in spec.instances.items():
        entries[sources[name]] = Path(fmu).read_bytes()
    with atomic_file(out_file, "wb") as f, zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as archive:
        for entry in sorted(entries):
            info = zipfile.ZipInfo(entry, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            info.create_system = 3
            archive.writestr(info, entries[entry])
    return out_file


def _unit_definitions(spec):
    """{unit name: UnitDef} for every unit the FMUs define (their UnitDefinitions; rover-cosim's own table after).

    A unit no FMU defines is left out of the SSD (and so is the ``unit`` attribute
    that would name it): the file names only units a reader can check.  Two FMUs
    that define one name differently are refused.
    """
    from rover_fmi import UNITS

    from .ssp import BASE_UNITS, UnitDef, fmu_units

    found, where = {}, {}
    for inst, (fmu, _) in spec.instances.items():
        for name, unit in fmu_units(read_fmu(fmu)).items():
            if name in found and found[name] != unit:
                raise ConfigError(f"unit {name!r} means {found[name].dimension()} x {found[name].factor:g} in "
                                  f"{where[name]} and {unit.dimension()} x {unit.factor:g} in {Path(fmu).name}; "
                                  f"the export cannot define it once")
            found.setdefault(name, unit)
            where.setdefault(name, Path(fmu).name)
    for name, exponents in UNITS.items():
        found.setdefault(name, UnitDef(name, tuple(exponents.get(b, 0) for b in BASE_UNITS)))
    return found


def export(case, fmt, out, trajectory_fmu=None):
    """Write ``case`` as ``fmt`` ('osp': a folder, 'ssp': a .ssp file); return the written path."""
    if fmt not in FORMATS:
        raise ConfigError(f"export format {fmt!r} is unknown: must be one of {', '.join(FORMATS)}")
    with tempfile.TemporaryDirectory(prefix="rover_cosim_export_") as build_dir:
        spec = system_for(case, trajectory_fmu, build_dir=build_dir)
        return write_osp(spec, out) if fmt == "osp" else write_ssp(spec, out)


def export_case(config, fmt, out, trajectory_fmu=None, log=None):
    """Write the Figure 3 run ``config`` describes as ``rover-cosim export`` does: checked, then written.

    In this order: the configuration must be one the files can describe (Jacobi,
    no output interval); ``out`` must suit ``fmt`` (a folder for 'osp', a
    FILE.ssp for 'ssp'), and is checked without being made; the FMUs given are
    checked against their roles and stepped 1 s in the Figure 3 loop
    (:func:`rover_cosim.run_command.guard_parts`); the case is prepared; a note
    on a ``--guidance`` that reaches no parameter goes to ``log``; then the
    system is written (:func:`export`).

    Parameters
    ----------
    config : rover_cosim.scenario.RunConfig
        Its ``algorithm`` must be "jacobi" and its ``output_interval`` None.
    fmt : {"osp", "ssp"}
    out : path
        The folder (osp) or the .ssp file (ssp) to write.
    trajectory_fmu : path, optional
        The trajectory source FMU (default: build/fmus/TrajectorySource.fmu, built if missing).
    log : callable, optional
        ``log(line)`` for the notes, one line each.

    Returns
    -------
    (pathlib.Path, rover_cosim.scenario.Case)
        The path written, and the case it describes.

    Raises
    ------
    rover_cosim.errors.ConfigError
        A configuration neither format can describe, or that cannot be prepared.
    rover_cosim.errors.OutputPathError
        ``out`` does not suit ``fmt``, or cannot be written.
    rover_cosim.errors.FMUError
        An FMU the contract policy refuses for an export.
    """
    from .errors import OutputPathError
    from .outputs import output_folder, results_file
    from .run_command import guard_parts, instance_sets
    from .run_notes import note_unused_guidance
    from .scenario import prepare

    if config.algorithm != "jacobi":
        raise ConfigError(f"rover-cosim export: --algorithm {config.algorithm} cannot be written: OSP and SSP "
                          f"describe a fixed-step Jacobi co-simulation (libcosim's fixedStep, OMSimulator's oms-ma); "
                          f"omit --algorithm, or give jacobi")
    if config.output_interval is not None:
        raise ConfigError("rover-cosim export: --output-interval cannot be written: neither OSP nor SSP has a place "
                          "for it (the tool that runs the file chooses what it records); omit it")
    out = Path(out)
    if fmt == "osp" and out.suffix != ".ssp":
        output_folder(out, create=False)
    elif fmt == "ssp" and out.suffix == ".ssp":
        results_file(out, sidecar=False, create=False)
    if fmt == "osp" and out.suffix == ".ssp":
        raise OutputPathError(f"rover-cosim export: --out {out}: --format osp writes a folder, and this name ends in "
                              f".ssp; give a folder name, or --format ssp for an SSP archive")
    if fmt == "ssp" and out.suffix != ".ssp":
        raise OutputPathError(f"rover-cosim export: --out {out} must be a FILE.ssp for --format ssp")
    if fmt == "osp" and out.exists() and not out.is_dir():
        raise OutputPathError(f"rover-cosim export: --out {out} must be a folder for --format osp")
    guard_parts({"controller": config.controller, "plant": config.plant, "trajectory": trajectory_fmu},
                algorithm=config.algorithm, export=True, parameters=instance_sets(config.sets), log=log)
    case = prepare(config, log=log)
    note = note_unused_guidance(case)
    if note is not None and log is not None:
        log(note)
    return export(case, fmt, out, trajectory_fmu=trajectory_fmu), case
