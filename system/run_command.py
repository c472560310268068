"""Run one case or SSP system under supervision, keeping its results: the work of `rover-cosim run`.

The simulation runs in a child process (:func:`rover_cosim.supervise.run_supervised`);
with a results file, its rows stream into it (:class:`rover_cosim.outputs.ResultFiles`),
and the CSV and its sidecar are put in place when the run ends, before anything is
said about it.  A run that failed, timed out or was interrupted still returns what it
computed.  Nothing here prints: the command line says what the outcome holds.
"""
import contextlib
from pathlib import Path
from typing import NamedTuple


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
