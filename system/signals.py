"""SIGINT, SIGTERM and SIGHUP as stop requests, and the processes a stop must not leave behind.

A handler that raises (Python's KeyboardInterrupt) can land anywhere: in the
middle of deleting a folder, of writing a sidecar, of a call into an FMU.  The
code that supervises processes (``rover-cosim run``, sweeps, the report's pool)
therefore only *records* a signal: :class:`StopSignals` also makes it wake up a
``multiprocessing.connection.wait`` at once (through a socket the signal writes
to), so nothing polls.  Every further signal is recorded too, and is never lost
or raised: cleanup runs to its end whatever arrives meanwhile.

Everywhere else (planning, building FMUs, unpacking, connecting to Dask,
drawing figures) a stop must take effect at once, whatever call the process is
blocked in.  The command line therefore watches signals with
``StopSignals(raising=True)``: outside :meth:`StopSignals.deferred` blocks the
*first* signal raises :class:`Interrupted` where the process is (a blocking
call returns with EINTR and the exception propagates); later ones are only
recorded, so that the cleanup the exception runs is not cut short.

Handlers are installed explicitly, whatever the process inherited: a shell or a
test harness that starts rover-cosim with SIGINT ignored must not make Ctrl-C
do nothing.

Processes: FMU code may fork, and a daemon (double fork and ``setsid``) leaves
any process group.  A process that hosts FMU code makes itself a *child
subreaper* (:func:`adopt_orphans`): every orphan among its descendants becomes
its child instead of init's, so :func:`kill_descendants` finds and kills them
all.
"""
import contextlib
import os
import signal
import socket
import threading
import time

#: The signals that stop a run, and the exit status each gives (128 + number).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
NAMES = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM", signal.SIGHUP: "SIGHUP"}


def describe(signum):
    """'Ctrl-C', 'SIGTERM', 'SIGSEGV', ..."""
    if signum in NAMES:
        return NAMES[signum]
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def exit_status(signum):
    return 128 + int(signum)


class Interrupted(KeyboardInterrupt):
    """A stop signal, raised where the process was (see :class:`StopSignals`); ``signum`` says which.

    A KeyboardInterrupt, so that code that stops cleanly on Ctrl-C stops
    cleanly on SIGTERM and SIGHUP too.
    """

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum

    def __str__(self):
        return f"interrupted ({describe(self.signum)})"


#: The StopSignals active in this process (innermost last).
_ACTIVE = []


def active():
    """The StopSignals watching this process's signals now, or None."""
    return _ACTIVE[-1] if _ACTIVE else None


class StopSignals:
    """Record stop signals while active (a context manager; main thread only).

    ``received`` lists the signal numbers in arrival order.  ``reader`` is a
    socket that becomes readable when a signal arrives: give it to
    ``multiprocessing.connection.wait`` next to the connections you wait on,
    then call :meth:`drain`.

    With ``raising=True`` the first signal, if it arrives outside a
    :meth:`deferred` block, also raises :class:`Interrupted`; every later signal
    is only recorded (the code handling the first one is stopping already).
    """

    def __init__(self, raising=False):
        self.received = []
        self.raising = raising
        self._raised = False
        self._deferred = 0
        self._seen = 0
        self.reader, self._writer = socket.socketpair()
        self.reader.setblocking(False)
        self._writer.setblocking(False)
        self._previous = None

    def _on_signal(self, signum, frame):
        self.received.append(signum)
        # Only the first signal raises: once one is recorded, something is already stopping.
        if self.raising and not self._deferred and not self._raised and len(self.received) == 1:
            self._raised = True
            raise Interrupted(signum)

    def __enter__(self):
        if threading.current_thread() is not threading.main_thread():
            raise RuntimeError("StopSignals must be used on the main thread")
        self._previous = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}
        self._previous_fd = signal.set_wakeup_fd(self._writer.fileno(), warn_on_full_buffer=False)
        _ACTIVE.append(self)
        return self

    def __exit__(self, *exc):
        if self in _ACTIVE:
            _ACTIVE.remove(self)
        signal.set_wakeup_fd(self._previous_fd)
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self.reader.close()
        self._writer.close()

    @contextlib.contextmanager
    def deferred(self):
        """A block in which signals are recorded only (the code in it reads ``requested``)."""
        self._deferred += 1
        try:
            yield self
        finally:
            self._deferred -= 1

    def check(self):
        """Raise :class:`Interrupted` if a signal has arrived (for code that has just left a deferred block)."""
        if self.received:
            self._raised = True
            raise Interrupted(self.received[0])

    @property
    def requested(self):
        return bool(self.received)

    @property
    def first(self):
        return self.received[0] if self.received else None

    def drain(self):
        """Empty the wake-up socket; return the signals received since the last drain."""
        try:
            while self.reader.recv(4096):
                pass
        except (BlockingIOError, InterruptedError, OSError):
            pass
        new = self.received[self._seen:]
        self._seen = len(self.received)
        return new


@contextlib.contextmanager
def watching():
    """The active :class:`StopSignals`, deferred for the block; else a new record-only one (main thread).

    Yields None off the main thread when none is active (signals are then left alone).
    """
    current = active()
    if current is not None:
        with current.deferred():
            yield current
    elif threading.current_thread() is threading.main_thread():
        with StopSignals() as stop:
            yield stop
    else:
        yield None


def die_with_parent():
    """Linux: this process gets SIGKILL when the process that started it dies.

    Supervised children and sweep workers use it, so that no simulation process
    outlives a supervisor that was killed outright (SIGKILL cannot be handled).
    """
    _prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG


def child_stop_handlers(stop):
    """In a simulation process: every stop signal appends its number to ``stop`` (the master's stop request)."""
    def on_signal(signum, frame):
        stop.append(signum)

    for s in STOP_SIGNALS:
        signal.signal(s, on_signal)


def parent_alive(pid):
    """True while the process ``pid`` exists (used by children to notice a vanished parent)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# -- processes FMU code leaves behind -------------------------------------------------------


def _prctl(option, value):
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(option, value, 0, 0, 0) == 0
    except (OSError, AttributeError):   # pragma: no cover - not Linux
        return False


#: This process made itself a child subreaper (see adopt_orphans).
_SUBREAPER = []


def adopt_orphans():
    """Linux: make this process a child subreaper (PR_SET_CHILD_SUBREAPER); True if it is one.

    An orphaned descendant (its parent died: a daemon's first fork, a
    simulation process killed under its FMU's children) becomes this
    process's child, where :func:`kill_descendants` finds it, instead of
    init's, where nothing would.
    """
    if not _SUBREAPER or _SUBREAPER[0] != os.getpid():
        if not _prctl(36, 1):   # PR_SET_CHILD_SUBREAPER
            return False
        _SUBREAPER[:] = [os.getpid()]
    return True


def is_subreaper():
    return bool(_SUBREAPER) and _SUBREAPER[0] == os.getpid()


def children(pid=None):
    """The process ids whose parent is ``pid`` (default: this process), from /proc (Linux)."""
    pid = os.getpid() if pid is None else pid
    found = []
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return found
    for task in tasks:
        try:
            with open(f"/proc/{pid}/task/{task}/children", "rb") as f:
                found.extend(int(p) for p in f.read().split())
        except (OSError, ValueError):
            pass
    return found


def helpers():
    """The process ids of this process's own helpers, which :func:`kill_descendants` must spare.

    multiprocessing's processes still running (those it will join) and its
    resource tracker (killing it would leak the semaphores it cleans up).
    """
    keep = set()
    try:
        import multiprocessing
        from multiprocessing import resource_tracker

        keep.update(p.pid for p in multiprocessing.active_children())
        pid = getattr(resource_tracker._resource_tracker, "_pid", None)
        if pid:
            keep.add(pid)
    except Exception:   # pragma: no cover - a multiprocessing without these internals
        pass
    return keep


def kill_descendants(keep=(), reap=True, rounds=20):
    """SIGKILL every descendant of this process except the pids in ``keep`` (and theirs); return how many.

    Repeated until none is left (a process forking while it is being killed
    adds children), at most ``rounds`` times.  ``reap`` waits for the direct
    children killed (never use it for children that multiprocessing or
    subprocess will wait for).  With :func:`adopt_orphans` in force, a daemon
    that left its session is a descendant too.
    """
    keep = set(keep)
    killed = set()
    for _ in range(rounds):
        targets = [p for p in _descendants_except(keep) if p not in killed or _alive(p)]
        if not targets:
            break
        for p in targets:
            try:
                os.kill(p, signal.SIGKILL)
                killed.add(p)
            except (ProcessLookupError, PermissionError):
                pass
        if reap:
            for p in children():
                if p in killed:
                    try:
                        os.waitpid(p, 0)
                    except ChildProcessError:
                        pass
    return len(killed)


def _descendants_except(keep):
    out, queue = [], [p for p in children() if p not in keep]
    while queue:
        p = queue.pop(0)
        out.append(p)
        queue.extend(c for c in children(p) if c not in keep)
    return out


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rpartition(b")")[2].split()[0] != b"Z"
    except OSError:
        return False


def stop_arrives(stop_signals, patience=2.0):
    """Whether ``stop_signals`` holds a stop request, or one arrives within ``patience`` seconds.

    For code that has just seen something fail that a stop makes fail (a
    child process gone, a cluster's tasks cancelled): a signal sent to the
    whole process group reaches the children too, and they may fail of it
    before this process has run its own handler.  Without ``stop_signals``
    there is nothing to wait for: False.
    """
    if stop_signals is None:
        return False
    deadline = time.monotonic() + patience
    while not stop_signals.requested and time.monotonic() < deadline:
        time.sleep(0.02)
    return stop_signals.requested
