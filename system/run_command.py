"""Run one case or SSP system under supervision, keeping its results: the work of `rover-cosim run`.

The simulation runs in a child process (:func:`rover_cosim.supervise.run_supervised`);
with a results file, its rows stream into it (:class:`rover_cosim.outputs.ResultFiles`),
and the CSV and its sidecar are put in place when the run ends, before anything is
said about it.  A run that failed, timed out or was interrupted still returns what it
computed.  Nothing here prints: notes go to ``log``, and the command line says what the
outcome holds.

:func:`run_config` runs one Figure 3 case (``rover-cosim run``), :func:`run_ssp` an SSP
file (``rover-cosim run --system``); both check the results file, then the FMUs they
were given (:func:`guard_parts`), before anything runs.
"""
import contextlib
from pathlib import Path
from typing import NamedTuple


class CaseOutcome(NamedTuple):
    """What :func:`run_config` ran and what it left."""

    #: rover_cosim.scenario.Case, the resolved configuration that ran.
    case: object
    #: RunOutcome of the supervised run.
    outcome: object


class RunOutcome(NamedTuple):
    """What a supervised run left: its result, metrics and metadata, the CSV written, and why it stopped early."""

    #: rover_cosim.master.RunResult (its rows are in ``written``, not in ``data``).
    result: object
    #: The run's tracking metrics, or None when it has none.
    metrics: object
    #: The sidecar's content.
    metadata: dict
    #: The CSV written (``out``, or the name it went to beside an earlier result), or None.
    written: object
    #: The rover_cosim.master.SimulationFailed of a run that failed, timed out or was interrupted; None when complete.
    failure: object


def results_output(out):
    """The results files for ``out`` (rover_cosim.outputs.ResultFiles, its folder made now), or a null context."""
    from .outputs import ResultFiles, results_file

    if out is None:
        return contextlib.nullcontext()
    results_file(out)
    return ResultFiles(out)


def run_keeping_results(job, out=None, timeout=None, progress=None, stop_signals=None, system=None):
    """Run ``job`` supervised, and put its results in place; a failed run still returns what it computed.

    Parameters
    ----------
    job : rover_cosim.supervise.CaseJob or SystemJob
    out : path, optional
        The results CSV (its sidecar beside it); checked beforehand with
        ``rover_cosim.outputs.results_file(out, create=False)``.
    timeout : float, optional
        Wall-clock seconds the run may take.
    progress : callable, optional
        ``progress(k, n)`` as steps are done, with a ``done()`` method called when the run ends.
    stop_signals : rover_cosim.signals.StopSignals, optional
        The command's signal watch.
    system : path, optional
        The SSP file the job was resolved from; the sidecar names it (``system``, resolved).

    Returns
    -------
    RunOutcome
    """
    from .master import SimulationFailed
    from .supervise import run_supervised

    with results_output(out) as output:
        try:
            result, metrics, metadata = run_supervised(job, timeout=timeout, progress=progress,
                                                       stop_signals=stop_signals, output=output)
            failure = None
        except SimulationFailed as exc:
            result, metrics, metadata, failure = exc.result, exc.metrics, exc.metadata, exc
        finally:
            if progress is not None:
                progress.done()
        if system is not None:
            metadata["system"] = str(Path(system).resolve())
        written = output.finish(metadata) if output is not None else None
    return RunOutcome(result, metrics, metadata, written, failure)


def guard_parts(parts, algorithm="gauss-seidel", export=False, parameters=None, names=None, log=None):
    """Check the FMUs a command was given against their roles (:func:`rover_cosim.contract.guard`).

    Parameters
    ----------
    parts : dict
        instance (= role) -> FMU path, or None where rover-cosim's own is used.
    algorithm : {"gauss-seidel", "jacobi"}
    export : bool
        For an export (the parts are also stepped 1 s in the Figure 3 loop).
    parameters : dict, optional
        instance -> {parameter: value}, set before each part is probed.
    names : dict, optional
        instance -> what to call its FMU in messages (default: its file name).
    log : callable, optional
        ``log(line)``: the check's notes, one line each (nothing when None).

    Raises
    ------
    rover_cosim.errors.FMUError
        A part the contract policy refuses, in one line.
    """
    from .contract import guard

    for note in guard(parts, algorithm=algorithm or "gauss-seidel", export=export, parameters=parameters,
                      names=names, log=log):
        if log is not None:
            log(note)


def instance_sets(sets):
    """A RunConfig's ``{"controller.tau": 0.2}`` as ``{"controller": {"tau": 0.2}}``."""
    grouped = {}
    for key, value in (sets or {}).items():
        inst, _, param = key.partition(".")
        grouped.setdefault(inst, {})[param] = value
    return grouped


def _progress(enabled, stop_time):
    from .progress import RunProgress

    return RunProgress(stop_time) if enabled else None


def _ended(outcome, on_outcome):
    if on_outcome is not None:
        on_outcome(outcome)
    return outcome


def run_config(config, out=None, timeout=None, progress=False, stop_signals=None, log=None, on_outcome=None):
    """Run one Figure 3 case as ``rover-cosim run`` does: checked, supervised, its results kept.

    In this order: ``out`` is checked (its folder is made only when the run
    starts), and must not be the ``config.path`` table; the FMUs given in
    ``config`` are checked against their roles; the case is prepared; the notes
    on it (a ``--guidance`` that reaches no parameter, a time scale the wheels
    cannot follow, a step too coarse for the controller) go to ``log``; then it
    runs in a child process (:func:`run_keeping_results`).

    Parameters
    ----------
    config : rover_cosim.scenario.RunConfig
    out : path, optional
        The results CSV (its JSON sidecar beside it).
    timeout : float, optional
        Wall-clock seconds the run may take.
    progress : bool, optional
        Show the progress on a terminal (:class:`rover_cosim.progress.RunProgress`).
    stop_signals : rover_cosim.signals.StopSignals, optional
        The caller's signal watch.
    log : callable, optional
        ``log(line)`` for every note, in the order above.
    on_outcome : callable, optional
        ``on_outcome(run_outcome)``, called as soon as the run has ended and its
        files are in place (a stop signal raised after that point must not be
        reported as one that left nothing written).

    Returns
    -------
    CaseOutcome
        The case, and the RunOutcome (a run that failed, timed out or was
        interrupted returns too, its ``failure`` set).

    Raises
    ------
    rover_cosim.errors.OutputPathError
        ``out`` cannot be written, or is the path table.
    rover_cosim.errors.ConfigError, rover_cosim.errors.FMUError
        A configuration or an FMU that cannot be run.
    """
    from .outputs import check_out_is_not_the_path, results_file
    from .run_notes import note_coarse_step, note_infeasible_time_scale, note_unused_guidance
    from .scenario import prepare
    from .supervise import CaseJob

    if out is not None:
        out = results_file(out, create=False)
    check_out_is_not_the_path(out, config.path)
    guard_parts({"controller": config.controller, "plant": config.plant}, algorithm=config.algorithm,
                parameters=instance_sets(config.sets), log=log)
    case = prepare(config, log=log)
    for note in (note_unused_guidance(case), note_infeasible_time_scale(case), note_coarse_step(case)):
        if note is not None and log is not None:
            log(note)
    outcome = _ended(run_keeping_results(CaseJob(case), out=out, timeout=timeout,
                                         progress=_progress(progress, case.stop_time), stop_signals=stop_signals),
                     on_outcome)
    return CaseOutcome(case, outcome)


def run_ssp(system, out=None, step=None, stop_time=None, output_interval=None, algorithm="gauss-seidel", sets=None,
            timeout=None, progress=False, stop_signals=None, log=None, on_outcome=None):
    """Run an SSP file as ``rover-cosim run --system`` does: checked, supervised, its results kept.

    In this order: ``out`` is checked; the file is unpacked
    (:func:`rover_cosim.ssp.load_ssp`); its components in Figure 3's roles are
    checked against them; its run settings are resolved with the overrides
    given (:func:`rover_cosim.ssp.resolve_system`); it runs in a child process.

    Parameters
    ----------
    system : path
        The .ssp file.
    out : path, optional
        The results CSV (its JSON sidecar, naming ``system``, beside it).
    step, stop_time, output_interval : float, optional
        Override the file's (default: the file's; the output interval about
        2000 rows).
    algorithm : {"gauss-seidel", "jacobi"}
    sets : dict, optional
        instance -> {parameter: value}, over the file's bindings.
    timeout, progress, stop_signals, log, on_outcome
        As for :func:`run_config` (``on_outcome`` is called before the unpacked
        FMUs are removed).

    Returns
    -------
    RunOutcome

    Raises
    ------
    rover_cosim.errors.OutputPathError, rover_cosim.errors.ConfigError, rover_cosim.errors.FMUError
        ``out`` cannot be written; the file or its settings cannot be run.
    """
    from .contract import ROLES
    from .outputs import results_file
    from .ssp import load_ssp, resolve_system
    from .supervise import SystemJob

    if out is not None:
        out = results_file(out, create=False)
    with load_ssp(system) as loaded:
        parts = {i.name: i.fmu for i in loaded.diagram.instances if i.name in ROLES and i.fmu is not None}
        guard_parts(parts, algorithm=algorithm, parameters=sets, log=log,
                    names={inst: f"(component {inst} of {system})" for inst in parts})
        run = resolve_system(loaded, step=step, stop_time=stop_time, output_interval=output_interval,
                             algorithm=algorithm, sets=sets)
        return _ended(run_keeping_results(SystemJob(run), out=out, timeout=timeout,
                                          progress=_progress(progress, run.stop_time), stop_signals=stop_signals,
                                          system=system), on_outcome)
