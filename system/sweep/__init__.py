"""Parameter sweeps: many Figure 3 runs over a grid, in a process pool or on a Dask cluster.

A sweep is the cartesian product of its paths and its grid
(``{"controller.tau": [0.05, 0.1], ...}``), each point a :class:`RunConfig`
built from one base configuration.  :func:`plan` resolves and checks
everything up front and gives every point a *case id*: the SHA-256 of its
full resolved configuration (every parameter value, time scale, steps,
algorithm, rover-cosim version and the FMUs' own SHA-256s).  :func:`run_sweep`
then

* serves points already under ``DIR/cache/<case id>.json`` from there (a rerun
  recomputes nothing; an interrupted sweep continues where it stopped);
* runs the rest in local worker processes (default: one per core) or on
  a Dask cluster.  Each worker process keeps its FMUs loaded across cases
  (:class:`~rover_cosim.components.FMUCache`); Dask workers get the FMU bytes
  shipped to them and write them to their own local directory;
* writes ``DIR/summary.csv``, one row per point in grid order.

The same local pool runs other work too (:func:`run_tasks`): a :class:`Task` is
a top-level function and picklable arguments; ``rover-cosim report`` runs its
cases, figures and continuous references that way.

A point that fails (a parameter an FMU rejects, a run that stops early) is a
row with status ``failed`` and the reason; it never stops the sweep.  Runs are
deterministic, so every backend gives the same summary apart from wall times.

The package is split by concern; every name below is importable from
``rover_cosim.sweep`` as before:

* :mod:`~rover_cosim.sweep.plan`: grids, paths, points, case ids, the case limit;
* :mod:`~rover_cosim.sweep.execute`: one case or Task in this process (the per-process FMU cache);
* :mod:`~rover_cosim.sweep.pool`: the local worker pool;
* :mod:`~rover_cosim.sweep.dask_backend`: the Dask backend;
* :mod:`~rover_cosim.sweep.cache`: reading, checking and writing cache entries;
* :mod:`~rover_cosim.sweep.summary`: rows, summary.csv, the best case;
* :mod:`~rover_cosim.sweep.progress`: the progress line;
* :mod:`~rover_cosim.sweep.lock`: the folder lock;
* :mod:`~rover_cosim.sweep.run`: :func:`run_sweep`, which puts them together, and :func:`sweep_grid`, the
  work of ``rover-cosim sweep`` (checks, plan, run, figures).
"""
from .cache import (COUNT, FINITE, MAX_CACHE_ENTRY, NONNEGATIVE, POSITIVE, PROFILE, SWEEP_CACHE, CacheSchema, Check,
                    check_cache_entry, load_outcome, read_cache_entry)
from .dask_backend import DASK_IN_FLIGHT, dask_cleanup, dask_point
from .execute import Task, close_cache, run_point, run_task, task_context
from .lock import LOCK_NAME, SweepLocked
from .plan import (CASE_COSTS, MAX_CASES, METRICS, STATUSES, TAIL, GridPoints, Plan, Point, case_costs, case_id,
                   parse_grid, parse_paths, plan, plan_each)
from .pool import run_tasks, task_error
from .progress import Progress
from .run import SweepInterrupted, SweepOutcome, run_sweep, sweep_grid
from .summary import Summary, best, best_lines, read_summary, round_off_rows, write_summary

__all__ = [
    # planning
    "METRICS", "TAIL", "STATUSES", "MAX_CASES", "CASE_COSTS", "parse_grid", "parse_paths", "Point", "case_id",
    "case_costs", "GridPoints", "Plan", "plan", "plan_each",
    # running cases and tasks
    "run_point", "close_cache", "Task", "task_context", "run_task", "run_tasks", "task_error",
    "dask_point", "dask_cleanup", "DASK_IN_FLIGHT",
    # the cache
    "MAX_CACHE_ENTRY", "Check", "NONNEGATIVE", "POSITIVE", "FINITE", "COUNT", "PROFILE", "CacheSchema",
    "SWEEP_CACHE", "check_cache_entry", "read_cache_entry", "load_outcome",
    # the sweep and what it writes
    "run_sweep", "sweep_grid", "SweepOutcome", "SweepInterrupted", "SweepLocked", "LOCK_NAME", "Summary",
    "write_summary", "read_summary",
    "best", "best_lines", "round_off_rows", "Progress",
]
# Used from outside the package too: _workers by rover_cosim.report, _fmu_store by the Dask tests.
from .dask_backend import _fmu_store  # noqa: E402,F401
from .pool import _workers  # noqa: E402,F401
