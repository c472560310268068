"""Running a sweep: :func:`run_sweep` serves cached points, runs the rest on a backend, writes the summary;
:func:`sweep_grid` is the work of ``rover-cosim sweep``: it checks, plans, runs and draws."""
import contextlib
import os
import signal
import threading
from pathlib import Path
from typing import NamedTuple

from ..results import write_results
from .cache import SWEEP_CACHE, _write_json, check_cache_entry
from .dask_backend import _run_dask
from .lock import _locked
from .pool import _run_pool, _workers
from .progress import Progress
from .summary import Summary, _row, write_summary


class SweepInterrupted(Exception):
    """A stop request: ``.summary`` holds the rows finished so far (all of them cached).

    ``.signum`` is the signal that stopped it (SIGINT when only the run saw one).
    """

    def __init__(self, message, summary, signum=signal.SIGINT):
        super().__init__(message)
        self.summary = summary
        self.signum = signum


def run_sweep(plan_, out_dir, workers=None, dask=None, keep_results=False, client=None, progress=True,
              timeout=None, stop_signals=None, schema=None, log=None):
    """Run every point of ``plan_`` not yet cached under ``out_dir``; write ``out_dir/summary.csv``.

    Parameters
    ----------
    workers : int, optional
        Local processes (default: every core); each a child process.  With
        ``dask="local"``, the number of LocalCluster workers.
    dask : str, optional
        A Dask scheduler address, or "local" for a LocalCluster of ``workers``.
    client : distributed.Client, optional
        Use this client instead of connecting (its cluster is left running).
    timeout : float, optional
        Wall-clock seconds per case; a case that takes longer is a failed row.
    progress : bool, optional
        Tell the progress on stderr (:class:`~rover_cosim.sweep.progress.Progress`): on a terminal a line
        rewritten with the time left, else a plain line every
        :data:`~rover_cosim.sweep.progress.PLAIN_INTERVAL` seconds.
    stop_signals : rover_cosim.signals.StopSignals, optional
        Stop requests (the CLI's); without one, Ctrl-C in this process stops the sweep too.
    schema : CacheSchema, optional
        What the caller will read from the cache (default :data:`SWEEP_CACHE`); an
        entry that does not hold it is run again.
    log : callable, optional
        ``log(line)``: one note when cache entries were damaged and are run again.

    Returns
    -------
    Summary

    Raises
    ------
    SweepInterrupted
        On a stop request, after writing the summary of the cases finished so far.
    SweepLocked
        Another sweep is writing into ``out_dir``.
    """
    from ..outputs import open_folder

    out_dir = Path(out_dir)
    cache_dir, results_dir = out_dir / "cache", out_dir / "results"
    os.close(open_folder(cache_dir, root=out_dir))   # made if missing; a planted link there is refused
    with _locked(out_dir):
        return _run_sweep(plan_, out_dir, cache_dir, results_dir, workers, dask, keep_results, client, progress,
                          timeout, stop_signals, schema or SWEEP_CACHE, log)


def _run_sweep(plan_, out_dir, cache_dir, results_dir, workers, dask, keep_results, client, progress, timeout,
               stop_signals, schema, log):
    from ..signals import Interrupted, describe, stop_arrives
    damaged = []

    workers = _workers(workers)
    rows = {}
    bar = Progress(len(plan_.points), workers=min(workers, max(len(plan_.points), 1))) if progress else None
    counts = {"cached": 0, "refused": 0}
    running = {}      # index -> point, sent to a backend and not finished
    signals_ = {"stop": stop_signals}

    def todo():
        """The points to run, read from the plan as the backend asks for them; cached ones become rows."""
        for point in plan_.points:
            stop = signals_["stop"]
            if stop is not None and stop.requested:
                return
            if point.case is None:
                rows[point.index] = _row(point, {"status": "failed", "reason": point.error, "wall_time_s": 0.0})
                counts["refused"] += 1
            else:
                stored, why = check_cache_entry(cache_dir / f"{point.case_id}.json", point, schema)
                if stored is None and why != "missing":
                    damaged.append((point.case_id, why))
                row = _row(point, stored) if stored is not None else None
                if row is None or (keep_results and row["status"] == "complete"
                                   and not (results_dir / f"{point.case_id}.csv").is_file()):
                    # missing or damaged (run it, and write the entry afresh), or cached without the
                    # results that are wanted now
                    running[point.index] = point
                    yield point
                    continue
                rows[point.index] = row
                counts["cached"] += 1
            if bar:
                bar.update(rows[point.index]["status"], cached=point.case is not None)

    def note_damaged():
        """One note for the cache entries that did not hold what this reader reads (they ran again)."""
        if damaged and log is not None:
            case_id, why = damaged[0]
            more = f" (and {len(damaged) - 1} more)" if len(damaged) > 1 else ""
            log(f"note: {len(damaged)} cache entr{'ies' if len(damaged) > 1 else 'y'} in {cache_dir}/ did not hold "
                f"what the {schema.name} reads (e.g. {case_id[:16]}....json: {why}){more}; running "
                f"{'them' if len(damaged) > 1 else 'it'} again")
            damaged.clear()

    def finish(index, outcome):
        point = running.pop(index)
        if keep_results and "data" in outcome:
            target = results_dir / f"{point.case_id}.csv"
            meta = outcome["metadata"]
            here = {plan_.digests[label]: path for label, path in plan_.fmus.items()}
            for entry in meta["fmus"].values():      # where the FMUs are here, not on a worker
                entry["path"] = str(Path(here.get(entry["sha256"], entry["path"])).resolve())
            write_results(target, outcome["columns"], outcome["data"], meta, root=out_dir)
        if not outcome.get("transient"):
            _write_json(cache_dir / f"{point.case_id}.json",
                        {k: outcome.get(k) for k in ("status", "reason", "wall_time_s", "cpu_time_s", "metrics")}
                        | {"coords": point.coords}
                        | ({"path_table": point.case.path_file.record()} if getattr(point.case, "path_file", None)
                           else {}), root=out_dir)
        rows[index] = _row(point, outcome)
        if bar:
            bar.update(rows[index]["status"], wall_time=outcome["wall_time_s"])

    def summary():
        note_damaged()
        ordered = [rows[i] for i in sorted(rows)]
        path = write_summary(out_dir / "summary.csv", plan_.columns, ordered, root=out_dir)
        return Summary(plan_.columns, ordered, len(rows) - counts["cached"] - counts["refused"], counts["cached"],
                       path)

    interrupted = False
    signum = None
    own_signals = None
    if stop_signals is None and threading.current_thread() is threading.main_thread():
        from ..signals import StopSignals
        own_signals = stop_signals = signals_["stop"] = StopSignals().__enter__()
    try:
        if dask is not None or client is not None:
            stream = _run_dask(todo(), keep_results, plan_, dask, workers, client=client, timeout=timeout,
                               stop_signals=stop_signals)
        else:
            # Even one worker is a child process: a case that crashes it cannot take the sweep along.
            stream = _run_pool(((p.index, p.case) for p in todo()), keep_results, min(workers, len(plan_.points)),
                               timeout=timeout, stop_signals=stop_signals)
        with contextlib.closing(stream):
            for index, outcome in stream:
                if outcome["status"] == "interrupted":   # a signal reached the run itself: never cached
                    interrupted = True
                    running.pop(index, None)
                    continue
                # a case that finished is kept: a stop while its results and cache entry are written is
                # recorded, and acted on when the backend next waits
                with stop_signals.deferred() if stop_signals is not None else contextlib.nullcontext():
                    finish(index, outcome)
        interrupted = interrupted or (stop_signals is not None and stop_signals.requested)
    except Interrupted as exc:    # raised where the sweep was (the command line's StopSignals)
        interrupted, signum = True, exc.signum
    except Exception:
        # A stop to the whole process group also reaches the backend's workers, and the backend can fail of
        # that (a LocalCluster's worker gone mid-call) before this process reads its own signal: then the
        # failure is the stop, and the cases finished so far are summarised like any stop's.
        if not stop_arrives(stop_signals):
            raise
        interrupted = True
    finally:
        if own_signals is not None:
            own_signals.__exit__(None, None, None)
        if bar:
            bar.close()
    if interrupted:
        if signum is None:
            signum = stop_signals.first if stop_signals is not None and stop_signals.requested else signal.SIGINT
        s = summary()
        raise SweepInterrupted(f"interrupted ({describe(signum)}): {len(s.rows)} of {len(plan_.points)} cases done "
                               f"and cached in {out_dir}; run the same command again to continue", s, signum)
    return summary()


class SweepOutcome(NamedTuple):
    """What :func:`sweep_grid` ran and wrote."""

    #: Summary of every case (rows in grid order, summary.csv's path).
    summary: Summary
    #: The Plan that was run.
    plan: object
    #: The figures drawn (DIR/errors.png), or [] without plots.
    plots: list


def sweep_grid(base, paths, grid, out_dir, workers=None, dask=None, keep_results=False, timeout=None, max_cases=None,
               plots=True, stop_signals=None, log=None, announce=False):
    """Run a sweep as ``rover-cosim sweep`` does: checked, planned, run, summarised and drawn.

    In this order: ``out_dir`` is checked (made once the plan holds); the FMUs
    ``base`` names are checked against their roles
    (:func:`rover_cosim.run_command.guard_parts`); the sweep is planned
    (:func:`~rover_cosim.sweep.plan.plan`); with ``announce``, one line says how
    many cases run where; the cases run (:func:`run_sweep`, which writes
    ``out_dir/summary.csv`` and the cache); then ``out_dir/errors.png`` is drawn
    (:func:`rover_cosim.sweep_plots.plot_summary`) unless ``plots`` is False.

    Parameters
    ----------
    base : rover_cosim.scenario.RunConfig
        What every case shares.
    paths : list of str
        Paths I, II, III or FILE.csv path tables.
    grid : dict
        ``{"INSTANCE.PARAM": [values]}``, swept as a cartesian product with ``paths``.
    out_dir : path
    workers, dask, keep_results, timeout
        As for :func:`run_sweep`.
    max_cases : int, optional
        Refuse a sweep of more cases (default :data:`~rover_cosim.sweep.plan.MAX_CASES`).
    plots : bool, optional
        Draw the figures (not after a stop).
    stop_signals : rover_cosim.signals.StopSignals, optional
    log : callable, optional
        ``log(line)``: notes and the progress of builds and checks.
    announce : bool, optional
        Log the number of cases and where they run, before they start.

    Returns
    -------
    SweepOutcome

    Raises
    ------
    SweepInterrupted
        On a stop request, after writing the summary of the cases finished (no figures are drawn).
    rover_cosim.errors.ConfigError, rover_cosim.errors.FMUError, rover_cosim.errors.OutputPathError
        A sweep that cannot be run, before anything runs.
    """
    from ..outputs import output_folder
    from ..run_command import guard_parts, instance_sets
    from .plan import plan

    output_folder(out_dir, create=False)   # made by run_sweep, once the plan holds
    guard_parts({"controller": base.controller, "plant": base.plant}, algorithm=base.algorithm,
                parameters=instance_sets(base.sets), log=log)
    kwargs = {"max_cases": max_cases} if max_cases is not None else {}
    sweep_plan = plan(base, paths, grid, log=log, **kwargs)
    if announce and log is not None:
        where = f"Dask {dask}" if dask else f"{workers or len(os.sched_getaffinity(0))} local workers"
        n = len(sweep_plan.points)
        log(f"{n} case{'s' if n != 1 else ''} ({' x '.join(str(len(v)) for v in [paths, *grid.values()])}) "
            f"on {where}, into {out_dir}/")
    result = run_sweep(sweep_plan, out_dir, workers=workers, dask=dask, keep_results=keep_results, timeout=timeout,
                       stop_signals=stop_signals, log=log)
    if plots:
        from ..sweep_plots import plot_summary
        pngs = plot_summary(result.rows, sweep_plan, out_dir)
    else:
        pngs = []
    return SweepOutcome(result, sweep_plan, pngs)
