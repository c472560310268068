"""The Dask backend: FMU shipping and checking on the workers, the client, and cleanup.

Named ``dask_backend`` so that it can never be mistaken for the ``dask``
package itself.  ``distributed`` is imported only when a Dask sweep runs.
"""
import contextlib
import hashlib
import itertools
import os
import re
import shutil
import signal
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

from .. import __version__
from ..components import FMUError
from ..results import sha256, write_atomic
from ..scenario import ConfigError
from ..signals import stop_arrives
from .execute import _LOCK, _STATE, _VERIFIED, _quiet_fmus, close_cache, run_point


def _fmu_store(dask_worker=None):
    """This process's folder for shipped FMUs: the Dask worker's own directory, else a private temporary one.

    In a task the worker is found with ``get_worker()``; a function run with
    ``client.run`` is handed it as ``dask_worker`` (get_worker() fails there).
    """
    if dask_worker is None:
        try:
            from distributed import get_worker
            dask_worker = get_worker()
        except (ImportError, ValueError, AttributeError):
            dask_worker = None
    if dask_worker is not None:
        return Path(dask_worker.local_directory) / "rover_cosim_fmus"
    if _STATE.get("store") is None:
        _STATE["store"] = Path(tempfile.mkdtemp(prefix="rover_cosim_fmus_"))
    return _STATE["store"]


def _materialize(digest, name, blob):
    """Write shipped FMU bytes to this worker's store (once per SHA-256); return the path.

    The file is read back and checked against ``digest`` once per process,
    whoever wrote it: a store is a folder on disk, and what is in it is not trusted.
    """
    if hashlib.sha256(blob).hexdigest() != digest:
        raise FMUError(f"{name}: the bytes shipped to this worker do not have SHA-256 {digest}")
    if not re.fullmatch(r"[0-9a-f]{64}", digest) or Path(name).name != name or name in ("", ".", ".."):
        raise FMUError(f"refusing shipped FMU {name!r} ({digest}): not a plain file name and SHA-256")
    path = _fmu_store() / digest / name
    if path in _VERIFIED and path.is_file():
        return path
    if not (path.is_file() and not path.is_symlink() and sha256(path) == digest):
        write_atomic(path, blob, root=_fmu_store())
    _VERIFIED.add(path)
    return path


def _unpack_in_worker_directory():
    """FMUs a Dask worker unpacks go into that worker's own directory, which Dask deletes with the worker.

    (A worker killed while it runs a case, say when a sweep is stopped, cannot
    delete them itself; they would stay in the machine's temporary folder.)
    """
    try:
        from distributed import get_worker
        folder = Path(get_worker().local_directory) / "rover_cosim_unpacked"
    except (ImportError, ValueError, AttributeError):
        return
    folder.mkdir(parents=True, exist_ok=True)
    tempfile.tempdir = str(folder)


def dask_point(case, shipped, keep_results=False, version=__version__, timeout=None):
    """Dask task: ``shipped`` maps a label -> (SHA-256, file name, FMU bytes), every FMU of the sweep.

    The labels are instance names (:func:`plan`), or file names when the
    cases differ in their FMUs (:func:`plan_each`): then each instance gets
    the FMU with its SHA-256 in ``case.fmu_digests``.
    """
    _quiet_fmus()
    _STATE["timeout"] = timeout
    if version != __version__:
        return {"status": "failed", "reason": f"the Dask worker runs rover-cosim {__version__}, the sweep {version}",
                "wall_time_s": 0.0, "metrics": None}
    with _LOCK:   # not while another sweep's dask_cleanup deletes the store
        try:
            _unpack_in_worker_directory()
            stored = {label: _materialize(digest, name, blob) for label, (digest, name, blob) in shipped.items()}
            if case.fmu_digests:
                by_digest = {digest: stored[label] for label, (digest, _, _) in shipped.items()}
                missing = sorted(set(case.fmu_digests.values()) - set(by_digest))
                if missing:
                    raise FMUError(f"the FMUs with SHA-256 {', '.join(missing)} were not shipped to this worker")
                fmus = {inst: by_digest[digest] for inst, digest in case.fmu_digests.items()}
            else:
                fmus = stored
        except (FMUError, OSError) as exc:
            return {"status": "failed", "reason": str(exc), "wall_time_s": 0.0, "metrics": None}
        return run_point(replace(case, fmus=fmus), keep_results)


def dask_cleanup(dask_worker=None):
    """Run on every Dask worker after a sweep (``client.run``): unload the FMUs, delete the shipped files.

    A sweep still running on the same cluster loses nothing but time: its next
    case writes its FMUs again and reloads them.
    """
    if not _LOCK.acquire(timeout=5):   # a case still runs here (its FMU call may never return): next time
        return
    try:
        close_cache()
        shutil.rmtree(_fmu_store(dask_worker), ignore_errors=True)
        _VERIFIED.clear()
        _STATE["store"] = None
    finally:
        _LOCK.release()


def _outcome(exception, result):
    exc = exception()
    if exc is not None:  # a worker that died, or a bug: a failed row, never cached
        return {"status": "failed", "reason": f"worker error: {type(exc).__name__}: {exc}",
                "wall_time_s": float("nan"), "metrics": None, "transient": True}
    return result()


def _dask_client(address, workers):
    """(Client, LocalCluster or None) for ``--dask ADDRESS`` or ``local``.

    Every call that waits (starting the cluster, the connection handshake) can
    be stopped: a stop raised in this thread (the command line's
    :class:`~rover_cosim.signals.StopSignals`) ends the wait at once.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--dask needs Dask: pip install 'rover-cosim[distributed]'") from None
    import logging
    if not logging.getLogger().isEnabledFor(logging.DEBUG):   # unless rover-cosim -v
        # Failures reach the user as failed rows; restarts and lost workers are Dask's business,
        # and so are the callbacks of its event loop (tornado's), which log their own errors.
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        logging.getLogger("tornado").setLevel(logging.CRITICAL)
    if address == "local":
        # The workers' log is Dask's too: CRITICAL only (unless -v).  A worker whose
        # heartbeat meets the scheduler closing its stream while the cluster scales
        # down logs that at ERROR, with a traceback, a benign race a busy machine makes likely.
        quiet = logging.DEBUG if logging.getLogger().isEnabledFor(logging.DEBUG) else logging.CRITICAL

        def make():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address=":0", silence_logs=quiet)
            return Client(cluster), cluster
        return _shielded(make)
    try:
        return Client(address, timeout=10), None
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(f"--dask {address}: cannot connect to a Dask scheduler there: {exc}") from None


def _shielded(make):
    """``make()`` in a thread that blocks the stop signals; this thread waits for it, and can be stopped.

    A LocalCluster starts its event loop's thread, and its worker processes
    from there: they inherit that thread's blocked stop signals, so a Ctrl-C
    sent to the terminal's whole process group is the sweep's to handle (the
    workers are killed with the cluster) instead of a traceback in each
    worker.  This thread keeps its handlers, and a stop raised here while it
    waits leaves the cluster half-made: its processes are this process's
    children, killed by the command line before it exits.
    """
    from ..signals import STOP_SIGNALS

    box = {}

    def run():
        try:
            box["value"] = make()
        except BaseException as exc:   # handed to the waiting thread
            box["error"] = exc

    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        thread = threading.Thread(target=run, name="rover-cosim-dask-start", daemon=True)
        thread.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    while thread.is_alive():
        thread.join(0.1)
    if "error" in box:
        raise box["error"]
    return box["value"]


def _bounded(function, seconds):
    """Call ``function()`` in a thread, waiting at most ``seconds`` for it; True if it returned in time."""
    thread = threading.Thread(target=lambda: _quietly(function), name="rover-cosim-dask-cleanup", daemon=True)
    thread.start()
    thread.join(seconds)
    return not thread.is_alive()


def _quietly(function):
    try:
        function()
    except Exception:   # a cluster already going away has nothing left to clean
        pass


#: Cases in flight on Dask per worker thread (more are submitted as they finish).
DASK_IN_FLIGHT = 4


def _run_dask(todo, keep, plan_, address, workers, client=None, timeout=None, stop_signals=None):
    """Run cases on Dask; yield (index, outcome) as they finish.

    ``todo`` is an iterable of points, read as cases finish (at most
    :data:`DASK_IN_FLIGHT` per worker thread are submitted at a time); the
    client is made only once there is a case to run.  A recorded stop request
    cancels what has not finished and returns; a stop raised meanwhile (the
    command line's) ends any wait at once.  Either way nothing waits for a
    worker that may be running a case: a LocalCluster's worker processes are
    killed, a remote cluster's tasks cancelled.  ``timeout`` is applied by each
    task's own run, at the end of a chunk of steps: Dask cannot stop a task
    whose FMU call never returns.
    """
    todo = iter(todo)
    first = next(todo, None)
    if first is None:
        return
    own = client is None
    cluster = None
    if own:
        client, cluster = _dask_client(address, workers)
    futures = {}
    finished = False
    try:
        from distributed import wait as dask_wait
        blobs = {inst: (plan_.digests[inst], path.name, path.read_bytes()) for inst, path in plan_.fmus.items()}
        # One copy of each FMU per worker, not one per task.
        shipped = client.scatter(blobs, broadcast=True)
        try:
            threads = sum(client.nthreads().values()) or workers
        except Exception:
            threads = workers
        queue = itertools.chain([first], todo)

        def submit_more():
            while len(futures) < DASK_IN_FLIGHT * max(1, threads):
                point = next(queue, None)
                if point is None:
                    return
                futures[client.submit(dask_point, replace(point.case, fmus={}), shipped, keep, timeout=timeout,
                                      pure=False)] = point.index

        submit_more()
        # While it waits for cases, a signal is only recorded, and read every tick: a stop
        # raised inside one of Dask's waits can meet its event loop half-way (distributed's
        # sync() then logs a NameError from its own cancel callback).
        with stop_signals.deferred() if stop_signals is not None else contextlib.nullcontext():
            while futures:
                # A worker that ran a Fatal case may crash later (see _worker_loop); Dask then
                # reruns its cases elsewhere and its nanny starts a fresh process.
                try:
                    done, _ = dask_wait(list(futures), timeout=0.1, return_when="FIRST_COMPLETED")
                except TimeoutError:   # nothing finished in this tick
                    done = ()
                except BaseException as exc:
                    # Ctrl-C to the whole process group also stops a LocalCluster's workers, and Dask
                    # then forgets their futures ("already forgotten") before this loop reads the signal
                    if _cancelled(exc) and stop_arrives(stop_signals):
                        return
                    raise
                for future in done:
                    outcome = _taken(future, stop_signals)
                    if outcome is None:   # cancelled by the stop: the stop is the news
                        return
                    yield futures.pop(future), outcome
                if stop_signals is not None and stop_signals.requested:
                    for future in list(futures):
                        if future.status == "finished":
                            yield futures.pop(future), _outcome(future.exception, future.result)
                    return
                submit_more()
        finished = True
    finally:
        if finished:
            _bounded(lambda: client.run(dask_cleanup, on_error="ignore"), 30)
        elif futures:
            _bounded(lambda: client.cancel(list(futures)), 1)
        if own:
            _close_dask(client, cluster, quick=not finished)


def _taken(future, stop_signals):
    """The outcome of a finished ``future``; None if it was cancelled by a stop that is arriving.

    Ctrl-C to the whole process group reaches a LocalCluster's workers too; the
    scheduler then cancels their tasks, and a future can be *done* because it was
    cancelled, before this process has read its own signal.  Cancelled without a
    stop (the scheduler gave up on it), it is a failed row that is not cached.
    """
    try:
        return _outcome(future.exception, future.result)
    except BaseException as exc:
        if not _cancelled(exc):
            raise
        if stop_arrives(stop_signals):
            return None
        return {"status": "failed", "reason": f"the Dask scheduler cancelled the case: {exc}",
                "wall_time_s": float("nan"), "metrics": None, "transient": True}


def _cancelled(exc):
    """Whether ``exc`` is Dask saying that futures were cancelled (distributed's FuturesCancelledError)."""
    import asyncio
    import concurrent.futures

    return isinstance(exc, (asyncio.CancelledError, concurrent.futures.CancelledError)) \
        or type(exc).__name__ == "FuturesCancelledError"


def _close_dask(client, cluster, quick=False):
    """Close a client and its LocalCluster.

    The workers go first (scaled to none, and waited for): closing the scheduler
    under live workers makes a worker whose heartbeat is due log "Failed to
    communicate with scheduler during heartbeat" with a traceback, which a busy
    machine makes likely.  ``quick`` (a stopped sweep): the worker processes
    are killed instead, and nothing is waited for more than a second.
    """
    if cluster is not None and quick:
        for nanny in list(getattr(cluster, "workers", {}).values()):
            for pid in (getattr(nanny, "pid", None), getattr(getattr(nanny, "process", None), "pid", None)):
                if pid:
                    try:
                        os.kill(pid, signal.SIGKILL)
                    except (ProcessLookupError, PermissionError):
                        pass
        _bounded(client.close, 1)
        _bounded(cluster.close, 1)
        return
    if cluster is not None:
        try:
            cluster.scale(0)
            deadline = time.monotonic() + 30
            while cluster.workers and time.monotonic() < deadline:
                time.sleep(0.05)
        except Exception:   # a cluster already going away
            pass
    client.close()
    if cluster is not None:
        cluster.close()
